//! A realtime case-A run read by tools the project did not write: Foxglove Studio's own
//! schema parser and viewer (recorded and live), the official Foxglove schemas,
//! HdrHistogram's Java `HistogramLogProcessor`, and Chromium laying out `report.html`.
//! Each part needs something beyond a Rust toolchain and says `skipped: …` without it
//! (`.ci/run` installs them all and requires them).

use std::io::{BufRead, Read};
use std::path::Path;
use std::process::{Command, Output, Stdio};

use crate::common::need::{HDRHISTOGRAM_JAR, chromium, foxglove_checks};
use crate::common::*;

/// `node tests/foxglove/<script> args…`, its JSON report parsed.
fn node(script: &str, args: &[&str]) -> Command {
    let mut c = Command::new("node");
    c.current_dir(foxglove_checks()).arg(script).args(args).env("CHROMIUM", chromium());
    c
}

fn report(what: &str, o: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| {
        panic!("{what}: no JSON report ({e}): {text}\nstderr: {}", String::from_utf8_lossy(&o.stderr))
    });
    assert!(o.status.success(), "{what}: {}", serde_json::to_string_pretty(&v["failures"]).unwrap());
    v
}

/// Where the viewer's screenshots are kept for a reader to look at.
fn shots() -> std::path::PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/foxglove-shots");
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn foxglove_chromium_and_hdrhistogram_read_a_realtime_run_as_it_is_meant() {
    let ns = namespace("foreign");
    let out = tmp("foreign");
    let node_ok = has_for("foreign tools: Foxglove's parser", &[Need::Node]);
    let browser_ok =
        node_ok && has_for("foreign tools: Foxglove Studio and the report in Chromium", &[Need::Chromium]);
    let java_ok = has_for("foreign tools: HdrHistogram's HistogramLogProcessor", &[Need::Java]);
    let layout = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/foxglove-layout.json");
    let layout = layout.to_str().unwrap();

    // The live stream, while the loop runs: a view, and Foxglove's parser and Studio on it.
    let (mut view, url) = start_view(&ns);
    // A client that does not speak foxglove.websocket.v1 is refused at the handshake.
    match tungstenite::connect(url.as_str()) {
        Err(tungstenite::Error::Http(r)) => assert_eq!(r.status(), 400),
        other => panic!("a client offering no subprotocol was let in: {:?}", other.map(|x| x.1)),
    }
    // Studio is started first and the run only once it has the stream open (it says so on
    // stderr): on a busy machine the app can take longer to load than case A takes to run.
    let live_shot = shots().join("live.png");
    let studio = browser_ok.then(|| {
        let mut c = node("viewer.mjs", &["live", &url, layout, live_shot.to_str().unwrap(), "120"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut err = std::io::BufReader::new(c.stderr.take().unwrap());
        let mut said = String::new();
        loop {
            let mut l = String::new();
            if err.read_line(&mut l).unwrap() == 0 || l.contains("the source is open") {
                break;
            }
            said.push_str(&l);
        }
        // Its later lines go on being read, so a full pipe never blocks it.
        let rest = std::thread::spawn(move || {
            let mut rest = String::new();
            let _ = err.read_to_string(&mut rest);
            said + &rest
        });
        (c, rest)
    });
    let mut run = Launched::start({
        let mut c = omnifuzz(&ns);
        c.args([
            "run",
            "--scenario",
            &scenario("case-a"),
            "--mode",
            "realtime",
            "--namespace",
            &ns,
            "--mcap",
        ])
        .arg("--out")
        .arg(&out);
        c
    });
    let parser = node_ok.then(|| {
        node("check.mjs", &["live", &url, "5"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
    });
    if let Some(c) = parser {
        let v = report("live: Foxglove's parser", &c.wait_with_output().unwrap());
        assert_eq!(v["channels"].as_array().unwrap().len(), 4, "{v}");
    }
    if let Some((c, rest)) = studio {
        let mut o = c.wait_with_output().unwrap();
        o.stderr = rest.join().unwrap().into_bytes();
        report("live: Foxglove Studio", &o);
    }
    assert!(run.wait(180).success(), "the run beside the viewers failed");
    stop_view(&mut view);
    assert_eq!(summary(&out)["outcome"], "reached", "the loop ran on undisturbed");
    assert_clean(&ns);

    // The recording: every channel through Foxglove's parser, every foxglove.* message
    // against the official schema, log time wall-clock and in order; then in Studio.
    let mcap = out.join("run.mcap");
    if node_ok {
        let v = report(
            "recorded: Foxglove's parser",
            &node("check.mjs", &["mcap", mcap.to_str().unwrap()]).output().unwrap(),
        );
        let names: Vec<&str> =
            v["attachments"].as_array().unwrap().iter().filter_map(|a| a["name"].as_str()).collect();
        assert_eq!(names, ["scenario.toml", "rig.toml", "summary.json"], "{v}");
        assert_eq!(v["metadata"][0]["name"], "omnifuzz");
    }
    if browser_ok {
        let shot = shots().join("recorded.png");
        let v = report(
            "recorded: Foxglove Studio",
            &node("viewer.mjs", &["mcap", mcap.to_str().unwrap(), layout, shot.to_str().unwrap(), "120"])
                .output()
                .unwrap(),
        );
        assert!(v["text"].as_str().unwrap().contains("foxglove.SceneUpdate"), "{v}");
    }

    // The percentile files: every row as HdrHistogram's own Java tool makes it of the
    // interval log (TotalCount cumulative, the same values and percentiles).
    if java_ok {
        for hop in ["loop", "tick_lateness"] {
            let base = out.join(format!("java-{hop}"));
            let o = Command::new("java")
                .args(["-cp", HDRHISTOGRAM_JAR, "org.HdrHistogram.HistogramLogProcessor", "-i"])
                .arg(out.join("latency.hlog"))
                .args(["-tag", hop, "-outputValueUnitRatio", "1000", "-o"])
                .arg(&base)
                .output()
                .unwrap();
            assert!(o.status.success(), "HistogramLogProcessor: {}", String::from_utf8_lossy(&o.stderr));
            let rows = |p: &Path| -> Vec<String> {
                std::fs::read_to_string(p)
                    .unwrap()
                    .lines()
                    .filter(|l| !l.starts_with("#[Overall") && !l.trim().is_empty())
                    .map(str::to_string)
                    .collect()
            };
            let java = rows(&base.with_extension("hgrm"));
            let ours = rows(&out.join(format!("latency-{hop}.hgrm")));
            assert!(java.len() > 20, "{java:?}");
            assert_eq!(ours, java, "latency-{hop}.hgrm differs from HistogramLogProcessor's");
        }
    }

    // report.html as a browser lays it out, 1400 px wide: the verdict, the latency table
    // and the first plot in the first 2 000 px; under 15 000 px even with 300 degraded
    // stretches (a busy machine's realtime run made 281, and a 61 870 px page).
    if browser_ok {
        let page = |dir: &Path| {
            report(
                "report.html in Chromium",
                &node("page.mjs", &[dir.join("report.html").to_str().unwrap()]).output().unwrap(),
            )
        };
        let at = page(&out);
        let px = |k: &str| at[k].as_f64().unwrap_or_else(|| panic!("{k}: {at}"));
        assert!(px("verdict") < px("latencyTable") && px("latencyTable") < 2000.0, "{at}");
        assert!(px("firstPlot") < 2000.0 && at["firstPlotName"] == "path-xy.png", "{at}");
        let busy = tmp("foreign-busy");
        let mut s = summary(&out);
        let one = s["faults"]["stretches"].get(0).cloned().unwrap_or_else(|| {
            serde_json::json!({ "first_cycle": 1, "cycles": 3, "holding": 3, "safe_stop": 0, "coasting": 0,
                                "stopping": 0, "recovered": true, "min_clearance_m": 1.5 })
        });
        s["faults"]["stretches"] = serde_json::Value::Array(vec![one; 300]);
        // The page of the same run, its terminal report as printed, with 300 stretches.
        let html = std::fs::read_to_string(out.join("report.html")).unwrap();
        let pre = &html[html.find("<pre>").unwrap() + 5..html.find("</pre>").unwrap()];
        let text =
            pre.replace("&lt;", "<").replace("&gt;", ">").replace("&quot;", "\"").replace("&amp;", "&");
        let images = omnifuzz::html::pngs_in(&out);
        omnifuzz::html::Page { title: "case-a", text: &text, summary: &s, images: &images }
            .write(&busy)
            .unwrap();
        let at = page(&busy);
        assert!(at["height"].as_f64().unwrap() < 15_000.0, "with 300 stretches: {at}");
        std::fs::remove_dir_all(&busy).unwrap();
    }
    std::fs::remove_dir_all(&out).unwrap();
}

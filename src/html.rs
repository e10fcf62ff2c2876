//! `report.html`: one self-contained page per run, bench and sweep that opens anywhere
//! without a network (the PNGs are inlined as data URIs, the style is inline). It leads
//! with what matters: the verdict (and whether the run was interrupted), the terminal
//! report, the key plots; then the degraded stretches as one sortable table, the summary as
//! small tables with units, the context it ran in, and the raw JSON one click away.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("omnifuzz-html-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! let summary = serde_json::json!({ "outcome": "reached", "timing": { "loop": { "p50_ns": 41000 } } });
//! let page = omnifuzz::html::Page { title: "case-a", text: "case-a: reached\n", summary: &summary, images: &[] };
//! let path = page.write(&dir)?;
//! let html = std::fs::read_to_string(&path)?;
//! assert!(html.contains("<td>loop.p50</td><td>41.0 µs</td>"), "{html}");
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::Value;

/// What a page shows.
pub struct Page<'a> {
    /// Its title (the scenario, "bench", "sweep").
    pub title: &'a str,
    /// The terminal report, shown as it was printed.
    pub text: &'a str,
    /// The summary (`summary.json`, `bench.json`, `sweep.json`): its verdict leads the page,
    /// its sections become tables, `context` its own.
    pub summary: &'a Value,
    /// The PNGs to inline ([`KEY_PLOTS`] first, the rest in the order given).
    pub images: &'a [PathBuf],
}

/// The plots a reader looks at first, in this order, before the others.
pub const KEY_PLOTS: [&str; 6] =
    ["path-xy.png", "latency-over-time.png", "latency.png", "percentiles.png", "misses.png", "sweep.png"];

/// Arrays of records longer than this are left to their own table or to the raw JSON: a
/// flattened list of hundreds of rows buries everything after it.
const LISTED_RECORDS: usize = 8;

const STYLE: &str = "body{font-family:sans-serif;margin:2em;max-width:1100px}\
pre{background:#f4f4f4;padding:1em;overflow-x:auto;font-size:13px}\
table{border-collapse:collapse;font-size:13px;margin:0.3em 0}td,th{border:1px solid #ddd;padding:2px 8px}\
td{font-family:monospace}th{background:#f4f4f4;cursor:pointer;text-align:left}\
img{max-width:100%;border:1px solid #ddd;margin:0.3em 0}h2{margin-top:1.2em}h3{margin:0.8em 0 0.2em}\
.verdict{font-size:1.4em;padding:0.4em 0.8em;border-radius:4px;display:inline-block}\
.good{background:#dff0d8}.bad{background:#f2dede}.neutral{background:#eee}\
.scroll{max-height:24em;overflow:auto;display:inline-block;border:1px solid #ddd}\
.tables{display:flex;flex-wrap:wrap;gap:0 2em;align-items:flex-start}";

/// Click a column's header to sort its table by it (numbers as numbers).
const SORT: &str = "document.querySelectorAll('table.sortable th').forEach((th,i)=>th.onclick=()=>{\
const b=th.closest('table').tBodies[0];const rows=[...b.rows];const up=th.dataset.up!=='1';th.dataset.up=up?'1':'0';\
const key=r=>{const t=r.cells[i].textContent;const n=parseFloat(t);return isNaN(n)?t:n};\
rows.sort((x,y)=>{const a=key(x),c=key(y);return (a<c?-1:a>c?1:0)*(up?1:-1)});rows.forEach(r=>b.appendChild(r))});";

impl Page<'_> {
    /// Writes `dir/report.html`; returns its path.
    pub fn write(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>omnifuzz: {t}</title>\n\
             <style>{STYLE}</style></head><body>\n<h1>omnifuzz: {t}</h1>\n",
            t = escape(self.title)
        );
        verdict(&mut h, self.summary);
        if !self.text.is_empty() {
            let _ = write!(h, "<h2 id=\"report\">Report</h2>\n<pre>{}</pre>\n", escape(self.text));
        }
        if !self.images.is_empty() {
            h += "<h2 id=\"plots\">Plots</h2>\n";
        }
        for p in ordered(self.images) {
            let bytes = std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?;
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let _ = write!(
                h,
                "<h3>{n}</h3>\n<img alt=\"{n}\" src=\"data:image/png;base64,{}\">\n",
                base64(&bytes),
                n = escape(&name)
            );
        }
        if let Some(Value::Array(stretches)) = self.summary.pointer("/faults/stretches")
            && !stretches.is_empty()
        {
            let _ = write!(
                h,
                "<h2 id=\"degraded\">Degraded stretches ({})</h2>\n<p>Cycles the loop ran on held or braking \
                 commands, or with a controller out of its normal mode: after an injected fault, or when the \
                 machine woke a process late. Click a heading to sort.</p>\n<div class=\"scroll\">",
                stretches.len()
            );
            records_table(&mut h, stretches);
            h += "</div>\n";
        }
        h += "<h2 id=\"summary\">Summary</h2>\n<div class=\"tables\">\n";
        let sections: Vec<(&str, &Value)> = match self.summary {
            Value::Object(m) => {
                m.iter().filter(|(k, _)| *k != "context").map(|(k, v)| (k.as_str(), v)).collect()
            }
            v => vec![("", v)],
        };
        let mut top = Vec::new();
        for (k, v) in sections {
            if v.is_object() {
                section(&mut h, k, v);
            } else {
                top.push((k, v));
            }
        }
        if !top.is_empty() {
            h += "<div><h3>run</h3><table>\n";
            for (k, v) in top {
                leaves(&mut h, k, k, v);
            }
            h += "</table></div>\n";
        }
        h += "</div>\n";
        if let Some(c) = self.summary.get("context") {
            h += "<h2 id=\"context\">Context</h2>\n<table>\n";
            leaves(&mut h, "", "", c);
            h += "</table>\n";
        }
        let raw = serde_json::to_string_pretty(self.summary).unwrap_or_default();
        let _ = write!(
            h,
            "<h2 id=\"raw\">Raw</h2>\n<details><summary>the summary as JSON ({} KB)</summary><pre>{}</pre></details>\n\
             <script>{SORT}</script>\n</body></html>\n",
            raw.len() / 1024,
            escape(&raw)
        );
        let path = dir.join("report.html");
        std::fs::write(&path, h).with_context(|| format!("cannot write {}", path.display()))?;
        Ok(path)
    }
}

/// The verdict line: the outcome (a run's `sim.outcome`, a sim's `outcome`), and an
/// interrupted run said so first — its report is not the whole run.
fn verdict(h: &mut String, summary: &Value) {
    if summary.get("interrupted").and_then(Value::as_bool) == Some(true) {
        h.push_str("<p class=\"verdict bad\">interrupted: this report covers only the part that ran</p>\n");
    }
    let outcome = summary.pointer("/sim/outcome").or_else(|| summary.get("outcome")).and_then(Value::as_str);
    if let Some(o) = outcome {
        let class = if o == "reached" { "good" } else { "bad" };
        let _ = writeln!(h, "<p class=\"verdict {class}\">outcome: {}</p>", escape(o));
    }
}

/// The images with the key plots first, each of the rest in the order given.
fn ordered(images: &[PathBuf]) -> Vec<&PathBuf> {
    let rank = |p: &PathBuf| {
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        KEY_PLOTS.iter().position(|k| *k == name).unwrap_or(KEY_PLOTS.len())
    };
    let mut v: Vec<&PathBuf> = images.iter().collect();
    v.sort_by_key(|p| rank(p));
    v
}

/// One top-level section of the summary as a small table of its leaves.
fn section(h: &mut String, name: &str, v: &Value) {
    let _ = writeln!(h, "<div><h3>{}</h3><table>", escape(name));
    leaves(h, "", "", v);
    h.push_str("</table></div>\n");
}

/// A row per leaf of `v`, named by its dotted path under the section; a value shown with its
/// unit (from the name's suffix); a long array of records left to the raw JSON.
fn leaves(h: &mut String, path: &str, key: &str, v: &Value) {
    match v {
        Value::Object(m) => {
            for (k, v) in m {
                let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                leaves(h, &p, k, v);
            }
        }
        Value::Array(a) if a.iter().any(|x| x.is_object() || x.is_array()) => {
            if a.len() > LISTED_RECORDS {
                let _ = writeln!(
                    h,
                    "<tr><td>{}</td><td>{} entries (the raw JSON below{})</td></tr>",
                    escape(path),
                    a.len(),
                    if path.ends_with("stretches") { "; the table above" } else { "" }
                );
                return;
            }
            for (i, v) in a.iter().enumerate() {
                leaves(h, &format!("{path}[{i}]"), key, v);
            }
        }
        _ => {
            let (name, shown) = with_unit(path, key, v);
            let _ = writeln!(h, "<tr><td>{}</td><td>{}</td></tr>", escape(&name), escape(&shown));
        }
    }
}

/// A leaf named with its unit suffix dropped and shown in that unit: `p50_ns` 41000 →
/// `p50` "41.0 µs"; `elapsed_s` → s; `_m` → m; other numbers to 6 significant digits.
fn with_unit(path: &str, key: &str, v: &Value) -> (String, String) {
    let strip = |suffix: &str| path.strip_suffix(suffix).unwrap_or(path).to_string();
    let Some(x) = v.as_f64() else {
        let text = match v {
            Value::String(s) => s.clone(),
            Value::Null => "—".to_string(),
            other => other.to_string(),
        };
        let name =
            ["_ns", "_s", "_m"].iter().find(|u| key.ends_with(*u)).map_or(path.to_string(), |u| strip(u));
        return (name, text);
    };
    if key.ends_with("_ns") {
        (
            strip("_ns"),
            if x.abs() >= 1e6 { format!("{:.3} ms", x / 1e6) } else { format!("{:.1} µs", x / 1e3) },
        )
    } else if key.ends_with("_s") {
        (strip("_s"), format!("{x:.3} s"))
    } else if key.ends_with("_m") {
        (strip("_m"), format!("{x:.3} m"))
    } else if v.is_i64() || v.is_u64() {
        (path.to_string(), v.to_string())
    } else {
        (path.to_string(), format!("{}", significant(x, 6)))
    }
}

fn significant(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

/// Records (objects with the same fields) as one sortable table, a column per field.
fn records_table(h: &mut String, records: &[Value]) {
    let mut columns: Vec<&str> = Vec::new();
    for r in records {
        for k in r.as_object().into_iter().flat_map(|m| m.keys()) {
            if !columns.contains(&k.as_str()) {
                columns.push(k);
            }
        }
    }
    h.push_str("<table class=\"sortable\"><thead><tr>");
    for c in &columns {
        let (name, _) = with_unit(c, c, &Value::Null);
        let _ = write!(h, "<th>{}</th>", escape(&name));
    }
    h.push_str("</tr></thead><tbody>\n");
    for r in records {
        h.push_str("<tr>");
        for c in &columns {
            let shown = r.get(*c).map_or(String::new(), |v| with_unit(c, c, v).1);
            let _ = write!(h, "<td>{}</td>", escape(&shown));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody></table>");
}

/// The PNGs in `dir` and its immediate subdirectories (a bench's per-rate ones), sorted.
pub fn pngs_in(dir: &Path) -> Vec<PathBuf> {
    let list = |d: &Path| -> Vec<PathBuf> {
        std::fs::read_dir(d).map(|r| r.filter_map(|e| e.ok().map(|e| e.path())).collect()).unwrap_or_default()
    };
    let mut out: Vec<PathBuf> = Vec::new();
    for p in list(dir) {
        if p.is_dir() {
            out.extend(list(&p).into_iter().filter(|q| q.extension().is_some_and(|e| e == "png")));
        } else if p.extension().is_some_and(|e| e == "png") {
            out.push(p);
        }
    }
    in_report_order(&mut out);
    out
}

/// Puts a run's plots in the order a reader wants them, `run`'s report and `sim`'s alike:
/// the path first (Figs 5–13), then the estimate (Figs 2–4) and its error, the control, the
/// modes, the timing; anything else after, by name.
pub fn in_report_order(plots: &mut [PathBuf]) {
    const ORDER: [&str; 12] = [
        "path-xy",
        "path-xt",
        "path-yt",
        "estimate-xy",
        "estimate-xt",
        "estimate-yt",
        "estimate-error",
        "nis",
        "control",
        "modes",
        "latency",
        "latency-over-time",
    ];
    let rank = |p: &PathBuf| {
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
        ORDER.iter().position(|o| *o == stem).unwrap_or(ORDER.len())
    };
    plots.sort_by(|a, b| (rank(a), a).cmp(&(rank(b), b)));
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Standard base64 with padding (RFC 4648), for the inlined images.
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            out.push(if i <= c.len() { A[(n >> shift) as usize & 63] as char } else { '=' });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_come_path_first_then_estimate_control_modes_timing_then_the_rest_by_name() {
        let mut v: Vec<PathBuf> =
            ["zz.png", "latency.png", "modes.png", "aa.png", "path-xy.png", "nis.png", "estimate-xy.png"]
                .map(PathBuf::from)
                .to_vec();
        in_report_order(&mut v);
        let names: Vec<_> = v.iter().map(|p| p.display().to_string()).collect();
        assert_eq!(
            names,
            ["path-xy.png", "estimate-xy.png", "nis.png", "modes.png", "latency.png", "aa.png", "zz.png"]
        );
    }

    #[test]
    fn base64_matches_rfc_4648_test_vectors() {
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(super::base64(plain.as_bytes()), coded, "{plain}");
        }
    }

    #[test]
    fn values_show_their_units_and_long_lists_stay_out_of_the_tables() {
        use serde_json::json;
        let dir = std::env::temp_dir().join(format!("omnifuzz-html-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let stretches: Vec<_> =
            (0..300).map(|i| json!({ "first_cycle": i * 10, "cycles": 3, "min_clearance_m": 0.5 })).collect();
        let summary = json!({
            "interrupted": true,
            "sim": { "outcome": "collided", "time_to_goal_s": 12.3456 },
            "faults": { "stretches": stretches },
        });
        super::Page { title: "t", text: "", summary: &summary, images: &[] }.write(&dir).unwrap();
        let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
        assert!(html.contains("interrupted: this report covers only") && html.contains("outcome: collided"));
        assert!(html.contains("<td>time_to_goal</td><td>12.346 s</td>"), "{html}");
        assert!(html.contains("300 entries"), "the summary table names the list instead of flattening it");
        assert_eq!(html.matches("<td>0.500 m</td>").count(), 300, "one sortable row per stretch");
        assert!(html.find("outcome: collided").unwrap() < html.find("Degraded stretches").unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(super::significant(123.456789, 4), 123.5);
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(super::escape("<a & \"b\">"), "&lt;a &amp; &quot;b&quot;&gt;");
    }
}

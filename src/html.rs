//! `report.html`: one self-contained page per run, bench and sweep — the terminal report,
//! the summary as a table, the context it ran in, and every plot — that opens anywhere
//! without a network (the PNGs are inlined as data URIs, the style is inline).
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("omnifuzz-html-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! let summary = serde_json::json!({ "outcome": "reached", "timing": { "loop": { "p50_ns": 41000 } } });
//! let page = omnifuzz::html::Page { title: "case-a", text: "case-a: reached\n", summary: &summary, images: &[] };
//! let path = page.write(&dir)?;
//! let html = std::fs::read_to_string(&path)?;
//! assert!(html.contains("<td>timing.loop.p50_ns</td><td>41000</td>"));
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
    /// The summary (`summary.json`, `bench.json`, `sweep.json`), shown as a table of its
    /// leaves; `context` first if it has one.
    pub summary: &'a Value,
    /// The PNGs to inline, in order.
    pub images: &'a [PathBuf],
}

impl Page<'_> {
    /// Writes `dir/report.html`; returns its path.
    pub fn write(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        let mut h = String::new();
        let _ = write!(
            h,
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>omnifuzz: {t}</title>\n\
             <style>body{{font-family:sans-serif;margin:2em;max-width:1100px}}pre{{background:#f4f4f4;padding:1em;overflow-x:auto}}\
             table{{border-collapse:collapse;font-size:13px}}td{{border:1px solid #ddd;padding:2px 8px;font-family:monospace}}\
             img{{max-width:100%;border:1px solid #ddd;margin:0.5em 0}}h2{{margin-top:1.5em}}</style></head><body>\n\
             <h1>omnifuzz: {t}</h1>\n",
            t = escape(self.title)
        );
        if !self.text.is_empty() {
            let _ = write!(h, "<h2>Report</h2>\n<pre>{}</pre>\n", escape(self.text));
        }
        if let Some(c) = self.summary.get("context") {
            h += "<h2>Context</h2>\n<table>\n";
            rows(&mut h, "context", c);
            h += "</table>\n";
        }
        h += "<h2>Summary</h2>\n<table>\n";
        if let Value::Object(m) = self.summary {
            for (k, v) in m.iter().filter(|(k, _)| *k != "context") {
                rows(&mut h, k, v);
            }
        } else {
            rows(&mut h, "", self.summary);
        }
        h += "</table>\n";
        if !self.images.is_empty() {
            h += "<h2>Plots</h2>\n";
        }
        for p in self.images {
            let bytes = std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?;
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let _ = write!(
                h,
                "<h3>{n}</h3>\n<img alt=\"{n}\" src=\"data:image/png;base64,{}\">\n",
                base64(&bytes),
                n = escape(&name)
            );
        }
        h += "</body></html>\n";
        let path = dir.join("report.html");
        std::fs::write(&path, h).with_context(|| format!("cannot write {}", path.display()))?;
        Ok(path)
    }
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
    out.sort();
    out
}

/// A row per leaf of `v`, named by its dotted path (arrays of scalars on one row).
fn rows(h: &mut String, path: &str, v: &Value) {
    match v {
        Value::Object(m) => {
            for (k, v) in m {
                let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                rows(h, &p, v);
            }
        }
        Value::Array(a) if a.iter().any(|x| x.is_object() || x.is_array()) => {
            for (i, v) in a.iter().enumerate() {
                rows(h, &format!("{path}[{i}]"), v);
            }
        }
        _ => {
            let text = match v {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            let _ = writeln!(h, "<tr><td>{}</td><td>{}</td></tr>", escape(path), escape(&text));
        }
    }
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
    fn text_is_escaped() {
        assert_eq!(super::escape("<a & \"b\">"), "&lt;a &amp; &quot;b&quot;&gt;");
    }
}

//! JUnit XML of a plan's results: one `<testsuite>` per plan, a `<testcase>` per case, a
//! `<failure>` for criteria that did not hold, an `<error>` for a run that failed and a
//! `<skipped>` for a case whose miss rate a disturbed machine left unjudged — the subset of the format that Jenkins, GitLab, GitHub's reporters and `junitparser`
//! all read.
//!
//! ```
//! use omnifuzz::plan::{CaseResult, CaseVerdict, junit};
//! let r = CaseResult { name: "a <b> & c".into(), time_s: 1.5, out: "runs/x".into(),
//!     verdict: CaseVerdict::Failed(vec!["outcome collision, expected reached".into()]) };
//! let xml = junit::render("plan", &[r]);
//! assert!(xml.contains(r#"<testsuite name="plan" tests="1" failures="1" errors="0""#));
//! assert!(xml.contains("a &lt;b&gt; &amp; c"));
//! let busy = CaseResult { name: "rt".into(), time_s: 20.0, out: "runs/rt".into(),
//!     verdict: CaseVerdict::NotJudged(vec!["2 % missed, on a disturbed machine: steal".into()]) };
//! let xml = junit::render("plan", &[busy]);
//! assert!(xml.contains(r#"failures="0" errors="0" skipped="1""#) && xml.contains("<skipped message="));
//! ```

use super::{CaseResult, CaseVerdict};

/// Escapes text for an XML attribute or element.
fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // XML 1.0 has no place for other control characters, the surrogates' range
            // (no `char` is one) nor U+FFFE and U+FFFF: a reader refuses the whole file.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => out.push('?'),
            '\u{FFFE}' | '\u{FFFF}' => out.push('\u{FFFD}'),
            c => out.push(c),
        }
    }
    out
}

/// The XML document for the results of plan `suite`.
pub fn render(suite: &str, results: &[CaseResult]) -> String {
    let count = |f: fn(&CaseVerdict) -> bool| results.iter().filter(|r| f(&r.verdict)).count();
    let failures = count(|v| matches!(v, CaseVerdict::Failed(_)));
    let errors = count(|v| matches!(v, CaseVerdict::Error(_)));
    let skipped = count(|v| matches!(v, CaseVerdict::NotJudged(_)));
    let time: f64 = results.iter().map(|r| r.time_s).sum();
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x += &format!(
        "<testsuites name=\"omnifuzz\" tests=\"{}\" failures=\"{failures}\" errors=\"{errors}\" time=\"{time:.3}\">\n",
        results.len()
    );
    x += &format!(
        "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{failures}\" errors=\"{errors}\" skipped=\"{skipped}\" time=\"{time:.3}\">\n",
        escape(suite),
        results.len()
    );
    for r in results {
        x += &format!(
            "    <testcase classname=\"{}\" name=\"{}\" time=\"{:.3}\">\n",
            escape(suite),
            escape(&r.name),
            r.time_s
        );
        match &r.verdict {
            CaseVerdict::Passed(digest) => {
                x += &format!(
                    "      <system-out>{}: {}</system-out>\n",
                    escape(&r.out.display().to_string()),
                    escape(digest)
                );
            }
            CaseVerdict::NotJudged(why) => {
                x += &format!("      <skipped message=\"{}\"/>\n", escape(&why.join("; ")));
            }
            CaseVerdict::Failed(why) => {
                x += &format!(
                    "      <failure message=\"{}\" type=\"criteria\">{}</failure>\n",
                    escape(&why.join("; ")),
                    escape(&format!("{}\nrun directory: {}", why.join("\n"), r.out.display()))
                );
            }
            CaseVerdict::Error(e) => {
                let first = e.lines().next().unwrap_or("");
                x += &format!(
                    "      <error message=\"{}\" type=\"run\">{}</error>\n",
                    escape(first),
                    escape(e)
                );
            }
        }
        x += "    </testcase>\n";
    }
    x += "  </testsuite>\n</testsuites>\n";
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_with_characters_xml_has_no_place_for_still_gives_a_readable_document() {
        // U+FFFE in a case name made the whole file unreadable to an XML parser.
        let e = escape("a\u{FFFE}b\u{FFFF}c\u{1}d<\u{10FFFF}");
        assert_eq!(e, "a\u{FFFD}b\u{FFFD}c?d&lt;\u{10FFFF}");
        assert!(
            e.chars()
                .all(|c| matches!(c as u32, 0x9 | 0xA | 0xD | 0x20..=0xD7FF | 0xE000..=0xFFFD | 0x10000..))
        );
    }
}

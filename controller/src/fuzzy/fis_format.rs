//! MATLAB's `.fis` text format, read and written.
//!
//! A file is a sequence of sections — `[System]`, `[Input1]`…`[InputN]`,
//! `[Output1]`…`[OutputM]`, `[Rules]` — of `Key=Value` lines; values are quoted strings
//! (`'min'`), numbers, or bracketed vectors (`[0 10]`). A term is
//! `MF1='name':'trimf',[a b c]`, a rule `1 2 0, 3 (1) : 1` (input term indices, output
//! term indices, weight, connective 1 = AND / 2 = OR; 0 = don't care, negative = NOT).
//!
//! Reading is strict: anything the engine would have to guess about — a missing or
//! repeated section or key, an unknown key or method, a count that does not match, a
//! term or variable a rule names that does not exist, a duplicate name — is a
//! [`FisParseError`] naming the source, the 1-based line and the reason. Writing emits
//! numbers in Rust's shortest round-trip form, so `read(write(fis)) == fis` exactly.
//!
//! ```
//! use omnifuzz_controller::fuzzy::Fis;
//!
//! let err = Fis::from_fis_str("[System]\nName='x'\nType='sugeno'\n", "demo.fis").unwrap_err();
//! assert_eq!(err.line, 3);
//! assert!(err.to_string().starts_with("demo.fis:3: "));
//! ```

use std::fmt::Write as _;
use std::path::Path;

use super::membership::MembershipFunction;
use super::spec::{
    Aggregation, AndMethod, Connective, Defuzzification, FisSpec, Implication, MAX_INPUTS, MAX_NAME,
    MAX_OUTPUTS, MAX_RULES, MAX_TERMS, Name, OrMethod, Rule, Term, Variable,
};
use super::system::Fis;

/// A `.fis` file that could not be read: where and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{source_name}:{line}: {reason}")]
pub struct FisParseError {
    /// The file name (or whatever name the caller gave the text).
    pub source_name: String,
    /// 1-based line number; for something missing, the line that promised it.
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

/// Why a `.fis` file could not be loaded from disk.
#[derive(Debug, thiserror::Error)]
pub enum FisLoadError {
    /// The file could not be read.
    #[error("cannot read {path}")]
    Io {
        /// The file.
        path: String,
        /// The OS's reason.
        source: std::io::Error,
    },
    /// The file is not a valid `.fis`.
    #[error(transparent)]
    Parse(#[from] FisParseError),
}

struct Entry<'a> {
    key: &'a str,
    value: &'a str,
    line: usize,
}

struct Section<'a> {
    name: &'a str,
    line: usize,
    entries: Vec<Entry<'a>>,
}

struct Parser<'a> {
    source: &'a str,
}

impl Parser<'_> {
    fn err(&self, line: usize, reason: impl Into<String>) -> FisParseError {
        FisParseError { source_name: self.source.to_string(), line, reason: reason.into() }
    }
}

impl<'a> Section<'a> {
    fn get(&self, p: &Parser, key: &str) -> Result<&Entry<'a>, FisParseError> {
        self.entries
            .iter()
            .find(|e| e.key == key)
            .ok_or_else(|| p.err(self.line, format!("section [{}] has no {key}=", self.name)))
    }
}

fn unquote<'a>(p: &Parser, e: &Entry<'a>) -> Result<&'a str, FisParseError> {
    let v = e.value.trim();
    if v.len() >= 2 && v.starts_with('\'') && v.ends_with('\'') {
        Ok(&v[1..v.len() - 1])
    } else {
        Err(p.err(e.line, format!("{} must be a quoted string like '...', got {v}", e.key)))
    }
}

fn name(p: &Parser, line: usize, what: &str, s: &str) -> Result<Name, FisParseError> {
    if s.trim().is_empty() {
        return Err(p.err(line, format!("{what} name is empty")));
    }
    if s.contains('\'') {
        return Err(p.err(line, format!("{what} name '{s}' contains a quote")));
    }
    Name::try_from(s).map_err(|_| p.err(line, format!("{what} name '{s}' is longer than {MAX_NAME} bytes")))
}

fn number(p: &Parser, line: usize, what: &str, s: &str) -> Result<f64, FisParseError> {
    let v: f64 =
        s.trim().parse().map_err(|_| p.err(line, format!("{what}: '{}' is not a number", s.trim())))?;
    if !v.is_finite() {
        return Err(p.err(line, format!("{what}: {v} is not finite")));
    }
    Ok(v)
}

fn count(p: &Parser, e: &Entry, max: usize) -> Result<usize, FisParseError> {
    let n: usize =
        e.value.trim().parse().map_err(|_| {
            p.err(e.line, format!("{} must be a whole number, got {}", e.key, e.value.trim()))
        })?;
    if n > max {
        return Err(p.err(e.line, format!("{}={n} exceeds this engine's limit of {max}", e.key)));
    }
    Ok(n)
}

fn vector(p: &Parser, line: usize, what: &str, s: &str) -> Result<Vec<f64>, FisParseError> {
    let s = s.trim();
    let inner = s
        .strip_prefix('[')
        .and_then(|r| r.strip_suffix(']'))
        .ok_or_else(|| p.err(line, format!("{what} must be a vector like [a b], got {s}")))?;
    inner
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| number(p, line, what, t))
        .collect()
}

fn method<T>(
    p: &Parser,
    sys: &Section,
    key: &str,
    parse: fn(&str) -> Option<T>,
    names: &[&str],
) -> Result<T, FisParseError> {
    let e = sys.get(p, key)?;
    let v = unquote(p, e)?;
    parse(v).ok_or_else(|| {
        p.err(e.line, format!("{key}='{v}' is not supported (choose one of: {})", names.join(", ")))
    })
}

fn split_sections<'a>(p: &Parser, text: &'a str) -> Result<Vec<Section<'a>>, FisParseError> {
    let mut sections: Vec<Section<'a>> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim();
        if l.is_empty() {
            continue;
        }
        if let Some(rest) = l.strip_prefix('[')
            && let Some(n) = rest.strip_suffix(']')
            && !n.is_empty()
            && n.chars().all(|c| c.is_ascii_alphanumeric())
        {
            if let Some(prev) = sections.iter().find(|s| s.name == n) {
                return Err(p.err(line, format!("section [{n}] repeated (first at line {})", prev.line)));
            }
            sections.push(Section { name: n, line, entries: Vec::new() });
            continue;
        }
        let Some(sec) = sections.last_mut() else {
            return Err(p.err(line, "text before the first section; a .fis file starts with [System]"));
        };
        if sec.name == "Rules" {
            sec.entries.push(Entry { key: "", value: l, line });
            continue;
        }
        let Some((k, v)) = l.split_once('=') else {
            return Err(p.err(line, format!("expected Key=Value, got '{l}'")));
        };
        let k = k.trim();
        if let Some(prev) = sec.entries.iter().find(|e| e.key == k) {
            return Err(p.err(line, format!("{k} repeated in [{}] (first at line {})", sec.name, prev.line)));
        }
        sec.entries.push(Entry { key: k, value: v.trim(), line });
    }
    Ok(sections)
}

fn reject_unknown(p: &Parser, sec: &Section, known: &[&str]) -> Result<(), FisParseError> {
    for e in &sec.entries {
        let is_mf = e.key.strip_prefix("MF").is_some_and(|n| n.parse::<usize>().is_ok());
        let allowed = known.contains(&e.key) || (is_mf && sec.name != "System");
        if !allowed {
            return Err(p.err(e.line, format!("unknown key {} in [{}]", e.key, sec.name)));
        }
    }
    Ok(())
}

fn variable(p: &Parser, sec: &Section, taken: &[Variable]) -> Result<Variable, FisParseError> {
    reject_unknown(p, sec, &["Name", "Range", "NumMFs"])?;
    let ne = sec.get(p, "Name")?;
    let var_name = name(p, ne.line, "variable", unquote(p, ne)?)?;
    if let Some(_dup) = taken.iter().find(|v| v.name == var_name) {
        return Err(p.err(ne.line, format!("duplicate variable name '{var_name}'")));
    }
    let re = sec.get(p, "Range")?;
    let r = vector(p, re.line, "Range", re.value)?;
    if r.len() != 2 {
        return Err(p.err(re.line, format!("Range needs 2 numbers [min max], got {}", r.len())));
    }
    if r[0] >= r[1] {
        return Err(p.err(re.line, format!("Range=[{} {}]: min must be less than max", r[0], r[1])));
    }
    if !(r[1] - r[0]).is_finite() {
        return Err(p.err(re.line, format!("Range=[{} {}]: its width overflows a number", r[0], r[1])));
    }
    let ce = sec.get(p, "NumMFs")?;
    let n = count(p, ce, MAX_TERMS)?;
    if n == 0 {
        return Err(p.err(ce.line, "NumMFs must be at least 1"));
    }
    let mut terms: heapless::Vec<Term, MAX_TERMS> = heapless::Vec::new();
    for k in 1..=n {
        let key = format!("MF{k}");
        let e = sec
            .entries
            .iter()
            .find(|e| e.key == key)
            .ok_or_else(|| p.err(ce.line, format!("NumMFs={n} but [{}] has no {key}=", sec.name)))?;
        // 'name':'type',[params]
        let (lhs, params) = e
            .value
            .split_once(',')
            .ok_or_else(|| p.err(e.line, format!("{key} must look like 'name':'type',[params]")))?;
        let (tn, tt) = lhs
            .split_once(':')
            .ok_or_else(|| p.err(e.line, format!("{key} must look like 'name':'type',[params]")))?;
        let (Some(tn), Some(tt)) = (quoted(tn), quoted(tt)) else {
            return Err(p.err(e.line, format!("{key}: term name and type must be quoted")));
        };
        let term_name = name(p, e.line, "term", tn)?;
        if terms.iter().any(|t| t.name == term_name) {
            return Err(p.err(e.line, format!("duplicate term name '{term_name}' in '{var_name}'")));
        }
        let pv = vector(p, e.line, &key, params)?;
        let mf = MembershipFunction::new(tt, &pv).map_err(|why| p.err(e.line, format!("{key}: {why}")))?;
        let _ = terms.push(Term { name: term_name, mf });
    }
    for e in &sec.entries {
        if let Some(k) = e.key.strip_prefix("MF").and_then(|n| n.parse::<usize>().ok())
            && (k == 0 || k > n)
        {
            return Err(p.err(e.line, format!("{} but NumMFs={n}", e.key)));
        }
    }
    Ok(Variable { name: var_name, range: (r[0], r[1]), terms })
}

fn quoted(s: &str) -> Option<&str> {
    let s = s.trim();
    (s.len() >= 2 && s.starts_with('\'') && s.ends_with('\'')).then(|| &s[1..s.len() - 1])
}

fn term_index(p: &Parser, line: usize, tok: &str, var: &Variable, what: &str) -> Result<i8, FisParseError> {
    let v: i64 =
        tok.parse().map_err(|_| p.err(line, format!("rule: '{tok}' is not a term index (an integer)")))?;
    if v.unsigned_abs() as usize > var.terms.len() {
        return Err(
            p.err(line, format!("rule: {what} '{}' has {} terms, no term {v}", var.name, var.terms.len()))
        );
    }
    Ok(v as i8)
}

fn rule(p: &Parser, e: &Entry, ins: &[Variable], outs: &[Variable]) -> Result<Rule, FisParseError> {
    let line = e.line;
    let shape = "a rule looks like '1 2 0, 3 (1) : 1'";
    let (body, conn) =
        e.value.rsplit_once(':').ok_or_else(|| p.err(line, format!("rule: no ':' ({shape})")))?;
    let connective = match conn.trim() {
        "1" => Connective::And,
        "2" => Connective::Or,
        other => {
            return Err(p.err(line, format!("rule: connective must be 1 (AND) or 2 (OR), got '{other}'")));
        }
    };
    let (terms, weight) =
        body.split_once('(').ok_or_else(|| p.err(line, format!("rule: no '(weight)' ({shape})")))?;
    let weight = weight
        .trim()
        .strip_suffix(')')
        .ok_or_else(|| p.err(line, format!("rule: weight must be closed by ')' ({shape})")))?;
    let weight = number(p, line, "rule weight", weight)?;
    if !(0.0..=1.0).contains(&weight) {
        return Err(p.err(line, format!("rule weight {weight} is outside [0, 1]")));
    }
    let (ante, cons) = terms.split_once(',').ok_or_else(|| p.err(line, format!("rule: no ',' ({shape})")))?;
    let ante: Vec<&str> = ante.split_whitespace().collect();
    let cons: Vec<&str> =
        cons.split(|c: char| c.is_whitespace() || c == ',').filter(|t| !t.is_empty()).collect();
    if ante.len() != ins.len() {
        return Err(p.err(
            line,
            format!("rule has {} input indices, the system has {} inputs", ante.len(), ins.len()),
        ));
    }
    if cons.len() != outs.len() {
        return Err(p.err(
            line,
            format!("rule has {} output indices, the system has {} outputs", cons.len(), outs.len()),
        ));
    }
    let mut antecedent = heapless::Vec::new();
    for (tok, var) in ante.iter().zip(ins) {
        let _ = antecedent.push(term_index(p, line, tok, var, "input")?);
    }
    let mut consequent = heapless::Vec::new();
    for (tok, var) in cons.iter().zip(outs) {
        let _ = consequent.push(term_index(p, line, tok, var, "output")?);
    }
    if antecedent.iter().all(|&i| i == 0) {
        return Err(p.err(line, "rule has no condition (every input index is 0)"));
    }
    if consequent.iter().all(|&i| i == 0) {
        return Err(p.err(line, "rule has no conclusion (every output index is 0)"));
    }
    Ok(Rule { antecedent, consequent, weight, connective })
}

impl Fis {
    /// Parses `.fis` text; `source_name` is what errors call it (usually the file name).
    pub fn from_fis_str(text: &str, source_name: &str) -> Result<Fis, FisParseError> {
        let p = Parser { source: source_name };
        let sections = split_sections(&p, text)?;
        let last_line = text.lines().count().max(1);
        let find = |n: &str| sections.iter().find(|s| s.name == n);
        let sys = find("System").ok_or_else(|| p.err(1, "missing [System] section"))?;
        reject_unknown(
            &p,
            sys,
            &[
                "Name",
                "Type",
                "Version",
                "NumInputs",
                "NumOutputs",
                "NumRules",
                "AndMethod",
                "OrMethod",
                "ImpMethod",
                "AggMethod",
                "DefuzzMethod",
            ],
        )?;
        let ne = sys.get(&p, "Name")?;
        let sys_name = name(&p, ne.line, "system", unquote(&p, ne)?)?;
        let te = sys.get(&p, "Type")?;
        let ty = unquote(&p, te)?;
        if ty != "mamdani" {
            return Err(p.err(
                te.line,
                format!("Type='{ty}' is not supported: this engine runs Mamdani systems only"),
            ));
        }
        let ni_e = sys.get(&p, "NumInputs")?;
        let ni = count(&p, ni_e, MAX_INPUTS)?;
        let no_e = sys.get(&p, "NumOutputs")?;
        let no = count(&p, no_e, MAX_OUTPUTS)?;
        if ni == 0 {
            return Err(p.err(ni_e.line, "NumInputs must be at least 1"));
        }
        if no == 0 {
            return Err(p.err(no_e.line, "NumOutputs must be at least 1"));
        }
        let nr_e = sys.get(&p, "NumRules")?;
        let nr = count(&p, nr_e, MAX_RULES)?;
        let and_method = method(&p, sys, "AndMethod", AndMethod::from_fis_name, AndMethod::NAMES)?;
        let or_method = method(&p, sys, "OrMethod", OrMethod::from_fis_name, OrMethod::NAMES)?;
        let implication = method(&p, sys, "ImpMethod", Implication::from_fis_name, Implication::NAMES)?;
        let aggregation = method(&p, sys, "AggMethod", Aggregation::from_fis_name, Aggregation::NAMES)?;
        let defuzzification =
            method(&p, sys, "DefuzzMethod", Defuzzification::from_fis_name, Defuzzification::NAMES)?;

        for s in &sections {
            let known = s.name == "System"
                || s.name == "Rules"
                || s.name
                    .strip_prefix("Input")
                    .and_then(|n| n.parse::<usize>().ok())
                    .is_some_and(|k| k >= 1 && k <= ni)
                || s.name
                    .strip_prefix("Output")
                    .and_then(|n| n.parse::<usize>().ok())
                    .is_some_and(|k| k >= 1 && k <= no);
            if !known {
                return Err(p.err(
                    s.line,
                    format!("unexpected section [{}] (NumInputs={ni}, NumOutputs={no})", s.name),
                ));
            }
        }

        let mut all: Vec<Variable> = Vec::new();
        let mut inputs = heapless::Vec::new();
        for k in 1..=ni {
            let sec = find(&format!("Input{k}")).ok_or_else(|| {
                p.err(ni_e.line, format!("NumInputs={ni} but there is no [Input{k}] section"))
            })?;
            let v = variable(&p, sec, &all)?;
            all.push(v.clone());
            let _ = inputs.push(v);
        }
        let mut outputs = heapless::Vec::new();
        for k in 1..=no {
            let sec = find(&format!("Output{k}")).ok_or_else(|| {
                p.err(no_e.line, format!("NumOutputs={no} but there is no [Output{k}] section"))
            })?;
            let v = variable(&p, sec, &all)?;
            all.push(v.clone());
            let _ = outputs.push(v);
        }

        let rules_sec = find("Rules").ok_or_else(|| p.err(last_line, "missing [Rules] section"))?;
        if rules_sec.entries.len() != nr {
            return Err(p.err(
                nr_e.line,
                format!(
                    "NumRules={nr} but [Rules] (line {}) has {} rules",
                    rules_sec.line,
                    rules_sec.entries.len()
                ),
            ));
        }
        let mut rules = heapless::Vec::new();
        for e in &rules_sec.entries {
            let _ = rules.push(rule(&p, e, &inputs, &outputs)?);
        }
        let spec = FisSpec {
            name: sys_name,
            and_method,
            or_method,
            implication,
            aggregation,
            defuzzification,
            inputs,
            outputs,
            rules,
        };
        // The checks above are a superset of compile's; a failure here names the [Rules] line.
        Fis::compile(spec).map_err(|e| p.err(rules_sec.line, e.to_string()))
    }

    /// Reads and parses a `.fis` file; errors name the path.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Fis, FisLoadError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| FisLoadError::Io { path: path.display().to_string(), source })?;
        Ok(Fis::from_fis_str(&text, &path.display().to_string())?)
    }

    /// Writes the system in MATLAB's `.fis` format.
    pub fn to_fis_string(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "[System]");
        let _ = writeln!(s, "Name='{}'", self.name);
        let _ = writeln!(s, "Type='mamdani'");
        let _ = writeln!(s, "Version=2.0");
        let _ = writeln!(s, "NumInputs={}", self.inputs.len());
        let _ = writeln!(s, "NumOutputs={}", self.outputs.len());
        let _ = writeln!(s, "NumRules={}", self.rules.len());
        let _ = writeln!(s, "AndMethod='{}'", self.and_method.fis_name());
        let _ = writeln!(s, "OrMethod='{}'", self.or_method.fis_name());
        let _ = writeln!(s, "ImpMethod='{}'", self.implication.fis_name());
        let _ = writeln!(s, "AggMethod='{}'", self.aggregation.fis_name());
        let _ = writeln!(s, "DefuzzMethod='{}'", self.defuzzification.fis_name());
        let sections = self
            .inputs
            .iter()
            .enumerate()
            .map(|(i, v)| (format!("Input{}", i + 1), v))
            .chain(self.outputs.iter().enumerate().map(|(i, v)| (format!("Output{}", i + 1), v)));
        for (title, v) in sections {
            let _ = writeln!(s, "\n[{title}]");
            let _ = writeln!(s, "Name='{}'", v.name);
            let _ = writeln!(s, "Range=[{} {}]", v.range.0, v.range.1);
            let _ = writeln!(s, "NumMFs={}", v.terms.len());
            for (k, t) in v.terms.iter().enumerate() {
                let params: Vec<String> = t.mf.params().iter().map(|p| p.to_string()).collect();
                let _ = writeln!(s, "MF{}='{}':'{}',[{}]", k + 1, t.name, t.mf.kind(), params.join(" "));
            }
        }
        let _ = writeln!(s, "\n[Rules]");
        for r in &self.rules {
            let idx = |v: &[i8]| v.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(" ");
            let conn = match r.connective {
                Connective::And => 1,
                Connective::Or => 2,
            };
            let _ = writeln!(s, "{}, {} ({}) : {}", idx(&r.antecedent), idx(&r.consequent), r.weight, conn);
        }
        s
    }
}

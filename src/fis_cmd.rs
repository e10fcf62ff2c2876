//! `omnifuzz fis eval` and `fis show`: evaluating a FIS on rows of numbers, and describing
//! it in words.

use std::fmt::Write as _;
use std::io::{BufRead, Write};
use std::path::Path;

use anyhow::{Context, bail};
use omnifuzz_common::scenario::FisRef;
use omnifuzz_controller::fuzzy::{Connective, Fis};

/// Loads a `.fis` file, or the built-in system `path` names where there is no such file
/// (`angle`, `builtin:angle`, or `fis/angle.fis` outside a clone: the systems travel inside
/// the binary); the error names the file, line and reason.
pub fn load(path: &Path) -> anyhow::Result<Fis> {
    match omnifuzz_launcher::catalog::fis_arg(path)? {
        FisRef::File(file) => Ok(Fis::from_file(file)?),
        FisRef::Builtin(name) => {
            let text = omnifuzz_controller::systems::builtin(&name).context("a built-in system vanished")?;
            Ok(Fis::from_fis_str(text, &format!("{}{name}", FisRef::BUILTIN_PREFIX))?)
        }
    }
}

/// Reads rows of inputs from `input` and writes one row of outputs per row to `output`.
pub fn eval(path: &Path, input: impl BufRead, output: impl Write) -> anyhow::Result<()> {
    let fis = load(path)?;
    let mut out = std::io::BufWriter::new(output);
    let mut values = Vec::with_capacity(fis.num_inputs());
    let mut results = vec![0.0; fis.num_outputs()];
    for (i, line) in input.lines().enumerate() {
        let n = i + 1;
        let line = line.with_context(|| format!("stdin line {n}: cannot read"))?;
        if line.trim().is_empty() {
            continue;
        }
        values.clear();
        for tok in line.split_whitespace() {
            let v: f64 =
                tok.parse().map_err(|_| anyhow::anyhow!("stdin line {n}: '{tok}' is not a number"))?;
            values.push(v);
        }
        if values.len() != fis.num_inputs() {
            bail!(
                "stdin line {n}: {} values, but {} has {} inputs ({})",
                values.len(),
                path.display(),
                fis.num_inputs(),
                fis.inputs.iter().map(|v| v.name.as_str()).collect::<Vec<_>>().join(", ")
            );
        }
        let report =
            fis.evaluate(&values, &mut results).map_err(|e| anyhow::anyhow!("stdin line {n}: {e}"))?;
        if report.any_defaulted() {
            tracing::warn!("stdin line {n}: no rule fired; output set to the range midpoint");
        }
        let row: Vec<String> = results.iter().map(|v| v.to_string()).collect();
        match writeln!(out, "{}", row.join(" ")) {
            // The reader went away (`| head`): nothing more is wanted.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
            r => r.context("cannot write to standard output")?,
        }
    }
    match out.flush() {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("cannot write to standard output"),
    }
}

/// A readable summary of a system: methods, variables with their terms, rules in words.
pub fn describe(fis: &Fis) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "system '{}' (mamdani): AND={} OR={} implication={} aggregation={} defuzzification={}",
        fis.name,
        fis.and_method.fis_name(),
        fis.or_method.fis_name(),
        fis.implication.fis_name(),
        fis.aggregation.fis_name(),
        fis.defuzzification.fis_name()
    );
    let _ = match fis.no_kernel() {
        None => writeln!(s, "evaluation: the closed-form kernel"),
        Some(why) => writeln!(s, "evaluation: the general path ({why})"),
    };
    for (title, vars) in [("inputs", &fis.inputs[..]), ("outputs", &fis.outputs[..])] {
        let _ = writeln!(s, "{title}:");
        for v in vars {
            let _ = writeln!(s, "  {} in [{}, {}]", v.name, v.range.0, v.range.1);
            for t in &v.terms {
                let _ = writeln!(s, "    {:<6} {}", t.name, t.mf);
            }
        }
    }
    let _ = writeln!(s, "rules ({}):", fis.rules.len());
    for (k, r) in fis.rules.iter().enumerate() {
        let clause = |idx: i8, v: &omnifuzz_controller::fuzzy::Variable| {
            let t = &v.terms[idx.unsigned_abs() as usize - 1].name;
            if idx < 0 { format!("{} is not {t}", v.name) } else { format!("{} is {t}", v.name) }
        };
        let joiner = match r.connective {
            Connective::And => " AND ",
            Connective::Or => " OR ",
        };
        let clauses = |idx: &[i8], vars: &[omnifuzz_controller::fuzzy::Variable]| -> Vec<String> {
            idx.iter().zip(vars).filter(|(i, _)| **i != 0).map(|(&i, v)| clause(i, v)).collect()
        };
        let (ifs, thens) = (clauses(&r.antecedent, &fis.inputs), clauses(&r.consequent, &fis.outputs));
        let _ = write!(s, "  {:>3}. IF {} THEN {}", k + 1, ifs.join(joiner), thens.join(", "));
        if r.weight != 1.0 {
            let _ = write!(s, " (weight {})", r.weight);
        }
        let _ = writeln!(s);
    }
    s
}

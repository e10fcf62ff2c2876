//! Helpers shared by the fuzzy-engine tests: the shipped files, a random FIS generator and
//! an independent, deliberately naive Mamdani reference.

#![allow(dead_code)]

use omnifuzz_controller::fuzzy::{Aggregation, AndMethod, Connective, Fis, Implication, OrMethod};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const SHIPPED: [&str; 6] =
    ["force.fis", "force-v1.fis", "angle.fis", "angle-paper.fis", "angle-swapped.fis", "angle-v1.fis"];

pub fn shipped_path(name: &str) -> String {
    format!("{}/../fis/{name}", env!("CARGO_MANIFEST_DIR"))
}

pub fn shipped(name: &str) -> Fis {
    Fis::from_file(shipped_path(name)).unwrap()
}

pub fn shipped_text(name: &str) -> String {
    std::fs::read_to_string(shipped_path(name)).unwrap()
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A random input row, spilling 20% past each range so clamping is exercised.
pub fn random_inputs(fis: &Fis, r: &mut ChaCha8Rng) -> Vec<f64> {
    fis.inputs
        .iter()
        .map(|v| {
            let span = v.range.1 - v.range.0;
            r.random_range(v.range.0 - 0.2 * span..v.range.1 + 0.2 * span)
        })
        .collect()
}

/// Firing strength of every rule (times its weight), computed from the definitions.
pub fn reference_strengths(fis: &Fis, inputs: &[f64]) -> Vec<f64> {
    fis.rules
        .iter()
        .map(|rule| {
            let mut degrees = Vec::new();
            for (i, &idx) in rule.antecedent.iter().enumerate() {
                if idx == 0 {
                    continue;
                }
                let v = &fis.inputs[i];
                let x = inputs[i].max(v.range.0).min(v.range.1);
                let mu = v.terms[idx.unsigned_abs() as usize - 1].mf.eval(x);
                degrees.push(if idx < 0 { 1.0 - mu } else { mu });
            }
            let first = degrees[0];
            let combined = degrees[1..].iter().fold(first, |a, &m| match rule.connective {
                Connective::And => match fis.and_method {
                    AndMethod::Min => a.min(m),
                    AndMethod::Prod => a * m,
                },
                Connective::Or => match fis.or_method {
                    OrMethod::Max => a.max(m),
                    OrMethod::Probor => a + m - a * m,
                },
            });
            combined * rule.weight
        })
        .collect()
}

/// The aggregated output set of output `o` at `y`.
pub fn reference_mu(fis: &Fis, strengths: &[f64], o: usize, y: f64) -> f64 {
    let var = &fis.outputs[o];
    let mut acc = 0.0f64;
    for (rule, &w) in fis.rules.iter().zip(strengths) {
        let idx = rule.consequent[o];
        if idx == 0 || w <= 0.0 {
            continue;
        }
        let mu = var.terms[idx.unsigned_abs() as usize - 1].mf.eval(y);
        let mu = if idx < 0 { 1.0 - mu } else { mu };
        let v = match fis.implication {
            Implication::Min => w.min(mu),
            Implication::Prod => w * mu,
        };
        acc = match fis.aggregation {
            Aggregation::Max => acc.max(v),
            Aggregation::Sum => acc + v,
            Aggregation::Probor => acc + v - acc * v,
        };
    }
    acc
}

/// Centroid by the midpoint rule on `n` cells; `None` if the set is empty.
pub fn sampled_centroid(fis: &Fis, inputs: &[f64], o: usize, n: usize) -> Option<f64> {
    let s = reference_strengths(fis, inputs);
    let (lo, hi) = fis.outputs[o].range;
    let h = (hi - lo) / n as f64;
    let (mut area, mut moment) = (0.0, 0.0);
    for i in 0..n {
        let y = lo + (i as f64 + 0.5) * h;
        let m = reference_mu(fis, &s, o, y);
        area += m;
        moment += m * y;
    }
    (area > 0.0).then(|| moment / area)
}

/// Writes a random Mamdani system with piecewise-linear output sets (and, if `smooth`,
/// Gaussian/bell/sigmoid input sets) as `.fis` text.
pub fn random_fis_text(r: &mut ChaCha8Rng, imp: &str, agg: &str, smooth_outputs: bool) -> String {
    let ni = r.random_range(1..=3usize);
    let terms_in: Vec<usize> = (0..ni).map(|_| r.random_range(2..=5usize)).collect();
    let terms_out = r.random_range(2..=6usize);
    let nr = r.random_range(2..=20usize);
    let mut s = format!(
        "[System]\nName='rand'\nType='mamdani'\nVersion=2.0\nNumInputs={ni}\nNumOutputs=1\nNumRules={nr}\n\
         AndMethod='{}'\nOrMethod='{}'\nImpMethod='{imp}'\nAggMethod='{agg}'\nDefuzzMethod='centroid'\n",
        if r.random_bool(0.5) { "min" } else { "prod" },
        if r.random_bool(0.5) { "max" } else { "probor" },
    );
    let pl = |r: &mut ChaCha8Rng, lo: f64, hi: f64| -> String {
        let span = hi - lo;
        let mut p: Vec<f64> = (0..4).map(|_| r.random_range(lo - 0.1 * span..hi + 0.1 * span)).collect();
        p.sort_by(f64::total_cmp);
        if r.random_bool(0.5) {
            format!("'trimf',[{} {} {}]", p[0], p[1], p[3])
        } else {
            format!("'trapmf',[{} {} {} {}]", p[0], p[1], p[2], p[3])
        }
    };
    for (i, &nt) in terms_in.iter().enumerate() {
        s += &format!("\n[Input{}]\nName='in{}'\nRange=[0 1]\nNumMFs={nt}\n", i + 1, i + 1);
        for t in 0..nt {
            let shape = match r.random_range(0..4) {
                0 => format!("'gaussmf',[{} {}]", r.random_range(0.05..0.5), r.random_range(0.0..1.0)),
                1 => format!(
                    "'gbellmf',[{} {} {}]",
                    r.random_range(0.1..0.5),
                    r.random_range(1.0..3.0),
                    r.random_range(0.0..1.0)
                ),
                _ => pl(r, 0.0, 1.0),
            };
            s += &format!("MF{}='t{}':{shape}\n", t + 1, t + 1);
        }
    }
    let (lo, hi) = (r.random_range(-10.0..0.0), r.random_range(0.5..10.0));
    s += &format!("\n[Output1]\nName='out'\nRange=[{lo} {hi}]\nNumMFs={terms_out}\n");
    for t in 0..terms_out {
        let shape = if smooth_outputs && r.random_bool(0.5) {
            format!("'gaussmf',[{} {}]", r.random_range(0.1..0.3) * (hi - lo), r.random_range(lo..hi))
        } else {
            pl(r, lo, hi)
        };
        s += &format!("MF{}='o{}':{shape}\n", t + 1, t + 1);
    }
    s += "\n[Rules]\n";
    for _ in 0..nr {
        let mut ante: Vec<i64> =
            terms_in.iter().map(|&nt| r.random_range(-(nt as i64)..=nt as i64)).collect();
        if ante.iter().all(|&a| a == 0) {
            ante[0] = 1;
        }
        let mut c = r.random_range(-(terms_out as i64)..=terms_out as i64);
        if c == 0 {
            c = 1;
        }
        let ante: Vec<String> = ante.iter().map(|a| a.to_string()).collect();
        let w = if r.random_bool(0.7) { 1.0 } else { r.random_range(0.1..1.0) };
        s += &format!("{}, {c} ({w}) : {}\n", ante.join(" "), if r.random_bool(0.7) { 1 } else { 2 });
    }
    s
}

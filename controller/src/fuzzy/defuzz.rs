//! Implication, aggregation and defuzzification of one output variable.
//!
//! The aggregated output set is walked as a sequence of *linear pieces*
//! `(x0, x1, μ(x0⁺), μ(x1⁻))`, and every defuzzifier is computed from those pieces in
//! closed form. Two sources produce the pieces:
//!
//! * **Exact** — every consequent set is piecewise linear (`trimf`, `trapmf`, or their NOT),
//!   implication is `min` or `prod` and aggregation `max` or `sum`. Then the aggregated set
//!   is itself piecewise linear: between the sets' vertices and the points where a set
//!   crosses its clipping level, every implied set is one straight line, and the upper
//!   envelope of a few lines only breaks where two of them cross. Those points are found,
//!   and each linear piece is integrated analytically. No sampling, no resolution
//!   parameter: the centroid is exact up to floating-point rounding.
//! * **Sampled** — anything else (smooth sets, `probor` aggregation): the set is sampled on
//!   a uniform grid of [`SAMPLED_PANELS`] panels over the range and linear interpolation is
//!   integrated (the trapezoid rule). For a twice-differentiable set the error is
//!   `≤ range · h² · max|μ''| / 12`; for Gaussians no narrower than a tenth of the range that
//!   is below 2·10⁻⁷ of the range. A kink (from clipping) costs `O(h²)` too; only a step
//!   costs `O(h)`. The engine's tests bound it against a 10⁶-point reference.
//!
//! Only the output range is integrated: parts of a set outside the range do not count.

use super::membership::MembershipFunction;
use super::system::{Aggregation, Defuzzification, Implication, MAX_RULES, MAX_TERMS, Variable, Vertices};

/// Panels of the uniform grid used when a set cannot be integrated exactly.
pub const SAMPLED_PANELS: usize = 8192;

/// Most clipping crossings one exact walk can need: two per consequent.
const MAX_CROSSINGS: usize = 2 * MAX_RULES;

/// One rule's (or several merged rules') contribution to an output.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Consequent {
    /// 0-based term index in the output variable.
    pub term: usize,
    /// NOT the term (negative index in the `.fis` rule).
    pub negated: bool,
    /// Firing strength, already multiplied by the rule weight; > 0.
    pub weight: f64,
}

#[inline]
fn implied(mf: &MembershipFunction, c: &Consequent, imp: Implication, x: f64) -> f64 {
    let mu = mf.eval(x);
    let mu = if c.negated { 1.0 - mu } else { mu };
    match imp {
        Implication::Min => c.weight.min(mu),
        Implication::Prod => c.weight * mu,
    }
}

/// Merges consequents that name the same (term, NOT) pair where the algebra allows it:
/// under `max` aggregation `max_r f(w_r, μ) = f(max_r w_r, μ)` for both implications, and
/// under `sum` with `prod` implication `Σ w_r μ = (Σ w_r) μ`. This bounds the walk's work by
/// the number of terms instead of the number of rules.
fn merge(cons: &mut heapless::Vec<Consequent, MAX_RULES>, imp: Implication, agg: Aggregation) {
    let sum = match (agg, imp) {
        (Aggregation::Max, _) => false,
        (Aggregation::Sum, Implication::Prod) => true,
        _ => return,
    };
    let mut acc = [0.0f64; 2 * MAX_TERMS];
    for c in cons.iter() {
        let slot = &mut acc[2 * c.term + c.negated as usize];
        *slot = if sum { *slot + c.weight } else { slot.max(c.weight) };
    }
    cons.clear();
    for (slot, &w) in acc.iter().enumerate() {
        if w > 0.0 {
            let _ = cons.push(Consequent { term: slot / 2, negated: slot % 2 == 1, weight: w });
        }
    }
}

/// Defuzzifies one output; `None` when no rule fired for it or its set has no area (or
/// no positive maximum) inside the range.
pub(crate) fn defuzzify(
    var: &Variable,
    vertices: &Vertices,
    cons: &mut heapless::Vec<Consequent, MAX_RULES>,
    imp: Implication,
    agg: Aggregation,
    method: Defuzzification,
) -> Option<f64> {
    if cons.is_empty() {
        return None;
    }
    merge(cons, imp, agg);
    let exact = matches!(agg, Aggregation::Max | Aggregation::Sum)
        && cons.iter().all(|c| var.terms[c.term].mf.is_piecewise_linear());
    let walk = |f: &mut dyn FnMut(f64, f64, f64, f64)| {
        if exact {
            walk_exact(var, vertices, cons, imp, agg, f)
        } else {
            walk_sampled(var, cons, imp, agg, f)
        }
    };
    match method {
        Defuzzification::Centroid => {
            let (mut area, mut moment) = (0.0, 0.0);
            walk(&mut |x0, x1, m0, m1| {
                let h = x1 - x0;
                area += 0.5 * h * (m0 + m1);
                moment += h / 6.0 * (m0 * (2.0 * x0 + x1) + m1 * (x0 + 2.0 * x1));
            });
            (area > f64::MIN_POSITIVE).then(|| (moment / area).clamp(var.range.0, var.range.1))
        }
        Defuzzification::Bisector => {
            let mut total = 0.0;
            walk(&mut |x0, x1, m0, m1| total += 0.5 * (x1 - x0) * (m0 + m1));
            if total <= f64::MIN_POSITIVE {
                return None;
            }
            let half = 0.5 * total;
            let mut acc = 0.0;
            let mut found: Option<f64> = None;
            walk(&mut |x0, x1, m0, m1| {
                if found.is_some() {
                    return;
                }
                let h = x1 - x0;
                let a = 0.5 * h * (m0 + m1);
                if acc + a >= half && a > 0.0 {
                    // Area from x0 to x0+s is m0·s + k·s² with k = (m1-m0)/(2h); solve for
                    // the remainder r in the cancellation-free form.
                    let r = half - acc;
                    let k = (m1 - m0) / (2.0 * h);
                    let disc = (m0 * m0 + 4.0 * k * r).max(0.0);
                    let s = 2.0 * r / (m0 + disc.sqrt());
                    found = Some((x0 + s.clamp(0.0, h)).min(x1));
                }
                acc += a;
            });
            Some(found.unwrap_or(var.range.1))
        }
        Defuzzification::MeanOfMaximum
        | Defuzzification::SmallestOfMaximum
        | Defuzzification::LargestOfMaximum => {
            let mut top = 0.0f64;
            walk(&mut |_, _, m0, m1| top = top.max(m0).max(m1));
            if top <= 0.0 {
                return None;
            }
            let tol = 1e-12 + 1e-9 * top;
            let at_top = |m: f64| m >= top - tol;
            let (mut smallest, mut largest) = (f64::INFINITY, f64::NEG_INFINITY);
            let (mut plateau_len, mut plateau_moment) = (0.0, 0.0);
            let (mut points, mut point_sum) = (0usize, 0.0);
            walk(&mut |x0, x1, m0, m1| {
                if at_top(m0) {
                    smallest = smallest.min(x0);
                    largest = largest.max(x0);
                    points += 1;
                    point_sum += x0;
                }
                if at_top(m1) {
                    smallest = smallest.min(x1);
                    largest = largest.max(x1);
                    points += 1;
                    point_sum += x1;
                }
                if at_top(m0) && at_top(m1) {
                    plateau_len += x1 - x0;
                    plateau_moment += (x1 - x0) * 0.5 * (x0 + x1);
                }
            });
            Some(match method {
                Defuzzification::SmallestOfMaximum => smallest,
                Defuzzification::LargestOfMaximum => largest,
                // The centre of the set where μ is maximal: the plateaus' length-weighted
                // centre, or the mean of isolated peak points (MATLAB's sampled mean of
                // the arg-max converges to this).
                _ if plateau_len > 0.0 => plateau_moment / plateau_len,
                _ => point_sum / points as f64,
            })
        }
    }
}

fn aggregate(agg: Aggregation, acc: f64, v: f64) -> f64 {
    match agg {
        Aggregation::Max => acc.max(v),
        Aggregation::Sum => acc + v,
        Aggregation::Probor => acc + v - acc * v,
    }
}

fn walk_sampled(
    var: &Variable,
    cons: &[Consequent],
    imp: Implication,
    agg: Aggregation,
    f: &mut dyn FnMut(f64, f64, f64, f64),
) {
    let (lo, hi) = var.range;
    let value = |x: f64| {
        cons.iter().fold(0.0, |acc, c| aggregate(agg, acc, implied(&var.terms[c.term].mf, c, imp, x)))
    };
    let h = (hi - lo) / SAMPLED_PANELS as f64;
    let mut x0 = lo;
    let mut m0 = value(lo);
    for i in 1..=SAMPLED_PANELS {
        let x1 = if i == SAMPLED_PANELS { hi } else { lo + h * i as f64 };
        let m1 = value(x1);
        f(x0, x1, m0, m1);
        x0 = x1;
        m0 = m1;
    }
}

fn walk_exact(
    var: &Variable,
    vertices: &Vertices,
    cons: &[Consequent],
    imp: Implication,
    agg: Aggregation,
    f: &mut dyn FnMut(f64, f64, f64, f64),
) {
    let (lo, hi) = var.range;
    // Breakpoints: the output terms' vertices (sorted once, at compile time) merged with
    // the points where a term crosses its clipping level (few, sorted here).
    let mut crossings = heapless::Vec::<f64, MAX_CROSSINGS>::new();
    if imp == Implication::Min {
        for c in cons {
            let level = if c.negated { 1.0 - c.weight } else { c.weight };
            let verts = var.terms[c.term].mf.vertices().unwrap_or_default();
            for pair in verts.windows(2) {
                let ((xa, ma), (xb, mb)) = (pair[0], pair[1]);
                if (ma - level) * (mb - level) < 0.0 {
                    let x = xa + (level - ma) / (mb - ma) * (xb - xa);
                    if x > lo && x < hi {
                        let _ = crossings.push(x);
                    }
                }
            }
        }
        crossings.sort_unstable_by(f64::total_cmp);
    }
    let (mut i, mut j) = (0, 0);
    let mut left = lo;
    loop {
        let right = match (vertices.get(i), crossings.get(j)) {
            (Some(&a), Some(&b)) if a <= b => {
                i += 1;
                a
            }
            (_, Some(&b)) => {
                j += 1;
                b
            }
            (Some(&a), None) => {
                i += 1;
                a
            }
            (None, None) => hi,
        };
        if right > left {
            elementary_interval(var, cons, imp, agg, left, right, f);
            left = right;
        }
        if right >= hi {
            break;
        }
    }
}

/// Emits the linear pieces of the aggregated set on an interval where every implied set
/// is a single straight line.
fn elementary_interval(
    var: &Variable,
    cons: &[Consequent],
    imp: Implication,
    agg: Aggregation,
    x0: f64,
    x1: f64,
    f: &mut dyn FnMut(f64, f64, f64, f64),
) {
    const MAX_LINES: usize = 2 * MAX_TERMS;
    let h = x1 - x0;
    // Each implied set is linear on the open interval; evaluating it at two interior
    // points and extrapolating gives its one-sided limits at the ends, which is what the
    // integral needs (a vertical edge at x0 or x1 then costs nothing).
    let (q1, q3) = (x0 + 0.25 * h, x0 + 0.75 * h);
    let mut lines = heapless::Vec::<(f64, f64), MAX_LINES>::new();
    let (mut sum0, mut sum1) = (0.0, 0.0);
    for c in cons {
        let mf = &var.terms[c.term].mf;
        if !c.negated
            && let Some((a, d)) = mf.support()
            && (x1 <= a || x0 >= d)
        {
            continue;
        }
        let v1 = implied(mf, c, imp, q1);
        let v3 = implied(mf, c, imp, q3);
        let (a, b) = ((1.5 * v1 - 0.5 * v3).max(0.0), (1.5 * v3 - 0.5 * v1).max(0.0));
        if agg == Aggregation::Sum {
            sum0 += a;
            sum1 += b;
        } else if lines.push((a, b)).is_err() {
            unreachable!("merged max-consequents are at most two per term");
        }
    }
    if agg == Aggregation::Sum {
        f(x0, x1, sum0, sum1);
        return;
    }
    match lines.len() {
        0 => f(x0, x1, 0.0, 0.0),
        1 => f(x0, x1, lines[0].0, lines[0].1),
        _ => {
            // Upper envelope: linear between the parameters where two lines cross.
            let mut ts = heapless::Vec::<f64, { MAX_LINES * (MAX_LINES - 1) / 2 + 1 }>::new();
            for i in 0..lines.len() {
                for j in i + 1..lines.len() {
                    let d0 = lines[i].0 - lines[j].0;
                    let d1 = lines[i].1 - lines[j].1;
                    if d0 * d1 < 0.0 {
                        let _ = ts.push(d0 / (d0 - d1));
                    }
                }
            }
            ts.sort_unstable_by(f64::total_cmp);
            let env = |t: f64| lines.iter().fold(0.0f64, |m, &(a, b)| m.max(a + (b - a) * t));
            let (mut t_prev, mut m_prev) = (0.0, env(0.0));
            for &t in ts.iter().chain(std::iter::once(&1.0)) {
                if t <= t_prev {
                    continue;
                }
                let m = env(t);
                f(x0 + h * t_prev, x0 + h * t, m_prev, m);
                t_prev = t;
                m_prev = m;
            }
        }
    }
}

//! Implication, aggregation and defuzzification of one output variable.
//!
//! The aggregated output set is walked as a sequence of *linear pieces*
//! `(x0, x1, μ(x0⁺), μ(x1⁻))`, and every defuzzifier is computed from those pieces in
//! closed form. Three sources produce the pieces:
//!
//! * **Polylines** — the usual case: every consequent is a plain (not NOT) `trimf` or
//!   `trapmf`, and aggregation is `max` or `sum`. Each implied set is again a trapezoid
//!   (`Polyline`, corners in closed form), and the walk breaks only at the fired sets' own
//!   corners. The centroid needs no walk at all when no point lies inside three supports:
//!   each trapezoid's moments are closed-form, `sum` adds them, and `max` subtracts the
//!   pairwise overlaps `∫min(fᵢ, fⱼ)` (`overlap_moments`).
//! * **Exact** — every consequent set is piecewise linear (`trimf`, `trapmf`, or their NOT),
//!   the general walk (and `Fis::evaluate_reference`'s, for all of them),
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
use super::spec::{Aggregation, Defuzzification, Implication, MAX_RULES, MAX_TERMS, Variable};

/// Panels of the uniform grid used when a set cannot be integrated exactly.
pub const SAMPLED_PANELS: usize = 8192;

/// Most clipping crossings one exact walk can need: two per consequent.
const MAX_CROSSINGS: usize = 2 * MAX_RULES;

/// Every distinct vertex of an output variable's piecewise-linear terms, sorted.
pub(crate) type Vertices = heapless::Vec<f64, { 4 * MAX_TERMS }>;

/// What the walks need of an output variable, worked out once when a system is compiled.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct OutputGeometry {
    /// Every term's interior vertices, merged (the general exact walk breaks at all of them).
    vertices: Vertices,
    /// Per term, its shape if it is piecewise linear.
    shapes: heapless::Vec<Option<TermShape>, MAX_TERMS>,
}

impl OutputGeometry {
    /// The geometry of an output variable.
    pub fn of(var: &Variable) -> OutputGeometry {
        let mut vertices = Vertices::new();
        let mut shapes = heapless::Vec::new();
        for t in &var.terms {
            for (x, _) in t.mf.vertices().unwrap_or_default() {
                if x > var.range.0 && x < var.range.1 && !vertices.contains(&x) {
                    let _ = vertices.push(x);
                }
            }
            let _ = shapes.push(TermShape::of(&t.mf));
        }
        vertices.sort_unstable_by(f64::total_cmp);
        OutputGeometry { vertices, shapes }
    }
}

/// A piecewise-linear term as the trapezoid `[a b c d]` it is (a triangle has `b = c`),
/// with the slopes of its edges (0 for a vertical edge, which no walk evaluates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TermShape {
    x: [f64; 4],
    rise: f64,
    fall: f64,
}

impl TermShape {
    fn of(mf: &MembershipFunction) -> Option<TermShape> {
        let x = mf.trapezoid()?;
        let rise = if x[1] > x[0] { 1.0 / (x[1] - x[0]) } else { 0.0 };
        let fall = if x[3] > x[2] { -1.0 / (x[3] - x[2]) } else { 0.0 };
        Some(TermShape { x, rise, fall })
    }
}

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

/// How consequents that name the same (term, NOT) pair merge into one, where the algebra
/// allows it: under `max` aggregation `max_r f(w_r, μ) = f(max_r w_r, μ)` for both
/// implications, and under `sum` with `prod` implication `Σ w_r μ = (Σ w_r) μ`. Merging
/// bounds the walk's work by the number of terms instead of the number of rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Merge {
    /// Keep the largest strength.
    Max,
    /// Add the strengths.
    Sum,
}

impl Merge {
    /// The merged strength of `acc` and `w`.
    #[inline]
    pub fn combine(self, acc: f64, w: f64) -> f64 {
        match self {
            Merge::Max => acc.max(w),
            Merge::Sum => acc + w,
        }
    }
}

/// How an implication and aggregation let consequents merge; `None` when they do not.
pub(crate) fn merging(imp: Implication, agg: Aggregation) -> Option<Merge> {
    match (agg, imp) {
        (Aggregation::Max, _) => Some(Merge::Max),
        (Aggregation::Sum, Implication::Prod) => Some(Merge::Sum),
        _ => None,
    }
}

/// Most consequents the polyline walk takes (merged: two per term); more go the general way.
const MAX_POLYLINES: usize = 2 * MAX_TERMS;

/// Defuzzifies one output; `None` when no rule fired for it or its set has no area (or
/// no positive maximum) inside the range. `cons` are merged already where [`merging`]
/// allows. `indexed` lets plain piecewise-linear consequents take the polyline walk, over
/// their own breakpoints only; otherwise the general exact walk runs over every term's.
pub(crate) fn defuzzify(
    var: &Variable,
    geometry: &OutputGeometry,
    cons: &[Consequent],
    imp: Implication,
    agg: Aggregation,
    method: Defuzzification,
    indexed: bool,
) -> Option<f64> {
    if cons.is_empty() {
        return None;
    }
    let shape = |c: &Consequent| geometry.shapes.get(c.term).and_then(Option::as_ref);
    let additive = matches!(agg, Aggregation::Max | Aggregation::Sum);
    // One pass: the polylines, as long as every consequent is a plain piecewise-linear one.
    let mut lines = heapless::Vec::<Polyline, MAX_POLYLINES>::new();
    let mut plain = additive && indexed;
    for c in cons {
        if !plain {
            break;
        }
        match shape(c) {
            Some(s) if !c.negated => plain = lines.push(Polyline::implied(s, c.weight, imp)).is_ok(),
            _ => plain = false,
        }
    }
    if plain {
        if method == Defuzzification::Centroid
            && let Some(moments) = overlap_moments(&lines, var.range, agg)
        {
            return moments.centroid(var.range);
        }
        from_pieces(&Pieces::Polylines { range: var.range, lines: &lines, agg }, var.range, method)
    } else if additive && cons.iter().all(|c| shape(c).is_some()) {
        from_pieces(&Pieces::Exact { var, vertices: &geometry.vertices, cons, imp, agg }, var.range, method)
    } else {
        from_pieces(&Pieces::Sampled { var, cons, imp, agg }, var.range, method)
    }
}

/// A source of the aggregated set's linear pieces `(x0, x1, μ(x0⁺), μ(x1⁻))`, left to right.
enum Pieces<'a> {
    /// The polyline walk (plain piecewise-linear consequents).
    Polylines { range: (f64, f64), lines: &'a [Polyline], agg: Aggregation },
    /// The general exact walk (any piecewise-linear consequents, NOT included).
    Exact {
        var: &'a Variable,
        vertices: &'a Vertices,
        cons: &'a [Consequent],
        imp: Implication,
        agg: Aggregation,
    },
    /// The sampled walk (smooth sets, `probor`).
    Sampled { var: &'a Variable, cons: &'a [Consequent], imp: Implication, agg: Aggregation },
}

impl Pieces<'_> {
    #[inline]
    fn walk(&self, f: &mut impl FnMut(f64, f64, f64, f64)) {
        match *self {
            Pieces::Polylines { range, lines, agg } => walk_polylines(range, lines, agg, f),
            Pieces::Exact { var, vertices, cons, imp, agg } => walk_exact(var, vertices, cons, imp, agg, f),
            Pieces::Sampled { var, cons, imp, agg } => walk_sampled(var, cons, imp, agg, f),
        }
    }
}

/// Every defuzzifier, in closed form over the linear pieces of the aggregated set. The
/// centroid (what the shipped systems use) walks with its accumulation inlined; the others
/// go through one indirect call per piece.
fn from_pieces(pieces: &Pieces<'_>, range: (f64, f64), method: Defuzzification) -> Option<f64> {
    let walk = |f: &mut dyn FnMut(f64, f64, f64, f64)| pieces.walk(&mut |a, b, c, d| f(a, b, c, d));
    match method {
        Defuzzification::Centroid => {
            let mut m = Moments::default();
            pieces.walk(&mut |x0, x1, m0, m1| m.add(x0, x1, m0, m1));
            m.centroid(range)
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
                    let s = 2.0 * r / (m0 + omnifuzz_common::math::sqrt(disc));
                    found = Some((x0 + s.clamp(0.0, h)).min(x1));
                }
                acc += a;
            });
            Some(found.unwrap_or(range.1))
        }
        Defuzzification::MeanOfMaximum
        | Defuzzification::SmallestOfMaximum
        | Defuzzification::LargestOfMaximum => {
            let mut top = 0.0f64;
            walk(&mut |_, _, m0, m1| top = top.max(m0).max(m1));

            if top <= 0.0 {
                return None;
            }
            // Relative only: an absolute floor (it was 1e-12) made every point of a walk a
            // maximum when the top itself is below it (a rule fired at 3·10⁻³³ through the
            // tail of a bell), and then two walks over different breakpoints — the indexed
            // path walks the fired terms' support, the reference the whole range — found
            // different "plateaus". Relative to the top, both find the same peak.
            let tol = 1e-9 * top;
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
        // An implied set never exceeds its strength: the clamp keeps the extrapolation's
        // rounding on a sliver of an interval from making a spike above it.
        let (a, b) = ((1.5 * v1 - 0.5 * v3).clamp(0.0, c.weight), (1.5 * v3 - 0.5 * v1).clamp(0.0, c.weight));
        if agg == Aggregation::Sum {
            sum0 += a;
            sum1 += b;
        } else if lines.push((a, b)).is_err() {
            unreachable!("merged max-consequents are at most two per term");
        }
    }
    if agg == Aggregation::Sum {
        f(x0, x1, sum0, sum1);
    } else {
        envelope(x0, x1, &lines, f);
    }
}

/// Most lines one elementary interval's envelope takes.
const MAX_LINES: usize = 2 * MAX_TERMS;

/// Emits the upper envelope of `lines` (each `(value at x0, value at x1)`) on `[x0, x1]`
/// as linear pieces: it is linear between the points where two of them cross.
#[inline]
fn envelope<F: FnMut(f64, f64, f64, f64) + ?Sized>(x0: f64, x1: f64, lines: &[(f64, f64)], f: &mut F) {
    match lines.len() {
        0 => f(x0, x1, 0.0, 0.0),
        1 => f(x0, x1, lines[0].0, lines[0].1),
        2 => two_lines(x0, x1, lines[0], lines[1], f64::max, f),
        _ => {
            let h = x1 - x0;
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
            sort_small(&mut ts);
            let env = |t: f64| lines.iter().fold(0.0f64, |m, &(a, b)| m.max(a + (b - a) * t));
            let (mut t_prev, mut m_prev) = (0.0, env(0.0));
            for &t in ts.iter().chain(core::iter::once(&1.0)) {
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

/// The pieces of `pick` (max or min) of two lines on `[x0, x1]`, each given by its values
/// at the ends: one piece, or two split where the lines cross.
#[inline]
fn two_lines<F: FnMut(f64, f64, f64, f64) + ?Sized>(
    x0: f64,
    x1: f64,
    (a0, a1): (f64, f64),
    (b0, b1): (f64, f64),
    pick: fn(f64, f64) -> f64,
    f: &mut F,
) {
    let (d0, d1) = (a0 - b0, a1 - b1);
    if d0 * d1 < 0.0 {
        let t = d0 / (d0 - d1);
        let xm = x0 + (x1 - x0) * t;
        let mm = a0 + (a1 - a0) * t;
        f(x0, xm, pick(a0, b0), mm);
        f(xm, x1, mm, pick(a1, b1));
    } else {
        f(x0, x1, pick(a0, b0), pick(a1, b1));
    }
}

/// One implied set of a plain (not NOT) piecewise-linear term: a trapezoid again, 0 up to
/// `x[0]`, rising to `top` at `x[1]`, level to `x[2]`, falling to 0 at `x[3]`. A vertical
/// edge or a triangle's apex is a segment of length 0.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Polyline {
    x: [f64; 4],
    top: f64,
    rise: f64,
    fall: f64,
}

impl Polyline {
    /// The term's set clipped at (`min`) or scaled by (`prod`) the strength `w`, in closed
    /// form: clipping at `w < 1` moves the top corners to where the edges cross `w`
    /// (computed as the general walk computes a crossing, so both agree to the bit there).
    #[inline]
    pub fn implied(t: &TermShape, w: f64, imp: Implication) -> Polyline {
        let [a, b, c, d] = t.x;
        match imp {
            Implication::Prod => Polyline { x: t.x, top: w, rise: t.rise * w, fall: t.fall * w },
            Implication::Min if w >= 1.0 => Polyline { x: t.x, top: 1.0, rise: t.rise, fall: t.fall },
            Implication::Min => Polyline {
                x: [a, a + w * (b - a), c + (1.0 - w) * (d - c), d],
                top: w,
                rise: t.rise,
                fall: t.fall,
            },
        }
    }

    /// Its value on `[left, right]` at both ends, given that no corner lies strictly
    /// inside and that the interval is within the support.
    #[inline]
    fn on(&self, left: f64, right: f64) -> (f64, f64) {
        let [a, p, q, d] = self.x;
        // The segment holding the interval: falling, level or rising.
        let (x0, m0, slope) = if left >= q {
            (d, 0.0, self.fall)
        } else if left >= p {
            (p, self.top, 0.0)
        } else {
            (a, 0.0, self.rise)
        };
        (m0 + slope * (left - x0), m0 + slope * (right - x0))
    }
}

/// Area and first moment of a set, accumulated piece by piece: twice the area and six
/// times the moment, so that a piece costs no division.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Moments {
    pub area2: f64,
    pub moment6: f64,
}

impl Moments {
    /// Adds the linear piece from `(x0, m0)` to `(x1, m1)`.
    #[inline]
    pub fn add(&mut self, x0: f64, x1: f64, m0: f64, m1: f64) {
        let h = x1 - x0;
        self.area2 += h * (m0 + m1);
        self.moment6 += h * (m0 * (2.0 * x0 + x1) + m1 * (x0 + 2.0 * x1));
    }

    /// Takes away what another accumulation counted.
    #[inline]
    pub fn subtract(&mut self, other: &Moments) {
        self.area2 -= other.area2;
        self.moment6 -= other.moment6;
    }

    /// The centre of area, if there is any area.
    fn centroid(&self, range: (f64, f64)) -> Option<f64> {
        self.centroid_about(0.0, range)
    }

    /// The centre of area of pieces whose positions were taken relative to `origin`.
    #[inline]
    pub fn centroid_about(&self, origin: f64, range: (f64, f64)) -> Option<f64> {
        (self.area2 > 2.0 * f64::MIN_POSITIVE)
            .then(|| (origin + self.moment6 / (3.0 * self.area2)).clamp(range.0, range.1))
    }
}

/// The centroid's moments of the aggregate without walking it, where that is exact and
/// cheaper: each implied set's own moments are closed-form (three segments), `sum` adds
/// them, and `max` is `Σ fᵢ − Σ min(fᵢ, fⱼ)` over the pairs that overlap — true as long as
/// no point lies inside three supports, which is the usual lay-out of terms (each
/// overlaps its neighbours). `None` when three overlap: then the walk does it.
fn overlap_moments(lines: &[Polyline], range: (f64, f64), agg: Aggregation) -> Option<Moments> {
    let (lo, hi) = range;
    let support = |p: &Polyline| (p.x[0].max(lo), p.x[3].min(hi));
    if agg == Aggregation::Max {
        for i in 0..lines.len() {
            for j in i + 1..lines.len() {
                for k in j + 1..lines.len() {
                    let (l, r) = (support(&lines[i]), support(&lines[j]));
                    let s = support(&lines[k]);
                    if l.0.max(r.0).max(s.0) < l.1.min(r.1).min(s.1) {
                        return None;
                    }
                }
            }
        }
    }
    let mut m = Moments::default();
    for p in lines {
        // Its three segments, each where it is known to be: no search for the segment.
        let [a, b, c, d] = p.x;
        let (l, r) = (a.max(lo), b.min(hi));
        if r > l {
            m.add(l, r, p.rise * (l - a), p.rise * (r - a));
        }
        let (l, r) = (b.max(lo), c.min(hi));
        if r > l {
            m.add(l, r, p.top, p.top);
        }
        let (l, r) = (c.max(lo), d.min(hi));
        if r > l {
            m.add(l, r, p.fall * (l - d), p.fall * (r - d));
        }
    }
    if agg == Aggregation::Sum {
        return Some(m);
    }
    // Subtract what max does not count twice: min(fᵢ, fⱼ) over each overlap.
    let mut overlap = Moments::default();
    for i in 0..lines.len() {
        for j in i + 1..lines.len() {
            let (f, g) = (&lines[i], &lines[j]);
            let (l, r) = (f.x[0].max(g.x[0]).max(lo), f.x[3].min(g.x[3]).min(hi));
            if r <= l {
                continue;
            }
            let mut xs = heapless::Vec::<f64, 10>::new();
            let _ = xs.push(l);
            for &x in f.x.iter().chain(&g.x) {
                if x > l && x < r {
                    let _ = xs.push(x);
                }
            }
            let _ = xs.push(r);
            sort_small(&mut xs);
            for pair in xs.windows(2) {
                let (x0, x1) = (pair[0], pair[1]);
                if x1 <= x0 {
                    continue;
                }
                two_lines(x0, x1, f.on(x0, x1), g.on(x0, x1), f64::min, &mut |a, b, c, d| {
                    overlap.add(a, b, c, d)
                });
            }
        }
    }
    m.subtract(&overlap);
    Some(m)
}

/// Walks the aggregate of the implied sets `lines` over the range, breaking only at their
/// own vertices: between two consecutive ones every set is a single straight line (or 0),
/// and [`envelope`] takes care of where two lines cross.
fn walk_polylines(
    range: (f64, f64),
    polylines: &[Polyline],
    agg: Aggregation,
    f: &mut impl FnMut(f64, f64, f64, f64),
) {
    // Only the hull of the sets' supports: outside it the aggregate is 0, which no
    // defuzzifier counts (no area, no moment, not a maximum).
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in polylines {
        lo = lo.min(p.x[0]);
        hi = hi.max(p.x[3]);
    }
    let (lo, hi) = (lo.max(range.0), hi.min(range.1));
    let mut xs = heapless::Vec::<f64, { 4 * MAX_POLYLINES + 2 }>::new();
    let _ = xs.push(lo);
    for p in polylines {
        for &x in &p.x {
            if x > lo && x < hi {
                let _ = xs.push(x);
            }
        }
    }
    let _ = xs.push(hi);
    sort_small(&mut xs);
    let mut lines = heapless::Vec::<(f64, f64), MAX_LINES>::new();
    for pair in xs.windows(2) {
        let (left, right) = (pair[0], pair[1]);
        if right <= left {
            continue;
        }
        lines.clear();
        let (mut sum0, mut sum1) = (0.0, 0.0);
        for p in polylines {
            // Outside its support (which holds the interval whole, or not at all) it is 0,
            // and leaving it out keeps the envelope to the one or two sets overlapping.
            if left < p.x[0] || right > p.x[3] {
                continue;
            }
            let (a, b) = p.on(left, right);
            if agg == Aggregation::Sum {
                sum0 += a;
                sum1 += b;
            } else {
                let _ = lines.push((a, b));
            }
        }
        if agg == Aggregation::Sum {
            f(left, right, sum0, sum1);
        } else {
            envelope(left, right, &lines, f);
        }
    }
}

/// Sorts a few numbers (no NaN among them): insertion sort, which on the dozen
/// breakpoints of a typical walk beats the general sort's set-up.
#[inline]
fn sort_small(xs: &mut [f64]) {
    if xs.len() > 32 {
        xs.sort_unstable_by(f64::total_cmp);
        return;
    }
    for i in 1..xs.len() {
        let x = xs[i];
        let mut j = i;
        while j > 0 && xs[j - 1] > x {
            xs[j] = xs[j - 1];
            j -= 1;
        }
        xs[j] = x;
    }
}

//! The closed-form kernel: the fast evaluation of the systems a controller usually has.
//!
//! A system qualifies when it is min–max–centroid Mamdani (AND `min`, implication `min`,
//! aggregation `max`, `centroid`), has at most [`MAX_KERNEL_RULES`] rules and at most 32
//! input terms in all, every rule ANDs plain (not NOT) clauses and concludes plain terms,
//! every term is a `trimf` or `trapmf`, and in every output variable no point (of the range)
//! lies inside three terms' supports and two overlapping terms overlap *edge on edge*: the
//! left one only falls (or is level) and the right one only rises (or is level) where they
//! meet. [`NoKernel`] names the first of these a system breaks, in that order. Both shipped
//! systems qualify: their terms form the usual partitions, each overlapping its neighbours.
//! For those, everything that depends on the shapes alone is worked out once when the
//! system is compiled:
//!
//! * the input terms as flat trapezoids (no per-term `match` on the shape);
//! * per (input, term) the rules it can fire, as one 64-bit word;
//! * per output the pairs of terms that overlap, and which is on the left.
//!
//! What is left per evaluation is arithmetic: fuzzify, fire the rules the active terms
//! select (with terms that form partitions, at most 2ⁿ of them for n inputs), take each
//! output term's strength (the max of its rules'), and then the centroid needs no walk and
//! no sort. Under `max`, `∫ max(f₁…fₙ) = Σ ∫ fᵢ − Σ ∫ min(fᵢ, fⱼ)` over the overlapping pairs
//! (nothing counts three times), and every one of those integrands is a *clipped tent*,
//! `min(level, rising line, falling line)`: a term clipped at its strength, or the overlap of
//! two clipped terms (the right one's rising edge, the left one's falling edge, clipped at
//! the smaller strength). A clipped tent's area and moment are those of a trapezoid (or a
//! triangle, when the edges cross below the level), in closed form.
//!
//! Results are the general path's (`Fis::evaluate_general`) up to rounding: the
//! degrees come from the one trapezoid function `MembershipFunction::eval` uses and the
//! rule strengths from the same operations (bit for bit), only the integral is summed differently, about the output range's
//! midpoint, so that a range far from 0 costs no precision. A test holds kernel, general
//! path and reference to 10⁻¹² of the output range.
//!
//! ```
//! use omnifuzz_controller::fuzzy::Fis;
//!
//! let fis = Fis::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../fis/angle.fis")).unwrap();
//! assert!(fis.has_kernel());
//! let (mut fast, mut general) = ([0.0], [0.0]);
//! fis.evaluate(&[0.4, -1.1, 3.0], &mut fast).unwrap();
//! fis.evaluate_general(&[0.4, -1.1, 3.0], &mut general).unwrap();
//! assert!((fast[0] - general[0]).abs() < 1e-12);
//! ```

use super::defuzz::Moments;
use super::membership::trapezoid_degree;
use super::spec::{
    Aggregation, AndMethod, Connective, Defuzzification, Evaluation, FisSpec, Implication, MAX_INPUTS,
    MAX_OUTPUTS, MAX_TERMS, Variable,
};

/// Most rules the kernel takes: the rules one input term can fire are one `u64`. A larger
/// system takes the general path.
pub const MAX_KERNEL_RULES: usize = 64;

/// Most input terms of all inputs together (degree slots) the kernel takes: its degree
/// table is this long, on the stack, zeroed per evaluation.
const MAX_KERNEL_SLOTS: usize = 32;

/// Most overlapping pairs one output may have. With no point in three supports, the
/// overlaps form a forest over the terms (a cycle would put three supports over one
/// point), so there are fewer pairs than terms.
const MAX_PAIRS: usize = MAX_TERMS;

/// A piecewise-linear term as `[a b c d]`: 0 up to `a`, rising to 1 at `b`, 1 to `c`, falling
/// to 0 at `d` (a triangle has `b == c`).
type Trapezoid = [f64; 4];

/// `min(level, rising line, falling line)` on a window: the rising line is 0 at `a` and 1
/// `rise` later, the falling one 1 `fall` before `d` and 0 at `d`, and the window lies in
/// `[a, d]` (or is empty). A term clipped at its strength is one (its own edges, its support
/// within the range as window); so is the overlap of two (the right term's rising edge, the
/// left one's falling edge, their overlap as window — there the rising line may reach 1
/// after the falling one leaves it).
///
/// Positions are kept relative to the output range's midpoint and the widths are taken from
/// the term's own numbers: the moments of a tent far from 0 are then as precise as near it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ClippedTent {
    a: f64,
    d: f64,
    /// `d − a`, `b − a` and `d − c`, from the term's own numbers.
    width: f64,
    rise: f64,
    fall: f64,
    window: (f64, f64),
    /// The window is `[a, d]` (the usual case): the tent counts whole, in closed form.
    whole: bool,
}

impl ClippedTent {
    /// The tent of a rising edge from `a` to `b` and a falling one from `c` to `d`, on a
    /// window, all relative to `origin`.
    fn new([a, b, c, d]: Trapezoid, window: (f64, f64), origin: f64) -> ClippedTent {
        ClippedTent {
            a: a - origin,
            d: d - origin,
            width: d - a,
            rise: b - a,
            fall: d - c,
            window: (window.0 - origin, window.1 - origin),
            whole: window == (a, d),
        }
    }

    /// Adds the tent's area and moment on its window, clipped at `level` in `(0, 1]`.
    #[inline(always)]
    fn add_moments(&self, level: f64, m: &mut Moments) {
        let Self { a, d, width, rise, fall, .. } = *self;
        // The length of the top: where the rising edge reaches the level to where the
        // falling one leaves it.
        let span = width - level * (rise + fall);
        let (up, down, top) = if span >= 0.0 {
            (a + level * rise, d - level * fall, level)
        } else {
            // The edges cross below the level: a triangle with its apex where they meet
            // (`rise + fall > width > 0` here, so no vertical pair divides by zero).
            let x = a + width * (rise / (rise + fall));
            (x, x, width / (rise + fall))
        };
        if self.whole {
            // The trapezoid (a, 0) (up, top) (down, top) (d, 0) in closed form.
            let span = span.max(0.0);
            m.area2 += top * (width + span);
            m.moment6 += top * (width * (d + a + up) + span * (down + up + d));
        } else {
            self.add_polyline(&[(a, 0.0), (up, top), (down, top), (d, 0.0)], m);
        }
    }

    /// Adds the part of a polyline (its vertices left to right) inside the window.
    #[inline(always)]
    fn add_polyline(&self, points: &[(f64, f64)], m: &mut Moments) {
        let (l, r) = self.window;
        for pair in points.windows(2) {
            let ((x0, m0), (x1, m1)) = (pair[0], pair[1]);
            let (s0, s1) = (if x0 > l { x0 } else { l }, if x1 < r { x1 } else { r });
            if s1 <= s0 {
                continue;
            }
            // The window cuts a piece only where a term reaches past the output's range or
            // two terms' supports do not start and end at each other's corners.
            let at = |s: f64, at_x: f64, at_m: f64| {
                if s == at_x { at_m } else { m0 + (m1 - m0) * ((s - x0) / (x1 - x0)) }
            };
            m.add(s0, s1, at(s0, x0, m0), at(s1, x1, m1));
        }
    }
}

/// One input: its range, and its terms each with the rules it can fire (the AND rules
/// whose clause on this input it is).
#[derive(Debug, Clone, PartialEq)]
struct KernelInput {
    range: (f64, f64),
    terms: heapless::Vec<(Trapezoid, u64), MAX_TERMS>,
    /// The rules that don't care about this input.
    dont_care: u64,
}

/// One rule: its clauses as degree slots, its weight and, per output, the 1-based term it
/// concludes (0: none).
#[derive(Debug, Clone, Copy, PartialEq)]
struct KernelRule {
    slots: [u8; MAX_INPUTS],
    len: u8,
    weight: f64,
    concludes: [u8; MAX_OUTPUTS],
}

/// One output: its terms as clipped tents, the overlapping pairs (left term, right term,
/// their overlap), and what it defaults to.
#[derive(Debug, Clone, PartialEq)]
struct KernelOutput {
    range: (f64, f64),
    /// The range's midpoint: what the output defaults to, and the origin of its tents.
    origin: f64,
    terms: heapless::Vec<ClippedTent, MAX_TERMS>,
    overlaps: heapless::Vec<(u8, u8, ClippedTent), MAX_PAIRS>,
}

impl KernelOutput {
    /// The output's kernel, if its terms are piecewise linear, no point lies inside three
    /// supports, and every overlap is edge on edge.
    fn of(var: &Variable) -> Result<KernelOutput, NoKernel> {
        let (lo, hi) = var.range;
        let origin = var.midpoint();
        let mut shapes = heapless::Vec::<Trapezoid, MAX_TERMS>::new();
        for t in &var.terms {
            // At most MAX_TERMS terms by the spec's own capacity.
            let _ = shapes.push(t.mf.trapezoid().ok_or(NoKernel::SmoothTerm)?);
        }
        // A term's support, within the range (empty if it lies outside).
        let support = |t: &Trapezoid| (t[0].max(lo), t[3].min(hi));
        let meet = |p: (f64, f64), q: (f64, f64)| (p.0.max(q.0), p.1.min(q.1));
        let mut overlaps = heapless::Vec::new();
        for i in 0..shapes.len() {
            for j in i + 1..shapes.len() {
                let (l, r) = meet(support(&shapes[i]), support(&shapes[j]));
                if l >= r {
                    continue;
                }
                for k in j + 1..shapes.len() {
                    let (l3, r3) = meet((l, r), support(&shapes[k]));
                    if l3 < r3 {
                        return Err(NoKernel::ThreeOverlap);
                    }
                }
                // Edge on edge: the left term falls (or is level) all over the overlap, the
                // right one rises (or is level). Then min(left, right) is a clipped tent.
                let (left, right) = if l >= shapes[i][1] && r <= shapes[j][2] {
                    (i, j)
                } else if l >= shapes[j][1] && r <= shapes[i][2] {
                    (j, i)
                } else {
                    return Err(NoKernel::NotEdgeOnEdge);
                };
                let [a, b, _, _] = shapes[right];
                let [_, _, c, d] = shapes[left];
                let tent = ClippedTent::new([a, b, c, d], (l, r), origin);
                // Fewer pairs than terms (see MAX_PAIRS): there is room.
                let _ = overlaps.push((left as u8, right as u8, tent));
            }
        }
        let terms = shapes.iter().map(|t| ClippedTent::new(*t, support(t), origin)).collect();
        Ok(KernelOutput { range: var.range, origin, terms, overlaps })
    }

    /// The centroid of the aggregate of the terms clipped at `strength` (0: not fired), or
    /// `None` if it has no area inside the range.
    #[inline(always)]
    fn centroid(&self, strength: &[f64; MAX_TERMS]) -> Option<f64> {
        let mut sum = Moments::default();
        for (tent, &w) in self.terms.iter().zip(strength) {
            if w > 0.0 {
                tent.add_moments(w, &mut sum);
            }
        }
        let mut overlap = Moments::default();
        for &(i, j, ref tent) in &self.overlaps {
            let (wi, wj) = (strength[i as usize % MAX_TERMS], strength[j as usize % MAX_TERMS]);
            if wi > 0.0 && wj > 0.0 {
                tent.add_moments(if wi < wj { wi } else { wj }, &mut overlap);
            }
        }
        sum.subtract(&overlap);
        sum.centroid_about(self.origin, self.range)
    }
}

/// Why a system takes the general path instead of the kernel: the first condition it
/// breaks, in the order listed here (the module's documentation states them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NoKernel {
    /// Not AND `min`, implication `min`, aggregation `max` and `centroid`.
    #[error("its methods are not AND=min, implication=min, aggregation=max, centroid")]
    Methods,
    /// More rules than one 64-bit word holds.
    #[error("it has more than {MAX_KERNEL_RULES} rules")]
    TooManyRules,
    /// More input terms than the kernel's degree table holds.
    #[error("its inputs have more than {MAX_KERNEL_SLOTS} terms together")]
    TooManyInputTerms,
    /// An OR rule, or a NOT clause or conclusion.
    #[error("a rule is not a plain AND (an OR, or a NOT)")]
    NotPlainAnd,
    /// A term that is not `trimf` or `trapmf`.
    #[error("a term is not trimf or trapmf")]
    SmoothTerm,
    /// Three output terms' supports share a point.
    #[error("three output terms overlap at one point")]
    ThreeOverlap,
    /// Two output terms overlap, but neither only falls while the other only rises there.
    #[error("two output terms overlap other than edge on edge")]
    NotEdgeOnEdge,
}

/// Input `.0` (0-based) is NaN or infinite: what [`Kernel::evaluate`] refuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct NotFiniteInput(pub usize);

/// A system compiled for the closed-form kernel (see the module's documentation).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Kernel {
    inputs: heapless::Vec<KernelInput, MAX_INPUTS>,
    rules: heapless::Vec<KernelRule, MAX_KERNEL_RULES>,
    outputs: heapless::Vec<KernelOutput, MAX_OUTPUTS>,
}

impl Kernel {
    /// The kernel of a checked spec (as `Fis::compile` accepts it), or why the
    /// system does not qualify.
    pub fn of(spec: &FisSpec) -> Result<Kernel, NoKernel> {
        if !(spec.and_method == AndMethod::Min
            && spec.implication == Implication::Min
            && spec.aggregation == Aggregation::Max
            && spec.defuzzification == Defuzzification::Centroid)
        {
            return Err(NoKernel::Methods);
        }
        if spec.rules.len() > MAX_KERNEL_RULES {
            return Err(NoKernel::TooManyRules);
        }
        if spec.inputs.iter().map(|v| v.terms.len()).sum::<usize>() > MAX_KERNEL_SLOTS {
            return Err(NoKernel::TooManyInputTerms);
        }
        if !spec.rules.iter().all(|r| {
            r.connective == Connective::And
                && r.antecedent.iter().all(|&t| t >= 0)
                && r.consequent.iter().all(|&t| t >= 0)
        }) {
            return Err(NoKernel::NotPlainAnd);
        }
        let mut inputs = heapless::Vec::new();
        let mut base = [0u8; MAX_INPUTS];
        let mut next = 0u8;
        for (i, v) in spec.inputs.iter().enumerate() {
            base[i] = next;
            next += v.terms.len() as u8;
            let mut terms = heapless::Vec::new();
            for t in &v.terms {
                // At most MAX_TERMS terms of MAX_INPUTS inputs, as the spec holds them.
                let _ = terms.push((t.mf.trapezoid().ok_or(NoKernel::SmoothTerm)?, 0));
            }
            let _ = inputs.push(KernelInput { range: v.range, terms, dont_care: 0 });
        }
        let mut rules = heapless::Vec::new();
        for (r, rule) in spec.rules.iter().enumerate() {
            let bit = 1u64 << r;
            let mut k = KernelRule {
                slots: [0; MAX_INPUTS],
                len: 0,
                weight: rule.weight,
                concludes: [0; MAX_OUTPUTS],
            };
            for (i, &t) in rule.antecedent.iter().enumerate() {
                if t == 0 {
                    inputs[i].dont_care |= bit;
                } else {
                    inputs[i].terms[t as usize - 1].1 |= bit;
                    k.slots[k.len as usize] = base[i] + t as u8 - 1;
                    k.len += 1;
                }
            }
            for (o, &t) in rule.consequent.iter().enumerate() {
                k.concludes[o] = t as u8;
            }
            // At most MAX_KERNEL_RULES rules: checked above.
            let _ = rules.push(k);
        }
        let mut outputs = heapless::Vec::new();
        for v in &spec.outputs {
            let _ = outputs.push(KernelOutput::of(v)?);
        }
        Ok(Kernel { inputs, rules, outputs })
    }

    /// Evaluates the system into `outputs`, given as many inputs and outputs as it has.
    /// An input that is not a finite number is refused before anything is written: the one
    /// check left to the kernel, made as it fuzzifies.
    #[inline]
    pub fn evaluate(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<Evaluation, NotFiniteInput> {
        let mut degree = [0.0f64; MAX_KERNEL_SLOTS];
        let mut candidates = u64::MAX;
        let mut slot = 0usize;
        for (i, (input, &x)) in self.inputs.iter().zip(inputs).enumerate() {
            if !x.is_finite() {
                return Err(NotFiniteInput(i));
            }
            let x = x.clamp(input.range.0, input.range.1);
            let mut reach = input.dont_care;
            for (t, fires) in &input.terms {
                let m = trapezoid_degree(t, x);
                degree[slot % MAX_KERNEL_SLOTS] = m;
                // Without a branch: which terms are active is what the rows vary most.
                reach |= fires & (u64::from(m > 0.0) * u64::MAX);
                slot += 1;
            }
            candidates &= reach;
        }
        let mut report = Evaluation::default();
        for (o, (out, y)) in self.outputs.iter().zip(outputs.iter_mut()).enumerate() {
            // Each term's strength: the largest of its rules' (max aggregation of min
            // implications merges them, as the general path's `defuzz::merging` does).
            let mut strength = [0.0f64; MAX_TERMS];
            let mut bits = candidates;
            while bits != 0 {
                let rule = &self.rules[bits.trailing_zeros() as usize % MAX_KERNEL_RULES];
                bits &= bits - 1;
                let term = rule.concludes[o];
                if term == 0 {
                    continue;
                }
                // As the general path: min over the clauses in order, then the weight.
                let slots = &rule.slots[..rule.len as usize];
                let mut acc = degree[slots[0] as usize % MAX_KERNEL_SLOTS];
                for &s in &slots[1..] {
                    let m = degree[s as usize % MAX_KERNEL_SLOTS];
                    acc = if m < acc { m } else { acc };
                }
                let w = acc * rule.weight;
                let s = &mut strength[(term as usize - 1) % MAX_TERMS];
                *s = s.max(w);
            }
            match out.centroid(&strength) {
                Some(v) => *y = v,
                None => {
                    *y = out.origin;
                    report.mark_defaulted(o);
                }
            }
        }
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuzzy::MembershipFunction;
    use rand::{RngExt, SeedableRng};

    /// The kernel's degrees are the membership functions' own, to the bit: at the corners,
    /// one step either side of them, on vertical edges and anywhere between.
    #[test]
    fn degrees_are_the_membership_functions_to_the_bit() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut shapes = vec![
            MembershipFunction::new("trimf", &[0.0, 0.0, 0.3]).unwrap(),
            MembershipFunction::new("trimf", &[-1.0, 2.0, 2.0]).unwrap(),
            MembershipFunction::new("trapmf", &[0.8, 1.5, 10.0, 10.0]).unwrap(),
            MembershipFunction::new("trapmf", &[-10.0, -10.0, 0.0, 2.0]).unwrap(),
            MembershipFunction::new("trapmf", &[1.0, 1.0, 3.0, 3.0]).unwrap(),
        ];
        for _ in 0..2000 {
            // On a coarse grid, so that equal corners (vertical edges, triangles) are common.
            let mut p: Vec<f64> = (0..4).map(|_| f64::from(r.random_range(-4..=4i32)) * 0.25).collect();
            p.sort_by(f64::total_cmp);
            if p[0] == p[3] {
                p[3] += 0.5;
            }
            shapes.push(if r.random_bool(0.5) {
                MembershipFunction::new("trimf", &[p[0], p[1], p[3]]).unwrap()
            } else {
                MembershipFunction::new("trapmf", &p).unwrap()
            });
        }
        for mf in &shapes {
            let t = mf.trapezoid().unwrap();
            let mut xs: Vec<f64> = t.iter().flat_map(|&c| [c.next_down(), c, c.next_up()]).collect();
            xs.extend((0..50).map(|_| r.random_range(-1.5..1.5) + t[0] + (t[3] - t[0]) * 0.5));
            for x in xs {
                assert_eq!(trapezoid_degree(&t, x).to_bits(), mf.eval(x).to_bits(), "{mf:?} at {x}");
            }
        }
    }

    /// A clipped tent's closed form is its pieces summed as the general path sums them, whole or cut by a
    /// window, in the trapezoid and the triangle case, with vertical edges.
    #[test]
    fn a_clipped_tent_in_closed_form_is_its_pieces_summed() {
        let edges = [[0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 2.0, 3.0], [0.0, 1.0, 3.0, 3.0], [0.0, 2.5, 0.5, 3.0]];
        for e in edges {
            for level in [0.1, 0.5, 0.8, 1.0] {
                for window in [(0.0, 3.0), (0.4, 2.9), (1.2, 1.7)] {
                    let tent = ClippedTent::new(e, window, 1.5);
                    let mut closed = Moments::default();
                    tent.add_moments(level, &mut closed);
                    // The same set sampled finely, by the trapezoid rule on its exact values.
                    let mu = |x: f64| {
                        let up = if e[1] > e[0] { (x - e[0]) / (e[1] - e[0]) } else { 1.0 };
                        let down = if e[3] > e[2] { (e[3] - x) / (e[3] - e[2]) } else { 1.0 };
                        level.min(up).min(down).max(0.0)
                    };
                    let mut sampled = Moments::default();
                    let n = 200_000;
                    let h = (window.1 - window.0) / n as f64;
                    for k in 0..n {
                        let (x0, x1) = (window.0 + h * k as f64, window.0 + h * (k + 1) as f64);
                        sampled.add(x0 - 1.5, x1 - 1.5, mu(x0), mu(x1));
                    }
                    let (a, b) = (closed.area2, sampled.area2);
                    assert!((a - b).abs() < 1e-8, "{e:?} at {level} on {window:?}: area {a} vs {b}");
                    let (a, b) = (closed.moment6, sampled.moment6);
                    assert!((a - b).abs() < 1e-8, "{e:?} at {level} on {window:?}: moment {a} vs {b}");
                }
            }
        }
    }
}

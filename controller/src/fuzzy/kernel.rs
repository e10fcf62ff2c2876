//! The closed-form kernel: the fast evaluation of the systems a controller usually has.
//!
//! A system qualifies when it is min–max–centroid Mamdani (AND `min`, implication `min`,
//! aggregation `max`, `centroid`), every rule ANDs plain (not NOT) clauses and concludes
//! plain terms, every term is a `trimf` or `trapmf`, it has at most [`MAX_KERNEL_RULES`]
//! rules, and in every output variable no point lies inside three terms' supports and two
//! overlapping terms overlap *edge on edge* (the left one only falls and the right one only
//! rises where they meet). Both shipped systems are such: their terms form the usual
//! partitions, each overlapping its neighbours. For those, everything that depends on the
//! shapes alone is worked out once when the system is compiled:
//!
//! * the input terms as flat trapezoids (no per-term `match` on the shape);
//! * per (input, term) the rules it can fire, as one 64-bit word;
//! * per output the pairs of terms that overlap, and which is on the left.
//!
//! What is left per evaluation is arithmetic: fuzzify, fire the ≤ 2ⁿ rules the active terms
//! select, take each output term's strength (the max of its rules'), and then the centroid
//! needs no walk and no sort. Under `max`, `∫ max(f₁…fₙ) = Σ ∫ fᵢ − Σ ∫ min(fᵢ, fⱼ)` over the
//! overlapping pairs (nothing counts three times), and every one of those integrands is a
//! *clipped tent*, `min(level, rising line, falling line)`: a term clipped at its strength,
//! or the overlap of two clipped terms (the right one's rising edge, the left one's falling
//! edge, clipped at the smaller strength). A clipped tent's area and moment take three
//! straight pieces in closed form ([`ClippedTent::add_moments`]).
//!
//! Results are the general walk's ([`super::Fis::evaluate_general`]) up to rounding: the
//! degrees and rule strengths are computed by the same operations (bit for bit), only the
//! integral is summed differently. A test holds the two to 10⁻¹² of the output range.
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

use super::membership::MembershipFunction;
use super::system::{
    Aggregation, AndMethod, Connective, Defuzzification, Evaluation, FisSpec, Implication, MAX_INPUTS,
    MAX_OUTPUTS, MAX_TERMS, Variable,
};

/// Most rules the kernel takes: the rules one input term can fire are one `u64`. A larger
/// system takes the general path.
pub const MAX_KERNEL_RULES: usize = 64;

/// Most input terms of all inputs together (degree slots) the kernel takes: its degree
/// table is this long, on the stack, zeroed per evaluation.
const MAX_KERNEL_SLOTS: usize = 32;

/// Most overlapping pairs one output may have: with no point in three supports, each term
/// overlaps at most its two neighbours, so there are fewer pairs than terms.
const MAX_PAIRS: usize = MAX_TERMS;

/// A piecewise-linear term as `[a b c d]`: 0 up to `a`, rising to 1 at `b`, 1 to `c`, falling
/// to 0 at `d` (a triangle has `b == c`).
type Trapezoid = [f64; 4];

fn trapezoid(mf: &MembershipFunction) -> Option<Trapezoid> {
    match *mf {
        MembershipFunction::Triangle { a, b, c } => Some([a, b, b, c]),
        MembershipFunction::Trapezoid { a, b, c, d } => Some([a, b, c, d]),
        _ => None,
    }
}

/// The degree of `x` in a trapezoid: the same operations as
/// [`MembershipFunction::eval`] in the same order, so the same bits (a triangle `[a b c]`
/// is `[a b b c]`, and its two tests `x < b`, `x > b` are the trapezoid's `x < b`, `x > c`).
#[inline(always)]
fn membership(&[a, b, c, d]: &Trapezoid, x: f64) -> f64 {
    if x < a || x > d {
        0.0
    } else if x < b {
        (x - a) / (b - a)
    } else if x > c {
        (d - x) / (d - c)
    } else {
        1.0
    }
}

/// `min(level, rising line, falling line)` on a window `[l, r]`: the rising line is 0 at `a`
/// and 1 at `b`, the falling one 1 at `c` and 0 at `d`, and `a ≤ l < r ≤ d`. A term clipped
/// at its strength is one (its own edges, its support as window); so is the overlap of two
/// (the right term's rising edge, the left one's falling edge, their overlap as window).
#[derive(Debug, Clone, Copy, PartialEq)]
struct ClippedTent {
    edges: Trapezoid,
    window: (f64, f64),
    /// The window is `[a, d]` (the usual case): the tent counts whole, in closed form.
    whole: bool,
}

impl ClippedTent {
    fn new(edges: Trapezoid, window: (f64, f64)) -> ClippedTent {
        ClippedTent { edges, window, whole: window == (edges[0], edges[3]) }
    }

    /// Adds the tent's area and moment on its window, clipped at `level` in `(0, 1]`.
    #[inline(always)]
    fn add_moments(&self, level: f64, m: &mut Moments) {
        let [a, b, c, d] = self.edges;
        // Where the rising edge reaches the level and the falling edge leaves it, written
        // as `Polyline::implied` in the general walk writes a clipped corner.
        let (mut up, mut down, mut top) = (a + level * (b - a), c + (1.0 - level) * (d - c), level);
        if up > down {
            // The edges cross below the level: a tent with its apex where they meet. Not
            // both edges are vertical here (then `up = a < d = down`); the apex's height is
            // read off the less steep one.
            let (rise, fall) = (b - a, d - c);
            let x = (d * rise + a * fall) / (rise + fall);
            top = if rise >= fall { (x - a) / rise } else { (d - x) / fall };
            (up, down) = (x, x);
        }
        if self.whole {
            // The trapezoid (a, 0) (up, top) (down, top) (d, 0) in closed form, written as
            // widths times sums so that nothing cancels far from the origin.
            m.area2 += top * ((d - a) + (down - up));
            m.moment6 += top * ((d - a) * (d + a + up) + (down - up) * (down + up + d));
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

/// Twice the area and six times the first moment, accumulated piece by piece (so a piece
/// costs no division), as the general walk accumulates them.
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    area2: f64,
    moment6: f64,
}

impl Moments {
    #[inline(always)]
    fn add(&mut self, x0: f64, x1: f64, m0: f64, m1: f64) {
        let h = x1 - x0;
        self.area2 += h * (m0 + m1);
        self.moment6 += h * (m0 * (2.0 * x0 + x1) + m1 * (x0 + 2.0 * x1));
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
    midpoint: f64,
    terms: heapless::Vec<ClippedTent, MAX_TERMS>,
    overlaps: heapless::Vec<(u8, u8, ClippedTent), MAX_PAIRS>,
}

impl KernelOutput {
    /// The output's kernel, if its terms are piecewise linear, no point lies inside three
    /// supports, and every overlap is edge on edge.
    fn of(var: &Variable) -> Result<KernelOutput, NoKernel> {
        let (lo, hi) = var.range;
        let mut shapes = heapless::Vec::<Trapezoid, MAX_TERMS>::new();
        for t in &var.terms {
            // At most MAX_TERMS terms by the spec's own capacity.
            let _ = shapes.push(trapezoid(&t.mf).ok_or(NoKernel::SmoothTerm)?);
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
                let tent = ClippedTent::new([a, b, c, d], (l, r));
                overlaps.push((left as u8, right as u8, tent)).map_err(|_| NoKernel::ThreeOverlap)?;
            }
        }
        let terms = shapes.iter().map(|t| ClippedTent::new(*t, support(t))).collect();
        Ok(KernelOutput { range: var.range, midpoint: var.midpoint(), terms, overlaps })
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
        let area2 = sum.area2 - overlap.area2;
        let moment6 = sum.moment6 - overlap.moment6;
        (area2 > 2.0 * f64::MIN_POSITIVE).then(|| (moment6 / (3.0 * area2)).clamp(self.range.0, self.range.1))
    }
}

/// Why a system takes the general path instead of the kernel: the first condition of the
/// module's documentation it breaks.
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
    /// Two output terms overlap where one of them is not on its edge (one inside the other).
    #[error("two output terms overlap other than edge on edge")]
    NotEdgeOnEdge,
}

/// A system compiled for the closed-form kernel (see the module's documentation).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Kernel {
    inputs: heapless::Vec<KernelInput, MAX_INPUTS>,
    rules: heapless::Vec<KernelRule, MAX_KERNEL_RULES>,
    outputs: heapless::Vec<KernelOutput, MAX_OUTPUTS>,
}

impl Kernel {
    /// The kernel of a checked spec (as [`super::Fis::compile`] accepts it), or why the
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
                let _ = terms.push((trapezoid(&t.mf).ok_or(NoKernel::SmoothTerm)?, 0));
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
    /// `Err(i)` if input `i` is not a finite number, before anything is written: the one
    /// check left to the kernel, made as it fuzzifies.
    #[inline]
    pub fn evaluate(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<Evaluation, usize> {
        let mut degree = [0.0f64; MAX_KERNEL_SLOTS];
        let mut candidates = u64::MAX;
        let mut slot = 0usize;
        for (i, (input, &x)) in self.inputs.iter().zip(inputs).enumerate() {
            if !x.is_finite() {
                return Err(i);
            }
            let x = x.clamp(input.range.0, input.range.1);
            let mut reach = input.dont_care;
            for (t, fires) in &input.terms {
                let m = membership(t, x);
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
                    *y = out.midpoint;
                    report.mark_defaulted(o);
                }
            }
        }
        Ok(report)
    }
}

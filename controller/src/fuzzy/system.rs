//! A compiled Mamdani fuzzy inference system and its evaluation.
//!
//! A [`Fis`] is built once (from a `.fis` file, see `fis_format`) into bounded,
//! inline storage; [`Fis::evaluate`] then takes no lock, allocates nothing and has no side
//! effect, so it can run on the control loop's hot path.
//!
//! **Inputs outside a variable's range are clamped to the range** before fuzzification.
//! This is the one place that rule lives: a distance beyond the last set of `R2` acts as
//! that set (`FA`), and an out-of-range bearing acts as its nearest edge. MATLAB instead
//! evaluates the membership functions at the raw value, which would let a far-away target
//! fall off the end of every set and fire no rule at all.
//!
//! ```
//! use omnifuzz_controller::fuzzy::Fis;
//!
//! let text = "[System]\nName='t'\nType='mamdani'\nNumInputs=1\nNumOutputs=1\nNumRules=2\n\
//!     AndMethod='min'\nOrMethod='max'\nImpMethod='min'\nAggMethod='max'\nDefuzzMethod='centroid'\n\
//!     [Input1]\nName='x'\nRange=[0 1]\nNumMFs=2\nMF1='lo':'trimf',[0 0 1]\nMF2='hi':'trimf',[0 1 1]\n\
//!     [Output1]\nName='y'\nRange=[0 1]\nNumMFs=2\nMF1='lo':'trimf',[-1 0 1]\nMF2='hi':'trimf',[0 1 2]\n\
//!     [Rules]\n1, 1 (1) : 1\n2, 2 (1) : 1\n";
//! let fis = Fis::from_fis_str(text, "inline").unwrap();
//! let mut y = [0.0];
//! let report = fis.evaluate(&[5.0], &mut y).unwrap(); // clamped to 1.0: only `hi` fires
//! assert!(!report.defaulted(0));
//! assert!((y[0] - 2.0 / 3.0).abs() < 1e-12);
//! ```

use super::defuzz::{self, Consequent, OutputGeometry};
use super::kernel::{Kernel, NoKernel};
use super::spec::{
    AndMethod, Connective, EvalError, Evaluation, FisSpec, MAX_INPUTS, MAX_OUTPUTS, MAX_RULES, MAX_TERMS,
    OrMethod, Rule, SpecError,
};

/// Size of the fuzzified-degree table: a slot per (input, term). A rule's literal is its
/// slot, with [`NOT_BIT`] set for NOT.
const DEGREES: usize = MAX_INPUTS * MAX_TERMS;
const NOT_BIT: u8 = 0x80;
const _: () = assert!(DEGREES <= NOT_BIT as usize);

/// Words of a [`RuleSet`].
const RULE_WORDS: usize = MAX_RULES.div_ceil(64);

/// A set of rules, a bit per rule.
type RuleSet = [u64; RULE_WORDS];

/// A rule compiled for evaluation: its non-don't-care clauses as degree-table literals,
/// and its conclusion about each output.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CompiledRule {
    literals: [u8; MAX_INPUTS],
    len: u8,
    connective: Connective,
    weight: f64,
    /// Per output: 0 for none, else the 1-based term index, negative for NOT.
    consequent: [i8; MAX_OUTPUTS],
}

/// Which rules can fire, by which terms are active: what lets an evaluation touch only
/// the rules the ≤ 2 active terms per input select (4 of 40 for the angle system on a
/// typical row) instead of all of them.
///
/// A rule that ANDs plain (not NOT) clauses fires with strength 0 unless every one of its
/// terms has a positive degree (`min` and `prod` both give 0 then), so skipping it changes
/// nothing. An OR rule or one with a NOT clause can fire with some terms at 0: it is in
/// [`RuleIndex::always`] and is evaluated every time.
#[derive(Debug, Clone, PartialEq)]
struct RuleIndex {
    /// Per degree slot (input, term): the AND rules whose clause on that input is that term.
    by_term: [RuleSet; DEGREES],
    /// Per input: the AND rules that don't care about it.
    dont_care: [RuleSet; MAX_INPUTS],
    /// The rules evaluated whatever the degrees.
    always: RuleSet,
    /// Every rule (the reference evaluation fires them all).
    all: RuleSet,
}

impl RuleIndex {
    fn new(spec: &[Rule], compiled: &[CompiledRule]) -> RuleIndex {
        let mut index = RuleIndex {
            by_term: [[0; RULE_WORDS]; DEGREES],
            dont_care: [[0; RULE_WORDS]; MAX_INPUTS],
            always: [0; RULE_WORDS],
            all: [0; RULE_WORDS],
        };
        for (r, (rule, c)) in spec.iter().zip(compiled).enumerate() {
            let (w, bit) = (r / 64, 1u64 << (r % 64));
            index.all[w] |= bit;
            let lits = &c.literals[..c.len as usize];
            if c.connective == Connective::Or || lits.iter().any(|&l| l & NOT_BIT != 0) {
                index.always[w] |= bit;
                continue;
            }
            for &l in lits {
                index.by_term[l as usize][w] |= bit;
            }
            for (i, &term) in rule.antecedent.iter().enumerate() {
                if term == 0 {
                    index.dont_care[i][w] |= bit;
                }
            }
        }
        index
    }
}

/// A compiled Mamdani system, ready to evaluate. Reads as its [`FisSpec`] (through
/// `Deref`); it cannot be changed, so the compiled form never disagrees with the spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Fis {
    spec: FisSpec,
    compiled: heapless::Vec<CompiledRule, MAX_RULES>,
    index: RuleIndex,
    outputs: heapless::Vec<OutputGeometry, MAX_OUTPUTS>,
    /// The closed-form kernel, for a system that qualifies (see [`super::kernel`]).
    kernel: Result<Kernel, NoKernel>,
}

impl core::ops::Deref for Fis {
    type Target = FisSpec;
    fn deref(&self) -> &FisSpec {
        &self.spec
    }
}

impl Fis {
    /// Checks a spec and compiles it into the form [`Fis::evaluate`] runs.
    pub fn compile(spec: FisSpec) -> Result<Fis, SpecError> {
        if spec.inputs.is_empty() || spec.outputs.is_empty() {
            return Err(SpecError::NoVariables);
        }
        for v in spec.inputs.iter().chain(&spec.outputs) {
            if v.terms.is_empty() {
                return Err(SpecError::NoTerms(v.name.clone()));
            }
            let (lo, hi) = v.range;
            if !(lo.is_finite() && hi.is_finite() && lo < hi && (hi - lo).is_finite()) {
                return Err(SpecError::BadRange { name: v.name.clone(), lo, hi });
            }
        }
        let mut slot_base = [0u8; MAX_INPUTS];
        let mut next = 0usize;
        for (i, v) in spec.inputs.iter().enumerate() {
            slot_base[i] = next as u8;
            next += v.terms.len();
        }
        let mut compiled = heapless::Vec::new();
        for (r, rule) in spec.rules.iter().enumerate() {
            let bad = |reason| SpecError::BadRule { rule: r + 1, reason };
            if rule.antecedent.len() != spec.inputs.len() || rule.consequent.len() != spec.outputs.len() {
                return Err(bad("needs one index per input and per output"));
            }
            if !(0.0..=1.0).contains(&rule.weight) {
                return Err(bad("weight must be in [0, 1]"));
            }
            let mut literals = [0u8; MAX_INPUTS];
            let mut len = 0u8;
            for (i, &idx) in rule.antecedent.iter().enumerate() {
                if idx == 0 {
                    continue;
                }
                if idx.unsigned_abs() as usize > spec.inputs[i].terms.len() {
                    return Err(bad("names an input term that does not exist"));
                }
                let slot = slot_base[i] + idx.unsigned_abs() - 1;
                literals[len as usize] = if idx < 0 { slot | NOT_BIT } else { slot };
                len += 1;
            }
            if len == 0 {
                return Err(bad("has no condition"));
            }
            for (o, &idx) in rule.consequent.iter().enumerate() {
                if idx.unsigned_abs() as usize > spec.outputs[o].terms.len() {
                    return Err(bad("names an output term that does not exist"));
                }
            }
            if rule.consequent.iter().all(|&i| i == 0) {
                return Err(bad("has no conclusion"));
            }
            let mut consequent = [0i8; MAX_OUTPUTS];
            consequent[..rule.consequent.len()].copy_from_slice(&rule.consequent);
            let _ = compiled.push(CompiledRule {
                literals,
                len,
                connective: rule.connective,
                weight: rule.weight,
                consequent,
            });
        }
        let index = RuleIndex::new(&spec.rules, &compiled);
        let mut outputs = heapless::Vec::new();
        for v in &spec.outputs {
            let _ = outputs.push(OutputGeometry::of(v));
        }
        let kernel = Kernel::of(&spec);
        Ok(Fis { spec, compiled, index, outputs, kernel })
    }

    /// The definition this system was compiled from.
    pub fn spec(&self) -> &FisSpec {
        &self.spec
    }

    /// Number of inputs.
    pub fn num_inputs(&self) -> usize {
        self.spec.inputs.len()
    }

    /// Number of outputs.
    pub fn num_outputs(&self) -> usize {
        self.spec.outputs.len()
    }

    /// Evaluates the system: fuzzify (inputs clamped to their ranges), fire the rules,
    /// imply, aggregate and defuzzify each output.
    ///
    /// Pure and allocation-free; `outputs` must have exactly one slot per output. A system
    /// that qualifies (both shipped ones do; see [`Fis::has_kernel`]) runs the closed-form
    /// kernel of [`super::kernel`]; any other runs [`Fis::evaluate_general`]. Either way the
    /// result is [`Fis::evaluate_reference`]'s up to floating-point rounding.
    pub fn evaluate(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<Evaluation, EvalError> {
        match &self.kernel {
            Ok(kernel) => {
                self.check_counts(inputs, outputs)?;
                kernel.evaluate(inputs, outputs).map_err(|e| self.not_finite(e.0, inputs[e.0]))
            }
            Err(_) => self.run(inputs, outputs, Path::Indexed),
        }
    }

    /// Whether [`Fis::evaluate`] runs the closed-form kernel for this system: min–max–centroid,
    /// plain AND rules, `trimf`/`trapmf` terms, at most 64 rules and 32 input terms, and
    /// output terms that overlap only pairwise and edge on edge (see [`super::kernel`]).
    /// [`Fis::no_kernel`] says why not.
    pub fn has_kernel(&self) -> bool {
        self.kernel.is_ok()
    }

    /// Why [`Fis::evaluate`] does not run the closed-form kernel for this system, if it
    /// does not.
    pub fn no_kernel(&self) -> Option<NoKernel> {
        self.kernel.as_ref().err().copied()
    }

    /// The general evaluation, which every system can take: only the rules whose terms are
    /// all active are fired, and the implied sets of plain piecewise-linear terms are
    /// integrated in closed form (see [`super::defuzz`]). The result is
    /// [`Fis::evaluate_reference`]'s up to floating-point rounding (a test holds them to
    /// 10⁻¹² of the range; the maxima defuzzifiers may pick another point of a top flat to
    /// within their 10⁻⁹ tolerance), and so is the kernel's.
    pub fn evaluate_general(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<Evaluation, EvalError> {
        self.run(inputs, outputs, Path::Indexed)
    }

    /// The same evaluation done the plain way: every rule fired, and every output set
    /// walked over all its terms' vertices. The slowest of the three; it is what the kernel
    /// and [`Fis::evaluate_general`] are tested against.
    pub fn evaluate_reference(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<Evaluation, EvalError> {
        self.run(inputs, outputs, Path::Reference)
    }

    /// Refuses the wrong number of inputs or outputs.
    fn check_counts(&self, inputs: &[f64], outputs: &[f64]) -> Result<(), EvalError> {
        let spec = &self.spec;
        if inputs.len() != spec.inputs.len() {
            return Err(EvalError::InputCount {
                system: spec.name.clone(),
                expected: spec.inputs.len(),
                got: inputs.len(),
            });
        }
        if outputs.len() != spec.outputs.len() {
            return Err(EvalError::OutputCount {
                system: spec.name.clone(),
                expected: spec.outputs.len(),
                got: outputs.len(),
            });
        }
        Ok(())
    }

    /// Input `i`, `x`, is not a finite number.
    #[cold]
    fn not_finite(&self, i: usize, x: f64) -> EvalError {
        EvalError::NotFinite { index: i, name: self.spec.inputs[i].name.clone(), value: x }
    }

    fn run(&self, inputs: &[f64], outputs: &mut [f64], path: Path) -> Result<Evaluation, EvalError> {
        self.check_counts(inputs, outputs)?;
        if let Some(i) = inputs.iter().position(|x| !x.is_finite()) {
            return Err(self.not_finite(i, inputs[i]));
        }
        let spec = &self.spec;
        let index = &self.index;
        let words = self.compiled.len().div_ceil(64);
        // Pushed, not zeroed: a table sized for the largest system would cost a memset of
        // its own per evaluation.
        let mut degree = heapless::Vec::<f64, DEGREES>::new();
        let mut candidates = index.all;
        let mut slot = 0usize;
        for (i, (var, &x)) in spec.inputs.iter().zip(inputs).enumerate() {
            let x = x.clamp(var.range.0, var.range.1);
            let mut reach = index.dont_care[i];
            for term in &var.terms {
                let m = term.mf.eval(x);
                // At most MAX_TERMS terms of MAX_INPUTS inputs: the table holds them all.
                let _ = degree.push(m);
                if m > 0.0 {
                    let by = &index.by_term[slot % DEGREES];
                    reach.iter_mut().zip(by).take(words).for_each(|(r, b)| *r |= b);
                }
                slot += 1;
            }
            candidates.iter_mut().zip(&reach).take(words).for_each(|(c, r)| *c &= r);
        }
        if path == Path::Reference {
            candidates = index.all;
        } else {
            candidates.iter_mut().zip(&index.always).take(words).for_each(|(c, a)| *c |= a);
        }

        // Plain comparisons instead of f64::min/max: degrees are never NaN here, and that
        // keeps the loops free of NaN handling.
        let degree_of = |l: u8| {
            let d = degree.get((l & !NOT_BIT) as usize).copied().unwrap_or(0.0);
            if l & NOT_BIT != 0 { 1.0 - d } else { d }
        };
        let mut fired = heapless::Vec::<(u16, f64), MAX_RULES>::new();
        for (w, &word) in candidates.iter().enumerate().take(words) {
            let mut bits = word;
            while bits != 0 {
                let r = w * 64 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let rule = &self.compiled[r];
                let lits = &rule.literals[..rule.len as usize];
                let mut acc = degree_of(lits[0]);
                let rest = lits[1..].iter().map(|&l| degree_of(l));
                match (rule.connective, spec.and_method, spec.or_method) {
                    (Connective::And, AndMethod::Min, _) => {
                        rest.for_each(|m| acc = if m < acc { m } else { acc })
                    }
                    (Connective::And, AndMethod::Prod, _) => rest.for_each(|m| acc *= m),
                    (Connective::Or, _, OrMethod::Max) => {
                        rest.for_each(|m| acc = if m > acc { m } else { acc })
                    }
                    (Connective::Or, _, OrMethod::Probor) => rest.for_each(|m| acc = acc + m - acc * m),
                }
                let strength = acc * rule.weight;
                if strength > 0.0 {
                    // One entry per rule at most, and the capacity is MAX_RULES.
                    let _ = fired.push((r as u16, strength));
                }
            }
        }

        let mut report = Evaluation::default();
        for (o, var) in spec.outputs.iter().enumerate() {
            let mut consequents = heapless::Vec::<Consequent, MAX_RULES>::new();
            let conclusion = |r: u16| self.compiled[r as usize].consequent[o];
            match defuzz::merging(spec.implication, spec.aggregation) {
                // Rules naming the same (term, NOT) merge into one consequent, so the walk's
                // work is bounded by the terms, not the rules (see `defuzz::merging`).
                Some(merge) => {
                    let mut slots = [0.0f64; 2 * MAX_TERMS];
                    for &(r, w) in &fired {
                        let c = conclusion(r);
                        if c != 0 {
                            let s = &mut slots
                                [(2 * (c.unsigned_abs() as usize - 1) + (c < 0) as usize) % (2 * MAX_TERMS)];
                            *s = merge.combine(*s, w);
                        }
                    }
                    for (slot, &w) in slots.iter().enumerate().take(2 * var.terms.len()) {
                        if w > 0.0 {
                            let _ = consequents.push(Consequent {
                                term: slot / 2,
                                negated: slot % 2 == 1,
                                weight: w,
                            });
                        }
                    }
                }
                None => {
                    for &(r, w) in &fired {
                        let c = conclusion(r);
                        if c != 0 {
                            let c =
                                Consequent { term: c.unsigned_abs() as usize - 1, negated: c < 0, weight: w };
                            let _ = consequents.push(c);
                        }
                    }
                }
            }
            match defuzz::defuzzify(
                var,
                &self.outputs[o],
                &consequents,
                spec.implication,
                spec.aggregation,
                spec.defuzzification,
                path == Path::Indexed,
            ) {
                Some(y) => outputs[o] = y,
                None => {
                    outputs[o] = var.midpoint();
                    report.mark_defaulted(o);
                }
            }
        }
        Ok(report)
    }
}

/// Which evaluation runs: the indexed one, or the plain reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    Indexed,
    Reference,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `evaluate` is the kernel's answer, to the bit, for a system that has one — and the
    /// kernel's answer is not the general path's on every row, so this tells them apart.
    #[test]
    fn evaluate_runs_the_kernel_where_there_is_one() {
        for name in ["force", "angle", "angle-paper"] {
            let fis = Fis::from_file(format!("{}/../fis/{name}.fis", env!("CARGO_MANIFEST_DIR"))).unwrap();
            let kernel = fis.kernel.as_ref().expect("the shipped systems have a kernel");
            let mut differs = 0;
            for k in 0..2000 {
                let x: heapless::Vec<f64, MAX_INPUTS> = fis
                    .inputs
                    .iter()
                    .enumerate()
                    .map(|(i, v)| {
                        let t = ((k * 7919 + i * 104_729) % 1000) as f64 / 1000.0;
                        v.range.0 + t * (v.range.1 - v.range.0)
                    })
                    .collect();
                let (mut y, mut by_kernel, mut general) = ([0.0], [0.0], [0.0]);
                fis.evaluate(&x, &mut y).unwrap();
                kernel.evaluate(&x, &mut by_kernel).unwrap();
                fis.evaluate_general(&x, &mut general).unwrap();
                assert_eq!(y[0].to_bits(), by_kernel[0].to_bits(), "{name} at {x:?}");
                differs += usize::from(y[0].to_bits() != general[0].to_bits());
            }
            assert!(differs > 0, "{name}: the kernel and the general path never differed");
        }
    }
}

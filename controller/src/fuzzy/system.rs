//! A compiled Mamdani fuzzy inference system and its evaluation.
//!
//! A [`Fis`] is built once (from a `.fis` file, see [`super::fis_format`]) into bounded,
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

use super::defuzz::{self, Consequent};
use super::membership::MembershipFunction;

/// Most inputs a system may have.
pub const MAX_INPUTS: usize = 8;
/// Most outputs a system may have.
pub const MAX_OUTPUTS: usize = 4;
/// Most terms (membership functions) one variable may have.
pub const MAX_TERMS: usize = 16;
/// Most rules a system may have.
pub const MAX_RULES: usize = 256;
/// Longest name (of a system, variable or term), in bytes.
pub const MAX_NAME: usize = 32;

/// A bounded name.
pub type Name = heapless::String<MAX_NAME>;

/// One linguistic term of a variable: a name and its membership function.
#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    pub name: Name,
    pub mf: MembershipFunction,
}

/// An input or output variable: its range (the universe of discourse) and its terms.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: Name,
    pub range: (f64, f64),
    pub terms: heapless::Vec<Term, MAX_TERMS>,
}

impl Variable {
    /// Index of the term called `name`.
    pub fn term_index(&self, name: &str) -> Option<usize> {
        self.terms.iter().position(|t| t.name == name)
    }

    /// Midpoint of the range: what an output defaults to when no rule fires.
    pub fn midpoint(&self) -> f64 {
        0.5 * (self.range.0 + self.range.1)
    }
}

/// How the antecedents of one rule combine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Connective {
    And,
    Or,
}

/// One rule, in `.fis` terms: per variable a 1-based term index, 0 for "don't care", a
/// negative index for NOT that term.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    pub antecedent: heapless::Vec<i8, MAX_INPUTS>,
    pub consequent: heapless::Vec<i8, MAX_OUTPUTS>,
    pub weight: f64,
    pub connective: Connective,
}

/// AND operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AndMethod {
    Min,
    Prod,
}

/// OR operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrMethod {
    Max,
    /// Probabilistic OR, `a + b - ab`.
    Probor,
}

/// Implication: how a rule's firing strength shapes its output set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Implication {
    /// Clip the set at the firing strength.
    Min,
    /// Scale the set by the firing strength.
    Prod,
}

/// Aggregation of the implied sets of all rules into one output set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Aggregation {
    Max,
    Sum,
    Probor,
}

/// Defuzzification: how the aggregated set becomes one number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Defuzzification {
    /// Centre of area.
    Centroid,
    /// The abscissa that splits the area in two equal halves.
    Bisector,
    /// Mean of the maxima.
    MeanOfMaximum,
    /// Smallest of the maxima.
    SmallestOfMaximum,
    /// Largest of the maxima.
    LargestOfMaximum,
}

macro_rules! fis_names {
    ($($ty:ident { $($variant:ident => $name:literal),* $(,)? })*) => {$(
        impl $ty {
            /// The method's name in a `.fis` file.
            pub fn fis_name(self) -> &'static str {
                match self { $($ty::$variant => $name),* }
            }
            /// Parses the method's `.fis` name.
            pub fn from_fis_name(s: &str) -> Option<Self> {
                match s { $($name => Some($ty::$variant),)* _ => None }
            }
            /// Every accepted name, for error messages.
            pub const NAMES: &'static [&'static str] = &[$($name),*];
        }
    )*};
}

fis_names! {
    AndMethod { Min => "min", Prod => "prod" }
    OrMethod { Max => "max", Probor => "probor" }
    Implication { Min => "min", Prod => "prod" }
    Aggregation { Max => "max", Sum => "sum", Probor => "probor" }
    Defuzzification {
        Centroid => "centroid",
        Bisector => "bisector",
        MeanOfMaximum => "mom",
        SmallestOfMaximum => "som",
        LargestOfMaximum => "lom",
    }
}

/// A compiled Mamdani system. Build it with [`Fis::from_fis_str`] / [`Fis::from_file`].
#[derive(Debug, Clone, PartialEq)]
pub struct Fis {
    pub name: Name,
    pub and_method: AndMethod,
    pub or_method: OrMethod,
    pub implication: Implication,
    pub aggregation: Aggregation,
    pub defuzzification: Defuzzification,
    pub inputs: heapless::Vec<Variable, MAX_INPUTS>,
    pub outputs: heapless::Vec<Variable, MAX_OUTPUTS>,
    pub rules: heapless::Vec<Rule, MAX_RULES>,
}

/// Why an evaluation was refused. Nothing is written to the outputs then.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error("system '{system}' has {expected} inputs, got {got}")]
    InputCount { system: Name, expected: usize, got: usize },
    #[error("system '{system}' has {expected} outputs, got room for {got}")]
    OutputCount { system: Name, expected: usize, got: usize },
    #[error("input {index} ('{name}') is {value}, not a finite number")]
    NotFinite { index: usize, name: Name, value: f64 },
}

/// What happened during one evaluation, beyond the output values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Evaluation {
    defaulted: u8,
}

impl Evaluation {
    /// True if output `i` fell back to the midpoint of its range because no rule fired
    /// for it (or the fired sets had no area inside the range), as MATLAB does.
    pub fn defaulted(&self, i: usize) -> bool {
        self.defaulted & (1 << i) != 0
    }

    /// True if any output fell back to its midpoint.
    pub fn any_defaulted(&self) -> bool {
        self.defaulted != 0
    }
}

impl Fis {
    /// Number of inputs.
    pub fn num_inputs(&self) -> usize {
        self.inputs.len()
    }

    /// Number of outputs.
    pub fn num_outputs(&self) -> usize {
        self.outputs.len()
    }

    /// Evaluates the system: fuzzify (inputs clamped to their ranges), fire every rule,
    /// imply, aggregate and defuzzify each output.
    ///
    /// Pure and allocation-free; `outputs` must have exactly one slot per output.
    pub fn evaluate(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<Evaluation, EvalError> {
        if inputs.len() != self.inputs.len() {
            return Err(EvalError::InputCount {
                system: self.name.clone(),
                expected: self.inputs.len(),
                got: inputs.len(),
            });
        }
        if outputs.len() != self.outputs.len() {
            return Err(EvalError::OutputCount {
                system: self.name.clone(),
                expected: self.outputs.len(),
                got: outputs.len(),
            });
        }
        let mut degree = [[0.0f64; MAX_TERMS]; MAX_INPUTS];
        for (i, (var, &x)) in self.inputs.iter().zip(inputs).enumerate() {
            if !x.is_finite() {
                return Err(EvalError::NotFinite { index: i, name: var.name.clone(), value: x });
            }
            let x = x.clamp(var.range.0, var.range.1);
            for (t, term) in var.terms.iter().enumerate() {
                degree[i][t] = term.mf.eval(x);
            }
        }

        let mut strength = [0.0f64; MAX_RULES];
        for (r, rule) in self.rules.iter().enumerate() {
            strength[r] = self.fire(rule, &degree) * rule.weight;
        }

        let mut report = Evaluation::default();
        for (o, var) in self.outputs.iter().enumerate() {
            let mut consequents = heapless::Vec::<Consequent, MAX_RULES>::new();
            for (r, rule) in self.rules.iter().enumerate() {
                let idx = rule.consequent[o];
                if idx == 0 || strength[r] <= 0.0 {
                    continue;
                }
                let c = Consequent {
                    term: idx.unsigned_abs() as usize - 1,
                    negated: idx < 0,
                    weight: strength[r],
                };
                // Capacity equals MAX_RULES and there is at most one consequent per rule.
                let _ = consequents.push(c);
            }
            match defuzz::defuzzify(
                var,
                &mut consequents,
                self.implication,
                self.aggregation,
                self.defuzzification,
            ) {
                Some(y) => outputs[o] = y,
                None => {
                    outputs[o] = var.midpoint();
                    report.defaulted |= 1 << o;
                }
            }
        }
        Ok(report)
    }

    fn fire(&self, rule: &Rule, degree: &[[f64; MAX_TERMS]; MAX_INPUTS]) -> f64 {
        let mut acc: Option<f64> = None;
        for (i, &idx) in rule.antecedent.iter().enumerate() {
            if idx == 0 {
                continue;
            }
            let mu = degree[i][idx.unsigned_abs() as usize - 1];
            let mu = if idx < 0 { 1.0 - mu } else { mu };
            acc = Some(match (acc, rule.connective) {
                (None, _) => mu,
                (Some(a), Connective::And) => match self.and_method {
                    AndMethod::Min => a.min(mu),
                    AndMethod::Prod => a * mu,
                },
                (Some(a), Connective::Or) => match self.or_method {
                    OrMethod::Max => a.max(mu),
                    OrMethod::Probor => a + mu - a * mu,
                },
            });
        }
        // Loading guarantees at least one antecedent.
        acc.unwrap_or(0.0)
    }
}

//! What a Mamdani system is, as a `.fis` file says it: its variables and terms, its rules
//! and methods ([`FisSpec`], in bounded inline storage), the limits of that storage, and
//! what checking and evaluating one can refuse or report. `system` compiles and
//! evaluates it; `defuzz` and `kernel` read it.
//!
//! ```
//! use omnifuzz_controller::fuzzy::{Evaluation, spec::MAX_RULES};
//! assert!(MAX_RULES >= 49, "room for a 7 x 7 rule table");
//! assert!(!Evaluation::default().any_defaulted());
//! ```

use super::membership::MembershipFunction;

/// Most inputs a system may have.
pub const MAX_INPUTS: usize = 8;
/// Most outputs a system may have.
pub const MAX_OUTPUTS: usize = 4;
/// Most terms (membership functions) one variable may have.
pub const MAX_TERMS: usize = 16;
/// Most rules a system may have.
pub const MAX_RULES: usize = 256;
// Defined beside the membership functions, whose errors name an unknown type with one
// (a module below this one: importing it back would make a circle).
pub use super::membership::{MAX_NAME, Name};

/// One linguistic term of a variable: a name and its membership function.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Term {
    /// Its name (`Z`, `FA`, …).
    pub name: Name,
    /// Its membership function.
    pub mf: MembershipFunction,
}

/// An input or output variable: its range (the universe of discourse) and its terms.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Variable {
    /// Its name.
    pub name: Name,
    /// The universe of discourse `(min, max)`; inputs are clamped into it.
    pub range: (f64, f64),
    /// Its linguistic terms.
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
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Connective {
    /// All antecedents (the system's AND method).
    And,
    /// Any antecedent (the system's OR method).
    Or,
}

/// One rule, in `.fis` terms: per variable a 1-based term index, 0 for "don't care", a
/// negative index for NOT that term.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Rule {
    /// Per input: the term index (1-based), 0 for don't care, negative for NOT.
    pub antecedent: heapless::Vec<i8, MAX_INPUTS>,
    /// Per output: the term index, likewise.
    pub consequent: heapless::Vec<i8, MAX_OUTPUTS>,
    /// Its weight in `[0, 1]`.
    pub weight: f64,
    /// How its antecedents combine.
    pub connective: Connective,
}

/// AND operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum AndMethod {
    /// The minimum.
    Min,
    /// The product.
    Prod,
}

/// OR operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum OrMethod {
    /// The maximum.
    Max,
    /// Probabilistic OR, `a + b - ab`.
    Probor,
}

/// Implication: how a rule's firing strength shapes its output set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Implication {
    /// Clip the set at the firing strength.
    Min,
    /// Scale the set by the firing strength.
    Prod,
}

/// Aggregation of the implied sets of all rules into one output set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Aggregation {
    /// Pointwise maximum.
    Max,
    /// Pointwise sum.
    Sum,
    /// Pointwise probabilistic OR.
    Probor,
}

/// Defuzzification: how the aggregated set becomes one number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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

/// The definition of a Mamdani system, as a `.fis` file states it. Build one by hand or
/// read one with `Fis::from_fis_str`; `Fis::compile` checks it and makes it runnable.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FisSpec {
    /// The system's name.
    pub name: Name,
    /// The AND operator.
    pub and_method: AndMethod,
    /// The OR operator.
    pub or_method: OrMethod,
    /// How a rule shapes its output set.
    pub implication: Implication,
    /// How the rules' sets combine.
    pub aggregation: Aggregation,
    /// How the combined set becomes a number.
    pub defuzzification: Defuzzification,
    /// The inputs, in order.
    pub inputs: heapless::Vec<Variable, MAX_INPUTS>,
    /// The outputs, in order.
    pub outputs: heapless::Vec<Variable, MAX_OUTPUTS>,
    /// The rules.
    pub rules: heapless::Vec<Rule, MAX_RULES>,
}

/// Why a [`FisSpec`] cannot be compiled.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// No input or no output.
    #[error("a system needs at least one input and one output")]
    NoVariables,
    /// A variable without terms.
    #[error("variable '{0}' has no terms")]
    NoTerms(Name),
    /// A range that is not finite, empty, or wider than an `f64` can hold.
    #[error("variable '{name}': range [{lo}, {hi}] must be finite with min < max")]
    BadRange {
        /// The variable.
        name: Name,
        /// Its minimum.
        lo: f64,
        /// Its maximum.
        hi: f64,
    },
    /// A rule naming what does not exist.
    #[error("rule {rule}: {reason}")]
    BadRule {
        /// The rule, 1-based.
        rule: usize,
        /// What is wrong.
        reason: &'static str,
    },
}

/// Why an evaluation was refused. Nothing is written to the outputs then.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// The wrong number of inputs.
    #[error("system '{system}' has {expected} inputs, got {got}")]
    InputCount {
        /// The system.
        system: Name,
        /// Its inputs.
        expected: usize,
        /// Inputs given.
        got: usize,
    },
    /// Room for the wrong number of outputs.
    #[error("system '{system}' has {expected} outputs, got room for {got}")]
    OutputCount {
        /// The system.
        system: Name,
        /// Its outputs.
        expected: usize,
        /// Room given.
        got: usize,
    },
    /// An input is NaN or infinite.
    #[error("input {index} ('{name}') is {value}, not a finite number")]
    NotFinite {
        /// Its index, 0-based.
        index: usize,
        /// Its name.
        name: Name,
        /// Its value.
        value: f64,
    },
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

    /// Records that output `i` fell back to its midpoint.
    pub(crate) fn mark_defaulted(&mut self, i: usize) {
        self.defaulted |= 1 << i;
    }
}

//! A Mamdani fuzzy inference engine that reads and writes MATLAB `.fis` files.
//!
//! The controller's two systems — the force system of paper Table 2 and the rotation-angle
//! system of Table 3 — are data (`fis/*.fis`), not code: this module loads them into a
//! fixed-capacity [`Fis`] whose [`Fis::evaluate`] allocates nothing, and defuzzifies
//! piecewise-linear sets exactly (see [`defuzz`] for how, and for the sampled fallback's
//! error bound). Systems laid out as controllers usually are (both shipped ones) take the
//! closed-form [`kernel`], which integrates without a walk.
//!
//! ```
//! use omnifuzz_controller::fuzzy::Fis;
//!
//! let fis = Fis::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../fis/force.fis")).unwrap();
//! let mut force = [f64::NAN];
//! // Inputs R2 = 0 (at the target) and R12 = 5 (the obstacle far).
//! fis.evaluate(&[0.0, 5.0], &mut force).unwrap();
//! assert_eq!(force[0], 0.0); // at the target the force is exactly zero
//! ```

pub mod defuzz;
#[cfg(feature = "std")]
pub mod fis_format;
pub mod kernel;
pub mod membership;
pub mod spec;
pub mod system;

#[cfg(feature = "std")]
pub use fis_format::{FisLoadError, FisParseError};
pub use kernel::NoKernel;
pub use membership::{MembershipError, MembershipFunction};
pub use spec::{
    Aggregation, AndMethod, Connective, Defuzzification, EvalError, Evaluation, FisSpec, Implication,
    OrMethod, Rule, SpecError, Term, Variable,
};
pub use system::Fis;

//! The controller of omnifuzz: the paper's two Mamdani fuzzy systems (section 4) and the
//! glue that turns their force and angle into wheel torques by input feedback
//! linearization (eq. 16–17).

pub mod control;
pub mod fuzzy;
pub mod process;

pub use control::{ControlOutput, Controller, ControllerError, FuzzyInputs};

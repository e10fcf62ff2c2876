//! The paper's fuzzy systems, built in: the force system of Table 2 and readings of the
//! garbled Table 3, with the first versions of both kept for the ablation (`fis/README.md` argues each range, shape and rule). They ship
//! inside every binary, so a controller needs no file on disk; a scenario names one as
//! `builtin:<name>` (the default) or points at a `.fis` file instead.
//!
//! ```
//! use omnifuzz_common::scenario::FisRef;
//! use omnifuzz_controller::systems;
//! let angle = systems::load(&FisRef::Builtin("angle".into()))?;
//! assert_eq!(angle.num_inputs(), 3);
//! assert!(systems::load(&FisRef::Builtin("nope".into())).unwrap_err().to_string().contains("angle-paper"));
//! # Ok::<(), omnifuzz_controller::ControllerError>(())
//! ```

#[cfg(feature = "std")]
use std::sync::OnceLock;

#[cfg(feature = "std")]
use omnifuzz_common::scenario::FisRef;

#[cfg(feature = "std")]
use crate::ControllerError;
#[cfg(feature = "std")]
use crate::fuzzy::Fis;

/// The built-in systems: name and `.fis` text.
pub const BUILTIN: [(&str, &str); 6] = [
    ("force", include_str!("../../fis/force.fis")),
    ("force-v1", include_str!("../../fis/force-v1.fis")),
    ("angle", include_str!("../../fis/angle.fis")),
    ("angle-paper", include_str!("../../fis/angle-paper.fis")),
    ("angle-swapped", include_str!("../../fis/angle-swapped.fis")),
    ("angle-v1", include_str!("../../fis/angle-v1.fis")),
];

/// The `.fis` text of a built-in system.
pub fn builtin(name: &str) -> Option<&'static str> {
    builtin_index(name).map(|i| BUILTIN[i].1)
}

fn builtin_index(name: &str) -> Option<usize> {
    BUILTIN.iter().position(|(n, _)| *n == name)
}

/// The names of the built-in systems, for messages.
#[cfg(feature = "std")]
pub fn builtin_names() -> String {
    BUILTIN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

/// Loads a system: a built-in one, or a `.fis` file (a relative path is the working
/// directory's; resolve it against the scenario first, `Scenario::resolve`).
#[cfg(feature = "std")]
pub fn load(r: &FisRef) -> Result<Fis, ControllerError> {
    match r {
        FisRef::Builtin(name) => {
            // Each built-in system is parsed once per process and cloned after: a sweep
            // builds a controller per run, and parsing one system cost as much as about
            // 200 control steps (400 000 instructions).
            static PARSED: [OnceLock<Fis>; BUILTIN.len()] = [const { OnceLock::new() }; BUILTIN.len()];
            let Some(i) = builtin_index(name) else {
                return Err(ControllerError::UnknownBuiltin { name: name.clone(), known: builtin_names() });
            };
            if let Some(fis) = PARSED[i].get() {
                return Ok(fis.clone());
            }
            let fis = Fis::from_fis_str(BUILTIN[i].1, &r.to_string())?;
            Ok(PARSED[i].get_or_init(|| fis).clone())
        }
        FisRef::File(path) => Ok(Fis::from_file(path)?),
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_system_parses_and_equals_its_file() {
        for (name, _) in BUILTIN {
            let built_in = load(&FisRef::Builtin(name.into())).unwrap();
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../fis/{name}.fis"));
            let on_disk = load(&FisRef::File(path)).unwrap();
            assert_eq!(built_in.to_fis_string(), on_disk.to_fis_string(), "{name}");
        }
    }

    #[test]
    fn a_built_in_system_loaded_again_is_the_one_parsed_from_its_text() {
        for (name, text) in BUILTIN {
            let r = FisRef::Builtin(name.into());
            let fresh = Fis::from_fis_str(text, &r.to_string()).unwrap();
            // The first load may come from another test's; every load is the same system.
            for _ in 0..2 {
                assert_eq!(load(&r).unwrap(), fresh, "{name}");
            }
        }
    }
}

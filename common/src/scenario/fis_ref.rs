//! Where a fuzzy system comes from, as a scenario names it.
//!
//! ```
//! use omnifuzz_common::scenario::FisRef;
//! assert_eq!(FisRef::parse("builtin:angle"), FisRef::Builtin("angle".into()));
//! assert_eq!(FisRef::parse("fis/x.fis").to_string(), "fis/x.fis");
//! ```

#[cfg(feature = "std")]
pub use named::FisRef;

#[cfg(feature = "std")]
mod named {
    use std::path::PathBuf;

    use serde::{Deserialize, Serialize};

    /// Where a fuzzy system comes from: one of the systems built into the controller
    /// (`builtin:angle`), or a `.fis` file (a path; relative to the scenario file).
    #[derive(Debug, Clone, PartialEq, Eq, Hash)]
    pub enum FisRef {
        /// A system shipped inside the controller, by name (`force`, `angle`, …).
        Builtin(String),
        /// A `.fis` file.
        File(PathBuf),
    }

    impl FisRef {
        /// The prefix that names a built-in system in a scenario file.
        pub const BUILTIN_PREFIX: &'static str = "builtin:";

        /// Reads a reference as a scenario file writes it.
        pub fn parse(s: &str) -> FisRef {
            match s.strip_prefix(FisRef::BUILTIN_PREFIX) {
                Some(name) => FisRef::Builtin(name.trim_end_matches(".fis").to_string()),
                None => FisRef::File(PathBuf::from(s)),
            }
        }
    }

    impl std::fmt::Display for FisRef {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            match self {
                FisRef::Builtin(name) => write!(f, "{}{name}", FisRef::BUILTIN_PREFIX),
                FisRef::File(p) => write!(f, "{}", p.display()),
            }
        }
    }

    impl Serialize for FisRef {
        fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            s.collect_str(self)
        }
    }

    impl<'de> Deserialize<'de> for FisRef {
        fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<FisRef, D::Error> {
            let s = String::deserialize(d)?;
            if s.trim().is_empty() {
                return Err(serde::de::Error::custom("a FIS reference must not be empty"));
            }
            Ok(FisRef::parse(&s))
        }
    }
}

/// Without the standard library (the processor-in-the-loop target) a system is never
/// named: it arrives parsed. A configuration still carries the field, so that it has the
/// host's layout; the name the host sent is read and dropped.
#[cfg(not(feature = "std"))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct FisRef;

#[cfg(not(feature = "std"))]
impl serde::Serialize for FisRef {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str("")
    }
}

#[cfg(not(feature = "std"))]
impl<'de> serde::Deserialize<'de> for FisRef {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<FisRef, D::Error> {
        <&str as serde::Deserialize>::deserialize(d).map(|_| FisRef)
    }
}

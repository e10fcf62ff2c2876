//! A rig's values written as the `run` flags take them — faults `controller@2.0`, stalls
//! `plant@2:1.5`, CPUs `0-1`, partitions `3:2`, losses `8:4:5` — parsed by the flags' own
//! parsers, so a file and a command line are checked by one rule each, and a bad value in
//! a file is refused on its line.
//!
//! ```
//! use omnifuzz_launcher::rig::text;
//! let kills = omnifuzz_launcher::parse_kills("controller@2,estimator@4.5")?;
//! assert_eq!(text::signals(&kills), "controller@2,estimator@4.5");
//! # Ok::<(), anyhow::Error>(())
//! ```

use crate::faults::{Kill, Stall};
use crate::network::{Loss, Partition};

/// `controller@2,estimator@4.5`.
pub fn signals(kills: &[Kill]) -> String {
    kills.iter().map(|k| format!("{}@{}", k.role, k.at_s)).collect::<Vec<_>>().join(",")
}

/// `plant@2:1.5`.
pub fn stall_list(stalls: &[Stall]) -> String {
    stalls.iter().map(|s| format!("{}@{}:{}", s.role, s.at_s, s.for_s)).collect::<Vec<_>>().join(",")
}

/// `3:2,20:1`.
pub fn partition_list(p: &[Partition]) -> String {
    p.iter().map(|p| format!("{}:{}", p.at_s, p.for_s)).collect::<Vec<_>>().join(",")
}

/// `8:4:5`.
pub fn loss_list(l: &[Loss]) -> String {
    l.iter().map(|l| format!("{}:{}:{}", l.at_s, l.for_s, l.percent)).collect::<Vec<_>>().join(",")
}

/// A field written as a string, parsed by `parse` (whose error becomes the field's).
macro_rules! as_text {
    ($name:ident, $t:ty, $parse:expr, $write:expr) => {
        #[doc = concat!("(De)serializes a `", stringify!($t), "` as its flag's text.")]
        pub mod $name {
            #[allow(unused_imports)]
            use super::*;

            /// As the flag writes it.
            pub fn serialize<S: serde::Serializer>(v: &$t, s: S) -> Result<S::Ok, S::Error> {
                let write: fn(&$t) -> String = $write;
                s.serialize_str(&write(v))
            }

            /// As the flag parses it.
            pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<$t, D::Error> {
                let text = <String as serde::Deserialize>::deserialize(d)?;
                let parse: fn(&str) -> anyhow::Result<$t> = $parse;
                parse(&text).map_err(|e| serde::de::Error::custom(format!("{e:#}")))
            }
        }
    };
}

as_text!(kills, Vec<Kill>, crate::faults::parse_kills, |v| signals(v));
as_text!(terms, Vec<Kill>, crate::faults::parse_terms, |v| signals(v));
as_text!(stalls, Vec<Stall>, crate::faults::parse_stalls, |v| stall_list(v));
as_text!(partitions, Vec<Partition>, crate::network::parse_partitions, |v| partition_list(v));
as_text!(losses, Vec<Loss>, crate::network::parse_losses, |v| loss_list(v));
as_text!(
    cpu_list,
    Option<Vec<usize>>,
    |t| omnifuzz_common::realtime::parse_cpu_list(t).map(Some).map_err(|e| anyhow::anyhow!("pin {t:?}: {e}")),
    |v| v.as_deref().map(omnifuzz_common::realtime::format_cpu_list).unwrap_or_default()
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_list_reads_back_as_it_was_written() {
        let kills = crate::faults::parse_kills("controller@2,estimator@4.5").unwrap();
        assert_eq!(crate::faults::parse_kills(&signals(&kills)).unwrap(), kills);
        let stalls = crate::faults::parse_stalls("plant@2:1.5,controller@0.25:0.125").unwrap();
        assert_eq!(crate::faults::parse_stalls(&stall_list(&stalls)).unwrap(), stalls);
        let p = crate::network::parse_partitions("3:2,20:1").unwrap();
        assert_eq!(crate::network::parse_partitions(&partition_list(&p)).unwrap(), p);
        let l = crate::network::parse_losses("8:4:5,1.5:0.5:100").unwrap();
        assert_eq!(crate::network::parse_losses(&loss_list(&l)).unwrap(), l);
    }
}

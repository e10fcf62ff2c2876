//! A rig under overrides given as TOML: a test plan's case names a rig file and sets fields
//! of it, in the rig's own shape (`[case.faults] kill = "controller@1.5"` over the file's
//! `[faults]`). Tables merge key by key; any other value replaces the one beneath.
//!
//! ```
//! use omnifuzz_launcher::rig::merge;
//! let base: toml::Table = toml::from_str("mode = \"lockstep\"\n[faults]\nrogue = true\n")?;
//! let case: toml::Table = toml::from_str("[faults]\nkill = \"controller@1\"\n")?;
//! let rig = merge::rig(base, case, "case")?;
//! assert!(rig.faults.rogue && rig.faults.kill.len() == 1);
//! assert_eq!(rig.mode, omnifuzz_common::mode::Mode::Lockstep);
//! # Ok::<(), anyhow::Error>(())
//! ```

use super::{Rig, RigError};

/// `over` laid over `base`: a table in both merges key by key, anything else in `over`
/// replaces what `base` has.
pub fn overlay(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(below)), toml::Value::Table(above)) => overlay(below, above),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// The rig `over` makes of `base` (unknown fields refused, as in a file; `source_name`
/// is what errors call it). A role `over` sets replaces the one beneath whole: a command
/// over a remote role is a command, not both.
pub fn rig(mut base: toml::Table, over: toml::Table, source_name: &str) -> Result<Rig, RigError> {
    if let (Some(toml::Value::Table(below)), Some(toml::Value::Table(above))) =
        (base.get_mut("roles"), over.get("roles"))
    {
        for role in above.keys() {
            below.remove(role);
        }
    }
    overlay(&mut base, over);
    // From the merged values, not from text written anew: an error names the field, and no
    // line of a text nobody wrote.
    toml::Value::Table(base).try_into().map_err(|e: toml::de::Error| RigError::Syntax {
        source_name: source_name.to_string(),
        message: e.message().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_merge_and_values_replace() {
        let mut base: toml::Table = toml::from_str("seed = 1\n[output]\ndir = \"a\"\nmcap = true\n").unwrap();
        overlay(&mut base, toml::from_str("seed = 2\n[output]\ndir = \"b\"\n").unwrap());
        assert_eq!(base["seed"].as_integer(), Some(2));
        assert_eq!(base["output"]["dir"].as_str(), Some("b"));
        assert_eq!(base["output"]["mcap"].as_bool(), Some(true));
    }

    #[test]
    fn a_role_set_over_a_rig_replaces_the_role_beneath() {
        let base: toml::Table =
            toml::from_str("[roles]\ncontroller = { remote = { host = \"netns\" } }\n").unwrap();
        let over: toml::Table = toml::from_str("[roles]\ncontroller = { command = [\"./c\"] }\n").unwrap();
        let r = rig(base, over, "case").unwrap();
        assert_eq!(r.roles.controller, crate::rig::RoleSpec::Command(vec!["./c".into()]));
    }

    #[test]
    fn an_override_of_an_unknown_field_is_refused() {
        let err = rig(toml::Table::new(), toml::from_str("[faults]\nkil = \"x\"\n").unwrap(), "case k")
            .unwrap_err()
            .to_string();
        assert!(err.contains("case k") && err.contains("kil"), "{err}");
    }
}

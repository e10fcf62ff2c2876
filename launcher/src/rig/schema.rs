//! The JSON Schema of a rig file (docs/rig.schema.json), for editors: with Taplo or
//! "Even Better TOML", `#:schema ./rig.schema.json` on a rig's first line checks it as it
//! is typed. The parser is the authority; a test holds the schema to the parser's fields.
//!
//! ```
//! let schema: serde_json::Value = serde_json::from_str(omnifuzz_launcher::rig::schema::SCHEMA)?;
//! assert_eq!(schema["additionalProperties"], false);
//! # Ok::<(), serde_json::Error>(())
//! ```

/// The schema's text.
pub const SCHEMA: &str = include_str!("../../../docs/rig.schema.json");

#[cfg(test)]
mod tests {
    use super::*;

    /// Every key path of a JSON value's objects (`faults.kill`, …).
    fn keys(v: &serde_json::Value, at: &str, out: &mut Vec<String>) {
        if let serde_json::Value::Object(m) = v {
            for (k, v) in m {
                let path = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
                out.push(path.clone());
                keys(v, &path, out);
            }
        }
    }

    /// Every property path the schema declares, roles' kinds folded into `roles.<role>`.
    fn declared(schema: &serde_json::Value, at: &str, out: &mut Vec<String>) {
        let Some(props) = schema.get("properties").and_then(|p| p.as_object()) else { return };
        for (k, v) in props {
            let path = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
            out.push(path.clone());
            declared(v, &path, out);
        }
    }

    #[test]
    fn the_schema_declares_exactly_the_fields_the_parser_reads() {
        let schema: serde_json::Value = serde_json::from_str(SCHEMA).unwrap();
        let mut in_schema = Vec::new();
        declared(&schema, "", &mut in_schema);
        // A rig with every field set, as it is written: its keys are every field there is.
        let mut rig = crate::rig::everything();
        rig.scenario = "case-a".into();
        // (cpu and pin exclude each other in a rig that runs; both are fields.)
        rig.placement.pin = Some(vec![0, 1]);
        let json = serde_json::to_value(&rig).unwrap();
        let mut written = Vec::new();
        keys(&json, "", &mut written);
        // The roles' inner shapes are the schema's $defs.role.
        written.retain(|k| !(k.starts_with("roles.") && k.matches('.').count() > 1));
        in_schema.sort();
        written.sort();
        assert_eq!(in_schema, written);
        let role = &schema["$defs"]["role"]["oneOf"];
        assert_eq!(role[0]["const"], "builtin");
        let remote = &role[2]["properties"]["remote"]["properties"];
        for k in ["host", "command", "direct"] {
            assert!(remote.get(k).is_some(), "{k}");
        }
    }
}

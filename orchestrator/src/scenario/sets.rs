//! `--set key=value`: overrides on a scenario, by dotted key.

use super::{Scenario, ScenarioError};

/// Every settable dotted key of a scenario (its leaves), for `--set` error messages.
pub fn settable_keys(scenario: &Scenario) -> Vec<String> {
    fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&key, v, out);
                }
            }
            _ => out.push(prefix.to_string()),
        }
    }
    let mut out = Vec::new();
    if let Ok(v) = toml::Value::try_from(scenario) {
        walk("", &v, &mut out);
    }
    out.sort();
    out
}

/// Applies `key=value` overrides; values are TOML (`1.5`, `true`, `[1, 2]`, `"text"`) or bare text.
pub fn apply_sets(scenario: &Scenario, sets: &[String]) -> Result<Scenario, ScenarioError> {
    let set_err = |field: &str, message: String| ScenarioError {
        file: "--set".into(),
        line: None,
        field: field.to_string(),
        message,
    };
    let mut root = toml::Value::try_from(scenario).map_err(|e| set_err("(scenario)", e.to_string()))?;
    let valid = settable_keys(scenario);
    for set in sets {
        let (key, raw) = set.split_once('=').ok_or_else(|| set_err(set, "expected key=value".into()))?;
        let key = key.trim();
        let value = parse_value(raw.trim());
        let mut node = &mut root;
        let parts: Vec<&str> = key.split('.').collect();
        for (i, part) in parts.iter().enumerate() {
            let table = node
                .as_table_mut()
                .ok_or_else(|| set_err(key, format!("`{}` is not a table", parts[..i].join("."))))?;
            if i + 1 == parts.len() {
                // Switching a tagged table to another `kind` drops the old kind's fields, so the
                // new kind starts from its own defaults.
                if *part == "kind" && table.get("kind") != Some(&value) {
                    table.clear();
                }
                table.insert((*part).to_string(), value.clone());
                break;
            }
            node = table.entry((*part).to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        }
        let candidate: Result<Scenario, _> = root.clone().try_into();
        if let Err(e) = candidate {
            let msg = e.message().to_string();
            let hint = if msg.contains("unknown field") || msg.contains("unknown variant") {
                format!("{msg}\nvalid keys:\n  {}", valid.join("\n  "))
            } else {
                msg
            };
            return Err(set_err(key, hint));
        }
    }
    let mut scenario: Scenario =
        root.try_into().map_err(|e: toml::de::Error| set_err("(scenario)", e.message().to_string()))?;
    scenario.apply_presets();
    scenario.validate().map_err(|e| set_err(&e.field, e.reason))?;
    Ok(scenario)
}

/// A `--set` value as TOML (`1.5`, `[1, 2]`, `'text'`), or as bare text.
pub fn parse_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

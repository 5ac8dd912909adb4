//! Where in a scenario's source a field is: the line of a TOML error, the line that sets a
//! dotted field.

use super::ScenarioError;

pub(crate) fn from_toml_error(origin: &str, source: &str, e: &toml::de::Error) -> ScenarioError {
    let line = e.span().map(|s| source[..s.start.min(source.len())].matches('\n').count() + 1);
    let message = e.message().trim().to_string();
    // Inside an array of tables the span covers the whole array: find the offending line
    // itself, the unknown key's, or the line that gives a role or link no one knows.
    let backticked = |prefix: &str| message.strip_prefix(prefix).and_then(|r| r.split('`').next());
    let target = backticked("unknown field `")
        .map(|key| (key, None))
        .or_else(|| backticked("unknown role `").map(|v| ("role", Some(v))))
        .or_else(|| backticked("unknown link `").map(|v| ("link", Some(v))));
    if let (Some(start), Some((key, value))) = (line, target) {
        let found = source.lines().enumerate().skip(start - 1).find(|(_, l)| {
            l.trim()
                .split_once('=')
                .is_some_and(|(k, v)| k.trim() == key && value.is_none_or(|value| v.trim().trim_matches('"') == value))
        });
        if let Some((i, _)) = found {
            let table = table_at(source, i + 1);
            let field = if table.is_empty() { key.to_string() } else { format!("{table}.{key}") };
            return ScenarioError { file: origin.to_string(), line: Some(i + 1), field, message };
        }
    }
    // serde names unknown fields in the message; the span points at the key.
    let field = e
        .span()
        .and_then(|s| source.get(s.clone()))
        .map(|key| {
            let key = key.trim();
            let table = line.map(|l| table_at(source, l)).unwrap_or_default();
            if table.is_empty() { key.to_string() } else { format!("{table}.{key}") }
        })
        .filter(|f| !f.contains('\n') && f.len() < 80)
        .unwrap_or_else(|| "(syntax)".to_string());
    ScenarioError { file: origin.to_string(), line, field, message }
}

/// The table a header line opens: `[a.b]` is `a.b`, the n-th `[[a]]` (from 0) is `a[n]`.
fn header(t: &str, arrays: &mut std::collections::HashMap<String, usize>) -> Option<String> {
    if let Some(name) = t.strip_prefix("[[").and_then(|r| r.split("]]").next()) {
        let name = name.trim().to_string();
        let n = arrays.entry(name.clone()).or_insert(0);
        *n += 1;
        return Some(format!("{name}[{}]", *n - 1));
    }
    t.strip_prefix('[').and_then(|r| r.split(']').next()).map(|n| n.trim().to_string())
}

/// The table header in force at 1-based `line`.
fn table_at(source: &str, line: usize) -> String {
    let mut table = String::new();
    let mut arrays = Default::default();
    for l in source.lines().take(line) {
        if let Some(t) = header(l.trim(), &mut arrays) {
            table = t;
        }
    }
    table
}

/// Finds the 1-based line that sets dotted `field` (or its closest enclosing table).
pub(crate) fn locate(source: &str, field: &str) -> Option<usize> {
    let mut table = String::new();
    let mut arrays = Default::default();
    let mut best: Option<(usize, usize)> = None; // (matched length, line)
    for (i, l) in source.lines().enumerate() {
        let t = l.trim();
        if let Some(h) = header(t, &mut arrays) {
            table = h;
            if field == table || field.starts_with(&format!("{table}.")) {
                let len = table.len();
                if best.is_none_or(|(b, _)| len > b) {
                    best = Some((len, i + 1));
                }
            }
            continue;
        }
        if let Some((key, _)) = t.split_once('=') {
            let key = key.trim();
            let full = if table.is_empty() { key.to_string() } else { format!("{table}.{key}") };
            if field == full || field.starts_with(&format!("{full}.")) {
                let len = full.len() + 1;
                if best.is_none_or(|(b, _)| len > b) {
                    best = Some((len, i + 1));
                }
            }
        }
    }
    best.map(|(_, line)| line)
}

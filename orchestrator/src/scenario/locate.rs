//! Where in a scenario's source a field is: the line of a TOML error, the line that sets a
//! dotted field.

use super::ScenarioError;

pub(crate) fn from_toml_error(origin: &str, source: &str, e: &toml::de::Error) -> ScenarioError {
    let line = e.span().map(|s| source[..s.start.min(source.len())].matches('\n').count() + 1);
    let message = e.message().trim().to_string();
    // Inside an array of tables (and any internally tagged table) the span covers the whole
    // array: find the offending line itself. serde names what it refuses in backticks: an
    // unknown key (`unknown field `k``), or a value no one knows (`unknown variant `dly``,
    // `unknown role `gps``): the line with that key, or the first one giving that string.
    let named = message.split('`').nth(1);
    let key = message.strip_prefix("unknown field `").and(named);
    if let (Some(start), Some(name)) = (line, named) {
        let found = source.lines().enumerate().skip(start - 1).find_map(|(i, l)| {
            let (k, v) = l.trim().split_once('=')?;
            let (k, v) = (k.trim(), v.split('#').next().unwrap_or(v).trim());
            let hit = match key {
                Some(key) => k == key,
                None => v.strip_prefix('"').and_then(|v| v.strip_suffix('"')) == Some(name),
            };
            hit.then(|| (i, k.to_string()))
        });
        if let Some((i, key)) = found {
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

//! Where in a scenario's source a field is: the line of a TOML error, the line that sets a
//! dotted field.

use super::ScenarioError;

pub(crate) fn from_toml_error(origin: &str, source: &str, e: &toml::de::Error) -> ScenarioError {
    let line = e.span().map(|s| source[..s.start.min(source.len())].matches('\n').count() + 1);
    let message = e.message().trim().to_string();
    let at = |line: usize, field: String| ScenarioError {
        file: origin.to_string(),
        line: Some(line),
        field,
        message: message.clone(),
    };
    let Some(start) = line else {
        return ScenarioError { file: origin.to_string(), line: None, field: "(syntax)".into(), message };
    };
    let lines: Vec<&str> = source.lines().collect();
    let text = lines.get(start - 1).map_or("", |l| l.trim());
    let table = table_at(source, start);
    let join = |key: &str| if table.is_empty() { key.to_string() } else { format!("{table}.{key}") };
    // serde names what it refuses in backticks: an unknown key (`unknown field `k``), or a value
    // (`unknown variant `dly``, `invalid value: integer `-1``): the line with that key or value.
    let named = message.split('`').nth(1);
    let unknown_key = message.strip_prefix("unknown field `").and(named);
    let span_text = e.span().and_then(|s| source.get(s)).unwrap_or("").trim();
    // A table's header (an array of tables, an internally tagged table, a duplicate): the error
    // is somewhere inside it.
    if text.starts_with('[') {
        if let Some((i, field)) = inside(&lines, start, &table, unknown_key, named, &message) {
            return at(i + 1, field);
        }
        return at(start, table);
    }
    if let Some((key, value)) = text.split_once('=') {
        let key = key.trim();
        // The key itself (an unknown one), or its value, named by the key.
        if unknown_key == Some(key) || span_text == key || !value.contains(span_text) || span_text.is_empty() {
            if let Some((i, field)) = inside(&lines, start, &table, unknown_key, named, &message) {
                return at(i + 1, field);
            }
            return at(start, join(key));
        }
        return at(start, join(key));
    }
    // Within a multi-line array or inline table: the value's own key, in its element.
    if let Some((i, field)) = inside(&lines, start, &table, unknown_key, named, &message) {
        return at(i + 1, field);
    }
    let field = if span_text.contains('\n') || span_text.len() >= 80 || span_text.is_empty() {
        "(syntax)".to_string()
    } else {
        join(span_text)
    };
    ScenarioError { file: origin.to_string(), line: Some(start), field, message }
}

/// Looking from the 1-based `start` to the next table header for the line that `message` is
/// about: the unknown `key`, the `value` serde named, or an array of the length it refused; the
/// 0-based line and the field there (`points[1].pos_m` inside a multi-line array).
fn inside(
    lines: &[&str],
    start: usize,
    table: &str,
    key: Option<&str>,
    value: Option<&str>,
    message: &str,
) -> Option<(usize, String)> {
    let length = message
        .strip_prefix("invalid length ")
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse::<usize>().ok());
    // The span of an array of tables covers every element: search them all, to the first header
    // of another table.
    let root = table.split(['.', '[']).next().unwrap_or("").to_string();
    for i in (start - 1)..lines.len() {
        let l = lines[i].trim();
        if i >= start && l.starts_with('[') {
            let name = l.trim_start_matches('[').split([']', '.']).next().unwrap_or("").trim();
            if name != root {
                break;
            }
            continue;
        }
        // Every `k = v` on the line (inline tables hold several).
        for (k, v) in pairs(l) {
            let hit = match (key, value, length) {
                (Some(key), _, _) => k == key,
                (None, _, Some(n)) => v.starts_with('[') && array_len(v) == Some(n),
                (None, Some(value), None) => v == value || v.trim_matches('"') == value,
                _ => false,
            };
            if hit {
                let within = enclosing_array(lines, start - 1, i);
                let here = table_of_line(lines, i);
                let prefix = if here.is_empty() { String::new() } else { format!("{here}.") };
                let field = match within {
                    Some((outer, index))
                        if !l.starts_with(&format!("{outer} ")) && !l.starts_with(&format!("{outer}=")) =>
                    {
                        format!("{prefix}{outer}[{index}].{k}")
                    }
                    _ => format!("{prefix}{k}"),
                };
                return Some((i, field));
            }
        }
    }
    None
}

/// The `key = value` pairs of one line, inline tables' included (`{ at_s = 1, pos_m = [0, 0] }`).
fn pairs(line: &str) -> Vec<(&str, &str)> {
    let body = line.split('#').next().unwrap_or(line);
    let mut out = Vec::new();
    let mut rest = body.trim().trim_start_matches('{').trim_end_matches([',', '}', ' ']);
    while let Some((k, v)) = rest.split_once('=') {
        let k = k.trim().trim_start_matches(['{', ',', ' ']).trim();
        // The value runs to the next top-level comma.
        let (mut depth, mut end) = (0i32, v.len());
        for (j, c) in v.char_indices() {
            match c {
                '[' | '{' => depth += 1,
                ']' | '}' => depth -= 1,
                ',' if depth == 0 => {
                    end = j;
                    break;
                }
                _ => {}
            }
        }
        out.push((k, v[..end].trim().trim_end_matches('}').trim()));
        rest = if end < v.len() { &v[end + 1..] } else { "" };
    }
    out
}

/// The table in force at 0-based `line` of `lines`.
fn table_of_line(lines: &[&str], line: usize) -> String {
    table_at(&lines[..=line].join("\n"), line + 1)
}

/// How many values an array literal holds, if it is one line.
fn array_len(v: &str) -> Option<usize> {
    let inner = v.strip_prefix('[')?.strip_suffix(']')?.trim();
    Some(if inner.is_empty() { 0 } else { inner.split(',').filter(|x| !x.trim().is_empty()).count() })
}

/// The multi-line array the 0-based `line` sits in (`name = [` on a line of its own, at or after
/// `from`), and the element's index in it (one element a line).
fn enclosing_array(lines: &[&str], from: usize, line: usize) -> Option<(String, usize)> {
    for j in (from..line).rev() {
        let l = lines[j].trim();
        if let Some(name) = l.strip_suffix('[').and_then(|h| h.trim_end().strip_suffix('=')) {
            let index = lines[j + 1..line].iter().filter(|x| x.trim().starts_with('{')).count();
            return Some((name.trim().to_string(), index));
        }
    }
    None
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
            // `[[x]]` opens `x[n]`; the array itself is `x`.
            let bare = table.rsplit_once('[').filter(|_| table.ends_with(']')).map_or(table.as_str(), |(b, _)| b);
            if field == table || field == bare || field.starts_with(&format!("{table}.")) {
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
            if field == full || field.starts_with(&format!("{full}.")) || field.starts_with(&format!("{full}[")) {
                let len = full.len() + 1;
                if best.is_none_or(|(b, _)| len > b) {
                    best = Some((len, i + 1));
                }
            }
        }
    }
    best.map(|(_, line)| line)
}

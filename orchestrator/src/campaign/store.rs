//! A campaign's folder, shared by every way of running it:
//!
//! ```text
//! DIR/campaign.json          the campaign (origin and text), written by whoever starts first
//! DIR/runs/<index>/summary.json   one per finished run: its summary and its campaign values
//! ```
//!
//! Every file is written to a temporary name and renamed into place, so a worker killed at
//! any moment leaves either a whole file or none: a run with a `summary.json` is done (and is
//! skipped when the campaign is run again), a run without one is not.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use super::{Campaign, RunSpec};
use crate::scenario::ScenarioError;

/// The file that holds what a campaign folder is a campaign of.
pub const MANIFEST: &str = "campaign.json";

/// The folder of run `index`.
pub fn run_dir(out: &Path, index: u64) -> PathBuf {
    out.join("runs").join(index.to_string())
}

/// The result file of run `index`.
pub fn summary_path(out: &Path, index: u64) -> PathBuf {
    run_dir(out, index).join("summary.json")
}

/// Writes `contents` to `path` whole or not at all (a temporary file in the same folder,
/// synced, then renamed over `path`).
pub fn write_atomic(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(contents)?;
    f.sync_all()?;
    std::fs::rename(&tmp, path)
}

/// Whether run `index` is done: its summary is there and whole.
pub fn is_done(out: &Path, index: u64) -> bool {
    read_run(out, index).is_some()
}

/// Run `index`'s result, if it is done.
pub fn read_run(out: &Path, index: u64) -> Option<Value> {
    let text = std::fs::read_to_string(summary_path(out, index)).ok()?;
    serde_json::from_str::<Value>(&text).ok().filter(|v| v.get("campaign").is_some())
}

/// Writes the campaign into its folder, unless it holds the same campaign already; a folder of
/// another campaign is refused.
pub fn write_manifest(out: &Path, c: &Campaign) -> Result<(), String> {
    let path = out.join(MANIFEST);
    let manifest = json!({
        "name": c.name, "origin": c.origin, "runs": c.len(), "source": c.source, "rebase": c.rebase,
    });
    if let Ok(text) = std::fs::read_to_string(&path) {
        let existing: Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        let same = |k: &str| existing.get(k) == manifest.get(k);
        if same("source") && same("origin") && same("rebase") {
            return Ok(());
        }
        return Err(format!(
            "{} holds another campaign ({}); give another --out",
            out.display(),
            existing.get("name").and_then(Value::as_str).unwrap_or("?")
        ));
    }
    let text = serde_json::to_string_pretty(&manifest).map_err(|e| e.to_string())? + "\n";
    write_atomic(&path, text.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))
}

/// The campaign a folder holds.
pub fn read_manifest(out: &Path) -> Result<Campaign, ScenarioError> {
    let path = out.join(MANIFEST);
    let fail = |message: String| ScenarioError {
        file: path.display().to_string(),
        line: None,
        field: "(file)".into(),
        message,
    };
    let text = std::fs::read_to_string(&path).map_err(|e| fail(format!("{e} (not a campaign folder?)")))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| fail(e.to_string()))?;
    let (Some(origin), Some(source)) = (v["origin"].as_str(), v["source"].as_str()) else {
        return Err(fail("no origin and source".into()));
    };
    let rebase: super::Rebase = serde_json::from_value(v["rebase"].clone()).unwrap_or_default();
    super::parse_rebased(origin, source, &rebase)
}

/// What a finished run records: its summary (as `summary.json` has it) with the campaign's
/// part, and the command that reproduces it.
pub fn run_record(c: &Campaign, spec: &RunSpec, summary: Value) -> Value {
    let mut v = summary;
    let values: serde_json::Map<String, Value> =
        spec.values.iter().map(|(k, x)| (k.clone(), Value::String(x.clone()))).collect();
    v["campaign"] = json!({
        "name": c.name,
        "index": spec.index,
        "values": values,
        "sets": spec.sets,
        "reproduce": c.command(spec.index),
    });
    v
}

/// Records a run that produced no summary (it could not start, or failed): status and reason.
pub fn failed_record(c: &Campaign, spec: &RunSpec, status: &str, reason: &str) -> Value {
    run_record(c, spec, json!({ "status": status, "reason": reason }))
}

/// Writes run `index`'s record atomically.
pub fn write_run(out: &Path, index: u64, record: &Value) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(record).map_err(std::io::Error::other)? + "\n";
    write_atomic(&summary_path(out, index), text.as_bytes())
}

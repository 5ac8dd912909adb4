//! The commands, one module each.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The one file ending in `.ext` in the run folder `path` (or `path` itself, a file): `what`
/// names it in the errors, `missing` says why a folder may have none.
pub fn run_file(path: &Path, ext: &str, what: &str, missing: &str) -> Result<PathBuf> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(path)
        .with_context(|| format!("cannot read the run folder {}", path.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    found.sort();
    match found.as_slice() {
        [one] => Ok(one.clone()),
        [] => bail!("{}: no {what} (*.{ext}) here: {missing}", path.display()),
        many => bail!("{}: several {what}s, name one: {many:?}", path.display()),
    }
}

pub mod bench;
pub mod campaign;
pub mod component;
pub mod firmware;
pub mod info;
pub mod inspect;
pub mod realtime;
pub mod report;
pub mod run;
pub mod study;
pub mod summary;
pub mod view;

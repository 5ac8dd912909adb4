//! `quadbench view RUN_DIR`: the run's `.rrd` in a Rerun viewer, the one whose version wrote it
//! when the testbench has it.
//!
//! The file opens on the whole story in the pinned viewer (0.36.3, the SDK's version) and, once
//! its chunks are in, in the newest one too; but a viewer from 0.37 on has no play state in its
//! blueprint, so there it plays from the start instead of opening at the end. The pinned viewer
//! is the one the test command installs in the testbench's own environment (`target/pyenv`,
//! beside the `release` folder this binary runs from); without it, `rerun` on `PATH`.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use crate::viewer::PINNED;

use anyhow::{Context, Result, bail};

/// The `.rrd` of a run folder (or the file itself).
fn find_rrd(path: &Path) -> Result<PathBuf> {
    Ok(orchestrator::run::recorded::run_file(
        path,
        "rrd",
        ".rrd file",
        "a lean build writes none: open the MCAP with `rerun FILE.mcap`, or `quadbench export-rrd` it",
    )?)
}

/// `quadbench view`.
pub fn view(path: &Path, viewer: Option<PathBuf>) -> Result<ExitCode> {
    let rrd = find_rrd(path)?;
    let rerun = match viewer.or_else(crate::viewer::pinned_viewer) {
        Some(v) => v,
        None => PathBuf::from("rerun"),
    };
    let Some(version) = crate::viewer::version_of(&rerun) else {
        bail!(
            "no Rerun viewer: `{}` does not run. The test command installs the matching one ({PINNED}) in \
             target/pyenv; or `pip install rerun-sdk=={PINNED}`, or give --viewer PATH",
            rerun.display()
        );
    };
    println!("opening {} in rerun {version} ({})", rrd.display(), rerun.display());
    if version != PINNED {
        println!(
            "  note: written for rerun {PINNED}; rerun {version} shows the same layout and series once its chunks are \
             in, but plays from the start (its blueprint has no play state)"
        );
    }
    let status =
        Command::new(&rerun).arg(&rrd).status().with_context(|| format!("cannot start {}", rerun.display()))?;
    Ok(if status.success() { ExitCode::SUCCESS } else { ExitCode::from(2) })
}

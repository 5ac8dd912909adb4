//! `quadbench view RUN_DIR`: the run's `.rrd` in a Rerun viewer, the one whose version wrote it
//! when the testbench has it.
//!
//! The file opens on the whole story in the pinned viewer (0.36.3, the SDK's version) and, once
//! its chunks are in, in the newest one too; but a viewer from 0.37 on has no play state in its
//! blueprint, so there it plays from the start instead of opening at the end. The pinned viewer
//! is the one the test command installs in the testbench's own environment (`target/pyenv`,
//! beside the `release` folder this binary runs from); without it, `rerun` on `PATH`.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

/// The viewer version the `.rrd` writer is (the `rerun` crate's).
pub const PINNED: &str = "0.36.3";
/// How long a spawned viewer gets to answer, for `run --live`.
const START_TIMEOUT: Duration = Duration::from_secs(20);

/// The pinned viewer of the testbench's own environment, if the test command made it.
pub fn pinned_viewer() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    // target/release/quadbench → target/pyenv/bin/rerun
    let rerun = exe.parent()?.parent()?.join("pyenv/bin/rerun");
    (rerun.is_file() && version_of(&rerun).is_some_and(|v| v == PINNED)).then_some(rerun)
}

/// `rerun --version`'s version number (`rerun-cli 0.36.3 [...]`).
fn version_of(rerun: &Path) -> Option<String> {
    let o = Command::new(rerun).arg("--version").stdin(Stdio::null()).output().ok()?;
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    text.split_whitespace().nth(1).map(str::to_string)
}

/// The `.rrd` of a run folder (or the file itself).
fn find_rrd(path: &Path) -> Result<PathBuf> {
    super::run_file(
        path,
        "rrd",
        ".rrd file",
        "a lean build writes none: open the MCAP with `rerun FILE.mcap`, or `quadbench export-rrd` it",
    )
}

/// `quadbench view`.
pub fn view(path: &Path, viewer: Option<PathBuf>) -> Result<ExitCode> {
    let rrd = find_rrd(path)?;
    let rerun = match viewer.or_else(pinned_viewer) {
        Some(v) => v,
        None => PathBuf::from("rerun"),
    };
    let Some(version) = version_of(&rerun) else {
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

/// For `run --live` with no URL: the pinned viewer started and listening, its URL; `None`
/// without one (the live stream then spawns `rerun` from `PATH`).
pub fn spawn_pinned_for_live() -> Option<String> {
    let rerun = pinned_viewer()?;
    let port = std::net::TcpListener::bind("127.0.0.1:0").ok()?.local_addr().ok()?.port();
    // Left running when the run ends (it is the user's window now).
    let _viewer = Command::new(&rerun)
        .args(["--port", &port.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .ok()?;
    let deadline = Instant::now() + START_TIMEOUT;
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        if Instant::now() > deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Some(format!("rerun+http://127.0.0.1:{port}/proxy"))
}

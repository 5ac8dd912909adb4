//! The Rerun viewer the testbench opens: the pinned one of its own environment (`target/pyenv`,
//! beside the `release` folder this binary runs from, made by the test command), else `rerun`
//! on `PATH`; for `view` and for `run --live`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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
pub fn version_of(rerun: &Path) -> Option<String> {
    let o = Command::new(rerun).arg("--version").stdin(Stdio::null()).output().ok()?;
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    text.split_whitespace().nth(1).map(str::to_string)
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

//! Helpers shared by the end-to-end test files.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// A fresh output folder per test, removed when the test passes.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("quadbench-test-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        Self(dir)
    }
    pub fn path(&self, sub: &str) -> PathBuf {
        self.0.join(sub)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// What the tests' Python environment holds: the repository's `quadbench` package (editable,
/// so it is always the checked-out one) and the independent readers the recording tests use.
const REQUIREMENTS: &[&str] =
    &["-e", "python", "rerun-sdk[datafusion]==0.36.3", "mcap", "mcap-protobuf-support", "websockets", "rotorpy==3.0.0"];

/// Runs `quadbench` with `args`, requires it to succeed, and returns what it printed.
pub fn quadbench_ok(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_quadbench"))
        .args(args)
        .stdin(std::process::Stdio::null())
        .output()
        .expect("quadbench runs");
    assert!(
        o.status.success(),
        "quadbench {args:?} failed ({}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Runs `quadbench` with `args` and `--out out`, requires it to end with one of `codes` (0
/// completed, 3 diverged), and returns its `summary.json`.
pub fn run_for_summary(args: &[&str], out: &Path, codes: &[i32]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_quadbench"))
        .args(args)
        .args(["--out", out.to_str().expect("utf-8")])
        .stdin(std::process::Stdio::null())
        .output()
        .expect("quadbench runs");
    assert!(
        o.status.code().is_some_and(|c| codes.contains(&c)),
        "quadbench {args:?} ended with {:?}:\n{}\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary")).expect("json")
}

/// The repository's root.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The newest Rerun viewer on PyPI when this was written (the pinned SDK's files must open well
/// in it too), alone in its own environment: its `rerun` must not shadow the pinned one.
pub const NEWEST_RERUN: &[&str] = &["rerun-sdk==0.46.1", "pillow"];

/// The project-local Python environment (`target/pyenv`), made on first use: the test command
/// does its own set-up, so nothing has to be installed by hand first. Test binaries run one
/// after another and tests in threads, so making it is serialized by a lock file, and a stamp
/// says which requirements it holds.
pub fn python_env() -> PathBuf {
    python_env_with("pyenv", REQUIREMENTS)
}

/// The environment with the newest Rerun viewer (`target/pyenv-rerun-newest`).
pub fn python_env_newest_rerun() -> PathBuf {
    python_env_with("pyenv-rerun-newest", NEWEST_RERUN)
}

fn python_env_with(name: &str, requirements: &[&str]) -> PathBuf {
    let env = root().join("target").join(name);
    let stamp = env.join("quadbench-requirements");
    let wanted = requirements.join(" ");
    std::fs::create_dir_all(root().join("target")).expect("target folder");
    let lock = std::fs::File::create(root().join(format!("target/{name}.lock"))).expect("lock file");
    lock.lock().expect("lock the Python environment");
    if std::fs::read_to_string(&stamp).ok().as_deref() != Some(wanted.as_str()) {
        let run = |cmd: &mut Command, what: &str| {
            let o = cmd.current_dir(root()).output().unwrap_or_else(|e| panic!("{what}: {e}"));
            assert!(
                o.status.success(),
                "{what} failed (the tests need python3 with venv, and PyPI):\n{}\n{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
        };
        run(
            Command::new("python3").args(["-m", "venv", "--clear"]).arg(&env),
            &format!("python3 -m venv target/{name}"),
        );
        run(
            Command::new(env.join("bin/python"))
                .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
                .args(requirements),
            &format!("pip install into target/{name}"),
        );
        std::fs::write(&stamp, &wanted).expect("stamp");
    }
    drop(lock);
    env
}

/// The environment's interpreter.
pub fn python() -> PathBuf {
    python_env().join("bin/python")
}

/// `PATH` with the environment's `bin` first, so that a scenario's `python3` is its interpreter.
pub fn path_with_python() -> std::ffi::OsString {
    let bin = python_env().join("bin");
    let mut paths = vec![bin];
    if let Some(path) = std::env::var_os("PATH") {
        paths.extend(std::env::split_paths(&path));
    }
    std::env::join_paths(paths).expect("PATH")
}

/// Files in /dev/shm that belong to runs of the orchestrator with this pid.
pub fn shm_leftovers(orchestrator_pid: u32) -> Vec<String> {
    let prefix = format!("qb{orchestrator_pid}_");
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// Waits until a run's tick log (`<scenario>.qbticks`) holds `chunks` of the writer's buffers:
/// the run is ticking, and has passed about fifty ticks a buffer.
/// Panics after `timeout`.
pub fn wait_until_recording_grows(log: &Path, chunks: usize, timeout: std::time::Duration) {
    // By bytes, not by growths seen: a buffer's write can be seen half done, which would count
    // twice and cut the run short of the ticks a caller counts on.
    let deadline = std::time::Instant::now() + timeout;
    // Past the header (magic, version, the JSON's length, the JSON), which a long run's drawn
    // reference path makes megabytes long.
    let header = || {
        use std::io::Read;
        let mut b = [0u8; 16];
        std::fs::File::open(log).ok()?.read_exact(&mut b).ok()?;
        Some(16 + u64::from(u32::from_le_bytes([b[12], b[13], b[14], b[15]])))
    };
    let want = (chunks * recording::ticklog::FLUSH_BYTES) as u64;
    while header().is_none_or(|h| std::fs::metadata(log).map_or(0, |m| m.len()) < h + want) {
        assert!(std::time::Instant::now() < deadline, "{} did not grow {chunks} buffers in {timeout:?}", log.display());
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// Runs the `quadbench` under test with the tests' Python environment first in `PATH`; its
/// output, and the orchestrator's pid (to look for its leftovers in shared memory).
pub fn quadbench_with_python(args: &[&str]) -> (std::process::Output, u32) {
    let child = Command::new(env!("CARGO_BIN_EXE_quadbench"))
        .args(args)
        .env("PATH", path_with_python())
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("quadbench starts");
    let pid = child.id();
    (child.wait_with_output().expect("quadbench runs"), pid)
}

/// A scenario in `dir` whose controller is `script` (a Python file written next to it).
pub fn python_scenario(dir: &TempDir, name: &str, script: &str, extra: &str) -> String {
    std::fs::write(dir.path(&format!("{name}.py")), script).expect("script");
    let toml = format!(
        "name = \"{name}\"\nduration_s = 2.0\n{extra}\n[components.controller]\ncommand = [\"python3\", \"{name}.py\"]\n"
    );
    let path = dir.path(&format!("{name}.toml"));
    std::fs::write(&path, toml).expect("scenario");
    path.display().to_string()
}

//! Each of `bench`'s configurations as one run: a fresh `quadbench run` (the testbench, the
//! firmware), the bare iceoryx2 ring, or RotorPy's own simulation.

use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::{Context, Result, bail};
use lockstep::WaitStrategy;

use super::{FIRMWARE_SECONDS, PROCESSES, SE3_TICKS};

/// One busy process per core (`yes > /dev/null`), killed when dropped.
pub(super) struct CompetingLoad(Vec<std::process::Child>);

impl CompetingLoad {
    pub(super) fn start(cores: usize) -> Result<Self> {
        let mut children = Vec::new();
        for _ in 0..cores {
            children.push(
                Command::new("yes").stdout(Stdio::null()).stdin(Stdio::null()).spawn().context("cannot start `yes`")?,
            );
        }
        Ok(Self(children))
    }
}

impl Drop for CompetingLoad {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Plugin {
    RustPid,
    PythonPid,
}

impl Plugin {
    pub(super) fn scenario(self, repo: &Path) -> std::path::PathBuf {
        match self {
            Plugin::RustPid => repo.join("examples/pid-controller/pid.toml"),
            Plugin::PythonPid => repo.join("examples/python-pid/pid.toml"),
        }
    }

    /// Why this row cannot run here, if it cannot.
    pub(super) fn missing(self, repo: &Path) -> Option<String> {
        match self {
            Plugin::RustPid => (!repo.join("target/release/pid-controller").is_file())
                .then(|| "target/release/pid-controller is not built (cargo build --release -p pid-controller)".into()),
            Plugin::PythonPid => {
                let ok = python_path(repo).is_some_and(|path| {
                    Command::new("python3")
                        .args(["-c", "import quadbench"])
                        .env("PATH", path)
                        .output()
                        .is_ok_and(|o| o.status.success())
                });
                (!ok).then(|| {
                    "no python3 with the quadbench package (pip install ./python, or run the tests once)".into()
                })
            }
        }
    }
}

/// `PATH` with the tests' Python environment (`target/pyenv`) first, when it exists.
pub(super) fn python_path(repo: &Path) -> Option<std::ffi::OsString> {
    let mut paths: Vec<std::path::PathBuf> = vec![repo.join("target/pyenv/bin")];
    paths.extend(std::env::split_paths(&std::env::var_os("PATH")?));
    std::env::join_paths(paths).ok()
}

pub(super) fn run_ring(exe: &Path, cycles: u64, wait: WaitStrategy) -> Result<f64> {
    Ok(orchestrator::ring::fly(exe, PROCESSES, cycles, wait)?)
}

/// What one run measured: ticks per second, each process's peak RSS (KiB), and the whole
/// process's wall time, s.
pub(super) type Measured = (f64, Vec<(String, u64)>, f64);

pub(super) fn run_testbench(exe: &Path, scenario: &str, ticks: u64, args: &[String], out: &Path) -> Result<Measured> {
    let duration = format!("duration_s={}", ticks as f64 / 1000.0);
    let mut command = Command::new(exe);
    command.args(["run", scenario, "--set", &duration, "--set", "rate_hz=1000", "--out"]).arg(out).args(args);
    if let Some(path) = exe.parent().and_then(|d| d.parent()).and_then(|t| t.parent()).and_then(python_path) {
        command.env("PATH", path);
    }
    let started = std::time::Instant::now();
    let o = command.stdin(Stdio::null()).output().context("cannot run quadbench")?;
    let end_to_end_s = started.elapsed().as_secs_f64();
    if !o.status.success() {
        bail!("run {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let mut rss = Vec::new();
    if let Some(kib) = summary["orchestrator_peak_rss_kib"].as_u64() {
        rss.push(("orchestrator".to_string(), kib));
    }
    for c in summary["components"].as_array().into_iter().flatten() {
        if let (Some(role), Some(kib)) = (c["role"].as_str(), c["peak_rss_kib"].as_u64()) {
            rss.push((role.to_string(), kib));
        }
    }
    Ok((summary["ticks_per_s"].as_f64().context("summary.json has no ticks_per_s")?, rss, end_to_end_s))
}

/// One [`Kind::Firmware`] row: `betaflight-hover` for [`FIRMWARE_SECONDS`] at `hz`.
pub(super) fn run_firmware(exe: &Path, hz: u32, inprocess: bool, out: &Path) -> Result<Measured> {
    let mut command = Command::new(exe);
    command.args(["run", "betaflight-hover", "--no-record", "--out"]).arg(out);
    command.args(["--set", &format!("duration_s={FIRMWARE_SECONDS}"), "--set", &format!("rate_hz={hz}")]);
    if inprocess {
        command.arg("--inprocess");
    }
    let started = std::time::Instant::now();
    let o = command.stdin(Stdio::null()).output().context("cannot run quadbench")?;
    let end_to_end_s = started.elapsed().as_secs_f64();
    anyhow::ensure!(o.status.success(), "the Betaflight flight failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let rate = s["ticks_per_s"].as_f64().context("no ticks_per_s in summary.json")?;
    Ok((rate, Vec::new(), end_to_end_s))
}

/// One [`Kind::Se3`] row: its ticks/s over [`SE3_TICKS`] (RotorPy's counted inside its loop,
/// quadbench's as every testbench row), no memory figures.
pub(super) fn run_se3(exe: &Path, repo: &Path, rotorpy: bool, out: &Path) -> Result<Measured> {
    let example = repo.join("examples/rotorpy-se3");
    let scenario = example.join("circle.toml");
    let path = python_path(repo).context("no PATH")?;
    if !rotorpy {
        let file = scenario.to_str().context("non-UTF-8 path")?;
        let duration = format!("duration_s={}", SE3_TICKS as f64 / 1000.0);
        let o = Command::new(exe)
            .args(["run", file, "--no-record", "--set", &duration, "--out"])
            .arg(out)
            .env("PATH", &path)
            .stdin(Stdio::null())
            .output()?;
        anyhow::ensure!(o.status.success(), "the SE3Control flight failed:\n{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
        let rate = s["ticks_per_s"].as_f64().context("no ticks_per_s in summary.json")?;
        return Ok((rate, Vec::new(), f64::MAX));
    }
    std::fs::create_dir_all(out)?;
    let result = out.join("rotorpy.json");
    let o = Command::new("python3")
        .arg(example.join("se3.py"))
        .arg("--peer")
        .args([&scenario, &result])
        .arg(format!("{}", SE3_TICKS as f64 / 1000.0))
        .env("PATH", &path)
        .stdin(Stdio::null())
        .output()?;
    anyhow::ensure!(o.status.success(), "RotorPy's flight failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&result)?)?;
    let (ticks, wall_s) = (r["ticks"].as_f64().context("ticks")?, r["wall_time_s"].as_f64().context("wall")?);
    Ok((ticks / wall_s, Vec::new(), f64::MAX))
}

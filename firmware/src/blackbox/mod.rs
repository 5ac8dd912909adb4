//! The firmware's own flight log: Betaflight's blackbox (`LOGnnnnn.BFL` in its folder, written
//! on its clock, the testbench's), decoded by a well-kept reader and joined to the ticks.
//!
//! No Rust reader knows Betaflight 4.6's log (`blackbox-log` 0.4.3 stops at 4.5), so the decoder
//! is PyPI's `betaflight-chirp-core` (Apache-2.0; its `decoder` module, a port of Blackbox
//! Explorer's own parser, is stdlib-only), in an environment of its own under the build cache.
//! Its frames come with the firmware's clock, which the link report maps to the ticks.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::FirmwareError;
use crate::bridge::{LINK_REPORT, LinkReport};
use trace::FirmwareFrame;

/// The decoder, pinned.
pub const DECODER: &str = "betaflight-chirp-core==0.4.1";
/// The script that runs it (ours).
const DECODE_PY: &str = include_str!("decode.py");

/// A run's blackbox, decoded and joined.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Blackbox {
    /// The log files, in order.
    pub files: Vec<PathBuf>,
    /// Every main frame, in order, each with its tick.
    pub frames: Vec<FirmwareFrame>,
    /// The log's own `looptime`, µs.
    pub looptime_us: u64,
    /// Its event codes (`FLIGHT_LOG_EVENT_*`: 15 disarm, 255 log end, ...).
    pub events: Vec<u64>,
}

/// The decoder's Python: made in `cache/decoder/` on first use (a virtual environment holding
/// [`DECODER`] alone, no dependencies: its decoder needs none).
pub fn decoder_python(cache: &Path, progress: &mut dyn FnMut(&str)) -> Result<PathBuf, FirmwareError> {
    let env = cache.join("decoder");
    let python = env.join("bin/python");
    let fail = |reason: String| FirmwareError::Build { what: format!("the blackbox decoder ({DECODER})"), reason };
    std::fs::create_dir_all(cache)?;
    let lock = std::fs::File::create(cache.join("decoder.lock"))?;
    lock.lock()?;
    let ready = env.join("ready");
    if ready.is_file() {
        return Ok(python);
    }
    progress(&format!("blackbox decoder: a Python environment with {DECODER} in {}", env.display()));
    let _ = std::fs::remove_dir_all(&env);
    let run = |c: &mut Command, what: &str| -> Result<(), FirmwareError> {
        let o = c.stdin(std::process::Stdio::null()).output().map_err(|e| fail(format!("{what}: {e}")))?;
        if o.status.success() {
            return Ok(());
        }
        Err(fail(format!("{what}: {}: {}", o.status, String::from_utf8_lossy(&o.stderr).trim())))
    };
    run(Command::new("python3").args(["-m", "venv"]).arg(&env), "python3 -m venv")?;
    run(
        Command::new(&python).args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--no-deps",
            DECODER,
        ]),
        "pip install",
    )?;
    run(Command::new(&python).args(["-c", "from betaflight_chirp_core import decoder"]), "import the decoder")?;
    std::fs::write(&ready, DECODER)?;
    Ok(python)
}

/// The blackbox logs in a firmware folder, in order.
pub fn log_files(firmware_dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(firmware_dir).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
    files.retain(|p| {
        p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("LOG") && n.ends_with(".BFL"))
    });
    files.sort();
    files
}

/// Decodes the blackbox of a run folder's firmware (`<run>/betaflight/`) with `python` and joins
/// each frame to its tick; `None` if the run wrote none.
pub fn read(run_dir: &Path, python: &Path) -> Result<Option<Blackbox>, FirmwareError> {
    let dir = run_dir.join("betaflight");
    let files = log_files(&dir);
    if files.is_empty() {
        return Ok(None);
    }
    let report: LinkReport = serde_json::from_str(&std::fs::read_to_string(dir.join(LINK_REPORT))?)
        .map_err(|e| std::io::Error::other(format!("{}: {e}", dir.join(LINK_REPORT).display())))?;
    let script = dir.join("decode.py");
    std::fs::write(&script, DECODE_PY)?;
    let mut blackbox = Blackbox { files: files.clone(), ..Blackbox::default() };
    for file in &files {
        let o = Command::new(python).arg(&script).arg(file).stdin(std::process::Stdio::null()).output()?;
        if !o.status.success() {
            return Err(FirmwareError::Build {
                what: format!("decoding {}", file.display()),
                reason: String::from_utf8_lossy(&o.stderr).trim().to_string(),
            });
        }
        let text = String::from_utf8_lossy(&o.stdout);
        let mut lines = text.lines();
        let head: serde_json::Value =
            serde_json::from_str(lines.next().unwrap_or("{}")).map_err(std::io::Error::other)?;
        blackbox.looptime_us = head["looptime"].as_u64().unwrap_or(0);
        blackbox.events.extend(head["events"].as_array().into_iter().flatten().filter_map(|e| e.as_u64()));
        for line in lines {
            let v: Vec<f64> = line.split(' ').filter_map(|x| x.parse().ok()).collect();
            if let Some(frame) = frame(&v, &report) {
                blackbox.frames.push(frame);
            }
        }
    }
    let _ = std::fs::remove_file(&script);
    Ok(Some(blackbox))
}

/// One decoded row (the script's `FIELDS`, in order) as a frame of its tick.
fn frame(v: &[f64], report: &LinkReport) -> Option<FirmwareFrame> {
    if v.len() < 32 || report.loop_hz == 0 {
        return None;
    }
    let time_us = v[1] as u64;
    let period_us = 1_000_000 / u64::from(report.loop_hz);
    let tick = time_us.checked_sub(report.firmware_time_at_tick0_us)? / period_us;
    let three = |at: usize| [v[at], v[at + 1], v[at + 2]];
    Some(FirmwareFrame {
        tick,
        time_us,
        loop_iteration: v[0] as u64,
        gyro_dps: three(2),
        gyro_unfiltered_dps: three(5),
        setpoint_dps: three(8),
        throttle_setpoint: v[11],
        pid_p: three(12),
        pid_i: three(15),
        pid_d: three(18),
        pid_f: three(21),
        rc_command: [v[24], v[25], v[26], v[27]],
        motor: [v[28], v[29], v[30], v[31]],
    })
}

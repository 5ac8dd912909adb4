//! Real flight firmware in the loop, on the testbench's clock.
//!
//! - [`Firmware`]: what a firmware backend does (build, start, configure, exchange one tick,
//!   report its state, finish), so that the next firmware is one module beside the first.
//! - [`betaflight`]: Betaflight 4.6.0's SITL, built from its source with the patches under
//!   `firmware/betaflight/patches/` (GPL-3.0, as Betaflight): one clock, the state packets'
//!   time; each packet runs its scheduler until nothing is due and gets exactly one reply; one
//!   thread; no ports (a socket pair its parent made), so any number run side by side.
//! - [`pilot`]: the sticks, from a position loop in angle mode (replaceable), or a script.
//! - [`bridge`]: the firmware in the controller role (`controller.kind = "betaflight"`): the
//!   plant's IMU and the estimate in, its motor outputs as `motor_outputs` commands out, with
//!   the sticks and its own state beside them.
//! - [`blackbox`]: its blackbox log, decoded by a well-kept reader and joined to the ticks.
//!
//! Layering: depends on the contract (`lockstep`) only (and `libc`, for its child's death
//! signal and the link's descriptor).
#![warn(missing_docs)]

use std::path::Path;

pub mod betaflight;
pub mod blackbox;
pub mod bridge;
pub mod pilot;

/// How many RC channels a firmware takes.
pub const RC_CHANNELS: usize = 16;

/// What the firmware's own IMU measures this tick, and the attitude the SITL takes as its own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Imu {
    /// Body rates, FLU, rad/s.
    pub gyro_flu_rad_s: [f64; 3],
    /// Specific force, body FLU, m/s² (`+g` up at rest).
    pub specific_force_flu_mps2: [f64; 3],
    /// Attitude, body to world (world z up), `(w, x, y, z)`.
    pub attitude_wxyz: [f64; 4],
    /// Altitude above the take-off point, m (its barometer).
    pub altitude_m: f64,
}

impl Imu {
    /// Level, still, on the ground.
    pub fn at_rest() -> Self {
        Self {
            gyro_flu_rad_s: [0.0; 3],
            specific_force_flu_mps2: [0.0, 0.0, betaflight::link::STANDARD_GRAVITY_MPS2],
            attitude_wxyz: [1.0, 0.0, 0.0, 0.0],
            altitude_m: 0.0,
        }
    }
}

/// One tick in: the time, the IMU sample (none: lost on its way), and the receiver's frame
/// (none: it heard nothing this tick).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Input {
    /// Simulated time, µs; never decreasing.
    pub time_us: u64,
    /// The IMU sample.
    pub imu: Option<Imu>,
    /// RC channels, µs: roll, pitch, throttle, yaw, AUX1, ...
    pub rc_us: Option<[u16; RC_CHANNELS]>,
}

/// What the firmware says of itself, every tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FcState {
    /// Its clock, µs.
    pub time_us: u64,
    /// Armed.
    pub armed: bool,
    /// In a self-levelling mode (ANGLE or HORIZON).
    pub levelling: bool,
    /// Its failsafe is active (no receiver frames for too long).
    pub failsafe: bool,
    /// Its blackbox log is open.
    pub logging: bool,
    /// Why it will not arm, its own bits (0: it may).
    pub arming_disable_flags: u32,
    /// PID loops run since it started.
    pub pid_cycles: u64,
}

/// One tick out.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Output {
    /// Motor outputs, 0..1, in the firmware's own motor order.
    pub motors: [f64; 4],
    /// Whether its mixer wrote them this tick.
    pub fresh: bool,
    /// Its state.
    pub state: FcState,
}

/// What went wrong with a firmware, with what it printed.
#[derive(Debug, thiserror::Error)]
pub enum FirmwareError {
    /// Building it failed.
    #[error("building {what}: {reason}")]
    Build {
        /// What was being built.
        what: String,
        /// What happened, with the tool's last lines.
        reason: String,
    },
    /// It could not be started or stopped answering.
    #[error("the firmware {exe}: {reason}\n--- the end of its log ({log}) ---\n{tail}")]
    Stopped {
        /// The executable.
        exe: String,
        /// What happened.
        reason: String,
        /// Its log.
        log: String,
        /// The log's last lines.
        tail: String,
    },
    /// Its configuration refused a line.
    #[error("the firmware's CLI refused `{line}`: {answer}")]
    Refused {
        /// The line.
        line: String,
        /// What it answered.
        answer: String,
    },
    /// An I/O error on its link or its files.
    #[error("the firmware's link: {0}")]
    Io(#[from] std::io::Error),
}

/// A firmware backend: built, started in a folder of its own at the testbench's tick rate,
/// configured as a pilot would, then stepped one tick at a time on the testbench's clock.
pub trait Firmware: Sized {
    /// Builds it into `cache` (or finds it built there): its executable. `progress` hears
    /// each step.
    fn build(cache: &Path, progress: &mut dyn FnMut(&str)) -> Result<std::path::PathBuf, FirmwareError>;
    /// Starts `exe` in `dir` (its configuration and logs land there), its loop at `loop_hz`.
    fn start(exe: &Path, dir: &Path, loop_hz: u32) -> Result<Self, FirmwareError>;
    /// Applies `lines` of its own configuration language and makes them stick (this may
    /// restart it): the transcript.
    fn configure(&mut self, lines: &[String]) -> Result<String, FirmwareError>;
    /// One tick: the state in, its outputs and state back.
    fn exchange(&mut self, input: &Input) -> Result<Output, FirmwareError>;
    /// The run is over: it ends what it writes (its logs) and stops.
    fn finish(&mut self) -> Result<(), FirmwareError>;
}

//! Recordings of a run: an MCAP trace (protobuf, opens in Foxglove and Rerun) and a Rerun `.rrd`
//! with a ready-made layout, derived off the lockstep critical path.
//!
//! The orchestrator hands each completed tick to [`Recording::tick`]. With a tick log
//! (`RecordingConfig::log`, what `quadbench run` uses) the tick's bytes are appended to the raw
//! log ([`ticklog`]) on the caller's thread, and one converter thread per file follows the log
//! at idle priority (`SCHED_IDLE`: only CPU time the lockstep leaves) and encodes the MCAP and
//! the `.rrd`; the lockstep never waits for them. Without one the ticks travel over a bounded
//! channel to one writer thread that the run waits for when it falls behind.
//! [`Recording::finish`] (or dropping the [`Recording`]) finalizes both files: the MCAP gets its
//! summary section and CRCs, the `.rrd` its footer. [`recover`] rebuilds them from a log a
//! crash left.
//!
//! ```no_run
//! use recording::{Recording, RecordingConfig};
//! let config = RecordingConfig { mcap: Some("run.mcap".into()), rrd: Some("run.rrd".into()), ..Default::default() };
//! let recording = Recording::start(config).unwrap();
//! // recording.tick(&record) for every tick, recording.event(..) for events
//! let files = recording.finish().unwrap();
//! ```
#![warn(missing_docs)]

pub mod fleet;
#[cfg(feature = "foxglove-live")]
mod foxglove_live;
pub mod live;
mod mcap_chunks;
pub mod mcap_in;
pub mod mcap_out;
pub mod messages;
mod recover;
#[cfg(feature = "rrd")]
pub mod rrd;
#[cfg(not(feature = "rrd"))]
#[path = "rrd_off.rs"]
pub mod rrd;

/// Whether this build writes `.rrd` files and streams to Rerun's viewer (feature `rrd`).
pub const RRD: bool = cfg!(feature = "rrd");
/// Why a lean build has no `.rrd`.
pub const RRD_NOT_BUILT: &str = "this quadbench was built without the Rerun SDK (feature `rrd`, on by default): \
     no .rrd and no live Rerun view; the MCAP opens in Rerun's viewer too";
/// Whether this build serves Foxglove's WebSocket protocol live (feature `foxglove-live`).
pub const FOXGLOVE_LIVE: bool = cfg!(feature = "foxglove-live");
pub mod ticklog;

pub use recover::{Recovered, recover};

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender};
use trace::TickRecord;

pub use trace::{Event, Level};

/// What to write.
#[derive(Clone, Debug, Default)]
pub struct RecordingConfig {
    /// The MCAP file, if any.
    pub mcap: Option<PathBuf>,
    /// The `.rrd` file, if any.
    pub rrd: Option<PathBuf>,
    /// Key/values for the MCAP metadata record `quadbench` (scenario, seed, commands, versions).
    pub metadata: BTreeMap<String, String>,
    /// Files to attach to the MCAP: `(name, media type, bytes)`.
    pub attachments: Vec<(String, String, Vec<u8>)>,
    /// The reference path to draw in 3D (world frame, m).
    pub reference_path: Vec<[f64; 3]>,
    /// Log the 3D scene every this many ticks (the time series get every tick). 0 means 20.
    pub scene_every_ticks: u64,
    /// The run has sensors beyond the paper's exact ones, or a full-state estimate: the `.rrd`
    /// adds each sensor against the truth and the estimated attitude and rates (a Sensors
    /// tab). The plant's `g` (m/s²) gives the true specific force.
    pub sensors: Option<SensorView>,
    /// The vehicle has rotors: the `.rrd` draws them where they are, spinning, and adds a
    /// Vehicle tab (each rotor's speed against its target, the battery, ground contact and the
    /// allocation's saturation).
    pub vehicle: Option<VehicleView>,
    /// Capacity of the channel to the writer thread, in ticks. 0 means 4096 (without a log).
    pub queue_ticks: usize,
    /// The raw tick log the files are derived from (see [`ticklog`]); without one, one writer
    /// thread fed over a channel.
    pub log: Option<PathBuf>,
    /// Keep the log once the files are finished (by default it is deleted then).
    pub keep_log: bool,
    /// Also stream the run, decimated, to these viewers (needs `log`; see [`live`]).
    pub live: Vec<live::LiveTarget>,
    /// Write in the background: the writer thread (and the threads the writers start) run under
    /// `SCHED_IDLE`, so they only ever get CPU time nothing in the testbench wants. For paced
    /// (real-time) runs, where the cores are mostly idle and a writer burst must not delay a tick.
    /// With a tick log the converters are always idle-priority; this makes them convert as the
    /// log grows instead of after the run.
    pub background: bool,
}

/// What the `.rrd`'s sensor series need to know of the vehicle.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SensorView {
    /// `g`, m/s²: the accelerometer's truth is `Rᵀ (ξ̈ + g e₃)`.
    pub gravity_mps2: f64,
    /// The scenario declares sensors: the Sensors tab is shown. Otherwise it is shown only if
    /// the plant's first measurement brings an IMU reading (a swapped-in plant measuring itself):
    /// the layout follows what the components report, not which estimator the scenario named.
    #[serde(default)]
    pub declared: bool,
}

impl SensorView {
    /// Whether the `.rrd` shows the Sensors tab, given the run's first tick.
    pub fn shown(&self, first: &trace::TickRecord) -> bool {
        use lockstep::samples::fresh;
        self.declared || first.measurement.fresh & (fresh::GYRO | fresh::ACCEL) != 0
    }
}

/// What the `.rrd`'s rotor views need to know of the vehicle.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VehicleView {
    /// Each rotor's hub in the body frame, m.
    pub positions_m: Vec<[f64; 3]>,
    /// Each rotor's spin, ±1.
    pub directions: Vec<f64>,
    /// The motors' top speed, rad/s (what a rotor's colour is relative to).
    pub speed_max_rad_s: f64,
    /// A flight controller flies it (the command carries RC channels and the controller's own
    /// state): its sticks and arming state get a tab of their own.
    pub flight_controller: bool,
}

/// Why recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// File I/O.
    #[error("{path}: {reason}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// The MCAP writer failed.
    #[error("MCAP {path}: {reason}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// The Rerun writer failed.
    #[error("Rerun {path}: {reason}")]
    Rerun {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// The writer thread is gone (it failed earlier or panicked).
    #[error("the recording thread stopped: {0}")]
    Thread(String),
}

/// The files a recording produced.
#[derive(Clone, Debug, Default)]
pub struct RecordingFiles {
    /// The MCAP file and how many messages it holds.
    pub mcap: Option<(PathBuf, u64)>,
    /// The `.rrd` file.
    pub rrd: Option<PathBuf>,
}

// A tick travels by value: the bounded channel's slots are preallocated, so recording a tick
// allocates nothing on the orchestrator's thread (a Box would be one malloc per tick).
#[allow(clippy::large_enum_variant)]
enum Msg {
    Tick(TickRecord),
    Event(Event),
    Metadata(String, BTreeMap<String, String>),
    Firmware(Vec<trace::FirmwareFrame>),
}

/// A recording in progress: a writer thread fed over a bounded channel, or a tick log with
/// its converters.
pub struct Recording {
    tx: Option<Sender<Msg>>,
    handle: Option<JoinHandle<Result<RecordingFiles, RecordingError>>>,
    logged: Option<Logged>,
}

/// The tick log and the threads that follow it.
struct Logged {
    writer: std::sync::Mutex<ticklog::LogWriter>,
    /// The deferred converters' channels: closed (dropped) when the run is over.
    held: Vec<crossbeam_channel::Sender<()>>,
    path: PathBuf,
    keep: bool,
    converters: Vec<JoinHandle<Result<RecordingFiles, RecordingError>>>,
    /// Each closes when its live-view thread has ended.
    live: Vec<Receiver<()>>,
}

/// How long the end of a run waits for the live view to send what it has.
const LIVE_JOIN_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);

impl Recording {
    /// Opens the files and starts the writer thread (or the log and its converters).
    pub fn start(config: RecordingConfig) -> Result<Self, RecordingError> {
        if let Some(log) = config.log.clone() {
            return Self::start_logged(config, log);
        }
        let capacity = if config.queue_ticks == 0 { 4096 } else { config.queue_ticks };
        let (tx, rx) = crossbeam_channel::bounded(capacity);
        let (ready_tx, ready_rx) = crossbeam_channel::bounded(1);
        let handle = std::thread::Builder::new()
            .name("recording".into())
            .spawn(move || {
                if config.background {
                    // Best effort: a writer at normal priority is still correct, only less polite.
                    let _ = lower_to_idle();
                }
                // The writers are created on this thread, so that the threads they start
                // (Rerun's batcher and file writer) inherit its scheduling policy.
                let opened = (|| {
                    let mcap = config.mcap.as_ref().map(|p| mcap_out::McapOut::create(p, &config)).transpose()?;
                    let rrd = config.rrd.as_ref().map(|p| rrd::RrdFile::create(p, &config)).transpose()?;
                    Ok::<_, RecordingError>((mcap, rrd))
                })();
                match opened {
                    Ok((mcap, rrd)) => {
                        let _ = ready_tx.send(Ok(()));
                        write_loop(rx, mcap, rrd)
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        Ok(RecordingFiles::default())
                    }
                }
            })
            .map_err(|e| RecordingError::Thread(e.to_string()))?;
        // A bad path fails here, before the run starts.
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self { tx: Some(tx), handle: Some(handle), logged: None }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => Err(RecordingError::Thread("the writer did not start".into())),
        }
    }

    fn start_logged(config: RecordingConfig, log: PathBuf) -> Result<Self, RecordingError> {
        let mut writer = ticklog::LogWriter::create(&log, &ticklog::Header::of(&config))?;
        let written = writer.written();
        let live = config.background;
        let mut converters = Vec::new();
        let mut held = Vec::new();
        let outputs = [config.mcap.clone().map(Output::Mcap), config.rrd.clone().map(Output::Rrd)];
        for output in outputs.into_iter().flatten() {
            let (flushed_tx, flushed_rx) = crossbeam_channel::bounded(1);
            // Deferred, a converter has nothing to do with each buffer: waking it would only
            // take a core from the lockstep. It hears that the run is over when the channel
            // closes, and looks at the backlog on its own now and then.
            if live {
                writer.notify(flushed_tx);
            } else {
                held.push(flushed_tx);
            }
            let (ready_tx, ready_rx) = crossbeam_channel::bounded(1);
            let (config, log, written) = (config.clone(), log.clone(), std::sync::Arc::clone(&written));
            let handle = std::thread::Builder::new()
                .name(format!("convert-{}", output.kind()))
                .spawn(move || {
                    // Best effort: at normal priority it is still correct, only less polite.
                    let _ = lower_to_idle();
                    let opened = ticklog::LogReader::open(&log).and_then(|r| Ok((r, output.create(&config)?)));
                    match opened {
                        Ok((reader, sink)) => {
                            let _ = ready_tx.send(Ok(()));
                            follow(reader, sink, &flushed_rx, &written, live)
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(e));
                            Ok(RecordingFiles::default())
                        }
                    }
                })
                .map_err(|e| RecordingError::Thread(e.to_string()))?;
            match ready_rx.recv() {
                Ok(Ok(())) => converters.push(handle),
                Ok(Err(e)) => {
                    let _ = handle.join();
                    return Err(e);
                }
                Err(_) => return Err(RecordingError::Thread("a converter did not start".into())),
            }
        }
        let mut live = Vec::new();
        for target in config.live.clone() {
            let (flushed_tx, flushed_rx) = crossbeam_channel::bounded(1);
            writer.notify(flushed_tx);
            let (exited_tx, exited_rx) = crossbeam_channel::bounded::<()>(0);
            let (config, log) = (config.clone(), log.clone());
            std::thread::Builder::new()
                .name("live-view".into())
                .spawn(move || {
                    let _exited = exited_tx;
                    let _ = lower_to_idle();
                    live::stream(target, log, config, flushed_rx);
                })
                .map_err(|e| RecordingError::Thread(e.to_string()))?;
            live.push(exited_rx);
        }
        let logged =
            Logged { writer: std::sync::Mutex::new(writer), held, path: log, keep: config.keep_log, converters, live };
        Ok(Self { tx: None, handle: None, logged: Some(logged) })
    }

    /// Records one completed tick: appended to the log (or, without one, handed to the writer,
    /// blocking while it is a full queue behind).
    pub fn tick(&self, record: &TickRecord) -> Result<(), RecordingError> {
        match &self.logged {
            Some(l) => l.with(|w| w.tick(record)),
            None => self.send(Msg::Tick(*record)),
        }
    }

    /// Records an event.
    pub fn event(&self, event: Event) -> Result<(), RecordingError> {
        match &self.logged {
            Some(l) => l.with(|w| w.event(&event)),
            None => self.send(Msg::Event(event)),
        }
    }

    /// Adds a metadata record to the MCAP (e.g. the run's outcome, known only at the end).
    pub fn metadata(&self, name: &str, values: BTreeMap<String, String>) -> Result<(), RecordingError> {
        match &self.logged {
            Some(l) => l.with(|w| w.metadata(name, &values)),
            None => self.send(Msg::Metadata(name.to_string(), values)),
        }
    }

    /// Records the frames of the firmware's own log (its blackbox, decoded after the run and
    /// joined to the ticks): the MCAP's `/firmware/blackbox`, the `.rrd`'s Flight controller tab.
    pub fn firmware(&self, frames: Vec<trace::FirmwareFrame>) -> Result<(), RecordingError> {
        match &self.logged {
            Some(l) => l.with(|w| w.firmware(&frames)),
            None => self.send(Msg::Firmware(frames)),
        }
    }

    fn send(&self, msg: Msg) -> Result<(), RecordingError> {
        match &self.tx {
            Some(tx) => tx.send(msg).map_err(|_| RecordingError::Thread("writer gone".into())),
            None => Err(RecordingError::Thread("already finished".into())),
        }
    }

    /// Finalizes both files and returns what was written.
    pub fn finish(mut self) -> Result<RecordingFiles, RecordingError> {
        self.join()
    }

    fn join(&mut self) -> Result<RecordingFiles, RecordingError> {
        if let Some(logged) = self.logged.take() {
            return logged.finish();
        }
        drop(self.tx.take());
        match self.handle.take() {
            Some(handle) => handle.join().map_err(|_| RecordingError::Thread("the writer panicked".into()))?,
            None => Ok(RecordingFiles::default()),
        }
    }
}

impl Drop for Recording {
    /// A recording that is dropped (an early return, a panic unwinding) is still finalized.
    fn drop(&mut self) {
        let _ = self.join();
    }
}

impl Logged {
    fn with(
        &self,
        f: impl FnOnce(&mut ticklog::LogWriter) -> Result<(), RecordingError>,
    ) -> Result<(), RecordingError> {
        let mut w = self.writer.lock().map_err(|_| RecordingError::Thread("the log writer panicked".into()))?;
        f(&mut w)
    }

    /// The last buffer to the file, the converters told it is over (their channel closes) and
    /// waited for; the log deleted unless kept.
    fn finish(self) -> Result<RecordingFiles, RecordingError> {
        let flushed = match self.writer.into_inner() {
            Ok(mut w) => w.flush(),
            Err(_) => Err(RecordingError::Thread("the log writer panicked".into())),
        };
        drop(self.held);
        let deadline = std::time::Instant::now() + LIVE_JOIN_TIMEOUT;
        for exited in &self.live {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if let Err(crossbeam_channel::RecvTimeoutError::Timeout) = exited.recv_timeout(left) {
                eprintln!("warning: live view: the viewer did not take the end of the run in time; left behind");
            }
        }
        let mut files = RecordingFiles::default();
        let mut first_error = flushed.err();
        for c in self.converters {
            match c.join().map_err(|_| RecordingError::Thread("a converter panicked".into())).and_then(|r| r) {
                Ok(f) => {
                    files.mcap = files.mcap.or(f.mcap);
                    files.rrd = files.rrd.or(f.rrd);
                }
                Err(e) => first_error = first_error.or(Some(e)),
            }
        }
        if let Some(e) = first_error {
            return Err(e);
        }
        if !self.keep {
            let _ = std::fs::remove_file(&self.path);
        }
        Ok(files)
    }
}

/// A file a converter derives from the log.
enum Output {
    Mcap(PathBuf),
    Rrd(PathBuf),
}

/// A file being derived.
enum Sink {
    Mcap(Box<mcap_out::McapPipeline>),
    Rrd(Box<rrd::RrdFile>),
}

impl Output {
    fn kind(&self) -> &'static str {
        match self {
            Output::Mcap(_) => "mcap",
            Output::Rrd(_) => "rrd",
        }
    }

    fn create(&self, config: &RecordingConfig) -> Result<Sink, RecordingError> {
        Ok(match self {
            Output::Mcap(p) => Sink::Mcap(Box::new(mcap_out::McapPipeline::create(p, config)?)),
            Output::Rrd(p) => Sink::Rrd(Box::new(rrd::RrdFile::create(p, config)?)),
        })
    }
}

impl Sink {
    fn apply(&mut self, entry: ticklog::Entry) -> Result<(), RecordingError> {
        use ticklog::Entry;
        match (self, entry) {
            (Sink::Mcap(m), Entry::Tick(r)) => m.tick(&r),
            (Sink::Mcap(m), Entry::Event(e)) => m.event(&e),
            (Sink::Mcap(m), Entry::Metadata(name, values)) => m.metadata(&name, &values),
            (Sink::Mcap(m), Entry::Firmware(frames)) => m.firmware(&frames),
            (Sink::Rrd(o), Entry::Tick(r)) => o.tick(&r),
            (Sink::Rrd(o), Entry::Event(e)) => o.event(&e),
            (Sink::Rrd(_), Entry::Metadata(..)) => Ok(()),
            (Sink::Rrd(o), Entry::Firmware(frames)) => o.firmware(&frames),
        }
    }

    fn finish(self) -> Result<RecordingFiles, RecordingError> {
        let mut files = RecordingFiles::default();
        match self {
            Sink::Mcap(m) => files.mcap = Some(m.finish()?),
            Sink::Rrd(o) => files.rrd = Some(o.finish()?),
        }
        Ok(files)
    }
}

/// How long a live converter sleeps when it has caught up with the log and hears nothing.
const FOLLOW_WAIT: std::time::Duration = std::time::Duration::from_millis(50);
/// How often a deferred converter looks at the backlog.
const BACKLOG_WAIT: std::time::Duration = std::time::Duration::from_millis(250);

/// A converter that waits for the end of the run starts anyway once the log is this far
/// ahead of it (a long run's log stays bounded on disk).
const MAX_BACKLOG_BYTES: u64 = 512 << 20;

/// Converts the log into `sink`, then finishes the file once the writer is gone (its channel
/// closed). `live`: as the log grows (a paced run leaves the cores mostly idle); else only
/// once the run is over, or the log [`MAX_BACKLOG_BYTES`] ahead: converting while the lockstep
/// runs flat out halves its rate even at idle priority (measured: 28-32 k against 64-67 k
/// ticks/s, the encoding's wake-ups and cache traffic on the same two cores), and converting
/// after it is quicker end to end. After a conversion error it converts nothing more but still
/// finishes what it has.
fn follow(
    mut reader: ticklog::LogReader,
    mut sink: Sink,
    flushed: &Receiver<()>,
    written: &std::sync::atomic::AtomicU64,
    live: bool,
) -> Result<RecordingFiles, RecordingError> {
    let mut first_error = None;
    loop {
        let wait = if live { FOLLOW_WAIT } else { BACKLOG_WAIT };
        let over = matches!(flushed.recv_timeout(wait), Err(crossbeam_channel::RecvTimeoutError::Disconnected));
        let behind = written.load(std::sync::atomic::Ordering::Relaxed).saturating_sub(reader.consumed());
        let convert_now = over || live || behind > MAX_BACKLOG_BYTES;
        if convert_now
            && first_error.is_none()
            && let Err(e) = reader.poll(&mut |entry| sink.apply(entry))
        {
            first_error = Some(e);
        }
        if over {
            break;
        }
    }
    let files = sink.finish()?;
    match first_error {
        Some(e) => Err(e),
        None => Ok(files),
    }
}

/// Puts the calling thread under `SCHED_IDLE`.
fn lower_to_idle() -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: 0 };
    #[allow(unsafe_code)]
    // SAFETY: `sched_setscheduler` only reads the `sched_param` passed by reference during the
    // call; pid 0 is the calling thread. Lowering one's own policy needs no privilege.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
    if rc == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

fn write_loop(
    rx: Receiver<Msg>,
    mut mcap: Option<mcap_out::McapOut>,
    mut rrd: Option<rrd::RrdFile>,
) -> Result<RecordingFiles, RecordingError> {
    let mut first_error = None;
    // Keep draining after an error so the producer never blocks on a dead writer.
    for msg in rx {
        if first_error.is_some() {
            continue;
        }
        let result = match &msg {
            Msg::Tick(r) => {
                mcap.as_mut().map_or(Ok(()), |m| m.tick(r)).and_then(|()| rrd.as_mut().map_or(Ok(()), |o| o.tick(r)))
            }
            Msg::Event(e) => {
                mcap.as_mut().map_or(Ok(()), |m| m.event(e)).and_then(|()| rrd.as_mut().map_or(Ok(()), |o| o.event(e)))
            }
            Msg::Metadata(name, values) => mcap.as_mut().map_or(Ok(()), |m| m.metadata(name, values)),
            Msg::Firmware(frames) => mcap
                .as_mut()
                .map_or(Ok(()), |m| m.firmware(frames))
                .and_then(|()| rrd.as_mut().map_or(Ok(()), |o| o.firmware(frames))),
        };
        if let Err(e) = result {
            first_error = Some(e);
        }
    }
    let mut files = RecordingFiles::default();
    if let Some(m) = mcap {
        files.mcap = Some(m.finish()?);
    }
    if let Some(o) = rrd {
        files.rrd = Some(o.finish()?);
    }
    match first_error {
        Some(e) => Err(e),
        None => Ok(files),
    }
}

//! Recordings of a run: an MCAP trace (protobuf, opens in Foxglove and Rerun) and a Rerun `.rrd`
//! with a ready-made layout, written by one writer thread off the lockstep critical path.
//!
//! The orchestrator hands each completed tick to [`Recording::tick`]; the samples travel over a
//! bounded channel, so when the writer cannot keep up the run slows down instead of dropping
//! anything. [`Recording::finish`] (or dropping the [`Recording`]) finalizes both files: the
//! MCAP gets its summary section and CRCs, the `.rrd` its footer.
//!
//! ```no_run
//! use recording::{Recording, RecordingConfig};
//! let config = RecordingConfig { mcap: Some("run.mcap".into()), rrd: Some("run.rrd".into()), ..Default::default() };
//! let recording = Recording::start(config).unwrap();
//! // recording.tick(&record) for every tick, recording.event(..) for events
//! let files = recording.finish().unwrap();
//! ```
#![warn(missing_docs)]

pub mod mcap_in;
pub mod mcap_out;
pub mod messages;
pub mod rrd;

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
    /// Capacity of the channel to the writer thread, in ticks. 0 means 4096.
    pub queue_ticks: usize,
    /// Write in the background: the writer thread (and the threads the writers start) run under
    /// `SCHED_IDLE`, so they only ever get CPU time nothing in the testbench wants. For paced
    /// (real-time) runs, where the cores are mostly idle and a writer burst must not delay a tick.
    pub background: bool,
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
}

/// A recording in progress: a writer thread fed over a bounded channel.
pub struct Recording {
    tx: Option<Sender<Msg>>,
    handle: Option<JoinHandle<Result<RecordingFiles, RecordingError>>>,
}

impl Recording {
    /// Opens the files and starts the writer thread.
    pub fn start(config: RecordingConfig) -> Result<Self, RecordingError> {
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
                    let rrd = config.rrd.as_ref().map(|p| rrd::RrdOut::create(p, &config)).transpose()?;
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
            Ok(Ok(())) => Ok(Self { tx: Some(tx), handle: Some(handle) }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => Err(RecordingError::Thread("the writer did not start".into())),
        }
    }

    /// Records one completed tick. Blocks while the writer is a full queue behind.
    pub fn tick(&self, record: &TickRecord) -> Result<(), RecordingError> {
        self.send(Msg::Tick(*record))
    }

    /// Records an event.
    pub fn event(&self, event: Event) -> Result<(), RecordingError> {
        self.send(Msg::Event(event))
    }

    /// Adds a metadata record to the MCAP (e.g. the run's outcome, known only at the end).
    pub fn metadata(&self, name: &str, values: BTreeMap<String, String>) -> Result<(), RecordingError> {
        self.send(Msg::Metadata(name.to_string(), values))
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
    mut rrd: Option<rrd::RrdOut>,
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

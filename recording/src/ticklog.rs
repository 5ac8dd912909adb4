//! The raw tick log: what the orchestrator has for each completed tick, appended to a file with
//! no encoding and no compression (the samples' own bytes), on the orchestrator's thread. The
//! MCAP and the `.rrd` are derived from it by converters that follow the file as it grows
//! ([`crate::Recording`]), or after a crash ([`crate::recover`]).
//!
//! ```text
//! "QBTICKS\n"  u32 LOG_VERSION  u32 n  n bytes of JSON: the Header (the layout of a tick record,
//!                                      the file names, metadata, attachments, the reference path)
//! then entries: u8 tag, u32 length, length bytes
//!   1 tick       TickRecord::encode (TickRecord::BYTES, the layout the header names)
//!   2 event      u64 t_ns, u64 tick, u8 level, u32 + source, u32 + message
//!   3 metadata   JSON {"name": ..., "values": {...}}
//!   4 firmware   frames of the firmware's own log: each 3 u64 (tick, time µs, loop count)
//!                and 30 f64 (trace::FirmwareFrame's fields in order)
//! ```
//!
//! All little-endian. The writer writes whole buffers of entries; whatever a kill leaves, the
//! reader takes every complete entry and ignores a torn last one, so a log is readable up to
//! its last complete tick after any crash, the orchestrator's SIGKILL included.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use trace::TickRecord;

use crate::{Event, Level, RecordingConfig, RecordingError};

/// The first bytes of every tick log.
pub const MAGIC: &[u8; 8] = b"QBTICKS\n";
/// A tick log's file extension (`<scenario>.qbticks` in the run folder).
pub const EXTENSION: &str = "qbticks";
/// The log's own format version (the samples' layout is in the header).
pub const LOG_VERSION: u32 = 1;
/// The writer hands the file a buffer this full (about fifty ticks): the most a kill loses.
pub const FLUSH_BYTES: usize = 64 * 1024;

const TAG_TICK: u8 = 1;
const TAG_EVENT: u8 = 2;
const TAG_METADATA: u8 = 3;
const TAG_FIRMWARE: u8 = 4;
/// One firmware frame's bytes in the log.
const FIRMWARE_FRAME_BYTES: usize = 3 * 8 + 30 * 8;
/// Firmware frames per log entry (an entry stays far below [`MAX_ENTRY_BYTES`]).
const FIRMWARE_FRAMES_PER_ENTRY: usize = 4096;
/// How much of the log a reader takes in at a time.
const READ_BYTES: u64 = 4 << 20;
/// An entry longer than this is not one the writer wrote (a corrupt length).
const MAX_ENTRY_BYTES: usize = 64 << 20;

/// What a log says about itself: enough to rebuild the recordings without the scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Each part of a tick entry, in order: the sample's type name (with its layout version)
    /// and its length in bytes.
    pub layout: Vec<(String, usize)>,
    /// The MCAP to derive, as a file name in the log's folder.
    pub mcap: Option<String>,
    /// The `.rrd` to derive, likewise.
    pub rrd: Option<String>,
    /// The MCAP metadata record `quadbench`.
    pub metadata: BTreeMap<String, String>,
    /// The MCAP attachments: `(name, media type, bytes)`.
    pub attachments: Vec<(String, String, Vec<u8>)>,
    /// The reference path of the 3D view.
    pub reference_path: Vec<[f64; 3]>,
    /// How often the 3D scene is logged, ticks.
    pub scene_every_ticks: u64,
    /// The sensor series (absent from older logs: none).
    #[serde(default)]
    pub sensors: Option<crate::SensorView>,
    /// The rotor views (absent from older logs: none).
    #[serde(default)]
    pub vehicle: Option<crate::VehicleView>,
}

impl Header {
    /// The header of a log for `config` (its files as names next to the log).
    pub fn of(config: &RecordingConfig) -> Self {
        let name =
            |p: &Option<PathBuf>| p.as_ref().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned());
        Self {
            layout: TickRecord::layout().iter().map(|(n, b)| (n.to_string(), *b)).collect(),
            mcap: name(&config.mcap),
            rrd: name(&config.rrd),
            metadata: config.metadata.clone(),
            attachments: config.attachments.clone(),
            reference_path: config.reference_path.clone(),
            scene_every_ticks: config.scene_every_ticks,
            sensors: config.sensors,
            vehicle: config.vehicle.clone(),
        }
    }

    /// The recording it describes, its files in `dir`.
    pub fn config(&self, dir: &Path) -> RecordingConfig {
        RecordingConfig {
            mcap: self.mcap.as_ref().map(|n| dir.join(n)),
            rrd: self.rrd.as_ref().map(|n| dir.join(n)),
            metadata: self.metadata.clone(),
            attachments: self.attachments.clone(),
            reference_path: self.reference_path.clone(),
            scene_every_ticks: self.scene_every_ticks,
            sensors: self.sensors,
            vehicle: self.vehicle.clone(),
            ..RecordingConfig::default()
        }
    }
}

/// One entry of the log.
#[derive(Clone, Debug, PartialEq)]
pub enum Entry {
    /// A completed tick.
    Tick(Box<TickRecord>),
    /// An event.
    Event(Event),
    /// A metadata record for the MCAP.
    Metadata(String, BTreeMap<String, String>),
    /// Frames of the firmware's own log, joined to their ticks.
    Firmware(Vec<trace::FirmwareFrame>),
}

/// Appends entries to a log; hands the file a buffer at a time.
#[derive(Debug)]
pub struct LogWriter {
    path: PathBuf,
    file: File,
    buf: Vec<u8>,
    /// Told (without blocking) each time a buffer reaches the file.
    flushed: Vec<crossbeam_channel::Sender<()>>,
    /// Bytes handed to the file so far (the header included).
    written: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl LogWriter {
    /// Creates the log and writes its header (whole, before anything else).
    pub fn create(path: &Path, header: &Header) -> Result<Self, RecordingError> {
        let io = |e: std::io::Error| RecordingError::Io { path: path.to_path_buf(), reason: e.to_string() };
        let json = serde_json::to_vec(header).map_err(|e| io(std::io::Error::other(e)))?;
        let mut file = File::create(path).map_err(io)?;
        let mut head = Vec::with_capacity(16 + json.len());
        head.extend_from_slice(MAGIC);
        head.extend_from_slice(&LOG_VERSION.to_le_bytes());
        head.extend_from_slice(&(json.len() as u32).to_le_bytes());
        head.extend_from_slice(&json);
        file.write_all(&head).map_err(io)?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            buf: Vec::with_capacity(FLUSH_BYTES + 4096),
            flushed: Vec::new(),
            written: std::sync::Arc::new(std::sync::atomic::AtomicU64::new(head.len() as u64)),
        })
    }

    /// How many bytes have reached the file, as it goes.
    pub fn written(&self) -> std::sync::Arc<std::sync::atomic::AtomicU64> {
        std::sync::Arc::clone(&self.written)
    }

    /// Someone to tell when a buffer has reached the file.
    pub fn notify(&mut self, tx: crossbeam_channel::Sender<()>) {
        self.flushed.push(tx);
    }

    fn entry(&mut self, tag: u8, body: impl FnOnce(&mut Vec<u8>)) -> Result<(), RecordingError> {
        let start = self.buf.len();
        self.buf.push(tag);
        self.buf.extend_from_slice(&[0; 4]);
        body(&mut self.buf);
        let len = (self.buf.len() - start - 5) as u32;
        self.buf[start + 1..start + 5].copy_from_slice(&len.to_le_bytes());
        if self.buf.len() >= FLUSH_BYTES { self.flush() } else { Ok(()) }
    }

    /// Appends a tick: a copy of its bytes, nothing else.
    pub fn tick(&mut self, r: &TickRecord) -> Result<(), RecordingError> {
        self.entry(TAG_TICK, |b| r.encode(b))
    }

    /// Appends an event.
    pub fn event(&mut self, e: &Event) -> Result<(), RecordingError> {
        self.entry(TAG_EVENT, |b| {
            b.extend_from_slice(&e.t_ns.to_le_bytes());
            b.extend_from_slice(&e.tick.to_le_bytes());
            b.push(match e.level {
                Level::Info => 0,
                Level::Warning => 1,
                Level::Error => 2,
            });
            for text in [&e.source, &e.message] {
                b.extend_from_slice(&(text.len() as u32).to_le_bytes());
                b.extend_from_slice(text.as_bytes());
            }
        })
    }

    /// Appends a metadata record.
    pub fn metadata(&mut self, name: &str, values: &BTreeMap<String, String>) -> Result<(), RecordingError> {
        let json = serde_json::json!({ "name": name, "values": values }).to_string();
        self.entry(TAG_METADATA, |b| b.extend_from_slice(json.as_bytes()))
    }

    /// Appends frames of the firmware's own log.
    pub fn firmware(&mut self, frames: &[trace::FirmwareFrame]) -> Result<(), RecordingError> {
        for batch in frames.chunks(FIRMWARE_FRAMES_PER_ENTRY) {
            self.entry(TAG_FIRMWARE, |b| {
                for f in batch {
                    encode_frame(f, b);
                }
            })?;
        }
        Ok(())
    }

    /// Hands the buffer to the file and tells the followers.
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        if !self.buf.is_empty() {
            self.file
                .write_all(&self.buf)
                .map_err(|e| RecordingError::Io { path: self.path.clone(), reason: e.to_string() })?;
            self.written.fetch_add(self.buf.len() as u64, std::sync::atomic::Ordering::Relaxed);
            self.buf.clear();
        }
        for tx in &self.flushed {
            let _ = tx.try_send(());
        }
        Ok(())
    }
}

/// Reads a log, also while it is being written: each [`LogReader::poll`] gives the entries
/// completed since the last one.
#[derive(Debug)]
pub struct LogReader {
    path: PathBuf,
    file: File,
    pending: Vec<u8>,
    at: usize,
    /// Bytes read from the file so far (the header included).
    read: u64,
    /// The log's header.
    pub header: Header,
}

impl LogReader {
    /// Opens a log and reads its header; refuses a log of another version or sample layout.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let bad = |reason: String| RecordingError::Io { path: path.to_path_buf(), reason };
        let mut file = File::open(path).map_err(|e| bad(e.to_string()))?;
        let mut fixed = [0u8; 16];
        file.read_exact(&mut fixed).map_err(|_| bad("not a tick log: shorter than its header".into()))?;
        if &fixed[..8] != MAGIC {
            return Err(bad("not a tick log (no QBTICKS magic)".into()));
        }
        let version = u32::from_le_bytes([fixed[8], fixed[9], fixed[10], fixed[11]]);
        if version != LOG_VERSION {
            return Err(bad(format!("tick log version {version}; this quadbench reads version {LOG_VERSION}")));
        }
        let n = u32::from_le_bytes([fixed[12], fixed[13], fixed[14], fixed[15]]) as usize;
        let mut json = vec![0u8; n];
        file.read_exact(&mut json).map_err(|_| bad("the header is torn".into()))?;
        let header: Header = serde_json::from_slice(&json).map_err(|e| bad(format!("the header: {e}")))?;
        let ours: Vec<(String, usize)> = TickRecord::layout().iter().map(|(n, b)| (n.to_string(), *b)).collect();
        if header.layout != ours {
            return Err(bad(format!(
                "written with the sample layout {:?}; this quadbench has {ours:?}",
                header.layout
            )));
        }
        Ok(Self { path: path.to_path_buf(), file, pending: Vec::new(), at: 0, read: 16 + n as u64, header })
    }

    /// Bytes of the log read so far.
    pub fn consumed(&self) -> u64 {
        self.read
    }

    /// Hands `each` every entry completed since the last call; a torn last entry waits for
    /// the rest of its bytes (or, after a crash, is never given).
    /// The log is read [`READ_BYTES`] at a time, so that a converter catching up with a long
    /// run holds one chunk in memory, not the whole backlog.
    pub fn poll(&mut self, each: &mut dyn FnMut(Entry) -> Result<(), RecordingError>) -> Result<(), RecordingError> {
        loop {
            let n = (&mut self.file)
                .take(READ_BYTES)
                .read_to_end(&mut self.pending)
                .map_err(|e| RecordingError::Io { path: self.path.clone(), reason: e.to_string() })?;
            self.read += n as u64;
            while let Some((tag, body)) = self.next_entry()? {
                if let Some(entry) = self.decode(tag, body)? {
                    each(entry)?;
                }
            }
            // Keep only the torn tail.
            self.pending.drain(..self.at);
            self.at = 0;
            if n < READ_BYTES as usize {
                return Ok(());
            }
        }
    }

    /// The next whole entry's tag and body range, if there is one.
    fn next_entry(&mut self) -> Result<Option<(u8, std::ops::Range<usize>)>, RecordingError> {
        let rest = &self.pending[self.at..];
        if rest.len() < 5 {
            return Ok(None);
        }
        let len = u32::from_le_bytes([rest[1], rest[2], rest[3], rest[4]]) as usize;
        if len > MAX_ENTRY_BYTES {
            return Err(self.corrupt(format!("an entry of {len} bytes")));
        }
        if rest.len() < 5 + len {
            return Ok(None);
        }
        let body = self.at + 5..self.at + 5 + len;
        let tag = rest[0];
        self.at += 5 + len;
        Ok(Some((tag, body)))
    }

    fn corrupt(&self, what: String) -> RecordingError {
        RecordingError::Io { path: self.path.clone(), reason: format!("corrupt tick log: {what}") }
    }

    fn decode(&self, tag: u8, body: std::ops::Range<usize>) -> Result<Option<Entry>, RecordingError> {
        let b = &self.pending[body];
        match tag {
            TAG_TICK => TickRecord::decode(b)
                .map(|r| Some(Entry::Tick(Box::new(r))))
                .ok_or_else(|| self.corrupt(format!("a tick of {} bytes", b.len()))),
            TAG_EVENT => decode_event(b).map(|e| Some(Entry::Event(e))).ok_or_else(|| self.corrupt("an event".into())),
            TAG_FIRMWARE => b
                .chunks(FIRMWARE_FRAME_BYTES)
                .map(decode_frame)
                .collect::<Option<Vec<_>>>()
                .map(|f| Some(Entry::Firmware(f)))
                .ok_or_else(|| self.corrupt(format!("firmware frames of {} bytes", b.len()))),
            TAG_METADATA => {
                #[derive(Deserialize)]
                struct Metadata {
                    name: String,
                    values: BTreeMap<String, String>,
                }
                let m: Metadata = serde_json::from_slice(b).map_err(|e| self.corrupt(format!("metadata: {e}")))?;
                Ok(Some(Entry::Metadata(m.name, m.values)))
            }
            // An entry of a later writer: skipped, as its length allows.
            _ => Ok(None),
        }
    }
}

fn encode_frame(f: &trace::FirmwareFrame, b: &mut Vec<u8>) {
    for v in [f.tick, f.time_us, f.loop_iteration] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    let values = f.gyro_dps.iter().chain(&f.gyro_unfiltered_dps).chain(&f.setpoint_dps).chain([&f.throttle_setpoint]);
    let terms = f.pid_p.iter().chain(&f.pid_i).chain(&f.pid_d).chain(&f.pid_f).chain(&f.rc_command).chain(&f.motor);
    for v in values.chain(terms) {
        b.extend_from_slice(&v.to_le_bytes());
    }
}

fn decode_frame(b: &[u8]) -> Option<trace::FirmwareFrame> {
    if b.len() != FIRMWARE_FRAME_BYTES {
        return None;
    }
    let u = |i: usize| u64::from_le_bytes(b[8 * i..8 * i + 8].try_into().unwrap_or_default());
    let f = |i: usize| f64::from_bits(u(i));
    let three = |i: usize| [f(i), f(i + 1), f(i + 2)];
    Some(trace::FirmwareFrame {
        tick: u(0),
        time_us: u(1),
        loop_iteration: u(2),
        gyro_dps: three(3),
        gyro_unfiltered_dps: three(6),
        setpoint_dps: three(9),
        throttle_setpoint: f(12),
        pid_p: three(13),
        pid_i: three(16),
        pid_d: three(19),
        pid_f: three(22),
        rc_command: [f(25), f(26), f(27), f(28)],
        motor: [f(29), f(30), f(31), f(32)],
    })
}

fn decode_event(b: &[u8]) -> Option<Event> {
    let u64_at = |i: usize| Some(u64::from_le_bytes(b.get(i..i + 8)?.try_into().ok()?));
    let (t_ns, tick) = (u64_at(0)?, u64_at(8)?);
    let level = match b.get(16)? {
        0 => Level::Info,
        1 => Level::Warning,
        _ => Level::Error,
    };
    let mut at = 17;
    let mut text = || {
        let n = u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?) as usize;
        let s = String::from_utf8_lossy(b.get(at + 4..at + 4 + n)?).into_owned();
        at += 4 + n;
        Some(s)
    };
    let source = text()?;
    let message = text()?;
    Some(Event { t_ns, tick, level, source, message })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header::of(&RecordingConfig { mcap: Some("/x/run.mcap".into()), ..Default::default() })
    }

    #[test]
    fn entries_come_back_as_written_and_a_torn_tail_waits() {
        let dir = std::env::temp_dir().join(format!("qb-ticklog-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("t.qbticks");
        let mut w = LogWriter::create(&path, &header()).expect("create");
        let mut r = LogReader::open(&path).expect("open");
        assert_eq!(r.header.mcap.as_deref(), Some("run.mcap"));
        let mut got = Vec::new();
        let event = Event { t_ns: 5, tick: 1, level: Level::Warning, source: "fault".into(), message: "ü".into() };
        for k in 0..3u64 {
            let mut t = TickRecord::default();
            t.tick.tick = k;
            w.tick(&t).expect("tick");
        }
        w.event(&event).expect("event");
        w.metadata("m", &BTreeMap::from([("a".to_string(), "b".to_string())])).expect("metadata");
        r.poll(&mut |e| {
            got.push(e);
            Ok(())
        })
        .expect("poll");
        assert!(got.is_empty(), "nothing reached the file yet");
        w.flush().expect("flush");
        r.poll(&mut |e| {
            got.push(e);
            Ok(())
        })
        .expect("poll");
        assert_eq!(got.len(), 5);
        assert!(matches!(&got[2], Entry::Tick(t) if t.tick.tick == 2));
        assert_eq!(got[3], Entry::Event(event));
        // A torn entry (a kill mid-write) is not given; its rest completes it.
        let mut bytes = Vec::new();
        let mut t = TickRecord::default();
        t.tick.tick = 3;
        t.encode(&mut bytes);
        let mut f = std::fs::OpenOptions::new().append(true).open(&path).expect("append");
        f.write_all(&[TAG_TICK]).expect("write");
        f.write_all(&(bytes.len() as u32).to_le_bytes()).expect("write");
        f.write_all(&bytes[..10]).expect("write");
        got.clear();
        r.poll(&mut |e| {
            got.push(e);
            Ok(())
        })
        .expect("poll");
        assert!(got.is_empty());
        f.write_all(&bytes[10..]).expect("write");
        r.poll(&mut |e| {
            got.push(e);
            Ok(())
        })
        .expect("poll");
        assert!(matches!(&got[..], [Entry::Tick(t)] if t.tick.tick == 3));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_file_that_is_not_a_log_of_this_layout_is_refused_by_name() {
        let dir = std::env::temp_dir().join(format!("qb-ticklog-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("bad.qbticks");
        std::fs::write(&path, b"hello").expect("write");
        let e = LogReader::open(&path).expect_err("refused").to_string();
        assert!(e.contains("bad.qbticks") && e.contains("not a tick log"), "{e}");
        let mut h = header();
        h.layout[0].0 = "quadbench.Tick.v2".into();
        LogWriter::create(&path, &h).expect("create");
        let e = LogReader::open(&path).expect_err("refused").to_string();
        assert!(e.contains("sample layout"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

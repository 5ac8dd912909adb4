//! The MCAP writer: one channel per stream, protobuf, LZ4 chunks, log time = simulated time.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::Encode;
use trace::TickRecord;

use crate::messages::{self, TickMessages, topics};
use crate::{Event, RecordingConfig, RecordingError};

/// An open MCAP file.
pub struct McapOut {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: Channels,
    /// Scratch space: a tick's messages encoded, then written.
    scratch: Batch,
    messages: u64,
}

type Channels = BTreeMap<&'static str, (u16, u32)>;

/// Adds `T`'s schema and a channel for it on `topic`.
fn add_channel<T: Encode>(
    writer: &mut mcap::Writer<BufWriter<File>>,
    topic: &'static str,
    channels: &mut Channels,
) -> Result<(), mcap::McapError> {
    let schema_id = match T::get_schema() {
        Some(s) => writer.add_schema(&s.name, &s.encoding, &s.data)?,
        None => 0,
    };
    let channel_id = writer.add_channel(schema_id, topic, &T::get_message_encoding(), &BTreeMap::new())?;
    channels.insert(topic, (channel_id, 0));
    Ok(())
}

impl McapOut {
    /// Creates the file, its channels, the metadata record and the attachments.
    pub fn create(path: &Path, config: &RecordingConfig) -> Result<Self, RecordingError> {
        let err = |e: mcap::McapError| RecordingError::Mcap { path: path.to_path_buf(), reason: e.to_string() };
        let file =
            File::create(path).map_err(|e| RecordingError::Io { path: path.to_path_buf(), reason: e.to_string() })?;
        let mut writer = mcap::WriteOptions::new()
            // LZ4, not zstd: the writer thread is the testbench's throughput limit, and floats
            // barely compress. Measured on 40 s at 1 kHz: LZ4 31.2 MB, zstd level 1 27.9 MB, at
            // 15 % less total CPU per tick. Foxglove, Rerun and the Python reader all read LZ4.
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(1 << 20))
            .profile("")
            .library(format!("quadbench {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(err)?;
        let mut channels = BTreeMap::new();
        add_channel::<messages::TrueState>(&mut writer, topics::STATE, &mut channels).map_err(err)?;
        add_channel::<messages::Measurement>(&mut writer, topics::MEASUREMENT, &mut channels).map_err(err)?;
        add_channel::<messages::Estimate>(&mut writer, topics::ESTIMATE, &mut channels).map_err(err)?;
        add_channel::<messages::Command>(&mut writer, topics::COMMAND, &mut channels).map_err(err)?;
        add_channel::<messages::Reference>(&mut writer, topics::REFERENCE, &mut channels).map_err(err)?;
        add_channel::<messages::Disturbance>(&mut writer, topics::DISTURBANCE, &mut channels).map_err(err)?;
        add_channel::<messages::TrackingError>(&mut writer, topics::TRACKING_ERROR, &mut channels).map_err(err)?;
        add_channel::<messages::HopTiming>(&mut writer, topics::TIMING, &mut channels).map_err(err)?;
        add_channel::<foxglove::schemas::FrameTransform>(&mut writer, topics::POSE, &mut channels).map_err(err)?;
        add_channel::<foxglove::schemas::Log>(&mut writer, topics::EVENTS, &mut channels).map_err(err)?;
        writer
            .write_metadata(&mcap::records::Metadata { name: "quadbench".into(), metadata: config.metadata.clone() })
            .map_err(err)?;
        for (name, media_type, data) in &config.attachments {
            writer
                .attach(&mcap::Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: name.clone(),
                    media_type: media_type.clone(),
                    data: std::borrow::Cow::Borrowed(data),
                })
                .map_err(err)?;
        }
        Ok(Self { path: path.to_path_buf(), writer, channels, scratch: Batch::default(), messages: 0 })
    }

    /// Writes one message already encoded.
    fn write_encoded(&mut self, topic: &'static str, t_ns: u64, data: &[u8]) -> Result<(), RecordingError> {
        let path = &self.path;
        let Some((channel_id, sequence)) = self.channels.get_mut(topic) else {
            return Err(RecordingError::Mcap { path: path.clone(), reason: format!("no channel {topic}") });
        };
        *sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: *channel_id,
            sequence: *sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| RecordingError::Mcap { path: path.clone(), reason: e.to_string() })?;
        self.messages += 1;
        Ok(())
    }

    /// Writes every message of one tick.
    pub fn tick(&mut self, r: &TickRecord) -> Result<(), RecordingError> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let written = scratch.tick(&self.path, r).and_then(|()| self.write_batch(&mut scratch));
        self.scratch = scratch;
        written
    }

    /// Writes an event as `foxglove.Log`.
    pub fn event(&mut self, e: &Event) -> Result<(), RecordingError> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let written = scratch.event(&self.path, e).and_then(|()| self.write_batch(&mut scratch));
        self.scratch = scratch;
        written
    }

    /// Writes what `batch` holds, in order, and empties it.
    fn write_batch(&mut self, batch: &mut Batch) -> Result<(), RecordingError> {
        let mut start = 0;
        for item in batch.items.drain(..) {
            match item {
                Item::Message { topic, t_ns, end } => {
                    self.write_encoded(topic, t_ns, &batch.data[start..end])?;
                    start = end;
                }
                Item::Metadata(name, values) => self.metadata(&name, &values)?,
            }
        }
        batch.data.clear();
        batch.ticks = 0;
        Ok(())
    }

    /// Writes a metadata record.
    pub fn metadata(&mut self, name: &str, values: &BTreeMap<String, String>) -> Result<(), RecordingError> {
        self.writer
            .write_metadata(&mcap::records::Metadata { name: name.to_string(), metadata: values.clone() })
            .map_err(|e| RecordingError::Mcap { path: self.path.clone(), reason: e.to_string() })
    }

    /// Writes the summary section and closes the file; returns it and its message count.
    pub fn finish(mut self) -> Result<(PathBuf, u64), RecordingError> {
        self.writer.finish().map_err(|e| RecordingError::Mcap { path: self.path.clone(), reason: e.to_string() })?;
        Ok((self.path, self.messages))
    }
}

fn encode<T: Encode>(path: &Path, msg: &T, buf: &mut Vec<u8>) -> Result<(), RecordingError> {
    msg.encode(buf).map_err(|e| RecordingError::Mcap { path: path.to_path_buf(), reason: e.to_string() })
}

/// One entry of a [`Batch`], in the order written.
enum Item {
    /// A message on `topic`, its bytes up to `end` in the batch's data (from the previous one's).
    Message {
        topic: &'static str,
        t_ns: u64,
        end: usize,
    },
    Metadata(String, BTreeMap<String, String>),
}

/// Messages encoded, in order, waiting for the MCAP writer.
#[derive(Default)]
struct Batch {
    items: Vec<Item>,
    data: Vec<u8>,
    ticks: usize,
}

impl Batch {
    fn push<T: Encode>(&mut self, path: &Path, topic: &'static str, t_ns: u64, msg: &T) -> Result<(), RecordingError> {
        encode(path, msg, &mut self.data)?;
        self.items.push(Item::Message { topic, t_ns, end: self.data.len() });
        Ok(())
    }

    /// Every message of one tick, in the order both writers write them.
    fn tick(&mut self, path: &Path, r: &TickRecord) -> Result<(), RecordingError> {
        let t = r.tick.t_ns;
        let m = TickMessages::from_record(r);
        self.push(path, topics::REFERENCE, t, &m.reference)?;
        self.push(path, topics::DISTURBANCE, t, &m.disturbance)?;
        self.push(path, topics::STATE, t, &m.state)?;
        self.push(path, topics::MEASUREMENT, t, &m.measurement)?;
        self.push(path, topics::ESTIMATE, t, &m.estimate)?;
        self.push(path, topics::COMMAND, t, &m.command)?;
        self.push(path, topics::TRACKING_ERROR, t, &m.tracking_error)?;
        self.push(path, topics::TIMING, t, &m.timing)?;
        self.push(path, topics::POSE, t, &m.pose)?;
        self.ticks += 1;
        Ok(())
    }

    /// An event as `foxglove.Log`.
    fn event(&mut self, path: &Path, e: &Event) -> Result<(), RecordingError> {
        self.push(path, topics::EVENTS, e.t_ns, &messages::log(e))
    }
}

/// Ticks per batch handed from the encoder to the writer (~300 KiB of messages).
const BATCH_TICKS: usize = 256;
/// Batches in flight between them: the encoder may run this far ahead.
const BATCHES: usize = 4;

/// An MCAP file written by two threads: the caller's encodes each tick's protobuf messages into
/// a batch, a writer thread of its own frames and compresses them ([`McapOut`]). The converter
/// of a recording uses it: after the lockstep, the MCAP is what the run waits for (its LZ4
/// chunks take about half its time) while the `.rrd` converter is done in half of it, so
/// taking the encoding off the writer's thread shortens the run's tail. Messages, sequences
/// and bytes are those [`McapOut`] writes alone.
pub struct McapPipeline {
    path: PathBuf,
    batch: Batch,
    full: Option<crossbeam_channel::Sender<Batch>>,
    empty: crossbeam_channel::Receiver<Batch>,
    writer: Option<std::thread::JoinHandle<Result<(PathBuf, u64), RecordingError>>>,
}

impl McapPipeline {
    /// Creates the file (as [`McapOut::create`]) and starts its writer thread, which inherits
    /// the caller's scheduling (a converter's `SCHED_IDLE`).
    pub fn create(path: &Path, config: &RecordingConfig) -> Result<Self, RecordingError> {
        let mut out = McapOut::create(path, config)?;
        let (full_tx, full_rx) = crossbeam_channel::bounded::<Batch>(BATCHES);
        let (empty_tx, empty_rx) = crossbeam_channel::bounded::<Batch>(BATCHES + 1);
        for _ in 0..BATCHES {
            let _ = empty_tx.send(Batch::default());
        }
        let writer = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                for mut batch in full_rx {
                    out.write_batch(&mut batch)?;
                    // The encoder gone (finished or failed) needs no more buffers.
                    let _ = empty_tx.send(batch);
                }
                out.finish()
            })
            .map_err(|e| RecordingError::Thread(e.to_string()))?;
        let batch = empty_rx.recv().map_err(|_| RecordingError::Thread("the MCAP writer did not start".into()))?;
        Ok(Self { path: path.to_path_buf(), batch, full: Some(full_tx), empty: empty_rx, writer: Some(writer) })
    }

    /// Encodes every message of one tick (the writer writes them as [`McapOut::tick`] does).
    pub fn tick(&mut self, r: &TickRecord) -> Result<(), RecordingError> {
        self.batch.tick(&self.path, r)?;
        if self.batch.ticks >= BATCH_TICKS { self.hand_over() } else { Ok(()) }
    }

    /// Encodes an event as `foxglove.Log`.
    pub fn event(&mut self, e: &Event) -> Result<(), RecordingError> {
        self.batch.event(&self.path, e)
    }

    /// Queues a metadata record, in order with the messages.
    pub fn metadata(&mut self, name: &str, values: &BTreeMap<String, String>) -> Result<(), RecordingError> {
        self.batch.items.push(Item::Metadata(name.to_string(), values.clone()));
        Ok(())
    }

    /// Hands the batch to the writer and takes an empty one (waiting while the writer is
    /// [`BATCHES`] behind). A writer that failed is joined for its error.
    fn hand_over(&mut self) -> Result<(), RecordingError> {
        let sent = match (&self.full, self.empty.recv()) {
            (Some(full), Ok(next)) => full.send(std::mem::replace(&mut self.batch, next)).is_ok(),
            _ => false,
        };
        if sent { Ok(()) } else { self.join().and(Err(RecordingError::Thread("the MCAP writer stopped".into()))) }
    }

    fn join(&mut self) -> Result<(PathBuf, u64), RecordingError> {
        self.full = None;
        match self.writer.take().map(|h| h.join()) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(RecordingError::Thread("the MCAP writer panicked".into())),
            None => Err(RecordingError::Thread("the MCAP writer is gone".into())),
        }
    }

    /// Hands over what is left, then waits for the writer to write the summary section and
    /// close the file; returns it and its message count.
    pub fn finish(mut self) -> Result<(PathBuf, u64), RecordingError> {
        if !self.batch.items.is_empty() {
            let last = std::mem::take(&mut self.batch);
            if let Some(full) = &self.full {
                let _ = full.send(last);
            }
        }
        self.join()
    }
}

impl Drop for McapPipeline {
    fn drop(&mut self) {
        // Not finished (an error upstream): the writer ends when its channel closes.
        self.full = None;
        if let Some(h) = self.writer.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Level;

    #[test]
    fn the_pipeline_writes_the_bytes_the_single_writer_does() {
        let dir = std::env::temp_dir().join(format!("qb-mcap-pipeline-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let (one, two) = (dir.join("one.mcap"), dir.join("two.mcap"));
        let config = RecordingConfig {
            metadata: BTreeMap::from([("scenario".to_string(), "x".to_string())]),
            ..Default::default()
        };
        let mut single = McapOut::create(&one, &config).expect("create");
        let mut pipeline = McapPipeline::create(&two, &config).expect("create");
        // More than two batches, an event and a metadata record inside one, a partial last one.
        let ticks = 2 * BATCH_TICKS as u64 + 17;
        for k in 0..ticks {
            let mut r = TickRecord::default();
            r.tick.tick = k;
            r.tick.t_ns = k * 1_000_000;
            r.state.pos_world_m = [k as f64 * 0.25, -1.5, 2.0];
            single.tick(&r).expect("tick");
            pipeline.tick(&r).expect("tick");
            if k == BATCH_TICKS as u64 + 3 {
                let e = Event {
                    t_ns: r.tick.t_ns,
                    tick: k,
                    level: Level::Warning,
                    source: "t".into(),
                    message: "m".into(),
                };
                let m = BTreeMap::from([("k".to_string(), k.to_string())]);
                single.event(&e).expect("event");
                single.metadata("mid", &m).expect("metadata");
                pipeline.event(&e).expect("event");
                pipeline.metadata("mid", &m).expect("metadata");
            }
        }
        let (_, n1) = single.finish().expect("finish");
        let (_, n2) = pipeline.finish().expect("finish");
        assert_eq!((n1, n2), (9 * ticks + 1, 9 * ticks + 1));
        let (b1, b2) = (std::fs::read(&one).expect("read"), std::fs::read(&two).expect("read"));
        assert!(b1 == b2, "the two files differ ({} and {} bytes)", b1.len(), b2.len());
        let _ = std::fs::remove_dir_all(&dir);
    }
}

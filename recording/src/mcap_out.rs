//! The MCAP writers: one channel per stream, protobuf, LZ4 chunks, log time = simulated time.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::Encode;
use trace::TickRecord;

use crate::mcap_chunks::ChunkedMcap;
use crate::messages::{self, TickMessages, topics};
use crate::{Event, RecordingConfig, RecordingError};

/// An open MCAP file.
pub struct McapOut {
    path: PathBuf,
    writer: Writer,
    channels: Channels,
    /// Scratch space: a tick's messages encoded, then written.
    scratch: Batch,
    messages: u64,
}

type Channels = BTreeMap<&'static str, (u16, u32)>;

/// Chunks close at this many bytes of records.
const CHUNK_BYTES: usize = 1 << 20;

/// Which writer frames the file: the `mcap` crate's (the direct writer, the benchmark's
/// baseline from before the tick log) or [`ChunkedMcap`] (the converter's: the same records,
/// each chunk compressed in one call).
enum Writer {
    Crate(Box<mcap::Writer<BufWriter<File>>>),
    Chunked(Box<ChunkedMcap<BufWriter<File>>>),
}

impl Writer {
    /// Adds `T`'s schema and a channel for it on `topic`.
    fn add_channel<T: Encode>(&mut self, topic: &'static str, channels: &mut Channels) -> Result<(), String> {
        let schema_id = match T::get_schema() {
            Some(s) => match self {
                Writer::Crate(w) => w.add_schema(&s.name, &s.encoding, &s.data).map_err(|e| e.to_string())?,
                Writer::Chunked(w) => w.add_schema(&s.name, &s.encoding, &s.data).map_err(|e| e.to_string())?,
            },
            None => 0,
        };
        let encoding = T::get_message_encoding();
        let channel_id = match self {
            Writer::Crate(w) => {
                w.add_channel(schema_id, topic, &encoding, &BTreeMap::new()).map_err(|e| e.to_string())?
            }
            Writer::Chunked(w) => w.add_channel(schema_id, topic, &encoding).map_err(|e| e.to_string())?,
        };
        channels.insert(topic, (channel_id, 0));
        Ok(())
    }

    fn message(&mut self, header: &mcap::records::MessageHeader, data: &[u8]) -> Result<(), String> {
        match self {
            Writer::Crate(w) => w.write_to_known_channel(header, data).map_err(|e| e.to_string()),
            Writer::Chunked(w) => w.write_message(header, data).map_err(|e| e.to_string()),
        }
    }

    fn metadata(&mut self, metadata: &mcap::records::Metadata) -> Result<(), String> {
        match self {
            Writer::Crate(w) => w.write_metadata(metadata).map_err(|e| e.to_string()),
            Writer::Chunked(w) => w.write_metadata(metadata).map_err(|e| e.to_string()),
        }
    }

    fn attach(&mut self, attachment: &mcap::Attachment) -> Result<(), String> {
        match self {
            Writer::Crate(w) => w.attach(attachment).map_err(|e| e.to_string()),
            Writer::Chunked(w) => w.attach(attachment).map_err(|e| e.to_string()),
        }
    }

    fn finish(self) -> Result<(), String> {
        match self {
            Writer::Crate(mut w) => w.finish().map(drop).map_err(|e| e.to_string()),
            Writer::Chunked(w) => w.finish().map(drop).map_err(|e| e.to_string()),
        }
    }
}

impl McapOut {
    /// Creates the file with the `mcap` crate's writer, its channels, the metadata record and
    /// the attachments.
    pub fn create(path: &Path, config: &RecordingConfig) -> Result<Self, RecordingError> {
        Self::open(path, config, false)
    }

    /// The file, framed by [`ChunkedMcap`] if `chunked` (the converter's), else by the crate.
    fn open(path: &Path, config: &RecordingConfig, chunked: bool) -> Result<Self, RecordingError> {
        let err = |reason: String| RecordingError::Mcap { path: path.to_path_buf(), reason };
        let file =
            File::create(path).map_err(|e| RecordingError::Io { path: path.to_path_buf(), reason: e.to_string() })?;
        let library = format!("quadbench {}", env!("CARGO_PKG_VERSION"));
        let mut writer = if chunked {
            let w =
                ChunkedMcap::new(BufWriter::new(file), "", &library, CHUNK_BYTES).map_err(|e| err(e.to_string()))?;
            Writer::Chunked(Box::new(w))
        } else {
            let w = mcap::WriteOptions::new()
                // LZ4, not zstd: the writer thread is the testbench's throughput limit, and
                // floats barely compress. Measured on 40 s at 1 kHz: LZ4 31.2 MB, zstd level 1
                // 27.9 MB, at 15 % less total CPU per tick. Foxglove, Rerun and the Python
                // reader all read LZ4.
                .compression(Some(mcap::Compression::Lz4))
                .chunk_size(Some(CHUNK_BYTES as u64))
                .profile("")
                .library(library)
                .create(BufWriter::new(file))
                .map_err(|e| err(e.to_string()))?;
            Writer::Crate(Box::new(w))
        };
        let mut channels = BTreeMap::new();
        let c = &mut channels;
        writer.add_channel::<messages::TrueState>(topics::STATE, c).map_err(err)?;
        writer.add_channel::<messages::Measurement>(topics::MEASUREMENT, c).map_err(err)?;
        writer.add_channel::<messages::Estimate>(topics::ESTIMATE, c).map_err(err)?;
        writer.add_channel::<messages::Command>(topics::COMMAND, c).map_err(err)?;
        writer.add_channel::<messages::Reference>(topics::REFERENCE, c).map_err(err)?;
        writer.add_channel::<messages::Disturbance>(topics::DISTURBANCE, c).map_err(err)?;
        writer.add_channel::<messages::TrackingError>(topics::TRACKING_ERROR, c).map_err(err)?;
        writer.add_channel::<messages::HopTiming>(topics::TIMING, c).map_err(err)?;
        writer.add_channel::<foxglove::schemas::FrameTransform>(topics::POSE, c).map_err(err)?;
        writer.add_channel::<foxglove::schemas::Log>(topics::EVENTS, c).map_err(err)?;
        writer
            .metadata(&mcap::records::Metadata { name: "quadbench".into(), metadata: config.metadata.clone() })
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
        // A firmware's log comes only with a firmware, after the run: its channel with it.
        if topic == topics::FIRMWARE && !self.channels.contains_key(topic) {
            let path = self.path.clone();
            self.writer
                .add_channel::<messages::FirmwareFrame>(topic, &mut self.channels)
                .map_err(|reason| RecordingError::Mcap { path, reason })?;
        }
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
        self.writer.message(&header, data).map_err(|reason| RecordingError::Mcap { path: path.clone(), reason })?;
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

    /// Writes frames of the firmware's own log on `/firmware/blackbox`.
    pub fn firmware(&mut self, frames: &[trace::FirmwareFrame]) -> Result<(), RecordingError> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let written = scratch.firmware(&self.path, frames).and_then(|()| self.write_batch(&mut scratch));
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
            .metadata(&mcap::records::Metadata { name: name.to_string(), metadata: values.clone() })
            .map_err(|reason| RecordingError::Mcap { path: self.path.clone(), reason })
    }

    /// Writes the summary section and closes the file; returns it and its message count.
    pub fn finish(self) -> Result<(PathBuf, u64), RecordingError> {
        self.writer.finish().map_err(|reason| RecordingError::Mcap { path: self.path.clone(), reason })?;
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
    /// The ticks' period, ns, as the last tick had it (a firmware frame is logged at its tick's time).
    period_ns: u64,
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
        self.period_ns = r.tick.period_ns;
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

    /// Frames of the firmware's own log, each at its tick's time.
    fn firmware(&mut self, path: &Path, frames: &[trace::FirmwareFrame]) -> Result<(), RecordingError> {
        for f in frames {
            self.push(path, topics::FIRMWARE, f.tick * self.period_ns, &messages::FirmwareFrame::from(f))?;
        }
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
/// a batch, a writer thread of its own frames and compresses them ([`McapOut`] on
/// [`ChunkedMcap`], a chunk compressed in one call). The converter of a recording uses it:
/// after the lockstep, the MCAP is what the run waits for while the `.rrd` converter is done
/// sooner, so taking the encoding off the writer's thread, and the crate's per-field LZ4 calls
/// off the writer, shortens the run's tail. Messages, sequences, times, metadata and
/// attachments are those the `mcap` crate's writer writes ([`McapOut::create`]); the chunking
/// differs.
pub struct McapPipeline {
    path: PathBuf,
    batch: Batch,
    full: Option<crossbeam_channel::Sender<Batch>>,
    empty: crossbeam_channel::Receiver<Batch>,
    writer: Option<std::thread::JoinHandle<Result<(PathBuf, u64), RecordingError>>>,
}

impl McapPipeline {
    /// Creates the file (as [`McapOut::create`], framed by [`ChunkedMcap`]) and starts its
    /// writer thread, which inherits the caller's scheduling (a converter's `SCHED_IDLE`).
    pub fn create(path: &Path, config: &RecordingConfig) -> Result<Self, RecordingError> {
        let mut out = McapOut::open(path, config, true)?;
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

    /// Encodes frames of the firmware's own log.
    pub fn firmware(&mut self, frames: &[trace::FirmwareFrame]) -> Result<(), RecordingError> {
        self.batch.firmware(&self.path, frames)?;
        self.hand_over()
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
            (Some(full), Ok(mut next)) => {
                next.period_ns = self.batch.period_ns;
                full.send(std::mem::replace(&mut self.batch, next)).is_ok()
            }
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

    /// What a reader sees of every message, in file order.
    fn messages(buf: &[u8]) -> Vec<(String, String, u32, u64, u64, Vec<u8>)> {
        mcap::MessageStream::new(buf)
            .expect("stream")
            .map(|m| {
                let m = m.expect("message");
                let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
                (m.channel.topic.clone(), schema, m.sequence, m.log_time, m.publish_time, m.data.to_vec())
            })
            .collect()
    }

    #[test]
    fn the_pipeline_writes_the_messages_the_single_writer_does_in_a_file_every_index_of_which_holds() {
        let dir = std::env::temp_dir().join(format!("qb-mcap-pipeline-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let (one, two) = (dir.join("one.mcap"), dir.join("two.mcap"));
        let config = RecordingConfig {
            metadata: BTreeMap::from([("scenario".to_string(), "x".to_string())]),
            attachments: vec![("scenario.toml".into(), "application/toml".into(), b"seed = 1".to_vec())],
            ..Default::default()
        };
        let mut single = McapOut::create(&one, &config).expect("create");
        let mut pipeline = McapPipeline::create(&two, &config).expect("create");
        // More than two batches and several chunks, an event and a metadata record inside one,
        // a partial last one.
        let ticks = 6 * BATCH_TICKS as u64 + 17;
        for k in 0..ticks {
            let mut r = TickRecord::default();
            r.tick.tick = k;
            r.tick.t_ns = k * 1_000_000;
            r.state.pos_world_m = [k as f64 * 0.25, -1.5, (k as f64).sin()];
            r.timing.tick_ns = k * 7919 % 10007;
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
        let streamed = messages(&b2);
        assert_eq!(streamed.len() as u64, n2);
        assert!(messages(&b1) == streamed, "the two files hold different messages");

        // The summary: what the crate's writer counts, and indexes that lead to every message.
        let s1 = mcap::Summary::read(&b1).expect("summary").expect("one");
        let s2 = mcap::Summary::read(&b2).expect("summary").expect("one");
        let (st1, st2) = (s1.stats.clone().expect("stats"), s2.stats.clone().expect("stats"));
        assert_eq!(st2, mcap::records::Statistics { chunk_count: st2.chunk_count, ..st1 });
        assert!(st2.chunk_count >= 3, "{} chunks", st2.chunk_count);
        assert_eq!(s2.chunk_indexes.len() as u32, st2.chunk_count);
        let mut found = Vec::new();
        for index in &s2.chunk_indexes {
            let in_chunk: Vec<_> = s2.stream_chunk(&b2, index).expect("chunk").map(|m| m.expect("message")).collect();
            assert!(in_chunk.iter().all(|m| (index.message_start_time..=index.message_end_time).contains(&m.log_time)));
            for (channel, entries) in s2.read_message_indexes(&b2, index).expect("message indexes") {
                for entry in entries {
                    let m = s2.seek_message(&b2, index, &entry).expect("seek");
                    assert_eq!((m.channel.id, m.log_time), (channel.id, entry.log_time));
                    found.push((m.channel.topic.clone(), m.sequence));
                }
            }
        }
        found.sort();
        let mut expected: Vec<_> = streamed.iter().map(|m| (m.0.clone(), m.2)).collect();
        expected.sort();
        assert_eq!(found, expected, "the message indexes reach every message once");
        let attachments = |b: &[u8], s: &mcap::Summary| -> Vec<_> {
            s.attachment_indexes
                .iter()
                .map(|i| mcap::read::attachment(b, i).expect("attachment").data.to_vec())
                .collect()
        };
        assert_eq!(attachments(&b2, &s2), attachments(&b1, &s1));
        let metadata = |b: &[u8], s: &mcap::Summary| -> Vec<_> {
            s.metadata_indexes.iter().map(|i| mcap::read::metadata(b, i).expect("metadata")).collect()
        };
        assert_eq!(metadata(&b2, &s2), metadata(&b1, &s1));

        // Both CRCs: the data section's (in the data end record) and the summary's (in the footer).
        let footer = mcap::read::footer(&b2).expect("footer");
        let data_end = footer.summary_start as usize - (1 + 8 + 4);
        assert_eq!(b2[data_end], mcap::records::op::DATA_END);
        let data_crc = u32::from_le_bytes(b2[data_end + 9..data_end + 13].try_into().expect("4 bytes"));
        assert_eq!(data_crc, crc32fast::hash(&b2[..data_end]));
        let footer_crc_at = b2.len() - 8 - 4;
        assert_eq!(footer.summary_crc, crc32fast::hash(&b2[footer.summary_start as usize..footer_crc_at]));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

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
    buf: Vec<u8>,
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
        Ok(Self { path: path.to_path_buf(), writer, channels, buf: Vec::with_capacity(512), messages: 0 })
    }

    fn write<T: Encode>(&mut self, topic: &'static str, t_ns: u64, msg: &T) -> Result<(), RecordingError> {
        let path = &self.path;
        let Some((channel_id, sequence)) = self.channels.get_mut(topic) else {
            return Err(RecordingError::Mcap { path: path.clone(), reason: format!("no channel {topic}") });
        };
        self.buf.clear();
        msg.encode(&mut self.buf).map_err(|e| RecordingError::Mcap { path: path.clone(), reason: e.to_string() })?;
        *sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: *channel_id,
            sequence: *sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| RecordingError::Mcap { path: path.clone(), reason: e.to_string() })?;
        self.messages += 1;
        Ok(())
    }

    /// Writes every message of one tick.
    pub fn tick(&mut self, r: &TickRecord) -> Result<(), RecordingError> {
        let t = r.tick.t_ns;
        let m = TickMessages::from_record(r);
        self.write(topics::REFERENCE, t, &m.reference)?;
        self.write(topics::DISTURBANCE, t, &m.disturbance)?;
        self.write(topics::STATE, t, &m.state)?;
        self.write(topics::MEASUREMENT, t, &m.measurement)?;
        self.write(topics::ESTIMATE, t, &m.estimate)?;
        self.write(topics::COMMAND, t, &m.command)?;
        self.write(topics::TRACKING_ERROR, t, &m.tracking_error)?;
        self.write(topics::TIMING, t, &m.timing)?;
        self.write(topics::POSE, t, &m.pose)
    }

    /// Writes an event as `foxglove.Log`.
    pub fn event(&mut self, e: &Event) -> Result<(), RecordingError> {
        self.write(topics::EVENTS, e.t_ns, &messages::log(e))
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

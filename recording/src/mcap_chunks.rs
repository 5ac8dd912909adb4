//! An MCAP writer that builds each chunk in memory and compresses it in one call.
//!
//! Why not the `mcap` crate's writer: it streams every record field by field into its LZ4
//! frame encoder (about seven `LZ4F_compressUpdate` calls, each with its content-checksum
//! update, per message), which made the converter's writer thread the run's tail after the
//! lockstep: the 360 000 messages of a 40 s run cost it ~260 ms, of which ~80 ms is compression.
//! Here a message is appended to a plain buffer and a full chunk goes through the LZ4 frame
//! encoder once (independent 64 KiB blocks, no content checksum: the chunk record carries the
//! CRC of its uncompressed records, as the specification provides). The records are the crate's
//! types, their bodies serialized by their own `binrw` implementations where the crate has
//! one for the whole body; the message and message-index records (written per message), and
//! the chunk, attachment and footer records (whose lengths or CRCs cover what follows), are
//! laid out here.
//!
//! The file is what the crate writes with the options `McapOut` uses (LZ4, 1 MiB chunks,
//! summary with schemas, channels, statistics and every index, summary offsets, all CRCs), with
//! the schemas and channels in the data section ahead of the first chunk rather than inside it.

use std::collections::BTreeMap;
use std::io::{self, Cursor, Write};

use binrw::BinWrite;
use mcap::records::{self, op};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
/// The chunk compression's name in the file.
const LZ4: &str = "lz4";

/// A byte sink that knows its position and the CRC-32 of what went through it.
struct Tracked<W: Write> {
    inner: W,
    position: u64,
    crc: crc32fast::Hasher,
}

impl<W: Write> Tracked<W> {
    fn write(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.inner.write_all(bytes)?;
        self.crc.update(bytes);
        self.position += bytes.len() as u64;
        Ok(())
    }

    /// Restarts the CRC (the summary section has its own).
    fn restart_crc(&mut self) -> u32 {
        std::mem::take(&mut self.crc).finalize()
    }
}

/// A record's opcode and length, then its body.
fn record(out: &mut Vec<u8>, opcode: u8, body: &[u8]) {
    out.push(opcode);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

/// A record whose body is a `binrw` type of the crate.
fn binrw_record<T>(out: &mut Vec<u8>, opcode: u8, body: &T) -> io::Result<()>
where
    T: for<'a> BinWrite<Args<'a> = ()>,
{
    let mut bytes = Vec::new();
    body.write_le(&mut Cursor::new(&mut bytes)).map_err(io::Error::other)?;
    record(out, opcode, &bytes);
    Ok(())
}

fn schema_record(out: &mut Vec<u8>, header: &records::SchemaHeader, data: &[u8]) -> io::Result<()> {
    let mut body = Vec::new();
    header.write_le(&mut Cursor::new(&mut body)).map_err(io::Error::other)?;
    body.extend_from_slice(&(data.len() as u32).to_le_bytes());
    body.extend_from_slice(data);
    record(out, op::SCHEMA, &body);
    Ok(())
}

/// What `build` writes into a fresh buffer.
fn bytes(build: impl FnOnce(&mut Vec<u8>) -> io::Result<()>) -> io::Result<Vec<u8>> {
    let mut buf = Vec::new();
    build(&mut buf)?;
    Ok(buf)
}

/// The chunk being filled: its records uncompressed, and their index per channel.
#[derive(Default)]
struct OpenChunk {
    records: Vec<u8>,
    times: Option<(u64, u64)>,
    index: BTreeMap<u16, Vec<records::MessageIndexEntry>>,
}

/// An MCAP file being written (see the module's documentation).
pub struct ChunkedMcap<W: Write> {
    out: Tracked<W>,
    chunk_size: usize,
    chunk: OpenChunk,
    /// Reused: a record built before it is written, and the compressed chunk.
    scratch: Vec<u8>,
    compressed: Vec<u8>,
    schemas: Vec<(records::SchemaHeader, Vec<u8>)>,
    channels: Vec<records::Channel>,
    channel_counts: BTreeMap<u16, u64>,
    times: Option<(u64, u64)>,
    chunk_indexes: Vec<records::ChunkIndex>,
    attachment_indexes: Vec<records::AttachmentIndex>,
    metadata_indexes: Vec<records::MetadataIndex>,
}

impl<W: Write> ChunkedMcap<W> {
    /// Starts the file: magic and header record. Chunks close at `chunk_size` bytes of records.
    pub fn new(inner: W, profile: &str, library: &str, chunk_size: usize) -> io::Result<Self> {
        let mut w = Self {
            out: Tracked { inner, position: 0, crc: crc32fast::Hasher::new() },
            chunk_size,
            chunk: OpenChunk::default(),
            scratch: Vec::new(),
            compressed: Vec::new(),
            schemas: Vec::new(),
            channels: Vec::new(),
            channel_counts: BTreeMap::new(),
            times: None,
            chunk_indexes: Vec::new(),
            attachment_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
        };
        w.out.write(MAGIC)?;
        let header = records::Header { profile: profile.into(), library: library.into() };
        w.emit(|buf| binrw_record(buf, op::HEADER, &header))?;
        Ok(w)
    }

    /// Builds one record into the scratch buffer and writes it to the file; its offset.
    fn emit(&mut self, build: impl FnOnce(&mut Vec<u8>) -> io::Result<()>) -> io::Result<u64> {
        self.scratch.clear();
        let offset = self.out.position;
        build(&mut self.scratch)?;
        self.out.write(&self.scratch)?;
        Ok(offset)
    }

    /// Adds a schema; its id (from 1).
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let id = self.schemas.len() as u16 + 1;
        let header = records::SchemaHeader { id, name: name.into(), encoding: encoding.into() };
        self.emit(|buf| schema_record(buf, &header, data))?;
        self.schemas.push((header, data.to_vec()));
        Ok(id)
    }

    /// Adds a channel (schema 0: none); its id (from 1).
    pub fn add_channel(&mut self, schema_id: u16, topic: &str, message_encoding: &str) -> io::Result<u16> {
        let channel = records::Channel {
            id: self.channels.len() as u16 + 1,
            schema_id,
            topic: topic.into(),
            message_encoding: message_encoding.into(),
            metadata: BTreeMap::new(),
        };
        self.emit(|buf| binrw_record(buf, op::CHANNEL, &channel))?;
        let id = channel.id;
        self.channels.push(channel);
        Ok(id)
    }

    /// Appends a message record to the open chunk, closing it when full.
    pub fn write_message(&mut self, header: &records::MessageHeader, data: &[u8]) -> io::Result<()> {
        let c = &mut self.chunk;
        let offset = c.records.len() as u64;
        c.index
            .entry(header.channel_id)
            .or_default()
            .push(records::MessageIndexEntry { log_time: header.log_time, offset });
        let r = &mut c.records;
        r.push(op::MESSAGE);
        r.extend_from_slice(&(2 + 4 + 8 + 8 + data.len() as u64).to_le_bytes());
        r.extend_from_slice(&header.channel_id.to_le_bytes());
        r.extend_from_slice(&header.sequence.to_le_bytes());
        r.extend_from_slice(&header.log_time.to_le_bytes());
        r.extend_from_slice(&header.publish_time.to_le_bytes());
        r.extend_from_slice(data);
        let t = header.log_time;
        c.times = Some(c.times.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
        *self.channel_counts.entry(header.channel_id).or_default() += 1;
        if c.records.len() >= self.chunk_size { self.close_chunk() } else { Ok(()) }
    }

    /// Compresses the open chunk and writes it with its message indexes.
    fn close_chunk(&mut self) -> io::Result<()> {
        let chunk = std::mem::take(&mut self.chunk);
        let Some((start_ns, end_ns)) = chunk.times else { return Ok(()) };
        self.times = Some(self.times.map_or((start_ns, end_ns), |(a, b)| (a.min(start_ns), b.max(end_ns))));
        let mut sink = std::mem::take(&mut self.compressed);
        sink.clear();
        // One call for the whole chunk: the frame encoder's cost is per call, not per byte.
        let mut encoder = lz4::EncoderBuilder::new()
            .block_mode(lz4::BlockMode::Independent)
            .checksum(lz4::ContentChecksum::NoChecksum)
            .block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum)
            .build(sink)?;
        encoder.write_all(&chunk.records)?;
        let (compressed, finished) = encoder.finish();
        self.compressed = compressed;
        finished?;
        let header = records::ChunkHeader {
            message_start_time: start_ns,
            message_end_time: end_ns,
            uncompressed_size: chunk.records.len() as u64,
            uncompressed_crc: crc32fast::hash(&chunk.records),
            compression: LZ4.into(),
            compressed_size: self.compressed.len() as u64,
        };
        let mut head = Vec::new();
        header.write_le(&mut Cursor::new(&mut head)).map_err(io::Error::other)?;
        let chunk_start = self.out.position;
        let body_len = head.len() + self.compressed.len();
        self.out.write(&[op::CHUNK])?;
        self.out.write(&(body_len as u64).to_le_bytes())?;
        self.out.write(&head)?;
        self.out.write(&self.compressed)?;
        let chunk_length = self.out.position - chunk_start;
        let mut message_index_offsets = BTreeMap::new();
        for (&channel_id, entries) in &chunk.index {
            let offset = self.emit(|buf| {
                let entries_len = 16 * entries.len();
                buf.push(op::MESSAGE_INDEX);
                buf.extend_from_slice(&((2 + 4 + entries_len) as u64).to_le_bytes());
                buf.extend_from_slice(&channel_id.to_le_bytes());
                buf.extend_from_slice(&(entries_len as u32).to_le_bytes());
                for e in entries {
                    buf.extend_from_slice(&e.log_time.to_le_bytes());
                    buf.extend_from_slice(&e.offset.to_le_bytes());
                }
                Ok(())
            })?;
            message_index_offsets.insert(channel_id, offset);
        }
        self.chunk_indexes.push(records::ChunkIndex {
            message_start_time: start_ns,
            message_end_time: end_ns,
            chunk_start_offset: chunk_start,
            chunk_length,
            message_index_offsets,
            message_index_length: self.out.position - chunk_start - chunk_length,
            compression: LZ4.into(),
            compressed_size: header.compressed_size,
            uncompressed_size: header.uncompressed_size,
        });
        // Keep the buffer's capacity for the next chunk.
        self.chunk.records = chunk.records;
        self.chunk.records.clear();
        Ok(())
    }

    /// Writes a metadata record (after closing the open chunk: metadata is never inside one).
    pub fn write_metadata(&mut self, metadata: &records::Metadata) -> io::Result<()> {
        self.close_chunk()?;
        let offset = self.emit(|buf| binrw_record(buf, op::METADATA, metadata))?;
        let length = self.out.position - offset;
        self.metadata_indexes.push(records::MetadataIndex { offset, length, name: metadata.name.clone() });
        Ok(())
    }

    /// Writes an attachment record (outside any chunk).
    pub fn attach(&mut self, attachment: &mcap::Attachment) -> io::Result<()> {
        self.close_chunk()?;
        let header = records::AttachmentHeader {
            log_time: attachment.log_time,
            create_time: attachment.create_time,
            name: attachment.name.clone(),
            media_type: attachment.media_type.clone(),
        };
        let mut body = Vec::new();
        header.write_le(&mut Cursor::new(&mut body)).map_err(io::Error::other)?;
        body.extend_from_slice(&(attachment.data.len() as u64).to_le_bytes());
        body.extend_from_slice(&attachment.data);
        // The attachment's CRC covers every field before it.
        let crc = crc32fast::hash(&body);
        body.extend_from_slice(&crc.to_le_bytes());
        let offset = self.emit(|buf| {
            record(buf, op::ATTACHMENT, &body);
            Ok(())
        })?;
        self.attachment_indexes.push(records::AttachmentIndex {
            offset,
            length: self.out.position - offset,
            log_time: attachment.log_time,
            create_time: attachment.create_time,
            data_size: attachment.data.len() as u64,
            name: attachment.name.clone(),
            media_type: attachment.media_type.clone(),
        });
        Ok(())
    }

    /// Closes the last chunk, writes the data end, the summary section, its offsets and the
    /// footer; returns the sink.
    pub fn finish(mut self) -> io::Result<W> {
        self.close_chunk()?;
        let data_section_crc = self.out.restart_crc();
        self.emit(|buf| binrw_record(buf, op::DATA_END, &records::DataEnd { data_section_crc }))?;
        let summary_start = self.out.position;
        let _ = self.out.restart_crc();
        // The summary's groups, each of one record kind, and where each begins.
        let groups = [
            (op::SCHEMA, bytes(|b| self.schemas.iter().try_for_each(|(h, d)| schema_record(b, h, d)))?),
            (op::CHANNEL, bytes(|b| self.channels.iter().try_for_each(|c| binrw_record(b, op::CHANNEL, c)))?),
            (op::STATISTICS, bytes(|b| binrw_record(b, op::STATISTICS, &self.statistics()))?),
            (
                op::CHUNK_INDEX,
                bytes(|b| self.chunk_indexes.iter().try_for_each(|c| binrw_record(b, op::CHUNK_INDEX, c)))?,
            ),
            (
                op::ATTACHMENT_INDEX,
                bytes(|b| self.attachment_indexes.iter().try_for_each(|a| binrw_record(b, op::ATTACHMENT_INDEX, a)))?,
            ),
            (
                op::METADATA_INDEX,
                bytes(|b| self.metadata_indexes.iter().try_for_each(|m| binrw_record(b, op::METADATA_INDEX, m)))?,
            ),
        ];
        let mut offsets = Vec::new();
        for (group_opcode, group) in groups.iter().filter(|(_, g)| !g.is_empty()) {
            let group_start = self.out.position;
            self.out.write(group)?;
            offsets.push(records::SummaryOffset {
                group_opcode: *group_opcode,
                group_start,
                group_length: group.len() as u64,
            });
        }
        let summary_offset_start = self.out.position;
        let mut buf = Vec::new();
        for o in &offsets {
            binrw_record(&mut buf, op::SUMMARY_OFFSET, o)?;
        }
        // The footer's CRC covers the summary section up to and including the footer's own
        // fields before it.
        buf.push(op::FOOTER);
        buf.extend_from_slice(&20u64.to_le_bytes());
        buf.extend_from_slice(&summary_start.to_le_bytes());
        buf.extend_from_slice(&summary_offset_start.to_le_bytes());
        self.out.write(&buf)?;
        let summary_crc = self.out.restart_crc();
        self.out.write(&summary_crc.to_le_bytes())?;
        self.out.write(MAGIC)?;
        self.out.inner.flush()?;
        Ok(self.out.inner)
    }

    fn statistics(&self) -> records::Statistics {
        let (message_start_time, message_end_time) = self.times.unwrap_or((0, 0));
        records::Statistics {
            message_count: self.channel_counts.values().sum(),
            schema_count: self.schemas.len() as u16,
            channel_count: self.channels.len() as u32,
            attachment_count: self.attachment_indexes.len() as u32,
            metadata_count: self.metadata_indexes.len() as u32,
            chunk_count: self.chunk_indexes.len() as u32,
            message_start_time,
            message_end_time,
            channel_message_counts: self.channel_counts.clone(),
        }
    }
}

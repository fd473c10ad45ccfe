//! The recorder's own chunked MCAP writer: standard MCAP (header,
//! metadata, schemas and channels, chunks each followed by its message
//! indexes, data end, a summary with schemas, channels, statistics, chunk and
//! metadata indexes and summary offsets, footer), so Foxglove, the `mcap`
//! Python package and this crate's reader read it like any other.
//!
//! Why not the `mcap` crate's writer: at 64 channels × 10 kHz the recorder
//! hands MCAP about 210 MB/s of uncompressed records, and the crate's writer
//! streams every message through its compressor with an LZ4 frame content
//! checksum (XXH32, as costly as LZ4 itself, and redundant with the chunk's
//! CRC) and a streaming zstd context (ring-buffer window copies), and fixes
//! one codec for the whole file. Here each chunk is built in a reused buffer,
//! CRC'd once and compressed in one call, and every chunk may use its own
//! codec ([`McapFile::set_codec`]), which lets the recorder fall back to a
//! faster codec while its ring is filling (MCAP allows a compression per
//! chunk). Record bodies other than messages use the `mcap` crate's record
//! types and their serialization, so the bytes follow the crate's layout.
//!
//! `benches/record.rs` measures it.

use binrw::BinWrite;
use mcap::records::{self, op};
use std::collections::BTreeMap;
use std::io::{self, Cursor, Write};

/// The compression of one chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ChunkCodec {
    /// Stored as is.
    None,
    /// An LZ4 frame (linked blocks, no content or block checksum: the
    /// chunk's CRC covers the data), at this LZ4 level (0 = fast default).
    Lz4(u32),
    /// A zstd frame at this level (0 = zstd's default, 3).
    Zstd(i32),
}

impl ChunkCodec {
    /// The MCAP compression name.
    fn name(self) -> &'static str {
        match self {
            ChunkCodec::None => "",
            ChunkCodec::Lz4(_) => "lz4",
            ChunkCodec::Zstd(_) => "zstd",
        }
    }
}

/// The serialized body of an `mcap` record type.
fn body<T>(v: &T) -> io::Result<Vec<u8>>
where
    T: for<'a> BinWrite<Args<'a> = ()>,
{
    // One allocation instead of a dozen small growths (a chunk's message
    // indexes are a few hundred bytes each).
    let mut c = Cursor::new(Vec::with_capacity(1024));
    v.write_le(&mut c).map_err(io::Error::other)?;
    Ok(c.into_inner())
}

fn op_and_len(buf: &mut Vec<u8>, opcode: u8, len: usize) {
    buf.push(opcode);
    buf.extend_from_slice(&(len as u64).to_le_bytes());
}

/// A chunked MCAP file being written to `W` (append only, never seeks).
///
/// After an error the file is left as it is: every later call may fail too
/// (the caller's `LogFile` refuses further writes).
pub(crate) struct McapFile<W: Write> {
    w: W,
    /// Bytes written so far (the next record's offset).
    pos: u64,
    /// CRC of the bytes written since the file's start (data section) or
    /// since the summary's start.
    crc: crc32fast::Hasher,
    codec: ChunkCodec,
    chunk_size: usize,
    /// The records of the open chunk, uncompressed.
    chunk: Vec<u8>,
    chunk_bounds: Option<(u64, u64)>,
    /// Message index entries of the open chunk, by channel id.
    chunk_index: Vec<Vec<records::MessageIndexEntry>>,
    /// The compressed chunk and record scratch, reused.
    packed: Vec<u8>,
    zstd: Option<zstd::bulk::Compressor<'static>>,
    zstd_level: i32,
    schemas: Vec<(records::SchemaHeader, Vec<u8>)>,
    channels: Vec<records::Channel>,
    chunk_indexes: Vec<records::ChunkIndex>,
    metadata_indexes: Vec<records::MetadataIndex>,
    message_counts: BTreeMap<u16, u64>,
    bounds: Option<(u64, u64)>,
    finished: bool,
}

impl<W: Write> McapFile<W> {
    /// Writes the magic and the header record.
    pub(crate) fn create(
        w: W,
        profile: &str,
        library: &str,
        codec: ChunkCodec,
        chunk_size: u64,
    ) -> io::Result<McapFile<W>> {
        let mut f = McapFile {
            w,
            pos: 0,
            crc: crc32fast::Hasher::new(),
            codec,
            chunk_size: chunk_size as usize,
            // A chunk grows past the target by at most one tick's messages;
            // very large targets grow on demand instead of up front.
            chunk: Vec::with_capacity((chunk_size as usize).min(4 << 20) + (64 << 10)),
            chunk_bounds: None,
            chunk_index: Vec::new(),
            packed: Vec::new(),
            zstd: None,
            zstd_level: 0,
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            message_counts: BTreeMap::new(),
            bounds: None,
            finished: false,
        };
        f.emit(mcap::MAGIC)?;
        let header = body(&records::Header {
            profile: profile.into(),
            library: library.into(),
        })?;
        f.emit_record(op::HEADER, &header)?;
        Ok(f)
    }

    /// The codec of the chunks started from now on (the open chunk too).
    pub(crate) fn set_codec(&mut self, codec: ChunkCodec) {
        self.codec = codec;
    }

    fn emit(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.w.write_all(bytes)?;
        self.crc.update(bytes);
        self.pos += bytes.len() as u64;
        Ok(())
    }

    fn emit_record(&mut self, opcode: u8, body: &[u8]) -> io::Result<()> {
        let mut head = Vec::with_capacity(9);
        op_and_len(&mut head, opcode, body.len());
        self.emit(&head)?;
        self.emit(body)
    }

    /// Adds a schema (written into the open chunk and repeated in the
    /// summary); returns its id (1, 2, …).
    pub(crate) fn add_schema(
        &mut self,
        name: &str,
        encoding: &str,
        data: &[u8],
    ) -> io::Result<u16> {
        let id = self.schemas.len() as u16 + 1;
        let header = records::SchemaHeader {
            id,
            name: name.into(),
            encoding: encoding.into(),
        };
        let mut b = body(&header)?;
        b.extend_from_slice(&(data.len() as u32).to_le_bytes());
        b.extend_from_slice(data);
        op_and_len(&mut self.chunk, op::SCHEMA, b.len());
        self.chunk.extend_from_slice(&b);
        self.schemas.push((header, data.to_vec()));
        Ok(id)
    }

    /// Adds a channel (into the open chunk, repeated in the summary);
    /// returns its id (0, 1, …).
    pub(crate) fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
    ) -> io::Result<u16> {
        let ch = records::Channel {
            id: self.channels.len() as u16,
            schema_id,
            topic: topic.into(),
            message_encoding: message_encoding.into(),
            metadata: BTreeMap::new(),
        };
        let b = body(&ch)?;
        op_and_len(&mut self.chunk, op::CHANNEL, b.len());
        self.chunk.extend_from_slice(&b);
        self.chunk_index.push(Vec::new());
        let id = ch.id;
        self.channels.push(ch);
        Ok(id)
    }

    /// Appends a message to the open chunk, first finishing the chunk if it
    /// has passed the target size. `channel` must come from
    /// [`add_channel`](Self::add_channel).
    pub(crate) fn message(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> io::Result<()> {
        if self.chunk.len() > self.chunk_size {
            self.finish_chunk()?;
        }
        let Some(index) = self.chunk_index.get_mut(channel as usize) else {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("unknown MCAP channel {channel}"),
            ));
        };
        index.push(records::MessageIndexEntry {
            log_time,
            offset: self.chunk.len() as u64,
        });
        let c = &mut self.chunk;
        op_and_len(c, op::MESSAGE, 22 + data.len());
        c.extend_from_slice(&channel.to_le_bytes());
        c.extend_from_slice(&sequence.to_le_bytes());
        c.extend_from_slice(&log_time.to_le_bytes());
        c.extend_from_slice(&publish_time.to_le_bytes());
        c.extend_from_slice(data);
        let widen = |b: Option<(u64, u64)>| match b {
            None => (log_time, log_time),
            Some((a, z)) => (a.min(log_time), z.max(log_time)),
        };
        self.chunk_bounds = Some(widen(self.chunk_bounds));
        self.bounds = Some(widen(self.bounds));
        *self.message_counts.entry(channel).or_insert(0) += 1;
        Ok(())
    }

    /// Writes a metadata record (after finishing the open chunk).
    pub(crate) fn metadata(&mut self, m: &records::Metadata) -> io::Result<()> {
        self.finish_chunk()?;
        let offset = self.pos;
        let b = body(m)?;
        self.emit_record(op::METADATA, &b)?;
        self.metadata_indexes.push(records::MetadataIndex {
            offset,
            length: self.pos - offset,
            name: m.name.clone(),
        });
        Ok(())
    }

    fn compress(&mut self) -> io::Result<()> {
        self.packed.clear();
        match self.codec {
            ChunkCodec::None => {}
            ChunkCodec::Lz4(level) => {
                let mut enc = lz4::EncoderBuilder::new()
                    .level(level)
                    .checksum(lz4::ContentChecksum::NoChecksum)
                    .block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum)
                    .build(&mut self.packed)?;
                enc.write_all(&self.chunk)?;
                let (_, r) = enc.finish();
                r?;
            }
            ChunkCodec::Zstd(level) => {
                let z = match &mut self.zstd {
                    Some(z) if self.zstd_level == level => z,
                    Some(z) => {
                        z.set_compression_level(level)?;
                        self.zstd_level = level;
                        z
                    }
                    None => {
                        self.zstd_level = level;
                        self.zstd.insert(zstd::bulk::Compressor::new(level)?)
                    }
                };
                self.packed
                    .reserve(zstd::zstd_safe::compress_bound(self.chunk.len()));
                z.compress_to_buffer(&self.chunk[..], &mut self.packed)?;
            }
        }
        Ok(())
    }

    /// Writes the open chunk, if it holds anything, and its message indexes.
    fn finish_chunk(&mut self) -> io::Result<()> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let uncompressed_crc = crc32fast::hash(&self.chunk);
        self.compress()?;
        let stored_len = match self.codec {
            ChunkCodec::None => self.chunk.len(),
            _ => self.packed.len(),
        };
        let (start, end) = self.chunk_bounds.unwrap_or((0, 0));
        let header = records::ChunkHeader {
            message_start_time: start,
            message_end_time: end,
            uncompressed_size: self.chunk.len() as u64,
            uncompressed_crc,
            compression: self.codec.name().into(),
            compressed_size: stored_len as u64,
        };
        let hb = body(&header)?;
        let chunk_start = self.pos;
        let mut head = Vec::with_capacity(9 + hb.len());
        op_and_len(&mut head, op::CHUNK, hb.len() + stored_len);
        head.extend_from_slice(&hb);
        self.emit(&head)?;
        // Moved out for the borrow; both buffers keep their capacity.
        let data = std::mem::take(match self.codec {
            ChunkCodec::None => &mut self.chunk,
            _ => &mut self.packed,
        });
        let r = self.emit(&data);
        match self.codec {
            ChunkCodec::None => self.chunk = data,
            _ => self.packed = data,
        }
        r?;
        let chunk_length = self.pos - chunk_start;
        let indexes_start = self.pos;
        let mut message_index_offsets = BTreeMap::new();
        for id in 0..self.chunk_index.len() {
            if self.chunk_index[id].is_empty() {
                continue;
            }
            message_index_offsets.insert(id as u16, self.pos);
            let mi = records::MessageIndex {
                channel_id: id as u16,
                records: std::mem::take(&mut self.chunk_index[id]),
            };
            let b = body(&mi)?;
            self.emit_record(op::MESSAGE_INDEX, &b)?;
            // Keep the allocation for the next chunk.
            let mut v = mi.records;
            v.clear();
            self.chunk_index[id] = v;
        }
        self.chunk_indexes.push(records::ChunkIndex {
            message_start_time: start,
            message_end_time: end,
            chunk_start_offset: chunk_start,
            chunk_length,
            message_index_offsets,
            message_index_length: self.pos - indexes_start,
            compression: header.compression,
            compressed_size: header.compressed_size,
            uncompressed_size: header.uncompressed_size,
        });
        self.chunk.clear();
        self.chunk_bounds = None;
        Ok(())
    }

    /// Finishes the open chunk and pushes everything to `W`.
    pub(crate) fn flush(&mut self) -> io::Result<()> {
        self.finish_chunk()?;
        self.w.flush()
    }

    /// Writes the last chunk, the data end, the summary section, the
    /// footer and the closing magic. Later calls do nothing.
    pub(crate) fn finish(&mut self) -> io::Result<()> {
        if self.finished {
            return Ok(());
        }
        self.finish_chunk()?;
        let data_section_crc = std::mem::take(&mut self.crc).finalize();
        let de = body(&records::DataEnd { data_section_crc })?;
        self.emit_record(op::DATA_END, &de)?;
        // The summary CRC covers the summary section and the footer up to
        // its own CRC field.
        self.crc = crc32fast::Hasher::new();
        let summary_start = self.pos;
        let mut offsets = Vec::new();
        let mut group = |f: &mut Self, opcode: u8, start: u64| {
            offsets.push(records::SummaryOffset {
                group_opcode: opcode,
                group_start: start,
                group_length: f.pos - start,
            });
        };
        let start = self.pos;
        let n_schemas = self.schemas.len() as u16;
        for (h, data) in std::mem::take(&mut self.schemas) {
            let mut b = body(&h)?;
            b.extend_from_slice(&(data.len() as u32).to_le_bytes());
            b.extend_from_slice(&data);
            self.emit_record(op::SCHEMA, &b)?;
        }
        if self.pos > start {
            group(self, op::SCHEMA, start);
        }
        let start = self.pos;
        let n_channels = self.channels.len();
        for ch in std::mem::take(&mut self.channels) {
            self.emit_record(op::CHANNEL, &body(&ch)?)?;
        }
        if self.pos > start {
            group(self, op::CHANNEL, start);
        }
        let start = self.pos;
        let (message_start_time, message_end_time) = self.bounds.unwrap_or((0, 0));
        let stats = records::Statistics {
            message_count: self.message_counts.values().sum(),
            schema_count: n_schemas,
            channel_count: n_channels as u32,
            attachment_count: 0,
            metadata_count: self.metadata_indexes.len() as u32,
            chunk_count: self.chunk_indexes.len() as u32,
            message_start_time,
            message_end_time,
            channel_message_counts: std::mem::take(&mut self.message_counts),
        };
        self.emit_record(op::STATISTICS, &body(&stats)?)?;
        group(self, op::STATISTICS, start);
        let start = self.pos;
        for ci in std::mem::take(&mut self.chunk_indexes) {
            self.emit_record(op::CHUNK_INDEX, &body(&ci)?)?;
        }
        if self.pos > start {
            group(self, op::CHUNK_INDEX, start);
        }
        let start = self.pos;
        for mi in std::mem::take(&mut self.metadata_indexes) {
            self.emit_record(op::METADATA_INDEX, &body(&mi)?)?;
        }
        if self.pos > start {
            group(self, op::METADATA_INDEX, start);
        }
        let summary_offset_start = self.pos;
        for so in offsets {
            self.emit_record(op::SUMMARY_OFFSET, &body(&so)?)?;
        }
        let mut footer = Vec::with_capacity(9 + 16);
        op_and_len(&mut footer, op::FOOTER, 8 + 8 + 4);
        footer.extend_from_slice(&summary_start.to_le_bytes());
        footer.extend_from_slice(&summary_offset_start.to_le_bytes());
        self.emit(&footer)?;
        let summary_crc = std::mem::take(&mut self.crc).finalize();
        self.emit(&summary_crc.to_le_bytes())?;
        self.emit(mcap::MAGIC)?;
        self.w.flush()?;
        self.finished = true;
        Ok(())
    }
}

impl<W: Write> Drop for McapFile<W> {
    /// Finishes the file if [`finish`](McapFile::finish) was not called (as
    /// the `mcap` crate's writer does); errors are ignored here.
    fn drop(&mut self) {
        if !self.finished {
            let _ = self.finish();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Writes 1000 messages on two channels in 4 KiB chunks.
    fn file(codec: ChunkCodec) -> Vec<u8> {
        let mut buf = Vec::new();
        let mut f = McapFile::create(&mut buf, "ros2", "unit", codec, 4096).unwrap();
        f.metadata(&records::Metadata {
            name: "m".into(),
            metadata: BTreeMap::from([("k".into(), "v".into())]),
        })
        .unwrap();
        let s = f.add_schema("a/msg/B", "ros2msg", b"uint64 x").unwrap();
        let a = f.add_channel(s, "/a", "cdr").unwrap();
        let b = f.add_channel(s, "/b", "cdr").unwrap();
        f.flush().unwrap();
        for k in 0..1000u64 {
            let ch = if k.is_multiple_of(3) { b } else { a };
            f.message(ch, k as u32, 10 * k, 10 * k + 1, &k.to_le_bytes().repeat(9))
                .unwrap();
        }
        f.finish().unwrap();
        drop(f);
        buf
    }

    /// The `mcap` crate's own reader (an independent implementation) reads
    /// every message in order and, through the summary's chunk and message
    /// indexes, every message again by seeking.
    #[test]
    fn every_codec_gives_a_file_the_mcap_crates_reader_reads_linearly_and_by_index() {
        for codec in [
            ChunkCodec::None,
            ChunkCodec::Lz4(0),
            ChunkCodec::Zstd(0),
            ChunkCodec::Zstd(1),
        ] {
            let buf = file(codec);
            let msgs: Vec<_> = mcap::MessageStream::new(&buf)
                .unwrap()
                .collect::<Result<_, _>>()
                .unwrap();
            assert_eq!(msgs.len(), 1000, "{codec:?}");
            for (k, m) in msgs.iter().enumerate() {
                let k = k as u64;
                assert_eq!(
                    (m.sequence, m.log_time, m.publish_time),
                    (k as u32, 10 * k, 10 * k + 1)
                );
                assert_eq!(&m.data[..], &k.to_le_bytes().repeat(9)[..]);
                assert_eq!(
                    m.channel.topic,
                    if k.is_multiple_of(3) { "/b" } else { "/a" }
                );
            }
            let summary = mcap::Summary::read(&buf).unwrap().unwrap();
            let stats = summary.stats.as_ref().unwrap();
            assert_eq!(
                (
                    stats.message_count,
                    stats.metadata_count,
                    stats.schema_count
                ),
                (1000, 1, 1)
            );
            assert_eq!(
                (stats.message_start_time, stats.message_end_time),
                (0, 9990)
            );
            assert!(summary.chunk_indexes.len() > 10, "{codec:?}");
            let mut seen = 0;
            for ci in &summary.chunk_indexes {
                assert_eq!(ci.compression, codec.name());
                if ci.message_index_offsets.is_empty() {
                    continue; // the schema and channel chunk
                }
                for (_, entries) in summary.read_message_indexes(&buf, ci).unwrap() {
                    for e in entries {
                        let m = summary.seek_message(&buf, ci, &e).unwrap();
                        assert_eq!(m.log_time, e.log_time);
                        seen += 1;
                    }
                }
            }
            assert_eq!(seen, 1000, "{codec:?}");
        }
    }

    #[test]
    fn a_file_dropped_without_finish_is_finished_by_drop() {
        let mut buf = Vec::new();
        {
            let mut f =
                McapFile::create(&mut buf, "ros2", "unit", ChunkCodec::Lz4(0), 4096).unwrap();
            let s = f.add_schema("a/msg/B", "ros2msg", b"uint64 x").unwrap();
            let a = f.add_channel(s, "/a", "cdr").unwrap();
            f.message(a, 0, 5, 5, b"x").unwrap();
        }
        assert!(buf.ends_with(mcap::MAGIC));
        assert_eq!(mcap::MessageStream::new(&buf).unwrap().count(), 1);
    }
}

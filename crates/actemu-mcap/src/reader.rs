//! Streaming reads of a log, finished, cut short (a killed run) or damaged.
//!
//! The file is walked record by record with every length read from it
//! bounded by the bytes that remain *before* anything is allocated (a
//! 17-byte file that claims a 1 TB record is an error, not an allocation).
//! Every chunk is decompressed into a buffer bounded by
//! [`MAX_CHUNK_BYTES`] and its CRC is checked before any of its records is
//! handed out; the data-section CRC is checked at the data-end record and the
//! summary CRC at the footer. A damaged chunk is skipped and reported as a
//! [`Damage`] (its offset, its message time range), so each tool decides:
//! the strict ones (`log csv` without `--partial`, `replay`,
//! [`read_log_bytes`](crate::read_log_bytes)) refuse a damaged or unfinished
//! log, `log info` reports it, `log recover` keeps every intact chunk.

use crate::meta::{MetaError, from_metadata};
use crate::msgs::TickMsg;
use actemu_core::RigDescription;
use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Largest record (a compressed chunk, a metadata record) a log may hold:
/// twice the largest chunk `[log] chunk_size_bytes` allows.
pub const MAX_RECORD_BYTES: u64 = 512 << 20;

/// Largest uncompressed chunk a log may hold (`[log] chunk_size_bytes` ≤
/// 256 MiB, plus the message that crosses the limit).
pub const MAX_CHUNK_BYTES: u64 = (256 << 20) + (16 << 20);

/// Most a chunk may expand when decompressed (the logs written here expand
/// 3–20×); with [`MAX_CHUNK_BYTES`] it bounds what a damaged
/// `uncompressed_size` can make the reader allocate.
pub const MAX_CHUNK_RATIO: u64 = 1024;

/// Why a log could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("reading log {path}: {source}")]
    Io {
        /// The log file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not an MCAP file (or is damaged before its first record).
    #[error("log {path} is not a readable MCAP file: {message}")]
    NotMcap {
        /// The log file.
        path: PathBuf,
        /// The reader's message.
        message: String,
    },
    /// The file is not an actemu log, or its rig record is damaged.
    #[error("log {path}: {source}")]
    Meta {
        /// The log file.
        path: PathBuf,
        /// What is wrong.
        source: MetaError,
    },
    /// A message does not decode.
    #[error("log {path}: {topic} message at tick {tick}: {message}")]
    Decode {
        /// The log file.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its sequence (tick, modulo 2³²).
        tick: u64,
        /// The decoder's message.
        message: String,
    },
    /// The log is damaged (a CRC mismatch, a record that does not parse)
    /// or unfinished, and the tool reads only intact logs.
    #[error(
        "log {path} is {problem}; nothing was read from it (`actemu log info` shows the damage, `actemu log recover` keeps every intact chunk{partial})"
    )]
    Damaged {
        /// The log file.
        path: PathBuf,
        /// What is wrong (first damage, or "unfinished: …").
        problem: String,
        /// A hint for tools that have a `--partial` mode (may be empty).
        partial: &'static str,
    },
    /// The output file could not be written.
    #[error(transparent)]
    Write(#[from] crate::writer::RecordError),
    /// The output file could not be created.
    #[error(transparent)]
    Open(#[from] crate::writer::RecordOpenError),
}

/// A damaged part of a log: skipped by every reader, listed by `log info`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset of the damaged record in the file.
    pub offset: u64,
    /// Bytes skipped from there.
    pub len: u64,
    /// Index of the damaged chunk among the file's chunks (0 = first), if
    /// the damage is in a chunk.
    pub chunk: Option<u64>,
    /// The message log-time range the chunk header claims (as found, so
    /// itself possibly damaged; the tools report the tick gap they see).
    pub time_ns: Option<(u64, u64)>,
    /// Messages lost with it, as the message indexes after a damaged chunk
    /// count them (`None` if they are missing too).
    pub messages: Option<u64>,
    /// What is wrong.
    pub what: String,
}

impl core::fmt::Display for Damage {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.chunk {
            Some(c) => write!(
                f,
                "chunk {c} at offset {} ({} bytes): {}",
                self.offset, self.len, self.what
            ),
            None => write!(
                f,
                "offset {} ({} bytes): {}",
                self.offset, self.len, self.what
            ),
        }
    }
}

/// How a scan ended.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub(crate) struct ScanEnd {
    /// The log is complete: data end, summary, footer and end magic, and
    /// nothing after it.
    pub finished: bool,
    /// The file stops early, or its tail cannot be walked (what and where).
    pub cut: Option<String>,
    /// Damaged parts skipped.
    pub damage: Vec<Damage>,
    /// Records handed out.
    pub records: u64,
    /// The callback stopped the scan.
    pub stopped: bool,
}

impl ScanEnd {
    /// Finished and undamaged: every byte was checked by a CRC.
    pub fn intact(&self) -> bool {
        self.finished && self.damage.is_empty() && self.cut.is_none()
    }

    /// Why the log is not intact, for an error message.
    pub fn problem(&self) -> Option<String> {
        if let Some(d) = self.damage.first() {
            let more = match self.damage.len() {
                1 => String::new(),
                n => format!(" (and {} more damaged part(s))", n - 1),
            };
            return Some(format!("damaged at {d}{more}"));
        }
        if let Some(c) = &self.cut {
            return Some(format!("unfinished: {c}"));
        }
        (!self.finished).then(|| "unfinished".to_string())
    }

    /// The strict tools' check: `Err(Damaged)` unless the log is intact.
    pub fn require_intact(&self, path: &Path, partial: &'static str) -> Result<(), ReadError> {
        match self.problem() {
            None => Ok(()),
            Some(problem) => Err(ReadError::Damaged {
                path: path.to_path_buf(),
                problem,
                partial,
            }),
        }
    }
}

/// Opens `path` for a scan: a regular file (not a FIFO, a device or a
/// directory), with its length.
fn open(path: &Path) -> Result<(std::io::BufReader<std::fs::File>, u64), ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
            message: "not a regular file".into(),
        });
    }
    Ok((std::io::BufReader::with_capacity(1 << 20, file), meta.len()))
}

/// Reads `path` record by record (chunks checked and decompressed), calling
/// `f` for each record of the data section. `f` returns `false` to stop
/// early.
pub(crate) fn scan(
    path: &Path,
    f: impl FnMut(&Record<'_>) -> Result<bool, ReadError>,
) -> Result<ScanEnd, ReadError> {
    let (mut r, len) = open(path)?;
    scan_source(path, &mut r, len, f)
}

fn mcap_magic() -> &'static [u8] {
    mcap::MAGIC
}

/// [`scan`] of any source of `len` bytes (`path` names it in errors).
pub(crate) fn scan_source(
    path: &Path,
    r: &mut dyn SourceDyn,
    len: u64,
    mut f: impl FnMut(&Record<'_>) -> Result<bool, ReadError>,
) -> Result<ScanEnd, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let not_mcap = |message: String| ReadError::NotMcap {
        path: path.to_path_buf(),
        message,
    };
    let magic = mcap_magic();
    let mut head = [0u8; 8];
    if len < magic.len() as u64 {
        return Err(not_mcap(format!(
            "{len} bytes, shorter than the MCAP magic"
        )));
    }
    r.read_exact(&mut head).map_err(io)?;
    if head != magic {
        return Err(not_mcap("no MCAP magic at the start".into()));
    }
    let mut end = ScanEnd::default();
    let mut data_crc = crc32fast::Hasher::new();
    data_crc.update(&head);
    let mut summary_crc: Option<crc32fast::Hasher> = None;
    let mut pos = magic.len() as u64;
    let mut chunks = 0u64;
    let mut body: Vec<u8> = Vec::new();
    let mut seen_header = false;
    let mut after_bad_chunk = false;
    loop {
        let remain = len - pos;
        if remain == 0 {
            end.cut = Some(match summary_crc {
                None => format!(
                    "the file ends after {len} bytes without a data-end record (the run did not finish)"
                ),
                Some(_) => {
                    format!("the file ends after {len} bytes in the summary, before the footer")
                }
            });
            break;
        }
        if remain < 9 {
            end.cut = Some(format!(
                "the file ends {remain} bytes into a record header at offset {pos}"
            ));
            break;
        }
        let mut hdr = [0u8; 9];
        r.read_exact(&mut hdr).map_err(io)?;
        let opcode = hdr[0];
        let rlen = u64::from_le_bytes(hdr[1..].try_into().expect("8 bytes"));
        let avail = remain - 9;
        if rlen > avail || rlen > MAX_RECORD_BYTES {
            let what = format!(
                "record (opcode {opcode:#04x}) at offset {pos} claims {rlen} bytes, {avail} remain in the file"
            );
            // Inside the data section, look for the next intact chunk.
            if summary_crc.is_none()
                && let Some(next) = resync(r, pos + 1, len, path)?
            {
                end.damage.push(Damage {
                    offset: pos,
                    len: next - pos,
                    chunk: None,
                    time_ns: None,
                    messages: None,
                    what: format!("{what}; skipped to the next intact chunk at offset {next}"),
                });
                r.seek(SeekFrom::Start(next)).map_err(io)?;
                pos = next;
                continue;
            }
            end.cut = Some(what);
            break;
        }
        let n = rlen as usize;
        body.clear();
        body.resize(n, 0);
        r.read_exact(&mut body).map_err(io)?;
        let rec_pos = pos;
        pos += 9 + rlen;
        macro_rules! damage {
            ($what:expr, $chunk:expr, $time_ns:expr $(,)?) => {
                end.damage.push(Damage {
                    offset: rec_pos,
                    len: 9 + rlen,
                    chunk: $chunk,
                    time_ns: $time_ns,
                    messages: None,
                    what: $what,
                })
            };
        }
        if let Some(h) = summary_crc.as_mut() {
            if opcode != op::FOOTER {
                h.update(&hdr);
                h.update(&body);
                continue;
            }
            // The summary CRC covers the summary and the footer up to its
            // own CRC field.
            h.update(&hdr);
            h.update(&body[..body.len().min(16)]);
            let calculated = summary_crc.take().expect("in the summary").finalize();
            match parse_record(op::FOOTER, &body) {
                Ok(Record::Footer(ft)) => {
                    if ft.summary_crc != 0 && ft.summary_crc != calculated {
                        damage!(
                            format!(
                                "summary CRC mismatch (saved {:#010x}, computed {calculated:#010x})",
                                ft.summary_crc
                            ),
                            None,
                            None,
                        );
                    }
                }
                Ok(_) | Err(_) => damage!("the footer does not parse".into(), None, None),
            }
            let remain = len - pos;
            if remain < 8 {
                end.cut = Some(format!(
                    "the file ends {remain} bytes into the end magic (offset {pos})"
                ));
                break;
            }
            let mut tail = [0u8; 8];
            r.read_exact(&mut tail).map_err(io)?;
            if tail != magic {
                end.damage.push(Damage {
                    offset: pos,
                    len: 8,
                    chunk: None,
                    time_ns: None,
                    messages: None,
                    what: "the end magic is damaged".into(),
                });
            }
            if remain > 8 {
                end.damage.push(Damage {
                    offset: pos + 8,
                    len: remain - 8,
                    chunk: None,
                    time_ns: None,
                    messages: None,
                    what: format!("{} bytes after the end magic", remain - 8),
                });
            }
            end.finished = true;
            break;
        }
        if opcode == op::DATA_END {
            let calculated = data_crc.clone().finalize();
            match parse_record(op::DATA_END, &body) {
                Ok(Record::DataEnd(d)) => {
                    if d.data_section_crc != 0 && d.data_section_crc != calculated {
                        // Chunk damage also breaks this CRC: say so only
                        // when nothing else explains it (a damaged record
                        // outside the chunks: metadata, an index).
                        if end.damage.is_empty() {
                            damage!(
                                format!(
                                    "data section CRC mismatch (saved {:#010x}, computed {calculated:#010x}): a record outside the chunks (metadata, schemas, indexes) is damaged",
                                    d.data_section_crc
                                ),
                                None,
                                None,
                            );
                        }
                    }
                }
                Ok(_) | Err(_) => damage!("the data-end record does not parse".into(), None, None),
            }
            summary_crc = Some(crc32fast::Hasher::new());
            continue;
        }
        data_crc.update(&hdr);
        data_crc.update(&body);
        let after_bad = std::mem::take(&mut after_bad_chunk);
        match opcode {
            op::CHUNK => {
                let index = chunks;
                chunks += 1;
                match decode_chunk(&hdr, &body) {
                    Ok(recs) => {
                        for (op, data) in &recs {
                            // Checked by the chunk's CRC: a record that does
                            // not parse was written so; skip it.
                            let Ok(rec) = parse_record(*op, data) else {
                                continue;
                            };
                            end.records += 1;
                            if !f(&rec)? {
                                end.stopped = true;
                                return Ok(end);
                            }
                        }
                    }
                    Err((what, time_ns)) => {
                        damage!(what, Some(index), time_ns);
                        after_bad_chunk = true;
                    }
                }
            }
            op::FOOTER => {
                damage!("a footer without a data-end record".into(), None, None,);
                end.cut = Some(format!("the data section stops at offset {rec_pos}"));
                break;
            }
            // The message indexes after a damaged chunk count what it held.
            op::MESSAGE_INDEX if after_bad => {
                after_bad_chunk = true;
                if let Ok(Record::MessageIndex(mi)) = parse_record(opcode, &body)
                    && let Some(d) = end.damage.last_mut()
                {
                    *d.messages.get_or_insert(0) += mi.records.len() as u64;
                }
            }
            // Indexes are not read otherwise (every reader walks the file).
            op::MESSAGE_INDEX
            | op::CHUNK_INDEX
            | op::METADATA_INDEX
            | op::ATTACHMENT_INDEX
            | op::SUMMARY_OFFSET
            | op::STATISTICS => {}
            op::HEADER if seen_header => damage!("a second header record".into(), None, None),
            _ => match parse_record(opcode, &body) {
                Ok(rec) => {
                    seen_header |= opcode == op::HEADER;
                    end.records += 1;
                    if !f(&rec)? {
                        end.stopped = true;
                        return Ok(end);
                    }
                }
                Err(e) => damage!(
                    format!("record (opcode {opcode:#04x}) does not parse: {e}"),
                    None,
                    None,
                ),
            },
        }
    }
    Ok(end)
}

/// [`mcap::parse_record`] after [`lint`]: the MCAP parser sizes a string's
/// buffer by its 32-bit length field before reading it (up to 4 GiB), so
/// every length is checked against the record's bytes first. Records of
/// kinds actemu does not write are not parsed.
fn parse_record(opcode: u8, body: &[u8]) -> mcap::McapResult<Record<'_>> {
    lint(opcode, body).map_err(|e| {
        mcap::McapError::DecompressionError(format!(
            "record (opcode {opcode:#04x}) does not fit its length: {e}"
        ))
    })?;
    mcap::parse_record(opcode, body)
}

/// Checks that the strings and maps of a record of kind `opcode` fit in
/// `body`; refuses kinds that are not read.
fn lint(opcode: u8, body: &[u8]) -> Result<(), String> {
    struct Cur<'a>(&'a [u8]);
    impl Cur<'_> {
        fn skip(&mut self, n: usize) -> Result<(), String> {
            if n > self.0.len() {
                return Err(format!("{n} bytes wanted, {} left", self.0.len()));
            }
            self.0 = &self.0[n..];
            Ok(())
        }
        fn u32(&mut self) -> Result<usize, String> {
            let b: [u8; 4] = self
                .0
                .get(..4)
                .ok_or("the record ends early")?
                .try_into()
                .expect("4 bytes");
            self.0 = &self.0[4..];
            Ok(u32::from_le_bytes(b) as usize)
        }
        fn string(&mut self) -> Result<(), String> {
            let n = self.u32()?;
            self.skip(n)
        }
        fn map(&mut self) -> Result<(), String> {
            let n = self.u32()?;
            if n > self.0.len() {
                return Err(format!("a map of {n} bytes, {} left", self.0.len()));
            }
            let mut m = Cur(&self.0[..n]);
            while !m.0.is_empty() {
                m.string()?;
                m.string()?;
            }
            self.skip(n)
        }
    }
    let mut c = Cur(body);
    match opcode {
        op::HEADER => {
            c.string()?;
            c.string()
        }
        op::SCHEMA => {
            c.skip(2)?;
            c.string()?;
            c.string()?;
            c.string()
        }
        op::CHANNEL => {
            c.skip(4)?;
            c.string()?;
            c.string()?;
            c.map()
        }
        op::METADATA => {
            c.string()?;
            c.map()
        }
        op::CHUNK => {
            c.skip(28)?;
            c.string()
        }
        op::MESSAGE | op::MESSAGE_INDEX | op::FOOTER | op::DATA_END => Ok(()),
        _ => Err("not a record kind actemu reads".into()),
    }
}

/// A source a scan can seek in.
pub(crate) trait SourceDyn: Read + Seek {}
impl<T: Read + Seek + ?Sized> SourceDyn for T {}

/// The records of one chunk record (`hdr` = opcode and length, `body` its
/// content), after its CRC was checked; or what is wrong and the time range
/// its header claims.
#[allow(clippy::type_complexity)]
fn decode_chunk(
    hdr: &[u8; 9],
    body: &[u8],
) -> Result<Vec<(u8, Vec<u8>)>, (String, Option<(u64, u64)>)> {
    let header = match parse_record(op::CHUNK, body) {
        Ok(Record::Chunk { header, .. }) => header,
        Ok(_) => return Err(("not a chunk".into(), None)),
        Err(e) => return Err((format!("the chunk header does not parse: {e}"), None)),
    };
    let times = Some((header.message_start_time, header.message_end_time));
    let compressed = header.compressed_size;
    let limit = MAX_CHUNK_BYTES.min(compressed.saturating_mul(MAX_CHUNK_RATIO).max(1 << 16));
    if header.uncompressed_size > limit {
        return Err((
            format!(
                "the chunk claims {} uncompressed bytes from {compressed} compressed (at most {limit})",
                header.uncompressed_size
            ),
            times,
        ));
    }
    if header.compression.is_empty() && header.uncompressed_size != compressed {
        return Err((
            format!(
                "an uncompressed chunk of {compressed} bytes claims {} bytes",
                header.uncompressed_size
            ),
            times,
        ));
    }
    // The chunk's own reader: the CRC is checked over the whole
    // decompressed chunk before its first record is yielded.
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit as usize),
    );
    let mut fed = false;
    let mut out = Vec::new();
    while let Some(ev) = reader.next_event() {
        match ev {
            Ok(LinearReadEvent::ReadRequest(_)) => {
                if fed {
                    reader.notify_read(0);
                } else {
                    let n = hdr.len() + body.len();
                    let buf = reader.insert(n);
                    buf[..hdr.len()].copy_from_slice(hdr);
                    buf[hdr.len()..n].copy_from_slice(body);
                    reader.notify_read(n);
                    fed = true;
                }
            }
            Ok(LinearReadEvent::Record { data, opcode }) => out.push((opcode, data.to_vec())),
            Err(e) => return Err((format!("{e}"), times)),
        }
    }
    Ok(out)
}

/// The offset of the next chunk at or after `from` whose CRC checks out,
/// for walking on past a damaged record length.
fn resync(
    r: &mut dyn SourceDyn,
    from: u64,
    len: u64,
    path: &Path,
) -> Result<Option<u64>, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    const WINDOW: usize = 1 << 20;
    let mut win = vec![0u8; WINDOW + 9];
    let mut start = from;
    let mut body = Vec::new();
    while start + 9 <= len {
        let want = ((len - start) as usize).min(win.len());
        r.seek(SeekFrom::Start(start)).map_err(io)?;
        r.read_exact(&mut win[..want]).map_err(io)?;
        let last = want.saturating_sub(9);
        for i in 0..=last {
            if win[i] != op::CHUNK || i + 9 > want {
                continue;
            }
            let p = start + i as u64;
            let rlen = u64::from_le_bytes(win[i + 1..i + 9].try_into().expect("8 bytes"));
            // A chunk header alone is 40 bytes.
            if !(40..=MAX_RECORD_BYTES).contains(&rlen) || rlen > len - p - 9 {
                continue;
            }
            let hdr: [u8; 9] = win[i..i + 9].try_into().expect("9 bytes");
            body.clear();
            body.resize(rlen as usize, 0);
            r.seek(SeekFrom::Start(p + 9)).map_err(io)?;
            r.read_exact(&mut body).map_err(io)?;
            let crc_ok = matches!(
                parse_record(op::CHUNK, &body),
                Ok(Record::Chunk { ref header, .. }) if header.uncompressed_crc != 0
            );
            if crc_ok && decode_chunk(&hdr, &body).is_ok() {
                return Ok(Some(p));
            }
        }
        if want < win.len() {
            break;
        }
        start += (last + 1) as u64;
    }
    Ok(None)
}

/// One item of a log, as [`read_log`] hands it out.
#[derive(Debug)]
pub(crate) enum Item<'a> {
    /// A metadata record (the rig record comes first, the summary last).
    Metadata(&'a str, &'a BTreeMap<String, String>),
    /// A message on `topic`.
    Message {
        /// Its topic.
        topic: &'a str,
        /// Sequence (tick, modulo 2³²).
        sequence: u32,
        /// Log time, ns.
        log_time: u64,
        /// The CDR payload.
        data: &'a [u8],
    },
}

/// Channel facts collected while reading.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ChannelFacts {
    /// Topic.
    pub topic: String,
    /// Schema name (ROS type).
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Messages read.
    pub messages: u64,
}

/// Reads a log's items in order, keeping channel facts.
pub(crate) fn read_log(
    path: &Path,
    f: impl FnMut(Item<'_>) -> Result<bool, ReadError>,
) -> Result<(ScanEnd, Vec<ChannelFacts>), ReadError> {
    let (mut r, len) = open(path)?;
    read_log_source(path, &mut r, len, f)
}

/// [`read_log`] of any source.
pub(crate) fn read_log_source(
    path: &Path,
    r: &mut dyn SourceDyn,
    len: u64,
    mut f: impl FnMut(Item<'_>) -> Result<bool, ReadError>,
) -> Result<(ScanEnd, Vec<ChannelFacts>), ReadError> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, ChannelFacts> = BTreeMap::new();
    let end = scan_source(path, r, len, |rec| match rec {
        Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name.clone());
            Ok(true)
        }
        Record::Channel(c) => {
            channels.entry(c.id).or_insert_with(|| ChannelFacts {
                topic: c.topic.clone(),
                schema: schemas.get(&c.schema_id).cloned().unwrap_or_default(),
                encoding: c.message_encoding.clone(),
                messages: 0,
            });
            Ok(true)
        }
        Record::Metadata(m) => f(Item::Metadata(&m.name, &m.metadata)),
        Record::Message { header, data } => {
            let Some(ch) = channels.get_mut(&header.channel_id) else {
                return Ok(true);
            };
            ch.messages += 1;
            f(Item::Message {
                topic: &ch.topic,
                sequence: header.sequence,
                log_time: header.log_time,
                data,
            })
        }
        _ => Ok(true),
    })?;
    Ok((end, channels.into_values().collect()))
}

/// A log's rig record and summary, read from its metadata records.
#[derive(Debug, Clone)]
pub(crate) struct Header {
    pub rig: RigDescription,
}

/// Reads the rig record (the metadata records before the first message).
pub(crate) fn read_header(path: &Path) -> Result<Header, ReadError> {
    let mut meta = Vec::new();
    read_log(path, |item| match item {
        Item::Metadata(name, m) => {
            meta.push((name.to_string(), m.clone()));
            Ok(true)
        }
        Item::Message { .. } => Ok(false),
    })?;
    header_from(path, &meta)
}

/// The rig record from metadata records.
pub(crate) fn header_from(
    path: &Path,
    meta: &[(String, BTreeMap<String, String>)],
) -> Result<Header, ReadError> {
    let rig = from_metadata(meta).map_err(|source| ReadError::Meta {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(Header { rig })
}

/// Decodes a tick message.
pub(crate) fn decode_tick(
    path: &Path,
    topic: &str,
    seq: u32,
    data: &[u8],
) -> Result<TickMsg, ReadError> {
    actemu_msgs::decode_cdr(data).map_err(|e| ReadError::Decode {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        tick: seq as u64,
        message: e.to_string(),
    })
}

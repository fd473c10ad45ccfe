//! Streaming reads of a log, finished or cut short (a killed run): records
//! are yielded in file order until the data section ends or the file stops
//! in the middle of a record.

use crate::meta::{MetaError, from_metadata};
use crate::msgs::TickMsg;
use actemu_core::RigDescription;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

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
    /// The output file could not be written.
    #[error(transparent)]
    Write(#[from] crate::writer::RecordError),
    /// The output file could not be created.
    #[error(transparent)]
    Open(#[from] crate::writer::RecordOpenError),
}

/// How a scan ended.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub(crate) struct ScanEnd {
    /// The data section ended properly (a finished log).
    pub finished: bool,
    /// The file stopped or broke here (what the reader said).
    pub cut: Option<String>,
    /// Records read.
    pub records: u64,
}

/// Reads `path` record by record (chunks decompressed), calling `f` for
/// each record of the data section. `f` returns `false` to stop early.
pub(crate) fn scan(
    path: &Path,
    mut f: impl FnMut(&Record<'_>) -> Result<bool, ReadError>,
) -> Result<ScanEnd, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(io)?;
    let mut reader =
        LinearReader::new_with_options(LinearReaderOptions::default().with_skip_end_magic(true));
    let mut end = ScanEnd::default();
    while let Some(ev) = reader.next_event() {
        match ev {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let buf = reader.insert(n);
                let got = file.read(buf).map_err(io)?;
                reader.notify_read(got);
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                let rec = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        end.cut = Some(e.to_string());
                        break;
                    }
                };
                end.records += 1;
                match rec {
                    Record::DataEnd(_) | Record::Footer(_) => {
                        end.finished = true;
                        break;
                    }
                    r => {
                        if !f(&r)? {
                            break;
                        }
                    }
                }
            }
            Err(e) => {
                if end.records == 0 {
                    return Err(ReadError::NotMcap {
                        path: path.to_path_buf(),
                        message: e.to_string(),
                    });
                }
                end.cut = Some(e.to_string());
                break;
            }
        }
    }
    Ok(end)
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
    mut f: impl FnMut(Item<'_>) -> Result<bool, ReadError>,
) -> Result<(ScanEnd, Vec<ChannelFacts>), ReadError> {
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, ChannelFacts> = BTreeMap::new();
    let end = scan(path, |rec| match rec {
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
    let rig = from_metadata(&meta).map_err(|source| ReadError::Meta {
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

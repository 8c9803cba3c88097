//! Reading a pendubot MCAP log back: [`read_log`] (strict) and [`read_log_with`].
//!
//! The file is scanned linearly (chunks decompressed in order), not through its index, so the
//! same code reads a finished file and one cut short by a crash. Strict mode requires a complete
//! file; tolerant mode keeps every record before the first damaged or missing one — for a file
//! left by SIGKILL, everything up to the last completed chunk, i.e. up to the writer's last
//! flush — and says where reading stopped in [`LogContents::damage`].
//!
//! Before any message is decoded, [`integrity::check`](crate::integrity::check) verifies the
//! framing, every chunk's CRC, the data section's CRC and the summary section's CRC. Strict
//! reading fails on a mismatch with [`ReadError::Corrupt`], or on broken framing with
//! [`ReadError::Damaged`], naming the byte offset; tolerant reading skips the damaged chunks
//! (and says how many bytes it skipped), ignores a damaged summary (the records are read from
//! the chunks) and stops where the framing breaks.
//!
//! Both passes stream the file through bounded buffers, never holding it whole: memory is the
//! decoded records plus a few buffers of at most [`MAX_RECORD_BYTES`] each, whatever the
//! file's size or the lengths it claims.

use std::collections::HashMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::Record as McapRecord;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde::Deserialize;

use crate::integrity::{MAX_RECORD_BYTES, Spliced};
use crate::proto::{EventPb, ModeChangePb, StatePb, TimingPb};
use crate::records::{Level, StateSample, TimingSnapshot};
use crate::schema::{
    self, TOPIC_EVENT, TOPIC_LOG, TOPIC_MODE, TOPIC_SCENE, TOPIC_STATE, TOPIC_TIMING,
};
use prost::Message as _;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Bytes handed to the MCAP reader at a time (more when one record needs more).
const READ_BYTES: usize = 64 * 1024;

/// The largest log read, bytes (16 GiB: about 36 h at 2 kHz). The file is streamed, never held
/// whole; this bounds the decoded records [`LogContents`] holds.
pub const MAX_LOG_BYTES: u64 = 16 << 30;

/// A failure to read a log.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be read.
    #[error("cannot read log file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{path} is not an MCAP file (no MCAP magic at its start)")]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// Strict mode: the file is truncated or damaged.
    #[error(
        "{path} is truncated or damaged after {messages} messages ({reason}); read it in tolerant mode to recover what precedes the damage"
    )]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Messages before the damage.
        messages: u64,
        /// Where and what (the integrity scan's damage, or what the MCAP reader reported).
        reason: String,
    },
    /// Strict mode: a chunk or the data section does not match its CRC.
    #[error("{path} is damaged {damage}; read it in tolerant mode to skip the damaged chunks")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Where and what.
        damage: crate::integrity::Damage,
    },
    /// A topic every pendubot log has is missing.
    #[error("{path} has no {topic} channel: not a pendubot log")]
    MissingTopic {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: &'static str,
    },
    /// A message could not be decoded.
    #[error("{path}: message {sequence} on {topic} does not decode: {source}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's sequence number.
        sequence: u32,
        /// Why.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// How to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReadOptions {
    /// Recover what precedes damage instead of failing.
    pub tolerant: bool,
}

/// A `/pendubot/mode` message.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ModeRecord {
    /// Time since the run start, s.
    pub t: f64,
    /// Mode before.
    #[serde(rename = "from")]
    pub from_q: i8,
    /// Mode after.
    #[serde(rename = "to")]
    pub to_q: i8,
    /// p after.
    pub p: u8,
    /// Why.
    pub reason: String,
}

/// A `/pendubot/event` message (issue 21): see [`crate::DaemonEvent`].
#[derive(Debug, Clone, PartialEq)]
pub struct EventRecord {
    /// Time since the run start, s.
    pub t: f64,
    /// `"state"`, `"refused"`, `"parameter"`.
    pub kind: String,
    /// The state before.
    pub from: String,
    /// The state after.
    pub to: String,
    /// The command, fault or key.
    pub command: String,
    /// Who asked.
    pub source: String,
    /// Why, or the goal.
    pub detail: String,
    /// A value (NaN if none).
    pub value: f64,
}

/// A `/log` message.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    /// The message's log time, ns since the Unix epoch.
    pub log_time_ns: u64,
    /// Severity.
    pub level: Level,
    /// Text.
    pub message: String,
    /// Who logged it.
    pub name: String,
}

/// Everything in a pendubot log.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LogContents {
    /// `/pendubot/state`, in file order.
    pub states: Vec<StateSample>,
    /// `/pendubot/mode`.
    pub modes: Vec<ModeRecord>,
    /// `/pendubot/timing`.
    pub timings: Vec<TimingSnapshot>,
    /// `/log`.
    pub logs: Vec<LogLine>,
    /// `/pendubot/event` (none in logs written before issue 21).
    pub events: Vec<EventRecord>,
    /// Number of `/pendubot/scene` messages.
    pub scene_messages: u64,
    /// The stored configuration (`config.toml` attachment, else the metadata entry).
    pub config_toml: Option<String>,
    /// The run start, ns since the Unix epoch, from the metadata.
    pub start_unix_ns: Option<u64>,
    /// Whether the file ends with a summary section (it was finished cleanly).
    pub summary_present: bool,
    /// Tolerant mode: why reading stopped early, if it did.
    pub damage: Option<String>,
    /// The message encoding of `/pendubot/state`: `"protobuf"`, or `"json"` in logs written
    /// before the protobuf encoding.
    pub state_encoding: String,
    /// Size of the file, bytes.
    pub file_bytes: u64,
}

impl LogContents {
    /// Bytes of file per state sample (all topics included), if there are samples.
    pub fn bytes_per_state(&self) -> Option<f64> {
        (!self.states.is_empty()).then(|| self.file_bytes as f64 / self.states.len() as f64)
    }
}

#[derive(Deserialize)]
struct FoxgloveTime {
    sec: u64,
    nsec: u64,
}

#[derive(Deserialize)]
struct FoxgloveLog {
    timestamp: FoxgloveTime,
    level: u8,
    message: String,
    name: String,
}

/// Reads a complete log (strict).
pub fn read_log(path: impl AsRef<Path>) -> Result<LogContents, ReadError> {
    read_log_with(path, ReadOptions::default())
}

/// Reads a log with `opts`.
pub fn read_log_with(path: impl AsRef<Path>, opts: ReadOptions) -> Result<LogContents, ReadError> {
    let path = path.as_ref();
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    // A FIFO or a device would block or never end: only regular files of bounded size.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a directory, FIFO, socket or device)",
        )));
    }
    if meta.len() > MAX_LOG_BYTES {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{} bytes is more than the {MAX_LOG_BYTES} bytes a log may have",
                meta.len()
            ),
        )));
    }
    let file = std::fs::File::open(path).map_err(io)?;
    parse_from(
        std::io::BufReader::with_capacity(READ_BYTES, file),
        meta.len(),
        path,
        opts,
    )
}

/// A channel: its topic, whether its messages are JSON (logs before protobuf), and whether a
/// state's `t` is its log time (`proto::T_FROM_LOG_TIME`, logs since issue 21).
struct Chan {
    topic: String,
    json: bool,
    t_from_log_time: bool,
}

/// Decodes one message as `J` from JSON or as `P` from protobuf, then maps it to `T`.
fn decode<'a, J: Deserialize<'a>, P: prost::Message + Default, T>(
    data: &'a [u8],
    chan: &Chan,
    path: &Path,
    sequence: u32,
    from_json: impl FnOnce(J) -> T,
    from_pb: impl FnOnce(P) -> T,
) -> Result<T, ReadError> {
    let err = |source: Box<dyn std::error::Error + Send + Sync>| ReadError::Decode {
        path: path.to_path_buf(),
        topic: chan.topic.clone(),
        sequence,
        source,
    };
    if chan.json {
        serde_json::from_slice(data)
            .map(from_json)
            .map_err(|e| err(e.into()))
    } else {
        P::decode(data).map(from_pb).map_err(|e| err(e.into()))
    }
}

fn id<T>(t: T) -> T {
    t
}

fn log_line(log_time_ns: u64, level: i64, message: String, name: String) -> LogLine {
    LogLine {
        log_time_ns,
        level: u8::try_from(level)
            .ok()
            .and_then(Level::from_foxglove)
            .unwrap_or(Level::Error),
        message,
        name,
    }
}

#[cfg(test)]
pub(crate) fn parse(buf: &[u8], path: &Path, opts: ReadOptions) -> Result<LogContents, ReadError> {
    parse_from(std::io::Cursor::new(buf), buf.len() as u64, path, opts)
}

/// Reads the `len` bytes of `file`: the integrity scan, then the records through the MCAP
/// reader, both streamed through bounded buffers (at most one record of
/// [`MAX_RECORD_BYTES`] held at a time), so memory holds the decoded records and not the file.
fn parse_from<R: Read + Seek>(
    mut file: R,
    len: u64,
    path: &Path,
    opts: ReadOptions,
) -> Result<LogContents, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut magic = [0u8; MAGIC.len()];
    if len < MAGIC.len() as u64 || file.read_exact(&mut magic).is_err() || magic[..] != *MAGIC {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    file.seek(SeekFrom::Start(0)).map_err(io)?;
    let integrity = crate::integrity::check_stream(&mut file, len).map_err(io)?;
    let mut notes = Vec::new();
    let mut end = len;
    let mut skip = Vec::new();
    if opts.tolerant {
        if let Some(d) = &integrity.bad_data_crc
            && integrity.bad_chunks.is_empty()
        {
            notes.push(format!("{d}; records outside the chunks may be damaged"));
        }
        if let Some((_, first)) = integrity.bad_chunks.first() {
            skip = integrity
                .bad_chunks
                .iter()
                .map(|(r, _)| r.start as u64..r.end as u64)
                .collect();
            let bytes: u64 = skip.iter().map(|r| r.end - r.start).sum();
            notes.push(format!(
                "skipped {} damaged chunk(s) of {} ({bytes} bytes), the first {first}",
                skip.len(),
                integrity.chunks,
            ));
        }
        if let (Some(d), Some(start)) = (&integrity.bad_summary, integrity.summary_start) {
            // The summary is only an index of the chunks: read without it.
            notes.push(format!(
                "{d}; the summary was ignored and the records read from the chunks"
            ));
            end = start;
        }
        if let Some(d) = &integrity.broken_at {
            end = end.min(d.offset);
        }
    } else if let Some(d) = integrity.first() {
        return Err(if integrity.broken_at.as_ref() == Some(d) {
            ReadError::Damaged {
                path: path.to_path_buf(),
                messages: integrity.messages,
                reason: d.to_string(),
            }
        } else {
            ReadError::Corrupt {
                path: path.to_path_buf(),
                damage: d.clone(),
            }
        });
    }

    let mut stream = Spliced::new(file, end, skip).map_err(io)?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            // A truncated file has no end magic; everything else is read as usual.
            .with_skip_end_magic(opts.tolerant)
            .with_validate_chunk_crcs(!opts.tolerant)
            .with_record_length_limit(MAX_RECORD_BYTES as usize),
    );
    let mut contents = Contents::new(path, len);
    let mut stopped = None;
    while let Some(event) = reader.next_event() {
        let rec = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = stream
                    .read(reader.insert(need.max(READ_BYTES)))
                    .map_err(io)?;
                reader.notify_read(n);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => mcap::parse_record(opcode, data),
            Err(e) => Err(e),
        };
        match rec {
            Ok(rec) => contents.record(rec)?,
            Err(e) if opts.tolerant => {
                stopped = Some(e);
                break;
            }
            Err(e) => {
                return Err(ReadError::Damaged {
                    path: path.to_path_buf(),
                    messages: contents.messages,
                    reason: crate::writer::error_chain(&e),
                });
            }
        }
    }
    let messages = contents.messages;
    match (stopped, &integrity.broken_at) {
        (Some(e), _) => notes.push(format!(
            "reading stopped after {messages} messages: {}",
            crate::writer::error_chain(&e)
        )),
        (None, Some(d)) if opts.tolerant => {
            notes.push(format!("reading stopped after {messages} messages {d}"));
        }
        _ => {}
    }
    let mut out = contents.finish()?;
    out.damage = (!notes.is_empty()).then(|| notes.join("; "));
    out.summary_present = out.damage.is_none() && integrity.summary_present;
    Ok(out)
}

/// The records of a log decoded into its [`LogContents`], one at a time.
struct Contents<'p> {
    path: &'p Path,
    out: LogContents,
    topics: HashMap<u16, Chan>,
    messages: u64,
    meta_config: Option<String>,
}

impl<'p> Contents<'p> {
    fn new(path: &'p Path, file_bytes: u64) -> Contents<'p> {
        Contents {
            path,
            out: LogContents {
                file_bytes,
                ..LogContents::default()
            },
            topics: HashMap::new(),
            messages: 0,
            meta_config: None,
        }
    }

    fn record(&mut self, rec: McapRecord<'_>) -> Result<(), ReadError> {
        match rec {
            McapRecord::Channel(c) => {
                if c.topic == TOPIC_STATE {
                    self.out.state_encoding = c.message_encoding.clone();
                }
                let json = c.message_encoding == "json";
                let (k, v) = crate::proto::T_FROM_LOG_TIME;
                let t_from_log_time = c.metadata.get(k).is_some_and(|m| m == v);
                self.topics.insert(
                    c.id,
                    Chan {
                        topic: c.topic,
                        json,
                        t_from_log_time,
                    },
                );
            }
            McapRecord::Message { header, data } => {
                self.messages += 1;
                let Some(ch) = self.topics.get(&header.channel_id) else {
                    return Ok(());
                };
                let seq = header.sequence;
                let d = &data[..];
                match ch.topic.as_str() {
                    TOPIC_STATE => {
                        let mut s = decode(d, ch, self.path, seq, id, |p: StatePb| p.sample())?;
                        if ch.t_from_log_time {
                            let start = self.out.start_unix_ns.unwrap_or(0);
                            s.t = header.log_time.saturating_sub(start) as f64 / 1e9;
                        }
                        self.out.states.push(s);
                    }
                    TOPIC_MODE => self.out.modes.push(decode(
                        d,
                        ch,
                        self.path,
                        seq,
                        id,
                        |p: ModeChangePb| ModeRecord {
                            t: p.t,
                            from_q: i8::try_from(p.from).unwrap_or(i8::MIN),
                            to_q: i8::try_from(p.to).unwrap_or(i8::MIN),
                            p: u8::try_from(p.p).unwrap_or(u8::MAX),
                            reason: p.reason,
                        },
                    )?),
                    TOPIC_TIMING => {
                        self.out
                            .timings
                            .push(decode(d, ch, self.path, seq, id, |p: TimingPb| p.record())?)
                    }
                    TOPIC_SCENE => self.out.scene_messages += 1,
                    TOPIC_EVENT => {
                        let e = EventPb::decode(d).map_err(|e| ReadError::Decode {
                            path: self.path.to_path_buf(),
                            topic: ch.topic.clone(),
                            sequence: seq,
                            source: e.into(),
                        })?;
                        self.out.events.push(EventRecord {
                            t: e.t,
                            kind: e.kind,
                            from: e.from,
                            to: e.to,
                            command: e.command,
                            source: e.source,
                            detail: e.detail,
                            value: e.value,
                        });
                    }
                    TOPIC_LOG => self.out.logs.push(decode(
                        d,
                        ch,
                        self.path,
                        seq,
                        |l: FoxgloveLog| {
                            let ns = l
                                .timestamp
                                .sec
                                .saturating_mul(1_000_000_000)
                                .saturating_add(l.timestamp.nsec);
                            log_line(ns, i64::from(l.level), l.message, l.name)
                        },
                        |l: foxglove::messages::Log| {
                            let ns = l.timestamp.map_or(0, |t| t.total_nanos());
                            log_line(ns, i64::from(l.level), l.message, l.name)
                        },
                    )?),
                    _ => {}
                }
            }
            McapRecord::Attachment { header, data, .. }
                if header.name == schema::CONFIG_ATTACHMENT =>
            {
                self.out.config_toml = Some(String::from_utf8_lossy(&data).into_owned());
            }
            McapRecord::Metadata(m) if m.name == schema::RUN_METADATA => {
                self.meta_config = m.metadata.get("config.toml").cloned();
                self.out.start_unix_ns =
                    m.metadata.get("start_unix_ns").and_then(|s| s.parse().ok());
            }
            _ => {}
        }
        Ok(())
    }

    /// The contents, the configuration taken from the metadata when there is no attachment;
    /// an error if a topic every pendubot log has is missing.
    fn finish(mut self) -> Result<LogContents, ReadError> {
        if self.out.config_toml.is_none() {
            self.out.config_toml = self.meta_config;
        }
        for topic in schema::TOPICS {
            if !self.topics.values().any(|c| c.topic == topic) {
                return Err(ReadError::MissingTopic {
                    path: self.path.to_path_buf(),
                    topic,
                });
            }
        }
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use std::cell::RefCell;
    use std::io::{Cursor, Seek, SeekFrom, Write};
    use std::rc::Rc;
    use std::sync::Arc;
    use std::sync::atomic::AtomicU64;

    use super::*;
    use crate::records::Record;
    use crate::sink::Envelope;
    use crate::writer::{Compression, Core, WriterOptions};

    /// An in-memory file whose bytes the test can copy at any moment, as a crash would leave them.
    #[derive(Clone, Default)]
    struct SharedFile(Rc<RefCell<Cursor<Vec<u8>>>>);

    impl Write for SharedFile {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.borrow_mut().write(buf)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for SharedFile {
        fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
            self.0.borrow_mut().seek(pos)
        }
    }

    fn state(k: u64) -> Envelope {
        Envelope {
            record: Record::State(StateSample {
                t: k as f64 * 0.0005,
                x_hat: [k as f64, 0.5, -(k as f64), 0.25],
                ..StateSample::default()
            }),
            dropped_before: 0,
        }
    }

    #[test]
    fn tolerant_reading_of_a_crash_image_recovers_exactly_the_flushed_chunks() {
        for compression in [Compression::None, Compression::Zstd] {
            let file = SharedFile::default();
            let opts = WriterOptions {
                compression,
                // Large chunks: only flushes close them here.
                chunk_size: 64 * 1024 * 1024,
                config_toml: "a = 1\n".to_string(),
                ..WriterOptions::default()
            };
            let path = Path::new("mem.mcap");
            let mut core =
                Core::new(file.clone(), path, &opts, Arc::new(AtomicU64::new(0))).unwrap();
            for k in 0..1_000 {
                core.write(&state(k)).unwrap();
            }
            core.flush().unwrap();
            for k in 1_000..1_700 {
                core.write(&state(k)).unwrap();
            }
            core.flush().unwrap();
            // These sit in the open chunk when the process dies.
            for k in 1_700..4_000 {
                core.write(&state(k)).unwrap();
            }
            let image = file.0.borrow().get_ref().clone();

            let strict = parse(&image, path, ReadOptions { tolerant: false });
            assert!(
                matches!(strict, Err(ReadError::Damaged { .. })),
                "{compression:?}"
            );

            let log = parse(&image, path, ReadOptions { tolerant: true }).unwrap();
            assert_eq!(log.states.len(), 1_700, "{compression:?}");
            for (k, s) in log.states.iter().enumerate() {
                assert_eq!(s.x_hat[0], k as f64);
            }
            assert!(!log.summary_present);
            assert_eq!(log.config_toml.as_deref(), Some("a = 1\n"));
            if compression == Compression::None {
                // Uncompressed chunk bytes reach the file as they are written: a partial chunk.
                assert!(log.damage.is_some());
            }

            // Finishing the same file makes it complete again.
            core.finish().unwrap();
            let image = file.0.borrow().get_ref().clone();
            let log = parse(&image, path, ReadOptions::default()).unwrap();
            assert_eq!(log.states.len(), 4_000);
            assert!(log.summary_present);
        }
    }

    #[test]
    fn a_file_cut_inside_the_header_is_damaged_not_a_panic() {
        let file = SharedFile::default();
        let path = Path::new("mem.mcap");
        let core = Core::new(
            file.clone(),
            path,
            &WriterOptions::default(),
            Arc::new(AtomicU64::new(0)),
        )
        .unwrap();
        drop(core.finish());
        let image = file.0.borrow().get_ref().clone();
        for cut in [9, 20, image.len() / 2, image.len() - 1] {
            let r = parse(&image[..cut], path, ReadOptions::default());
            assert!(
                matches!(
                    r,
                    Err(ReadError::Damaged { .. }) | Err(ReadError::MissingTopic { .. })
                ),
                "cut at {cut}: {r:?}"
            );
            // Tolerant mode never panics either; it may or may not find the channels.
            let _ = parse(&image[..cut], path, ReadOptions { tolerant: true });
        }
    }
}

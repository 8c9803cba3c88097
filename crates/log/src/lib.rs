//! The pendubot's log: what the RT loop records, how it hands records off without ever
//! blocking, and how they end up in (and come back from) an MCAP file that Foxglove opens.
//!
//! * [`records`]: the record types, all `Copy` and of fixed size, so the loop can send them
//!   through a pre-allocated queue without allocating.
//! * [`sink`]: the one narrow trait between the loop and the logger, [`LogSink::push`], and its
//!   implementation [`RingSink`] (a wait-free SPSC ring the writer drains on its own timer, so a
//!   push never locks, never wakes anyone and makes no system call; a full ring drops and
//!   counts, and the count is itself logged).
//! * [`writer`]: the writer thread ([`spawn_writer`]) that turns records into the MCAP topics of
//!   `architecture.md` (protobuf messages with their schemas, a Foxglove scene, `foxglove.Log`),
//!   closes a chunk and flushes at least every `flush_interval`, and stores the configuration.
//! * `encode`: the one encoder of records into the topics' messages (names, schemas, log
//!   times, the scene throttle), shared by the writer and the live view.
//! * [`reader`]: [`read_log`] for tools and tests, strict or tolerant of a truncated file.
//! * [`integrity`]: the chunk and data-section CRC checks the reader runs first.
//! * [`parts`]: a log's files described from their summaries alone (`log info DIR`).
//! * [`schema`]: the JSON schemas and the JSON shapes of the messages.
//!
//! Times inside records are seconds since the run start (`t`); the file's `log_time` is that
//! plus the run's start as Unix time, in ns. Only the writer thread and the reader allocate.
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub(crate) mod encode;
pub mod integrity;
#[cfg(feature = "live")]
pub mod live;
pub mod parts;
pub mod proto;
pub mod reader;
pub mod records;
pub mod schema;
pub mod sink;
pub mod writer;

pub use reader::{
    EventRecord, LogContents, LogLine, ModeRecord, ReadError, ReadOptions, read_log, read_log_with,
};
pub use records::{
    DaemonEvent, Level, LogEvent, ModeChange, Record, StateSample, Stats, TimingSnapshot,
};
pub use sink::{ChannelSink, Dropped, Envelope, LogSink, NoLog, RingReceiver, RingSink};
pub use writer::{
    Compression, DEFAULT_DRAIN_INTERVAL, SceneOptions, Tap, WriterError, WriterHandle,
    WriterOptions, WriterProgress, WriterStats, check_dir_writable, log_file_name, part_path,
    prepare_log_dir, spawn_writer,
};
pub use writer::{LogName, OurFile, our_files, parse_log_name};

//! The writer thread: records from the queue → MCAP file.
//!
//! [`spawn_writer`] creates the file (an error comes back at once, before the loop starts),
//! writes the header, the schemas and channels of all five topics, the configuration (as the
//! attachment `config.toml`; the `pendubot` metadata record holds the start time) and flushes; then a thread
//! named `pendubot-log` drains the ring every [`WriterOptions::drain_interval`] (2 ms by default)
//! on its own timer — the loop's pushes never wake it — and writes each record, encoded by
//! the encoder it shares with the live view (`crate::encode`):
//!
//! * `StateSample` → `/pendubot/state`, and every `1 / rate_hz` of sample time a
//!   `foxglove.SceneUpdate` on `/pendubot/scene` drawing both links;
//! * `ModeChange` → `/pendubot/mode`; `TimingSnapshot` → `/pendubot/timing` (its `drops` raised
//!   to the sink's shared drop counter); `LogEvent` → `/log` (`foxglove.Log`);
//! * a record that arrives after drops → first a `/log` warning "N samples dropped".
//!
//! At least every `flush_interval` it closes the current chunk, flushes and `fdatasync`s the
//! file, so a SIGKILL or power loss loses at most that much. When the sink is dropped, or on
//! [`WriterHandle::stop`] (or the handle being dropped), it writes what is still queued and
//! finishes the file (summary and footer). Any I/O error ends the thread and is returned by `join`/`stop`; the loop notices as
//! pushes failing with [`Dropped::WriterGone`](crate::Dropped::WriterGone). Each file, when
//! finished (at the stop and at each rotation), must still be at its path (same device and
//! inode): one removed, renamed or replaced meanwhile (the log directory deleted during a run)
//! is [`WriterError::Gone`], not a silent loss.

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crossbeam_channel::{Receiver, Sender, TrySendError};

use crate::encode::Throttle;
use crate::records::{Level, Record};
use crate::schema;
use crate::sink::{Envelope, RingReceiver, RingSink};

mod core;
mod naming;
pub mod retention;
mod thread;

pub(crate) use self::core::*;
pub use naming::{check_dir_writable, log_file_name, part_path, prepare_log_dir};
pub use retention::{LogName, OurFile, our_files, parse_log_name};

pub use thread::{WriterHandle, spawn_writer};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// zstd (the default).
    #[default]
    Zstd,
    /// No compression.
    None,
}

impl Compression {
    /// Every choice, in the order the documentation lists them.
    pub const ALL: [Compression; 2] = [Compression::Zstd, Compression::None];

    /// The name the configuration uses (`log.compression`): `"zstd"` or `"none"`.
    pub fn name(self) -> &'static str {
        match self {
            Compression::Zstd => "zstd",
            Compression::None => "none",
        }
    }
}

impl std::fmt::Display for Compression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Compression {
    type Err = String;

    /// `"zstd"` or `"none"`; anything else is refused with a message that quotes it.
    fn from_str(s: &str) -> Result<Compression, String> {
        Compression::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| format!("must be \"zstd\" or \"none\", got \"{s}\""))
    }
}

/// How often the writer drains the queue unless told otherwise.
pub const DEFAULT_DRAIN_INTERVAL: Duration = Duration::from_millis(2);

/// The zstd level of the chunks (3 is zstd's default; see `docs/performance.md`).
pub const ZSTD_LEVEL: u32 = 3;

/// How the `/pendubot/scene` topic draws the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneOptions {
    /// Drawn length of link 1, m.
    pub link1_m: f64,
    /// Drawn length of link 2, m.
    pub link2_m: f64,
    /// Scene updates per second of sample time (0 disables the scene).
    pub rate_hz: f64,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            link1_m: 0.2,
            link2_m: 0.2,
            rate_hz: 30.0,
        }
    }
}

/// Options of [`spawn_writer`].
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// Chunk compression.
    pub compression: Compression,
    /// Longest time between two flushes to disk (default 500 ms).
    pub flush_interval: Duration,
    /// Target uncompressed chunk size, bytes (a flush closes a chunk earlier).
    pub chunk_size: u64,
    /// The zstd level of the chunks ([`ZSTD_LEVEL`] by default).
    pub zstd_level: u32,
    /// Also close the chunk after every this many state samples of a file (replays and
    /// benches, whose wall-time flushes say nothing about sample time; `None`: only flushes and
    /// `chunk_size` close chunks, as in the daemon).
    pub chunk_states: Option<u64>,
    /// Records the queue holds (allocated once, at spawn).
    pub queue_capacity: usize,
    /// How often the writer thread wakes to drain the queue (default 2 ms; at least 100 µs).
    /// The queue must hold more than this much of the loop's output.
    pub drain_interval: Duration,
    /// Start a new file every this much sample time (`None`: one file for the whole run). Each
    /// file is complete on its own (header, configuration, summary, footer); see [`part_path`].
    /// It bounds the writer's memory: the MCAP summary's chunk index grows by one entry per
    /// chunk (two a second at the default flush interval) until the file is finished.
    pub rotate_after: Option<Duration>,
    /// Also start a new file at the first state sample after a flush that found the file at
    /// least this big, bytes (`None`: no size limit). A file ends at most one flush past it.
    pub rotate_bytes: Option<u64>,
    /// Keep the files of ours in the first file's directory (every run's, see [`retention`])
    /// within this many bytes: at the start and after each rotation the oldest complete ones
    /// are deleted, leaving room for the file being written (`rotate_bytes`, else the size of
    /// the last finished file). `None`: keep everything.
    pub keep_bytes: Option<u64>,
    /// The resolved configuration, stored in the file.
    pub config_toml: String,
    /// The scene drawing.
    pub scene: SceneOptions,
    /// The run's start: `log_time = start_time + t`.
    pub start_time: SystemTime,
    /// The `name` of `/log` lines.
    pub node_name: String,
    /// Where the writer also offers each record after writing it (the live view), if anywhere.
    pub tap: Option<Tap>,
    /// Test hook: when set, the writer thread first waits until this receiver yields a value
    /// or disconnects, before it takes anything from the queue (to simulate a stalled disk).
    pub stall_until: Option<Receiver<()>>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            flush_interval: Duration::from_millis(500),
            chunk_size: 1024 * 1024,
            zstd_level: ZSTD_LEVEL,
            chunk_states: None,
            queue_capacity: 16 * 1024,
            drain_interval: DEFAULT_DRAIN_INTERVAL,
            rotate_after: None,
            rotate_bytes: None,
            keep_bytes: None,
            config_toml: String::new(),
            scene: SceneOptions::default(),
            start_time: SystemTime::now(),
            node_name: "pendubot".to_string(),
            tap: None,
            stall_until: None,
        }
    }
}

/// A failure of the writer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriterError {
    /// The file could not be created.
    #[error("cannot create log file {path}: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The directory is missing and cannot be created.
    #[error("log directory {path} cannot be created: {source}")]
    DirCreate {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The directory is not writable.
    #[error("log directory {path} is not writable: {source}")]
    DirNotWritable {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// Writing MCAP records failed (disk full, I/O error, …).
    #[error("writing log file {path} failed: {}", error_chain(source))]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// Syncing the file to disk failed.
    #[error("syncing log file {path} failed: {source}")]
    Sync {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The file is no longer at its path: removed, renamed or replaced while it was written
    /// (the log directory deleted during a run). Checked when a file is finished, at the stop
    /// and at each rotation.
    #[error("log file {path} is gone: {why}; what was written to it is lost")]
    Gone {
        /// The file.
        path: PathBuf,
        /// What is at the path now.
        why: &'static str,
    },
    /// A message could not be encoded.
    #[error("encoding a {topic} message failed: {source}")]
    Encode {
        /// The topic.
        topic: &'static str,
        /// Why.
        source: prost::EncodeError,
    },
    /// The writer thread could not be started.
    #[error("cannot start the log writer thread: {0}")]
    Spawn(io::Error),
    /// The writer thread panicked.
    #[error("the log writer thread panicked")]
    Panicked,
}

/// `e` followed by its sources ("a: b: c"), so an I/O cause inside an MCAP error is not lost.
pub(crate) fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let next = c.to_string();
        if !s.contains(&next) {
            s.push_str(": ");
            s.push_str(&next);
        }
        cur = c.source();
    }
    s
}

/// What the writer wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WriterStats {
    /// Messages on `/pendubot/state`.
    pub state: u64,
    /// Messages on `/pendubot/mode`.
    pub mode: u64,
    /// Messages on `/pendubot/timing`.
    pub timing: u64,
    /// Messages on `/pendubot/scene`.
    pub scene: u64,
    /// Messages on `/log` (including drop warnings).
    pub log: u64,
    /// Messages on `/pendubot/event`.
    pub event: u64,
    /// Records the sinks reported as dropped before one that got through.
    pub drops_seen: u64,
    /// Flushes to disk.
    pub flushes: u64,
    /// Size of the finished files, bytes.
    pub bytes: u64,
    /// Files written (more than one when the log was rotated, `WriterOptions::rotate_after`).
    pub files: u32,
    /// Old files deleted to keep the directory within `WriterOptions::keep_bytes`.
    pub deleted: u32,
}

impl WriterStats {
    fn add(&mut self, o: &WriterStats) {
        self.state += o.state;
        self.mode += o.mode;
        self.timing += o.timing;
        self.scene += o.scene;
        self.log += o.log;
        self.event += o.event;
        self.drops_seen += o.drops_seen;
        self.flushes += o.flushes;
        self.bytes += o.bytes;
        self.files += o.files;
        self.deleted += o.deleted;
    }

    /// Messages on all topics.
    pub fn messages(&self) -> u64 {
        self.state + self.mode + self.timing + self.scene + self.log + self.event
    }
}

/// Progress of a running writer, readable from any thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WriterProgress {
    /// State samples written so far (perhaps not yet on disk).
    pub states_written: u64,
    /// State samples that were written when the last flush completed: these survive a crash.
    pub states_flushed: u64,
    /// Flushes completed.
    pub flushes: u64,
}

#[derive(Debug, Default)]
struct SharedProgress {
    /// Set by [`WriterHandle::stop`] (or its drop): drain, finish, end.
    stop: AtomicBool,
    states_written: AtomicU64,
    states_flushed: AtomicU64,
    flushes: AtomicU64,
    finished: AtomicBool,
    /// Records taken from the queue after writing failed (not in the file).
    lost: AtomicU64,
    /// Why writing stopped, once it has.
    failure: std::sync::Mutex<Option<String>>,
}

/// The writer's side of the live view: after writing a record, the writer offers it here.
///
/// `offer` never blocks: state samples are decimated to `state_rate_hz` of sample time, every
/// other record is offered as it is, and a full queue drops and counts ([`Tap::drops`]).
#[derive(Debug, Clone)]
pub struct Tap {
    tx: Sender<Record>,
    drops: Arc<AtomicU64>,
    states: Throttle,
    /// The state rate, Hz, as `f64` bits: [`Tap::rate_handle`] changes it while running.
    rate: Arc<AtomicU64>,
    rate_bits: u64,
}

impl Tap {
    /// A tap with a queue of `capacity` records passing states at `state_rate_hz` (> 0);
    /// returns the receiving end for the live view.
    pub fn new(capacity: usize, state_rate_hz: f64) -> (Self, Receiver<Record>) {
        let (tx, rx) = crossbeam_channel::bounded(capacity.max(1));
        let tap = Self {
            tx,
            drops: Arc::new(AtomicU64::new(0)),
            states: Throttle::new(state_rate_hz),
            rate: Arc::new(AtomicU64::new(state_rate_hz.to_bits())),
            rate_bits: state_rate_hz.to_bits(),
        };
        (tap, rx)
    }

    /// Records the live view's queue could not take.
    pub fn drops(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.drops)
    }

    /// The state rate, Hz, as `f64` bits: storing another rate (> 0) changes the rate from the
    /// next state offered (the daemon's live `live.state_rate_hz`).
    pub fn rate_handle(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.rate)
    }

    /// Offers `r` (see the type's docs).
    pub fn offer(&mut self, r: &Record) {
        let bits = self.rate.load(Ordering::Relaxed);
        if bits != self.rate_bits {
            self.rate_bits = bits;
            self.states = Throttle::new(f64::from_bits(bits));
        }
        // Keep the phase: the next state is due a period after this one was due.
        if let Record::State(s) = r
            && !self.states.due(s.t)
        {
            return;
        }
        match self.tx.try_send(*r) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => {
                self.drops.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// The ns since the Unix epoch of `t`, 0 before it.
pub(crate) fn unix_ns(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disk that fills up after `room` bytes.
    struct FullDisk {
        inner: std::io::Cursor<Vec<u8>>,
        room: u64,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if self.inner.position() + buf.len() as u64 > self.room {
                return Err(io::Error::from_raw_os_error(libc_enospc()));
            }
            self.inner.write(buf)
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    impl Seek for FullDisk {
        fn seek(&mut self, pos: io::SeekFrom) -> io::Result<u64> {
            self.inner.seek(pos)
        }
    }

    fn libc_enospc() -> i32 {
        28 // ENOSPC on Linux
    }

    #[test]
    fn a_full_disk_is_an_error_not_a_panic_or_silence() {
        let disk = FullDisk {
            inner: std::io::Cursor::new(Vec::new()),
            room: 64 * 1024,
        };
        let opts = WriterOptions {
            compression: Compression::None,
            ..WriterOptions::default()
        };
        let path = Path::new("full.mcap");
        let mut core = Core::new(disk, path, &opts, Arc::new(AtomicU64::new(0))).unwrap();
        let mut failed = None;
        for k in 0..10_000u64 {
            let env = Envelope {
                record: Record::State(crate::records::StateSample {
                    t: k as f64 * 5e-4,
                    ..Default::default()
                }),
                dropped_before: 0,
            };
            let r = core
                .write(&env)
                .and_then(|()| if k % 100 == 99 { core.flush() } else { Ok(()) });
            if let Err(e) = r {
                failed = Some(e);
                break;
            }
        }
        let e = failed.expect("a 64 KiB disk must fill up");
        assert!(matches!(e, WriterError::Write { .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.starts_with("writing log file full.mcap failed"),
            "{msg}"
        );
        assert!(msg.to_lowercase().contains("no space left"), "{msg}");
    }

    #[test]
    fn file_names_are_utc_start_times() {
        assert_eq!(log_file_name(UNIX_EPOCH), "pendubot-19700101T000000Z.mcap");
        // 2024-02-29T23:59:59Z (a leap day) = 1709251199.
        let t = UNIX_EPOCH + Duration::from_secs(1_709_251_199);
        assert_eq!(log_file_name(t), "pendubot-20240229T235959Z.mcap");
        let t = UNIX_EPOCH + Duration::from_secs(4_102_444_800); // 2100-01-01
        assert_eq!(log_file_name(t), "pendubot-21000101T000000Z.mcap");
    }

    #[test]
    fn an_unwritable_or_missing_dir_is_reported() {
        let missing = std::env::temp_dir().join("pendubot-log-no-such-dir/deeper");
        let e = check_dir_writable(&missing).unwrap_err();
        assert!(matches!(e, WriterError::DirNotWritable { .. }), "{e}");
        assert!(e.to_string().contains("pendubot-log-no-such-dir"));
        check_dir_writable(std::env::temp_dir()).unwrap();
    }

    /// A fresh directory for one test (removed by the test or left in the temporary one).
    fn fresh_dir(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("pendubot-log-unit-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn push_states(sink: &mut RingSink, from: u64, to: u64) {
        for k in from..to {
            let r = Record::State(crate::records::StateSample {
                t: k as f64 * 5e-4,
                ..Default::default()
            });
            sink.push_blocking(&r).unwrap();
        }
    }

    #[test]
    fn a_log_whose_directory_was_removed_is_gone_at_the_stop() {
        // Issue 23, row 17: `rm -rf` of the log directory during a run ended in "log
        // finished" for a file that no longer existed.
        let dir = fresh_dir("gone-at-stop");
        let path = dir.join("run.mcap");
        let (handle, mut sink) = spawn_writer(&path, WriterOptions::default()).unwrap();
        push_states(&mut sink, 0, 100);
        std::fs::remove_dir_all(&dir).unwrap();
        drop(sink);
        let e = handle.join().unwrap_err();
        assert!(matches!(e, WriterError::Gone { .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.starts_with(&format!("log file {} is gone: no file", path.display())),
            "{msg}"
        );
    }

    #[test]
    fn a_log_replaced_at_its_path_is_gone_and_the_new_file_untouched() {
        let dir = fresh_dir("replaced");
        let path = dir.join("run.mcap");
        let (handle, mut sink) = spawn_writer(&path, WriterOptions::default()).unwrap();
        push_states(&mut sink, 0, 100);
        std::fs::rename(&path, dir.join("moved.mcap")).unwrap();
        std::fs::write(&path, b"someone else's").unwrap();
        drop(sink);
        let e = handle.join().unwrap_err();
        assert!(
            e.to_string().contains("another file is at that path"),
            "{e}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), b"someone else's");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_log_removed_before_a_rotation_stops_logging_naming_it() {
        let dir = fresh_dir("gone-at-rotation");
        let path = dir.join("run.mcap");
        let opts = WriterOptions {
            rotate_after: Some(Duration::from_secs(1)),
            ..WriterOptions::default()
        };
        let (handle, mut sink) = spawn_writer(&path, opts).unwrap();
        push_states(&mut sink, 0, 1_000);
        std::fs::remove_file(&path).unwrap();
        // Past 1 s of sample time: the first part is finished, the second started.
        push_states(&mut sink, 1_000, 2_400);
        let deadline = Instant::now() + Duration::from_secs(30);
        let failure = loop {
            if let Some(f) = handle.failure() {
                break f;
            }
            assert!(Instant::now() < deadline, "no failure reported");
            std::thread::sleep(Duration::from_millis(10));
        };
        assert!(
            failure.contains(&format!("log file {} is gone", path.display())),
            "{failure}"
        );
        drop(sink);
        assert!(matches!(handle.join(), Err(WriterError::Gone { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

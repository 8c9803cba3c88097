//! The writer thread: records from the queue → MCAP file.
//!
//! [`spawn_writer`] creates the file (an error comes back at once, before the loop starts),
//! writes the header, the schemas and channels of all five topics, the configuration (as the
//! attachment `config.toml`; the `pendubot` metadata record holds the start time) and flushes; then a thread
//! named `pendubot-log` drains the ring every [`WriterOptions::drain_interval`] (2 ms by default)
//! on its own timer — the loop's pushes never wake it — and writes each record:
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
//! pushes failing with [`Dropped::WriterGone`](crate::Dropped::WriterGone).

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crossbeam_channel::{Receiver, Sender, TrySendError};
use prost::Message;

use crate::proto::{ModeChangePb, StatePb, TimingPb};
use crate::records::{Level, Record};
use crate::schema::{self, TOPICS};
use crate::sink::{Envelope, RingReceiver, RingSink};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// zstd (the default).
    #[default]
    Zstd,
    /// No compression.
    None,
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
            queue_capacity: 16 * 1024,
            drain_interval: DEFAULT_DRAIN_INTERVAL,
            rotate_after: None,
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
    /// Records the sinks reported as dropped before one that got through.
    pub drops_seen: u64,
    /// Flushes to disk.
    pub flushes: u64,
    /// Size of the finished files, bytes.
    pub bytes: u64,
    /// Files written (more than one when the log was rotated, `WriterOptions::rotate_after`).
    pub files: u32,
}

impl WriterStats {
    fn add(&mut self, o: &WriterStats) {
        self.state += o.state;
        self.mode += o.mode;
        self.timing += o.timing;
        self.scene += o.scene;
        self.log += o.log;
        self.drops_seen += o.drops_seen;
        self.flushes += o.flushes;
        self.bytes += o.bytes;
        self.files += o.files;
    }

    /// Messages on all topics.
    pub fn messages(&self) -> u64 {
        self.state + self.mode + self.timing + self.scene + self.log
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
    state_period: f64,
    next_state_t: f64,
}

impl Tap {
    /// A tap with a queue of `capacity` records passing states at `state_rate_hz` (> 0);
    /// returns the receiving end for the live view.
    pub fn new(capacity: usize, state_rate_hz: f64) -> (Self, Receiver<Record>) {
        let (tx, rx) = crossbeam_channel::bounded(capacity.max(1));
        let tap = Self {
            tx,
            drops: Arc::new(AtomicU64::new(0)),
            state_period: if state_rate_hz > 0.0 {
                1.0 / state_rate_hz
            } else {
                f64::INFINITY
            },
            next_state_t: f64::NEG_INFINITY,
        };
        (tap, rx)
    }

    /// Records the live view's queue could not take.
    pub fn drops(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.drops)
    }

    /// Offers `r` (see the type's docs).
    pub fn offer(&mut self, r: &Record) {
        if let Record::State(s) = r {
            if s.t < self.next_state_t {
                return;
            }
            // Keep the phase: the next one is due a period after this one was due.
            self.next_state_t =
                if self.next_state_t.is_finite() && s.t - self.next_state_t < self.state_period {
                    self.next_state_t + self.state_period
                } else {
                    s.t + self.state_period
                };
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

/// The MCAP writing, independent of threads and files (tests drive it over a buffer).
pub(crate) struct Core<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    path: PathBuf,
    channels: [u16; 5],
    seq: [u32; 5],
    start_ns: u64,
    buf: Vec<u8>,
    state_pb: StatePb,
    scene: SceneOptions,
    next_scene_t: f64,
    node_name: String,
    drops_shared: Arc<AtomicU64>,
    stats: WriterStats,
}

const STATE: usize = 0;
const MODE: usize = 1;
const TIMING: usize = 2;
const SCENE: usize = 3;
const LOG: usize = 4;

impl<W: Write + Seek> Core<W> {
    #[cfg(test)]
    pub(crate) fn new(
        w: W,
        path: &Path,
        opts: &WriterOptions,
        drops_shared: Arc<AtomicU64>,
    ) -> Result<Self, WriterError> {
        Self::new_part(w, path, opts, drops_shared, 1)
    }

    /// The head of the `part`-th file of a log (the metadata record says which part).
    pub(crate) fn new_part(
        w: W,
        path: &Path,
        opts: &WriterOptions,
        drops_shared: Arc<AtomicU64>,
        part: u32,
    ) -> Result<Self, WriterError> {
        let werr = |source| WriterError::Write {
            path: path.to_path_buf(),
            source,
        };
        let compression = match opts.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::None => None,
        };
        let mut mcap = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(opts.chunk_size.max(1024)))
            .compression_threads(0)
            .compression_level(ZSTD_LEVEL)
            .library(concat!("pendubot-log ", env!("CARGO_PKG_VERSION")))
            .create(w)
            .map_err(werr)?;
        let mut channels = [0u16; 5];
        for (slot, topic) in channels.iter_mut().zip(TOPICS) {
            let (schema_encoding, schema, message_encoding) = schema::channel_schema(topic);
            let sid = mcap
                .add_schema(schema::schema_name(topic), schema_encoding, &schema)
                .map_err(werr)?;
            *slot = mcap
                .add_channel(sid, topic, message_encoding, &Default::default())
                .map_err(werr)?;
        }
        let start_ns = unix_ns(opts.start_time);
        mcap.attach(&mcap::Attachment {
            log_time: start_ns,
            create_time: start_ns,
            name: schema::CONFIG_ATTACHMENT.to_string(),
            media_type: "application/toml".to_string(),
            data: std::borrow::Cow::Borrowed(opts.config_toml.as_bytes()),
        })
        .map_err(werr)?;
        let mut meta = std::collections::BTreeMap::new();
        meta.insert("start_unix_ns".to_string(), start_ns.to_string());
        meta.insert("part".to_string(), part.to_string());
        meta.insert(
            "writer".to_string(),
            concat!("pendubot-log ", env!("CARGO_PKG_VERSION")).to_string(),
        );
        mcap.write_metadata(&mcap::records::Metadata {
            name: schema::RUN_METADATA.to_string(),
            metadata: meta,
        })
        .map_err(werr)?;
        mcap.flush().map_err(werr)?;
        Ok(Self {
            mcap,
            path: path.to_path_buf(),
            channels,
            seq: [0; 5],
            start_ns,
            buf: Vec::with_capacity(4096),
            state_pb: StatePb::default(),
            scene: opts.scene,
            next_scene_t: f64::NEG_INFINITY,
            node_name: opts.node_name.clone(),
            drops_shared,
            stats: WriterStats::default(),
        })
    }

    fn log_time(&self, t: f64) -> u64 {
        // NaN and negative times are clamped to the start.
        let ns = (t.max(0.0) * 1e9).round();
        self.start_ns.saturating_add(if ns >= u64::MAX as f64 {
            u64::MAX
        } else {
            ns as u64
        })
    }

    fn emit(&mut self, idx: usize, log_time: u64) -> Result<(), WriterError> {
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[idx],
            // State messages carry no sequence number (0, "not used" in MCAP): `t` orders
            // and dates them, and a counter that changes in every message costs ~3 bytes each.
            sequence: if idx == STATE { 0 } else { self.seq[idx] },
            log_time,
            publish_time: log_time,
        };
        self.seq[idx] = self.seq[idx].wrapping_add(1);
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| WriterError::Write {
                path: self.path.clone(),
                source,
            })?;
        match idx {
            STATE => self.stats.state += 1,
            MODE => self.stats.mode += 1,
            TIMING => self.stats.timing += 1,
            SCENE => self.stats.scene += 1,
            _ => self.stats.log += 1,
        }
        Ok(())
    }

    fn encode(&mut self, idx: usize, value: &impl Message) -> Result<(), WriterError> {
        self.buf.clear();
        value
            .encode(&mut self.buf)
            .map_err(|source| WriterError::Encode {
                topic: TOPICS[idx],
                source,
            })
    }

    fn log_line(&mut self, log_time: u64, level: Level, message: &str) -> Result<(), WriterError> {
        let v = schema::log_message(log_time, level.foxglove(), message, &self.node_name);
        self.encode(LOG, &v)?;
        self.emit(LOG, log_time)
    }

    pub(crate) fn write(&mut self, env: &Envelope) -> Result<(), WriterError> {
        let t = env.record.t();
        let log_time = self.log_time(t);
        if env.dropped_before > 0 {
            self.stats.drops_seen += env.dropped_before;
            let msg = format!("{} samples dropped", env.dropped_before);
            self.log_line(log_time, Level::Warn, &msg)?;
        }
        match &env.record {
            Record::State(s) => {
                let mut pb = std::mem::take(&mut self.state_pb);
                pb.fill(s);
                let r = self.encode(STATE, &pb);
                self.state_pb = pb;
                r?;
                self.emit(STATE, log_time)?;
                if self.scene.rate_hz > 0.0 && t >= self.next_scene_t {
                    self.next_scene_t = t + 1.0 / self.scene.rate_hz;
                    let v = schema::scene_update(
                        log_time,
                        self.scene.link1_m,
                        self.scene.link2_m,
                        s.x_hat[0],
                        s.x_hat[2],
                    );
                    self.encode(SCENE, &v)?;
                    self.emit(SCENE, log_time)?;
                }
            }
            Record::Mode(m) => {
                self.encode(MODE, &ModeChangePb::from_record(m))?;
                self.emit(MODE, log_time)?;
            }
            Record::Timing(ts) => {
                let mut ts = *ts;
                ts.drops = ts.drops.max(self.drops_shared.load(Ordering::Relaxed));
                self.encode(TIMING, &TimingPb::from_record(&ts))?;
                self.emit(TIMING, log_time)?;
            }
            Record::Log(l) => {
                let msg = if l.value.is_nan() {
                    l.message.to_string()
                } else {
                    format!("{} {}", l.message, l.value)
                };
                self.log_line(log_time, l.level, &msg)?;
            }
        }
        Ok(())
    }

    /// Closes the current chunk and flushes the underlying writer.
    pub(crate) fn flush(&mut self) -> Result<(), WriterError> {
        self.mcap.flush().map_err(|source| WriterError::Write {
            path: self.path.clone(),
            source,
        })?;
        self.stats.flushes += 1;
        Ok(())
    }

    pub(crate) fn stats(&self) -> WriterStats {
        self.stats
    }

    /// Writes the summary and footer and returns the underlying writer.
    pub(crate) fn finish(mut self) -> Result<(W, WriterStats), WriterError> {
        self.mcap.finish().map_err(|source| WriterError::Write {
            path: self.path.clone(),
            source,
        })?;
        Ok((self.mcap.into_inner(), self.stats))
    }
}

/// The running writer thread. Dropping the handle without [`join`](Self::join) is a
/// [`stop`](Self::stop) that does not wait.
#[derive(Debug)]
pub struct WriterHandle {
    thread: Option<JoinHandle<Result<WriterStats, WriterError>>>,
    progress: Arc<SharedProgress>,
    path: PathBuf,
}

impl Drop for WriterHandle {
    fn drop(&mut self) {
        if let Some(t) = self.thread.take() {
            self.progress.stop.store(true, Ordering::Release);
            t.thread().unpark();
        }
    }
}

impl WriterHandle {
    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What has been written and flushed so far.
    pub fn progress(&self) -> WriterProgress {
        WriterProgress {
            states_written: self.progress.states_written.load(Ordering::Acquire),
            states_flushed: self.progress.states_flushed.load(Ordering::Acquire),
            flushes: self.progress.flushes.load(Ordering::Acquire),
        }
    }

    /// Whether the thread has ended (finished the file, or failed).
    pub fn is_finished(&self) -> bool {
        self.progress.finished.load(Ordering::Acquire)
    }

    /// Why logging stopped (disk full, I/O error), once it has. The thread then goes on taking
    /// records from the queue, so the loop never sees it back up, and still feeds the live view;
    /// the file keeps what was flushed before (and, where the disk allowed it, a `/log` fault
    /// line "logging stopped: …").
    pub fn failure(&self) -> Option<String> {
        self.progress
            .failure
            .lock()
            .map(|f| f.clone())
            .unwrap_or_else(|p| p.into_inner().clone())
    }

    /// Records taken from the queue after logging stopped (not in the file).
    pub fn lost_after_failure(&self) -> u64 {
        self.progress.lost.load(Ordering::Relaxed)
    }

    /// Waits until every sink has been dropped and the file is finished.
    pub fn join(mut self) -> Result<WriterStats, WriterError> {
        match self.thread.take() {
            Some(t) => t.join().unwrap_or(Err(WriterError::Panicked)),
            None => Err(WriterError::Panicked),
        }
    }

    /// Writes what is queued, finishes the file and returns, even while sinks still exist
    /// (their later pushes fail with `WriterGone`).
    pub fn stop(self) -> Result<WriterStats, WriterError> {
        self.progress.stop.store(true, Ordering::Release);
        if let Some(t) = &self.thread {
            t.thread().unpark();
        }
        self.join()
    }
}

/// `pendubot-YYYYMMDDTHHMMSSZ.mcap` for the UTC time `t`.
pub fn log_file_name(t: SystemTime) -> String {
    let secs = t
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (y, mo, d) = civil_from_days((secs / 86_400) as i64);
    let s = secs % 86_400;
    format!(
        "pendubot-{y:04}{mo:02}{d:02}T{:02}{:02}{:02}Z.mcap",
        s / 3600,
        (s / 60) % 60,
        s % 60
    )
}

/// Year, month, day of the proleptic Gregorian calendar for days since 1970-01-01
/// (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// Creates `dir` if it is missing (with its parents; the new folders get mode 0750), then
/// checks that a file can be created, written and synced in it.
pub fn prepare_log_dir(dir: impl AsRef<Path>) -> Result<(), WriterError> {
    use std::os::unix::fs::DirBuilderExt;
    let dir = dir.as_ref();
    if !dir.is_dir() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o750)
            .create(dir)
            .map_err(|source| WriterError::DirCreate {
                path: dir.to_path_buf(),
                source,
            })?;
    }
    check_dir_writable(dir)
}

/// Checks that `dir` exists and a file can be created, written and synced in it.
pub fn check_dir_writable(dir: impl AsRef<Path>) -> Result<(), WriterError> {
    let dir = dir.as_ref();
    let err = |source| WriterError::DirNotWritable {
        path: dir.to_path_buf(),
        source,
    };
    let probe = dir.join(format!(
        ".pendubot-write-test-{}-{}",
        std::process::id(),
        unix_ns(SystemTime::now())
    ));
    let mut f = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(err)?;
    let r = f.write_all(b"ok").and_then(|()| f.sync_all());
    drop(f);
    let removed = std::fs::remove_file(&probe);
    r.map_err(err)?;
    removed.map_err(err)
}

/// The name of part `part` (1, 2, …) of a log whose first file is `first`: the first part is
/// `first` itself, later ones `STEM.partNNN.mcap` beside it (so `ls` lists them in order).
pub fn part_path(first: &Path, part: u32) -> PathBuf {
    if part <= 1 {
        return first.to_path_buf();
    }
    let stem = first
        .file_name()
        .map(|n| n.to_string_lossy().trim_end_matches(".mcap").to_string())
        .unwrap_or_default();
    first.with_file_name(format!("{stem}.part{part:03}.mcap"))
}

/// One open file of the log: the MCAP writing, a handle for syncing it, and its name.
struct Part {
    core: Core<BufWriter<File>>,
    sync_file: File,
    path: PathBuf,
}

impl Part {
    /// Creates `path` (never overwriting a file) and writes the head of the log's `part`-th file.
    fn create(
        path: &Path,
        part: u32,
        opts: &WriterOptions,
        drops: &Arc<AtomicU64>,
    ) -> Result<Part, WriterError> {
        let create = |source| WriterError::Create {
            path: path.to_path_buf(),
            source,
        };
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(create)?;
        let sync_file = file.try_clone().map_err(create)?;
        let core = Core::new_part(BufWriter::new(file), path, opts, Arc::clone(drops), part)?;
        Ok(Part {
            core,
            sync_file,
            path: path.to_path_buf(),
        })
    }

    fn sync_err(&self, source: io::Error) -> WriterError {
        WriterError::Sync {
            path: self.path.clone(),
            source,
        }
    }

    /// Closes the chunk, flushes and `fdatasync`s.
    fn flush(&mut self) -> Result<(), WriterError> {
        self.core.flush()?;
        self.sync_file.sync_data().map_err(|e| self.sync_err(e))
    }

    /// Writes the summary and footer, syncs, and returns this file's figures.
    fn finish(self) -> Result<WriterStats, WriterError> {
        let Part {
            core,
            sync_file,
            path,
        } = self;
        let sync = |source| WriterError::Sync {
            path: path.clone(),
            source,
        };
        let (mut w, mut stats) = core.finish()?;
        w.flush().map_err(sync)?;
        sync_file.sync_all().map_err(sync)?;
        stats.bytes = sync_file.metadata().map(|m| m.len()).unwrap_or(0);
        stats.files = 1;
        Ok(stats)
    }
}

/// Creates `path` (never overwriting an existing file), writes the file's head and starts the
/// writer thread. Returns its handle and the sink for the loop.
pub fn spawn_writer(
    path: impl AsRef<Path>,
    mut opts: WriterOptions,
) -> Result<(WriterHandle, RingSink), WriterError> {
    let path = path.as_ref().to_path_buf();
    let drops = Arc::new(AtomicU64::new(0));
    let first = Part::create(&path, 1, &opts, &drops)?;
    // The ring is allocated here, once; the loop's pushes only move records into it.
    let (sink, rx) = RingSink::with_counter(opts.queue_capacity, Arc::clone(&drops));
    let progress = Arc::new(SharedProgress::default());
    let stall = opts.stall_until.take();
    let tap = opts.tap.take();
    let thread = {
        let progress = Arc::clone(&progress);
        let timing = Timing {
            flush: opts.flush_interval.max(Duration::from_millis(1)),
            drain: opts.drain_interval.max(Duration::from_micros(100)),
        };
        let files = Files {
            first: path.clone(),
            rotate_s: opts
                .rotate_after
                .map(|d| d.as_secs_f64())
                .filter(|s| *s > 0.0),
            opts,
            drops,
        };
        std::thread::Builder::new()
            .name("pendubot-log".to_string())
            .spawn(move || {
                let r = writer_loop(first, files, rx, stall, tap, timing, &progress);
                progress.finished.store(true, Ordering::Release);
                r
            })
            .map_err(WriterError::Spawn)?
    };
    Ok((
        WriterHandle {
            thread: Some(thread),
            progress,
            path,
        },
        sink,
    ))
}

/// The writer thread's two periods.
#[derive(Debug, Clone, Copy)]
struct Timing {
    /// Longest time between two flushes to disk.
    flush: Duration,
    /// Time between two drains of the queue.
    drain: Duration,
}

/// What the writer thread needs to start the next part.
struct Files {
    first: PathBuf,
    rotate_s: Option<f64>,
    opts: WriterOptions,
    drops: Arc<AtomicU64>,
}

/// The writer thread's state.
struct State<'a> {
    part: Option<Part>,
    part_no: u32,
    /// Sample time at which the next part starts (rotation), s.
    next_part_t: f64,
    /// Figures of the parts already finished.
    done: WriterStats,
    failed: Option<WriterError>,
    last_t: f64,
    tap: Option<Tap>,
    progress: &'a SharedProgress,
    files: Files,
}

impl State<'_> {
    fn total(&self) -> WriterStats {
        let mut t = self.done;
        if let Some(p) = &self.part {
            t.add(&p.core.stats());
        }
        t
    }

    /// Finishes the current part and starts the next one, before the state sample at `t`.
    fn rotate(&mut self, t: f64, every: f64) -> Result<(), WriterError> {
        self.next_part_t = ((t / every).floor() + 1.0) * every;
        if let Some(p) = self.part.take() {
            let stats = p.finish()?;
            self.done.add(&stats);
        }
        self.part_no += 1;
        let path = part_path(&self.files.first, self.part_no);
        self.part = Some(Part::create(
            &path,
            self.part_no,
            &self.files.opts,
            &self.files.drops,
        )?);
        Ok(())
    }

    /// Writes one record (rotating first if it is due), or after a failure counts it as lost;
    /// then feeds the live view.
    fn take(&mut self, env: &Envelope) {
        if self.failed.is_none() {
            let t = env.record.t();
            self.last_t = t;
            if let (Some(every), Record::State(_)) = (self.files.rotate_s, &env.record)
                && t >= self.next_part_t
                && let Err(e) = self.rotate(t, every)
            {
                self.failed = Some(e);
            }
        }
        match (&self.failed, self.part.as_mut()) {
            (None, Some(p)) => match p.core.write(env) {
                Ok(()) => {
                    let n = self.done.state + p.core.stats().state;
                    self.progress.states_written.store(n, Ordering::Release);
                }
                Err(e) => self.failed = Some(e),
            },
            _ => {
                self.progress.lost.fetch_add(1, Ordering::Relaxed);
            }
        }
        if let Some(tap) = self.tap.as_mut() {
            tap.offer(&env.record);
        }
    }

    fn flush(&mut self) -> Result<(), WriterError> {
        if let Some(p) = self.part.as_mut() {
            p.flush()?;
        }
        let s = self.total();
        self.progress
            .states_flushed
            .store(s.state, Ordering::Release);
        self.progress.flushes.store(s.flushes, Ordering::Release);
        Ok(())
    }
}

fn writer_loop(
    first: Part,
    files: Files,
    mut rx: RingReceiver,
    stall: Option<Receiver<()>>,
    tap: Option<Tap>,
    timing: Timing,
    progress: &SharedProgress,
) -> Result<WriterStats, WriterError> {
    if let Some(gate) = stall {
        let _ = gate.recv();
    }
    let mut st = State {
        part: Some(first),
        part_no: 1,
        next_part_t: files.rotate_s.unwrap_or(f64::INFINITY),
        done: WriterStats::default(),
        failed: None,
        last_t: 0.0,
        tap,
        progress,
        files,
    };
    let mut announced = false;
    let mut next_flush = Instant::now() + timing.flush;
    let mut dirty = false;
    loop {
        // Read the end conditions before draining: whatever was pushed before them is then
        // in the ring and gets written by this drain.
        let stop = progress.stop.load(Ordering::Acquire) || rx.is_abandoned();
        while let Some(env) = rx.try_recv() {
            st.take(&env);
            dirty = true;
        }
        if st.failed.is_none() && Instant::now() >= next_flush {
            if dirty && let Err(e) = st.flush() {
                st.failed = Some(e);
            }
            dirty = false;
            next_flush = Instant::now() + timing.flush;
        }
        if !announced && let Some(e) = &st.failed {
            announced = true;
            let msg = format!("logging stopped: {e}");
            if let Ok(mut f) = progress.failure.lock() {
                *f = Some(msg.clone());
            }
            // Where the disk still takes a few bytes, the file says so itself.
            if let Some(p) = st.part.as_mut() {
                let lt = p.core.log_time(st.last_t);
                let _ = p
                    .core
                    .log_line(lt, Level::Error, &msg)
                    .and_then(|()| p.flush());
            }
        }
        if stop {
            break;
        }
        // The writer's own timer: the loop never wakes it (a stop request may, by unpark).
        std::thread::park_timeout(timing.drain);
    }
    drop(rx);
    if let Some(e) = st.failed {
        // What was flushed stays readable (tolerantly); a full disk rarely takes a summary.
        if let Some(p) = st.part {
            let _ = p.core.finish();
        }
        return Err(e);
    }
    let mut stats = st.done;
    if let Some(p) = st.part {
        stats.add(&p.finish()?);
    }
    progress
        .states_written
        .store(stats.state, Ordering::Release);
    progress
        .states_flushed
        .store(stats.state, Ordering::Release);
    Ok(stats)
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
}

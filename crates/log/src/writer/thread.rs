//! The writer thread: spawning it, its timer-driven drain of the ring, flushing, rotation into
//! parts (by sample time and by size), retention of the directory, and its handle.

use super::*;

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

/// One open file of the log: the MCAP writing, a handle for syncing it, and its name.
pub(crate) struct Part {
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

    /// Whether `path` still names the open file (same device and inode).
    fn check_still_named(&self) -> Result<(), WriterError> {
        use std::os::unix::fs::MetadataExt;
        let gone = |why| WriterError::Gone {
            path: self.path.clone(),
            why,
        };
        let open = self.sync_file.metadata().map_err(|e| self.sync_err(e))?;
        match std::fs::symlink_metadata(&self.path) {
            Ok(named) if (named.dev(), named.ino()) == (open.dev(), open.ino()) => Ok(()),
            Ok(_) => Err(gone("another file is at that path")),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Err(gone(
                "no file is at that path (removed, or its directory removed)",
            )),
            Err(e) if e.kind() == io::ErrorKind::NotADirectory => {
                Err(gone("its directory was replaced by a file"))
            }
            // Not known to be gone (e.g. the directory made unreadable): the file is kept.
            Err(_) => Ok(()),
        }
    }

    /// Writes the summary and footer, syncs, checks the file is still at its path, and returns
    /// this file's figures.
    fn finish(self) -> Result<WriterStats, WriterError> {
        self.check_still_named()?;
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
            rotate_bytes: opts.rotate_bytes.filter(|b| *b > 0),
            keep_bytes: opts.keep_bytes,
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
pub(crate) struct Timing {
    /// Longest time between two flushes to disk.
    flush: Duration,
    /// Time between two drains of the queue.
    drain: Duration,
}

/// What the writer thread needs to start the next part.
pub(crate) struct Files {
    first: PathBuf,
    rotate_s: Option<f64>,
    rotate_bytes: Option<u64>,
    keep_bytes: Option<u64>,
    opts: WriterOptions,
    drops: Arc<AtomicU64>,
}

/// The writer thread's state.
pub(crate) struct State<'a> {
    part: Option<Part>,
    part_no: u32,
    /// Sample time at which the next part starts (rotation), s.
    next_part_t: f64,
    /// A flush found the part at `rotate_bytes`: the next state sample starts a new one.
    size_due: bool,
    /// Size of the last part finished, bytes (the room retention leaves without `rotate_bytes`).
    last_part_bytes: u64,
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

    /// Whether a new part is due before the state sample at `t`.
    fn rotation_due(&self, t: f64) -> bool {
        self.size_due || (self.files.rotate_s.is_some() && t >= self.next_part_t)
    }

    /// Finishes the current part and starts the next one, before the state sample at `t`;
    /// then holds the directory to `keep_bytes`.
    fn rotate(&mut self, t: f64) -> Result<(), WriterError> {
        if let Some(every) = self.files.rotate_s
            && t >= self.next_part_t
        {
            self.next_part_t = ((t / every).floor() + 1.0) * every;
        }
        self.size_due = false;
        if let Some(p) = self.part.take() {
            let stats = p.finish()?;
            self.last_part_bytes = stats.bytes;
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
        self.retain(t)
    }

    /// Deletes the oldest complete files of ours beyond `keep_bytes` (see [`retention`]), each
    /// deletion noted on `/log` in the current file; a file that cannot be deleted is a
    /// warning there, not a logging failure.
    fn retain(&mut self, t: f64) -> Result<(), WriterError> {
        let (Some(keep), Some(part)) = (self.files.keep_bytes, self.part.as_mut()) else {
            return Ok(());
        };
        let dir = match self.files.first.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let reserve = self.files.rotate_bytes.unwrap_or(self.last_part_bytes);
        let lt = part.core.log_time(t);
        let retention::Pruned { deleted, failed } =
            match retention::prune(&dir, keep, reserve, &part.path) {
                Ok(r) => r,
                Err(e) => {
                    let msg = format!("cannot list the log directory {}: {e}", dir.display());
                    return part.core.log_line(lt, Level::Warn, &msg);
                }
            };
        for (path, bytes) in &deleted {
            let msg = format!(
                "deleted the old log {} ({bytes} bytes) to keep the log directory within {keep} bytes",
                path.display()
            );
            part.core.log_line(lt, Level::Info, &msg)?;
        }
        for (path, e) in &failed {
            let msg = format!("cannot delete the old log {}: {e}", path.display());
            part.core.log_line(lt, Level::Warn, &msg)?;
        }
        self.done.deleted += deleted.len() as u32;
        Ok(())
    }

    /// Writes one record (rotating first if it is due), or after a failure counts it as lost;
    /// then feeds the live view.
    fn take(&mut self, env: &Envelope) {
        if self.failed.is_none() {
            let t = env.record.t();
            self.last_t = t;
            if matches!(env.record, Record::State(_))
                && self.rotation_due(t)
                && let Err(e) = self.rotate(t)
            {
                self.failed = Some(e);
            }
        }
        match (&self.failed, self.part.as_mut()) {
            (None, Some(p)) => match p.core.write(env) {
                Ok(()) => {
                    let in_file = p.core.stats().state;
                    let n = self.done.state + in_file;
                    self.progress.states_written.store(n, Ordering::Release);
                    if let (Some(every), Record::State(_)) =
                        (self.files.opts.chunk_states, &env.record)
                        && every > 0
                        && in_file % every == 0
                        && let Err(e) = p.core.flush()
                    {
                        self.failed = Some(e);
                    }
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
            if let Some(limit) = self.files.rotate_bytes {
                let len = p.sync_file.metadata().map_err(|e| p.sync_err(e))?.len();
                self.size_due |= len >= limit;
            }
        }
        let s = self.total();
        self.progress
            .states_flushed
            .store(s.state, Ordering::Release);
        self.progress.flushes.store(s.flushes, Ordering::Release);
        Ok(())
    }
}

pub(crate) fn writer_loop(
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
        size_due: false,
        last_part_bytes: 0,
        done: WriterStats::default(),
        failed: None,
        last_t: 0.0,
        tap,
        progress,
        files,
    };
    // The directory held to keep_bytes from the start, counting the previous runs' files.
    if let Err(e) = st.retain(0.0) {
        st.failed = Some(e);
    }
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

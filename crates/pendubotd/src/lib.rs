//! `pendubotd`: the pendubot's real-time daemon. Glue only — the control path is
//! `pendubot_runner::ControlLoop`, the timing is `pendubot_rt::Runner`, the logging is
//! `pendubot_log`; this crate wires them and owns the life cycle:
//!
//! 1. load and validate the configuration (an error names file, key and line: exit 2, nothing
//!    starts); create `log.dir` if missing and check it is writable (else exit 3);
//! 2. build the controller (hybrid, or the identification excitation with `--mode excite`) and
//!    open the board named by `board.kind` through the opener it shares with `pendubot board`
//!    (`pendubot_runner::boards`; sim: `SimBoard`, its true plant stepped once per period of the
//!    daemon's own real-time loop; quanser-hil, comedi: the `pendubot-quanser` and
//!    `pendubot-comedi` backends);
//! 3. start the loop thread `pendubot-rt`, which applies the real-time settings itself
//!    (`apply_rt_settings`: with `rt.require_realtime = false` refusals are warnings, with
//!    `true` the first refusal is the error and the daemon exits 3 before any log file exists);
//! 4. move the main thread off the loop's core (the writer and live-view threads started after
//!    it inherit that), start the MCAP writer (file named by the start time in `log.dir`, a new
//!    file every `log.rotate_minutes`, the resolved configuration stored in each) and hand its
//!    sink, a wait-free ring, to the loop, which then runs ([`rtloop`]);
//! 5. supervise from the main thread: systemd notify ([`notify`]), STATUS about once a second
//!    from the loop's atomics, WATCHDOG=1 only while the heartbeat advances;
//! 6. on SIGTERM, SIGINT, SIGHUP or SIGQUIT ([`signals`]) the loop writes zero torque and
//!    disables the amplifier within one period and stops; the daemon then sends STOPPING=1, lets
//!    the writer drain the queue and finish the file, and exits 0. A fault (board error,
//!    non-finite estimate, safety monitor trip, too many consecutive overruns, a stall longer
//!    than `rt.max_gap_ms`, a panic in the loop) zeroes the output first, is logged with its
//!    cause, and exits 1.
//!
//! Before the board is opened the daemon takes exclusive locks ([`instance`]): one on the log
//! directory and, for a hardware board, one named after the board, so a second daemon on the
//! same rig or directory refuses to start (exit 3) naming the holder's pid.
//!
//! Exit codes: 0 clean stop, 1 fault while running, 2 usage or configuration error, 3 could not
//! start (log directory, lock, board, real-time setup, log file), 4 the log stopped early (disk
//! full; `log.on_failure` decides whether the loop went on or stopped safely).
//!
//! The Foxglove live view (`[live]`) is started before the writer and fed from the writer's
//! side of the hand-off (`WriterOptions::tap`), never from the loop.
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod instance;
pub mod notify;
pub mod rtloop;
pub mod signals;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, anyhow};
use clap::{Parser, ValueEnum};
use pendubot_config::{
    BoardKind, Config, ConfigError, OnLogFailure, Override, ScheduleRequirement,
};
use pendubot_control::excitation::{Excitation, ExcitationError};
use pendubot_control::safety::SafetyMonitor;
use pendubot_control::{Hybrid, Law};
use pendubot_daq::Board;
use pendubot_log::live::{LiveOptions, LiveServer};
use pendubot_log::{Level, RingSink, WriterOptions, spawn_writer};
use pendubot_model::Equilibrium;
use pendubot_planner::handoff::LoopSide;
use pendubot_rt::{MonotonicClock, RtSettings, Runner, RunnerConfig, Stats, apply_rt_settings};
use pendubot_runner::ControlLoop;
use pendubot_runner::boards::{self, OpenedBoard, WithBoard};

use crate::notify::Notifier;
use crate::rtloop::{LoopCore, RunResult, Shared, Stop};

/// Exit code of a clean stop.
pub const EXIT_OK: i32 = 0;
/// Exit code of a fault while running.
pub const EXIT_FAULT: i32 = 1;
/// Exit code of a usage or configuration error.
pub const EXIT_CONFIG: i32 = 2;
/// Exit code of a start-up failure (log directory, lock, board, real-time setup, log file).
pub const EXIT_START: i32 = 3;
/// Exit code of a run whose log stopped early (disk full, I/O error): the loop went on
/// (`log.on_failure = "continue"`) or stopped safely (`"stop"`); the file keeps what was flushed.
pub const EXIT_LOG_FAILED: i32 = 4;

/// The longest `--duration` or `--bench-latency`, s (about 116 days; omit `--duration` to run
/// until a signal).
pub const MAX_DURATION_S: f64 = 1e7;

/// The block size from which glibc's malloc always maps memory of its own (`M_MMAP_THRESHOLD`,
/// glibc's initial default), returned to the system when freed.
pub const MMAP_THRESHOLD_BYTES: i32 = 128 * 1024;

/// Fixes glibc malloc's mmap threshold at [`MMAP_THRESHOLD_BYTES`] (which also fixes its trim
/// threshold), instead of glibc's default of raising both each time a mapped block is freed.
///
/// Why: under `mlockall(MCL_FUTURE)` every page the heap ever touches stays resident. With the
/// moving threshold, the large buffers of the start-up (configuration, schedules) and of each
/// log file (zstd context, chunk buffers, the MCAP index) are reused from the heap once freed,
/// and fragmentation kept about 3.6 MB more resident at every log rotation (measured:
/// docs/performance.md, "Soak"); with it fixed they are mapped and unmapped, and the RSS stays
/// flat. The loop thread allocates nothing, so it never sees these mappings. Call it first in
/// `main`, before anything large is allocated. A no-op on other C libraries.
pub fn fix_malloc_thresholds() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets a parameter of the allocator; no memory is touched.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES);
    }
}

/// Prints a line on stderr; a closed or full stderr loses it but never panics.
pub fn print_err(line: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// What the loop runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RunMode {
    /// The hybrid swing-up controller.
    Hybrid,
    /// The open-loop identification excitation (`[excite]`).
    Excite,
}

/// The command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "pendubotd",
    version,
    about = "The pendubot's real-time controller daemon"
)]
pub struct Args {
    /// The main configuration file.
    #[arg(long, value_name = "PATH")]
    pub config: PathBuf,
    /// Override a configuration key (VALUE is a TOML value), e.g. `rt.require_realtime=false`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Stop cleanly after this many seconds, 0..=1e7 (default: run until a stop signal).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// What the loop runs.
    #[arg(long, value_enum, default_value = "hybrid")]
    pub mode: RunMode,
    /// Write the MCAP log here instead of `log.dir`.
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// Sim board only: a torque pulse `T:JOINT:TORQUE:DURATION` (s from the start, joint 1 or 2,
    /// N·m, s) on the simulated plant, e.g. a knock for a soak test; may be repeated.
    #[arg(long, value_name = "T:JOINT:TORQUE:DURATION")]
    pub disturb: Vec<String>,
    /// Benchmark: run for S seconds, then print the loop's wake-up latency and compute time
    /// (and the log's size per sample) as one JSON object on stdout; S in 0..=1e7.
    #[arg(long, value_name = "S")]
    pub bench_latency: Option<f64>,
}

/// A failure with the exit code it maps to.
#[derive(Debug)]
pub struct Failure {
    /// The exit code.
    pub code: i32,
    /// What went wrong.
    pub error: anyhow::Error,
}

impl Failure {
    fn config(e: impl Into<anyhow::Error>) -> Failure {
        Failure {
            code: EXIT_CONFIG,
            error: e.into().context("configuration error, nothing started"),
        }
    }

    fn start(e: anyhow::Error) -> Failure {
        Failure {
            code: EXIT_START,
            error: e,
        }
    }
}

/// Runs the daemon; returns the process exit code. Errors are printed on stderr.
pub fn main_with(args: Args) -> i32 {
    rtloop::install_panic_hook();
    match run(args) {
        Ok(code) => code,
        Err(f) => {
            // Once, on stderr (the journal); tracing writes there too, so not through it.
            print_err(format_args!("pendubotd: {:#}", f.error));
            f.code
        }
    }
}

/// Runs the daemon to its end; see the crate docs for the life cycle and exit codes.
pub fn run(args: Args) -> Result<i32, Failure> {
    let overrides = args
        .set
        .iter()
        .map(|s| Override::parse(s))
        .collect::<Result<Vec<_>, ConfigError>>()
        .map_err(Failure::config)?;
    let requirement = match args.mode {
        RunMode::Hybrid => ScheduleRequirement::Required,
        RunMode::Excite => ScheduleRequirement::Optional,
    };
    let mut cfg =
        pendubot_config::load(&args.config, &overrides, requirement).map_err(Failure::config)?;
    if let Some(dir) = &args.log_dir {
        cfg.log.dir = dir.clone();
    }
    for (name, v) in [
        ("--duration", args.duration),
        ("--bench-latency", args.bench_latency),
    ] {
        if let Some(d) = v
            && !(d.is_finite() && (0.0..=MAX_DURATION_S).contains(&d))
        {
            return Err(Failure {
                code: EXIT_CONFIG,
                error: anyhow!(
                    "{name} must be a number of seconds in 0..={MAX_DURATION_S:e}, got {d:?}"
                ),
            });
        }
    }
    let duration = args.bench_latency.or(args.duration);
    pendubot_log::prepare_log_dir(&cfg.log.dir)
        .map_err(|e| Failure::start(anyhow!("refusing to start: {e}")))?;
    let _locks = instance::lock_for(&cfg).map_err(|e| Failure::start(anyhow!("{e}")))?;
    let pulses = args
        .disturb
        .iter()
        .map(|d| d.parse::<pendubot_daq::sim::Pulse>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| Failure {
            code: EXIT_CONFIG,
            error: anyhow!(e),
        })?;
    if !pulses.is_empty() && cfg.board.kind() != BoardKind::Sim {
        return Err(Failure {
            code: EXIT_CONFIG,
            error: anyhow!("--disturb needs board.kind = \"sim\""),
        });
    }
    let ts = cfg.ts();
    let safety = cfg
        .safety_monitor()
        .map_err(|e| Failure::config(anyhow!(e)))?;
    let ctx = Ctx {
        cfg: &cfg,
        safety,
        duration,
        bench: args.bench_latency.is_some(),
        mode: args.mode,
    };
    // The one opener (shared with `pendubot board`): the loop's controller is built around
    // whichever board `[board]` names.
    struct Start<'a> {
        mode: RunMode,
        ctx: Ctx<'a>,
    }
    impl WithBoard for Start<'_> {
        type Output = Result<i32, Failure>;
        fn with<B: OpenedBoard>(self, board: B) -> Result<i32, Failure> {
            with_controller(board, self.mode, self.ctx)
        }
    }
    let start = Start {
        mode: args.mode,
        ctx,
    };
    boards::open(
        &cfg.board,
        &cfg.sim,
        ts,
        Equilibrium::Rest.state(),
        pulses,
        start,
    )
    .map_err(|e| Failure::start(anyhow!("{e}")))?
}

struct Ctx<'a> {
    cfg: &'a Config,
    safety: Option<SafetyMonitor>,
    duration: Option<f64>,
    bench: bool,
    mode: RunMode,
}

fn excitation(cfg: &Config) -> Result<Excitation, Failure> {
    Excitation::new(&cfg.excitation_config(f64::INFINITY), cfg.excite.seed).map_err(|err| {
        let key = match &err {
            ExcitationError::Invalid { field: "ts", .. } => "rt.period_us".to_string(),
            ExcitationError::Invalid { field, .. } => format!("excite.{field}"),
            _ => "excite".to_string(),
        };
        Failure::config(anyhow!(ConfigError {
            file: cfg.files.main.display().to_string(),
            key: Some(key),
            line: None,
            message: err.to_string(),
        }))
    })
}

fn with_controller<B: Board + Send + 'static>(
    board: B,
    mode: RunMode,
    ctx: Ctx<'_>,
) -> Result<i32, Failure> {
    let cfg = ctx.cfg;
    match mode {
        RunMode::Hybrid => {
            let params = cfg.hybrid_params().map_err(Failure::config)?;
            let Some((loop_side, planner_side)) = pendubot_planner::handoff::channel(&params)
            else {
                return launch(ControlLoop::new(board, Hybrid::new(params)), None, ctx);
            };
            // The planner on its own (not real-time) thread, a cycle every `every_periods`.
            let every = params.planner.map_or(40, |p| p.settings.every_periods);
            let period = Duration::from_secs_f64(params.ts * f64::from(every));
            let stop = Arc::new(AtomicBool::new(false));
            // Off the loop's core: the planner computes for milliseconds at a time.
            let loop_cpu = cfg.rt.cpu.core();
            let off_loop_core = move || {
                if let Some(cpu) = loop_cpu
                    && let Err(e) = pendubot_rt::keep_off_cpu(cpu)
                {
                    tracing::warn!("cannot keep the planner thread off cpu {cpu}: {e}");
                }
            };
            let thread = pendubot_planner::handoff::spawn(
                planner_side,
                period,
                Arc::clone(&stop),
                off_loop_core,
            )
            .map_err(|e| Failure::start(anyhow!("cannot start the planner thread: {e}")))?;
            let code = launch(
                ControlLoop::new(board, Hybrid::new(params)),
                Some(loop_side),
                ctx,
            );
            stop.store(true, Ordering::Relaxed);
            if let Ok(stats) = thread.join() {
                tracing::info!(
                    cycles = stats.cycles,
                    mean_ms = stats.mean_cycle_s * 1e3,
                    max_ms = stats.max_cycle_s * 1e3,
                    "planner thread stopped"
                );
            }
            code
        }
        RunMode::Excite => {
            let law = cfg.excite_law(excitation(cfg)?, board.torque_limit_nm());
            launch(ControlLoop::new(board, law), None, ctx)
        }
    }
}

/// A free log file name in `dir` for a run started at `t` (a suffix if two runs share a second).
fn log_path(dir: &std::path::Path, t: SystemTime) -> PathBuf {
    let name = pendubot_log::log_file_name(t);
    let first = dir.join(&name);
    if !first.exists() {
        return first;
    }
    let stem = name.trim_end_matches(".mcap");
    (1..)
        .map(|i| dir.join(format!("{stem}-{i}.mcap")))
        .find(|p| !p.exists())
        .unwrap_or(first)
}

type SinkHandOff = (RingSink, Arc<AtomicU64>);

/// Runs the control path `ctrl` (with the planner's hand-off `planner`, if it runs) on the
/// real-time thread, with the log writer, the live view and the notifier around it.
fn launch<B, L>(
    ctrl: ControlLoop<B, L>,
    planner: Option<LoopSide>,
    ctx: Ctx<'_>,
) -> Result<i32, Failure>
where
    B: Board + Send + 'static,
    L: Law + Send + 'static,
{
    let cfg = ctx.cfg;
    let period_ns = u64::from(cfg.rt.period_us) * 1_000;
    let settings = RtSettings {
        cpu: cfg.rt.cpu,
        priority: cfg.rt.priority,
        lock_memory: cfg.rt.lock_memory,
        require_realtime: cfg.rt.require_realtime,
        ..RtSettings::default()
    };
    let runner_cfg = RunnerConfig {
        max_consecutive_overruns: cfg.rt.max_consecutive_overruns,
        max_gap_ns: u64::from(cfg.rt.max_gap_ms) * 1_000_000,
        ..RunnerConfig::new(period_ns)
    };
    signals::install()
        .map_err(|e| Failure::start(anyhow!("cannot install signal handlers: {e}")))?;
    // Held until this function returns, after the loop has ended: idle CPUs wake within
    // rt.cpu_dma_latency_us (a halted vCPU on haltpoll costs about 15 µs per wake-up).
    let _cpu_dma_latency = match cfg
        .rt
        .cpu_dma_latency_us
        .map(|us| pendubot_rt::hold_cpu_dma_latency(i32::try_from(us).unwrap_or(i32::MAX)))
    {
        None => None,
        Some(Ok(held)) => {
            tracing::info!(
                us = held.us(),
                "holding the CPU wake-up latency (rt.cpu_dma_latency_us)"
            );
            Some(held)
        }
        Some(Err(e)) if cfg.rt.require_realtime => {
            return Err(Failure::start(anyhow!(
                "real-time setup refused (rt.require_realtime = true): {e}"
            )));
        }
        Some(Err(e)) => {
            tracing::warn!("real-time setup degraded (rt.require_realtime = false): {e}");
            None
        }
    };
    let shared = Shared::new();
    let (setup_tx, setup_rx) = std::sync::mpsc::channel();
    let (sink_tx, sink_rx) = std::sync::mpsc::channel::<SinkHandOff>();
    let safety = ctx.safety;
    let duration = ctx.duration;
    let loop_shared = Arc::clone(&shared);
    let rt = std::thread::Builder::new()
        .name(rtloop::RT_THREAD.into())
        .stack_size(8 << 20)
        .spawn(move || -> Option<RunResult> {
            let report = apply_rt_settings(&settings);
            let ok = report.is_ok();
            let degraded = report.as_ref().map(|r| r.degraded.len()).unwrap_or(0);
            let _ = setup_tx.send(report);
            if !ok {
                return None;
            }
            let (sink, drops) = sink_rx.recv().ok()?;
            let mut runner = Runner::new(MonotonicClock, runner_cfg);
            let ctrl = match safety {
                Some(monitor) => ctrl.with_safety(monitor),
                None => ctrl,
            };
            let mut core = LoopCore::new(ctrl, sink, loop_shared, period_ns, duration, Some(drops));
            if let Some(side) = planner {
                core = core.with_planner(side);
            }
            if degraded > 0 {
                core.log_event(
                    0.0,
                    Level::Warn,
                    "real-time setup degraded (rt.require_realtime = false); refusals:",
                    degraded as f64,
                );
            }
            Some(rtloop::run(&mut runner, &mut core))
        })
        .map_err(|e| Failure::start(anyhow!("cannot start the loop thread: {e}")))?;

    match setup_rx.recv() {
        Ok(Ok(report)) => {
            for d in &report.degraded {
                tracing::warn!("real-time setup degraded (rt.require_realtime = false): {d}");
            }
            tracing::info!(
                memory_locked = report.memory_locked,
                pinned_cpu = ?report.pinned_cpu,
                fifo_priority = ?report.fifo_priority,
                "real-time setup"
            );
            // The writer, the live view and this thread stay off the loop's core (the threads
            // started from here on inherit it), so the loop's wake-ups never wait for them.
            if let Some(cpu) = report.pinned_cpu {
                match pendubot_rt::keep_off_cpu(cpu) {
                    Ok(moved) => {
                        tracing::debug!(cpu, moved, "non-real-time threads off the loop's core")
                    }
                    Err(e) => tracing::warn!("cannot keep the other threads off cpu {cpu}: {e}"),
                }
            }
        }
        Ok(Err(e)) => {
            let _ = rt.join();
            return Err(Failure::start(anyhow!(
                "real-time setup refused (rt.require_realtime = true): {e}"
            )));
        }
        Err(_) => {
            let _ = rt.join();
            return Err(Failure::start(anyhow!(
                "the loop thread ended during set-up"
            )));
        }
    }

    let start_time = SystemTime::now();
    let path = log_path(&cfg.log.dir, start_time);
    let (live, tap) = start_live(cfg, start_time);
    let opts = WriterOptions {
        compression: cfg.log.compression,
        flush_interval: Duration::from_millis(cfg.log.flush_interval_ms),
        queue_capacity: cfg.log.queue_capacity,
        rotate_after: (cfg.log.rotate_minutes > 0)
            .then(|| Duration::from_secs(u64::from(cfg.log.rotate_minutes) * 60)),
        config_toml: cfg.resolved_toml.clone(),
        start_time,
        node_name: "pendubotd".into(),
        tap,
        ..WriterOptions::default()
    };
    let (writer, sink) = match spawn_writer(&path, opts) {
        Ok(w) => w,
        Err(e) => {
            drop(sink_tx);
            let _ = rt.join();
            return Err(Failure::start(anyhow!("cannot start the log writer: {e}")));
        }
    };
    let drops = sink.drops();
    tracing::info!(log = %path.display(), "logging");
    if sink_tx.send((sink, Arc::clone(&drops))).is_err() {
        return Err(Failure::start(anyhow!(
            "the loop thread ended during set-up"
        )));
    }

    let log_failed = supervise(&shared, &rt, &writer, &drops, ctx.mode, cfg.log.on_failure);

    let result = rt
        .join()
        .map_err(|_| anyhow!("the loop thread panicked outside its guard"))
        .and_then(|r| r.ok_or_else(|| anyhow!("the loop thread did not run")));
    let written = writer.join().context("the log file is incomplete");
    if let Some(live) = live {
        tracing::info!(
            published = live.published(),
            tap_drops = live.tap_drops(),
            "live view stopped"
        );
        live.stop();
    }
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            return Err(Failure {
                code: EXIT_FAULT,
                error: e,
            });
        }
    };
    let t = result.totals.window;
    tracing::info!(
        periods = result.periods,
        cycles = t.cycles,
        overruns = t.overruns,
        skipped = t.skipped,
        drops = drops.load(Ordering::Relaxed),
        latency_p99_ns = t.latency.p99,
        latency_max_ns = t.latency.max,
        "loop stopped: {:?}",
        result.stop
    );
    let stats = match written {
        Ok(s) => s,
        Err(e) => {
            return Err(Failure {
                code: if log_failed { EXIT_LOG_FAILED } else { EXIT_FAULT },
                error: e.context(match (&result.stop, cfg.log.on_failure) {
                    (Stop::Fault(_), _) => "logging stopped, then the loop stopped on a fault",
                    (_, OnLogFailure::Stop) => {
                        "logging stopped; safe stop with zero torque (log.on_failure = \"stop\")"
                    }
                    _ => "logging stopped; the loop went on controlling (log.on_failure = \"continue\")",
                }),
            });
        }
    };
    tracing::info!(file = %path.display(), files = stats.files, states = stats.state, bytes = stats.bytes, "log finished");
    if ctx.bench {
        use std::io::Write;
        let json = bench_json(&result, &stats, drops.load(Ordering::Relaxed));
        match writeln!(std::io::stdout(), "{json}") {
            Ok(()) => {}
            // A closed pipe (`| head`) is a normal end.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
            Err(e) => {
                return Err(Failure {
                    code: EXIT_FAULT,
                    error: anyhow!("cannot write the benchmark to stdout: {e}"),
                });
            }
        }
    }
    match &result.stop {
        Stop::Fault(f) => Err(Failure {
            code: EXIT_FAULT,
            error: anyhow!("stopped on a fault, output zeroed and amplifier disabled: {f}"),
        }),
        _ => Ok(EXIT_OK),
    }
}

fn stats_json(s: &Stats) -> serde_json::Value {
    serde_json::json!({
        "min": s.min, "p50": s.p50, "p99": s.p99, "p999": s.p999, "max": s.max, "mean": s.mean,
    })
}

fn bench_json(r: &RunResult, w: &pendubot_log::WriterStats, drops: u64) -> serde_json::Value {
    let t = r.totals.window;
    serde_json::json!({
        "cycles": t.cycles,
        "overruns": t.overruns,
        "skipped": t.skipped,
        "latency_ns": stats_json(&t.latency),
        "compute_ns": stats_json(&t.compute),
        "log": {
            "states": w.state,
            "messages": w.messages(),
            "bytes": w.bytes,
            "bytes_per_state": if w.state > 0 { w.bytes as f64 / w.state as f64 } else { 0.0 },
            "drops": drops,
        },
    })
}

/// The main thread while the loop runs: notify systemd, keep STATUS current, feed the
/// watchdog only while the heartbeat advances.
/// Returns whether logging stopped early (see [`pendubot_log::WriterHandle::failure`]).
fn supervise(
    shared: &Shared,
    rt: &std::thread::JoinHandle<Option<RunResult>>,
    writer: &pendubot_log::WriterHandle,
    drops: &AtomicU64,
    mode: RunMode,
    on_failure: OnLogFailure,
) -> bool {
    let notifier = Notifier::from_env().unwrap_or_else(|e| {
        tracing::warn!("NOTIFY_SOCKET unusable, not notifying systemd: {e}");
        Notifier::disabled()
    });
    let send = |s: &str| {
        if let Err(e) = notifier.send(s) {
            tracing::warn!("sd_notify {s:?} failed: {e}");
        }
    };
    let wd_every = notifier.watchdog_interval().map(|w| w / 2);
    let mut ready = false;
    let mut stopping = false;
    let mut writer_gone = false;
    let mut last_status = Instant::now();
    let mut last_wd = Instant::now();
    let mut wd_beat = 0;
    let log_stopped = std::cell::Cell::new(false);
    let status = |hb: u64| {
        let (q, p) = shared.mode();
        let name = match mode {
            RunMode::Hybrid => pendubot_control::Q::from_value(q)
                .map_or("invalid mode", |q| pendubot_control::Mode { q, p }.name()),
            RunMode::Excite => "identification excitation",
        };
        format!(
            "STATUS=mode q={q} p={p} ({name}); periods {hb}; overruns {}; skipped {}; log drops {}{}",
            shared.overruns.load(Ordering::Relaxed),
            shared.skipped.load(Ordering::Relaxed),
            drops.load(Ordering::Relaxed),
            if log_stopped.get() {
                "; logging stopped"
            } else {
                ""
            }
        )
    };
    while !rt.is_finished() {
        std::thread::sleep(Duration::from_millis(20));
        let hb = shared.heartbeat.load(Ordering::Relaxed);
        if !ready && hb > 0 {
            ready = true;
            send(&status(hb));
            send("READY=1");
            tracing::info!("control loop running");
        }
        if ready && last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            send(&status(hb));
        }
        if let Some(every) = wd_every
            && last_wd.elapsed() >= every
        {
            last_wd = Instant::now();
            if hb != wd_beat {
                wd_beat = hb;
                send("WATCHDOG=1");
            }
        }
        if !stopping && (signals::received() != 0 || shared.finished.load(Ordering::Acquire)) {
            stopping = true;
            send("STOPPING=1");
            tracing::info!(signal = signals::received(), "stopping");
        }
        if !log_stopped.get()
            && let Some(why) = writer.failure()
        {
            log_stopped.set(true);
            tracing::error!("{why}");
            send(&status(hb));
            if on_failure == OnLogFailure::Stop {
                tracing::error!("log.on_failure = \"stop\": stopping safely with zero torque");
                shared.stop.store(true, Ordering::Relaxed);
            } else {
                tracing::warn!("log.on_failure = \"continue\": the loop goes on without a log");
            }
        }
        // The writer ends by itself once the loop has stopped and dropped its sink; before
        // that, an ended writer is a failure (disk full, I/O error).
        if !writer_gone && !shared.finished.load(Ordering::Acquire) && writer.is_finished() {
            writer_gone = true;
            tracing::error!("the log writer stopped early; records are being dropped");
        }
    }
    if !stopping {
        send("STOPPING=1");
    }
    log_stopped.get() || writer.failure().is_some()
}

/// Starts the Foxglove live view when `[live]` enables it; a server that cannot start is a
/// warning, not a reason to stop the rig.
fn start_live(
    cfg: &Config,
    start_time: SystemTime,
) -> (Option<LiveServer>, Option<pendubot_log::Tap>) {
    if !cfg.live.enabled {
        return (None, None);
    }
    let bind = cfg.live.bind;
    if !bind.ip().is_loopback() {
        tracing::warn!(
            "live.bind = {bind} is not a loopback address: anyone who can reach it can watch the rig"
        );
    }
    let opts = LiveOptions {
        bind,
        state_rate_hz: cfg.live.state_rate_hz,
        start_time,
        ..LiveOptions::default()
    };
    match LiveServer::start(opts) {
        Ok((server, tap)) => {
            tracing::info!(
                "Foxglove live view on ws://{} (docs/foxglove.md)",
                server.local_addr()
            );
            (Some(server), Some(tap))
        }
        Err(e) => {
            tracing::warn!("no live view: {e}");
            (None, None)
        }
    }
}

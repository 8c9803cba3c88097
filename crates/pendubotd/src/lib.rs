//! `pendubotd`: the pendubot's real-time daemon. Glue only — the control path is
//! `pendubot_runner::ControlLoop`, the timing is `pendubot_rt::Runner`, the logging is
//! `pendubot_log`; this crate wires them and owns the life cycle:
//!
//! 1. load and validate the configuration (an error names file, key and line: exit 2, nothing
//!    starts); create `log.dir` if missing and check it is writable (else exit 3);
//! 2. build the controller (hybrid, or the identification excitation with `--mode excite`) and
//!    open the board named by `board.kind` through the opener it shares with `pendubot board`
//!    (`pendubot_boards`; sim: `SimBoard`, its true plant stepped once per period of the
//!    daemon's own real-time loop; quanser-hil, comedi: the `pendubot-quanser` and
//!    `pendubot-comedi` backends);
//! 3. start the loop thread `pendubot-rt`, which applies the real-time settings itself
//!    (`apply_rt_settings`: with `rt.require_realtime = false` refusals are warnings, with
//!    `true` the first refusal is the error and the daemon exits 3 before any log file exists);
//! 4. move the main thread off the loop's core (the writer and live-view threads started after
//!    it inherit that), start the MCAP writer (file named by the start time in `log.dir`, a new
//!    file every `log.rotate_s` or `log.rotate_mb`, the oldest beyond `log.keep_mb` deleted, the
//!    resolved configuration stored in each) and hand its
//!    sink, a wait-free ring, to the loop, which then runs ([`rtloop`]);
//! 5. supervise from the main thread: systemd notify ([`notify`]), STATUS about once a second
//!    from the loop's atomics, WATCHDOG=1 only while the heartbeat advances;
//! 6. on SIGTERM, SIGINT, SIGHUP or SIGQUIT ([`signals`]) the loop writes zero torque and
//!    disables the amplifier within one period and stops; the daemon then sends STOPPING=1, lets
//!    the writer drain the queue and finish the file, and exits 0 (a stop signal before the
//!    board is opened: exit 0 with nothing started and no log). A fault (board error,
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
//! full, or the file removed while written; `log.on_failure` decides whether the loop went on
//! or stopped safely).
//!
//! The Foxglove live view (`[live]`) is started before the writer and fed from the writer's
//! side of the hand-off (`WriterOptions::tap`), never from the loop.
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod args;
mod control;
pub mod embedded;
pub mod instance;
pub mod journal;
mod launch;
pub mod notify;
mod panel;
pub mod signals;
pub mod socket;
pub mod supervise;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::anyhow;
use pendubot_boards::{self as boards, OpenedBoard, WithBoard};
use pendubot_config::{BoardKind, Config, ConfigError, Override, ScheduleRequirement};
use pendubot_control::Hybrid;
use pendubot_control::excitation::{Excitation, ExcitationError};
use pendubot_control::operate::Operated;
use pendubot_control::safety::SafetyMonitor;
use pendubot_daq::Board;
use pendubot_model::Equilibrium;
use pendubot_planner::NoPlans;
use pendubot_planner::handoff::Pacing;
use pendubot_runner::{ControlLoop, Shared};

pub use args::{Args, MAX_DURATION_S, RunMode};
pub use pendubot_runner::runtime::panic::install_panic_hook;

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

/// The block size from which glibc's malloc always maps memory of its own (`M_MMAP_THRESHOLD`,
/// glibc's initial default), returned to the system when freed.
pub const MMAP_THRESHOLD_BYTES: i32 = 128 * 1024;

/// The heap's headroom (`M_TOP_PAD`): each time the one arena grows, it grows by this much more,
/// touched (and so locked) at once.
pub const TOP_PAD_BYTES: i32 = 2 * 1024 * 1024;

/// Fixes glibc malloc's parameters for a process under `mlockall(MCL_FUTURE)`, where every page
/// the heap ever touches stays resident:
///
/// - **the mmap threshold** at [`MMAP_THRESHOLD_BYTES`], instead of glibc's default of raising it
///   each time a mapped block is freed. With the moving threshold, the large buffers of the
///   start-up (configuration, schedules) and of each log file (zstd context, chunk buffers, the
///   MCAP index) were reused from the heap once freed, and fragmentation kept about 3.6 MB more
///   resident at every log rotation (docs/performance.md, "Soak"); fixed, they are mapped and
///   unmapped.
/// - **one arena** (`M_ARENA_MAX = 1`) with [`TOP_PAD_BYTES`] of headroom and no trimming
///   (`M_TRIM_THRESHOLD` beyond any heap this process has). glibc gives each thread that
///   allocates an arena of its own; a thread arena cannot give pages back under `mlockall`
///   (its trim is an `madvise`, refused on locked pages), so the small blocks of the writer, the
///   live view and the journal crept each arena's high-water mark up by a few KiB now and then:
///   +280 KiB over the 60-minute soak (issue 21). In one padded arena the same blocks are served
///   from pages already resident. The threads that allocate are the writer, the live view, the
///   control socket and the journal; the loop and the planner's cycle allocate nothing (tests
///   count it), so no real-time thread waits on the arena's lock.
///
/// Call it first in `main`, before anything is allocated. A no-op on other C libraries.
pub fn fix_malloc_thresholds() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets parameters of the allocator; no memory is touched.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES);
        libc::mallopt(libc::M_ARENA_MAX, 1);
        libc::mallopt(libc::M_TOP_PAD, TOP_PAD_BYTES);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}

/// Prints a line on stderr; a closed or full stderr loses it but never panics.
pub fn print_err(line: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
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
    install_panic_hook();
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
    for w in &cfg.warnings {
        tracing::warn!("{w}");
    }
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
    // The control socket, before the board is opened: a path that cannot be served is a
    // start-up failure naming daemon.socket.
    let socket = match &cfg.daemon.socket {
        Some(p) => Some(socket::bind(p).map_err(|e| Failure::start(anyhow!(e)))?),
        None => None,
    };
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
        kill_planner_after: args.test_kill_planner_after,
        panic_at: args.test_panic_at,
        socket,
        commands: args.mode == RunMode::Hybrid,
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
    // A stop asked for during the start-up (e.g. a SIGTERM in the first milliseconds, held
    // pending since the first instruction): the board is never opened, nor a log begun.
    if signals::received() != 0 {
        tracing::info!(
            "stop requested ({}) before the start: nothing started",
            signals::name(signals::received())
        );
        return Ok(EXIT_OK);
    }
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

/// The panic of the daemon's test hooks (`--test-panic-at`, `--test-kill-planner-after`): the
/// process tests of the panic path and of the planner's supervision.
#[allow(clippy::panic, reason = "a test hook that asks for a panic")]
pub(crate) fn test_panic(why: &'static str) -> ! {
    panic!("{why}")
}

pub(crate) struct Ctx<'a> {
    cfg: &'a Config,
    safety: Option<SafetyMonitor>,
    duration: Option<f64>,
    bench: bool,
    kill_planner_after: Option<u64>,
    panic_at: Option<u64>,
    /// The control socket (`daemon.socket`), served while the loop runs.
    socket: Option<socket::ControlSocket>,
    /// Whether the loop takes commands (the hybrid controller; `--mode excite` runs the
    /// excitation from the start and takes only `stop`).
    commands: bool,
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
    let shared = Shared::new();
    match mode {
        RunMode::Hybrid => {
            let params = cfg.hybrid_params().map_err(Failure::config)?;
            // The excitation `excite` starts, copied from this template each time.
            let excite = match excitation(cfg) {
                Ok(e) => Some(cfg.excite_law(e, board.torque_limit_nm())),
                Err(f) => {
                    tracing::warn!("`excite` will be refused: {:#}", f.error);
                    None
                }
            };
            let law = Operated::new(Hybrid::new(params.clone()), excite);
            let Some((plans, planner_side)) =
                pendubot_planner::handoff::channel(&params, Pacing::RealTime)
            else {
                let ctrl = ControlLoop::new(board, law);
                return launch::launch(ctrl, NoPlans, shared, ctx);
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
            // The test hook of `--test-kill-planner-after` (a planner that dies mid-run).
            let kill_after = ctx.kill_planner_after;
            let fault = move |wakeups: u64| {
                if kill_after.is_some_and(|n| wakeups >= n) {
                    test_panic("planner killed by --test-kill-planner-after");
                }
            };
            let thread = pendubot_planner::handoff::spawn(
                planner_side,
                Pacing::RealTime,
                period,
                Arc::clone(&stop),
                off_loop_core,
                fault,
            )
            .map_err(|e| Failure::start(anyhow!("cannot start the planner thread: {e}")))?;
            let ctrl = ControlLoop::new(board, law);
            let code = launch::launch(ctrl, plans, shared, ctx);
            stop.store(true, Ordering::Relaxed);
            match thread.join() {
                Ok(stats) => tracing::info!(
                    cycles = stats.cycles,
                    mean_ms = stats.mean_cycle_s * 1e3,
                    max_ms = stats.max_cycle_s * 1e3,
                    panicked = stats.panicked,
                    "planner thread stopped"
                ),
                Err(_) => tracing::error!("the planner thread could not be joined"),
            }
            code
        }
        RunMode::Excite => {
            let law = cfg.excite_law(excitation(cfg)?, board.torque_limit_nm());
            launch::launch(ControlLoop::new(board, law), NoPlans, shared, ctx)
        }
    }
}

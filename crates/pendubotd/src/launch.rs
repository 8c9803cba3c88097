//! Launching the loop: the real-time thread (which applies the real-time settings itself), the
//! one [`Runtime`] on the real clock around the control path and the plan source, the MCAP
//! writer and its wait-free sink, the Foxglove live view; then [`crate::supervise`] until the
//! loop ends, and the exit code from how it ended.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, SystemTime};

use anyhow::anyhow;
use pendubot_config::{Config, OnLogFailure, StartState};
use pendubot_control::Law;
use pendubot_daq::Board;
use pendubot_log::live::{LiveOptions, LiveServer};
use pendubot_log::{Level, RingSink, WriterError, WriterOptions, spawn_writer};
use pendubot_planner::PlanSource;
use pendubot_rt::{MonotonicClock, RtSettings, Runner, RunnerConfig, Stats, apply_rt_settings};
use pendubot_runner::runtime::Operator;
use pendubot_runner::runtime::mailbox::mailbox;
use pendubot_runner::runtime::panic::RT_THREAD;
use pendubot_runner::{ControlLoop, RunResult, Runtime, Shared, Stop};

use crate::supervise::supervise;
use crate::{Ctx, EXIT_FAULT, EXIT_LOG_FAILED, EXIT_OK, Failure, signals};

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

/// Runs the control path `ctrl` with plans from `plans` on the real-time thread, in the one
/// [`Runtime`] on the real clock, with the log writer, the live view and the notifier around
/// it. `shared` is the runtime's counters (the planner's supervision reads them too).
pub(crate) fn launch<B, L, P>(
    ctrl: ControlLoop<B, L>,
    plans: P,
    shared: Arc<Shared>,
    ctx: Ctx<'_>,
) -> Result<i32, Failure>
where
    B: Board + Send + 'static,
    L: Law + Send + 'static,
    P: PlanSource + Send + 'static,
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
    let (setup_tx, setup_rx) = std::sync::mpsc::channel();
    let (sink_tx, sink_rx) = std::sync::mpsc::channel::<SinkHandOff>();
    let safety = ctx.safety;
    let duration = ctx.duration;
    let panic_at = ctx.panic_at;
    let loop_shared = Arc::clone(&shared);
    // The commands' mailbox (the hybrid controller only) and the daemon's start state.
    let (post, mailbox) = match ctx.commands {
        true => {
            let (p, m) = mailbox(64);
            (Some(p), Some(m))
        }
        false => (None, None),
    };
    let start_armed = cfg.daemon.start == StartState::Armed;
    let rt = std::thread::Builder::new()
        .name(RT_THREAD.into())
        .stack_size(8 << 20)
        .spawn(move || -> Option<RunResult<B::Error>> {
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
            let mut core = Runtime::new(ctrl, plans, sink, period_ns)
                .with_duration(duration)
                .with_drop_counter(drops)
                .with_stop_check(|| signals::received() != 0);
            if let Some(mb) = mailbox {
                core = core.with_operator(Operator::new(mb, start_armed));
            }
            let mut core = core.with_shared(loop_shared);
            if degraded > 0 {
                core.log_event(
                    0.0,
                    Level::Warn,
                    "real-time setup degraded (rt.require_realtime = false); refusals:",
                    degraded as f64,
                );
            }
            // The daemon watches nothing per period but the test hook of `--test-panic-at`.
            let observe = move |p: &pendubot_runner::Period, _: &B| {
                if panic_at == Some(p.k) {
                    crate::test_panic("loop panicked by --test-panic-at");
                }
                std::ops::ControlFlow::Continue(())
            };
            Some(core.run(&mut runner, observe))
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
    // The live view's Foxglove services and parameters (`live.control`) serve the same
    // commands as the socket, once its state is built below.
    let panel = crate::panel::Panel::default();
    let (live, tap) = start_live(cfg, start_time, cfg.live.control.then_some(&panel));
    let live_rate = tap.as_ref().map(pendubot_log::Tap::rate_handle);
    let opts = WriterOptions {
        compression: cfg.log.compression,
        flush_interval: Duration::from_millis(cfg.log.flush_interval_ms),
        queue_capacity: cfg.log.queue_capacity,
        rotate_after: Some(Duration::from_secs(u64::from(cfg.log.rotate_s))),
        rotate_bytes: cfg.log.rotate_bytes(),
        keep_bytes: cfg.log.keep_bytes(),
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
    let path_of_log = path.clone();
    tracing::info!(log = %path.display(), "logging");
    if sink_tx.send((sink, Arc::clone(&drops))).is_err() {
        return Err(Failure::start(anyhow!(
            "the loop thread ended during set-up"
        )));
    }

    let ops = crate::control::operations(crate::control::ControlCtx {
        cfg: cfg.clone(),
        shared: Arc::clone(&shared),
        drops: Arc::clone(&drops),
        log_file: path_of_log.clone(),
        live_rate,
        post,
    });
    panel.serve(&ops);
    let server = match ctx.socket {
        Some(sock) => {
            let path = sock.path.clone();
            match crate::control::spawn(sock, ops) {
                Ok(s) => {
                    tracing::info!(socket = %path.display(), "taking commands (pendubot ctl)");
                    Some(s)
                }
                Err(e) => {
                    tracing::error!("cannot serve the control socket {}: {e}", path.display());
                    shared.stop.store(true, Ordering::Relaxed);
                    None
                }
            }
        }
        None => None,
    };
    let supervised = supervise(&shared, &rt, &writer, &drops, cfg.log.on_failure);
    if let Some(s) = server {
        s.stop();
    }

    let result = rt
        .join()
        .map_err(|_| anyhow!("the loop thread panicked outside its guard"))
        .and_then(|r| r.ok_or_else(|| anyhow!("the loop thread did not run")));
    let written = writer.join();
    if let Some(live) = live {
        tracing::info!(
            published = live.published(),
            tap_drops = live.tap_drops(),
            "live view stopped"
        );
        live.stop();
        crate::journal::report_live_server(true);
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
    tracing::info!("{}", crate::supervise::end_text(&shared, cfg.ts()));
    let t = result.totals.window;
    tracing::info!(
        periods = result.periods,
        cycles = t.cycles,
        overruns = t.overruns,
        skipped = t.skipped,
        drops = drops.load(Ordering::Relaxed),
        latency_p99_ns = t.latency.p99,
        latency_max_ns = t.latency.max,
        "loop stopped: {}",
        stop_reason(&result.stop, supervised.stopped_for_log)
    );
    let stats = match written {
        Ok(s) => s,
        Err(e) => {
            // Found when the file was finished at the stop (a rotation's is a log failure).
            let gone_at_stop = matches!(e, WriterError::Gone { .. }) && !supervised.log_failed;
            let why = match (&result.stop, cfg.log.on_failure) {
                (Stop::Fault(_), _) => "logging stopped, then the loop stopped on a fault",
                (_, OnLogFailure::Stop) => {
                    "logging stopped; safe stop with zero torque (log.on_failure = \"stop\")"
                }
                _ => {
                    "logging stopped; the loop went on controlling (log.on_failure = \"continue\")"
                }
            };
            let e = anyhow::Error::new(e);
            return Err(match (gone_at_stop, &result.stop) {
                (true, Stop::Fault(f)) => Failure {
                    code: EXIT_FAULT,
                    error: anyhow!(
                        "stopped on a fault, output zeroed and amplifier disabled: {f}; {e}"
                    ),
                },
                (true, _) => Failure {
                    code: EXIT_LOG_FAILED,
                    error: e.context("the loop stopped safely"),
                },
                (false, _) => Failure {
                    code: if supervised.log_failed {
                        EXIT_LOG_FAILED
                    } else {
                        EXIT_FAULT
                    },
                    error: e.context("the log file is incomplete").context(why),
                },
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

/// How the loop stopped, for the journal: a stop the supervisor asked for because logging
/// stopped says so, not "stop requested".
fn stop_reason<E: std::error::Error>(stop: &Stop<E>, stopped_for_log: bool) -> String {
    match stop {
        Stop::Requested if stopped_for_log => {
            "logging stopped (log.on_failure = \"stop\")".to_string()
        }
        Stop::Requested => match signals::received() {
            0 => "stop requested".to_string(),
            sig => format!("{} received", signals::name(sig)),
        },
        Stop::Duration => "--duration reached".to_string(),
        Stop::Observer => "ended by the observer".to_string(),
        Stop::Fault(f) => format!("fault: {f}"),
    }
}

fn stats_json(s: &Stats) -> serde_json::Value {
    serde_json::json!({
        "min": s.min, "p50": s.p50, "p99": s.p99, "p999": s.p999, "max": s.max, "mean": s.mean,
    })
}

fn bench_json<E: std::error::Error>(
    r: &RunResult<E>,
    w: &pendubot_log::WriterStats,
    drops: u64,
) -> serde_json::Value {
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

/// Starts the Foxglove live view when `[live]` enables it; a server that cannot start is a
/// warning, not a reason to stop the rig.
/// With `panel`, its Foxglove services and parameters operate the rig (`live.control`).
pub(crate) fn start_live(
    cfg: &Config,
    start_time: SystemTime,
    panel: Option<&crate::panel::Panel>,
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
    match LiveServer::start_with(opts, panel.map(crate::panel::Panel::control)) {
        Ok((server, tap)) => {
            tracing::info!(
                "Foxglove live view on ws://{} (docs/foxglove.md)",
                server.local_addr()
            );
            if panel.is_some() {
                tracing::info!("its services and parameters operate the rig (live.control = true)");
            }
            (Some(server), Some(tap))
        }
        Err(e) => {
            tracing::warn!("no live view on live.bind = {bind}: {e}");
            (None, None)
        }
    }
}

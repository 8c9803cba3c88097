//! The main thread while the loop runs: systemd notify (READY, STATUS, WATCHDOG, STOPPING),
//! the log writer's health, and the planner's (a planner that died is shown in STATUS).

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use pendubot_config::OnLogFailure;
use pendubot_runner::Shared;

use crate::notify::Notifier;
use crate::signals;

/// The systemd STATUS line: the mode, the periods run, the timing and log counters, and
/// whether logging stopped or the planner died (the loop then keeps to the paper's path).
pub fn status_text(shared: &Shared, log_drops: u64, log_stopped: bool) -> String {
    let (q, p) = shared.mode();
    let name = pendubot_control::Mode::name_of(q, p);
    let deaths = shared.planner_deaths.load(Ordering::Relaxed);
    format!(
        "STATUS={}; mode q={q} p={p} ({name}); periods {}; overruns {}; skipped {}; log drops {log_drops}{}{}",
        shared.daemon_state().as_str(),
        shared.heartbeat.load(Ordering::Relaxed),
        shared.overruns.load(Ordering::Relaxed),
        shared.skipped.load(Ordering::Relaxed),
        if log_stopped { "; logging stopped" } else { "" },
        if deaths > 0 {
            format!("; planner died ({deaths}x), paper's path only")
        } else {
            String::new()
        }
    )
}

/// The state and mode last reported, so that a person running the daemon by hand sees its
/// changes as `pendubot sim` shows a run (sampled every 20 ms: a mode held for less may be
/// missed here; the log has every jump).
#[derive(Debug, Default)]
struct Seen {
    state: Option<(
        pendubot_control::operate::DaemonState,
        Option<pendubot_control::operate::Goal>,
    )>,
    mode: Option<(i8, u8)>,
}

impl Seen {
    fn report(&mut self, shared: &Shared) {
        let state = (shared.daemon_state(), shared.goal());
        if self.state != Some(state) {
            self.state = Some(state);
            match state.1 {
                Some(goal) => tracing::info!("daemon {} ({})", state.0.as_str(), goal.as_str()),
                None => tracing::info!("daemon {}", state.0.as_str()),
            }
        }
        let mode = shared.mode();
        if self.mode != Some(mode) {
            self.mode = Some(mode);
            tracing::info!(
                "mode q = {}, p = {}: {}",
                mode.0,
                mode.1,
                pendubot_control::Mode::name_of(mode.0, mode.1)
            );
        }
    }
}

/// The line that ends a run, as `pendubot sim` ends one: the time, the daemon's state and
/// the mode.
pub fn end_text(shared: &Shared, ts: f64) -> String {
    let (q, p) = shared.mode();
    format!(
        "end at {:.1} s: {} (q = {q}, p = {p}: {})",
        shared.heartbeat.load(Ordering::Relaxed) as f64 * ts,
        shared.daemon_state().as_str(),
        pendubot_control::Mode::name_of(q, p)
    )
}

/// How the supervision ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Supervised {
    /// Logging stopped early (see [`pendubot_log::WriterHandle::failure`]).
    pub(crate) log_failed: bool,
    /// The loop was stopped because of it (`log.on_failure = "stop"`), not by a signal.
    pub(crate) stopped_for_log: bool,
}

/// The main thread while the loop runs: notify systemd, keep STATUS current, feed the
/// watchdog only while the heartbeat advances, and print what the live view's server logged
/// ([`crate::journal`]).
pub(crate) fn supervise<T>(
    shared: &Shared,
    rt: &std::thread::JoinHandle<T>,
    writer: &pendubot_log::WriterHandle,
    drops: &AtomicU64,
    on_failure: OnLogFailure,
) -> Supervised {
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
    let mut stopped_for_log = false;
    let mut writer_gone = false;
    let mut last_status = Instant::now();
    let mut last_wd = Instant::now();
    let mut wd_beat = 0;
    let log_stopped = std::cell::Cell::new(false);
    let status = |_hb: u64| status_text(shared, drops.load(Ordering::Relaxed), log_stopped.get());
    let mut deaths_seen = 0;
    let mut seen = Seen::default();
    while !rt.is_finished() {
        std::thread::sleep(Duration::from_millis(20));
        let hb = shared.heartbeat.load(Ordering::Relaxed);
        if hb > 0 {
            seen.report(shared);
        }
        if !ready && hb > 0 {
            ready = true;
            send(&status(hb));
            send("READY=1");
            tracing::info!("control loop running");
        }
        let deaths = shared.planner_deaths.load(Ordering::Relaxed);
        if deaths != deaths_seen {
            deaths_seen = deaths;
            tracing::error!(
                deaths,
                "the planner thread died; the controller keeps to the paper's path"
            );
            send(&status(hb));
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
        crate::journal::report_live_server(false);
        let signal = signals::received();
        if !stopping && (signal != 0 || shared.finished.load(Ordering::Acquire)) {
            stopping = true;
            send("STOPPING=1");
            if signal != 0 {
                tracing::info!(signal, "stopping: {} received", signals::name(signal));
            } else if stopped_for_log {
                tracing::info!("stopping: logging stopped (log.on_failure = \"stop\")");
            } else {
                tracing::info!("stopping: the loop ended");
            }
        }
        if !log_stopped.get()
            && let Some(why) = writer.failure()
        {
            log_stopped.set(true);
            tracing::error!("{why}");
            send(&status(hb));
            if on_failure == OnLogFailure::Stop {
                tracing::error!("log.on_failure = \"stop\": stopping safely with zero torque");
                stopped_for_log = true;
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
    // The last change before the end (the end line itself is `end_text`, after the join).
    seen.report(shared);
    Supervised {
        log_failed: log_stopped.get() || writer.failure().is_some(),
        stopped_for_log,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_names_the_mode_the_counters_and_a_dead_planner() {
        let shared = Shared::default();
        let s = status_text(&shared, 3, false);
        assert!(s.starts_with("STATUS=disarmed; mode q=0 p=0 ("), "{s}");
        assert!(s.contains("log drops 3") && !s.contains("planner"), "{s}");
        shared.planner_deaths.store(2, Ordering::Relaxed);
        shared.heartbeat.store(42, Ordering::Relaxed);
        let s = status_text(&shared, 0, true);
        assert!(s.contains("periods 42"), "{s}");
        assert!(s.contains("; logging stopped"), "{s}");
        assert!(s.ends_with("; planner died (2x), paper's path only"), "{s}");
    }
}

//! The daemon's journal: tracing to stderr (systemd's journal), with the live view's server
//! kept from flooding it.
//!
//! The Foxglove SDK behind the live view (`pendubot_log::live`, tracing target `foxglove`)
//! logs one ERROR line per failed connection ("Dropping client …: handshake failed"), so a
//! port scan, a health check or a stray client in a loop wrote a line per connection. Here the
//! SDK's WARN and ERROR events never reach the output; they are counted, and the supervising
//! thread's [`report_live_server`] (about every 20 ms while the loop runs, and once at the
//! end) prints them at WARN: the first message of an interval at once, then the number of the
//! others once per [`LIVE_SERVER_INTERVAL`] (at most two lines per interval, whatever the
//! rate). Its INFO and DEBUG events (shown only when `RUST_LOG` asks) pass unchanged.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

/// How often the count of the live view's server messages is printed at most.
pub const LIVE_SERVER_INTERVAL: Duration = Duration::from_secs(10);

/// The tracing target of the live view's server (the Foxglove SDK).
const LIVE_SERVER_TARGET: &str = "foxglove";

/// The live view server's messages not yet printed.
#[derive(Debug, Default)]
struct Pending {
    /// When the current interval began (None: no message since the last one ended).
    since: Option<Instant>,
    /// The interval's first message, until printed.
    first: Option<String>,
    /// Messages after the first in this interval.
    more: u64,
    /// The latest of them.
    last: String,
}

static PENDING: Mutex<Pending> = Mutex::new(Pending {
    since: None,
    first: None,
    more: 0,
    last: String::new(),
});

fn pending() -> std::sync::MutexGuard<'static, Pending> {
    PENDING.lock().unwrap_or_else(|p| p.into_inner())
}

/// Counts one message of the live view's server.
fn note(message: String, now: Instant) {
    let mut p = pending();
    if p.since.is_none() {
        p.since = Some(now);
        p.first = Some(message);
        p.more = 0;
    } else {
        p.more += 1;
        p.last = message;
    }
}

/// The lines [`report_live_server`] prints at `now` (`end`: the live view has stopped, so the
/// interval ends now).
fn due(now: Instant, end: bool) -> Vec<String> {
    let mut p = pending();
    let mut lines = Vec::new();
    if let Some(first) = p.first.take() {
        lines.push(format!(
            "live view: {first} (further messages of the live view's server are counted, \
             one line per {} s)",
            LIVE_SERVER_INTERVAL.as_secs()
        ));
    }
    if let Some(since) = p.since
        && (end || now.duration_since(since) >= LIVE_SERVER_INTERVAL)
    {
        if p.more > 0 {
            lines.push(format!(
                "live view: {} more messages of its server in the last {:.0} s (the last: {})",
                p.more,
                now.duration_since(since).as_secs_f64().max(1.0),
                p.last
            ));
        }
        *p = Pending::default();
    }
    lines
}

/// Prints, at WARN, what the live view's server logged since the last call (see the module
/// docs); `end` once the live view has stopped.
pub fn report_live_server(end: bool) {
    for line in due(Instant::now(), end) {
        tracing::warn!("{line}");
    }
}

/// Takes the live view server's WARN and ERROR events out of the output and counts them.
struct LiveServerThrottle;

/// The `message` field of an event (and any other fields, `key=value`).
#[derive(Default)]
struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        use std::fmt::Write;
        if !self.0.is_empty() {
            self.0.push(' ');
        }
        let _ = if field.name() == "message" {
            write!(self.0, "{value:?}")
        } else {
            write!(self.0, "{}={value:?}", field.name())
        };
    }
}

impl<S: Subscriber> Layer<S> for LiveServerThrottle {
    fn event_enabled(&self, event: &Event<'_>, _ctx: Context<'_, S>) -> bool {
        let meta = event.metadata();
        let from_server = meta.target() == LIVE_SERVER_TARGET
            || meta
                .target()
                .strip_prefix(LIVE_SERVER_TARGET)
                .is_some_and(|rest| rest.starts_with("::"));
        if !from_server || *meta.level() > Level::WARN {
            return true;
        }
        let mut m = Message::default();
        event.record(&mut m);
        note(m.0, Instant::now());
        false
    }
}

/// The filter `RUST_LOG` asks for: a default level and `target=level` entries, comma-separated
/// (e.g. `debug` or `info,pendubotd=debug`); unset or unreadable, `info`.
fn log_filter(rust_log: Option<&str>) -> tracing_subscriber::filter::Targets {
    rust_log.and_then(|s| s.parse().ok()).unwrap_or_else(|| {
        tracing_subscriber::filter::Targets::new().with_default(tracing::Level::INFO)
    })
}

/// Sets up tracing to stderr: `RUST_LOG` (default `info`), colours only on a terminal, and the
/// live view server's throttle.
pub fn init() {
    let fmt = tracing_subscriber::fmt::layer()
        // A full or closed stderr loses the line but never panics (tracing ignores write
        // errors) …
        .with_writer(std::io::stderr)
        // … nor falls back to `eprintln!` (which panics) when stderr fails.
        .log_internal_errors(false)
        // Plain text in the journal, colours only on a terminal.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()));
    let filter = log_filter(std::env::var("RUST_LOG").ok().as_deref());
    let _ = tracing_subscriber::registry()
        .with(filter)
        .with(LiveServerThrottle)
        .with(fmt)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing::Level;

    #[test]
    fn rust_log_sets_the_default_and_per_target_levels() {
        let f = log_filter(None);
        assert!(f.would_enable("pendubotd", &Level::INFO));
        assert!(!f.would_enable("pendubotd", &Level::DEBUG));
        let f = log_filter(Some("warn,pendubotd=debug"));
        assert!(f.would_enable("pendubotd::launch", &Level::DEBUG));
        assert!(!f.would_enable("foxglove", &Level::INFO));
        // Not a filter: the default, not silence.
        let f = log_filter(Some("=="));
        assert!(f.would_enable("pendubotd", &Level::INFO));
    }

    #[test]
    fn a_burst_is_one_line_at_once_and_one_count_per_interval() {
        let t0 = Instant::now();
        for i in 0..300 {
            note(format!("Dropping client {i}: handshake failed"), t0);
        }
        let lines = due(t0 + Duration::from_millis(20), false);
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(lines[0].contains("Dropping client 0"), "{lines:?}");
        // Nothing more until the interval ends …
        assert!(due(t0 + Duration::from_secs(5), false).is_empty());
        // … then the count, with the last message.
        let lines = due(t0 + LIVE_SERVER_INTERVAL, false);
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(
            lines[0].contains("299 more") && lines[0].contains("client 299"),
            "{lines:?}"
        );
        assert!(due(t0 + 2 * LIVE_SERVER_INTERVAL, true).is_empty());
        // A later message starts a new interval, printed at once; the end flushes its count.
        let t1 = t0 + 3 * LIVE_SERVER_INTERVAL;
        note("a".into(), t1);
        note("b".into(), t1);
        let lines = due(t1, true);
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert!(
            lines[1].contains("1 more") && lines[1].contains("b"),
            "{lines:?}"
        );
        assert!(due(t1, true).is_empty());
    }
}

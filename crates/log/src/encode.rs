//! The one encoder of the log's messages, shared by the MCAP writer ([`crate::writer`]) and the
//! live view (`crate::live`), so the file and a Foxglove client see the same bytes.
//!
//! A [`Record`] becomes the protobuf message of its [`Topic`] (the names and schemas of
//! [`crate::schema`]), dated `log_time = start_unix_ns + round(t · 1e9)` ([`Encoder::log_time`]);
//! a state also yields a `foxglove.SceneUpdate` on `/pendubot/scene` whenever the scene
//! [`Throttle`] is due (`scene.rate_hz` of sample time, phase kept, 0 disables it). Where the
//! bytes go is the caller's [`Out`]: the writer's MCAP channels or the live server's.
//!
//! Runs on the writer's and the live view's threads, never on the loop's. One buffer is
//! reused; a scene and a `/log` line allocate their strings.

use std::time::SystemTime;

use prost::Message;

use crate::proto::{EventPb, ModeChangePb, StatePb, TimingPb};
use crate::records::{Level, LogEvent, Record};
use crate::schema::{self, Topic};
use crate::writer::{SceneOptions, unix_ns};

/// Where encoded messages go.
pub(crate) trait Out {
    /// What a failed `put` returns.
    type Error;

    /// Whether `topic` is wanted now (the live view skips a topic no client subscribed to, so
    /// it is not even encoded).
    fn wants(&self, _topic: Topic) -> bool {
        true
    }

    /// One message of `topic` at `log_time` (ns since the Unix epoch).
    fn put(&mut self, topic: Topic, log_time: u64, data: &[u8]) -> Result<(), Self::Error>;
}

/// A failure to encode or to hand a message on.
#[derive(Debug)]
pub(crate) enum EncodeError<E> {
    /// prost refused the message.
    Encode(Topic, prost::EncodeError),
    /// The [`Out`] failed.
    Out(E),
}

/// "Every `1 / rate_hz` of sample time", keeping the phase: a message due at `t_k` makes the
/// next due at `t_k + 1 / rate_hz` (not a period after the sample that happened to pass), so
/// 30 Hz out of 2 kHz samples is 30 Hz on average. A rate ≤ 0 (or not finite) is never due.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Throttle {
    period: f64,
    next_t: f64,
}

impl Throttle {
    /// A throttle at `rate_hz` whose first sample is due.
    pub fn new(rate_hz: f64) -> Throttle {
        let on = rate_hz > 0.0 && rate_hz.is_finite();
        Throttle {
            period: if on { 1.0 / rate_hz } else { f64::INFINITY },
            next_t: if on { f64::NEG_INFINITY } else { f64::INFINITY },
        }
    }

    /// Whether a message is due at sample time `t` (never at a NaN time); if so, the next one
    /// is scheduled.
    pub fn due(&mut self, t: f64) -> bool {
        if t.is_nan() || t < self.next_t {
            return false;
        }
        self.next_t = if self.next_t.is_finite() && t - self.next_t < self.period {
            self.next_t + self.period
        } else {
            t + self.period
        };
        true
    }
}

/// The text of a `/log` line of `event`: its message, then its value unless that is NaN.
fn log_text(event: &LogEvent) -> String {
    if event.value.is_nan() {
        event.message.to_string()
    } else {
        format!("{} {}", event.message, event.value)
    }
}

/// The `/log` line of a daemon event, e.g. `daemon: disarmed -> armed (swing-up, from ctl)`.
fn event_text(e: &crate::records::DaemonEvent) -> String {
    let detail = if e.detail.is_empty() {
        String::new()
    } else {
        format!(": {}", e.detail)
    };
    match e.kind {
        "state" => format!(
            "daemon: {} -> {} ({}, from {}){detail}",
            e.from, e.to, e.command, e.source
        ),
        "parameter" => format!(
            "daemon: {} set to {} (from {}){detail}",
            e.command, e.value, e.source
        ),
        kind => format!(
            "daemon: {} {kind} in state {} (from {}){detail}",
            e.command, e.from, e.source
        ),
    }
}

/// Records to messages (see the module documentation).
#[derive(Debug)]
pub(crate) struct Encoder {
    start_ns: u64,
    scene: SceneOptions,
    scene_due: Throttle,
    node_name: String,
    buf: Vec<u8>,
    state_pb: StatePb,
}

impl Encoder {
    /// An encoder for a run that started at `start_time`, drawing the scene as `scene` says and
    /// naming `/log` lines `node_name`.
    pub(crate) fn new(start_time: SystemTime, scene: SceneOptions, node_name: &str) -> Encoder {
        Encoder {
            start_ns: unix_ns(start_time),
            scene,
            scene_due: Throttle::new(scene.rate_hz),
            node_name: node_name.to_string(),
            buf: Vec::with_capacity(4096),
            state_pb: StatePb::default(),
        }
    }

    /// The run's start, ns since the Unix epoch.
    pub(crate) fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// The log time of sample time `t`, ns since the Unix epoch; NaN and negative times are
    /// clamped to the start.
    pub(crate) fn log_time(&self, t: f64) -> u64 {
        let ns = (t.max(0.0) * 1e9).round();
        self.start_ns.saturating_add(if ns >= u64::MAX as f64 {
            u64::MAX
        } else {
            ns as u64
        })
    }

    /// Encodes `record` and hands its message (and a due scene) to `out`.
    pub(crate) fn record<O: Out>(
        &mut self,
        record: &Record,
        out: &mut O,
    ) -> Result<(), EncodeError<O::Error>> {
        let t = record.t();
        let lt = self.log_time(t);
        match record {
            Record::State(s) => {
                if out.wants(Topic::State) {
                    self.state_pb.fill(s);
                    // t is the log time (`proto`, "`t` is the log time"): not written.
                    self.state_pb.t = 0.0;
                    put(&mut self.buf, out, Topic::State, lt, &self.state_pb)?;
                }
                if self.scene_due.due(t) && out.wants(Topic::Scene) {
                    let (l1, l2) = (self.scene.link1_m, self.scene.link2_m);
                    let v = schema::scene_update(lt, l1, l2, s.x_hat[0], s.x_hat[2]);
                    put(&mut self.buf, out, Topic::Scene, lt, &v)?;
                }
                Ok(())
            }
            Record::Mode(m) => put(
                &mut self.buf,
                out,
                Topic::Mode,
                lt,
                &ModeChangePb::from_record(m),
            ),
            Record::Timing(ts) => put(
                &mut self.buf,
                out,
                Topic::Timing,
                lt,
                &TimingPb::from_record(ts),
            ),
            Record::Log(l) => self.log_line(out, lt, l.level, &log_text(l)),
            Record::Event(e) => {
                put(
                    &mut self.buf,
                    out,
                    Topic::Event,
                    lt,
                    &EventPb::from_record(e),
                )?;
                let level = if e.to == "faulted" || e.kind == "refused" {
                    Level::Warn
                } else {
                    Level::Info
                };
                self.log_line(out, lt, level, &event_text(e))
            }
        }
    }

    /// A `/log` line at `log_time`.
    pub(crate) fn log_line<O: Out>(
        &mut self,
        out: &mut O,
        log_time: u64,
        level: Level,
        message: &str,
    ) -> Result<(), EncodeError<O::Error>> {
        if !out.wants(Topic::Log) {
            return Ok(());
        }
        let v = schema::log_message(log_time, level.foxglove(), message, &self.node_name);
        put(&mut self.buf, out, Topic::Log, log_time, &v)
    }
}

/// Encodes `msg` into `buf` and puts it.
fn put<O: Out>(
    buf: &mut Vec<u8>,
    out: &mut O,
    topic: Topic,
    log_time: u64,
    msg: &impl Message,
) -> Result<(), EncodeError<O::Error>> {
    if !out.wants(topic) {
        return Ok(());
    }
    buf.clear();
    msg.encode(buf).map_err(|e| EncodeError::Encode(topic, e))?;
    out.put(topic, log_time, buf).map_err(EncodeError::Out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::{StateSample, TimingSnapshot};
    use std::time::{Duration, UNIX_EPOCH};

    /// Every message, as (topic, log time, bytes).
    #[derive(Default)]
    struct Collect {
        got: Vec<(Topic, u64, Vec<u8>)>,
        refuse: Option<Topic>,
    }

    impl Out for Collect {
        type Error = ();
        fn wants(&self, topic: Topic) -> bool {
            self.refuse != Some(topic)
        }
        fn put(&mut self, topic: Topic, log_time: u64, data: &[u8]) -> Result<(), ()> {
            self.got.push((topic, log_time, data.to_vec()));
            Ok(())
        }
    }

    fn state(t: f64) -> Record {
        Record::State(StateSample {
            t,
            x_hat: [0.1, 0.0, 0.2, 0.0],
            q: -3,
            p: 1,
            ..StateSample::default()
        })
    }

    #[test]
    fn the_scene_throttle_keeps_its_phase_and_zero_disables_it() {
        // 30 Hz out of 2 kHz samples: 30 a second, not one a period after the passing sample.
        let mut th = Throttle::new(30.0);
        let n = (0..20_000)
            .filter(|&k| th.due(f64::from(k) * 0.0005))
            .count();
        assert_eq!(n, 300);
        let mut off = Throttle::new(0.0);
        assert!(!(0..100).any(|k| off.due(f64::from(k))));
        // After a gap longer than the period, the phase restarts at the sample.
        let mut th = Throttle::new(10.0);
        assert!(th.due(0.0));
        assert!(th.due(5.0));
        assert!(!th.due(5.05));
        assert!(th.due(5.1));
    }

    #[test]
    fn records_become_their_topics_messages_dated_from_the_start() {
        let start = UNIX_EPOCH + Duration::from_secs(1_000);
        let mut enc = Encoder::new(start, SceneOptions::default(), "test");
        let mut out = Collect::default();
        for k in 0..100 {
            enc.record(&state(f64::from(k) * 0.0005), &mut out).unwrap();
        }
        enc.record(
            &Record::Timing(TimingSnapshot {
                t: 0.05,
                ..TimingSnapshot::default()
            }),
            &mut out,
        )
        .unwrap();
        enc.record(
            &Record::Log(LogEvent {
                t: -1.0,
                level: Level::Warn,
                message: "torque saturated",
                value: 10.5,
            }),
            &mut out,
        )
        .unwrap();
        let count = |t: Topic| out.got.iter().filter(|g| g.0 == t).count();
        assert_eq!(count(Topic::State), 100);
        // 50 ms at 30 Hz: at 0 and 33.3 ms.
        assert_eq!(count(Topic::Scene), 2);
        assert_eq!(count(Topic::Timing), 1);
        let log = out.got.last().unwrap();
        assert_eq!(log.0, Topic::Log);
        assert_eq!(
            log.1,
            enc.start_ns(),
            "negative times are clamped to the start"
        );
        let line = foxglove::messages::Log::decode(&log.2[..]).unwrap();
        assert_eq!(line.message, "torque saturated 10.5");
        assert_eq!(line.name, "test");
        // The first state is followed by the first scene, at the same time.
        assert_eq!((out.got[1].0, out.got[1].1), (Topic::Scene, out.got[0].1));
        let third = out
            .got
            .iter()
            .filter(|g| g.0 == Topic::State)
            .nth(2)
            .unwrap();
        assert_eq!(third.1, 1_000_000_000_000 + 1_000_000, "t = 1 ms");
        let pb = StatePb::decode(&third.2[..]).unwrap();
        assert_eq!((pb.q, pb.p), (-3, 1));
        assert_eq!(pb.t, 0.0, "t is the log time, not in the message");
    }

    #[test]
    fn an_unwanted_topic_is_not_encoded_but_the_scene_keeps_its_schedule() {
        let mut enc = Encoder::new(UNIX_EPOCH, SceneOptions::default(), "test");
        let mut out = Collect {
            refuse: Some(Topic::Scene),
            ..Collect::default()
        };
        enc.record(&state(0.0), &mut out).unwrap();
        out.refuse = None;
        enc.record(&state(0.001), &mut out).unwrap();
        // The scene due at 0 was passed over; the next is due at 33.3 ms, not at 1 ms.
        assert!(out.got.iter().all(|g| g.0 == Topic::State));
        enc.record(&state(0.034), &mut out).unwrap();
        assert_eq!(out.got.last().unwrap().0, Topic::Scene);
    }
}

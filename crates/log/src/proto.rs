//! The binary encoding of the log: protobuf messages whose schemas are stored in the file, so
//! Foxglove decodes them natively.
//!
//! * `pendubot.State`, `pendubot.ModeChange`, `pendubot.Timing`: our own messages (explicit
//!   tags, written out below as a `FileDescriptorSet` that is stored as each channel's schema);
//! * `/pendubot/scene` and `/log`: Foxglove's well-known `foxglove.SceneUpdate` and
//!   `foxglove.Log`, with the schemas the Foxglove SDK ships.
//!
//! # Resolution of `pendubot.State`
//!
//! A state sample is written every 500 µs, so its size is the size of the log. Its values are
//! stored as `float` on fixed binary grids, far finer than what the rig can resolve (a 4096
//! count encoder resolves 1.5 mrad, a 16-bit DAC over ±10 N·m 0.3 mN·m), so the low mantissa bits that carry only rounding noise are
//! zero and compress away (see `docs/rt-and-logging.md` for the figures):
//!
//! | field | stored as | resolution |
//! | --- | --- | --- |
//! | `t` | the message's log time (ns), not in the message (logs before issue 21: `double`) | 1 ns ([`stored_t`]) |
//! | `x_hat[0]`, `x_hat[2]`, `phi_meas` (angles) | `float` | 2⁻¹⁶ rad ≈ 15 µrad |
//! | `x_hat[1]`, `x_hat[3]` (rates) | `float` | 2⁻¹⁰ rad/s ≈ 1 mrad/s |
//! | `u` | `float` | 2⁻¹² N·m ≈ 0.24 mN·m |
//! | `tau` | `float` | 2⁻¹⁴ s ≈ 61 µs |
//! | `v_u`, `v_r`, `w_r` | `float` | 10 mantissa bits (relative error ≤ 2⁻¹¹ ≈ 4.9·10⁻⁴) |
//! | `q`, `p` | `sint32`, `uint32` | exact |
//!
//! [`quantize_state`] is exactly what a reader gets back; mode and timing messages are exact.
//!
//! # `t` is the log time
//!
//! The message's MCAP log time is `start_unix_ns + round(t · 1e9)` anyway, and a `double`
//! that changes in every message cost 5 of the 26 compressed bytes a state took (see
//! `docs/performance.md`, "Where the bytes go"). So the writer leaves field 1 out (proto3 does
//! not write a zero) and marks the channel with the metadata [`T_FROM_LOG_TIME`]; its schema
//! ([`pendubot_descriptor_set`]) no longer lists `t`. A reader gets `t` back as
//! `(log_time − start_unix_ns) / 1e9` ([`stored_t`]); logs without the mark keep their `t`.

use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

use crate::records::{DaemonEvent, ModeChange, StateSample, Stats, TimingSnapshot};

/// Grid of the stored angles: 2^-16 rad.
pub const ANGLE_BITS: i32 = 16;
/// Grid of the stored rates: 2^-10 rad/s.
pub const RATE_BITS: i32 = 10;
/// Grid of the stored torque: 2^-12 N·m.
pub const TORQUE_BITS: i32 = 12;
/// Grid of the stored timer τ: 2^-14 s.
pub const TIMER_BITS: i32 = 14;
/// Mantissa (fraction) bits kept of V_u, V_r, W_r.
pub const ENERGY_BITS: u32 = 10;

/// `v` rounded to a multiple of 2^-bits, as `f32` (NaN and ±∞ pass through).
pub fn on_grid(v: f64, bits: i32) -> f32 {
    let s = f64::from(bits).exp2();
    ((v * s).round() / s) as f32
}

/// `v` as `f32` with its mantissa rounded to `bits` fraction bits (NaN and ±∞ pass through).
pub fn significant(v: f64, bits: u32) -> f32 {
    let f = v as f32;
    if !f.is_finite() || bits >= 24 {
        return f;
    }
    let drop = 23 - bits;
    let b = f.to_bits();
    let r = (b + (1 << (drop - 1))) & !((1u32 << drop) - 1);
    f32::from_bits(r)
}

/// The state channel's metadata saying that `t` is the message's log time, not a field:
/// `("t", "log_time")`.
pub const T_FROM_LOG_TIME: (&str, &str) = ("t", "log_time");

/// `t` as a reader gets it back from a log time `start_unix_ns + round(t · 1e9)`: rounded to
/// the nanosecond (negative and NaN times are the start).
pub fn stored_t(t: f64) -> f64 {
    let ns = (t.max(0.0) * 1e9).round();
    if ns.is_nan() { 0.0 } else { ns / 1e9 }
}

/// The wire form of `pendubot.State`.
#[derive(Clone, PartialEq, Message)]
pub struct StatePb {
    /// t, s.
    #[prost(double, tag = "1")]
    pub t: f64,
    /// x̂.
    #[prost(float, repeated, tag = "2")]
    pub x_hat: Vec<f32>,
    /// Measured φ1, φ2.
    #[prost(float, repeated, tag = "3")]
    pub phi_meas: Vec<f32>,
    /// u, N·m.
    #[prost(float, tag = "4")]
    pub u: f32,
    /// q.
    #[prost(sint32, tag = "5")]
    pub q: i32,
    /// p.
    #[prost(uint32, tag = "6")]
    pub p: u32,
    /// τ, s.
    #[prost(float, tag = "7")]
    pub tau: f32,
    /// V_u.
    #[prost(float, tag = "8")]
    pub v_u: f32,
    /// V_r.
    #[prost(float, tag = "9")]
    pub v_r: f32,
    /// W_r.
    #[prost(float, tag = "10")]
    pub w_r: f32,
}

impl StatePb {
    /// Fills `self` from `s` (reusing the vectors: no allocation once they hold 4 and 2).
    pub fn fill(&mut self, s: &StateSample) {
        self.t = s.t;
        self.x_hat.clear();
        self.x_hat.extend([
            on_grid(s.x_hat[0], ANGLE_BITS),
            on_grid(s.x_hat[1], RATE_BITS),
            on_grid(s.x_hat[2], ANGLE_BITS),
            on_grid(s.x_hat[3], RATE_BITS),
        ]);
        self.phi_meas.clear();
        self.phi_meas.extend([
            on_grid(s.phi_meas[0], ANGLE_BITS),
            on_grid(s.phi_meas[1], ANGLE_BITS),
        ]);
        self.u = on_grid(s.u, TORQUE_BITS);
        self.q = i32::from(s.q);
        self.p = u32::from(s.p);
        self.tau = on_grid(s.tau, TIMER_BITS);
        self.v_u = significant(s.v_u, ENERGY_BITS);
        self.v_r = significant(s.v_r, ENERGY_BITS);
        self.w_r = significant(s.w_r, ENERGY_BITS);
    }

    /// The sample this message holds (missing array entries read as 0).
    pub fn sample(&self) -> StateSample {
        let x = |v: &[f32], i: usize| v.get(i).copied().map_or(0.0, f64::from);
        StateSample {
            t: self.t,
            x_hat: std::array::from_fn(|i| x(&self.x_hat, i)),
            phi_meas: std::array::from_fn(|i| x(&self.phi_meas, i)),
            u: f64::from(self.u),
            q: i8::try_from(self.q).unwrap_or(i8::MIN),
            p: u8::try_from(self.p).unwrap_or(u8::MAX),
            tau: f64::from(self.tau),
            v_u: f64::from(self.v_u),
            v_r: f64::from(self.v_r),
            w_r: f64::from(self.w_r),
        }
    }
}

/// What a reader gets back for `s`: `s` on the grids of the module docs, `t` to the
/// nanosecond ([`stored_t`]).
pub fn quantize_state(s: &StateSample) -> StateSample {
    let mut pb = StatePb::default();
    pb.fill(s);
    StateSample {
        t: stored_t(s.t),
        ..pb.sample()
    }
}

/// The wire form of `pendubot.ModeChange`.
#[derive(Clone, PartialEq, Message)]
pub struct ModeChangePb {
    /// t, s.
    #[prost(double, tag = "1")]
    pub t: f64,
    /// Mode before the jump.
    #[prost(sint32, tag = "2")]
    pub from: i32,
    /// Mode after the jump.
    #[prost(sint32, tag = "3")]
    pub to: i32,
    /// p after the jump.
    #[prost(uint32, tag = "4")]
    pub p: u32,
    /// Why.
    #[prost(string, tag = "5")]
    pub reason: String,
}

impl ModeChangePb {
    /// The message of `m`.
    pub fn from_record(m: &ModeChange) -> Self {
        Self {
            t: m.t,
            from: i32::from(m.from_q),
            to: i32::from(m.to_q),
            p: u32::from(m.p),
            reason: m.reason.to_string(),
        }
    }
}

/// The wire form of `pendubot.Event` (issue 21).
#[derive(Clone, PartialEq, Message)]
pub struct EventPb {
    /// t, s.
    #[prost(double, tag = "1")]
    pub t: f64,
    /// `"state"`, `"refused"`, `"parameter"`.
    #[prost(string, tag = "2")]
    pub kind: String,
    /// The state before.
    #[prost(string, tag = "3")]
    pub from: String,
    /// The state after.
    #[prost(string, tag = "4")]
    pub to: String,
    /// The command, fault or key.
    #[prost(string, tag = "5")]
    pub command: String,
    /// Who asked.
    #[prost(string, tag = "6")]
    pub source: String,
    /// Why, or the goal.
    #[prost(string, tag = "7")]
    pub detail: String,
    /// A value (NaN if none).
    #[prost(double, tag = "8")]
    pub value: f64,
}

impl EventPb {
    /// The message of `e`.
    pub fn from_record(e: &DaemonEvent) -> Self {
        Self {
            t: e.t,
            kind: e.kind.to_string(),
            from: e.from.to_string(),
            to: e.to.to_string(),
            command: e.command.to_string(),
            source: e.source.to_string(),
            detail: e.detail.to_string(),
            value: e.value,
        }
    }
}

/// The wire form of `pendubot.Stats`, ns.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct StatsPb {
    /// Minimum.
    #[prost(uint64, tag = "1")]
    pub min: u64,
    /// Median.
    #[prost(uint64, tag = "2")]
    pub p50: u64,
    /// 99th percentile.
    #[prost(uint64, tag = "3")]
    pub p99: u64,
    /// Maximum.
    #[prost(uint64, tag = "4")]
    pub max: u64,
}

impl From<Stats> for StatsPb {
    fn from(s: Stats) -> Self {
        Self {
            min: s.min,
            p50: s.p50,
            p99: s.p99,
            max: s.max,
        }
    }
}

impl From<StatsPb> for Stats {
    fn from(s: StatsPb) -> Self {
        Self {
            min: s.min,
            p50: s.p50,
            p99: s.p99,
            max: s.max,
        }
    }
}

/// The wire form of `pendubot.Timing`.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct TimingPb {
    /// t, s.
    #[prost(double, tag = "1")]
    pub t: f64,
    /// Cycles in the window.
    #[prost(uint64, tag = "2")]
    pub cycles: u64,
    /// Overruns in the window.
    #[prost(uint64, tag = "3")]
    pub overruns: u64,
    /// Deadlines skipped in the window.
    #[prost(uint64, tag = "4")]
    pub skipped: u64,
    /// Log records dropped since the start.
    #[prost(uint64, tag = "5")]
    pub drops: u64,
    /// Wake-up latency, ns.
    #[prost(message, optional, tag = "6")]
    pub latency_ns: Option<StatsPb>,
    /// Compute time, ns.
    #[prost(message, optional, tag = "7")]
    pub compute_ns: Option<StatsPb>,
}

impl TimingPb {
    /// The message of `t`.
    pub fn from_record(t: &TimingSnapshot) -> Self {
        Self {
            t: t.t,
            cycles: t.cycles,
            overruns: t.overruns,
            skipped: t.skipped,
            drops: t.drops,
            latency_ns: Some(t.latency_ns.into()),
            compute_ns: Some(t.compute_ns.into()),
        }
    }

    /// The snapshot this message holds.
    pub fn record(&self) -> TimingSnapshot {
        TimingSnapshot {
            t: self.t,
            cycles: self.cycles,
            overruns: self.overruns,
            skipped: self.skipped,
            drops: self.drops,
            latency_ns: self.latency_ns.map(Stats::from).unwrap_or_default(),
            compute_ns: self.compute_ns.map(Stats::from).unwrap_or_default(),
        }
    }
}

fn field(name: &str, number: i32, ty: Type, repeated: bool) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.to_string()),
        number: Some(number),
        label: Some(if repeated {
            Label::Repeated
        } else {
            Label::Optional
        } as i32),
        r#type: Some(ty as i32),
        json_name: Some(name.to_string()),
        ..Default::default()
    }
}

fn message_field(name: &str, number: i32, type_name: &str) -> FieldDescriptorProto {
    FieldDescriptorProto {
        type_name: Some(type_name.to_string()),
        ..field(name, number, Type::Message, false)
    }
}

fn message(name: &str, fields: Vec<FieldDescriptorProto>) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.to_string()),
        field: fields,
        ..Default::default()
    }
}

/// `pendubot.proto` (proto3) as a `FileDescriptorSet`: the schema data of the three
/// `pendubot.*` channels. It matches the `prost` structs of this module field by field, but
/// for `State.t` (field 1), which the writer leaves out (see the module docs) and the schema
/// therefore does not list, so Foxglove shows no `t = 0`.
pub fn pendubot_descriptor_set() -> Vec<u8> {
    use Type::{Double, Float, Sint32, String as Str, Uint32, Uint64};
    let state = message(
        "State",
        vec![
            field("x_hat", 2, Float, true),
            field("phi_meas", 3, Float, true),
            field("u", 4, Float, false),
            field("q", 5, Sint32, false),
            field("p", 6, Uint32, false),
            field("tau", 7, Float, false),
            field("v_u", 8, Float, false),
            field("v_r", 9, Float, false),
            field("w_r", 10, Float, false),
        ],
    );
    let mode = message(
        "ModeChange",
        vec![
            field("t", 1, Double, false),
            field("from", 2, Sint32, false),
            field("to", 3, Sint32, false),
            field("p", 4, Uint32, false),
            field("reason", 5, Str, false),
        ],
    );
    let stats = message(
        "Stats",
        vec![
            field("min", 1, Uint64, false),
            field("p50", 2, Uint64, false),
            field("p99", 3, Uint64, false),
            field("max", 4, Uint64, false),
        ],
    );
    let timing = message(
        "Timing",
        vec![
            field("t", 1, Double, false),
            field("cycles", 2, Uint64, false),
            field("overruns", 3, Uint64, false),
            field("skipped", 4, Uint64, false),
            field("drops", 5, Uint64, false),
            message_field("latency_ns", 6, ".pendubot.Stats"),
            message_field("compute_ns", 7, ".pendubot.Stats"),
        ],
    );
    let event = message(
        "Event",
        vec![
            field("t", 1, Double, false),
            field("kind", 2, Str, false),
            field("from", 3, Str, false),
            field("to", 4, Str, false),
            field("command", 5, Str, false),
            field("source", 6, Str, false),
            field("detail", 7, Str, false),
            field("value", 8, Double, false),
        ],
    );
    let file = FileDescriptorProto {
        name: Some("pendubot.proto".to_string()),
        package: Some("pendubot".to_string()),
        message_type: vec![state, mode, stats, timing, event],
        syntax: Some("proto3".to_string()),
        ..Default::default()
    };
    FileDescriptorSet { file: vec![file] }.encode_to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_round_to_the_nearest_step_and_keep_nan() {
        let step = (-18f64).exp2();
        assert_eq!(f64::from(on_grid(3.0 * step + 0.4 * step, 18)), 3.0 * step);
        assert_eq!(f64::from(on_grid(-1.6 * step, 18)), -2.0 * step);
        assert!(on_grid(f64::NAN, 18).is_nan());
        assert_eq!(on_grid(f64::INFINITY, 18), f32::INFINITY);
        for v in [1.0e7, 3.3, -0.001_234_5, 5.0e-9] {
            let r = f64::from(significant(v, 12));
            assert!(((r - v) / v).abs() <= (-13f64).exp2(), "{v} -> {r}");
            assert_eq!(r.to_bits() & ((1u64 << (52 - 12)) - 1), 0, "{v}");
        }
        assert!(significant(f64::NAN, 12).is_nan());
        assert_eq!(significant(0.0, 12), 0.0);
    }

    #[test]
    fn the_descriptor_set_decodes_and_names_every_field_the_structs_write() {
        let fds = FileDescriptorSet::decode(pendubot_descriptor_set().as_slice()).unwrap();
        let file = &fds.file[0];
        assert_eq!(file.package(), "pendubot");
        let names: Vec<_> = file.message_type.iter().map(|m| m.name()).collect();
        assert_eq!(names, ["State", "ModeChange", "Stats", "Timing", "Event"]);
        // Every tag the State struct writes is described (t is left out: the log time).
        let pb = StatePb {
            t: 0.0,
            x_hat: vec![1.0; 4],
            phi_meas: vec![1.0; 2],
            u: 1.0,
            q: -3,
            p: 1,
            tau: 1.0,
            v_u: 1.0,
            v_r: 1.0,
            w_r: 1.0,
        };
        let bytes = pb.encode_to_vec();
        let mut tags = Vec::new();
        let mut buf = bytes.as_slice();
        while !buf.is_empty() {
            let (tag, wire) = prost::encoding::decode_key(&mut buf).unwrap();
            tags.push(tag as i32);
            prost::encoding::skip_field(wire, tag, &mut buf, Default::default()).unwrap();
        }
        let described: Vec<i32> = file.message_type[0]
            .field
            .iter()
            .map(|f| f.number())
            .collect();
        assert_eq!(tags, described);
    }
}

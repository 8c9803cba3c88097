//! Encoder counts to model angles and torque to DAC volts: the arithmetic both hardware
//! backends share.
//!
//! # The mapping (see also `docs/hardware.md`)
//!
//! A joint's counter is `counter_bits` wide. Each raw reading is decoded into the counter's
//! signed frame ([`CounterEncoding`]) and unwrapped across the counter's wrap by taking the
//! shortest step from the previous reading (so it must move less than half the counter range
//! between two reads). The first reading is unwrapped relative to `zero_offset_counts`. Then
//!
//! ```text
//! φ = sign · 2π · (counts − zero_offset_counts) / counts_per_rev + φ_rest
//! ```
//!
//! with `φ_rest = π` for joint 1 and `0` for joint 2: the offsets are recorded with the arm
//! hanging at rest, `A_r = (π, 0, 0, 0)` in the model's convention (φ1 from upright, φ2 relative
//! to link 1).
//!
//! Torque: `τ_sat = saturate(τ, torque_limit_nm)`, `V = clamp(τ_sat · torque_to_volts,
//! ±dac_range_v)`.
//!
//! # Real-time contract
//!
//! Everything here is plain integer and float arithmetic: no allocation, no panics.

use crate::DaqError;
use crate::config::{CounterEncoding, JointCalibration, MotorConfig};
use crate::saturate;
use std::f64::consts::{PI, TAU};

/// `v` wrapped into the signed range of a `bits`-bit counter, `[−2^(bits−1), 2^(bits−1))`.
#[inline]
pub fn wrap_counts(v: i64, bits: u32) -> i64 {
    let m = 1i64 << bits;
    let half = m >> 1;
    (v + half).rem_euclid(m) - half
}

impl CounterEncoding {
    /// Decodes the low `bits` bits of a raw counter value into the signed frame.
    #[inline]
    pub fn decode(self, raw: u32, bits: u32) -> i64 {
        let v = i64::from(raw) & ((1i64 << bits) - 1);
        match self {
            CounterEncoding::TwosComplement => wrap_counts(v, bits),
            CounterEncoding::OffsetBinary => v - (1i64 << (bits - 1)),
        }
    }
}

/// Which joint a [`JointScale`] measures; fixes the angle at rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Joint {
    /// Link 1: φ1 = π at rest.
    One,
    /// Link 2 relative to link 1: φ2 = 0 at rest.
    Two,
}

impl Joint {
    /// The model angle of this joint with the arm hanging at rest, rad.
    pub fn angle_at_rest(self) -> f64 {
        match self {
            Joint::One => PI,
            Joint::Two => 0.0,
        }
    }
}

/// One joint's encoder: decoding, unwrapping and scaling into the model angle.
#[derive(Debug, Clone)]
pub struct JointScale {
    cal: JointCalibration,
    joint: Joint,
    unwrapped: Option<i64>,
}

impl JointScale {
    /// A scale for `joint` with a validated calibration.
    pub fn new(joint: Joint, cal: JointCalibration) -> JointScale {
        JointScale {
            cal,
            joint,
            unwrapped: None,
        }
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &JointCalibration {
        &self.cal
    }

    /// Decodes a raw reading into the counter's signed frame (no unwrapping).
    #[inline]
    pub fn decode(&self, raw: u32) -> i64 {
        self.cal.counter_encoding.decode(raw, self.cal.counter_bits)
    }

    /// Takes a raw reading and returns the unwrapped count.
    #[inline]
    pub fn update(&mut self, raw: u32) -> i64 {
        let bits = self.cal.counter_bits;
        let decoded = self.decode(raw);
        let base = self.unwrapped.unwrap_or(self.cal.zero_offset_counts);
        let next = base + wrap_counts(decoded - base, bits);
        self.unwrapped = Some(next);
        next
    }

    /// The model angle of an unwrapped count, rad.
    #[inline]
    pub fn angle(&self, counts: i64) -> f64 {
        let d = (counts - self.cal.zero_offset_counts) as f64;
        f64::from(self.cal.sign) * TAU * d / f64::from(self.cal.counts_per_rev)
            + self.joint.angle_at_rest()
    }

    /// Takes a raw reading and returns the model angle, rad.
    #[inline]
    pub fn update_angle(&mut self, raw: u32) -> f64 {
        let c = self.update(raw);
        self.angle(c)
    }
}

/// Torque to DAC volts.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorScale {
    cfg: MotorConfig,
}

impl MotorScale {
    /// A scale with a validated motor table.
    pub fn new(cfg: MotorConfig) -> MotorScale {
        MotorScale { cfg }
    }

    /// The torque saturation, N·m.
    pub fn torque_limit_nm(&self) -> f64 {
        self.cfg.torque_limit_nm
    }

    /// The volts for a torque command: saturate, scale, clamp to the DAC range. A non-finite
    /// torque gives 0 V.
    #[inline]
    pub fn volts(&self, tau_nm: f64) -> f64 {
        let tau = saturate(tau_nm, self.cfg.torque_limit_nm);
        (tau * self.cfg.torque_to_volts).clamp(-self.cfg.dac_range_v, self.cfg.dac_range_v)
    }
}

/// Boards that can report raw encoder counts, for `pendubot board calibrate-zero`.
pub trait RawEncoders {
    /// Both joints' counts decoded into the counters' signed frames (not unwrapped), i.e. the
    /// values `zero_offset_counts` is written in.
    fn read_raw_counts(&mut self) -> Result<[i64; 2], DaqError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cal(bits: u32, enc: CounterEncoding, sign: i32, zero: i64) -> JointCalibration {
        JointCalibration {
            encoder_channel: 0,
            counts_per_rev: 4096,
            sign,
            zero_offset_counts: zero,
            counter_bits: bits,
            counter_encoding: enc,
        }
    }

    #[test]
    fn wrap_counts_maps_into_the_signed_range() {
        assert_eq!(wrap_counts(0x7f_ffff, 24), 0x7f_ffff);
        assert_eq!(wrap_counts(0x80_0000, 24), -0x80_0000);
        assert_eq!(wrap_counts(-1, 24), -1);
        assert_eq!(wrap_counts(1 << 32, 32), 0);
    }

    #[test]
    fn offset_binary_zero_is_half_range() {
        let e = CounterEncoding::OffsetBinary;
        assert_eq!(e.decode(0x80_0000, 24), 0);
        assert_eq!(e.decode(0x7f_ffff, 24), -1);
        assert_eq!(
            e.decode(0xff00_0000 | 0x80_0001, 24),
            1,
            "high bits are ignored"
        );
        assert_eq!(CounterEncoding::TwosComplement.decode(u32::MAX, 32), -1);
    }

    #[test]
    fn rest_reads_pi_and_zero() {
        let mut j1 = JointScale::new(Joint::One, cal(32, CounterEncoding::TwosComplement, 1, 100));
        let mut j2 = JointScale::new(Joint::Two, cal(32, CounterEncoding::TwosComplement, 1, -7));
        assert_eq!(j1.update_angle(100), PI);
        assert_eq!(j2.update_angle((-7i32) as u32), 0.0);
        // a quarter turn, with the sign
        assert!((j1.update_angle(100 + 1024) - 1.5 * PI).abs() < 1e-12);
        let mut jm = JointScale::new(Joint::Two, cal(32, CounterEncoding::TwosComplement, -1, 0));
        assert!((jm.update_angle(1024) + 0.5 * PI).abs() < 1e-12);
    }

    #[test]
    fn unwraps_across_a_24_bit_offset_binary_wrap() {
        // the counter sits just below its top with the arm at rest
        let top = (1u32 << 24) - 10;
        let zero = CounterEncoding::OffsetBinary.decode(top, 24);
        let mut j = JointScale::new(Joint::One, cal(24, CounterEncoding::OffsetBinary, 1, zero));
        assert_eq!(j.update_angle(top), PI);
        // +30 counts wraps the raw value to 20
        let a = j.update_angle(20);
        assert!((a - (PI + TAU * 30.0 / 4096.0)).abs() < 1e-12, "{a}");
        // and back down again
        assert!((j.update_angle(top - 4096) - (PI - TAU)).abs() < 1e-12);
    }

    #[test]
    fn unwraps_across_a_32_bit_wrap_and_keeps_counting_turns() {
        let start = i32::MAX as u32 - 5;
        let zero = i64::from(i32::MAX) - 5;
        let mut j = JointScale::new(
            Joint::Two,
            cal(32, CounterEncoding::TwosComplement, 1, zero),
        );
        assert_eq!(j.update_angle(start), 0.0);
        let mut raw = start;
        for _ in 0..10 {
            raw = raw.wrapping_add(2048); // half a turn per read is still unambiguous
            j.update(raw);
        }
        let c = j.update(raw);
        assert_eq!(c - zero, 20480);
        assert!((j.angle(c) - 5.0 * TAU).abs() < 1e-9);
    }

    #[test]
    fn first_reading_is_taken_nearest_the_offset() {
        // offset recorded near the top of the counter, the first reading just past the wrap
        let mut j = JointScale::new(
            Joint::One,
            cal(24, CounterEncoding::TwosComplement, 1, 0x7f_fff0),
        );
        let c = j.update(0x80_0010); // decodes to −0x7fFFF0
        assert_eq!(c - 0x7f_fff0, 0x20);
    }

    #[test]
    fn volts_saturate_then_clamp() {
        let m = MotorScale::new(MotorConfig {
            torque_to_volts: 2.0,
            dac_range_v: 3.0,
            torque_limit_nm: 1.0,
        });
        assert_eq!(m.volts(0.25), 0.5);
        assert_eq!(m.volts(5.0), 2.0, "saturated at 1 N·m first");
        assert_eq!(m.volts(-5.0), -2.0);
        assert_eq!(m.volts(f64::NAN), 0.0);
        let tight = MotorScale::new(MotorConfig {
            torque_to_volts: 10.0,
            dac_range_v: 3.0,
            torque_limit_nm: 1.0,
        });
        assert_eq!(tight.volts(0.9), 3.0, "then clamped to the DAC range");
    }
}

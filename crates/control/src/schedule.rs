//! The throws α_r→u, α_ur→r, α_ru→r (section III-C) as recorded schedules, played back as a
//! function of τ, the time since the throw began.
//!
//! A schedule holds the nominal trajectory of a throw recorded at `T_s` on the design model:
//! the input `u*(τ)`, the state `x*(τ)` and a time-varying LQR gain `K(τ)` from the backward
//! Riccati recursion along it. In a throw mode the law is, with `throw.tracking`:
//!
//! * `"tvlqr"` (the default): `u = u*(τ) − K(τ) (x̂ − x*(τ))`, angles of the difference wrapped;
//!   after the recording ends its last sample is held (the recordings end at the target node,
//!   where `K` is the node's LQR gain);
//! * `"open-loop"`: the paper's replay of `u*(τ)` alone, and 0 after the recording ends.
//!
//! The samples are loaded once at start; playback is an index and one dot product,
//! allocation-free. Units: rad, rad/s, N·m, s.

use nalgebra::RowVector4;
use pendubot_model::{State, delta};

/// How a throw mode turns its schedule into a torque (`throw.tracking`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Tracking {
    /// `u = u*(τ) − K(τ) (x̂ − x*(τ))`: the throw tracked in closed loop.
    #[default]
    Tvlqr,
    /// `u = u*(τ)`: the paper's open-loop schedule.
    OpenLoop,
}

impl Tracking {
    /// `"tvlqr"` or `"open-loop"`, as in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            Tracking::Tvlqr => "tvlqr",
            Tracking::OpenLoop => "open-loop",
        }
    }

    /// Parses the configuration's name.
    pub fn from_name(s: &str) -> Option<Tracking> {
        match s {
            "tvlqr" => Some(Tracking::Tvlqr),
            "open-loop" => Some(Tracking::OpenLoop),
            _ => None,
        }
    }
}

/// A recorded throw: `u*(τ)`, and for closed-loop tracking `x*(τ)` and `K(τ)`, one sample per
/// period `ts`.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// `u*`: the nominal torque, N·m, sample `k` applied on `[k T_s, (k+1) T_s)`.
    pub u: Vec<f64>,
    /// `x*`: the nominal state at the start of each period (empty: an open-loop recording).
    pub x: Vec<State>,
    /// `K(τ)`: the tracking gain of each period (empty with `x`).
    pub k: Vec<RowVector4<f64>>,
    /// The recording period, s (must equal the controller's `T_s`).
    pub ts: f64,
}

impl Schedule {
    /// An open-loop recording of `u` alone.
    pub fn open_loop(u: Vec<f64>, ts: f64) -> Schedule {
        Schedule {
            u,
            x: Vec::new(),
            k: Vec::new(),
            ts,
        }
    }

    /// The sample index of the period that starts at τ (None before the start).
    #[inline]
    fn index(&self, tau: f64) -> Option<usize> {
        let k = (tau / self.ts + 1e-6).floor();
        if k < 0.0 || k.is_nan() {
            return None;
        }
        Some(k as usize)
    }

    /// `α(τ) = u*(τ)`: the sample for the period that starts at τ, and 0 after the recording
    /// ends (the paper's open-loop playback).
    #[inline]
    pub fn at(&self, tau: f64) -> f64 {
        self.index(tau)
            .and_then(|k| self.u.get(k).copied())
            .unwrap_or(0.0)
    }

    /// Whether the schedule carries `x*` and `K` for closed-loop tracking.
    pub fn is_tracked(&self) -> bool {
        !self.x.is_empty() && self.x.len() == self.u.len() && self.k.len() == self.u.len()
    }

    /// `u*(τ) − K(τ) (x̂ − x*(τ))`, holding the last sample after the recording ends; the
    /// open-loop value when the schedule carries no trajectory.
    #[inline]
    pub fn tracked(&self, x_hat: &State, tau: f64) -> f64 {
        if !self.is_tracked() {
            return self.at(tau);
        }
        let last = self.u.len() - 1;
        let k = self.index(tau).map_or(0, |k| k.min(last));
        let d = delta(x_hat, &self.x[k]);
        self.u[k] - (self.k[k] * d)[0]
    }

    /// The law of a throw mode with `tracking`.
    #[inline]
    pub fn law(&self, x_hat: &State, tau: f64, tracking: Tracking) -> f64 {
        match tracking {
            Tracking::Tvlqr => self.tracked(x_hat, tau),
            Tracking::OpenLoop => self.at(tau),
        }
    }

    /// The duration of the recording, s.
    pub fn duration(&self) -> f64 {
        self.u.len() as f64 * self.ts
    }

    /// The largest |u*| in the recording, N·m.
    pub fn peak(&self) -> f64 {
        self.u.iter().fold(0.0, |m, v| m.max(v.abs()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plays_back_by_period_and_ends_at_zero() {
        let s = Schedule::open_loop(vec![1.0, 2.0, 3.0], 0.0005);
        assert_eq!(s.at(0.0), 1.0);
        assert_eq!(s.at(0.0005), 2.0);
        // τ accumulated by repeated addition lands just below the period boundary.
        let tau: f64 = (0..2).map(|_| 0.0005).sum();
        assert_eq!(s.at(tau), 3.0);
        assert_eq!(s.at(0.0015), 0.0);
        assert_eq!(s.at(-1.0), 0.0);
        assert!((s.duration() - 0.0015).abs() < 1e-15);
        assert_eq!(s.peak(), 3.0);
        assert!(!s.is_tracked());
        // Without x* and K, tracking falls back to the open-loop value.
        assert_eq!(s.tracked(&State::zeros(), 0.0005), 2.0);
    }

    #[test]
    fn tracking_corrects_the_wrapped_deviation_and_holds_the_last_sample() {
        let pi = std::f64::consts::PI;
        let s = Schedule {
            u: vec![1.0, 2.0],
            x: vec![
                State::new(pi, 0.0, 0.0, 0.0),
                State::new(0.0, 1.0, 0.0, 0.0),
            ],
            k: vec![
                RowVector4::new(10.0, 0.0, 0.0, 0.0),
                RowVector4::new(0.0, 2.0, 0.0, 0.0),
            ],
            ts: 0.0005,
        };
        assert!(s.is_tracked());
        // φ1 = −π + 0.1 is 0.1 past x* = π once wrapped: u = 1 − 10·0.1.
        let x = State::new(-pi + 0.1, 0.0, 0.0, 0.0);
        assert!((s.tracked(&x, 0.0) - 0.0).abs() < 1e-12);
        assert!((s.law(&x, 0.0, Tracking::OpenLoop) - 1.0).abs() < 1e-15);
        // After the end: the last sample, not zero.
        let x = State::new(0.0, 1.5, 0.0, 0.0);
        assert!((s.tracked(&x, 1.0) - (2.0 - 2.0 * 0.5)).abs() < 1e-12);
        assert_eq!(s.law(&x, 1.0, Tracking::OpenLoop), 0.0);
    }

    #[test]
    fn tracking_names_round_trip() {
        for t in [Tracking::Tvlqr, Tracking::OpenLoop] {
            assert_eq!(Tracking::from_name(t.name()), Some(t));
        }
        assert_eq!(Tracking::from_name("pid"), None);
        assert_eq!(Tracking::default(), Tracking::Tvlqr);
    }
}

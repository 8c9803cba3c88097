//! The open-loop excitation of section III-A: `u` uniformly distributed in `[u_min, u_max]`
//! (the paper: `[−1, 1]` N·m for 15 s), each draw held for `hold_s`.
//!
//! # Real-time contract
//!
//! [`Excitation::sample`] is called once per control period `T_s` from the real-time loop. It
//! allocates nothing (the generator state, a ChaCha8 block buffer, lives inline in the struct),
//! never blocks and never panics. The sequence depends only on the seed and the configuration,
//! so a run can be repeated exactly.
//!
//! # Why a hold
//!
//! A new draw every period (`hold = T_s` = 0.5 ms) is white up to 1 kHz, but the pendubot's
//! modes sit near 1–2 Hz (√61 and √111 rad/s at the equilibria, eq. 4): almost all of the
//! input power is filtered away by the inertia, the links barely move (under 1 rad/s), and
//! the energy terms of the regression drown in the encoder quantization. Holding each draw
//! for [`DEFAULT_HOLD_S`] = 100 ms puts the power below ~5 Hz (the first spectral null of
//! the hold is at 10 Hz), where the links answer with swings of 10–25 rad/s, while 150
//! independent draws remain in 15 s. The holds also give the identification long stretches
//! of smooth motion to estimate velocities in (`Windows::HoldCenters`). See
//! `docs/identification.md` for the measured effect of the hold on the identified θ.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use thiserror::Error;

/// The default hold of one draw, 100 ms (200 periods at `T_s` = 0.5 ms). See the module doc.
pub const DEFAULT_HOLD_S: f64 = 0.1;

/// The configuration of an [`Excitation`]. SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExcitationConfig {
    /// Lower bound of the torque, N·m.
    pub u_min: f64,
    /// Upper bound of the torque, N·m.
    pub u_max: f64,
    /// How long each draw is held, s (rounded to a whole number of periods, at least one).
    pub hold_s: f64,
    /// Length of the excitation, s; afterwards [`Excitation::sample`] returns 0.
    pub duration_s: f64,
    /// The control period `T_s`, s.
    pub ts: f64,
}

impl ExcitationConfig {
    /// The paper's excitation: `[−1, 1]` N·m for 15 s at `T_s` = 0.5 ms, with
    /// [`DEFAULT_HOLD_S`].
    pub const PAPER: ExcitationConfig = ExcitationConfig {
        u_min: -1.0,
        u_max: 1.0,
        hold_s: DEFAULT_HOLD_S,
        duration_s: 15.0,
        ts: pendubot_model::TS_PAPER,
    };
}

impl Default for ExcitationConfig {
    fn default() -> Self {
        ExcitationConfig::PAPER
    }
}

/// A bad [`ExcitationConfig`]: names the field and quotes the value.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ExcitationError {
    /// A field is not finite, or out of its range.
    #[error("invalid excitation setting `{field}` = {value}: {why}")]
    Invalid {
        field: &'static str,
        value: f64,
        why: &'static str,
    },
}

/// A seeded, piecewise-constant, uniformly distributed torque signal (section III-A).
#[derive(Debug, Clone)]
pub struct Excitation {
    rng: ChaCha8Rng,
    u_min: f64,
    span: f64,
    hold_ticks: u64,
    total_ticks: u64,
    tick: u64,
    current: f64,
}

impl Excitation {
    /// A generator for `config`, deterministic for `seed`.
    pub fn new(config: &ExcitationConfig, seed: u64) -> Result<Excitation, ExcitationError> {
        let invalid = |field, value, why| Err(ExcitationError::Invalid { field, value, why });
        let c = config;
        if !c.u_min.is_finite() {
            return invalid("u_min", c.u_min, "must be finite");
        }
        if !c.u_max.is_finite() || c.u_max < c.u_min {
            return invalid("u_max", c.u_max, "must be finite and at least u_min");
        }
        if !(c.ts.is_finite() && c.ts > 0.0) {
            return invalid("ts", c.ts, "must be positive");
        }
        if !(c.hold_s.is_finite() && c.hold_s >= 0.0) {
            return invalid("hold_s", c.hold_s, "must be non-negative");
        }
        if !(c.duration_s.is_finite() && c.duration_s >= 0.0) {
            return invalid("duration_s", c.duration_s, "must be non-negative");
        }
        let periods = |s: f64| (s / c.ts).round();
        if periods(c.hold_s) > 1e15 || periods(c.duration_s) > 1e15 {
            return invalid("duration_s", c.duration_s, "too many periods");
        }
        // Both are below 1e15 and non-negative, so the casts are exact.
        let hold_ticks = (periods(c.hold_s) as u64).max(1);
        let total_ticks = periods(c.duration_s) as u64;
        Ok(Excitation {
            rng: ChaCha8Rng::seed_from_u64(seed),
            u_min: c.u_min,
            span: c.u_max - c.u_min,
            hold_ticks,
            total_ticks,
            tick: 0,
            current: 0.0,
        })
    }

    /// The torque for the next period, N·m: a new uniform draw every `hold` periods, and 0 once
    /// the duration is over. Call exactly once per period.
    #[inline]
    pub fn sample(&mut self) -> f64 {
        if self.tick >= self.total_ticks {
            return 0.0;
        }
        if self.tick.is_multiple_of(self.hold_ticks) {
            // 53 random bits give a uniform double in [0, 1).
            let unit = (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
            self.current = self.u_min + self.span * unit;
        }
        self.tick += 1;
        self.current
    }

    /// Whether the whole duration has been played.
    pub fn is_finished(&self) -> bool {
        self.tick >= self.total_ticks
    }

    /// The number of periods of the whole signal.
    pub fn len_periods(&self) -> u64 {
        self.total_ticks
    }

    /// The hold of one draw in periods.
    pub fn hold_periods(&self) -> u64 {
        self.hold_ticks
    }
}

impl Iterator for Excitation {
    type Item = f64;

    /// The samples of the signal, `None` once the duration is over.
    fn next(&mut self) -> Option<f64> {
        if self.is_finished() {
            None
        } else {
            Some(self.sample())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_signal_other_seed_other_signal() {
        let c = ExcitationConfig::PAPER;
        let a: Vec<f64> = Excitation::new(&c, 7).unwrap().collect();
        let b: Vec<f64> = Excitation::new(&c, 7).unwrap().collect();
        let d: Vec<f64> = Excitation::new(&c, 8).unwrap().collect();
        assert_eq!(a.len(), 30_000);
        assert_eq!(a, b);
        assert_ne!(a, d);
    }

    #[test]
    fn the_sequence_for_a_seed_is_pinned() {
        // Golden values: a dependency update that changed the stream would make recorded
        // experiments unrepeatable, so it must fail here first.
        let c = ExcitationConfig {
            hold_s: 0.0,
            ..ExcitationConfig::PAPER
        };
        let u: Vec<f64> = Excitation::new(&c, 42).unwrap().take(3).collect();
        assert_eq!(u, GOLDEN);
    }

    const GOLDEN: [f64; 3] = [0.36379238461334285, 0.900550815344968, -0.1449671942869606];

    #[test]
    fn draws_are_held_and_uniform_in_the_bounds() {
        let c = ExcitationConfig {
            u_min: -1.0,
            u_max: 3.0,
            hold_s: 0.01,
            duration_s: 200.0,
            ts: 0.0005,
        };
        let e = Excitation::new(&c, 1).unwrap();
        assert_eq!(e.hold_periods(), 20);
        let u: Vec<f64> = e.collect();
        for (k, w) in u.windows(2).enumerate() {
            if (k + 1) % 20 != 0 {
                assert_eq!(w[0], w[1], "changed inside a hold at {k}");
            }
        }
        let draws: Vec<f64> = u.iter().step_by(20).copied().collect();
        assert_eq!(draws.len(), 20_000);
        assert!(draws.iter().all(|&x| (-1.0..3.0).contains(&x)));
        // Distinct successive draws (a stuck generator would fail).
        assert!(draws.windows(2).filter(|w| w[0] == w[1]).count() < 3);
        // Mean 1 and variance 16/12 of U(−1, 3), within ~5 standard errors; and each quarter
        // of the interval holds about a quarter of the draws.
        let n = draws.len() as f64;
        let mean = draws.iter().sum::<f64>() / n;
        let var = draws.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!(
            (mean - 1.0).abs() < 5.0 * (16.0_f64 / 12.0 / n).sqrt(),
            "mean {mean}"
        );
        assert!((var - 16.0 / 12.0).abs() < 0.05, "variance {var}");
        for q in 0..4 {
            let lo = -1.0 + f64::from(q);
            let share = draws.iter().filter(|&&x| x >= lo && x < lo + 1.0).count() as f64 / n;
            assert!((share - 0.25).abs() < 0.02, "quarter {q}: {share}");
        }
    }

    #[test]
    fn returns_zero_after_the_duration() {
        let c = ExcitationConfig {
            duration_s: 0.01,
            ..ExcitationConfig::PAPER
        };
        let mut e = Excitation::new(&c, 3).unwrap();
        assert_eq!(e.len_periods(), 20);
        let first = e.sample();
        assert!(first != 0.0);
        for _ in 1..20 {
            assert_eq!(e.sample(), first);
        }
        assert!(e.is_finished());
        assert_eq!(e.sample(), 0.0);
        assert_eq!(e.next(), None);
    }

    #[test]
    fn zero_hold_means_a_draw_every_period() {
        let c = ExcitationConfig {
            hold_s: 0.0,
            duration_s: 0.05,
            ..ExcitationConfig::PAPER
        };
        let u: Vec<f64> = Excitation::new(&c, 5).unwrap().collect();
        assert!(u.windows(2).all(|w| w[0] != w[1]));
    }

    #[test]
    fn bad_settings_are_named() {
        let bad = [
            (
                "u_min",
                ExcitationConfig {
                    u_min: f64::NAN,
                    ..ExcitationConfig::PAPER
                },
            ),
            (
                "u_max",
                ExcitationConfig {
                    u_max: -2.0,
                    ..ExcitationConfig::PAPER
                },
            ),
            (
                "ts",
                ExcitationConfig {
                    ts: 0.0,
                    ..ExcitationConfig::PAPER
                },
            ),
            (
                "hold_s",
                ExcitationConfig {
                    hold_s: -1.0,
                    ..ExcitationConfig::PAPER
                },
            ),
            (
                "duration_s",
                ExcitationConfig {
                    duration_s: f64::INFINITY,
                    ..ExcitationConfig::PAPER
                },
            ),
        ];
        for (name, c) in bad {
            match Excitation::new(&c, 0) {
                Err(ExcitationError::Invalid { field, .. }) => assert_eq!(field, name),
                Ok(_) => panic!("{name}: accepted"),
            }
        }
    }
}

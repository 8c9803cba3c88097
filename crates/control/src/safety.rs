//! The latching [`SafetyMonitor`] the control loop calls once per period, after reading the
//! board and updating the observer.
//!
//! It trips on, in this order of checking:
//!
//! * a measured angle that moved more in one period than the joint can physically move,
//!   `|Δφ| > max_joint_speed_rad_s · T_s` (a miscounting encoder, a loose connector);
//! * a non-finite component of the estimated state `x̂ = [φ1, φ̇1, φ2, φ̇2]`;
//! * an estimated joint speed `|φ̇i| > speed_limit_rad_s`.
//!
//! Once tripped it stays tripped: every later call returns the first fault. Only a new monitor
//! (a restart) clears it. The loop's answer to a fault is `board.safe_stop()`.
//!
//! # Real-time contract
//!
//! [`check`](SafetyMonitor::check) does not allocate, block or panic.
//!
//! The monitor knows nothing of boards: it is given the measured angles `[φ1, φ2]` as plain
//! values (a board's `Angles` converts into them). A board I/O error is the loop's to handle
//! (it stops safely on it without asking the monitor).

use pendubot_model::{ConfigError, State, wrap_angle};
use serde::Deserialize;
use std::fmt;

/// `[safety]`: the limits of the monitor.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// The fastest either joint can physically move, rad/s; bounds the change of a measured
    /// angle between two reads.
    pub max_joint_speed_rad_s: f64,
    /// The estimated speed above which the controller is considered lost, rad/s.
    pub speed_limit_rad_s: f64,
}

impl SafetyConfig {
    /// Checks both limits are finite and positive, and the speed limit is below the physical
    /// maximum.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (key, v) in [
            ("safety.max_joint_speed_rad_s", self.max_joint_speed_rad_s),
            ("safety.speed_limit_rad_s", self.speed_limit_rad_s),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(ConfigError::at_key(
                    key,
                    format!("must be finite and positive, got {v}"),
                ));
            }
        }
        if self.speed_limit_rad_s > self.max_joint_speed_rad_s {
            return Err(ConfigError::at_key(
                "safety.speed_limit_rad_s",
                format!(
                    "{} is above safety.max_joint_speed_rad_s = {}",
                    self.speed_limit_rad_s, self.max_joint_speed_rad_s
                ),
            ));
        }
        Ok(())
    }
}

/// Why the monitor tripped.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultCause {
    /// A measured angle changed by `delta_rad` in one period, more than `max_rad`.
    EncoderJump {
        /// 1 or 2.
        joint: u8,
        /// The change in one period, rad.
        delta_rad: f64,
        /// The physically possible change, rad.
        max_rad: f64,
    },
    /// Component `index` of the estimated state is not finite.
    NonFiniteEstimate {
        /// 0..4, in the order `[φ1, φ̇1, φ2, φ̇2]`.
        index: usize,
    },
    /// The estimated speed of `joint` exceeds the limit.
    OverSpeed {
        /// 1 or 2.
        joint: u8,
        /// The estimated speed, rad/s.
        speed_rad_s: f64,
        /// The limit, rad/s.
        limit_rad_s: f64,
    },
}

/// A latched fault: its cause and the period (count of [`SafetyMonitor::check`] calls) it
/// tripped in.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// What tripped.
    pub cause: FaultCause,
    /// The period index, counted from 0 at the first check.
    pub period: u64,
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.cause {
            FaultCause::EncoderJump {
                joint,
                delta_rad,
                max_rad,
            } => write!(
                f,
                "encoder of joint {joint} jumped by {delta_rad:.4} rad in one period (at most {max_rad:.4} rad is possible)"
            ),
            FaultCause::NonFiniteEstimate { index } => {
                write!(f, "estimated state component {index} is not finite")
            }
            FaultCause::OverSpeed {
                joint,
                speed_rad_s,
                limit_rad_s,
            } => write!(
                f,
                "joint {joint} estimated at {speed_rad_s:.2} rad/s, above the limit {limit_rad_s:.2} rad/s"
            ),
        }?;
        write!(f, " (period {})", self.period)
    }
}

impl std::error::Error for Fault {}

/// The latching monitor. See the module docs.
#[derive(Debug, Clone)]
pub struct SafetyMonitor {
    max_step_rad: f64,
    speed_limit_rad_s: f64,
    last: Option<[f64; 2]>,
    period: u64,
    fault: Option<Fault>,
}

impl SafetyMonitor {
    /// A monitor for the control period `period_s`.
    pub fn new(cfg: &SafetyConfig, period_s: f64) -> Result<SafetyMonitor, ConfigError> {
        cfg.validate()?;
        if !period_s.is_finite() || period_s <= 0.0 {
            return Err(ConfigError::at_key(
                "rt.period_us",
                format!("must be positive, got {period_s} s"),
            ));
        }
        Ok(SafetyMonitor {
            max_step_rad: cfg.max_joint_speed_rad_s * period_s,
            speed_limit_rad_s: cfg.speed_limit_rad_s,
            last: None,
            period: 0,
            fault: None,
        })
    }

    /// Checks one period's measured angles `[φ1, φ2]` and estimate. `Ok` while healthy; the
    /// (first) fault once tripped.
    pub fn check(&mut self, measured: [f64; 2], estimate: &State) -> Result<(), &Fault> {
        let period = self.period;
        self.period += 1;
        if self.fault.is_none()
            && let Some(cause) = self.find(measured, estimate)
        {
            self.fault = Some(Fault { cause, period });
        }
        self.last = Some(measured);
        match &self.fault {
            Some(f) => Err(f),
            None => Ok(()),
        }
    }

    /// Forgets the last measurement (the loop did not drive the motor: disarmed, faulted), so
    /// the first check after arming compares nothing stale; a fault stays latched.
    pub fn forget(&mut self) {
        self.last = None;
    }

    /// Clears the latched fault and the last measurement (the daemon's `reset`).
    pub fn reset(&mut self) {
        self.fault = None;
        self.last = None;
    }

    fn find(&self, m: [f64; 2], x: &State) -> Option<FaultCause> {
        if let Some(last) = self.last {
            for (joint, now, before) in [(1u8, m[0], last[0]), (2, m[1], last[1])] {
                let d = wrap_angle(now - before);
                // A NaN reading trips too.
                if d.is_nan() || d.abs() > self.max_step_rad {
                    return Some(FaultCause::EncoderJump {
                        joint,
                        delta_rad: d,
                        max_rad: self.max_step_rad,
                    });
                }
            }
        } else if !(m[0].is_finite() && m[1].is_finite()) {
            return Some(FaultCause::EncoderJump {
                joint: if m[0].is_finite() { 2 } else { 1 },
                delta_rad: f64::NAN,
                max_rad: self.max_step_rad,
            });
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Some(FaultCause::NonFiniteEstimate { index });
        }
        for (joint, speed) in [(1u8, x[1]), (2, x[3])] {
            if speed.abs() > self.speed_limit_rad_s {
                return Some(FaultCause::OverSpeed {
                    joint,
                    speed_rad_s: speed,
                    limit_rad_s: self.speed_limit_rad_s,
                });
            }
        }
        None
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<&Fault> {
        self.fault.as_ref()
    }

    /// Whether the monitor has tripped.
    pub fn is_faulted(&self) -> bool {
        self.fault.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TS: f64 = 0.0005;

    fn monitor() -> SafetyMonitor {
        let cfg = SafetyConfig {
            max_joint_speed_rad_s: 60.0,
            speed_limit_rad_s: 40.0,
        };
        SafetyMonitor::new(&cfg, TS).unwrap()
    }

    fn a(phi1: f64, phi2: f64) -> [f64; 2] {
        [phi1, phi2]
    }

    fn x(v: [f64; 4]) -> State {
        State::from(v)
    }

    #[test]
    fn healthy_motion_passes_including_across_the_angle_wrap() {
        let mut m = monitor();
        let step = 0.9 * 60.0 * TS;
        let mut phi = 3.1;
        for _ in 0..100 {
            m.check(a(wrap_angle(phi), 0.0), &x([phi, 54.0 * 0.5, 0.0, 0.0]))
                .unwrap();
            phi += step;
        }
        assert!(!m.is_faulted());
    }

    #[test]
    fn an_encoder_jump_trips_and_names_the_joint() {
        let mut m = monitor();
        m.check(a(0.0, 0.0), &x([0.0; 4])).unwrap();
        m.check(a(0.0, 0.0), &x([0.0; 4])).unwrap();
        let f = m.check(a(0.0, 0.05), &x([0.0; 4])).unwrap_err().clone();
        assert_eq!(f.period, 2);
        match f.cause {
            FaultCause::EncoderJump {
                joint,
                delta_rad,
                max_rad,
            } => {
                assert_eq!(joint, 2);
                assert!((delta_rad - 0.05).abs() < 1e-12);
                assert!((max_rad - 0.03).abs() < 1e-12);
            }
            c => panic!("wrong cause {c:?}"),
        }
        assert!(f.to_string().contains("joint 2"), "{f}");
    }

    #[test]
    fn the_fault_latches_and_keeps_its_first_cause() {
        let mut m = monitor();
        m.check(a(0.0, 0.0), &x([0.0; 4])).unwrap();
        let first = m
            .check(a(0.0, 0.0), &x([0.0, 41.0, 0.0, 0.0]))
            .unwrap_err()
            .clone();
        assert!(matches!(
            first.cause,
            FaultCause::OverSpeed { joint: 1, .. }
        ));
        // everything healthy again: still faulted, same fault
        for _ in 0..10 {
            assert_eq!(m.check(a(0.0, 0.0), &x([0.0; 4])).unwrap_err(), &first);
        }
        assert_eq!(m.fault(), Some(&first));
    }

    #[test]
    fn a_non_finite_estimate_trips() {
        let mut m = monitor();
        let f = m
            .check(a(0.0, 0.0), &x([0.0, 0.0, f64::NAN, 0.0]))
            .unwrap_err();
        assert_eq!(f.cause, FaultCause::NonFiniteEstimate { index: 2 });
        let mut m = monitor();
        m.check(a(0.0, 0.0), &x([0.0; 4])).unwrap();
        assert!(matches!(
            m.check(a(f64::NAN, 0.0), &x([0.0; 4])).unwrap_err().cause,
            FaultCause::EncoderJump { joint: 1, .. }
        ));
    }

    #[test]
    fn limits_are_validated_by_key() {
        let bad = SafetyConfig {
            max_joint_speed_rad_s: 10.0,
            speed_limit_rad_s: 20.0,
        };
        assert_eq!(
            bad.validate().unwrap_err().key.as_deref(),
            Some("safety.speed_limit_rad_s")
        );
        let bad = SafetyConfig {
            max_joint_speed_rad_s: f64::INFINITY,
            speed_limit_rad_s: 20.0,
        };
        assert_eq!(
            bad.validate().unwrap_err().key.as_deref(),
            Some("safety.max_joint_speed_rad_s")
        );
        // Without the file, the message still names the key and quotes the value.
        let e = SafetyMonitor::new(
            &SafetyConfig {
                max_joint_speed_rad_s: 60.0,
                speed_limit_rad_s: 40.0,
            },
            0.0,
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "key `rt.period_us`: must be positive, got 0 s"
        );
    }
}

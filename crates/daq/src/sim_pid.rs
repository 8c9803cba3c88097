//! The reset law of the ICRA 2025 knock-down protocol (`double_pendulum`'s
//! `GlobalPolicyTestingControllerV2` with its `PointPIDController`), for the simulated board's
//! scripted resets ([`crate::sim::Reset`]): a PID on both joints toward the target angles plus
//! gravity compensation, sampled at the protocol's 500 Hz and held in between.
//!
//! As the protocol's code has it: the angle errors are not wrapped (`modulo_angles=False`),
//! the integral and the last error are kept over the whole episode (the error list is never
//! cleared between resets), the derivative starts from the third sample, the integral and the
//! derivative use `dt = 0.001` s although the samples are 2 ms apart, the PID output is
//! clipped to the torque limit, the gravity torque added, and the sum clipped again by the
//! plant's limit on each joint. Angles are converted to the protocol's (φ1 from upright here,
//! `q1 = φ1 − π` from hanging there; same orientation).
//!
//! Simulator only; called from the board's read, allocation-free.

use nalgebra::Vector2;
use pendubot_model::{State, Theta};

/// The knock-down protocol's PID reset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidReset {
    /// `Kp`, N·m/rad (10).
    pub kp: f64,
    /// `Ki`, N·m/(rad·s) (0.1).
    pub ki: f64,
    /// `Kd`, N·m·s/rad (1.0).
    pub kd: f64,
    /// The `dt` of its integral and derivative, s (0.001).
    pub dt_s: f64,
    /// Its sampling period, s (0.002: the protocol's simulation step).
    pub sample_s: f64,
    /// The clip of the PID output and of the sum on each joint, N·m (6).
    pub limit_nm: f64,
}

impl PidReset {
    /// The values of `leaderboard/pendubot/simulation_v3` (kp 10, ki 0.1, kd 1, dt 0.001,
    /// 500 Hz, 6 N·m on both joints).
    pub const ICRA2025: PidReset = PidReset {
        kp: 10.0,
        ki: 0.1,
        kd: 1.0,
        dt_s: 0.001,
        sample_s: 0.002,
        limit_nm: 6.0,
    };
}

/// How a scripted reset drives the plant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ResetLaw {
    /// This project's: a critically damped PD shaped by the true plant's `N(φ)`, plus
    /// gravity, evaluated in every RK4 substep ([`crate::sim::RESET_OMEGA_RAD_S`]).
    #[default]
    Pd,
    /// The knock-down protocol's PID, sampled and held.
    Pid(PidReset),
}

/// The PID's memory over an episode.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct PidState {
    /// Samples taken (the derivative starts at the third).
    pub(crate) samples: u64,
    /// The sum of the errors, rad.
    pub(crate) sum: [f64; 2],
    /// The last error, rad.
    pub(crate) last: [f64; 2],
    /// The torque held until the next sample, N·m per joint.
    pub(crate) held: Vector2<f64>,
}

impl PidState {
    /// One sample at the true state `x` toward `target` (model convention, not wrapped):
    /// the joint torques to hold.
    pub(crate) fn sample(
        &mut self,
        pid: &PidReset,
        plant: &Theta,
        x: &State,
        target: [f64; 2],
    ) -> Vector2<f64> {
        let e = [target[0] - x[0], target[1] - x[2]];
        self.samples += 1;
        let mut u = Vector2::zeros();
        for i in 0..2 {
            self.sum[i] += e[i];
            let d = if self.samples > 2 {
                pid.kd * (e[i] - self.last[i]) / pid.dt_s
            } else {
                0.0
            };
            let v = pid.kp * e[i] + pid.ki * self.sum[i] * pid.dt_s + d;
            u[i] = v.clamp(-pid.limit_nm, pid.limit_nm);
        }
        self.last = e;
        // Gravity compensation: −G of the protocol is P(φ) of eq. (1) here.
        let g = plant.p(x[0], x[2]);
        self.held = (u + g).map(|v| v.clamp(-pid.limit_nm, pid.limit_nm));
        self.held
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pid_keeps_its_memory_starts_its_derivative_late_and_clips() {
        let pid = PidReset::ICRA2025;
        let th = Theta::PAPER;
        let mut s = PidState::default();
        // At rest (φ1 = π: no gravity torque) toward a target 0.1 rad away on joint 2.
        let x = State::new(std::f64::consts::PI, 0.0, 0.0, 0.0);
        let u1 = s.sample(&pid, &th, &x, [std::f64::consts::PI, 0.1]);
        assert!((u1[1] - (1.0 + 0.1 * 0.1 * 0.001)).abs() < 1e-9, "{u1}");
        let u2 = s.sample(&pid, &th, &x, [std::f64::consts::PI, 0.1]);
        assert!((u2[1] - (1.0 + 0.1 * 0.2 * 0.001)).abs() < 1e-9);
        // The third sample differentiates: a jump of the target by 0.001 rad adds 1 N·m.
        let u3 = s.sample(&pid, &th, &x, [std::f64::consts::PI, 0.101]);
        assert!(
            (u3[1] - (1.01 + 0.1 * 0.301 * 0.001 + 1.0)).abs() < 1e-9,
            "{u3}"
        );
        // Far away: clipped. Errors are not wrapped: 2π away is not zero.
        let u = s.sample(&pid, &th, &x, [std::f64::consts::PI, std::f64::consts::TAU]);
        assert_eq!(u[1], 6.0);
    }
}

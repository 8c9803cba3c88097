//! The low-pass of the laws' velocity input (issue 19, not in the paper): the velocities of the
//! estimate x̂ the supervisor, the laws and the planner read are filtered, and the filter's lag
//! is covered by the model and by an estimate of what the model misses:
//!
//! `v̄' = a(x̄, u) + d̂ + 2ω (v − v̄)`, `d̂' = ω² (v − v̄)`, with `ω = 1 / T_f`,
//!
//! where `v` are the estimate's velocities, `a` the model's accelerations at the estimate's
//! angles and the filtered velocities, and `d̂` the unmodelled acceleration (a model error, a
//! torque pulse), so that neither a model error nor a slow disturbance leaves a lag: the error
//! dynamics are a critically damped pair at `−ω`. The angles pass unchanged. Noise on the
//! velocity estimate (a rig's, or the benchmark's) is cut to a fraction of its σ.
//!
//! A knock (a torque pulse of some 0.1 s) moves the velocities faster than `d̂` follows at
//! `ω`; noise averages out, a knock does not. So `ω` widens with the residual `v − v̄`
//! low-passed over [`RESIDUAL_WINDOW_S`]: `ω = max(1, |r̄| / R) / T_f` with
//! `R =` [`RESIDUAL_REF_RAD_S`], about the σ that the benchmark's largest noise (0.5 rad/s held
//! 2 ms) leaves in `r̄`, up to [`MAX_WIDENING`] times. R was chosen by measurement
//! (docs/deviations.md): 0.5 cost knocks and model cases, 0.1 the largest noise.
//!
//! Allocation-free.

use pendubot_model::{State, Theta};

/// The time constant of the residual's low-pass, s.
pub const RESIDUAL_WINDOW_S: f64 = 0.01;

/// The low-passed residual at which the bandwidth starts to widen, rad/s.
pub const RESIDUAL_REF_RAD_S: f64 = 0.15;

/// The most the bandwidth widens.
pub const MAX_WIDENING: f64 = 10.0;

/// The filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityFilter {
    /// `T_f`, s; 0 passes the estimate unchanged.
    pub time_constant_s: f64,
    v: [f64; 2],
    d: [f64; 2],
    r: [f64; 2],
    started: bool,
}

impl VelocityFilter {
    /// A filter of time constant `time_constant_s` (0: off).
    pub fn new(time_constant_s: f64) -> VelocityFilter {
        VelocityFilter {
            time_constant_s,
            v: [0.0; 2],
            d: [0.0; 2],
            r: [0.0; 2],
            started: false,
        }
    }

    /// The next period starts the filter at the estimate it gets.
    pub fn reset(&mut self) {
        self.started = false;
    }

    /// The estimate `x` at the end of a period of `ts` over which `u` was applied, filtered.
    #[inline]
    pub fn step(&mut self, theta: &Theta, x: &State, u: f64, ts: f64) -> State {
        if self.time_constant_s <= 0.0 {
            return *x;
        }
        let finite = self
            .v
            .iter()
            .chain(&self.d)
            .chain(&self.r)
            .all(|v| v.is_finite());
        if !self.started || !finite {
            self.started = true;
            self.v = [x[1], x[3]];
            self.d = [0.0; 2];
            self.r = [0.0; 2];
            return *x;
        }
        // The model's accelerations at the previous filtered velocities and the new angles
        // (the angles moved by the velocities over the period: a half-period's difference).
        let prev = State::new(x[0], self.v[0], x[2], self.v[1]);
        let a = theta.f(&prev, u);
        let gamma = (ts / RESIDUAL_WINDOW_S).min(1.0);
        for (j, i) in [(0usize, 1usize), (1, 3)] {
            let r = x[i] - self.v[j];
            self.r[j] += gamma * (r - self.r[j]);
            let widen = (self.r[j].abs() / RESIDUAL_REF_RAD_S).clamp(1.0, MAX_WIDENING);
            let w = widen / self.time_constant_s;
            self.v[j] += ts * (a[i] + self.d[j] + 2.0 * w * r);
            self.d[j] += ts * w * w * r;
        }
        State::new(x[0], self.v[0], x[2], self.v[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use pendubot_model::integrate;

    /// The RMS velocity error of `filter`'s output against the truth of a swinging arm whose
    /// velocity estimate carries noise of σ = `sigma` rad/s held 4 periods, the true plant
    /// `truth`, the filter's model the paper's; and that of a plain first-order low-pass of the
    /// same time constant.
    fn rms(filter: &mut VelocityFilter, truth: &Theta, sigma: f64) -> (f64, f64) {
        let th = Theta::PAPER;
        let ts = 0.0005;
        let mut rng = fastrand::Rng::with_seed(3);
        let mut x = State::new(1.0, 0.0, -0.5, 0.0);
        let (mut sum, mut n, mut dv) = (0.0, 0, [0.0; 2]);
        let (mut plain, mut plain_sum) = ([x[1], x[3]], 0.0);
        let alpha = ts / (filter.time_constant_s + ts);
        let mut u = 0.0;
        for k in 0..6000 {
            x = integrate(truth, &x, u, Vector2::zeros(), ts, 4);
            if k % 4 == 0 {
                let mut g = || {
                    let (a, b) = (rng.f64().max(1e-12), rng.f64());
                    (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
                };
                dv = [sigma * g(), sigma * g()];
            }
            let noisy = x + State::new(0.0, dv[0], 0.0, dv[1]);
            let out = filter.step(&th, &noisy, u, ts);
            assert_eq!((out[0], out[2]), (x[0], x[2]));
            plain[0] += alpha * (noisy[1] - plain[0]);
            plain[1] += alpha * (noisy[3] - plain[1]);
            if k > 1000 {
                sum += (out[1] - x[1]).powi(2) + (out[3] - x[3]).powi(2);
                plain_sum += (plain[0] - x[1]).powi(2) + (plain[1] - x[3]).powi(2);
                n += 2;
            }
            u = 0.5 * (k as f64 * 0.003).sin() + if k > 3000 { 0.3 } else { 0.0 };
        }
        let n = f64::from(n);
        ((sum / n).sqrt(), (plain_sum / n).sqrt())
    }

    #[test]
    fn cuts_velocity_noise_without_lagging_the_motion() {
        let paper = Theta::PAPER;
        let (off, _) = rms(&mut VelocityFilter::new(0.0), &paper, 0.5);
        let (on, _) = rms(&mut VelocityFilter::new(0.05), &paper, 0.5);
        assert!(off > 0.4, "unfiltered {off}");
        assert!(on < 0.4 * off, "filtered {on} against {off}");
        // A plant 20 % off the model, no noise: the model and the estimated unmodelled
        // acceleration cover most of the lag a plain low-pass of the same time constant has.
        let mut off_model = paper;
        off_model.theta1 *= 1.2;
        off_model.theta4 *= 0.8;
        let (lag, plain_lag) = rms(&mut VelocityFilter::new(0.05), &off_model, 0.0);
        assert!(
            lag < 0.25 * plain_lag,
            "lag on a plant off the model: {lag} against {plain_lag}"
        );
    }
}

//! The nonlinear observer of section III-E: `x̂' = f(x̂, u) + L (y − ŷ)`, with `y = [φ1, φ2]`
//! measured, `ŷ = [x̂1, x̂3]`, and the output error wrapped into `[−π, π)`.
//!
//! Discretization: one RK4 step per period, with `u` held over the step (it was) and `y`
//! interpolated linearly between the previous sample and the newest one (read just before the
//! controller runs), so the estimate used at period `k` already reflects `y_k` and the
//! correction term carries no half-period lag. Allocation-free.

use nalgebra::{SMatrix, Vector2};
use pendubot_model::{State, Theta, wrap_angle, wrap_state};

/// The observer gain `L` (4×2).
pub type ObserverGain = SMatrix<f64, 4, 2>;

/// `L` from its rows as the gains file writes them (`observer.l = [[l11, l12], …, [l41, l42]]`).
pub fn gain_from_rows(rows: &[[f64; 2]; 4]) -> ObserverGain {
    ObserverGain::from_fn(|i, j| rows[i][j])
}

/// The rows of `L`, as the gains file writes them.
pub fn gain_rows(l: &ObserverGain) -> [[f64; 2]; 4] {
    std::array::from_fn(|i| [l[(i, 0)], l[(i, 1)]])
}

/// The paper's observer gain (section III-E), as rows.
#[rustfmt::skip]
pub const L_PAPER: [[f64; 2]; 4] = [
    [15.2, -3.90],
    [123.0, -64.7],
    [-3.90, 21.2],
    [-77.7, 233.0],
];

/// The state estimate and the model it runs on.
#[derive(Debug, Clone, PartialEq)]
pub struct Observer {
    /// The controller's model θ.
    pub theta: Theta,
    /// `L`.
    pub l: ObserverGain,
    /// `x̂`, angles kept wrapped.
    pub x_hat: State,
    /// The previous measurement.
    y_prev: Vector2<f64>,
}

impl Observer {
    /// An observer with gain `l` started at `x0`.
    pub fn new(theta: Theta, l: ObserverGain, x0: State) -> Observer {
        Observer {
            theta,
            l,
            x_hat: wrap_state(&x0),
            y_prev: Vector2::new(x0[0], x0[2]),
        }
    }

    /// The previous measurement.
    pub fn y_prev(&self) -> Vector2<f64> {
        self.y_prev
    }

    /// Restarts the estimate at measured angles with zero velocity.
    pub fn reset(&mut self, y: Vector2<f64>) {
        self.x_hat = wrap_state(&State::new(y[0], 0.0, y[1], 0.0));
        self.y_prev = y;
    }

    #[inline]
    fn rhs(&self, x: &State, u: f64, y: &Vector2<f64>) -> State {
        let e = Vector2::new(wrap_angle(y[0] - x[0]), wrap_angle(y[1] - x[2]));
        self.theta.f(x, u) + self.l * e
    }

    /// Advances `x̂` by one period `ts` with the input `u` applied over it and the measurement
    /// `y` at its end; returns the new estimate.
    #[inline]
    pub fn step(&mut self, y: Vector2<f64>, u: f64, ts: f64) -> State {
        let x = self.x_hat;
        // Unwrap the newest sample next to the previous one before interpolating.
        let y1 = Vector2::new(
            self.y_prev[0] + wrap_angle(y[0] - self.y_prev[0]),
            self.y_prev[1] + wrap_angle(y[1] - self.y_prev[1]),
        );
        let y_mid = (self.y_prev + y1) * 0.5;
        let k1 = self.rhs(&x, u, &self.y_prev);
        let k2 = self.rhs(&(x + k1 * (0.5 * ts)), u, &y_mid);
        let k3 = self.rhs(&(x + k2 * (0.5 * ts)), u, &y_mid);
        let k4 = self.rhs(&(x + k3 * ts), u, &y1);
        self.x_hat = wrap_state(&(x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (ts / 6.0)));
        self.y_prev = y;
        self.x_hat
    }

    /// Advances `x̂` by `periods` periods of `ts` (more than one after skipped periods), the
    /// input `u` held over all of them and the measurement `y` at the end: one step per period,
    /// with the measurement interpolated linearly from the previous one, so the estimate
    /// integrates the time that really passed.
    #[inline]
    pub fn step_periods(&mut self, y: Vector2<f64>, u: f64, ts: f64, periods: u32) -> State {
        if periods <= 1 {
            return self.step(y, u, ts);
        }
        let y0 = self.y_prev;
        let dy = Vector2::new(wrap_angle(y[0] - y0[0]), wrap_angle(y[1] - y0[1]));
        let n = f64::from(periods);
        for i in 1..periods {
            self.step(y0 + dy * (f64::from(i) / n), u, ts);
        }
        self.step(y, u, ts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pendubot_model::{Equilibrium, delta, integrate};

    #[test]
    fn error_dynamics_are_stable_at_all_four_equilibria() {
        let th = Theta::PAPER;
        let l = gain_from_rows(&L_PAPER);
        assert_eq!(gain_rows(&l), L_PAPER);
        assert_eq!((l[(1, 0)], l[(3, 1)]), (123.0, 233.0));
        let mut c = SMatrix::<f64, 2, 4>::zeros();
        c[(0, 0)] = 1.0;
        c[(1, 2)] = 1.0;
        for e in Equilibrium::ALL {
            let (f, _) = th.linearize(e);
            let m = f - l * c;
            for z in m.complex_eigenvalues().iter() {
                assert!(z.re < -1.0, "{e:?}: eigenvalue {z}");
            }
        }
    }

    #[test]
    fn after_skipped_periods_the_estimate_integrates_the_time_that_passed() {
        let th = Theta::PAPER;
        let ts = 0.0005;
        // The true arm falls from near the top; the observer is locked on it, then 9 periods
        // pass unseen (a stall) and the 10th measurement arrives.
        let mut x = State::new(0.3, 0.0, -0.2, 0.0);
        let mut obs = Observer::new(th, gain_from_rows(&L_PAPER), x);
        for _ in 0..400 {
            x = integrate(&th, &x, 0.0, Vector2::zeros(), ts, 4);
            obs.step(Vector2::new(x[0], x[2]), 0.0, ts);
        }
        let mut once = obs.clone();
        for _ in 0..10 {
            x = integrate(&th, &x, 0.0, Vector2::zeros(), ts, 4);
        }
        let y = Vector2::new(x[0], x[2]);
        let right = obs.step_periods(y, 0.0, ts, 10);
        let wrong = once.step(y, 0.0, ts);
        let err = |e: State| delta(&e, &x).norm();
        assert!(
            err(right) < 0.01,
            "with the elapsed periods: {}",
            err(right)
        );
        assert!(
            err(wrong) > 5.0 * err(right),
            "one period only: {} against {}",
            err(wrong),
            err(right)
        );
    }

    #[test]
    fn converges_to_the_true_velocities_from_a_wrong_start() {
        let th = Theta::PAPER;
        let ts = 0.0005;
        let mut x = State::new(2.0, 1.0, -1.0, -2.0);
        let mut obs = Observer::new(
            th,
            gain_from_rows(&L_PAPER),
            State::new(2.0, 0.0, -1.0, 0.0),
        );
        for k in 0..6000 {
            let u = (k as f64 * 0.003).sin();
            x = integrate(&th, &x, u, Vector2::zeros(), ts, 4);
            obs.step(Vector2::new(x[0], x[2]), u, ts);
        }
        let err = delta(&obs.x_hat, &x);
        assert!(err.norm() < 1e-3, "estimation error {err}");
    }

    #[test]
    #[allow(clippy::approx_constant)] // 3.14: an angle just below π, not π
    fn wraps_the_output_error() {
        // True angle just past −π, estimate just below +π: the error is small, not ≈ 2π.
        let mut obs = Observer::new(
            Theta::PAPER,
            gain_from_rows(&L_PAPER),
            State::new(3.14, 0.0, 0.0, 0.0),
        );
        obs.step(Vector2::new(-3.14, 0.0), 0.0, 0.0005);
        assert!(
            obs.x_hat[1].abs() < 1.0,
            "velocity estimate jumped: {}",
            obs.x_hat[1]
        );
    }
}

//! Prediction across an unknown loop delay (issue 19, not in the paper): a bank of observers
//! of section III-E, member `i` assuming that the measured angles lag the plant by `n_i`
//! periods. Member `i` estimates `x(t − n_i T_s)` from `y(t)` and the input applied `n_i`
//! periods ago; the member whose one-period prediction of `y` has been best (its squared
//! innovation, low-passed over [`INNOVATION_WINDOW_S`]) is chosen, a new one only when its
//! cost is below [`SWITCH_RATIO`] of the chosen one's, and its estimate is integrated on the
//! model over its `n_i` periods with the inputs applied since: the estimate of `x(t)` the
//! supervisor, the laws and the planner read.
//!
//! The costs are learnt only while the caller says so (the supervisor: in the recorded throws,
//! where the motion is large and the input known, until an upright catch has held): a rig's
//! delay does not change, while a knock while balancing, or a reset — an input the model does
//! not know — makes a delayed member look better for a moment. Before anything is learnt, the
//! member of no delay is used.
//!
//! With one member of zero delay ([`DelayBank::plain`]) this is exactly the observer of
//! section III-E. Allocation-free: the bank and the input history are fixed arrays.

use crate::observer::{Observer, ObserverGain};
use nalgebra::Vector2;
use pendubot_model::{State, Theta, wrap_angle, wrap_state};

/// The most members of a bank.
pub const MAX_MEMBERS: usize = 16;

/// The longest delay a member may assume, periods (the input history's length): 100 ms, the
/// configuration's largest, at the shortest period of 50 µs.
pub const MAX_DELAY_PERIODS: u32 = 2047;

/// The time constant of the low-pass of each member's squared innovation, s.
pub const INNOVATION_WINDOW_S: f64 = 1.0;

/// Another member is chosen when its cost falls below this fraction of the chosen one's.
pub const SWITCH_RATIO: f64 = 0.5;

const HISTORY: usize = MAX_DELAY_PERIODS as usize + 1;

/// The observer bank.
#[derive(Debug, Clone)]
pub struct DelayBank {
    members: [Observer; MAX_MEMBERS],
    delays: [u32; MAX_MEMBERS],
    n: usize,
    cost: [f64; MAX_MEMBERS],
    /// The inputs applied over the last periods, newest at `head`.
    history: [f64; HISTORY],
    head: usize,
    chosen: usize,
    x: State,
}

impl DelayBank {
    /// One observer assuming no delay: the paper's.
    pub fn plain(theta: Theta, l: ObserverGain) -> DelayBank {
        DelayBank::new(theta, l, &[0])
    }

    /// A bank with one member per assumed delay in `delays` (periods; at most
    /// [`MAX_MEMBERS`] of them, each at most [`MAX_DELAY_PERIODS`], more are dropped and
    /// longer ones clamped). An empty list is the plain observer.
    pub fn new(theta: Theta, l: ObserverGain, delays: &[u32]) -> DelayBank {
        let mut d = [0u32; MAX_MEMBERS];
        let n = delays.len().clamp(1, MAX_MEMBERS);
        for (slot, v) in d.iter_mut().zip(delays) {
            *slot = (*v).min(MAX_DELAY_PERIODS);
        }
        DelayBank {
            members: std::array::from_fn(|_| Observer::new(theta, l, State::zeros())),
            delays: d,
            n,
            cost: [0.0; MAX_MEMBERS],
            history: [0.0; HISTORY],
            head: 0,
            chosen: 0,
            x: State::zeros(),
        }
    }

    /// The assumed delays, periods.
    pub fn delays(&self) -> &[u32] {
        &self.delays[..self.n]
    }

    /// The delay of the member in use, periods.
    pub fn chosen_delay(&self) -> u32 {
        self.delays[self.chosen]
    }

    /// The estimate of the present state.
    pub fn x_hat(&self) -> State {
        self.x
    }

    /// Every member restarts at the measured angles with zero velocity, the input history
    /// zero.
    pub fn reset(&mut self, y: Vector2<f64>) {
        for m in &mut self.members[..self.n] {
            m.reset(y);
        }
        self.cost = [0.0; MAX_MEMBERS];
        self.history = [0.0; HISTORY];
        self.chosen = 0;
        self.x = self.members[0].x_hat;
    }

    /// The input applied `lag` periods before the newest one.
    #[inline]
    fn input(&self, lag: u32) -> f64 {
        self.history[(self.head + HISTORY - lag as usize) % HISTORY]
    }

    /// Advances the bank by `periods` periods of `ts` with the gain `l`, the input `u` held
    /// over them and the measurement `y` at their end, the members' costs updated when
    /// `learn`; returns the estimate of the present state.
    #[inline]
    pub fn step(
        &mut self,
        y: Vector2<f64>,
        u: f64,
        ts: f64,
        periods: u32,
        l: ObserverGain,
        learn: bool,
    ) -> State {
        if self.n == 1 && self.delays[0] == 0 {
            let m = &mut self.members[0];
            m.l = l;
            self.x = m.step_periods(y, u, ts, periods);
            return self.x;
        }
        let periods = periods.max(1);
        let beta = if learn {
            (ts / INNOVATION_WINDOW_S).min(1.0)
        } else {
            0.0
        };
        let y0 = self.members[0].y_prev();
        let dy = Vector2::new(wrap_angle(y[0] - y0[0]), wrap_angle(y[1] - y0[1]));
        for j in 1..=periods {
            self.head = (self.head + 1) % HISTORY;
            self.history[self.head] = u;
            let yj = if j == periods {
                y
            } else {
                y0 + dy * (f64::from(j) / f64::from(periods))
            };
            for i in 0..self.n {
                let uj = self.input(self.delays[i]);
                let m = &mut self.members[i];
                m.l = l;
                // The one-period prediction of y before the correction: the innovation.
                let x = m.x_hat;
                let e0 = wrap_angle(yj[0] - x[0] - ts * x[1]);
                let e1 = wrap_angle(yj[1] - x[2] - ts * x[3]);
                self.cost[i] += beta * (e0 * e0 + e1 * e1 - self.cost[i]);
                m.step(yj, uj, ts);
            }
        }
        let mut best = 0;
        for i in 1..self.n {
            if self.cost[i] < self.cost[best] {
                best = i;
            }
        }
        if self.cost[best] < SWITCH_RATIO * self.cost[self.chosen] {
            self.chosen = best;
        }
        let best = self.chosen;
        self.x = self.predict(best, ts);
        self.x
    }

    /// Member `i`'s estimate integrated over its delay with the inputs applied since.
    #[inline]
    fn predict(&self, i: usize, ts: f64) -> State {
        let m = &self.members[i];
        let theta = &m.theta;
        let mut x = m.x_hat;
        for lag in (0..self.delays[i]).rev() {
            let u = self.input(lag);
            let k1 = theta.f(&x, u);
            let k2 = theta.f(&(x + k1 * (0.5 * ts)), u);
            let k3 = theta.f(&(x + k2 * (0.5 * ts)), u);
            let k4 = theta.f(&(x + k3 * ts), u);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (ts / 6.0);
        }
        wrap_state(&x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observer::{L_PAPER, gain_from_rows};
    use pendubot_model::{delta, integrate};

    /// The true arm driven by a chirp and measured `lag` periods late; the error of `bank`'s
    /// estimate of the present state at the end.
    fn run(bank: &mut DelayBank, lag: usize) -> f64 {
        let th = Theta::PAPER;
        let ts = 0.0005;
        let l = gain_from_rows(&L_PAPER);
        let mut x = State::new(0.2, 0.0, -0.1, 0.0);
        let mut past = vec![x; lag + 1];
        bank.reset(Vector2::new(x[0], x[2]));
        let mut u = 0.0;
        for k in 0..4000 {
            let y = past[0];
            bank.step(Vector2::new(y[0], y[2]), u, ts, 1, l, true);
            u = 0.4 * (k as f64 * 0.004).sin();
            x = integrate(&th, &x, u, Vector2::zeros(), ts, 4);
            past.remove(0);
            past.push(x);
        }
        let y = past[0];
        let x_hat = bank.step(Vector2::new(y[0], y[2]), u, ts, 1, l, true);
        delta(&x_hat, &x).norm()
    }

    #[test]
    fn the_bank_finds_the_delay_and_predicts_across_it() {
        let th = Theta::PAPER;
        let l = gain_from_rows(&L_PAPER);
        let delays: Vec<u32> = (0..=10).map(|i| i * 8).collect();
        for lag in [0usize, 16, 40, 72] {
            let mut bank = DelayBank::new(th, l, &delays);
            let mut plain = DelayBank::plain(th, l);
            let err = run(&mut bank, lag);
            let err_plain = run(&mut plain, lag);
            let chosen = i64::from(bank.chosen_delay());
            assert!(
                (chosen - lag as i64).abs() <= 8,
                "lag {lag}: chose {chosen}"
            );
            if lag == 0 {
                assert!(err < 0.05, "no lag: error {err}");
            } else {
                assert!(
                    err < 0.5 * err_plain,
                    "lag {lag}: {err} against {err_plain}"
                );
            }
        }
    }

    #[test]
    fn without_learning_the_member_of_no_delay_stays() {
        let th = Theta::PAPER;
        let l = gain_from_rows(&L_PAPER);
        let delays: Vec<u32> = (0..=10).map(|i| i * 8).collect();
        let mut bank = DelayBank::new(th, l, &delays);
        bank.reset(Vector2::new(0.2, -0.1));
        let mut past = vec![Vector2::new(0.2, -0.1); 41];
        for k in 0..2000 {
            let t = k as f64 * 0.0005;
            past.push(Vector2::new(0.2 + 0.3 * (5.0 * t).sin(), -0.1));
            let y = past.remove(0);
            bank.step(y, 0.0, 0.0005, 1, l, false);
        }
        assert_eq!(bank.chosen_delay(), 0);
        assert_eq!(bank.delays(), &delays[..]);
    }

    #[test]
    fn one_member_of_no_delay_is_the_plain_observer() {
        let th = Theta::PAPER;
        let l = gain_from_rows(&L_PAPER);
        let mut bank = DelayBank::new(th, l, &[]);
        let mut obs = Observer::new(th, l, State::zeros());
        bank.reset(Vector2::new(0.1, 0.2));
        obs.reset(Vector2::new(0.1, 0.2));
        for k in 0..500 {
            let y = Vector2::new(0.1 + 1e-3 * k as f64, 0.2);
            let u = (k as f64 * 0.01).cos();
            assert_eq!(
                bank.step(y, u, 0.0005, 1 + k % 2, l, true),
                obs.step_periods(y, u, 0.0005, 1 + k % 2)
            );
        }
    }
}

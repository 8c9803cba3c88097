//! The one "plant + law" stepper of the design tools: a state-feedback law (a stabilizer, a
//! PFL + PD throw, a recorded schedule) on a plant, saturated at the torque limit and held over
//! each control period, integrated in `substeps` RK4 steps — the board-free, observer-free
//! rollout that the basin estimates and the throw search and replay are made of. (The whole
//! controller on the simulated board is [`crate::sim::simulate`].)

use nalgebra::Vector2;
use pendubot_model::{State, Theta, integrate, saturate};
use std::ops::ControlFlow;

/// A plant stepped at a control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepper {
    /// The plant θ.
    pub plant: Theta,
    /// The control period, s.
    pub ts: f64,
    /// RK4 steps per period.
    pub substeps: u32,
    /// The saturation of the law's output, N·m.
    pub torque_limit_nm: f64,
}

impl Stepper {
    /// One period from `x` with the (unsaturated) input `u`: the saturated input and the state
    /// at the end of the period.
    #[inline]
    pub fn step(&self, x: &State, u: f64) -> (f64, State) {
        let u = saturate(u, self.torque_limit_nm);
        let next = integrate(&self.plant, x, u, Vector2::zeros(), self.ts, self.substeps);
        (u, next)
    }

    /// Runs `law(k, t, x)` from `x0` for at most `periods` periods. After each period `watch(k,
    /// t_end, x_end, u)` sees the saturated input and the new state, and may stop the run with a
    /// value. Returns that value (None if the run went its length) and the final state.
    pub fn run<R>(
        &self,
        x0: &State,
        periods: usize,
        mut law: impl FnMut(usize, f64, &State) -> f64,
        mut watch: impl FnMut(usize, f64, &State, f64) -> ControlFlow<R>,
    ) -> (Option<R>, State) {
        let mut x = *x0;
        for k in 0..periods {
            let t = k as f64 * self.ts;
            let (u, next) = self.step(&x, law(k, t, &x));
            x = next;
            if let ControlFlow::Break(r) = watch(k, t + self.ts, &x, u) {
                return (Some(r), x);
            }
        }
        (None, x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pendubot_model::Equilibrium;

    #[test]
    fn saturates_holds_and_stops_where_told() {
        let s = Stepper {
            plant: Theta::PAPER,
            ts: 0.0005,
            substeps: 2,
            torque_limit_nm: 1.0,
        };
        let (u, x1) = s.step(&Equilibrium::Rest.state(), 5.0);
        assert_eq!(u, 1.0);
        let direct = integrate(
            &Theta::PAPER,
            &Equilibrium::Rest.state(),
            1.0,
            Vector2::zeros(),
            0.0005,
            2,
        );
        assert_eq!(x1, direct);
        let mut seen = Vec::new();
        let (stop, _) = s.run(
            &Equilibrium::Rest.state(),
            100,
            |_, _, _| -3.0,
            |k, t, _, u| {
                seen.push(u);
                if k == 9 {
                    ControlFlow::Break(t)
                } else {
                    ControlFlow::Continue(())
                }
            },
        );
        assert_eq!(seen, vec![-1.0; 10]);
        assert!((stop.unwrap() - 0.005).abs() < 1e-12);
        let (none, _) = s.run(
            &Equilibrium::Rest.state(),
            3,
            |_, _, _| 0.0,
            |_, _, _, _| ControlFlow::<()>::Continue(()),
        );
        assert!(none.is_none());
    }
}

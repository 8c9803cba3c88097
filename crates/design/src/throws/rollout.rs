//! Recording a throw on the plant it will run on, replaying a recording open-loop, and the
//! throw sets S it starts from.

use super::{Policy, ThrowKind};
use pendubot_control::supervisor::{in_s_r_to_u, in_saddle_set};
use pendubot_control::{Pfl, Stabilizer};
use pendubot_model::{State, Theta};
use pendubot_runner::stepper::Stepper;
use std::ops::ControlFlow;
/// What a throw is designed against.
#[derive(Debug, Clone)]
pub struct ThrowSetup {
    /// Which throw.
    pub kind: ThrowKind,
    /// The controller's model (the PFL is computed from it).
    pub model: Theta,
    /// The plant the throw runs on (the simulated board's true plant).
    pub plant: Theta,
    /// `T_s`, s.
    pub ts: f64,
    /// The board's torque limit, N·m.
    pub torque_limit_nm: f64,
    /// The stabilizer of the target node (its `V` defines the catch set).
    pub target: Stabilizer,
    /// The catch level `c` of the target node (`c_u` or `c_r`).
    pub c: f64,
    /// The level `ĉ` above which the catch is abandoned.
    pub c_hat: f64,
    /// The time budget of the throw, s (the time-out τ).
    pub tau: f64,
    /// RK4 steps per period.
    pub substeps: u32,
}

impl ThrowSetup {
    /// The true plant as the design tools step it (the one "plant + law" stepper).
    pub fn stepper(&self) -> Stepper {
        Stepper {
            plant: self.plant,
            ts: self.ts,
            substeps: self.substeps,
            torque_limit_nm: self.torque_limit_nm,
        }
    }
}

/// A recorded throw.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The applied input, one sample per `T_s`, over τ.
    pub u: Vec<f64>,
    /// The smallest V of the target reached, and when.
    pub min_v: f64,
    /// Time of `min_v`, s.
    pub t_min_s: f64,
    /// The first time V ≤ c, s.
    pub t_land_s: Option<f64>,
}

/// Runs the PFL + PD throw from `x0` for τ and records the applied input.
pub fn record(setup: &ThrowSetup, policy: &Policy, x0: &State) -> Recording {
    let pfl = Pfl { theta: setup.model };
    let n = (setup.tau / setup.ts).round() as usize;
    let mut u = Vec::with_capacity(n);
    let (mut min_v, mut t_min, mut t_land) = (f64::INFINITY, 0.0, None);
    setup.stepper().run(
        x0,
        n,
        |_, t, x| pfl.u(x, policy.v(x, t)),
        |_, t_end, x, uk| {
            u.push(uk);
            let v = setup.target.v(x);
            if v < min_v {
                min_v = v;
                t_min = t_end;
            }
            if t_land.is_none() && v <= setup.c {
                t_land = Some(t_end);
            }
            ControlFlow::<()>::Continue(())
        },
    );
    Recording {
        u,
        min_v,
        t_min_s: t_min,
        t_land_s: t_land,
    }
}

/// The nominal trajectory of a closed-loop throw, on the model `theta`: the PFL + PD throw
/// (torque saturated at `limit_nm`) from the start node until `target.v ≤ c`, then the target's
/// stabilizer, saturated, until `horizon_s`. Returns `x*` at the start of each period and `u*`.
#[allow(clippy::too_many_arguments)]
pub fn record_nominal(
    theta: &Theta,
    kind: ThrowKind,
    policy: &Policy,
    target: &Stabilizer,
    c: f64,
    ts: f64,
    limit_nm: f64,
    horizon_s: f64,
) -> (Vec<State>, Vec<f64>) {
    let pfl = Pfl { theta: *theta };
    let n = (horizon_s / ts).round() as usize;
    let mut xs = Vec::with_capacity(n);
    let mut us = Vec::with_capacity(n);
    let mut landed = false;
    let model = Stepper {
        plant: *theta,
        ts,
        substeps: 4,
        torque_limit_nm: limit_nm,
    };
    model.run(
        &kind.start().state(),
        n,
        |_, t, x| {
            xs.push(*x);
            landed = landed || target.v(x) <= c;
            if landed {
                target.u(x)
            } else {
                pfl.u(x, policy.v(x, t))
            }
        },
        |_, _, _, u| {
            us.push(u);
            ControlFlow::<()>::Continue(())
        },
    );
    (xs, us)
}

/// The outcome of one open-loop replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Replay {
    /// When the state first entered `V ≤ c` (the supervisor's catch), s.
    pub landed_s: Option<f64>,
    /// The smallest V reached within τ.
    pub min_v: f64,
    /// After landing, the saturated stabilizer kept V below ĉ for `catch_s` and V ended lower
    /// than where it landed.
    pub caught: bool,
}

/// Replays a schedule open-loop from `x0` (as the supervisor would: until `V ≤ c` or τ), then,
/// on landing, runs the saturated stabilizer for `catch_s` seconds.
pub fn replay(setup: &ThrowSetup, u: &[f64], x0: &State, catch_s: f64) -> Replay {
    let stepper = setup.stepper();
    let n = ((setup.tau / setup.ts).round() as usize).min(u.len());
    let mut min_v = f64::INFINITY;
    let (landed, x) = stepper.run(
        x0,
        n,
        |k, _, _| u[k],
        |_, t_end, x, _| {
            let v = setup.target.v(x);
            min_v = min_v.min(v);
            if v <= setup.c {
                ControlFlow::Break(t_end)
            } else {
                ControlFlow::Continue(())
            }
        },
    );
    let mut caught = false;
    if landed.is_some() && catch_s > 0.0 {
        let v_land = setup.target.v(&x);
        let (lost, x) = stepper.run(
            &x,
            (catch_s / setup.ts).round() as usize,
            |_, _, x| setup.target.u(x),
            |_, _, x, _| {
                let v = setup.target.v(x);
                if v.is_nan() || v >= setup.c_hat {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            },
        );
        caught = lost.is_none() && setup.target.v(&x) < v_land;
    }
    Replay {
        landed_s: landed,
        min_v,
        caught,
    }
}

/// The throw set S of a throw, for sampling start points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrowSet {
    /// The energy bound `c` (on W_r for r→u, on |W_ur| or |W_ru| for the others).
    pub c: f64,
    /// The angle box half-width ρ around the node (saddles only), rad.
    pub rho: f64,
}

/// Whether `x` is in the throw set of `kind`.
/// The sets are the supervisor's own (`pendubot_control::supervisor`), so the design samples
/// the same S the supervisor tests.
pub fn in_throw_set(theta: &Theta, kind: ThrowKind, set: &ThrowSet, x: &State) -> bool {
    match kind {
        ThrowKind::RToU => in_s_r_to_u(theta, set.c, x),
        ThrowKind::UrToR | ThrowKind::RuToR => {
            in_saddle_set(theta, kind.start(), set.c, set.rho, x)
        }
    }
}

/// Samples a start point in the throw set (measured with the controller's model θ), by
/// rejection from a box around the node scaled to the set.
pub fn sample_start(
    theta: &Theta,
    kind: ThrowKind,
    set: &ThrowSet,
    rng: &mut fastrand::Rng,
) -> State {
    let a = kind.start().state();
    // Box half-widths from the quadratic approximation of the energy near the node.
    let (angle, speed) = match kind {
        ThrowKind::RToU => {
            let stiff = theta.gravity * theta.theta5;
            (
                (2.0 * set.c / stiff).sqrt(),
                (2.0 * set.c / theta.theta2).sqrt(),
            )
        }
        _ => (set.rho, (2.0 * set.c / theta.theta2).sqrt().min(10.0)),
    };
    for _ in 0..100_000 {
        let mut s = |w: f64| (2.0 * rng.f64() - 1.0) * w;
        let x = State::new(a[0] + s(angle), s(speed), a[2] + s(angle), s(speed));
        if in_throw_set(theta, kind, set, &x) {
            return x;
        }
    }
    a
}

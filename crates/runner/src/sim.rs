//! Virtual-time runs of the control loop on the simulated board: what `pendubot sim`, the
//! design tools and the experiment tests run. The summary is the JSON of `pendubot sim
//! --summary` (see `docs/cli.md`).

use crate::{ControlLoop, Period};
use pendubot_control::safety::{SafetyConfig, SafetyMonitor};
use pendubot_control::{Hybrid, HybridParams};
use pendubot_daq::DaqError;
use pendubot_daq::sim::{Pulse, Script, SimBoard, SimSettings};
use pendubot_model::{State, wrap_state};
use pendubot_planner::VirtualPlanner;
use serde::Serialize;

/// One run: where it starts, how long, which knocks.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRun {
    /// The true plant's initial state.
    pub x0: State,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Torque pulses on the joints.
    pub pulses: Vec<Pulse>,
    /// The safety monitor's limits (`[safety]`), as the daemon runs it; None: no monitor.
    pub safety: Option<SafetyConfig>,
}

/// A mode change as reported in the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Transition {
    /// Time of the jump, s.
    pub t: f64,
    /// q after the jump.
    pub q: i8,
    /// p after the jump.
    pub p: u8,
    /// The jump set that fired.
    pub reason: &'static str,
}

/// q and p.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModeJson {
    /// q.
    pub q: i8,
    /// p.
    pub p: u8,
}

/// Throw statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Throws {
    /// Jumps into a throw mode.
    pub attempted: u32,
    /// Throws ended by their time-out.
    pub timed_out: u32,
}

/// The summary of a run (`pendubot sim --summary`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Simulated duration, s.
    pub duration_s: f64,
    /// The seed of the simulated board.
    pub seed: u64,
    /// The initial state.
    pub x0: [f64; 4],
    /// The true plant's final state, angles wrapped.
    pub final_state: [f64; 4],
    /// The supervisor's final mode.
    pub final_mode: ModeJson,
    /// In catch mode at `A_u` for at least the last second, and the true state has `V_u ≤ ĉ_u`.
    pub upright: bool,
    /// Time of the last entry into q = −3, s.
    pub upright_since_s: Option<f64>,
    /// Every jump, the first being the start.
    pub transitions: Vec<Transition>,
    /// Throws attempted and timed out.
    pub throws: Throws,
    /// The largest |u| commanded, N·m.
    pub max_abs_u: f64,
    /// Control periods simulated (fewer than `duration_s / T_s` after a fault).
    pub steps: u64,
    /// Why the run ended early, if it did: a non-finite estimate, or a non-finite or runaway
    /// true state ([`RUNAWAY_SPEED_RAD_S`]). `null` for a run to the end.
    pub fault: Option<String>,
}

/// A true joint speed above this, rad/s, is a runaway simulation (a real pendubot stays below
/// about 50 rad/s): the run ends with a fault.
pub const RUNAWAY_SPEED_RAD_S: f64 = 1e3;

/// Why a simulated state is a fault, if it is: non-finite, or a joint faster than
/// [`RUNAWAY_SPEED_RAD_S`].
pub fn state_fault(x: &State) -> Option<String> {
    if x.iter().any(|v| !v.is_finite()) {
        return Some(format!(
            "the simulated state is not finite: [{}, {}, {}, {}]",
            x[0], x[1], x[2], x[3]
        ));
    }
    let speed = x[1].abs().max(x[3].abs());
    (speed > RUNAWAY_SPEED_RAD_S).then(|| {
        format!("the simulation ran away: a joint at {speed:.3e} rad/s (limit {RUNAWAY_SPEED_RAD_S} rad/s)")
    })
}

/// Runs the hybrid controller on the simulated board in virtual time; `on_period` sees every
/// period (for logging) with the board (for the true state).
pub fn simulate(
    params: HybridParams,
    settings: SimSettings,
    run: &SimRun,
    on_period: impl FnMut(&Period, &SimBoard),
) -> Result<Summary, DaqError> {
    simulate_scripted(params, settings, run, &Script::default(), on_period)
}

/// [`simulate`] with scripted Gaussian pulses and resets on the simulated board (the benches).
pub fn simulate_scripted(
    params: HybridParams,
    settings: SimSettings,
    run: &SimRun,
    script: &Script,
    mut on_period: impl FnMut(&Period, &SimBoard),
) -> Result<Summary, DaqError> {
    let ts = params.ts;
    let c_hat_u = params.sets.c_hat_u;
    let seed = settings.seed;
    let board =
        SimBoard::new(settings, ts, run.x0, run.pulses.clone())?.with_script(script.clone())?;
    let kappa_u = params.kappa_u.clone();
    let mut planner = VirtualPlanner::of(&params);
    let mut lp = ControlLoop::new(board, Hybrid::new(params));
    if let Some(cfg) = &run.safety {
        let mon = SafetyMonitor::new(cfg, ts)
            .map_err(|e| pendubot_daq::sim::settings_error(e.to_string()))?;
        lp = lp.with_safety(mon);
    }
    let steps = (run.duration_s / ts).round() as u64;
    let mut transitions = Vec::new();
    let mut throws = Throws {
        attempted: 0,
        timed_out: 0,
    };
    let mut max_abs_u: f64 = 0.0;
    let mut upright_since = None;
    let mut fault = state_fault(&run.x0);
    let mut done = 0u64;
    while done < steps && fault.is_none() {
        let plan = planner.as_mut().and_then(|p| p.before(done, &lp.law));
        let period = match lp.period_with_plan(plan) {
            Ok(p) => p,
            // A non-finite estimate on the simulator: the output is zero; report and stop.
            Err(e) => {
                fault = Some(format!("the control period failed: {e}"));
                break;
            }
        };
        if let Some(p) = planner.as_mut() {
            p.after(done, &lp.law);
        }
        done += 1;
        let t = period.k as f64 * ts;
        if let Some(j) = period.out.jump {
            transitions.push(Transition {
                t,
                q: j.to.q.value(),
                p: j.to.p,
                reason: j.reason.as_str(),
            });
            if j.to.q > 0 && j.from.q != j.to.q {
                throws.attempted += 1;
            }
            if j.reason.is_time_out() {
                throws.timed_out += 1;
            }
            if j.to.q == -3 && j.from.q != -3 {
                upright_since = Some(t);
            }
        }
        max_abs_u = max_abs_u.max(period.out.u.abs());
        on_period(&period, &lp.board);
        fault = state_fault(&lp.board.true_state());
    }
    let x = lp.board.true_state();
    let mode = lp.law.mode();
    let end = done as f64 * ts;
    let upright =
        mode.q == -3 && upright_since.is_some_and(|t| end - t >= 1.0) && kappa_u.v(&x) <= c_hat_u;
    let w = wrap_state(&x);
    Ok(Summary {
        duration_s: run.duration_s,
        seed,
        x0: [run.x0[0], run.x0[1], run.x0[2], run.x0[3]],
        final_state: [w[0], w[1], w[2], w[3]],
        final_mode: ModeJson {
            q: mode.q.value(),
            p: mode.p,
        },
        upright,
        upright_since_s: if mode.q == -3 { upright_since } else { None },
        transitions,
        throws,
        max_abs_u,
        steps: done,
        fault,
    })
}

/// A random initial state as in the global test: angles uniform on the circle, velocities
/// uniform in `±max_speed` rad/s.
pub fn random_state(rng: &mut fastrand::Rng, max_speed: f64) -> State {
    let tau = std::f64::consts::TAU;
    State::new(
        rng.f64() * tau - std::f64::consts::PI,
        (2.0 * rng.f64() - 1.0) * max_speed,
        rng.f64() * tau - std::f64::consts::PI,
        (2.0 * rng.f64() - 1.0) * max_speed,
    )
}

//! Virtual-time runs of the control loop on the simulated board: what `pendubot sim`, the
//! design tools and the experiment tests run. The summary is the JSON of `pendubot sim
//! --summary` (see `docs/cli.md`).

use crate::runtime::{Runtime, Stop};
use crate::{ControlLoop, Period};
use pendubot_control::safety::{SafetyConfig, SafetyMonitor};
use pendubot_control::{Hybrid, HybridParams};
use pendubot_daq::DaqError;
use pendubot_daq::sim::{Pulse, Script, SimBoard, SimSettings};
use pendubot_log::{LogSink, NoLog};
use pendubot_model::{State, wrap_state};
use pendubot_planner::handoff::Pacing;
use pendubot_planner::{PlanSource, VirtualPlanner};
use pendubot_rt::{Clock, MonotonicClock, Runner, RunnerConfig, VirtualClock};
use serde::Serialize;
use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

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

/// Which planner driver a simulated run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlannerDriver {
    /// [`VirtualPlanner`]: the planner in the loop's thread, its latency modelled.
    #[default]
    Virtual,
    /// The daemon's planner thread ([`pendubot_planner::handoff`]), in lockstep with the
    /// virtual clock (or paced by the real one with `realtime`).
    Thread,
}

/// How a simulated run is driven, beyond the run itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SimOptions {
    /// The planner driver.
    pub driver: PlannerDriver,
    /// On the real clock, one period per `T_s` (`pendubot sim --realtime`); else virtual time.
    pub realtime: bool,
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
    on_period: impl FnMut(&Period, &SimBoard),
) -> Result<Summary, DaqError> {
    simulate_with(
        params,
        settings,
        run,
        script,
        SimOptions::default(),
        NoLog,
        on_period,
    )
}

/// The control period in ns.
pub fn period_ns(ts: f64) -> u64 {
    (ts * 1e9).round().max(1.0) as u64
}

/// The runner of a simulated run on `clock`: it never gives up for overruns or gaps (a
/// loaded machine slows a `--realtime` run down; it does not fault it).
pub fn sim_runner<C: Clock>(clock: C, ts: f64) -> Runner<C> {
    Runner::new(
        clock,
        RunnerConfig {
            max_consecutive_overruns: 0,
            max_gap_ns: 0,
            ..RunnerConfig::new(period_ns(ts))
        },
    )
}

/// Runs `rt` on the simulator's clock: the real one with `realtime` (one period per `T_s`),
/// else virtual time (as fast as it computes).
pub fn run_on_sim_clock<
    B: pendubot_daq::Board,
    L: pendubot_control::Law,
    S: LogSink,
    P: PlanSource,
>(
    rt: &mut Runtime<B, L, S, P>,
    realtime: bool,
    observe: impl FnMut(&Period, &B) -> ControlFlow<()>,
) -> crate::RunResult<B::Error> {
    let ts = rt.ts();
    if realtime {
        rt.run(&mut sim_runner(MonotonicClock, ts), observe)
    } else {
        rt.run(&mut sim_runner(VirtualClock::new(0), ts), observe)
    }
}

/// [`simulate_scripted`] through the one [`Runtime`], with the driver and clock of `opts`,
/// the records to `sink` (as the daemon logs them).
pub fn simulate_with<S: LogSink>(
    params: HybridParams,
    settings: SimSettings,
    run: &SimRun,
    script: &Script,
    opts: SimOptions,
    sink: S,
    on_period: impl FnMut(&Period, &SimBoard),
) -> Result<Summary, DaqError> {
    let ts = params.ts;
    let seed = settings.seed;
    let board =
        SimBoard::new(settings, ts, run.x0, run.pulses.clone())?.with_script(script.clone())?;
    let safety = run
        .safety
        .as_ref()
        .map(|c| {
            SafetyMonitor::new(c, ts)
                .map_err(|e| pendubot_daq::sim::settings_error(format!("[safety]: {e}")))
        })
        .transpose()?;
    let planner = match opts.driver {
        PlannerDriver::Virtual => None,
        PlannerDriver::Thread => {
            let pacing = if opts.realtime {
                Pacing::RealTime
            } else {
                Pacing::Lockstep
            };
            pendubot_planner::handoff::channel(&params, pacing)
        }
    };
    let virtual_planner = match opts.driver {
        PlannerDriver::Virtual => VirtualPlanner::of(&params),
        PlannerDriver::Thread => None,
    };
    let summary_of = Observed::new(&params, run, seed);
    let mut lp = ControlLoop::new(board, Hybrid::new(params.clone()));
    if let Some(m) = safety {
        lp = lp.with_safety(m);
    }
    match planner {
        Some((source, side)) => {
            let stop = Arc::new(AtomicBool::new(false));
            let every = params.planner.map_or(40, |p| p.settings.every_periods);
            let period = Duration::from_secs_f64(ts * f64::from(every));
            let thread = pendubot_planner::handoff::spawn(
                side,
                if opts.realtime {
                    Pacing::RealTime
                } else {
                    Pacing::Lockstep
                },
                period,
                Arc::clone(&stop),
                || {},
                |_| {},
            )
            .map_err(|e| {
                DaqError::new(
                    pendubot_daq::ErrorKind::Other,
                    format!("cannot start the planner thread: {e}"),
                )
            })?;
            let s = drive(lp, source, sink, run, opts, summary_of, on_period);
            stop.store(true, Ordering::Relaxed);
            let _ = thread.join();
            Ok(s)
        }
        None => Ok(drive(
            lp,
            virtual_planner,
            sink,
            run,
            opts,
            summary_of,
            on_period,
        )),
    }
}

fn drive<P: PlanSource, S: LogSink>(
    lp: ControlLoop<SimBoard, Hybrid>,
    plans: P,
    sink: S,
    run: &SimRun,
    opts: SimOptions,
    mut obs: Observed,
    mut on_period: impl FnMut(&Period, &SimBoard),
) -> Summary {
    let ts = lp.law.params().ts;
    let mut rt = Runtime::new(lp, plans, sink, period_ns(ts)).with_duration(Some(run.duration_s));
    if obs.fault.is_none() {
        let mut observe = |p: &Period, b: &SimBoard| {
            obs.period(p, ts);
            on_period(p, b);
            obs.fault = state_fault(&b.true_state());
            if obs.fault.is_some() {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        let result = run_on_sim_clock(&mut rt, opts.realtime, &mut observe);
        if let Stop::Fault(f) = &result.stop {
            // A non-finite estimate on the simulator: the output is zero; report and stop.
            obs.fault = Some(format!("the control period failed: {f}"));
        }
    }
    obs.summary(&rt.ctrl, rt.periods())
}

/// What a simulated run watches to make its summary.
struct Observed {
    kappa_u: pendubot_control::Stabilizer,
    c_hat_u: f64,
    seed: u64,
    x0: State,
    duration_s: f64,
    transitions: Vec<Transition>,
    throws: Throws,
    max_abs_u: f64,
    upright_since: Option<f64>,
    fault: Option<String>,
}

impl Observed {
    fn new(params: &HybridParams, run: &SimRun, seed: u64) -> Observed {
        Observed {
            kappa_u: params.kappa_u.clone(),
            c_hat_u: params.sets.c_hat_u,
            seed,
            x0: run.x0,
            duration_s: run.duration_s,
            transitions: Vec::new(),
            throws: Throws {
                attempted: 0,
                timed_out: 0,
            },
            max_abs_u: 0.0,
            upright_since: None,
            fault: state_fault(&run.x0),
        }
    }

    fn period(&mut self, period: &Period, ts: f64) {
        let t = period.k as f64 * ts;
        if let Some(j) = period.out.jump {
            self.transitions.push(Transition {
                t,
                q: j.to.q.value(),
                p: j.to.p,
                reason: j.reason.as_str(),
            });
            if j.to.q.is_throw() && j.from.q != j.to.q {
                self.throws.attempted += 1;
            }
            if j.reason.is_time_out() {
                self.throws.timed_out += 1;
            }
            if j.to.q.is_upright() && !j.from.q.is_upright() {
                self.upright_since = Some(t);
            }
        }
        self.max_abs_u = self.max_abs_u.max(period.out.u.abs());
    }

    fn summary(self, lp: &ControlLoop<SimBoard, Hybrid>, done: u64) -> Summary {
        let ts = lp.law.params().ts;
        let x = lp.board.true_state();
        let mode = lp.law.mode();
        let end = done as f64 * ts;
        let upright = mode.q.is_upright()
            && self.upright_since.is_some_and(|t| end - t >= 1.0)
            && self.kappa_u.v(&x) <= self.c_hat_u;
        let w = wrap_state(&x);
        Summary {
            duration_s: self.duration_s,
            seed: self.seed,
            x0: [self.x0[0], self.x0[1], self.x0[2], self.x0[3]],
            final_state: [w[0], w[1], w[2], w[3]],
            final_mode: ModeJson {
                q: mode.q.value(),
                p: mode.p,
            },
            upright,
            upright_since_s: if mode.q.is_upright() {
                self.upright_since
            } else {
                None
            },
            transitions: self.transitions,
            throws: self.throws,
            max_abs_u: self.max_abs_u,
            steps: done,
            fault: self.fault,
        }
    }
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

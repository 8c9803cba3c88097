//! Throw design (section III-C): search a PFL + PD throw on the plant it will run on, record
//! its input at `T_s` as the open-loop schedule, and check the schedule by open-loop replay from
//! many start points sampled in its throw set S.
//!
//! The paper found its PD gains by trial and error on its hardware; they do not land on the
//! model of eq. (1) (see `docs/throws.md`). So here, as the paper did on its rig, the gains and
//! the reference are chosen by search on the (simulated) plant:
//!
//! * the throw is `u = sat(PFL(x, v))` with `v = J^D (φ̇*(t) − φ̇1) + J^P (φ*(t) − φ1)` (eq. 8
//!   corrected) and a reference `φ*(t) = φ0 + Δ m(t/T) + Σ a_i sin(iπ t/T)` (m: the minimum-jerk
//!   blend; the harmonics let the search shape the motion, e.g. the kick that topples link 2
//!   from `A_ru`);
//! * the PFL uses the controller's model θ, the motion happens on the true plant, and the torque
//!   is saturated at the board's limit, as on a rig;
//! * a candidate's cost is measured by replaying its recording open-loop from a fixed set of
//!   starts sampled in S: the fraction that does not reach the next node's catch set `V ≤ c`,
//!   then how deep the worst of them gets;
//! * the final check replays the chosen schedule from many fresh starts in S and, on landing,
//!   hands over to the node's stabilizer κ (saturated) to confirm the catch holds.

use nalgebra::Vector2;
use pendubot_control::supervisor::{in_s_r_to_u, in_saddle_set};
use pendubot_control::{Pfl, Stabilizer};
use pendubot_model::{Equilibrium, State, Theta, integrate, saturate};
use std::f64::consts::PI;

/// The three throws of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ThrowKind {
    /// α_r→u: from `A_r` to `A_u`.
    RToU,
    /// α_ur→r: from `A_ur` to `A_r`.
    UrToR,
    /// α_ru→r: from `A_ru` to `A_r`.
    RuToR,
}

impl ThrowKind {
    /// All three, in the order they are designed.
    pub const ALL: [ThrowKind; 3] = [ThrowKind::RToU, ThrowKind::UrToR, ThrowKind::RuToR];

    /// The node the throw starts from.
    pub fn start(self) -> Equilibrium {
        match self {
            ThrowKind::RToU => Equilibrium::Rest,
            ThrowKind::UrToR => Equilibrium::UpRest,
            ThrowKind::RuToR => Equilibrium::RestUp,
        }
    }

    /// The node it must land at.
    pub fn target(self) -> Equilibrium {
        match self {
            ThrowKind::RToU => Equilibrium::Upright,
            _ => Equilibrium::Rest,
        }
    }

    /// `r_to_u`, `ur_to_r`, `ru_to_r`: the name in file names and keys.
    pub fn name(self) -> &'static str {
        match self {
            ThrowKind::RToU => "r_to_u",
            ThrowKind::UrToR => "ur_to_r",
            ThrowKind::RuToR => "ru_to_r",
        }
    }

    /// The reference templates the coarse search starts from.
    pub(crate) fn templates(self) -> Vec<Reference> {
        let mut out = Vec::new();
        match self {
            ThrowKind::RToU => {
                for t in [0.0, 0.2, 0.4] {
                    out.push(Reference {
                        phi0: PI,
                        delta: -PI,
                        duration_s: t,
                        harmonics: [0.0; 3],
                    });
                }
            }
            ThrowKind::UrToR => {
                for t in [0.0, 0.3, 0.6, 1.0] {
                    out.push(Reference {
                        phi0: 0.0,
                        delta: PI,
                        duration_s: t,
                        harmonics: [0.0; 3],
                    });
                }
            }
            ThrowKind::RuToR => {
                for t in [0.4, 0.8, 1.2] {
                    for a in [0.3, 0.6, 1.0, 1.5] {
                        out.push(Reference {
                            phi0: PI,
                            delta: 0.0,
                            duration_s: t,
                            harmonics: [a, 0.0, 0.0],
                        });
                        out.push(Reference {
                            phi0: PI,
                            delta: 0.0,
                            duration_s: t,
                            harmonics: [a, -0.5 * a, 0.0],
                        });
                    }
                }
            }
        }
        out
    }
}

/// The link-1 reference `φ*(t) = φ0 + Δ m(t/T) + Σ a_i sin(iπ t/T)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// φ0, rad (the start node's φ1).
    pub phi0: f64,
    /// Δ, rad: the net swing of link 1.
    pub delta: f64,
    /// T, s (0: a step).
    pub duration_s: f64,
    /// a1..a3, rad.
    pub harmonics: [f64; 3],
}

impl Reference {
    /// `(φ*, φ̇*)` at time t.
    pub fn at(&self, t: f64) -> (f64, f64) {
        if self.duration_s <= 0.0 {
            return (self.phi0 + self.delta, 0.0);
        }
        let tt = self.duration_s;
        let s = (t / tt).clamp(0.0, 1.0);
        let inside = t < tt;
        let m = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        let dm = if inside {
            30.0 * s * s * (1.0 - s) * (1.0 - s) / tt
        } else {
            0.0
        };
        let mut phi = self.phi0 + self.delta * m;
        let mut dphi = self.delta * dm;
        for (i, a) in self.harmonics.iter().enumerate() {
            let w = (i + 1) as f64 * PI;
            phi += a * (w * s).sin();
            if inside {
                dphi += a * w / tt * (w * s).cos();
            }
        }
        (phi, dphi)
    }
}

/// A PFL + PD throw policy: gains and reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Policy {
    /// J^P, 1/s².
    pub jp: f64,
    /// J^D, 1/s.
    pub jd: f64,
    /// The reference.
    pub reference: Reference,
}

impl Policy {
    /// `v = J^D (φ̇* − φ̇1) + J^P (φ* − φ1)`, with φ1 unwrapped.
    pub fn v(&self, x: &State, t: f64) -> f64 {
        let (phi, dphi) = self.reference.at(t);
        self.jd * (dphi - x[1]) + self.jp * (phi - x[0])
    }

    pub(crate) fn to_vec(self) -> [f64; 7] {
        let r = self.reference;
        [
            self.jp,
            self.jd,
            r.duration_s,
            r.harmonics[0],
            r.harmonics[1],
            r.harmonics[2],
            r.delta,
        ]
    }

    pub(crate) fn from_vec(v: [f64; 7], phi0: f64) -> Policy {
        Policy {
            jp: v[0].max(1.0),
            jd: v[1].max(0.5),
            reference: Reference {
                phi0,
                delta: v[6],
                duration_s: v[2].max(0.0),
                harmonics: [v[3], v[4], v[5]],
            },
        }
    }
}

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
    let mut x = *x0;
    let (mut min_v, mut t_min, mut t_land) = (f64::INFINITY, 0.0, None);
    for k in 0..n {
        let t = k as f64 * setup.ts;
        let uk = saturate(pfl.u(&x, policy.v(&x, t)), setup.torque_limit_nm);
        u.push(uk);
        x = integrate(
            &setup.plant,
            &x,
            uk,
            Vector2::zeros(),
            setup.ts,
            setup.substeps,
        );
        let v = setup.target.v(&x);
        if v < min_v {
            min_v = v;
            t_min = t + setup.ts;
        }
        if t_land.is_none() && v <= setup.c {
            t_land = Some(t + setup.ts);
        }
    }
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
    let mut x = kind.start().state();
    let mut landed = false;
    for k in 0..n {
        let t = k as f64 * ts;
        landed = landed || target.v(&x) <= c;
        let u = if landed {
            target.u(&x)
        } else {
            pfl.u(&x, policy.v(&x, t))
        };
        let u = saturate(u, limit_nm);
        xs.push(x);
        us.push(u);
        x = integrate(theta, &x, u, Vector2::zeros(), ts, 4);
    }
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
    let mut x = *x0;
    let n = ((setup.tau / setup.ts).round() as usize).min(u.len().max(1));
    let mut min_v = f64::INFINITY;
    let mut landed = None;
    for (k, uk) in u.iter().take(n).enumerate() {
        x = integrate(
            &setup.plant,
            &x,
            *uk,
            Vector2::zeros(),
            setup.ts,
            setup.substeps,
        );
        let v = setup.target.v(&x);
        min_v = min_v.min(v);
        if v <= setup.c {
            landed = Some((k + 1) as f64 * setup.ts);
            break;
        }
    }
    let mut caught = false;
    if landed.is_some() && catch_s > 0.0 {
        let v_land = setup.target.v(&x);
        caught = true;
        for _ in 0..(catch_s / setup.ts).round() as usize {
            let uk = saturate(setup.target.u(&x), setup.torque_limit_nm);
            x = integrate(
                &setup.plant,
                &x,
                uk,
                Vector2::zeros(),
                setup.ts,
                setup.substeps,
            );
            let v = setup.target.v(&x);
            if v.is_nan() || v >= setup.c_hat {
                caught = false;
                break;
            }
        }
        caught = caught && setup.target.v(&x) < v_land;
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

/// How a search is run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchOptions {
    /// Starts in S each candidate is replayed from.
    pub eval_starts: usize,
    /// Candidates kept from the coarse grid for refinement.
    pub refine_top: usize,
    /// Random local-search steps per refined candidate.
    pub refine_steps: usize,
    /// Seed.
    pub seed: u64,
    /// The evaluation starts are drawn from S enlarged by this factor (c × margin, ρ × √margin),
    /// so the chosen throw also lands from starts the observer misjudges as inside S.
    pub start_margin: f64,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            eval_starts: 24,
            refine_top: 4,
            refine_steps: 60,
            seed: 1,
            start_margin: 3.0,
        }
    }
}

/// A designed throw.
#[derive(Debug, Clone, PartialEq)]
pub struct Designed {
    /// The chosen policy.
    pub policy: Policy,
    /// Its recording from the node.
    pub recording: Recording,
    /// Fraction of the evaluation starts that landed.
    pub eval_landing_rate: f64,
    /// Candidates evaluated.
    pub evaluated: usize,
}

/// The cost of a schedule over a fixed set of starts: (fraction not caught, worst log10 min V).
fn cost(setup: &ThrowSetup, u: &[f64], starts: &[State]) -> (f64, f64) {
    let mut missed = 0usize;
    let mut worst: f64 = f64::NEG_INFINITY;
    for x0 in starts {
        let r = replay(setup, u, x0, CATCH_CHECK_S);
        if !r.caught {
            missed += 1;
        }
        worst = worst.max(r.min_v.max(1e-9).log10());
    }
    (missed as f64 / starts.len().max(1) as f64, worst)
}

/// How long the stabilizer must hold a landed throw in the search's cost, s.
const CATCH_CHECK_S: f64 = 1.0;

fn better(a: (f64, f64), b: (f64, f64)) -> bool {
    a.0 < b.0 - 1e-12 || ((a.0 - b.0).abs() <= 1e-12 && a.1 < b.1)
}

/// Searches a throw: a coarse grid over the gains and the reference templates (scored from the
/// node), then random local refinement of the best, scored by replay from starts in S.
/// `progress(done, total)` is called as candidates are evaluated.
pub fn search(
    setup: &ThrowSetup,
    set: &ThrowSet,
    opts: &SearchOptions,
    mut progress: impl FnMut(usize, usize),
) -> Designed {
    let node = setup.kind.start().state();
    let mut rng = fastrand::Rng::with_seed(opts.seed);
    let wide = ThrowSet {
        c: set.c * opts.start_margin,
        rho: set.rho * opts.start_margin.sqrt(),
    };
    let starts: Vec<State> = (0..opts.eval_starts)
        .map(|_| sample_start(&setup.model, setup.kind, &wide, &mut rng))
        .collect();
    let jps: Vec<f64> = (0..15).map(|i| 10.0 + f64::from(i) * 20.0).collect();
    let jds: Vec<f64> = (0..10).map(|i| 2.0 + f64::from(i) * 4.0).collect();
    let mut grid = Vec::new();
    for r in setup.kind.templates() {
        for &jp in &jps {
            for &jd in &jds {
                grid.push(Policy {
                    jp,
                    jd,
                    reference: r,
                });
            }
        }
    }
    let total = grid.len() + opts.refine_top * opts.refine_steps;
    // Coarse: score by how deep the nominal throw gets, on every core.
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(8);
    let chunk = grid.len().div_ceil(threads);
    let mut coarse: Vec<(f64, Policy)> = std::thread::scope(|scope| {
        let handles: Vec<_> = grid
            .chunks(chunk.max(1))
            .map(|part| {
                scope.spawn(move || {
                    part.iter()
                        .map(|p| (record(setup, p, &node).min_v, *p))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect()
    });
    let mut done = grid.len();
    progress(done, total);
    coarse.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Keep diverse seeds: the best few distinct by more than one grid step.
    let mut seeds: Vec<Policy> = Vec::new();
    for (_, p) in &coarse {
        if seeds.len() >= opts.refine_top.max(1) * 4 {
            break;
        }
        if seeds.iter().all(|s| {
            (s.jp - p.jp).abs() > 15.0 || (s.jd - p.jd).abs() > 3.0 || s.reference != p.reference
        }) {
            seeds.push(*p);
        }
    }
    // Score the seeds robustly and refine the best.
    let mut scored: Vec<((f64, f64), Policy)> = seeds
        .iter()
        .map(|p| (cost(setup, &record(setup, p, &node).u, &starts), *p))
        .collect();
    scored.sort_by(|a, b| a.0.0.total_cmp(&b.0.0).then(a.0.1.total_cmp(&b.0.1)));
    let mut best = scored[0];
    for (c0, p0) in scored.into_iter().take(opts.refine_top) {
        let (mut c, mut p) = (c0, p0);
        let mut step = 0.15;
        for _ in 0..opts.refine_steps {
            let mut v = p.to_vec();
            for (i, vi) in v.iter_mut().enumerate() {
                let scale = match i {
                    0 | 1 => *vi,
                    2 => 0.3,
                    6 => 0.0,
                    _ => 0.3,
                };
                if i == 6 || (i >= 3 && setup.kind != ThrowKind::RuToR && *vi == 0.0 && rng.bool())
                {
                    continue;
                }
                *vi += (2.0 * rng.f64() - 1.0) * step * scale.abs().max(0.05);
            }
            let cand = Policy::from_vec(v, p.reference.phi0);
            let cc = cost(setup, &record(setup, &cand, &node).u, &starts);
            if better(cc, c) {
                c = cc;
                p = cand;
            } else {
                step = (step * 0.97).max(0.02);
            }
            done += 1;
            if done % 20 == 0 {
                progress(done, total);
            }
        }
        if better(c, best.0) {
            best = (c, p);
        }
    }
    progress(total, total);
    Designed {
        policy: best.1,
        recording: record(setup, &best.1, &node),
        eval_landing_rate: 1.0 - best.0.0,
        evaluated: done,
    }
}

/// The result of checking a schedule from fresh starts in S.
#[derive(Debug, Clone, PartialEq)]
pub struct LandingReport {
    /// Starts tried.
    pub n: usize,
    /// Starts whose replay entered `V ≤ c` within τ.
    pub landed: usize,
    /// Of those, the ones the saturated stabilizer then held.
    pub caught: usize,
    /// Landing times, s, sorted.
    pub landing_times_s: Vec<f64>,
}

impl LandingReport {
    /// `caught / n`.
    pub fn rate(&self) -> f64 {
        self.caught as f64 / self.n.max(1) as f64
    }

    /// The largest landing time, s.
    pub fn max_landing_s(&self) -> f64 {
        self.landing_times_s.last().copied().unwrap_or(0.0)
    }
}

/// Replays `u` open-loop from `n` starts sampled in S (seeded), with the catch check.
pub fn landing_check(
    setup: &ThrowSetup,
    set: &ThrowSet,
    u: &[f64],
    n: usize,
    seed: u64,
) -> LandingReport {
    let mut rng = fastrand::Rng::with_seed(seed);
    let mut report = LandingReport {
        n,
        landed: 0,
        caught: 0,
        landing_times_s: Vec::new(),
    };
    for _ in 0..n {
        let x0 = sample_start(&setup.model, setup.kind, set, &mut rng);
        let r = replay(setup, u, &x0, 3.0);
        if let Some(t) = r.landed_s {
            report.landed += 1;
            report.landing_times_s.push(t);
        }
        if r.caught {
            report.caught += 1;
        }
    }
    report.landing_times_s.sort_by(f64::total_cmp);
    report
}

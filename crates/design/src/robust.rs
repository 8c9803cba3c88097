//! Closed-loop throws designed for an uncertain plant (issue 9): a nominal trajectory recorded
//! on the design model, a time-varying LQR along it, and a search that scores each candidate by
//! its worst landing rate over a set of perturbed true plants, on the real control path.
//!
//! * **Nominal trajectory.** On the controller's model θ, the PFL + PD throw of section III-C
//!   (eq. 8 corrected; [`crate::throws::Policy`]) runs from the node until the state enters the
//!   target's catch set `V ≤ c`; from there the target's stabilizer κ (saturated) takes over
//!   until the design horizon. So `x*(τ)` ends at the target node and `K(τ)` there is close to
//!   the node's LQR gain. The nominal torque may be limited below the board's limit (the
//!   *headroom*) to leave the feedback some authority.
//! * **Tracking gain.** [`crate::tvlqr::gains`] along `(x*, u*)`, with `Q = α · Q_lqr`, the LQR's
//!   `R` and terminal cost `β · P_target`.
//! * **Perturbed plants.** The nominal plant; each θi scaled by `1 ± box` alone; random plants
//!   with every θi uniform in the box; unmodelled Coulomb friction on the random plants. The
//!   board (torque limit, DAC and encoder quantization, delay) is the configured simulated one.
//! * **Trial.** The whole hybrid controller (observer, supervisor, tracked throw) on the
//!   simulated board, through [`pendubot_runner::ControlLoop`], from a start sampled in an
//!   enlarged throw set S: the throw counts as landed when the supervisor catches at the target
//!   node (D_c) before the time-out and the catch then holds for [`HOLD_S`].
//! * **Choice.** The candidate with the best worst-plant landing rate (then the best mean, then
//!   the deepest worst `min V`). Where it misses on some plants, further members of the throw
//!   family are chosen greedily to cover them ([`design_family`]).

use crate::throws::{Policy, ThrowKind, ThrowSet, record_nominal, sample_start};
use crate::tvlqr::{TvlqrWeights, gains};
use pendubot_control::supervisor::Schedules;
use pendubot_control::{Hybrid, HybridParams, Q, Schedule, Stabilizer, Tracking};
use pendubot_daq::sim::{SimBoard, SimSettings};
use pendubot_log::NoLog;
use pendubot_model::{State, Theta};
use pendubot_planner::NoPlans;
use pendubot_rt::VirtualClock;
use pendubot_runner::bench::par_map;
use pendubot_runner::sim::{period_ns, sim_runner};
use pendubot_runner::{ControlLoop, Runtime};
use std::ops::ControlFlow;

/// How long a catch must hold after landing for the trial to count, s.
pub const HOLD_S: f64 = 1.0;

/// A candidate closed-loop throw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The model the nominal trajectory and the TVLQR are computed on: the controller's θ, or
    /// (for further family members) a plant of the uncertainty set the first member misses.
    pub model: Theta,
    /// The PFL + PD policy whose motion on the model is the nominal trajectory.
    pub policy: Policy,
    /// α: `Q = α · Q_lqr` along the trajectory.
    pub q_scale: f64,
    /// β: terminal cost `β · P_target`.
    pub terminal_scale: f64,
    /// The nominal torque's limit as a fraction of the board's (headroom for the feedback).
    pub headroom: f64,
}

/// What a candidate is built and judged with.
#[derive(Debug, Clone)]
pub struct RobustSetup {
    /// Which throw.
    pub kind: ThrowKind,
    /// The controller's model θ (nominal trajectory, linearization, PFL).
    pub model: Theta,
    /// The controller the throw runs in (its schedule of `kind` is replaced per candidate).
    pub params: HybridParams,
    /// The simulated board the perturbed plants are built on.
    pub board: SimSettings,
    /// The target node's stabilizer.
    pub target: Stabilizer,
    /// The target's catch level c.
    pub c: f64,
    /// The LQR weights `diag(Q)` and `R` of the node designs (scaled by α for tracking).
    pub lqr_q: [f64; 4],
    /// `R`.
    pub lqr_r: f64,
    /// The nominal trajectory's length, s.
    pub horizon_s: f64,
    /// The throw set S starts are sampled from (already enlarged as wanted).
    pub starts_set: ThrowSet,
}

/// The perturbed true plants a design is judged on.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantSet {
    /// A short name per plant (`nominal`, `theta3x0.80`, `random7`, …).
    pub names: Vec<String>,
    /// The simulated boards.
    pub boards: Vec<SimSettings>,
    /// Whether each plant lies in the inner half of the box (every θi within `1 ± box/2`):
    /// the plants a rig is most likely to be, which the first member must cover.
    pub inner: Vec<bool>,
}

/// The uncertainty box of a design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uncertainty {
    /// Each θi within `1 ± box`.
    pub box_rel: f64,
    /// Random plants in the box.
    pub random_plants: usize,
    /// Unmodelled Coulomb friction on the random plants, N·m, each joint uniform in `[0, c]`.
    pub coulomb_nm: [f64; 2],
    /// Seed of the random plants.
    pub seed: u64,
}

impl PlantSet {
    /// The nominal plant; each θi alone scaled by `1 ± box/2` and `1 ± box`; and
    /// `random_plants` random plants, each with every θi scaled by `1 + box · ρ · U(−1, 1)`
    /// for a radius ρ ~ U(0, 1) of its own (so that they are denser near the model, as a rig's
    /// error is), with Coulomb friction. All on `board`.
    pub fn new(model: &Theta, board: &SimSettings, u: &Uncertainty) -> PlantSet {
        let nominal = model.to_array();
        let mut set = PlantSet {
            names: vec!["nominal".to_string()],
            boards: vec![SimSettings {
                plant: *model,
                ..board.clone()
            }],
            inner: vec![true],
        };
        for i in 0..7 {
            for s in [
                1.0 - u.box_rel,
                1.0 - 0.5 * u.box_rel,
                1.0 + 0.5 * u.box_rel,
                1.0 + u.box_rel,
            ] {
                let mut t = nominal;
                t[i] *= s;
                set.names.push(format!("theta{}x{s:.2}", i + 1));
                set.boards.push(SimSettings {
                    plant: Theta::from_array(t, model.gravity),
                    ..board.clone()
                });
                set.inner.push((s - 1.0).abs() <= 0.5 * u.box_rel + 1e-12);
            }
        }
        let mut rng = fastrand::Rng::with_seed(u.seed);
        for j in 0..u.random_plants {
            let radius = u.box_rel * rng.f64();
            let f: [f64; 7] = std::array::from_fn(|_| radius * (2.0 * rng.f64() - 1.0));
            let t: [f64; 7] = std::array::from_fn(|i| nominal[i] * (1.0 + f[i]));
            let coulomb = [u.coulomb_nm[0] * rng.f64(), u.coulomb_nm[1] * rng.f64()];
            set.names.push(format!("random{j}"));
            set.boards.push(SimSettings {
                plant: Theta::from_array(t, model.gravity),
                coulomb_friction_nm: coulomb,
                ..board.clone()
            });
            set.inner
                .push(f.iter().all(|v| v.abs() <= 0.5 * u.box_rel + 1e-12));
        }
        set
    }
}

/// Builds the tracked schedule of a candidate: its nominal trajectory on the model and the
/// TVLQR gains along it. None when the recursion fails.
pub fn build(setup: &RobustSetup, cand: &Candidate) -> Option<Schedule> {
    let limit = setup.params.torque_limit_nm * cand.headroom;
    let (xs, us) = record_nominal(
        &cand.model,
        setup.kind,
        &cand.policy,
        &setup.target,
        setup.c,
        setup.params.ts,
        limit,
        setup.horizon_s,
    );
    let w = TvlqrWeights {
        q: setup.lqr_q.map(|q| q * cand.q_scale),
        r: setup.lqr_r,
        terminal_scale: cand.terminal_scale,
    };
    let k = gains(&cand.model, &xs, &us, setup.params.ts, &w, &setup.target.p).ok()?;
    Some(Schedule {
        u: us,
        x: xs,
        k,
        ts: setup.params.ts,
    })
}

/// The controller of `setup` with `family` as the throw of its kind.
pub fn with_family(setup: &RobustSetup, family: Vec<Schedule>) -> HybridParams {
    let mut p = setup.params.clone();
    p.tracking = Tracking::Tvlqr;
    let s: &mut Schedules = &mut p.schedules;
    match setup.kind {
        ThrowKind::RToU => s.r_to_u = family,
        ThrowKind::UrToR => s.ur_to_r = family,
        ThrowKind::RuToR => s.ru_to_r = family,
    }
    p
}

/// The outcome of one trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trial {
    /// The supervisor caught at the target before any time-out, and the catch held.
    pub landed: bool,
    /// τ at the catch, s.
    pub tau_catch_s: Option<f64>,
    /// The smallest `V` of the target seen by the controller during the throw.
    pub min_v: f64,
}

/// Runs the whole controller `params` on `board` from `x0` until its first throw of `kind`
/// is caught and held, or times out (or the controller never throws within `budget_s`).
pub fn trial(
    params: &HybridParams,
    kind: ThrowKind,
    board: &SimSettings,
    x0: &State,
    budget_s: f64,
) -> Trial {
    let ts = params.ts;
    let target_q = match kind {
        ThrowKind::RToU => Q::CatchUpright,
        _ => Q::CatchRest,
    };
    let throw_q = match kind {
        ThrowKind::RToU => Q::ThrowRToU,
        _ => Q::ThrowFromSaddle,
    };
    let miss = Trial {
        landed: false,
        tau_catch_s: None,
        min_v: f64::INFINITY,
    };
    let Ok(b) = SimBoard::new(board.clone(), ts, *x0, Vec::new()) else {
        return miss;
    };
    let lp = ControlLoop::new(b, Hybrid::new(params.clone()));
    // The one runtime, in virtual time, without a planner: the throw as the loop runs it.
    let mut rt = Runtime::new(lp, NoPlans, NoLog, period_ns(ts)).with_duration(Some(budget_s));
    let mut thrown_at: Option<u64> = None;
    let mut caught_at: Option<u64> = None;
    let mut min_v = f64::INFINITY;
    let mut landed = None;
    let hold = (HOLD_S / ts).round() as u64;
    rt.run(&mut sim_runner(VirtualClock::new(0), ts), |p, _| {
        let k = p.k;
        if let Some(j) = p.out.jump {
            match (thrown_at, caught_at) {
                (None, _) if j.to.q == throw_q => thrown_at = Some(k),
                (Some(_), None) if j.from.q == throw_q => {
                    if j.to.q != target_q {
                        return ControlFlow::Break(());
                    }
                    caught_at = Some(k);
                }
                // Left the catch before it held.
                (Some(_), Some(_)) => return ControlFlow::Break(()),
                _ => {}
            }
        }
        if thrown_at.is_some() && caught_at.is_none() {
            let v = if target_q.is_upright() {
                p.out.v_u
            } else {
                p.out.v_r
            };
            min_v = min_v.min(v);
        }
        if let (Some(kt), Some(kc)) = (thrown_at, caught_at)
            && k >= kc + hold
        {
            landed = Some((kc - kt) as f64 * ts);
            return ControlFlow::Break(());
        }
        ControlFlow::Continue(())
    });
    match landed {
        Some(tau) => Trial {
            landed: true,
            tau_catch_s: Some(tau),
            min_v,
        },
        None => Trial { min_v, ..miss },
    }
}

/// A candidate's trials: per plant, per start.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// `landed[plant][start]`.
    pub landed: Vec<Vec<bool>>,
    /// The worst (largest) log10 of the smallest V reached, over all trials.
    pub worst_log_min_v: f64,
    /// The slowest catch, τ, s.
    pub slowest_catch_s: f64,
}

impl Score {
    /// The landing rate on each plant.
    pub fn rates(&self) -> Vec<f64> {
        self.landed
            .iter()
            .map(|r| r.iter().filter(|l| **l).count() as f64 / r.len().max(1) as f64)
            .collect()
    }

    /// The worst plant's landing rate.
    pub fn worst(&self) -> f64 {
        self.rates().into_iter().fold(1.0, f64::min)
    }

    /// The mean landing rate.
    pub fn mean(&self) -> f64 {
        let r = self.rates();
        r.iter().sum::<f64>() / r.len().max(1) as f64
    }

    /// The number of plants landed from at least half the starts.
    pub fn covered(&self) -> usize {
        self.rates().iter().filter(|r| **r >= 0.5).count()
    }

    /// The worst rate over the plants flagged `inner`.
    pub fn worst_inner(&self, inner: &[bool]) -> f64 {
        self.rates()
            .into_iter()
            .zip(inner)
            .filter(|(_, i)| **i)
            .fold(1.0, |m, (r, _)| m.min(r))
    }

    /// Orders scores: the worst rate over the inner half of the box, then the mean rate over
    /// all plants, then the plants covered, then depth.
    pub fn key(&self, inner: &[bool]) -> [f64; 4] {
        [
            self.worst_inner(inner),
            self.mean(),
            self.covered() as f64,
            -self.worst_log_min_v,
        ]
    }
}

/// Whether `a` is better than `b` by [`Score::key`] (lexicographic).
pub fn better(a: &Score, b: &Score, inner: &[bool]) -> bool {
    for (x, y) in a.key(inner).into_iter().zip(b.key(inner)) {
        if x > y + 1e-12 {
            return true;
        }
        if x < y - 1e-12 {
            return false;
        }
    }
    false
}

/// The fixed starts of a design: `n` per plant, sampled in the enlarged throw set (seeded).
pub fn starts(setup: &RobustSetup, n: usize, seed: u64) -> Vec<State> {
    let mut rng = fastrand::Rng::with_seed(seed);
    (0..n)
        .map(|_| sample_start(&setup.model, setup.kind, &setup.starts_set, &mut rng))
        .collect()
}

/// The time budget of one trial: the supervisor may first catch at the node, then the throw
/// runs to its time-out, then the catch must hold.
fn budget(setup: &RobustSetup) -> f64 {
    0.5 + setup.horizon_s + HOLD_S
}

/// Scores a throw family on every plant from every start, on `threads` threads (the result
/// does not depend on their number).
pub fn score(
    setup: &RobustSetup,
    family: &[Schedule],
    plants: &PlantSet,
    starts: &[State],
    threads: usize,
) -> Score {
    let params = with_family(setup, family.to_vec());
    let jobs: Vec<(usize, usize)> = (0..plants.boards.len())
        .flat_map(|p| (0..starts.len()).map(move |s| (p, s)))
        .collect();
    let b = budget(setup);
    let results = par_map(jobs.len(), threads, &|_| {}, |i| {
        let (p, s) = jobs[i];
        trial(&params, setup.kind, &plants.boards[p], &starts[s], b)
    });
    let mut landed = vec![vec![false; starts.len()]; plants.boards.len()];
    let mut worst: f64 = f64::NEG_INFINITY;
    let mut slowest: f64 = 0.0;
    for (&(p, s), t) in jobs.iter().zip(&results) {
        landed[p][s] = t.landed;
        worst = worst.max(t.min_v.max(1e-9).log10());
        if let Some(tc) = t.tau_catch_s {
            slowest = slowest.max(tc);
        }
    }
    Score {
        landed,
        worst_log_min_v: worst,
        slowest_catch_s: slowest,
    }
}

/// How a robust search is run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustOptions {
    /// Seeds kept from the nominal coarse grid.
    pub seeds: usize,
    /// Starts per plant.
    pub starts_per_plant: usize,
    /// Random local-search steps on the best candidate.
    pub refine_steps: usize,
    /// Seed.
    pub seed: u64,
    /// Threads.
    pub threads: usize,
    /// Most members of the throw family.
    pub family_max: usize,
}

impl Default for RobustOptions {
    fn default() -> Self {
        RobustOptions {
            seeds: 6,
            starts_per_plant: 2,
            refine_steps: 24,
            seed: 1,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            family_max: 3,
        }
    }
}

/// The tracking weights tried on every seed: (α, β, headroom).
pub const WEIGHT_GRID: [(f64, f64, f64); 8] = [
    (1.0, 1.0, 1.0),
    (10.0, 1.0, 1.0),
    (100.0, 1.0, 1.0),
    (10.0, 30.0, 1.0),
    (100.0, 30.0, 1.0),
    (1000.0, 30.0, 1.0),
    (100.0, 1.0, 0.8),
    (1000.0, 1.0, 0.8),
];

/// The tracking weights tried for further family members (α, β, headroom).
pub const ALT_WEIGHTS: [(f64, f64, f64); 3] =
    [(10.0, 1.0, 1.0), (100.0, 1.0, 0.8), (100.0, 30.0, 1.0)];

/// One evaluated candidate.
#[derive(Debug, Clone)]
pub struct Evaluated {
    /// The candidate.
    pub candidate: Candidate,
    /// Its schedule.
    pub schedule: Schedule,
    /// Its score as the only member of the family.
    pub score: Score,
}

/// A designed throw family.
#[derive(Debug, Clone)]
pub struct Family {
    /// The members, in the order the supervisor tries them.
    pub members: Vec<Evaluated>,
    /// The family's score (a trial counts as landed when any member lands it, as the
    /// supervisor moves on to the next member after a miss).
    pub covered: Vec<Vec<bool>>,
    /// Candidates evaluated.
    pub evaluated: usize,
}

impl Family {
    /// The landing rate per plant with the whole family.
    pub fn rates(&self) -> Vec<f64> {
        self.covered
            .iter()
            .map(|r| r.iter().filter(|l| **l).count() as f64 / r.len().max(1) as f64)
            .collect()
    }
}

/// Searches a closed-loop throw family: nominal seeds from the PFL + PD grid, each tried with
/// the tracking weights of [`WEIGHT_GRID`] on the perturbed plants, random local refinement of
/// the best, then greedy family members for the plants it misses. `progress(done, total)`.
pub fn design_family(
    setup: &RobustSetup,
    plants: &PlantSet,
    seeds: &[Policy],
    opts: &RobustOptions,
    mut progress: impl FnMut(usize, usize),
) -> Option<Family> {
    let st = starts(setup, opts.starts_per_plant, opts.seed ^ 0x51a7);
    let total = seeds.len() * WEIGHT_GRID.len() + opts.refine_steps;
    let mut done = 0;
    let mut all: Vec<Evaluated> = Vec::new();
    let eval = |cand: Candidate| -> Option<Evaluated> {
        let schedule = build(setup, &cand)?;
        let score = score(
            setup,
            std::slice::from_ref(&schedule),
            plants,
            &st,
            opts.threads,
        );
        Some(Evaluated {
            candidate: cand,
            schedule,
            score,
        })
    };
    // Every seed with every weight triple, on one design model.
    let grid = |model: Theta, weights: &'static [(f64, f64, f64)]| -> Vec<Candidate> {
        seeds
            .iter()
            .flat_map(|policy| {
                weights
                    .iter()
                    .map(move |&(q_scale, terminal_scale, headroom)| Candidate {
                        model,
                        policy: *policy,
                        q_scale,
                        terminal_scale,
                        headroom,
                    })
            })
            .collect()
    };
    for cand in grid(setup.model, &WEIGHT_GRID) {
        all.extend(eval(cand));
        done += 1;
        progress(done, total);
    }
    let mut best = all.iter().cloned().reduce(|a, b| {
        if better(&b.score, &a.score, &plants.inner) {
            b
        } else {
            a
        }
    })?;
    // Local refinement of the best: policy and weights perturbed together.
    let mut rng = fastrand::Rng::with_seed(opts.seed);
    let mut step = 0.15;
    for _ in 0..opts.refine_steps {
        let c = best.candidate;
        let mut v = c.policy.to_vec();
        for (i, vi) in v.iter_mut().enumerate() {
            if i == 6 {
                continue; // the net swing Δ stays
            }
            let scale = match i {
                0 | 1 => vi.abs(),
                _ => 0.3,
            };
            if i >= 3 && setup.kind != ThrowKind::RuToR && *vi == 0.0 && rng.bool() {
                continue;
            }
            *vi += (2.0 * rng.f64() - 1.0) * step * scale.max(0.05);
        }
        let cand = Candidate {
            model: c.model,
            policy: Policy::from_vec(v, c.policy.reference.phi0),
            q_scale: (c.q_scale * (1.0 + step * 4.0 * (2.0 * rng.f64() - 1.0))).clamp(0.1, 1e5),
            terminal_scale: (c.terminal_scale * (1.0 + step * 4.0 * (2.0 * rng.f64() - 1.0)))
                .clamp(0.01, 1e4),
            headroom: (c.headroom + step * 0.3 * (2.0 * rng.f64() - 1.0)).clamp(0.6, 1.0),
        };
        if let Some(e) = eval(cand) {
            if better(&e.score, &best.score, &plants.inner) {
                best = e.clone();
            } else {
                step = (step * 0.95).max(0.03);
            }
            all.push(e);
        }
        done += 1;
        progress(done, total);
    }
    // Further members: the same seeds and weights with the nominal trajectory designed on
    // the plants the best candidate misses (worst first).
    if opts.family_max > 1 {
        let rates = best.score.rates();
        let mut missed: Vec<usize> = (0..rates.len()).filter(|i| rates[*i] < 1.0).collect();
        missed.sort_by(|a, b| rates[*a].total_cmp(&rates[*b]));
        let models: Vec<Theta> = missed
            .iter()
            .take(2 * (opts.family_max - 1))
            .map(|i| plants.boards[*i].plant)
            .collect();
        let extra = models.len() * seeds.len() * ALT_WEIGHTS.len();
        for model in models {
            for cand in grid(model, &ALT_WEIGHTS) {
                all.extend(eval(cand));
                done += 1;
                progress(done, total + extra);
            }
        }
    }
    // Greedy family: add the member that lands the most of what the family still misses.
    let mut covered = best.score.landed.clone();
    let mut members = vec![best];
    while members.len() < opts.family_max.max(1) {
        let missing: usize = covered.iter().flatten().filter(|l| !**l).count();
        if missing == 0 {
            break;
        }
        let gain = |e: &Evaluated| -> usize {
            e.score
                .landed
                .iter()
                .flatten()
                .zip(covered.iter().flatten())
                .filter(|(l, c)| **l && !**c)
                .count()
        };
        let Some(next) = all.iter().max_by_key(|e| gain(e)).filter(|e| gain(e) > 0) else {
            break;
        };
        for (row, nrow) in covered.iter_mut().zip(&next.score.landed) {
            for (c, n) in row.iter_mut().zip(nrow) {
                *c |= *n;
            }
        }
        members.push(next.clone());
    }
    Some(Family {
        members,
        covered,
        evaluated: all.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::configured::robust_setup;
    use crate::throws::Reference;
    use pendubot_config::{Override, ScheduleRequirement, load};
    use std::path::Path;

    fn config() -> pendubot_config::Config {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
        load(&path, &[] as &[Override], ScheduleRequirement::Ignored).unwrap()
    }

    #[test]
    fn the_plant_set_has_the_corners_and_flags_the_inner_half() {
        let c = config();
        let u = Uncertainty {
            box_rel: 0.2,
            random_plants: 10,
            coulomb_nm: [0.05, 0.02],
            seed: 3,
        };
        let set = PlantSet::new(&c.plant, &c.sim, &u);
        assert_eq!(set.boards.len(), 1 + 28 + 10);
        let i = set.names.iter().position(|n| n == "theta3x1.20").unwrap();
        assert!((set.boards[i].plant.theta3 / c.plant.theta3 - 1.2).abs() < 1e-12);
        assert!(!set.inner[i]);
        let j = set.names.iter().position(|n| n == "theta3x0.90").unwrap();
        assert!(set.inner[j]);
        for (b, inner) in set.boards[29..].iter().zip(&set.inner[29..]) {
            let f: Vec<f64> = b
                .plant
                .to_array()
                .iter()
                .zip(c.plant.to_array())
                .map(|(a, n)| a / n - 1.0)
                .collect();
            assert!(f.iter().all(|v| v.abs() <= 0.2 + 1e-12));
            assert_eq!(*inner, f.iter().all(|v| v.abs() <= 0.1 + 1e-12));
            assert!(b.coulomb_friction_nm[0] <= 0.05 && b.coulomb_friction_nm[1] <= 0.02);
        }
    }

    #[test]
    fn a_built_throw_ends_at_its_target_and_its_trial_lands_on_the_nominal_plant() {
        let c = config();
        let setup = robust_setup(&c, ThrowKind::RToU, 3.0).unwrap();
        let cand = Candidate {
            model: c.plant,
            policy: Policy {
                jp: 31.7,
                jd: 25.9,
                reference: Reference {
                    phi0: std::f64::consts::PI,
                    delta: -std::f64::consts::PI,
                    duration_s: 0.205,
                    harmonics: [0.0, 0.038, 0.0],
                },
            },
            q_scale: 7.3,
            terminal_scale: 21.7,
            headroom: 1.0,
        };
        let s = build(&setup, &cand).unwrap();
        assert!(s.is_tracked());
        assert_eq!(
            s.u.len(),
            (setup.horizon_s / setup.params.ts).round() as usize
        );
        let last = s.x.last().unwrap();
        assert!(
            setup.target.v(last) < 0.01 * setup.c,
            "V = {}",
            setup.target.v(last)
        );
        let params = with_family(&setup, vec![s.clone()]);
        let x0 = pendubot_model::Equilibrium::Rest.state();
        let t = trial(&params, ThrowKind::RToU, &setup.board, &x0, 3.5);
        assert!(t.landed, "{t:?}");
        assert!(t.tau_catch_s.is_some_and(|tc| tc > 0.1 && tc < 1.5));
        // The same trajectory replayed open-loop on a plant with link 1 20 % heavier misses;
        // tracked, it lands.
        let mut heavy = setup.board.clone();
        heavy.plant.theta1 *= 1.2;
        let mut open = params.clone();
        open.tracking = Tracking::OpenLoop;
        assert!(!trial(&open, ThrowKind::RToU, &heavy, &x0, 3.5).landed);
        assert!(c.gains.l_throw.is_some());
        assert!(trial(&params, ThrowKind::RToU, &heavy, &x0, 3.5).landed);
    }
}

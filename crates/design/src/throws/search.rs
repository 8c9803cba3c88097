//! The search over throw policies, scored by open-loop replay from starts in S, and the final
//! landing check.

use super::{Policy, Recording, ThrowKind, ThrowSet, ThrowSetup, record, replay, sample_start};
use pendubot_model::State;
use pendubot_runner::bench::par_map;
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
    let mut coarse: Vec<(f64, Policy)> = par_map(grid.len(), threads, &|_| {}, |i| {
        (record(setup, &grid[i], &node).min_v, grid[i])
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

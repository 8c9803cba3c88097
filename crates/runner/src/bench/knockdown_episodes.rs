//! `bench knockdown`: 60 s episodes in which scripted resets knock the arm to random angles;
//! the score is the uptime.

use super::{Bench, Failure, Quantiles, command, linspace, par_map, run_seed};
use crate::sim::SimRun;
use pendubot_daq::DaqError;
use pendubot_daq::sim::{PidReset, Reset, ResetLaw, Script};
use pendubot_model::{State, wrap_angle};
use serde::Serialize;

/// `bench knockdown`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnockdownOptions {
    /// Episodes.
    pub runs: usize,
    /// The bench's seed; episode i uses [`run_seed`]`(seed, i)`.
    pub seed: u64,
    /// Drawn length of link 1, m (the scene's, `pendubot_log::SceneOptions`).
    pub l1_m: f64,
    /// Drawn length of link 2, m.
    pub l2_m: f64,
    /// The protocol: resets and their law.
    pub protocol: KnockdownProtocol,
}

/// The knock-down protocols.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum KnockdownProtocol {
    /// This project's (`bench knockdown` without `--protocol`): resets by a critically damped
    /// PD shaped by the true plant ([`ResetLaw::Pd`]).
    #[default]
    Pendubot,
    /// The ICRA 2025 global-policy protocol (`leaderboard/pendubot/simulation_v3`, the
    /// `GlobalPolicyTestingControllerV2`): resets by its PID with gravity compensation on both
    /// joints at 500 Hz ([`PidReset::ICRA2025`]), each starting on the 2 ms grid, toward
    /// joint angles U[−π, π) in its coordinates (hanging = 0).
    Icra2025Sim,
}

impl KnockdownProtocol {
    /// The name `--protocol` takes.
    pub fn name(self) -> &'static str {
        match self {
            KnockdownProtocol::Pendubot => "pendubot",
            KnockdownProtocol::Icra2025Sim => "icra2025-sim",
        }
    }

    /// The resets' law.
    pub fn reset_law(self) -> ResetLaw {
        match self {
            KnockdownProtocol::Pendubot => ResetLaw::Pd,
            KnockdownProtocol::Icra2025Sim => ResetLaw::Pid(PidReset::ICRA2025),
        }
    }

    /// The resets of episode `seed` under this protocol.
    pub fn resets(self, seed: u64) -> Vec<Reset> {
        let resets = knockdown_resets(seed);
        match self {
            KnockdownProtocol::Pendubot => resets,
            KnockdownProtocol::Icra2025Sim => {
                let dt = PidReset::ICRA2025.sample_s;
                resets
                    .into_iter()
                    .map(|r| Reset {
                        // The first 500 Hz step at or after the drawn time.
                        t_start_s: (r.t_start_s / dt - 1e-9).ceil() * dt,
                        duration_s: r.duration_s,
                        // q1 = φ1 − π: the protocol's q1* in [−π, π) is φ1* = q1* + π.
                        target: [r.target[0] + std::f64::consts::PI, r.target[1]],
                    })
                    .collect()
            }
        }
    }
}

/// Episode length, s.
pub const KNOCKDOWN_DURATION_S: f64 = 60.0;
/// Resets per episode.
pub const KNOCKDOWN_RESETS: usize = 15;
/// Length of a reset, s.
pub const KNOCKDOWN_RESET_S: f64 = 0.2;
/// "Up" while the tip height exceeds this fraction of `l1 + l2`.
pub const KNOCKDOWN_UP_FRACTION: f64 = 0.9;
/// A swing-up (and a recovery) is an entry into "up" that stays up at least this long, s; a
/// spinning arm passing through the line counts as uptime but not as a swing-up.
pub const KNOCKDOWN_HOLD_S: f64 = 0.5;

/// The resets of episode `seed`: at `linspace(3.75, 56.25, 15)` each jittered by U(−1, 1) s,
/// 0.2 s long, toward joint angles U[−π, π).
pub fn knockdown_resets(seed: u64) -> Vec<Reset> {
    let mut rng = fastrand::Rng::with_seed(seed);
    let pi = std::f64::consts::PI;
    linspace(3.75, 56.25, KNOCKDOWN_RESETS)
        .into_iter()
        .map(|t| {
            let t_start_s = t + (2.0 * rng.f64() - 1.0);
            let target = [rng.f64() * 2.0 * pi - pi, rng.f64() * 2.0 * pi - pi];
            Reset {
                t_start_s,
                duration_s: KNOCKDOWN_RESET_S,
                target,
            }
        })
        .collect()
}

/// The tip's height above joint 1, m: `l1 cos φ1 + l2 cos(φ1 + φ2)` (φ1 from upright).
#[inline]
pub fn tip_height(l1: f64, l2: f64, x: &State) -> f64 {
    l1 * x[0].cos() + l2 * (x[0] + x[2]).cos()
}

/// One knock-down episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KnockdownEpisode {
    /// The episode's seed.
    pub seed: u64,
    /// `uptime_s / 60`.
    pub score: f64,
    /// Time the tip spent above the line, s.
    pub uptime_s: f64,
    /// Entries into "up" held at least [`KNOCKDOWN_HOLD_S`].
    pub swingups: usize,
    /// For each reset after which the arm came up before the next one: time from the reset's
    /// end to being up, s.
    pub recovery_s: Vec<f64>,
    /// Resets after which the arm did not come up before the next reset (or the end).
    pub unrecovered: usize,
    /// `pendubot sim …` that runs the episode again.
    pub command: String,
    /// The true plant's final state, angles wrapped.
    pub final_state: [f64; 4],
}

/// The report of `bench knockdown`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KnockdownReport {
    /// The protocol (`pendubot`, `icra2025-sim`).
    pub protocol: &'static str,
    /// Episodes.
    pub runs: usize,
    /// Mean of the episodes' scores.
    pub score: f64,
    /// Mean uptime per episode, s.
    pub uptime_s: f64,
    /// Swing-ups (entries into "up" held at least 0.5 s) over all episodes.
    pub swingups: usize,
    /// Recovery times over all episodes.
    pub recovery_s: Quantiles,
    /// Resets not recovered from over all episodes.
    pub unrecovered: usize,
    /// The link lengths the "up" line uses, m.
    pub link_lengths_m: [f64; 2],
    /// Every episode.
    pub episodes: Vec<KnockdownEpisode>,
    /// Episodes with a reset not recovered from.
    pub failures: Vec<Failure>,
}

/// One period of a recorded knock-down episode (for the strip plot).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    /// Time, s.
    pub t: f64,
    /// True φ1, φ2 (wrapped), rad.
    pub phi: [f64; 2],
    /// Tip height / (l1 + l2).
    pub height: f64,
    /// The supervisor's q.
    pub q: i8,
}

/// Runs one episode; with `trace`, records every `decimate`-th period.
fn knockdown_episode(
    bench: &Bench,
    opts: &KnockdownOptions,
    seed: u64,
    mut trace: Option<(&mut Vec<TracePoint>, u64)>,
) -> Result<KnockdownEpisode, DaqError> {
    let resets = opts.protocol.resets(seed);
    let script = Script {
        resets: resets.clone(),
        reset_law: opts.protocol.reset_law(),
        ..Script::default()
    };
    let mut settings = bench.sim.clone();
    settings.seed = seed;
    let run = SimRun {
        x0: pendubot_model::Equilibrium::Rest.state(),
        duration_s: KNOCKDOWN_DURATION_S,
        pulses: Vec::new(),
        safety: None,
    };
    let ts = bench.params.ts;
    let line = KNOCKDOWN_UP_FRACTION * (opts.l1_m + opts.l2_m);
    let mut up_periods = 0u64;
    let mut up_since: Option<f64> = None;
    let mut up_entries: Vec<f64> = Vec::new();
    let summary = bench.simulate(settings, &run, &script, |p, board| {
        // The true state sampled at the start of period k, t = k T_s.
        let x = board.true_state();
        let h = tip_height(opts.l1_m, opts.l2_m, &x);
        let up = h > line;
        let t = p.k as f64 * ts;
        if up {
            up_periods += 1;
            if up_since.is_none() {
                up_since = Some(t);
            }
        } else if let Some(t0) = up_since.take()
            && t - t0 >= KNOCKDOWN_HOLD_S
        {
            up_entries.push(t0);
        }
        if let Some((points, every)) = trace.as_mut()
            && p.k % *every == 0
        {
            points.push(TracePoint {
                t,
                phi: [wrap_angle(x[0]), wrap_angle(x[2])],
                height: h / (opts.l1_m + opts.l2_m),
                q: p.out.mode.q.value(),
            });
        }
    })?;
    if let Some(t0) = up_since
        && KNOCKDOWN_DURATION_S - t0 >= KNOCKDOWN_HOLD_S
    {
        up_entries.push(t0);
    }
    let mut recovery_s = Vec::new();
    let mut unrecovered = 0;
    for (k, r) in resets.iter().enumerate() {
        let end = r.t_start_s + r.duration_s;
        let next = resets
            .get(k + 1)
            .map_or(KNOCKDOWN_DURATION_S, |n| n.t_start_s);
        match up_entries.iter().find(|&&t| t >= end && t < next) {
            Some(t) => recovery_s.push(t - end),
            None => unrecovered += 1,
        }
    }
    let uptime_s = up_periods as f64 * ts;
    let mut args = vec![
        "--start".to_string(),
        "rest".into(),
        "--seed".into(),
        seed.to_string(),
        "--duration".into(),
        format!("{KNOCKDOWN_DURATION_S:?}"),
    ];
    if opts.protocol == KnockdownProtocol::Icra2025Sim {
        args.extend(["--reset-law".into(), "icra2025".into()]);
    }
    for r in &resets {
        args.push("--reset".into());
        args.push(format!(
            "{:?}:{:?}:{:?}:{:?}",
            r.t_start_s, r.duration_s, r.target[0], r.target[1]
        ));
    }
    Ok(KnockdownEpisode {
        seed,
        score: uptime_s / KNOCKDOWN_DURATION_S,
        uptime_s,
        swingups: up_entries.len(),
        recovery_s,
        unrecovered,
        command: command(&bench.command_prefix, &args),
        final_state: summary.final_state,
    })
}

/// `bench knockdown`.
pub fn knockdown(
    bench: &Bench,
    opts: &KnockdownOptions,
    done: &(dyn Fn(usize) + Sync),
) -> Result<KnockdownReport, DaqError> {
    let episodes = par_map(opts.runs, bench.jobs, done, |i| {
        knockdown_episode(bench, opts, run_seed(opts.seed, i), None)
    })
    .into_iter()
    .collect::<Result<Vec<_>, _>>()?;
    let n = episodes.len().max(1) as f64;
    let recoveries: Vec<f64> = episodes
        .iter()
        .flat_map(|e| e.recovery_s.iter().copied())
        .collect();
    let failures = episodes
        .iter()
        .filter(|e| e.unrecovered > 0)
        .map(|e| Failure {
            seed: e.seed,
            command: e.command.clone(),
            final_state: e.final_state,
        })
        .collect();
    Ok(KnockdownReport {
        protocol: opts.protocol.name(),
        runs: opts.runs,
        score: episodes.iter().map(|e| e.score).sum::<f64>() / n,
        uptime_s: episodes.iter().map(|e| e.uptime_s).sum::<f64>() / n,
        swingups: episodes.iter().map(|e| e.swingups).sum(),
        recovery_s: Quantiles::of(&recoveries),
        unrecovered: episodes.iter().map(|e| e.unrecovered).sum(),
        link_lengths_m: [opts.l1_m, opts.l2_m],
        episodes,
        failures,
    })
}

/// Episode `seed` again, recording every `decimate`-th period (the strip plot).
pub fn knockdown_trace(
    bench: &Bench,
    opts: &KnockdownOptions,
    seed: u64,
    decimate: u64,
) -> Result<(KnockdownEpisode, Vec<Reset>, Vec<TracePoint>), DaqError> {
    let mut points = Vec::new();
    let e = knockdown_episode(bench, opts, seed, Some((&mut points, decimate.max(1))))?;
    Ok((e, opts.protocol.resets(seed), points))
}

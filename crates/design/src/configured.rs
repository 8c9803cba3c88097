//! The design tools driven by a loaded configuration, as `pendubot design` and the tests use
//! them: the PFL is computed from the controller's model `[plant]`, the motion happens on the
//! simulated board's true plant `[sim.plant]` with its torque limit, and the catch and throw sets
//! come from the sets file.

use crate::robust::{RobustSetup, Uncertainty};
use crate::throws::{
    Designed, LandingReport, Policy, SearchOptions, ThrowKind, ThrowSet, ThrowSetup,
};
use pendubot_config::Config;
use pendubot_control::Schedule;
use pendubot_control::supervisor::Schedules;
use pendubot_runner::bench::par_map;

/// The setup of one throw from the configuration.
pub fn throw_setup(c: &Config, kind: ThrowKind) -> (ThrowSetup, ThrowSet) {
    let s = &c.sets;
    let (target, catch, c_hat, tau, set) = match kind {
        ThrowKind::RToU => (
            &c.gains.kappa_u,
            s.c_u,
            s.c_hat_u,
            s.tau_r_to_u,
            ThrowSet {
                c: s.c_r_to_u,
                rho: 0.0,
            },
        ),
        ThrowKind::UrToR => (
            &c.gains.kappa_r,
            s.c_r,
            s.c_hat_r,
            s.tau_ur_to_r,
            ThrowSet {
                c: s.c_ur_to_r,
                rho: s.rho_ur,
            },
        ),
        ThrowKind::RuToR => (
            &c.gains.kappa_r,
            s.c_r,
            s.c_hat_r,
            s.tau_ru_to_r,
            ThrowSet {
                c: s.c_ru_to_r,
                rho: s.rho_ru,
            },
        ),
    };
    let setup = ThrowSetup {
        kind,
        model: c.plant,
        plant: c.sim.plant,
        ts: c.ts(),
        torque_limit_nm: c.torque_limit_nm(),
        target: target.clone(),
        c: catch,
        c_hat,
        tau,
        substeps: c.sim.substeps,
    };
    (setup, set)
}

/// One designed throw with its landing check.
#[derive(Debug, Clone)]
pub struct DesignedThrow {
    /// Which throw.
    pub kind: ThrowKind,
    /// The search result.
    pub designed: Designed,
    /// The check from fresh starts in S.
    pub report: LandingReport,
    /// The time-out chosen from the check: the slowest landing + 0.25 s, within the budget.
    pub tau: f64,
    /// The schedule, cut at the time-out.
    pub schedule: Schedule,
}

/// Designs, records and checks one throw.
pub fn design_throw(
    c: &Config,
    kind: ThrowKind,
    opts: &SearchOptions,
    check_samples: usize,
    progress: impl FnMut(usize, usize),
) -> DesignedThrow {
    let (setup, set) = throw_setup(c, kind);
    let designed = crate::throws::search(&setup, &set, opts, progress);
    let report = crate::throws::landing_check(
        &setup,
        &set,
        &designed.recording.u,
        check_samples,
        opts.seed ^ 0x5eed,
    );
    let tau = (((report.max_landing_s() + 0.25) / 0.05).ceil() * 0.05).min(setup.tau);
    let n = ((tau / setup.ts).round() as usize).min(designed.recording.u.len());
    let schedule = Schedule::open_loop(designed.recording.u[..n].to_vec(), setup.ts);
    DesignedThrow {
        kind,
        designed,
        report,
        tau,
        schedule,
    }
}

/// Designs all three throws for the configuration's simulated plant and returns a copy of the
/// configuration that uses them (schedules and time-outs), with the three checks.
pub fn redesign_throws(
    c: &Config,
    opts: &SearchOptions,
    check_samples: usize,
) -> (Config, Vec<DesignedThrow>) {
    let throws: Vec<DesignedThrow> = ThrowKind::ALL
        .iter()
        .map(|k| design_throw(c, *k, opts, check_samples, |_, _| {}))
        .collect();
    let mut out = c.clone();
    let get = |k: ThrowKind| {
        throws
            .iter()
            .find(|t| t.kind == k)
            .map(|t| (t.schedule.clone(), t.tau))
    };
    if let (Some((r_to_u, t1)), Some((ur_to_r, t2)), Some((ru_to_r, t3))) = (
        get(ThrowKind::RToU),
        get(ThrowKind::UrToR),
        get(ThrowKind::RuToR),
    ) {
        out.schedules = Some(Schedules::single(r_to_u, ur_to_r, ru_to_r));
        out.throw.tracking = pendubot_control::Tracking::OpenLoop;
        out.sets.tau_r_to_u = t1;
        out.sets.tau_ur_to_r = t2;
        out.sets.tau_ru_to_r = t3;
    }
    (out, throws)
}

/// The design horizon of a closed-loop throw: the paper's time-outs (1.5 s for α_r→u, 2 s for
/// the others).
pub fn horizon_s(kind: ThrowKind) -> f64 {
    match kind {
        ThrowKind::RToU => 1.5,
        _ => 2.0,
    }
}

/// The robust design setup of one closed-loop throw from the configuration: the controller's
/// model, its hybrid controller as configured (schedules of other throws kept when present),
/// the simulated board, and starts from S enlarged by `start_margin`.
pub fn robust_setup(
    c: &Config,
    kind: ThrowKind,
    start_margin: f64,
) -> Result<RobustSetup, pendubot_config::ConfigError> {
    let (setup, set) = throw_setup(c, kind);
    let mut cc = c.clone();
    if cc.schedules.is_none() {
        // A first design: placeholders for the other throws (never used by the trials of this
        // one, which end at its own catch).
        let z = Schedule::open_loop(vec![0.0], c.ts());
        cc.schedules = Some(Schedules::single(z.clone(), z.clone(), z));
    }
    let params = cc.hybrid_params()?;
    Ok(RobustSetup {
        kind,
        model: c.plant,
        params,
        board: c.sim.clone(),
        target: setup.target.clone(),
        c: setup.c,
        lqr_q: c.gains.lqr_q,
        lqr_r: c.gains.lqr_r,
        horizon_s: horizon_s(kind),
        starts_set: ThrowSet {
            c: set.c * start_margin,
            rho: set.rho * start_margin.sqrt(),
        },
    })
}

/// The `n` most promising PFL + PD policies of the coarse grid, by how deep the nominal throw
/// gets into the target's catch set on the controller's model, kept diverse.
pub fn nominal_seeds(c: &Config, kind: ThrowKind, n: usize) -> Vec<Policy> {
    let (mut setup, _) = throw_setup(c, kind);
    setup.plant = c.plant;
    setup.tau = horizon_s(kind);
    let node = kind.start().state();
    let mut grid = Vec::new();
    for r in kind.templates() {
        for i in 0..15 {
            for j in 0..10 {
                grid.push(Policy {
                    jp: 10.0 + f64::from(i) * 20.0,
                    jd: 2.0 + f64::from(j) * 4.0,
                    reference: r,
                });
            }
        }
    }
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
    let mut scored: Vec<(f64, Policy)> = par_map(grid.len(), threads, &|_| {}, |i| {
        (
            crate::throws::record(&setup, &grid[i], &node).min_v,
            grid[i],
        )
    });
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut seeds: Vec<Policy> = Vec::new();
    for (_, p) in &scored {
        if seeds.len() >= n {
            break;
        }
        if seeds.iter().all(|s| {
            (s.jp - p.jp).abs() > 15.0 || (s.jd - p.jd).abs() > 3.0 || s.reference != p.reference
        }) {
            seeds.push(*p);
        }
    }
    seeds
}

/// The uncertainty of the configuration's `[throw]` table.
pub fn uncertainty(c: &Config, seed: u64) -> Uncertainty {
    Uncertainty {
        box_rel: c.throw.design_box,
        random_plants: c.throw.design_random_plants as usize,
        coulomb_nm: c.throw.design_coulomb_nm,
        seed,
    }
}

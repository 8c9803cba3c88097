//! The design tools driven by a loaded configuration, as `pendubot design` and the tests use
//! them: the PFL is computed from the controller's model `[plant]`, the motion happens on the
//! simulated board's true plant `[sim.plant]` with its torque limit, and the catch and throw sets
//! come from the sets file.

use crate::throws::{Designed, LandingReport, SearchOptions, ThrowKind, ThrowSet, ThrowSetup};
use pendubot_config::Config;
use pendubot_control::Schedule;
use pendubot_control::supervisor::Schedules;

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
    let schedule = Schedule {
        u: designed.recording.u[..n].to_vec(),
        ts: setup.ts,
    };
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
        out.schedules = Some(Schedules {
            r_to_u,
            ur_to_r,
            ru_to_r,
        });
        out.sets.tau_r_to_u = t1;
        out.sets.tau_ur_to_r = t2;
        out.sets.tau_ru_to_r = t3;
    }
    (out, throws)
}

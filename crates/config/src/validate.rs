//! Validation of the raw shapes into the real types: every range of [`crate::ranges`] and the
//! relations between keys, with the file, key and line of the value that is out of it.

use super::*;
use crate::ranges::*;

/// `v` checked against `r`; the error names `r`'s key in `src`.
pub(crate) fn check(src: &Source, r: &Range, v: f64) -> Result<(), ConfigError> {
    check_at(src, r, &[], v)
}

/// `v`, the element at `index` of `r`'s array (a row and a column for a matrix), checked
/// against `r`; the error names the element's key (e.g. `upright.k.2`) and its line.
pub(crate) fn check_at(
    src: &Source,
    r: &Range,
    index: &[usize],
    v: f64,
) -> Result<(), ConfigError> {
    if r.contains(v) {
        return Ok(());
    }
    let mut k = r.file_key();
    k.extend(index.iter().map(usize::to_string));
    Err(src.error(&k, r.message(shown(v))))
}

/// Every element of the array `vs` checked against `r`.
pub(crate) fn check_each(src: &Source, r: &Range, vs: &[f64]) -> Result<(), ConfigError> {
    for (i, v) in vs.iter().enumerate() {
        check_at(src, r, &[i], *v)?;
    }
    Ok(())
}

/// Every element of the matrix `rows` checked against `r`.
pub(crate) fn check_rows<const N: usize>(
    src: &Source,
    r: &Range,
    rows: &[[f64; N]],
) -> Result<(), ConfigError> {
    for (i, row) in rows.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            check_at(src, r, &[i, j], *v)?;
        }
    }
    Ok(())
}

pub(crate) fn validate_board(src: &Source, b: &raw::RawBoard) -> Result<BoardSpec, ConfigError> {
    if !["sim", "quanser-hil", "comedi"].contains(&b.kind.as_str()) {
        return Err(src.error(
            &key(&["board", "kind"]),
            format!(
                "unknown board kind \"{}\" (expected \"sim\", \"quanser-hil\" or \"comedi\")",
                b.kind
            ),
        ));
    }
    let table = src
        .table
        .get("board")
        .and_then(toml::Value::as_table)
        .cloned()
        .unwrap_or_default();
    let table: pendubot_daq::config::BoardConfig =
        src.deserialize_at(&["board"], toml::Value::Table(table))?;
    table.spec().map_err(|e| src.locate(e))
}

pub(crate) fn validate_sim(
    src: &Source,
    s: &raw::RawSim,
    plant: Theta,
    physical: Option<Physical>,
) -> Result<(SimSettings, Option<Physical>), ConfigError> {
    let d = SimSettings::default();
    let TruePlant {
        theta: true_plant,
        physical: true_physical,
        motor_inertia,
        atan_friction_nm: physical_cf,
    } = validate_true_plant(src, s, plant, physical)?;
    let atan_friction_nm = match (s.atan_friction_nm, true_physical) {
        (Some(_), Some(_)) => {
            return Err(error_at(
                src,
                &["sim", "atan_friction_nm"],
                "given twice: the physical true plant's coulomb_friction_nm is this friction; \
                 set sim.plant.physical.coulomb_friction_nm instead"
                    .to_string(),
            ));
        }
        (Some(a), None) => a,
        (None, _) => physical_cf,
    };
    let settings = SimSettings {
        plant: true_plant,
        encoder_counts_per_rev: s.encoder_counts_per_rev.unwrap_or(d.encoder_counts_per_rev),
        angle_noise_rad: s.angle_noise_rad.unwrap_or(d.angle_noise_rad),
        torque_limit_nm: s.torque_limit_nm.unwrap_or(d.torque_limit_nm),
        dac_bits: s.dac_bits.unwrap_or(d.dac_bits),
        delay_steps: s.delay_steps.unwrap_or(d.delay_steps),
        substeps: s.substeps.unwrap_or(d.substeps),
        seed: s.seed.unwrap_or(d.seed),
        coulomb_friction_nm: s.coulomb_friction_nm.unwrap_or(d.coulomb_friction_nm),
        torque_noise_nm: s.torque_noise_nm.unwrap_or(d.torque_noise_nm),
        motor_response: s.motor_response.unwrap_or(d.motor_response),
        motor_inertia,
        atan_friction_nm,
        velocity_noise_rad_s: s.velocity_noise_rad_s.unwrap_or(d.velocity_noise_rad_s),
        noise_hold_periods: s.noise_hold_periods.unwrap_or(d.noise_hold_periods),
    };
    if settings.encoder_counts_per_rev != 0 {
        check(src, &SIM_COUNTS, f64::from(settings.encoder_counts_per_rev))?;
    }
    check(src, &SIM_ANGLE_NOISE, settings.angle_noise_rad)?;
    check(src, &SIM_TORQUE_LIMIT, settings.torque_limit_nm)?;
    check(src, &SIM_DAC_BITS, f64::from(settings.dac_bits))?;
    check(src, &SIM_DELAY_STEPS, settings.delay_steps as f64)?;
    check(src, &SIM_SUBSTEPS, f64::from(settings.substeps))?;
    check_each(src, &SIM_COULOMB, &settings.coulomb_friction_nm)?;
    check(src, &SIM_TORQUE_NOISE, settings.torque_noise_nm)?;
    check(src, &SIM_MOTOR_RESPONSE, settings.motor_response)?;
    check_each(src, &SIM_ATAN_FRICTION, &settings.atan_friction_nm)?;
    check(src, &SIM_VELOCITY_NOISE, settings.velocity_noise_rad_s)?;
    check(src, &SIM_NOISE_HOLD, f64::from(settings.noise_hold_periods))?;
    Ok((settings, true_physical))
}

pub(crate) fn validate_rt(src: &Source, r: &raw::RawRt) -> Result<RtConfig, ConfigError> {
    let mut rt = RtConfig {
        period_us: r.period_us.unwrap_or(500),
        cpu: CpuPin::Core(1),
        priority: r.priority.unwrap_or(80),
        require_realtime: r.require_realtime.unwrap_or(false),
        max_consecutive_overruns: r.max_consecutive_overruns.unwrap_or(10),
        lock_memory: r.lock_memory.unwrap_or(true),
        max_gap_ms: r.max_gap_ms.unwrap_or(20),
        cpu_dma_latency_us: None,
    };
    let dma = r.cpu_dma_latency_us.unwrap_or(0);
    rt.cpu_dma_latency_us = match dma {
        -1 => None,
        us => {
            check(src, &RT_DMA_LATENCY, us as f64)?;
            Some(us as u32)
        }
    };
    check(src, &RT_PERIOD, f64::from(rt.period_us))?;
    rt.cpu = match &r.cpu {
        None => CpuPin::Core(1),
        Some(toml::Value::String(s)) if s == "none" => CpuPin::Unpinned,
        Some(toml::Value::Integer(i)) if RT_CPU.contains(*i as f64) => CpuPin::Core(*i as usize),
        Some(other) => return Err(src.error(&RT_CPU.file_key(), RT_CPU.message(other))),
    };
    check(src, &RT_MAX_GAP, f64::from(rt.max_gap_ms))?;
    if u64::from(rt.max_gap_ms) * 1000 <= 2 * u64::from(rt.period_us) {
        return Err(src.relation_error(
            &["rt", "max_gap_ms"],
            format!("{} ms", rt.max_gap_ms),
            "must be more than two periods of",
            &["rt", "period_us"],
            format!("{} µs", rt.period_us),
        ));
    }
    check(src, &RT_PRIORITY, f64::from(rt.priority))?;
    check(src, &RT_OVERRUNS, f64::from(rt.max_consecutive_overruns))?;
    Ok(rt)
}

pub(crate) fn validate_excite(
    src: &Source,
    e: &raw::RawExcite,
) -> Result<ExciteConfig, ConfigError> {
    let x = ExciteConfig {
        u_min: e.u_min.unwrap_or(-1.0),
        u_max: e.u_max.unwrap_or(1.0),
        hold_s: e.hold_s.unwrap_or(0.1),
        duration_s: e.duration_s.unwrap_or(15.0),
        seed: e.seed.unwrap_or(0),
    };
    check(src, &EXCITE_U_MIN, x.u_min)?;
    check(src, &EXCITE_U_MAX, x.u_max)?;
    if x.u_max < x.u_min {
        return Err(src.relation_error(
            &["excite", "u_min"],
            x.u_min,
            "must not exceed",
            &["excite", "u_max"],
            x.u_max,
        ));
    }
    check(src, &EXCITE_HOLD, x.hold_s)?;
    check(src, &EXCITE_DURATION, x.duration_s)?;
    Ok(x)
}

pub(crate) fn validate_live(src: &Source, l: &raw::RawLive) -> Result<LiveConfig, ConfigError> {
    let bad = |k: &str, m: String| Err(src.error(&key(&["live", k]), m));
    let bind = l.bind.as_deref().unwrap_or("127.0.0.1:8765");
    let Ok(bind) = bind.parse::<std::net::SocketAddr>() else {
        return bad(
            "bind",
            format!("must be an address and port such as \"127.0.0.1:8765\", got \"{bind}\""),
        );
    };
    let state_rate_hz = l.state_rate_hz.unwrap_or(100.0);
    check(src, &LIVE_RATE, state_rate_hz)?;
    let enabled = l.enabled.unwrap_or(true);
    let control = l.control.unwrap_or(false);
    let allow_remote_control = l.allow_remote_control.unwrap_or(false);
    if enabled && control && !bind.ip().is_loopback() && !allow_remote_control {
        return bad(
            "control",
            format!(
                "= true on live.bind = \"{bind}\", which is not a loopback address: anyone who \
                 can reach it could move the arm; bind to 127.0.0.1 and use an SSH tunnel \
                 (docs/deployment.md), or say live.allow_remote_control = true"
            ),
        );
    }
    Ok(LiveConfig {
        enabled,
        bind,
        state_rate_hz,
        control,
        allow_remote_control,
    })
}

pub(crate) fn validate_daemon(
    src: &Source,
    d: &raw::RawDaemon,
    dir: &Path,
) -> Result<DaemonConfig, ConfigError> {
    let bad = |k: &str, m: String| Err(src.error(&key(&["daemon", k]), m));
    let start = match d.start.as_deref() {
        None | Some("disarmed") => StartState::Disarmed,
        Some("armed") => StartState::Armed,
        Some(other) => {
            return bad(
                "start",
                format!("must be \"disarmed\" or \"armed\", got \"{other}\""),
            );
        }
    };
    let socket = match d.socket.as_deref() {
        None => Some(PathBuf::from(DEFAULT_SOCKET)),
        Some("") => None,
        Some(p) => Some(dir.join(p)),
    };
    if socket.is_none() && start == StartState::Disarmed {
        return bad(
            "socket",
            "is \"\" (no control socket), but daemon.start = \"disarmed\": nothing could arm \
             the daemon; give a socket path or daemon.start = \"armed\""
                .to_string(),
        );
    }
    Ok(DaemonConfig { start, socket })
}

pub(crate) fn validate_log(
    src: &Source,
    l: &raw::RawLog,
    dir: &Path,
) -> Result<LogConfig, ConfigError> {
    let bad = |k: &str, m: String| Err(src.error(&key(&["log", k]), m));
    let on_failure = match l.on_failure.as_deref() {
        None | Some("continue") => OnLogFailure::Continue,
        Some("stop") => OnLogFailure::Stop,
        Some(other) => {
            return bad(
                "on_failure",
                format!("must be \"continue\" or \"stop\", got \"{other}\""),
            );
        }
    };
    let log = LogConfig {
        dir: dir.join(l.dir.as_deref().unwrap_or("../logs")),
        compression: match l.compression.as_deref().map(str::parse::<Compression>) {
            None => Compression::default(),
            Some(Ok(c)) => c,
            Some(Err(m)) => return bad("compression", m),
        },
        flush_interval_ms: l.flush_interval_ms.unwrap_or(500),
        queue_capacity: l.queue_capacity.unwrap_or(8192),
        on_failure,
        rotate_s: l.rotate_s.unwrap_or(600),
        rotate_mb: l.rotate_mb.unwrap_or(100),
        keep_mb: l.keep_mb.unwrap_or(10_000),
    };
    if l.rotate_minutes.is_some() {
        return bad(
            "rotate_minutes",
            "was replaced by log.rotate_s (seconds, at most 3600; 600 by default): \
             write rotate_s = 60 × the minutes"
                .into(),
        );
    }
    check(src, &LOG_FLUSH, log.flush_interval_ms as f64)?;
    check(src, &LOG_QUEUE, log.queue_capacity as f64)?;
    check(src, &LOG_ROTATE_S, f64::from(log.rotate_s))?;
    check(src, &LOG_ROTATE_MB, f64::from(log.rotate_mb))?;
    check(src, &LOG_KEEP_MB, f64::from(log.keep_mb))?;
    // Room for at least two files: the one being written and the last one finished.
    if log.keep_mb > 0 && log.rotate_mb > 0 && log.keep_mb < 2 * log.rotate_mb {
        return Err(src.relation_error(
            &["log", "keep_mb"],
            log.keep_mb,
            "must be 0 or at least twice",
            &["log", "rotate_mb"],
            log.rotate_mb,
        ));
    }
    Ok(log)
}

/// `P` must be symmetric positive definite: it defines the Lyapunov function V.
pub(crate) fn validate_p(
    src: &Source,
    at: &str,
    p: &[[f64; 4]; 4],
) -> Result<Matrix4, ConfigError> {
    let m = Matrix4::from_fn(|i, j| p[i][j]);
    let scale = m.abs().max().max(f64::MIN_POSITIVE);
    if (m - m.transpose()).abs().max() > 1e-9 * scale {
        return Err(src.error(&key(&[at, "p"]), "P must be symmetric".into()));
    }
    if m.cholesky().is_none() {
        let eig = m.symmetric_eigenvalues().min();
        return Err(src.error(
            &key(&[at, "p"]),
            format!("P must be positive definite (smallest eigenvalue {eig:.4e})"),
        ));
    }
    Ok(m)
}

pub(crate) fn validate_gains(src: &Source, g: &raw::RawGains) -> Result<Gains, ConfigError> {
    check_each(src, &GAINS_Q, &g.lqr.q)?;
    check(src, &GAINS_R, g.lqr.r)?;
    check_each(src, &GAINS_LQR_COULOMB, &g.lqr.coulomb_nm)?;
    check_each(src, &GAINS_K_U, &g.upright.k)?;
    check_rows(src, &GAINS_P_U, &g.upright.p)?;
    check_each(src, &GAINS_FRICTION_U, &g.upright.friction_nm)?;
    check(src, &GAINS_FRICTION_EPS_U, g.upright.friction_epsilon_rad_s)?;
    check_each(src, &GAINS_K_R, &g.rest.k)?;
    check_rows(src, &GAINS_P_R, &g.rest.p)?;
    check_rows(src, &GAINS_L, &g.observer.l)?;
    if let Some(l) = &g.observer.l_throw {
        check_rows(src, &GAINS_L_THROW, l)?;
    }
    let o = &g.observer;
    let delay_max_ms = o.delay_max_ms.unwrap_or(0.0);
    let delay_step_ms = o.delay_step_ms.unwrap_or(4.0);
    check(src, &GAINS_DELAY_MAX, delay_max_ms)?;
    check(src, &GAINS_DELAY_STEP, delay_step_ms)?;
    let members = (delay_max_ms / delay_step_ms + 1e-9).floor() + 1.0;
    let most = pendubot_control::predictor::MAX_MEMBERS;
    if members > most as f64 {
        return Err(src.error(
            &GAINS_DELAY_STEP.file_key(),
            format!(
                "the bank from 0 to observer.delay_max_ms = {delay_max_ms} ms in steps of \
                 {delay_step_ms} ms has {members} members; at most {most} (a larger step)"
            ),
        ));
    }
    let velocity_filter_ms = o.velocity_filter_ms.unwrap_or(0.0);
    check(src, &GAINS_VELOCITY_FILTER, velocity_filter_ms)?;
    check(src, &GAINS_LAMBDA, g.bootstrap.lambda)?;
    let p_u = validate_p(src, "upright", &g.upright.p)?;
    let p_r = validate_p(src, "rest", &g.rest.p)?;
    Ok(Gains {
        lqr_q: g.lqr.q,
        lqr_r: g.lqr.r,
        lqr_coulomb_nm: g.lqr.coulomb_nm,
        kappa_u: Stabilizer::new(Equilibrium::Upright, g.upright.k, p_u).with_friction(
            FrictionCompensation {
                amplitude_nm: g.upright.friction_nm,
                epsilon_rad_s: g.upright.friction_epsilon_rad_s,
            },
        ),
        kappa_r: Stabilizer::new(Equilibrium::Rest, g.rest.k, p_r),
        l: gain_from_rows(&g.observer.l),
        l_throw: g.observer.l_throw.as_ref().map(gain_from_rows),
        delay_max_ms,
        delay_step_ms,
        velocity_filter_ms,
        kappa0: Bootstrap {
            lambda: g.bootstrap.lambda,
        },
    })
}

/// The sets file against its ranges, its hysteresis (c < ĉ) and the physics of the plant and
/// gains it belongs to: {V ≤ ĉ} must stay within ±π of its equilibrium in each angle (beyond,
/// the quadratic V measures the wrong copy of the angle), and the energy levels c' must be
/// below the energy from rest to upright 2γ(θ4 + θ5) (a larger one tells no two equilibria
/// apart).
pub(crate) fn validate_sets(
    src: &Source,
    s: &raw::RawSets,
    plant: &Theta,
    gains: &Gains,
) -> Result<Sets, ConfigError> {
    for (r, v) in [
        (SETS_C_HAT_U, s.c_hat_u),
        (SETS_C_U, s.c_u),
        (SETS_C_HAT_R, s.c_hat_r),
        (SETS_C_R, s.c_r),
        (SETS_C_R_TO_U, s.c_r_to_u),
        (SETS_C_UR_TO_R, s.c_ur_to_r),
        (SETS_C_RU_TO_R, s.c_ru_to_r),
        (SETS_RHO_UR, s.rho_ur),
        (SETS_RHO_RU, s.rho_ru),
        (SETS_TAU_R_TO_U, s.tau_r_to_u),
        (SETS_TAU_UR_TO_R, s.tau_ur_to_r),
        (SETS_TAU_RU_TO_R, s.tau_ru_to_r),
    ] {
        check(src, &r, v)?;
    }
    for (c, c_hat, c_v, c_hat_v) in [
        ("c_u", "c_hat_u", s.c_u, s.c_hat_u),
        ("c_r", "c_hat_r", s.c_r, s.c_hat_r),
    ] {
        if c_v >= c_hat_v {
            return Err(src.relation_error(
                &[c],
                c_v,
                "must be below (hysteresis)",
                &[c_hat],
                c_hat_v,
            ));
        }
    }
    for (k, c_hat, v, a) in [
        ("c_hat_u", s.c_hat_u, &gains.kappa_u, "A_u"),
        ("c_hat_r", s.c_hat_r, &gains.kappa_r, "A_r"),
    ] {
        let max = level_within_pi(&v.p);
        if c_hat > max {
            return Err(src.error(
                &key(&[k]),
                format!(
                    "{{V ≤ ĉ}} reaches beyond ±π of {a} in an angle (the P of the gains file \
                     allows ĉ up to {max:.4e}), got {}",
                    shown(c_hat)
                ),
            ));
        }
    }
    let gap = 2.0 * plant.gravity * (plant.theta4 + plant.theta5);
    for (k, v) in [
        ("c_r_to_u", s.c_r_to_u),
        ("c_ur_to_r", s.c_ur_to_r),
        ("c_ru_to_r", s.c_ru_to_r),
    ] {
        if v >= gap {
            return Err(src.error(
                &key(&[k]),
                format!(
                    "must be below the energy from rest to upright of [plant], \
                     2γ(θ4 + θ5) = {gap:.4} J (γ: plant.gravity), got {}",
                    shown(v)
                ),
            ));
        }
    }
    Ok(Sets {
        c_hat_u: s.c_hat_u,
        c_u: s.c_u,
        c_hat_r: s.c_hat_r,
        c_r: s.c_r,
        c_r_to_u: s.c_r_to_u,
        c_ur_to_r: s.c_ur_to_r,
        c_ru_to_r: s.c_ru_to_r,
        rho_ur: s.rho_ur,
        rho_ru: s.rho_ru,
        tau_r_to_u: s.tau_r_to_u,
        tau_ur_to_r: s.tau_ur_to_r,
        tau_ru_to_r: s.tau_ru_to_r,
    })
}

/// The largest level c whose set {Δxᵀ P Δx ≤ c} stays within ±π in both angles: the set
/// reaches `sqrt(c (P⁻¹)_ii)` along coordinate i, so c ≤ π² / max((P⁻¹)₁₁, (P⁻¹)₃₃).
fn level_within_pi(p: &Matrix4) -> f64 {
    let Some(inv) = p.try_inverse() else {
        return 0.0;
    };
    let widest = inv[(0, 0)].max(inv[(2, 2)]);
    if widest > 0.0 {
        std::f64::consts::PI.powi(2) / widest
    } else {
        0.0
    }
}

pub(crate) fn validate_planner(
    src: &Source,
    p: &raw::RawPlanner,
) -> Result<Option<PlannerConfig>, ConfigError> {
    let d = PlannerConfig::default();
    let (ds, dr) = (d.settings, d.rules);
    let mut err = None;
    let mut num = |r: &Range, v: Option<f64>, default: f64| -> f64 {
        let x = v.unwrap_or(default);
        if err.is_none()
            && let Err(e) = check(src, r, x)
        {
            err = Some(e);
        }
        x
    };
    let int = |v: Option<u32>| v.map(f64::from);
    let objective = match p.objective.as_deref() {
        None => ds.objective,
        Some(name) => match Objective::from_name(name) {
            Some(o) => o,
            None => {
                return Err(src.error(
                    &key(&["planner", "objective"]),
                    format!("must be \"time\" or \"effort\", got \"{name}\""),
                ));
            }
        },
    };
    let settings = PlannerSettings {
        objective,
        dt_s: num(&PLANNER_DT, p.dt_s, ds.dt_s),
        horizon_s: num(&PLANNER_HORIZON, p.horizon_s, ds.horizon_s),
        max_horizon_s: num(&PLANNER_MAX_HORIZON, p.max_horizon_s, ds.max_horizon_s),
        min_horizon_s: num(&PLANNER_MIN_HORIZON, p.min_horizon_s, ds.min_horizon_s),
        iterations: num(&PLANNER_ITERATIONS, int(p.iterations), ds.iterations as f64) as usize,
        r: num(&PLANNER_R, p.r, ds.r),
        w_height: num(&PLANNER_W_HEIGHT, p.w_height, ds.w_height),
        w_terminal: num(&PLANNER_W_TERMINAL, p.w_terminal, ds.w_terminal),
        every_periods: num(
            &PLANNER_EVERY,
            int(p.every_periods),
            f64::from(ds.every_periods),
        ) as u32,
        latency_periods: num(
            &PLANNER_LATENCY,
            int(p.latency_periods),
            f64::from(ds.latency_periods),
        ) as u32,
        ..ds
    };
    let rules = PlanRules {
        land_fraction: num(&PLANNER_LAND, p.land_fraction, dr.land_fraction),
        max_age_s: num(&PLANNER_MAX_AGE, p.max_age_s, dr.max_age_s),
        funnel_angle_rad: num(
            &PLANNER_FUNNEL_ANGLE,
            p.funnel_angle_rad,
            dr.funnel_angle_rad,
        ),
        funnel_rate_rad_s: num(
            &PLANNER_FUNNEL_RATE,
            p.funnel_rate_rad_s,
            dr.funnel_rate_rad_s,
        ),
        tau_plan_s: num(&PLANNER_TAU, p.tau_plan_s, dr.tau_plan_s),
        max_misses: num(&PLANNER_MISSES, int(p.max_misses), f64::from(dr.max_misses)) as u32,
        backoff_s: num(&PLANNER_BACKOFF, p.backoff_s, dr.backoff_s),
        wait_s: num(&PLANNER_WAIT, p.wait_s, dr.wait_s),
    };
    if let Some(e) = err {
        return Err(e);
    }
    for (lesser, greater, l, g) in [
        (
            "horizon_s",
            "max_horizon_s",
            settings.horizon_s,
            settings.max_horizon_s,
        ),
        (
            "min_horizon_s",
            "horizon_s",
            settings.min_horizon_s,
            settings.horizon_s,
        ),
    ] {
        if l > g {
            return Err(src.relation_error(
                &["planner", lesser],
                format!("{l} s"),
                "must not exceed",
                &["planner", greater],
                format!("{g} s"),
            ));
        }
    }
    Ok(p.enabled
        .unwrap_or(false)
        .then_some(PlannerConfig { settings, rules }))
}

pub(crate) fn validate_throw(src: &Source, t: &raw::RawThrow) -> Result<ThrowConfig, ConfigError> {
    let d = ThrowConfig::default();
    let bad = |k: &str, m: String| Err(src.error(&key(&["throw", k]), m));
    let tracking = match t.tracking.as_deref() {
        None => d.tracking,
        Some(name) => match Tracking::from_name(name) {
            Some(t) => t,
            None => {
                return bad(
                    "tracking",
                    format!("must be \"tvlqr\" or \"open-loop\", got \"{name}\""),
                );
            }
        },
    };
    let x = ThrowConfig {
        tracking,
        design_box: t.design_box.unwrap_or(d.design_box),
        design_random_plants: t.design_random_plants.unwrap_or(d.design_random_plants),
        design_coulomb_nm: t.design_coulomb_nm.unwrap_or(d.design_coulomb_nm),
        design_family_max: t.design_family_max.unwrap_or(d.design_family_max),
        family_retries: t.family_retries.unwrap_or(d.family_retries),
    };
    check(src, &THROW_BOX, x.design_box)?;
    check(src, &THROW_RANDOM, f64::from(x.design_random_plants))?;
    check_each(src, &THROW_COULOMB, &x.design_coulomb_nm)?;
    check(src, &THROW_FAMILY, f64::from(x.design_family_max))?;
    check(src, &THROW_RETRIES, f64::from(x.family_retries))?;
    Ok(x)
}

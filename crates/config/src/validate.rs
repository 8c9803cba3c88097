//! Validation of the raw shapes into the real types: every range, with the file, key and line
//! of the value that is out of it.

use super::*;

pub(crate) fn validate_theta(
    src: &Source,
    at: &[&str],
    p: &raw::RawPlant,
) -> Result<Theta, ConfigError> {
    let theta = Theta::from_array(
        [
            p.theta1, p.theta2, p.theta3, p.theta4, p.theta5, p.theta6, p.theta7,
        ],
        p.gravity,
    );
    let names = [
        "theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta7",
    ];
    for (i, v) in theta.to_array().iter().enumerate() {
        if *v > MAX_THETA {
            let mut k = key(at);
            k.push(names[i].into());
            return Err(src.error(&k, format!("must be at most {MAX_THETA}, got {v}")));
        }
        let must_be_positive = i < 5;
        if (must_be_positive && *v <= 0.0) || *v < 0.0 {
            let what = if must_be_positive {
                "positive"
            } else {
                "non-negative"
            };
            let mut k = key(at);
            k.push(names[i].into());
            return Err(src.error(&k, format!("must be {what}, got {v}")));
        }
    }
    if theta.gravity <= 0.0 || theta.gravity > 100.0 {
        let mut k = key(at);
        k.push("gravity".into());
        return Err(src.error(
            &k,
            format!("must be in (0, 100] m/s², got {}", theta.gravity),
        ));
    }
    // N(φ) must be positive definite for every φ2: θ1 θ2 > θ3².
    if theta.theta1 * theta.theta2 <= theta.theta3 * theta.theta3 {
        let mut k = key(at);
        k.push("theta3".into());
        return Err(src.error(
            &k,
            format!(
                "the inertia matrix N is singular for some φ2: need theta1·theta2 > theta3² ({} <= {})",
                theta.theta1 * theta.theta2,
                theta.theta3 * theta.theta3
            ),
        ));
    }
    Ok(theta)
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
) -> Result<SimSettings, ConfigError> {
    let d = SimSettings::default();
    let o = &s.plant;
    let true_plant = raw::RawPlant {
        theta1: o.theta1.unwrap_or(plant.theta1),
        theta2: o.theta2.unwrap_or(plant.theta2),
        theta3: o.theta3.unwrap_or(plant.theta3),
        theta4: o.theta4.unwrap_or(plant.theta4),
        theta5: o.theta5.unwrap_or(plant.theta5),
        theta6: o.theta6.unwrap_or(plant.theta6),
        theta7: o.theta7.unwrap_or(plant.theta7),
        gravity: o.gravity.unwrap_or(plant.gravity),
    };
    let settings = SimSettings {
        plant: validate_theta(src, &["sim", "plant"], &true_plant)?,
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
    };
    let bad = |k: &str, m: String| Err(src.error(&key(&["sim", k]), m));
    if !(0.0..=1.0).contains(&settings.angle_noise_rad) {
        return bad(
            "angle_noise_rad",
            format!("must be in [0, 1] rad, got {}", settings.angle_noise_rad),
        );
    }
    if !(settings.torque_limit_nm > 0.0 && settings.torque_limit_nm <= MAX_TORQUE_NM) {
        return bad(
            "torque_limit_nm",
            format!(
                "must be in (0, {MAX_TORQUE_NM}] N·m, got {}",
                settings.torque_limit_nm
            ),
        );
    }
    if settings.encoder_counts_per_rev > MAX_COUNTS_PER_REV {
        return bad(
            "encoder_counts_per_rev",
            format!(
                "must be 0 (no quantization) or at most {MAX_COUNTS_PER_REV}, got {}",
                settings.encoder_counts_per_rev
            ),
        );
    }
    if settings.dac_bits > 32 {
        return bad(
            "dac_bits",
            format!("must be at most 32, got {}", settings.dac_bits),
        );
    }
    if settings.delay_steps > pendubot_daq::sim::MAX_DELAY_STEPS {
        return bad(
            "delay_steps",
            format!(
                "must be at most {}, got {}",
                pendubot_daq::sim::MAX_DELAY_STEPS,
                settings.delay_steps
            ),
        );
    }
    if !(1..=MAX_SUBSTEPS).contains(&settings.substeps) {
        return bad(
            "substeps",
            format!("must be 1..={MAX_SUBSTEPS}, got {}", settings.substeps),
        );
    }
    if let Some(c) = settings
        .coulomb_friction_nm
        .iter()
        .find(|c| !(0.0..=MAX_TORQUE_NM).contains(*c))
    {
        return bad(
            "coulomb_friction_nm",
            format!("each joint's friction must be in [0, {MAX_TORQUE_NM}] N·m, got {c}"),
        );
    }
    if !(0.0..=MAX_TORQUE_NM).contains(&settings.torque_noise_nm) {
        return bad(
            "torque_noise_nm",
            format!(
                "must be in [0, {MAX_TORQUE_NM}] N·m, got {}",
                settings.torque_noise_nm
            ),
        );
    }
    let k_max = pendubot_daq::sim::MAX_MOTOR_RESPONSE;
    if !(settings.motor_response > 0.0 && settings.motor_response <= k_max) {
        return bad(
            "motor_response",
            format!(
                "must be in (0, {k_max}] (1.0 is ideal), got {}",
                settings.motor_response
            ),
        );
    }
    Ok(settings)
}

/// The largest `rt.cpu_dma_latency_us`: 2 s, far above any idle state's exit latency.
const MAX_CPU_DMA_LATENCY_US: u32 = 2_000_000;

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
    let bad = |k: &str, m: String| Err(src.error(&key(&["rt", k]), m));
    let dma = r.cpu_dma_latency_us.unwrap_or(0);
    rt.cpu_dma_latency_us = match dma {
        -1 => None,
        us if (0..=i64::from(MAX_CPU_DMA_LATENCY_US)).contains(&us) => Some(us as u32),
        _ => {
            return bad(
                "cpu_dma_latency_us",
                format!(
                    "must be 0..={MAX_CPU_DMA_LATENCY_US} µs, or -1 to leave power management \
                     alone, got {dma}"
                ),
            );
        }
    };
    if !(MIN_PERIOD_US..=MAX_PERIOD_US).contains(&rt.period_us) {
        return bad(
            "period_us",
            format!(
                "must be {MIN_PERIOD_US}..={MAX_PERIOD_US} µs, got {}",
                rt.period_us
            ),
        );
    }
    rt.cpu = match &r.cpu {
        None => CpuPin::Core(1),
        Some(toml::Value::String(s)) if s == "none" => CpuPin::Unpinned,
        // Linux's largest NR_CPUS is 8192.
        Some(toml::Value::Integer(i)) if (0..=8191).contains(i) => CpuPin::Core(*i as usize),
        Some(other) => {
            return bad(
                "cpu",
                format!("must be a core index 0..=8191, or \"none\" to not pin, got {other}"),
            );
        }
    };
    if !(1..=10_000).contains(&rt.max_gap_ms)
        || u64::from(rt.max_gap_ms) * 1000 <= 2 * u64::from(rt.period_us)
    {
        return bad(
            "max_gap_ms",
            format!(
                "must be 1..=10000 ms and more than two periods (rt.period_us = {} µs), got {}",
                rt.period_us, rt.max_gap_ms
            ),
        );
    }
    if !(1..=99).contains(&rt.priority) {
        return bad(
            "priority",
            format!("SCHED_FIFO priority must be 1..=99, got {}", rt.priority),
        );
    }
    if !(1..=100_000).contains(&rt.max_consecutive_overruns) {
        return bad(
            "max_consecutive_overruns",
            format!("must be 1..=100000, got {}", rt.max_consecutive_overruns),
        );
    }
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
    let bad = |k: &str, m: String| Err(src.error(&key(&["excite", k]), m));
    for (k, v) in [("u_min", x.u_min), ("u_max", x.u_max)] {
        if v.abs() > MAX_TORQUE_NM {
            return bad(k, format!("must be within ±{MAX_TORQUE_NM} N·m, got {v}"));
        }
    }
    if x.u_max < x.u_min {
        return bad(
            "u_max",
            format!("{} is below excite.u_min = {}", x.u_max, x.u_min),
        );
    }
    if !(0.0..=60.0).contains(&x.hold_s) {
        return bad("hold_s", format!("must be in [0, 60] s, got {}", x.hold_s));
    }
    if !(0.0..=3600.0).contains(&x.duration_s) {
        return bad(
            "duration_s",
            format!("must be in [0, 3600] s, got {}", x.duration_s),
        );
    }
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
    if !(state_rate_hz.is_finite() && state_rate_hz > 0.0 && state_rate_hz <= 2000.0) {
        return bad(
            "state_rate_hz",
            format!("must be in (0, 2000], got {state_rate_hz}"),
        );
    }
    Ok(LiveConfig {
        enabled: l.enabled.unwrap_or(true),
        bind,
        state_rate_hz,
    })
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
        rotate_minutes: l.rotate_minutes.unwrap_or(10),
    };
    if !(1..=1000).contains(&log.flush_interval_ms) {
        return bad(
            "flush_interval_ms",
            format!(
                "must be 1..=1000 so a crash loses at most a second, got {}",
                log.flush_interval_ms
            ),
        );
    }
    if !(16..=MAX_QUEUE_CAPACITY).contains(&log.queue_capacity) {
        return bad(
            "queue_capacity",
            format!(
                "must be 16..={MAX_QUEUE_CAPACITY} records, got {}",
                log.queue_capacity
            ),
        );
    }
    if log.rotate_minutes > 1440 {
        return bad(
            "rotate_minutes",
            format!(
                "must be 0..=1440 minutes (0: one file per run), got {}",
                log.rotate_minutes
            ),
        );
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
    if g.lqr.q.iter().any(|q| *q < 0.0) {
        return Err(src.error(
            &key(&["lqr", "q"]),
            format!("weights must be >= 0, got {:?}", g.lqr.q),
        ));
    }
    if g.lqr.r <= 0.0 {
        return Err(src.error(
            &key(&["lqr", "r"]),
            format!("must be positive, got {}", g.lqr.r),
        ));
    }
    if g.bootstrap.lambda <= 0.0 {
        return Err(src.error(
            &key(&["bootstrap", "lambda"]),
            format!("λ must be positive, got {}", g.bootstrap.lambda),
        ));
    }
    let p_u = validate_p(src, "upright", &g.upright.p)?;
    let p_r = validate_p(src, "rest", &g.rest.p)?;
    Ok(Gains {
        lqr_q: g.lqr.q,
        lqr_r: g.lqr.r,
        kappa_u: Stabilizer::new(Equilibrium::Upright, g.upright.k, p_u),
        kappa_r: Stabilizer::new(Equilibrium::Rest, g.rest.k, p_r),
        l: gain_from_rows(&g.observer.l),
        l_throw: g.observer.l_throw.as_ref().map(gain_from_rows),
        kappa0: Bootstrap {
            lambda: g.bootstrap.lambda,
        },
    })
}

pub(crate) fn validate_sets(src: &Source, s: &raw::RawSets) -> Result<Sets, ConfigError> {
    let positive = [
        ("c_hat_u", s.c_hat_u),
        ("c_u", s.c_u),
        ("c_hat_r", s.c_hat_r),
        ("c_r", s.c_r),
        ("c_r_to_u", s.c_r_to_u),
        ("c_ur_to_r", s.c_ur_to_r),
        ("c_ru_to_r", s.c_ru_to_r),
        ("rho_ur", s.rho_ur),
        ("rho_ru", s.rho_ru),
        ("tau_r_to_u", s.tau_r_to_u),
        ("tau_ur_to_r", s.tau_ur_to_r),
        ("tau_ru_to_r", s.tau_ru_to_r),
    ];
    for (k, v) in positive {
        if v <= 0.0 {
            return Err(src.error(&key(&[k]), format!("must be positive, got {v}")));
        }
        if k.starts_with("tau") && v > MAX_SCHEDULE_S {
            return Err(src.error(
                &key(&[k]),
                format!("must be at most {MAX_SCHEDULE_S} s, got {v}"),
            ));
        }
    }
    if s.c_u >= s.c_hat_u {
        return Err(src.error(
            &key(&["c_u"]),
            format!(
                "hysteresis needs c_u < c_hat_u, got {} >= {}",
                s.c_u, s.c_hat_u
            ),
        ));
    }
    if s.c_r >= s.c_hat_r {
        return Err(src.error(
            &key(&["c_r"]),
            format!(
                "hysteresis needs c_r < c_hat_r, got {} >= {}",
                s.c_r, s.c_hat_r
            ),
        ));
    }
    for (k, v) in [("rho_ur", s.rho_ur), ("rho_ru", s.rho_ru)] {
        if v > std::f64::consts::PI {
            return Err(src.error(&key(&[k]), format!("must be at most π, got {v}")));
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

pub(crate) fn validate_planner(
    src: &Source,
    p: &raw::RawPlanner,
) -> Result<Option<PlannerConfig>, ConfigError> {
    let d = PlannerConfig::default();
    let (ds, dr) = (d.settings, d.rules);
    let mut err = None;
    let mut num = |k: &str, v: Option<f64>, default: f64, lo: f64, hi: f64| -> f64 {
        let x = v.unwrap_or(default);
        if err.is_none() && !(lo..=hi).contains(&x) {
            err = Some(src.error(
                &key(&["planner", k]),
                format!("must be in [{lo}, {hi}], got {x}"),
            ));
        }
        x
    };
    let settings = PlannerSettings {
        dt_s: num("dt_s", p.dt_s, ds.dt_s, 0.0005, 0.05),
        horizon_s: num("horizon_s", p.horizon_s, ds.horizon_s, 0.05, 10.0),
        max_horizon_s: num(
            "max_horizon_s",
            p.max_horizon_s,
            ds.max_horizon_s,
            0.05,
            10.0,
        ),
        min_horizon_s: num(
            "min_horizon_s",
            p.min_horizon_s,
            ds.min_horizon_s,
            0.0,
            10.0,
        ),
        iterations: num(
            "iterations",
            p.iterations.map(f64::from),
            ds.iterations as f64,
            1.0,
            1000.0,
        ) as usize,
        r: num("r", p.r, ds.r, 1e-9, 1e6),
        w_height: num("w_height", p.w_height, ds.w_height, 0.0, 1e6),
        w_terminal: num("w_terminal", p.w_terminal, ds.w_terminal, 1e-9, 1e9),
        every_periods: num(
            "every_periods",
            p.every_periods.map(f64::from),
            f64::from(ds.every_periods),
            1.0,
            100_000.0,
        ) as u32,
        latency_periods: num(
            "latency_periods",
            p.latency_periods.map(f64::from),
            f64::from(ds.latency_periods),
            0.0,
            100_000.0,
        ) as u32,
        ..ds
    };
    let rules = PlanRules {
        land_fraction: num(
            "land_fraction",
            p.land_fraction,
            dr.land_fraction,
            1e-6,
            1.0,
        ),
        max_age_s: num("max_age_s", p.max_age_s, dr.max_age_s, 0.0, 10.0),
        funnel_angle_rad: num(
            "funnel_angle_rad",
            p.funnel_angle_rad,
            dr.funnel_angle_rad,
            1e-6,
            std::f64::consts::PI,
        ),
        funnel_rate_rad_s: num(
            "funnel_rate_rad_s",
            p.funnel_rate_rad_s,
            dr.funnel_rate_rad_s,
            1e-6,
            1e3,
        ),
        tau_plan_s: num("tau_plan_s", p.tau_plan_s, dr.tau_plan_s, 0.01, 60.0),
        max_misses: num(
            "max_misses",
            p.max_misses.map(f64::from),
            f64::from(dr.max_misses),
            1.0,
            1000.0,
        ) as u32,
        backoff_s: num("backoff_s", p.backoff_s, dr.backoff_s, 0.0, 3600.0),
    };
    if let Some(e) = err {
        return Err(e);
    }
    let bad = |k: &str, m: String| Err(src.error(&key(&["planner", k]), m));
    if settings.horizon_s > settings.max_horizon_s {
        return bad(
            "horizon_s",
            format!(
                "must not exceed planner.max_horizon_s = {}, got {}",
                settings.max_horizon_s, settings.horizon_s
            ),
        );
    }
    if settings.min_horizon_s > settings.horizon_s {
        return bad(
            "min_horizon_s",
            format!(
                "must not exceed planner.horizon_s = {}, got {}",
                settings.horizon_s, settings.min_horizon_s
            ),
        );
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
    };
    if !(0.0..=0.9).contains(&x.design_box) {
        return bad(
            "design_box",
            format!("must be in [0, 0.9], got {}", x.design_box),
        );
    }
    if x.design_random_plants > 10_000 {
        return bad(
            "design_random_plants",
            format!("must be at most 10000, got {}", x.design_random_plants),
        );
    }
    if x.design_coulomb_nm.iter().any(|c| !(0.0..=5.0).contains(c)) {
        return bad(
            "design_coulomb_nm",
            format!("each must be in [0, 5] N·m, got {:?}", x.design_coulomb_nm),
        );
    }
    if !(1..=16).contains(&x.design_family_max) {
        return bad(
            "design_family_max",
            format!("must be in [1, 16], got {}", x.design_family_max),
        );
    }
    Ok(x)
}

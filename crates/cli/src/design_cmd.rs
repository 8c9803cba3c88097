//! `pendubot design lqr|throws|basins`.

use crate::common::ConfigArgs;
use crate::design_files::{schedule_path, u_array, write_time_outs};
use anyhow::{Context, Result};
use clap::Subcommand;
use pendubot_config::Config;
use pendubot_config::{ScheduleRequirement, float_array, float_matrix, update_file};
use pendubot_control::{FrictionCompensation, Tracking};
use pendubot_design::basins::{BasinOptions, BasinSetup};
use pendubot_design::configured::{design_throw, throw_setup};
use pendubot_design::friction::compensation;
use pendubot_design::lqr::{LqrDesign, LqrWeights, design};
use pendubot_design::throws::{
    LandingReport, SearchOptions, ThrowKind, ThrowSet, ThrowSetup, landing_check,
};
use pendubot_model::Equilibrium;

#[derive(Subcommand, Debug)]
pub enum DesignCommand {
    /// κ_u and κ_r by discrete LQR on the ZOH discretization (section III-B).
    Lqr {
        /// Print {"upright": {"K", "P"}, "rest": {...}} as JSON.
        #[arg(long)]
        json: bool,
        /// Write K and P into the gains file, keeping everything else in it.
        #[arg(long)]
        write: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Search, record and check the throws α_r→u, α_ur→r, α_ru→r on the simulated plant.
    Throws {
        /// Write the schedule files and the chosen time-outs τ into the sets file.
        #[arg(long)]
        write: bool,
        /// Design only these throws (r_to_u, ur_to_r, ru_to_r); default all three.
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Fresh starts sampled in S for the landing check.
        #[arg(long, default_value_t = 500)]
        samples: usize,
        /// Random local-search steps per refined candidate.
        #[arg(long, default_value_t = 60)]
        refine_steps: usize,
        /// Seed of the search and of the check.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print landing rates for smaller throw sets S too (c and ρ scaled by 1/2, 1/4, 1/10).
        #[arg(long)]
        sweep: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// The observer gain L as a steady-state Kalman gain of the linearization at A_u (III-E).
    Observer {
        /// Process noise intensity on the joint accelerations.
        #[arg(long, default_value_t = 1.0)]
        q_vel: f64,
        /// Measurement noise on the angles (smaller: a faster observer; 1 gives error poles near
        /// −32 rad/s, fast enough to follow a throw on a plant 5 % off the model, slow enough
        /// not to lose slow motions between encoder counts).
        #[arg(long, default_value_t = 1.0)]
        r: f64,
        /// Measurement noise of the gain used while a throw runs (`observer.l_throw`): much
        /// smaller, so x̂ follows the fast motion of a throw on a plant off the model (10⁻³:
        /// error poles ≈ −178 rad/s; 10⁻⁴, ≈ −314 rad/s, follows model errors a little better
        /// but passes three times more angle noise into the throw).
        #[arg(long, default_value_t = 1e-3)]
        throw_r: f64,
        #[command(flatten)]
        path: EstimatePath,
        /// Print {"L": [[4x2]], "poles": {...}} as JSON.
        #[arg(long)]
        json: bool,
        /// Write L into the gains file.
        #[arg(long)]
        write: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Estimate ĉ and the catch level c of κ_u and κ_r by simulation, with the torque limit.
    Basins {
        /// Boundary states sampled per level.
        #[arg(long, default_value_t = 200)]
        samples: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Write the estimated catch levels c_u and c_r into the sets file.
        #[arg(long)]
        write: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn describe(r: &LandingReport) -> String {
    format!(
        "{}/{} landed, {}/{} caught ({:.1} %), landing time p50 {:.3} s, p95 {:.3} s, max {:.3} s",
        r.landed,
        r.n,
        r.caught,
        r.n,
        100.0 * r.rate(),
        percentile(&r.landing_times_s, 0.5),
        percentile(&r.landing_times_s, 0.95),
        r.max_landing_s()
    )
}

fn run_throws(
    write: bool,
    only: &[String],
    samples: usize,
    refine_steps: usize,
    seed: u64,
    sweep: bool,
    config: &ConfigArgs,
) -> Result<()> {
    if samples == 0 {
        return Err(crate::common::usage(
            "--samples must be at least 1 (a landing check of no starts checks nothing)",
        ));
    }
    let c = config.load(ScheduleRequirement::Ignored)?;
    let kinds = parse_kinds(only)?;
    if c.throw.tracking == Tracking::Tvlqr {
        return crate::design_throws_cl::run(&c, &kinds, write, refine_steps, seed);
    }
    run_open_loop_throws(&c, kinds, write, samples, refine_steps, seed, sweep)
}

/// The throws named by `--only` (all three when empty).
fn parse_kinds(only: &[String]) -> Result<Vec<ThrowKind>> {
    Ok(if only.is_empty() {
        ThrowKind::ALL.to_vec()
    } else {
        only.iter()
            .map(|n| {
                ThrowKind::ALL
                    .into_iter()
                    .find(|k| k.name() == n)
                    .ok_or_else(|| {
                        crate::common::usage(format!(
                            "--only `{n}`: expected r_to_u, ur_to_r or ru_to_r"
                        ))
                    })
            })
            .collect::<Result<_>>()?
    })
}

/// `throw.tracking = "open-loop"`: the paper's open-loop schedules, searched and checked by
/// open-loop replay.
fn run_open_loop_throws(
    c: &Config,
    kinds: Vec<ThrowKind>,
    write: bool,
    samples: usize,
    refine_steps: usize,
    seed: u64,
    sweep: bool,
) -> Result<()> {
    let c = c.clone();
    let mut sets_updates = Vec::new();
    for kind in kinds {
        let (setup, set): (ThrowSetup, ThrowSet) = throw_setup(&c, kind);
        errln!(
            "designing α_{} on the simulated plant (torque limit {} N·m, catch at V <= {}, τ = {} s)",
            kind.name(),
            setup.torque_limit_nm,
            setup.c,
            setup.tau
        );
        let opts = SearchOptions {
            refine_steps,
            seed,
            ..SearchOptions::default()
        };
        let pb = crate::common::progress_bar(1, "search");
        let dt = design_throw(&c, kind, &opts, samples, |done, total| {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        });
        pb.finish_and_clear();
        let designed = &dt.designed;
        let rec = &designed.recording;
        let p = designed.policy;
        outln!(
            "α_{}: J^P = {:.2}, J^D = {:.2}, reference T = {:.3} s, Δ = {:.3}, harmonics [{:.3}, {:.3}, {:.3}]; nominal min V = {:.0} at {:.3} s, peak |u| = {:.2} N·m",
            kind.name(),
            p.jp,
            p.jd,
            p.reference.duration_s,
            p.reference.delta,
            p.reference.harmonics[0],
            p.reference.harmonics[1],
            p.reference.harmonics[2],
            rec.min_v,
            rec.t_min_s,
            rec.u.iter().fold(0.0f64, |m, v| m.max(v.abs()))
        );
        let report = &dt.report;
        outln!(
            "  open-loop replay from {} starts in S (c = {}, ρ = {}): {}",
            samples,
            set.c,
            set.rho,
            describe(report)
        );
        if sweep {
            for f in [0.5, 0.25, 0.1] {
                let smaller = ThrowSet {
                    c: set.c * f,
                    rho: set.rho * f.sqrt(),
                };
                let r = landing_check(&setup, &smaller, &rec.u, samples, seed ^ 0x5eed);
                outln!(
                    "    with c = {:.3e}, ρ = {:.3}: {}",
                    smaller.c,
                    smaller.rho,
                    describe(&r)
                );
            }
        }
        let tau = dt.tau;
        outln!(
            "  time-out τ_{} = {:.2} s (slowest landing {:.3} s + 0.25 s)",
            kind.name(),
            tau,
            report.max_landing_s()
        );
        if write {
            let path = schedule_path(&c, kind);
            write_schedule(
                path,
                &c,
                kind,
                &setup,
                &set,
                designed,
                report,
                &dt.schedule.u,
            )?;
            errln!("wrote {}", path.display());
            sets_updates.push((format!("tau_{}", kind.name()), tau));
        }
    }
    if write {
        write_time_outs(&c, &sets_updates)?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn write_schedule(
    path: &std::path::Path,
    c: &Config,
    kind: ThrowKind,
    setup: &ThrowSetup,
    set: &ThrowSet,
    d: &pendubot_design::throws::Designed,
    report: &LandingReport,
    u: &[f64],
) -> Result<()> {
    let p = d.policy;
    let th = setup.plant.to_array();
    let text = format!(
        "# α_{name}: the open-loop schedule of the {name} throw, written by `pendubot design throws --write`.\n\
         # Recorded from a PFL + PD throw (eq. 8) run on the simulated plant below, one sample per T_s.\n\
         period_s = {ts:?}\n\
         {u_array}\n\
         [design]\n\
         jp = {jp:?}\njd = {jd:?}\nreference_phi0 = {phi0:?}\nreference_delta = {delta:?}\n\
         reference_duration_s = {tt:?}\nreference_harmonics = [{a1:?}, {a2:?}, {a3:?}]\n\
         torque_limit_nm = {lim:?}\nplant_theta = [{t1:?}, {t2:?}, {t3:?}, {t4:?}, {t5:?}, {t6:?}, {t7:?}]\n\
         throw_set_c = {sc:?}\nthrow_set_rho = {sr:?}\ncatch_level = {cc:?}\n\
         landing_check_starts = {n}\nlanding_check_caught = {caught}\n\n",
        name = kind.name(),
        ts = c.ts(),
        jp = p.jp,
        jd = p.jd,
        phi0 = p.reference.phi0,
        delta = p.reference.delta,
        tt = p.reference.duration_s,
        a1 = p.reference.harmonics[0],
        a2 = p.reference.harmonics[1],
        a3 = p.reference.harmonics[2],
        lim = setup.torque_limit_nm,
        t1 = th[0],
        t2 = th[1],
        t3 = th[2],
        t4 = th[3],
        t5 = th[4],
        t6 = th[5],
        t7 = th[6],
        sc = set.c,
        sr = set.rho,
        cc = setup.c,
        n = report.n,
        caught = report.caught,
        u_array = u_array(u),
    );
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    pendubot_config::write_atomically(path, text.as_bytes())?;
    Ok(())
}

/// The basin question for `kappa` on `c`'s simulated plant, period and torque limit.
pub fn basin_setup(c: &Config, kappa: &pendubot_control::Stabilizer) -> BasinSetup {
    // The basins are the paper's question, on a plant without Coulomb friction under state
    // feedback: κ_u's friction compensation (which cancels friction that is not there, and the
    // observer's offset that is not there either) is left out.
    BasinSetup {
        kappa: kappa.clone().with_friction(FrictionCompensation::OFF),
        plant: c.sim.plant,
        ts: c.ts(),
        torque_limit_nm: c.torque_limit_nm(),
        substeps: c.sim.substeps.min(2),
    }
}

fn run_basins(samples: usize, json: bool, write: bool, config: &ConfigArgs) -> Result<()> {
    if samples == 0 {
        return Err(crate::common::usage(
            "--samples must be at least 1 (an estimate from no samples is no estimate)",
        ));
    }
    let c = config.load(ScheduleRequirement::Ignored)?;
    let mut out = serde_json::Map::new();
    let mut updates = Vec::new();
    for (name, kappa, c_hat_paper, c_hat, key) in [
        ("upright", &c.gains.kappa_u, 15000.0, c.sets.c_hat_u, "c_u"),
        ("rest", &c.gains.kappa_r, 1000.0, c.sets.c_hat_r, "c_r"),
    ] {
        let setup = basin_setup(&c, kappa);
        let pb = crate::common::progress_bar(24, name);
        // ĉ: convergence from the boundary (V may grow on the way, up to 50×).
        let conv = BasinOptions {
            samples,
            max_growth: 50.0,
            ..BasinOptions::default()
        };
        let est_hat = pendubot_design::basins::estimate(
            &setup,
            c_hat / 20.0,
            c_hat * 100.0,
            14,
            &conv,
            |i, _| pb.set_position(i as u64),
        );
        // c: for the configured ĉ, from V = c the catch never passes above ĉ.
        let mut lo = c_hat / 20.0;
        let mut hi = 0.95 * c_hat;
        let rate = |level: f64| {
            let o = BasinOptions {
                samples,
                max_growth: c_hat / level,
                ..BasinOptions::default()
            };
            pendubot_design::basins::success_rate(&setup, level, &o)
        };
        let catch_level = if rate(hi) >= 1.0 {
            hi
        } else {
            for i in 0..12 {
                pb.set_position(12 + i);
                let mid = 0.5 * (lo + hi);
                if rate(mid) >= 1.0 { lo = mid } else { hi = mid }
            }
            lo
        };
        pb.finish_and_clear();
        let c_round = (catch_level / 50.0).floor() * 50.0;
        if !json {
            outln!(
                "{name}: ĉ estimate {}{:.0} (paper {c_hat_paper}); with ĉ = {c_hat} the catch level c that never passes above ĉ is {:.0} ({:.0} % of ĉ; paper 95 %), torque limit {} N·m, {samples} samples per level",
                if est_hat.c_hat >= c_hat * 100.0 {
                    "at least "
                } else {
                    ""
                },
                est_hat.c_hat,
                c_round,
                100.0 * c_round / c_hat,
                setup.torque_limit_nm
            );
        }
        out.insert(
            name.to_string(),
            serde_json::json!({ "c_hat_estimate": est_hat.c_hat, "c_hat_paper": c_hat_paper, "c_hat": c_hat, "c": c_round, "samples": samples, "torque_limit_nm": setup.torque_limit_nm }),
        );
        updates.push((key, c_round));
    }
    if json {
        outln!("{}", serde_json::Value::Object(out));
    }
    if write && let Some((k, v)) = updates.iter().find(|(_, v)| v.is_nan() || *v <= 0.0) {
        anyhow::bail!(
            "the basin estimate failed ({k} = {v}): nothing written to {}",
            c.files.sets.display()
        );
    }
    if write {
        let items: Vec<(&str, toml_edit::Item)> = updates
            .iter()
            .map(|(k, v)| (*k, toml_edit::value(*v)))
            .collect();
        update_file(&c.files.sets, &items)?;
        errln!("wrote c_u and c_r to {}", c.files.sets.display());
    }
    Ok(())
}

fn matrix_rows(d: &LqrDesign) -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = d.p[(i, j)];
        }
    }
    m
}

pub fn run(cmd: &DesignCommand) -> Result<()> {
    match cmd {
        DesignCommand::Throws {
            write,
            only,
            samples,
            refine_steps,
            seed,
            sweep,
            config,
        } => run_throws(*write, only, *samples, *refine_steps, *seed, *sweep, config),
        DesignCommand::Observer {
            q_vel,
            r,
            throw_r,
            path,
            json,
            write,
            config,
        } => run_observer(*q_vel, *r, *throw_r, path, *json, *write, config),
        DesignCommand::Basins {
            samples,
            json,
            write,
            config,
        } => run_basins(*samples, *json, *write, config),
        DesignCommand::Lqr {
            json,
            write,
            config,
        } => {
            let c = config.load(ScheduleRequirement::Ignored)?;
            let w = LqrWeights {
                q_diag: c.gains.lqr_q,
                r: c.gains.lqr_r,
                ts: c.ts(),
            };
            let up = design(&c.plant, Equilibrium::Upright, &w).context("designing κ_u")?;
            let rest = design(&c.plant, Equilibrium::Rest, &w).context("designing κ_r")?;
            let friction = compensation(&c.plant, &up, &c.gains.l, c.gains.lqr_coulomb_nm)
                .context("designing κ_u's friction compensation")?;
            if *json {
                let node = |d: &LqrDesign| serde_json::json!({ "K": d.k, "P": matrix_rows(d) });
                let mut upright = node(&up);
                upright["friction_nm"] = serde_json::json!(friction.amplitude_nm);
                outln!(
                    "{}",
                    serde_json::json!({ "upright": upright, "rest": node(&rest) })
                );
            } else {
                for (name, d) in [("κ_u (upright)", &up), ("κ_r (rest)", &rest)] {
                    outln!(
                        "{name}: K = [{}]",
                        d.k.iter()
                            .map(|v| format!("{v:.4}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                    outln!("  P =");
                    for row in matrix_rows(d) {
                        outln!(
                            "    [{}]",
                            row.iter()
                                .map(|v| format!("{v:12.1}"))
                                .collect::<Vec<_>>()
                                .join(" ")
                        );
                    }
                    let mut moduli: Vec<f64> = d.poles.iter().map(|z| z.norm()).collect();
                    moduli.sort_by(f64::total_cmp);
                    outln!(
                        "  closed-loop pole moduli: {}",
                        moduli
                            .iter()
                            .map(|v| format!("{v:.5}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                }
                let [c1, c2] = c.gains.lqr_coulomb_nm;
                outln!(
                    "κ_u's friction compensation for Coulomb {c1} / {c2} N·m: friction_nm = [{:.4}, {:.4}] (h1 = {:.3}, h2 = {:.3}; without it ĉ2 would leave φ1 {:.3} rad off)",
                    friction.amplitude_nm[0],
                    friction.amplitude_nm[1],
                    friction.h1,
                    friction.h2,
                    friction.offset_rad
                );
            }
            if *write {
                update_file(
                    &c.files.gains,
                    &[
                        ("upright.k", float_array(&up.k)),
                        ("upright.friction_nm", float_array(&friction.amplitude_nm)),
                        ("upright.p", float_matrix(&matrix_rows(&up))),
                        ("rest.k", float_array(&rest.k)),
                        ("rest.p", float_matrix(&matrix_rows(&rest))),
                    ],
                )?;
                errln!(
                    "wrote K and P of κ_u and κ_r, and κ_u's friction compensation, to {}",
                    c.files.gains.display()
                );
            }
            Ok(())
        }
    }
}

/// The estimate path after the observer gain (issue 19): the observer bank over assumed loop
/// delays and the laws' velocity low-pass, written with L by `design observer --write`.
#[derive(Debug, Clone, clap::Args)]
pub struct EstimatePath {
    /// The longest loop delay the observer bank assumes, ms (`observer.delay_max_ms`; 0: the
    /// paper's single observer, the default). 40: the benchmark's whole delay range.
    #[arg(long, default_value_t = 0.0)]
    pub delay_max_ms: f64,
    /// The step between the bank's assumed delays, ms (`observer.delay_step_ms`).
    #[arg(long, default_value_t = 4.0)]
    pub delay_step_ms: f64,
    /// The time constant of the laws' velocity low-pass, ms (`observer.velocity_filter_ms`;
    /// 0: none, the default). Its lag is covered by the model's accelerations.
    #[arg(long, default_value_t = 0.0)]
    pub velocity_filter_ms: f64,
}

fn run_observer(
    q_vel: f64,
    r: f64,
    throw_r: f64,
    path: &EstimatePath,
    json: bool,
    write: bool,
    config: &ConfigArgs,
) -> Result<()> {
    use pendubot_control::observer::gain_rows;
    use pendubot_design::observer::{design_l, error_poles};
    let c = config.load(ScheduleRequirement::Ignored)?;
    let l = design_l(&c.plant, Equilibrium::Upright, c.ts(), q_vel, r).context("designing L")?;
    let mut poles = serde_json::Map::new();
    for e in Equilibrium::ALL {
        let p = error_poles(&c.plant, e, &l);
        let slowest = p.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        if slowest.is_nan() || slowest >= 0.0 {
            anyhow::bail!(
                "L does not stabilize the error dynamics at A_{} (slowest real part {slowest})",
                e.name()
            );
        }
        poles.insert(
            e.name().to_string(),
            serde_json::json!(p.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>()),
        );
        if !json {
            outln!(
                "error poles at A_{}: {}",
                e.name(),
                p.iter()
                    .map(|z| format!("{:.1}{:+.1}i", z.re, z.im))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    if json {
        outln!(
            "{}",
            serde_json::json!({ "L": gain_rows(&l), "poles": poles })
        );
    } else {
        outln!("L = {:?}", gain_rows(&l));
    }
    let l_throw = design_l(&c.plant, Equilibrium::Upright, c.ts(), q_vel, throw_r)
        .context("designing the throw gain")?;
    for e in Equilibrium::ALL {
        let p = error_poles(&c.plant, e, &l_throw);
        if p.iter().any(|z| z.re.is_nan() || z.re >= 0.0) {
            anyhow::bail!(
                "the throw gain does not stabilize the error dynamics at A_{}",
                e.name()
            );
        }
    }
    if !json {
        let p = error_poles(&c.plant, Equilibrium::Upright, &l_throw);
        outln!(
            "L_throw (r = {throw_r}) = {:?}; error poles at A_u: {}",
            gain_rows(&l_throw),
            p.iter()
                .map(|z| format!("{:.1}{:+.1}i", z.re, z.im))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if write {
        update_file(
            &c.files.gains,
            &[
                ("observer.l", float_matrix(&gain_rows(&l))),
                ("observer.l_throw", float_matrix(&gain_rows(&l_throw))),
                ("observer.delay_max_ms", toml_edit::value(path.delay_max_ms)),
                (
                    "observer.delay_step_ms",
                    toml_edit::value(path.delay_step_ms),
                ),
                (
                    "observer.velocity_filter_ms",
                    toml_edit::value(path.velocity_filter_ms),
                ),
            ],
        )?;
        errln!(
            "wrote L, L_throw and the estimate path (delays 0…{} ms by {} ms, velocity \
             low-pass {} ms) to {}",
            path.delay_max_ms,
            path.delay_step_ms,
            path.velocity_filter_ms,
            c.files.gains.display()
        );
    }
    Ok(())
}

//! `bench robustness --protocol dfki-v2`: the double-pendulum project's robustness benchmark
//! v2 for the pendubot (`leaderboard/pendubot/robustness_v2/benchmark_controller.py`, with
//! `analysis/benchmark.py`, `benchmark_scores.py` and `simulation/simulation.py`), point by
//! point. Every episode from rest for 10 s, a success when the final true state is within
//! (0.35, 0.35, 1, 1) of upright; six criteria of 21 cases each (50 for the perturbations),
//! a noise σ passing when more than 5 of its 10 runs succeed; the overall score the plain mean
//! of the six. Our angle-noise criterion runs beside them as `angle_noise`, outside the mean.
//!
//! The model criterion varies the physical parameters of the true plant one at a time
//! ([`PHYSICAL_PARAMETERS`]) when the configuration describes the plant physically; on a θ-only
//! configuration it is its θ-form ([`THETA_PARAMETERS`]): θ1…θ5 × 0.75…1.25, the viscous
//! friction θ6, θ7 and the Coulomb friction `cf·atan(100 φ̇)` at the protocol's absolute values.
//!
//! The protocol's controllers run at 500 Hz; our loop runs at 2 kHz. Where that matters the
//! effect keeps the protocol's 2 ms: the velocity and torque noise are redrawn every 2 ms and
//! held, the delays are whole 2 ms steps, and the motor response `k` per 2 ms is given to the
//! board as the per-period `k'` of the same decay ([`per_period_response`]).

use super::robustness_criteria::{
    Crit, CriterionScore, Episode, failures, finish_episodes, linspace, mean_score, run_episodes,
    score,
};
use super::{Bench, Failure, set};
use pendubot_daq::DaqError;
use pendubot_daq::sim::{GaussianPulse, Script, SimSettings};
use pendubot_model::{Physical, THETA_KEYS};
use serde::Serialize;

/// The protocol's simulation and control step, s (500 Hz).
pub const DFKI_DT_S: f64 = 0.002;

/// The model parameters of the physical form, in the protocol's order.
pub const PHYSICAL_PARAMETERS: [&str; 10] = [
    "Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2",
];

/// The model parameters of the θ-form (a θ-only configuration).
pub const THETA_PARAMETERS: [&str; 9] = [
    "theta1", "theta2", "theta3", "theta4", "theta5", "b1", "b2", "cf1", "cf2",
];

/// `bench robustness --protocol dfki-v2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DfkiV2Options {
    /// The bench's seed; episode i uses `run_seed(seed, i)`.
    pub seed: u64,
    /// The true plant's physical description (None: the θ-form of the model criterion).
    pub physical: Option<Physical>,
    /// Values per criterion (21; fewer only for quick checks, not comparable).
    pub values: usize,
    /// Runs per σ of the noise criteria (10).
    pub noise_runs: usize,
    /// Runs of the perturbation criterion (50).
    pub perturbation_runs: usize,
}

impl DfkiV2Options {
    /// The protocol's grid.
    pub fn standard(seed: u64, physical: Option<Physical>) -> DfkiV2Options {
        DfkiV2Options {
            seed,
            physical,
            values: 21,
            noise_runs: 10,
            perturbation_runs: 50,
        }
    }

    /// The number of episodes (for a progress bar).
    pub fn episodes(&self) -> usize {
        let params = if self.physical.is_some() {
            PHYSICAL_PARAMETERS.len()
        } else {
            THETA_PARAMETERS.len()
        };
        params * model_grid_len(self.values)
            + 3 * self.values * self.noise_runs
            + 2 * self.values
            + self.perturbation_runs
    }
}

/// The six criteria under the benchmark's names.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DfkiV2Criteria {
    /// One model parameter at a time (cases named after it).
    pub model: CriterionScore,
    /// Noise on the estimate's velocities, σ in [0, 0.5] rad/s, 10 runs each.
    pub velocity_noise: CriterionScore,
    /// Torque noise, σ in [0, 1.1] N·m, 10 runs each.
    pub torque_noise: CriterionScore,
    /// Motor response k in [0.1, 2.0] per 2 ms.
    pub motor_response: CriterionScore,
    /// Delay of the measured angles in [0, 40] ms, whole 2 ms steps.
    pub delay: CriterionScore,
    /// 50 runs of Gaussian torque pulses.
    pub perturbation: CriterionScore,
}

/// The report of `bench robustness --protocol dfki-v2`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DfkiV2Report {
    /// `dfki-v2`.
    pub protocol: &'static str,
    /// `physical` or `theta` (the θ-form of the model criterion).
    pub model_form: &'static str,
    /// The six criteria.
    pub criteria: DfkiV2Criteria,
    /// The plain mean of the six.
    pub overall: f64,
    /// Our own criterion, outside the mean: angle noise σ in [0, 0.05] rad through the
    /// observer, 10 runs each.
    pub angle_noise: CriterionScore,
    /// Episodes run.
    pub episodes: usize,
    /// Every episode that did not end near A_u.
    pub failures: Vec<Failure>,
}

/// The protocol's `get_par_list`: `n` factors from 0.75 to 1.25 (one more when `n` is even,
/// so that 1 is among them) times `x0`; zeros for `x0 = 0`.
pub fn par_list(x0: f64, n: usize) -> Vec<f64> {
    if x0 != 0.0 {
        linspace(0.75, 1.25, model_grid_len(n))
            .into_iter()
            .map(|f| f * x0)
            .collect()
    } else {
        linspace(0.0, 1.25, n).into_iter().map(|f| f * x0).collect()
    }
}

fn model_grid_len(n: usize) -> usize {
    if n.is_multiple_of(2) { n + 1 } else { n }
}

/// The values the protocol gives model parameter `name` of nominal `nominal`: absolute grids
/// for `Ir` (0…1e-4), `b1`, `b2` (−0.1…0.1) and `cf1`, `cf2` (−0.2…0.2); the nominal × 0.75…1.25
/// for the others. The second value says whether they are scaled.
pub fn model_values(name: &str, nominal: f64, n: usize) -> (Vec<f64>, bool) {
    let n = model_grid_len(n);
    match name {
        "Ir" => (linspace(0.0, 1e-4, n), false),
        "b1" | "b2" => (linspace(-0.1, 0.1, n), false),
        "cf1" | "cf2" => (linspace(-0.2, 0.2, n), false),
        _ => (par_list(nominal, n), true),
    }
}

/// The nominal of physical parameter `name` of `p`.
pub fn physical_nominal(p: &Physical, name: &str) -> f64 {
    match name {
        "Ir" => p.motor_inertia_kgm2,
        "m1r1" => p.mass_kg[0] * p.com_m[0],
        "I1" => p.inertia_kgm2[0],
        "b1" => p.viscous_friction_nms[0],
        "cf1" => p.coulomb_friction_nm[0],
        "m2r2" => p.mass_kg[1] * p.com_m[1],
        "m2" => p.mass_kg[1],
        "I2" => p.inertia_kgm2[1],
        "b2" => p.viscous_friction_nms[1],
        _ => p.coulomb_friction_nm[1],
    }
}

/// `p` with physical parameter `name` at `v`, as the protocol changes it (`m1r1` moves r1,
/// `m2r2` moves r2, `m2` alone leaves r2 and I2), and the `--set` that gives it.
pub fn with_physical(p: &Physical, name: &str, v: f64) -> (Physical, [String; 2]) {
    let mut q = *p;
    let pair = |a: [f64; 2]| format!("[{:?},{:?}]", a[0], a[1]);
    let key = |k: &str| format!("sim.plant.physical.{k}");
    let arg = match name {
        "Ir" => {
            q.motor_inertia_kgm2 = v;
            set(&key("motor_inertia_kgm2"), format!("{v:?}"))
        }
        "m1r1" | "m2r2" => {
            let i = usize::from(name == "m2r2");
            q.com_m[i] = v / p.mass_kg[i];
            set(&key("com_m"), pair(q.com_m))
        }
        "I1" | "I2" => {
            q.inertia_kgm2[usize::from(name == "I2")] = v;
            set(&key("inertia_kgm2"), pair(q.inertia_kgm2))
        }
        "b1" | "b2" => {
            q.viscous_friction_nms[usize::from(name == "b2")] = v;
            set(&key("viscous_friction_nms"), pair(q.viscous_friction_nms))
        }
        "m2" => {
            q.mass_kg[1] = v;
            set(&key("mass_kg"), pair(q.mass_kg))
        }
        _ => {
            q.coulomb_friction_nm[usize::from(name == "cf2")] = v;
            set(&key("coulomb_friction_nm"), pair(q.coulomb_friction_nm))
        }
    };
    (q, arg)
}

/// The board's per-period motor response `k'` for the protocol's `k` per `periods` periods:
/// the same decay of the error per 2 ms, `|1 − k'|^periods = |1 − k|`, overshooting (k' > 1)
/// where k does. k = 1 stays ideal, k = 2 stays the edge of stability.
pub fn per_period_response(k: f64, periods: u32) -> f64 {
    let n = f64::from(periods.max(1));
    if k <= 1.0 {
        1.0 - (1.0 - k).powf(1.0 / n)
    } else {
        1.0 + (k - 1.0).powf(1.0 / n)
    }
}

/// The perturbations of run `seed`, drawn as the protocol's `get_random_gauss_perturbation_array`
/// draws them over 10 s: six peaks, each 1 + U·0.5 s after the previous one, shuffled, three
/// per joint, σ ~ U[0.05, 0.1] s, peak ±U[0.5, 5] N·m. Only joint 1's three are returned: the
/// protocol's pendubot plant (torque limit [6, 0], so `B = diag(1, 0)`) drops joint 2's.
pub fn dfki_perturbation_pulses(seed: u64) -> Vec<GaussianPulse> {
    let mut rng = fastrand::Rng::with_seed(seed);
    let (n, min_dist, t_final) = (6usize, 1.0, super::ROBUSTNESS_DURATION_S);
    let wiggle = (t_final - (n as f64 + 1.0) * min_dist) / n as f64;
    let mut mu = Vec::with_capacity(n);
    let mut t = 0.0;
    for _ in 0..n {
        t += min_dist + rng.f64() * wiggle;
        mu.push(t);
    }
    rng.shuffle(&mut mu);
    mu.truncate(3);
    mu.into_iter()
        .map(|t_center_s| {
            let sigma_s = 0.05 + 0.05 * rng.f64();
            let a = rng.f64() * 9.0 - 4.5;
            GaussianPulse {
                t_center_s,
                joint: 1,
                peak_nm: a + 0.5 * a.signum(),
                sigma_s,
            }
        })
        .collect()
}

fn episode(
    crit: Crit,
    parameter: &str,
    value: f64,
    settings: SimSettings,
    args: Vec<String>,
) -> Episode {
    Episode {
        crit,
        parameter: parameter.to_string(),
        value,
        nominal: None,
        scale: None,
        seed: 0,
        settings,
        script: Script::default(),
        args,
    }
}

/// Every episode of the protocol on the board `base` with the loop period `ts`, in the
/// criteria's order, angle noise last.
fn dfki_episodes(base: &SimSettings, ts: f64, opts: &DfkiV2Options) -> Vec<Episode> {
    let hold = ((DFKI_DT_S / ts).round() as u32).max(1);
    let mut out = Vec::new();
    let mut model = Vec::new();
    match &opts.physical {
        Some(p) => {
            for name in PHYSICAL_PARAMETERS {
                let nominal = physical_nominal(p, name);
                let (values, scaled) = model_values(name, nominal, opts.values);
                for v in values {
                    let (q, arg) = with_physical(p, name, v);
                    let mut plant = q.theta();
                    plant.gravity = base.plant.gravity;
                    let settings = SimSettings {
                        plant,
                        motor_inertia: q.motor_inertia_matrix(),
                        atan_friction_nm: q.coulomb_friction_nm,
                        ..base.clone()
                    };
                    model.push((name, v, nominal, scaled, settings, arg.to_vec()));
                }
            }
        }
        None => {
            let nominal_theta = base.plant.to_array();
            for name in THETA_PARAMETERS {
                let (index, joint) = match name {
                    "b1" => (Some(5), 0),
                    "b2" => (Some(6), 1),
                    "cf1" => (None, 0),
                    "cf2" => (None, 1),
                    _ => (THETA_KEYS.iter().position(|k| *k == name), 0),
                };
                let nominal = match index {
                    Some(i) => nominal_theta[i],
                    None => base.atan_friction_nm[joint],
                };
                let (values, scaled) = model_values(name, nominal, opts.values);
                for v in values {
                    let mut settings = base.clone();
                    let arg = match index {
                        Some(i) => {
                            let mut t = nominal_theta;
                            t[i] = v;
                            settings.plant =
                                pendubot_model::Theta::from_array(t, base.plant.gravity);
                            set(&format!("sim.plant.{}", THETA_KEYS[i]), format!("{v:?}"))
                        }
                        None => {
                            settings.atan_friction_nm[joint] = v;
                            let a = settings.atan_friction_nm;
                            set("sim.atan_friction_nm", format!("[{:?},{:?}]", a[0], a[1]))
                        }
                    };
                    model.push((name, v, nominal, scaled, settings, arg.to_vec()));
                }
            }
        }
    }
    for (name, v, nominal, scaled, settings, args) in model {
        out.push(Episode {
            nominal: Some(nominal),
            scale: (scaled && nominal != 0.0).then(|| v / nominal),
            ..episode(Crit::Model, name, v, settings, args)
        });
    }
    let mut push = |crit, parameter: &str, value, settings: SimSettings, args: Vec<String>| {
        out.push(episode(crit, parameter, value, settings, args));
    };
    let held = |mut s: SimSettings| {
        s.noise_hold_periods = hold;
        s
    };
    let hold_arg = set("sim.noise_hold_periods", hold);
    for sigma in linspace(0.0, 0.5, opts.values) {
        for _ in 0..opts.noise_runs {
            let settings = held(SimSettings {
                velocity_noise_rad_s: sigma,
                ..base.clone()
            });
            let mut args = set("sim.velocity_noise_rad_s", format!("{sigma:?}")).to_vec();
            args.extend(hold_arg.clone());
            push(
                Crit::VelocityNoise,
                "velocity_noise_rad_s",
                sigma,
                settings,
                args,
            );
        }
    }
    for sigma in linspace(0.0, 1.1, opts.values) {
        for _ in 0..opts.noise_runs {
            let settings = held(SimSettings {
                torque_noise_nm: sigma,
                ..base.clone()
            });
            let mut args = set("sim.torque_noise_nm", format!("{sigma:?}")).to_vec();
            args.extend(hold_arg.clone());
            push(Crit::TorqueNoise, "torque_noise_nm", sigma, settings, args);
        }
    }
    for k in linspace(0.1, 2.0, opts.values) {
        let kp = per_period_response(k, hold);
        let settings = SimSettings {
            motor_response: kp,
            ..base.clone()
        };
        let args = set("sim.motor_response", format!("{kp:?}")).to_vec();
        push(Crit::MotorResponse, "motor_response", k, settings, args);
    }
    for d in linspace(0.0, 0.040, opts.values) {
        // The protocol's int(delay / dt) steps of 2 ms (exact on its grid), in our periods.
        let steps = (d / DFKI_DT_S + 1e-9).floor() as usize * hold as usize;
        let settings = SimSettings {
            delay_steps: steps,
            ..base.clone()
        };
        let args = set("sim.delay_steps", steps).to_vec();
        push(Crit::Delay, "delay_s", d, settings, args);
    }
    for r in 0..opts.perturbation_runs {
        push(
            Crit::Perturbation,
            "perturbation",
            r as f64,
            base.clone(),
            Vec::new(),
        );
    }
    for sigma in linspace(0.0, 0.05, opts.values) {
        for _ in 0..opts.noise_runs {
            let settings = SimSettings {
                angle_noise_rad: sigma,
                ..base.clone()
            };
            let args = set("sim.angle_noise_rad", format!("{sigma:?}")).to_vec();
            push(
                Crit::MeasurementNoise,
                "angle_noise_rad",
                sigma,
                settings,
                args,
            );
        }
    }
    finish_episodes(&mut out, opts.seed, dfki_perturbation_pulses);
    out
}

/// `bench robustness --protocol dfki-v2`.
pub fn dfki_v2(
    bench: &Bench,
    opts: &DfkiV2Options,
    done: &(dyn Fn(usize) + Sync),
) -> Result<DfkiV2Report, DaqError> {
    let eps = dfki_episodes(&bench.sim, bench.params.ts, opts);
    let (ok, finals) = run_episodes(bench, &eps, done)?;
    let score = |crit, grouped| score(&eps, &ok, crit, grouped);
    let criteria = DfkiV2Criteria {
        model: score(Crit::Model, false),
        velocity_noise: score(Crit::VelocityNoise, true),
        torque_noise: score(Crit::TorqueNoise, true),
        motor_response: score(Crit::MotorResponse, false),
        delay: score(Crit::Delay, false),
        perturbation: score(Crit::Perturbation, false),
    };
    let overall = mean_score(&[
        &criteria.model,
        &criteria.velocity_noise,
        &criteria.torque_noise,
        &criteria.motor_response,
        &criteria.delay,
        &criteria.perturbation,
    ]);
    Ok(DfkiV2Report {
        protocol: "dfki-v2",
        model_form: if opts.physical.is_some() {
            "physical"
        } else {
            "theta"
        },
        criteria,
        overall,
        angle_noise: score(Crit::MeasurementNoise, true),
        episodes: eps.len(),
        failures: failures(bench, &eps, &ok, &finals),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_grids_are_the_protocols() {
        let p = Physical::DFKI_C1;
        let (ir, scaled) = model_values("Ir", physical_nominal(&p, "Ir"), 21);
        assert!(!scaled && ir.len() == 21 && ir[0] == 0.0 && (ir[20] - 1e-4).abs() < 1e-18);
        let (b, _) = model_values("b1", 0.0, 21);
        assert!((b[0] + 0.1).abs() < 1e-15 && b[10].abs() < 1e-15 && (b[20] - 0.1).abs() < 1e-15);
        let (cf, _) = model_values("cf2", 0.0, 21);
        assert!((cf[0] + 0.2).abs() < 1e-15 && (cf[20] - 0.2).abs() < 1e-15);
        let m1r1 = physical_nominal(&p, "m1r1");
        let (v, scaled) = model_values("m1r1", m1r1, 21);
        assert!(scaled);
        assert!((v[0] - 0.75 * m1r1).abs() < 1e-15 && (v[20] - 1.25 * m1r1).abs() < 1e-15);
        assert_eq!(v[10], m1r1);
        // An even count gets one more value, as get_par_list does.
        assert_eq!(model_values("I2", 0.05, 20).0.len(), 21);
        // m1r1 moves r1 (θ4 only: I1 is about the axis), m2 alone leaves r2 and I2.
        let (q, arg) = with_physical(&p, "m1r1", 1.25 * m1r1);
        assert!((q.com_m[0] - 0.25).abs() < 1e-12 && q.inertia_kgm2 == p.inertia_kgm2);
        assert!(arg[1].starts_with("sim.plant.physical.com_m=["));
        assert_eq!(q.theta().theta1, p.theta().theta1);
        let (q, _) = with_physical(&p, "m2", 0.5);
        assert_eq!(
            (q.mass_kg[1], q.com_m[1], q.inertia_kgm2[1]),
            (0.5, p.com_m[1], p.inertia_kgm2[1])
        );
        let (q, _) = with_physical(&p, "m2r2", 0.1);
        assert!((q.mass_kg[1] * q.com_m[1] - 0.1).abs() < 1e-15);
    }

    /// The values of criterion `crit`'s episodes, each once, in order.
    fn values(eps: &[Episode], crit: Crit) -> Vec<f64> {
        let mut v: Vec<f64> = eps
            .iter()
            .filter(|e| e.crit == crit)
            .map(|e| e.value)
            .collect();
        v.dedup();
        v
    }

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn the_episodes_are_the_protocols_grids_with_the_noise_held_2_ms() {
        let base = SimSettings::default();
        let opts = DfkiV2Options::standard(1, Some(Physical::DFKI_C1));
        let eps = dfki_episodes(&base, 0.0005, &opts);
        assert_eq!(eps.len(), opts.episodes());
        let grid = |a: f64, b: f64| {
            (0..21)
                .map(|i| a + (b - a) * i as f64 / 20.0)
                .collect::<Vec<_>>()
        };
        assert!(close(&values(&eps, Crit::VelocityNoise), &grid(0.0, 0.5)));
        assert!(close(&values(&eps, Crit::TorqueNoise), &grid(0.0, 1.1)));
        assert!(close(&values(&eps, Crit::MotorResponse), &grid(0.1, 2.0)));
        assert!(close(&values(&eps, Crit::Delay), &grid(0.0, 0.04)));
        assert_eq!(
            eps.iter().filter(|e| e.crit == Crit::Perturbation).count(),
            50
        );
        for e in &eps {
            let s = &e.settings;
            match e.crit {
                Crit::VelocityNoise => {
                    // On the velocities only, redrawn every 4 periods of 0.5 ms: 2 ms.
                    assert_eq!(s.velocity_noise_rad_s, e.value);
                    assert_eq!(s.noise_hold_periods, 4);
                    assert_eq!((s.angle_noise_rad, s.torque_noise_nm), (0.0, 0.0));
                    assert!(e.args.iter().any(|a| a == "sim.noise_hold_periods=4"));
                }
                Crit::TorqueNoise => {
                    assert_eq!(s.torque_noise_nm, e.value);
                    assert_eq!(s.noise_hold_periods, 4);
                }
                Crit::Delay => {
                    // Whole 2 ms steps of the protocol, 4 of our periods each.
                    assert_eq!(s.delay_steps as f64, (e.value / 0.0005).round());
                    assert_eq!(s.delay_steps % 4, 0);
                }
                Crit::MeasurementNoise => assert_eq!(s.angle_noise_rad, e.value),
                _ => assert_eq!(s.velocity_noise_rad_s, 0.0),
            }
        }
        // Physical form: ten parameters of 21 values, negative frictions among them.
        let model: Vec<&Episode> = eps.iter().filter(|e| e.crit == Crit::Model).collect();
        assert_eq!(model.len(), 210);
        for name in PHYSICAL_PARAMETERS {
            assert_eq!(model.iter().filter(|e| e.parameter == name).count(), 21);
        }
        let cf2: Vec<&&Episode> = model.iter().filter(|e| e.parameter == "cf2").collect();
        assert_eq!(cf2[0].settings.atan_friction_nm, [0.0, cf2[0].value]);
        assert!(cf2[0].value < -0.19);
        let b1 = model.iter().find(|e| e.parameter == "b1").unwrap();
        assert!((b1.settings.plant.theta6 + 0.1).abs() < 1e-12);
        // θ-form: nine parameters of 21.
        let theta = dfki_episodes(&base, 0.0005, &DfkiV2Options::standard(1, None));
        assert_eq!(theta.iter().filter(|e| e.crit == Crit::Model).count(), 189);
        // Seeds from the index: all distinct.
        let mut seeds: Vec<u64> = eps.iter().map(|e| e.seed).collect();
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), eps.len());
    }

    #[test]
    fn motor_response_keeps_the_decay_per_2_ms() {
        for k in linspace(0.1, 2.0, 21) {
            let kp = per_period_response(k, 4);
            assert!(
                ((1.0 - kp).abs().powi(4) - (1.0 - k).abs()).abs() < 1e-12,
                "{k}"
            );
            assert!((kp > 1.0) == (k > 1.0) && kp > 0.0 && kp <= 2.0);
        }
        assert_eq!(per_period_response(1.0, 4), 1.0);
        assert!((per_period_response(0.3, 1) - 0.3).abs() < 1e-15);
    }

    #[test]
    fn perturbations_are_the_protocols_joint_1_share() {
        for seed in 0..50 {
            let p = dfki_perturbation_pulses(seed);
            assert_eq!(p.len(), 3);
            for g in &p {
                assert_eq!(g.joint, 1);
                assert!((1.0..=9.0).contains(&g.t_center_s), "{g:?}");
                assert!((0.05..=0.1).contains(&g.sigma_s));
                assert!((0.5..=5.0).contains(&g.peak_nm.abs()));
            }
        }
    }
}

//! `bench robustness`: the criteria of the public double-pendulum robustness benchmark, each
//! episode from rest for 10 s, judged on its final state.

use super::{Bench, Failure, command, par_map, run_seed, set};
use crate::sim::SimRun;
use pendubot_daq::DaqError;
use pendubot_daq::sim::{GaussianPulse, Script, SimSettings};
use pendubot_model::wrap_angle;
use serde::Serialize;

/// Episode length of the robustness criteria, s.
pub const ROBUSTNESS_DURATION_S: f64 = 10.0;
/// Success tolerance on the final state about A_u: |φ1|, |φ2| (wrapped), |φ̇1|, |φ̇2|.
pub const ROBUSTNESS_TOLERANCE: [f64; 4] = [0.35, 1.0, 0.35, 1.0];

/// `bench robustness`. [`RobustnessOptions::standard`] is the benchmark's own grid; smaller
/// grids are for quick checks only (their scores are not comparable).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustnessOptions {
    /// The bench's seed; episode i uses [`run_seed`]`(seed, i)`.
    pub seed: u64,
    /// Values per criterion (21).
    pub values: usize,
    /// Runs per σ of the noise criteria (10; a σ passes when more than half succeed).
    pub noise_runs: usize,
    /// Runs of the perturbation criterion (50).
    pub perturbation_runs: usize,
}

impl RobustnessOptions {
    /// The benchmark's grid: 21 values, 10 runs per σ, 50 perturbation runs.
    pub fn standard(seed: u64) -> RobustnessOptions {
        RobustnessOptions {
            seed,
            values: 21,
            noise_runs: 10,
            perturbation_runs: 50,
        }
    }

    /// The number of episodes (for a progress bar).
    pub fn episodes(&self) -> usize {
        9 * self.values
            + 2 * self.values * self.noise_runs
            + 2 * self.values
            + self.perturbation_runs
    }
}

/// `n` evenly spaced values from `a` to `b` inclusive.
pub fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            if n == 1 {
                a
            } else {
                a + (b - a) * i as f64 / (n - 1) as f64
            }
        })
        .collect()
}

/// The benchmark's `overall`: the mean of its six criteria's scores.
pub fn mean_score(criteria: &[&CriterionScore; 6]) -> f64 {
    criteria.iter().map(|c| c.score).sum::<f64>() / criteria.len() as f64
}

/// Whether a final state (angles wrapped) is within [`ROBUSTNESS_TOLERANCE`] of A_u.
pub fn near_upright(x: &[f64; 4]) -> bool {
    (0..4).all(|i| {
        let v = if i % 2 == 0 { wrap_angle(x[i]) } else { x[i] };
        v.abs() < ROBUSTNESS_TOLERANCE[i]
    })
}

/// One value of a criterion and whether it passed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    /// `theta1`…`theta7`, `coulomb1`, `coulomb2`, `angle_noise_rad`, `torque_noise_nm`,
    /// `motor_response`, `delay_s`, `perturbation`.
    pub parameter: String,
    /// The scale factor for a θ, N·m for Coulomb friction, σ for noise, k, s of delay, the
    /// run's index for a perturbation.
    pub value: f64,
    /// The parameter's nominal value, where the case varies a model parameter (`dfki-v2`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nominal: Option<f64>,
    /// `value / nominal`, where the protocol scales the parameter (`dfki-v2`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Whether it passed.
    pub success: bool,
    /// Runs that ended near A_u (for the noise criteria, out of `runs`).
    pub successes: usize,
    /// Runs of this case.
    pub runs: usize,
}

/// A criterion: the fraction of its cases that passed, and the cases.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CriterionScore {
    /// Passed cases / cases.
    pub score: f64,
    /// Every case, in order.
    pub cases: Vec<Case>,
}

/// The six criteria.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Criteria {
    /// θ1..θ5 scaled in [0.75, 1.25], θ6, θ7 in [0, 2]×, Coulomb friction in [0, 0.2] N·m.
    pub model: CriterionScore,
    /// Angle noise σ in [0, 0.05] rad, 10 runs each.
    pub measurement_noise: CriterionScore,
    /// Torque noise σ in [0, 1.1] N·m, 10 runs each.
    pub torque_noise: CriterionScore,
    /// Motor response k in [0.1, 2.0].
    pub motor_response: CriterionScore,
    /// Delay of the measured angles in [0, 40] ms.
    pub delay: CriterionScore,
    /// 50 runs with three Gaussian torque pulses on joint 1.
    pub perturbation: CriterionScore,
}

/// The report of `bench robustness`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobustnessReport {
    /// The six criteria.
    pub criteria: Criteria,
    /// The mean of the six scores.
    pub overall: f64,
    /// Episodes run.
    pub episodes: usize,
    /// Every episode that did not end near A_u.
    pub failures: Vec<Failure>,
}

/// A criterion of either protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Crit {
    Model,
    MeasurementNoise,
    VelocityNoise,
    TorqueNoise,
    MotorResponse,
    Delay,
    Perturbation,
}

/// One robustness episode, fully described.
#[derive(Debug, Clone)]
pub(super) struct Episode {
    pub(super) crit: Crit,
    pub(super) parameter: String,
    pub(super) value: f64,
    /// The parameter's nominal value and, where it is scaled, the factor.
    pub(super) nominal: Option<f64>,
    pub(super) scale: Option<f64>,
    pub(super) seed: u64,
    pub(super) settings: SimSettings,
    pub(super) script: Script,
    /// The `pendubot sim` arguments beyond the prefix.
    pub(super) args: Vec<String>,
}

/// The three perturbation pulses of run `seed`: each peak 1 + U·0.5 s after the previous one
/// (the first after t = 0), σ ~ U[0.05, 0.1] s, peak ±U[0.5, 5] N·m, on joint 1.
pub fn perturbation_pulses(seed: u64) -> Vec<GaussianPulse> {
    let mut rng = fastrand::Rng::with_seed(seed);
    let mut t = 0.0;
    (0..3)
        .map(|_| {
            t += 1.0 + 0.5 * rng.f64();
            let sigma_s = 0.05 + 0.05 * rng.f64();
            let magnitude = 0.5 + 4.5 * rng.f64();
            let sign = if rng.bool() { 1.0 } else { -1.0 };
            GaussianPulse {
                t_center_s: t,
                joint: 1,
                peak_nm: sign * magnitude,
                sigma_s,
            }
        })
        .collect()
}

fn episodes(bench: &Bench, opts: &RobustnessOptions) -> Vec<Episode> {
    let n = opts.values;
    let mut out = Vec::new();
    let base = &bench.sim;
    let ts = bench.params.ts;
    let mut push = |crit, parameter: &str, value, settings: SimSettings, script, args| {
        out.push(Episode {
            crit,
            parameter: parameter.to_string(),
            value,
            nominal: None,
            scale: None,
            seed: 0,
            settings,
            script,
            args,
        });
    };
    let nominal = base.plant.to_array();
    for i in 0..7 {
        let scales = if i < 5 {
            linspace(0.75, 1.25, n)
        } else {
            linspace(0.0, 2.0, n)
        };
        for s in scales {
            let mut t = nominal;
            t[i] = nominal[i] * s;
            let settings = SimSettings {
                plant: pendubot_model::Theta::from_array(t, base.plant.gravity),
                ..base.clone()
            };
            let args = set(&format!("sim.plant.theta{}", i + 1), format!("{:?}", t[i])).to_vec();
            push(
                Crit::Model,
                &format!("theta{}", i + 1),
                s,
                settings,
                Script::default(),
                args,
            );
        }
    }
    for j in 0..2 {
        for c in linspace(0.0, 0.2, n) {
            let mut cf = base.coulomb_friction_nm;
            cf[j] = c;
            let settings = SimSettings {
                coulomb_friction_nm: cf,
                ..base.clone()
            };
            let args = set(
                "sim.coulomb_friction_nm",
                format!("[{:?},{:?}]", cf[0], cf[1]),
            )
            .to_vec();
            push(
                Crit::Model,
                &format!("coulomb{}", j + 1),
                c,
                settings,
                Script::default(),
                args,
            );
        }
    }
    for sigma in linspace(0.0, 0.05, n) {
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
                Script::default(),
                args,
            );
        }
    }
    for sigma in linspace(0.0, 1.1, n) {
        for _ in 0..opts.noise_runs {
            let settings = SimSettings {
                torque_noise_nm: sigma,
                ..base.clone()
            };
            let args = set("sim.torque_noise_nm", format!("{sigma:?}")).to_vec();
            push(
                Crit::TorqueNoise,
                "torque_noise_nm",
                sigma,
                settings,
                Script::default(),
                args,
            );
        }
    }
    for k in linspace(0.1, 2.0, n) {
        let settings = SimSettings {
            motor_response: k,
            ..base.clone()
        };
        let args = set("sim.motor_response", format!("{k:?}")).to_vec();
        push(
            Crit::MotorResponse,
            "motor_response",
            k,
            settings,
            Script::default(),
            args,
        );
    }
    for d in linspace(0.0, 0.040, n) {
        let steps = (d / ts).round() as usize;
        let settings = SimSettings {
            delay_steps: steps,
            ..base.clone()
        };
        let args = set("sim.delay_steps", steps).to_vec();
        push(Crit::Delay, "delay_s", d, settings, Script::default(), args);
    }
    for r in 0..opts.perturbation_runs {
        push(
            Crit::Perturbation,
            "perturbation",
            r as f64,
            base.clone(),
            Script::default(),
            Vec::new(),
        );
    }
    // Seeds from the index; the perturbations drawn from the episode's seed.
    finish_episodes(&mut out, opts.seed, perturbation_pulses);
    out
}

/// The seeds and the reproducing arguments of `eps` (seeded from their index), the
/// perturbation pulses drawn by `pulses` from each perturbation episode's seed.
pub(super) fn finish_episodes(
    eps: &mut [Episode],
    seed: u64,
    pulses: impl Fn(u64) -> Vec<GaussianPulse>,
) {
    for (i, e) in eps.iter_mut().enumerate() {
        e.seed = run_seed(seed, i);
        e.settings.seed = e.seed;
        if e.crit == Crit::Perturbation {
            e.script.gaussian_pulses = pulses(e.seed);
            for g in &e.script.gaussian_pulses {
                e.args.push("--gauss".into());
                e.args.push(format!(
                    "{:?}:{}:{:?}:{:?}",
                    g.t_center_s, g.joint, g.peak_nm, g.sigma_s
                ));
            }
        }
        e.args.extend([
            "--start".into(),
            "rest".into(),
            "--seed".into(),
            e.seed.to_string(),
            "--duration".into(),
            format!("{ROBUSTNESS_DURATION_S:?}"),
        ]);
    }
}

/// Every episode of `eps` from rest for 10 s: whether each ended near A_u, and its final state.
pub(super) fn run_episodes(
    bench: &Bench,
    eps: &[Episode],
    done: &(dyn Fn(usize) + Sync),
) -> Result<(Vec<bool>, Vec<[f64; 4]>), DaqError> {
    let x0 = pendubot_model::Equilibrium::Rest.state();
    let finals = par_map(eps.len(), bench.jobs, done, |i| {
        let e = &eps[i];
        let run = SimRun {
            x0,
            duration_s: ROBUSTNESS_DURATION_S,
            pulses: Vec::new(),
            safety: None,
        };
        bench
            .simulate(e.settings.clone(), &run, &e.script, |_, _| {})
            .map(|s| s.final_state)
    })
    .into_iter()
    .collect::<Result<Vec<[f64; 4]>, _>>()?;
    let ok = finals.iter().map(near_upright).collect();
    Ok((ok, finals))
}

/// The cases of `crit` (runs of one value grouped when `grouped`: a value passes when more
/// than half of its runs succeed) and its score, the fraction of cases passed.
pub(super) fn score(eps: &[Episode], ok: &[bool], crit: Crit, grouped: bool) -> CriterionScore {
    let mut cases: Vec<Case> = Vec::new();
    for (e, &good) in eps.iter().zip(ok).filter(|(e, _)| e.crit == crit) {
        match cases.last_mut() {
            Some(c) if grouped && c.parameter == e.parameter && c.value == e.value => {
                c.runs += 1;
                c.successes += usize::from(good);
            }
            _ => cases.push(Case {
                parameter: e.parameter.clone(),
                value: e.value,
                nominal: e.nominal,
                scale: e.scale,
                success: false,
                successes: usize::from(good),
                runs: 1,
            }),
        }
    }
    for c in &mut cases {
        c.success = 2 * c.successes > c.runs;
    }
    let passed = cases.iter().filter(|c| c.success).count();
    CriterionScore {
        score: passed as f64 / cases.len().max(1) as f64,
        cases,
    }
}

/// The failures among `eps`, with their reproducing commands.
pub(super) fn failures(
    bench: &Bench,
    eps: &[Episode],
    ok: &[bool],
    finals: &[[f64; 4]],
) -> Vec<Failure> {
    eps.iter()
        .zip(ok.iter().zip(finals))
        .filter(|(_, (good, _))| !**good)
        .map(|(e, (_, x))| Failure {
            seed: e.seed,
            command: command(&bench.command_prefix, &e.args),
            final_state: *x,
        })
        .collect()
}

/// `bench robustness`.
pub fn robustness(
    bench: &Bench,
    opts: &RobustnessOptions,
    done: &(dyn Fn(usize) + Sync),
) -> Result<RobustnessReport, DaqError> {
    let eps = episodes(bench, opts);
    let (ok, finals) = run_episodes(bench, &eps, done)?;
    let score = |crit, grouped| score(&eps, &ok, crit, grouped);
    let criteria = Criteria {
        model: score(Crit::Model, false),
        measurement_noise: score(Crit::MeasurementNoise, true),
        torque_noise: score(Crit::TorqueNoise, true),
        motor_response: score(Crit::MotorResponse, false),
        delay: score(Crit::Delay, false),
        perturbation: score(Crit::Perturbation, false),
    };
    let overall = mean_score(&[
        &criteria.model,
        &criteria.measurement_noise,
        &criteria.torque_noise,
        &criteria.motor_response,
        &criteria.delay,
        &criteria.perturbation,
    ]);
    let failures = failures(bench, &eps, &ok, &finals);
    Ok(RobustnessReport {
        criteria,
        overall,
        episodes: eps.len(),
        failures,
    })
}

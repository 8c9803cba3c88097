//! The simulated board: a true pendubot plant (which may differ from the controller's model)
//! integrated between periods, read through quantized encoders and driven through a saturating,
//! quantized DAC, with optional angle noise, a delay of whole periods and torque pulses on
//! either joint. Seeded and deterministic.
//!
//! Timing: each [`Board::read_angles`] after the first advances the true plant by one period
//! with the command that was applied over that period (zero-order hold), then samples it. So a
//! loop that reads, computes and writes once per period sees exactly what a board sampled at
//! the start of each period would give, in virtual or in real time.
//!
//! Defaults ([`SimSettings::default`]) and why:
//!
//! | setting | default | reason |
//! | --- | --- | --- |
//! | `encoder_counts_per_rev` | 4096 | a 1024-line optical encoder read in quadrature |
//! | `angle_noise_rad` | 0 | optical encoders do not add noise beyond quantization |
//! | `torque_limit_nm` | 10 | covers the paper's κ_u near the edge of its basin (about 12 N·m at V_u = 15000) mostly, and the designed throws |
//! | `dac_bits` | 12 | the MultiQ-3's DAC (the coarsest board supported) |
//! | `delay_steps` | 0 | the loop reads, computes and writes inside one period |
//! | `substeps` | 4 | RK4 at T_s/4 conserves energy to 1e-8 over 10 s (a model test) |

use crate::{Angles, Board, BoardError, ErrorKind};
use nalgebra::Vector2;
use pendubot_model::{State, Theta, integrate, saturate};

/// The longest command delay the simulated board supports, in periods.
pub const MAX_DELAY_STEPS: usize = 32;

/// A torque pulse on one joint: `torque_nm` on `joint` (1 or 2) during
/// `[t_start_s, t_start_s + duration_s)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pulse {
    /// Start time, s from the start of the run.
    pub t_start_s: f64,
    /// Joint 1 or 2.
    pub joint: u8,
    /// External torque, N·m.
    pub torque_nm: f64,
    /// Duration, s.
    pub duration_s: f64,
}

/// The simulated board's settings (the `[sim]` table of the configuration).
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings {
    /// The true plant (defaults to the controller's model).
    pub plant: Theta,
    /// Encoder counts per revolution (quadrature), both joints; 0 disables quantization.
    pub encoder_counts_per_rev: u32,
    /// Standard deviation of Gaussian angle noise added before quantization, rad.
    pub angle_noise_rad: f64,
    /// Output saturation, N·m.
    pub torque_limit_nm: f64,
    /// DAC resolution over `±torque_limit_nm`, bits; 0 disables quantization.
    pub dac_bits: u32,
    /// Whole periods between a write and the command taking effect.
    pub delay_steps: usize,
    /// RK4 steps per period for the true plant.
    pub substeps: u32,
    /// Seed of the noise generator.
    pub seed: u64,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            plant: Theta::PAPER,
            encoder_counts_per_rev: 4096,
            angle_noise_rad: 0.0,
            torque_limit_nm: 10.0,
            dac_bits: 12,
            delay_steps: 0,
            substeps: 4,
            seed: 0,
        }
    }
}

/// An error of the simulated board.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    /// A non-finite torque was commanded (zero was applied instead).
    #[error("non-finite torque command {0}")]
    NonFinite(f64),
    /// Settings out of range.
    #[error("simulated board: {0}")]
    Settings(String),
}

impl BoardError for SimError {
    fn kind(&self) -> ErrorKind {
        match self {
            SimError::NonFinite(_) => ErrorKind::OutOfRange,
            SimError::Settings(_) => ErrorKind::Config,
        }
    }
}

/// The simulated board.
#[derive(Debug, Clone)]
pub struct SimBoard {
    settings: SimSettings,
    period_s: f64,
    x: State,
    t: f64,
    started: bool,
    enabled: bool,
    pending: [f64; MAX_DELAY_STEPS + 1],
    head: usize,
    applied: f64,
    pulses: Vec<Pulse>,
    rng: fastrand::Rng,
}

impl SimBoard {
    /// A board whose true plant starts at `x0`, stepped by `period_s` per read.
    pub fn new(
        settings: SimSettings,
        period_s: f64,
        x0: State,
        pulses: Vec<Pulse>,
    ) -> Result<SimBoard, SimError> {
        if settings.delay_steps > MAX_DELAY_STEPS {
            return Err(SimError::Settings(format!(
                "delay_steps = {} exceeds the maximum {MAX_DELAY_STEPS}",
                settings.delay_steps
            )));
        }
        if !(period_s > 0.0 && period_s.is_finite()) {
            return Err(SimError::Settings(format!(
                "period {period_s} s is not positive"
            )));
        }
        if !x0.iter().all(|v| v.is_finite()) {
            return Err(SimError::Settings("initial state is not finite".into()));
        }
        if let Some(p) = pulses.iter().find(|p| p.joint != 1 && p.joint != 2) {
            return Err(SimError::Settings(format!(
                "pulse on joint {} (must be 1 or 2)",
                p.joint
            )));
        }
        let rng = fastrand::Rng::with_seed(settings.seed);
        Ok(SimBoard {
            settings,
            period_s,
            x: x0,
            t: 0.0,
            started: false,
            enabled: true,
            pending: [0.0; MAX_DELAY_STEPS + 1],
            head: 0,
            applied: 0.0,
            pulses,
            rng,
        })
    }

    /// The true plant state (unwrapped angles).
    pub fn true_state(&self) -> State {
        self.x
    }

    /// Simulated time of the last sample, s.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The torque applied to the plant over the current period, N·m.
    pub fn applied_torque(&self) -> f64 {
        self.applied
    }

    /// The settings in force.
    pub fn settings(&self) -> &SimSettings {
        &self.settings
    }

    fn disturbance(&self, t: f64) -> Vector2<f64> {
        let mut d = Vector2::zeros();
        for p in &self.pulses {
            if t >= p.t_start_s && t < p.t_start_s + p.duration_s {
                d[usize::from(p.joint - 1)] += p.torque_nm;
            }
        }
        d
    }

    fn gaussian(&mut self) -> f64 {
        // Box–Muller on two uniform draws in (0, 1].
        let u1 = 1.0 - self.rng.f64();
        let u2 = self.rng.f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn measure(&mut self, angle: f64) -> f64 {
        let noisy = if self.settings.angle_noise_rad > 0.0 {
            angle + self.settings.angle_noise_rad * self.gaussian()
        } else {
            angle
        };
        match self.settings.encoder_counts_per_rev {
            0 => noisy,
            n => {
                let q = std::f64::consts::TAU / f64::from(n);
                (noisy / q).round() * q
            }
        }
    }

    fn quantize_dac(&self, tau: f64) -> f64 {
        let lim = self.settings.torque_limit_nm;
        match self.settings.dac_bits {
            0 => tau,
            b => {
                let levels = (1u64 << b.min(52)) as f64 - 1.0;
                let step = 2.0 * lim / levels;
                ((tau + lim) / step).round() * step - lim
            }
        }
    }
}

impl Board for SimBoard {
    type Error = SimError;

    fn read_angles(&mut self) -> Result<Angles, SimError> {
        if self.started {
            // The disturbance is sampled at the middle of the period.
            let d = self.disturbance(self.t + 0.5 * self.period_s);
            self.x = integrate(
                &self.settings.plant,
                &self.x,
                self.applied,
                d,
                self.period_s,
                self.settings.substeps,
            );
            self.t += self.period_s;
            // The command written `delay_steps` periods ago takes effect now.
            self.head = (self.head + 1) % (self.settings.delay_steps + 1);
            self.applied = if self.enabled {
                self.pending[self.head]
            } else {
                0.0
            };
        }
        self.started = true;
        let (a1, a2) = (self.x[0], self.x[2]);
        Ok(Angles {
            phi1: self.measure(a1),
            phi2: self.measure(a2),
        })
    }

    fn write_torque(&mut self, tau_nm: f64) -> Result<(), SimError> {
        let tau = self.quantize_dac(saturate(tau_nm, self.settings.torque_limit_nm));
        let slot = (self.head + self.settings.delay_steps) % (self.settings.delay_steps + 1);
        self.pending[slot] = tau;
        if self.settings.delay_steps == 0 {
            self.applied = if self.enabled { tau } else { 0.0 };
        }
        if tau_nm.is_finite() {
            Ok(())
        } else {
            Err(SimError::NonFinite(tau_nm))
        }
    }

    fn set_amplifier(&mut self, enabled: bool) -> Result<(), SimError> {
        self.enabled = enabled;
        if !enabled {
            self.applied = 0.0;
            self.pending = [0.0; MAX_DELAY_STEPS + 1];
        }
        Ok(())
    }

    fn torque_limit_nm(&self) -> f64 {
        self.settings.torque_limit_nm
    }
}

/// `pendubot board check` describes the simulated board with the default text.
impl crate::check::Describe for SimBoard {}

#[cfg(test)]
mod tests {
    use super::*;
    use pendubot_model::Equilibrium;

    const TS: f64 = 0.0005;

    fn board(settings: SimSettings, x0: State) -> SimBoard {
        SimBoard::new(settings, TS, x0, Vec::new()).unwrap()
    }

    #[test]
    fn quantizes_angles_to_encoder_counts() {
        let s = SimSettings {
            encoder_counts_per_rev: 1000,
            ..SimSettings::default()
        };
        let mut b = board(s, State::new(0.0031, 0.0, -0.0094, 0.0));
        let a = b.read_angles().unwrap();
        let q = std::f64::consts::TAU / 1000.0;
        assert!((a.phi1 / q - (a.phi1 / q).round()).abs() < 1e-9);
        assert!((a.phi1 - 0.0031).abs() <= q / 2.0);
        assert!((a.phi2 + 0.0094).abs() <= q / 2.0);
        assert!(a.phi1 != 0.0031);
    }

    #[test]
    fn saturates_and_quantizes_the_command() {
        let mut b = board(SimSettings::default(), Equilibrium::Rest.state());
        b.read_angles().unwrap();
        b.write_torque(25.0).unwrap();
        assert_eq!(b.applied_torque(), 10.0);
        b.write_torque(1.2345).unwrap();
        let step = 20.0 / 4095.0;
        assert!((b.applied_torque() - 1.2345).abs() <= step / 2.0 + 1e-12);
        assert!(b.write_torque(f64::NAN).is_err());
        assert!(b.applied_torque().abs() <= step);
    }

    #[test]
    fn holds_the_command_over_a_period_and_integrates_the_true_plant() {
        let settings = SimSettings {
            encoder_counts_per_rev: 0,
            dac_bits: 0,
            ..SimSettings::default()
        };
        let x0 = Equilibrium::Rest.state();
        let mut b = board(settings.clone(), x0);
        b.read_angles().unwrap();
        b.write_torque(2.0).unwrap();
        b.read_angles().unwrap();
        let expected = integrate(&settings.plant, &x0, 2.0, Vector2::zeros(), TS, 4);
        assert!((b.true_state() - expected).norm() < 1e-15);
        assert!((b.time() - TS).abs() < 1e-18);
    }

    #[test]
    fn delays_the_command_by_whole_periods() {
        let s = SimSettings {
            delay_steps: 2,
            dac_bits: 0,
            ..SimSettings::default()
        };
        let mut b = board(s, Equilibrium::Rest.state());
        let mut applied = Vec::new();
        for k in 0..5 {
            b.read_angles().unwrap();
            applied.push(b.applied_torque());
            b.write_torque(f64::from(k + 1)).unwrap();
        }
        // Written 1 at k = 0 takes effect at k = 2.
        assert_eq!(applied, vec![0.0, 0.0, 1.0, 2.0, 3.0]);
    }

    #[test]
    fn pulses_push_the_chosen_joint() {
        let s = SimSettings {
            encoder_counts_per_rev: 0,
            ..SimSettings::default()
        };
        let pulse = Pulse {
            t_start_s: 0.0,
            joint: 2,
            torque_nm: 0.5,
            duration_s: 0.05,
        };
        let mut b = SimBoard::new(s, TS, Equilibrium::Rest.state(), vec![pulse]).unwrap();
        for _ in 0..100 {
            b.read_angles().unwrap();
        }
        let x = b.true_state();
        assert!(x[3].abs() > 0.1, "link 2 did not move: {x}");
        assert!(
            SimBoard::new(
                SimSettings::default(),
                TS,
                State::zeros(),
                vec![Pulse { joint: 3, ..pulse }]
            )
            .is_err()
        );
    }

    #[test]
    fn noise_is_seeded_and_deterministic() {
        let s = SimSettings {
            angle_noise_rad: 0.01,
            encoder_counts_per_rev: 0,
            ..SimSettings::default()
        };
        let read = |seed| {
            let mut b = board(SimSettings { seed, ..s.clone() }, Equilibrium::Rest.state());
            (0..10)
                .map(|_| b.read_angles().unwrap().phi2)
                .collect::<Vec<_>>()
        };
        assert_eq!(read(1), read(1));
        assert_ne!(read(1), read(2));
        let v = read(3);
        let rms = (v.iter().map(|a| a * a).sum::<f64>() / v.len() as f64).sqrt();
        assert!(rms > 0.002 && rms < 0.03, "rms {rms}");
    }

    #[test]
    fn disabling_the_amplifier_removes_the_torque() {
        let mut b = board(SimSettings::default(), Equilibrium::Rest.state());
        b.read_angles().unwrap();
        b.write_torque(3.0).unwrap();
        b.set_amplifier(false).unwrap();
        assert_eq!(b.applied_torque(), 0.0);
        b.write_torque(3.0).unwrap();
        assert_eq!(b.applied_torque(), 0.0);
    }
}

//! The simulated board: a true pendubot plant (which may differ from the controller's model)
//! integrated between periods, read through quantized encoders and driven through a saturating,
//! quantized DAC, with the effects a rig has (Coulomb friction, torque noise, a first-order
//! motor response, a delay on the measured angles, angle noise), torque pulses on either joint,
//! and scripted resets for the knock-down bench. Seeded and deterministic.
//!
//! Timing: each [`Board::read_angles`] after the first advances the true plant by one period
//! with the torque that was applied over that period (zero-order hold), then samples it. So a
//! loop that reads, computes and writes once per period sees exactly what a board sampled at
//! the start of each period would give, in virtual or in real time.
//!
//! The true plant is `N φ̈ + O φ̇ + P + Q φ̇ = [u; 0] + d(t) + d_c(φ̇) + r(x)` (eq. 1 plus the
//! joint torques of the board): `u` is the motor's torque, `d` the pulses and the torque noise,
//! `d_c,i = −c_i tanh(φ̇_i / ε)` the smooth Coulomb friction ([`COULOMB_EPSILON_RAD_S`]) and `r`
//! a scripted [`Reset`]'s torque while one is active. The state-dependent terms are evaluated
//! inside each RK4 substep.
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
//! | `substeps` | 1 | RK4 at T_s conserves energy to 1e-9 over 10 s and stays within 1e-8 of a 32-substep reference over a 1 s swing (model tests), five orders of magnitude below an encoder count; at least 4 are used while Coulomb friction is on (its slope c/ε makes the plant stiff) |
//! | `coulomb_friction_nm` | [0, 0] | off: the paper's model has viscous friction only |
//! | `torque_noise_nm` | 0 | off |
//! | `motor_response` | 1.0 | ideal: the commanded torque is applied within the period |
//! | `motor_inertia` | [0, 0, 0] | the paper's model: the rotor is in θ1 |
//! | `atan_friction_nm` | [0, 0] | off: the benchmark's Coulomb law `cf·atan(100 φ̇)`, either sign |
//! | `velocity_noise_rad_s` | 0 | off: noise on the estimate's velocities ([`Board::velocity_perturbation`]) |
//! | `noise_hold_periods` | 1 | torque and velocity noise redrawn every period |
//!
//! With every one of these effects at its default (and no script), the board behaves exactly
//! (bit for bit) as it did before they existed; the paper's experiments are tested on it.

use crate::sim_pid::PidState;
pub use crate::sim_pid::{PidReset, ResetLaw};
use crate::{Angles, Board, DaqError, ErrorKind};
use nalgebra::Vector2;
use pendubot_model::{
    ATAN_FRICTION_SLOPE, State, Theta, integrate, rk4_step_by, saturate, wrap_angle,
};

/// The longest delay of the measured angles the simulated board supports, in periods
/// (100 ms at 2 kHz).
pub const MAX_DELAY_STEPS: usize = 200;

/// `ε` of the smooth Coulomb friction `c·tanh(φ̇/ε)`, rad/s: at |φ̇| = 3ε = 0.03 rad/s the
/// friction is 99.5 % of `c`. Its slope `c/ε` stays well inside RK4's stability region at
/// `T_s/4` for `c` up to 0.5 N·m (the robustness bench goes to 0.2 N·m).
pub const COULOMB_EPSILON_RAD_S: f64 = 0.01;

/// The fewest RK4 substeps per period while Coulomb friction is on: the friction's slope
/// `c/ε` times the largest entry of `N⁻¹` (about 270 for the paper's plant) is 5400 s⁻¹ at
/// c = 0.2 N·m, so `h λ` stays at 0.7 (RK4 is stable to 2.8) at `T_s/4`.
pub const MIN_SUBSTEPS_WITH_COULOMB: u32 = 4;

/// The largest `motor_response` k accepted. With k > 1 the response overshoots; k = 2 is the
/// edge of stability of `u ← u + k(u_cmd − u)` (a pole at −1) and the robustness bench's top.
pub const MAX_MOTOR_RESPONSE: f64 = 2.0;

/// `ω` of a scripted [`Reset`], rad/s: the reset law gives both joints the critically damped
/// response `ë = −2ω ė − ω² e` about the target (up to Coriolis terms), settling to 2 % in
/// about 5.8/ω = 0.12 s, so a 0.2 s reset ends near its target at nearly zero velocity.
pub const RESET_OMEGA_RAD_S: f64 = 50.0;

/// A square torque pulse on one joint: `torque_nm` on `joint` (1 or 2) during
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

/// A Gaussian-shaped torque pulse on one joint:
/// `peak_nm · exp(−(t − t_center_s)² / (2 sigma_s²))` (the robustness bench's perturbations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussianPulse {
    /// Time of the peak, s from the start of the run.
    pub t_center_s: f64,
    /// Joint 1 or 2.
    pub joint: u8,
    /// Peak torque (signed), N·m.
    pub peak_nm: f64,
    /// Width σ, s (> 0).
    pub sigma_s: f64,
}

impl GaussianPulse {
    /// The torque at time `t`; exactly zero beyond 8 σ from the peak.
    #[inline]
    pub fn torque_at(&self, t: f64) -> f64 {
        let z = (t - self.t_center_s) / self.sigma_s;
        if z.abs() > 8.0 {
            0.0
        } else {
            self.peak_nm * (-0.5 * z * z).exp()
        }
    }
}

/// A scripted reset (a simulator-only feature, used by the knock-down bench): during
/// `[t_start_s, t_start_s + duration_s)` a PD law with gravity compensation on the true plant
/// drives both joints toward `target = [φ1*, φ2*]`, and the motor's torque does not reach the
/// plant (the controller keeps running, its command is ignored).
///
/// The reset torque is `r = N(φ) (ω² e − 2ω φ̇) + P(φ)` with `e = wrap(φ* − φ)` and
/// ω = [`RESET_OMEGA_RAD_S`]: a PD on both joints whose gains are shaped by the true plant's
/// inertia matrix, plus the gravity vector. Joint 2 gets a torque no real board can give.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reset {
    /// Start, s from the start of the run.
    pub t_start_s: f64,
    /// Duration, s (> 0).
    pub duration_s: f64,
    /// Target joint angles `[φ1*, φ2*]`, rad (model convention).
    pub target: [f64; 2],
}

/// The scripted events of a run beyond the square [`Pulse`]s.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Script {
    /// Gaussian torque pulses.
    pub gaussian_pulses: Vec<GaussianPulse>,
    /// Resets (should not overlap; the first active one wins).
    pub resets: Vec<Reset>,
    /// How the resets drive the plant.
    pub reset_law: ResetLaw,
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
    /// Whole periods by which the measured angles lag the plant (at most [`MAX_DELAY_STEPS`]).
    pub delay_steps: usize,
    /// RK4 steps per period for the true plant.
    pub substeps: u32,
    /// Seed of the noise generators.
    pub seed: u64,
    /// `[c1, c2]`: smooth Coulomb friction `c_i tanh(φ̇_i/ε)` on each joint, N·m (≥ 0).
    pub coulomb_friction_nm: [f64; 2],
    /// σ of Gaussian torque noise on joint 1, drawn once per period, N·m (≥ 0).
    pub torque_noise_nm: f64,
    /// `k` of the first-order motor response `u ← u + k(u_cmd − u)` per period, in
    /// `(0, MAX_MOTOR_RESPONSE]`; 1.0 is ideal.
    pub motor_response: f64,
    /// `[ΔM11, ΔM12, ΔM22]`: the motor's share of the true plant's mass matrix, added to
    /// `N(φ)`, kg·m² (`pendubot_model::Physical::motor_inertia_matrix`).
    pub motor_inertia: [f64; 3],
    /// `[cf1, cf2]`: the benchmark's Coulomb friction `cf_i · atan(100 φ̇_i)` on each joint,
    /// N·m, either sign (its model criterion goes to −0.2 N·m).
    pub atan_friction_nm: [f64; 2],
    /// σ of Gaussian noise on both velocities of the controller's estimate, rad/s (handed to
    /// the loop by [`Board::velocity_perturbation`]; the measured angles stay exact).
    pub velocity_noise_rad_s: f64,
    /// Periods over which the torque noise and the velocity noise are held before the next
    /// draw (4 at 2 kHz: the 500 Hz of the benchmark's controllers); at least 1.
    pub noise_hold_periods: u32,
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
            substeps: 1,
            seed: 0,
            coulomb_friction_nm: [0.0, 0.0],
            torque_noise_nm: 0.0,
            motor_response: 1.0,
            motor_inertia: [0.0; 3],
            atan_friction_nm: [0.0; 2],
            velocity_noise_rad_s: 0.0,
            noise_hold_periods: 1,
        }
    }
}

/// A settings error of the simulated board: [`ErrorKind::Config`], the message prefixed with
/// `simulated board: `. (The board's errors are the one [`DaqError`] of every backend.)
pub fn settings_error(message: impl std::fmt::Display) -> DaqError {
    DaqError::new(ErrorKind::Config, format!("simulated board: {message}"))
}

/// The seed offset of the torque-noise generator, so that turning torque noise on leaves the
/// angle-noise sequence of a seed unchanged.
const TORQUE_NOISE_STREAM: u64 = 0x9e37_79b9_7f4a_7c15;
/// The seed offset of the velocity-noise generator (likewise independent of the others).
const VELOCITY_NOISE_STREAM: u64 = 0x6a09_e667_f3bc_c909;

/// The simulated board.
#[derive(Debug, Clone)]
pub struct SimBoard {
    settings: SimSettings,
    period_s: f64,
    x: State,
    t: f64,
    started: bool,
    enabled: bool,
    /// The torque the motor applies over the current period, N·m.
    applied: f64,
    /// The motor's torque at the start of the current period (the state of the response).
    motor_start: f64,
    /// The last `delay_steps + 1` measurements, newest at `head`.
    measured: [Angles; MAX_DELAY_STEPS + 1],
    head: usize,
    pulses: Vec<Pulse>,
    script: Script,
    /// Whether a reset was active over the last simulated period.
    resetting: bool,
    /// The panic hook's pre-armed zero ([`crate::emergency`]).
    emergency: crate::emergency::SimLatch,
    rng: fastrand::Rng,
    torque_rng: fastrand::Rng,
    velocity_rng: fastrand::Rng,
    /// Periods simulated (the noise hold counts them).
    k: u64,
    /// The torque noise held over the current period, N·m.
    torque_noise: f64,
    /// The velocity noise held over the current period, rad/s.
    velocity_noise: [f64; 2],
    /// The state of a [`ResetLaw::Pid`] reset, kept over the episode as the benchmark keeps it.
    pid: PidState,
}

fn check_joint(joint: u8, what: &str) -> Result<(), DaqError> {
    if joint == 1 || joint == 2 {
        Ok(())
    } else {
        Err(settings_error(format!(
            "{what} on joint {joint} (must be 1 or 2)"
        )))
    }
}

impl SimBoard {
    /// A board whose true plant starts at `x0`, stepped by `period_s` per read.
    pub fn new(
        settings: SimSettings,
        period_s: f64,
        x0: State,
        pulses: Vec<Pulse>,
    ) -> Result<SimBoard, DaqError> {
        if settings.delay_steps > MAX_DELAY_STEPS {
            return Err(settings_error(format!(
                "delay_steps = {} exceeds the maximum {MAX_DELAY_STEPS}",
                settings.delay_steps
            )));
        }
        if !(period_s > 0.0 && period_s.is_finite()) {
            return Err(settings_error(format!(
                "period {period_s} s is not positive"
            )));
        }
        if !x0.iter().all(|v| v.is_finite()) {
            return Err(settings_error("initial state is not finite"));
        }
        if let Some(c) = settings
            .coulomb_friction_nm
            .iter()
            .find(|c| !(c.is_finite() && **c >= 0.0))
        {
            return Err(settings_error(format!(
                "coulomb_friction_nm {c} must be finite and >= 0"
            )));
        }
        let sigma = settings.torque_noise_nm;
        if !(sigma.is_finite() && sigma >= 0.0) {
            return Err(settings_error(format!(
                "torque_noise_nm {sigma} must be finite and >= 0"
            )));
        }
        let extras = settings
            .motor_inertia
            .iter()
            .chain(&settings.atan_friction_nm)
            .chain(std::iter::once(&settings.velocity_noise_rad_s));
        if let Some(v) = extras.clone().find(|v| !v.is_finite()) {
            return Err(settings_error(format!(
                "motor_inertia, atan_friction_nm and velocity_noise_rad_s must be finite, got {v}"
            )));
        }
        if !(settings.velocity_noise_rad_s >= 0.0 && settings.noise_hold_periods >= 1) {
            return Err(settings_error(format!(
                "velocity_noise_rad_s {} must be >= 0 and noise_hold_periods {} >= 1",
                settings.velocity_noise_rad_s, settings.noise_hold_periods
            )));
        }
        let k = settings.motor_response;
        if !(k > 0.0 && k <= MAX_MOTOR_RESPONSE) {
            return Err(settings_error(format!(
                "motor_response {k} must be in (0, {MAX_MOTOR_RESPONSE}]"
            )));
        }
        for p in &pulses {
            check_joint(p.joint, "pulse")?;
        }
        let rng = fastrand::Rng::with_seed(settings.seed);
        let torque_rng = fastrand::Rng::with_seed(settings.seed ^ TORQUE_NOISE_STREAM);
        let velocity_rng = fastrand::Rng::with_seed(settings.seed ^ VELOCITY_NOISE_STREAM);
        Ok(SimBoard {
            settings,
            period_s,
            x: x0,
            t: 0.0,
            started: false,
            enabled: false,
            applied: 0.0,
            motor_start: 0.0,
            measured: [Angles::default(); MAX_DELAY_STEPS + 1],
            head: 0,
            pulses,
            script: Script::default(),
            resetting: false,
            emergency: Default::default(),
            rng,
            torque_rng,
            velocity_rng,
            k: 0,
            torque_noise: 0.0,
            velocity_noise: [0.0; 2],
            pid: PidState::default(),
        })
    }

    /// The same board with scripted Gaussian pulses and resets.
    pub fn with_script(mut self, script: Script) -> Result<SimBoard, DaqError> {
        for g in &script.gaussian_pulses {
            check_joint(g.joint, "Gaussian pulse")?;
            let valid = g.sigma_s > 0.0
                && g.sigma_s.is_finite()
                && g.peak_nm.is_finite()
                && g.t_center_s.is_finite();
            if !valid {
                return Err(settings_error(format!(
                    "Gaussian pulse {g:?}: needs a finite time and peak and a width > 0"
                )));
            }
        }
        for r in &script.resets {
            let valid = r.duration_s > 0.0
                && r.duration_s.is_finite()
                && r.t_start_s.is_finite()
                && r.target.iter().all(|a| a.is_finite());
            if !valid {
                return Err(settings_error(format!(
                    "reset {r:?}: needs a finite start and target and a duration > 0"
                )));
            }
        }
        self.script = script;
        Ok(self)
    }

    /// The true plant state (unwrapped angles).
    pub fn true_state(&self) -> State {
        self.x
    }

    /// Simulated time of the last sample, s.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Whether the amplifier is enabled (a fired emergency zero disables it).
    pub fn amplifier_enabled(&self) -> bool {
        self.enabled
    }

    /// Applies a fired emergency zero: zero torque, amplifier off.
    #[inline]
    fn take_emergency(&mut self) {
        if self.emergency.fired() {
            self.emergency.reset();
            self.enabled = false;
            self.applied = 0.0;
            self.motor_start = 0.0;
        }
    }

    /// The torque the motor applies over the current period, N·m (zero while disabled; during
    /// a reset it does not reach the plant).
    pub fn applied_torque(&self) -> f64 {
        self.applied
    }

    /// Whether a scripted reset drove the plant over the last simulated period.
    pub fn resetting(&self) -> bool {
        self.resetting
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
        for g in &self.script.gaussian_pulses {
            d[usize::from(g.joint - 1)] += g.torque_at(t);
        }
        d
    }

    fn reset_at(&self, t: f64) -> Option<[f64; 2]> {
        self.script
            .resets
            .iter()
            .find(|r| t >= r.t_start_s && t < r.t_start_s + r.duration_s)
            .map(|r| r.target)
    }

    fn gaussian(rng: &mut fastrand::Rng) -> f64 {
        // Box–Muller on two uniform draws in (0, 1].
        let u1 = 1.0 - rng.f64();
        let u2 = rng.f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn measure(&mut self, angle: f64) -> f64 {
        let noisy = if self.settings.angle_noise_rad > 0.0 {
            angle + self.settings.angle_noise_rad * Self::gaussian(&mut self.rng)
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

    /// Advances the true plant by one period with the motor torque `u` and the external torque
    /// `d` held, and the state-dependent joint torques (Coulomb friction, a reset toward
    /// `reset`) evaluated in every substep.
    fn advance(&mut self, u: f64, d: Vector2<f64>, reset: Option<[f64; 2]>) {
        let th = self.settings.plant;
        let [c1, c2] = self.settings.coulomb_friction_nm;
        let [a1, a2] = self.settings.atan_friction_nm;
        let dm = self.settings.motor_inertia;
        let coulomb = c1 != 0.0 || c2 != 0.0 || a1 != 0.0 || a2 != 0.0;
        let inertia = dm.iter().any(|v| *v != 0.0);
        let n = if coulomb {
            self.settings.substeps.max(MIN_SUBSTEPS_WITH_COULOMB)
        } else {
            self.settings.substeps
        };
        // A PID reset's torque is sampled at the protocol's rate and held: an external torque.
        let (d, pd_reset) = match (reset, self.script.reset_law) {
            (Some(_), ResetLaw::Pid(_)) => (d + self.pid.held, None),
            (r, _) => (d, r),
        };
        if pd_reset.is_none() && !coulomb && !inertia {
            self.x = integrate(&th, &self.x, u, d, self.period_s, n);
            return;
        }
        let eps = COULOMB_EPSILON_RAD_S;
        let w = RESET_OMEGA_RAD_S;
        let rhs = |x: &State| {
            let mut tau = d;
            tau[0] -= c1 * smooth_sign(x[1] / eps) + atan_friction(a1, x[1]);
            tau[1] -= c2 * smooth_sign(x[3] / eps) + atan_friction(a2, x[3]);
            if let Some([t1, t2]) = pd_reset {
                let e = Vector2::new(wrap_angle(t1 - x[0]), wrap_angle(t2 - x[2]));
                let v = Vector2::new(x[1], x[3]);
                tau += th.n(x[2]) * (e * (w * w) - v * (2.0 * w)) + th.p(x[0], x[2]);
            }
            if inertia {
                with_motor_inertia(&th, dm, x, u, tau)
            } else {
                th.f_disturbed(x, u, tau)
            }
        };
        let h = self.period_s / f64::from(n.max(1));
        let mut x = self.x;
        for _ in 0..n.max(1) {
            x = rk4_step_by(&x, h, rhs);
        }
        self.x = x;
    }
}

/// `tanh(z)`, without evaluating it where it is ±1 in f64 (|z| ≥ 20: tanh(20) = 1 − 8.5·10⁻¹⁸
/// rounds to 1): the same value, and most of a run's friction evaluations are there.
#[inline]
fn smooth_sign(z: f64) -> f64 {
    if z.abs() >= 20.0 {
        z.signum()
    } else {
        z.tanh()
    }
}

/// The benchmark's Coulomb law `cf·atan(100 φ̇)` (`sim.atan_friction_nm`), not evaluated where
/// `cf` is zero (the default).
#[inline]
fn atan_friction(cf: f64, v: f64) -> f64 {
    if cf == 0.0 {
        0.0
    } else {
        cf * (ATAN_FRICTION_SLOPE * v).atan()
    }
}

/// `f(x, u)` of eq. (1) with the motor's `[ΔM11, ΔM12, ΔM22]` added to `N(φ)` and the joint
/// torques `tau` (the benchmark's mass matrix, `pendubot_model::Physical`).
fn with_motor_inertia(th: &Theta, dm: [f64; 3], x: &State, u: f64, tau: Vector2<f64>) -> State {
    let v = Vector2::new(x[1], x[3]);
    let mut m = th.n(x[2]);
    m[(0, 0)] += dm[0];
    m[(0, 1)] += dm[1];
    m[(1, 0)] += dm[1];
    m[(1, 1)] += dm[2];
    let r = Vector2::new(u, 0.0) + tau
        - th.o(x[2], x[1], x[3]) * v
        - th.p(x[0], x[2])
        - th.q(x[1], x[3]);
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    let a = Vector2::new(
        (m[(1, 1)] * r[0] - m[(0, 1)] * r[1]) / det,
        (m[(0, 0)] * r[1] - m[(1, 0)] * r[0]) / det,
    );
    State::new(x[1], a[0], x[3], a[1])
}

impl Board for SimBoard {
    type Error = DaqError;

    fn read_angles(&mut self) -> Result<Angles, DaqError> {
        self.take_emergency();
        if self.started {
            // The disturbance and the reset window are sampled at the middle of the period.
            let tm = self.t + 0.5 * self.period_s;
            let mut d = self.disturbance(tm);
            let hold = u64::from(self.settings.noise_hold_periods.max(1));
            let redraw = self.k.is_multiple_of(hold);
            if self.settings.torque_noise_nm > 0.0 {
                if redraw {
                    self.torque_noise =
                        self.settings.torque_noise_nm * Self::gaussian(&mut self.torque_rng);
                }
                d[0] += self.torque_noise;
            }
            let reset = if self.script.resets.is_empty() {
                None
            } else {
                self.reset_at(tm)
            };
            if let (Some(target), ResetLaw::Pid(pid)) = (reset, self.script.reset_law) {
                // Sampled on the protocol's grid from t = 0 (every 2 ms), held in between.
                let every = (pid.sample_s / self.period_s).round().max(1.0) as u64;
                if !self.resetting || self.k.is_multiple_of(every) {
                    self.pid.sample(&pid, &self.settings.plant, &self.x, target);
                }
            }
            self.resetting = reset.is_some();
            let u = if self.resetting { 0.0 } else { self.applied };
            self.advance(u, d, reset);
            self.t += self.period_s;
            self.k += 1;
            self.motor_start = self.applied;
        }
        let hold = u64::from(self.settings.noise_hold_periods.max(1));
        let sigma = self.settings.velocity_noise_rad_s;
        // Read r (from 0) follows r simulated periods: a draw at every hold-th read.
        if sigma > 0.0 && self.k.is_multiple_of(hold) {
            self.velocity_noise = [
                sigma * Self::gaussian(&mut self.velocity_rng),
                sigma * Self::gaussian(&mut self.velocity_rng),
            ];
        }
        let sample = Angles {
            phi1: self.measure(self.x[0]),
            phi2: self.measure(self.x[2]),
        };
        let n = self.settings.delay_steps;
        if n == 0 {
            self.started = true;
            return Ok(sample);
        }
        if !self.started {
            // Before the first sample the sensor holds it: the first n reads repeat it.
            self.measured = [sample; MAX_DELAY_STEPS + 1];
            self.started = true;
        }
        self.head = (self.head + 1) % (n + 1);
        self.measured[self.head] = sample;
        // The oldest entry was sampled n periods ago.
        Ok(self.measured[(self.head + 1) % (n + 1)])
    }

    fn write_torque(&mut self, tau_nm: f64) -> Result<(), DaqError> {
        self.take_emergency();
        let lim = self.settings.torque_limit_nm;
        let cmd = self.quantize_dac(saturate(tau_nm, lim));
        let k = self.settings.motor_response;
        let u = if k == 1.0 {
            cmd
        } else {
            saturate(self.motor_start + k * (cmd - self.motor_start), lim)
        };
        self.applied = if self.enabled { u } else { 0.0 };
        if tau_nm.is_finite() {
            Ok(())
        } else {
            Err(DaqError::new(
                ErrorKind::OutOfRange,
                format!("non-finite torque command {tau_nm}"),
            ))
        }
    }

    fn set_amplifier(&mut self, enabled: bool) -> Result<(), DaqError> {
        self.take_emergency();
        self.enabled = enabled;
        if !enabled {
            self.applied = 0.0;
            self.motor_start = 0.0;
        }
        Ok(())
    }

    fn torque_limit_nm(&self) -> f64 {
        self.settings.torque_limit_nm
    }

    /// Sets a flag that the board reads at its next call, before anything else: the motor
    /// applies zero from then on and the amplifier is disabled (as a rig's 0 V write and enable
    /// line would have done at once).
    fn emergency_zero(&mut self) -> Option<crate::EmergencyZero> {
        let flag = self.emergency.arm();
        Some(crate::EmergencyZero::new(move || {
            flag.store(true, std::sync::atomic::Ordering::Relaxed)
        }))
    }

    /// The velocity noise of the last read (`velocity_noise_rad_s`, held `noise_hold_periods`),
    /// `None` while it is off.
    fn velocity_perturbation(&self) -> Option<[f64; 2]> {
        (self.settings.velocity_noise_rad_s > 0.0).then_some(self.velocity_noise)
    }
}

/// `pendubot board check` describes the simulated board with the default text.
impl crate::Describe for SimBoard {}

/// The simulated board has no encoder counters: nothing to calibrate.
impl crate::calibration::RawEncoders for SimBoard {
    fn read_raw_counts(&mut self) -> Result<[i64; 2], DaqError> {
        Err(settings_error(
            "it has no encoder counters and needs no calibration",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_sign_is_tanh_exactly() {
        for k in -400..=400 {
            let z = f64::from(k) * 0.1 + 1e-3;
            assert_eq!(smooth_sign(z), z.tanh(), "z = {z}");
        }
        assert_eq!(smooth_sign(19.99), 19.99f64.tanh());
        assert_eq!(smooth_sign(1e300), 1.0);
        assert_eq!(smooth_sign(-20.0), -1.0);
    }
    use pendubot_model::{Equilibrium, delta};

    const TS: f64 = 0.0005;

    /// A board, activated (amplifier on), as the runtime leaves it after the first read.
    fn board(settings: SimSettings, x0: State) -> SimBoard {
        let mut b = SimBoard::new(settings, TS, x0, Vec::new()).unwrap();
        b.activate().unwrap();
        b
    }

    #[test]
    fn a_board_opens_with_the_amplifier_off_and_applies_no_torque_until_activated() {
        let mut b = SimBoard::new(
            SimSettings::default(),
            TS,
            Equilibrium::Rest.state(),
            Vec::new(),
        )
        .unwrap();
        assert!(!b.amplifier_enabled());
        b.read_angles().unwrap();
        b.write_torque(5.0).unwrap();
        b.read_angles().unwrap();
        let x = b.true_state();
        assert!(
            x[1].abs() < 1e-9 && x[3].abs() < 1e-9,
            "torque through a disabled amplifier: {x:?}"
        );
        b.activate().unwrap();
        assert!(b.amplifier_enabled());
        b.write_torque(5.0).unwrap();
        b.read_angles().unwrap();
        assert!(b.true_state()[1] > 1e-4, "no torque after activate");
        b.deactivate().unwrap();
        assert!(!b.amplifier_enabled());
    }

    #[test]
    fn a_fired_emergency_zero_stops_the_motor_at_the_next_call_and_a_clone_is_not_armed() {
        let mut b = board(SimSettings::default(), Equilibrium::Rest.state());
        let ez = b.emergency_zero().unwrap();
        let mut copy = b.clone();
        b.read_angles().unwrap();
        b.write_torque(2.0).unwrap();
        copy.read_angles().unwrap();
        copy.write_torque(2.0).unwrap();
        assert_eq!(b.applied_torque(), 2.0);
        ez.fire();
        // The next step of the plant runs with zero torque, and the amplifier is off.
        b.read_angles().unwrap();
        assert_eq!(b.applied_torque(), 0.0);
        assert!(!b.amplifier_enabled());
        b.write_torque(2.0).unwrap();
        assert_eq!(
            b.applied_torque(),
            0.0,
            "disabled: commands do not reach the plant"
        );
        // The clone made before firing is another board: untouched.
        copy.read_angles().unwrap();
        assert_eq!(copy.applied_torque(), 2.0);
        assert!(copy.amplifier_enabled());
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
        let expected = integrate(
            &settings.plant,
            &x0,
            2.0,
            Vector2::zeros(),
            TS,
            settings.substeps,
        );
        assert!((b.true_state() - expected).norm() < 1e-15);
        assert!((b.time() - TS).abs() < 1e-18);
    }

    #[test]
    fn delays_the_measured_angles_by_whole_periods() {
        let exact = SimSettings {
            encoder_counts_per_rev: 0,
            ..SimSettings::default()
        };
        let x0 = State::new(2.0, 1.0, 0.5, -2.0);
        let reads = |delay_steps| {
            let mut b = board(
                SimSettings {
                    delay_steps,
                    ..exact.clone()
                },
                x0,
            );
            (0..200)
                .map(|k| {
                    let a = b.read_angles().unwrap();
                    b.write_torque(if k % 7 < 3 { 1.0 } else { -0.5 }).unwrap();
                    (a, b.true_state())
                })
                .collect::<Vec<_>>()
        };
        let now = reads(0);
        for n in [1, 5, 80] {
            let late = reads(n);
            for k in 0..200 {
                // The plant is the same (the command is not delayed) ...
                assert_eq!(late[k].1, now[k].1);
                // ... and the angles read at k were sampled at k − n (the first held before).
                assert_eq!(late[k].0, now[k.saturating_sub(n)].0, "n = {n}, k = {k}");
            }
        }
        let too_long = SimSettings {
            delay_steps: MAX_DELAY_STEPS + 1,
            ..SimSettings::default()
        };
        assert!(SimBoard::new(too_long, TS, x0, Vec::new()).is_err());
    }

    /// Kinetic energy lost over a run against `∫ (c1 φ̇1 tanh(φ̇1/ε) + c2 φ̇2 tanh(φ̇2/ε)) dt`,
    /// on a plant without gravity and viscous friction (so friction is the only loss).
    #[test]
    fn coulomb_friction_opposes_motion_and_dissipates_what_it_should() {
        let plant = Theta {
            theta6: 0.0,
            theta7: 0.0,
            gravity: 0.0,
            ..Theta::PAPER
        };
        let s = SimSettings {
            plant,
            encoder_counts_per_rev: 0,
            coulomb_friction_nm: [0.05, 0.02],
            ..SimSettings::default()
        };
        let x0 = State::new(0.0, 3.0, 0.4, -2.0);
        let mut b = board(s.clone(), x0);
        b.read_angles().unwrap();
        let mut predicted = 0.0;
        for _ in 0..400 {
            let x = b.true_state();
            let loss = |c: f64, v: f64| c * v * (v / COULOMB_EPSILON_RAD_S).tanh();
            let before = loss(0.05, x[1]) + loss(0.02, x[3]);
            b.read_angles().unwrap();
            let x = b.true_state();
            let after = loss(0.05, x[1]) + loss(0.02, x[3]);
            predicted += 0.5 * (before + after) * TS;
        }
        let lost = plant.kinetic(&x0) - plant.kinetic(&b.true_state());
        assert!(
            predicted > 0.01,
            "the joints stopped too early: {predicted}"
        );
        assert!(
            (lost - predicted).abs() < 1e-3 * predicted,
            "lost {lost} J, predicted {predicted} J"
        );
        // Without the friction the same plant keeps its energy.
        let mut free = board(
            SimSettings {
                coulomb_friction_nm: [0.0, 0.0],
                ..s
            },
            x0,
        );
        for _ in 0..401 {
            free.read_angles().unwrap();
        }
        let drift = plant.kinetic(&free.true_state()) - plant.kinetic(&x0);
        assert!(drift.abs() < 1e-9, "drift {drift}");
    }

    #[test]
    fn coulomb_friction_holds_a_joint_that_gravity_cannot_move() {
        // Link 2 hanging 0.01 rad off its rest under link 1: gravity gives θ5 γ sin(0.01) ≈
        // 0.006 N·m < c2 = 0.02 N·m, so it stays but for the smooth friction's creep (about
        // ε·atanh(0.3) = 3 mrad/s); with viscous friction alone it swings through the rest.
        let excursion = |c2: f64| {
            let s = SimSettings {
                encoder_counts_per_rev: 0,
                coulomb_friction_nm: [0.0, c2],
                ..SimSettings::default()
            };
            let a = 0.01;
            let mut b = board(s, State::new(std::f64::consts::PI, 0.0, a, 0.0));
            (0..2001)
                .map(|_| {
                    b.read_angles().unwrap();
                    (b.true_state()[2] - a).abs()
                })
                .fold(0.0, f64::max)
        };
        let held = excursion(0.02);
        let free = excursion(0.0);
        assert!(held < 0.004, "joint 2 moved {held} rad");
        assert!(
            free > 0.015,
            "joint 2 moved only {free} rad without Coulomb friction"
        );
    }

    #[test]
    fn torque_noise_is_seeded_on_joint_1_and_has_its_sigma() {
        let s = SimSettings {
            encoder_counts_per_rev: 0,
            torque_noise_nm: 0.5,
            ..SimSettings::default()
        };
        let run = |s: SimSettings| {
            let mut b = board(s, Equilibrium::Rest.state());
            (0..400)
                .map(|_| {
                    b.read_angles().unwrap();
                    b.true_state()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(s.clone()), run(s.clone()));
        assert_ne!(
            run(s.clone()),
            run(SimSettings {
                seed: 9,
                ..s.clone()
            })
        );
        let quiet = run(SimSettings {
            torque_noise_nm: 0.0,
            ..s.clone()
        });
        let still = |x: &State| (x - Equilibrium::Rest.state()).norm() < 1e-9;
        assert!(quiet.iter().all(still));
        assert!(!run(s.clone()).iter().all(still));
        // The momentum injected per period is σ·T_s·N(0, 1): over one period from rest the
        // velocity change is N⁻¹ [τ; 0] T_s, so τ = (N Δφ̇)_1 / T_s recovers the draws.
        let th = s.plant;
        let draws: Vec<f64> = (0..2000u64)
            .map(|seed| {
                let mut b = board(SimSettings { seed, ..s.clone() }, Equilibrium::Rest.state());
                b.read_angles().unwrap();
                b.read_angles().unwrap();
                let x = b.true_state();
                let n = th.n(x[2]);
                (n * Vector2::new(x[1], x[3]))[0] / TS
            })
            .collect();
        let mean = draws.iter().sum::<f64>() / draws.len() as f64;
        let sd =
            (draws.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / draws.len() as f64).sqrt();
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((sd - 0.5).abs() < 0.04, "sd {sd}");
    }

    #[test]
    fn motor_response_is_first_order_per_period() {
        let applied = |k: f64| {
            let s = SimSettings {
                dac_bits: 0,
                motor_response: k,
                ..SimSettings::default()
            };
            let mut b = board(s, Equilibrium::Rest.state());
            (0..4)
                .map(|_| {
                    b.read_angles().unwrap();
                    // Two writes in one period: the response is per period, not per write.
                    b.write_torque(7.0).unwrap();
                    b.write_torque(2.0).unwrap();
                    b.applied_torque()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(applied(1.0), vec![2.0, 2.0, 2.0, 2.0]);
        assert_eq!(applied(0.5), vec![1.0, 1.5, 1.75, 1.875]);
        // k = 2 overshoots to 2·u_cmd and back: the edge of stability.
        assert_eq!(applied(2.0), vec![4.0, 0.0, 4.0, 0.0]);
        for bad in [0.0, -1.0, 2.5, f64::NAN] {
            let s = SimSettings {
                motor_response: bad,
                ..SimSettings::default()
            };
            assert!(SimBoard::new(s, TS, State::zeros(), Vec::new()).is_err());
        }
    }

    #[test]
    fn a_reset_drives_both_joints_to_its_target_and_ignores_the_command() {
        let s = SimSettings {
            encoder_counts_per_rev: 0,
            ..SimSettings::default()
        };
        let reset = Reset {
            t_start_s: 0.0,
            duration_s: 0.2,
            target: [2.5, -3.0],
        };
        let run = |u: f64| {
            let mut b = board(s.clone(), State::new(0.3, 2.0, 1.0, -4.0))
                .with_script(Script {
                    resets: vec![reset],
                    ..Script::default()
                })
                .unwrap();
            let mut flags = Vec::new();
            for _ in 0..=400 {
                b.read_angles().unwrap();
                b.write_torque(u).unwrap();
                flags.push(b.resetting());
            }
            (b.true_state(), flags)
        };
        let (x, flags) = run(0.0);
        let e = delta(&x, &State::new(2.5, 0.0, -3.0, 0.0));
        assert!(
            e[0].abs() < 0.01 && e[2].abs() < 0.01 && e[1].abs() < 0.3 && e[3].abs() < 0.3,
            "ended {e} away from the target"
        );
        assert_eq!(flags.iter().filter(|f| **f).count(), 400);
        assert!(!flags[0] && flags[1] && flags[400]);
        // The command is not applied during the reset.
        assert_eq!(run(5.0).0, x);
        // ... and it is again afterwards.
        let after = |u: f64| {
            let mut b = board(s.clone(), State::zeros())
                .with_script(Script {
                    resets: vec![reset],
                    ..Script::default()
                })
                .unwrap();
            let mut at_end = State::zeros();
            for k in 0..=600 {
                b.read_angles().unwrap();
                b.write_torque(u).unwrap();
                if k == 400 {
                    at_end = b.true_state();
                }
            }
            (at_end, b.true_state(), b.resetting())
        };
        let (pushed, kicked) = (after(3.0), after(0.0));
        assert_eq!(pushed.0, kicked.0);
        assert!(!pushed.2 && (pushed.1 - kicked.1).norm() > 0.01);
        let bad = Reset {
            duration_s: 0.0,
            ..reset
        };
        assert!(
            SimBoard::new(SimSettings::default(), TS, State::zeros(), Vec::new())
                .unwrap()
                .with_script(Script {
                    resets: vec![bad],
                    ..Script::default()
                })
                .is_err()
        );
    }

    #[test]
    fn gaussian_pulses_have_their_shape_and_push_their_joint() {
        let g = GaussianPulse {
            t_center_s: 0.5,
            joint: 1,
            peak_nm: -2.0,
            sigma_s: 0.05,
        };
        assert_eq!(g.torque_at(0.5), -2.0);
        assert!((g.torque_at(0.55) + 2.0 * (-0.5f64).exp()).abs() < 1e-12);
        assert_eq!(g.torque_at(0.5 + 9.0 * 0.05), 0.0);
        // Its impulse is peak·σ·√(2π).
        let impulse: f64 = (0..2000).map(|k| g.torque_at(f64::from(k) * TS) * TS).sum();
        let expected = -2.0 * 0.05 * std::f64::consts::TAU.sqrt();
        assert!((impulse - expected).abs() < 1e-6, "{impulse} vs {expected}");
        let s = SimSettings {
            encoder_counts_per_rev: 0,
            ..SimSettings::default()
        };
        let run = |g: GaussianPulse| {
            let mut b = SimBoard::new(s.clone(), TS, Equilibrium::Rest.state(), Vec::new())
                .unwrap()
                .with_script(Script {
                    gaussian_pulses: vec![g],
                    ..Script::default()
                })
                .unwrap();
            for _ in 0..1000 {
                b.read_angles().unwrap();
            }
            b.true_state()
        };
        let pushed = run(g);
        assert!(pushed[1] > 0.1 || pushed[1] < -0.1, "{pushed}");
        let on2 = run(GaussianPulse { joint: 2, ..g });
        assert!(on2[3].abs() > on2[1].abs());
        let bad = SimBoard::new(s, TS, State::zeros(), Vec::new())
            .unwrap()
            .with_script(Script {
                gaussian_pulses: vec![GaussianPulse { joint: 3, ..g }],
                ..Script::default()
            });
        assert!(bad.is_err());
    }

    #[test]
    fn with_every_effect_off_the_board_is_the_plain_rk4_plant() {
        // Bit for bit: the new effects at their defaults add nothing to the integration.
        let s = SimSettings {
            encoder_counts_per_rev: 0,
            dac_bits: 0,
            ..SimSettings::default()
        };
        let mut b = board(s.clone(), State::new(1.0, 2.0, -1.0, 0.5))
            .with_script(Script::default())
            .unwrap();
        let mut x = b.true_state();
        b.read_angles().unwrap();
        for k in 0..100 {
            let u = (f64::from(k) * 0.1).sin() * 3.0;
            b.write_torque(u).unwrap();
            b.read_angles().unwrap();
            x = integrate(&s.plant, &x, u, Vector2::zeros(), TS, s.substeps);
            assert_eq!(b.true_state(), x);
        }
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

    #[test]
    fn velocity_noise_is_held_for_its_periods_and_reaches_nothing_but_the_loop() {
        let s = SimSettings {
            velocity_noise_rad_s: 0.3,
            noise_hold_periods: 4,
            ..SimSettings::default()
        };
        let mut b = board(s.clone(), Equilibrium::Rest.state());
        let mut seen = Vec::new();
        for _ in 0..4000 {
            b.read_angles().unwrap();
            seen.push(b.velocity_perturbation().unwrap());
        }
        // Held over each block of 4 reads, a new draw at each block.
        for block in seen.chunks(4) {
            assert!(block.iter().all(|v| v == &block[0]), "{block:?}");
        }
        assert!(
            seen.chunks(4)
                .zip(seen.chunks(4).skip(1))
                .all(|(a, b)| a[0] != b[0])
        );
        let draws: Vec<f64> = seen.iter().step_by(4).flat_map(|v| *v).collect();
        let sd = (draws.iter().map(|d| d * d).sum::<f64>() / draws.len() as f64).sqrt();
        assert!((sd - 0.3).abs() < 0.03, "sd {sd}");
        // The plant does not feel it (bit for bit the quiet board's), and without it the board
        // has none to give.
        let mut quiet = board(SimSettings::default(), Equilibrium::Rest.state());
        for _ in 0..4000 {
            quiet.read_angles().unwrap();
        }
        assert_eq!(b.true_state(), quiet.true_state());
        assert_eq!(quiet.velocity_perturbation(), None);
    }

    #[test]
    fn negative_friction_runs_and_feeds_energy_in() {
        // The benchmark's model criterion: viscous and atan Coulomb friction down to −0.1, −0.2.
        let x0 = State::new(std::f64::consts::PI, 0.5, 0.0, 0.0);
        let energy = |s: SimSettings| {
            let mut b = board(s, x0);
            for _ in 0..2000 {
                b.read_angles().unwrap();
            }
            let x = b.true_state();
            assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
            Theta::PAPER.w_r(&x)
        };
        let base = SimSettings {
            encoder_counts_per_rev: 0,
            ..SimSettings::default()
        };
        let lossless = energy(SimSettings {
            plant: Theta {
                theta6: 0.0,
                theta7: 0.0,
                ..Theta::PAPER
            },
            ..base.clone()
        });
        let pumped = energy(SimSettings {
            plant: Theta {
                theta6: -0.01,
                theta7: 0.0,
                ..Theta::PAPER
            },
            ..base.clone()
        });
        let atan = energy(SimSettings {
            plant: Theta {
                theta6: 0.0,
                theta7: 0.0,
                ..Theta::PAPER
            },
            atan_friction_nm: [-0.005, 0.0],
            ..base.clone()
        });
        assert!(
            pumped > lossless + 1e-4 && atan > lossless + 1e-4,
            "{lossless} {pumped} {atan}"
        );
        let damped = energy(SimSettings {
            plant: Theta {
                theta6: 0.0,
                theta7: 0.0,
                ..Theta::PAPER
            },
            atan_friction_nm: [0.005, 0.0],
            ..base
        });
        assert!(damped < lossless - 1e-4);
    }

    #[test]
    fn motor_inertia_slows_the_shoulder_as_the_benchmarks_mass_matrix_says() {
        let th = Theta::PAPER;
        let dm = [0.01, -0.002, 0.003];
        let x = State::new(0.3, 0.0, 0.2, 0.0);
        let f = with_motor_inertia(&th, dm, &x, 1.0, Vector2::zeros());
        let mut m = th.n(x[2]);
        m[(0, 0)] += dm[0];
        m[(0, 1)] += dm[1];
        m[(1, 0)] += dm[1];
        m[(1, 1)] += dm[2];
        let r = Vector2::new(1.0, 0.0) - th.p(x[0], x[2]);
        let a = m.try_inverse().unwrap() * r;
        assert!((f[1] - a[0]).abs() < 1e-9 && (f[3] - a[1]).abs() < 1e-9);
        // Zero extra inertia is the plain model.
        let plain = with_motor_inertia(&th, [0.0; 3], &x, 1.0, Vector2::zeros());
        assert!((plain - th.f(&x, 1.0)).norm() < 1e-9);
    }
}

//! The raw TOML shapes, as serde reads them (unknown keys are errors). Validation into the real
//! types happens once, in `lib.rs`.

use serde::Deserialize;

/// `config/pendubot.toml`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMain {
    pub files: RawFiles,
    pub plant: RawPlant,
    pub board: RawBoard,
    #[serde(default)]
    pub sim: RawSim,
    #[serde(default)]
    pub rt: RawRt,
    #[serde(default)]
    pub log: RawLog,
    #[serde(default)]
    pub live: RawLive,
    /// `[safety]`: the daemon's per-period safety monitor (optional).
    #[serde(default)]
    pub safety: Option<pendubot_control::safety::SafetyConfig>,
    /// `[excite]`: the identification excitation (`--mode excite`).
    #[serde(default)]
    pub excite: RawExcite,
    /// `[throw]`: how the throws are tracked and designed.
    #[serde(default)]
    pub throw: RawThrow,
    /// `[planner]`: the online planner and the planned throw (issue 14).
    #[serde(default)]
    pub planner: RawPlanner,
    /// `[daemon]`: the daemon's start state and control socket (issue 21).
    #[serde(default)]
    pub daemon: RawDaemon,
}

/// `[daemon]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawDaemon {
    /// `"disarmed"` (default) or `"armed"`.
    pub start: Option<String>,
    /// The control socket's path; `""`: none.
    pub socket: Option<String>,
}

/// `[planner]`; every key optional (defaults in `pendubot_control::plan`).
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawPlanner {
    pub enabled: Option<bool>,
    /// `"effort"` (default) or `"time"`.
    pub objective: Option<String>,
    pub dt_s: Option<f64>,
    pub horizon_s: Option<f64>,
    pub max_horizon_s: Option<f64>,
    pub min_horizon_s: Option<f64>,
    pub iterations: Option<u32>,
    pub r: Option<f64>,
    pub w_height: Option<f64>,
    pub w_terminal: Option<f64>,
    pub every_periods: Option<u32>,
    pub latency_periods: Option<u32>,
    pub land_fraction: Option<f64>,
    pub max_age_s: Option<f64>,
    pub funnel_angle_rad: Option<f64>,
    pub funnel_rate_rad_s: Option<f64>,
    pub tau_plan_s: Option<f64>,
    pub max_misses: Option<u32>,
    pub backoff_s: Option<f64>,
    pub wait_s: Option<f64>,
}

/// `[throw]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawThrow {
    /// `"tvlqr"` (default) or `"open-loop"`.
    pub tracking: Option<String>,
    /// Relative half-width of the design's uncertainty box on each θi (default 0.2).
    pub design_box: Option<f64>,
    /// Random plants drawn in the box besides the one-at-a-time corners (default 24).
    pub design_random_plants: Option<u32>,
    /// Unmodelled Coulomb friction of the design's perturbed plants, N·m per joint.
    pub design_coulomb_nm: Option<[f64; 2]>,
    /// Members per throw family the design may record (default 3).
    pub design_family_max: Option<u32>,
    /// Misses in a row of a member that has landed before the family moves on (default 1).
    pub family_retries: Option<u32>,
}

/// `[files]`: the other files of the configuration, relative to the main file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFiles {
    pub gains: String,
    pub sets: String,
    pub schedule_r_to_u: String,
    pub schedule_ur_to_r: String,
    pub schedule_ru_to_r: String,
}

/// `[plant]`: θ1..θ7 and γ, or γ and a physical description (`[plant.physical]`).
#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct RawPlant {
    pub theta1: Option<f64>,
    pub theta2: Option<f64>,
    pub theta3: Option<f64>,
    pub theta4: Option<f64>,
    pub theta5: Option<f64>,
    pub theta6: Option<f64>,
    pub theta7: Option<f64>,
    #[serde(default = "gravity")]
    pub gravity: f64,
    pub physical: Option<RawPhysical>,
}

fn gravity() -> f64 {
    9.81
}

/// `[plant.physical]`: every key required (see `pendubot_model::Physical`).
#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct RawPhysical {
    pub mass_kg: [f64; 2],
    pub length_m: [f64; 2],
    pub com_m: [f64; 2],
    pub inertia_kgm2: [f64; 2],
    pub motor_inertia_kgm2: f64,
    pub gear_ratio: f64,
    pub viscous_friction_nms: [f64; 2],
    pub coulomb_friction_nm: [f64; 2],
}

/// `[sim.plant.physical]`: any key of the true plant's physical description that differs
/// from `[plant.physical]` (all of them without one).
#[derive(Debug, Deserialize, Default, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct RawPhysicalOverride {
    pub mass_kg: Option<[f64; 2]>,
    pub length_m: Option<[f64; 2]>,
    pub com_m: Option<[f64; 2]>,
    pub inertia_kgm2: Option<[f64; 2]>,
    pub motor_inertia_kgm2: Option<f64>,
    pub gear_ratio: Option<f64>,
    pub viscous_friction_nms: Option<[f64; 2]>,
    pub coulomb_friction_nm: Option<[f64; 2]>,
}

/// `[sim.plant]`: any θ of the true plant that differs from `[plant]`, or a physical one.
#[derive(Debug, Deserialize, Default, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct RawPlantOverride {
    pub theta1: Option<f64>,
    pub theta2: Option<f64>,
    pub theta3: Option<f64>,
    pub theta4: Option<f64>,
    pub theta5: Option<f64>,
    pub theta6: Option<f64>,
    pub theta7: Option<f64>,
    pub gravity: Option<f64>,
    pub physical: Option<RawPhysicalOverride>,
}

/// `[board]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBoard {
    pub kind: String,
    /// The hardware backends' own tables, validated by their backend.
    pub quanser_hil: Option<toml::Value>,
    pub comedi: Option<toml::Value>,
    pub joint1: Option<toml::Value>,
    pub joint2: Option<toml::Value>,
    pub motor: Option<toml::Value>,
}

/// `[sim]`: the simulated board (see `pendubot_daq::sim` for the meaning and defaults).
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawSim {
    #[serde(default)]
    pub plant: RawPlantOverride,
    pub encoder_counts_per_rev: Option<u32>,
    pub angle_noise_rad: Option<f64>,
    pub torque_limit_nm: Option<f64>,
    pub dac_bits: Option<u32>,
    pub delay_steps: Option<usize>,
    pub substeps: Option<u32>,
    pub seed: Option<u64>,
    pub coulomb_friction_nm: Option<[f64; 2]>,
    pub torque_noise_nm: Option<f64>,
    pub motor_response: Option<f64>,
    pub atan_friction_nm: Option<[f64; 2]>,
    pub velocity_noise_rad_s: Option<f64>,
    pub noise_hold_periods: Option<u32>,
}

/// `[rt]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawRt {
    pub period_us: Option<u32>,
    /// A core index or `"none"` (checked in validation, with the key's line).
    pub cpu: Option<toml::Value>,
    pub priority: Option<i32>,
    pub require_realtime: Option<bool>,
    pub max_consecutive_overruns: Option<u32>,
    pub lock_memory: Option<bool>,
    pub max_gap_ms: Option<u32>,
    pub cpu_dma_latency_us: Option<i64>,
}

/// `[log]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawLog {
    pub dir: Option<String>,
    pub compression: Option<String>,
    pub flush_interval_ms: Option<u64>,
    pub queue_capacity: Option<usize>,
    pub on_failure: Option<String>,
    /// Replaced by `rotate_s`: refused with a message naming it.
    pub rotate_minutes: Option<toml::Value>,
    pub rotate_s: Option<u32>,
    pub rotate_mb: Option<u32>,
    pub keep_mb: Option<u32>,
}

/// `[live]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawLive {
    pub enabled: Option<bool>,
    pub bind: Option<String>,
    pub state_rate_hz: Option<f64>,
    /// The Foxglove services and parameters operate the rig (default false; issue 21).
    pub control: Option<bool>,
    /// `control` on a non-loopback `bind` (default false: refused).
    pub allow_remote_control: Option<bool>,
}

/// `[excite]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawExcite {
    pub u_min: Option<f64>,
    pub u_max: Option<f64>,
    pub hold_s: Option<f64>,
    pub duration_s: Option<f64>,
    pub seed: Option<u64>,
}

/// The gains file (`config/gains.toml`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGains {
    pub lqr: RawLqrWeights,
    pub upright: RawUpright,
    pub rest: RawStabilizer,
    pub observer: RawObserver,
    pub bootstrap: RawBootstrap,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLqrWeights {
    pub q: [f64; 4],
    pub r: f64,
    /// The Coulomb friction `[ĉ1, ĉ2]` N·m that `design lqr` compensates in κ_u (absent: none).
    #[serde(default)]
    pub coulomb_nm: [f64; 2],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStabilizer {
    pub k: [f64; 4],
    pub p: [[f64; 4]; 4],
}

/// `[upright]`: κ_u, with its friction compensation.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawUpright {
    pub k: [f64; 4],
    pub p: [[f64; 4]; 4],
    /// The friction compensation's amplitudes `[a1, a2]`, N·m (absent: none).
    #[serde(default)]
    pub friction_nm: [f64; 2],
    /// Its `ε`, rad/s (absent: [`FrictionCompensation::OFF`]'s).
    #[serde(default = "friction_epsilon")]
    pub friction_epsilon_rad_s: f64,
}

fn friction_epsilon() -> f64 {
    pendubot_control::FrictionCompensation::OFF.epsilon_rad_s
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawObserver {
    pub l: [[f64; 2]; 4],
    /// The gain used while a throw runs (optional; `l` when absent).
    pub l_throw: Option<[[f64; 2]; 4]>,
    /// The longest loop delay the observer bank assumes, ms (optional; 0: no bank).
    pub delay_max_ms: Option<f64>,
    /// The step between the bank's assumed delays, ms (optional; 4).
    pub delay_step_ms: Option<f64>,
    /// The time constant of the laws' velocity low-pass, ms (optional; 0: none).
    pub velocity_filter_ms: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBootstrap {
    pub lambda: f64,
}

/// The sets file (`config/sets.toml`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSets {
    pub c_hat_u: f64,
    pub c_u: f64,
    pub c_hat_r: f64,
    pub c_r: f64,
    pub c_r_to_u: f64,
    pub c_ur_to_r: f64,
    pub c_ru_to_r: f64,
    pub rho_ur: f64,
    pub rho_ru: f64,
    pub tau_r_to_u: f64,
    pub tau_ur_to_r: f64,
    pub tau_ru_to_r: f64,
}

/// A schedule file (`config/schedules/*.toml`), written by `pendubot design throws`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSchedule {
    pub period_s: f64,
    /// How it was designed (free-form, kept for the record).
    #[serde(default)]
    pub design: Option<toml::Table>,
    /// A single open-loop recording `u*` (the format written before closed-loop throws).
    pub u: Option<Vec<f64>>,
    /// With `u`: its `x*` and `K` (optional).
    pub x: Option<Vec<[f64; 4]>>,
    /// With `u`: `K(τ)`.
    pub k: Option<Vec<[f64; 4]>>,
    /// The members of a throw family, each `u*`, `x*`, `K`.
    pub member: Option<Vec<RawMember>>,
}

/// `[[member]]` of a schedule file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMember {
    pub u: Vec<f64>,
    pub x: Option<Vec<[f64; 4]>>,
    pub k: Option<Vec<[f64; 4]>>,
    /// How this member was designed (free-form).
    #[serde(default)]
    pub design: Option<toml::Table>,
}

//! Every numeric key's range in one table, [`RANGES`]: the validators check values against
//! these constants, and the tests check `docs/configuration.md`'s range columns against them.
//!
//! The ranges are physical: what a bench pendubot (or a scaled one within the plant's
//! θ ≤ 1000 and the torque limit's 1000 N·m) can have, so that a typo such as a gain of 1e308
//! or a 1-count encoder is refused at load with its file, key and line. Relations between keys
//! (a level below its hysteresis partner, a horizon below its maximum) are checked by the
//! validators, whose errors name both keys and where each value came from.

use pendubot_model::{MAX_GRAVITY, MAX_THETA};
use std::f64::consts::PI;
use std::fmt::Display;

/// The largest torque limit and excitation, N·m.
pub const MAX_TORQUE_NM: f64 = 1e3;

/// An interval of allowed values of one key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// The dotted key as `--set` names it; for an array, every element.
    pub key: &'static str,
    /// Lower bound.
    pub lo: f64,
    /// Whether `lo` itself is excluded.
    pub lo_open: bool,
    /// Upper bound (may be infinite: then only finiteness is required).
    pub hi: f64,
    /// Whether `hi` itself is excluded.
    pub hi_open: bool,
    /// The unit, written after the interval ("" for none).
    pub unit: &'static str,
    /// A value allowed besides the interval, with its meaning (checked by the validator).
    pub or: Option<&'static str>,
}

impl Range {
    /// `[lo, hi]`.
    pub const fn closed(key: &'static str, lo: f64, hi: f64) -> Range {
        Range {
            key,
            lo,
            lo_open: false,
            hi,
            hi_open: false,
            unit: "",
            or: None,
        }
    }

    /// `(lo, hi]`.
    pub const fn above(key: &'static str, lo: f64, hi: f64) -> Range {
        Range {
            lo_open: true,
            ..Range::closed(key, lo, hi)
        }
    }

    /// The same interval in `unit`.
    pub const fn unit(self, unit: &'static str) -> Range {
        Range { unit, ..self }
    }

    /// The same interval, with `or` allowed besides (the validator checks it).
    pub const fn or(self, or: &'static str) -> Range {
        Range {
            or: Some(or),
            ..self
        }
    }

    /// Whether `v` is inside the interval (NaN is not).
    pub fn contains(&self, v: f64) -> bool {
        let lo = if self.lo_open {
            v > self.lo
        } else {
            v >= self.lo
        };
        let hi = if self.hi_open {
            v < self.hi
        } else {
            v <= self.hi
        };
        lo && hi && v.is_finite()
    }

    /// The interval as the documentation writes it: `(0, 1000] N·m`, `[1, 99]`, `(0, ∞)`,
    /// preceded by the other allowed value if there is one.
    pub fn text(&self) -> String {
        let mut s = format!(
            "{}{}, {}{}",
            if self.lo_open { '(' } else { '[' },
            number(self.lo),
            number(self.hi),
            if self.hi_open || self.hi.is_infinite() {
                ')'
            } else {
                ']'
            }
        );
        if !self.unit.is_empty() {
            s = format!("{s} {}", self.unit);
        }
        match self.or {
            Some(or) => format!("{or}, or {s}"),
            None => s,
        }
    }

    /// The message of a value outside the range.
    pub fn message(&self, got: impl Display) -> String {
        match self.or {
            Some(or) => format!("must be {or}, or in {}, got {got}", self.interval()),
            None => format!("must be in {}, got {got}", self.text()),
        }
    }

    fn interval(&self) -> String {
        Range { or: None, ..*self }.text()
    }

    /// The key inside its file: without the `gains.` or `sets.` that `--set` puts first.
    pub fn file_key(&self) -> Vec<String> {
        let k = self
            .key
            .strip_prefix("gains.")
            .or_else(|| self.key.strip_prefix("sets."))
            .unwrap_or(self.key);
        k.split('.').map(str::to_string).collect()
    }
}

/// A value as an error quotes it: an integer plainly, any other number as Rust reads it back
/// (`1e308`, not 309 digits).
pub fn shown(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e16 {
        format!("{v}")
    } else {
        format!("{v:?}")
    }
}

/// A bound as the documentation writes it: plain, or the exponent form where it is much
/// shorter (`1e6`, `1e-9`), `π` and `∞` by name.
fn number(v: f64) -> String {
    if v == PI {
        return "π".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { "∞".into() } else { "-∞".into() };
    }
    let plain = format!("{v}");
    let exp = format!("{v:e}");
    if exp.len() + 4 <= plain.len() {
        exp
    } else {
        plain
    }
}

macro_rules! ranges {
    ($($(#[$doc:meta])* $name:ident = $range:expr;)*) => {
        $($(#[$doc])* pub const $name: Range = $range;)*
        /// Every range, in the order of `docs/configuration.md`'s table.
        pub const RANGES: &[Range] = &[$($name),*];
    };
}

ranges! {
    /// θ1 of `[plant]` and `[sim.plant]` (the model's [`Theta::check_range`](pendubot_model::Theta::check_range) checks θ).
    THETA1 = Range::above("plant.theta1", 0.0, MAX_THETA);
    /// θ2.
    THETA2 = Range::above("plant.theta2", 0.0, MAX_THETA);
    /// θ3; θ1 θ2 > θ3² as well.
    THETA3 = Range::above("plant.theta3", 0.0, MAX_THETA);
    /// θ4.
    THETA4 = Range::above("plant.theta4", 0.0, MAX_THETA);
    /// θ5.
    THETA5 = Range::above("plant.theta5", 0.0, MAX_THETA);
    /// θ6 (viscous friction: may be 0).
    THETA6 = Range::closed("plant.theta6", 0.0, MAX_THETA);
    /// θ7.
    THETA7 = Range::closed("plant.theta7", 0.0, MAX_THETA);
    /// γ.
    GRAVITY = Range::above("plant.gravity", 0.0, MAX_GRAVITY).unit("m/s²");
    /// A 16-line encoder in quadrature at least (one count is then 0.1 rad), 2^24 at most.
    SIM_COUNTS = Range::closed("sim.encoder_counts_per_rev", 64.0, (1u32 << 24) as f64)
        .or("0 (no quantization)");
    SIM_ANGLE_NOISE = Range::closed("sim.angle_noise_rad", 0.0, 1.0).unit("rad");
    SIM_TORQUE_LIMIT = Range::above("sim.torque_limit_nm", 0.0, MAX_TORQUE_NM).unit("N·m");
    SIM_DAC_BITS = Range::closed("sim.dac_bits", 0.0, 32.0);
    SIM_DELAY_STEPS = Range::closed(
        "sim.delay_steps",
        0.0,
        pendubot_daq::sim::MAX_DELAY_STEPS as f64,
    );
    SIM_SUBSTEPS = Range::closed("sim.substeps", 1.0, 1000.0);
    SIM_COULOMB = Range::closed("sim.coulomb_friction_nm", 0.0, MAX_TORQUE_NM).unit("N·m");
    SIM_TORQUE_NOISE = Range::closed("sim.torque_noise_nm", 0.0, MAX_TORQUE_NM).unit("N·m");
    SIM_ATAN_FRICTION =
        Range::closed("sim.atan_friction_nm", -MAX_TORQUE_NM, MAX_TORQUE_NM).unit("N·m");
    SIM_VELOCITY_NOISE = Range::closed("sim.velocity_noise_rad_s", 0.0, 100.0).unit("rad/s");
    SIM_NOISE_HOLD = Range::closed("sim.noise_hold_periods", 1.0, 1000.0);
    SIM_MOTOR_RESPONSE = Range::above(
        "sim.motor_response",
        0.0,
        pendubot_daq::sim::MAX_MOTOR_RESPONSE,
    );
    RT_PERIOD = Range::closed("rt.period_us", 50.0, 100_000.0).unit("µs");
    /// Linux's largest NR_CPUS is 8192.
    RT_CPU = Range::closed("rt.cpu", 0.0, 8191.0).or("\"none\" (not pinned)");
    RT_PRIORITY = Range::closed("rt.priority", 1.0, 99.0);
    RT_OVERRUNS = Range::closed("rt.max_consecutive_overruns", 1.0, 100_000.0);
    /// And more than two periods.
    RT_MAX_GAP = Range::closed("rt.max_gap_ms", 1.0, 10_000.0).unit("ms");
    /// 2 s at most, far above any idle state's exit latency.
    RT_DMA_LATENCY = Range::closed("rt.cpu_dma_latency_us", 0.0, 2_000_000.0)
        .unit("µs")
        .or("-1 (leave power management alone)");
    LOG_FLUSH = Range::closed("log.flush_interval_ms", 1.0, 1000.0).unit("ms");
    /// 2^18 records: 32 MiB, about 2 min at 2 kHz.
    LOG_QUEUE = Range::closed("log.queue_capacity", 16.0, (1u32 << 18) as f64);
    /// A file per hour at most: the writer's in-memory chunk index (≈ 150 bytes a chunk, two
    /// chunks a second) stays under ≈ 1 MiB whatever the run length.
    LOG_ROTATE_S = Range::closed("log.rotate_s", 1.0, 3600.0).unit("s");
    LOG_ROTATE_MB = Range::closed("log.rotate_mb", 0.0, 100_000.0).unit("MB");
    LOG_KEEP_MB = Range::closed("log.keep_mb", 0.0, 100_000_000.0).unit("MB");
    LIVE_RATE = Range::above("live.state_rate_hz", 0.0, 2000.0).unit("Hz");
    EXCITE_U_MIN = Range::closed("excite.u_min", -MAX_TORQUE_NM, MAX_TORQUE_NM).unit("N·m");
    EXCITE_U_MAX = Range::closed("excite.u_max", -MAX_TORQUE_NM, MAX_TORQUE_NM).unit("N·m");
    EXCITE_HOLD = Range::closed("excite.hold_s", 0.0, 60.0).unit("s");
    EXCITE_DURATION = Range::closed("excite.duration_s", 0.0, 3600.0).unit("s");
    THROW_BOX = Range::closed("throw.design_box", 0.0, 0.9);
    THROW_RANDOM = Range::closed("throw.design_random_plants", 0.0, 10_000.0);
    THROW_COULOMB = Range::closed("throw.design_coulomb_nm", 0.0, 5.0).unit("N·m");
    THROW_FAMILY = Range::closed("throw.design_family_max", 1.0, 16.0);
    THROW_RETRIES = Range::closed("throw.family_retries", 0.0, 10.0);
    PLANNER_DT = Range::closed("planner.dt_s", 0.0005, 0.05).unit("s");
    PLANNER_HORIZON = Range::closed("planner.horizon_s", 0.05, 10.0).unit("s");
    PLANNER_MAX_HORIZON = Range::closed("planner.max_horizon_s", 0.05, 10.0).unit("s");
    PLANNER_MIN_HORIZON = Range::closed("planner.min_horizon_s", 0.0, 10.0).unit("s");
    PLANNER_ITERATIONS = Range::closed("planner.iterations", 1.0, 1000.0);
    PLANNER_R = Range::closed("planner.r", 1e-9, 1e6);
    PLANNER_W_HEIGHT = Range::closed("planner.w_height", 0.0, 1e6);
    PLANNER_W_TERMINAL = Range::closed("planner.w_terminal", 1e-9, 1e9);
    PLANNER_EVERY = Range::closed("planner.every_periods", 1.0, 100_000.0);
    PLANNER_LATENCY = Range::closed("planner.latency_periods", 0.0, 100_000.0);
    PLANNER_LAND = Range::closed("planner.land_fraction", 1e-6, 1.0);
    PLANNER_MAX_AGE = Range::closed("planner.max_age_s", 0.0, 10.0).unit("s");
    PLANNER_FUNNEL_ANGLE = Range::closed("planner.funnel_angle_rad", 1e-6, PI).unit("rad");
    PLANNER_FUNNEL_RATE = Range::closed("planner.funnel_rate_rad_s", 1e-6, 1e3).unit("rad/s");
    PLANNER_TAU = Range::closed("planner.tau_plan_s", 0.01, 60.0).unit("s");
    PLANNER_MISSES = Range::closed("planner.max_misses", 1.0, 1000.0);
    PLANNER_BACKOFF = Range::closed("planner.backoff_s", 0.0, 3600.0).unit("s");
    PLANNER_WAIT = Range::closed("planner.wait_s", 0.0, 10.0).unit("s");
    /// Each of diag(Q).
    GAINS_Q = Range::closed("gains.lqr.q", 0.0, 1e6);
    GAINS_R = Range::closed("gains.lqr.r", 1e-6, 1e6);
    /// The Coulomb friction κ_u's compensation is designed for.
    GAINS_LQR_COULOMB = Range::closed("gains.lqr.coulomb_nm", 0.0, MAX_TORQUE_NM).unit("N·m");
    /// Each of K_u, N·m per rad or per rad/s: the largest torque limit at an error of 0.01.
    GAINS_K_U = Range::closed("gains.upright.k", -1e5, 1e5);
    /// Each of P_u (symmetric positive definite as well).
    GAINS_P_U = Range::closed("gains.upright.p", -1e12, 1e12);
    /// κ_u's friction compensation amplitudes a1, a2.
    GAINS_FRICTION_U =
        Range::closed("gains.upright.friction_nm", -MAX_TORQUE_NM, MAX_TORQUE_NM).unit("N·m");
    /// Its ε (the velocity at which tanh reaches 76 %).
    GAINS_FRICTION_EPS_U =
        Range::above("gains.upright.friction_epsilon_rad_s", 0.0, 1e3).unit("rad/s");
    GAINS_K_R = Range::closed("gains.rest.k", -1e5, 1e5);
    GAINS_P_R = Range::closed("gains.rest.p", -1e12, 1e12);
    /// Each of L (1/s for the angles' rows, 1/s² for the rates').
    GAINS_L = Range::closed("gains.observer.l", -1e9, 1e9);
    GAINS_L_THROW = Range::closed("gains.observer.l_throw", -1e9, 1e9);
    /// The longest delay of the observer bank (at most 16 members).
    GAINS_DELAY_MAX = Range::closed("gains.observer.delay_max_ms", 0.0, 100.0).unit("ms");
    GAINS_DELAY_STEP = Range::above("gains.observer.delay_step_ms", 0.0, 100.0).unit("ms");
    GAINS_VELOCITY_FILTER = Range::closed("gains.observer.velocity_filter_ms", 0.0, 100.0).unit("ms");
    /// κ0 = −λ φ̇1 reaches the largest torque limit at 1 rad/s.
    GAINS_LAMBDA = Range::above("gains.bootstrap.lambda", 0.0, 1e3).unit("N·m·s/rad");
    /// V_u levels; {V_u ≤ ĉ_u} within ±π of A_u in each angle as well.
    SETS_C_HAT_U = Range::above("sets.c_hat_u", 0.0, f64::INFINITY);
    SETS_C_U = Range::above("sets.c_u", 0.0, f64::INFINITY);
    /// V_r levels; {V_r ≤ ĉ_r} within ±π of A_r in each angle as well.
    SETS_C_HAT_R = Range::above("sets.c_hat_r", 0.0, f64::INFINITY);
    SETS_C_R = Range::above("sets.c_r", 0.0, f64::INFINITY);
    /// Energy levels, J; below the energy from rest to upright as well.
    SETS_C_R_TO_U = Range::above("sets.c_r_to_u", 0.0, f64::INFINITY).unit("J");
    SETS_C_UR_TO_R = Range::above("sets.c_ur_to_r", 0.0, f64::INFINITY).unit("J");
    SETS_C_RU_TO_R = Range::above("sets.c_ru_to_r", 0.0, f64::INFINITY).unit("J");
    SETS_RHO_UR = Range::above("sets.rho_ur", 0.0, PI).unit("rad");
    SETS_RHO_RU = Range::above("sets.rho_ru", 0.0, PI).unit("rad");
    SETS_TAU_R_TO_U = Range::above("sets.tau_r_to_u", 0.0, 60.0).unit("s");
    SETS_TAU_UR_TO_R = Range::above("sets.tau_ur_to_r", 0.0, 60.0).unit("s");
    SETS_TAU_RU_TO_R = Range::above("sets.tau_ru_to_r", 0.0, 60.0).unit("s");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_range_says_its_bounds_its_unit_and_what_else_is_allowed() {
        assert_eq!(SIM_TORQUE_LIMIT.text(), "(0, 1000] N·m");
        assert_eq!(RT_PRIORITY.text(), "[1, 99]");
        assert_eq!(PLANNER_R.text(), "[1e-9, 1e6]");
        assert_eq!(SETS_RHO_UR.text(), "(0, π] rad");
        assert_eq!(SETS_C_U.text(), "(0, ∞)");
        assert_eq!(SIM_COUNTS.text(), "0 (no quantization), or [64, 16777216]");
        assert_eq!(
            SIM_COUNTS.message(1),
            "must be 0 (no quantization), or in [64, 16777216], got 1"
        );
        assert!(SIM_TORQUE_LIMIT.contains(1000.0) && !SIM_TORQUE_LIMIT.contains(0.0));
        assert!(!SETS_C_U.contains(f64::INFINITY) && !SETS_C_U.contains(f64::NAN));
        assert_eq!(GAINS_K_U.file_key(), ["upright", "k"]);
        assert_eq!(SETS_C_U.file_key(), ["c_u"]);
        assert_eq!(RT_PERIOD.file_key(), ["rt", "period_us"]);
    }

    #[test]
    fn every_key_has_one_range() {
        let mut keys: Vec<_> = RANGES.iter().map(|r| r.key).collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), RANGES.len());
    }
}

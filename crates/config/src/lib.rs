//! The configuration: TOML files read with serde into raw shapes ([`raw`]), then validated once
//! into [`Config`], with `--set dotted.key=VALUE` overrides applied before validation.
//!
//! Layout (all paths inside a file are relative to that file, so a copied `config/` folder is a
//! self-contained variant):
//!
//! * the main file (`config/pendubot.toml`): `[files]`, `[plant]`, `[board]`, `[sim]`, `[rt]`,
//!   `[log]`, and the optional `[safety]` (the daemon's monitor) and `[excite]` (`--mode excite`);
//! * the gains file named by `files.gains`: LQR weights, K and P of κ_u and κ_r, the observer's
//!   L and κ0's λ — addressed as `gains.*` in overrides;
//! * the sets file named by `files.sets`: c, ĉ, c', ρ and τ of the jump sets — `sets.*`;
//! * one schedule file per throw, written by `pendubot design throws`.
//!
//! Every error names the file, the key and, where the TOML source has it, the line; nothing
//! starts on a bad file.

mod error;
pub mod live;
mod plant;
pub mod ranges;
pub mod raw;
mod schedule;
mod source;
mod validate;
mod write;

pub use error::ConfigError;
use plant::*;
pub use schedule::MODEL_DRIFT_WARN;
use schedule::{
    TorqueLimit, check_schedule_limit, model_drift, model_drift_warning, validate_schedule,
};
pub use source::{Override, line_of_key, read_bounded};
use source::{Source, key};
use validate::*;
pub use write::{float_array, float_matrix, update_file, write_atomically};

use nalgebra::RowVector4;
use pendubot_control::observer::{ObserverGain, gain_from_rows};
use pendubot_control::supervisor::Schedules;
use pendubot_control::{
    Bootstrap, FrictionCompensation, HybridParams, Objective, PlanRules, PlannerConfig,
    PlannerSettings, Schedule, Sets, Stabilizer, Tracking,
};
use pendubot_daq::sim::SimSettings;
pub use pendubot_log::Compression;
use pendubot_model::Matrix4;
use pendubot_model::{Equilibrium, Physical, State, Theta};
pub use pendubot_rt::CpuPin;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// Which board the daemon drives, and everything its backend needs (the daq crate's, one
/// definition): `[board]` parsed and validated at load, so a bad `[board.joint1]` fails the
/// load, with its file, key and line, not the opening of the board.
pub use pendubot_daq::config::{BoardKind, BoardSpec};

/// `[rt]`: the real-time loop.
#[derive(Debug, Clone, PartialEq)]
pub struct RtConfig {
    /// `rt.period_us` (default 500: the paper's 2 kHz).
    pub period_us: u32,
    /// `rt.cpu`: the isolated core the loop is pinned to (default 1), or `"none"`: not pinned.
    pub cpu: CpuPin,
    /// `rt.priority`: SCHED_FIFO priority, 1..=99 (default 80).
    pub priority: i32,
    /// `rt.require_realtime`: refuse to run without SCHED_FIFO and locked memory.
    pub require_realtime: bool,
    /// `rt.max_consecutive_overruns`: stop safely after this many missed deadlines in a row.
    pub max_consecutive_overruns: u32,
    /// `rt.lock_memory`: mlockall before the loop starts (default true).
    pub lock_memory: bool,
    /// `rt.max_gap_ms`: a gap of more than this between two periods is a stall, a fault
    /// (default 20 ms).
    pub max_gap_ms: u32,
    /// `rt.cpu_dma_latency_us`: the CPU wake-up latency the daemon holds through
    /// `/dev/cpu_dma_latency` while it runs (default 0: idle CPUs poll); None (the key set to
    /// −1) leaves power management alone.
    pub cpu_dma_latency_us: Option<u32>,
}

/// `[log]`: the MCAP logger.
#[derive(Debug, Clone, PartialEq)]
pub struct LogConfig {
    /// `log.dir`, resolved against the main file's folder.
    pub dir: PathBuf,
    /// `log.compression`: `"zstd"` (the default) or `"none"`.
    pub compression: Compression,
    /// `log.flush_interval_ms`: at most 1000, so a crash loses at most a second.
    pub flush_interval_ms: u64,
    /// `log.queue_capacity`: records the loop can hand over before it drops.
    pub queue_capacity: usize,
    /// `log.on_failure`: what the daemon does when writing the log fails (disk full).
    pub on_failure: OnLogFailure,
    /// `log.rotate_s`: the daemon starts a new file every this many seconds of run time (at
    /// most an hour), which bounds the writer's in-memory MCAP index whatever the run length.
    pub rotate_s: u32,
    /// `log.rotate_mb`: also a new file once one reaches this many MB (10^6 bytes; 0: no size
    /// limit).
    pub rotate_mb: u32,
    /// `log.keep_mb`: the oldest complete logs in `log.dir` are deleted beyond this many MB
    /// (0: keep everything).
    pub keep_mb: u32,
}

impl LogConfig {
    /// `log.rotate_mb` in bytes, `None` when 0.
    pub fn rotate_bytes(&self) -> Option<u64> {
        (self.rotate_mb > 0).then(|| u64::from(self.rotate_mb) * 1_000_000)
    }

    /// `log.keep_mb` in bytes, `None` when 0.
    pub fn keep_bytes(&self) -> Option<u64> {
        (self.keep_mb > 0).then(|| u64::from(self.keep_mb) * 1_000_000)
    }
}

/// `log.on_failure`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnLogFailure {
    /// `"continue"` (default): logging stops, the loop keeps controlling.
    #[default]
    Continue,
    /// `"stop"`: a safe stop with zero torque.
    Stop,
}

/// `[live]`: the Foxglove WebSocket live view.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveConfig {
    /// `live.enabled` (default true).
    pub enabled: bool,
    /// `live.bind` (default `127.0.0.1:8765`).
    pub bind: std::net::SocketAddr,
    /// `live.state_rate_hz`: state messages per second sent (default 100).
    pub state_rate_hz: f64,
    /// `live.control` (default false): the live view's Foxglove services and parameters
    /// operate the rig (the commands and live keys of `pendubot ctl`, issue 21).
    pub control: bool,
    /// `live.allow_remote_control` (default false): `control` on a `bind` that is not a
    /// loopback address (refused at load otherwise).
    pub allow_remote_control: bool,
}

/// `daemon.start`: what the daemon does once its loop runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StartState {
    /// `"disarmed"` (default): zero torque and the amplifier off until a command arms it.
    #[default]
    Disarmed,
    /// `"armed"`: swing up at once (the behaviour before issue 21; the simulated board and
    /// unattended rigs that ask for it).
    Armed,
}

/// `[daemon]`: how the daemon starts and where it takes commands.
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonConfig {
    /// `daemon.start` (default `"disarmed"`).
    pub start: StartState,
    /// `daemon.socket`: the control socket `pendubot ctl` talks to (default
    /// `/run/pendubot/control.sock`; relative paths are relative to the main file); None with
    /// `daemon.socket = ""` (only with `start = "armed"`: nothing could arm it otherwise).
    pub socket: Option<PathBuf>,
}

/// The default `daemon.socket`.
pub const DEFAULT_SOCKET: &str = "/run/pendubot/control.sock";

/// `[excite]`: the open-loop identification excitation of section III-A (`--mode excite`);
/// the defaults are the paper's: u uniform in [−1, 1] N·m for 15 s, each draw held 0.1 s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExciteConfig {
    /// `excite.u_min`, N·m (default −1).
    pub u_min: f64,
    /// `excite.u_max`, N·m (default 1).
    pub u_max: f64,
    /// `excite.hold_s`: how long each draw is held, s (default 0.1).
    pub hold_s: f64,
    /// `excite.duration_s`: length of the excitation, s; zero torque afterwards (default 15).
    pub duration_s: f64,
    /// `excite.seed` (default 0).
    pub seed: u64,
}

/// `[throw]`, with defaults: how the throw modes track their schedules and what uncertainty
/// `pendubot design throws` designs them for.
#[derive(Debug, Clone, PartialEq)]
pub struct ThrowConfig {
    /// `throw.tracking`: `"tvlqr"` (default) or `"open-loop"` (the paper's replay).
    pub tracking: Tracking,
    /// `throw.design_box`: each θi of the design's perturbed plants is scaled within
    /// `1 ± design_box` (default 0.2).
    pub design_box: f64,
    /// `throw.design_random_plants`: random plants in the box besides the one-at-a-time
    /// corners (default 24).
    pub design_random_plants: u32,
    /// `throw.design_coulomb_nm`: unmodelled Coulomb friction on the perturbed plants, N·m
    /// (default [0.05, 0.02]).
    pub design_coulomb_nm: [f64; 2],
    /// `throw.design_family_max`: the most members a throw family may get (default 3).
    pub design_family_max: u32,
    /// `throw.family_retries`: misses in a row of a member that has landed on this plant
    /// before the family moves on to its next member (default 1; settable while running).
    pub family_retries: u32,
}

impl Default for ThrowConfig {
    fn default() -> Self {
        ThrowConfig {
            tracking: Tracking::Tvlqr,
            design_box: 0.2,
            design_random_plants: 24,
            design_coulomb_nm: [0.05, 0.02],
            design_family_max: 3,
            family_retries: 1,
        }
    }
}

/// The gains file, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// The LQR weights `diag(Q)` and `R` that `design lqr` uses.
    pub lqr_q: [f64; 4],
    /// `R`.
    pub lqr_r: f64,
    /// The Coulomb friction `[ĉ1, ĉ2]` N·m that `design lqr` compensates in κ_u
    /// (`lqr.coulomb_nm`; `[0, 0]`: none).
    pub lqr_coulomb_nm: [f64; 2],
    /// κ_u.
    pub kappa_u: Stabilizer,
    /// κ_r.
    pub kappa_r: Stabilizer,
    /// The observer gain L (`observer.l`, rows in the file).
    pub l: ObserverGain,
    /// The observer gain used while a throw runs (`observer.l_throw`); None: `l` throughout.
    pub l_throw: Option<ObserverGain>,
    /// The longest loop delay the observer bank assumes, ms (`observer.delay_max_ms`; 0: the
    /// paper's single observer).
    pub delay_max_ms: f64,
    /// The step between the bank's delays, ms (`observer.delay_step_ms`).
    pub delay_step_ms: f64,
    /// The laws' velocity low-pass, ms (`observer.velocity_filter_ms`; 0: none).
    pub velocity_filter_ms: f64,
    /// κ0.
    pub kappa0: Bootstrap,
}

impl Gains {
    /// The observer bank's assumed delays in whole periods of `ts`: 0, `delay_step_ms`, … up
    /// to `delay_max_ms` (just 0 when that is 0).
    pub fn delays_periods(&self, ts: f64) -> Vec<u32> {
        let step = self.delay_step_ms.max(1e-9);
        let n = (self.delay_max_ms / step + 1e-9).floor() as u32;
        let mut d: Vec<u32> = (0..=n)
            .map(|i| (f64::from(i) * step * 1e-3 / ts).round() as u32)
            .collect();
        d.dedup();
        d
    }
}

/// The files a configuration consists of, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Files {
    /// The main file.
    pub main: PathBuf,
    /// The gains file.
    pub gains: PathBuf,
    /// The sets file.
    pub sets: PathBuf,
    /// α_r→u.
    pub schedule_r_to_u: PathBuf,
    /// α_ur→r.
    pub schedule_ur_to_r: PathBuf,
    /// α_ru→r.
    pub schedule_ru_to_r: PathBuf,
}

/// A loaded, validated configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The files it came from.
    pub files: Files,
    /// `[plant]`: the controller's model.
    pub plant: Theta,
    /// `[plant.physical]`: the physical description θ was derived from, if given.
    pub physical: Option<Physical>,
    /// `[board]`, typed and validated.
    pub board: BoardSpec,
    /// `[sim]`: the simulated board, its true plant resolved.
    pub sim: SimSettings,
    /// The simulated board's true plant as a physical description: `[sim.plant.physical]`
    /// over `[plant.physical]`, or `[plant.physical]` itself without θ overrides; None for a
    /// θ-only plant.
    pub sim_physical: Option<Physical>,
    /// `[rt]`.
    pub rt: RtConfig,
    /// `[log]`.
    pub log: LogConfig,
    /// `[live]`.
    pub live: LiveConfig,
    /// `[daemon]`.
    pub daemon: DaemonConfig,
    /// `[safety]`: the limits of the daemon's safety monitor, when given.
    pub safety: Option<pendubot_control::safety::SafetyConfig>,
    /// `[excite]`, with defaults.
    pub excite: ExciteConfig,
    /// `[throw]`, with defaults.
    pub throw: ThrowConfig,
    /// `[planner]`: the online planner, when `planner.enabled` (None: the paper's controller).
    pub planner: Option<PlannerConfig>,
    /// The gains file.
    pub gains: Gains,
    /// The sets file.
    pub sets: Sets,
    /// The schedules, when they were required or found.
    pub schedules: Option<Schedules>,
    /// Why the schedules were left out of an `Optional` load (`--mode excite`): they need more
    /// torque than the configured limit. [`Config::hybrid_params`] returns it.
    pub schedules_refused: Option<ConfigError>,
    /// What the load found questionable but not wrong, one sentence each, for the command to
    /// print as a warning (e.g. a `[plant]` the throws were not designed on).
    pub warnings: Vec<String>,
    /// The whole resolved configuration as TOML (main file with overrides, plus `gains`,
    /// `sets` and `schedules` tables), stored in every log.
    pub resolved_toml: String,
}

/// Whether the schedules must exist for the load to succeed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScheduleRequirement {
    /// The controller will run: missing schedules are an error.
    Required,
    /// Missing schedules are fine (bad ones are still errors).
    Optional,
    /// A design tool that rewrites them: the schedule files are not read at all.
    Ignored,
}

impl Config {
    /// The control period `T_s`, s.
    pub fn ts(&self) -> f64 {
        f64::from(self.rt.period_us) * 1e-6
    }

    /// The torque limit the controller saturates at: the simulated board's, or the hardware
    /// motor table's `torque_limit_nm`.
    pub fn torque_limit_nm(&self) -> f64 {
        self.board
            .rig()
            .map_or(self.sim.torque_limit_nm, |r| r.motor.torque_limit_nm)
    }

    /// `[excite]` at the control period, cut to at most `max_duration_s`.
    pub fn excitation_config(
        &self,
        max_duration_s: f64,
    ) -> pendubot_control::excitation::ExcitationConfig {
        let e = &self.excite;
        pendubot_control::excitation::ExcitationConfig {
            u_min: e.u_min,
            u_max: e.u_max,
            hold_s: e.hold_s,
            duration_s: e.duration_s.min(max_duration_s),
            ts: self.ts(),
        }
    }

    /// The excite law (`--mode excite`) for `excitation` on a board that saturates at
    /// `torque_limit_nm`: the observer on the controller's θ with gain L, and κ_u, κ_r for the
    /// logged V_u, V_r.
    pub fn excite_law(
        &self,
        excitation: pendubot_control::excitation::Excitation,
        torque_limit_nm: f64,
    ) -> pendubot_control::Excite {
        let g = &self.gains;
        pendubot_control::Excite::new(
            excitation,
            self.plant,
            g.l,
            g.kappa_u.clone(),
            g.kappa_r.clone(),
            self.ts(),
            torque_limit_nm,
        )
    }

    /// The safety monitor of `[safety]` at the control period (None without the table), its
    /// error placed in the main file: the one construction for the daemon and `pendubot sim`.
    pub fn safety_monitor(
        &self,
    ) -> Result<Option<pendubot_control::safety::SafetyMonitor>, ConfigError> {
        self.safety
            .as_ref()
            .map(|s| pendubot_control::safety::SafetyMonitor::new(s, self.ts()))
            .transpose()
            .map_err(|e| ConfigError {
                file: self.files.main.display().to_string(),
                ..e
            })
    }

    /// The hybrid controller's parameters; an error if a schedule is missing.
    pub fn hybrid_params(&self) -> Result<HybridParams, ConfigError> {
        if let Some(e) = &self.schedules_refused {
            return Err(e.clone());
        }
        let schedules = self.schedules.clone().ok_or_else(|| ConfigError {
            file: self.files.schedule_r_to_u.display().to_string(),
            key: None,
            line: None,
            message: "the throw schedules are missing: run `pendubot design throws --write`".into(),
        })?;
        Ok(HybridParams {
            theta: self.plant,
            ts: self.ts(),
            torque_limit_nm: self.torque_limit_nm(),
            kappa_u: self.gains.kappa_u.clone(),
            kappa_r: self.gains.kappa_r.clone(),
            kappa0: self.gains.kappa0,
            l: self.gains.l,
            l_throw: self.gains.l_throw,
            delays: self.gains.delays_periods(self.ts()),
            velocity_filter_s: self.gains.velocity_filter_ms * 1e-3,
            sets: self.sets,
            schedules,
            tracking: self.throw.tracking,
            planner: self.planner,
            family_retries: u8::try_from(self.throw.family_retries).unwrap_or(u8::MAX),
        })
    }
}

/// Loads and validates the configuration at `path` with `overrides` applied.
pub fn load(
    path: &Path,
    overrides: &[Override],
    schedules: ScheduleRequirement,
) -> Result<Config, ConfigError> {
    let mut main = Source::read(path)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut gains_overrides = Vec::new();
    let mut sets_overrides = Vec::new();
    for o in overrides {
        match o.key.first().map(String::as_str) {
            Some("gains") => gains_overrides.push(o),
            Some("sets") => sets_overrides.push(o),
            _ => main.apply(&o.key, &o.value, &o.text)?,
        }
    }
    main.check_finite()?;
    let raw: raw::RawMain = main.deserialize()?;

    let resolve = |rel: &str| dir.join(rel);
    let files = Files {
        main: path.to_path_buf(),
        gains: resolve(&raw.files.gains),
        sets: resolve(&raw.files.sets),
        schedule_r_to_u: resolve(&raw.files.schedule_r_to_u),
        schedule_ur_to_r: resolve(&raw.files.schedule_ur_to_r),
        schedule_ru_to_r: resolve(&raw.files.schedule_ru_to_r),
    };

    let (plant, physical) = validate_plant(&main, &raw.plant)?;
    let board = validate_board(&main, &raw.board)?;
    let (sim, sim_physical) = validate_sim(&main, &raw.sim, plant, physical)?;
    let rt = validate_rt(&main, &raw.rt)?;
    let log = validate_log(&main, &raw.log, &dir)?;
    let live = validate_live(&main, &raw.live)?;
    let daemon = validate_daemon(&main, &raw.daemon, &dir)?;
    if let Some(s) = &raw.safety {
        s.validate().map_err(|e| main.locate(e))?;
    }
    let excite = validate_excite(&main, &raw.excite)?;
    let throw = validate_throw(&main, &raw.throw)?;
    let mut planner = validate_planner(&main, &raw.planner)?;
    if let Some(p) = &planner {
        // Issue 23: a cycle's indivisible work must fit its replanning period.
        pendubot_planner::check_fits(&p.settings, f64::from(rt.period_us) * 1e-6).map_err(|m| {
            let k = planner_fit_key(&raw.planner);
            main.error(&key(&["planner", k]), m)
        })?;
    }

    for (k, rel) in [
        ("gains", &raw.files.gains),
        ("sets", &raw.files.sets),
        ("schedule_r_to_u", &raw.files.schedule_r_to_u),
        ("schedule_ur_to_r", &raw.files.schedule_ur_to_r),
        ("schedule_ru_to_r", &raw.files.schedule_ru_to_r),
    ] {
        if rel.trim().is_empty() {
            return Err(main.error(&key(&["files", k]), "must name a file, got \"\"".into()));
        }
    }
    for (k, p) in [
        ("gains", &files.gains),
        ("sets", &files.sets),
        ("schedule_r_to_u", &files.schedule_r_to_u),
        ("schedule_ur_to_r", &files.schedule_ur_to_r),
        ("schedule_ru_to_r", &files.schedule_ru_to_r),
    ] {
        if same_file(p, path) {
            return Err(main.error(
                &key(&["files", k]),
                format!("names {}, the main configuration file itself", p.display()),
            ));
        }
    }
    let included = |k: &str, e: ConfigError| included_error(&main, k, e);
    let mut gains_src = Source::read(&files.gains).map_err(|e| included("gains", e))?;
    gains_src.prefix = "gains.";
    for o in gains_overrides {
        gains_src.apply(&o.key[1..], &o.value, &o.text)?;
    }
    let gains = gains_src
        .check_finite()
        .and_then(|()| validate_gains(&gains_src, &gains_src.deserialize()?))
        .map_err(|e| included("gains", e))?;

    let mut sets_src = Source::read(&files.sets).map_err(|e| included("sets", e))?;
    sets_src.prefix = "sets.";
    for o in sets_overrides {
        sets_src.apply(&o.key[1..], &o.value, &o.text)?;
    }
    let sets = sets_src
        .check_finite()
        .and_then(|()| validate_sets(&sets_src, &sets_src.deserialize()?, &plant, &gains))
        .map_err(|e| included("sets", e))?;
    if let Some(p) = planner.as_mut() {
        // The plans are tracked with κ_u's LQR weights.
        p.settings.q_track = gains.lqr_q;
        p.settings.r_track = gains.lqr_r;
    }

    let ts = f64::from(rt.period_us) * 1e-6;
    // The limit the controller saturates at (Config::torque_limit_nm), and the key that sets it.
    let limit = TorqueLimit {
        nm: board
            .rig()
            .map_or(sim.torque_limit_nm, |r| r.motor.torque_limit_nm),
        key: if board.rig().is_some() {
            "board.motor.torque_limit_nm"
        } else {
            "sim.torque_limit_nm"
        },
        main: path.display().to_string(),
    };
    let mut refused: Option<ConfigError> = None;
    let mut schedule_tables = toml::Table::new();
    let mut drifted: Vec<(String, f64, usize)> = Vec::new();
    let mut load_schedule = |name: &str, p: &Path| -> Result<Option<Vec<Schedule>>, ConfigError> {
        if schedules == ScheduleRequirement::Ignored
            || (schedules == ScheduleRequirement::Optional && !p.exists())
        {
            return Ok(None);
        }
        let files_key = format!("schedule_{name}");
        let included = |e| included_error(&main, &files_key, e);
        let src = Source::read(p).map_err(included)?;
        src.check_finite().map_err(included)?;
        let raw: raw::RawSchedule = src.deserialize().map_err(included)?;
        if let Err(e) = check_schedule_limit(&src, &raw, &limit) {
            if schedules == ScheduleRequirement::Optional {
                // Excite (Optional) plays no throw: it runs on a rig the throws do not fit yet
                // (the first step of identify → design); the controller is refused later, by
                // hybrid_params, with this error.
                refused.get_or_insert(included(e));
                return Ok(None);
            }
            return Err(included(e));
        }
        let s = validate_schedule(&src, &raw, ts, throw.tracking).map_err(included)?;
        if let Some((d, i)) = model_drift(&raw, &plant)
            && d > MODEL_DRIFT_WARN
        {
            drifted.push((p.display().to_string(), d, i));
        }
        schedule_tables.insert(
            name.to_string(),
            toml::Value::Table(schedule_record(&src, &s)),
        );
        Ok(Some(s))
    };
    let r_to_u = load_schedule("r_to_u", &files.schedule_r_to_u)?;
    let ur_to_r = load_schedule("ur_to_r", &files.schedule_ur_to_r)?;
    let ru_to_r = load_schedule("ru_to_r", &files.schedule_ru_to_r)?;
    let schedules = match (r_to_u, ur_to_r, ru_to_r) {
        (Some(r_to_u), Some(ur_to_r), Some(ru_to_r)) => Some(Schedules {
            r_to_u,
            ur_to_r,
            ru_to_r,
        }),
        _ => None,
    };

    let warnings: Vec<String> = model_drift_warning(&path.display().to_string(), &drifted)
        .into_iter()
        .collect();
    let mut resolved = main.table.clone();
    resolved.insert("gains".into(), toml::Value::Table(gains_src.table.clone()));
    resolved.insert("sets".into(), toml::Value::Table(sets_src.table.clone()));
    resolved.insert("schedules".into(), toml::Value::Table(schedule_tables));
    let resolved_toml = toml::to_string(&resolved).unwrap_or_default();

    Ok(Config {
        files,
        plant,
        physical,
        board,
        sim,
        sim_physical,
        rt,
        log,
        live,
        daemon,
        safety: raw.safety,
        excite,
        throw,
        planner,
        gains,
        sets,
        schedules,
        schedules_refused: refused,
        warnings,
        resolved_toml,
    })
}

/// `e`, an error of the file that the main file's `files.KEY` names, said to come from there: a
/// file that cannot be read becomes an error of `files.KEY` itself (with its line); any other
/// (a syntax error, a bad value) keeps its own file, key and line and says which key included
/// the file. Errors of a `--set` are left as they are.
fn included_error(main: &Source, files_key: &str, mut e: ConfigError) -> ConfigError {
    if e.file == "--set" {
        return e;
    }
    let by = main.error(&key(&["files", files_key]), String::new());
    if e.key.is_none() && e.line.is_none() {
        let mut named = by;
        named.message = format!("{}: {}", e.file, e.message);
        return named;
    }
    let at = match by.line {
        Some(l) => format!("{}:{l}", by.file),
        None => by.file,
    };
    e.message = format!(
        "{} (this file is files.{files_key}, named at {at})",
        e.message
    );
    e
}

/// Whether `a` and `b` are the same file (both exist and resolve to one inode).
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// What the resolved configuration (stored in every log) keeps of a schedule file: its path, the
/// SHA-256 of its text, and per member the length and how it was designed. The samples
/// themselves (megabytes for a throw family) stay in the file the hash names.
fn schedule_record(src: &Source, members: &[Schedule]) -> toml::Table {
    use sha2::{Digest, Sha256};
    let hash: String = Sha256::digest(src.text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    let mut t = toml::Table::new();
    t.insert("file".into(), src.path.display().to_string().into());
    t.insert("sha256".into(), hash.into());
    for k in ["period_s", "design"] {
        if let Some(v) = src.table.get(k) {
            t.insert(k.into(), v.clone());
        }
    }
    let designs = src.table.get("member").and_then(toml::Value::as_array);
    let list: Vec<toml::Value> = members
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let mut e = toml::Table::new();
            e.insert("samples".into(), (m.u.len() as i64).into());
            e.insert("tracked".into(), m.is_tracked().into());
            if let Some(d) = designs.and_then(|a| a.get(i)).and_then(|v| v.get("design")) {
                e.insert("design".into(), d.clone());
            }
            toml::Value::Table(e)
        })
        .collect();
    t.insert("member".into(), toml::Value::Array(list));
    t
}

/// The largest configuration file read, bytes (a schedule of 60 s at 2 kHz is about 1.5 MB).
pub const MAX_FILE_BYTES: u64 = 16 << 20;
/// θ1..θ7 at most.
pub use pendubot_model::MAX_THETA;
/// Torque limits and excitation bounds at most, N·m.
pub use ranges::MAX_TORQUE_NM;
/// Longest throw schedule and timer τ, s.
pub const MAX_SCHEDULE_S: f64 = 60.0;

#[cfg(test)]
mod physical_tests;
#[cfg(test)]
mod range_tests;
#[cfg(test)]
mod tests;

/// The `[planner]` key a refused planner cost is reported at: the first of the keys that set it
/// that the file (or a `--set`) gives, else `max_horizon_s`.
fn planner_fit_key(p: &raw::RawPlanner) -> &'static str {
    if p.max_horizon_s.is_some() {
        "max_horizon_s"
    } else if p.dt_s.is_some() {
        "dt_s"
    } else if p.every_periods.is_some() {
        "every_periods"
    } else {
        "max_horizon_s"
    }
}

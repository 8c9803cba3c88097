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

pub mod raw;

use nalgebra::RowVector4;
use pendubot_control::supervisor::Schedules;
use pendubot_control::{
    Bootstrap, HybridParams, PlanRules, PlannerConfig, PlannerSettings, Schedule, Sets, Stabilizer,
    Tracking,
};
use pendubot_daq::sim::SimSettings;
use pendubot_model::Matrix4;
use pendubot_model::{Equilibrium, State, Theta};
use serde::de::DeserializeOwned;
use std::fmt;
use std::path::{Path, PathBuf};

/// A configuration error: which file, which key, which line, and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file (or `--set` for a command-line override).
    pub file: String,
    /// The dotted key, when the error belongs to one.
    pub key: Option<String>,
    /// The 1-based line in the file, when the source has it.
    pub line: Option<usize>,
    /// What is wrong, quoting the bad value.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(k) = &self.key {
            write!(f, ": key `{k}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ConfigError {}

/// A `--set dotted.key=VALUE` override; VALUE is parsed as a TOML value, or taken as a string
/// when it does not parse (so `--set board.kind=sim` needs no quotes).
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The dotted key.
    pub key: Vec<String>,
    /// The value.
    pub value: toml::Value,
    /// The argument as typed.
    pub text: String,
}

impl Override {
    /// Parses `dotted.key=VALUE`.
    pub fn parse(arg: &str) -> Result<Override, ConfigError> {
        let err = |m: String| ConfigError {
            file: "--set".into(),
            key: None,
            line: None,
            message: m,
        };
        let (k, v) = arg
            .split_once('=')
            .ok_or_else(|| err(format!("`{arg}` is not of the form dotted.key=VALUE")))?;
        let key: Vec<String> = k.trim().split('.').map(|s| s.trim().to_string()).collect();
        if key.iter().any(|s| s.is_empty()) {
            return Err(err(format!("`{k}` is not a dotted key")));
        }
        let value = match toml::from_str::<toml::Table>(&format!("v = {v}")) {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(v.to_string())),
            Err(_) => toml::Value::String(v.trim().to_string()),
        };
        Ok(Override {
            key,
            value,
            text: arg.to_string(),
        })
    }
}

/// Which board the daemon drives (the daq crate's, one definition).
pub use pendubot_daq::config::BoardKind;

/// `[board]`, parsed and validated at load: the kind, the backend's typed tables, and for the
/// hardware kinds the rig calibration (so a bad `[board.joint1]` fails the load, with its
/// file, key and line, not the opening of the board).
#[derive(Debug, Clone, PartialEq)]
pub struct BoardSection {
    /// `board.kind`.
    pub kind: BoardKind,
    /// The typed `[board]` table (`quanser_hil`, `comedi`, `joint1`, `joint2`, `motor`).
    pub spec: pendubot_daq::config::BoardConfig,
    /// The joint and motor calibration; None on the simulated board.
    pub rig: Option<pendubot_daq::config::RigCalibration>,
}

/// `[rt]`: the real-time loop.
#[derive(Debug, Clone, PartialEq)]
pub struct RtConfig {
    /// `rt.period_us` (default 500: the paper's 2 kHz).
    pub period_us: u32,
    /// `rt.cpu`: the isolated core the loop is pinned to (default 1).
    pub cpu: Option<usize>,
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
}

/// `[log]`: the MCAP logger.
#[derive(Debug, Clone, PartialEq)]
pub struct LogConfig {
    /// `log.dir`, resolved against the main file's folder.
    pub dir: PathBuf,
    /// `log.compression`: `"zstd"` or `"none"`.
    pub compression: String,
    /// `log.flush_interval_ms`: at most 1000, so a crash loses at most a second.
    pub flush_interval_ms: u64,
    /// `log.queue_capacity`: records the loop can hand over before it drops.
    pub queue_capacity: usize,
    /// `log.on_failure`: what the daemon does when writing the log fails (disk full).
    pub on_failure: OnLogFailure,
    /// `log.rotate_minutes`: the daemon starts a new file every this many minutes of run time
    /// (0: one file per run), which bounds the writer's in-memory MCAP index.
    pub rotate_minutes: u32,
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
}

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
}

impl Default for ThrowConfig {
    fn default() -> Self {
        ThrowConfig {
            tracking: Tracking::Tvlqr,
            design_box: 0.2,
            design_random_plants: 24,
            design_coulomb_nm: [0.05, 0.02],
            design_family_max: 3,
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
    /// κ_u.
    pub kappa_u: Stabilizer,
    /// κ_r.
    pub kappa_r: Stabilizer,
    /// The observer gain L (rows).
    pub l: [[f64; 2]; 4],
    /// The observer gain used while a throw runs (rows); None: `l` throughout.
    pub l_throw: Option<[[f64; 2]; 4]>,
    /// κ0.
    pub kappa0: Bootstrap,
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
    /// `[board]`.
    pub board: BoardSection,
    /// `[sim]`: the simulated board, its true plant resolved.
    pub sim: SimSettings,
    /// `[rt]`.
    pub rt: RtConfig,
    /// `[log]`.
    pub log: LogConfig,
    /// `[live]`.
    pub live: LiveConfig,
    /// `[safety]`: the limits of the daemon's safety monitor, when given.
    pub safety: Option<pendubot_daq::safety::SafetyConfig>,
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
        match self.board.kind {
            BoardKind::Sim => self.sim.torque_limit_nm,
            _ => self
                .board
                .rig
                .as_ref()
                .map_or(self.sim.torque_limit_nm, |r| r.motor.torque_limit_nm),
        }
    }

    /// The hardware backends' `[board]` tables and the rig calibration, as validated at load;
    /// an error naming `board.joint1` etc. on the simulated board, which has none.
    pub fn hardware(
        &self,
    ) -> Result<
        (
            pendubot_daq::config::BoardConfig,
            pendubot_daq::config::RigCalibration,
        ),
        ConfigError,
    > {
        let rig = match &self.board.rig {
            Some(r) => r.clone(),
            None => {
                let e = self
                    .board
                    .spec
                    .rig()
                    .err()
                    .unwrap_or_else(|| pendubot_daq::ConfigError::new("board", "no rig"));
                return Err(ConfigError {
                    file: self.files.main.display().to_string(),
                    key: Some(e.key.clone()),
                    line: None,
                    message: e.message.clone(),
                });
            }
        };
        Ok((self.board.spec.clone(), rig))
    }

    /// The hybrid controller's parameters; an error if a schedule is missing.
    pub fn hybrid_params(&self) -> Result<HybridParams, ConfigError> {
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
            sets: self.sets,
            schedules,
            tracking: self.throw.tracking,
            planner: self.planner,
        })
    }
}

/// One TOML file being read: its path, source text and parsed table.
struct Source {
    path: PathBuf,
    text: String,
    table: toml::Table,
    /// The overrides applied to this file (key relative to the file).
    overridden: Vec<(Vec<String>, String)>,
}

impl Source {
    fn read(path: &Path) -> Result<Source, ConfigError> {
        let err = |line: Option<usize>, message: String| ConfigError {
            file: path.display().to_string(),
            key: None,
            line,
            message,
        };
        let bytes = read_bounded(path, MAX_FILE_BYTES).map_err(|m| err(None, m))?;
        let text = String::from_utf8(bytes).map_err(|e| {
            let at = e.utf8_error().valid_up_to();
            let line = e.as_bytes()[..at].iter().filter(|b| **b == b'\n').count() + 1;
            err(Some(line), format!("not valid UTF-8 (byte {at})"))
        })?;
        let table = text.parse::<toml::Table>().map_err(|e| ConfigError {
            file: path.display().to_string(),
            key: None,
            line: e.span().map(|s| line_of_offset(&text, s.start)),
            message: format!("invalid TOML: {}", e.message()),
        })?;
        Ok(Source {
            path: path.to_path_buf(),
            text,
            table,
            overridden: Vec::new(),
        })
    }

    fn error(&self, key: &[String], message: String) -> ConfigError {
        let joined = key.join(".");
        if let Some((_, text)) = self
            .overridden
            .iter()
            .rev()
            .find(|(k, _)| key.starts_with(k) || k.starts_with(key))
        {
            return ConfigError {
                file: format!("{} (overridden by --set {text})", self.path.display()),
                key: Some(joined),
                line: None,
                message,
            };
        }
        ConfigError {
            file: self.path.display().to_string(),
            key: (!key.is_empty()).then_some(joined),
            line: line_of_key(&self.text, key),
            message,
        }
    }

    fn apply(
        &mut self,
        key: &[String],
        value: &toml::Value,
        text: &str,
    ) -> Result<(), ConfigError> {
        let refuse = |k: &[String], m: String| ConfigError {
            file: "--set".into(),
            key: Some(k.join(".")),
            line: None,
            message: format!("`{text}`: {m}"),
        };
        if key.is_empty() {
            return Err(refuse(
                &[text
                    .split('=')
                    .next()
                    .unwrap_or_default()
                    .trim()
                    .to_string()],
                "is a whole file; set its keys one by one (e.g. `--set sets.c_u=9000`, `--set gains.lqr.r=1`)".into(),
            ));
        }
        if value.is_table() {
            return Err(refuse(
                key,
                "a whole table cannot be set; set its keys one by one".into(),
            ));
        }
        let mut table = &mut self.table;
        for (i, k) in key.iter().enumerate() {
            if i + 1 == key.len() {
                if table.get(k).is_some_and(toml::Value::is_table) {
                    return Err(refuse(
                        key,
                        "is a table; set its keys one by one, not the table".into(),
                    ));
                }
                table.insert(k.clone(), value.clone());
                break;
            }
            let entry = table
                .entry(k.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = match entry {
                toml::Value::Table(t) => t,
                _ => {
                    return Err(ConfigError {
                        file: "--set".into(),
                        key: Some(key[..=i].join(".")),
                        line: None,
                        message: format!("`{text}`: `{}` is not a table", key[..=i].join(".")),
                    });
                }
            };
        }
        self.overridden.push((key.to_vec(), text.to_string()));
        Ok(())
    }

    /// Rejects NaN and infinities anywhere in the file, naming the key.
    fn check_finite(&self) -> Result<(), ConfigError> {
        fn walk(v: &toml::Value, path: &mut Vec<String>) -> Option<(Vec<String>, f64)> {
            match v {
                toml::Value::Float(f) if !f.is_finite() => Some((path.clone(), *f)),
                toml::Value::Table(t) => t.iter().find_map(|(k, v)| {
                    path.push(k.clone());
                    let r = walk(v, path);
                    path.pop();
                    r
                }),
                toml::Value::Array(a) => a.iter().enumerate().find_map(|(i, v)| {
                    path.push(i.to_string());
                    let r = walk(v, path);
                    path.pop();
                    r
                }),
                _ => None,
            }
        }
        let root = toml::Value::Table(self.table.clone());
        match walk(&root, &mut Vec::new()) {
            Some((key, f)) => Err(self.error(&key, format!("must be a finite number, got {f}"))),
            None => Ok(()),
        }
    }

    fn deserialize<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        let value = toml::Value::Table(self.table.clone());
        serde_path_to_error::deserialize::<_, T>(value).map_err(|e| {
            let mut key: Vec<String> = e
                .path()
                .iter()
                .map(|s| s.to_string())
                .filter(|s| s != "?")
                .collect();
            let message = e.inner().message().to_string();
            // serde may name the unknown or missing key only in the message.
            let named = ["unknown field `", "missing field `"]
                .iter()
                .find_map(|p| message.strip_prefix(p))
                .and_then(|r| r.split('`').next());
            if let Some(name) = named
                && key.last().map(String::as_str) != Some(name)
            {
                key.push(name.to_string());
            }
            self.error(&key, message)
        })
    }
}

/// The 1-based line of a byte offset.
fn line_of_offset(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// The line where a dotted key (array indices as numbers) is written in the source, or the line
/// of its deepest written parent.
fn line_of_key(text: &str, key: &[String]) -> Option<usize> {
    let doc = toml_edit::Document::parse(text.to_string()).ok()?;
    let mut item: &toml_edit::Item = doc.as_item();
    let mut best: Option<usize> = None;
    for k in key {
        let next = if let Some(t) = item.as_table_like() {
            if let Some(span) = t.key(k).and_then(toml_edit::Key::span) {
                best = Some(span.start);
            }
            t.get(k)
        } else if let (Some(a), Ok(i)) = (item.as_array(), k.parse::<usize>()) {
            if let Some(span) = a.get(i).and_then(toml_edit::Value::span) {
                best = Some(span.start);
            }
            a.get(i).map(|_| item)
        } else {
            None
        };
        match next {
            Some(n) if std::ptr::eq(n, item) => {
                // Inside an array value: stop at the element's span.
                break;
            }
            Some(n) => item = n,
            None => break,
        }
    }
    best.map(|o| line_of_offset(text, o))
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

    let plant = validate_theta(&main, &["plant"], &raw.plant)?;
    let board = validate_board(&main, &raw.board)?;
    let sim = validate_sim(&main, &raw.sim, plant)?;
    let rt = validate_rt(&main, &raw.rt)?;
    let log = validate_log(&main, &raw.log, &dir)?;
    let live = validate_live(&main, &raw.live)?;
    if let Some(s) = &raw.safety {
        s.validate().map_err(|e| {
            let k: Vec<String> = e.key.split('.').map(str::to_string).collect();
            main.error(&k, e.message.clone())
        })?;
    }
    let excite = validate_excite(&main, &raw.excite)?;
    let throw = validate_throw(&main, &raw.throw)?;
    let mut planner = validate_planner(&main, &raw.planner)?;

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
    let named = |k: &str, e: ConfigError| -> ConfigError {
        // Say which key named the file that cannot be read.
        if e.key.is_none() && e.line.is_none() {
            let mut n = main.error(&key(&["files", k]), String::new());
            n.message = format!("{}: {}", e.file, e.message);
            n
        } else {
            e
        }
    };
    let mut gains_src = Source::read(&files.gains).map_err(|e| named("gains", e))?;
    for o in gains_overrides {
        gains_src.apply(&o.key[1..], &o.value, &o.text)?;
    }
    gains_src.check_finite()?;
    let gains = validate_gains(&gains_src, &gains_src.deserialize()?)?;

    let mut sets_src = Source::read(&files.sets).map_err(|e| named("sets", e))?;
    for o in sets_overrides {
        sets_src.apply(&o.key[1..], &o.value, &o.text)?;
    }
    sets_src.check_finite()?;
    let sets = validate_sets(&sets_src, &sets_src.deserialize()?)?;
    if let Some(p) = planner.as_mut() {
        // The plans are tracked with κ_u's LQR weights.
        p.settings.q_track = gains.lqr_q;
        p.settings.r_track = gains.lqr_r;
    }

    let ts = f64::from(rt.period_us) * 1e-6;
    let limit = match board.kind {
        BoardKind::Sim => sim.torque_limit_nm,
        _ => f64::INFINITY,
    };
    let mut schedule_tables = toml::Table::new();
    let mut load_schedule = |name: &str, p: &Path| -> Result<Option<Vec<Schedule>>, ConfigError> {
        if schedules == ScheduleRequirement::Ignored
            || (schedules == ScheduleRequirement::Optional && !p.exists())
        {
            return Ok(None);
        }
        let src = Source::read(p).map_err(|e| named(&format!("schedule_{name}"), e))?;
        src.check_finite()?;
        let raw: raw::RawSchedule = src.deserialize()?;
        let s = validate_schedule(&src, &raw, ts, limit, throw.tracking)?;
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

    let mut resolved = main.table.clone();
    resolved.insert("gains".into(), toml::Value::Table(gains_src.table.clone()));
    resolved.insert("sets".into(), toml::Value::Table(sets_src.table.clone()));
    resolved.insert("schedules".into(), toml::Value::Table(schedule_tables));
    let resolved_toml = toml::to_string(&resolved).unwrap_or_default();

    Ok(Config {
        files,
        plant,
        board,
        sim,
        rt,
        log,
        live,
        safety: raw.safety,
        excite,
        throw,
        planner,
        gains,
        sets,
        schedules,
        resolved_toml,
    })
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
/// `log.queue_capacity` at most (2^18 records, about 2 min at 2 kHz; 32 MiB).
pub const MAX_QUEUE_CAPACITY: usize = 1 << 18;
/// `sim.substeps` at most.
pub const MAX_SUBSTEPS: u32 = 1000;
/// `sim.encoder_counts_per_rev` at most (2^24).
pub const MAX_COUNTS_PER_REV: u32 = 1 << 24;
/// θ1..θ7 at most.
pub const MAX_THETA: f64 = 1e3;
/// Torque limits and excitation bounds at most, N·m.
pub const MAX_TORQUE_NM: f64 = 1e3;
/// `rt.period_us` range.
pub const MIN_PERIOD_US: u32 = 50;
/// `rt.period_us` range.
pub const MAX_PERIOD_US: u32 = 100_000;
/// Longest throw schedule and timer τ, s.
pub const MAX_SCHEDULE_S: f64 = 60.0;

/// Reads a regular file of at most `limit` bytes; a FIFO, a device, a directory or a larger
/// file is refused before it is opened, so nothing blocks or reads without end.
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read: {e}"))?;
    if !meta.is_file() {
        let what = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file (a FIFO, socket or device)"
        };
        return Err(format!("cannot read: {what}"));
    }
    if meta.len() > limit {
        return Err(format!(
            "cannot read: {} bytes is more than the {limit} bytes allowed",
            meta.len()
        ));
    }
    let f = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    f.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read: {e}"))?;
    if bytes.len() as u64 > limit {
        return Err(format!("cannot read: more than the {limit} bytes allowed"));
    }
    Ok(bytes)
}

fn key(path: &[&str]) -> Vec<String> {
    path.iter().map(|s| s.to_string()).collect()
}

fn validate_theta(src: &Source, at: &[&str], p: &raw::RawPlant) -> Result<Theta, ConfigError> {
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

fn validate_board(src: &Source, b: &raw::RawBoard) -> Result<BoardSection, ConfigError> {
    let kind = match b.kind.as_str() {
        "sim" => BoardKind::Sim,
        "quanser-hil" => BoardKind::QuanserHil,
        "comedi" => BoardKind::Comedi,
        other => {
            return Err(src.error(
                &key(&["board", "kind"]),
                format!("unknown board kind \"{other}\" (expected \"sim\", \"quanser-hil\" or \"comedi\")"),
            ));
        }
    };
    let table = src
        .table
        .get("board")
        .and_then(toml::Value::as_table)
        .cloned()
        .unwrap_or_default();
    let at = |k: &str| -> Vec<String> { k.split('.').map(str::to_string).collect() };
    let spec: pendubot_daq::config::BoardConfig = toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| src.error(&key(&["board"]), e.message().to_string()))?;
    spec.validate()
        .map_err(|e| src.error(&at(&e.key), e.message.clone()))?;
    let rig = match kind {
        BoardKind::Sim => None,
        _ => Some(
            spec.rig()
                .map_err(|e| src.error(&at(&e.key), e.message.clone()))?,
        ),
    };
    Ok(BoardSection { kind, spec, rig })
}

fn validate_sim(src: &Source, s: &raw::RawSim, plant: Theta) -> Result<SimSettings, ConfigError> {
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

fn validate_rt(src: &Source, r: &raw::RawRt) -> Result<RtConfig, ConfigError> {
    let rt = RtConfig {
        period_us: r.period_us.unwrap_or(500),
        cpu: r.cpu.or(Some(1)),
        priority: r.priority.unwrap_or(80),
        require_realtime: r.require_realtime.unwrap_or(false),
        max_consecutive_overruns: r.max_consecutive_overruns.unwrap_or(10),
        lock_memory: r.lock_memory.unwrap_or(true),
        max_gap_ms: r.max_gap_ms.unwrap_or(20),
    };
    let bad = |k: &str, m: String| Err(src.error(&key(&["rt", k]), m));
    if !(MIN_PERIOD_US..=MAX_PERIOD_US).contains(&rt.period_us) {
        return bad(
            "period_us",
            format!(
                "must be {MIN_PERIOD_US}..={MAX_PERIOD_US} µs, got {}",
                rt.period_us
            ),
        );
    }
    if let Some(cpu) = rt.cpu
        && cpu > 8191
    {
        // Linux's largest NR_CPUS.
        return bad("cpu", format!("must be 0..=8191, got {cpu}"));
    }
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

fn validate_excite(src: &Source, e: &raw::RawExcite) -> Result<ExciteConfig, ConfigError> {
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

fn validate_live(src: &Source, l: &raw::RawLive) -> Result<LiveConfig, ConfigError> {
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

fn validate_log(src: &Source, l: &raw::RawLog, dir: &Path) -> Result<LogConfig, ConfigError> {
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
        compression: l.compression.clone().unwrap_or_else(|| "zstd".into()),
        flush_interval_ms: l.flush_interval_ms.unwrap_or(500),
        queue_capacity: l.queue_capacity.unwrap_or(8192),
        on_failure,
        rotate_minutes: l.rotate_minutes.unwrap_or(10),
    };
    if log.compression != "zstd" && log.compression != "none" {
        return bad(
            "compression",
            format!("must be \"zstd\" or \"none\", got \"{}\"", log.compression),
        );
    }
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
fn validate_p(src: &Source, at: &str, p: &[[f64; 4]; 4]) -> Result<Matrix4, ConfigError> {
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

fn validate_gains(src: &Source, g: &raw::RawGains) -> Result<Gains, ConfigError> {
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
        l: g.observer.l,
        l_throw: g.observer.l_throw,
        kappa0: Bootstrap {
            lambda: g.bootstrap.lambda,
        },
    })
}

fn validate_sets(src: &Source, s: &raw::RawSets) -> Result<Sets, ConfigError> {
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

fn validate_planner(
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

fn validate_throw(src: &Source, t: &raw::RawThrow) -> Result<ThrowConfig, ConfigError> {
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

/// One member of a schedule file as read: its key prefix, `u`, `x`, `k`.
type RawMemberRef<'a> = (
    Vec<String>,
    &'a Vec<f64>,
    Option<&'a Vec<[f64; 4]>>,
    Option<&'a Vec<[f64; 4]>>,
);

fn validate_schedule(
    src: &Source,
    s: &raw::RawSchedule,
    ts: f64,
    limit: f64,
    tracking: Tracking,
) -> Result<Vec<Schedule>, ConfigError> {
    if (s.period_s - ts).abs() > 1e-12 {
        return Err(src.error(
            &key(&["period_s"]),
            format!(
                "schedule step {} s is not the control period T_s = {ts} s (rt.period_us); record it again with `pendubot design throws --write`",
                s.period_s
            ),
        ));
    }
    // The members: `[[member]]` tables, or the single top-level recording of older files.
    let mut members: Vec<RawMemberRef<'_>> = Vec::new();
    match (&s.u, &s.member) {
        (Some(_), Some(_)) => {
            return Err(src.error(
                &key(&["member"]),
                "give either a top-level u (one recording) or [[member]] tables, not both".into(),
            ));
        }
        (Some(u), None) => members.push((Vec::new(), u, s.x.as_ref(), s.k.as_ref())),
        (None, Some(ms)) => {
            if s.x.is_some() || s.k.is_some() {
                return Err(src.error(
                    &key(&["x"]),
                    "top-level x and k belong to a top-level u; put them in the [[member]] tables"
                        .into(),
                ));
            }
            for (i, m) in ms.iter().enumerate() {
                members.push((
                    key(&["member", &i.to_string()]),
                    &m.u,
                    m.x.as_ref(),
                    m.k.as_ref(),
                ));
            }
        }
        (None, None) => {
            return Err(src.error(
                &key(&["u"]),
                "the schedule has no recording (u, or [[member]] tables)".into(),
            ));
        }
    }
    if members.is_empty() {
        return Err(src.error(&key(&["member"]), "the throw family is empty".into()));
    }
    let at = |prefix: &[String], rest: &[&str]| -> Vec<String> {
        prefix
            .iter()
            .cloned()
            .chain(rest.iter().map(|r| r.to_string()))
            .collect()
    };
    let mut out = Vec::with_capacity(members.len());
    for (prefix, u, x, k) in members {
        if u.is_empty() {
            return Err(src.error(&at(&prefix, &["u"]), "the schedule is empty".into()));
        }
        if u.len() as f64 * ts > MAX_SCHEDULE_S + 1e-9 {
            return Err(src.error(
                &at(&prefix, &["u"]),
                format!(
                    "{} samples is {:.1} s at T_s, longer than the {MAX_SCHEDULE_S} s allowed",
                    u.len(),
                    u.len() as f64 * ts
                ),
            ));
        }
        if let Some((i, v)) = u.iter().enumerate().find(|(_, v)| v.abs() > limit + 1e-9) {
            return Err(src.error(
                &at(&prefix, &["u", &i.to_string()]),
                format!("{v} N·m exceeds the torque limit {limit} N·m; design the throws again for this limit"),
            ));
        }
        let (xs, ks) = match (x, k) {
            (None, None) => {
                if tracking == Tracking::Tvlqr {
                    return Err(src.error(
                        &at(&prefix, &["x"]),
                        "an open-loop recording (no x* and K) cannot be tracked with throw.tracking = \"tvlqr\": record it again with `pendubot design throws --write`, or set throw.tracking = \"open-loop\"".into(),
                    ));
                }
                (Vec::new(), Vec::new())
            }
            (Some(_), None) | (None, Some(_)) => {
                let missing = if x.is_none() { "x" } else { "k" };
                return Err(src.error(
                    &at(&prefix, &[missing]),
                    "x* and K come together: both or neither".into(),
                ));
            }
            (Some(x), Some(k)) => {
                for (name, v) in [("x", x), ("k", k)] {
                    if v.len() != u.len() {
                        return Err(src.error(
                            &at(&prefix, &[name]),
                            format!(
                                "{} rows, but u has {} samples: one row of 4 per period",
                                v.len(),
                                u.len()
                            ),
                        ));
                    }
                }
                (
                    x.iter()
                        .map(|r| State::new(r[0], r[1], r[2], r[3]))
                        .collect(),
                    k.iter()
                        .map(|r| RowVector4::new(r[0], r[1], r[2], r[3]))
                        .collect(),
                )
            }
        };
        out.push(Schedule {
            u: u.clone(),
            x: xs,
            k: ks,
            ts: s.period_s,
        });
    }
    Ok(out)
}

/// Sets dotted keys in a TOML file, keeping everything else in it (comments, order, other
/// keys) as it was. Used by the `--write` options of the design tools.
pub fn update_file(path: &Path, updates: &[(&str, toml_edit::Item)]) -> Result<(), ConfigError> {
    let err = |key: Option<String>, m: String| ConfigError {
        file: path.display().to_string(),
        key,
        line: None,
        message: m,
    };
    let bytes = read_bounded(path, MAX_FILE_BYTES).map_err(|m| err(None, m))?;
    let text = String::from_utf8(bytes).map_err(|_| err(None, "not valid UTF-8".into()))?;
    let mut doc = text
        .parse::<toml_edit::DocumentMut>()
        .map_err(|e| err(None, format!("invalid TOML: {e}")))?;
    for (dotted, item) in updates {
        let parts: Vec<&str> = dotted.split('.').collect();
        let mut table: &mut dyn toml_edit::TableLike = doc.as_table_mut();
        for p in &parts[..parts.len() - 1] {
            if !table.contains_key(p) {
                table.insert(p, toml_edit::Item::Table(toml_edit::Table::new()));
            }
            table = table
                .get_mut(p)
                .and_then(toml_edit::Item::as_table_like_mut)
                .ok_or_else(|| err(Some(dotted.to_string()), format!("`{p}` is not a table")))?;
        }
        let last = parts[parts.len() - 1];
        match table.get_mut(last) {
            // Keep the key's decoration (comments around it) when replacing a value.
            Some(existing) if existing.is_value() && item.is_value() => {
                let decor = existing.as_value().map(|v| v.decor().clone());
                *existing = item.clone();
                if let (Some(d), Some(v)) = (decor, existing.as_value_mut()) {
                    *v.decor_mut() = d;
                }
            }
            _ => {
                table.insert(last, item.clone());
            }
        }
    }
    write_atomically(path, doc.to_string().as_bytes())
        .map_err(|e| err(None, format!("cannot write: {e}")))
}

/// Writes a file through a temporary sibling and a rename, so a crash never leaves half a file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp-write");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// A TOML array of floats, as a `toml_edit` item.
pub fn float_array(v: &[f64]) -> toml_edit::Item {
    let mut a = toml_edit::Array::new();
    for x in v {
        a.push(*x);
    }
    toml_edit::Item::Value(toml_edit::Value::Array(a))
}

/// A TOML array of float rows (a matrix), one row per line.
pub fn float_matrix<const C: usize>(rows: &[[f64; C]]) -> toml_edit::Item {
    let mut a = toml_edit::Array::new();
    for r in rows {
        let mut row = toml_edit::Array::new();
        for x in r {
            row.push(*x);
        }
        let mut v = toml_edit::Value::Array(row);
        v.decor_mut().set_prefix("\n  ");
        a.push_formatted(v);
    }
    a.set_trailing("\n");
    a.set_trailing_comma(true);
    toml_edit::Item::Value(toml_edit::Value::Array(a))
}

#[cfg(test)]
mod tests;

//! `pendubot commission --config BASE --out DIR`: a new rig in one command (issue 22). The
//! steps, in the one order of the manual workflow (docs/commissioning.md):
//!
//! 1. **wiring**: the zero offsets at rest and a bounded torque pulse ([`pendubot::wiring`]);
//! 2. **identify**: the excitation (`pendubot sim --mode excite`), then θ, Coulomb friction and
//!    the loop delay with their intervals (`pendubot identify`), written into `[plant]`; the
//!    throw design's box (`throw.design_box`) is sized from the intervals, never under ±10 %,
//!    and its friction (`throw.design_coulomb_nm`) set to the identified one, as is the friction
//!    κ_u compensates (`gains.lqr.coulomb_nm`);
//! 3. **design**: `design lqr`, `observer`, `basins`, `throws`, each `--write` (and `design lqr`
//!    once more after `observer`: κ_u's friction compensation depends on L);
//! 4. **validate**: `bench global`, `bench grid` (±5 and ±10 %) and, in full, the quick form of
//!    `bench robustness`, against the printed thresholds ([`GLOBAL_MIN`], [`GRID_MIN`]);
//! 5. **report**: a swing-up run and the plots, and `report.md`.
//!
//! Each step runs the same commands a lab runs by hand, in this process; their full output goes
//! to `DIR/commission/STEP.log` and the step prints one line. What each step produced and the
//! steps done are saved (`DIR/commission/state.json`) after each step, so `--resume` goes on
//! from the first step not done and `--from STEP` redoes from a step.
//!
//! On a hardware board the first two steps move the arm ([`crate::commission_rig`]): the
//! command says what it will do and waits for a typed `yes` (unless `--yes`), refuses while
//! another process (a `pendubotd`) holds the board's lock, holds that lock itself for the wiring
//! check, and runs the excitation as the daemon's `--mode excite` in this process, in real
//! time, with the board's life cycle (the amplifier enabled only while the arm is moved).

use crate::common::{ConfigArgs, Transcript, usage};
use crate::identify_cmd::{identify_log, write_plant};
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use pendubot::wiring::{Wired, WiringOptions, WiringReport, wiring_check};
use pendubot_boards::{self as boards, OpenedBoard, WithBoard};
use pendubot_config::{BoardKind, Config, ScheduleRequirement, update_file};
use pendubot_daq::DaqError;
use pendubot_daq::config::BoardSpec;
use pendubot_model::Equilibrium;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Validation: the share of `bench global`'s random starts that must end upright.
pub const GLOBAL_MIN: f64 = 1.0;
/// Validation: the share of the grid's runs (each θ of the true plant ±5 and ±10 %) that must.
pub const GRID_MIN: f64 = 0.95;
/// The throw design's box is never narrower than this (relative half-width on each θ).
pub const MIN_DESIGN_BOX: f64 = 0.10;
/// The shortest excitation commissioning runs, s (`excite.duration_s` when longer). With
/// Coulomb friction on joint 1 the viscous θ6 and the Coulomb term split joint 1's friction
/// between them: 15 s left θ6 4 % off (±9 %), 60 s within 2 % (docs/commissioning.md). A
/// `--quick` try keeps `excite.duration_s`.
pub const MIN_EXCITE_S: f64 = 60.0;

#[derive(Args, Debug)]
pub struct CommissionArgs {
    /// The base configuration (its [board], torque limit and weights; `--set` applies to every
    /// step, e.g. a hidden true plant `sim.plant.theta4=0.2`).
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The rig's configuration directory to write (must not exist, unless --resume or --from).
    #[arg(long)]
    pub out: PathBuf,
    /// Go on with an interrupted commissioning of --out from its first step not done.
    #[arg(long, conflicts_with = "from")]
    pub resume: bool,
    /// Redo --out from this step on.
    #[arg(long, value_enum)]
    pub from: Option<Step>,
    /// Random starts of the validation's `bench global` (≥ 200 for an acceptance).
    #[arg(long, default_value_t = 200, value_parser = crate::args::runs)]
    pub runs: usize,
    /// Random starts per cell of the validation's grid.
    #[arg(long, default_value_t = 10, value_parser = crate::args::runs)]
    pub grid_runs: usize,
    /// On a hardware board: go on without asking for the typed confirmation that the arm may
    /// move.
    #[arg(long)]
    pub yes: bool,
    /// Stop after this step (state saved; `--resume` goes on), e.g. `--until identify` to do the
    /// rig's steps now and the design later.
    #[arg(long, value_enum)]
    pub until: Option<Step>,
    /// A quick try: the throws' search shrunk (100 landing samples, 10 refine steps, 4 random
    /// plants, families of at most 2) and the validation too (20 starts, 2 per grid cell, no
    /// robustness). The result is never an acceptance.
    #[arg(long)]
    pub quick: bool,
}

/// A step of `commission`, in order.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Step {
    Wiring,
    Identify,
    Design,
    Validate,
    Report,
}

const STEPS: [Step; 5] = [
    Step::Wiring,
    Step::Identify,
    Step::Design,
    Step::Validate,
    Step::Report,
];

impl Step {
    pub fn name(self) -> &'static str {
        match self {
            Step::Wiring => "wiring",
            Step::Identify => "identify",
            Step::Design => "design",
            Step::Validate => "validate",
            Step::Report => "report",
        }
    }
}

/// What is saved after each step (`DIR/commission/state.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct State {
    /// The base configuration it started from.
    pub base: PathBuf,
    /// The `--set` overrides, applied to every step.
    pub set: Vec<String>,
    pub quick: bool,
    pub runs: usize,
    pub grid_runs: usize,
    /// The steps done, in order.
    pub done: Vec<Step>,
    /// Each step's one-line result.
    pub results: BTreeMap<Step, String>,
    /// Each step's wall time, s.
    pub seconds: BTreeMap<Step, f64>,
    /// Whether the validation passed its thresholds (None before it ran).
    pub accepted: Option<bool>,
}

/// The paths of a commissioning directory.
pub struct Dir {
    pub root: PathBuf,
}

impl Dir {
    pub fn main(&self) -> PathBuf {
        self.root.join("pendubot.toml")
    }
    pub fn data(&self, name: &str) -> PathBuf {
        self.root.join("commission").join(name)
    }
    pub fn figure(&self, name: &str) -> PathBuf {
        self.root.join("report").join(name)
    }
    fn state(&self) -> PathBuf {
        self.data("state.json")
    }
}

fn save(dir: &Dir, state: &State) -> Result<()> {
    let tmp = dir.data("state.json.tmp");
    std::fs::write(&tmp, serde_json::to_string_pretty(state)? + "\n")
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, dir.state()).with_context(|| format!("writing {}", dir.state().display()))
}

/// Prints a line of the command itself (never into a step's transcript).
fn say(line: &str) -> Result<()> {
    outln!("{line}");
    Ok(())
}

pub fn run(args: &CommissionArgs) -> Result<()> {
    let dir = Dir {
        root: args.out.clone(),
    };
    let mut state = if args.resume || args.from.is_some() {
        let text = std::fs::read_to_string(dir.state()).map_err(|e| {
            usage(format!(
                "{} is not a commissioning directory ({}: {e}); start one without --resume/--from",
                dir.root.display(),
                dir.state().display()
            ))
        })?;
        let mut s: State = serde_json::from_str(&text)
            .with_context(|| format!("reading {}", dir.state().display()))?;
        if let Some(from) = args.from {
            s.done.retain(|d| *d < from);
            s.results.retain(|d, _| *d < from);
            if from <= Step::Validate {
                s.accepted = None;
            }
        }
        let pending: Vec<Step> = STEPS
            .into_iter()
            .filter(|st| !s.done.contains(st) && args.until.is_none_or(|u| *st <= u))
            .collect();
        let c = load(&dir, &s, ScheduleRequirement::Ignored)?;
        crate::commission_rig::before_moving(&c, &pending, args.yes)?;
        s
    } else {
        start(args, &dir)?
    };
    let total = Instant::now();
    for (i, step) in STEPS.iter().enumerate() {
        if args.until.is_some_and(|u| *step > u) {
            say(&format!(
                "stopped after {} (--until); `--resume` goes on from {}",
                args.until.map_or("", |u| u.name()),
                step.name()
            ))?;
            return Ok(());
        }
        let tag = format!("[{}/{}] {}", i + 1, STEPS.len(), step.name());
        if state.done.contains(step) {
            let earlier = state.results.get(step).cloned().unwrap_or_default();
            say(&format!("{tag}: done earlier: {earlier}"))?;
            continue;
        }
        say(&format!(
            "{tag}… (output: {})",
            dir.data(&format!("{}.log", step.name())).display()
        ))?;
        let t0 = Instant::now();
        let result = {
            let _t = Transcript::to(&dir.data(&format!("{}.log", step.name())))?;
            run_step(*step, &dir, &mut state)
        };
        let line = result.with_context(|| format!("commission step {}", step.name()))?;
        let secs = t0.elapsed().as_secs_f64();
        say(&format!("{tag}: {line} ({secs:.0} s)"))?;
        state.results.insert(*step, line);
        state.seconds.insert(*step, secs);
        state.done.push(*step);
        save(&dir, &state)?;
    }
    say(&format!(
        "commissioned {} in {:.0} s this run; report: {}",
        dir.root.display(),
        total.elapsed().as_secs_f64(),
        dir.root.join("report.md").display()
    ))?;
    match state.accepted {
        Some(true) if !state.quick => Ok(()),
        Some(true) => {
            say("quick run: the thresholds held on the shrunk validation; not an acceptance")?;
            Ok(())
        }
        _ => Err(anyhow!(
            "the design was not accepted: see the validation in {}",
            dir.root.join("report.md").display()
        )),
    }
}

/// Checks the base and creates the directory with a copy of its configuration.
fn start(args: &CommissionArgs, dir: &Dir) -> Result<State> {
    if dir.root.exists() {
        return Err(usage(format!(
            "{} exists: give --resume to go on with it, --from STEP to redo a step, or a new --out",
            dir.root.display()
        )));
    }
    let base = &args.config.config;
    let text =
        std::fs::read_to_string(base).with_context(|| format!("reading {}", base.display()))?;
    let doc: toml::Table = toml::from_str(&text)
        .map_err(|e| usage(format!("{}: not a TOML configuration: {e}", base.display())))?;
    if !doc.contains_key("board") {
        return Err(usage(format!(
            "{}: no [board] table: commissioning needs the board (board.kind = \"sim\" tries it on the simulated board)",
            base.display()
        )));
    }
    let pending: Vec<Step> = STEPS
        .into_iter()
        .filter(|st| args.until.is_none_or(|u| *st <= u))
        .collect();
    if crate::commission_base::is_partial(&doc) {
        // Completed in the directory itself, which is removed again if it does not load or
        // the rig's steps are refused: a refused start leaves nothing.
        let made = (|| -> Result<()> {
            create_layout(dir)?;
            crate::commission_base::write_completed(base, &text, &dir.root)?;
            let config = ConfigArgs {
                config: dir.main(),
                set: args.config.set.clone(),
            }
            .load(ScheduleRequirement::Ignored)
            .map_err(|e| crate::commission_base::in_base(e, base, &text, &dir.main()))?;
            crate::commission_rig::before_moving(&config, &pending, args.yes)?;
            pin_layout(&config, dir)
        })();
        if let Err(e) = made {
            let _ = std::fs::remove_dir_all(&dir.root);
            return Err(e);
        }
    } else {
        let config = args.config.load(ScheduleRequirement::Ignored)?;
        crate::commission_rig::before_moving(&config, &pending, args.yes)?;
        create_layout(dir)?;
        copy_configuration(&config, base, dir)?;
        pin_layout(&config, dir)?;
    }
    let state = State {
        base: base.clone(),
        set: args.config.set.clone(),
        quick: args.quick,
        runs: args.runs,
        grid_runs: args.grid_runs,
        done: Vec::new(),
        results: BTreeMap::new(),
        seconds: BTreeMap::new(),
        accepted: None,
    };
    save(dir, &state)?;
    Ok(state)
}

/// The directories of a rig's configuration.
fn create_layout(dir: &Dir) -> Result<()> {
    std::fs::create_dir_all(dir.root.join("commission"))
        .and_then(|()| std::fs::create_dir_all(dir.root.join("report")))
        .and_then(|()| std::fs::create_dir_all(dir.root.join("schedules")))
        .with_context(|| format!("creating {}", dir.root.display()))
}

/// Copies the base's files into the standard layout of `dir`.
fn copy_configuration(config: &Config, base: &Path, dir: &Dir) -> Result<()> {
    let f = &config.files;
    let copies = [
        (base.to_path_buf(), "pendubot.toml"),
        (f.gains.clone(), "gains.toml"),
        (f.sets.clone(), "sets.toml"),
        (f.schedule_r_to_u.clone(), "schedules/r_to_u.toml"),
        (f.schedule_ur_to_r.clone(), "schedules/ur_to_r.toml"),
        (f.schedule_ru_to_r.clone(), "schedules/ru_to_r.toml"),
    ];
    for (from, to) in &copies {
        if from.exists() {
            std::fs::copy(from, dir.root.join(to)).with_context(|| {
                format!("copying {} into {}", from.display(), dir.root.display())
            })?;
        }
    }
    Ok(())
}

/// Points `DIR/pendubot.toml` at the standard layout's files and pins the simulated board's
/// true plant to the base's (so that writing the identified `[plant]` does not move it).
fn pin_layout(config: &Config, dir: &Dir) -> Result<()> {
    let names = [
        "theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta7",
    ];
    let plant = config.sim.plant.to_array();
    let mut items: Vec<(String, toml_edit::Item)> = vec![
        ("files.gains".into(), toml_edit::value("gains.toml")),
        ("files.sets".into(), toml_edit::value("sets.toml")),
        (
            "files.schedule_r_to_u".into(),
            toml_edit::value("schedules/r_to_u.toml"),
        ),
        (
            "files.schedule_ur_to_r".into(),
            toml_edit::value("schedules/ur_to_r.toml"),
        ),
        (
            "files.schedule_ru_to_r".into(),
            toml_edit::value("schedules/ru_to_r.toml"),
        ),
    ];
    for (n, x) in names.iter().zip(plant) {
        items.push((format!("sim.plant.{n}"), toml_edit::value(x)));
    }
    let items: Vec<(&str, toml_edit::Item)> =
        items.iter().map(|(k, v)| (k.as_str(), v.clone())).collect();
    update_file(&dir.main(), &items)?;
    Ok(())
}

/// `pendubot ARGS… --config DIR/pendubot.toml --set …` in this process.
pub fn pendubot(dir: &Dir, state: &State, args: &[&str]) -> Result<()> {
    let mut argv: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    argv.push("--config".into());
    argv.push(dir.main().display().to_string());
    for s in &state.set {
        argv.push("--set".into());
        argv.push(s.clone());
    }
    crate::run_args(&argv).with_context(|| format!("pendubot {}", args.join(" ")))
}

/// The rig's configuration as the steps see it (`DIR/pendubot.toml` with the recorded
/// overrides), its schedules not required.
pub fn load_rig(dir: &Dir, state: &State) -> Result<Config> {
    load(dir, state, ScheduleRequirement::Ignored)
}

fn load(dir: &Dir, state: &State, schedules: ScheduleRequirement) -> Result<Config> {
    ConfigArgs {
        config: dir.main(),
        set: state.set.clone(),
    }
    .load(schedules)
}

fn run_step(step: Step, dir: &Dir, state: &mut State) -> Result<String> {
    match step {
        Step::Wiring => wiring(dir, state),
        Step::Identify => identify(dir, state),
        Step::Design => design(dir, state),
        Step::Validate => {
            let (line, ok) = crate::commission_validate::validate(dir, state)?;
            state.accepted = Some(ok);
            Ok(line)
        }
        Step::Report => crate::commission_validate::report(dir, state),
    }
}

/// The wiring check on whichever board was opened.
struct CheckWiring {
    wired: Wired,
    opts: WiringOptions,
}

impl WithBoard for CheckWiring {
    type Output = Result<WiringReport, DaqError>;
    fn with<B: OpenedBoard>(self, mut board: B) -> Self::Output {
        wiring_check(&mut board, self.wired, &self.opts)
    }
}

fn wiring(dir: &Dir, state: &State) -> Result<String> {
    let c = load(dir, state, ScheduleRequirement::Ignored)?;
    let (wired, pace) = match &c.board {
        BoardSpec::Sim => (
            Wired {
                joint_sign: [1, 1],
                torque_to_volts: 1.0,
            },
            false,
        ),
        BoardSpec::QuanserHil { rig, .. } | BoardSpec::Comedi { rig, .. } => (
            Wired {
                joint_sign: [rig.joint1.sign, rig.joint2.sign],
                torque_to_volts: rig.motor.torque_to_volts,
            },
            true,
        ),
    };
    let opts = WiringOptions {
        pace,
        period: std::time::Duration::from_secs_f64(c.ts()),
        ..WiringOptions::default()
    };
    // Held while the board is open: a daemon started meanwhile refuses.
    let _lock = crate::commission_rig::lock_board(&c)?;
    let rep = boards::open(
        &c.board,
        &c.sim,
        c.ts(),
        Equilibrium::Rest.state(),
        Vec::new(),
        CheckWiring { wired, opts },
    )??;
    let moved = rep.moved_rad.unwrap_or_default();
    let json = serde_json::json!({
        "ok": rep.ok(),
        "rest_rad": rep.rest_rad,
        "moved_rad": rep.moved_rad,
        "max_excursion_rad": rep.max_excursion_rad,
        "pulse_nm": rep.pulse_nm,
        "findings": rep.findings.iter().map(ToString::to_string).collect::<Vec<_>>(),
    });
    std::fs::write(
        dir.data("wiring.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    if !rep.ok() {
        bail!(
            "the wiring is not as configured:\n  {}",
            rep.findings
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("\n  ")
        );
    }
    Ok(format!(
        "ok: at rest φ1 = {:.1}°, φ2 = {:.1}°; a {:.2} N·m pulse moved φ1 {:+.2}°, φ2 {:+.2}° as the signs say",
        rep.rest_rad[0].to_degrees(),
        rep.rest_rad[1].to_degrees(),
        rep.pulse_nm,
        moved[0].to_degrees(),
        moved[1].to_degrees()
    ))
}

fn identify(dir: &Dir, state: &State) -> Result<String> {
    let c = load(dir, state, ScheduleRequirement::Ignored)?;
    let log = dir.data("excite.mcap");
    if log.exists() {
        std::fs::remove_file(&log).with_context(|| format!("removing {}", log.display()))?;
    }
    // A quick try keeps the configured length; an acceptance needs the floor.
    let seconds = if state.quick {
        c.excite.duration_s
    } else {
        c.excite.duration_s.max(MIN_EXCITE_S)
    };
    if c.board.kind() == BoardKind::Sim {
        let duration = format!("{seconds}");
        let excite_duration = format!("excite.duration_s={seconds}");
        let log_arg = log.display().to_string();
        pendubot(
            dir,
            state,
            &[
                "sim",
                "--mode",
                "excite",
                "--duration",
                &duration,
                "--set",
                &excite_duration,
                "--log",
                &log_arg,
            ],
        )?;
    } else {
        crate::commission_rig::excite(dir, state, seconds, &log)?;
    }
    let (id, json) = identify_log(&log, false, true)?;
    check_identified(&id, &json, &log)?;
    std::fs::write(
        dir.data("identify.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    write_plant(&dir.main(), &id)?;
    let theta = id.theta.to_array();
    // The box scales θ1..θ5 (inertias and gravity); θ6, θ7 are viscous friction, which may be
    // near zero, where a relative interval says nothing.
    let widest = theta[..5]
        .iter()
        .zip(id.theta_ci95)
        .map(|(x, ci)| if *x > 0.0 { ci / x } else { f64::INFINITY })
        .fold(0.0, f64::max);
    let design_box = widest.clamp(MIN_DESIGN_BOX, 0.5);
    let mut coulomb = toml_edit::Array::new();
    for c in id.coulomb_nm {
        coulomb.push(c.max(0.0));
    }
    update_file(
        &dir.main(),
        &[
            ("throw.design_box", toml_edit::value(design_box)),
            (
                "throw.design_coulomb_nm",
                toml_edit::Item::Value(toml_edit::Value::Array(coulomb.clone())),
            ),
        ],
    )?;
    // κ_u's friction compensation is designed for the identified friction (`design lqr`).
    update_file(
        &dir.root.join("gains.toml"),
        &[(
            "lqr.coulomb_nm",
            toml_edit::Item::Value(toml_edit::Value::Array(coulomb)),
        )],
    )?;
    Ok(format!(
        "θ = [{}] (widest 95 % interval of θ1..θ5 ±{:.2} %), Coulomb {:.3} / {:.3} N·m, delay {:.2} ± {:.2} ms; design box ±{:.0} %",
        theta
            .iter()
            .map(|x| format!("{x:.5}"))
            .collect::<Vec<_>>()
            .join(", "),
        100.0 * widest,
        id.coulomb_nm[0],
        id.coulomb_nm[1],
        1e3 * id.delay_s,
        1e3 * id.delay_ci95_s,
        100.0 * design_box
    ))
}

/// The least motion, peak to peak, each joint must show in the excitation for its θ to count
/// as identified, rad.
pub const MIN_MOTION_RAD: f64 = 0.1;

/// Refuses an identification the excitation did not determine: a joint that barely moved, or a
/// θ1…θ5 the non-negativity constraint holds at zero, or an interval that is not finite. Nothing
/// is written then.
fn check_identified(
    id: &pendubot_identify::rig::RigIdentified,
    json: &serde_json::Value,
    log: &Path,
) -> Result<()> {
    let motion: Vec<f64> = (0..2)
        .map(|j| json["motion_rad"][j].as_f64().unwrap_or(0.0))
        .collect();
    if let Some(j) = motion.iter().position(|m| *m < MIN_MOTION_RAD) {
        bail!(
            "too little motion in the excitation {}: φ{} moved {:.2}° peak to peak, under the {:.1}° needed; nothing written (raise excite.u_min/u_max or excite.duration_s, and check that the amplifier is enabled and the motor connected)",
            log.display(),
            j + 1,
            motion[j].to_degrees(),
            MIN_MOTION_RAD.to_degrees()
        );
    }
    let names = ["θ1", "θ2", "θ3", "θ4", "θ5", "θ6", "θ7"];
    let undetermined: Vec<&str> = (0..5)
        .filter(|&j| id.at_bound[j] || !id.theta_ci95[j].is_finite())
        .map(|j| names[j])
        .collect();
    if !undetermined.is_empty() {
        bail!(
            "the excitation {} did not determine {} (held at zero by the fit, or no finite interval); nothing written (a longer or stronger excitation: excite.duration_s, excite.u_min/u_max)",
            log.display(),
            undetermined.join(", ")
        );
    }
    Ok(())
}

fn design(dir: &Dir, state: &State) -> Result<String> {
    pendubot(dir, state, &["design", "lqr", "--write"])?;
    pendubot(dir, state, &["design", "observer", "--write"])?;
    // Again: κ_u's friction compensation depends on the L just designed.
    pendubot(dir, state, &["design", "lqr", "--write"])?;
    pendubot(dir, state, &["design", "basins", "--write"])?;
    if state.quick {
        pendubot(
            dir,
            state,
            &[
                "design",
                "throws",
                "--write",
                "--samples",
                "100",
                "--refine-steps",
                "10",
                "--set",
                "throw.design_random_plants=4",
                "--set",
                "throw.design_family_max=2",
            ],
        )?;
    } else {
        pendubot(dir, state, &["design", "throws", "--write"])?;
    }
    let c = load(dir, state, ScheduleRequirement::Required)?;
    let p = c.hybrid_params()?;
    Ok(format!(
        "κ_u, κ_r, L, c_u = {:.3}, c_r = {:.3}, and the three throws written to {}",
        p.sets.c_u,
        p.sets.c_r,
        dir.root.display()
    ))
}

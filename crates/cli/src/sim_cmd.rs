//! `pendubot sim`: the hybrid controller (or the identification excitation) on the simulated
//! board, in virtual time or paced to the wall clock (`--realtime`). See docs/cli.md.

use crate::common::{ConfigArgs, usage, warn_flag_wins};
use crate::output::{OutWriter, Output, is_csv_name};
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use pendubot_config::{Config, ScheduleRequirement};
use pendubot_control::excitation::Excitation;
use pendubot_daq::Board;
use pendubot_daq::sim::{GaussianPulse, Pulse, Reset, Script, SimBoard};
use pendubot_log::live::{LiveOptions, LiveServer};
use pendubot_log::{Record, RingSink, Tap, WriterHandle};
use pendubot_model::{Equilibrium, State};
use pendubot_planner::NoPlans;
use pendubot_runner::sim::{
    ModeJson, SimOptions, SimRun, Summary, Throws, period_ns, random_state, run_on_sim_clock,
    simulate_with, state_fault,
};
use pendubot_runner::{Runtime, Stop};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SimMode {
    /// The hybrid throw-and-catch controller.
    Hybrid,
    /// The open-loop identification excitation of `[excite]` (default: u uniform in
    /// [−1, 1] N·m, each draw held 0.1 s, for 15 s).
    Excite,
}

#[derive(Args, Debug)]
pub struct SimArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Simulated duration, s (more than 0, at most 86400).
    #[arg(long, default_value_t = 30.0, value_parser = crate::args::duration_s)]
    pub duration: f64,
    /// Where the true plant starts: rest, upright, ur, ru or random (angles uniform on the
    /// circle, velocities uniform in ±5 rad/s, from --seed).
    #[arg(long, default_value = "rest", conflicts_with = "x0")]
    pub start: String,
    /// The initial state φ1,φ̇1,φ2,φ̇2 (rad, rad/s).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub x0: Option<Vec<f64>>,
    /// Seed of the random start and of the board's noise (overrides sim.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// A torque pulse T:JOINT:TORQUE:DURATION (s, 1|2, N·m, s); may be repeated.
    #[arg(
        long,
        value_name = "T:JOINT:TORQUE:DURATION",
        allow_hyphen_values = true
    )]
    pub disturb: Vec<String>,
    /// A Gaussian torque pulse T:JOINT:PEAK:SIGMA (s of the peak, 1|2, N·m, s); may be
    /// repeated.
    #[arg(long, value_name = "T:JOINT:PEAK:SIGMA", allow_hyphen_values = true)]
    pub gauss: Vec<String>,
    /// A scripted reset T:DURATION:PHI1:PHI2 (s, s, rad, rad): the simulator drives both joints
    /// to (PHI1, PHI2) and ignores the controller's command meanwhile; may be repeated.
    #[arg(long, value_name = "T:DURATION:PHI1:PHI2", allow_hyphen_values = true)]
    pub reset: Vec<String>,
    /// The law of the `--reset`s: `pd` (this project's, the default) or `icra2025` (the ICRA
    /// 2025 knock-down protocol's PID with gravity compensation at 500 Hz; its angle errors
    /// are not wrapped).
    #[arg(long, value_enum, default_value = "pd")]
    pub reset_law: ResetLawArg,
    /// Write the run to a new MCAP file (or CSV when the name ends in .csv); not `-`.
    #[arg(long, value_parser = crate::output::log_file)]
    pub log: Option<PathBuf>,
    /// Write the JSON summary to a file, or to stdout with `-`.
    #[arg(long, value_parser = crate::output::file_or_stdout)]
    pub summary: Option<Output>,
    /// Pace the simulation to the wall clock.
    #[arg(long)]
    pub realtime: bool,
    /// Serve the run live to Foxglove on `[live] bind` (needs --realtime; docs/foxglove.md);
    /// wins over `live.enabled = false`, with a warning.
    #[arg(long, requires = "realtime")]
    pub live: bool,
    /// hybrid (default) or excite.
    #[arg(long, value_enum, default_value_t = SimMode::Hybrid)]
    pub mode: SimMode,
}

/// The `/log` message of a simulation fault (the summary's `fault` says which).
pub const FAULT_MESSAGE: &str =
    "fault: the simulation ended early (non-finite or runaway state); output zeroed";

/// Parses `T:JOINT:TORQUE:DURATION`; a bad one is a usage error.
pub fn parse_pulse(s: &str) -> Result<Pulse> {
    s.parse::<Pulse>().map_err(|e| usage(e.to_string()))
}

/// Four finite numbers separated by `:`, for `flag`.
fn four_numbers(flag: &str, s: &str, form: &str) -> Result<[f64; 4]> {
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() != 4 {
        bail!("{flag} `{s}`: expected {form}");
    }
    let mut v = [0.0f64; 4];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .trim()
            .parse()
            .map_err(|_| anyhow!("{flag} `{s}`: `{p}` is not a number"))?;
        if !v[i].is_finite() {
            bail!("{flag} `{s}`: `{p}` must be finite");
        }
    }
    Ok(v)
}

/// Parses `T:JOINT:PEAK:SIGMA`.
pub fn parse_gauss(s: &str) -> Result<GaussianPulse> {
    let [t, joint, peak, sigma] =
        four_numbers("--gauss", s, "T:JOINT:PEAK:SIGMA, e.g. 1.2:1:-3.0:0.07")?;
    if joint != 1.0 && joint != 2.0 {
        bail!("--gauss `{s}`: joint must be 1 or 2");
    }
    if sigma <= 0.0 {
        bail!("--gauss `{s}`: SIGMA must be > 0");
    }
    Ok(GaussianPulse {
        t_center_s: t,
        joint: joint as u8,
        peak_nm: peak,
        sigma_s: sigma,
    })
}

/// Parses `T:DURATION:PHI1:PHI2`.
/// `--reset-law`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ResetLawArg {
    /// This project's PD shaped by the true plant.
    Pd,
    /// The ICRA 2025 knock-down protocol's PID.
    Icra2025,
}

pub fn parse_reset(s: &str) -> Result<Reset> {
    let [t, duration, phi1, phi2] =
        four_numbers("--reset", s, "T:DURATION:PHI1:PHI2, e.g. 4.1:0.2:2.5:-1.0")?;
    if t < 0.0 || duration <= 0.0 {
        bail!("--reset `{s}`: T must be >= 0 and DURATION > 0");
    }
    Ok(Reset {
        t_start_s: t,
        duration_s: duration,
        target: [phi1, phi2],
    })
}

/// The initial state from --start / --x0; a bad one is a usage error.
pub fn initial_state(args: &SimArgs, seed: u64) -> Result<State> {
    initial_state_inner(args, seed).map_err(|e| usage(format!("{e:#}")))
}

fn initial_state_inner(args: &SimArgs, seed: u64) -> Result<State> {
    if let Some(v) = &args.x0 {
        if v.len() != 4 || v.iter().any(|x| !x.is_finite()) {
            bail!("--x0 needs four finite numbers φ1,φ̇1,φ2,φ̇2");
        }
        return Ok(State::new(v[0], v[1], v[2], v[3]));
    }
    if args.start == "random" {
        let mut rng = fastrand::Rng::with_seed(seed);
        return Ok(random_state(&mut rng, 5.0));
    }
    Equilibrium::from_name(&args.start)
        .map(Equilibrium::state)
        .ok_or_else(|| {
            anyhow!(
                "--start `{}`: expected rest, upright, ur, ru or random",
                args.start
            )
        })
}

/// Where records go: an MCAP writer, a CSV file, or nowhere.
enum LogOut {
    None,
    Mcap {
        sink: RingSink,
        handle: WriterHandle,
    },
    Csv(OutWriter),
}

impl LogOut {
    /// Opens the log; an MCAP writer takes `tap` (the live view then follows the writer).
    fn open(path: Option<&Path>, config: &Config, tap: &mut Option<Tap>) -> Result<LogOut> {
        let Some(path) = path else {
            return Ok(LogOut::None);
        };
        if is_csv_name(path) {
            let mut w = Output::File(path.to_path_buf()).create()?;
            w.line(crate::log_cmd::CSV_HEADER)?;
            return Ok(LogOut::Csv(w));
        }
        // `--log` refused an existing file already; the writer creates it with `create_new`.
        let options = pendubot_log::WriterOptions {
            compression: config.log.compression,
            flush_interval: Duration::from_millis(config.log.flush_interval_ms),
            queue_capacity: config.log.queue_capacity,
            config_toml: config.resolved_toml.clone(),
            node_name: "pendubot sim".into(),
            tap: tap.take(),
            ..pendubot_log::WriterOptions::default()
        };
        let (handle, sink) = pendubot_log::spawn_writer(path, options)
            .with_context(|| format!("opening log {}", path.display()))?;
        Ok(LogOut::Mcap { sink, handle })
    }

    /// Hands a record over; off-line, a full queue waits for the writer rather than dropping.
    fn push(&mut self, r: Record) -> Result<()> {
        match self {
            LogOut::None => Ok(()),
            // The writer's own error (named file, cause) comes from `finish`.
            LogOut::Mcap { sink, handle } => sink.push_blocking(&r).map_err(|_| {
                anyhow!(
                    "writing {}: the log writer stopped",
                    handle.path().display()
                )
            }),
            LogOut::Csv(w) => {
                if let Record::State(s) = r {
                    w.line(&crate::log_cmd::csv_line(&s))?;
                }
                Ok(())
            }
        }
    }

    fn finish(self) -> Result<()> {
        match self {
            LogOut::None => Ok(()),
            LogOut::Csv(w) => w.finish(),
            LogOut::Mcap { sink, handle } => {
                drop(sink);
                let stats = handle.join().context("finishing the MCAP log")?;
                errln!(
                    "log: {} state, {} mode, {} timing messages, {} bytes",
                    stats.state,
                    stats.mode,
                    stats.timing,
                    stats.bytes
                );
                Ok(())
            }
        }
    }
}

pub fn run(args: &SimArgs) -> Result<()> {
    let required = match args.mode {
        SimMode::Hybrid => ScheduleRequirement::Required,
        SimMode::Excite => ScheduleRequirement::Optional,
    };
    let config = args.config.load(required)?;
    if let Some(note) = hardware_board_note(&config, args.mode, &args.config.config) {
        errln!("{note}");
    }
    if let Some(seed) = args.seed
        && seed != config.sim.seed
        && args.config.set_of("sim.seed").is_some()
    {
        warn_flag_wins(&format!("--seed {seed}"), "sim.seed", &args.config);
    }
    let seed = args.seed.unwrap_or(config.sim.seed);
    let x0 = initial_state(args, seed)?;
    let pulses = args
        .disturb
        .iter()
        .map(|s| parse_pulse(s))
        .collect::<Result<Vec<_>>>()?;
    let script = Script {
        gaussian_pulses: args
            .gauss
            .iter()
            .map(|s| parse_gauss(s).map_err(|e| usage(format!("{e:#}"))))
            .collect::<Result<_>>()?,
        resets: args
            .reset
            .iter()
            .map(|s| parse_reset(s).map_err(|e| usage(format!("{e:#}"))))
            .collect::<Result<_>>()?,
        reset_law: match args.reset_law {
            ResetLawArg::Pd => pendubot_daq::sim::ResetLaw::Pd,
            ResetLawArg::Icra2025 => {
                pendubot_daq::sim::ResetLaw::Pid(pendubot_daq::sim::PidReset::ICRA2025)
            }
        },
    };
    let mut settings = config.sim.clone();
    settings.seed = seed;
    if args.live && !config.live.enabled {
        // `live.enabled = false` is a deliberate choice (the default is true): say it is
        // overridden, wherever it was set.
        warn_flag_wins("--live", "live.enabled", &args.config);
    }
    let (live, mut tap) = if args.live {
        let opts = LiveOptions {
            bind: config.live.bind,
            state_rate_hz: config.live.state_rate_hz,
            ..LiveOptions::default()
        };
        let (server, tap) = LiveServer::start(opts)?;
        errln!(
            "Foxglove live view on ws://{} (docs/foxglove.md)",
            server.local_addr()
        );
        (Some(server), Some(tap))
    } else {
        (None, None)
    };
    let mut log = Out {
        kind: LogOut::open(args.log.as_deref(), &config, &mut tap)?,
        tap,
    };
    let ran = match args.mode {
        SimMode::Hybrid => run_hybrid(args, &config, settings, x0, pulses, &script, &mut log),
        SimMode::Excite => run_excite(args, &config, settings, x0, pulses, &script, &mut log),
    };
    let ran = ran.and_then(|summary| {
        if summary.fault.is_some() {
            // The log says why it ends early; it is finished (readable), never silently short.
            log.push(Record::Log(pendubot_log::LogEvent {
                t: summary.steps as f64 * config.ts(),
                level: pendubot_log::Level::Error,
                message: FAULT_MESSAGE,
                value: f64::NAN,
            }))?;
        }
        Ok(summary)
    });
    // The log is finished whatever the run's end: a writer that failed says why (its file and
    // cause), which says more than a push that found it gone.
    let finished = log.finish();
    if let Some(live) = live {
        live.stop();
    }
    finished?;
    let summary = ran?;
    let quiet = args.summary.as_ref().is_some_and(Output::is_stdout);
    report(args, &summary, quiet)?;
    match &summary.fault {
        Some(f) => bail!(
            "the simulation stopped on a fault after {:.3} s of {} s: {f}",
            summary.steps as f64 * config.ts(),
            args.duration
        ),
        None => Ok(()),
    }
}

/// The log, and the live view's tap when no MCAP writer carries it.
struct Out {
    kind: LogOut,
    tap: Option<Tap>,
}

impl Out {
    fn push(&mut self, r: Record) -> Result<()> {
        if let Some(tap) = self.tap.as_mut() {
            tap.offer(&r);
        }
        self.kind.push(r)
    }

    fn finish(self) -> Result<()> {
        self.kind.finish()
    }
}

/// The runtime's sink of a simulated run: every record to `out` (blocking is fine in a
/// simulation), the first error kept.
struct OutSink<'a> {
    out: &'a mut Out,
    error: Option<anyhow::Error>,
}

impl pendubot_log::LogSink for OutSink<'_> {
    fn push(&mut self, r: &Record) -> Result<(), pendubot_log::Dropped> {
        if self.error.is_none()
            && let Err(e) = self.out.push(*r)
        {
            self.error = Some(e);
        }
        Ok(())
    }
}

impl OutSink<'_> {
    fn result(self) -> Result<()> {
        self.error.map_or(Ok(()), Err)
    }
}

fn run_hybrid(
    args: &SimArgs,
    config: &Config,
    settings: pendubot_daq::sim::SimSettings,
    x0: State,
    pulses: Vec<Pulse>,
    script: &Script,
    log: &mut Out,
) -> Result<Summary> {
    let params = config.hybrid_params()?;
    let ts = params.ts;
    // The daemon's safety monitor, when `[safety]` configures one.
    let run = SimRun {
        x0,
        duration_s: args.duration,
        pulses,
        safety: config.safety,
    };
    let quiet = args.summary.as_ref().is_some_and(Output::is_stdout);
    let mut out_error = None;
    let opts = SimOptions {
        realtime: args.realtime,
        ..SimOptions::default()
    };
    let mut sink = OutSink {
        out: log,
        error: None,
    };
    let summary = simulate_with(
        params,
        settings,
        &run,
        script,
        opts,
        &mut sink,
        |period, _| {
            let Some(j) = period.out.jump else {
                return;
            };
            if quiet || out_error.is_some() {
                return;
            }
            let t = period.k as f64 * ts;
            if let Err(e) = crate::common::out_line(format_args!(
                "{t:8.3} s  q = {:>2}  p = {}  {:<24} ({})",
                j.to.q.value(),
                j.to.p,
                j.to.name(),
                j.reason.as_str()
            )) {
                out_error = Some(e);
            }
        },
    )?;
    sink.result()?;
    if let Some(e) = out_error {
        return Err(e);
    }
    Ok(summary)
}

fn report(args: &SimArgs, summary: &Summary, quiet: bool) -> Result<()> {
    if !quiet {
        outln!(
            "end at {:.1} s: {} (q = {}, p = {}){}; throws attempted {}, timed out {}; max |u| = {:.2} N·m",
            summary.duration_s,
            if summary.upright {
                "UPRIGHT"
            } else {
                "not upright"
            },
            summary.final_mode.q,
            summary.final_mode.p,
            summary
                .upright_since_s
                .map_or(String::new(), |t| format!(" since {t:.3} s")),
            summary.throws.attempted,
            summary.throws.timed_out,
            summary.max_abs_u
        );
    }
    if let Some(dest) = &args.summary {
        let json = serde_json::to_string_pretty(summary)? + "\n";
        dest.write_all(json.as_bytes())?;
    }
    Ok(())
}

/// What `sim` says when `[board]` names a hardware board: it runs the simulated board anyway,
/// and where the same run on the rig is.
fn hardware_board_note(config: &Config, mode: SimMode, path: &std::path::Path) -> Option<String> {
    let kind = match config.board.kind() {
        pendubot_config::BoardKind::Sim => return None,
        pendubot_config::BoardKind::QuanserHil => "quanser-hil",
        pendubot_config::BoardKind::Comedi => "comedi",
    };
    let on_rig = match mode {
        SimMode::Excite => {
            "the excitation on the rig runs in the daemon: `pendubotd --mode excite`"
        }
        SimMode::Hybrid => "the controller on the rig runs in the daemon: `pendubotd`",
    };
    Some(format!(
        "note: board.kind = \"{kind}\" in {}, but `pendubot sim` always runs the simulated board \
         ([sim]); {on_rig} --config {}",
        path.display(),
        path.display()
    ))
}

fn run_excite(
    args: &SimArgs,
    config: &Config,
    settings: pendubot_daq::sim::SimSettings,
    x0: State,
    pulses: Vec<Pulse>,
    script: &Script,
    log: &mut Out,
) -> Result<Summary> {
    let ts = config.ts();
    // `[excite]` of the configuration (the daemon's `--mode excite` reads the same table).
    let excitation_config = config.excitation_config(args.duration);
    let settings_seed = settings.seed;
    let excitation = Excitation::new(&excitation_config, settings.seed)
        .map_err(|e| anyhow!("excitation: {e}"))?;
    let board = SimBoard::new(settings, ts, x0, pulses)?.with_script(script.clone())?;
    // The daemon's excite period, on the simulated board.
    let law = config.excite_law(excitation, board.torque_limit_nm());
    let mut lp = pendubot_runner::ControlLoop::new(board, law);
    if let Some(mon) = config.safety_monitor()? {
        lp = lp.with_safety(mon);
    }
    let mut max_abs_u: f64 = 0.0;
    let mut fault = state_fault(&x0);
    let mut sink = OutSink {
        out: log,
        error: None,
    };
    let mut rt =
        Runtime::new(lp, NoPlans, &mut sink, period_ns(ts)).with_duration(Some(args.duration));
    if fault.is_none() {
        let result = run_on_sim_clock(&mut rt, args.realtime, |p, board| {
            max_abs_u = max_abs_u.max(p.out.u.abs());
            fault = state_fault(&board.true_state());
            if fault.is_some() {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        if let Stop::Fault(f) = &result.stop {
            fault = Some(format!("the control period failed: {f}"));
        }
    }
    let done = rt.periods();
    let board = rt.ctrl.board;
    sink.result()?;
    let x = pendubot_model::wrap_state(&board.true_state());
    if !args.summary.as_ref().is_some_and(Output::is_stdout) {
        outln!(
            "excitation: {:.1} s of u uniform in [{}, {}] N·m held {} s, max |u| = {max_abs_u:.3} N·m",
            excitation_config.duration_s,
            excitation_config.u_min,
            excitation_config.u_max,
            excitation_config.hold_s
        );
    }
    Ok(Summary {
        duration_s: args.duration,
        seed: settings_seed,
        x0: [x0[0], x0[1], x0[2], x0[3]],
        final_state: [x[0], x[1], x[2], x[3]],
        final_mode: ModeJson {
            q: pendubot_control::Mode::EXCITE.q.value(),
            p: pendubot_control::Mode::EXCITE.p,
        },
        upright: false,
        upright_since_s: None,
        transitions: Vec::new(),
        throws: Throws {
            attempted: 0,
            timed_out: 0,
        },
        max_abs_u,
        steps: done,
        fault,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_pulse_is_a_usage_error_that_quotes_it() {
        assert_eq!(parse_pulse("12:1:2.5:0.05").unwrap().joint, 1);
        let e = parse_pulse("1:3:1:1").unwrap_err();
        assert!(
            e.downcast_ref::<crate::common::UsageError>().is_some(),
            "{e}"
        );
        assert!(e.to_string().contains("1:3:1:1"), "{e}");
    }

    #[test]
    fn gaussian_pulses_and_resets_parse_and_bad_ones_say_why() {
        let g = parse_gauss("1.25:1:-3.5:0.07").unwrap();
        assert_eq!(
            (g.t_center_s, g.joint, g.peak_nm, g.sigma_s),
            (1.25, 1, -3.5, 0.07)
        );
        let r = parse_reset("4.1:0.2:2.5:-1").unwrap();
        assert_eq!(
            (r.t_start_s, r.duration_s, r.target),
            (4.1, 0.2, [2.5, -1.0])
        );
        for bad in ["1:3:1:0.1", "1:1:1", "1:1:1:0", "1:1:inf:0.1", "a:1:1:0.1"] {
            let e = parse_gauss(bad).unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("--gauss"), "{e}");
        }
        for bad in ["1:0:1:1", "-1:0.2:1:1", "1:0.2:1", "1:0.2:x:1"] {
            let e = parse_reset(bad).unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("--reset"), "{e}");
        }
    }
}

//! `pendubot bench global|robustness|knockdown`: the bench engine of `pendubot_runner::bench`
//! on the configured controller and simulated board, on every core, with a progress bar on
//! stderr, a short summary on stdout, the full report as JSON (`--json`, `-` for stdout: the
//! summary then goes to stderr) and a plot (`--plot`). Every argument is checked by clap
//! (`crate::args`, `crate::output`) before a run starts. See docs/cli.md for the JSON keys.

use crate::args;
use crate::common::{ConfigArgs, Lines, progress_bar, usage};
use crate::output::{self, Output};
use anyhow::Result;
use clap::{Args, Subcommand};
use pendubot::plot::bench as bench_plot;
use pendubot_config::{Config, ScheduleRequirement};
use pendubot_runner::bench::{self, Bench, Failure, Quantiles, shell_quote};
use pendubot_runner::sim::PlannerDriver;
use serde::Serialize;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options every bench shares.
#[derive(Args, Debug, Clone)]
pub struct CommonArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The bench's seed: run i uses seed·10⁶ + i.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads, 1…1024 (default: every core). Results do not depend on it.
    #[arg(long, value_parser = args::jobs)]
    pub jobs: Option<usize>,
    /// Write the full report (configuration, seeds, every case) as JSON; `-` for stdout (the
    /// summary then goes to stderr).
    #[arg(long, value_name = "FILE", value_parser = output::file_or_stdout)]
    pub json: Option<Output>,
    /// Draw the bench's plot to a PNG.
    #[arg(long, value_name = "FILE.png", value_parser = output::png_file)]
    pub plot: Option<PathBuf>,
    /// The planner driver: `virtual` (the planner in the loop's thread, its latency modelled;
    /// the default) or `thread` (the daemon's planner thread, in lockstep with the virtual
    /// clock: the daemon's own path, slower).
    #[arg(long, value_enum, default_value = "virtual")]
    pub planner_driver: DriverArg,
}

/// `--planner-driver`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DriverArg {
    /// The planner in virtual time, in the loop's thread.
    Virtual,
    /// The daemon's planner thread, in lockstep.
    Thread,
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Random starts: success rate, swing-up times, throws, failures.
    Global {
        #[command(flatten)]
        common: CommonArgs,
        /// Number of random starts, 1…10⁶.
        #[arg(long, default_value_t = 1000, value_parser = args::runs)]
        runs: usize,
        /// Simulated duration of each run, s (more than 0, at most 86400).
        #[arg(long, default_value_t = 30.0, value_parser = args::duration_s)]
        duration: f64,
    },
    /// The double-pendulum robustness criteria (model mismatch, noise, motor, delay,
    /// perturbations), each episode from rest for 10 s.
    Robustness {
        #[command(flatten)]
        common: CommonArgs,
        /// The protocol: `pendubot` (this project's criteria, the default) or `dfki-v2` (the
        /// double_pendulum robustness benchmark v2, point by point).
        #[arg(long, value_enum, default_value = "pendubot")]
        protocol: RobustnessProtocolArg,
        /// Values per criterion, 2…1000 (the benchmark's 21; fewer only for a quick check,
        /// whose scores are not comparable).
        #[arg(long, default_value_t = 21, value_parser = args::values)]
        values: usize,
        /// Runs per σ of the noise criteria (the benchmark's 10).
        #[arg(long, default_value_t = 10, value_parser = args::runs)]
        noise_runs: usize,
        /// Runs of the perturbation criterion (the benchmark's 50).
        #[arg(long, default_value_t = 50, value_parser = args::runs)]
        perturbation_runs: usize,
    },
    /// The per-parameter grid: each θi of the true plant alone scaled by each factor, random
    /// starts per cell, upright rate per cell (the design left nominal).
    Grid {
        #[command(flatten)]
        common: CommonArgs,
        /// Random starts per cell.
        #[arg(long, default_value_t = 20, value_parser = args::runs)]
        runs: usize,
        /// Simulated duration of each run, s (more than 0, at most 86400).
        #[arg(long, default_value_t = 30.0, value_parser = args::duration_s)]
        duration: f64,
        /// The scale factors, positive (default: 0.8, 0.85, 0.9, 0.95, 1.05, 1.1, 1.15, 1.2).
        #[arg(long, value_delimiter = ',', value_parser = args::scale)]
        scales: Vec<f64>,
        /// The θ indices to scale, 1…7 (default all).
        #[arg(long, value_delimiter = ',', value_parser = args::theta_index)]
        thetas: Vec<usize>,
    },
    /// 60 s episodes with 15 scripted resets to random angles: uptime score.
    Knockdown {
        #[command(flatten)]
        common: CommonArgs,
        /// The protocol: `pendubot` (resets by this project's PD, the default) or
        /// `icra2025-sim` (the ICRA 2025 global-policy protocol's PID resets).
        #[arg(long, value_enum, default_value = "pendubot")]
        protocol: KnockdownProtocolArg,
        /// Number of episodes, 1…10⁶.
        #[arg(long, default_value_t = 10, value_parser = args::runs)]
        runs: usize,
    },
    /// For the random starts of `bench global`: the shortest time to the upright catch set
    /// the torque limit allows (the planner's iLQR at a fixed horizon, bisected, checked by
    /// simulation), against the controller's own swing-up time.
    Limit {
        #[command(flatten)]
        common: CommonArgs,
        /// Number of random starts, 1…10⁶.
        #[arg(long, default_value_t = 200, value_parser = args::runs)]
        runs: usize,
        /// Simulated duration of the controller's run from each start, s.
        #[arg(long, default_value_t = 10.0, value_parser = args::duration_s)]
        duration: f64,
        /// The longest horizon the bound tries, s (0.05…10); a start not reachable within it
        /// is listed as unreachable.
        #[arg(long = "t-max", default_value_t = 2.0, value_parser = args::limit_horizon_s)]
        t_max: f64,
    },
}

/// `bench robustness --protocol`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RobustnessProtocolArg {
    /// This project's criteria (angle noise as the measurement noise).
    Pendubot,
    /// The double_pendulum robustness benchmark v2.
    #[value(name = "dfki-v2")]
    DfkiV2,
}

/// `bench knockdown --protocol`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum KnockdownProtocolArg {
    /// This project's resets.
    Pendubot,
    /// The ICRA 2025 global-policy protocol, simulated.
    #[value(name = "icra2025-sim")]
    Icra2025Sim,
}

/// The keys every report starts with.
#[derive(Debug, Serialize)]
struct Header<'a> {
    command: String,
    config_sha256: String,
    seed: u64,
    jobs: usize,
    wall_s: f64,
    /// The resolved configuration (all files, overrides applied).
    config: &'a str,
}

/// The loaded configuration, the engine's inputs, and where the summary lines go.
struct Prepared {
    config: Config,
    bench: Bench,
    lines: Lines,
}

/// Refuses a bench of more than [`args::MAX_RUNS`] runs in all (their seeds would repeat
/// those of the next bench seed): a usage error, before any run.
fn check_total(total: usize, what: &str) -> Result<()> {
    if total > args::MAX_RUNS {
        return Err(usage(format!(
            "{what} make {total} runs; at most {} (run i is seeded seed·10⁶ + i)",
            args::MAX_RUNS
        )));
    }
    Ok(())
}

fn prepare(common: &CommonArgs) -> Result<Prepared> {
    let config = common.config.load(ScheduleRequirement::Required)?;
    let params = config.hybrid_params()?;
    let mut prefix = format!(
        "pendubot sim --config {}",
        shell_quote(&common.config.config.display().to_string())
    );
    for s in &common.config.set {
        prefix.push_str(" --set ");
        prefix.push_str(&shell_quote(s));
    }
    let bench = Bench {
        params,
        sim: config.sim.clone(),
        jobs: common.jobs.unwrap_or_else(bench::available_jobs),
        command_prefix: prefix,
        driver: match common.planner_driver {
            DriverArg::Virtual => PlannerDriver::Virtual,
            DriverArg::Thread => PlannerDriver::Thread,
        },
    };
    let lines = match common.json {
        Some(Output::Stdout) => Lines::Stderr,
        _ => Lines::Stdout,
    };
    Ok(Prepared {
        config,
        bench,
        lines,
    })
}

/// The SHA-256 of the resolved configuration, hex.
pub fn config_sha256(config: &Config) -> String {
    let digest = Sha256::digest(config.resolved_toml.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

fn invocation() -> String {
    std::env::args()
        .map(|a| shell_quote(&a))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Writes `header` and `report` merged into one JSON object.
fn write_json(out: &Output, header: &Header, report: &impl Serialize) -> Result<()> {
    let mut v = serde_json::to_value(header)?;
    let r = serde_json::to_value(report)?;
    if let (Some(obj), serde_json::Value::Object(r)) = (v.as_object_mut(), r) {
        obj.extend(r);
    }
    let text = serde_json::to_string_pretty(&v)? + "\n";
    out.write_all(text.as_bytes())
}

fn fmt_q(q: &Quantiles) -> String {
    let f = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
    format!(
        "median {} s, p95 {} s, p99 {} s, max {} s",
        f(q.median),
        f(q.p95),
        f(q.p99),
        f(q.max)
    )
}

fn print_failures(lines: Lines, failures: &[Failure], what: &str) -> Result<()> {
    const SHOWN: usize = 10;
    if failures.is_empty() {
        return Ok(());
    }
    sayln!(lines, "{} {what} (reproduce with):", failures.len());
    for f in failures.iter().take(SHOWN) {
        sayln!(lines, "  {}", f.command);
    }
    if failures.len() > SHOWN {
        sayln!(
            lines,
            "  … and {} more (all in --json)",
            failures.len() - SHOWN
        );
    }
    Ok(())
}

pub fn run(command: &BenchCommand) -> Result<()> {
    match command {
        BenchCommand::Global {
            common,
            runs,
            duration,
        } => global(common, *runs, *duration),
        BenchCommand::Robustness {
            common,
            protocol,
            values,
            noise_runs,
            perturbation_runs,
        } => {
            let opts = bench::RobustnessOptions {
                seed: common.seed,
                values: *values,
                noise_runs: *noise_runs,
                perturbation_runs: *perturbation_runs,
            };
            match protocol {
                RobustnessProtocolArg::Pendubot => robustness(common, &opts),
                RobustnessProtocolArg::DfkiV2 => dfki_v2(common, &opts),
            }
        }
        BenchCommand::Knockdown {
            common,
            protocol,
            runs,
        } => {
            let protocol = match protocol {
                KnockdownProtocolArg::Pendubot => bench::KnockdownProtocol::Pendubot,
                KnockdownProtocolArg::Icra2025Sim => bench::KnockdownProtocol::Icra2025Sim,
            };
            knockdown(common, protocol, *runs)
        }
        BenchCommand::Limit {
            common,
            runs,
            duration,
            t_max,
        } => limit(common, *runs, *duration, *t_max),
        BenchCommand::Grid {
            common,
            runs,
            duration,
            scales,
            thetas,
        } => grid(common, *runs, *duration, scales, thetas),
    }
}

fn header<'a>(config: &'a Config, common: &CommonArgs, jobs: usize, wall_s: f64) -> Header<'a> {
    Header {
        command: invocation(),
        config_sha256: config_sha256(config),
        seed: common.seed,
        jobs,
        wall_s,
        config: &config.resolved_toml,
    }
}

fn global(common: &CommonArgs, runs: usize, duration: f64) -> Result<()> {
    let p = prepare(common)?;
    let pb = progress_bar(runs as u64, "global");
    let start = Instant::now();
    let opts = bench::GlobalOptions {
        runs,
        duration_s: duration,
        seed: common.seed,
    };
    let report = bench::global(&p.bench, &opts, &|n| pb.set_position(n as u64))?;
    let wall_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    sayln!(
        p.lines,
        "global: {}/{} upright ({:.1} %) in {:.1} s wall on {} jobs",
        report.succeeded,
        report.runs,
        100.0 * report.success_rate,
        wall_s,
        p.bench.jobs
    );
    sayln!(
        p.lines,
        "ended within 0.35 rad and 1 rad/s of upright (the double-pendulum benchmark's tolerance): {}/{}",
        report.ended_near_upright,
        report.runs
    );
    sayln!(
        p.lines,
        "upright_since_s: {}",
        fmt_q(&report.upright_since_s)
    );
    sayln!(
        p.lines,
        "throws: {} attempted, {} timed out",
        report.throws.attempted,
        report.throws.timed_out
    );
    print_failures(p.lines, &report.failures, "runs not upright")?;
    save(&p, common, wall_s, &report, |path| {
        bench_plot::global(path, &report)
    })
}

fn limit(common: &CommonArgs, runs: usize, duration: f64, t_max: f64) -> Result<()> {
    let p = prepare(common)?;
    let pb = progress_bar(runs as u64, "limit");
    let start = Instant::now();
    let opts = bench::LimitOptions {
        runs,
        seed: common.seed,
        duration_s: duration,
        t_max_s: t_max,
        ..bench::LimitOptions::default()
    };
    let report = bench::limit(&p.bench, &opts, &|n| pb.set_position(n as u64))?;
    let wall_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let f = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
    sayln!(
        p.lines,
        "limit: {} starts at {} N·m in {:.1} s wall on {} jobs",
        report.runs,
        report.torque_limit_nm,
        wall_s,
        p.bench.jobs
    );
    sayln!(p.lines, "bound (optimizer): {}", fmt_q(&report.bound_s));
    sayln!(p.lines, "ours (upright_since_s): {}", fmt_q(&report.ours_s));
    sayln!(
        p.lines,
        "ratio ours / bound: median {}, p95 {}, max {}",
        f(report.ratio.median),
        f(report.ratio.p95),
        f(report.ratio.max)
    );
    if let Some(w) = &report.worst {
        sayln!(
            p.lines,
            "worst start: seed {} ({}), bound {} s, ours {} s",
            w.seed,
            w.x0.map(|v| format!("{v:.2}")).join(", "),
            f(w.bound_s),
            f(w.ours_s)
        );
    }
    if !report.unreachable.is_empty() {
        sayln!(
            p.lines,
            "{} starts the optimizer found no way up from within {} s under the limit (not a number): seeds {:?}",
            report.unreachable.len(),
            opts.t_max_s,
            &report.unreachable[..report.unreachable.len().min(10)]
        );
    }
    print_failures(p.lines, &report.failures, "runs not upright")?;
    save(&p, common, wall_s, &report, |path| {
        bench_plot::limit(path, &report)
    })
}

fn robustness(common: &CommonArgs, opts: &bench::RobustnessOptions) -> Result<()> {
    check_total(
        opts.episodes(),
        "--values, --noise-runs and --perturbation-runs",
    )?;
    let p = prepare(common)?;
    let pb = progress_bar(opts.episodes() as u64, "robustness");
    let start = Instant::now();
    let report = bench::robustness(&p.bench, opts, &|n| pb.set_position(n as u64))?;
    let wall_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let c = &report.criteria;
    sayln!(
        p.lines,
        "robustness: overall {:.3} ({} episodes in {:.1} s wall on {} jobs)",
        report.overall,
        report.episodes,
        wall_s,
        p.bench.jobs
    );
    for (name, crit) in [
        ("model", &c.model),
        ("measurement_noise", &c.measurement_noise),
        ("torque_noise", &c.torque_noise),
        ("motor_response", &c.motor_response),
        ("delay", &c.delay),
        ("perturbation", &c.perturbation),
    ] {
        let passed = crit.cases.iter().filter(|c| c.success).count();
        sayln!(
            p.lines,
            "  {name:<18} {:.3}  ({passed}/{} cases)",
            crit.score,
            crit.cases.len()
        );
    }
    print_failures(p.lines, &report.failures, "episodes not near A_u at 10 s")?;
    save(&p, common, wall_s, &report, |path| {
        bench_plot::robustness(path, &report)
    })
}

fn dfki_v2(common: &CommonArgs, o: &bench::RobustnessOptions) -> Result<()> {
    let p = prepare(common)?;
    let opts = bench::DfkiV2Options {
        seed: o.seed,
        physical: p.config.sim_physical,
        values: o.values,
        noise_runs: o.noise_runs,
        perturbation_runs: o.perturbation_runs,
    };
    check_total(
        opts.episodes(),
        "--values, --noise-runs and --perturbation-runs",
    )?;
    if opts != bench::DfkiV2Options::standard(o.seed, opts.physical) {
        errln!("warning: a reduced grid: its scores are not comparable with the benchmark's");
    }
    let pb = progress_bar(opts.episodes() as u64, "robustness dfki-v2");
    let start = Instant::now();
    let report = bench::dfki_v2(&p.bench, &opts, &|n| pb.set_position(n as u64))?;
    let wall_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let c = &report.criteria;
    sayln!(
        p.lines,
        "robustness dfki-v2: overall {:.3} ({} episodes in {:.1} s wall on {} jobs; model criterion in its {} form)",
        report.overall,
        report.episodes,
        wall_s,
        p.bench.jobs,
        report.model_form
    );
    for (name, crit) in [
        ("model", &c.model),
        ("velocity_noise", &c.velocity_noise),
        ("torque_noise", &c.torque_noise),
        ("motor_response", &c.motor_response),
        ("delay", &c.delay),
        ("perturbation", &c.perturbation),
        ("angle_noise", &report.angle_noise),
    ] {
        let passed = crit.cases.iter().filter(|c| c.success).count();
        let extra = if name == "angle_noise" {
            "  (ours, outside the mean)"
        } else {
            ""
        };
        sayln!(
            p.lines,
            "  {name:<18} {:.3}  ({passed}/{} cases){extra}",
            crit.score,
            crit.cases.len()
        );
    }
    print_failures(p.lines, &report.failures, "episodes not near A_u at 10 s")?;
    save(&p, common, wall_s, &report, |path| {
        bench_plot::dfki_v2(path, &report)
    })
}

fn knockdown(common: &CommonArgs, protocol: bench::KnockdownProtocol, runs: usize) -> Result<()> {
    let p = prepare(common)?;
    // The "up" line: the true plant's link lengths when it is described physically, else the
    // scene's.
    let scene = pendubot_log::SceneOptions::default();
    let [l1_m, l2_m] = p
        .config
        .sim_physical
        .map_or([scene.link1_m, scene.link2_m], |ph| ph.length_m);
    let opts = bench::KnockdownOptions {
        runs,
        seed: common.seed,
        l1_m,
        l2_m,
        protocol,
    };
    let pb = progress_bar(runs as u64, "knockdown");
    let start = Instant::now();
    let report = bench::knockdown(&p.bench, &opts, &|n| pb.set_position(n as u64))?;
    let wall_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    sayln!(
        p.lines,
        "knockdown: score {:.3} (uptime {:.1} of 60 s per episode) over {} episodes in {:.1} s wall on {} jobs",
        report.score,
        report.uptime_s,
        report.runs,
        wall_s,
        p.bench.jobs
    );
    sayln!(
        p.lines,
        "swing-ups {}; recovery after a reset: {}; {} of {} resets not recovered from",
        report.swingups,
        fmt_q(&report.recovery_s),
        report.unrecovered,
        report.runs * bench::KNOCKDOWN_RESETS
    );
    sayln!(
        p.lines,
        "\"up\": tip above 0.9·(l1 + l2) with l1 = {} m, l2 = {} m ({}); protocol {}",
        opts.l1_m,
        opts.l2_m,
        if p.config.sim_physical.is_some() {
            "the true plant's"
        } else {
            "the scene's"
        },
        protocol.name()
    );
    print_failures(
        p.lines,
        &report.failures,
        "episodes with a reset not recovered from",
    )?;
    save(&p, common, wall_s, &report, |path| {
        let seed = report.episodes.first().map_or(0, |e| e.seed);
        let (episode, resets, trace) = bench::knockdown_trace(&p.bench, &opts, seed, 10)?;
        bench_plot::knockdown(path, &episode, &resets, &trace)
    })
}

fn grid(
    common: &CommonArgs,
    runs: usize,
    duration: f64,
    scales: &[f64],
    thetas: &[usize],
) -> Result<()> {
    let opts = pendubot_runner::grid::GridOptions {
        thetas: if thetas.is_empty() {
            (1..=7).collect()
        } else {
            thetas.to_vec()
        },
        scales: if scales.is_empty() {
            pendubot_runner::grid::SCALES.to_vec()
        } else {
            scales.to_vec()
        },
        runs_per_cell: runs,
        duration_s: duration,
        seed: common.seed,
    };
    let n = opts.thetas.len() * opts.scales.len() * runs;
    check_total(n, "--thetas × --scales × --runs")?;
    let p = prepare(common)?;
    // A scale that takes a θi out of the plant's range: a usage error, before any run.
    opts.check(&p.bench.sim.plant).map_err(usage)?;
    let pb = progress_bar(n as u64, "grid");
    let start = Instant::now();
    let report = pendubot_runner::grid::grid(&p.bench, &opts, &|k| pb.set_position(k as u64))?;
    let wall_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    p.lines.text(&report.markdown())?;
    sayln!(
        p.lines,
        "grid: {}/{} upright ({:.1} %) in {:.1} s wall on {} jobs",
        report.upright,
        report.runs,
        100.0 * report.rate,
        wall_s,
        p.bench.jobs
    );
    print_failures(p.lines, &report.failures, "runs not upright")?;
    save(&p, common, wall_s, &report, |path| {
        pendubot::plot::grid::heat_map(path, &report)
    })
}

/// Writes the report as JSON (`--json`) and draws its plot (`--plot`), as asked.
fn save(
    p: &Prepared,
    common: &CommonArgs,
    wall_s: f64,
    report: &impl Serialize,
    plot: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    if let Some(out) = &common.json {
        write_json(
            out,
            &header(&p.config, common, p.bench.jobs, wall_s),
            report,
        )?;
    }
    if let Some(path) = &common.plot {
        plot(path)?;
        errln!("wrote {}", path.display());
    }
    Ok(())
}

//! `pendubot bench global|robustness|knockdown`: the bench engine of `pendubot_runner::bench`
//! on the configured controller and simulated board, on every core, with a progress bar on
//! stderr, a short summary on stdout, the full report as JSON (`--json`) and a plot (`--plot`).
//! See docs/cli.md for the JSON keys.

use crate::common::{ConfigArgs, progress_bar};
use anyhow::{Context, Result, bail};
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
    /// Worker threads (default: every core). Results do not depend on it.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Write the full report (configuration, seeds, every case) as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Draw the bench's plot to a PNG.
    #[arg(long, value_name = "FILE.png")]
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
        /// Number of random starts.
        #[arg(long, default_value_t = 1000)]
        runs: usize,
        /// Simulated duration of each run, s.
        #[arg(long, default_value_t = 30.0)]
        duration: f64,
    },
    /// The double-pendulum robustness criteria (model mismatch, noise, motor, delay,
    /// perturbations), each episode from rest for 10 s.
    Robustness {
        #[command(flatten)]
        common: CommonArgs,
        /// Values per criterion (the benchmark's 21; fewer only for a quick check, whose
        /// scores are not comparable).
        #[arg(long, default_value_t = 21)]
        values: usize,
        /// Runs per σ of the noise criteria (the benchmark's 10).
        #[arg(long, default_value_t = 10)]
        noise_runs: usize,
        /// Runs of the perturbation criterion (the benchmark's 50).
        #[arg(long, default_value_t = 50)]
        perturbation_runs: usize,
    },
    /// The per-parameter grid: each θi of the true plant alone scaled by each factor, random
    /// starts per cell, upright rate per cell (the design left nominal).
    Grid {
        #[command(flatten)]
        common: CommonArgs,
        /// Random starts per cell.
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// Simulated duration of each run, s.
        #[arg(long, default_value_t = 30.0)]
        duration: f64,
        /// The scale factors (default: 0.8, 0.85, 0.9, 0.95, 1.05, 1.1, 1.15, 1.2).
        #[arg(long, value_delimiter = ',')]
        scales: Vec<f64>,
        /// The θ indices to scale, 1…7 (default all).
        #[arg(long, value_delimiter = ',')]
        thetas: Vec<usize>,
    },
    /// 60 s episodes with 15 scripted resets to random angles: uptime score.
    Knockdown {
        #[command(flatten)]
        common: CommonArgs,
        /// Number of episodes.
        #[arg(long, default_value_t = 10)]
        runs: usize,
    },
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

/// The loaded configuration and the engine's inputs.
struct Prepared {
    config: Config,
    bench: Bench,
}

fn prepare(common: &CommonArgs) -> Result<Prepared> {
    if common.jobs == Some(0) {
        bail!("--jobs must be at least 1");
    }
    for (flag, p) in [("--json", &common.json), ("--plot", &common.plot)] {
        if let Some(p) = p {
            let dir = p.parent().filter(|d| !d.as_os_str().is_empty());
            if let Some(d) = dir
                && !d.is_dir()
            {
                bail!(
                    "{flag} {}: folder {} does not exist",
                    p.display(),
                    d.display()
                );
            }
        }
    }
    if let Some(p) = &common.plot
        && p.extension().is_none_or(|e| e != "png")
    {
        bail!("--plot {}: the plot is a PNG (FILE.png)", p.display());
    }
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
    Ok(Prepared { config, bench })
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
fn write_json(path: &Path, header: &Header, report: &impl Serialize) -> Result<()> {
    let mut v = serde_json::to_value(header)?;
    let r = serde_json::to_value(report)?;
    if let (Some(obj), serde_json::Value::Object(r)) = (v.as_object_mut(), r) {
        obj.extend(r);
    }
    let text = serde_json::to_string_pretty(&v)? + "\n";
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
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

fn print_failures(failures: &[Failure], what: &str) -> Result<()> {
    const SHOWN: usize = 10;
    if failures.is_empty() {
        return Ok(());
    }
    outln!("{} {what} (reproduce with):", failures.len());
    for f in failures.iter().take(SHOWN) {
        outln!("  {}", f.command);
    }
    if failures.len() > SHOWN {
        outln!("  … and {} more (all in --json)", failures.len() - SHOWN);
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
            values,
            noise_runs,
            perturbation_runs,
        } => {
            if *values < 2 || *noise_runs == 0 || *perturbation_runs == 0 {
                bail!(
                    "--values must be at least 2, --noise-runs and --perturbation-runs at least 1"
                );
            }
            let opts = bench::RobustnessOptions {
                seed: common.seed,
                values: *values,
                noise_runs: *noise_runs,
                perturbation_runs: *perturbation_runs,
            };
            robustness(common, &opts)
        }
        BenchCommand::Knockdown { common, runs } => knockdown(common, *runs),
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
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    if !(duration > 0.0 && duration.is_finite()) {
        bail!("--duration must be a positive number of seconds, got {duration}");
    }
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
    outln!(
        "global: {}/{} upright ({:.1} %) in {:.1} s wall on {} jobs",
        report.succeeded,
        report.runs,
        100.0 * report.success_rate,
        wall_s,
        p.bench.jobs
    );
    outln!("upright_since_s: {}", fmt_q(&report.upright_since_s));
    outln!(
        "throws: {} attempted, {} timed out",
        report.throws.attempted,
        report.throws.timed_out
    );
    print_failures(&report.failures, "runs not upright")?;
    save(&p, common, wall_s, &report, |path| {
        bench_plot::global(path, &report)
    })
}

fn robustness(common: &CommonArgs, opts: &bench::RobustnessOptions) -> Result<()> {
    let p = prepare(common)?;
    let pb = progress_bar(opts.episodes() as u64, "robustness");
    let start = Instant::now();
    let report = bench::robustness(&p.bench, opts, &|n| pb.set_position(n as u64))?;
    let wall_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let c = &report.criteria;
    outln!(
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
        outln!(
            "  {name:<18} {:.3}  ({passed}/{} cases)",
            crit.score,
            crit.cases.len()
        );
    }
    print_failures(&report.failures, "episodes not near A_u at 10 s")?;
    save(&p, common, wall_s, &report, |path| {
        bench_plot::robustness(path, &report)
    })
}

fn knockdown(common: &CommonArgs, runs: usize) -> Result<()> {
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let p = prepare(common)?;
    let scene = pendubot_log::SceneOptions::default();
    let opts = bench::KnockdownOptions {
        runs,
        seed: common.seed,
        l1_m: scene.link1_m,
        l2_m: scene.link2_m,
    };
    let pb = progress_bar(runs as u64, "knockdown");
    let start = Instant::now();
    let report = bench::knockdown(&p.bench, &opts, &|n| pb.set_position(n as u64))?;
    let wall_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    outln!(
        "knockdown: score {:.3} (uptime {:.1} of 60 s per episode) over {} episodes in {:.1} s wall on {} jobs",
        report.score,
        report.uptime_s,
        report.runs,
        wall_s,
        p.bench.jobs
    );
    outln!(
        "swing-ups {}; recovery after a reset: {}; {} of {} resets not recovered from",
        report.swingups,
        fmt_q(&report.recovery_s),
        report.unrecovered,
        report.runs * bench::KNOCKDOWN_RESETS
    );
    outln!(
        "\"up\": tip above 0.9·(l1 + l2) with the scene's l1 = {} m, l2 = {} m",
        opts.l1_m,
        opts.l2_m
    );
    print_failures(&report.failures, "episodes with a reset not recovered from")?;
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
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    if !(duration > 0.0 && duration.is_finite()) {
        bail!("--duration must be a positive number of seconds, got {duration}");
    }
    if let Some(s) = scales.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        bail!("--scales: {s} is not a positive factor");
    }
    if let Some(t) = thetas.iter().find(|t| !(1..=7).contains(*t)) {
        bail!("--thetas: {t} is not a θ index 1…7");
    }
    let p = prepare(common)?;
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
    let pb = progress_bar(n as u64, "grid");
    let start = Instant::now();
    let report = pendubot_runner::grid::grid(&p.bench, &opts, &|k| pb.set_position(k as u64))?;
    let wall_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    {
        use std::io::Write;
        std::io::stdout()
            .write_all(report.markdown().as_bytes())
            .map_err(|e| anyhow::Error::new(crate::common::StdoutError(e)))?;
    }
    outln!(
        "grid: {}/{} upright ({:.1} %) in {:.1} s wall on {} jobs",
        report.upright,
        report.runs,
        100.0 * report.rate,
        wall_s,
        p.bench.jobs
    );
    print_failures(&report.failures, "runs not upright")?;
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
    if let Some(path) = &common.json {
        write_json(
            path,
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

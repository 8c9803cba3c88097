//! `pendubot`: the command line around the controller. The binary is glue: it parses, loads
//! and validates the configuration, calls the library crates, prints, and maps errors to an
//! exit code: 0 success (also when a reader of stdout closed it early: `| head`), 1 run-time
//! failure (including a simulation fault and a write error), 2 bad usage or configuration,
//! 3 the environment refused (a board that does not open). See docs/cli.md.

#[macro_use]
mod common;
mod args;
mod bench_cmd;
mod board_cmd;
mod commission_base;
mod commission_cmd;
mod commission_plots;
mod commission_rig;
mod commission_validate;
mod ctl_cmd;
mod design_cmd;
mod design_files;
mod design_throws_cl;
mod identify_cmd;
mod log_cmd;
mod log_dir;
mod model_cmd;
mod output;
mod plot_cmd;
mod sim_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "pendubot",
    version,
    about = "Simulate, design, identify and inspect the hybrid pendubot controller"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the hybrid controller (or the identification excitation) on the simulated board.
    Sim(sim_cmd::SimArgs),
    /// The plant model: linearizations at the equilibria.
    Model {
        #[command(subcommand)]
        command: model_cmd::ModelCommand,
    },
    /// Design tools: LQR gains, throws, basin estimates.
    Design {
        #[command(subcommand)]
        command: design_cmd::DesignCommand,
    },
    /// Identify θ1..θ7 from the log of an excitation run (section III-A).
    Identify(identify_cmd::IdentifyArgs),
    /// Plot φ1, φ2 and q over time to a PNG, like the paper's Figure 4.
    Plot(plot_cmd::PlotArgs),
    /// The configured DAQ board: what is wired (`board check`), the encoder zero offsets
    /// (`board calibrate-zero`).
    Board {
        #[command(subcommand)]
        command: board_cmd::BoardCommand,
    },
    /// Benchmarks on the simulated board, on every core: global (random starts), robustness
    /// (the double-pendulum criteria), knockdown (scripted resets).
    Bench {
        #[command(subcommand)]
        command: bench_cmd::BenchCommand,
    },
    /// Inspect a log: info, export.
    Log {
        #[command(subcommand)]
        command: log_cmd::LogCommand,
    },
    /// A new rig in one command: wiring check, excitation and identification, design, validation
    /// in simulation, and the rig's configuration with a report (docs/commissioning.md).
    Commission(commission_cmd::CommissionArgs),
    /// Operate the running daemon over its control socket: status, arm, disarm, swing-up,
    /// hold, excite, stop, reset, get KEY, set KEY=VALUE.
    Ctl(ctl_cmd::CtlArgs),
}

fn run(command: &Command) -> anyhow::Result<()> {
    match command {
        Command::Sim(a) => sim_cmd::run(a),
        Command::Model { command } => model_cmd::run(command),
        Command::Design { command } => design_cmd::run(command),
        Command::Identify(a) => identify_cmd::run(a),
        Command::Plot(a) => plot_cmd::run(a),
        Command::Log { command } => log_cmd::run(command),
        Command::Board { command } => board_cmd::run(command),
        Command::Bench { command } => bench_cmd::run(command),
        Command::Commission(a) => commission_cmd::run(a),
        Command::Ctl(a) => ctl_cmd::run(a),
    }
}

/// Runs `pendubot ARGS…` in this process (what `commission` does for each of its steps: the
/// same commands a lab runs by hand).
fn run_args<S: AsRef<str>>(args: &[S]) -> anyhow::Result<()> {
    let argv = std::iter::once("pendubot").chain(args.iter().map(AsRef::as_ref));
    let cli = Cli::try_parse_from(argv).map_err(|e| common::usage(e.to_string()))?;
    run(&cli.command)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = run(&cli.command);
    let result = result.and_then(|()| {
        use std::io::Write;
        std::io::stdout()
            .flush()
            .map_err(|e| anyhow::Error::new(common::StdoutError(e)))
    });
    ExitCode::from(exit_code(result))
}

/// The exit code of a command's result, its error printed on stderr (never panicking).
fn exit_code(result: anyhow::Result<()>) -> u8 {
    let Err(e) = result else { return 0 };
    if common::is_broken_pipe(&e) {
        // The reader went away (`| head`, also through `/dev/stdout`): a normal end, quietly.
        return 0;
    }
    errln!("error: {}", common::error_text(&e));
    if e.downcast_ref::<pendubot_config::ConfigError>().is_some()
        || e.downcast_ref::<common::UsageError>().is_some()
    {
        2
    } else if e.downcast_ref::<common::Refused>().is_some() {
        3
    } else {
        1
    }
}

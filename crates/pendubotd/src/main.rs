//! `pendubotd`: install the signal handling (first, so no signal takes its default action),
//! fix malloc's thresholds, parse the command line, set up tracing to stderr (the journal), run.

use clap::Parser;

fn main() {
    if let Err(e) = pendubotd::signals::install() {
        pendubotd::print_err(format_args!(
            "pendubotd: refusing to start: cannot install signal handlers: {e}"
        ));
        std::process::exit(pendubotd::EXIT_START);
    }
    // Before anything large is allocated (the configuration, the schedules).
    pendubotd::fix_malloc_thresholds();
    tracing_subscriber::fmt()
        // A full or closed stderr loses the line but never panics (tracing ignores write
        // errors).
        .with_writer(std::io::stderr)
        // Nor fall back to `eprintln!` (which panics) when stderr fails.
        .log_internal_errors(false)
        // Plain text in the journal, colours only on a terminal.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    let args = pendubotd::Args::parse();
    std::process::exit(pendubotd::main_with(args));
}

//! `pendubotd`: block the signals it handles before anything else runs (a pre-main
//! constructor), install their handlers first in `main`, fix malloc's thresholds, set up the
//! journal (tracing to stderr), parse the command line, run.

use clap::Parser;

/// The program's first code: the dynamic loader calls `.preinit_array` entries right after
/// relocating the program, before the shared libraries' constructors and Rust's runtime
/// start-up, so from here on a signal stays pending until `main` has installed its handler
/// (`pendubotd::signals`).
#[used]
#[unsafe(link_section = ".preinit_array")]
static BLOCK_SIGNALS_FIRST: extern "C" fn() = block_signals_first;

extern "C" fn block_signals_first() {
    pendubotd::signals::block();
}

fn main() {
    if let Err(e) = pendubotd::signals::install() {
        pendubotd::print_err(format_args!(
            "pendubotd: refusing to start: cannot install signal handlers: {e}"
        ));
        std::process::exit(pendubotd::EXIT_START);
    }
    // Before anything large is allocated (the configuration, the schedules).
    pendubotd::fix_malloc_thresholds();
    pendubotd::journal::init();
    let args = pendubotd::Args::parse();
    std::process::exit(pendubotd::main_with(args));
}

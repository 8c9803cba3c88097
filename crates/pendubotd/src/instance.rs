//! One daemon per rig and per log directory: exclusive `flock(2)` locks taken before the board
//! is opened, held (by the open files) until the process exits.
//!
//! * `<log.dir>/.pendubotd.lock`: two daemons writing one directory;
//! * for a hardware board, the board lock ([`pendubot_boards::lock`], shared with `pendubot
//!   commission`, which holds it while it drives the board): two daemons, or a daemon and a
//!   commissioning, driving one board. Where it is taken, and the checks on a lock file (no
//!   symbolic link, one link, owned by the daemon's user), are that module's.
//!
//! The holder writes its pid into the file, so the refusal names it. A refused lock is exit 3.

use pendubot_config::Config;

pub use pendubot_boards::lock::{InstanceLock, board_lock_dir, board_lock_paths, lock, lock_board};

/// The board's name for its lock file, or `None` for the simulated board (nothing to share).
pub fn board_lock_name(cfg: &Config) -> Option<String> {
    pendubot_boards::lock::board_lock_name(&cfg.board)
}

/// Takes the log-directory lock and, for a hardware board, the board locks
/// ([`board_lock_paths`]).
pub fn lock_for(cfg: &Config) -> Result<Vec<InstanceLock>, String> {
    let mut held = vec![lock(
        &cfg.log.dir.join(".pendubotd.lock"),
        &format!("the log directory {}", cfg.log.dir.display()),
    )?];
    held.extend(pendubot_boards::lock::lock_board_of(&cfg.board)?);
    Ok(held)
}

//! One daemon per rig and per log directory: exclusive `flock(2)` locks taken before the board
//! is opened, held (by the open files) until the process exits — the kernel drops them even on
//! SIGKILL, so a stale lock file never blocks a restart.
//!
//! * `<log.dir>/.pendubotd.lock`: two daemons writing one directory;
//! * for a hardware board, `/run/lock/pendubotd-<board>.lock` (or the temporary directory when
//!   `/run/lock` is missing), named after the board (`quanser-hil-<card_type>-<card_id>`,
//!   `comedi-<device>`): two daemons driving one board from different configurations.
//!
//! The holder writes its pid into the file, so the refusal names it.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

use pendubot_config::{BoardSpec, Config};

/// A held lock; dropping it releases the lock.
#[derive(Debug)]
pub struct InstanceLock {
    _file: File,
    /// The lock file.
    pub path: PathBuf,
}

/// Takes an exclusive lock on `path`, writing this process's pid into it; an error naming the
/// holder's pid if another process holds it.
pub fn lock(path: &Path, what: &str) -> Result<InstanceLock, String> {
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| {
            format!(
                "refusing to start: cannot open the lock file {}: {e}",
                path.display()
            )
        })?;
    // SAFETY: flock on a file descriptor we own; no memory is passed.
    let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if r != 0 {
        let err = std::io::Error::last_os_error();
        if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            let holder = text.trim();
            let holder = if holder.is_empty() { "unknown" } else { holder };
            return Err(format!(
                "refusing to start: another pendubotd (pid {holder}) is running on {what} (lock {})",
                path.display()
            ));
        }
        return Err(format!(
            "refusing to start: cannot lock {}: {err}",
            path.display()
        ));
    }
    let _ = file.set_len(0);
    let _ = file.rewind();
    let _ = writeln!(file, "{}", std::process::id());
    let _ = file.flush();
    Ok(InstanceLock {
        _file: file,
        path: path.to_path_buf(),
    })
}

/// A file-name-safe form of `s`.
fn sanitize(s: &str) -> String {
    s.trim_start_matches('/')
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// The board's name for its lock file, or `None` for the simulated board (nothing to share).
pub fn board_lock_name(cfg: &Config) -> Option<String> {
    match &cfg.board {
        BoardSpec::Sim => None,
        BoardSpec::QuanserHil { hil, .. } => Some(format!(
            "quanser-hil-{}-{}",
            sanitize(&hil.card_type),
            sanitize(&hil.card_id)
        )),
        BoardSpec::Comedi { comedi, .. } => Some(format!("comedi-{}", sanitize(&comedi.device))),
    }
}

/// Where board locks live: `/run/lock` when it exists, else the temporary directory.
pub fn board_lock_dir() -> PathBuf {
    let run = Path::new("/run/lock");
    if run.is_dir() {
        run.to_path_buf()
    } else {
        std::env::temp_dir()
    }
}

/// Takes the log-directory lock and, for a hardware board, the board lock.
pub fn lock_for(cfg: &Config) -> Result<Vec<InstanceLock>, String> {
    let mut held = vec![lock(
        &cfg.log.dir.join(".pendubotd.lock"),
        &format!("the log directory {}", cfg.log.dir.display()),
    )?];
    if let Some(name) = board_lock_name(cfg) {
        let path = board_lock_dir().join(format!("pendubotd-{name}.lock"));
        held.push(lock(&path, &format!("the board {name}"))?);
    }
    Ok(held)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_one_file_is_refused_naming_the_holder() {
        // Regression (issue 13, row 18): two daemons on one log dir both ran. flock locks are
        // per open file description, so a second open in this process conflicts like a second
        // process would.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.lock");
        let first = lock(&p, "the test").unwrap();
        let err = lock(&p, "the test").unwrap_err();
        assert!(
            err.contains(&format!("pid {}", std::process::id())),
            "{err}"
        );
        drop(first);
        lock(&p, "the test").unwrap();
    }

    #[test]
    fn board_names_are_file_name_safe() {
        assert_eq!(sanitize("/dev/comedi0"), "dev-comedi0");
        assert_eq!(sanitize("q8 usb"), "q8-usb");
    }
}

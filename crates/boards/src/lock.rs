//! Exclusive `flock(2)` locks on a board (and on the daemon's log directory), taken before the
//! board is opened and held (by the open files) until dropped or the process exits — the
//! kernel drops them even on SIGKILL, so a stale lock file never blocks a restart. Shared by
//! `pendubotd` and `pendubot commission`: while one drives a hardware board, the other refuses.
//!
//! * for a hardware board, `pendubotd-<board>.lock` named after the board
//!   (`quanser-hil-<card_type>-<card_id>`, `comedi-<device>`): two processes driving one board
//!   from different configurations. It is taken in the service's runtime directory
//!   (`$RUNTIME_DIRECTORY`, systemd's `RuntimeDirectory=pendubot`: `/run/pendubot`, writable
//!   under `ProtectSystem=strict`, where `/run/lock` is not), else in `/run/pendubot` when it
//!   exists and is writable (a by-hand run beside the service), else in `/run/lock`, else in
//!   the temporary directory ([`board_lock_dir`]). The other two of `/run/pendubot` and
//!   `/run/lock` are honoured too ([`board_lock_paths`]): where writable the lock is taken there
//!   as well, where not (the service's read-only `/run/lock`) an existing lock file is opened
//!   read-only and locked, so a by-hand run and the service exclude each other whichever
//!   started first.
//!
//! The holder writes its pid into the file, so the refusal names it.
//!
//! A lock file is opened without following a symbolic link (`O_NOFOLLOW`, and `O_CLOEXEC` so
//! no child inherits it) and must be a regular file with one link, owned by the process's user:
//! `/run/lock` is writable by every user, and a daemon run as root that followed a planted
//! symbolic or hard link would overwrite the file it points to with its pid. Anything else is
//! refused naming the path. Any future file created in a shared place (the daemon's control
//! socket) must follow the same rule.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

use pendubot_daq::config::BoardSpec;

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
    let mut held = flock_or_refuse(open_lock_file(path)?, path, what)?;
    let file = &mut held._file;
    let _ = file.set_len(0);
    let _ = file.rewind();
    let _ = writeln!(file, "{}", std::process::id());
    let _ = file.flush();
    Ok(held)
}

/// This process's effective user id.
fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

/// Opens (creating it, mode 0644, if missing) the lock file `path` without following a
/// symbolic link, and checks that it is a regular file with one link owned by this process's
/// user (see the module docs); the refusal names the path and what is wrong with it.
fn open_lock_file(path: &Path) -> Result<File, String> {
    let refuse = |why: String| {
        format!(
            "refusing to start: the lock file {} {why}; a lock file must be a regular file \
             with one link owned by uid {} (remove it, and find out who made it)",
            path.display(),
            euid()
        )
    };
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o644)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(path)
        .map_err(|e| match e.raw_os_error() {
            // O_NOFOLLOW on a symbolic link (Linux: ELOOP; some systems: EMLINK).
            Some(libc::ELOOP | libc::EMLINK) => refuse("is a symbolic link".into()),
            _ => format!(
                "refusing to start: cannot open the lock file {}: {e}",
                path.display()
            ),
        })?;
    // Checked on the open file (fstat), so nothing can be swapped in between.
    let meta = file.metadata().map_err(|e| {
        format!(
            "refusing to start: cannot inspect the lock file {}: {e}",
            path.display()
        )
    })?;
    if !meta.file_type().is_file() {
        return Err(refuse("is not a regular file".into()));
    }
    if meta.uid() != euid() {
        return Err(refuse(format!("is owned by uid {}", meta.uid())));
    }
    if meta.nlink() != 1 {
        return Err(refuse(format!(
            "has {} hard links (another name points at the same file)",
            meta.nlink()
        )));
    }
    Ok(file)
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
pub fn board_lock_name(spec: &BoardSpec) -> Option<String> {
    match spec {
        BoardSpec::Sim => None,
        BoardSpec::QuanserHil { hil, .. } => Some(format!(
            "quanser-hil-{}-{}",
            sanitize(&hil.card_type),
            sanitize(&hil.card_id)
        )),
        BoardSpec::Comedi { comedi, .. } => Some(format!("comedi-{}", sanitize(&comedi.device))),
    }
}

/// The runtime directory systemd gives the service, and the one a by-hand run shares with it.
const RUN_PENDUBOT: &str = "/run/pendubot";
/// The machine's lock directory.
const RUN_LOCK: &str = "/run/lock";

/// Whether this process may create files in `dir` (false on a read-only mount).
fn writable(dir: &Path) -> bool {
    use std::os::unix::ffi::OsStrExt;
    let Ok(c) = std::ffi::CString::new(dir.as_os_str().as_bytes()) else {
        return false;
    };
    // SAFETY: access(2) on a NUL-terminated path we own.
    dir.is_dir() && unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } == 0
}

/// Where board locks are created (see the module docs): `$RUNTIME_DIRECTORY`, else
/// `/run/pendubot` if writable, else `/run/lock` if writable, else the temporary directory.
pub fn board_lock_dir() -> PathBuf {
    let runtime = std::env::var_os("RUNTIME_DIRECTORY")
        .map(PathBuf::from)
        // systemd may pass several, separated by ':'; the first is ours.
        .and_then(|p| {
            let s = p.to_string_lossy().split(':').next().map(PathBuf::from);
            s.filter(|d| writable(d))
        });
    runtime
        .into_iter()
        .chain([PathBuf::from(RUN_PENDUBOT), PathBuf::from(RUN_LOCK)])
        .find(|d| writable(d))
        .unwrap_or_else(std::env::temp_dir)
}

/// The board lock files: the one created in [`board_lock_dir`] first, then those of
/// `/run/pendubot` and `/run/lock` that are other directories and exist.
pub fn board_lock_paths(name: &str) -> Vec<PathBuf> {
    let file = format!("pendubotd-{name}.lock");
    let first = board_lock_dir();
    let mut out = vec![first.join(&file)];
    for d in [RUN_PENDUBOT, RUN_LOCK].map(Path::new) {
        if d.is_dir() && !same_dir(d, &first) {
            out.push(d.join(&file));
        }
    }
    out
}

/// Whether `a` and `b` are one directory.
fn same_dir(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => (x.dev(), x.ino()) == (y.dev(), y.ino()),
        _ => a == b,
    }
}

/// Locks an existing lock file that this process may not create or write (the service's
/// read-only `/run/lock`): opened read-only without following a link, and `flock`ed, so a
/// daemon holding it is found. Nothing is written to it, so its owner does not matter.
/// `Ok(None)` if there is no such file (nobody holds it).
fn lock_read_only(path: &Path, what: &str) -> Result<Option<InstanceLock>, String> {
    let file = match std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(path)
    {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(format!(
                "refusing to start: cannot open the lock file {}: {e}",
                path.display()
            ));
        }
    };
    if !file.metadata().is_ok_and(|m| m.file_type().is_file()) {
        return Err(format!(
            "refusing to start: the lock file {} is not a regular file",
            path.display()
        ));
    }
    flock_or_refuse(file, path, what).map(Some)
}

/// `flock`s `file` exclusively without waiting; a refusal naming the holder's pid (read from
/// the file) if another process holds it.
fn flock_or_refuse(mut file: File, path: &Path, what: &str) -> Result<InstanceLock, String> {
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
                "refusing to start: another pendubotd or `pendubot commission` (pid {holder}) is \
                 running on {what} (lock {})",
                path.display()
            ));
        }
        return Err(format!(
            "refusing to start: cannot lock {}: {err}",
            path.display()
        ));
    }
    Ok(InstanceLock {
        _file: file,
        path: path.to_path_buf(),
    })
}

/// Locks a board's lock files `paths` ([`board_lock_paths`]): the first is created (or opened
/// for writing) and gets the pid; of the others, one that exists is only locked, read-only (it
/// may be another user's: a by-hand run as root leaves `/run/lock/…` 0644 root, which the
/// service, user pendubot, cannot open for writing; found by `scripts/unit-sandbox.sh`), and
/// one that does not is created where the directory is writable.
pub fn lock_board(paths: &[PathBuf], what: &str) -> Result<Vec<InstanceLock>, String> {
    let mut held = Vec::new();
    for (i, path) in paths.iter().enumerate() {
        let dir = path.parent().unwrap_or(Path::new("/"));
        if i > 0 && std::fs::symlink_metadata(path).is_ok() {
            held.extend(lock_read_only(path, what)?);
        } else if i == 0 || writable(dir) {
            held.push(lock(path, what)?);
        }
    }
    Ok(held)
}

/// Takes the board locks of `spec` ([`board_lock_name`], [`board_lock_paths`]); none for the
/// simulated board. What the daemon and `pendubot commission` hold while they drive a board.
pub fn lock_board_of(spec: &BoardSpec) -> Result<Vec<InstanceLock>, String> {
    match board_lock_name(spec) {
        Some(name) => lock_board(&board_lock_paths(&name), &format!("the board {name}")),
        None => Ok(Vec::new()),
    }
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

    /// A victim file and a lock path in a fresh directory.
    fn with_victim() -> (tempfile::TempDir, PathBuf, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim.txt");
        std::fs::write(&victim, "precious\n").unwrap();
        let lock = dir.path().join(".pendubotd.lock");
        (dir, victim, lock)
    }

    #[test]
    fn a_symlinked_lock_is_refused_and_its_target_unchanged() {
        // Issue 23, row 3: the lock followed a symbolic link and wrote the pid into its target.
        let (_dir, victim, lock_path) = with_victim();
        std::os::unix::fs::symlink(&victim, &lock_path).unwrap();
        let err = lock(&lock_path, "the test").unwrap_err();
        assert!(
            err.contains(&lock_path.display().to_string()) && err.contains("symbolic link"),
            "{err}"
        );
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
        // A dangling link creates nothing at its target either.
        let (_dir2, _, lock2) = with_victim();
        let target = lock2.with_file_name("not-there");
        std::os::unix::fs::symlink(&target, &lock2).unwrap();
        assert!(
            lock(&lock2, "the test")
                .unwrap_err()
                .contains("symbolic link")
        );
        assert!(!target.exists());
    }

    #[test]
    fn a_hard_linked_lock_is_refused_and_its_target_unchanged() {
        let (_dir, victim, lock_path) = with_victim();
        std::fs::hard_link(&victim, &lock_path).unwrap();
        let err = lock(&lock_path, "the test").unwrap_err();
        assert!(err.contains("2 hard links"), "{err}");
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
    }

    #[test]
    fn a_lock_that_is_not_a_regular_file_is_refused() {
        let (dir, _, _) = with_victim();
        let err = lock(dir.path(), "the test").unwrap_err();
        assert!(err.contains(&dir.path().display().to_string()), "{err}");
        let fifo = dir.path().join("fifo.lock");
        nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
        let err = lock(&fifo, "the test").unwrap_err();
        assert!(err.contains("is not a regular file"), "{err}");
    }

    #[test]
    fn a_lock_owned_by_another_user_is_refused() {
        if euid() != 0 {
            eprintln!("SKIPPED: giving a file to another user needs root");
            return;
        }
        let (_dir, victim, lock_path) = with_victim();
        std::fs::rename(&victim, &lock_path).unwrap();
        std::os::unix::fs::chown(&lock_path, Some(65534), Some(65534)).unwrap();
        let err = lock(&lock_path, "the test").unwrap_err();
        assert!(err.contains("owned by uid 65534"), "{err}");
        assert_eq!(std::fs::read_to_string(&lock_path).unwrap(), "precious\n");
    }

    #[test]
    fn another_users_board_lock_in_the_second_directory_is_locked_read_only_and_unchanged() {
        if euid() != 0 {
            eprintln!("SKIPPED: giving a file to another user needs root");
            return;
        }
        // The service (first: its runtime directory) meets the lock a by-hand run as another
        // user left in /run/lock (second). Before: refused, "owned by uid" (the service: "cannot
        // open the lock file: Permission denied", exit 3).
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let theirs = b.path().join("pendubotd-board.lock");
        std::fs::write(&theirs, "4242\n").unwrap();
        std::os::unix::fs::chown(&theirs, Some(65534), Some(65534)).unwrap();
        let paths = [a.path().join("pendubotd-board.lock"), theirs.clone()];
        let held = lock_board(&paths, "the board").unwrap();
        assert_eq!(held.len(), 2);
        assert_eq!(std::fs::read_to_string(&theirs).unwrap(), "4242\n");
        // Held: a daemon with another runtime directory but the same second one is refused.
        let c = tempfile::tempdir().unwrap();
        let other = [c.path().join("pendubotd-board.lock"), theirs.clone()];
        let err = lock_board(&other, "the board").unwrap_err();
        assert!(
            err.contains("another pendubotd or `pendubot commission`"),
            "{err}"
        );
        drop(held);
        // The other user's daemon holding it: we are refused, naming its pid.
        let theirs_held = lock_read_only(&theirs, "the board").unwrap().unwrap();
        let err = lock_board(&paths, "the board").unwrap_err();
        assert!(err.contains("pid 4242"), "{err}");
        drop(theirs_held);
    }

    #[test]
    fn board_names_are_file_name_safe() {
        assert_eq!(sanitize("/dev/comedi0"), "dev-comedi0");
        assert_eq!(sanitize("q8 usb"), "q8-usb");
    }
}

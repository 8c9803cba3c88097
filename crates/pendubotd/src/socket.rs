//! The control socket's file (`daemon.socket`, issue 21): created by the daemon, mode 0660
//! (its group is the daemon's, `pendubot` under the shipped unit), with the rules of the
//! instance locks ([`crate::instance`]): nothing at the path is followed or overwritten
//! unless it is a stale socket of this user's that nobody serves. The directory is created
//! (mode 0750) if missing, unless systemd made it (`RuntimeDirectory=pendubot` for
//! `/run/pendubot`). The socket's permissions are the access control on the host.
//!
//! Runs on the main thread at start-up, before the board is opened; a socket that cannot be
//! made is a start-up failure (exit 3) naming `daemon.socket` and the path.

use std::os::unix::fs::{DirBuilderExt, FileTypeExt, MetadataExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};

/// The bound control socket; dropping it removes the file if it is still this socket.
#[derive(Debug)]
pub struct ControlSocket {
    /// The listener.
    pub listener: UnixListener,
    /// Its path.
    pub path: PathBuf,
    dev_ino: (u64, u64),
}

/// This process's effective user id.
fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

/// Creates and binds the control socket at `path` (see the module docs).
pub fn bind(path: &Path) -> Result<ControlSocket, String> {
    let refuse = |why: String| {
        format!(
            "refusing to start: the control socket daemon.socket = {} {why}",
            path.display()
        )
    };
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.exists() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o750)
            .create(dir)
            .map_err(|e| {
                refuse(format!(
                    "cannot be made: cannot create its directory {}: {e} (under systemd, \
                     RuntimeDirectory=pendubot makes /run/pendubot; by hand, set daemon.socket \
                     to a path you can write, e.g. --set daemon.socket=\"/tmp/pendubot.sock\")",
                    dir.display()
                ))
            })?;
    }
    let dmeta = std::fs::symlink_metadata(dir)
        .map_err(|e| refuse(format!("cannot be made: {}: {e}", dir.display())))?;
    if !dmeta.is_dir() {
        return Err(refuse(format!(
            "cannot be made: {} is not a directory (a symbolic link is not followed)",
            dir.display()
        )));
    }
    // A directory others may write without the sticky bit lets them swap the socket.
    if dmeta.mode() & 0o002 != 0 && dmeta.mode() & 0o1000 == 0 {
        return Err(refuse(format!(
            "is in {}, which every user may write (and not sticky)",
            dir.display()
        )));
    }
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(refuse(format!("cannot be inspected: {e}"))),
        Ok(m) if m.file_type().is_symlink() => {
            return Err(refuse(
                "is a symbolic link; remove it, and find out who made it".into(),
            ));
        }
        Ok(m) if !m.file_type().is_socket() => {
            return Err(refuse(
                "is not a socket; it is not overwritten (remove it, or name another path)".into(),
            ));
        }
        Ok(m) if m.uid() != euid() => {
            return Err(refuse(format!(
                "is owned by uid {}, not by this daemon's uid {}",
                m.uid(),
                euid()
            )));
        }
        Ok(_) => {
            if UnixStream::connect(path).is_ok() {
                return Err(refuse(
                    "is served by another running pendubotd (pendubot ctl status asks it)".into(),
                ));
            }
            // A stale socket of ours (a daemon that was killed): replaced.
            std::fs::remove_file(path)
                .map_err(|e| refuse(format!("is stale and cannot be removed: {e}")))?;
        }
    }
    // bind(2) creates the file with mode 0777 & !umask: 0660 with no window in between.
    // SAFETY: umask only sets this process's file-mode mask; it cannot fail.
    let old = unsafe { libc::umask(0o117) };
    let bound = UnixListener::bind(path);
    // SAFETY: as above.
    unsafe { libc::umask(old) };
    let listener = bound.map_err(|e| refuse(format!("cannot be bound: {e}")))?;
    let meta =
        std::fs::symlink_metadata(path).map_err(|e| refuse(format!("vanished after bind: {e}")))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| refuse(format!("cannot be made non-blocking: {e}")))?;
    Ok(ControlSocket {
        listener,
        path: path.to_path_buf(),
        dev_ino: (meta.dev(), meta.ino()),
    })
}

impl Drop for ControlSocket {
    fn drop(&mut self) {
        if let Ok(m) = std::fs::symlink_metadata(&self.path)
            && (m.dev(), m.ino()) == self.dev_ino
        {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn the_socket_is_0660_replaces_a_stale_one_and_refuses_what_it_should_not_touch() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("run/control.sock");
        let s = bind(&p).unwrap();
        let mode = std::fs::symlink_metadata(&p).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o660);
        // Served: a second daemon is refused.
        let e = bind(&p).unwrap_err();
        assert!(e.contains("another running pendubotd"), "{e}");
        // Stale (a listener closed without removing its file): replaced.
        let stale = d.path().join("stale.sock");
        drop(UnixListener::bind(&stale).unwrap());
        assert!(bind(&stale).is_ok());
        // A symbolic link and a regular file are not followed nor overwritten.
        let target = d.path().join("precious");
        std::fs::write(&target, "keep").unwrap();
        let link = d.path().join("link.sock");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let e = bind(&link).unwrap_err();
        assert!(
            e.contains("symbolic link") && e.contains("daemon.socket"),
            "{e}"
        );
        let e = bind(&target).unwrap_err();
        assert!(e.contains("not a socket"), "{e}");
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep");
        // Dropping removes the file.
        let p2 = d.path().join("gone.sock");
        drop(bind(&p2).unwrap());
        assert!(!p2.exists());
        drop(s);
        assert!(!p.exists());
    }
}

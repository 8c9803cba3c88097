//! Integration tests of the daemon: the real binary on the simulated board in real time
//! (`process`; issue 23's rows in `hardening`), and the loop in-process on a virtual clock
//! (`inproc`).
//!
//! The counting allocator is this binary's global allocator; it counts per thread, so only the
//! in-process allocation test looks at it.

mod ctl;
mod diskfull;
mod foxglove;
mod hardening;
mod hardware;
mod inproc;
mod live;
mod operate;
mod planner_stop;
mod process;

use std::path::{Path, PathBuf};

#[global_allocator]
static ALLOC: pendubot_rt::alloc_count::CountingAllocator =
    pendubot_rt::alloc_count::CountingAllocator;

/// The real-time runs of the binary take the machine alone (write); the in-process tests,
/// which keep a core busy, share it (read). On a 2-core machine a busy neighbour is the
/// difference between no skipped deadline and a few tenths of a percent.
pub static MACHINE: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// The machine to oneself, for a real-time run.
pub fn exclusive() -> std::sync::RwLockWriteGuard<'static, ()> {
    MACHINE.write().unwrap_or_else(|p| p.into_inner())
}

/// The machine shared, for a CPU-bound in-process test.
pub fn shared() -> std::sync::RwLockReadGuard<'static, ()> {
    MACHINE.read().unwrap_or_else(|p| p.into_inner())
}

/// The control period of the repository configuration, s.
pub const TS: f64 = 0.0005;

/// A copy of the repository's `config/` in a temporary directory, with throw schedules: the
/// repository's own if it has them, else short constant ones (any schedule with the right step
/// and torques within the limit loads; the tests need the supervisor to run, not to swing up).
pub struct Fixture {
    pub dir: tempfile::TempDir,
}

#[allow(clippy::new_without_default)]
impl Fixture {
    pub fn new() -> Fixture {
        let dir = tempfile::tempdir().unwrap();
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        for name in ["pendubot.toml", "gains.toml", "sets.toml"] {
            std::fs::copy(src.join(name), dir.path().join(name)).unwrap();
        }
        std::fs::create_dir(dir.path().join("schedules")).unwrap();
        for name in ["r_to_u", "ur_to_r", "ru_to_r"] {
            let file = format!("schedules/{name}.toml");
            let dst = dir.path().join(&file);
            if src.join(&file).exists() {
                std::fs::copy(src.join(&file), dst).unwrap();
            } else {
                let u = vec!["0.5"; 400].join(", ");
                std::fs::write(dst, format!("period_s = 0.0005\nu = [{u}]\n")).unwrap();
            }
        }
        std::fs::create_dir(dir.path().join("logs")).unwrap();
        let f = Fixture { dir };
        // The tests of the loop's behaviour arm it at the start, as the daemon did before
        // issue 21; `ctl` serves a socket of the fixture's own.
        f.edit(r#"start = "disarmed""#, r#"start = "armed""#);
        let sock = f.socket();
        f.edit(
            r#"socket = "/run/pendubot/control.sock""#,
            &format!("socket = {:?}", sock.display().to_string()),
        );
        f
    }

    /// The fixture's control socket.
    pub fn socket(&self) -> PathBuf {
        self.dir.path().join("control.sock")
    }

    pub fn config(&self) -> PathBuf {
        self.dir.path().join("pendubot.toml")
    }

    pub fn logs(&self) -> PathBuf {
        self.dir.path().join("logs")
    }

    pub fn edit(&self, from: &str, to: &str) {
        let p = self.config();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(
            text.contains(from),
            "pendubot.toml does not contain {from:?}"
        );
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    }

    pub fn load(&self, overrides: &[&str]) -> pendubot_config::Config {
        let o: Vec<_> = overrides
            .iter()
            .map(|s| pendubot_config::Override::parse(s).unwrap())
            .collect();
        pendubot_config::load(
            &self.config(),
            &o,
            pendubot_config::ScheduleRequirement::Required,
        )
        .unwrap()
    }

    /// The MCAP files in the log directory.
    pub fn log_files(&self) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(self.logs())
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
            .collect();
        v.sort();
        v
    }
}

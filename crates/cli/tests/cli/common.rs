//! What the tests share: the repository root, its configuration, and the built binary run
//! from the root as a user would.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root (the tests run the binary from there, like the README).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The repository's `config/pendubot.toml`, as an argument.
pub fn config() -> String {
    root().join("config/pendubot.toml").display().to_string()
}

/// Runs the built `pendubot` with `args` from the repository root.
pub fn pendubot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pendubot"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("the pendubot binary runs")
}

/// Runs and requires success; returns stdout.
pub fn ok(args: &[&str]) -> String {
    let out = pendubot(args);
    assert!(
        out.status.success(),
        "pendubot {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 output")
}

/// The stderr of a run, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

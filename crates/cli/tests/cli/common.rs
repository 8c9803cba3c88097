//! What the tests share: the repository root, its configuration, the built binary run from
//! the root as a user would (or from another folder, or with a deadline), a short log, and
//! the closed and full outputs of the hardening tests.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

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
    pendubot_in(&root(), args)
}

/// Runs the built `pendubot` with `args` from `dir` (where a file named `-` would land).
pub fn pendubot_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pendubot"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the pendubot binary runs")
}

/// Runs `pendubot` with `args` from the repository root, killed at `deadline` (the code is
/// then `None`); returns the code, stdout, stderr and the time it took.
pub fn pendubot_within<A: AsRef<std::ffi::OsStr>>(
    args: &[A],
    deadline: Duration,
) -> (Option<i32>, String, String, Duration) {
    use std::io::Read;
    let start = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pendubot"))
        .args(args)
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the pendubot binary runs");
    // Read both pipes meanwhile, so a chatty child never blocks on a full pipe.
    let reader = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut s = Vec::new();
            let _ = r.read_to_end(&mut s);
            String::from_utf8_lossy(&s).into_owned()
        })
    };
    let out = reader(Box::new(child.stdout.take().unwrap()));
    let err = reader(Box::new(child.stderr.take().unwrap()));
    let code = loop {
        if let Some(status) = child.try_wait().expect("waiting for pendubot") {
            break status.code();
        }
        if start.elapsed() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let elapsed = start.elapsed();
    (code, out.join().unwrap(), err.join().unwrap(), elapsed)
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

/// Runs `args` with stdout a pipe that is closed after the first line.
pub fn first_line_then_close(args: &[&str]) -> (Option<i32>, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_pendubot"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    {
        let mut out = BufReader::new(child.stdout.take().unwrap());
        out.read_line(&mut line).unwrap();
        // `out` is dropped here: the reader goes away, as `| head -1` does.
    }
    let o = child.wait_with_output().unwrap();
    (o.status.code(), line, stderr(&o))
}

/// `/dev/full` opened for writing (a stdout on a full disk).
pub fn dev_full() -> std::fs::File {
    std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap()
}

/// A short hybrid run's MCAP log in `dir`.
pub fn short_log(dir: &Path) -> PathBuf {
    let log = dir.join("run.mcap");
    let o = pendubot(&[
        "sim",
        "--config",
        &config(),
        "--duration",
        "2",
        "--log",
        log.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    log
}

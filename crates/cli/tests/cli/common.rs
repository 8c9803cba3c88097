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

/// A PNG the command wrote, decoded to 8-bit RGB (panics naming the file if it is not one).
pub struct Png {
    pub width: u32,
    pub height: u32,
    rgb: Vec<u8>,
}

impl Png {
    pub fn open(path: &Path) -> Png {
        let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut decoder = png::Decoder::new(file);
        decoder.set_transformations(png::Transformations::EXPAND);
        let mut reader = decoder
            .read_info()
            .unwrap_or_else(|e| panic!("{} does not decode as a PNG: {e}", path.display()));
        let mut buf = vec![0; reader.output_buffer_size()];
        let frame = reader.next_frame(&mut buf).unwrap();
        assert_eq!(
            (frame.color_type, frame.bit_depth),
            (png::ColorType::Rgb, png::BitDepth::Eight),
            "{}",
            path.display()
        );
        buf.truncate(frame.buffer_size());
        Png {
            width: frame.width,
            height: frame.height,
            rgb: buf,
        }
    }

    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Every pixel, row by row.
    pub fn pixels(&self) -> impl Iterator<Item = [u8; 3]> + '_ {
        self.rgb.chunks_exact(3).map(|p| [p[0], p[1], p[2]])
    }

    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

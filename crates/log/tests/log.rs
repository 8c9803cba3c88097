//! Integration tests of pendubot-log: round trip through a real file, crash recovery, drops
//! under a stalled writer, allocation-free pushes, and bad files.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use pendubot_log::proto::quantize_state;
use pendubot_log::{
    Compression, Dropped, Level, LogEvent, LogSink, ModeChange, ReadError, ReadOptions, Record,
    StateSample, Stats, TimingSnapshot, WriterError, WriterHandle, WriterOptions, read_log,
    read_log_with, spawn_writer,
};
use pendubot_rt::alloc_count::{CountingAllocator, count_allocations};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const TS: f64 = 0.0005;

/// A fresh directory for one test, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let dir = std::env::temp_dir().join(format!(
            "pendubot-log-test-{}-{}-{name}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
    fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn sample(k: u64) -> StateSample {
    let t = k as f64 * TS;
    StateSample {
        t,
        x_hat: [t.sin(), t.cos(), -0.5 * t, 1.0 / (1.0 + t)],
        phi_meas: [t.sin() + 1e-4, -0.5 * t],
        u: (k % 200) as f64 * 0.05 - 5.0,
        q: ((k / 1000) % 7) as i8 - 3,
        p: (k % 2) as u8,
        tau: t * 0.1,
        v_u: 1e-3 * k as f64,
        v_r: 0.25,
        w_r: -0.125,
    }
}

/// Checks a decoded sample against the one pushed, field by field, with the resolutions that
/// `pendubot_log::proto` documents (half a grid step, plus the `f32` rounding of the value).
fn assert_within_resolution(got: &StateSample, pushed: &StateSample) {
    let near = |what: &str, g: f64, p: f64, step: f64| {
        let tol = step / 2.0 + p.abs() * f64::from(f32::EPSILON);
        assert!(
            (g - p).abs() <= tol,
            "{what}: got {g}, pushed {p} (resolution {step})"
        );
    };
    let angle = (-16f64).exp2();
    let rate = (-10f64).exp2();
    // t is the log time, to the nanosecond.
    assert!(
        (got.t - pushed.t).abs() <= 5e-10,
        "t: got {}, pushed {}",
        got.t,
        pushed.t
    );
    near("x_hat[0]", got.x_hat[0], pushed.x_hat[0], angle);
    near("x_hat[1]", got.x_hat[1], pushed.x_hat[1], rate);
    near("x_hat[2]", got.x_hat[2], pushed.x_hat[2], angle);
    near("x_hat[3]", got.x_hat[3], pushed.x_hat[3], rate);
    near("phi_meas[0]", got.phi_meas[0], pushed.phi_meas[0], angle);
    near("phi_meas[1]", got.phi_meas[1], pushed.phi_meas[1], angle);
    near("u", got.u, pushed.u, (-12f64).exp2());
    near("tau", got.tau, pushed.tau, (-14f64).exp2());
    assert_eq!((got.q, got.p), (pushed.q, pushed.p), "q and p are exact");
    for (what, g, p) in [
        ("v_u", got.v_u, pushed.v_u),
        ("v_r", got.v_r, pushed.v_r),
        ("w_r", got.w_r, pushed.w_r),
    ] {
        assert!(
            (g - p).abs() <= p.abs() * (-11f64).exp2(),
            "{what}: got {g}, pushed {p}"
        );
    }
}

/// Waits (polling) until `cond` holds; a hang fails the test instead of blocking forever.
fn wait_for(handle: &WriterHandle, what: &str, cond: impl Fn(&WriterHandle) -> bool) {
    let give_up = Instant::now() + Duration::from_secs(30);
    while !cond(handle) {
        assert!(Instant::now() < give_up, "writer never got to: {what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn timing(t: f64, cycles: u64, drops: u64) -> TimingSnapshot {
    TimingSnapshot {
        t,
        cycles,
        overruns: 1,
        skipped: 2,
        drops,
        latency_ns: Stats {
            min: 1_000,
            p50: 5_000,
            p99: 20_000,
            max: 45_000,
        },
        compute_ns: Stats {
            min: 10_000,
            p50: 12_000,
            p99: 30_000,
            max: 90_000,
        },
    }
}

#[test]
fn round_trip_keeps_every_record_the_config_and_the_summary() {
    let dir = TempDir::new("roundtrip");
    let path = dir.file("run.mcap");
    let config = "[rt]\nperiod_us = 500\n[log]\ncompression = \"zstd\"\n".to_string();
    for compression in [Compression::Zstd, Compression::None] {
        let _ = std::fs::remove_file(&path);
        let opts = WriterOptions {
            compression,
            config_toml: config.clone(),
            ..WriterOptions::default()
        };
        let (handle, mut sink) = spawn_writer(&path, opts).unwrap();
        let n = 5_000u64;
        let modes = [
            ModeChange {
                t: 0.0,
                from_q: 0,
                to_q: 1,
                p: 1,
                reason: "start",
            },
            ModeChange {
                t: 1.0,
                from_q: 1,
                to_q: -2,
                p: 1,
                reason: "throw done",
            },
            ModeChange {
                t: 2.0,
                from_q: -2,
                to_q: -3,
                p: 0,
                reason: "caught",
            },
        ];
        let mut next_mode = 0;
        for k in 0..n {
            let s = sample(k);
            // The queue holds 16k records, so nothing is dropped here.
            sink.push(&Record::State(s)).unwrap();
            if next_mode < modes.len() && s.t >= modes[next_mode].t {
                sink.push(&Record::Mode(modes[next_mode])).unwrap();
                next_mode += 1;
            }
            if k > 0 && k % 2000 == 0 {
                sink.push(&Record::Timing(timing(s.t, 2000, 0))).unwrap();
            }
        }
        sink.push(&Record::Log(LogEvent {
            t: 2.4,
            level: Level::Warn,
            message: "torque saturated",
            value: 10.5,
        }))
        .unwrap();
        drop(sink);
        let stats = handle.join().unwrap();
        assert_eq!(
            (stats.state, stats.mode, stats.timing, stats.log),
            (n, 3, 2, 1)
        );
        // 2.5 s of samples at 30 Hz.
        assert!(
            (74..=76).contains(&stats.scene),
            "{} scene messages",
            stats.scene
        );
        assert_eq!(stats.drops_seen, 0);
        assert_eq!(stats.bytes, std::fs::metadata(&path).unwrap().len());

        let log = read_log(&path).unwrap();
        assert!(log.summary_present);
        assert_eq!(log.damage, None);
        assert_eq!(log.config_toml.as_deref(), Some(config.as_str()));
        assert!(log.start_unix_ns.is_some());
        assert_eq!(log.states.len() as u64, n);
        for (k, s) in log.states.iter().enumerate() {
            let pushed = sample(k as u64);
            assert_eq!(*s, quantize_state(&pushed), "sample {k}");
            assert_within_resolution(s, &pushed);
        }
        let got: Vec<(i8, i8, u8, &str)> = log
            .modes
            .iter()
            .map(|m| (m.from_q, m.to_q, m.p, m.reason.as_str()))
            .collect();
        assert_eq!(
            got,
            vec![
                (0, 1, 1, "start"),
                (1, -2, 1, "throw done"),
                (-2, -3, 0, "caught")
            ]
        );
        assert_eq!(
            log.timings,
            vec![timing(2000.0 * TS, 2000, 0), timing(4000.0 * TS, 2000, 0)]
        );
        assert_eq!(log.logs.len(), 1);
        assert_eq!(log.logs[0].level, Level::Warn);
        assert_eq!(log.logs[0].message, "torque saturated 10.5");
        assert_eq!(
            log.logs[0].log_time_ns,
            log.start_unix_ns.unwrap() + 2_400_000_000
        );
        assert_eq!(log.scene_messages, stats.scene);
    }
}

#[test]
fn a_file_cut_as_sigkill_leaves_it_keeps_everything_flushed() {
    let dir = TempDir::new("killed");
    let path = dir.file("run.mcap");
    let opts = WriterOptions {
        flush_interval: Duration::from_millis(20),
        ..WriterOptions::default()
    };
    let (handle, mut sink) = spawn_writer(&path, opts).unwrap();
    let n1 = 3_000u64;
    for k in 0..n1 {
        sink.push(&Record::State(sample(k))).unwrap();
    }
    // Once a flush has covered them, these samples are older than the flush interval.
    wait_for(&handle, "flush the first samples", |h| {
        h.progress().states_flushed >= n1
    });
    // More samples arrive and sit in an open chunk when the "kill" happens.
    let n2 = 1_500u64;
    for k in n1..n1 + n2 {
        sink.push(&Record::State(sample(k))).unwrap();
    }
    let cut = std::fs::read(&path).unwrap();
    let cut_path = dir.file("cut.mcap");
    std::fs::write(&cut_path, &cut).unwrap();

    // Strict reading refuses the cut file with a clear error …
    match read_log(&cut_path) {
        Err(ReadError::Damaged { .. }) => {}
        other => panic!("expected Damaged, got {other:?}"),
    }
    // … tolerant reading recovers every flushed sample, in order and intact.
    let log = read_log_with(&cut_path, ReadOptions { tolerant: true }).unwrap();
    assert!(!log.summary_present);
    assert!(
        log.states.len() as u64 >= n1,
        "recovered {} of {n1}",
        log.states.len()
    );
    for (k, s) in log.states.iter().enumerate() {
        assert_eq!(*s, quantize_state(&sample(k as u64)));
    }
    assert!(log.config_toml.is_some());

    drop(sink);
    let stats = handle.join().unwrap();
    assert_eq!(stats.state, n1 + n2);
    let full = read_log(&path).unwrap();
    assert!(full.summary_present);
    assert_eq!(full.states.len() as u64, n1 + n2);
}

#[test]
fn a_stalled_writer_makes_pushes_drop_and_count_without_blocking() {
    let dir = TempDir::new("stalled");
    let path = dir.file("run.mcap");
    let (gate_tx, gate_rx) = crossbeam_channel::bounded::<()>(0);
    let opts = WriterOptions {
        queue_capacity: 16,
        stall_until: Some(gate_rx),
        ..WriterOptions::default()
    };
    let (handle, mut sink) = spawn_writer(&path, opts).unwrap();
    let mut results = Vec::new();
    // The writer takes nothing while stalled: if push blocked, this loop would never end.
    for k in 0..100 {
        results.push(sink.push(&Record::State(sample(k))));
    }
    assert!(results[..16].iter().all(|r| r.is_ok()));
    assert!(results[16..].iter().all(|r| *r == Err(Dropped::QueueFull)));
    assert_eq!(sink.drops_total(), 84);

    drop(gate_tx);
    wait_for(&handle, "drain the queue", |h| {
        h.progress().states_written >= 16
    });
    sink.push(&Record::State(sample(100))).unwrap();
    sink.push(&Record::Timing(timing(0.05, 100, 0))).unwrap();
    drop(sink);
    let stats = handle.join().unwrap();
    assert_eq!(stats.drops_seen, 84);
    assert_eq!(stats.state, 17);

    let log = read_log(&path).unwrap();
    assert_eq!(log.states.len(), 17);
    assert_eq!(log.states[16], quantize_state(&sample(100)));
    let warn: Vec<_> = log.logs.iter().filter(|l| l.level == Level::Warn).collect();
    assert_eq!(warn.len(), 1);
    assert_eq!(warn[0].message, "84 samples dropped");
    assert_eq!(log.timings[0].drops, 84);
}

#[test]
fn push_allocates_nothing_whether_it_succeeds_or_drops() {
    let (mut sink, mut rx) = pendubot_log::RingSink::with_capacity(256);
    let n = count_allocations(|| {
        let mut ok = 0u32;
        for k in 0..1_000 {
            let r = if k % 3 == 0 {
                Record::Mode(ModeChange {
                    t: 0.0,
                    from_q: 1,
                    to_q: 2,
                    p: 0,
                    reason: "x",
                })
            } else {
                Record::State(sample(k))
            };
            if sink.push(&r).is_ok() {
                ok += 1;
            }
        }
        ok
    })
    .unwrap();
    assert_eq!(n, 0);
    assert_eq!(rx.len(), 256);
    assert_eq!(sink.drops_total(), 1_000 - 256);
    // The first record after the drops carries the count.
    let _ = rx.try_recv().unwrap();
    let n = count_allocations(|| sink.push(&Record::State(sample(0)))).unwrap();
    assert_eq!(n, 0);
    let last = rx.try_iter().take(256).last().unwrap();
    assert_eq!(last.dropped_before, 1_000 - 256);
}

#[test]
fn stop_finishes_the_file_while_a_sink_is_still_alive() {
    let dir = TempDir::new("stop");
    let path = dir.file("run.mcap");
    let (handle, mut sink) = spawn_writer(&path, WriterOptions::default()).unwrap();
    for k in 0..100 {
        sink.push(&Record::State(sample(k))).unwrap();
    }
    let stats = handle.stop().unwrap();
    assert_eq!(stats.state, 100);
    assert_eq!(
        sink.push(&Record::State(sample(100))),
        Err(Dropped::WriterGone)
    );
    let log = read_log(&path).unwrap();
    assert!(log.summary_present);
    assert_eq!(log.states.len(), 100);
}

#[test]
fn bad_files_give_clear_errors() {
    let dir = TempDir::new("bad");
    let text = dir.file("notes.mcap");
    std::fs::write(&text, "this is not mcap\n").unwrap();
    let e = read_log(&text).unwrap_err();
    assert!(matches!(e, ReadError::NotMcap { .. }), "{e}");
    assert!(e.to_string().contains("not an MCAP file"));

    let empty = dir.file("empty.mcap");
    std::fs::write(&empty, "").unwrap();
    assert!(matches!(read_log(&empty), Err(ReadError::NotMcap { .. })));

    let e = read_log(dir.file("missing.mcap")).unwrap_err();
    assert!(matches!(e, ReadError::Io { .. }), "{e}");

    // A valid MCAP without our topics.
    let other = dir.file("other.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&other).unwrap(),
        ))
        .unwrap();
        let ch = w
            .add_channel(0, "/camera", "json", &Default::default())
            .unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        };
        w.write_to_known_channel(&header, b"{}").unwrap();
        w.finish().unwrap();
    }
    let e = read_log(&other).unwrap_err();
    assert!(
        matches!(
            e,
            ReadError::MissingTopic {
                topic: "/pendubot/state",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("no /pendubot/state channel"));
}

/// The variable that makes the test binary, run again by
/// `a_sparse_multi_gib_file_is_read_in_bounded_memory`, read the files it names and report its
/// peak RSS.
const RSS_CHILD: &str = "PENDUBOT_LOG_RSS_CHILD";

/// This process's peak resident set size (VmHWM), KiB.
fn peak_rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
fn a_sparse_multi_gib_file_is_read_in_bounded_memory() {
    // Regression (issue 23, row 15): the reader loaded the whole file before checking it; a
    // 2 GiB sparse file with the MCAP magic took 2 GB of RSS. Read in a child process (this
    // test binary run again), whose peak RSS is its own.
    if let Ok(paths) = std::env::var(RSS_CHILD) {
        for path in paths.split(':') {
            for tolerant in [false, true] {
                let r = read_log_with(path, ReadOptions { tolerant });
                let what = match &r {
                    Ok(log) => format!("ok {} states", log.states.len()),
                    Err(e) => format!("error {e}"),
                };
                println!("RESULT {tolerant} {path} {what}");
            }
        }
        println!("PEAK_KIB {}", peak_rss_kib());
        return;
    }
    const GIB: u64 = 1 << 30;
    let dir = TempDir::new("sparse");
    let magic = b"\x89MCAP0\r\n";
    // 1. The magic and 4 GiB of holes (zeros): set_len costs no disk.
    let zeros = dir.file("zeros.mcap");
    {
        let f = std::fs::File::create(&zeros).unwrap();
        std::io::Write::write_all(&mut &f, magic).unwrap();
        f.set_len(4 * GIB).unwrap();
    }
    // 2. A chunk record of 1 GiB of (sparse) uncompressed records, claiming every length it
    //    may, then holes to 3 GiB: the scan must stream it, not hold it.
    let chunk = dir.file("chunk.mcap");
    {
        let f = std::fs::File::create(&chunk).unwrap();
        let records = GIB;
        let body = 32 + 8 + records;
        let mut head = magic.to_vec();
        head.push(0x06);
        head.extend_from_slice(&body.to_le_bytes());
        head.extend_from_slice(&[0; 16]); // message start and end times
        head.extend_from_slice(&records.to_le_bytes()); // uncompressed size
        head.extend_from_slice(&[0; 4]); // CRC: not stored
        head.extend_from_slice(&0u32.to_le_bytes()); // compression: none
        head.extend_from_slice(&records.to_le_bytes());
        std::io::Write::write_all(&mut &f, &head).unwrap();
        f.set_len(3 * GIB).unwrap();
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "a_sparse_multi_gib_file_is_read_in_bounded_memory",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(
            RSS_CHILD,
            format!("{}:{}", zeros.display(), chunk.display()),
        )
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let peak: u64 = stdout
        .lines()
        .find_map(|l| l.find("PEAK_KIB ").map(|i| &l[i + 9..]))
        .unwrap_or_else(|| panic!("no peak in {stdout}"))
        .parse()
        .unwrap();
    assert!(
        peak <= 64 * 1024,
        "peak RSS {peak} KiB reading a 4 GiB and a 3 GiB file"
    );
    // libtest may print the test's name on the line of the first result.
    let results: Vec<&str> = stdout
        .lines()
        .filter_map(|l| l.find("RESULT ").map(|i| &l[i..]))
        .collect();
    assert_eq!(results.len(), 4, "{stdout}");
    let line = |tolerant: bool, path: &PathBuf| {
        let prefix = format!("RESULT {tolerant} {} ", path.display());
        results
            .iter()
            .find_map(|l| l.strip_prefix(prefix.as_str()))
            .unwrap()
            .to_string()
    };
    // Strict: where and what, and how to recover; tolerant: there is nothing to recover.
    let e = line(false, &zeros);
    assert!(
        e.contains("truncated or damaged after 0 messages")
            && e.contains("at byte offset 8: opcode 0x00 is not an MCAP record")
            && e.contains("tolerant"),
        "{e}"
    );
    let e = line(true, &zeros);
    assert!(e.contains("not a pendubot log"), "{e}");
    let e = line(false, &chunk);
    assert!(
        e.contains("is damaged at byte offset 8") && e.contains("opcode 0x00"),
        "{e}"
    );
    let e = line(true, &chunk);
    assert!(e.contains("not a pendubot log"), "{e}");
}

#[test]
fn a_file_that_cannot_be_created_is_an_error_at_spawn() {
    let dir = TempDir::new("create");
    let e = spawn_writer(dir.file("no/such/dir/run.mcap"), WriterOptions::default()).unwrap_err();
    assert!(matches!(e, WriterError::Create { .. }), "{e}");
    // An existing log is never overwritten.
    let existing = dir.file("run.mcap");
    std::fs::write(&existing, b"precious").unwrap();
    let e = spawn_writer(&existing, WriterOptions::default()).unwrap_err();
    assert!(e.to_string().contains("cannot create log file"), "{e}");
    assert_eq!(std::fs::read(&existing).unwrap(), b"precious");
}

#[test]
fn rotation_starts_a_new_complete_file_every_period_of_sample_time_losing_nothing() {
    let dir = TempDir::new("rotate");
    let path = dir.file("run.mcap");
    let opts = WriterOptions {
        queue_capacity: 64 * 1024,
        rotate_after: Some(Duration::from_secs(1)),
        config_toml: "[rt]\nperiod_us = 500\n".into(),
        ..WriterOptions::default()
    };
    let (handle, mut sink) = spawn_writer(&path, opts).unwrap();
    // 3.5 s of samples at 2 kHz, a mode change in the second second, a timing snapshot a second.
    let n = 7_000u64;
    for k in 0..n {
        sink.push_blocking(&Record::State(sample(k))).unwrap();
        if k == 3_000 {
            sink.push_blocking(&Record::Mode(ModeChange {
                t: k as f64 * TS,
                from_q: 1,
                to_q: 2,
                p: 0,
                reason: "x",
            }))
            .unwrap();
        }
        if k % 2_000 == 1_999 {
            let t = (k + 1) as f64 * TS;
            sink.push_blocking(&Record::Timing(timing(t, 2_000, 0)))
                .unwrap();
        }
    }
    drop(sink);
    let stats = handle.join().unwrap();
    assert_eq!(stats.files, 4);
    assert_eq!(stats.state, n);
    assert_eq!(stats.mode, 1);
    let parts: Vec<_> = (1..=4).map(|i| pendubot_log::part_path(&path, i)).collect();
    assert_eq!(parts[0], path);
    assert_eq!(parts[1], dir.file("run.part002.mcap"));
    assert!(!pendubot_log::part_path(&path, 5).exists());
    let mut states = Vec::new();
    let mut bytes = 0;
    for (i, p) in parts.iter().enumerate() {
        // Each file is complete and strict-readable on its own, with the configuration.
        let log = read_log(p).unwrap();
        assert!(log.summary_present, "{}", p.display());
        assert_eq!(log.config_toml.as_deref(), Some("[rt]\nperiod_us = 500\n"));
        // Part i holds [i, i + 1) s of sample time.
        assert_eq!(
            log.states.len(),
            [2_000, 2_000, 2_000, 1_000][i],
            "part {}",
            i + 1
        );
        let (lo, hi) = (i as f64, (i + 1) as f64);
        assert!(
            log.states
                .iter()
                .all(|s| s.t > lo - 1e-6 && s.t < hi + 1e-6)
        );
        assert_eq!(log.modes.len(), usize::from(i == 1));
        bytes += std::fs::metadata(p).unwrap().len();
        states.extend(log.states);
    }
    assert_eq!(states.len() as u64, n);
    assert!(states.windows(2).all(|w| w[1].t > w[0].t));
    assert_eq!(states[6_999], quantize_state(&sample(6_999)));
    assert_eq!(stats.bytes, bytes);
}

/// Pushes the samples `from..to` (a timing snapshot at each whole second) and waits until the
/// writer has written them.
fn push_block(sink: &mut pendubot_log::RingSink, handle: &WriterHandle, from: u64, to: u64) {
    for k in from..to {
        sink.push_blocking(&Record::State(sample(k))).unwrap();
        if k % 2_000 == 1_999 {
            let t = (k + 1) as f64 * TS;
            sink.push_blocking(&Record::Timing(timing(t, 2_000, 0)))
                .unwrap();
        }
    }
    wait_for(handle, "the block written", |h| {
        h.progress().states_written >= to
    });
}

/// The files of ours in `dir` and their total size.
fn ours(dir: &TempDir) -> (Vec<pendubot_log::OurFile>, u64) {
    let files = pendubot_log::our_files(&dir.0).unwrap();
    let total = files.iter().map(|f| f.bytes).sum();
    (files, total)
}

/// Reads each file strictly: complete, with the configuration; returns their states.
fn read_parts(files: &[pendubot_log::OurFile]) -> Vec<Vec<StateSample>> {
    files
        .iter()
        .map(|f| {
            let log = read_log(&f.path).unwrap();
            assert!(log.summary_present, "{}", f.path.display());
            assert!(f.complete, "{}", f.path.display());
            assert_eq!(log.config_toml.as_deref(), Some("[log]\nrotate_s = 2\n"));
            log.states
        })
        .collect()
}

/// Each file's first period follows the previous file's last one exactly: no gap, no
/// duplicate at a boundary.
fn assert_contiguous(parts: &[Vec<StateSample>]) {
    for w in parts.windows(2) {
        let (a, b) = (w[0].last().unwrap(), w[1].first().unwrap());
        let step = ((b.t - a.t) / TS).round();
        assert_eq!(step, 1.0, "boundary {} s -> {} s", a.t, b.t);
    }
    for p in parts {
        assert!(
            p.windows(2)
                .all(|w| ((w[1].t - w[0].t) / TS).round() == 1.0)
        );
    }
}

#[test]
fn rotation_every_2_s_for_30_s_files_complete_periods_contiguous_keep_held() {
    // Issue 21, item 5: 30 s at 2 kHz, a new file every 2 s of sample time.
    let opts = |keep| WriterOptions {
        queue_capacity: 64 * 1024,
        rotate_after: Some(Duration::from_secs(2)),
        keep_bytes: keep,
        config_toml: "[log]\nrotate_s = 2\n".into(),
        ..WriterOptions::default()
    };
    let n = 60_000u64;

    // Everything kept: 15 files holding every period exactly once.
    let dir = TempDir::new("rotate-30s");
    let path = dir.file("pendubot-20261217T120000Z.mcap");
    let (handle, mut sink) = spawn_writer(&path, opts(None)).unwrap();
    push_block(&mut sink, &handle, 0, n);
    drop(sink);
    let stats = handle.join().unwrap();
    assert_eq!((stats.files, stats.state, stats.deleted), (15, n, 0));
    let (files, total) = ours(&dir);
    assert_eq!(files.len(), 15);
    assert_eq!(total, stats.bytes);
    let parts = read_parts(&files);
    assert!(parts.iter().all(|p| p.len() == 4_000));
    assert_contiguous(&parts);
    assert_eq!(parts[0][0].t, 0.0);
    let last_t = pendubot_log::proto::stored_t((n - 1) as f64 * TS);
    assert_eq!(parts[14].last().unwrap().t, last_t);
    // The summaries alone (what `log info DIR` lists) say the same.
    for (i, (f, states)) in files.iter().zip(&parts).enumerate() {
        let s = pendubot_log::parts::summarize(&f.path).unwrap();
        assert!(s.complete);
        assert_eq!(s.part, Some(i as u32 + 1));
        assert_eq!(s.states, Some(4_000));
        let (a, b) = (states[0].t, states.last().unwrap().t);
        assert_eq!(s.state_t, Some((a, b)));
    }
    let file_bytes = files[1].bytes;

    // keep = 4.5 files, with things that are not ours (or not complete) beside them.
    let dir = TempDir::new("rotate-30s-keep");
    let foreign = [
        ("notes.mcap", std::fs::read(&files[0].path).unwrap()),
        (
            "pendubot-20000101T000000Z.mcap",
            b"not an mcap file".to_vec(),
        ),
        // Ours by name and head, but cut short (a crash): counted, never deleted.
        (
            "pendubot-20000101T000001Z.mcap",
            std::fs::read(&files[0].path).unwrap()[..4_096].to_vec(),
        ),
    ];
    for (name, bytes) in &foreign {
        std::fs::write(dir.file(name), bytes).unwrap();
    }
    std::os::unix::fs::symlink(&files[3].path, dir.file("pendubot-20000101T000002Z.mcap")).unwrap();
    let keep = file_bytes * 9 / 2;
    let path = dir.file("pendubot-20261217T120000Z.mcap");
    let (handle, mut sink) = spawn_writer(&path, opts(Some(keep))).unwrap();
    let mut from = 0;
    for block in 1..=15 {
        // Up to one sample into the next file: its rotation (and the deletions) done.
        let to = (block * 4_000 + 1).min(n);
        push_block(&mut sink, &handle, from, to);
        from = to;
        let (_, total) = ours(&dir);
        // Right after a rotation (the last block has none): the new file is nearly empty.
        assert!(
            block == 15 || total <= keep,
            "after {} s: {total} bytes of ours > keep {keep}",
            to as f64 * TS
        );
    }
    drop(sink);
    let stats = handle.join().unwrap();
    assert_eq!(stats.files, 15);
    assert!(stats.deleted >= 10, "{stats:?}");
    let (files, total) = ours(&dir);
    // The room kept was the last finished file's size; the last file may be a little bigger.
    assert!(total <= keep + file_bytes / 10, "{total} > {keep}");
    // The incomplete file survives; the complete survivors are the newest, contiguous.
    assert_eq!(files[0].path, dir.file("pendubot-20000101T000001Z.mcap"));
    assert!(!files[0].complete);
    let survivors = &files[1..];
    assert_eq!(survivors.len() as u32, 15 - stats.deleted);
    assert_eq!(
        survivors.last().unwrap().path,
        pendubot_log::part_path(&path, 15)
    );
    let parts = read_parts(survivors);
    assert_contiguous(&parts);
    assert_eq!(parts.last().unwrap().last().unwrap().t, last_t);
    for (name, bytes) in &foreign {
        assert_eq!(&std::fs::read(dir.file(name)).unwrap(), bytes, "{name}");
    }
    assert!(dir.file("pendubot-20000101T000002Z.mcap").is_symlink());
    // Each deletion is on /log of the file that was current then.
    let deletions: usize = survivors
        .iter()
        .map(|f| {
            read_log(&f.path)
                .unwrap()
                .logs
                .iter()
                .filter(|l| l.message.starts_with("deleted the old log "))
                .count()
        })
        .sum();
    assert!(deletions >= 1);
}

#[test]
fn a_file_at_rotate_bytes_ends_at_the_next_flush_and_the_next_starts_at_a_period() {
    let dir = TempDir::new("rotate-bytes");
    let path = dir.file("pendubot-20261217T120000Z.mcap");
    let limit = 40_000;
    let opts = WriterOptions {
        queue_capacity: 64 * 1024,
        flush_interval: Duration::from_millis(1),
        rotate_bytes: Some(limit),
        config_toml: "[log]\nrotate_s = 2\n".into(),
        ..WriterOptions::default()
    };
    let (handle, mut sink) = spawn_writer(&path, opts).unwrap();
    let n = 20_000u64;
    for k in (0..n).step_by(250) {
        push_block(&mut sink, &handle, k, k + 250);
        // A flush after the block (the size is looked at when flushing).
        wait_for(&handle, "the block flushed", |h| {
            h.progress().states_flushed >= k + 250
        });
    }
    drop(sink);
    let stats = handle.join().unwrap();
    let (files, _) = ours(&dir);
    assert_eq!(files.len() as u32, stats.files);
    assert!(stats.files >= 3, "{stats:?}");
    for f in &files[..files.len() - 1] {
        // Past the limit by a few blocks of 250 samples at most. (Seen under load on the
        // 2-core machine: 57.5 kB, about three blocks past, in 1 of 3 runs; at rest one block.)
        assert!(
            f.bytes >= limit && f.bytes < limit + 24_576,
            "{}: {} bytes",
            f.path.display(),
            f.bytes
        );
    }
    let parts = read_parts(&files);
    assert_contiguous(&parts);
    assert_eq!(parts.iter().map(Vec::len).sum::<usize>() as u64, n);
}

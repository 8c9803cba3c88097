//! What each part of a log costs on disk: replays a log's records through the writer, once as
//! they are and once per variant (a field left out, the scene off, another zstd level or chunk
//! length, no configuration), and prints the bytes per state sample of each. The chunks are
//! closed every `--chunk N` states (default 1 000: the daemon's 500 ms flush at 2 kHz), so the
//! figures are the daemon's, not those of one big chunk.
//!
//! `cargo run --release -p pendubot-log --example log_bytes -- LOG.mcap [--chunk N]`
//!
//! A field's cost is the baseline minus the file without it (a field left out is zero, which
//! protobuf does not write). The MCAP message index, 16 bytes a message whatever the content,
//! is no longer written (issue 21); what it would cost is reported apart.

use std::path::{Path, PathBuf};
use std::time::Duration;

use pendubot_log::{
    Compression, LogEvent, ModeChange, Record, RingSink, SceneOptions, StateSample, WriterHandle,
    WriterOptions, read_log, spawn_writer,
};

/// One way of writing the log.
struct Variant {
    name: &'static str,
    edit: fn(&mut StateSample),
    scene: bool,
    zstd_level: Option<u32>,
    chunk_factor: u64,
    config: bool,
}

fn unchanged(_: &mut StateSample) {}

fn base() -> Variant {
    Variant {
        name: "as written",
        edit: unchanged,
        scene: true,
        zstd_level: None,
        chunk_factor: 1,
        config: true,
    }
}

/// Writes `records` to `path` the way `v` says; returns the file's size.
fn write(
    path: &Path,
    records: &[Record],
    config: &str,
    scene: SceneOptions,
    chunk: u64,
    v: &Variant,
) -> u64 {
    let _ = std::fs::remove_file(path);
    let mut opts = WriterOptions {
        compression: Compression::Zstd,
        // Chunks closed by sample count only (the daemon's 500 ms at 2 kHz by default).
        flush_interval: Duration::from_secs(3600),
        chunk_states: Some(chunk * v.chunk_factor),
        queue_capacity: 64 * 1024,
        config_toml: if v.config {
            config.into()
        } else {
            String::new()
        },
        scene: SceneOptions {
            rate_hz: if v.scene { scene.rate_hz } else { 0.0 },
            ..scene
        },
        ..WriterOptions::default()
    };
    if let Some(l) = v.zstd_level {
        opts.zstd_level = l;
    }
    let (handle, mut sink): (WriterHandle, RingSink) = spawn_writer(path, opts).unwrap();
    for r in records {
        let mut r = *r;
        if let Record::State(s) = &mut r {
            (v.edit)(s);
        }
        sink.push_blocking(&r).unwrap();
    }
    drop(sink);
    handle.join().unwrap().bytes
}

fn leak(s: &str) -> &'static str {
    Box::leak(s.to_string().into_boxed_str())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(log_path) = args.first() else {
        eprintln!("usage: log_bytes LOG.mcap [--chunk N]");
        std::process::exit(2);
    };
    let chunk: u64 = args
        .iter()
        .position(|a| a == "--chunk")
        .and_then(|i| args.get(i + 1))
        .map_or(1_000, |v| v.parse().expect("--chunk N"));
    let log = read_log(log_path).unwrap();
    let config = log.config_toml.clone().unwrap_or_default();
    // The records in time order: states, mode changes, timings, /log lines.
    let mut records: Vec<Record> = log.states.iter().map(|s| Record::State(*s)).collect();
    records.extend(log.modes.iter().map(|m| {
        Record::Mode(ModeChange {
            t: m.t,
            from_q: m.from_q,
            to_q: m.to_q,
            p: m.p,
            reason: leak(&m.reason),
        })
    }));
    records.extend(log.timings.iter().map(|t| Record::Timing(*t)));
    let start = log.start_unix_ns.unwrap_or(0);
    records.extend(log.logs.iter().map(|l| {
        Record::Log(LogEvent {
            t: l.log_time_ns.saturating_sub(start) as f64 * 1e-9,
            level: l.level,
            message: leak(&l.message),
            value: f64::NAN,
        })
    }));
    records.sort_by(|a, b| a.t().total_cmp(&b.t()));
    let n = log.states.len() as f64;
    let scene = SceneOptions::default();
    let variants = [
        base(),
        Variant {
            name: "without x_hat angles",
            edit: |s| {
                s.x_hat[0] = 0.0;
                s.x_hat[2] = 0.0
            },
            ..base()
        },
        Variant {
            name: "without x_hat rates",
            edit: |s| {
                s.x_hat[1] = 0.0;
                s.x_hat[3] = 0.0
            },
            ..base()
        },
        Variant {
            name: "without phi_meas",
            edit: |s| s.phi_meas = [0.0; 2],
            ..base()
        },
        Variant {
            name: "without u",
            edit: |s| s.u = 0.0,
            ..base()
        },
        Variant {
            name: "without q, p",
            edit: |s| {
                s.q = 0;
                s.p = 0
            },
            ..base()
        },
        Variant {
            name: "without tau",
            edit: |s| s.tau = 0.0,
            ..base()
        },
        Variant {
            name: "without v_u, v_r, w_r",
            edit: |s| {
                s.v_u = 0.0;
                s.v_r = 0.0;
                s.w_r = 0.0
            },
            ..base()
        },
        Variant {
            name: "without the scene",
            scene: false,
            ..base()
        },
        Variant {
            name: "without the configuration",
            config: false,
            ..base()
        },
        Variant {
            name: "zstd level 1",
            zstd_level: Some(1),
            ..base()
        },
        Variant {
            name: "zstd level 6",
            zstd_level: Some(6),
            ..base()
        },
        Variant {
            name: "zstd level 9",
            zstd_level: Some(9),
            ..base()
        },
        Variant {
            name: "chunks of 2x the states",
            chunk_factor: 2,
            ..base()
        },
        Variant {
            name: "chunks of 4x the states",
            chunk_factor: 4,
            ..base()
        },
    ];
    let path: PathBuf = std::env::temp_dir().join(format!("log-bytes-{}.mcap", std::process::id()));
    let messages = records.len() as f64 + log.scene_messages as f64;
    println!(
        "{log_path}: {} states, {} scene, {} other messages; configuration {} bytes; chunks of {chunk} states",
        log.states.len(),
        log.scene_messages,
        records.len() - log.states.len(),
        config.len()
    );
    println!(
        "MCAP message index (not written since issue 21): 16 bytes a message would be {:.2} bytes per state",
        16.0 * messages / n
    );
    println!("| variant | bytes | bytes per state | difference |");
    println!("| --- | ---: | ---: | ---: |");
    let mut base_bytes = 0.0;
    for v in &variants {
        let bytes = write(&path, &records, &config, scene, chunk, v);
        let per = bytes as f64 / n;
        if v.name == base().name {
            base_bytes = per;
        }
        println!(
            "| {} | {bytes} | {per:.2} | {:+.2} |",
            v.name,
            per - base_bytes
        );
    }
    let _ = std::fs::remove_file(&path);
}

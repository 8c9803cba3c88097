//! Throughput of the logging path: samples/s from `push` through the writer thread into an MCAP
//! file (protobuf encoding, chunking, compression, scene derivation at 50 Hz, timing at 1 Hz,
//! final summary), and bytes per state sample with all topics included. Run briefly:
//! `cargo bench -p pendubot-log --bench writer -- --warm-up-time 1 --measurement-time 5`.
//!
//! The samples look like a rig's: an encoder of 4096 counts per revolution for `phi_meas`, an
//! estimate with noise on it, a noisy torque, as in a balanced hold (the worst case for
//! compression: nothing repeats).

use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use pendubot_log::{
    Compression, LogSink, Record, StateSample, Stats, TimingSnapshot, WriterOptions, spawn_writer,
};

/// 30 s at 2 kHz.
const N: u64 = 60_000;

/// A deterministic noise in [-1, 1] (xorshift).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

fn samples() -> Vec<Record> {
    let count = std::f64::consts::TAU / 4096.0;
    let mut noise = Noise(0x9e37_79b9_7f4a_7c15);
    let mut out = Vec::with_capacity(N as usize + 64);
    for k in 0..N {
        let t = k as f64 * 0.0005;
        let phi1 = 0.01 * (3.0 * t).sin() + 2e-3 * noise.next();
        let phi2 = -0.02 * (3.0 * t).sin() + 2e-3 * noise.next();
        out.push(Record::State(StateSample {
            t,
            x_hat: [
                phi1,
                0.03 * (3.0 * t).cos() + 0.05 * noise.next(),
                phi2,
                -0.06 * (3.0 * t).cos() + 0.05 * noise.next(),
            ],
            phi_meas: [
                (phi1 / count).round() * count,
                (phi2 / count).round() * count,
            ],
            u: 0.3 * (3.0 * t).sin() + 0.05 * noise.next(),
            q: -3,
            p: 1,
            tau: t,
            v_u: 1e-3 * (1.0 + noise.next().abs()),
            v_r: 50.0 + noise.next(),
            w_r: 0.4 + 1e-3 * noise.next(),
        }));
        if k % 2000 == 1999 {
            let st = Stats {
                min: 2_000 + (noise.next().abs() * 500.0) as u64,
                p50: 6_000,
                p99: 30_000,
                max: 60_000 + (noise.next().abs() * 9e3) as u64,
            };
            out.push(Record::Timing(TimingSnapshot {
                t,
                cycles: 2000,
                overruns: 0,
                skipped: 0,
                drops: 0,
                latency_ns: st,
                compute_ns: st,
            }));
        }
    }
    out
}

fn bench_path(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "pendubot-log-bench-{}-{tag}.mcap",
        std::process::id()
    ))
}

/// Writes the records to a fresh file and returns its size in bytes.
fn write_run(path: &PathBuf, records: &[Record], compression: Compression) -> u64 {
    let _ = std::fs::remove_file(path);
    let opts = WriterOptions {
        compression,
        queue_capacity: records.len() + 16,
        flush_interval: Duration::from_millis(500),
        ..WriterOptions::default()
    };
    let (handle, mut sink) = match spawn_writer(path, opts) {
        Ok(x) => x,
        Err(e) => panic!("{e}"),
    };
    for r in records {
        let _ = sink.push(r);
    }
    drop(sink);
    match handle.join() {
        Ok(stats) => stats.bytes,
        Err(e) => panic!("{e}"),
    }
}

fn writer(c: &mut Criterion) {
    let records = samples();
    let mut group = c.benchmark_group("mcap_writer");
    group.throughput(Throughput::Elements(N));
    group.sample_size(10);
    for (name, compression) in [("zstd", Compression::Zstd), ("none", Compression::None)] {
        let path = bench_path(name);
        let bytes = write_run(&path, &records, compression);
        eprintln!(
            "{name}: {bytes} bytes for {N} state samples (30 s at 2 kHz) = {:.1} bytes/sample \
             (all topics: state, scene at 30 Hz, timing at 1 Hz, file head and summary)",
            bytes as f64 / N as f64
        );
        group.bench_function(name, |b| b.iter(|| write_run(&path, &records, compression)));
        let _ = std::fs::remove_file(&path);
    }
    group.finish();
}

criterion_group!(benches, writer);
criterion_main!(benches);

//! Throughput of the logging path: samples/s from `push` through the writer thread into an MCAP
//! file (JSON encoding, chunking, compression, scene derivation, final summary), and bytes per
//! sample. Run briefly: `cargo bench -p pendubot-log --bench writer -- --warm-up-time 1
//! --measurement-time 3`.

use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use pendubot_log::{Compression, LogSink, Record, StateSample, WriterOptions, spawn_writer};

const N: u64 = 20_000;

fn sample(k: u64) -> StateSample {
    let t = k as f64 * 0.0005;
    StateSample {
        t,
        x_hat: [t.sin(), t.cos(), 0.3 * t.sin(), -t.cos()],
        phi_meas: [t.sin(), 0.3 * t.sin()],
        u: 2.0 * t.cos(),
        q: -3,
        p: 1,
        tau: t,
        v_u: 0.01 * t,
        v_r: 1.0 + t,
        w_r: 0.5 * t,
    }
}

fn bench_path(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "pendubot-log-bench-{}-{tag}.mcap",
        std::process::id()
    ))
}

/// Writes N samples to a fresh file and returns its size in bytes.
fn write_run(path: &PathBuf, compression: Compression) -> u64 {
    let _ = std::fs::remove_file(path);
    let opts = WriterOptions {
        compression,
        queue_capacity: N as usize + 16,
        flush_interval: Duration::from_millis(500),
        ..WriterOptions::default()
    };
    let (handle, mut sink) = match spawn_writer(path, opts) {
        Ok(x) => x,
        Err(e) => panic!("{e}"),
    };
    for k in 0..N {
        let _ = sink.push(&Record::State(sample(k)));
    }
    drop(sink);
    match handle.join() {
        Ok(stats) => stats.bytes,
        Err(e) => panic!("{e}"),
    }
}

fn writer(c: &mut Criterion) {
    let mut group = c.benchmark_group("mcap_writer");
    group.throughput(Throughput::Elements(N));
    group.sample_size(10);
    for (name, compression) in [("zstd", Compression::Zstd), ("none", Compression::None)] {
        let path = bench_path(name);
        let bytes = write_run(&path, compression);
        eprintln!(
            "{name}: {bytes} bytes for {N} state samples = {:.1} bytes/sample (incl. scene at 50 Hz)",
            bytes as f64 / N as f64
        );
        group.bench_function(name, |b| b.iter(|| write_run(&path, compression)));
        let _ = std::fs::remove_file(&path);
    }
    group.finish();
}

criterion_group!(benches, writer);
criterion_main!(benches);

//! Benchmarks of `f(x, u)` and one RK4 step (issue 2); figures in `docs/performance.md`.
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector2;
use pendubot_model::{State, TS_PAPER, Theta, rk4_step};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let th = Theta::PAPER;
    let x = State::new(0.4, -1.0, 2.2, 3.0);
    c.bench_function("f(x, u)", |b| {
        b.iter(|| black_box(&th).f(black_box(&x), black_box(0.3)))
    });
    c.bench_function("rk4 step", |b| {
        b.iter(|| {
            rk4_step(
                black_box(&th),
                black_box(&x),
                black_box(0.3),
                Vector2::zeros(),
                TS_PAPER,
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

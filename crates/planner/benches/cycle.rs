//! Benchmark of issue 14: one planning cycle of the iLQR planner on the repository's
//! configuration with the planner on (its `[planner]` settings), cold (no previous plan, the
//! pulse candidates) and warm (replanning 20 ms into a plan, the receding-horizon case that
//! runs at 50 Hz). Figures go to docs/performance.md.

use criterion::{Criterion, criterion_group, criterion_main};
use pendubot_config::{Override, ScheduleRequirement, load};
use pendubot_model::State;
use pendubot_planner::{Planner, Target};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
    let on = [Override::parse("planner.enabled=true").expect("override")];
    let config = load(&path, &on, ScheduleRequirement::Required).expect("the configuration");
    let params = config.hybrid_params().expect("schedules");
    let settings = params.planner.expect("planner on").settings;
    let target = Target::of(&params);
    // A start far from everything: link 1 sideways and moving, link 2 folded.
    let x0 = State::new(1.8, 2.0, -1.0, -3.0);

    let mut planner = Planner::new(settings, target.clone());
    let mut plan = planner.empty_plan();
    c.bench_function("planning cycle, cold start", |b| {
        b.iter(|| {
            planner.reset();
            black_box(planner.plan(black_box(&x0), 0.0, &mut plan))
        })
    });

    // Warm: a plan from x0, then every iteration replans 20 ms later from where it said the
    // arm would be (a fresh copy of the first plan each time, so every iteration does the
    // same work).
    let mut first = Planner::new(settings, target);
    let mut plan0 = first.empty_plan();
    first.plan(&x0, 0.0, &mut plan0);
    let x1 = plan0.x_at(0.02);
    c.bench_function("planning cycle, warm (replan after 20 ms)", |b| {
        b.iter_batched_ref(
            || (first.clone(), first.empty_plan()),
            |(p, out)| black_box(p.plan(black_box(&x1), 0.02, out)),
            criterion::BatchSize::LargeInput,
        )
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);

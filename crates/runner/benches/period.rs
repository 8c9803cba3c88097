//! Benchmarks of issue 3 and 9: one controller period (observer + supervisor + law,
//! `Hybrid::step`) caught at A_u and during a tracked throw,
//! one whole control period on the simulated board (plus the true plant's four RK4 steps), and a
//! 30 s swing-up simulated in virtual time. Figures go to docs/performance.md.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector2;
use pendubot_config::{ScheduleRequirement, load};
use pendubot_control::{Hybrid, Q};
use pendubot_daq::sim::SimBoard;
use pendubot_model::{Equilibrium, State};
use pendubot_runner::ControlLoop;
use pendubot_runner::sim::{SimRun, simulate};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
    let config =
        load(&path, &[], ScheduleRequirement::Required).expect("the repository configuration");
    let params = config.hybrid_params().expect("schedules");

    // The controller alone, caught at A_u (the state it spends most periods in).
    let mut h = Hybrid::new(params.clone());
    let y = Vector2::new(0.01, -0.01);
    for _ in 0..10 {
        h.step(y);
    }
    c.bench_function("controller period (Hybrid::step)", |b| {
        b.iter(|| black_box(h.step(black_box(y))))
    });

    // The controller during a tracked throw: measured at A_r, it throws α_r→u, never lands,
    // times out after τ_r→u and throws again, so nearly every period tracks x*(τ), u*(τ), K(τ).
    let mut h = Hybrid::new(params.clone());
    let y = Vector2::new(std::f64::consts::PI, 0.0);
    for _ in 0..10 {
        h.step(y);
    }
    assert_eq!(
        h.mode().q,
        Q::ThrowRToU,
        "the bench must run in the throw mode"
    );
    c.bench_function("controller period in a tracked throw (Hybrid::step)", |b| {
        b.iter(|| black_box(h.step(black_box(y))))
    });

    // The controller during a planned throw (issue 14): a plan from a far start, the arm
    // measured on it; each iteration steps a fresh copy of a controller that has just entered
    // the planned throw, so every measured period tracks the plan.
    let far = State::new(1.8, 2.0, -1.0, -3.0);
    let mut planner = pendubot_planner::Planner::new(
        params.planner.expect("the planner is on").settings,
        pendubot_planner::Target::of(&params),
    );
    let mut plan = planner.empty_plan();
    let mut h = Hybrid::new(params.clone());
    h.step(Vector2::new(far[0], far[2]));
    let land = params.planner.expect("on").rules.land_fraction * params.sets.c_u;
    for _ in 0..20 {
        // Warm cycles from the same estimate until the plan lands.
        planner.plan(&h.x_hat(), h.time() + params.ts, &mut plan);
        if plan.v_end <= land {
            break;
        }
    }
    let y = Vector2::new(plan.x[0][0], plan.x[0][2]);
    let entered = (0..20).any(|_| h.step_with_plan(y, Some(&plan)).mode.q.is_planned());
    assert!(entered, "the bench must run in the planned throw");
    // Each measured period re-stamps the plan as made for that period, so the controller stays
    // in the planned throw; copies of the controller are made outside the timing.
    let ts = params.ts;
    c.bench_function(
        "controller period in a planned throw (Hybrid::step_with_plan)",
        |b| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                let mut done = 0;
                while done < iters {
                    let mut hh = h.clone();
                    let n = (iters - done).min(1000);
                    let start = std::time::Instant::now();
                    for _ in 0..n {
                        plan.t0 = hh.time() + ts;
                        black_box(hh.step_with_plan(black_box(y), Some(&plan)));
                    }
                    total += start.elapsed();
                    assert_eq!(hh.mode().q, Q::Planned, "left the planned throw");
                    done += n;
                }
                total
            })
        },
    );

    let board = SimBoard::new(
        config.sim.clone(),
        params.ts,
        Equilibrium::Rest.state(),
        Vec::new(),
    )
    .expect("board");
    let mut lp = ControlLoop::new(board, Hybrid::new(params.clone()));
    c.bench_function("control period on the simulated board", |b| {
        b.iter(|| black_box(lp.period().ok()))
    });

    let mut g = c.benchmark_group("swing-up");
    g.sample_size(20);
    let run = SimRun {
        x0: State::new(1.8, 2.0, -1.0, -3.0),
        duration_s: 30.0,
        pulses: Vec::new(),
        safety: None,
    };
    g.bench_function("30 s simulated from a far start", |b| {
        b.iter(|| {
            simulate(params.clone(), config.sim.clone(), &run, |_, _| {})
                .expect("sim")
                .upright
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

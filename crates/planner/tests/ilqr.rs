//! The planner on the controller's own model (no observer, no board): receding-horizon plans
//! tracked at T_s land in the upright catch set from random starts, inside the torque limit.

use pendubot_config::{Override, ScheduleRequirement, load};
use pendubot_control::{HybridParams, Plan};
use pendubot_model::{State, rk4_step};
use pendubot_planner::{Planner, Target};
use std::path::Path;

fn params(extra: &[&str]) -> HybridParams {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
    let mut o = vec![Override::parse("planner.enabled=true").unwrap()];
    o.extend(extra.iter().map(|s| Override::parse(s).unwrap()));
    load(&path, &o, ScheduleRequirement::Optional)
        .unwrap()
        .hybrid_params()
        .unwrap()
}

/// Plans every 20 ms from the true state, tracks the latest plan at T_s on the model, and
/// returns the time V_u first drops to c_u (None within 4 s) and the largest command.
fn land(p: &HybridParams, x0: State) -> (Option<f64>, f64) {
    let settings = p.planner.unwrap().settings;
    let mut planner = Planner::new(settings, Target::of(p));
    let mut plan: Plan = planner.empty_plan();
    let mut x = x0;
    let mut u_max: f64 = 0.0;
    let steps = (4.0 / p.ts) as usize;
    for k in 0..steps {
        let t = k as f64 * p.ts;
        if p.kappa_u.v(&x) <= p.sets.c_u {
            return (Some(t), u_max);
        }
        if k % 40 == 0 {
            planner.plan(&x, t, &mut plan);
            assert!(plan.u.len() <= plan.u.capacity() && plan.x.len() == plan.u.len() + 1);
        }
        let u = plan.law(&x, t).clamp(-p.torque_limit_nm, p.torque_limit_nm);
        u_max = u_max.max(plan.u.iter().fold(0.0, |m: f64, v| m.max(v.abs())));
        x = rk4_step(&p.theta, &x, u, nalgebra::Vector2::zeros(), p.ts);
    }
    (None, u_max)
}

#[test]
fn receding_horizon_plans_land_from_random_starts_within_the_torque_limit() {
    let p = params(&[]);
    let mut rng = fastrand::Rng::with_seed(14);
    let pi = std::f64::consts::PI;
    let mut times = Vec::new();
    for i in 0..20 {
        let x0 = State::new(
            rng.f64() * 2.0 * pi - pi,
            rng.f64() * 10.0 - 5.0,
            rng.f64() * 2.0 * pi - pi,
            rng.f64() * 10.0 - 5.0,
        );
        let (t, u_max) = land(&p, x0);
        assert!(
            u_max <= p.torque_limit_nm + 1e-12,
            "u* beyond the limit: {u_max}"
        );
        times.push(t.unwrap_or_else(|| panic!("start {i} {x0:?} did not land in 4 s")));
    }
    times.sort_by(f64::total_cmp);
    assert!(times[10] < 1.5, "median landing {} s", times[10]);
}

/// Issue 24: the time objective lands sooner than the effort one from the same starts (the
/// median over 12), every plan inside the torque limit.
#[test]
fn the_time_objective_lands_sooner_than_the_effort_one() {
    let mut rng = fastrand::Rng::with_seed(24);
    let pi = std::f64::consts::PI;
    let starts: Vec<State> = (0..12)
        .map(|_| {
            State::new(
                rng.f64() * 2.0 * pi - pi,
                rng.f64() * 10.0 - 5.0,
                rng.f64() * 2.0 * pi - pi,
                rng.f64() * 10.0 - 5.0,
            )
        })
        .collect();
    let median = |objective: &str| {
        let p = params(&[&format!("planner.objective=\"{objective}\"")]);
        let mut times: Vec<f64> = starts
            .iter()
            .map(|x0| {
                let (t, u_max) = land(&p, *x0);
                assert!(
                    u_max <= p.torque_limit_nm + 1e-12,
                    "{objective}: u* {u_max}"
                );
                t.unwrap_or_else(|| panic!("{objective}: {x0:?} did not land in 4 s"))
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times[times.len() / 2]
    };
    let (time, effort) = (median("time"), median("effort"));
    assert!(
        time < 0.9 * effort,
        "median landing: time {time:.3} s, effort {effort:.3} s"
    );
}

#[test]
fn a_cycle_after_a_plan_starts_warm_and_a_reset_starts_cold() {
    let p = params(&[]);
    let mut planner = Planner::new(p.planner.unwrap().settings, Target::of(&p));
    let mut plan = planner.empty_plan();
    let x0 = State::new(pendubot_model::wrap_angle(3.0), 0.0, 0.2, 0.0);
    let first = planner.plan(&x0, 0.0, &mut plan);
    assert!(!first.warm);
    assert_eq!(plan.t0, 0.0);
    assert_eq!(plan.x[0], x0);
    let x1 = plan.x_at(0.02);
    let second = planner.plan(&x1, 0.02, &mut plan);
    assert!(second.warm && second.cost.is_finite());
    // Warm, it keeps the end time of the first plan (a shrinking horizon) when that landed.
    if first.v_end <= p.sets.c_u {
        assert!((plan.t_end() - (0.02 + plan.duration())).abs() < 1e-9);
    }
    planner.reset();
    assert!(!planner.plan(&x1, 0.04, &mut plan).warm);
}

/// The daemon's arrangement on a real clock: the planner on its own thread, a loop stepping
/// the controller every 0.5 ms on the model, estimates and plans through the triple buffers.
#[test]
fn the_planner_thread_feeds_plans_to_a_loop_on_the_real_clock() {
    use pendubot_control::{Hybrid, Law};
    use pendubot_planner::PlanSource;
    use pendubot_planner::handoff::{Pacing, channel, spawn};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::Duration;
    let p = params(&[]);
    let (mut loop_side, planner_side) = channel(&p, Pacing::RealTime).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let thread = spawn(
        planner_side,
        Pacing::RealTime,
        Duration::from_millis(20),
        stop.clone(),
        || {},
        |_| {},
    )
    .unwrap();
    let mut h = Hybrid::new(p.clone());
    let mut x = State::new(1.8, 2.0, -1.0, -3.0);
    let mut u = 0.0;
    let mut ids = Vec::new();
    for k in 0..4000 {
        x = rk4_step(&p.theta, &x, u, nalgebra::Vector2::zeros(), p.ts);
        let plan = loop_side.before(k, None);
        if let Some(plan) = plan
            && ids.last() != Some(&plan.id)
        {
            ids.push(plan.id);
        }
        let out = h.step_with_plan(nalgebra::Vector2::new(x[0], x[2]), plan);
        loop_side.after(k, &h.estimate().unwrap());
        u = out.u;
        if out.mode.q.is_upright() {
            break;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    stop.store(true, Ordering::Relaxed);
    let stats = thread.join().unwrap();
    assert!(stats.cycles >= 1, "the planner thread never ran a cycle");
    assert!(!ids.is_empty(), "no plan reached the loop");
    assert!(
        ids.windows(2).all(|w| w[0] < w[1]),
        "plans out of order: {ids:?}"
    );
}

/// A planner thread that panics is seen by the loop at its next period: `lost` says so once,
/// no plan is offered from then on (the controller keeps to the paper's path), and the
/// thread's statistics say it panicked.
#[test]
fn a_planner_thread_that_panics_is_seen_at_the_next_period_and_offers_no_plans() {
    use pendubot_control::{Hybrid, Law};
    use pendubot_planner::PlanSource;
    use pendubot_planner::handoff::{Pacing, channel, spawn};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::{Duration, Instant};
    let p = params(&[]);
    let (mut loop_side, planner_side) = channel(&p, Pacing::RealTime).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let thread = spawn(
        planner_side,
        Pacing::RealTime,
        Duration::from_millis(20),
        stop.clone(),
        || {},
        |wakeups| {
            if wakeups >= 3 {
                panic!("injected planner panic");
            }
        },
    )
    .unwrap();
    let mut h = Hybrid::new(p.clone());
    let mut x = State::new(1.8, 2.0, -1.0, -3.0);
    let mut u = 0.0;
    let mut lost_at = None;
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut k = 0u64;
    while lost_at.is_none() && Instant::now() < deadline {
        let dead_before = thread.is_finished();
        if loop_side.lost() {
            lost_at = Some(k);
        } else {
            // The thread had ended before this period's check: the check must have seen it.
            assert!(
                !dead_before,
                "the loop did not see a dead planner at period {k}"
            );
        }
        x = rk4_step(&p.theta, &x, u, nalgebra::Vector2::zeros(), p.ts);
        let plan = loop_side.before(k, None);
        let out = h.step_with_plan(nalgebra::Vector2::new(x[0], x[2]), plan);
        loop_side.after(k, &h.estimate().unwrap());
        u = out.u;
        k += 1;
        std::thread::sleep(Duration::from_micros(500));
    }
    assert!(lost_at.is_some(), "the planner's death was never seen");
    assert!(!loop_side.lost(), "a death is reported once");
    assert!(
        loop_side.before(k, None).is_none(),
        "a dead planner offers a plan"
    );
    stop.store(true, Ordering::Relaxed);
    let stats = thread
        .join()
        .expect("the panic is caught inside the thread");
    assert!(stats.panicked);
    assert!(stats.cycles <= 3, "{} cycles in 3 wake-ups", stats.cycles);
}

/// Issue 23, row 2: a cycle stops at its budget of work, whatever the settings, and still
/// hands on a whole plan (the best trajectory so far); HEAVY's settings are in range, so the
/// configuration's own check is left out here (`load` would refuse them).
#[test]
fn row2_a_cycle_ends_at_its_work_budget_with_a_whole_plan() {
    use pendubot_planner::Budget;
    use pendubot_planner::budget::indivisible_work;
    let p = params(&[]);
    let heavy = pendubot_control::PlannerSettings {
        dt_s: 0.0005,
        horizon_s: 10.0,
        max_horizon_s: 10.0,
        iterations: 1000,
        every_periods: 1,
        ..p.planner.unwrap().settings
    };
    let x0 = State::new(1.8, 2.0, -1.0, -3.0);
    for settings in [p.planner.unwrap().settings, heavy] {
        let limit = 5_000;
        let mut planner = Planner::new(settings, Target::of(&p));
        let mut plan = planner.empty_plan();
        let c = planner.plan_within(&x0, 0.0, &mut plan, &Budget::Work(limit));
        assert!(c.over_budget && !c.cancelled, "{c:?}");
        assert!(
            c.work <= limit + indivisible_work(&settings),
            "{} units against {limit} + {}",
            c.work,
            indivisible_work(&settings)
        );
        assert!(!plan.u.is_empty() && plan.x.len() == plan.u.len() + 1);
        assert!(plan.u.iter().all(|u| u.abs() <= p.torque_limit_nm));
        // Unbounded, the same start does more.
        let mut free = Planner::new(settings, Target::of(&p));
        let mut out = free.empty_plan();
        if settings.iterations < 100 {
            let all = free.plan(&x0, 0.0, &mut out);
            assert!(all.work > limit && !all.over_budget, "{all:?}");
        }
    }
}

/// Issue 23, row 1: a stop cancels a cycle on the real clock: nothing is handed on.
#[test]
fn row1_a_stop_cancels_a_real_clock_cycle_and_leaves_no_plan() {
    use pendubot_planner::Budget;
    use std::sync::atomic::AtomicBool;
    let p = params(&[]);
    let settings = p.planner.unwrap().settings;
    let stop = AtomicBool::new(true);
    let budget = Budget::Clock {
        deadline: std::time::Instant::now() + std::time::Duration::from_secs(60),
        stop: &stop,
    };
    let mut planner = Planner::new(settings, Target::of(&p));
    let mut plan = planner.empty_plan();
    let c = planner.plan_within(&State::new(1.8, 2.0, -1.0, -3.0), 0.0, &mut plan, &budget);
    assert!(c.cancelled && !c.over_budget, "{c:?}");
    assert!(plan.u.is_empty() && plan.v_end.is_infinite());
    // (The first cold candidate runs whatever the budget; only it.)
    assert!(c.work < 4 * planner_knots(&settings), "{c:?}");
}

fn planner_knots(s: &pendubot_control::PlannerSettings) -> u64 {
    (s.horizon_s / s.dt_s).round() as u64 * 10
}

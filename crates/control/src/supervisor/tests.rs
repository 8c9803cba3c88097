//! The supervisor's unit tests: the jump table, the families and the planned throw.

use super::*;
use crate::observer::{L_PAPER, gain_from_rows};
use crate::schedule::Schedule;
use nalgebra::Matrix4;
use pendubot_model::Equilibrium;

/// The DARE solutions of the paper's design (docs/paper-notes: P_u, P_r).
#[rustfmt::skip]
pub(crate) fn paper_params() -> HybridParams {
    let p_u = Matrix4::new(
        1446590.0, 249952.0, 1299749.0, 140735.0,
        249952.0, 43934.0, 226931.0, 24714.0,
        1299749.0, 226931.0, 1191330.0, 127912.0,
        140735.0, 24714.0, 127912.0, 13954.0,
    );
    let p_r = Matrix4::new(
        100810.0, -762.2, 81924.0, -263.0,
        -762.2, 3403.8, -3089.4, 1838.2,
        81924.0, -3089.4, 90700.0, -1487.9,
        -263.0, 1838.2, -1487.9, 1043.4,
    );
    let sched = |v: f64| Schedule::open_loop(vec![v; 10], 0.0005);
    HybridParams {
        theta: Theta::PAPER,
        ts: 0.0005,
        torque_limit_nm: 10.0,
        kappa_u: Stabilizer::new(Equilibrium::Upright, [-91.75, -15.22, -89.15, -10.63], p_u),
        kappa_r: Stabilizer::new(Equilibrium::Rest, [-6.683, 1.950, -9.300, -0.9662], p_r),
        kappa0: Bootstrap { lambda: 0.2 },
        l: gain_from_rows(&L_PAPER),
        l_throw: None,
        delays: Vec::new(),
        velocity_filter_s: 0.0,
        sets: Sets {
            c_hat_u: 15000.0, c_u: 14250.0, c_hat_r: 1000.0, c_r: 950.0,
            c_r_to_u: 1e-4, c_ur_to_r: 0.1, c_ru_to_r: 0.1, rho_ur: 0.3, rho_ru: 0.3,
            tau_r_to_u: 1.5, tau_ur_to_r: 2.0, tau_ru_to_r: 2.0,
        },
        schedules: Schedules::single(sched(1.0), sched(2.0), sched(3.0)),
        tracking: Tracking::OpenLoop,
        planner: None,
        family_retries: 1,
    }
}

const Q_U: Mode = Mode {
    q: Q::CatchUpright,
    p: 1,
};
const Q_R: Mode = Mode {
    q: Q::CatchRest,
    p: 1,
};
const REC: Mode = Mode {
    q: Q::Recovery,
    p: 1,
};
const THROW_RU: Mode = Mode {
    q: Q::ThrowRToU,
    p: 1,
};

fn x(a: f64, b: f64, c: f64, d: f64) -> State {
    State::new(a, b, c, d)
}

/// A state on the ray from `A` in direction `dir` with `V = level` under `k`.
fn at_level(k: &Stabilizer, dir: State, level: f64) -> State {
    let a = k.at.state();
    let v1 = dir.dot(&(k.p * dir));
    a + dir * (level / v1).sqrt()
}

#[test]
fn every_reason_prints_its_own_text() {
    use Reason::*;
    let all = [
        Start,
        LeaveUpright,
        LeaveRest,
        ThrowFromRest,
        CatchUpright,
        CatchRest,
        TimeOutRToU,
        TimeOutUrToR,
        TimeOutRuToR,
        ThrowFromUr,
        ThrowFromRu,
        PlanEntry,
        PlanStale,
        PlanFunnel,
        PlanTimeOut,
        ExcitationStart,
        ExcitationDone,
    ];
    let texts: std::collections::HashSet<&str> = all.iter().map(|r| r.as_str()).collect();
    assert_eq!(texts.len(), all.len(), "two reasons print alike");
    assert_eq!(CatchUpright.to_string(), "D_c: V_u <= c_u");
    let timeouts: Vec<_> = all.iter().filter(|r| r.is_time_out()).collect();
    assert_eq!(
        timeouts,
        [&TimeOutRToU, &TimeOutUrToR, &TimeOutRuToR, &PlanTimeOut]
    );
}

#[test]
fn recovery_catches_upright_before_rest_and_rest_before_throws() {
    let h = Hybrid::new(paper_params());
    let pi = std::f64::consts::PI;
    assert_eq!(
        h.jump_from(REC, &x(0.01, 0.0, 0.0, 0.0), 0.0).unwrap().0.q,
        Q::CatchUpright
    );
    // A_r lies in S_r→u and in D_2^c; from recovery the catch comes first.
    let (to, why) = h.jump_from(REC, &x(pi, 0.0, 0.0, 0.0), 0.0).unwrap();
    assert_eq!((to.q, why), (Q::CatchRest, Reason::CatchRest));
    assert_eq!(
        h.jump_from(REC, &x(0.0, 0.0, pi, 0.0), 0.0).unwrap().0,
        Mode {
            q: Q::ThrowFromSaddle,
            p: 1
        }
    );
    assert_eq!(
        h.jump_from(REC, &x(pi, 0.0, pi, 0.0), 0.0).unwrap().0,
        Mode {
            q: Q::ThrowFromSaddle,
            p: 2
        }
    );
    // Far from everything: stay in recovery.
    assert_eq!(h.jump_from(REC, &x(1.5, 3.0, -1.0, 2.0), 0.0), None);
}

#[test]
fn saddle_sets_are_local_to_their_node() {
    let h = Hybrid::new(paper_params());
    let pi = std::f64::consts::PI;
    // |W_ur| ≤ 0.1 alone holds at many points far from A_ur; the box keeps them out.
    let far = x(1.2, 0.0, pi - 1.2 + 0.6, 0.0);
    let w = h.params().theta.w_ur(&far);
    assert!(!h.in_s_ur_to_r(&far), "W_ur = {w}");
    assert!(h.in_s_ur_to_r(&x(0.05, 0.0, pi - 0.05, 0.0)));
    assert!(!h.in_s_ur_to_r(&x(0.05, 5.0, pi - 0.05, 0.0)), "too fast");
    assert!(h.in_s_ru_to_r(&x(-pi + 0.02, 0.0, pi, 0.0)));
    assert!(
        !h.in_s_ru_to_r(&x(pi, 0.0, 0.0, 0.0)),
        "A_r is not near A_ru"
    );
}

#[test]
fn catch_at_rest_throws_from_s_r_to_u_and_leaves_above_c_hat_r() {
    let h = Hybrid::new(paper_params());
    let k = &h.params().kappa_r;
    let a_r = Equilibrium::Rest.state();
    assert_eq!(
        h.jump_from(Q_R, &a_r, 0.0).unwrap(),
        (THROW_RU, Reason::ThrowFromRest)
    );
    let dir = x(0.1, 0.3, -0.05, 0.2);
    // Hysteresis: between c_r and ĉ_r nothing happens from either side.
    let mid = at_level(k, dir, 975.0);
    assert_eq!(h.jump_from(Q_R, &mid, 0.0), None);
    assert_eq!(h.jump_from(REC, &mid, 0.0), None);
    let out = at_level(k, dir, 1000.5);
    assert_eq!(h.jump_from(Q_R, &out, 0.0).unwrap().0, REC);
    let inside = at_level(k, dir, 949.0);
    assert_eq!(h.jump_from(REC, &inside, 0.0).unwrap().0, Q_R);
}

#[test]
fn upright_hysteresis() {
    let h = Hybrid::new(paper_params());
    let k = &h.params().kappa_u;
    let dir = x(0.01, -0.2, 0.02, 0.5);
    let mid = at_level(k, dir, 14_600.0);
    assert_eq!(h.jump_from(Q_U, &mid, 0.0), None, "stays caught below ĉ_u");
    assert_eq!(h.jump_from(REC, &mid, 0.0), None, "no catch above c_u");
    assert_eq!(
        h.jump_from(Q_U, &at_level(k, dir, 15_001.0), 0.0).unwrap(),
        (REC, Reason::LeaveUpright)
    );
    assert_eq!(
        h.jump_from(REC, &at_level(k, dir, 14_200.0), 0.0)
            .unwrap()
            .0,
        Q_U
    );
}

#[test]
fn throw_time_outs_and_catch_priority() {
    let h = Hybrid::new(paper_params());
    let away = x(2.0, 1.0, 0.5, 0.0);
    assert_eq!(h.jump_from(THROW_RU, &away, 1.49), None);
    assert_eq!(
        h.jump_from(THROW_RU, &away, 1.5).unwrap(),
        (REC, Reason::TimeOutRToU)
    );
    // Landed at the time-out: the catch wins.
    let landed = x(0.01, 0.0, 0.0, 0.0);
    assert_eq!(h.jump_from(THROW_RU, &landed, 1.6).unwrap().0, Q_U);
    // A throw from A_r starts inside D_2^c: it must not be caught back at rest.
    assert_eq!(h.jump_from(THROW_RU, &Equilibrium::Rest.state(), 0.0), None);
    let ur = Mode {
        q: Q::ThrowFromSaddle,
        p: 1,
    };
    let ru = Mode {
        q: Q::ThrowFromSaddle,
        p: 2,
    };
    assert_eq!(h.jump_from(ur, &away, 1.9), None);
    assert_eq!(
        h.jump_from(ur, &away, 2.0).unwrap(),
        (REC, Reason::TimeOutUrToR)
    );
    assert_eq!(
        h.jump_from(ru, &away, 2.0).unwrap(),
        (
            Mode {
                q: Q::Recovery,
                p: 2
            },
            Reason::TimeOutRuToR
        )
    );
    assert_eq!(
        h.jump_from(ru, &Equilibrium::Rest.state(), 0.3).unwrap().0,
        Mode {
            q: Q::CatchRest,
            p: 2
        }
    );
}

#[test]
fn output_follows_eq_9() {
    let h = Hybrid::new(paper_params());
    let x0 = x(0.02, 0.1, -0.01, 0.0);
    assert_eq!(h.law(Q_U, &x0, 0.0), h.params().kappa_u.u(&x0));
    assert_eq!(h.law(THROW_RU, &x0, 0.0), 1.0);
    assert_eq!(
        h.law(
            Mode {
                q: Q::ThrowFromSaddle,
                p: 1
            },
            &x0,
            0.0
        ),
        2.0
    );
    assert_eq!(
        h.law(
            Mode {
                q: Q::ThrowFromSaddle,
                p: 2
            },
            &x0,
            0.0
        ),
        3.0
    );
    assert_eq!(h.law(THROW_RU, &x0, 1.0), 0.0, "after the recording ends");
    assert!((h.law(REC, &x0, 0.0) + 0.2 * 0.1).abs() < 1e-12);
}

#[test]
fn step_reports_start_then_jumps_with_reasons_and_resets_tau() {
    let mut h = Hybrid::new(paper_params());
    let y = Vector2::new(std::f64::consts::PI, 0.0);
    let start = h.step(y);
    assert_eq!(start.jump.unwrap().reason, Reason::Start);
    assert_eq!(start.mode, REC);
    let first = h.step(y);
    assert_eq!(first.jump.unwrap().reason, Reason::CatchRest);
    assert_eq!(first.jump.unwrap().from, REC);
    assert_eq!(first.mode, Q_R);
    assert_eq!(first.tau, 0.0);
    let second = h.step(y);
    assert_eq!(second.mode, THROW_RU);
    assert_eq!(second.u, 1.0);
    let third = h.step(y);
    assert!(third.jump.is_none());
    assert!((third.tau - 0.0005).abs() < 1e-15);
}

#[test]
fn after_skipped_periods_tau_and_the_schedule_index_are_the_time_that_passed() {
    // A throw whose u* is the sample index: after skips, the played sample must be the one
    // of the time that really passed.
    let mut p = paper_params();
    p.schedules.r_to_u = vec![Schedule::open_loop(
        (0..100).map(f64::from).collect(),
        0.0005,
    )];
    p.torque_limit_nm = 1000.0;
    let mut h = Hybrid::new(p.clone());
    let mut skipping = Hybrid::new(p);
    let y = Vector2::new(std::f64::consts::PI, 0.0);
    for hy in [&mut h, &mut skipping] {
        hy.step(y);
        hy.step(y); // catch at rest
        assert_eq!(hy.step(y).mode.q, Q::ThrowRToU, "throwing");
    }
    // 12 periods one by one, against 1 + 3 + 1 + 7 with two stalls.
    let mut last = None;
    for _ in 0..12 {
        last = Some(h.step(y));
    }
    let mut out = None;
    for n in [1, 3, 1, 7] {
        out = Some(skipping.step_elapsed(y, n, None));
    }
    let (a, b) = (last.unwrap(), out.unwrap());
    assert!(
        (a.tau - b.tau).abs() < 1e-12,
        "τ {} against {}",
        a.tau,
        b.tau
    );
    assert_eq!(a.u, b.u, "the schedule sample");
    assert_eq!(a.u, 12.0);
    assert!((h.time() - skipping.time()).abs() < 1e-12);
}

#[test]
fn a_timed_out_throw_moves_on_to_the_next_family_member() {
    let mut p = paper_params();
    p.schedules.r_to_u = vec![
        Schedule::open_loop(vec![1.0; 10], 0.0005),
        Schedule::open_loop(vec![-1.0; 10], 0.0005),
    ];
    p.sets.tau_r_to_u = 0.002;
    let mut h = Hybrid::new(p);
    let y = Vector2::new(std::f64::consts::PI, 0.0);
    h.step(y);
    h.step(y); // catch at rest
    assert_eq!(h.step(y).u, 1.0, "first member");
    assert_eq!(h.members(), [0, 0, 0]);
    // The plant does not move (y stays at A_r): every throw times out. Record the member
    // each throw starts with.
    let mut firsts = Vec::new();
    let mut timeouts = 0;
    for _ in 0..200 {
        let o = h.step(y);
        if let Some(j) = o.jump {
            if j.reason == Reason::TimeOutRToU {
                timeouts += 1;
            }
            if j.to.q == Q::ThrowRToU {
                firsts.push(o.u);
            }
        }
    }
    assert!(timeouts >= 4, "{timeouts} time-outs");
    // The first throw (member 0, above) missed; member 0 is trusted, so it is retried once
    // (1.0); then member 1 (−1.0), which has never landed, is left after its first miss;
    // then member 0 again, with its one retry.
    assert_eq!(&firsts[..4], &[1.0, -1.0, 1.0, 1.0], "{firsts:?}");
}

#[test]
fn a_catch_lost_soon_after_a_throw_also_moves_the_family_on() {
    let mut p = paper_params();
    p.schedules.r_to_u = vec![
        Schedule::open_loop(vec![1.0; 10], 0.0005),
        Schedule::open_loop(vec![-1.0; 10], 0.0005),
    ];
    let mut h = Hybrid::new(p);
    let rest = Vector2::new(std::f64::consts::PI, 0.0);
    h.step(rest);
    h.step(rest);
    assert_eq!(h.step(rest).mode.q, Q::ThrowRToU);
    // The throw "lands" (the arm is measured upright), then the catch is lost at once.
    let landed = (0..2000).any(|_| h.step(Vector2::new(0.0, 0.0)).mode.q.is_upright());
    assert!(landed);
    assert_eq!(h.members()[0], 0);
    let far = Vector2::new(1.0, 1.0);
    let mut lost = false;
    for _ in 0..50 {
        if h.step(far)
            .jump
            .is_some_and(|j| j.reason == Reason::LeaveUpright)
        {
            lost = true;
            break;
        }
    }
    assert!(lost);
    // A lost catch is a miss; member 0 is trusted, so it is kept for one retry.
    assert_eq!(h.members()[0], 0);
    assert_eq!(h.streak[0], 1, "the lost catch counts as a miss");
}

/// A plan of `n` knots of 10 ms that sits at `x` from loop time `t0`, ending with V_u = v_end.
fn still_plan(x: State, t0: f64, v_end: f64, n: usize) -> Plan {
    let mut p = Plan::with_capacity(n, 0.01);
    p.id = 1;
    p.t0 = t0;
    p.x0 = x;
    p.x = vec![x; n + 1];
    p.u = vec![0.5; n];
    p.k = vec![nalgebra::RowVector4::new(1.0, 0.0, 0.0, 0.0); n];
    p.v_end = v_end;
    p
}

fn with_planner() -> HybridParams {
    let mut p = paper_params();
    p.planner = Some(PlannerConfig::default());
    p
}

const PLANNED: Mode = Mode {
    q: Q::Planned,
    p: 1,
};

#[test]
fn a_fresh_landing_plan_near_the_estimate_is_entered_from_recovery_and_rest() {
    let h = Hybrid::new(with_planner());
    let x0 = x(2.0, 0.5, -1.0, 0.0);
    let plan = still_plan(x0, 1.0, 10.0, 100);
    let entry = Some((PLANNED, Reason::PlanEntry));
    assert_eq!(h.jump_with_plan(REC, &x0, 0.0, 1.02, Some(&plan)), entry);
    let rest_mode = Mode {
        q: Q::CatchRest,
        p: 1,
    };
    let near_rest = x(std::f64::consts::PI + 0.01, 0.0, 0.0, 0.0);
    let at_rest = still_plan(near_rest, 1.0, 10.0, 100);
    assert_eq!(
        h.jump_with_plan(rest_mode, &near_rest, 0.0, 1.02, Some(&at_rest)),
        entry
    );
    // Each condition of S_plan on its own.
    assert_eq!(h.jump_with_plan(REC, &x0, 0.0, 1.02, None), None, "no plan");
    assert_eq!(
        h.jump_with_plan(REC, &x0, 0.0, 1.2, Some(&plan)),
        None,
        "stale (older than max_age_s = 0.1 s)"
    );
    let far = still_plan(x0, 1.0, 0.6 * 14250.0, 100);
    assert_eq!(
        h.jump_with_plan(REC, &x0, 0.0, 1.02, Some(&far)),
        None,
        "its end is above land_fraction · c_u"
    );
    let off = x(2.0, 0.5 + 1.6, -1.0, 0.0);
    assert_eq!(
        h.jump_with_plan(REC, &off, 0.0, 1.02, Some(&plan)),
        None,
        "x̂ is more than half the funnel (1.5 rad/s) from x*"
    );
    // The planner off: the paper's controller, whatever plan is offered.
    let paper = Hybrid::new(paper_params());
    assert_eq!(paper.jump_with_plan(REC, &x0, 0.0, 1.02, Some(&plan)), None);
    assert!(!paper.in_s_plan(&x0, 1.02, Some(&plan)));
}

#[test]
fn the_planned_throw_catches_or_leaves_with_a_reason() {
    let h = Hybrid::new(with_planner());
    let x0 = x(2.0, 0.5, -1.0, 0.0);
    let plan = still_plan(x0, 1.0, 10.0, 100);
    assert_eq!(h.jump_with_plan(PLANNED, &x0, 0.5, 1.05, Some(&plan)), None);
    assert_eq!(
        h.jump_with_plan(PLANNED, &x0, 0.5, 1.2, Some(&plan))
            .unwrap(),
        (REC, Reason::PlanStale)
    );
    assert_eq!(
        h.jump_with_plan(PLANNED, &x0, 0.5, 1.05, None).unwrap(),
        (REC, Reason::PlanStale)
    );
    let off = x(2.0 + 0.31, 0.5, -1.0, 0.0);
    assert_eq!(
        h.jump_with_plan(PLANNED, &off, 0.5, 1.05, Some(&plan))
            .unwrap(),
        (REC, Reason::PlanFunnel)
    );
    assert_eq!(
        h.jump_with_plan(PLANNED, &x0, 4.0, 1.05, Some(&plan))
            .unwrap(),
        (REC, Reason::PlanTimeOut)
    );
    let up = x(0.001, 0.0, 0.0, 0.0);
    let landed = still_plan(up, 1.0, 10.0, 100);
    assert_eq!(
        h.jump_with_plan(PLANNED, &up, 0.5, 1.05, Some(&landed))
            .unwrap(),
        (Q_U, Reason::CatchUpright)
    );
    // The law tracks the plan: u* − K (x̂ − x*).
    let u = h.law_with_plan(
        PLANNED,
        &(x0 + x(0.1, 0.0, 0.0, 0.0)),
        0.5,
        1.05,
        Some(&plan),
    );
    assert!((u - (0.5 - 0.1)).abs() < 1e-12, "{u}");
}

#[test]
fn planned_misses_in_a_row_suspend_the_planner_for_the_back_off() {
    let mut h = Hybrid::new(with_planner());
    let x0 = x(2.0, 0.5, -1.0, 0.0);
    let rules = PlannerConfig::default().rules;
    let plan = still_plan(x0, 1.5, 10.0, 100);
    for _ in 1..rules.max_misses {
        h.plan_missed(1.0);
        assert!(!h.plan_suspended(1.0));
        assert!(h.in_s_plan(&x0, 1.52, Some(&plan)));
    }
    h.plan_missed(2.0);
    assert!(h.plan_suspended(2.0 + rules.backoff_s - 0.01));
    assert!(!h.plan_suspended(2.0 + rules.backoff_s));
    assert!(!h.in_s_plan(&x0, 1.52, Some(&plan)), "suspended");
    // The next back-off, with no planned catch held in between, is twice as long.
    for _ in 0..rules.max_misses {
        h.plan_missed(10.0);
    }
    assert!(h.plan_suspended(10.0 + 2.0 * rules.backoff_s - 0.01));
    assert!(!h.plan_suspended(10.0 + 2.0 * rules.backoff_s));
}

#[test]
fn output_is_saturated_and_a_bad_estimate_faults_to_zero() {
    let mut p = paper_params();
    p.schedules.r_to_u = vec![Schedule::open_loop(vec![50.0; 10], 0.0005)];
    let mut h = Hybrid::new(p);
    let y = Vector2::new(std::f64::consts::PI, 0.0);
    h.step(y);
    h.step(y);
    assert_eq!(h.step(y).u, 10.0);
    let bad = h.step(Vector2::new(f64::NAN, 0.0));
    assert!(bad.fault);
    assert_eq!(bad.u, 0.0);
}

#[test]
fn a_velocity_perturbation_reaches_the_law_and_the_estimate_but_not_the_observer() {
    let y = Vector2::new(0.01, -0.02);
    let dv = [0.7, -0.4];
    let mut clean = Hybrid::new(paper_params());
    let mut noisy = Hybrid::new(paper_params());
    for k in 0..20 {
        let on = (5..15).contains(&k);
        noisy.perturb_velocity(if on { dv } else { [0.0; 2] });
        let a = clean.step(y);
        let b = noisy.step(y);
        // What the supervisor, the law and the planner read: x̂ plus the perturbation, on the
        // velocities only; the observer's own state: never perturbed.
        let d = b.x_hat - noisy.observer.x_hat();
        let want = if on { dv } else { [0.0; 2] };
        assert_eq!([d[0], d[2]], [0.0, 0.0], "{k}");
        assert!(
            (d[1] - want[0]).abs() < 1e-12 && (d[3] - want[1]).abs() < 1e-12,
            "{k}: {d:?}"
        );
        assert_eq!(noisy.x_hat(), b.x_hat);
        if k < 5 {
            assert_eq!(a, b);
        }
        if k == 5 {
            // Same observer state, different estimate read, different command.
            assert_eq!(clean.observer.x_hat(), noisy.observer.x_hat());
            assert_ne!(a.u, b.u);
        }
    }
}

/// Issue 24: while the planner may throw, the recorded throws wait `planner.wait_s` in the
/// mode for a plan; after it (or held, or backed off, or without a planner) they start as in
/// the paper, so the recorded throw stays the safety net.
#[test]
fn the_recorded_throws_wait_for_a_plan_only_while_the_planner_may_throw() {
    let mut params = with_planner();
    let mut cfg = params.planner.unwrap();
    cfg.rules.wait_s = 0.035;
    params.planner = Some(cfg);
    let h = Hybrid::new(params);
    let a_r = Equilibrium::Rest.state();
    let throw = Some((THROW_RU, Reason::ThrowFromRest));
    assert_eq!(h.jump_with_plan(Q_R, &a_r, 0.0, 0.0, None), None);
    assert_eq!(h.jump_with_plan(Q_R, &a_r, 0.034, 0.034, None), None);
    assert_eq!(h.jump_with_plan(Q_R, &a_r, 0.035, 0.035, None), throw);
    // A landing plan within the wait is entered instead.
    let plan = still_plan(a_r, 0.0, 10.0, 100);
    assert_eq!(
        h.jump_with_plan(Q_R, &a_r, 0.01, 0.02, Some(&plan)),
        Some((PLANNED, Reason::PlanEntry))
    );
    // The saddle throws from recovery wait the same way.
    let a_ur = Equilibrium::UpRest.state();
    assert_eq!(h.jump_with_plan(REC, &a_ur, 0.0, 0.0, None), None);
    assert_eq!(
        h.jump_with_plan(REC, &a_ur, 0.04, 0.04, None).map(|j| j.1),
        Some(Reason::ThrowFromUr)
    );
    // Suspended after misses: no wait.
    let mut backed_off = h.clone();
    backed_off.plan_suspended_until = 10.0;
    assert_eq!(backed_off.jump_with_plan(Q_R, &a_r, 0.0, 0.0, None), throw);
    // Without a planner: no wait.
    let paper = Hybrid::new(paper_params());
    assert_eq!(paper.jump_with_plan(Q_R, &a_r, 0.0, 0.0, None), throw);
}

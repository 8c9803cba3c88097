//! The paper's three experiments (section IV), on the simulated board with the default
//! configuration with the planner off (the paper's controller): each test asserts the sequence of
//! modes, not only the end.

use pendubot_control::Q;
use pendubot_model::State;
use pendubot_runner::sim::{SimRun, Summary, simulate};
use system_tests::{config, pulse, q_sequence, run, story};

/// A start far from the four equilibria (Experiment 1 and 2 start "not close to" any of them).
fn far_start() -> State {
    State::new(1.8, 2.0, -1.0, -3.0)
}

fn reasons(s: &Summary) -> Vec<&'static str> {
    s.transitions.iter().map(|t| t.reason).collect()
}

#[test]
fn experiment_1_small_knocks_are_rejected_and_a_large_one_is_recovered_from() {
    let c = config(&["planner.enabled=false"]);
    let pulses = vec![
        pulse(11.0, 1, 0.4, 0.05),
        pulse(13.0, 1, -0.4, 0.05),
        pulse(15.0, 2, 0.1, 0.05),
        pulse(18.0, 1, 3.0, 0.2),
    ];
    // Record V_u around each knock to show the small ones did disturb the catch.
    let params = c.hybrid_params().unwrap();
    let ts = params.ts;
    let mut peak_v_u = [0.0f64; 4];
    let mut v_u_before = [0.0f64; 4];
    let s = simulate(
        params,
        c.sim.clone(),
        &SimRun {
            x0: far_start(),
            duration_s: 40.0,
            pulses: pulses.clone(),
            safety: None,
        },
        |p, _| {
            let t = p.k as f64 * ts;
            for (i, pl) in pulses.iter().enumerate() {
                if (t - (pl.t_start_s - 0.01)).abs() < ts / 2.0 {
                    v_u_before[i] = p.out.v_u;
                }
                if t >= pl.t_start_s && t < pl.t_start_s + 0.5 {
                    peak_v_u[i] = peak_v_u[i].max(p.out.v_u);
                }
            }
        },
    )
    .unwrap();
    let story = story(&s);
    // κ0 → catch at A_r → throw → catch at A_u; the large knock → recovery → rest → throw → up.
    assert_eq!(q_sequence(&s), vec![0, -2, 2, -3, 0, -2, 2, -3], "{story}");
    let up = s
        .transitions
        .iter()
        .find(|t| t.q == Q::CatchUpright.value())
        .unwrap();
    assert!(
        up.t < 11.0,
        "first upright catch at {} s, after the first knock\n{story}",
        up.t
    );
    let leave = s
        .transitions
        .iter()
        .find(|t| t.reason == "D_r: V_u >= c^_u")
        .unwrap();
    assert!(
        leave.t >= 18.0 && leave.t < 19.0,
        "left κ_u at {} s\n{story}",
        leave.t
    );
    for i in 0..3 {
        assert!(
            peak_v_u[i] > 10.0 * v_u_before[i].max(1.0),
            "knock {i} hardly disturbed the catch: V_u {} -> {}",
            v_u_before[i],
            peak_v_u[i]
        );
    }
    assert!(s.upright, "{story}");
    assert!(s.upright_since_s.unwrap() > 18.0);
}

#[test]
fn experiment_2_a_knock_during_the_throw_is_detected_by_the_time_out() {
    let c = config(&["planner.enabled=false"]);
    // Where does the throw start without a knock?
    let clean = run(&c, far_start(), 30.0, Vec::new());
    let throw = clean
        .transitions
        .iter()
        .find(|t| t.q == Q::ThrowRToU.value())
        .unwrap()
        .t;
    let s = run(&c, far_start(), 30.0, vec![pulse(throw + 0.1, 2, 1.5, 0.1)]);
    let story = story(&s);
    assert_eq!(q_sequence(&s), vec![0, -2, 2, 0, -2, 2, -3], "{story}");
    let r = reasons(&s);
    let i = r
        .iter()
        .position(|r| *r == "D_r: tau >= tau_r->u")
        .expect(&story);
    assert_eq!(
        s.transitions[i - 1].q,
        2,
        "the time-out must end the throw\n{story}"
    );
    assert_eq!(s.throws.attempted, 2);
    assert_eq!(s.throws.timed_out, 1);
    assert!(s.upright, "{story}");
}

#[test]
fn experiment_3_from_near_a_ur_and_near_a_ru() {
    let c = config(&["planner.enabled=false"]);
    let pi = std::f64::consts::PI;
    for (x0, p) in [
        (State::new(0.02, 0.0, pi - 0.02, 0.0), 1u8),
        (State::new(-0.01, 0.0, pi + 0.03, 0.0), 1),
        (State::new(pi - 0.01, 0.0, pi + 0.01, 0.0), 2),
        (State::new(pi + 0.01, 0.0, pi - 0.015, 0.0), 2),
    ] {
        let s = run(&c, x0, 20.0, Vec::new());
        let story = story(&s);
        assert_eq!(
            q_sequence(&s),
            vec![0, 1, -2, 2, -3],
            "from {x0:?}\n{story}"
        );
        assert!(
            s.transitions.iter().skip(1).all(|t| t.p == p),
            "path p = {p} expected\n{story}"
        );
        assert_eq!(s.throws.timed_out, 0, "{story}");
        assert!(s.upright, "{story}");
    }
}

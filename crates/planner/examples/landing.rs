//! Exploration: the planner in receding horizon on the nominal model from random starts.
use pendubot_config::{ScheduleRequirement, load};
use pendubot_model::{State, rk4_step};
use pendubot_planner::{Planner, Settings, Target};
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map_or(20, |s| s.parse().unwrap());
    let horizon: f64 = args.get(2).map_or(1.5, |s| s.parse().unwrap());
    let iters: usize = args.get(3).map_or(8, |s| s.parse().unwrap());
    let cfg = load(
        Path::new("config/pendubot.toml"),
        &[],
        ScheduleRequirement::Optional,
    )
    .unwrap();
    let th = cfg.plant;
    let ts = cfg.ts();
    let target = Target {
        theta: th,
        p_u: cfg.gains.kappa_u.p,
        c_u: cfg.sets.c_u,
        q_lqr: cfg.gains.lqr_q,
        r_lqr: cfg.gains.lqr_r,
        ts,
    };
    let settings = Settings {
        horizon_s: horizon,
        iterations: iters,
        ..Settings::default()
    };
    let ku = cfg.gains.kappa_u.clone();
    let mut rng = fastrand::Rng::with_seed(1);
    let mut times = Vec::new();
    let mut fails = 0;
    let mut cycle_time = 0.0;
    let mut cycles = 0;
    for run in 0..n {
        let pi = std::f64::consts::PI;
        let mut x = State::new(
            rng.f64() * 2.0 * pi - pi,
            rng.f64() * 4.0 - 2.0,
            rng.f64() * 2.0 * pi - pi,
            rng.f64() * 4.0 - 2.0,
        );
        let x0 = x;
        let mut planner = Planner::new(settings, target.clone());
        let mut current = planner.empty_plan();
        let mut pending = planner.empty_plan();
        let mut pending_at = None;
        let mut caught_at = None;
        let mut steps_caught = 0;
        let total = (6.0 / ts) as usize;
        for k in 0..total {
            let t = k as f64 * ts;
            if caught_at.is_none() && k % 40 == 0 {
                let t0 = std::time::Instant::now();
                let c = planner.plan(&x, t, &mut pending);
                cycle_time += t0.elapsed().as_secs_f64();
                cycles += 1;
                if run < 3 {
                    eprintln!(
                        "run {run} t {t:.3} it {} cost {:.3} v_end {:.0} warm {}",
                        c.iterations, c.cost, c.v_end, c.warm
                    );
                }
                pending_at = Some(k + 20);
            }
            if pending_at == Some(k) {
                current.assign(&pending);
            }
            let v = ku.v(&x);
            if caught_at.is_none() && v <= target.c_u {
                caught_at = Some(t);
            }
            let u = if caught_at.is_some() {
                steps_caught += 1;
                ku.u(&x)
            } else if !current.is_empty() {
                current.law(&x, t)
            } else {
                0.0
            }
            .clamp(-10.0, 10.0);
            x = rk4_step(&th, &x, u, nalgebra::Vector2::zeros(), ts);
        }
        let held = caught_at.is_some() && ku.v(&x) < cfg.sets.c_hat_u;
        let _ = steps_caught;
        if held {
            times.push(caught_at.unwrap());
        } else {
            fails += 1;
            eprintln!("fail run {run} x0 {:?}", x0.as_slice());
        }
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let med = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    let p95 = times
        .get(times.len() * 95 / 100)
        .copied()
        .unwrap_or(f64::NAN);
    println!(
        "n {n} fails {fails} median {med:.3} p95 {p95:.3} cycle {:.2} ms",
        1e3 * cycle_time / cycles as f64
    );
}

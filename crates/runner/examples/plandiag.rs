//! Diagnostic: one random start with the planner, printing plan cycles and entry checks.
use pendubot_config::{Override, ScheduleRequirement, load};
use pendubot_control::Hybrid;
use pendubot_daq::sim::SimBoard;
use pendubot_planner::VirtualPlanner;
use pendubot_runner::ControlLoop;
use std::path::Path;

fn main() {
    let seed: u64 = std::env::args().nth(1).map_or(1, |s| s.parse().unwrap());
    let o = vec![Override::parse("planner.enabled=true").unwrap()];
    let cfg = load(
        Path::new("config/pendubot.toml"),
        &o,
        ScheduleRequirement::Required,
    )
    .unwrap();
    let params = cfg.hybrid_params().unwrap();
    let ts = params.ts;
    let x0 = pendubot_runner::bench::random_start(seed);
    let board = SimBoard::new(cfg.sim.clone(), ts, x0, vec![]).unwrap();
    let mut vp = VirtualPlanner::of(&params).unwrap();
    let mut lp = ControlLoop::new(board, Hybrid::new(params));
    for k in 0..(4.0 / ts) as u64 {
        let plan = vp.before(k);
        let info = plan.map(|p| {
            let t = lp.hybrid.time() + ts;
            let e = p.error(&lp.hybrid.x_hat(), t);
            (p.id, t - p.t0, p.v_end, e)
        });
        let per = lp.period_with_plan(plan).unwrap();
        if let Some(j) = per.out.jump {
            println!(
                "{:.3} jump {:?} -> {:?} {}",
                k as f64 * ts,
                j.from.q,
                j.to.q,
                j.reason
            );
        }
        if let Some(c) = vp.after(k, &lp.hybrid) {
            let x = lp.hybrid.x_hat();
            let xt = lp.board.true_state();
            println!(
                "{:.3} q {} cycle it {} cost {:.2} v_end {:.0} warm {} xhat-x {:.3?} plan {:?}",
                k as f64 * ts,
                per.out.mode.q,
                c.iterations,
                c.cost,
                c.v_end,
                c.warm,
                (x - xt).as_slice(),
                info.map(|(id, age, v, e)| (
                    id,
                    (age * 1e3).round(),
                    v.round(),
                    [e[0], e[1], e[2], e[3]].map(|a| (a * 100.0).round() / 100.0)
                ))
            );
        }
        if per.out.mode.q == -3 && k as f64 * ts > 0.5 {
            break;
        }
    }
}

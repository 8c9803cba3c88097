//! The measured cost of one unit of planning work (`pendubot_planner::budget`): a cold and a
//! warm cycle from each of 200 seeded random starts on the repository's configuration, their
//! wall time divided by the work they count. `budget::NS_PER_WORK` is this figure on the
//! reference machine, rounded up (docs/performance.md).
//!
//!     cargo run --release -p pendubot-planner --example work_cost

use pendubot_config::{Override, ScheduleRequirement, load};
use pendubot_model::State;
use pendubot_planner::{Planner, Target};
use std::f64::consts::PI;

fn main() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
    let on = [Override::parse("planner.enabled=true").expect("override")];
    let config = load(&path, &on, ScheduleRequirement::Required).expect("the configuration");
    let params = config.hybrid_params().expect("schedules");
    let settings = params.planner.expect("planner on").settings;
    let target = Target::of(&params);
    let mut rng = fastrand::Rng::with_seed(1);
    let mut angle = || PI * (2.0 * rng.f64() - 1.0);
    let starts: Vec<State> = (0..200)
        .map(|_| State::new(angle(), 1.6 * angle(), angle(), 1.6 * angle()))
        .collect();
    let (mut work, mut max_work, mut ns) = (0u64, 0u64, 0u128);
    for x0 in &starts {
        let mut p = Planner::new(settings, target.clone());
        let mut out = p.empty_plan();
        let t = std::time::Instant::now();
        let cold = p.plan(x0, 0.0, &mut out);
        let x1 = out.x_at(0.02);
        let warm = p.plan(&x1, 0.02, &mut out);
        ns += t.elapsed().as_nanos();
        work += cold.work + warm.work;
        max_work = max_work.max(cold.work).max(warm.work);
    }
    let cycles = 2 * starts.len() as u64;
    println!(
        "{:.0} ns per unit of work; work per cycle: mean {}, max {} (the budget at the defaults: {})",
        ns as f64 / work as f64,
        work / cycles,
        max_work,
        pendubot_planner::budget::period_work(&settings, params.ts)
    );
}

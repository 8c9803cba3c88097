use pendubot_control::Stabilizer;
use pendubot_design::lqr::{LqrWeights, design};
use pendubot_design::throws::*;
use pendubot_model::{Equilibrium, Theta};
fn main() {
    let th = Theta::PAPER;
    let lim: f64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(10.0);
    let ku = design(&th, Equilibrium::Upright, &LqrWeights::PAPER).unwrap();
    let kr = design(&th, Equilibrium::Rest, &LqrWeights::PAPER).unwrap();
    for kind in ThrowKind::ALL {
        let (st, c, ch, tau, set) = match kind {
            ThrowKind::RToU => (
                Stabilizer::new(Equilibrium::Upright, ku.k, ku.p),
                9000.0,
                15000.0,
                1.5,
                ThrowSet { c: 1e-4, rho: 0.0 },
            ),
            _ => (
                Stabilizer::new(Equilibrium::Rest, kr.k, kr.p),
                950.0,
                1000.0,
                2.0,
                ThrowSet { c: 0.02, rho: 0.05 },
            ),
        };
        let setup = ThrowSetup {
            kind,
            model: th,
            plant: th,
            ts: 0.0005,
            torque_limit_nm: lim,
            target: st,
            c,
            c_hat: ch,
            tau,
            substeps: 4,
        };
        let t0 = std::time::Instant::now();
        let d = search(&setup, &set, &SearchOptions::default(), |_, _| {});
        let rep = landing_check(&setup, &set, &d.recording.u, 200, 99);
        println!(
            "{kind:?}: {:?}\n  min_v={:.0} t_land={:?} eval={:.2} check landed={}/{} caught={} maxT={:.3} ({:.1}s)",
            d.policy,
            d.recording.min_v,
            d.recording.t_land_s,
            d.eval_landing_rate,
            rep.landed,
            rep.n,
            rep.caught,
            rep.max_landing_s(),
            t0.elapsed().as_secs_f64()
        );
    }
}

use pendubot_control::Stabilizer;
use pendubot_design::basins::*;
use pendubot_design::lqr::{LqrWeights, design};
use pendubot_model::{Equilibrium, Theta};
fn main() {
    let lim: f64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(10.0);
    for (at, chat) in [(Equilibrium::Upright, 15000.0), (Equilibrium::Rest, 1000.0)] {
        let d = design(&Theta::PAPER, at, &LqrWeights::PAPER).unwrap();
        let s = BasinSetup {
            kappa: Stabilizer::new(at, d.k, d.p),
            plant: Theta::PAPER,
            ts: 0.0005,
            torque_limit_nm: lim,
            substeps: 2,
        };
        for frac in [0.3, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95] {
            let level = chat * frac;
            let opts = BasinOptions {
                max_growth: chat / level,
                samples: 200,
                ..BasinOptions::default()
            };
            println!(
                "{at:?} lim {lim} c={level} chat={chat}: {:.3}",
                success_rate(&s, level, &opts)
            );
        }
    }
}

use pendubot_config::{Override, ScheduleRequirement, load};
use pendubot_design::configured::redesign_throws;
use pendubot_design::throws::SearchOptions;
use pendubot_model::State;
use pendubot_runner::sim::{SimRun, simulate};
fn main() {
    let nominal = pendubot_model::Theta::PAPER.to_array();
    let pattern = [0.95, 1.05, 0.95, 1.05, 0.95, 1.05, 0.95];
    let ov: Vec<Override> = (0..7)
        .map(|j| {
            Override::parse(&format!(
                "sim.plant.theta{}={}",
                j + 1,
                nominal[j] * pattern[j]
            ))
            .unwrap()
        })
        .collect();
    let mut ov = ov;
    if let Ok(l) = std::env::var("OBS_L") {
        ov.push(Override::parse(&format!("gains.observer.l={l}")).unwrap());
    }
    let base = load(
        std::path::Path::new("config/pendubot.toml"),
        &ov,
        ScheduleRequirement::Required,
    )
    .unwrap();
    let opts = SearchOptions {
        eval_starts: 16,
        refine_steps: 30,
        ..SearchOptions::default()
    };
    let (c, _) = redesign_throws(&base, &opts, 50);
    let params = c.hybrid_params().unwrap();
    let ku = params.kappa_u.clone();
    let run = SimRun {
        x0: State::new(
            -0.6656836713751999,
            -1.0537783882684444,
            -0.40515487115186843,
            -4.304027420404444,
        ),
        duration_s: 10.0,
        pulses: vec![],
    };
    let mut last_q = 0;
    simulate(params, c.sim.clone(), &run, |p, b| {
        let t = p.k as f64 * 0.0005;
        let q = p.out.mode.q;
        if (q == -3 || q == 2 || last_q == -3) && p.k % 20 == 0 {
            let xt = b.true_state();
            println!("{t:.3} q={q} Vu_hat={:.0} Vu_true={:.0} u={:.2} xhat=[{:.3},{:.3},{:.3},{:.3}] x=[{:.3},{:.3},{:.3},{:.3}]", p.out.v_u, ku.v(&xt), p.out.u, p.out.x_hat[0], p.out.x_hat[1], p.out.x_hat[2], p.out.x_hat[3], pendubot_model::wrap_angle(xt[0]), xt[1], pendubot_model::wrap_angle(xt[2]), xt[3]);
        }
        last_q = q;
    }).unwrap();
}

use nalgebra::Vector2;
use pendubot_control::Pfl;
use pendubot_design::lqr::{LqrWeights, design};
use pendubot_model::{Equilibrium, State, Theta, integrate, saturate};
fn main() {
    let th = Theta::PAPER;
    let kr = design(&th, Equilibrium::Rest, &LqrWeights::PAPER).unwrap();
    let vr = |x: &State| {
        let d = pendubot_model::delta(x, &Equilibrium::Rest.state());
        d.dot(&(kr.p * d))
    };
    let pfl = Pfl { theta: th };
    let mut res = vec![];
    for start in [Equilibrium::RestUp, Equilibrium::UpRest] {
        for jp in [10.0, 20.0, 50.0, 100.0, 200.0] {
            for jd in [5.0, 10.0, 15.0] {
                for j2 in [5.0, 10.0, 20.0, 30.0, 40.0] {
                    for kick in [0.05, 0.2, 0.5] {
                        let mut x = start.state();
                        x[2] += 0.001;
                        let mut minv = f64::INFINITY;
                        let mut tl = None;
                        for k in 0..12000 {
                            let t = k as f64 * 0.0005;
                            let target = std::f64::consts::PI;
                            let kickr = if t < 0.1 { kick } else { 0.0 };
                            let v = jd * (0.0 - x[1]) + jp * (target + kickr - x[0]) + j2 * x[3];
                            let u = saturate(pfl.u(&x, v), 10.0);
                            x = integrate(&th, &x, u, Vector2::zeros(), 0.0005, 4);
                            let vv = vr(&x);
                            if vv < minv {
                                minv = vv;
                            }
                            if tl.is_none() && vv < 950.0 {
                                tl = Some(t);
                            }
                        }
                        res.push((start, minv, jp, jd, j2, kick, tl));
                    }
                }
            }
        }
    }
    for s in [Equilibrium::RestUp, Equilibrium::UpRest] {
        let mut r: Vec<_> = res.iter().filter(|r| r.0 == s).collect();
        r.sort_by(|a, b| a.1.partial_cmp(&b.1).unwrap());
        for x in r.iter().take(6) {
            println!("{:?}", x);
        }
    }
}

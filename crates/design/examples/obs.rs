use nalgebra::{Matrix2, Matrix4, SMatrix};
use pendubot_design::lqr::{dlqr, zoh};
use pendubot_model::{Equilibrium, Theta};
fn main() {
    let th = Theta::PAPER;
    let ts = 0.0005;
    let mut c = SMatrix::<f64, 2, 4>::zeros();
    c[(0, 0)] = 1.0;
    c[(1, 2)] = 1.0;
    for (qv, r) in [(1.0, 0.01), (1.0, 0.05), (1.0, 0.2), (1.0, 1.0), (1.0, 5.0)] {
        let (f, g) = th.linearize(Equilibrium::Upright);
        let (ad, _) = zoh(&f, &g, ts);
        let q = Matrix4::from_diagonal(&nalgebra::Vector4::new(0.0, qv, 0.0, qv));
        let rr = Matrix2::identity() * r;
        let (k, _) = dlqr(&ad.transpose(), &c.transpose(), &q, &rr).unwrap();
        let l = k.transpose() / ts;
        let mut s = format!(
            "qv={qv} r={r}: L=[{:.1} {:.1}; {:.1} {:.1}; {:.1} {:.1}; {:.1} {:.1}]",
            l[(0, 0)],
            l[(0, 1)],
            l[(1, 0)],
            l[(1, 1)],
            l[(2, 0)],
            l[(2, 1)],
            l[(3, 0)],
            l[(3, 1)]
        );
        for e in Equilibrium::ALL {
            let (f, _) = th.linearize(e);
            let m = f - l * c;
            let ev = m.complex_eigenvalues();
            let mx = ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
            let mn = ev.iter().map(|z| z.re).fold(f64::INFINITY, f64::min);
            s += &format!(" {:?}[{mx:.1},{mn:.1}]", e);
        }
        println!("{s}");
    }
}

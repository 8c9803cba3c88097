//! The figures of `pendubot commission`'s report drawn from what the steps saved (beside the
//! plots of the logs and benches): the excitation fit, from `commission/identify.json`, and the
//! basin pictures of κ_u and κ_r, computed from the rig's configuration (its designed gains and
//! sets, on the simulated board's plant).

use crate::commission_cmd::Dir;
use anyhow::{Context, Result};
use pendubot::plot::basin::{BasinPanel, basins};
use pendubot::plot::fit::{ExcitationFit, excitation_fit};
use pendubot_config::Config;
use pendubot_design::basins::{BasinOptions, position_slice, slice_extent};

/// Cells per side of a basin picture.
const BASIN_CELLS: usize = 31;
/// The picture spans this multiple of the `V = ĉ` ellipse's extent.
const BASIN_SPAN: f64 = 1.6;

/// `report/fit.png` from the identification's saved fit (`identify.json`'s `fit`).
pub fn fit_figure(dir: &Dir, id: &serde_json::Value, ts: f64) -> Result<()> {
    let windows = id["fit"]["window_work_j"]
        .as_array()
        .map(|w| {
            w.iter()
                .filter_map(|r| {
                    let r = r.as_array()?;
                    Some([
                        r.first()?.as_f64()?,
                        r.get(1)?.as_f64()?,
                        r.get(2)?.as_f64()?,
                    ])
                })
                .collect()
        })
        .unwrap_or_default();
    let residual_by_delay = id["fit"]["residual_by_delay"]
        .as_array()
        .map(|r| {
            r.iter()
                .enumerate()
                // A lag that did not fit is stored as null (infinite residual).
                .map(|(k, v)| (k as f64 * ts, v.as_f64().unwrap_or(f64::INFINITY)))
                .collect()
        })
        .unwrap_or_default();
    let fit = ExcitationFit {
        windows,
        residual_by_delay,
        delay_s: id["delay_s"].as_f64().unwrap_or(f64::NAN),
        r_squared: id["fit"]["r_squared"].as_f64().unwrap_or(f64::NAN),
    };
    excitation_fit(&dir.figure("fit.png"), &fit).context("the excitation-fit figure")
}

/// `report/basins.png`: κ_u's and κ_r's slices with their `V = ĉ` and `V = c`.
pub fn basin_figure(dir: &Dir, c: &Config) -> Result<()> {
    let opts = BasinOptions {
        // As `design basins` asks for ĉ: convergence within 6 s, V may grow on the way.
        max_growth: 50.0,
        ..BasinOptions::default()
    };
    let panels: Vec<BasinPanel> = [
        (
            "κ_u at A_u",
            &c.gains.kappa_u,
            c.sets.c_hat_u,
            c.sets.c_u,
            ("ĉ_u", "c_u"),
        ),
        (
            "κ_r at A_r",
            &c.gains.kappa_r,
            c.sets.c_hat_r,
            c.sets.c_r,
            ("ĉ_r", "c_r"),
        ),
    ]
    .into_iter()
    .map(|(title, kappa, c_hat, c_catch, (l_hat, l_c))| {
        let setup = crate::design_cmd::basin_setup(c, kappa);
        let half_width = slice_extent(kappa, c_hat).map(|h| BASIN_SPAN * h);
        let p = &kappa.p;
        let q = |level: f64| [p[(0, 0)] / level, p[(0, 2)] / level, p[(2, 2)] / level];
        BasinPanel {
            title: format!(
                "{title}: converges from rest in angle (green), {} N·m",
                setup.torque_limit_nm
            ),
            half_width,
            n: BASIN_CELLS,
            converged: position_slice(&setup, half_width, BASIN_CELLS, &opts),
            ellipses: vec![
                (format!("V = {l_hat} = {c_hat:.0}"), q(c_hat)),
                (format!("V = {l_c} = {c_catch:.0}"), q(c_catch)),
            ],
        }
    })
    .collect();
    basins(&dir.figure("basins.png"), &panels).context("the basin pictures")
}

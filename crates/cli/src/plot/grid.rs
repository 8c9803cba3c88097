//! The heat map of `pendubot bench grid`: θ rows, scale-factor columns, each cell coloured by
//! its upright rate and labelled `upright/runs`. Fonts as in `plot_cmd`.

use super::{Area, DrawResult, FAMILY, register_font, save_png};
use anyhow::Result;
use pendubot_runner::grid::GridReport;
use plotters::prelude::*;
use std::path::Path;

/// Red (0 %) through yellow to green (100 %).
fn colour(rate: f64) -> RGBColor {
    let r = rate.clamp(0.0, 1.0);
    if r < 0.5 {
        RGBColor(210, (60.0 + 340.0 * r) as u8, 50)
    } else {
        RGBColor(
            (210.0 - 360.0 * (r - 0.5)) as u8,
            200,
            (50.0 + 40.0 * (r - 0.5)) as u8,
        )
    }
}

/// Draws the grid to `path` (PNG).
pub fn heat_map(path: &Path, report: &GridReport) -> Result<()> {
    register_font()?;
    let (params, scales) = report.axes();
    let w = (LEFT + CELL_W * scales.len() as i32 + 20) as u32;
    let h = (TOP + CELL_H * params.len() as i32 + 40) as u32;
    save_png(path, (w, h), |root| draw(root, report))
}

/// A cell's width and height, px.
const CELL_W: i32 = 90;
const CELL_H: i32 = 50;
/// The margins left and top of the cells, px.
const LEFT: i32 = 90;
const TOP: i32 = 70;

fn draw(root: &Area<'_>, report: &GridReport) -> DrawResult {
    let (params, scales) = report.axes();
    let (cw, ch, left, top) = (CELL_W, CELL_H, LEFT, TOP);
    let title = TextStyle::from((FAMILY, 18).into_font()).color(&BLACK);
    let label = TextStyle::from((FAMILY, 15).into_font()).color(&BLACK);
    root.draw(&Text::new(
        format!(
            "Upright rate, design left nominal: each θ alone scaled (overall {}/{} = {:.1} %)",
            report.upright,
            report.runs,
            100.0 * report.rate
        ),
        (10, 15),
        title,
    ))?;
    for (j, s) in scales.iter().enumerate() {
        root.draw(&Text::new(
            format!("×{s:.2}"),
            (left + cw * j as i32 + 25, top - 22),
            label.clone(),
        ))?;
    }
    for (i, p) in params.iter().enumerate() {
        let y = top + ch * i as i32;
        root.draw(&Text::new(
            p.replace("theta", "θ"),
            (20, y + ch / 2 - 8),
            label.clone(),
        ))?;
        for (j, s) in scales.iter().enumerate() {
            let Some(c) = report
                .cells
                .iter()
                .find(|c| &c.parameter == p && (c.scale - s).abs() < 1e-12)
            else {
                continue;
            };
            let x = left + cw * j as i32;
            root.draw(&Rectangle::new(
                [(x + 1, y + 1), (x + cw - 1, y + ch - 1)],
                colour(c.rate).filled(),
            ))?;
            root.draw(&Text::new(
                format!("{}/{}", c.upright, c.runs),
                (x + 25, y + ch / 2 - 8),
                label.clone(),
            ))?;
        }
    }
    Ok(())
}

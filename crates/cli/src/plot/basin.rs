//! The basin pictures of `pendubot commission`'s report: for κ_u (at A_u) and κ_r (at A_r), the
//! slice of angles around the node with both velocities zero, each cell coloured by whether the
//! saturated stabilizer brings it to the node ([`pendubot_design::basins::position_slice`]), with
//! the jump sets' level sets drawn over it: `V = ĉ` (the set the stabilizer is kept in) and
//! `V = c` (where a catch starts).

use super::{Area, DrawResult, FAMILY, register_font, save_png};
use anyhow::Result;
use plotters::prelude::*;
use std::path::Path;

/// One panel: a stabilizer's slice and its two levels.
#[derive(Debug, Clone, PartialEq)]
pub struct BasinPanel {
    /// The panel's title, e.g. "κ_u at A_u".
    pub title: String,
    /// The slice's half-widths in φ1 and φ2, rad.
    pub half_width: [f64; 2],
    /// Cells per side.
    pub n: usize,
    /// Whether each cell converges, as [`pendubot_design::basins::position_slice`] orders them.
    pub converged: Vec<bool>,
    /// `(label, [a, b, d])`: the ellipses `a δφ1² + 2 b δφ1 δφ2 + d δφ2² = 1` to draw.
    pub ellipses: Vec<(String, [f64; 3])>,
}

const IN: RGBColor = RGBColor(150, 215, 150);
const OUT: RGBColor = RGBColor(225, 225, 225);
const LINES: [RGBColor; 2] = [RGBColor(0, 0, 0), RGBColor(20, 40, 200)];

/// Draws the panels side by side to `path` (PNG, 560 px per panel × 560).
pub fn basins(path: &Path, panels: &[BasinPanel]) -> Result<()> {
    register_font()?;
    let w = 560 * panels.len().max(1) as u32;
    save_png(path, (w, 560), |root| {
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, p) in areas.iter().zip(panels) {
            draw(area, p)?;
        }
        Ok(())
    })
}

/// The points of the ellipse `a x² + 2 b x y + d y² = 1`.
fn ellipse([a, b, d]: [f64; 3]) -> Vec<(f64, f64)> {
    (0..=180)
        .map(|i| {
            let t = std::f64::consts::TAU * f64::from(i) / 180.0;
            let (c, s) = (t.cos(), t.sin());
            let r = 1.0 / (a * c * c + 2.0 * b * c * s + d * s * s).sqrt();
            (r * c, r * s)
        })
        .collect()
}

fn draw(area: &Area<'_>, p: &BasinPanel) -> DrawResult {
    let [h1, h2] = p.half_width.map(f64::to_degrees);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FAMILY, 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(50)
        .build_cartesian_2d(-h1..h1, -h2..h2)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("δφ1, °")
        .y_desc("δφ2, °")
        .label_style((FAMILY, 13))
        .draw()?;
    let n = p.n.max(1);
    let step = |h: f64| if n > 1 { 2.0 * h / (n - 1) as f64 } else { h };
    let (s1, s2) = (step(h1), step(h2));
    chart.draw_series(p.converged.iter().enumerate().map(|(k, &ok)| {
        let x = -h1 + s1 * (k % n) as f64;
        let y = -h2 + s2 * (k / n) as f64;
        Rectangle::new(
            [(x - s1 / 2.0, y - s2 / 2.0), (x + s1 / 2.0, y + s2 / 2.0)],
            if ok { IN } else { OUT }.filled(),
        )
    }))?;
    for (i, (label, q)) in p.ellipses.iter().enumerate() {
        let colour = LINES[i % LINES.len()];
        let points: Vec<(f64, f64)> = ellipse(*q)
            .into_iter()
            .map(|(x, y)| (x.to_degrees(), y.to_degrees()))
            .collect();
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 13))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ellipse_satisfies_its_equation() {
        let q = [4.0, 1.0, 2.0];
        for (x, y) in ellipse(q) {
            let v = q[0] * x * x + 2.0 * q[1] * x * y + q[2] * y * y;
            assert!((v - 1.0).abs() < 1e-9, "{v}");
        }
    }

    #[test]
    fn two_panels_are_drawn() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("basins.png");
        let panel = BasinPanel {
            title: "κ_u at A_u".into(),
            half_width: [0.2, 0.3],
            n: 5,
            converged: (0..25).map(|k| k % 3 != 0).collect(),
            ellipses: vec![("V = ĉ".into(), [40.0, 5.0, 20.0])],
        };
        basins(&path, &[panel.clone(), panel]).unwrap();
        let reader =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()))
                .read_info()
                .unwrap();
        assert_eq!((reader.info().width, reader.info().height), (1120, 560));
    }
}

//! The excitation fit of `pendubot commission`'s report: how well the identified plant explains
//! the excitation. Top: the input work over each regression window, predicted by the identified
//! θ and Coulomb friction against measured (`∫ u φ̇1 dt`), on the diagonal where they agree.
//! Bottom: the fit's relative residual at each candidate loop delay, the identified delay
//! marked.

use super::{Area, DrawResult, FAMILY, register_font, save_png};
use anyhow::{Result, bail};
use plotters::prelude::*;
use std::path::Path;

/// What the plot shows (from `identify --json`'s `fit`).
#[derive(Debug, Clone, PartialEq)]
pub struct ExcitationFit {
    /// `[t, measured, predicted]` per window, s and J (the time is not drawn).
    pub windows: Vec<[f64; 3]>,
    /// `(delay, relative residual)` per candidate lag, s.
    pub residual_by_delay: Vec<(f64, f64)>,
    /// The identified delay, s.
    pub delay_s: f64,
    /// The fit's R².
    pub r_squared: f64,
}

const MEASURED: RGBColor = RGBColor(30, 30, 30);
const PREDICTED: RGBColor = RGBColor(200, 20, 20);

/// Draws `fit` to `path` (PNG, 1000 × 760).
pub fn excitation_fit(path: &Path, fit: &ExcitationFit) -> Result<()> {
    if fit.windows.is_empty() {
        bail!("no fit windows to plot");
    }
    register_font()?;
    save_png(path, (1000, 760), |root| draw(root, fit))
}

/// The smallest and largest of `v`, widened when equal.
fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = 0.05 * (hi - lo).max(1e-9);
    (lo - pad, hi + pad)
}

fn draw(root: &Area<'_>, fit: &ExcitationFit) -> DrawResult {
    let (top, bottom) = root.split_vertically(470);
    let (w0, w1) = range(fit.windows.iter().flat_map(|w| [w[1], w[2]]));
    let mut chart = ChartBuilder::on(&top)
        .caption(
            format!(
                "Excitation fit: input work over each of {} windows (R² = {:.4})",
                fit.windows.len(),
                fit.r_squared
            ),
            (FAMILY, 18),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(w0..w1, w0..w1)?;
    chart
        .configure_mesh()
        .x_desc("measured ∫ u φ̇1 dt, J")
        .y_desc("predicted, J")
        .label_style((FAMILY, 13))
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            [(w0, w0), (w1, w1)],
            PREDICTED.stroke_width(1),
        ))?
        .label("predicted = measured")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], PREDICTED.stroke_width(1)));
    chart
        .draw_series(
            fit.windows
                .iter()
                .map(|w| Circle::new((w[1], w[2]), 2, MEASURED.mix(0.5).filled())),
        )?
        .label("a window")
        .legend(|(x, y)| Circle::new((x + 9, y), 3, MEASURED.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 13))
        .draw()?;

    let points: Vec<(f64, f64)> = fit
        .residual_by_delay
        .iter()
        .copied()
        .filter(|(_, r)| r.is_finite())
        .map(|(d, r)| (1e3 * d, r))
        .collect();
    let (d0, d1) = range(points.iter().map(|p| p.0).chain([1e3 * fit.delay_s]));
    let (r0, r1) = range(points.iter().map(|p| p.1));
    let mut chart = ChartBuilder::on(&bottom)
        .caption(
            format!(
                "Relative residual by candidate loop delay (identified {:.2} ms)",
                1e3 * fit.delay_s
            ),
            (FAMILY, 16),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(d0..d1, r0..r1)?;
    chart
        .configure_mesh()
        .x_desc("delay, ms")
        .y_desc("‖A x − b‖ / ‖b‖")
        .label_style((FAMILY, 13))
        .draw()?;
    chart.draw_series(LineSeries::new(points.iter().copied(), MEASURED))?;
    chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, MEASURED.filled())))?;
    let d = 1e3 * fit.delay_s;
    chart.draw_series(LineSeries::new(
        [(d, r0), (d, r1)],
        PREDICTED.stroke_width(2),
    ))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_is_drawn_and_an_empty_one_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fit.png");
        let fit = ExcitationFit {
            windows: (0..50)
                .map(|i| {
                    let t = 0.1 * f64::from(i);
                    [t, t.sin(), 0.98 * t.sin()]
                })
                .collect(),
            residual_by_delay: (0..10)
                .map(|k| (5e-4 * f64::from(k), (f64::from(k) - 4.0).powi(2) + 1.0))
                .chain([(5e-3, f64::INFINITY)])
                .collect(),
            delay_s: 2e-3,
            r_squared: 0.999,
        };
        excitation_fit(&path, &fit).unwrap();
        assert!(std::fs::read(&path).unwrap().starts_with(b"\x89PNG"));
        let empty = ExcitationFit {
            windows: Vec::new(),
            ..fit
        };
        assert!(excitation_fit(&dir.path().join("e.png"), &empty).is_err());
    }
}

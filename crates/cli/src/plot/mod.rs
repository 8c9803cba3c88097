//! The plots of the command line, as a library: [`draw_log`] draws a log as the paper's Figure 4 — three stacked panels
//! over time, φ1 (red), φ2 (blue) and the mode q (black), with every mode change marked by a
//! vertical line through all panels and labelled in the q panel.
//!
//! Angles are wrapped to (−π/2, 3π/2] for display, so that both upright (0) and hanging (π)
//! lie inside the axis (a line is broken where the wrapped angle jumps),
//! the estimate x̂ drawn solid and the measured angle drawn thin and light beneath it.
//!
//! Text uses DejaVu Sans compiled into the binary (`assets/fonts`, Bitstream Vera licence,
//! which permits redistribution), through plotters' `ab_glyph` feature with its `ttf` feature
//! off: plotters then has no way to look up system fonts, so the plot works identically on a
//! headless machine with no fonts installed.

//!
//! [`bench`] draws the figures of `pendubot bench` and [`grid`] the heat map of `bench grid`;
//! [`fit`] and [`basin`] the excitation fit and the basin pictures of `commission`'s report.
//! Nothing here prints; the command line reports what it wrote. Every figure is drawn in
//! memory and encoded there ([`save_png`]), then written with one `std::fs::write`: a write
//! error is then a plain I/O error naming the file (plotters' own file output reports it as
//! `ImageError(IoError(…))` Debug text).

pub mod basin;
pub mod bench;
pub mod fit;
pub mod grid;

use anyhow::{Context, Result, anyhow, bail};
use pendubot_log::{LogContents, ModeRecord};
use pendubot_model::wrap_angle;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
pub const FAMILY: &str = "sans-serif";

pub fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut ok = true;
    ONCE.call_once(|| {
        ok = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok();
    });
    if ok {
        Ok(())
    } else {
        bail!("the bundled font does not load")
    }
}

/// The red of φ1, the blue of φ2 (as in the paper), and their light versions.
const PHI1: RGBColor = RGBColor(200, 20, 20);
const PHI1_LIGHT: RGBColor = RGBColor(245, 160, 160);
const PHI2: RGBColor = RGBColor(20, 40, 200);
const PHI2_LIGHT: RGBColor = RGBColor(150, 170, 245);
const MARK: RGBColor = RGBColor(150, 150, 150);

/// A short label of mode (q, p) as a log carries it (the sets of the paper's Table I, and the
/// planned throw and the excitation): [`pendubot_control::Mode::symbol_of`].
pub fn mode_label(q: i8, p: u8) -> &'static str {
    pendubot_control::Mode::symbol_of(q, p)
}

/// The text at a mode change in the q panel: the new q and its symbol, e.g. "3 plan".
pub fn change_label(m: &ModeRecord) -> String {
    format!("{} {}", m.to_q, mode_label(m.to_q, m.p))
}

/// φ wrapped to (−π/2, 3π/2]: the equilibria 0 and π are both away from the cut.
pub fn display_wrap(a: f64) -> f64 {
    let h = std::f64::consts::FRAC_PI_2;
    wrap_angle(a - h) + h
}

/// `(t, display_wrap(φ))` broken into polylines wherever the wrapped angle jumps by more
/// than π.
pub fn wrapped_segments(t: &[f64], phi: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for (&t, &a) in t.iter().zip(phi) {
        let w = display_wrap(a);
        if let Some(&(_, prev)) = cur.last()
            && (w - prev).abs() > std::f64::consts::PI
        {
            out.push(std::mem::take(&mut cur));
        }
        cur.push((t, w));
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Every `stride`-th index so that at most about `max_points` remain (the last always kept).
fn decimated(n: usize, max_points: usize) -> Vec<usize> {
    let stride = n.div_ceil(max_points.max(1)).max(1);
    let mut idx: Vec<usize> = (0..n).step_by(stride).collect();
    if n > 0 && idx.last() != Some(&(n - 1)) {
        idx.push(n - 1);
    }
    idx
}

/// A drawing area on an in-memory RGB canvas.
pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// A chart of a time strip: t and the value on linear axes.
type StripChart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// How a time strip's axes are labelled.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Axes<'s> {
    /// The value axis' name.
    pub y_desc: &'s str,
    /// Name the t axis (the bottom strip), with room for it.
    pub t_axis: bool,
    /// The label area below the strip without the t axis' name, px.
    pub x_label_area: u32,
    /// How many value labels (None: plotters' choice).
    pub y_labels: Option<usize>,
    /// Label the value axis with whole numbers (the mode q).
    pub whole: bool,
}

/// One panel of the stacked time strips over `t` × `y`: the strips' margins, a mesh without
/// light lines, the bundled font.
pub(crate) fn strip<'a, 'b>(
    area: &'a Area<'b>,
    (t0, t1): (f64, f64),
    (y0, y1): (f64, f64),
    axes: Axes<'_>,
) -> std::result::Result<StripChart<'a, 'b>, Box<dyn std::error::Error>> {
    let mut chart = ChartBuilder::on(area)
        .margin_left(10)
        .margin_right(20)
        .margin_top(6)
        .x_label_area_size(if axes.t_axis { 40 } else { axes.x_label_area })
        .y_label_area_size(70)
        .build_cartesian_2d(t0..t1, y0..y1)?;
    let whole = |y: &f64| format!("{y:.0}");
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(axes.y_desc)
        .light_line_style(WHITE.mix(0.0))
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16));
    if axes.t_axis {
        mesh.x_desc("t [s]");
    }
    if let Some(n) = axes.y_labels {
        mesh.y_labels(n);
    }
    if axes.whole {
        mesh.y_label_formatter(&whole);
    }
    mesh.draw()?;
    Ok(chart)
}

/// The legend box of a chart, at `pos`.
pub(crate) fn legend<'a, 'b: 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
    pos: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FAMILY, 13))
        .draw()?;
    Ok(())
}
/// An error and its sources as text, innermost last (plotters' own Display shows a Debug form).
pub fn error_text(e: &dyn std::error::Error) -> String {
    let mut parts = Vec::new();
    let mut cur = e.source();
    while let Some(s) = cur {
        parts.push(s.to_string());
        cur = s.source();
    }
    match parts.last() {
        Some(inner) => inner.clone(),
        None => e.to_string(),
    }
}

/// What drawing returns: plotters' errors boxed.
pub type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;

/// Draws with `draw` on a white-filled canvas of `size` px and writes it to `path` as a PNG.
/// Errors name the file: `drawing P: …` (plotters), `writing P: <the I/O error>`.
pub fn save_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<()> {
    let (w, h) = size;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        let drawn: DrawResult = root
            .fill(&WHITE)
            .map_err(Into::into)
            .and_then(|()| draw(&root))
            .and_then(|()| root.present().map_err(Into::into));
        drawn.map_err(|e| anyhow!("drawing {}: {}", path.display(), error_text(e.as_ref())))?;
    }
    let png = encode_png(&rgb, w, h).with_context(|| format!("encoding {}", path.display()))?;
    std::fs::write(path, png).with_context(|| format!("writing {}", path.display()))
}

/// `rgb` (8-bit RGB, row by row, `w` × `h`) as the bytes of a PNG file.
fn encode_png(rgb: &[u8], w: u32, h: u32) -> std::result::Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

/// Draws `log` to the PNG `out` of `size` px: the paper's Figure 4 panels, or with `dashboard`
/// a still of the Foxglove layout. [`register_font`] must have been called.
pub fn draw_log(log: &LogContents, out: &Path, size: (u32, u32), dashboard: bool) -> Result<()> {
    save_png(out, size, |root| draw_log_on(root, log, size, dashboard))
}

fn draw_log_on(
    root: &Area<'_>,
    log: &LogContents,
    size: (u32, u32),
    dashboard: bool,
) -> DrawResult {
    let idx = decimated(log.states.len(), 4 * size.0 as usize);
    let s: Vec<_> = idx.iter().map(|&i| log.states[i]).collect();
    let t: Vec<f64> = s.iter().map(|s| s.t).collect();
    let t0 = t.first().copied().unwrap_or(0.0);
    let mut t1 = t.last().copied().unwrap_or(1.0);
    if t1 <= t0 {
        t1 = t0 + 1.0;
    }
    let col =
        |f: &dyn Fn(&pendubot_log::StateSample) -> f64| -> Vec<f64> { s.iter().map(f).collect() };

    let (title, body) = root.split_vertically(36);
    title.draw(&Text::new(
        "pendubot run: φ1, φ2 and the mode q (cf. Fig. 4 of the paper)",
        (12, 8),
        (FAMILY, 20).into_font().color(&BLACK),
    ))?;
    let (left, right) = if dashboard {
        let (l, r) = body.split_horizontally((62).percent_width());
        (l, Some(r))
    } else {
        (body, None)
    };
    let panels = left.split_evenly((if dashboard { 4 } else { 3 }, 1));
    let angle = |area: &Area, name: &str, est: Vec<f64>, meas: Vec<f64>, c: RGBColor, light| {
        angle_panel(area, (t0, t1), &log.modes, name, &t, &est, &meas, c, light)
    };
    angle(
        &panels[0],
        "φ1 [rad]",
        col(&|s| s.x_hat[0]),
        col(&|s| s.phi_meas[0]),
        PHI1,
        PHI1_LIGHT,
    )?;
    angle(
        &panels[1],
        "φ2 [rad]",
        col(&|s| s.x_hat[2]),
        col(&|s| s.phi_meas[1]),
        PHI2,
        PHI2_LIGHT,
    )?;
    mode_panel(
        &panels[2],
        (t0, t1),
        &log.modes,
        &t,
        &col(&|s| f64::from(s.q)),
    )?;
    if let Some(right) = right {
        signal_panel(
            &panels[3],
            (t0, t1),
            &log.modes,
            "u [N·m]",
            &[(t.as_slice(), col(&|s| s.u), BLACK, "u")],
        )?;
        let (arm_area, v_area) = right.split_vertically((50).percent_height());
        arm_panel(&arm_area, log)?;
        lyapunov_panel(
            &v_area,
            (t0, t1),
            &log.modes,
            &t,
            &[
                (col(&|s| s.v_u), PHI1, "V_u"),
                (col(&|s| s.v_r), PHI2, "V_r"),
                (col(&|s| s.w_r), RGBColor(30, 140, 30), "W_r"),
            ],
        )?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn angle_panel(
    area: &Area,
    (t0, t1): (f64, f64),
    modes: &[ModeRecord],
    name: &str,
    t: &[f64],
    est: &[f64],
    meas: &[f64],
    color: RGBColor,
    light: RGBColor,
) -> DrawResult {
    const Y0: f64 = -1.75;
    const Y1: f64 = 4.9;
    let pi = std::f64::consts::PI;
    let mut chart = strip(
        area,
        (t0, t1),
        (Y0, Y1),
        Axes {
            y_desc: name,
            t_axis: false,
            x_label_area: 28,
            y_labels: Some(9),
            whole: false,
        },
    )?;
    mode_lines(&mut chart, modes, (Y0, Y1))?;
    chart
        .draw_series(
            wrapped_segments(t, meas)
                .into_iter()
                .map(|seg| PathElement::new(seg, light.stroke_width(1))),
        )?
        .label("measured")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], light.stroke_width(2)));
    chart
        .draw_series(
            wrapped_segments(t, est)
                .into_iter()
                .map(|seg| PathElement::new(seg, color.stroke_width(2))),
        )?
        .label("estimated")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    chart.draw_series(DashedLineSeries::new(
        [(t0, pi), (t1, pi)],
        4,
        4,
        BLACK.mix(0.3).stroke_width(1),
    ))?;
    chart.draw_series(DashedLineSeries::new(
        [(t0, 0.0), (t1, 0.0)],
        4,
        4,
        BLACK.mix(0.3).stroke_width(1),
    ))?;
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

fn mode_lines<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    modes: &[ModeRecord],
    (y0, y1): (f64, f64),
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart.draw_series(
        modes
            .iter()
            .filter(|m| m.reason != "start")
            .map(|m| PathElement::new(vec![(m.t, y0), (m.t, y1)], MARK.stroke_width(1))),
    )?;
    Ok(())
}

/// The axes of the mode strip, the bottom one: q in whole numbers over t.
pub(crate) const Q_AXES: Axes<'static> = Axes {
    y_desc: "q",
    t_axis: true,
    x_label_area: 40,
    y_labels: Some(7),
    whole: true,
};

fn mode_panel(
    area: &Area,
    (t0, t1): (f64, f64),
    modes: &[ModeRecord],
    t: &[f64],
    q: &[f64],
) -> DrawResult {
    // Room for the excitation's q = 4 when a log has it (the paper's q and the planned throw
    // fit in [−3, 3]).
    let top = q.iter().copied().fold(3.0, f64::max);
    let (y0, y1) = (-3.6, if top > 3.0 { top + 0.6 } else { 3.0 });
    let mut chart = strip(area, (t0, t1), (y0, y1), Q_AXES)?;
    mode_lines(&mut chart, modes, (y0, y1))?;
    // q as a step function: hold each value until the next sample.
    let mut steps = Vec::with_capacity(2 * t.len());
    for (i, (&ti, &qi)) in t.iter().zip(q).enumerate() {
        if i > 0 {
            steps.push((ti, q[i - 1]));
        }
        steps.push((ti, qi));
    }
    chart.draw_series(LineSeries::new(steps, BLACK.stroke_width(2)))?;
    let font = (FAMILY, 13).into_font().color(&BLACK);
    chart.draw_series(modes.iter().map(|m| {
        Text::new(
            change_label(m),
            (m.t, f64::from(m.to_q) + 0.25),
            font.clone(),
        )
    }))?;
    Ok(())
}

/// A plain signal over time (the u panel of the dashboard).
fn signal_panel(
    area: &Area,
    (t0, t1): (f64, f64),
    modes: &[ModeRecord],
    name: &str,
    series: &[(&[f64], Vec<f64>, RGBColor, &str)],
) -> DrawResult {
    let finite = series
        .iter()
        .flat_map(|s| s.1.iter())
        .filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo < hi { (lo, hi) } else { (-1.0, 1.0) };
    let pad = 0.05 * (hi - lo);
    let mut chart = strip(
        area,
        (t0, t1),
        (lo - pad, hi + pad),
        Axes {
            y_desc: name,
            t_axis: true,
            x_label_area: 40,
            y_labels: None,
            whole: false,
        },
    )?;
    mode_lines(&mut chart, modes, (lo - pad, hi + pad))?;
    for (t, v, c, _) in series {
        chart.draw_series(LineSeries::new(
            t.iter().copied().zip(v.iter().copied()),
            c.stroke_width(1),
        ))?;
    }
    Ok(())
}

/// V_u, V_r, W_r on a log scale (they span many decades), floored at 1e-4.
fn lyapunov_panel(
    area: &Area,
    (t0, t1): (f64, f64),
    modes: &[ModeRecord],
    t: &[f64],
    series: &[(Vec<f64>, RGBColor, &str)],
) -> DrawResult {
    const FLOOR: f64 = 1e-4;
    let hi = series
        .iter()
        .flat_map(|s| s.0.iter())
        .filter(|v| v.is_finite())
        .fold(1.0_f64, |a, &v| a.max(v));
    let mut chart = ChartBuilder::on(area)
        .margin_left(10)
        .margin_right(20)
        .margin_top(6)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(t0..t1, (FLOOR..hi * 2.0).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("V_u, V_r, W_r")
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .light_line_style(WHITE.mix(0.0))
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .draw()?;
    chart.draw_series(
        modes
            .iter()
            .filter(|m| m.reason != "start")
            .map(|m| PathElement::new(vec![(m.t, FLOOR), (m.t, hi * 2.0)], MARK.stroke_width(1))),
    )?;
    for (v, c, name) in series {
        let c = *c;
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(
                    v.iter()
                        .map(|v| if v.is_finite() { v.max(FLOOR) } else { FLOOR }),
                ),
                c.stroke_width(2),
            ))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)
}

/// The arm in the x–z plane as the 3D panel draws it (`pendubot_log::schema::link_points`,
/// the writer's default link lengths): the tip's trace, the pose at each mode change (thin)
/// and at the end (bold).
fn arm_panel(area: &Area, log: &LogContents) -> DrawResult {
    let scene = pendubot_log::SceneOptions::default();
    let (l1, l2) = (scene.link1_m, scene.link2_m);
    let r = 1.1 * (l1 + l2);
    let (w, h) = area.dim_in_pixel();
    // Equal scales on both axes.
    let aspect = f64::from(w.saturating_sub(60).max(1)) / f64::from(h.saturating_sub(40).max(1));
    let mut chart = ChartBuilder::on(area)
        .caption("arm (x–z plane, as in the 3D panel)", (FAMILY, 16))
        .margin(8)
        .x_label_area_size(24)
        .y_label_area_size(36)
        .build_cartesian_2d(-r * aspect..r * aspect, -r..r)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .label_style((FAMILY, 12))
        .draw()?;
    let pose = |s: &pendubot_log::StateSample| {
        let (e, tip) = pendubot_log::schema::link_points(l1, l2, s.x_hat[0], s.x_hat[2]);
        ((e[0], e[2]), (tip[0], tip[2]))
    };
    let idx = decimated(log.states.len(), 3000);
    chart.draw_series(std::iter::once(PathElement::new(
        idx.iter()
            .map(|&i| pose(&log.states[i]).1)
            .collect::<Vec<_>>(),
        BLACK.mix(0.15).stroke_width(1),
    )))?;
    let arm = |s: &pendubot_log::StateSample, width: u32, alpha: f64| {
        let (e, tip) = pose(s);
        [
            PathElement::new(
                vec![(0.0, 0.0), e],
                RGBColor(50, 100, 230).mix(alpha).stroke_width(width),
            ),
            PathElement::new(
                vec![e, tip],
                RGBColor(230, 100, 50).mix(alpha).stroke_width(width),
            ),
        ]
    };
    for m in &log.modes {
        if let Some(s) = log.states.iter().find(|s| s.t >= m.t) {
            chart.draw_series(arm(s, 2, 0.35))?;
        }
    }
    if let Some(last) = log.states.last() {
        chart.draw_series(arm(last, 5, 1.0))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wrapped_angle_breaks_where_it_crosses_pi() {
        let t = [0.0, 1.0, 2.0, 3.0];
        let phi = [4.5, 4.6, 4.8, 4.9]; // crosses 3π/2 between samples 1 and 2
        let segs = wrapped_segments(&t, &phi);
        assert_eq!(segs.len(), 2);
        assert_eq!(segs[0].len(), 2);
        assert!(segs[1][0].1 < -1.4);
        // Hanging (π, and −π) and upright stay inside the axis, unbroken.
        assert!((display_wrap(-std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(display_wrap(0.0), 0.0);
        assert_eq!(wrapped_segments(&t, &[3.1, 3.2, -3.1, -3.0]).len(), 1);
    }

    #[test]
    fn decimation_keeps_the_ends_and_bounds_the_count() {
        let idx = decimated(60_001, 4_800);
        assert!(idx.len() <= 4_802, "{}", idx.len());
        assert_eq!(idx[0], 0);
        assert_eq!(*idx.last().unwrap(), 60_000);
        assert_eq!(decimated(3, 100), vec![0, 1, 2]);
    }

    #[test]
    fn mode_changes_are_labelled_with_the_controls_symbols() {
        let change = |to_q, p| ModeRecord {
            t: 1.0,
            from_q: 0,
            to_q,
            p,
            reason: "test".to_string(),
        };
        // The planned throw was labelled "3 ?" before the names came from one place.
        assert_eq!(change_label(&change(3, 1)), "3 plan");
        assert_eq!(change_label(&change(-3, 1)), "-3 κu");
        assert_eq!(change_label(&change(1, 2)), "1 ru→r");
        assert_eq!(change_label(&change(4, 0)), "4 excite");
        // An excitation logged before issue 20 (q = 0, p = 0) is still the excitation.
        assert_eq!(change_label(&change(0, 0)), "0 excite");
        assert_eq!(change_label(&change(0, 1)), "0 κ0");
        assert_eq!(change_label(&change(9, 1)), "9 ?");
    }

    #[test]
    fn plotters_is_built_without_system_font_lookup() {
        // With plotters' `ttf` feature font-kit would be linked and look for system fonts;
        // the bundled font must be the only one.
        let lock =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.lock"))
                .unwrap();
        assert!(lock.contains("name = \"ab_glyph\""));
        assert!(!lock.contains("name = \"font-kit\""));
    }

    #[test]
    fn the_bundled_font_registers_and_renders() {
        register_font().unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.png");
        save_png(&path, (200, 50), |root| {
            root.draw(&Text::new("φ1 κu", (5, 5), (FAMILY, 30).into_font()))?;
            Ok(())
        })
        .unwrap();
        // Decoded back: an 8-bit RGB image of that size, with the text's dark pixels in it.
        let mut reader = png::Decoder::new(std::fs::File::open(&path).unwrap())
            .read_info()
            .unwrap();
        let mut rgb = vec![0; reader.output_buffer_size()];
        let frame = reader.next_frame(&mut rgb).unwrap();
        assert_eq!((frame.width, frame.height), (200, 50));
        assert_eq!(frame.color_type, png::ColorType::Rgb);
        let dark = rgb[..frame.buffer_size()]
            .chunks(3)
            .filter(|p| p[0] < 128)
            .count();
        assert!(dark > 50, "no text drawn: {dark} dark pixels");
    }
}

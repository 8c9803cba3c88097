//! The plots of `pendubot bench`: the swing-up time histogram (global), one panel per criterion
//! (robustness) and a Figure-4-style strip of one episode with its resets shaded (knockdown).
//! Fonts as in `plot_cmd` (bundled, no system fonts needed).

use super::{
    Area, Axes, DrawResult, FAMILY, Q_AXES, display_wrap, legend, register_font, save_png, strip,
};
use anyhow::Result;
use pendubot_daq::sim::Reset;
use pendubot_runner::bench::{
    CriterionScore, GlobalReport, KNOCKDOWN_UP_FRACTION, KnockdownEpisode, LimitReport,
    RobustnessReport, TracePoint,
};
use plotters::prelude::*;
use std::path::Path;

const PASS: RGBColor = RGBColor(30, 150, 60);
const FAIL: RGBColor = RGBColor(200, 40, 40);
const PHI1: RGBColor = RGBColor(200, 20, 20);
const PHI2: RGBColor = RGBColor(20, 40, 200);
const SHADE: RGBColor = RGBColor(235, 200, 120);

/// Histogram of `upright_since_s` of the successful runs.
pub fn global(path: &Path, report: &GlobalReport) -> Result<()> {
    register_font()?;
    save_png(path, (1000, 600), |root| draw_global(root, report))
}

fn draw_global(root: &Area<'_>, report: &GlobalReport) -> DrawResult {
    let times: Vec<f64> = report
        .results
        .iter()
        .filter(|r| r.summary.upright)
        .filter_map(|r| r.summary.upright_since_s)
        .collect();
    let t_max = times.iter().copied().fold(1.0, f64::max).ceil();
    let bins = 60usize;
    let width = t_max / bins as f64;
    let mut counts = vec![0u32; bins];
    for t in &times {
        counts[((t / width) as usize).min(bins - 1)] += 1;
    }
    let c_max = counts.iter().copied().max().unwrap_or(1).max(1);
    let caption = format!(
        "bench global: {}/{} upright ({:.1} %), {} s runs; median {} s",
        report.succeeded,
        report.runs,
        100.0 * report.success_rate,
        report.duration_s,
        report
            .upright_since_s
            .median
            .map_or("–".into(), |m| format!("{m:.2}"))
    );
    let mut chart = ChartBuilder::on(root)
        .caption(caption, (FAMILY, 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, 0.0..f64::from(c_max) * 1.1)?;
    chart
        .configure_mesh()
        .x_desc("upright_since_s [s] (time of the last entry into q = −3)")
        .y_desc("runs")
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .draw()?;
    chart.draw_series(counts.iter().enumerate().map(|(i, &c)| {
        let x0 = i as f64 * width;
        Rectangle::new(
            [(x0, 0.0), (x0 + width, f64::from(c))],
            PHI2.mix(0.7).filled(),
        )
    }))?;
    Ok(())
}

/// The controller's time against the bound, one point per start, with the lines ratio 1 and
/// the median ratio.
pub fn limit(path: &Path, report: &LimitReport) -> Result<()> {
    register_font()?;
    save_png(path, (1000, 700), |root| draw_limit(root, report))
}

fn draw_limit(root: &Area<'_>, report: &LimitReport) -> DrawResult {
    let points: Vec<(f64, f64)> = report
        .results
        .iter()
        .filter_map(|r| Some((r.bound_s?, r.ours_s?)))
        .collect();
    let top = points.iter().map(|p| p.0.max(p.1)).fold(0.5, f64::max) * 1.1;
    let median = report.ratio.median.unwrap_or(1.0);
    let caption = format!(
        "bench limit: {} starts at {} N·m; ours / bound median {:.2}, p95 {}",
        report.runs,
        report.torque_limit_nm,
        median,
        report.ratio.p95.map_or("–".into(), |v| format!("{v:.2}"))
    );
    let mut chart = ChartBuilder::on(root)
        .caption(caption, (FAMILY, 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..top, 0.0..top)?;
    chart
        .configure_mesh()
        .x_desc("bound: shortest time to V_u <= c_u under the torque limit [s]")
        .y_desc("ours: upright_since_s [s]")
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 16))
        .draw()?;
    chart.draw_series(LineSeries::new(
        [(0.0, 0.0), (top, top)],
        BLACK.stroke_width(1),
    ))?;
    chart.draw_series(LineSeries::new(
        [(0.0, 0.0), (top / median.max(1.0), top)],
        PASS.stroke_width(1),
    ))?;
    chart.draw_series(
        points
            .iter()
            .map(|&(b, o)| Circle::new((b, o), 3, PHI2.mix(0.7).filled())),
    )?;
    Ok(())
}

/// One panel per criterion: success against the parameter.
pub fn robustness(path: &Path, report: &RobustnessReport) -> Result<()> {
    register_font()?;
    save_png(path, (1400, 900), |root| draw_robustness(root, report))
}

fn draw_robustness(root: &Area<'_>, report: &RobustnessReport) -> DrawResult {
    let (title, body) = root.split_vertically(40);
    title.draw(&Text::new(
        format!(
            "bench robustness: overall {:.3} (green: success, red: failure)",
            report.overall
        ),
        (14, 10),
        (FAMILY, 20).into_font().color(&BLACK),
    ))?;
    let panels = body.split_evenly((2, 3));
    let c = &report.criteria;
    model_panel(&panels[0], &c.model)?;
    line_panel(
        &panels[1],
        "measurement noise",
        "angle noise σ [rad]",
        &c.measurement_noise,
    )?;
    line_panel(
        &panels[2],
        "torque noise",
        "torque noise σ [N·m]",
        &c.torque_noise,
    )?;
    line_panel(
        &panels[3],
        "motor response",
        "k of u ← u + k(u_cmd − u)",
        &c.motor_response,
    )?;
    line_panel(&panels[4], "delay", "delay of the angles [s]", &c.delay)?;
    line_panel(
        &panels[5],
        "perturbation",
        "run (3 Gaussian pulses)",
        &c.perturbation,
    )?;
    Ok(())
}

/// The model-mismatch cases as a grid: one row per parameter, one column per value.
fn model_panel(area: &Area, crit: &CriterionScore) -> DrawResult {
    let mut params: Vec<&str> = Vec::new();
    for c in &crit.cases {
        if !params.contains(&c.parameter.as_str()) {
            params.push(&c.parameter);
        }
    }
    let cols = crit
        .cases
        .iter()
        .filter(|c| c.parameter == params[0])
        .count()
        .max(1);
    let rows = params.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("model mismatch: {:.3}", crit.score), (FAMILY, 17))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(10)
        .build_cartesian_2d(0.0..cols as f64, 0.0..rows as f64)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_y_axis()
        .x_desc("value index (θ1–θ5: ×0.75…1.25, θ6, θ7: ×0…2, Coulomb 0…0.2 N·m)")
        .label_style((FAMILY, 12))
        .axis_desc_style((FAMILY, 12))
        .draw()?;
    for (r, p) in params.iter().enumerate() {
        let row = (rows - 1 - r) as f64;
        for (j, c) in crit.cases.iter().filter(|c| c.parameter == *p).enumerate() {
            let color = if c.success { PASS } else { FAIL };
            chart.draw_series(std::iter::once(Rectangle::new(
                [(j as f64 + 0.05, row + 0.05), (j as f64 + 0.95, row + 0.95)],
                color.filled(),
            )))?;
        }
        chart.draw_series(std::iter::once(Text::new(
            p.to_string(),
            (0.2, row + 0.75),
            (FAMILY, 13).into_font().color(&WHITE),
        )))?;
    }
    Ok(())
}

/// Success (or the fraction of successful runs) against the parameter.
fn line_panel(area: &Area, name: &str, x_desc: &str, crit: &CriterionScore) -> DrawResult {
    let x0 = crit.cases.first().map_or(0.0, |c| c.value);
    let mut x1 = crit.cases.last().map_or(1.0, |c| c.value);
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = 0.03 * (x1 - x0);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{name}: {:.3}", crit.score), (FAMILY, 17))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), -0.05..1.05)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("successful fraction")
        .x_labels(6)
        .label_style((FAMILY, 12))
        .axis_desc_style((FAMILY, 13))
        .draw()?;
    let pts: Vec<(f64, f64)> = crit
        .cases
        .iter()
        .map(|c| (c.value, c.successes as f64 / c.runs.max(1) as f64))
        .collect();
    chart.draw_series(LineSeries::new(pts.clone(), BLACK.mix(0.4)))?;
    chart.draw_series(
        crit.cases
            .iter()
            .zip(&pts)
            .map(|(c, &p)| Circle::new(p, 5, if c.success { PASS } else { FAIL }.filled())),
    )?;
    if crit.cases.iter().any(|c| c.runs > 1) {
        chart.draw_series(DashedLineSeries::new(
            [(x0 - pad, 0.5), (x1 + pad, 0.5)],
            4,
            4,
            BLACK.mix(0.5).stroke_width(1),
        ))?;
    }
    Ok(())
}

/// φ1, φ2, the tip height and q over one episode, the resets shaded.
pub fn knockdown(
    path: &Path,
    episode: &KnockdownEpisode,
    resets: &[Reset],
    trace: &[TracePoint],
) -> Result<()> {
    register_font()?;
    save_png(path, (1400, 900), |root| {
        draw_knockdown(root, episode, resets, trace)
    })
}

fn shade<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    resets: &[Reset],
    (y0, y1): (f64, f64),
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart.draw_series(resets.iter().map(|r| {
        Rectangle::new(
            [(r.t_start_s, y0), (r.t_start_s + r.duration_s, y1)],
            SHADE.filled(),
        )
    }))?;
    Ok(())
}

fn draw_knockdown(
    root: &Area<'_>,
    episode: &KnockdownEpisode,
    resets: &[Reset],
    trace: &[TracePoint],
) -> DrawResult {
    let t1 = trace.last().map_or(60.0, |p| p.t).max(1.0);
    let (title, body) = root.split_vertically(40);
    title.draw(&Text::new(
        format!(
            "bench knockdown, episode seed {}: score {:.3} (uptime {:.1} s), {} swing-ups; resets shaded",
            episode.seed, episode.score, episode.uptime_s, episode.swingups
        ),
        (14, 10),
        (FAMILY, 20).into_font().color(&BLACK),
    ))?;
    let panels = body.split_evenly((3, 1));
    // φ1 and φ2 (true, wrapped for display to (−π/2, 3π/2]).
    let (y0, y1) = (-1.75, 4.9);
    let upper = |y_desc| Axes {
        y_desc,
        t_axis: false,
        x_label_area: 25,
        y_labels: None,
        whole: false,
    };
    let mut chart = strip(&panels[0], (0.0, t1), (y0, y1), upper("φ1, φ2 [rad]"))?;
    shade(&mut chart, resets, (y0, y1))?;
    for (i, color, name) in [(0usize, PHI1, "φ1"), (1, PHI2, "φ2")] {
        let mut segs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for p in trace {
            let w = display_wrap(p.phi[i]);
            if let Some(seg) = segs.last_mut() {
                if let Some(&(_, prev)) = seg.last()
                    && (w - prev).abs() > std::f64::consts::PI
                {
                    segs.push(Vec::new());
                }
                if let Some(seg) = segs.last_mut() {
                    seg.push((p.t, w));
                }
            }
        }
        chart
            .draw_series(
                segs.into_iter()
                    .map(|s| PathElement::new(s, color.stroke_width(2))),
            )?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    // Tip height.
    let (y0, y1) = (-1.05, 1.05);
    let mut chart = strip(
        &panels[1],
        (0.0, t1),
        (y0, y1),
        upper("tip height / (l1 + l2)"),
    )?;
    shade(&mut chart, resets, (y0, y1))?;
    chart.draw_series(DashedLineSeries::new(
        [(0.0, KNOCKDOWN_UP_FRACTION), (t1, KNOCKDOWN_UP_FRACTION)],
        4,
        4,
        PASS.stroke_width(1),
    ))?;
    chart.draw_series(LineSeries::new(
        trace.iter().map(|p| (p.t, p.height)),
        BLACK.stroke_width(2),
    ))?;
    // q.
    let (y0, y1) = (-3.6, 3.0);
    let mut chart = strip(&panels[2], (0.0, t1), (y0, y1), Q_AXES)?;
    shade(&mut chart, resets, (y0, y1))?;
    chart.draw_series(LineSeries::new(
        trace.iter().map(|p| (p.t, f64::from(p.q))),
        BLACK.stroke_width(2),
    ))?;
    Ok(())
}

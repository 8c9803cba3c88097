//! The plots of `pendubot bench`: the swing-up time histogram (global), one panel per criterion
//! (robustness) and a Figure-4-style strip of one episode with its resets shaded (knockdown).
//! Fonts as in `plot_cmd` (bundled, no system fonts needed).

use super::{
    Area, Axes, DrawResult, FAMILY, Q_AXES, display_wrap, legend, register_font, save_png, strip,
};
use anyhow::Result;
use pendubot_daq::sim::Reset;
use pendubot_runner::bench::{
    Case, CriterionScore, DfkiV2Report, GlobalReport, KNOCKDOWN_UP_FRACTION, KnockdownEpisode,
    LimitReport, RobustnessReport, TracePoint,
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
    save_png(path, (1500, 1100), |root| draw_robustness(root, report))
}

/// The plot of `bench robustness --protocol dfki-v2`: the model parameters one panel each,
/// then the other five criteria and `angle_noise`.
pub fn dfki_v2(path: &Path, report: &DfkiV2Report) -> Result<()> {
    register_font()?;
    save_png(path, (1500, 1100), |root| draw_dfki_v2(root, report))
}

/// One panel's x axis: what it shows, the factor from a case's value to it, the nominal.
struct XAxis<'a> {
    desc: &'a str,
    /// x = value × factor (1000 for a delay in ms).
    factor: f64,
    nominal: Option<f64>,
}

fn title(root: &Area<'_>, text: String) -> DrawResult {
    root.draw(&Text::new(
        text,
        (14, 10),
        (FAMILY, 20).into_font().color(&BLACK),
    ))?;
    Ok(())
}

/// The model cases, one small panel per parameter (at most 10, in two rows of five), each
/// against the parameter's value (`x` of a case) with its nominal marked.
fn model_panels(
    area: &Area,
    crit: &CriterionScore,
    x: impl Fn(&Case) -> (f64, Option<f64>, &'static str),
) -> DrawResult {
    let mut params: Vec<&str> = Vec::new();
    for c in &crit.cases {
        if !params.contains(&c.parameter.as_str()) {
            params.push(&c.parameter);
        }
    }
    let (head, grid) = area.split_vertically(28);
    head.draw(&Text::new(
        format!(
            "model: {:.3} ({} of {} cases)",
            crit.score,
            crit.cases.iter().filter(|c| c.success).count(),
            crit.cases.len()
        ),
        (14, 4),
        (FAMILY, 17).into_font().color(&BLACK),
    ))?;
    let panels = grid.split_evenly((2, 5));
    for (p, panel) in params.iter().zip(&panels) {
        let cases: Vec<Case> = crit
            .cases
            .iter()
            .filter(|c| c.parameter == *p)
            .map(|c| Case {
                value: x(c).0,
                ..c.clone()
            })
            .collect();
        let (nominal, desc) =
            crit.cases
                .iter()
                .find(|c| c.parameter == *p)
                .map_or((None, ""), |c| {
                    let (_, n, d) = x(c);
                    (n, d)
                });
        let passed = cases.iter().filter(|c| c.success).count();
        line_panel(
            panel,
            &format!("{p}: {passed}/{}", cases.len()),
            &cases,
            &XAxis {
                desc,
                factor: 1.0,
                nominal,
            },
            14,
        )?;
    }
    Ok(())
}

fn draw_robustness(root: &Area<'_>, report: &RobustnessReport) -> DrawResult {
    let (head, body) = root.split_vertically(40);
    title(
        &head,
        format!(
            "bench robustness: overall {:.3} (green: success, red: failure; dashed: nominal)",
            report.overall
        ),
    )?;
    let (top, bottom) = body.split_vertically(body.dim_in_pixel().1 * 9 / 20);
    let c = &report.criteria;
    model_panels(&top, &c.model, |c| {
        if c.parameter.starts_with("coulomb") {
            (c.value, Some(0.0), "Coulomb friction [N·m]")
        } else {
            (c.value, Some(1.0), "scale factor")
        }
    })?;
    let panels = bottom.split_evenly((2, 3));
    let criteria = [
        (
            "measurement noise",
            &c.measurement_noise,
            "angle noise σ [rad]",
            1.0,
            0.0,
        ),
        (
            "torque noise",
            &c.torque_noise,
            "torque noise σ [N·m]",
            1.0,
            0.0,
        ),
        (
            "motor response",
            &c.motor_response,
            "k of u ← u + k(u_cmd − u) per period",
            1.0,
            1.0,
        ),
        ("delay", &c.delay, "delay of the angles [ms]", 1000.0, 0.0),
        (
            "perturbation",
            &c.perturbation,
            "run (3 Gaussian pulses)",
            1.0,
            f64::NAN,
        ),
    ];
    for ((name, crit, desc, factor, nominal), panel) in criteria.into_iter().zip(&panels) {
        criterion_panel(panel, name, crit, desc, factor, nominal)?;
    }
    Ok(())
}

fn draw_dfki_v2(root: &Area<'_>, report: &DfkiV2Report) -> DrawResult {
    let (head, body) = root.split_vertically(40);
    title(
        &head,
        format!(
            "bench robustness --protocol dfki-v2: overall {:.3} (model criterion: {} form; green: success, red: failure; dashed: nominal)",
            report.overall, report.model_form
        ),
    )?;
    let (top, bottom) = body.split_vertically(body.dim_in_pixel().1 * 9 / 20);
    let c = &report.criteria;
    model_panels(&top, &c.model, |c| match c.scale {
        Some(s) => (s, Some(1.0), "scale factor"),
        None => {
            let desc = match c.parameter.as_str() {
                "Ir" => "Ir [kg·m²]",
                "b1" | "b2" => "viscous friction [N·m·s]",
                _ => "cf of cf·atan(100 φ̇) [N·m]",
            };
            (c.value, c.nominal, desc)
        }
    })?;
    let panels = bottom.split_evenly((2, 3));
    let criteria = [
        (
            "velocity noise",
            &c.velocity_noise,
            "velocity noise σ [rad/s] (held 2 ms)",
            1.0,
            0.0,
        ),
        (
            "torque noise",
            &c.torque_noise,
            "torque noise σ [N·m] (held 2 ms)",
            1.0,
            0.0,
        ),
        (
            "motor response",
            &c.motor_response,
            "k of u ← u + k(u_cmd − u) per 2 ms",
            1.0,
            1.0,
        ),
        ("delay", &c.delay, "delay of the angles [ms]", 1000.0, 0.0),
        (
            "perturbation",
            &c.perturbation,
            "run (Gaussian pulses)",
            1.0,
            f64::NAN,
        ),
        (
            "angle noise (ours, outside the mean)",
            &report.angle_noise,
            "angle noise σ [rad]",
            1.0,
            0.0,
        ),
    ];
    for ((name, crit, desc, factor, nominal), panel) in criteria.into_iter().zip(&panels) {
        criterion_panel(panel, name, crit, desc, factor, nominal)?;
    }
    Ok(())
}

fn criterion_panel(
    area: &Area,
    name: &str,
    crit: &CriterionScore,
    desc: &str,
    factor: f64,
    nominal: f64,
) -> DrawResult {
    line_panel(
        area,
        &format!("{name}: {:.3}", crit.score),
        &crit.cases,
        &XAxis {
            desc,
            factor,
            nominal: (!nominal.is_nan()).then_some(nominal),
        },
        17,
    )
}

/// Success (or the fraction of successful runs) against the parameter's value, the nominal
/// marked by a dashed vertical line.
fn line_panel(area: &Area, caption: &str, cases: &[Case], axis: &XAxis, font: u32) -> DrawResult {
    let xs: Vec<f64> = cases.iter().map(|c| c.value * axis.factor).collect();
    let x0 = xs.iter().copied().fold(f64::INFINITY, f64::min).min(1e300);
    let mut x1 = xs
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
        .max(-1e300);
    let x0 = if x0.is_finite() { x0 } else { 0.0 };
    if x1.partial_cmp(&x0) != Some(std::cmp::Ordering::Greater) {
        x1 = x0 + 1.0;
    }
    let pad = 0.05 * (x1 - x0);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FAMILY, font))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(40)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), -0.05..1.05)?;
    chart
        .configure_mesh()
        .x_desc(axis.desc)
        .y_desc("successful fraction")
        .x_labels(5)
        .x_label_formatter(&|v| {
            let a = v.abs();
            if a < 1e-12 {
                "0".to_string()
            } else if !(1e-2..1e4).contains(&a) {
                format!("{v:.0e}")
            } else {
                format!("{v:.3}")
                    .trim_end_matches('0')
                    .trim_end_matches('.')
                    .to_string()
            }
        })
        .label_style((FAMILY, 11))
        .axis_desc_style((FAMILY, 12))
        .draw()?;
    if let Some(n) = axis.nominal.map(|n| n * axis.factor)
        && (x0 - pad..=x1 + pad).contains(&n)
    {
        chart.draw_series(DashedLineSeries::new(
            [(n, -0.05), (n, 1.05)],
            3,
            3,
            BLUE.mix(0.6).stroke_width(1),
        ))?;
    }
    let pts: Vec<(f64, f64)> = cases
        .iter()
        .zip(&xs)
        .map(|(c, &x)| (x, c.successes as f64 / c.runs.max(1) as f64))
        .collect();
    chart.draw_series(LineSeries::new(pts.clone(), BLACK.mix(0.4)))?;
    chart.draw_series(
        cases
            .iter()
            .zip(&pts)
            .map(|(c, &p)| Circle::new(p, 4, if c.success { PASS } else { FAIL }.filled())),
    )?;
    if cases.iter().any(|c| c.runs > 1) {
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
    t1: f64,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    // Clipped to the panel: plotters draws an element's coordinates outside the axes' range
    // beyond the plotting area.
    chart.draw_series(
        resets
            .iter()
            .map(|r| {
                (
                    r.t_start_s.clamp(0.0, t1),
                    (r.t_start_s + r.duration_s).clamp(0.0, t1),
                )
            })
            .filter(|(a, b)| b > a)
            .map(|(a, b)| Rectangle::new([(a, y0), (b, y1)], SHADE.filled())),
    )?;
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
    shade(&mut chart, resets, (y0, y1), t1)?;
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
    shade(&mut chart, resets, (y0, y1), t1)?;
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
    shade(&mut chart, resets, (y0, y1), t1)?;
    chart.draw_series(LineSeries::new(
        trace.iter().map(|p| (p.t, f64::from(p.q))),
        BLACK.stroke_width(2),
    ))?;
    Ok(())
}

//! `bench grid`: the per-parameter robustness grid of the closed-loop throws (issue 9). Each
//! θi of the true plant alone is scaled by each factor, and every cell runs seeded random starts;
//! the controller keeps its nominal design, only the simulated plant changes. A run counts when
//! its summary says upright. Shared by `pendubot bench grid` and `tests/system/robust_throws.rs`.

use crate::bench::{Bench, Failure, par_map, random_run, run_seed};
use pendubot_daq::{DaqError, ErrorKind};
use pendubot_model::Theta;
use serde::Serialize;

/// The factors of the grid.
pub const SCALES: [f64; 8] = [0.8, 0.85, 0.9, 0.95, 1.05, 1.1, 1.15, 1.2];

/// What a grid runs.
#[derive(Debug, Clone, PartialEq)]
pub struct GridOptions {
    /// The θ indices scaled, 1…7.
    pub thetas: Vec<usize>,
    /// The scale factors.
    pub scales: Vec<f64>,
    /// Random starts per cell.
    pub runs_per_cell: usize,
    /// Simulated duration of each run, s.
    pub duration_s: f64,
    /// The bench's seed: run i (over all cells) uses `run_seed(seed, i)` for its start and its
    /// board's noise.
    pub seed: u64,
}

impl GridOptions {
    /// Checks the options against the nominal true plant before any run: θ indices 1…7, a
    /// positive finite scale, and every scaled plant inside the plant's physical range
    /// ([`Theta::check_range`]), so that a factor of 1e308 (or one that makes N singular) is
    /// refused, naming θi, the factor and the range. The message starts with the option it
    /// blames (`--thetas:` or `--scales:`).
    pub fn check(&self, nominal: &Theta) -> Result<(), String> {
        if let Some(t) = self.thetas.iter().find(|t| !(1..=7).contains(*t)) {
            return Err(format!("--thetas: {t} is not a θ index 1…7"));
        }
        for s in &self.scales {
            if !(s.is_finite() && *s > 0.0) {
                return Err(format!("--scales: {s:?} is not a positive factor"));
            }
            for &t in &self.thetas {
                let plant = scaled(nominal, t, *s);
                if let Err(e) = plant.check_range() {
                    return Err(format!(
                        "--scales: θ{t} × {s:?} = {:e} is outside the plant's range ({}: {})",
                        plant.to_array()[t - 1],
                        e.key.unwrap_or_default(),
                        e.message
                    ));
                }
            }
        }
        Ok(())
    }
}

/// `nominal` with θ`theta` scaled by `scale`.
fn scaled(nominal: &Theta, theta: usize, scale: f64) -> Theta {
    let mut t = nominal.to_array();
    t[theta - 1] *= scale;
    Theta::from_array(t, nominal.gravity)
}

/// One cell: θi × scale.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cell {
    /// `theta1` … `theta7`.
    pub parameter: String,
    /// The scale factor.
    pub scale: f64,
    /// Runs.
    pub runs: usize,
    /// Runs that ended upright.
    pub upright: usize,
    /// `upright / runs`.
    pub rate: f64,
}

/// The grid's report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GridReport {
    /// Every cell, θ-major.
    pub cells: Vec<Cell>,
    /// All runs.
    pub runs: usize,
    /// Runs upright over all cells.
    pub upright: usize,
    /// `upright / runs`.
    pub rate: f64,
    /// The runs that did not end upright, with reproducing commands.
    pub failures: Vec<Failure>,
}

impl GridReport {
    /// The cell of θi × scale.
    pub fn cell(&self, theta: usize, scale: f64) -> Option<&Cell> {
        let name = format!("theta{theta}");
        self.cells
            .iter()
            .find(|c| c.parameter == name && (c.scale - scale).abs() < 1e-12)
    }

    /// The grid's axes in the order of the cells: the parameters (rows) and the scales
    /// (columns).
    pub fn axes(&self) -> (Vec<String>, Vec<f64>) {
        let mut scales: Vec<f64> = Vec::new();
        let mut params: Vec<String> = Vec::new();
        for c in &self.cells {
            if !scales.iter().any(|s| (s - c.scale).abs() < 1e-12) {
                scales.push(c.scale);
            }
            if !params.contains(&c.parameter) {
                params.push(c.parameter.clone());
            }
        }
        (params, scales)
    }

    /// The grid as a markdown table (θ rows, scale columns, `upright/runs` cells).
    pub fn markdown(&self) -> String {
        let (params, scales) = self.axes();
        let mut t = String::from("| θ |");
        for s in &scales {
            t.push_str(&format!(" ×{s:.2} |"));
        }
        t.push_str("\n|---|");
        for _ in &scales {
            t.push_str("---|");
        }
        t.push('\n');
        for p in &params {
            t.push_str(&format!("| {} |", p.replace("theta", "θ")));
            for s in &scales {
                match self
                    .cells
                    .iter()
                    .find(|c| &c.parameter == p && (c.scale - s).abs() < 1e-12)
                {
                    Some(c) => t.push_str(&format!(" {}/{} |", c.upright, c.runs)),
                    None => t.push_str(" |"),
                }
            }
            t.push('\n');
        }
        t
    }
}

/// Runs the grid on `bench.jobs` threads (results independent of their number).
pub fn grid(
    bench: &Bench,
    opts: &GridOptions,
    done: &(dyn Fn(usize) + Sync),
) -> Result<GridReport, DaqError> {
    let cells: Vec<(usize, f64)> = opts
        .thetas
        .iter()
        .flat_map(|t| opts.scales.iter().map(move |s| (*t, *s)))
        .collect();
    let n = cells.len() * opts.runs_per_cell;
    opts.check(&bench.sim.plant)
        .map_err(|m| DaqError::new(ErrorKind::OutOfRange, m))?;
    let plant = |theta: usize, scale: f64| scaled(&bench.sim.plant, theta, scale);
    let results = par_map(n, bench.jobs, done, |i| {
        let (theta, scale) = cells[i / opts.runs_per_cell.max(1)];
        let (mut settings, run) = random_run(&bench.sim, run_seed(opts.seed, i), opts.duration_s);
        settings.plant = plant(theta, scale);
        bench.simulate(
            settings,
            &run,
            &pendubot_daq::sim::Script::default(),
            |_, _| {},
        )
    })
    .into_iter()
    .collect::<Result<Vec<_>, _>>()?;
    let mut out = Vec::new();
    let mut failures = Vec::new();
    for (j, (theta, scale)) in cells.iter().enumerate() {
        let part = &results[j * opts.runs_per_cell..(j + 1) * opts.runs_per_cell];
        let upright = part.iter().filter(|s| s.upright).count();
        out.push(Cell {
            parameter: format!("theta{theta}"),
            scale: *scale,
            runs: part.len(),
            upright,
            rate: upright as f64 / part.len().max(1) as f64,
        });
        for (k, s) in part.iter().enumerate().filter(|(_, s)| !s.upright) {
            let seed = run_seed(opts.seed, j * opts.runs_per_cell + k);
            failures.push(Failure {
                seed,
                command: format!(
                    "{} --set sim.plant.theta{theta}={:?} --start random --seed {seed} --duration {:?}",
                    bench.command_prefix,
                    plant(*theta, *scale).to_array()[theta - 1],
                    opts.duration_s
                ),
                final_state: s.final_state,
            });
        }
    }
    let upright = out.iter().map(|c| c.upright).sum();
    Ok(GridReport {
        runs: n,
        upright,
        rate: upright as f64 / n.max(1) as f64,
        cells: out,
        failures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(thetas: Vec<usize>, scales: Vec<f64>) -> GridOptions {
        GridOptions {
            thetas,
            scales,
            runs_per_cell: 1,
            duration_s: 1.0,
            seed: 0,
        }
    }

    #[test]
    fn a_scale_outside_the_plants_range_is_refused_naming_theta_and_factor() {
        // Regression (issue 23, row 8): `bench grid --scales 1e308` ran, never upright.
        let all: Vec<usize> = (1..=7).collect();
        options(all.clone(), SCALES.to_vec())
            .check(&Theta::PAPER)
            .unwrap();
        let e = options(all.clone(), vec![1.0, 1e308])
            .check(&Theta::PAPER)
            .unwrap_err();
        assert!(
            e.starts_with("--scales:") && e.contains("θ1 × 1e308") && e.contains("theta1"),
            "{e}"
        );
        // θ3 × 10 makes N singular (θ1 θ2 < θ3²), a factor that no θ bound alone catches.
        let e = options(vec![3], vec![10.0])
            .check(&Theta::PAPER)
            .unwrap_err();
        assert!(e.contains("singular"), "{e}");
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(
                options(all.clone(), vec![bad])
                    .check(&Theta::PAPER)
                    .is_err()
            );
        }
        assert!(
            options(vec![8], vec![1.0])
                .check(&Theta::PAPER)
                .unwrap_err()
                .starts_with("--thetas:")
        );
    }
}

//! `commission`'s last two steps: the validation in simulation against the printed thresholds,
//! and the report (`DIR/report.md` with its plots). See [`crate::commission_cmd`].

use crate::commission_cmd::{Dir, GLOBAL_MIN, GRID_MIN, State, Step, pendubot};
use anyhow::{Context, Result};
use serde_json::Value;
use std::fmt::Write as _;

fn read_json(path: &std::path::Path) -> Result<Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))
}

fn path(p: std::path::PathBuf) -> String {
    p.display().to_string()
}

/// Below this quick robustness score the validation line warns (it is not a threshold of the
/// acceptance: the are global and grid).
const ROBUSTNESS_WARN: f64 = 0.5;

/// The validation's figures, from the benches' JSON files.
struct Figures {
    global: f64,
    global_runs: u64,
    global_near: u64,
    grid: f64,
    grid_runs: u64,
    robustness: Option<f64>,
}

fn figures(dir: &Dir) -> Result<Figures> {
    let g = read_json(&dir.data("global.json"))?;
    let grid = read_json(&dir.data("grid.json"))?;
    let robustness = read_json(&dir.data("robustness.json"))
        .ok()
        .and_then(|r| r["overall"].as_f64());
    Ok(Figures {
        global: g["success_rate"].as_f64().unwrap_or(0.0),
        global_runs: g["runs"].as_u64().unwrap_or(0),
        global_near: g["ended_near_upright"].as_u64().unwrap_or(0),
        grid: grid["rate"].as_f64().unwrap_or(0.0),
        grid_runs: grid["runs"].as_u64().unwrap_or(0),
        robustness,
    })
}

/// Step 4: `bench global`, `bench grid` and (in full) the quick `bench robustness`; returns the
/// line and whether the thresholds held.
pub fn validate(dir: &Dir, state: &State) -> Result<(String, bool)> {
    let (runs, grid_runs) = if state.quick {
        (state.runs.min(20), state.grid_runs.min(2))
    } else {
        (state.runs, state.grid_runs)
    };
    let robustness = dir.data("robustness.json");
    if robustness.exists() {
        std::fs::remove_file(&robustness)?;
    }
    let (runs, grid_runs) = (runs.to_string(), grid_runs.to_string());
    pendubot(
        dir,
        state,
        &[
            "bench",
            "global",
            "--runs",
            &runs,
            "--duration",
            "10",
            "--json",
            &path(dir.data("global.json")),
            "--plot",
            &path(dir.figure("global.png")),
        ],
    )?;
    pendubot(
        dir,
        state,
        &[
            "bench",
            "grid",
            "--runs",
            &grid_runs,
            "--duration",
            "10",
            "--scales",
            "0.9,0.95,1.05,1.1",
            "--json",
            &path(dir.data("grid.json")),
            "--plot",
            &path(dir.figure("grid.png")),
        ],
    )?;
    if !state.quick {
        pendubot(
            dir,
            state,
            &[
                "bench",
                "robustness",
                "--values",
                "5",
                "--noise-runs",
                "3",
                "--perturbation-runs",
                "10",
                "--json",
                &path(robustness),
                "--plot",
                &path(dir.figure("robustness.png")),
            ],
        )?;
    }
    let f = figures(dir)?;
    let ok = f.global >= GLOBAL_MIN && f.grid >= GRID_MIN;
    let mut line = format!(
        "global {:.1} % of {} (needs {:.0} %; {} ended within 0.35 rad of upright), grid ±5/±10 % {:.1} % of {} (needs {:.0} %)",
        100.0 * f.global,
        f.global_runs,
        100.0 * GLOBAL_MIN,
        f.global_near,
        100.0 * f.grid,
        f.grid_runs,
        100.0 * GRID_MIN
    );
    if let Some(r) = f.robustness {
        let _ = write!(line, ", robustness (quick) {r:.3}");
        if r < ROBUSTNESS_WARN {
            let _ = write!(
                line,
                " (WARN: from rest most episodes do not end within 0.35 rad of upright; see commission/robustness.json)"
            );
        }
    }
    line.push_str(if ok { ": accepted" } else { ": NOT accepted" });
    if !ok {
        line.push_str(
            " — try a longer excitation (excite.duration_s), a wider throw.design_box, or look at the failed runs in commission/global.json and grid.json",
        );
    }
    Ok((line, ok))
}

/// Step 5: a swing-up run, the plots and `report.md`.
pub fn report(dir: &Dir, state: &State) -> Result<String> {
    let swing = dir.data("swingup.mcap");
    if swing.exists() {
        std::fs::remove_file(&swing)?;
    }
    pendubot(
        dir,
        state,
        &["sim", "--duration", "5", "--log", &path(swing.clone())],
    )?;
    for (log, png) in [
        (swing, "swingup.png"),
        (dir.data("excite.mcap"), "excite.png"),
    ] {
        crate::run_args(&["plot", &path(log), "-o", &path(dir.figure(png))])?;
    }
    let id = read_json(&dir.data("identify.json"))?;
    let rig = crate::commission_cmd::load_rig(dir, state)?;
    crate::commission_plots::fit_figure(dir, &id, rig.ts())?;
    crate::commission_plots::basin_figure(dir, &rig)?;
    let mut md = String::new();
    let _ = writeln!(md, "# Commissioning report: {}\n", dir.root.display());
    let _ = writeln!(
        md,
        "Written by `pendubot commission` from `{}`{}.{}\n",
        state.base.display(),
        if state.set.is_empty() {
            String::new()
        } else {
            format!(" with `--set {}`", state.set.join(" --set "))
        },
        if state.quick {
            " **Quick run: the throws' search and the validation were shrunk; not an acceptance.**"
        } else {
            ""
        }
    );
    let _ = writeln!(md, "| step | result | s |\n| --- | --- | --: |");
    for step in [Step::Wiring, Step::Identify, Step::Design, Step::Validate] {
        let _ = writeln!(
            md,
            "| {} | {} | {:.0} |",
            step.name(),
            state.results.get(&step).map_or("–", String::as_str),
            state.seconds.get(&step).copied().unwrap_or(f64::NAN)
        );
    }
    let _ = writeln!(
        md,
        "\n## Identified\n\n| | value | 95 % interval |\n| --- | --: | --: |"
    );
    for i in 1..=7 {
        let k = format!("theta{i}");
        let _ = writeln!(
            md,
            "| θ{i} | {:.6} | ±{:.6} |",
            id["theta"][&k].as_f64().unwrap_or(f64::NAN),
            id["theta_ci95"][&k].as_f64().unwrap_or(f64::NAN)
        );
    }
    for j in 0..2 {
        let _ = writeln!(
            md,
            "| Coulomb, joint {}, N·m | {:.4} | ±{:.4} |",
            j + 1,
            id["coulomb_nm"][j].as_f64().unwrap_or(f64::NAN),
            id["coulomb_ci95_nm"][j].as_f64().unwrap_or(f64::NAN)
        );
    }
    let _ = writeln!(
        md,
        "| loop delay, ms | {:.2} | ±{:.2} |",
        1e3 * id["delay_s"].as_f64().unwrap_or(f64::NAN),
        1e3 * id["delay_ci95_s"].as_f64().unwrap_or(f64::NAN)
    );
    let _ = writeln!(
        md,
        "\nThe excitation run (`commission/excite.mcap`), and how well the identified plant explains it (the input work per regression window, measured and predicted; the residual by candidate delay):\n\n![excitation](report/excite.png)\n\n![excitation fit](report/fit.png)\n"
    );
    let _ = writeln!(
        md,
        "## The basins of κ_u and κ_r\n\nThe angles around each node with both velocities zero (a slice of the four-dimensional basin): green where the saturated stabilizer brings the state to the node, with the jump sets' levels V = ĉ and V = c.\n\n![basins](report/basins.png)\n"
    );
    let _ = writeln!(
        md,
        "## Validation\n\nThresholds: `bench global` {:.0} % upright, the grid (each θ of the true plant ×0.9, 0.95, 1.05, 1.1) ≥ {:.0} %. Verdict: **{}**.\n",
        100.0 * GLOBAL_MIN,
        100.0 * GRID_MIN,
        match state.accepted {
            Some(true) if state.quick => "thresholds held (quick run, not an acceptance)",
            Some(true) => "accepted",
            _ => "not accepted",
        }
    );
    let _ = writeln!(
        md,
        "![global](report/global.png)\n\n![grid](report/grid.png)\n"
    );
    if dir.figure("robustness.png").exists() {
        let _ = writeln!(md, "![robustness](report/robustness.png)\n");
    }
    let _ = writeln!(
        md,
        "## A swing-up from rest (`commission/swingup.mcap`)\n\n![swing-up](report/swingup.png)"
    );
    let report = dir.root.join("report.md");
    std::fs::write(&report, md).with_context(|| format!("writing {}", report.display()))?;
    Ok(format!("wrote {}", report.display()))
}

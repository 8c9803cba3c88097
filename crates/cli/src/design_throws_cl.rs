//! `pendubot design throws` with `throw.tracking = "tvlqr"` (the default): closed-loop throws
//! designed for an uncertain plant ([`pendubot_design::robust`]), written as throw families of
//! `x*`, `u*`, `K` schedules, with the time-outs τ chosen from the trials.

use crate::design_files::{schedule_path, u_array, write_time_outs};
use anyhow::{Context, Result};
use pendubot_config::Config;
use pendubot_control::Schedule;
use pendubot_design::configured::{nominal_seeds, robust_setup, uncertainty};
use pendubot_design::robust::{Family, PlantSet, RobustOptions, design_family};
use pendubot_design::throws::ThrowKind;
use std::fmt::Write as _;

/// The starts of the design are drawn from S enlarged by this factor (c × m, ρ × √m), so the
/// throw also lands from starts the observer misjudges as inside S.
const START_MARGIN: f64 = 3.0;

/// Designs, reports and (with `write`) records each throw of `kinds`.
pub fn run(
    c: &Config,
    kinds: &[ThrowKind],
    write: bool,
    refine_steps: usize,
    seed: u64,
) -> Result<()> {
    let plants = PlantSet::new(&c.plant, &c.sim, &uncertainty(c, seed ^ 0x9e37));
    errln!(
        "designing closed-loop (TVLQR) throws for {} perturbed plants: nominal, each θi × (1 ± {}), {} random plants in the box with Coulomb friction up to {:?} N·m; board: torque limit {} N·m, {} counts/rev, delay {} periods",
        plants.boards.len(),
        c.throw.design_box,
        c.throw.design_random_plants,
        c.throw.design_coulomb_nm,
        c.torque_limit_nm(),
        c.sim.encoder_counts_per_rev,
        c.sim.delay_steps
    );
    let mut sets_updates = Vec::new();
    for &kind in kinds {
        let setup = robust_setup(c, kind, START_MARGIN)?;
        let opts = RobustOptions {
            refine_steps,
            seed,
            family_max: c.throw.design_family_max as usize,
            ..RobustOptions::default()
        };
        let seeds = nominal_seeds(c, kind, opts.seeds);
        let pb = crate::common::progress_bar(1, kind.name());
        let family = design_family(&setup, &plants, &seeds, &opts, |done, total| {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        })
        .with_context(|| format!("no candidate throw for α_{} could be built", kind.name()))?;
        pb.finish_and_clear();
        crate::common::Lines::Stdout.text(&report(kind, &family, &plants))?;
        let slowest = family
            .members
            .iter()
            .map(|m| m.score.slowest_catch_s)
            .fold(0.0, f64::max);
        let wanted = ((slowest + 0.25) / 0.05).ceil() * 0.05;
        let tau = wanted.min(setup.horizon_s);
        if tau < wanted {
            outln!(
                "  time-out τ_{} = {tau:.2} s: the throw's horizon (the slowest catch {slowest:.3} s + 0.25 s would be {wanted:.2} s)",
                kind.name()
            );
        } else {
            outln!(
                "  time-out τ_{} = {tau:.2} s (the slowest catch {slowest:.3} s + 0.25 s, rounded up to 0.05 s)",
                kind.name()
            );
        }
        outln!("{}", verdict(kind, &plants.names, &family.rates()).1);
        if write {
            let path = schedule_path(c, kind);
            let text = schedule_file(c, kind, &family, tau);
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)?;
            }
            pendubot_config::write_atomically(path, text.as_bytes())?;
            errln!("wrote {}", path.display());
            sets_updates.push((format!("tau_{}", kind.name()), tau));
        }
    }
    if write {
        write_time_outs(c, &sets_updates)?;
    }
    Ok(())
}

/// The landing rates of a family: per member, then per plant (corners by name, the random
/// plants summarized).
pub fn report(kind: ThrowKind, family: &Family, plants: &PlantSet) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "α_{}: {} member(s), {} candidates evaluated",
        kind.name(),
        family.members.len(),
        family.evaluated
    );
    for (i, m) in family.members.iter().enumerate() {
        let c = &m.candidate;
        let p = c.policy;
        let on = design_model_name(&c.model, &family.members[0].candidate.model);
        let _ = writeln!(
            out,
            "  member {i} (on {on}): J^P = {:.1}, J^D = {:.1}, T = {:.3} s, harmonics [{:.3}, {:.3}, {:.3}], α = {:.3e}, β = {:.3}, headroom {:.2}; alone: worst inner plant {:.0} %, mean {:.1} %",
            p.jp,
            p.jd,
            p.reference.duration_s,
            p.reference.harmonics[0],
            p.reference.harmonics[1],
            p.reference.harmonics[2],
            c.q_scale,
            c.terminal_scale,
            c.headroom,
            100.0 * m.score.worst_inner(&plants.inner),
            100.0 * m.score.mean()
        );
    }
    let rates = family.rates();
    let mut corners = String::new();
    let mut random = Vec::new();
    for (name, r) in plants.names.iter().zip(&rates) {
        if name.starts_with("random") {
            random.push(*r);
        } else {
            let _ = write!(corners, " {name} {:.0} %,", 100.0 * r);
        }
    }
    let _ = writeln!(
        out,
        "  landing rate with the family:{}",
        corners.trim_end_matches(',')
    );
    if !random.is_empty() {
        let mean = random.iter().sum::<f64>() / random.len() as f64;
        let full = random.iter().filter(|r| **r >= 1.0).count();
        let _ = writeln!(
            out,
            "  random plants: mean {:.1} %, {full}/{} landed from every start",
            100.0 * mean,
            random.len()
        );
    }
    out
}

/// The landing rate each plant of the design set must reach for a throw to be reported OK.
const OK_RATE: f64 = 0.95;

/// The verdict on a family from each plant's landing rate (`names` and `rates` in the plant
/// set's order): OK when every plant lands at least [`OK_RATE`] of its starts, else WARN with
/// the plants below it (worst first) and what to try. Returns (ok, the line).
pub fn verdict(kind: ThrowKind, names: &[String], rates: &[f64]) -> (bool, String) {
    let mut weak: Vec<(&String, f64)> = names
        .iter()
        .zip(rates)
        .filter(|(_, r)| **r < OK_RATE)
        .map(|(n, r)| (n, *r))
        .collect();
    weak.sort_by(|a, b| a.1.total_cmp(&b.1));
    if weak.is_empty() {
        let worst = names
            .iter()
            .zip(rates)
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(String::new(), |(n, r)| {
                format!(" (the worst, {n}: {:.0} %)", 100.0 * r)
            });
        return (
            true,
            format!(
                "  OK: α_{} lands at least {:.0} % of the starts on every one of the {} plants{worst}",
                kind.name(),
                100.0 * OK_RATE,
                names.len()
            ),
        );
    }
    let list: Vec<String> = weak
        .iter()
        .take(5)
        .map(|(n, r)| format!("{n} {:.0} %", 100.0 * r))
        .collect();
    let more = if weak.len() > 5 { ", …" } else { "" };
    (
        false,
        format!(
            "  WARN: α_{} lands less than {:.0} % of the starts on {} of the {} plants ({}{more}); \
             try more search (`--refine-steps 200`), more members (`throw.design_family_max`), \
             or a smaller box (`throw.design_box`, with the rig identified closer to it)",
            kind.name(),
            100.0 * OK_RATE,
            weak.len(),
            names.len(),
            list.join(", ")
        ),
    )
}

/// "the model", or the θ scale factors of a perturbed design model relative to `nominal`.
fn design_model_name(model: &pendubot_model::Theta, nominal: &pendubot_model::Theta) -> String {
    let (m, n) = (model.to_array(), nominal.to_array());
    if m == n {
        return "the model".into();
    }
    let f: Vec<String> = m
        .iter()
        .zip(&n)
        .enumerate()
        .filter(|(_, (a, b))| (*a / *b - 1.0).abs() > 1e-9)
        .map(|(i, (a, b))| format!("θ{}×{:.3}", i + 1, a / b))
        .collect();
    format!("a plant with {}", f.join(" "))
}

/// A list of rows of 4, one a line.
fn rows(name: &str, v: &[[f64; 4]]) -> String {
    let mut t = format!("{name} = [\n");
    for r in v {
        let _ = writeln!(
            t,
            "  [{:.9e}, {:.9e}, {:.9e}, {:.9e}],",
            r[0], r[1], r[2], r[3]
        );
    }
    t.push(']');
    t
}

/// The schedule file of a throw family, each member cut at τ.
fn schedule_file(c: &Config, kind: ThrowKind, family: &Family, tau: f64) -> String {
    let n = (tau / c.ts()).round() as usize;
    let mut text = format!(
        "# α_{name}: the closed-loop throw family of the {name} throw, written by `pendubot design throws --write`.\n\
         # Each [[member]] is a nominal trajectory on the controller's model [plant] (PFL + PD until the catch\n\
         # set, then the target's stabilizer), one sample per T_s: u* (N·m), x* = [φ1, φ̇1, φ2, φ̇2] at the start of\n\
         # the period, and the TVLQR gain K of u = u* − K (x̂ − x*). The supervisor tries the members in order,\n\
         # moving on after a time-out. Designed for {plants} perturbed plants (θi × (1 ± {b}), Coulomb up to {cm:?} N·m).\n\
         period_s = {ts:?}\n\n\
         [design]\n\
         tracking = \"tvlqr\"\n\
         box = {b:?}\n\
         random_plants = {rp}\n\
         torque_limit_nm = {lim:?}\n\
         model_theta = {theta:?}\n\n",
        name = kind.name(),
        ts = c.ts(),
        plants = family.covered.len(),
        b = c.throw.design_box,
        cm = c.throw.design_coulomb_nm,
        rp = c.throw.design_random_plants,
        lim = c.torque_limit_nm(),
        theta = c.plant.to_array(),
    );
    for m in &family.members {
        let s: &Schedule = &m.schedule;
        let n = n.min(s.u.len());
        let x: Vec<[f64; 4]> = s.x[..n].iter().map(|v| [v[0], v[1], v[2], v[3]]).collect();
        let k: Vec<[f64; 4]> = s.k[..n].iter().map(|v| [v[0], v[1], v[2], v[3]]).collect();
        let cand = &m.candidate;
        let p = cand.policy;
        let _ = write!(
            text,
            "[[member]]\n\
             # alone: worst plant {worst:.3}, mean {mean:.3}\n\
             design = {{ model_theta = {mt:?}, jp = {jp:?}, jd = {jd:?}, reference_phi0 = {phi0:?}, reference_delta = {delta:?}, reference_duration_s = {tt:?}, reference_harmonics = {h:?}, q_scale = {qs:?}, terminal_scale = {ts:?}, headroom = {hr:?} }}\n\
             {u}\n{x}\n{k}\n\n",
            worst = m.score.worst(),
            mean = m.score.mean(),
            mt = cand.model.to_array(),
            jp = p.jp,
            jd = p.jd,
            phi0 = p.reference.phi0,
            delta = p.reference.delta,
            tt = p.reference.duration_s,
            h = p.reference.harmonics,
            qs = cand.q_scale,
            ts = cand.terminal_scale,
            hr = cand.headroom,
            u = u_array(&s.u[..n]),
            x = rows("x", &x),
            k = rows("k", &k),
        );
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn every_plant_at_95_percent_is_ok_and_one_below_is_a_warning_naming_it() {
        let n = names(&["nominal", "theta1x0.80", "random0"]);
        let (ok, line) = verdict(ThrowKind::RToU, &n, &[1.0, 0.96, 0.95]);
        assert!(ok && line.starts_with("  OK: α_r_to_u"), "{line}");
        assert!(line.contains("the worst, random0: 95 %"), "{line}");
        let (ok, line) = verdict(ThrowKind::RToU, &n, &[1.0, 0.4, 0.9]);
        assert!(!ok && line.starts_with("  WARN: α_r_to_u"), "{line}");
        assert!(
            line.contains("on 2 of the 3 plants (theta1x0.80 40 %, random0 90 %)"),
            "{line}"
        );
        assert!(line.contains("--refine-steps"), "{line}");
    }
}

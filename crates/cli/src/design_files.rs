//! What `pendubot design` writes into the configuration's files, shared by the open-loop
//! throws (`design_cmd`) and the closed-loop ones (`design_throws_cl`): the time-outs τ of the
//! sets file and the `u = [...]` arrays of the schedule files.

use anyhow::Result;
use pendubot_config::{Config, update_file};
use pendubot_design::throws::ThrowKind;
use std::path::Path;

/// The schedule file the configuration names for the throw `kind` (`files.schedule_*`).
pub fn schedule_path(c: &Config, kind: ThrowKind) -> &Path {
    match kind {
        ThrowKind::RToU => &c.files.schedule_r_to_u,
        ThrowKind::UrToR => &c.files.schedule_ur_to_r,
        ThrowKind::RuToR => &c.files.schedule_ru_to_r,
    }
}

/// Writes the chosen time-outs `tau_*` into the sets file (rounded to 1 µs).
pub fn write_time_outs(c: &Config, updates: &[(String, f64)]) -> Result<()> {
    if updates.is_empty() {
        return Ok(());
    }
    let items: Vec<(&str, toml_edit::Item)> = updates
        .iter()
        .map(|(k, v)| (k.as_str(), toml_edit::value((v * 1e6).round() / 1e6)))
        .collect();
    update_file(&c.files.sets, &items)?;
    errln!("wrote the time-outs to {}", c.files.sets.display());
    Ok(())
}

/// `u = [...]`, eight samples a line.
pub fn u_array(u: &[f64]) -> String {
    let mut text = String::from("u = [\n");
    for chunk in u.chunks(8) {
        text.push_str("  ");
        text.push_str(
            &chunk
                .iter()
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
                .join(", "),
        );
        text.push_str(",\n");
    }
    text.push(']');
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_throw_is_written_to_the_file_the_configuration_names() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
        let c = pendubot_config::load(&path, &[], pendubot_config::ScheduleRequirement::Ignored)
            .unwrap();
        for (kind, name) in [
            (ThrowKind::RToU, "r_to_u.toml"),
            (ThrowKind::UrToR, "ur_to_r.toml"),
            (ThrowKind::RuToR, "ru_to_r.toml"),
        ] {
            assert!(schedule_path(&c, kind).ends_with(name), "{kind:?}");
        }
    }

    #[test]
    fn u_array_puts_eight_exact_samples_a_line() {
        let u: Vec<f64> = (0..10).map(|i| f64::from(i) * 0.1).collect();
        let text = u_array(&u);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert_eq!(lines[0], "u = [");
        assert_eq!(lines[1].matches(',').count(), 8);
        assert_eq!(lines[3], "]");
        // The written text reads back as the same numbers.
        let back: toml::Table = text.parse().unwrap();
        let read: Vec<f64> = back["u"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_float().unwrap())
            .collect();
        assert_eq!(read, u);
    }
}

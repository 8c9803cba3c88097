//! The base configuration of `pendubot commission` (issue 22): a whole configuration (e.g.
//! `config/`), or one that knows only the board and its torque limit (`config/commission-base.toml`).
//!
//! A base without `[files]` is completed from the starting point built into the command, the
//! repository's `config/`: its `pendubot.toml` with the base's tables laid over it key by key,
//! its `gains.toml` and `sets.toml`. Those give the paper's θ as the starting model and the
//! paper's weights; the steps replace the model (identify) and every gain, set and throw
//! (design) before anything uses them. No schedules are written: the design's `throws` writes
//! them.

use anyhow::{Context, Result};
use pendubot_config::{ConfigError, line_of_key};
use std::path::Path;

/// The starting point's main file (the repository's `config/pendubot.toml`).
const MAIN: &str = include_str!("../../../config/pendubot.toml");
/// Its gains file.
const GAINS: &str = include_str!("../../../config/gains.toml");
/// Its sets file.
const SETS: &str = include_str!("../../../config/sets.toml");

/// Whether the base `doc` is completed from the starting point (it has no `[files]`).
pub fn is_partial(doc: &toml::Table) -> bool {
    !doc.contains_key("files")
}

/// Lays `over` onto `under`: tables are merged key by key, anything else replaced.
fn lay_over(under: &mut toml_edit::Table, over: &toml_edit::Table) {
    for (key, item) in over.iter() {
        match (under.get_mut(key), item) {
            (Some(toml_edit::Item::Table(u)), toml_edit::Item::Table(o)) => lay_over(u, o),
            _ => {
                under.insert(key, item.clone());
            }
        }
    }
}

/// Writes the starting point with the partial base `base_text` (read from `base`) laid over it
/// into `root`: `pendubot.toml`, `gains.toml`, `sets.toml`.
pub fn write_completed(base: &Path, base_text: &str, root: &Path) -> Result<()> {
    let over: toml_edit::DocumentMut = base_text
        .parse()
        .with_context(|| format!("reading {}", base.display()))?;
    let mut main: toml_edit::DocumentMut = MAIN
        .parse()
        .context("the built-in starting configuration")?;
    lay_over(main.as_table_mut(), over.as_table());
    let head = format!(
        "# Written by `pendubot commission` from {}, laid over the built-in starting point (the\n\
         # repository's config/); the steps replace [plant], the gains, the sets and the schedules.\n",
        base.display()
    );
    for (name, text) in [
        ("pendubot.toml", head + &main.to_string()),
        ("gains.toml", GAINS.to_string()),
        ("sets.toml", SETS.to_string()),
    ] {
        let path = root.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// An error of loading the completed file `completed`, placed in the base `base` (text
/// `base_text`) at the line where the base writes the key (or its deepest written table); a key
/// the base does not write at all is the starting point's, and said so. Other errors pass
/// unchanged.
pub fn in_base(e: anyhow::Error, base: &Path, base_text: &str, completed: &Path) -> anyhow::Error {
    let Some(ce) = e.downcast_ref::<ConfigError>() else {
        return e;
    };
    let completed = completed.display().to_string();
    let Some(rest) = ce.file.strip_prefix(&completed) else {
        return e;
    };
    let base_name = base.display().to_string();
    let mut placed = ce.clone();
    if rest.is_empty() {
        let path: Vec<String> = ce
            .key
            .as_deref()
            .map(|k| k.split('.').map(String::from).collect())
            .unwrap_or_default();
        let line = (!path.is_empty())
            .then(|| line_of_key(base_text, &path))
            .flatten();
        placed.line = line;
        placed.file = match line {
            Some(_) => base_name,
            None => format!("{base_name} (laid over the built-in starting point)"),
        };
    } else {
        // An override of the command line: `FILE (overridden by --set …)`.
        placed.file = format!("{base_name}{rest}");
    }
    anyhow::Error::new(placed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_base_is_laid_over_the_starting_point_key_by_key() {
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("base.toml");
        let text = "[board]\nkind = \"sim\"\n\n[sim]\ntorque_limit_nm = 6.0\n";
        assert!(is_partial(&toml::from_str(text).unwrap()));
        assert!(!is_partial(&toml::from_str(MAIN).unwrap()));
        write_completed(&base, text, dir.path()).unwrap();
        let main: toml::Table =
            toml::from_str(&std::fs::read_to_string(dir.path().join("pendubot.toml")).unwrap())
                .unwrap();
        // The base's key replaced, its table's other keys kept from the starting point.
        assert_eq!(main["sim"]["torque_limit_nm"].as_float(), Some(6.0));
        assert_eq!(main["sim"]["dac_bits"].as_integer(), Some(12));
        assert_eq!(main["files"]["gains"].as_str(), Some("gains.toml"));
        assert!(main["plant"]["theta1"].as_float().is_some());
        assert!(dir.path().join("gains.toml").is_file() && dir.path().join("sets.toml").is_file());
    }

    #[test]
    fn an_error_of_the_completed_file_is_placed_in_the_base() {
        let base = Path::new("/b/base.toml");
        let completed = Path::new("/rig/pendubot.toml");
        let text = "[board]\nkind = \"sim\"\n\n[sim]\ntorque_limit_nm = -3.0\n";
        let err = |file: &str, key: &str| {
            anyhow::Error::new(ConfigError {
                file: file.into(),
                key: Some(key.into()),
                line: Some(32),
                message: "bad".into(),
            })
        };
        let e = in_base(
            err("/rig/pendubot.toml", "sim.torque_limit_nm"),
            base,
            text,
            completed,
        );
        assert_eq!(
            e.to_string(),
            "/b/base.toml:5: key `sim.torque_limit_nm`: bad"
        );
        let e = in_base(
            err("/rig/pendubot.toml", "rt.period_us"),
            base,
            text,
            completed,
        );
        assert_eq!(
            e.to_string(),
            "/b/base.toml (laid over the built-in starting point): key `rt.period_us`: bad"
        );
        let e = in_base(
            err(
                "/rig/pendubot.toml (overridden by --set sim.seed=x)",
                "sim.seed",
            ),
            base,
            text,
            completed,
        );
        assert!(
            e.to_string()
                .starts_with("/b/base.toml (overridden by --set sim.seed=x)")
        );
        let other = in_base(anyhow::anyhow!("disk full"), base, text, completed);
        assert_eq!(other.to_string(), "disk full");
    }
}

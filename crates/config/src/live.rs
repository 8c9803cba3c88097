//! The keys a running daemon lets `pendubot ctl set` (and Foxglove's parameters) change
//! (issue 21): [`LIVE_KEYS`], each validated as its TOML key is (the same [`crate::ranges`]),
//! into a [`Param`] the loop applies at a period boundary. Every other key is refused with
//! the reason: unknown (the loader's own message), or read-only while running (it shapes the
//! loop, the board or the files, and needs a restart).
//!
//! Runs on the daemon's control thread, never on the loop's.

use crate::ranges::{LIVE_RATE, PLANNER_BACKOFF, PLANNER_MISSES, Range, THROW_RETRIES, shown};
use crate::{Config, Override, ScheduleRequirement};
use pendubot_control::operate::Param;

/// The keys that can be set while the daemon runs.
pub const LIVE_KEYS: [&str; 5] = [
    "planner.enabled",
    "planner.max_misses",
    "planner.backoff_s",
    "throw.family_retries",
    "live.state_rate_hz",
];

/// Why a `set` or `get` was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LiveError {
    /// Not a key of the configuration.
    #[error("unknown key {key}: {why}")]
    Unknown {
        /// The key as given.
        key: String,
        /// The loader's message.
        why: String,
    },
    /// A key of the configuration that cannot change while the daemon runs.
    #[error(
        "{key} is read-only while the daemon runs (it needs a restart); the live keys are {}",
        LIVE_KEYS.join(", ")
    )]
    ReadOnly {
        /// The key.
        key: String,
    },
    /// A live key with a value its TOML key would refuse.
    #[error("{key} {message}")]
    Invalid {
        /// The key.
        key: &'static str,
        /// What is wrong, quoting the value.
        message: String,
    },
    /// Not of the form `KEY=VALUE`.
    #[error("{0}")]
    Syntax(String),
}

/// `KEY=VALUE` checked against the live keys: the parameter to apply, or why not. A key that
/// is not live is looked up by loading `cfg`'s files with it as a `--set`: unknown if the
/// loader says so, read-only otherwise.
pub fn parse_set(cfg: &Config, arg: &str) -> Result<Param, LiveError> {
    let o = Override::parse(arg).map_err(|e| LiveError::Syntax(e.message))?;
    let key = o.key.join(".");
    let Some(live) = LIVE_KEYS.iter().find(|k| **k == key) else {
        return Err(not_live(cfg, &o));
    };
    let num = |r: &Range| -> Result<f64, LiveError> {
        let v = match &o.value {
            toml::Value::Integer(i) => *i as f64,
            toml::Value::Float(f) => *f,
            other => {
                return Err(LiveError::Invalid {
                    key: live,
                    message: format!("must be a number, got {other}"),
                });
            }
        };
        if r.contains(v) {
            Ok(v)
        } else {
            Err(LiveError::Invalid {
                key: live,
                message: r.message(shown(v)),
            })
        }
    };
    let int = |r: &Range| -> Result<f64, LiveError> {
        match o.value {
            toml::Value::Integer(_) => num(r),
            ref other => Err(LiveError::Invalid {
                key: live,
                message: format!("must be a whole number, got {other}"),
            }),
        }
    };
    Ok(match *live {
        "planner.enabled" => match o.value {
            toml::Value::Boolean(b) => Param::PlannerEnabled(b),
            ref other => {
                return Err(LiveError::Invalid {
                    key: live,
                    message: format!("must be true or false, got {other}"),
                });
            }
        },
        "planner.max_misses" => Param::PlannerMaxMisses(int(&PLANNER_MISSES)? as u32),
        "planner.backoff_s" => Param::PlannerBackoffS(num(&PLANNER_BACKOFF)?),
        "throw.family_retries" => Param::FamilyRetries(int(&THROW_RETRIES)? as u8),
        _ => Param::LiveStateRateHz(num(&LIVE_RATE)?),
    })
}

/// Why `o`, not a live key, is refused.
fn not_live(cfg: &Config, o: &Override) -> LiveError {
    let key = o.key.join(".");
    match crate::load(
        &cfg.files.main,
        std::slice::from_ref(o),
        ScheduleRequirement::Ignored,
    ) {
        Err(e) if e.message.contains("unknown field") || e.message.contains("unknown key") => {
            LiveError::Unknown {
                key,
                why: e.to_string(),
            }
        }
        _ => LiveError::ReadOnly { key },
    }
}

/// Whether `key` is a live key.
pub fn is_live(key: &str) -> bool {
    LIVE_KEYS.contains(&key)
}

/// The value of `key` in the configuration the daemon resolved at its start (the main file
/// with its overrides, `gains`, `sets`), as TOML text; an error if the key is not there.
pub fn resolved_value(cfg: &Config, key: &str) -> Result<String, LiveError> {
    let table: toml::Table = toml::from_str(&cfg.resolved_toml).unwrap_or_default();
    let mut v: Option<&toml::Value> = None;
    for (i, part) in key.split('.').enumerate() {
        v = if i == 0 {
            table.get(part)
        } else {
            v.and_then(|t| t.get(part))
        };
    }
    match v {
        Some(toml::Value::Table(_)) => Err(LiveError::Syntax(format!(
            "{key} is a table; name one of its keys"
        ))),
        Some(v) => Ok(v.to_string()),
        // Not written in the files: its default applies.
        None if key_is_known(cfg, key) => Ok("(not set: its default applies)".to_string()),
        None => Err(LiveError::Unknown {
            key: key.to_string(),
            why: "not in the configuration".to_string(),
        }),
    }
}

/// Whether `key` is a key the loader knows (a `--set` of it with a placeholder value is not
/// refused as unknown).
fn key_is_known(cfg: &Config, key: &str) -> bool {
    let Ok(o) = Override::parse(&format!("{key}=0")) else {
        return false;
    };
    !matches!(not_live(cfg, &o), LiveError::Unknown { .. })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> Config {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        crate::load(
            &dir.join("pendubot.toml"),
            &[],
            ScheduleRequirement::Optional,
        )
        .unwrap()
    }

    #[test]
    fn live_keys_are_validated_like_their_toml_keys() {
        let c = cfg();
        assert_eq!(
            parse_set(&c, "planner.enabled=false"),
            Ok(Param::PlannerEnabled(false))
        );
        assert_eq!(
            parse_set(&c, "throw.family_retries=3"),
            Ok(Param::FamilyRetries(3))
        );
        assert_eq!(
            parse_set(&c, "planner.backoff_s=2"),
            Ok(Param::PlannerBackoffS(2.0))
        );
        let e = parse_set(&c, "planner.max_misses=0")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            format!("planner.max_misses {}", PLANNER_MISSES.message(0))
        );
        let e = parse_set(&c, "throw.family_retries=1.5")
            .unwrap_err()
            .to_string();
        assert!(e.contains("whole number"), "{e}");
        let e = parse_set(&c, "planner.enabled=3").unwrap_err().to_string();
        assert!(e.contains("true or false"), "{e}");
        let e = parse_set(&c, "live.state_rate_hz=0")
            .unwrap_err()
            .to_string();
        assert!(e.contains("(0, 2000] Hz"), "{e}");
    }

    #[test]
    fn other_keys_are_unknown_or_read_only() {
        let c = cfg();
        let e = parse_set(&c, "rt.period_us=1000").unwrap_err();
        assert!(matches!(e, LiveError::ReadOnly { .. }), "{e}");
        assert!(e.to_string().contains("needs a restart"), "{e}");
        let e = parse_set(&c, "planner.no_such=1").unwrap_err();
        assert!(matches!(e, LiveError::Unknown { .. }), "{e}");
        assert!(e.to_string().contains("no_such"), "{e}");
        assert!(matches!(
            parse_set(&c, "planner.enabled"),
            Err(LiveError::Syntax(_))
        ));
    }

    #[test]
    fn resolved_values_read_back() {
        let c = cfg();
        assert_eq!(resolved_value(&c, "rt.period_us").unwrap(), "500");
        assert!(resolved_value(&c, "rt").is_err());
        assert!(matches!(
            resolved_value(&c, "rt.no_such"),
            Err(LiveError::Unknown { .. })
        ));
    }
}

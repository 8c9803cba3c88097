//! `T:JOINT:TORQUE:DURATION` → [`Pulse`]: the one parser of `--disturb`, for `pendubot sim` and
//! `pendubotd` alike.

use crate::sim::Pulse;
use std::fmt;
use std::str::FromStr;

/// A `--disturb` argument that is not `T:JOINT:TORQUE:DURATION`; the message quotes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PulseParseError(String);

impl fmt::Display for PulseParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PulseParseError {}

impl FromStr for Pulse {
    type Err = PulseParseError;

    /// Parses `T:JOINT:TORQUE:DURATION` (s, 1 or 2, N·m, s), e.g. `12:1:2.0:0.05`: T ≥ 0,
    /// DURATION > 0, all finite. TORQUE is not bounded: a pulse may knock the simulated arm
    /// into a runaway on purpose (`docs/cli.md`), which the simulation reports as a fault.
    fn from_str(s: &str) -> Result<Pulse, PulseParseError> {
        let err = |m: String| PulseParseError(format!("--disturb `{s}`: {m}"));
        let parts: Vec<&str> = s.split(':').collect();
        if parts.len() != 4 {
            return Err(err(
                "expected T:JOINT:TORQUE:DURATION, e.g. 12:1:2.0:0.05".into()
            ));
        }
        let num = |i: usize, what: &str| -> Result<f64, PulseParseError> {
            let v: f64 = parts[i]
                .trim()
                .parse()
                .map_err(|_| err(format!("{what} `{}` is not a number", parts[i])))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(err(format!("{what} must be finite")))
            }
        };
        let joint = match parts[1].trim() {
            "1" => 1,
            "2" => 2,
            j => return Err(err(format!("joint `{j}` must be 1 or 2"))),
        };
        let (t, torque, duration) = (num(0, "time")?, num(2, "torque")?, num(3, "duration")?);
        if t < 0.0 || duration <= 0.0 {
            return Err(err("time must be >= 0 and duration > 0".into()));
        }
        Ok(Pulse {
            t_start_s: t,
            joint,
            torque_nm: torque,
            duration_s: duration,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulses_parse_and_bad_ones_say_why() {
        let p: Pulse = "12:1:2.5:0.05".parse().unwrap();
        assert_eq!(
            (p.t_start_s, p.joint, p.torque_nm, p.duration_s),
            (12.0, 1, 2.5, 0.05)
        );
        assert_eq!(
            " 1 : 2 : -3 : 0.1".parse::<Pulse>().unwrap().torque_nm,
            -3.0
        );
        for (bad, why) in [
            ("1:3:1:1", "joint `3` must be 1 or 2"),
            ("1:1:1", "expected T:JOINT:TORQUE:DURATION"),
            ("x:1:1:1", "time `x` is not a number"),
            ("1:1:1:0", "duration > 0"),
            ("-1:1:1:1", "time must be >= 0"),
            ("1:1:nan:1", "torque must be finite"),
        ] {
            let e = bad.parse::<Pulse>().unwrap_err().to_string();
            assert!(
                e.contains(&format!("`{bad}`")) && e.contains(why),
                "{bad}: {e}"
            );
        }
        assert_eq!("0.5:1:1e6:0.2".parse::<Pulse>().unwrap().torque_nm, 1e6);
    }
}

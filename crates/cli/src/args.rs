//! The ranges of the command line's numbers, as clap value parsers: a value out of range is
//! clap's own usage error (exit 2, the flag and the value named) before any command starts.
//! One definition per range, shared by every command that takes the flag (`sim` and the
//! benches share [`duration_s`]).

use pendubot_model::Equilibrium;

/// The longest `--duration`, s (a day of simulated time, 1.7e8 periods at 2 kHz).
pub const MAX_DURATION_S: f64 = 86_400.0;

/// The most runs (or episodes) of one bench: run i is seeded `seed·10⁶ + i`, so more would
/// repeat the seeds of the bench seeded `seed + 1`.
pub const MAX_RUNS: usize = 1_000_000;

/// The most worker threads of a bench (`--jobs`).
pub const MAX_JOBS: usize = 1024;

/// The most values per robustness criterion (`bench robustness --values`).
pub const MAX_VALUES: usize = 1000;

/// `--duration`: a number of seconds in (0, [`MAX_DURATION_S`]].
pub fn duration_s(s: &str) -> Result<f64, String> {
    let v = seconds(s)?;
    if v > 0.0 && v <= MAX_DURATION_S {
        Ok(v)
    } else {
        Err(format!(
            "must be a number of seconds in (0, {MAX_DURATION_S}], got {s}"
        ))
    }
}

/// The longest horizon `bench limit --t-max` tries, s.
pub const MAX_LIMIT_HORIZON_S: f64 = 10.0;

/// `bench limit --t-max`: seconds in [0.05, [`MAX_LIMIT_HORIZON_S`]] (the scan's first step is
/// 0.05 s).
pub fn limit_horizon_s(s: &str) -> Result<f64, String> {
    let v = seconds(s)?;
    if (0.05..=MAX_LIMIT_HORIZON_S).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "must be a number of seconds in [0.05, {MAX_LIMIT_HORIZON_S}], got {s}"
        ))
    }
}

/// A number of seconds, any value.
fn seconds(s: &str) -> Result<f64, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number of seconds"))
}

/// A whole number in `lo..=hi`.
fn count_in(s: &str, lo: usize, hi: usize) -> Result<usize, String> {
    let v: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number"))?;
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be from {lo} to {hi}, got {v}"))
    }
}

/// A number of runs, episodes or runs per case: 1 ..= [`MAX_RUNS`].
pub fn runs(s: &str) -> Result<usize, String> {
    count_in(s, 1, MAX_RUNS)
}

/// `--jobs`: 1 ..= [`MAX_JOBS`] threads.
pub fn jobs(s: &str) -> Result<usize, String> {
    count_in(s, 1, MAX_JOBS)
}

/// `bench robustness --values`: 2 ..= [`MAX_VALUES`] (a criterion spans a range: both ends).
pub fn values(s: &str) -> Result<usize, String> {
    count_in(s, 2, MAX_VALUES)
}

/// `bench grid --thetas`: a θ index 1 ..= 7.
pub fn theta_index(s: &str) -> Result<usize, String> {
    count_in(s, 1, 7)
}

/// `bench grid --scales`: a positive finite factor.
pub fn scale(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{s} is not a positive factor"))
    }
}

/// An equilibrium by name: upright, rest, ur or ru (`model linearize --at`).
pub fn equilibrium(s: &str) -> Result<Equilibrium, String> {
    Equilibrium::from_name(s)
        .ok_or_else(|| format!("unknown equilibrium `{s}` (expected upright, rest, ur or ru)"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_duration_is_positive_finite_and_at_most_a_day() {
        assert_eq!(duration_s("30"), Ok(30.0));
        assert_eq!(duration_s("86400"), Ok(MAX_DURATION_S));
        for bad in ["0", "-1", "86400.5", "1e308", "inf", "nan", "NaN", "", "x"] {
            let e = duration_s(bad).unwrap_err();
            assert!(e.contains(bad), "{bad}: {e}");
        }
    }

    #[test]
    fn counts_keep_to_their_ranges() {
        assert_eq!(runs("1"), Ok(1));
        assert_eq!(runs(&MAX_RUNS.to_string()), Ok(MAX_RUNS));
        for bad in [
            "0",
            "-3",
            "1.5",
            "1000001",
            "99999999999999999999999",
            "",
            "1e3",
        ] {
            assert!(runs(bad).is_err(), "{bad}");
        }
        assert!(jobs("0").is_err() && jobs("1025").is_err() && jobs("2") == Ok(2));
        assert!(values("1").is_err() && values("2") == Ok(2));
        assert!(theta_index("0").is_err() && theta_index("8").is_err());
        assert_eq!(theta_index("7"), Ok(7));
    }

    #[test]
    fn a_scale_is_a_positive_finite_factor() {
        assert_eq!(scale("1.05"), Ok(1.05));
        for bad in ["0", "-1", "inf", "nan", "x", ""] {
            assert!(scale(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn an_equilibrium_is_named() {
        assert_eq!(equilibrium("ur"), Ok(Equilibrium::from_name("ur").unwrap()));
        assert!(equilibrium("bogus").unwrap_err().contains("bogus"));
    }
}

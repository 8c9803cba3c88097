//! The success-rate checks of the Monte Carlo tests, sized by what they must show (issue 20,
//! item 6).
//!
//! A test that must show "at least 98 % of the runs end upright" used to run a fixed 1000 runs
//! and count. [`check_rate`] runs them in batches instead and stops as soon as the answer is
//! known:
//!
//! - **early pass**: the exact (Clopper–Pearson) one-sided lower confidence bound of the rate
//!   is at least the target, at confidence `1 − α / looks` (Bonferroni over every look the
//!   check may take, so the chance that a plant whose true rate is below the target passes is
//!   at most `α` overall);
//! - **early fail**: more runs have failed than the full count allows, so the fixed rule can no
//!   longer be met;
//! - otherwise the next batch, up to the full count, where the fixed rule of before decides
//!   (`ok ≥ ⌈target · max_runs⌉`).
//!
//! The early pass is the stronger statement of the two: a fixed 980 of 1000 lets a plant whose
//! true rate is 97.9 % pass about half the time, the bound at most 5 % of the time. Runs are
//! the same seeded runs as before, in the same order, so the runs a check takes are a prefix of
//! the old fixed set.

/// What a rate check asks.
#[derive(Debug, Clone, Copy)]
pub struct RateCheck {
    /// The rate the test must show, e.g. 0.98.
    pub target: f64,
    /// The full count, where the fixed rule decides.
    pub max_runs: usize,
    /// The first look, after this many runs.
    pub first: usize,
    /// Runs between looks.
    pub step: usize,
    /// The overall error rate of the early pass.
    pub alpha: f64,
}

impl RateCheck {
    /// "At least `target` of the runs", with the full count 1000, looks every 100 runs from
    /// 300 on, α = 0.05.
    pub fn at_least(target: f64) -> RateCheck {
        RateCheck {
            target,
            max_runs: 1000,
            first: 300,
            step: 100,
            alpha: 0.05,
        }
    }

    /// The looks the check may take.
    fn looks(&self) -> usize {
        1 + self
            .max_runs
            .saturating_sub(self.first)
            .div_ceil(self.step.max(1))
    }

    /// The runs the fixed rule needs of `max_runs`.
    fn needed(&self) -> usize {
        (self.target * self.max_runs as f64 - 1e-9).ceil() as usize
    }
}

/// How a check ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateOutcome {
    /// Runs taken.
    pub runs: usize,
    /// Runs that succeeded.
    pub ok: usize,
    /// The lower confidence bound at the last look.
    pub lower: f64,
    /// Whether the check passed.
    pub passed: bool,
}

impl std::fmt::Display for RateOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}/{} ({:.1} %, lower bound {:.2} %): {}",
            self.ok,
            self.runs,
            100.0 * self.ok as f64 / self.runs.max(1) as f64,
            100.0 * self.lower,
            if self.passed { "pass" } else { "FAIL" }
        )
    }
}

/// Runs `run(start..end)` (each run's success, in order) batch by batch until `check` is
/// decided; see the module's doc.
pub fn check_rate(
    check: &RateCheck,
    mut run: impl FnMut(std::ops::Range<usize>) -> Vec<bool>,
) -> RateOutcome {
    let alpha = check.alpha / check.looks() as f64;
    let allowed_failures = check.max_runs - check.needed();
    let (mut runs, mut ok) = (0usize, 0usize);
    loop {
        let end = if runs == 0 {
            check.first
        } else {
            runs + check.step
        }
        .min(check.max_runs);
        let got = run(runs..end);
        assert_eq!(got.len(), end - runs, "one result per run");
        ok += got.iter().filter(|&&s| s).count();
        runs = end;
        let lower = clopper_pearson_lower(ok, runs, alpha);
        let failed = runs - ok;
        if lower >= check.target || failed > allowed_failures || runs >= check.max_runs {
            let passed = lower >= check.target || ok >= check.needed();
            return RateOutcome {
                runs,
                ok,
                lower,
                passed,
            };
        }
    }
}

/// The exact one-sided lower confidence bound of a binomial rate: the `p` at which
/// `P(X ≥ ok | n, p) = α` (0 when `ok = 0`).
pub fn clopper_pearson_lower(ok: usize, n: usize, alpha: f64) -> f64 {
    if ok == 0 || n == 0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if upper_tail(ok, n, mid) < alpha {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// `P(X ≥ k)` for `X ~ Binomial(n, p)`, summed in log space.
fn upper_tail(k: usize, n: usize, p: f64) -> f64 {
    if p <= 0.0 {
        return if k == 0 { 1.0 } else { 0.0 };
    }
    if p >= 1.0 {
        return 1.0;
    }
    let ln_fact = |m: usize| (1..=m).map(|i| (i as f64).ln()).sum::<f64>();
    let ln_n = ln_fact(n);
    (k..=n)
        .map(|j| {
            let ln_c = ln_n - ln_fact(j) - ln_fact(n - j);
            (ln_c + j as f64 * p.ln() + (n - j) as f64 * (1.0 - p).ln()).exp()
        })
        .sum::<f64>()
        .min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_successes_give_the_closed_form_bound() {
        // P(X = n) = pⁿ = α ⇒ p = α^(1/n).
        for n in [1, 10, 300, 1000] {
            let b = clopper_pearson_lower(n, n, 0.01);
            assert!(
                (b - 0.01f64.powf(1.0 / n as f64)).abs() < 1e-9,
                "n {n}: {b}"
            );
        }
        assert_eq!(clopper_pearson_lower(0, 50, 0.05), 0.0);
    }

    #[test]
    fn the_bound_matches_a_tabulated_value_and_grows_with_successes() {
        // x = 9 of n = 10 at one-sided 95 %: 0.6058 (two-sided 90 % Clopper–Pearson table).
        assert!((clopper_pearson_lower(9, 10, 0.05) - 0.6058).abs() < 1e-4);
        let b: Vec<f64> = (290..=300)
            .map(|k| clopper_pearson_lower(k, 300, 0.005))
            .collect();
        assert!(b.windows(2).all(|w| w[0] < w[1]), "{b:?}");
    }

    fn outcome(rate_fail_every: usize, check: &RateCheck) -> (RateOutcome, usize) {
        let mut asked = 0;
        let o = check_rate(check, |r| {
            asked += r.len();
            r.map(|i| rate_fail_every == 0 || i % rate_fail_every != 0)
                .collect()
        });
        (o, asked)
    }

    #[test]
    fn a_clean_run_passes_at_the_first_look_and_a_poor_one_fails_early() {
        let check = RateCheck::at_least(0.98);
        let (o, asked) = outcome(0, &check);
        assert!(o.passed && o.runs == 300 && asked == 300, "{o}");
        // One failure in 10: hopeless after 300 runs (30 > the 20 the full count allows).
        let (o, _) = outcome(10, &check);
        assert!(!o.passed && o.runs == 300, "{o}");
    }

    #[test]
    fn a_rate_near_the_target_runs_the_full_count_and_the_fixed_rule_decides() {
        let check = RateCheck::at_least(0.98);
        // One in 60 fails: 98.3 %, never proven at the bound, 16 failures in 1000 ≤ 20.
        let (o, asked) = outcome(60, &check);
        assert!(o.passed && o.runs == 1000 && asked == 1000, "{o}");
        // One in 45: 23 failures by 1000, 20 by the look at 900: the full count decides, no.
        let (o, _) = outcome(45, &check);
        assert!(!o.passed && o.runs == 1000, "{o}");
        // One in 30: 24 failures by the look at 700, more than 1000 runs allow: no at 700.
        let (o, _) = outcome(30, &check);
        assert!(!o.passed && o.runs == 700, "{o}");
    }
}

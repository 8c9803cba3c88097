//! [`identify_stretches`]: the identification of a recording with gaps (issue 21: a daemon
//! log whose real-time loop skipped deadlines), on its gap-free stretches.

use nalgebra::{DMatrix, DVector};

use crate::{
    Identified, IdentifyError, IdentifyOptions, Recording, Regression, fit_theta, regression,
};

/// [`crate::identify`] on several gap-free stretches of one experiment (a log whose stream has
/// gaps: skipped deadlines, dropped samples): the windows of every stretch long enough for
/// them, in one regression. The error of the longest stretch when none is long enough.
pub fn identify_stretches(
    stretches: &[Recording],
    opts: &IdentifyOptions,
) -> Result<Identified, IdentifyError> {
    let mut rows: Vec<Regression> = Vec::new();
    let mut first_error = None;
    let mut by_length: Vec<&Recording> = stretches.iter().collect();
    by_length.sort_by_key(|r| std::cmp::Reverse(r.t.len()));
    for r in by_length {
        match regression(r, opts) {
            Ok(reg) => rows.push(reg),
            Err(e @ (IdentifyError::TooShort { .. } | IdentifyError::TooFewWindows { .. })) => {
                first_error.get_or_insert(e);
            }
            Err(e) => return Err(e),
        }
    }
    if rows.is_empty() {
        return Err(first_error.unwrap_or(IdentifyError::TooShort {
            samples: 0,
            needed: 1,
        }));
    }
    let n: usize = rows.iter().map(|r| r.a.nrows()).sum();
    let mut a = DMatrix::zeros(n, 7);
    let mut b = DVector::zeros(n);
    let mut at = 0;
    for r in &rows {
        a.rows_mut(at, r.a.nrows()).copy_from(&r.a);
        b.rows_mut(at, r.b.nrows()).copy_from(&r.b);
        at += r.a.nrows();
    }
    fit_theta(&a, &b, opts)
}

//! A centered Savitzky–Golay filter: the value and the first derivative of the least-squares
//! polynomial through `2m + 1` uniformly spaced samples, evaluated at the middle sample.
//!
//! Used by [`crate::identify`] to turn quantized encoder angles into smoothed angles and
//! velocities. Being centered it has zero phase (no lag to bias the energy terms), and it
//! passes polynomials up to its order exactly, so the only error on a smooth trajectory is of
//! the order of the neglected derivative times `(m T_s)^(order+1)`.
//!
//! Offline code: it allocates.

use nalgebra::DMatrix;

/// The convolution weights of a centered Savitzky–Golay filter.
#[derive(Debug, Clone, PartialEq)]
pub struct SavGol {
    half_width: usize,
    /// Weights for the smoothed value, `2m + 1` of them.
    value: Vec<f64>,
    /// Weights for the derivative with respect to the sample index, `2m + 1` of them.
    slope: Vec<f64>,
}

impl SavGol {
    /// The filter of half-width `m ≥ 1` and polynomial order `1 ≤ order ≤ 2m`, or `None`
    /// outside those ranges.
    pub fn new(half_width: usize, order: usize) -> Option<SavGol> {
        SavGol::build(half_width, order, false)
    }

    /// A filter for a signal whose second derivative may jump at the middle sample: the fit is
    /// two polynomials of `order ≥ 2` that share value and slope there (the basis `τ^0..τ^p`
    /// and `τ₊^2..τ₊^p`). This is the shape of an angle at a step of a zero-order-hold torque.
    pub fn kinked(half_width: usize, order: usize) -> Option<SavGol> {
        if order < 2 {
            return None;
        }
        SavGol::build(half_width, order, true)
    }

    fn build(half_width: usize, order: usize, kink: bool) -> Option<SavGol> {
        let m = half_width;
        let columns = if kink { 2 * order } else { order + 1 };
        if m == 0 || order == 0 || columns > 2 * m + 1 || m > 100_000 {
            return None;
        }
        // Vandermonde matrix on the abscissa scaled to [−1, 1] (better conditioned).
        let len = 2 * m + 1;
        let scale = 1.0 / m as f64;
        let j = DMatrix::from_fn(len, columns, |i, c| {
            let tau = (i as f64 - m as f64) * scale;
            if c <= order {
                tau.powi(c as i32)
            } else {
                // τ₊^(c − order + 1): 2..=order.
                tau.max(0.0).powi((c - order + 1) as i32)
            }
        });
        // The coefficients are c = J⁺ y; value = c0, slope = c1 / m per sample.
        let pinv = j.pseudo_inverse(1e-12).ok()?;
        let value = pinv.row(0).iter().copied().collect();
        let slope = pinv.row(1).iter().map(|w| w * scale).collect();
        Some(SavGol {
            half_width: m,
            value,
            slope,
        })
    }

    /// The half-width `m`: outputs exist for samples `m ..= n − 1 − m`.
    pub fn half_width(&self) -> usize {
        self.half_width
    }

    /// The smoothed value and the derivative (per unit of time, `dt` the sample step) at
    /// sample `k` of `y`, for `m ≤ k < y.len() − m`; `None` outside.
    pub fn at(&self, y: &[f64], k: usize, dt: f64) -> Option<(f64, f64)> {
        let m = self.half_width;
        if k < m || k + m >= y.len() {
            return None;
        }
        let window = &y[k - m..=k + m];
        let v = window.iter().zip(&self.value).map(|(y, w)| y * w).sum();
        let d: f64 = window.iter().zip(&self.slope).map(|(y, w)| y * w).sum();
        Some((v, d / dt))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_a_cubic_exactly() {
        let f = SavGol::new(10, 3).unwrap();
        let dt = 0.01;
        let p = |t: f64| 1.0 - 2.0 * t + 0.5 * t * t + 3.0 * t * t * t;
        let dp = |t: f64| -2.0 + t + 9.0 * t * t;
        let y: Vec<f64> = (0..60).map(|k| p(k as f64 * dt)).collect();
        for k in 10..50 {
            let (v, d) = f.at(&y, k, dt).unwrap();
            let t = k as f64 * dt;
            assert!((v - p(t)).abs() < 1e-12, "value at {k}");
            assert!((d - dp(t)).abs() < 1e-10, "slope at {k}: {d} vs {}", dp(t));
        }
        assert!(f.at(&y, 9, dt).is_none());
        assert!(f.at(&y, 50, dt).is_none());
    }

    #[test]
    fn a_linear_fit_cannot_follow_a_parabola_but_a_quadratic_can() {
        // Guards the order parameter: order 1 smooths a parabola's value with a bias.
        let y: Vec<f64> = (0..21).map(|k| (k as f64).powi(2)).collect();
        let (v1, _) = SavGol::new(5, 1).unwrap().at(&y, 10, 1.0).unwrap();
        let (v2, _) = SavGol::new(5, 2).unwrap().at(&y, 10, 1.0).unwrap();
        assert!((v1 - 100.0).abs() > 1.0);
        assert!((v2 - 100.0).abs() < 1e-9);
    }

    #[test]
    fn weights_sum_as_they_should() {
        let f = SavGol::new(7, 4).unwrap();
        assert!((f.value.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(f.slope.iter().sum::<f64>().abs() < 1e-12);
    }

    #[test]
    fn kinked_fit_is_exact_at_a_jump_of_the_second_derivative() {
        // Two cubics joined with equal value and slope at t = 0.3: a plain fit is biased
        // there, the kinked one is not.
        let y = |t: f64| {
            let d = t - 0.3;
            let base = 0.7 + 2.0 * d - 3.0 * d * d + d * d * d;
            if d > 0.0 {
                base + 40.0 * d * d - 9.0 * d * d * d
            } else {
                base
            }
        };
        let dt = 0.001;
        let s: Vec<f64> = (0..601).map(|k| y(k as f64 * dt)).collect();
        let (v, d) = SavGol::kinked(40, 3).unwrap().at(&s, 300, dt).unwrap();
        assert!((v - 0.7).abs() < 1e-11, "{v}");
        assert!((d - 2.0).abs() < 1e-8, "{d}");
        let (plain, _) = SavGol::new(40, 3).unwrap().at(&s, 300, dt).unwrap();
        assert!((plain - 0.7).abs() > 1e-6, "{plain}");
        assert!(SavGol::kinked(40, 1).is_none());
    }

    #[test]
    fn rejects_impossible_shapes() {
        assert!(SavGol::new(0, 1).is_none());
        assert!(SavGol::new(3, 0).is_none());
        assert!(SavGol::new(3, 7).is_none());
        assert!(SavGol::new(3, 6).is_some());
    }
}

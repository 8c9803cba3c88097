//! Open-loop schedules α_r→u, α_ur→r, α_ru→r (section III-C): an input recorded at `T_s` during
//! a designed throw, played back as `α(τ)` with τ the time since the throw began.
//!
//! The samples are loaded once at start; playback is an index, allocation-free.

/// A recorded input `α(τ)`, one sample per period `ts`.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// The recorded torque, N·m, sample `k` applied on `[k T_s, (k+1) T_s)`.
    pub u: Vec<f64>,
    /// The recording period, s (must equal the controller's `T_s`).
    pub ts: f64,
}

impl Schedule {
    /// `α(τ)`: the sample for the period that starts at τ, and 0 after the recording ends.
    #[inline]
    pub fn at(&self, tau: f64) -> f64 {
        let k = (tau / self.ts + 1e-6).floor();
        if k < 0.0 {
            return 0.0;
        }
        self.u.get(k as usize).copied().unwrap_or(0.0)
    }

    /// The duration of the recording, s.
    pub fn duration(&self) -> f64 {
        self.u.len() as f64 * self.ts
    }

    /// The largest |u| in the recording, N·m.
    pub fn peak(&self) -> f64 {
        self.u.iter().fold(0.0, |m, v| m.max(v.abs()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plays_back_by_period_and_ends_at_zero() {
        let s = Schedule {
            u: vec![1.0, 2.0, 3.0],
            ts: 0.0005,
        };
        assert_eq!(s.at(0.0), 1.0);
        assert_eq!(s.at(0.0005), 2.0);
        // τ accumulated by repeated addition lands just below the period boundary.
        let tau: f64 = (0..2).map(|_| 0.0005).sum();
        assert_eq!(s.at(tau), 3.0);
        assert_eq!(s.at(0.0015), 0.0);
        assert_eq!(s.at(-1.0), 0.0);
        assert!((s.duration() - 0.0015).abs() < 1e-15);
        assert_eq!(s.peak(), 3.0);
    }
}

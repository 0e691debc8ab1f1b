//! The outcome of a tracking run, computed from its error signal alone (never from what a
//! paper says about it): diverged, bounded or converged.
//!
//! The signal is e(t) = max_j |e_j(t)| at each control sample. With W the last
//! [`WINDOW_FRACTION`] of the samples ("final window") and P the same number of samples
//! just before it ("previous window"):
//!
//! - **diverged**: the run was stopped (state non-finite or |q| past the runner's bound), or
//!   some e(t) is non-finite, or max_W e > [`DIVERGED_BOUND_RAD`];
//! - **converged**: not diverged, max_W e < [`CONVERGED_TOL_RAD`] and max_W e ≤ max_P e
//!   (the error is small and not growing at the end) — or max_W e < [`NOISE_FLOOR_RAD`],
//!   where "growing" is rounding noise;
//! - **bounded**: every other run (finite, within the bound, but not settled below the
//!   tolerance, or still growing).

use std::fmt;

/// Fraction of the run's samples in the final window (and in the previous window).
pub const WINDOW_FRACTION: f64 = 0.1;
/// Tolerance on the final window's max |e| for "converged", rad.
pub const CONVERGED_TOL_RAD: f64 = 0.01;
/// Below this final-window max |e| a run counts as converged whatever its trend, rad.
pub const NOISE_FLOOR_RAD: f64 = 1e-4;
/// Bound on the final window's max |e| beyond which a run counts as diverged, rad (half a
/// turn: the arm is nowhere near its path).
pub const DIVERGED_BOUND_RAD: f64 = std::f64::consts::PI;

/// The class of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// Stopped, non-finite, or beyond [`DIVERGED_BOUND_RAD`] at the end.
    Diverged,
    /// Finite and within the bound, but not settled below the tolerance (or still growing).
    Bounded,
    /// Below [`CONVERGED_TOL_RAD`] at the end and not growing (or below the noise floor).
    Converged,
}

/// A run's class with the figures it was decided on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// What the run did.
    pub class: Class,
    /// max e over the final window, rad (∞ if non-finite or stopped).
    pub final_max_rad: f64,
    /// max e over the previous window, rad.
    pub previous_max_rad: f64,
    /// When the runner stopped the run, s.
    pub stopped_at_s: Option<f64>,
}

/// Classifies the error signal `e_rad` (max_j |e_j| per sample, in time order); `stopped_at_s`
/// is when the runner stopped a diverging run, if it did.
pub fn classify(e_rad: &[f64], stopped_at_s: Option<f64>) -> Outcome {
    let n = e_rad.len();
    let w = ((n as f64 * WINDOW_FRACTION).ceil() as usize).clamp(1, n.max(1));
    let max_of = |s: &[f64]| {
        s.iter().try_fold(0.0_f64, |m, &x| {
            if x.is_finite() {
                Some(m.max(x.abs()))
            } else {
                None
            }
        })
    };
    let final_w = &e_rad[n.saturating_sub(w)..];
    let prev_w = &e_rad[n.saturating_sub(2 * w)..n.saturating_sub(w)];
    let all_finite = max_of(e_rad).is_some();
    let final_max_rad = max_of(final_w).unwrap_or(f64::INFINITY);
    let previous_max_rad = max_of(prev_w).unwrap_or(f64::INFINITY);
    let class =
        if stopped_at_s.is_some() || n == 0 || !all_finite || final_max_rad > DIVERGED_BOUND_RAD {
            Class::Diverged
        } else if final_max_rad < NOISE_FLOOR_RAD
            || (final_max_rad < CONVERGED_TOL_RAD && final_max_rad <= previous_max_rad)
        {
            Class::Converged
        } else {
            Class::Bounded
        };
    Outcome {
        class,
        final_max_rad: if stopped_at_s.is_some() {
            f64::INFINITY
        } else {
            final_max_rad
        },
        previous_max_rad,
        stopped_at_s,
    }
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.class, self.stopped_at_s) {
            (Class::Diverged, Some(t)) => write!(f, "diverged (stopped at {t:.3} s)"),
            (Class::Diverged, None) if !self.final_max_rad.is_finite() => {
                write!(f, "diverged (non-finite error)")
            }
            (class, _) => {
                let word = match class {
                    Class::Diverged => "diverged",
                    Class::Bounded => "bounded",
                    Class::Converged => "converged",
                };
                write!(
                    f,
                    "{word} (end max|e| {:.4} rad, before {:.4})",
                    self.final_max_rad, self.previous_max_rad
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signal(n: usize, e: impl Fn(f64) -> f64) -> Vec<f64> {
        (0..n).map(|i| e(i as f64 / n as f64)).collect()
    }

    #[test]
    fn decaying_error_converges() {
        let o = classify(&signal(1000, |t| 0.5 * (-20.0 * t).exp()), None);
        assert_eq!(o.class, Class::Converged, "{o}");
        assert!(o.final_max_rad < CONVERGED_TOL_RAD);
        assert!(
            o.to_string().starts_with("converged (end max|e| 0.0"),
            "{o}"
        );
    }

    #[test]
    fn small_but_growing_error_is_bounded_not_converged() {
        let o = classify(&signal(1000, |t| 0.001 + 0.005 * t), None);
        assert!(o.final_max_rad < CONVERGED_TOL_RAD);
        assert_eq!(o.class, Class::Bounded, "{o}");
    }

    #[test]
    fn noise_at_the_floor_counts_as_converged() {
        let o = classify(&signal(1000, |t| 1e-7 * (1.0 + t)), None);
        assert_eq!(o.class, Class::Converged, "{o}");
    }

    #[test]
    fn steady_offset_above_tolerance_is_bounded() {
        let o = classify(&signal(1000, |t| 0.07 + 0.01 * (50.0 * t).sin()), None);
        assert_eq!(o.class, Class::Bounded, "{o}");
        assert!(o.to_string().starts_with("bounded"), "{o}");
    }

    #[test]
    fn growth_past_the_bound_diverges() {
        let o = classify(&signal(1000, |t| (5.0 * t).exp() - 1.0), None);
        assert_eq!(o.class, Class::Diverged, "{o}");
    }

    #[test]
    fn non_finite_or_stopped_diverges() {
        let mut e = signal(100, |_| 0.001);
        e[50] = f64::NAN;
        assert_eq!(classify(&e, None).class, Class::Diverged);
        let o = classify(&signal(3, |_| 0.0), Some(0.003));
        assert_eq!(o.class, Class::Diverged);
        assert_eq!(o.to_string(), "diverged (stopped at 0.003 s)");
        assert_eq!(classify(&[], None).class, Class::Diverged);
    }
}

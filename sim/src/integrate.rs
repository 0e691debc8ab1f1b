//! Deterministic ODE integrators over fixed-size state vectors (no allocation): classical
//! RK4, zero-order-hold stepping of an input over a control period with n RK4 substeps, and an
//! adaptive Dormand–Prince 5(4) with error control.

use nalgebra::SVector;

/// Errors of the adaptive integrator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntegrateError {
    /// The initial state, or a state or derivative on the way, is NaN or infinite.
    #[error("state or derivative became non-finite at t = {t_s} s")]
    NonFinite {
        /// Time at which it happened, s.
        t_s: f64,
    },
    /// The error control shrank the step below `1e-14 · (1 + |t|)`.
    #[error("step size underflow at t = {t_s} s (h = {h_s} s)")]
    StepUnderflow {
        /// Time at which it happened, s.
        t_s: f64,
        /// The step size then, s.
        h_s: f64,
    },
    /// More attempted steps than [`DopriOptions::max_steps`] (which it carries).
    #[error("exceeded {0} steps")]
    TooManySteps(usize),
    /// The times or tolerances are out of range (what is wrong, in words).
    #[error("invalid integrator arguments: {0}")]
    InvalidArgument(&'static str),
}

/// One classical RK4 step of `ẋ = f(t, x)` from `(t_s, x)` over `dt_s`.
#[inline]
pub fn rk4_step<const N: usize, F>(
    f: &mut F,
    t_s: f64,
    x: &SVector<f64, N>,
    dt_s: f64,
) -> SVector<f64, N>
where
    F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
{
    let h2 = 0.5 * dt_s;
    let k1 = f(t_s, x);
    let k2 = f(t_s + h2, &(x + k1 * h2));
    let k3 = f(t_s + h2, &(x + k2 * h2));
    let k4 = f(t_s + dt_s, &(x + k3 * dt_s));
    x + (k1 + (k2 + k3) * 2.0 + k4) * (dt_s / 6.0)
}

/// Holds the input `u` over one control period `period_s`, taking `n_sub` (≥ 1) RK4 substeps of
/// `ẋ = f(t, x, u)`. Returns the state at `t_s + period_s`.
#[inline]
pub fn zoh_rk4<const N: usize, U, F>(
    f: &mut F,
    t_s: f64,
    x: &SVector<f64, N>,
    u: &U,
    period_s: f64,
    n_sub: usize,
) -> SVector<f64, N>
where
    F: FnMut(f64, &SVector<f64, N>, &U) -> SVector<f64, N>,
{
    let n = n_sub.max(1);
    let h = period_s / n as f64;
    let mut g = |t: f64, x: &SVector<f64, N>| f(t, x, u);
    let mut xs = *x;
    for i in 0..n {
        xs = rk4_step(&mut g, t_s + i as f64 * h, &xs, h);
    }
    xs
}

/// Options of [`dopri5`].
#[derive(Clone, Debug, PartialEq)]
pub struct DopriOptions {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// First step, s (0 = chosen from the tolerances).
    pub h_init_s: f64,
    /// Largest step, s (0 = unbounded).
    pub h_max_s: f64,
    /// Maximum number of attempted steps.
    pub max_steps: usize,
}

impl Default for DopriOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-9,
            atol: 1e-12,
            h_init_s: 0.0,
            h_max_s: 0.0,
            max_steps: 10_000_000,
        }
    }
}

/// Result of [`dopri5`].
#[derive(Clone, Debug, PartialEq)]
pub struct DopriResult<const N: usize> {
    /// The state at the end time.
    pub x: SVector<f64, N>,
    /// Steps accepted by the error control.
    pub accepted: usize,
    /// Steps rejected (and retried smaller).
    pub rejected: usize,
    /// Evaluations of the right-hand side `f`.
    pub evaluations: usize,
}

// Dormand–Prince 5(4) tableau.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// error coefficients: b (5th order) − b* (4th order)
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Adaptive Dormand–Prince 5(4) (FSAL, local extrapolation) from `(t0_s, x0)` to `t1_s`.
/// Deterministic: the same inputs give bit-identical results.
pub fn dopri5<const N: usize, F>(
    f: &mut F,
    t0_s: f64,
    x0: &SVector<f64, N>,
    t1_s: f64,
    opts: &DopriOptions,
) -> Result<DopriResult<N>, IntegrateError>
where
    F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
{
    if !(t0_s.is_finite() && t1_s.is_finite() && t1_s >= t0_s) {
        return Err(IntegrateError::InvalidArgument("need finite t0 <= t1"));
    }
    if !(opts.rtol > 0.0 && opts.atol >= 0.0 && opts.h_init_s >= 0.0 && opts.h_max_s >= 0.0) {
        return Err(IntegrateError::InvalidArgument(
            "tolerances must be positive",
        ));
    }
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(IntegrateError::NonFinite { t_s: t0_s });
    }
    let span = t1_s - t0_s;
    let mut res = DopriResult {
        x: *x0,
        accepted: 0,
        rejected: 0,
        evaluations: 0,
    };
    if span == 0.0 {
        return Ok(res);
    }
    let h_max = if opts.h_max_s > 0.0 {
        opts.h_max_s
    } else {
        span
    };
    let scale = |a: &SVector<f64, N>, b: &SVector<f64, N>, i: usize| {
        opts.atol + opts.rtol * a[i].abs().max(b[i].abs())
    };
    let mut t = t0_s;
    let mut x = *x0;
    let mut k1 = f(t, &x);
    res.evaluations += 1;
    let mut h = if opts.h_init_s > 0.0 {
        opts.h_init_s
    } else {
        // Hairer's starting-step heuristic (simplified)
        let mut d0 = 0.0;
        let mut d1 = 0.0;
        for i in 0..N {
            let sc = scale(&x, &x, i);
            d0 += (x[i] / sc).powi(2);
            d1 += (k1[i] / sc).powi(2);
        }
        let (d0, d1) = ((d0 / N as f64).sqrt(), (d1 / N as f64).sqrt());
        if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        }
    }
    .min(h_max);
    let mut steps = 0usize;
    while t < t1_s {
        steps += 1;
        if steps > opts.max_steps {
            return Err(IntegrateError::TooManySteps(opts.max_steps));
        }
        let last = t + h >= t1_s;
        if last {
            h = t1_s - t;
        }
        let k2 = f(t + C2 * h, &(x + k1 * (A21 * h)));
        let k3 = f(t + C3 * h, &(x + (k1 * A31 + k2 * A32) * h));
        let k4 = f(t + C4 * h, &(x + (k1 * A41 + k2 * A42 + k3 * A43) * h));
        let k5 = f(
            t + C5 * h,
            &(x + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h),
        );
        let k6 = f(
            t + h,
            &(x + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h),
        );
        let xn = x + (k1 * B1 + k3 * B3 + k4 * B4 + k5 * B5 + k6 * B6) * h;
        let k7 = f(t + h, &xn);
        res.evaluations += 6;
        let e = (k1 * E1 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h;
        let mut err = 0.0;
        for i in 0..N {
            err += (e[i] / scale(&x, &xn, i)).powi(2);
        }
        let err = (err / N as f64).sqrt();
        if !err.is_finite() || xn.iter().any(|v| !v.is_finite()) {
            // shrink hard; if that no longer helps, report non-finite
            h *= 0.1;
            res.rejected += 1;
            if h < 1e-14 * (1.0 + t.abs()) {
                return Err(IntegrateError::NonFinite { t_s: t });
            }
            continue;
        }
        if err <= 1.0 {
            t = if last { t1_s } else { t + h };
            x = xn;
            k1 = k7;
            res.accepted += 1;
            let fac = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            h = (h * fac).min(h_max);
        } else {
            res.rejected += 1;
            h *= (0.9 * err.powf(-0.2)).clamp(0.1, 1.0);
            if h < 1e-14 * (1.0 + t.abs()) {
                return Err(IntegrateError::StepUnderflow { t_s: t, h_s: h });
            }
        }
    }
    res.x = x;
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// Harmonic oscillator driven by a held input: exact solution known in closed form.
    fn exact(x0: Vector2<f64>, u: f64, t: f64) -> Vector2<f64> {
        // ẍ = −x + u  →  x − u = A cos t + B sin t
        let (a, b) = (x0[0] - u, x0[1]);
        Vector2::new(u + a * t.cos() + b * t.sin(), -a * t.sin() + b * t.cos())
    }

    fn f(_t: f64, x: &Vector2<f64>, u: &f64) -> Vector2<f64> {
        Vector2::new(x[1], -x[0] + u)
    }

    #[test]
    fn rk4_zoh_is_fourth_order() {
        // Piecewise-constant input changing every 0.1 s; 10 periods; the exact solution is
        // propagated period by period.
        let run = |n_sub: usize| {
            let mut x = Vector2::new(1.0, 0.0);
            let mut xe = x;
            let mut t = 0.0;
            for k in 0..10 {
                let u = (k as f64 * 0.7).sin();
                x = zoh_rk4(&mut f, t, &x, &u, 0.1, n_sub);
                xe = exact(xe, u, 0.1);
                t += 0.1;
            }
            (x - xe).norm()
        };
        let (e1, e2, e3) = (run(1), run(2), run(4));
        let (r1, r2) = (e1 / e2, e2 / e3);
        eprintln!("oscillator RK4+ZOH error ratios {r1:.2} {r2:.2}");
        assert!(
            (r1 - 16.0).abs() < 1.5 && (r2 - 16.0).abs() < 1.5,
            "{r1} {r2}"
        );
    }

    #[test]
    fn dopri_meets_tolerance_and_is_deterministic() {
        let mut g = |t: f64, x: &Vector2<f64>| f(t, x, &0.3);
        let opts = DopriOptions {
            rtol: 1e-10,
            atol: 1e-12,
            ..Default::default()
        };
        let x0 = Vector2::new(1.0, 0.5);
        let r = dopri5(&mut g, 0.0, &x0, 10.0, &opts).expect("integrates");
        let e = (r.x - exact(x0, 0.3, 10.0)).norm();
        assert!(e < 1e-8, "error {e}");
        let r2 = dopri5(&mut g, 0.0, &x0, 10.0, &opts).expect("integrates");
        assert_eq!(r, r2);
        // looser tolerance takes fewer steps
        let loose = DopriOptions {
            rtol: 1e-5,
            ..opts.clone()
        };
        let r3 = dopri5(&mut g, 0.0, &x0, 10.0, &loose).expect("integrates");
        assert!(r3.accepted < r.accepted);
    }

    #[test]
    fn dopri_rejects_bad_arguments() {
        let mut g = |_t: f64, x: &Vector2<f64>| *x;
        let x0 = Vector2::new(f64::NAN, 0.0);
        assert!(dopri5(&mut g, 0.0, &x0, 1.0, &DopriOptions::default()).is_err());
        let x0 = Vector2::new(1.0, 0.0);
        assert!(dopri5(&mut g, 1.0, &x0, 0.0, &DopriOptions::default()).is_err());
        // finite-time blow-up ẋ = x² is reported, not panicked on
        let mut h = |_t: f64, x: &Vector2<f64>| Vector2::new(x[0] * x[0], 0.0);
        assert!(dopri5(&mut h, 0.0, &x0, 2.0, &DopriOptions::default()).is_err());
    }
}

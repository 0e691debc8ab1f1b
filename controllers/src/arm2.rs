//! Laws for the 2-DOF arm with friction of seed 002 (MODELS.md B): PD+, NPD+ (eq. 11, with the
//! saturation s(x) of eq. 7) and NPD+Tanh (eq. 18), plus the potential S(x) of eq. 6 and the
//! Lyapunov function V of eq. 13. The feed-forward uses C(q, q̇)·q̇d with the Christoffel C.
//!
//! With e = q − qd:  τ = −Kp φ(e) − Kd φ(ė) + M q̈d + C q̇d + D q̇d + g, with φ = identity (PD+),
//! s (NPD+) or tanh (NPD+Tanh). Friction f_c is in the plant only.

use crate::law::{Command, Law, Reference, State};
use nalgebra::{SMatrix, SVector};
use spine_sim::Manipulator;

/// Parameters of the saturation s(x) of eq. 7: power α ∈ (0, 1), break-points 0 < δ < β.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Saturation {
    /// The power α of the middle segment, in (0, 1).
    pub alpha: f64,
    /// Where s stops growing (β^α beyond), > δ.
    pub beta: f64,
    /// Half-width of the linear segment around 0, > 0.
    pub delta: f64,
}

impl Default for Saturation {
    /// The paper's α = 0.5, β = 1, δ = 0.01.
    fn default() -> Self {
        Self {
            alpha: 0.5,
            beta: 1.0,
            delta: 0.01,
        }
    }
}

impl Saturation {
    /// s(x), eq. 7: linear with slope δ^(α−1) for |x| ≤ δ, |x|^α sgn x up to β, β^α beyond.
    pub fn s(&self, x: f64) -> f64 {
        let ax = x.abs();
        if ax <= self.delta {
            self.delta.powf(self.alpha - 1.0) * x
        } else if ax < self.beta {
            ax.powf(self.alpha) * x.signum()
        } else {
            self.beta.powf(self.alpha) * x.signum()
        }
    }

    /// S(x) = ∫₀ˣ s, eq. 6 (checked: the printed eq. 6 is consistent with eq. 7).
    pub fn potential(&self, x: f64) -> f64 {
        let (a, b, d) = (self.alpha, self.beta, self.delta);
        let ax = x.abs();
        let c = (a - 1.0) * d.powf(a + 1.0) / (2.0 * (a + 1.0));
        if ax <= d {
            d.powf(a - 1.0) * x * x / 2.0
        } else if ax < b {
            ax.powf(a + 1.0) / (a + 1.0) + c
        } else {
            b.powf(a) * ax
                + ((a - 1.0) * d.powf(a + 1.0) - 2.0 * a * b.powf(a + 1.0)) / (2.0 * (a + 1.0))
        }
    }

    /// Valid when 0 < α < 1 and 0 < δ < β, all finite.
    pub fn validate(&self) -> Result<(), spine_sim::ParamError> {
        let ok = [self.alpha, self.beta, self.delta]
            .iter()
            .all(|v| v.is_finite())
            && self.alpha > 0.0
            && self.alpha < 1.0
            && self.delta > 0.0
            && self.delta < self.beta;
        if ok {
            Ok(())
        } else {
            Err(spine_sim::ParamError::new(
                "saturation",
                format!(
                    "need 0 < alpha < 1 and 0 < delta < beta (alpha={}, beta={}, delta={})",
                    self.alpha, self.beta, self.delta
                ),
            ))
        }
    }
}

/// The error-shaping function φ applied elementwise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// φ(x) = x: PD+.
    Linear,
    /// φ = s of eq. 7: NPD+.
    Saturated(Saturation),
    /// φ = tanh: NPD+Tanh.
    Tanh,
}

impl Shape {
    /// φ(x).
    pub fn apply(&self, x: f64) -> f64 {
        match self {
            Shape::Linear => x,
            Shape::Saturated(s) => s.s(x),
            Shape::Tanh => x.tanh(),
        }
    }
}

/// PD+ / NPD+ / NPD+Tanh.
#[derive(Clone, Debug)]
pub struct PdPlus<M, const N: usize> {
    /// The arm model of the feedforward M q̈d + C q̇d + D q̇d + g.
    pub model: M,
    /// Position gain Kp, N·m/rad.
    pub kp: SMatrix<f64, N, N>,
    /// Velocity gain Kd, N·m·s/rad.
    pub kd: SMatrix<f64, N, N>,
    /// The error shaping φ: which of the three laws this is.
    pub shape: Shape,
}

impl<M: Manipulator<N> + Send, const N: usize> PdPlus<M, N> {
    /// Lyapunov function V = ½ ėᵀM(q)ė + Σ kpᵢ S(eᵢ) of eq. 13 (NPD+, diagonal Kp assumed;
    /// for PD+ the potential is ½ eᵀKp e).
    pub fn lyapunov(&self, x: &State<N>, r: &Reference<N>) -> f64 {
        let e = x.q - r.q;
        let ed = x.qd - r.qd;
        let kin = 0.5 * (ed.transpose() * self.model.mass_matrix(&x.q) * ed)[0];
        let pot = match self.shape {
            Shape::Saturated(s) => (0..N).map(|i| self.kp[(i, i)] * s.potential(e[i])).sum(),
            Shape::Linear => 0.5 * (e.transpose() * self.kp * e)[0],
            Shape::Tanh => (0..N).map(|i| self.kp[(i, i)] * e[i].cosh().ln()).sum(),
        };
        kin + pot
    }

    fn shaped(&self, v: &SVector<f64, N>) -> SVector<f64, N> {
        v.map(|x| self.shape.apply(x))
    }
}

impl<M: Manipulator<N> + Send, const N: usize> Law<N> for PdPlus<M, N> {
    fn name(&self) -> &'static str {
        match self.shape {
            Shape::Linear => "pd_plus",
            Shape::Saturated(_) => "npd_plus",
            Shape::Tanh => "npd_plus_tanh",
        }
    }
    fn step(&mut self, x: &State<N>, r: &Reference<N>, _dt_s: f64) -> Command<N> {
        let e = x.q - r.q;
        let ed = x.qd - r.qd;
        let m = &self.model;
        let ff = m.mass_matrix(&x.q) * r.qdd
            + m.coriolis(&x.q, &x.qd) * r.qd
            + m.damping() * r.qd
            + m.gravity(&x.q);
        Command::Torque(ff - self.kp * self.shaped(&e) - self.kd * self.shaped(&ed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_is_continuous_odd_and_potential_is_its_integral() {
        let s = Saturation::default();
        for &x in &[s.delta, s.beta] {
            for sign in [-1.0, 1.0] {
                let xx = sign * x;
                assert!((s.s(xx - 1e-12) - s.s(xx + 1e-12)).abs() < 1e-6);
                assert!((s.potential(xx - 1e-12) - s.potential(xx + 1e-12)).abs() < 1e-9);
            }
        }
        for i in -300..300 {
            let x = i as f64 * 0.01 + 0.0037;
            assert_eq!(s.s(-x), -s.s(x));
            let h = 1e-6;
            let ds = (s.potential(x + h) - s.potential(x - h)) / (2.0 * h);
            assert!(
                (ds - s.s(x)).abs() < 1e-5,
                "x={x}: S' = {ds}, s = {}",
                s.s(x)
            );
            assert!(s.potential(x) >= 0.0);
        }
        assert_eq!(s.potential(0.0), 0.0);
        // Slope near zero is δ^(α−1) = 10, much stiffer than linear: the point of NPD+.
        assert!((s.s(0.005) - 0.05).abs() < 1e-12);
        assert!(Saturation { alpha: 1.5, ..s }.validate().is_err());
    }
}

//! The interfaces every plant implements: rigid-body manipulator terms and a generic
//! continuous-time system `ẋ = f(x, u)` that the integrators step.
//!
//! Sizes are const generics so that the arm models compile to fixed-size nalgebra code.

use nalgebra::{SMatrix, SVector};

/// An N-joint rigid-body manipulator `M(q) q̈ + C(q, q̇) q̇ + D q̇ + g(q) + f_c(q̇) = τ`.
///
/// `coriolis` must be the Christoffel factorisation, so that `Ṁ − 2C` is skew-symmetric.
pub trait Manipulator<const N: usize> {
    /// Inertia matrix M(q) in kg·m² (symmetric positive definite).
    fn mass_matrix(&self, q: &SVector<f64, N>) -> SMatrix<f64, N, N>;
    /// Coriolis/centrifugal matrix C(q, q̇) in Christoffel form, N·m·s/rad.
    fn coriolis(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> SMatrix<f64, N, N>;
    /// Gravity torque g(q) in N·m.
    fn gravity(&self, q: &SVector<f64, N>) -> SVector<f64, N>;
    /// Viscous damping matrix D in N·m·s/rad (zero when the model has none).
    fn damping(&self) -> SMatrix<f64, N, N> {
        SMatrix::zeros()
    }
}

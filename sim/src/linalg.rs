//! Small allocation-free linear solves used in the derivative functions (2×2, 3×3 SPD, and
//! a generic fixed-size fallback). They return `None` instead of panicking on a singular or
//! non-finite matrix.

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

/// Solves `m x = b` for a symmetric positive-definite 3×3 `m` (explicit Cholesky).
#[inline]
pub fn solve_spd3(m: &Matrix3<f64>, b: &Vector3<f64>) -> Option<Vector3<f64>> {
    let l11 = m[(0, 0)];
    if l11.is_nan() || l11 <= 0.0 {
        return None;
    }
    let l11 = l11.sqrt();
    let l21 = m[(1, 0)] / l11;
    let l31 = m[(2, 0)] / l11;
    let d2 = m[(1, 1)] - l21 * l21;
    if d2.is_nan() || d2 <= 0.0 {
        return None;
    }
    let l22 = d2.sqrt();
    let l32 = (m[(2, 1)] - l31 * l21) / l22;
    let d3 = m[(2, 2)] - l31 * l31 - l32 * l32;
    if d3.is_nan() || d3 <= 0.0 {
        return None;
    }
    let l33 = d3.sqrt();
    // forward: L y = b
    let y1 = b[0] / l11;
    let y2 = (b[1] - l21 * y1) / l22;
    let y3 = (b[2] - l31 * y1 - l32 * y2) / l33;
    // backward: Lᵀ x = y
    let x3 = y3 / l33;
    let x2 = (y2 - l32 * x3) / l22;
    let x1 = (y1 - l21 * x2 - l31 * x3) / l11;
    Some(Vector3::new(x1, x2, x3))
}

/// Solves `m x = b` for a 2×2 `m` by Cramer's rule; `None` if (near-)singular.
#[inline]
pub fn solve2(m: &Matrix2<f64>, b: &Vector2<f64>) -> Option<Vector2<f64>> {
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    let scale = m.abs().max();
    if det.is_nan() || det.abs() <= 1e-14 * scale * scale {
        return None;
    }
    let inv = 1.0 / det;
    Some(Vector2::new(
        (m[(1, 1)] * b[0] - m[(0, 1)] * b[1]) * inv,
        (m[(0, 0)] * b[1] - m[(1, 0)] * b[0]) * inv,
    ))
}

/// Generic fixed-size SPD solve through nalgebra's (stack-allocated) Cholesky.
pub fn solve_spd<const N: usize>(
    m: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
) -> Option<SVector<f64, N>> {
    m.cholesky().map(|c| c.solve(b))
}

/// Solves `m x = b` for a symmetric positive-definite 3×3 `m` by the adjugate (one division;
/// faster than Cholesky). `None` unless the leading minors are positive.
#[inline]
pub fn solve_sym3(m: &Matrix3<f64>, b: &Vector3<f64>) -> Option<Vector3<f64>> {
    let (a, bb, c) = (m[(0, 0)], m[(0, 1)], m[(0, 2)]);
    let (d, e, f) = (m[(1, 1)], m[(1, 2)], m[(2, 2)]);
    let c11 = d * f - e * e;
    let c12 = c * e - bb * f;
    let c13 = bb * e - c * d;
    let c22 = a * f - c * c;
    let c23 = bb * c - a * e;
    let c33 = a * d - bb * bb;
    let det = a * c11 + bb * c12 + c * c13;
    // positive definite ⇔ a > 0, c33 > 0 (2×2 minor), det > 0
    if a.is_nan() || a <= 0.0 || c33.is_nan() || c33 <= 0.0 || det.is_nan() || det <= 0.0 {
        return None;
    }
    let inv = 1.0 / det;
    Some(Vector3::new(
        (c11 * b[0] + c12 * b[1] + c13 * b[2]) * inv,
        (c12 * b[0] + c22 * b[1] + c23 * b[2]) * inv,
        (c13 * b[0] + c23 * b[1] + c33 * b[2]) * inv,
    ))
}

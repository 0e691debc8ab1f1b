//! Linear-quadratic regulator design: continuous (CARE) and discrete (DARE) algebraic Riccati
//! solvers on dynamic nalgebra matrices, plus the checks that go with them (controllability and
//! observability ranks, the PBH stabilisability test, closed-loop eigenvalues, relative residual),
//! a Lyapunov solver, an independent Newton–Kleinman iteration, a Bass stabilising gain and the
//! zero-order-hold discretisation used for `spine lqr --dt`.
//!
//! CARE: `AᵀX + XA − XBR⁻¹BᵀX + Q = 0`, K = R⁻¹BᵀX, u = −Kx (A − BK Hurwitz).
//! Solved via the matrix sign function of the Hamiltonian with determinant scaling, then up to
//! three Newton–Kleinman refinement steps (kept only while they lower the residual).
//!
//! DARE: `AᵀXA − X − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q = 0`, K = (R + BᵀXB)⁻¹BᵀXA, u = −Kx
//! (A − BK Schur-stable). Solved with the structure-preserving doubling algorithm (SDA).

use nalgebra::{Complex, DMatrix};

/// Why a Riccati problem was rejected or could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LqrError {
    /// A matrix whose shape does not fit the others (A n×n, B n×m, Q n×n, R m×m).
    #[error(
        "dimension mismatch: {what} is {got_rows}×{got_cols}, expected {want_rows}×{want_cols}"
    )]
    Dimension {
        /// Which matrix: "A", "B", "Q" or "R".
        what: &'static str,
        /// The rows it has.
        got_rows: usize,
        /// The columns it has.
        got_cols: usize,
        /// The rows it needs.
        want_rows: usize,
        /// The columns it needs.
        want_cols: usize,
    },
    /// A matrix (named: "A", "B", "Q" or "R") with a NaN or infinite entry.
    #[error("{0} contains a NaN or infinite entry")]
    NonFinite(&'static str),
    /// Q is not symmetric, or has a negative eigenvalue (both relative to its norm).
    #[error("Q must be symmetric positive semidefinite (min eigenvalue {min_eig:.3e}, asymmetry {asym:.3e})")]
    QNotPsd {
        /// Q's smallest eigenvalue.
        min_eig: f64,
        /// ‖Q − Qᵀ‖_F.
        asym: f64,
    },
    /// R is not symmetric or has no Cholesky factor.
    #[error("R must be symmetric positive definite")]
    RNotPd,
    /// A mode of A that must be moved (not stable) cannot be: the PBH test fails there.
    #[error(
        "(A, B) is not stabilisable: mode λ = {re:.6} {im:+.6}i is uncontrollable and not stable"
    )]
    NotStabilisable {
        /// Re λ.
        re: f64,
        /// Im λ.
        im: f64,
    },
    /// The solver found no stabilising solution (why, in words).
    #[error("no stabilising solution: {0}")]
    NoSolution(String),
}

/// A solved LQR design.
#[derive(Debug, Clone)]
pub struct LqrSolution {
    /// Riccati solution X (symmetric, PSD).
    pub x: DMatrix<f64>,
    /// State-feedback gain K, u = −K x.
    pub k: DMatrix<f64>,
    /// Eigenvalues of A − BK.
    pub closed_loop_eigs: Vec<Complex<f64>>,
    /// Relative Riccati residual ‖Res‖_F / (sum of the terms' Frobenius norms).
    pub residual: f64,
}

fn check_dims(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(), LqrError> {
    // A and B must not be empty: a 0×0 A is asked to be 1×1, a B of no columns n×1
    let n = a.nrows();
    expect_shape("A", a, n.max(1), n.max(1))?;
    let m = b.ncols();
    expect_shape("B", b, n, m.max(1))?;
    expect_shape("Q", q, n, n)?;
    expect_shape("R", r, m, m)?;
    for (name, mat) in [("A", a), ("B", b), ("Q", q), ("R", r)] {
        if mat.iter().any(|v| !v.is_finite()) {
            return Err(LqrError::NonFinite(name));
        }
    }
    let asym = (q - q.transpose()).norm();
    let qn = q.norm().max(1.0);
    let min_eig = min_eigenvalue(q);
    if asym > 1e-9 * qn || min_eig < -1e-10 * qn {
        return Err(LqrError::QNotPsd { min_eig, asym });
    }
    if (r - r.transpose()).norm() > 1e-9 * r.norm().max(1.0) || r.clone().cholesky().is_none() {
        return Err(LqrError::RNotPd);
    }
    Ok(())
}

/// `Dimension` unless matrix `what` (`mat`) is `rows`×`cols`.
fn expect_shape(
    what: &'static str,
    mat: &DMatrix<f64>,
    rows: usize,
    cols: usize,
) -> Result<(), LqrError> {
    if mat.nrows() == rows && mat.ncols() == cols {
        Ok(())
    } else {
        Err(LqrError::Dimension {
            what,
            got_rows: mat.nrows(),
            got_cols: mat.ncols(),
            want_rows: rows,
            want_cols: cols,
        })
    }
}

/// The smallest eigenvalue of a symmetric matrix (+∞ for an empty one).
pub(crate) fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    m.clone()
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min)
}

/// The checks both Riccati solvers start with (shapes, finiteness, Q ⪰ 0, R ≻ 0, and
/// that every eigenvalue λ of A with `unstable(λ)` is controllable), then G = B R⁻¹ Bᵀ.
fn checked_input_weight(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    unstable: impl Fn(Complex<f64>) -> bool,
) -> Result<DMatrix<f64>, LqrError> {
    check_dims(a, b, q, r)?;
    pbh_stabilisable(a, b, unstable)?;
    let rinv = r.clone().try_inverse().ok_or(LqrError::RNotPd)?;
    Ok(b * &rinv * b.transpose())
}

/// The error of a Riccati solution whose A − BK is not stable.
fn not_stabilising() -> LqrError {
    LqrError::NoSolution(
        "the Riccati solution does not stabilise A − BK; (Q, A) may not be detectable".into(),
    )
}

/// `‖res‖_F / den`, or `‖res‖_F` when every term is zero (`den` = 0).
fn relative_residual(res: &DMatrix<f64>, den: f64) -> f64 {
    if den == 0.0 {
        res.norm()
    } else {
        res.norm() / den
    }
}

/// Numerical rank by SVD with tolerance `rel_tol · σ_max`.
pub fn rank(m: &DMatrix<f64>, rel_tol: f64) -> usize {
    if m.is_empty() {
        return 0;
    }
    let sv = m.clone().svd(false, false).singular_values;
    let smax = sv.iter().cloned().fold(0.0, f64::max);
    if smax == 0.0 {
        return 0;
    }
    sv.iter().filter(|s| **s > rel_tol * smax).count()
}

/// Rank of the controllability matrix [B, AB, …, Aⁿ⁻¹B]. The Krylov space is shift-invariant,
/// so A − (tr A / n) I is used instead of A (this keeps ZOH-discretised models, A ≈ I, from
/// losing rank to round-off), and each block is normalised so that widely scaled models (like
/// the balancer's) do not either.
pub fn controllability_rank(a: &DMatrix<f64>, b: &DMatrix<f64>) -> usize {
    let n = a.nrows();
    let m = b.ncols();
    if n == 0 || a.ncols() != n || b.nrows() != n {
        return 0;
    }
    let shift = a.trace() / n as f64;
    let a = &(a - DMatrix::<f64>::identity(n, n) * shift);
    let mut ctrb = DMatrix::zeros(n, n * m);
    let mut blk = b.clone();
    for i in 0..n {
        let nb = blk.norm();
        let scaled = if nb > 0.0 { &blk / nb } else { blk.clone() };
        ctrb.view_mut((0, i * m), (n, m)).copy_from(&scaled);
        blk = a * &blk;
    }
    rank(&ctrb, 1e-10)
}

/// Rank of the observability matrix [C; CA; …; CAⁿ⁻¹] (duality with controllability).
pub fn observability_rank(a: &DMatrix<f64>, c: &DMatrix<f64>) -> usize {
    controllability_rank(&a.transpose(), &c.transpose())
}

/// Eigenvalues of a square matrix, complex, sorted by real part.
pub fn eigenvalues(a: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let mut e: Vec<Complex<f64>> = a.clone().complex_eigenvalues().iter().cloned().collect();
    e.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    e
}

/// PBH test: every eigenvalue λ of A with `unstable(λ)` must have rank [A − λI, B] = n.
fn pbh_stabilisable(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    unstable: impl Fn(Complex<f64>) -> bool,
) -> Result<(), LqrError> {
    let n = a.nrows();
    let m = b.ncols();
    for lam in eigenvalues(a) {
        if !unstable(lam) {
            continue;
        }
        // Real embedding of the complex matrix M = [A − λI, B]: rank = 2·rank(M).
        let mut re = DMatrix::zeros(n, n + m);
        re.view_mut((0, 0), (n, n)).copy_from(a);
        for i in 0..n {
            re[(i, i)] -= lam.re;
        }
        re.view_mut((0, n), (n, m)).copy_from(b);
        let mut im = DMatrix::zeros(n, n + m);
        for i in 0..n {
            im[(i, i)] = -lam.im;
        }
        let mut big = DMatrix::zeros(2 * n, 2 * (n + m));
        big.view_mut((0, 0), (n, n + m)).copy_from(&re);
        big.view_mut((0, n + m), (n, n + m)).copy_from(&(-&im));
        big.view_mut((n, 0), (n, n + m)).copy_from(&im);
        big.view_mut((n, n + m), (n, n + m)).copy_from(&re);
        if rank(&big, 1e-9) < 2 * n {
            return Err(LqrError::NotStabilisable {
                re: lam.re,
                im: lam.im,
            });
        }
    }
    Ok(())
}

/// Relative CARE residual.
pub fn care_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> f64 {
    let Some(rinv) = r.clone().try_inverse() else {
        return f64::INFINITY;
    };
    let g = b * rinv * b.transpose();
    let t1 = a.transpose() * x;
    let t2 = x * a;
    let t3 = x * &g * x;
    let res = &t1 + &t2 - &t3 + q;
    relative_residual(&res, t1.norm() + t2.norm() + t3.norm() + q.norm())
}

/// Relative DARE residual.
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> f64 {
    let s = r + b.transpose() * x * b;
    let Some(sinv) = s.try_inverse() else {
        return f64::INFINITY;
    };
    let t1 = a.transpose() * x * a;
    let bxa = b.transpose() * x * a;
    let t3 = bxa.transpose() * sinv * &bxa;
    let res = &t1 - x - &t3 + q;
    relative_residual(&res, t1.norm() + x.norm() + t3.norm() + q.norm())
}

/// Solve the continuous Lyapunov equation `AᵀX + XA + Q = 0` (Kronecker form; fine up to a
/// few dozen states). Returns None if A has eigenvalues λi + λj = 0.
pub fn lyapunov(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let at = a.transpose();
    // vec(AᵀX) = (I ⊗ Aᵀ) vec X, vec(XA) = (Aᵀ ⊗ I) vec X (column-major vec).
    let big = eye.kronecker(&at) + at.kronecker(&eye);
    let rhs = DMatrix::from_column_slice(n * n, 1, (-q).as_slice());
    let sol = big.lu().solve(&rhs)?;
    let x = DMatrix::from_column_slice(n, n, sol.as_slice());
    Some((&x + x.transpose()) * 0.5)
}

fn gain_continuous(b: &DMatrix<f64>, r: &DMatrix<f64>, x: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    r.clone().cholesky().map(|c| c.solve(&(b.transpose() * x)))
}

/// One Newton–Kleinman step from gain `k`: solves (A−BK)ᵀX + X(A−BK) = −(Q + KᵀRK).
pub fn kleinman_step(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let acl = a - b * k;
    let rhs = q + k.transpose() * r * k;
    lyapunov(&acl, &rhs)
}

/// Newton–Kleinman iteration from a stabilising gain `k0`; independent of the sign-function
/// solver, used to cross-check it. Returns (X, K) after convergence or `max_iter` steps.
pub fn kleinman(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    max_iter: usize,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let mut k = k0.clone();
    let mut x_prev: Option<DMatrix<f64>> = None;
    for _ in 0..max_iter {
        let x = kleinman_step(a, b, q, r, &k)?;
        k = gain_continuous(b, r, &x)?;
        if let Some(xp) = &x_prev {
            if (&x - xp).norm() <= 1e-13 * x.norm().max(1.0) {
                return Some((x, k));
            }
        }
        x_prev = Some(x);
    }
    x_prev.map(|x| (x, k))
}

/// A stabilising gain by Bass's method: with β > max|Re λ(A)|, solve
/// (A+βI)P + P(A+βI)ᵀ = 2BBᵀ; then K = BᵀP⁻¹ makes A − BK Hurwitz (needs (A, B) controllable).
pub fn bass_gain(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let beta = 1.0
        + eigenvalues(a)
            .iter()
            .map(|l| l.re.abs())
            .fold(0.0, f64::max);
    let ab = a + DMatrix::identity(n, n) * beta;
    // lyapunov solves MᵀP + PM + Q = 0; with M = −(A+βI)ᵀ: −(A+βI)P − P(A+βI)ᵀ + 2BBᵀ = 0.
    let p = lyapunov(&(-ab.transpose()), &(b * b.transpose() * 2.0))?;
    let pinv = p.try_inverse()?;
    Some(b.transpose() * pinv)
}

fn det_abs_root(m: &DMatrix<f64>) -> Option<f64> {
    // |det M|^(1/n) computed from the LU factors' logs to avoid overflow.
    let n = m.nrows() as f64;
    let lu = m.clone().lu();
    let u = lu.u();
    let mut log_sum = 0.0;
    for i in 0..u.nrows() {
        let d = u[(i, i)].abs();
        if d == 0.0 || !d.is_finite() {
            return None;
        }
        log_sum += d.ln();
    }
    Some((log_sum / n).exp())
}

/// Matrix sign function by the scaled Newton iteration Z ← (Z/c + cZ⁻¹)/2, c = |det Z|^(1/n).
fn matrix_sign(h: &DMatrix<f64>) -> Result<DMatrix<f64>, LqrError> {
    let mut z = h.clone();
    for it in 0..100 {
        let zinv = z.clone().try_inverse().ok_or_else(|| {
            LqrError::NoSolution(
                "Hamiltonian has eigenvalues on the imaginary axis (sign iteration singular); \
                 (Q, A) may not be detectable"
                    .into(),
            )
        })?;
        let c = if it < 20 {
            det_abs_root(&z).unwrap_or(1.0)
        } else {
            1.0
        };
        let znew = (&z / c + zinv * c) * 0.5;
        let diff = (&znew - &z).norm();
        let scale = znew.norm();
        z = znew;
        if !scale.is_finite() {
            break;
        }
        if diff <= 1e-13 * scale {
            return Ok(z);
        }
    }
    // Accept if the result squares to the identity.
    let n = z.nrows();
    let err = (&z * &z - DMatrix::<f64>::identity(n, n)).norm();
    if err.is_finite() && err < 1e-6 * (n as f64) {
        Ok(z)
    } else {
        Err(LqrError::NoSolution(
            "sign iteration did not converge: Hamiltonian has eigenvalues on or near the \
             imaginary axis; (Q, A) may not be detectable"
                .into(),
        ))
    }
}

/// Solve the continuous-time algebraic Riccati equation and return the LQR design.
pub fn care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<LqrSolution, LqrError> {
    let scale_a = a.norm().max(1e-300);
    let g = checked_input_weight(a, b, q, r, |l| l.re >= -1e-9 * scale_a)?;
    let n = a.nrows();
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-&g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let w = matrix_sign(&h)?;
    let eye = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&w.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(w.view((n, n), (n, n)) + &eye));
    let mut rhs = DMatrix::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(w.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-w.view((n, 0), (n, n))));
    let x = lhs
        .svd(true, true)
        .solve(&rhs, 1e-14)
        .map_err(|e| LqrError::NoSolution(format!("subspace solve failed: {e}")))?;
    let mut x = (&x + x.transpose()) * 0.5;
    let mut res = care_residual(a, b, q, r, &x);
    // Newton–Kleinman refinement, kept only while it helps.
    for _ in 0..3 {
        let Some(k) = gain_continuous(b, r, &x) else {
            break;
        };
        let Some(xn) = kleinman_step(a, b, q, r, &k) else {
            break;
        };
        let rn = care_residual(a, b, q, r, &xn);
        if rn < res {
            x = xn;
            res = rn;
        } else {
            break;
        }
    }
    let k = gain_continuous(b, r, &x).ok_or(LqrError::RNotPd)?;
    let eigs = eigenvalues(&(a - b * &k));
    if x.iter().any(|v| !v.is_finite()) || eigs.iter().any(|l| l.re.is_nan() || l.re >= 0.0) {
        return Err(not_stabilising());
    }
    Ok(LqrSolution {
        x,
        k,
        closed_loop_eigs: eigs,
        residual: res,
    })
}

/// Solve the discrete-time algebraic Riccati equation (SDA) and return the LQR design.
pub fn dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<LqrSolution, LqrError> {
    let mut gk = checked_input_weight(a, b, q, r, |l| l.norm() >= 1.0 - 1e-9)?;
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let mut ak = a.clone();
    let mut hk = q.clone();
    let mut converged = false;
    for _ in 0..200 {
        let w = (&eye + &gk * &hk).lu();
        let (Some(wa), Some(wg)) = (w.solve(&ak), w.solve(&gk)) else {
            return Err(LqrError::NoSolution("I + G H singular in doubling".into()));
        };
        let a_next = &ak * &wa;
        let g_next = &gk + &ak * wg * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &wa;
        let diff = (&h_next - &hk).norm();
        let scale = h_next.norm();
        ak = a_next;
        gk = (&g_next + g_next.transpose()) * 0.5;
        hk = (&h_next + h_next.transpose()) * 0.5;
        if !scale.is_finite() {
            break;
        }
        if diff <= 1e-14 * scale.max(1e-300) {
            converged = true;
            break;
        }
    }
    if !converged || hk.iter().any(|v| !v.is_finite()) {
        return Err(LqrError::NoSolution(
            "doubling did not converge: a closed-loop mode is on the unit circle; (Q, A) may \
             not be detectable"
                .into(),
        ));
    }
    let x = hk;
    let s = r + b.transpose() * &x * b;
    let k = s
        .cholesky()
        .ok_or(LqrError::RNotPd)?
        .solve(&(b.transpose() * &x * a));
    let eigs = eigenvalues(&(a - b * &k));
    if eigs.iter().any(|l| l.norm().is_nan() || l.norm() >= 1.0) {
        return Err(not_stabilising());
    }
    let residual = dare_residual(a, b, q, r, &x);
    Ok(LqrSolution {
        x,
        k,
        closed_loop_eigs: eigs,
        residual,
    })
}

/// Matrix exponential by scaling and squaring with a degree-16 Taylor series.
pub fn expm(m: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m.nrows();
    let norm = m.abs().row_sum().iter().cloned().fold(0.0, f64::max);
    let mut s = 0u32;
    if norm > 0.5 {
        s = (norm / 0.5).log2().ceil() as u32;
    }
    let scaled = m / 2f64.powi(s as i32);
    let mut term = DMatrix::<f64>::identity(n, n);
    let mut sum = term.clone();
    for k in 1..=16 {
        term = &term * &scaled / k as f64;
        sum += &term;
    }
    for _ in 0..s {
        sum = &sum * &sum;
    }
    sum
}

/// Zero-order-hold discretisation: Ad = e^(A dt), Bd = ∫₀^dt e^(Aτ) dτ B (via the augmented
/// exponential of [[A, B], [0, 0]]·dt).
pub fn c2d_zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, dt_s: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * dt_s));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * dt_s));
    let e = expm(&aug);
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_system(rng: &mut ChaCha8Rng, n: usize, m: usize) -> [DMatrix<f64>; 4] {
        let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let b = DMatrix::from_fn(n, m, |_, _| rng.gen_range(-1.0..1.0));
        let c = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let q = &c * c.transpose() + DMatrix::identity(n, n) * 0.1;
        let d = DMatrix::from_fn(m, m, |_, _| rng.gen_range(-1.0..1.0));
        let r = &d * d.transpose() + DMatrix::identity(m, m) * 0.5;
        [a, b, q, r]
    }

    #[test]
    fn scalar_care_matches_closed_form() {
        // a x·2 − x² b²/r + q = 0 → x = r(a + sqrt(a² + b² q / r)) / b².
        let (a, b, q, r) = (2.0, 1.5, 3.0, 0.7);
        let sol = care(
            &DMatrix::from_element(1, 1, a),
            &DMatrix::from_element(1, 1, b),
            &DMatrix::from_element(1, 1, q),
            &DMatrix::from_element(1, 1, r),
        )
        .unwrap();
        let x = r * (a + (a * a + b * b * q / r).sqrt()) / (b * b);
        assert!((sol.x[(0, 0)] - x).abs() < 1e-12 * x);
    }

    #[test]
    fn care_agrees_with_kleinman_on_random_systems() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut checked = 0;
        for trial in 0..70 {
            let n = 1 + trial % 12;
            let m = 1 + trial % 3;
            let [a, b, q, r] = random_system(&mut rng, n, m);
            let sol = care(&a, &b, &q, &r).unwrap_or_else(|e| panic!("trial {trial}: {e}"));
            if sol.x.norm() > 1e6 {
                // Nearly uncontrollable draw (‖X‖ huge): the problem itself is ill-conditioned,
                // so two correct solvers may differ in the 6th digit; not a solver comparison.
                assert!(
                    sol.residual < 1e-8,
                    "trial {trial}: residual {}",
                    sol.residual
                );
                continue;
            }
            assert!(
                sol.residual < 1e-9,
                "trial {trial}: residual {}",
                sol.residual
            );
            // Stabilising start from an independent algorithm: the DARE (doubling) design on
            // the ZOH model at a short period, which is near the continuous optimum.
            let dt = 0.01;
            let (ad, bd) = c2d_zoh(&a, &b, dt);
            let k0 = dare(&ad, &bd, &(&q * dt), &(&r * dt)).expect("dare").k;
            assert!(eigenvalues(&(&a - &b * &k0)).iter().all(|l| l.re < 0.0));
            let (xk, kk) = kleinman(&a, &b, &q, &r, &k0, 60).expect("kleinman");
            let rel = (&xk - &sol.x).norm() / sol.x.norm();
            assert!(rel < 1e-7, "trial {trial} n={n}: X differs by {rel:e}");
            assert!((&kk - &sol.k).norm() / sol.k.norm() < 1e-7);
            checked += 1;
        }
        assert!(checked >= 50);
    }

    #[test]
    fn bass_gain_stabilises() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for n in 1..6 {
            let [a, b, _, _] = random_system(&mut rng, n, 2);
            let k = bass_gain(&a, &b).expect("bass");
            assert!(eigenvalues(&(&a - &b * &k)).iter().all(|l| l.re < 0.0));
        }
    }

    #[test]
    fn dare_on_random_systems_satisfies_equation_and_stabilises() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for trial in 0..30 {
            let n = 1 + trial % 8;
            let [a, b, q, r] = random_system(&mut rng, n, 1 + trial % 2);
            let a = a * 1.2;
            let sol = dare(&a, &b, &q, &r).unwrap_or_else(|e| panic!("trial {trial}: {e}"));
            assert!(sol.residual < 1e-10, "trial {trial}: {}", sol.residual);
            assert!(sol.closed_loop_eigs.iter().all(|l| l.norm() < 1.0));
        }
    }

    #[test]
    fn dare_approaches_care_for_small_dt() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 3.0, -0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::identity(2, 2);
        let r = DMatrix::identity(1, 1);
        let c = care(&a, &b, &q, &r).unwrap();
        let dt = 1e-3;
        let (ad, bd) = c2d_zoh(&a, &b, dt);
        let d = dare(&ad, &bd, &(q * dt), &(r * dt)).unwrap();
        assert!((&d.k - &c.k).norm() / c.k.norm() < 5e-3);
    }

    #[test]
    fn rejects_bad_inputs() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 2.0]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]); // mode 2 uncontrollable, unstable
        let q = DMatrix::identity(2, 2);
        let r = DMatrix::identity(1, 1);
        assert!(matches!(
            care(&a, &b, &q, &r),
            Err(LqrError::NotStabilisable { .. })
        ));
        assert!(matches!(
            dare(&a, &b, &q, &r),
            Err(LqrError::NotStabilisable { .. })
        ));
        let b2 = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
        assert!(matches!(
            care(&a, &b2, &(-&q), &r),
            Err(LqrError::QNotPsd { .. })
        ));
        assert!(matches!(care(&a, &b2, &q, &(-&r)), Err(LqrError::RNotPd)));
        assert!(matches!(
            care(&a, &b2, &DMatrix::identity(3, 3), &r),
            Err(LqrError::Dimension { what: "Q", .. })
        ));
        let mut qn = q.clone();
        qn[(0, 0)] = f64::NAN;
        assert!(matches!(
            care(&a, &b2, &qn, &r),
            Err(LqrError::NonFinite("Q"))
        ));
        assert_eq!(controllability_rank(&a, &b), 1);
        assert_eq!(controllability_rank(&a, &b2), 2);
        assert_eq!(observability_rank(&a, &b2.transpose()), 2);
        // The rank survives ZOH discretisation at a short period (A_d ≈ I).
        let (ad, bd) = c2d_zoh(&paper_balancer().0, &paper_balancer().1, 1e-3);
        assert_eq!(controllability_rank(&ad, &bd), 6);
    }

    #[test]
    fn undetectable_imaginary_axis_mode_is_an_error() {
        // A has a pure oscillation that Q = 0 does not see: the optimum is u = 0, which does
        // not stabilise, and the Hamiltonian has eigenvalues on the imaginary axis.
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::zeros(2, 2);
        let r = DMatrix::identity(1, 1);
        assert!(care(&a, &b, &q, &r).is_err());
    }

    /// The paper's linear balancer model (MODELS.md C, eq. 17–21) as `sim` builds it from the
    /// printed formulas with the paper's parameters (`Balancer::paper_linear_model`), not a
    /// copy of them: the solver is what is tested here, and `sim`'s tests check those
    /// coefficients against MODELS.md's numbers (which are rounded, K22 to three digits,
    /// so they are not used as the model itself).
    fn paper_balancer() -> (DMatrix<f64>, DMatrix<f64>) {
        let (a, b) = spine_sim::balancer::Balancer::paper().paper_linear_model();
        (
            DMatrix::from_column_slice(6, 6, a.as_slice()),
            DMatrix::from_column_slice(6, 1, b.as_slice()),
        )
    }

    #[test]
    fn paper_balancer_gain_is_reproduced() {
        let (a, b) = paper_balancer();
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
            1.0, 100.0, 100.0, 100.0, 1.0, 1.0,
        ]));
        let r = DMatrix::identity(1, 1);
        let sol = care(&a, &b, &q, &r).unwrap();
        let paper = [1.0000, 28.6718, 403.1539, 12.5734, 1.7862, 446.7962];
        for (i, p) in paper.iter().enumerate() {
            let got = (sol.k[(0, i)] * 1e4).round() / 1e4;
            assert!(
                (got - p).abs() < 1.5e-4,
                "K[{i}] = {} vs paper {p}",
                sol.k[(0, i)]
            );
        }
        assert!(sol.residual < 1e-9, "residual {}", sol.residual);
        assert_eq!(controllability_rank(&a, &b), 6);
    }

    #[test]
    fn expm_of_rotation() {
        let t = 0.7;
        let m = DMatrix::from_row_slice(2, 2, &[0.0, -t, t, 0.0]);
        let e = expm(&m);
        assert!((e[(0, 0)] - t.cos()).abs() < 1e-14);
        assert!((e[(1, 0)] - t.sin()).abs() < 1e-14);
    }
}

//! The 3-DOF planar arm of seed 000 (MODELS.md A): parameters, M/C/g derived from the
//! Lagrangian, energy, forward/inverse kinematics and the tip Jacobian.
//!
//! Conventions: vertical plane, gravity along −y (`gravity_mps2`, default 9.8). `q1` is
//! absolute from +x, `q2` relative to link 1, `q3` relative to link 2. The absolute link
//! angles are φ = T q with T lower-triangular ones (φ1 = q1, φ2 = q1+q2, φ3 = q1+q2+q3).
//!
//! Derivation (see sim/README.md): in absolute angles the kinetic energy is
//! `½ φ̇ᵀ A(φ) φ̇` with `A_ii = a_ii`, `A_ij = a_ij cos(φi − φj)` and
//! - `a11 = m1 c1² + J1 + (m2 + m3) h1²`, `a22 = m2 c2² + J2 + m3 h2²`, `a33 = m3 c3² + J3`,
//! - `a12 = (m2 c2 + m3 h2) h1`, `a13 = m3 c3 h1`, `a23 = m3 c3 h2`;
//!
//! the potential is `V = Σ g_i sin φi` with `g1 = g (m1 c1 + (m2 + m3) h1)`,
//! `g2 = g (m2 c2 + m3 h2)`, `g3 = g m3 c3`. The Christoffel matrix in absolute angles is
//! `C_abs_ij = a_ij sin(φi − φj) φ̇j` (i ≠ j), and since T is constant,
//! `M = Tᵀ A T`, `C = Tᵀ C_abs T`, `g = Tᵀ ∂V/∂φ`, which keeps `Ṁ − 2C` skew.

use crate::model::Manipulator;
use crate::trig::SinCosNear;
use nalgebra::{Matrix2x3, Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// The papers' initial states of the arm (MODELS.md A, "Initial states"), for the tests,
/// the experiments and the examples to share instead of retyping: runs U and A start at
/// `Q_U` (with `QD_U` in U, at rest in A), the perturbed runs at `Q_P` (with `QD_UP` in
/// U-perturbed). `Q_U` is also the point of the IK branch the line task follows.
pub const Q_U: [f64; 3] = [-0.88, 1.34, 0.33];
/// q̇(0) of run U, rad/s.
pub const QD_U: [f64; 3] = [-0.22, 0.89, -0.67];
/// q(0) of the perturbed runs, rad.
pub const Q_P: [f64; 3] = [-1.08, 1.54, 0.13];
/// q̇(0) of run U-perturbed, rad/s.
pub const QD_UP: [f64; 3] = [-0.40, 1.09, -0.87];

/// Physical parameters of the 3-link arm (MODELS.md A table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm3Params {
    /// Link lengths h_i, m.
    pub h_m: [f64; 3],
    /// l_i of the paper's table, m: the CoM sits at `c_i = h_i − l_i` from joint i.
    pub l_m: [f64; 3],
    /// Link masses, kg.
    pub mass_kg: [f64; 3],
    /// Link inertias about their CoM, kg·m².
    pub inertia_kgm2: [f64; 3],
    /// Gravitational acceleration (acts along −y), m/s².
    #[serde(default = "default_g")]
    pub gravity_mps2: f64,
    /// Optional viscous joint damping, N·m·s/rad (0 in the paper).
    #[serde(default)]
    pub damping_nms: [f64; 3],
}

fn default_g() -> f64 {
    9.8
}

impl Arm3Params {
    /// The paper's values (MODELS.md A).
    pub fn paper() -> Self {
        Self {
            h_m: [0.43, 0.43, 0.20],
            l_m: [0.30, 0.30, 0.10],
            mass_kg: [22.0, 14.0, 8.0],
            inertia_kgm2: [1.2, 0.7, 0.2],
            gravity_mps2: 9.8,
            damping_nms: [0.0; 3],
        }
    }

    /// CoM distances c_i = h_i − l_i from joint i, m.
    pub fn com_m(&self) -> [f64; 3] {
        [
            self.h_m[0] - self.l_m[0],
            self.h_m[1] - self.l_m[1],
            self.h_m[2] - self.l_m[2],
        ]
    }

    /// Checks that every parameter is finite and physically meaningful.
    pub fn validate(&self) -> Result<(), crate::params::ParamError> {
        let all = self
            .h_m
            .iter()
            .chain(&self.l_m)
            .chain(&self.mass_kg)
            .chain(&self.inertia_kgm2)
            .chain(&self.damping_nms)
            .chain(std::iter::once(&self.gravity_mps2));
        if all.into_iter().any(|v| !v.is_finite()) {
            return Err(crate::params::ParamError::new(
                "arm3",
                "parameter is not finite",
            ));
        }
        if self.h_m.iter().any(|&h| h <= 0.0) {
            return Err(crate::params::ParamError::new(
                "arm3",
                "link lengths must be > 0",
            ));
        }
        if self.mass_kg.iter().any(|&m| m <= 0.0) || self.inertia_kgm2.iter().any(|&j| j < 0.0) {
            return Err(crate::params::ParamError::new(
                "arm3",
                "masses must be > 0 and inertias >= 0",
            ));
        }
        if self.damping_nms.iter().any(|&d| d < 0.0) {
            return Err(crate::params::ParamError::new(
                "arm3",
                "damping must be >= 0",
            ));
        }
        Ok(())
    }
}

/// Errors of the arm kinematics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    /// The wrist (the tip less link 3 along the hand angle) is farther from the base, or
    /// nearer, than links 1 and 2 can place it.
    #[error("target is out of reach: wrist distance {distance_m} m, reach [{min_m}, {max_m}] m")]
    Unreachable {
        /// The wrist's distance from joint 1, m.
        distance_m: f64,
        /// The nearest links 1 and 2 reach, `|h1 − h2|`, m.
        min_m: f64,
        /// The farthest they reach, `h1 + h2`, m.
        max_m: f64,
    },
    /// A target, hand angle or branch hint is NaN or infinite.
    #[error("kinematics input is not finite")]
    NonFinite,
    /// The task Jacobian is not invertible at this configuration.
    #[error("configuration is singular")]
    Singular,
}

/// Sines and cosines of one configuration, computed once (3 `sin_cos` calls).
#[derive(Clone, Copy, Debug)]
pub struct Arm3Trig {
    /// cos φ1, cos φ2, cos φ3 (absolute link angles).
    pub cphi: [f64; 3],
    /// sin φ1, sin φ2, sin φ3.
    pub sphi: [f64; 3],
    /// cos q2.
    pub c2: f64,
    /// sin q2.
    pub s2: f64,
    /// cos q3.
    pub c3: f64,
    /// sin q3.
    pub s3: f64,
    /// cos(q2 + q3).
    pub c23: f64,
    /// sin(q2 + q3).
    pub s23: f64,
}

impl Arm3Trig {
    /// The trig of configuration `q` (rad).
    #[inline]
    pub fn new(q: &Vector3<f64>) -> Self {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let (s3, c3) = q[2].sin_cos();
        Self::from_sin_cos(s1, c1, s2, c2, s3, c3)
    }

    /// Trig of `q` from base angles' sines and cosines (see [`crate::trig`]); used by the
    /// plant so that libm runs once per control period.
    #[inline]
    pub fn near(base: &[SinCosNear; 3], q: &Vector3<f64>) -> Self {
        let (s1, c1) = base[0].sin_cos(q[0]);
        let (s2, c2) = base[1].sin_cos(q[1]);
        let (s3, c3) = base[2].sin_cos(q[2]);
        Self::from_sin_cos(s1, c1, s2, c2, s3, c3)
    }

    /// From the sines and cosines of q1, q2, q3.
    #[inline]
    pub fn from_sin_cos(s1: f64, c1: f64, s2: f64, c2: f64, s3: f64, c3: f64) -> Self {
        let c23 = c2 * c3 - s2 * s3;
        let s23 = s2 * c3 + c2 * s3;
        let c12 = c1 * c2 - s1 * s2;
        let s12 = s1 * c2 + c1 * s2;
        let c123 = c12 * c3 - s12 * s3;
        let s123 = s12 * c3 + c12 * s3;
        Self {
            cphi: [c1, c12, c123],
            sphi: [s1, s12, s123],
            c2,
            s2,
            c3,
            s3,
            c23,
            s23,
        }
    }
}

/// The 3-link arm model with its constants precomputed.
#[derive(Clone, Debug, PartialEq)]
pub struct Arm3 {
    /// The parameters the model was built from. The dynamics use constants precomputed from
    /// the masses, lengths, inertias and gravity: to change those, build a new model with
    /// [`Arm3::new`].
    pub params: Arm3Params,
    a11: f64,
    a22: f64,
    a33: f64,
    a12: f64,
    a13: f64,
    a23: f64,
    g1: f64,
    g2: f64,
    g3: f64,
}

impl Arm3 {
    /// Builds the model; parameters are not validated here (see [`Arm3Params::validate`]).
    pub fn new(params: Arm3Params) -> Self {
        let [h1, h2, _h3] = params.h_m;
        let [c1, c2, c3] = params.com_m();
        let [m1, m2, m3] = params.mass_kg;
        let [j1, j2, j3] = params.inertia_kgm2;
        let g = params.gravity_mps2;
        Self {
            a11: m1 * c1 * c1 + j1 + (m2 + m3) * h1 * h1,
            a22: m2 * c2 * c2 + j2 + m3 * h2 * h2,
            a33: m3 * c3 * c3 + j3,
            a12: (m2 * c2 + m3 * h2) * h1,
            a13: m3 * c3 * h1,
            a23: m3 * c3 * h2,
            g1: g * (m1 * c1 + (m2 + m3) * h1),
            g2: g * (m2 * c2 + m3 * h2),
            g3: g * m3 * c3,
            params,
        }
    }

    /// The paper's arm.
    pub fn paper() -> Self {
        Self::new(Arm3Params::paper())
    }

    /// M(q) from precomputed trig.
    #[inline]
    pub fn mass_matrix_trig(&self, t: &Arm3Trig) -> Matrix3<f64> {
        let b12 = self.a12 * t.c2;
        let b13 = self.a13 * t.c23;
        let b23 = self.a23 * t.c3;
        let m33 = self.a33;
        let m23 = b23 + self.a33;
        let m22 = self.a22 + 2.0 * b23 + self.a33;
        let m13 = b13 + b23 + self.a33;
        let m12 = b12 + b13 + m22;
        let m11 = self.a11 + self.a22 + self.a33 + 2.0 * (b12 + b13 + b23);
        Matrix3::new(m11, m12, m13, m12, m22, m23, m13, m23, m33)
    }

    /// The antisymmetric matrix S_ij = a_ij sin(φi − φj).
    #[inline]
    fn s_terms(&self, t: &Arm3Trig) -> (f64, f64, f64) {
        // sin(φ1−φ2) = −sin q2, sin(φ1−φ3) = −sin(q2+q3), sin(φ2−φ3) = −sin q3
        (-self.a12 * t.s2, -self.a13 * t.s23, -self.a23 * t.s3)
    }

    /// C(q, q̇) q̇ from precomputed trig (no matrix formed).
    #[inline]
    pub fn coriolis_times_qd_trig(&self, t: &Arm3Trig, qd: &Vector3<f64>) -> Vector3<f64> {
        let (s12, s13, s23) = self.s_terms(t);
        let p1 = qd[0];
        let p2 = p1 + qd[1];
        let p3 = p2 + qd[2];
        let (w1, w2, w3) = (p1 * p1, p2 * p2, p3 * p3);
        let v1 = s12 * w2 + s13 * w3;
        let v2 = -s12 * w1 + s23 * w3;
        let v3 = -s13 * w1 - s23 * w2;
        Vector3::new(v1 + v2 + v3, v2 + v3, v3)
    }

    /// g(q) from precomputed trig.
    #[inline]
    pub fn gravity_trig(&self, t: &Arm3Trig) -> Vector3<f64> {
        let t3 = self.g3 * t.cphi[2];
        let t2 = self.g2 * t.cphi[1] + t3;
        Vector3::new(self.g1 * t.cphi[0] + t2, t2, t3)
    }

    /// C(q, q̇) q̇ in N·m.
    pub fn coriolis_times_qd(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        self.coriolis_times_qd_trig(&Arm3Trig::new(q), qd)
    }

    /// Viscous damping torque D q̇, N·m.
    #[inline]
    pub fn damping_times_qd(&self, qd: &Vector3<f64>) -> Vector3<f64> {
        let d = &self.params.damping_nms;
        Vector3::new(d[0] * qd[0], d[1] * qd[1], d[2] * qd[2])
    }

    /// Forward dynamics q̈ = M⁻¹ (τ − C q̇ − D q̇ − g), rad/s². `None` if M is singular.
    #[inline]
    pub fn forward_dynamics(
        &self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        tau_nm: &Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        self.forward_dynamics_trig(&Arm3Trig::new(q), qd, tau_nm)
    }

    /// Forward dynamics from precomputed trig.
    #[inline]
    pub fn forward_dynamics_trig(
        &self,
        t: &Arm3Trig,
        qd: &Vector3<f64>,
        tau_nm: &Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        let m = self.mass_matrix_trig(t);
        let rhs = tau_nm
            - self.coriolis_times_qd_trig(t, qd)
            - self.gravity_trig(t)
            - self.damping_times_qd(qd);
        crate::linalg::solve_sym3(&m, &rhs)
    }

    /// Inverse dynamics τ = M q̈ + C q̇ + D q̇ + g, N·m.
    pub fn inverse_dynamics(
        &self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        qdd: &Vector3<f64>,
    ) -> Vector3<f64> {
        let t = Arm3Trig::new(q);
        self.mass_matrix_trig(&t) * qdd
            + self.coriolis_times_qd_trig(&t, qd)
            + self.gravity_trig(&t)
            + self.damping_times_qd(qd)
    }

    /// Kinetic energy ½ q̇ᵀ M q̇, J.
    pub fn kinetic_energy(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q) * qd))
    }

    /// Potential energy Σ g_i sin φi (zero with all links horizontal), J.
    pub fn potential_energy(&self, q: &Vector3<f64>) -> f64 {
        let t = Arm3Trig::new(q);
        self.g1 * t.sphi[0] + self.g2 * t.sphi[1] + self.g3 * t.sphi[2]
    }

    /// Total mechanical energy, J.
    pub fn energy(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> f64 {
        self.kinetic_energy(q, qd) + self.potential_energy(q)
    }

    /// Positions of joint 1 (origin), joint 2, joint 3 and the tip, m.
    pub fn joint_positions(&self, q: &Vector3<f64>) -> [Vector2<f64>; 4] {
        let t = Arm3Trig::new(q);
        let h = &self.params.h_m;
        let p0 = Vector2::zeros();
        let p1 = p0 + h[0] * Vector2::new(t.cphi[0], t.sphi[0]);
        let p2 = p1 + h[1] * Vector2::new(t.cphi[1], t.sphi[1]);
        let p3 = p2 + h[2] * Vector2::new(t.cphi[2], t.sphi[2]);
        [p0, p1, p2, p3]
    }

    /// Tip (end of link 3) position, m.
    pub fn fk(&self, q: &Vector3<f64>) -> Vector2<f64> {
        self.joint_positions(q)[3]
    }

    /// Absolute hand angle q1 + q2 + q3, rad.
    pub fn hand_angle(&self, q: &Vector3<f64>) -> f64 {
        q[0] + q[1] + q[2]
    }

    /// Tip-position Jacobian ∂fk/∂q (2×3), m/rad.
    pub fn jacobian(&self, q: &Vector3<f64>) -> Matrix2x3<f64> {
        let t = Arm3Trig::new(q);
        let h = &self.params.h_m;
        let (x3, y3) = (-h[2] * t.sphi[2], h[2] * t.cphi[2]);
        let (x2, y2) = (x3 - h[1] * t.sphi[1], y3 + h[1] * t.cphi[1]);
        let (x1, y1) = (x2 - h[0] * t.sphi[0], y2 + h[0] * t.cphi[0]);
        Matrix2x3::new(x1, x2, x3, y1, y2, y3)
    }

    /// J̇(q, q̇) q̇ = −Σ h_k e(φk) φ̇k², the velocity-product part of the tip acceleration, m/s².
    pub fn jacobian_dot_qd(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector2<f64> {
        let t = Arm3Trig::new(q);
        let h = &self.params.h_m;
        let p = [qd[0], qd[0] + qd[1], qd[0] + qd[1] + qd[2]];
        let mut a = Vector2::zeros();
        for k in 0..3 {
            a -= h[k] * p[k] * p[k] * Vector2::new(t.cphi[k], t.sphi[k]);
        }
        a
    }

    /// The augmented 3×3 Jacobian of (tip x, tip y, hand angle) with respect to q.
    pub fn task_jacobian(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        let j = self.jacobian(q);
        Matrix3::new(
            j[(0, 0)],
            j[(0, 1)],
            j[(0, 2)],
            j[(1, 0)],
            j[(1, 1)],
            j[(1, 2)],
            1.0,
            1.0,
            1.0,
        )
    }

    /// Inverse kinematics for a tip position and absolute hand angle; the elbow branch and the
    /// 2π offsets are chosen closest to `branch_hint` (e.g. (−0.88, 1.34, 0.33)).
    pub fn ik(
        &self,
        tip: Vector2<f64>,
        hand_angle: f64,
        branch_hint: &Vector3<f64>,
    ) -> Result<Vector3<f64>, KinematicsError> {
        if !(tip.iter().all(|v| v.is_finite())
            && hand_angle.is_finite()
            && branch_hint.iter().all(|v| v.is_finite()))
        {
            return Err(KinematicsError::NonFinite);
        }
        let [h1, h2, h3] = self.params.h_m;
        let wrist = tip - h3 * Vector2::new(hand_angle.cos(), hand_angle.sin());
        let r2 = wrist.norm_squared();
        let r = r2.sqrt();
        let (min_m, max_m) = ((h1 - h2).abs(), h1 + h2);
        let cos_q2 = (r2 - h1 * h1 - h2 * h2) / (2.0 * h1 * h2);
        if !(-1.0 - 1e-12..=1.0 + 1e-12).contains(&cos_q2) {
            return Err(KinematicsError::Unreachable {
                distance_m: r,
                min_m,
                max_m,
            });
        }
        let q2_abs = cos_q2.clamp(-1.0, 1.0).acos();
        let q2_hint = wrap_near(branch_hint[1], 0.0);
        let q2 = if q2_hint >= 0.0 { q2_abs } else { -q2_abs };
        let q1 = wrist.y.atan2(wrist.x) - (h2 * q2.sin()).atan2(h1 + h2 * q2.cos());
        let q1 = wrap_near(q1, branch_hint[0]);
        let q2 = wrap_near(q2, branch_hint[1]);
        let q3 = wrap_near(hand_angle - q1 - q2, branch_hint[2]);
        Ok(Vector3::new(q1, q2, q3))
    }

    /// Joint rates for a tip velocity (m/s) and hand angular rate (rad/s).
    pub fn ik_rates(
        &self,
        q: &Vector3<f64>,
        tip_vel: Vector2<f64>,
        hand_rate: f64,
    ) -> Result<Vector3<f64>, KinematicsError> {
        Ok(self.task_jacobian_inverse(q)? * Vector3::new(tip_vel.x, tip_vel.y, hand_rate))
    }

    /// Joint accelerations for a tip acceleration (m/s²) and hand angular acceleration (rad/s²).
    pub fn ik_accels(
        &self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        tip_acc: Vector2<f64>,
        hand_acc: f64,
    ) -> Result<Vector3<f64>, KinematicsError> {
        let a = tip_acc - self.jacobian_dot_qd(q, qd);
        Ok(self.task_jacobian_inverse(q)? * Vector3::new(a.x, a.y, hand_acc))
    }

    /// The inverse of [`Arm3::task_jacobian`]; `Singular` where it has none.
    fn task_jacobian_inverse(&self, q: &Vector3<f64>) -> Result<Matrix3<f64>, KinematicsError> {
        self.task_jacobian(q)
            .try_inverse()
            .ok_or(KinematicsError::Singular)
    }
}

/// `angle + 2πk` closest to `reference`.
fn wrap_near(angle: f64, reference: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    angle - ((angle - reference) / tau).round() * tau
}

impl Manipulator<3> for Arm3 {
    fn mass_matrix(&self, q: &Vector3<f64>) -> Matrix3<f64> {
        self.mass_matrix_trig(&Arm3Trig::new(q))
    }

    fn coriolis(&self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Matrix3<f64> {
        let t = Arm3Trig::new(q);
        let (s12, s13, s23) = self.s_terms(&t);
        let p = Vector3::new(qd[0], qd[0] + qd[1], qd[0] + qd[1] + qd[2]);
        // C_abs = S diag(φ̇), S antisymmetric
        let c_abs = Matrix3::new(
            0.0,
            s12 * p[1],
            s13 * p[2],
            -s12 * p[0],
            0.0,
            s23 * p[2],
            -s13 * p[0],
            -s23 * p[1],
            0.0,
        );
        let tm = Matrix3::new(1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0);
        tm.transpose() * c_abs * tm
    }

    fn gravity(&self, q: &Vector3<f64>) -> Vector3<f64> {
        self.gravity_trig(&Arm3Trig::new(q))
    }

    fn damping(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::from(self.params.damping_nms))
    }
}

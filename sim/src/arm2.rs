//! The 2-DOF arm with friction of seed 002 (MODELS.md B): M, Christoffel C, D, g, the
//! asymmetric Coulomb friction, and the Karnopp stick model the plant uses for sgn(0).
//!
//! Angles are measured from the (downward) vertical: `g(q) = [θ4 sin q1 + θ5 sin(q1+q2),
//! θ5 sin(q1+q2)]`, i.e. `V = −θ4 cos q1 − θ5 cos(q1+q2)`, minimum at q = 0.
//!
//! **Paper error.** The seed prints `C = [[−2θ2 s2 q̇2, −θ2 s2 q̇2], [θ2 s2 q̇1, 0]]`. Its
//! product `C q̇` is right, but `Ṁ − 2C` is not skew-symmetric with it, and the paper's
//! stability proof needs that property. This module uses the Christoffel factorisation
//! `C = [[−θ2 s2 q̇2, −θ2 s2 (q̇1+q̇2)], [θ2 s2 q̇1, 0]]`; [`Arm2::coriolis_paper`] keeps the
//! printed one for comparison.

use crate::model::Manipulator;
use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// Parameters θ1..θ9 of seed 002 (SI units; θ1..θ3 kg·m², θ4, θ5 N·m, θ6, θ7 N·m·s/rad,
/// Coulomb levels N·m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm2Params {
    /// θ1..θ7.
    pub theta: [f64; 7],
    /// θ8 when q̇1 > 0, N·m.
    pub fc1_pos_nm: f64,
    /// θ8 when q̇1 < 0 (magnitude), N·m.
    pub fc1_neg_nm: f64,
    /// θ9, N·m.
    pub fc2_nm: f64,
}

impl Arm2Params {
    /// The paper's values (MODELS.md B).
    pub fn paper() -> Self {
        Self {
            theta: [2.351, 0.084, 0.102, 38.465, 1.825, 2.288, 0.175],
            fc1_pos_nm: 7.170,
            fc1_neg_nm: 8.049,
            fc2_nm: 1.724,
        }
    }

    /// The paper's arm with viscous and Coulomb friction removed (for energy checks).
    pub fn frictionless() -> Self {
        let mut p = Self::paper();
        p.theta[5] = 0.0;
        p.theta[6] = 0.0;
        p.fc1_pos_nm = 0.0;
        p.fc1_neg_nm = 0.0;
        p.fc2_nm = 0.0;
        p
    }

    /// Checks finiteness, positive definiteness of M for all q and non-negative friction.
    pub fn validate(&self) -> Result<(), crate::params::ParamError> {
        let t = &self.theta;
        if t.iter()
            .chain([&self.fc1_pos_nm, &self.fc1_neg_nm, &self.fc2_nm])
            .any(|v| !v.is_finite())
        {
            return Err(crate::params::ParamError::new(
                "arm2",
                "parameter is not finite",
            ));
        }
        // M22 = θ3 > 0 and det = θ1θ3 − θ3² − θ2² cos² q2 ≥ θ1θ3 − θ3² − θ2² > 0
        if !(t[2] > 0.0 && t[0] * t[2] - t[2] * t[2] - t[1] * t[1] > 0.0) {
            return Err(crate::params::ParamError::new(
                "arm2",
                "inertia parameters do not give a positive-definite M",
            ));
        }
        if t[5] < 0.0 || t[6] < 0.0 || self.fc1_pos_nm < 0.0 || self.fc1_neg_nm < 0.0 {
            return Err(crate::params::ParamError::new(
                "arm2",
                "friction must be >= 0",
            ));
        }
        if self.fc2_nm < 0.0 {
            return Err(crate::params::ParamError::new(
                "arm2",
                "friction must be >= 0",
            ));
        }
        Ok(())
    }
}

/// Karnopp stick–slip model used by the plant for sgn(0).
///
/// Outside the velocity band `|q̇i| > band_radps` friction is kinetic Coulomb,
/// `θ8± sgn q̇1`, `θ9 sgn q̇2`. Inside the band the joint is "stuck": friction cancels the net
/// applied torque on that joint, `τi − (C q̇ + D q̇ + g)i`, plus a braking term
/// `Mii q̇i / stick_time_s` that pulls the residual velocity to zero, but never more than the
/// static level (θ8+ against positive break-away, θ8− against negative, θ9 for joint 2).
/// When the net torque exceeds the static level the joint breaks away. The per-joint test
/// ignores inertial coupling through M12, so a stuck joint may creep slightly while the
/// other accelerates; the band keeps this below `band_radps`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StickModel {
    /// Velocity band, rad/s (must exceed the velocity change of one RK4 substep under
    /// full Coulomb deceleration: 1.724 N·m / 0.1 kg·m² · 0.25 ms ≈ 4e-3 rad/s).
    pub band_radps: f64,
    /// Time constant of the velocity braking inside the band, s (≫ RK4 substep).
    pub stick_time_s: f64,
}

impl Default for StickModel {
    fn default() -> Self {
        Self {
            band_radps: 0.01,
            stick_time_s: 0.005,
        }
    }
}

/// The 2-link arm model.
#[derive(Clone, Debug, PartialEq)]
pub struct Arm2 {
    /// The identified parameters θ1..θ9 (inertia, gravity, viscous and Coulomb friction);
    /// the model reads them at every call, so changes take effect at once.
    pub params: Arm2Params,
}

impl Arm2 {
    /// The model of an arm with `params`; not validated here (see
    /// [`Arm2Params::validate`]).
    pub fn new(params: Arm2Params) -> Self {
        Self { params }
    }

    /// The paper's arm.
    pub fn paper() -> Self {
        Self::new(Arm2Params::paper())
    }

    /// M(q) from cos q2.
    #[inline]
    pub fn mass_matrix_c2(&self, c2: f64) -> Matrix2<f64> {
        let t = &self.params.theta;
        let m12 = t[2] + t[1] * c2;
        Matrix2::new(t[0] + 2.0 * t[1] * c2, m12, m12, t[2])
    }

    /// C q̇ from sin q2 (Christoffel and printed C agree on this product).
    #[inline]
    pub fn coriolis_times_qd_s2(&self, s2: f64, qd: &Vector2<f64>) -> Vector2<f64> {
        let b = self.params.theta[1] * s2;
        Vector2::new(-b * qd[1] * (2.0 * qd[0] + qd[1]), b * qd[0] * qd[0])
    }

    /// g(q) from sin q1 and sin(q1+q2).
    #[inline]
    pub fn gravity_s(&self, s1: f64, s12: f64) -> Vector2<f64> {
        let t = &self.params.theta;
        Vector2::new(t[3] * s1 + t[4] * s12, t[4] * s12)
    }

    /// D q̇, N·m.
    #[inline]
    pub fn damping_times_qd(&self, qd: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.params.theta[5] * qd[0], self.params.theta[6] * qd[1])
    }

    /// The C matrix as printed in the seed (not Christoffel; for comparison only).
    pub fn coriolis_paper(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> Matrix2<f64> {
        let b = self.params.theta[1] * q[1].sin();
        Matrix2::new(-2.0 * b * qd[1], -b * qd[1], b * qd[0], 0.0)
    }

    /// Friction torque `f_c` (on the left-hand side of `M q̈ + C q̇ + D q̇ + g + f_c = τ`) under
    /// the Karnopp stick model; `tau_net_nm = τ − C q̇ − D q̇ − g`, `m_diag` = (M11, M22).
    #[inline]
    pub fn friction_karnopp(
        &self,
        qd: &Vector2<f64>,
        tau_net_nm: &Vector2<f64>,
        m_diag: (f64, f64),
        stick: &StickModel,
    ) -> Vector2<f64> {
        let p = &self.params;
        let inv_stick_time = 1.0 / stick.stick_time_s;
        let one = |v: f64, net: f64, mii: f64, fs_pos: f64, fs_neg: f64| -> f64 {
            if v > stick.band_radps {
                fs_pos
            } else if v < -stick.band_radps {
                -fs_neg
            } else {
                let want = net + mii * v * inv_stick_time;
                // max/min, not clamp: never panics on odd (unvalidated) levels
                want.max(-fs_neg).min(fs_pos)
            }
        };
        Vector2::new(
            one(qd[0], tau_net_nm[0], m_diag.0, p.fc1_pos_nm, p.fc1_neg_nm),
            one(qd[1], tau_net_nm[1], m_diag.1, p.fc2_nm, p.fc2_nm),
        )
    }

    /// Forward dynamics with optional Karnopp friction, rad/s². `None` if M is singular.
    #[inline]
    pub fn forward_dynamics(
        &self,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        tau_nm: &Vector2<f64>,
        stick: Option<&StickModel>,
    ) -> Option<Vector2<f64>> {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        self.forward_dynamics_sc(s1, c1, s2, c2, qd, tau_nm, stick)
    }

    /// Forward dynamics from the sines and cosines of q1 and q2.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn forward_dynamics_sc(
        &self,
        s1: f64,
        c1: f64,
        s2: f64,
        c2: f64,
        qd: &Vector2<f64>,
        tau_nm: &Vector2<f64>,
        stick: Option<&StickModel>,
    ) -> Option<Vector2<f64>> {
        let s12 = s1 * c2 + c1 * s2;
        let m = self.mass_matrix_c2(c2);
        let mut net = tau_nm
            - self.coriolis_times_qd_s2(s2, qd)
            - self.damping_times_qd(qd)
            - self.gravity_s(s1, s12);
        if let Some(st) = stick {
            net -= self.friction_karnopp(qd, &net, (m[(0, 0)], m[(1, 1)]), st);
        }
        crate::linalg::solve2(&m, &net)
    }

    /// Inverse dynamics without Coulomb friction: M q̈ + C q̇ + D q̇ + g, N·m.
    pub fn inverse_dynamics(
        &self,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        qdd: &Vector2<f64>,
    ) -> Vector2<f64> {
        let (s2, c2) = q[1].sin_cos();
        self.mass_matrix_c2(c2) * qdd
            + self.coriolis_times_qd_s2(s2, qd)
            + self.damping_times_qd(qd)
            + self.gravity_s(q[0].sin(), (q[0] + q[1]).sin())
    }

    /// Potential energy `−θ4 cos q1 − θ5 cos(q1+q2)`, J.
    pub fn potential_energy(&self, q: &Vector2<f64>) -> f64 {
        let t = &self.params.theta;
        -t[3] * q[0].cos() - t[4] * (q[0] + q[1]).cos()
    }

    /// Total mechanical energy ½ q̇ᵀ M q̇ + V, J.
    pub fn energy(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q) * qd)) + self.potential_energy(q)
    }
}

impl Manipulator<2> for Arm2 {
    fn mass_matrix(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        self.mass_matrix_c2(q[1].cos())
    }

    fn coriolis(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> Matrix2<f64> {
        let b = self.params.theta[1] * q[1].sin();
        Matrix2::new(-b * qd[1], -b * (qd[0] + qd[1]), b * qd[0], 0.0)
    }

    fn gravity(&self, q: &Vector2<f64>) -> Vector2<f64> {
        self.gravity_s(q[0].sin(), (q[0] + q[1]).sin())
    }

    fn damping(&self) -> Matrix2<f64> {
        Matrix2::new(self.params.theta[5], 0.0, 0.0, self.params.theta[6])
    }
}

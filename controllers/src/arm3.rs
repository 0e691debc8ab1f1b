//! Laws for the 3-DOF arm of seed 000 (MODELS.md A), generic over any `Manipulator<N>` model:
//! plain PD (U3), PD + desired gravity (Takegaki–Arimoto, U1/U2), partial computed torque (PCT,
//! eq. 28), PCT + acceleration feedback (eq. 29) realised in the actuator's inner loop, full PCT
//! with the (∂T/∂y)* term, computed torque, and the naive sampled acceleration feedback (kept only
//! to show that it diverges).
//!
//! Errors are e = q − q*, ė = q̇ − q̇*. Gains are matrices (diagonal in the paper's runs).
//!
//! **The (∂T/∂y)* term.** With y = q − q* and T = ½ q̇ᵀM(q)q̇, the paper's (∂T/∂y)*ᵀ is ∂T/∂q
//! evaluated at the desired state: (∂T/∂q)ᵢ = ½ q̇ᵀ (∂M/∂qᵢ) q̇. For the Christoffel factorisation
//! Ṁ = C + Cᵀ and C q̇ = Ṁ q̇ − (∂T/∂q)ᵀ, hence (∂T/∂q)ᵀ = C(q, q̇)ᵀ q̇ exactly; [`PctFull`] adds
//! C(q*, q̇*)ᵀ q̇* (the sign printed in eq. 27). The paper's other neglected term
//! [Ȧ q̇* − 2(∂T/∂q)ᵀ] is not implemented. On run U the term makes tracking worse (max error
//! 0.021 rad against PCT's 0.0094; 0.0115 with the opposite sign): dropping it, as eq. 28
//! does, is right.

use crate::law::{Command, Law, Reference, State};
use nalgebra::{SMatrix, SVector};
use spine_sim::Manipulator;

type Mat<const N: usize> = SMatrix<f64, N, N>;
type Vect<const N: usize> = SVector<f64, N>;

/// Plain PD, no model: u = −K2 e − K3 q̇ (run U3: "loses control").
#[derive(Clone, Debug)]
pub struct PdPlain<const N: usize> {
    /// Position gain K2 on e, N·m/rad.
    pub k2: Mat<N>,
    /// Velocity gain K3 on q̇, N·m·s/rad.
    pub k3: Mat<N>,
}

impl<const N: usize> Law<N> for PdPlain<N> {
    fn name(&self) -> &'static str {
        "pd"
    }
    fn step(&mut self, x: &State<N>, r: &Reference<N>, _dt_s: f64) -> Command<N> {
        Command::Torque(-self.k2 * (x.q - r.q) - self.k3 * x.qd)
    }
}

/// PD + desired gravity (Takegaki–Arimoto): u = g(q*) − K2 e − K3 q̇ (runs U1, U2).
#[derive(Clone, Debug)]
pub struct PdGravity<M, const N: usize> {
    /// The arm model that gives g(q*).
    pub model: M,
    /// Position gain K2 on e, N·m/rad.
    pub k2: Mat<N>,
    /// Velocity gain K3 on q̇, N·m·s/rad.
    pub k3: Mat<N>,
}

impl<M: Manipulator<N> + Send, const N: usize> Law<N> for PdGravity<M, N> {
    fn name(&self) -> &'static str {
        "pd_gravity"
    }
    fn step(&mut self, x: &State<N>, r: &Reference<N>, _dt_s: f64) -> Command<N> {
        Command::Torque(self.model.gravity(&r.q) - self.k2 * (x.q - r.q) - self.k3 * x.qd)
    }
}

/// Partial computed torque, eq. 28: u = g(q*) − K2 e − K3 ė (runs U4, U5, A1).
#[derive(Clone, Debug)]
pub struct Pct<M, const N: usize> {
    /// The arm model that gives g(q*).
    pub model: M,
    /// Position gain K2 on e, N·m/rad.
    pub k2: Mat<N>,
    /// Velocity gain K3 on ė, N·m·s/rad.
    pub k3: Mat<N>,
}

impl<M: Manipulator<N> + Send, const N: usize> Law<N> for Pct<M, N> {
    fn name(&self) -> &'static str {
        "pct"
    }
    fn step(&mut self, x: &State<N>, r: &Reference<N>, _dt_s: f64) -> Command<N> {
        Command::Torque(self.model.gravity(&r.q) - self.k2 * (x.q - r.q) - self.k3 * (x.qd - r.qd))
    }
}

/// PCT + acceleration feedback, eq. 29, realised where a servo amplifier would: the command is
/// an inner acceleration loop carrying u0 = g(q*) − K2 e − K3 ė (or without g(q*) when
/// `gravity` is false, run A3), K4 and q̈*; the actuator then solves
/// (M + K4) q̈ = u0 + K4 q̈* − C q̇ − g (runs A2, A3, A4).
#[derive(Clone, Debug)]
pub struct PctAcc<M, const N: usize> {
    /// The arm model that gives g(q*).
    pub model: M,
    /// Position gain K2 on e, N·m/rad.
    pub k2: Mat<N>,
    /// Velocity gain K3 on ė, N·m·s/rad.
    pub k3: Mat<N>,
    /// Diagonal of K4, kg·m².
    pub k4: Vect<N>,
    /// Whether u0 includes g(q*) (false: run A3).
    pub gravity: bool,
}

impl<M: Manipulator<N> + Send, const N: usize> Law<N> for PctAcc<M, N> {
    fn name(&self) -> &'static str {
        if self.gravity {
            "pct_acc"
        } else {
            "pct_acc_nog"
        }
    }
    fn step(&mut self, x: &State<N>, r: &Reference<N>, _dt_s: f64) -> Command<N> {
        let mut u0 = -self.k2 * (x.q - r.q) - self.k3 * (x.qd - r.qd);
        if self.gravity {
            u0 += self.model.gravity(&r.q);
        }
        Command::AccelLoop {
            u0_nm: u0,
            k4: self.k4,
            qdd_ref: r.qdd,
        }
    }
}

/// The naive sampled form of eq. 29: u = g(q*) − K2 e − K3 ė − K4 (q̈_meas − q̈*), with the
/// measured acceleration of the previous sample. Unstable whenever K4 exceeds the joint's
/// effective inertia (M33 ≈ 0.28 ≪ K4₃₃ = 10); kept only for the test that shows it.
#[derive(Clone, Debug)]
pub struct PctAccNaive<M, const N: usize> {
    /// The arm model that gives g(q*).
    pub model: M,
    /// Position gain K2 on e, N·m/rad.
    pub k2: Mat<N>,
    /// Velocity gain K3 on ė, N·m·s/rad.
    pub k3: Mat<N>,
    /// Acceleration gain K4 on q̈_meas − q̈*, kg·m².
    pub k4: Mat<N>,
}

impl<M: Manipulator<N> + Send, const N: usize> Law<N> for PctAccNaive<M, N> {
    fn name(&self) -> &'static str {
        "pct_acc_naive"
    }
    fn step(&mut self, x: &State<N>, r: &Reference<N>, _dt_s: f64) -> Command<N> {
        Command::Torque(
            self.model.gravity(&r.q)
                - self.k2 * (x.q - r.q)
                - self.k3 * (x.qd - r.qd)
                - self.k4 * (x.qdd - r.qdd),
        )
    }
}

/// Full PCT (eq. 27 without the K4 term): PCT plus (∂T/∂y)*ᵀ = C(q*, q̇*)ᵀ q̇* (see module doc).
#[derive(Clone, Debug)]
pub struct PctFull<M, const N: usize> {
    /// The arm model that gives g(q*) and C(q*, q̇*).
    pub model: M,
    /// Position gain K2 on e, N·m/rad.
    pub k2: Mat<N>,
    /// Velocity gain K3 on ė, N·m·s/rad.
    pub k3: Mat<N>,
}

impl<M: Manipulator<N> + Send, const N: usize> Law<N> for PctFull<M, N> {
    fn name(&self) -> &'static str {
        "pct_full"
    }
    fn step(&mut self, x: &State<N>, r: &Reference<N>, _dt_s: f64) -> Command<N> {
        let dtdq = self.model.coriolis(&r.q, &r.qd).transpose() * r.qd;
        Command::Torque(
            dtdq + self.model.gravity(&r.q) - self.k2 * (x.q - r.q) - self.k3 * (x.qd - r.qd),
        )
    }
}

/// Computed torque: u = M(q)(q̈* − Kp e − Kd ė) + C(q, q̇) q̇ + D q̇ + g(q).
#[derive(Clone, Debug)]
pub struct ComputedTorque<M, const N: usize> {
    /// The arm model that gives M, C, D and g at the measured state.
    pub model: M,
    /// Position gain Kp on e, 1/s².
    pub kp: Mat<N>,
    /// Velocity gain Kd on ė, 1/s.
    pub kd: Mat<N>,
}

impl<M: Manipulator<N> + Send, const N: usize> Law<N> for ComputedTorque<M, N> {
    fn name(&self) -> &'static str {
        "ct"
    }
    fn step(&mut self, x: &State<N>, r: &Reference<N>, _dt_s: f64) -> Command<N> {
        let v = r.qdd - self.kp * (x.q - r.q) - self.kd * (x.qd - r.qd);
        Command::Torque(
            self.model.mass_matrix(&x.q) * v
                + self.model.coriolis(&x.q, &x.qd) * x.qd
                + self.model.damping() * x.qd
                + self.model.gravity(&x.q),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use spine_sim::arm3::Arm3;

    #[test]
    fn dtdq_identity_matches_finite_difference() {
        // (∂T/∂q)ᵀ = Cᵀq̇ for the Christoffel C, checked against a central difference of T.
        let arm = Arm3::paper();
        let q = Vector3::new(-0.7, 1.1, 0.4);
        let qd = Vector3::new(0.3, -0.8, 0.6);
        let exact = arm.coriolis(&q, &qd).transpose() * qd;
        for i in 0..3 {
            let h = 1e-6;
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let t = |qq: &Vector3<f64>| 0.5 * (qd.transpose() * arm.mass_matrix(qq) * qd)[0];
            let fd = (t(&qp) - t(&qm)) / (2.0 * h);
            assert!(
                (fd - exact[i]).abs() < 1e-7,
                "joint {i}: {fd} vs {}",
                exact[i]
            );
        }
    }

    #[test]
    fn pct_at_setpoint_is_gravity_and_pd_sign_is_restoring() {
        let arm = Arm3::paper();
        let k = Matrix3::from_diagonal(&Vector3::new(230.0, 150.0, 40.0));
        let mut law = Pct {
            model: arm.clone(),
            k2: k,
            k3: Matrix3::identity() * 10.0,
        };
        let q = Vector3::from(spine_sim::arm3::Q_U);
        let r = Reference::hold(q);
        let u = law.step(&State::new(q, Vector3::zeros()), &r, 1e-3);
        assert_eq!(u, Command::Torque(arm.gravity(&q)));
        let u2 = law.step(
            &State::new(q + Vector3::new(0.01, 0.0, 0.0), Vector3::zeros()),
            &r,
            1e-3,
        );
        let t2 = u2.torque().unwrap();
        assert!(t2[0] < arm.gravity(&q)[0]);
    }

    #[test]
    fn computed_torque_inverts_dynamics() {
        let arm = Arm3::paper();
        let mut law = ComputedTorque {
            model: arm.clone(),
            kp: Matrix3::identity() * 100.0,
            kd: Matrix3::identity() * 20.0,
        };
        let q = Vector3::new(-0.5, 1.0, 0.2);
        let qd = Vector3::new(0.2, -0.1, 0.4);
        let qdd = Vector3::new(1.0, -2.0, 0.5);
        let u = law.step(&State::new(q, qd), &Reference::new(q, qd, qdd), 1e-3);
        let tau = u.torque().unwrap();
        let m = arm.mass_matrix(&q);
        let acc = m.try_inverse().unwrap()
            * (tau - arm.coriolis(&q, &qd) * qd - arm.damping() * qd - arm.gravity(&q));
        assert!((acc - qdd).norm() < 1e-9);
    }
}

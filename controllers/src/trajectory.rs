//! Desired trajectories (the "brain"'s planning): the arm3 straight-line task of seed 000, the
//! arm2 sinusoids of seed 002, and the balancer's stand / drive / turn setpoint profiles.
//!
//! arm3: the tip moves from (0.8, 0) to (0, 0.8) with the hand's absolute angle fixed at π/4.
//! q* comes from IK on the branch through (−0.88, 1.34, 0.33) (each sample's hint is the previous
//! solution), q̇* = Jt⁻¹ [ṗ; 0] and q̈* = Jt⁻¹ ([p̈; 0] − [J̇q̇*; 0]) exactly, with the 3×3 task
//! Jacobian Jt = [J_pos; 1 1 1]. After the path ends, the setpoint holds the end point.

use crate::law::Reference;
use nalgebra::{SVector, Vector2, Vector3, Vector4};
use spine_sim::arm3::{Arm3, KinematicsError, Q_U};

/// The two timing cases of seed 000.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineCase {
    /// Uniform speed 0.2√2 m/s: the whole path in 4 s (the tip starts already moving).
    Uniform,
    /// Uniform acceleration from rest: the whole path in 1 s.
    Accelerating,
}

impl LineCase {
    /// Duration of the path, s.
    pub fn duration_s(&self) -> f64 {
        match self {
            LineCase::Uniform => 4.0,
            LineCase::Accelerating => 1.0,
        }
    }
}

/// The arm3 straight-line task.
#[derive(Clone, Debug)]
pub struct Arm3Line {
    /// The arm whose inverse kinematics turn the tip path into joint setpoints.
    pub arm: Arm3,
    /// The timing along the path.
    pub case: LineCase,
    /// Where the tip starts, m.
    pub start_m: Vector2<f64>,
    /// Where the tip ends, m.
    pub end_m: Vector2<f64>,
    /// The hand's absolute angle q1 + q2 + q3, held all along, rad.
    pub hand_angle_rad: f64,
    hint: Vector3<f64>,
}

impl Arm3Line {
    /// The paper's task on the paper's arm.
    pub fn paper(case: LineCase) -> Self {
        Self {
            arm: Arm3::paper(),
            case,
            start_m: Vector2::new(0.8, 0.0),
            end_m: Vector2::new(0.0, 0.8),
            hand_angle_rad: std::f64::consts::FRAC_PI_4,
            hint: Vector3::from(Q_U),
        }
    }

    /// Path length s (m), speed ṡ (m/s), acceleration s̈ (m/s²) at time t.
    pub fn path(&self, t_s: f64) -> (f64, f64, f64) {
        let len = (self.end_m - self.start_m).norm();
        let tf = self.case.duration_s();
        let t = t_s.clamp(0.0, tf);
        let moving = t_s < tf;
        match self.case {
            LineCase::Uniform => {
                let v = len / tf;
                (v * t, if moving { v } else { 0.0 }, 0.0)
            }
            LineCase::Accelerating => {
                let a = 2.0 * len / (tf * tf);
                (
                    0.5 * a * t * t,
                    if moving { a * t } else { 0.0 },
                    if moving { a } else { 0.0 },
                )
            }
        }
    }

    /// Tip position, velocity and acceleration at t.
    pub fn tip(&self, t_s: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let dir = (self.end_m - self.start_m).normalize();
        let (s, sd, sdd) = self.path(t_s);
        (self.start_m + dir * s, dir * sd, dir * sdd)
    }

    /// The joint reference at t (updates the IK branch hint, so call with increasing t).
    pub fn at(&mut self, t_s: f64) -> Result<Reference<3>, KinematicsError> {
        let (p, v, a) = self.tip(t_s);
        let q = self.arm.ik(p, self.hand_angle_rad, &self.hint)?;
        self.hint = q;
        let qd = self.arm.ik_rates(&q, v, 0.0)?;
        let qdd = self.arm.ik_accels(&q, &qd, a, 0.0)?;
        Ok(Reference::new(q, qd, qdd))
    }
}

/// The arm2 desired trajectory of seed 002 with analytic derivatives:
/// qd(t) = (1.5 sin 2t · f(t), sin 3t · f(t)), f(t) = 1 − e^(−0.05 t³).
pub fn arm2_reference(t_s: f64) -> Reference<2> {
    let t = t_s;
    let e = (-0.05 * t * t * t).exp();
    let f = 1.0 - e;
    let fd = 0.15 * t * t * e;
    let fdd = e * (0.3 * t - 0.0225 * t.powi(4));
    let comp = |amp: f64, w: f64| {
        let (s, c) = (w * t).sin_cos();
        (
            amp * s * f,
            amp * (w * c * f + s * fd),
            amp * (-w * w * s * f + 2.0 * w * c * fd + s * fdd),
        )
    };
    let (a, ad, add) = comp(1.5, 2.0);
    let (b, bd, bdd) = comp(1.0, 3.0);
    Reference::new(
        SVector::from([a, b]),
        SVector::from([ad, bd]),
        SVector::from([add, bdd]),
    )
}

/// A rest-to-rest trapezoidal (or triangular) motion profile over a signed distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trapezoid {
    /// Signed distance to travel (m, or rad for a turn).
    pub distance: f64,
    /// Cruise speed limit, > 0 (m/s, or rad/s).
    pub v_max: f64,
    /// Acceleration (and deceleration) limit, > 0 (m/s², or rad/s²).
    pub a_max: f64,
}

impl Trapezoid {
    /// Total duration, s (0 for a zero distance or bad limits).
    pub fn duration_s(&self) -> f64 {
        let d = self.distance.abs();
        if d == 0.0 || !(self.v_max > 0.0 && self.a_max > 0.0) {
            return 0.0;
        }
        let t_acc = self.v_max / self.a_max;
        if d <= self.v_max * t_acc {
            2.0 * (d / self.a_max).sqrt()
        } else {
            2.0 * t_acc + (d - self.v_max * t_acc) / self.v_max
        }
    }

    /// (position, velocity, acceleration) at time t since the start.
    pub fn at(&self, t_s: f64) -> (f64, f64, f64) {
        let d = self.distance.abs();
        let sign = self.distance.signum();
        let tf = self.duration_s();
        if tf == 0.0 || t_s <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        if t_s >= tf {
            return (self.distance, 0.0, 0.0);
        }
        let a = self.a_max;
        let v_peak = (a * d).sqrt().min(self.v_max);
        let t_acc = v_peak / a;
        let (p, v, acc) = if t_s < t_acc {
            (0.5 * a * t_s * t_s, a * t_s, a)
        } else if t_s < tf - t_acc {
            (
                0.5 * a * t_acc * t_acc + v_peak * (t_s - t_acc),
                v_peak,
                0.0,
            )
        } else {
            let tr = tf - t_s;
            (d - 0.5 * a * tr * tr, a * tr, -a)
        };
        (sign * p, sign * v, sign * acc)
    }
}

/// Balancer setpoint profiles (joint order x, θ1, θ2, ψ); tilts stay 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BalancerProfile {
    /// Stand still at (x, ψ).
    Stand {
        /// Axle position, m.
        x_m: f64,
        /// Heading, rad.
        psi_rad: f64,
    },
    /// Drive forward by a distance from x0 along a trapezoid.
    Drive {
        /// Axle position at the start, m.
        x0_m: f64,
        /// Heading, held, rad.
        psi_rad: f64,
        /// The motion along x (distance in m).
        profile: Trapezoid,
    },
    /// Turn in place by an angle from ψ0 along a trapezoid.
    Turn {
        /// Axle position, held, m.
        x_m: f64,
        /// Heading at the start, rad.
        psi0_rad: f64,
        /// The motion in ψ (distance in rad).
        profile: Trapezoid,
    },
}

impl BalancerProfile {
    /// Setpoint at time t since the profile started.
    pub fn at(&self, t_s: f64) -> Reference<4> {
        match *self {
            BalancerProfile::Stand { x_m, psi_rad } => {
                Reference::hold(Vector4::new(x_m, 0.0, 0.0, psi_rad))
            }
            BalancerProfile::Drive {
                x0_m,
                psi_rad,
                profile,
            } => {
                let (p, v, a) = profile.at(t_s);
                Reference::new(
                    Vector4::new(x0_m + p, 0.0, 0.0, psi_rad),
                    Vector4::new(v, 0.0, 0.0, 0.0),
                    Vector4::new(a, 0.0, 0.0, 0.0),
                )
            }
            BalancerProfile::Turn {
                x_m,
                psi0_rad,
                profile,
            } => {
                let (p, v, a) = profile.at(t_s);
                Reference::new(
                    Vector4::new(x_m, 0.0, 0.0, psi0_rad + p),
                    Vector4::new(0.0, 0.0, 0.0, v),
                    Vector4::new(0.0, 0.0, 0.0, a),
                )
            }
        }
    }

    /// Duration, s (0 for Stand).
    pub fn duration_s(&self) -> f64 {
        match self {
            BalancerProfile::Stand { .. } => 0.0,
            BalancerProfile::Drive { profile, .. } | BalancerProfile::Turn { profile, .. } => {
                profile.duration_s()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arm3_line_starts_on_the_papers_branch_and_tracks_the_tip() {
        for case in [LineCase::Uniform, LineCase::Accelerating] {
            let mut line = Arm3Line::paper(case);
            let r0 = line.at(0.0).unwrap();
            assert!((r0.q - Vector3::from(Q_U)).norm() < 0.01, "{:?}", r0.q);
            let tf = case.duration_s();
            let dt = 1e-3;
            let mut prev = r0;
            for k in 1..=(tf / dt) as usize {
                let t = k as f64 * dt;
                let r = line.at(t).unwrap();
                let (p, v, _) = line.tip(t);
                assert!((line.arm.fk(&r.q) - p).norm() < 1e-9);
                assert!((r.q.sum() - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
                assert!((line.arm.jacobian(&r.q) * r.qd - v).norm() < 1e-9);
                // q̇*, q̈* are consistent with finite differences of q*, q̇* (inside the path).
                if t < tf - dt {
                    let fd = (r.q - prev.q) / dt;
                    let mid = (r.qd + prev.qd) / 2.0;
                    assert!((fd - mid).norm() < 1e-4, "t={t}");
                    let fdd = (r.qd - prev.qd) / dt;
                    let midd = (r.qdd + prev.qdd) / 2.0;
                    assert!((fdd - midd).norm() < 1e-3 * (1.0 + midd.norm()), "t={t}");
                }
                prev = r;
            }
            let (end, _, _) = line.tip(tf);
            assert!((end - Vector2::new(0.0, 0.8)).norm() < 1e-12);
        }
        // The uniform case's initial joint rates are the table's q̇(0) (MODELS.md A).
        let r = Arm3Line::paper(LineCase::Uniform).at(0.0).unwrap();
        assert!(
            (r.qd - Vector3::from(spine_sim::arm3::QD_U)).norm() < 0.02,
            "{:?}",
            r.qd
        );
    }

    #[test]
    fn arm2_reference_derivatives_are_consistent() {
        let h = 1e-5;
        for i in 0..200 {
            let t = i as f64 * 0.1 + 0.013;
            let r = arm2_reference(t);
            let rp = arm2_reference(t + h);
            let rm = arm2_reference(t - h);
            assert!(((rp.q - rm.q) / (2.0 * h) - r.qd).norm() < 1e-6);
            assert!(((rp.qd - rm.qd) / (2.0 * h) - r.qdd).norm() < 1e-5);
        }
        assert_eq!(arm2_reference(0.0).q, SVector::<f64, 2>::zeros());
    }

    #[test]
    fn trapezoid_reaches_distance_and_respects_limits() {
        for (d, v, a) in [(2.0, 0.5, 1.0), (0.1, 0.5, 1.0), (-1.5, 0.8, 0.4)] {
            let p = Trapezoid {
                distance: d,
                v_max: v,
                a_max: a,
            };
            let tf = p.duration_s();
            assert_eq!(p.at(tf + 1.0), (d, 0.0, 0.0));
            let mut x_prev = 0.0;
            for k in 0..=1000 {
                let t = tf * k as f64 / 1000.0;
                let (x, xd, xdd) = p.at(t);
                assert!(xd.abs() <= v + 1e-12 && xdd.abs() <= a + 1e-12);
                assert!((x - x_prev) * d.signum() >= -1e-12);
                x_prev = x;
            }
            assert!((p.at(tf).0 - d).abs() < 1e-12);
        }
    }
}

//! The balancer's law (seed 001, MODELS.md C): LQR state feedback on
//! z = [x, θ1, θ2, ẋ, θ̇1, θ̇2] about a setpoint z*, split into translation and rotation as the
//! paper does, u_L = u_lin + u_rot and u_R = u_lin − u_rot, with a heading PD loop for ψ.
//!
//! Joint order of the state and setpoint: ["x", "theta1", "theta2", "psi"].
//! - u_lin = ẍ*_ff − K (z − z*) (m/s², the paper's input u = ẍ); the feed-forward ẍ* is the
//!   setpoint's `qdd[0]` and is used only when `feedforward` is on.
//! - ψ̈_cmd = ψ̈* − kp_ψ (ψ − ψ*) − kd_ψ (ψ̇ − ψ̇*) and, with ψ̈ = (a_R − a_L)/W (ψ positive
//!   counter-clockwise, W the track width), u_rot = −(W/2) ψ̈_cmd.
//! - Each wheel acceleration is clipped to ±`max_accel_mps2` (∞ = no limit).

use crate::law::{Command, Law, Reference, State};
use nalgebra::{SMatrix, SVector};

/// LQR balance + heading PD.
#[derive(Clone, Debug)]
pub struct BalancerLqr {
    /// State-feedback gain, u = −K z.
    pub k: SMatrix<f64, 1, 6>,
    /// Heading stiffness, 1/s².
    pub heading_kp: f64,
    /// Heading damping, 1/s.
    pub heading_kd: f64,
    /// Track width W, m.
    pub track_width_m: f64,
    /// Per-wheel acceleration limit, m/s².
    pub max_accel_mps2: f64,
    /// Add ẍ* (the setpoint's `qdd[0]`) to u_lin.
    pub feedforward: bool,
}

impl BalancerLqr {
    /// The balance error z − z* from a 4-joint state and setpoint.
    pub fn error(x: &State<4>, r: &Reference<4>) -> SVector<f64, 6> {
        SVector::<f64, 6>::from_column_slice(&[
            x.q[0] - r.q[0],
            x.q[1] - r.q[1],
            x.q[2] - r.q[2],
            x.qd[0] - r.qd[0],
            x.qd[1] - r.qd[1],
            x.qd[2] - r.qd[2],
        ])
    }

    /// (u_lin, u_rot) before clipping, m/s².
    pub fn split(&self, x: &State<4>, r: &Reference<4>) -> (f64, f64) {
        let ff = if self.feedforward { r.qdd[0] } else { 0.0 };
        let u_lin = ff - (self.k * Self::error(x, r))[0];
        let psi_dd =
            r.qdd[3] - self.heading_kp * (x.q[3] - r.q[3]) - self.heading_kd * (x.qd[3] - r.qd[3]);
        let u_rot = -0.5 * self.track_width_m * psi_dd;
        (u_lin, u_rot)
    }
}

impl Law<4> for BalancerLqr {
    fn name(&self) -> &'static str {
        "lqr"
    }
    fn step(&mut self, x: &State<4>, r: &Reference<4>, _dt_s: f64) -> Command<4> {
        let (u_lin, u_rot) = self.split(x, r);
        let lim = self.max_accel_mps2;
        Command::WheelAccel {
            left_mps2: (u_lin + u_rot).clamp(-lim, lim),
            right_mps2: (u_lin - u_rot).clamp(-lim, lim),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector4;

    #[test]
    fn split_superposes_translation_and_turn() {
        let mut law = BalancerLqr {
            k: SMatrix::<f64, 1, 6>::from_row_slice(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            heading_kp: 4.0,
            heading_kd: 0.0,
            track_width_m: 0.36,
            max_accel_mps2: f64::INFINITY,
            feedforward: false,
        };
        // Behind the target by 1 m and 0.5 rad short of a CCW turn.
        let x = State::new(Vector4::zeros(), Vector4::zeros());
        let r = Reference::hold(Vector4::new(1.0, 0.0, 0.0, 0.5));
        let Command::WheelAccel {
            left_mps2,
            right_mps2,
        } = law.step(&x, &r, 1e-3)
        else {
            panic!("wrong command kind");
        };
        assert!((0.5 * (left_mps2 + right_mps2) - 1.0).abs() < 1e-12);
        // CCW turn: right wheel faster, ψ̈ = (a_R − a_L)/W = kp·0.5.
        assert!(((right_mps2 - left_mps2) / 0.36 - 2.0).abs() < 1e-12);
    }
}

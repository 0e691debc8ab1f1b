//! DC servo motor with gearbox and its servo-amplifier modes: voltage drive (R–L circuit),
//! torque/current mode (first-order current loop), velocity mode (PI on velocity), and the
//! acceleration inner loop of MODELS.md A, which solves `(M + K4) q̈ = u0 + K4 q̈* − C q̇ − g`.
//!
//! Joint-side quantities: `omega_joint_radps` is the joint (gearbox output) speed; motor speed
//! is `gear_ratio · ω_joint`. Output torque is `N (Kt i − b ω_m − f_c sgn ω_m)`.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Parameters of one DC motor + gearbox + amplifier limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DcMotorParams {
    /// Armature resistance, Ω.
    pub resistance_ohm: f64,
    /// Armature inductance, H (used in voltage mode).
    pub inductance_h: f64,
    /// Torque constant, N·m/A.
    pub kt_nm_per_a: f64,
    /// Back-EMF constant, V·s/rad (equal to Kt in SI for an ideal motor).
    pub ke_v_s_per_rad: f64,
    /// Gear ratio N (motor turns per joint turn).
    pub gear_ratio: f64,
    /// Rotor inertia, kg·m² (motor side; reflected N² J at the joint).
    pub rotor_inertia_kgm2: f64,
    /// Viscous friction, N·m·s/rad (motor side).
    pub viscous_nms_per_rad: f64,
    /// Coulomb friction, N·m (motor side).
    pub coulomb_nm: f64,
    /// Supply voltage limit, V.
    pub voltage_limit_v: f64,
    /// Amplifier current limit, A.
    pub current_limit_a: f64,
    /// Time constant of the amplifier's closed current loop, s (torque mode).
    pub current_loop_tau_s: f64,
}

impl DcMotorParams {
    /// Checks finiteness and signs.
    pub fn validate(&self) -> Result<(), crate::params::ParamError> {
        let v = [
            self.resistance_ohm,
            self.inductance_h,
            self.kt_nm_per_a,
            self.ke_v_s_per_rad,
            self.gear_ratio,
            self.rotor_inertia_kgm2,
            self.viscous_nms_per_rad,
            self.coulomb_nm,
            self.voltage_limit_v,
            self.current_limit_a,
            self.current_loop_tau_s,
        ];
        if v.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(crate::params::ParamError::new(
                "motor",
                "parameters must be finite and >= 0",
            ));
        }
        if self.resistance_ohm <= 0.0 || self.kt_nm_per_a <= 0.0 || self.gear_ratio <= 0.0 {
            return Err(crate::params::ParamError::new(
                "motor",
                "R, Kt and gear ratio must be > 0",
            ));
        }
        Ok(())
    }

    /// Largest joint torque the current limit allows (stalled, no friction), N·m.
    pub fn peak_joint_torque_nm(&self) -> f64 {
        self.gear_ratio * self.kt_nm_per_a * self.current_limit_a
    }
}

/// Velocity-loop gains of the amplifier (current command from the velocity error).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityGains {
    /// A per (rad/s) of joint speed error.
    pub kp_a_per_radps: f64,
    /// A per rad of integrated joint speed error.
    pub ki_a_per_rad: f64,
}

/// A DC motor with its electrical state and the amplifier loop states.
#[derive(Clone, Debug, PartialEq)]
pub struct DcMotor {
    /// Electrical, gearbox and amplifier-limit parameters.
    pub params: DcMotorParams,
    current_a: f64,
    vel_integral_rad: f64,
}

impl DcMotor {
    /// A motor at rest: no current, the velocity loop's integral at 0.
    pub fn new(params: DcMotorParams) -> Self {
        Self {
            params,
            current_a: 0.0,
            vel_integral_rad: 0.0,
        }
    }

    /// Armature current now, A.
    pub fn current_a(&self) -> f64 {
        self.current_a
    }

    /// Zeroes current and loop integrators.
    pub fn reset(&mut self) {
        self.current_a = 0.0;
        self.vel_integral_rad = 0.0;
    }

    /// Joint torque for the present current at joint speed ω, N·m.
    pub fn output_torque_nm(&self, omega_joint_radps: f64) -> f64 {
        let p = &self.params;
        let wm = p.gear_ratio * omega_joint_radps;
        let fric = p.viscous_nms_per_rad * wm + p.coulomb_nm * sgn(wm);
        p.gear_ratio * (p.kt_nm_per_a * self.current_a - fric)
    }

    /// The current range the supply voltage allows at motor speed `wm` (steady state), A.
    fn voltage_current_bounds(&self, wm: f64) -> (f64, f64) {
        let p = &self.params;
        let emf = p.ke_v_s_per_rad * wm;
        (
            (-p.voltage_limit_v - emf) / p.resistance_ohm,
            (p.voltage_limit_v - emf) / p.resistance_ohm,
        )
    }

    /// Voltage drive: integrates `L di/dt = V − R i − Ke ω_m` exactly over `dt_s` with ω held,
    /// clamps the current to the amplifier limit; returns the joint torque at the end, N·m.
    pub fn step_voltage(&mut self, volts: f64, omega_joint_radps: f64, dt_s: f64) -> f64 {
        let dt_s = sane_dt(dt_s);
        let p = &self.params;
        let v = clamp_finite(volts, p.voltage_limit_v);
        let wm = p.gear_ratio * omega_joint_radps;
        let i_inf = (v - p.ke_v_s_per_rad * wm) / p.resistance_ohm;
        self.current_a = if p.inductance_h > 0.0 {
            let a = (-dt_s * p.resistance_ohm / p.inductance_h).exp();
            i_inf + (self.current_a - i_inf) * a
        } else {
            i_inf
        };
        self.current_a = clamp_finite(self.current_a, p.current_limit_a);
        self.output_torque_nm(omega_joint_radps)
    }

    /// Current (torque) mode: the amplifier's current loop follows `i_cmd` with first-order
    /// time constant `current_loop_tau_s`, limited by the current limit and by what the supply
    /// can drive against the back-EMF. Returns the joint torque, N·m.
    pub fn step_current(&mut self, i_cmd_a: f64, omega_joint_radps: f64, dt_s: f64) -> f64 {
        let dt_s = sane_dt(dt_s);
        let p = &self.params;
        let wm = p.gear_ratio * omega_joint_radps;
        let (lo_v, hi_v) = self.voltage_current_bounds(wm);
        let lim = p.current_limit_a;
        let i_cmd = clamp_finite(i_cmd_a, lim).max(lo_v).min(hi_v);
        self.current_a = if p.current_loop_tau_s > 0.0 {
            let a = (-dt_s / p.current_loop_tau_s).exp();
            i_cmd + (self.current_a - i_cmd) * a
        } else {
            i_cmd
        };
        self.output_torque_nm(omega_joint_radps)
    }

    /// Torque mode: commands the current for joint torque `tau_nm` (friction not compensated).
    pub fn step_torque(&mut self, tau_nm: f64, omega_joint_radps: f64, dt_s: f64) -> f64 {
        let k = self.params.gear_ratio * self.params.kt_nm_per_a;
        self.step_current(tau_nm / k, omega_joint_radps, dt_s)
    }

    /// Velocity mode: PI on the joint-speed error produces the current command (with
    /// anti-windup by clamping the integral when the current saturates).
    pub fn step_velocity(
        &mut self,
        omega_cmd_radps: f64,
        omega_joint_radps: f64,
        gains: &VelocityGains,
        dt_s: f64,
    ) -> f64 {
        let e = omega_cmd_radps - omega_joint_radps;
        let trial = self.vel_integral_rad + e * sane_dt(dt_s);
        let i_cmd = gains.kp_a_per_radps * e + gains.ki_a_per_rad * trial;
        if i_cmd.abs() < self.params.current_limit_a {
            self.vel_integral_rad = trial;
        }
        self.step_current(i_cmd, omega_joint_radps, dt_s)
    }
}

/// The acceleration inner loop realised in the servo amplifier (MODELS.md A): the amplifier
/// applies `τ = u0 − K4 (q̈ − q̈*)` with the *current* acceleration, so the plant obeys
/// `(M + K4) q̈ = u0 + K4 q̈* − C q̇ − D q̇ − g`. `bias` = C q̇ + D q̇ + g. Returns (q̈, τ) or
/// `None` if `M + K4` is not positive definite.
pub fn accel_loop_qdd<const N: usize>(
    m: &SMatrix<f64, N, N>,
    bias_nm: &SVector<f64, N>,
    u0_nm: &SVector<f64, N>,
    k4: &SVector<f64, N>,
    qdd_ref: &SVector<f64, N>,
) -> Option<(SVector<f64, N>, SVector<f64, N>)> {
    let mut mk = *m;
    for i in 0..N {
        mk[(i, i)] += k4[i];
    }
    let rhs = u0_nm + k4.component_mul(qdd_ref) - bias_nm;
    let qdd = crate::linalg::solve_spd(&mk, &rhs)?;
    let tau = u0_nm - k4.component_mul(&(qdd - qdd_ref));
    Some((qdd, tau))
}

fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Clamps to ±limit; NaN becomes 0 (an amplifier output is never NaN). Uses max/min rather
/// than `f64::clamp`, which panics on a NaN or negative limit.
fn clamp_finite(x: f64, limit: f64) -> f64 {
    if x.is_nan() {
        0.0
    } else {
        x.max(-limit).min(limit)
    }
}

/// A time step usable by the exact updates: non-finite or negative becomes 0.
fn sane_dt(dt_s: f64) -> f64 {
    if dt_s.is_finite() && dt_s > 0.0 {
        dt_s
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};

    fn motor() -> DcMotor {
        DcMotor::new(DcMotorParams {
            resistance_ohm: 1.0,
            inductance_h: 1e-3,
            kt_nm_per_a: 0.1,
            ke_v_s_per_rad: 0.1,
            gear_ratio: 10.0,
            rotor_inertia_kgm2: 1e-5,
            viscous_nms_per_rad: 0.0,
            coulomb_nm: 0.0,
            voltage_limit_v: 24.0,
            current_limit_a: 5.0,
            current_loop_tau_s: 1e-4,
        })
    }

    #[test]
    fn voltage_step_reaches_steady_current() {
        let mut m = motor();
        for _ in 0..100 {
            m.step_voltage(2.0, 0.0, 1e-4);
        }
        assert!((m.current_a() - 2.0).abs() < 1e-3);
        // back-EMF: at joint speed 1 rad/s motor speed is 10 rad/s, EMF 1 V
        for _ in 0..100 {
            m.step_voltage(2.0, 1.0, 1e-4);
        }
        assert!((m.current_a() - 1.0).abs() < 1e-3);
    }

    #[test]
    fn torque_mode_tracks_and_saturates() {
        let mut m = motor();
        let mut tau = 0.0;
        for _ in 0..50 {
            tau = m.step_torque(3.0, 0.0, 1e-4);
        }
        assert!((tau - 3.0).abs() < 1e-3, "{tau}");
        for _ in 0..50 {
            tau = m.step_torque(100.0, 0.0, 1e-4);
        }
        assert!((tau - m.params.peak_joint_torque_nm()).abs() < 1e-3);
        assert!(m.step_torque(f64::NAN, 0.0, 1e-4).is_finite());
    }

    #[test]
    fn bad_parameters_and_inputs_never_panic() {
        let mut p = motor().params;
        p.current_limit_a = f64::NAN;
        p.voltage_limit_v = -3.0;
        assert!(p.validate().is_err());
        let mut m = DcMotor::new(p);
        let _ = m.step_torque(1.0, f64::NAN, f64::NAN);
        let _ = m.step_voltage(f64::INFINITY, 1.0, -1.0);
        let _ = m.step_velocity(
            1.0,
            0.0,
            &VelocityGains {
                kp_a_per_radps: 1.0,
                ki_a_per_rad: 1.0,
            },
            1e-3,
        );
    }

    #[test]
    fn velocity_mode_drives_error_down_on_an_inertia() {
        let mut m = motor();
        let gains = VelocityGains {
            kp_a_per_radps: 2.0,
            ki_a_per_rad: 20.0,
        };
        let (j, dt) = (0.05, 1e-4);
        let mut w = 0.0;
        for _ in 0..20000 {
            let tau = m.step_velocity(2.0, w, &gains, dt);
            w += tau / j * dt;
        }
        assert!((w - 2.0).abs() < 1e-3, "{w}");
    }

    #[test]
    fn accel_loop_solves_augmented_inertia() {
        let m = Matrix2::new(2.0, 0.3, 0.3, 0.5);
        let bias = Vector2::new(1.0, -0.5);
        let u0 = Vector2::new(3.0, 1.0);
        let k4 = Vector2::new(25.0, 10.0);
        let qr = Vector2::new(0.4, -0.2);
        let (qdd, tau) = accel_loop_qdd(&m, &bias, &u0, &k4, &qr).expect("spd");
        // the plant equation holds with the torque the amplifier applied
        assert!((m * qdd + bias - tau).norm() < 1e-12);
        assert!((tau - (u0 - k4.component_mul(&(qdd - qr)))).norm() < 1e-12);
    }
}

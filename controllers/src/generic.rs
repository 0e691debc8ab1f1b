//! Laws for any robot with a rigid-body model (a URDF arm), over N joints known at run
//! time, as [`DynLaw`]s: the live controller and offline replay run them unchanged.
//!
//! - `pid`: per joint `τ = Kp e + Ki ∫e − Kd q̇` (derivative on measurement, so a setpoint
//!   step gives no kick), the integral clamped to `±i_clamp` and frozen while the output
//!   saturates in the error's direction (anti-windup).
//! - `pd_gravity`: `τ = Kp e + Kd ė + g(q)`.
//! - `computed_torque`: `τ = M(q)(q̈d + Kp e + Kd ė) + C(q, q̇) q̇ + g(q)`, one RNEA call.
//! - `gravity_comp`: `τ = g(q) − Kd q̇`: the arm floats where a hand puts it (Kd, default
//!   small, only damps what the hand leaves).
//!
//! `e = q* − q`, `ė = q̇* − q̇`, in joint order. Gains ([`GenericGains`]) come per robot from a
//! TOML table, with defaults from M(q0) ([`GenericGains::from_mass`]) so that a new robot
//! moves on day one. Every output is clamped to the joint's effort limit.

use crate::dynlaw::{check_values, DynLaw, LawError, Setpoint};
use nalgebra::DMatrix;
use serde::Deserialize;
use spine_sim::rbd::Dynamics;
use spine_sim::{ActuatorCommand, JointSample};

/// The laws of this module by name.
pub const GENERIC_LAWS: [&str; 4] = ["pid", "pd_gravity", "computed_torque", "gravity_comp"];

/// Default closed-loop natural frequency, rad/s (a 2 Hz loop: stiff enough to track, far
/// below a 1 kHz control rate).
pub const DEFAULT_OMEGA_RADPS: f64 = 4.0 * std::f64::consts::PI;

/// Gains of the generic laws, one entry per joint in joint order. For `pid` and
/// `pd_gravity` they are torque gains (N·m/rad, N·m·s/rad, N·m/(rad·s)); for
/// `computed_torque` acceleration gains (1/s², 1/s).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenericGains {
    /// Proportional gains.
    pub kp: Vec<f64>,
    /// Derivative gains.
    pub kd: Vec<f64>,
    /// Integral gains (`pid` only; default 0).
    #[serde(default)]
    pub ki: Vec<f64>,
    /// Bound of the integral term's torque, N·m (`pid` only; default: the effort limit).
    #[serde(default)]
    pub i_clamp: Vec<f64>,
}

impl GenericGains {
    /// Defaults for `law` from the mass matrix at the start: a critically damped loop at
    /// [`DEFAULT_OMEGA_RADPS`] per joint, in torque units scaled by `M_ii(q0)` for the PD
    /// laws and in acceleration units for `computed_torque`; `gravity_comp` gets only a
    /// light damping `0.05 · 2ω M_ii` and no stiffness.
    pub fn from_mass(law: &str, mass: &DMatrix<f64>) -> Self {
        let w = DEFAULT_OMEGA_RADPS;
        let n = mass.nrows();
        let diag: Vec<f64> = (0..n).map(|i| mass[(i, i)].abs()).collect();
        let (kp, kd) = match law {
            "computed_torque" => (vec![w * w; n], vec![2.0 * w; n]),
            "gravity_comp" => (
                vec![0.0; n],
                diag.iter().map(|m| 0.05 * 2.0 * w * m).collect(),
            ),
            _ => (
                diag.iter().map(|m| w * w * m).collect(),
                diag.iter().map(|m| 2.0 * w * m).collect(),
            ),
        };
        let ki = if law == "pid" {
            kp.iter().map(|k| 0.5 * w * k).collect()
        } else {
            vec![0.0; n]
        };
        Self {
            kp,
            kd,
            ki,
            i_clamp: Vec::new(),
        }
    }

    /// Checks lengths and signs for `n` joints; fills the optional vectors.
    pub fn validate(mut self, n: usize) -> Result<Self, String> {
        if self.ki.is_empty() {
            self.ki = vec![0.0; n];
        }
        if self.i_clamp.is_empty() {
            self.i_clamp = vec![f64::INFINITY; n];
        }
        for (name, v) in [
            ("kp", &self.kp),
            ("kd", &self.kd),
            ("ki", &self.ki),
            ("i_clamp", &self.i_clamp),
        ] {
            if v.len() != n {
                return Err(format!("{name} has {} values for {n} joints", v.len()));
            }
            if v.iter()
                .any(|x| x.is_nan() || *x < 0.0 || (name != "i_clamp" && !x.is_finite()))
            {
                return Err(format!("{name} must be finite and >= 0"));
            }
        }
        Ok(self)
    }
}

/// A generic law over a rigid-body model; see the module comment.
pub struct GenericLaw {
    name: &'static str,
    dynamics: Dynamics,
    gains: GenericGains,
    effort_limit: Vec<f64>,
    integral: Vec<f64>,
    /// Scratch: the acceleration command and the torque.
    accel: Vec<f64>,
    tau: Vec<f64>,
}

impl GenericLaw {
    /// `law` (one of [`GENERIC_LAWS`]) for `dynamics`, with `gains` validated for its joints.
    pub fn new(law: &str, dynamics: Dynamics, gains: GenericGains) -> Result<Self, String> {
        let name = GENERIC_LAWS
            .iter()
            .copied()
            .find(|l| *l == law)
            .ok_or_else(|| {
                format!(
                    "unknown law {law:?}; the laws for URDF robots are {}",
                    GENERIC_LAWS.join(", ")
                )
            })?;
        let n = dynamics.dof();
        let gains = gains.validate(n)?;
        let effort_limit = (0..n)
            .map(|k| dynamics.model.joint[dynamics.body_of(k)].effort)
            .collect();
        Ok(Self {
            name,
            dynamics,
            gains,
            effort_limit,
            integral: vec![0.0; n],
            accel: vec![0.0; n],
            tau: vec![0.0; n],
        })
    }

    /// The gains in use.
    pub fn gains(&self) -> &GenericGains {
        &self.gains
    }

    fn dim(e: spine_sim::rbd::DimensionError) -> LawError {
        LawError::Dimension {
            field: e.what,
            expected: e.want,
            got: e.got,
        }
    }
}

impl DynLaw for GenericLaw {
    fn name(&self) -> &str {
        self.name
    }

    fn joint_count(&self) -> usize {
        self.dynamics.dof()
    }

    fn step(
        &mut self,
        state: &JointSample,
        sp: &Setpoint,
        dt_s: f64,
    ) -> Result<ActuatorCommand, LawError> {
        let mut out = ActuatorCommand::Disabled;
        self.step_into(state, sp, dt_s, &mut out)?;
        Ok(out)
    }

    fn step_into(
        &mut self,
        state: &JointSample,
        sp: &Setpoint,
        dt_s: f64,
        out: &mut ActuatorCommand,
    ) -> Result<(), LawError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(LawError::BadPeriod(dt_s));
        }
        let n = self.dynamics.dof();
        check_values(&state.position, "state.position", n, false)?;
        check_values(&state.velocity, "state.velocity", n, false)?;
        check_values(&sp.q, "setpoint.q", n, false)?;
        check_values(&sp.qd, "setpoint.qd", n, true)?;
        check_values(&sp.qdd, "setpoint.qdd", n, true)?;
        let (q, qd) = (&state.position, &state.velocity);
        let at = |v: &[f64], k: usize| v.get(k).copied().unwrap_or(0.0);
        let g = &self.gains;
        match self.name {
            "computed_torque" => {
                for k in 0..n {
                    let e = sp.q[k] - q[k];
                    let ed = at(&sp.qd, k) - qd[k];
                    self.accel[k] = at(&sp.qdd, k) + g.kp[k] * e + g.kd[k] * ed;
                }
                self.dynamics
                    .inverse(q, qd, &self.accel, &mut self.tau)
                    .map_err(Self::dim)?;
            }
            "pd_gravity" | "gravity_comp" => {
                self.dynamics.gravity(q, &mut self.tau).map_err(Self::dim)?;
                for k in 0..n {
                    let e = sp.q[k] - q[k];
                    let ed = at(&sp.qd, k) - qd[k];
                    self.tau[k] += if self.name == "pd_gravity" {
                        g.kp[k] * e + g.kd[k] * ed
                    } else {
                        -g.kd[k] * qd[k]
                    };
                }
            }
            _ => {
                for k in 0..n {
                    let e = sp.q[k] - q[k];
                    let unsat = g.kp[k] * e + g.ki[k] * self.integral[k] - g.kd[k] * qd[k];
                    let lim = self.effort_limit[k];
                    // anti-windup: integrate unless saturated and the error pushes further
                    let saturated = unsat.abs() >= lim && unsat.signum() == e.signum();
                    if !saturated && g.ki[k] > 0.0 {
                        let bound = g.i_clamp[k] / g.ki[k];
                        self.integral[k] = (self.integral[k] + e * dt_s).clamp(-bound, bound);
                    }
                    self.tau[k] = g.kp[k] * e + g.ki[k] * self.integral[k] - g.kd[k] * qd[k];
                }
            }
        }
        for (t, lim) in self.tau.iter_mut().zip(&self.effort_limit) {
            *t = t.clamp(-lim, *lim);
        }
        if self.tau.iter().any(|t| !t.is_finite()) {
            return Err(LawError::NonFiniteCommand);
        }
        out.set_torque(&self.tau);
        Ok(())
    }

    fn reset(&mut self) {
        self.integral.iter_mut().for_each(|i| *i = 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use spine_sim::rbd::{JointInfo, JointKind, Model, RigidInertia, Transform};

    /// A 2-joint arm in the x-z plane (gravity −z), effort limit 100 N·m.
    fn arm() -> Dynamics {
        let mut m = Model::new("test");
        for i in 0..2_usize {
            let inertia = RigidInertia::from_com(
                2.0,
                &Vector3::new(0.25, 0.0, 0.0),
                &Matrix3::from_diagonal(&Vector3::new(0.001, 0.02, 0.02)),
            );
            let placement = Transform::from_pose(
                &Matrix3::identity(),
                &Vector3::new(0.5 * i as f64, 0.0, 0.0),
            );
            let info = JointInfo {
                name: format!("j{i}"),
                lower: -3.0,
                upper: 3.0,
                velocity: 10.0,
                effort: 100.0,
                damping: 0.0,
                friction: 0.0,
                continuous: false,
            };
            m.add_body(
                i.checked_sub(1),
                placement,
                JointKind::Revolute {
                    axis: -Vector3::y(),
                },
                inertia,
                info,
            )
            .expect("valid");
        }
        Dynamics::in_model_order(m)
    }

    fn sample(q: &[f64], qd: &[f64]) -> JointSample {
        JointSample {
            names: vec!["j0".into(), "j1".into()],
            position: q.to_vec(),
            velocity: qd.to_vec(),
            acceleration: vec![],
            effort: vec![],
        }
    }

    fn torque(c: ActuatorCommand) -> Vec<f64> {
        match c {
            ActuatorCommand::Torque(t) => t,
            other => panic!("not a torque: {other:?}"),
        }
    }

    fn law(name: &str) -> GenericLaw {
        let mut d = arm();
        let mut m = DMatrix::zeros(2, 2);
        d.mass(&[0.0, 0.0], &mut m).expect("sizes");
        GenericLaw::new(name, d, GenericGains::from_mass(name, &m)).expect("valid")
    }

    #[test]
    fn at_the_setpoint_at_rest_every_model_law_outputs_gravity() {
        let mut d = arm();
        let q = [0.3, -0.4];
        let mut g = [0.0; 2];
        d.gravity(&q, &mut g).expect("sizes");
        for name in ["pd_gravity", "computed_torque", "gravity_comp"] {
            let t = torque(
                law(name)
                    .step(&sample(&q, &[0.0; 2]), &Setpoint::hold(&q), 1e-3)
                    .expect("steps"),
            );
            assert!(
                (t[0] - g[0]).abs() < 1e-12 && (t[1] - g[1]).abs() < 1e-12,
                "{name}: {t:?} vs {g:?}"
            );
        }
    }

    #[test]
    fn computed_torque_is_m_times_the_servo_acceleration_plus_bias() {
        let mut d = arm();
        let (q, qd) = ([0.3, -0.4], [0.5, 1.0]);
        let sp = Setpoint {
            q: vec![0.35, -0.5],
            qd: vec![0.4, 1.2],
            qdd: vec![1.0, -2.0],
        };
        let mut l = law("computed_torque");
        let t = torque(l.step(&sample(&q, &qd), &sp, 1e-3).expect("steps"));
        let (kp, kd) = (l.gains().kp[0], l.gains().kd[0]);
        let a: Vec<f64> = (0..2)
            .map(|k| sp.qdd[k] + kp * (sp.q[k] - q[k]) + kd * (sp.qd[k] - qd[k]))
            .collect();
        let mut m = DMatrix::zeros(2, 2);
        d.mass(&q, &mut m).expect("sizes");
        let mut b = [0.0; 2];
        d.bias(&q, &qd, &mut b).expect("sizes");
        for k in 0..2 {
            let want = m[(k, 0)] * a[0] + m[(k, 1)] * a[1] + b[k];
            assert!((t[k] - want).abs() < 1e-10, "{k}: {} vs {want}", t[k]);
        }
    }

    #[test]
    fn pid_has_no_derivative_kick_and_its_integral_winds_up_no_further_than_the_limit() {
        let mut l = law("pid");
        let x = sample(&[0.0, 0.0], &[0.0, 0.0]);
        // a setpoint step: the output is Kp e (+ the first integral sample), no Kd term
        let t = torque(
            l.step(&x, &Setpoint::hold(&[0.1, 0.0]), 1e-3)
                .expect("steps"),
        );
        let kp = l.gains().kp[0];
        assert!((t[0] - kp * 0.1).abs() < 1e-3 * kp);
        // a huge error saturates at the effort limit; the integral stays where it was
        let before = l.integral[0];
        for _ in 0..1000 {
            let t = torque(
                l.step(&x, &Setpoint::hold(&[50.0, 0.0]), 1e-3)
                    .expect("steps"),
            );
            assert_eq!(t[0], 100.0);
        }
        assert_eq!(l.integral[0], before, "no wind-up while saturated");
        l.reset();
        assert_eq!(l.integral[0], 0.0);
    }

    #[test]
    fn bad_input_is_an_error_not_a_command() {
        let mut l = law("pd_gravity");
        let sp = Setpoint::hold(&[0.0, 0.0]);
        assert!(l.step(&sample(&[0.0], &[0.0]), &sp, 1e-3).is_err());
        assert!(l
            .step(&sample(&[f64::NAN, 0.0], &[0.0, 0.0]), &sp, 1e-3)
            .is_err());
        assert!(l.step(&sample(&[0.0, 0.0], &[0.0, 0.0]), &sp, 0.0).is_err());
        assert!(GenericLaw::new(
            "lqr",
            arm(),
            GenericGains::from_mass("pid", &DMatrix::identity(2, 2))
        )
        .is_err());
        let short = GenericGains {
            kp: vec![1.0],
            kd: vec![1.0, 1.0],
            ki: vec![],
            i_clamp: vec![],
        };
        assert!(GenericLaw::new("pid", arm(), short).is_err());
    }
}

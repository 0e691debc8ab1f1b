//! [`RigidBodyPlant`]: any fixed-base tree of `rbd` (a URDF robot) as a `SimPlant`, in the
//! bus's joint order: torque commands held over the control period, `substeps` steps of
//! `M(q) q̈ + C(q, q̇) q̇ + g(q) = τ − D q̇ − F_c sgn(q̇)` per period.
//!
//! - Each substep is one RK4 step of the rigid body under the command (the articulated-body
//!   algorithm), then joint friction as an implicit step on each joint's apparent inertia
//!   `M_ii` (taken once per period): `v ← (v − h F_c/M_ii sgn v) / (1 + h D / M_ii)`, Coulomb first, which
//!   brings a joint to rest and holds it there (its position kept) while the friction
//!   level can. Real URDFs put friction of 1 N·m on links of 1e-4 kg·m² (xArm7): explicit
//!   RK4 at 0.25 ms diverges on that; the implicit step cannot. Without friction (the
//!   energy checks) the steps are plain RK4.
//! - Viscous `D` is URDF `<dynamics damping>`, Coulomb `F_c` is `friction`.
//! - Actuators: commands saturate at each joint's effort limit (URDF `<limit effort>`);
//!   optional DC motors add their reflected rotor inertia `N² J` (armature) and cap the
//!   torque at the motor's peak, whichever is lower.
//! - After setup a step allocates nothing.

use crate::motor::DcMotorParams;
use crate::plant::{ActuatorCommand, JointSample, PlantError, SimPlant};
use crate::rbd::Dynamics;

/// Default RK4 substeps per control period.
pub const DEFAULT_SUBSTEPS: usize = 4;

/// A rigid-body plant; see the module comment.
#[derive(Clone, Debug)]
pub struct RigidBodyPlant {
    dynamics: Dynamics,
    name: String,
    names: Vec<String>,
    /// Viscous friction, N·m·s/rad (N·s/m), joint order.
    pub damping: Vec<f64>,
    /// Coulomb friction level, N·m (N), joint order.
    pub coulomb: Vec<f64>,
    /// Torque saturation per joint, N·m (N); +∞ for none.
    pub effort_limit: Vec<f64>,
    substeps: usize,
    q: Vec<f64>,
    v: Vec<f64>,
    qdd: Vec<f64>,
    effort: Vec<f64>,
    t_s: f64,
    /// RK4 scratch: stage states and derivatives, and the net torque.
    scratch: Rk4Scratch,
}

#[derive(Clone, Debug)]
struct Rk4Scratch {
    q: Vec<f64>,
    v: Vec<f64>,
    dq: [Vec<f64>; 4],
    dv: [Vec<f64>; 4],
    tau: Vec<f64>,
    /// The state at the substep's start.
    q_start: Vec<f64>,
    v_start: Vec<f64>,
    /// Apparent inertia `M_ii` of each joint this period, kg·m² or kg.
    m_diag: Vec<f64>,
    /// The mass matrix (workspace for `m_diag`).
    mass: nalgebra::DMatrix<f64>,
}

impl RigidBodyPlant {
    /// A plant of `dynamics` named `name` with joint names in bus order; friction and
    /// effort limits from the model's joint info, at rest at q = 0.
    pub fn new(name: impl Into<String>, dynamics: Dynamics) -> Self {
        let n = dynamics.dof();
        let info = |k: usize| &dynamics.model.joint[dynamics.body_of(k)];
        let names = (0..n).map(|k| info(k).name.clone()).collect();
        let damping = (0..n).map(|k| info(k).damping).collect();
        let coulomb = (0..n).map(|k| info(k).friction).collect();
        let effort_limit = (0..n).map(|k| info(k).effort).collect();
        let z = || vec![0.0; n];
        Self {
            name: name.into(),
            names,
            damping,
            coulomb,
            effort_limit,
            substeps: DEFAULT_SUBSTEPS,
            q: z(),
            v: z(),
            qdd: z(),
            effort: z(),
            t_s: 0.0,
            scratch: Rk4Scratch {
                q: z(),
                v: z(),
                dq: [z(), z(), z(), z()],
                dv: [z(), z(), z(), z()],
                tau: z(),
                q_start: z(),
                v_start: z(),
                m_diag: z(),
                mass: nalgebra::DMatrix::zeros(n, n),
            },
            dynamics,
        }
    }

    /// RK4 substeps per control period (at least 1).
    pub fn with_substeps(mut self, n: usize) -> Self {
        self.substeps = n.max(1);
        self
    }

    /// DC motors, one per joint in bus order: armature `N² J_rotor` and the torque cap at
    /// the motor's peak joint torque. Errors if the count differs or a motor is invalid.
    pub fn with_motors(mut self, motors: &[DcMotorParams]) -> Result<Self, crate::ParamError> {
        if motors.len() != self.names.len() {
            return Err(crate::ParamError::new(
                "motors",
                format!(
                    "{} motors for {} joints ({})",
                    motors.len(),
                    self.names.len(),
                    self.names.join(", ")
                ),
            ));
        }
        for (k, m) in motors.iter().enumerate() {
            m.validate()?;
            let body = self.dynamics.body_of(k);
            self.dynamics.model.armature[body] = m.gear_ratio * m.gear_ratio * m.rotor_inertia_kgm2;
            self.effort_limit[k] = self.effort_limit[k].min(m.peak_joint_torque_nm());
        }
        Ok(self)
    }

    /// The model and workspace (for energy checks).
    pub fn dynamics_mut(&mut self) -> &mut Dynamics {
        &mut self.dynamics
    }

    /// Positions now, rad or m.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Velocities now, rad/s or m/s.
    pub fn v(&self) -> &[f64] {
        &self.v
    }

    /// One RK4 step over `h` of the rigid body under `self.effort` (no friction).
    fn rk4(&mut self, h: f64) -> Result<(), PlantError> {
        let n = self.q.len();
        let s = &mut self.scratch;
        for (stage, w) in [0.0, 0.5, 0.5, 1.0].into_iter().enumerate() {
            if stage == 0 {
                s.q.copy_from_slice(&self.q);
                s.v.copy_from_slice(&self.v);
            } else {
                let (dq, dv) = (&s.dq[stage - 1], &s.dv[stage - 1]);
                for k in 0..n {
                    s.q[k] = self.q[k] + w * h * dq[k];
                    s.v[k] = self.v[k] + w * h * dv[k];
                }
            }
            s.dq[stage].copy_from_slice(&s.v);
            self.dynamics
                .forward(&s.q, &s.v, &self.effort, &mut s.dv[stage])
                .map_err(dimension)?;
        }
        for k in 0..n {
            self.q[k] += h / 6.0 * (s.dq[0][k] + 2.0 * (s.dq[1][k] + s.dq[2][k]) + s.dq[3][k]);
            self.v[k] += h / 6.0 * (s.dv[0][k] + 2.0 * (s.dv[1][k] + s.dv[2][k]) + s.dv[3][k]);
        }
        Ok(())
    }

    /// Joint friction over `h`, implicit on each joint's apparent inertia. A joint that
    /// was at rest when the substep began and that friction holds keeps its position.
    fn friction(&mut self, h: f64) {
        let s = &self.scratch;
        for k in 0..self.q.len() {
            let (d, fc) = (self.damping[k], self.coulomb[k]);
            if d == 0.0 && fc == 0.0 {
                continue;
            }
            // m v̇ = −F_c sgn v − D v, implicit: v' = (v − h F_c/m sgn v) / (1 + h D/m)
            let m = s.m_diag[k].max(1e-12);
            let v = self.v[k];
            let dv = h * fc / m;
            if v.abs() <= dv {
                if s.v_start[k] == 0.0 {
                    self.q[k] = s.q_start[k];
                }
                self.v[k] = 0.0;
            } else {
                self.v[k] = (v - dv * v.signum()) / (1.0 + h * d / m);
            }
        }
    }
}

fn dimension(e: crate::rbd::DimensionError) -> PlantError {
    PlantError::Dimension {
        expected: e.want,
        got: e.got,
    }
}

impl SimPlant for RigidBodyPlant {
    fn name(&self) -> &str {
        &self.name
    }

    fn joint_names(&self) -> Vec<String> {
        self.names.clone()
    }

    fn actuator_count(&self) -> usize {
        self.names.len()
    }

    fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError> {
        let n = self.names.len();
        for x in [q0, qd0] {
            if x.len() != n {
                return Err(PlantError::Dimension {
                    expected: n,
                    got: x.len(),
                });
            }
            if x.iter().any(|v| !v.is_finite()) {
                return Err(PlantError::NonFinite);
            }
        }
        self.q.copy_from_slice(q0);
        self.v.copy_from_slice(qd0);
        self.qdd.iter_mut().for_each(|a| *a = 0.0);
        self.effort.iter_mut().for_each(|t| *t = 0.0);
        self.t_s = 0.0;
        Ok(())
    }

    fn step(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), PlantError> {
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(PlantError::BadTimeStep { dt_s });
        }
        let n = self.names.len();
        match cmd {
            ActuatorCommand::Disabled => self.effort.iter_mut().for_each(|t| *t = 0.0),
            ActuatorCommand::Torque(t) => {
                if t.len() != n {
                    return Err(PlantError::Dimension {
                        expected: n,
                        got: t.len(),
                    });
                }
                if t.iter().any(|x| !x.is_finite()) {
                    return Err(PlantError::NonFinite);
                }
                for ((e, &t), &lim) in self.effort.iter_mut().zip(t).zip(&self.effort_limit) {
                    *e = t.clamp(-lim, lim);
                }
            }
            other => return Err(PlantError::Unsupported(other.kind())),
        }
        let has_friction = self.damping.iter().chain(&self.coulomb).any(|&f| f > 0.0);
        if has_friction {
            let s = &mut self.scratch;
            self.dynamics
                .mass(&self.q, &mut s.mass)
                .map_err(dimension)?;
            for k in 0..n {
                s.m_diag[k] = s.mass[(k, k)];
            }
        }
        let h = dt_s / self.substeps as f64;
        for _ in 0..self.substeps {
            self.scratch.q_start.copy_from_slice(&self.q);
            self.scratch.v_start.copy_from_slice(&self.v);
            self.rk4(h)?;
            if has_friction {
                self.friction(h);
            }
        }
        self.t_s += dt_s;
        if self.q.iter().chain(&self.v).any(|x| !x.is_finite()) {
            return Err(PlantError::Diverged { t_s: self.t_s });
        }
        // the acceleration at the new state under the command and the friction now
        let s = &mut self.scratch;
        for k in 0..n {
            let fc = if self.v[k] == 0.0 {
                0.0
            } else {
                self.coulomb[k] * self.v[k].signum()
            };
            s.tau[k] = self.effort[k] - self.damping[k] * self.v[k] - fc;
        }
        self.dynamics
            .forward(&self.q, &self.v, &s.tau, &mut self.qdd)
            .map_err(dimension)
    }

    fn sample_into(&self, out: &mut JointSample) {
        if out.names != self.names {
            out.names.clone_from(&self.names);
        }
        for (dst, src) in [
            (&mut out.position, &self.q),
            (&mut out.velocity, &self.v),
            (&mut out.acceleration, &self.qdd),
            (&mut out.effort, &self.effort),
        ] {
            dst.clear();
            dst.extend_from_slice(src);
        }
    }

    fn time_s(&self) -> f64 {
        self.t_s
    }
}

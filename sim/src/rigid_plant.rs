//! [`RigidBodyPlant`]: any fixed-base tree of `rbd` (a URDF robot) as a `SimPlant`, in the
//! bus's joint order: torque commands held over the control period, `substeps` RK4 steps of
//! `M(q) q̈ + C(q, q̇) q̇ + g(q) = τ − D q̇ − F_c(q̇)` by the articulated-body algorithm.
//!
//! - Friction per joint: viscous `D` (URDF `<dynamics damping>`) and Coulomb `F_c`
//!   (`friction`), smoothed as `F_c tanh(q̇ / coulomb_band_radps)` so that RK4 stays smooth
//!   (default band 0.01 rad/s; the friction is within 1 % of its level above 0.03 rad/s).
//! - Actuators: commands saturate at each joint's effort limit (URDF `<limit effort>`);
//!   optional DC motors add their reflected rotor inertia `N² J` (armature) and cap the
//!   torque at the motor's peak, whichever is lower.
//! - After setup a step allocates nothing.

use crate::motor::DcMotorParams;
use crate::plant::{ActuatorCommand, JointSample, PlantError, SimPlant};
use crate::rbd::Dynamics;

/// Default velocity scale of the smoothed Coulomb friction, rad/s (or m/s).
pub const DEFAULT_COULOMB_BAND: f64 = 0.01;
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
    /// Velocity scale of the Coulomb smoothing, rad/s (m/s).
    pub coulomb_band: f64,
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
            coulomb_band: DEFAULT_COULOMB_BAND,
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

    /// `v̇` at (q, v) for the applied torque `applied` (friction subtracted here).
    fn acceleration(
        dynamics: &mut Dynamics,
        friction: (&[f64], &[f64], f64),
        applied: &[f64],
        q: &[f64],
        v: &[f64],
        tau: &mut [f64],
        dv: &mut [f64],
    ) -> Result<(), PlantError> {
        let (damping, coulomb, band) = friction;
        for k in 0..q.len() {
            tau[k] = applied[k] - damping[k] * v[k] - coulomb[k] * (v[k] / band).tanh();
        }
        dynamics
            .forward(q, v, tau, dv)
            .map_err(|e| PlantError::Dimension {
                expected: e.want,
                got: e.got,
            })
    }

    /// One RK4 step over `h` with `self.effort` applied.
    fn rk4(&mut self, h: f64) -> Result<(), PlantError> {
        let n = self.q.len();
        let s = &mut self.scratch;
        let friction = (
            self.damping.as_slice(),
            self.coulomb.as_slice(),
            self.coulomb_band,
        );
        let weights = [0.0, 0.5, 0.5, 1.0];
        for stage in 0..4 {
            let w = weights[stage] * h;
            if stage == 0 {
                s.q.copy_from_slice(&self.q);
                s.v.copy_from_slice(&self.v);
            } else {
                for k in 0..n {
                    s.q[k] = self.q[k] + w * s.dq[stage - 1][k];
                    s.v[k] = self.v[k] + w * s.dv[stage - 1][k];
                }
            }
            s.dq[stage].copy_from_slice(&s.v);
            let dv = &mut s.dv[stage];
            Self::acceleration(
                &mut self.dynamics,
                friction,
                &self.effort,
                &s.q,
                &s.v,
                &mut s.tau,
                dv,
            )?;
        }
        for k in 0..n {
            self.q[k] += h / 6.0 * (s.dq[0][k] + 2.0 * (s.dq[1][k] + s.dq[2][k]) + s.dq[3][k]);
            self.v[k] += h / 6.0 * (s.dv[0][k] + 2.0 * (s.dv[1][k] + s.dv[2][k]) + s.dv[3][k]);
        }
        Ok(())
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
                for k in 0..n {
                    let lim = self.effort_limit[k];
                    self.effort[k] = t[k].clamp(-lim, lim);
                }
            }
            other => return Err(PlantError::Unsupported(other.kind())),
        }
        let h = dt_s / self.substeps as f64;
        for _ in 0..self.substeps {
            self.rk4(h)?;
        }
        self.t_s += dt_s;
        if self.q.iter().chain(&self.v).any(|x| !x.is_finite()) {
            return Err(PlantError::Diverged { t_s: self.t_s });
        }
        // the acceleration at the new state, for the joint sample
        let s = &mut self.scratch;
        let friction = (
            self.damping.as_slice(),
            self.coulomb.as_slice(),
            self.coulomb_band,
        );
        Self::acceleration(
            &mut self.dynamics,
            friction,
            &self.effort,
            &self.q,
            &self.v,
            &mut s.tau,
            &mut self.qdd,
        )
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

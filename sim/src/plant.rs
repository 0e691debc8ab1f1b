//! The object-safe plant interface that the simulated driver, the experiments and the
//! benchmarks step: one command held over one control period (zero-order hold), the true
//! joint state out. Sensors (encoder, IMU) add quantisation and noise on top of this.

/// What the actuators receive for one control period; held constant over it.
#[derive(Clone, Debug, PartialEq)]
pub enum ActuatorCommand {
    /// Motors unpowered: zero torque.
    Disabled,
    /// Joint torques in N·m, one per actuated joint.
    Torque(Vec<f64>),
    /// The acceleration inner loop of MODELS.md A, realised in the servo amplifier:
    /// it solves `(M + K4) q̈ = u0 + K4 q̈* − C q̇ − g` exactly.
    AccelLoop {
        /// The outer law's torque `u0`, N·m, one per joint.
        u0_nm: Vec<f64>,
        /// Acceleration feedback gains `K4` (the diagonal), kg·m², one per joint.
        k4: Vec<f64>,
        /// Desired accelerations `q̈*`, rad/s², one per joint.
        qdd_ref: Vec<f64>,
    },
    /// Commanded accelerations, one per actuator: rad/s² for joints, m/s² for the
    /// balancer's wheels (left, right), the paper's input u = ẍ.
    Acceleration(Vec<f64>),
    /// Commanded velocities, one per actuator: rad/s, or m/s for wheels.
    Velocity(Vec<f64>),
}

impl ActuatorCommand {
    /// The command's kind in words, for errors: "disabled", "torque", "accel-loop",
    /// "acceleration" or "velocity".
    pub fn kind(&self) -> &'static str {
        match self {
            ActuatorCommand::Disabled => "disabled",
            ActuatorCommand::Torque(_) => "torque",
            ActuatorCommand::AccelLoop { .. } => "accel-loop",
            ActuatorCommand::Acceleration(_) => "acceleration",
            ActuatorCommand::Velocity(_) => "velocity",
        }
    }

    /// Makes `self` `Torque(tau_nm)`, reusing its vector when it already is a torque
    /// command (a law's per-step output allocates nothing after the first step).
    pub fn set_torque(&mut self, tau_nm: &[f64]) {
        match self {
            ActuatorCommand::Torque(v) => refill(v, tau_nm),
            _ => *self = ActuatorCommand::Torque(tau_nm.to_vec()),
        }
    }

    /// Makes `self` `Acceleration(accel)`, reusing its vector when it already is one.
    pub fn set_acceleration(&mut self, accel: &[f64]) {
        match self {
            ActuatorCommand::Acceleration(v) => refill(v, accel),
            _ => *self = ActuatorCommand::Acceleration(accel.to_vec()),
        }
    }

    /// Makes `self` an `AccelLoop` command, reusing its vectors when it already is one.
    pub fn set_accel_loop(&mut self, u0: &[f64], k4_diag: &[f64], qdd_desired: &[f64]) {
        match self {
            ActuatorCommand::AccelLoop { u0_nm, k4, qdd_ref } => {
                refill(u0_nm, u0);
                refill(k4, k4_diag);
                refill(qdd_ref, qdd_desired);
            }
            _ => {
                *self = ActuatorCommand::AccelLoop {
                    u0_nm: u0.to_vec(),
                    k4: k4_diag.to_vec(),
                    qdd_ref: qdd_desired.to_vec(),
                }
            }
        }
    }

    /// Whether every value of the command is finite (a law's output check).
    pub fn is_finite(&self) -> bool {
        match self {
            ActuatorCommand::Torque(v)
            | ActuatorCommand::Acceleration(v)
            | ActuatorCommand::Velocity(v) => v.iter().all(|x| x.is_finite()),
            ActuatorCommand::AccelLoop { u0_nm, k4, qdd_ref } => {
                u0_nm.iter().chain(k4).chain(qdd_ref).all(|x| x.is_finite())
            }
            ActuatorCommand::Disabled => true,
        }
    }

    /// `*self = other.clone()`, reusing `self`'s vectors when both are of the same kind
    /// (the derived `clone_from` would allocate a fresh copy).
    pub fn copy_from(&mut self, other: &ActuatorCommand) {
        use ActuatorCommand as C;
        match (self, other) {
            (C::Torque(a), C::Torque(b))
            | (C::Acceleration(a), C::Acceleration(b))
            | (C::Velocity(a), C::Velocity(b)) => a.clone_from(b),
            (
                C::AccelLoop { u0_nm, k4, qdd_ref },
                C::AccelLoop {
                    u0_nm: u,
                    k4: k,
                    qdd_ref: q,
                },
            ) => {
                u0_nm.clone_from(u);
                k4.clone_from(k);
                qdd_ref.clone_from(q);
            }
            (s, o) => *s = o.clone(),
        }
    }

    /// Empties `self` (it becomes `Disabled`) and hands back its vectors for reuse: the
    /// values (or `u0_nm`), then `k4` and `qdd_ref` (empty for the other kinds).
    pub fn take_buffers(&mut self) -> [Vec<f64>; 3] {
        use ActuatorCommand as C;
        let mut bufs = match std::mem::replace(self, C::Disabled) {
            C::Disabled => [Vec::new(), Vec::new(), Vec::new()],
            C::Torque(v) | C::Acceleration(v) | C::Velocity(v) => [v, Vec::new(), Vec::new()],
            C::AccelLoop { u0_nm, k4, qdd_ref } => [u0_nm, k4, qdd_ref],
        };
        bufs.iter_mut().for_each(Vec::clear);
        bufs
    }
}

/// The true state of a plant's joints, in SI units (rad, rad/s, rad/s², N·m; m for `x`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointSample {
    /// Joint names, in the plant's order ([`SimPlant::joint_names`]).
    pub names: Vec<String>,
    /// Positions, rad (m for the balancer's `x`).
    pub position: Vec<f64>,
    /// Velocities, rad/s (m/s).
    pub velocity: Vec<f64>,
    /// Accelerations, rad/s² (m/s²).
    pub acceleration: Vec<f64>,
    /// Applied efforts: joint torques, N·m (the balancer: its axle force, N, first, then
    /// 0 for the unactuated joints).
    pub effort: Vec<f64>,
}

impl JointSample {
    /// Overwrites every field, reusing the buffers: once the vectors have their length and
    /// `names` holds these names, this allocates nothing (a 1 kHz driver calls it per tick).
    pub fn fill(
        &mut self,
        names: &[&str],
        position: &[f64],
        velocity: &[f64],
        acceleration: &[f64],
        effort: &[f64],
    ) {
        if !self
            .names
            .iter()
            .map(String::as_str)
            .eq(names.iter().copied())
        {
            self.names.clear();
            self.names.extend(names.iter().map(|n| n.to_string()));
        }
        copy_into(&mut self.position, position);
        copy_into(&mut self.velocity, velocity);
        copy_into(&mut self.acceleration, acceleration);
        copy_into(&mut self.effort, effort);
    }

    /// `*self = other.clone()`, reusing the buffers (no allocation once they are big
    /// enough; the derived `clone_from` would allocate a fresh copy).
    pub fn copy_from(&mut self, other: &JointSample) {
        self.names.clone_from(&other.names);
        copy_into(&mut self.position, &other.position);
        copy_into(&mut self.velocity, &other.velocity);
        copy_into(&mut self.acceleration, &other.acceleration);
        copy_into(&mut self.effort, &other.effort);
    }
}

/// `dst = src`, keeping `dst`'s buffer.
fn copy_into(dst: &mut Vec<f64>, src: &[f64]) {
    dst.clear();
    dst.extend_from_slice(src);
}

/// Errors a plant reports instead of producing a bad state.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlantError {
    /// A command or state vector of the wrong length.
    #[error("command has {got} values, plant expects {expected}")]
    Dimension {
        /// The length the plant needs.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A command (or state) value is NaN or infinite.
    #[error("command value is not finite")]
    NonFinite,
    /// The plant has no actuators for this kind of command ([`ActuatorCommand::kind`]).
    #[error("command mode {0} is not supported by this plant")]
    Unsupported(&'static str),
    /// Integration produced a non-finite state (the step is not taken).
    #[error("state diverged (non-finite) at t = {t_s} s")]
    Diverged {
        /// Simulated time of the step that diverged, s.
        t_s: f64,
    },
    /// A time step that is negative, NaN or infinite.
    #[error("time step {dt_s} s is not finite and >= 0")]
    BadTimeStep {
        /// The step given, s.
        dt_s: f64,
    },
}

/// A simulated plant with its actuators, stepped one control period at a time.
pub trait SimPlant: Send {
    /// Short identifier: "arm3", "arm2" or "balancer".
    fn name(&self) -> &str;
    /// Names of the joints in `JointSample` order. The balancer uses
    /// ["x", "theta1", "theta2", "psi"] (axle position m, tilts rad, heading rad).
    fn joint_names(&self) -> Vec<String>;
    /// Number of actuator inputs the commands must carry.
    fn actuator_count(&self) -> usize;
    /// Reset to a state; `q0`/`qd0` follow `joint_names()`.
    fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError>;
    /// Integrate over `dt_s` with the command held (internal RK4 substeps).
    fn step(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), PlantError>;
    /// The true joint state now, into a caller-owned sample whose buffers are reused
    /// (see [`JointSample::fill`]): no allocation once `out` has been filled once.
    fn sample_into(&self, out: &mut JointSample);
    /// The true joint state now, in a new sample (allocates; see [`Self::sample_into`]).
    fn sample(&self) -> JointSample {
        let mut s = JointSample::default();
        self.sample_into(&mut s);
        s
    }
    /// Simulated time since the last reset, s.
    fn time_s(&self) -> f64;
}

/// `v = s`, in `v`'s allocation when it is large enough.
fn refill(v: &mut Vec<f64>, s: &[f64]) {
    v.clear();
    v.extend_from_slice(s);
}

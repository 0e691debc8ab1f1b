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
        u0_nm: Vec<f64>,
        k4: Vec<f64>,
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
}

/// The true state of a plant's joints, in SI units (rad, rad/s, rad/s², N·m; m for `x`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointSample {
    pub names: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub acceleration: Vec<f64>,
    pub effort: Vec<f64>,
}

/// Errors a plant reports instead of producing a bad state.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlantError {
    #[error("command has {got} values, plant expects {expected}")]
    Dimension { expected: usize, got: usize },
    #[error("command value is not finite")]
    NonFinite,
    #[error("command mode {0} is not supported by this plant")]
    Unsupported(&'static str),
    #[error("state diverged (non-finite) at t = {t_s} s")]
    Diverged { t_s: f64 },
    #[error("time step {dt_s} s is not finite and >= 0")]
    BadTimeStep { dt_s: f64 },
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
    /// The true joint state now.
    fn sample(&self) -> JointSample;
    /// Simulated time since the last reset, s.
    fn time_s(&self) -> f64;
}

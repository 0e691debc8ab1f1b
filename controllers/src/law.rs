//! The control-law interface: a law is a pure struct that maps (measured state, setpoint, dt) to
//! one actuator command, like a ros2_controllers controller's `update`. Fixed-size nalgebra
//! vectors (const generic `N`) keep the hot path allocation-free; [`crate::DynLaw`] wraps any law
//! for the LCM process and offline replay.

use nalgebra::SVector;
use spine_sim::ActuatorCommand;

/// Measured joint state, SI units (rad, rad/s, rad/s²; m, m/s for the balancer's x).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State<const N: usize> {
    /// Measured positions q.
    pub q: SVector<f64, N>,
    /// Measured velocities q̇.
    pub qd: SVector<f64, N>,
    /// Measured acceleration; in a sampled loop this is necessarily the previous period's.
    /// Only the naive acceleration-feedback law reads it.
    pub qdd: SVector<f64, N>,
}

impl<const N: usize> State<N> {
    /// The state `q`, `q̇` with no measured acceleration (zeros).
    pub fn new(q: SVector<f64, N>, qd: SVector<f64, N>) -> Self {
        Self {
            q,
            qd,
            qdd: SVector::zeros(),
        }
    }
}

/// Desired joint trajectory point q*, q̇*, q̈*.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference<const N: usize> {
    /// Desired positions q*.
    pub q: SVector<f64, N>,
    /// Desired velocities q̇*.
    pub qd: SVector<f64, N>,
    /// Desired accelerations q̈* (the feedforward).
    pub qdd: SVector<f64, N>,
}

impl<const N: usize> Reference<N> {
    /// The point q*, q̇*, q̈*.
    pub fn new(q: SVector<f64, N>, qd: SVector<f64, N>, qdd: SVector<f64, N>) -> Self {
        Self { q, qd, qdd }
    }
    /// A constant setpoint (zero velocity and acceleration).
    pub fn hold(q: SVector<f64, N>) -> Self {
        Self {
            q,
            qd: SVector::zeros(),
            qdd: SVector::zeros(),
        }
    }
}

/// What a law commands for one control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command<const N: usize> {
    /// Joint torques, N·m.
    Torque(SVector<f64, N>),
    /// The actuator's inner acceleration loop (MODELS.md A): the servo solves
    /// `(M + K4) q̈ = u0 + K4 q̈* − C q̇ − g`.
    AccelLoop {
        /// The outer law's torque u0, N·m.
        u0_nm: SVector<f64, N>,
        /// Diagonal of K4, kg·m².
        k4: SVector<f64, N>,
        /// The desired acceleration q̈* the loop tracks, rad/s².
        qdd_ref: SVector<f64, N>,
    },
    /// Wheel (axle-point) accelerations for the balancer, m/s².
    WheelAccel {
        /// Left wheel, m/s².
        left_mps2: f64,
        /// Right wheel, m/s².
        right_mps2: f64,
    },
}

impl<const N: usize> Command<N> {
    /// The plant/driver representation.
    pub fn to_actuator(&self) -> ActuatorCommand {
        match self {
            Command::Torque(t) => ActuatorCommand::Torque(t.iter().cloned().collect()),
            Command::AccelLoop { u0_nm, k4, qdd_ref } => ActuatorCommand::AccelLoop {
                u0_nm: u0_nm.iter().cloned().collect(),
                k4: k4.iter().cloned().collect(),
                qdd_ref: qdd_ref.iter().cloned().collect(),
            },
            Command::WheelAccel {
                left_mps2,
                right_mps2,
            } => ActuatorCommand::Acceleration(vec![*left_mps2, *right_mps2]),
        }
    }

    /// [`Self::to_actuator`] into `out`, reusing its vectors when it already is a command
    /// of the same kind: the live controller's path allocates nothing per step.
    pub fn write_actuator(&self, out: &mut ActuatorCommand) {
        match self {
            Command::Torque(t) => out.set_torque(t.as_slice()),
            Command::AccelLoop { u0_nm, k4, qdd_ref } => {
                out.set_accel_loop(u0_nm.as_slice(), k4.as_slice(), qdd_ref.as_slice())
            }
            Command::WheelAccel {
                left_mps2,
                right_mps2,
            } => out.set_acceleration(&[*left_mps2, *right_mps2]),
        }
    }

    /// The sum of what the law computed: the torques, u0 (K4 and q̈* are its gains and
    /// reference), or the two wheel accelerations. One number that depends on every output,
    /// for a benchmark to consume so that no step is optimised away.
    pub fn sum(&self) -> f64 {
        match self {
            Command::Torque(t) => t.sum(),
            Command::AccelLoop { u0_nm, .. } => u0_nm.sum(),
            Command::WheelAccel {
                left_mps2,
                right_mps2,
            } => left_mps2 + right_mps2,
        }
    }

    /// Torque vector if this is a torque command (zeros otherwise); used for peak-|τ| metrics.
    pub fn torque(&self) -> Option<SVector<f64, N>> {
        match self {
            Command::Torque(t) => Some(*t),
            _ => None,
        }
    }
}

/// A control law: state, setpoint and period in, command out.
pub trait Law<const N: usize>: Send {
    /// Short identifier, e.g. "pct".
    fn name(&self) -> &'static str;
    /// One control step. `dt_s` is the control period; stateless laws ignore it.
    fn step(&mut self, x: &State<N>, r: &Reference<N>, dt_s: f64) -> Command<N>;
    /// Forget any internal state (filters, integrators).
    fn reset(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn sum_adds_what_the_law_computed() {
        assert_eq!(Command::Torque(Vector2::new(1.5, -0.5)).sum(), 1.0);
        let accel = Command::AccelLoop {
            u0_nm: Vector2::new(2.0, 3.0),
            k4: Vector2::new(100.0, 100.0),
            qdd_ref: Vector2::new(7.0, 7.0),
        };
        assert_eq!(accel.sum(), 5.0);
        let wheels = Command::<4>::WheelAccel {
            left_mps2: 0.25,
            right_mps2: 0.5,
        };
        assert_eq!(wheels.sum(), 0.75);
    }
}

//! `SimPlant` implementations for arm3, arm2 and the balancer: true state, zero-order hold of
//! the command over the control period with internal RK4 substeps (default 4), validation of
//! every command (dimension, finiteness → `PlantError`, never a panic), and `Diverged` when the
//! state would become non-finite (the state is then left at its value before the step).
//!
//! Each plant is also usable directly, without `dyn`, for fast experiments:
//! `Arm3Plant::step_torque`, `Arm3Plant::step_accel_loop`, `Arm2Plant::step_torque`,
//! `BalancerPlant::step_wheel_accel`, `BalancerPlant::step_free`.
//!
//! What the three share (state layout, validation, hold-and-integrate, sampling) is written once,
//! in `JointState`; each plant states only its dynamics and which commands it accepts.

use crate::arm2::{Arm2, StickModel};
use crate::arm3::{Arm3, Arm3Trig};
use crate::balancer::Balancer;
use crate::integrate::zoh_rk4;
use crate::plant::{ActuatorCommand, JointSample, PlantError, SimPlant};
use crate::trig::SinCosNear;
use nalgebra::{SVector, Vector2, Vector3};

/// Default number of RK4 substeps per control period.
pub const DEFAULT_SUBSTEPS: usize = 4;

fn check_dt(dt_s: f64) -> Result<(), PlantError> {
    if dt_s.is_finite() && dt_s >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::BadTimeStep { dt_s })
    }
}

/// A command or state slice as a vector: exactly `N` values, all finite.
fn vector<const N: usize>(v: &[f64]) -> Result<SVector<f64, N>, PlantError> {
    if v.len() != N {
        return Err(PlantError::Dimension {
            expected: N,
            got: v.len(),
        });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PlantError::NonFinite);
    }
    Ok(SVector::from_column_slice(v))
}

/// Finite torques `tau_nm`, saturated at ±`limit_nm` when there is a limit.
fn limit_torque<const N: usize>(
    tau_nm: &SVector<f64, N>,
    limit_nm: &Option<SVector<f64, N>>,
) -> Result<SVector<f64, N>, PlantError> {
    if tau_nm.iter().any(|v| !v.is_finite()) {
        return Err(PlantError::NonFinite);
    }
    Ok(match limit_nm {
        Some(l) => SVector::from_fn(|i, _| tau_nm[i].max(-l[i]).min(l[i])),
        None => *tau_nm,
    })
}

/// The error for a command mode the plant does not have.
fn unsupported(cmd: &ActuatorCommand) -> PlantError {
    PlantError::Unsupported(match cmd {
        ActuatorCommand::Disabled => "Disabled",
        ActuatorCommand::Torque(_) => "Torque",
        ActuatorCommand::AccelLoop { .. } => "AccelLoop",
        ActuatorCommand::Acceleration(_) => "Acceleration",
        ActuatorCommand::Velocity(_) => "Velocity",
    })
}

/// Integrates `ẋ = f(x)` over `dt_s` in `n` RK4 substeps; restores nothing, only reports.
fn advance<const N: usize, F>(
    x: &SVector<f64, N>,
    t_s: f64,
    dt_s: f64,
    n: usize,
    mut f: F,
) -> Result<SVector<f64, N>, PlantError>
where
    F: FnMut(&SVector<f64, N>) -> SVector<f64, N>,
{
    let mut g = |_t: f64, x: &SVector<f64, N>, _u: &()| f(x);
    let xn = zoh_rk4(&mut g, t_s, x, &(), dt_s, n);
    if xn.iter().all(|v| v.is_finite()) {
        Ok(xn)
    } else {
        Err(PlantError::Diverged { t_s: t_s + dt_s })
    }
}

/// Joint names of each plant, in `JointSample` order.
const ARM3_JOINTS: [&str; 3] = ["q1", "q2", "q3"];
const ARM2_JOINTS: [&str; 2] = ["q1", "q2"];
const BALANCER_JOINTS: [&str; 4] = ["x", "theta1", "theta2", "psi"];

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// What every plant keeps and does alike: the state `x = [position; velocity]` (`N` each,
/// `S = 2·N` in all), the time since the last reset, the substep count, and what the last
/// step left behind: the acceleration and the plant's effort `E` (joint torques, axle force).
#[derive(Clone, Debug)]
struct JointState<const N: usize, const S: usize, E> {
    x: SVector<f64, S>,
    acc: SVector<f64, N>,
    effort: E,
    t_s: f64,
    substeps: usize,
}

impl<const N: usize, const S: usize, E: Copy + Default> JointState<N, S, E> {
    /// Refuses, at compile time, a state that is not position and velocity of `N` each.
    const HALVES: () = assert!(S == 2 * N, "state must be [position; velocity]");

    /// At rest at position 0, `DEFAULT_SUBSTEPS` substeps.
    fn new() -> Self {
        let () = Self::HALVES;
        Self {
            x: SVector::zeros(),
            acc: SVector::zeros(),
            effort: E::default(),
            t_s: 0.0,
            substeps: DEFAULT_SUBSTEPS,
        }
    }

    /// At least 1.
    fn set_substeps(&mut self, n: usize) {
        self.substeps = n.max(1);
    }

    fn position(&self) -> SVector<f64, N> {
        self.x.fixed_rows::<N>(0).into()
    }

    fn velocity(&self) -> SVector<f64, N> {
        self.x.fixed_rows::<N>(N).into()
    }

    /// Sets the state (validated) and zeroes time, acceleration and effort.
    fn set_state(&mut self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> Result<(), PlantError> {
        if q.iter().chain(qd.iter()).any(|v| !v.is_finite()) {
            return Err(PlantError::NonFinite);
        }
        self.x = SVector::from_fn(|i, _| if i < N { q[i] } else { qd[i - N] });
        self.t_s = 0.0;
        self.acc = SVector::zeros();
        self.effort = E::default();
        Ok(())
    }

    /// `SimPlant::reset`: `N` finite positions and velocities.
    fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError> {
        let q = vector::<N>(q0)?;
        let qd = vector::<N>(qd0)?;
        self.set_state(&q, &qd)
    }

    /// Integrates `ẋ = [velocity; acceleration]` over `dt_s` in RK4 substeps, where
    /// `eval(base, x)` gives the acceleration and effort under the held command; `base` holds
    /// sin/cos of the state entries `angles` at the start of the period (libm once per period,
    /// see [`SinCosNear`]). On success the state, the end-of-step `eval` and the time advance;
    /// on `Diverged` (non-finite state) nothing does.
    fn hold<const K: usize, F>(
        &mut self,
        dt_s: f64,
        angles: [usize; K],
        eval: F,
    ) -> Result<(), PlantError>
    where
        F: Fn(&[SinCosNear; K], &SVector<f64, S>) -> (SVector<f64, N>, E),
    {
        check_dt(dt_s)?;
        let base = angles.map(|i| SinCosNear::new(self.x[i]));
        let xn = advance(&self.x, self.t_s, dt_s, self.substeps, |x| {
            let (acc, _) = eval(&base, x);
            SVector::from_fn(|i, _| if i < N { x[i + N] } else { acc[i - N] })
        })?;
        (self.acc, self.effort) = eval(&base, &xn);
        self.x = xn;
        self.t_s += dt_s;
        Ok(())
    }

    /// `SimPlant::sample_into`, with the plant's joint names and effort.
    fn sample_into(&self, names: &[&str], effort: &[f64], out: &mut JointSample) {
        out.fill(
            names,
            self.position().as_slice(),
            self.velocity().as_slice(),
            self.acc.as_slice(),
            effort,
        );
    }
}

// ---------------------------------------------------------------------------------------------
// arm3

/// The input an arm3 derivative evaluation holds.
#[derive(Clone, Copy, Debug)]
enum Arm3Input {
    Torque(Vector3<f64>),
    Accel {
        u0: Vector3<f64>,
        k4: Vector3<f64>,
        qdd_ref: Vector3<f64>,
    },
}

/// The 3-DOF arm plant. State [q; q̇].
#[derive(Clone, Debug)]
pub struct Arm3Plant {
    /// The arm's dynamics model.
    pub model: Arm3,
    /// Effort: joint torques, N·m.
    state: JointState<3, 6, Vector3<f64>>,
    torque_limit_nm: Option<Vector3<f64>>,
}

impl Arm3Plant {
    /// At rest at q = 0, 4 substeps, no torque limits.
    pub fn new(model: Arm3) -> Self {
        Self {
            model,
            state: JointState::new(),
            torque_limit_nm: None,
        }
    }

    /// Sets the number of RK4 substeps per `step` (at least 1).
    pub fn with_substeps(mut self, n: usize) -> Self {
        self.state.set_substeps(n);
        self
    }

    /// Saturates commanded torques (torque mode) at ±limit, N·m, e.g. the motors' peak torque.
    pub fn with_torque_limit(mut self, limit_nm: Option<Vector3<f64>>) -> Self {
        self.torque_limit_nm = limit_nm.map(|l| l.abs());
        self
    }

    /// Joint positions q now, rad.
    pub fn q(&self) -> Vector3<f64> {
        self.state.position()
    }
    /// Joint velocities q̇ now, rad/s.
    pub fn qd(&self) -> Vector3<f64> {
        self.state.velocity()
    }
    /// Acceleration at the end of the last step with the held command, rad/s².
    pub fn qdd(&self) -> Vector3<f64> {
        self.state.acc
    }
    /// Joint torque applied at the end of the last step, N·m.
    pub fn torque(&self) -> Vector3<f64> {
        self.state.effort
    }

    /// Sets the state directly (validated).
    pub fn set_state(&mut self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Result<(), PlantError> {
        self.state.set_state(q, qd)
    }

    /// q̈ and the joint torque at state `x` under `input`.
    #[inline]
    fn eval(
        model: &Arm3,
        base: &[SinCosNear; 3],
        x: &SVector<f64, 6>,
        input: &Arm3Input,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let q = Vector3::new(x[0], x[1], x[2]);
        let qd = Vector3::new(x[3], x[4], x[5]);
        let nan = Vector3::from_element(f64::NAN);
        let t = Arm3Trig::near(base, &q);
        match input {
            Arm3Input::Torque(tau) => {
                let qdd = model.forward_dynamics_trig(&t, &qd, tau).unwrap_or(nan);
                (qdd, *tau)
            }
            Arm3Input::Accel { u0, k4, qdd_ref } => {
                let m = model.mass_matrix_trig(&t);
                let bias = model.coriolis_times_qd_trig(&t, &qd)
                    + model.gravity_trig(&t)
                    + model.damping_times_qd(&qd);
                let mut mk = m;
                for i in 0..3 {
                    mk[(i, i)] += k4[i];
                }
                let rhs = u0 + k4.component_mul(qdd_ref) - bias;
                match crate::linalg::solve_sym3(&mk, &rhs) {
                    Some(qdd) => (qdd, u0 - k4.component_mul(&(qdd - qdd_ref))),
                    None => (nan, nan),
                }
            }
        }
    }

    fn run(&mut self, input: Arm3Input, dt_s: f64) -> Result<(), PlantError> {
        let model = &self.model;
        self.state.hold(dt_s, [0, 1, 2], |base, x| {
            Self::eval(model, base, x, &input)
        })
    }

    /// Holds joint torques `tau_nm` over `dt_s`.
    pub fn step_torque(&mut self, tau_nm: &Vector3<f64>, dt_s: f64) -> Result<(), PlantError> {
        let tau = limit_torque(tau_nm, &self.torque_limit_nm)?;
        self.run(Arm3Input::Torque(tau), dt_s)
    }

    /// Holds the acceleration-loop command (u0, K4 diagonal, q̈*) over `dt_s`; the amplifier
    /// solves `(M + K4) q̈ = u0 + K4 q̈* − C q̇ − g` exactly at every evaluation.
    pub fn step_accel_loop(
        &mut self,
        u0_nm: &Vector3<f64>,
        k4: &Vector3<f64>,
        qdd_ref: &Vector3<f64>,
        dt_s: f64,
    ) -> Result<(), PlantError> {
        if u0_nm
            .iter()
            .chain(k4.iter())
            .chain(qdd_ref.iter())
            .any(|v| !v.is_finite())
        {
            return Err(PlantError::NonFinite);
        }
        self.run(
            Arm3Input::Accel {
                u0: *u0_nm,
                k4: *k4,
                qdd_ref: *qdd_ref,
            },
            dt_s,
        )
    }

    /// Total mechanical energy now, J.
    pub fn energy(&self) -> f64 {
        self.model.energy(&self.q(), &self.qd())
    }
}

impl SimPlant for Arm3Plant {
    fn name(&self) -> &str {
        "arm3"
    }
    fn joint_names(&self) -> Vec<String> {
        names(&ARM3_JOINTS)
    }
    fn actuator_count(&self) -> usize {
        3
    }
    fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError> {
        self.state.reset(q0, qd0)
    }
    fn step(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), PlantError> {
        match cmd {
            ActuatorCommand::Disabled => self.step_torque(&Vector3::zeros(), dt_s),
            ActuatorCommand::Torque(t) => self.step_torque(&vector(t)?, dt_s),
            ActuatorCommand::AccelLoop { u0_nm, k4, qdd_ref } => {
                let (u0_nm, k4, qdd_ref) =
                    (vector::<3>(u0_nm)?, vector::<3>(k4)?, vector::<3>(qdd_ref)?);
                if k4.iter().any(|&k| k < 0.0) {
                    return Err(PlantError::Unsupported("AccelLoop with negative K4"));
                }
                self.step_accel_loop(&u0_nm, &k4, &qdd_ref, dt_s)
            }
            other => Err(unsupported(other)),
        }
    }
    fn sample_into(&self, out: &mut JointSample) {
        self.state
            .sample_into(&ARM3_JOINTS, self.state.effort.as_slice(), out);
    }
    fn time_s(&self) -> f64 {
        self.state.t_s
    }
}

// ---------------------------------------------------------------------------------------------
// arm2

/// The 2-DOF arm plant with Karnopp Coulomb friction (optional). State [q; q̇].
#[derive(Clone, Debug)]
pub struct Arm2Plant {
    /// The arm's dynamics model.
    pub model: Arm2,
    /// Stick model; `None` disables Coulomb friction entirely.
    pub stick: Option<StickModel>,
    /// Effort: joint torques, N·m.
    state: JointState<2, 4, Vector2<f64>>,
    torque_limit_nm: Option<Vector2<f64>>,
}

impl Arm2Plant {
    /// At rest at q = 0, with Coulomb friction (default Karnopp band), 4 substeps.
    pub fn new(model: Arm2) -> Self {
        Self {
            model,
            stick: Some(StickModel::default()),
            state: JointState::new(),
            torque_limit_nm: None,
        }
    }

    /// Sets the number of RK4 substeps per `step` (at least 1).
    pub fn with_substeps(mut self, n: usize) -> Self {
        self.state.set_substeps(n);
        self
    }

    /// `None` removes Coulomb friction (viscous D stays as in the parameters).
    pub fn with_stick(mut self, stick: Option<StickModel>) -> Self {
        self.stick = stick;
        self
    }

    /// Saturates commanded torques at ±|limit|, N·m.
    pub fn with_torque_limit(mut self, limit_nm: Option<Vector2<f64>>) -> Self {
        self.torque_limit_nm = limit_nm.map(|l| l.abs());
        self
    }

    /// Joint positions q now, rad.
    pub fn q(&self) -> Vector2<f64> {
        self.state.position()
    }
    /// Joint velocities q̇ now, rad/s.
    pub fn qd(&self) -> Vector2<f64> {
        self.state.velocity()
    }
    /// Acceleration at the end of the last step with the held command, rad/s².
    pub fn qdd(&self) -> Vector2<f64> {
        self.state.acc
    }
    /// Joint torque applied at the end of the last step (friction not included), N·m.
    pub fn torque(&self) -> Vector2<f64> {
        self.state.effort
    }

    /// Sets the state directly (validated).
    pub fn set_state(&mut self, q: &Vector2<f64>, qd: &Vector2<f64>) -> Result<(), PlantError> {
        self.state.set_state(q, qd)
    }

    /// q̈ at state `x` under joint torques `tau`.
    #[inline]
    fn accel(
        model: &Arm2,
        stick: Option<&StickModel>,
        base: &[SinCosNear; 2],
        x: &SVector<f64, 4>,
        tau: &Vector2<f64>,
    ) -> Vector2<f64> {
        let (s1, c1) = base[0].sin_cos(x[0]);
        let (s2, c2) = base[1].sin_cos(x[1]);
        let qd = Vector2::new(x[2], x[3]);
        model
            .forward_dynamics_sc(s1, c1, s2, c2, &qd, tau, stick)
            .unwrap_or(Vector2::new(f64::NAN, f64::NAN))
    }

    /// Holds joint torques `tau_nm` over `dt_s`.
    pub fn step_torque(&mut self, tau_nm: &Vector2<f64>, dt_s: f64) -> Result<(), PlantError> {
        // A bad time step is reported before a bad torque (arm3 checks the other way round).
        check_dt(dt_s)?;
        let tau = limit_torque(tau_nm, &self.torque_limit_nm)?;
        let (model, stick) = (&self.model, self.stick.as_ref());
        self.state.hold(dt_s, [0, 1], |base, x| {
            (Self::accel(model, stick, base, x, &tau), tau)
        })
    }

    /// Total mechanical energy now, J.
    pub fn energy(&self) -> f64 {
        self.model.energy(&self.q(), &self.qd())
    }
}

impl SimPlant for Arm2Plant {
    fn name(&self) -> &str {
        "arm2"
    }
    fn joint_names(&self) -> Vec<String> {
        names(&ARM2_JOINTS)
    }
    fn actuator_count(&self) -> usize {
        2
    }
    fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError> {
        self.state.reset(q0, qd0)
    }
    fn step(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), PlantError> {
        match cmd {
            ActuatorCommand::Disabled => self.step_torque(&Vector2::zeros(), dt_s),
            ActuatorCommand::Torque(t) => self.step_torque(&vector(t)?, dt_s),
            other => Err(unsupported(other)),
        }
    }
    fn sample_into(&self, out: &mut JointSample) {
        self.state
            .sample_into(&ARM2_JOINTS, self.state.effort.as_slice(), out);
    }
    fn time_s(&self) -> f64 {
        self.state.t_s
    }
}

// ---------------------------------------------------------------------------------------------
// balancer

/// What the balancer's wheels do over one period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WheelInput {
    /// Commanded wheel ground-contact accelerations [a_L, a_R], m/s² (x is driven).
    Accel([f64; 2]),
    /// Motors unpowered, wheels free: zero wheel torque; the axle coasts with ẍ from the
    /// full 3-DOF Lagrangian (wheel inertia included), and the heading rate is kept (ψ̈ = 0).
    Free,
}

/// The balancer plant. State [x, θ1, θ2, ψ, ẋ, θ̇1, θ̇2, ψ̇].
#[derive(Clone, Debug)]
pub struct BalancerPlant {
    /// The robot's dynamics model.
    pub model: Balancer,
    /// Effort: the generalised axle force, N.
    state: JointState<4, 8, f64>,
}

impl BalancerPlant {
    /// Upright at rest, 4 substeps.
    pub fn new(model: Balancer) -> Self {
        Self {
            model,
            state: JointState::new(),
        }
    }

    /// Sets the number of RK4 substeps per `step` (at least 1).
    pub fn with_substeps(mut self, n: usize) -> Self {
        self.state.set_substeps(n);
        self
    }

    /// [x, θ1, θ2, ψ] (m, rad, rad, rad).
    pub fn position(&self) -> SVector<f64, 4> {
        self.state.position()
    }
    /// [ẋ, θ̇1, θ̇2, ψ̇].
    pub fn velocity(&self) -> SVector<f64, 4> {
        self.state.velocity()
    }
    /// [ẍ, θ̈1, θ̈2, ψ̈] at the end of the last step.
    pub fn acceleration(&self) -> SVector<f64, 4> {
        self.state.acc
    }
    /// The paper's 6-state z = [x, θ1, θ2, ẋ, θ̇1, θ̇2].
    pub fn z(&self) -> SVector<f64, 6> {
        let x = &self.state.x;
        SVector::<f64, 6>::new(x[0], x[1], x[2], x[4], x[5], x[6])
    }
    /// Wheel rotation angles [φ_L, φ_R], rad (for encoders).
    pub fn wheel_angles(&self) -> [f64; 2] {
        self.model.wheel_angles(self.state.x[0], self.state.x[3])
    }

    /// Sets position [x, θ1, θ2, ψ] and velocity.
    pub fn set_state(
        &mut self,
        pos: &SVector<f64, 4>,
        vel: &SVector<f64, 4>,
    ) -> Result<(), PlantError> {
        self.state.set_state(pos, vel)
    }

    /// Accelerations [ẍ, θ̈1, θ̈2, ψ̈] and the axle force for an input.
    #[inline]
    fn eval(
        model: &Balancer,
        base: &[SinCosNear; 2],
        x: &SVector<f64, 8>,
        input: &WheelInput,
    ) -> (SVector<f64, 4>, f64) {
        let th = Vector2::new(x[1], x[2]);
        let thd = Vector2::new(x[5], x[6]);
        let nan = SVector::<f64, 4>::from_element(f64::NAN);
        match input {
            WheelInput::Accel(w) => {
                let (xdd, psidd) = model.wheel_combine(*w);
                let (s1, c1) = base[0].sin_cos(x[1]);
                let (s2, c2) = base[1].sin_cos(x[2]);
                let sc = [s1, c1, s2, c2];
                match model.theta_accel_sc(sc, &th, &thd, xdd) {
                    Some(a) => (
                        SVector::<f64, 4>::new(xdd, a[0], a[1], psidd),
                        model.axle_force_sc(sc, &thd, xdd, &a),
                    ),
                    None => (nan, f64::NAN),
                }
            }
            WheelInput::Free => match model.free_accel(&th, &thd, 0.0) {
                Some(a) => (SVector::<f64, 4>::new(a[0], a[1], a[2], 0.0), 0.0),
                None => (nan, f64::NAN),
            },
        }
    }

    fn run(&mut self, input: WheelInput, dt_s: f64) -> Result<(), PlantError> {
        let model = &self.model;
        self.state
            .hold(dt_s, [1, 2], |base, x| Self::eval(model, base, x, &input))
    }

    /// Holds wheel accelerations [a_L, a_R] (m/s²) over `dt_s`.
    pub fn step_wheel_accel(&mut self, wheels_mps2: [f64; 2], dt_s: f64) -> Result<(), PlantError> {
        if wheels_mps2.iter().any(|v| !v.is_finite()) {
            return Err(PlantError::NonFinite);
        }
        self.run(WheelInput::Accel(wheels_mps2), dt_s)
    }

    /// Holds the paper's input u = ẍ (both wheels equal) over `dt_s`.
    pub fn step_axle_accel(&mut self, u_mps2: f64, dt_s: f64) -> Result<(), PlantError> {
        self.step_wheel_accel([u_mps2, u_mps2], dt_s)
    }

    /// Wheels free (motors disabled) over `dt_s`.
    pub fn step_free(&mut self, dt_s: f64) -> Result<(), PlantError> {
        self.run(WheelInput::Free, dt_s)
    }

    /// Ground-frame mechanical energy of (x, θ1, θ2), J.
    pub fn energy(&self) -> f64 {
        self.model.energy(&self.z())
    }
}

impl SimPlant for BalancerPlant {
    fn name(&self) -> &str {
        "balancer"
    }
    fn joint_names(&self) -> Vec<String> {
        names(&BALANCER_JOINTS)
    }
    fn actuator_count(&self) -> usize {
        2
    }
    fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError> {
        self.state.reset(q0, qd0)
    }
    fn step(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), PlantError> {
        match cmd {
            ActuatorCommand::Acceleration(a) => self.step_wheel_accel(vector::<2>(a)?.into(), dt_s),
            ActuatorCommand::Disabled => self.step_free(dt_s),
            other => Err(unsupported(other)),
        }
    }
    fn sample_into(&self, out: &mut JointSample) {
        let effort = [self.state.effort, 0.0, 0.0, 0.0];
        self.state.sample_into(&BALANCER_JOINTS, &effort, out);
    }
    fn time_s(&self) -> f64 {
        self.state.t_s
    }
}

// ---------------------------------------------------------------------------------------------

/// A plant with the paper's parameters and default options: "arm3", "arm2" or "balancer".
pub fn by_name(name: &str) -> Result<Box<dyn SimPlant>, crate::config::ConfigError> {
    match name {
        "arm3" => Ok(Box::new(Arm3Plant::new(Arm3::paper()))),
        "arm2" => Ok(Box::new(Arm2Plant::new(Arm2::paper()))),
        "balancer" => Ok(Box::new(BalancerPlant::new(Balancer::paper()))),
        other => Err(crate::config::ConfigError::UnknownRobot(other.to_string())),
    }
}

//! `SimPlant` implementations for arm3, arm2 and the balancer: true state, zero-order hold of
//! the command over the control period with internal RK4 substeps (default 4), validation of
//! every command (dimension, finiteness → `PlantError`, never a panic), and `Diverged` when the
//! state would become non-finite (the state is then left at its value before the step).
//!
//! Each plant is also usable directly, without `dyn`, for fast experiments:
//! `Arm3Plant::step_torque`, `Arm3Plant::step_accel_loop`, `Arm2Plant::step_torque`,
//! `BalancerPlant::step_wheel_accel`, `BalancerPlant::step_free`.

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

fn check_vals(v: &[f64], expected: usize) -> Result<(), PlantError> {
    if v.len() != expected {
        return Err(PlantError::Dimension {
            expected,
            got: v.len(),
        });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PlantError::NonFinite);
    }
    Ok(())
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

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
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
    pub model: Arm3,
    x: SVector<f64, 6>,
    qdd: Vector3<f64>,
    tau: Vector3<f64>,
    t_s: f64,
    substeps: usize,
    torque_limit_nm: Option<Vector3<f64>>,
}

impl Arm3Plant {
    /// At rest at q = 0, 4 substeps, no torque limits.
    pub fn new(model: Arm3) -> Self {
        Self {
            model,
            x: SVector::zeros(),
            qdd: Vector3::zeros(),
            tau: Vector3::zeros(),
            t_s: 0.0,
            substeps: DEFAULT_SUBSTEPS,
            torque_limit_nm: None,
        }
    }

    /// Sets the number of RK4 substeps per `step` (at least 1).
    pub fn with_substeps(mut self, n: usize) -> Self {
        self.substeps = n.max(1);
        self
    }

    /// Saturates commanded torques (torque mode) at ±limit, N·m, e.g. the motors' peak torque.
    pub fn with_torque_limit(mut self, limit_nm: Option<Vector3<f64>>) -> Self {
        self.torque_limit_nm = limit_nm.map(|l| l.abs());
        self
    }

    pub fn q(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into()
    }
    pub fn qd(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into()
    }
    /// Acceleration at the end of the last step with the held command, rad/s².
    pub fn qdd(&self) -> Vector3<f64> {
        self.qdd
    }
    /// Joint torque applied at the end of the last step, N·m.
    pub fn torque(&self) -> Vector3<f64> {
        self.tau
    }

    /// Sets the state directly (validated).
    pub fn set_state(&mut self, q: &Vector3<f64>, qd: &Vector3<f64>) -> Result<(), PlantError> {
        if q.iter().chain(qd.iter()).any(|v| !v.is_finite()) {
            return Err(PlantError::NonFinite);
        }
        self.x = SVector::from_fn(|i, _| if i < 3 { q[i] } else { qd[i - 3] });
        self.t_s = 0.0;
        self.qdd = Vector3::zeros();
        self.tau = Vector3::zeros();
        Ok(())
    }

    #[inline]
    fn eval(
        &self,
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
                let qdd = self
                    .model
                    .forward_dynamics_trig(&t, &qd, tau)
                    .unwrap_or(nan);
                (qdd, *tau)
            }
            Arm3Input::Accel { u0, k4, qdd_ref } => {
                let m = self.model.mass_matrix_trig(&t);
                let bias = self.model.coriolis_times_qd_trig(&t, &qd)
                    + self.model.gravity_trig(&t)
                    + self.model.damping_times_qd(&qd);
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
        check_dt(dt_s)?;
        let base = [
            SinCosNear::new(self.x[0]),
            SinCosNear::new(self.x[1]),
            SinCosNear::new(self.x[2]),
        ];
        let xn = advance(&self.x, self.t_s, dt_s, self.substeps, |x| {
            let (qdd, _) = self.eval(&base, x, &input);
            SVector::from_fn(|i, _| if i < 3 { x[i + 3] } else { qdd[i - 3] })
        })?;
        let (qdd, tau) = self.eval(&base, &xn, &input);
        self.x = xn;
        self.qdd = qdd;
        self.tau = tau;
        self.t_s += dt_s;
        Ok(())
    }

    /// Holds joint torques `tau_nm` over `dt_s`.
    pub fn step_torque(&mut self, tau_nm: &Vector3<f64>, dt_s: f64) -> Result<(), PlantError> {
        if tau_nm.iter().any(|v| !v.is_finite()) {
            return Err(PlantError::NonFinite);
        }
        let tau = match &self.torque_limit_nm {
            Some(l) => Vector3::from_fn(|i, _| tau_nm[i].max(-l[i]).min(l[i])),
            None => *tau_nm,
        };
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
        names(&["q1", "q2", "q3"])
    }
    fn actuator_count(&self) -> usize {
        3
    }
    fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError> {
        check_vals(q0, 3)?;
        check_vals(qd0, 3)?;
        self.set_state(
            &Vector3::from_column_slice(q0),
            &Vector3::from_column_slice(qd0),
        )
    }
    fn step(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), PlantError> {
        match cmd {
            ActuatorCommand::Disabled => self.step_torque(&Vector3::zeros(), dt_s),
            ActuatorCommand::Torque(t) => {
                check_vals(t, 3)?;
                self.step_torque(&Vector3::from_column_slice(t), dt_s)
            }
            ActuatorCommand::AccelLoop { u0_nm, k4, qdd_ref } => {
                check_vals(u0_nm, 3)?;
                check_vals(k4, 3)?;
                check_vals(qdd_ref, 3)?;
                if k4.iter().any(|&k| k < 0.0) {
                    return Err(PlantError::Unsupported("AccelLoop with negative K4"));
                }
                self.step_accel_loop(
                    &Vector3::from_column_slice(u0_nm),
                    &Vector3::from_column_slice(k4),
                    &Vector3::from_column_slice(qdd_ref),
                    dt_s,
                )
            }
            ActuatorCommand::Acceleration(_) => Err(PlantError::Unsupported("Acceleration")),
            ActuatorCommand::Velocity(_) => Err(PlantError::Unsupported("Velocity")),
        }
    }
    fn sample(&self) -> JointSample {
        JointSample {
            names: self.joint_names(),
            position: self.q().as_slice().to_vec(),
            velocity: self.qd().as_slice().to_vec(),
            acceleration: self.qdd.as_slice().to_vec(),
            effort: self.tau.as_slice().to_vec(),
        }
    }
    fn time_s(&self) -> f64 {
        self.t_s
    }
}

// ---------------------------------------------------------------------------------------------
// arm2

/// The 2-DOF arm plant with Karnopp Coulomb friction (optional). State [q; q̇].
#[derive(Clone, Debug)]
pub struct Arm2Plant {
    pub model: Arm2,
    /// Stick model; `None` disables Coulomb friction entirely.
    pub stick: Option<StickModel>,
    x: SVector<f64, 4>,
    qdd: Vector2<f64>,
    tau: Vector2<f64>,
    t_s: f64,
    substeps: usize,
    torque_limit_nm: Option<Vector2<f64>>,
}

impl Arm2Plant {
    /// At rest at q = 0, with Coulomb friction (default Karnopp band), 4 substeps.
    pub fn new(model: Arm2) -> Self {
        Self {
            model,
            stick: Some(StickModel::default()),
            x: SVector::zeros(),
            qdd: Vector2::zeros(),
            tau: Vector2::zeros(),
            t_s: 0.0,
            substeps: DEFAULT_SUBSTEPS,
            torque_limit_nm: None,
        }
    }

    pub fn with_substeps(mut self, n: usize) -> Self {
        self.substeps = n.max(1);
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

    pub fn q(&self) -> Vector2<f64> {
        Vector2::new(self.x[0], self.x[1])
    }
    pub fn qd(&self) -> Vector2<f64> {
        Vector2::new(self.x[2], self.x[3])
    }
    pub fn qdd(&self) -> Vector2<f64> {
        self.qdd
    }
    pub fn torque(&self) -> Vector2<f64> {
        self.tau
    }

    pub fn set_state(&mut self, q: &Vector2<f64>, qd: &Vector2<f64>) -> Result<(), PlantError> {
        if q.iter().chain(qd.iter()).any(|v| !v.is_finite()) {
            return Err(PlantError::NonFinite);
        }
        self.x = SVector::<f64, 4>::new(q[0], q[1], qd[0], qd[1]);
        self.t_s = 0.0;
        self.qdd = Vector2::zeros();
        self.tau = Vector2::zeros();
        Ok(())
    }

    #[inline]
    fn accel(
        &self,
        base: &[SinCosNear; 2],
        x: &SVector<f64, 4>,
        tau: &Vector2<f64>,
    ) -> Vector2<f64> {
        let (s1, c1) = base[0].sin_cos(x[0]);
        let (s2, c2) = base[1].sin_cos(x[1]);
        let qd = Vector2::new(x[2], x[3]);
        self.model
            .forward_dynamics_sc(s1, c1, s2, c2, &qd, tau, self.stick.as_ref())
            .unwrap_or(Vector2::new(f64::NAN, f64::NAN))
    }

    /// Holds joint torques `tau_nm` over `dt_s`.
    pub fn step_torque(&mut self, tau_nm: &Vector2<f64>, dt_s: f64) -> Result<(), PlantError> {
        check_dt(dt_s)?;
        if tau_nm.iter().any(|v| !v.is_finite()) {
            return Err(PlantError::NonFinite);
        }
        let tau = match &self.torque_limit_nm {
            Some(l) => Vector2::from_fn(|i, _| tau_nm[i].max(-l[i]).min(l[i])),
            None => *tau_nm,
        };
        let base = [SinCosNear::new(self.x[0]), SinCosNear::new(self.x[1])];
        let xn = advance(&self.x, self.t_s, dt_s, self.substeps, |x| {
            let a = self.accel(&base, x, &tau);
            SVector::<f64, 4>::new(x[2], x[3], a[0], a[1])
        })?;
        self.qdd = self.accel(&base, &xn, &tau);
        self.x = xn;
        self.tau = tau;
        self.t_s += dt_s;
        Ok(())
    }

    pub fn energy(&self) -> f64 {
        self.model.energy(&self.q(), &self.qd())
    }
}

impl SimPlant for Arm2Plant {
    fn name(&self) -> &str {
        "arm2"
    }
    fn joint_names(&self) -> Vec<String> {
        names(&["q1", "q2"])
    }
    fn actuator_count(&self) -> usize {
        2
    }
    fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError> {
        check_vals(q0, 2)?;
        check_vals(qd0, 2)?;
        self.set_state(
            &Vector2::from_column_slice(q0),
            &Vector2::from_column_slice(qd0),
        )
    }
    fn step(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), PlantError> {
        match cmd {
            ActuatorCommand::Disabled => self.step_torque(&Vector2::zeros(), dt_s),
            ActuatorCommand::Torque(t) => {
                check_vals(t, 2)?;
                self.step_torque(&Vector2::from_column_slice(t), dt_s)
            }
            ActuatorCommand::AccelLoop { .. } => Err(PlantError::Unsupported("AccelLoop")),
            ActuatorCommand::Acceleration(_) => Err(PlantError::Unsupported("Acceleration")),
            ActuatorCommand::Velocity(_) => Err(PlantError::Unsupported("Velocity")),
        }
    }
    fn sample(&self) -> JointSample {
        JointSample {
            names: self.joint_names(),
            position: self.q().as_slice().to_vec(),
            velocity: self.qd().as_slice().to_vec(),
            acceleration: self.qdd.as_slice().to_vec(),
            effort: self.tau.as_slice().to_vec(),
        }
    }
    fn time_s(&self) -> f64 {
        self.t_s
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
    pub model: Balancer,
    x: SVector<f64, 8>,
    acc: SVector<f64, 4>,
    axle_force_n: f64,
    t_s: f64,
    substeps: usize,
}

impl BalancerPlant {
    /// Upright at rest, 4 substeps.
    pub fn new(model: Balancer) -> Self {
        Self {
            model,
            x: SVector::zeros(),
            acc: SVector::zeros(),
            axle_force_n: 0.0,
            t_s: 0.0,
            substeps: DEFAULT_SUBSTEPS,
        }
    }

    pub fn with_substeps(mut self, n: usize) -> Self {
        self.substeps = n.max(1);
        self
    }

    /// [x, θ1, θ2, ψ] (m, rad, rad, rad).
    pub fn position(&self) -> SVector<f64, 4> {
        self.x.fixed_rows::<4>(0).into()
    }
    /// [ẋ, θ̇1, θ̇2, ψ̇].
    pub fn velocity(&self) -> SVector<f64, 4> {
        self.x.fixed_rows::<4>(4).into()
    }
    /// [ẍ, θ̈1, θ̈2, ψ̈] at the end of the last step.
    pub fn acceleration(&self) -> SVector<f64, 4> {
        self.acc
    }
    /// The paper's 6-state z = [x, θ1, θ2, ẋ, θ̇1, θ̇2].
    pub fn z(&self) -> SVector<f64, 6> {
        let x = &self.x;
        SVector::<f64, 6>::new(x[0], x[1], x[2], x[4], x[5], x[6])
    }
    /// Generalised axle force (total over both wheels) at the end of the last step, N.
    pub fn axle_force_n(&self) -> f64 {
        self.axle_force_n
    }
    /// Wheel rotation angles [φ_L, φ_R], rad (for encoders).
    pub fn wheel_angles(&self) -> [f64; 2] {
        self.model.wheel_angles(self.x[0], self.x[3])
    }

    /// Sets position [x, θ1, θ2, ψ] and velocity.
    pub fn set_state(
        &mut self,
        pos: &SVector<f64, 4>,
        vel: &SVector<f64, 4>,
    ) -> Result<(), PlantError> {
        if pos.iter().chain(vel.iter()).any(|v| !v.is_finite()) {
            return Err(PlantError::NonFinite);
        }
        self.x = SVector::from_fn(|i, _| if i < 4 { pos[i] } else { vel[i - 4] });
        self.t_s = 0.0;
        self.acc = SVector::zeros();
        self.axle_force_n = 0.0;
        Ok(())
    }

    /// Accelerations [ẍ, θ̈1, θ̈2, ψ̈] and the axle force for an input.
    #[inline]
    fn eval(
        &self,
        base: &[SinCosNear; 2],
        x: &SVector<f64, 8>,
        input: &WheelInput,
    ) -> (SVector<f64, 4>, f64) {
        let th = Vector2::new(x[1], x[2]);
        let thd = Vector2::new(x[5], x[6]);
        let nan = SVector::<f64, 4>::from_element(f64::NAN);
        match input {
            WheelInput::Accel(w) => {
                let (xdd, psidd) = self.model.wheel_combine(*w);
                let (s1, c1) = base[0].sin_cos(x[1]);
                let (s2, c2) = base[1].sin_cos(x[2]);
                let sc = [s1, c1, s2, c2];
                match self.model.theta_accel_sc(sc, &th, &thd, xdd) {
                    Some(a) => (
                        SVector::<f64, 4>::new(xdd, a[0], a[1], psidd),
                        self.model.axle_force_sc(sc, &thd, xdd, &a),
                    ),
                    None => (nan, f64::NAN),
                }
            }
            WheelInput::Free => match self.model.free_accel(&th, &thd, 0.0) {
                Some(a) => (SVector::<f64, 4>::new(a[0], a[1], a[2], 0.0), 0.0),
                None => (nan, f64::NAN),
            },
        }
    }

    fn run(&mut self, input: WheelInput, dt_s: f64) -> Result<(), PlantError> {
        check_dt(dt_s)?;
        let base = [SinCosNear::new(self.x[1]), SinCosNear::new(self.x[2])];
        let xn = advance(&self.x, self.t_s, dt_s, self.substeps, |x| {
            let (a, _) = self.eval(&base, x, &input);
            SVector::from_fn(|i, _| if i < 4 { x[i + 4] } else { a[i - 4] })
        })?;
        let (a, f) = self.eval(&base, &xn, &input);
        self.x = xn;
        self.acc = a;
        self.axle_force_n = f;
        self.t_s += dt_s;
        Ok(())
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
        names(&["x", "theta1", "theta2", "psi"])
    }
    fn actuator_count(&self) -> usize {
        2
    }
    fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError> {
        check_vals(q0, 4)?;
        check_vals(qd0, 4)?;
        self.set_state(
            &SVector::<f64, 4>::from_column_slice(q0),
            &SVector::<f64, 4>::from_column_slice(qd0),
        )
    }
    fn step(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), PlantError> {
        match cmd {
            ActuatorCommand::Acceleration(a) => {
                check_vals(a, 2)?;
                self.step_wheel_accel([a[0], a[1]], dt_s)
            }
            ActuatorCommand::Disabled => self.step_free(dt_s),
            ActuatorCommand::Torque(_) => Err(PlantError::Unsupported("Torque")),
            ActuatorCommand::AccelLoop { .. } => Err(PlantError::Unsupported("AccelLoop")),
            ActuatorCommand::Velocity(_) => Err(PlantError::Unsupported("Velocity")),
        }
    }
    fn sample(&self) -> JointSample {
        JointSample {
            names: self.joint_names(),
            position: self.position().as_slice().to_vec(),
            velocity: self.velocity().as_slice().to_vec(),
            acceleration: self.acc.as_slice().to_vec(),
            effort: vec![self.axle_force_n, 0.0, 0.0, 0.0],
        }
    }
    fn time_s(&self) -> f64 {
        self.t_s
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

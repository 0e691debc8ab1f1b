//! The hardware-adapter trait every driver backend implements, and the simulated backend.
//!
//! A driver process owns one [`Backend`]. Each period it calls [`Backend::read_into`], publishes
//! the sample, asks the [`crate::Supervisor`] what to apply, and hands that to
//! [`Backend::write`]. The real backends implement the same trait: [`crate::serial`] (a
//! motor-controller board over `spine-proto`) and [`crate::linux`] (counter/PWM sysfs and
//! GPIO); nothing here knows about LCM.
//!
//! Life cycle: `Closed --open()--> Open --enable()--> Enabled --disable()--> Open`.
//! While `Open` but not enabled, `write` applies zero torque whatever it is given (the
//! amplifier is off) and, for a simulated plant, still advances time.

use spine_sim::{ActuatorCommand, JointSample, SimPlant};

use crate::error::DriverError;

/// Where a backend is in its life cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lifecycle {
    /// Not opened: no I/O possible.
    Closed,
    /// Opened and configured; the amplifier is off (zero torque).
    Open,
    /// Amplifier on: `write` applies the commands it is given.
    Enabled,
}

/// One robot's actuators and sensors, simulated or real. Object-safe: drivers hold a
/// `Box<dyn Backend>`.
pub trait Backend: Send {
    /// Short identifier, e.g. "arm3", "arm2", "balancer", or a device name.
    fn name(&self) -> &str;
    /// Names of the joints in [`JointSample`] order.
    fn joint_names(&self) -> Vec<String>;
    /// Number of actuator inputs a command must carry.
    fn actuator_count(&self) -> usize;
    /// Where the backend is in its life cycle.
    fn lifecycle(&self) -> Lifecycle;
    /// Open and configure the device (for a simulation: reset to the initial state).
    /// Leaves the amplifier off. Calling it again re-opens (and re-initialises).
    fn open(&mut self) -> Result<(), DriverError>;
    /// Switch the amplifier on. Requires `open`.
    fn enable(&mut self) -> Result<(), DriverError>;
    /// The joint state now, SI units, into a caller-owned sample whose buffers are reused:
    /// the driver's 1 kHz loop calls this every tick, and once `out` has been filled it
    /// allocates nothing. On error `out` may hold a partial update and must not be used.
    fn read_into(&mut self, out: &mut JointSample) -> Result<(), DriverError>;
    /// The joint state now, in a new sample (allocates; see [`Self::read_into`]).
    fn read(&mut self) -> Result<JointSample, DriverError> {
        let mut s = JointSample::default();
        self.read_into(&mut s)?;
        Ok(s)
    }
    /// Apply `cmd` for the next `dt_s` seconds (a simulation is stepped by `dt_s` with the
    /// command held). `dt_s = 0` means "apply now" without advancing time (shut-down and
    /// error paths); negative or non-finite `dt_s` is an error. Before `enable` (or after
    /// `disable`) zero torque is applied instead.
    fn write(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), DriverError>;
    /// Switch the amplifier off (zero torque). Harmless when already off or closed.
    fn disable(&mut self) -> Result<(), DriverError>;
    /// This backend's own safe command, for when no supervisor decision is available
    /// (start-up before the first tick, shut-down, an error path): zero torque
    /// (`ActuatorCommand::Disabled`) or, where configured, a stateless hold. It needs no
    /// state beyond what the backend last read, and is always finite.
    fn safe_command(&self) -> ActuatorCommand;
    /// The backend's own fault and traffic counters (name, value), published by the
    /// driver in `status_t` next to the supervisor's. Names are prefixed by the backend
    /// kind (`serial_…`, `linux_…`). None for a simulation.
    fn counters(&self) -> Vec<(&'static str, i64)> {
        Vec::new()
    }
    /// The encoder channels as counted by the hardware (for `encoder_t`), in joint order,
    /// into a reused buffer (no allocation once it holds every channel); false, with
    /// `out` untouched, when the backend has no counters of its own (a simulation).
    fn encoder_readings_into(&self, out: &mut Vec<EncoderReading>) -> bool {
        let _ = out;
        false
    }
    /// [`Self::encoder_readings_into`] into a new vector; `None` without counters.
    fn encoder_readings(&self) -> Option<Vec<EncoderReading>> {
        let mut v = Vec::new();
        self.encoder_readings_into(&mut v).then_some(v)
    }
}

/// One encoder channel as the hardware counted it.
#[derive(Clone, Debug, PartialEq)]
pub struct EncoderReading {
    /// Joint the channel measures.
    pub joint: String,
    /// Running count since the reference, unwrapped from the hardware counter.
    pub running_count: i64,
    /// Width of the hardware counter, bits.
    pub counter_bits: u32,
    /// Counts per encoder-shaft revolution after decoding.
    pub counts_per_rev: u32,
    /// Encoder-shaft revolutions per joint revolution.
    pub gear_ratio: f64,
}

/// A simulated backend: any `spine_sim::SimPlant` behind the [`Backend`] trait.
///
/// Its safe command is zero torque unless [`SimBackend::with_brake`] configures a dynamic
/// brake, `τ = −d ⊙ q̇` from the last sample read, which is what shorting a DC motor's
/// windings does (a stateless "hold": it stops motion but keeps no position).
pub struct SimBackend {
    plant: Box<dyn SimPlant>,
    initial_state: Option<(Vec<f64>, Vec<f64>)>,
    brake_nm_s_per_rad: Option<Vec<f64>>,
    lifecycle: Lifecycle,
    last_sample: Option<JointSample>,
}

impl SimBackend {
    /// Wrap a plant. `open` will not reset it unless an initial state is given.
    pub fn new(plant: Box<dyn SimPlant>) -> Self {
        Self {
            plant,
            initial_state: None,
            brake_nm_s_per_rad: None,
            lifecycle: Lifecycle::Closed,
            last_sample: None,
        }
    }

    /// Reset the plant to `q0`, `qd0` (in `joint_names()` order) on every `open`.
    pub fn with_initial_state(mut self, q0: Vec<f64>, qd0: Vec<f64>) -> Self {
        self.initial_state = Some((q0, qd0));
        self
    }

    /// Use a dynamic brake as the safe command: `τ_i = −d_i q̇_i` (N·m·s/rad), one gain per
    /// actuator. Needs as many actuators as joints; checked at `open`.
    pub fn with_brake(mut self, damping_nm_s_per_rad: Vec<f64>) -> Self {
        self.brake_nm_s_per_rad = Some(damping_nm_s_per_rad);
        self
    }

    /// The wrapped plant, e.g. to inspect simulated time in tests.
    pub fn plant(&self) -> &dyn SimPlant {
        self.plant.as_ref()
    }

    fn require_open(&self) -> Result<(), DriverError> {
        match self.lifecycle {
            Lifecycle::Closed => Err(DriverError::NotOpen(self.plant.name().to_string())),
            Lifecycle::Open | Lifecycle::Enabled => Ok(()),
        }
    }
}

impl Backend for SimBackend {
    fn name(&self) -> &str {
        self.plant.name()
    }

    fn joint_names(&self) -> Vec<String> {
        self.plant.joint_names()
    }

    fn actuator_count(&self) -> usize {
        self.plant.actuator_count()
    }

    fn lifecycle(&self) -> Lifecycle {
        self.lifecycle
    }

    fn open(&mut self) -> Result<(), DriverError> {
        if let Some(d) = &self.brake_nm_s_per_rad {
            let joints = self.plant.joint_names().len();
            let actuators = self.plant.actuator_count();
            if joints != actuators || d.len() != actuators {
                return Err(DriverError::Config(format!(
                    "brake needs one gain per joint with joints == actuators \
                     (joints {joints}, actuators {actuators}, gains {})",
                    d.len()
                )));
            }
            if d.iter().any(|g| !(g.is_finite() && *g >= 0.0)) {
                return Err(DriverError::Config(
                    "brake gains must be finite and ≥ 0".to_string(),
                ));
            }
        }
        if let Some((q0, qd0)) = &self.initial_state {
            self.plant.reset(q0, qd0)?;
        }
        self.last_sample = None;
        self.lifecycle = Lifecycle::Open;
        Ok(())
    }

    fn enable(&mut self) -> Result<(), DriverError> {
        self.require_open()?;
        self.lifecycle = Lifecycle::Enabled;
        Ok(())
    }

    fn read_into(&mut self, out: &mut JointSample) -> Result<(), DriverError> {
        self.require_open()?;
        self.plant.sample_into(out);
        self.last_sample
            .get_or_insert_with(JointSample::default)
            .copy_from(out);
        Ok(())
    }

    fn write(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), DriverError> {
        self.require_open()?;
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(DriverError::InvalidDt(dt_s));
        }
        if dt_s == 0.0 {
            // A simulation has nothing to apply in zero time.
            return Ok(());
        }
        match self.lifecycle {
            Lifecycle::Enabled => self.plant.step(cmd, dt_s)?,
            _ => self.plant.step(&ActuatorCommand::Disabled, dt_s)?,
        }
        Ok(())
    }

    fn disable(&mut self) -> Result<(), DriverError> {
        if self.lifecycle == Lifecycle::Enabled {
            self.lifecycle = Lifecycle::Open;
        }
        Ok(())
    }

    fn safe_command(&self) -> ActuatorCommand {
        let (Some(d), Some(s)) = (&self.brake_nm_s_per_rad, &self.last_sample) else {
            return ActuatorCommand::Disabled;
        };
        if s.velocity.len() != d.len() {
            return ActuatorCommand::Disabled;
        }
        let tau: Vec<f64> = d.iter().zip(&s.velocity).map(|(g, v)| -g * v).collect();
        if tau.iter().all(|t| t.is_finite()) {
            ActuatorCommand::Torque(tau)
        } else {
            ActuatorCommand::Disabled
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spine_sim::PlantError;

    /// A unit-inertia double integrator per joint: q̈ = τ (Torque) or 0 (Disabled).
    struct Toy {
        q: Vec<f64>,
        qd: Vec<f64>,
        t_s: f64,
        last: Option<ActuatorCommand>,
    }

    impl Toy {
        fn new(n: usize) -> Self {
            Self {
                q: vec![0.0; n],
                qd: vec![0.0; n],
                t_s: 0.0,
                last: None,
            }
        }
    }

    impl SimPlant for Toy {
        fn name(&self) -> &str {
            "toy"
        }
        fn joint_names(&self) -> Vec<String> {
            (0..self.q.len()).map(|i| format!("j{i}")).collect()
        }
        fn actuator_count(&self) -> usize {
            self.q.len()
        }
        fn reset(&mut self, q0: &[f64], qd0: &[f64]) -> Result<(), PlantError> {
            if q0.len() != self.q.len() || qd0.len() != self.q.len() {
                return Err(PlantError::Dimension {
                    expected: self.q.len(),
                    got: q0.len(),
                });
            }
            self.q = q0.to_vec();
            self.qd = qd0.to_vec();
            self.t_s = 0.0;
            Ok(())
        }
        fn step(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), PlantError> {
            let acc = match cmd {
                ActuatorCommand::Disabled => vec![0.0; self.q.len()],
                ActuatorCommand::Torque(t) if t.len() == self.q.len() => t.clone(),
                ActuatorCommand::Torque(t) => {
                    return Err(PlantError::Dimension {
                        expected: self.q.len(),
                        got: t.len(),
                    })
                }
                _ => return Err(PlantError::Unsupported("toy: torque only")),
            };
            for ((q, qd), a) in self.q.iter_mut().zip(self.qd.iter_mut()).zip(&acc) {
                *q += *qd * dt_s + 0.5 * a * dt_s * dt_s;
                *qd += a * dt_s;
            }
            self.t_s += dt_s;
            self.last = Some(cmd.clone());
            Ok(())
        }
        fn sample_into(&self, out: &mut JointSample) {
            let zeros = vec![0.0; self.q.len()];
            let names = self.joint_names();
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            out.fill(&names, &self.q, &self.qd, &zeros, &zeros);
        }
        fn time_s(&self) -> f64 {
            self.t_s
        }
    }

    #[test]
    fn closed_backend_refuses_io() {
        let mut b = SimBackend::new(Box::new(Toy::new(2)));
        assert_eq!(b.lifecycle(), Lifecycle::Closed);
        assert!(matches!(b.read(), Err(DriverError::NotOpen(_))));
        assert!(matches!(
            b.write(&ActuatorCommand::Disabled, 1e-3),
            Err(DriverError::NotOpen(_))
        ));
        assert!(matches!(b.enable(), Err(DriverError::NotOpen(_))));
        assert!(b.disable().is_ok());
    }

    #[test]
    fn write_steps_the_plant_only_with_the_amplifier_on() {
        let mut b = SimBackend::new(Box::new(Toy::new(1))).with_initial_state(vec![0.0], vec![0.0]);
        b.open().unwrap();
        // Not enabled: the torque is ignored, time still advances.
        b.write(&ActuatorCommand::Torque(vec![2.0]), 0.5).unwrap();
        let s = b.read().unwrap();
        assert_eq!(s.velocity, vec![0.0]);
        assert!((b.plant().time_s() - 0.5).abs() < 1e-12);
        b.enable().unwrap();
        b.write(&ActuatorCommand::Torque(vec![2.0]), 0.5).unwrap();
        let s = b.read().unwrap();
        assert!((s.velocity[0] - 1.0).abs() < 1e-12, "q̇ = τ·dt = 1");
        b.disable().unwrap();
        assert_eq!(b.lifecycle(), Lifecycle::Open);
        b.write(&ActuatorCommand::Torque(vec![2.0]), 0.5).unwrap();
        assert!((b.read().unwrap().velocity[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_dt_and_plant_errors_surface() {
        let mut b = SimBackend::new(Box::new(Toy::new(2)));
        b.open().unwrap();
        b.enable().unwrap();
        for dt in [-1e-3, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                b.write(&ActuatorCommand::Disabled, dt),
                Err(DriverError::InvalidDt(_))
            ));
        }
        // dt = 0: accepted, time does not advance.
        b.write(&ActuatorCommand::Disabled, 0.0).unwrap();
        assert_eq!(b.plant().time_s(), 0.0);
        assert_eq!(
            b.write(&ActuatorCommand::Torque(vec![1.0]), 1e-3),
            Err(DriverError::Plant(PlantError::Dimension {
                expected: 2,
                got: 1
            }))
        );
        let mut bad_init =
            SimBackend::new(Box::new(Toy::new(2))).with_initial_state(vec![0.0], vec![0.0]);
        assert!(matches!(bad_init.open(), Err(DriverError::Plant(_))));
        assert_eq!(bad_init.lifecycle(), Lifecycle::Closed);
    }

    #[test]
    fn safe_command_is_zero_torque_or_a_brake() {
        let mut plain = SimBackend::new(Box::new(Toy::new(2)));
        plain.open().unwrap();
        assert_eq!(plain.safe_command(), ActuatorCommand::Disabled);

        let mut braked = SimBackend::new(Box::new(Toy::new(2)))
            .with_initial_state(vec![0.0, 0.0], vec![1.0, -2.0])
            .with_brake(vec![3.0, 0.5]);
        braked.open().unwrap();
        // Nothing read yet: no velocity known, so zero torque.
        assert_eq!(braked.safe_command(), ActuatorCommand::Disabled);
        braked.read().unwrap();
        assert_eq!(
            braked.safe_command(),
            ActuatorCommand::Torque(vec![-3.0, 1.0])
        );

        let mut wrong = SimBackend::new(Box::new(Toy::new(2))).with_brake(vec![1.0]);
        assert!(matches!(wrong.open(), Err(DriverError::Config(_))));
        let mut neg = SimBackend::new(Box::new(Toy::new(1))).with_brake(vec![-1.0]);
        assert!(matches!(neg.open(), Err(DriverError::Config(_))));
    }

    #[test]
    fn backend_is_object_safe_and_brake_stops_motion() {
        let mut b: Box<dyn Backend> = Box::new(
            SimBackend::new(Box::new(Toy::new(1)))
                .with_initial_state(vec![0.0], vec![1.0])
                .with_brake(vec![5.0]),
        );
        b.open().unwrap();
        b.enable().unwrap();
        let v0 = b.read().unwrap().velocity[0];
        for _ in 0..2000 {
            b.read().unwrap();
            let cmd = b.safe_command();
            b.write(&cmd, 1e-3).unwrap();
        }
        let v = b.read().unwrap().velocity[0];
        assert!(
            v.abs() < 1e-3 * v0.abs(),
            "brake should stop the joint, v = {v}"
        );
        assert_eq!(b.name(), "toy");
        assert_eq!(b.joint_names(), vec!["j0".to_string()]);
        assert_eq!(b.actuator_count(), 1);
    }
}

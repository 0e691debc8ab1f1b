//! The object-safe adapter over the fixed-size laws: slices in (`spine_sim::JointSample`, [`Setpoint`]),
//! `spine_sim::ActuatorCommand` out, with dimension and NaN checks. The LCM controller process and the
//! offline log replay hold a `Box<dyn DynLaw>` built by [`crate::build_law`].

use crate::law::{Law, Reference, State};
use nalgebra::SVector;
use spine_sim::{ActuatorCommand, JointSample};

/// A setpoint as it travels on the bus: q*, q̇*, q̈* in joint order (rad, rad/s, rad/s²; m for
/// the balancer's x). Empty `qd`/`qdd` mean zero.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Setpoint {
    /// Desired positions q*, one per joint.
    pub q: Vec<f64>,
    /// Desired velocities q̇* (empty: zero).
    pub qd: Vec<f64>,
    /// Desired accelerations q̈* (empty: zero).
    pub qdd: Vec<f64>,
}

impl Setpoint {
    /// A constant setpoint.
    pub fn hold(q: &[f64]) -> Self {
        Self {
            q: q.to_vec(),
            qd: vec![0.0; q.len()],
            qdd: vec![0.0; q.len()],
        }
    }
}

impl<const N: usize> From<&Reference<N>> for Setpoint {
    /// The fixed-size reference as it travels on the bus.
    fn from(r: &Reference<N>) -> Self {
        Self {
            q: r.q.as_slice().to_vec(),
            qd: r.qd.as_slice().to_vec(),
            qdd: r.qdd.as_slice().to_vec(),
        }
    }
}

/// Why a dynamic law step was refused (the law itself never panics).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LawError {
    /// A state or setpoint vector of the wrong length.
    #[error("{field} has {got} values, law expects {expected}")]
    Dimension {
        /// Which vector (`state.position`, `setpoint.qd`, ...).
        field: &'static str,
        /// The law's joint count.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A state or setpoint vector with a NaN or infinite value.
    #[error("{field} contains a NaN or infinite value")]
    NonFinite {
        /// Which vector (`state.position`, `setpoint.qd`, ...).
        field: &'static str,
    },
    /// A control period (s, carried) that is not positive and finite.
    #[error("control period dt = {0} s must be positive and finite")]
    BadPeriod(f64),
    /// The law's command has a NaN or infinite value (it is not sent).
    #[error("law produced a non-finite command")]
    NonFiniteCommand,
}

/// Object-safe control law over slices.
pub trait DynLaw: Send {
    /// Law identifier, e.g. "pct".
    fn name(&self) -> &str;
    /// Joints expected in the state and setpoint.
    fn joint_count(&self) -> usize;
    /// One control step.
    fn step(
        &mut self,
        state: &JointSample,
        setpoint: &Setpoint,
        dt_s: f64,
    ) -> Result<ActuatorCommand, LawError>;
    /// [`Self::step`] into `out`, reusing its vectors: the live controller calls this, so
    /// that answering a state allocates nothing (every law of this crate overrides it).
    /// On `Err`, `out` holds nothing meaningful and must not be sent.
    fn step_into(
        &mut self,
        state: &JointSample,
        setpoint: &Setpoint,
        dt_s: f64,
        out: &mut ActuatorCommand,
    ) -> Result<(), LawError> {
        *out = self.step(state, setpoint, dt_s)?;
        Ok(())
    }
    /// Forget internal state.
    fn reset(&mut self);
}

/// Wraps a fixed-size [`Law`] as a [`DynLaw`].
#[derive(Clone, Debug)]
pub struct DynAdapter<L, const N: usize> {
    /// The fixed-size law that answers each checked step.
    pub law: L,
}

impl<L, const N: usize> DynAdapter<L, N> {
    /// Wraps `law`; states and setpoints must then have `N` joints.
    pub fn new(law: L) -> Self {
        Self { law }
    }
}

/// `Ok` when `v` has `n` finite values (or is empty and `allow_empty`): the input check
/// of every dynamic law.
pub(crate) fn check_values(
    v: &[f64],
    field: &'static str,
    n: usize,
    allow_empty: bool,
) -> Result<(), LawError> {
    if v.is_empty() && allow_empty {
        return Ok(());
    }
    if v.len() != n {
        return Err(LawError::Dimension {
            field,
            expected: n,
            got: v.len(),
        });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(LawError::NonFinite { field });
    }
    Ok(())
}

fn vec_of<const N: usize>(
    v: &[f64],
    field: &'static str,
    allow_empty: bool,
) -> Result<SVector<f64, N>, LawError> {
    check_values(v, field, N, allow_empty)?;
    if v.is_empty() {
        return Ok(SVector::zeros());
    }
    Ok(SVector::from_column_slice(v))
}

impl<L: Law<N>, const N: usize> DynLaw for DynAdapter<L, N> {
    fn name(&self) -> &str {
        self.law.name()
    }
    fn joint_count(&self) -> usize {
        N
    }
    fn step(
        &mut self,
        state: &JointSample,
        setpoint: &Setpoint,
        dt_s: f64,
    ) -> Result<ActuatorCommand, LawError> {
        let mut out = ActuatorCommand::Disabled;
        self.step_into(state, setpoint, dt_s, &mut out)?;
        Ok(out)
    }
    fn step_into(
        &mut self,
        state: &JointSample,
        setpoint: &Setpoint,
        dt_s: f64,
        out: &mut ActuatorCommand,
    ) -> Result<(), LawError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(LawError::BadPeriod(dt_s));
        }
        let x = State {
            q: vec_of::<N>(&state.position, "state.position", false)?,
            qd: vec_of::<N>(&state.velocity, "state.velocity", false)?,
            qdd: vec_of::<N>(&state.acceleration, "state.acceleration", true)?,
        };
        let r = Reference {
            q: vec_of::<N>(&setpoint.q, "setpoint.q", false)?,
            qd: vec_of::<N>(&setpoint.qd, "setpoint.qd", true)?,
            qdd: vec_of::<N>(&setpoint.qdd, "setpoint.qdd", true)?,
        };
        self.law.step(&x, &r, dt_s).write_actuator(out);
        if out.is_finite() {
            Ok(())
        } else {
            Err(LawError::NonFiniteCommand)
        }
    }
    fn reset(&mut self) {
        self.law.reset();
    }
}

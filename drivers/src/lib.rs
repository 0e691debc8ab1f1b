//! drivers: hardware adapters behind one trait, and the driver safety supervisor. No LCM.
//!
//! - [`backend`]: the object-safe [`Backend`] trait shared by simulated and (later) real
//!   hardware, and [`SimBackend`], which wraps a `sim::SimPlant`.
//! - [`units`]: pure conversions between raw hardware quantities (encoder counts, motor
//!   current, PWM duty) and SI joint quantities (rad, N·m).
//! - [`safety`]: the [`Supervisor`] that decides, every driver period, whether and what to
//!   apply: command watchdog, start-up guard, limits, NaN/Inf rejection, latched e-stop,
//!   sequence-number and multi-source checks, all visible in [`SafetyStatus`].
//!
//! See `drivers/README.md` for the safety behaviours and the status bit table.

pub mod backend;
pub mod error;
pub mod safety;
pub mod units;

pub use backend::{Backend, Lifecycle, SimBackend};
pub use error::DriverError;
pub use safety::{
    faults, Applied, CommandMode, ConfigError, Counters, Dims, IncomingCommand, Mode, Rejection,
    SafeMode, SafetyConfig, SafetyStatus, Supervisor, Verdict,
};

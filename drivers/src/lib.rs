//! drivers: hardware adapters behind one trait, and the driver safety supervisor. No LCM.
//!
//! - [`backend`]: the object-safe [`Backend`] trait shared by simulated and real hardware,
//!   and [`SimBackend`], which wraps a `spine_sim::SimPlant`.
//! - [`serial`]: [`SerialBackend`], a motor-controller board speaking `spine-proto` over
//!   a serial [`link::Link`]; [`board`]: the emulated board (firmware side) over `sim`.
//! - [`linux`]: [`LinuxBackend`], Linux counter-subsystem encoders, sysfs PWM and GPIO
//!   ([`gpio`]) under configurable roots.
//! - [`hardware`]: the hardware description (channels, actuators, backend sections).
//! - [`units`]: pure conversions between raw hardware quantities (encoder counts, motor
//!   current, PWM duty) and SI joint quantities (rad, N·m).
//! - [`convert`]: those conversions applied per channel and per actuator of a hardware
//!   description ([`convert::EncoderChannels`], [`convert::Actuators`]), shared by the
//!   serial and Linux backends and the emulated board.
//! - [`safety`]: the [`Supervisor`] that decides, every driver period, whether and what to
//!   apply: command watchdog, start-up guard, limits, NaN/Inf rejection, latched e-stop,
//!   sequence-number and multi-source checks, all visible in [`SafetyStatus`].
//!
//! See `drivers/README.md` for the safety behaviours and the status bit table.

#![forbid(unsafe_code)]

pub mod backend;
pub mod board;
pub mod convert;
pub mod error;
pub mod gpio;
pub mod hardware;
pub mod link;
pub mod linux;
pub mod safety;
pub mod serial;
pub mod units;

pub use backend::{Backend, EncoderReading, Lifecycle, SimBackend};
pub use error::DriverError;
pub use hardware::{HardwareConfig, HwConfigError};
pub use linux::LinuxBackend;
pub use safety::{
    faults, Applied, CommandMode, ConfigError, Counters, Dims, IncomingCommand, Mode, Rejection,
    SafeMode, SafetyConfig, SafetyStatus, Supervisor, Verdict,
};
pub use serial::{SerialBackend, SerialCounters};

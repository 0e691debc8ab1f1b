//! The error type every [`crate::Backend`] operation returns.

use spine_sim::PlantError;

/// Why a backend operation failed. A driver loop reacts to any of these by applying the
/// backend's safe command (if it still can) and reporting the error in its status.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DriverError {
    /// `read`/`write`/`enable` before `open` (or after the backend was closed).
    #[error("backend {0} is not open")]
    NotOpen(String),
    /// The time step handed to `write` is negative or not finite.
    #[error("time step must be finite and ≥ 0, got {0} s")]
    InvalidDt(f64),
    /// The configuration of the backend (initial state, brake gains, …) is inconsistent.
    #[error("backend configuration: {0}")]
    Config(String),
    /// The simulated plant refused the command or diverged.
    #[error("plant: {0}")]
    Plant(#[from] PlantError),
    /// A real backend's device I/O failed (serial port, sysfs); reserved for those backends.
    #[error("device I/O: {0}")]
    Io(String),
}

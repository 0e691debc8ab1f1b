//! Driver safety: everything that decides WHETHER and WHAT a driver applies each period,
//! as pure, LCM-free code. See [`Supervisor`] and `drivers/README.md`.

pub mod command;
pub mod config;
pub mod status;
pub mod supervisor;
#[cfg(test)]
mod tests;

pub use command::{session_nonce, CommandMode, IncomingCommand};
pub use config::{ConfigError, Dims, SafeMode, SafetyConfig};
pub use status::{faults, Applied, Counters, Mode, Rejection, SafetyStatus, Verdict};
pub use supervisor::Supervisor;

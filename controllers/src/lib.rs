//! controllers: control laws, trajectories, gain loading and LQR/Riccati design. Pure; knows
//! nothing of LCM. The same law structs run in the LCM controller process, in offline replay and
//! in the in-process experiments.
//!
//! - [`law`]: the fixed-size [`Law`] trait (state, setpoint, dt → [`Command`]).
//! - [`dynlaw`]: the object-safe [`DynLaw`] adapter over slices, [`Setpoint`].
//! - [`gains`]: TOML gain tables, validation, [`build_law`].
//! - [`arm3`], [`arm2`], [`balancer`]: the papers' laws.
//! - [`trajectory`]: the papers' desired trajectories and balancer setpoint profiles.
//! - [`lqr`]: CARE/DARE solvers and checks.

#![forbid(unsafe_code)]
pub mod arm2;
pub mod arm3;
pub mod balancer;
pub mod dynlaw;
pub mod gains;
pub mod generic;
pub mod law;
pub mod lqr;
pub mod scenario;
pub mod trajectory;
pub mod waypoints;

pub use dynlaw::{DynAdapter, DynLaw, LawError, Setpoint};
pub use gains::{build_law, check_root_keys, ConfigError, GainTable};
pub use law::{Command, Law, Reference, State};

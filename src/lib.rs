//! spine: an LCM-based, distributed hardware-abstraction stack for robots.
//!
//! The root crate wires the pure libraries (`spine-sim`, `spine-controllers`,
//! `spine-drivers`) to LCM: one module per process role ([`node`]), each run from plain
//! option structs (the binary's command line builds them), message inspection
//! ([`inspect`]), the live Foxglove bridge ([`bridge`]), run analysis ([`analysis`]), figures of runs and logs ([`plot`]), the
//! validated ranges of command-line numbers ([`cli_values`]), progress lines of long
//! commands ([`progress`]), where configuration files come from ([`config`]), the JSON and
//! MCAP exports of messages ([`export`]) and the robot's link frames in 3D ([`frames`]). It re-exports the crates it builds on
//! under short names: the generated message types ([`msg`], `spine-msg`), event logs
//! ([`eventlog`], `spine-eventlog`), signed channels ([`auth`], `spine-auth`) and the
//! safe liblcm wrapper ([`lcm`], `spine-lcm`, the workspace's one unsafe layer).

#![forbid(unsafe_code)]

pub use spine_auth as auth;
pub use spine_eventlog as eventlog;
pub use spine_lcm as lcm;
pub use spine_msg as msg;

pub mod analysis;
pub mod bridge;
pub mod cli_values;
pub mod config;
pub mod export;
pub mod frames;
pub mod inspect;
pub mod node;
pub mod plot;
pub mod progress;
pub mod selection;
pub mod stdout;
pub mod timing;
pub mod urdf_robot;

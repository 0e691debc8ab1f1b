//! spine: an LCM-based, distributed hardware-abstraction stack for robots.
//!
//! The root crate wires the pure libraries (`sim`, `controllers`, `drivers`) to LCM:
//! the safe liblcm wrapper ([`lcm`]), event logs ([`eventlog`]), the generated message
//! types ([`msg`]), one module per process role ([`node`]), and the validated parsers
//! of command-line numbers ([`cli_values`]), progress lines of long commands
//! ([`progress`]), and where configuration files come from ([`config`]).

pub mod analysis;
pub mod auth;
pub mod cli_values;
pub mod config;
pub mod eventlog;
pub mod inspect;
pub mod lcm;
pub mod msg;
pub mod node;
pub mod progress;
pub mod stdout;
pub mod timing;

//! spine: an LCM-based, distributed hardware-abstraction stack for robots.
//!
//! The root crate wires the pure libraries (`sim`, `controllers`, `drivers`) to LCM:
//! the safe liblcm wrapper ([`lcm`]), event logs ([`eventlog`]), the generated message
//! types ([`msg`]), and one module per process role ([`node`]).

pub mod analysis;
pub mod auth;
pub mod eventlog;
pub mod lcm;
pub mod msg;
pub mod node;
pub mod stdout;
pub mod timing;

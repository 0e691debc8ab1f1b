//! Subcommand implementations that are tools rather than process roles: LCM type
//! tools, LQR design and the papers' experiments.

pub(crate) mod bench;
pub mod chaos;
pub mod chaos_datagrams;
pub mod config;
pub mod estop;
pub mod experiment;
pub mod keys;
pub mod lcm_gen;
pub mod log;
pub mod lqr;
pub mod spy;

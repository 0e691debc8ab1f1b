//! Subcommands that are tools rather than process roles (those are in `spine::node`):
//! benchmarks (`bench`), fault injection (`chaos`, `chaos_datagrams`), configuration
//! files (`config`), the e-stop (`estop`), the papers' runs in-process (`experiment`),
//! key files (`keys`), LCM type tools (`lcm_gen`), log tools (`log`), LQR design
//! (`lqr`) and the live bus view (`spy`).

pub(crate) mod bench;
pub mod chaos;
pub mod chaos_datagrams;
pub mod config;
pub mod dynamics;
pub mod estop;
pub mod experiment;
pub mod keys;
pub mod lcm_gen;
pub mod log;
pub mod lqr;
pub mod spy;

//! The binary's subcommands. The process roles' command lines are in [`roles`]: clap's
//! option structs, turned into the plain options that `spine::node` runs on. The tools
//! are one module each: benchmarks (`bench`), fault injection (`chaos`,
//! `chaos_datagrams`), configuration files (`config`), a URDF robot's rigid-body terms (`dynamics`), the e-stop (`estop`), the live Foxglove bridge (`foxglove`), the papers'
//! runs in-process (`experiment`), key files (`keys`), LCM type tools (`lcm_gen`), log
//! tools (`log`), LQR design (`lqr`) and the live bus view (`spy`). `negative_numbers`
//! lets every option take a negative number as its value.

pub(crate) mod bench;
pub(crate) mod chaos;
pub(crate) mod chaos_datagrams;
pub(crate) mod config;
pub(crate) mod dynamics;
pub(crate) mod estop;
pub(crate) mod experiment;
pub(crate) mod foxglove;
pub(crate) mod keys;
pub(crate) mod lcm_gen;
pub(crate) mod log;
pub(crate) mod lqr;
pub(crate) mod negative_numbers;
pub(crate) mod roles;
pub(crate) mod spy;

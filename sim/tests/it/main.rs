//! spine-sim's integration tests, one module per former `tests/*.rs` file, in one binary
//! (one link step). `cargo test -p spine-sim --test it plants::` runs one module.

mod crosscheck;
mod encoder;
mod energy;
mod models;
mod plants;
mod robustness;

//! spine-experiments' integration tests, one module per former `tests/*.rs` file, in one
//! binary (one link step). `cargo test -p spine-experiments --test it seed001::` runs one
//! module.

mod run_all;
mod seed000;
mod seed001;
mod seed002;

//! spine-drivers' integration tests, one module per former `tests/*.rs` file, in one
//! binary (one link step). `cargo test -p spine-drivers --test it sim_loop::` runs one
//! module.

mod linux_backend;
mod safety_props;
mod serial_board;
mod sim_loop;

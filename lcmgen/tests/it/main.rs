//! spine-lcmgen's integration tests, one module per former `tests/*.rs` file, in one
//! binary (one link step). `cargo test -p spine-lcmgen --test it parse::` runs one module.
//! `common` is also the root package's `tests/it/lcmgen_interop.rs`'s (by `#[path]`).

mod common;

mod bad_bytes;
mod c_interop;
mod dynamic;
mod emit;
mod fingerprints;
mod parse;
mod writer;

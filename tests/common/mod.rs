//! Shared helpers for integration tests: private network namespaces so that UDP
//! multicast never leaves a namespace the test made itself, paths to binaries, and
//! checks of what the binary says on bad input.
#![allow(dead_code)]

pub mod cli;
pub mod keys;
pub mod netns;
pub mod python;
pub mod stack;

use std::path::PathBuf;

/// The `spine` binary built for this test run.
pub fn spine_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_spine"))
}

//! The root package's integration tests, one module per former `tests/*.rs` file, in one
//! binary so that a change to the library links one test executable instead of twenty.
//! Run one file's tests with `cargo test --test it logs::` (a test's name is
//! `<module>::<test>`). `tests/driver_alloc.rs` stays a binary of its own: it installs a
//! counting global allocator.
//!
//! Tests that run whole stacks of real-time processes take [`common::stack_lock`], one lock
//! for the whole binary (each file used to have its own, and the files never ran at once).

mod common;

mod auth;
mod auth_stack;
mod bad_input;
mod cli;
mod dynamics;
mod foxglove;
mod fuzz_regressions;
mod guard;
mod installed;
mod launch_failures;
mod lcm_spy_script;
mod lcm_wrapper;
mod lcmgen_interop;
mod logs;
mod logs_python;
mod logs_signed;
mod mcap;
mod pure_crates;
mod reliability;
mod replay_loggers;
mod serial;
mod stack;
mod urdf_stack;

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
use std::process::{Command, Stdio};

/// The `spine` binary built for this test run.
pub fn spine_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_spine"))
}

/// The name libtest gives test `test` of module `module` (pass `module_path!()`): the
/// module path without the crate, e.g. `logs::spine_reads_a_log_written_by_lcm_logger`,
/// which is what `<test binary> NAME --exact` selects.
pub fn test_name(module: &str, test: &str) -> String {
    match module.split_once("::") {
        Some((_crate, path)) => format!("{path}::{test}"),
        None => test.to_string(),
    }
}

/// Runs test `test` of module `module` (pass `module_path!()`) alone through `cmd`, which
/// starts this test binary (directly or through a wrapper such as `unshare`), with the
/// variable `marker` set so that the child knows it is one, and asserts that exactly that
/// test ran and passed.
pub fn run_child(mut cmd: Command, marker: &str, module: &str, test: &str) {
    let name = test_name(module, test);
    let out = cmd
        .args([&name, "--exact", "--nocapture", "--test-threads=1"])
        .env(marker, "1")
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("run {:?} for test {name}: {e}", cmd.get_program()));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "test {name} failed in its child process:\n{stdout}\n{stderr}"
    );
    assert!(
        stdout.contains("1 passed"),
        "test {name} did not run in its child process (is the name right?):\n{stdout}\n{stderr}"
    );
}

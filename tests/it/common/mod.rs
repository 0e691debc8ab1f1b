//! Shared helpers for integration tests: private network namespaces so that UDP
//! multicast never leaves a namespace the test made itself, paths to binaries, checks of
//! what the binary says on bad input, the lock that keeps real-time stacks from running
//! at once, and re-running one test of this binary in a child process.
#![allow(dead_code)]

pub mod arm2_run;
pub mod cli;
pub mod keys;
pub mod netns;
pub mod node;
pub mod python;
pub mod stack;

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::{Mutex, MutexGuard};

// The message types of `arm2_run`, a file shared with the library's unit tests, which
// takes them from its parent module.
use spine::msg::{joint_state_t, setpoint_t};

/// The `spine` binary built for this test run.
pub fn spine_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_spine"))
}

/// `v` as a command-line list, `1.5,-0.25` (shortest round-trip decimals).
pub fn csv(v: &[f64]) -> String {
    v.iter().map(f64::to_string).collect::<Vec<_>>().join(",")
}

/// Held by every test that runs a whole stack of real-time processes (a driver and a
/// controller at SCHED_FIFO priority 50, started by the test or by `spine launch`), so
/// that no two such stacks share the cores of a small test machine. One lock for the
/// whole binary: each former test file had a `SERIAL` mutex of its own, which was enough
/// while every file was a binary of its own and cargo ran those one after another. Tests
/// that only start a logger, a spy, Python or short-lived tools still run beside them,
/// as they did beside their own file's stack tests.
///
/// With `SPINE_TEST_LOCK_TIMES=FILE` each holder appends its test's name and how long it
/// held the lock, in seconds, to FILE: the serial chain that sets the binary's wall time
/// (libtest's `--report-time` counts the wait for the lock too).
pub fn stack_lock() -> StackGuard {
    static STACKS: Mutex<()> = Mutex::new(());
    let guard = STACKS.lock().unwrap_or_else(|e| e.into_inner());
    StackGuard {
        _guard: guard,
        since: std::time::Instant::now(),
    }
}

/// The held [`stack_lock`]; released when dropped.
pub struct StackGuard {
    _guard: MutexGuard<'static, ()>,
    since: std::time::Instant,
}

impl Drop for StackGuard {
    fn drop(&mut self) {
        let Some(path) = std::env::var_os("SPINE_TEST_LOCK_TIMES") else {
            return;
        };
        let line = format!(
            "{:8.2} {}\n",
            self.since.elapsed().as_secs_f64(),
            std::thread::current().name().unwrap_or("?")
        );
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path);
        if let Ok(mut f) = file {
            let _ = std::io::Write::write_all(&mut f, line.as_bytes());
        }
    }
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

/// Set in the child run of [`rerun_alone`].
const RERUN_VAR: &str = "SPINE_TEST_RERUN";

/// Returns `true` in the child run, where the caller should run its body. Otherwise runs
/// test `test` of module `module` (pass `module_path!()`) again, alone, in a child of this
/// test binary with `env` set, asserts that it passed, and returns `false`. For tests
/// that need an environment variable of their own: `std::env::set_var` would reach every
/// process that the other tests of this binary start meanwhile.
pub fn rerun_alone(module: &str, test: &str, env: &[(&str, &str)]) -> bool {
    if std::env::var_os(RERUN_VAR).is_some() {
        return true;
    }
    let mut cmd = Command::new(std::env::current_exe().expect("current test executable"));
    cmd.envs(env.iter().copied());
    run_child(cmd, RERUN_VAR, module, test);
    false
}

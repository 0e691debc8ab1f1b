//! Running the `spine` binary on bad input and checking what it says: the exit code, the
//! message on stderr, and that no error shows Rust's `Debug` formatting or a panic.

use std::ffi::OsStr;
use std::process::{Command, Stdio};

use super::spine_bin;
use super::stack::root;

/// How a run of `spine` ended.
#[derive(Debug)]
pub struct Ran {
    /// The command line, for failure messages.
    pub what: String,
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

/// Runs `spine ARGS` from the repository root inside `unshare -n`: a private network
/// namespace with no interface up, so that nothing can reach a network (a command that
/// opened LCM would fail there, which these bad inputs must do before).
pub fn run_isolated<S: AsRef<OsStr>>(args: &[S]) -> Ran {
    let mut c = Command::new("unshare");
    c.args(["-n", "--"]).arg(spine_bin());
    run(c, args)
}

/// Runs `cmd ARGS` (a command that starts `spine`) and collects how it ended.
pub fn run<S: AsRef<OsStr>>(mut cmd: Command, args: &[S]) -> Ran {
    cmd.args(args);
    let what = args
        .iter()
        .map(|a| a.as_ref().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ");
    let out = cmd
        .current_dir(root())
        .stdin(Stdio::null())
        .output()
        .expect("run spine");
    Ran {
        what: format!("spine {what}"),
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Marks of a Rust `Debug` value (`Os { code: 2, kind: NotFound, .. }`,
/// `ImageError(IoError(..))`, `Some(..)`) or a panic, none of which an error may show.
pub const DEBUG_MARKS: &[&str] = &[
    "Os {",
    "kind: ",
    "code: ",
    "Custom {",
    "Error(",
    "Error {",
    "Some(",
    "panicked",
    "RUST_BACKTRACE",
];

/// Asserts that `text` shows no `Debug` formatting and no panic.
pub fn assert_no_debug(what: &str, text: &str) {
    for m in DEBUG_MARKS {
        assert!(
            !text.contains(m),
            "{what}: {m:?} (Debug formatting or a panic) in:\n{text}"
        );
    }
}

impl Ran {
    /// Asserts that it exited with `code` and said each of `wants` on stderr, in plain
    /// words.
    pub fn fails_with(&self, code: i32, wants: &[&str]) -> &Ran {
        assert_eq!(
            self.code,
            Some(code),
            "{}: exit code\nstdout:\n{}\nstderr:\n{}",
            self.what,
            self.stdout,
            self.stderr
        );
        for w in wants {
            assert!(
                self.stderr.contains(w),
                "{}: wanted {w:?} on stderr:\n{}",
                self.what,
                self.stderr
            );
        }
        assert_no_debug(&self.what, &self.stderr);
        self
    }
}

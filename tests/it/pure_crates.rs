//! The pure crates need no liblcm, glib or libclang: with pkg-config's search path
//! pointing nowhere (so `pkg-config lcm` fails, the negative control), every workspace
//! crate except `spine-lcm` and the root builds, with its tests, and the fuzz
//! targets build. Only `spine-lcm` (the bindings and their safe wrapper) runs bindgen and
//! links liblcm. A target folder of its own (`target/pure`) keeps these builds from
//! invalidating the main one.
//!
//! The pure crates' tests are built here and run by the main `cargo test --workspace`
//! (at run time nothing consults pkg-config). They are built without optimisation or
//! debug info: that changes how long they take to compile (100–140 s instead of 260 s
//! on 2 cores), not whether they need liblcm.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The crates that must build with liblcm hidden.
const PURE: [&str; 11] = [
    "spine-lcmgen",
    "spine-msg",
    "spine-eventlog",
    "spine-auth",
    "spine-wire",
    "spine-proto",
    "spine-sim",
    "spine-urdf",
    "spine-controllers",
    "spine-drivers",
    "spine-experiments",
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Cargo settings for a build that is only compiled here, never run: no optimisation,
/// no debug info (they change the compile time, not what is linked).
const FAST_BUILD: [&str; 4] = [
    "profile.dev.package.\"*\".opt-level=0",
    "profile.dev.debug=0",
    "profile.test.opt-level=0",
    "profile.test.debug=0",
];

/// `program args` with pkg-config's search path pointing nowhere.
fn hidden(program: impl AsRef<std::ffi::OsStr>, args: &[&str], dir: &Path) -> Output {
    Command::new(program)
        .args(args)
        .current_dir(dir)
        .env("PKG_CONFIG_PATH", "/nonexistent")
        .env("PKG_CONFIG_LIBDIR", "/nonexistent")
        .env("CARGO_TARGET_DIR", root().join("target/pure"))
        .output()
        .expect("run a command")
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn pure_crates_and_their_tests_build_with_liblcm_hidden() {
    // minutes of compiling on every core: not beside the timing-sensitive stack runs
    let _g = super::common::stack_lock();
    // the control: with this environment pkg-config cannot find liblcm (or glib), while
    // it can without it, so a pure crate that secretly needed liblcm would fail below
    let found = Command::new("pkg-config")
        .args(["--exists", "lcm"])
        .status()
        .expect("pkg-config");
    assert!(found.success(), "pkg-config finds lcm normally");
    let o = hidden("pkg-config", &["--exists", "lcm"], &root());
    assert!(!o.status.success(), "lcm must be hidden: {}", text(&o));
    let o = hidden("pkg-config", &["--exists", "glib-2.0"], &root());
    assert!(!o.status.success(), "glib must be hidden: {}", text(&o));

    let fast: Vec<&str> = FAST_BUILD.iter().flat_map(|c| ["--config", c]).collect();
    let mut args = fast.clone();
    args.extend(["test", "-q", "--no-run"]);
    for c in PURE {
        args.extend(["-p", c]);
    }
    let o = hidden(env!("CARGO"), &args, &root());
    let t = text(&o);
    // (a pure crate that depended on spine-lcm would fail here: its build script
    // cannot find liblcm)
    assert!(o.status.success(), "pure crates with liblcm hidden:\n{t}");

    let o = hidden(
        env!("CARGO"),
        &[
            &fast[..],
            &["build", "-q", "--manifest-path", "fuzz/Cargo.toml"],
        ]
        .concat(),
        &root(),
    );
    assert!(
        o.status.success(),
        "fuzz targets with liblcm hidden:\n{}",
        text(&o)
    );
}

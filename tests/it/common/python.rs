//! Python's `lcm` from PyPI, in a venv under target/ (made outside any namespace: pip
//! needs PyPI), for interop tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn venv() -> PathBuf {
    root().join("target/py-lcm")
}

pub fn py() -> PathBuf {
    venv().join("bin/python")
}

/// Makes the venv with PyPI's `lcm` unless it is already there. Err: why not.
pub fn ensure_venv() -> Result<(), String> {
    ensure_packages(&venv(), &["lcm"], "import lcm")
}

/// The venv with pinocchio (PyPI `pin`) and `example-robot-data`'s URDFs, for the
/// dynamics checks; `scripts/py-venvs.sh` makes it in the test set-up.
pub fn rbd_venv() -> PathBuf {
    root().join("target/py-rbd")
}

/// Makes [`rbd_venv`] unless it is already there. Err: why not.
pub fn ensure_rbd_venv() -> Result<(), String> {
    ensure_packages(
        &rbd_venv(),
        &["pin", "example-robot-data"],
        "import pinocchio, os, sysconfig; \
         assert os.path.isdir(sysconfig.get_paths()['purelib'] + '/cmeel.prefix/share/example-robot-data/robots')",
    )
}

/// The folder of example-robot-data's robots in [`rbd_venv`].
pub fn example_robot_data() -> Result<PathBuf, String> {
    let out = Command::new(rbd_venv().join("bin/python"))
        .args([
            "-c",
            "import sysconfig; print(sysconfig.get_paths()['purelib'] + '/cmeel.prefix/share/example-robot-data')",
        ])
        .output()
        .map_err(|e| format!("python: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "example-robot-data's path: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()).join("robots"))
}

/// Makes a venv at `dir` with `packages` unless `check` (Python) already runs in it.
fn ensure_packages(dir: &Path, packages: &[&str], check: &str) -> Result<(), String> {
    let python = dir.join("bin/python");
    let works = || {
        Command::new(&python)
            .args(["-c", check])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    if works() {
        return Ok(());
    }
    let out = Command::new("python3")
        .args(["-m", "venv"])
        .arg(dir)
        .output()
        .map_err(|e| format!("python3 -m venv: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "python3 -m venv failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let out = Command::new(dir.join("bin/pip"))
        .args(["install", "-q"])
        .args(packages)
        .output()
        .map_err(|e| format!("pip: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "pip install {} failed: {}",
            packages.join(" "),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    if works() {
        Ok(())
    } else {
        Err(format!(
            "pip installed {} but `{check}` fails",
            packages.join(" ")
        ))
    }
}

/// The venv with PyPI's `mcap` and `jsonschema`, for the MCAP export checks
/// (tests/it/mcap.rs); `scripts/deps.sh` (spine_mcap_tools) makes it in the test set-up.
pub fn mcap_venv() -> PathBuf {
    root().join("target/py-mcap")
}

/// Makes [`mcap_venv`] unless it is already there. Err: why not.
pub fn ensure_mcap_venv() -> Result<(), String> {
    ensure_packages(
        &mcap_venv(),
        &["mcap", "jsonschema"],
        "import mcap.reader, jsonschema",
    )
}

/// npm's `@mcap/core` (the TypeScript MCAP reader) and `@foxglove/wasm-zstd`, installed
/// under target/npm-mcap with `npm install --prefix` unless already there; returns its
/// `node_modules`. Err: why not.
pub fn ensure_npm_mcap() -> Result<PathBuf, String> {
    let dir = root().join("target/npm-mcap");
    let modules = dir.join("node_modules");
    let have = |m: &str| modules.join(m).join("package.json").is_file();
    if have("@mcap/core") && have("@foxglove/wasm-zstd") {
        return Ok(modules);
    }
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let out = Command::new("npm")
        .args(["install", "--no-audit", "--no-fund", "--prefix"])
        .arg(&dir)
        .args(["@mcap/core", "@foxglove/wasm-zstd"])
        .output()
        .map_err(|e| format!("npm: {e}"))?;
    if !out.status.success() || !have("@mcap/core") {
        return Err(format!(
            "npm install @mcap/core @foxglove/wasm-zstd failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(modules)
}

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
    let has_lcm = |p: &Path| {
        Command::new(p)
            .args(["-c", "import lcm"])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    if has_lcm(&py()) {
        return Ok(());
    }
    let out = Command::new("python3")
        .args(["-m", "venv"])
        .arg(venv())
        .output()
        .map_err(|e| format!("python3 -m venv: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "python3 -m venv failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let out = Command::new(venv().join("bin/pip"))
        .args(["install", "-q", "lcm"])
        .output()
        .map_err(|e| format!("pip: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "pip install lcm failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    if has_lcm(&py()) {
        Ok(())
    } else {
        Err("pip installed lcm but `import lcm` fails".into())
    }
}

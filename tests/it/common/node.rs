//! npm's `@foxglove/ws-protocol` and `ws` under target/npm-fox (installed outside any
//! namespace: npm needs its registry; `scripts/deps.sh` does the same for CI), and the
//! Foxglove client of `tests/js/fox_client.js` run inside a test's namespace.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;

use super::netns::NetNs;
use super::stack::root;

/// The npm prefix the packages go to.
pub fn prefix() -> PathBuf {
    root().join("target/npm-fox")
}

/// Its `node_modules` (the client's NODE_PATH).
pub fn node_modules() -> PathBuf {
    prefix().join("node_modules")
}

/// The client script.
pub fn client_js() -> PathBuf {
    root().join("tests/js/fox_client.js")
}

/// Installs the packages unless they load already. Err: why not.
pub fn ensure_ws_protocol() -> Result<(), String> {
    static ONCE: Mutex<()> = Mutex::new(());
    let _one_at_a_time = ONCE.lock().unwrap_or_else(|e| e.into_inner());
    let loads = || {
        Command::new("node")
            .args(["-e", "require('@foxglove/ws-protocol'); require('ws')"])
            .env("NODE_PATH", node_modules())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    if loads() {
        return Ok(());
    }
    let out = Command::new("npm")
        .args(["install", "--no-audit", "--no-fund", "--prefix"])
        .arg(prefix())
        .args(["@foxglove/ws-protocol@^0.8", "ws@^8"])
        .output()
        .map_err(|e| format!("running npm (is node installed? scripts/deps.sh): {e}"))?;
    if !out.status.success() || !loads() {
        return Err(format!(
            "npm install @foxglove/ws-protocol ws into {}: {}",
            prefix().display(),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(())
}

/// Starts the client inside `ns`: `fox_client.js MODE URL OUT SECONDS ARGS...`.
pub fn spawn_client(
    ns: &NetNs,
    mode: &str,
    url: &str,
    out: &std::path::Path,
    secs: f64,
    args: &[&str],
) -> std::process::Child {
    ns.command("node")
        .arg(client_js())
        .args([mode, url])
        .arg(out)
        .arg(secs.to_string())
        .args(args)
        .env("NODE_PATH", node_modules())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start node")
}

/// Waits for a client and returns what it recorded; panics with its output if it failed.
pub fn finish_client(c: std::process::Child, out: &std::path::Path) -> serde_json::Value {
    let o: Output = c.wait_with_output().expect("wait for node");
    assert!(
        o.status.success(),
        "fox_client.js failed ({}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(out).expect("the client's record");
    serde_json::from_str(&text).expect("the client's record is JSON")
}

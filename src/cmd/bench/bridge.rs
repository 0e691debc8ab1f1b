//! `spine bench bridge`: what `spine foxglove` costs. The balancer stack at 1 kHz runs
//! with the bridge and three Foxglove clients subscribed to every channel, alternating
//! with the same stack alone; the lines are the bridge's CPU time per forwarded message
//! (from /proc of its process, over the whole pass) and the driver's late answers with
//! and without it. The clients are minimal WebSocket clients of the Foxglove protocol in
//! threads of this process, so their CPU is not the bridge's.

use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
use spine_bench_harness::median;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use super::stack::{stack_pass, StackPass};
use super::{emit, r3, root, BenchArgs, BuildDir, Reaped};

const URL_STACK: &str = "udpm://239.255.76.67:7667?ttl=0";
const PORT: u16 = 8766;
const CLIENTS: usize = 3;
/// Linux reports process CPU times in ticks of 1/100 s (USER_HZ) whatever the kernel's HZ.
const USER_HZ: f64 = 100.0;

/// utime + stime of process `pid`, s.
fn cpu_s(pid: u32) -> Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .with_context(|| format!("reading /proc/{pid}/stat"))?;
    // fields after the command name, which is in parentheses and may hold spaces
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
    match (tick(11), tick(12)) {
        (Some(u), Some(s)) => Ok((u + s) / USER_HZ),
        _ => bail!("/proc/{pid}/stat: no utime/stime in {stat:?}"),
    }
}

/// One Foxglove client: subscribes to every channel advertised, counts the messages it
/// gets, until `stop`.
fn client(url: &str, stop: &AtomicBool, got: &AtomicU64) -> Result<()> {
    let mut req = url.into_client_request().context("the bridge's URL")?;
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        tungstenite::http::HeaderValue::from_static("foxglove.sdk.v1"),
    );
    let (mut ws, _) = tungstenite::connect(req).with_context(|| format!("connecting to {url}"))?;
    if let MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_millis(100)))
            .context("setting a read timeout")?;
    }
    let mut next_sub = 1u64;
    while !stop.load(Ordering::Relaxed) {
        match ws.read() {
            Ok(Message::Binary(_)) => {
                got.fetch_add(1, Ordering::Relaxed);
            }
            Ok(Message::Text(t)) => subscribe_new(&mut ws, t.as_str(), &mut next_sub)?,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => bail!("reading from the bridge: {e}"),
        }
    }
    let _ = ws.close(None);
    Ok(())
}

/// Subscribes to the channels of an `advertise` message.
fn subscribe_new(
    ws: &mut WebSocket<MaybeTlsStream<TcpStream>>,
    text: &str,
    next_sub: &mut u64,
) -> Result<()> {
    let v: Value = serde_json::from_str(text).context("a text frame that is not JSON")?;
    if v["op"] != "advertise" {
        return Ok(());
    }
    let mut subs = Vec::new();
    for ch in v["channels"].as_array().into_iter().flatten() {
        if let Some(id) = ch["id"].as_u64() {
            subs.push(json!({ "id": *next_sub, "channelId": id }));
            *next_sub += 1;
        }
    }
    let msg = json!({ "op": "subscribe", "subscriptions": subs }).to_string();
    ws.send(Message::Text(msg.into())).context("subscribing")
}

/// The bridge's final `forwarded N` and `received N`, from its stderr.
fn bridge_counts(stderr: &str) -> (u64, u64) {
    let num = |key: &str| {
        stderr
            .lines()
            .rev()
            .find(|l| l.contains("stopped;"))
            .and_then(|l| l.split(key).nth(1))
            .and_then(|r| {
                r.split(|c: char| !c.is_ascii_digit())
                    .find(|s| !s.is_empty())
            })
            .and_then(|n| n.parse().ok())
            .unwrap_or(0)
    };
    (num("received "), num("forwarded "))
}

/// What one pass with the bridge measured.
struct BridgePass {
    stack: StackPass,
    cpu_s: f64,
    received: u64,
    forwarded: u64,
    clients_got: u64,
}

/// One stack pass with the bridge and its clients.
fn with_bridge(secs: f64, logs: &Path) -> Result<BridgePass> {
    let exe = std::env::current_exe()?;
    let err_path = logs.join("foxglove.log");
    let err = std::fs::File::create(&err_path).context("creating the bridge's log")?;
    let bind = format!("127.0.0.1:{PORT}");
    let mut bridge = Reaped(
        Command::new(&exe)
            .args([
                "foxglove",
                "--robot",
                "balancer",
                "--bind",
                &bind,
                "--lcm-url",
                URL_STACK,
            ])
            .current_dir(root())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .context("starting spine foxglove")?,
    );
    let url = format!("ws://{bind}");
    let stop = Arc::new(AtomicBool::new(false));
    let got = Arc::new(AtomicU64::new(0));
    let t0 = Instant::now();
    let mut clients = Vec::new();
    for _ in 0..CLIENTS {
        let (stop, got, url) = (Arc::clone(&stop), Arc::clone(&got), url.clone());
        clients.push(std::thread::spawn(move || loop {
            // the bridge may not listen yet
            match client(&url, &stop, &got) {
                Ok(()) => return Ok(()),
                Err(_) if t0.elapsed() < Duration::from_secs(10) => {
                    std::thread::sleep(Duration::from_millis(100))
                }
                Err(e) => return Err(e),
            }
        }));
    }
    let stack = stack_pass(
        "balancer",
        "lqr_derived",
        Some("0,0.1,0.1,0"),
        secs,
        URL_STACK,
        logs,
        None,
    )?;
    let cpu = cpu_s(bridge.0.id())?;
    stop.store(true, Ordering::Relaxed);
    for c in clients {
        match c.join() {
            Ok(r) => r?,
            Err(_) => bail!("a client thread panicked"),
        }
    }
    spine::node::procs::stop_child(&mut bridge.0, Duration::from_secs(5));
    let text = std::fs::read_to_string(&err_path).unwrap_or_default();
    let (received, forwarded) = bridge_counts(&text);
    if forwarded == 0 {
        bail!("the bridge forwarded nothing:\n{text}");
    }
    Ok(BridgePass {
        stack,
        cpu_s: cpu,
        received,
        forwarded,
        clients_got: got.load(Ordering::Relaxed),
    })
}

/// Runs the bridge benchmark (inside the private namespace) and prints its lines.
pub(super) fn run(a: &BenchArgs) -> Result<()> {
    let logs = BuildDir::new()?;
    let mut late_without = Vec::new();
    let mut late_with = Vec::new();
    let mut per_msg_us = Vec::new();
    let mut last = None;
    for pass in 0..a.stack_passes {
        eprintln!(
            "bench: bridge: pass {}/{} ({} s each, without and with)",
            pass + 1,
            a.stack_passes,
            a.stack_s
        );
        let alone = stack_pass(
            "balancer",
            "lqr_derived",
            Some("0,0.1,0.1,0"),
            a.stack_s,
            URL_STACK,
            &logs.0,
            None,
        )?;
        late_without.push(alone.late as f64);
        let b = with_bridge(a.stack_s, &logs.0)?;
        late_with.push(b.stack.late as f64);
        per_msg_us.push(b.cpu_s * 1e6 / b.forwarded as f64);
        last = Some(b);
    }
    let Some(b) = last else {
        bail!("--stack-passes must be at least 1");
    };
    let worst = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    emit(&json!({
        "bench": "bridge",
        "case": format!("balancer 1 kHz, {CLIENTS} clients on every channel, 60 Hz limit"),
        "unit": "µs CPU per forwarded message",
        "spine": r3(median(&per_msg_us)),
        "baseline_name": serde_json::Value::Null,
        "baseline": serde_json::Value::Null,
        "ratio": serde_json::Value::Null,
        "goal": "-",
        "met": serde_json::Value::Null,
        "bridge_cpu_fraction": r3(b.cpu_s / a.stack_s),
        "received": b.received,
        "forwarded": b.forwarded,
        "clients_got": b.clients_got,
        "us_cpu_per_received": r3(b.cpu_s * 1e6 / b.received.max(1) as f64),
    }))?;
    emit(&json!({
        "bench": "bridge",
        "case": format!("driver's late answers, balancer 1 kHz, bridge + {CLIENTS} clients"),
        "unit": "late answers per pass",
        "spine": median(&late_with),
        "baseline_name": "same stack without the bridge",
        "baseline": median(&late_without),
        "ratio": serde_json::Value::Null,
        "goal": "within the run-to-run range without it",
        "met": worst(&late_with) <= worst(&late_without),
        "late_with": late_with,
        "late_without": late_without,
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_bridges_final_counts() {
        let e = "spine foxglove: advertising X\nspine foxglove: stopped; received 5000, \
                 forwarded 900, rate-dropped 4100, undecodable 0, client messages published 0 / refused 0\n";
        assert_eq!(bridge_counts(e), (5000, 900));
        assert_eq!(bridge_counts("nothing"), (0, 0));
    }

    #[test]
    fn reads_this_process_cpu_time() {
        let t = cpu_s(std::process::id()).expect("own stat");
        assert!(t >= 0.0 && t.is_finite());
    }
}

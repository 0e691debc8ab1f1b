//! `spine bench transport`, guard case: what the datagram guard costs per datagram, in
//! the benchmark's private namespace. Two spine receivers idle on ports of their own, one
//! guarded (the kernel filter on liblcm's socket, plus the counting socket with its
//! complement) and one started with `SPINE_LCM_GUARD=off`. On loopback the kernel
//! delivers a datagram (filters, copies, queueing) inside the sender's `sendto`, so the
//! time per `sendto` to each receiver, in the same rounds, differs by what the guard adds.

use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use serde_json::{json, Value};
use spine_wire::udpm::short_datagram;

const GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 76, 67);
const PLAIN_PORT: u16 = 7721;
const GUARDED_PORT: u16 = 7722;
const SIZES: [usize; 4] = [64, 1024, 16_384, 65_000];
/// Datagrams per timed batch; receivers drain between batches so none overflows.
const BATCH: usize = 40;

struct Receiver(Child);

impl Drop for Receiver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn receiver(port: u16, guard: bool) -> Result<Receiver> {
    let url = format!("udpm://{GROUP}:{port}?ttl=0");
    let mut c = Command::new(std::env::current_exe()?);
    c.args(["bench", "pong-lcm", "--url", &url])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if !guard {
        c.env(spine::lcm::guard::GUARD_ENV, "off");
    }
    Ok(Receiver(c.spawn().context("starting a receiver")?))
}

/// ns per `sendto` of `d` to `port`, over one batch.
fn batch_ns(tx: &UdpSocket, d: &[u8], port: u16) -> Result<f64> {
    let dest = SocketAddrV4::new(GROUP, port);
    let t = Instant::now();
    for _ in 0..BATCH {
        tx.send_to(d, dest).context("sendto")?;
    }
    Ok(t.elapsed().as_secs_f64() * 1e9 / BATCH as f64)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// One result line per datagram size.
pub fn guard_cost(batches: usize, emit: &dyn Fn(&Value) -> Result<()>) -> Result<()> {
    let _plain = receiver(PLAIN_PORT, false)?;
    let _guarded = receiver(GUARDED_PORT, true)?;
    std::thread::sleep(Duration::from_millis(400));
    let tx = UdpSocket::bind("0.0.0.0:0").context("sending socket")?;
    tx.set_multicast_ttl_v4(0)?;
    tx.set_multicast_loop_v4(true)?;
    let r1 = |x: f64| (x * 10.0).round() / 10.0;
    for size in SIZES {
        // a channel nobody subscribes to: liblcm parses and discards it
        let d = short_datagram(1, "BENCH/GUARD_COST", &vec![0xA5; size]);
        let (mut plain, mut guarded, mut diff) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..batches.max(3) {
            // alternate which receiver goes first
            let (p, g) = if k % 2 == 0 {
                let p = batch_ns(&tx, &d, PLAIN_PORT)?;
                std::thread::sleep(Duration::from_millis(2));
                (p, batch_ns(&tx, &d, GUARDED_PORT)?)
            } else {
                let g = batch_ns(&tx, &d, GUARDED_PORT)?;
                std::thread::sleep(Duration::from_millis(2));
                (batch_ns(&tx, &d, PLAIN_PORT)?, g)
            };
            std::thread::sleep(Duration::from_millis(2));
            plain.push(p);
            guarded.push(g);
            diff.push(g - p);
        }
        let (p, g, cost) = (median(&mut plain), median(&mut guarded), median(&mut diff));
        emit(&json!({
            "bench": "transport",
            "case": format!("guard, {} B datagram", d.len()),
            "unit": "ns per datagram delivered to one process (median)",
            "spine": r1(g),
            "baseline_name": "the same receiver with SPINE_LCM_GUARD=off",
            "baseline": r1(p),
            "ratio": r1(g / p * 100.0) / 100.0,
            "guard_cost_ns": r1(cost),
            "goal": "guard cost < 1000 ns per datagram",
            "met": cost < 1000.0,
            "batches": plain.len(),
            "datagrams_per_batch": BATCH,
        }))?;
    }
    Ok(())
}

//! `spine bench transport` (and `spine bench guard` alone), guard case: what the datagram
//! guard costs per datagram, in the benchmark's private namespace. Four spine receivers
//! idle on ports of their own: one with `SPINE_LCM_GUARD=off` (the baseline), one with
//! `SPINE_LCM_GUARD=accept-all` (a one-instruction filter that keeps everything: what
//! any socket filter costs), one guarded, and one guarded whose counting socket is open
//! (it was sent one malformed datagram first: what the guard costs once something was
//! dropped). On loopback the kernel delivers a datagram (filters, copies, queueing)
//! inside the sender's `sendto`, so the time per `sendto` to each receiver, in the same
//! rounds, differs by what its filters add.
//!
//! Method: batches of [`BATCH`] `sendto` calls to one receiver, the four receivers in
//! turn in every round, in an order that goes through all 24 permutations, with 2 ms
//! pauses; every receiver asks for a receive buffer as large as the kernel allows, and
//! the kernel's drop counts (`/proc/net/udp`) are reported, so that no result hides a
//! buffer overflow. A cost is the median over rounds of the same round's difference
//! between two receivers, with its quartiles and the medians of each fifth of the run.

use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
use spine::lcm::guard::{GUARD_ACCEPT_ALL, GUARD_ENV};
use spine_bench_harness::{differences, permutation, quantile_rounded, try_ns_per};
use spine_wire::udpm::short_datagram;

use super::{emit, BenchArgs, Reaped};

const GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 76, 67);
const SIZES: [usize; 4] = [64, 1024, 16_384, 65_000];
/// Datagrams per timed batch; receivers drain between batches so none overflows.
const BATCH: usize = 40;

/// The receivers, in the order of the per-round figures.
const OFF: usize = 0;
const ACCEPT_ALL: usize = 1;
const GUARD: usize = 2;
const COUNTING: usize = 3;
const KINDS: [(&str, u16, Option<&str>); 4] = [
    ("off", 7721, Some("off")),
    ("accept_all", 7723, Some(GUARD_ACCEPT_ALL)),
    ("guard", 7722, None),
    ("guard_counting", 7724, None),
];

/// One of the four receivers: `spine bench pong-lcm` on `port`, killed on drop.
fn receiver(port: u16, guard: Option<&str>, rcvbuf: u64) -> Result<Reaped> {
    let url = format!("udpm://{GROUP}:{port}?ttl=0&recv_buf_size={rcvbuf}");
    let mut c = Command::new(std::env::current_exe()?);
    c.args(["bench", "pong-lcm", "--url", &url])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if let Some(v) = guard {
        c.env(GUARD_ENV, v);
    }
    Ok(Reaped(c.spawn().context("starting a receiver")?))
}

/// The UDP sockets of this namespace on `port`: their drop counts (`/proc/net/udp`).
fn socket_drops(port: u16) -> Vec<u64> {
    let text = std::fs::read_to_string("/proc/net/udp").unwrap_or_default();
    let want = format!(":{port:04X}");
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let local = f.get(1)?;
            local
                .ends_with(&want)
                .then(|| f.last().and_then(|d| d.parse().ok()))
                .flatten()
        })
        .collect()
}

/// ns per `sendto` of `d` to `port`, over one batch.
fn batch_ns(tx: &UdpSocket, d: &[u8], port: u16) -> Result<f64> {
    let dest = SocketAddrV4::new(GROUP, port);
    try_ns_per(BATCH, || {
        (0..BATCH).try_for_each(|_| tx.send_to(d, dest).map(drop).context("sendto"))
    })
}

/// The `q` quantile (0 … 1) of `v` by rounded index, NaN for none.
fn quantile(v: &[f64], q: f64) -> f64 {
    quantile_rounded(v, q)
}

/// The median by rounded index (the upper middle value of an even count).
fn median(v: &[f64]) -> f64 {
    quantile_rounded(v, 0.5)
}

/// Opens the counting socket of the receiver on `port` by sending it one malformed
/// datagram (an unterminated channel), and waits until the socket is there.
fn prime_counting(tx: &UdpSocket, port: u16) -> Result<()> {
    let mut bad = short_datagram(1, "BENCH/GUARD_COST", b"");
    bad.pop();
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(5) {
        if socket_drops(port).len() >= 2 {
            return Ok(());
        }
        tx.send_to(&bad, SocketAddrV4::new(GROUP, port))
            .context("sendto")?;
        std::thread::sleep(Duration::from_millis(100));
    }
    bail!("the guarded receiver on port {port} did not open its counting socket")
}

/// The guard case of `transport`: one round of four batches per 10 round trips.
pub(super) fn run(a: &BenchArgs) -> Result<()> {
    guard_cost(a.round_trips.div_ceil(10))
}

/// One result line per datagram size.
fn guard_cost(batches: usize) -> Result<()> {
    let rcvbuf: u64 = std::fs::read_to_string("/proc/sys/net/core/rmem_max")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(212_992);
    let _receivers = KINDS
        .iter()
        .map(|(_, port, env)| receiver(*port, *env, rcvbuf))
        .collect::<Result<Vec<_>>>()?;
    std::thread::sleep(Duration::from_millis(400));
    let tx = UdpSocket::bind("0.0.0.0:0").context("sending socket")?;
    tx.set_multicast_ttl_v4(0)?;
    tx.set_multicast_loop_v4(true)?;
    prime_counting(&tx, KINDS[COUNTING].1)?;
    let r1 = |x: f64| (x * 10.0).round() / 10.0;
    let rounds = batches.max(24);
    for size in SIZES {
        // a channel nobody subscribes to: liblcm parses and discards it
        let d = short_datagram(1, "BENCH/GUARD_COST", &vec![0xA5; size]);
        let drops_before: Vec<Vec<u64>> = KINDS.iter().map(|k| socket_drops(k.1)).collect();
        for k in KINDS {
            batch_ns(&tx, &d, k.1)?; // warm-up, untimed
            std::thread::sleep(Duration::from_millis(2));
        }
        let mut t: [Vec<f64>; 4] = Default::default();
        for r in 0..rounds {
            for i in permutation::<4>(r) {
                t[i].push(batch_ns(&tx, &d, KINDS[i].1)?);
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        std::thread::sleep(Duration::from_millis(50));
        // sockets on each port, and what each dropped during this size
        let drops: serde_json::Map<String, Value> = KINDS
            .iter()
            .zip(&drops_before)
            .map(|(k, before)| {
                let now = socket_drops(k.1);
                let d: Vec<i64> = now
                    .iter()
                    .enumerate()
                    .map(|(i, n)| *n as i64 - before.get(i).copied().unwrap_or(0) as i64)
                    .collect();
                (k.0.to_owned(), json!(d))
            })
            .collect();
        let diff = |a: usize, b: usize| differences(&t[a], &t[b]);
        let cost = diff(GUARD, OFF);
        let fifths: Vec<f64> = cost
            .chunks(cost.len().div_ceil(5).max(1))
            .map(|c| r1(median(c)))
            .collect();
        let (p, g) = (median(&t[OFF]), median(&t[GUARD]));
        let c = median(&cost);
        emit(&json!({
            "bench": "transport",
            "case": format!("guard, {} B datagram", d.len()),
            "unit": "ns per datagram delivered to one process (median batch)",
            "spine": r1(g),
            "baseline_name": "the same receiver with SPINE_LCM_GUARD=off",
            "baseline": r1(p),
            "ratio": r1(g / p * 100.0) / 100.0,
            "guard_cost_ns": r1(c),
            "guard_cost_quartiles_ns": [r1(quantile(&cost, 0.25)), r1(quantile(&cost, 0.75))],
            "guard_cost_by_fifth_ns": fifths,
            "any_filter_cost_ns": r1(median(&diff(ACCEPT_ALL, OFF))),
            "guard_over_any_filter_ns": r1(median(&diff(GUARD, ACCEPT_ALL))),
            "counting_socket_cost_ns": r1(median(&diff(COUNTING, GUARD))),
            "guard_counting_cost_ns": r1(median(&diff(COUNTING, OFF))),
            "goal": "guard cost < 1000 ns per datagram",
            "met": c < 1000.0,
            "batches": rounds,
            "datagrams_per_batch": BATCH,
            "receive_buffer": rcvbuf,
            "drops_per_socket": drops,
        }))?;
    }
    Ok(())
}

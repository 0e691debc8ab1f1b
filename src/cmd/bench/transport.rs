//! `spine bench transport` and the ping-pong both it and `stack` time round trips with:
//! the pingers (safe wrapper, bench/pingpong.c over its stdin, raw UDP), the pongers
//! this binary runs (`bench pong-lcm`, `bench pong-udp`), and the C build. Publish →
//! receive round trips of 64 B … 64 KB, three implementations in rotating order per
//! round, then the datagram guard's case (`guard`).

use std::io::{BufRead, BufReader, Write};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{ChildStdin, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde_json::json;
use spine::lcm::Lcm;
use spine_bench_harness::{lost, median, quantile, rotation};

use super::{emit, r3, root, run_checked, BenchArgs, Reaped};

/// Message sizes of the transport benchmark, bytes.
const SIZES: [usize; 6] = [64, 256, 1024, 4096, 16384, 65536];
/// Largest IPv4 UDP payload: raw UDP's 64 KB point is capped to it.
const UDP_MAX: usize = 65507;
/// Largest message the ping-pong programs send, bytes.
const PING_MAX: usize = 1 << 20;

/// bench/pingpong.c against liblcm, `cc -O2 $(pkg-config --cflags --libs lcm)`.
pub(super) fn build_pingpong(dir: &Path) -> Result<PathBuf> {
    let out = Command::new("pkg-config")
        .args(["--cflags", "--libs", "lcm"])
        .output()
        .context("running pkg-config (install pkg-config and liblcm-dev)")?;
    if !out.status.success() {
        bail!("pkg-config does not know lcm (install liblcm-dev)");
    }
    let flags = String::from_utf8_lossy(&out.stdout).into_owned();
    let exe = dir.join("pingpong");
    run_checked(
        Command::new("cc")
            .arg("-O2")
            .arg(root().join("bench/pingpong.c"))
            .args(flags.split_whitespace())
            .arg("-o")
            .arg(&exe),
    )?;
    Ok(exe)
}

/// The request header both ping-pong sides use: bytes 0..4 the sequence number, 4..8 the
/// size of the answer wanted (big-endian u32).
fn header(buf: &mut [u8], seq: u32, reply: usize) {
    buf[..4].copy_from_slice(&seq.to_be_bytes());
    buf[4..8].copy_from_slice(&(reply as u32).to_be_bytes());
}

fn read_u32(b: &[u8], at: usize) -> Option<u32> {
    b.get(at..at + 4)
        .and_then(|s| <[u8; 4]>::try_from(s).ok())
        .map(u32::from_be_bytes)
}

/// `spine bench pong-lcm`: answers each request on PING through the safe wrapper.
pub(super) fn pong_lcm(url: Option<&str>) -> Result<()> {
    let mut lcm = Lcm::new(url).map_err(anyhow::Error::from)?;
    let publisher = lcm.publisher();
    // every byte written, as in bench/pingpong.c: a zeroed allocation maps the kernel's
    // zero page, and sendmsg copies from it at a speed no real message sees
    let mut out: Vec<u8> = (0..PING_MAX).map(|i| (i * 7 + 1) as u8).collect();
    lcm.subscribe_raw("PING", move |m| {
        let (Some(seq), Some(reply)) = (read_u32(m.data, 0), read_u32(m.data, 4)) else {
            return;
        };
        let n = (reply as usize).clamp(8, PING_MAX);
        header(&mut out, seq, 0);
        let _ = publisher.publish_raw("PONG", &out[..n]);
    })
    .map_err(anyhow::Error::from)?;
    loop {
        lcm.handle().map_err(anyhow::Error::from)?;
    }
}

/// `spine bench pong-udp`: answers each datagram on 127.0.0.1:port.
pub(super) fn pong_udp(port: u16) -> Result<()> {
    let sock = UdpSocket::bind(("127.0.0.1", port)).context("binding the UDP ponger")?;
    let mut buf = vec![0u8; 65536];
    let mut out: Vec<u8> = (0..65536).map(|i| (i * 7 + 1) as u8).collect();
    loop {
        let (n, from) = sock.recv_from(&mut buf).context("UDP receive")?;
        let (Some(seq), Some(reply)) = (read_u32(&buf[..n], 0), read_u32(&buf[..n], 4)) else {
            continue;
        };
        let len = (reply as usize).clamp(8, UDP_MAX);
        header(&mut out, seq, 0);
        let _ = sock.send_to(&out[..len], from);
    }
}

/// One side of a round-trip measurement: `ping` returns the round trips in ns, NaN for
/// an answer lost (1 s limit).
pub(super) trait Pinger {
    fn ping(&mut self, size: usize, reply: usize, count: usize) -> Result<Vec<f64>>;
}

/// bench/pingpong.c's pinger, driven over its stdin.
pub(super) struct CPinger {
    child: Reaped,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    period_us: u64,
    /// Bytes of an unanswered message published right after each request (0: none).
    pub(super) extra_bytes: usize,
}

impl CPinger {
    pub(super) fn spawn(exe: &Path, url: &str, period_us: u64) -> Result<CPinger> {
        let mut child = Command::new(exe)
            .args(["ping", url, "PING", "PONG"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .context("starting the C pinger")?;
        let stdin = child.stdin.take().context("C pinger stdin")?;
        let stdout = BufReader::new(child.stdout.take().context("C pinger stdout")?);
        Ok(CPinger {
            child: Reaped(child),
            stdin,
            stdout,
            period_us,
            extra_bytes: 0,
        })
    }
}

impl Pinger for CPinger {
    fn ping(&mut self, size: usize, reply: usize, count: usize) -> Result<Vec<f64>> {
        writeln!(
            self.stdin,
            "{size} {reply} {count} {} {}",
            self.period_us, self.extra_bytes
        )?;
        self.stdin.flush()?;
        let mut line = String::new();
        self.stdout.read_line(&mut line)?;
        if line.is_empty() {
            let st = self.child.0.try_wait()?;
            bail!(
                "the C pinger stopped ({})",
                st.map_or("still running".to_owned(), |s| s.to_string())
            );
        }
        Ok(line
            .split_whitespace()
            .map(|x| match x.parse::<i64>() {
                Ok(ns) if ns >= 0 => ns as f64,
                _ => f64::NAN,
            })
            .collect())
    }
}

/// The safe wrapper's pinger: `publish_raw`, then `handle_timeout` until the answer.
struct SpinePinger {
    lcm: Lcm,
    got: Arc<AtomicU64>,
    buf: Vec<u8>,
    seq: u32,
}

impl SpinePinger {
    fn new(url: &str) -> Result<SpinePinger> {
        let mut lcm = Lcm::new(Some(url)).map_err(anyhow::Error::from)?;
        let got = Arc::new(AtomicU64::new(u64::MAX));
        let g = Arc::clone(&got);
        lcm.subscribe_raw("PONG", move |m| {
            if let Some(s) = read_u32(m.data, 0) {
                g.store(u64::from(s), Ordering::Relaxed);
            }
        })
        .map_err(anyhow::Error::from)?;
        Ok(SpinePinger {
            lcm,
            got,
            buf: (0..PING_MAX).map(|i| i as u8).collect(),
            seq: 0,
        })
    }
}

impl Pinger for SpinePinger {
    fn ping(&mut self, size: usize, reply: usize, count: usize) -> Result<Vec<f64>> {
        let size = size.clamp(8, PING_MAX);
        let mut v = Vec::with_capacity(count);
        for _ in 0..count {
            self.seq = self.seq.wrapping_add(1);
            header(&mut self.buf, self.seq, reply);
            let t0 = Instant::now();
            self.lcm
                .publish_raw("PING", &self.buf[..size])
                .map_err(anyhow::Error::from)?;
            let mut rtt = f64::NAN;
            while self
                .lcm
                .handle_timeout(Duration::from_secs(1))
                .map_err(anyhow::Error::from)?
            {
                if self.got.load(Ordering::Relaxed) == u64::from(self.seq) {
                    rtt = t0.elapsed().as_nanos() as f64;
                    break;
                }
            }
            v.push(rtt);
        }
        Ok(v)
    }
}

/// Raw UDP on loopback, one datagram each way.
struct UdpPinger {
    sock: UdpSocket,
    buf: Vec<u8>,
    rbuf: Vec<u8>,
    seq: u32,
}

impl UdpPinger {
    fn new(port: u16) -> Result<UdpPinger> {
        let sock = UdpSocket::bind("127.0.0.1:0")?;
        sock.connect(("127.0.0.1", port))?;
        sock.set_read_timeout(Some(Duration::from_secs(1)))?;
        Ok(UdpPinger {
            sock,
            buf: (0..65536).map(|i| i as u8).collect(),
            rbuf: vec![0; 65536],
            seq: 0,
        })
    }
}

impl Pinger for UdpPinger {
    fn ping(&mut self, size: usize, reply: usize, count: usize) -> Result<Vec<f64>> {
        let size = size.clamp(8, UDP_MAX);
        let mut v = Vec::with_capacity(count);
        for _ in 0..count {
            self.seq = self.seq.wrapping_add(1);
            header(&mut self.buf, self.seq, reply.min(UDP_MAX));
            let t0 = Instant::now();
            self.sock.send(&self.buf[..size])?;
            let mut rtt = f64::NAN;
            while let Ok(n) = self.sock.recv(&mut self.rbuf) {
                if read_u32(&self.rbuf[..n], 0) == Some(self.seq) {
                    rtt = t0.elapsed().as_nanos() as f64;
                    break;
                }
            }
            v.push(rtt);
        }
        Ok(v)
    }
}

/// Waits until the other side answers (it may still be subscribing), then warms up.
pub(super) fn warm_up(p: &mut dyn Pinger, size: usize, reply: usize, what: &str) -> Result<()> {
    for _ in 0..10 {
        if p.ping(size, reply, 1)?.iter().all(|x| x.is_finite()) {
            p.ping(size, reply, 50)?;
            return Ok(());
        }
    }
    bail!("{what}: no answer to 10 pings")
}

/// The `q` quantile of round trips in ns, in µs.
pub(super) fn us(v: &[f64], q: f64) -> f64 {
    quantile(v, q) / 1000.0
}

fn spawn_self(args: &[&str]) -> Result<Reaped> {
    let exe = std::env::current_exe()?;
    let c = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .context("starting a spine ponger")?;
    Ok(Reaped(c))
}

pub(super) fn run(a: &BenchArgs, pingpong: &Path) -> Result<()> {
    // One port per implementation: a multicast socket only sees its own port's traffic,
    // so idle pongers do not add work to the measured pair.
    let url_c = "udpm://239.255.76.67:7711?ttl=0";
    let url_s = "udpm://239.255.76.67:7712?ttl=0";
    let udp_port: u16 = 7713;
    let _c_pong = Reaped(
        Command::new(pingpong)
            .args(["pong", url_c, "PING", "PONG"])
            .stdin(Stdio::null())
            .spawn()
            .context("starting the C ponger")?,
    );
    let _s_pong = spawn_self(&["bench", "pong-lcm", "--url", url_s])?;
    let port = udp_port.to_string();
    let _u_pong = spawn_self(&["bench", "pong-udp", "--port", &port])?;
    std::thread::sleep(Duration::from_millis(200));
    let mut c = CPinger::spawn(pingpong, url_c, 0)?;
    let mut s = SpinePinger::new(url_s)?;
    let mut u = UdpPinger::new(udp_port)?;
    let rounds = 6usize;
    let per = a.round_trips.div_ceil(rounds);
    for size in SIZES {
        warm_up(&mut c, size, size, "C liblcm ping-pong")?;
        warm_up(&mut s, size, size, "spine ping-pong")?;
        warm_up(&mut u, size, size, "UDP ping-pong")?;
        let (mut vc, mut vs, mut vu) = (Vec::new(), Vec::new(), Vec::new());
        // spine / C of each round's medians: a same-moment ratio per round
        let mut paired = Vec::new();
        for r in 0..rounds {
            let (mut rc, mut rs) = (Vec::new(), Vec::new());
            // rotate the order so that no implementation always runs first
            for side in rotation(r, 3) {
                match side {
                    0 => rc = c.ping(size, size, per)?,
                    1 => rs = s.ping(size, size, per)?,
                    _ => vu.extend(u.ping(size, size, per)?),
                }
            }
            paired.push(median(&rs) / median(&rc));
            vc.extend(rc);
            vs.extend(rs);
        }
        let ratio = us(&vs, 0.5) / us(&vc, 0.5);
        emit(&json!({
            "bench": "transport",
            "case": format!("{size} B round trip"),
            "unit": "us (median)",
            "spine": r3(us(&vs, 0.5)),
            "baseline_name": "raw liblcm ping-pong (C)",
            "baseline": r3(us(&vc, 0.5)),
            "ratio": r3(ratio),
            "goal": "ratio <= 1.05",
            "met": ratio <= 1.05,
            "spine_p99": r3(us(&vs, 0.99)),
            "baseline_p99": r3(us(&vc, 0.99)),
            "spine_best": r3(us(&vs, 0.0)),
            "baseline_best": r3(us(&vc, 0.0)),
            "udp": r3(us(&vu, 0.5)),
            "udp_p99": r3(us(&vu, 0.99)),
            "udp_bytes": size.min(UDP_MAX),
            "ratio_paired_median": r3(median(&paired)),
            "ratio_per_round": paired.iter().map(|x| r3(*x)).collect::<Vec<_>>(),
            "ratio_vs_udp": r3(us(&vs, 0.5) / us(&vu, 0.5)),
            "lcm_c_vs_udp": r3(us(&vc, 0.5) / us(&vu, 0.5)),
            "round_trips": vs.len(),
            "lost": {"spine": lost(&vs), "c": lost(&vc), "udp": lost(&vu)},
        }))?;
    }
    super::guard::run(a)
}

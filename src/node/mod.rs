//! Process roles of the stack (driver, controller, brain, logger, …) and what they share:
//! common command-line options, shutdown on SIGINT/SIGTERM, source ids and the
//! `status_t` heartbeat.

pub mod board_emulator;
pub mod brain;
pub mod control_core;
pub mod controller;
pub mod demo;
pub mod deputy;
pub mod driver;
pub mod driver_core;
mod driver_loop;
pub mod launch;
pub mod logger;
pub mod offline;
pub mod procs;
pub mod replay;
pub mod secure;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::lcm::{Lcm, Publisher};
use crate::msg::{status_t, Channels};
use crate::timing::{now_utime, LoopReport};

/// Options every process role takes (`spine ROLE --lcm-url … --prefix …`).
#[derive(Clone, Debug, PartialEq)]
pub struct CommonOptions {
    /// LCM URL; `None`: `$LCM_DEFAULT_URL`, else liblcm's default
    /// (udpm://239.255.76.67:7667?ttl=0, which keeps traffic on this host).
    pub lcm_url: Option<String>,
    /// Channel prefix; `None`: the robot name in upper case (ARM3 gives ARM3/JOINT_STATE).
    pub prefix: Option<String>,
    /// Source id stamped on every message; `None`: [`default_source_id`].
    pub source_id: Option<i64>,
    /// Stop after this many seconds; `None`: run until SIGINT/SIGTERM.
    pub duration_s: Option<f64>,
    /// Status heartbeat rate, Hz.
    pub status_hz: f64,
}

impl Default for CommonOptions {
    /// The command line's defaults: no overrides, no time limit, 10 Hz heartbeats.
    fn default() -> CommonOptions {
        CommonOptions {
            lcm_url: None,
            prefix: None,
            source_id: None,
            duration_s: None,
            status_hz: 10.0,
        }
    }
}

impl CommonOptions {
    /// The channel names of `robot` under the prefix.
    pub fn channels(&self, robot: &str) -> Channels {
        match &self.prefix {
            Some(p) => Channels { prefix: p.clone() },
            None => Channels::for_robot(robot),
        }
    }
    /// The source id given, else a fresh [`default_source_id`].
    pub fn source_id(&self) -> i64 {
        self.source_id.unwrap_or_else(default_source_id)
    }
    /// Opens LCM on the URL given (or the default).
    pub fn open_lcm(&self) -> anyhow::Result<Lcm> {
        Lcm::new(self.lcm_url.as_deref()).map_err(anyhow::Error::from)
    }
}

/// A source id unlikely to collide between processes: pid in the high bits, start time
/// in the low bits.
pub fn default_source_id() -> i64 {
    let pid = i64::from(std::process::id());
    (pid << 32) | (now_utime() & 0xFFFF_FFFF)
}

/// Per-run entropy for nonces: the start time in µs mixed with the pid. Feed it to
/// `spine_drivers::safety::session_nonce`, which mixes it and never returns 0 (a zero session
/// id is what a sender that forgot the field sends, and `Supervisor::new` refuses it).
pub fn run_entropy() -> u64 {
    (now_utime() as u64) ^ (u64::from(std::process::id()) << 40)
}

/// Whether SCHED_FIFO can be had here (root or CAP_SYS_NICE, and chrt installed); said
/// once on stderr by `who` when not.
pub fn realtime_available(who: &str) -> bool {
    use std::sync::OnceLock;
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        let ok = std::process::Command::new("chrt")
            .args(["-f", "1", "true"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("{who}: real-time priority refused here (needs root or CAP_SYS_NICE); rt_priority ignored");
        }
        ok
    })
}

/// Set when SIGINT or SIGTERM arrives.
pub fn shutdown_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag))?;
    }
    Ok(flag)
}

/// Whether the [`shutdown_flag`] is set.
pub fn stopping(flag: &AtomicBool) -> bool {
    flag.load(Ordering::Relaxed)
}

/// A process's mode as its heartbeat reports it.
#[derive(Clone, Copy, Debug)]
pub struct Health<'a> {
    /// Role-specific mode number.
    pub mode: i8,
    /// The mode's name, e.g. "active", "safe-estop".
    pub mode_name: &'a str,
    /// Fault bits.
    pub faults: i32,
    /// Why the process is in this mode.
    pub reason: &'a str,
}

impl<'a> Health<'a> {
    /// A healthy mode: no faults, no reason.
    pub fn ok(mode: i8, mode_name: &'a str) -> Health<'a> {
        Health {
            mode,
            mode_name,
            faults: 0,
            reason: "",
        }
    }
}

/// Builds and publishes `status_t` heartbeats for one process.
pub struct Heartbeat {
    publisher: Publisher,
    channel: String,
    msg: status_t,
    interval_us: i64,
    last_us: i64,
}

impl Heartbeat {
    /// A heartbeat of process `name` in `role` on `channels`' STATUS channel, at `rate_hz`
    /// (10 Hz when it is not a positive number).
    pub fn new(
        publisher: Publisher,
        channels: &Channels,
        role: &str,
        name: &str,
        source_id: i64,
        rate_hz: f64,
    ) -> Heartbeat {
        let rate = if rate_hz.is_finite() && rate_hz > 0.0 {
            rate_hz
        } else {
            10.0
        };
        Heartbeat {
            publisher,
            channel: channels.status(role),
            msg: status_t {
                source_id,
                role: role.to_owned(),
                name: name.to_owned(),
                ..Default::default()
            },
            interval_us: (1e6 / rate) as i64,
            last_us: 0,
        }
    }

    /// True when a heartbeat is due.
    pub fn due(&self, now_us: i64) -> bool {
        now_us - self.last_us >= self.interval_us
    }

    /// Publishes a heartbeat with the given state and `counters`, followed by the
    /// process's datagram-guard counters (`guard_*`, see [`crate::lcm::guard::counters`]).
    /// Errors are returned, not fatal.
    pub fn publish(
        &mut self,
        now_us: i64,
        health: &Health<'_>,
        timing: &LoopReport,
        counters: &[(&str, i64)],
    ) -> anyhow::Result<()> {
        self.last_us = now_us;
        let m = &mut self.msg;
        m.utime = now_us;
        m.seq += 1;
        m.mode = health.mode;
        m.mode_name.clear();
        m.mode_name.push_str(health.mode_name);
        m.faults = health.faults;
        m.reason.clear();
        m.reason.push_str(health.reason);
        m.loop_period_us = timing.period_us_mean;
        m.loop_jitter_us = timing.jitter_us_max;
        m.compute_us_mean = timing.compute_us_mean;
        m.compute_us_max = timing.compute_us_max;
        m.missed_deadlines = i64::try_from(timing.missed_deadlines).unwrap_or(i64::MAX);
        let guard = crate::lcm::guard::counters();
        let all = counters.iter().chain(guard.iter());
        m.counter_names.clear();
        m.counter_values.clear();
        for (n, v) in all {
            m.counter_names.push((*n).to_owned());
            m.counter_values.push(*v);
        }
        m.num_counters = i32::try_from(m.counter_names.len()).unwrap_or(i32::MAX);
        self.publisher
            .publish(&self.channel, &self.msg)
            .map_err(anyhow::Error::from)
    }
}

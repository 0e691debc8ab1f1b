//! `spine deputy`: one per host; starts, stops and respawns that host's processes on
//! orders sent over LCM, in the style of libbot's procman. Orders are the FULL desired
//! state of the host (stateless: a lost message costs nothing), sent about once a
//! second; the deputy reports the full actual state about once a second, and keeps
//! carrying out its last orders when the sheriff goes quiet. Orders of a new launch (a new
//! launch id) are a fresh desired state: what they ask is started anew, whatever ran for
//! an earlier launch. Stopping escalates SIGINT, SIGTERM, SIGKILL without blocking the
//! loop. A process that keeps ending within a second of starting is given up on after
//! [`MAX_QUICK_EXITS`] tries, and the last lines of its output go into the report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use nix::sys::signal::Signal;
use nix::unistd::Pid;

use super::secure::{AuthArgs, Reloader};
use super::{shutdown_flag, stopping, CommonArgs};
use crate::cli_values::Real;
use crate::msg::Message;
use crate::msg::{deputy_info_t, deputy_orders_t, deputy_proc_info_t, deputy_proc_order_t};
use crate::timing::now_utime;

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine deputy --host cerebellum\n  \
    LCM_DEFAULT_URL='udpm://239.255.76.67:7667?ttl=1' spine deputy --host actuators --log-dir /var/log/spine\n\n\
    Run one deputy on every computer of the robot; `spine launch` (the sheriff) sends each\n\
    its orders. Orders and reports travel on <PREFIX>/DEPUTY/ORDERS and <PREFIX>/DEPUTY/INFO\n\
    (PREFIX defaults to SPINE). Across machines the LCM URL needs ttl=1.")]
pub struct DeputyArgs {
    /// This host's name, as launch files refer to it.
    #[arg(long)]
    pub host: String,
    /// Folder for each process's output (<name>.log); default: the deputy's own stderr.
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// Seconds between the stop signals SIGINT, SIGTERM and SIGKILL (0.05 to 60).
    #[arg(
        long,
        default_value_t = 2.0,
        value_name = "SECONDS",
        value_parser = Real::closed(0.05, 60.0, "s").parser()
    )]
    pub stop_timeout_s: f64,
    /// Report rate, Hz (0.1 to 100).
    #[arg(
        long,
        default_value_t = 1.0,
        value_name = "HZ",
        value_parser = Real::closed(0.1, 100.0, "Hz").parser()
    )]
    pub report_hz: f64,
    /// With --keys (the sheriff's key) and --policy: obey only orders signed by a role
    /// the policy allows on SPINE/DEPUTY/ORDERS, i.e. `spine launch --keys sheriff.key`.
    #[command(flatten)]
    pub auth: AuthArgs,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// Initial and largest respawn backoff, and how long a process must run for the
/// backoff to reset.
const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(5);
const HEALTHY_RUN: Duration = Duration::from_secs(10);
/// A run shorter than this is a quick exit: the process fails at start (a bad argument,
/// a missing file), and respawning it will not help for long.
pub const QUICK_EXIT: Duration = Duration::from_secs(1);
/// After this many quick exits in a row a process is no longer respawned.
pub const MAX_QUICK_EXITS: u32 = 5;
/// How many of a process's last output lines are kept to show why it ended.
pub const TAIL_LINES: usize = 10;
/// At most this many bytes of output are read for those lines.
const TAIL_BYTES: u64 = 2048;

/// Respawn bookkeeping of one process, shared by the deputy and `spine launch`:
/// exponential backoff, and giving up on a process that keeps ending within
/// [`QUICK_EXIT`] of starting.
#[derive(Clone, Debug)]
pub struct Respawn {
    backoff: Duration,
    quick_exits: u32,
    /// Ended quickly [`MAX_QUICK_EXITS`] times in a row: not restarted any more.
    pub gave_up: bool,
}

impl Default for Respawn {
    fn default() -> Self {
        Respawn {
            backoff: BACKOFF_MIN,
            quick_exits: 0,
            gave_up: false,
        }
    }
}

impl Respawn {
    /// Records an unexpected end after running for `ran` (`None`: it could not be
    /// started). Returns how long to wait before the next start, or `None` when it gives
    /// up on the process.
    pub fn ended(&mut self, ran: Option<Duration>) -> Option<Duration> {
        match ran {
            Some(r) if r >= QUICK_EXIT => self.quick_exits = 0,
            _ => self.quick_exits += 1,
        }
        if ran.is_some_and(|r| r >= HEALTHY_RUN) {
            self.backoff = BACKOFF_MIN;
        }
        if self.quick_exits >= MAX_QUICK_EXITS {
            self.gave_up = true;
            return None;
        }
        let wait = self.backoff;
        self.backoff = (self.backoff * 2).min(BACKOFF_MAX);
        Some(wait)
    }

    /// Quick exits in a row so far.
    pub fn quick_exits(&self) -> u32 {
        self.quick_exits
    }
}

/// The line saying that a process is given up on.
pub fn gave_up_line(name: &str) -> String {
    format!(
        "{name} ended within {} s of starting {MAX_QUICK_EXITS} times in a row; it is not \
         restarted again",
        QUICK_EXIT.as_secs_f64()
    )
}

/// The last [`TAIL_LINES`] lines written to `path` after byte `from` (at most
/// [`TAIL_BYTES`] of them), for saying why a process ended. Empty when there are none
/// or the file cannot be read.
pub fn log_tail(path: &Path, from: u64) -> String {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return String::new();
    };
    let len = f.metadata().map_or(0, |m| m.len());
    let start = from.max(len.saturating_sub(TAIL_BYTES)).min(len);
    let mut buf = Vec::new();
    if f.seek(SeekFrom::Start(start)).is_err() || f.take(TAIL_BYTES).read_to_end(&mut buf).is_err()
    {
        return String::new();
    }
    let text = String::from_utf8_lossy(&buf);
    let mut lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    if start > from && !lines.is_empty() {
        lines.remove(0); // cut mid-line
    }
    let keep = lines.len().saturating_sub(TAIL_LINES);
    lines[keep..].join("\n")
}

/// Sends `sig` to a child (it may have exited already: errors are ignored).
pub fn signal(child: &Child, sig: Signal) {
    if let Ok(pid) = i32::try_from(child.id()) {
        let _ = nix::sys::signal::kill(Pid::from_raw(pid), sig);
    }
}

enum Stopping {
    No,
    /// Signal `stage` (0 = INT, 1 = TERM, 2 = KILL) was sent at this time.
    Sent(usize, Instant),
}

struct Managed {
    order: deputy_proc_order_t,
    child: Option<Child>,
    started_at: Option<Instant>,
    starts: i32,
    generation: i32,
    last_exit: String,
    exit_failed: bool,
    /// The process's output file and its length when it was last started.
    log: Option<(PathBuf, u64)>,
    log_tail: String,
    next_start: Option<Instant>,
    respawn: Respawn,
    stopping: Stopping,
    /// Started at least once under the current generation.
    started_this_generation: bool,
    /// The running child was started for an earlier launch: its end is not this launch's.
    carried_over: bool,
    /// Named in the latest orders.
    ordered: bool,
}

impl Managed {
    fn new(order: deputy_proc_order_t) -> Managed {
        Managed {
            generation: order.generation,
            order,
            child: None,
            started_at: None,
            starts: 0,
            last_exit: String::new(),
            exit_failed: false,
            log: None,
            log_tail: String::new(),
            next_start: None,
            respawn: Respawn::default(),
            stopping: Stopping::No,
            started_this_generation: false,
            carried_over: false,
            ordered: true,
        }
    }

    /// Orders of a new launch: everything starts afresh. A process still running from
    /// the earlier launch is stopped and started again for this one.
    fn new_launch(&mut self) {
        self.carried_over = self.child.is_some();
        self.starts = 0;
        self.last_exit.clear();
        self.exit_failed = false;
        self.log_tail.clear();
        self.next_start = None;
        self.respawn = Respawn::default();
        self.started_this_generation = false;
        self.generation = self.order.generation;
    }
}

/// How many superseded launch ids a deputy remembers (their late orders are ignored).
const RETIRED_LAUNCHES: usize = 16;

struct Deputy {
    host: String,
    spine: PathBuf,
    log_dir: Option<PathBuf>,
    stop_timeout: Duration,
    procs: BTreeMap<String, Managed>,
    orders_at: Option<Instant>,
    last_orders: Option<(i64, i64)>,
    /// The launch whose orders this deputy carries out (0: none yet).
    launch_id: i64,
    /// Launches superseded by a newer one, newest last.
    retired: Vec<i64>,
    changed: bool,
}

impl Deputy {
    /// Starts a process; with --log-dir its output goes to `<log-dir>/<name>.log`, whose
    /// path and length at the start are returned.
    fn spawn(&self, m: &deputy_proc_order_t) -> anyhow::Result<(Child, Option<(PathBuf, u64)>)> {
        let mut cmd = if m.rt_priority > 0 && super::realtime_available("spine deputy") {
            let mut c = Command::new("chrt");
            c.args(["-f", &m.rt_priority.clamp(1, 99).to_string()])
                .arg(&self.spine);
            c
        } else {
            Command::new(&self.spine)
        };
        cmd.args(&m.args).stdin(Stdio::null());
        let mut log = None;
        if let Some(dir) = &self.log_dir {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating log folder {}", dir.display()))?;
            let path = dir.join(format!("{}.log", m.name));
            let f = std::fs::File::options()
                .create(true)
                .append(true)
                .open(&path)
                .with_context(|| format!("opening {}", path.display()))?;
            let len = f.metadata().map_or(0, |md| md.len());
            cmd.stdout(
                f.try_clone()
                    .with_context(|| format!("opening {}", path.display()))?,
            )
            .stderr(f);
            log = Some((path, len));
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("running {}", self.spine.display()))?;
        Ok((child, log))
    }

    /// Applies a full-state order for this host.
    fn on_orders(&mut self, o: deputy_orders_t) {
        if o.host != self.host {
            return;
        }
        if self.retired.contains(&o.launch_id) {
            return; // a superseded launch's sheriff: a newer launch owns this host
        }
        // Only newer orders from the same sheriff; a new sheriff (source) is taken at once.
        if let Some((src, seq)) = self.last_orders {
            if src == o.source_id && o.seq <= seq && o.launch_id == self.launch_id {
                return;
            }
        }
        if o.launch_id != self.launch_id {
            eprintln!(
                "deputy {}: orders of a new launch ({:?}, id {:#018x}): starting afresh",
                self.host, o.sheriff, o.launch_id
            );
            if self.launch_id != 0 {
                self.retired.push(self.launch_id);
                if self.retired.len() > RETIRED_LAUNCHES {
                    self.retired.remove(0);
                }
            }
            self.launch_id = o.launch_id;
            for m in self.procs.values_mut() {
                m.new_launch();
            }
            self.changed = true;
        }
        self.last_orders = Some((o.source_id, o.seq));
        self.orders_at = Some(Instant::now());
        let wanted: BTreeMap<String, deputy_proc_order_t> =
            o.procs.into_iter().map(|p| (p.name.clone(), p)).collect();
        for (name, m) in &mut self.procs {
            if !wanted.contains_key(name) {
                m.order.run = false; // no longer ordered: stop, then forget
                m.ordered = false;
            }
        }
        for (name, order) in wanted {
            match self.procs.get_mut(&name) {
                Some(m) => {
                    if m.order != order {
                        self.changed = true;
                    }
                    m.order = order;
                    m.ordered = true;
                }
                None => {
                    self.changed = true;
                    self.procs.insert(name, Managed::new(order));
                }
            }
        }
    }

    /// One pass of the control loop: reap, stop, start.
    fn reconcile(&mut self) {
        let now = Instant::now();
        let mut spawns = Vec::new();
        for (name, m) in &mut self.procs {
            // a new generation restarts a running process
            if m.generation != m.order.generation {
                m.generation = m.order.generation;
                m.started_this_generation = false;
                m.next_start = None;
                m.respawn = Respawn::default();
            }
            let must_stop = !m.order.run || !m.started_this_generation;
            // reap
            if let Some(c) = &mut m.child {
                if let Ok(Some(st)) = c.try_wait() {
                    m.child = None;
                    m.stopping = Stopping::No;
                    self.changed = true;
                    if std::mem::take(&mut m.carried_over) {
                        eprintln!(
                            "deputy {}: {name} of the previous launch ended ({st})",
                            self.host
                        );
                    } else {
                        let ran = m.started_at.map_or(Duration::ZERO, |t| now - t);
                        eprintln!(
                            "deputy {}: {name} exited ({st}) after {:.1} s",
                            self.host,
                            ran.as_secs_f64()
                        );
                        m.last_exit = st.to_string();
                        m.exit_failed = !st.success();
                        m.log_tail = m
                            .log
                            .as_ref()
                            .map_or_else(String::new, |(p, from)| log_tail(p, *from));
                        if !must_stop && m.order.respawn {
                            match m.respawn.ended(Some(ran)) {
                                Some(wait) => m.next_start = Some(now + wait),
                                None => {
                                    eprintln!("deputy {}: {}", self.host, gave_up_line(name))
                                }
                            }
                        }
                    }
                }
            }
            if let (true, Some(c)) = (must_stop, &m.child) {
                let next_stage = match m.stopping {
                    Stopping::No => Some(0),
                    Stopping::Sent(s, t) if now - t >= self.stop_timeout && s < 2 => Some(s + 1),
                    Stopping::Sent(_, _) => None,
                };
                if let Some(stage) = next_stage {
                    signal(c, [Signal::SIGINT, Signal::SIGTERM, Signal::SIGKILL][stage]);
                    m.stopping = Stopping::Sent(stage, now);
                }
                continue;
            }
            if m.order.run && m.child.is_none() {
                let first = !m.started_this_generation;
                let due = m.next_start.is_some_and(|t| now >= t);
                if first || due {
                    spawns.push(name.clone());
                }
            }
        }
        for name in spawns {
            let Some(order) = self.procs.get(&name).map(|m| m.order.clone()) else {
                continue;
            };
            let r = self.spawn(&order);
            if let Some(m) = self.procs.get_mut(&name) {
                m.started_this_generation = true;
                m.next_start = None;
                match r {
                    Ok((c, log)) => {
                        eprintln!(
                            "deputy {}: started {name} (pid {}): spine {}",
                            self.host,
                            c.id(),
                            order.args.join(" ")
                        );
                        m.child = Some(c);
                        m.log = log;
                        m.started_at = Some(now);
                        m.starts += 1;
                    }
                    Err(e) => {
                        m.last_exit = format!("could not start: {e:#}");
                        m.exit_failed = true;
                        m.log_tail.clear();
                        eprintln!("deputy {}: {name}: {}", self.host, m.last_exit);
                        if m.order.respawn {
                            match m.respawn.ended(None) {
                                Some(wait) => m.next_start = Some(now + wait),
                                None => {
                                    eprintln!("deputy {}: {}", self.host, gave_up_line(&name))
                                }
                            }
                        }
                    }
                }
                self.changed = true;
            }
        }
        // forget stopped processes that are no longer ordered at all
        self.procs.retain(|_, m| m.ordered || m.child.is_some());
    }

    fn info(&self, source_id: i64, seq: i64) -> deputy_info_t {
        let procs: Vec<deputy_proc_info_t> = self
            .procs
            .values()
            .map(|m| deputy_proc_info_t {
                name: m.order.name.clone(),
                pid: m
                    .child
                    .as_ref()
                    .filter(|_| !m.carried_over)
                    .map_or(0, |c| i32::try_from(c.id()).unwrap_or(0)),
                running: m.child.is_some() && !m.carried_over,
                starts: m.starts,
                generation: m.generation,
                last_exit: m.last_exit.clone(),
                exit_failed: m.exit_failed,
                gave_up: m.respawn.gave_up,
                log_tail: m.log_tail.clone(),
            })
            .collect();
        deputy_info_t {
            utime: now_utime(),
            seq,
            source_id,
            launch_id: self.launch_id,
            host: self.host.clone(),
            orders_age_us: self.orders_at.map_or(-1, |t| {
                i64::try_from(t.elapsed().as_micros()).unwrap_or(i64::MAX)
            }),
            num_procs: procs.len() as i32,
            procs,
        }
    }

    /// Stops everything, escalating, and waits (used when the deputy itself stops).
    fn stop_all(&mut self) {
        for m in self.procs.values_mut() {
            m.order.run = false;
        }
        let t = Instant::now();
        let limit = self.stop_timeout * 3 + Duration::from_secs(1);
        while self.procs.values().any(|m| m.child.is_some()) && t.elapsed() < limit {
            self.reconcile();
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

pub fn run(args: &DeputyArgs) -> anyhow::Result<()> {
    if args.host.is_empty() || args.host.contains('/') {
        anyhow::bail!("--host must be a non-empty name without '/'");
    }
    if !(args.report_hz.is_finite() && args.report_hz > 0.0) {
        anyhow::bail!("--report-hz must be positive");
    }
    if let Some(dir) = &args.log_dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the --log-dir folder {}", dir.display()))?;
    }
    let stop = shutdown_flag()?;
    let ch = args.common.channels("spine");
    let source_id = args.common.source_id();
    let mut lcm = args.common.open_lcm()?;
    let mut gate = args.auth.verifier("the sheriff's orders")?;
    let mut reloader = Reloader::register()?;
    if gate.is_none() {
        eprintln!(
            "deputy {}: orders are unauthenticated (no --keys): any host on the bus can start processes here",
            args.host
        );
    }
    let (_sub, rx) = lcm
        .subscribe_raw_channel(&regex::escape(&ch.deputy_orders()), 64)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut d = Deputy {
        host: args.host.clone(),
        spine: std::env::current_exe().context("locating the spine binary")?,
        log_dir: args.log_dir.clone(),
        stop_timeout: Duration::from_secs_f64(args.stop_timeout_s.clamp(0.05, 60.0)),
        procs: BTreeMap::new(),
        orders_at: None,
        last_orders: None,
        launch_id: 0,
        retired: Vec::new(),
        changed: false,
    };
    let report_every = Duration::from_secs_f64(1.0 / args.report_hz);
    let mut last_report = Instant::now() - report_every;
    let mut seq = 0i64;
    let mut rejected = 0u64;
    let started = Instant::now();
    let deadline = args.common.duration_s.map(Duration::from_secs_f64);
    eprintln!(
        "deputy {}: waiting for orders on {}",
        d.host,
        ch.deputy_orders()
    );
    while !stopping(&stop) && deadline.is_none_or(|t| started.elapsed() < t) {
        lcm.handle_timeout(Duration::from_millis(20))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        while let Ok(m) = rx.try_recv() {
            let orders = match gate.as_mut() {
                None => deputy_orders_t::decode(&m.msg).map_err(|e| e.to_string()),
                Some(v) => v
                    .open_from::<deputy_orders_t>(&m.channel, &m.msg, m.recv_utime, |o| o.source_id)
                    .map(|o| o.msg)
                    .map_err(|r| r.to_string()),
            };
            match orders {
                Ok(o) => d.on_orders(o),
                Err(e) => {
                    rejected += 1;
                    if rejected == 1 || rejected.is_multiple_of(100) {
                        eprintln!("deputy {}: ignored orders ({e}); {rejected} so far", d.host);
                    }
                }
            }
        }
        if reloader.asked() {
            reloader.reload(
                &format!("deputy {}", d.host),
                &args.auth,
                None,
                gate.as_mut(),
            );
        }
        d.reconcile();
        if d.changed || last_report.elapsed() >= report_every {
            d.changed = false;
            last_report = Instant::now();
            seq += 1;
            let info = d.info(source_id, seq);
            if let Err(e) = lcm.publish(&ch.deputy_info(), &info) {
                eprintln!("deputy {}: report failed: {e}", d.host);
            }
        }
    }
    eprintln!("deputy {}: stopping its processes", d.host);
    d.stop_all();
    seq += 1;
    let info = d.info(source_id, seq);
    let _ = lcm.publish(&ch.deputy_info(), &info);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn respawn_gives_up_after_quick_exits_in_a_row_only() {
        let mut r = Respawn::default();
        let quick = Some(Duration::from_millis(50));
        let waits: Vec<Option<Duration>> = (0..4).map(|_| r.ended(quick)).collect();
        assert_eq!(
            waits,
            [100, 200, 400, 800].map(|ms| Some(Duration::from_millis(ms)))
        );
        // a run past the first second breaks the series
        assert!(r.ended(Some(Duration::from_secs(2))).is_some());
        assert_eq!(r.quick_exits(), 0);
        for _ in 0..MAX_QUICK_EXITS - 1 {
            assert!(r.ended(quick).is_some());
        }
        // a process that cannot even be started counts as a quick exit
        assert_eq!(r.ended(None), None);
        assert!(r.gave_up);
        // a healthy run resets the backoff
        let mut r = Respawn::default();
        for _ in 0..3 {
            r.ended(Some(Duration::from_secs(2)));
        }
        assert_eq!(
            r.ended(Some(HEALTHY_RUN)),
            Some(BACKOFF_MIN),
            "backoff after a healthy run"
        );
    }

    #[test]
    fn log_tail_is_the_last_lines_of_the_last_run() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("x.log");
        std::fs::write(&p, "old run\nold error\n").expect("write");
        let from = std::fs::metadata(&p).expect("len").len();
        let mut text = String::new();
        for i in 0..30 {
            text.push_str(&format!("line {i}\n"));
        }
        text.push_str("\nerror: the last words\n");
        std::fs::OpenOptions::new()
            .append(true)
            .open(&p)
            .and_then(|mut f| std::io::Write::write_all(&mut f, text.as_bytes()))
            .expect("append");
        let tail = log_tail(&p, from);
        let lines: Vec<&str> = tail.lines().collect();
        assert_eq!(lines.len(), TAIL_LINES, "{tail}");
        assert_eq!(lines.last(), Some(&"error: the last words"));
        assert_eq!(lines.first(), Some(&"line 21"));
        assert!(!tail.contains("old"), "{tail}");
        // nothing written since `from`, or no file: nothing
        let len = std::fs::metadata(&p).expect("len").len();
        assert_eq!(log_tail(&p, len), "");
        assert_eq!(log_tail(&dir.path().join("none.log"), 0), "");
        // a line cut by the byte limit is dropped, not shown in part
        std::fs::write(&p, "x".repeat(5000) + "\nshort\n").expect("write");
        assert_eq!(log_tail(&p, 0), "short");
    }
}

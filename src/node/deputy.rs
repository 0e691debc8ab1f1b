//! `spine deputy`: one per host; starts, stops and respawns that host's processes on
//! orders sent over LCM, in the style of libbot's procman. Orders are the FULL desired
//! state of the host (stateless: a lost message costs nothing), sent about once a
//! second; the deputy reports the full actual state about once a second, and keeps
//! carrying out its last orders when the sheriff goes quiet. Orders of a new launch (a new
//! launch id) are a fresh desired state: what they ask is started anew, whatever ran for
//! an earlier launch. Stopping escalates SIGINT, SIGTERM, SIGKILL without blocking the
//! loop. A process that keeps ending within a second of starting is given up on after
//! [`MAX_QUICK_EXITS`](super::procs::MAX_QUICK_EXITS) tries, and the last lines of its output go into the report.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use nix::sys::signal::Signal;

use super::procs::{self, gave_up_line, log_tail, signal, Respawn};
use super::secure::{AuthOptions, Reloader};
use super::{shutdown_flag, stopping, CommonOptions};
use crate::msg::Message;
use crate::msg::{deputy_info_t, deputy_orders_t, deputy_proc_info_t, deputy_proc_order_t};
use crate::timing::now_utime;

/// `spine deputy`: this host's name, where its processes' output goes, how they are stopped.
#[derive(Debug, Clone)]
pub struct DeputyOptions {
    /// This host's name, as launch files refer to it.
    pub host: String,
    /// Folder for each process's output (`<name>.log`); default: the deputy's own stderr.
    pub log_dir: Option<PathBuf>,
    /// Seconds between the stop signals SIGINT, SIGTERM and SIGKILL (0.05 to 60).
    pub stop_timeout_s: f64,
    /// Report rate, Hz (0.1 to 100).
    pub report_hz: f64,
    /// With --keys (the sheriff's key) and --policy: obey only orders signed by a role
    /// the policy allows on SPINE/DEPUTY/ORDERS, i.e. `spine launch --keys sheriff.key`.
    pub auth: AuthOptions,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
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
        let rt = (m.rt_priority > 0).then_some(i32::from(m.rt_priority));
        let mut cmd = procs::command(&self.spine, rt, "spine deputy");
        cmd.args(&m.args).stdin(Stdio::null());
        let mut log = None;
        if let Some(dir) = &self.log_dir {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating log folder {}", dir.display()))?;
            let path = dir.join(format!("{}.log", m.name));
            let (out, err, len) = procs::append_log(&path)?;
            cmd.stdout(out).stderr(err);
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

/// `spine deputy`: obeys the sheriff's orders for this host and reports until stopped.
pub fn run(args: &DeputyOptions) -> anyhow::Result<()> {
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
    let (_sub, rx) = lcm.subscribe_raw_channel(&regex::escape(&ch.deputy_orders()), 64)?;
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
        lcm.handle_timeout(Duration::from_millis(20))?;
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
                    if rejected == 1 || rejected % 100 == 0 {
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

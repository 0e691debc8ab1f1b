//! `spine launch FILE.toml`: starts a whole stack from a launch file, supervises it
//! (optional respawn with backoff), stops it cleanly (SIGINT, then SIGTERM, then
//! SIGKILL, each after a timeout, in reverse start order so the logger stops last), and
//! writes a run folder: each process's output, the log, CSV, PNG figures and a summary.

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;

mod file;
mod summary;

pub use file::{LaunchFile, ProcessSpec};

use super::procs::{self, gave_up_line, stop_child, Respawn, MAX_QUICK_EXITS};
use super::secure::AuthOptions;
use super::{shutdown_flag, stopping};

use crate::msg::{deputy_info_t, deputy_orders_t, deputy_proc_order_t, Channels};

/// `spine launch`: the launch file and where the run goes.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The launch file (TOML); a name that is no file, such as `balancer` or
    /// `launch/balancer.toml` outside a checkout, is the built-in launch file of that name.
    pub file: PathBuf,
    /// Override the run length, s.
    pub duration_s: Option<f64>,
    /// Folder under which the run folder is created (default: the file's `run_root`, else runs/).
    pub run_dir: Option<PathBuf>,
    /// Exact run folder to use (created; default: `<run-dir>/<name>-<timestamp>`).
    pub run_folder: Option<PathBuf>,
    /// Skip the summary, CSV and figures.
    pub no_summary: bool,
    /// With --keys: sign the deputies' orders with a key of this role.
    pub sign_as: String,
    /// --keys: the sheriff's key, for deputies that check orders (--policy is not used).
    pub auth: AuthOptions,
    /// The file's `optional` processes to start too (e.g. `foxglove`).
    pub with: Vec<String>,
}

/// Latest report of a remote process by its deputy, for this launch.
#[derive(Clone, Debug, Default, PartialEq)]
struct RemoteState {
    running: bool,
    starts: i32,
    last_exit: String,
    exit_failed: bool,
    gave_up: bool,
    log_tail: String,
}

impl RemoteState {
    /// Runs that have ended.
    fn ended(&self) -> i32 {
        self.starts - i32::from(self.running)
    }
}

struct Proc {
    spec: ProcessSpec,
    /// Runs on another host, through that host's deputy.
    remote: Option<String>,
    /// Latest deputy report of a remote process.
    remote_state: Option<RemoteState>,
    child: Option<Child>,
    started_at: Option<Instant>,
    /// Length of a local process's log when it was last started (its tail is what that
    /// run wrote).
    log_from: u64,
    /// Successful starts.
    starts: u32,
    next_start: Option<Instant>,
    respawn: Respawn,
    exits: Vec<String>,
    /// How its last run ended (failed?, how); `None` while it runs or before it ran.
    last_end: Option<(bool, String)>,
    /// The log lines shown last, not to repeat them for every quick exit.
    shown_tail: String,
}

impl Proc {
    fn new(spec: &ProcessSpec) -> Proc {
        Proc {
            spec: spec.clone(),
            remote: spec.host.clone().filter(|h| h != "localhost"),
            remote_state: None,
            child: None,
            started_at: None,
            log_from: 0,
            starts: 0,
            next_start: None,
            respawn: Respawn::default(),
            exits: Vec::new(),
            last_end: None,
            shown_tail: String::new(),
        }
    }

    /// Whether it runs, or will run: a local process waiting to be respawned, a remote
    /// one its deputy has not started yet or will respawn.
    fn pending(&self) -> bool {
        match (&self.remote, &self.remote_state) {
            (None, _) => self.child.is_some() || self.next_start.is_some(),
            (Some(_), None) => true,
            (Some(_), Some(s)) => {
                s.running
                    || (s.starts == 0 && s.last_exit.is_empty())
                    || (self.spec.respawn && !s.gave_up)
            }
        }
    }

    /// What went wrong with it, if anything: it never ran, it was given up on, or its
    /// last run ended in failure before the stop.
    fn problem(&self, sheriff: &Sheriff) -> Option<String> {
        let gave_up = || format!("given up on after {MAX_QUICK_EXITS} quick exits");
        match &self.remote {
            None => {
                let last = self.last_end.as_ref();
                if self.starts == 0 {
                    Some(format!(
                        "never ran ({})",
                        last.map_or("not started", |(_, how)| how.as_str())
                    ))
                } else if self.respawn.gave_up {
                    Some(format!(
                        "{}; last: {}",
                        gave_up(),
                        last.map_or("", |l| &l.1)
                    ))
                } else {
                    match last {
                        Some((true, how)) if self.child.is_none() => {
                            Some(format!("ended in failure ({how})"))
                        }
                        _ => None,
                    }
                }
            }
            Some(host) => match &self.remote_state {
                None => Some(format!("never ran on {host}: {}", sheriff.host_note(host))),
                Some(s) if s.starts == 0 => Some(format!(
                    "never ran on {host}: {}",
                    if s.last_exit.is_empty() {
                        "its deputy did not start it".to_owned()
                    } else {
                        s.last_exit.clone()
                    }
                )),
                Some(s) if s.gave_up => {
                    Some(format!("on {host}: {}; last: {}", gave_up(), s.last_exit))
                }
                Some(s) if !s.running && s.exit_failed => {
                    Some(format!("ended in failure on {host} ({})", s.last_exit))
                }
                Some(_) => None,
            },
        }
    }

    /// Prints the last lines of its output (`whence` names where they come from), unless
    /// they are the ones shown last.
    fn show_tail(&mut self, tail: &str, whence: &str) {
        if tail.is_empty() {
            eprintln!("spine launch:   ({whence}: no output)");
        } else if tail == self.shown_tail {
            eprintln!("spine launch:   ({whence}: the same last lines as above)");
        } else {
            eprintln!("spine launch:   last lines of {whence}:");
            for l in tail.lines() {
                eprintln!("spine launch:   | {l}");
            }
            self.shown_tail = tail.to_owned();
        }
    }
}

fn log_path(run: &Path, spec: &ProcessSpec) -> PathBuf {
    run.join(format!("{}.log", spec.name))
}

/// Starts a local process; its output goes to `<run>/<name>.log`, whose length before
/// the start is returned with it.
fn spawn(spine: &Path, spec: &ProcessSpec, run: &Path) -> anyhow::Result<(Child, u64)> {
    let args: Vec<String> = spec
        .args
        .iter()
        .map(|a| a.replace("{run}", &run.display().to_string()))
        .collect();
    let path = log_path(run, spec);
    let (out, err, from) = procs::append_log(&path)?;
    let mut cmd = procs::command(spine, spec.rt_priority.map(i32::from), "spine launch");
    let child = cmd
        .args(&args)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .with_context(|| format!("starting {}: spine {}", spec.name, args.join(" ")))?;
    Ok((child, from))
}

/// A random launch id, never 0 (deputies tell launches apart by it).
fn new_launch_id() -> i64 {
    let mut b = [0u8; 8];
    let id = match getrandom::getrandom(&mut b) {
        Ok(()) => i64::from_ne_bytes(b),
        Err(_) => spine_drivers::safety::session_nonce(super::run_entropy()),
    };
    if id == 0 {
        1
    } else {
        id
    }
}

/// Starts (or restarts) a local process, recording a failure to start as its end.
fn start_local(p: &mut Proc, spine: &Path, run_dir: &Path, started: Instant) {
    match spawn(spine, &p.spec, run_dir) {
        Ok((c, from)) => {
            let _ = if p.starts == 0 {
                crate::outln!(
                    "  started {:<12} pid {:>7}  spine {}",
                    p.spec.name,
                    c.id(),
                    p.spec.args.join(" ")
                )
            } else {
                eprintln!("spine launch: respawned {} (pid {})", p.spec.name, c.id());
                Ok(())
            };
            p.child = Some(c);
            p.started_at = Some(Instant::now());
            p.log_from = from;
            p.last_end = None;
            p.starts += 1;
        }
        Err(e) => {
            let how = format!("could not start: {e:#}");
            eprintln!(
                "spine launch: {} {how} at t = {:.2} s",
                p.spec.name,
                started.elapsed().as_secs_f64()
            );
            p.exits.push(how.clone());
            p.last_end = Some((true, how));
            if p.spec.respawn {
                match p.respawn.ended(None) {
                    Some(wait) => p.next_start = Some(Instant::now() + wait),
                    None => eprintln!("spine launch: {}", gave_up_line(&p.spec.name)),
                }
            }
        }
    }
}

/// Reaps a local process that has ended: says how, with its last log lines when the
/// end was unexpected, and schedules the respawn.
fn reap_local(p: &mut Proc, run_dir: &Path, started: Instant) {
    let Some(c) = &mut p.child else { return };
    let Ok(Some(st)) = c.try_wait() else { return };
    p.child = None;
    let ran = p.started_at.map_or(Duration::ZERO, |t| t.elapsed());
    let msg = format!(
        "{} exited ({st}) at t = {:.2} s",
        p.spec.name,
        started.elapsed().as_secs_f64()
    );
    eprintln!("spine launch: {msg}");
    p.exits.push(msg);
    p.last_end = Some((!st.success(), st.to_string()));
    if !st.success() || p.spec.respawn {
        let path = log_path(run_dir, &p.spec);
        let tail = procs::log_tail(&path, p.log_from);
        p.show_tail(&tail, &path.display().to_string());
    }
    if p.spec.respawn {
        match p.respawn.ended(Some(ran)) {
            Some(wait) => p.next_start = Some(Instant::now() + wait),
            None => eprintln!("spine launch: {}", gave_up_line(&p.spec.name)),
        }
    }
}

/// Takes in the latest report of a remote process: says when it ended (with the last
/// lines of its output), was respawned or given up on.
fn follow_remote(p: &mut Proc, host: &str, now: RemoteState, started: Instant) {
    let prev = p.remote_state.clone().unwrap_or_default();
    let t = started.elapsed().as_secs_f64();
    if now.ended() > prev.ended() {
        let msg = format!(
            "{} exited on {host} ({}) by t = {t:.2} s",
            p.spec.name, now.last_exit
        );
        eprintln!("spine launch: {msg}");
        if now.exit_failed || p.spec.respawn {
            let tail = now.log_tail.clone();
            p.show_tail(&tail, &format!("its output on {host}"));
        }
        if !p.spec.respawn || now.gave_up {
            p.exits.push(msg);
        }
    }
    if p.remote_state.is_some() && now.starts > prev.starts && prev.starts > 0 {
        eprintln!(
            "spine launch: {} respawned on {host} (start {})",
            p.spec.name, now.starts
        );
        p.exits
            .push(format!("respawned on {host} after: {}", now.last_exit));
    }
    if now.starts == 0 && !now.last_exit.is_empty() && now.last_exit != prev.last_exit {
        eprintln!("spine launch: {} on {host}: {}", p.spec.name, now.last_exit);
        p.exits.push(now.last_exit.clone());
    }
    if now.gave_up && !prev.gave_up {
        eprintln!("spine launch: on {host}: {}", gave_up_line(&p.spec.name));
    }
    p.remote_state = Some(now);
}

/// `spine launch`: starts the file's processes (here or through deputies), supervises
/// them for the run's length, stops them and writes the summary.
pub fn run(args: &LaunchOptions) -> anyhow::Result<()> {
    let mut file = LaunchFile::parse(&crate::config::launch_file(&args.file)?)?;
    file.select_optional(&args.with)?;
    let duration = args.duration_s.unwrap_or(file.duration_s);
    if !(duration.is_finite() && duration > 0.0) {
        anyhow::bail!("--duration-s must be positive");
    }
    let stamp = chrono_stamp();
    let run_dir = match &args.run_folder {
        Some(f) => f.clone(),
        None => args
            .run_dir
            .clone()
            .or_else(|| file.run_root.clone())
            .unwrap_or_else(|| PathBuf::from("runs"))
            .join(format!("{}-{stamp}", file.name)),
    };
    std::fs::create_dir_all(&run_dir)
        .with_context(|| format!("creating run folder {}", run_dir.display()))?;
    let spine = std::env::current_exe().context("locating the spine binary")?;
    let stop = shutdown_flag()?;
    let timeout = Duration::from_secs_f64(file.stop_timeout_s.clamp(0.1, 60.0));
    // a closed stdout must not stop the supervision: what launch prints there is progress
    let _ = crate::outln!(
        "spine launch: {} for {duration:.1} s, run folder {}",
        file.name,
        run_dir.display()
    );
    let mut sheriff = Sheriff::new(&file.name, &run_dir, &args.auth, &args.sign_as)?;
    let mut procs: Vec<Proc> = Vec::new();
    let started = Instant::now();
    for spec in &file.processes {
        let mut p = Proc::new(spec);
        match p.remote.clone() {
            Some(host) => {
                sheriff.order(&host, spec, true);
                sheriff.publish()?;
                let _ = crate::outln!(
                    "  ordered {:<12} on host {host:<10} spine {}",
                    spec.name,
                    spec.args.join(" ")
                );
            }
            None => start_local(&mut p, &spine, &run_dir, started),
        }
        procs.push(p);
        if spec.start_delay_s > 0.0 && spec.start_delay_s.is_finite() {
            std::thread::sleep(Duration::from_secs_f64(spec.start_delay_s));
        }
    }
    let started = Instant::now();
    let mut last_progress = Instant::now();
    let mut warned = std::collections::HashSet::new();
    while started.elapsed().as_secs_f64() < duration && !stopping(&stop) {
        sheriff.pump(Duration::from_millis(20))?;
        for p in &mut procs {
            if let Some(host) = p.remote.clone() {
                if let Some(now) = sheriff.state(&host, &p.spec.name) {
                    if p.remote_state.as_ref() != Some(&now) {
                        follow_remote(p, &host, now, started);
                    }
                }
                continue;
            }
            reap_local(p, &run_dir, started);
            if p.child.is_none() && p.next_start.is_some_and(|t| Instant::now() >= t) {
                p.next_start = None;
                start_local(p, &spine, &run_dir, started);
            }
        }
        if !procs.iter().any(Proc::pending) {
            eprintln!(
                "spine launch: no process runs or will be restarted: ending the run at t = {:.2} s",
                started.elapsed().as_secs_f64()
            );
            break;
        }
        if last_progress.elapsed() >= Duration::from_secs(2) {
            last_progress = Instant::now();
            for (host, note) in sheriff.troubled_hosts() {
                if warned.insert(host.clone()) {
                    eprintln!("spine launch: {note}");
                }
            }
            let alive = procs
                .iter()
                .filter(|p| p.child.is_some() || p.remote_state.as_ref().is_some_and(|r| r.running))
                .count();
            let _ = crate::outln!(
                "  t = {:>5.1} s / {duration:.1} s, {alive}/{} processes running",
                started.elapsed().as_secs_f64(),
                procs.len()
            );
        }
    }
    // what went wrong is judged on the run itself, before the stop
    let problems: Vec<(String, String)> = procs
        .iter()
        .filter_map(|p| p.problem(&sheriff).map(|why| (p.spec.name.clone(), why)))
        .collect();
    let _ = crate::outln!(
        "spine launch: stopping (SIGINT, then SIGTERM, then SIGKILL after {:.1} s each)",
        timeout.as_secs_f64()
    );
    for p in procs.iter_mut().rev() {
        if let Some(host) = p.remote.clone() {
            let how = stop_remote(&mut sheriff, &host, &p.spec, timeout)?;
            let _ = crate::outln!("  {:<12} {how}", p.spec.name);
            continue;
        }
        if let Some(mut c) = p.child.take() {
            let how = stop_child(&mut c, timeout);
            let _ = crate::outln!("  {:<12} {how}", p.spec.name);
        }
    }
    if !args.no_summary {
        summary::summarize(&file, &run_dir, &procs)?;
    }
    if problems.is_empty() {
        return Ok(());
    }
    for (name, why) in &problems {
        eprintln!("spine launch: {name} {why}");
    }
    let names: Vec<&str> = problems.iter().map(|(n, _)| n.as_str()).collect();
    anyhow::bail!(
        "{} of {} processes never ran or ended in failure: {}",
        problems.len(),
        procs.len(),
        names.join(", ")
    )
}

/// Orders `spec` stopped on `host` and waits for its deputy to say so (up to three
/// stop timeouts and 2 s); returns how it ended.
fn stop_remote(
    sheriff: &mut Sheriff,
    host: &str,
    spec: &ProcessSpec,
    timeout: Duration,
) -> anyhow::Result<String> {
    sheriff.order(host, spec, false);
    sheriff.publish()?;
    if !sheriff.state(host, &spec.name).is_some_and(|s| s.running) {
        return Ok(format!("not running on {host}"));
    }
    let t = Instant::now();
    let limit = timeout * 3 + Duration::from_secs(2);
    while t.elapsed() < limit {
        sheriff.pump(Duration::from_millis(20))?;
        if let Some(s) = sheriff.state(host, &spec.name) {
            if !s.running {
                return Ok(format!("stopped by its deputy on {host} ({})", s.last_exit));
            }
        }
    }
    Ok("no report from its deputy".to_string())
}

/// The sheriff side of procman: full-state orders per host, about 1 Hz, and the
/// deputies' latest reports.
struct Sheriff {
    lcm: crate::lcm::Lcm,
    rx: crossbeam_channel::Receiver<crate::lcm::Received<deputy_info_t>>,
    orders: std::collections::BTreeMap<String, deputy_orders_t>,
    infos: std::collections::HashMap<String, deputy_info_t>,
    channel: String,
    last_publish: Instant,
    /// When orders first went to each host.
    first_orders: std::collections::HashMap<String, Instant>,
    source_id: i64,
    /// This run's id: deputies start afresh on orders with a new one.
    launch_id: i64,
    name: String,
    run_dir: PathBuf,
    signer: Option<crate::auth::Signer>,
}

impl Sheriff {
    fn new(
        name: &str,
        run_dir: &Path,
        auth: &AuthOptions,
        sign_as: &str,
    ) -> anyhow::Result<Sheriff> {
        let source_id = super::default_source_id();
        let signer = auth.signer(sign_as, source_id)?;
        let mut lcm = crate::lcm::Lcm::new(None)?;
        let ch = Channels::for_robot("spine");
        let (_sub, rx) = lcm.subscribe_channel::<deputy_info_t>(&ch.deputy_info(), 256)?;
        Ok(Sheriff {
            lcm,
            rx,
            orders: Default::default(),
            infos: Default::default(),
            channel: ch.deputy_orders(),
            last_publish: Instant::now(),
            first_orders: Default::default(),
            source_id,
            launch_id: new_launch_id(),
            name: name.to_owned(),
            run_dir: run_dir.to_owned(),
            signer,
        })
    }

    fn order(&mut self, host: &str, spec: &ProcessSpec, run: bool) {
        self.first_orders
            .entry(host.to_owned())
            .or_insert_with(Instant::now);
        let o = self
            .orders
            .entry(host.to_owned())
            .or_insert_with(|| deputy_orders_t {
                source_id: self.source_id,
                launch_id: self.launch_id,
                sheriff: self.name.clone(),
                host: host.to_owned(),
                ..Default::default()
            });
        let args: Vec<String> = spec
            .args
            .iter()
            .map(|a| a.replace("{run}", &self.run_dir.display().to_string()))
            .collect();
        let p = deputy_proc_order_t {
            name: spec.name.clone(),
            num_args: args.len() as i32,
            args,
            run,
            respawn: spec.respawn,
            generation: 0,
            rt_priority: spec
                .rt_priority
                .map_or(0, |p| i8::try_from(p.clamp(1, 99)).unwrap_or(99)),
        };
        match o.procs.iter_mut().find(|x| x.name == spec.name) {
            Some(x) => *x = p,
            None => o.procs.push(p),
        }
        o.num_procs = o.procs.len() as i32;
    }

    /// Sends every host its full orders.
    fn publish(&mut self) -> anyhow::Result<()> {
        self.last_publish = Instant::now();
        for o in self.orders.values_mut() {
            o.utime = crate::timing::now_utime();
            o.seq += 1;
            // orders are re-sent every second, so a failed send is only reported
            let publisher = self.lcm.publisher();
            if let Err(e) =
                super::secure::publish(&publisher, self.signer.as_mut(), &self.channel, &*o)
            {
                eprintln!("spine launch: sending orders to {} failed: {e}", o.host);
            }
        }
        Ok(())
    }

    /// Handles reports for up to `wait`, and re-sends the orders every second.
    fn pump(&mut self, wait: Duration) -> anyhow::Result<()> {
        self.lcm.handle_timeout(wait)?;
        while let Ok(r) = self.rx.try_recv() {
            self.infos.insert(r.msg.host.clone(), r.msg);
        }
        if !self.orders.is_empty() && self.last_publish.elapsed() >= Duration::from_secs(1) {
            self.publish()?;
        }
        Ok(())
    }

    /// Why the deputy of `host` may not carry out these orders, as far as its reports say.
    fn host_note(&self, host: &str) -> String {
        let keys = if self.signer.is_some() {
            "this sheriff signs: do the keys match, and are the clocks in sync?"
        } else {
            "if it checks keys (spine deputy --keys), run spine launch --keys with the sheriff key"
        };
        match self.infos.get(host) {
            None => format!(
                "no deputy reported from host {host} (is `spine deputy --host {host}` running, \
                 on the same LCM URL?)"
            ),
            Some(i) if i.orders_age_us < 0 => {
                format!("the deputy on {host} reports no accepted orders yet; {keys}")
            }
            Some(i) if i.launch_id != self.launch_id => format!(
                "the deputy on {host} carries out the orders of another launch ({:#018x}); \
                 is another spine launch running against it?",
                i.launch_id
            ),
            Some(_) => format!("the deputy on {host} has taken this launch's orders"),
        }
    }

    /// Hosts given orders over 2 s ago whose deputy does not carry them out (none
    /// reported, none accepted: unsigned orders to a deputy that checks keys, a wrong key;
    /// or another launch's), with why.
    fn troubled_hosts(&self) -> Vec<(String, String)> {
        self.orders
            .keys()
            .filter(|h| {
                self.first_orders
                    .get(*h)
                    .is_some_and(|t| t.elapsed() >= Duration::from_secs(2))
                    && self
                        .infos
                        .get(*h)
                        .is_none_or(|i| i.launch_id != self.launch_id)
            })
            .map(|h| (h.clone(), self.host_note(h)))
            .collect()
    }

    /// A process as its deputy last reported it, for this launch.
    fn state(&self, host: &str, name: &str) -> Option<RemoteState> {
        self.infos
            .get(host)
            .filter(|i| i.launch_id == self.launch_id)
            .and_then(|i| {
                i.procs
                    .iter()
                    .find(|p| p.name == name)
                    .map(|p| RemoteState {
                        running: p.running,
                        starts: p.starts,
                        last_exit: p.last_exit.clone(),
                        exit_failed: p.exit_failed,
                        gave_up: p.gave_up,
                        log_tail: p.log_tail.clone(),
                    })
            })
    }
}

/// The UTC time now as `YYYYMMDD-HHMMSS`, for run folder names.
fn chrono_stamp() -> String {
    let secs = crate::timing::now_utime() / 1_000_000;
    let rem = secs.rem_euclid(86_400);
    let (h, m, s) = (rem / 3600, (rem % 3600) / 60, rem % 60);
    let (y, mo, d) = crate::auth::keys::civil_from_days(secs.div_euclid(86_400));
    format!("{y:04}{mo:02}{d:02}-{h:02}{m:02}{s:02}")
}

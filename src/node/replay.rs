//! `spine replay`: plays an lcm-logger-format log back onto the bus (timed, filtered,
//! remapped, looped), or — with `--offline` — feeds a log's joint states and setpoints
//! through a control law in-process and diffs the result against the logged commands.
//!
//! The offline model ([`ControllerCore`]) is the controller process of
//! `src/node/controller.rs` step for step: the same setpoint buffer, trajectory time
//! t = state.utime − utime of the first state answered in the driver session, dt from
//! consecutive state stamps clamped to [1e-4, 0.1] s (1e-3 for the first), a law reset on
//! a new session or a restarted setpoint stream. One decision of the controller depends on
//! the order in which two different senders' messages reached it, which the logger (a
//! different socket) may have seen the other way round: whether the brain's first setpoint
//! burst arrived before or after a given state, i.e. *which state is answered first*. The
//! model takes that one decision from the log: when the log holds commands for a session,
//! the first answered state of that session is the one the first logged command answers
//! (setpoints that the logger saw a few events later are pulled forward for it). Every
//! later command is then a pure function of the logged data.
//!
//! Signed stacks log `spine.signed_t` envelopes on `<ROBOT>/JOINT_STATE`,
//! `<ROBOT>/MOTOR_COMMAND` and `<ROBOT>/SETPOINT`. The offline comparison reads their
//! payloads without verifying them. Timed replay publishes the logged bytes unchanged, so
//! a verifying receiver rejects them as stale or replayed (by design, SECURITY.md);
//! `--resign` (with `--keys`) re-signs each message with fresh stamps instead, as the role
//! its channel belongs to, so a log can be replayed into a controller that checks keys.

use std::collections::{BTreeSet, HashMap, HashSet, VecDeque};
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use controllers::DynLaw;

use super::control_core::{ControllerCore, StateOutcome};
use super::{shutdown_flag, stopping, CommonArgs};
use crate::auth::payload_of;
use crate::cli_values::{self, Real};
use crate::eventlog::{LogEvent, LogReader};
use crate::msg::{joint_state_t, motor_command_t, setpoint_t, Channels, Message};

/// Exit code of `spine replay --offline` when the replayed commands differ from the logged
/// ones by more than `--tolerance` (1 is any other error).
pub const EXIT_DIVERGED: i32 = 2;

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine replay run.lcmlog                                   play everything at 1x\n  \
    spine replay run.lcmlog --speed 0 --channels 'ARM3/.*'    as fast as possible\n  \
    spine replay run.lcmlog --channels 'BALANCER/(JOINT_STATE|SETPOINT)' --start-s 1 --end-s 3\n  \
    spine replay run.lcmlog --remap ARM3/JOINT_STATE=TEST/JOINT_STATE --loop\n  \
    spine replay --offline run.lcmlog --law npd_plus --robot arm2\n  \
    spine replay --offline run.lcmlog --law pct --robot arm3 --gains new.toml --tolerance 1e-9\n\n\
    Offline exit codes: 0 = the law reproduces the logged commands within --tolerance,\n\
    2 = it diverges (the first divergence is printed), 1 = error (bad log, law, options).\n\
    --start-s/--end-s are seconds after the first event of the log.\n\n\
    Signed logs (a stack run with --keys logs spine.signed_t on JOINT_STATE,\n\
    MOTOR_COMMAND and SETPOINT): --offline reads the wrapped messages (not verified).\n\
    Timed replay plays the bytes as logged, so a driver or controller run with --keys\n\
    rejects the replayed envelopes as stale or replayed, by design. To replay a log\n\
    (signed or plain) into a controller that checks keys, re-sign it on a test bench:\n  \
    spine replay run.lcmlog --channels 'ARM3/(JOINT_STATE|SETPOINT)' --resign \\\n      \
    --keys driver.key,brain.key")]
pub struct ReplayArgs {
    /// The log file (lcm-logger format).
    #[arg(value_name = "LOG")]
    pub log: PathBuf,
    /// Playback speed multiplier (0.001 to 1000000); 0 = as fast as possible.
    #[arg(
        long,
        default_value_t = 1.0,
        value_name = "F",
        value_parser = Real::closed(1e-3, 1e6, "").or_zero().parser()
    )]
    pub speed: f64,
    /// Play only channels matching this regex (matched against the whole name).
    #[arg(long, default_value = ".*", value_name = "REGEX")]
    pub channels: String,
    /// Play the channels that do NOT match --channels.
    #[arg(long)]
    pub invert: bool,
    /// Publish channel FROM as TO (exact names; repeatable).
    #[arg(long, value_name = "FROM=TO")]
    pub remap: Vec<String>,
    /// Start this many seconds after the log's first event.
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::OFFSET_S.parser())]
    pub start_s: Option<f64>,
    /// Stop this many seconds after the log's first event.
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::OFFSET_S.parser())]
    pub end_s: Option<f64>,
    /// Play the selection again and again (until SIGINT/SIGTERM or --duration-s).
    #[arg(long = "loop")]
    pub looped: bool,
    /// Do not publish: step a law in-process on the logged states and setpoints and diff
    /// its commands against the logged ones.
    #[arg(long)]
    pub offline: bool,
    /// Offline: the law (a table of the gains file).
    #[arg(long, value_name = "LAW")]
    pub law: Option<String>,
    /// Offline: the robot (arm3, arm2, balancer).
    #[arg(long, value_name = "ROBOT")]
    pub robot: Option<String>,
    /// Offline: the safety file whose windows bound the states the controller answered,
    /// as `spine controller --safety` (default config/robots/<robot>/safety.toml).
    #[arg(long, value_name = "FILE")]
    pub safety: Option<PathBuf>,
    /// Offline: gains file (default config/robots/<robot>/gains.toml).
    #[arg(long, value_name = "FILE")]
    pub gains: Option<PathBuf>,
    /// Offline: largest absolute command difference still counted as reproduced (≥ 0).
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "X",
        value_parser = Real::closed(0.0, f64::INFINITY, "").parser()
    )]
    pub tolerance: f64,
    /// Offline: model a controller started with --hold-without-setpoint.
    #[arg(long)]
    pub hold_without_setpoint: bool,
    /// Timed replay: re-sign every message on a protected channel (JOINT_STATE as role
    /// driver, SETPOINT as brain, MOTOR_COMMAND as controller, ESTOP as operator) with
    /// fresh stamps, using the --keys given. Test benches only: whoever holds these keys
    /// can command the robot.
    #[arg(long)]
    pub resign: bool,
    #[command(flatten)]
    pub auth: super::secure::AuthArgs,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// Re-signs logged messages for `--resign`: one signer per (role, source id), each
/// message signed under the source id it carries (as receivers check).
struct Resigner {
    ring: crate::auth::KeyRing,
    signers: HashMap<(&'static str, i64), crate::auth::Signer>,
}

impl Resigner {
    /// The role whose key signs messages on `channel` (None: played as logged).
    fn role_of(channel: &str) -> Option<&'static str> {
        let suffix = channel.split_once('/').map_or(channel, |(_, s)| s);
        match suffix {
            "JOINT_STATE" => Some("driver"),
            "SETPOINT" => Some("brain"),
            "MOTOR_COMMAND" => Some("controller"),
            "ESTOP" => Some("operator"),
            _ => None,
        }
    }

    /// The source id inside a spine message (`utime, seq, source_id` lead every protected
    /// type), or None for another type.
    fn source_of(payload: &[u8]) -> Option<i64> {
        use crate::msg::estop_t;
        let fp = u64::from_be_bytes(payload.get(..8)?.try_into().ok()?);
        let known = [
            joint_state_t::FINGERPRINT,
            setpoint_t::FINGERPRINT,
            motor_command_t::FINGERPRINT,
            estop_t::FINGERPRINT,
        ];
        if !known.contains(&fp) {
            return None;
        }
        Some(i64::from_be_bytes(payload.get(24..32)?.try_into().ok()?))
    }

    /// The bytes to publish on `channel` for a logged message.
    fn resign(&mut self, channel: &str, data: &[u8]) -> anyhow::Result<Option<Vec<u8>>> {
        let Some(role) = Resigner::role_of(channel) else {
            return Ok(None);
        };
        let payload = payload_of(data);
        let Some(source) = Resigner::source_of(&payload) else {
            return Ok(None);
        };
        let signer = match self.signers.entry((role, source)) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(v) => v.insert(
                crate::auth::Signer::new(self.ring.clone(), role, source)
                    .map_err(|e| anyhow::anyhow!("--resign: {channel} needs a {role} key: {e}"))?,
            ),
        };
        let env = signer
            .sign(channel, crate::timing::now_utime(), &payload)
            .map_err(|e| anyhow::anyhow!("--resign: signing for {channel}: {e}"))?;
        Ok(Some(env.encode().map_err(|e| anyhow::anyhow!("{e}"))?))
    }
}

/// Which events of a log are played, and under which names.
#[derive(Clone, Debug)]
pub struct Selection {
    /// The `--channels` regex as given.
    pattern: String,
    filter: regex::Regex,
    invert: bool,
    remap: HashMap<String, String>,
    /// Window relative to the first event, µs.
    start_us: i64,
    end_us: i64,
}

impl Selection {
    /// Builds a selection from the command-line forms; errors name the bad option.
    pub fn new(
        channels: &str,
        invert: bool,
        remap: &[String],
        start_s: Option<f64>,
        end_s: Option<f64>,
    ) -> anyhow::Result<Selection> {
        let filter = regex::Regex::new(&format!("^(?:{channels})$"))
            .with_context(|| format!("--channels {channels:?} is not a valid regex"))?;
        let mut map = HashMap::new();
        for r in remap {
            let (from, to) = r
                .split_once('=')
                .filter(|(f, t)| !f.is_empty() && !t.is_empty())
                .ok_or_else(|| anyhow::anyhow!("--remap {r:?}: expected FROM=TO"))?;
            map.insert(from.to_owned(), to.to_owned());
        }
        let secs = |name: &str, v: Option<f64>, dflt: i64| -> anyhow::Result<i64> {
            match v {
                None => Ok(dflt),
                Some(s) if s.is_finite() && s >= 0.0 => Ok((s * 1e6).round() as i64),
                Some(s) => {
                    anyhow::bail!("{name} must be a non-negative number of seconds, got {s}")
                }
            }
        };
        let start_us = secs("--start-s", start_s, 0)?;
        let end_us = secs("--end-s", end_s, i64::MAX)?;
        if end_us < start_us {
            anyhow::bail!("--end-s is before --start-s");
        }
        Ok(Selection {
            pattern: channels.to_owned(),
            filter,
            invert,
            remap: map,
            start_us,
            end_us,
        })
    }

    /// The error for a selection that kept none of the channels of `log` (`seen`): it
    /// names the log and the option, and lists the log's channels.
    pub fn none_selected(&self, log: &Path, seen: &BTreeSet<String>) -> anyhow::Error {
        let list: Vec<&str> = seen.iter().map(String::as_str).collect();
        let why = if self.invert {
            "each of its channels matches"
        } else {
            "none of its channels matches"
        };
        anyhow::anyhow!(
            "{}: {why} --channels {:?}{}; its channels are: {}",
            log.display(),
            self.pattern,
            if self.invert {
                " (--invert keeps none)"
            } else {
                ""
            },
            list.join(", ")
        )
    }

    /// Whether the channel is selected (before remapping).
    pub fn channel_selected(&self, channel: &str) -> bool {
        self.filter.is_match(channel) != self.invert
    }

    /// Whether an event `rel_us` after the log's first event is inside the window.
    pub fn in_window(&self, rel_us: i64) -> bool {
        rel_us >= self.start_us && rel_us <= self.end_us
    }

    /// Past the window's end?
    pub fn past_end(&self, rel_us: i64) -> bool {
        rel_us > self.end_us
    }

    /// The name an event is published under.
    pub fn name<'a>(&'a self, channel: &'a str) -> &'a str {
        self.remap.get(channel).map_or(channel, String::as_str)
    }
}

fn open_log(path: &Path) -> anyhow::Result<LogReader<BufReader<std::fs::File>>> {
    LogReader::open(path).with_context(|| format!("opening log {}", path.display()))
}

fn report_damage<R: Read>(path: &Path, r: &LogReader<R>) {
    for d in r.damage() {
        eprintln!("spine replay: {}: {d}", path.display());
    }
}

/// Timed replay onto the bus.
fn run_live(args: &ReplayArgs) -> anyhow::Result<()> {
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        anyhow::bail!("--speed must be a non-negative number, got {}", args.speed);
    }
    let sel = Selection::new(
        &args.channels,
        args.invert,
        &args.remap,
        args.start_s,
        args.end_s,
    )?;
    let mut resigner = match (args.resign, args.auth.enabled()) {
        (false, _) => None,
        (true, false) => anyhow::bail!("--resign needs --keys with the keys to sign with"),
        (true, true) => Some(Resigner {
            ring: crate::auth::KeyRing::load(&args.auth.keys)
                .map_err(|e| anyhow::anyhow!("{e}"))?,
            signers: HashMap::new(),
        }),
    };
    // a log that cannot be read is said before the bus is opened
    drop(open_log(&args.log)?);
    let stop = shutdown_flag()?;
    let lcm = args.common.open_lcm()?;
    let publisher = lcm.publisher();
    let started = Instant::now();
    let deadline = args.common.duration_s.map(Duration::from_secs_f64);
    let done = |stop: &std::sync::atomic::AtomicBool| {
        stopping(stop) || deadline.is_some_and(|d| started.elapsed() >= d)
    };
    let mut total_published: u64 = 0;
    let mut publish_errors: u64 = 0;
    let mut pass = 0u64;
    loop {
        pass += 1;
        let mut r = open_log(&args.log)?;
        let mut first_utime: Option<i64> = None;
        // wall-clock anchor: (instant, log time) of the first published event of this pass
        let mut anchor: Option<(Instant, i64)> = None;
        let mut published: u64 = 0;
        let mut last_progress = Instant::now();
        let mut last_rel_us = 0i64;
        // the channels of the log, and whether any is selected (for the error if none is)
        let mut seen = BTreeSet::new();
        let (mut any_selected, mut cut) = (false, false);
        while let Some(ev) = r.next_event().context("reading the log")? {
            if done(&stop) {
                break;
            }
            if pass == 1 && !seen.contains(&ev.channel) {
                seen.insert(ev.channel.clone());
            }
            let selected = sel.channel_selected(&ev.channel);
            any_selected |= selected;
            let first = *first_utime.get_or_insert(ev.utime);
            let rel_us = ev.utime - first;
            if sel.past_end(rel_us) {
                cut = true;
                break;
            }
            if !sel.in_window(rel_us) || !selected {
                continue;
            }
            if args.speed > 0.0 {
                let (t_wall, t_log) = *anchor.get_or_insert((Instant::now(), ev.utime));
                let due_s = (ev.utime - t_log).max(0) as f64 * 1e-6 / args.speed;
                let due = t_wall + Duration::from_secs_f64(due_s);
                loop {
                    let now = Instant::now();
                    if now >= due || done(&stop) {
                        break;
                    }
                    std::thread::sleep((due - now).min(Duration::from_millis(50)));
                }
            }
            let out = sel.name(&ev.channel);
            let resigned = match resigner.as_mut() {
                Some(r) => r.resign(out, &ev.data)?,
                None => None,
            };
            if publisher
                .publish_raw(out, resigned.as_deref().unwrap_or(&ev.data))
                .is_err()
            {
                publish_errors += 1;
            }
            published += 1;
            last_rel_us = rel_us;
            if last_progress.elapsed() >= Duration::from_secs(1) {
                last_progress = Instant::now();
                eprintln!(
                    "spine replay: pass {pass}: t = {:.3} s of the log, {published} events published",
                    rel_us as f64 * 1e-6
                );
            }
        }
        report_damage(&args.log, &r);
        if pass == 1 && !any_selected && !cut && !seen.is_empty() && !done(&stop) {
            return Err(sel.none_selected(&args.log, &seen));
        }
        total_published += published;
        eprintln!(
            "spine replay: pass {pass} done: {published} events published up to t = {:.3} s, {publish_errors} publish errors",
            last_rel_us as f64 * 1e-6
        );
        if !args.looped || done(&stop) {
            break;
        }
        if published == 0 {
            anyhow::bail!("--loop: nothing in the log matches the selection");
        }
    }
    eprintln!("spine replay: {total_published} events published in {pass} pass(es)");
    Ok(())
}

/// A logged command, reduced to what is compared.
#[derive(Clone, Debug)]
struct LoggedCmd {
    mode: i8,
    value: Vec<f64>,
    k4: Vec<f64>,
    qdd_ref: Vec<f64>,
}

/// The first command where replay and log differ beyond the tolerance.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// `seq` of the joint state the command answers.
    pub state_seq: i64,
    /// Trajectory time of that state, s (NaN if not answered by the model).
    pub t_s: f64,
    /// Joint index (into value/k4/qdd_ref), or None when the difference is not per joint.
    pub joint: Option<usize>,
    /// Which part differs: "value", "k4", "qdd_ref", "mode", "missing in replay".
    pub what: String,
    pub logged: f64,
    pub replayed: f64,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let j = self.joint.map_or(String::new(), |j| format!("[{j}]"));
        write!(
            f,
            "state seq {} (t = {:.6} s): {}{j}: logged {:e}, replayed {:e} (|diff| {:e})",
            self.state_seq,
            self.t_s,
            self.what,
            self.logged,
            self.replayed,
            (self.logged - self.replayed).abs()
        )
    }
}

/// Result of an offline replay.
#[derive(Clone, Debug, Default)]
pub struct OfflineReport {
    /// Joint names from the first state.
    pub joint_names: Vec<String>,
    /// Largest |replayed − logged| per joint over value, k4 and qdd_ref.
    pub max_abs_diff: Vec<f64>,
    /// Commands produced by the model and found in the log (compared).
    pub compared: u64,
    /// The model answered, but the log has no command for that state (a logger drop,
    /// or a state the controller never received).
    pub missing_in_log: u64,
    /// The log has a command for a state the model did not answer.
    pub missing_in_replay: u64,
    /// Commands whose mode differs.
    pub mode_mismatches: u64,
    pub states: u64,
    pub setpoints: u64,
    pub logged_commands: u64,
    /// Setpoints applied earlier than the log order (for the first answered state).
    pub setpoints_pulled_forward: u64,
    pub law_errors: u64,
    pub undecodable: u64,
    pub first_divergence: Option<Divergence>,
    /// Damage found in the log.
    pub damage: Vec<String>,
}

impl OfflineReport {
    /// Did the replay diverge from the log (beyond the tolerance it was run with)?
    pub fn diverged(&self) -> bool {
        self.first_divergence.is_some()
    }
}

/// How far ahead (in events) the model may look for setpoints to pull forward.
const PULL_LOOKAHEAD_EVENTS: usize = 512;

/// Reads a log with a look-ahead queue.
struct Ahead<R: Read> {
    r: LogReader<R>,
    q: VecDeque<LogEvent>,
}

impl<R: Read> Ahead<R> {
    fn next(&mut self) -> anyhow::Result<Option<LogEvent>> {
        if let Some(e) = self.q.pop_front() {
            return Ok(Some(e));
        }
        self.r.next_event().context("reading the log")
    }
    /// Removes and returns the queued-or-future events on `channel` among the next
    /// `n` events.
    fn take_ahead(&mut self, channel: &str, n: usize) -> anyhow::Result<Vec<LogEvent>> {
        while self.q.len() < n {
            match self.r.next_event().context("reading the log")? {
                Some(e) => self.q.push_back(e),
                None => break,
            }
        }
        let mut out = Vec::new();
        let mut rest = VecDeque::with_capacity(self.q.len());
        for e in self.q.drain(..) {
            if e.channel == channel {
                out.push(e);
            } else {
                rest.push_back(e);
            }
        }
        self.q = rest;
        Ok(out)
    }
}

fn diverge(rep: &mut OfflineReport, d: Divergence) {
    if rep.first_divergence.is_none() {
        rep.first_divergence = Some(d);
    }
}

fn absdiff(a: f64, b: f64) -> f64 {
    if a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()) {
        0.0
    } else {
        let d = (a - b).abs();
        if d.is_nan() {
            f64::INFINITY
        } else {
            d
        }
    }
}

/// Runs a law offline over a log and diffs its commands against the logged ones.
pub fn offline_replay(
    path: &Path,
    channels: &Channels,
    law: Box<dyn DynLaw>,
    tolerance: f64,
    hold_without_setpoint: bool,
) -> anyhow::Result<OfflineReport> {
    let model = ControllerCore::new(law, hold_without_setpoint);
    offline_replay_core(path, channels, model, tolerance)
}

/// [`offline_replay`] with a core set up as the live controller's was (e.g. with the
/// same [`super::control_core::StateWindows`]).
pub fn offline_replay_core(
    path: &Path,
    channels: &Channels,
    mut model: ControllerCore,
    tolerance: f64,
) -> anyhow::Result<OfflineReport> {
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        anyhow::bail!("--tolerance must be a non-negative number, got {tolerance}");
    }
    let (js_ch, sp_ch, mc_ch) = (
        channels.joint_state(),
        channels.setpoint(),
        channels.motor_command(),
    );
    let mut rep = OfflineReport::default();
    // Pass 1: the logged commands, by (session, state seq).
    let mut logged: HashMap<(i64, i64), LoggedCmd> = HashMap::new();
    let mut first_answered: HashMap<i64, i64> = HashMap::new();
    {
        let mut r = open_log(path)?;
        while let Some(ev) = r.next_event().context("reading the log")? {
            if ev.channel != mc_ch {
                continue;
            }
            match motor_command_t::decode(&payload_of(&ev.data)) {
                Ok(c) => {
                    rep.logged_commands += 1;
                    first_answered.entry(c.session_id).or_insert(c.state_seq);
                    logged.insert(
                        (c.session_id, c.state_seq),
                        LoggedCmd {
                            mode: c.mode,
                            value: c.value,
                            k4: c.k4,
                            qdd_ref: c.qdd_ref,
                        },
                    );
                }
                Err(_) => rep.undecodable += 1,
            }
        }
        rep.damage = r.damage().iter().map(ToString::to_string).collect();
    }
    let mut seen_states: HashSet<(i64, i64)> = HashSet::new();
    let n = model.law.joint_count();
    rep.max_abs_diff = vec![0.0; n];
    // Sessions whose first answered state has been decided.
    let mut started_sessions: HashSet<i64> = HashSet::new();
    // Pass 2: the model, in log order.
    let mut ahead = Ahead {
        r: open_log(path)?,
        q: VecDeque::new(),
    };
    while let Some(ev) = ahead.next()? {
        if ev.channel == sp_ch {
            match setpoint_t::decode(&payload_of(&ev.data)) {
                Ok(sp) => {
                    rep.setpoints += 1;
                    model.on_setpoint(sp);
                }
                Err(_) => rep.undecodable += 1,
            }
            continue;
        }
        if ev.channel != js_ch {
            continue;
        }
        let s = match joint_state_t::decode(&payload_of(&ev.data)) {
            Ok(s) => s,
            Err(_) => {
                rep.undecodable += 1;
                continue;
            }
        };
        rep.states += 1;
        if rep.joint_names.is_empty() {
            rep.joint_names.clone_from(&s.names);
        }
        let key = (s.session_id, s.seq);
        seen_states.insert(key);
        let first_answer = if started_sessions.contains(&s.session_id) {
            None
        } else {
            first_answered.get(&s.session_id).map(|&seq| seq == s.seq)
        };
        let mut pulled = 0u64;
        let mut undecodable = 0u64;
        let mut pull_err: Option<anyhow::Error> = None;
        let outcome = {
            let ahead = &mut ahead;
            let sp_ch = &sp_ch;
            let mut pull =
                |m: &mut ControllerCore| match ahead.take_ahead(sp_ch, PULL_LOOKAHEAD_EVENTS) {
                    Ok(evs) => {
                        for e in evs {
                            match setpoint_t::decode(&payload_of(&e.data)) {
                                Ok(sp) => {
                                    pulled += 1;
                                    m.on_setpoint(sp);
                                }
                                Err(_) => undecodable += 1,
                            }
                        }
                    }
                    Err(e) => pull_err = Some(e),
                };
            // Only for a session's first answered state: answer exactly the state the
            // log says the process answered, pulling setpoints forward if needed.
            let mut gate = |m: &mut ControllerCore| match first_answer {
                Some(false) => false,
                Some(true) if m.buf.is_empty() => {
                    pull(m);
                    !m.buf.is_empty()
                }
                _ => true,
            };
            model.on_state(&s, &mut gate)
        };
        if let Some(e) = pull_err {
            return Err(e);
        }
        rep.setpoints_pulled_forward += pulled;
        rep.setpoints += pulled;
        rep.undecodable += undecodable;
        let logged_cmd = logged.get(&key);
        match outcome {
            StateOutcome::Answered { t_s } => {
                started_sessions.insert(s.session_id);
                let Some(lc) = logged_cmd else {
                    rep.missing_in_log += 1;
                    continue;
                };
                rep.compared += 1;
                let c = &model.cmd;
                if c.mode != lc.mode {
                    rep.mode_mismatches += 1;
                    diverge(
                        &mut rep,
                        Divergence {
                            state_seq: s.seq,
                            t_s,
                            joint: None,
                            what: "mode".into(),
                            logged: f64::from(lc.mode),
                            replayed: f64::from(c.mode),
                        },
                    );
                }
                for (what, a, b) in [
                    ("value", &lc.value, &c.value),
                    ("k4", &lc.k4, &c.k4),
                    ("qdd_ref", &lc.qdd_ref, &c.qdd_ref),
                ] {
                    if a.len() != b.len() {
                        diverge(
                            &mut rep,
                            Divergence {
                                state_seq: s.seq,
                                t_s,
                                joint: None,
                                what: format!("{what} length"),
                                logged: a.len() as f64,
                                replayed: b.len() as f64,
                            },
                        );
                        continue;
                    }
                    for (j, (x, y)) in a.iter().zip(b.iter()).enumerate() {
                        let d = absdiff(*x, *y);
                        if let Some(m) = rep.max_abs_diff.get_mut(j) {
                            *m = m.max(d);
                        }
                        if d > tolerance {
                            diverge(
                                &mut rep,
                                Divergence {
                                    state_seq: s.seq,
                                    t_s,
                                    joint: Some(j),
                                    what: what.into(),
                                    logged: *x,
                                    replayed: *y,
                                },
                            );
                        }
                    }
                }
            }
            StateOutcome::Waiting | StateOutcome::Ignored => {
                if let Some(lc) = logged_cmd {
                    rep.missing_in_replay += 1;
                    diverge(
                        &mut rep,
                        Divergence {
                            state_seq: s.seq,
                            t_s: f64::NAN,
                            joint: None,
                            what: "missing in replay".into(),
                            logged: lc.value.first().copied().unwrap_or(f64::NAN),
                            replayed: f64::NAN,
                        },
                    );
                }
            }
        }
    }
    rep.law_errors = model.counters.law_errors as u64;
    let tail_damage: Vec<String> = ahead.r.damage().iter().map(ToString::to_string).collect();
    if tail_damage.len() > rep.damage.len() {
        rep.damage = tail_damage;
    }
    // Logged commands for states that are not in the log at all cannot be replayed.
    let unreplayable = logged.keys().filter(|k| !seen_states.contains(k)).count() as u64;
    rep.missing_in_replay += unreplayable;
    Ok(rep)
}

fn run_offline(args: &ReplayArgs) -> anyhow::Result<i32> {
    let robot = args
        .robot
        .as_deref()
        .ok_or_else(|| anyhow::anyhow!("--offline needs --robot"))?;
    let law_name = args
        .law
        .as_deref()
        .ok_or_else(|| anyhow::anyhow!("--offline needs --law"))?;
    let gains = crate::config::gains_file(robot, args.gains.as_deref())?;
    let law = controllers::build_law(robot, law_name, &gains.text)
        .map_err(|e| anyhow::anyhow!("{}: law {law_name:?}: {e}", gains.origin))?;
    let ch = args.common.channels(robot);
    let mut model = ControllerCore::new(law, args.hold_without_setpoint);
    if let Some(w) = super::control_core::windows_for(robot, args.safety.as_deref())? {
        model = model.with_windows(w)?;
    }
    let rep = offline_replay_core(&args.log, &ch, model, args.tolerance)?;
    for d in &rep.damage {
        crate::outln!("damage: {d}")?;
    }
    crate::outln!(
        "{} states, {} setpoints ({} applied ahead of log order), {} logged commands, {} compared",
        rep.states,
        rep.setpoints,
        rep.setpoints_pulled_forward,
        rep.logged_commands,
        rep.compared
    )?;
    crate::outln!(
        "not in the log: {}, not reproduced: {}, mode mismatches: {}, law errors: {}, undecodable: {}",
        rep.missing_in_log,
        rep.missing_in_replay,
        rep.mode_mismatches,
        rep.law_errors,
        rep.undecodable
    )?;
    for (j, d) in rep.max_abs_diff.iter().enumerate() {
        let name = rep.joint_names.get(j).map_or("?", String::as_str);
        crate::outln!("max |diff| joint {j} ({name}): {d:e}")?;
    }
    if rep.compared == 0 {
        anyhow::bail!(
            "no command of {} could be compared: is this a {robot} log with the {} prefix?",
            args.log.display(),
            ch.prefix
        );
    }
    match &rep.first_divergence {
        Some(d) => {
            crate::outln!("DIVERGED (tolerance {:e}): first at {d}", args.tolerance)?;
            Ok(EXIT_DIVERGED)
        }
        None => {
            crate::outln!("reproduced within tolerance {:e}", args.tolerance)?;
            Ok(0)
        }
    }
}

/// `spine replay`. Returns the process exit code (0, or [`EXIT_DIVERGED`] offline).
pub fn run(args: &ReplayArgs) -> anyhow::Result<i32> {
    if args.offline {
        run_offline(args)
    } else {
        if args.law.is_some() || args.gains.is_some() {
            anyhow::bail!("--law/--gains only apply with --offline");
        }
        run_live(args).map(|()| 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_parses_and_rejects() {
        let s = Selection::new("A/.*", false, &["A/X=B/Y".into()], Some(1.0), Some(2.0))
            .expect("selection");
        assert!(s.channel_selected("A/X"));
        assert!(!s.channel_selected("XA/X"));
        assert_eq!(s.name("A/X"), "B/Y");
        assert_eq!(s.name("A/Z"), "A/Z");
        assert!(s.in_window(1_500_000) && !s.in_window(999_999) && s.past_end(2_000_001));
        let inv = Selection::new("A/.*", true, &[], None, None).expect("selection");
        assert!(!inv.channel_selected("A/X") && inv.channel_selected("B"));
        assert!(Selection::new("(", false, &[], None, None).is_err());
        assert!(Selection::new(".*", false, &["nope".into()], None, None).is_err());
        assert!(Selection::new(".*", false, &["=B".into()], None, None).is_err());
        assert!(Selection::new(".*", false, &[], Some(-1.0), None).is_err());
        assert!(Selection::new(".*", false, &[], Some(f64::NAN), None).is_err());
        assert!(Selection::new(".*", false, &[], Some(2.0), Some(1.0)).is_err());
    }

    fn arm2_law() -> Box<dyn DynLaw> {
        let gains = include_str!("../../config/robots/arm2/gains.toml");
        controllers::build_law("arm2", "npd_plus", gains).expect("arm2 law")
    }

    fn model() -> ControllerCore {
        ControllerCore::new(arm2_law(), false)
    }

    enum Item {
        State(joint_state_t),
        Setpoint(setpoint_t),
    }

    fn state(k: i64) -> joint_state_t {
        let x = k as f64 * 1e-3;
        joint_state_t {
            utime: 1_000_000 + k * 1000,
            seq: k,
            session_id: 99,
            num_joints: 2,
            names: vec!["q1".into(), "q2".into()],
            position: vec![1.0 - x, 0.5 + x * x],
            velocity: vec![-1.0, 2.0 * x],
            acceleration: vec![0.0; 2],
            effort: vec![0.0; 2],
            status: vec![0; 2],
            ..Default::default()
        }
    }

    fn setpoint(k: i64) -> setpoint_t {
        let t = k as f64 * 1e-3;
        setpoint_t {
            seq: k,
            t_s: t,
            num_joints: 2,
            names: vec!["q1".into(), "q2".into()],
            q: vec![t.sin(), t.cos()],
            qd: vec![t.cos(), -t.sin()],
            qdd: vec![-t.sin(), -t.cos()],
            ..Default::default()
        }
    }

    /// The controller process's view: (state seq, command) in its receive order.
    fn controller_answers(order: &[Item]) -> Vec<(i64, motor_command_t)> {
        let mut m = model();
        let mut out = Vec::new();
        for it in order {
            match it {
                Item::Setpoint(sp) => {
                    m.on_setpoint(sp.clone());
                }
                Item::State(s) => {
                    if let StateOutcome::Answered { .. } = m.on_state(s, &mut |_| true) {
                        out.push((s.seq, m.cmd.clone()));
                    }
                }
            }
        }
        out
    }

    /// Writes what a logger saw: `order`, each answered state followed by its command.
    fn write_log(order: &[Item], answers: &[(i64, motor_command_t)]) -> tempfile::NamedTempFile {
        let f = tempfile::NamedTempFile::new().expect("temp file");
        let mut w = crate::eventlog::LogWriter::create(f.path()).expect("create");
        let ch = Channels::for_robot("arm2");
        for (i, it) in order.iter().enumerate() {
            let t = i as i64;
            match it {
                Item::Setpoint(sp) => w
                    .write_event(t, &ch.setpoint(), &sp.encode().expect("sp"))
                    .expect("write"),
                Item::State(s) => {
                    w.write_event(t, &ch.joint_state(), &s.encode().expect("state"))
                        .expect("write");
                    if let Some((_, c)) = answers.iter().find(|(q, _)| *q == s.seq) {
                        w.write_event(t, &ch.motor_command(), &c.encode().expect("cmd"))
                            .expect("write");
                    }
                }
            }
        }
        w.into_inner().expect("flush");
        f
    }

    /// States 0..200; the brain's burst of setpoints for t = 0..50 ms after state `burst_after`,
    /// then one setpoint per state.
    fn stream(burst_after: i64) -> Vec<Item> {
        let mut v = Vec::new();
        let mut next_sp = 0;
        for k in 0..200 {
            v.push(Item::State(state(k)));
            if k == burst_after {
                for j in 0..=50 {
                    v.push(Item::Setpoint(setpoint(j)));
                }
                next_sp = 51;
            } else if k > burst_after {
                v.push(Item::Setpoint(setpoint(next_sp)));
                next_sp += 1;
            }
        }
        v
    }

    fn offline(f: &tempfile::NamedTempFile) -> OfflineReport {
        offline_replay(
            f.path(),
            &Channels::for_robot("arm2"),
            arm2_law(),
            0.0,
            false,
        )
        .expect("offline replay")
    }

    #[test]
    fn offline_replay_reproduces_the_process_order() {
        let order = stream(4);
        let answers = controller_answers(&order);
        assert_eq!(
            answers.first().map(|a| a.0),
            Some(5),
            "first answer after the burst"
        );
        let rep = offline(&write_log(&order, &answers));
        assert_eq!(rep.compared, answers.len() as u64);
        assert_eq!(rep.max_abs_diff, vec![0.0, 0.0]);
        assert!(rep.first_divergence.is_none(), "{:?}", rep.first_divergence);
        assert_eq!(rep.setpoints_pulled_forward, 0);
    }

    #[test]
    fn offline_replay_takes_the_first_answered_state_from_the_log() {
        // The controller got the burst before state 5; the logger only after it.
        let process = stream(4);
        let answers = controller_answers(&process);
        let rep = offline(&write_log(&stream(5), &answers));
        assert!(rep.setpoints_pulled_forward > 0);
        assert_eq!(rep.compared, answers.len() as u64);
        assert!(rep.first_divergence.is_none(), "{:?}", rep.first_divergence);
        // The controller got the burst after state 5; the logger before it.
        let answers = controller_answers(&stream(5));
        assert_eq!(answers.first().map(|a| a.0), Some(6));
        let rep = offline(&write_log(&stream(4), &answers));
        assert_eq!(rep.compared, answers.len() as u64);
        assert_eq!(rep.missing_in_log, 0, "state 5 was not answered");
        assert!(rep.first_divergence.is_none(), "{:?}", rep.first_divergence);
        // A command changed in the log is found: seq, joint and values.
        let mut answers = controller_answers(&process);
        answers[100].1.value[1] += 1e-12;
        let rep = offline(&write_log(&process, &answers));
        let d = rep.first_divergence.expect("divergence");
        assert_eq!(
            (d.state_seq, d.joint, d.what.as_str()),
            (answers[100].0, Some(1), "value")
        );
        assert!((rep.max_abs_diff[1] - 1e-12).abs() < 1e-13 && rep.max_abs_diff[0] == 0.0);
    }

    #[test]
    fn absdiff_is_exact_and_nan_aware() {
        assert_eq!(absdiff(1.0, 1.0), 0.0);
        assert_eq!(absdiff(f64::NAN, f64::NAN), 0.0);
        assert_eq!(absdiff(1.0, f64::NAN), f64::INFINITY);
        assert_eq!(absdiff(0.0, -0.0), 0.0);
        assert!(absdiff(1.0, 1.0 + f64::EPSILON) > 0.0);
    }
}

//! `spine replay --offline`: steps a law in-process on a log's joint states and setpoints
//! and diffs its commands against the logged ones.
//!
//! Every `motor_command_t` names the inputs its law was given ([`LawInputs`]): the state
//! it answers (session id and seq), the setpoint sample it used (source id, seq, t_s) and
//! how far it extrapolated it, or the state it held, and the time step. Replay finds
//! exactly those messages in the log and feeds them to the law through
//! [`ControllerCore::replay_step`], the live controller's own code. Nothing is inferred
//! from the order of events, so a log reproduces the same whichever logger wrote it
//! (`spine logger`, Debian's or PyPI's `lcm-logger`, a re-recording after
//! `lcm-logplayer`): a logger is a different socket from the controller's and may see two
//! senders' messages in another order, or join after the first state.
//!
//! A command whose input the logger lost is not a divergence: it is counted as "input
//! not in log" (state or setpoint), and the commands lost by the logger are counted from
//! the gaps in each controller's command `seq`. Every other command is compared field by
//! field; a difference beyond the tolerance is a divergence.
//!
//! Each controller (command `source_id`) gets its own core. The laws of `controllers`
//! are stateless (their `reset` does nothing), so a lost command changes nothing after
//! it; a core still resets its law on a new driver session as the live one does.

use std::collections::{HashMap, HashSet, VecDeque};
use std::path::Path;

use anyhow::Context;
use spine_controllers::{DynLaw, Setpoint};

use super::control_core::{ControllerCore, StateOutcome};
use super::controller::Sample;
use crate::auth::payload_of;
use crate::msg::{
    joint_state_t, motor_command_t, setpoint_t, Channels, LawInputs, Message,
    PRE_INPUTS_COMMAND_FINGERPRINT,
};
use crate::progress::Steps;
use crate::selection::open_log;

/// Exit code of `spine replay --offline` when the replayed commands differ from the logged
/// ones by more than `--tolerance` (1 is any other error).
pub const EXIT_DIVERGED: i32 = 2;

/// A state whose command's setpoint has not appeared in the log is given up (its
/// command counted as "setpoint not in log") once the log is this far past it, µs. A
/// controller uses a sample it received before the state; a logger sees it within
/// milliseconds of the controller, so 5 s is generous and bounds memory on long logs.
const PARK_LIMIT_US: i64 = 5_000_000;

/// The first command where replay and log differ beyond the tolerance.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// `seq` of the joint state the command answers.
    pub state_seq: i64,
    /// Trajectory time of that state, s (NaN when the command held a position).
    pub t_s: f64,
    /// Joint index (into value/k4/qdd_ref), or None when the difference is not per joint.
    pub joint: Option<usize>,
    /// Which part differs: "value", "k4", "qdd_ref", "mode", "value length", …, or
    /// `"not reproduced: <why>"` when the law gave no command although its inputs are in
    /// the log.
    pub what: String,
    /// The logged command's value.
    pub logged: f64,
    /// The replayed law's value.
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
    /// Logged commands whose inputs are all in the log, replayed and compared.
    pub compared: u64,
    /// Commands whose joint state is not in the log (input not in log).
    pub state_not_in_log: u64,
    /// Commands whose setpoint sample, or held state, is not in the log (input not in log).
    pub setpoint_not_in_log: u64,
    /// Commands the logger lost: gaps in a controller's command seq.
    pub commands_not_in_log: u64,
    /// Commands whose inputs are in the log but for which the law gave no command (each
    /// is a divergence).
    pub not_reproduced: u64,
    /// Commands whose mode differs.
    pub mode_mismatches: u64,
    /// Joint states in the log.
    pub states: u64,
    /// Setpoint samples in the log.
    pub setpoints: u64,
    /// Motor commands in the log.
    pub logged_commands: u64,
    /// Controllers (command source ids) in the log.
    pub sources: u64,
    /// Steps the replayed law refused (e.g. a non-finite command).
    pub law_errors: u64,
    /// Messages on the three channels that do not decode as their type.
    pub undecodable: u64,
    /// Of those, commands of the `motor_command_t` that did not name its inputs yet.
    pub pre_inputs_commands: u64,
    /// The first command replay and log disagree on beyond the tolerance, if any.
    pub first_divergence: Option<Divergence>,
    /// Damage found in the log.
    pub damage: Vec<String>,
}

impl OfflineReport {
    /// Did the replay diverge from the log (beyond the tolerance it was run with)?
    pub fn diverged(&self) -> bool {
        self.first_divergence.is_some()
    }

    /// Commands not compared because an input was not in the log.
    pub fn input_not_in_log(&self) -> u64 {
        self.state_not_in_log + self.setpoint_not_in_log
    }
}

/// A logged command, with what its replay needs.
struct Logged {
    source_id: i64,
    inputs: LawInputs,
    mode: i8,
    value: Vec<f64>,
    k4: Vec<f64>,
    qdd_ref: Vec<f64>,
    /// Its state was seen in the log.
    state_seen: bool,
    done: bool,
}

/// (source id, seq, t_s bits): one setpoint sample.
type SampleKey = (i64, i64, u64);
/// (session id, seq): one joint state.
type StateKey = (i64, i64);

fn sample_key(inputs: &LawInputs) -> Option<SampleKey> {
    matches!(
        inputs.reference,
        motor_command_t::REF_SAMPLE | motor_command_t::REF_STALE
    )
    .then_some((
        inputs.setpoint_source_id,
        inputs.setpoint_seq,
        inputs.setpoint_t_s.to_bits(),
    ))
}

/// Pass 1: the logged commands, indexed by the inputs they need.
#[derive(Default)]
struct Index {
    cmds: Vec<Logged>,
    /// Commands answering each state.
    by_state: HashMap<StateKey, Vec<usize>>,
    /// How many not-yet-replayed commands use each sample.
    samples_wanted: HashMap<SampleKey, usize>,
    /// States held by some command (REF_HOLD).
    holds_wanted: HashSet<StateKey>,
    /// Command seqs per source, for the gaps.
    seqs: HashMap<i64, Vec<i64>>,
}

fn index_commands(path: &Path, mc_ch: &str, rep: &mut OfflineReport) -> anyhow::Result<Index> {
    let mut ix = Index::default();
    let mut r = open_log(path)?;
    while let Some(ev) = r.next_event().context("reading the log")? {
        if ev.channel != mc_ch {
            continue;
        }
        let payload = payload_of(&ev.data);
        let c = match motor_command_t::decode(&payload) {
            Ok(c) => c,
            Err(_) => {
                rep.undecodable += 1;
                if payload.get(..8) == Some(&PRE_INPUTS_COMMAND_FINGERPRINT.to_be_bytes()[..]) {
                    rep.pre_inputs_commands += 1;
                }
                continue;
            }
        };
        rep.logged_commands += 1;
        let inputs = LawInputs::of(&c);
        let i = ix.cmds.len();
        ix.by_state
            .entry((c.session_id, c.state_seq))
            .or_default()
            .push(i);
        if let Some(k) = sample_key(&inputs) {
            *ix.samples_wanted.entry(k).or_default() += 1;
        } else if inputs.reference == motor_command_t::REF_HOLD {
            ix.holds_wanted.insert((c.session_id, inputs.setpoint_seq));
        }
        ix.seqs.entry(c.source_id).or_default().push(c.seq);
        ix.cmds.push(Logged {
            source_id: c.source_id,
            inputs,
            mode: c.mode,
            value: c.value,
            k4: c.k4,
            qdd_ref: c.qdd_ref,
            state_seen: false,
            done: false,
        });
    }
    rep.damage = r.damage().iter().map(ToString::to_string).collect();
    rep.sources = ix.seqs.len() as u64;
    for seqs in ix.seqs.values_mut() {
        seqs.sort_unstable();
        seqs.dedup();
        rep.commands_not_in_log += seqs
            .windows(2)
            .map(|w| u64::try_from(w[1] - w[0] - 1).unwrap_or(0))
            .sum::<u64>();
    }
    Ok(ix)
}

/// Pass 2's working set: the samples and held positions still wanted, and the states
/// waiting for a sample that the log has not shown yet.
struct Replayer<'a> {
    ix: Index,
    make_core: &'a mut dyn FnMut() -> anyhow::Result<ControllerCore>,
    cores: HashMap<i64, ControllerCore>,
    samples: HashMap<SampleKey, Sample>,
    held: HashMap<StateKey, Vec<f64>>,
    /// States waiting for their command's sample, by log time.
    parked: VecDeque<(i64, joint_state_t)>,
    tolerance: f64,
    rep: OfflineReport,
}

impl Replayer<'_> {
    fn on_setpoint(&mut self, sp: setpoint_t, log_utime: i64) -> anyhow::Result<()> {
        self.rep.setpoints += 1;
        let key = (sp.source_id, sp.seq, sp.t_s.to_bits());
        if self.ix.samples_wanted.contains_key(&key) && !self.samples.contains_key(&key) {
            self.samples.insert(key, Sample::of(sp));
            self.retry_parked(log_utime)?;
        }
        Ok(())
    }

    fn on_state(&mut self, s: joint_state_t, log_utime: i64) -> anyhow::Result<()> {
        self.rep.states += 1;
        if self.rep.joint_names.is_empty() {
            self.rep.joint_names.clone_from(&s.names);
        }
        let key = (s.session_id, s.seq);
        if self.ix.holds_wanted.contains(&key) {
            self.held.insert(key, s.position.clone());
            self.retry_parked(log_utime)?;
        }
        if !self.replay_state(&s)? {
            self.parked.push_back((log_utime, s));
        }
        // give up on states whose sample never came
        while self
            .parked
            .front()
            .is_some_and(|(t, _)| log_utime - t > PARK_LIMIT_US)
        {
            self.parked.pop_front();
        }
        Ok(())
    }

    fn retry_parked(&mut self, _log_utime: i64) -> anyhow::Result<()> {
        let parked = std::mem::take(&mut self.parked);
        for (t, s) in parked {
            if !self.replay_state(&s)? {
                self.parked.push_back((t, s));
            }
        }
        Ok(())
    }

    /// Replays every command answering `s` whose inputs are at hand; false if one is
    /// still waiting for its sample or held state.
    fn replay_state(&mut self, s: &joint_state_t) -> anyhow::Result<bool> {
        let key = (s.session_id, s.seq);
        let Some(idxs) = self.ix.by_state.get(&key).cloned() else {
            return Ok(true);
        };
        let mut waiting = false;
        for i in idxs {
            if self.ix.cmds[i].done {
                continue;
            }
            self.ix.cmds[i].state_seen = true;
            let inputs = self.ix.cmds[i].inputs;
            let setpoint = match inputs.reference {
                motor_command_t::REF_HOLD => self
                    .held
                    .get(&(s.session_id, inputs.setpoint_seq))
                    .map(|q| Setpoint::hold(q)),
                _ => sample_key(&inputs).and_then(|k| {
                    self.samples
                        .get(&k)
                        .map(|smp| smp.extrapolated(inputs.extrapolation_s))
                }),
            };
            let Some(setpoint) = setpoint else {
                if sample_key(&inputs).is_some() || inputs.reference == motor_command_t::REF_HOLD {
                    waiting = true;
                } else {
                    // a reference kind this replay does not know: cannot be reproduced
                    self.ix.cmds[i].done = true;
                    self.not_reproduced(
                        s,
                        &inputs,
                        format!("unknown reference kind {}", inputs.reference),
                    );
                }
                continue;
            };
            self.ix.cmds[i].done = true;
            self.release_sample(&inputs);
            self.compare(i, s, &setpoint)?;
        }
        if !waiting {
            self.ix.by_state.remove(&key);
        }
        Ok(!waiting)
    }

    fn release_sample(&mut self, inputs: &LawInputs) {
        if let Some(k) = sample_key(inputs) {
            if let Some(n) = self.ix.samples_wanted.get_mut(&k) {
                *n -= 1;
                if *n == 0 {
                    self.ix.samples_wanted.remove(&k);
                    self.samples.remove(&k);
                }
            }
        }
    }

    fn not_reproduced(&mut self, s: &joint_state_t, inputs: &LawInputs, why: String) {
        self.rep.not_reproduced += 1;
        diverge(
            &mut self.rep,
            Divergence {
                state_seq: s.seq,
                t_s: inputs.t_s,
                joint: None,
                what: format!("not reproduced: {why}"),
                logged: f64::NAN,
                replayed: f64::NAN,
            },
        );
    }

    fn compare(&mut self, i: usize, s: &joint_state_t, setpoint: &Setpoint) -> anyhow::Result<()> {
        let src = self.ix.cmds[i].source_id;
        let core = match self.cores.entry(src) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => e.insert((self.make_core)()?),
        };
        if self.rep.max_abs_diff.is_empty() {
            self.rep.max_abs_diff = vec![0.0; core.law.joint_count()];
        }
        let inputs = self.ix.cmds[i].inputs;
        let outcome = core.replay_step(s, setpoint, &inputs);
        if !matches!(outcome, StateOutcome::Answered { .. }) {
            let why = core.last_error.clone();
            self.not_reproduced(s, &inputs, why);
            return Ok(());
        }
        self.rep.compared += 1;
        let (c, lc) = (&core.cmd, &self.ix.cmds[i]);
        let t_s = inputs.t_s;
        let mut found = Vec::new();
        if c.mode != lc.mode {
            self.rep.mode_mismatches += 1;
            found.push(Divergence {
                state_seq: s.seq,
                t_s,
                joint: None,
                what: "mode".into(),
                logged: f64::from(lc.mode),
                replayed: f64::from(c.mode),
            });
        }
        for (what, a, b) in [
            ("value", &lc.value, &c.value),
            ("k4", &lc.k4, &c.k4),
            ("qdd_ref", &lc.qdd_ref, &c.qdd_ref),
        ] {
            if a.len() != b.len() {
                found.push(Divergence {
                    state_seq: s.seq,
                    t_s,
                    joint: None,
                    what: format!("{what} length"),
                    logged: a.len() as f64,
                    replayed: b.len() as f64,
                });
                continue;
            }
            for (j, (x, y)) in a.iter().zip(b.iter()).enumerate() {
                let d = absdiff(*x, *y);
                if let Some(m) = self.rep.max_abs_diff.get_mut(j) {
                    *m = m.max(d);
                }
                if d > self.tolerance {
                    found.push(Divergence {
                        state_seq: s.seq,
                        t_s,
                        joint: Some(j),
                        what: what.into(),
                        logged: *x,
                        replayed: *y,
                    });
                }
            }
        }
        for d in found {
            diverge(&mut self.rep, d);
        }
        Ok(())
    }

    /// Counts the commands never replayed, by the input the log lacks.
    fn finish(mut self) -> OfflineReport {
        for c in self.ix.cmds.iter().filter(|c| !c.done) {
            if c.state_seen {
                self.rep.setpoint_not_in_log += 1;
            } else {
                self.rep.state_not_in_log += 1;
            }
        }
        self.rep.law_errors = self
            .cores
            .values()
            .map(|c| c.counters.law_errors as u64)
            .sum();
        self.rep
    }
}

fn diverge(rep: &mut OfflineReport, d: Divergence) {
    if rep.first_divergence.is_none() {
        rep.first_divergence = Some(d);
    }
}

/// |a − b|, exact: 0 for identical bits or two NaNs, ∞ when only one is NaN.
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

/// Replays a log through `make_law`'s law (one instance per controller in the log) and
/// diffs its commands against the logged ones.
pub fn offline_replay(
    path: &Path,
    channels: &Channels,
    mut make_law: impl FnMut() -> Box<dyn DynLaw>,
    tolerance: f64,
) -> anyhow::Result<OfflineReport> {
    let mut make = || Ok(ControllerCore::new(make_law(), false));
    offline_replay_cores(path, channels, &mut make, tolerance, None)
}

/// [`offline_replay`] with cores set up as the live controller's were (e.g. with the
/// same [`super::control_core::StateWindows`]); `steps` says the two passes.
pub fn offline_replay_cores(
    path: &Path,
    channels: &Channels,
    make_core: &mut dyn FnMut() -> anyhow::Result<ControllerCore>,
    tolerance: f64,
    mut steps: Option<&mut Steps>,
) -> anyhow::Result<OfflineReport> {
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        anyhow::bail!("--tolerance must be a non-negative number, got {tolerance}");
    }
    let (js_ch, sp_ch, mc_ch) = (
        channels.joint_state(),
        channels.setpoint(),
        channels.motor_command(),
    );
    if let Some(s) = steps.as_deref_mut() {
        s.step("indexing the logged commands");
    }
    let mut rep = OfflineReport::default();
    let ix = index_commands(path, &mc_ch, &mut rep)?;
    if let Some(s) = steps {
        s.step(&format!(
            "stepping the law on the inputs of {} commands",
            rep.logged_commands
        ));
    }
    let mut rp = Replayer {
        ix,
        make_core,
        cores: HashMap::new(),
        samples: HashMap::new(),
        held: HashMap::new(),
        parked: VecDeque::new(),
        tolerance,
        rep,
    };
    let mut r = open_log(path)?;
    while let Some(ev) = r.next_event().context("reading the log")? {
        if ev.channel == sp_ch {
            match setpoint_t::decode(&payload_of(&ev.data)) {
                Ok(sp) => rp.on_setpoint(sp, ev.utime)?,
                Err(_) => rp.rep.undecodable += 1,
            }
        } else if ev.channel == js_ch {
            match joint_state_t::decode(&payload_of(&ev.data)) {
                Ok(s) => rp.on_state(s, ev.utime)?,
                Err(_) => rp.rep.undecodable += 1,
            }
        }
    }
    let tail_damage: Vec<String> = r.damage().iter().map(ToString::to_string).collect();
    if tail_damage.len() > rp.rep.damage.len() {
        rp.rep.damage = tail_damage;
    }
    Ok(rp.finish())
}

/// `spine replay --offline --urdf`: as [`run`], with the URDF robot's generic law.
pub fn run_urdf(
    log: &Path,
    robot: &crate::urdf_robot::UrdfRobot,
    law_name: &str,
    gains: Option<&Path>,
    channels: &Channels,
    tolerance: f64,
) -> anyhow::Result<i32> {
    // built once here so that a bad gains file is an error before any work
    robot.law(law_name, gains)?;
    let mut make = || -> anyhow::Result<ControllerCore> {
        Ok(ControllerCore::new(robot.law(law_name, gains)?, false))
    };
    report(log, &robot.id, channels, &mut make, tolerance)
}

/// Runs the two passes with `make`'s cores, prints the report, returns the exit code.
fn report(
    log: &Path,
    robot: &str,
    channels: &Channels,
    make: &mut dyn FnMut() -> anyhow::Result<ControllerCore>,
    tolerance: f64,
) -> anyhow::Result<i32> {
    let mut steps = Steps::new("replay", 2);
    let rep = offline_replay_cores(log, channels, make, tolerance, Some(&mut steps))?;
    steps.finish();
    print_report(&rep, tolerance)?;
    if rep.compared == 0 {
        anyhow::bail!("{}", nothing_compared(&rep, log, robot, channels));
    }
    Ok(if rep.diverged() { EXIT_DIVERGED } else { 0 })
}

/// `spine replay --offline`: replays, prints the report, and returns the exit code.
pub fn run(
    log: &Path,
    robot: &str,
    law_name: &str,
    gains: Option<&Path>,
    safety: Option<&Path>,
    channels: &Channels,
    tolerance: f64,
) -> anyhow::Result<i32> {
    let gains = crate::config::gains_file(robot, gains)?;
    // the law is built once here so that a bad gains file is an error before any work
    spine_controllers::build_law(robot, law_name, &gains.text)
        .map_err(|e| anyhow::anyhow!("{}: law {law_name:?}: {e}", gains.origin))?;
    let windows = super::control_core::windows_for(robot, safety)?;
    let mut make = || -> anyhow::Result<ControllerCore> {
        let law = spine_controllers::build_law(robot, law_name, &gains.text)
            .map_err(|e| anyhow::anyhow!("{}: law {law_name:?}: {e}", gains.origin))?;
        let core = ControllerCore::new(law, false);
        match &windows {
            Some(w) => core.with_windows(w.clone()),
            None => Ok(core),
        }
    };
    report(log, robot, channels, &mut make, tolerance)
}

fn print_report(rep: &OfflineReport, tolerance: f64) -> anyhow::Result<()> {
    for d in &rep.damage {
        crate::outln!("damage: {d}")?;
    }
    crate::outln!(
        "{} states, {} setpoints, {} logged commands from {} controller(s), {} compared",
        rep.states,
        rep.setpoints,
        rep.logged_commands,
        rep.sources,
        rep.compared
    )?;
    crate::outln!(
        "input not in log: {} command(s) (joint state {}, setpoint {}); commands not in log: {}",
        rep.input_not_in_log(),
        rep.state_not_in_log,
        rep.setpoint_not_in_log,
        rep.commands_not_in_log
    )?;
    crate::outln!(
        "not reproduced: {}, mode mismatches: {}, law errors: {}, undecodable: {}",
        rep.not_reproduced,
        rep.mode_mismatches,
        rep.law_errors,
        rep.undecodable
    )?;
    for (j, d) in rep.max_abs_diff.iter().enumerate() {
        let name = rep.joint_names.get(j).map_or("?", String::as_str);
        crate::outln!("max |diff| joint {j} ({name}): {d:e}")?;
    }
    if rep.compared > 0 {
        match &rep.first_divergence {
            Some(d) => crate::outln!("DIVERGED (tolerance {tolerance:e}): first at {d}")?,
            None => crate::outln!("reproduced within tolerance {tolerance:e}")?,
        }
    }
    Ok(())
}

/// Why nothing could be compared, as precisely as the report tells.
fn nothing_compared(rep: &OfflineReport, log: &Path, robot: &str, ch: &Channels) -> String {
    let log = log.display();
    if rep.pre_inputs_commands > 0 && rep.logged_commands == 0 {
        format!(
            "{log}: its {} commands on {} are the older motor_command_t that does not name \
             the law's inputs; offline replay needs a log recorded by this spine",
            rep.pre_inputs_commands,
            ch.motor_command()
        )
    } else if rep.logged_commands == 0 {
        format!(
            "no motor_command_t on {} in {log}: is this a {robot} log with the {} prefix \
             (--prefix)?",
            ch.motor_command(),
            ch.prefix
        )
    } else if rep.input_not_in_log() == rep.logged_commands {
        format!(
            "none of the {} commands in {log} has its inputs in the log (joint state missing \
             for {}, setpoint for {}): were {} and {} recorded?",
            rep.logged_commands,
            rep.state_not_in_log,
            rep.setpoint_not_in_log,
            ch.joint_state(),
            ch.setpoint()
        )
    } else {
        format!("no command of {log} could be compared")
    }
}

#[cfg(test)]
mod tests;

//! `spine controller <law>`: the cerebellum. Event-driven: each `joint_state_t` is
//! answered at once with a `motor_command_t` carrying the state's seq and the driver's
//! session id. The law is a pure `spine_controllers::DynLaw`; this module only times it.
//!
//! Trajectory time is the controller's: t = 0 at the first state it answers in a driver
//! session, and advances with the driver's sample stamps (`joint_state_t.utime`), so no
//! clock synchronisation between hosts is needed. The brain streams setpoint samples
//! ahead of time, tagged with their trajectory time `t_s`; the controller keeps them in a
//! [`SetpointBuffer`] and evaluates q*(t) by second-order extrapolation from the nearest
//! earlier sample.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use spine_controllers::Setpoint;
use spine_sim::ActuatorCommand;

use super::control_core::{ControllerCore, StateOutcome};
use super::secure::{self, AuthOptions, Reloader};
use super::{shutdown_flag, stopping, CommonOptions, Health, Heartbeat};
use crate::auth::{Signer, Verifier};
use crate::msg::{joint_state_t, motor_command_t, setpoint_t, Message};
use crate::timing::{now_utime, LoopStats};

/// `spine controller`: which law, for which robot, from which files.
#[derive(Debug, Clone)]
pub struct ControllerOptions {
    /// The law: a table in the gains file, e.g. pct, pct_acc, ct, npd_plus, lqr_derived.
    pub law: String,
    /// Which robot: arm3, arm2 or balancer (ignored with `urdf`).
    pub robot: String,
    /// A URDF robot and a generic law instead (`crate::urdf_robot`).
    pub urdf: Option<crate::urdf_robot::UrdfSpec>,
    /// Gains file (default: `config/robots/<robot>/gains.toml`).
    pub gains: Option<PathBuf>,
    /// Safety file whose position windows and velocity limits bound the states this
    /// controller answers (default: `config/robots/<robot>/safety.toml`, the driver's).
    /// States outside them get no command and are counted as implausible_states.
    pub safety: Option<PathBuf>,
    /// Without setpoints, hold the first state received in each driver session (default:
    /// wait for the brain).
    pub hold_without_setpoint: bool,
    /// With --keys: sign motor commands with a key of this role.
    pub sign_as: String,
    /// Keys and policy.
    pub auth: AuthOptions,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
}

/// One setpoint sample from the brain.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// `source_id` of the brain that sent it.
    pub source_id: i64,
    /// Its `seq`.
    pub seq: i64,
    /// Its trajectory time, s.
    pub t_s: f64,
    /// Desired joint positions, rad (m for the balancer's `x`).
    pub q: Vec<f64>,
    /// Desired joint velocities, rad/s (m/s).
    pub qd: Vec<f64>,
    /// Desired joint accelerations, rad/s² (m/s²).
    pub qdd: Vec<f64>,
}

impl Sample {
    /// A sample of a decoded `setpoint_t` (its dimensions are the caller's to check).
    pub fn of(sp: setpoint_t) -> Sample {
        Sample {
            source_id: sp.source_id,
            seq: sp.seq,
            t_s: sp.t_s,
            q: sp.q,
            qd: sp.qd,
            qdd: sp.qdd,
        }
    }

    /// The setpoint `dt_s` after this sample, by second-order extrapolation. The live
    /// controller and offline replay both form their setpoints here, so they agree bit
    /// for bit.
    pub fn extrapolated(&self, dt_s: f64) -> Setpoint {
        let mut sp = Setpoint::default();
        self.extrapolate_into(dt_s, &mut sp);
        sp
    }

    /// [`Self::extrapolated`] into `out`'s vectors (no allocation once they are sized).
    pub fn extrapolate_into(&self, dt_s: f64, out: &mut Setpoint) {
        let n = self.q.len();
        out.q.clear();
        out.q.extend(
            (0..n).map(|i| self.q[i] + self.qd[i] * dt_s + 0.5 * self.qdd[i] * dt_s * dt_s),
        );
        out.qd.clear();
        out.qd
            .extend((0..n).map(|i| self.qd[i] + self.qdd[i] * dt_s));
        out.qdd.clone_from(&self.qdd);
    }
}

/// Which sample [`SetpointBuffer::at`] chose for a trajectory time, and how.
#[derive(Clone, Copy, Debug)]
pub struct Lookup<'a> {
    /// The buffered sample nearest in time.
    pub sample: &'a Sample,
    /// How far the sample is extrapolated, s (0 before the first sample; within
    /// ±[`MAX_EXTRAPOLATION_S`]).
    pub extrapolation_s: f64,
    /// The time is beyond the newest sample by more than the extrapolation limit.
    pub stale: bool,
}

impl Lookup<'_> {
    /// The setpoint this lookup stands for.
    pub fn setpoint(&self) -> Setpoint {
        self.sample.extrapolated(self.extrapolation_s)
    }

    /// [`Self::setpoint`] into `out`'s vectors.
    pub fn setpoint_into(&self, out: &mut Setpoint) {
        self.sample.extrapolate_into(self.extrapolation_s, out);
    }
}

/// Setpoint samples ordered by trajectory time.
#[derive(Debug, Default)]
pub struct SetpointBuffer {
    samples: VecDeque<Sample>,
    /// Set when the stream restarted (t_s went back): the controller restarts its clock.
    pub restarted: bool,
}

/// Samples kept behind the current time, s.
const KEEP_BEHIND_S: f64 = 0.5;
/// At most this many samples are buffered (60 s at 1 kHz).
const MAX_SAMPLES: usize = 60_000;
/// Extrapolate at most this far past the newest sample, s; beyond, hold it.
pub const MAX_EXTRAPOLATION_S: f64 = 0.02;

impl SetpointBuffer {
    /// Adds a sample. A sample whose time is more than 0.1 s before the newest one means
    /// the brain restarted its scenario: the buffer is cleared first.
    pub fn push(&mut self, s: Sample) {
        if let Some(last) = self.samples.back() {
            if s.t_s + 0.1 < last.t_s {
                self.samples.clear();
                self.restarted = true;
            } else if s.t_s <= last.t_s {
                return; // duplicate or reordered: the buffer stays sorted
            }
        }
        if self.samples.len() >= MAX_SAMPLES {
            self.samples.pop_front();
        }
        self.samples.push_back(s);
    }

    /// Whether no sample has arrived (or all were cleared by a restart).
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Drops samples older than `t_s − KEEP_BEHIND_S`, keeping at least one.
    pub fn prune(&mut self, t_s: f64) {
        while self.samples.len() > 1 && self.samples[1].t_s < t_s - KEEP_BEHIND_S {
            self.samples.pop_front();
        }
    }

    /// The sample for trajectory time `t_s` and how far to extrapolate it.
    pub fn at(&self, t_s: f64) -> Option<Lookup<'_>> {
        // the sample nearest in time (not merely the last one before: sample times are
        // floating-point and may sit a hair after the state's time)
        let idx = self.samples.partition_point(|s| s.t_s <= t_s);
        let before = idx.checked_sub(1).and_then(|i| self.samples.get(i));
        let after = self.samples.get(idx);
        let s = match (before, after) {
            (Some(b), Some(a)) if (a.t_s - t_s) < (t_s - b.t_s) => a,
            (Some(b), _) => b,
            (None, Some(a)) => a,
            (None, None) => return None,
        };
        let newest = self.samples.back()?;
        let stale = t_s > newest.t_s + MAX_EXTRAPOLATION_S;
        // before the first sample: the first sample, not extrapolated backwards
        let extrapolation_s = if before.is_none() {
            0.0
        } else {
            (t_s - s.t_s).clamp(-MAX_EXTRAPOLATION_S, MAX_EXTRAPOLATION_S)
        };
        Some(Lookup {
            sample: s,
            extrapolation_s,
            stale,
        })
    }
}

/// Maps a law's output to the wire.
pub fn fill_command(m: &mut motor_command_t, cmd: &ActuatorCommand) {
    let (mode, values, k4, qdd): (i8, &[f64], &[f64], &[f64]) = match cmd {
        ActuatorCommand::Disabled => (motor_command_t::MODE_DISABLED, &[], &[], &[]),
        ActuatorCommand::Torque(v) => (motor_command_t::MODE_TORQUE, v, &[], &[]),
        ActuatorCommand::AccelLoop { u0_nm, k4, qdd_ref } => {
            (motor_command_t::MODE_ACCEL_LOOP, u0_nm, k4, qdd_ref)
        }
        ActuatorCommand::Acceleration(v) => (motor_command_t::MODE_ACCELERATION, v, &[], &[]),
        ActuatorCommand::Velocity(v) => (motor_command_t::MODE_VELOCITY, v, &[], &[]),
    };
    m.mode = mode;
    m.num_joints = values.len() as i32;
    m.value.clear();
    m.value.extend_from_slice(values);
    m.num_inner = k4.len() as i32;
    m.k4.clear();
    m.k4.extend_from_slice(k4);
    m.qdd_ref.clear();
    m.qdd_ref.extend_from_slice(&qdd[..qdd.len().min(k4.len())]);
    m.qdd_ref.resize(k4.len(), 0.0);
}

/// Everything the single dispatch thread of a controller owns: the bus side around the
/// shared [`ControllerCore`].
struct Ctl {
    core: ControllerCore,
    publisher: crate::lcm::Publisher,
    cmd_channel: String,
    state: joint_state_t,
    stats: LoopStats,
    n_states: i64,
    n_commands: i64,
    n_decode_errors: i64,
    n_publish_errors: i64,
    /// The encoded (and signed) command, reused from state to state.
    out_buf: Vec<u8>,
    /// Where the time of each answer goes (the round-trip breakdown of BENCHMARKS.md).
    timing: AnswerTiming,
    /// Signs commands (with --keys).
    signer: Option<Signer>,
    /// Checks joint states and setpoints (with --keys): only the driver's role may report
    /// the robot's state, only the brain's may move the target.
    gate: Option<Verifier>,
}

impl Ctl {
    fn on_setpoint(&mut self, channel: &str, data: &[u8], recv_utime: i64) {
        let sp = match &mut self.gate {
            None => setpoint_t::decode(data).map_err(|_| ()),
            Some(v) => v
                .open_from::<setpoint_t>(channel, data, recv_utime, |s| s.source_id)
                .map(|o| o.msg)
                .map_err(|_| ()), // counted by the verifier
        };
        match sp {
            Ok(sp) => {
                self.core.on_setpoint(sp);
            }
            Err(()) if self.gate.is_none() => self.n_decode_errors += 1,
            Err(()) => {}
        }
    }

    fn on_state(&mut self, channel: &str, data: &[u8], recv_utime: i64, recv: Instant) {
        match &mut self.gate {
            None => {
                if self.state.decode_into(data).is_err() {
                    self.n_decode_errors += 1;
                    return;
                }
            }
            // with keys, only the driver's signed states (a stray's fake states would
            // steer the commands); rejects are counted by the verifier
            // (decoded in place: no allocation per state)
            Some(v) => {
                if v.open_into(channel, data, recv_utime, &mut self.state, |s| s.source_id)
                    .is_err()
                {
                    return;
                }
            }
        }
        self.stats.cycle_start(recv);
        self.n_states += 1;
        let decoded = Instant::now();
        if let StateOutcome::Answered { .. } = self.core.on_state(&self.state) {
            let stepped = Instant::now();
            let cmd = &mut self.core.cmd;
            cmd.utime = now_utime();
            cmd.seq += 1;
            match secure::publish_buffered(
                &self.publisher,
                self.signer.as_mut(),
                &self.cmd_channel,
                &*cmd,
                &mut self.out_buf,
            ) {
                Ok(()) => self.n_commands += 1,
                Err(e) => {
                    if self.n_publish_errors == 0 {
                        eprintln!("controller: publishing a command failed ({e}); counting further failures");
                    }
                    self.n_publish_errors += 1;
                }
            }
            let done = Instant::now();
            self.timing.add(recv, decoded, stepped, done);
            self.stats.compute(done - recv);
        }
    }
}

/// Time of the answered states, from the handler's start: decoding (and verifying) the
/// state, the law's step (with the core's checks), and encoding (signing) and publishing
/// the command, ns. Sums over every answer, and the last [`AnswerTiming::RING`] answers
/// of each part in rings allocated up front (so the answer path allocates nothing), whose
/// medians and p99s the stop line reports: on a shared machine the means are the
/// preemptions', the medians are the code's.
struct AnswerTiming {
    answers: u64,
    decode_ns: u128,
    step_ns: u128,
    publish_ns: u128,
    /// Per answer (decode, step, publish) ns, saturated at u32::MAX; a ring of RING.
    last: Vec<[u32; 3]>,
}

impl Default for AnswerTiming {
    fn default() -> Self {
        AnswerTiming {
            answers: 0,
            decode_ns: 0,
            step_ns: 0,
            publish_ns: 0,
            last: Vec::with_capacity(Self::RING),
        }
    }
}

impl AnswerTiming {
    /// Answers kept for the percentiles: the last 8 s at 1 kHz.
    const RING: usize = 8192;

    fn add(&mut self, recv: Instant, decoded: Instant, stepped: Instant, done: Instant) {
        let parts = [decoded - recv, stepped - decoded, done - stepped];
        let ns = parts.map(|d| u32::try_from(d.as_nanos()).unwrap_or(u32::MAX));
        self.decode_ns += parts[0].as_nanos();
        self.step_ns += parts[1].as_nanos();
        self.publish_ns += parts[2].as_nanos();
        if self.last.len() < Self::RING {
            self.last.push(ns);
        } else {
            // in range: answers % RING < RING = last.len()
            let i = (self.answers % Self::RING as u64) as usize;
            self.last[i] = ns;
        }
        self.answers += 1;
    }

    /// `answers=… decode_ns_mean=… step_ns_mean=… publish_ns_mean=…` then `<part>_ns_p50`
    /// and `<part>_ns_p99` of the last answers, as the stop line's `timing` part (read by
    /// `spine bench stack`).
    fn line(&self) -> String {
        let mean = |ns: u128| ns / u128::from(self.answers.max(1));
        let mut out = format!(
            "answers={} decode_ns_mean={} step_ns_mean={} publish_ns_mean={}",
            self.answers,
            mean(self.decode_ns),
            mean(self.step_ns),
            mean(self.publish_ns)
        );
        for (k, part) in ["decode", "step", "publish"].iter().enumerate() {
            let mut v: Vec<u32> = self.last.iter().map(|a| a[k]).collect();
            v.sort_unstable();
            let at = |q: f64| {
                // nearest rank; -1 when nothing was answered
                let i = ((v.len() as f64 * q).ceil() as usize).clamp(1, v.len().max(1)) - 1;
                v.get(i).map_or(-1, |&x| i64::from(x))
            };
            out.push_str(&format!(
                " {part}_ns_p50={} {part}_ns_p99={}",
                at(0.5),
                at(0.99)
            ));
        }
        out
    }
}

#[cfg(test)]
mod answer_timing_tests {
    use super::AnswerTiming;
    use std::time::{Duration, Instant};

    #[test]
    fn the_stop_line_has_means_medians_and_p99s_of_the_last_answers() {
        let mut t = AnswerTiming::default();
        assert!(t.line().contains("decode_ns_p50=-1"), "{}", t.line());
        let t0 = Instant::now();
        let us = Duration::from_micros;
        // 100 answers of 1/2/3 us, then one of 1 ms decode (a preemption)
        for _ in 0..100 {
            t.add(t0, t0 + us(1), t0 + us(3), t0 + us(6));
        }
        t.add(t0, t0 + us(1000), t0 + us(1002), t0 + us(1005));
        let l = t.line();
        assert!(l.starts_with("answers=101 decode_ns_mean=10891 "), "{l}");
        for want in [
            "decode_ns_p50=1000 ",
            "decode_ns_p99=1000 ",
            "step_ns_p50=2000 ",
            "publish_ns_p50=3000 ",
            "publish_ns_p99=3000",
        ] {
            assert!(l.contains(want), "{want} in {l}");
        }
        // the ring keeps the last RING answers
        for _ in 0..AnswerTiming::RING {
            t.add(t0, t0 + us(5), t0 + us(6), t0 + us(7));
        }
        assert_eq!(t.last.len(), AnswerTiming::RING);
        assert!(t.line().contains("decode_ns_p99=5000 "), "{}", t.line());
    }
}

/// The law of `args` and the robot id: a generic law for a URDF robot, else the paper
/// robot's law from its gains file.
pub fn build_law(
    args: &ControllerOptions,
) -> anyhow::Result<(Box<dyn spine_controllers::DynLaw>, String)> {
    if let Some(spec) = &args.urdf {
        let robot = spec.load()?;
        let law = robot.law(&args.law, args.gains.as_deref())?;
        eprintln!(
            "controller-{}-{}: {} joints from {}, gains from {}",
            robot.id,
            args.law,
            robot.robot.dof(),
            robot.path.display(),
            args.gains
                .as_ref()
                .map_or("M(q0) (defaults)".to_string(), |g| g.display().to_string())
        );
        return Ok((law, robot.id));
    }
    let gains = crate::config::gains_file(&args.robot, args.gains.as_deref())?;
    let law = spine_controllers::build_law(&args.robot, &args.law, &gains.text)
        .map_err(|e| anyhow::anyhow!("{}: law {:?}: {e}", gains.origin, args.law))?;
    eprintln!(
        "controller-{}-{}: gains from {}",
        args.robot, args.law, gains.origin
    );
    Ok((law, args.robot.clone()))
}

/// `spine controller`: answers every joint state with a command until stopped.
pub fn run(args: &ControllerOptions) -> anyhow::Result<()> {
    let (law, robot) = build_law(args)?;
    let args = &ControllerOptions {
        robot,
        ..args.clone()
    };
    let stop = shutdown_flag()?;
    let ch = args.common.channels(&args.robot);
    let source_id = args.common.source_id();
    let mut lcm = args.common.open_lcm()?;
    let publisher = lcm.publisher();
    let name = format!("controller-{}-{}", args.robot, args.law);
    let mut hb = Heartbeat::new(
        publisher.clone(),
        &ch,
        "controller",
        &name,
        source_id,
        args.common.status_hz,
    );
    let windows = match (&args.urdf, &args.safety) {
        // a URDF robot has no config/robots/<robot>/safety.toml to default to
        (Some(_), None) => None,
        _ => super::control_core::windows_for(&args.robot, args.safety.as_deref())?,
    };
    let mut core = ControllerCore::new(law, args.hold_without_setpoint);
    if let Some(w) = windows {
        core = core.with_windows(w)?;
    }
    core.cmd.source_id = source_id;
    let signer = args.auth.signer(&args.sign_as, source_id)?;
    let gate = args.auth.verifier("joint states and setpoints")?;
    let mut reloader = Reloader::register()?;
    let mut rejected_seen = 0u64;
    if signer.is_none() {
        eprintln!("{name}: commands go out unsigned, joint states and setpoints are taken unchecked (no --keys)");
    }
    let ctl = Arc::new(Mutex::new(Ctl {
        core,
        publisher,
        cmd_channel: ch.motor_command(),
        state: joint_state_t::default(),
        stats: LoopStats::new(0.0),
        n_states: 0,
        n_commands: 0,
        n_decode_errors: 0,
        n_publish_errors: 0,
        out_buf: Vec::with_capacity(512),
        timing: AnswerTiming::default(),
        signer,
        gate,
    }));
    let (state_ch, sp_ch) = (ch.joint_state(), ch.setpoint());
    let c2 = Arc::clone(&ctl);
    let pattern = format!("{}|{}", regex::escape(&state_ch), regex::escape(&sp_ch));
    let sub = lcm.subscribe_raw(&pattern, move |m| {
        let recv = Instant::now();
        if let Ok(mut c) = c2.lock() {
            if m.channel == state_ch {
                c.on_state(m.channel, m.data, m.recv_utime, recv);
            } else {
                c.on_setpoint(m.channel, m.data, m.recv_utime);
            }
        }
    })?;
    lcm.set_queue_capacity(&sub, 1000)?;
    let started = Instant::now();
    let deadline = args.common.duration_s.map(Duration::from_secs_f64);
    eprintln!(
        "{name}: waiting for {} and {}",
        ch.joint_state(),
        ch.setpoint()
    );
    while !stopping(&stop) && deadline.is_none_or(|d| started.elapsed() < d) {
        lcm.handle_timeout(Duration::from_millis(20))?;
        if reloader.asked() {
            let Ok(mut c) = ctl.lock() else { break };
            let c = &mut *c;
            reloader.reload(&name, &args.auth, c.signer.as_mut(), c.gate.as_mut());
        }
        let now = now_utime();
        if hb.due(now) {
            let Ok(mut c) = ctl.lock() else { break };
            let report = c.stats.report();
            let (mode, mode_name, reason) = if c.n_commands == 0 {
                (
                    0,
                    "waiting",
                    "no joint state with a setpoint yet".to_string(),
                )
            } else {
                (1, "running", c.core.last_error.clone())
            };
            let auth_counters = c.gate.as_ref().map(|v| v.counters().clone());
            let reason = secure::with_note(
                reason,
                secure::status_note(
                    "joint states or setpoints",
                    auth_counters.as_ref(),
                    &mut rejected_seen,
                ),
            );
            let k = c.core.counters;
            let mut counters = vec![
                ("states", c.n_states),
                ("commands", c.n_commands),
                ("decode_errors", c.n_decode_errors),
                ("dimension_errors", k.dimension_errors),
                ("law_errors", k.law_errors),
                ("stale_setpoints", k.stale_setpoints),
                ("waiting_for_setpoint", k.waiting),
                ("session_changes", k.session_changes),
                ("states_missed", k.states_missed),
                ("implausible_states", k.implausible_states),
                ("lcm_dropped", sub.stats().dropped() as i64),
                ("publish_errors", c.n_publish_errors),
                ("commands_signed", i64::from(c.signer.is_some())),
            ];
            counters.extend(reloader.counters());
            counters.extend(secure::status_counters(auth_counters.as_ref()));
            drop(c);
            let health = Health {
                mode,
                mode_name,
                faults: 0,
                reason: &reason,
            };
            let _ = hb.publish(now, &health, &report, &counters);
        }
    }
    let c = ctl
        .lock()
        .map_err(|_| anyhow::anyhow!("controller state poisoned"))?;
    eprintln!(
        "{name}: stopped; {} states, {} commands, {} law errors, {} decode errors, {} implausible states",
        c.n_states,
        c.n_commands,
        c.core.counters.law_errors,
        c.n_decode_errors,
        c.core.counters.implausible_states
    );
    eprintln!("{name}: timing {}", c.timing.line());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(t: f64, q: f64) -> Sample {
        Sample {
            source_id: 1,
            seq: (t * 1e3) as i64,
            t_s: t,
            q: vec![q],
            qd: vec![1.0],
            qdd: vec![0.0],
        }
    }

    #[test]
    fn buffer_extrapolates_from_the_previous_sample() {
        let mut b = SetpointBuffer::default();
        for k in 0..10 {
            b.push(s(k as f64 * 1e-3, k as f64 * 1e-3));
        }
        let lk = b.at(2.5e-3).expect("sample");
        assert!((lk.setpoint().q[0] - 2.5e-3).abs() < 1e-12);
        assert!(!lk.stale);
        assert!((lk.extrapolation_s.abs() - 0.5e-3).abs() < 1e-12, "{lk:?}");
        let lk = b.at(1.0).expect("sample");
        assert!(lk.stale);
        assert_eq!(lk.extrapolation_s, MAX_EXTRAPOLATION_S, "held at the limit");
        assert_eq!(lk.sample.seq, 9, "the newest");
        // before the first sample: the first sample, not extrapolated backwards
        let lk = b.at(-1.0).expect("sample");
        assert_eq!((lk.setpoint().q[0], lk.extrapolation_s), (0.0, 0.0));
    }

    #[test]
    fn buffer_restart_and_reorder() {
        let mut b = SetpointBuffer::default();
        b.push(s(5.0, 5.0));
        b.push(s(4.99, 0.0)); // reordered: ignored
        assert!(!b.restarted);
        b.push(s(0.0, 0.0)); // the brain restarted
        assert!(b.restarted);
        let lk = b.at(0.0).expect("sample");
        assert_eq!(lk.setpoint().q[0], 0.0);
    }

    #[test]
    fn command_mapping() {
        let mut m = motor_command_t::default();
        fill_command(
            &mut m,
            &ActuatorCommand::AccelLoop {
                u0_nm: vec![1.0, 2.0],
                k4: vec![3.0, 4.0],
                qdd_ref: vec![5.0, 6.0],
            },
        );
        assert_eq!(m.mode, motor_command_t::MODE_ACCEL_LOOP);
        assert_eq!(m.num_inner, 2);
        assert!(m.encode().is_ok());
        fill_command(&mut m, &ActuatorCommand::Torque(vec![1.0]));
        assert_eq!((m.num_joints, m.num_inner), (1, 0));
        assert!(m.encode().is_ok());
    }
}

//! The controller's per-message logic without the bus: what `spine controller` does with
//! each setpoint and joint state, shared with offline replay so that a replayed log
//! reproduces the process bit for bit.
//!
//! Trajectory time is the controller's: t = 0 at the first state it answers in a driver
//! session, advanced by the driver's own stamps (`joint_state_t.utime`).

use controllers::{DynLaw, Setpoint};
use sim::JointSample;

use super::controller::{fill_command, Sample, SetpointBuffer};
use crate::msg::{joint_state_t, motor_command_t, setpoint_t};

/// Counters of everything the core refused or could not do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CoreCounters {
    /// States or setpoints with the wrong joint count, or non-finite setpoints.
    pub dimension_errors: i64,
    /// Steps the law refused (e.g. a non-finite command).
    pub law_errors: i64,
    /// States answered from a setpoint older than the extrapolation limit.
    pub stale_setpoints: i64,
    /// States not answered because no setpoint had arrived.
    pub waiting: i64,
    /// Driver sessions seen after the first (driver restarts).
    pub session_changes: i64,
    /// Joint-state sequence numbers that never arrived.
    pub states_missed: i64,
}

/// What the core did with one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StateOutcome {
    /// Malformed for this law, or the law refused: no command.
    Ignored,
    /// No setpoint yet: no command.
    Waiting,
    /// `cmd` answers the state; `t_s` is its trajectory time (NaN when holding).
    Answered { t_s: f64 },
}

pub struct ControllerCore {
    pub law: Box<dyn DynLaw>,
    pub buf: SetpointBuffer,
    hold_without_setpoint: bool,
    hold: Option<Setpoint>,
    sample: JointSample,
    session: Option<i64>,
    t0_utime: Option<i64>,
    last_state_utime: Option<i64>,
    last_state_seq: Option<i64>,
    /// The latest command; the caller stamps utime, seq and source_id.
    pub cmd: motor_command_t,
    pub counters: CoreCounters,
    pub last_error: String,
}

impl ControllerCore {
    pub fn new(law: Box<dyn DynLaw>, hold_without_setpoint: bool) -> ControllerCore {
        ControllerCore {
            law,
            buf: SetpointBuffer::default(),
            hold_without_setpoint,
            hold: None,
            sample: JointSample::default(),
            session: None,
            t0_utime: None,
            last_state_utime: None,
            last_state_seq: None,
            cmd: motor_command_t::default(),
            counters: CoreCounters::default(),
            last_error: String::new(),
        }
    }

    /// Whether trajectory time has started in this session.
    pub fn clock_started(&self) -> bool {
        self.t0_utime.is_some()
    }

    /// Whether the core holds the first state instead of waiting for setpoints.
    pub fn holds_without_setpoint(&self) -> bool {
        self.hold_without_setpoint
    }

    /// Takes a setpoint sample; returns false (and counts it) if it is malformed.
    pub fn on_setpoint(&mut self, sp: setpoint_t) -> bool {
        let n = usize::try_from(sp.num_joints).unwrap_or(0);
        let shaped = sp.q.len() == n && sp.qd.len() == n && sp.qdd.len() == n;
        let finite =
            sp.q.iter()
                .chain(&sp.qd)
                .chain(&sp.qdd)
                .all(|x| x.is_finite())
                && sp.t_s.is_finite();
        if !(shaped && finite && n == self.law.joint_count()) {
            self.counters.dimension_errors += 1;
            self.last_error = "setpoint with wrong dimension or non-finite values".into();
            return false;
        }
        self.buf.push(Sample {
            t_s: sp.t_s,
            q: sp.q,
            qd: sp.qd,
            qdd: sp.qdd,
        });
        if self.buf.restarted {
            self.buf.restarted = false;
            self.t0_utime = None;
            self.law.reset();
        }
        true
    }

    /// Steps the law on one state and fills `cmd`. `gate` is asked, only while trajectory
    /// time has not started (and the core is not holding), whether to go on with this
    /// state; the process always says yes, offline replay decides from the log.
    pub fn on_state(
        &mut self,
        s: &joint_state_t,
        gate: &mut dyn FnMut(&mut ControllerCore) -> bool,
    ) -> StateOutcome {
        let n = self.law.joint_count();
        let nj = usize::try_from(s.num_joints).unwrap_or(usize::MAX);
        if nj != n || s.position.len() != n || s.velocity.len() != n || s.acceleration.len() != n {
            self.counters.dimension_errors += 1;
            self.last_error = format!(
                "joint state has {} joints, the law expects {n}",
                s.num_joints
            );
            return StateOutcome::Ignored;
        }
        if self.session != Some(s.session_id) {
            if self.session.is_some() {
                self.counters.session_changes += 1;
            }
            self.session = Some(s.session_id);
            self.t0_utime = None;
            self.last_state_seq = None;
            self.law.reset();
        }
        if let Some(prev) = self.last_state_seq {
            if s.seq > prev + 1 {
                self.counters.states_missed += s.seq - prev - 1;
            }
        }
        self.last_state_seq = Some(s.seq.max(self.last_state_seq.unwrap_or(i64::MIN)));
        self.sample.names.clone_from(&s.names);
        self.sample.position.clone_from(&s.position);
        self.sample.velocity.clone_from(&s.velocity);
        self.sample.acceleration.clone_from(&s.acceleration);
        self.sample.effort.clone_from(&s.effort);
        let dt_s = match self.last_state_utime {
            Some(prev) if s.utime > prev => ((s.utime - prev) as f64 * 1e-6).clamp(1e-4, 0.1),
            _ => 1e-3,
        };
        self.last_state_utime = Some(s.utime);
        if self.t0_utime.is_none() && !self.hold_without_setpoint && !gate(self) {
            self.counters.waiting += 1;
            return StateOutcome::Waiting;
        }
        let (setpoint, t_s) = if self.buf.is_empty() {
            if !self.hold_without_setpoint {
                self.counters.waiting += 1;
                return StateOutcome::Waiting;
            }
            let sp = self
                .hold
                .get_or_insert_with(|| Setpoint::hold(&self.sample.position))
                .clone();
            (sp, f64::NAN)
        } else {
            let t0 = *self.t0_utime.get_or_insert(s.utime);
            let t = (s.utime - t0) as f64 * 1e-6;
            self.buf.prune(t);
            match self.buf.at(t) {
                Some((sp, stale)) => {
                    if stale {
                        self.counters.stale_setpoints += 1;
                    }
                    (sp, t)
                }
                None => return StateOutcome::Waiting,
            }
        };
        match self.law.step(&self.sample, &setpoint, dt_s) {
            Ok(c) => {
                self.cmd.session_id = s.session_id;
                self.cmd.state_seq = s.seq;
                fill_command(&mut self.cmd, &c);
                StateOutcome::Answered { t_s }
            }
            Err(e) => {
                self.counters.law_errors += 1;
                self.last_error = format!("law refused the step: {e}");
                StateOutcome::Ignored // no command: the driver's watchdog goes safe
            }
        }
    }
}

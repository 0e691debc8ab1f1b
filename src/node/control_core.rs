//! The controller's per-message logic without the bus: what `spine controller` does with
//! each setpoint and joint state, shared with offline replay so that a replayed log
//! reproduces the process bit for bit.
//!
//! Trajectory time is the controller's: t = 0 at the first state it answers in a driver
//! session, advanced by the driver's own stamps (`joint_state_t.utime`).
//!
//! A state is answered only if it is plausible: every value finite, and, with
//! [`StateWindows`] (the robot's `safety.toml`), every position inside its window and every
//! |velocity| within its limit. A fake state of q = 1e300 gets no command.

use std::path::Path;

use anyhow::Context;
use spine_controllers::{DynLaw, Setpoint};
use spine_sim::{ActuatorCommand, JointSample};

use super::controller::{fill_command, Sample, SetpointBuffer};
pub use crate::msg::LawInputs;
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
    /// States not answered because a value was non-finite or outside [`StateWindows`].
    pub implausible_states: i64,
}

/// The states a controller answers: the measured position window and velocity limit per
/// joint, as the driver's supervisor enforces them (`safety.toml`). A state outside them
/// is either a fault the driver is already handling or a forgery.
#[derive(Clone, Debug, PartialEq)]
pub struct StateWindows {
    /// Per joint, rad (or m); `-inf` allowed.
    pub position_min: Vec<f64>,
    /// Per joint, rad (or m); `inf` allowed.
    pub position_max: Vec<f64>,
    /// Largest |q̇| per joint, rad/s (or m/s); `inf` allowed.
    pub velocity_limit: Vec<f64>,
}

impl StateWindows {
    /// The windows of a driver safety file (`config/robots/<robot>/safety.toml`).
    pub fn from_safety_file(path: &Path) -> anyhow::Result<StateWindows> {
        let src = crate::config::Source::read_as(path, "safety file")?;
        StateWindows::from_safety(&src)
    }

    /// The windows of a safety file's text; errors name its origin.
    pub fn from_safety(src: &crate::config::Source) -> anyhow::Result<StateWindows> {
        let c = spine_drivers::safety::SafetyConfig::from_toml_str(&src.text)
            .with_context(|| format!("safety file {}", src.origin))?;
        Ok(StateWindows {
            position_min: c.position_min,
            position_max: c.position_max,
            velocity_limit: c.velocity_limit,
        })
    }

    /// Joints these windows cover.
    pub fn joint_count(&self) -> usize {
        self.velocity_limit.len()
    }

    /// Why `s` is implausible, if it is (its dimensions were checked already).
    fn violation(&self, s: &joint_state_t) -> Option<String> {
        for (i, q) in s.position.iter().enumerate() {
            let (lo, hi) = (
                self.position_min
                    .get(i)
                    .copied()
                    .unwrap_or(f64::NEG_INFINITY),
                self.position_max.get(i).copied().unwrap_or(f64::INFINITY),
            );
            if !(lo..=hi).contains(q) {
                return Some(format!(
                    "joint {i} position {q:e} outside its window [{lo}, {hi}]"
                ));
            }
        }
        for (i, v) in s.velocity.iter().enumerate() {
            let lim = self.velocity_limit.get(i).copied().unwrap_or(f64::INFINITY);
            if v.is_nan() || v.abs() > lim {
                return Some(format!("joint {i} velocity {v:e} beyond its limit {lim}"));
            }
        }
        None
    }
}

/// The windows a controller of `robot` uses: `safety` if given (it must load), else the
/// robot's default `safety.toml` if there is one, else none (finiteness is still checked).
pub fn windows_for(robot: &str, safety: Option<&Path>) -> anyhow::Result<Option<StateWindows>> {
    match safety {
        Some(p) => StateWindows::from_safety_file(p).map(Some),
        None => {
            let name = format!("robots/{robot}/safety.toml");
            if crate::config::locate(&name).is_some() {
                StateWindows::from_safety(&crate::config::resolve(&name)?).map(Some)
            } else {
                eprintln!(
                    "controller: no {name} on the configuration search path (use --safety \
                     FILE): states are checked for finite values only"
                );
                Ok(None)
            }
        }
    }
}

/// Why a state with non-finite values is implausible, if it has any.
fn non_finite(s: &joint_state_t) -> Option<&'static str> {
    let fields: [(&'static str, &[f64]); 4] = [
        ("position", &s.position),
        ("velocity", &s.velocity),
        ("acceleration", &s.acceleration),
        ("effort", &s.effort),
    ];
    fields
        .iter()
        .find(|(_, v)| v.iter().any(|x| !x.is_finite()))
        .map(|(name, _)| *name)
}

/// What the core did with one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StateOutcome {
    /// Malformed for this law, or the law refused: no command.
    Ignored,
    /// No setpoint yet: no command.
    Waiting,
    /// `cmd` answers the state.
    Answered {
        /// The state's trajectory time, s (NaN when holding a position).
        t_s: f64,
    },
}

/// The controller's logic without LCM: checks each joint state, keeps trajectory time
/// per driver session, picks the setpoint and steps the law. The live controller and
/// offline replay both run it, so they give the same commands bit for bit.
pub struct ControllerCore {
    /// The control law.
    pub law: Box<dyn DynLaw>,
    /// The brain's setpoint samples, by trajectory time.
    pub buf: SetpointBuffer,
    windows: Option<StateWindows>,
    hold_without_setpoint: bool,
    /// While holding without a setpoint: the seq of the state held, and its setpoint.
    hold: Option<(i64, Setpoint)>,
    sample: JointSample,
    /// The setpoint of the current step and the law's output, kept between steps so that
    /// answering a state allocates nothing once their vectors are sized.
    setpoint: Setpoint,
    act: ActuatorCommand,
    session: Option<i64>,
    t0_utime: Option<i64>,
    last_state_utime: Option<i64>,
    last_state_seq: Option<i64>,
    /// The latest command; the caller stamps utime, seq and source_id.
    pub cmd: motor_command_t,
    /// What the core refused or could not do, for `status_t`.
    pub counters: CoreCounters,
    /// The latest law or dimension error, for the status reason (empty: none yet).
    pub last_error: String,
}

impl ControllerCore {
    /// A core around `law`. With `hold_without_setpoint`, a state with no setpoint yet is
    /// answered by holding the first state of its driver session; else it waits.
    pub fn new(law: Box<dyn DynLaw>, hold_without_setpoint: bool) -> ControllerCore {
        ControllerCore {
            law,
            buf: SetpointBuffer::default(),
            windows: None,
            hold_without_setpoint,
            hold: None,
            sample: JointSample::default(),
            setpoint: Setpoint::default(),
            act: ActuatorCommand::Disabled,
            session: None,
            t0_utime: None,
            last_state_utime: None,
            last_state_seq: None,
            cmd: motor_command_t::default(),
            counters: CoreCounters::default(),
            last_error: String::new(),
        }
    }

    /// Answers only states inside `windows` (which must cover the law's joints).
    pub fn with_windows(mut self, windows: StateWindows) -> anyhow::Result<ControllerCore> {
        let n = self.law.joint_count();
        let lens = [
            windows.position_min.len(),
            windows.position_max.len(),
            windows.velocity_limit.len(),
        ];
        if lens.iter().any(|l| *l != n) {
            anyhow::bail!(
                "the safety windows cover {lens:?} joints (position_min, position_max, velocity_limit), the law {n}"
            );
        }
        self.windows = Some(windows);
        Ok(self)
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
        self.buf.push(Sample::of(sp));
        if self.buf.restarted {
            self.buf.restarted = false;
            self.t0_utime = None;
            self.law.reset();
        }
        true
    }

    /// Whether the law may answer `s`: right dimensions and plausible (else counted).
    /// Tracks the driver session (a new one resets the law and the clock) and missed
    /// states, and copies `s` into the law's sample.
    fn admit(&mut self, s: &joint_state_t) -> bool {
        let n = self.law.joint_count();
        let nj = usize::try_from(s.num_joints).unwrap_or(usize::MAX);
        if nj != n || s.position.len() != n || s.velocity.len() != n || s.acceleration.len() != n {
            self.counters.dimension_errors += 1;
            self.last_error = format!(
                "joint state has {} joints, the law expects {n}",
                s.num_joints
            );
            return false;
        }
        let implausible = match non_finite(s) {
            Some(field) => Some(format!("joint state with a non-finite {field}")),
            None => self.windows.as_ref().and_then(|w| w.violation(s)),
        };
        if let Some(why) = implausible {
            self.counters.implausible_states += 1;
            self.last_error = format!("state seq {} not answered: {why}", s.seq);
            return false;
        }
        if self.session != Some(s.session_id) {
            if self.session.is_some() {
                self.counters.session_changes += 1;
            }
            self.session = Some(s.session_id);
            self.t0_utime = None;
            self.last_state_seq = None;
            self.last_state_utime = None;
            self.hold = None;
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
        true
    }

    /// Steps the law on one state and fills `cmd`, including the inputs it used
    /// ([`LawInputs`]), so that offline replay can feed the law exactly these.
    pub fn on_state(&mut self, s: &joint_state_t) -> StateOutcome {
        if !self.admit(s) {
            return StateOutcome::Ignored;
        }
        let dt_s = match self.last_state_utime {
            Some(prev) if s.utime > prev => ((s.utime - prev) as f64 * 1e-6).clamp(1e-4, 0.1),
            _ => 1e-3,
        };
        self.last_state_utime = Some(s.utime);
        let mut setpoint = std::mem::take(&mut self.setpoint);
        let inputs = if self.buf.is_empty() {
            if !self.hold_without_setpoint {
                self.counters.waiting += 1;
                self.setpoint = setpoint;
                return StateOutcome::Waiting;
            }
            let (held_seq, held) = self
                .hold
                .get_or_insert_with(|| (s.seq, Setpoint::hold(&self.sample.position)));
            setpoint.q.clone_from(&held.q);
            setpoint.qd.clone_from(&held.qd);
            setpoint.qdd.clone_from(&held.qdd);
            LawInputs::hold(*held_seq, dt_s)
        } else {
            let t0 = *self.t0_utime.get_or_insert(s.utime);
            let t_s = (s.utime - t0) as f64 * 1e-6;
            self.buf.prune(t_s);
            let Some(lk) = self.buf.at(t_s) else {
                self.setpoint = setpoint;
                return StateOutcome::Waiting;
            };
            if lk.stale {
                self.counters.stale_setpoints += 1;
            }
            let inputs = LawInputs {
                reference: if lk.stale {
                    motor_command_t::REF_STALE
                } else {
                    motor_command_t::REF_SAMPLE
                },
                setpoint_source_id: lk.sample.source_id,
                setpoint_seq: lk.sample.seq,
                setpoint_t_s: lk.sample.t_s,
                extrapolation_s: lk.extrapolation_s,
                t_s,
                dt_s,
            };
            lk.setpoint_into(&mut setpoint);
            inputs
        };
        let outcome = self.step(s, &setpoint, &inputs);
        self.setpoint = setpoint;
        outcome
    }

    /// Offline replay: steps the law on `s` with the setpoint and inputs a logged
    /// command names (`setpoint` formed by [`Sample::extrapolated`] or
    /// [`Setpoint::hold`], as the live path does), and fills `cmd`.
    pub fn replay_step(
        &mut self,
        s: &joint_state_t,
        setpoint: &Setpoint,
        inputs: &LawInputs,
    ) -> StateOutcome {
        if !self.admit(s) {
            return StateOutcome::Ignored;
        }
        self.step(s, setpoint, inputs)
    }

    fn step(&mut self, s: &joint_state_t, setpoint: &Setpoint, inputs: &LawInputs) -> StateOutcome {
        match self
            .law
            .step_into(&self.sample, setpoint, inputs.dt_s, &mut self.act)
        {
            Ok(()) => {
                self.cmd.session_id = s.session_id;
                self.cmd.state_seq = s.seq;
                inputs.write_to(&mut self.cmd);
                fill_command(&mut self.cmd, &self.act);
                StateOutcome::Answered { t_s: inputs.t_s }
            }
            Err(e) => {
                self.counters.law_errors += 1;
                self.last_error = format!("law refused the step: {e}");
                StateOutcome::Ignored // no command: the driver's watchdog goes safe
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn core() -> ControllerCore {
        let gains = include_str!("../../config/robots/arm2/gains.toml");
        let law = spine_controllers::build_law("arm2", "npd_plus", gains).expect("arm2 law");
        let windows = StateWindows::from_safety_file(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/robots/arm2/safety.toml"
        )))
        .expect("arm2 safety.toml");
        ControllerCore::new(law, true)
            .with_windows(windows)
            .expect("windows fit")
    }

    fn state(seq: i64, q: [f64; 2], qd: [f64; 2]) -> joint_state_t {
        joint_state_t {
            utime: 1_000_000 + seq * 1000,
            seq,
            session_id: 7,
            num_joints: 2,
            names: vec!["q1".into(), "q2".into()],
            position: q.to_vec(),
            velocity: qd.to_vec(),
            acceleration: vec![0.0; 2],
            effort: vec![0.0; 2],
            status: vec![0; 2],
            ..Default::default()
        }
    }

    #[test]
    fn implausible_states_get_no_command_and_are_counted() {
        let mut c = core();

        assert!(matches!(
            c.on_state(&state(1, [0.1, 0.2], [0.0, 0.0])),
            StateOutcome::Answered { .. }
        ));
        let fakes = [
            state(2, [1e300, 0.2], [0.0, 0.0]),
            state(3, [0.1, -1e300], [0.0, 0.0]),
            state(4, [0.1, 0.2], [1e300, 0.0]),
            state(5, [f64::NAN, 0.2], [0.0, 0.0]),
            state(6, [0.1, 0.2], [0.0, f64::INFINITY]),
        ];
        for f in &fakes {
            assert_eq!(c.on_state(f), StateOutcome::Ignored, "{f:?}");
        }
        assert_eq!(c.counters.implausible_states, fakes.len() as i64);
        assert!(c.last_error.contains("not answered"), "{}", c.last_error);
        let mut nan_effort = state(7, [0.1, 0.2], [0.0, 0.0]);
        nan_effort.effort[1] = f64::NAN;
        assert_eq!(c.on_state(&nan_effort), StateOutcome::Ignored);
        // a real state after the fakes is answered as before
        assert!(matches!(
            c.on_state(&state(8, [0.1, 0.2], [0.0, 0.0])),
            StateOutcome::Answered { .. }
        ));
        assert_eq!(
            c.counters.session_changes, 0,
            "fakes never reset the session"
        );
    }

    #[test]
    fn holding_names_the_held_state_and_a_new_session_holds_anew() {
        let mut c = core();
        assert!(matches!(
            c.on_state(&state(3, [0.1, 0.2], [0.0, 0.0])),
            StateOutcome::Answered { .. }
        ));
        let held = LawInputs::of(&c.cmd);
        assert_eq!(held.reference, motor_command_t::REF_HOLD);
        assert_eq!((held.setpoint_seq, held.dt_s), (3, 1e-3));
        assert!(held.t_s.is_nan() && held.setpoint_t_s.is_nan());
        c.on_state(&state(4, [0.3, 0.2], [0.0, 0.0]));
        assert_eq!(c.cmd.setpoint_seq, 3, "still holding state 3");
        // the driver restarted elsewhere: hold where it is now, not where it was
        let mut s = state(1, [0.5, -0.4], [0.0, 0.0]);
        s.session_id = 8;
        c.on_state(&s);
        assert_eq!((c.cmd.session_id, c.cmd.setpoint_seq), (8, 1));
        assert_eq!(c.counters.session_changes, 1);
    }

    #[test]
    fn windows_must_cover_the_law() {
        let gains = include_str!("../../config/robots/arm2/gains.toml");
        let law = spine_controllers::build_law("arm2", "npd_plus", gains).expect("arm2 law");
        let w = StateWindows {
            position_min: vec![-1.0; 3],
            position_max: vec![1.0; 3],
            velocity_limit: vec![1.0; 3],
        };
        let e = ControllerCore::new(law, true).with_windows(w).err();
        assert!(e.is_some_and(|e| e.to_string().contains("the law 2")));
    }
}

//! Unit tests of the driver core: one supervisor path per test, on simulated time (tick k
//! starts at k · 1000 µs), with the arm2 safety file and no network.

use spine_drivers::{Dims, Rejection, SafetyConfig};

use super::*;

const P_US: i64 = 1000;
const SESSION: i64 = 4242;
/// The controller's source id.
const CTRL: i64 = 5;
/// When, inside a period, an on-time answer arrives and the answer window closes, µs.
const ANSWER_AT_US: i64 = 300;
const WINDOW_US: i64 = 600;

fn safety() -> SafetyConfig {
    let text = include_str!("../../config/robots/arm2/safety.toml");
    SafetyConfig::from_toml_str(text).expect("arm2 safety.toml")
}

/// A driver core on simulated time, with the controller's own seq counter.
struct Rig {
    core: DriverCore,
    sample: JointSample,
    /// Start of the current tick, µs.
    t_us: i64,
    ctrl_seq: i64,
}

impl Rig {
    fn new(freeze_before_command: bool) -> Rig {
        let dims = Dims {
            actuators: 2,
            joints: 2,
        };
        let sup = Supervisor::new(safety(), dims, SESSION).expect("supervisor");
        let core = DriverCore::new(
            sup,
            DriverCoreConfig {
                period_us: P_US,
                freeze_before_command,
                source_id: 9,
                start_utime: 1_700_000_000_000_000,
            },
        );
        let mut sample = JointSample::default();
        sample.fill(
            &["q1", "q2"],
            &[0.1, 0.2],
            &[0.0, 0.0],
            &[0.0, 0.0],
            &[0.0, 0.0],
        );
        Rig {
            core,
            sample,
            t_us: 0,
            ctrl_seq: 0,
        }
    }

    /// Steps 0-2: a tick begins, the read succeeds, the state is published.
    fn publish(&mut self) -> joint_state_t {
        self.t_us = self.core.begin_tick();
        assert_eq!(self.core.read_ok(), 0);
        let s = self.core.state(&self.sample).clone();
        self.core.state_sent(true, self.t_us);
        s
    }

    /// A torque command from `source` with its `seq`, answering `state_seq`.
    fn command(&self, source: i64, seq: i64, state_seq: i64, tau_nm: f64) -> motor_command_t {
        motor_command_t {
            source_id: source,
            seq,
            session_id: SESSION,
            state_seq,
            mode: motor_command_t::MODE_TORQUE,
            num_joints: 2,
            value: vec![tau_nm, -tau_nm],
            ..Default::default()
        }
    }

    /// The controller answers `state_seq` at `offset_us` into the current period.
    fn answer(&mut self, state_seq: i64, offset_us: i64, tau_nm: f64) -> Verdict {
        self.ctrl_seq += 1;
        let m = self.command(CTRL, self.ctrl_seq, state_seq, tau_nm);
        self.core.on_command(&m, self.t_us + offset_us)
    }

    /// Step 4 at the close of the answer window.
    fn decide(&mut self) -> Option<ActuatorCommand> {
        self.core
            .decide(self.t_us + WINDOW_US, &self.sample)
            .cloned()
    }

    /// One period answered on time with `tau_nm`.
    fn answered_tick(&mut self, tau_nm: f64) -> Option<ActuatorCommand> {
        let s = self.publish();
        assert!(self.answer(s.seq, ANSWER_AT_US, tau_nm).is_accepted());
        assert!(self.core.answered());
        self.decide()
    }

    fn mode(&self) -> Mode {
        self.core.applied().mode
    }
}

fn torque(tau_nm: f64) -> Option<ActuatorCommand> {
    Some(ActuatorCommand::Torque(vec![tau_nm, -tau_nm]))
}

fn safe_bits(s: &joint_state_t) -> bool {
    s.status.len() == 2
        && s.status
            .iter()
            .all(|b| b & joint_state_t::STATUS_SAFE_MODE != 0)
}

#[test]
fn answer_inside_the_window_is_applied_this_period_and_echoed_in_the_next_state() {
    let mut r = Rig::new(false);
    let s1 = r.publish();
    assert_eq!((s1.seq, s1.session_id, s1.num_joints), (1, SESSION, 2));
    assert!(safe_bits(&s1), "start-up is a safe mode");
    assert_eq!((s1.applied_seq, s1.applied_source_id), (0, 0));
    assert!(!r.core.answered());
    // an answer to a state not yet published does not close the window
    let v = r.answer(2, 100, 1.0);
    assert_eq!(v, Verdict::Rejected(Rejection::UnpublishedState));
    assert!(!r.core.answered());
    assert!(r.answer(1, ANSWER_AT_US, 1.0).is_accepted());
    assert!(r.core.answered(), "the accepted answer closes the window");
    assert_eq!(r.decide(), torque(1.0));
    assert_eq!(r.mode(), Mode::Active);
    let s2 = r.publish();
    assert_eq!((s2.applied_seq, s2.applied_source_id), (r.ctrl_seq, CTRL));
    assert!(!safe_bits(&s2));
    assert_eq!(s2.utime - s1.utime, P_US);
    let c = r.core.counters();
    assert_eq!(
        (c.answers_on_time, c.answers_late, c.states_published),
        (1, 0, 2)
    );
}

#[test]
fn late_answer_counts_late_keeps_the_last_command_and_is_applied_next_period() {
    let mut r = Rig::new(false);
    assert_eq!(r.answered_tick(1.0), torque(1.0));
    // state 2: no answer inside the window; the fresh previous command is applied
    let s2 = r.publish();
    assert_eq!(r.decide(), torque(1.0));
    assert_eq!(r.core.counters().answers_late, 1);
    // the answer to state 2 arrives after the window, before tick 3: drained in step 1
    let late_at = r.t_us + P_US - 50;
    r.ctrl_seq += 1;
    let m = r.command(CTRL, r.ctrl_seq, s2.seq, 2.0);
    assert!(r.core.on_command(&m, late_at).is_accepted());
    // ... it does not answer state 3, whose window stays open
    let s3 = r.publish();
    assert!(!r.core.answered());
    assert_eq!(
        r.decide(),
        torque(2.0),
        "the late answer is the latest command"
    );
    assert_eq!(r.core.counters().answers_late, 2);
    // an answer older than max_answer_lag (= watchdog_periods, 3 states) is refused
    for _ in 0..4 {
        r.publish();
    }
    assert_eq!(
        r.answer(s3.seq, ANSWER_AT_US, 3.0),
        Verdict::Rejected(Rejection::AnswerTooOld)
    );
    assert_eq!(r.core.supervisor().counters().rejected_stale, 1);
}

#[test]
fn watchdog_applies_the_hold_after_n_silent_periods() {
    let mut r = Rig::new(false);
    assert_eq!(r.answered_tick(1.0), torque(1.0));
    // arm2: watchdog_periods = 3, so 3000 µs; the command was received at 1300 µs and
    // tick k decides at k·1000 + 600 µs
    for k in 2..=3 {
        r.publish();
        assert_eq!(r.decide(), torque(1.0), "tick {k}: within N periods");
        assert_eq!(r.mode(), Mode::Active);
    }
    let s4 = r.publish();
    assert!(!safe_bits(&s4));
    let applied = r.decide();
    assert_eq!(r.mode(), Mode::SafeWatchdog);
    assert!(r.core.applied().faults & spine_drivers::faults::WATCHDOG != 0);
    // safe_mode = "hold": a PD torque towards the position at the trip, not the command
    match applied {
        Some(ActuatorCommand::Torque(t)) => assert!(t.iter().all(|x| x.abs() < 1e-9), "{t:?}"),
        other => panic!("expected the hold torque, got {other:?}"),
    }
    let s5 = r.publish();
    assert!(safe_bits(&s5));
    assert_eq!((s5.applied_seq, s5.applied_source_id), (0, 0));
    assert_eq!(r.core.supervisor().counters().watchdog_trips, 1);
    assert_eq!(r.core.counters().answers_late, 3);
    // a fresh answer leaves the watchdog at once
    assert!(r.answer(s5.seq, ANSWER_AT_US, 1.5).is_accepted());
    assert_eq!(r.decide(), torque(1.5));
    assert_eq!(r.mode(), Mode::Active);
}

#[test]
fn estop_latches_until_released_and_a_fresh_command_arrives() {
    let mut r = Rig::new(false);
    assert_eq!(r.answered_tick(1.0), torque(1.0));
    let s = r.publish();
    assert!(r.core.on_estop(true, r.t_us + 100));
    // commands still arrive on time, but none is applied while latched
    assert!(r.answer(s.seq, ANSWER_AT_US, 1.0).is_accepted());
    assert_ne!(r.decide(), torque(1.0));
    assert_eq!(r.mode(), Mode::SafeEstop);
    let s = r.publish();
    assert!(safe_bits(&s));
    // a release stamped before the assertion is ignored
    assert!(r.core.on_estop(false, r.t_us - P_US));
    // a real release: still safe until a fresh command is accepted
    assert!(!r.core.on_estop(false, r.t_us + 100));
    r.decide();
    assert_eq!(r.mode(), Mode::SafeEstop);
    assert!(r.core.applied().faults & spine_drivers::faults::ESTOP_AWAIT_COMMAND != 0);
    assert_eq!(r.answered_tick(2.0), torque(2.0));
    assert_eq!(r.mode(), Mode::Active);
    assert_eq!(r.core.supervisor().counters().estops, 1);
}

#[test]
fn second_live_source_is_a_conflict() {
    let mut r = Rig::new(false);
    assert_eq!(r.answered_tick(1.0), torque(1.0));
    let s = r.publish();
    let other = r.command(CTRL + 1, 1, s.seq, 9.0);
    assert_eq!(
        r.core.on_command(&other, r.t_us + 100),
        Verdict::Rejected(Rejection::Conflict)
    );
    assert!(!r.core.answered());
    // the first source's answer is refused too while the conflict is latched
    assert_eq!(
        r.answer(s.seq, ANSWER_AT_US, 1.0),
        Verdict::Rejected(Rejection::Conflict)
    );
    let applied = r.decide();
    assert_eq!(r.mode(), Mode::SafeConflict);
    assert_ne!(applied, torque(1.0));
    assert_ne!(applied, torque(9.0));
    let sup = r.core.supervisor().counters();
    assert_eq!((sup.conflicts, sup.rejected_conflict), (1, 2));
    assert!(safe_bits(&r.publish()));
}

#[test]
fn stale_sequence_numbers_are_refused_and_leave_the_window_open() {
    let mut r = Rig::new(false);
    assert_eq!(r.answered_tick(1.0), torque(1.0));
    let s = r.publish();
    // the same seq again, then an older one, each answering the new state
    for seq in [r.ctrl_seq, r.ctrl_seq - 1] {
        let m = r.command(CTRL, seq, s.seq, 7.0);
        assert_eq!(
            r.core.on_command(&m, r.t_us + ANSWER_AT_US),
            Verdict::Rejected(Rejection::Stale)
        );
    }
    assert!(!r.core.answered());
    assert_eq!(
        r.decide(),
        torque(1.0),
        "the stale values are never applied"
    );
    assert_eq!(r.core.counters().answers_late, 1);
    assert_eq!(r.core.supervisor().counters().rejected_stale, 2);
    assert!(r.core.applied().faults & spine_drivers::faults::LAST_REJECTED != 0);
}

#[test]
fn frozen_plant_is_not_written_before_the_first_command() {
    let mut r = Rig::new(true);
    for _ in 0..3 {
        r.publish();
        assert_eq!(r.decide(), None, "frozen in start-up");
    }
    assert_eq!(r.core.counters().stepped_periods, 0);
    assert_eq!(r.answered_tick(1.0), torque(1.0));
    // once unfrozen, the safe command is written too (the watchdog's hold)
    for _ in 0..4 {
        r.publish();
        assert!(r.decide().is_some());
    }
    assert_eq!(r.mode(), Mode::SafeWatchdog);
    assert_eq!(r.core.counters().stepped_periods, 5);
    // without the freeze, start-up writes the safe command from the first tick
    let mut r = Rig::new(false);
    r.publish();
    assert!(r.decide().is_some());
    assert_eq!(r.mode(), Mode::Startup);
}

#[test]
fn failed_reads_and_writes_are_counted_and_reset_the_echo() {
    let mut r = Rig::new(false);
    assert_eq!(r.answered_tick(1.0), torque(1.0));
    // only the driver's first backend error is reported (a later write failure is not)
    assert!(r.core.write_failed());
    assert!(!r.core.write_failed());
    for first in [true, false] {
        r.core.begin_tick();
        assert_eq!(r.core.read_failed(), first, "reported once per streak");
    }
    r.t_us = r.core.begin_tick();
    assert_eq!(r.core.read_ok(), 2, "the streak that ended");
    let s = r.core.state(&r.sample).clone();
    assert_eq!((s.seq, s.applied_seq, s.applied_source_id), (2, 0, 0));
    assert_eq!(
        s.utime,
        1_700_000_000_000_000 + 4 * P_US,
        "failed ticks count"
    );
    r.core.state_sent(false, r.t_us);
    r.core.encoder_sent(false);
    let c = r.core.counters();
    assert_eq!((c.backend_errors, c.publish_errors), (4, 2));
}

#[test]
fn encoder_message_is_modelled_from_the_sample_without_counters() {
    let mut r = Rig::new(false);
    r.publish();
    r.sample.position[0] = std::f64::consts::PI; // half a turn
    r.sample.position[1] = -std::f64::consts::TAU * 1e6; // far below zero
    let e = r.core.encoder(None, &r.sample).clone();
    assert_eq!((e.seq, e.counter_bits, e.num_channels), (1, 32, 2));
    assert_eq!(e.utime, r.core.state_msg.utime);
    assert_eq!(e.raw_count[0], i64::from(ENC_COUNTS_PER_REV / 2));
    let total = i64::from(e.wraps[1]) * (1 << 32) + e.raw_count[1];
    assert_eq!(total, -i64::from(ENC_COUNTS_PER_REV) * 1_000_000);
    assert_eq!(e.names, vec!["q1".to_string(), "q2".to_string()]);
}

#[test]
fn encoder_message_from_hardware_counts() {
    let ch = |joint: &str, running_count: i64, counter_bits: u32| EncoderReading {
        joint: joint.into(),
        running_count,
        counter_bits,
        counts_per_rev: 2000,
        gear_ratio: 26.0,
    };
    let mut e = encoder_t::default();
    // a shared 16-bit width: the register and its wraps
    fill_encoder_readings(&mut e, &[ch("x", 3 * 65536 + 5, 16), ch("y", -1, 16)], 7);
    assert_eq!(e.counter_bits, 16);
    assert_eq!(e.raw_count, vec![5, 65535]);
    assert_eq!(e.wraps, vec![3, -1]);
    assert_eq!(e.counts_per_rev, vec![2000, 2000]);
    // mixed widths: a 32-bit register for all
    let mut e = encoder_t::default();
    fill_encoder_readings(&mut e, &[ch("x", -70_000, 16), ch("t", 1 << 33, 32)], 7);
    assert_eq!(e.counter_bits, 32);
    for (i, want) in [-70_000i64, 1 << 33].iter().enumerate() {
        assert_eq!(i64::from(e.wraps[i]) * (1 << 32) + e.raw_count[i], *want);
    }
}

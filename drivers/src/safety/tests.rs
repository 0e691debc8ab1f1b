//! Unit tests of the supervisor: one behaviour per test, through the public API only.

use std::collections::BTreeMap;

use spine_sim::{ActuatorCommand, JointSample};

use super::*;

const SESSION: i64 = 4242;
const P: i64 = 1000;
const N: u32 = 5;
const TIMEOUT: i64 = P * N as i64;

fn cfg(safe: SafeMode) -> SafetyConfig {
    SafetyConfig {
        period_us: P,
        watchdog_periods: N,
        safe_mode: safe,
        effort_limit: vec![10.0, 5.0],
        velocity_limit: vec![2.0, 3.0],
        position_min: vec![-1.0, -2.0],
        position_max: vec![1.0, 2.0],
        accept_sources: None,
        conflict_latch_us: 20_000,
        max_answer_lag: None,
        acceleration_limit: Some(vec![4.0, 4.0]),
        velocity_command_limit: None,
        k4_max: Some(vec![2.0, 2.0]),
        hold_kp: Some(vec![100.0, 50.0]),
        hold_kd: Some(vec![10.0, 5.0]),
    }
}

const DIMS: Dims = Dims {
    actuators: 2,
    joints: 2,
};

/// A driver loop in miniature: a clock, published state seqs, per-source command seqs.
struct H {
    sup: Supervisor,
    now: i64,
    state_seq: i64,
    seqs: BTreeMap<i64, i64>,
    state: JointSample,
}

impl H {
    fn with(c: SafetyConfig) -> Self {
        Self {
            sup: Supervisor::new(c, DIMS, SESSION).unwrap(),
            now: 1_000_000,
            state_seq: 100,
            seqs: BTreeMap::new(),
            state: JointSample {
                names: vec!["a".into(), "b".into()],
                position: vec![0.0, 0.0],
                velocity: vec![0.0, 0.0],
                acceleration: vec![],
                effort: vec![],
            },
        }
    }
    fn new() -> Self {
        Self::with(cfg(SafeMode::ZeroTorque))
    }
    /// Publish the next state (what the driver does right after reading).
    fn publish(&mut self) {
        self.state_seq += 1;
        self.sup.on_state_published(self.state_seq, self.now);
    }
    /// A well-formed torque command from `source` answering the newest state.
    fn cmd(&mut self, source: i64, values: Vec<f64>) -> IncomingCommand {
        let seq = self.seqs.entry(source).or_insert(0);
        *seq += 1;
        IncomingCommand {
            source_id: source,
            seq: *seq,
            utime_us: 0,
            answers_state_seq: self.state_seq,
            session_id: SESSION,
            mode: CommandMode::Torque,
            values,
            k4: vec![],
            qdd_ref: vec![],
        }
    }
    fn send(&mut self, c: &IncomingCommand) -> Verdict {
        self.sup.on_command(c, self.now)
    }
    fn torque(&mut self, source: i64, values: Vec<f64>) -> Verdict {
        let c = self.cmd(source, values);
        self.send(&c)
    }
    fn tick(&mut self) -> Applied {
        let s = self.state.clone();
        self.sup.tick(self.now, &s)
    }
    /// One period with no command.
    fn idle(&mut self) -> Applied {
        self.now += P;
        self.publish();
        self.tick()
    }
    /// One period in which `source` sends `values`.
    fn step(&mut self, source: i64, values: Vec<f64>) -> (Verdict, Applied) {
        self.now += P;
        self.publish();
        let v = self.torque(source, values);
        (v, self.tick())
    }
    /// Run until active with source 1.
    fn activate(&mut self) {
        self.publish();
        let (v, a) = self.step(1, vec![1.0, 1.0]);
        assert!(v.is_accepted(), "{v:?}");
        assert_eq!(a.mode, Mode::Active);
    }
}

fn torque(a: &Applied) -> Vec<f64> {
    match &a.command {
        ActuatorCommand::Torque(t) => t.clone(),
        other => panic!("expected a torque command, got {other:?}"),
    }
}

// ---------------------------------------------------------------- start-up guard

#[test]
fn startup_is_safe_until_the_first_valid_command() {
    let mut h = H::new();
    let a = h.tick();
    assert_eq!(a.mode, Mode::Startup);
    assert_eq!(a.command, ActuatorCommand::Disabled);
    assert_ne!(a.faults & faults::STARTUP, 0);
    for _ in 0..3 {
        assert_eq!(h.idle().mode, Mode::Startup);
    }
    let (v, a) = h.step(1, vec![2.0, -1.0]);
    assert!(v.is_accepted());
    assert_eq!(a.mode, Mode::Active);
    assert_eq!(a.command, ActuatorCommand::Torque(vec![2.0, -1.0]));
    assert_eq!(a.faults & faults::STARTUP, 0);
    assert_eq!((a.source_id, a.seq), (Some(1), Some(1)));
}

#[test]
fn commands_before_the_first_state_are_rejected() {
    let mut h = H::new();
    let c = h.cmd(1, vec![1.0, 1.0]);
    assert_eq!(h.send(&c), Verdict::Rejected(Rejection::BeforeFirstState));
    // Received before the first state, processed after it was published: still rejected.
    let early = h.now;
    h.now += 10;
    h.publish();
    let c = h.cmd(1, vec![1.0, 1.0]);
    assert_eq!(
        h.sup.on_command(&c, early),
        Verdict::Rejected(Rejection::BeforeFirstState)
    );
    assert_eq!(h.sup.counters().rejected_startup, 2);
    assert_eq!(h.tick().mode, Mode::Startup);
}

#[test]
fn commands_from_an_earlier_run_are_rejected() {
    let mut h = H::new();
    h.publish();
    let mut old = h.cmd(1, vec![1.0, 1.0]);
    old.session_id = SESSION + 1;
    assert_eq!(h.send(&old), Verdict::Rejected(Rejection::WrongSession));
    let mut zero = h.cmd(1, vec![1.0, 1.0]);
    zero.session_id = 0;
    assert_eq!(h.send(&zero), Verdict::Rejected(Rejection::WrongSession));
    // Right session, but answering states never published in this run (before the first,
    // or not yet published).
    let mut before = h.cmd(1, vec![1.0, 1.0]);
    before.answers_state_seq = h.state_seq - 1;
    assert_eq!(
        h.send(&before),
        Verdict::Rejected(Rejection::UnpublishedState)
    );
    let mut future = h.cmd(1, vec![1.0, 1.0]);
    future.answers_state_seq = h.state_seq + 1;
    assert_eq!(
        h.send(&future),
        Verdict::Rejected(Rejection::UnpublishedState)
    );
    assert_eq!(h.sup.counters().rejected_startup, 4);
    assert_eq!(h.sup.counters().accepted, 0);
    let a = h.tick();
    assert_eq!(a.mode, Mode::Startup);
    assert_ne!(a.faults & faults::LAST_REJECTED, 0);
    assert!(h.torque(1, vec![0.5, 0.5]).is_accepted());
    assert_eq!(h.tick().mode, Mode::Active);
}

#[test]
fn session_zero_and_bad_configs_are_refused() {
    assert!(Supervisor::new(cfg(SafeMode::ZeroTorque), DIMS, 0).is_err());
    let mut c = cfg(SafeMode::ZeroTorque);
    c.effort_limit = vec![1.0];
    assert!(Supervisor::new(c, DIMS, SESSION).is_err());
}

// ---------------------------------------------------------------- watchdog

#[test]
fn watchdog_uses_local_receipt_time_and_recovers() {
    let mut h = H::new();
    h.activate();
    let t0 = h.now;
    // The sender's own stamp says "far future": irrelevant.
    let mut c = h.cmd(1, vec![1.0, 1.0]);
    c.utime_us = i64::MAX;
    assert!(h.send(&c).is_accepted());
    let mut safe_at = None;
    for _ in 0..(2 * N) {
        let a = h.idle();
        if a.mode != Mode::Active {
            assert_eq!(a.mode, Mode::SafeWatchdog);
            assert_eq!(a.command, ActuatorCommand::Disabled);
            assert_ne!(a.faults & faults::WATCHDOG, 0);
            safe_at.get_or_insert(h.now);
        } else {
            assert!(safe_at.is_none(), "no recovery without a command");
        }
    }
    let safe_at = safe_at.expect("watchdog never tripped");
    assert!(safe_at - t0 > TIMEOUT && safe_at - t0 <= TIMEOUT + P);
    assert_eq!(h.sup.counters().watchdog_trips, 1);
    let st = h.sup.status();
    assert_eq!(st.last_command_age_us, Some(h.now - t0));
    // Fresh commands bring it back.
    let (v, a) = h.step(1, vec![3.0, 0.0]);
    assert!(v.is_accepted());
    assert_eq!(a.mode, Mode::Active);
    assert_eq!(a.faults & faults::WATCHDOG, 0);
    assert_eq!(torque(&a), vec![3.0, 0.0]);
}

#[test]
fn safe_within_n_periods_plus_one_tick_for_every_phase_and_n() {
    for n in [1u32, 2, 3, 7, 20] {
        for phase in [0, 1, P / 3, P / 2, P - 1] {
            let mut c = cfg(SafeMode::ZeroTorque);
            c.watchdog_periods = n;
            let mut h = H::with(c);
            h.publish();
            // Command received at an arbitrary point within the period.
            h.now += phase;
            let recv = h.now;
            assert!(h.torque(1, vec![1.0, 1.0]).is_accepted());
            h.now = recv - phase; // back to the tick grid (recv ≥ this tick)
            let mut first_safe = None;
            for k in 0..(n as i64 + 3) {
                let a = h.tick();
                if h.now >= recv && k > 0 && a.mode != Mode::Active {
                    first_safe = Some(h.now);
                    break;
                }
                h.now += P;
            }
            let t = first_safe.expect("never went safe");
            let limit = i64::from(n) * P;
            assert!(
                t - recv > limit,
                "n={n} phase={phase}: safe too early ({})",
                t - recv
            );
            assert!(
                t - recv <= limit + P,
                "n={n} phase={phase}: safe after {} µs > N periods + 1 tick",
                t - recv
            );
        }
    }
}

// ---------------------------------------------------------------- effort clamp

#[test]
fn effort_is_clamped_and_counted() {
    let mut h = H::new();
    h.activate();
    let (v, a) = h.step(1, vec![25.0, -7.5]);
    assert_eq!(
        v,
        Verdict::Accepted {
            clamped: true,
            restart: false
        }
    );
    assert_eq!(torque(&a), vec![10.0, -5.0]);
    assert_ne!(a.faults & faults::EFFORT_CLAMPED, 0);
    assert_eq!(h.sup.counters().clamped, 1);
    let (_, a) = h.step(1, vec![9.0, -4.0]);
    assert_eq!(torque(&a), vec![9.0, -4.0]);
    assert_eq!(a.faults & faults::EFFORT_CLAMPED, 0);
    assert_eq!(h.sup.counters().clamped, 1);
}

#[test]
fn accel_loop_is_clamped_and_negative_k4_rejected() {
    let mut h = H::new();
    h.activate();
    h.now += P;
    h.publish();
    let mut c = h.cmd(1, vec![12.0, 1.0]);
    c.mode = CommandMode::AccelLoop;
    c.k4 = vec![3.0, 1.0];
    c.qdd_ref = vec![-9.0, 2.0];
    assert!(h.send(&c).is_accepted());
    let a = h.tick();
    assert_eq!(
        a.command,
        ActuatorCommand::AccelLoop {
            u0_nm: vec![10.0, 1.0],
            k4: vec![2.0, 1.0],
            qdd_ref: vec![-4.0, 2.0],
        }
    );
    let mut neg = h.cmd(1, vec![1.0, 1.0]);
    neg.mode = CommandMode::AccelLoop;
    neg.k4 = vec![-0.1, 1.0];
    neg.qdd_ref = vec![0.0, 0.0];
    assert_eq!(h.send(&neg), Verdict::Rejected(Rejection::OutOfRange));
    assert_eq!(h.sup.counters().rejected_range, 1);
}

#[test]
fn modes_without_configured_limits_or_unknown_are_rejected() {
    let mut h = H::new();
    h.activate();
    for mode in [
        CommandMode::Current,
        CommandMode::Voltage,
        CommandMode::Unknown(42),
        CommandMode::Velocity, // no velocity_command_limit in this config
    ] {
        let mut c = h.cmd(1, vec![0.1, 0.1]);
        c.mode = mode;
        assert_eq!(
            h.send(&c),
            Verdict::Rejected(Rejection::UnsupportedMode),
            "{mode:?}"
        );
    }
    assert_eq!(h.sup.counters().rejected_mode, 4);
    // With the limit configured, velocity mode is accepted and clamped.
    let mut c = cfg(SafeMode::ZeroTorque);
    c.velocity_command_limit = Some(vec![0.5, 0.5]);
    let mut h = H::with(c);
    h.publish();
    let mut v = h.cmd(1, vec![2.0, -0.1]);
    v.mode = CommandMode::Velocity;
    assert!(h.send(&v).is_accepted());
    assert_eq!(h.tick().command, ActuatorCommand::Velocity(vec![0.5, -0.1]));
    // Acceleration mode.
    let mut acc = h.cmd(1, vec![-100.0, 1.0]);
    acc.mode = CommandMode::Acceleration;
    assert!(h.send(&acc).is_accepted());
    assert_eq!(
        h.tick().command,
        ActuatorCommand::Acceleration(vec![-4.0, 1.0])
    );
    // Disabled mode with no values is valid and applies zero torque while Active.
    let mut off = h.cmd(1, vec![]);
    off.mode = CommandMode::Disabled;
    assert!(h.send(&off).is_accepted());
    let a = h.tick();
    assert_eq!(
        (a.mode, a.command),
        (Mode::Active, ActuatorCommand::Disabled)
    );
}

// ---------------------------------------------------------------- NaN / Inf

#[test]
fn non_finite_commands_are_dropped_and_do_not_feed_the_watchdog() {
    let mut h = H::new();
    h.activate();
    let t_good = h.now;
    let mut safe_at = None;
    for k in 0..(3 * N as usize) {
        h.now += P;
        h.publish();
        let mut c = h.cmd(1, vec![1.0, 1.0]);
        match k % 3 {
            0 => c.values[1] = f64::NAN,
            1 => {
                c.mode = CommandMode::AccelLoop;
                c.k4 = vec![1.0, f64::INFINITY];
                c.qdd_ref = vec![0.0, 0.0];
            }
            _ => {
                c.mode = CommandMode::AccelLoop;
                c.k4 = vec![1.0, 1.0];
                c.qdd_ref = vec![f64::NEG_INFINITY, 0.0];
            }
        }
        assert_eq!(h.send(&c), Verdict::Rejected(Rejection::NonFinite));
        let a = h.tick();
        if a.mode == Mode::Active {
            // Still the last good command, never the bad one.
            assert_eq!(torque(&a), vec![1.0, 1.0]);
        } else {
            safe_at.get_or_insert(h.now);
            assert_eq!(a.command, ActuatorCommand::Disabled);
        }
    }
    let t = safe_at.expect("watchdog must trip while only bad commands arrive");
    assert!(t - t_good > TIMEOUT && t - t_good <= TIMEOUT + P);
    assert_eq!(h.sup.counters().rejected_nan, 3 * u64::from(N));
    assert_eq!(h.sup.counters().accepted, 1);
}

// ---------------------------------------------------------------- e-stop

#[test]
fn estop_latches_until_release_and_a_fresh_command() {
    let mut h = H::new();
    h.activate();
    assert!(h.sup.on_estop(true, h.now));
    // Commands keep coming and are valid, but nothing is applied.
    for _ in 0..3 {
        let (v, a) = h.step(1, vec![1.0, 1.0]);
        assert!(v.is_accepted());
        assert_eq!(a.mode, Mode::SafeEstop);
        assert_eq!(a.command, ActuatorCommand::Disabled);
        assert_ne!(a.faults & faults::ESTOP_LATCHED, 0);
    }
    // A repeated assertion is the same e-stop.
    h.sup.on_estop(true, h.now);
    assert_eq!(h.sup.counters().estops, 1);
    // Release alone is not enough: the command stored before it is not applied.
    assert!(!h.sup.on_estop(false, h.now));
    let a = h.tick();
    assert_eq!(a.mode, Mode::SafeEstop);
    assert_ne!(a.faults & faults::ESTOP_AWAIT_COMMAND, 0);
    assert_eq!(a.faults & faults::ESTOP_LATCHED, 0);
    let a = h.idle();
    assert_eq!(a.mode, Mode::SafeEstop);
    // A fresh command after the release: active again.
    let (_, a) = h.step(1, vec![2.0, 2.0]);
    assert_eq!(a.mode, Mode::Active);
    assert_eq!(torque(&a), vec![2.0, 2.0]);
    assert_eq!(
        a.faults & (faults::ESTOP_AWAIT_COMMAND | faults::ESTOP_LATCHED),
        0
    );
    // A release with nothing latched does nothing; a second e-stop counts.
    assert!(!h.sup.on_estop(false, h.now));
    assert_eq!(h.step(1, vec![2.0, 2.0]).1.mode, Mode::Active);
    h.sup.on_estop(true, h.now);
    assert_eq!(h.sup.counters().estops, 2);
    assert_eq!(h.tick().mode, Mode::SafeEstop);
}

#[test]
fn estop_release_older_than_the_assertion_is_ignored() {
    let mut h = H::new();
    h.activate();
    h.sup.on_estop(true, h.now);
    assert!(
        h.sup.on_estop(false, h.now - 1),
        "stale release must not clear it"
    );
    assert!(!h.sup.on_estop(false, h.now));
}

#[test]
fn estop_beats_the_watchdog_and_startup() {
    let mut h = H::new();
    h.sup.on_estop(true, h.now);
    h.publish();
    let (v, a) = h.step(1, vec![1.0, 1.0]);
    assert!(v.is_accepted());
    assert_eq!(a.mode, Mode::SafeEstop);
}

// ---------------------------------------------------------------- sequence numbers

#[test]
fn stale_and_out_of_order_seqs_are_dropped_per_source() {
    let mut h = H::new();
    h.activate();
    let c5 = {
        h.seqs.insert(1, 4);
        h.cmd(1, vec![5.0, 0.0])
    };
    assert!(h.send(&c5).is_accepted());
    // Duplicate and older packets from the same source.
    let mut dup = c5.clone();
    dup.values = vec![-9.0, -9.0];
    assert_eq!(h.send(&dup), Verdict::Rejected(Rejection::Stale));
    let mut older = c5.clone();
    older.seq = 3;
    assert_eq!(h.send(&older), Verdict::Rejected(Rejection::Stale));
    assert_eq!(h.sup.counters().rejected_stale, 2);
    let a = h.tick();
    assert_eq!(torque(&a), vec![5.0, 0.0]);
    assert_eq!(a.seq, Some(5));
}

#[test]
fn a_restarted_source_is_accepted_after_a_silence() {
    let mut h = H::new();
    h.activate();
    h.seqs.insert(1, 1000);
    let (v, _) = h.step(1, vec![1.0, 1.0]);
    assert!(v.is_accepted());
    // The controller restarts: seq back to 1, but within the watchdog window → stale.
    h.seqs.insert(1, 0);
    let (v, _) = h.step(1, vec![1.0, 1.0]);
    assert_eq!(v, Verdict::Rejected(Rejection::Stale));
    // After a silence longer than the watchdog, the same seq is taken as a restart.
    for _ in 0..=N {
        h.idle();
    }
    h.seqs.insert(1, 0);
    let (v, a) = h.step(1, vec![0.5, 0.5]);
    assert_eq!(
        v,
        Verdict::Accepted {
            clamped: false,
            restart: true
        }
    );
    assert_eq!(a.mode, Mode::Active);
    assert_eq!(h.sup.counters().source_restarts, 1);
}

#[test]
fn commands_answering_old_states_are_stale() {
    let mut h = H::new();
    h.activate();
    let mut c = h.cmd(1, vec![1.0, 1.0]);
    for _ in 0..=N {
        h.now += P / 10;
        h.publish();
    }
    // N + 1 states newer than the one answered: too old (default lag = N).
    assert_eq!(h.send(&c), Verdict::Rejected(Rejection::AnswerTooOld));
    c.answers_state_seq += 1;
    c.seq += 1;
    assert!(h.send(&c).is_accepted());
    assert_eq!(h.sup.counters().rejected_stale, 1);
}

// ---------------------------------------------------------------- dimensions

#[test]
fn wrong_dimensions_are_rejected() {
    let mut h = H::new();
    h.activate();
    type Mutation = Box<dyn Fn(&mut IncomingCommand)>;
    let bad: Vec<Mutation> = vec![
        Box::new(|c| c.values = vec![1.0]),
        Box::new(|c| c.values = vec![1.0, 2.0, 3.0]),
        Box::new(|c| c.values = vec![]),
        Box::new(|c| c.k4 = vec![1.0]),
        Box::new(|c| {
            c.mode = CommandMode::AccelLoop;
            c.k4 = vec![1.0, 1.0];
            c.qdd_ref = vec![];
        }),
        Box::new(|c| {
            c.mode = CommandMode::Disabled;
            c.values = vec![0.0];
        }),
    ];
    for (i, mutate) in bad.iter().enumerate() {
        let mut c = h.cmd(1, vec![1.0, 1.0]);
        mutate(&mut c);
        assert_eq!(
            h.send(&c),
            Verdict::Rejected(Rejection::Dimension),
            "case {i}"
        );
    }
    assert_eq!(h.sup.counters().rejected_dim, bad.len() as u64);
    // Torque mode with n-length (zero) inner-loop terms is fine: they are ignored.
    let mut ok = h.cmd(1, vec![1.0, 1.0]);
    ok.k4 = vec![0.0, 0.0];
    ok.qdd_ref = vec![0.0, 0.0];
    assert!(h.send(&ok).is_accepted());
}

// ---------------------------------------------------------------- conflict

#[test]
fn a_second_source_is_a_conflict_not_a_mix() {
    let mut c = cfg(SafeMode::ZeroTorque);
    c.conflict_latch_us = 10 * P;
    let mut h = H::with(c);
    h.activate();
    // A stray controller starts; both keep sending for a while.
    let mut saw_stray = false;
    for _ in 0..30 {
        h.now += P;
        h.publish();
        h.torque(1, vec![1.0, 1.0]);
        let v = h.torque(2, vec![-3.0, -3.0]);
        assert_eq!(v, Verdict::Rejected(Rejection::Conflict));
        let a = h.tick();
        assert_eq!(a.mode, Mode::SafeConflict);
        assert_eq!(a.command, ActuatorCommand::Disabled);
        assert_ne!(a.faults & faults::CONFLICT, 0);
        saw_stray |= a.source_id == Some(2);
    }
    assert!(!saw_stray);
    assert_eq!(h.sup.counters().conflicts, 1, "one episode");
    assert!(h.sup.counters().rejected_conflict >= 59);
    // The stray stops. The conflict holds for the latch time after its last command
    // (and at least until its seq history ages out of the watchdog window)...
    let stray_last = h.now;
    let mut active_at = None;
    for _ in 0..40 {
        let (_, a) = h.step(1, vec![1.0, 1.0]);
        if a.mode == Mode::Active {
            active_at = Some(h.now);
            assert_eq!(a.source_id, Some(1));
            break;
        }
        assert_eq!(a.mode, Mode::SafeConflict);
    }
    // The stray counts as live for one watchdog window after its last command; the
    // latch then runs for conflict_latch_us.
    let t = active_at.expect("never recovered from the conflict");
    let expect = TIMEOUT + 10 * P;
    assert!(
        t - stray_last >= expect - P,
        "recovered after {} µs",
        t - stray_last
    );
    assert!(
        t - stray_last <= expect + P,
        "recovered after {} µs",
        t - stray_last
    );
}

#[test]
fn sources_taking_turns_after_the_watchdog_are_not_a_conflict() {
    let mut h = H::new();
    h.activate();
    for _ in 0..=N {
        h.idle();
    }
    let (v, a) = h.step(2, vec![0.2, 0.2]);
    assert!(v.is_accepted());
    assert_eq!(a.mode, Mode::Active);
    assert_eq!(a.source_id, Some(2));
    assert_eq!(h.sup.counters().conflicts, 0);
}

#[test]
fn conflict_stays_until_a_fresh_command_after_the_latch() {
    let mut c = cfg(SafeMode::ZeroTorque);
    c.conflict_latch_us = 0;
    let mut h = H::with(c);
    h.activate();
    h.now += P;
    h.publish();
    assert_eq!(
        h.torque(2, vec![0.0, 0.0]),
        Verdict::Rejected(Rejection::Conflict)
    );
    // Latch of 0 µs, but no fresh command yet: still in conflict.
    for _ in 0..=N {
        assert_eq!(h.idle().mode, Mode::SafeConflict);
    }
    let (v, a) = h.step(1, vec![0.1, 0.1]);
    assert!(v.is_accepted());
    assert_eq!(a.mode, Mode::Active);
}

#[test]
fn non_whitelisted_sources_are_rejected_and_cannot_cause_conflicts() {
    let mut c = cfg(SafeMode::ZeroTorque);
    c.accept_sources = Some(vec![1]);
    let mut h = H::with(c);
    h.activate();
    for _ in 0..5 {
        h.now += P;
        h.publish();
        assert!(h.torque(1, vec![1.0, 1.0]).is_accepted());
        assert_eq!(
            h.torque(9, vec![5.0, 5.0]),
            Verdict::Rejected(Rejection::SourceNotAccepted)
        );
        let a = h.tick();
        assert_eq!(a.mode, Mode::Active);
        assert_eq!(torque(&a), vec![1.0, 1.0]);
    }
    assert_eq!(h.sup.counters().rejected_source, 5);
    assert_eq!(h.sup.counters().conflicts, 0);
}

// ---------------------------------------------------------------- limits

#[test]
fn velocity_limit_trips_and_latches_until_back_inside_and_a_fresh_command() {
    let mut h = H::new();
    h.activate();
    h.state.velocity = vec![0.0, 3.5];
    let (v, a) = h.step(1, vec![1.0, 1.0]);
    assert!(v.is_accepted());
    assert_eq!(a.mode, Mode::SafeLimit);
    assert_eq!(a.command, ActuatorCommand::Disabled);
    assert_ne!(a.faults & faults::VELOCITY_LIMIT, 0);
    assert_ne!(a.faults & faults::LIMIT_LATCHED, 0);
    // Commands while still out of limits do not clear it.
    assert_eq!(h.step(1, vec![1.0, 1.0]).1.mode, Mode::SafeLimit);
    // Back inside: still latched (the stored command predates the return) ...
    h.state.velocity = vec![0.0, 0.5];
    let a = h.idle();
    assert_eq!(a.mode, Mode::SafeLimit);
    assert_eq!(a.faults & faults::VELOCITY_LIMIT, 0);
    assert_ne!(a.faults & faults::LIMIT_LATCHED, 0);
    // ... until a fresh command.
    let (_, a) = h.step(1, vec![0.3, 0.3]);
    assert_eq!(a.mode, Mode::Active);
    assert_eq!(a.faults & faults::LIMIT_LATCHED, 0);
    assert_eq!(h.sup.counters().limit_trips, 1);
}

#[test]
fn position_window_and_invalid_state_trip_the_limit() {
    let mut h = H::new();
    h.activate();
    h.state.position = vec![1.01, 0.0];
    let a = h.step(1, vec![1.0, 1.0]).1;
    assert_eq!(a.mode, Mode::SafeLimit);
    assert_ne!(a.faults & faults::POSITION_LIMIT, 0);
    h.state.position = vec![0.0, 0.0];
    h.idle();
    assert_eq!(h.step(1, vec![1.0, 1.0]).1.mode, Mode::Active);
    // NaN in the measured state.
    h.state.velocity = vec![f64::NAN, 0.0];
    let a = h.step(1, vec![1.0, 1.0]).1;
    assert_eq!(a.mode, Mode::SafeLimit);
    assert_ne!(a.faults & faults::STATE_INVALID, 0);
    // Wrong state dimension.
    h.state.velocity = vec![0.0];
    let a = h.step(1, vec![1.0, 1.0]).1;
    assert_ne!(a.faults & faults::STATE_INVALID, 0);
    assert_eq!(h.sup.counters().limit_trips, 2);
}

// ---------------------------------------------------------------- hold mode

#[test]
fn hold_mode_holds_the_latched_position_within_effort() {
    let mut h = H::with(cfg(SafeMode::Hold));
    h.state.position = vec![0.2, -0.4];
    h.publish();
    // Start-up: holds where it is.
    let a = h.tick();
    assert_eq!(a.mode, Mode::Startup);
    assert_eq!(torque(&a), vec![0.0, 0.0]);
    // It drifts and moves: PD back to (0.2, −0.4), clamped to (10, 5) N·m.
    h.state.position = vec![0.25, -0.45];
    h.state.velocity = vec![0.1, -0.2];
    let a = h.idle();
    let expect = [
        (100.0 * (0.2 - 0.25) - 10.0 * 0.1_f64).clamp(-10.0, 10.0),
        (50.0 * (-0.4 + 0.45) - 5.0 * -0.2_f64).clamp(-5.0, 5.0),
    ];
    let got = torque(&a);
    for j in 0..2 {
        assert!((got[j] - expect[j]).abs() < 1e-12, "{got:?} vs {expect:?}");
    }
    h.state.position = vec![0.9, 1.9];
    h.state.velocity = vec![0.0, 0.0];
    let got = torque(&h.idle());
    assert_eq!(got, vec![-10.0, -5.0], "saturated at the effort limits");
    // Going active releases the hold; the next safe episode latches anew.
    h.step(1, vec![0.0, 0.0]);
    for _ in 0..=N {
        h.idle();
    }
    assert_eq!(torque(&h.idle()), vec![0.0, 0.0]);
}

#[test]
fn hold_target_is_clamped_into_the_window_and_invalid_state_gives_zero_torque() {
    let mut h = H::with(cfg(SafeMode::Hold));
    h.state.position = vec![1.5, 0.0]; // outside [−1, 1]
    h.publish();
    let a = h.tick();
    assert_eq!(a.mode, Mode::SafeLimit);
    let t = torque(&a);
    assert!(t[0] < 0.0, "pulls back into the window: {t:?}");
    h.state.position = vec![f64::NAN, 0.0];
    assert_eq!(h.idle().command, ActuatorCommand::Disabled);
}

// ---------------------------------------------------------------- disable

#[test]
fn disable_gives_zero_torque_and_enable_needs_a_fresh_command() {
    let mut h = H::with(cfg(SafeMode::Hold));
    h.activate();
    h.sup.disable();
    let (v, a) = h.step(1, vec![1.0, 1.0]);
    assert!(v.is_accepted());
    assert_eq!(a.mode, Mode::Disabled);
    assert_eq!(
        a.command,
        ActuatorCommand::Disabled,
        "disabled is zero torque, not hold"
    );
    assert_ne!(a.faults & faults::DISABLED, 0);
    h.sup.enable();
    assert_eq!(h.tick().mode, Mode::Disabled);
    assert_eq!(h.step(1, vec![1.0, 1.0]).1.mode, Mode::Active);
}

// ---------------------------------------------------------------- status

#[test]
fn status_reports_mode_bits_counters_and_names() {
    let mut h = H::new();
    h.activate();
    h.torque(1, vec![f64::NAN, 0.0]);
    h.tick();
    let st = h.sup.status();
    assert_eq!(st.mode, Mode::Active);
    assert_eq!(st.session_id, SESSION);
    assert_eq!(st.active_source, Some(1));
    assert_eq!(st.last_state_seq, Some(h.state_seq));
    assert_eq!(st.counters.rejected_nan, 1);
    assert_ne!(st.faults & faults::LAST_REJECTED, 0);
    assert!(st.reason().contains("LAST_REJECTED"));
    let named = st.counters.named();
    assert!(named.contains(&("accepted", st.counters.accepted)));
    assert!(named.contains(&("rejected_nan", 1)));
    // Bits are distinct single bits and names cover them all.
    let mut all = 0u32;
    for (bit, _) in faults::ALL {
        assert_eq!(bit.count_ones(), 1);
        assert_eq!(all & bit, 0);
        all |= bit;
    }
    assert_eq!(faults::names(all).len(), faults::ALL.len());
    assert!(all < 1 << 31, "fits status_t.faults (int32)");
    let codes: std::collections::BTreeSet<i32> = [
        Mode::Startup,
        Mode::Active,
        Mode::SafeWatchdog,
        Mode::SafeEstop,
        Mode::SafeLimit,
        Mode::SafeConflict,
        Mode::Disabled,
    ]
    .iter()
    .map(|m| m.code())
    .collect();
    assert_eq!(codes.len(), 7);
}

//! Property tests of the supervisor: for ANY sequence of (possibly garbage, NaN,
//! out-of-order, multi-source, wrong-session) commands, e-stops and ticks, the applied
//! command is always finite and within the limits, it is the safe command whenever the
//! latest accepted command is older than N periods, and when Active it is exactly the
//! latest accepted command.

use std::collections::BTreeMap;

use proptest::prelude::*;
use spine_drivers::safety::{
    CommandMode, Dims, IncomingCommand, Mode, SafeMode, SafetyConfig, Supervisor, Verdict,
};
use spine_sim::{ActuatorCommand, JointSample};

const SESSION: i64 = 77;
const P: i64 = 1000;
const N: u32 = 4;
const DIMS: Dims = Dims {
    actuators: 2,
    joints: 2,
};

fn cfg(safe_mode: SafeMode, whitelist: bool) -> SafetyConfig {
    SafetyConfig {
        period_us: P,
        watchdog_periods: N,
        safe_mode,
        effort_limit: vec![10.0, 5.0],
        velocity_limit: vec![2.0, 3.0],
        position_min: vec![-1.0, -2.0],
        position_max: vec![1.0, 2.0],
        accept_sources: whitelist.then(|| vec![1, 2]),
        conflict_latch_us: 3 * P,
        max_answer_lag: None,
        acceleration_limit: Some(vec![4.0, 4.0]),
        velocity_command_limit: Some(vec![1.5, 1.5]),
        k4_max: Some(vec![2.0, 2.0]),
        hold_kp: Some(vec![100.0, 50.0]),
        hold_kd: Some(vec![10.0, 5.0]),
    }
}

#[derive(Clone, Debug)]
enum Op {
    Cmd {
        dt_us: i64,
        source: i64,
        seq_delta: i64,
        session_ok: bool,
        answer_back: i64,
        mode: i32,
        values: Vec<f64>,
        k4: Vec<f64>,
        qdd_ref: Vec<f64>,
    },
    Tick {
        dt_us: i64,
        position: Vec<f64>,
        velocity: Vec<f64>,
    },
    Estop {
        dt_us: i64,
        assert: bool,
    },
}

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        10 => -30.0..30.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => any::<f64>(),
    ]
}

fn values() -> impl Strategy<Value = Vec<f64>> {
    prop_oneof![
        10 => prop::collection::vec(value(), 2),
        1 => prop::collection::vec(value(), 0..4),
    ]
}

fn state_value(limit: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        20 => -0.9 * limit..0.9 * limit,
        1 => Just(1.5 * limit),
        1 => Just(f64::NAN),
    ]
}

fn op() -> impl Strategy<Value = Op> {
    let cmd = (
        0..1500i64,
        prop_oneof![8 => Just(1i64), 2 => Just(2i64), 1 => any::<i64>()],
        prop_oneof![8 => 1..3i64, 2 => -3..1i64],
        prop::bool::weighted(0.95),
        prop_oneof![8 => 0..2i64, 1 => -2..12i64],
        prop_oneof![8 => Just(1i32), 1 => Just(0), 1 => Just(4), 1 => Just(5), 2 => Just(6), 1 => -2..10i32],
        values(),
        values(),
        values(),
    )
        .prop_map(
            |(dt_us, source, seq_delta, session_ok, answer_back, mode, values, k4, qdd_ref)| {
                Op::Cmd {
                    dt_us,
                    source,
                    seq_delta,
                    session_ok,
                    answer_back,
                    mode,
                    values,
                    k4,
                    qdd_ref,
                }
            },
        );
    let tick = (
        prop_oneof![8 => Just(P), 2 => 0..4 * P],
        prop::collection::vec(state_value(1.0), 2),
        prop::collection::vec(state_value(2.0), 2),
    )
        .prop_map(|(dt_us, position, velocity)| Op::Tick {
            dt_us,
            position,
            velocity,
        });
    let estop = (0..500i64, prop::bool::weighted(0.3))
        .prop_map(|(dt_us, assert)| Op::Estop { dt_us, assert });
    prop_oneof![6 => cmd, 6 => tick, 1 => estop]
}

fn within(v: &[f64], limit: &[f64]) -> bool {
    v.len() == limit.len()
        && v.iter()
            .zip(limit)
            .all(|(x, l)| x.is_finite() && x.abs() <= *l)
}

/// Finite, right-sized and within the configured limits.
fn bounded(cmd: &ActuatorCommand, c: &SafetyConfig) -> bool {
    let opt = |o: &Option<Vec<f64>>| o.clone().unwrap_or_default();
    match cmd {
        ActuatorCommand::Disabled => true,
        ActuatorCommand::Torque(t) => within(t, &c.effort_limit),
        ActuatorCommand::Velocity(v) => within(v, &opt(&c.velocity_command_limit)),
        ActuatorCommand::Acceleration(a) => within(a, &opt(&c.acceleration_limit)),
        ActuatorCommand::AccelLoop { u0_nm, k4, qdd_ref } => {
            within(u0_nm, &c.effort_limit)
                && within(qdd_ref, &opt(&c.acceleration_limit))
                && within(k4, &opt(&c.k4_max))
                && k4.iter().all(|k| *k >= 0.0)
        }
    }
}

fn run(safe_mode: SafeMode, whitelist: bool, ops: &[Op]) -> Result<(), TestCaseError> {
    let c = cfg(safe_mode, whitelist);
    let mut sup = Supervisor::new(c.clone(), DIMS, SESSION).expect("valid config");
    let timeout = sup.watchdog_timeout_us();
    let mut now: i64 = 5_000_000;
    let mut state_seq: i64 = 0;
    let mut published = false;
    let mut seqs: BTreeMap<i64, i64> = BTreeMap::new();
    // (receipt time, source, seq) of the latest accepted command.
    let mut last_accepted: Option<(i64, i64, i64)> = None;
    for op in ops {
        match op {
            Op::Cmd {
                dt_us,
                source,
                seq_delta,
                session_ok,
                answer_back,
                mode,
                values,
                k4,
                qdd_ref,
            } => {
                now += dt_us;
                let seq = seqs.entry(*source).or_insert(0);
                *seq = seq.saturating_add(*seq_delta);
                let cmd = IncomingCommand {
                    source_id: *source,
                    seq: *seq,
                    utime_us: now ^ 0x5555,
                    answers_state_seq: state_seq - answer_back,
                    session_id: if *session_ok { SESSION } else { SESSION + 1 },
                    mode: CommandMode::from_code(*mode),
                    values: values.clone(),
                    k4: k4.clone(),
                    qdd_ref: qdd_ref.clone(),
                };
                let v = sup.on_command(&cmd, now);
                if let Verdict::Accepted { .. } = v {
                    prop_assert!(published, "accepted before any state was published");
                    prop_assert!(*session_ok, "accepted a command from another session");
                    prop_assert!(cmd.all_finite(), "accepted a non-finite command");
                    last_accepted = Some((now, cmd.source_id, cmd.seq));
                }
            }
            Op::Tick {
                dt_us,
                position,
                velocity,
            } => {
                now += dt_us;
                state_seq += 1;
                published = true;
                sup.on_state_published(state_seq, now);
                let s = JointSample {
                    names: vec![],
                    position: position.clone(),
                    velocity: velocity.clone(),
                    acceleration: vec![],
                    effort: vec![],
                };
                let a = sup.tick(now, &s);
                prop_assert!(bounded(&a.command, &c), "unbounded: {:?}", a.command);
                let fresh = last_accepted.is_some_and(|(t, _, _)| now - t <= timeout);
                if !fresh {
                    prop_assert_ne!(a.mode, Mode::Active, "active on a stale command");
                    match safe_mode {
                        SafeMode::ZeroTorque => {
                            prop_assert_eq!(&a.command, &ActuatorCommand::Disabled)
                        }
                        SafeMode::Hold => prop_assert!(matches!(
                            a.command,
                            ActuatorCommand::Disabled | ActuatorCommand::Torque(_)
                        )),
                    }
                }
                if a.mode == Mode::Active {
                    let (_, src, seq) = last_accepted.expect("active without a command");
                    prop_assert_eq!((a.source_id, a.seq), (Some(src), Some(seq)));
                }
                let st = sup.status();
                prop_assert_eq!(st.mode, a.mode);
                prop_assert_eq!(st.faults, a.faults);
            }
            Op::Estop { dt_us, assert } => {
                now += dt_us;
                sup.on_estop(*assert, now);
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn applied_is_always_bounded_and_safe_when_stale_zero_torque(
        ops in prop::collection::vec(op(), 0..160),
        whitelist in any::<bool>(),
    ) {
        run(SafeMode::ZeroTorque, whitelist, &ops)?;
    }

    #[test]
    fn applied_is_always_bounded_and_safe_when_stale_hold(
        ops in prop::collection::vec(op(), 0..160),
        whitelist in any::<bool>(),
    ) {
        run(SafeMode::Hold, whitelist, &ops)?;
    }
}

/// The generator must actually reach the interesting states, or the properties above
/// are vacuous: over a fixed batch of random sequences, commands are accepted, the
/// driver goes Active, and the watchdog, conflict, limit and e-stop paths are all hit.
#[test]
fn generator_reaches_every_mode() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strategy = prop::collection::vec(op(), 100..160);
    let mut seen = std::collections::BTreeSet::new();
    let mut accepted = 0u64;
    for _ in 0..200 {
        let ops = strategy.new_tree(&mut runner).expect("tree").current();
        let mut sup =
            Supervisor::new(cfg(SafeMode::ZeroTorque, false), DIMS, SESSION).expect("config");
        let (mut now, mut state_seq) = (5_000_000i64, 0i64);
        let mut seqs: BTreeMap<i64, i64> = BTreeMap::new();
        for op in &ops {
            match op {
                Op::Cmd {
                    dt_us,
                    source,
                    seq_delta,
                    session_ok,
                    answer_back,
                    mode,
                    values,
                    k4,
                    qdd_ref,
                } => {
                    now += dt_us;
                    let seq = seqs.entry(*source).or_insert(0);
                    *seq = seq.saturating_add(*seq_delta);
                    let cmd = IncomingCommand {
                        source_id: *source,
                        seq: *seq,
                        utime_us: 0,
                        answers_state_seq: state_seq - answer_back,
                        session_id: if *session_ok { SESSION } else { 0 },
                        mode: CommandMode::from_code(*mode),
                        values: values.clone(),
                        k4: k4.clone(),
                        qdd_ref: qdd_ref.clone(),
                    };
                    sup.on_command(&cmd, now);
                }
                Op::Tick {
                    dt_us,
                    position,
                    velocity,
                } => {
                    now += dt_us;
                    state_seq += 1;
                    sup.on_state_published(state_seq, now);
                    let s = JointSample {
                        position: position.clone(),
                        velocity: velocity.clone(),
                        ..JointSample::default()
                    };
                    seen.insert(format!("{:?}", sup.tick(now, &s).mode));
                }
                Op::Estop { dt_us, assert } => {
                    now += dt_us;
                    sup.on_estop(*assert, now);
                }
            }
        }
        accepted += sup.counters().accepted;
    }
    assert!(accepted > 1000, "only {accepted} commands accepted");
    for m in [
        "Startup",
        "Active",
        "SafeWatchdog",
        "SafeEstop",
        "SafeLimit",
        "SafeConflict",
    ] {
        assert!(seen.contains(m), "mode {m} never reached; seen {seen:?}");
    }
}

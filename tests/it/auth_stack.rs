//! Signed command channels in the running stack (SECURITY.md), each test inside private
//! network namespaces it creates. Keys are made with `spine keys generate` and checked
//! against the shipped example policy `config/auth/policy.toml`:
//! * a stray process cannot move an actuator, whatever it sends (unsigned, a wrong key,
//!   a forged key id, another role's key, a log replayed by `lcm-logplayer`), and every
//!   attempt is counted in the driver's status;
//! * the signed balancer balances as the unsigned one does, and an unsigned driver says
//!   that it is unauthenticated;
//! * a live replay of the stack's own signed traffic changes nothing (lock-step run equal
//!   to the in-process one);
//! * an unsigned e-stop stops, an unsigned release does not release, a signed one does;
//! * rotating the controller key with an overlap, re-read on SIGHUP, keeps the balancer
//!   balancing, and after the overlap the old key is refused.
//!
//! Runs are serialised so that the stacks do not compete for the two cores.

use crate::common;

use std::collections::HashMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use common::keys::{write_secret, Keys};
use common::spine_bin;
use common::stack::{
    errors_of, in_process, interrupt, logs, reported, root, run_stack, Session, StackSpec,
};
use spine::analysis::{self, Run};
use spine::eventlog::LogReader;
use spine::msg::{status_t, Message};
use spine_sim::arm3::Q_U;

fn balancer_spec(secs: f64) -> StackSpec<'static> {
    StackSpec::new(
        "balancer",
        "lqr_derived",
        "stand",
        &[0.0, 0.1, 0.1, 0.0],
        &[0.0; 4],
        secs,
    )
}

fn signed(mut spec: StackSpec<'static>, k: &Keys) -> StackSpec<'static> {
    spec.driver_args = k.driver_args();
    spec.controller_args = k.controller_args();
    spec.brain_args = k.brain_args();
    spec
}

fn counter(run: &Run, who: &str, name: &str) -> i64 {
    run.counter(who, name).unwrap_or(-1)
}

fn status_of<'a>(run: &'a Run, role: &str) -> &'a status_t {
    run.last_status
        .values()
        .find(|s| s.role == role)
        .unwrap_or_else(|| panic!("a {role} status in the log"))
}

fn rejected_total(s: &status_t) -> i64 {
    s.counter_names
        .iter()
        .zip(&s.counter_values)
        .filter(|(n, _)| n.starts_with("auth_rejected_"))
        .map(|(_, v)| *v)
        .sum()
}

/// Every driver status in a log, in order: (log µs, counters by name, mode name).
fn driver_statuses(log: &Path, prefix: &str) -> Vec<(i64, HashMap<String, i64>, String)> {
    let mut r = LogReader::open(log).expect("open log");
    let ch = format!("{prefix}/STATUS/driver");
    let mut out = Vec::new();
    while let Some(ev) = r.next_event().expect("read log") {
        if ev.channel != ch {
            continue;
        }
        if let Ok(s) = status_t::decode(&ev.data) {
            let m = s
                .counter_names
                .iter()
                .cloned()
                .zip(s.counter_values.iter().copied())
                .collect();
            out.push((ev.utime, m, s.mode_name));
        }
    }
    out
}

fn sighup(c: &Child) {
    let st = Command::new("kill")
        .args(["-HUP", &c.id().to_string()])
        .status()
        .expect("kill -HUP");
    assert!(st.success());
}

/// A simulated arm3 driver at the paper's start q0, checking keys; `run` bounds its run.
fn arm3_signed_driver(sess: &Session, k: &Keys, run: &[&str]) -> Child {
    let da = k.driver_args();
    let q0 = format!("--q0={}", common::csv(&Q_U));
    let mut a = vec!["driver", "sim", "--robot", "arm3", &q0];
    a.extend(run);
    a.extend(da.iter().map(String::as_str));
    sess.spawn("driver", &a)
}

/// A signed PCT controller and a signed line-u brain for arm3.
fn arm3_signed_controller_and_brain(sess: &Session, k: &Keys) -> (Child, Child) {
    let (ca, ba) = (k.controller_args(), k.brain_args());
    let mut c = vec!["controller", "pct", "--robot", "arm3"];
    c.extend(ca.iter().map(String::as_str));
    let mut b = vec!["brain", "--robot", "arm3", "--scenario", "line-u"];
    b.extend(ba.iter().map(String::as_str));
    (sess.spawn("controller", &c), sess.spawn("brain", &b))
}

#[test]
fn signed_balancer_balances_as_the_unsigned_one_does() {
    let _g = common::stack_lock();
    let secs = 4.0;
    let (plain, _) = run_stack(&balancer_spec(secs));
    let k = Keys::new();
    let (run, dir) = run_stack(&signed(balancer_spec(secs), &k));
    let (tilt0, settle0, _) = analysis::balancer_metrics(&plain, 0.01);
    let (tilt, settle, _) = analysis::balancer_metrics(&run, 0.01);
    let (settle0, settle) = (settle0.expect("commanded"), settle.expect("commanded"));
    let d = status_of(&run, "driver");
    let c = status_of(&run, "controller");
    assert_eq!(counter(&run, "driver", "states_signed"), 1);
    eprintln!(
        "unsigned: max tilt {tilt0:.5} rad, settling {settle0:.3} s, {} commands; \
         signed: {tilt:.5} rad, {settle:.3} s, {} commands; driver auth_accepted {}, \
         controller (setpoints) auth_accepted {}, rtt p50 {} vs {} us",
        plain.commands.len(),
        run.commands.len(),
        counter(&run, "driver", "auth_accepted"),
        counter(&run, "controller", "auth_accepted"),
        counter(&plain, "driver", "rtt_p50_us"),
        counter(&run, "driver", "rtt_p50_us"),
    );
    // 4. unsigned: behaviour unchanged (the stack tests), and the status says so
    let pd = status_of(&plain, "driver");
    assert_eq!(counter(&plain, "driver", "auth_enabled"), 0);
    assert!(
        pd.reason.contains("unauthenticated"),
        "unsigned driver's reason: {:?}",
        pd.reason
    );
    // 2. signed: the same metrics within 5 %
    assert!(
        (tilt - tilt0).abs() <= 0.05 * tilt0,
        "max tilt {tilt} vs {tilt0}"
    );
    assert!(
        (settle - settle0).abs() <= 0.05 * settle0,
        "settling {settle} vs {settle0}"
    );
    let last = run.states.last().expect("states");
    assert!(last.q[1].abs() < 0.01 && last.q[2].abs() < 0.01, "upright");
    // and it really was signed, checked and accepted throughout
    assert_eq!(counter(&run, "driver", "auth_enabled"), 1);
    assert_eq!(
        rejected_total(d),
        0,
        "driver rejects: {:?}",
        d.counter_values
    );
    assert_eq!(rejected_total(c), 0, "controller rejects");
    assert!(
        counter(&run, "driver", "auth_accepted") as f64 > 0.9 * secs * 1000.0,
        "{}",
        logs(&dir)
    );
    // states and setpoints, each at 1 kHz
    assert!(counter(&run, "controller", "auth_accepted") as f64 > 1.8 * secs * 1000.0);
    assert!(!d.reason.contains("unauthenticated"), "{:?}", d.reason);
    let mut r = LogReader::open(&dir.join("run.lcmlog")).expect("log");
    let mut n_signed = 0;
    while let Some(ev) = r.next_event().expect("read") {
        if ["MOTOR_COMMAND", "SETPOINT", "JOINT_STATE"]
            .iter()
            .any(|c| ev.channel == format!("BALANCER/{c}"))
        {
            assert!(
                spine::auth::decode_envelope(&ev.data).is_ok(),
                "an unsigned message on {}",
                ev.channel
            );
            n_signed += 1;
        }
    }
    assert!(n_signed > 0);
}

/// The strays of [`a_stray_process_cannot_move_any_actuator`], each sending motor
/// commands for 3 s: unsigned, with a key the driver does not know, with a forged copy of
/// the controller's key, with a key of a role not allowed on commands, and with the
/// brain's key (not in the driver's key ring).
fn spawn_strays(sess: &Session, k: &Keys) -> Vec<Child> {
    let stray = |name: &str, extra: &[&str]| {
        let mut a = vec![
            "chaos",
            "command",
            "--robot",
            "arm3",
            "--values",
            "5,5,5",
            "--duration-s",
            "3",
        ];
        a.extend(extra);
        sess.spawn(name, &a)
    };
    let other = {
        let p = k.dir.join("other.key");
        let st = Command::new(spine_bin())
            .args(["keys", "generate", "--role", "controller", "--out"])
            .arg(&p)
            .stdout(Stdio::null())
            .status()
            .expect("keygen");
        assert!(st.success());
        p.to_str().expect("utf8").to_owned()
    };
    let forged = k.forged("controller");
    let brain_key = k.path("brain");
    let operator_key = k.path("operator");
    vec![
        stray("unsigned", &[]),
        stray("wrong-key", &["--keys", &other]),
        stray("forged-key", &["--keys", &forged]),
        // the operator's key is one the driver knows, but not for motor commands
        stray(
            "other-role",
            &[
                "--keys",
                &operator_key,
                "--sign-as",
                "operator",
                "--source-id",
                "1001",
            ],
        ),
        // the brain's key is not in the driver's key ring at all
        stray(
            "brain-key",
            &[
                "--keys",
                &brain_key,
                "--sign-as",
                "brain",
                "--source-id",
                "1001",
            ],
        ),
    ]
}

/// The driver's last heartbeat after the strays: it accepted none of their commands and
/// counted each under its reject reason, and the stolen (replayed) commands as stale or
/// replayed.
fn check_stray_counters(sess: &Session, run: &Run, replayed: i64) {
    let last = driver_statuses(&sess.log, "ARM3")
        .pop()
        .expect("driver statuses");
    let c = |n: &str| last.1.get(n).copied().unwrap_or(-1);
    let sent = |name: &str| reported(&sess.dir, name, "commands sent");
    eprintln!(
        "sent: unsigned {}, wrong key {}, forged key {}, operator key {}, brain key {}, replayed log {replayed}; \
         driver counted: unsigned {}, unknown_key {}, bad_mac {}, not_authorised {}, stale {}, \
         replayed {}, accepted {}; datagrams the kernel dropped at the driver's socket {}",
        sent("unsigned"),
        sent("wrong-key"),
        sent("forged-key"),
        sent("other-role"),
        sent("brain-key"),
        c("auth_rejected_unsigned"),
        c("auth_rejected_unknown_key"),
        c("auth_rejected_bad_mac"),
        c("auth_rejected_not_authorised"),
        c("auth_rejected_stale"),
        c("auth_rejected_replayed"),
        c("auth_accepted"),
        c("guard_socket_drops"),
    );
    assert_eq!(c("auth_accepted"), 0);
    assert_eq!(c("auth_enabled"), 1);
    // every attempt counted under its reason (the last heartbeat came after the strays
    // stopped; UDP on loopback does not lose these)
    for (names, counter) in [
        (&["unsigned"][..], "auth_rejected_unsigned"),
        (&["wrong-key", "brain-key"][..], "auth_rejected_unknown_key"),
        (&["forged-key"][..], "auth_rejected_bad_mac"),
        (&["other-role"][..], "auth_rejected_not_authorised"),
    ] {
        let s: i64 = names.iter().map(|n| sent(n)).sum();
        assert!(s > 1000 * names.len() as i64, "{names:?} sent {s}");
        assert_eq!(c(counter), s, "{names:?}: {counter}");
    }
    assert_eq!(
        c("auth_rejected_stale") + c("auth_rejected_replayed"),
        replayed,
        "the replayed log"
    );
    assert!(c("auth_rejected_stale") > 0);
    let reason = &status_of(run, "driver").reason;
    assert!(reason.contains("no valid command"), "{reason:?}");
}

#[test]
fn a_stray_process_cannot_move_any_actuator() {
    let _g = common::stack_lock();
    let k = Keys::new();
    // 1. a signed arm3 run to steal valid commands from
    let rec = Session::new("auth-rec");
    let logger = rec.logger("10");
    let driver = arm3_signed_driver(&rec, &k, &["--run-s", "1.5", "--duration-s", "20"]);
    let (controller, brain) = arm3_signed_controller_and_brain(&rec, &k);
    rec.wait(vec![driver]);
    rec.stop(vec![controller, brain], logger);
    let stolen = rec.read("arm3");
    // a floor, a third of the 1.5 s at 1 kHz: a loaded host ticks slower
    assert!(stolen.commands.len() > 500, "{}", logs(&rec.dir));

    // 2. a driver with keys and no controller of its own; the strays try everything
    let sess = Session::new("auth-stray");
    let logger = sess.logger("12");
    let driver = arm3_signed_driver(&sess, &k, &["--duration-s", "9"]);
    std::thread::sleep(Duration::from_millis(500));
    let strays = spawn_strays(&sess, &k);
    // valid signed commands from the recorded run, replayed by the real lcm-logplayer
    let player = sess
        .ns
        .command("lcm-logplayer")
        .args(["-e", "^ARM3/MOTOR_COMMAND$"])
        .arg(&rec.log)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("lcm-logplayer (liblcm-bin)");
    sess.wait(strays);
    let mut player = player;
    let played = player.wait().expect("lcm-logplayer");
    assert!(played.success());
    sess.wait(vec![driver]);
    sess.stop(vec![], logger);

    let run = sess.read("arm3");
    let q0 = Q_U;
    // a floor, a third of the 9 s at 1 kHz: a loaded host ticks slower
    assert!(run.states.len() > 3000, "{}", logs(&sess.dir));
    let moved = run
        .states
        .iter()
        .filter(|s| s.q != q0 || s.qd.iter().any(|v| *v != 0.0))
        .count();
    assert_eq!(moved, 0, "the arm moved in {moved} states");
    assert!(
        run.status_modes
            .iter()
            .filter(|(_, n, _)| n.starts_with("driver"))
            .all(|(_, _, m)| m == "startup"),
        "the driver left its start-up (safe) mode"
    );
    check_stray_counters(&sess, &run, stolen.commands.len() as i64);
}

/// Largest difference between a run's tracking error and the in-process run's, rad, and
/// how many states were compared.
fn diff_from_in_process(run: &Run, spec: &StackSpec<'_>) -> (f64, usize) {
    let local = errors_of(&in_process(spec), spec.robot, spec.scenario);
    let mut sc = spine_controllers::scenario::Scenario::parse(spec.robot, Some(spec.scenario))
        .expect("scenario");
    let errs = run.tracking_errors(&mut sc).expect("errors");
    let max = errs
        .iter()
        .filter_map(|(t, e)| {
            let i = (*t * 1000.0).round() as usize;
            local.get(i).map(|(_, el)| {
                e.iter()
                    .zip(el)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            })
        })
        .fold(0.0, f64::max);
    (max, errs.len())
}

fn arm3_lockstep(secs: f64) -> StackSpec<'static> {
    let mut spec = StackSpec::new("arm3", "pct", "line-u", &Q_U, &[0.0; 3], secs);
    spec.lockstep = true;
    spec
}

fn extra(name: &'static str, args: &[&str]) -> (&'static str, Vec<String>) {
    (name, args.iter().map(|s| s.to_string()).collect())
}

/// Commands that answer fake states: states answered more than once, with different
/// commands (the honest controller answers every state it accepts).
fn fake_answers(run: &Run) -> usize {
    let mut by_state: HashMap<(i64, i64), Vec<&Vec<f64>>> = HashMap::new();
    for (_, c) in &run.commands {
        by_state
            .entry((c.session_id, c.state_seq))
            .or_default()
            .push(&c.value);
    }
    by_state
        .values()
        .filter(|v| v.iter().any(|x| *x != v[0]))
        .count()
}

#[test]
fn fake_joint_states_steer_an_unsigned_controller_but_not_a_signed_one() {
    let _g = common::stack_lock();
    let k = Keys::new();
    let fake = [
        "chaos",
        "state",
        "--robot",
        "arm3",
        "--offset-rad",
        "0.2",
        "--duration-s",
        "60",
    ];
    // without keys the stray's states reach the controller
    let mut spec = arm3_lockstep(3.0);
    spec.extra = vec![extra("fake-driver", &fake)];
    let (plain, _) = run_stack(&spec);
    let (plain_diff, _) = diff_from_in_process(&plain, &spec);
    let plain_fake = fake_answers(&plain);
    // with keys: an unsigned fake driver, and one signing with the brain's key
    let brain = k.path("brain");
    let mut spec = signed(arm3_lockstep(3.0), &k);
    let mut fake_brain = fake.to_vec();
    fake_brain.extend(["--keys", &brain, "--sign-as", "brain"]);
    spec.extra = vec![
        extra("fake-driver", &fake),
        extra("fake-brain-driver", &fake_brain),
    ];
    let (run, dir) = run_stack(&spec);
    let (diff, n) = diff_from_in_process(&run, &spec);
    let sent = reported(&dir, "fake-driver", "fake states sent");
    let sent_b = reported(&dir, "fake-brain-driver", "fake states sent");
    let c = |n: &str| counter(&run, "controller", n);
    eprintln!(
        "unsigned stack with a fake driver: {plain_fake} states answered from fake positions, \
         max |error − in-process| {plain_diff:.3e} rad; signed: {} fake answers, {diff:.2e} rad \
         over {n} states; fake states sent {sent} unsigned + {sent_b} with the brain key; \
         controller rejected unsigned {}, not authorised {}",
        fake_answers(&run),
        c("auth_rejected_unsigned"),
        c("auth_rejected_not_authorised"),
    );
    // Unsigned, the honest controller computes commands from the fake states. Whether
    // the driver applies one depends on whether it beats the real answer (a race that an
    // attacker who predicts the driver's schedule can win; here it moved the run in some
    // runs and not in others), so the test asserts the deterministic part: the commands.
    assert!(
        plain_fake > 1000,
        "the unsigned controller did not answer the fake states ({plain_fake})"
    );
    assert_eq!(
        fake_answers(&run),
        0,
        "the signed controller answered a fake state"
    );
    assert!(n > 2900, "{}", logs(&dir));
    assert!(diff < 1e-5, "fake states changed the signed run by {diff}");
    assert!(sent > 1000 && sent_b > 1000);
    assert!(c("auth_rejected_unsigned") as f64 >= 0.8 * sent as f64);
    assert!(c("auth_rejected_not_authorised") as f64 >= 0.8 * sent_b as f64);
}

#[test]
fn a_live_replay_of_signed_traffic_changes_nothing() {
    let _g = common::stack_lock();
    let k = Keys::new();
    let mut spec = signed(arm3_lockstep(3.0), &k);
    let replay = [
        "chaos",
        "replay",
        "--robot",
        "arm3",
        "--channel",
        "MOTOR_COMMAND,SETPOINT,JOINT_STATE",
        "--delay-ms",
        "2",
        "--duration-s",
        "60",
    ];
    spec.extra = vec![extra("replayer", &replay)];
    let (run, dir) = run_stack(&spec);
    let (max_diff, n) = diff_from_in_process(&run, &spec);
    let sent = reported(&dir, "replayer", "messages re-published");
    let replayed = counter(&run, "driver", "auth_rejected_replayed")
        + counter(&run, "controller", "auth_rejected_replayed");
    eprintln!(
        "replayer re-published {sent}; rejected as replayed: driver {}, controller {}; \
         max |error − in-process error| {max_diff:.2e} rad over {n} states",
        counter(&run, "driver", "auth_rejected_replayed"),
        counter(&run, "controller", "auth_rejected_replayed"),
    );
    assert!(sent > 1000, "{}", logs(&dir));
    assert!(counter(&run, "driver", "auth_rejected_replayed") > 500);
    assert!(counter(&run, "controller", "auth_rejected_replayed") > 500);
    // the last heartbeats come up to ~0.3 s before the replayer stops: most are counted
    assert!(
        replayed as f64 >= 0.8 * sent as f64 && replayed <= sent,
        "{replayed} of {sent}"
    );
    assert!(n > 2900);
    assert!(max_diff < 1e-5, "replays changed the run by {max_diff}");
}

#[test]
fn estop_asserts_unsigned_but_releases_only_signed() {
    let _g = common::stack_lock();
    let k = Keys::new();
    let sess = Session::new("auth-estop");
    let logger = sess.logger("12");
    let driver = arm3_signed_driver(&sess, &k, &["--duration-s", "7"]);
    let (controller, brain) = arm3_signed_controller_and_brain(&sess, &k);
    let estop = |name: &str, extra: &[&str]| {
        let mut a = vec!["estop", "--robot", "arm3"];
        a.extend(extra);
        let mut c = sess.spawn(name, &a);
        let st = c.wait().expect("spine estop");
        assert!(st.success(), "{}", logs(&sess.dir));
        spine::timing::now_utime()
    };
    std::thread::sleep(Duration::from_millis(2500));
    let t_assert = estop("assert", &["assert", "--reason", "test"]);
    std::thread::sleep(Duration::from_millis(1000));
    let t_unsigned = estop("release-unsigned", &["release"]);
    std::thread::sleep(Duration::from_millis(1000));
    let op = k.path("operator");
    let t_signed = estop(
        "release-signed",
        &["release", "--keys", &op, "--source-id", "3001"],
    );
    sess.wait(vec![driver]);
    sess.stop(vec![controller, brain], logger);
    let st = driver_statuses(&sess.log, "ARM3");
    let mode_at = |t0: i64, t1: i64| -> Vec<String> {
        let mut m: Vec<String> = st
            .iter()
            .filter(|(t, _, _)| *t > t0 && *t < t1)
            .map(|(_, _, m)| m.clone())
            .collect();
        m.dedup();
        m
    };
    let before = mode_at(t_assert - 500_000, t_assert - 100_000);
    let held = mode_at(t_assert + 200_000, t_signed - 50_000);
    let after = mode_at(t_signed + 300_000, t_signed + 1_500_000);
    eprintln!("driver modes: before {before:?}, after the unsigned assertion and release {held:?}, after the signed release {after:?}");
    assert_eq!(before, ["active"], "{}", logs(&sess.dir));
    assert_eq!(held, ["safe-estop"], "an unsigned release released");
    // the release is what is tested: the driver goes active and the e-stop does not come
    // back (a watchdog trip from a late answer on a loaded VM is another matter; the
    // driver's log says so, and it recovers on the next command)
    assert_eq!(
        after.first().map(String::as_str),
        Some("active"),
        "the signed release did not release: {after:?}"
    );
    assert!(
        !after.iter().any(|m| m == "safe-estop"),
        "the e-stop came back: {after:?}"
    );
    assert!(t_unsigned > t_assert);
    let last = &st.last().expect("statuses").1;
    assert!(last["auth_estop_asserts_unauthenticated"] >= 3);
    assert!(last["auth_rejected_unsigned"] >= 3, "the unsigned releases");
}

/// Each "host" its own copy of the controller key, as after scp: the actuators' and the
/// cerebellum's key file paths.
fn host_key_copies(k: &Keys) -> (String, String) {
    let (act, cer) = (k.dir.join("actuators"), k.dir.join("cerebellum"));
    for d in [&act, &cer] {
        std::fs::create_dir_all(d).expect("mkdir");
        let text = std::fs::read_to_string(k.path("controller")).expect("key");
        write_secret(&d.join("controller.key"), &text);
    }
    let act_key = act
        .join("controller.key")
        .to_str()
        .expect("utf8")
        .to_owned();
    let cer_key = cer
        .join("controller.key")
        .to_str()
        .expect("utf8")
        .to_owned();
    (act_key, cer_key)
}

/// A signed balancer: the driver with the actuators' copy of the controller key, the
/// controller (source 1001) with the cerebellum's, and the brain standing.
fn spawn_signed_balancer(
    sess: &Session,
    k: &Keys,
    act_key: &str,
    cer_key: &str,
    policy: &str,
) -> (Child, Child, Child) {
    let dkeys = format!("{act_key},{},{}", k.path("operator"), k.path("driver"));
    let driver = sess.spawn(
        "driver",
        &[
            "driver",
            "sim",
            "--robot",
            "balancer",
            "--q0",
            "0,0.1,0.1,0",
            "--run-s",
            "8",
            "--duration-s",
            "30",
            "--keys",
            &dkeys,
            "--policy",
            policy,
        ],
    );
    let ckeys = format!("{cer_key},{},{}", k.path("brain"), k.path("driver"));
    let controller = sess.spawn(
        "controller",
        &[
            "controller",
            "lqr_derived",
            "--robot",
            "balancer",
            "--keys",
            &ckeys,
            "--policy",
            policy,
            "--source-id",
            "1001",
        ],
    );
    let bargs: Vec<String> = k.brain_args();
    let mut b = vec!["brain", "--robot", "balancer", "--scenario", "stand"];
    b.extend(bargs.iter().map(String::as_str));
    let brain = sess.spawn("brain", &b);
    (driver, controller, brain)
}

/// `spine keys rotate --overlap-s 3` on the cerebellum's key, the new file to the
/// driver's host (SIGHUP), and 0.5 s later to the controller's (SIGHUP).
fn rotate_controller_key(
    k: &Keys,
    act_key: &str,
    cer_key: &str,
    driver: &Child,
    controller: &Child,
) {
    let new_file = k.dir.join("controller.key.new");
    let out = Command::new(spine_bin())
        .args(["keys", "rotate", "--in", cer_key, "--out"])
        .arg(&new_file)
        .args(["--overlap-s", "3"])
        .output()
        .expect("spine keys rotate");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&new_file).expect("new key file");
    write_secret(Path::new(act_key), &text);
    sighup(driver);
    std::thread::sleep(Duration::from_millis(500));
    write_secret(Path::new(cer_key), &text);
    sighup(controller);
}

/// The controller's key ids (source 1001) in log order, each once per change; the largest
/// gap between its commands, µs; and the most joint states logged between two of its
/// commands, i.e. states left unanswered while the driver ran. That count, not the gap,
/// says whether the controller stopped: a host that pauses every process at once
/// stretches the gap but publishes no states.
fn command_key_ids(log: &Path) -> (Vec<String>, i64, u64) {
    let mut r = LogReader::open(log).expect("log");
    let mut ids: Vec<String> = Vec::new();
    let (mut prev, mut gap_us) = (None::<i64>, 0i64);
    let (mut states_since, mut unanswered) = (0u64, 0u64);
    while let Some(ev) = r.next_event().expect("read") {
        if ev.channel == "BALANCER/JOINT_STATE" {
            states_since += 1;
            continue;
        }
        if ev.channel != "BALANCER/MOTOR_COMMAND" {
            continue;
        }
        let Ok(env) = spine::auth::decode_envelope(&ev.data) else {
            continue;
        };
        // the controller signs as source 1001; the stray with the old key does not
        if env.source_id != 1001 {
            continue;
        }
        if ids.last() != Some(&env.key_id) {
            ids.push(env.key_id.clone());
        }
        if let Some(p) = prev {
            gap_us = gap_us.max(ev.utime - p);
            unanswered = unanswered.max(states_since.saturating_sub(1));
        }
        prev = Some(ev.utime);
        states_since = 0;
    }
    (ids, gap_us, unanswered)
}

#[test]
fn key_rotation_with_overlap_keeps_the_balancer_balancing() {
    let _g = common::stack_lock();
    let k = Keys::new();
    let (act_key, cer_key) = host_key_copies(&k);
    let old_id = k.key_id("controller");
    let policy = k.policy();
    let sess = Session::new("auth-rotate");
    let logger = sess.logger("20");
    let (driver, controller, brain) = spawn_signed_balancer(&sess, &k, &act_key, &cer_key, &policy);
    std::thread::sleep(Duration::from_millis(3000));
    // rotate: verifiers first, then the signer, within the 3 s overlap
    rotate_controller_key(&k, &act_key, &cer_key, &driver, &controller);
    // after the overlap the old key is refused
    std::thread::sleep(Duration::from_millis(3500));
    let old = sess.spawn(
        "old-key",
        &[
            "chaos",
            "command",
            "--robot",
            "balancer",
            "--values",
            "0,0",
            "--keys",
            &k.path("controller"),
            "--duration-s",
            "0.5",
        ],
    );
    sess.wait(vec![old, driver]);
    sess.stop(vec![controller, brain], logger);

    // the key ids of the commands, in log order, the largest gap between commands and
    // the most states left unanswered
    let (ids, gap_us, unanswered) = command_key_ids(&sess.log);
    let run = sess.read("balancer");
    let tilt_late = run
        .states
        .iter()
        .filter(|s| s.t_s > 2.0)
        .map(|s| s.q[1].abs().max(s.q[2].abs()))
        .fold(0.0, f64::max);
    let last = &driver_statuses(&sess.log, "BALANCER")
        .pop()
        .expect("statuses")
        .1;
    eprintln!(
        "key ids in turn: {ids:?}; largest gap between commands {:.2} ms ({unanswered} states unanswered); max tilt after 2 s \
         {tilt_late:.5} rad; driver: reloads {}, accepted {}, key_expired {}, other rejects {}",
        gap_us as f64 / 1000.0,
        last["auth_reloads"],
        last["auth_accepted"],
        last["auth_rejected_key_expired"],
        last.iter()
            .filter(|(n, _)| n.starts_with("auth_rejected_") && *n != "auth_rejected_key_expired")
            .map(|(_, v)| v)
            .sum::<i64>()
    );
    assert_eq!(ids.len(), 2, "old key, then the new one: {ids:?}");
    assert_eq!(ids[0], old_id);
    assert_eq!(last["auth_reloads"], 1);
    assert_eq!(counter(&run, "controller", "auth_reloads"), 1);
    // A controller that stops signing is silent for the rest of the run. Contention for
    // the 2 cores while `spine keys rotate` runs left up to 14 states unanswered here
    // (a 26.6 ms gap), so the bound is 50 periods of the 1 kHz driver.
    assert!(
        unanswered < 50,
        "commands stopped for {unanswered} states ({gap_us} us)"
    );
    assert!(tilt_late < 0.01, "the balancer was disturbed: {tilt_late}");
    let end = run.states.last().expect("states");
    assert!(end.q[1].abs() < 0.01 && end.q[2].abs() < 0.01, "upright");
    assert!(end.t_s > 7.5, "the run lasted {}", end.t_s);
    assert!(
        last["auth_rejected_key_expired"] > 100,
        "the old key after the overlap"
    );
    for (n, v) in last {
        if n.starts_with("auth_rejected_") && n != "auth_rejected_key_expired" {
            assert_eq!(*v, 0, "{n}");
        }
    }
}

#[test]
fn deputies_with_the_sheriff_key_obey_only_signed_orders() {
    let _g = common::stack_lock();
    let k = Keys::new();
    let sheriff = k.dir.join("sheriff.key");
    let st = Command::new(spine_bin())
        .args(["keys", "generate", "--role", "sheriff", "--out"])
        .arg(&sheriff)
        .stdout(Stdio::null())
        .status()
        .expect("keygen");
    assert!(st.success());
    let sheriff = sheriff.to_str().expect("utf8").to_owned();
    let sess = Session::new("auth-deputy");
    let deputy_logs = sess.dir.join("deputy-logs");
    let policy = k.policy();
    let deputy = sess.spawn(
        "deputy",
        &[
            "deputy",
            "--host",
            "h1",
            "--log-dir",
            deputy_logs.to_str().expect("utf8"),
            "--keys",
            &sheriff,
            "--policy",
            &policy,
            "--duration-s",
            "20",
        ],
    );
    // one short process on h1 that leaves a mark in the deputy's log folder
    let file = sess.dir.join("mark.toml");
    std::fs::write(
        &file,
        format!(
            "name = \"mark\"\nrobot = \"arm3\"\nduration_s = 3.0\nstop_timeout_s = 0.1\n\n\
             [[process]]\nname = \"mark\"\nhost = \"h1\"\nargs = [\"keys\", \"fingerprint\", \"{sheriff}\"]\n"
        ),
    )
    .expect("launch file");
    let launch = |name: &str, extra: &[&str], ok: bool| {
        let runs = sess.dir.join(format!("runs-{name}"));
        let mut a = vec![
            "launch",
            file.to_str().expect("utf8"),
            "--no-summary",
            "--run-dir",
            runs.to_str().expect("utf8"),
        ];
        a.extend(extra);
        let mut c = sess.spawn(name, &a);
        let st = c.wait().expect("spine launch");
        // a process that never ran makes the launch fail
        assert_eq!(st.success(), ok, "{st}: {}", logs(&sess.dir));
    };
    std::thread::sleep(Duration::from_millis(500));
    let mark = deputy_logs.join("mark.log");
    launch("unsigned-launch", &[], false);
    assert!(
        !mark.exists(),
        "the deputy obeyed unsigned orders:\n{}",
        logs(&sess.dir)
    );
    launch("signed-launch", &["--keys", &sheriff], true);
    interrupt(&deputy);
    sess.wait(vec![deputy]);
    let text = std::fs::read_to_string(&mark).unwrap_or_default();
    let dlog = std::fs::read_to_string(sess.dir.join("deputy.log")).unwrap_or_default();
    eprintln!("deputy:\n{dlog}\nmark.log: {text}");
    assert!(
        text.contains("fingerprint"),
        "the signed orders were not obeyed:\n{}",
        logs(&sess.dir)
    );
    assert!(dlog.contains("ignored orders (unsigned"), "{dlog}");
    // and the unsigned sheriff was told why nothing started
    let ulog = std::fs::read_to_string(sess.dir.join("unsigned-launch.log")).unwrap_or_default();
    assert!(ulog.contains("reports no accepted orders"), "{ulog}");
    assert!(ulog.contains("mark never ran on h1"), "{ulog}");
    let slog = std::fs::read_to_string(sess.dir.join("signed-launch.log")).unwrap_or_default();
    assert!(!slog.contains("reports no accepted orders"), "{slog}");
}

/// Runs `spine ARGS` outside any namespace; these must fail before they open LCM.
fn fails_with(args: &[&str], want: &str) {
    let out = Command::new(spine_bin())
        .args(args)
        .current_dir(root())
        .output()
        .expect("run spine");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "spine {args:?} succeeded");
    assert!(
        err.contains(want),
        "spine {args:?}: wanted {want:?} in:\n{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_key_configuration_is_a_clear_error_before_anything_moves() {
    use std::os::unix::fs::PermissionsExt;
    let k = Keys::new();
    let ctl = k.path("controller");
    let policy = k.policy();
    let drv = ["driver", "sim", "--robot", "arm3"];
    let with = |extra: &[&str]| -> Vec<String> {
        drv.iter().chain(extra).map(|s| s.to_string()).collect()
    };
    let run = |a: Vec<String>, want: &str| {
        let v: Vec<&str> = a.iter().map(String::as_str).collect();
        fails_with(&v, want);
    };
    run(with(&["--keys", &ctl]), "--keys needs --policy");
    run(with(&["--policy", &policy]), "without --keys");
    run(
        with(&["--keys", "/nonexistent/controller.key", "--policy", &policy]),
        "/nonexistent/controller.key",
    );
    let open = k.dir.join("open.key");
    std::fs::copy(&ctl, &open).expect("copy");
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o644)).expect("chmod");
    run(
        with(&["--keys", open.to_str().expect("utf8"), "--policy", &policy]),
        "permissions 0644 are too open",
    );
    let typo = k.dir.join("typo.toml");
    std::fs::write(
        &typo,
        "tolerance_ms = 500\n[[allow]]\nrole = [\"controller\"]\n",
    )
    .expect("policy");
    run(
        with(&["--keys", &ctl, "--policy", typo.to_str().expect("utf8")]),
        "typo.toml",
    );
    // a controller needs a key of the role it signs as
    let brain = k.path("brain");
    fails_with(
        &[
            "controller",
            "pct",
            "--robot",
            "arm3",
            "--keys",
            &brain,
            "--policy",
            &policy,
        ],
        "controller",
    );
}

#[test]
fn a_signed_log_replays_into_a_checking_controller_only_when_resigned() {
    let _g = common::stack_lock();
    let k = Keys::new();
    // the stand scenario's setpoint is constant, so the answers do not depend on which
    // state starts the replayed controller's clock
    let (_, rec) = run_stack(&signed(balancer_spec(3.0), &k));
    let log1 = rec.join("run.lcmlog");
    let sess = Session::new("auth-resign");
    let logger = sess.logger("20");
    let ca = k.controller_args();
    let mut cargs = vec!["controller", "lqr_derived", "--robot", "balancer"];
    cargs.extend(ca.iter().map(String::as_str));
    let controller = sess.spawn("controller", &cargs);
    std::thread::sleep(Duration::from_millis(1500));
    let replay = |name: &str, extra: &[&str]| {
        let mut a = vec![
            "replay",
            log1.to_str().expect("utf8"),
            "--channels",
            "BALANCER/(JOINT_STATE|SETPOINT)",
        ];
        a.extend(extra);
        let mut c = sess.spawn(name, &a);
        let st = c.wait().expect("spine replay");
        assert!(st.success(), "{}", logs(&sess.dir));
    };
    // as logged: stale envelopes, all rejected
    replay("replay-as-logged", &[]);
    std::thread::sleep(Duration::from_millis(300));
    let t_resign = spine::timing::now_utime();
    let keys = format!("{},{}", k.path("driver"), k.path("brain"));
    replay("replay-resigned", &["--resign", "--keys", &keys]);
    std::thread::sleep(Duration::from_millis(300));
    sess.stop(vec![controller], logger);

    let commands = |p: &Path| -> (HashMap<(i64, i64), spine::msg::motor_command_t>, i64) {
        let mut r = LogReader::open(p).expect("open");
        let (mut m, mut first_us) = (HashMap::new(), i64::MAX);
        while let Some(ev) = r.next_event().expect("read") {
            if ev.channel == "BALANCER/MOTOR_COMMAND" {
                let env = spine::auth::decode_envelope(&ev.data).expect("a signed command");
                let c = spine::msg::motor_command_t::decode(&env.payload).expect("command");
                first_us = first_us.min(ev.utime);
                m.insert((c.session_id, c.state_seq), c);
            }
        }
        (m, first_us)
    };
    let (original, _) = commands(&log1);
    let (replayed, first_us) = commands(&sess.log);
    let mut matched = 0usize;
    let mut max_diff = 0.0f64;
    for (key, c) in &original {
        if let Some(r) = replayed.get(key) {
            matched += 1;
            for (a, b) in c.value.iter().zip(&r.value) {
                max_diff = max_diff.max((a - b).abs());
            }
        }
    }
    let run = sess.read("balancer");
    let stale = counter(&run, "controller", "auth_rejected_stale");
    eprintln!(
        "replayed as logged: controller rejected {stale} stale; resigned: {} commands, \
         {matched} of {} original commands matched by state, max |diff| {max_diff:e}",
        replayed.len(),
        original.len()
    );
    // every logged state that a command answered was replayed and rejected, and the
    // setpoints besides: relative to the recording, which a loaded host makes shorter
    assert!(
        original.len() > 1000,
        "the recorded run: {}",
        original.len()
    );
    assert!(
        stale >= original.len() as i64,
        "the logged envelopes were rejected: {stale} for {} answered states",
        original.len()
    );
    assert!(
        first_us >= t_resign,
        "a command answered the replay as logged"
    );
    assert!(
        matched as f64 >= 0.99 * original.len() as f64,
        "{matched} of {} matched:\n{}",
        original.len(),
        logs(&sess.dir)
    );
    assert_eq!(max_diff, 0.0, "the resigned replay reproduces the commands");
}

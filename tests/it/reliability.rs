//! Fault injection against the whole stack, each run inside a private network namespace:
//! packet loss (nftables), garbage on every channel, NaN/Inf/out-of-range commands and
//! setpoints, a stray controller, and duplicated, reordered and time-warped commands.
//! No motor may move on bad data, no process may crash, and the status says why.

use crate::common;

use std::time::Duration;

use common::netns::NetNs;
use common::stack::{
    errors_of, in_process, max_tracking_err, reported, run_stack, Session, StackSpec,
};
use spine::analysis::{self, Run};
use spine::msg::Channels;
use spine_sim::arm3::{QD_U, Q_U};

/// nftables rules dropping `percent` % of LCM's packets at random inside the namespace.
fn loss_rules(percent: u32) -> String {
    let modulus = 100 / percent;
    format!(
        "nft add table inet chaos && \
         nft add chain inet chaos out '{{ type filter hook output priority 0; }}' && \
         nft add rule inet chaos out udp dport 7667 numgen random mod {modulus} 0 drop"
    )
}

fn counter(run: &Run, who: &str, name: &str) -> i64 {
    run.counter(who, name).unwrap_or(-1)
}

/// Largest |theta| after `t_from` s, and whether the run was commanded that long.
fn tilt_after(run: &Run, t_from: f64) -> (f64, f64) {
    let mut m = 0.0f64;
    let mut t_end = 0.0f64;
    for s in run.active().filter(|s| s.t_s >= t_from) {
        m = m.max(s.q[1].abs()).max(s.q[2].abs());
        t_end = t_end.max(s.t_s);
    }
    (m, t_end)
}

fn balancer_under_loss(percent: u32) {
    let _g = common::stack_lock();
    let rules = loss_rules(percent);
    let mut spec = StackSpec::new(
        "balancer",
        "lqr_derived",
        "stand",
        &[0.0, 0.1, 0.1, 0.0],
        &[0.0; 4],
        30.0,
    );
    spec.setup = Some(&rules);
    let (run, _) = run_stack(&spec);
    let (tilt, t_end) = tilt_after(&run, 3.0);
    let missed = counter(&run, "controller", "states_missed");
    let late = counter(&run, "driver", "answers_late");
    eprintln!(
        "{percent} % loss: max |theta| after 3 s {tilt:.4} rad over {t_end:.1} s; controller missed {missed} states, driver {late} late answers, {} watchdog trips",
        counter(&run, "driver", "watchdog_trips")
    );
    assert!(t_end >= 29.9, "the run lasted 30 s ({t_end} s)");
    assert!(
        tilt < 0.05,
        "upright under {percent} % loss: max tilt {tilt}"
    );
    // the loss shows in status_t
    assert!(missed > 0 && late > 0, "status reports the loss");
}

#[test]
fn balancer_stays_upright_for_30_s_at_5_percent_loss() {
    balancer_under_loss(5);
}

#[test]
fn balancer_stays_upright_for_30_s_at_20_percent_loss() {
    balancer_under_loss(20);
}

fn arm_under_loss(
    robot: &str,
    law: &str,
    scenario: &str,
    q0: &[f64],
    qd0: &[f64],
    secs: f64,
    t_from: f64,
) {
    let _g = common::stack_lock();
    let rules = loss_rules(5);
    let max_err = |spec: &StackSpec<'_>| {
        let (run, _) = run_stack(spec);
        (
            max_tracking_err(&run, robot, scenario, t_from, secs - 0.05),
            counter(&run, "controller", "states_missed"),
        )
    };
    // Both runs in lock-step simulated time, so that the packet loss is the only thing that
    // differs between them (not the machine's load): a state or command that does not
    // arrive within 20 ms is lost, and the driver applies its previous command, then its
    // safe mode after 3 periods, exactly as in real time. The balancer tests above show
    // the same loss in real time.
    let mut spec = StackSpec::new(robot, law, scenario, q0, qd0, secs);
    spec.lockstep = true;
    spec.lockstep_timeout_ms = Some(20);
    let (nominal, _) = max_err(&spec);
    spec.setup = Some(&rules);
    let (lossy, missed) = max_err(&spec);
    let in_proc = analysis::max_abs_err(
        &errors_of(&in_process(&spec), robot, scenario),
        t_from,
        secs - 0.05,
    );
    eprintln!(
        "{robot} {law} at 5 % loss: max |e| {lossy:.5?} rad; without loss {nominal:.5?}, in-process {in_proc:.5?}; {missed} states missed"
    );
    assert!(missed > 0, "status reports the loss");
    for j in 0..nominal.len() {
        assert!(
            lossy[j] <= 2.0 * nominal[j] + 1e-3,
            "joint {j}: {} > 2 x {}",
            lossy[j],
            nominal[j]
        );
    }
}

#[test]
fn arm3_tracks_within_twice_nominal_at_5_percent_loss() {
    arm_under_loss("arm3", "pct", "line-u", &Q_U, &QD_U, 4.0, 0.0);
}

#[test]
fn arm2_tracks_within_twice_nominal_at_5_percent_loss() {
    arm_under_loss(
        "arm2",
        "npd_plus",
        "sinusoid",
        &[1.0, 0.5],
        &[-1.0, 1.0],
        5.0,
        1.0,
    );
}

#[test]
fn garbage_on_every_channel_at_10_khz_while_balancing() {
    let _g = common::stack_lock();
    let mut spec = StackSpec::new(
        "balancer",
        "lqr_derived",
        "stand",
        &[0.0, 0.1, 0.1, 0.0],
        &[0.0; 4],
        11.0,
    );
    spec.extra.push((
        "chaos",
        [
            "chaos",
            "garbage",
            "--robot",
            "balancer",
            "--rate-hz",
            "10000",
            "--duration-s",
            "10",
        ]
        .iter()
        .map(|s| (*s).to_owned())
        .collect(),
    ));
    // run_stack asserts that every process, chaos included, exited 0: nothing crashed
    let (run, dir) = run_stack(&spec);
    let (tilt, _) = tilt_after(&run, 3.0);
    let driver_log = std::fs::read_to_string(dir.join("driver.log")).unwrap_or_default();
    let rejected = counter(&run, "controller", "decode_errors")
        + counter(&run, "controller", "dimension_errors");
    eprintln!(
        "garbage: max tilt after 3 s {tilt:.4}; controller rejected {rejected}; {} undecodable logged; driver: {}",
        run.undecodable,
        driver_log.lines().last().unwrap_or("")
    );
    assert!(tilt < 0.01, "balanced through the garbage: {tilt}");
    assert!(
        rejected > 10_000,
        "the controller counted the garbage it rejected ({rejected})"
    );
    // every command the driver accepted came from the controller, decoded and valid
    let accepted = counter(&run, "driver", "accepted");
    let valid = run
        .commands
        .iter()
        .filter(|(_, c)| c.value.iter().all(|v| v.is_finite()))
        .count() as i64;
    assert!(
        accepted > 0 && accepted <= valid + 50,
        "accepted {accepted} of {valid} valid commands"
    );
    // the driver reports what it could not decode
    let undecodable: i64 = driver_log
        .rsplit("accepted, ")
        .next()
        .and_then(|t| t.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(-1);
    assert!(
        undecodable > 1000,
        "driver counted undecodable commands: {driver_log}"
    );
}

/// Runs an arm3 driver with `chaos command VALUES` as its only controller.
/// The run, the driver's log and how many commands the chaos tool says it sent (it
/// answers every state it sees, so a loaded machine sends fewer than 2000 in 2 s).
fn arm3_with_bad_controller(values: &str, extra: &[&str]) -> (Run, String, i64) {
    let _g = common::stack_lock();
    let sess = Session::new("bad");
    let logger = sess.logger("3.5");
    let driver = sess.arm3_driver("2.5");
    let vals = format!("--values={values}");
    let mut args = vec![
        "chaos",
        "command",
        "--robot",
        "arm3",
        &vals,
        "--duration-s",
        "2",
    ];
    args.extend_from_slice(extra);
    let chaos = sess.spawn("chaos", &args);
    sess.wait(vec![driver, chaos, logger]);
    let run = sess.read("arm3");
    let dlog = std::fs::read_to_string(sess.dir.join("driver.log")).unwrap_or_default();
    // "chaos command: N commands sent as source ..."
    let sent = reported(&sess.dir, "chaos", "commands sent");
    assert!(sent > 200, "the chaos tool answered the states ({sent})");
    (run, dlog, sent)
}

fn driver_modes(run: &Run) -> Vec<String> {
    let mut v: Vec<String> = run
        .status_modes
        .iter()
        .filter(|(_, n, _)| n.starts_with("driver"))
        .map(|(_, _, m)| m.clone())
        .collect();
    v.dedup();
    v
}

#[test]
fn nan_and_inf_commands_never_reach_the_motors() {
    for values in ["nan,0,0", "0,inf,0", "0,0,-inf"] {
        let (run, dlog, sent) = arm3_with_bad_controller(values, &[]);
        let modes = driver_modes(&run);
        let rejected = counter(&run, "driver", "rejected_nan");
        eprintln!(
            "{values}: driver modes {modes:?}; {sent} sent, {rejected} rejected; {}",
            dlog.lines().last().unwrap_or("")
        );
        // every one counted (the last heartbeat comes after the chaos tool has stopped)
        assert!(
            rejected * 100 >= sent * 95,
            "NaN/Inf counted: {rejected} of {sent}"
        );
        assert_eq!(counter(&run, "driver", "accepted"), 0);
        assert!(
            !modes.iter().any(|m| m == "active"),
            "never active: {modes:?}"
        );
        // the robot did not move: the sim stays frozen at its initial state until a
        // valid command, and every logged effort is finite
        for s in &run.states {
            assert!(s.effort.iter().all(|e| e.is_finite()));
            assert!((s.q[0] + 0.88).abs() < 1e-9, "no motion: {:?}", s.q);
        }
        let last = run
            .last_status
            .values()
            .find(|s| s.role == "driver")
            .expect("status");
        assert!(
            last.reason.contains("no valid command"),
            "status says why: {}",
            last.reason
        );
    }
}

#[test]
fn out_of_range_commands_are_clamped_to_the_effort_limit() {
    let (run, _, sent) = arm3_with_bad_controller("1e9,-1e9,0", &[]);
    let clamped = counter(&run, "driver", "clamped");
    eprintln!("out of range: {clamped} of {sent} commands clamped");
    assert!(clamped * 100 >= sent * 90, "{clamped} of {sent} clamped");
    let limit = [600.0, 400.0, 150.0]; // config/robots/arm3/safety.toml
    let mut saw_active = false;
    for s in run.states.iter().filter(|s| !s.safe_mode) {
        saw_active = true;
        for (e, l) in s.effort.iter().zip(limit) {
            assert!(e.abs() <= l + 1e-9, "effort {e} within {l}");
        }
    }
    assert!(saw_active);
}

#[test]
fn nan_setpoints_are_rejected_by_the_controller() {
    let _g = common::stack_lock();
    let sess = Session::new("nansp");
    let logger = sess.logger("3.5");
    let driver = sess.arm3_driver("2.5");
    let ctl = sess.spawn(
        "controller",
        &[
            "controller",
            "pct",
            "--robot",
            "arm3",
            "--duration-s",
            "2.5",
        ],
    );
    let bad = sess.spawn(
        "chaos",
        &[
            "chaos",
            "setpoint",
            "--robot",
            "arm3",
            "--values=nan,1.34,0.33",
            "--duration-s",
            "2",
        ],
    );
    sess.wait(vec![driver, ctl, bad, logger]);
    let run = sess.read("arm3");
    assert!(
        counter(&run, "controller", "dimension_errors") > 50,
        "NaN setpoints counted"
    );
    assert_eq!(run.commands.len(), 0, "no command from a NaN setpoint");
    assert!(!driver_modes(&run).iter().any(|m| m == "active"));
}

#[test]
fn a_stray_controller_makes_the_driver_go_safe_instead_of_mixing() {
    let _g = common::stack_lock();
    let sess = Session::new("stray");
    let logger = sess.logger("5");
    let driver = sess.arm3_driver("4");
    let ctl = sess.spawn(
        "controller",
        &[
            "controller",
            "pct",
            "--robot",
            "arm3",
            "--source-id",
            "1",
            "--duration-s",
            "4",
        ],
    );
    let brain = sess.spawn("brain", &["brain", "--robot", "arm3", "--duration-s", "4"]);
    std::thread::sleep(Duration::from_millis(1500));
    let stray = sess.spawn(
        "stray",
        &[
            "controller",
            "pct",
            "--robot",
            "arm3",
            "--source-id",
            "2",
            "--duration-s",
            "1",
        ],
    );
    sess.wait(vec![driver, ctl, brain, stray, logger]);
    let run = sess.read("arm3");
    let modes = driver_modes(&run);
    eprintln!(
        "stray controller: driver modes {modes:?}, conflicts {}",
        counter(&run, "driver", "conflicts")
    );
    assert!(counter(&run, "driver", "conflicts") >= 1);
    assert!(
        modes.iter().any(|m| m == "safe-conflict"),
        "status shows the conflict: {modes:?}"
    );
    // while in conflict the driver applied its safe command, not a mix: no active state
    // between the stray's first and last command
    let stray_cmds: Vec<i64> = run
        .commands
        .iter()
        .filter(|(_, c)| c.source_id == 2)
        .map(|(t, _)| *t)
        .collect();
    let (first, last) = (stray_cmds[0], *stray_cmds.last().expect("stray commands"));
    let mixed = run
        .states
        .iter()
        .zip(&run.state_log_utime)
        .filter(|(s, t)| **t > first + 3_000 && **t < last && !s.safe_mode)
        .count();
    assert_eq!(mixed, 0, "no state was driven by mixed commands");
}

#[test]
fn duplicated_reordered_and_time_warped_commands_are_handled() {
    let (run, dlog, sent) =
        arm3_with_bad_controller("0,0,0", &["--duplicate", "--reorder", "--clock-jump-s=-5"]);
    // every duplicate and every late half of a swapped pair is dropped as stale: each
    // pair of states answered is sent as m2, m2, m1, m1, of which only the first m2 is
    // fresh, so a quarter of what was sent is accepted and three quarters are stale.
    // Relative to what the chaos tool sent, not to the 1 kHz rate, which a loaded
    // machine does not keep (414 accepted in 2 s once in CI).
    let stale = counter(&run, "driver", "rejected_stale");
    let accepted = counter(&run, "driver", "accepted");
    eprintln!(
        "dup/reorder/clock jump: {sent} sent, {accepted} accepted, {stale} stale; {}",
        dlog.lines().last().unwrap_or("")
    );
    // two copies of every answer: twice the helper's floor
    assert!(sent > 400, "the chaos tool answered the states ({sent})");
    assert!(
        accepted * 100 >= sent * 20,
        "fresh commands still accepted ({accepted} of {sent})"
    );
    assert!(
        stale * 100 >= sent * 70,
        "duplicates and late halves counted as stale ({stale} of {sent})"
    );
    // a clock 5 s behind does not matter: the watchdog runs on receipt time
    assert!(driver_modes(&run).iter().any(|m| m == "active"));
    for s in &run.states {
        assert!(s.effort.iter().all(|e| e.is_finite() && e.abs() <= 600.0));
    }
}

#[test]
fn sigkill_each_role_in_turn_recovers_and_loses_no_logged_data() {
    let _g = common::stack_lock();
    let ns = NetNs::new("kill");
    let dir = tempfile::tempdir().expect("tempdir").keep();
    let run_dir = dir.join("run");
    let out = std::fs::File::create(dir.join("launch.log")).expect("log");
    let err = out.try_clone().expect("clone");
    let mut launch = ns
        .command(common::spine_bin())
        .args(["launch", "tests/launch/kill-in-turn.toml", "--run-folder"])
        .arg(&run_dir)
        .current_dir(common::stack::root())
        .stdin(std::process::Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .expect("launch");
    // only processes of this test's namespace, never by name host-wide
    let kill = |pattern: &str| {
        assert!(ns.kill_matching(pattern) > 0, "{pattern} was running");
    };
    let log = run_dir.join("run.lcmlog");
    let ch = Channels::for_robot("balancer");
    std::thread::sleep(Duration::from_secs(3));
    kill("spine controller lqr_derived --robot balancer");
    std::thread::sleep(Duration::from_secs(2));
    kill("spine brain --robot balancer");
    std::thread::sleep(Duration::from_secs(2));
    // what the logger wrote before its death must survive it
    let before = Run::from_log(&log, &ch).expect("log before the logger's kill");
    kill("spine logger --out");
    std::thread::sleep(Duration::from_secs(2));
    kill("spine driver sim --robot balancer");
    let st = launch.wait().expect("launch");
    let text = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    assert!(st.success(), "launch:\n{text}");
    for role in ["controller", "brain", "logger", "driver"] {
        assert!(
            text.contains(&format!("respawned {role}")),
            "{role} respawned:\n{text}"
        );
    }
    let after = Run::from_log(&log, &ch).expect("log after");
    assert!(
        after.damage.is_empty(),
        "the log is intact: {:?}",
        after.damage
    );
    // no data from before the logger's kill was lost: the same events lead the final log
    // a floor (7 s at 1 kHz would be 7000): there is something to compare
    assert!(before.states.len() > 2000, "{}", before.states.len());
    for (a, b) in before.states.iter().zip(&after.states) {
        assert_eq!((a.seq, &a.q), (b.seq, &b.q));
    }
    // the first controller's death: its last applied command stays in force at most 3
    // periods (each state names the command applied over the period it closes)
    let first_src = after.commands[0].1.source_id;
    let (_, in_force) = after
        .last_applied(first_src)
        .expect("the first controller's commands were applied");
    assert!(
        (1..=3).contains(&in_force),
        "the last command was in force for {in_force} periods"
    );
    // recovery was automatic: new controller and driver sessions took over
    let mut sources: Vec<i64> = after.commands.iter().map(|(_, c)| c.source_id).collect();
    sources.dedup();
    let mut sessions: Vec<i64> = after.commands.iter().map(|(_, c)| c.session_id).collect();
    sessions.dedup();
    assert!(
        sources.len() >= 2 && sessions.len() >= 2,
        "sources {sources:?}, sessions {sessions:?}"
    );
    let end = after.states.last().expect("states");
    eprintln!(
        "kill in turn: final tilt {:?}; {} states logged",
        &end.q[1..3],
        after.states.len()
    );
    assert!(
        end.q[1].abs() < 0.01 && end.q[2].abs() < 0.01,
        "upright at the end: {:?}",
        end.q
    );
}

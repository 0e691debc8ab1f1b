//! The stack as separate processes over LCM UDP multicast, each test inside a private
//! network namespace it creates: results agree with the same law and plant stepped
//! in-process, and a killed controller takes the driver to its safe mode in time.
//! The runs are serialised (one stack at a time) so that they do not compete for the
//! machine's two cores.

use crate::common;

use std::time::Duration;

use common::stack::{errors_of, in_process, run_stack, Session, StackSpec, ThreeHosts};
use spine::analysis::{self, Run};
use spine::msg::Channels;
use spine_controllers::scenario::Scenario;
use spine_sim::arm3::{QD_U, QD_UP, Q_P, Q_U};

fn close(lcm: f64, local: f64, rel: f64, abs: f64) -> bool {
    (lcm - local).abs() <= rel * local.abs() + abs
}

#[test]
fn balancer_over_lcm_matches_in_process() {
    let _g = common::stack_lock();
    let secs = 4.0;
    let spec = StackSpec::new(
        "balancer",
        "lqr_derived",
        "stand",
        &[0.0, 0.1, 0.1, 0.0],
        &[0.0; 4],
        secs,
    );
    let (run, _) = run_stack(&spec);
    let local = in_process(&spec);
    let (tilt, settle, _) = analysis::balancer_metrics(&run, 0.01);
    let local_tilt = local
        .iter()
        .map(|(_, q)| q[1].abs().max(q[2].abs()))
        .fold(0.0, f64::max);
    let local_settle = local
        .iter()
        .filter(|(_, q)| q[1].abs().max(q[2].abs()) >= 0.01)
        .map(|(t, _)| *t)
        .fold(0.0, f64::max);
    let settle = settle.expect("the run was commanded");
    eprintln!(
        "balancer: max tilt {tilt:.5} (in-process {local_tilt:.5}) rad, settling {settle:.3} (in-process {local_settle:.3}) s, {} states, {} commands",
        run.states.len(),
        run.commands.len()
    );
    assert!(
        run.commands.len() as f64 > 0.9 * secs * 1000.0,
        "commands at ~1 kHz"
    );
    assert!(
        close(tilt, local_tilt, 0.10, 1e-3),
        "max tilt over LCM {tilt} vs {local_tilt}"
    );
    assert!(
        close(settle, local_settle, 0.10, 0.02),
        "settling {settle} vs {local_settle}"
    );
    let last = run.states.last().expect("states");
    assert!(
        last.q[1].abs() < 0.01 && last.q[2].abs() < 0.01,
        "upright at the end"
    );
}

fn arm_run(
    robot: &str,
    law: &str,
    scenario: &str,
    q0: &[f64],
    qd0: &[f64],
    secs: f64,
    t_from: f64,
) {
    let mut spec = StackSpec::new(robot, law, scenario, q0, qd0, secs);
    spec.lockstep = true;
    let (run, _) = run_stack(&spec);
    let mut sc = Scenario::parse(robot, Some(scenario)).expect("scenario");
    let errs = run.tracking_errors(&mut sc).expect("errors");
    let t_end = errs.last().map_or(0.0, |e| e.0);
    assert!(
        t_end >= secs - 0.05,
        "the LCM run reached t = {t_end} s of {secs} s"
    );
    let lcm_max = analysis::max_abs_err(&errs, t_from, secs - 0.05);
    let local_errs = errors_of(&in_process(&spec), robot, scenario);
    let local_max = analysis::max_abs_err(&local_errs, t_from, secs - 0.05);
    if std::env::var_os("SPINE_DEBUG_STACK").is_some() {
        for (a, b) in errs.iter().zip(&local_errs).step_by(50) {
            eprintln!("t {:.3}/{:.3} lcm {:?} local {:?}", a.0, b.0, a.1, b.1);
        }
    }
    eprintln!("{robot} {law}: max |e| over LCM {lcm_max:.6?}, in-process {local_max:.6?}");
    for j in 0..lcm_max.len() {
        assert!(
            close(lcm_max[j], local_max[j], 0.10, 2e-4),
            "joint {j}: {} vs {}",
            lcm_max[j],
            local_max[j]
        );
    }
}

#[test]
fn arm3_pct_u4_over_lcm_matches_in_process() {
    let _g = common::stack_lock();
    arm_run("arm3", "pct", "line-u", &Q_U, &QD_U, 4.0, 0.0);
}

#[test]
fn arm3_pct_u5_perturbed_over_lcm_matches_in_process() {
    let _g = common::stack_lock();
    arm_run("arm3", "pct", "line-u", &Q_P, &QD_UP, 4.0, 0.0);
}

#[test]
fn arm3_pct_acc_a2_over_lcm_matches_in_process() {
    // the acceleration inner loop travels as MODE_ACCEL_LOOP with K4 and qdd*
    let _g = common::stack_lock();
    arm_run("arm3", "pct_acc", "line-a", &Q_U, &[0.0; 3], 1.05, 0.0);
}

#[test]
fn arm2_pd_plus_over_lcm_matches_in_process() {
    let _g = common::stack_lock();
    arm_run(
        "arm2",
        "pd_plus",
        "sinusoid",
        &[1.0, 0.5],
        &[-1.0, 1.0],
        5.0,
        1.0,
    );
}

#[test]
fn arm2_npd_plus_over_lcm_matches_in_process() {
    let _g = common::stack_lock();
    arm_run(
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
fn killed_controller_puts_the_driver_in_safe_mode_within_3_periods() {
    let _g = common::stack_lock();
    let sess = Session::new("kill");
    let logger = sess.logger("4");
    let driver = sess.arm3_driver("3");
    let mut controller = sess.spawn("controller", &["controller", "pct", "--robot", "arm3"]);
    let brain = sess.spawn("brain", &["brain", "--robot", "arm3", "--duration-s", "3"]);
    std::thread::sleep(Duration::from_millis(1500));
    controller.kill().expect("SIGKILL the controller");
    let _ = controller.wait();
    sess.wait(vec![driver, brain, logger]);
    let run = sess.read("arm3");
    // Count in control periods: every state reports the command applied over the period
    // it closes (joint_state_t.applied_seq), so the last command's periods in force are
    // the states that name it.
    let (_, last) = run.commands.last().expect("commands before the kill");
    let (seq, periods) = run
        .last_applied(last.source_id)
        .expect("the controller's commands were applied");
    let first_safe = run
        .states
        .iter()
        .find(|st| st.seq > last.state_seq && st.safe_mode)
        .expect("the driver reported safe mode after the controller died");
    eprintln!(
        "the last applied command (seq {seq}, the last sent was {}) was in force for \
         {periods} periods; the first safe state is {} (answered: {})",
        last.seq, first_safe.seq, last.state_seq
    );
    assert!(
        (1..=3).contains(&periods),
        "the last command was in force for {periods} periods"
    );
    // and the period after it was the safe mode's, with no command applied
    let i = run
        .states
        .iter()
        .rposition(|st| st.applied_seq == seq && st.applied_source_id == last.source_id)
        .expect("a state naming it");
    let next = run.states.get(i + 1).expect("a state after it");
    assert!(
        next.safe_mode && next.applied_seq == 0,
        "then safe: {next:?}"
    );
    let driver_status = run
        .last_status
        .values()
        .find(|s| s.role == "driver")
        .expect("driver status");
    assert_eq!(
        driver_status.mode_name, "safe-watchdog",
        "status says why: {}",
        driver_status.reason
    );
    assert!(driver_status.reason.contains("watchdog"));
}

#[test]
fn three_hosts_through_deputies_balance_and_respawn() {
    let _g = common::stack_lock();
    let three = ThreeHosts::new();
    let dir = three.dir.clone();
    let run_dir = dir.join("run");
    let mut launch = three.launch(
        &[
            "tests/launch/multihost.toml",
            "--run-folder",
            run_dir.to_str().expect("utf8"),
        ],
        "launch.log",
    );
    // Kill the planner on the brain host mid-run; its deputy must respawn it.
    std::thread::sleep(Duration::from_secs(4));
    // the remote driver and controller run at the launch file's real-time priority
    for (host, role) in [(2, "driver sim"), (1, "controller lqr_derived")] {
        let pids = three.hosts[host].pids_matching(&format!("spine {role} --robot balancer"));
        let pid = pids
            .first()
            .unwrap_or_else(|| panic!("no {role} running"))
            .to_string();
        let policy = std::process::Command::new("chrt")
            .args(["-p", &pid])
            .output()
            .expect("chrt -p");
        let policy = String::from_utf8_lossy(&policy.stdout);
        assert!(
            policy.contains("SCHED_FIFO") && policy.contains(": 50"),
            "{role} (pid {pid}) runs as: {policy}"
        );
    }
    let killed = three.hosts[0].kill_matching("spine brain --robot balancer");
    assert_eq!(killed, 1, "the brain process was running");
    let st = launch.wait().expect("wait launch");
    three.stop();
    let out = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    assert!(st.success(), "launch failed:\n{out}");
    eprintln!("{out}");
    assert!(
        out.contains("brain respawned on brain"),
        "respawn reported:\n{out}"
    );
    for name in ["driver", "controller", "logger"] {
        assert!(
            out.contains(&format!("{name:<12} stopped by its deputy")),
            "{name} stopped cleanly:\n{out}"
        );
    }
    let run = Run::from_log(
        &run_dir.join("run.lcmlog"),
        &Channels::for_robot("balancer"),
    )
    .expect("the logger on the brain host wrote the log");
    let (tilt, settle, _) = analysis::balancer_metrics(&run, 0.01);
    let last = run.states.last().expect("states crossed the switch");
    eprintln!(
        "three hosts: {} states, {} commands, max tilt {tilt:.4} rad, settled at {settle:?} s",
        run.states.len(),
        run.commands.len()
    );
    // Counts, not a rate: every state crossed the switch to the controller and nearly
    // every one was answered back across it. (On a loaded 2-core machine the 1 kHz driver
    // ticks slower, 3994 states in 8 s once in CI; a rate is `spine bench stack`'s subject.)
    assert!(run.states.len() > 2000, "states crossed the switch");
    assert!(
        run.commands.len() * 10 >= run.states.len() * 9,
        "commands crossed the switch: {} for {} states",
        run.commands.len(),
        run.states.len()
    );
    assert!(
        last.q[1].abs() < 0.01 && last.q[2].abs() < 0.01,
        "upright at the end"
    );
}

#[test]
fn relaunching_twice_against_the_same_three_deputies_runs_every_process() {
    let _g = common::stack_lock();
    let three = ThreeHosts::new();
    let dir = three.dir.clone();
    // one launch, then two relaunches against the same running deputies (a relaunch
    // used to get 1 of the 4 processes running: the deputies kept their old entries)
    let mut outs = Vec::new();
    for k in 1..=3 {
        let run_dir = dir.join(format!("run{k}"));
        let mut launch = three.launch(
            &[
                "tests/launch/multihost.toml",
                "--duration-s",
                "4",
                "--no-summary",
                "--run-folder",
                run_dir.to_str().expect("utf8"),
            ],
            &format!("launch{k}.log"),
        );
        let st = launch.wait().expect("wait launch");
        let out = std::fs::read_to_string(dir.join(format!("launch{k}.log"))).unwrap_or_default();
        eprintln!("launch {k}:\n{out}");
        assert!(st.success(), "launch {k} failed ({st}):\n{out}");
        assert!(out.contains("4/4 processes running"), "launch {k}:\n{out}");
        for name in ["logger", "driver", "controller", "brain"] {
            assert!(
                out.contains(&format!("{name:<12} stopped by its deputy")),
                "launch {k}: {name} stopped cleanly:\n{out}"
            );
        }
        // the stack really ran: the logger on the brain host recorded this run's commands
        let run = Run::from_log(
            &run_dir.join("run.lcmlog"),
            &Channels::for_robot("balancer"),
        )
        .unwrap_or_else(|e| panic!("launch {k}: no log: {e:#}\n{out}"));
        assert!(
            run.commands.len() > 1000,
            "launch {k}: {} commands logged",
            run.commands.len()
        );
        outs.push(out);
    }
    let deputies = three.stop();
    for (name, log) in ["brain", "cerebellum", "actuators"].iter().zip(&deputies) {
        assert_eq!(
            log.matches("orders of a new launch").count(),
            3,
            "deputy {name}:\n{log}"
        );
    }
    // every process was started once per launch on its host
    let starts =
        |host: usize, name: &str| deputies[host].matches(&format!("started {name} ")).count();
    assert_eq!(starts(0, "logger"), 3, "{}", deputies[0]);
    assert_eq!(starts(0, "brain"), 3, "{}", deputies[0]);
    assert_eq!(starts(1, "controller"), 3, "{}", deputies[1]);
    assert_eq!(starts(2, "driver"), 3, "{}", deputies[2]);
}

#[test]
fn controller_first_then_driver_restarted_mid_run_recovers() {
    let _g = common::stack_lock();
    let sess = Session::new("order");
    let logger = sess.logger("30");
    // controller and brain first: they wait for a driver
    let controller = sess.spawn(
        "controller",
        &[
            "controller",
            "lqr_derived",
            "--robot",
            "balancer",
            "--duration-s",
            "30",
        ],
    );
    let brain = sess.spawn(
        "brain",
        &["brain", "--robot", "balancer", "--duration-s", "30"],
    );
    std::thread::sleep(Duration::from_millis(1000));
    let mut first = sess.spawn(
        "driver1",
        &[
            "driver",
            "sim",
            "--robot",
            "balancer",
            "--q0",
            "0,0.1,0.1,0",
        ],
    );
    std::thread::sleep(Duration::from_millis(3000));
    // the driver dies mid-run and comes back (a new session, from the initial tilt again)
    first.kill().expect("SIGKILL the driver");
    let _ = first.wait();
    std::thread::sleep(Duration::from_millis(200));
    let second = sess.spawn(
        "driver2",
        &[
            "driver",
            "sim",
            "--robot",
            "balancer",
            "--q0",
            "0,0.1,0.1,0",
            "--run-s",
            "3",
            "--duration-s",
            "20",
        ],
    );
    // 3 s of commanded run after the restart, then a clean stop of the rest
    sess.wait(vec![second]);
    sess.stop(vec![controller, brain], logger);
    let run = sess.read("balancer");
    let mut sessions: Vec<i64> = run.commands.iter().map(|(_, c)| c.session_id).collect();
    sessions.dedup();
    assert_eq!(sessions.len(), 2, "commands answered both driver sessions");
    let second_session = sessions[1];
    let answered_second = run
        .commands
        .iter()
        .filter(|(_, c)| c.session_id == second_session)
        .count();
    assert!(
        answered_second > 2500,
        "the second driver was commanded ({answered_second})"
    );
    assert_eq!(run.counter("controller", "session_changes"), Some(1));
    let last = run.states.last().expect("states");
    assert!(
        last.q[1].abs() < 0.01 && last.q[2].abs() < 0.01,
        "upright again after the restart: {:?}",
        last.q
    );
}

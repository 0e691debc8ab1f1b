//! A URDF arm over LCM in a private namespace: the UR5e of config/robots/ur5e (6 joints)
//! with the simulated driver in lock-step, a generic law on its rigid-body model and the
//! brain's waypoints; then offline replay of the log through the same law.
//!
//! - `computed_torque` follows config/robots/ur5e/waypoints.toml: max |e| < 1e-3 rad;
//! - `pd_gravity` holds a pose against gravity: steady error < 1e-3 rad;
//! - `gravity_comp` leaves the arm where it was put: drift < 1e-3 rad over 5 s;
//! - every logged command of the computed-torque run is reproduced exactly offline.

use crate::common::stack::logs;
use crate::common::stack::Session;
use crate::common::{self, csv, spine_bin};
use spine::analysis;
use spine::urdf_robot::UrdfSpec;
use std::process::Command;

const URDF: &str = "config/robots/ur5e/ur5e.urdf";
const WAYPOINTS: &str = "config/robots/ur5e/waypoints.toml";
const Q0: [f64; 6] = [0.0, -1.2, 1.0, -0.5, 0.5, 0.0];

/// Runs driver (lock-step, `run_s` of simulated time), controller `law` and, with
/// `waypoints`, the brain; returns the session (its log in `sess.log`).
fn run(tag: &str, law: &str, waypoints: Option<&str>, qd0: f64, run_s: f64) -> Session {
    let root = common::python::root();
    let urdf = root.join(URDF);
    let urdf = urdf.to_str().expect("utf-8");
    let sess = Session::new(tag);
    let logger = sess.logger("60");
    let q0 = format!("--q0={}", csv(&Q0));
    let qd0 = format!("--qd0={}", csv(&[qd0; 6]));
    let run_s = run_s.to_string();
    let driver = sess.spawn(
        "driver",
        &[
            "driver",
            "sim",
            "--urdf",
            urdf,
            &q0,
            &qd0,
            "--lockstep",
            "--run-s",
            &run_s,
            "--duration-s",
            "60",
        ],
    );
    let mut cargs = vec!["controller", law, "--urdf", urdf, "--duration-s", "60"];
    if waypoints.is_none() {
        cargs.push("--hold-without-setpoint");
    }
    let mut others = vec![sess.spawn("controller", &cargs)];
    if let Some(w) = waypoints {
        let w = root.join(w);
        let w = w.to_str().expect("utf-8").to_string();
        others.push(sess.spawn(
            "brain",
            &[
                "brain",
                "--urdf",
                urdf,
                "--waypoints",
                &w,
                "--duration-s",
                "60",
            ],
        ));
    }
    sess.wait(vec![driver]);
    sess.stop(others, logger);
    sess
}

#[test]
fn computed_torque_follows_waypoints_and_replays_exactly() {
    let _g = common::stack_lock();
    let sess = run("urdf-ct", "computed_torque", Some(WAYPOINTS), 0.0, 6.0);
    let run = sess.read("ur5e");
    assert!(
        run.commands.len() > 5000,
        "{} commands\n{}",
        run.commands.len(),
        logs(&sess.dir)
    );
    let root = common::python::root();
    let spec = UrdfSpec {
        urdf: root.join(URDF),
        joints: None,
        lock: Vec::new(),
    };
    let (mut sc, _) =
        spine::node::brain::waypoint_scenario(&spec, &root.join(WAYPOINTS)).expect("plans");
    let errs = run.tracking_errors(&mut sc).expect("errors");
    let t_end = errs.last().map_or(0.0, |e| e.0);
    assert!(t_end > 5.9, "the run reached t = {t_end} s");
    let max = analysis::max_abs_err(&errs, 0.0, f64::INFINITY);
    eprintln!(
        "UR5e computed_torque over LCM: max |e| per joint {} rad",
        analysis::sci(&max)
    );
    assert!(max.iter().all(|e| *e < 1e-3), "{max:?}");
    // the arm moved: the waypoints are up to 0.8 rad apart
    let moved = run
        .states
        .iter()
        .map(|s| (s.q[0] - Q0[0]).abs())
        .fold(0.0, f64::max);
    assert!(moved > 0.5, "shoulder moved {moved} rad");

    let out = Command::new(spine_bin())
        .args(["replay", "--offline"])
        .arg(&sess.log)
        .args(["--law", "computed_torque", "--urdf"])
        .arg(root.join(URDF))
        .output()
        .expect("replay runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    assert!(out.status.success(), "{text}");
    assert!(text.contains("reproduced within tolerance 0e0"), "{text}");
    assert!(text.contains("not reproduced: 0,"), "{text}");
    let diffs: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("max |diff| joint"))
        .collect();
    assert_eq!(diffs.len(), 6, "{text}");
    assert!(diffs.iter().all(|l| l.ends_with(": 0e0")), "{text}");
    // every logged command was compared (the logger started first)
    let head = text
        .lines()
        .find(|l| l.contains("logged commands"))
        .expect("summary line");
    let nums: Vec<u64> = head
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    let (logged, compared) = (nums[2], nums[4]);
    assert!(compared + 5 >= logged && compared > 5000, "{head}");
}

/// The largest |q(t) − Q0| over the run's states from `t0_s` on, per joint.
fn drift(sess: &Session, t0_s: f64) -> Vec<f64> {
    let run = sess.read("ur5e");
    assert!(
        run.commands.len() > 3000,
        "{} commands\n{}",
        run.commands.len(),
        logs(&sess.dir)
    );
    let mut worst = vec![0.0f64; 6];
    for s in run.states.iter().filter(|s| s.t_s >= t0_s) {
        for j in 0..6 {
            worst[j] = worst[j].max((s.q[j] - Q0[j]).abs());
        }
    }
    worst
}

#[test]
fn pd_gravity_holds_a_pose_and_gravity_comp_stays_put() {
    let _g = common::stack_lock();
    // no brain: the controller holds the first state (the pose the arm is put in), here
    // knocked at 0.2 rad/s on every joint; the error after 2 s is what stays
    let sess = run("urdf-pdg", "pd_gravity", None, 0.2, 4.0);
    let e = drift(&sess, 2.0);
    eprintln!(
        "UR5e pd_gravity: steady error per joint {} rad",
        analysis::sci(&e)
    );
    assert!(e.iter().all(|x| *x < 1e-3), "{e:?}");
    let sess = run("urdf-gc", "gravity_comp", None, 0.0, 5.0);
    let e = drift(&sess, 0.0);
    eprintln!(
        "UR5e gravity_comp: drift over 5 s per joint {} rad",
        analysis::sci(&e)
    );
    assert!(e.iter().all(|x| *x < 1e-3), "{e:?}");
}

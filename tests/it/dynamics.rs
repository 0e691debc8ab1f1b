//! `spine dynamics` against pinocchio (PyPI `pin`, in a venv under target/) on URDFs of
//! PyPI's example-robot-data: serial arms, continuous joints (kinova, the continuous double
//! pendulum, tiago's wheels), prismatic joints (tiago's torso, panda's fingers, locked
//! with their mimic twin) and a 48-joint tree (tiago); plus the papers' arms in
//! config/robots/. M, g, C v + g, ABA and every link's pose must agree to 1e-9
//! (tests/python/pinocchio_dynamics.py says how).

use crate::common::{python, spine_bin};
use std::process::Command;

const ROBOTS: &[&str] = &[
    "ur_description/urdf/ur5_robot.urdf",
    "panda_description/urdf/panda.urdf",
    "kinova_description/robots/kinova.urdf",
    "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
    "tiago_description/robots/tiago.urdf",
    "so_arm_description/urdf/so101.urdf",
    "xarm_description/urdf/xarm7.urdf",
    "z1_description/urdf/z1.urdf",
];

#[test]
fn spine_dynamics_equals_pinocchio() {
    python::ensure_rbd_venv().unwrap_or_else(|why| panic!("pinocchio is needed here: {why}"));
    let data = python::example_robot_data().unwrap_or_else(|why| panic!("{why}"));
    let root = python::root();
    let mut urdfs: Vec<String> = ROBOTS
        .iter()
        .map(|r| data.join(r).display().to_string())
        .collect();
    for own in ["arm2", "arm3"] {
        urdfs.push(
            root.join(format!("config/robots/{own}/{own}.urdf"))
                .display()
                .to_string(),
        );
    }
    let out = Command::new(python::rbd_venv().join("bin/python"))
        .arg(root.join("tests/python/pinocchio_dynamics.py"))
        .arg(spine_bin())
        .arg("5")
        .args(&urdfs)
        .output()
        .expect("python runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per robot"))
        .collect();
    assert_eq!(lines.len(), urdfs.len(), "every robot reported");
    for r in &lines {
        assert_eq!(r["ok"], true, "{r}");
    }
    assert!(out.status.success());
    // the set covers what the check is for
    let dof = |name: &str| {
        lines
            .iter()
            .find(|r| r["urdf"].as_str().is_some_and(|u| u.contains(name)))
            .and_then(|r| r["dof"].as_u64())
    };
    assert_eq!(dof("ur5_robot"), Some(6));
    assert_eq!(dof("panda.urdf"), Some(7), "the fingers are locked");
    assert!(dof("tiago.urdf").is_some_and(|n| n > 40));
}

fn dynamics(args: &[&str]) -> std::process::Output {
    Command::new(spine_bin())
        .arg("dynamics")
        .args(args)
        .output()
        .expect("spine runs")
}

#[test]
fn spine_dynamics_prints_every_term_and_refuses_bad_input_clearly() {
    let arm3 = python::root().join("config/robots/arm3/arm3.urdf");
    let arm3 = arm3.to_str().expect("utf-8 path");
    let out = dynamics(&["--urdf", arm3, "--q=0.1,-0.2,0.3", "--v=1,0,0", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["joints"], serde_json::json!(["q1", "q2", "q3"]));
    for key in ["M", "g", "bias", "qdd"] {
        assert_eq!(v[key].as_array().map(Vec::len), Some(3), "{key}");
    }
    assert!(v["fk"]["hand"]["xyz"].is_array() && v["fk"]["hand"]["quat_xyzw"].is_array());
    // with v = 0 the bias is the gravity
    let out = dynamics(&["--urdf", arm3, "--q=0.1,-0.2,0.3", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["g"], v["bias"]);

    for (args, words) in [
        (
            vec!["--urdf", arm3, "--q=0.1,0.2"],
            "--q has 2 values; the robot has 3 actuated joints (q1, q2, q3)",
        ),
        (vec!["--urdf", arm3, "--q=nan,0,0"], "must be between"),
        (
            vec!["--urdf", arm3, "--joints=q1,elbow"],
            "no joint `elbow`",
        ),
        (
            vec!["--urdf", arm3, "--joints=q2", "--lock=q1"],
            "NAME=VALUE",
        ),
        (
            vec!["--urdf", arm3, "--gravity=0,0"],
            "--gravity needs 3 values",
        ),
        (
            vec!["--urdf", "/nonexistent/robot.urdf"],
            "/nonexistent/robot.urdf: cannot read",
        ),
    ] {
        let out = dynamics(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains(words),
            "{args:?}: {err:?} should say {words:?}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

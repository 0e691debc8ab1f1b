//! Plant-level tests: construction (by name and from config/robots/*/plant.toml), command
//! validation, divergence reporting, 4th-order convergence of RK4 with zero-order hold
//! (acceptance test 7), the Karnopp stick model, the acceleration inner loop versus its naive
//! sampled version, and the balancer's wheel/heading kinematics and free-wheel mode.

use nalgebra::{Vector2, Vector3};
use spine_sim::arm2::Arm2;
use spine_sim::arm3::{Arm3, QD_U, Q_U};
use spine_sim::balancer::Balancer;
use spine_sim::config::{plant_from_file, plant_toml_path, Arm2Config, Arm3Config, BalancerConfig};
use spine_sim::plants::{by_name, Arm2Plant, Arm3Plant, BalancerPlant};
use spine_sim::{ActuatorCommand, PlantError, SimPlant};
use std::path::Path;

fn repo_root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

#[test]
fn by_name_builds_each_plant() {
    for (name, n_act, n_joints) in [("arm3", 3, 3), ("arm2", 2, 2), ("balancer", 2, 4)] {
        let mut p = by_name(name).expect("known robot");
        assert_eq!(p.name(), name);
        assert_eq!(p.actuator_count(), n_act);
        assert_eq!(p.joint_names().len(), n_joints);
        p.reset(&vec![0.0; n_joints], &vec![0.0; n_joints])
            .expect("reset");
        let cmd = if name == "balancer" {
            ActuatorCommand::Acceleration(vec![0.0; 2])
        } else {
            ActuatorCommand::Torque(vec![0.0; n_act])
        };
        p.step(&cmd, 1e-3).expect("step");
        assert!((p.time_s() - 1e-3).abs() < 1e-15);
        assert_eq!(p.sample().position.len(), n_joints);
    }
    assert!(by_name("arm4").is_err());
}

#[test]
fn config_files_load_and_match_paper_defaults() {
    for robot in ["arm3", "arm2", "balancer"] {
        let path = plant_toml_path(repo_root(), robot);
        let p = plant_from_file(&path).unwrap_or_else(|e| panic!("{robot}: {e}"));
        assert_eq!(p.name(), robot);
    }
    let s = std::fs::read_to_string(plant_toml_path(repo_root(), "arm3")).expect("file");
    let c = Arm3Config::from_toml_str(&s).expect("valid");
    assert_eq!(c.plant, spine_sim::arm3::Arm3Params::paper());
    assert_eq!(c.motor.len(), 3);
    // motors sized above the worst static gravity torque, computed from the model
    let arm = Arm3::paper();
    let worst = arm.gravity(&Vector3::zeros());
    for i in 0..3 {
        assert!(c.motor[i].peak_joint_torque_nm() > 1.4 * worst[i].abs());
    }
    let s = std::fs::read_to_string(plant_toml_path(repo_root(), "arm2")).expect("file");
    assert_eq!(
        Arm2Config::from_toml_str(&s).expect("valid").plant,
        spine_sim::arm2::Arm2Params::paper()
    );
    let s = std::fs::read_to_string(plant_toml_path(repo_root(), "balancer")).expect("file");
    let b = BalancerConfig::from_toml_str(&s).expect("valid");
    assert_eq!(b.plant, spine_sim::balancer::BalancerParams::paper());
    assert!(b.imu.is_some());
    // wrong robot, bad TOML, missing motors, NaN parameter, missing file
    assert!(Arm2Config::from_toml_str(&s).is_err());
    assert!(spine_sim::config::plant_from_toml_str("robot = [").is_err());
    let no_motor = s.replace("[[motor]]", "[[motorx]]");
    assert!(BalancerConfig::from_toml_str(&no_motor).is_err());
    let nan = s.replace("m2_kg = 10.0", "m2_kg = nan");
    assert!(BalancerConfig::from_toml_str(&nan).is_err());
    assert!(plant_from_file(Path::new("/nonexistent/plant.toml")).is_err());
}

use spine_sim::Manipulator;

#[test]
fn commands_are_validated() {
    let mut p = Arm3Plant::new(Arm3::paper());
    assert_eq!(
        p.step(&ActuatorCommand::Torque(vec![0.0; 2]), 1e-3),
        Err(PlantError::Dimension {
            expected: 3,
            got: 2
        })
    );
    assert_eq!(
        p.step(&ActuatorCommand::Torque(vec![0.0, f64::NAN, 0.0]), 1e-3),
        Err(PlantError::NonFinite)
    );
    assert!(matches!(
        p.step(&ActuatorCommand::Velocity(vec![0.0; 3]), 1e-3),
        Err(PlantError::Unsupported(_))
    ));
    assert!(matches!(
        p.step(&ActuatorCommand::Torque(vec![0.0; 3]), f64::NAN),
        Err(PlantError::BadTimeStep { .. })
    ));
    assert!(p.reset(&[0.0; 3], &[0.0; 2]).is_err());
    assert!(p.reset(&[0.0, f64::INFINITY, 0.0], &[0.0; 3]).is_err());
    let mut b = BalancerPlant::new(Balancer::paper());
    assert!(matches!(
        b.step(&ActuatorCommand::Torque(vec![0.0; 2]), 1e-3),
        Err(PlantError::Unsupported(_))
    ));
    assert!(b
        .step(&ActuatorCommand::Acceleration(vec![0.0; 3]), 1e-3)
        .is_err());
    let mut a2 = Arm2Plant::new(Arm2::paper());
    assert!(a2
        .step(&ActuatorCommand::Torque(vec![f64::INFINITY, 0.0]), 1e-3)
        .is_err());
}

#[test]
fn divergence_is_reported_and_state_kept_finite() {
    let mut p = Arm3Plant::new(Arm3::paper());
    let mut err = None;
    for _ in 0..50 {
        if let Err(e) = p.step_torque(&Vector3::new(1e200, -1e200, 1e200), 1e-3) {
            err = Some(e);
            break;
        }
    }
    assert!(matches!(err, Some(PlantError::Diverged { .. })), "{err:?}");
    assert!(p.q().iter().chain(p.qd().iter()).all(|v| v.is_finite()));
}

/// Acceptance test 7: RK4 with the torque held per period converges at 4th order.
#[test]
fn rk4_zoh_fourth_order_on_arm3() {
    let run = |sub: usize| {
        let mut p = Arm3Plant::new(Arm3::paper()).with_substeps(sub);
        p.set_state(&Vector3::from(Q_U), &Vector3::from(QD_U))
            .expect("finite");
        let period = 0.02;
        for k in 0..25 {
            let t = k as f64 * period;
            let tau = Vector3::new(100.0 + 20.0 * (3.0 * t).sin(), 40.0, 5.0 * (5.0 * t).cos());
            p.step_torque(&tau, period).expect("finite");
        }
        let mut s = p.q().as_slice().to_vec();
        s.extend_from_slice(p.qd().as_slice());
        s
    };
    let reference = run(256);
    let err = |sub: usize| {
        run(sub)
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let (e1, e2, e4) = (err(1), err(2), err(4));
    let (r1, r2) = (e1 / e2, e2 / e4);
    eprintln!("arm3 RK4+ZOH errors {e1:e} {e2:e} {e4:e}, ratios {r1:.2} {r2:.2}");
    assert!(
        (12.0..20.0).contains(&r1) && (12.0..20.0).contains(&r2),
        "{e1} {e2} {e4}: {r1} {r2}"
    );
}

#[test]
fn arm2_sticks_below_static_friction_and_breaks_away_above() {
    // at q = (0.1, 0.3) gravity is below both static levels: the arm stays put
    let mut p = Arm2Plant::new(Arm2::paper());
    let q0 = Vector2::new(0.1, 0.3);
    p.set_state(&q0, &Vector2::zeros()).expect("finite");
    let arm = Arm2::paper();
    let g = arm.gravity(&q0);
    assert!(g[0] < 7.17 && g[1] < 1.724);
    for _ in 0..2000 {
        p.step_torque(&Vector2::zeros(), 1e-3).expect("finite");
    }
    assert!((p.q() - q0).abs().max() < 1e-4, "crept to {}", p.q());
    // without Coulomb friction it swings
    let mut f = Arm2Plant::new(Arm2::paper()).with_stick(None);
    f.set_state(&q0, &Vector2::zeros()).expect("finite");
    for _ in 0..500 {
        f.step_torque(&Vector2::zeros(), 1e-3).expect("finite");
    }
    assert!((f.q() - q0).abs().max() > 0.01);
    // a torque on joint 1 just above static friction plus gravity breaks it away (positive
    // direction uses θ8+ = 7.170), just below does not
    for (extra, moves) in [(-0.3, false), (0.3, true)] {
        let mut p = Arm2Plant::new(Arm2::paper());
        p.set_state(&Vector2::zeros(), &Vector2::zeros())
            .expect("finite");
        for _ in 0..300 {
            p.step_torque(&Vector2::new(7.170 + extra, 0.0), 1e-3)
                .expect("finite");
        }
        assert_eq!(p.q()[0].abs() > 1e-3, moves, "extra {extra}: q = {}", p.q());
    }
    // asymmetric: −7.5 N·m is above θ8+ but below θ8− = 8.049, so it does not move
    let mut p = Arm2Plant::new(Arm2::paper());
    for _ in 0..300 {
        p.step_torque(&Vector2::new(-7.5, 0.0), 1e-3)
            .expect("finite");
    }
    assert!(p.q()[0].abs() < 1e-3);
}

#[test]
fn accel_loop_is_stable_where_naive_sampled_feedback_diverges() {
    // hold the start pose with gravity compensation, K4 = (25, 20, 10), q̈* = 0
    let arm = Arm3::paper();
    let q0 = Vector3::from(Q_U);
    let k4 = Vector3::new(25.0, 20.0, 10.0);
    let (kp, kd) = (
        Vector3::new(230.0, 150.0, 40.0),
        Vector3::new(25.0, 20.0, 10.0),
    );
    let law = |q: &Vector3<f64>, qd: &Vector3<f64>| {
        arm.gravity(&q0) - kp.component_mul(&(q - q0)) - kd.component_mul(qd)
    };
    let start = (q0 + Vector3::new(0.05, -0.05, 0.05), Vector3::zeros());
    // inner loop in the amplifier
    let mut p = Arm3Plant::new(Arm3::paper());
    p.set_state(&start.0, &start.1).expect("finite");
    for _ in 0..20000 {
        let u0 = law(&p.q(), &p.qd());
        p.step_accel_loop(&u0, &k4, &Vector3::zeros(), 1e-3)
            .expect("stable");
    }
    assert!(
        (p.q() - q0).abs().max() < 1e-3,
        "accel loop did not settle: {}",
        p.q()
    );
    // naive: feed back the previous sample's measured acceleration
    let mut n = Arm3Plant::new(Arm3::paper());
    n.set_state(&start.0, &start.1).expect("finite");
    let mut blew_up = false;
    for _ in 0..2000 {
        let u = law(&n.q(), &n.qd()) - k4.component_mul(&n.qdd());
        if n.step_torque(&u, 1e-3).is_err() || (n.q() - q0).abs().max() > 10.0 {
            blew_up = true;
            break;
        }
    }
    assert!(
        blew_up,
        "naive sampled acceleration feedback unexpectedly stable"
    );
}

#[test]
fn balancer_wheels_heading_and_free_mode() {
    let b = Balancer::paper();
    let w = b.params.track_width_m;
    // upright at rest with zero input stays upright (equilibrium)
    let mut p = BalancerPlant::new(b.clone());
    for _ in 0..100 {
        p.step_axle_accel(0.0, 1e-3).expect("finite");
    }
    assert!(p.position().abs().max() < 1e-12);
    // differential: a_R − a_L = 0.2 over 1 s gives ψ = ½ (0.2 / W) t², ẍ = mean
    let mut p = BalancerPlant::new(b.clone());
    let sat = nalgebra::SVector::<f64, 4>::zeros();
    p.set_state(&sat, &sat).expect("finite");
    let u = Balancer::wheel_split(0.0, -0.1); // u_rot < 0 → a_R > a_L → ψ̈ > 0
    assert_eq!(u, [-0.1, 0.1]);
    for _ in 0..1000 {
        p.step_wheel_accel(u, 1e-3).expect("finite");
    }
    let psi_want = 0.5 * (0.2 / w) * 1.0;
    assert!(
        (p.position()[3] - psi_want).abs() < 1e-9,
        "{}",
        p.position()[3]
    );
    assert!(p.position()[0].abs() < 1e-12);
    // encoders: wheel angles move in opposite directions
    let [l, r] = p.wheel_angles();
    assert!(l < 0.0 && r > 0.0 && (l + r).abs() < 1e-9);
    // Disabled: wheels free; from a small tilt the body falls (upright is unstable), the
    // motors apply nothing
    let mut f = BalancerPlant::new(b);
    f.reset(&[0.0, 0.05, 0.05, 0.0], &[0.0; 4]).expect("finite");
    for _ in 0..100 {
        f.step(&ActuatorCommand::Disabled, 1e-3).expect("finite");
    }
    let s = f.sample();
    assert!(s.position[1] > 0.1, "{s:?}");
    assert!(s.velocity[0] != 0.0, "free axle should move: {s:?}");
    assert_eq!(s.effort[0], 0.0);
}

//! With no damping and no input, the UR5e of config/robots/ur5e (a 6-DOF URDF arm) keeps its
//! mechanical energy: relative drift below 1e-6 over 10 s with the adaptive Dormand–Prince
//! (the issue's acceptance 2), and the RK4 plant the simulated driver steps (1 kHz, 4
//! substeps) stays close too.

use nalgebra::SVector;
use spine_sim::integrate::{dopri5, DopriOptions};
use spine_sim::rigid_plant::RigidBodyPlant;
use spine_sim::{ActuatorCommand, SimPlant};
use spine_urdf::{Robot, Selection};
use std::path::PathBuf;

fn ur5e() -> Robot {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/robots/ur5e/ur5e.urdf");
    Robot::load(&path, &Selection::default()).unwrap_or_else(|e| panic!("{e}"))
}

const Q0: [f64; 6] = [0.3, -1.2, 1.0, -0.5, 0.8, 0.2];
const V0: [f64; 6] = [0.5, -0.4, 0.9, 1.5, -1.0, 2.0];

#[test]
fn a_6_dof_urdf_arm_keeps_its_energy_under_the_adaptive_integrator() {
    let mut dynamics = ur5e().dynamics();
    let x0 = SVector::<f64, 12>::from_iterator(Q0.into_iter().chain(V0));
    let e0 = dynamics.energy(&Q0, &V0).expect("sizes");
    // the scale the drift is measured against: the kinetic energy plus |V| at the start
    let kinetic = {
        let mut d = ur5e().dynamics();
        let mut m = nalgebra::DMatrix::zeros(6, 6);
        d.mass(&Q0, &mut m).expect("sizes");
        let v = nalgebra::DVector::from_row_slice(&V0);
        0.5 * (v.transpose() * &m * &v)[0]
    };
    let scale = kinetic + (e0 - kinetic).abs();
    let opts = DopriOptions {
        rtol: 1e-11,
        atol: 1e-12,
        ..Default::default()
    };
    let zero = [0.0; 6];
    let mut qdd = [0.0; 6];
    let mut f = |_t: f64, x: &SVector<f64, 12>| {
        let (q, v) = (&x.as_slice()[..6], &x.as_slice()[6..]);
        // sizes are fixed above; an error would be a bug, seen as NaN by the integrator
        if dynamics.forward(q, v, &zero, &mut qdd).is_err() {
            qdd = [f64::NAN; 6];
        }
        SVector::<f64, 12>::from_iterator(v.iter().copied().chain(qdd))
    };
    let mut x = x0;
    let mut check = ur5e().dynamics();
    let mut worst: f64 = 0.0;
    for k in 0..10 {
        x = dopri5(&mut f, k as f64, &x, k as f64 + 1.0, &opts)
            .expect("integrates")
            .x;
        let e = check
            .energy(&x.as_slice()[..6], &x.as_slice()[6..])
            .expect("sizes");
        worst = worst.max((e - e0).abs() / scale);
    }
    eprintln!("UR5e, 10 s, Dormand–Prince: relative energy drift {worst:.2e} (scale {scale:.3} J)");
    assert!(worst < 1e-6, "relative drift {worst:e}");
}

#[test]
fn the_rk4_plant_keeps_its_energy_and_moves_as_commanded() {
    let robot = ur5e();
    let mut plant = RigidBodyPlant::new(robot.name(), robot.dynamics());
    plant.reset(&Q0, &V0).expect("reset");
    let e0 = plant.dynamics_mut().energy(&Q0, &V0).expect("sizes");
    for _ in 0..2000 {
        plant.step(&ActuatorCommand::Disabled, 1e-3).expect("steps");
    }
    let (q, v) = (plant.q().to_vec(), plant.v().to_vec());
    let e = plant.dynamics_mut().energy(&q, &v).expect("sizes");
    let rel = (e - e0).abs() / e0.abs().max(1.0);
    eprintln!("UR5e, 2 s, RK4 1 kHz x 4: relative energy drift {rel:.2e}");
    assert!(rel < 1e-6, "relative drift {rel:e}");
    // commands out of range are refused, not applied
    assert!(plant
        .step(&ActuatorCommand::Torque(vec![0.0; 5]), 1e-3)
        .is_err());
    assert!(plant
        .step(&ActuatorCommand::Torque(vec![f64::NAN; 6]), 1e-3)
        .is_err());
    assert!(plant
        .step(&ActuatorCommand::Velocity(vec![0.0; 6]), 1e-3)
        .is_err());
    // torques saturate at the URDF's effort limits (150 N m for the shoulder)
    plant
        .step(&ActuatorCommand::Torque(vec![1e6; 6]), 1e-3)
        .expect("steps");
    let s = plant.sample();
    assert_eq!(s.effort, vec![150.0, 150.0, 150.0, 28.0, 28.0, 28.0]);
    assert_eq!(s.names[0], "shoulder_pan_joint");
}

/// One light link (1e-4 kg·m²) with xArm7's friction: damping 2 N·m·s/rad, Coulomb 1 N·m.
const STIFF: &str = r#"<robot name="stiff">
  <link name="base"/>
  <link name="tip"><inertial><origin xyz="0.01 0 0"/><mass value="0.17"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="3"/><dynamics damping="2" friction="1"/></joint>
</robot>"#;

#[test]
fn stiff_joint_friction_neither_diverges_nor_creeps() {
    let robot = Robot::parse(STIFF, &Selection::default()).expect("valid");
    let mut plant = RigidBodyPlant::new(robot.name(), robot.dynamics());
    // spinning at 3 rad/s: friction stops it, without the blow-up of explicit RK4
    plant.reset(&[0.0], &[3.0]).expect("reset");
    for _ in 0..200 {
        plant
            .step(&ActuatorCommand::Disabled, 1e-3)
            .expect("stays finite");
    }
    assert_eq!(plant.v(), [0.0], "friction brought it to rest");
    // a torque below the Coulomb level holds it exactly where it is
    let q = plant.q()[0];
    for _ in 0..1000 {
        plant
            .step(&ActuatorCommand::Torque(vec![0.5]), 1e-3)
            .expect("steps");
    }
    assert_eq!(plant.q()[0], q, "no creep below the friction level");
    // above it, the joint breaks away
    plant
        .step(&ActuatorCommand::Torque(vec![2.0]), 1e-3)
        .expect("steps");
    assert!(plant.v()[0] > 0.0);
}

#[test]
fn dc_motors_add_their_rotor_inertia_and_cap_the_torque() {
    use spine_sim::motor::DcMotorParams;
    let robot = Robot::parse(STIFF, &Selection::default()).expect("valid");
    let motor = DcMotorParams {
        resistance_ohm: 1.0,
        inductance_h: 1e-3,
        kt_nm_per_a: 0.05,
        ke_v_s_per_rad: 0.05,
        gear_ratio: 50.0,
        rotor_inertia_kgm2: 1e-6,
        viscous_nms_per_rad: 0.0,
        coulomb_nm: 0.0,
        voltage_limit_v: 24.0,
        current_limit_a: 2.0,
        current_loop_tau_s: 1e-4,
    };
    let mut plant = RigidBodyPlant::new(robot.name(), robot.dynamics())
        .with_motors(std::slice::from_ref(&motor))
        .expect("one motor per joint");
    // N² J = 2500 × 1e-6 = 2.5e-3 kg·m² joins the link's 1.17e-4 on M's diagonal
    let mut m = nalgebra::DMatrix::zeros(1, 1);
    plant.dynamics_mut().mass(&[0.0], &mut m).expect("sizes");
    assert!((m[(0, 0)] - (1.17e-4 + 2.5e-3)).abs() < 1e-12, "{m}");
    // peak torque N Kt I = 50 × 0.05 × 2 = 5 N·m, below the URDF's 10
    plant.reset(&[0.0], &[0.0]).expect("reset");
    plant
        .step(&ActuatorCommand::Torque(vec![100.0]), 1e-3)
        .expect("steps");
    assert_eq!(plant.sample().effort, vec![5.0]);
    // a motor count that does not fit is refused
    let two =
        RigidBodyPlant::new(robot.name(), robot.dynamics()).with_motors(&[motor.clone(), motor]);
    assert!(two.is_err());
}

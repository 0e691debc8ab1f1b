//! `spine bench laws`: ns per control step of every law, with the loop and gains of
//! controllers/benches/laws.rs (`Law::step`, the state changing every call), against
//! computed torque (arm3, timed before and after the others), the linear PD+ (arm2) and
//! the 1 kHz period; and the laws as the controller process calls them (`build_law` from
//! the robot's gains.toml, `DynLaw` over slices).

use std::hint::black_box;

use anyhow::{anyhow, Result};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use serde_json::json;
use spine_bench_harness::{batches, best, median, try_batches};
use spine_controllers::arm2::{PdPlus, Saturation, Shape};
use spine_controllers::arm3::{ComputedTorque, Pct, PctAcc, PctFull, PdGravity};
use spine_controllers::balancer::BalancerLqr;
use spine_controllers::{Law, Reference, State};

use super::{emit, r3, BenchArgs};

fn command_sum<const N: usize>(c: &spine_controllers::Command<N>) -> f64 {
    match c {
        spine_controllers::Command::Torque(t) => t.sum(),
        spine_controllers::Command::AccelLoop { u0_nm, .. } => u0_nm.sum(),
        spine_controllers::Command::WheelAccel {
            left_mps2,
            right_mps2,
        } => left_mps2 + right_mps2,
    }
}

/// ns per `Law::step`, per repetition (the loop of controllers/benches/laws.rs).
fn time_law<const N: usize>(law: &mut dyn Law<N>, iters: usize, reps: usize) -> Vec<f64> {
    let base = SVector::<f64, N>::from_fn(|i, _| 0.3 + 0.1 * i as f64);
    let r = Reference::new(base, base * 0.5, base * 0.2);
    let mut acc = 0.0;
    // a tenth of a repetition of warm-up; the state changes every call
    let v = batches(iters / 10, iters, reps, |k| {
        let x = State::new(base * (1.0 + 1e-9 * k as f64), base);
        acc += command_sum(&law.step(black_box(&x), black_box(&r), 1e-3));
    });
    black_box(acc);
    v
}

/// ns per `DynLaw::step` of a law built from the robot's gains.toml, as the controller
/// process calls it (slices in, an allocated `ActuatorCommand` out), per repetition.
fn time_dyn_law(robot: &str, law: &str, iters: usize, reps: usize) -> Result<Vec<f64>> {
    let gains = spine::config::gains_file(robot, None)?;
    let mut l = spine_controllers::build_law(robot, law, &gains.text)
        .map_err(|e| anyhow!("{}: {law}: {e}", gains.origin))?;
    let n = l.joint_count();
    let base: Vec<f64> = (0..n).map(|i| 0.3 + 0.1 * i as f64).collect();
    let mut x = spine_sim::JointSample {
        names: (0..n).map(|i| format!("q{i}")).collect(),
        position: base.clone(),
        velocity: base.clone(),
        acceleration: vec![0.0; n],
        effort: vec![0.0; n],
    };
    let sp = spine_controllers::Setpoint {
        q: base.iter().map(|b| b * 1.01).collect(),
        qd: base.iter().map(|b| b * 0.5).collect(),
        qdd: base.iter().map(|b| b * 0.2).collect(),
    };
    // a whole repetition of warm-up
    try_batches(iters, iters, reps, |k| {
        x.position[0] = base[0] * (1.0 + 1e-9 * k as f64);
        let c = l
            .step(black_box(&x), black_box(&sp), 1e-3)
            .map_err(|e| anyhow!("{robot} {law}: {e}"))?;
        black_box(c);
        Ok(())
    })
}

fn law_line(
    case: &str,
    s: &[f64],
    baseline_name: &str,
    b: &[f64],
    goal: Option<f64>,
) -> Result<()> {
    let ratio = median(s) / median(b);
    emit(&json!({
        "bench": "laws",
        "case": case,
        "unit": "ns/step",
        "spine": r3(median(s)),
        "baseline_name": baseline_name,
        "baseline": r3(median(b)),
        "ratio": r3(ratio),
        "goal": goal.map(|g| format!("ratio < {g}")),
        "met": goal.map(|g| ratio < g),
        "spine_best": r3(best(s)),
        "baseline_best": r3(best(b)),
        "ratio_best": r3(best(s) / best(b)),
    }))
}

pub(super) fn run(a: &BenchArgs) -> Result<()> {
    let (it, reps) = (a.law_iters, a.reps);
    let arm = spine_sim::arm3::Arm3::paper();
    let k2 = Matrix3::from_diagonal(&Vector3::new(230.0, 150.0, 40.0));
    let k3 = Matrix3::from_diagonal(&Vector3::new(10.0, 10.0, 10.0));
    // computed torque first and last: its median over both brackets the others
    let mut ct = ComputedTorque {
        model: arm.clone(),
        kp: k2,
        kd: k3,
    };
    let mut ct_v = time_law::<3>(&mut ct, it, reps.div_ceil(2));
    let arm3: Vec<(&str, Vec<f64>)> = vec![
        (
            "arm3 pd_gravity (U1/U2)",
            time_law::<3>(
                &mut PdGravity {
                    model: arm.clone(),
                    k2,
                    k3,
                },
                it,
                reps,
            ),
        ),
        (
            "arm3 pct (eq. 28)",
            time_law::<3>(
                &mut Pct {
                    model: arm.clone(),
                    k2,
                    k3,
                },
                it,
                reps,
            ),
        ),
        (
            "arm3 pct_full (+ (dT/dy)*)",
            time_law::<3>(
                &mut PctFull {
                    model: arm.clone(),
                    k2,
                    k3,
                },
                it,
                reps,
            ),
        ),
        (
            "arm3 pct_acc (eq. 29)",
            time_law::<3>(
                &mut PctAcc {
                    model: arm.clone(),
                    k2,
                    k3,
                    k4: Vector3::new(25.0, 20.0, 10.0),
                    gravity: true,
                },
                it,
                reps,
            ),
        ),
    ];
    ct_v.extend(time_law::<3>(&mut ct, it, reps.div_ceil(2)));
    for (case, v) in &arm3 {
        // PCT's claim (seed 000): cheaper than computed torque
        let goal = case.contains("pct").then_some(1.0);
        law_line(case, v, "computed torque (arm3)", &ct_v, goal)?;
    }
    let kp = Matrix2::from_diagonal(&Vector2::new(150.0, 40.0));
    let kd = Matrix2::from_diagonal(&Vector2::new(90.0, 20.0));
    let mut arm2 = Vec::new();
    for (name, shape) in [
        ("arm2 pd_plus", Shape::Linear),
        ("arm2 npd_plus", Shape::Saturated(Saturation::default())),
        ("arm2 npd_plus_tanh", Shape::Tanh),
    ] {
        let v = time_law::<2>(
            &mut PdPlus {
                model: spine_sim::arm2::Arm2::paper(),
                kp,
                kd,
                shape,
            },
            it,
            reps,
        );
        arm2.push((name, v));
    }
    for (name, v) in &arm2[1..] {
        law_line(name, v, "arm2 pd_plus (linear)", &arm2[0].1, None)?;
    }
    let lqr = time_law::<4>(
        &mut BalancerLqr {
            k: SMatrix::<f64, 1, 6>::from_row_slice(&[1.0, 84.2, -153.5, 10.8, 2.8, -31.9]),
            heading_kp: 16.0,
            heading_kd: 8.0,
            track_width_m: 0.36,
            max_accel_mps2: f64::INFINITY,
            feedforward: false,
        },
        it,
        reps,
    );
    // the laws as the controller process runs them (gains.toml, DynLaw over slices)
    let dyn_it = it / 2;
    let ct_dyn = time_dyn_law("arm3", "ct", dyn_it, reps)?;
    let pct_dyn = time_dyn_law("arm3", "pct", dyn_it, reps)?;
    law_line(
        "arm3 pct as deployed (build_law, DynLaw)",
        &pct_dyn,
        "arm3 ct as deployed",
        &ct_dyn,
        Some(1.0),
    )?;
    for (robot, law, direct) in [
        ("arm2", "npd_plus", &arm2[1].1),
        ("balancer", "lqr_derived", &lqr),
    ] {
        let v = time_dyn_law(robot, law, dyn_it, reps)?;
        law_line(
            &format!("{robot} {law} as deployed (build_law, DynLaw)"),
            &v,
            "the same law called directly (Law<N>)",
            direct,
            None,
        )?;
    }
    let budget = vec![1e6; 1];
    law_line(
        "balancer lqr + heading PD",
        &lqr,
        "the 1 kHz period (1e6 ns)",
        &budget,
        None,
    )?;
    Ok(())
}

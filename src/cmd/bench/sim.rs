//! `spine bench sim`: the plants' real-time factor (simulated s per wall s) with the
//! loops of sim/benches/realtime.rs — 1 kHz control, RK4 substeps — best of N by wall
//! clock, and what fewer substeps cost in accuracy against 16.

use std::hint::black_box;

use anyhow::Result;
use nalgebra::{Vector2, Vector3};
use serde_json::json;
use spine_bench_harness::{highest, median, timed};

use super::{emit, r3, BenchArgs};

pub(super) fn run(a: &BenchArgs) -> Result<()> {
    use spine_sim::plants::{Arm2Plant, Arm3Plant, BalancerPlant};
    use spine_sim::SimPlant as _;
    const DT_S: f64 = 1e-3;
    let n = (a.sim_s / DT_S) as usize;
    let err = anyhow::Error::from;
    // the loops of sim/benches/realtime.rs: 1 kHz control, `sub` RK4 substeps per period;
    // each returns the final position, to compare substep counts
    let arm3 = |sub: usize, record: bool| -> Result<Vec<f64>> {
        let mut traj = Vec::new();
        let mut p = Arm3Plant::new(spine_sim::arm3::Arm3::paper()).with_substeps(sub);
        let q0 = Vector3::from(spine_sim::arm3::Q_U);
        p.set_state(&q0, &Vector3::zeros()).map_err(err)?;
        let g0 = p.model.gravity_trig(&spine_sim::arm3::Arm3Trig::new(&q0));
        let kp = Vector3::new(230.0, 150.0, 40.0);
        let kd = Vector3::new(10.0, 10.0, 10.0);
        for k in 0..n {
            let t = k as f64 * DT_S;
            let qs = q0 + Vector3::new(0.1, -0.1, 0.05) * t.sin();
            let tau = g0 - kp.component_mul(&(p.q() - qs)) - kd.component_mul(&p.qd());
            p.step_torque(&tau, DT_S).map_err(err)?;
            if record {
                traj.extend(p.q().iter());
            }
        }
        if !record {
            traj.extend(black_box(p.q()).iter());
        }
        Ok(traj)
    };
    let arm2 = |sub: usize, record: bool| -> Result<Vec<f64>> {
        let mut traj = Vec::new();
        let mut p = Arm2Plant::new(spine_sim::arm2::Arm2::paper()).with_substeps(sub);
        p.set_state(&Vector2::new(1.0, 0.5), &Vector2::new(-1.0, 1.0))
            .map_err(err)?;
        for k in 0..n {
            let t = k as f64 * DT_S;
            let qd = Vector2::new(1.5 * (2.0 * t).sin(), (3.0 * t).sin());
            let e = p.q() - qd;
            let tau = Vector2::new(
                -150.0 * e[0] - 90.0 * p.qd()[0],
                -40.0 * e[1] - 20.0 * p.qd()[1],
            );
            p.step_torque(&tau, DT_S).map_err(err)?;
            if record {
                traj.extend(p.q().iter());
            }
        }
        if !record {
            traj.extend(black_box(p.q()).iter());
        }
        Ok(traj)
    };
    let balancer = |sub: usize, record: bool| -> Result<Vec<f64>> {
        let mut traj = Vec::new();
        let mut p = BalancerPlant::new(spine_sim::balancer::Balancer::paper()).with_substeps(sub);
        for k in 0..n {
            if k % 500 == 0 {
                p.reset(&[0.0; 4], &[0.0; 4]).map_err(err)?;
            }
            let u = 0.5 * (k as f64 * DT_S * 7.0).sin();
            p.step_wheel_accel([u + 0.01, u - 0.01], DT_S)
                .map_err(err)?;
            if record {
                traj.extend(p.z().iter());
            }
        }
        if !record {
            traj.extend(black_box(p.z()).iter());
        }
        Ok(traj)
    };
    arm3(4, false)?; // warm-up
    type Case<'a> = (
        &'a str,
        &'a dyn Fn(usize, bool) -> Result<Vec<f64>>,
        Option<f64>,
        usize,
    );
    let d = spine_sim::plants::DEFAULT_SUBSTEPS;
    let cases: [Case; 7] = [
        ("arm2 torque + Karnopp friction", &arm2, Some(20_000.0), d),
        ("arm3 torque", &arm3, Some(5_000.0), d),
        ("balancer wheel acceleration", &balancer, None, d),
        // what fewer substeps would buy, and what they cost in accuracy
        ("arm2 torque + Karnopp friction", &arm2, Some(20_000.0), 2),
        ("arm2 torque + Karnopp friction", &arm2, Some(20_000.0), 1),
        ("arm3 torque", &arm3, Some(5_000.0), 2),
        ("arm3 torque", &arm3, Some(5_000.0), 1),
    ];
    for (case, f, goal, sub) in cases {
        let mut wall = Vec::new();
        let mut cpu = Vec::new();
        for _ in 0..a.reps {
            let (r, t) = timed(|| f(sub, false).map(drop));
            r?;
            wall.push(a.sim_s / t.wall_s);
            cpu.push(a.sim_s / t.cpu_s);
        }
        // accuracy: the largest deviation over the whole run from the same run with 16
        // substeps (the reference solution)
        let q_run = f(sub, true)?;
        let q_ref = f(16, true)?;
        let q_err = q_run
            .iter()
            .zip(&q_ref)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        // best-of-N wall clock: the least-disturbed run on a shared machine (higher is
        // better). On-CPU time is only a cross-check: this kernel's schedstat advances in
        // whole 4 ms scheduler ticks, too coarse for runs of tens of ms.
        let rtf = highest(&wall);
        let base = goal.unwrap_or(1.0);
        emit(&json!({
            "bench": "sim",
            "case": format!("{case}, 1 kHz, {sub} RK4 substeps"),
            "unit": "x real time (wall, best of N)",
            "spine": rtf.round(),
            "baseline_name": if goal.is_some() { "goal" } else { "real time" },
            "baseline": base,
            "ratio": r3(rtf / base),
            "goal": goal.map(|g| format!(">= {g}x")),
            "met": goal.map(|g| rtf >= g),
            "wall_median": median(&wall).round(),
            "cpu_median": median(&cpu).round(),
            "ns_per_step": r3(1e9 * DT_S / rtf),
            "max_state_err_vs_16_substeps": r3(q_err),
            "substeps": sub,
            "reps": a.reps,
            "sim_s_per_rep": a.sim_s,
        }))?;
    }
    Ok(())
}

//! Real-time factor benchmark: simulated seconds per wall-clock second for each plant at
//! 1 kHz control with 4 RK4 substeps, through the direct API and through `dyn SimPlant`.
//! Run with `cargo bench -p spine-sim --bench realtime` (release profile, one core). The
//! clocks and best-of-N are `spine_bench_harness`'s, as `spine bench sim` uses.

use nalgebra::{Vector2, Vector3};
use spine_bench_harness::{best_of, Stopwatch, WallCpu};
use spine_sim::arm2::Arm2;
use spine_sim::arm3::{Arm3, Q_U};
use spine_sim::balancer::Balancer;
use spine_sim::plants::{Arm2Plant, Arm3Plant, BalancerPlant};
use spine_sim::{ActuatorCommand, SimPlant};
use std::hint::black_box;

const DT_S: f64 = 1e-3;

fn report(name: &str, sim_s: f64, wall_s: f64, cpu_s: f64) {
    println!(
        "{name:<30} wall {:>7.0}x  on-CPU {:>7.0}x real time  ({:.0} ns on-CPU per 1 ms step)",
        sim_s / wall_s,
        sim_s / cpu_s,
        cpu_s / (sim_s / DT_S) * 1e9
    );
}

/// The paper's arm at rest at `Q_U`, with that point and its gravity torque g(Q_U), N·m.
fn arm3_at_rest() -> (Arm3Plant, Vector3<f64>, Vector3<f64>) {
    let mut p = Arm3Plant::new(Arm3::paper());
    let q0 = Vector3::from(Q_U);
    p.set_state(&q0, &Vector3::zeros()).expect("finite");
    let g0 = p.model.gravity_trig(&spine_sim::arm3::Arm3Trig::new(&q0));
    (p, q0, g0)
}

fn arm3_direct(sim_s: f64) -> WallCpu {
    let (mut p, q0, g0) = arm3_at_rest();
    let kp = Vector3::new(230.0, 150.0, 40.0);
    let kd = Vector3::new(10.0, 10.0, 10.0);
    let n = (sim_s / DT_S) as usize;
    let t0 = Stopwatch::start();
    for k in 0..n {
        let t = k as f64 * DT_S;
        let qs = q0 + Vector3::new(0.1, -0.1, 0.05) * t.sin();
        let tau = g0 - kp.component_mul(&(p.q() - qs)) - kd.component_mul(&p.qd());
        p.step_torque(&tau, DT_S).expect("finite");
    }
    black_box(p.q());
    t0.stop()
}

fn arm3_accel_loop(sim_s: f64) -> WallCpu {
    let (mut p, q0, g0) = arm3_at_rest();
    let k4 = Vector3::new(25.0, 20.0, 10.0);
    let n = (sim_s / DT_S) as usize;
    let t0 = Stopwatch::start();
    for _ in 0..n {
        let u0 = g0 - Vector3::new(230.0, 150.0, 40.0).component_mul(&(p.q() - q0));
        p.step_accel_loop(&u0, &k4, &Vector3::zeros(), DT_S)
            .expect("finite");
    }
    black_box(p.q());
    t0.stop()
}

fn arm2_direct(sim_s: f64) -> WallCpu {
    let mut p = Arm2Plant::new(Arm2::paper());
    p.set_state(&Vector2::new(1.0, 0.5), &Vector2::new(-1.0, 1.0))
        .expect("finite");
    let n = (sim_s / DT_S) as usize;
    let t0 = Stopwatch::start();
    for k in 0..n {
        let t = k as f64 * DT_S;
        let qd = Vector2::new(1.5 * (2.0 * t).sin(), (3.0 * t).sin());
        let e = p.q() - qd;
        let tau = Vector2::new(
            -150.0 * e[0] - 90.0 * p.qd()[0],
            -40.0 * e[1] - 20.0 * p.qd()[1],
        );
        p.step_torque(&tau, DT_S).expect("finite");
    }
    black_box(p.q());
    t0.stop()
}

fn balancer_direct(sim_s: f64) -> WallCpu {
    let b = Balancer::paper();
    let mut p = BalancerPlant::new(b);
    let n = (sim_s / DT_S) as usize;
    let t0 = Stopwatch::start();
    for k in 0..n {
        // a bounded, smooth excitation (the open loop is unstable, so no feedback here; reset
        // when the body has fallen)
        if k % 500 == 0 {
            p.reset(&[0.0; 4], &[0.0; 4]).expect("finite");
        }
        let u = 0.5 * (k as f64 * DT_S * 7.0).sin();
        p.step_wheel_accel([u + 0.01, u - 0.01], DT_S)
            .expect("finite");
    }
    black_box(p.z());
    t0.stop()
}

fn dyn_plant(mut p: Box<dyn SimPlant>, cmd: ActuatorCommand, sim_s: f64) -> WallCpu {
    let n = (sim_s / DT_S) as usize;
    let nj = p.joint_names().len();
    let t0 = Stopwatch::start();
    for k in 0..n {
        if k % 500 == 0 {
            p.reset(&vec![0.0; nj], &vec![0.0; nj]).expect("finite");
        }
        p.step(&cmd, DT_S).expect("finite");
    }
    black_box(p.sample());
    t0.stop()
}

/// One workload: its name and the run of `sim_s` simulated seconds that is timed.
type Case = (&'static str, fn(f64) -> WallCpu);

const CASES: [Case; 7] = [
    ("arm3 torque (direct)", arm3_direct),
    ("arm3 accel loop (direct)", arm3_accel_loop),
    ("arm2 torque+Karnopp (direct)", arm2_direct),
    ("balancer wheel accel (direct)", balancer_direct),
    ("arm3 via dyn SimPlant", |sim_s| {
        dyn_plant(
            Box::new(Arm3Plant::new(Arm3::paper())),
            ActuatorCommand::Torque(vec![100.0, 40.0, 5.0]),
            sim_s,
        )
    }),
    ("arm2 via dyn SimPlant", |sim_s| {
        dyn_plant(
            Box::new(Arm2Plant::new(Arm2::paper())),
            ActuatorCommand::Torque(vec![5.0, 1.0]),
            sim_s,
        )
    }),
    ("balancer via dyn SimPlant", |sim_s| {
        dyn_plant(
            Box::new(BalancerPlant::new(Balancer::paper())),
            ActuatorCommand::Acceleration(vec![0.1, 0.1]),
            sim_s,
        )
    }),
];

fn main() {
    let sim_s = 40.0;
    let reps = 7;
    arm3_direct(5.0); // warm-up
    println!("1 kHz control, 4 RK4 substeps per period; best of {reps} runs of {sim_s} sim s");
    for (name, run) in CASES {
        let t = best_of(reps, || run(sim_s));
        report(name, sim_s, t.wall_s, t.cpu_s);
    }
}

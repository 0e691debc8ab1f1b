//! One control step per law, in ns (the timing loop of `spine_bench_harness`, as `spine
//! bench laws` uses): `cargo bench -p spine-controllers`.
//! The headline comparison of seed 000: partial computed torque (PCT) against full computed
//! torque (CT) on the 3-DOF arm.
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use spine_bench_harness::batches;
use spine_controllers::arm2::{PdPlus, Saturation, Shape};
use spine_controllers::arm3::{ComputedTorque, Pct, PctAcc, PctFull, PdGravity};
use spine_controllers::balancer::BalancerLqr;
use spine_controllers::{Law, Reference, State};
use spine_sim::arm2::Arm2;
use spine_sim::arm3::Arm3;
use std::hint::black_box;

const ITERS: usize = 2_000_000;

fn bench<const N: usize>(name: &str, law: &mut dyn Law<N>) -> f64 {
    let base = SVector::<f64, N>::from_fn(|i, _| 0.3 + 0.1 * i as f64);
    let r = Reference::new(base, base * 0.5, base * 0.2);
    // Warm up, then time one batch; the state changes every call so nothing is hoisted.
    let mut acc = 0.0;
    let v = batches(ITERS / 10, ITERS, 1, |k| {
        let x = State::new(base * (1.0 + 1e-9 * k as f64), base);
        acc += law.step(black_box(&x), black_box(&r), 1e-3).sum();
    });
    let ns = v[0];
    black_box(acc);
    println!("{name:<28} {ns:8.1} ns/step");
    ns
}

fn main() {
    let arm = Arm3::paper();
    let k2 = Matrix3::from_diagonal(&Vector3::new(230.0, 150.0, 40.0));
    let k3 = Matrix3::from_diagonal(&Vector3::new(10.0, 10.0, 10.0));
    println!("arm3 (seed 000)");
    bench::<3>(
        "pd_gravity (U1/U2)",
        &mut PdGravity {
            model: arm.clone(),
            k2,
            k3,
        },
    );
    let pct = bench::<3>(
        "pct (eq. 28)",
        &mut Pct {
            model: arm.clone(),
            k2,
            k3,
        },
    );
    bench::<3>(
        "pct_full (+ (dT/dy)*)",
        &mut PctFull {
            model: arm.clone(),
            k2,
            k3,
        },
    );
    bench::<3>(
        "pct_acc (eq. 29, inner loop)",
        &mut PctAcc {
            model: arm.clone(),
            k2,
            k3,
            k4: Vector3::new(25.0, 20.0, 10.0),
            gravity: true,
        },
    );
    let ct = bench::<3>(
        "computed torque",
        &mut ComputedTorque {
            model: arm.clone(),
            kp: k2,
            kd: k3,
        },
    );
    println!("  computed torque / PCT = {:.1}x", ct / pct);
    println!("arm2 (seed 002)");
    let kp = Matrix2::from_diagonal(&Vector2::new(150.0, 40.0));
    let kd = Matrix2::from_diagonal(&Vector2::new(90.0, 20.0));
    for (name, shape) in [
        ("pd_plus", Shape::Linear),
        ("npd_plus", Shape::Saturated(Saturation::default())),
        ("npd_plus_tanh", Shape::Tanh),
    ] {
        bench::<2>(
            name,
            &mut PdPlus {
                model: Arm2::paper(),
                kp,
                kd,
                shape,
            },
        );
    }
    println!("balancer (seed 001)");
    bench::<4>(
        "lqr + heading PD",
        &mut BalancerLqr {
            k: SMatrix::<f64, 1, 6>::from_row_slice(&[1.0, 84.2, -153.5, 10.8, 2.8, -31.9]),
            heading_kp: 16.0,
            heading_kd: 8.0,
            track_width_m: 0.36,
            max_accel_mps2: f64::INFINITY,
            feedforward: false,
        },
    );
}

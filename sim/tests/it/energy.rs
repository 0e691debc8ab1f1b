//! Acceptance test 3: with no damping and no input, mechanical energy is conserved by the
//! models (integrated with the adaptive Dormand–Prince): relative drift < 1e-6 over 10 s.

use nalgebra::{SVector, Vector2, Vector3};
use spine_sim::arm2::{Arm2, Arm2Params};
use spine_sim::arm3::{Arm3, QD_U, Q_U};
use spine_sim::balancer::{Balancer, BalancerParams, SVector6};
use spine_sim::integrate::{dopri5, DopriOptions};

fn opts() -> DopriOptions {
    DopriOptions {
        rtol: 1e-11,
        atol: 1e-12,
        ..Default::default()
    }
}

/// Relative drift max over 1 s checkpoints, measured against the energy scale `scale`.
fn drift<const N: usize, F, E>(mut f: F, x0: SVector<f64, N>, energy: E, scale: f64) -> f64
where
    F: FnMut(f64, &SVector<f64, N>) -> SVector<f64, N>,
    E: Fn(&SVector<f64, N>) -> f64,
{
    let e0 = energy(&x0);
    let mut x = x0;
    let mut worst: f64 = 0.0;
    for k in 0..10 {
        let r = dopri5(&mut f, k as f64, &x, k as f64 + 1.0, &opts()).expect("integrates");
        x = r.x;
        worst = worst.max((energy(&x) - e0).abs() / scale);
    }
    worst
}

#[test]
fn arm3_energy_conserved() {
    let arm = Arm3::paper();
    let x0 = SVector::<f64, 6>::from_iterator(Q_U.into_iter().chain(QD_U));
    let f = |_t: f64, x: &SVector<f64, 6>| {
        let q = Vector3::new(x[0], x[1], x[2]);
        let qd = Vector3::new(x[3], x[4], x[5]);
        let a = arm
            .forward_dynamics(&q, &qd, &Vector3::zeros())
            .expect("regular");
        SVector::<f64, 6>::new(x[3], x[4], x[5], a[0], a[1], a[2])
    };
    let e = |x: &SVector<f64, 6>| {
        arm.energy(
            &Vector3::new(x[0], x[1], x[2]),
            &Vector3::new(x[3], x[4], x[5]),
        )
    };
    // scale: the energy swing of the motion (potential range of the arm), not the arbitrary zero
    let scale = e(&x0).abs().max(arm.potential_energy(&Vector3::new(
        std::f64::consts::FRAC_PI_2,
        0.0,
        0.0,
    )));
    let d = drift(f, x0, e, scale);
    eprintln!("arm3 energy drift {d:e}");
    assert!(d < 1e-6, "arm3 relative energy drift {d:e}");
}

#[test]
fn arm2_frictionless_energy_conserved() {
    let arm = Arm2::new(Arm2Params::frictionless());
    let x0 = SVector::<f64, 4>::new(1.0, 0.5, -1.0, 1.0);
    let f = |_t: f64, x: &SVector<f64, 4>| {
        let a = arm
            .forward_dynamics(
                &Vector2::new(x[0], x[1]),
                &Vector2::new(x[2], x[3]),
                &Vector2::zeros(),
                None,
            )
            .expect("regular");
        SVector::<f64, 4>::new(x[2], x[3], a[0], a[1])
    };
    let e = |x: &SVector<f64, 4>| arm.energy(&Vector2::new(x[0], x[1]), &Vector2::new(x[2], x[3]));
    let scale = 38.465 + 1.825; // potential range −(θ4+θ5)..(θ4+θ5) half-width
    let d = drift(f, x0, e, scale);
    eprintln!("arm2 energy drift {d:e}");
    assert!(d < 1e-6, "arm2 relative energy drift {d:e}");
}

fn balancer_drift(b: &Balancer, z0: SVector6) -> f64 {
    let f = |_t: f64, z: &SVector6| b.deriv(z, 0.0);
    let scale = b.internal_energy(&SVector6::zeros()); // upright potential
    drift(f, z0, |z| b.internal_energy(z), scale)
}

#[test]
fn balancer_energy_conserved_with_x_held() {
    // ẍ = 0 with the axle at rest, and with the axle moving at constant speed (moving frame).
    let b = Balancer::paper();
    let d0 = balancer_drift(&b, SVector6::new(0.0, 0.1, 0.1, 0.0, 0.0, 0.0));
    assert!(d0 < 1e-6, "balancer drift {d0:e}");
    let d1 = balancer_drift(&b, SVector6::new(0.0, 0.3, -0.2, 0.7, 1.0, -0.5));
    assert!(d1 < 1e-6, "balancer drift (moving axle) {d1:e}");
    // with the lumbar spring (conservative) too
    let mut p = BalancerParams::paper();
    p.lumbar_stiffness_nm_per_rad = 30.0;
    let d2 = balancer_drift(
        &Balancer::new(p),
        SVector6::new(0.0, 0.2, -0.1, 0.0, 0.0, 0.0),
    );
    assert!(d2 < 1e-6, "balancer drift (spring) {d2:e}");
    eprintln!("balancer energy drift {d0:e} / moving axle {d1:e} / spring {d2:e}");
}

#[test]
fn balancer_free_wheels_conserve_total_energy() {
    // Disabled = wheels free: the full 3-DOF system (with wheel inertia) conserves
    // T + V + ½ (2 J_w / r²) ẋ².
    let b = Balancer::paper();
    let p = &b.params;
    let mw = 2.0 * p.wheel_inertia_kgm2 / (p.wheel_radius_m * p.wheel_radius_m);
    let f = |_t: f64, z: &SVector6| {
        let a = b
            .free_accel(&Vector2::new(z[1], z[2]), &Vector2::new(z[4], z[5]), 0.0)
            .expect("spd");
        SVector6::new(z[3], z[4], z[5], a[0], a[1], a[2])
    };
    let e = |z: &SVector6| b.energy(z) + 0.5 * mw * z[3] * z[3];
    let scale = b.internal_energy(&SVector6::zeros());
    let d = drift(f, SVector6::new(0.0, 0.1, 0.05, 0.0, 0.0, 0.0), e, scale);
    eprintln!("balancer free-wheel energy drift {d:e}");
    assert!(d < 1e-6, "free-wheel drift {d:e}");
}

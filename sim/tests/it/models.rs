//! Acceptance tests of the rigid-body models: M SPD, Ṁ − 2C skew, C q̇ against inverse
//! dynamics, arm3 kinematics, and the balancer's linearisations against MODELS.md C.

use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spine_sim::arm2::{Arm2, Arm2Params};
use spine_sim::arm3::{Arm3, Q_U};
use spine_sim::balancer::{Balancer, BalancerParams, SVector6};
use spine_sim::Manipulator;

fn rand_vec<const N: usize>(rng: &mut ChaCha8Rng, s: f64) -> SVector<f64, N> {
    SVector::from_fn(|_, _| rng.gen_range(-s..s))
}

fn check_spd<const N: usize>(m: &SMatrix<f64, N, N>) {
    assert!((m - m.transpose()).abs().max() < 1e-12, "M not symmetric");
    assert!(m.cholesky().is_some(), "M not positive definite: {m}");
}

/// Ṁ by central difference along q̇, then checks xᵀ(Ṁ − 2C)x = 0 via the matrix skew part.
fn check_skew<const N: usize, R: Manipulator<N>>(r: &R, q: &SVector<f64, N>, qd: &SVector<f64, N>) {
    let h = 1e-6;
    let mdot = (r.mass_matrix(&(q + qd * h)) - r.mass_matrix(&(q - qd * h))) / (2.0 * h);
    let n = mdot - r.coriolis(q, qd) * 2.0;
    let sym = (n + n.transpose()) * 0.5;
    assert!(sym.abs().max() < 1e-6, "Ṁ − 2C not skew: sym part {sym}");
}

/// C q̇ from the Manipulator trait must equal the Lagrangian's velocity terms, which we get
/// independently as d/dt(∂T/∂q̇) − ∂T/∂q by finite differences of T.
fn check_coriolis_against_lagrangian<const N: usize, R: Manipulator<N>>(
    r: &R,
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
) {
    let h = 1e-5;
    let t = |q: &SVector<f64, N>, qd: &SVector<f64, N>| 0.5 * qd.dot(&(r.mass_matrix(q) * qd));
    // d/dt (M q̇) with q̈ = 0 = Ṁ q̇
    let mdot = (r.mass_matrix(&(q + qd * h)) - r.mass_matrix(&(q - qd * h))) / (2.0 * h);
    let mut dtdq = SVector::<f64, N>::zeros();
    for i in 0..N {
        let mut e = SVector::<f64, N>::zeros();
        e[i] = h;
        dtdq[i] = (t(&(q + e), qd) - t(&(q - e), qd)) / (2.0 * h);
    }
    let want = mdot * qd - dtdq;
    let got = r.coriolis(q, qd) * qd;
    assert!(
        (want - got).abs().max() < 1e-5 * (1.0 + want.abs().max()),
        "{want} vs {got}"
    );
}

#[test]
fn arm3_mass_matrix_spd_and_skew() {
    let arm = Arm3::paper();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..200 {
        let q: Vector3<f64> = rand_vec(&mut rng, 4.0);
        let qd: Vector3<f64> = rand_vec(&mut rng, 3.0);
        check_spd(&arm.mass_matrix(&q));
        check_skew(&arm, &q, &qd);
        check_coriolis_against_lagrangian(&arm, &q, &qd);
        let cq = arm.coriolis(&q, &qd) * qd;
        assert!((cq - arm.coriolis_times_qd(&q, &qd)).abs().max() < 1e-10);
    }
}

#[test]
fn arm3_gravity_is_gradient_of_potential() {
    let arm = Arm3::paper();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..50 {
        let q: Vector3<f64> = rand_vec(&mut rng, 4.0);
        let g = arm.gravity(&q);
        for i in 0..3 {
            let mut e = Vector3::zeros();
            e[i] = 1e-6;
            let d = (arm.potential_energy(&(q + e)) - arm.potential_energy(&(q - e))) / 2e-6;
            assert!((d - g[i]).abs() < 1e-6);
        }
    }
}

#[test]
fn arm2_mass_matrix_spd_and_skew() {
    let arm = Arm2::paper();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let q: Vector2<f64> = rand_vec(&mut rng, 4.0);
        let qd: Vector2<f64> = rand_vec(&mut rng, 3.0);
        check_spd(&arm.mass_matrix(&q));
        check_skew(&arm, &q, &qd);
        check_coriolis_against_lagrangian(&arm, &q, &qd);
    }
}

#[test]
fn arm2_printed_coriolis_is_not_skew_but_same_product() {
    let arm = Arm2::paper();
    let q = Vector2::new(0.3, 0.9);
    let qd = Vector2::new(1.2, -0.7);
    let cp = arm.coriolis_paper(&q, &qd);
    let cc = arm.coriolis(&q, &qd);
    assert!((cp * qd - cc * qd).abs().max() < 1e-12);
    let h = 1e-6;
    let mdot = (arm.mass_matrix(&(q + qd * h)) - arm.mass_matrix(&(q - qd * h))) / (2.0 * h);
    let n = mdot - cp * 2.0;
    assert!(
        (n + n.transpose()).abs().max() > 1e-2,
        "printed C unexpectedly skew"
    );
}

#[test]
fn arm2_params_validate() {
    assert!(Arm2Params::paper().validate().is_ok());
    let mut p = Arm2Params::paper();
    p.theta[0] = f64::NAN;
    assert!(p.validate().is_err());
}

#[test]
fn arm3_fk_of_start_point() {
    let arm = Arm3::paper();
    let p = arm.fk(&Vector3::from(Q_U));
    assert!((p.x - 0.800).abs() < 5e-4, "{p}");
    assert!((p.y - 0.002).abs() < 5e-4, "{p}");
}

#[test]
fn arm3_ik_fk_round_trip_along_task_line() {
    let arm = Arm3::paper();
    let hint = Vector3::from(Q_U);
    let hand = std::f64::consts::FRAC_PI_4;
    let q0 = arm
        .ik(Vector2::new(0.8, 0.0), hand, &hint)
        .expect("reachable");
    assert!((q0 - hint).abs().max() < 0.02, "wrong branch {q0}");
    let mut prev = q0;
    for k in 0..=100 {
        let s = k as f64 / 100.0;
        let tip = Vector2::new(0.8 * (1.0 - s), 0.8 * s);
        let q = arm.ik(tip, hand, &prev).expect("reachable");
        assert!((arm.fk(&q) - tip).norm() < 1e-12);
        assert!((arm.hand_angle(&q) - hand).abs() < 1e-12);
        assert!((q - prev).abs().max() < 0.1, "branch jump at s = {s}");
        prev = q;
    }
    assert!(arm.ik(Vector2::new(3.0, 0.0), 0.0, &hint).is_err());
    assert!(arm.ik(Vector2::new(f64::NAN, 0.0), 0.0, &hint).is_err());
}

#[test]
fn arm3_jacobian_matches_finite_difference() {
    let arm = Arm3::paper();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..20 {
        let q: Vector3<f64> = rand_vec(&mut rng, 3.0);
        let qd: Vector3<f64> = rand_vec(&mut rng, 2.0);
        let j = arm.jacobian(&q);
        for i in 0..3 {
            let mut e = Vector3::zeros();
            e[i] = 1e-6;
            let col = (arm.fk(&(q + e)) - arm.fk(&(q - e))) / 2e-6;
            assert!((col - j.column(i)).norm() < 1e-8);
        }
        // J̇ q̇ by differentiating J along q̇
        let jd = (arm.jacobian(&(q + qd * 1e-6)) - arm.jacobian(&(q - qd * 1e-6))) / 2e-6;
        assert!((jd * qd - arm.jacobian_dot_qd(&q, &qd)).norm() < 1e-6);
        // ik_rates inverts the task Jacobian
        let v = j * qd;
        let back = arm.ik_rates(&q, v, qd.sum()).expect("nonsingular");
        assert!((back - qd).norm() < 1e-8 || arm.task_jacobian(&q).determinant().abs() < 1e-3);
    }
}

#[test]
fn balancer_paper_coefficients_match_models_md() {
    let k = Balancer::paper().paper_coefficients();
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    assert!(rel(k.k12, 380.62) < 1e-3, "{k:?}");
    assert!(rel(k.k13, 175.97) < 1e-3, "{k:?}");
    assert!(rel(k.k17, 56.80) < 1e-3, "{k:?}");
    assert!(rel(k.k22, -0.0744) < 2e-3, "{k:?}");
    assert!(rel(k.k23, 0.7292) < 1e-3, "{k:?}");
    assert!(rel(k.k27, -0.0744) < 2e-3, "{k:?}");
}

#[test]
fn balancer_derived_linearisation_matches_models_md_and_numeric() {
    let b = Balancer::paper();
    let (a, bu) = b.derived_linearisation();
    let rel = |x: f64, y: f64| ((x - y) / y).abs();
    assert!(rel(a[(4, 1)], 334.21) < 1e-3, "{a}");
    assert!(rel(a[(4, 2)], -153.40) < 1e-3, "{a}");
    assert!(rel(bu[4], 18.450) < 1e-3, "{bu}");
    assert!(rel(a[(5, 1)], -24.106) < 1e-3, "{a}");
    assert!(rel(a[(5, 2)], 25.201) < 1e-3, "{a}");
    assert!(rel(bu[5], 0.11181) < 1e-3, "{bu}");
    let (an, bn) = b.linearise_numeric(&SVector6::zeros(), 0.0, 1e-6);
    assert!((an - a).abs().max() < 1e-4, "{an} vs {a}");
    assert!((bn - bu).abs().max() < 1e-6);
    // with a lumbar spring and damper too
    let mut p = BalancerParams::paper();
    p.lumbar_stiffness_nm_per_rad = 40.0;
    p.lumbar_damping_nms_per_rad = 2.0;
    let bs = Balancer::new(p);
    let (a2, b2) = bs.derived_linearisation();
    let (an2, bn2) = bs.linearise_numeric(&SVector6::zeros(), 0.0, 1e-6);
    assert!((an2 - a2).abs().max() < 1e-4);
    assert!((bn2 - b2).abs().max() < 1e-6);
}

#[test]
fn balancer_paper_model_differs_from_derived() {
    let b = Balancer::paper();
    let (ap, _) = b.paper_linear_model();
    let (ad, _) = b.derived_linearisation();
    assert!((ap[(4, 1)] - ad[(4, 1)]).abs() > 10.0);
}

#[test]
fn balancer_axle_force_consistent_with_free_dynamics() {
    // Applying the axle force computed for a given ẍ to the free model (no wheel inertia)
    // must reproduce that ẍ and the same θ̈.
    let mut p = BalancerParams::paper();
    p.wheel_inertia_kgm2 = 0.0;
    let b = Balancer::new(p);
    let th = Vector2::new(0.2, -0.1);
    let thd = Vector2::new(0.5, -0.8);
    let u = 1.3;
    let thdd = b.theta_accel(&th, &thd, u).expect("regular");
    let f = b.axle_force(&th, &thd, u, &thdd);
    let acc = b.free_accel(&th, &thd, f).expect("spd");
    assert!((acc[0] - u).abs() < 1e-9);
    assert!((acc[1] - thdd[0]).abs() < 1e-9 && (acc[2] - thdd[1]).abs() < 1e-9);
}

//! Cross-checks of the models against MODELS.md's independently "checked" results: the arm3
//! case-U runs (U4 within 0.01 rad, U3 off by > 0.6 rad) and the balancer's closed loop with
//! the paper's gain on the derived model (an unstable eigenvalue near +40).

use nalgebra::{RowSVector, Vector2, Vector3};
use spine_sim::arm3::{Arm3, QD_U, Q_U};
use spine_sim::balancer::Balancer;
use spine_sim::plants::Arm3Plant;
use spine_sim::Manipulator;

/// Case U desired state at time t: the tip moves uniformly from (0.8, 0) to (0, 0.8) in 4 s.
fn case_u(arm: &Arm3, t: f64, hint: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let s = (t / 4.0).clamp(0.0, 1.0);
    let moving = t < 4.0;
    let tip = Vector2::new(0.8 * (1.0 - s), 0.8 * s);
    let v = if moving {
        Vector2::new(-0.2, 0.2)
    } else {
        Vector2::zeros()
    };
    let hand = std::f64::consts::FRAC_PI_4;
    let q = arm.ik(tip, hand, hint).expect("reachable");
    let qd = arm.ik_rates(&q, v, 0.0).expect("regular");
    let qdd = arm
        .ik_accels(&q, &qd, Vector2::zeros(), 0.0)
        .expect("regular");
    (q, qd, qdd)
}

/// Max |q − q*| over case U with the given law (`gravity`: use g(q*); `track_rate`: use q̇*).
fn run_case_u(gravity: bool, track_rate: bool, k2: Vector3<f64>) -> f64 {
    let arm = Arm3::paper();
    let k3 = Vector3::new(10.0, 10.0, 10.0);
    let mut p = Arm3Plant::new(arm.clone());
    p.set_state(&Vector3::from(Q_U), &Vector3::from(QD_U))
        .expect("finite");
    let mut hint = p.q();
    let mut worst: f64 = 0.0;
    for k in 0..4000 {
        let t = k as f64 * 1e-3;
        let (qs, qds, _) = case_u(&arm, t, &hint);
        hint = qs;
        worst = worst.max((p.q() - qs).abs().max());
        let g = if gravity {
            arm.gravity(&qs)
        } else {
            Vector3::zeros()
        };
        let rate_err = if track_rate { p.qd() - qds } else { p.qd() };
        let u = g - k2.component_mul(&(p.q() - qs)) - k3.component_mul(&rate_err);
        if p.step_torque(&u, 1e-3).is_err() {
            return f64::INFINITY;
        }
    }
    worst
}

#[test]
fn arm3_case_u_matches_models_md() {
    let k2 = Vector3::new(230.0, 150.0, 40.0);
    let u4 = run_case_u(true, true, k2);
    let u3 = run_case_u(false, false, k2);
    eprintln!("case U: U4 max error {u4:.4} rad, U3 max error {u3:.3} rad");
    assert!(u4 < 0.01, "U4 error {u4}");
    assert!(u3 > 0.6, "U3 error {u3}");
}

#[test]
fn paper_gain_destabilises_derived_balancer() {
    let b = Balancer::paper();
    let k = RowSVector::<f64, 6>::from_row_slice(&[
        1.0000, 28.6718, 403.1539, 12.5734, 1.7862, 446.7962,
    ]);
    let (ap, bp) = b.paper_linear_model();
    let (ad, bd) = b.derived_linearisation();
    let max_re = |a: nalgebra::SMatrix<f64, 6, 6>| {
        a.complex_eigenvalues()
            .iter()
            .map(|z| z.re)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let on_paper = max_re(ap - bp * k);
    let on_derived = max_re(ad - bd * k);
    eprintln!(
        "paper K: max Re(eig) on paper model {on_paper:.3}, on derived model {on_derived:.2}"
    );
    assert!(
        on_paper < 0.0,
        "paper K should stabilise the paper's model: {on_paper}"
    );
    assert!(
        (on_derived - 40.0).abs() < 5.0,
        "expected ≈ +40, got {on_derived}"
    );
}

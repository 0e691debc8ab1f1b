//! V̇ ≤ 0 for NPD+ (seed 002, eq. 13–16) on the friction-free plant, along a simulated
//! trajectory: at every sample V̇ = ėᵀMë + ½ėᵀṀė + Σ kpᵢ s(eᵢ) ėᵢ is evaluated with the true
//! closed-loop acceleration and must equal −ėᵀ Kd s(ė) ≤ 0 (this needs the Christoffel C:
//! Ṁ − 2C skew-symmetric).
use nalgebra::{Matrix2, Vector2};
use spine_controllers::arm2::{PdPlus, Saturation, Shape};
use spine_controllers::trajectory::arm2_reference;
use spine_controllers::{Law, State};
use spine_sim::arm2::{Arm2, Arm2Params};
use spine_sim::plants::Arm2Plant;
use spine_sim::Manipulator;

#[test]
fn npd_plus_lyapunov_derivative_is_non_positive() {
    let model = Arm2::new(Arm2Params::frictionless());
    let mut law = PdPlus {
        model: model.clone(),
        kp: Matrix2::from_diagonal(&Vector2::new(150.0, 40.0)),
        kd: Matrix2::from_diagonal(&Vector2::new(90.0, 20.0)),
        shape: Shape::Saturated(Saturation::default()),
    };
    let sat = Saturation::default();
    let mut plant = Arm2Plant::new(model.clone()).with_stick(None);
    plant
        .set_state(&Vector2::new(1.0, 0.5), &Vector2::new(-1.0, 1.0))
        .unwrap();
    let dt = 1e-3;
    let mut v0 = None;
    let mut v_end = 0.0;
    for k in 0..5000 {
        let t = k as f64 * dt;
        let r = arm2_reference(t);
        let x = State::new(plant.q(), plant.qd());
        let tau = law.step(&x, &r, dt).torque().unwrap();
        let (q, qd) = (x.q, x.qd);
        let m = model.mass_matrix(&q);
        let c = model.coriolis(&q, &qd);
        let qdd = m.try_inverse().unwrap() * (tau - c * qd - model.gravity(&q));
        let e = q - r.q;
        let ed = qd - r.qd;
        let edd = qdd - r.qdd;
        let mdot = c + c.transpose();
        let vdot = (ed.transpose() * m * edd)[0]
            + 0.5 * (ed.transpose() * mdot * ed)[0]
            + 150.0 * sat.s(e[0]) * ed[0]
            + 40.0 * sat.s(e[1]) * ed[1];
        let expected = -(90.0 * ed[0] * sat.s(ed[0]) + 20.0 * ed[1] * sat.s(ed[1]));
        let scale = 1.0 + expected.abs();
        assert!(vdot <= 1e-9 * scale, "t={t}: V̇ = {vdot}");
        assert!(
            (vdot - expected).abs() < 1e-8 * scale,
            "t={t}: {vdot} vs {expected}"
        );
        let v = law.lyapunov(&x, &r);
        v0.get_or_insert(v);
        v_end = v;
        plant.step_torque(&tau, dt).unwrap();
    }
    let v0 = v0.unwrap();
    assert!(v_end < 0.01 * v0, "V did not decay: {v0} → {v_end}");
}

#[test]
fn christoffel_coriolis_makes_mdot_minus_2c_skew() {
    let model = Arm2::paper();
    let q = Vector2::new(0.3, -1.2);
    let qd = Vector2::new(0.7, 1.9);
    let h = 1e-6;
    let mdot = (model.mass_matrix(&(q + qd * h)) - model.mass_matrix(&(q - qd * h))) / (2.0 * h);
    let n = mdot - 2.0 * model.coriolis(&q, &qd);
    assert!((n + n.transpose()).norm() < 1e-8, "{n}");
}

//! Acceptance checks for seed 001 (MODELS.md C), computed from the models.
use spine_experiments::seed001::*;

#[test]
fn paper_gain_is_reproduced_and_fails_on_the_derived_model() {
    let (k, sol) = design(true, &PAPER_Q, PAPER_R).expect("design");
    let published = paper_k().expect("gain file");
    for j in 0..6 {
        let got = (k[(0, j)] * 1e4).round() / 1e4;
        assert!(
            (got - published[(0, j)]).abs() < 1.5e-4,
            "K[{j}] = {}",
            k[(0, j)]
        );
    }
    assert!(sol.residual < 1e-9);
    let eig = closed_loop_eigs(false, &published);
    let max_re = eig.iter().map(|l| l.re).fold(f64::MIN, f64::max);
    assert!((max_re - 40.0).abs() < 1.0, "max Re λ = {max_re}");
    assert!(closed_loop_eigs(true, &published)
        .iter()
        .all(|l| l.re < 0.0));
}

#[test]
fn derived_design_balances_the_nonlinear_plant_from_5_7_degrees() {
    let (k, sol) = design(false, &PAPER_Q, PAPER_R).expect("design");
    assert!(sol.closed_loop_eigs.iter().all(|l| l.re < 0.0));
    let r = nonlinear_response(&k, [0.0, TILT0_RAD, TILT0_RAD, 0.0, 0.0, 0.0], 10.0);
    assert!(!r.diverged);
    assert!(
        r.upright_after(0.01) < 10.0,
        "upright only after {}",
        r.upright_after(0.01)
    );
    // The published gain does not: it falls.
    let rp = nonlinear_response(
        &paper_k().unwrap(),
        [0.0, TILT0_RAD, TILT0_RAD, 0.0, 0.0, 0.0],
        10.0,
    );
    assert!(rp.diverged);
}

#[test]
fn tuned_gain_recovers_from_the_papers_tilt() {
    let (k, _) = design(false, &TUNED_Q, TUNED_R).expect("design");
    let (ok, _) = recovers(&k, PAPER_TILT_DEG.to_radians(), 10.0);
    assert!(ok, "tuned gain does not recover from {PAPER_TILT_DEG}°");
    let (tilt, peak) = max_recoverable_tilt(&k, 1.5, 8, 10.0);
    assert!(tilt.to_degrees() >= PAPER_TILT_DEG, "{}", tilt.to_degrees());
    assert!(peak > 0.0 && peak.is_finite());
    // The paper's Q/R on the derived model recovers from less (reported, not asserted exactly).
    let (kp, _) = design(false, &PAPER_Q, PAPER_R).expect("design");
    let (tilt_p, _) = max_recoverable_tilt(&kp, 1.5, 8, 10.0);
    assert!(tilt_p > 0.1 && tilt_p < tilt);
}

#[test]
fn drive_and_turn_profiles_reach_their_targets() {
    use spine_controllers::trajectory::{BalancerProfile, Trapezoid};
    let tr = profile_run(DRIVE_1M, DRIVE_1M.duration_s() + 20.0).expect("run");
    assert!(tr.diverged_at_s.is_none());
    let last = tr.q.last().unwrap();
    assert!((last[0] - 1.0).abs() < 0.02, "x = {}", last[0]);
    let turn = BalancerProfile::Turn {
        x_m: 0.0,
        psi0_rad: 0.0,
        profile: Trapezoid {
            distance: 1.5,
            v_max: 1.0,
            a_max: 2.0,
        },
    };
    let tr = profile_run(turn, turn.duration_s() + 5.0).expect("run");
    let last = tr.q.last().unwrap();
    assert!((last[3] - 1.5).abs() < 0.01, "ψ = {}", last[3]);
    assert!(last[0].abs() < 0.01);
}

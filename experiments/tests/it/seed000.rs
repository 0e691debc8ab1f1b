//! Acceptance checks for seed 000 (MODELS.md A), computed from the simulated model.
use spine_experiments::runner::Trace;
use spine_experiments::seed000::{naive_run, runs, simulate};
use std::collections::HashMap;

fn all() -> HashMap<&'static str, Trace> {
    runs()
        .iter()
        .map(|r| (r.name, simulate(r).expect("simulate")))
        .collect()
}

fn max_err(tr: &Trace, j: usize) -> f64 {
    tr.max_abs_err(j, 0.0, *tr.t.last().unwrap())
}

#[test]
fn seed000_acceptance() {
    let t = all();
    let u4: Vec<f64> = (0..3).map(|j| max_err(&t["U4"], j)).collect();
    let u3: Vec<f64> = (0..3).map(|j| max_err(&t["U3"], j)).collect();
    for (j, e4) in u4.iter().enumerate() {
        assert!(*e4 < 0.02, "U4 joint {j}: {e4}");
        assert!(t["U5"].final_abs_err(j) < 0.005, "U5 joint {j}");
        assert!(
            max_err(&t["A2"], j) < max_err(&t["A1"], j),
            "A2 not below A1 on joint {j}"
        );
    }
    let u4max = u4.iter().cloned().fold(0.0, f64::max);
    let u3max = u3.iter().cloned().fold(0.0, f64::max);
    assert!(u3max > 10.0 * u4max, "U3 {u3max} vs U4 {u4max}");
    let worst = |n: &str| (0..3).map(|j| max_err(&t[n], j)).fold(0.0, f64::max);
    assert!(
        worst("A3") > worst("A2"),
        "A3 {} vs A2 {}",
        worst("A3"),
        worst("A2")
    );
    // Takegaki–Arimoto (U1/U2) lags the moving setpoint; PCT does not.
    assert!(worst("U2") > 3.0 * u4max);
    // Computed torque is the accurate (and expensive) reference.
    assert!(worst("U-CT") < u4max);
}

#[test]
fn naive_sampled_acceleration_feedback_diverges() {
    // −K4 (q̈_meas,prev − q̈*) with K4₃₃ = 10 ≫ M33 ≈ 0.28: the one-step-delayed loop gain
    // −K4/M_eff is far beyond −1, so the sampled loop explodes within a few periods.
    let tr = simulate(&naive_run()).expect("simulate");
    let t_div = tr.diverged_at_s.expect("naive loop should diverge");
    assert!(t_div < 0.1, "diverged only at {t_div}");
    // The same gains in the actuator's inner loop (A2) stay bounded.
    let a2 = simulate(&runs()[6]).expect("A2");
    assert_eq!(runs()[6].name, "A2");
    assert!(a2.diverged_at_s.is_none());
}

#[test]
fn outcome_is_computed_from_the_run_not_quoted() {
    use spine_experiments::outcome::Class;
    use spine_experiments::seed000::outcome;
    let t = all();
    let class = |n: &str| outcome(&t[n]).class;
    assert_eq!(class("U4"), Class::Converged, "{}", outcome(&t["U4"]));
    assert_eq!(class("U-CT"), Class::Converged, "{}", outcome(&t["U-CT"]));
    assert_eq!(class("A3"), Class::Bounded, "{}", outcome(&t["A3"]));
    // U1 (PD + gravity, "fair") keeps a steady lag of ≈ 0.07 rad: bounded, not converged.
    assert_eq!(class("U1"), Class::Bounded, "{}", outcome(&t["U1"]));
    let naive = simulate(&naive_run()).expect("simulate");
    assert_eq!(outcome(&naive).class, Class::Diverged);
    assert!(outcome(&naive)
        .to_string()
        .starts_with("diverged (stopped at "));
}

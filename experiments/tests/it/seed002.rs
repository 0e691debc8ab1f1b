//! Acceptance checks for seed 002 (MODELS.md B), computed from the simulated model.
use spine_experiments::seed002::{metrics, simulate, LAWS, STARTS};

#[test]
fn seed002_acceptance() {
    for (tag, q0) in STARTS {
        let m: Vec<_> = LAWS
            .iter()
            .map(|l| {
                let tr = simulate(l, q0).expect("simulate");
                assert!(tr.diverged_at_s.is_none(), "{tag} {l} diverged");
                metrics(&tr)
            })
            .collect();
        let (pd, npd, tanh) = (&m[0], &m[1], &m[2]);
        for j in 0..2 {
            assert!(
                npd.rms_rad[j] <= 0.2 * pd.rms_rad[j],
                "{tag} joint {j}: NPD+ RMS {} vs PD+ {}",
                npd.rms_rad[j],
                pd.rms_rad[j]
            );
            let ratio = tanh.rms_rad[j] / pd.rms_rad[j];
            assert!(
                (0.75..=1.25).contains(&ratio),
                "{tag} joint {j}: tanh/PD+ = {ratio}"
            );
            assert!(
                npd.peak_torque_nm[j] <= 3.0 * pd.peak_torque_nm[j],
                "{tag} joint {j}: NPD+ peak {} vs PD+ {}",
                npd.peak_torque_nm[j],
                pd.peak_torque_nm[j]
            );
            assert!(
                npd.settle_s[j] < pd.settle_s[j],
                "{tag} joint {j}: settling"
            );
        }
    }
}

//! Seed 002 (nonlinear PD+ tracking, 2-DOF arm with friction, MODELS.md B): PD+, NPD+ and
//! NPD+Tanh from q(0) = (1.0, 5.0) as printed and (1.0, 0.5), q̇(0) = (−1, 1), 20 s at 1 ms.
//! Metrics: RMS error over 5–20 s, settling time under 0.05 rad, peak |τ|. Figures 1–5 of the
//! paper: joint angles vs desired, errors, torques, and s(e) vs tanh vs linear.

use crate::output::{f, md_table, subdir, write_csv, Summary};
use crate::plot::{write_figure, Panel, Series};
use crate::runner::{run_loop, Trace};
use anyhow::Result;
use spine_controllers::arm2::Saturation;
use spine_controllers::trajectory::arm2_reference;
use spine_controllers::{build_law, Setpoint};
use spine_sim::arm2::Arm2;
use spine_sim::plants::Arm2Plant;
use spine_sim::SimPlant;
use std::path::Path;

/// The shipped arm2 gains.
pub const GAINS: &str = include_str!("../../config/robots/arm2/gains.toml");
/// The laws compared (gain-table names).
pub const LAWS: [&str; 3] = ["pd_plus", "npd_plus", "npd_plus_tanh"];
/// Initial positions: as printed, and the suspected intended value.
pub const STARTS: [(&str, [f64; 2]); 2] = [("q2_5.0", [1.0, 5.0]), ("q2_0.5", [1.0, 0.5])];
/// Initial velocity.
pub const QD0: [f64; 2] = [-1.0, 1.0];
/// Duration of each run, s.
pub const T_END_S: f64 = 20.0;
/// Control period, s.
pub const DT_S: f64 = 1e-3;

/// Simulates one law from q0 on the paper's arm (with Karnopp friction).
pub fn simulate(law: &str, q0: [f64; 2]) -> Result<Trace> {
    let mut plant = Arm2Plant::new(Arm2::paper());
    plant.reset(&q0, &QD0)?;
    let mut l = build_law("arm2", law, GAINS)?;
    let sp = |t: f64| -> Result<Setpoint> { Ok(Setpoint::from(&arm2_reference(t))) };
    run_loop(&mut plant, l.as_mut(), sp, T_END_S, DT_S, 1e3)
}

/// Per-run metrics.
#[derive(Clone, Debug)]
pub struct Metrics {
    /// RMS tracking error of each joint over 5–20 s, rad.
    pub rms_rad: [f64; 2],
    /// When each joint's |e| last leaves 0.05 rad, s (∞ if the run diverged).
    pub settle_s: [f64; 2],
    /// Peak |τ| of each joint, N·m.
    pub peak_torque_nm: [f64; 2],
}

/// The metrics of one run.
pub fn metrics(tr: &Trace) -> Metrics {
    Metrics {
        rms_rad: [tr.rms_err(0, 5.0, T_END_S), tr.rms_err(1, 5.0, T_END_S)],
        settle_s: [tr.settling_time(0, 0.05), tr.settling_time(1, 0.05)],
        peak_torque_nm: [tr.peak_effort(0), tr.peak_effort(1)],
    }
}

/// Runs everything and writes CSV, figures and the summary into `<out>/seed002`.
pub fn run(out: &Path, progress: &mut dyn FnMut(&str)) -> Result<Summary> {
    let dir = subdir(out, "seed002")?;
    let mut s = Summary {
        name: "seed002".into(),
        ..Default::default()
    };
    let mut rows = Vec::new();
    for (tag, q0) in STARTS {
        let mut traces = Vec::new();
        for law in LAWS {
            progress(&format!("seed002: {law} from q(0) = {q0:?}"));
            let tr = simulate(law, q0)?;
            rows.push(record_run(&dir, tag, law, q0, &tr, &mut s)?);
            traces.push((law, tr));
        }
        write_start_figures(&dir, tag, q0, &traces, &mut s)?;
    }
    write_shapes_figure(&dir, &mut s)?;
    let table = md_table(
        &[
            "q(0)",
            "law",
            "RMS e1 (5–20 s)",
            "RMS e2",
            "settle e1 <0.05 [s]",
            "settle e2 [s]",
            "peak|τ1| N·m",
            "peak|τ2| N·m",
        ],
        &rows,
    );
    s.markdown = format!(
        "## Seed 002: PD+, NPD+, NPD+Tanh on the 2-DOF arm with friction\n\n\
         Kp = diag(150, 40), Kd = diag(90, 20), T = 1 ms, RK4 at 0.25 ms, Karnopp friction in \
         the plant, q̇(0) = (−1, 1). Errors in rad.\n\n{table}"
    );
    let md = dir.join("summary.md");
    crate::output::write_text(&md, &s.markdown)?;
    s.files.push(md);
    Ok(s)
}

/// Records the run of `law` from start `tag` (q(0) = `q0`): its metrics into `s`, its trace
/// as `<dir>/<tag>_<law>.csv`; returns its row of the summary table.
fn record_run(
    dir: &Path,
    tag: &str,
    law: &str,
    q0: [f64; 2],
    tr: &Trace,
    s: &mut Summary,
) -> Result<Vec<String>> {
    let m = metrics(tr);
    for j in 0..2 {
        s.metrics
            .push((format!("{tag}.{law}.rms_q{}_rad", j + 1), m.rms_rad[j]));
        s.metrics
            .push((format!("{tag}.{law}.settle_q{}_s", j + 1), m.settle_s[j]));
        s.metrics.push((
            format!("{tag}.{law}.peak_tau{}_nm", j + 1),
            m.peak_torque_nm[j],
        ));
    }
    let csv = dir.join(format!("{tag}_{law}.csv"));
    write_csv(
        &csv,
        &[
            "t_s", "q1_rad", "q2_rad", "q1d_rad", "q2d_rad", "tau1_nm", "tau2_nm",
        ],
        &tr.tracking_rows(),
    )?;
    s.files.push(csv);
    Ok(vec![
        format!("({}, {})", q0[0], q0[1]),
        law.to_string(),
        f(m.rms_rad[0], 5),
        f(m.rms_rad[1], 5),
        f(m.settle_s[0], 3),
        f(m.settle_s[1], 3),
        f(m.peak_torque_nm[0], 1),
        f(m.peak_torque_nm[1], 1),
    ])
}

/// One panel per joint (titled `title` with the joint's number), a curve per law of
/// `pick(trace, joint, sample)`.
fn per_joint_panels(
    traces: &[(&str, Trace)],
    title: &str,
    unit: &str,
    pick: impl Fn(&Trace, usize, usize) -> f64,
) -> Vec<Panel> {
    (0..2)
        .map(|j| {
            Panel::new(
                &format!("{title}{}", j + 1),
                "t [s]",
                unit,
                traces
                    .iter()
                    .map(|(law, tr)| Series::new(*law, tr.series(|i| pick(tr, j, i))))
                    .collect(),
            )
        })
        .collect()
}

/// The figures of one start: fig. 1/2, each joint's angle against the desired one; fig. 3,
/// the errors; fig. 4, the torques.
fn write_start_figures(
    dir: &Path,
    tag: &str,
    q0: [f64; 2],
    traces: &[(&str, Trace)],
    s: &mut Summary,
) -> Result<()> {
    for j in 0..2 {
        let mut series: Vec<Series> = traces
            .iter()
            .map(|(law, tr)| Series::new(*law, tr.series(|i| tr.q[i][j])))
            .collect();
        if let Some((_, tr)) = traces.first() {
            series.push(Series::new("desired", tr.series(|i| tr.q_ref[i][j])).reference());
        }
        let png = dir.join(format!("fig{}_q{}_{tag}.png", j + 1, j + 1));
        write_figure(
            &png,
            &format!("Seed 002: joint {} tracking, q(0) = {q0:?}", j + 1),
            &[Panel::new(&format!("q{}", j + 1), "t [s]", "rad", series)],
            1,
        )?;
        s.files.push(png);
    }
    let err_panels = per_joint_panels(traces, "e", "rad", |tr, j, i| tr.q[i][j] - tr.q_ref[i][j]);
    let png = dir.join(format!("fig3_errors_{tag}.png"));
    write_figure(&png, "Seed 002: tracking errors", &err_panels, 2)?;
    s.files.push(png);
    let tau_panels = per_joint_panels(traces, "τ", "N·m", |tr, j, i| tr.effort[i][j]);
    let png = dir.join(format!("fig4_torques_{tag}.png"));
    write_figure(&png, "Seed 002: joint torques", &tau_panels, 2)?;
    s.files.push(png);
    Ok(())
}

/// Fig. 5: s(e), tanh(e) and e.
fn write_shapes_figure(dir: &Path, s: &mut Summary) -> Result<()> {
    let sat = Saturation::default();
    let xs: Vec<f64> = (0..=800).map(|i| -2.0 + i as f64 * 0.005).collect();
    let png = dir.join("fig5_shapes.png");
    write_figure(
        &png,
        "Seed 002: error shaping",
        &[Panel::new(
            "s(e) (α=0.5, β=1, δ=0.01), tanh(e), e",
            "e",
            "φ(e)",
            vec![
                Series::new("s(e)", xs.iter().map(|x| (*x, sat.s(*x))).collect()),
                Series::new("tanh(e)", xs.iter().map(|x| (*x, x.tanh())).collect()),
                Series::new("e", xs.iter().map(|x| (*x, *x)).collect()),
            ],
        )],
        1,
    )?;
    s.files.push(png);
    Ok(())
}

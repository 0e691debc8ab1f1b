//! Seed 000 (partial computed torque, 3-DOF arm, MODELS.md A): runs U1–U5 and A1–A4, plus
//! computed torque and full PCT for reference, and the naive sampled acceleration feedback
//! (which diverges). Gains come from `config/robots/arm3/gains.toml`.
//!
//! Case U runs 4 s (the path's duration), case A runs 1 s; the setpoint holds the end point
//! after the path. Errors are e = q − q*.

use crate::outcome::{classify, Outcome};
use crate::output::{f, md_table, subdir, write_csv, Summary};
use crate::plot::{write_figure, Panel, Series};
use crate::runner::{run_loop, Trace};
use anyhow::{anyhow, Result};
use spine_controllers::trajectory::{Arm3Line, LineCase};
use spine_controllers::{build_law, Setpoint};
use spine_sim::arm3::{Arm3, QD_U, QD_UP, Q_P, Q_U};
use spine_sim::plants::Arm3Plant;
use spine_sim::SimPlant;
use std::path::Path;

/// The shipped arm3 gains.
pub const GAINS: &str = include_str!("../../config/robots/arm3/gains.toml");

/// Control period, s.
pub const DT_S: f64 = 1e-3;

/// One run of the table in MODELS.md A.
#[derive(Clone, Debug)]
pub struct Run {
    /// The run's name in the paper ("U4", "A2"; "U-CT" and the like for the references).
    pub name: &'static str,
    /// The law's table in the arm3 gain file.
    pub table: &'static str,
    /// Which timing of the line task it tracks.
    pub case: LineCase,
    /// Initial joint positions, rad.
    pub q0: [f64; 3],
    /// Initial joint velocities, rad/s.
    pub qd0: [f64; 3],
    /// What the paper says of the run (quoted, not checked).
    pub verdict: &'static str,
}

const ZERO: [f64; 3] = [0.0; 3];

/// The runs, in table order, then the references.
pub fn runs() -> Vec<Run> {
    use LineCase::{Accelerating as A, Uniform as U};
    let r = |name, table, case, q0, qd0, verdict| Run {
        name,
        table,
        case,
        q0,
        qd0,
        verdict,
    };
    vec![
        r("U1", "u1", U, Q_U, QD_U, "fair"),
        r("U2", "u2", U, Q_U, QD_U, "better"),
        r("U3", "u3", U, Q_U, QD_U, "loses control"),
        r("U4", "pct", U, Q_U, QD_U, "best"),
        r("U5", "pct", U, Q_P, QD_UP, "recovers"),
        r("A1", "pct", A, Q_U, ZERO, "loses control"),
        r("A2", "pct_acc", A, Q_U, ZERO, "good"),
        r("A3", "pct_acc_nog", A, Q_U, ZERO, "loses control"),
        r("A4", "pct_acc", A, Q_P, ZERO, "recovers"),
        r("U-full", "pct_full", U, Q_U, QD_U, "(option)"),
        r("U-CT", "ct", U, Q_U, QD_U, "(reference)"),
        r("A-CT", "ct", A, Q_U, ZERO, "(reference)"),
    ]
}

/// The naive sampled acceleration-feedback run (A2's gains, torque mode).
pub fn naive_run() -> Run {
    Run {
        name: "A2-naive",
        table: "pct_acc_naive",
        case: LineCase::Accelerating,
        q0: Q_U,
        qd0: ZERO,
        verdict: "(diverges)",
    }
}

/// Simulates one run on the paper's arm; returns the trace.
pub fn simulate(run: &Run) -> Result<Trace> {
    let mut plant = Arm3Plant::new(Arm3::paper());
    plant.reset(&run.q0, &run.qd0)?;
    let mut law = build_law("arm3", run.table, GAINS)?;
    let mut line = Arm3Line::paper(run.case);
    let sp = move |t: f64| -> Result<Setpoint> {
        let r = line.at(t).map_err(|e| anyhow!("IK at t={t}: {e}"))?;
        Ok(Setpoint::from(&r))
    };
    run_loop(
        &mut plant,
        law.as_mut(),
        sp,
        run.case.duration_s(),
        DT_S,
        1e3,
    )
}

/// The run's outcome, from e(t) = max_j |e_j(t)| (see [`crate::outcome`]).
pub fn outcome(tr: &Trace) -> Outcome {
    let e_max_rad: Vec<f64> = (0..tr.t.len())
        .map(|i| {
            (0..3)
                .map(|j| (tr.q[i][j] - tr.q_ref[i][j]).abs())
                .fold(0.0, f64::max)
        })
        .collect();
    classify(&e_max_rad, tr.diverged_at_s)
}

/// Runs everything and writes CSV, figures and the summary into `<out>/seed000`.
pub fn run(out: &Path, progress: &mut dyn FnMut(&str)) -> Result<Summary> {
    let dir = subdir(out, "seed000")?;
    let mut s = Summary {
        name: "seed000".into(),
        ..Default::default()
    };
    let mut all = runs();
    all.push(naive_run());
    let mut rows = Vec::new();
    let mut traces = Vec::new();
    for run in &all {
        progress(&format!("seed000: {}", run.name));
        let tr = simulate(run)?;
        rows.push(record_run(&dir, run, &tr, &mut s)?);
        traces.push((run.clone(), tr));
    }
    // Figures: errors per joint for each case, and tip paths.
    for (case, tag, names) in [
        (
            LineCase::Uniform,
            "U",
            vec!["U1", "U2", "U3", "U4", "U5", "U-CT"],
        ),
        (
            LineCase::Accelerating,
            "A",
            vec!["A1", "A2", "A3", "A4", "A-CT"],
        ),
    ] {
        let shown: Vec<&(Run, Trace)> = traces
            .iter()
            .filter(|(r, _)| r.case == case && names.contains(&r.name))
            .collect();
        let png = dir.join(format!("errors_{tag}.png"));
        write_figure(
            &png,
            &format!("Seed 000, case {tag}: tracking errors"),
            &case_panels(&shown),
            2,
        )?;
        s.files.push(png);
    }
    s.markdown = summary_markdown(&rows);
    let md = dir.join("summary.md");
    crate::output::write_text(&md, &s.markdown)?;
    s.files.push(md);
    Ok(s)
}

/// Records one run: its metrics into `s`, its trace as `<dir>/<run>.csv`; returns its row
/// of the summary table.
fn record_run(dir: &Path, run: &Run, tr: &Trace, s: &mut Summary) -> Result<Vec<String>> {
    let tf = run.case.duration_s();
    let mut row = vec![run.name.to_string(), run.table.to_string()];
    for j in 0..3 {
        let m = tr.max_abs_err(j, 0.0, tf);
        s.metrics
            .push((format!("{}.max_err_q{}_rad", run.name, j + 1), m));
        row.push(f(m, 4));
    }
    for j in 0..3 {
        let m = tr.final_abs_err(j);
        s.metrics
            .push((format!("{}.final_err_q{}_rad", run.name, j + 1), m));
        row.push(f(m, 4));
    }
    let peak = (0..3).map(|j| tr.peak_effort(j)).fold(0.0, f64::max);
    s.metrics
        .push((format!("{}.peak_torque_nm", run.name), peak));
    row.push(f(peak, 1));
    row.push(outcome(tr).to_string());
    row.push(run.verdict.to_string());
    let csv = dir.join(format!("{}.csv", run.name));
    write_csv(
        &csv,
        &[
            "t_s",
            "q1_rad",
            "q2_rad",
            "q3_rad",
            "q1_ref_rad",
            "q2_ref_rad",
            "q3_ref_rad",
            "tau1_nm",
            "tau2_nm",
            "tau3_nm",
        ],
        &tr.tracking_rows(),
    )?;
    s.files.push(csv);
    Ok(row)
}

/// A run's curve, drawn as a reference when the run is computed torque's.
fn curve_of(run: &Run, points: Vec<(f64, f64)>) -> Series {
    let curve = Series::new(run.name, points);
    if run.table == "ct" {
        curve.reference()
    } else {
        curve
    }
}

/// The panels of one case's figure: the error of each joint, then the tip paths with the
/// desired line.
fn case_panels(shown: &[&(Run, Trace)]) -> Vec<Panel> {
    let mut panels: Vec<Panel> = (0..3)
        .map(|j| {
            let series = shown
                .iter()
                .map(|(r, tr)| {
                    let e = tr.err(j);
                    curve_of(r, tr.series(|i| e[i]))
                })
                .collect();
            Panel::new(
                &format!("e{} = q{} − q{}*", j + 1, j + 1, j + 1),
                "t [s]",
                "rad",
                series,
            )
        })
        .collect();
    let arm = Arm3::paper();
    let mut tip: Vec<Series> = shown
        .iter()
        .map(|(r, tr)| {
            let pts =
                tr.q.iter()
                    .map(|q| {
                        let p = arm.fk(&nalgebra::Vector3::new(q[0], q[1], q[2]));
                        (p.x, p.y)
                    })
                    .collect();
            curve_of(r, pts)
        })
        .collect();
    tip.push(Series::new("desired", vec![(0.8, 0.0), (0.0, 0.8)]).reference());
    panels.push(Panel::new("tip path", "x [m]", "y [m]", tip));
    panels
}

/// The summary: how the runs were made and judged, then the table of `rows`.
fn summary_markdown(rows: &[Vec<String>]) -> String {
    let table = md_table(
        &[
            "run",
            "law (table)",
            "max|e1|",
            "max|e2|",
            "max|e3|",
            "final|e1|",
            "final|e2|",
            "final|e3|",
            "peak|τ| N·m",
            "outcome (computed)",
            "paper's verdict",
        ],
        rows,
    );
    format!(
        "## Seed 000: partial computed torque on the 3-DOF arm\n\n\
         RK4 at 0.25 ms, command held over each 1 ms period. Errors in rad; case U over 4 s, \
         case A over 1 s. Eq. 29's K4 term runs in the actuator's acceleration loop \
         (A2–A4); A2-naive feeds back the previous sample's measured acceleration instead.\n\n\
         The outcome is computed from e(t) = max_j |e_j(t)| alone: diverged if the run stopped, \
         e is non-finite or the last 10 % of the run has max e > π rad; converged if that max \
         is below 0.01 rad and not above the max over the 10 % before (or below 1e-4 rad); \
         bounded otherwise. \
         The paper's verdict is quoted beside it, not checked.\n\n{table}"
    )
}

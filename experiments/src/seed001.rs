//! Seed 001 (two-wheel self-balancing humanoid, MODELS.md C): LQR on the paper's linear model
//! and on the model derived from the Lagrangian, simulated on the nonlinear plant.
//!
//! - zero-input response from 0.1 rad (5.7°) on both tilts, as the paper's fig. 4 a–d (x, θ1,
//!   θ2, ẋ): the paper's K on the paper's linear model, and the K designed on the derived
//!   model (paper's Q, R) on the nonlinear plant; the paper's K on the nonlinear plant diverges;
//! - the closed-loop eigenvalues of the paper's K on the derived model (one ≈ +40);
//! - bisection for the largest initial tilt (θ1 = θ2 = θ0, at rest) each gain recovers from on
//!   the nonlinear plant, with the peak axle acceleration it needs, next to the paper's 28.66°;
//! - drive-forward and turn setpoint profiles on the nonlinear plant.
//!
//! RK4 at 0.25 ms, u = ẍ held over each 1 ms period.

use crate::output::{f, md_table, subdir, write_csv, Summary};
use crate::plot::{write_figure, Panel, Series};
use crate::runner::{run_loop, Trace};
use anyhow::{anyhow, Result};
use nalgebra::{DMatrix, SMatrix, SVector};
use spine_controllers::gains::{balancer_law, GainTable};
use spine_controllers::lqr;
use spine_controllers::trajectory::{BalancerProfile, Trapezoid};
use spine_controllers::{DynAdapter, Setpoint};
use spine_sim::balancer::Balancer;
use spine_sim::integrate::zoh_rk4;
use spine_sim::plants::BalancerPlant;
use spine_sim::SimPlant;
use std::path::Path;

/// The shipped balancer gains.
pub const GAINS: &str = include_str!("../../config/robots/balancer/gains.toml");
/// Control period, s.
pub const DT_S: f64 = 1e-3;
/// RK4 substeps per control period.
pub const SUBSTEPS: usize = 4;
/// The paper's Q diagonal (weights of x, θ1, θ2, ẋ, θ̇1, θ̇2).
pub const PAPER_Q: [f64; 6] = [1.0, 100.0, 100.0, 100.0, 1.0, 1.0];
/// The paper's R (weight of u = ẍ).
pub const PAPER_R: f64 = 1.0;
/// The paper's claimed recoverable tilt, degrees.
pub const PAPER_TILT_DEG: f64 = 28.66;
/// Initial tilt of fig. 4, rad.
pub const TILT0_RAD: f64 = 0.1;

/// Row-vector gain.
pub type Gain = SMatrix<f64, 1, 6>;

/// The paper's linear model (`paper = true`) or the derived model's linearisation, A and B
/// of ż = A z + B u.
fn linear_model(paper: bool) -> (SMatrix<f64, 6, 6>, SVector<f64, 6>) {
    let bal = Balancer::paper();
    if paper {
        bal.paper_linear_model()
    } else {
        bal.derived_linearisation()
    }
}

/// [`linear_model`] as dynamic matrices, for the LQR functions.
fn linear_model_dyn(paper: bool) -> (DMatrix<f64>, DMatrix<f64>) {
    let (a, b) = linear_model(paper);
    (
        DMatrix::from_fn(6, 6, |i, j| a[(i, j)]),
        DMatrix::from_fn(6, 1, |i, _| b[i]),
    )
}

/// CARE design on the paper's (`paper = true`) or the derived linear model.
pub fn design(paper: bool, q_diag: &[f64; 6], r: f64) -> Result<(Gain, lqr::LqrSolution)> {
    let (a, b) = linear_model_dyn(paper);
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(q_diag));
    let sol = lqr::care(&a, &b, &q, &DMatrix::from_element(1, 1, r))?;
    let k = Gain::from_fn(|_, j| sol.k[(0, j)]);
    Ok((k, sol))
}

/// The paper's published K, from the gain file.
pub fn paper_k() -> Result<Gain> {
    let t = GainTable::parse(GAINS, "lqr_paper")?;
    Ok(balancer_law(&t)?.k)
}

/// Closed-loop eigenvalues of A − B K on the paper's or the derived model.
pub fn closed_loop_eigs(paper: bool, k: &Gain) -> Vec<nalgebra::Complex<f64>> {
    let (a, b) = linear_model_dyn(paper);
    let kd = DMatrix::from_fn(1, 6, |_, j| k[(0, j)]);
    lqr::eigenvalues(&(a - b * kd))
}

/// A balance-only response: time, z = [x, θ1, θ2, ẋ, θ̇1, θ̇2], u.
#[derive(Clone, Debug, Default)]
pub struct Response {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// The state z at each sample.
    pub z: Vec<[f64; 6]>,
    /// The input u = ẍ computed at each sample, m/s².
    pub u: Vec<f64>,
    /// Whether the run stopped early: fallen (a tilt past π/2), non-finite or unbounded.
    pub diverged: bool,
}

impl Response {
    /// max |z_i| over the samples at t ≥ `t0`.
    pub fn max_abs(&self, i: usize, t0: f64) -> f64 {
        self.t
            .iter()
            .zip(&self.z)
            .filter(|(t, _)| **t >= t0)
            .map(|(_, z)| z[i].abs())
            .fold(0.0, f64::max)
    }
    /// max |u| over the run, m/s².
    pub fn peak_u(&self) -> f64 {
        self.u.iter().map(|u| u.abs()).fold(0.0, f64::max)
    }
    /// Earliest time after which both tilts stay below `tol` (∞ if never or diverged).
    pub fn upright_after(&self, tol: f64) -> f64 {
        if self.diverged {
            return f64::INFINITY;
        }
        let mut t_ok = 0.0;
        for (i, z) in self.z.iter().enumerate() {
            if z[1].abs() >= tol || z[2].abs() >= tol {
                t_ok = self.t.get(i + 1).cloned().unwrap_or(f64::INFINITY);
            }
        }
        t_ok
    }
}

/// u = −K z on the paper's linear model, RK4 with ZOH.
pub fn linear_response(paper: bool, k: &Gain, z0: [f64; 6], t_end_s: f64) -> Response {
    let (a, b) = linear_model(paper);
    let mut z = SVector::<f64, 6>::from_column_slice(&z0);
    let mut out = Response::default();
    let steps = (t_end_s / DT_S).round() as usize;
    let mut f = |_t: f64, z: &SVector<f64, 6>, u: &f64| a * z + b * *u;
    for n in 0..=steps {
        let t = n as f64 * DT_S;
        let u = -(k * z)[0];
        out.t.push(t);
        out.z.push([z[0], z[1], z[2], z[3], z[4], z[5]]);
        out.u.push(u);
        if !z.iter().all(|v| v.is_finite() && v.abs() < 1e6) {
            out.diverged = true;
            break;
        }
        z = zoh_rk4(&mut f, t, &z, &u, DT_S, SUBSTEPS);
    }
    out
}

/// u = −K z (both wheels) on the nonlinear plant; stops when a tilt passes π/2 (fallen).
pub fn nonlinear_response(k: &Gain, z0: [f64; 6], t_end_s: f64) -> Response {
    let mut plant = BalancerPlant::new(Balancer::paper()).with_substeps(SUBSTEPS);
    let mut out = Response::default();
    let pos = SVector::<f64, 4>::new(z0[0], z0[1], z0[2], 0.0);
    let vel = SVector::<f64, 4>::new(z0[3], z0[4], z0[5], 0.0);
    if plant.set_state(&pos, &vel).is_err() {
        out.diverged = true;
        return out;
    }
    let steps = (t_end_s / DT_S).round() as usize;
    for n in 0..=steps {
        let t = n as f64 * DT_S;
        let z = plant.z();
        let u = -(k * z)[0];
        out.t.push(t);
        out.z.push([z[0], z[1], z[2], z[3], z[4], z[5]]);
        out.u.push(u);
        let fallen = z[1].abs() > std::f64::consts::FRAC_PI_2
            || z[2].abs() > std::f64::consts::FRAC_PI_2
            || !z.iter().all(|v| v.is_finite());
        if fallen {
            out.diverged = true;
            break;
        }
        if n < steps && plant.step_axle_accel(u, DT_S).is_err() {
            out.diverged = true;
            break;
        }
    }
    out
}

/// Whether gain `k` brings the nonlinear plant back upright (|θ| < 0.01 rad) from
/// θ1 = θ2 = `tilt_rad` at rest within `t_end_s`; returns the response too.
pub fn recovers(k: &Gain, tilt_rad: f64, t_end_s: f64) -> (bool, Response) {
    let r = nonlinear_response(k, [0.0, tilt_rad, tilt_rad, 0.0, 0.0, 0.0], t_end_s);
    let ok = !r.diverged && r.upright_after(0.01) < t_end_s;
    (ok, r)
}

/// Largest tilt in [0, hi] recovered from (bisection, `iters` halvings), with the peak |u|
/// needed at that tilt. Assumes the recoverable set is an interval from 0.
pub fn max_recoverable_tilt(k: &Gain, hi_rad: f64, iters: usize, t_end_s: f64) -> (f64, f64) {
    let (ok_hi, r_hi) = recovers(k, hi_rad, t_end_s);
    if ok_hi {
        return (hi_rad, r_hi.peak_u());
    }
    let (mut lo, mut hi) = (0.0, hi_rad);
    let mut peak = 0.0;
    for _ in 0..iters {
        let mid = 0.5 * (lo + hi);
        let (ok, r) = recovers(k, mid, t_end_s);
        if ok {
            lo = mid;
            peak = r.peak_u();
        } else {
            hi = mid;
        }
    }
    (lo, peak)
}

/// The gains whose recoverable tilt is reported: (label, Q diagonal, R).
pub fn tuned_designs() -> Vec<(&'static str, [f64; 6], f64)> {
    vec![
        ("derived, paper Q/R", PAPER_Q, PAPER_R),
        ("derived, tuned Q", TUNED_Q, TUNED_R),
        ("derived, gentle Q/R", GENTLE_Q, GENTLE_R),
    ]
}

/// The tuned weights (also in `config/robots/balancer/gains.toml` as `[lqr_tuned]`): less weight
/// on ẋ, more on the tilt rates, so the robot leans back early instead of racing the axle.
pub const TUNED_Q: [f64; 6] = [1.0, 100.0, 100.0, 1.0, 10.0, 10.0];
/// R of the tuned design.
pub const TUNED_R: f64 = 1.0;
/// A gentler design (`[lqr_gentle]`): nearly as large a basin with half the peak
/// acceleration.
pub const GENTLE_Q: [f64; 6] = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
/// R of the gentle design.
pub const GENTLE_R: f64 = 100.0;

fn zcsv(path: &Path, r: &Response) -> Result<()> {
    let rows: Vec<Vec<f64>> =
        r.t.iter()
            .zip(&r.z)
            .zip(&r.u)
            .map(|((t, z), u)| {
                let mut v = vec![*t];
                v.extend(z);
                v.push(*u);
                v
            })
            .collect();
    write_csv(
        path,
        &[
            "t_s",
            "x_m",
            "theta1_rad",
            "theta2_rad",
            "xd_mps",
            "theta1d_radps",
            "theta2d_radps",
            "u_mps2",
        ],
        &rows,
    )
}

fn fig4(path: &Path, title: &str, runs: &[(&str, &Response)]) -> Result<()> {
    let labels = ["x [m]", "θ1 [rad]", "θ2 [rad]", "ẋ [m/s]"];
    let idx = [0usize, 1, 2, 3];
    let panels: Vec<Panel> = idx
        .iter()
        .zip(labels)
        .map(|(i, l)| {
            Panel::new(
                l,
                "t [s]",
                l,
                runs.iter()
                    .map(|(name, r)| {
                        Series::new(
                            *name,
                            r.t.iter().zip(&r.z).map(|(t, z)| (*t, z[*i])).collect(),
                        )
                    })
                    .collect(),
            )
        })
        .collect();
    write_figure(path, title, &panels, 2)
}

/// Drive/turn with the full law (translation + rotation) on the nonlinear plant.
pub fn profile_run(profile: BalancerProfile, t_end_s: f64) -> Result<Trace> {
    let t = GainTable::parse(GAINS, "lqr_derived")?;
    let mut law = DynAdapter::<_, 4>::new(balancer_law(&t)?);
    let mut plant = BalancerPlant::new(Balancer::paper()).with_substeps(SUBSTEPS);
    plant.reset(&[0.0; 4], &[0.0; 4])?;
    let sp = move |t: f64| -> Result<Setpoint> { Ok(Setpoint::from(&profile.at(t))) };
    run_loop(&mut plant, &mut law, sp, t_end_s, DT_S, 1e3)
}

/// Driving 1 m forward from the origin (0.5 m/s, 0.5 m/s²).
pub const DRIVE_1M: BalancerProfile = BalancerProfile::Drive {
    x0_m: 0.0,
    psi_rad: 0.0,
    profile: Trapezoid {
        distance: 1.0,
        v_max: 0.5,
        a_max: 0.5,
    },
};

/// Turning 90° in place at the origin (1 rad/s, 2 rad/s²).
pub const TURN_90DEG: BalancerProfile = BalancerProfile::Turn {
    x_m: 0.0,
    psi0_rad: 0.0,
    profile: Trapezoid {
        distance: std::f64::consts::FRAC_PI_2,
        v_max: 1.0,
        a_max: 2.0,
    },
};

/// Runs everything and writes CSV, figures and the summary into `<out>/seed001`.
pub fn run(out: &Path, progress: &mut dyn FnMut(&str)) -> Result<Summary> {
    let dir = subdir(out, "seed001")?;
    let mut s = Summary {
        name: "seed001".into(),
        markdown: String::from("## Seed 001: LQR balance of the two-wheel humanoid\n\n"),
        ..Default::default()
    };
    let gains = report_designs(&mut s)?;
    progress("seed001: zero-input responses");
    report_zero_input(&dir, &gains, &mut s)?;
    report_recoverable_tilt(&mut s, progress)?;
    progress("seed001: drive and turn profiles");
    report_profiles(&dir, &mut s)?;
    let mdp = dir.join("summary.md");
    crate::output::write_text(&mdp, &s.markdown)?;
    s.files.push(mdp);
    Ok(s)
}

/// The gains the zero-input responses compare.
struct Gains {
    /// The paper's published K.
    published: Gain,
    /// CARE on the derived model with the paper's Q and R.
    derived: Gain,
}

/// The largest real part of a set of eigenvalues.
fn max_re(e: &[nalgebra::Complex<f64>]) -> f64 {
    e.iter().map(|l| l.re).fold(f64::MIN, f64::max)
}

/// A gain's entries, four decimals each.
fn fmt_k(k: &Gain) -> String {
    k.iter()
        .map(|v| format!("{v:.4}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The LQR designs: the published K and CARE on both models with the paper's weights, each
/// with its closed-loop stability on both models.
fn report_designs(s: &mut Summary) -> Result<Gains> {
    let (k_paper_design, sol_paper) = design(true, &PAPER_Q, PAPER_R)?;
    let k_pub = paper_k()?;
    let (k_derived, sol_derived) = design(false, &PAPER_Q, PAPER_R)?;
    let eig_pub_derived = closed_loop_eigs(false, &k_pub);
    s.metrics
        .push(("paper_K_on_derived.max_re".into(), max_re(&eig_pub_derived)));
    s.metrics
        .push(("paper_design.residual".into(), sol_paper.residual));
    s.metrics
        .push(("derived_design.residual".into(), sol_derived.residual));
    s.markdown.push_str(&md_table(
        &[
            "gain",
            "K",
            "max Re λ(A−BK), paper model",
            "max Re λ, derived model",
        ],
        &[
            vec![
                "published (paper)".into(),
                fmt_k(&k_pub),
                f(max_re(&closed_loop_eigs(true, &k_pub)), 3),
                f(max_re(&eig_pub_derived), 3),
            ],
            vec![
                "CARE on paper model, paper Q/R".into(),
                fmt_k(&k_paper_design),
                f(max_re(&sol_paper.closed_loop_eigs), 3),
                f(max_re(&closed_loop_eigs(false, &k_paper_design)), 3),
            ],
            vec![
                "CARE on derived model, paper Q/R".into(),
                fmt_k(&k_derived),
                f(max_re(&closed_loop_eigs(true, &k_derived)), 3),
                f(max_re(&sol_derived.closed_loop_eigs), 3),
            ],
        ],
    ));
    Ok(Gains {
        published: k_pub,
        derived: k_derived,
    })
}

/// The peak |ẋ| of a response and when it happens.
fn peak_speed(r: &Response) -> (f64, f64) {
    let (mut vm, mut tm) = (0.0, 0.0);
    for (t, z) in r.t.iter().zip(&r.z) {
        if z[3].abs() > vm {
            vm = z[3].abs();
            tm = *t;
        }
    }
    (vm, tm)
}

/// Fig. 4: the zero-input responses from 0.1 rad, as CSV, a figure and a table.
fn report_zero_input(dir: &Path, gains: &Gains, s: &mut Summary) -> Result<()> {
    let z0 = [0.0, TILT0_RAD, TILT0_RAD, 0.0, 0.0, 0.0];
    let lin = linear_response(true, &gains.published, z0, 10.0);
    let nl = nonlinear_response(&gains.derived, z0, 10.0);
    let nl_pub = nonlinear_response(&gains.published, z0, 10.0);
    for (name, r) in [
        ("paper_K_paper_linear", &lin),
        ("derived_K_nonlinear", &nl),
        ("paper_K_nonlinear", &nl_pub),
    ] {
        let p = dir.join(format!("{name}.csv"));
        zcsv(&p, r)?;
        s.files.push(p);
    }
    let png = dir.join("fig4_zero_input.png");
    fig4(
        &png,
        "Seed 001 fig. 4: from θ1 = θ2 = 0.1 rad",
        &[
            ("paper K, paper linear model", &lin),
            ("derived-model K, nonlinear plant", &nl),
        ],
    )?;
    s.files.push(png);
    let rows: Vec<Vec<String>> = [
        ("paper K, paper linear model", &lin),
        ("derived K, nonlinear plant", &nl),
        ("paper K, nonlinear plant", &nl_pub),
    ]
    .into_iter()
    .map(|(name, r)| {
        let (vm, tm) = peak_speed(r);
        vec![
            name.into(),
            if r.diverged {
                format!("falls at {:.3} s", r.t.last().cloned().unwrap_or(0.0))
            } else {
                f(r.upright_after(0.01), 3)
            },
            f(vm, 3),
            f(tm, 3),
            f(r.max_abs(0, 0.0), 3),
            f(r.peak_u(), 1),
        ]
    })
    .collect();
    s.metrics.push((
        "derived_K_nonlinear.upright_after_s".into(),
        nl.upright_after(0.01),
    ));
    s.metrics.push((
        "derived_K_nonlinear.max_tilt_after_10s".into(),
        nl.max_abs(1, 10.0).max(nl.max_abs(2, 10.0)),
    ));
    s.metrics.push((
        "paper_K_nonlinear.diverged".into(),
        if nl_pub.diverged { 1.0 } else { 0.0 },
    ));
    s.markdown
        .push_str("\n### Zero-input response from θ1 = θ2 = 0.1 rad (5.7°), fig. 4\n\n");
    s.markdown.push_str(&md_table(
        &[
            "case",
            "|θ| < 0.01 after [s]",
            "peak |ẋ| [m/s]",
            "at [s]",
            "max |x| [m]",
            "peak |u| [m/s²]",
        ],
        &rows,
    ));
    Ok(())
}

/// The largest recoverable initial tilt of each of [`tuned_designs`], by bisection.
fn report_recoverable_tilt(s: &mut Summary, progress: &mut dyn FnMut(&str)) -> Result<()> {
    s.markdown.push_str(&format!(
        "\n### Largest recoverable initial tilt (θ1 = θ2, at rest; nonlinear plant; upright \
         within 10 s), paper claims {PAPER_TILT_DEG}°\n\n"
    ));
    let mut rows = vec![vec![
        "published paper K".into(),
        "–".into(),
        "0 (unstable on the derived model)".into(),
        "–".into(),
    ]];
    for (label, q, r) in tuned_designs() {
        progress(&format!("seed001: bisection for {label}"));
        let (k, _) = design(false, &q, r)?;
        let (tilt, peak) = max_recoverable_tilt(&k, 1.5, 14, 10.0);
        s.metrics
            .push((format!("{label}.max_tilt_deg"), tilt.to_degrees()));
        s.metrics.push((format!("{label}.peak_u_mps2"), peak));
        rows.push(vec![
            label.into(),
            format!("Q = diag{q:?}, R = {r}"),
            format!("{:.2}°", tilt.to_degrees()),
            f(peak, 1),
        ]);
    }
    s.markdown.push_str(&md_table(
        &["gain", "weights", "max tilt", "peak |u| needed [m/s²]"],
        &rows,
    ));
    Ok(())
}

/// [`DRIVE_1M`] and [`TURN_90DEG`] with the full law on the nonlinear plant: how close each
/// ends to its target, a figure each and a table.
fn report_profiles(dir: &Path, s: &mut Summary) -> Result<()> {
    let mut rows = Vec::new();
    for (name, p) in [("drive 1 m", DRIVE_1M), ("turn 90°", TURN_90DEG)] {
        let tr = profile_run(p, p.duration_s() + 20.0)?;
        let last = tr.q.last().cloned().ok_or_else(|| anyhow!("empty trace"))?;
        let target = p.at(1e9).q;
        let max_tilt =
            tr.q.iter()
                .map(|q| q[1].abs().max(q[2].abs()))
                .fold(0.0, f64::max);
        s.metrics
            .push((format!("{name}.final_x_err_m"), last[0] - target[0]));
        s.metrics
            .push((format!("{name}.final_psi_err_rad"), last[3] - target[3]));
        rows.push(vec![
            name.into(),
            f(last[0] - target[0], 4),
            f(last[3] - target[3], 4),
            f(max_tilt, 4),
            match tr.diverged_at_s {
                Some(t) => format!("fell at {t:.2} s"),
                None => "ok".into(),
            },
        ]);
        let png = dir.join(format!("profile_{}.png", crate::output::file_slug(name)));
        write_figure(
            &png,
            &format!("Seed 001: {name} (derived-model LQR)"),
            &profile_panels(&tr),
            2,
        )?;
        s.files.push(png);
    }
    s.markdown.push_str(
        "\n### Setpoint profiles on the nonlinear plant (derived-model K, heading PD)\n\n",
    );
    s.markdown.push_str(&md_table(
        &[
            "profile",
            "final x − x* [m]",
            "final ψ − ψ* [rad]",
            "max tilt [rad]",
            "outcome",
        ],
        &rows,
    ));
    Ok(())
}

/// Joint `j` of a run (named `name`) against its setpoint (`name*`, dashed).
fn against_setpoint(title: &str, unit: &str, tr: &Trace, j: usize, name: &str) -> Panel {
    Panel::new(
        title,
        "t [s]",
        unit,
        vec![
            Series::new(name, tr.series(|i| tr.q[i][j])),
            Series::new(format!("{name}*"), tr.series(|i| tr.q_ref[i][j])).reference(),
        ],
    )
}

/// Two curves over time: entries `j` of `rows` (one row per sample of `tr`), each with
/// its name.
fn two_curves(
    title: &str,
    unit: &str,
    tr: &Trace,
    rows: &[Vec<f64>],
    curves: [(&str, usize); 2],
) -> Panel {
    Panel::new(
        title,
        "t [s]",
        unit,
        curves
            .iter()
            .map(|(name, j)| Series::new(*name, tr.series(|i| rows[i][*j])))
            .collect(),
    )
}

/// The panels of a profile run: x against x*, the tilts, ψ against ψ* and the wheel
/// accelerations.
fn profile_panels(tr: &Trace) -> Vec<Panel> {
    vec![
        against_setpoint("x vs x*", "m", tr, 0, "x"),
        two_curves("tilts", "rad", tr, &tr.q, [("θ1", 1), ("θ2", 2)]),
        against_setpoint("heading", "rad", tr, 3, "ψ"),
        two_curves(
            "wheel accelerations",
            "m/s²",
            tr,
            &tr.cmd,
            [("a_L", 0), ("a_R", 1)],
        ),
    ]
}

//! `spine lqr`: design an LQR gain with the controllers crate's CARE/DARE solvers and print
//! K (4 decimals), the closed-loop eigenvalues, the relative Riccati residual and the
//! controllability/observability ranks; or, with `--json`, one JSON object with K, the
//! Riccati solution P, the eigenvalues and the residual at full precision, for scripts.
//! For the balancer models or any A, B, Q, R from TOML.

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use nalgebra::{DMatrix, DVector};
use spine::cli_values::Real;
use spine_controllers::lqr;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Built-in models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum LqrModel {
    /// The paper's linear balancer model (seed 001, eq. 17–21).
    BalancerPaper,
    /// The linearisation of the balancer's Lagrangian (the model that matches the robot).
    BalancerDerived,
}

/// The examples of `-h` and `--help`; they differ in where the matrices format is.
macro_rules! lqr_examples {
    ($format:literal) => {
        concat!(
            "Examples:\n",
            "  spine lqr --model balancer-paper                 the paper's gain K\n",
            "  spine lqr --model balancer-derived --q 1,100,100,100,1,1 --r 1\n",
            "  spine lqr --model balancer-derived --dt 0.001    DARE on the ZOH-discretised model\n",
            "  spine lqr --model balancer-paper --json          K, P, eigenvalues, residual as JSON\n",
            "  spine lqr --matrices my_system.toml              any A, B, Q, R (format",
            $format,
            ")"
        )
    };
}

const EXAMPLES: &str = lqr_examples!(": --help");

const MATRICES_HELP: &str = concat!(
    lqr_examples!(" below"),
    "\n\n\
--json prints one object: title, equation (CARE or DARE), dt_s, n, controllability_rank,
observability_rank, k and p (arrays of rows), closed_loop_eigenvalues ([{re, im}]) and
residual, every number at full precision.

--matrices: a TOML file with the matrices (rows as arrays). Example:

    # continuous-time model x' = A x + B u
    a = [[0.0, 1.0],
         [3.0, -0.5]]
    b = [[0.0],
         [1.0]]
    q = [1.0, 1.0]      # diagonal, or a full matrix [[..],[..]] (symmetric PSD)
    r = 1.0             # scalar, diagonal [..], or full matrix (symmetric PD)
    # dt = 0.01         # optional: discretise A, B by zero-order hold, then solve the DARE
    # discrete = true   # optional: A, B are already discrete; solve the DARE
    # c = [[1.0, 0.0]]  # optional: output matrix for the observability rank (default: Q^½)"
);

/// Arguments of `spine lqr`.
#[derive(Args, Debug)]
#[command(after_help = EXAMPLES, after_long_help = MATRICES_HELP)]
pub(crate) struct LqrArgs {
    /// Built-in model to design on.
    #[arg(
        long,
        value_enum,
        conflicts_with = "matrices",
        required_unless_present = "matrices"
    )]
    pub(crate) model: Option<LqrModel>,
    /// State weight Q as a comma-separated diagonal, each ≥ 0 (built-in models; default
    /// the paper's 1,100,100,100,1,1).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "Q",
        value_parser = Real::closed(0.0, f64::INFINITY, "").parser()
    )]
    pub(crate) q: Option<Vec<f64>>,
    /// Input weight R, > 0 (built-in models; default 1).
    #[arg(long, value_name = "R", value_parser = Real::above(0.0, f64::INFINITY, "").parser())]
    pub(crate) r: Option<f64>,
    /// Sample period in seconds (> 0 and ≤ 1000): discretise by zero-order hold and solve
    /// the DARE.
    #[arg(long, value_name = "SECONDS", value_parser = DT_S.parser())]
    pub(crate) dt: Option<f64>,
    /// Read A, B, Q, R from a TOML file (see the format below).
    #[arg(long, value_name = "FILE.toml")]
    pub(crate) matrices: Option<PathBuf>,
    /// Print one JSON object (K, P, eigenvalues, residual, ranks at full precision)
    /// instead of the text report.
    #[arg(long)]
    pub(crate) json: bool,
}

/// Sample periods `--dt` (and a matrices file's `dt`) may take.
const DT_S: Real = Real::above(0.0, 1000.0, "s");

/// One LQR problem.
#[derive(Clone, Debug)]
pub(crate) struct Problem {
    pub(crate) a: DMatrix<f64>,
    pub(crate) b: DMatrix<f64>,
    pub(crate) q: DMatrix<f64>,
    pub(crate) r: DMatrix<f64>,
    pub(crate) c: Option<DMatrix<f64>>,
    /// Sample period for ZOH discretisation (DARE).
    pub(crate) dt_s: Option<f64>,
    /// A, B already discrete (DARE).
    pub(crate) discrete: bool,
    pub(crate) title: String,
}

fn balancer(model: LqrModel) -> (DMatrix<f64>, DMatrix<f64>) {
    let bal = spine_sim::balancer::Balancer::paper();
    let (a, b) = match model {
        LqrModel::BalancerPaper => bal.paper_linear_model(),
        LqrModel::BalancerDerived => bal.derived_linearisation(),
    };
    (
        DMatrix::from_fn(6, 6, |i, j| a[(i, j)]),
        DMatrix::from_fn(6, 1, |i, _| b[i]),
    )
}

fn toml_matrix(v: &toml::Value, key: &str) -> Result<DMatrix<f64>> {
    let num = |x: &toml::Value| -> Result<f64> {
        let f = match x {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(i) => *i as f64,
            _ => bail!("{key}: entries must be numbers"),
        };
        if !f.is_finite() {
            bail!("{key}: NaN or infinite entry");
        }
        Ok(f)
    };
    match v {
        toml::Value::Float(_) | toml::Value::Integer(_) => Ok(DMatrix::from_element(1, 1, num(v)?)),
        toml::Value::Array(rows) if rows.iter().all(|r| r.is_array()) && !rows.is_empty() => {
            let data: Vec<Vec<f64>> = rows
                .iter()
                .map(|r| {
                    r.as_array()
                        .map(|a| a.iter().map(num).collect::<Result<Vec<f64>>>())
                        .unwrap_or_else(|| bail!("{key}: rows must be arrays"))
                })
                .collect::<Result<_>>()?;
            let n = data.len();
            let m = data[0].len();
            if m == 0 || data.iter().any(|r| r.len() != m) {
                bail!("{key}: rows must all have the same, non-zero length");
            }
            Ok(DMatrix::from_fn(n, m, |i, j| data[i][j]))
        }
        toml::Value::Array(d) => {
            let d: Vec<f64> = d.iter().map(num).collect::<Result<_>>()?;
            if d.is_empty() {
                bail!("{key}: empty");
            }
            Ok(DMatrix::from_diagonal(&DVector::from_vec(d)))
        }
        _ => bail!("{key}: must be a number, an array (diagonal) or an array of arrays"),
    }
}

/// Parse the `--matrices` TOML format.
pub(crate) fn parse_matrices(text: &str) -> Result<Problem> {
    let root: toml::Table = text.parse().context("matrices file is not valid TOML")?;
    spine_controllers::check_root_keys(
        text,
        "a matrices file",
        &["a", "b", "q", "r", "c", "dt", "discrete"],
    )?;
    let get = |k: &str| -> Result<DMatrix<f64>> {
        let v = root.get(k).with_context(|| format!("missing key `{k}`"))?;
        toml_matrix(v, k)
    };
    let dt_s = match root.get("dt") {
        None => None,
        Some(v) => Some(
            v.as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .context("dt: must be a number")?,
        ),
    };
    let discrete = match root.get("discrete") {
        None => false,
        Some(v) => v.as_bool().context("discrete: must be true or false")?,
    };
    Ok(Problem {
        a: get("a")?,
        b: get("b")?,
        q: get("q")?,
        r: get("r")?,
        c: root.get("c").map(|v| toml_matrix(v, "c")).transpose()?,
        dt_s,
        discrete,
        title: "matrices from file".into(),
    })
}

fn psd_sqrt(q: &DMatrix<f64>) -> DMatrix<f64> {
    let e = q.clone().symmetric_eigen();
    let d = e.eigenvalues.map(|v| v.max(0.0).sqrt());
    &e.eigenvectors * DMatrix::from_diagonal(&d) * e.eigenvectors.transpose()
}

/// A solved problem: the solution and what the report says about it.
#[derive(Clone, Debug)]
pub(crate) struct Design {
    pub(crate) title: String,
    /// Solved as a DARE (discrete model) rather than a CARE.
    pub(crate) discrete: bool,
    /// The ZOH sample period, when the model was discretised.
    pub(crate) dt_s: Option<f64>,
    /// State dimension.
    pub(crate) n: usize,
    pub(crate) controllability_rank: usize,
    /// Observability rank and the output matrix it was taken with ("C" or "Q^1/2"), when
    /// that matrix has n columns.
    pub(crate) observability: Option<(&'static str, usize)>,
    pub(crate) sol: lqr::LqrSolution,
}

/// Solve the problem.
pub(crate) fn design(p: &Problem) -> Result<Design> {
    let (a, b, discrete) = match p.dt_s {
        Some(dt) => {
            if let Err(e) = DT_S.check(dt) {
                bail!("--dt (or the file's dt) {e}, got {dt}");
            }
            if p.a.nrows() != p.a.ncols() || p.b.nrows() != p.a.nrows() {
                bail!("A must be square and B must have as many rows as A");
            }
            let (ad, bd) = lqr::c2d_zoh(&p.a, &p.b, dt);
            (ad, bd, true)
        }
        None => (p.a.clone(), p.b.clone(), p.discrete),
    };
    let sol = if discrete {
        lqr::dare(&a, &b, &p.q, &p.r)
    } else {
        lqr::care(&a, &b, &p.q, &p.r)
    }
    .map_err(|e| anyhow::anyhow!("LQR design failed: {e}"))?;
    let n = a.nrows();
    let c = p.c.clone().unwrap_or_else(|| psd_sqrt(&p.q));
    let observability = (c.ncols() == n).then(|| {
        (
            if p.c.is_some() { "C" } else { "Q^1/2" },
            lqr::observability_rank(&a, &c),
        )
    });
    Ok(Design {
        title: p.title.clone(),
        discrete,
        dt_s: p.dt_s,
        n,
        controllability_rank: lqr::controllability_rank(&a, &b),
        observability,
        sol,
    })
}

/// The text report: K to 4 decimals, eigenvalues to 6, the residual to 4 digits.
pub(crate) fn text(d: &Design) -> Result<String> {
    let mut out = String::new();
    let (sol, n, discrete) = (&d.sol, d.n, d.discrete);
    writeln!(out, "{}", d.title)?;
    match d.dt_s {
        Some(dt) => writeln!(out, "DARE on the ZOH-discretised model, dt = {dt} s")?,
        None if discrete => writeln!(out, "DARE (discrete model)")?,
        None => writeln!(out, "CARE (continuous model)")?,
    }
    writeln!(
        out,
        "controllability rank: {} of {n}",
        d.controllability_rank
    )?;
    if let Some((with, rank)) = d.observability {
        writeln!(out, "observability rank ({with}): {rank} of {n}")?;
    }
    writeln!(out, "K (u = -K x):")?;
    for i in 0..sol.k.nrows() {
        let row: Vec<String> = (0..sol.k.ncols())
            .map(|j| format!("{:.4}", sol.k[(i, j)]))
            .collect();
        writeln!(out, "  [{}]", row.join(" "))?;
    }
    writeln!(
        out,
        "closed-loop eigenvalues{}:",
        if discrete {
            " (|λ| < 1 is stable)"
        } else {
            ""
        }
    )?;
    for l in &sol.closed_loop_eigs {
        if discrete {
            writeln!(out, "  {:+.6} {:+.6}i   |λ| = {:.6}", l.re, l.im, l.norm())?;
        } else {
            writeln!(out, "  {:+.6} {:+.6}i", l.re, l.im)?;
        }
    }
    writeln!(out, "relative Riccati residual: {:.3e}", sol.residual)?;
    Ok(out)
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// The JSON form of a design, fields in report order.
#[derive(serde::Serialize)]
struct JsonDesign<'a> {
    title: &'a str,
    equation: &'static str,
    dt_s: Option<f64>,
    n: usize,
    controllability_rank: usize,
    observability_rank: Option<usize>,
    /// Rows of K (u = −K x).
    k: Vec<Vec<f64>>,
    /// Rows of the Riccati solution P.
    p: Vec<Vec<f64>>,
    closed_loop_eigenvalues: Vec<JsonComplex>,
    residual: f64,
}

#[derive(serde::Serialize)]
struct JsonComplex {
    re: f64,
    im: f64,
}

/// The design as one line of JSON, every number at full (round-trip) precision.
pub(crate) fn json(d: &Design) -> Result<String> {
    let j = JsonDesign {
        title: &d.title,
        equation: if d.discrete { "DARE" } else { "CARE" },
        dt_s: d.dt_s,
        n: d.n,
        controllability_rank: d.controllability_rank,
        observability_rank: d.observability.map(|(_, r)| r),
        k: rows(&d.sol.k),
        p: rows(&d.sol.x),
        closed_loop_eigenvalues: d
            .sol
            .closed_loop_eigs
            .iter()
            .map(|l| JsonComplex { re: l.re, im: l.im })
            .collect(),
        residual: d.sol.residual,
    };
    serde_json::to_string(&j).context("formatting the design as JSON")
}

/// Build the problem from the arguments.
pub(crate) fn problem(args: &LqrArgs) -> Result<Problem> {
    if let Some(path) = &args.matrices {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let mut p = parse_matrices(&text).with_context(|| format!("in {}", path.display()))?;
        if args.dt.is_some() {
            p.dt_s = args.dt;
        }
        p.title = format!("matrices from {}", path.display());
        return Ok(p);
    }
    let Some(model) = args.model else {
        bail!("give --model or --matrices");
    };
    let (a, b) = balancer(model);
    let qd = args
        .q
        .clone()
        .unwrap_or_else(|| vec![1.0, 100.0, 100.0, 100.0, 1.0, 1.0]);
    if qd.len() != 6 {
        bail!(
            "--q needs 6 comma-separated values for the balancer, got {}",
            qd.len()
        );
    }
    let r = args.r.unwrap_or(1.0);
    Ok(Problem {
        a,
        b,
        q: DMatrix::from_diagonal(&DVector::from_vec(qd)),
        r: DMatrix::from_element(1, 1, r),
        c: None,
        dt_s: args.dt,
        discrete: false,
        title: format!(
            "model {}: z = [x, θ1, θ2, ẋ, θ̇1, θ̇2], u = ẍ",
            match model {
                LqrModel::BalancerPaper => "balancer-paper (paper's eq. 17–21)",
                LqrModel::BalancerDerived => "balancer-derived (linearised Lagrangian)",
            }
        ),
    })
}

/// Entry point of `spine lqr`.
pub(crate) fn run(args: &LqrArgs) -> Result<()> {
    let d = design(&problem(args)?)?;
    let out = if args.json {
        format!("{}\n", json(&d)?)
    } else {
        text(&d)?
    };
    spine::stdout::write_str(&out).context("writing to stdout")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(p: &Problem) -> Result<String> {
        text(&design(p)?)
    }

    #[test]
    fn balancer_paper_prints_the_papers_gain() {
        let text = report(&problem(&paper_args(None)).unwrap()).unwrap();
        assert!(
            text.contains("[1.0000 28.6718 403.1539 12.5734 1.7862 446.7962]"),
            "{text}"
        );
        assert!(text.contains("controllability rank: 6 of 6"));
    }

    #[test]
    fn matrices_file_and_dt() {
        let p = parse_matrices(
            "a = [[0.0, 1.0], [3.0, -0.5]]\nb = [[0.0], [1.0]]\nq = [1.0, 1.0]\nr = 1.0\ndt = 0.01",
        )
        .unwrap();
        let text = report(&p).unwrap();
        assert!(text.contains("DARE"), "{text}");
        assert!(parse_matrices("a = [[1, 2], [3]]\nb=[[1],[1]]\nq=[1,1]\nr=1").is_err());
        let bad = parse_matrices("a = [[1.0]]\nb = [[0.0]]\nq = [1.0]\nr = 1.0").unwrap();
        let e = report(&bad).unwrap_err().to_string();
        assert!(e.contains("stabilisable"), "{e}");
    }

    /// `spine lqr --model balancer-paper [--dt DT]`.
    fn paper_args(dt: Option<f64>) -> LqrArgs {
        LqrArgs {
            model: Some(LqrModel::BalancerPaper),
            q: None,
            r: None,
            dt,
            matrices: None,
            json: false,
        }
    }

    fn paper(dt: Option<f64>) -> Design {
        let args = paper_args(dt);
        design(&problem(&args).expect("problem")).expect("design")
    }

    fn matrix(v: &serde_json::Value) -> Vec<Vec<f64>> {
        v.as_array()
            .expect("rows")
            .iter()
            .map(|r| {
                r.as_array()
                    .expect("row")
                    .iter()
                    .map(|x| x.as_f64().expect("number"))
                    .collect()
            })
            .collect()
    }

    #[test]
    fn json_has_the_text_reports_gain_at_full_precision() {
        let d = paper(None);
        let printed = json(&d).expect("json");
        assert!(printed.starts_with("{\"title\":"), "{printed}");
        let v: serde_json::Value = serde_json::from_str(&printed).expect("valid JSON");
        assert_eq!(v["equation"], "CARE");
        assert_eq!(v["n"], 6);
        assert_eq!(v["controllability_rank"], 6);
        let k = matrix(&v["k"]);
        assert_eq!((k.len(), k[0].len()), (1, 6));
        // the text report's K is the JSON's, rounded to 4 decimals
        let text = text(&d).expect("text");
        let row: Vec<String> = k[0].iter().map(|x| format!("{x:.4}")).collect();
        assert!(text.contains(&format!("[{}]", row.join(" "))), "{text}");
        assert!(text.contains("[1.0000 28.6718 403.1539 12.5734 1.7862 446.7962]"));
        // and the printed digits carry every bit of the solver's K and P (read back with
        // the correctly rounded std parser: serde_json's own may be off by one ulp)
        let exact = |key: &str| -> Vec<Vec<f64>> {
            let from = printed.find(&format!("\"{key}\":[[")).expect(key) + key.len() + 5;
            let to = from + printed[from..].find("]]").expect("end of matrix");
            printed[from..to]
                .split("],[")
                .map(|r| r.split(',').map(|x| x.parse().expect("number")).collect())
                .collect()
        };
        for (j, x) in exact("k")[0].iter().enumerate() {
            assert_eq!(x.to_bits(), d.sol.k[(0, j)].to_bits(), "K[{j}]");
        }
        let p_exact = exact("p");
        let p = matrix(&v["p"]);
        assert_eq!((p.len(), p[0].len()), (6, 6));
        for i in 0..6 {
            for j in 0..6 {
                assert_eq!(
                    p_exact[i][j].to_bits(),
                    d.sol.x[(i, j)].to_bits(),
                    "P[{i}][{j}]"
                );
                let scale = p[i][j].abs().max(p[j][i].abs()).max(1.0);
                assert!((p[i][j] - p[j][i]).abs() <= 1e-9 * scale, "P symmetric");
            }
        }
        // P is the Riccati solution K came from: K = R⁻¹ Bᵀ P (R = 1)
        let (_, b) = balancer(LqrModel::BalancerPaper);
        for j in 0..6 {
            let bp: f64 = (0..6).map(|i| b[(i, 0)] * p[i][j]).sum();
            assert!(
                (bp - k[0][j]).abs() <= 1e-6 * k[0][j].abs().max(1.0),
                "K[{j}]"
            );
        }
        let eigs = v["closed_loop_eigenvalues"]
            .as_array()
            .expect("eigenvalues");
        assert_eq!(eigs.len(), 6);
        assert!(eigs.iter().all(|l| l["re"].as_f64().expect("re") < 0.0));
        let res = v["residual"].as_f64().expect("residual");
        assert!((0.0..1e-9).contains(&res), "residual {res}");
    }

    #[test]
    fn json_of_a_discretised_design_says_dare_and_its_period() {
        let d = paper(Some(0.01));
        let v: serde_json::Value =
            serde_json::from_str(&json(&d).expect("json")).expect("valid JSON");
        assert_eq!(v["equation"], "DARE");
        assert_eq!(v["dt_s"], 0.01);
        for l in v["closed_loop_eigenvalues"]
            .as_array()
            .expect("eigenvalues")
        {
            let (re, im) = (l["re"].as_f64().expect("re"), l["im"].as_f64().expect("im"));
            assert!(re.hypot(im) < 1.0, "|λ| < 1");
        }
        assert!(v["residual"].as_f64().expect("residual") < 1e-9);
    }

    #[test]
    fn hostile_periods_are_errors_not_panics() {
        for dt in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e300, 1e-300] {
            let mut p = problem(&paper_args(None)).expect("problem");
            p.dt_s = Some(dt);
            assert!(design(&p).is_err(), "dt {dt}");
        }
    }
}

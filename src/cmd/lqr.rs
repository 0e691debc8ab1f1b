//! `spine lqr`: design an LQR gain with the controllers crate's CARE/DARE solvers and print
//! K (4 decimals), the closed-loop eigenvalues, the relative Riccati residual and the
//! controllability/observability ranks. For the balancer models or any A, B, Q, R from TOML.

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use controllers::lqr;
use nalgebra::{DMatrix, DVector};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Built-in models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LqrModel {
    /// The paper's linear balancer model (seed 001, eq. 17–21).
    BalancerPaper,
    /// The linearisation of the balancer's Lagrangian (the model that matches the robot).
    BalancerDerived,
}

const MATRICES_HELP: &str = "\
TOML file with the matrices (rows as arrays). Example:

    # continuous-time model x' = A x + B u
    a = [[0.0, 1.0],
         [3.0, -0.5]]
    b = [[0.0],
         [1.0]]
    q = [1.0, 1.0]      # diagonal, or a full matrix [[..],[..]] (symmetric PSD)
    r = 1.0             # scalar, diagonal [..], or full matrix (symmetric PD)
    # dt = 0.01         # optional: discretise A, B by zero-order hold, then solve the DARE
    # discrete = true   # optional: A, B are already discrete; solve the DARE
    # c = [[1.0, 0.0]]  # optional: output matrix for the observability rank (default: Q^½)";

/// Arguments of `spine lqr`.
#[derive(Args, Debug)]
#[command(after_long_help = MATRICES_HELP)]
pub struct LqrArgs {
    /// Built-in model to design on.
    #[arg(
        long,
        value_enum,
        conflicts_with = "matrices",
        required_unless_present = "matrices"
    )]
    pub model: Option<LqrModel>,
    /// State weight Q as a comma-separated diagonal (built-in models; default the paper's
    /// 1,100,100,100,1,1).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub q: Option<Vec<f64>>,
    /// Input weight R (built-in models; default 1).
    #[arg(long)]
    pub r: Option<f64>,
    /// Sample period in seconds: discretise by zero-order hold and solve the DARE.
    #[arg(long)]
    pub dt: Option<f64>,
    /// Read A, B, Q, R from a TOML file (see the format below).
    #[arg(long, value_name = "FILE.toml")]
    pub matrices: Option<PathBuf>,
}

/// One LQR problem.
#[derive(Clone, Debug)]
pub struct Problem {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    pub c: Option<DMatrix<f64>>,
    /// Sample period for ZOH discretisation (DARE).
    pub dt_s: Option<f64>,
    /// A, B already discrete (DARE).
    pub discrete: bool,
    pub title: String,
}

fn balancer(model: LqrModel) -> (DMatrix<f64>, DMatrix<f64>) {
    let bal = sim::balancer::Balancer::paper();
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
pub fn parse_matrices(text: &str) -> Result<Problem> {
    let root: toml::Table = text.parse().context("matrices file is not valid TOML")?;
    controllers::check_root_keys(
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

/// Solve and format the report.
pub fn report(p: &Problem) -> Result<String> {
    let mut out = String::new();
    let (a, b, discrete) = match p.dt_s {
        Some(dt) => {
            if !(dt.is_finite() && dt > 0.0) {
                bail!("--dt must be a positive number of seconds, got {dt}");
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
    writeln!(out, "{}", p.title)?;
    match p.dt_s {
        Some(dt) => writeln!(out, "DARE on the ZOH-discretised model, dt = {dt} s")?,
        None if discrete => writeln!(out, "DARE (discrete model)")?,
        None => writeln!(out, "CARE (continuous model)")?,
    }
    let n = a.nrows();
    let c = p.c.clone().unwrap_or_else(|| psd_sqrt(&p.q));
    writeln!(
        out,
        "controllability rank: {} of {n}",
        lqr::controllability_rank(&a, &b)
    )?;
    if c.ncols() == n {
        writeln!(
            out,
            "observability rank ({}): {} of {n}",
            if p.c.is_some() { "C" } else { "Q^1/2" },
            lqr::observability_rank(&a, &c)
        )?;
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

/// Build the problem from the arguments.
pub fn problem(args: &LqrArgs) -> Result<Problem> {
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
pub fn run(args: &LqrArgs) -> Result<()> {
    let p = problem(args)?;
    spine::stdout::write_str(&report(&p)?).context("writing to stdout")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn balancer_paper_prints_the_papers_gain() {
        let args = LqrArgs {
            model: Some(LqrModel::BalancerPaper),
            q: None,
            r: None,
            dt: None,
            matrices: None,
        };
        let text = report(&problem(&args).unwrap()).unwrap();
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
}

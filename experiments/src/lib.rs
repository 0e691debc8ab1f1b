//! experiments: the seed papers' scenarios run in-process (no LCM), deterministic. Each writes
//! CSV, PNG figures and a markdown summary into `<out>/<name>/`.
//!
//! - `seed000`: partial computed torque on the 3-DOF arm (U1–U5, A1–A4, CT, naive acc. feedback);
//! - `seed001`: the two-wheel balancer's LQR (paper vs derived model, recoverable tilt);
//! - `seed002`: PD+, NPD+, NPD+Tanh on the 2-DOF arm with friction.

#![forbid(unsafe_code)]
use anyhow::{bail, Result};
use std::path::Path;

pub mod outcome;
pub mod output;
pub mod plot;
pub mod runner;
pub mod seed000;
pub mod seed001;
pub mod seed002;

pub use output::Summary;

/// The experiment names `run` accepts (plus "all").
pub const NAMES: &[&str] = &["seed000", "seed001", "seed002"];

/// Runs experiment `name` (or "all") into `out_dir`, reporting progress.
pub fn run(name: &str, out_dir: &Path, progress: &mut dyn FnMut(&str)) -> Result<Summary> {
    if name != "all" && !NAMES.contains(&name) {
        bail!(
            "unknown experiment {name:?}; expected one of {} or all",
            NAMES.join(", ")
        );
    }
    output::create_folder(out_dir)?;
    match name {
        "seed000" => seed000::run(out_dir, progress),
        "seed001" => seed001::run(out_dir, progress),
        "seed002" => seed002::run(out_dir, progress),
        "all" => {
            let mut parts = Vec::new();
            for n in NAMES {
                parts.push(run(n, out_dir, progress)?);
            }
            let s = Summary::merge("all", parts);
            output::write_text(&out_dir.join("summary.md"), &s.markdown)?;
            Ok(s)
        }
        other => bail!("unknown experiment {other:?}"),
    }
}

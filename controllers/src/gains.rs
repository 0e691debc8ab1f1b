//! Gain files (`config/robots/{arm3,arm2,balancer}/gains.toml`) and the law factory.
//!
//! One TOML table per law or run; its `law` key selects the kind (default: the table's name).
//! A gain is either an array of N positive numbers (a diagonal matrix) or an N×N array of
//! arrays (must be symmetric positive definite). Every value is checked at load time; errors
//! name the offending key as `table.key`. A key the law does not take (a misspelling) is
//! rejected with its line, the keys the table takes and the one probably meant.
//!
//! | robot | `law` kinds | keys |
//! |---|---|---|
//! | arm3 | `pd`, `pd_gravity`, `pct`, `pct_full` | `k2`, `k3` |
//! | arm3 | `pct_acc` (`gravity = false` for run A3), `pct_acc_naive` | `k2`, `k3`, `k4` (diagonal) |
//! | arm3 | `ct` | `kp`, `kd` |
//! | arm2 | `pd_plus`, `npd_plus` (`alpha`, `beta`, `delta` optional), `npd_plus_tanh` | `kp`, `kd` |
//! | balancer | `lqr` | `k` (6 numbers) **or** `q` (6 or 6×6), `r` (>0) and `model` = `derived`/`paper`; optional `heading_kp`, `heading_kd`, `track_width_m`, `max_accel_mps2`, `feedforward`, `lumbar_stiffness`, `lumbar_damping` |

use crate::arm2::{PdPlus, Saturation, Shape};
use crate::arm3::{ComputedTorque, Pct, PctAcc, PctAccNaive, PctFull, PdGravity, PdPlain};
use crate::balancer::BalancerLqr;
use crate::dynlaw::{DynAdapter, DynLaw};
use crate::lqr;
use nalgebra::{DMatrix, SMatrix, SVector};
use spine_sim::arm2::Arm2;
use spine_sim::arm3::Arm3;
use spine_sim::balancer::{Balancer, BalancerParams};

/// Why a gain file or table was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The file is not TOML.
    #[error("gain file is not valid TOML: {0}")]
    Toml(#[from] toml::de::Error),
    /// The law (table) asked for is not in the file.
    #[error("no table [{name}] in the gain file; its laws are: {}", .tables.join(", "))]
    MissingTable {
        /// The table asked for.
        name: String,
        /// The tables the file has, sorted.
        tables: Vec<String>,
    },
    /// A key the law needs is not in its table.
    #[error("{key}: missing")]
    Missing {
        /// The key, as `table.key`.
        key: String,
    },
    /// A value of the wrong type, length, sign or definiteness.
    #[error("{key}: {msg}")]
    Invalid {
        /// The key, as `table.key`.
        key: String,
        /// What is wrong with its value.
        msg: String,
    },
    /// A key the table (or file) does not take: a misspelling, usually.
    #[error("{key}{}: unknown key{}; {what} takes: {}",
        at_line(*.line), .hint.as_ref().map_or(String::new(), |h| format!(" (did you mean {h}?)")),
        .valid.join(", "))]
    UnknownKey {
        /// The key, as `table.key` (just `key` at the root).
        key: String,
        /// Its line in the file, 1-based, when it could be found.
        line: Option<usize>,
        /// What has the key, e.g. "a balancer lqr table".
        what: String,
        /// The keys that it takes.
        valid: Vec<String>,
        /// The valid key probably meant, when one is close enough.
        hint: Option<String>,
    },
    /// A key at the root of a gain file, where only tables belong.
    #[error("key {key}{} is outside any [table]: each law of a gain file is a [table]", at_line(*.line))]
    OutsideTable {
        /// The key found at the root.
        key: String,
        /// Its line in the file, 1-based, when it could be found.
        line: Option<usize>,
    },
    /// A robot name other than arm3, arm2 or balancer.
    #[error("unknown robot {0:?} (expected arm3, arm2 or balancer)")]
    UnknownRobot(String),
    /// A law kind the robot has no law for.
    #[error("unknown law kind {kind:?} for {robot}; the kinds are: {}", .kinds.join(", "))]
    UnknownLaw {
        /// The robot the law was asked for.
        robot: String,
        /// The kind asked for (the `law` key or the table's name).
        kind: String,
        /// The kinds the robot has.
        kinds: Vec<String>,
    },
    /// The LQR design from a table's `q`, `r` and `model` failed.
    #[error("LQR design for [{table}] failed: {err}")]
    Design {
        /// The gain table whose `q`, `r` and `model` were designed on.
        table: String,
        /// Why the design failed.
        err: lqr::LqrError,
    },
}

fn at_line(line: Option<usize>) -> String {
    line.map_or(String::new(), |l| format!(" (line {l})"))
}

/// The law kinds of each robot.
const ARM3_KINDS: &[&str] = &[
    "pd",
    "pd_gravity",
    "pct",
    "pct_full",
    "pct_acc",
    "pct_acc_naive",
    "ct",
];
const ARM2_KINDS: &[&str] = &["pd_plus", "npd_plus", "npd_plus_tanh"];
const BALANCER_KINDS: &[&str] = &["lqr"];

fn unknown_law(robot: &str, kind: String, kinds: &[&str]) -> ConfigError {
    ConfigError::UnknownLaw {
        robot: robot.into(),
        kind,
        kinds: kinds.iter().map(|k| (*k).to_owned()).collect(),
    }
}

/// One parsed gain table with typed, validated accessors.
#[derive(Clone, Debug)]
pub struct GainTable {
    /// The table's name, `[name]` in the file.
    pub name: String,
    table: toml::Table,
    /// The line of each of its keys in the file (1-based).
    lines: std::collections::BTreeMap<String, usize>,
}

fn num(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// The 1-based line of byte `offset` of `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()
        .iter()
        .take(offset)
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// The lines of the keys of table `name` (of the root when `None`).
fn key_lines(text: &str, name: Option<&str>) -> std::collections::BTreeMap<String, usize> {
    let Ok(doc) = toml_edit::ImDocument::parse(text) else {
        return Default::default();
    };
    let table = match name {
        None => Some(doc.as_table()),
        Some(n) => doc.as_table().get(n).and_then(|i| i.as_table()),
    };
    table
        .map(|t| {
            t.iter()
                .filter_map(|(k, _)| {
                    let (key, _) = t.get_key_value(k)?;
                    Some((k.to_owned(), line_of(text, key.span()?.start)))
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Levenshtein distance, for suggesting the key meant.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// The valid key closest to `key`, when it is close enough to be a misspelling.
fn closest<'a>(key: &str, valid: &[&'a str]) -> Option<&'a str> {
    let lower = key.to_lowercase();
    valid
        .iter()
        .map(|v| (edit_distance(&lower, v), *v))
        .filter(|(d, v)| *d <= (v.len() / 4).max(2) && *d < v.len())
        .min()
        .map(|(_, v)| v)
}

fn unknown_key(
    shown: String,
    key: &str,
    line: Option<usize>,
    what: &str,
    valid: &[&str],
) -> ConfigError {
    ConfigError::UnknownKey {
        key: shown,
        line,
        what: what.to_owned(),
        valid: valid.iter().map(|v| (*v).to_owned()).collect(),
        hint: closest(key, valid).map(str::to_owned),
    }
}

/// For TOML files read by hand rather than through serde: rejects a key of the root
/// table of `text` that is not in `valid`, with its line, the valid keys and the one
/// probably meant. `what` names the file's kind, e.g. "a matrices file".
pub fn check_root_keys(text: &str, what: &str, valid: &[&str]) -> Result<(), ConfigError> {
    let root: toml::Table = text.parse().map_err(ConfigError::Toml)?;
    match root.keys().find(|k| !valid.contains(&k.as_str())) {
        None => Ok(()),
        Some(k) => Err(unknown_key(
            k.clone(),
            k,
            key_lines(text, None).get(k).copied(),
            what,
            valid,
        )),
    }
}

impl GainTable {
    /// Parse `toml_text` and pick table `name`.
    pub fn parse(toml_text: &str, name: &str) -> Result<Self, ConfigError> {
        let root: toml::Table = toml_text.parse().map_err(ConfigError::Toml)?;
        if let Some((k, _)) = root.iter().find(|(_, v)| !v.is_table()) {
            return Err(ConfigError::OutsideTable {
                key: k.clone(),
                line: key_lines(toml_text, None).get(k).copied(),
            });
        }
        let table = root
            .get(name)
            .and_then(|v| v.as_table())
            .cloned()
            .ok_or_else(|| ConfigError::MissingTable {
                name: name.to_string(),
                tables: sorted_tables(&root),
            })?;
        Ok(Self {
            name: name.to_string(),
            table,
            lines: key_lines(toml_text, Some(name)),
        })
    }

    /// Rejects a key that is not in `valid` (the keys a table of law `kind` takes),
    /// naming its line, the valid keys and the one probably meant.
    pub fn check_keys(&self, kind: &str, valid: &[&str]) -> Result<(), ConfigError> {
        match self.table.keys().find(|k| !valid.contains(&k.as_str())) {
            None => Ok(()),
            Some(k) => Err(unknown_key(
                self.key(k),
                k,
                self.lines.get(k).copied(),
                &format!("a table of law {kind}"),
                valid,
            )),
        }
    }

    fn key(&self, k: &str) -> String {
        format!("{}.{}", self.name, k)
    }

    fn invalid(&self, k: &str, msg: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            key: self.key(k),
            msg: msg.into(),
        }
    }

    /// Whether the table has key `k`.
    pub fn has(&self, k: &str) -> bool {
        self.table.contains_key(k)
    }

    /// The law kind: the `law` key, or the table name.
    pub fn kind(&self) -> Result<String, ConfigError> {
        match self.table.get("law") {
            None => Ok(self.name.clone()),
            Some(toml::Value::String(s)) => Ok(s.clone()),
            Some(_) => Err(self.invalid("law", "must be a string")),
        }
    }

    /// A finite number; `positive` also requires > 0.
    pub fn scalar(&self, k: &str, positive: bool) -> Result<f64, ConfigError> {
        let v = self
            .table
            .get(k)
            .ok_or_else(|| ConfigError::Missing { key: self.key(k) })?;
        let x = num(v).ok_or_else(|| self.invalid(k, "must be a number"))?;
        if !x.is_finite() {
            return Err(self.invalid(k, "is NaN or infinite"));
        }
        if positive && x <= 0.0 {
            return Err(self.invalid(k, format!("must be positive, got {x}")));
        }
        Ok(x)
    }

    /// Optional scalar with a default.
    pub fn scalar_or(&self, k: &str, default: f64, positive: bool) -> Result<f64, ConfigError> {
        if self.has(k) {
            self.scalar(k, positive)
        } else {
            Ok(default)
        }
    }

    /// `k` as a boolean, `default` when absent; `Invalid` when it is not `true`/`false`.
    pub fn bool_or(&self, k: &str, default: bool) -> Result<bool, ConfigError> {
        match self.table.get(k) {
            None => Ok(default),
            Some(toml::Value::Boolean(b)) => Ok(*b),
            Some(_) => Err(self.invalid(k, "must be true or false")),
        }
    }

    /// `k` as a string, `default` when absent; `Invalid` when it is not a string.
    pub fn string_or(&self, k: &str, default: &str) -> Result<String, ConfigError> {
        match self.table.get(k) {
            None => Ok(default.to_string()),
            Some(toml::Value::String(s)) => Ok(s.clone()),
            Some(_) => Err(self.invalid(k, "must be a string")),
        }
    }

    fn numbers(&self, k: &str, v: &toml::Value) -> Result<Vec<f64>, ConfigError> {
        let arr = v
            .as_array()
            .ok_or_else(|| self.invalid(k, "must be an array of numbers"))?;
        arr.iter()
            .map(|x| {
                let f = num(x).ok_or_else(|| self.invalid(k, "must be an array of numbers"))?;
                if f.is_finite() {
                    Ok(f)
                } else {
                    Err(self.invalid(k, "contains NaN or infinity"))
                }
            })
            .collect()
    }

    /// A vector of exactly `n` finite numbers (each > 0 when `positive`).
    pub fn vector(&self, k: &str, n: usize, positive: bool) -> Result<Vec<f64>, ConfigError> {
        let v = self
            .table
            .get(k)
            .ok_or_else(|| ConfigError::Missing { key: self.key(k) })?;
        let xs = self.numbers(k, v)?;
        if xs.len() != n {
            return Err(self.invalid(k, format!("needs {n} values, got {}", xs.len())));
        }
        if positive {
            if let Some(bad) = xs.iter().find(|x| **x <= 0.0) {
                return Err(self.invalid(k, format!("gains must be positive, got {bad}")));
            }
        }
        Ok(xs)
    }

    /// An n×n gain: diagonal from n positive numbers, or a full symmetric matrix that must be
    /// positive definite (`definite`) or semidefinite (otherwise).
    pub fn matrix_dyn(
        &self,
        k: &str,
        n: usize,
        definite: bool,
    ) -> Result<DMatrix<f64>, ConfigError> {
        let v = self
            .table
            .get(k)
            .ok_or_else(|| ConfigError::Missing { key: self.key(k) })?;
        let arr = v
            .as_array()
            .ok_or_else(|| self.invalid(k, "must be an array (diagonal) or array of arrays"))?;
        let is_nested = arr.first().map(|x| x.is_array()).unwrap_or(false);
        if !is_nested {
            let d = self.numbers(k, v)?;
            if d.len() != n {
                return Err(self.invalid(k, format!("needs {n} values, got {}", d.len())));
            }
            let bad = d
                .iter()
                .find(|x| if definite { **x <= 0.0 } else { **x < 0.0 });
            if let Some(b) = bad {
                let what = if definite { "positive" } else { "non-negative" };
                return Err(self.invalid(k, format!("diagonal gains must be {what}, got {b}")));
            }
            return Ok(DMatrix::from_diagonal(&nalgebra::DVector::from_vec(d)));
        }
        if arr.len() != n {
            return Err(self.invalid(k, format!("needs {n} rows, got {}", arr.len())));
        }
        let mut m = DMatrix::zeros(n, n);
        for (i, row) in arr.iter().enumerate() {
            let r = self.numbers(k, row)?;
            if r.len() != n {
                return Err(self.invalid(k, format!("row {i} needs {n} values, got {}", r.len())));
            }
            for (j, x) in r.iter().enumerate() {
                m[(i, j)] = *x;
            }
        }
        if (&m - m.transpose()).norm() > 1e-12 * m.norm().max(1.0) {
            return Err(self.invalid(k, "gain matrix must be symmetric"));
        }
        let min_eig = lqr::min_eigenvalue(&m);
        if definite && (m.clone().cholesky().is_none() || min_eig <= 0.0) {
            return Err(self.invalid(
                k,
                format!("gain matrix must be positive definite (min eigenvalue {min_eig:.3e})"),
            ));
        }
        if !definite && min_eig < -1e-12 * m.norm().max(1.0) {
            return Err(self.invalid(
                k,
                format!("matrix must be positive semidefinite (min eigenvalue {min_eig:.3e})"),
            ));
        }
        Ok(m)
    }

    /// Fixed-size positive-definite gain.
    pub fn matrix<const N: usize>(&self, k: &str) -> Result<SMatrix<f64, N, N>, ConfigError> {
        let m = self.matrix_dyn(k, N, true)?;
        Ok(SMatrix::<f64, N, N>::from_fn(|i, j| m[(i, j)]))
    }

    /// Fixed-size positive vector.
    pub fn svector<const N: usize>(&self, k: &str) -> Result<SVector<f64, N>, ConfigError> {
        Ok(SVector::<f64, N>::from_column_slice(
            &self.vector(k, N, true)?,
        ))
    }
}

/// The balancer model a table designs on: `paper` or `derived` (with optional lumbar spring).
fn balancer_model(t: &GainTable) -> Result<(String, Balancer), ConfigError> {
    let model = t.string_or("model", "derived")?;
    let mut p = BalancerParams::paper();
    p.lumbar_stiffness_nm_per_rad = t.scalar_or("lumbar_stiffness", 0.0, false)?;
    p.lumbar_damping_nms_per_rad = t.scalar_or("lumbar_damping", 0.0, false)?;
    if p.lumbar_stiffness_nm_per_rad < 0.0 || p.lumbar_damping_nms_per_rad < 0.0 {
        return Err(t.invalid("lumbar_stiffness", "lumbar stiffness/damping must be ≥ 0"));
    }
    if model != "paper" && model != "derived" {
        return Err(t.invalid(
            "model",
            format!("must be \"paper\" or \"derived\", got {model:?}"),
        ));
    }
    Ok((model, Balancer::new(p)))
}

/// The balancer LQR gain of a table: explicit `k`, or designed from `q`, `r` on `model`.
pub fn balancer_gain(t: &GainTable) -> Result<SMatrix<f64, 1, 6>, ConfigError> {
    if t.has("k") {
        let k = t.vector("k", 6, false)?;
        return Ok(SMatrix::<f64, 1, 6>::from_row_slice(&k));
    }
    let (model, bal) = balancer_model(t)?;
    let q = t.matrix_dyn("q", 6, false)?;
    let r = t.scalar("r", true)?;
    let (a, b) = if model == "paper" {
        bal.paper_linear_model()
    } else {
        bal.derived_linearisation()
    };
    let ad = DMatrix::from_fn(6, 6, |i, j| a[(i, j)]);
    let bd = DMatrix::from_fn(6, 1, |i, _| b[i]);
    let sol = lqr::care(&ad, &bd, &q, &DMatrix::from_element(1, 1, r)).map_err(|err| {
        ConfigError::Design {
            table: t.name.clone(),
            err,
        }
    })?;
    Ok(SMatrix::<f64, 1, 6>::from_fn(|_, j| sol.k[(0, j)]))
}

/// The balancer law of a table.
pub fn balancer_law(t: &GainTable) -> Result<BalancerLqr, ConfigError> {
    let kind = t.kind()?;
    if kind != "lqr" {
        return Err(unknown_law("balancer", kind, BALANCER_KINDS));
    }
    t.check_keys(
        "lqr",
        &[
            "law",
            "k",
            "q",
            "r",
            "model",
            "heading_kp",
            "heading_kd",
            "track_width_m",
            "max_accel_mps2",
            "feedforward",
            "lumbar_stiffness",
            "lumbar_damping",
        ],
    )?;
    Ok(BalancerLqr {
        k: balancer_gain(t)?,
        heading_kp: t.scalar_or("heading_kp", 16.0, true)?,
        heading_kd: t.scalar_or("heading_kd", 8.0, true)?,
        track_width_m: t.scalar_or("track_width_m", BalancerParams::paper().track_width_m, true)?,
        max_accel_mps2: t.scalar_or("max_accel_mps2", f64::INFINITY, true)?,
        feedforward: t.bool_or("feedforward", false)?,
    })
}

fn arm3_law(t: &GainTable) -> Result<Box<dyn DynLaw>, ConfigError> {
    let model = Arm3::paper();
    let kind = t.kind()?;
    let valid: &[&str] = match kind.as_str() {
        "pd" | "pd_gravity" | "pct" | "pct_full" => &["law", "k2", "k3"],
        "pct_acc" => &["law", "k2", "k3", "k4", "gravity"],
        "pct_acc_naive" => &["law", "k2", "k3", "k4"],
        "ct" => &["law", "kp", "kd"],
        _ => return Err(unknown_law("arm3", kind, ARM3_KINDS)),
    };
    t.check_keys(&kind, valid)?;
    Ok(match kind.as_str() {
        "pd" => Box::new(DynAdapter::<_, 3>::new(PdPlain {
            k2: t.matrix("k2")?,
            k3: t.matrix("k3")?,
        })),
        "pd_gravity" => Box::new(DynAdapter::<_, 3>::new(PdGravity {
            model,
            k2: t.matrix("k2")?,
            k3: t.matrix("k3")?,
        })),
        "pct" => Box::new(DynAdapter::<_, 3>::new(Pct {
            model,
            k2: t.matrix("k2")?,
            k3: t.matrix("k3")?,
        })),
        "pct_full" => Box::new(DynAdapter::<_, 3>::new(PctFull {
            model,
            k2: t.matrix("k2")?,
            k3: t.matrix("k3")?,
        })),
        "pct_acc" => Box::new(DynAdapter::<_, 3>::new(PctAcc {
            model,
            k2: t.matrix("k2")?,
            k3: t.matrix("k3")?,
            k4: t.svector("k4")?,
            gravity: t.bool_or("gravity", true)?,
        })),
        "pct_acc_naive" => Box::new(DynAdapter::<_, 3>::new(PctAccNaive {
            model,
            k2: t.matrix("k2")?,
            k3: t.matrix("k3")?,
            k4: t.matrix("k4")?,
        })),
        "ct" => Box::new(DynAdapter::<_, 3>::new(ComputedTorque {
            model,
            kp: t.matrix("kp")?,
            kd: t.matrix("kd")?,
        })),
        _ => return Err(unknown_law("arm3", kind, ARM3_KINDS)),
    })
}

/// The arm2 law of a table (typed, for experiments and benchmarks).
pub fn arm2_law(t: &GainTable) -> Result<PdPlus<Arm2, 2>, ConfigError> {
    let kind = t.kind()?;
    let valid: &[&str] = match kind.as_str() {
        "npd_plus" => &["law", "kp", "kd", "alpha", "beta", "delta"],
        _ => &["law", "kp", "kd"],
    };
    if ARM2_KINDS.contains(&kind.as_str()) {
        t.check_keys(&kind, valid)?;
    }
    let shape = match kind.as_str() {
        "pd_plus" => Shape::Linear,
        "npd_plus_tanh" => Shape::Tanh,
        "npd_plus" => {
            let d = Saturation::default();
            let s = Saturation {
                alpha: t.scalar_or("alpha", d.alpha, true)?,
                beta: t.scalar_or("beta", d.beta, true)?,
                delta: t.scalar_or("delta", d.delta, true)?,
            };
            s.validate().map_err(|e| t.invalid("alpha", e.rule))?;
            Shape::Saturated(s)
        }
        _ => return Err(unknown_law("arm2", kind, ARM2_KINDS)),
    };
    Ok(PdPlus {
        model: Arm2::paper(),
        kp: t.matrix("kp")?,
        kd: t.matrix("kd")?,
        shape,
    })
}

/// Build the law in table `law` of `gains_toml` for `robot` ("arm3", "arm2", "balancer").
pub fn build_law(robot: &str, law: &str, gains_toml: &str) -> Result<Box<dyn DynLaw>, ConfigError> {
    if !matches!(robot, "arm3" | "arm2" | "balancer") {
        return Err(ConfigError::UnknownRobot(robot.to_string()));
    }
    let t = GainTable::parse(gains_toml, law)?;
    match robot {
        "arm3" => arm3_law(&t),
        "arm2" => Ok(Box::new(DynAdapter::<_, 2>::new(arm2_law(&t)?))),
        _ => Ok(Box::new(DynAdapter::<_, 4>::new(balancer_law(&t)?))),
    }
}

/// Table names in a gain file (in file order is not guaranteed by TOML; sorted).
pub fn table_names(gains_toml: &str) -> Result<Vec<String>, ConfigError> {
    let root: toml::Table = gains_toml.parse().map_err(ConfigError::Toml)?;
    Ok(sorted_tables(&root))
}

fn sorted_tables(root: &toml::Table) -> Vec<String> {
    let mut v: Vec<String> = root
        .iter()
        .filter(|(_, v)| v.is_table())
        .map(|(k, _)| k.clone())
        .collect();
    v.sort();
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynlaw::{LawError, Setpoint};
    use spine_sim::JointSample;

    const ARM3: &str = include_str!("../../config/robots/arm3/gains.toml");
    const ARM2: &str = include_str!("../../config/robots/arm2/gains.toml");
    const BAL: &str = include_str!("../../config/robots/balancer/gains.toml");

    fn err_of(robot: &str, text: &str) -> String {
        match build_law(robot, "t", text) {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn every_shipped_table_builds_and_steps() {
        for (robot, text, n) in [("arm3", ARM3, 3), ("arm2", ARM2, 2), ("balancer", BAL, 4)] {
            let names = table_names(text).unwrap();
            assert!(!names.is_empty());
            for name in names {
                let mut law =
                    build_law(robot, &name, text).unwrap_or_else(|e| panic!("{robot}/{name}: {e}"));
                assert_eq!(law.joint_count(), n);
                let s = JointSample {
                    position: vec![0.1; n],
                    velocity: vec![0.0; n],
                    ..Default::default()
                };
                let cmd = law.step(&s, &Setpoint::hold(&vec![0.0; n]), 1e-3);
                assert!(cmd.is_ok(), "{robot}/{name}: {cmd:?}");
                // Wrong dimension and NaN are refused, not panicked on.
                let bad = JointSample {
                    position: vec![0.1; n + 1],
                    velocity: vec![0.0; n + 1],
                    ..Default::default()
                };
                assert!(law
                    .step(&bad, &Setpoint::hold(&vec![0.0; n]), 1e-3)
                    .is_err());
                let nan = JointSample {
                    position: vec![f64::NAN; n],
                    velocity: vec![0.0; n],
                    ..Default::default()
                };
                assert!(matches!(
                    law.step(&nan, &Setpoint::hold(&vec![0.0; n]), 1e-3),
                    Err(LawError::NonFinite { .. })
                ));
                assert!(law.step(&s, &Setpoint::hold(&vec![0.0; n]), 0.0).is_err());
            }
        }
    }

    #[test]
    fn bad_gains_are_rejected_naming_the_key() {
        let e = err_of("arm3", "[t]\nlaw='pct'\nk2=[230,0,40]\nk3=[10,10,10]");
        assert!(e.contains("t.k2") && e.contains("positive"), "{e}");
        let e = err_of("arm3", "[t]\nlaw='pct'\nk2=[230,150]\nk3=[10,10,10]");
        assert!(e.contains("t.k2") && e.contains("3 values"), "{e}");
        let e = err_of("arm3", "[t]\nlaw='pct'\nk2=[230,nan,40]\nk3=[10,10,10]");
        assert!(e.contains("t.k2") && e.contains("NaN"), "{e}");
        let e = err_of(
            "arm3",
            "[t]\nlaw='pct'\nk2=[[1,2,0],[2,1,0],[0,0,1]]\nk3=[10,10,10]",
        );
        assert!(e.contains("t.k2") && e.contains("positive definite"), "{e}");
        let e = err_of(
            "arm3",
            "[t]\nlaw='pct'\nk2=[[1,2,0],[0,1,0],[0,0,1]]\nk3=[10,10,10]",
        );
        assert!(e.contains("symmetric"), "{e}");
        let e = err_of("arm3", "[t]\nlaw='pct'\nk2=[230,150,40]");
        assert!(e.contains("t.k3") && e.contains("missing"), "{e}");
        let e = err_of("arm3", "[t]\nlaw='nope'");
        assert!(e.contains("nope"), "{e}");
        let e = err_of("arm2", "[t]\nlaw='npd_plus'\nkp=[1,1]\nkd=[1,1]\nalpha=1.5");
        assert!(e.contains("alpha"), "{e}");
        let e = err_of("balancer", "[t]\nlaw='lqr'\nk=[1,2,3]");
        assert!(e.contains("t.k") && e.contains("6 values"), "{e}");
        let e = err_of("balancer", "[t]\nlaw='lqr'\nq=[1,1,1,1,1,1]\nr=-1");
        assert!(e.contains("t.r"), "{e}");
        let e = err_of("balancer", "[t]\nlaw='lqr'\nq=[1,1,-1,1,1,1]\nr=1");
        assert!(e.contains("t.q"), "{e}");
        assert!(matches!(
            build_law("arm9", "t", "[t]"),
            Err(ConfigError::UnknownRobot(_))
        ));
        assert!(matches!(
            build_law("arm3", "missing", ARM3),
            Err(ConfigError::MissingTable { .. })
        ));
        assert!(matches!(
            build_law("arm3", "t", "not = [toml"),
            Err(ConfigError::Toml(_))
        ));
    }

    #[test]
    fn misspelt_keys_are_rejected_with_their_line_and_the_valid_keys() {
        let text = "[t]\nlaw = 'lqr'\nk = [1, 2, 3, 4, 5, 6]\nheading_kP = 16.0\n";
        let e = err_of("balancer", text);
        assert!(e.contains("t.heading_kP (line 4): unknown key"), "{e}");
        assert!(e.contains("did you mean heading_kp?"), "{e}");
        assert!(e.contains("law, k, q, r, model, heading_kp"), "{e}");
        let e = err_of(
            "balancer",
            "[t]\nlaw='lqr'\nk=[1,2,3,4,5,6]\n\nmax_accel_mps=3\n",
        );
        assert!(e.contains("line 5") && e.contains("max_accel_mps2?"), "{e}");
        // alpha belongs to npd_plus only
        let e = err_of(
            "arm2",
            "[t]\nlaw='pd_plus'\nkp=[1,1]\nkd=[1,1]\nalpha=0.5\n",
        );
        assert!(
            e.contains("t.alpha (line 5)") && e.contains("law, kp, kd"),
            "{e}"
        );
        let e = err_of(
            "arm3",
            "[t]\nlaw='pct'\nk2=[230,150,40]\nk3=[10,10,10]\nk4=[1,1,1]",
        );
        assert!(
            e.contains("t.k4 (line 5)") && e.contains("a table of law pct takes"),
            "{e}"
        );
        // every shipped table is still accepted (every_shipped_table_builds_and_steps)
    }

    #[test]
    fn a_missing_law_lists_the_file_s_laws_and_kinds() {
        let e = build_law("balancer", "lqr_derivd", BAL)
            .err()
            .expect("refused")
            .to_string();
        assert!(e.contains("[lqr_derivd]"), "{e}");
        assert!(
            e.contains("lqr_derived, lqr_gentle, lqr_paper, lqr_tuned"),
            "{e}"
        );
        let e = err_of("arm3", "[t]\nlaw='pcx'");
        assert!(
            e.contains("\"pcx\"") && e.contains("pd, pd_gravity, pct"),
            "{e}"
        );
        let e = err_of("arm2", "law='pd_plus'\n[t]\nlaw='pd_plus'");
        assert!(e.contains("law (line 1) is outside any [table]"), "{e}");
    }

    #[test]
    fn full_matrix_gain_is_accepted() {
        let text = "[t]\nlaw='pct'\nk2=[[230,10,0],[10,150,0],[0,0,40]]\nk3=[10,10,10]";
        assert!(build_law("arm3", "t", text).is_ok());
    }
}

//! Output helpers shared by the experiments: CSV tables, markdown tables and the [`Summary`].

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// What one experiment produced.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    /// Experiment name, e.g. "seed000".
    pub name: String,
    /// The markdown summary (also written to `<out>/<name>/summary.md`).
    pub markdown: String,
    /// Named scalar results, e.g. ("U4.max_err_q1_rad", 0.004).
    pub metrics: Vec<(String, f64)>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

impl Summary {
    /// Metric by name.
    pub fn metric(&self, key: &str) -> Option<f64> {
        self.metrics.iter().find(|(k, _)| k == key).map(|(_, v)| *v)
    }

    /// Concatenate summaries (for `all`).
    pub fn merge(name: &str, parts: Vec<Summary>) -> Summary {
        let mut s = Summary {
            name: name.into(),
            ..Default::default()
        };
        for p in parts {
            s.markdown.push_str(&p.markdown);
            s.markdown.push('\n');
            s.metrics.extend(
                p.metrics
                    .into_iter()
                    .map(|(k, v)| (format!("{}.{k}", p.name), v)),
            );
            s.files.extend(p.files);
        }
        s
    }
}

/// Writes a CSV with a header row and numeric rows.
pub fn write_csv(path: &Path, header: &[&str], rows: &[Vec<f64>]) -> Result<()> {
    let writing = || format!("writing {}", path.display());
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    w.write_record(header).with_context(writing)?;
    for r in rows {
        w.write_record(r.iter().map(|v| format!("{v:.9e}")))
            .with_context(writing)?;
    }
    w.flush().with_context(writing)?;
    Ok(())
}

/// A name as a file-name part: ASCII letters and digits kept (lower-cased), "°" as "deg",
/// every other run of characters one "_", none at the ends ("turn 90°" → "turn_90deg").
pub fn file_slug(name: &str) -> String {
    let mut out = String::new();
    for c in name.replace('°', "deg").chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    out.trim_matches('_').to_owned()
}

/// Writes a text file (a markdown summary).
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Creates a folder (and its parents); an existing file in its place is an error that
/// says so.
pub fn create_folder(path: &Path) -> Result<()> {
    if path.exists() && !path.is_dir() {
        anyhow::bail!("{} exists and is not a folder", path.display());
    }
    std::fs::create_dir_all(path).with_context(|| format!("creating folder {}", path.display()))
}

/// A markdown table.
pub fn md_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let esc = |c: &str| c.replace('|', "\\|");
    let header: Vec<String> = header.iter().map(|h| esc(h)).collect();
    let mut s = String::new();
    s.push_str(&format!("| {} |\n", header.join(" | ")));
    s.push_str(&format!("|{}|\n", vec!["---"; header.len()].join("|")));
    for r in rows {
        let r: Vec<String> = r.iter().map(|c| esc(c)).collect();
        s.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    s
}

/// Formats a number for tables.
pub fn f(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "diverged".into()
    }
}

/// Creates `<out>/<name>` and returns it.
pub fn subdir(out: &Path, name: &str) -> Result<PathBuf> {
    let d = out.join(name);
    create_folder(&d)?;
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_slugs_have_no_stray_underscores() {
        assert_eq!(file_slug("turn 90°"), "turn_90deg");
        assert_eq!(file_slug("drive 1 m"), "drive_1_m");
        assert_eq!(file_slug("  A/B  "), "a_b");
    }
}

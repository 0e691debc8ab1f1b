//! The launch file (TOML): the stack's processes, where they run, respawn and start
//! delays, real-time priority, and the stop timeout; parsed with every field checked.

use std::path::{Path, PathBuf};

use serde::Deserialize;

/// A launch file: the run's name and length, and its processes in start order.
#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// The run's name (run folders are `<name>-<timestamp>`).
    pub name: String,
    /// Robot whose channels the summary reads.
    pub robot: Option<String>,
    /// Brain scenario, for tracking errors in the summary.
    pub scenario: Option<String>,
    /// A URDF robot's file, with `waypoints`: the summary's tracking errors follow them.
    pub urdf: Option<PathBuf>,
    /// The brain's waypoint file (with `urdf`).
    pub waypoints: Option<PathBuf>,
    /// Run length, s (default 10).
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    /// Folder under which run folders are made (default runs/).
    pub run_root: Option<PathBuf>,
    /// Seconds to wait after each of SIGINT and SIGTERM.
    #[serde(
        default = "default_stop_timeout",
        deserialize_with = "crate::cli_values::de_offset_s"
    )]
    pub stop_timeout_s: f64,
    /// The `[[process]]` entries, in start order.
    #[serde(rename = "process")]
    pub processes: Vec<ProcessSpec>,
}

fn default_duration() -> f64 {
    10.0
}
fn default_stop_timeout() -> f64 {
    2.0
}

/// One `[[process]]` of a launch file.
#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// Its name, unique in the file (its log is `<name>.log`).
    pub name: String,
    /// Arguments to `spine`.
    pub args: Vec<String>,
    /// Host that runs it; omitted or "localhost" = this one.
    pub host: Option<String>,
    /// Restart it when it exits before the stop, with exponential backoff.
    #[serde(default)]
    pub respawn: bool,
    /// Wait this long after starting it before starting the next process, s.
    #[serde(default, deserialize_with = "crate::cli_values::de_offset_s")]
    pub start_delay_s: f64,
    /// Run it with SCHED_FIFO at this priority (1-99), as drivers and controllers should
    /// run on a robot. Needs root (or CAP_SYS_NICE); without it the process runs at
    /// normal priority and launch says so. Local processes only.
    pub rt_priority: Option<u8>,
    /// Started only when `spine launch --with NAME` asks for it (e.g. the Foxglove
    /// bridge, `spine foxglove`): a tool a run may want, not part of the stack.
    #[serde(default)]
    pub optional: bool,
}

impl LaunchFile {
    /// Reads exactly the launch file `path`.
    pub fn load(path: &Path) -> anyhow::Result<LaunchFile> {
        let src = crate::config::Source::read_as(path, "launch file")?;
        LaunchFile::parse(&src)
    }

    /// Parses a launch file's text; errors name where it came from.
    pub fn parse(src: &crate::config::Source) -> anyhow::Result<LaunchFile> {
        let path = &src.origin;
        let f: LaunchFile =
            toml::from_str(&src.text).map_err(|e| anyhow::anyhow!("{path}: {e}"))?;
        if f.processes.is_empty() {
            anyhow::bail!("{}: no [[process]] entries", path);
        }
        if !(f.duration_s.is_finite() && f.duration_s > 0.0) {
            anyhow::bail!("{}: duration_s must be positive", path);
        }
        let mut names = std::collections::HashSet::new();
        for p in &f.processes {
            if !names.insert(&p.name) {
                anyhow::bail!("{}: process name {:?} used twice", path, p.name);
            }
            if p.args.is_empty() {
                anyhow::bail!("{}: process {:?} has no args", path, p.name);
            }
        }
        Ok(f)
    }

    /// Keeps the processes that run: every one not `optional`, and the optional ones
    /// named in `with`. A name in `with` that is no optional process of the file is an
    /// error that lists the ones there are.
    pub fn select_optional(&mut self, with: &[String]) -> anyhow::Result<()> {
        let optional: Vec<&str> = self
            .processes
            .iter()
            .filter(|p| p.optional)
            .map(|p| p.name.as_str())
            .collect();
        for w in with {
            if !optional.contains(&w.as_str()) {
                anyhow::bail!(
                    "--with {w}: launch file {:?} has no optional process of that name (it has: {})",
                    self.name,
                    if optional.is_empty() {
                        "none".to_owned()
                    } else {
                        optional.join(", ")
                    }
                );
            }
        }
        self.processes
            .retain(|p| !p.optional || with.contains(&p.name));
        if self.processes.is_empty() {
            anyhow::bail!("launch file {:?}: no process to run", self.name);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> LaunchFile {
        let src = crate::config::Source {
            text: text.to_owned(),
            origin: crate::config::Origin::BuiltIn("test.toml".into()),
        };
        LaunchFile::parse(&src).expect("parse")
    }

    #[test]
    fn optional_processes_run_only_when_asked_for() {
        let text = "name = \"t\"\n[[process]]\nname = \"driver\"\nargs = [\"driver\"]\n\
                    [[process]]\nname = \"foxglove\"\nargs = [\"foxglove\"]\noptional = true\n";
        let mut f = parse(text);
        f.select_optional(&[]).expect("default");
        let names: Vec<&str> = f.processes.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["driver"]);
        let mut f = parse(text);
        f.select_optional(&["foxglove".into()]).expect("with");
        assert_eq!(f.processes.len(), 2);
        for bad in ["driver", "nope"] {
            let e = parse(text).select_optional(&[bad.into()]).expect_err(bad);
            assert!(format!("{e}").contains("it has: foxglove"), "{e}");
        }
    }
}

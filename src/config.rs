//! Where configuration files come from: the search path and the
//! built-in copies of every file shipped under `config/`, so that an installed `spine`
//! runs from any directory with no source tree. A relative name such as
//! `robots/balancer/gains.toml` is looked up in, first to last:
//!
//! 1. the folder of `spine --config DIR` (main puts it into `SPINE_CONFIG`, so the
//!    processes `spine launch` and `spine deputy` start see it too),
//! 2. the folder named by `$SPINE_CONFIG`,
//! 3. `./config/` in the working directory (a source checkout),
//! 4. the copy compiled into the binary.
//!
//! Files a user names explicitly (`--gains FILE`, `--hw FILE`, a robot folder given with
//! `--config DIR` of a driver) are read as given and never searched for.

use std::fmt;
use std::path::{Path, PathBuf};

use anyhow::Context;

/// The environment variable naming a configuration folder.
pub const ENV: &str = "SPINE_CONFIG";

/// Every file shipped under `config/`, by its name relative to that folder, with the
/// text compiled in.
pub const BUILT_IN: &[(&str, &str)] = &[
    (
        "auth/policy.toml",
        include_str!("../config/auth/policy.toml"),
    ),
    (
        "foxglove/arm2.json",
        include_str!("../config/foxglove/arm2.json"),
    ),
    (
        "foxglove/arm3.json",
        include_str!("../config/foxglove/arm3.json"),
    ),
    (
        "foxglove/balancer.json",
        include_str!("../config/foxglove/balancer.json"),
    ),
    (
        "foxglove/ur5e.json",
        include_str!("../config/foxglove/ur5e.json"),
    ),
    (
        "hardware/arm2-linux.toml",
        include_str!("../config/hardware/arm2-linux.toml"),
    ),
    (
        "hardware/balancer-serial.toml",
        include_str!("../config/hardware/balancer-serial.toml"),
    ),
    (
        "robots/arm2/gains.toml",
        include_str!("../config/robots/arm2/gains.toml"),
    ),
    (
        "robots/arm2/plant.toml",
        include_str!("../config/robots/arm2/plant.toml"),
    ),
    (
        "robots/arm2/safety.toml",
        include_str!("../config/robots/arm2/safety.toml"),
    ),
    (
        "robots/arm3/gains.toml",
        include_str!("../config/robots/arm3/gains.toml"),
    ),
    (
        "robots/arm3/plant.toml",
        include_str!("../config/robots/arm3/plant.toml"),
    ),
    (
        "robots/arm3/safety.toml",
        include_str!("../config/robots/arm3/safety.toml"),
    ),
    (
        "robots/balancer/gains.toml",
        include_str!("../config/robots/balancer/gains.toml"),
    ),
    (
        "robots/balancer/plant.toml",
        include_str!("../config/robots/balancer/plant.toml"),
    ),
    (
        "robots/balancer/safety.toml",
        include_str!("../config/robots/balancer/safety.toml"),
    ),
    (
        "robots/ur5e/waypoints.toml",
        include_str!("../config/robots/ur5e/waypoints.toml"),
    ),
];

/// The launch files shipped under `launch/`, compiled in, so `spine launch balancer`
/// works without a checkout.
pub const BUILT_IN_LAUNCH: &[(&str, &str)] = &[
    ("balancer", include_str!("../launch/balancer.toml")),
    (
        "balancer-signed",
        include_str!("../launch/balancer-signed.toml"),
    ),
];

/// Where a configuration text came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Origin {
    /// Read from this file.
    File(PathBuf),
    /// The copy compiled into the binary; the name is its path in the repository
    /// (`config/robots/balancer/gains.toml`).
    BuiltIn(String),
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::File(p) => write!(f, "{}", p.display()),
            Origin::BuiltIn(name) => write!(f, "built-in {name}"),
        }
    }
}

/// A configuration file's text and where it came from (error messages name the origin).
#[derive(Clone, Debug)]
pub struct Source {
    /// The file's contents.
    pub text: String,
    /// Where it was read from: a file, or the built-in copy.
    pub origin: Origin,
}

impl Source {
    /// Reads exactly `path` (a file the user named); the error names it.
    pub fn read(path: &Path) -> anyhow::Result<Source> {
        Source::read_as(path, "")
    }

    /// Reads exactly `path`; the error says what it is (`"gains file"`) and names it.
    pub fn read_as(path: &Path, what: &str) -> anyhow::Result<Source> {
        let sep = if what.is_empty() { "" } else { " " };
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading {what}{sep}{}", path.display()))?;
        Ok(Source {
            text,
            origin: Origin::File(path.to_owned()),
        })
    }
}

/// One folder of the search path and why it is on it.
#[derive(Clone, Debug)]
pub struct SearchDir {
    /// The folder.
    pub dir: PathBuf,
    /// "$SPINE_CONFIG" or "working directory".
    pub why: &'static str,
}

/// The folders searched before the built-in copies, first to last. `--config DIR` of the
/// top-level command reaches here through `$SPINE_CONFIG`.
pub fn search_dirs() -> Vec<SearchDir> {
    let mut v = Vec::new();
    if let Some(d) = std::env::var_os(ENV).filter(|d| !d.is_empty()) {
        v.push(SearchDir {
            dir: PathBuf::from(d),
            why: "$SPINE_CONFIG",
        });
    }
    v.push(SearchDir {
        dir: PathBuf::from("config"),
        why: "working directory",
    });
    v
}

/// Makes `dir` (from `spine --config DIR`) the first folder searched, for this process
/// and every process it starts. Call it before any thread starts (main does, first).
pub fn use_dir(dir: &Path) -> anyhow::Result<()> {
    let abs = std::fs::canonicalize(dir)
        .with_context(|| format!("--config {}: no such folder", dir.display()))?;
    if !abs.is_dir() {
        anyhow::bail!("--config {}: not a folder", dir.display());
    }
    std::env::set_var(ENV, abs);
    Ok(())
}

/// The built-in text of `name` (relative to `config/`), if it ships one.
pub fn built_in(name: &str) -> Option<&'static str> {
    BUILT_IN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Where `name` would come from now, without reading it.
pub fn locate(name: &str) -> Option<Origin> {
    for d in search_dirs() {
        let p = d.dir.join(name);
        if p.is_file() {
            return Some(Origin::File(p));
        }
    }
    built_in(name).map(|_| Origin::BuiltIn(format!("config/{name}")))
}

/// The effective text of `name` (relative to `config/`, e.g. `robots/balancer/gains.toml`):
/// the first file on the search path, else the built-in copy.
pub fn resolve(name: &str) -> anyhow::Result<Source> {
    match locate(name) {
        Some(Origin::File(p)) => Source::read(&p),
        Some(origin @ Origin::BuiltIn(_)) => Ok(Source {
            text: built_in(name).unwrap_or_default().to_owned(),
            origin,
        }),
        None => {
            let tried: Vec<String> = search_dirs()
                .iter()
                .map(|d| format!("{} ({})", d.dir.join(name).display(), d.why))
                .collect();
            anyhow::bail!(
                "no configuration file {name}: not in {} and not built in (spine config list)",
                tried.join(", ")
            )
        }
    }
}

/// Every configuration name known: the built-in ones plus any `.toml` file (and
/// Foxglove layout, `.json`) found in the search folders, sorted, without duplicates.
pub fn names() -> Vec<String> {
    let mut v: Vec<String> = BUILT_IN.iter().map(|(n, _)| (*n).to_owned()).collect();
    for d in search_dirs() {
        collect_shipped(&d.dir, &d.dir, &mut v, 0);
    }
    v.sort();
    v.dedup();
    v
}

fn collect_shipped(root: &Path, dir: &Path, out: &mut Vec<String>, depth: usize) {
    if depth > 4 {
        return;
    }
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            collect_shipped(root, &p, out, depth + 1);
        } else if p.extension().is_some_and(|x| x == "toml" || x == "json") {
            if let Some(rel) = p.strip_prefix(root).ok().and_then(|r| r.to_str()) {
                out.push(rel.to_owned());
            }
        }
    }
}

/// The robots there is a `robots/<robot>/plant.toml` for, sorted.
pub fn robots() -> Vec<String> {
    let mut v: Vec<String> = names()
        .iter()
        .filter_map(|n| {
            let rest = n.strip_prefix("robots/")?;
            let robot = rest.strip_suffix("/plant.toml")?;
            (!robot.contains('/')).then(|| robot.to_owned())
        })
        .collect();
    v.dedup();
    v
}

/// `file` (e.g. `gains.toml`) of `robot`: from `dir/file` when a robot folder was given,
/// else `robots/<robot>/<file>` from the search path. An unknown robot is an error that
/// lists the robots there are.
pub fn robot_file(robot: &str, dir: Option<&Path>, file: &str) -> anyhow::Result<Source> {
    if let Some(dir) = dir {
        return Source::read(&dir.join(file));
    }
    if !robots().iter().any(|r| r == robot) {
        anyhow::bail!(
            "unknown robot {robot:?} (there is no robots/{robot}/plant.toml on the \
             configuration search path, see spine config list); the robots are: {}",
            robots().join(", ")
        );
    }
    resolve(&format!("robots/{robot}/{file}"))
}

/// The gains file of `robot`: exactly `given` when the user named one (the error then
/// says it is a gains file), else `robots/<robot>/gains.toml` from the search path.
pub fn gains_file(robot: &str, given: Option<&Path>) -> anyhow::Result<Source> {
    match given {
        Some(p) => Source::read_as(p, "gains file"),
        None => robot_file(robot, None, "gains.toml"),
    }
}

/// The hardware description of `robot`'s `kind` backend (`hardware/<robot>-<kind>.toml`),
/// or exactly `given` when the user named one.
pub fn hardware_file(robot: &str, kind: &str, given: Option<&Path>) -> anyhow::Result<Source> {
    match given {
        Some(p) => Source::read(p),
        None => resolve(&format!("hardware/{robot}-{kind}.toml")),
    }
}

/// A launch file: `arg` as a path when that file exists, else a built-in launch file
/// by name (`balancer`, or `launch/balancer.toml` as written in the repository).
pub fn launch_file(arg: &Path) -> anyhow::Result<Source> {
    if arg.exists() {
        return Source::read_as(arg, "launch file");
    }
    let s = arg.to_string_lossy();
    let name = s.strip_prefix("launch/").unwrap_or(&s);
    let name = name.strip_suffix(".toml").unwrap_or(name);
    match BUILT_IN_LAUNCH.iter().find(|(n, _)| *n == name) {
        Some((n, text)) => Ok(Source {
            text: (*text).to_owned(),
            origin: Origin::BuiltIn(format!("launch/{n}.toml")),
        }),
        None => Source::read_as(arg, "launch file"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_file_is_built_in_and_matches_the_checkout() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
        let mut on_disk = Vec::new();
        collect_shipped(&root, &root, &mut on_disk, 0);
        on_disk.sort();
        let built: Vec<String> = BUILT_IN.iter().map(|(n, _)| (*n).to_owned()).collect();
        assert_eq!(on_disk, built, "config/ and BUILT_IN list different files");
        for (n, t) in BUILT_IN {
            let disk = std::fs::read_to_string(root.join(n)).expect("read");
            assert_eq!(&disk, t, "{n}");
        }
    }

    #[test]
    fn robots_known_without_any_folder() {
        // the built-in list alone names the three robots
        let r: Vec<&str> = BUILT_IN
            .iter()
            .filter_map(|(n, _)| n.strip_prefix("robots/")?.strip_suffix("/plant.toml"))
            .collect();
        assert_eq!(r, ["arm2", "arm3", "balancer"]);
    }

    #[test]
    fn built_in_origin_names_the_file() {
        let s = resolve("robots/balancer/gains.toml").expect("gains");
        assert!(s.text.contains("lqr_derived"));
        // from a checkout the working directory's config/ comes first; built in otherwise
        match &s.origin {
            Origin::File(p) => assert!(p.ends_with("config/robots/balancer/gains.toml")),
            Origin::BuiltIn(n) => assert_eq!(n, "config/robots/balancer/gains.toml"),
        }
        let o = Origin::BuiltIn("config/robots/balancer/gains.toml".into());
        assert_eq!(o.to_string(), "built-in config/robots/balancer/gains.toml");
        let e = resolve("robots/nobody/gains.toml").expect_err("unknown");
        assert!(
            format!("{e:#}").contains("robots/nobody/gains.toml"),
            "{e:#}"
        );
    }

    #[test]
    fn launch_names_resolve_to_the_built_in_files() {
        let dir = std::env::temp_dir().join(format!("spine-cfg-launch-{}", std::process::id()));
        // a name that is no file resolves to the built-in copy
        let s = launch_file(Path::new("balancer")).expect("balancer");
        assert!(s.text.contains("[[process]]"));
        assert_eq!(s.origin.to_string(), "built-in launch/balancer.toml");
        assert!(launch_file(&dir.join("nothing.toml")).is_err());
    }
}

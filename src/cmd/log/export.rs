//! `spine log export --mcap` and `spine log import`: an lcm-logger log to an MCAP file
//! (JSON, or `--raw` bytes) and a raw MCAP file back to the byte-identical log. The
//! conversion is [`spine::export::mcap`]; here are the options, the files (written to a
//! temporary name beside the output and renamed when complete, so that a failed run leaves
//! no partial output), progress and the summary.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use spine::eventlog::LogWriter;
use spine::export::mcap::{import, ExportOptions, ExportReport, Exporter};
use spine::frames::FrameModel;
use spine::inspect::type_db;
use spine::selection::open_log;

use super::damage_exit;

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct ExportArgs {
    /// Write an MCAP file here (the only format so far; required).
    #[arg(long, value_name = "OUT.mcap", required = true)]
    pub(crate) mcap: PathBuf,
    /// The log file.
    pub(crate) log: PathBuf,
    /// More LCM type files to decode with.
    #[arg(long, value_name = "FILE.lcm", num_args = 1..)]
    pub(crate) types: Vec<PathBuf>,
    /// Keep every LCM payload byte for byte (schemas name the LCM type and fingerprint),
    /// for `spine log import`; no JSON, no frames.
    #[arg(long)]
    pub(crate) raw: bool,
    /// The robot's URDF: its `<PREFIX>/JOINT_STATE` gives frame transforms (PREFIX: the
    /// robot id in upper case, or --urdf-prefix). ARM2, ARM3 and BALANCER are built in.
    #[arg(long, value_name = "FILE.urdf")]
    pub(crate) urdf: Option<PathBuf>,
    /// The channel prefix of the --urdf robot's messages, if not its robot id.
    #[arg(long, value_name = "PREFIX", requires = "urdf")]
    pub(crate) urdf_prefix: Option<String>,
    /// No frame transforms and no URDF.
    #[arg(long, conflicts_with = "urdf")]
    pub(crate) no_frames: bool,
}

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct ImportArgs {
    /// The lcm-logger log to write (created or replaced).
    pub(crate) output: PathBuf,
    /// An MCAP file made by `spine log export --mcap --raw`.
    pub(crate) input: PathBuf,
}

/// A file written under a temporary name and renamed into place on [`Staged::commit`];
/// dropped uncommitted, it is removed.
struct Staged {
    tmp: PathBuf,
    dest: PathBuf,
    done: bool,
}

impl Staged {
    fn new(dest: &Path, input: &Path) -> anyhow::Result<(Staged, std::fs::File)> {
        if let (Ok(a), Ok(b)) = (input.canonicalize(), dest.canonicalize()) {
            anyhow::ensure!(
                a != b,
                "{} is the input too: give another output path",
                dest.display()
            );
        }
        let name = dest
            .file_name()
            .ok_or_else(|| anyhow::anyhow!("{}: not a file name", dest.display()))?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".partial-{}", std::process::id()));
        let tmp = dest.with_file_name(tmp_name);
        let f =
            std::fs::File::create(&tmp).with_context(|| format!("creating {}", dest.display()))?;
        Ok((
            Staged {
                tmp,
                dest: dest.to_path_buf(),
                done: false,
            },
            f,
        ))
    }

    fn commit(mut self) -> anyhow::Result<()> {
        std::fs::rename(&self.tmp, &self.dest)
            .with_context(|| format!("renaming into {}", self.dest.display()))?;
        self.done = true;
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// The robots whose joint states give frames: the built-ins and the --urdf one.
fn robots(a: &ExportArgs) -> anyhow::Result<BTreeMap<String, FrameModel>> {
    let mut out = BTreeMap::new();
    if a.no_frames || a.raw {
        return Ok(out);
    }
    for p in ["ARM2", "ARM3", "BALANCER"] {
        if let Some(m) = FrameModel::for_prefix(p) {
            out.insert(p.to_owned(), m);
        }
    }
    if let Some(path) = &a.urdf {
        let m = FrameModel::load_urdf(path).map_err(|e| anyhow::anyhow!("--urdf: {e}"))?;
        let prefix = a.urdf_prefix.clone().unwrap_or_else(|| m.prefix());
        anyhow::ensure!(!prefix.is_empty(), "--urdf-prefix: empty");
        out.insert(prefix, m);
    }
    Ok(out)
}

/// `(file name, text)` of spine's types and the --types files, for raw schemas.
fn lcm_sources(types: &[PathBuf]) -> anyhow::Result<Vec<(String, String)>> {
    let mut v: Vec<(String, String)> = spine::msg::LCM_SOURCES
        .iter()
        .map(|(n, s)| ((*n).to_owned(), (*s).to_owned()))
        .collect();
    for p in types {
        let s = std::fs::read_to_string(p)
            .with_context(|| format!("reading type file {}", p.display()))?;
        v.push((p.display().to_string(), s));
    }
    Ok(v)
}

/// A progress line on stderr every 2 s (none for a short run).
struct Progress {
    start: Instant,
    last: Instant,
    total_bytes: u64,
}

impl Progress {
    fn new(total_bytes: u64) -> Self {
        let now = Instant::now();
        Progress {
            start: now,
            last: now,
            total_bytes,
        }
    }
    fn tick(&mut self, what: &str, offset: u64, events: u64) {
        if self.last.elapsed() < Duration::from_secs(2) {
            return;
        }
        self.last = Instant::now();
        let pct = if self.total_bytes > 0 {
            100.0 * offset as f64 / self.total_bytes as f64
        } else {
            0.0
        };
        eprintln!(
            "spine log {what}: {events} events, {:.1} of {:.1} MB ({pct:.0}%) at {:.0} s",
            offset as f64 / 1e6,
            self.total_bytes as f64 / 1e6,
            self.start.elapsed().as_secs_f64()
        );
    }
}

pub(super) fn run_export(a: &ExportArgs) -> anyhow::Result<i32> {
    let db = type_db(&a.types)?;
    let opts = ExportOptions {
        raw: a.raw,
        robots: robots(a)?,
        lcm_sources: lcm_sources(&a.types)?,
        source: a.log.display().to_string(),
    };
    let mut r = open_log(&a.log)?;
    let size = std::fs::metadata(&a.log).map(|m| m.len()).unwrap_or(0);
    let (staged, file) = Staged::new(&a.mcap, &a.log)?;
    let mut ex = Exporter::new(BufWriter::new(file), &db, &opts)?;
    let mut progress = Progress::new(size);
    let mut n = 0u64;
    while let Some(ev) = r.next_event().context("reading the log")? {
        ex.event(&ev).with_context(|| {
            format!(
                "event {} on {}: writing {}",
                ev.eventnum,
                ev.channel,
                a.mcap.display()
            )
        })?;
        n += 1;
        progress.tick("export", r.offset(), n);
    }
    let damage: Vec<String> = r.damage().iter().map(ToString::to_string).collect();
    let report = ex
        .finish(&damage)
        .with_context(|| format!("finishing {}", a.mcap.display()))?;
    staged.commit()?;
    print_summary(a, &report)?;
    Ok(damage_exit("export", &a.log, &damage))
}

fn print_summary(a: &ExportArgs, rep: &ExportReport) -> anyhow::Result<()> {
    let w = rep
        .channels
        .keys()
        .map(String::len)
        .max()
        .unwrap_or(7)
        .max(7);
    spine::outln!(
        "{:<w$}  {:>9}  {:>11}",
        "channel",
        "messages",
        "undecodable"
    )?;
    for (name, c) in &rep.channels {
        spine::outln!("{name:<w$}  {:>9}  {:>11}", c.messages, c.undecodable)?;
    }
    if rep.frame_messages > 0 || rep.frame_errors > 0 {
        spine::outln!(
            "frames:   {} foxglove.FrameTransforms messages ({} joint states gave none{})",
            rep.frame_messages,
            rep.frame_errors,
            rep.first_frame_error
                .as_ref()
                .map_or(String::new(), |e| format!("; first: {e}"))
        )?;
    }
    if rep.out_of_range_times > 0 {
        eprintln!(
            "spine log export: {} receive times outside MCAP's range (negative or past 2554): \
             log time 0 or max, the exact values kept in the metadata",
            rep.out_of_range_times
        );
    }
    eprintln!(
        "spine log export: {} events on {} channels -> {} ({}{} MCAP channels); {} undecodable{}",
        rep.events,
        rep.channels.len(),
        a.mcap.display(),
        if a.raw { "raw LCM bytes, " } else { "JSON, " },
        rep.mcap_channels,
        rep.undecodable,
        if rep.undecodable > 0 {
            " (kept as bytes on channels of their own)"
        } else {
            ""
        }
    );
    Ok(())
}

pub(super) fn run_import(a: &ImportArgs) -> anyhow::Result<i32> {
    let bytes =
        std::fs::read(&a.input).with_context(|| format!("reading {}", a.input.display()))?;
    let (staged, file) = Staged::new(&a.output, &a.input)?;
    let mut w = LogWriter::new(BufWriter::new(file));
    let rep = import(&bytes, &mut w).with_context(|| {
        format!(
            "{}: cannot import (nothing written to {})",
            a.input.display(),
            a.output.display()
        )
    })?;
    let mut inner = w
        .into_inner()
        .with_context(|| format!("writing {}", a.output.display()))?;
    inner
        .flush()
        .with_context(|| format!("writing {}", a.output.display()))?;
    drop(inner);
    staged.commit()?;
    eprintln!(
        "spine log import: {} events -> {}",
        rep.events,
        a.output.display()
    );
    for d in &rep.damage {
        eprintln!(
            "spine log import: note: the exported log was damaged: {d} (the damaged bytes were not exported)"
        );
    }
    Ok(0)
}

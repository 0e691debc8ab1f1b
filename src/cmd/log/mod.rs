//! `spine log info|dump|filter|plot|export|import`: tools for lcm-logger-format logs. Messages are
//! identified by their 8-byte fingerprint against spine's own types (`lcmtypes/`, built
//! in) and any `--types FILE.lcm`, and decoded with lcmgen's runtime (dynamic) codec.
//! A `spine.signed_t` envelope (SECURITY.md) is shown as its metadata (source id,
//! seq, utime, key id: **not verified**, the tools hold no keys) and the message inside
//! it, decoded by its payload fingerprint ([`unwrap_decode`]); `filter` copies bytes.
//!
//! Decoding lives in [`spine::inspect`], field paths and figures in [`spine::plot`];
//! `filter`, `plot` and `export`/`import` (MCAP) have modules of their own.
//!
//! Exit codes: 0 = done, the log is intact; [`EXIT_DAMAGED`] (2) = done, but the log is
//! damaged (a cut-off last event or garbage between events; everything readable was
//! used and each damage is printed on stderr); 1 = error (unreadable file, bad option).

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::Value as Json;

use spine::cli_values::{Real, Whole, OFFSET_S};
use spine::eventlog::LogReader;
use spine::inspect::{fingerprint, type_db, type_names, unwrap_decode, Envelope};
use spine::selection::{open_log, Selection};

/// Exit code when a log was read up to damage (see the module docs).
pub(crate) const EXIT_DAMAGED: i32 = 2;

mod export;
mod filter;
mod plot;

#[derive(clap::Subcommand, Debug, Clone)]
pub(crate) enum LogCmd {
    /// Channels, message counts, rates, duration and types of a log; damage is reported.
    #[command(after_help = "Examples:\n  \
        spine log info run.lcmlog\n  \
        spine log info run.lcmlog --types my_types/*.lcm\n\n\
        Exit codes: 0 = intact log, 2 = damaged log (read up to / around the damage,\n\
        which is printed), 1 = error.")]
    Info(InfoArgs),
    /// Decode events to JSON lines or CSV (undecodable ones as hex with a note).
    #[command(after_help = "Examples:\n  \
        spine log dump run.lcmlog --channels 'ARM3/JOINT_STATE'\n  \
        spine log dump run.lcmlog --channels 'BALANCER/MOTOR_COMMAND' --format csv > cmd.csv\n  \
        spine log dump run.lcmlog --types my_types/*.lcm\n\n\
        A spine.signed_t event (a stack run with --keys) is shown as the message inside it\n\
        (`type`, `data`) plus its envelope: JSON `\"envelope\": {\"type\": \"spine.signed_t\",\n\
        \"source_id\", \"seq\", \"utime\", \"key_id\", \"payload_fingerprint\", \"verified\": false}`,\n\
        CSV columns envelope.* after `type`. NOT verified: the dump holds no keys.\n\
        CSV: `recv_utime` is when the logger received the event, `utime` the message's stamp.\n\
        A malformed envelope is undecodable (hex with a note, counted on stderr).\n\n\
        Exit codes as for `spine log info`.")]
    Dump(DumpArgs),
    /// Copy the selected channels and time window of a log into a new log.
    #[command(after_help = "Examples:\n  \
        spine log filter run.lcmlog states.lcmlog --channels '.*/JOINT_STATE'\n  \
        spine log filter run.lcmlog quiet.lcmlog --channels '.*/STATUS/.*' --invert\n  \
        spine log filter run.lcmlog part.lcmlog --start-s 1.5 --end-s 3\n  \
        spine log filter run.lcmlog lossy.lcmlog --drop-fraction 0.05 --drop-channels '.*/SETPOINT'\n\n\
        Exit codes as for `spine log info` (a damaged input still gives OUT).")]
    Filter(FilterArgs),
    /// Plot numeric fields of one channel against log time (PNG); of a signed_t event,
    /// the fields of the message inside it.
    #[command(after_help = "Examples:\n  \
        spine log plot run.lcmlog --channel ARM2/JOINT_STATE --field 'position[1]' -o q1.png\n  \
        spine log plot run.lcmlog --channel ARM2/MOTOR_COMMAND --field 'value[0]' --field 'value[1]' -o u.png")]
    Plot(PlotArgs),
    /// Convert a log to an MCAP file for Foxglove / PlotJuggler: JSON messages with JSON
    /// Schemas, frame transforms and the URDF of a known robot; `--raw` keeps the bytes.
    #[command(after_help = "Examples:\n  \
        spine log export --mcap run.mcap run.lcmlog\n  \
        spine log export --mcap run.mcap run.lcmlog --types my_types/*.lcm\n  \
        spine log export --mcap run.mcap run.lcmlog --urdf config/robots/ur5e/ur5e.urdf\n  \
        spine log export --mcap raw.mcap run.lcmlog --raw && spine log import back.lcmlog raw.mcap\n\n\
        Every LCM channel is an MCAP topic; messages are JSON (as `spine log dump`'s `data`,\n\
        plus `envelope` for signed ones, NOT verified) at their receive time; undecodable\n\
        events keep their bytes on channels of their own (metadata `undecodable`). The\n\
        joint states of ARM2, ARM3, BALANCER (or the --urdf robot) also give\n\
        foxglove.FrameTransforms on <PREFIX>/FRAME_TRANSFORMS and the URDF on\n\
        /robot_description. zstd chunks, indexed summary. See docs/mcap.md.\n\n\
        Exit codes as for `spine log info` (a damaged log still gives OUT, with what was readable).")]
    Export(export::ExportArgs),
    /// Convert an MCAP file made by `spine log export --mcap --raw` back to the
    /// byte-identical lcm-logger log.
    #[command(after_help = "Examples:\n  \
        spine log import run.lcmlog run.mcap\n\n\
        Only a --raw export can be imported (JSON does not give the bytes back). Chunk CRCs\n\
        are checked; on any error nothing is written to OUT.")]
    Import(export::ImportArgs),
}

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct InfoArgs {
    /// The log file.
    pub(crate) log: PathBuf,
    /// More LCM type files to identify messages by.
    #[arg(long, value_name = "FILE.lcm", num_args = 1..)]
    pub(crate) types: Vec<PathBuf>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum DumpFormat {
    Jsonl,
    Csv,
}

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct DumpArgs {
    /// The log file.
    pub(crate) log: PathBuf,
    /// Only channels matching this regex (whole name). `--channel` is an old name of it.
    #[arg(long, alias = "channel", default_value = ".*", value_name = "REGEX")]
    pub(crate) channels: String,
    /// Output format. CSV needs one column layout: select one channel.
    #[arg(long, value_enum, default_value_t = DumpFormat::Jsonl)]
    pub(crate) format: DumpFormat,
    /// More LCM type files to decode with.
    #[arg(long, value_name = "FILE.lcm", num_args = 1..)]
    pub(crate) types: Vec<PathBuf>,
    /// Write here instead of stdout.
    #[arg(long, short, value_name = "FILE")]
    pub(crate) out: Option<PathBuf>,
}

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct FilterArgs {
    /// Input log.
    pub(crate) input: PathBuf,
    /// Output log (created or truncated).
    pub(crate) output: PathBuf,
    /// Keep channels matching this regex (whole name).
    #[arg(long, default_value = ".*", value_name = "REGEX")]
    pub(crate) channels: String,
    /// Keep the channels that do NOT match --channels.
    #[arg(long)]
    pub(crate) invert: bool,
    /// Keep events from this many seconds after the first event on.
    #[arg(long, value_name = "SECONDS", value_parser = OFFSET_S.parser())]
    pub(crate) start_s: Option<f64>,
    /// Keep events up to this many seconds after the first event.
    #[arg(long, value_name = "SECONDS", value_parser = OFFSET_S.parser())]
    pub(crate) end_s: Option<f64>,
    /// Drop this fraction (0 to 1) of the kept events on the --drop-channels, chosen
    /// pseudo-randomly: the log of a lossy logger, to test replay against.
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "F",
        value_parser = Real::closed(0.0, 1.0, "").parser()
    )]
    pub(crate) drop_fraction: f64,
    /// The channels --drop-fraction applies to (regex, whole name).
    #[arg(long, default_value = ".*", value_name = "REGEX")]
    pub(crate) drop_channels: String,
    /// Seed of --drop-fraction's choice: the same seed drops the same events.
    #[arg(
        long,
        default_value_t = 1,
        value_name = "N",
        value_parser = Whole::<u64>::new(0, u64::MAX, "").parser()
    )]
    pub(crate) seed: u64,
}

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct PlotArgs {
    /// The log file.
    pub(crate) log: PathBuf,
    /// The channel (exact name).
    #[arg(long)]
    pub(crate) channel: String,
    /// A numeric field: `name`, `name[i]`, `a.b[i][j]` (repeatable).
    #[arg(long, required = true)]
    pub(crate) field: Vec<String>,
    /// Output PNG.
    #[arg(long, short)]
    pub(crate) out: PathBuf,
    /// More LCM type files to decode with.
    #[arg(long, value_name = "FILE.lcm", num_args = 1..)]
    pub(crate) types: Vec<PathBuf>,
}

fn damage_code<R: Read>(what: &str, path: &Path, r: &LogReader<R>) -> i32 {
    let d: Vec<String> = r.damage().iter().map(ToString::to_string).collect();
    damage_exit(what, path, &d)
}

/// Prints the damage on stderr and returns the exit code for it.
fn damage_exit(what: &str, path: &Path, damage: &[String]) -> i32 {
    if damage.is_empty() {
        return 0;
    }
    for d in damage {
        eprintln!("spine log {what}: {}: damaged: {d}", path.display());
    }
    eprintln!(
        "spine log {what}: {}: {} damaged region(s); everything readable was used (exit code {EXIT_DAMAGED})",
        path.display(),
        damage.len()
    );
    EXIT_DAMAGED
}

/// Whether `channel` is selected; notes it among the channels seen.
fn seen_selected(sel: &Selection, seen: &mut BTreeSet<String>, channel: &str) -> bool {
    if !seen.contains(channel) {
        seen.insert(channel.to_owned());
    }
    sel.channel_selected(channel)
}

/// Per-channel summary of a log.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct ChannelInfo {
    pub(crate) events: u64,
    pub(crate) bytes: u64,
    pub(crate) first_utime: i64,
    pub(crate) last_utime: i64,
    /// Fingerprints seen, with counts.
    pub(crate) fingerprints: BTreeMap<u64, u64>,
    /// Events shorter than a fingerprint.
    pub(crate) short: u64,
    /// Inside `spine.signed_t` envelopes: the wrapped types' fingerprints, with counts.
    pub(crate) signed_inner: BTreeMap<u64, u64>,
}

impl ChannelInfo {
    /// Messages per second between the first and last event.
    pub(crate) fn rate_hz(&self) -> f64 {
        if self.events < 2 || self.last_utime <= self.first_utime {
            return 0.0;
        }
        (self.events - 1) as f64 / ((self.last_utime - self.first_utime) as f64 * 1e-6)
    }
}

/// A whole log's summary.
#[derive(Clone, Debug, Default)]
pub(crate) struct LogInfo {
    pub(crate) channels: BTreeMap<String, ChannelInfo>,
    pub(crate) events: u64,
    pub(crate) first_utime: Option<i64>,
    pub(crate) last_utime: i64,
    pub(crate) damage: Vec<String>,
}

impl LogInfo {
    pub(crate) fn duration_s(&self) -> f64 {
        self.first_utime
            .map_or(0.0, |f| (self.last_utime - f) as f64 * 1e-6)
    }
}

/// Reads a log's summary (without decoding messages).
pub(crate) fn info(path: &Path) -> anyhow::Result<LogInfo> {
    let mut r = open_log(path)?;
    let mut out = LogInfo::default();
    while let Some(ev) = r.next_event().context("reading the log")? {
        out.events += 1;
        out.first_utime.get_or_insert(ev.utime);
        out.last_utime = ev.utime;
        let c = out
            .channels
            .entry(ev.channel.clone())
            .or_insert_with(|| ChannelInfo {
                first_utime: ev.utime,
                ..Default::default()
            });
        c.events += 1;
        c.bytes += ev.data.len() as u64;
        c.last_utime = ev.utime;
        match fingerprint(&ev.data) {
            Some(fp) => *c.fingerprints.entry(fp).or_insert(0) += 1,
            None => c.short += 1,
        }
        if let Ok(env) = spine::auth::decode_envelope(&ev.data) {
            *c.signed_inner
                .entry(env.payload_fingerprint as u64)
                .or_insert(0) += 1;
        }
    }
    out.damage = r.damage().iter().map(ToString::to_string).collect();
    Ok(out)
}

fn run_info(a: &InfoArgs) -> anyhow::Result<i32> {
    let db = type_db(&a.types)?;
    let inf = info(&a.log)?;
    let size = std::fs::metadata(&a.log).map(|m| m.len()).unwrap_or(0);
    spine::outln!("log:      {} ({size} bytes)", a.log.display())?;
    spine::outln!(
        "events:   {} on {} channels, {:.3} s",
        inf.events,
        inf.channels.len(),
        inf.duration_s()
    )?;
    let w = inf
        .channels
        .keys()
        .map(String::len)
        .max()
        .unwrap_or(7)
        .max(7);
    spine::outln!(
        "{:<w$}  {:>9}  {:>10}  {:>11}  type",
        "channel",
        "events",
        "rate_hz",
        "bytes"
    )?;
    for (name, c) in &inf.channels {
        let mut types: Vec<String> = c
            .fingerprints
            .iter()
            .map(|(fp, n)| {
                let mut t = type_names(&db, *fp);
                if *fp == spine::auth::signed_t::FINGERPRINT && !c.signed_inner.is_empty() {
                    let inner: Vec<String> =
                        c.signed_inner.keys().map(|f| type_names(&db, *f)).collect();
                    t = format!("{t}({})", inner.join(", "));
                }
                if c.fingerprints.len() > 1 || c.short > 0 {
                    format!("{t} x{n}")
                } else {
                    t
                }
            })
            .collect();
        if c.short > 0 {
            types.push(format!("too short for a fingerprint x{}", c.short));
        }
        spine::outln!(
            "{name:<w$}  {:>9}  {:>10.2}  {:>11}  {}",
            c.events,
            c.rate_hz(),
            c.bytes,
            types.join(", ")
        )?;
    }
    if inf.damage.is_empty() {
        spine::outln!("damage:   none")?;
        return Ok(0);
    }
    for d in &inf.damage {
        spine::outln!("damage:   {d}")?;
    }
    Ok(damage_exit("info", &a.log, &inf.damage))
}

/// Flattens a JSON value into (column, text) pairs: `a.b[0][1]`.
fn flatten(prefix: &str, j: &Json, out: &mut Vec<(String, String)>) {
    match j {
        Json::Object(m) => {
            for (k, v) in m {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&p, v, out);
            }
        }
        Json::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), v, out);
            }
        }
        Json::String(s) => out.push((prefix.to_owned(), s.clone())),
        Json::Null => out.push((prefix.to_owned(), String::new())),
        other => out.push((prefix.to_owned(), other.to_string())),
    }
}

fn run_dump(a: &DumpArgs) -> anyhow::Result<i32> {
    let db = type_db(&a.types)?;
    let sel = Selection::new(&a.channels, false, &[], None, None)?;
    let sink: Box<dyn Write> = match &a.out {
        Some(p) => {
            Box::new(std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?)
        }
        None => Box::new(std::io::stdout().lock()),
    };
    let mut w = BufWriter::new(sink);
    let mut r = open_log(&a.log)?;
    let mut undecodable = 0u64;
    let mut n = 0u64;
    let mut seen = BTreeSet::new();
    match a.format {
        DumpFormat::Jsonl => {
            while let Some(ev) = r.next_event().context("reading the log")? {
                if !seen_selected(&sel, &mut seen, &ev.channel) {
                    continue;
                }
                let j = spine::export::json::event_json(&db, &ev);
                if j.get("type").is_some_and(Json::is_null) {
                    undecodable += 1;
                }
                writeln!(w, "{j}").context("writing the dump")?;
                n += 1;
            }
        }
        DumpFormat::Csv => {
            let mut cw = csv::Writer::from_writer(&mut w);
            let mut header: Option<Vec<String>> = None;
            while let Some(ev) = r.next_event().context("reading the log")? {
                if !seen_selected(&sel, &mut seen, &ev.channel) {
                    continue;
                }
                let u = unwrap_decode(&db, &ev.data);
                let (t, v) = match u.decoded {
                    Ok(x) => x,
                    Err(why) => {
                        undecodable += 1;
                        eprintln!(
                            "spine log dump: event {} on {}: undecodable ({why}), hex {}",
                            ev.eventnum,
                            ev.channel,
                            spine::auth::keys::hex(&u.bytes)
                        );
                        continue;
                    }
                };
                // `recv_utime`: when the logger received the event; the message's own
                // `utime` (when its sender stamped it) is a column of the message further on
                let mut cols = vec![
                    ("eventnum".to_owned(), ev.eventnum.to_string()),
                    ("recv_utime".to_owned(), ev.utime.to_string()),
                    ("channel".to_owned(), ev.channel.clone()),
                    ("type".to_owned(), t),
                ];
                // a signed event: envelope.* columns between `type` and the message
                for (k, j) in u.envelope.iter().flat_map(Envelope::fields) {
                    flatten(&format!("envelope.{k}"), &j, &mut cols);
                }
                flatten("", &v.to_json(), &mut cols);
                let names: Vec<String> = cols.iter().map(|(k, _)| k.clone()).collect();
                match &header {
                    None => {
                        cw.write_record(&names).context("writing CSV")?;
                        header = Some(names);
                    }
                    Some(h) if *h != names => anyhow::bail!(
                        "event {} on {}: its columns differ from the first row's (another type, \
                         or arrays of another length); CSV needs one layout: select one channel \
                         with --channels, or use --format jsonl",
                        ev.eventnum,
                        ev.channel
                    ),
                    Some(_) => {}
                }
                cw.write_record(cols.iter().map(|(_, v)| v.as_str()))
                    .context("writing CSV")?;
                n += 1;
            }
            cw.flush().context("writing CSV")?;
        }
    }
    w.flush().context("writing the dump")?;
    if n == 0 && undecodable == 0 {
        if !seen.is_empty() {
            return Err(sel.none_selected(&a.log, &seen));
        }
        eprintln!("spine log dump: {} has no events", a.log.display());
    }
    if undecodable > 0 {
        eprintln!(
            "spine log dump: {undecodable} of {n} events undecodable (written as hex with a note)"
        );
    }
    Ok(damage_code("dump", &a.log, &r))
}

pub(crate) fn run(cmd: &LogCmd) -> anyhow::Result<i32> {
    match cmd {
        LogCmd::Info(a) => run_info(a),
        LogCmd::Dump(a) => run_dump(a),
        LogCmd::Filter(a) => filter::run_filter(a),
        LogCmd::Plot(a) => plot::run_plot(a),
        LogCmd::Export(a) => export::run_export(a),
        LogCmd::Import(a) => export::run_import(a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spine::inspect::decode;
    use spine::msg::{joint_state_t, Message};
    use spine::plot::{field_value, parse_field};

    #[test]
    fn builtin_types_decode_generated_bytes() {
        let db = type_db(&[]).expect("db");
        let m = joint_state_t {
            num_joints: 2,
            names: vec!["a".into(), "b".into()],
            position: vec![0.25, -1.5],
            velocity: vec![0.0; 2],
            acceleration: vec![0.0; 2],
            effort: vec![0.0; 2],
            status: vec![0; 2],
            ..Default::default()
        };
        let bytes = m.encode().expect("encode");
        let (t, v) = decode(&db, &bytes).expect("decode");
        assert_eq!(t, "spine.joint_state_t");
        let p = parse_field("position[1]").expect("path");
        assert_eq!(field_value(&v, &p), Some(-1.5));
        assert!(decode(&db, &bytes[..5]).is_err());
        assert!(decode(&db, &[0u8; 16]).is_err());
        let mut flat = Vec::new();
        flatten("", &v.to_json(), &mut flat);
        assert!(flat.contains(&("position[0]".to_owned(), "0.25".to_owned())));
    }
}

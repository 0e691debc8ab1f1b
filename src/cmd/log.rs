//! `spine log info|dump|filter|plot`: tools for lcm-logger-format logs. Messages are
//! identified by their 8-byte fingerprint against spine's own types (`lcmtypes/`, built
//! in) and any `--types FILE.lcm`, and decoded with lcmgen's runtime (dynamic) codec.
//! A `spine.signed_t` envelope (SECURITY.md) is shown as its metadata (source id,
//! seq, utime, key id: **not verified**, the tools hold no keys) and the message inside
//! it, decoded by its payload fingerprint ([`unwrap_decode`]); `filter` copies bytes.
//!
//! Exit codes: 0 = done, the log is intact; [`EXIT_DAMAGED`] (2) = done, but the log is
//! damaged (a cut-off last event or garbage between events; everything readable was
//! used and each damage is printed on stderr); 1 = error (unreadable file, bad option).

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use lcmgen::dynamic::{self, Value};
use lcmgen::TypeDb;
use serde_json::Value as Json;

use spine::auth::signed_t;
use spine::cli_values::{Real, OFFSET_S};
use spine::eventlog::{LogEvent, LogReader, LogWriter};
use spine::msg::Message;
use spine::node::replay::Selection;

/// Exit code when a log was read up to damage (see the module docs).
pub const EXIT_DAMAGED: i32 = 2;

#[derive(clap::Subcommand, Debug, Clone)]
pub enum LogCmd {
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
}

#[derive(clap::Args, Debug, Clone)]
pub struct InfoArgs {
    /// The log file.
    pub log: PathBuf,
    /// More LCM type files to identify messages by.
    #[arg(long, value_name = "FILE.lcm", num_args = 1..)]
    pub types: Vec<PathBuf>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DumpFormat {
    Jsonl,
    Csv,
}

#[derive(clap::Args, Debug, Clone)]
pub struct DumpArgs {
    /// The log file.
    pub log: PathBuf,
    /// Only channels matching this regex (whole name). `--channel` is an old name of it.
    #[arg(long, alias = "channel", default_value = ".*", value_name = "REGEX")]
    pub channels: String,
    /// Output format. CSV needs one column layout: select one channel.
    #[arg(long, value_enum, default_value_t = DumpFormat::Jsonl)]
    pub format: DumpFormat,
    /// More LCM type files to decode with.
    #[arg(long, value_name = "FILE.lcm", num_args = 1..)]
    pub types: Vec<PathBuf>,
    /// Write here instead of stdout.
    #[arg(long, short, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

#[derive(clap::Args, Debug, Clone)]
pub struct FilterArgs {
    /// Input log.
    pub input: PathBuf,
    /// Output log (created or truncated).
    pub output: PathBuf,
    /// Keep channels matching this regex (whole name).
    #[arg(long, default_value = ".*", value_name = "REGEX")]
    pub channels: String,
    /// Keep the channels that do NOT match --channels.
    #[arg(long)]
    pub invert: bool,
    /// Keep events from this many seconds after the first event on.
    #[arg(long, value_name = "SECONDS", value_parser = OFFSET_S.parser())]
    pub start_s: Option<f64>,
    /// Keep events up to this many seconds after the first event.
    #[arg(long, value_name = "SECONDS", value_parser = OFFSET_S.parser())]
    pub end_s: Option<f64>,
    /// Drop this fraction (0 to 1) of the kept events on the --drop-channels, chosen
    /// pseudo-randomly: the log of a lossy logger, to test replay against.
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "F",
        value_parser = Real::closed(0.0, 1.0, "").parser()
    )]
    pub drop_fraction: f64,
    /// The channels --drop-fraction applies to (regex, whole name).
    #[arg(long, default_value = ".*", value_name = "REGEX")]
    pub drop_channels: String,
    /// Seed of --drop-fraction's choice: the same seed drops the same events.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub seed: u64,
}

/// `log filter --drop-fraction`: drops a reproducible pseudo-random fraction of the
/// events on some channels.
pub struct Dropper {
    channels: regex::Regex,
    fraction: f64,
    state: u64,
    /// Events dropped so far.
    pub dropped: u64,
}

impl Dropper {
    /// Drops `fraction` of the events on channels matching `channels` (whole name).
    pub fn new(channels: &str, fraction: f64, seed: u64) -> anyhow::Result<Dropper> {
        let channels = regex::Regex::new(&format!("^(?:{channels})$"))
            .with_context(|| format!("--drop-channels {channels:?}"))?;
        Ok(Dropper {
            channels,
            fraction,
            // splitmix64 of the seed: any seed (0 too) gives a non-zero xorshift state
            state: {
                let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                (z ^ (z >> 31)) | 1
            },
            dropped: 0,
        })
    }

    /// Whether to drop this event of `channel`.
    fn drops(&mut self, channel: &str) -> bool {
        if self.fraction <= 0.0 || !self.channels.is_match(channel) {
            return false;
        }
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        let u = (self.state >> 11) as f64 / (1u64 << 53) as f64;
        let drop = u < self.fraction;
        self.dropped += u64::from(drop);
        drop
    }
}

#[derive(clap::Args, Debug, Clone)]
pub struct PlotArgs {
    /// The log file.
    pub log: PathBuf,
    /// The channel (exact name).
    #[arg(long)]
    pub channel: String,
    /// A numeric field: `name`, `name[i]`, `a.b[i][j]` (repeatable).
    #[arg(long, required = true)]
    pub field: Vec<String>,
    /// Output PNG.
    #[arg(long, short)]
    pub out: PathBuf,
    /// More LCM type files to decode with.
    #[arg(long, value_name = "FILE.lcm", num_args = 1..)]
    pub types: Vec<PathBuf>,
}

/// spine's types plus the given `.lcm` files.
pub fn type_db(extra: &[PathBuf]) -> anyhow::Result<TypeDb> {
    let mut texts: Vec<(String, String)> = spine::msg::LCM_SOURCES
        .iter()
        .map(|(n, s)| ((*n).to_owned(), (*s).to_owned()))
        .collect();
    for p in extra {
        let s = std::fs::read_to_string(p)
            .with_context(|| format!("reading type file {}", p.display()))?;
        texts.push((p.display().to_string(), s));
    }
    let refs: Vec<(&str, &str)> = texts
        .iter()
        .map(|(a, b)| (a.as_str(), b.as_str()))
        .collect();
    TypeDb::from_sources(&refs).map_err(|e| anyhow::anyhow!("{e}"))
}

fn fingerprint(data: &[u8]) -> Option<u64> {
    let b: [u8; 8] = data.get(..8)?.try_into().ok()?;
    Some(u64::from_be_bytes(b))
}

/// Decodes one message: (type name, value), or the reason it could not be.
pub fn decode(db: &TypeDb, data: &[u8]) -> Result<(String, Value), String> {
    let fp = fingerprint(data)
        .ok_or_else(|| format!("{} bytes: too short for a fingerprint", data.len()))?;
    let candidates = db.all_by_fingerprint(fp);
    if candidates.is_empty() && fp == spine::msg::PRE_INPUTS_COMMAND_FINGERPRINT {
        return Err(format!(
            "{fp:#018x} is the motor_command_t of an older spine (before commands named their \
             law's inputs), which this one does not decode"
        ));
    }
    if candidates.is_empty() {
        return Err(format!("no known type has fingerprint {fp:#018x}"));
    }
    let mut last = String::new();
    for c in candidates {
        let name = c.full_name();
        match dynamic::decode(db, &name, data) {
            Ok(v) => return Ok((name, v)),
            Err(e) => last = format!("as {name}: {e}"),
        }
    }
    Err(last)
}

/// What a `spine.signed_t` envelope says about itself. Nothing of it is verified.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Envelope {
    pub source_id: i64,
    pub seq: i64,
    /// The sender's stamp, µs since the UNIX epoch.
    pub utime: i64,
    pub key_id: String,
    pub payload_fingerprint: u64,
}

impl Envelope {
    /// `(name, value)` pairs for JSON and CSV, `verified` (always false) last.
    fn fields(&self) -> Vec<(&'static str, Json)> {
        vec![
            ("source_id", Json::from(self.source_id)),
            ("seq", Json::from(self.seq)),
            ("utime", Json::from(self.utime)),
            ("key_id", Json::String(self.key_id.clone())),
            (
                "payload_fingerprint",
                Json::String(format!("{:#018x}", self.payload_fingerprint)),
            ),
            ("verified", Json::Bool(false)),
        ]
    }

    /// One line for `spine spy`.
    pub fn summary(&self) -> String {
        format!(
            "[signed_t source_id={} seq={} utime={} key_id={} NOT verified]",
            self.source_id, self.seq, self.utime, self.key_id
        )
    }
}

/// A message as the tools show it: the envelope (when signed) and the message inside.
#[derive(Debug)]
pub struct Unwrapped<'a> {
    pub envelope: Option<Envelope>,
    /// The bytes `decoded` came from: the payload of an envelope, else the message.
    pub bytes: std::borrow::Cow<'a, [u8]>,
    /// (type name, value) of `bytes`, or why they could not be decoded.
    pub decoded: Result<(String, Value), String>,
}

/// Decodes a `signed_t` strictly (no trailing bytes, payload fingerprint as announced),
/// with the reason when it is not one.
fn open_envelope(data: &[u8]) -> Result<signed_t, String> {
    let env = signed_t::decode(data).map_err(|e| e.to_string())?;
    if env.encoded_size() != data.len() {
        return Err(format!(
            "{} bytes after the {}-byte envelope (payload_len {} is wrong?)",
            data.len() - env.encoded_size(),
            env.encoded_size(),
            env.payload_len
        ));
    }
    if fingerprint(&env.payload) != Some(env.payload_fingerprint as u64) {
        return Err(format!(
            "payload_fingerprint {:#018x} is not the payload's own",
            env.payload_fingerprint as u64
        ));
    }
    Ok(env)
}

/// Decodes a message, looking inside a `signed_t` (unverified) for the message it wraps.
/// A malformed envelope is undecodable, with the reason; the bytes are then the whole
/// event.
pub fn unwrap_decode<'a>(db: &TypeDb, data: &'a [u8]) -> Unwrapped<'a> {
    if fingerprint(data) != Some(signed_t::FINGERPRINT) {
        return Unwrapped {
            envelope: None,
            bytes: data.into(),
            decoded: decode(db, data),
        };
    }
    match open_envelope(data) {
        Ok(env) => {
            let decoded = decode(db, &env.payload).map_err(|e| format!("payload: {e}"));
            Unwrapped {
                envelope: Some(Envelope {
                    source_id: env.source_id,
                    seq: env.seq,
                    utime: env.utime,
                    key_id: env.key_id,
                    payload_fingerprint: env.payload_fingerprint as u64,
                }),
                bytes: env.payload.into(),
                decoded,
            }
        }
        Err(why) => Unwrapped {
            envelope: None,
            bytes: data.into(),
            decoded: Err(format!("malformed {} envelope: {why}", signed_t::TYPE_NAME)),
        },
    }
}

fn open(path: &Path) -> anyhow::Result<LogReader<std::io::BufReader<std::fs::File>>> {
    LogReader::open(path).with_context(|| format!("opening log {}", path.display()))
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

/// Per-channel summary of a log.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChannelInfo {
    pub events: u64,
    pub bytes: u64,
    pub first_utime: i64,
    pub last_utime: i64,
    /// Fingerprints seen, with counts.
    pub fingerprints: BTreeMap<u64, u64>,
    /// Events shorter than a fingerprint.
    pub short: u64,
    /// Inside `spine.signed_t` envelopes: the wrapped types' fingerprints, with counts.
    pub signed_inner: BTreeMap<u64, u64>,
}

impl ChannelInfo {
    /// Messages per second between the first and last event.
    pub fn rate_hz(&self) -> f64 {
        if self.events < 2 || self.last_utime <= self.first_utime {
            return 0.0;
        }
        (self.events - 1) as f64 / ((self.last_utime - self.first_utime) as f64 * 1e-6)
    }
}

/// A whole log's summary.
#[derive(Clone, Debug, Default)]
pub struct LogInfo {
    pub channels: BTreeMap<String, ChannelInfo>,
    pub events: u64,
    pub first_utime: Option<i64>,
    pub last_utime: i64,
    pub damage: Vec<String>,
}

impl LogInfo {
    pub fn duration_s(&self) -> f64 {
        self.first_utime
            .map_or(0.0, |f| (self.last_utime - f) as f64 * 1e-6)
    }
}

/// Reads a log's summary (without decoding messages).
pub fn info(path: &Path) -> anyhow::Result<LogInfo> {
    let mut r = open(path)?;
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

fn type_names(db: &TypeDb, fp: u64) -> String {
    let names: Vec<String> = db
        .all_by_fingerprint(fp)
        .iter()
        .map(|s| s.full_name())
        .collect();
    if names.is_empty() && fp == spine::msg::PRE_INPUTS_COMMAND_FINGERPRINT {
        format!("spine.motor_command_t of an older spine, before commands named their inputs ({fp:#018x})")
    } else if names.is_empty() {
        format!("unknown ({fp:#018x})")
    } else {
        names.join(" | ")
    }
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

fn hex(data: &[u8]) -> String {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(data.len() * 2);
    for b in data {
        let _ = write!(s, "{b:02x}");
    }
    s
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

fn event_json(db: &TypeDb, ev: &LogEvent) -> Json {
    let mut m = serde_json::Map::new();
    m.insert("eventnum".into(), Json::from(ev.eventnum));
    m.insert("utime".into(), Json::from(ev.utime));
    m.insert("channel".into(), Json::String(ev.channel.clone()));
    let u = unwrap_decode(db, &ev.data);
    if let Some(env) = &u.envelope {
        let mut e = serde_json::Map::new();
        e.insert("type".into(), Json::String(signed_t::TYPE_NAME.to_owned()));
        e.extend(env.fields().into_iter().map(|(k, v)| (k.to_owned(), v)));
        m.insert("envelope".into(), Json::Object(e));
    }
    match u.decoded {
        Ok((t, v)) => {
            m.insert("type".into(), Json::String(t));
            m.insert("data".into(), v.to_json());
        }
        Err(why) => {
            m.insert("type".into(), Json::Null);
            m.insert("hex".into(), Json::String(hex(&u.bytes)));
            m.insert("note".into(), Json::String(format!("undecodable: {why}")));
        }
    }
    Json::Object(m)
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
    let mut r = open(&a.log)?;
    let mut undecodable = 0u64;
    let mut n = 0u64;
    let mut seen = BTreeSet::new();
    match a.format {
        DumpFormat::Jsonl => {
            while let Some(ev) = r.next_event().context("reading the log")? {
                if !seen_selected(&sel, &mut seen, &ev.channel) {
                    continue;
                }
                let j = event_json(&db, &ev);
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
                            hex(&u.bytes)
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

/// Whether `channel` is selected; notes it among the channels seen.
fn seen_selected(sel: &Selection, seen: &mut BTreeSet<String>, channel: &str) -> bool {
    if !seen.contains(channel) {
        seen.insert(channel.to_owned());
    }
    sel.channel_selected(channel)
}

/// Copies the selected events; returns (kept, read) and the reader's damage. A
/// selection that keeps none of the log's channels is an error (OUT is then removed).
pub fn filter(
    input: &Path,
    output: &Path,
    sel: &Selection,
    dropper: &mut Dropper,
) -> anyhow::Result<(u64, u64, Vec<String>)> {
    let mut r = open(input)?;
    let mut w =
        LogWriter::create(output).with_context(|| format!("creating log {}", output.display()))?;
    let (mut kept, mut read) = (0u64, 0u64);
    let mut first: Option<i64> = None;
    let mut seen = BTreeSet::new();
    let (mut any_selected, mut cut) = (false, false);
    while let Some(ev) = r.next_event().context("reading the log")? {
        read += 1;
        let selected = seen_selected(sel, &mut seen, &ev.channel);
        any_selected |= selected;
        let rel = ev.utime - *first.get_or_insert(ev.utime);
        if sel.past_end(rel) {
            cut = true;
            break;
        }
        if !sel.in_window(rel) || !selected || dropper.drops(&ev.channel) {
            continue;
        }
        w.write_event(ev.utime, sel.name(&ev.channel), &ev.data)
            .with_context(|| format!("writing {}", output.display()))?;
        kept += 1;
    }
    w.into_inner()
        .with_context(|| format!("writing {}", output.display()))?;
    if !any_selected && !cut && !seen.is_empty() {
        let _ = std::fs::remove_file(output);
        return Err(sel.none_selected(input, &seen));
    }
    Ok((
        kept,
        read,
        r.damage().iter().map(ToString::to_string).collect(),
    ))
}

fn run_filter(a: &FilterArgs) -> anyhow::Result<i32> {
    if a.input == a.output {
        anyhow::bail!("IN and OUT are the same file");
    }
    let sel = Selection::new(&a.channels, a.invert, &[], a.start_s, a.end_s)?;
    let mut dropper = Dropper::new(&a.drop_channels, a.drop_fraction, a.seed)?;
    let (kept, read, damage) = filter(&a.input, &a.output, &sel, &mut dropper)?;
    spine::outln!("{kept} of {read} events written to {}", a.output.display())?;
    if a.drop_fraction > 0.0 {
        spine::outln!(
            "{} events dropped (--drop-fraction {} on {})",
            dropper.dropped,
            a.drop_fraction,
            a.drop_channels
        )?;
    }
    Ok(damage_exit("filter", &a.input, &damage))
}

/// A parsed field path: member names, each with indices.
fn parse_field(s: &str) -> anyhow::Result<Vec<(String, Vec<usize>)>> {
    let mut out = Vec::new();
    for part in s.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() {
            anyhow::bail!("--field {s:?}: empty member name");
        }
        let mut idx = Vec::new();
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .filter(|_| rest.starts_with('['))
                .ok_or_else(|| anyhow::anyhow!("--field {s:?}: expected name[index]"))?;
            let i: usize = rest[1..close]
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("--field {s:?}: bad index {:?}", &rest[1..close]))?;
            idx.push(i);
            rest = &rest[close + 1..];
        }
        out.push((name.to_owned(), idx));
    }
    Ok(out)
}

fn field_value(v: &Value, path: &[(String, Vec<usize>)]) -> Option<f64> {
    let mut cur = v;
    for (name, idx) in path {
        cur = cur.get(name)?;
        for &i in idx {
            match cur {
                Value::Array(a) => cur = a.get(i)?,
                _ => return None,
            }
        }
    }
    match cur {
        Value::Int(i) => Some(*i as f64),
        Value::Float(f) => Some(*f),
        Value::Bool(b) => Some(f64::from(u8::from(*b))),
        _ => None,
    }
}

/// The unit of a field as its .lcm file gives it: the last line of the member's comment
/// (the one trailing on its line), e.g. "rad (m for the balancer's axle position "x")".
fn field_unit(db: &TypeDb, type_name: &str, path: &[(String, Vec<usize>)]) -> Option<String> {
    let mut ty = db.get(type_name)?;
    let mut doc = None;
    for (k, (name, _)) in path.iter().enumerate() {
        let m = ty.members.iter().find(|m| &m.name == name)?;
        doc = m.doc.as_deref();
        if k + 1 < path.len() {
            match &m.ty {
                lcmgen::MemberType::Struct(t) => {
                    ty = db
                        .get(t)
                        .or_else(|| db.get(&format!("{}.{t}", ty.package)))?;
                }
                lcmgen::MemberType::Prim(_) => return None,
            }
        }
    }
    let line = doc?.lines().last()?.trim();
    (!line.is_empty()).then(|| line.to_owned())
}

/// The joint a field's first index names in a message with a `names` array (joint states),
/// e.g. "theta1" for `position[1]`.
fn joint_name(v: &Value, path: &[(String, Vec<usize>)]) -> Option<String> {
    let i = *path.first()?.1.first()?;
    match v.get("names")? {
        Value::Array(a) => match a.get(i)? {
            Value::String(n) => Some(n.clone()),
            _ => None,
        },
        _ => None,
    }
}

/// The y axis of `log plot`: the fields with their units, one unit when they share it
/// ("position[1], position[2] [rad (m for …)]").
fn plot_y_label(fields: &[String], units: &[Option<String>]) -> String {
    let mut distinct: Vec<&str> = units.iter().flatten().map(String::as_str).collect();
    distinct.dedup();
    let fields = fields.join(", ");
    match (distinct.as_slice(), units.iter().all(Option::is_some)) {
        ([one], true) => format!("{fields} [{one}]"),
        _ => fields
            .split(", ")
            .zip(units)
            .map(|(f, u)| match u {
                Some(u) => format!("{f} [{u}]"),
                None => f.to_owned(),
            })
            .collect::<Vec<_>>()
            .join(", "),
    }
}

fn run_plot(a: &PlotArgs) -> anyhow::Result<i32> {
    use experiments::plot::{thin, write_figure, Panel, Series};
    let db = type_db(&a.types)?;
    let paths: Vec<_> = a
        .field
        .iter()
        .map(|f| parse_field(f))
        .collect::<anyhow::Result<_>>()?;
    let mut r = open(&a.log)?;
    let mut series: Vec<Vec<(f64, f64)>> = vec![Vec::new(); paths.len()];
    let mut first: Option<i64> = None;
    let (mut seen, mut undecodable) = (0u64, 0u64);
    let mut type_name = String::new();
    let mut labels: Vec<String> = Vec::new();
    let mut channels = BTreeSet::new();
    while let Some(ev) = r.next_event().context("reading the log")? {
        let t0 = *first.get_or_insert(ev.utime);
        if ev.channel != a.channel {
            if !channels.contains(&ev.channel) {
                channels.insert(ev.channel);
            }
            continue;
        }
        seen += 1;
        let Ok((t, v)) = unwrap_decode(&db, &ev.data).decoded else {
            undecodable += 1;
            continue;
        };
        if labels.is_empty() {
            labels = paths
                .iter()
                .zip(&a.field)
                .map(|(p, f)| match joint_name(&v, p) {
                    Some(n) => format!("{f} ({n})"),
                    None => f.clone(),
                })
                .collect();
        }
        type_name = t;
        let x = (ev.utime - t0) as f64 * 1e-6;
        for (k, p) in paths.iter().enumerate() {
            if let Some(y) = field_value(&v, p) {
                series[k].push((x, y));
            }
        }
    }
    if seen == 0 {
        let list: Vec<&str> = channels.iter().map(String::as_str).collect();
        anyhow::bail!(
            "{}: no events on --channel {:?} (an exact name); its channels are: {}",
            a.log.display(),
            a.channel,
            if list.is_empty() {
                "none (the log has no events)".to_owned()
            } else {
                list.join(", ")
            }
        );
    }
    if seen == undecodable {
        anyhow::bail!(
            "none of the {seen} events on {:?} could be decoded (add --types FILE.lcm?)",
            a.channel
        );
    }
    for (k, s) in series.iter().enumerate() {
        if s.is_empty() {
            anyhow::bail!(
                "--field {:?} is not a numeric field of {type_name}",
                a.field[k]
            );
        }
    }
    let all: Vec<Series> = series
        .iter()
        .zip(&labels)
        .map(|(s, l)| Series::new(l.clone(), thin(s, 4000)))
        .collect();
    let units: Vec<Option<String>> = paths
        .iter()
        .map(|p| field_unit(&db, &type_name, p))
        .collect();
    let y_label = plot_y_label(&a.field, &units);
    let panel = Panel::new(&a.channel, "log receive time (s)", &y_label, all);
    write_figure(&a.out, &format!("{} ({type_name})", a.channel), &[panel], 1)?;
    spine::outln!(
        "{} points of {} field(s) from {seen} events written to {}",
        series.iter().map(Vec::len).sum::<usize>(),
        a.field.len(),
        a.out.display()
    )?;
    Ok(damage_code("plot", &a.log, &r))
}

/// Runs a `spine log` subcommand; returns the process exit code.
pub fn run(cmd: &LogCmd) -> anyhow::Result<i32> {
    match cmd {
        LogCmd::Info(a) => run_info(a),
        LogCmd::Dump(a) => run_dump(a),
        LogCmd::Filter(a) => run_filter(a),
        LogCmd::Plot(a) => run_plot(a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spine::msg::{joint_state_t, Message};

    #[test]
    fn plot_axis_names_the_field_and_its_unit() {
        let db = type_db(&[]).expect("types");
        let unit = |f: &str| field_unit(&db, "spine.joint_state_t", &parse_field(f).expect("path"));
        assert_eq!(
            unit("position[1]").as_deref(),
            Some("rad (m for the balancer's axle position \"x\")")
        );
        assert_eq!(
            unit("effort[0]").as_deref(),
            Some("applied torque N*m (balancer: axle force N)")
        );
        assert_eq!(unit("nope[0]"), None);
        let f = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let rad = Some("rad".to_owned());
        assert_eq!(
            plot_y_label(
                &f(&["position[0]", "position[1]"]),
                &[rad.clone(), rad.clone()]
            ),
            "position[0], position[1] [rad]"
        );
        assert_eq!(
            plot_y_label(&f(&["position[0]", "effort[0]"]), &[rad, Some("N".into())]),
            "position[0] [rad], effort[0] [N]"
        );
        assert_eq!(plot_y_label(&f(&["x"]), &[None]), "x");
    }

    #[test]
    fn field_paths() {
        let p = parse_field("position[1]").expect("path");
        assert_eq!(p, vec![("position".to_owned(), vec![1])]);
        let p = parse_field("a.b[2][3]").expect("path");
        assert_eq!(p[1], ("b".to_owned(), vec![2, 3]));
        for bad in ["", "x[", "x[a]", "x]1[", ".x", "x[1]y"] {
            assert!(parse_field(bad).is_err(), "{bad:?} accepted");
        }
    }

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

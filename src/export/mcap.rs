//! LCM logs as MCAP files (`spine log export --mcap`, `spine log import`), with the `mcap`
//! crate: zstd chunks, chunk CRCs, and a summary section with chunk and message indexes,
//! so that the file seeks. See docs/mcap.md for the layout; in short:
//!
//! - **JSON export** (default): every LCM channel is an MCAP topic of the same name. A
//!   decodable event is a `json` message (the body of [`super::json::message_json`], the
//!   same as `spine log dump`'s) on a channel whose `jsonschema` schema is
//!   [`super::json::body_schema`], named by the LCM type (`spine.signed_t/<type>` for a
//!   signed one). An undecodable event keeps its bytes (message encoding `lcm`) on a
//!   channel of its own, metadata `undecodable = true`, `lcm_fingerprint`, `reason`; they
//!   are counted. A `<PREFIX>/JOINT_STATE` of a robot with a kinematic description
//!   ([`crate::frames`]) also gives `foxglove.FrameTransforms` on
//!   `<PREFIX>/FRAME_TRANSFORMS`, and its URDF goes in as an attachment `<PREFIX>.urdf`
//!   and once on `/robot_description` (`std_msgs/String`, as Foxglove's URDF layer reads it).
//! - **Raw export** (`--raw`): every event's bytes as they were (message encoding `lcm`),
//!   on a channel per (LCM channel, fingerprint) whose schema (encoding `lcm`) names the
//!   LCM type and fingerprint and holds the type's `.lcm` source. Nothing derived is added,
//!   so that [`import`] gives the original log back byte for byte.
//!
//! Both: the log time of a message is its LCM receive time (µs → ns), the sequence the
//! event's index in the log (mod 2³²), and the metadata record [`LOG_METADATA`] keeps what
//! MCAP fields cannot: event numbers that do not count up by one, receive times outside
//! MCAP's range (negative or past year 2554), and the log's damage.

use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};
use std::sync::Arc;

use mcap::records::{MessageHeader, Metadata};
use serde_json::{json, Value as Json};
use spine_lcmgen::json_schema::fingerprint_hex;
use spine_lcmgen::TypeDb;

use super::json::{body_schema, message_json, schema_name, Decoded};
use crate::eventlog::{LogEvent, LogWriter};
use crate::frames::{frame_transforms_schema, FrameModel, FRAME_TRANSFORMS_SCHEMA};
use crate::inspect::fingerprint;

/// The name of the metadata record that describes the export.
pub const LOG_METADATA: &str = "spine.lcm_log";
/// The `format` in [`LOG_METADATA`].
pub const FORMAT: &str = "spine-lcm-mcap/1";
/// Message and schema encoding of LCM bytes kept as they are.
pub const LCM_ENCODING: &str = "lcm";
/// The topic Foxglove's URDF layer reads a robot description from.
pub const ROBOT_DESCRIPTION_TOPIC: &str = "/robot_description";

/// What to export and how.
#[derive(Clone, Debug, Default)]
pub struct ExportOptions {
    /// Keep every payload byte for byte (see the module comment).
    pub raw: bool,
    /// Robots whose `<PREFIX>/JOINT_STATE` gives frame transforms, by channel prefix.
    pub robots: BTreeMap<String, FrameModel>,
    /// `(file name, text)` of the `.lcm` files the types came from (for raw schemas).
    pub lcm_sources: Vec<(String, String)>,
    /// The log's name, recorded in the metadata.
    pub source: String,
}

/// Counts of one LCM channel.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ChannelCount {
    /// Events exported.
    pub messages: u64,
    /// Of them, undecodable ones (kept as bytes).
    pub undecodable: u64,
}

/// What an export wrote.
#[derive(Clone, Debug, Default)]
pub struct ExportReport {
    /// Events exported (every event read).
    pub events: u64,
    /// Per LCM channel.
    pub channels: BTreeMap<String, ChannelCount>,
    /// Undecodable events, all channels.
    pub undecodable: u64,
    /// `foxglove.FrameTransforms` messages added.
    pub frame_messages: u64,
    /// Joint states that gave no transforms (wrong joints, non-finite positions).
    pub frame_errors: u64,
    /// The first such error.
    pub first_frame_error: Option<String>,
    /// Receive times outside MCAP's range (kept in the metadata; log time 0 or max).
    pub out_of_range_times: u64,
    /// MCAP channels written.
    pub mcap_channels: usize,
}

/// Errors of the export and import.
#[derive(Debug, thiserror::Error)]
pub enum McapExportError {
    /// From the MCAP library (not a `#[source]`: the message carries it).
    #[error("MCAP: {}", mcap_text(.0))]
    Mcap(mcap::McapError),
    /// Writing the output.
    #[error("{0}")]
    Io(std::io::Error),
    /// The input is not what it must be.
    #[error("{0}")]
    Invalid(String),
}

impl From<mcap::McapError> for McapExportError {
    fn from(e: mcap::McapError) -> Self {
        McapExportError::Mcap(e)
    }
}

impl From<std::io::Error> for McapExportError {
    fn from(e: std::io::Error) -> Self {
        McapExportError::Io(e)
    }
}

/// The MCAP library's error, said for a reader of spine's messages.
fn mcap_text(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::BadMagic => {
            "bad magic number: not an MCAP file, or one cut off before its end".into()
        }
        other => other.to_string(),
    }
}

type Result<T> = std::result::Result<T, McapExportError>;

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum ChanKind {
    Json(String),
    Lcm(Option<u64>),
    Undecodable(Option<u64>),
}

struct Robot {
    model: FrameModel,
    frames_channel: Option<u16>,
}

/// Writes one log's events into an MCAP file; [`Exporter::finish`] closes it.
pub struct Exporter<'a, W: Write + Seek> {
    w: mcap::Writer<W>,
    db: &'a TypeDb,
    opts: &'a ExportOptions,
    schemas: HashMap<(String, String), u16>,
    channels: HashMap<(String, ChanKind), u16>,
    robots: HashMap<String, Robot>,
    described: bool,
    index: u64,
    next_eventnum: i64,
    eventnum_jumps: Vec<(u64, i64)>,
    utime_exceptions: Vec<(u64, i64)>,
    report: ExportReport,
}

/// Receive time µs → MCAP ns; `None` when it does not fit (negative, or past 2554).
pub fn utime_to_ns(utime: i64) -> Option<u64> {
    u64::try_from(utime).ok()?.checked_mul(1000)
}

impl<'a, W: Write + Seek> Exporter<'a, W> {
    /// Starts an MCAP file on `out`.
    pub fn new(out: W, db: &'a TypeDb, opts: &'a ExportOptions) -> Result<Self> {
        let w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(format!("spine {}", env!("CARGO_PKG_VERSION")))
            .create(out)?;
        let robots = opts
            .robots
            .iter()
            .map(|(p, m)| {
                (
                    p.clone(),
                    Robot {
                        model: m.clone(),
                        frames_channel: None,
                    },
                )
            })
            .collect();
        Ok(Exporter {
            w,
            db,
            opts,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            robots,
            described: false,
            index: 0,
            next_eventnum: 0,
            eventnum_jumps: Vec::new(),
            utime_exceptions: Vec::new(),
            report: ExportReport::default(),
        })
    }

    fn schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16> {
        let key = (name.to_owned(), encoding.to_owned());
        if let Some(&id) = self.schemas.get(&key) {
            return Ok(id);
        }
        let id = self.w.add_schema(name, encoding, data)?;
        self.schemas.insert(key, id);
        Ok(id)
    }

    /// The raw (`lcm`) schema of a fingerprint: the type's name and `.lcm` source.
    fn lcm_schema(&mut self, fp: Option<u64>) -> Result<u16> {
        let (name, text) = match fp.and_then(|f| self.db.by_fingerprint(f)) {
            Some(s) => {
                let src = self
                    .opts
                    .lcm_sources
                    .iter()
                    .find(|(f, _)| *f == s.file)
                    .map_or("", |(_, t)| t.as_str());
                (
                    s.full_name(),
                    format!(
                        "// LCM type {}, fingerprint {}, from {}\n{src}",
                        s.full_name(),
                        fingerprint_hex(s.fingerprint),
                        s.file
                    ),
                )
            }
            None => match fp {
                Some(f) => (
                    format!("lcm.unknown_{}", fingerprint_hex(f)),
                    format!("// unknown LCM type, fingerprint {}\n", fingerprint_hex(f)),
                ),
                None => (
                    "lcm.no_fingerprint".to_owned(),
                    "// events shorter than an LCM fingerprint (8 bytes)\n".to_owned(),
                ),
            },
        };
        self.schema(&name, LCM_ENCODING, text.as_bytes())
    }

    fn channel(
        &mut self,
        topic: &str,
        kind: ChanKind,
        schema: u16,
        encoding: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<u16> {
        let key = (topic.to_owned(), kind);
        if let Some(&id) = self.channels.get(&key) {
            return Ok(id);
        }
        let id = self.w.add_channel(schema, topic, encoding, &metadata)?;
        self.channels.insert(key, id);
        Ok(id)
    }

    /// Adds one event of the log.
    pub fn event(&mut self, ev: &LogEvent) -> Result<()> {
        if ev.eventnum != self.next_eventnum {
            self.eventnum_jumps.push((self.index, ev.eventnum));
        }
        self.next_eventnum = ev.eventnum.wrapping_add(1);
        let log_ns = match utime_to_ns(ev.utime) {
            Some(ns) => ns,
            None => {
                self.utime_exceptions.push((self.index, ev.utime));
                self.report.out_of_range_times += 1;
                if ev.utime < 0 {
                    0
                } else {
                    u64::MAX
                }
            }
        };
        let sequence = self.index as u32;
        let header = |channel_id| MessageHeader {
            channel_id,
            sequence,
            log_time: log_ns,
            publish_time: log_ns,
        };
        let mut undecodable = false;
        if self.opts.raw {
            let fp = fingerprint(&ev.data);
            let schema = self.lcm_schema(fp)?;
            let meta = lcm_metadata(self.db, fp);
            let id = self.channel(&ev.channel, ChanKind::Lcm(fp), schema, LCM_ENCODING, meta)?;
            self.w.write_to_known_channel(&header(id), &ev.data)?;
        } else {
            match message_json(self.db, &ev.data) {
                Ok(d) => {
                    let id = self.json_channel(&ev.channel, &d)?;
                    let body = serde_json::to_vec(&d.body)
                        .map_err(|e| McapExportError::Invalid(format!("JSON: {e}")))?;
                    self.w.write_to_known_channel(&header(id), &body)?;
                    self.frames(&ev.channel, &d, log_ns)?;
                }
                Err(u) => {
                    undecodable = true;
                    let schema = self.lcm_schema(u.fingerprint)?;
                    let mut meta = lcm_metadata(self.db, u.fingerprint);
                    meta.insert("undecodable".into(), "true".into());
                    meta.insert("reason".into(), u.reason);
                    let kind = ChanKind::Undecodable(u.fingerprint);
                    let id = self.channel(&ev.channel, kind, schema, LCM_ENCODING, meta)?;
                    self.w.write_to_known_channel(&header(id), &ev.data)?;
                }
            }
        }
        let count = self.report.channels.entry(ev.channel.clone()).or_default();
        count.messages += 1;
        if undecodable {
            count.undecodable += 1;
            self.report.undecodable += 1;
        }
        self.index += 1;
        self.report.events += 1;
        Ok(())
    }

    fn json_channel(&mut self, topic: &str, d: &Decoded) -> Result<u16> {
        let name = schema_name(&d.type_name, d.signed);
        let kind = ChanKind::Json(name.clone());
        if let Some(&id) = self.channels.get(&(topic.to_owned(), kind.clone())) {
            return Ok(id);
        }
        let sch = body_schema(self.db, &d.type_name, d.signed)
            .map_err(|e| McapExportError::Invalid(e.to_string()))?;
        let schema = self.schema(&name, "jsonschema", sch.to_string().as_bytes())?;
        let mut meta = lcm_metadata(self.db, self.db.fingerprint(&d.type_name));
        meta.insert("signed".into(), d.signed.to_string());
        self.channel(topic, kind, schema, "json", meta)
    }

    /// `foxglove.FrameTransforms` (and once the URDF) for a robot's joint state.
    fn frames(&mut self, channel: &str, d: &Decoded, log_ns: u64) -> Result<()> {
        let Some(prefix) = channel.strip_suffix("/JOINT_STATE") else {
            return Ok(());
        };
        if d.type_name != "spine.joint_state_t" || !self.robots.contains_key(prefix) {
            return Ok(());
        }
        let Some(robot) = self.robots.get(prefix) else {
            return Ok(());
        };
        let t = match robot.model.transforms_for_body(&d.body, log_ns) {
            Ok(t) => t,
            Err(e) => {
                self.report.frame_errors += 1;
                self.report
                    .first_frame_error
                    .get_or_insert_with(|| format!("{channel}: {e}"));
                return Ok(());
            }
        };
        let id = match robot.frames_channel {
            Some(id) => id,
            None => self.start_robot(prefix, log_ns)?,
        };
        let body = t.to_json().to_string();
        let header = MessageHeader {
            channel_id: id,
            sequence: self.report.frame_messages as u32,
            log_time: log_ns,
            publish_time: log_ns,
        };
        self.w.write_to_known_channel(&header, body.as_bytes())?;
        self.report.frame_messages += 1;
        Ok(())
    }

    /// The robot's frames channel, URDF attachment and (for the first robot)
    /// `/robot_description`.
    fn start_robot(&mut self, prefix: &str, log_ns: u64) -> Result<u16> {
        let urdf = match self.robots.get(prefix) {
            Some(r) => r.model.urdf().to_owned(),
            None => return Err(McapExportError::Invalid(format!("no robot {prefix}"))),
        };
        let schema = self.schema(
            FRAME_TRANSFORMS_SCHEMA,
            "jsonschema",
            frame_transforms_schema().to_string().as_bytes(),
        )?;
        let meta = BTreeMap::from([("derived_from".to_owned(), format!("{prefix}/JOINT_STATE"))]);
        let topic = format!("{prefix}/FRAME_TRANSFORMS");
        let id = self.channel(&topic, ChanKind::Json(topic.clone()), schema, "json", meta)?;
        if let Some(r) = self.robots.get_mut(prefix) {
            r.frames_channel = Some(id);
        }
        self.w.attach(&mcap::Attachment {
            log_time: log_ns,
            create_time: log_ns,
            name: format!("{prefix}.urdf"),
            media_type: "application/xml".into(),
            data: std::borrow::Cow::Borrowed(urdf.as_bytes()),
        })?;
        if !self.described {
            self.described = true;
            let s = json!({
                "$schema": spine_lcmgen::json_schema::DRAFT_2020_12,
                "title": "std_msgs/String",
                "type": "object",
                "properties": { "data": { "type": "string", "description": "URDF" } },
                "required": ["data"],
            });
            let schema = self.schema("std_msgs/String", "jsonschema", s.to_string().as_bytes())?;
            let meta = BTreeMap::from([("robot".to_owned(), prefix.to_owned())]);
            let kind = ChanKind::Json(ROBOT_DESCRIPTION_TOPIC.into());
            let rd = self.channel(ROBOT_DESCRIPTION_TOPIC, kind, schema, "json", meta)?;
            let body = json!({ "data": urdf }).to_string();
            let header = MessageHeader {
                channel_id: rd,
                sequence: 0,
                log_time: log_ns,
                publish_time: log_ns,
            };
            self.w.write_to_known_channel(&header, body.as_bytes())?;
        }
        Ok(id)
    }

    /// Writes the metadata and the summary; returns the counts.
    pub fn finish(mut self, damage: &[String]) -> Result<ExportReport> {
        let pairs = |v: &[(u64, i64)]| {
            Json::from(v.iter().map(|&(i, x)| json!([i, x])).collect::<Vec<_>>())
        };
        let meta = BTreeMap::from([
            ("format".to_owned(), FORMAT.to_owned()),
            (
                "mode".to_owned(),
                if self.opts.raw { "raw" } else { "json" }.to_owned(),
            ),
            ("source".to_owned(), self.opts.source.clone()),
            ("events".to_owned(), self.report.events.to_string()),
            (
                "eventnum_jumps".to_owned(),
                pairs(&self.eventnum_jumps).to_string(),
            ),
            (
                "utime_exceptions".to_owned(),
                pairs(&self.utime_exceptions).to_string(),
            ),
            ("damage".to_owned(), Json::from(damage.to_vec()).to_string()),
            (
                "undecodable".to_owned(),
                self.report.undecodable.to_string(),
            ),
        ]);
        self.w.write_metadata(&Metadata {
            name: LOG_METADATA.into(),
            metadata: meta,
        })?;
        self.w.finish()?;
        self.report.mcap_channels = self.channels.len();
        Ok(self.report)
    }
}

/// Channel metadata naming the LCM type of a fingerprint.
fn lcm_metadata(db: &TypeDb, fp: Option<u64>) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    match fp {
        Some(f) => {
            m.insert("lcm_fingerprint".into(), fingerprint_hex(f));
            let t = db
                .by_fingerprint(f)
                .map_or("unknown".into(), |s| s.full_name());
            m.insert("lcm_type".into(), t);
        }
        None => {
            m.insert("lcm_fingerprint".into(), "none".into());
        }
    }
    m
}

/// What an import wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ImportReport {
    /// Events written.
    pub events: u64,
    /// The damage the exported log had (recorded at export).
    pub damage: Vec<String>,
}

fn invalid<T>(msg: impl Into<String>) -> Result<T> {
    Err(McapExportError::Invalid(msg.into()))
}

/// `[[index, value], …]` of the metadata.
fn parse_pairs(meta: &BTreeMap<String, String>, key: &str) -> Result<HashMap<u64, i64>> {
    let text = meta.get(key).map_or("[]", String::as_str);
    let v: Vec<(u64, i64)> = serde_json::from_str(text)
        .or_else(|e| invalid(format!("metadata {LOG_METADATA}.{key}: {e}")))?;
    Ok(v.into_iter().collect())
}

/// The [`LOG_METADATA`] record of an MCAP file, `None` when it has none.
pub fn log_metadata(mcap_bytes: &[u8]) -> Result<Option<BTreeMap<String, String>>> {
    let summary = mcap::Summary::read(mcap_bytes)?.ok_or_else(|| {
        McapExportError::Invalid("no summary section (a cut-off or still-open MCAP file?)".into())
    })?;
    match summary
        .metadata_indexes
        .iter()
        .find(|i| i.name == LOG_METADATA)
    {
        Some(idx) => Ok(Some(mcap::read::metadata(mcap_bytes, idx)?.metadata)),
        None => Ok(None),
    }
}

/// Converts a `--raw` export back to an lcm-logger log, byte for byte as the original
/// (chunk CRCs are checked). Anything else is refused with the reason.
pub fn import<W: Write>(mcap_bytes: &[u8], out: &mut LogWriter<W>) -> Result<ImportReport> {
    let Some(meta) = log_metadata(mcap_bytes)? else {
        return invalid(format!(
            "no `{LOG_METADATA}` metadata: not an MCAP file made by `spine log export --mcap --raw`"
        ));
    };
    if meta.get("format").map(String::as_str) != Some(FORMAT) {
        return invalid(format!(
            "format {:?}, this spine reads {FORMAT:?}",
            meta.get("format")
        ));
    }
    if meta.get("mode").map(String::as_str) != Some("raw") {
        return invalid(
            "exported as JSON (without --raw): JSON cannot give the LCM bytes back; \
             export with `spine log export --mcap OUT.mcap LOG --raw`",
        );
    }
    let events: u64 = meta
        .get("events")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| McapExportError::Invalid(format!("{LOG_METADATA}.events missing")))?;
    let jumps = parse_pairs(&meta, "eventnum_jumps")?;
    let utimes = parse_pairs(&meta, "utime_exceptions")?;
    let damage: Vec<String> = meta
        .get("damage")
        .and_then(|d| serde_json::from_str(d).ok())
        .unwrap_or_default();
    let opts = mcap::read::Options::ValidateChunkCrcs;
    let mut next_eventnum = 0i64;
    let mut i = 0u64;
    for m in mcap::MessageStream::new_with_options(mcap_bytes, opts.into())? {
        let m = m?;
        let ch: &Arc<mcap::Channel> = &m.channel;
        if ch.message_encoding != LCM_ENCODING {
            return invalid(format!(
                "message {i} on {}: encoding {:?}, not raw LCM bytes",
                ch.topic, ch.message_encoding
            ));
        }
        if m.sequence != i as u32 {
            return invalid(format!(
                "message {i} on {} has sequence {}: messages out of log order",
                ch.topic, m.sequence
            ));
        }
        let eventnum = jumps.get(&i).copied().unwrap_or(next_eventnum);
        let utime = match utimes.get(&i) {
            Some(&u) => u,
            None if m.log_time % 1000 == 0 => (m.log_time / 1000) as i64,
            None => {
                return invalid(format!(
                    "message {i}: log time {} ns is not a whole µs",
                    m.log_time
                ))
            }
        };
        out.write_event_numbered(eventnum, utime, &ch.topic, &m.data)
            .map_err(|e| McapExportError::Invalid(format!("message {i} on {}: {e}", ch.topic)))?;
        next_eventnum = eventnum.wrapping_add(1);
        i += 1;
    }
    if i != events {
        return invalid(format!(
            "{i} messages, but the export recorded {events} events"
        ));
    }
    out.flush()?;
    Ok(ImportReport { events, damage })
}

//! Looking inside logged or live messages without compiling their types: spine's own
//! `.lcm` sources (built in) plus any `--types FILE.lcm` make a [`TypeDb`], a message is
//! identified by its 8-byte fingerprint and decoded with lcmgen's runtime codec, and a
//! `spine.signed_t` envelope is opened (its metadata shown, **not verified**) to decode
//! the message inside. Shared by `spine log` and `spine spy`.

use anyhow::Context;
use serde_json::Value as Json;
use spine_lcmgen::dynamic::{self, Value};
use spine_lcmgen::TypeDb;
use std::path::PathBuf;

use crate::auth::signed_t;
use crate::msg::Message;

/// spine's types plus the given `.lcm` files.
pub fn type_db(extra: &[PathBuf]) -> anyhow::Result<TypeDb> {
    let mut texts: Vec<(String, String)> = crate::msg::LCM_SOURCES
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
    TypeDb::from_sources(&refs).map_err(anyhow::Error::from)
}

/// The 8-byte big-endian type fingerprint an LCM message starts with; `None` when
/// `data` is shorter.
pub fn fingerprint(data: &[u8]) -> Option<u64> {
    let b: [u8; 8] = data.get(..8)?.try_into().ok()?;
    Some(u64::from_be_bytes(b))
}

/// Decodes one message: (type name, value), or the reason it could not be.
pub fn decode(db: &TypeDb, data: &[u8]) -> Result<(String, Value), String> {
    let fp = fingerprint(data)
        .ok_or_else(|| format!("{} bytes: too short for a fingerprint", data.len()))?;
    let candidates = db.all_by_fingerprint(fp);
    if candidates.is_empty() && fp == crate::msg::PRE_INPUTS_COMMAND_FINGERPRINT {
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
    /// The source id the sender claims.
    pub source_id: i64,
    /// The sender's sequence number for this channel.
    pub seq: i64,
    /// The sender's stamp, µs since the UNIX epoch.
    pub utime: i64,
    /// Which key made the MAC, as the key file names it.
    pub key_id: String,
    /// The type fingerprint the envelope announces for its payload.
    pub payload_fingerprint: u64,
}

impl Envelope {
    /// `(name, value)` pairs for JSON and CSV, `verified` (always false) last.
    pub fn fields(&self) -> Vec<(&'static str, Json)> {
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
    /// The `signed_t` envelope around the message, when there is one.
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

/// The names of the types with fingerprint `fp` (several if the files define it twice).
pub fn type_names(db: &TypeDb, fp: u64) -> String {
    let names: Vec<String> = db
        .all_by_fingerprint(fp)
        .iter()
        .map(|s| s.full_name())
        .collect();
    if names.is_empty() && fp == crate::msg::PRE_INPUTS_COMMAND_FINGERPRINT {
        format!("spine.motor_command_t of an older spine, before commands named their inputs ({fp:#018x})")
    } else if names.is_empty() {
        format!("unknown ({fp:#018x})")
    } else {
        names.join(" | ")
    }
}

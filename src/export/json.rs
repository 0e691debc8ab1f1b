//! The one JSON form of an LCM message, for every tool that shows messages outside LCM:
//! `spine log dump` ([`event_json`]), `spine log export --mcap` and the Foxglove bridge
//! ([`message_json`], whose body [`body_schema`] describes). They cannot drift apart:
//! all of them are made here from [`crate::inspect::unwrap_decode`].
//!
//! **The body** of a message (what an MCAP message or a bridge frame holds) is the decoded
//! message as [`Value::to_json`](spine_lcmgen::dynamic::Value::to_json) renders it, which
//! is `spine log dump`'s `data` field. A message that came in a `spine.signed_t` envelope
//! also carries, under the key [`envelope_key`] (`"envelope"`), dump's `envelope` object:
//! `{"type": "spine.signed_t", "source_id", "seq", "utime", "key_id",
//! "payload_fingerprint", "verified": false}`: **not verified**, these tools hold no keys.
//! So for every decodable event, body = dump's `data` plus, when signed, `envelope` =
//! dump's `envelope`; dump's `eventnum`, `utime` (receive time) and `channel` are the MCAP
//! message's own fields (sequence, log time, topic), and dump's `type` is the schema name.

use serde_json::{json, Map, Value as Json};
use spine_lcmgen::json_schema::{json_schema, JsonSchemaError, DRAFT_2020_12};
use spine_lcmgen::TypeDb;

use crate::auth::signed_t;
use crate::eventlog::LogEvent;
use crate::inspect::{fingerprint, unwrap_decode, Envelope};
use crate::msg::Message;

/// A message decoded to its JSON body.
#[derive(Clone, Debug, PartialEq)]
pub struct Decoded {
    /// The LCM type of the message (inside the envelope when signed), `package.name`.
    pub type_name: String,
    /// Whether it came in a `spine.signed_t` envelope (then the body has the envelope).
    pub signed: bool,
    /// The body; see the module comment.
    pub body: Json,
}

/// A message that could not be decoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Undecodable {
    /// The fingerprint the bytes start with (`None`: shorter than 8 bytes).
    pub fingerprint: Option<u64>,
    /// Why it could not be decoded (as `spine log dump`'s note gives it).
    pub reason: String,
}

/// The key of the envelope in a signed message's body: `"envelope"`, or `"lcm_envelope"`
/// for a type that has a member named `envelope` itself.
pub fn envelope_key(db: &TypeDb, type_name: &str) -> &'static str {
    match db.get(type_name) {
        Some(s) if s.member("envelope").is_some() => "lcm_envelope",
        _ => "envelope",
    }
}

/// dump's `envelope` object: the envelope's fields, `type` first, `verified: false`.
pub fn envelope_json(env: &Envelope) -> Json {
    let mut e = Map::new();
    e.insert("type".into(), Json::String(signed_t::TYPE_NAME.to_owned()));
    e.extend(env.fields().into_iter().map(|(k, v)| (k.to_owned(), v)));
    Json::Object(e)
}

/// Decodes one LCM message (a `signed_t` is opened, unverified) to its JSON body.
pub fn message_json(db: &TypeDb, data: &[u8]) -> Result<Decoded, Undecodable> {
    let u = unwrap_decode(db, data);
    match u.decoded {
        Ok((type_name, v)) => {
            let mut body = v.to_json();
            if let (Some(env), Json::Object(o)) = (&u.envelope, &mut body) {
                o.insert(envelope_key(db, &type_name).to_owned(), envelope_json(env));
            }
            Ok(Decoded {
                signed: u.envelope.is_some(),
                type_name,
                body,
            })
        }
        Err(reason) => Err(Undecodable {
            fingerprint: fingerprint(data),
            reason,
        }),
    }
}

/// One event as `spine log dump` prints it (a JSON line): `eventnum`, `utime` (receive
/// time), `channel`, `envelope` when signed, and `type` + `data`, or for an undecodable
/// event `type: null`, `hex` (of the payload when the envelope opened) and `note`.
pub fn event_json(db: &TypeDb, ev: &LogEvent) -> Json {
    let mut m = Map::new();
    m.insert("eventnum".into(), Json::from(ev.eventnum));
    m.insert("utime".into(), Json::from(ev.utime));
    m.insert("channel".into(), Json::String(ev.channel.clone()));
    let u = unwrap_decode(db, &ev.data);
    if let Some(env) = &u.envelope {
        m.insert("envelope".into(), envelope_json(env));
    }
    match u.decoded {
        Ok((t, v)) => {
            m.insert("type".into(), Json::String(t));
            m.insert("data".into(), v.to_json());
        }
        Err(why) => {
            m.insert("type".into(), Json::Null);
            m.insert("hex".into(), Json::String(crate::auth::keys::hex(&u.bytes)));
            m.insert("note".into(), Json::String(format!("undecodable: {why}")));
        }
    }
    Json::Object(m)
}

/// The name of a body's schema: the type's full name, or for a signed one
/// `spine.signed_t/<type>`.
pub fn schema_name(type_name: &str, signed: bool) -> String {
    if signed {
        format!("{}/{type_name}", signed_t::TYPE_NAME)
    } else {
        type_name.to_owned()
    }
}

/// The JSON Schema of the `envelope` object of a signed body.
pub fn envelope_schema() -> Json {
    let int64 = json!({ "type": "integer", "minimum": i64::MIN, "maximum": i64::MAX });
    json!({
        "type": "object",
        "description": "The spine.signed_t envelope the message came in: what it claims, NOT verified (the exporting tool holds no keys).",
        "properties": {
            "type": { "const": signed_t::TYPE_NAME },
            "source_id": int64.clone(),
            "seq": int64.clone(),
            "utime": { "type": "integer", "minimum": i64::MIN, "maximum": i64::MAX, "description": "the sender's stamp, microseconds since the UNIX epoch" },
            "key_id": { "type": "string" },
            "payload_fingerprint": { "type": "string", "pattern": "^0x[0-9a-f]{16}$" },
            "verified": { "const": false },
        },
        "required": ["type", "source_id", "seq", "utime", "key_id", "payload_fingerprint", "verified"],
        "additionalProperties": false,
    })
}

/// The JSON Schema (draft 2020-12) of the body of a message of `type_name`, signed or
/// not: the type's schema ([`json_schema`]), with the envelope property when signed.
pub fn body_schema(db: &TypeDb, type_name: &str, signed: bool) -> Result<Json, JsonSchemaError> {
    let mut s = json_schema(db, type_name)?;
    if !signed {
        return Ok(s);
    }
    let key = envelope_key(db, type_name);
    if let Json::Object(o) = &mut s {
        o.insert("$schema".into(), Json::String(DRAFT_2020_12.into()));
        o.insert("title".into(), Json::String(schema_name(type_name, true)));
        if let Some(Json::Object(p)) = o.get_mut("properties") {
            p.insert(key.to_owned(), envelope_schema());
        }
        if let Some(Json::Array(r)) = o.get_mut("required") {
            r.push(Json::String(key.to_owned()));
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inspect::type_db;
    use crate::msg::joint_state_t;

    fn state() -> joint_state_t {
        joint_state_t {
            num_joints: 1,
            names: vec!["q1".into()],
            position: vec![f64::NAN],
            velocity: vec![1.0],
            acceleration: vec![0.0],
            effort: vec![f64::INFINITY],
            status: vec![0],
            ..Default::default()
        }
    }

    #[test]
    fn body_is_dumps_data() {
        let db = type_db(&[]).expect("db");
        let bytes = state().encode().expect("encode");
        let d = message_json(&db, &bytes).expect("decodes");
        assert_eq!(d.type_name, "spine.joint_state_t");
        assert!(!d.signed);
        let ev = LogEvent {
            eventnum: 3,
            utime: 7,
            channel: "ARM2/JOINT_STATE".into(),
            data: bytes,
        };
        let dump = event_json(&db, &ev);
        assert_eq!(dump["data"], d.body);
        assert_eq!(dump["type"], "spine.joint_state_t");
        assert_eq!(d.body["position"][0], "NaN");
        assert_eq!(d.body["effort"][0], "inf");
    }

    #[test]
    fn undecodable_keeps_the_fingerprint() {
        let db = type_db(&[]).expect("db");
        let e = message_json(&db, &[1, 2, 3, 4, 5, 6, 7, 8, 9]).expect_err("unknown");
        assert_eq!(e.fingerprint, Some(0x0102_0304_0506_0708));
        assert!(e.reason.contains("no known type"), "{}", e.reason);
        let e = message_json(&db, &[]).expect_err("empty");
        assert_eq!(e.fingerprint, None);
    }

    #[test]
    fn signed_schema_has_the_envelope() {
        let db = type_db(&[]).expect("db");
        let s = body_schema(&db, "spine.joint_state_t", true).expect("schema");
        assert_eq!(s["title"], "spine.signed_t/spine.joint_state_t");
        assert_eq!(
            s["properties"]["envelope"]["properties"]["verified"]["const"],
            false
        );
        assert!(s["required"]
            .as_array()
            .is_some_and(|r| r.contains(&Json::from("envelope"))));
        let u = body_schema(&db, "spine.joint_state_t", false).expect("schema");
        assert!(u["properties"].get("envelope").is_none());
    }
}

//! Client publishing (Foxglove's Publish and Teleop panels): a client's JSON message
//! becomes an LCM message only through the signed-channel rules every other publisher
//! follows. The bridge signs with the key of its own role (`--sign-as`, default
//! `operator`); without keys nothing a client sends reaches the bus, and the receivers'
//! policy still decides whether that role may command that channel.

use spine_lcmgen::{dynamic, TypeDb};

use super::core::channel_of;
use super::server::ClientMessage;
use crate::auth::Signer;
use crate::lcm::Publisher;
use crate::msg::Message;
use crate::timing::now_utime;

/// The LCM channel and encoded message (unsigned) of a client's JSON message, or why it
/// is refused.
pub fn to_lcm(db: &TypeDb, m: &ClientMessage) -> Result<(String, Vec<u8>), String> {
    if m.encoding != "json" {
        return Err(format!(
            "{}: encoding {:?} is not taken; publish JSON",
            m.topic, m.encoding
        ));
    }
    let channel = channel_of(&m.topic).ok_or_else(|| {
        format!(
            "topic {:?} is not an LCM channel (it must be /CHANNEL, e.g. /BALANCER/SETPOINT)",
            m.topic
        )
    })?;
    if db.get(&m.schema_name).is_none() {
        return Err(format!(
            "{}: schema {:?} is no LCM type the bridge knows (e.g. spine.setpoint_t)",
            m.topic, m.schema_name
        ));
    }
    let json: serde_json::Value = serde_json::from_slice(&m.payload)
        .map_err(|e| format!("{}: the message is not JSON: {e}", m.topic))?;
    let value = dynamic::from_json(db, &m.schema_name, &json)
        .map_err(|e| format!("{}: not a {}: {e}", m.topic, m.schema_name))?;
    let bytes = dynamic::encode(db, &m.schema_name, &value)
        .map_err(|e| format!("{}: encoding {}: {e}", m.topic, m.schema_name))?;
    Ok((channel.to_owned(), bytes))
}

/// Signs a client's message with the bridge's key and publishes it on LCM; the error
/// says why it was refused.
pub fn forward(
    db: &TypeDb,
    signer: &mut Signer,
    publisher: &Publisher,
    m: &ClientMessage,
) -> Result<String, String> {
    let (channel, payload) = to_lcm(db, m)?;
    let env = signer
        .sign(&channel, now_utime(), &payload)
        .map_err(|e| format!("{}: signing: {e}", m.topic))?;
    let bytes = env
        .encode()
        .map_err(|e| format!("{}: encoding the envelope: {e}", m.topic))?;
    publisher
        .publish_raw(&channel, &bytes)
        .map_err(|e| format!("{}: publishing: {e}", m.topic))?;
    Ok(channel)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(topic: &str, encoding: &str, schema: &str, body: &str) -> ClientMessage {
        ClientMessage {
            client: None,
            topic: topic.into(),
            encoding: encoding.into(),
            schema_name: schema.into(),
            payload: body.as_bytes().to_vec(),
        }
    }

    #[test]
    fn json_of_a_known_type_becomes_its_lcm_encoding() {
        let db = crate::inspect::type_db(&[]).expect("types");
        let sp = crate::msg::setpoint_t {
            seq: 4,
            num_joints: 1,
            names: vec!["x".into()],
            // a double serde_json's default parser reads one ulp off (float_roundtrip fixes it)
            q: vec![0.010810760194234199],
            qd: vec![0.0],
            qdd: vec![0.0],
            ..Default::default()
        };
        let bytes = crate::msg::Message::encode(&sp).expect("encode");
        let (_, v) = crate::inspect::decode(&db, &bytes).expect("decode");
        let body = v.to_json().to_string();
        let (ch, out) = to_lcm(
            &db,
            &msg("/BALANCER/SETPOINT", "json", "spine.setpoint_t", &body),
        )
        .expect("ok");
        assert_eq!((ch.as_str(), out), ("BALANCER/SETPOINT", bytes));
    }

    #[test]
    fn bad_client_messages_are_refused_with_the_reason() {
        let db = crate::inspect::type_db(&[]).expect("types");
        let cases = [
            (
                msg("/A/SETPOINT", "cbor", "spine.setpoint_t", "{}"),
                "encoding",
            ),
            (
                msg("SETPOINT", "json", "spine.setpoint_t", "{}"),
                "not an LCM channel",
            ),
            (msg("/A/SETPOINT", "json", "nope_t", "{}"), "no LCM type"),
            (
                msg("/A/SETPOINT", "json", "spine.setpoint_t", "{not json"),
                "not JSON",
            ),
            (
                msg("/A/SETPOINT", "json", "spine.setpoint_t", "{\"seq\":1}"),
                "not a spine.setpoint_t",
            ),
        ];
        for (m, want) in cases {
            let e = to_lcm(&db, &m).expect_err(want);
            assert!(e.contains(want), "{e}");
        }
    }
}

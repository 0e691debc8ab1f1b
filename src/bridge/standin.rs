//! STAND-IN, to be replaced by the shared functions of the MCAP export (JSON body,
//! JSON Schema, frame transforms): the only place the bridge turns an LCM message into
//! the JSON it publishes, so that the swap touches this file alone.

use serde_json::Value as Json;
use spine_lcmgen::TypeDb;

/// A message decoded to its JSON body (stand-in of `export::json::Decoded`).
pub struct Decoded {
    /// The LCM type of the message (inside the envelope when signed).
    pub type_name: String,
    /// Whether it came in a `spine.signed_t` envelope.
    pub signed: bool,
    /// The body.
    pub body: Json,
}

/// Decodes one LCM message to its JSON body (stand-in of `export::json::message_json`).
pub fn message_json(db: &TypeDb, data: &[u8]) -> Result<Decoded, String> {
    let u = crate::inspect::unwrap_decode(db, data);
    let (type_name, v) = u.decoded?;
    Ok(Decoded {
        type_name,
        signed: u.envelope.is_some(),
        body: v.to_json(),
    })
}

/// The schema name of a body (stand-in of `export::json::schema_name`).
pub fn schema_name(type_name: &str, signed: bool) -> String {
    if signed {
        format!("spine.signed_t/{type_name}")
    } else {
        type_name.to_owned()
    }
}

/// JSON Schema of a body (stand-in of `export::json::body_schema`: any object).
pub fn body_schema(_db: &TypeDb, type_name: &str, _signed: bool) -> Result<Json, String> {
    Ok(serde_json::json!({ "title": type_name, "type": "object" }))
}

/// The joint-state-driven frames of a robot (stand-in: none).
pub struct Frames;

impl Frames {
    /// The frames of `robot` (stand-in: none known).
    pub fn for_robot(_robot: &str) -> Option<Frames> {
        None
    }
    /// The URDF text for the 3D panel.
    pub fn urdf(&self) -> &str {
        ""
    }
    /// `foxglove.FrameTransforms` JSON of the joint state body `joint_state`.
    pub fn transforms(&self, _joint_state: &Json) -> Option<Json> {
        None
    }
    /// JSON Schema of `foxglove.FrameTransforms`.
    pub fn schema() -> Json {
        serde_json::json!({ "type": "object" })
    }
}

//! JSON Schema (draft 2020-12) of an LCM type, describing exactly the JSON that the runtime
//! codec's [`Value::to_json`](crate::dynamic::Value::to_json) makes of a message of that
//! type, so that an export (MCAP) or a live bridge can announce what it sends.
//!
//! How each LCM type appears in that JSON, and so in the schema:
//!
//! | LCM | JSON | schema |
//! |---|---|---|
//! | `int8_t` … `int64_t` | number (an integer; int64 exact, as serde_json writes it) | `integer` with the type's `minimum`/`maximum` |
//! | `byte` | number 0–255 (a `byte[]` is an array of numbers, not a string) | `integer`, 0–255 |
//! | `boolean` | `true`/`false` | `boolean` |
//! | `float`, `double` | number; NaN, +∞, −∞ as the strings `"NaN"`, `"inf"`, `"-inf"` (JSON has no such numbers) | `"type": ["number", "string"]` with a `pattern` that only strings must match |
//! | `string` | string | `string` |
//! | `T x[N]` | array of N | `array`, `minItems` = `maxItems` = N |
//! | `T x[n]` (variable) | array of `n` (the member named `n`) | `array`, `x-lcm-length: "n"` |
//! | struct | object with every member (no others) | `object`, all `required`, `additionalProperties: false` |
//!
//! Nested structs are inlined (what viewers such as Foxglove read best), except a type that
//! contains itself (through a variable array), which goes to `$defs` and is referenced with
//! `$ref`. Constants are not members: they are listed in `x-lcm-constants` (type, value as
//! written, comment). Each member's `.lcm` comment (where the unit is given) becomes its
//! `description`; the type's own comment the schema's. `title` is the LCM full name,
//! `x-lcm-fingerprint` the 8-byte fingerprint as `0x…` hex.

use serde_json::{json, Map, Value as Json};

use crate::schema::{ConstValue, Dim, Member, MemberType, Prim, StructDef, TypeDb};

/// The `$schema` URI of the schemas made here.
pub const DRAFT_2020_12: &str = "https://json-schema.org/draft/2020-12/schema";

/// The pattern a string in a `float`/`double` member matches: the non-finite values.
pub const NON_FINITE_PATTERN: &str = "^(NaN|inf|-inf)$";

/// Why no schema could be made.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum JsonSchemaError {
    /// No type of that full name (`package.name`) is in the database.
    #[error("unknown LCM type `{0}`")]
    UnknownType(String),
}

/// The JSON Schema of LCM type `type_name` (full name, `package.name`); see the module
/// comment for the mapping.
pub fn json_schema(db: &TypeDb, type_name: &str) -> Result<Json, JsonSchemaError> {
    let s = db
        .get(type_name)
        .ok_or_else(|| JsonSchemaError::UnknownType(type_name.to_owned()))?;
    let mut defs = Map::new();
    let mut out = match struct_schema(db, s, &mut defs)? {
        Json::Object(m) => m,
        _ => Map::new(),
    };
    let mut head = Map::new();
    head.insert("$schema".into(), Json::String(DRAFT_2020_12.into()));
    head.insert("title".into(), Json::String(s.full_name()));
    head.append(&mut out);
    if !defs.is_empty() {
        head.insert("$defs".into(), Json::Object(defs));
    }
    Ok(Json::Object(head))
}

/// `0x` and 16 hex digits: how a fingerprint is written in schemas and metadata.
pub fn fingerprint_hex(fp: u64) -> String {
    format!("{fp:#018x}")
}

/// The object schema of one struct (without `$schema`/`title` of the root).
fn struct_schema(
    db: &TypeDb,
    s: &StructDef,
    defs: &mut Map<String, Json>,
) -> Result<Json, JsonSchemaError> {
    let mut props = Map::new();
    for m in &s.members {
        props.insert(m.name.clone(), member_schema(db, s, m, defs)?);
    }
    let mut o = Map::new();
    o.insert("type".into(), Json::String("object".into()));
    if let Some(d) = &s.doc {
        o.insert("description".into(), Json::String(d.clone()));
    }
    o.insert("x-lcm-type".into(), Json::String(s.full_name()));
    o.insert(
        "x-lcm-fingerprint".into(),
        Json::String(fingerprint_hex(s.fingerprint)),
    );
    o.insert("properties".into(), Json::Object(props));
    o.insert(
        "required".into(),
        Json::Array(
            s.members
                .iter()
                .map(|m| Json::String(m.name.clone()))
                .collect(),
        ),
    );
    o.insert("additionalProperties".into(), Json::Bool(false));
    if !s.consts.is_empty() {
        o.insert("x-lcm-constants".into(), constants(s));
    }
    Ok(Json::Object(o))
}

/// `x-lcm-constants`: `{NAME: {type, value, raw, description?}}`.
fn constants(s: &StructDef) -> Json {
    let mut c = Map::new();
    for k in &s.consts {
        let value = match k.value {
            ConstValue::Int(i) => Json::from(i),
            ConstValue::Float(f) => serde_json::Number::from_f64(f)
                .map(Json::Number)
                .unwrap_or_else(|| Json::String(k.raw.clone())),
        };
        let mut e = Map::new();
        e.insert("type".into(), Json::String(k.ty.lcm_name().into()));
        e.insert("value".into(), value);
        e.insert("raw".into(), Json::String(k.raw.clone()));
        if let Some(d) = &k.doc {
            e.insert("description".into(), Json::String(d.clone()));
        }
        c.insert(k.name.clone(), Json::Object(e));
    }
    Json::Object(c)
}

/// A member: its element schema wrapped in one array per dimension, with its comment.
fn member_schema(
    db: &TypeDb,
    owner: &StructDef,
    m: &Member,
    defs: &mut Map<String, Json>,
) -> Result<Json, JsonSchemaError> {
    let mut sch = element_schema(db, &m.ty, defs)?;
    for d in m.dims.iter().rev() {
        let mut a = Map::new();
        a.insert("type".into(), Json::String("array".into()));
        a.insert("items".into(), sch);
        match d {
            Dim::Const { size, .. } => {
                a.insert("minItems".into(), Json::from(*size));
                a.insert("maxItems".into(), Json::from(*size));
            }
            Dim::Var { member, .. } => {
                a.insert("x-lcm-length".into(), Json::String(member.clone()));
            }
        }
        sch = Json::Object(a);
    }
    let mut doc = m.doc.clone().unwrap_or_default();
    let var: Vec<&str> = m
        .dims
        .iter()
        .filter_map(|d| match d {
            Dim::Var { member, .. } => Some(member.as_str()),
            Dim::Const { .. } => None,
        })
        .collect();
    if !var.is_empty() {
        if !doc.is_empty() {
            doc.push_str("\n\n");
        }
        doc.push_str(&format!(
            "length: member `{}` of {}",
            var.join("`, `"),
            owner.full_name()
        ));
    }
    if let (Json::Object(o), false) = (&mut sch, doc.is_empty()) {
        o.insert("description".into(), Json::String(doc));
    }
    Ok(sch)
}

/// The schema of one element (a scalar of the member's type).
fn element_schema(
    db: &TypeDb,
    t: &MemberType,
    defs: &mut Map<String, Json>,
) -> Result<Json, JsonSchemaError> {
    Ok(match t {
        MemberType::Prim(p) => prim_schema(*p),
        MemberType::Struct(n) => {
            let s = db
                .get(n)
                .ok_or_else(|| JsonSchemaError::UnknownType(n.clone()))?;
            if db.reaches(n, n) {
                if !defs.contains_key(n) {
                    // placeholder first: the type's own members refer back to it
                    defs.insert(n.clone(), Json::Bool(true));
                    let body = struct_schema(db, s, defs)?;
                    defs.insert(n.clone(), body);
                }
                json!({ "$ref": format!("#/$defs/{}", pointer_escape(n)) })
            } else {
                struct_schema(db, s, defs)?
            }
        }
    })
}

/// JSON Pointer escaping of one reference token (RFC 6901).
fn pointer_escape(s: &str) -> String {
    s.replace('~', "~0").replace('/', "~1")
}

fn prim_schema(p: Prim) -> Json {
    let int = |lo: i64, hi: i64| json!({ "type": "integer", "minimum": lo, "maximum": hi, "x-lcm-type": p.lcm_name() });
    match p {
        Prim::Int8 => int(i8::MIN.into(), i8::MAX.into()),
        Prim::Int16 => int(i16::MIN.into(), i16::MAX.into()),
        Prim::Int32 => int(i32::MIN.into(), i32::MAX.into()),
        Prim::Int64 => int(i64::MIN, i64::MAX),
        Prim::Byte => int(0, 255),
        Prim::Boolean => json!({ "type": "boolean" }),
        Prim::String => json!({ "type": "string" }),
        Prim::Float | Prim::Double => json!({
            "type": ["number", "string"],
            "pattern": NON_FINITE_PATTERN,
            "x-lcm-type": p.lcm_name(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamic::{self, Value};

    const SRC: &str = "package t;\n\
        // a point\n\
        struct point { double x; // m\n float y; }\n\
        struct all {\n\
          int8_t a; int16_t b; int32_t c; int64_t d; byte e; boolean f; string g;\n\
          int32_t n;\n\
          double v[n]; // rad\n\
          byte raw[4];\n\
          point p[2][n];\n\
          const int32_t MODE_A = 0x10; // the A mode\n\
          const double SCALE = 2.5;\n\
        }\n\
        struct tree { int32_t n; tree kids[n]; string name; }\n";

    fn db() -> TypeDb {
        TypeDb::from_sources(&[("t.lcm", SRC)]).expect("parse")
    }

    #[test]
    fn root_names_the_type_and_fingerprint() {
        let db = db();
        let s = json_schema(&db, "t.all").expect("schema");
        assert_eq!(s["$schema"], DRAFT_2020_12);
        assert_eq!(s["title"], "t.all");
        let fp = db.fingerprint("t.all").expect("fp");
        assert_eq!(s["x-lcm-fingerprint"], fingerprint_hex(fp));
        assert_eq!(s["additionalProperties"], false);
        assert_eq!(s["required"].as_array().map(Vec::len), Some(11));
        assert!(matches!(
            json_schema(&db, "t.nope"),
            Err(JsonSchemaError::UnknownType(_))
        ));
    }

    #[test]
    fn members_map_as_to_json_renders_them() {
        let s = json_schema(&db(), "t.all").expect("schema");
        let p = &s["properties"];
        assert_eq!(p["a"]["minimum"], -128);
        assert_eq!(p["d"]["maximum"], i64::MAX);
        assert_eq!(p["e"]["maximum"], 255);
        assert_eq!(p["f"]["type"], "boolean");
        assert_eq!(p["g"]["type"], "string");
        assert_eq!(p["v"]["type"], "array");
        assert_eq!(p["v"]["x-lcm-length"], "n");
        assert!(p["v"]["description"]
            .as_str()
            .is_some_and(|d| d.contains("rad") && d.contains("`n`")));
        assert_eq!(p["v"]["items"]["type"], json!(["number", "string"]));
        assert_eq!(p["raw"]["minItems"], 4);
        assert_eq!(p["raw"]["maxItems"], 4);
        // point p[2][n]: outer fixed 2, inner variable, element inlined
        assert_eq!(p["p"]["minItems"], 2);
        assert_eq!(p["p"]["items"]["x-lcm-length"], "n");
        let pt = &p["p"]["items"]["items"];
        assert_eq!(pt["type"], "object");
        assert_eq!(pt["x-lcm-type"], "t.point");
        assert_eq!(pt["description"], "a point");
        assert_eq!(pt["properties"]["x"]["description"], "m");
        let c = &s["x-lcm-constants"];
        assert_eq!(c["MODE_A"]["value"], 16);
        assert_eq!(c["MODE_A"]["raw"], "0x10");
        assert_eq!(c["MODE_A"]["description"], "the A mode");
        assert_eq!(c["SCALE"]["value"], 2.5);
        assert!(p.get("MODE_A").is_none(), "constants are not members");
    }

    #[test]
    fn recursive_types_use_defs() {
        let s = json_schema(&db(), "t.tree").expect("schema");
        assert_eq!(s["properties"]["kids"]["items"]["$ref"], "#/$defs/t.tree");
        assert_eq!(s["$defs"]["t.tree"]["type"], "object");
    }

    /// A minimal checker for the keywords the schemas use: enough to show that real
    /// values (with NaN and infinities) fit and that wrong shapes do not.
    fn fits(sch: &Json, root: &Json, v: &Json) -> bool {
        if let Some(r) = sch.get("$ref").and_then(Json::as_str) {
            let name = r.trim_start_matches("#/$defs/");
            return fits(&root["$defs"][name], root, v);
        }
        let ty_ok = |t: &str| match t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "integer" => v.is_i64() || v.is_u64(),
            "number" => v.is_number(),
            "string" => v.is_string(),
            "boolean" => v.is_boolean(),
            _ => false,
        };
        match &sch["type"] {
            Json::String(t) if !ty_ok(t) => return false,
            Json::Array(ts) if !ts.iter().filter_map(Json::as_str).any(ty_ok) => return false,
            _ => {}
        }
        if let (Some(s), Some(_)) = (v.as_str(), sch.get("pattern")) {
            if !["NaN", "inf", "-inf"].contains(&s) {
                return false;
            }
        }
        if let (Some(i), Some(lo), Some(hi)) =
            (v.as_i64(), sch["minimum"].as_i64(), sch["maximum"].as_i64())
        {
            if i < lo || i > hi {
                return false;
            }
        }
        if let Some(a) = v.as_array() {
            let n = a.len() as u64;
            if sch["minItems"].as_u64().is_some_and(|m| n < m)
                || sch["maxItems"].as_u64().is_some_and(|m| n > m)
            {
                return false;
            }
            return a.iter().all(|x| fits(&sch["items"], root, x));
        }
        if let Some(o) = v.as_object() {
            let props = &sch["properties"];
            let req_ok = sch["required"]
                .as_array()
                .is_none_or(|r| r.iter().filter_map(Json::as_str).all(|k| o.contains_key(k)));
            return req_ok
                && o.iter()
                    .all(|(k, x)| props.get(k).is_some_and(|p| fits(p, root, x)));
        }
        true
    }

    #[test]
    fn decoded_values_fit_their_schema() {
        let db = db();
        let pt = |x: f64| {
            Value::Struct(vec![
                ("x".into(), Value::Float(x)),
                ("y".into(), Value::Float(0.5)),
            ])
        };
        let v = Value::Struct(vec![
            ("a".into(), Value::Int(-128)),
            ("b".into(), Value::Int(7)),
            ("c".into(), Value::Int(-1)),
            ("d".into(), Value::Int(i64::MAX)),
            ("e".into(), Value::Int(255)),
            ("f".into(), Value::Bool(true)),
            ("g".into(), Value::String("é".into())),
            ("n".into(), Value::Int(2)),
            (
                "v".into(),
                Value::Array(vec![
                    Value::Float(f64::NAN),
                    Value::Float(f64::NEG_INFINITY),
                ]),
            ),
            ("raw".into(), Value::Array(vec![Value::Int(0); 4])),
            (
                "p".into(),
                Value::Array(vec![
                    Value::Array(vec![pt(1.0), pt(f64::INFINITY)]),
                    Value::Array(vec![pt(-0.0), pt(3.0)]),
                ]),
            ),
        ]);
        // round trip through bytes: what a log holds
        let bytes = dynamic::encode(&db, "t.all", &v).expect("encode");
        let back = dynamic::decode(&db, "t.all", &bytes).expect("decode");
        let j = back.to_json();
        let text = j.to_string();
        assert!(
            serde_json::from_str::<Json>(&text).is_ok(),
            "valid JSON: {text}"
        );
        let s = json_schema(&db, "t.all").expect("schema");
        assert!(fits(&s, &s, &j), "{j}");
        let mut bad = j.clone();
        bad["e"] = json!(256);
        assert!(!fits(&s, &s, &bad));
        let mut bad = j.clone();
        bad["v"][0] = json!("nan");
        assert!(!fits(&s, &s, &bad));
        let mut bad = j.clone();
        bad["raw"] = json!([0, 0, 0]);
        assert!(!fits(&s, &s, &bad));
        let mut bad = j;
        bad["extra"] = json!(1);
        assert!(!fits(&s, &s, &bad));
    }
}

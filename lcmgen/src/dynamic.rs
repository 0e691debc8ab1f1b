//! Dynamic (runtime) codec: decode LCM bytes to a [`Value`] tree and encode a `Value` back,
//! driven by a [`TypeDb`] parsed at run time. Byte-for-byte the same as the generated code.

use serde_json::Value as Json;

use crate::runtime::{DecodeError, Reader};
use crate::schema::{Dim, Member, MemberType, Prim, StructDef, TypeDb};

/// A decoded LCM value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A `boolean`.
    Bool(bool),
    /// int8..int64 and byte.
    Int(i64),
    /// float (widened exactly) and double.
    Float(f64),
    /// A `string`.
    String(String),
    /// One array dimension (nested for multi-dimensional arrays).
    Array(Vec<Value>),
    /// A struct: members in declaration order.
    Struct(Vec<(String, Value)>),
}

/// Errors of the dynamic codec; `path` names the member (`type.member[3].x`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Error {
    /// No type of that full name (`package.name`) is in the database.
    #[error("unknown LCM type `{0}`")]
    UnknownType(String),
    /// No type in the database has the fingerprint the bytes start with.
    #[error("no known LCM type has fingerprint {0:#018x}")]
    UnknownFingerprint(u64),
    /// The bytes start with another fingerprint than the named type's.
    #[error(
        "fingerprint mismatch for {type_name}: expected {expected:#018x}, found {found:#018x}"
    )]
    Fingerprint {
        /// The type asked for, `package.name`.
        type_name: String,
        /// Its fingerprint.
        expected: u64,
        /// The fingerprint the bytes start with.
        found: u64,
    },
    /// The bytes are not a valid encoding of the type.
    #[error("{path}: {source}")]
    Decode {
        /// The member being decoded (`type.member[3].x`).
        path: String,
        /// What was wrong with the bytes.
        #[source]
        source: DecodeError,
    },
    /// The value does not fit the type (wrong kind, out of range, wrong array length).
    #[error("{path}: {msg}")]
    Encode {
        /// The member being encoded (`type.member[3].x`).
        path: String,
        /// What was wrong with the value.
        msg: String,
    },
}

fn enc_err<T>(path: &str, msg: impl Into<String>) -> Result<T, Error> {
    Err(Error::Encode {
        path: path.to_string(),
        msg: msg.into(),
    })
}

fn dec(path: &str) -> impl Fn(DecodeError) -> Error + '_ {
    move |source| Error::Decode {
        path: path.to_string(),
        source,
    }
}

/// Decodes a full message (fingerprint + body) of type `type_name`.
pub fn decode(db: &TypeDb, type_name: &str, bytes: &[u8]) -> Result<Value, Error> {
    let s = db
        .get(type_name)
        .ok_or_else(|| Error::UnknownType(type_name.to_string()))?;
    let mut r = Reader::new(bytes);
    let found = u64::from_be_bytes(*r.take_array::<8>().map_err(dec(type_name))?);
    if found != s.fingerprint {
        return Err(Error::Fingerprint {
            type_name: type_name.to_string(),
            expected: s.fingerprint,
            found,
        });
    }
    decode_struct(db, s, &mut r, type_name)
}

/// Decodes a full message, finding its type by fingerprint. Returns the type too.
pub fn decode_any<'a>(db: &'a TypeDb, bytes: &[u8]) -> Result<(&'a StructDef, Value), Error> {
    let mut r = Reader::new(bytes);
    let fp = u64::from_be_bytes(*r.take_array::<8>().map_err(dec("message"))?);
    let s = db.by_fingerprint(fp).ok_or(Error::UnknownFingerprint(fp))?;
    let v = decode_struct(db, s, &mut r, &s.full_name())?;
    Ok((s, v))
}

fn get_struct<'a>(db: &'a TypeDb, name: &str) -> Result<&'a StructDef, Error> {
    db.get(name)
        .ok_or_else(|| Error::UnknownType(name.to_string()))
}

/// Decodes a struct body (no fingerprint).
pub fn decode_struct(
    db: &TypeDb,
    s: &StructDef,
    r: &mut Reader<'_>,
    path: &str,
) -> Result<Value, Error> {
    let mut fields: Vec<(String, Value)> = Vec::with_capacity(s.members.len());
    for m in &s.members {
        let p = format!("{path}.{}", m.name);
        let v = if m.dims.is_empty() {
            decode_scalar(db, &m.ty, r, &p)?
        } else {
            let mut dims = Vec::with_capacity(m.dims.len());
            for d in &m.dims {
                dims.push(match d {
                    Dim::Const { size, .. } => *size,
                    Dim::Var { index, .. } => {
                        let n = match fields.get(*index).map(|f| &f.1) {
                            Some(Value::Int(n)) => *n,
                            _ => 0,
                        };
                        crate::runtime::dim("array", n).map_err(dec(&p))?
                    }
                });
            }
            r.check_dims("array", &dims, elem_min(db, &m.ty))
                .map_err(dec(&p))?;
            decode_array(db, m, &dims, r, &p)?
        };
        fields.push((m.name.clone(), v));
    }
    Ok(Value::Struct(fields))
}

fn elem_min(db: &TypeDb, t: &MemberType) -> usize {
    match t {
        MemberType::Prim(Prim::String) => 5,
        MemberType::Prim(p) => p.fixed_size().unwrap_or(1),
        MemberType::Struct(n) => db.min_body_size(n).unwrap_or(0),
    }
}

fn decode_array(
    db: &TypeDb,
    m: &Member,
    dims: &[usize],
    r: &mut Reader<'_>,
    path: &str,
) -> Result<Value, Error> {
    let Some((&n, rest)) = dims.split_first() else {
        return decode_scalar(db, &m.ty, r, path);
    };
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let p = if rest.is_empty() && n > 0 {
            path.to_string()
        } else {
            format!("{path}[{i}]")
        };
        out.push(decode_array(db, m, rest, r, &p)?);
    }
    Ok(Value::Array(out))
}

fn decode_scalar(
    db: &TypeDb,
    t: &MemberType,
    r: &mut Reader<'_>,
    path: &str,
) -> Result<Value, Error> {
    let e = dec(path);
    Ok(match t {
        MemberType::Prim(p) => match p {
            Prim::Int8 => Value::Int(i64::from(r.take_array::<1>().map_err(e)?[0] as i8)),
            Prim::Byte => Value::Int(i64::from(r.take_array::<1>().map_err(e)?[0])),
            Prim::Boolean => Value::Bool(r.take_array::<1>().map_err(e)?[0] != 0),
            Prim::Int16 => Value::Int(i64::from(i16::from_be_bytes(*r.take_array().map_err(e)?))),
            Prim::Int32 => Value::Int(i64::from(i32::from_be_bytes(*r.take_array().map_err(e)?))),
            Prim::Int64 => Value::Int(i64::from_be_bytes(*r.take_array().map_err(e)?)),
            Prim::Float => Value::Float(widen(f32::from_be_bytes(*r.take_array().map_err(e)?))),
            Prim::Double => Value::Float(f64::from_be_bytes(*r.take_array().map_err(e)?)),
            Prim::String => {
                let mut s = String::new();
                r.string_into(&mut s).map_err(e)?;
                Value::String(s)
            }
        },
        MemberType::Struct(n) => {
            let s = get_struct(db, n)?;
            r.enter().map_err(dec(path))?;
            let v = decode_struct(db, s, r, path);
            r.leave();
            v?
        }
    })
}

/// Encodes a full message (fingerprint + body) of type `type_name`. Length members must
/// agree with the array lengths, integers must fit their type.
pub fn encode(db: &TypeDb, type_name: &str, v: &Value) -> Result<Vec<u8>, Error> {
    let s = get_struct(db, type_name)?;
    let mut buf = Vec::new();
    buf.extend_from_slice(&s.fingerprint.to_be_bytes());
    encode_struct(db, s, v, &mut buf, type_name)?;
    Ok(buf)
}

/// Encodes a struct body (no fingerprint).
pub fn encode_struct(
    db: &TypeDb,
    s: &StructDef,
    v: &Value,
    buf: &mut Vec<u8>,
    path: &str,
) -> Result<(), Error> {
    let Value::Struct(fields) = v else {
        return enc_err(path, format!("expected a struct {}", s.full_name()));
    };
    if fields.len() != s.members.len() {
        return enc_err(
            path,
            format!(
                "expected {} members, found {}",
                s.members.len(),
                fields.len()
            ),
        );
    }
    for (m, (name, fv)) in s.members.iter().zip(fields) {
        let p = format!("{path}.{}", m.name);
        if *name != m.name {
            return enc_err(&p, format!("found member `{name}` in its place"));
        }
        let mut dims = Vec::with_capacity(m.dims.len());
        for d in &m.dims {
            dims.push(match d {
                Dim::Const { size, .. } => *size as i64,
                Dim::Var { index, .. } => match &fields[*index].1 {
                    Value::Int(n) => *n,
                    _ => return enc_err(&p, "array size member is not an integer"),
                },
            });
        }
        encode_array(db, m, &dims, fv, buf, &p)?;
    }
    Ok(())
}

fn encode_array(
    db: &TypeDb,
    m: &Member,
    dims: &[i64],
    v: &Value,
    buf: &mut Vec<u8>,
    path: &str,
) -> Result<(), Error> {
    let Some((&n, rest)) = dims.split_first() else {
        return encode_scalar(db, &m.ty, v, buf, path);
    };
    let Value::Array(items) = v else {
        return enc_err(path, "expected an array");
    };
    if n < 0 || items.len() as u64 != n as u64 {
        return enc_err(
            path,
            format!("array has {} elements but its size says {n}", items.len()),
        );
    }
    for (i, it) in items.iter().enumerate() {
        encode_array(db, m, rest, it, buf, &format!("{path}[{i}]"))?;
    }
    Ok(())
}

/// f32 -> f64 keeping NaN payloads bit for bit (a hardware conversion would quiet a
/// signalling NaN, so a decoded float would not re-encode to the same bytes).
fn widen(x: f32) -> f64 {
    if x.is_nan() {
        let b = x.to_bits();
        let sign = u64::from(b >> 31) << 63;
        f64::from_bits(sign | (0x7ff << 52) | (u64::from(b & 0x7f_ffff) << 29))
    } else {
        f64::from(x)
    }
}

/// Inverse of [`widen`] for NaNs; ordinary rounding otherwise.
fn narrow(x: f64) -> f32 {
    if x.is_nan() {
        let b = x.to_bits();
        let sign = ((b >> 63) as u32) << 31;
        let mut m = ((b >> 29) & 0x7f_ffff) as u32;
        if m == 0 {
            m = 0x40_0000; // payload only in the low bits: keep it a (quiet) NaN
        }
        f32::from_bits(sign | (0xff << 23) | m)
    } else {
        x as f32
    }
}

fn int_in(path: &str, v: &Value, lo: i64, hi: i64) -> Result<i64, Error> {
    match v {
        Value::Int(i) if (lo..=hi).contains(i) => Ok(*i),
        Value::Int(i) => enc_err(path, format!("integer {i} out of range {lo}..={hi}")),
        _ => enc_err(path, "expected an integer"),
    }
}

fn encode_scalar(
    db: &TypeDb,
    t: &MemberType,
    v: &Value,
    buf: &mut Vec<u8>,
    path: &str,
) -> Result<(), Error> {
    match t {
        MemberType::Prim(p) => match p {
            Prim::Int8 => buf.push(int_in(path, v, -128, 127)? as i8 as u8),
            Prim::Byte => buf.push(int_in(path, v, 0, 255)? as u8),
            Prim::Int16 => buf.extend_from_slice(
                &(int_in(path, v, i16::MIN.into(), i16::MAX.into())? as i16).to_be_bytes(),
            ),
            Prim::Int32 => buf.extend_from_slice(
                &(int_in(path, v, i32::MIN.into(), i32::MAX.into())? as i32).to_be_bytes(),
            ),
            Prim::Int64 => {
                buf.extend_from_slice(&int_in(path, v, i64::MIN, i64::MAX)?.to_be_bytes())
            }
            Prim::Boolean => match v {
                Value::Bool(b) => buf.push(u8::from(*b)),
                _ => return enc_err(path, "expected a boolean"),
            },
            Prim::Float | Prim::Double => {
                let f = match v {
                    Value::Float(f) => *f,
                    Value::Int(i) => *i as f64,
                    _ => return enc_err(path, "expected a number"),
                };
                if *p == Prim::Float {
                    buf.extend_from_slice(&narrow(f).to_be_bytes());
                } else {
                    buf.extend_from_slice(&f.to_be_bytes());
                }
            }
            Prim::String => match v {
                Value::String(s) => {
                    let Ok(n) = u32::try_from(s.len() + 1) else {
                        return enc_err(path, "string too long");
                    };
                    buf.extend_from_slice(&n.to_be_bytes());
                    buf.extend_from_slice(s.as_bytes());
                    buf.push(0);
                }
                _ => return enc_err(path, "expected a string"),
            },
        },
        MemberType::Struct(n) => encode_struct(db, get_struct(db, n)?, v, buf, path)?,
    }
    Ok(())
}

impl Value {
    /// JSON form: structs become objects (serde_json sorts keys), arrays arrays; non-finite
    /// floats become strings `"NaN"`, `"inf"`, `"-inf"`.
    pub fn to_json(&self) -> Json {
        match self {
            Value::Bool(b) => Json::Bool(*b),
            Value::Int(i) => Json::from(*i),
            Value::Float(f) => {
                if f.is_finite() {
                    serde_json::Number::from_f64(*f)
                        .map(Json::Number)
                        .unwrap_or(Json::Null)
                } else if f.is_nan() {
                    Json::String("NaN".into())
                } else if *f > 0.0 {
                    Json::String("inf".into())
                } else {
                    Json::String("-inf".into())
                }
            }
            Value::String(s) => Json::String(s.clone()),
            Value::Array(a) => Json::Array(a.iter().map(Value::to_json).collect()),
            Value::Struct(fs) => {
                let mut m = serde_json::Map::new();
                for (k, v) in fs {
                    m.insert(k.clone(), v.to_json());
                }
                Json::Object(m)
            }
        }
    }

    /// Member of a struct value by name.
    pub fn get(&self, name: &str) -> Option<&Value> {
        match self {
            Value::Struct(fs) => fs.iter().find(|(k, _)| k == name).map(|(_, v)| v),
            _ => None,
        }
    }
}

/// Builds a [`Value`] of type `type_name` from JSON (as produced by [`Value::to_json`]).
/// Missing members are an error; the JSON shape must match the type.
pub fn from_json(db: &TypeDb, type_name: &str, j: &Json) -> Result<Value, Error> {
    let s = get_struct(db, type_name)?;
    struct_from_json(db, s, j, type_name)
}

fn struct_from_json(db: &TypeDb, s: &StructDef, j: &Json, path: &str) -> Result<Value, Error> {
    let Json::Object(o) = j else {
        return enc_err(path, "expected a JSON object");
    };
    let mut fields = Vec::with_capacity(s.members.len());
    for m in &s.members {
        let p = format!("{path}.{}", m.name);
        let Some(mj) = o.get(&m.name) else {
            return enc_err(&p, "missing member");
        };
        fields.push((
            m.name.clone(),
            array_from_json(db, m, m.dims.len(), mj, &p)?,
        ));
    }
    Ok(Value::Struct(fields))
}

fn array_from_json(
    db: &TypeDb,
    m: &Member,
    depth: usize,
    j: &Json,
    path: &str,
) -> Result<Value, Error> {
    if depth == 0 {
        return scalar_from_json(db, &m.ty, j, path);
    }
    let Json::Array(a) = j else {
        return enc_err(path, "expected a JSON array");
    };
    let items: Result<Vec<Value>, Error> = a
        .iter()
        .map(|x| array_from_json(db, m, depth - 1, x, path))
        .collect();
    Ok(Value::Array(items?))
}

fn scalar_from_json(db: &TypeDb, t: &MemberType, j: &Json, path: &str) -> Result<Value, Error> {
    Ok(match t {
        MemberType::Prim(Prim::Boolean) => match j {
            Json::Bool(b) => Value::Bool(*b),
            _ => return enc_err(path, "expected a JSON boolean"),
        },
        MemberType::Prim(Prim::String) => match j {
            Json::String(s) => Value::String(s.clone()),
            _ => return enc_err(path, "expected a JSON string"),
        },
        MemberType::Prim(Prim::Float | Prim::Double) => match j {
            Json::Number(n) => Value::Float(n.as_f64().unwrap_or(f64::NAN)),
            Json::String(s) if s == "NaN" => Value::Float(f64::NAN),
            Json::String(s) if s == "inf" => Value::Float(f64::INFINITY),
            Json::String(s) if s == "-inf" => Value::Float(f64::NEG_INFINITY),
            _ => return enc_err(path, "expected a JSON number"),
        },
        MemberType::Prim(_) => match j.as_i64() {
            Some(i) => Value::Int(i),
            None => return enc_err(path, "expected a JSON integer"),
        },
        MemberType::Struct(n) => struct_from_json(db, get_struct(db, n)?, j, path)?,
    })
}

//! Test support shared by lcmgen's tests and the root crate's `tests/it/lcmgen_interop.rs`
//! (included there by `#[path]`): corpus location, running the real `/usr/bin/lcm-gen -p`,
//! seeded random values for any type, and encoding them with lcm-gen's Python output.
#![allow(dead_code)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use rand::Rng;
use serde_json::{json, Value as Json};
use spine_lcmgen::dynamic::Value;
use spine_lcmgen::{Dim, MemberType, Prim, TypeDb};

pub const LCM_GEN: &str = "/usr/bin/lcm-gen";

/// The workspace root (this file is used from two crates).
pub fn repo_root() -> PathBuf {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    if here.join("tests/corpus").is_dir() {
        here
    } else {
        here.parent().map(Path::to_path_buf).unwrap_or(here)
    }
}

fn lcm_files_in(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// `tests/corpus/*.lcm`.
pub fn corpus_files() -> Vec<PathBuf> {
    lcm_files_in(&repo_root().join("tests/corpus"))
}

/// `lcmtypes/*.lcm` (the robot's messages), if present.
pub fn lcmtypes_files() -> Vec<PathBuf> {
    lcm_files_in(&repo_root().join("lcmtypes"))
}

/// Runs `/usr/bin/lcm-gen -p` on each file separately (lcm-gen 1.3.1 carries a `package`
/// over to later files on one command line) into `out`.
pub fn run_lcm_gen_python(files: &[PathBuf], out: &Path) {
    for f in files {
        let st = Command::new(LCM_GEN)
            .arg("-p")
            .arg("--ppath")
            .arg(out)
            .arg(f)
            .output()
            .expect("run /usr/bin/lcm-gen");
        assert!(
            st.status.success(),
            "lcm-gen -p {} failed: {}{}",
            f.display(),
            String::from_utf8_lossy(&st.stdout),
            String::from_utf8_lossy(&st.stderr)
        );
    }
}

pub fn py_script() -> PathBuf {
    repo_root().join("lcmgen/tests/support/lcm_py.py")
}

/// Runs the Python helper with one JSON request per line, returns one output line each.
pub fn run_python(pydir: &Path, requests: &[Json]) -> Vec<String> {
    let mut child = Command::new("python3")
        .arg(py_script())
        .arg(pydir)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn python3");
    {
        let mut stdin = child.stdin.take().expect("stdin");
        for r in requests {
            writeln!(stdin, "{r}").expect("write to python");
        }
    }
    let out = child.wait_with_output().expect("python3 output");
    assert!(
        out.status.success(),
        "python helper failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_string)
        .collect();
    assert_eq!(lines.len(), requests.len(), "one answer per request");
    lines
}

/// `_get_packed_fingerprint()` of each type, from lcm-gen's Python.
pub fn python_fingerprints(pydir: &Path, types: &[String]) -> Vec<u64> {
    let reqs: Vec<Json> = types
        .iter()
        .map(|t| json!({"op": "fp", "type": t}))
        .collect();
    run_python(pydir, &reqs)
        .iter()
        .map(|l| u64::from_str_radix(l.trim(), 16).expect("hex fingerprint"))
        .collect()
}

/// `.encode()` of each value, from lcm-gen's Python.
pub fn python_encode(pydir: &Path, db: &TypeDb, vals: &[(String, Value)]) -> Vec<Vec<u8>> {
    let reqs: Vec<Json> = vals
        .iter()
        .map(|(t, v)| json!({"op": "encode", "type": t, "value": tagged_json(db, t, v)}))
        .collect();
    run_python(pydir, &reqs)
        .iter()
        .map(|l| hex_decode(l.trim()))
        .collect()
}

pub fn hex_decode(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).expect("hex"))
        .collect()
}

/// JSON for the Python helper: structs carry their type in `"__type"`; floats are finite.
pub fn tagged_json(db: &TypeDb, type_name: &str, v: &Value) -> Json {
    let s = db.get(type_name).expect("type");
    let mut o = serde_json::Map::new();
    o.insert("__type".into(), Json::String(type_name.to_string()));
    for m in &s.members {
        let fv = v.get(&m.name).expect("member");
        o.insert(m.name.clone(), tagged_member(db, &m.ty, fv));
    }
    Json::Object(o)
}

fn tagged_member(db: &TypeDb, t: &MemberType, v: &Value) -> Json {
    match v {
        Value::Array(a) => Json::Array(a.iter().map(|x| tagged_member(db, t, x)).collect()),
        Value::Struct(_) => match t {
            MemberType::Struct(n) => tagged_json(db, n, v),
            MemberType::Prim(_) => Json::Null,
        },
        other => other.to_json(),
    }
}

const CHARS: &[char] = &[
    'a', 'b', 'z', 'A', 'Z', '0', '9', ' ', '_', '-', '/', '\\', '"', '\'', '\n', '\t', 'é', 'ß',
    'λ', '漢', '字', '😀', '\u{7f}', '\u{1}',
];

fn rand_string<R: Rng>(rng: &mut R) -> String {
    let n = rng.gen_range(0..8);
    (0..n)
        .map(|_| CHARS[rng.gen_range(0..CHARS.len())])
        .collect()
}

fn rand_int<R: Rng>(rng: &mut R, p: Prim) -> i64 {
    let (lo, hi): (i64, i64) = match p {
        Prim::Int8 => (i8::MIN.into(), i8::MAX.into()),
        Prim::Int16 => (i16::MIN.into(), i16::MAX.into()),
        Prim::Int32 => (i32::MIN.into(), i32::MAX.into()),
        Prim::Int64 => (i64::MIN, i64::MAX),
        _ => (0, 255),
    };
    match rng.gen_range(0..6) {
        0 => lo,
        1 => hi,
        2 => 0,
        _ => rng.gen_range(lo..=hi),
    }
}

fn rand_float<R: Rng>(rng: &mut R, p: Prim) -> f64 {
    let x: f64 = match rng.gen_range(0..8) {
        0 => 0.0,
        1 => -0.0,
        2 => 1e-310,
        3 => -1.5e300,
        4 => rng.gen_range(-1e6..1e6),
        _ => rng.gen_range(-10.0..10.0),
    };
    if p == Prim::Float {
        let f = x as f32;
        if f.is_finite() {
            f64::from(f)
        } else {
            f64::from(f32::MAX)
        }
    } else {
        x
    }
}

fn rand_scalar<R: Rng>(db: &TypeDb, t: &MemberType, rng: &mut R, depth: usize) -> Value {
    match t {
        MemberType::Prim(Prim::Boolean) => Value::Bool(rng.gen()),
        MemberType::Prim(Prim::String) => Value::String(rand_string(rng)),
        MemberType::Prim(p @ (Prim::Float | Prim::Double)) => Value::Float(rand_float(rng, *p)),
        MemberType::Prim(p) => Value::Int(rand_int(rng, *p)),
        MemberType::Struct(n) => random_value(db, n, rng, depth + 1),
    }
}

/// A random, valid value of `type_name`: array sizes are small (0..=3, 0 beyond depth 3 so
/// recursive types terminate), length members agree with the arrays.
pub fn random_value<R: Rng>(db: &TypeDb, type_name: &str, rng: &mut R, depth: usize) -> Value {
    let s = db.get(type_name).expect("type");
    let is_size: Vec<bool> = (0..s.members.len())
        .map(|i| {
            s.members.iter().any(|m| {
                m.dims
                    .iter()
                    .any(|d| matches!(d, Dim::Var { index, .. } if *index == i))
            })
        })
        .collect();
    let mut fields: Vec<(String, Value)> = Vec::new();
    for (i, m) in s.members.iter().enumerate() {
        let v = if is_size[i] {
            let max = if depth >= 3 { 0 } else { 3 };
            Value::Int(rng.gen_range(0..=max))
        } else {
            let dims: Vec<usize> = m
                .dims
                .iter()
                .map(|d| match d {
                    Dim::Const { size, .. } => *size,
                    Dim::Var { index, .. } => match &fields[*index].1 {
                        Value::Int(n) => *n as usize,
                        _ => 0,
                    },
                })
                .collect();
            rand_array(db, &m.ty, &dims, rng, depth)
        };
        fields.push((m.name.clone(), v));
    }
    Value::Struct(fields)
}

fn rand_array<R: Rng>(
    db: &TypeDb,
    t: &MemberType,
    dims: &[usize],
    rng: &mut R,
    depth: usize,
) -> Value {
    match dims.split_first() {
        None => rand_scalar(db, t, rng, depth),
        Some((&n, rest)) => Value::Array(
            (0..n)
                .map(|_| rand_array(db, t, rest, rng, depth))
                .collect(),
        ),
    }
}

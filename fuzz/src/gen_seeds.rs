//! Seed-corpus generator for the fuzz targets (not a fuzz target): writes valid encodings
//! of every type in the repo's .lcm files (values from a fixed-seed generator over the
//! schema), event logs holding them, and the .lcm sources, into `corpus/<target>/`.
//!   cd fuzz && cargo +nightly fuzz build && ./target/x86_64-unknown-linux-gnu/release/gen_seeds
//! (or `cargo +nightly run --bin gen_seeds`; run from fuzz/).

use std::fs;
use std::path::Path;

use spine_lcmgen::dynamic::{self, Value};
use spine_lcmgen::{Dim, MemberType, Prim, StructDef, TypeDb};

include!("../fuzz_targets/sources.rs");

/// xorshift64*, fixed seed: reproducible seeds without a rand dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn prim(rng: &mut Rng, p: Prim, depth: usize) -> Value {
    let small = if depth > 3 { 0 } else { rng.below(4) as i64 };
    match p {
        Prim::Int8 | Prim::Int16 | Prim::Int32 | Prim::Int64 | Prim::Byte => Value::Int(small),
        Prim::Float => Value::Float(f64::from(rng.below(1000) as f32 / 7.0)),
        Prim::Double => Value::Float(rng.below(100_000) as f64 / 13.0),
        Prim::String => {
            Value::String(["", "a", "joint_1", "spine/JOINT_STATE"][rng.below(4) as usize].into())
        }
        Prim::Boolean => Value::Bool(rng.below(2) == 1),
    }
}

fn scalar(db: &TypeDb, rng: &mut Rng, ty: &MemberType, depth: usize) -> Value {
    match ty {
        MemberType::Prim(p) => prim(rng, *p, depth),
        MemberType::Struct(name) => match db.get(name) {
            Some(s) => value(db, rng, s, depth + 1),
            None => Value::Struct(Vec::new()),
        },
    }
}

fn array(db: &TypeDb, rng: &mut Rng, ty: &MemberType, dims: &[usize], depth: usize) -> Value {
    match dims.split_first() {
        None => scalar(db, rng, ty, depth),
        Some((&n, rest)) => Value::Array((0..n).map(|_| array(db, rng, ty, rest, depth)).collect()),
    }
}

fn value(db: &TypeDb, rng: &mut Rng, s: &StructDef, depth: usize) -> Value {
    let mut fields: Vec<(String, Value)> = Vec::new();
    for m in &s.members {
        let dims: Vec<usize> = m
            .dims
            .iter()
            .map(|d| match d {
                Dim::Const { size, .. } => *size,
                Dim::Var { index, .. } => match fields.get(*index).map(|f| &f.1) {
                    Some(Value::Int(n)) => usize::try_from(*n).unwrap_or(0),
                    _ => 0,
                },
            })
            .collect();
        fields.push((m.name.clone(), array(db, rng, &m.ty, &dims, depth)));
    }
    Value::Struct(fields)
}

fn write(dir: &Path, name: &str, bytes: &[u8]) {
    fs::create_dir_all(dir).expect("create corpus dir");
    fs::write(dir.join(name), bytes).expect("write seed");
}

fn main() {
    let db = TypeDb::from_sources(&sources()).expect("the repo's .lcm files parse");
    let names: Vec<String> = db.structs().iter().map(|s| s.full_name()).collect();
    let spine_order = [
        "spine.joint_state_t",
        "spine.motor_command_t",
        "spine.setpoint_t",
        "spine.status_t",
        "spine.encoder_t",
        "spine.estop_t",
        "spine.deputy_orders_t",
        "spine.deputy_info_t",
    ];
    let mut rng = Rng(0x5EED_1234_ABCD_0001);
    let mut log = spine_eventlog::LogWriter::new(Vec::new());
    for (i, name) in names.iter().enumerate() {
        let Some(s) = db.get(name) else { continue };
        for k in 0..3 {
            let v = value(&db, &mut rng, s, 0);
            let bytes = match dynamic::encode(&db, name, &v) {
                Ok(b) => b,
                Err(e) => {
                    eprintln!("skip {name}: {e}");
                    continue;
                }
            };
            let tag = format!("{}_{k}", name.replace('.', "_"));
            write(
                Path::new("corpus/dynamic_codec"),
                &format!("raw_{tag}"),
                &bytes,
            );
            let mut sel = vec![i as u8];
            sel.extend_from_slice(&bytes[8..]);
            write(
                Path::new("corpus/dynamic_codec"),
                &format!("sel_{tag}"),
                &sel,
            );
            if let Some(j) = spine_order.iter().position(|n| n == name) {
                let mut sel = vec![j as u8];
                sel.extend_from_slice(&bytes[8..]);
                write(Path::new("corpus/msg_decode"), &format!("sel_{tag}"), &sel);
                write(
                    Path::new("corpus/msg_decode"),
                    &format!("raw_{tag}"),
                    &bytes,
                );
            }
            log.write_event(1_700_000_000_000_000 + i as i64, name, &bytes)
                .expect("write to a Vec");
        }
    }
    let log = log.into_inner().expect("Vec writer");
    write(Path::new("corpus/eventlog"), "all_types.log", &log);
    write(
        Path::new("corpus/eventlog"),
        "first_events.log",
        &log[..log.len().min(400)],
    );
    for (path, src) in sources() {
        write(
            Path::new("corpus/lcm_parser"),
            &path.replace('/', "_"),
            src.as_bytes(),
        );
    }
    println!("seeds written for {} types", names.len());
}

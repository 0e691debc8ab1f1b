//! Fuzz target for lcmgen's dynamic (runtime) codec, against a TypeDb built from the repo's
//! `lcmtypes/*.lcm` and `tests/corpus/*.lcm` (embedded). Arbitrary bytes must decode or be
//! rejected without panicking; when a decode succeeds, re-encoding the value must give back
//! the consumed prefix of the input byte for byte, except that a boolean byte > 1 (read as
//! `true`) comes back as 1, and a string holding invalid UTF-8 (decoded lossily to U+FFFD)
//! only has to re-encode canonically. `decode_any` (type by fingerprint) is fuzzed on the raw input.
#![no_main]

use std::sync::OnceLock;

use spine_lcmgen::dynamic::{self, Value};
use spine_lcmgen::TypeDb;
use libfuzzer_sys::fuzz_target;

include!("sources.rs");

fn db() -> &'static (TypeDb, Vec<String>) {
    static DB: OnceLock<(TypeDb, Vec<String>)> = OnceLock::new();
    DB.get_or_init(|| {
        let db = TypeDb::from_sources(&sources()).expect("the repo's .lcm files parse");
        let names = db.structs().iter().map(|s| s.full_name()).collect();
        (db, names)
    })
}

/// True if a string in `v` holds U+FFFD, which is what invalid UTF-8 decodes to (lossily,
/// as lcm-gen's Python does); such a value cannot re-encode to its input bytes.
fn has_replacement(v: &Value) -> bool {
    match v {
        Value::String(s) => s.contains('\u{FFFD}'),
        Value::Array(a) => a.iter().any(has_replacement),
        Value::Struct(f) => f.iter().any(|(_, v)| has_replacement(v)),
        _ => false,
    }
}

fn check_round_trip(db: &TypeDb, name: &str, input: &[u8], v: &Value) {
    let enc = dynamic::encode(db, name, v).expect("a decoded value re-encodes");
    if has_replacement(v) {
        // lossy string: only canonicity can be checked
        let v2 = dynamic::decode(db, name, &enc).expect("a re-encoding decodes");
        assert_eq!(dynamic::encode(db, name, &v2).expect("re-encodes"), enc);
        return;
    }
    assert!(
        enc.len() <= input.len(),
        "{name}: re-encoding longer than the input"
    );
    for (i, (&e, &x)) in enc.iter().zip(input).enumerate() {
        // the only allowed difference: a non-canonical boolean byte (x > 1 read as true)
        assert!(
            e == x || (e == 1 && x > 1),
            "{name}: byte {i} re-encodes as {e:#04x}, input had {x:#04x}"
        );
    }
    // the re-encoding is canonical: it decodes and re-encodes to itself
    let v2 = dynamic::decode(db, name, &enc).expect("a re-encoding decodes");
    assert_eq!(dynamic::encode(db, name, &v2).expect("re-encodes"), enc);
}

fuzz_target!(|data: &[u8]| {
    let (db, names) = db();
    // Type found by the fingerprint in the raw input.
    if let Ok((s, v)) = dynamic::decode_any(db, data) {
        check_round_trip(db, &s.full_name(), data, &v);
    }
    // A selector byte picks the type; the rest is the body behind the right fingerprint.
    let Some((&sel, body)) = data.split_first() else {
        return;
    };
    let name = &names[usize::from(sel) % names.len()];
    let Some(fp) = db.fingerprint(name) else {
        return;
    };
    let mut bytes = fp.to_be_bytes().to_vec();
    bytes.extend_from_slice(body);
    if let Ok(v) = dynamic::decode(db, name, &bytes) {
        check_round_trip(db, name, &bytes, &v);
        let _ = v.to_json();
    }
});

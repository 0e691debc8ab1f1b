//! Fuzz target for the lcmgen parser: arbitrary bytes (as lossy UTF-8) through
//! `TypeDb::from_sources` must return Ok or Err, never panic, hang or overflow the stack.
//! When a source parses, the Rust emitter and the size queries must not panic either.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let src = String::from_utf8_lossy(data);
    // Two-file split at the first 0xFF byte exercises cross-file resolution.
    let (a, b) = match src.find('\u{FFFD}') {
        Some(i) => (&src[..i], &src[i + '\u{FFFD}'.len_utf8()..]),
        None => (&src[..], ""),
    };
    let single = spine_lcmgen::TypeDb::from_sources(&[("fuzz.lcm", &src)]);
    let _ = spine_lcmgen::TypeDb::from_sources(&[("a.lcm", a), ("b.lcm", b)]);
    if let Ok(db) = single {
        let _ = spine_lcmgen::generate_rust_source(&db);
        for s in db.structs() {
            let name = s.full_name();
            let _ = db.min_body_size(&name);
            let _ = db.fixed_body_size(&name);
            assert_eq!(db.fingerprint(&name), Some(s.fingerprint));
            // An empty body must be rejected or decode to a struct, never panic.
            let _ = spine_lcmgen::dynamic::decode(&db, &name, &s.fingerprint.to_be_bytes());
        }
    }
});

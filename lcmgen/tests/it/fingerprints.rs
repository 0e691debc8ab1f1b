//! Fingerprints equal lcm-gen 1.3.1's: for every corpus type and every `lcmtypes/*.lcm` type,
//! ours must match `_get_packed_fingerprint()` of the Python that `/usr/bin/lcm-gen -p`
//! generates.

use crate::common;

use std::path::PathBuf;

fn check(files: &[PathBuf]) -> usize {
    let db = spine_lcmgen::TypeDb::from_files(files).expect("parse");
    let dir = tempfile::tempdir().expect("tempdir");
    common::run_lcm_gen_python(files, dir.path());
    let types: Vec<String> = db.structs().iter().map(|s| s.full_name()).collect();
    let theirs = common::python_fingerprints(dir.path(), &types);
    for (t, fp) in types.iter().zip(&theirs) {
        assert_eq!(db.fingerprint(t), Some(*fp), "fingerprint of {t}");
        assert_eq!(db.by_fingerprint(*fp).map(|s| s.fingerprint), Some(*fp));
    }
    types.len()
}

#[test]
fn corpus_fingerprints_match_lcm_gen() {
    let files = common::corpus_files();
    assert!(files.len() >= 4, "corpus present");
    let n = check(&files);
    assert!(n >= 12, "corpus has {n} types");
}

#[test]
fn lcmtypes_fingerprints_match_lcm_gen() {
    let files = common::lcmtypes_files();
    if files.is_empty() {
        eprintln!("no lcmtypes/*.lcm yet; skipped");
        return;
    }
    check(&files);
}

/// Renaming a type or a struct-typed member's type name does not change fingerprints, but
/// renaming a member does (lcm-gen's documented hash properties).
#[test]
fn fingerprint_properties() {
    let a = "package p; struct a_t { int32_t x; } struct b_t { a_t v; }";
    let b = "package p; struct z_t { int32_t x; } struct b_t { z_t v; }";
    let c = "package p; struct a_t { int32_t y; } struct b_t { a_t v; }";
    let fa = spine_lcmgen::TypeDb::from_sources(&[("a.lcm", a)]).unwrap();
    let fb = spine_lcmgen::TypeDb::from_sources(&[("b.lcm", b)]).unwrap();
    let fc = spine_lcmgen::TypeDb::from_sources(&[("c.lcm", c)]).unwrap();
    assert_eq!(fa.fingerprint("p.a_t"), fb.fingerprint("p.z_t"));
    assert_eq!(fa.fingerprint("p.b_t"), fb.fingerprint("p.b_t"));
    assert_ne!(fa.fingerprint("p.a_t"), fc.fingerprint("p.a_t"));
    assert_ne!(fa.fingerprint("p.b_t"), fc.fingerprint("p.b_t"));
    // consts do not enter the hash
    let d = "package p; struct a_t { const int8_t K = 3; int32_t x; }";
    let fd = spine_lcmgen::TypeDb::from_sources(&[("d.lcm", d)]).unwrap();
    assert_eq!(fa.fingerprint("p.a_t"), fd.fingerprint("p.a_t"));
}

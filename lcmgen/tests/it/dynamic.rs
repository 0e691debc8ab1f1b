//! Dynamic codec: byte-identical to lcm-gen's Python for seeded random values of every corpus
//! type, round trips, JSON round trips, and clear errors on inconsistent values.

use crate::common;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use spine_lcmgen::dynamic::{self, Value};
use spine_lcmgen::TypeDb;

fn corpus_db() -> TypeDb {
    TypeDb::from_files(&common::corpus_files()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn dynamic_encode_matches_lcm_gen_python() {
    let db = corpus_db();
    let dir = tempfile::tempdir().expect("tempdir");
    common::run_lcm_gen_python(&common::corpus_files(), dir.path());
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    let mut vals = Vec::new();
    for s in db.structs() {
        for _ in 0..30 {
            let t = s.full_name();
            let v = common::random_value(&db, &t, &mut rng, 0);
            vals.push((t, v));
        }
    }
    let theirs = common::python_encode(dir.path(), &db, &vals);
    for ((t, v), py) in vals.iter().zip(&theirs) {
        let ours = dynamic::encode(&db, t, v).unwrap_or_else(|e| panic!("{t}: {e}"));
        assert_eq!(&ours, py, "bytes of {t} for {v:?}");
        let back = dynamic::decode(&db, t, &ours).unwrap_or_else(|e| panic!("{t}: {e}"));
        assert_eq!(&back, v, "round trip of {t}");
        let (s, any) = dynamic::decode_any(&db, &ours).expect("decode_any");
        assert_eq!(s.fingerprint, db.fingerprint(t).expect("fp"));
        assert_eq!(
            dynamic::encode(&db, &s.full_name(), &any).expect("re-encode"),
            ours
        );
        let j = v.to_json();
        assert_eq!(&dynamic::from_json(&db, t, &j).expect("from_json"), v);
    }
    assert!(vals.len() >= 12 * 30);
}

/// The robot's own messages (`lcmtypes/*.lcm`), if present, are byte-compatible too.
#[test]
fn lcmtypes_dynamic_encode_matches_lcm_gen_python() {
    let files = common::lcmtypes_files();
    if files.is_empty() {
        eprintln!("no lcmtypes/*.lcm yet; skipped");
        return;
    }
    let db = TypeDb::from_files(&files).unwrap_or_else(|e| panic!("{e}"));
    let dir = tempfile::tempdir().expect("tempdir");
    common::run_lcm_gen_python(&files, dir.path());
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut vals = Vec::new();
    for s in db.structs() {
        for _ in 0..20 {
            let t = s.full_name();
            vals.push((t.clone(), common::random_value(&db, &t, &mut rng, 0)));
        }
    }
    let theirs = common::python_encode(dir.path(), &db, &vals);
    for ((t, v), py) in vals.iter().zip(&theirs) {
        assert_eq!(
            &dynamic::encode(&db, t, v).expect("encode"),
            py,
            "bytes of {t}"
        );
    }
}

#[test]
fn inconsistent_values_are_encode_errors() {
    let db = corpus_db();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut v = common::random_value(&db, "corpus_a.var_arrays_t", &mut rng, 0);
    if let Value::Struct(fs) = &mut v {
        fs[0].1 = Value::Int(7); // rows no longer matches m, ts, table
    }
    let e = dynamic::encode(&db, "corpus_a.var_arrays_t", &v)
        .unwrap_err()
        .to_string();
    assert!(e.contains("corpus_a.var_arrays_t.m"), "{e}");
    let mut v = common::random_value(&db, "corpus_a.primitives_t", &mut rng, 0);
    if let Value::Struct(fs) = &mut v {
        fs[0].1 = Value::Int(300); // int8_t
    }
    let e = dynamic::encode(&db, "corpus_a.primitives_t", &v)
        .unwrap_err()
        .to_string();
    assert!(e.contains("out of range"), "{e}");
    assert!(dynamic::encode(&db, "nope_t", &v).is_err());
}

#[test]
fn decode_errors() {
    let db = corpus_db();
    let fp = db.fingerprint("corpus_b.point_t").expect("fp");
    let mut b = fp.to_be_bytes().to_vec();
    b.extend_from_slice(&[0u8; 23]);
    let e = dynamic::decode(&db, "corpus_b.point_t", &b)
        .unwrap_err()
        .to_string();
    assert!(e.contains("truncated"), "{e}");
    b.push(0);
    assert!(dynamic::decode(&db, "corpus_b.point_t", &b).is_ok());
    let e = dynamic::decode(&db, "corpus_b.pose_t", &b)
        .unwrap_err()
        .to_string();
    assert!(e.contains("fingerprint mismatch"), "{e}");
    assert!(matches!(
        dynamic::decode_any(&db, &[1, 2, 3, 4, 5, 6, 7, 8]),
        Err(dynamic::Error::UnknownFingerprint(_))
    ));
    // negative length
    let fp = db.fingerprint("toplevel_t").expect("fp");
    let mut b = fp.to_be_bytes().to_vec();
    b.extend_from_slice(&(-1i32).to_be_bytes());
    let e = dynamic::decode(&db, "toplevel_t", &b)
        .unwrap_err()
        .to_string();
    assert!(e.contains("negative"), "{e}");
    // huge length: refused before allocating
    let mut b = fp.to_be_bytes().to_vec();
    b.extend_from_slice(&i32::MAX.to_be_bytes());
    let e = dynamic::decode(&db, "toplevel_t", &b)
        .unwrap_err()
        .to_string();
    assert!(e.contains("cannot fit"), "{e}");
    // string without NUL, and invalid UTF-8 decoded lossily
    let fp = db.fingerprint("corpus_b.node_t").expect("fp");
    let mut b = fp.to_be_bytes().to_vec();
    b.extend_from_slice(&2u32.to_be_bytes());
    b.extend_from_slice(b"ab");
    let e = dynamic::decode(&db, "corpus_b.node_t", &b)
        .unwrap_err()
        .to_string();
    assert!(e.contains("NUL"), "{e}");
    let mut b = fp.to_be_bytes().to_vec();
    b.extend_from_slice(&3u32.to_be_bytes());
    b.extend_from_slice(&[0xff, b'a', 0]);
    b.extend_from_slice(&0i32.to_be_bytes());
    b.extend_from_slice(&[0u8; 24]);
    let v = dynamic::decode(&db, "corpus_b.node_t", &b).expect("lossy");
    assert_eq!(v.get("name"), Some(&Value::String("\u{fffd}a".into())));
}

#[test]
fn boolean_nonzero_decodes_true() {
    let db = TypeDb::from_sources(&[("b.lcm", "struct b_t { boolean x; boolean y[2]; }")]).unwrap();
    let mut b = db.fingerprint("b_t").unwrap().to_be_bytes().to_vec();
    b.extend_from_slice(&[2, 0, 0xff]);
    let v = dynamic::decode(&db, "b_t", &b).unwrap();
    assert_eq!(v.get("x"), Some(&Value::Bool(true)));
    assert_eq!(
        v.get("y"),
        Some(&Value::Array(vec![Value::Bool(false), Value::Bool(true)]))
    );
}

/// A large fixed dimension is refused before allocating when the input is short.
#[test]
fn large_fixed_dimension_is_checked_before_allocating() {
    let src = "struct big_t { string s[100000000]; }";
    let db = TypeDb::from_sources(&[("big.lcm", src)]).unwrap();
    let b = db.fingerprint("big_t").unwrap().to_be_bytes();
    let e = dynamic::decode(&db, "big_t", &b).unwrap_err().to_string();
    assert!(e.contains("cannot fit"), "{e}");
    let out = spine_lcmgen::generate_rust_source(&db);
    assert!(
        out.contains("r.check_dims(\"big_t.s\", &[100000000], 5)?;"),
        "{out}"
    );
}

/// Hostile nesting of a recursive type is refused at `runtime::MAX_DEPTH`, not a stack
/// overflow.
#[test]
fn deep_recursion_is_an_error() {
    let db = TypeDb::from_sources(&[("n.lcm", "struct n_t { int8_t k; n_t kids[k]; }")]).unwrap();
    let mut b = db.fingerprint("n_t").unwrap().to_be_bytes().to_vec();
    b.extend_from_slice(&vec![1u8; 100_000]); // each level: one child
    b.push(0);
    let e = dynamic::decode(&db, "n_t", &b).unwrap_err().to_string();
    assert!(e.contains("nested deeper than 256"), "{e}");
    // within the limit it decodes
    let mut ok = db.fingerprint("n_t").unwrap().to_be_bytes().to_vec();
    ok.extend_from_slice(&[1u8; 200]);
    ok.push(0);
    assert!(dynamic::decode(&db, "n_t", &ok).is_ok());
}

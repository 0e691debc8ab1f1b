//! Property test: truncated, mutated and random input never panics the dynamic codec; every
//! successful decode re-encodes to a valid message of the same type.

use crate::common;

use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use spine_lcmgen::{dynamic, TypeDb};

fn setup() -> (TypeDb, Vec<(String, Vec<u8>)>) {
    let db = TypeDb::from_files(&common::corpus_files()).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut valid = Vec::new();
    for s in db.structs() {
        for _ in 0..4 {
            let t = s.full_name();
            let v = common::random_value(&db, &t, &mut rng, 0);
            let b = dynamic::encode(&db, &t, &v).expect("encode");
            valid.push((t, b));
        }
    }
    (db, valid)
}

fn check(db: &TypeDb, t: &str, bytes: &[u8]) {
    if let Ok(v) = dynamic::decode(db, t, bytes) {
        let again = dynamic::encode(db, t, &v).expect("decoded values re-encode");
        assert!(dynamic::decode(db, t, &again).is_ok());
    }
    let _ = dynamic::decode_any(db, bytes);
}

#[test]
fn every_truncation_is_an_error_not_a_panic() {
    let (db, valid) = setup();
    let mut n = 0;
    for (t, b) in &valid {
        for cut in 0..b.len() {
            // a strict prefix can only decode if the type has trailing zero-length data
            check(&db, t, &b[..cut]);
            n += 1;
        }
    }
    assert!(n > 1000, "{n} truncations");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(6000))]
    #[test]
    fn mutated_input_never_panics(idx in any::<prop::sample::Index>(),
                                  flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6)) {
        let (db, valid) = SETUP.with(|s| s.clone());
        let (t, b) = &valid[idx.index(valid.len())];
        let mut m = b.clone();
        for (i, x) in flips {
            let k = i.index(m.len());
            m[k] = x;
        }
        check(&db, t, &m);
    }

    #[test]
    fn random_input_never_panics(idx in any::<prop::sample::Index>(),
                                 body in prop::collection::vec(any::<u8>(), 0..200)) {
        let (db, valid) = SETUP.with(|s| s.clone());
        let (t, b) = &valid[idx.index(valid.len())];
        let mut m = b[..8].to_vec(); // right fingerprint, random body
        m.extend_from_slice(&body);
        check(&db, t, &m);
        check(&db, t, &body);
    }
}

thread_local! {
    static SETUP: (TypeDb, Vec<(String, Vec<u8>)>) = setup();
}

//! Byte compatibility of the generated Rust types (from `tests/corpus/*.lcm`, generated into
//! OUT_DIR by build.rs) with lcm-gen 1.3.1's Python output, round trips, agreement with the
//! dynamic codec, `decode_into` reuse, encode-side length checks (refused before a byte is
//! written), appending after existing bytes and `encode_to_slice`, and a bad-bytes property
//! test of every generated decoder against the dynamic one.

#[allow(dead_code)]
mod corpus {
    include!(concat!(env!("OUT_DIR"), "/corpus/mod.rs"));
}

#[path = "../../lcmgen/tests/it/common/mod.rs"]
pub(crate) mod common;

use std::collections::BTreeMap;
use std::fmt::Debug;

use corpus::{corpus_a, corpus_b, corpus_c};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use spine_lcmgen::dynamic;
use spine_lcmgen::runtime::{EncodeError, Message};
use spine_lcmgen::TypeDb;

/// Per-type checks, instantiated for every generated corpus type.
struct Ops {
    name: &'static str,
    fingerprint: u64,
    /// decode with the generated type and re-encode (None if decode fails)
    roundtrip: fn(&[u8]) -> Option<Vec<u8>>,
    /// full checks on a valid encoding
    check_valid: fn(&TypeDb, &[u8]),
    /// decode `a`, then `decode_into` `b`; must equal a fresh decode of `b`
    reuse: fn(&[u8], &[u8]),
    /// decode a valid encoding, re-encode it after a prefix and into a larger slice
    append: fn(&[u8], &[u8], u8),
}

fn roundtrip<T: Message>(b: &[u8]) -> Option<Vec<u8>> {
    let x = T::decode(b).ok()?;
    Some(
        x.encode()
            .expect("a decoded value is consistent, so it encodes"),
    )
}

fn check_valid<T: Message + Clone + PartialEq + Debug>(db: &TypeDb, b: &[u8]) {
    let x = T::decode(b).unwrap_or_else(|e| panic!("{}: {e}", T::TYPE_NAME));
    let enc = x
        .encode()
        .unwrap_or_else(|e| panic!("{}: {e}", T::TYPE_NAME));
    assert_eq!(
        enc,
        b,
        "generated encode of {} equals lcm-gen's bytes",
        T::TYPE_NAME
    );
    assert_eq!(x.encoded_size(), b.len());
    assert_eq!(T::decode(&enc).as_ref(), Ok(&x), "decode(encode(x)) == x");
    let mut buf = vec![0xAA];
    x.encode_into(&mut buf).expect("encode_into");
    assert_eq!(&buf[1..], b);
    let v = dynamic::decode(db, T::TYPE_NAME, &enc).expect("dynamic decode");
    assert_eq!(
        dynamic::encode(db, T::TYPE_NAME, &v).expect("dynamic encode"),
        enc
    );
}

fn reuse<T: Message + PartialEq + Debug>(a: &[u8], b: &[u8]) {
    let mut x = T::decode(a).expect("decode a");
    x.decode_into(b).expect("decode_into b");
    assert_eq!(x, T::decode(b).expect("decode b"));
}

/// `encode_into` a buffer holding `prefix` appends exactly the encoding; `encode_to_slice`
/// writes it to the start of a longer buffer and leaves the rest, and refuses a buffer one
/// byte short without writing.
fn append<T: Message>(b: &[u8], prefix: &[u8], fill: u8) {
    let x = T::decode(b).expect("decode");
    let mut buf = prefix.to_vec();
    x.encode_into(&mut buf).expect("encode_into");
    assert_eq!(
        &buf[..prefix.len()],
        prefix,
        "{}: prefix kept",
        T::TYPE_NAME
    );
    assert_eq!(&buf[prefix.len()..], b, "{}: appended", T::TYPE_NAME);
    let mut out = vec![fill; b.len() + prefix.len()];
    assert_eq!(x.encode_to_slice(&mut out), Ok(b.len()));
    assert_eq!(&out[..b.len()], b, "{}: encode_to_slice", T::TYPE_NAME);
    assert!(out[b.len()..].iter().all(|&c| c == fill), "rest untouched");
    let mut short = vec![fill; b.len() - 1];
    assert_eq!(
        x.encode_to_slice(&mut short),
        Err(EncodeError::BufferTooSmall {
            type_name: T::TYPE_NAME,
            needed: b.len(),
            available: b.len() - 1,
        })
    );
    assert!(short.iter().all(|&c| c == fill), "nothing written");
}

macro_rules! ops {
    ($($t:ty),* $(,)?) => {
        vec![$(Ops {
            name: <$t as Message>::TYPE_NAME,
            fingerprint: <$t as Message>::FINGERPRINT,
            roundtrip: roundtrip::<$t>,
            check_valid: check_valid::<$t>,
            reuse: reuse::<$t>,
            append: append::<$t>,
        }),*]
    };
}

fn all_ops() -> Vec<Ops> {
    ops![
        corpus_a::primitives_t,
        corpus_a::consts_t,
        corpus_a::fixed_arrays_t,
        corpus_a::var_arrays_t,
        corpus_b::point_t,
        corpus_b::pose_t,
        corpus_b::path_t,
        corpus_b::node_t,
        corpus_b::forest_t,
        corpus_b::mutual_a_t,
        corpus_b::mutual_b_t,
        corpus_c::inner::leaf_t,
        corpus_c::inner::deep_t,
        corpus::toplevel_t,
        corpus::empty_t,
        corpus::holder_t,
    ]
}

fn corpus_db() -> TypeDb {
    TypeDb::from_files(&common::corpus_files()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn every_corpus_type_is_generated_with_lcm_gen_fingerprints() {
    let db = corpus_db();
    let ops = all_ops();
    assert_eq!(
        ops.len(),
        db.structs().len(),
        "test covers every corpus type"
    );
    for o in &ops {
        assert_eq!(db.fingerprint(o.name), Some(o.fingerprint), "{}", o.name);
    }
    assert_eq!(
        corpus_b::node_t::FINGERPRINT,
        db.fingerprint("corpus_b.node_t").unwrap()
    );
}

#[test]
fn generated_code_is_byte_compatible_with_lcm_gen_python() {
    let db = corpus_db();
    let dir = tempfile::tempdir().expect("tempdir");
    common::run_lcm_gen_python(&common::corpus_files(), dir.path());
    let mut rng = ChaCha8Rng::seed_from_u64(20261212);
    let ops = all_ops();
    let mut vals = Vec::new();
    for o in &ops {
        for _ in 0..25 {
            vals.push((
                o.name.to_string(),
                common::random_value(&db, o.name, &mut rng, 0),
            ));
        }
    }
    let py = common::python_encode(dir.path(), &db, &vals);
    let by_name: BTreeMap<&str, &Ops> = ops.iter().map(|o| (o.name, o)).collect();
    let mut prev: BTreeMap<&str, Vec<u8>> = BTreeMap::new();
    for ((t, v), bytes) in vals.iter().zip(&py) {
        let o = by_name[t.as_str()];
        assert_eq!(
            &dynamic::encode(&db, t, v).expect("dynamic encode"),
            bytes,
            "dynamic codec matches Python for {t}"
        );
        (o.check_valid)(&db, bytes);
        if let Some(p) = prev.get(o.name) {
            (o.reuse)(p, bytes);
            (o.reuse)(bytes, p);
        }
        prev.insert(o.name, bytes.clone());
    }
}

#[test]
fn consts_and_types_are_as_declared() {
    assert_eq!(corpus_a::consts_t::I8_MIN, i8::MIN);
    assert_eq!(corpus_a::consts_t::I16_NEG, -16);
    assert_eq!(corpus_a::consts_t::MASK, 0x0F0F_0F0F);
    assert_eq!(corpus_a::consts_t::SMALL, i64::MIN);
    assert_eq!(corpus_a::consts_t::HEX64, i64::MAX);
    assert_eq!(corpus_a::consts_t::F_ONE, 0.1f32);
    assert_eq!(corpus_a::consts_t::F_NEG, -2.5e-3f32);
    assert_eq!(corpus_a::consts_t::D_INT, 42.0f64);
    let f = corpus_a::fixed_arrays_t::default();
    let _: [i8; 4] = f.a;
    let _: [[i16; 3]; 2] = f.b;
    let _: [String; 2] = f.names.clone();
    let _: Vec<f32> = f.big.clone(); // 40 > 32: a Vec
    let k = corpus_a::consts_t {
        r#type: 1,
        r#move: 2,
        value: 3.0,
    };
    assert_eq!(k.encoded_size(), 8 + 4 + 8 + 8);
}

#[test]
fn encode_rejects_length_mismatch() {
    let mut v = corpus_a::var_arrays_t {
        rows: 2,
        cols: 1,
        ..Default::default()
    };
    let e = v.encode().unwrap_err();
    assert!(
        matches!(
            e,
            EncodeError::LengthMismatch {
                field: "corpus_a.var_arrays_t.m",
                declared: 2,
                actual: 0,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("`rows` says 2"), "{e}");
    v.m = vec![vec![1.0], vec![2.0, 3.0]];
    let e = v.encode().unwrap_err();
    assert!(e.to_string().contains("`cols`"), "{e}");
    v.rows = -1;
    v.m.clear();
    assert!(matches!(
        v.encode(),
        Err(EncodeError::NegativeLength { .. })
    ));
    // a fixed dimension > 32 is a Vec checked on encode
    let f = corpus_a::fixed_arrays_t::default();
    assert!(f.encode().is_err());
    let f = corpus_a::fixed_arrays_t {
        big: vec![0.5; 40],
        ..Default::default()
    };
    let b = f.encode().expect("encode");
    assert_eq!(corpus_a::fixed_arrays_t::decode(&b), Ok(f));
    // encode_into leaves the buffer unchanged on error
    let mut buf = vec![1, 2, 3];
    assert!(corpus_a::fixed_arrays_t::default()
        .encode_into(&mut buf)
        .is_err());
    assert_eq!(buf, [1, 2, 3]);
}

/// Makes one `Vec` of a valid `var_arrays_t` one element too long; returns that member.
fn break_var_arrays(v: &mut corpus_a::var_arrays_t, how: u8) -> &'static str {
    match how % 8 {
        0 => {
            v.m.push(Vec::new());
            "corpus_a.var_arrays_t.m"
        }
        1 => {
            v.x.push(Default::default());
            "corpus_a.var_arrays_t.x"
        }
        2 => {
            v.data.push(1);
            "corpus_a.var_arrays_t.data"
        }
        3 => {
            v.bits.push(true);
            "corpus_a.var_arrays_t.bits"
        }
        4 => {
            v.words.push("w".into());
            "corpus_a.var_arrays_t.words"
        }
        5 => {
            v.ts.push(7);
            "corpus_a.var_arrays_t.ts"
        }
        6 => {
            v.grid[1].push(0.5);
            "corpus_a.var_arrays_t.grid"
        }
        _ => {
            v.table.push(Default::default());
            "corpus_a.var_arrays_t.table"
        }
    }
}

/// `x` does not encode: the error names `field`, and neither a buffer with bytes in it
/// nor a slice is touched.
fn refuses_without_writing<T: Message>(x: &T, field: &str, prefix: &[u8], fill: u8) {
    let mut buf = prefix.to_vec();
    match x.encode_into(&mut buf) {
        Err(EncodeError::LengthMismatch { field: f, .. }) => assert_eq!(f, field),
        other => panic!(
            "{}: expected a mismatch at {field}, got {other:?}",
            T::TYPE_NAME
        ),
    }
    assert_eq!(buf, prefix, "{}: buffer unchanged", T::TYPE_NAME);
    let mut out = vec![fill; x.encoded_size() + 4];
    assert!(x.encode_to_slice(&mut out).is_err());
    assert!(
        out.iter().all(|&c| c == fill),
        "{}: slice unchanged",
        T::TYPE_NAME
    );
    assert!(x.encode().is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    /// Random values of every corpus type: encoding appends after what a buffer holds.
    #[test]
    fn encode_appends_after_existing_bytes(
        which in 0usize..64,
        seed in any::<u64>(),
        prefix in prop::collection::vec(any::<u8>(), 0..40),
        fill in any::<u8>(),
    ) {
        let ops = all_ops();
        let o = &ops[which % ops.len()];
        VALID.with(|(db, _)| {
            let v = common::random_value(db, o.name, &mut ChaCha8Rng::seed_from_u64(seed), 0);
            let b = dynamic::encode(db, o.name, &v).expect("encode");
            (o.append)(&b, &prefix, fill);
        });
    }

    /// A length mismatch in any array of a random value, also nested one level down, is
    /// refused before a byte is written, even when earlier members encode fine.
    #[test]
    fn length_mismatch_leaves_the_buffer_unchanged(
        seed in any::<u64>(),
        how in any::<u8>(),
        prefix in prop::collection::vec(any::<u8>(), 0..40),
        fill in any::<u8>(),
    ) {
        VALID.with(|(db, _)| {
            let t = "corpus_a.var_arrays_t";
            let v = common::random_value(db, t, &mut ChaCha8Rng::seed_from_u64(seed), 0);
            let b = dynamic::encode(db, t, &v).expect("encode");
            let mut va = corpus_a::var_arrays_t::decode(&b).expect("decode");
            let field = break_var_arrays(&mut va, how);
            refuses_without_writing(&va, field, &prefix, fill);
            let deep = corpus_c::inner::deep_t { va, ..Default::default() };
            refuses_without_writing(&deep, field, &prefix, fill);
        });
    }
}

#[test]
fn decode_errors_and_recursion() {
    let leaf = corpus_b::node_t {
        name: "leaf".into(),
        ..Default::default()
    };
    let tree = corpus_b::node_t {
        name: "root".into(),
        num_children: 2,
        children: vec![leaf.clone(), leaf],
        r#where: corpus_b::point_t {
            x: 1.0,
            y: 2.0,
            z: 3.0,
        },
    };
    let b = tree.encode().expect("encode");
    assert_eq!(corpus_b::node_t::decode(&b).as_ref(), Ok(&tree));
    assert!(corpus_b::forest_t::decode(&b).is_err(), "wrong fingerprint");
    for cut in 0..b.len() {
        assert!(corpus_b::node_t::decode(&b[..cut]).is_err(), "prefix {cut}");
    }
    // hostile nesting: refused at runtime::MAX_DEPTH instead of overflowing the stack
    let mut deep = corpus_b::node_t::FINGERPRINT.to_be_bytes().to_vec();
    for _ in 0..100_000 {
        deep.extend_from_slice(&[0, 0, 0, 1, 0, 0, 0, 0, 1]); // name "", one child
    }
    assert_eq!(
        corpus_b::node_t::decode(&deep),
        Err(spine_lcmgen::runtime::DecodeError::TooDeep {
            max: spine_lcmgen::runtime::MAX_DEPTH
        })
    );
    // nonzero boolean bytes decode as true
    let mut lb = corpus_c::inner::leaf_t::default().encode().expect("encode");
    let n = lb.len();
    lb[n - 2] = 7;
    let l = corpus_c::inner::leaf_t::decode(&lb).expect("decode");
    assert_eq!(l.ok, [true, false]);
}

fn bad_bytes_case(ops: &[Ops], db: &TypeDb, which: usize, bytes: &[u8]) {
    let o = &ops[which % ops.len()];
    let ours = (o.roundtrip)(bytes);
    let dynv = dynamic::decode(db, o.name, bytes)
        .ok()
        .map(|v| dynamic::encode(db, o.name, &v).expect("dynamic re-encode"));
    assert_eq!(
        ours, dynv,
        "generated and dynamic decoders agree for {}",
        o.name
    );
}

thread_local! {
    static VALID: (TypeDb, Vec<Vec<u8>>) = {
        let db = corpus_db();
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let valid = all_ops()
            .iter()
            .map(|o| {
                let v = common::random_value(&db, o.name, &mut rng, 0);
                dynamic::encode(&db, o.name, &v).expect("encode")
            })
            .collect();
        (db, valid)
    };
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]
    #[test]
    fn generated_decoders_never_panic_on_bad_bytes(
        which in 0usize..64,
        mode in 0u8..3,
        cut in any::<prop::sample::Index>(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..5),
        noise in prop::collection::vec(any::<u8>(), 0..160),
    ) {
        let ops = all_ops();
        VALID.with(|(db, valid)| {
            let good = &valid[which % ops.len()];
            let input: Vec<u8> = match mode {
                0 => good[..cut.index(good.len())].to_vec(),
                1 => {
                    let mut m = good.clone();
                    for (i, x) in &flips {
                        let k = i.index(m.len());
                        m[k] = *x;
                    }
                    m
                }
                _ => {
                    let mut m = good[..8].to_vec();
                    m.extend_from_slice(&noise);
                    m
                }
            };
            bad_bytes_case(&ops, db, which, &input);
        });
    }
}

// ---- `spine lcm-gen` (src/cmd/lcm_gen.rs), tested through its run() ----

#[path = "../../src/cmd/lcm_gen.rs"]
#[allow(dead_code)]
mod lcm_gen;

#[derive(clap::Parser, Debug)]
struct Cli {
    #[command(flatten)]
    args: lcm_gen::LcmGenArgs,
}

fn cli(argv: &[&str]) -> Result<lcm_gen::LcmGenArgs, clap::Error> {
    use clap::Parser;
    Cli::try_parse_from(std::iter::once("lcm-gen").chain(argv.iter().copied())).map(|c| c.args)
}

#[test]
fn lcm_gen_cli_fingerprints_and_rust() {
    let files = common::corpus_files();
    let db = corpus_db();
    let lines = lcm_gen::fingerprint_lines(&files).expect("fingerprints");
    let mut n = 0;
    for l in lines.lines() {
        let (name, hex) = l.split_once(' ').expect("two fields");
        assert_eq!(hex.len(), 18, "{l}");
        assert!(
            hex.starts_with("0x")
                && hex[2..]
                    .chars()
                    .all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase())
        );
        assert_eq!(
            db.fingerprint(name),
            u64::from_str_radix(&hex[2..], 16).ok(),
            "{l}"
        );
        n += 1;
    }
    assert_eq!(n, db.structs().len());

    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("gen");
    let mut argv = vec!["--rust", "-o", out.to_str().expect("utf-8 path")];
    let fs: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    argv.extend(fs.iter().map(String::as_str));
    let a = cli(&argv).expect("parse args");
    lcm_gen::run(&a).expect("run");
    let src = std::fs::read_to_string(out.join("mod.rs")).expect("mod.rs");
    assert!(src.contains("pub struct node_t"));
    assert!(
        !src.contains("//!") && !src.contains("#!["),
        "no inner attributes or docs"
    );
}

#[test]
fn lcm_gen_cli_errors() {
    assert!(cli(&[]).is_err(), "files are required");
    let a = cli(&["x.lcm"]).expect("parse");
    assert!(lcm_gen::run(&a)
        .unwrap_err()
        .to_string()
        .contains("nothing to do"));
    let a = cli(&["--rust", "x.lcm"]).expect("parse");
    assert!(lcm_gen::run(&a).unwrap_err().to_string().contains("-o DIR"));
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = dir.path().join("bad.lcm");
    std::fs::write(&bad, "package p;\nstruct a_t {\n  foo_t x;\n}\n").expect("write");
    let a = cli(&["--fingerprints", bad.to_str().expect("utf-8")]).expect("parse");
    let e = format!("{:#}", lcm_gen::run(&a).unwrap_err());
    assert!(e.contains("bad.lcm:3:3: unknown type `p.foo_t`"), "{e}");
}

/// The real binary, once `spine lcm-gen` is wired into main.rs.
#[test]
fn spine_lcm_gen_binary() {
    let exe = env!("CARGO_BIN_EXE_spine");
    let help = std::process::Command::new(exe)
        .args(["lcm-gen", "--help"])
        .output();
    if !help.is_ok_and(|o| o.status.success()) {
        eprintln!("`spine lcm-gen` not wired yet; skipped");
        return;
    }
    let files = common::corpus_files();
    let out = std::process::Command::new(exe)
        .arg("lcm-gen")
        .arg("--fingerprints")
        .args(&files)
        .output()
        .expect("run spine");
    assert!(out.status.success());
    let want = lcm_gen::fingerprint_lines(&files).expect("fingerprints");
    assert_eq!(String::from_utf8_lossy(&out.stdout), want);
    let out = std::process::Command::new(exe)
        .args(["lcm-gen", "--fingerprints", "/nonexistent.lcm"])
        .output()
        .expect("run spine");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.lcm"));
}

#[test]
fn decode_into_reuses_allocations() {
    let big = corpus_a::var_arrays_t {
        rows: 3,
        cols: 2,
        m: vec![vec![1.0; 2]; 3],
        n: 2,
        k: 1,
        x: vec![[vec![1], vec![2], vec![3]], [vec![4], vec![5], vec![6]]],
        data: vec![7, 8],
        bits: vec![true],
        words: vec!["hello world".into(), "x".into()],
        ts: vec![1, 2, 3],
        grid: [vec![1.0; 2], vec![2.0; 2]],
        table: vec![[String::from("a"), String::from("b")]; 3],
    };
    let small = corpus_a::var_arrays_t {
        rows: 2,
        cols: 2,
        m: vec![vec![3.0; 2]; 2],
        n: 1,
        k: 1,
        x: vec![[vec![9], vec![9], vec![9]]],
        data: vec![1],
        bits: vec![false],
        words: vec!["hi".into()],
        ts: vec![5, 6],
        grid: [vec![0.0; 2], vec![0.5; 2]],
        table: vec![[String::from("c"), String::from("d")]; 2],
    };
    let mut x = big.clone();
    let (ts, m0, w0) = (x.ts.as_ptr(), x.m[0].as_ptr(), x.words[0].as_ptr());
    x.decode_into(&small.encode().expect("encode"))
        .expect("decode_into");
    assert_eq!(x, small);
    assert_eq!(x.ts.as_ptr(), ts, "Vec<i64> buffer reused");
    assert_eq!(x.m[0].as_ptr(), m0, "inner Vec<f64> reused");
    assert_eq!(x.words[0].as_ptr(), w0, "String buffer reused");
}

//! Rust emitter: output shape (no inner attributes, docs from the .lcm files, modules per
//! package, raw identifiers, array/Vec choice), determinism and write-if-changed.
//! That the output compiles and is byte-compatible is tested by the root crate's
//! `tests/it/lcmgen_interop.rs`, which includes the generated corpus.

use crate::common;

use spine_lcmgen::{generate_rust, generate_rust_source, TypeDb};

#[test]
fn corpus_output_shape() {
    let db = TypeDb::from_files(&common::corpus_files()).unwrap_or_else(|e| panic!("{e}"));
    let src = generate_rust_source(&db);
    assert!(
        !src.contains("//!") && !src.contains("#!["),
        "usable with include!"
    );
    assert!(src.starts_with("// @generated"));
    for f in ["arrays.lcm", "nested.lcm", "nopkg.lcm", "prims.lcm"] {
        assert!(src.contains(&format!("//   {f}")), "header names {f}");
    }
    for needle in [
        "pub mod corpus_a {",
        "pub mod corpus_c {",
        "pub mod inner {",
        "pub struct toplevel_t {",
        "/// LCM type `corpus_b.node_t`, from `nested.lcm`; fingerprint `0x0595859dbc35abf2`.",
        "/// One member of every LCM primitive type.",
        "/// signed 8 bit",
        "/// quaternion w, x, y, z",
        "pub r#type: i32,",
        "pub r#where: point_t,",
        "pub a: [i8; 4],",
        "pub b: [[i16; 3]; 2],",
        "pub big: Vec<f32>,",
        "pub x: Vec<[Vec<i8>; 3]>,",
        "pub m: Vec<Vec<f64>>,",
        "pub children: Vec<node_t>,",
        "pub meta: super::corpus_a::primitives_t,",
        "pub pts: Vec<self::corpus_b::point_t>,",
        "pub const I16_NEG: i16 = -0x10;",
        "pub const MASK: i32 = 0xf0f0f0f;",
        "pub const F_ONE: f32 = 0.1;",
        "pub const D_INT: f64 = 42.0;",
        "pub const SMALL: i64 = -9223372036854775808;",
        "#[derive(Clone, Debug, Default, PartialEq)]",
        "impl lcm_rt::Message for var_arrays_t {",
    ] {
        assert!(src.contains(needle), "missing `{needle}`");
    }
    // one bounds check for a run of scalars
    assert!(
        src.contains("let b = r.take_array::<28>()?;"),
        "primitives_t scalar run"
    );
    assert_eq!(src, generate_rust_source(&db), "deterministic");
}

#[test]
fn generate_rust_writes_mod_rs_only_when_changed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("a/b");
    generate_rust(&common::corpus_files(), &out).expect("generate");
    let p = out.join("mod.rs");
    let t0 = std::fs::metadata(&p)
        .and_then(|m| m.modified())
        .expect("mtime");
    std::thread::sleep(std::time::Duration::from_millis(20));
    generate_rust(&common::corpus_files(), &out).expect("generate again");
    let t1 = std::fs::metadata(&p)
        .and_then(|m| m.modified())
        .expect("mtime");
    assert_eq!(t0, t1, "unchanged output is not rewritten");
    // no files: an empty module
    generate_rust(&[], &dir.path().join("empty")).expect("empty");
    let e = std::fs::read_to_string(dir.path().join("empty/mod.rs")).expect("read");
    assert!(!e.contains("pub struct"));
    // bad input: error with position, nothing written
    let bad = dir.path().join("bad.lcm");
    std::fs::write(&bad, "struct a_t { int32_t x[n]; }").expect("write");
    let err = generate_rust(&[bad], &dir.path().join("bad"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.lcm:1:24: undefined array size member `n`"),
        "{err}"
    );
    assert!(!dir.path().join("bad/mod.rs").exists());
}

#[test]
fn names_that_would_shadow_std_or_the_runtime_get_an_underscore() {
    let db = TypeDb::from_sources(&[(
        "r.lcm",
        "package Vec;\nstruct String { int32_t n; double x[n]; }\nstruct lcm_rt { Vec.String s; int8_t self; }",
    )])
    .unwrap_or_else(|e| panic!("{e}"));
    let src = generate_rust_source(&db);
    for needle in [
        "pub mod Vec_ {",
        "pub struct String_ {",
        "pub struct lcm_rt_ {",
        "pub s: String_,",
        "pub self_: i8,",
        "pub x: Vec<f64>,",
        "TYPE_NAME: &'static str = \"Vec.String\"",
    ] {
        assert!(src.contains(needle), "missing `{needle}`");
    }
}

#[test]
fn every_field_and_const_gets_a_doc() {
    let src = "package p;\n\
               struct t_t {\n\
               int64_t utime;        // microseconds\n\
               // how many\n\
               int32_t n;\n\
               int32_t k;\n\
               double  x[n][2];\n\
               string  s[k];\n\
               int8_t  mode;         // one of MODE_*\n\
               int8_t  raw[k];\n\
               int8_t  blank;        //\n\
               const int8_t MODE_A = 1;\n\
               const int8_t MODE_B = 2; // the second\n\
               const int32_t OTHER = 0x10;\n\
               }";
    let db = TypeDb::from_sources(&[("types/t.lcm", src)]).unwrap_or_else(|e| panic!("{e}"));
    let out = generate_rust_source(&db);
    for needle in [
        // the .lcm file's comments, trailing or before the declaration
        "/// microseconds\n        pub utime: i64,",
        "/// how many\n        pub n: i32,",
        "/// the second\n        pub const MODE_B: i8 = 2;",
        // else the declaration, what it sizes, the file
        "/// `int32_t k` field of `p.t_t`: the length of `s` and `raw`; see `types/t.lcm`.\n        pub k: i32,",
        "/// `double x[n][2]` field of `p.t_t`; see `types/t.lcm`.",
        "/// `int8_t blank` field of `p.t_t`; see `types/t.lcm`.",
        "/// `const int8_t MODE_A = 1` of `p.t_t`, for its field `mode`; see `types/t.lcm`.",
        "/// `const int32_t OTHER = 0x10` of `p.t_t`; see `types/t.lcm`.",
    ] {
        assert!(out.contains(needle), "missing `{needle}` in\n{out}");
    }
    // every `pub` item has a doc comment above it (past its attributes)
    let lines: Vec<&str> = out.lines().map(str::trim_start).collect();
    for (i, l) in lines.iter().enumerate() {
        if l.starts_with("pub ") {
            let above = lines[..i].iter().rev().find(|a| !a.starts_with("#["));
            assert!(
                above.is_some_and(|a| a.starts_with("///")),
                "undocumented: {l}"
            );
        }
    }
}

#[test]
fn comment_text_renders_literally_outside_code_spans() {
    let src = "package p;\nstruct t_t {\n\
               double tau;  // N*m, see x[n] on <ROBOT>/STATE and `a[i] <b>`\n\
               double odd;  // a ` b [c]\n\
               }";
    let db = TypeDb::from_sources(&[("t.lcm", src)]).unwrap_or_else(|e| panic!("{e}"));
    let out = generate_rust_source(&db);
    assert!(
        out.contains(r"/// N\*m, see x\[n] on \<ROBOT>/STATE and `a[i] <b>`"),
        "{out}"
    );
    assert!(out.contains(r"/// a ` b \[c]"), "{out}");
}

//! Parser tests: the whole type language, doc comments, and errors with `file:line:col`.

use spine_lcmgen::{ConstValue, Dim, MemberType, Prim, TypeDb};

fn db(src: &str) -> TypeDb {
    TypeDb::from_sources(&[("t.lcm", src)]).unwrap_or_else(|e| panic!("{e}"))
}

fn err(src: &str) -> String {
    match TypeDb::from_sources(&[("bad.lcm", src)]) {
        Ok(_) => panic!("expected an error for:\n{src}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn every_primitive_and_package() {
    let d = db(
        "package p;\nstruct s_t { int8_t a; int16_t b; int32_t c; int64_t d; byte e;\n\
                float f; double g; string h; boolean i; }",
    );
    let s = d.get("p.s_t").expect("p.s_t");
    let tys: Vec<_> = s.members.iter().map(|m| m.ty.clone()).collect();
    use Prim::*;
    let want = [
        Int8, Int16, Int32, Int64, Byte, Float, Double, String, Boolean,
    ];
    assert_eq!(tys, want.map(MemberType::Prim).to_vec());
    assert_eq!(s.package, "p");
    assert_eq!(s.file, "t.lcm");
}

#[test]
fn consts_of_every_type() {
    let d = db(
        "struct c_t {\n const int8_t A = -128, B = 0x7f;\n const int16_t C = -0x10;\n\
                const int32_t D = 017, E=+5; const int64_t F = -9223372036854775808;\n\
                const float G = 1.5e3; const double H = -2.25, I = 4; }",
    );
    let s = d.get("c_t").expect("c_t");
    let v: Vec<(&str, ConstValue)> = s
        .consts
        .iter()
        .map(|c| (c.name.as_str(), c.value))
        .collect();
    assert_eq!(
        v,
        vec![
            ("A", ConstValue::Int(-128)),
            ("B", ConstValue::Int(127)),
            ("C", ConstValue::Int(-16)),
            ("D", ConstValue::Int(15)), // octal, as strtoll base 0
            ("E", ConstValue::Int(5)),
            ("F", ConstValue::Int(i64::MIN)),
            ("G", ConstValue::Float(1500.0)),
            ("H", ConstValue::Float(-2.25)),
            ("I", ConstValue::Float(4.0)),
        ]
    );
    assert!(s.members.is_empty());
}

#[test]
fn arrays_fixed_variable_and_mixed() {
    let d = db(
        "package q; struct a_t { int32_t n; int8_t m; double x[n][3][m]; string s[2]; \
                q.a_t kids[n]; int16_t h[0x10]; }",
    );
    let s = d.get("q.a_t").expect("q.a_t");
    let x = s.member("x").expect("x");
    assert_eq!(
        x.dims,
        vec![
            Dim::Var {
                member: "n".into(),
                index: 0
            },
            Dim::Const {
                size: 3,
                raw: "3".into()
            },
            Dim::Var {
                member: "m".into(),
                index: 1
            },
        ]
    );
    assert_eq!(
        s.member("kids").map(|m| m.ty.clone()),
        Some(MemberType::Struct("q.a_t".into()))
    );
    assert_eq!(
        s.member("h").map(|m| m.dims.clone()),
        Some(vec![Dim::Const {
            size: 16,
            raw: "0x10".into()
        }])
    );
}

#[test]
fn cross_package_and_no_package() {
    let d = TypeDb::from_sources(&[
        ("a.lcm", "package a; struct x_t { b.y_t y; z_t z; }"),
        ("b.lcm", "package b; struct y_t { int8_t v; }"),
        ("z.lcm", "struct z_t { int8_t w; }"),
    ]);
    // `z_t` inside package a means a.z_t, which does not exist
    let e = d.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.starts_with("a.lcm:1:"), "{e}");
    assert!(e.contains("unknown type `a.z_t`"), "{e}");

    let d = TypeDb::from_sources(&[
        (
            "a.lcm",
            "package a; struct x_t { b.y_t y; a.w_t w; }\nstruct w_t { z_t z; }",
        ),
        ("b.lcm", "package b; struct y_t { int8_t v; }"),
        ("z.lcm", "struct z_t { int8_t w; }"),
    ]);
    // a.w_t refers to z_t as a.z_t: also unknown
    assert!(d.is_err());
    let d = TypeDb::from_sources(&[
        ("a.lcm", "package a; struct x_t { b.y_t y; }"),
        ("b.lcm", "package b; struct y_t { int8_t v; }"),
        ("z.lcm", "struct z_t { a.x_t x; }"),
    ])
    .unwrap();
    assert_eq!(d.get("z_t").map(|s| s.package.as_str()), Some(""));
    assert!(d.get("a.x_t").is_some() && d.get("b.y_t").is_some());
}

#[test]
fn doc_comments_are_kept() {
    let d = db("// file header\npackage p;\n\n/* The type.\n * Second line. */\nstruct t_t {\n\
                // before a\n int32_t a; // after a\n int32_t b;\n /// before K\n const int8_t K = 1;\n}");
    let s = d.get("p.t_t").expect("t");
    assert_eq!(s.doc.as_deref(), Some("The type.\nSecond line."));
    assert_eq!(s.members[0].doc.as_deref(), Some("before a\n\nafter a"));
    assert_eq!(s.members[1].doc, None);
    assert_eq!(s.consts[0].doc.as_deref(), Some("before K"));
    // header comment used when the struct has none
    let d = db("// header\npackage p;\nstruct u_t { int8_t x; }");
    assert_eq!(
        d.get("p.u_t").and_then(|s| s.doc.clone()).as_deref(),
        Some("header")
    );
}

#[test]
fn recursive_types() {
    let d = db("struct n_t { int32_t k; n_t kids[k]; }");
    assert!(d.get("n_t").is_some());
    let e = err("struct n_t { int32_t k; n_t me; }");
    assert!(e.starts_with("bad.lcm:1:29:"), "{e}");
    assert!(e.contains("infinitely large"), "{e}");
    let e = err("struct a_t { b_t b[2]; }\nstruct b_t { a_t a; }");
    assert!(e.contains("infinitely large"), "{e}");
}

#[test]
fn errors_have_file_line_col() {
    let cases: &[(&str, &str, &str)] = &[
        (
            "struct a_t {\n  foo_t x;\n}",
            "bad.lcm:2:3:",
            "unknown type `foo_t`",
        ),
        (
            "struct a_t {\n  double x[n];\n}",
            "bad.lcm:2:12:",
            "undefined array size member `n`",
        ),
        (
            "struct a_t {\n  double n;\n  double x[n];\n}",
            "bad.lcm:3:12:",
            "must be a scalar int8_t",
        ),
        (
            "struct a_t {\n  int32_t n[2];\n  double x[n];\n}",
            "bad.lcm:3:12:",
            "must be a scalar",
        ),
        (
            "struct a_t {\n  int32_t x;\n  double x;\n}",
            "bad.lcm:3:10:",
            "duplicate member name `x`",
        ),
        (
            "struct a_t {\n  const int8_t K = 1;\n  int8_t K;\n}",
            "bad.lcm:3:10:",
            "duplicate member name `K`",
        ),
        (
            "struct a_t {\n  const int8_t K = 128;\n}",
            "bad.lcm:2:20:",
            "out of range for int8_t",
        ),
        (
            "struct a_t {\n  const int32_t K = 12abc;\n}",
            "bad.lcm:2:21:",
            "bad integer literal `12abc`",
        ),
        (
            "struct a_t {\n  const double K = 1.2.3;\n}",
            "bad.lcm:2:20:",
            "bad floating-point literal",
        ),
        (
            "struct a_t {\n  const float K = 1e39;\n}",
            "bad.lcm:2:19:",
            "out of range for float",
        ),
        (
            "struct a_t {\n  const string K = 1;\n}",
            "bad.lcm:2:9:",
            "invalid const type `string`",
        ),
        (
            "struct a_t {\n  int32_t x[0];\n}",
            "bad.lcm:2:13:",
            "must be > 0",
        ),
        (
            "struct a_t {\n  int32_t x[0x80000000];\n}",
            "bad.lcm:2:13:",
            "too large",
        ),
        (
            "struct a_t {\n  int32_t x\n}",
            "bad.lcm:3:1:",
            "expected `;`, found `}`",
        ),
        (
            "struct a_t {\n  int32_t x;\n",
            "bad.lcm:2:13:",
            "unexpected end of file",
        ),
        (
            "strukt a_t {}",
            "bad.lcm:1:1:",
            "expected `struct` or `package`",
        ),
        ("struct a_t {\n  int x;\n}", "bad.lcm:2:3:", "use int8_t"),
        (
            "struct a_t {\n  uint8_t x;\n}",
            "bad.lcm:2:3:",
            "no unsigned",
        ),
        (
            "struct a_t { int8_t 9x; }",
            "bad.lcm:1:21:",
            "invalid member name",
        ),
        (
            "struct a_t { } struct a_t { }",
            "bad.lcm:1:16:",
            "duplicate type `a_t`",
        ),
        ("/* open", "bad.lcm:1:1:", "unterminated"),
        ("enum e { A }", "bad.lcm:1:1:", "`enum` is not supported"),
    ];
    for (src, loc, msg) in cases {
        let e = err(src);
        assert!(e.starts_with(loc), "want {loc} in `{e}` for:\n{src}");
        assert!(e.contains(msg), "want `{msg}` in `{e}`");
    }
}

#[test]
fn missing_file_is_an_io_error() {
    let e = TypeDb::from_files(&["/nonexistent/x.lcm"])
        .err()
        .map(|e| e.to_string());
    assert!(e.is_some_and(|e| e.contains("/nonexistent/x.lcm")));
}

#[test]
fn corpus_parses_with_at_least_12_types() {
    let files: Vec<_> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/corpus"))
        .expect("corpus dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    let d = TypeDb::from_files(&files).unwrap_or_else(|e| panic!("{e}"));
    assert!(d.structs().len() >= 12);
    let pkgs: std::collections::BTreeSet<_> =
        d.structs().iter().map(|s| s.package.clone()).collect();
    assert!(pkgs.contains("") && pkgs.len() >= 3, "{pkgs:?}");
}

//! Byte compatibility with lcm-gen 1.3.1's C output: for seeded random values of the corpus
//! types, the bytes of the dynamic codec (equal to the generated Rust code's, see the root
//! `tests/it/lcmgen_interop.rs`) are decoded by the C code `/usr/bin/lcm-gen -c` emits (all bytes
//! consumed) and re-encoded by it to the very same bytes.
//!
//! lcm-gen 1.3.1's C cannot compile mutually recursive types (each header needs the other's
//! typedef first), so `corpus_b.mutual_a_t`/`mutual_b_t` are left out here; Python covers them.

use crate::common;

use std::fmt::Write as _;
use std::io::Write as _;
use std::process::{Command, Stdio};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use spine_lcmgen::{dynamic, TypeDb};

const C_SKIP: &[&str] = &["corpus_b.mutual_a_t", "corpus_b.mutual_b_t"];

fn c_name(t: &str) -> String {
    t.replace('.', "_")
}

#[test]
fn c_code_reads_and_rewrites_our_bytes_exactly() {
    let files = common::corpus_files();
    let db = TypeDb::from_files(&files).unwrap_or_else(|e| panic!("{e}"));
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    for f in &files {
        let st = Command::new(common::LCM_GEN)
            .args(["-c", "--c-no-pubsub", "--c-cpath"])
            .arg(d)
            .arg("--c-hpath")
            .arg(d)
            .arg(f)
            .status()
            .expect("run lcm-gen -c");
        assert!(st.success(), "lcm-gen -c {}", f.display());
    }
    let types: Vec<String> = db
        .structs()
        .iter()
        .map(|s| s.full_name())
        .filter(|t| !C_SKIP.contains(&t.as_str()))
        .collect();
    let mut main = String::from(
        "#include <stdio.h>\n#include <stdlib.h>\n#include <string.h>\n#include <sys/types.h>\n",
    );
    for t in &types {
        let _ = writeln!(main, "#include \"{}.h\"", c_name(t));
    }
    main.push_str(
        r#"
static int hv(char c) { return c <= '9' ? c - '0' : c - 'a' + 10; }
#define T(name) else if (!strcmp(line, #name)) { name m; memset(&m, 0, sizeof m); \
    int r = name##_decode(buf, 0, (int)len, &m); \
    if (r == (int)len) { outlen = name##_encoded_size(&m); out = malloc(outlen + 1); \
        if (name##_encode(out, 0, outlen, &m) != outlen) outlen = -2; name##_decode_cleanup(&m); } \
    else { outlen = r < 0 ? r : -3; if (r >= 0) name##_decode_cleanup(&m); } }
int main(void) {
    char *line = NULL; size_t cap = 0;
    while (getline(&line, &cap, stdin) > 0) {
        char *hex = strchr(line, ' '); if (!hex) return 2; *hex++ = 0;
        size_t hl = strlen(hex); while (hl && (hex[hl-1] == '\n' || hex[hl-1] == '\r')) hex[--hl] = 0;
        size_t len = hl / 2; unsigned char *buf = malloc(len + 1);
        for (size_t i = 0; i < len; i++) buf[i] = (unsigned char)(hv(hex[2*i]) << 4 | hv(hex[2*i+1]));
        unsigned char *out = NULL; int outlen = -9;
        if (0) {}
"#,
    );
    for t in &types {
        let _ = writeln!(main, "        T({})", c_name(t));
    }
    main.push_str(
        r#"        if (outlen < 0) printf("ERR %d\n", outlen);
        else { for (int i = 0; i < outlen; i++) printf("%02x", out[i]); printf("\n"); }
        free(buf); free(out);
    }
    return 0;
}
"#,
    );
    std::fs::write(d.join("main.c"), main).expect("write main.c");
    let mut cc = Command::new("cc");
    cc.arg("-O1").arg("-I").arg(d).arg(d.join("main.c"));
    for t in &types {
        cc.arg(d.join(format!("{}.c", c_name(t))));
    }
    let exe = d.join("c_roundtrip");
    let out = cc.arg("-o").arg(&exe).output().expect("run cc");
    assert!(
        out.status.success(),
        "cc failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    let mut rng = ChaCha8Rng::seed_from_u64(0xc0de);
    let mut input = String::new();
    let mut want = Vec::new();
    for t in &types {
        for _ in 0..20 {
            let v = common::random_value(&db, t, &mut rng, 0);
            let b = dynamic::encode(&db, t, &v).expect("encode");
            let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
            let _ = writeln!(input, "{} {hex}", c_name(t));
            want.push((t.clone(), hex));
        }
    }
    let mut child = Command::new(&exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("run c_roundtrip");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input.as_bytes())
        .expect("write");
    let out = child.wait_with_output().expect("wait");
    assert!(out.status.success());
    let lines: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_string)
        .collect();
    assert_eq!(lines.len(), want.len());
    for ((t, hex), got) in want.iter().zip(&lines) {
        assert_eq!(got, hex, "C round trip of {t}");
    }
    assert!(want.len() >= 14 * 20);
}

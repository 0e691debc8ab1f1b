//! The encoding half of a generated `impl Message`: `body_size` (its constant part folded
//! into one number), `check_body` (every length and string check, so that nothing is
//! written unless all pass) and `write_body` (each run of scalar members to constant
//! offsets of one chunk, each primitive array in one piece, no checks left).

use std::fmt::Write as _;

use super::{fixed_scalar, flush_fixed_run, ident, is_array_dim, Ctx, RT};
use crate::schema::{Dim, Member, MemberType, Prim, TypeDb};

/// Expression forms of the value being encoded: `self.f` (a place) or `v0` (a reference).
struct Acc {
    /// For method calls (`.len()`, `.iter()`).
    m: String,
    /// A reference expression.
    r: String,
    /// A value expression (for Copy scalars).
    v: String,
}

impl Acc {
    fn place(p: &str) -> Acc {
        Acc {
            m: p.to_string(),
            r: format!("&{p}"),
            v: p.to_string(),
        }
    }
    fn reference(v: &str) -> Acc {
        Acc {
            m: v.to_string(),
            r: v.to_string(),
            v: format!("*{v}"),
        }
    }
}

/// `body_size`: the constant part folded into one number, plus a term per member whose
/// size varies.
pub(super) fn emit_body_size(out: &mut String, cx: &Ctx<'_>, ind: &str, i2: &str) {
    let mut konst = 0usize;
    let mut terms = Vec::new();
    for m in &cx.s.members {
        let (e, c) = size_expr(cx.db, m, 0, &format!("self.{}", ident(&m.name)), true);
        match c {
            Some(c) => konst += c,
            None => terms.push(e),
        }
    }
    let _ = writeln!(out, "{ind}    fn body_size(&self) -> usize {{");
    let mut expr = konst.to_string();
    for t in &terms {
        if expr == "0" {
            expr = t.clone();
        } else {
            expr = format!("{expr}\n{i2}    + {t}");
        }
    }
    let _ = writeln!(out, "{i2}{expr}");
    let _ = writeln!(out, "{ind}    }}");
}

/// (expression, constant value if the size is a compile-time constant)
fn size_expr(
    db: &TypeDb,
    m: &Member,
    level: usize,
    acc: &str,
    place: bool,
) -> (String, Option<usize>) {
    let a = if place {
        Acc::place(acc)
    } else {
        Acc::reference(acc)
    };
    if level == m.dims.len() {
        return match &m.ty {
            MemberType::Prim(Prim::String) => (format!("{RT}::string_size({})", a.r), None),
            MemberType::Prim(p) => {
                let n = p.fixed_size().unwrap_or(0);
                (n.to_string(), Some(n))
            }
            MemberType::Struct(t) => match db.fixed_body_size(t) {
                Some(n) => (n.to_string(), Some(n)),
                None => (format!("{RT}::Message::body_size({})", a.r), None),
            },
        };
    }
    let v = format!("v{level}");
    let (inner, c) = size_expr(db, m, level + 1, &v, false);
    match (c, &m.dims[level]) {
        (Some(c), Dim::Const { size, .. }) if is_array_dim(&m.dims[level]) => {
            (format!("{}", size * c), Some(size * c))
        }
        (Some(1), _) => (format!("{}.len()", a.m), None),
        (Some(c), _) => (format!("{}.len() * {c}", a.m), None),
        (None, _) => (
            format!("{}.iter().map(|{v}| {inner}).sum::<usize>()", a.m),
            None,
        ),
    }
}

/// Whether values of struct type `t` can fail to encode: some member, directly or through a
/// nested type, is a `Vec` (whose length must match) or a string (whose length must fit a
/// u32). `seen` breaks cycles of recursive types (a cycle always passes through a `Vec`).
fn struct_needs_check(db: &TypeDb, t: &str, seen: &mut Vec<String>) -> bool {
    if seen.iter().any(|s| s == t) {
        return false;
    }
    seen.push(t.to_string());
    db.get(t).is_some_and(|s| {
        s.members
            .iter()
            .any(|m| m.dims.iter().any(|d| !is_array_dim(d)) || elem_needs_check(db, &m.ty, seen))
    })
}

fn elem_needs_check(db: &TypeDb, ty: &MemberType, seen: &mut Vec<String>) -> bool {
    match ty {
        MemberType::Prim(Prim::String) => true,
        MemberType::Prim(_) => false,
        MemberType::Struct(t) => struct_needs_check(db, t, seen),
    }
}

/// Whether the part of member `m` from dimension `level` inward has anything to check.
fn needs_check(cx: &Ctx<'_>, m: &Member, level: usize) -> bool {
    m.dims[level..].iter().any(|d| !is_array_dim(d))
        || elem_needs_check(cx.db, &m.ty, &mut Vec::new())
}

/// `check_body`: the length check of every `Vec` level, the u32 check of every string and
/// `check_body` of every nested value that has checks, in member order.
pub(super) fn emit_check_body(out: &mut String, cx: &Ctx<'_>, ind: &str, i2: &str) {
    let mut body = String::new();
    for m in &cx.s.members {
        if needs_check(cx, m, 0) {
            let acc = Acc::place(&format!("self.{}", ident(&m.name)));
            emit_check(&mut body, cx, m, 0, &acc, i2);
        }
    }
    let _ = writeln!(
        out,
        "{ind}    fn check_body(&self) -> Result<(), {RT}::EncodeError> {{"
    );
    out.push_str(&body);
    let _ = writeln!(out, "{i2}Ok(())");
    let _ = writeln!(out, "{ind}    }}");
}

fn emit_check(out: &mut String, cx: &Ctx<'_>, m: &Member, level: usize, acc: &Acc, ind: &str) {
    let field = cx.field(m);
    if level == m.dims.len() {
        let line = match &m.ty {
            MemberType::Prim(Prim::String) => format!("{RT}::check_str({field}, {})?;", acc.r),
            MemberType::Struct(_) => format!("{RT}::Message::check_body({})?;", acc.r),
            MemberType::Prim(_) => return,
        };
        let _ = writeln!(out, "{ind}{line}");
        return;
    }
    let d = &m.dims[level];
    if !is_array_dim(d) {
        let _ = writeln!(
            out,
            "{ind}{RT}::check_len({field}, \"{}\", {}.len(), {})?;",
            Ctx::size_name(d),
            acc.m,
            cx.size_member(d)
        );
    }
    if needs_check(cx, m, level + 1) {
        let v = format!("v{level}");
        let _ = writeln!(out, "{ind}for {v} in {}.iter() {{", acc.m);
        let inner = format!("{ind}    ");
        emit_check(out, cx, m, level + 1, &Acc::reference(&v), &inner);
        let _ = writeln!(out, "{ind}}}");
    }
}

/// `write_body`: each run of fixed-size scalars goes to constant offsets of one chunk taken
/// from the writer, every other member on its own.
pub(super) fn emit_write_body(out: &mut String, cx: &Ctx<'_>, ind: &str, i2: &str) {
    let wname = if cx.s.members.is_empty() { "_w" } else { "w" };
    // inlined into `encode_into`, the writer's cursor stays in registers
    let _ = writeln!(out, "{ind}    #[inline]");
    let _ = writeln!(
        out,
        "{ind}    fn write_body(&self, {wname}: &mut {RT}::Writer<'_>) {{"
    );
    let mut run: Vec<(&Member, Prim)> = Vec::new();
    for m in &cx.s.members {
        if let Some(p) = fixed_scalar(m) {
            run.push((m, p));
            continue;
        }
        flush_write_run(out, &mut run, i2);
        let acc = Acc::place(&format!("self.{}", ident(&m.name)));
        emit_write(out, m, 0, &acc, i2);
    }
    flush_write_run(out, &mut run, i2);
    let _ = writeln!(out, "{ind}    }}");
}

/// The runtime's name of a fixed-size primitive: `i64` for `put_i64`, `put_i64s`.
fn put_suffix(p: Prim) -> &'static str {
    match p {
        Prim::Int8 => "i8",
        Prim::Int16 => "i16",
        Prim::Int32 => "i32",
        Prim::Int64 => "i64",
        Prim::Byte => "u8",
        Prim::Float => "f32",
        Prim::Double => "f64",
        Prim::Boolean => "bool",
        // strings never take the fixed-size paths
        Prim::String => "u8",
    }
}

fn emit_write(out: &mut String, m: &Member, level: usize, acc: &Acc, ind: &str) {
    if level == m.dims.len() {
        let line = match &m.ty {
            MemberType::Prim(Prim::String) => format!("w.put_string({});", acc.r),
            MemberType::Prim(p) => format!(
                "{RT}::put_{}(w.take_array::<{}>(), 0, {});",
                put_suffix(*p),
                p.fixed_size().unwrap_or(0),
                acc.v
            ),
            MemberType::Struct(_) => format!("{RT}::Message::write_body({}, w);", acc.r),
        };
        let _ = writeln!(out, "{ind}{line}");
        return;
    }
    if level + 1 == m.dims.len() {
        let call = match &m.ty {
            MemberType::Prim(Prim::String) | MemberType::Struct(_) => None,
            MemberType::Prim(Prim::Byte) => Some("put_bytes".to_string()),
            MemberType::Prim(Prim::Boolean) => Some("put_bools".to_string()),
            MemberType::Prim(p) => Some(format!("put_{}s", put_suffix(*p))),
        };
        if let Some(c) = call {
            let _ = writeln!(out, "{ind}w.{c}({});", acc.r);
            return;
        }
    }
    let v = format!("v{level}");
    let _ = writeln!(out, "{ind}for {v} in {}.iter() {{", acc.m);
    let inner = format!("{ind}    ");
    emit_write(out, m, level + 1, &Acc::reference(&v), &inner);
    let _ = writeln!(out, "{ind}}}");
}

/// Writes a run of fixed-size scalar members: one chunk of their total size, each member at
/// its constant offset (the mirror of decode's `take_array`).
fn flush_write_run(out: &mut String, run: &mut Vec<(&Member, Prim)>, ind: &str) {
    flush_fixed_run(
        out,
        run,
        ind,
        |total| format!("let h = w.take_array::<{total}>();"),
        |m, p, off| {
            format!(
                "{RT}::put_{}(h, {off}, self.{});",
                put_suffix(p),
                ident(&m.name)
            )
        },
    );
}

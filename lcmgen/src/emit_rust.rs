//! Rust emitter: one `pub mod` per package (nested for dotted packages), one struct per LCM
//! type with its consts, `FINGERPRINT`, and an impl of [`crate::runtime::Message`] (its
//! encoding half is emitted by the `encode` submodule, decoding here).
//! The output is meant for `include!` inside a module, so it has no inner attributes.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::schema::{Const, ConstValue, Dim, Member, MemberType, Prim, StructDef, TypeDb};
use crate::Error;

mod encode;

/// Fixed dimensions up to this size become Rust arrays `[T; N]` (Default stays derivable);
/// larger ones become a `Vec` whose length is checked on encode.
pub const MAX_ARRAY_LEN: usize = 32;

const RT: &str = "lcm_rt";
const ALLOW: &str =
    "#[allow(non_camel_case_types, non_snake_case, non_upper_case_globals, clippy::all)]";

/// The `.lcm` files directly in `dir`, sorted by name (for build scripts).
pub fn lcm_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    files.sort();
    Ok(files)
}

/// Parses `files` and writes `out_dir/mod.rs` (creating `out_dir`). The file is only
/// rewritten when its content changes. An empty file list gives an empty module.
pub fn generate_rust(files: &[PathBuf], out_dir: &Path) -> Result<(), Error> {
    let db = TypeDb::from_files(files)?;
    let src = generate_rust_source(&db);
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let path = out_dir.join("mod.rs");
    if std::fs::read_to_string(&path).ok().as_deref() == Some(src.as_str()) {
        return Ok(());
    }
    std::fs::write(&path, src).map_err(|e| Error::io(&path, e))
}

const KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "else", "enum", "extern", "false", "fn", "for", "if",
    "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return", "static",
    "struct", "trait", "true", "type", "unsafe", "use", "where", "while", "async", "await", "dyn",
    "abstract", "become", "box", "do", "final", "macro", "override", "priv", "typeof", "unsized",
    "virtual", "yield", "try", "gen",
];

/// A Rust identifier for an LCM name: raw identifier for keywords.
fn ident(s: &str) -> String {
    if matches!(s, "self" | "Self" | "super" | "crate" | "_") {
        format!("{s}_")
    } else if KEYWORDS.contains(&s) {
        format!("r#{s}")
    } else {
        s.to_string()
    }
}

/// Names the generated code itself uses; a struct or package of that name gets a trailing `_`
/// so it cannot shadow them.
const RESERVED_TYPES: &[&str] = &[
    "Vec", "String", "Result", "Ok", "Err", "Default", "Option", "Some", "None", "bool", "i8",
    "i16", "i32", "i64", "u8", "u32", "u64", "f32", "f64", "usize", "lcm_rt",
];

/// A Rust identifier for an LCM struct or package name.
fn type_ident(s: &str) -> String {
    if RESERVED_TYPES.contains(&s) {
        format!("{s}_")
    } else {
        ident(s)
    }
}

fn file_name(f: &str) -> String {
    Path::new(f)
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| f.to_string())
}

fn prim_rust(p: Prim) -> &'static str {
    match p {
        Prim::Int8 => "i8",
        Prim::Int16 => "i16",
        Prim::Int32 => "i32",
        Prim::Int64 => "i64",
        Prim::Byte => "u8",
        Prim::Float => "f32",
        Prim::Double => "f64",
        Prim::String => "String",
        Prim::Boolean => "bool",
    }
}

fn getter(p: Prim) -> &'static str {
    match p {
        Prim::Int8 => "get_i8",
        Prim::Int16 => "get_i16",
        Prim::Int32 => "get_i32",
        Prim::Int64 => "get_i64",
        Prim::Byte => "get_u8",
        Prim::Float => "get_f32",
        Prim::Double => "get_f64",
        Prim::Boolean => "get_bool",
        Prim::String => unreachable_string(),
    }
}

// strings never take the fixed-size paths; keep the match total without panicking code
fn unreachable_string() -> &'static str {
    "get_u8"
}

fn is_array_dim(d: &Dim) -> bool {
    matches!(d, Dim::Const { size, .. } if *size <= MAX_ARRAY_LEN)
}

fn pkg_segments(pkg: &str) -> Vec<String> {
    if pkg.is_empty() {
        Vec::new()
    } else {
        pkg.split('.').map(|s| s.to_string()).collect()
    }
}

/// Path from module `from` (package segments) to struct `full` (`pkg.name`).
fn type_path(from: &[String], full: &str) -> String {
    let (pkg, name) = full.rsplit_once('.').unwrap_or(("", full));
    if pkg_segments(pkg) == from {
        return type_ident(name);
    }
    let mut p = if from.is_empty() {
        "self::".to_string()
    } else {
        "super::".repeat(from.len())
    };
    for s in pkg_segments(pkg) {
        p.push_str(&type_ident(&s));
        p.push_str("::");
    }
    p.push_str(&type_ident(name));
    p
}

fn field_type(m: &Member, from: &[String]) -> String {
    let mut t = match &m.ty {
        MemberType::Prim(p) => prim_rust(*p).to_string(),
        MemberType::Struct(s) => type_path(from, s),
    };
    for d in m.dims.iter().rev() {
        t = match d {
            Dim::Const { size, .. } if *size <= MAX_ARRAY_LEN => format!("[{t}; {size}]"),
            _ => format!("Vec<{t}>"),
        };
    }
    t
}

/// Writes `///` lines. Outside code spans, `[`, `<` and `*` are backslash-escaped so that
/// comment text such as `x[n]`, `<ROBOT>` or `N*m` renders literally instead of as rustdoc
/// links, HTML tags or emphasis.
fn doc_lines(out: &mut String, indent: &str, doc: &str) {
    for l in doc.lines() {
        if l.is_empty() {
            let _ = writeln!(out, "{indent}///");
        } else {
            let _ = writeln!(out, "{indent}/// {}", escape_doc_line(l));
        }
    }
}

/// One line of comment text as Markdown that renders it literally: the parts between
/// pairs of backticks (code spans) as they are, the rest escaped. A line with an odd
/// number of backticks has no code span and is escaped whole.
fn escape_doc_line(l: &str) -> String {
    let parts: Vec<&str> = l.split('`').collect();
    let spans_balanced = parts.len() % 2 == 1;
    let mut out = String::with_capacity(l.len());
    for (i, part) in parts.iter().enumerate() {
        if i > 0 {
            out.push('`');
        }
        if spans_balanced && i % 2 == 1 {
            out.push_str(part);
        } else {
            for c in part.chars() {
                if matches!(c, '[' | '<' | '*') {
                    out.push('\\');
                }
                out.push(c);
            }
        }
    }
    out
}

/// The .lcm file of a type for the docs: its name with the folder it is in
/// (`lcmtypes/joint_state_t.lcm`), just its name when the path gives no folder.
fn source_ref(f: &str) -> String {
    let p = Path::new(f);
    match p.parent().and_then(Path::file_name) {
        Some(dir) => format!("{}/{}", dir.to_string_lossy(), file_name(f)),
        None => file_name(f),
    }
}

/// A member's declaration as the .lcm file writes it: `double value[num_joints]`.
fn member_decl(m: &Member) -> String {
    let ty = match &m.ty {
        MemberType::Prim(p) => p.lcm_name(),
        MemberType::Struct(t) => t.as_str(),
    };
    let mut d = format!("{ty} {}", m.name);
    for dim in &m.dims {
        let _ = write!(d, "[{}]", Ctx::size_name(dim));
    }
    d
}

/// A comment that has some text (an empty `//` documents nothing).
fn non_blank(doc: &Option<String>) -> Option<&str> {
    doc.as_deref().filter(|d| !d.trim().is_empty())
}

/// The doc of a field: the .lcm file's comment, else its declaration, its type and file,
/// and the arrays it sizes.
fn member_doc(cx: &Ctx<'_>, m: &Member) -> String {
    if let Some(d) = non_blank(&m.doc) {
        return d.to_owned();
    }
    let sized: Vec<String> =
        cx.s.members
            .iter()
            .filter(|a| {
                a.dims
                    .iter()
                    .any(|d| matches!(d, Dim::Var { member, .. } if *member == m.name))
            })
            .map(|a| format!("`{}`", a.name))
            .collect();
    let sizes = match sized.split_last() {
        None => String::new(),
        Some((last, [])) => format!(": the length of {last}"),
        Some((last, rest)) => format!(": the length of {} and {last}", rest.join(", ")),
    };
    format!(
        "`{}` field of `{}`{sizes}; see `{}`.",
        member_decl(m),
        cx.type_name,
        source_ref(&cx.s.file)
    )
}

/// The doc of a const: the .lcm file's comment, else its declaration, type and file, and
/// the field whose comment names its family (`one of MODE_*` for `MODE_TORQUE`).
fn const_doc(cx: &Ctx<'_>, c: &Const) -> String {
    if let Some(d) = non_blank(&c.doc) {
        return d.to_owned();
    }
    let family = c
        .name
        .split_once('_')
        .map(|(prefix, _)| format!("{prefix}_*"));
    let field = family.and_then(|f| {
        cx.s.members
            .iter()
            .find(|m| m.doc.as_deref().is_some_and(|d| d.contains(&f)))
    });
    let of_field = match field {
        Some(m) => format!(", for its field `{}`", m.name),
        None => String::new(),
    };
    format!(
        "`const {} {} = {}` of `{}`{of_field}; see `{}`.",
        c.ty.lcm_name(),
        c.name,
        c.raw,
        cx.type_name,
        source_ref(&cx.s.file)
    )
}

#[derive(Default)]
struct ModNode<'a> {
    types: Vec<&'a StructDef>,
    children: BTreeMap<String, ModNode<'a>>,
}

/// Generates the whole `mod.rs` text for a database.
pub fn generate_rust_source(db: &TypeDb) -> String {
    let mut out = String::new();
    out.push_str("// @generated by lcmgen (spine) from LCM type definitions; do not edit.\n");
    out.push_str("// Sources:\n");
    for f in db.files() {
        let _ = writeln!(out, "//   {}", file_name(f));
    }
    out.push('\n');
    let mut root = ModNode::default();
    let mut sorted: Vec<&StructDef> = db.structs().iter().collect();
    sorted.sort_by_key(|s| s.full_name());
    for s in sorted {
        let mut node = &mut root;
        for seg in pkg_segments(&s.package) {
            node = node.children.entry(seg).or_default();
        }
        node.types.push(s);
    }
    emit_node(&mut out, db, &root, &mut Vec::new());
    out
}

fn emit_node(out: &mut String, db: &TypeDb, node: &ModNode<'_>, path: &mut Vec<String>) {
    let ind = "    ".repeat(path.len());
    if !node.types.is_empty() {
        let _ = writeln!(out, "{ind}#[allow(unused_imports)]");
        let _ = writeln!(out, "{ind}use ::spine_lcmgen::runtime as {RT};");
        out.push('\n');
    }
    for s in &node.types {
        emit_struct(out, db, s, path, &ind);
    }
    for (name, child) in &node.children {
        let pkg = if path.is_empty() {
            name.clone()
        } else {
            format!("{}.{}", path.join("."), name)
        };
        let _ = writeln!(out, "{ind}/// LCM package `{pkg}`.");
        let _ = writeln!(out, "{ind}{ALLOW}");
        let _ = writeln!(out, "{ind}pub mod {} {{", type_ident(name));
        path.push(name.clone());
        emit_node(out, db, child, path);
        path.pop();
        let _ = writeln!(out, "{ind}}}");
        out.push('\n');
    }
}

fn const_literal(ty: Prim, raw: &str, v: ConstValue) -> String {
    match v {
        ConstValue::Int(i) => {
            let body = raw.trim_start_matches(['-', '+']);
            if body.starts_with("0x") || body.starts_with("0X") {
                let sign = if i < 0 { "-" } else { "" };
                format!("{sign}0x{:x}", i.unsigned_abs())
            } else {
                i.to_string()
            }
        }
        ConstValue::Float(f) => {
            if ty == Prim::Float {
                format!("{:?}", f as f32)
            } else {
                format!("{f:?}")
            }
        }
    }
}

struct Ctx<'a> {
    type_name: String,
    s: &'a StructDef,
    db: &'a TypeDb,
}

impl Ctx<'_> {
    fn field(&self, m: &Member) -> String {
        format!("\"{}.{}\"", self.type_name, m.name)
    }
    fn size_member(&self, d: &Dim) -> String {
        match d {
            Dim::Var { member, .. } => {
                let sm = self.s.member(member);
                let is_i64 = matches!(sm.map(|m| &m.ty), Some(MemberType::Prim(Prim::Int64)));
                if is_i64 {
                    format!("self.{}", ident(member))
                } else {
                    format!("i64::from(self.{})", ident(member))
                }
            }
            Dim::Const { size, .. } => format!("{size}"),
        }
    }
    fn size_name(d: &Dim) -> String {
        match d {
            Dim::Var { member, .. } => member.clone(),
            Dim::Const { raw, .. } => raw.clone(),
        }
    }
    fn elem_min(&self, m: &Member) -> usize {
        match &m.ty {
            MemberType::Prim(Prim::String) => 5,
            MemberType::Prim(p) => p.fixed_size().unwrap_or(1),
            MemberType::Struct(t) => self.db.min_body_size(t).unwrap_or(0),
        }
    }
}

fn emit_struct(out: &mut String, db: &TypeDb, s: &StructDef, path: &[String], ind: &str) {
    let cx = Ctx {
        type_name: s.full_name(),
        s,
        db,
    };
    // inside a package module the `pub mod` carries the allow
    let allow = if path.is_empty() {
        format!("{ind}{ALLOW}\n")
    } else {
        String::new()
    };
    emit_struct_decl(out, &cx, path, ind, &allow);
    emit_inherent_consts(out, &cx, ind, &allow);
    emit_message_impl(out, &cx, ind, &allow);
}

/// The struct's docs, derives and fields.
fn emit_struct_decl(out: &mut String, cx: &Ctx<'_>, path: &[String], ind: &str, allow: &str) {
    let s = cx.s;
    let name = type_ident(&s.name);
    if let Some(d) = &s.doc {
        doc_lines(out, ind, d);
        let _ = writeln!(out, "{ind}///");
    }
    let _ = writeln!(
        out,
        "{ind}/// LCM type `{}`, from `{}`; fingerprint `{:#018x}`.",
        cx.type_name,
        file_name(&s.file),
        s.fingerprint
    );
    let _ = writeln!(out, "{ind}#[derive(Clone, Debug, Default, PartialEq)]");
    out.push_str(allow);
    if s.members.is_empty() {
        let _ = writeln!(out, "{ind}pub struct {name} {{}}");
    } else {
        let _ = writeln!(out, "{ind}pub struct {name} {{");
        for m in &s.members {
            doc_lines(out, &format!("{ind}    "), &member_doc(cx, m));
            let _ = writeln!(
                out,
                "{ind}    pub {}: {},",
                ident(&m.name),
                field_type(m, path)
            );
        }
        let _ = writeln!(out, "{ind}}}");
    }
    out.push('\n');
}

/// `FINGERPRINT` (unless the type declares a const of that name) and the type's consts.
fn emit_inherent_consts(out: &mut String, cx: &Ctx<'_>, ind: &str, allow: &str) {
    let s = cx.s;
    out.push_str(allow);
    let _ = writeln!(out, "{ind}impl {} {{", type_ident(&s.name));
    if !s.consts.iter().any(|c| c.name == "FINGERPRINT") {
        let _ = writeln!(
            out,
            "{ind}    /// The packed fingerprint of `{}` (first 8 bytes on the wire).",
            cx.type_name
        );
        let _ = writeln!(
            out,
            "{ind}    pub const FINGERPRINT: u64 = {:#018x};",
            s.fingerprint
        );
    }
    for c in &s.consts {
        doc_lines(out, &format!("{ind}    "), &const_doc(cx, c));
        let _ = writeln!(
            out,
            "{ind}    pub const {}: {} = {};",
            ident(&c.name),
            prim_rust(c.ty),
            const_literal(c.ty, &c.raw, c.value)
        );
    }
    let _ = writeln!(out, "{ind}}}");
    out.push('\n');
}

/// `impl Message`: the associated consts, `body_size`, `check_body`, `write_body` and
/// `decode_body`.
fn emit_message_impl(out: &mut String, cx: &Ctx<'_>, ind: &str, allow: &str) {
    let s = cx.s;
    let i2 = format!("{ind}        ");
    out.push_str(allow);
    let _ = writeln!(
        out,
        "{ind}impl {RT}::Message for {} {{",
        type_ident(&s.name)
    );
    let _ = writeln!(
        out,
        "{ind}    const FINGERPRINT: u64 = {:#018x};",
        s.fingerprint
    );
    let _ = writeln!(
        out,
        "{ind}    const TYPE_NAME: &'static str = \"{}\";",
        cx.type_name
    );
    let _ = writeln!(
        out,
        "{ind}    const MIN_BODY_SIZE: usize = {};",
        cx.db.min_body_size(&cx.type_name).unwrap_or(0)
    );
    out.push('\n');
    encode::emit_body_size(out, cx, ind, &i2);
    out.push('\n');
    encode::emit_check_body(out, cx, ind, &i2);
    out.push('\n');
    encode::emit_write_body(out, cx, ind, &i2);
    out.push('\n');
    emit_decode_body(out, cx, ind, &i2);
    let _ = writeln!(out, "{ind}}}");
    out.push('\n');
}

/// A fixed-size scalar member's primitive type (the members that runs group).
fn fixed_scalar(m: &Member) -> Option<Prim> {
    match &m.ty {
        MemberType::Prim(p) if m.dims.is_empty() && p.fixed_size().is_some() => Some(*p),
        _ => None,
    }
}

/// `decode_body`: runs of fixed-size scalars are read from one bounds-checked chunk,
/// every other member on its own.
fn emit_decode_body(out: &mut String, cx: &Ctx<'_>, ind: &str, i2: &str) {
    let rname = if cx.s.members.is_empty() { "_r" } else { "r" };
    let _ = writeln!(
        out,
        "{ind}    fn decode_body(&mut self, {rname}: &mut {RT}::Reader<'_>) -> Result<(), {RT}::DecodeError> {{"
    );
    let mut run: Vec<(&Member, Prim)> = Vec::new();
    for m in &cx.s.members {
        if let Some(p) = fixed_scalar(m) {
            run.push((m, p));
            continue;
        }
        flush_run(out, &mut run, i2);
        emit_decode_member(out, cx, m, i2);
    }
    flush_run(out, &mut run, i2);
    let _ = writeln!(out, "{i2}Ok(())");
    let _ = writeln!(out, "{ind}    }}");
}

fn flush_run(out: &mut String, run: &mut Vec<(&Member, Prim)>, ind: &str) {
    flush_fixed_run(
        out,
        run,
        ind,
        |total| format!("let b = r.take_array::<{total}>()?;"),
        |m, p, off| format!("self.{} = {RT}::{}(b, {off});", ident(&m.name), getter(p)),
    );
}

/// Emits a run of fixed-size scalar members as one chunk, for decode and encode alike:
/// `head(total size)`, then `line(member, type, constant offset)` for each member; empties
/// the run.
pub(crate) fn flush_fixed_run(
    out: &mut String,
    run: &mut Vec<(&Member, Prim)>,
    ind: &str,
    head: impl Fn(usize) -> String,
    line: impl Fn(&Member, Prim, usize) -> String,
) {
    if run.is_empty() {
        return;
    }
    let total: usize = run.iter().map(|(_, p)| p.fixed_size().unwrap_or(0)).sum();
    let _ = writeln!(out, "{ind}{}", head(total));
    let mut off = 0;
    for (m, p) in run.iter() {
        let _ = writeln!(out, "{ind}{}", line(m, *p, off));
        off += p.fixed_size().unwrap_or(0);
    }
    run.clear();
}

fn emit_decode_member(out: &mut String, cx: &Ctx<'_>, m: &Member, ind: &str) {
    let place = format!("self.{}", ident(&m.name));
    if m.dims.is_empty() {
        let line = match &m.ty {
            MemberType::Prim(Prim::String) => format!("r.string_into(&mut {place})?;"),
            MemberType::Struct(t) if cx.db.reaches(t, &cx.type_name) => {
                format!("r.nested(&mut {place})?;")
            }
            MemberType::Struct(_) => format!("{RT}::Message::decode_body(&mut {place}, r)?;"),
            MemberType::Prim(_) => String::new(), // handled by runs
        };
        let _ = writeln!(out, "{ind}{line}");
        return;
    }
    let field = cx.field(m);
    // any Vec level (variable, or fixed > MAX_ARRAY_LEN) is checked against the input first
    let has_var = m.dims.iter().any(|d| !is_array_dim(d));
    let _ = writeln!(out, "{ind}{{");
    let i1 = format!("{ind}    ");
    let mut sizes = Vec::new();
    for (k, d) in m.dims.iter().enumerate() {
        match d {
            Dim::Var { .. } => {
                let _ = writeln!(
                    out,
                    "{i1}let d{k} = {RT}::dim({field}, {})?;",
                    cx.size_member(d)
                );
                sizes.push(format!("d{k}"));
            }
            Dim::Const { size, .. } => sizes.push(size.to_string()),
        }
    }
    if has_var {
        let _ = writeln!(
            out,
            "{i1}r.check_dims({field}, &[{}], {})?;",
            sizes.join(", "),
            cx.elem_min(m)
        );
    }
    emit_decode_level(out, cx, m, 0, &place, &sizes, &i1);
    let _ = writeln!(out, "{ind}}}");
}

fn emit_decode_level(
    out: &mut String,
    cx: &Ctx<'_>,
    m: &Member,
    level: usize,
    acc: &str,
    sizes: &[String],
    ind: &str,
) {
    let d = &m.dims[level];
    let is_vec = !is_array_dim(d);
    let size = &sizes[level];
    let last = level + 1 == m.dims.len();
    if last {
        if let MemberType::Prim(p) = &m.ty {
            if let Some(sz) = p.fixed_size() {
                let bytes = if sz == 1 {
                    size.clone()
                } else {
                    format!("{size} * {sz}")
                };
                let _ = writeln!(out, "{ind}let b = r.take({bytes})?;");
                let g = getter(*p);
                let line = match (is_vec, p) {
                    (true, Prim::Byte) => format!("{acc}.clear();\n{ind}{acc}.extend_from_slice(b);"),
                    (true, Prim::Int8) => format!("{acc}.clear();\n{ind}{acc}.extend(b.iter().map(|&x| x as i8));"),
                    (true, Prim::Boolean) => format!("{acc}.clear();\n{ind}{acc}.extend(b.iter().map(|&x| x != 0));"),
                    (true, _) => format!(
                        "{acc}.clear();\n{ind}{acc}.extend(b.chunks_exact({sz}).map(|c| {RT}::{g}(c, 0)));"
                    ),
                    (false, Prim::Byte) => format!("{acc}.copy_from_slice(b);"),
                    (false, _) => format!(
                        "for (x, c) in {acc}.iter_mut().zip(b.chunks_exact({sz})) {{\n{ind}    *x = {RT}::{g}(c, 0);\n{ind}}}"
                    ),
                };
                let _ = writeln!(out, "{ind}{line}");
                return;
            }
        }
    }
    if is_vec {
        let _ = writeln!(out, "{ind}{acc}.resize_with({size}, Default::default);");
    }
    let v = format!("v{level}");
    let _ = writeln!(out, "{ind}for {v} in {acc}.iter_mut() {{");
    let i1 = format!("{ind}    ");
    if last {
        let line = match &m.ty {
            MemberType::Prim(Prim::String) => format!("r.string_into({v})?;"),
            MemberType::Struct(t) if cx.db.reaches(t, &cx.type_name) => {
                format!("r.nested({v})?;")
            }
            _ => format!("{RT}::Message::decode_body({v}, r)?;"),
        };
        let _ = writeln!(out, "{i1}{line}");
    } else {
        emit_decode_level(out, cx, m, level + 1, &v, sizes, &i1);
    }
    let _ = writeln!(out, "{ind}}}");
}

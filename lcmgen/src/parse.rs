//! Recursive-descent parser for one .lcm file: `package`, `struct`, members with
//! (multi-dimensional, fixed or variable) arrays, `const` lists, and doc comments.
//! Errors carry `file:line:col`.

use crate::lex::{tokenize, Kind, Token};
use crate::schema::{Const, ConstValue, Dim, Loc, Member, MemberType, Prim, StructDef};
use crate::Error;

struct Parser<'a> {
    file: &'a str,
    toks: Vec<Token>,
    pos: usize,
    /// Comments seen since the last declaration.
    pending: Vec<String>,
    package: String,
}

fn is_ident(s: &str) -> bool {
    let mut cs = s.chars();
    matches!(cs.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && cs.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn is_type_name(s: &str) -> bool {
    !s.is_empty() && s.split('.').all(is_ident)
}

/// Parses a C integer literal the way `strtoll(s, _, 0)` does: optional sign, `0x` hex,
/// leading-`0` octal, else decimal. Returns `None` if not entirely a literal or out of i64.
pub(crate) fn parse_int(s: &str) -> Option<i64> {
    let (neg, body) = match s.as_bytes().first() {
        Some(b'-') => (true, &s[1..]),
        Some(b'+') => (false, &s[1..]),
        _ => (false, s),
    };
    let (radix, digits) =
        if let Some(h) = body.strip_prefix("0x").or_else(|| body.strip_prefix("0X")) {
            (16, h)
        } else if body.len() > 1 && body.starts_with('0') {
            (8, &body[1..])
        } else {
            (10, body)
        };
    if digits.is_empty() || !digits.chars().all(|c| c.is_digit(radix)) {
        return None;
    }
    let mag = u64::from_str_radix(digits, radix).ok()?;
    if neg {
        if mag <= i64::MAX as u64 + 1 {
            Some((mag as i64).wrapping_neg())
        } else {
            None
        }
    } else {
        i64::try_from(mag).ok()
    }
}

fn parse_float(s: &str) -> Option<f64> {
    if let Some(i) = parse_int(s) {
        if s.trim_start_matches(['-', '+']).starts_with("0x")
            || s.trim_start_matches(['-', '+']).starts_with("0X")
        {
            return Some(i as f64);
        }
    }
    let t = s.strip_prefix('+').unwrap_or(s);
    let lower = t.to_ascii_lowercase();
    let ok_chars = lower
        .chars()
        .all(|c| c.is_ascii_digit() || matches!(c, '.' | 'e' | '-' | '+'));
    if !ok_chars || !lower.chars().any(|c| c.is_ascii_digit()) {
        return None;
    }
    t.parse::<f64>().ok()
}

impl<'a> Parser<'a> {
    fn err<T>(&self, loc: Loc, msg: impl Into<String>) -> Result<T, Error> {
        Err(Error::at(self.file, loc, msg))
    }

    fn eof_loc(&self) -> Loc {
        self.toks
            .last()
            .map(|t| Loc {
                line: t.end_line,
                col: t.col + t.text.chars().count(),
            })
            .unwrap_or(Loc { line: 1, col: 1 })
    }

    /// Skips comments (remembering them), returns the next real token without consuming it.
    fn peek(&mut self) -> Option<&Token> {
        while let Some(t) = self.toks.get(self.pos) {
            if t.kind == Kind::Comment {
                self.pending.push(t.text.clone());
                self.pos += 1;
            } else {
                break;
            }
        }
        self.toks.get(self.pos)
    }

    fn next(&mut self, what: &str) -> Result<Token, Error> {
        match self.peek().cloned() {
            Some(t) => {
                self.pos += 1;
                Ok(t)
            }
            None => self.err(
                self.eof_loc(),
                format!("unexpected end of file, expected {what}"),
            ),
        }
    }

    fn expect(&mut self, p: &str) -> Result<Token, Error> {
        let t = self.next(&format!("`{p}`"))?;
        if t.text != p {
            return self.err(loc(&t), format!("expected `{p}`, found `{}`", t.text));
        }
        Ok(t)
    }

    fn try_consume(&mut self, p: &str) -> bool {
        if self.peek().is_some_and(|t| t.text == p) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    fn take_doc(&mut self) -> Option<String> {
        if self.pending.is_empty() {
            None
        } else {
            let d = self.pending.join("\n");
            self.pending.clear();
            if d.trim().is_empty() {
                None
            } else {
                Some(d)
            }
        }
    }

    /// A comment on the same line as the token just consumed (ending at `line`).
    fn trailing_comment(&mut self, line: usize) -> Option<String> {
        match self.toks.get(self.pos) {
            Some(t) if t.kind == Kind::Comment && t.line == line => {
                let s = t.text.clone();
                self.pos += 1;
                Some(s)
            }
            _ => None,
        }
    }

    /// Consumes the `;` that ends a declaration and gives a comment trailing on its line
    /// to each name it declared (`docs`): after a blank line below the comment before the
    /// declaration, if any, so that the two stay separate paragraphs and the trailing one
    /// (usually the unit) is the last line.
    fn end_declaration<'d>(
        &mut self,
        docs: impl Iterator<Item = &'d mut Option<String>>,
    ) -> Result<(), Error> {
        let semi = self.expect(";")?;
        let trailing = self.trailing_comment(semi.line);
        if let Some(c) = trailing.filter(|c| !c.trim().is_empty()) {
            for doc in docs {
                *doc = Some(match doc.take() {
                    Some(d) => format!("{d}\n\n{c}"),
                    None => c.clone(),
                });
            }
        }
        self.pending.clear();
        Ok(())
    }

    fn resolve_type(&self, name: &str) -> MemberType {
        if let Some(p) = Prim::from_name(name) {
            MemberType::Prim(p)
        } else if name.contains('.') || self.package.is_empty() {
            MemberType::Struct(name.to_string())
        } else {
            MemberType::Struct(format!("{}.{}", self.package, name))
        }
    }

    fn parse_file(&mut self) -> Result<Vec<StructDef>, Error> {
        let mut out = Vec::new();
        let mut file_doc: Option<String> = None;
        while let Some(t) = self.peek().cloned() {
            self.pos += 1;
            match t.text.as_str() {
                "package" => {
                    let doc = self.take_doc();
                    if file_doc.is_none() {
                        file_doc = doc;
                    }
                    let n = self.next("package name")?;
                    if !is_type_name(&n.text) {
                        return self.err(loc(&n), format!("invalid package name `{}`", n.text));
                    }
                    self.package = n.text.clone();
                    self.expect(";")?;
                }
                "struct" => {
                    let mut doc = self.take_doc();
                    if doc.is_none() && out.is_empty() {
                        doc = file_doc.take();
                    }
                    out.push(self.parse_struct(loc(&t), doc)?);
                }
                "enum" => {
                    return self.err(
                        loc(&t),
                        "`enum` is not supported (deprecated in LCM); use an integer and consts",
                    )
                }
                other => {
                    return self.err(
                        loc(&t),
                        format!("expected `struct` or `package`, found `{other}`"),
                    )
                }
            }
        }
        Ok(out)
    }

    fn parse_struct(&mut self, at: Loc, doc: Option<String>) -> Result<StructDef, Error> {
        let n = self.next("struct name")?;
        if !is_type_name(&n.text) || Prim::from_name(&n.text).is_some() {
            return self.err(loc(&n), format!("invalid struct name `{}`", n.text));
        }
        let (package, name) = match n.text.rsplit_once('.') {
            Some((p, s)) => (p.to_string(), s.to_string()),
            None => (self.package.clone(), n.text.clone()),
        };
        let mut s = StructDef {
            package,
            name,
            file: self.file.to_string(),
            doc,
            members: Vec::new(),
            consts: Vec::new(),
            loc: at,
            base_hash: 0,
            fingerprint: 0,
        };
        self.expect("{")?;
        self.pending.clear();
        loop {
            let Some(t) = self.peek().cloned() else {
                return self.err(
                    self.eof_loc(),
                    format!(
                        "unexpected end of file in struct `{}`, expected `}}`",
                        s.name
                    ),
                );
            };
            if t.text == "}" {
                self.pos += 1;
                self.pending.clear();
                break;
            }
            if t.text == "const" {
                self.pos += 1;
                self.parse_const(&mut s)?;
            } else if t.text == "struct" || t.text == "enum" {
                return self.err(
                    loc(&t),
                    format!("nested `{}` declarations are not supported", t.text),
                );
            } else {
                self.parse_member(&mut s)?;
            }
        }
        Ok(s)
    }

    fn check_new_name(&self, s: &StructDef, t: &Token) -> Result<(), Error> {
        if !is_ident(&t.text) {
            return self.err(
                loc(t),
                format!(
                    "invalid member name `{}`: must match [A-Za-z_][A-Za-z0-9_]*",
                    t.text
                ),
            );
        }
        if s.members.iter().any(|m| m.name == t.text) || s.consts.iter().any(|c| c.name == t.text) {
            return self.err(loc(t), format!("duplicate member name `{}`", t.text));
        }
        Ok(())
    }

    fn parse_const(&mut self, s: &mut StructDef) -> Result<(), Error> {
        let mut doc = self.take_doc();
        let tt = self.next("const type")?;
        let ty = match Prim::from_name(&tt.text) {
            Some(p) if p.is_integer() || matches!(p, Prim::Float | Prim::Double) => p,
            _ => {
                return self.err(
                    loc(&tt),
                    format!(
                        "invalid const type `{}`: must be int8_t, int16_t, int32_t, int64_t, float or double",
                        tt.text
                    ),
                )
            }
        };
        let first = s.consts.len();
        loop {
            let n = self.next("const name")?;
            self.check_new_name(s, &n)?;
            self.expect("=")?;
            let v = self.next("const value")?;
            let value = self.const_value(ty, &v)?;
            s.consts.push(Const {
                name: n.text.clone(),
                ty,
                raw: v.text.clone(),
                value,
                doc: doc.take(),
                loc: loc(&n),
            });
            if !self.try_consume(",") {
                break;
            }
        }
        self.end_declaration(s.consts[first..].iter_mut().map(|k| &mut k.doc))
    }

    fn const_value(&self, ty: Prim, v: &Token) -> Result<ConstValue, Error> {
        let l = loc(v);
        if ty.is_integer() {
            let Some(i) = parse_int(&v.text) else {
                return self.err(
                    l,
                    format!("bad integer literal `{}` for {}", v.text, ty.lcm_name()),
                );
            };
            let (lo, hi) = match ty {
                Prim::Int8 => (i8::MIN as i64, i8::MAX as i64),
                Prim::Int16 => (i16::MIN as i64, i16::MAX as i64),
                Prim::Int32 => (i32::MIN as i64, i32::MAX as i64),
                _ => (i64::MIN, i64::MAX),
            };
            if i < lo || i > hi {
                return self.err(
                    l,
                    format!(
                        "integer literal `{}` out of range for {}",
                        v.text,
                        ty.lcm_name()
                    ),
                );
            }
            Ok(ConstValue::Int(i))
        } else {
            let Some(f) = parse_float(&v.text) else {
                return self.err(l, format!("bad floating-point literal `{}`", v.text));
            };
            if !f.is_finite() || (ty == Prim::Float && f.abs() > f32::MAX as f64) {
                return self.err(
                    l,
                    format!(
                        "floating-point literal `{}` out of range for {}",
                        v.text,
                        ty.lcm_name()
                    ),
                );
            }
            Ok(ConstValue::Float(f))
        }
    }

    fn parse_member(&mut self, s: &mut StructDef) -> Result<(), Error> {
        let mut doc = self.take_doc();
        let tt = self.next("type name")?;
        if !is_type_name(&tt.text) {
            return self.err(loc(&tt), format!("invalid type name `{}`", tt.text));
        }
        if tt.text == "int" || tt.text == "long" || tt.text == "short" || tt.text == "char" {
            return self.err(
                loc(&tt),
                format!(
                    "unknown type `{}`: use int8_t, int16_t, int32_t or int64_t",
                    tt.text
                ),
            );
        }
        if tt.text.starts_with("uint") && tt.text.ends_with("_t") {
            return self.err(
                loc(&tt),
                format!(
                    "unknown type `{}`: LCM has no unsigned integer types",
                    tt.text
                ),
            );
        }
        let ty = self.resolve_type(&tt.text);
        let first = s.members.len();
        loop {
            let n = self.next("member name")?;
            self.check_new_name(s, &n)?;
            let mut dims = Vec::new();
            while self.try_consume("[") {
                let d = self.next("array size")?;
                if d.text == "]" {
                    return self.err(
                        loc(&d),
                        "array size missing: give a constant or an earlier integer member",
                    );
                }
                if d.text
                    .starts_with(|c: char| c.is_ascii_digit() || c == '-' || c == '+')
                {
                    match parse_int(&d.text) {
                        Some(v) if v > 0 && v <= i64::from(i32::MAX) => dims.push(Dim::Const {
                            size: v as usize,
                            raw: d.text.clone(),
                        }),
                        Some(v) if v > 0 => {
                            return self.err(
                                loc(&d),
                                format!(
                                    "constant array size `{}` is too large (max 2^31-1)",
                                    d.text
                                ),
                            )
                        }
                        Some(_) => {
                            return self.err(
                                loc(&d),
                                format!("constant array size must be > 0, found `{}`", d.text),
                            )
                        }
                        None => {
                            return self
                                .err(loc(&d), format!("bad array size literal `{}`", d.text))
                        }
                    }
                } else {
                    if !is_ident(&d.text) {
                        return self.err(loc(&d), format!("invalid array size `{}`", d.text));
                    }
                    let Some(index) = s.members.iter().position(|m| m.name == d.text) else {
                        return self.err(
                            loc(&d),
                            format!(
                                "undefined array size member `{}`: it must be declared before the array",
                                d.text
                            ),
                        );
                    };
                    let sm = &s.members[index];
                    let int_ok = matches!(sm.ty, MemberType::Prim(p) if p.is_integer());
                    if !int_ok || !sm.dims.is_empty() {
                        return self.err(
                            loc(&d),
                            format!(
                                "array size member `{}` must be a scalar int8_t, int16_t, int32_t or int64_t",
                                d.text
                            ),
                        );
                    }
                    dims.push(Dim::Var {
                        member: d.text.clone(),
                        index,
                    });
                }
                self.expect("]")?;
            }
            s.members.push(Member {
                name: n.text.clone(),
                ty: ty.clone(),
                dims,
                doc: doc.take(),
                loc: loc(&n),
                type_loc: loc(&tt),
            });
            if !self.try_consume(",") {
                break;
            }
        }
        self.end_declaration(s.members[first..].iter_mut().map(|m| &mut m.doc))
    }
}

fn loc(t: &Token) -> Loc {
    Loc {
        line: t.line,
        col: t.col,
    }
}

/// Parses one file's text into its structs (unresolved: member types are not checked yet).
pub(crate) fn parse_file(file: &str, src: &str) -> Result<Vec<StructDef>, Error> {
    let toks = tokenize(src).map_err(|(line, col, msg)| Error::at(file, Loc { line, col }, msg))?;
    let mut p = Parser {
        file,
        toks,
        pos: 0,
        pending: Vec::new(),
        package: String::new(),
    };
    p.parse_file()
}

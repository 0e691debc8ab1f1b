//! The parsed, resolved LCM type model (`TypeDb`, `StructDef`, `Member`, ...) and the checks
//! that span files: unknown types, duplicate types, infinitely sized recursion, fingerprints.

use std::collections::HashMap;
use std::path::Path;

use crate::fingerprint;
use crate::parse;
use crate::Error;

/// An LCM primitive type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Prim {
    /// `int8_t`: signed 8-bit integer (Rust `i8`).
    Int8,
    /// `int16_t`: signed 16-bit integer, big-endian on the wire (Rust `i16`).
    Int16,
    /// `int32_t`: signed 32-bit integer, big-endian on the wire (Rust `i32`).
    Int32,
    /// `int64_t`: signed 64-bit integer, big-endian on the wire (Rust `i64`).
    Int64,
    /// `byte`: unsigned 8-bit value (Rust `u8`).
    Byte,
    /// `float`: IEEE 754 single precision, big-endian on the wire (Rust `f32`).
    Float,
    /// `double`: IEEE 754 double precision, big-endian on the wire (Rust `f64`).
    Double,
    /// `string`: a 4-byte length (counting the NUL), the UTF-8 bytes and a NUL (Rust
    /// `String`).
    String,
    /// `boolean`: one byte, 0 or 1 (Rust `bool`).
    Boolean,
}

impl Prim {
    /// Parses an LCM primitive type name (`int32_t`, `byte`, ...).
    pub fn from_name(s: &str) -> Option<Prim> {
        Some(match s {
            "int8_t" => Prim::Int8,
            "int16_t" => Prim::Int16,
            "int32_t" => Prim::Int32,
            "int64_t" => Prim::Int64,
            "byte" => Prim::Byte,
            "float" => Prim::Float,
            "double" => Prim::Double,
            "string" => Prim::String,
            "boolean" => Prim::Boolean,
            _ => return None,
        })
    }
    /// The LCM name of this type (what goes into the fingerprint).
    pub fn lcm_name(self) -> &'static str {
        match self {
            Prim::Int8 => "int8_t",
            Prim::Int16 => "int16_t",
            Prim::Int32 => "int32_t",
            Prim::Int64 => "int64_t",
            Prim::Byte => "byte",
            Prim::Float => "float",
            Prim::Double => "double",
            Prim::String => "string",
            Prim::Boolean => "boolean",
        }
    }
    /// Encoded size in bytes; `None` for `string` (variable).
    pub fn fixed_size(self) -> Option<usize> {
        match self {
            Prim::Int8 | Prim::Byte | Prim::Boolean => Some(1),
            Prim::Int16 => Some(2),
            Prim::Int32 | Prim::Float => Some(4),
            Prim::Int64 | Prim::Double => Some(8),
            Prim::String => None,
        }
    }
    /// Whether a member of this type can size an array.
    pub fn is_integer(self) -> bool {
        matches!(self, Prim::Int8 | Prim::Int16 | Prim::Int32 | Prim::Int64)
    }
}

/// The type of a member: a primitive or another struct, by full name (`pkg.name`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MemberType {
    /// A primitive type.
    Prim(Prim),
    /// Another struct, by full name (`pkg.name`, or `name` without a package).
    Struct(String),
}

/// One array dimension.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Dim {
    /// Fixed size; `raw` is the literal as written (it enters the fingerprint).
    Const {
        /// The number of elements.
        size: usize,
        /// The literal as written (`0x10`, `16`).
        raw: String,
    },
    /// Sized by an earlier integer member (`member`, at index `index` in `members`).
    Var {
        /// Name of the sizing member.
        member: String,
        /// Index of the sizing member in [`StructDef::members`].
        index: usize,
    },
}

/// Source position, 1-based.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Loc {
    /// Line, 1-based.
    pub line: usize,
    /// Column in characters, 1-based.
    pub col: usize,
}

/// A data member of a struct.
#[derive(Clone, Debug)]
pub struct Member {
    /// The member's name as written.
    pub name: String,
    /// Its element type.
    pub ty: MemberType,
    /// Array dimensions, outermost first; empty for a scalar.
    pub dims: Vec<Dim>,
    /// Comment(s) attached in the .lcm file: the lines before the declaration and, after a
    /// blank line when there are both, the comment trailing on its line (the last line,
    /// which usually gives the unit).
    pub doc: Option<String>,
    /// Location of the member's name.
    pub loc: Loc,
    /// Location of the type token (for "unknown type" errors).
    pub type_loc: Loc,
}

/// Value of a `const` declaration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConstValue {
    /// The value of an integer const (`int8_t` … `int64_t`).
    Int(i64),
    /// The value of a `float` or `double` const.
    Float(f64),
}

/// A `const` declaration.
#[derive(Clone, Debug)]
pub struct Const {
    /// The const's name as written.
    pub name: String,
    /// Its type: an integer type, `float` or `double`.
    pub ty: Prim,
    /// The literal as written.
    pub raw: String,
    /// The parsed value, checked against the range of `ty`.
    pub value: ConstValue,
    /// Comment(s) attached in the .lcm file, as for [`Member::doc`].
    pub doc: Option<String>,
    /// Location of the const's name.
    pub loc: Loc,
}

/// A struct type.
#[derive(Clone, Debug)]
pub struct StructDef {
    /// Package, `""` if none; may contain dots.
    pub package: String,
    /// Short name (`joint_state_t`).
    pub name: String,
    /// The .lcm file it came from (as given).
    pub file: String,
    /// Comment(s) before the `struct` keyword (for a file's first struct, the comment
    /// before `package` when it has none of its own).
    pub doc: Option<String>,
    /// Data members, in declaration (and wire) order.
    pub members: Vec<Member>,
    /// `const` declarations, in declaration order.
    pub consts: Vec<Const>,
    /// Location of the `struct` keyword.
    pub loc: Loc,
    /// lcm-gen's base hash (lcmgen.c `lcm_struct_hash`), as u64.
    pub base_hash: u64,
    /// The packed fingerprint that goes on the wire (Python `_get_packed_fingerprint()`).
    pub fingerprint: u64,
}

impl StructDef {
    /// `package.name`, or `name` without a package.
    pub fn full_name(&self) -> String {
        if self.package.is_empty() {
            self.name.clone()
        } else {
            format!("{}.{}", self.package, self.name)
        }
    }
    /// Member by name.
    pub fn member(&self, name: &str) -> Option<&Member> {
        self.members.iter().find(|m| m.name == name)
    }
}

/// All types parsed from a set of .lcm files, resolved and fingerprinted.
#[derive(Clone, Debug, Default)]
pub struct TypeDb {
    structs: Vec<StructDef>,
    by_name: HashMap<String, usize>,
    by_fp: HashMap<u64, Vec<usize>>,
    files: Vec<String>,
}

impl TypeDb {
    /// Reads and parses `files`. The package of a file applies to that file only.
    pub fn from_files<P: AsRef<Path>>(files: &[P]) -> Result<TypeDb, Error> {
        let mut srcs = Vec::new();
        for f in files {
            let p = f.as_ref();
            let src = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
            srcs.push((p.display().to_string(), src));
        }
        let refs: Vec<(&str, &str)> = srcs.iter().map(|(n, s)| (n.as_str(), s.as_str())).collect();
        TypeDb::from_sources(&refs)
    }

    /// Parses in-memory sources given as `(file name, text)`.
    pub fn from_sources(sources: &[(&str, &str)]) -> Result<TypeDb, Error> {
        let mut db = TypeDb::default();
        for (name, src) in sources {
            db.files.push(name.to_string());
            for s in parse::parse_file(name, src)? {
                let full = s.full_name();
                if let Some(&prev) = db.by_name.get(&full) {
                    let p = &db.structs[prev];
                    return Err(Error::at(
                        &s.file,
                        s.loc,
                        format!(
                            "duplicate type `{full}` (first declared at {}:{}:{})",
                            p.file, p.loc.line, p.loc.col
                        ),
                    ));
                }
                db.by_name.insert(full, db.structs.len());
                db.structs.push(s);
            }
        }
        db.resolve()?;
        Ok(db)
    }

    fn resolve(&mut self) -> Result<(), Error> {
        // unknown member types
        for s in &self.structs {
            for m in &s.members {
                if let MemberType::Struct(t) = &m.ty {
                    if !self.by_name.contains_key(t) {
                        return Err(Error::at(
                            &s.file,
                            m.type_loc,
                            format!("unknown type `{t}` of member `{}`", m.name),
                        ));
                    }
                }
            }
        }
        // infinitely sized types: a cycle of struct members none of which has a variable
        // dimension can never be encoded (and has no finite Rust representation).
        for (i, s) in self.structs.iter().enumerate() {
            let mut stack = vec![i];
            let mut seen = vec![false; self.structs.len()];
            while let Some(j) = stack.pop() {
                for m in &self.structs[j].members {
                    if m.dims.iter().any(|d| matches!(d, Dim::Var { .. })) {
                        continue;
                    }
                    if let MemberType::Struct(t) = &m.ty {
                        let k = self.by_name[t];
                        if k == i {
                            let owner = &self.structs[j];
                            return Err(Error::at(
                                &owner.file,
                                m.loc,
                                format!(
                                    "type `{}` contains itself through member `{}` without a \
                                     variable-length array, so it would be infinitely large",
                                    s.full_name(),
                                    m.name
                                ),
                            ));
                        }
                        if !seen[k] {
                            seen[k] = true;
                            stack.push(k);
                        }
                    }
                }
            }
        }
        for s in &mut self.structs {
            s.base_hash = fingerprint::base_hash(s);
        }
        let fps: Vec<u64> = (0..self.structs.len())
            .map(|i| fingerprint::recursive_hash(self, i, &mut Vec::new()))
            .collect();
        for (i, fp) in fps.into_iter().enumerate() {
            self.structs[i].fingerprint = fp;
            self.by_fp.entry(fp).or_default().push(i);
        }
        Ok(())
    }

    /// All structs, in declaration order.
    pub fn structs(&self) -> &[StructDef] {
        &self.structs
    }
    /// The files this database was built from, as given.
    pub fn files(&self) -> &[String] {
        &self.files
    }
    /// Struct by full name (`pkg.name`).
    pub fn get(&self, full_name: &str) -> Option<&StructDef> {
        self.by_name.get(full_name).map(|&i| &self.structs[i])
    }
    pub(crate) fn index_of(&self, full_name: &str) -> Option<usize> {
        self.by_name.get(full_name).copied()
    }
    /// Smallest encoded body size of a struct (arrays with a variable dimension count 0;
    /// a string 5 bytes).
    pub fn min_body_size(&self, full_name: &str) -> Option<usize> {
        let s = self.get(full_name)?;
        let mut n = 0usize;
        for m in &s.members {
            let mut count = 1usize;
            for d in &m.dims {
                match d {
                    Dim::Const { size, .. } => count = count.saturating_mul(*size),
                    Dim::Var { .. } => count = 0,
                }
            }
            if count == 0 {
                continue;
            }
            let elem = match &m.ty {
                MemberType::Prim(Prim::String) => 5,
                MemberType::Prim(p) => p.fixed_size().unwrap_or(0),
                MemberType::Struct(t) => self.min_body_size(t).unwrap_or(0),
            };
            n = n.saturating_add(count.saturating_mul(elem));
        }
        Some(n)
    }
    /// Encoded body size of a struct whose size never varies (no strings, no variable
    /// dimensions, recursively); `None` otherwise.
    pub fn fixed_body_size(&self, full_name: &str) -> Option<usize> {
        let s = self.get(full_name)?;
        let mut n = 0usize;
        for m in &s.members {
            let mut count = 1usize;
            for d in &m.dims {
                match d {
                    Dim::Const { size, .. } => count = count.checked_mul(*size)?,
                    Dim::Var { .. } => return None,
                }
            }
            let elem = match &m.ty {
                MemberType::Prim(p) => p.fixed_size()?,
                MemberType::Struct(t) => self.fixed_body_size(t)?,
            };
            n = n.checked_add(count.checked_mul(elem)?)?;
        }
        Some(n)
    }
    /// Whether struct `from` contains (directly or through other structs) struct `to`.
    pub fn reaches(&self, from: &str, to: &str) -> bool {
        let (Some(a), Some(b)) = (self.index_of(from), self.index_of(to)) else {
            return false;
        };
        let mut seen = vec![false; self.structs.len()];
        let mut stack = vec![a];
        while let Some(i) = stack.pop() {
            for m in &self.structs[i].members {
                if let MemberType::Struct(t) = &m.ty {
                    if let Some(j) = self.index_of(t) {
                        if j == b {
                            return true;
                        }
                        if !seen[j] {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
            }
        }
        false
    }
    /// Packed fingerprint of a type (the 8 bytes on the wire, big-endian), by full name.
    pub fn fingerprint(&self, full_name: &str) -> Option<u64> {
        self.get(full_name).map(|s| s.fingerprint)
    }
    /// The first struct with this fingerprint. Types with identical layouts share one
    /// fingerprint; see [`TypeDb::all_by_fingerprint`].
    pub fn by_fingerprint(&self, fp: u64) -> Option<&StructDef> {
        self.by_fp
            .get(&fp)
            .and_then(|v| v.first())
            .map(|&i| &self.structs[i])
    }
    /// All structs with this fingerprint.
    pub fn all_by_fingerprint(&self, fp: u64) -> Vec<&StructDef> {
        self.by_fp
            .get(&fp)
            .map(|v| v.iter().map(|&i| &self.structs[i]).collect())
            .unwrap_or_default()
    }
}

//! lcmgen: the LCM type language. Parser ([`TypeDb`]), lcm-gen-compatible fingerprints,
//! the Rust emitter ([`generate_rust`]), the runtime used by generated code ([`runtime`]) and
//! a dynamic codec that works from .lcm files loaded at run time ([`dynamic`]) and the JSON
//! Schema of a type as that codec renders it in JSON ([`json_schema`]).
//!
//! See `README.md` in this crate for the supported language and the design choices.

#![forbid(unsafe_code)]

pub mod dynamic;
mod emit_rust;
mod fingerprint;
pub mod json_schema;
mod lex;
mod parse;
pub mod runtime;
mod schema;

use std::path::{Path, PathBuf};

pub use emit_rust::{generate_rust, generate_rust_source, lcm_files};
pub use schema::{Const, ConstValue, Dim, Loc, Member, MemberType, Prim, StructDef, TypeDb};

/// Errors from reading, parsing, checking or generating LCM types.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A syntax or semantic error at a position in a .lcm file.
    #[error("{file}:{line}:{col}: {msg}")]
    At {
        /// The .lcm file, as given.
        file: String,
        /// Line, 1-based.
        line: usize,
        /// Column in characters, 1-based.
        col: usize,
        /// What is wrong there.
        msg: String,
    },
    /// A file could not be read or written.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Not a `#[source]`: the message already carries it (no doubled text in chains).
        error: std::io::Error,
    },
}

impl Error {
    pub(crate) fn at(file: &str, loc: Loc, msg: impl Into<String>) -> Error {
        Error::At {
            file: file.to_string(),
            line: loc.line,
            col: loc.col,
            msg: msg.into(),
        }
    }
    pub(crate) fn io(path: &Path, error: std::io::Error) -> Error {
        Error::Io {
            path: path.to_path_buf(),
            error,
        }
    }
}

//! The one error type of URDF loading: the file, the line, the element and what is wrong
//! with it, printed as `robot.urdf:42: <joint name="elbow">: the joint axis is zero`.

use std::fmt;
use std::path::PathBuf;

/// The class of a URDF problem, for callers (and tests) that branch on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum What {
    /// The file cannot be read.
    Io,
    /// The text is not well-formed XML (a truncated file lands here).
    Xml,
    /// Well-formed XML, but not a `<robot>`.
    NotUrdf,
    /// A required element or attribute is absent.
    Missing,
    /// A number that does not parse or is not finite.
    BadNumber,
    /// A value out of its range (negative mass, zero axis, lower > upper, …).
    BadValue,
    /// Two elements with one name, or a second child where one is allowed.
    Duplicate,
    /// Something URDF allows and spine does not model: floating or planar joints, mimic
    /// joints that move, xacro.
    Unsupported,
    /// A joint names a link that does not exist.
    UnknownLink,
    /// The links do not form one tree: loops, several roots, a link with two parents.
    NotATree,
    /// A moving link with no `<inertial>` (and no inertia fixed to it).
    NoInertia,
    /// A joint list (`--joints`, locked positions) that does not fit the file.
    Selection,
}

/// A URDF that spine cannot load, and where.
#[derive(Debug)]
pub struct UrdfError {
    /// The file, when loaded from one.
    pub path: Option<PathBuf>,
    /// The 1-based line of the element at fault, when there is one.
    pub line: Option<u32>,
    /// The element, e.g. `<joint name="elbow">`.
    pub element: Option<String>,
    /// The class of the problem.
    pub what: What,
    /// What is wrong, in words.
    pub message: String,
    /// The I/O error behind a [`What::Io`].
    pub source: Option<std::io::Error>,
}

impl UrdfError {
    /// An error at an element.
    pub(crate) fn at(line: u32, element: String, what: What, message: impl Into<String>) -> Self {
        Self {
            path: None,
            line: Some(line),
            element: Some(element),
            what,
            message: message.into(),
            source: None,
        }
    }

    /// Not well-formed XML at `line`.
    pub(crate) fn xml(line: u32, message: String) -> Self {
        Self {
            path: None,
            line: Some(line),
            element: None,
            what: What::Xml,
            message: format!("not well-formed XML: {message}"),
            source: None,
        }
    }

    /// An error about the file as a whole or about the caller's selection.
    pub(crate) fn general(what: What, message: impl Into<String>) -> Self {
        Self {
            path: None,
            line: None,
            element: None,
            what,
            message: message.into(),
            source: None,
        }
    }

    /// The same error, naming the file.
    pub fn with_path(mut self, path: impl Into<PathBuf>) -> Self {
        self.path = Some(path.into());
        self
    }
}

impl fmt::Display for UrdfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(p) = &self.path {
            write!(f, "{}", p.display())?;
            if let Some(l) = self.line {
                write!(f, ":{l}")?;
            }
            write!(f, ": ")?;
        } else if let Some(l) = self.line {
            write!(f, "line {l}: ")?;
        }
        if let Some(e) = &self.element {
            write!(f, "{e}: ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for UrdfError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source.as_ref().map(|e| e as _)
    }
}

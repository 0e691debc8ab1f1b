//! spine-urdf's integration tests: the papers' arms as URDF against their closed forms, and
//! every class of bad URDF against its error.

mod bad_urdf;
mod closed_forms;
mod energy;

//! Raw bindgen output for liblcm (<lcm/lcm.h>, <lcm/eventlog.h>). Nothing outside
//! `crate` (the safe wrapper) touches these items and owns every invariant.
// Generated code: bindgen's names follow C, and it emits no docs (`missing_docs` too,
// should a raw item ever become reachable from outside the crate).
#![allow(
    missing_docs,
    non_camel_case_types,
    non_upper_case_globals,
    non_snake_case,
    dead_code,
    clippy::all,
    clippy::pedantic
)]

include!(concat!(env!("OUT_DIR"), "/lcm_bindings.rs"));

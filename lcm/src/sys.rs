//! Raw bindgen output for liblcm (<lcm/lcm.h>, <lcm/eventlog.h>). Nothing outside
//! `crate` (the safe wrapper) touches these items and owns every invariant.
#![allow(
    non_camel_case_types,
    non_upper_case_globals,
    non_snake_case,
    dead_code,
    clippy::all,
    clippy::pedantic
)]

include!(concat!(env!("OUT_DIR"), "/lcm_bindings.rs"));

//! Exporting logged and live LCM messages to other tools: the one JSON form of a message
//! ([`json`], shared by `spine log dump`, the MCAP export and the Foxglove bridge) and the
//! MCAP files of `spine log export --mcap` / `spine log import` ([`mcap`]).

pub mod json;

pub mod mcap;

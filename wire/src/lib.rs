//! spine-wire: LCM's UDP multicast datagrams as liblcm reads them, and the guard that
//! keeps malformed ones away from liblcm's parser.
//!
//! * [`udpm`]: the datagram format and [`udpm::classify`], which says whether liblcm can
//!   parse a datagram without trusting anything beyond it, and if not, why.
//! * [`filter`]: the same rules as a classic BPF socket filter for the kernel
//!   (`SO_ATTACH_FILTER`), and its complement for counting what it drops.
//! * [`bpf`]: classic BPF instructions, an assembler and an interpreter with the kernel's
//!   semantics, so the filter is tested against `classify` without a kernel.
//! * [`gen`]: a grammar of hostile datagrams for fuzzing a running stack.
//!
//! Pure Rust: no liblcm, no sockets. Attaching the filter is the FFI layer's job
//! (`spine::lcm`).
#![forbid(unsafe_code)]

pub mod bpf;
pub mod filter;
pub mod gen;
pub mod udpm;

pub use udpm::{classify, Datagram, Reject};

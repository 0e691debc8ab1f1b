//! experiments: the papers scenarios, in-process and deterministic.

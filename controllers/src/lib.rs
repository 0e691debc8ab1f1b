//! controllers: control laws, trajectories, gain loading and LQR/Riccati design. Pure; knows
//! nothing of LCM. The same law structs run in the LCM controller process, in offline replay and
//! in the in-process experiments.
pub mod lqr;

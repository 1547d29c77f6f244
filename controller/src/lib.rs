//! dmpwalk: realtime biped walking with rhythmic dynamic movement primitives.

// Numerical code indexes several parallel arrays ([leg][axis], joints) in one loop; indices read
// better there than zipped iterators.
#![allow(clippy::needless_range_loop)]
pub mod config;
pub mod control;
pub mod daemon;
pub mod dmp;
pub mod feedback;
pub mod gait;
pub mod generalize;
pub mod hil;
pub mod ik;
pub mod ipc;
pub mod notify;
pub mod robot;
pub mod rt;
pub mod run;
pub mod sample_check;
pub mod signals;
pub mod telemetry;
pub mod tools;
pub mod uneven;
pub mod walk;

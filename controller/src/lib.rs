//! dmpwalk: realtime biped walking with rhythmic dynamic movement primitives.
pub mod dmp;
pub mod config;
pub mod rt;
pub mod ipc;
pub mod sample_check;
pub mod signals;
pub mod robot;
pub mod ik;
pub mod control;
pub mod run;
pub mod hil;
pub mod daemon;
pub mod gait;
pub mod telemetry;
pub mod walk;
pub mod tools;
pub mod generalize;

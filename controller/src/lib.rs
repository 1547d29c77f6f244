//! dmpwalk: realtime biped walking with rhythmic dynamic movement primitives.
pub mod dmp;

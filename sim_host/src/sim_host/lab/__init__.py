"""Experiment drivers that run beside the Rust lab crate (the trial runner's Ray executor)."""

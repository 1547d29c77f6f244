//! Tick-time error types: small, `Copy`, no allocation.
//!
//! Start-up errors (parameters, demonstrations, model files) live next to the
//! operation that raises them.

/// A per-step call (oscillator advance, basis evaluation, DMP step) rejected
/// its input. The state it would have changed is left as it was.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    /// dt is negative, NaN or infinite, or ω·dt overflows.
    #[error("time step must be finite and >= 0 s, got {dt}")]
    InvalidTimeStep {
        /// The rejected dt in seconds.
        dt: f64,
    },
    /// A basis evaluation was asked for at a NaN or infinite phase.
    #[error("phase must be finite, got {phase}")]
    NonFinitePhase {
        /// The rejected phase.
        phase: f64,
    },
    /// The activation was evaluated for a basis of another size than the
    /// DMP's weights (a formulation mix-up).
    #[error("basis activation has {activation} functions but the DMP has {weights} weights")]
    BasisMismatch {
        /// N of the activation.
        activation: usize,
        /// Number of weights of the DMP.
        weights: usize,
    },
}

/// An online modulation (a new r, ω, g or phase) was rejected; the previous
/// value stays in force.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ModulationError {
    /// The value is NaN or infinite.
    #[error("{quantity} must be finite, got {value}")]
    NonFinite {
        /// Which quantity: "goal", "amplitude", "phase", "y", "y_dot".
        quantity: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// ω must be finite and strictly positive (τ = 1/ω).
    #[error("omega must be finite and > 0 rad/s, got {omega}")]
    InvalidOmega {
        /// The rejected ω in rad/s.
        omega: f64,
    },
}

/// Checks that `value` is finite, naming it in the error.
pub(crate) fn finite(quantity: &'static str, value: f64) -> Result<f64, ModulationError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ModulationError::NonFinite { quantity, value })
    }
}

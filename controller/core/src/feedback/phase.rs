//! Phase: touchdown events entrain the shared oscillator (after Nakanishi, Morimoto, Endo,
//! Cheng, Schaal and Kawato 2004, phase resetting at heel strike with an adaptive frequency).
//!
//! The pattern plans leg L's touchdown at the end of its swing, at its phase
//! φ* = π(1 − double-support fraction). When the sole's touchdown counter rises at phase φ_td
//! (within a window around φ*), the phase error δ = φ* − φ_td (wrapped to (−π, π]) is removed
//! by a share k_φ at once:
//!
//! φ ← φ + k_φ·δ
//!
//! (an early touchdown moves the pattern on, a late one holds it back; k_φ = 1 is a full
//! reset). The two legs live on the one oscillator, the right at φ + π, so they stay exactly π
//! apart whatever the reset does.
//!
//! The frequency adapts to the same events: a step of π rad whose touchdown came δ early says
//! the ground asked for ω(1 + δ/π). The offset Δω is the exponential average of these per-step
//! frequency errors,
//!
//! Δω ← (1 − k_ω)·Δω + k_ω·ω_nom·δ/π,   |Δω| ≤ b·ω_nom,
//!
//! so touchdowns on time decay it back to 0 (the commanded speed is kept on average). Δω is
//! added to the walk's ω target, which still goes through the walk's first-order ω filter.

use ipc_schema::SensorSample;

use super::{bounded, RangeError};
use crate::walk::Walker;

/// `[feedback.phase]`
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseConfig {
    /// Whether the term acts.
    pub enabled: bool,
    /// k_φ: share of a touchdown's phase error removed at once (0 to 1).
    pub reset_gain: f64,
    /// k_ω: weight of a touchdown's frequency error in the average Δω (0 to 1).
    pub frequency_gain: f64,
    /// b: largest frequency change, as a share of the commanded ω.
    pub max_frequency_change: f64,
    /// Touchdowns within this phase of the planned one count (rad); others are ignored.
    pub window: f64,
}

impl PhaseConfig {
    /// Off.
    pub const OFF: Self = Self {
        enabled: false,
        reset_gain: 0.0,
        frequency_gain: 0.0,
        max_frequency_change: 0.0,
        window: 0.0,
    };

    pub(crate) fn check(&self) -> Result<(), RangeError> {
        bounded(
            "phase.reset_gain",
            self.reset_gain,
            0.0,
            1.0,
            "share of the phase error",
        )?;
        bounded(
            "phase.frequency_gain",
            self.frequency_gain,
            0.0,
            1.0,
            "share of the frequency error per touchdown",
        )?;
        bounded(
            "phase.max_frequency_change",
            self.max_frequency_change,
            0.0,
            0.5,
            "share of the commanded ω",
        )?;
        bounded("phase.window", self.window, 0.0, 1.5, "rad")
    }
}

/// The term's state.
#[derive(Debug, Clone, Default)]
pub struct Phase {
    last_touchdowns: Option<[u32; 2]>,
    omega_offset: f64,
    last_shift: f64,
}

impl Phase {
    /// The last phase shift applied (rad).
    pub fn last_shift(&self) -> f64 {
        self.last_shift
    }

    /// The frequency offset in effect (rad/s).
    pub fn omega_offset(&self) -> f64 {
        self.omega_offset
    }

    /// No step in progress.
    pub fn reset(&mut self) {
        self.omega_offset = 0.0;
        self.last_shift = 0.0;
    }

    /// One tick.
    pub fn tick(&mut self, cfg: &PhaseConfig, s: &SensorSample, walker: &mut Walker) {
        let previous = self.last_touchdowns.replace(s.touchdown_count);
        let Some(previous) = previous else {
            return;
        };
        let pi = core::f64::consts::PI;
        let planned = walker.swing_span();
        let nominal = walker.nominal_omega();
        for leg in 0..2 {
            if s.touchdown_count[leg] == previous[leg] {
                continue;
            }
            let phase = walker.leg_phase(leg);
            let delta = (planned - phase + pi).rem_euclid(2.0 * pi) - pi;
            if delta.abs() > cfg.window || !walker.walking_fully() {
                continue;
            }
            let shift = cfg.reset_gain * delta;
            walker.shift_phase(shift);
            self.last_shift = shift;
            let b = cfg.max_frequency_change * nominal;
            let k = cfg.frequency_gain;
            self.omega_offset =
                ((1.0 - k) * self.omega_offset + k * nominal * delta / pi).clamp(-b, b);
            walker.set_omega_offset(self.omega_offset);
        }
    }
}

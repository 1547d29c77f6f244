//! Canonical system: one gait oscillator φ̇ = ω shared by all DMPs; the right
//! leg's phase is derived as φ + π, never integrated separately.

use std::f64::consts::{PI, TAU};

use super::error::{finite, ModulationError, StepError};
use super::params::{Formulation, Gains};
use super::transform::StepCoefficients;

pub use crate::leg::Leg;

/// Wraps a finite phase onto [0, 2π); also returns the whole turns removed.
pub(crate) fn wrap_phase(phase: f64) -> (f64, i64) {
    if (0.0..TAU).contains(&phase) {
        return (phase, 0);
    }
    let turns = (phase / TAU).floor();
    let mut wrapped = phase - turns * TAU;
    let mut turns = turns as i64;
    // Rounding can land exactly on 2π or just below 0.
    if wrapped >= TAU {
        wrapped -= TAU;
        turns += 1;
    }
    if wrapped < 0.0 {
        wrapped += TAU;
        turns -= 1;
    }
    if !(0.0..TAU).contains(&wrapped) {
        wrapped = 0.0;
    }
    (wrapped, turns)
}

/// The gait oscillator: phase φ ∈ [0, 2π) of the left leg and angular
/// frequency ω (rad/s), shared by all six DMPs.
///
/// It also owns the per-(ω, dt) step coefficients of the transformation
/// systems, so that they are computed once per tick for all DMPs (and only
/// when ω·dt changes).
#[derive(Debug, Clone)]
pub struct GaitOscillator {
    phase: f64,
    omega: f64,
    cycles: u64,
    gains: Gains,
    cached_sigma: f64,
    cached: StepCoefficients,
}

impl GaitOscillator {
    /// An oscillator at `phase` (wrapped onto [0, 2π)) running at `omega`
    /// rad/s, for DMPs of `formulation`.
    pub fn new(formulation: &Formulation, omega: f64, phase: f64) -> Result<Self, ModulationError> {
        let gains = formulation.gains();
        let mut osc = Self {
            phase: 0.0,
            omega: 1.0,
            cycles: 0,
            gains,
            cached_sigma: 0.0,
            cached: StepCoefficients::new(&gains, 0.0),
        };
        osc.set_omega(omega)?;
        osc.set_phase(phase)?;
        Ok(osc)
    }

    /// Sets ω (rad/s) from the next step on; φ stays where it is, so the
    /// phase is continuous and both legs keep their π offset.
    pub fn set_omega(&mut self, omega: f64) -> Result<(), ModulationError> {
        if !(omega.is_finite() && omega > 0.0) {
            return Err(ModulationError::InvalidOmega { omega });
        }
        self.omega = omega;
        Ok(())
    }

    /// Sets ω from a period T in seconds (ω = 2π/T).
    pub fn set_period(&mut self, period: f64) -> Result<(), ModulationError> {
        self.set_omega(TAU / period)
    }

    /// Moves the phase (a phase reset); `phase` is wrapped onto [0, 2π).
    /// The DMPs follow it without a jump in y or ẏ.
    pub fn set_phase(&mut self, phase: f64) -> Result<(), ModulationError> {
        self.phase = wrap_phase(finite("phase", phase)?).0;
        Ok(())
    }

    /// ω in rad/s.
    pub fn omega(&self) -> f64 {
        self.omega
    }

    /// T = 2π/ω in seconds.
    pub fn period(&self) -> f64 {
        TAU / self.omega
    }

    /// φ of the left leg, in [0, 2π).
    pub fn phase(&self) -> f64 {
        self.phase
    }

    /// Phase of `leg`, in [0, 2π): φ or φ + π.
    pub fn phase_of(&self, leg: Leg) -> f64 {
        leg_phase(self.phase, leg)
    }

    /// Completed turns of φ since construction.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// Advances φ by ω·dt, dt being the true time since the last tick (a
    /// skipped tick is one longer step), and returns what the DMPs need to
    /// take the same step. Allocation-free; on error nothing changes.
    pub fn advance(&mut self, dt: f64) -> Result<PhaseStep, StepError> {
        let sigma = self.omega * dt;
        if !(dt >= 0.0 && sigma.is_finite()) {
            return Err(StepError::InvalidTimeStep { dt });
        }
        if sigma != self.cached_sigma {
            self.cached = StepCoefficients::new(&self.gains, sigma);
            self.cached_sigma = sigma;
        }
        let (phase, turns) = wrap_phase(self.phase + sigma);
        self.phase = phase;
        self.cycles = self.cycles.saturating_add(turns.max(0) as u64);
        Ok(PhaseStep {
            dt,
            omega: self.omega,
            phase,
            coefficients: self.cached,
        })
    }

    pub(crate) fn gains(&self) -> &Gains {
        &self.gains
    }
}

fn leg_phase(phase: f64, leg: Leg) -> f64 {
    match leg {
        Leg::Left => phase,
        Leg::Right => {
            let p = phase + PI;
            if p >= TAU {
                p - TAU
            } else {
                p
            }
        }
    }
}

/// One tick of the oscillator: the step every DMP of the tick takes.
#[derive(Debug, Clone, Copy)]
pub struct PhaseStep {
    dt: f64,
    omega: f64,
    phase: f64,
    pub(crate) coefficients: StepCoefficients,
}

impl PhaseStep {
    /// Step length in seconds.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// ω during the step, rad/s.
    pub fn omega(&self) -> f64 {
        self.omega
    }

    /// Left-leg phase at the end of the step, in [0, 2π).
    pub fn phase(&self) -> f64 {
        self.phase
    }

    /// Phase of `leg` at the end of the step: evaluate the basis there.
    pub fn phase_of(&self, leg: Leg) -> f64 {
        leg_phase(self.phase, leg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dmp::DmpParams;

    fn osc(omega: f64) -> GaitOscillator {
        let f = Formulation::new(DmpParams::default()).unwrap();
        GaitOscillator::new(&f, omega, 0.0).unwrap()
    }

    #[test]
    fn wrap_phase_lands_in_range() {
        for &p in &[
            0.0,
            TAU,
            -TAU,
            -1e-18,
            TAU - 1e-16,
            3.0 * TAU + 0.5,
            -100.0,
            1e9,
        ] {
            let (w, _) = wrap_phase(p);
            assert!((0.0..TAU).contains(&w), "{p} -> {w}");
        }
        assert_eq!(wrap_phase(3.0 * TAU + 0.5).1, 3);
    }

    #[test]
    fn right_leg_stays_exactly_half_a_turn_behind_while_omega_changes() {
        let mut o = osc(4.0);
        for k in 0..20_000 {
            if k % 997 == 0 {
                o.set_omega(2.0 + (k % 7) as f64).unwrap();
            }
            let s = o.advance(if k % 13 == 0 { 0.003 } else { 0.001 }).unwrap();
            let l = s.phase_of(Leg::Left);
            let r = s.phase_of(Leg::Right);
            assert!((0.0..TAU).contains(&r));
            // Derived, so exact up to one rounding of the addition.
            let diff = wrap_phase(r - l).0;
            assert!((diff - PI).abs() < 1e-15, "offset {diff}");
        }
    }

    #[test]
    fn phase_advances_by_omega_dt_and_counts_cycles() {
        let mut o = osc(TAU); // 1 Hz
        for _ in 0..2500 {
            o.advance(0.001).unwrap();
        }
        assert_eq!(o.cycles(), 2);
        assert!((o.phase() - 0.5 * TAU).abs() < 1e-9);
        // A long (skipped) step wraps several turns at once.
        o.advance(3.25).unwrap();
        assert_eq!(o.cycles(), 5);
        assert!((o.phase() - 0.75 * TAU).abs() < 1e-9);
    }

    #[test]
    fn bad_inputs_leave_the_oscillator_unchanged() {
        let mut o = osc(3.0);
        o.advance(0.01).unwrap();
        let before = (o.phase(), o.omega());
        for dt in [-0.001, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                o.advance(dt),
                Err(StepError::InvalidTimeStep { .. })
            ));
        }
        for w in [0.0, -1.0, f64::NAN] {
            assert!(matches!(
                o.set_omega(w),
                Err(ModulationError::InvalidOmega { .. })
            ));
        }
        assert!(o.set_phase(f64::INFINITY).is_err());
        assert_eq!(before, (o.phase(), o.omega()));
        let f = Formulation::new(DmpParams::default()).unwrap();
        assert!(GaitOscillator::new(&f, f64::NAN, 0.0).is_err());
    }
}

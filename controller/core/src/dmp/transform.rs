//! Transformation system τ·ż = α_z(β_z(g − y) − z) + r·f̂(φ), τ·ẏ = z, with
//! τ = 1/ω, its exact discretisation, and the goal and amplitude filters.

use super::basis::{BasisActivation, VonMisesBasis};
use super::canonical::{GaitOscillator, Leg, PhaseStep};
use super::error::{finite, ModulationError, StepError};
use super::params::{Formulation, Gains};

/// The exact one-step map of the transformation system and the filters
/// for a phase step σ = ω·dt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StepCoefficients {
    /// e^{Aσ}, row-major.
    transition: [[f64; 2]; 2],
    /// (M₀ − M₁)·b, weight of the input at the step's start.
    input_start: [f64; 2],
    /// M₁·b, weight of the input at the step's end.
    input_end: [f64; 2],
    /// e^{−α_g σ}.
    goal_decay: f64,
    /// e^{−α_r σ}.
    amplitude_decay: f64,
    /// α_z.
    alpha_z: f64,
    /// α_z·β_z.
    stiffness: f64,
}

/// Below this σ·‖A‖∞ the Taylor series is used (see [`RhythmicDmp`]).
const TAYLOR_LIMIT: f64 = 0.5;
/// Terms of the Taylor series: 0.5²⁰/20! < 1e-24.
const TAYLOR_TERMS: usize = 20;

impl StepCoefficients {
    pub(crate) fn new(gains: &Gains, sigma: f64) -> Self {
        let a = gains.alpha_z;
        let k = gains.stiffness;
        let norm = (k + a).max(1.0);
        let (transition, m0, m1) = if sigma * norm <= TAYLOR_LIMIT {
            taylor(a, k, sigma)
        } else {
            closed_form(a, k, sigma)
        };
        Self {
            transition,
            input_start: [m0[0] - m1[0], m0[1] - m1[1]],
            input_end: m1,
            goal_decay: (-gains.alpha_g * sigma).exp(),
            amplitude_decay: (-gains.alpha_r * sigma).exp(),
            alpha_z: a,
            stiffness: k,
        }
    }
}

type Matrix = [[f64; 2]; 2];

/// e^{Aσ}, M₀b, M₁b by their Taylor series (σ·‖A‖∞ ≤ 0.5).
fn taylor(a: f64, k: f64, sigma: f64) -> (Matrix, [f64; 2], [f64; 2]) {
    let scaled = [[0.0, sigma], [-k * sigma, -a * sigma]];
    // term = (Aσ)ⁿ/n!
    let mut term = [[1.0, 0.0], [0.0, 1.0]];
    let mut exp = [[0.0; 2]; 2];
    let mut m0 = [0.0; 2];
    let mut m1 = [0.0; 2];
    for n in 0..TAYLOR_TERMS {
        let nf = n as f64;
        for (e, t) in exp.iter_mut().flatten().zip(term.iter().flatten()) {
            *e += t;
        }
        // (Aσ)ⁿ b is the second column; σ/(n+1) and σ/((n+1)(n+2)).
        for i in 0..2 {
            m0[i] += sigma * term[i][1] / (nf + 1.0);
            m1[i] += sigma * term[i][1] / ((nf + 1.0) * (nf + 2.0));
        }
        term = mul(&term, &scaled);
        for t in term.iter_mut().flatten() {
            *t /= nf + 1.0;
        }
    }
    (exp, m0, m1)
}

fn mul(x: &Matrix, y: &Matrix) -> Matrix {
    [
        [
            x[0][0] * y[0][0] + x[0][1] * y[1][0],
            x[0][0] * y[0][1] + x[0][1] * y[1][1],
        ],
        [
            x[1][0] * y[0][0] + x[1][1] * y[1][0],
            x[1][0] * y[0][1] + x[1][1] * y[1][1],
        ],
    ]
}

/// e^{Aσ} in closed form, M₀b and M₁b through A⁻¹ (σ·‖A‖∞ > 0.5).
fn closed_form(a: f64, k: f64, sigma: f64) -> (Matrix, [f64; 2], [f64; 2]) {
    let half = 0.5 * a;
    let d = half * half - k;
    let x = d * sigma * sigma;
    // ec = e^{−aσ/2}·C, es = e^{−aσ/2}·S.
    let (ec, es) = if x.abs() < 1e-2 {
        // cosh(√x) and sinh(√x)/√x by their series in x; the next terms are
        // below x⁶/12! < 2e-21.
        let ch = 1.0
            + x * (1.0 / 2.0
                + x * (1.0 / 24.0 + x * (1.0 / 720.0 + x * (1.0 / 40320.0 + x / 3628800.0))));
        let sh = 1.0
            + x * (1.0 / 6.0
                + x * (1.0 / 120.0 + x * (1.0 / 5040.0 + x * (1.0 / 362880.0 + x / 39916800.0))));
        let e = (-half * sigma).exp();
        (e * ch, e * sigma * sh)
    } else if d > 0.0 {
        // Overdamped: combine the exponents so neither overflows.
        let root = d.sqrt();
        let fast = (-(half + root) * sigma).exp();
        let slow = (-(k / (half + root)) * sigma).exp(); // −(half − root), no cancellation
        (0.5 * (slow + fast), 0.5 * (slow - fast) / root)
    } else {
        let nu = (-d).sqrt();
        let e = (-half * sigma).exp();
        let (s, c) = (nu * sigma).sin_cos();
        (e * c, e * s / nu)
    };
    let phi = [[ec + half * es, es], [-k * es, ec - half * es]];
    // M₀b = A⁻¹(e^{Aσ} − I)b, M₁b = A⁻¹(M₀b/σ − b), A⁻¹ = [[−a, −1], [k, 0]]/k.
    let m0 = [(1.0 - phi[1][1] - a * phi[0][1]) / k, phi[0][1]];
    let m1 = [(1.0 - m0[1] / sigma - a * m0[0] / sigma) / k, m0[0] / sigma];
    (phi, m0, m1)
}

/// Position, velocity and acceleration of one DMP after a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DmpOutput {
    /// y.
    pub y: f64,
    /// ẏ = ω·z, per second.
    pub y_dot: f64,
    /// ÿ, per second squared.
    pub y_ddot: f64,
}

/// A DMP could not be built from weights and parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DmpError {
    /// The number of weights is not the formulation's N.
    #[error("{found} weights given, the formulation has {expected} basis functions")]
    WeightCount {
        /// N.
        expected: usize,
        /// Weights given.
        found: usize,
    },
    /// A weight is NaN or infinite.
    #[error("weight {index} is not finite ({value})")]
    NonFiniteWeight {
        /// Index i of w_i.
        index: usize,
        /// The value.
        value: f64,
    },
    /// g or r is NaN or infinite.
    #[error(transparent)]
    Modulation(#[from] ModulationError),
}

/// One rhythmic DMP: one coordinate of one foot.
///
/// Holds the weights w_i, the offset g and amplitude r with their targets,
/// and the state (y, ẏ). Step it with the shared [`PhaseStep`] and the
/// [`BasisActivation`] of its leg.
///
/// # Integration scheme
/// Within a step ω is constant, so in phase units s = ω·t the system is the
/// constant linear system d/ds (y, z) = A·(y, z) + (0, 1)·u(s) with
/// A = [[0, 1], [−α_zβ_z, −α_z]] and input u = α_zβ_z·g + r·f̂(φ). It is
/// integrated exactly for u linear over the step (first-order hold between
/// the values at the step's start and end):
///
/// x₁ = e^{Aσ}·x₀ + (M₀ − M₁)·b·u₀ + M₁·b·u₁,  σ = ω·dt,
/// M₀ = ∫₀^σ e^{As} ds, M₁ = (1/σ)∫₀^σ e^{As}(σ − s) ds.
///
/// The homogeneous part is exact for any σ (no stability limit, so a long
/// skipped tick is still a correct step), only the forcing is interpolated,
/// which costs one basis evaluation per step: the start value is the
/// previous step's end value. The goal and amplitude filters are linear too
/// and are stepped exactly (g₁ = g_t + (g₀ − g_t)·e^{−α_g σ}).
///
/// e^{Aσ} is the closed form e^{−α_zσ/2}(C·I + S·(A + α_z/2·I)) with
/// C = cosh(√d·σ), S = sinh(√d·σ)/√d, d = α_z²/4 − α_zβ_z (cos/sin when d < 0,
/// a series near d·σ² = 0, which covers the default critical damping d = 0).
/// M₀b and M₁b follow through A⁻¹; for σ·‖A‖∞ ≤ 0.5, where that form
/// loses digits to cancellation, all three come from their Taylor series.
///
/// # State and ω changes
/// The stored state is (y, ẏ) and z = ẏ/ω is formed per step, so when ω
/// changes y and ẏ are continuous and only ÿ jumps.
#[derive(Debug, Clone, PartialEq)]
pub struct RhythmicDmp {
    weights: Vec<f64>,
    goal: f64,
    goal_target: f64,
    amplitude: f64,
    amplitude_target: f64,
    output: DmpOutput,
    /// f̂ at the end of the previous step, the start value of the next one.
    forcing: f64,
    primed: bool,
}

impl RhythmicDmp {
    /// A DMP with `weights` (length N of `formulation`), offset `goal` (g)
    /// and amplitude `amplitude` (r), at rest at y = g.
    pub fn new(
        formulation: &Formulation,
        weights: Vec<f64>,
        goal: f64,
        amplitude: f64,
    ) -> Result<Self, DmpError> {
        let expected = formulation.basis_count();
        if weights.len() != expected {
            return Err(DmpError::WeightCount {
                expected,
                found: weights.len(),
            });
        }
        if let Some((index, &value)) = weights.iter().enumerate().find(|(_, w)| !w.is_finite()) {
            return Err(DmpError::NonFiniteWeight { index, value });
        }
        let goal = finite("goal", goal)?;
        let amplitude = finite("amplitude", amplitude)?;
        Ok(Self {
            weights,
            goal,
            goal_target: goal,
            amplitude,
            amplitude_target: amplitude,
            output: DmpOutput {
                y: goal,
                y_dot: 0.0,
                y_ddot: 0.0,
            },
            forcing: 0.0,
            primed: false,
        })
    }

    /// Advances by `step`, with the basis evaluated at this DMP's leg phase
    /// at the end of the step. No allocation; on error nothing changes.
    pub fn step(
        &mut self,
        step: &PhaseStep,
        activation: &BasisActivation,
    ) -> Result<DmpOutput, StepError> {
        let forcing_end = activation.forcing(&self.weights)?;
        let forcing_start = if self.primed {
            self.forcing
        } else {
            forcing_end
        };
        let c = &step.coefficients;
        let k = c.stiffness;
        let omega = step.omega();

        let goal = self.goal_target + (self.goal - self.goal_target) * c.goal_decay;
        let amplitude =
            self.amplitude_target + (self.amplitude - self.amplitude_target) * c.amplitude_decay;
        let u0 = k * self.goal + self.amplitude * forcing_start;
        let u1 = k * goal + amplitude * forcing_end;

        let y0 = self.output.y;
        let z0 = self.output.y_dot / omega;
        let p = &c.transition;
        let y = p[0][0] * y0 + p[0][1] * z0 + c.input_start[0] * u0 + c.input_end[0] * u1;
        let z = p[1][0] * y0 + p[1][1] * z0 + c.input_start[1] * u0 + c.input_end[1] * u1;

        self.goal = goal;
        self.amplitude = amplitude;
        self.forcing = forcing_end;
        self.primed = true;
        self.output = DmpOutput {
            y,
            y_dot: omega * z,
            y_ddot: omega * omega * (u1 - k * y - c.alpha_z * z),
        };
        Ok(self.output)
    }

    /// The last output (y, ẏ, ÿ).
    pub fn output(&self) -> DmpOutput {
        self.output
    }

    /// The weights w_i.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Replaces the weights w_i (N of them, finite), for a gait whose shape follows the task
    /// variables. No allocation; on error nothing changes. The forcing takes the new shape
    /// from the next step on: y and ẏ stay continuous, ÿ jumps with it.
    pub fn set_weights(&mut self, weights: &[f64]) -> Result<(), DmpError> {
        if weights.len() != self.weights.len() {
            return Err(DmpError::WeightCount {
                expected: self.weights.len(),
                found: weights.len(),
            });
        }
        if let Some((index, &value)) = weights.iter().enumerate().find(|(_, w)| !w.is_finite()) {
            return Err(DmpError::NonFiniteWeight { index, value });
        }
        self.weights.copy_from_slice(weights);
        Ok(())
    }

    /// Current (filtered) offset g.
    pub fn goal(&self) -> f64 {
        self.goal
    }

    /// Offset the goal filter is heading to.
    pub fn goal_target(&self) -> f64 {
        self.goal_target
    }

    /// Current (filtered) amplitude r.
    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// Amplitude the amplitude filter is heading to.
    pub fn amplitude_target(&self) -> f64 {
        self.amplitude_target
    }

    /// New offset target; g follows through τ·ġ = α_g(g_target − g), so y
    /// and ẏ stay continuous.
    pub fn set_goal(&mut self, goal: f64) -> Result<(), ModulationError> {
        self.goal_target = finite("goal", goal)?;
        Ok(())
    }

    /// New amplitude target; r follows through τ·ṙ = α_r(r_target − r).
    /// A negative r mirrors the learned shape about g.
    pub fn set_amplitude(&mut self, amplitude: f64) -> Result<(), ModulationError> {
        self.amplitude_target = finite("amplitude", amplitude)?;
        Ok(())
    }

    /// Sets g and its target at once, bypassing the filter (initialisation;
    /// mid-run it makes ÿ jump).
    pub fn set_goal_immediately(&mut self, goal: f64) -> Result<(), ModulationError> {
        self.goal = finite("goal", goal)?;
        self.goal_target = goal;
        Ok(())
    }

    /// Sets r and its target at once, bypassing the filter.
    pub fn set_amplitude_immediately(&mut self, amplitude: f64) -> Result<(), ModulationError> {
        self.amplitude = finite("amplitude", amplitude)?;
        self.amplitude_target = amplitude;
        Ok(())
    }

    /// Overwrites the state (y, ẏ); ÿ is reported as 0 until the next step.
    pub fn reset_state(&mut self, y: f64, y_dot: f64) -> Result<(), ModulationError> {
        let y = finite("y", y)?;
        let y_dot = finite("y_dot", y_dot)?;
        self.output = DmpOutput {
            y,
            y_dot,
            y_ddot: 0.0,
        };
        Ok(())
    }

    /// Puts the DMP on its limit cycle at the oscillator's current phase:
    /// g and r jump to their targets, then the DMP is integrated with time
    /// step `dt` from a rewound copy of `oscillator` until the transient has
    /// decayed below 1e-18 of its size (at most [`MAX_SETTLE_STEPS`]). Start-up
    /// only (it runs hundreds of steps), but allocation-free.
    pub fn settle_on_limit_cycle(
        &mut self,
        oscillator: &GaitOscillator,
        leg: Leg,
        basis: &VonMisesBasis,
        dt: f64,
    ) -> Result<(), StepError> {
        let (mut osc, steps) = rewound(oscillator, dt)?;
        let mut activation = BasisActivation::new();
        self.restart_at_rest();
        for _ in 0..steps {
            let step = osc.advance(dt)?;
            basis.evaluate(step.phase_of(leg), &mut activation)?;
            self.step(&step, &activation)?;
        }
        Ok(())
    }

    /// g and r jump to their targets, the state to rest at y = g, and the
    /// next step starts the forcing afresh (the start of a settling run).
    pub(crate) fn restart_at_rest(&mut self) {
        self.goal = self.goal_target;
        self.amplitude = self.amplitude_target;
        self.output = DmpOutput {
            y: self.goal,
            ..DmpOutput::default()
        };
        self.primed = false;
    }
}

/// Upper limit on the steps [`RhythmicDmp::settle_on_limit_cycle`] runs.
pub const MAX_SETTLE_STEPS: usize = 1_000_000;

/// A copy of `oscillator` moved back by the phase that a transient needs to
/// decay (e^{−λs}(1 + λs) < 1e-18 for λs = 45), and the number of steps of
/// length `dt` that bring it back to the current phase.
pub(crate) fn rewound(
    oscillator: &GaitOscillator,
    dt: f64,
) -> Result<(GaitOscillator, usize), StepError> {
    let sigma = oscillator.omega() * dt;
    if !(dt > 0.0 && sigma.is_finite()) {
        return Err(StepError::InvalidTimeStep { dt });
    }
    let span = 45.0 / oscillator.gains().slowest_decay();
    let steps = ((span / sigma).ceil() as usize).clamp(1, MAX_SETTLE_STEPS);
    let mut osc = oscillator.clone();
    // Exact target phase minus the steps; the accumulated rounding over the
    // run is ~steps·ulp(2π), far below anything the DMP resolves.
    osc.set_phase(oscillator.phase() - steps as f64 * sigma)
        .map_err(|_| StepError::InvalidTimeStep { dt })?;
    Ok((osc, steps))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dmp::DmpParams;

    fn gains(alpha_z: f64, beta_z: f64) -> Gains {
        Gains {
            alpha_z,
            stiffness: alpha_z * beta_z,
            alpha_g: 3.0,
            alpha_r: 5.0,
        }
    }

    /// Reference: integrate the augmented system (x, u with u̇ = slope) by
    /// RK4 with 20 000 substeps, for input u = 1 at the start and 0 at the
    /// end, and the reverse, and the homogeneous part.
    fn reference(g: &Gains, sigma: f64) -> (Matrix, [f64; 2], [f64; 2]) {
        let run = |x0: [f64; 2], u0: f64, u1: f64| -> [f64; 2] {
            let n = 20_000;
            let h = sigma / n as f64;
            let f = |x: [f64; 2], s: f64| {
                let u = u0 + (u1 - u0) * s / sigma;
                [x[1], -g.stiffness * x[0] - g.alpha_z * x[1] + u]
            };
            let mut x = x0;
            for i in 0..n {
                let s = i as f64 * h;
                let k1 = f(x, s);
                let k2 = f(
                    [x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1]],
                    s + 0.5 * h,
                );
                let k3 = f(
                    [x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1]],
                    s + 0.5 * h,
                );
                let k4 = f([x[0] + h * k3[0], x[1] + h * k3[1]], s + h);
                for j in 0..2 {
                    x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
                }
            }
            x
        };
        let c0 = run([1.0, 0.0], 0.0, 0.0);
        let c1 = run([0.0, 1.0], 0.0, 0.0);
        (
            [[c0[0], c1[0]], [c0[1], c1[1]]],
            run([0.0, 0.0], 1.0, 0.0),
            run([0.0, 0.0], 0.0, 1.0),
        )
    }

    #[test]
    fn discretisation_matches_a_fine_rk4_for_every_damping() {
        // Critically damped (default), under- and overdamped, and σ on both
        // sides of the Taylor/closed-form switch (σ·‖A‖∞ = 0.5 at σ ≈ 2.8e-3
        // for the defaults).
        for &(a, b) in &[(25.0, 6.25), (25.0, 20.0), (25.0, 1.0), (8.0, 2.0)] {
            let g = gains(a, b);
            for &sigma in &[1e-4, 2.7e-3, 2.9e-3, 4.5e-3, 0.05, 0.4, 2.0] {
                let c = StepCoefficients::new(&g, sigma);
                let (phi, s, e) = reference(&g, sigma);
                // RK4 with h = σ/2e4 has a global error ~ (h·‖A‖)⁴ < 1e-13 here;
                // the coefficients themselves are O(1) (Φ) and O(σ²) (inputs),
                // so compare with an absolute 1e-11 and a relative 1e-9.
                let close = |x: f64, y: f64| (x - y).abs() <= 1e-11 + 1e-9 * y.abs();
                for i in 0..2 {
                    for (got, want) in c.transition[i].iter().zip(&phi[i]) {
                        assert!(close(*got, *want), "Φ a={a} b={b} σ={sigma}");
                    }
                    assert!(
                        close(c.input_start[i], s[i]),
                        "Γ0 a={a} b={b} σ={sigma}: {:?} {:?}",
                        c.input_start,
                        s
                    );
                    assert!(
                        close(c.input_end[i], e[i]),
                        "Γ1 a={a} b={b} σ={sigma}: {:?} {:?}",
                        c.input_end,
                        e
                    );
                }
                assert!((c.goal_decay - (-3.0 * sigma).exp()).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn taylor_and_closed_form_agree_at_the_switch() {
        let g = gains(25.0, 6.25);
        let sigma = TAYLOR_LIMIT / (g.stiffness + g.alpha_z);
        let t = taylor(g.alpha_z, g.stiffness, sigma);
        let c = closed_form(g.alpha_z, g.stiffness, sigma);
        // The closed form loses ~ε·a/(kσ)·6/(kσ²) ≈ 3e-11 relative here.
        for i in 0..2 {
            assert!((t.1[i] - c.1[i]).abs() <= 1e-10 * t.1[i].abs().max(1e-300));
            assert!((t.2[i] - c.2[i]).abs() <= 1e-10 * t.2[i].abs().max(1e-300));
        }
        let zero = StepCoefficients::new(&g, 0.0);
        assert_eq!(zero.transition, [[1.0, 0.0], [0.0, 1.0]]);
        assert_eq!(zero.input_end, [0.0, 0.0]);
    }

    #[test]
    fn extreme_gains_stay_finite() {
        for &(a, b) in &[(1e6, 1e-6), (1e-3, 1e-3), (1e4, 1e4)] {
            for &sigma in &[1e-6, 0.01, 10.0, 1e3] {
                let c = StepCoefficients::new(&gains(a, b), sigma);
                let all = c
                    .transition
                    .iter()
                    .flatten()
                    .chain(&c.input_start)
                    .chain(&c.input_end);
                for v in all {
                    assert!(v.is_finite(), "a={a} b={b} σ={sigma}: {c:?}");
                }
            }
        }
    }

    #[test]
    fn construction_rejects_bad_weights_and_parameters() {
        let f = Formulation::new(DmpParams::with_basis_count(4)).unwrap();
        assert_eq!(
            RhythmicDmp::new(&f, vec![0.0; 3], 0.0, 1.0).unwrap_err(),
            DmpError::WeightCount {
                expected: 4,
                found: 3
            }
        );
        assert!(matches!(
            RhythmicDmp::new(&f, vec![0.0, f64::NAN, 0.0, 0.0], 0.0, 1.0),
            Err(DmpError::NonFiniteWeight { index: 1, .. })
        ));
        assert!(matches!(
            RhythmicDmp::new(&f, vec![0.0; 4], f64::INFINITY, 1.0),
            Err(DmpError::Modulation(ModulationError::NonFinite {
                quantity: "goal",
                ..
            }))
        ));
        let mut d = RhythmicDmp::new(&f, vec![0.0; 4], 0.0, 1.0).unwrap();
        assert!(d.set_goal(f64::NAN).is_err());
        assert!(d.set_amplitude(f64::NEG_INFINITY).is_err());
        assert!(d.reset_state(0.0, f64::NAN).is_err());
        assert_eq!(d.goal_target(), 0.0);
        assert_eq!(d.amplitude_target(), 1.0);
    }
}

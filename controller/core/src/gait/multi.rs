//! A gait learned from several demonstrations (issue 14; beyond the paper, which learns from
//! one): the primitives' weights w_i, amplitudes r and offsets g become functions of the task
//! variables, so a generalised gait changes shape with the step period instead of only being
//! rescaled in amplitude and time.
//!
//! # Why
//! With one demonstration the DMPs reach another gait by r (amplitude) and ω (time) only. The
//! reference pattern (a linear inverted pendulum) scales exactly with step length at a fixed
//! step period, but its shape depends on the period (sway and fore-aft motion are hyperbolic
//! functions of T·√(g/z_c)), so one demonstration is exact only at its own step period.
//!
//! # The model
//! Each demonstration d is learned as a [`LearnedModel`] of its own (all on one formulation,
//! their phases aligned: see [`learn_gait_set`]) and its task variables are measured on its
//! rollout ([`TaskEstimate`]). Its parameters are then normalised by its task variables with
//! the single-demonstration mapping's own rules ([`super::task`]), per primitive:
//!
//! | coordinate | a (amplitude per task variable) | b (offset) |
//! |---|---|---|
//! | X | r / s | g |
//! | Y | r / A(T_step, h) (the pendulum's sway) | g ∓ w/2 |
//! | Z | r / c | (g − r) + h (the stance level against the hip height) |
//!
//! and every normalised quantity q (a, b and the N weights of each of the six primitives) is
//! regressed on features of x = ln(T_step/T₀) and σ = ln(s/s₀) (T₀, s₀: the first
//! demonstration's step period and step length): the first of 1, x, x², σ, x·σ that the
//! demonstrations determine, at most as many as there are demonstrations. With 2 to 3
//! demonstrations at different step periods that is exact interpolation by a line or a
//! parabola in the log of the period; a fourth and fifth at other step lengths add σ and x·σ;
//! more demonstrations than features are fitted by least squares. A feature the demonstrations
//! do not determine (σ when all have one step length) is left out, which makes the gait's
//! shape independent of it, as with one demonstration.
//!
//! At a request (s, v, c, h, w) with step period T = s/v the regression gives q, hence the
//! weights and r = a·s, a·A(T, h), a·c and g = b, b ± w/2, b − h + r: a
//! [`TaskMapping`] anchored at the request ([`MultiGait::mapping_at`]) and its weights
//! ([`MultiGait::weights_into`]), both allocation-free, so the walker can follow a command. ω
//! is π·v/s as always.
//!
//! The regression is not stored in the model file: it is recomputed from the demonstrations
//! when the model is loaded (deterministic, and the file holds only what was learned).

use nalgebra::{DMatrix, SVD};

use crate::dmp::{Axis, DemonstrationSet, LearnedModel, Leg, MAX_BASIS};
use crate::leg::PerLeg;

use super::learned::{LearnedGait, LearnedGaitError, DMP_NAMES};
use super::pattern::lipm_sway_amplitude;
use super::task::{TaskEstimate, TaskMapping, TaskRequest};

/// Most demonstrations of one model (the 2 to 5, with room).
pub const MAX_DEMONSTRATIONS: usize = 8;

/// A feature of the task variables in the regression: x = ln(T_step/T₀), σ = ln(s/s₀).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feature {
    /// 1.
    Constant,
    /// x.
    LogPeriod,
    /// x².
    LogPeriodSquared,
    /// σ.
    LogStep,
    /// x·σ.
    LogPeriodLogStep,
}

impl Feature {
    /// The order features are taken in: the step period first (it governs the shape), then the
    /// step length.
    pub const CANDIDATES: [Feature; 5] = [
        Feature::Constant,
        Feature::LogPeriod,
        Feature::LogPeriodSquared,
        Feature::LogStep,
        Feature::LogPeriodLogStep,
    ];

    fn value(self, x: f64, sigma: f64) -> f64 {
        match self {
            Feature::Constant => 1.0,
            Feature::LogPeriod => x,
            Feature::LogPeriodSquared => x * x,
            Feature::LogStep => sigma,
            Feature::LogPeriodLogStep => x * sigma,
        }
    }

    /// How the feature is written in reports.
    pub fn name(self) -> &'static str {
        match self {
            Feature::Constant => "1",
            Feature::LogPeriod => "ln(T/T0)",
            Feature::LogPeriodSquared => "ln(T/T0)^2",
            Feature::LogStep => "ln(s/s0)",
            Feature::LogPeriodLogStep => "ln(T/T0)*ln(s/s0)",
        }
    }
}

/// A feature column is kept only if it adds a direction this large (relative singular value)
/// to the ones before: below it, the demonstrations do not tell it apart.
const RANK_TOLERANCE: f64 = 1e-6;

/// Normalised quantities per primitive: a and b, then the N weights.
const SCALARS: usize = 2;

/// A gait learned from several demonstrations; see the module docs.
#[derive(Debug, Clone)]
pub struct MultiGait {
    set: DemonstrationSet,
    bases: Vec<TaskEstimate>,
    features: Vec<Feature>,
    /// T₀ and s₀: the first demonstration's step period and step length.
    origin: (f64, f64),
    basis_count: usize,
    /// Per quantity (primitive-major: [a, b, w_0 … w_{N−1}] of left x, y, z, right x, y, z),
    /// one coefficient per feature.
    coefficients: Vec<f64>,
    com_above_hip: f64,
}

impl MultiGait {
    /// Measures each demonstration's task variables and fits the regression.
    /// `com_above_hip`: the robot's centre-of-mass height above the hip (m), for the sway.
    pub fn new(set: DemonstrationSet, com_above_hip: f64) -> Result<Self, LearnedGaitError> {
        let demos = set.demonstrations();
        if demos.len() > MAX_DEMONSTRATIONS {
            return Err(LearnedGaitError::Regression(format!(
                "{} demonstrations; at most {MAX_DEMONSTRATIONS}",
                demos.len()
            )));
        }
        let basis_count = demos[0].params().basis_count;
        let mut bases = Vec::with_capacity(demos.len());
        let mut rows = Vec::with_capacity(demos.len());
        for d in demos {
            let single = LearnedGait::new(d.clone(), com_above_hip)?;
            let base = *single.base();
            rows.push(normalised(d, &base, com_above_hip)?);
            bases.push(base);
        }
        let origin = (bases[0].step_period(), bases[0].step_length);
        let at = |b: &TaskEstimate| {
            (
                (b.step_period() / origin.0).ln(),
                (b.step_length / origin.1).ln(),
            )
        };
        let features = select_features(&bases.iter().map(at).collect::<Vec<_>>());
        let design = DMatrix::from_fn(bases.len(), features.len(), |i, f| {
            let (x, sigma) = at(&bases[i]);
            features[f].value(x, sigma)
        });
        let quantities = rows[0].len();
        let targets = DMatrix::from_fn(rows.len(), quantities, |i, q| rows[i][q]);
        let svd = SVD::new(design, true, true);
        let beta = svd
            .solve(&targets, RANK_TOLERANCE)
            .map_err(|e| LearnedGaitError::Regression(e.to_string()))?;
        // beta is features × quantities; store quantity-major.
        let coefficients: Vec<f64> = (0..quantities)
            .flat_map(|q| (0..features.len()).map(move |f| (q, f)))
            .map(|(q, f)| beta[(f, q)])
            .collect();
        if let Some(bad) = coefficients.iter().find(|c| !c.is_finite()) {
            return Err(LearnedGaitError::Regression(format!(
                "a coefficient is not finite ({bad})"
            )));
        }
        Ok(Self {
            set,
            bases,
            features,
            origin,
            basis_count,
            coefficients,
            com_above_hip,
        })
    }

    /// The demonstrations.
    pub fn set(&self) -> &DemonstrationSet {
        &self.set
    }

    /// Each demonstration's task variables, measured on its rollout.
    pub fn bases(&self) -> &[TaskEstimate] {
        &self.bases
    }

    /// The features regressed on, in order.
    pub fn features(&self) -> &[Feature] {
        &self.features
    }

    /// The first demonstration's model: its primitives' names, phase offsets and
    /// formulation serve the gait; only its parameters are replaced.
    pub fn reference(&self) -> &LearnedModel {
        &self.set.demonstrations()[0]
    }

    /// The normalised quantity `q` at the features' values `phi`.
    fn quantity(&self, q: usize, phi: &[f64; 5]) -> f64 {
        let f = self.features.len();
        self.coefficients[q * f..(q + 1) * f]
            .iter()
            .zip(phi)
            .map(|(c, p)| c * p)
            .sum()
    }

    fn phi(&self, req: &TaskRequest) -> [f64; 5] {
        let x = (req.step_period() / self.origin.0).ln();
        let sigma = (req.step_length / self.origin.1).ln();
        let mut phi = [0.0; 5];
        for (p, f) in phi.iter_mut().zip(&self.features) {
            *p = f.value(x, sigma);
        }
        phi
    }

    /// The single-demonstration mapping that gives this gait's parameters at `req` (anchored
    /// there: its base is the request itself), with fore-aft offset `x_offset`. Pure,
    /// allocation-free.
    pub fn mapping_at(&self, req: &TaskRequest, x_offset: f64) -> TaskMapping {
        let phi = self.phi(req);
        let reference = &self.bases[0];
        let step_period = req.step_period();
        let sway = lipm_sway_amplitude(
            reference.step_width,
            step_period,
            reference.double_support_fraction,
            req.hip_height + self.com_above_hip,
        );
        let mut g0 = [[0.0; 3]; 2];
        let mut r0 = [[0.0; 3]; 2];
        for leg in 0..2 {
            let side = if leg == 0 { 1.0 } else { -1.0 };
            for axis in 0..3 {
                let q = (leg * 3 + axis) * (SCALARS + self.basis_count);
                let (a, b) = (self.quantity(q, &phi), self.quantity(q + 1, &phi));
                let (r, g) = match axis {
                    0 => (a * req.step_length, b),
                    1 => (a * sway, b + side * 0.5 * req.step_width),
                    _ => {
                        let r = a * req.clearance;
                        (r, b - req.hip_height + r)
                    }
                };
                g0[leg][axis] = g;
                r0[leg][axis] = r;
            }
        }
        TaskMapping {
            base: TaskEstimate {
                step_length: req.step_length,
                speed: req.speed,
                clearance: req.clearance,
                hip_height: req.hip_height,
                step_width: req.step_width,
                double_support_fraction: reference.double_support_fraction,
                cycle_period: 2.0 * step_period,
            },
            g0: PerLeg::from_array(g0),
            r0: PerLeg::from_array(r0),
            com_above_hip: self.com_above_hip,
            x_offset,
        }
    }

    /// The weights of `leg`'s `axis` primitive at `req`, written into `out` (N of them).
    /// Allocation-free.
    pub fn weights_into(&self, req: &TaskRequest, leg: Leg, axis: Axis, out: &mut [f64]) {
        let phi = self.phi(req);
        let q0 = (leg.index() * 3 + axis.index()) * (SCALARS + self.basis_count) + SCALARS;
        for (i, w) in out.iter_mut().enumerate().take(self.basis_count) {
            *w = self.quantity(q0 + i, &phi);
        }
    }

    /// Sets the six DMPs' weights for `req`. Allocation-free (the weights go through a buffer
    /// on the stack).
    pub fn apply_weights(
        &self,
        req: &TaskRequest,
        prims: &mut crate::dmp::BipedPrimitives,
    ) -> Result<(), crate::dmp::DmpError> {
        let mut buffer = [0.0; MAX_BASIS];
        let n = self.basis_count;
        for leg in Leg::BOTH {
            for axis in Axis::ALL {
                self.weights_into(req, leg, axis, &mut buffer[..n]);
                prims.dmp_mut(leg, axis).set_weights(&buffer[..n])?;
            }
        }
        Ok(())
    }
}

/// A demonstration's normalised quantities (see the module docs), primitive by primitive.
fn normalised(
    model: &LearnedModel,
    base: &TaskEstimate,
    com_above_hip: f64,
) -> Result<Vec<f64>, LearnedGaitError> {
    let sway = lipm_sway_amplitude(
        base.step_width,
        base.step_period(),
        base.double_support_fraction,
        base.hip_height + com_above_hip,
    );
    let mut out = Vec::new();
    for leg in Leg::BOTH {
        let side = if leg == Leg::Left { 1.0 } else { -1.0 };
        for (axis, name) in DMP_NAMES[leg].iter().enumerate() {
            let p = model.primitive(name).ok_or_else(|| {
                LearnedGaitError::Biped(crate::dmp::BipedError::MissingPrimitive {
                    name: (*name).to_owned(),
                })
            })?;
            let (a, b) = match axis {
                0 => (p.amplitude / base.step_length, p.goal),
                1 => (p.amplitude / sway, p.goal - side * 0.5 * base.step_width),
                _ => (
                    p.amplitude / base.clearance,
                    p.goal - p.amplitude + base.hip_height,
                ),
            };
            out.push(a);
            out.push(b);
            out.extend_from_slice(&p.weights);
        }
    }
    Ok(out)
}

/// The first features of [`Feature::CANDIDATES`] that the demonstrations at `points` (x, σ)
/// determine: each must add a direction to the ones before, and there are at most as many as
/// demonstrations.
fn select_features(points: &[(f64, f64)]) -> Vec<Feature> {
    let mut chosen: Vec<Feature> = Vec::new();
    for candidate in Feature::CANDIDATES {
        if chosen.len() == points.len() {
            break;
        }
        let mut trial = chosen.clone();
        trial.push(candidate);
        let m = DMatrix::from_fn(points.len(), trial.len(), |i, f| {
            trial[f].value(points[i].0, points[i].1)
        });
        let sv = m.singular_values();
        let largest = sv.max();
        if largest > 0.0 && sv.min() > RANK_TOLERANCE * largest {
            chosen = trial;
        }
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn features_follow_what_the_demonstrations_vary() {
        // Three step periods at one step length: a parabola in x, no σ.
        let p = [(0.0, 0.0), (-0.9, 0.0), (0.9, 0.0)];
        assert_eq!(
            select_features(&p),
            [
                Feature::Constant,
                Feature::LogPeriod,
                Feature::LogPeriodSquared
            ]
        );
        // Two at one period and two step lengths: a line in σ.
        let p = [(0.0, 0.0), (0.0, 0.4)];
        assert_eq!(select_features(&p), [Feature::Constant, Feature::LogStep]);
        // Two periods, one of them at a second step length: x² is not determined by two
        // distinct periods, σ is.
        let p = [(0.0, 0.0), (0.0, 0.3), (0.7, 0.0)];
        assert_eq!(
            select_features(&p),
            [Feature::Constant, Feature::LogPeriod, Feature::LogStep]
        );
        // Five well spread: all five.
        let p = [
            (0.0, 0.0),
            (-0.8, 0.1),
            (0.8, -0.2),
            (0.3, 0.4),
            (-0.4, -0.3),
        ];
        assert_eq!(select_features(&p).len(), 5);
        // More demonstrations than determinable features: least squares on those.
        let p = [(0.0, 0.0), (0.5, 0.0), (-0.5, 0.0), (1.0, 0.0)];
        assert_eq!(select_features(&p).len(), 3);
    }
}

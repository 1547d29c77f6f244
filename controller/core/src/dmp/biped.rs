//! The six DMPs of a biped (x, y, z of each foot) on one gait oscillator:
//! one basis evaluation per leg and tick, shared by the leg's three DMPs.

use std::f64::consts::PI;

use super::basis::{BasisActivation, VonMisesBasis};
use super::canonical::{GaitOscillator, Leg};
use super::error::{ModulationError, StepError};
use super::model_file::LearnedModel;
use super::params::{Formulation, ParamsError};
use super::transform::{rewound, DmpError, DmpOutput, RhythmicDmp};
use crate::leg::PerLeg;

/// A task-space coordinate of a foot in the hip frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// Forward; its amplitude r is half the step length.
    X,
    /// Lateral; carries the sway.
    Y,
    /// Vertical; its g is minus the hip height, its shape the clearance.
    Z,
}

impl Axis {
    /// X, Y, Z.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    /// 0, 1, 2.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// The six outputs of a tick, `feet[leg][axis.index()]`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BipedOutput {
    /// Each foot's x, y, z.
    pub feet: PerLeg<[DmpOutput; 3]>,
}

impl BipedOutput {
    /// The output of one coordinate.
    pub fn get(&self, leg: Leg, axis: Axis) -> DmpOutput {
        self.feet[leg][axis.index()]
    }
}

/// Building a [`BipedPrimitives`] from a model failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BipedError {
    /// The model has no primitive of that name.
    #[error("the model has no primitive named '{name}'")]
    MissingPrimitive {
        /// The name asked for.
        name: String,
    },
    /// A primitive was learned at another phase offset than its leg runs at.
    #[error("primitive '{name}' was learned at phase offset {found} rad, the {leg:?} leg runs at {expected} rad")]
    PhaseOffsetMismatch {
        /// Primitive name.
        name: String,
        /// The leg it was assigned to.
        leg: Leg,
        /// The leg's offset (0 or π).
        expected: f64,
        /// The primitive's offset.
        found: f64,
    },
    /// The model's formulation is invalid.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// A DMP could not be built.
    #[error(transparent)]
    Dmp(#[from] DmpError),
    /// The model's ω is invalid.
    #[error(transparent)]
    Modulation(#[from] ModulationError),
}

/// Oscillator, per-leg basis activations and the six DMPs of a gait.
/// [`tick`](Self::tick) is the per-millisecond call: one phase
/// advance, two basis evaluations, six transformation steps, no allocation.
#[derive(Debug, Clone)]
pub struct BipedPrimitives {
    oscillator: GaitOscillator,
    basis: VonMisesBasis,
    activations: PerLeg<BasisActivation>,
    dmps: PerLeg<[RhythmicDmp; 3]>,
}

impl BipedPrimitives {
    /// Assembles the six DMPs of `formulation` (x, y, z per leg) on `oscillator`.
    pub fn new(
        formulation: &Formulation,
        oscillator: GaitOscillator,
        left: [RhythmicDmp; 3],
        right: [RhythmicDmp; 3],
    ) -> Result<Self, DmpError> {
        let n = formulation.basis_count();
        for dmp in left.iter().chain(&right) {
            if dmp.weights().len() != n {
                return Err(DmpError::WeightCount {
                    expected: n,
                    found: dmp.weights().len(),
                });
            }
        }
        Ok(Self {
            oscillator,
            basis: formulation.basis().clone(),
            activations: PerLeg::from_fn(|_| BasisActivation::new()),
            dmps: PerLeg { left, right },
        })
    }

    /// The six DMPs of a learned model: `names[leg][axis]` are the primitive
    /// names (x, y, z of each leg), all of a leg learned at one phase offset,
    /// the right leg's π after the left's (within 1e-9 rad): the offsets of
    /// [`Leg::phase_offset`] plus a common shift ψ (a demonstration whose
    /// first sample was learned at phase ψ). Starts at phase 0 and the
    /// model's ω, with the DMPs at rest at y = g; call
    /// [`settle_on_limit_cycle`](Self::settle_on_limit_cycle) to start on
    /// the learned orbit.
    pub fn from_model(model: &LearnedModel, names: PerLeg<[&str; 3]>) -> Result<Self, BipedError> {
        let formulation = model.formulation()?;
        let shift = model
            .primitive(names[Leg::Left][0])
            .map_or(0.0, |p| p.phase_offset - Leg::Left.phase_offset());
        let build = |leg: Leg, name: &str| -> Result<RhythmicDmp, BipedError> {
            let p = model
                .primitive(name)
                .ok_or_else(|| BipedError::MissingPrimitive {
                    name: name.to_owned(),
                })?;
            let expected = leg.phase_offset() + shift;
            let diff = (p.phase_offset - expected).rem_euclid(2.0 * PI);
            if diff.min(2.0 * PI - diff) > 1e-9 {
                return Err(BipedError::PhaseOffsetMismatch {
                    name: name.to_owned(),
                    leg,
                    expected,
                    found: p.phase_offset,
                });
            }
            Ok(RhythmicDmp::new(
                &formulation,
                p.weights.clone(),
                p.goal,
                p.amplitude,
            )?)
        };
        let leg = |leg: Leg| -> Result<[RhythmicDmp; 3], BipedError> {
            let n = &names[leg];
            Ok([build(leg, n[0])?, build(leg, n[1])?, build(leg, n[2])?])
        };
        let oscillator = GaitOscillator::new(&formulation, model.omega(), 0.0)?;
        Ok(Self::new(
            &formulation,
            oscillator,
            leg(Leg::Left)?,
            leg(Leg::Right)?,
        )?)
    }

    /// One tick of length `dt` (the true time since the last tick).
    pub fn tick(&mut self, dt: f64) -> Result<BipedOutput, StepError> {
        let step = self.oscillator.advance(dt)?;
        let mut out = BipedOutput::default();
        for leg in Leg::BOTH {
            let activation = &mut self.activations[leg];
            self.basis.evaluate(step.phase_of(leg), activation)?;
            for (o, dmp) in out.feet[leg].iter_mut().zip(self.dmps[leg].iter_mut()) {
                *o = dmp.step(&step, activation)?;
            }
        }
        Ok(out)
    }

    /// The shared oscillator.
    pub fn oscillator(&self) -> &GaitOscillator {
        &self.oscillator
    }

    /// The shared oscillator, to change ω or reset the phase.
    pub fn oscillator_mut(&mut self) -> &mut GaitOscillator {
        &mut self.oscillator
    }

    /// One DMP.
    pub fn dmp(&self, leg: Leg, axis: Axis) -> &RhythmicDmp {
        &self.dmps[leg][axis.index()]
    }

    /// One DMP, to change its g or r.
    pub fn dmp_mut(&mut self, leg: Leg, axis: Axis) -> &mut RhythmicDmp {
        &mut self.dmps[leg][axis.index()]
    }

    /// Puts all six DMPs on their limit cycles at the current phase (see
    /// [`RhythmicDmp::settle_on_limit_cycle`]); start-up only.
    pub fn settle_on_limit_cycle(&mut self, dt: f64) -> Result<(), StepError> {
        let (oscillator, steps) = rewound(&self.oscillator, dt)?;
        let current = std::mem::replace(&mut self.oscillator, oscillator);
        for dmp in self.dmps.left.iter_mut().chain(self.dmps.right.iter_mut()) {
            dmp.restart_at_rest();
        }
        let result = (0..steps).try_for_each(|_| self.tick(dt).map(|_| ()));
        self.oscillator = current;
        result
    }
}

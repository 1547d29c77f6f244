//! Rhythmic DMP core (Table I). (docs to come)

mod basis;
mod canonical;
mod error;
mod learn;
mod model_file;
mod params;
mod transform;

pub use basis::{BasisActivation, VonMisesBasis, KERNEL_CUTOFF};
pub use biped::{Axis, BipedError, BipedOutput, BipedPrimitives};
pub use canonical::{GaitOscillator, Leg, PhaseStep};
pub use error::{ModulationError, StepError};
pub use learn::{estimate_period, learn, DemoChannel, DemoError, LearnOptions, PeriodSpec};
pub use model_file::{
    LearnedModel, LearnedPrimitive, ModelError, ModelFileError, Provenance, TextLocation,
    FORMAT_VERSION,
};
pub use params::{DmpParams, Formulation, ParamsError, MAX_BASIS};
pub use transform::{DmpError, DmpOutput, RhythmicDmp, MAX_SETTLE_STEPS};
mod biped;
#[cfg(test)]
mod tests;

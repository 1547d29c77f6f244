//! dmpwalk's lab: the offline tools and the paper's experiments, built on the cores
//! (`dmpwalk-core`) and, for the simulated runs, the runtime's `hil` (`dmpwalk-runtime`).
//!
//! | module | what |
//! |---|---|
//! | [`tools`] | `dmpwalk demo`, `learn`, `rollout`, `plot`: demonstrations, learning, generalisation, figures |
//! | [`figure`] | the figure scripts' interface: a JSON spec file per figure, drawn by the sim host's Python |
//! | [`import`] | `dmpwalk robot import`: a robot file from the user's MJCF and joint map |
//! | [`generalize`] | the paper's Fig. 3: generalisation over step length × speed, kinematic and simulated |
//! | [`uneven`] | the paper's Fig. 4: a step up or down with and without the ground adaptation |
//! | [`trial`] | one trial: a lockstep HIL run from a JSON spec to a result record |
//! | [`sweep`] | the trial runner: worker processes, the streamed, resumable results file |
//! | [`ray`] | the runner's Ray executor: one Ray task per trial on a cluster's nodes |
//! | [`robustness`] | issue 15.3's seeded Monte Carlo over terrain and disturbances, feedback off/on |
//!
//! One point of the paper's Fig. 3, kinematically: the DMPs learned from the base gait,
//! generalised to a longer and faster step, against the reference pattern of that step:
//!
//! ```
//! use dmpwalk_lab::generalize::{Experiment, GeneralizeConfig};
//!
//! let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/generalize.toml");
//! let experiment = Experiment::new(GeneralizeConfig::load(file.as_ref())?)?;
//! let base = experiment.config.base;
//! let point = experiment.kinematic(1.2 * base.step_length, 1.2 * base.speed)?;
//! // The same step period as the demonstration's: the rescaling is nearly exact.
//! assert!(point.kin_rmse_mean < 1e-3, "{} m", point.kin_rmse_mean);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod figure;
pub mod generalize;
pub mod import;
pub mod ray;
pub mod robustness;
pub mod sweep;
pub mod tools;
pub mod trial;
pub mod uneven;

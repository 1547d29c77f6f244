//! dmpwalk's lab: the offline tools and the paper's experiments, built on the cores
//! (`dmpwalk-core`) and, for the simulated runs, the runtime's `hil` (`dmpwalk-runtime`).
//!
//! | module | what |
//! |---|---|
//! | [`tools`] | `dmpwalk demo`, `learn`, `rollout`, `plot`: demonstrations, learning, generalisation, figures |
//! | [`generalize`] | the paper's Fig. 3: generalisation over step length × speed, kinematic and simulated |
//! | [`uneven`] | the paper's Fig. 4: a step up or down with and without the ground adaptation |
//! | [`trial`] | one trial: a lockstep HIL run from a JSON spec to a result record |
//! | [`sweep`] | the trial runner: worker processes, the streamed, resumable results file |
//! | [`robustness`] | issue 15.3's seeded Monte Carlo over terrain and disturbances, feedback off/on |
//!
//! ```no_run
//! use dmpwalk_lab::generalize::{Experiment, GeneralizeConfig};
//!
//! let config = GeneralizeConfig::load("configs/generalize.toml".as_ref())?;
//! let experiment = Experiment::new(config)?;
//! let point = experiment.kinematic(0.25, 0.4)?;
//! println!("mean RMSE {:.2} mm", point.kin_rmse_mean * 1e3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod generalize;
pub mod robustness;
pub mod sweep;
pub mod tools;
pub mod trial;
pub mod uneven;

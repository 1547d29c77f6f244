//! dmpwalk's pure cores: biped walking with rhythmic dynamic movement primitives learned in task
//! space from one demonstration.
//!
//! Nothing here does I/O: no IPC, no files, no processes, no logging. The runtime
//! (`dmpwalk-runtime`) reads the files, runs the 1 kHz loop and talks to the robot; this crate
//! computes. `make lint` checks that none of iceoryx2, serde_json, mcap, indicatif, rtrb,
//! sd-notify or signal-hook is in its dependency tree.
//!
//! | module | what |
//! |---|---|
//! | [`dmp`] | the paper's Table I: rhythmic DMPs, their shared oscillator, learning, model text |
//! | [`gait`] | the reference walking pattern (the teacher), demonstrations, task variables → DMP parameters, the learned gait |
//! | [`ik`] | closed-form leg inverse and forward kinematics |
//! | [`robot`] | the robot model parsed and validated from `robot.toml` text |
//! | [`walk`] | the walker: the six DMPs over start, walk and stop ramps, and the impact-triggered ground adaptation |
//! | [`feedback`] | balance feedback as coupling terms on the DMPs: foot placement, torso attitude, phase, ground |
//! | [`control`] | the control law of one tick (states, stand-up, walk, operator requests) |
//! | [`state`] | the controller's state, and why a safe stop happened |
//! | [`leg`] | the one leg type and a value per leg |
//! | [`fall`] | the one fall rule |
//! | [`settings`] | the controller's settings (the config sections the control law reads) |
//! | [`record`] | the per-tick record and its one column table (CSV, MCAP, reader) |
//!
//! One demonstration, learned once, then generalised by task variables alone:
//!
//! ```
//! use dmpwalk_core::dmp::{DmpParams, PeriodSpec, Provenance};
//! use dmpwalk_core::gait::learned::{learn_gait, LearnedGait};
//! use dmpwalk_core::gait::pattern::{GaitParameters, ReferencePattern};
//! use dmpwalk_core::gait::task::TaskRequest;
//!
//! // The teacher: one cycle of the reference pattern at 1 kHz.
//! let demo = ReferencePattern::new(GaitParameters::PROTOTYPE)?.sample(1000.0, 1)?;
//! let provenance = Provenance { source: "reference pattern".into(), created: "doc".into() };
//! let learned = learn_gait(&demo, &DmpParams::default(), PeriodSpec::SinglePeriod, provenance)?;
//! let model = LearnedGait::new(learned, 0.05)?;
//!
//! // A longer step at the same speed: only the DMPs' r and ω change.
//! let mut longer = TaskRequest::of(model.base());
//! longer.step_length *= 1.2;
//! let feet = model.rollout(&longer, 1, 1e-3)?;
//! assert!(feet.len() > 100);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

// Numerical code indexes several parallel arrays ([leg][axis], joints) in one loop; indices read
// better there than zipped iterators.
#![allow(clippy::needless_range_loop)]
pub mod chain;
pub mod control;
pub mod dmp;
pub mod fall;
pub mod feedback;
pub mod gait;
pub mod ik;
pub mod import;
pub mod leg;
pub mod record;
pub mod robot;
pub mod settings;
pub mod state;
pub mod walk;

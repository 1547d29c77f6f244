//! Task-space gait: the reference walking pattern that teaches the six DMPs, and the
//! demonstration file format.
//!
//! - [`pattern`]: [`ReferencePattern`], both feet in the hip frame (x forward, y left, z up,
//!   origin midway between the hips) as periodic functions of time, for any [`GaitParameters`]
//!   (step length, width, hip height, clearance, step period or speed, double support), with
//!   the hip moving as a linear inverted pendulum solved in closed form. t = 0 is the left
//!   foot's lift-off; the right leg runs half a cycle behind.
//! - [`defaults`]: [`defaults::GaitDefaults`], stance, gait and servo defaults scaled to a robot
//!   from the built-in walk (issue 18.4).
//! - [`demo_csv`]: [`Demonstration`] (a validated time series) and its CSV file,
//!   `t,left_x,left_y,left_z,right_x,right_y,right_z`, with errors that name the line and column.
//!
//! ```
//! use dmpwalk_core::gait::{read_demo, write_demo, DemoRequirements, GaitParameters,
//!                          PeriodClaim, ReferencePattern};
//!
//! let pattern = ReferencePattern::new(GaitParameters::PROTOTYPE)?;
//! let feet = pattern.feet_at(0.35); // mid-swing of the left foot
//! assert!((feet.left[2] - (-0.56 + 0.04)).abs() < 1e-12);
//!
//! let demo = pattern.sample(200.0, 1)?; // one closed cycle at 200 Hz
//! let mut csv = Vec::new();
//! write_demo(&mut csv, &demo)?; // files: dmpwalk_runtime::files::write_demo_file
//! let one_period = DemoRequirements {
//!     period: PeriodClaim::ExactlyOne { tolerance: 1e-6 },
//!     ..DemoRequirements::default()
//! };
//! let back = read_demo(csv.as_slice(), &one_period)?;
//! assert_eq!(back, demo);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod defaults;
pub mod demo_csv;
pub mod learned;
#[cfg(test)]
mod learning_tests;
pub mod multi;
pub mod pattern;
pub mod task;

pub use demo_csv::{
    line_of_sample, read_demo, read_demo_filled, write_demo, DemoFileError, DemoFormatError,
    DemoRequirements, Demonstration, DemonstrationError, FillPolicy, FilledGap, FootCoordinate,
    MissingValue, PeriodClaim, DEFAULT_MIN_SAMPLES, DEMO_HEADER,
};
pub use pattern::{
    lipm_stance_excursion, lipm_sway_amplitude, pendulum_rate, ComState, Feet, FeetMotion,
    GaitParameter, GaitParameterError, GaitParameters, Leg, ReferencePattern, SamplingError,
    Support, GRAVITY,
};

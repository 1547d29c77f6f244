//! The controller's settings: the sections of a controller config file that the control law
//! reads (`[stance]`, `[gains]`, `[gait]`, `[feedback]`, `[[script]]`) and the control period.
//!
//! The runtime reads the file, rejects unknown fields and checks every range
//! (`dmpwalk_runtime::config`), then hands these over as [`ControllerSettings`]; nothing here
//! touches a file.

use std::path::PathBuf;

use ipc_schema::LEG_JOINTS;
use serde::Deserialize;

use crate::feedback::FeedbackConfig;
use crate::walk::AdaptationConfig;

/// `[stance]`: the standing pose.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StanceConfig {
    /// Height of the pelvis origin above the soles (m).
    pub hip_height: f64,
    /// Lateral distance between the two feet's reference points (m).
    pub step_width: f64,
    /// Forward offset of both feet in the hip frame (m).
    pub foot_x: f64,
    /// Time to move from the initial pose into the stance (s).
    pub stand_up_time: f64,
}

/// `[gains]`: joint servo gains per leg joint (hip yaw, roll, pitch, knee, ankle pitch, roll),
/// the same for both legs.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsConfig {
    /// Position gains (N·m/rad).
    pub kp: [f64; LEG_JOINTS],
    /// Velocity gains (N·m·s/rad).
    pub kd: [f64; LEG_JOINTS],
}

/// `[gait]`: the single demonstration, the walk's ramps and initial targets, and the ranges an
/// operator may ask for.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitConfig {
    /// A learned model file to walk with; if absent, the DMPs are learned at start-up from the
    /// reference pattern with the `demo_*` parameters (hip height and step width of `[stance]`).
    #[serde(default)]
    pub model: Option<PathBuf>,
    /// Demonstration: step length (m).
    pub demo_step_length: f64,
    /// Demonstration: step period (s).
    pub demo_step_period: f64,
    /// Demonstration: swing clearance (m).
    pub demo_clearance: f64,
    /// Demonstration: double-support fraction of a step.
    pub demo_double_support: f64,
    /// Steps over which the amplitudes ramp up at start.
    pub start_steps: f64,
    /// Steps over which they ramp down at stop.
    pub stop_steps: f64,
    /// Time constant of the frequency filter (s).
    pub omega_time_constant: f64,
    /// The walk's targets at start-up.
    pub target: GaitTarget,
    /// What an operator may ask for.
    pub limits: GaitLimits,
    /// Impact-triggered adaptation to uneven ground.
    pub adaptation: AdaptationConfig,
}

/// `[gait.target]`
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitTarget {
    /// Step length (m).
    pub step_length: f64,
    /// Forward speed (m/s).
    pub speed: f64,
    /// Swing clearance (m).
    pub clearance: f64,
}

/// `[gait.limits]`: allowed ranges `[lo, hi]` of the task variables.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GaitLimits {
    /// Step length (m).
    pub step_length: [f64; 2],
    /// Forward speed (m/s).
    pub speed: [f64; 2],
    /// Swing clearance (m).
    pub clearance: [f64; 2],
    /// Hip height (m).
    pub hip_height: [f64; 2],
    /// Step period s/v (s).
    pub step_period: [f64; 2],
}

/// One timed operator action of a scripted run (`[[script]]`), at sensor time `at`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScriptEvent {
    /// Sensor time since the first sample (s).
    pub at: f64,
    /// What to do.
    pub action: ScriptAction,
    /// New step length (m), for `set`.
    #[serde(default)]
    pub step_length: Option<f64>,
    /// New speed (m/s), for `set`.
    #[serde(default)]
    pub speed: Option<f64>,
    /// New clearance (m), for `set`.
    #[serde(default)]
    pub clearance: Option<f64>,
    /// New hip height (m), for `set`.
    #[serde(default)]
    pub hip_height: Option<f64>,
}

/// A scripted action.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ScriptAction {
    /// Start walking.
    Start,
    /// Stop walking.
    Stop,
    /// Change targets.
    Set,
}

/// Everything a [`crate::control::Controller`] is built from, validated by whoever read it.
#[derive(Debug, Clone)]
pub struct ControllerSettings {
    /// Where the settings came from (the config file), named in error messages.
    pub origin: String,
    /// The control period (s).
    pub period: f64,
    /// `[stance]`
    pub stance: StanceConfig,
    /// `[gains]`
    pub gains: GainsConfig,
    /// `[gait]`
    pub gait: GaitConfig,
    /// `[feedback]`: balance feedback ([`crate::feedback`]); [`FeedbackConfig::OFF`] is the
    /// paper's open-loop walk.
    pub feedback: FeedbackConfig,
    /// `[[script]]`, sorted by time.
    pub script: Vec<ScriptEvent>,
}

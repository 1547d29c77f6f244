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
use crate::gait::task::{TaskLimits, TaskRequest, TaskUpdate};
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
    pub limits: TaskLimits,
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

impl GaitTarget {
    /// The targets as a change of all three variables (the hip height comes from `[stance]`).
    pub fn update(&self) -> TaskUpdate {
        TaskUpdate {
            step_length: Some(self.step_length),
            speed: Some(self.speed),
            clearance: Some(self.clearance),
            hip_height: None,
        }
    }
}

/// One timed operator action of a scripted run (`[[script]]`), at sensor time `at`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(from = "ScriptEntry")]
pub struct ScriptEvent {
    /// Sensor time since the first sample (s).
    pub at: f64,
    /// What to do.
    pub action: ScriptAction,
    /// The new task variables, for `set`.
    pub update: TaskUpdate,
}

/// A `[[script]]` entry as written: the task variables beside `at` and `action`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScriptEntry {
    at: f64,
    action: ScriptAction,
    #[serde(default)]
    step_length: Option<f64>,
    #[serde(default)]
    speed: Option<f64>,
    #[serde(default)]
    clearance: Option<f64>,
    #[serde(default)]
    hip_height: Option<f64>,
}

impl From<ScriptEntry> for ScriptEvent {
    fn from(e: ScriptEntry) -> Self {
        Self {
            at: e.at,
            action: e.action,
            update: TaskUpdate {
                step_length: e.step_length,
                speed: e.speed,
                clearance: e.clearance,
                hip_height: e.hip_height,
            },
        }
    }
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

impl ControllerSettings {
    /// The walk's targets at start-up: `[gait.target]` at the stance's hip height and step
    /// width.
    pub fn initial_target(&self) -> TaskRequest {
        let t = &self.gait.target;
        TaskRequest {
            step_length: t.step_length,
            speed: t.speed,
            clearance: t.clearance,
            hip_height: self.stance.hip_height,
            step_width: self.stance.step_width,
        }
    }
}

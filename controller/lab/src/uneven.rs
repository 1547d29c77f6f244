//! The paper's second experiment (Section III.B, Fig. 4): walking over ground the controller is
//! not told about, a single step up or down, with and without the impact-triggered adaptation
//! of [`dmpwalk_core::walk`].
//!
//! For each step height of the sweep and each adaptation setting, a lockstep HIL run: the sim
//! host gets a generated sim config with the terrain (flat ground, then from `step_x` on a level
//! `height` higher or lower; height 0 is flat ground); the controller gets the experiment's
//! controller config with `[gait.adaptation] enabled` set, and nothing about the terrain. The run
//! counts as **crossed** when the pelvis got `walk_past` metres beyond the edge without falling
//! and while still walking; **fell** is the run summary's criterion (pelvis below 70 % of the hip
//! height or torso tilt over 30°); **stopped** is a safe stop (a missed touchdown deeper than
//! `max_depth`).
//!
//! # Outputs
//! - `uneven.csv`, one row per run, columns [`CSV_HEADER`]: `terrain` (step or platform),
//!   `height_m`, `adaptation` (on/off), `outcome` (crossed, fell, stopped, short: did not get
//!   far enough), `crossed`, `fell`, `fell_at_x_m` (pelvis x when it fell, empty otherwise),
//!   `peak_tilt_deg` (torso tilt from vertical while walking), `max_foot_force_n` and
//!   `max_foot_force_bw` (largest normal force of either sole while walking, in N and in body
//!   weights), `distance_m` (pelvis x travelled), `adjust_up` and `adjust_down` (ground
//!   adaptations that raised or lowered a foot's planned stance level, the g − r of its Z DMP),
//!   `omega_span` (max − min of ω while
//!   walking: 0 = the timing was kept), `ground_left_m`, `ground_right_m` (the adaptation's
//!   final ground estimates).
//! - `summary.md`: the table, with and without adaptation side by side.
//! - `fig4.png`: a picture strip like the paper's Fig. 4, rendered offscreen
//!   (from `figure/fig4.spec.json`, [`crate::figure`], `MUJOCO_GL=egl`): the top row the robot's configuration
//!   for several locomotion parameters (kinematic: DMP rollout at the left foot's mid-swing and
//!   leg IK, pelvis upright with the stance sole on the ground), below it the robot walking over
//!   the figure's step, with adaptation and (when swept) without.
//! - `runs/<name>/`: each run's `sim.toml` and `summary.json` (and `telemetry.csv` for the
//!   figure's runs, or every run with `keep_telemetry`).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::figure::{Figure, Snapshot, StripRow};
use crate::trial::{Analysis, Status, TelemetryWanted, TrialRecord, TrialSpec};
use dmpwalk_core::gait::task::TaskRequest;
use dmpwalk_core::ik::{FootTarget, LegKinematics};
use dmpwalk_core::leg::Leg;
use dmpwalk_core::robot::RobotModel;
use dmpwalk_runtime::config::{Config, ConfigError};
use dmpwalk_runtime::files::LoadFile;
use dmpwalk_runtime::telemetry::{Field, TelemetryCsv};

/// Why the experiment failed.
#[derive(Debug, thiserror::Error)]
pub enum UnevenError {
    /// The experiment's config is bad.
    #[error("{file}: {message}")]
    Config {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The controller config it names is bad.
    #[error(transparent)]
    Controller(#[from] ConfigError),
    /// The robot model is bad.
    #[error(transparent)]
    Robot(#[from] dmpwalk_core::robot::RobotModelError),
    /// The gait could not be built (figure poses).
    #[error(transparent)]
    Gait(#[from] dmpwalk_core::control::ControllerError),
    /// A figure pose could not be rolled out.
    #[error("figure pose {label:?}: {message}")]
    Pose {
        /// The pose's label.
        label: String,
        /// Why.
        message: String,
    },
    /// The sweep could not run.
    #[error(transparent)]
    Sweep(#[from] crate::sweep::SweepError),
    /// A HIL run failed (not a fall: the run itself).
    #[error("run {run}: {message}")]
    Run {
        /// The run's name.
        run: String,
        /// What went wrong.
        message: String,
    },
    /// Writing failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The figure could not be rendered.
    #[error("rendering {out}: {message}")]
    Figure {
        /// The figure file.
        out: PathBuf,
        /// What went wrong.
        message: String,
    },
}

impl UnevenError {
    /// Whether the error is in the configuration (nothing was run).
    pub fn is_config(&self) -> bool {
        matches!(
            self,
            UnevenError::Config { .. } | UnevenError::Controller(_) | UnevenError::Robot(_)
        ) || matches!(self, UnevenError::Sweep(e) if e.is_refusal())
    }
}

/// An adaptation setting of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// `[gait.adaptation] enabled = false`: the open-loop walk as it is.
    Off,
    /// `enabled = true`.
    On,
}

impl Mode {
    /// "on" or "off".
    pub fn name(self) -> &'static str {
        match self {
            Mode::Off => "off",
            Mode::On => "on",
        }
    }
}

/// `configs/uneven.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnevenConfig {
    /// The walking controller's config (relative to this file); its `[gait.adaptation]`
    /// parameters are used, `enabled` is set per run.
    pub controller: PathBuf,
    /// Step heights of the sweep (m): > 0 a rise, < 0 a drop, 0 flat ground.
    pub heights: Vec<f64>,
    /// Adaptation settings, each run at every height.
    pub adaptation: Vec<Mode>,
    /// Where the level rises (a step up, the platform), along the walking direction (m from
    /// the start).
    pub step_x: f64,
    /// Where the level drops (m from the start).
    pub drop_x: f64,
    /// The walk's foot clearance in every run (m), replacing the controller config's target.
    pub clearance: f64,
    /// Crossed: the pelvis got this far beyond the edge (the platform's far edge) (m).
    pub walk_past: f64,
    /// Simulated seconds per run (from the sim host's start; the walk starts as the
    /// controller config's script says).
    pub duration: f64,
    /// Also walk onto a platform and off it again, with each adaptation setting.
    pub platform: Option<PlatformRun>,
    /// Keep every run's telemetry (default: only the figure's).
    #[serde(default)]
    pub keep_telemetry: bool,
    /// The picture strip (absent: no figure).
    pub figure: Option<FigureConfig>,
}

/// `[platform]`: up at `step_x`, down again `length` later.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformRun {
    /// Height (m).
    pub height: f64,
    /// Length along x (m).
    pub length: f64,
}

/// `[figure]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureConfig {
    /// The step height walked over in the figure's lower rows (one of `heights`) (m).
    pub step_height: f64,
    /// Snapshots where the pelvis is this far from the edge (m; negative before it).
    pub snapshot_x: Vec<f64>,
    /// Width of one snapshot (px).
    pub width: u32,
    /// Height of one snapshot (px).
    pub height: u32,
    /// The top row: the robot's configuration at these locomotion parameters.
    pub poses: Vec<Pose>,
}

/// One pose of the figure's top row.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Caption.
    pub label: String,
    /// Step length (m).
    pub step_length: f64,
    /// Forward speed (m/s).
    pub speed: f64,
    /// Clearance (m).
    pub clearance: f64,
    /// Hip height (m).
    pub hip_height: f64,
}

impl UnevenConfig {
    /// Reads and checks the experiment's config; paths are resolved against its directory.
    pub fn load(file: &Path) -> Result<Self, UnevenError> {
        let err = |message: String| UnevenError::Config {
            file: file.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(file).map_err(|e| err(format!("cannot read: {e}")))?;
        let mut c: UnevenConfig =
            toml::from_str(&text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        c.controller = file.parent().unwrap_or(Path::new(".")).join(&c.controller);
        if c.heights.is_empty() || c.heights.len() > 100 {
            return Err(err("`heights` must hold 1 to 100 values".into()));
        }
        if let Some(h) = c
            .heights
            .iter()
            .find(|h| !(h.is_finite() && h.abs() <= 0.2))
        {
            return Err(err(format!("`heights` holds {h}; allowed: -0.2 to 0.2 m")));
        }
        if c.adaptation.is_empty() {
            return Err(err("`adaptation` must hold \"off\", \"on\" or both".into()));
        }
        let range = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(err(format!(
                    "`{name}` = {v} is out of range (allowed: {lo} to {hi})"
                )))
            }
        };
        range("step_x", c.step_x, 0.5, 50.0)?;
        range("drop_x", c.drop_x, 0.5, 50.0)?;
        range("clearance", c.clearance, 0.005, 0.2)?;
        range("walk_past", c.walk_past, 0.1, 20.0)?;
        range("duration", c.duration, 5.0, 600.0)?;
        if let Some(p) = &c.platform {
            range("platform.height", p.height, 0.001, 0.2)?;
            range("platform.length", p.length, 0.1, 20.0)?;
        }
        if let Some(f) = &c.figure {
            if !c.heights.iter().any(|h| (h - f.step_height).abs() < 1e-9) {
                return Err(err(format!(
                    "`figure.step_height` = {} is not one of `heights`",
                    f.step_height
                )));
            }
            if f.snapshot_x.is_empty() || f.snapshot_x.len() > 12 {
                return Err(err("`figure.snapshot_x` must hold 1 to 12 values".into()));
            }
            if f.poses.len() > 12 {
                return Err(err("`figure.poses` may hold at most 12 poses".into()));
            }
            range("figure.width", f.width as f64, 64.0, 1280.0)?;
            range("figure.height", f.height as f64, 64.0, 720.0)?;
            for (i, p) in f.poses.iter().enumerate() {
                range(
                    &format!("figure.poses[{i}].step_length"),
                    p.step_length,
                    0.01,
                    0.5,
                )?;
                range(&format!("figure.poses[{i}].speed"), p.speed, 0.01, 1.0)?;
                range(
                    &format!("figure.poses[{i}].clearance"),
                    p.clearance,
                    0.001,
                    0.2,
                )?;
                range(
                    &format!("figure.poses[{i}].hip_height"),
                    p.hip_height,
                    0.3,
                    0.7,
                )?;
                if p.label.contains([':', '|']) {
                    return Err(err(format!(
                        "`figure.poses[{i}].label` may not contain ':' or '|'"
                    )));
                }
            }
        }
        Ok(c)
    }
}

/// The ground of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ground {
    /// A change of level at x (0: flat ground).
    Step {
        /// Level change (m).
        height: f64,
    },
    /// Up, then down again.
    Platform {
        /// Height (m).
        height: f64,
        /// Length (m).
        length: f64,
    },
}

impl Ground {
    /// "step" or "platform".
    pub fn kind(&self) -> &'static str {
        match self {
            Ground::Step { .. } => "step",
            Ground::Platform { .. } => "platform",
        }
    }

    /// The level change (m).
    pub fn height(&self) -> f64 {
        match *self {
            Ground::Step { height } | Ground::Platform { height, .. } => height,
        }
    }
}

/// One run of the sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Case {
    /// The terrain.
    pub ground: Ground,
    /// The adaptation setting.
    pub mode: Mode,
}

impl Case {
    /// A directory-safe name: `step_+0.030_on`.
    pub fn name(&self) -> String {
        format!(
            "{}_{:+.3}_{}",
            self.ground.kind(),
            self.ground.height(),
            self.mode.name()
        )
    }
}

/// The sim host config of a run: the robot and the terrain, every other value the sim host's
/// default.
pub fn sim_config_text(robot: &Path, ground: Ground, step_x: f64) -> String {
    let mut s = format!(
        "# Generated by `dmpwalk uneven`: the terrain of one run (the controller is not told).\n\
         robot = {:?}\n",
        robot.display().to_string()
    );
    match ground {
        Ground::Step { height: 0.0 } => s.push_str("# flat ground\n"),
        Ground::Step { height } => s.push_str(&format!(
            "\n[[terrain.steps]]\nx = {step_x}\nheight = {height}\n"
        )),
        Ground::Platform { height, length } => s.push_str(&format!(
            "\n[terrain.platform]\nx = {step_x}\nlength = {length}\nheight = {height}\n"
        )),
    }
    s
}

/// What one run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The run.
    pub case: Case,
    /// The pelvis got `walk_past` beyond the (far) edge, not fallen, still walking.
    pub crossed: bool,
    /// The run summary's fall criterion.
    pub fell: bool,
    /// The walk ended in a safe stop (standing before the run's end, not fallen).
    pub stopped: bool,
    /// Pelvis x at the fall (m).
    pub fell_at_x: Option<f64>,
    /// Largest torso tilt while walking (deg).
    pub peak_tilt_deg: f64,
    /// Largest normal force of either sole while walking (N).
    pub max_foot_force: f64,
    /// The same in body weights.
    pub max_foot_force_bw: f64,
    /// Pelvis x travelled (m).
    pub distance: f64,
    /// Ground adaptations that raised a foot's planned stance level g − r (higher ground).
    pub raised: u32,
    /// Ground adaptations that lowered it (lower ground: a continued descent).
    pub lowered: u32,
    /// max − min of ω while walking (rad/s).
    pub omega_span: f64,
    /// Final ground estimates `[left, right]` (m).
    pub ground: [f64; 2],
}

impl Outcome {
    /// crossed, fell, stopped or short.
    pub fn label(&self) -> &'static str {
        if self.fell {
            "fell"
        } else if self.stopped {
            "stopped"
        } else if self.crossed {
            "crossed"
        } else {
            "short"
        }
    }
}

/// A run's pelvis track, for the figure's snapshot times.
#[derive(Debug, Clone, Default)]
pub struct Track {
    /// Sensor time (s).
    pub t: Vec<f64>,
    /// Pelvis x (m).
    pub x: Vec<f64>,
}

impl Track {
    /// The first time the pelvis is at least at `x`, if it gets there.
    pub fn time_at(&self, x: f64) -> Option<f64> {
        self.x.iter().position(|&p| p >= x).map(|i| self.t[i])
    }

    /// Snapshot times where the pelvis is at each of `xs` (ascending); where it never gets (it
    /// fell), half a second apart after the last one it reached, within the run.
    pub fn snapshot_times(&self, xs: &[f64]) -> Vec<f64> {
        let end = self.t.last().copied().unwrap_or(0.0);
        let mut out: Vec<f64> = Vec::with_capacity(xs.len());
        for &x in xs {
            let t = match self.time_at(x) {
                Some(t) => t,
                None => out.last().map_or(end, |&p| (p + 0.5).min(end)),
            };
            out.push(t);
        }
        out
    }
}

impl Track {
    /// Reads a run's pelvis track from its telemetry.
    pub fn read(telemetry: &Path) -> Result<Self, String> {
        let csv = TelemetryCsv::read(telemetry, &[Field::Time, Field::Pelvis(0)])
            .map_err(|e| e.to_string())?;
        Ok(Track {
            t: csv.column(Field::Time).to_vec(),
            x: csv.column(Field::Pelvis(0)).to_vec(),
        })
    }
}

impl Outcome {
    /// A run's outcome from its trial record (`weight`: the robot's weight, N).
    pub fn from_record(case: Case, r: &TrialRecord, weight: f64) -> Result<Self, String> {
        if r.core.status == Status::Error {
            return Err(format!("{} (log {})", r.core.error, r.core.log.display()));
        }
        let c = &r.core;
        let need = |name: &str, v: Option<f64>| v.ok_or_else(|| format!("no {name} in the record"));
        let max_force = need("max_foot_force_n", c.max_foot_force_n)?;
        Ok(Outcome {
            case,
            crossed: c.crossed.unwrap_or(false),
            fell: c.fell.unwrap_or(false),
            stopped: c.stopped.unwrap_or(false),
            fell_at_x: c.fell_at_x_m,
            peak_tilt_deg: need("max_tilt_deg", c.max_tilt_deg)?,
            max_foot_force: max_force,
            max_foot_force_bw: max_force / weight,
            distance: need("distance_m", c.distance_m)?,
            raised: need("adjust_up", r.measure("adjust_up"))? as u32,
            lowered: need("adjust_down", r.measure("adjust_down"))? as u32,
            omega_span: need("omega_span", r.measure("omega_span"))?,
            ground: [
                need("ground_left_m", r.measure("ground_left_m"))?,
                need("ground_right_m", r.measure("ground_right_m"))?,
            ],
        })
    }
}

/// The columns of `uneven.csv`.
pub const CSV_HEADER: &str = "terrain,height_m,adaptation,outcome,crossed,fell,fell_at_x_m,\
peak_tilt_deg,max_foot_force_n,max_foot_force_bw,distance_m,adjust_up,adjust_down,\
omega_span,ground_left_m,ground_right_m";

/// Writes `uneven.csv`.
pub fn write_csv(path: &Path, rows: &[Outcome]) -> Result<(), UnevenError> {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    for o in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{:.3},{:.1},{:.3},{:.3},{},{},{:e},{:.4},{:.4}\n",
            o.case.ground.kind(),
            o.case.ground.height(),
            o.case.mode.name(),
            o.label(),
            o.crossed,
            o.fell,
            o.fell_at_x.map(|x| format!("{x:.3}")).unwrap_or_default(),
            o.peak_tilt_deg,
            o.max_foot_force,
            o.max_foot_force_bw,
            o.distance,
            o.raised,
            o.lowered,
            o.omega_span,
            o.ground[0],
            o.ground[1],
        ));
    }
    std::fs::write(path, s).map_err(|source| UnevenError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn cm(h: f64) -> String {
    format!("{:+.0} cm", h * 100.0)
}

fn cell(o: Option<&Outcome>) -> String {
    match o {
        None => "—".into(),
        Some(o) => {
            let what = match (o.label(), o.fell_at_x) {
                ("fell", Some(x)) => format!("**fell** at x = {x:.2} m"),
                ("fell", None) => "**fell**".into(),
                ("stopped", _) => "safe stop".into(),
                ("short", _) => format!("short ({:.2} m)", o.distance),
                (l, _) => l.into(),
            };
            format!(
                "{what}, tilt {:.1}°, force {:.2} BW",
                o.peak_tilt_deg, o.max_foot_force_bw
            )
        }
    }
}

/// The experiment's summary (markdown).
pub fn summary(config: &UnevenConfig, controller: &Config, rows: &[Outcome]) -> String {
    let mut out = String::from("# Walking over uneven ground (the paper's Fig. 4)\n\n");
    let t = &controller.gait.target;
    let a = &controller.gait.adaptation;
    out.push_str(&format!(
        "Open-loop walk (DMP targets, leg IK, joint PD; no balance feedback) of `{}` at step \
         length {} m, speed {} m/s, clearance {} m, hip height {} m, over a single change of \
         ground level: a rise {} m from the start (a platform: up there, down {} m later), a \
         drop {} m from the start. Only the sim host is told the terrain. Each run: lockstep \
         HIL, {} s simulated. **Crossed**: the pelvis got {} m beyond the (far) edge without \
         falling and still walking; **fell**: pelvis below {:.0} % of the hip height or torso \
         tilt over {:.0}°; tilt is the largest torso tilt while walking, force the largest normal \
         force of either sole while walking (BW = body weight).\n\n",
        controller.file.display(),
        t.step_length,
        t.speed,
        config.clearance,
        controller.stance.hip_height,
        config.step_x,
        config.platform.map(|p| p.length).unwrap_or(0.0),
        config.drop_x,
        config.duration,
        config.walk_past,
        100.0 * dmpwalk_core::fall::FALL_HEIGHT_FRACTION,
        dmpwalk_core::fall::FALL_TILT_DEG,
    ));
    out.push_str(&format!(
        "Adaptation (`[gait.adaptation]`): an impact after {} of the swing on ground more than \
         {} m higher than planned moves the foot's stance level there at its planned touchdown \
         (a foot well above its planned level is held just above the contact until then); a \
         foot that finds no ground at its planned touchdown descends at {} m/s until it does, \
         with a safe stop beyond {} m; the body follows the support with a time constant of {} \
         s; a foot stepping up after the other swings up to {} m higher; ω is never changed. \
         Some sole always lands across an edge (soles are longer than a step): the edges lie \
         where that sole overhangs the lower level with its heel (a rise) or the drop with its \
         toe (a drop).\n\n",
        a.early_after, a.min_height, a.descent_speed, a.max_depth, a.body_time_constant, a.max_lift
    ));
    let modes: Vec<Mode> = config.adaptation.clone();
    out.push_str("| ground | height |");
    for m in &modes {
        out.push_str(&format!(" adaptation {} |", m.name()));
    }
    out.push_str("\n|---|---|");
    for _ in &modes {
        out.push_str("---|");
    }
    out.push('\n');
    let mut grounds: Vec<Ground> = Vec::new();
    for r in rows {
        if !grounds.contains(&r.case.ground) {
            grounds.push(r.case.ground);
        }
    }
    for g in &grounds {
        let what = match g {
            Ground::Step { height } if *height > 0.0 => "step up",
            Ground::Step { height } if *height < 0.0 => "step down",
            Ground::Step { .. } => "flat",
            Ground::Platform { .. } => "platform (up, then down)",
        };
        out.push_str(&format!("| {what} | {} |", cm(g.height())));
        for m in &modes {
            let o = rows
                .iter()
                .find(|r| r.case.ground == *g && r.case.mode == *m);
            out.push_str(&format!(" {} |", cell(o)));
        }
        out.push('\n');
    }
    for m in &modes {
        let of: Vec<&Outcome> = rows.iter().filter(|r| r.case.mode == *m).collect();
        let crossed = of.iter().filter(|o| o.crossed).count();
        let span = of.iter().map(|o| o.omega_span).fold(0.0, f64::max);
        out.push_str(&format!(
            "\nAdaptation {}: crossed {} of {} runs; largest ω span while walking {:.2e} rad/s; \
             adjustments: {} raising a foot's stance level, {} lowering it.",
            m.name(),
            crossed,
            of.len(),
            span,
            of.iter().map(|o| o.raised).sum::<u32>(),
            of.iter().map(|o| o.lowered).sum::<u32>(),
        ));
    }
    out.push('\n');
    out
}

/// The experiment's results.
#[derive(Debug, Clone)]
pub struct Report {
    /// One per run, in run order.
    pub rows: Vec<Outcome>,
    /// `summary.md`'s text.
    pub summary: String,
    /// The figure, if drawn.
    pub figure: Option<PathBuf>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> UnevenError + '_ {
    move |source| UnevenError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The cases of the sweep, in run order: per height (then the platform), each mode.
pub fn cases(config: &UnevenConfig) -> Vec<Case> {
    let mut grounds: Vec<Ground> = config
        .heights
        .iter()
        .map(|&height| Ground::Step { height })
        .collect();
    if let Some(p) = config.platform {
        grounds.push(Ground::Platform {
            height: p.height,
            length: p.length,
        });
    }
    grounds
        .into_iter()
        .flat_map(|ground| {
            config
                .adaptation
                .iter()
                .map(move |&mode| Case { ground, mode })
        })
        .collect()
}

impl UnevenConfig {
    /// Where a case's level changes (m).
    pub fn edge_x(&self, ground: Ground) -> f64 {
        match ground {
            Ground::Step { height } if height < 0.0 => self.drop_x,
            _ => self.step_x,
        }
    }
}

/// Whether a case's telemetry is needed for the figure.
fn for_figure(config: &UnevenConfig, case: &Case) -> bool {
    match (&config.figure, case.ground) {
        (Some(f), Ground::Step { height }) => (height - f.step_height).abs() < 1e-9,
        _ => false,
    }
}

/// The trial of one case: the controller config with the case's clearance and adaptation
/// setting, the sim config with its terrain (`robot`: the robot file for the sim config).
pub fn trial(
    config: &UnevenConfig,
    controller: &Config,
    text: &str,
    robot: &Path,
    case: &Case,
) -> TrialSpec {
    let end = match case.ground {
        Ground::Step { .. } => config.edge_x(case.ground),
        Ground::Platform { length, .. } => config.step_x + length,
    };
    let overrides = serde_json::json!({
        "gait": {
            "target": { "clearance": config.clearance },
            "adaptation": { "enabled": case.mode == Mode::On },
        },
    });
    TrialSpec {
        version: crate::trial::SPEC_VERSION,
        name: case.name(),
        controller: crate::trial::ControllerSpec {
            file: controller.file.clone(),
            toml: text.to_string(),
            overrides: overrides.as_object().cloned().unwrap_or_default(),
        },
        sim: crate::trial::SimSpec {
            toml: sim_config_text(robot, case.ground, config.edge_x(case.ground)),
        },
        duration: config.duration,
        seed: 0,
        telemetry: if for_figure(config, case) || config.keep_telemetry {
            TelemetryWanted::Csv
        } else {
            TelemetryWanted::None
        },
        analysis: Analysis::Walk {
            cross_x: Some(end + config.walk_past),
        },
        params: [("height_m".to_string(), case.ground.height())].into(),
        tags: [
            ("terrain".to_string(), case.ground.kind().to_string()),
            ("adaptation".to_string(), case.mode.name().to_string()),
        ]
        .into(),
    }
}

/// Runs the experiment: every case in lockstep HIL through the trial runner (`sweep`: jobs,
/// resume, prefix; its results file and trial directory are set here), then the CSV, the
/// summary and the figure, computed from the results file.
pub fn run(
    config_file: &Path,
    out: &Path,
    sweep: &crate::sweep::SweepOptions,
) -> Result<Report, UnevenError> {
    let config = UnevenConfig::load(config_file)?;
    let text = std::fs::read_to_string(&config.controller).map_err(|source| ConfigError::Read {
        file: config.controller.clone(),
        source,
    })?;
    let controller = Config::from_toml_str(&text, &config.controller)?;
    let [lo, hi] = controller.gait.limits.clearance;
    if !(lo..=hi).contains(&config.clearance) {
        return Err(UnevenError::Config {
            file: config_file.to_path_buf(),
            message: format!(
                "`clearance` = {} is outside the controller's limits [{lo}, {hi}] ({})",
                config.clearance,
                config.controller.display()
            ),
        });
    }
    let robot = RobotModel::load(&controller.robot)?;
    let weight = robot.total_mass() * dmpwalk_core::gait::pattern::GRAVITY;
    let robot_path = std::fs::canonicalize(&controller.robot).map_err(io(&controller.robot))?;
    std::fs::create_dir_all(out).map_err(io(out))?;
    let cases = cases(&config);
    let specs: Vec<TrialSpec> = cases
        .iter()
        .map(|case| trial(&config, &controller, &text, &robot_path, case))
        .collect();
    let opts = crate::sweep::SweepOptions {
        results: out.join("results.csv"),
        trials_dir: out.join("runs"),
        ..sweep.clone()
    };
    let report = crate::sweep::run_sweep(&specs, &opts)?;
    let mut rows = Vec::with_capacity(cases.len());
    let mut failed = Vec::new();
    let mut tracks: Vec<(Case, Track, PathBuf, PathBuf)> = Vec::new();
    for (case, r) in cases.iter().zip(&report.records) {
        match Outcome::from_record(*case, r, weight) {
            Ok(o) => rows.push(o),
            Err(e) => {
                failed.push(format!("{}: {e}", case.name()));
                continue;
            }
        }
        let dir = &r.core.dir;
        // Keep what the figure needs; the rest is tens of MB per run.
        for f in ["feet_target.csv", "feet_measured.csv"] {
            let _ = std::fs::remove_file(dir.join(f));
        }
        if for_figure(&config, case) {
            let telemetry = dir.join("telemetry.csv");
            let track = Track::read(&telemetry).map_err(|message| UnevenError::Run {
                run: case.name(),
                message,
            })?;
            tracks.push((*case, track, telemetry, dir.join("sim.toml")));
        }
    }
    if !failed.is_empty() {
        return Err(UnevenError::Run {
            run: format!("{} of {}", failed.len(), cases.len()),
            message: format!(
                "failed (rows in {}):\n  {}",
                opts.results.display(),
                failed.join("\n  ")
            ),
        });
    }
    let csv = out.join("uneven.csv");
    write_csv(&csv, &rows)?;
    let text = summary(&config, &controller, &rows);
    let md = out.join("summary.md");
    std::fs::write(&md, &text).map_err(io(md.as_path()))?;
    let figure = match &config.figure {
        Some(f) => {
            let png = out.join("fig4.png");
            figure(f, &config, &controller, &robot, &tracks, out, &png)?;
            Some(png)
        }
        None => None,
    };
    Ok(Report {
        rows,
        summary: text,
        figure,
    })
}

/// The figure's top row: a telemetry-like CSV of the robot's configuration at each pose (the
/// left foot in mid-swing), for `sim_host.figures.render`.
fn pose_csv(
    figure: &FigureConfig,
    controller: &Config,
    robot: &RobotModel,
    path: &Path,
) -> Result<(), UnevenError> {
    let model = dmpwalk_runtime::stack::learned_gait(controller, robot)?;
    let kin = LegKinematics::new(robot);
    let mut s = String::from("t,pelvis_x,pelvis_y,pelvis_z,roll,pitch,yaw");
    for n in ipc_schema::JOINT_NAMES {
        s.push_str(&format!(",q_{n}"));
    }
    s.push('\n');
    for (k, p) in figure.poses.iter().enumerate() {
        let err = |message: String| UnevenError::Pose {
            label: p.label.clone(),
            message,
        };
        let req = TaskRequest {
            step_length: p.step_length,
            speed: p.speed,
            clearance: p.clearance,
            hip_height: p.hip_height,
            step_width: controller.stance.step_width,
        };
        let roll = model
            .rollout(&req, 2, dmpwalk_core::gait::learned::ROLLOUT_DT)
            .map_err(|e| err(e.to_string()))?;
        // Second cycle (on the limit cycle), a quarter in: the left foot's mid-swing.
        let cycle = 2.0 * req.step_period();
        let when = 1.25 * cycle;
        let time = roll.time();
        let i = time
            .iter()
            .position(|&t| t >= when)
            .unwrap_or(time.len() - 1);
        let feet = roll.feet()[i];
        let mut q = [0.0; ipc_schema::JOINT_COUNT];
        for side in Leg::BOTH {
            let sol = kin.ik(side, &FootTarget::flat(feet[side]));
            if !sol.flags.is_empty() {
                return Err(err(format!("IK: {:?}", sol.flags)));
            }
            let o = side.joint_offset();
            q[o..o + 6].copy_from_slice(&sol.q);
        }
        // Upright pelvis, the lower (stance) sole on the ground.
        let z = -feet.left[2].min(feet.right[2]);
        s.push_str(&format!("{k},0,0,{z},0,0,0"));
        for v in q {
            s.push_str(&format!(",{v}"));
        }
        s.push('\n');
    }
    std::fs::write(path, s).map_err(io(path))
}

/// Draws `fig4.png` ([`crate::figure`], kind `strip`): the poses' row, then one row per run.
fn figure(
    f: &FigureConfig,
    config: &UnevenConfig,
    controller: &Config,
    robot: &RobotModel,
    tracks: &[(Case, Track, PathBuf, PathBuf)],
    out: &Path,
    png: &Path,
) -> Result<(), UnevenError> {
    let dir = out.join("figure");
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let fig_err = |message: String| UnevenError::Figure {
        out: png.to_path_buf(),
        message,
    };
    let mut rows: Vec<StripRow> = Vec::new();
    if !f.poses.is_empty() {
        let poses = dir.join("poses.csv");
        pose_csv(f, controller, robot, &poses)?;
        let flat = dir.join("flat.toml");
        let robot_path = std::fs::canonicalize(&controller.robot).map_err(io(&controller.robot))?;
        std::fs::write(
            &flat,
            sim_config_text(&robot_path, Ground::Step { height: 0.0 }, 0.0),
        )
        .map_err(io(&flat))?;
        // pose_csv writes pose k at t = k.
        let snapshots = f
            .poses
            .iter()
            .enumerate()
            .map(|(k, p)| Snapshot {
                time: k as f64,
                caption: p.label.clone(),
            })
            .collect();
        rows.push(StripRow {
            label: "poses".into(),
            telemetry: poses,
            sim_config: flat,
            snapshots,
        });
    }
    // Adaptation on first, then off.
    let mut ordered: Vec<&(Case, Track, PathBuf, PathBuf)> = tracks.iter().collect();
    ordered.sort_by_key(|(c, ..)| c.mode == Mode::Off);
    for (case, track, telemetry, sim) in ordered {
        let edge = config.edge_x(case.ground);
        let xs: Vec<f64> = f.snapshot_x.iter().map(|dx| edge + dx).collect();
        let snapshots = track
            .snapshot_times(&xs)
            .into_iter()
            .map(|t| Snapshot {
                // To the millisecond (the telemetry's tick), as the renderer always took it.
                time: format!("{t:.3}").parse().unwrap_or(f64::NAN),
                caption: format!(
                    "step {}, adaptation {}, t = {t:.1} s",
                    cm(case.ground.height()),
                    case.mode.name()
                ),
            })
            .collect();
        rows.push(StripRow {
            label: case.mode.name().to_string(),
            telemetry: telemetry.clone(),
            sim_config: sim.clone(),
            snapshots,
        });
    }
    if rows.is_empty() {
        return Err(fig_err("nothing to draw (no poses, no runs)".into()));
    }
    let figure = Figure::Strip {
        width: f.width,
        height: f.height,
        camera: "above".into(),
        rows,
    };
    crate::figure::draw(&controller.sim.python, &figure, png).map_err(fig_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn committed() -> UnevenConfig {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/uneven.toml");
        UnevenConfig::load(&file).unwrap()
    }

    #[test]
    fn committed_config_sweeps_minus_three_to_plus_five_cm_both_ways() {
        let c = committed();
        let want: Vec<f64> = (-3..=5).map(|k| k as f64 * 0.01).collect();
        assert_eq!(c.heights.len(), want.len());
        for (h, w) in c.heights.iter().zip(&want) {
            assert!((h - w).abs() < 1e-12, "{h} vs {w}");
        }
        assert_eq!(c.adaptation, vec![Mode::Off, Mode::On]);
        assert_eq!(
            cases(&c).len(),
            2 * (want.len() + usize::from(c.platform.is_some()))
        );
    }

    #[test]
    fn unknown_fields_and_bad_values_are_refused() {
        let dir = std::env::temp_dir().join(format!("uneven-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let base = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/uneven.toml"),
        )
        .unwrap();
        for (edit, needle) in [
            (format!("{base}\nbogus = 1\n"), "bogus"),
            (base.replace("step_x = 1.5", "step_x = -1.0"), "step_x"),
            (
                base.replace("adaptation = [\"off\", \"on\"]", "adaptation = [\"maybe\"]"),
                "maybe",
            ),
        ] {
            let f = dir.join("u.toml");
            std::fs::write(&f, &edit).unwrap();
            let e = UnevenConfig::load(&f).unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn sim_configs_name_the_terrain_only() {
        let r = Path::new("/r/robot.toml");
        let flat = sim_config_text(r, Ground::Step { height: 0.0 }, 1.5);
        assert!(!flat.contains("[terrain"), "{flat}");
        let up = sim_config_text(r, Ground::Step { height: 0.02 }, 1.5);
        assert!(up.contains("[[terrain.steps]]") && up.contains("height = 0.02"));
        let p = sim_config_text(
            r,
            Ground::Platform {
                height: 0.03,
                length: 1.0,
            },
            1.5,
        );
        assert!(p.contains("[terrain.platform]") && p.contains("length = 1"));
        for t in [&flat, &up, &p] {
            assert!(t.contains("robot = \"/r/robot.toml\""), "{t}");
        }
    }

    #[test]
    fn outcome_labels() {
        let case = Case {
            ground: Ground::Step { height: 0.01 },
            mode: Mode::On,
        };
        let o = Outcome {
            case,
            crossed: true,
            fell: false,
            stopped: false,
            fell_at_x: None,
            peak_tilt_deg: 1.0,
            max_foot_force: 1.0,
            max_foot_force_bw: 1.0,
            distance: 3.0,
            raised: 2,
            lowered: 0,
            omega_span: 0.0,
            ground: [0.01; 2],
        };
        assert_eq!(o.label(), "crossed");
        assert_eq!(
            Outcome {
                fell: true,
                crossed: false,
                ..o
            }
            .label(),
            "fell"
        );
        assert_eq!(
            Outcome {
                stopped: true,
                crossed: false,
                ..o
            }
            .label(),
            "stopped"
        );
        assert_eq!(case.name(), "step_+0.010_on");
    }

    #[test]
    fn track_times_by_position() {
        let t = Track {
            t: vec![0.0, 1.0, 2.0, 3.0],
            x: vec![0.0, 0.5, 1.0, 1.5],
        };
        assert_eq!(t.time_at(0.7), Some(2.0));
        assert_eq!(t.time_at(9.0), None);
        // Beyond where it got: half a second apart, within the run.
        assert_eq!(
            t.snapshot_times(&[0.4, 1.2, 5.0, 6.0]),
            vec![1.0, 3.0, 3.0, 3.0]
        );
        assert_eq!(t.snapshot_times(&[0.1, 5.0]), vec![1.0, 1.5]);
    }
}

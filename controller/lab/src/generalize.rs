//! The paper's first experiment (Section III.A, Fig. 3): learn the six DMPs from one
//! demonstration (the base gait), generalise to other step lengths and forward speeds by
//! changing task variables only, and measure the RMSE between the original movement for that
//! step length and speed (the reference pattern's) and the generalised one.
//!
//! # The metric
//! Per foot, the root-mean-square of the 3-D distance between the two foot positions over one
//! steady period, with both movements aligned at the same phase origin (the left foot's
//! lift-off, DMP phase 0): both are resampled at the same phase points φ = 2πk/M,
//! k = 0…M−1, by linear interpolation. The figure is the mean of both feet.
//!
//! A kinematic comparison needs no simulator: the DMP rollout on its limit cycle against the
//! reference pattern. With `--sim` each grid point is also walked in lockstep HIL and the feet
//! measured by forward kinematics of the simulated joints are compared the same way over one
//! steady period (aligned on the controller's phase).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use dmpwalk_core::fall::fallen;
use dmpwalk_core::gait::demo_csv::Demonstration;
use dmpwalk_core::gait::learned::{learn_gait, LearnedGait, LearnedGaitError, ROLLOUT_DT};
use dmpwalk_core::gait::pattern::{GaitParameterError, GaitParameters, ReferencePattern};
use dmpwalk_core::gait::task::TaskRequest;
use dmpwalk_core::robot::RobotModel;
use dmpwalk_core::state::ControllerState;
use dmpwalk_runtime::config::Config;
use dmpwalk_runtime::files::LoadFile;
use dmpwalk_runtime::telemetry::{Field, TelemetryCsv};

/// Sample rate of the reference patterns the movements are compared against (Hz): the
/// control rate.
const SAMPLE_RATE_HZ: f64 = 1000.0;

/// A drop of the telemetry's phase by more than this between two ticks (rad) is its wrap from
/// 2π to 0 (a tick advances φ by ω·dt, a few milliradians).
const PHASE_WRAP: f64 = 3.0;

/// Why the experiment failed.
#[derive(Debug, thiserror::Error)]
pub enum GeneralizeError {
    /// The experiment's config is bad.
    #[error("{file}: {message}")]
    Config {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A grid point's gait is invalid.
    #[error("grid point step length {step_length} m, speed {speed} m/s: {source}")]
    Point {
        /// Step length.
        step_length: f64,
        /// Speed.
        speed: f64,
        /// Why.
        source: GaitParameterError,
    },
    /// Learning or rolling out failed.
    #[error(transparent)]
    Model(#[from] LearnedGaitError),
    /// The base gait is invalid.
    #[error("base gait: {0}")]
    Base(GaitParameterError),
    /// Writing failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error("{0}")]
    Figure(String),
    /// A simulated run failed.
    #[error("simulated run at step length {step_length} m, speed {speed} m/s: {message}")]
    Sim {
        /// Step length.
        step_length: f64,
        /// Speed.
        speed: f64,
        /// What went wrong.
        message: String,
    },
}

/// `configs/generalize.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneralizeConfig {
    /// Robot model (relative to the config file).
    pub robot: PathBuf,
    /// The base gait: the single demonstration.
    pub base: BaseGait,
    /// Step lengths of the grid (m).
    pub step_lengths: Vec<f64>,
    /// Forward speeds of the grid (m/s).
    pub speeds: Vec<f64>,
    /// Phase samples per period for the metric.
    pub metric_samples: usize,
    /// Radius scale of the figure's circles (radius = RMSE × scale).
    pub figure_scale: f64,
    /// `--sim`: the controller config to walk with (relative to this file).
    pub sim_controller: PathBuf,
    /// `--sim`: seconds of walking per grid point after the start ramp.
    pub sim_walk_seconds: f64,
}

/// `[base]`
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseGait {
    /// Step length (m).
    pub step_length: f64,
    /// Forward speed (m/s).
    pub speed: f64,
    /// Clearance (m).
    pub clearance: f64,
    /// Hip height (m).
    pub hip_height: f64,
    /// Step width (m).
    pub step_width: f64,
    /// Double-support fraction.
    pub double_support: f64,
}

impl GeneralizeConfig {
    /// Reads and checks the experiment's config; paths are resolved against its directory.
    pub fn load(file: &Path) -> Result<Self, GeneralizeError> {
        let err = |message: String| GeneralizeError::Config {
            file: file.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(file).map_err(|e| err(format!("cannot read: {e}")))?;
        let mut c: GeneralizeConfig =
            toml::from_str(&text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        let base = file.parent().unwrap_or(Path::new("."));
        c.robot = base.join(&c.robot);
        c.sim_controller = base.join(&c.sim_controller);
        for (name, list) in [("step_lengths", &c.step_lengths), ("speeds", &c.speeds)] {
            if list.is_empty() || list.len() > 50 {
                return Err(err(format!("`{name}` must hold 1 to 50 values")));
            }
            if let Some(v) = list.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(err(format!(
                    "`{name}` holds {v}; allowed: positive numbers"
                )));
            }
        }
        if !(16..=100_000).contains(&c.metric_samples) {
            return Err(err(format!(
                "`metric_samples` = {} is out of range (allowed: 16 to 100000)",
                c.metric_samples
            )));
        }
        if !(c.figure_scale.is_finite() && c.figure_scale > 0.0) {
            return Err(err(format!(
                "`figure_scale` = {} must be > 0",
                c.figure_scale
            )));
        }
        if !(c.sim_walk_seconds.is_finite() && (2.0..=600.0).contains(&c.sim_walk_seconds)) {
            return Err(err(format!(
                "`sim_walk_seconds` = {} is out of range (allowed: 2 to 600)",
                c.sim_walk_seconds
            )));
        }
        Ok(c)
    }
}

/// Linear interpolation of a periodic trajectory at time `t` (wrapped into one period that
/// starts at `origin`).
fn sample_at(d: &Demonstration, origin: f64, period: f64, t: f64) -> ([f64; 3], [f64; 3]) {
    let time = d.time();
    let feet = d.feet();
    let tt = origin + (t - origin).rem_euclid(period);
    let i = match time.binary_search_by(|x| x.total_cmp(&tt)) {
        Ok(i) => i,
        Err(i) => i.max(1) - 1,
    }
    .min(time.len() - 2);
    let (t0, t1) = (time[i], time[i + 1]);
    let a = if t1 > t0 {
        ((tt - t0) / (t1 - t0)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let lerp = |p: [f64; 3], q: [f64; 3]| core::array::from_fn(|k| p[k] + a * (q[k] - p[k]));
    (
        lerp(feet[i].left, feet[i + 1].left),
        lerp(feet[i].right, feet[i + 1].right),
    )
}

/// The metric: per-foot RMSE of the 3-D position over one period, `a` from `a_origin` and `b`
/// from `b_origin` (the times of the same phase origin), at `samples` phase points.
pub fn period_rmse(
    a: &Demonstration,
    a_origin: f64,
    b: &Demonstration,
    b_origin: f64,
    period: f64,
    samples: usize,
) -> [f64; 2] {
    let mut sum = [0.0; 2];
    for k in 0..samples {
        let dt = period * k as f64 / samples as f64;
        let (al, ar) = sample_at(a, a_origin, period, a_origin + dt);
        let (bl, br) = sample_at(b, b_origin, period, b_origin + dt);
        for (s, (p, q)) in sum.iter_mut().zip([(al, bl), (ar, br)]) {
            *s += (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>();
        }
    }
    sum.map(|s| (s / samples as f64).sqrt())
}

/// One grid point's result.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct GridPoint {
    /// Step length (m).
    pub step_length: f64,
    /// Speed (m/s).
    pub speed: f64,
    /// Step period s/v (s).
    pub step_period: f64,
    /// Kinematic RMSE, left foot (m).
    pub kin_rmse_left: f64,
    /// Kinematic RMSE, right foot (m).
    pub kin_rmse_right: f64,
    /// Mean of both (m).
    pub kin_rmse_mean: f64,
    /// Simulated robot: RMSE, left foot (m), NaN when not simulated or fallen.
    pub sim_rmse_left: f64,
    /// Simulated robot: RMSE, right foot (m).
    pub sim_rmse_right: f64,
    /// Mean of both (m).
    pub sim_rmse_mean: f64,
    /// Whether the simulated robot fell (None: not simulated).
    pub sim_fell: Option<bool>,
    /// Mean forward speed of the simulated robot while walking (m/s).
    pub sim_speed: f64,
}

/// The learned base gait and the reference patterns for the grid.
pub struct Experiment {
    /// The config.
    pub config: GeneralizeConfig,
    /// The robot.
    pub robot: RobotModel,
    /// The base demonstration's gait, learned once.
    pub model: LearnedGait,
}

impl Experiment {
    /// Learns the base gait from its single demonstration.
    pub fn new(config: GeneralizeConfig) -> Result<Self, GeneralizeError> {
        let robot = RobotModel::load(&config.robot).map_err(|e| GeneralizeError::Config {
            file: config.robot.clone(),
            message: e.to_string(),
        })?;
        let pattern = ReferencePattern::new(self::reference(&config, &robot, None)?)
            .map_err(GeneralizeError::Base)?;
        let demo = pattern
            .sample(SAMPLE_RATE_HZ, 1)
            .expect("valid pattern samples");
        let learned = learn_gait(
            &demo,
            &dmpwalk_core::dmp::DmpParams::default(),
            dmpwalk_core::dmp::PeriodSpec::SinglePeriod,
            dmpwalk_core::dmp::Provenance {
                source: "reference pattern, base gait of the generalisation experiment".into(),
                created: "dmpwalk generalize".into(),
            },
        )?;
        let com = robot.com_height_above_hip(config.base.hip_height);
        let model = LearnedGait::new(learned, com)?;
        Ok(Self {
            config,
            robot,
            model,
        })
    }

    /// The request of a grid point: the base gait with step length and speed changed.
    pub fn request(&self, step_length: f64, speed: f64) -> TaskRequest {
        let b = &self.config.base;
        TaskRequest {
            step_length,
            speed,
            clearance: b.clearance,
            hip_height: b.hip_height,
            step_width: b.step_width,
        }
    }

    /// The reference pattern (the original movement) of a grid point.
    pub fn original(
        &self,
        step_length: f64,
        speed: f64,
    ) -> Result<ReferencePattern, GeneralizeError> {
        let p = reference(&self.config, &self.robot, Some((step_length, speed)))?;
        ReferencePattern::new(p).map_err(|source| GeneralizeError::Point {
            step_length,
            speed,
            source,
        })
    }

    /// The kinematic comparison at one grid point.
    pub fn kinematic(&self, step_length: f64, speed: f64) -> Result<GridPoint, GeneralizeError> {
        self.kinematic_with(&self.model, step_length, speed)
    }

    /// The kinematic comparison at one grid point with `model` (e.g. a multi-demonstration
    /// model from a file) in place of the base gait's.
    pub fn kinematic_with(
        &self,
        model: &LearnedGait,
        step_length: f64,
        speed: f64,
    ) -> Result<GridPoint, GeneralizeError> {
        let original = self.original(step_length, speed)?;
        let period = original.cycle_period();
        let reference = original
            .sample(SAMPLE_RATE_HZ, 1)
            .expect("a valid pattern samples at 1 kHz");
        // Two cycles on the limit cycle from phase 0; the second is the steady one.
        let roll = model.rollout(&self.request(step_length, speed), 2, ROLLOUT_DT)?;
        let e = period_rmse(
            &reference,
            0.0,
            &roll,
            period,
            period,
            self.config.metric_samples,
        );
        Ok(GridPoint {
            step_length,
            speed,
            step_period: step_length / speed,
            kin_rmse_left: e[0],
            kin_rmse_right: e[1],
            kin_rmse_mean: 0.5 * (e[0] + e[1]),
            sim_rmse_left: f64::NAN,
            sim_rmse_right: f64::NAN,
            sim_rmse_mean: f64::NAN,
            sim_fell: None,
            sim_speed: f64::NAN,
        })
    }
}

fn reference(
    c: &GeneralizeConfig,
    robot: &RobotModel,
    point: Option<(f64, f64)>,
) -> Result<GaitParameters, GeneralizeError> {
    let b = &c.base;
    let (s, v) = point.unwrap_or((b.step_length, b.speed));
    GaitParameters::from_speed(
        s,
        v,
        b.step_width,
        b.hip_height,
        b.clearance,
        b.double_support,
        b.hip_height + robot.com_height_above_hip(b.hip_height),
    )
    .map_err(|source| match point {
        Some((step_length, speed)) => GeneralizeError::Point {
            step_length,
            speed,
            source,
        },
        None => GeneralizeError::Base(source),
    })
}

impl Experiment {
    /// The trial that walks one grid point in lockstep HIL with the controller config
    /// `controller` (loaded from `file`, `text` its TOML) and measures the feet.
    pub fn trial(
        &self,
        controller: &Config,
        text: &str,
        step_length: f64,
        speed: f64,
    ) -> Result<crate::trial::TrialSpec, GeneralizeError> {
        let (s, v) = (step_length, speed);
        let ramp = controller.gait.start_steps * s / v;
        let start_at = controller.stance.stand_up_time + SIM_START_DELAY;
        let b = &self.config.base;
        let reference = FeetReference {
            step_length: s,
            speed: v,
            step_width: b.step_width,
            hip_height: b.hip_height,
            clearance: b.clearance,
            double_support: b.double_support,
            com_height: b.hip_height + self.robot.com_height_above_hip(b.hip_height),
            metric_samples: self.config.metric_samples,
        };
        let sim = &controller.sim.config;
        let sim_text = std::fs::read_to_string(sim).map_err(|source| GeneralizeError::Io {
            path: sim.clone(),
            source,
        })?;
        Ok(crate::trial::TrialSpec {
            version: crate::trial::SPEC_VERSION,
            name: point_name(s, v),
            controller: crate::trial::ControllerSpec {
                file: controller.file.clone(),
                toml: text.to_string(),
                overrides: sim_overrides(controller, s, v),
            },
            sim: crate::trial::SimSpec { toml: sim_text },
            duration: start_at + ramp + self.config.sim_walk_seconds,
            seed: 0,
            telemetry: crate::trial::TelemetryWanted::Csv,
            analysis: crate::trial::Analysis::Feet(reference),
            params: [("step_length".to_string(), s), ("speed".to_string(), v)].into(),
            tags: Default::default(),
        })
    }
}

/// Seconds between standing up and the scripted start of a simulated grid point.
const SIM_START_DELAY: f64 = 0.5;

/// The trial name (and directory under `sim/`) of a grid point.
pub fn point_name(step_length: f64, speed: f64) -> String {
    format!("s{step_length}_v{speed}")
}

/// The reference pattern a simulated grid point's feet are compared with, and the metric's
/// resolution: what a trial needs to measure the generalisation error without the experiment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeetReference {
    /// Step length (m).
    pub step_length: f64,
    /// Forward speed (m/s).
    pub speed: f64,
    /// Step width (m).
    pub step_width: f64,
    /// Hip height (m).
    pub hip_height: f64,
    /// Clearance (m).
    pub clearance: f64,
    /// Double-support fraction.
    pub double_support: f64,
    /// Centre-of-mass height above the soles (m): the pendulum's length.
    pub com_height: f64,
    /// Phase samples per period for the metric.
    pub metric_samples: usize,
}

impl FeetReference {
    fn pattern(&self) -> Result<ReferencePattern, String> {
        GaitParameters::from_speed(
            self.step_length,
            self.speed,
            self.step_width,
            self.hip_height,
            self.clearance,
            self.double_support,
            self.com_height,
        )
        .and_then(ReferencePattern::new)
        .map_err(|e| format!("reference pattern: {e}"))
    }
}

/// The measures of a simulated grid point (columns of the results file).
pub const FEET_MEASURES: [&str; 4] = [
    "sim_rmse_left",
    "sim_rmse_right",
    "sim_rmse_mean",
    "sim_speed",
];

/// What a simulated grid point measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeetMeasures {
    /// Pelvis below 70 % of the hip height or tilt over 30° at any time.
    pub fell: bool,
    /// Pelvis x travelled (m).
    pub distance: f64,
    /// Largest torso tilt (deg).
    pub max_tilt_deg: f64,
    /// Per-foot RMSE over the last steady period (m); None when fallen.
    pub rmse: Option<[f64; 2]>,
    /// Mean forward speed from the start of walking to the end (m/s).
    pub speed: f64,
}

impl FeetMeasures {
    /// As [`FEET_MEASURES`].
    pub fn measures(&self) -> [(&'static str, Option<f64>); 4] {
        [
            ("sim_rmse_left", self.rmse.map(|e| e[0])),
            ("sim_rmse_right", self.rmse.map(|e| e[1])),
            ("sim_rmse_mean", self.rmse.map(|e| 0.5 * (e[0] + e[1]))),
            ("sim_speed", Some(self.speed)),
        ]
    }
}

/// Measures a simulated grid point from the telemetry in `dir` (`telemetry.csv`,
/// `feet_measured.csv`): the feet over the last whole period after a phase origin, aligned on
/// the controller's phase, against the reference pattern.
pub fn measure_feet(
    dir: &Path,
    reference: &FeetReference,
    hip: f64,
) -> Result<FeetMeasures, String> {
    const COLUMNS: [Field; 6] = [
        Field::Time,
        Field::State,
        Field::Phase,
        Field::Pelvis(0),
        Field::Pelvis(2),
        Field::Tilt,
    ];
    let csv =
        TelemetryCsv::read(&dir.join("telemetry.csv"), &COLUMNS).map_err(|e| e.to_string())?;
    let [t, state, phase, px, pz, tilt] = COLUMNS.map(|f| csv.column(f));
    if t.len() < 2 {
        return Err("fewer than two telemetry records".into());
    }
    let fell = pz.iter().zip(tilt).any(|(&z, &a)| fallen(z, a, hip));
    let walking = |x: f64| ControllerState::from_wire(x as u32).is_some_and(|s| s.is_walking());
    let walk_start = state.iter().position(|&x| walking(x)).unwrap_or(0);
    let end = t.len() - 1;
    let mut m = FeetMeasures {
        fell,
        distance: px[end] - px[0],
        max_tilt_deg: tilt.iter().cloned().fold(0.0, f64::max).to_degrees(),
        rmse: None,
        speed: (px[end] - px[walk_start]) / (t[end] - t[walk_start]).max(1e-9),
    };
    if fell {
        return Ok(m);
    }
    // The last phase origin (φ wrapping to 0) with a whole period after it.
    let original = reference.pattern()?;
    let period = original.cycle_period();
    let origin = (1..t.len())
        .rev()
        .find(|&i| phase[i] < phase[i - 1] - PHASE_WRAP && t[i] + period <= t[end])
        .map(|i| {
            // Interpolate the wrap instant between the two samples.
            let before = phase[i - 1];
            let after = phase[i] + 2.0 * core::f64::consts::PI;
            let a = (2.0 * core::f64::consts::PI - before) / (after - before);
            t[i - 1] + a * (t[i] - t[i - 1])
        })
        .ok_or_else(|| "no steady period to measure".to_string())?;
    let measured = read_feet_log(&dir.join("feet_measured.csv"))?;
    let pattern = original
        .sample(SAMPLE_RATE_HZ, 1)
        .expect("a valid pattern samples");
    m.rmse = Some(period_rmse(
        &pattern,
        0.0,
        &measured,
        origin,
        period,
        reference.metric_samples,
    ));
    Ok(m)
}

/// The feet logged by a run (`feet_measured.csv` or `feet_target.csv`). On a loaded machine the
/// sim host resends a sample it got no answer to in time, and the answer to the resend is
/// logged again: the same sensor time and the same joints, so the same feet. Such repeated rows
/// are dropped (the first is kept).
pub fn read_feet_log(path: &Path) -> Result<Demonstration, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut kept = String::with_capacity(text.len());
    let mut last_time = None;
    for line in text.lines() {
        // The time column is written the same way for the same sensor time.
        let time = line.split(',').next();
        if last_time.is_some() && time == last_time {
            continue;
        }
        last_time = time;
        kept.push_str(line);
        kept.push('\n');
    }
    dmpwalk_core::gait::demo_csv::read_demo(
        kept.as_bytes(),
        &dmpwalk_core::gait::demo_csv::DemoRequirements::default(),
    )
    .map_err(|e| format!("{}: {e}", path.display()))
}

impl GridPoint {
    /// Fills the simulated columns from the point's trial record (an error record leaves
    /// them empty).
    pub fn set_simulated(&mut self, r: &crate::trial::TrialRecord) {
        let nan = |name: &str| r.measure(name).unwrap_or(f64::NAN);
        self.sim_rmse_left = nan("sim_rmse_left");
        self.sim_rmse_right = nan("sim_rmse_right");
        self.sim_rmse_mean = nan("sim_rmse_mean");
        self.sim_speed = nan("sim_speed");
        self.sim_fell = r.core.fell;
    }
}

/// The columns of `errors.csv`.
pub const ERRORS_HEADER: &str = "step_length,speed,step_period,kin_rmse_left,kin_rmse_right,\
kin_rmse_mean,sim_rmse_left,sim_rmse_right,sim_rmse_mean,sim_fell,sim_speed";

/// Writes `errors.csv`.
pub fn write_errors(path: &Path, points: &[GridPoint]) -> Result<(), GeneralizeError> {
    let mut s = String::from(ERRORS_HEADER);
    s.push('\n');
    for p in points {
        let fell = match p.sim_fell {
            Some(true) => "true",
            Some(false) => "false",
            None => "",
        };
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{}\n",
            p.step_length,
            p.speed,
            p.step_period,
            p.kin_rmse_left,
            p.kin_rmse_right,
            p.kin_rmse_mean,
            p.sim_rmse_left,
            p.sim_rmse_right,
            p.sim_rmse_mean,
            fell,
            p.sim_speed
        ));
    }
    std::fs::write(path, s).map_err(|source| GeneralizeError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// An error and where it is: (error, step length, speed).
type Located = (f64, f64, f64);

/// The smallest and largest mean error of a column and where they are.
fn extremes(points: &[GridPoint], get: impl Fn(&GridPoint) -> f64) -> Option<(Located, Located)> {
    let valid: Vec<(f64, f64, f64)> = points
        .iter()
        .map(|p| (get(p), p.step_length, p.speed))
        .filter(|x| x.0.is_finite())
        .collect();
    let min = valid.iter().copied().min_by(|a, b| a.0.total_cmp(&b.0))?;
    let max = valid.iter().copied().max_by(|a, b| a.0.total_cmp(&b.0))?;
    Some((min, max))
}

/// How much the error changes along each axis of the grid: the mean, over rows, of the
/// error's range across speeds (at a fixed step length), and the same across step lengths.
fn trend(points: &[GridPoint], get: impl Fn(&GridPoint) -> f64) -> (f64, f64) {
    let key = |x: f64| (x * 1e6).round() as i64;
    let mut by_s: std::collections::BTreeMap<i64, Vec<f64>> = Default::default();
    let mut by_v: std::collections::BTreeMap<i64, Vec<f64>> = Default::default();
    for p in points {
        let e = get(p);
        if e.is_finite() {
            by_s.entry(key(p.step_length)).or_default().push(e);
            by_v.entry(key(p.speed)).or_default().push(e);
        }
    }
    let spread = |m: &std::collections::BTreeMap<i64, Vec<f64>>| {
        let r: Vec<f64> = m
            .values()
            .filter(|v| v.len() > 1)
            .map(|v| {
                v.iter().cloned().fold(f64::MIN, f64::max)
                    - v.iter().cloned().fold(f64::MAX, f64::min)
            })
            .collect();
        if r.is_empty() {
            0.0
        } else {
            r.iter().sum::<f64>() / r.len() as f64
        }
    };
    // Across speeds = within a fixed step length; across step lengths = within a fixed speed.
    (spread(&by_s), spread(&by_v))
}

/// The grid points whose simulated walk fell, as "(s m, v m/s)".
fn fell_points(points: &[GridPoint]) -> Vec<String> {
    points
        .iter()
        .filter(|p| p.sim_fell == Some(true))
        .map(|p| format!("({} m, {} m/s)", p.step_length, p.speed))
        .collect()
}

/// The experiment's summary (markdown), with the paper's figures beside ours. `simulated` is
/// the simulated controller's description (e.g. [`FeedbackConfig::describe`]) when the grid
/// was walked (`--sim`), `None` for the kinematic grid alone.
///
/// [`FeedbackConfig::describe`]: dmpwalk_core::feedback::FeedbackConfig::describe
pub fn summary(config: &GeneralizeConfig, points: &[GridPoint], simulated: Option<&str>) -> String {
    let mm = |x: f64| x * 1e3;
    let mut out =
        String::from("# Generalisation from a single demonstration (the paper's Fig. 3)\n\n");
    out.push_str(&format!(
        "Base gait (the single demonstration): step length {} m, speed {} m/s, clearance {} m, \
         hip height {} m, step width {} m. Every other grid point is reached by changing task \
         variables only; the DMPs are learned once.\n\n",
        config.base.step_length,
        config.base.speed,
        config.base.clearance,
        config.base.hip_height,
        config.base.step_width
    ));
    out.push_str(
        "**Metric.** Per foot, the root-mean-square of the 3-D distance between the original \
         movement (the reference pattern generated for that step length and speed) and the \
         generalised one over one steady period, both aligned at the same phase origin (the left \
         foot's lift-off) and resampled at the same phase points; the figure is the mean of both \
         feet.\n\n",
    );
    out.push_str("| | smallest mean error | where (step, speed) | largest mean error | where (step, speed) |\n|---|---|---|---|---|\n");
    out.push_str("| paper (ASIMO in V-REP) | 2.7 mm | — | 26.5 mm | — |\n");
    let mut rows = vec![(
        "this project, kinematic",
        extremes(points, |p| p.kin_rmse_mean),
    )];
    if simulated.is_some() {
        rows.push((
            "this project, simulated robot",
            extremes(points, |p| p.sim_rmse_mean),
        ));
    }
    for (name, e) in &rows {
        match e {
            Some(((lo, ls, lv), (hi, hs, hv))) => out.push_str(&format!(
                "| {name} | {:.2} mm | {ls} m, {lv} m/s | {:.2} mm | {hs} m, {hv} m/s |\n",
                mm(*lo),
                mm(*hi)
            )),
            None => out.push_str(&format!("| {name} | — | — | — | — |\n")),
        }
    }
    let (across_speed, across_step) = trend(points, |p| p.kin_rmse_mean);
    out.push_str(&format!(
        "\n**Trend (kinematic).** At a fixed step length the error changes on average by {:.2} mm \
         across the speeds; at a fixed speed it changes by {:.2} mm across the step lengths. ",
        mm(across_speed),
        mm(across_step)
    ));
    out.push_str(if across_step > across_speed {
        "By that measure step length matters more than speed, as in the paper. "
    } else {
        "By that measure speed matters at least as much as step length, unlike the paper. "
    });
    // Where the step period equals the demonstration's, the DMPs' rescaling is exact.
    let t0 = config.base.step_length / config.base.speed;
    let same_period = points
        .iter()
        .filter(|p| ((p.step_period / t0) - 1.0).abs() < 0.01)
        .map(|p| p.kin_rmse_mean)
        .fold(f64::NAN, f64::max);
    if same_period.is_finite() {
        out.push_str(&format!(
            "The error is governed by the step period: at the grid points whose step period \
             equals the demonstration's ({t0:.3} s) it is at most {:.3} mm, and it grows with the \
             difference in period, in proportion to the step length. The reference pattern is a \
             linear inverted pendulum, whose shape depends on the period (sway and fore-aft motion \
             are hyperbolic functions of T·√(g/z_c)) but scales exactly with step length at a fixed \
             period; the DMPs only rescale amplitude (r) and time (ω), so they reproduce the \
             second and not the first. The paper's original movements came from its own pattern \
             generator, whose dependence on speed we do not know.\n",
            mm(same_period)
        ));
    } else {
        out.push('\n');
    }
    if let Some(controller) = simulated {
        let fell = fell_points(points);
        out.push_str(&format!(
            "\n**Simulated robot** ({controller}): {} of {} grid points fell{}{}.\n",
            fell.len(),
            points.len(),
            if fell.is_empty() { "" } else { ": " },
            fell.join(", ")
        ));
    }
    out
}

/// The kinematic grid of another model beside the single demonstration's (`generalize
/// --model`): both rows of the summary table, the base point, and the error of every cell.
/// `label` names the model; `demonstrations` are its demonstrations' (step length, speed).
pub fn summary_beside(
    config: &GeneralizeConfig,
    one: &[GridPoint],
    other: &[GridPoint],
    label: &str,
    demonstrations: &[(f64, f64)],
) -> String {
    let mm = |x: f64| x * 1e3;
    let b = &config.base;
    let at_base = |points: &[GridPoint]| {
        points
            .iter()
            .find(|p| p.step_length == b.step_length && p.speed == b.speed)
            .map(|p| format!("{:.3} mm", mm(p.kin_rmse_mean)))
            .unwrap_or_else(|| "—".into())
    };
    // A demonstration measured within this of a grid point is that point's own pattern.
    const SAME_POINT: f64 = 1e-3;
    let on_grid: Vec<String> = demonstrations
        .iter()
        .filter(|(s, v)| {
            one.iter().any(|p| {
                (p.step_length / s - 1.0).abs() < SAME_POINT
                    && (p.speed / v - 1.0).abs() < SAME_POINT
            })
        })
        .map(|(s, v)| format!("{s:.2} m, {v:.4} m/s"))
        .collect();
    let mut out = format!(
        "\n## Beside it: {label}\n\nThe same grid and metric (kinematic) with a model of {} \
         demonstrations (step length, speed, as measured on each one's model: {}); {}.\n\n",
        demonstrations.len(),
        demonstrations
            .iter()
            .map(|(s, v)| format!("{s:.4} m, {v:.4} m/s (step period {:.3} s)", s / v))
            .collect::<Vec<_>>()
            .join("; "),
        if on_grid.is_empty() {
            "none of them is at a grid point".to_string()
        } else {
            format!("at grid points: {}", on_grid.join("; "))
        }
    );
    out.push_str(
        "| | smallest mean error | where (step, speed) | largest mean error | where (step, speed) \
         | base point |\n|---|---|---|---|---|---|\n",
    );
    out.push_str("| paper (ASIMO in V-REP), one demonstration | 2.7 mm | — | 26.5 mm | — | — |\n");
    for (name, points) in [("one demonstration (the base gait)", one), (label, other)] {
        match extremes(points, |p| p.kin_rmse_mean) {
            Some(((lo, ls, lv), (hi, hs, hv))) => out.push_str(&format!(
                "| {name} | {:.2} mm | {ls} m, {lv} m/s | {:.2} mm | {hs} m, {hv} m/s | {} |\n",
                mm(lo),
                mm(hi),
                at_base(points)
            )),
            None => out.push_str(&format!("| {name} | — | — | — | — | — |\n")),
        }
    }
    out.push_str(
        "\n**Per cell** (mean error of both feet, mm: one demonstration / the model):\n\n",
    );
    out.push_str("| step length \\ speed |");
    for v in &config.speeds {
        out.push_str(&format!(" {v} m/s |"));
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(config.speeds.len()));
    out.push('\n');
    for &s in &config.step_lengths {
        out.push_str(&format!("| {s} m |"));
        for &v in &config.speeds {
            let cell = |points: &[GridPoint]| {
                points
                    .iter()
                    .find(|p| p.step_length == s && p.speed == v)
                    .map(|p| format!("{:.2}", mm(p.kin_rmse_mean)))
                    .unwrap_or_else(|| "—".into())
            };
            out.push_str(&format!(" {} / {} |", cell(one), cell(other)));
        }
        out.push('\n');
    }
    out
}

/// The overrides of the walking controller's config for one simulated grid point: walk at
/// (s, v) after a scripted start, with the operator limits opened to the grid.
pub fn sim_overrides(
    base: &Config,
    step_length: f64,
    speed: f64,
) -> serde_json::Map<String, serde_json::Value> {
    let l = &base.gait.limits;
    let period = step_length / speed;
    let value = serde_json::json!({
        "gait": {
            "target": { "step_length": step_length, "speed": speed },
            "limits": {
                "step_length": [l.step_length[0].min(step_length), l.step_length[1].max(step_length)],
                "speed": [l.speed[0].min(speed), l.speed[1].max(speed)],
                "step_period": [l.step_period[0].min(period), l.step_period[1].max(period)],
            },
        },
        "script": [{ "at": base.stance.stand_up_time + SIM_START_DELAY, "action": "start" }],
    });
    match value {
        serde_json::Value::Object(m) => m,
        _ => unreachable!("an object literal"),
    }
}

/// Makes a grid point's trial walk the learned model in `model` (an absolute path): the
/// controller's `[gait] model`, everything else as the trial had it.
pub fn walk_model(spec: &mut crate::trial::TrialSpec, model: &Path) {
    let gait = spec
        .controller
        .overrides
        .entry("gait")
        .or_insert_with(|| serde_json::Value::Object(Default::default()));
    if let serde_json::Value::Object(g) = gait {
        g.insert(
            "model".to_string(),
            serde_json::Value::String(model.to_string_lossy().into_owned()),
        );
    }
}

/// The summary's line for a model's simulated grid (`generalize --sim --model`).
pub fn simulated_line(points: &[GridPoint], label: &str) -> String {
    let fell = fell_points(points);
    let walked = points.iter().filter(|p| p.sim_fell == Some(false)).count();
    let worst = points
        .iter()
        .filter(|p| p.sim_fell == Some(false))
        .map(|p| p.sim_rmse_mean)
        .fold(f64::NAN, f64::max);
    format!(
        "\n**Simulated robot with {label}** (lockstep HIL, the same controller with `[gait] model` \
         set to it; `errors_model.csv`'s sim columns): {walked} of {} grid points walked{}{}; \
         largest mean tracking error of those walked {}.\n",
        points.len(),
        if fell.is_empty() { "" } else { ", fell: " },
        fell.join(", "),
        if worst.is_finite() { format!("{:.2} mm", worst * 1e3) } else { "—".to_string() }
    )
}

/// What `dmpwalk generalize` wrote ([`run`]).
#[derive(Debug, Clone)]
pub struct Report {
    /// `summary.md`'s text.
    pub summary: String,
    /// The files written, in the order they were (`errors.csv`, the figures, `summary.md`).
    pub written: Vec<PathBuf>,
    /// One line per simulated grid point whose trial failed (its columns are empty), with the
    /// sweep it belonged to.
    pub failed: Vec<String>,
}

/// Why `dmpwalk generalize` stopped ([`run`]).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The experiment's config is refused (nothing was computed).
    #[error(transparent)]
    Config(GeneralizeError),
    /// The experiment failed (its robot, a grid point, writing, a figure).
    #[error(transparent)]
    Experiment(#[from] GeneralizeError),
    /// The controller config the experiment names (`sim_controller`) is unreadable or bad.
    #[error(transparent)]
    Controller(#[from] dmpwalk_runtime::config::ConfigError),
    /// The `--model` file is unreadable or not a model for the experiment's robot.
    #[error("{0}")]
    Model(String),
    /// The trial runner failed.
    #[error(transparent)]
    Sweep(#[from] crate::sweep::SweepError),
}

impl RunError {
    /// A refused input (the config, the controller, the model, a refused sweep setting):
    /// nothing was walked.
    pub fn is_refusal(&self) -> bool {
        match self {
            RunError::Config(_) | RunError::Controller(_) | RunError::Model(_) => true,
            RunError::Sweep(e) => e.is_refusal(),
            RunError::Experiment(_) => false,
        }
    }
}

/// The other model's grid of `generalize --model`: its label, its demonstrations' (step
/// length, speed), its points.
type ModelGrid = (String, Vec<(f64, f64)>, Vec<GridPoint>);

/// `dmpwalk generalize`: the kinematic grid of `config_file`'s experiment into `out`
/// (`errors.csv`, `fig3.png`, `summary.md`); with `model` the grid of that learned model beside
/// it (`errors_model.csv`, `fig3_model.png`, a section of `summary.md`); with `sim` every grid
/// point (and the model's) walked in lockstep HIL through the trial runner (`sweep`: jobs,
/// executor, resume, binary; the results files, trial directories and labels are set here:
/// `results.csv` and `sim/`, `results_model.csv` and `sim_model/`, prefix
/// `<sweep.prefix>-sim` and `-sim_model`) and `fig3_sim.png`. The experiment's `sim_controller`
/// walks the grid and its `[sim] python` draws the figures.
pub fn run(
    config_file: &Path,
    out: &Path,
    sim: bool,
    model: Option<&Path>,
    sweep: &crate::sweep::SweepOptions,
) -> Result<Report, RunError> {
    let cfg = GeneralizeConfig::load(config_file).map_err(RunError::Config)?;
    let text = std::fs::read_to_string(&cfg.sim_controller).map_err(|source| {
        dmpwalk_runtime::config::ConfigError::Read {
            file: cfg.sim_controller.clone(),
            source,
        }
    })?;
    let sim_controller = Config::from_toml_str(&text, &cfg.sim_controller)?;
    let python = sim_controller.sim.python.clone();
    let controller = sim.then_some((sim_controller, text));
    std::fs::create_dir_all(out).map_err(|source| GeneralizeError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let x = Experiment::new(cfg.clone())?;
    let grid: Vec<(f64, f64)> = cfg
        .step_lengths
        .iter()
        .flat_map(|&s| cfg.speeds.iter().map(move |&v| (s, v)))
        .collect();
    let mut points = grid
        .iter()
        .map(|&(s, v)| x.kinematic(s, v))
        .collect::<Result<Vec<_>, _>>()?;
    // The other model's grid, checked before anything is written.
    let mut beside = model.map(|path| model_grid(&x, path, &grid)).transpose()?;
    let mut failed = Vec::new();
    if let Some((ctl, text)) = &controller {
        failed.extend(simulate_grid(
            &x,
            ctl,
            text,
            None,
            &grid,
            &mut points,
            out,
            sweep,
        )?);
        // The other model's grid walked the same way, the controller's `[gait] model` set to it.
        if let (Some((_, _, other)), Some(path)) = (&mut beside, model) {
            failed.extend(simulate_grid(
                &x,
                ctl,
                text,
                Some(path),
                &grid,
                other,
                out,
                sweep,
            )?);
        }
    }
    let errors = out.join("errors.csv");
    write_errors(&errors, &points)?;
    let described = controller.as_ref().map(|(c, _)| c.feedback.describe());
    let mut text = summary(&cfg, &points, described.as_deref());
    let mut written = vec![errors.clone(), out.join("fig3.png")];
    if let Some((label, demos, other)) = &beside {
        let path = out.join("errors_model.csv");
        write_errors(&path, other)?;
        text.push_str(&summary_beside(&cfg, &points, other, label, demos));
        if sim {
            text.push_str(&simulated_line(other, label));
        }
        written.extend([path, out.join("fig3_model.png")]);
    }
    let md = out.join("summary.md");
    std::fs::write(&md, &text).map_err(|source| GeneralizeError::Io {
        path: md.clone(),
        source,
    })?;
    let mut figures = vec![(
        errors.clone(),
        "kin_rmse_mean",
        "fig3.png",
        "Kinematic generalisation error (DMP vs reference pattern)".to_string(),
    )];
    if let Some((label, _, _)) = &beside {
        figures.push((
            out.join("errors_model.csv"),
            "kin_rmse_mean",
            "fig3_model.png",
            format!("Kinematic generalisation error, {label}"),
        ));
    }
    if sim {
        figures.push((
            errors,
            "sim_rmse_mean",
            "fig3_sim.png",
            "Simulated robot: measured feet vs reference pattern".to_string(),
        ));
    }
    for (csv, column, name, title) in figures {
        let png = out.join(name);
        let figure = crate::figure::Figure::Fig3 {
            errors: csv,
            column: column.to_string(),
            scale: cfg.figure_scale,
            base_step: cfg.base.step_length,
            base_speed: cfg.base.speed,
            title,
        };
        crate::figure::draw(&python, &figure, &png)
            .map_err(|e| GeneralizeError::Figure(format!("drawing {}: {e}", png.display())))?;
    }
    written.push(md);
    Ok(Report {
        summary: text,
        written,
        failed,
    })
}

/// Walks every grid point in lockstep HIL through the trial runner and fills `points`'
/// simulated columns: with the controller config as it is (`model` None; results in
/// `results.csv`, trials under `sim/`), or with its `[gait] model` set to `model` (results in
/// `results_model.csv`, trials under `sim_model/`). Points whose trial failed keep empty columns
/// and are returned, one line each.
#[allow(clippy::too_many_arguments)]
fn simulate_grid(
    x: &Experiment,
    ctl: &Config,
    text: &str,
    model: Option<&Path>,
    grid: &[(f64, f64)],
    points: &mut [GridPoint],
    out: &Path,
    sweep: &crate::sweep::SweepOptions,
) -> Result<Vec<String>, RunError> {
    let model = model
        .map(|path| {
            std::fs::canonicalize(path)
                .map_err(|e| RunError::Model(format!("model {}: {e}", path.display())))
        })
        .transpose()?;
    let mut specs = Vec::with_capacity(grid.len());
    for &(s, v) in grid {
        let mut spec = x.trial(ctl, text, s, v)?;
        if let Some(path) = &model {
            walk_model(&mut spec, path);
        }
        specs.push(spec);
    }
    let (results, dir, what) = match model {
        None => ("results.csv", "sim", "generalize --sim"),
        Some(_) => ("results_model.csv", "sim_model", "generalize --sim --model"),
    };
    let opts = crate::sweep::SweepOptions {
        results: out.join(results),
        trials_dir: out.join(dir),
        prefix: format!("{}-{dir}", sweep.prefix),
        label: what.to_string(),
        ..sweep.clone()
    };
    let report = crate::sweep::run_sweep(&specs, &opts)?;
    for (p, r) in points.iter_mut().zip(&report.records) {
        p.set_simulated(r);
    }
    Ok(report
        .error_lines()
        .into_iter()
        .map(|line| format!("{what}: {line}"))
        .collect())
}

/// `generalize --model`: the kinematic grid of the model in `path` (one demonstration or
/// several), for the experiment's robot.
fn model_grid(x: &Experiment, path: &Path, grid: &[(f64, f64)]) -> Result<ModelGrid, RunError> {
    let model_err = |e: &dyn std::fmt::Display| RunError::Model(format!("{}: {e}", path.display()));
    let document =
        dmpwalk_core::dmp::ModelDocument::load(path).map_err(|e| RunError::Model(e.to_string()))?;
    let gait = crate::tools::gait_of_document(document, &x.robot).map_err(|e| model_err(&e))?;
    let demos: Vec<(f64, f64)> = match gait.shape() {
        Some(shape) => shape
            .bases()
            .iter()
            .map(|b| (b.step_length, b.speed))
            .collect(),
        None => vec![(gait.base().step_length, gait.base().speed)],
    };
    let label = format!(
        "{} ({} demonstration{})",
        path.file_name()
            .unwrap_or(path.as_os_str())
            .to_string_lossy(),
        demos.len(),
        if demos.len() == 1 { "" } else { "s" }
    );
    let points = grid
        .iter()
        .map(|&(s, v)| x.kinematic_with(&gait, s, v))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| model_err(&e))?;
    Ok((label, demos, points))
}

#[cfg(test)]
mod tests {
    use super::*;
    use dmpwalk_core::gait::pattern::Feet;

    fn demo(f: impl Fn(f64) -> f64, n: usize, dt: f64, shift: f64) -> Demonstration {
        let time: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let feet = time
            .iter()
            .map(|&t| {
                let v = f(t + shift);
                Feet {
                    left: [v, 0.0, 0.0],
                    right: [0.0, v, 0.0],
                }
            })
            .collect();
        Demonstration::new(time, feet).unwrap()
    }

    const T: f64 = 1.0;

    fn wave(t: f64) -> f64 {
        0.1 * (2.0 * core::f64::consts::PI * t / T).sin()
    }

    #[test]
    fn identical_movements_give_zero() {
        let a = demo(wave, 2001, 1e-3, 0.0);
        let e = period_rmse(&a, 0.0, &a, 0.0, T, 500);
        assert!(e[0] < 1e-15 && e[1] < 1e-15, "{e:?}");
    }

    #[test]
    fn a_known_offset_gives_that_offset() {
        let a = demo(wave, 2001, 1e-3, 0.0);
        let b = demo(|t| wave(t) + 0.003, 2001, 1e-3, 0.0);
        let e = period_rmse(&a, 0.0, &b, 0.0, T, 500);
        assert!(
            (e[0] - 0.003).abs() < 1e-12 && (e[1] - 0.003).abs() < 1e-12,
            "{e:?}"
        );
    }

    #[test]
    fn a_phase_shifted_copy_is_aligned() {
        // b starts 0.3 s later in the cycle: its phase origin is at t = 0.7.
        let a = demo(wave, 2001, 1e-3, 0.0);
        let b = demo(wave, 2001, 1e-3, 0.3);
        let e = period_rmse(&a, 0.0, &b, 0.7, T, 500);
        // Linear interpolation between 1 ms samples of a 0.1 m sine: error below 1e-6 m.
        assert!(e[0] < 1e-6 && e[1] < 1e-6, "{e:?}");
        // Not aligned, the same copy is far off.
        let e = period_rmse(&a, 0.0, &b, 0.0, T, 500);
        assert!(e[0] > 0.05, "{e:?}");
    }

    fn experiment() -> Experiment {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/generalize.toml");
        Experiment::new(GeneralizeConfig::load(&file).unwrap()).unwrap()
    }

    #[test]
    fn base_point_error_is_below_a_millimetre() {
        let x = experiment();
        let b = x.config.base;
        let p = x.kinematic(b.step_length, b.speed).unwrap();
        assert!(p.kin_rmse_mean < 1e-3, "{p:?}");
    }

    #[test]
    fn committed_config_spans_half_the_base_each_way() {
        let x = experiment();
        let c = &x.config;
        let (s0, v0) = (c.base.step_length, c.base.speed);
        let smin = c.step_lengths.iter().cloned().fold(f64::MAX, f64::min);
        let smax = c.step_lengths.iter().cloned().fold(f64::MIN, f64::max);
        let vmin = c.speeds.iter().cloned().fold(f64::MAX, f64::min);
        let vmax = c.speeds.iter().cloned().fold(f64::MIN, f64::max);
        assert!(c.step_lengths.len() >= 5 && c.speeds.len() >= 5);
        assert!(smin <= 0.5 * s0 + 1e-9 && smax >= 1.5 * s0 - 1e-9);
        assert!(vmin <= 0.5 * v0 + 1e-9 && vmax >= 1.5 * v0 - 1e-9);
    }
}

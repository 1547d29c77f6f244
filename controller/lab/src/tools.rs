//! The offline tools of `dmpwalk`: write a demonstration from the reference pattern, learn the
//! six DMPs from one, generalise by changing task variables, and draw the paper's figures.
//!
//! Figures are drawn by the project's Python environment (matplotlib, pinned in
//! `sim_host/requirements.txt`) from a spec file ([`crate::figure`]); everything else is Rust.

use std::path::{Path, PathBuf};

use crate::figure::Figure;
use dmpwalk_core::dmp::{DemoError, DmpParams, ModelDocument, PeriodSpec, Provenance};
use dmpwalk_core::gait::demo_csv::{
    DemoFileError, DemoRequirements, Demonstration, FillPolicy, FilledGap, PeriodClaim,
};
use dmpwalk_core::gait::learned::{
    learn_gait_set, LearnedGait, LearnedGaitError, SetMember, ROLLOUT_DT,
};
use dmpwalk_core::gait::pattern::{GaitParameterError, GaitParameters, ReferencePattern};
use dmpwalk_core::gait::task::{TaskRequest, TaskUpdate};
use dmpwalk_core::robot::{RobotModel, RobotModelError};
use dmpwalk_runtime::files::{read_demo_file, read_demo_file_filled, write_demo_file, LoadFile};

/// Why a tool failed.
#[derive(Debug, thiserror::Error)]
pub enum ToolError {
    /// The gait parameters are invalid.
    #[error(transparent)]
    Parameters(#[from] GaitParameterError),
    /// A demonstration file is bad.
    #[error(transparent)]
    DemoFile(#[from] DemoFileError),
    /// The demonstration cannot be learned.
    #[error("{file}: {message}")]
    Learn {
        /// The demonstration file.
        file: PathBuf,
        /// What is wrong, with line numbers.
        message: String,
    },
    /// `learn` takes one to five demonstrations.
    #[error(
        "{found} demonstrations: learn takes 1 (the paper's model) to 5 (--demo FILE, repeated)"
    )]
    DemonstrationCount {
        /// How many were given.
        found: usize,
    },
    /// The demonstrations do not make one multi-demonstration model.
    #[error("the demonstrations together: {0}")]
    Set(String),
    /// The model is bad or cannot be rolled out.
    #[error(transparent)]
    Model(#[from] LearnedGaitError),
    /// The model file is bad.
    #[error(transparent)]
    ModelFile(#[from] dmpwalk_core::dmp::ModelFileError),
    /// The robot model is bad.
    #[error(transparent)]
    Robot(#[from] RobotModelError),
    /// The figure could not be drawn.
    #[error("drawing {out}: {message}")]
    Figure {
        /// The figure file.
        out: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// No robot model was named and none was found.
    #[error(
        "no robot model: pass --robot FILE (a robot model such as {example}), or --config FILE \
         (a controller config; its `robot`){model_hint}"
    )]
    NoRobot {
        /// A robot model to suggest (the checkout's, when it exists).
        example: String,
        /// What a model would have needed, when the tool reads one.
        model_hint: String,
    },
    /// The model's `provenance.robot` names a file that is not there.
    #[error(
        "{model}: provenance.robot names {robot}, which does not exist; pass --robot FILE or \
         --config FILE"
    )]
    ModelRobotMissing {
        /// The model file.
        model: PathBuf,
        /// The robot model file it names (resolved against the model's directory).
        robot: PathBuf,
    },
    /// The controller config given for its robot is bad.
    #[error(transparent)]
    Config(#[from] dmpwalk_runtime::config::ConfigError),
    /// Writing failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Where the offline tools look for the robot model, first to last (issue 14.2): an explicit
/// `--robot`, a controller config's `robot` (`--config`), the model's `provenance.robot`
/// (relative paths against the model file's directory), and last `configs/robot.toml` under
/// the working directory (the checkout's layout, so the commands keep working there as before).
#[derive(Debug, Clone, Copy, Default)]
pub struct RobotLookup<'a> {
    /// `--robot FILE`.
    pub robot: Option<&'a Path>,
    /// `--config FILE`.
    pub config: Option<&'a Path>,
    /// The model file read, and the robot it records.
    pub model: Option<(&'a Path, Option<&'a str>)>,
}

/// Where the robot model was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotOrigin {
    /// `--robot`.
    Flag,
    /// The controller config's `robot`.
    Config,
    /// The model's `provenance.robot`.
    Model,
    /// `configs/robot.toml` under the working directory.
    WorkingDirectory,
}

/// A robot model and where it was found.
#[derive(Debug, Clone)]
pub struct FoundRobot {
    /// Its file.
    pub path: PathBuf,
    /// Where it was found.
    pub origin: RobotOrigin,
    /// The model.
    pub model: RobotModel,
}

/// The robot model file of the checkout's layout, under the working directory.
const WORKING_DIRECTORY_ROBOT: &str = "configs/robot.toml";

/// Finds and loads the robot model as [`RobotLookup`] says.
pub fn find_robot(lookup: &RobotLookup<'_>) -> Result<FoundRobot, ToolError> {
    let found = |path: PathBuf, origin| -> Result<FoundRobot, ToolError> {
        let model = RobotModel::load(&path)?;
        Ok(FoundRobot {
            path,
            origin,
            model,
        })
    };
    if let Some(p) = lookup.robot {
        return found(p.to_path_buf(), RobotOrigin::Flag);
    }
    if let Some(c) = lookup.config {
        let config = dmpwalk_runtime::config::Config::load(c)?;
        return found(config.robot, RobotOrigin::Config);
    }
    if let Some((model, Some(robot))) = lookup.model {
        let base = model.parent().unwrap_or(Path::new("."));
        let path = base.join(robot);
        if !path.exists() {
            return Err(ToolError::ModelRobotMissing {
                model: model.to_path_buf(),
                robot: path,
            });
        }
        return found(path, RobotOrigin::Model);
    }
    let here = Path::new(WORKING_DIRECTORY_ROBOT);
    if here.exists() {
        return found(here.to_path_buf(), RobotOrigin::WorkingDirectory);
    }
    // The checkout this binary was built from, if it is still there (an installed binary
    // remembers it), is the most useful example to name.
    let checkout = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robot.toml");
    let example = std::fs::canonicalize(&checkout)
        .map(|p| p.display().to_string())
        .unwrap_or_else(|_| WORKING_DIRECTORY_ROBOT.to_string());
    let model_hint = match lookup.model {
        Some((model, _)) => format!(
            "; {} records no robot (learn it with --robot to record one)",
            model.display()
        ),
        None => String::new(),
    };
    Err(ToolError::NoRobot {
        example,
        model_hint,
    })
}

/// The robot model file to record in a learned model's provenance: only one named on the
/// command line (`--robot` or `--config`), as an absolute path so that the model finds it from
/// any directory. A model learned without one records none (and is byte for byte the model
/// learned before the field existed).
pub fn robot_to_record(found: &FoundRobot) -> Option<String> {
    match found.origin {
        RobotOrigin::Flag | RobotOrigin::Config => Some(
            std::fs::canonicalize(&found.path)
                .unwrap_or_else(|_| found.path.clone())
                .display()
                .to_string(),
        ),
        RobotOrigin::Model | RobotOrigin::WorkingDirectory => None,
    }
}

/// The reference pattern's parameters for `over` on top of the project's base gait, with the
/// CoM height of `robot`.
pub fn pattern_parameters(
    robot: &RobotModel,
    over: &TaskUpdate,
    step_width: f64,
    double_support: f64,
) -> Result<GaitParameters, GaitParameterError> {
    let base = GaitParameters::PROTOTYPE;
    let step_length = over.step_length.unwrap_or(base.step_length);
    let speed = over.speed.unwrap_or(base.step_length / base.step_period);
    let hip_height = over.hip_height.unwrap_or(base.hip_height);
    let p = GaitParameters::from_speed(
        step_length,
        speed,
        step_width,
        hip_height,
        over.clearance.unwrap_or(base.clearance),
        double_support,
        hip_height + robot.com_height_above_hip(hip_height),
    )?;
    Ok(p)
}

/// `dmpwalk demo`: writes `periods` cycles of the reference pattern at `rate_hz` to `out`.
pub fn write_demonstration(
    params: GaitParameters,
    periods: u32,
    rate_hz: f64,
    out: &Path,
) -> Result<Demonstration, ToolError> {
    let pattern = ReferencePattern::new(params)?;
    let demo = pattern
        .sample(rate_hz, periods)
        .map_err(|e| ToolError::Learn {
            file: out.to_path_buf(),
            message: e.to_string(),
        })?;
    write_demo_file(out, &demo)?;
    Ok(demo)
}

/// A DMP-core error about a demonstration file, with its sample indices as file lines.
fn with_lines(e: &DemoError) -> String {
    let line = |i: usize| dmpwalk_core::gait::demo_csv::line_of_sample(i);
    match e {
        DemoError::EndsDoNotMeet { last_sample, .. } => {
            format!("{e} (line {} against line 2)", line(*last_sample))
        }
        DemoError::PeriodLongerThanData { last_sample, .. } => {
            format!("{e} (the data ends at line {})", line(*last_sample))
        }
        DemoError::TooFewSamples {
            first_sample,
            end_sample,
            ..
        } => format!(
            "{e} (lines {}..{})",
            line(*first_sample),
            line(end_sample.saturating_sub(1))
        ),
        _ => e.to_string(),
    }
}

/// What `learn` did.
#[derive(Debug, Clone)]
pub struct LearnReport {
    /// The model file's content: one demonstration's model, or several.
    pub document: ModelDocument,
    /// Per demonstration, in the order given: how the period was found, how many cycles the
    /// file holds, which span was learned, the values bridged by `--fill` and the gait measured
    /// on its model.
    pub demonstrations: Vec<LearnedDemonstration>,
    /// With several demonstrations, the features the regression uses (e.g. `1, ln(T/T0)`).
    pub features: Option<String>,
}

/// One demonstration as `learn` learned it.
#[derive(Debug, Clone)]
pub struct LearnedDemonstration {
    /// Its file.
    pub file: PathBuf,
    /// Its model's period (s).
    pub period: f64,
    /// How the period was found and which part of the file was learned.
    pub description: String,
    /// Values bridged by the fill policy (empty without `--fill`).
    pub filled: Vec<FilledGap>,
}

/// Fewest and most demonstrations `learn` takes (issue 14.3: 2 to 5 for a multi-demonstration
/// model; one is the paper's model).
pub const DEMONSTRATIONS: std::ops::RangeInclusive<usize> = 1..=5;

/// One demonstration to learn: its file and, when given, its period (s).
#[derive(Debug, Clone, Copy)]
pub struct LearnInput<'a> {
    /// The CSV file.
    pub file: &'a Path,
    /// `--period`; `None`: found from the file.
    pub period: Option<f64>,
}

/// Says how the period was found and which part of the file was learned (issue 14).
fn describe_span(span: &dmpwalk_core::dmp::LearnedSpan, times: &[f64]) -> String {
    use dmpwalk_core::dmp::{PeriodSource, RecordKind};
    let line = dmpwalk_core::gait::demo_csv::line_of_sample;
    let how = match span.source {
        PeriodSource::Given => "given".to_string(),
        PeriodSource::WholeRecord => "the file is one closed cycle".to_string(),
        PeriodSource::Estimated(e) => match e.kind {
            RecordKind::OneClosedCycle => "found: the file is one closed cycle".to_string(),
            RecordKind::OneOpenCycle => {
                "found: the file is one cycle without its closing sample".to_string()
            }
            RecordKind::SeveralCycles => format!("found: the file holds {:.2} cycles", e.cycles),
        },
    };
    let end = span.span_end.max(1) - 1;
    let used = if span.whole_cycles > 1 {
        format!(
            "learned from its {} whole cycles, t = {} to {:.4} s (lines {}-{})",
            span.whole_cycles,
            times[0],
            times[0] + span.whole_cycles as f64 * span.period,
            line(0),
            line(end)
        )
    } else {
        format!(
            "learned from one cycle, t = {} to {:.4} s (lines {}-{})",
            times[0],
            times[0] + span.period,
            line(0),
            line(end)
        )
    };
    let unused = times.len().saturating_sub(span.span_end);
    let rest = if unused > 0 {
        format!(
            "; lines {}-{} not used",
            line(span.span_end),
            line(times.len() - 1)
        )
    } else {
        String::new()
    };
    format!("{how}; {used}{rest}")
}

/// `dmpwalk learn`: learns the six DMPs from each demonstration; one gives the paper's model,
/// 2 to 5 a multi-demonstration model ([`dmpwalk_core::gait::multi`]). `fill`: bridge missing
/// foot values (listed in the report) instead of refusing them. `robot`: recorded in the
/// model's provenance so that the tools find it from any directory.
pub fn learn_files(
    inputs: &[LearnInput<'_>],
    params: &DmpParams,
    fill: Option<FillPolicy>,
    robot: Option<String>,
) -> Result<LearnReport, ToolError> {
    if !DEMONSTRATIONS.contains(&inputs.len()) {
        return Err(ToolError::DemonstrationCount {
            found: inputs.len(),
        });
    }
    let created = format!("dmpwalk learn {}", env!("CARGO_PKG_VERSION"));
    let mut demos = Vec::with_capacity(inputs.len());
    let mut models = Vec::with_capacity(inputs.len());
    let mut learned = Vec::with_capacity(inputs.len());
    for input in inputs {
        let requirements = DemoRequirements {
            min_samples: params.basis_count + 2,
            period: match input.period {
                Some(p) => PeriodClaim::AtLeast { period: p },
                None => PeriodClaim::Unknown,
            },
        };
        let (demo, filled) = read_demo_file_filled(input.file, &requirements, fill)?;
        let provenance = Provenance {
            source: format!("{} ({} samples)", input.file.display(), demo.len()),
            created: created.clone(),
        };
        // The period from the file itself, whatever it holds (one closed cycle or several),
        // or as given.
        let spec = match input.period {
            Some(p) => PeriodSpec::Known(p),
            None => PeriodSpec::Estimate,
        };
        let (model, span) =
            dmpwalk_core::gait::learned::learn_gait_detailed(&demo, params, spec, provenance)
                .map_err(|e| learn_error(input.file, e))?;
        let mut description = describe_span(&span, demo.time());
        let gait = LearnedGait::new(model.clone(), 0.0).map_err(|e| learn_error(input.file, e))?;
        let b = gait.base();
        description.push_str(&format!(
            "; gait: step {:.4} m, speed {:.4} m/s, clearance {:.4} m, hip {:.4} m",
            b.step_length, b.speed, b.clearance, b.hip_height
        ));
        learned.push(LearnedDemonstration {
            file: input.file.to_path_buf(),
            period: model.period(),
            description,
            filled,
        });
        models.push(model);
        demos.push((demo, spec));
    }
    if models.len() == 1 {
        let mut model = models.remove(0);
        model.set_robot(robot);
        return Ok(LearnReport {
            document: ModelDocument::One(model),
            demonstrations: learned,
            features: None,
        });
    }
    let members: Vec<SetMember<'_>> = demos
        .iter()
        .zip(&models)
        .map(|((demo, spec), model)| SetMember {
            demo,
            period: *spec,
            provenance: model.provenance().clone(),
        })
        .collect();
    let provenance = Provenance {
        source: format!(
            "{} demonstrations: {}",
            inputs.len(),
            inputs
                .iter()
                .map(|i| i.file.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        created,
    };
    // The centre of mass does not move the lift-off the phases are aligned on (feet only).
    let (mut set, _) = learn_gait_set(&members, params, provenance, 0.0)
        .map_err(|e| ToolError::Set(e.to_string()))?;
    set.set_robot(robot);
    // Fitted here as the controller will fit it on loading, so a set it cannot use is refused
    // now and no file is written.
    let gait =
        LearnedGait::from_set(set.clone(), 0.0).map_err(|e| ToolError::Set(e.to_string()))?;
    let features = gait.shape().map(|shape| {
        shape
            .features()
            .iter()
            .map(|f| f.name())
            .collect::<Vec<_>>()
            .join(", ")
    });
    Ok(LearnReport {
        document: ModelDocument::Several(set),
        demonstrations: learned,
        features,
    })
}

/// A learning error about `file`, with sample indices as its lines.
fn learn_error(file: &Path, e: LearnedGaitError) -> ToolError {
    match e {
        LearnedGaitError::Demo(d) => ToolError::Learn {
            file: file.to_path_buf(),
            message: with_lines(&d),
        },
        other => ToolError::Learn {
            file: file.to_path_buf(),
            message: other.to_string(),
        },
    }
}

/// The gait of a model file's content for `robot`: the centre of mass above the hip is the
/// robot's at the (first) demonstration's hip height, the stance level of its left foot.
pub fn gait_of_document(
    document: ModelDocument,
    robot: &RobotModel,
) -> Result<LearnedGait, LearnedGaitError> {
    let first = match &document {
        ModelDocument::One(m) => m,
        ModelDocument::Several(set) => &set.demonstrations()[0],
    };
    let hip = first
        .primitive("left_z")
        .map_or(FALLBACK_HIP_HEIGHT, |p| -(p.goal - p.amplitude));
    LearnedGait::from_document(document, robot.com_height_above_hip(hip))
}

/// `dmpwalk rollout`: generalises `model` to the overridden task variables and rolls out
/// `periods` cycles at 1 kHz.
pub fn rollout_file(
    model: &LearnedGait,
    over: &TaskUpdate,
    periods: u32,
    out: &Path,
) -> Result<(TaskRequest, Demonstration), ToolError> {
    let req = over.applied_to(TaskRequest::of(model.base()));
    let traj = model.rollout(&req, periods, ROLLOUT_DT)?;
    write_demo_file(out, &traj)?;
    Ok((req, traj))
}

/// Hip height assumed while a model file is read, before its own is known (m): the project's
/// base gait's. Only the centre-of-mass height of the pendulum's sway depends on it, and only a
/// model without a `left_z` primitive (which the gait refuses anyway) uses it.
const FALLBACK_HIP_HEIGHT: f64 = GaitParameters::PROTOTYPE.hip_height;

/// `dmpwalk plot`: the demonstration against a rollout over one period of the demonstration,
/// drawn by `python` (a controller config's `[sim] python`).
pub fn plot(python: &Path, demo: &Path, traj: &Path, out: &Path) -> Result<(), ToolError> {
    let period = read_demo_file(demo, &DemoRequirements::default())?.duration();
    let figure = Figure::Feet {
        demo: demo.to_path_buf(),
        traj: traj.to_path_buf(),
        period: Some(period),
    };
    crate::figure::draw(python, &figure, out).map_err(|message| ToolError::Figure {
        out: out.to_path_buf(),
        message,
    })
}

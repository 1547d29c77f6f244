//! The offline tools of `dmpwalk`: write a demonstration from the reference pattern, learn the
//! six DMPs from one, generalise by changing task variables, and draw the paper's figures.
//!
//! Figures are drawn by the project's Python environment (matplotlib, pinned in
//! `sim_host/requirements.txt`) through `python -m sim_host.figures`; everything else is Rust.

use std::path::{Path, PathBuf};
use std::process::Command;

use dmpwalk_core::dmp::{DemoError, DmpParams, LearnedModel, PeriodSpec, Provenance};
use dmpwalk_core::gait::demo_csv::{DemoFileError, DemoRequirements, Demonstration, PeriodClaim};
use dmpwalk_core::gait::model::{GaitModel, GaitModelError};
use dmpwalk_core::gait::pattern::{GaitParameterError, GaitParameters, ReferencePattern};
use dmpwalk_core::gait::task::TaskRequest;
use dmpwalk_core::robot::{RobotModel, RobotModelError};
use dmpwalk_runtime::files::{read_demo_file, write_demo_file};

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
    /// The model is bad or cannot be rolled out.
    #[error(transparent)]
    Model(#[from] GaitModelError),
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
    /// Writing failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Task-variable overrides from the command line (absent = the default or base value).
#[derive(Debug, Clone, Copy, Default)]
pub struct TaskOverrides {
    /// Step length (m).
    pub step_length: Option<f64>,
    /// Forward speed (m/s).
    pub speed: Option<f64>,
    /// Clearance (m).
    pub clearance: Option<f64>,
    /// Hip height (m).
    pub hip_height: Option<f64>,
}

impl TaskOverrides {
    /// `base` with the overrides applied.
    pub fn apply(&self, base: TaskRequest) -> TaskRequest {
        TaskRequest {
            step_length: self.step_length.unwrap_or(base.step_length),
            speed: self.speed.unwrap_or(base.speed),
            clearance: self.clearance.unwrap_or(base.clearance),
            hip_height: self.hip_height.unwrap_or(base.hip_height),
            step_width: base.step_width,
        }
    }
}

/// The reference pattern's parameters for `over` on top of the project's base gait, with the
/// CoM height of `robot`.
pub fn pattern_parameters(
    robot: &RobotModel,
    over: &TaskOverrides,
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
    /// The model.
    pub model: LearnedModel,
    /// How the period was found, how many cycles the file holds, which span was learned and
    /// the gait measured on the model.
    pub period_source: String,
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

/// `dmpwalk learn`: learns the six DMPs from the demonstration in `demo_path`.
/// `period`: `None` = a single closed period if the file is one, else estimated from several.
pub fn learn_file(
    demo_path: &Path,
    period: Option<f64>,
    params: &DmpParams,
) -> Result<LearnReport, ToolError> {
    let min = params.basis_count + 2;
    let requirements = DemoRequirements {
        min_samples: min,
        period: match period {
            Some(p) => PeriodClaim::AtLeast { period: p },
            None => PeriodClaim::Unknown,
        },
    };
    let demo = read_demo_file(demo_path, &requirements)?;
    let provenance = Provenance {
        source: format!("{} ({} samples)", demo_path.display(), demo.len()),
        created: format!("dmpwalk learn {}", env!("CARGO_PKG_VERSION")),
    };
    let learn_with = |spec: PeriodSpec| {
        dmpwalk_core::gait::model::learn_gait_detailed(&demo, params, spec, provenance.clone())
    };
    let err = |e: GaitModelError| match e {
        GaitModelError::Demo(d) => ToolError::Learn {
            file: demo_path.to_path_buf(),
            message: with_lines(&d),
        },
        other => ToolError::Model(other),
    };
    // The period from the file itself, whatever it holds (one closed cycle or several), or
    // as given.
    let spec = match period {
        Some(p) => PeriodSpec::Known(p),
        None => PeriodSpec::Estimate,
    };
    let (model, span) = learn_with(spec).map_err(err)?;
    let mut source = describe_span(&span, demo.time());
    if let Ok(g) = GaitModel::new(model.clone(), 0.0) {
        let b = g.base();
        source.push_str(&format!(
            "; gait: step {:.4} m, speed {:.4} m/s, clearance {:.4} m, hip {:.4} m",
            b.step_length, b.speed, b.clearance, b.hip_height
        ));
    }
    Ok(LearnReport {
        model,
        period_source: source,
    })
}

/// `dmpwalk rollout`: generalises `model` to the overridden task variables and rolls out
/// `periods` cycles at 1 kHz.
pub fn rollout_file(
    model: &GaitModel,
    over: &TaskOverrides,
    periods: u32,
    out: &Path,
) -> Result<(TaskRequest, Demonstration), ToolError> {
    let req = over.apply(TaskRequest::of(model.base()));
    let traj = model.rollout(&req, periods, 1e-3)?;
    write_demo_file(out, &traj)?;
    Ok((req, traj))
}

/// The project's Python interpreter: `DMPWALK_PYTHON`, else `.venv/bin/python` of the
/// repository the binary was built in.
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("DMPWALK_PYTHON") {
        return PathBuf::from(p);
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python")
}

/// Runs `python -m sim_host.figures <args>` and checks that `out` is a PNG afterwards.
pub fn draw(args: &[&std::ffi::OsStr], out: &Path) -> Result<(), ToolError> {
    let py = python();
    let status = Command::new(&py)
        .arg("-m")
        .arg("sim_host.figures")
        .args(args)
        .env("MPLBACKEND", "Agg")
        .status()
        .map_err(|e| ToolError::Figure {
            out: out.to_path_buf(),
            message: format!("cannot run {}: {e}", py.display()),
        })?;
    if !status.success() {
        return Err(ToolError::Figure {
            out: out.to_path_buf(),
            message: format!("the figure script failed ({status})"),
        });
    }
    let bytes = std::fs::read(out).map_err(|source| ToolError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    if !bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        return Err(ToolError::Figure {
            out: out.to_path_buf(),
            message: "the output is not a PNG".into(),
        });
    }
    Ok(())
}

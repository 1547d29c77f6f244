//! A learned model (named DMPs sharing one formulation and period) and its
//! human-readable TOML file.

use std::f64::consts::TAU;
use std::fmt;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::params::{DmpParams, Formulation, ParamsError};
use super::transform::{DmpError, RhythmicDmp};

/// The model file version this code writes.
pub const FORMAT_VERSION: i64 = 2;

/// The versions this code reads: 1 (one demonstration, as written before issue 14) and 2.
pub const READABLE_VERSIONS: [i64; 2] = [1, 2];

/// One learned DMP: a coordinate's g, r, phase offset and weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnedPrimitive {
    /// Name, unique within a model (e.g. `"right_z"`).
    pub name: String,
    /// g, the middle of the demonstrated oscillation.
    pub goal: f64,
    /// r, half the demonstrated range.
    pub amplitude: f64,
    /// Phase (rad) the demonstration's first sample was learned at.
    pub phase_offset: f64,
    /// w_i, N of them.
    pub weights: Vec<f64>,
}

/// Where a model came from; both strings are free text given by the caller.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// What was learned (file, take, frame).
    pub source: String,
    /// When and by whom or what.
    pub created: String,
}

/// A model whose values do not make sense.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The formulation's constants are invalid.
    #[error("formulation: {0}")]
    Params(#[from] ParamsError),
    /// The period is NaN, infinite, zero or negative.
    #[error("period must be finite and > 0 s, got {period}")]
    InvalidPeriod {
        /// Seconds.
        period: f64,
    },
    /// The model has no primitive.
    #[error("the model has no primitive")]
    NoPrimitives,
    /// Two primitives have the same name.
    #[error("primitive name '{name}' appears more than once")]
    DuplicateName {
        /// The name.
        name: String,
    },
    /// A primitive has another number of weights than N.
    #[error("primitive '{primitive}' has {found} weights, basis_count is {expected}")]
    WeightCount {
        /// Primitive name.
        primitive: String,
        /// N.
        expected: usize,
        /// Weights found.
        found: usize,
    },
    /// A weight is NaN or infinite.
    #[error("primitive '{primitive}': weight {index} is not finite ({value})")]
    NonFiniteWeight {
        /// Primitive name.
        primitive: String,
        /// Index i.
        index: usize,
        /// The value.
        value: f64,
    },
    /// g, r or the phase offset is NaN or infinite.
    #[error("primitive '{primitive}': {field} is not finite ({value})")]
    NonFinite {
        /// Primitive name.
        primitive: String,
        /// `goal`, `amplitude` or `phase_offset`.
        field: &'static str,
        /// The value.
        value: f64,
    },
}

/// Where in a file text a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextLocation {
    /// 1-based line.
    pub line: usize,
    /// 1-based column (in characters).
    pub column: usize,
}

impl TextLocation {
    fn of_offset(text: &str, offset: usize) -> Self {
        let before = &text[..offset.min(text.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        Self { line, column }
    }
}

impl fmt::Display for TextLocation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}, column {}", self.line, self.column)
    }
}

/// A model file could not be read, parsed, or accepted.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// Reading or writing the file failed (in the runtime's loader: this crate reads no files).
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not valid TOML, or not the expected shape (missing, unknown or
    /// mistyped field).
    #[error("malformed model file{}: {message}", location.map(|l| format!(" at {l}")).unwrap_or_default())]
    Malformed {
        /// Where, when the parser knows.
        location: Option<TextLocation>,
        /// The parser's message.
        message: String,
    },
    /// There is no top-level `format_version`.
    #[error("model file has no format_version (this build reads versions 1 and 2)")]
    MissingVersion,
    /// The file's version is not one this build reads.
    #[error(
        "model file format_version {found} is not supported (this build reads versions 1 and \
         {supported})"
    )]
    UnsupportedVersion {
        /// The value found, as written.
        found: String,
        /// [`FORMAT_VERSION`], the newest read.
        supported: i64,
    },
    /// A version-2 file's layout is inconsistent (which tables and fields go together).
    #[error("model file: {0}")]
    Layout(&'static str),
    /// A model of several demonstrations was read where one is expected.
    #[error(
        "the model file holds {count} demonstrations; this use needs a model of one \
         (learn it from a single demonstration)"
    )]
    SeveralDemonstrations {
        /// How many.
        count: usize,
    },
    /// `omega` does not match 2π/`period`.
    #[error("provenance.omega = {omega} rad/s does not match 2π/period = {expected} rad/s")]
    InconsistentOmega {
        /// The value in the file.
        omega: f64,
        /// 2π/period.
        expected: f64,
    },
    /// The values are invalid.
    #[error("invalid model: {0}")]
    Invalid(#[from] ModelError),
    /// Serialising failed (should not happen for a valid model).
    #[error("cannot write the model as TOML: {0}")]
    Serialize(String),
}

/// A set of named DMPs sharing one formulation and one period, as learned
/// from a demonstration or loaded from a model file. Always valid.
///
/// # File format (version 1; version 2 is the same for one demonstration, see [`ModelDocument`])
/// ```toml
/// format_version = 1
///
/// [formulation]        # the formulation's constants, as in DmpParams
/// alpha_z = 25.0
/// beta_z = 6.25
/// basis_count = 50
/// basis_width = 125.0
/// alpha_g = 12.5
/// alpha_r = 12.5
///
/// [provenance]
/// source = "walk_demo.csv, feet in the hip frame"   # free text from the caller
/// created = "2026-12-13T10:00:00Z by dmpwalk-learn" # free text from the caller
/// period = 1.4                 # s, period of the demonstration
/// omega = 4.487989505128276    # rad/s, must equal 2π/period (1e-9 relative)
///
/// [[primitive]]
/// name = "left_x"
/// goal = 0.0123          # g, m
/// amplitude = 0.116      # r, m
/// phase_offset = 0.0     # rad; π for the right foot
/// weights = [ ... ]      # N numbers, w_i
/// ```
/// Every table rejects unknown fields; loading checks the version first,
/// then the shape (with the line and column of the problem), then the
/// values (finite numbers, N weights, unique names).
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedModel {
    params: DmpParams,
    period: f64,
    provenance: Provenance,
    robot: Option<String>,
    primitives: Vec<LearnedPrimitive>,
}

impl LearnedModel {
    /// Validates and assembles a model.
    pub fn new(
        params: DmpParams,
        period: f64,
        provenance: Provenance,
        primitives: Vec<LearnedPrimitive>,
    ) -> Result<Self, ModelError> {
        params.validate()?;
        if !(period.is_finite() && period > 0.0) {
            return Err(ModelError::InvalidPeriod { period });
        }
        if primitives.is_empty() {
            return Err(ModelError::NoPrimitives);
        }
        for (k, p) in primitives.iter().enumerate() {
            if primitives[..k].iter().any(|q| q.name == p.name) {
                return Err(ModelError::DuplicateName {
                    name: p.name.clone(),
                });
            }
            for (field, value) in [
                ("goal", p.goal),
                ("amplitude", p.amplitude),
                ("phase_offset", p.phase_offset),
            ] {
                if !value.is_finite() {
                    return Err(ModelError::NonFinite {
                        primitive: p.name.clone(),
                        field,
                        value,
                    });
                }
            }
            if p.weights.len() != params.basis_count {
                return Err(ModelError::WeightCount {
                    primitive: p.name.clone(),
                    expected: params.basis_count,
                    found: p.weights.len(),
                });
            }
            if let Some((index, &value)) =
                p.weights.iter().enumerate().find(|(_, w)| !w.is_finite())
            {
                return Err(ModelError::NonFiniteWeight {
                    primitive: p.name.clone(),
                    index,
                    value,
                });
            }
        }
        Ok(Self {
            params,
            period,
            provenance,
            robot: None,
            primitives,
        })
    }

    /// The formulation's constants.
    pub fn params(&self) -> &DmpParams {
        &self.params
    }

    /// Builds the formulation (basis tables) of this model.
    pub fn formulation(&self) -> Result<Formulation, ParamsError> {
        Formulation::new(self.params)
    }

    /// Period T of the demonstration, s.
    pub fn period(&self) -> f64 {
        self.period
    }

    /// ω = 2π/T of the demonstration, rad/s.
    pub fn omega(&self) -> f64 {
        TAU / self.period
    }

    /// Where the model came from.
    pub fn provenance(&self) -> &Provenance {
        &self.provenance
    }

    /// Replaces the provenance.
    pub fn set_provenance(&mut self, provenance: Provenance) {
        self.provenance = provenance;
    }

    /// The robot model file the model was learned for, when the learner was told
    /// (`provenance.robot` in the file; tools find the robot there).
    pub fn robot(&self) -> Option<&str> {
        self.robot.as_deref()
    }

    /// Records the robot model file the model is for.
    pub fn set_robot(&mut self, robot: Option<String>) {
        self.robot = robot;
    }

    /// All primitives, in the order they were learned or written.
    pub fn primitives(&self) -> &[LearnedPrimitive] {
        &self.primitives
    }

    /// The primitive called `name`.
    pub fn primitive(&self, name: &str) -> Option<&LearnedPrimitive> {
        self.primitives.iter().find(|p| p.name == name)
    }

    /// A runnable DMP for the primitive called `name`, with its learned g
    /// and r, at rest at y = g. `None` if there is no such primitive.
    pub fn dmp(
        &self,
        formulation: &Formulation,
        name: &str,
    ) -> Option<Result<RhythmicDmp, DmpError>> {
        self.primitive(name)
            .map(|p| RhythmicDmp::new(formulation, p.weights.clone(), p.goal, p.amplitude))
    }

    /// The model as a TOML document of the current version ([`FORMAT_VERSION`]); with one
    /// demonstration its content is version 1's but for the version number (and
    /// `provenance.robot` when set).
    pub fn to_toml_string(&self) -> Result<String, ModelFileError> {
        ModelDocument::One(self.clone()).to_toml_string()
    }

    /// Parses and validates a model file's text (format in [`LearnedModel`]): version 1, or
    /// version 2 holding one demonstration.
    pub fn from_toml_str(text: &str) -> Result<Self, ModelFileError> {
        match ModelDocument::from_toml_str(text)? {
            ModelDocument::One(model) => Ok(model),
            ModelDocument::Several(set) => Err(ModelFileError::SeveralDemonstrations {
                count: set.demonstrations().len(),
            }),
        }
    }
}

/// Version 1's layout, read strictly as it was (see [`LearnedModel`]).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFileV1 {
    #[allow(dead_code)]
    format_version: i64,
    formulation: DmpParams,
    provenance: FileProvenanceV1,
    primitive: Vec<LearnedPrimitive>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileProvenanceV1 {
    source: String,
    created: String,
    period: f64,
    omega: f64,
}

/// Version 2's layout (see [`ModelDocument`]). Field order is the written order, which keeps a
/// model of one demonstration laid out as in version 1.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFileV2 {
    format_version: i64,
    formulation: DmpParams,
    provenance: FileProvenance,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    primitive: Vec<LearnedPrimitive>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    demonstration: Vec<FileDemonstration>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileProvenance {
    source: String,
    created: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    period: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    omega: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    robot: Option<String>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileDemonstration {
    source: String,
    period: f64,
    omega: f64,
    primitive: Vec<LearnedPrimitive>,
}

/// The learned models of several demonstrations of one gait, sharing a formulation: what a
/// gait whose parameters depend on the task variables is learned from (`gait::multi`).
#[derive(Debug, Clone, PartialEq)]
pub struct DemonstrationSet {
    provenance: Provenance,
    robot: Option<String>,
    demonstrations: Vec<LearnedModel>,
}

impl DemonstrationSet {
    /// At least two models of one formulation. Each keeps its own provenance (its source);
    /// `provenance` describes the set.
    pub fn new(
        provenance: Provenance,
        demonstrations: Vec<LearnedModel>,
    ) -> Result<Self, ModelFileError> {
        if demonstrations.len() < 2 {
            return Err(ModelFileError::Layout(
                "a set of demonstrations needs at least two",
            ));
        }
        if demonstrations
            .iter()
            .any(|d| d.params() != demonstrations[0].params())
        {
            return Err(ModelFileError::Layout(
                "every demonstration of a model must share one formulation",
            ));
        }
        Ok(Self {
            provenance,
            robot: None,
            demonstrations,
        })
    }

    /// The demonstrations' models, in the order given.
    pub fn demonstrations(&self) -> &[LearnedModel] {
        &self.demonstrations
    }

    /// The set's provenance.
    pub fn provenance(&self) -> &Provenance {
        &self.provenance
    }

    /// The robot model file, when recorded.
    pub fn robot(&self) -> Option<&str> {
        self.robot.as_deref()
    }

    /// Records the robot model file.
    pub fn set_robot(&mut self, robot: Option<String>) {
        self.robot = robot;
    }
}

/// What a model file holds: the primitives of one demonstration ([`LearnedModel`]) or of
/// several ([`DemonstrationSet`]).
///
/// # File format (version 2)
/// A model of one demonstration is laid out exactly as version 1 (see [`LearnedModel`]), with
/// `format_version = 2` and optionally `provenance.robot`, the robot model file it was learned
/// for. A model of several has no top-level `[[primitive]]`; `[provenance]` describes the set
/// (no period: each demonstration has its own), and each demonstration is a table:
/// ```toml
/// [[demonstration]]
/// source = "slow.csv (2801 samples)"
/// period = 3.62                 # s
/// omega = 1.7357                # rad/s, 2π/period
/// [[demonstration.primitive]]   # as in version 1, six of them
/// ```
/// The regression of the primitives' parameters over the task variables is not stored: it is
/// recomputed from the demonstrations when the model is loaded, so the file holds only what
/// was learned. Version-1 files are read as before.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelDocument {
    /// One demonstration.
    One(LearnedModel),
    /// Several demonstrations.
    Several(DemonstrationSet),
}

impl ModelDocument {
    /// The document as version-2 TOML.
    pub fn to_toml_string(&self) -> Result<String, ModelFileError> {
        let file = match self {
            ModelDocument::One(m) => ModelFileV2 {
                format_version: FORMAT_VERSION,
                formulation: m.params,
                provenance: FileProvenance {
                    source: m.provenance.source.clone(),
                    created: m.provenance.created.clone(),
                    period: Some(m.period),
                    omega: Some(m.omega()),
                    robot: m.robot.clone(),
                },
                primitive: m.primitives.clone(),
                demonstration: Vec::new(),
            },
            ModelDocument::Several(set) => ModelFileV2 {
                format_version: FORMAT_VERSION,
                formulation: set.demonstrations[0].params,
                provenance: FileProvenance {
                    source: set.provenance.source.clone(),
                    created: set.provenance.created.clone(),
                    period: None,
                    omega: None,
                    robot: set.robot.clone(),
                },
                primitive: Vec::new(),
                demonstration: set
                    .demonstrations
                    .iter()
                    .map(|d| FileDemonstration {
                        source: d.provenance.source.clone(),
                        period: d.period,
                        omega: d.omega(),
                        primitive: d.primitives.clone(),
                    })
                    .collect(),
            },
        };
        toml::to_string_pretty(&file).map_err(|e| ModelFileError::Serialize(e.to_string()))
    }

    /// Parses and validates a model file's text, version 1 or 2.
    pub fn from_toml_str(text: &str) -> Result<Self, ModelFileError> {
        let malformed = |e: toml::de::Error| ModelFileError::Malformed {
            location: e.span().map(|s| TextLocation::of_offset(text, s.start)),
            message: e.message().to_owned(),
        };
        // The version first, so that a future format is reported as such
        // rather than as a list of unknown fields.
        let table: toml::Table = toml::from_str(text).map_err(malformed)?;
        let version = match table.get("format_version") {
            None => return Err(ModelFileError::MissingVersion),
            Some(toml::Value::Integer(v)) if READABLE_VERSIONS.contains(v) => *v,
            Some(other) => {
                return Err(ModelFileError::UnsupportedVersion {
                    found: other.to_string(),
                    supported: FORMAT_VERSION,
                })
            }
        };
        if version == 1 {
            let file: ModelFileV1 = toml::from_str(text).map_err(malformed)?;
            let p = file.provenance;
            let model = one(
                file.formulation,
                p.period,
                p.omega,
                Provenance {
                    source: p.source,
                    created: p.created,
                },
                file.primitive,
            )?;
            return Ok(ModelDocument::One(model));
        }
        let file: ModelFileV2 = toml::from_str(text).map_err(malformed)?;
        let p = file.provenance;
        let provenance = Provenance {
            source: p.source,
            created: p.created,
        };
        match (file.primitive.is_empty(), file.demonstration.is_empty()) {
            (false, true) => {
                let (Some(period), Some(omega)) = (p.period, p.omega) else {
                    return Err(ModelFileError::Layout(
                        "a model of one demonstration needs provenance.period and \
                         provenance.omega",
                    ));
                };
                let mut model = one(file.formulation, period, omega, provenance, file.primitive)?;
                model.robot = p.robot;
                Ok(ModelDocument::One(model))
            }
            (true, false) => {
                if p.period.is_some() || p.omega.is_some() {
                    return Err(ModelFileError::Layout(
                        "a model of several demonstrations has a period per [[demonstration]], \
                         not in [provenance]",
                    ));
                }
                let demonstrations = file
                    .demonstration
                    .into_iter()
                    .map(|d| {
                        one(
                            file.formulation,
                            d.period,
                            d.omega,
                            Provenance {
                                source: d.source,
                                created: provenance.created.clone(),
                            },
                            d.primitive,
                        )
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                let mut set = DemonstrationSet::new(provenance, demonstrations)?;
                set.robot = p.robot;
                Ok(ModelDocument::Several(set))
            }
            (false, false) => Err(ModelFileError::Layout(
                "a model holds either [[primitive]] (one demonstration) or [[demonstration]] \
                 (several), not both",
            )),
            (true, true) => Err(ModelFileError::Invalid(ModelError::NoPrimitives)),
        }
    }

    /// The robot model file recorded in the provenance, if any.
    pub fn robot(&self) -> Option<&str> {
        match self {
            ModelDocument::One(m) => m.robot(),
            ModelDocument::Several(s) => s.robot(),
        }
    }
}

/// One demonstration's model from a file's fields, with ω checked against the period.
fn one(
    params: DmpParams,
    period: f64,
    omega: f64,
    provenance: Provenance,
    primitives: Vec<LearnedPrimitive>,
) -> Result<LearnedModel, ModelFileError> {
    let model = LearnedModel::new(params, period, provenance, primitives)?;
    let expected = model.omega();
    if omega.is_nan() || (omega - expected).abs() > 1e-9 * expected {
        return Err(ModelFileError::InconsistentOmega { omega, expected });
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> LearnedModel {
        let params = DmpParams::with_basis_count(5);
        let prim = |name: &str, offset: f64| LearnedPrimitive {
            name: name.to_owned(),
            goal: -0.56,
            amplitude: 0.02,
            phase_offset: offset,
            weights: vec![0.1, -0.2, 1.0 / 3.0, 1e-17, -4.5e3],
        };
        LearnedModel::new(
            params,
            1.4,
            Provenance {
                source: "synthetic gait".into(),
                created: "test \"quoted\"".into(),
            },
            vec![prim("left_z", 0.0), prim("right_z", std::f64::consts::PI)],
        )
        .unwrap()
    }

    #[test]
    fn round_trip_is_exact() {
        let m = model();
        let text = m.to_toml_string().unwrap();
        assert!(text.starts_with("format_version = 2"), "{text}");
        let back = LearnedModel::from_toml_str(&text).unwrap();
        // toml writes the shortest representation that reads back to the
        // same f64, so equality is bitwise.
        assert_eq!(back, m);
    }

    #[test]
    fn version_is_checked_first() {
        let text = model().to_toml_string().unwrap();
        let v3 = text.replacen(
            "format_version = 2",
            "format_version = 3\nfuture_field = true",
            1,
        );
        assert!(matches!(
            LearnedModel::from_toml_str(&v3),
            Err(ModelFileError::UnsupportedVersion { ref found, supported: 2 }) if found == "3"
        ));
        let quoted = text.replacen("format_version = 2", "format_version = \"2\"", 1);
        assert!(matches!(
            LearnedModel::from_toml_str(&quoted),
            Err(ModelFileError::UnsupportedVersion { .. })
        ));
        let missing = text.replacen("format_version = 2", "", 1);
        assert!(matches!(
            LearnedModel::from_toml_str(&missing),
            Err(ModelFileError::MissingVersion)
        ));
    }

    #[test]
    fn malformed_files_say_where() {
        let text = model().to_toml_string().unwrap();
        // A syntax error on line 3.
        let mut lines: Vec<&str> = text.lines().collect();
        lines[2] = "alpha_z = = 25.0";
        let broken = lines.join("\n");
        match LearnedModel::from_toml_str(&broken) {
            Err(ModelFileError::Malformed {
                location: Some(l), ..
            }) => assert_eq!(l.line, 3),
            other => panic!("{other:?}"),
        }
        // Unknown and missing fields are shape errors.
        let unknown = text.replacen("alpha_z = 25.0", "alpha_z = 25.0\nalpha_x = 1.0", 1);
        let err = LearnedModel::from_toml_str(&unknown).unwrap_err();
        assert!(
            matches!(&err, ModelFileError::Malformed { location: Some(_), message } if message.contains("alpha_x")),
            "{err}"
        );
        let missing = text.replacen("beta_z = 6.25", "", 1);
        let err = LearnedModel::from_toml_str(&missing).unwrap_err();
        assert!(
            matches!(&err, ModelFileError::Malformed { message, .. } if message.contains("beta_z")),
            "{err}"
        );
    }

    #[test]
    fn invalid_values_are_rejected() {
        let text = model().to_toml_string().unwrap();
        type Check = fn(&ModelFileError) -> bool;
        let cases: Vec<(String, Check)> = vec![
            (text.replacen("0.3333333333333333", "nan", 1), |e| {
                matches!(
                    e,
                    ModelFileError::Invalid(ModelError::NonFiniteWeight { index: 2, .. })
                )
            }),
            (text.replacen("-4500.0,", "", 1), |e| {
                matches!(
                    e,
                    ModelFileError::Invalid(ModelError::WeightCount {
                        expected: 5,
                        found: 4,
                        ..
                    })
                )
            }),
            (text.replacen("\"right_z\"", "\"left_z\"", 1), |e| {
                matches!(e, ModelFileError::Invalid(ModelError::DuplicateName { .. }))
            }),
            (
                text.replacen("basis_count = 5", "basis_count = 0", 1),
                |e| {
                    matches!(
                        e,
                        ModelFileError::Invalid(ModelError::Params(ParamsError::NoBasis))
                    )
                },
            ),
            (text.replacen("goal = -0.56", "goal = inf", 1), |e| {
                matches!(
                    e,
                    ModelFileError::Invalid(ModelError::NonFinite { field: "goal", .. })
                )
            }),
            (text.replacen("period = 1.4", "period = 1.5", 1), |e| {
                matches!(e, ModelFileError::InconsistentOmega { .. })
            }),
            (text.replacen("period = 1.4", "period = -1.4", 1), |e| {
                matches!(e, ModelFileError::Invalid(ModelError::InvalidPeriod { .. }))
            }),
        ];
        for (broken, check) in cases {
            assert_ne!(broken, text, "the test edit did not apply");
            let err = LearnedModel::from_toml_str(&broken).unwrap_err();
            assert!(check(&err), "unexpected error {err:?}");
        }
    }

    #[test]
    fn version_1_reads_as_before_and_differs_only_in_the_version() {
        let m = model();
        let v2 = m.to_toml_string().unwrap();
        let v1 = v2.replacen("format_version = 2", "format_version = 1", 1);
        assert_eq!(LearnedModel::from_toml_str(&v1).unwrap(), m);
        // Version 1 knows no robot: the field is refused there, read in version 2.
        let mut with_robot = m.clone();
        with_robot.set_robot(Some("/robots/asimo.toml".into()));
        let text = with_robot.to_toml_string().unwrap();
        assert!(text.contains("robot = \"/robots/asimo.toml\""), "{text}");
        assert_eq!(LearnedModel::from_toml_str(&text).unwrap(), with_robot);
        let old = text.replacen("format_version = 2", "format_version = 1", 1);
        assert!(matches!(
            LearnedModel::from_toml_str(&old),
            Err(ModelFileError::Malformed { message, .. }) if message.contains("robot")
        ));
    }

    #[test]
    fn several_demonstrations_round_trip_and_are_refused_where_one_is_needed() {
        let a = model();
        let mut b = model();
        b.period = 2.0;
        b.provenance.source = "slow".into();
        let mut set = DemonstrationSet::new(
            Provenance {
                source: "two takes".into(),
                created: "test".into(),
            },
            vec![a, b.clone()],
        )
        .unwrap();
        set.set_robot(Some("r.toml".into()));
        let doc = ModelDocument::Several(set);
        let text = doc.to_toml_string().unwrap();
        assert!(text.contains("[[demonstration]]") && text.contains("[[demonstration.primitive]]"));
        let back = ModelDocument::from_toml_str(&text).unwrap();
        // Each demonstration's provenance: its own source, the set's creation.
        let ModelDocument::Several(read) = &back else {
            panic!("{back:?}")
        };
        assert_eq!(read.demonstrations()[1].provenance().source, "slow");
        assert_eq!(read.demonstrations()[1].provenance().created, "test");
        assert_eq!(read.demonstrations()[1].period(), 2.0);
        assert_eq!(back.robot(), Some("r.toml"));
        assert!(matches!(
            LearnedModel::from_toml_str(&text),
            Err(ModelFileError::SeveralDemonstrations { count: 2 })
        ));
        // Inconsistent layouts are refused.
        let both = format!(
            "{}\n{}",
            text,
            model()
                .to_toml_string()
                .unwrap()
                .split("[[primitive]]")
                .nth(1)
                .map(|p| format!("[[primitive]]{p}"))
                .unwrap()
        );
        assert!(ModelDocument::from_toml_str(&both).is_err());
        assert!(DemonstrationSet::new(Provenance::default(), vec![model()]).is_err());
    }
}

//! The project's files on disk: the robot model, learned model files and demonstration CSVs.
//!
//! The core (`dmpwalk-core`) parses text and writes into any `io::Write`; it opens no file. This
//! is where paths are opened, so every read or write error names the file. [`LoadFile`] and
//! [`SaveFile`] keep the familiar calls (`RobotModel::load(path)`, `model.save(path)`) with the
//! trait in scope.
//!
//! ```no_run
//! use dmpwalk_core::robot::RobotModel;
//! use dmpwalk_runtime::files::LoadFile;
//! let robot = RobotModel::load("configs/robot.toml").unwrap();
//! println!("{}: {:.1} kg", robot.name, robot.total_mass());
//! ```

use std::fs::File;
use std::path::Path;

use dmpwalk_core::dmp::{LearnedModel, ModelDocument, ModelFileError};
use dmpwalk_core::gait::demo_csv::{
    read_demo, read_demo_filled, write_demo, DemoFileError, DemoRequirements, Demonstration,
    FillPolicy, FilledGap,
};
use dmpwalk_core::robot::{RobotModel, RobotModelError};

/// A type read and validated from a file.
pub trait LoadFile: Sized {
    /// Why the file was refused (it names the file).
    type Error;
    /// Reads and validates the file at `path`.
    fn load(path: impl AsRef<Path>) -> Result<Self, Self::Error>;
}

/// A type written to a file.
pub trait SaveFile {
    /// Why writing failed (it names the file).
    type Error;
    /// Writes `self` to `path`, replacing it.
    fn save(&self, path: impl AsRef<Path>) -> Result<(), Self::Error>;
}

impl LoadFile for RobotModel {
    type Error = RobotModelError;

    fn load(path: impl AsRef<Path>) -> Result<Self, RobotModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| RobotModelError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }
}

impl LoadFile for LearnedModel {
    type Error = ModelFileError;

    fn load(path: impl AsRef<Path>) -> Result<Self, ModelFileError> {
        Self::from_toml_str(&read_model_text(path.as_ref())?)
    }
}

impl SaveFile for LearnedModel {
    type Error = ModelFileError;

    fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelFileError> {
        let path = path.as_ref();
        let text = self.to_toml_string()?;
        std::fs::write(path, text).map_err(|source| ModelFileError::Io {
            path: path.to_owned(),
            source,
        })
    }
}

/// The model file's text, its read error naming the file.
fn read_model_text(path: &Path) -> Result<String, ModelFileError> {
    std::fs::read_to_string(path).map_err(|source| ModelFileError::Io {
        path: path.to_owned(),
        source,
    })
}

impl LoadFile for ModelDocument {
    type Error = ModelFileError;

    fn load(path: impl AsRef<Path>) -> Result<Self, ModelFileError> {
        Self::from_toml_str(&read_model_text(path.as_ref())?)
    }
}

impl SaveFile for ModelDocument {
    type Error = ModelFileError;

    fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelFileError> {
        let path = path.as_ref();
        let text = self.to_toml_string()?;
        std::fs::write(path, text).map_err(|source| ModelFileError::Io {
            path: path.to_owned(),
            source,
        })
    }
}

/// Writes a demonstration to a CSV file, replacing it.
pub fn write_demo_file(path: impl AsRef<Path>, demo: &Demonstration) -> Result<(), DemoFileError> {
    let path = path.as_ref();
    let io_error = |error| DemoFileError::Io {
        path: path.to_path_buf(),
        error,
    };
    let file = File::create(path).map_err(io_error)?;
    write_demo(file, demo).map_err(io_error)
}

/// Reads a demonstration from a CSV file, bridging missing foot values under `fill` (see
/// [`read_demo_filled`]); returns the runs bridged.
pub fn read_demo_file_filled(
    path: impl AsRef<Path>,
    requirements: &DemoRequirements,
    fill: Option<FillPolicy>,
) -> Result<(Demonstration, Vec<FilledGap>), DemoFileError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|error| DemoFileError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    read_demo_filled(file, requirements, fill).map_err(|error| DemoFileError::Format {
        path: path.to_path_buf(),
        error,
    })
}

/// Reads a demonstration from a CSV file (see [`read_demo`]).
pub fn read_demo_file(
    path: impl AsRef<Path>,
    requirements: &DemoRequirements,
) -> Result<Demonstration, DemoFileError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|error| DemoFileError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    read_demo(file, requirements).map_err(|error| DemoFileError::Format {
        path: path.to_path_buf(),
        error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use dmpwalk_core::dmp::{DmpParams, LearnedPrimitive, Provenance};
    use dmpwalk_core::gait::demo_csv::PeriodClaim;
    use dmpwalk_core::gait::pattern::{GaitParameters, ReferencePattern};

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("dmpwalk-files-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn committed_robot_loads_and_a_missing_file_is_named() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robot.toml");
        let robot = RobotModel::load(&path).expect("committed robot.toml is valid");
        assert_eq!(robot.name, "dmpwalk-biped");
        let err = RobotModel::load("/nonexistent/robot.toml").unwrap_err();
        assert!(matches!(err, RobotModelError::Read { .. }));
        assert!(err.to_string().contains("/nonexistent/robot.toml"));
    }

    #[test]
    fn a_model_file_round_trips_exactly() {
        let prim = |name: &str, offset: f64| LearnedPrimitive {
            name: name.to_owned(),
            goal: -0.56,
            amplitude: 0.02,
            phase_offset: offset,
            weights: vec![0.1, -0.2, 1.0 / 3.0, 1e-17, -4.5e3],
        };
        let m = LearnedModel::new(
            DmpParams::with_basis_count(5),
            1.4,
            Provenance {
                source: "synthetic gait".into(),
                created: "test".into(),
            },
            vec![prim("left_z", 0.0), prim("right_z", std::f64::consts::PI)],
        )
        .unwrap();
        let dir = scratch("model");
        let path = dir.join("model.toml");
        m.save(&path).unwrap();
        assert_eq!(LearnedModel::load(&path).unwrap(), m);
        assert!(matches!(
            LearnedModel::load(Path::new("/nonexistent/dmpwalk/model.toml")),
            Err(ModelFileError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn demo_files_round_trip_through_the_file_system() {
        let dir = std::env::temp_dir().join(format!("dmpwalk-gait-demo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("demo.csv");
        let demo = ReferencePattern::new(GaitParameters::PROTOTYPE)
            .unwrap()
            .sample(100.0, 2)
            .unwrap();
        write_demo_file(&path, &demo).unwrap();
        let requirements = DemoRequirements {
            period: PeriodClaim::AtLeast { period: 1.4 },
            ..DemoRequirements::default()
        };
        assert_eq!(read_demo_file(&path, &requirements).unwrap(), demo);
        let missing = dir.join("absent.csv");
        let error = read_demo_file(&missing, &requirements).unwrap_err();
        assert!(matches!(&error, DemoFileError::Io { path, .. } if *path == missing));
        assert!(error.to_string().contains("absent.csv"));
        std::fs::write(&path, "t,left_x\n0,1\n").unwrap();
        let error = read_demo_file(&path, &requirements).unwrap_err();
        assert!(matches!(error, DemoFileError::Format { .. }));
        assert!(error
            .to_string()
            .contains("demo.csv: line 1: missing column(s) left_y"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

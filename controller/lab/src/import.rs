//! `dmpwalk robot import`: a robot file from the user's own MJCF model and joint map.
//!
//! Runs the sim host's importer (`python -m sim_host.simulation.importer --mjcf FILE --map
//! MAP.toml`, with the controller config's `[sim] python`), which compiles the model with MuJoCo
//! and prints the record of [`dmpwalk_core::import`]; turns the record into a robot file
//! ([`dmpwalk_core::import::robot_file`], which checks the chains), writes it, loads it back as
//! the controller will, and, when the importer was asked for FK samples, compares the
//! controller's forward kinematics of the imported chain with MuJoCo's at each sample.
//!
//! ```no_run
//! use std::path::Path;
//! let done = dmpwalk_lab::import::import(
//!     Path::new(".venv/bin/python"),
//!     Path::new("robots/mini/mini.xml"),
//!     Path::new("robots/mini/map.toml"),
//!     Path::new("robots/mini/robot.toml"),
//!     Some((200, 1)),
//! )?;
//! println!("FK vs MuJoCo: {:?} m", done.fk_error);
//! # Ok::<(), dmpwalk_lab::import::RobotImportError>(())
//! ```

use std::path::{Component, Path, PathBuf};
use std::process::Command;

use dmpwalk_core::ik::LegKinematics;
use dmpwalk_core::import::{robot_file, ImportError, RobotFile, RobotImport};
use dmpwalk_core::leg::Leg;
use dmpwalk_core::robot::{RobotModel, RobotModelError};

/// The importer's exit status for a model or map it refuses (its one stderr line says why).
pub const EXIT_REFUSED: i32 = 2;

/// Why an import failed.
#[derive(Debug, thiserror::Error)]
pub enum RobotImportError {
    /// A model or map file that does not exist.
    #[error("{what} {}: {source}", path.display())]
    Input {
        /// `"MJCF"` or `"map"`.
        what: &'static str,
        /// The path as given.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The importer could not be started.
    #[error(
        "cannot run {} -m sim_host.simulation.importer: {source} (the controller config's [sim] \
         python; `make venv` makes it)",
        python.display()
    )]
    Start {
        /// The interpreter.
        python: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The importer refused the model or map (exit status 2) or failed.
    #[error("the importer refused {}: {message}", mjcf.display())]
    Refused {
        /// The model.
        mjcf: PathBuf,
        /// Its stderr (the reason), or the exit status.
        message: String,
    },
    /// The importer's output is not the record this dmpwalk reads.
    #[error("the importer's output is not a robot_import record: {0}")]
    Record(String),
    /// The record's robot does not fit the controller.
    #[error("{}: {source}", mjcf.display())]
    Import {
        /// The model.
        mjcf: PathBuf,
        /// What is wrong.
        source: Box<ImportError>,
    },
    /// The robot file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The robot file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The written file does not load (a bug here, not in the model).
    #[error("the written robot file does not load: {0}")]
    Reload(#[from] RobotModelError),
}

/// What an import made.
#[derive(Debug, Clone)]
pub struct Imported {
    /// The importer's record.
    pub record: RobotImport,
    /// The robot file (text, offsets, notes).
    pub file: RobotFile,
    /// The robot as the controller loads it.
    pub model: RobotModel,
    /// With FK samples: the largest distance between the controller's foot reference point and
    /// MuJoCo's (m), and the largest rotation-matrix entry difference.
    pub fk_error: Option<(f64, f64)>,
}

/// `to` relative to the directory `from` (both absolute).
fn relative(to: &Path, from: &Path) -> PathBuf {
    let a: Vec<Component> = to.components().collect();
    let b: Vec<Component> = from.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut rel = PathBuf::new();
    for _ in common..b.len() {
        rel.push("..");
    }
    for c in &a[common..] {
        rel.push(c.as_os_str());
    }
    rel
}

/// Runs the importer and returns its record.
pub fn run_importer(
    python: &Path,
    mjcf: &Path,
    map: &Path,
    fk_samples: Option<(usize, u64)>,
) -> Result<RobotImport, RobotImportError> {
    let mut cmd = Command::new(python);
    cmd.args(["-m", "sim_host.simulation.importer", "--mjcf"])
        .arg(mjcf)
        .arg("--map")
        .arg(map);
    if let Some((n, seed)) = fk_samples {
        cmd.args(["--fk-samples", &n.to_string(), "--seed", &seed.to_string()]);
    }
    let out = cmd.output().map_err(|source| RobotImportError::Start {
        python: python.to_path_buf(),
        source,
    })?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let message = match (out.status.code(), stderr.trim().lines().last()) {
            (Some(EXIT_REFUSED), Some(line)) => line.to_string(),
            (code, _) => format!("exit status {code:?}; stderr: {}", stderr.trim()),
        };
        return Err(RobotImportError::Refused {
            mjcf: mjcf.to_path_buf(),
            message,
        });
    }
    serde_json::from_slice(&out.stdout).map_err(|e| RobotImportError::Record(e.to_string()))
}

/// The controller's FK against the record's MuJoCo samples: (position m, rotation entry) maxima.
pub fn fk_error(record: &RobotImport, model: &RobotModel) -> Result<(f64, f64), RobotImportError> {
    let kin = LegKinematics::new(model);
    let Some(chain) = &model.chain else {
        return Err(RobotImportError::Record("the robot has no chain".into()));
    };
    let (mut pos, mut rot): (f64, f64) = (0.0, 0.0);
    for s in &record.fk_samples {
        let side = match s.leg.as_str() {
            "left" => Leg::Left,
            "right" => Leg::Right,
            other => {
                return Err(RobotImportError::Record(format!(
                    "fk_samples leg \"{other}\"; expected \"left\" or \"right\""
                )))
            }
        };
        let q: [f64; 6] = core::array::from_fn(|k| chain[side].joints[k].sign * s.q[k]);
        let pose = kin.fk(side, &q);
        let d = (0..3)
            .map(|i| (pose.sole[i] - s.reference[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        pos = pos.max(d);
        for i in 0..3 {
            for j in 0..3 {
                rot = rot.max((pose.rotation[i][j] - s.rotation[i][j]).abs());
            }
        }
    }
    Ok((pos, rot))
}

/// Imports `mjcf` with `map` into the robot file `out` (see the module doc).
pub fn import(
    python: &Path,
    mjcf: &Path,
    map: &Path,
    out: &Path,
    fk_samples: Option<(usize, u64)>,
) -> Result<Imported, RobotImportError> {
    let canonical = |what: &'static str, p: &Path| {
        p.canonicalize().map_err(|source| RobotImportError::Input {
            what,
            path: p.to_path_buf(),
            source,
        })
    };
    let mjcf_abs = canonical("MJCF", mjcf)?;
    let map_abs = canonical("map", map)?;
    let out_dir = match out.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let out_dir = out_dir
        .canonicalize()
        .map_err(|source| RobotImportError::Write {
            path: out.to_path_buf(),
            source,
        })?;
    let record = run_importer(python, &mjcf_abs, &map_abs, fk_samples)?;
    let rel = |p: &Path| relative(p, &out_dir).to_string_lossy().into_owned();
    let file = robot_file(&record, &rel(&mjcf_abs), &rel(&map_abs)).map_err(|source| {
        RobotImportError::Import {
            mjcf: mjcf.to_path_buf(),
            source: Box::new(source),
        }
    })?;
    std::fs::write(out, &file.text).map_err(|source| RobotImportError::Write {
        path: out.to_path_buf(),
        source,
    })?;
    let model = RobotModel::from_toml_str(&file.text, out)?;
    let fk_error = if record.fk_samples.is_empty() {
        None
    } else {
        Some(fk_error(&record, &model)?)
    };
    Ok(Imported {
        record,
        file,
        model,
        fk_error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_climb_out_of_the_robot_files_directory() {
        let r = |a: &str, b: &str| relative(Path::new(a), Path::new(b));
        assert_eq!(
            r("/w/robots/mini/mini.xml", "/w/robots/mini"),
            Path::new("mini.xml")
        );
        assert_eq!(
            r("/w/robots/mini/mini.xml", "/w/out"),
            Path::new("../robots/mini/mini.xml")
        );
        assert_eq!(r("/a/b.xml", "/"), Path::new("a/b.xml"));
    }

    #[test]
    fn a_missing_python_or_model_is_named() {
        let e = import(
            Path::new("/nonexistent/python"),
            Path::new(env!("CARGO_MANIFEST_DIR")),
            Path::new(env!("CARGO_MANIFEST_DIR")),
            Path::new("/tmp/robot.toml"),
            None,
        )
        .unwrap_err();
        assert!(e.to_string().contains("/nonexistent/python"), "{e}");
        let e = import(
            Path::new("python3"),
            Path::new("/nonexistent/mini.xml"),
            Path::new("/nonexistent/map.toml"),
            Path::new("/tmp/robot.toml"),
            None,
        )
        .unwrap_err();
        assert!(e.to_string().contains("MJCF /nonexistent/mini.xml"), "{e}");
    }
}

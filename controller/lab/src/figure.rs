//! The figure scripts' interface: one JSON spec file per figure, drawn by the sim host's
//! Python environment (`python -m sim_host.figures --spec FILE`).
//!
//! The experiments describe a figure as a [`Spec`] (a kind and its typed fields: paths, times,
//! captions), [`draw`] writes it beside the PNG as `<name>.spec.json` and runs the script, which
//! validates the file (`sim_host/src/sim_host/figures/spec.py`: an unknown, missing or mistyped
//! field is an error naming the file and the field) and draws it. No value is joined into a
//! string argument, so a path or a caption may hold any character. The interpreter is the one
//! way the project finds its Python environment: a controller config's `[sim] python`
//! ([`dmpwalk_runtime::config::SimConfig::python`]).

use std::path::{Path, PathBuf};
use std::process::Command;

use serde::Serialize;

/// The spec format written here and read by `sim_host.figures.spec` (`FORMAT` there).
pub const FORMAT: u32 = 1;

/// What to draw: the kind and its fields, as `sim_host.figures.spec` reads them.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Figure {
    /// A demonstration against a DMP rollout over one period (the paper's Fig. 1 and 2).
    Feet {
        demo: PathBuf,
        traj: PathBuf,
        /// One period of this length (s); all of both trajectories if `None`.
        #[serde(skip_serializing_if = "Option::is_none")]
        period: Option<f64>,
    },
    /// Generalisation errors over the step length × speed grid (the paper's Fig. 3).
    Fig3 {
        errors: PathBuf,
        /// The errors CSV's column drawn as circle radii (m).
        column: String,
        /// Circle radius = error × this.
        scale: f64,
        base_step: f64,
        base_speed: f64,
        title: String,
    },
    /// Success against the size of the disturbance, feedback off and on.
    Robustness { table: PathBuf },
    /// Snapshots of recorded runs side by side, one row per run (the paper's Fig. 4), rendered
    /// offscreen by MuJoCo (`MUJOCO_GL=egl` unless set).
    Strip {
        width: u32,
        height: u32,
        /// A camera of the model, or `"above"` (the side view from slightly above).
        camera: String,
        rows: Vec<StripRow>,
    },
}

/// One row of a [`Figure::Strip`]: a telemetry-like CSV replayed in a sim config's model.
#[derive(Debug, Clone, Serialize)]
pub struct StripRow {
    pub label: String,
    pub telemetry: PathBuf,
    pub sim_config: PathBuf,
    pub snapshots: Vec<Snapshot>,
}

/// One picture of a strip row: the pose at `time` (s of the run's clock), with its caption.
#[derive(Debug, Clone, Serialize)]
pub struct Snapshot {
    pub time: f64,
    pub caption: String,
}

#[derive(Serialize)]
struct SpecFile<'a> {
    format: u32,
    out: &'a Path,
    #[serde(flatten)]
    figure: &'a Figure,
}

impl Figure {
    /// Every file path made absolute against the working directory: the spec file's reader
    /// takes relative paths as relative to the spec's own directory, and the callers' paths
    /// (e.g. `--out target/x`) are relative to the working directory.
    fn absolute(&self) -> Result<Figure, String> {
        let abs = |p: &Path| {
            std::path::absolute(p).map_err(|e| format!("cannot make {} absolute: {e}", p.display()))
        };
        let mut f = self.clone();
        match &mut f {
            Figure::Feet { demo, traj, .. } => {
                *demo = abs(demo)?;
                *traj = abs(traj)?;
            }
            Figure::Fig3 { errors, .. } => *errors = abs(errors)?,
            Figure::Robustness { table } => *table = abs(table)?,
            Figure::Strip { rows, .. } => {
                for row in rows {
                    row.telemetry = abs(&row.telemetry)?;
                    row.sim_config = abs(&row.sim_config)?;
                }
            }
        }
        Ok(f)
    }
}

/// The spec file [`draw`] writes for `out`: `fig4.png` → `fig4.spec.json`.
pub fn spec_path(out: &Path) -> PathBuf {
    out.with_extension("spec.json")
}

/// The spec file's text for `figure` drawn into `out`.
pub fn spec_json(figure: &Figure, out: &Path) -> String {
    let file = SpecFile {
        format: FORMAT,
        out,
        figure,
    };
    // Every field is a path, a string or a finite number: serialising cannot fail.
    serde_json::to_string_pretty(&file).expect("a figure spec serialises") + "\n"
}

/// Writes the spec beside `out`, runs `python -m sim_host.figures --spec` and checks that `out`
/// is a PNG afterwards. The error says what failed (the message of the caller's own error).
pub fn draw(python: &Path, figure: &Figure, out: &Path) -> Result<(), String> {
    if let Figure::Strip { rows, .. } = figure {
        for (r, row) in rows.iter().enumerate() {
            if let Some(s) = row.snapshots.iter().position(|s| !s.time.is_finite()) {
                return Err(format!("rows[{r}].snapshots[{s}].time is not finite"));
            }
        }
    }
    let spec = spec_path(out);
    let out_abs = std::path::absolute(out)
        .map_err(|e| format!("cannot make {} absolute: {e}", out.display()))?;
    std::fs::write(&spec, spec_json(&figure.absolute()?, &out_abs))
        .map_err(|e| format!("cannot write {}: {e}", spec.display()))?;
    let mut cmd = Command::new(python);
    cmd.args(["-m", "sim_host.figures", "--spec"])
        .arg(&spec)
        .env("MPLBACKEND", "Agg");
    if std::env::var_os("MUJOCO_GL").is_none() {
        cmd.env("MUJOCO_GL", "egl");
    }
    let status = cmd.status().map_err(|e| {
        format!(
            "cannot run {}: {e} (the controller config's [sim] python; `make venv` makes it)",
            python.display()
        )
    })?;
    if !status.success() {
        return Err(format!(
            "the figure script failed on {} ({status})",
            spec.display()
        ));
    }
    let bytes = std::fs::read(out).map_err(|e| format!("{}: {e}", out.display()))?;
    if !bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        return Err("the output is not a PNG".into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spec_is_tagged_json_with_the_format_and_the_output() {
        let fig = Figure::Strip {
            width: 64,
            height: 48,
            camera: "above".into(),
            rows: vec![StripRow {
                label: "on: a:b|c".into(),
                telemetry: "run:1/telemetry.csv".into(),
                sim_config: "sim.toml".into(),
                snapshots: vec![Snapshot {
                    time: 1.5,
                    caption: "step +2 cm, t = 1.5 s".into(),
                }],
            }],
        };
        let v: serde_json::Value =
            serde_json::from_str(&spec_json(&fig, Path::new("out/fig4.png"))).unwrap();
        assert_eq!(v["format"], FORMAT);
        assert_eq!(v["kind"], "strip");
        assert_eq!(v["out"], "out/fig4.png");
        // Characters a joined argument could not carry go through as they are.
        assert_eq!(v["rows"][0]["label"], "on: a:b|c");
        assert_eq!(v["rows"][0]["telemetry"], "run:1/telemetry.csv");
        assert_eq!(v["rows"][0]["snapshots"][0]["time"], 1.5);
        let feet = Figure::Feet {
            demo: "d.csv".into(),
            traj: "t.csv".into(),
            period: None,
        };
        let v: serde_json::Value =
            serde_json::from_str(&spec_json(&feet, Path::new("f.png"))).unwrap();
        assert_eq!(v["kind"], "feet");
        assert!(v.get("period").is_none(), "{v}");
        assert_eq!(
            spec_path(Path::new("a/fig4.png")),
            Path::new("a/fig4.spec.json")
        );
    }

    #[test]
    fn a_non_finite_snapshot_time_is_refused_before_python_runs() {
        let fig = Figure::Strip {
            width: 64,
            height: 48,
            camera: "above".into(),
            rows: vec![StripRow {
                label: "x".into(),
                telemetry: "t.csv".into(),
                sim_config: "s.toml".into(),
                snapshots: vec![
                    Snapshot {
                        time: 0.0,
                        caption: String::new(),
                    },
                    Snapshot {
                        time: f64::NAN,
                        caption: String::new(),
                    },
                ],
            }],
        };
        let e = draw(Path::new("/nonexistent/python"), &fig, Path::new("f.png")).unwrap_err();
        assert_eq!(e, "rows[0].snapshots[1].time is not finite");
    }
}

//! `dmpwalk robustness`: a seeded Monte Carlo over terrain and disturbances (issue 15.3), each
//! trial a lockstep HIL run through the trial runner ([`crate::sweep`]), every draw walked by two
//! controller configs: balance feedback off and on.
//!
//! # Protocol (`configs/robustness.toml`)
//! For each category in the config, `trials` draws; each draw is one terrain or disturbance the
//! controller is never told about, walked once with the `off` and once with the `on` controller
//! (paired: both see the same draw). Every range is [lo, hi], uniform; every edge (a level
//! change, the first stair, a ramp's foot, a rough patch's start) is uniform over one stride
//! (2 × the gait's step length) from its `edge_from`, so every placement relative to the
//! footfalls is equally likely. The categories, rendered into the sim host's fields:
//! - `level`: one change of ground level (`[[terrain.steps]]`), height in `height`;
//! - `stairs`: `count` steps of one `rise` and `run` up, a `landing`, as many down
//!   (`[[terrain.stairs]]`);
//! - `ramp`: one slope of `slope` degrees over `length` (`[[terrain.ramps]]`);
//! - `rough`: a patch of random blocks of `amplitude` and `cell`, seeded by the trial's seed
//!   (`[[terrain.rough]]`);
//! - `push`: an impulse on the pelvis (`[[pushes]]`) of `impulse` N·s in `direction`, at a
//!   `fraction` of a gait cycle after the first left touchdown past `after` s;
//! - `friction`: flat ground of sliding friction `mu` (`[physics] friction`);
//! - `payload`: a `mass` on the torso at `offset_x`, `offset_z` (`[payload]`).
//!
//! A trial **succeeds** when the pelvis gets `walk_past` metres beyond the disturbance's far end
//! (push, friction, payload: `flat_distance` from the start), not fallen and still walking.
//!
//! # Draws
//! One ChaCha8 stream per category (stream = the category's index, seed = `--seed`), draws in
//! trial order: the same seed gives the same rows, and more trials extend the same sequence.
//!
//! # Outputs
//! `results.csv` (the runner's), `trials.csv` (one row per trial: category, controller, draw,
//! every sampled parameter, success, fell, distance, max tilt, digest), `summary.md` (success
//! per category with 95 % Wilson intervals, off beside on), `figure.csv` and `robustness.png`
//! (success against the size of the disturbance, binned, off and on), all from the results file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use serde::Deserialize;

use crate::trial::{Analysis, Status, TelemetryWanted, TrialRecord, TrialSpec};
use dmpwalk_runtime::config::Config;

/// z of a two-sided 95 % normal interval.
const Z95: f64 = 1.959_963_984_540_054;

/// Why the experiment failed.
#[derive(Debug, thiserror::Error)]
pub enum RobustnessError {
    /// The protocol config is bad (nothing was started).
    #[error("{file}: `{field}` {message}")]
    Config {
        /// The file.
        file: PathBuf,
        /// The field.
        field: String,
        /// What is wrong, with the allowed range.
        message: String,
    },
    /// A controller config it names is bad.
    #[error(transparent)]
    Controller(#[from] dmpwalk_runtime::config::ConfigError),
    /// The sweep failed.
    #[error(transparent)]
    Sweep(#[from] crate::sweep::SweepError),
    /// Writing failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A `trials.csv` given to `--report` is not this protocol's.
    #[error("{path}: {message}")]
    Trials {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line.
        message: String,
    },
    /// The figure could not be drawn.
    #[error("drawing {out}: {message}")]
    Figure {
        /// The figure.
        out: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// `configs/robustness.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustnessConfig {
    /// Draws per category (each walked off and on); `--trials` replaces it.
    pub trials: u32,
    /// The draws' seed; `--seed` replaces it.
    pub seed: u64,
    /// Simulated seconds per trial.
    pub duration: f64,
    /// Success: the pelvis this far beyond the disturbance's far end (m).
    pub walk_past: f64,
    /// Success on a category without an edge (friction): the pelvis this far from the start (m).
    pub flat_distance: f64,
    /// Bins of the figure's disturbance axis per category.
    pub figure_bins: u32,
    /// The two controller configs (relative to this file).
    pub controllers: Controllers,
    /// One change of ground level.
    pub level: Option<Level>,
    /// Stairs up and down.
    pub stairs: Option<Stairs>,
    /// A ramp.
    pub ramp: Option<Ramp>,
    /// A patch of rough ground.
    pub rough: Option<Rough>,
    /// A push on the pelvis at a random phase.
    pub push: Option<Push>,
    /// Ground friction.
    pub friction: Option<Friction>,
    /// A payload on the torso.
    pub payload: Option<Payload>,
}

/// `[controllers]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Controllers {
    /// Balance feedback off (the paper's open-loop walk).
    pub off: PathBuf,
    /// Balance feedback on.
    pub on: PathBuf,
    /// A table merged into both controller configs (as a trial's overrides), e.g. the walk's
    /// clearance.
    #[serde(default)]
    pub overrides: toml::Table,
}

/// `[level]`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Level {
    /// Where the stride over which the edge is placed starts (m from the start).
    pub edge_from: f64,
    /// Height range [lo, hi] (m; < 0 a drop).
    pub height: [f64; 2],
}

/// `[stairs]`: the sim host's `[[terrain.stairs]]` with a landing (up, across, down).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stairs {
    /// Where the stride over which the first edge is placed starts (m).
    pub edge_from: f64,
    /// Steps up (and as many down), range [lo, hi].
    pub count: [u32; 2],
    /// Rise of every step (m), range (a draw of 0 is flat ground).
    pub rise: [f64; 2],
    /// Tread: the distance between edges (m), range.
    pub run: [f64; 2],
    /// Flat top between the last step up and the first down (m).
    pub landing: f64,
}

/// `[ramp]`: one of the sim host's `[[terrain.ramps]]`; the ground keeps its new level after.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ramp {
    /// Where the stride over which the ramp's foot is placed starts (m).
    pub edge_from: f64,
    /// Length along x (m), range.
    pub length: [f64; 2],
    /// Slope (deg; + up), range (a draw of 0 is flat ground).
    pub slope: [f64; 2],
}

/// `[rough]`: one of the sim host's `[[terrain.rough]]` patches, seeded by the trial's seed.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rough {
    /// Where the stride over which the patch's start is placed starts (m).
    pub edge_from: f64,
    /// Length along x (m).
    pub length: f64,
    /// Amplitude (m, largest deviation of a block's top), range; > 0.
    pub amplitude: [f64; 2],
    /// Largest block side (m), range.
    pub cell: [f64; 2],
}

/// `[push]`: one of the sim host's `[[pushes]]`, timed by the gait phase.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// Impulse (N·s), range; > 0.
    pub impulse: [f64; 2],
    /// Horizontal direction (deg: 0 forward, 90 left), range.
    pub direction: [f64; 2],
    /// The phase: fraction of a gait cycle after the left foot's touchdown, range in [0, 1).
    pub fraction: [f64; 2],
    /// The push comes at the first left touchdown after this sim time (s), plus the fraction.
    pub after: f64,
    /// Window the force acts over (s).
    pub window: f64,
}

/// `[payload]`: the sim host's `[payload]` on the torso.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Payload {
    /// Mass (kg), range; > 0.
    pub mass: [f64; 2],
    /// Forward offset of its centre in the torso frame (m), range.
    pub offset_x: [f64; 2],
    /// Height of its centre in the torso frame (m).
    pub offset_z: f64,
}

/// `[friction]`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Friction {
    /// Sliding friction range [lo, hi] (the sim host accepts 0.05 to 5).
    pub mu: [f64; 2],
}

/// A category of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Category {
    /// `[level]`.
    Level,
    /// `[stairs]`.
    Stairs,
    /// `[ramp]`.
    Ramp,
    /// `[rough]`.
    Rough,
    /// `[push]`.
    Push,
    /// `[friction]`.
    Friction,
    /// `[payload]`.
    Payload,
}

impl Category {
    /// Every category, in run order; the index is its random stream.
    pub const ALL: [Category; 7] = [
        Category::Level,
        Category::Stairs,
        Category::Ramp,
        Category::Rough,
        Category::Push,
        Category::Friction,
        Category::Payload,
    ];

    /// The config section's name.
    pub fn name(self) -> &'static str {
        match self {
            Category::Level => "level",
            Category::Stairs => "stairs",
            Category::Ramp => "ramp",
            Category::Rough => "rough",
            Category::Push => "push",
            Category::Friction => "friction",
            Category::Payload => "payload",
        }
    }

    fn stream(self) -> u64 {
        Category::ALL.iter().position(|&c| c == self).unwrap_or(0) as u64
    }

    /// The sampled parameter the figure bins success by, and its axis label.
    pub fn size(self) -> (&'static str, &'static str) {
        match self {
            Category::Level => ("height_m", "level change (m)"),
            Category::Stairs => ("rise_m", "stair rise (m)"),
            Category::Ramp => ("slope_deg", "ramp slope (deg)"),
            Category::Rough => ("amplitude_m", "rough amplitude (m)"),
            Category::Push => ("impulse_ns", "push impulse (N·s)"),
            Category::Friction => ("mu", "friction coefficient"),
            Category::Payload => ("mass_kg", "payload (kg)"),
        }
    }

    fn from_name(name: &str) -> Option<Self> {
        Category::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// Range checks naming the file and field.
struct Check<'a> {
    file: &'a Path,
}

impl Check<'_> {
    fn err(&self, field: &str, message: String) -> RobustnessError {
        RobustnessError::Config {
            file: self.file.to_path_buf(),
            field: field.to_string(),
            message,
        }
    }

    fn value(
        &self,
        field: &str,
        v: f64,
        lo: f64,
        hi: f64,
        unit: &str,
    ) -> Result<(), RobustnessError> {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.err(
                field,
                format!("= {v} is out of range (allowed: {lo} to {hi}{unit})"),
            ))
        }
    }

    fn range(
        &self,
        field: &str,
        r: [f64; 2],
        lo: f64,
        hi: f64,
        unit: &str,
    ) -> Result<(), RobustnessError> {
        self.value(&format!("{field}[0]"), r[0], lo, hi, unit)?;
        self.value(&format!("{field}[1]"), r[1], lo, hi, unit)?;
        if r[0] > r[1] {
            return Err(self.err(
                field,
                format!("= {r:?}: the lower bound is above the upper"),
            ));
        }
        Ok(())
    }
}

/// The sim host's rough-ground seed is in [0, 2⁶³ − 1].
const ROUGH_SEED_MASK: u64 = (1 << 63) - 1;

/// Most draws per category (10⁵: a protocol of 10⁴ episodes per category fits).
const MAX_TRIALS: u32 = 100_000;

impl RobustnessConfig {
    /// Reads and checks the protocol; paths are resolved against its directory. `trials` and
    /// `seed` replace the file's.
    pub fn load(
        file: &Path,
        trials: Option<i64>,
        seed: Option<u64>,
    ) -> Result<Self, RobustnessError> {
        let c = Check { file };
        let text = std::fs::read_to_string(file)
            .map_err(|e| c.err("(file)", format!("cannot be read: {e}")))?;
        let mut cfg: RobustnessConfig = toml::from_str(&text).map_err(|e| {
            let message = e.to_string().trim_end().to_string();
            c.err("(parse)", message)
        })?;
        if let Some(n) = trials {
            cfg.trials = u32::try_from(n)
                .ok()
                .filter(|&n| (1..=MAX_TRIALS).contains(&n))
                .ok_or_else(|| {
                    c.err(
                        "--trials",
                        format!("= {n} is out of range (allowed: 1 to {MAX_TRIALS})"),
                    )
                })?;
        }
        if let Some(s) = seed {
            cfg.seed = s;
        }
        c.value("trials", cfg.trials as f64, 1.0, MAX_TRIALS as f64, "")?;
        c.value("duration", cfg.duration, 5.0, 600.0, " s")?;
        c.value("walk_past", cfg.walk_past, 0.1, 20.0, " m")?;
        c.value("flat_distance", cfg.flat_distance, 0.5, 50.0, " m")?;
        c.value("figure_bins", cfg.figure_bins as f64, 1.0, 50.0, "")?;
        if let Some(l) = &cfg.level {
            c.value("level.edge_from", l.edge_from, 0.5, 20.0, " m")?;
            c.range("level.height", l.height, -0.1, 0.1, " m")?;
        }
        if let Some(s) = &cfg.stairs {
            c.value("stairs.edge_from", s.edge_from, 0.5, 20.0, " m")?;
            c.range(
                "stairs.count",
                [s.count[0] as f64, s.count[1] as f64],
                1.0,
                10.0,
                "",
            )?;
            c.range("stairs.rise", s.rise, -0.1, 0.1, " m")?;
            c.range("stairs.run", s.run, 0.1, 2.0, " m")?;
            c.value("stairs.landing", s.landing, 0.1, 10.0, " m")?;
        }
        if let Some(r) = &cfg.ramp {
            c.value("ramp.edge_from", r.edge_from, 0.5, 20.0, " m")?;
            c.range("ramp.length", r.length, 0.1, 10.0, " m")?;
            c.range("ramp.slope", r.slope, -8.0, 8.0, " deg")?;
        }
        if let Some(r) = &cfg.rough {
            c.value("rough.edge_from", r.edge_from, 0.5, 20.0, " m")?;
            c.value("rough.length", r.length, 0.1, 10.0, " m")?;
            c.range("rough.amplitude", r.amplitude, 0.0005, 0.05, " m")?;
            c.range("rough.cell", r.cell, 0.02, 1.0, " m")?;
        }
        if let Some(p) = &cfg.push {
            c.range("push.impulse", p.impulse, 0.1, 200.0, " N·s")?;
            c.range("push.direction", p.direction, -180.0, 180.0, " deg")?;
            c.range("push.fraction", p.fraction, 0.0, 0.999, "")?;
            c.value("push.after", p.after, 0.0, 600.0, " s")?;
            c.value("push.window", p.window, 0.001, 0.5, " s")?;
            if p.after >= cfg.duration {
                return Err(c.err(
                    "push.after",
                    format!(
                        "= {} s is not before the end of a trial ({} s)",
                        p.after, cfg.duration
                    ),
                ));
            }
        }
        if let Some(f) = &cfg.friction {
            c.range("friction.mu", f.mu, 0.05, 5.0, "")?;
        }
        if let Some(p) = &cfg.payload {
            c.range("payload.mass", p.mass, 0.01, 50.0, " kg")?;
            c.range("payload.offset_x", p.offset_x, -1.0, 1.0, " m")?;
            c.value("payload.offset_z", p.offset_z, -1.0, 1.0, " m")?;
        }
        if cfg.categories().is_empty() {
            return Err(c.err(
                "(categories)",
                "none given: add [level], [stairs], [ramp], [rough], [push], [friction] or \
                 [payload]"
                    .into(),
            ));
        }
        let base = file.parent().unwrap_or(Path::new("."));
        cfg.controllers.off = base.join(&cfg.controllers.off);
        cfg.controllers.on = base.join(&cfg.controllers.on);
        Ok(cfg)
    }

    /// The categories present, in run order.
    pub fn categories(&self) -> Vec<Category> {
        Category::ALL
            .into_iter()
            .filter(|c| match c {
                Category::Level => self.level.is_some(),
                Category::Stairs => self.stairs.is_some(),
                Category::Ramp => self.ramp.is_some(),
                Category::Rough => self.rough.is_some(),
                Category::Push => self.push.is_some(),
                Category::Friction => self.friction.is_some(),
                Category::Payload => self.payload.is_some(),
            })
            .collect()
    }
}

/// One draw: its sampled parameters, the sim host config they render into and where success
/// is measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Draw {
    /// The category.
    pub category: Category,
    /// Its index within the category.
    pub index: u32,
    /// Every sampled parameter (name → value).
    pub params: BTreeMap<String, f64>,
    /// The sim host's config.
    pub sim_toml: String,
    /// Success: the pelvis gets this far along x (m).
    pub cross_x: f64,
    /// The trial seed (from the stream, for terrain fields that take one).
    pub seed: u64,
}

fn uniform(rng: &mut rand_chacha::ChaCha8Rng, r: [f64; 2]) -> f64 {
    if r[0] == r[1] {
        r[0]
    } else {
        rng.random_range(r[0]..=r[1])
    }
}

/// The draws of the protocol, in run order (per category, per index).
pub fn draws(cfg: &RobustnessConfig, stride: f64) -> Vec<Draw> {
    let mut out = Vec::new();
    for cat in cfg.categories() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(cat.stream());
        for index in 0..cfg.trials {
            let seed: u64 = rng.random();
            let mut params = BTreeMap::new();
            let mut sim = String::from(
                "# Generated by `dmpwalk robustness`: one draw (the controller is not told).\n\
                 robot = \"robot.toml\"  # replaced: the sim host gets the controller's robot\n",
            );
            let cross_x = match cat {
                Category::Level => {
                    let l = cfg.level.expect("a present category");
                    let edge = l.edge_from + rng.random_range(0.0..1.0) * stride;
                    let h = uniform(&mut rng, l.height);
                    params.insert("edge_x_m".into(), edge);
                    params.insert("height_m".into(), h);
                    if h != 0.0 {
                        sim.push_str(&format!("\n[[terrain.steps]]\nx = {edge}\nheight = {h}\n"));
                    }
                    edge + cfg.walk_past
                }
                Category::Stairs => {
                    let s = cfg.stairs.expect("a present category");
                    let edge = s.edge_from + rng.random_range(0.0..1.0) * stride;
                    let count = rng.random_range(s.count[0]..=s.count[1]);
                    let rise = uniform(&mut rng, s.rise);
                    let run = uniform(&mut rng, s.run);
                    params.insert("edge_x_m".into(), edge);
                    params.insert("count".into(), count as f64);
                    params.insert("rise_m".into(), rise);
                    params.insert("run_m".into(), run);
                    if rise != 0.0 {
                        sim.push_str(&format!(
                            "\n[[terrain.stairs]]\nx = {edge}\ncount = {count}\nrise = {rise}\n\
                             run = {run}\nlanding = {}\n",
                            s.landing
                        ));
                    }
                    // Up, across the landing, down: the last edge.
                    let n = (count - 1) as f64;
                    edge + n * run + s.landing + n * run + cfg.walk_past
                }
                Category::Ramp => {
                    let r = cfg.ramp.expect("a present category");
                    let x = r.edge_from + rng.random_range(0.0..1.0) * stride;
                    let length = uniform(&mut rng, r.length);
                    let slope = uniform(&mut rng, r.slope);
                    params.insert("edge_x_m".into(), x);
                    params.insert("length_m".into(), length);
                    params.insert("slope_deg".into(), slope);
                    if slope != 0.0 {
                        sim.push_str(&format!(
                            "\n[[terrain.ramps]]\nx = {x}\nlength = {length}\nslope = {slope}\n"
                        ));
                    }
                    x + length + cfg.walk_past
                }
                Category::Rough => {
                    let r = cfg.rough.expect("a present category");
                    let x = r.edge_from + rng.random_range(0.0..1.0) * stride;
                    let amplitude = uniform(&mut rng, r.amplitude);
                    let cell = uniform(&mut rng, r.cell);
                    params.insert("edge_x_m".into(), x);
                    params.insert("amplitude_m".into(), amplitude);
                    params.insert("cell_m".into(), cell);
                    sim.push_str(&format!(
                        "\n[[terrain.rough]]\nx = {x}\nlength = {}\namplitude = {amplitude}\n\
                         cell = {cell}\nseed = {}\n",
                        r.length,
                        seed & ROUGH_SEED_MASK
                    ));
                    x + r.length + cfg.walk_past
                }
                Category::Push => {
                    let p = cfg.push.expect("a present category");
                    let impulse = uniform(&mut rng, p.impulse);
                    let direction = uniform(&mut rng, p.direction);
                    let fraction = uniform(&mut rng, p.fraction);
                    params.insert("impulse_ns".into(), impulse);
                    params.insert("direction_deg".into(), direction);
                    params.insert("phase_fraction".into(), fraction);
                    sim.push_str(&format!(
                        "\n[[pushes]]\nimpulse = {impulse}\ndirection = {direction}\n\
                         window = {}\nphase = {{ after = {}, touchdown = 1, fraction = {fraction}, \
                         foot = \"left\" }}\n",
                        p.window, p.after
                    ));
                    cfg.flat_distance
                }
                Category::Friction => {
                    let f = cfg.friction.expect("a present category");
                    let mu = uniform(&mut rng, f.mu);
                    params.insert("mu".into(), mu);
                    sim.push_str(&format!("\n[physics]\nfriction = {mu}\n"));
                    cfg.flat_distance
                }
                Category::Payload => {
                    let p = cfg.payload.expect("a present category");
                    let mass = uniform(&mut rng, p.mass);
                    let ox = uniform(&mut rng, p.offset_x);
                    params.insert("mass_kg".into(), mass);
                    params.insert("offset_x_m".into(), ox);
                    sim.push_str(&format!(
                        "\n[payload]\nmass = {mass}\noffset = [{ox}, 0.0, {}]\n",
                        p.offset_z
                    ));
                    cfg.flat_distance
                }
            };
            out.push(Draw {
                category: cat,
                index,
                params,
                sim_toml: sim,
                cross_x,
                seed,
            });
        }
    }
    out
}

/// The two settings.
pub const SETTINGS: [&str; 2] = ["off", "on"];

/// A loaded controller config: where it came from, its text, the validated config.
struct Controller {
    text: String,
    config: Config,
}

fn load_controller(file: &Path) -> Result<Controller, RobustnessError> {
    let text = std::fs::read_to_string(file).map_err(|source| {
        dmpwalk_runtime::config::ConfigError::Read {
            file: file.to_path_buf(),
            source,
        }
    })?;
    let config = Config::from_toml_str(&text, file)?;
    Ok(Controller { text, config })
}

/// The specs of the protocol: every draw, off then on.
pub fn specs(cfg: &RobustnessConfig) -> Result<Vec<TrialSpec>, RobustnessError> {
    let overrides = match serde_json::to_value(&cfg.controllers.overrides) {
        Ok(serde_json::Value::Object(m)) => m,
        _ => Default::default(),
    };
    let off = load_controller(&cfg.controllers.off)?;
    let on = load_controller(&cfg.controllers.on)?;
    // Refused here, naming the field, rather than as an error row in every trial.
    for c in [&cfg.controllers.off, &cfg.controllers.on] {
        let probe = TrialSpec {
            version: crate::trial::SPEC_VERSION,
            name: "probe".into(),
            controller: crate::trial::ControllerSpec {
                file: c.clone(),
                toml: std::fs::read_to_string(c).unwrap_or_default(),
                overrides: overrides.clone(),
            },
            sim: crate::trial::SimSpec {
                toml: String::new(),
            },
            duration: cfg.duration,
            seed: 0,
            telemetry: TelemetryWanted::None,
            analysis: Analysis::Walk { cross_x: None },
            params: Default::default(),
            tags: Default::default(),
        };
        probe
            .controller_config(&off.config.sim.config)
            .map_err(|e| RobustnessError::Config {
                file: c.clone(),
                field: "controllers.overrides".into(),
                message: e.to_string(),
            })?;
    }
    let (a, b) = (&off.config.gait.target, &on.config.gait.target);
    if a.step_length != b.step_length || a.speed != b.speed {
        return Err(RobustnessError::Config {
            file: cfg.controllers.on.clone(),
            field: "gait.target".into(),
            message: format!(
                "walks at {} m, {} m/s, the `off` controller at {} m, {} m/s: the two must walk \
                 the same gait for the draws to be comparable",
                b.step_length, b.speed, a.step_length, a.speed
            ),
        });
    }
    // One stride: a left and a right step.
    let stride = 2.0 * a.step_length;
    let mut out = Vec::new();
    for d in draws(cfg, stride) {
        for (setting, c) in SETTINGS.iter().zip([&off, &on]) {
            out.push(TrialSpec {
                version: crate::trial::SPEC_VERSION,
                name: format!("{}-{:05}-{setting}", d.category.name(), d.index),
                controller: crate::trial::ControllerSpec {
                    file: c.config.file.clone(),
                    toml: c.text.clone(),
                    overrides: overrides.clone(),
                },
                sim: crate::trial::SimSpec {
                    toml: d.sim_toml.clone(),
                },
                duration: cfg.duration,
                seed: d.seed,
                telemetry: TelemetryWanted::None,
                analysis: Analysis::Walk {
                    cross_x: Some(d.cross_x),
                },
                params: d.params.clone(),
                tags: [
                    ("category".to_string(), d.category.name().to_string()),
                    ("feedback".to_string(), setting.to_string()),
                    ("draw".to_string(), format!("{:05}", d.index)),
                ]
                .into(),
            });
        }
    }
    Ok(out)
}

/// The 95 % Wilson score interval of `k` successes in `n` trials.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = Z95 * Z95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// A success count.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rate {
    /// Trials that ran.
    pub n: usize,
    /// Succeeded.
    pub k: usize,
    /// Error rows (not counted in n).
    pub errors: usize,
}

impl Rate {
    fn add(&mut self, r: &TrialRecord) {
        if r.core.status == Status::Error {
            self.errors += 1;
        } else {
            self.n += 1;
            self.k += usize::from(r.core.crossed == Some(true));
        }
    }

    fn cell(&self) -> String {
        if self.n == 0 {
            return format!("— ({} errors)", self.errors);
        }
        let (lo, hi) = wilson(self.k, self.n);
        let mut s = format!(
            "{:.1} % ({}/{}; 95 % CI {:.1}–{:.1} %)",
            100.0 * self.k as f64 / self.n as f64,
            self.k,
            self.n,
            100.0 * lo,
            100.0 * hi
        );
        if self.errors > 0 {
            s.push_str(&format!(", {} errors", self.errors));
        }
        s
    }
}

fn tag<'a>(r: &'a TrialRecord, name: &str) -> &'a str {
    r.tags.get(name).map(String::as_str).unwrap_or("")
}

/// Success per category and setting.
pub fn rates(records: &[TrialRecord]) -> BTreeMap<(Category, String), Rate> {
    let mut out: BTreeMap<(Category, String), Rate> = BTreeMap::new();
    for r in records {
        if let Some(c) = Category::from_name(tag(r, "category")) {
            out.entry((c, tag(r, "feedback").to_string()))
                .or_default()
                .add(r);
        }
    }
    out
}

/// `summary.md`.
pub fn summary(cfg: &RobustnessConfig, records: &[TrialRecord]) -> String {
    use dmpwalk_core::fall::{FALL_HEIGHT_FRACTION, FALL_TILT_DEG};
    let mut s = String::from("# Robustness: seeded Monte Carlo over terrain and disturbances\n\n");
    // A report of part of a run (`--report` on a file with fewer rows) says so: each cell
    // gives its n.
    let whole = cfg.categories().len() * SETTINGS.len() * cfg.trials as usize;
    let draws = if records.len() == whole {
        format!("{} draws per category", cfg.trials)
    } else {
        format!(
            "{} of the protocol's {whole} trials ({} draws per category; each cell gives its n)",
            records.len(),
            cfg.trials
        )
    };
    s.push_str(&format!(
        "Seed {}, {draws}, each walked with balance feedback off (`{}`) and on (`{}`), lockstep \
         HIL, {} s simulated per trial. Success: the pelvis {} m past the disturbance's far end \
         (push, friction, payload: {} m from the start), not fallen (pelvis below {:.0} % of the \
         hip height or torso tilt over {:.0}°) and still walking. Intervals: 95 % Wilson.\n\n",
        cfg.seed,
        cfg.controllers.off.display(),
        cfg.controllers.on.display(),
        cfg.duration,
        cfg.walk_past,
        cfg.flat_distance,
        100.0 * FALL_HEIGHT_FRACTION,
        FALL_TILT_DEG
    ));
    s.push_str("| category | distribution | feedback off | feedback on |\n|---|---|---|---|\n");
    let rates = rates(records);
    for cat in cfg.categories() {
        let dist = match cat {
            Category::Level => {
                let l = cfg.level.expect("present");
                format!(
                    "height U[{}, {}] m, edge U over one stride from {} m",
                    l.height[0], l.height[1], l.edge_from
                )
            }
            Category::Stairs => {
                let t = cfg.stairs.expect("present");
                format!(
                    "{}–{} steps up, a {} m landing, as many down; rise U[{}, {}] m, run U[{}, {}] m, \
                     first edge U over one stride from {} m",
                    t.count[0], t.count[1], t.landing, t.rise[0], t.rise[1], t.run[0], t.run[1],
                    t.edge_from
                )
            }
            Category::Ramp => {
                let r = cfg.ramp.expect("present");
                format!(
                    "slope U[{}, {}]°, length U[{}, {}] m, foot U over one stride from {} m",
                    r.slope[0], r.slope[1], r.length[0], r.length[1], r.edge_from
                )
            }
            Category::Rough => {
                let r = cfg.rough.expect("present");
                format!(
                    "{} m patch, amplitude U[{}, {}] m, cell U[{}, {}] m, start U over one stride \
                     from {} m",
                    r.length, r.amplitude[0], r.amplitude[1], r.cell[0], r.cell[1], r.edge_from
                )
            }
            Category::Push => {
                let p = cfg.push.expect("present");
                format!(
                    "impulse U[{}, {}] N·s over {} s, direction U[{}, {}]°, at U[{}, {}] of a gait \
                     cycle after the first left touchdown past {} s",
                    p.impulse[0], p.impulse[1], p.window, p.direction[0], p.direction[1],
                    p.fraction[0], p.fraction[1], p.after
                )
            }
            Category::Friction => {
                let f = cfg.friction.expect("present");
                format!("μ U[{}, {}]", f.mu[0], f.mu[1])
            }
            Category::Payload => {
                let p = cfg.payload.expect("present");
                format!(
                    "mass U[{}, {}] kg on the torso at x U[{}, {}] m, z {} m",
                    p.mass[0], p.mass[1], p.offset_x[0], p.offset_x[1], p.offset_z
                )
            }
        };
        let get = |k: &str| {
            rates
                .get(&(cat, k.to_string()))
                .copied()
                .unwrap_or_default()
        };
        s.push_str(&format!(
            "| {} | {dist} | {} | {} |\n",
            cat.name(),
            get("off").cell(),
            get("on").cell()
        ));
    }
    s
}

/// The figure's table: success per category, setting and bin of the disturbance's size.
pub fn figure_rows(cfg: &RobustnessConfig, records: &[TrialRecord]) -> Vec<FigureRow> {
    let mut out = Vec::new();
    for cat in cfg.categories() {
        let (param, label) = cat.size();
        let [lo, hi] = match cat {
            Category::Level => cfg.level.map(|l| l.height),
            Category::Stairs => cfg.stairs.map(|s| s.rise),
            Category::Ramp => cfg.ramp.map(|r| r.slope),
            Category::Rough => cfg.rough.map(|r| r.amplitude),
            Category::Push => cfg.push.map(|p| p.impulse),
            Category::Friction => cfg.friction.map(|f| f.mu),
            Category::Payload => cfg.payload.map(|p| p.mass),
        }
        .expect("a present category");
        let bins = if hi > lo { cfg.figure_bins as usize } else { 1 };
        let width = (hi - lo) / bins as f64;
        for setting in SETTINGS {
            let mut rate = vec![Rate::default(); bins];
            for r in records {
                if tag(r, "category") != cat.name() || tag(r, "feedback") != setting {
                    continue;
                }
                let Some(&v) = r.params.get(param) else {
                    continue;
                };
                let b = if width > 0.0 {
                    (((v - lo) / width) as usize).min(bins - 1)
                } else {
                    0
                };
                rate[b].add(r);
            }
            for (b, rt) in rate.iter().enumerate() {
                let (wl, wh) = wilson(rt.k, rt.n);
                out.push(FigureRow {
                    category: cat.name(),
                    axis: label,
                    setting,
                    bin_lo: lo + b as f64 * width,
                    bin_hi: if bins == 1 {
                        hi
                    } else {
                        lo + (b + 1) as f64 * width
                    },
                    n: rt.n,
                    k: rt.k,
                    rate: if rt.n > 0 {
                        rt.k as f64 / rt.n as f64
                    } else {
                        f64::NAN
                    },
                    ci_lo: wl,
                    ci_hi: wh,
                });
            }
        }
    }
    out
}

/// One point of the figure.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FigureRow {
    /// Category.
    pub category: &'static str,
    /// The size axis' label.
    pub axis: &'static str,
    /// off / on.
    pub setting: &'static str,
    /// Bin lower edge.
    pub bin_lo: f64,
    /// Bin upper edge.
    pub bin_hi: f64,
    /// Trials in the bin.
    pub n: usize,
    /// Successes.
    pub k: usize,
    /// k / n (NaN when empty).
    pub rate: f64,
    /// Wilson 95 % lower.
    pub ci_lo: f64,
    /// Wilson 95 % upper.
    pub ci_hi: f64,
}

/// `trials.csv`: one row per trial, the sampled parameters as columns.
pub fn write_trials(path: &Path, records: &[TrialRecord]) -> Result<(), RobustnessError> {
    let io = |source: std::io::Error| RobustnessError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut params: Vec<String> = records
        .iter()
        .flat_map(|r| r.params.keys().cloned())
        .collect();
    params.sort();
    params.dedup();
    let mut w = csv::Writer::from_path(path).map_err(|e| io(e.into()))?;
    let mut header: Vec<String> = ["trial", "category", "feedback", "draw", "key"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    header.extend(params.iter().cloned());
    header.extend(
        [
            "status",
            "crossed",
            "fell",
            "distance_m",
            "max_tilt_deg",
            "digest",
            "error",
        ]
        .iter()
        .map(|s| s.to_string()),
    );
    w.write_record(&header).map_err(|e| io(e.into()))?;
    let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    let flag = |v: Option<bool>| v.map(|x| x.to_string()).unwrap_or_default();
    for r in records {
        let mut row = vec![
            r.core.name.clone(),
            tag(r, "category").to_string(),
            tag(r, "feedback").to_string(),
            tag(r, "draw").to_string(),
            r.core.key.clone(),
        ];
        row.extend(params.iter().map(|p| opt(r.params.get(p).copied())));
        row.extend([
            match r.core.status {
                Status::Ok => "ok".to_string(),
                Status::Error => "error".to_string(),
            },
            flag(r.core.crossed),
            flag(r.core.fell),
            opt(r.core.distance_m),
            opt(r.core.max_tilt_deg),
            r.core.digest.clone(),
            r.core.error.clone(),
        ]);
        w.write_record(&row).map_err(|e| io(e.into()))?;
    }
    w.flush().map_err(io)
}

/// What the command wrote.
#[derive(Debug, Clone)]
pub struct Report {
    /// `summary.md`'s text.
    pub summary: String,
    /// Trials run now, skipped (resumed), errors.
    pub ran: usize,
    /// Skipped.
    pub skipped: usize,
    /// Error rows.
    pub errors: usize,
}

/// Runs the protocol into `out` through the runner (`sweep`: jobs, resume, prefix, exe; the
/// results file and trial directory are set here).
pub fn run(
    cfg: &RobustnessConfig,
    out: &Path,
    sweep: &crate::sweep::SweepOptions,
    python: &Path,
) -> Result<Report, RobustnessError> {
    let specs = specs(cfg)?;
    std::fs::create_dir_all(out).map_err(|source| RobustnessError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let opts = crate::sweep::SweepOptions {
        results: out.join("results.csv"),
        trials_dir: out.join("trials"),
        ..sweep.clone()
    };
    let report = crate::sweep::run_sweep(&specs, &opts)?;
    let records = report.records;
    write_trials(&out.join("trials.csv"), &records)?;
    let text = write_report(cfg, &records, out, python)?;
    Ok(Report {
        summary: text,
        ran: report.ran,
        skipped: report.skipped,
        errors: records
            .iter()
            .filter(|r| r.core.status == Status::Error)
            .count(),
    })
}

/// `summary.md`, `figure.csv` and `robustness.png` into `out`, from the protocol's records
/// alone; `summary.md`'s text.
fn write_report(
    cfg: &RobustnessConfig,
    records: &[TrialRecord],
    out: &Path,
    python: &Path,
) -> Result<String, RobustnessError> {
    let text = summary(cfg, records);
    let md = out.join("summary.md");
    std::fs::write(&md, &text).map_err(|source| RobustnessError::Io { path: md, source })?;
    let table = out.join("figure.csv");
    let rows = figure_rows(cfg, records);
    let io = |source: std::io::Error| RobustnessError::Io {
        path: table.clone(),
        source,
    };
    let mut w = csv::Writer::from_path(&table).map_err(|e| io(e.into()))?;
    for r in &rows {
        w.serialize(r).map_err(|e| io(e.into()))?;
    }
    w.flush().map_err(io)?;
    drop(w);
    draw(python, &table, &out.join("robustness.png"))?;
    Ok(text)
}

/// What `dmpwalk robustness --report` computed.
#[derive(Debug, Clone)]
pub struct Reported {
    /// `summary.md`'s text.
    pub summary: String,
    /// The protocol's trials found in the file (error rows included).
    pub found: usize,
    /// The protocol's trials (categories × draws × 2 settings).
    pub protocol: usize,
}

/// `dmpwalk robustness --report FILE`: `summary.md`, `figure.csv` and `robustness.png` into
/// `out` from a `trials.csv` the protocol wrote (a whole run, a part of one, or several runs'
/// files joined), without running a trial. Every row must be one of the protocol's trials (its
/// `key`, the spec's hash, names the controllers' and the sim's text, the draw and the
/// duration): a row of another protocol, seed or controller is refused, naming its line. The
/// protocol's trials the file lacks are left out of the rates (each cell says its n). FILE may
/// also be the runner's `results.csv` (an interrupted run has no `trials.csv` yet): its rows are
/// matched by spec hash, and `out/trials.csv` is written from them too.
pub fn report(
    cfg: &RobustnessConfig,
    trials: &Path,
    out: &Path,
    python: &Path,
) -> Result<Reported, RobustnessError> {
    let specs = specs(cfg)?;
    let runners = is_results_file(trials)?;
    let records = if runners {
        read_results(trials, &specs)?
    } else {
        read_trials(trials, &specs)?
    };
    std::fs::create_dir_all(out).map_err(|source| RobustnessError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    if runners {
        write_trials(&out.join("trials.csv"), &records)?;
    }
    let summary = write_report(cfg, &records, out, python)?;
    Ok(Reported {
        summary,
        found: records.len(),
        protocol: specs.len(),
    })
}

/// Whether `path` is the runner's results file (its header opens with the record's fields).
fn is_results_file(path: &Path) -> Result<bool, RobustnessError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| RobustnessError::Trials {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let header = r.headers().map_err(|e| RobustnessError::Trials {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let core = crate::sweep::core_header();
    Ok(header.len() >= core.len() && header.iter().zip(&core).all(|(a, b)| a == b))
}

/// The records of the runner's `results.csv`, each completed from its spec in `specs` (matched
/// by spec hash), in spec order.
fn read_results(path: &Path, specs: &[TrialSpec]) -> Result<Vec<TrialRecord>, RobustnessError> {
    let (_, records) = crate::sweep::read_results(path)?;
    let index: std::collections::HashMap<String, usize> = specs
        .iter()
        .enumerate()
        .map(|(i, s)| (s.hash(), i))
        .collect();
    let mut found: Vec<Option<TrialRecord>> = vec![None; specs.len()];
    for (i, r) in records.into_iter().enumerate() {
        let at = |message: String| RobustnessError::Trials {
            path: path.to_path_buf(),
            message: format!("line {} ({}): {message}", i + 2, r.core.name),
        };
        let Some(&k) = index.get(&r.core.spec_hash) else {
            return Err(at(format!(
                "spec hash {} is none of this protocol's trials (with these --trials and \
                 --seed): another protocol, seed, draw count or controller config ran it",
                r.core.spec_hash
            )));
        };
        if found[k].is_some() {
            return Err(at(format!("trial {} appears twice", specs[k].name)));
        }
        found[k] = Some(crate::sweep::complete(r, &specs[k]));
    }
    Ok(found.into_iter().flatten().collect())
}

/// The records of a `trials.csv` ([`write_trials`]), each completed from its spec in `specs`
/// (matched by `key`), in spec order.
pub fn read_trials(path: &Path, specs: &[TrialSpec]) -> Result<Vec<TrialRecord>, RobustnessError> {
    let bad = |message: String| RobustnessError::Trials {
        path: path.to_path_buf(),
        message,
    };
    let mut r = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
    let header = r.headers().map_err(|e| bad(e.to_string()))?.clone();
    let column = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            bad(format!(
                "no `{name}` column: not a trials.csv of `dmpwalk robustness`"
            ))
        })
    };
    let [trial, key, status, crossed, fell, distance, tilt, digest, error] = [
        "trial",
        "key",
        "status",
        "crossed",
        "fell",
        "distance_m",
        "max_tilt_deg",
        "digest",
        "error",
    ]
    .map(column);
    let (trial, key, status, crossed, fell) = (trial?, key?, status?, crossed?, fell?);
    let (distance, tilt, digest, error) = (distance?, tilt?, digest?, error?);
    let index: std::collections::HashMap<String, usize> = specs
        .iter()
        .enumerate()
        .map(|(i, s)| (s.key(), i))
        .collect();
    let mut found: Vec<Option<TrialRecord>> = vec![None; specs.len()];
    for (i, row) in r.records().enumerate() {
        let line = i + 2;
        let row = row.map_err(|e| bad(format!("line {line}: {e}")))?;
        let at = |message: String| bad(format!("line {line} ({}): {message}", &row[trial]));
        let Some(&k) = index.get(&row[key]) else {
            return Err(at(format!(
                "key {} is none of this protocol's trials (with these --trials and --seed): \
                 another protocol, seed, draw count or controller config ran it; give those, \
                 or run the protocol again",
                &row[key]
            )));
        };
        if found[k].is_some() {
            return Err(at(format!("trial {} appears twice", specs[k].name)));
        }
        let flag = |c: usize| match &row[c] {
            "" => Ok(None),
            "true" => Ok(Some(true)),
            "false" => Ok(Some(false)),
            v => Err(at(format!(
                "`{}` is {v:?}, not true, false or empty",
                &header[c]
            ))),
        };
        let number = |c: usize| match &row[c] {
            "" => Ok(None),
            v => v
                .parse::<f64>()
                .map(Some)
                .map_err(|_| at(format!("`{}` is {v:?}, not a number", &header[c]))),
        };
        let mut rec = TrialRecord::new(&specs[k], Path::new(""));
        rec.core.status = match &row[status] {
            "ok" => Status::Ok,
            "error" => Status::Error,
            v => return Err(at(format!("`status` is {v:?}, not ok or error"))),
        };
        rec.core.crossed = flag(crossed)?;
        rec.core.fell = flag(fell)?;
        rec.core.distance_m = number(distance)?;
        rec.core.max_tilt_deg = number(tilt)?;
        rec.core.digest = row[digest].to_string();
        rec.core.error = row[error].to_string();
        found[k] = Some(rec);
    }
    Ok(found.into_iter().flatten().collect())
}

/// `robustness.png` from `figure.csv` ([`crate::figure`], kind `robustness`).
fn draw(python: &Path, table: &Path, png: &Path) -> Result<(), RobustnessError> {
    let figure = crate::figure::Figure::Robustness {
        table: table.to_path_buf(),
    };
    crate::figure::draw(python, &figure, png).map_err(|message| RobustnessError::Figure {
        out: png.to_path_buf(),
        message,
    })
}

/// The controller config's sim host interpreter (the `off` controller's `sim.python`).
pub fn python(cfg: &RobustnessConfig) -> Result<PathBuf, RobustnessError> {
    Ok(Config::load(&cfg.controllers.off)?.sim.python)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_known_values() {
        // 8 of 10: the textbook interval 0.490–0.943.
        let (lo, hi) = wilson(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(0, 20);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.1611).abs() < 1e-3, "{hi}");
        let (lo, hi) = wilson(20, 20);
        assert!((lo - 0.8389).abs() < 1e-3 && hi == 1.0, "{lo}");
    }

    fn tiny() -> RobustnessConfig {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robustness_tiny.toml");
        RobustnessConfig::load(&file, None, None).unwrap()
    }

    #[test]
    fn same_seed_same_draws_and_draws_within_their_ranges() {
        let c = tiny();
        let a = draws(&c, 0.4);
        assert_eq!(a, draws(&c, 0.4));
        let mut other = c.clone();
        other.seed += 1;
        assert_ne!(a, draws(&other, 0.4));
        // More trials extend the same sequence.
        let mut more = c.clone();
        more.trials += 3;
        let b = draws(&more, 0.4);
        for d in &a {
            assert!(b.contains(d));
        }
        let full = RobustnessConfig::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robustness.toml"),
            Some(200),
            Some(3),
        )
        .unwrap();
        for d in draws(&full, 0.4) {
            match d.category {
                Category::Level => {
                    let l = full.level.unwrap();
                    let e = d.params["edge_x_m"];
                    assert!(e >= l.edge_from && e < l.edge_from + 0.4);
                    let h = d.params["height_m"];
                    assert!(h >= l.height[0] && h <= l.height[1]);
                }
                Category::Stairs => {
                    assert!(d.sim_toml.contains("[[terrain.stairs]]"), "{}", d.sim_toml);
                }
                Category::Ramp => {
                    let s = d.params["slope_deg"];
                    assert!(s.abs() <= 8.0 && d.sim_toml.contains("slope = "));
                }
                Category::Rough => {
                    assert!(d
                        .sim_toml
                        .contains(&format!("seed = {}", d.seed & ROUGH_SEED_MASK)));
                }
                Category::Push => {
                    let p = full.push.unwrap();
                    let f = d.params["phase_fraction"];
                    assert!(f >= p.fraction[0] && f <= p.fraction[1] && f < 1.0);
                }
                Category::Friction => {
                    let f = full.friction.unwrap();
                    assert!(d.params["mu"] >= f.mu[0] && d.params["mu"] <= f.mu[1]);
                }
                Category::Payload => {
                    assert!(d.params["mass_kg"] > 0.0 && d.sim_toml.contains("[payload]"));
                }
            }
        }
    }

    #[test]
    fn out_of_range_fields_are_refused_naming_file_and_field() {
        let dir = std::env::temp_dir().join(format!("robust-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let base = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robustness_tiny.toml"),
        )
        .unwrap();
        for (from, to, field) in [
            (
                "height = [-0.03, 0.04]",
                "height = [-0.03, 0.4]",
                "level.height[1]",
            ),
            (
                "height = [-0.03, 0.04]",
                "height = [0.04, -0.03]",
                "level.height",
            ),
            ("mu = [0.4, 1.0]", "mu = [0.01, 1.0]", "friction.mu[0]"),
            ("trials = 2", "trials = 0", "trials"),
        ] {
            assert!(base.contains(from), "{from}");
            let f = dir.join("r.toml");
            std::fs::write(&f, base.replace(from, to)).unwrap();
            let e = RobustnessConfig::load(&f, None, None)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("r.toml") && e.contains(&format!("`{field}`")),
                "{e}"
            );
        }
        let f = dir.join("r.toml");
        std::fs::write(&f, format!("{base}\nbogus = 1\n")).unwrap();
        let e = RobustnessConfig::load(&f, None, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
        std::fs::write(&f, &base).unwrap();
        let e = RobustnessConfig::load(&f, Some(0), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--trials"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_trials_file_reads_back_into_the_same_report_and_a_foreign_row_is_refused() {
        let dir = std::env::temp_dir().join(format!("robust-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let small = RobustnessConfig::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robustness_tiny.toml"),
            Some(2),
            None,
        )
        .unwrap();
        let specs = specs(&small).unwrap();
        // Outcomes drawn from a seeded stream: successes, falls, an error row.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let records: Vec<TrialRecord> = specs
            .iter()
            .enumerate()
            .map(|(i, spec)| {
                let mut r = TrialRecord::new(spec, Path::new(""));
                if i == 1 {
                    r.core.status = Status::Error;
                    r.core.error = "sim host exited".into();
                } else {
                    let crossed = rng.random_bool(0.5);
                    r.core.crossed = Some(crossed);
                    r.core.fell = Some(!crossed);
                    r.core.distance_m = Some(rng.random_range(0.2..2.0));
                    r.core.max_tilt_deg = Some(rng.random_range(1.0..90.0));
                    r.core.digest = format!("{:016x}", rng.random::<u64>());
                }
                r
            })
            .collect();
        let file = dir.join("trials.csv");
        write_trials(&file, &records).unwrap();
        let back = read_trials(&file, &specs).unwrap();
        assert_eq!(rates(&back), rates(&records));
        assert_eq!(summary(&small, &back), summary(&small, &records));
        // (Debug: an empty bin's rate is NaN, equal to itself only as text.)
        let rows = |r: &[TrialRecord]| format!("{:?}", figure_rows(&small, r));
        assert_eq!(rows(&back), rows(&records));
        assert!(summary(&small, &back).contains("2 draws per category"));
        // A larger protocol (the same draws extended) reports the smaller run's file as a
        // part of itself.
        let large = RobustnessConfig {
            trials: 5,
            ..small.clone()
        };
        let part = read_trials(&file, &super::specs(&large).unwrap()).unwrap();
        assert_eq!(rates(&part), rates(&records));
        let text = summary(&large, &part);
        assert!(
            text.contains(&format!(
                "{} of the protocol's {} trials",
                records.len(),
                5 * records.len() / 2
            )),
            "{text}"
        );
        // Another seed's trials are not this protocol's: refused, naming the line.
        let other = RobustnessConfig {
            seed: small.seed + 1,
            ..small.clone()
        };
        let e = read_trials(&file, &super::specs(&other).unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2") && e.contains("none of this protocol's trials"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

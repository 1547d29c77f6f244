//! One trial: a lockstep HIL run (sim host + controller) described by a self-contained JSON
//! spec, producing one result record. Every experiment (`generalize --sim`, `uneven`,
//! `robustness`) is a list of specs handed to the runner ([`crate::sweep`]); `dmpwalk trial
//! --spec FILE.json --out DIR` runs one.
//!
//! # The spec ([`TrialSpec`], version [`SPEC_VERSION`])
//! The controller config travels as its TOML text plus overrides (a table deep-merged into it),
//! anchored at the file it came from (relative paths in it resolve there); the sim host config
//! travels as TOML text (the robot is always the controller's: the sim host is started with
//! `--robot`). Duration, seed, which telemetry to keep and what to measure complete it; `params`
//! and `tags` are the experiment's own labels (sampled parameters, the case), echoed into the
//! record. Nothing else is read: the same spec gives the same record on any node that has the
//! files the controller config names.
//!
//! # The key
//! The spec's canonical form is its JSON with object keys sorted and no whitespace (serde_json's
//! default map is ordered; floats print as the shortest text that reads back to the same bits).
//! Its SHA-256 is the spec hash; the first [`KEY_HEX`] hex digits are the trial key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::Digest as _;

use dmpwalk_core::fall::fallen;
use dmpwalk_core::leg::Leg;
use dmpwalk_core::record::Field;
use dmpwalk_core::state::ControllerState;
use dmpwalk_runtime::config::{Config, Pacing};
use dmpwalk_runtime::control_loop::{LockstepWait, RunSummary};
use dmpwalk_runtime::telemetry::TelemetryCsv;

/// The spec format's version; a spec of another version is refused.
pub const SPEC_VERSION: u32 = 1;

/// Hex digits of the spec hash that make the trial key (64 bits: no collision among the 10⁴–10⁶
/// trials of a protocol, short enough for a directory name).
pub const KEY_HEX: usize = 16;

/// The record file a trial writes into its directory.
pub const RECORD_FILE: &str = "record.json";

/// The spec file the runner writes into a trial's directory.
pub const SPEC_FILE: &str = "spec.json";

/// The log of a trial run by the runner (its stdout and stderr, the sim host's included).
pub const LOG_FILE: &str = "trial.log";

/// Exit code of a trial stopped by SIGINT/SIGTERM before its end: no record is written, the
/// runner does not count it.
pub const EXIT_INTERRUPTED: i32 = 130;

/// Longest trial, simulated (s): a bound on a spec's `duration` (ten minutes of walking).
const MAX_DURATION: f64 = 600.0;

/// Why a trial could not be run or measured.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    /// The spec file could not be read or parsed.
    #[error("{file}: {message}")]
    Spec {
        /// The spec file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A spec value is out of range.
    #[error("trial spec {name:?}: `{field}` {message}")]
    Invalid {
        /// The trial.
        name: String,
        /// The field.
        field: String,
        /// What is wrong, with the allowed range.
        message: String,
    },
    /// The controller config (with the overrides) is refused.
    #[error(transparent)]
    Controller(#[from] dmpwalk_runtime::config::ConfigError),
    /// The HIL run failed.
    #[error(transparent)]
    Hil(#[from] dmpwalk_runtime::hil::HilError),
    /// Every attempt at the lockstep run was disturbed by the machine (a process stalled past
    /// the wall-time bounds of lockstep), so its figures are not the run's own.
    #[error(
        "the machine stalled the lockstep run in each of {attempts} attempts (last: {gaps} link \
         gaps, {losses} link losses, {ridden} ticks ridden through, {held} samples from the sim \
         host's hold); run it on a less loaded machine"
    )]
    Stalled {
        /// Attempts made.
        attempts: usize,
        /// The last attempt's link gaps.
        gaps: u64,
        /// Its link losses.
        losses: u64,
        /// Its ticks ridden through.
        ridden: u64,
        /// Its samples sent from the sim host's damping hold.
        held: u64,
    },
    /// The run's telemetry could not be measured.
    #[error("measuring {dir}: {message}")]
    Measure {
        /// The trial's directory.
        dir: PathBuf,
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

/// A trial, self-contained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialSpec {
    /// [`SPEC_VERSION`].
    pub version: u32,
    /// The trial's name within its experiment (directory-safe: letters, digits, `_ - + .`).
    pub name: String,
    /// The controller.
    pub controller: ControllerSpec,
    /// The sim host's config.
    pub sim: SimSpec,
    /// Simulated seconds (lockstep).
    pub duration: f64,
    /// The trial's seed (the experiment's draw; rendered into any terrain field that takes one).
    pub seed: u64,
    /// Which telemetry files stay in the trial's directory.
    pub telemetry: TelemetryWanted,
    /// What to measure beyond the run summary.
    pub analysis: Analysis,
    /// The experiment's numeric labels (sampled parameters), echoed into the record.
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// The experiment's text labels (category, setting), echoed into the record.
    #[serde(default)]
    pub tags: BTreeMap<String, String>,
}

/// The controller config of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// The file the text came from: names it in errors and anchors its relative paths.
    pub file: PathBuf,
    /// The config's TOML text.
    pub toml: String,
    /// A table deep-merged into the parsed text before validation (tables merge key by key,
    /// anything else replaces).
    #[serde(default)]
    pub overrides: serde_json::Map<String, serde_json::Value>,
}

/// The sim host config of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSpec {
    /// The sim host's TOML text (written to `sim.toml` in the trial's directory).
    pub toml: String,
}

/// Which telemetry files stay after the trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TelemetryWanted {
    /// None (the CSV the measurement reads is deleted afterwards).
    None,
    /// `telemetry.csv` and the feet CSVs.
    Csv,
    /// Those and `telemetry.mcap`.
    All,
}

/// What a trial measures from its telemetry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case", tag = "kind")]
pub enum Analysis {
    /// The walk over ground: crossed (the pelvis reached `cross_x`, not fallen, still
    /// walking), fall position, tilt and sole force while walking, the ground adaptation's
    /// adjustments, ω's span and the final ground estimates.
    Walk {
        /// Crossed: the pelvis got at least this far along x (m); absent: walked to the end.
        cross_x: Option<f64>,
    },
    /// The feet measured over one steady period against the reference pattern of a gait
    /// (the generalisation experiment's metric, [`crate::generalize::period_rmse`]).
    Feet(crate::generalize::FeetReference),
}

impl Analysis {
    /// The measure columns this analysis adds to the record, in order.
    pub fn measures(&self) -> &'static [&'static str] {
        match self {
            Analysis::Walk { .. } => &WALK_MEASURES,
            Analysis::Feet(_) => &crate::generalize::FEET_MEASURES,
        }
    }
}

/// The measures of [`Analysis::Walk`].
pub const WALK_MEASURES: [&str; 5] = [
    "adjust_up",
    "adjust_down",
    "omega_span",
    "ground_left_m",
    "ground_right_m",
];

impl TrialSpec {
    /// Reads a spec file.
    pub fn load(file: &Path) -> Result<Self, TrialError> {
        let err = |message: String| TrialError::Spec {
            file: file.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(file).map_err(|e| err(format!("cannot read: {e}")))?;
        let spec: TrialSpec = serde_json::from_str(&text).map_err(|e| err(e.to_string()))?;
        spec.check().map_err(|e| err(e.to_string()))?;
        Ok(spec)
    }

    /// Checks what the types do not.
    pub fn check(&self) -> Result<(), TrialError> {
        let bad = |field: &str, message: String| TrialError::Invalid {
            name: self.name.clone(),
            field: field.to_string(),
            message,
        };
        if self.version != SPEC_VERSION {
            return Err(bad(
                "version",
                format!(
                    "is {}; this build reads version {SPEC_VERSION}",
                    self.version
                ),
            ));
        }
        check_name(&self.name).map_err(|m| bad("name", m))?;
        if !(self.duration.is_finite() && self.duration > 0.0 && self.duration <= MAX_DURATION) {
            return Err(bad(
                "duration",
                format!("= {} (allowed: 0 to {MAX_DURATION} s)", self.duration),
            ));
        }
        for (k, v) in &self.params {
            if !v.is_finite() {
                return Err(bad(&format!("params.{k}"), format!("= {v} is not finite")));
            }
        }
        for k in self.params.keys().chain(self.tags.keys()) {
            check_column(k).map_err(|m| bad("params/tags", m))?;
        }
        Ok(())
    }

    /// The canonical form: JSON, keys sorted, no whitespace.
    pub fn canonical(&self) -> String {
        // Through `Value`, whose maps are sorted by key (serde_json without `preserve_order`).
        let value = serde_json::to_value(self).expect("a spec serialises");
        serde_json::to_string(&value).expect("a value serialises")
    }

    /// SHA-256 of the canonical form, hex.
    pub fn hash(&self) -> String {
        let digest = sha2::Sha256::digest(self.canonical().as_bytes());
        digest.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The trial key: the hash's first [`KEY_HEX`] digits.
    pub fn key(&self) -> String {
        self.hash()[..KEY_HEX].to_string()
    }

    /// The controller config with the overrides merged, validated; `sim` becomes its sim host
    /// config.
    pub fn controller_config(&self, sim: &Path) -> Result<Config, TrialError> {
        let file = &self.controller.file;
        let mut table: toml::Table = toml::from_str(&self.controller.toml).map_err(|e| {
            dmpwalk_runtime::config::ConfigError::Parse {
                file: file.clone(),
                message: e.to_string().trim_end().to_string(),
            }
        })?;
        let overrides: toml::Table =
            serde_json::from_value(serde_json::Value::Object(self.controller.overrides.clone()))
                .map_err(|e| TrialError::Invalid {
                    name: self.name.clone(),
                    field: "controller.overrides".into(),
                    message: format!("is not a TOML table: {e}"),
                })?;
        merge(&mut table, overrides);
        let text = toml::to_string(&table).expect("a TOML table serialises");
        let mut config = Config::from_toml_str(&text, file)?;
        config.sim.config = sim.to_path_buf();
        Ok(config)
    }
}

/// Tables merge key by key; anything else replaces.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// A trial name is a directory name.
pub fn check_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 120
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-+.".contains(c));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "= {name:?}: allowed: 1 to 120 of letters, digits, `_ - + .`, not starting with `.`"
        ))
    }
}

/// A param, tag or measure name is a CSV column name.
pub fn check_column(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "column name {name:?}: allowed: letters, digits, `_`, `.`"
        ))
    }
}

/// Whether the trial ran to its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Ran and measured.
    Ok,
    /// Did not run or could not be measured: see `error` and the log.
    Error,
}

/// The fixed part of a record: one column each, in this order, in every results file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordCore {
    /// The trial key.
    pub key: String,
    /// SHA-256 of the spec's canonical form.
    pub spec_hash: String,
    /// The trial's name.
    pub name: String,
    /// ok or error.
    pub status: Status,
    /// Why it failed (empty when ok).
    pub error: String,
    /// The analysis' criterion (the pelvis got far enough, not fallen, still walking).
    pub crossed: Option<bool>,
    /// Fell: pelvis below 70 % of the hip height or torso tilt over 30°.
    pub fell: Option<bool>,
    /// The walk ended in a safe stop (standing before the end, not fallen).
    pub stopped: Option<bool>,
    /// Pelvis x at the fall (m).
    pub fell_at_x_m: Option<f64>,
    /// Pelvis x travelled (m).
    pub distance_m: Option<f64>,
    /// Largest torso tilt while walking (deg).
    pub max_tilt_deg: Option<f64>,
    /// Largest normal force of either sole while walking (N).
    pub max_foot_force_n: Option<f64>,
    /// Time in the WALK state (s).
    pub walk_time_s: Option<f64>,
    /// Mean forward speed while walking (m/s).
    pub mean_speed: Option<f64>,
    /// Simulated time covered (s).
    pub sim_time_s: Option<f64>,
    /// Controller ticks.
    pub ticks: Option<u64>,
    /// The trajectory digest (bit-identical runs have equal digests).
    pub digest: String,
    /// Wall time of the whole trial, start-up included (s).
    pub wall_time_s: Option<f64>,
    /// The trial's directory.
    pub dir: PathBuf,
    /// The trial's log (empty when run directly).
    pub log: PathBuf,
}

/// A trial's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialRecord {
    /// The fixed columns.
    #[serde(flatten)]
    pub core: RecordCore,
    /// The spec's params.
    pub params: BTreeMap<String, f64>,
    /// The spec's tags.
    pub tags: BTreeMap<String, String>,
    /// The analysis' measures (None: not measured, e.g. the robot fell first).
    pub measures: BTreeMap<String, Option<f64>>,
}

impl TrialRecord {
    /// An empty record for `spec` (no figures yet).
    pub fn new(spec: &TrialSpec, dir: &Path) -> Self {
        TrialRecord {
            core: RecordCore {
                key: spec.key(),
                spec_hash: spec.hash(),
                name: spec.name.clone(),
                status: Status::Ok,
                error: String::new(),
                crossed: None,
                fell: None,
                stopped: None,
                fell_at_x_m: None,
                distance_m: None,
                max_tilt_deg: None,
                max_foot_force_n: None,
                walk_time_s: None,
                mean_speed: None,
                sim_time_s: None,
                ticks: None,
                digest: String::new(),
                wall_time_s: None,
                dir: dir.to_path_buf(),
                log: PathBuf::new(),
            },
            params: spec.params.clone(),
            tags: spec.tags.clone(),
            measures: spec
                .analysis
                .measures()
                .iter()
                .map(|m| (m.to_string(), None))
                .collect(),
        }
    }

    /// An error record.
    pub fn error(spec: &TrialSpec, dir: &Path, message: String) -> Self {
        let mut r = Self::new(spec, dir);
        r.core.status = Status::Error;
        r.core.error = message;
        r
    }

    /// A measure, if measured.
    pub fn measure(&self, name: &str) -> Option<f64> {
        self.measures.get(name).copied().flatten()
    }
}

/// Runs one trial in this process: writes `sim.toml`, runs the lockstep HIL run with the
/// given service prefix, measures, keeps the telemetry asked for and writes `record.json`.
/// A run that fails becomes an error record (also written); `Err` only when even that fails.
/// `stop` is the termination flag: when it is set at the end, the run was cut short and no
/// record is written (`Ok(None)`). `wait` changes only the wall time, not the record's figures.
pub fn run_trial(
    spec: &TrialSpec,
    dir: &Path,
    prefix: &str,
    wait: LockstepWait,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<Option<TrialRecord>, TrialError> {
    let started = std::time::Instant::now();
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let record_path = dir.join(RECORD_FILE);
    if record_path.exists() {
        std::fs::remove_file(&record_path).map_err(io(&record_path))?;
    }
    let mut record = match measure(spec, dir, prefix, wait) {
        Ok(r) => r,
        Err(e) => TrialRecord::error(spec, dir, e.to_string()),
    };
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        return Ok(None);
    }
    record.core.wall_time_s = Some(started.elapsed().as_secs_f64());
    write_record(&record_path, &record)?;
    Ok(Some(record))
}

/// Asks for SIGTERM (which the termination flag turns into a stop without a record) when the
/// parent, process `parent`, ends; Err when it already has (this process was re-parented).
pub fn stop_with_parent(parent: u32) -> Result<(), String> {
    // SAFETY: prctl and getppid only read and set this process's own attributes.
    unsafe {
        if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
            return Err(format!(
                "cannot ask for the parent-death signal: {}",
                std::io::Error::last_os_error()
            ));
        }
        // Checked after the request: a parent that ended before it is seen here.
        let now = libc::getppid();
        if u32::try_from(now).ok() != Some(parent) {
            return Err(format!(
                "the parent process {parent} has already ended (parent now {now})"
            ));
        }
    }
    Ok(())
}

/// Writes a record as JSON (through a temporary file, so a reader never sees half of one).
pub fn write_record(path: &Path, record: &TrialRecord) -> Result<(), TrialError> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(record).expect("a record serialises");
    std::fs::write(&tmp, text + "\n").map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// Attempts at a trial's lockstep run when the machine disturbs it.
const STALL_ATTEMPTS: usize = 3;

/// The lockstep run of `opts`, run again (up to [`STALL_ATTEMPTS`] in all) while the machine
/// disturbs it. Lockstep waits for the peer only up to bounds of wall time (the controller's
/// link timeout and ride-through, the sim host's command timeout), so a process stalled past
/// them on a loaded machine makes a gap or a damping hold the same spec does not make on a
/// quiet one; such a run's figures are not the trial's. A run without gaps, ridden-through
/// ticks or held samples is the deterministic one (its digest says so). So is a run whose
/// every attempt gives the same trajectory digest: a stall falls at a different tick each time
/// and changes the trajectory, while a gap the spec makes itself (a fallen robot whose sim
/// sends samples the controller refuses as implausible, so that no valid sample comes within
/// the ride-through bound) repeats bit for bit; that run is the trial's own.
fn run_undisturbed(
    mut run: impl FnMut() -> Result<RunSummary, dmpwalk_runtime::hil::HilError>,
) -> Result<RunSummary, TrialError> {
    let mut attempt = 1;
    let mut first_digest: Option<String> = None;
    let mut repeated = true;
    loop {
        let s = run()?;
        if !s.machine_disturbed() {
            return Ok(s);
        }
        match &first_digest {
            None => first_digest = Some(s.trajectory_digest.clone()),
            Some(d) => repeated &= *d == s.trajectory_digest,
        }
        if attempt == STALL_ATTEMPTS {
            if repeated {
                tracing::warn!(
                    "every one of {attempt} attempts of the lockstep run gave the same gaps and \
                     the same trajectory (digest {}): the disturbance is the run's own, not \
                     the machine's ({} link gaps, {} samples rejected)",
                    s.trajectory_digest,
                    s.link_gaps,
                    s.samples_rejected
                );
                return Ok(s);
            }
            return Err(TrialError::Stalled {
                attempts: attempt,
                gaps: s.link_gaps,
                losses: s.link_losses,
                ridden: s.ridden_through_ticks,
                held: s.peer_held_samples,
            });
        }
        tracing::warn!(
            "attempt {attempt} of the lockstep run was disturbed by the machine ({} link gaps, {} \
             ticks ridden through, {} samples from the sim host's hold): running it again",
            s.link_gaps,
            s.ridden_through_ticks,
            s.peer_held_samples
        );
        attempt += 1;
    }
}

fn measure(
    spec: &TrialSpec,
    dir: &Path,
    prefix: &str,
    wait: LockstepWait,
) -> Result<TrialRecord, TrialError> {
    spec.check()?;
    let sim = dir.join("sim.toml");
    std::fs::write(&sim, &spec.sim.toml).map_err(io(&sim))?;
    let config = spec.controller_config(&sim)?;
    let opts = dmpwalk_runtime::hil::HilOptions {
        duration: spec.duration,
        pacing: Pacing::Lockstep,
        service_prefix: Some(prefix.to_string()),
        out: Some(dir.to_path_buf()),
        sim_args: Vec::new(),
        lockstep_wait: wait,
        telemetry: match spec.telemetry {
            TelemetryWanted::All => dmpwalk_runtime::telemetry::TelemetryFormats::ALL,
            // The measurement reads the CSV files.
            TelemetryWanted::None | TelemetryWanted::Csv => {
                dmpwalk_runtime::telemetry::TelemetryFormats::CSV
            }
        },
    };
    let summary = run_undisturbed(|| dmpwalk_runtime::hil::run_hil(&config, &opts))?;
    let mut r = TrialRecord::new(spec, dir);
    let c = &mut r.core;
    c.walk_time_s = Some(summary.walk.time);
    c.mean_speed = Some(summary.walk.mean_speed);
    c.sim_time_s = Some(summary.sim_time);
    c.ticks = Some(summary.ticks);
    c.digest = summary.trajectory_digest.clone();
    let merr = |message: String| TrialError::Measure {
        dir: dir.to_path_buf(),
        message,
    };
    let telemetry = dir.join("telemetry.csv");
    let hip = config.stance.hip_height;
    match &spec.analysis {
        Analysis::Walk { cross_x } => {
            let w = analyse_walk(&telemetry, &summary, hip, *cross_x).map_err(merr)?;
            c.crossed = Some(w.crossed);
            c.fell = Some(w.fell);
            c.stopped = Some(w.stopped);
            c.fell_at_x_m = w.fell_at_x;
            c.distance_m = Some(w.distance);
            c.max_tilt_deg = Some(w.peak_tilt_deg);
            c.max_foot_force_n = Some(w.max_foot_force);
            for (name, v) in [
                ("adjust_up", w.raised as f64),
                ("adjust_down", w.lowered as f64),
                ("omega_span", w.omega_span),
                ("ground_left_m", w.ground[0]),
                ("ground_right_m", w.ground[1]),
            ] {
                r.measures.insert(name.into(), Some(v));
            }
        }
        Analysis::Feet(reference) => {
            let f = crate::generalize::measure_feet(dir, reference, hip).map_err(merr)?;
            c.fell = Some(f.fell);
            c.crossed = Some(!f.fell);
            c.distance_m = Some(f.distance);
            c.max_tilt_deg = Some(f.max_tilt_deg);
            for (name, v) in f.measures() {
                r.measures.insert(name.into(), v);
            }
        }
    }
    let drop: &[&str] = match spec.telemetry {
        TelemetryWanted::None => &["telemetry.csv", "feet_target.csv", "feet_measured.csv"],
        TelemetryWanted::Csv | TelemetryWanted::All => &[],
    };
    for f in drop {
        let _ = std::fs::remove_file(dir.join(f));
    }
    Ok(r)
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrialError + '_ {
    move |source| TrialError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What [`Analysis::Walk`] measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkMeasures {
    /// The pelvis reached `cross_x` (or the end), not fallen, still walking.
    pub crossed: bool,
    /// The run summary's fall criterion, or the same criterion while walking.
    pub fell: bool,
    /// A safe stop: standing before the end, not fallen.
    pub stopped: bool,
    /// Pelvis x at the fall (m).
    pub fell_at_x: Option<f64>,
    /// Largest torso tilt while walking (deg).
    pub peak_tilt_deg: f64,
    /// Largest normal force of either sole while walking (N).
    pub max_foot_force: f64,
    /// Pelvis x travelled (m).
    pub distance: f64,
    /// Ground adaptations that raised a foot's planned stance level g − r.
    pub raised: u32,
    /// Ground adaptations that lowered it.
    pub lowered: u32,
    /// max − min of ω while walking (rad/s).
    pub omega_span: f64,
    /// Final ground estimates `[left, right]` (m).
    pub ground: [f64; 2],
}

/// The telemetry columns [`analyse_walk`] reads.
const WALK_COLUMNS: [Field; 15] = [
    Field::Time,
    Field::State,
    Field::Omega,
    Field::Pelvis(0),
    Field::Pelvis(2),
    Field::Tilt,
    Field::Force(Leg::Left),
    Field::Force(Leg::Right),
    Field::AdjustFoot,
    Field::AdjustG(0),
    Field::AdjustG(1),
    Field::AdjustR(0),
    Field::AdjustR(1),
    Field::Ground(Leg::Left),
    Field::Ground(Leg::Right),
];

/// Measures a walk from its telemetry (the uneven-ground experiment's criteria).
pub fn analyse_walk(
    telemetry: &Path,
    summary: &dmpwalk_runtime::control_loop::RunSummary,
    hip_height: f64,
    cross_x: Option<f64>,
) -> Result<WalkMeasures, String> {
    let csv = TelemetryCsv::read(telemetry, &WALK_COLUMNS).map_err(|e| e.to_string())?;
    let [t, state, omega, px, pz, tilt, fl, fr, adj, g_old, g_new, r_old, r_new, gl, gr] =
        WALK_COLUMNS.map(|f| csv.column(f));
    if t.is_empty() {
        return Err(format!("{}: no records", telemetry.display()));
    }
    let state_at = |i: usize| ControllerState::from_wire(state[i] as u32);
    let walking = |i: usize| state_at(i).is_some_and(ControllerState::is_walking);
    let started = (0..t.len()).find(|&i| walking(i));
    let mut peak_tilt = 0.0f64;
    let mut max_force = 0.0f64;
    let mut omega_lo = f64::INFINITY;
    let mut omega_hi = f64::NEG_INFINITY;
    let mut raised = 0;
    let mut lowered = 0;
    let mut fell_at_x = None;
    for i in started.unwrap_or(t.len())..t.len() {
        peak_tilt = peak_tilt.max(tilt[i]);
        max_force = max_force.max(fl[i]).max(fr[i]);
        if state_at(i) == Some(ControllerState::Walk) {
            omega_lo = omega_lo.min(omega[i]);
            omega_hi = omega_hi.max(omega[i]);
        }
        if fell_at_x.is_none() && fallen(pz[i], tilt[i], hip_height) {
            fell_at_x = Some(px[i]);
        }
    }
    // Each adjustment is recorded at the one tick it was made; what it did to the planned
    // stance level g − r tells a higher ground from a lower one (a held foot's release keeps
    // the level).
    for i in 0..t.len() {
        if adj[i] >= 0.0 {
            let change = (g_new[i] - r_new[i]) - (g_old[i] - r_old[i]);
            if change > 1e-6 {
                raised += 1;
            } else if change < -1e-6 {
                lowered += 1;
            }
        }
    }
    let last = t.len() - 1;
    let reached = match cross_x {
        Some(x) => px.iter().cloned().fold(f64::NEG_INFINITY, f64::max) >= x,
        None => true,
    };
    let fell = summary.fell || fell_at_x.is_some();
    let still_walking = walking(last);
    Ok(WalkMeasures {
        crossed: reached && !fell && still_walking,
        fell,
        stopped: !fell && started.is_some() && !still_walking,
        fell_at_x: if fell { fell_at_x } else { None },
        peak_tilt_deg: peak_tilt.to_degrees(),
        max_foot_force: max_force,
        distance: px[last] - px[0],
        raised,
        lowered,
        omega_span: if omega_hi >= omega_lo {
            omega_hi - omega_lo
        } else {
            0.0
        },
        ground: [gl[last], gr[last]],
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn a_disturbed_run_is_run_again_and_an_error_after_three_unless_it_repeats() {
        let quiet = RunSummary::default();
        let gap = RunSummary {
            link_gaps: 1,
            ..RunSummary::default()
        };
        let held = RunSummary {
            peer_held_samples: 40,
            ..RunSummary::default()
        };
        let mut runs = vec![quiet, held.clone(), gap];
        let mut calls = 0;
        let s = run_undisturbed(|| {
            calls += 1;
            Ok(runs.pop().unwrap())
        })
        .unwrap();
        assert_eq!((calls, s.link_gaps, s.peer_held_samples), (3, 0, 0));
        // Stalls at different ticks: different trajectories, an error after three attempts.
        calls = 0;
        let e = run_undisturbed(|| {
            calls += 1;
            Ok(RunSummary {
                trajectory_digest: format!("{calls:016x}"),
                ..held.clone()
            })
        })
        .unwrap_err();
        assert_eq!(calls, STALL_ATTEMPTS);
        let text = e.to_string();
        assert!(
            text.contains("3 attempts") && text.contains("40 samples"),
            "{text}"
        );
        // Two equal and one different: still the machine's.
        calls = 0;
        let e = run_undisturbed(|| {
            calls += 1;
            Ok(RunSummary {
                trajectory_digest: if calls == 2 { "b" } else { "a" }.into(),
                ..held.clone()
            })
        });
        assert!(matches!(e, Err(TrialError::Stalled { .. })), "{e:?}");
        // The same gap and trajectory in every attempt: the run's own, kept.
        calls = 0;
        let own = RunSummary {
            link_gaps: 1,
            samples_rejected: 65,
            trajectory_digest: "0123456789abcdef".into(),
            ..RunSummary::default()
        };
        let s = run_undisturbed(|| {
            calls += 1;
            Ok(own.clone())
        })
        .unwrap();
        assert_eq!(calls, STALL_ATTEMPTS);
        assert_eq!(
            (s.link_gaps, s.trajectory_digest.as_str()),
            (1, "0123456789abcdef")
        );
    }

    pub(crate) fn spec(name: &str) -> TrialSpec {
        TrialSpec {
            version: SPEC_VERSION,
            name: name.into(),
            controller: ControllerSpec {
                file: "/c/walk.toml".into(),
                toml: "robot = \"robot.toml\"\n".into(),
                overrides: Default::default(),
            },
            sim: SimSpec {
                toml: "robot = \"../robot.toml\"\n".into(),
            },
            duration: 10.0,
            seed: 7,
            telemetry: TelemetryWanted::None,
            analysis: Analysis::Walk { cross_x: Some(2.5) },
            params: [("height_m".to_string(), 0.02)].into(),
            tags: [("category".to_string(), "level".to_string())].into(),
        }
    }

    #[test]
    fn the_key_is_the_canonical_hash_and_changes_with_any_field() {
        let a = spec("a");
        let text = serde_json::to_string_pretty(&a).unwrap();
        // Whitespace and key order do not matter.
        let b: TrialSpec = serde_json::from_str(&text).unwrap();
        assert_eq!(a.hash(), b.hash());
        assert_eq!(a.key().len(), KEY_HEX);
        assert!(a.hash().starts_with(&a.key()));
        assert_eq!(a.hash().len(), 64);
        // Floats read back with the same bits (serde_json's float_roundtrip), so a spec the
        // runner wrote has the key it was given.
        let mut f = a.clone();
        for (i, v) in [0.1 + 0.2, 1.0 / 3.0, 0.2143, 2.258e-17, 0.6999533364442371]
            .into_iter()
            .enumerate()
        {
            f.params.insert(format!("p{i}"), v);
        }
        f.duration = 12.0 + 1.5 + 3.0 * 0.15 / 0.3571;
        let back: TrialSpec =
            serde_json::from_str(&serde_json::to_string_pretty(&f).unwrap()).unwrap();
        assert_eq!(back, f);
        assert_eq!(back.hash(), f.hash());
        let mut c = a.clone();
        c.seed = 8;
        assert_ne!(a.hash(), c.hash());
        let mut d = a.clone();
        d.params.insert("height_m".into(), 0.020000000000000004);
        assert_ne!(a.hash(), d.hash());
    }

    #[test]
    fn unknown_fields_and_versions_are_refused() {
        let a = spec("a");
        let mut v = serde_json::to_value(&a).unwrap();
        v["bogus"] = 1.into();
        let e = serde_json::from_value::<TrialSpec>(v)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
        let mut v = serde_json::to_value(&a).unwrap();
        v["analysis"]["extra"] = 1.into();
        assert!(serde_json::from_value::<TrialSpec>(v).is_err());
        let mut b = a.clone();
        b.version = 99;
        let e = b.check().unwrap_err().to_string();
        assert!(e.contains("version") && e.contains("99"), "{e}");
        let mut c = a.clone();
        c.duration = -1.0;
        assert!(c.check().unwrap_err().to_string().contains("duration"));
        let mut d = a;
        d.name = "../x".into();
        assert!(d.check().unwrap_err().to_string().contains("name"));
    }

    #[test]
    fn overrides_merge_tables_and_replace_values() {
        let mut base: toml::Table =
            toml::from_str("[gait.target]\nspeed = 0.2\nclearance = 0.04\n[x]\ny = [1, 2]\n")
                .unwrap();
        let over: toml::Table =
            toml::from_str("[gait.target]\nclearance = 0.06\n[x]\ny = [3]\n").unwrap();
        merge(&mut base, over);
        assert_eq!(base["gait"]["target"]["speed"].as_float(), Some(0.2));
        assert_eq!(base["gait"]["target"]["clearance"].as_float(), Some(0.06));
        assert_eq!(base["x"]["y"].as_array().unwrap().len(), 1);
    }

    #[test]
    fn committed_config_with_overrides_validates_and_refuses_out_of_range() {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/walk.toml");
        let mut s = spec("w");
        s.controller.file = file.clone();
        s.controller.toml = std::fs::read_to_string(&file).unwrap();
        let sim = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sim/flat.toml");
        s.controller.overrides = serde_json::json!({"gait": {"target": {"clearance": 0.06}}})
            .as_object()
            .unwrap()
            .clone();
        let c = s.controller_config(&sim).unwrap();
        assert_eq!(c.gait.target.clearance, 0.06);
        assert_eq!(c.sim.config, sim);
        s.controller.overrides = serde_json::json!({"gait": {"target": {"clearance": 9.0}}})
            .as_object()
            .unwrap()
            .clone();
        let e = s.controller_config(&sim).unwrap_err().to_string();
        assert!(e.contains("gait.target.clearance"), "{e}");
    }
}

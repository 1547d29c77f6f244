//! The controller's configuration: a TOML file parsed into typed structs that reject unknown
//! fields, then validated once into values the loop can trust.
//!
//! Every error names the file, the field (as a dotted path) and, for a value out of range, the
//! allowed range. Paths inside the file are relative to the file's own directory.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use ipc_schema::services::ServiceNames;

pub use dmpwalk_core::gait::task::{LimitError, TaskLimits, TaskUpdate, TaskVariable};
pub use dmpwalk_core::settings::{
    ControllerSettings, GainsConfig, GaitConfig, GaitTarget, ScriptAction, ScriptEvent,
    StanceConfig,
};

/// `stance.hip_height` and `gait.limits.hip_height` (m): from a small imported robot's
/// (`robots/mini`, 0.25 m) to the built-in robot's straight legs and a little beyond.
const HIP_HEIGHT_RANGE: (f64, f64) = (0.1, 0.7);

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read the config: {source}")]
    Read {
        /// The config file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed, a field is unknown or missing, or a value has the wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// The config file.
        file: PathBuf,
        /// toml's message, which names the field and the line.
        message: String,
    },
    /// A value is outside its allowed range.
    #[error("{file}: `{field}` = {value} is out of range (allowed: {allowed})")]
    OutOfRange {
        /// The config file.
        file: PathBuf,
        /// Dotted path of the field.
        field: String,
        /// The value found.
        value: String,
        /// The allowed range, in words.
        allowed: String,
    },
    /// The start-up targets are outside `[gait.limits]` (the check every change of task
    /// variables goes through).
    #[error("{file}: `{field}`: {source}")]
    Task {
        /// The config file.
        file: PathBuf,
        /// The offending value's field (`gait.target.speed`, `stance.hip_height`).
        field: String,
        /// What is wrong.
        source: LimitError,
    },
    /// A referenced file does not exist.
    #[error("{file}: `{field}` names {path}, which does not exist")]
    MissingFile {
        /// The config file.
        file: PathBuf,
        /// Dotted path of the field.
        field: String,
        /// The resolved path.
        path: PathBuf,
    },
}

/// How the loop is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pacing {
    /// Tick on each sensor sample (the sim host steps only when the command arrived):
    /// deterministic and faster than real time.
    Lockstep,
    /// Tick on the wall clock at `rate_hz` with absolute deadlines, as on a robot.
    Realtime,
}

/// `[loop]`: the control loop.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopConfig {
    /// Control rate (Hz); the period is 1/rate.
    pub rate_hz: f64,
    /// Lockstep or realtime.
    pub pacing: Pacing,
    /// A sensor link with no fresh sample for this long is reported lost (ms): `status` shows
    /// it and the monitor logs it; the walk goes on riding through up to `ride_through_ms`.
    pub link_timeout_ms: f64,
    /// The longest gap in the sensor samples the walk rides through (ms): the phase keeps
    /// running and the DMP targets go out on the last good estimate. A longer gap ends in a
    /// safe stop (stance hold, state SAFE_STOP) until samples return and the robot stands up.
    /// The robot side should keep the last command for the same time before its own damping
    /// hold (the sim host's `pacing.command_timeout`). Optional: [`DEFAULT_RIDE_THROUGH_MS`].
    #[serde(default = "default_ride_through_ms")]
    pub ride_through_ms: f64,
    /// How long to wait for the first sensor sample before giving up (s).
    pub connect_timeout_s: f64,
}

/// The default ride-through bound (ms): a few dropped frames of a hardware interface and the
/// scheduling stalls of a loaded machine (up to ~40 ms measured here, issue 16) are ridden
/// through; a robot left without fresh commands for longer than 50 ms (about 1/14 of a step)
/// should be stopped.
pub const DEFAULT_RIDE_THROUGH_MS: f64 = 50.0;

/// The allowed range of `loop.ride_through_ms` (ms): at least one 1 ms period, at most one
/// second (longer, and a blind walk could go a whole step without seeing the robot).
const RIDE_THROUGH_RANGE_MS: (f64, f64) = (1.0, 1000.0);

fn default_ride_through_ms() -> f64 {
    DEFAULT_RIDE_THROUGH_MS
}

/// `[ipc]`
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IpcConfig {
    /// Prefix of every iceoryx2 service name.
    pub service_prefix: String,
}

/// `[sim]`: how `dmpwalk hil` starts the sim host.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// The sim host's own config file.
    pub config: PathBuf,
    /// The Python interpreter of the sim host's environment.
    pub python: PathBuf,
}

/// `[realtime]`: operating-system set-up for the realtime loop.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeConfig {
    /// SCHED_FIFO priority of the control thread (1–99), or 0 to leave the scheduler alone.
    pub fifo_priority: i32,
    /// Lock all memory (mlockall) so the loop never page-faults.
    pub lock_memory: bool,
    /// CPU to pin the control thread to, or -1 for none.
    pub cpu: i32,
}

/// `[daemon]`: how `dmpwalk run` behaves as a service. Optional: the section's absence means
/// the defaults of [`DaemonConfig::default`].
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaemonConfig {
    /// SIGTERM/SIGINT: the longest time from the signal to the exit (s). The walk ramps down,
    /// the robot holds its stance, STOPPING=1 goes to systemd and the process exits within it.
    pub stop_timeout_s: f64,
}

impl Default for DaemonConfig {
    /// A stop within 2 s (the walk's stop ramp takes two steps).
    fn default() -> Self {
        Self {
            stop_timeout_s: 2.0,
        }
    }
}

/// A script file (`dmpwalk hil --script FILE`): `[[script]]` entries only, replacing the
/// config's.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScriptFile {
    script: Vec<ScriptEvent>,
}

/// Reads a script file, validated like the config's `[[script]]`, sorted by time.
pub fn load_script(file: &Path) -> Result<Vec<ScriptEvent>, ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
        file: file.to_path_buf(),
        source,
    })?;
    let raw: ScriptFile = toml::from_str(&text).map_err(|e| ConfigError::Parse {
        file: file.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let c = Checker { file };
    check_script(&c, &raw.script)?;
    let mut script = raw.script;
    script.sort_by(|a, b| a.at.total_cmp(&b.at));
    Ok(script)
}

fn check_script(c: &Checker<'_>, script: &[ScriptEvent]) -> Result<(), ConfigError> {
    for (i, e) in script.iter().enumerate() {
        c.range(&format!("script[{i}].at"), e.at, 0.0, MAX_SCRIPT_TIME)?;
        // Finite here; the limits are the controller's, checked when the event comes.
        for (variable, v) in e.update.given() {
            c.range(
                &format!("script[{i}].{}", variable.name()),
                v,
                f64::MIN,
                f64::MAX,
            )?;
        }
    }
    Ok(())
}

/// The latest time a scripted event may be at (s): about eleven days of running.
const MAX_SCRIPT_TIME: f64 = 1e6;

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    robot: PathBuf,
    #[serde(rename = "loop")]
    loop_: LoopConfig,
    ipc: IpcConfig,
    stance: StanceConfig,
    gains: GainsConfig,
    sim: SimConfig,
    realtime: RealtimeConfig,
    #[serde(default)]
    daemon: DaemonConfig,
    gait: GaitConfig,
    #[serde(default)]
    feedback: Option<dmpwalk_core::feedback::FeedbackConfig>,
    #[serde(default)]
    script: Vec<ScriptEvent>,
}

/// A validated controller configuration.
#[derive(Debug, Clone)]
pub struct Config {
    /// The file it came from.
    pub file: PathBuf,
    /// The robot model file (resolved).
    pub robot: PathBuf,
    /// `[loop]`
    pub loop_: LoopConfig,
    /// `[ipc]`
    pub ipc: IpcConfig,
    /// `[stance]`
    pub stance: StanceConfig,
    /// `[gains]`
    pub gains: GainsConfig,
    /// `[sim]` (paths resolved)
    pub sim: SimConfig,
    /// `[realtime]`
    pub realtime: RealtimeConfig,
    /// `[daemon]`
    pub daemon: DaemonConfig,
    /// `[gait]` (model path resolved)
    pub gait: GaitConfig,
    /// `[feedback]`: balance feedback; absent, every term is off (the open-loop walk).
    pub feedback: dmpwalk_core::feedback::FeedbackConfig,
    /// `[[script]]`, sorted by time.
    pub script: Vec<ScriptEvent>,
}

struct Checker<'a> {
    file: &'a Path,
}

impl Checker<'_> {
    fn range(&self, field: &str, value: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        if value.is_finite() && value >= lo && value <= hi {
            Ok(())
        } else {
            Err(ConfigError::OutOfRange {
                file: self.file.to_path_buf(),
                field: field.to_string(),
                value: value.to_string(),
                allowed: format!("{lo} to {hi}"),
            })
        }
    }

    fn int_range(&self, field: &str, value: i64, lo: i64, hi: i64) -> Result<(), ConfigError> {
        if value >= lo && value <= hi {
            Ok(())
        } else {
            Err(ConfigError::OutOfRange {
                file: self.file.to_path_buf(),
                field: field.to_string(),
                value: value.to_string(),
                allowed: format!("{lo} to {hi}"),
            })
        }
    }

    fn existing(&self, field: &str, rel: &Path) -> Result<PathBuf, ConfigError> {
        let base = self.file.parent().unwrap_or(Path::new("."));
        let path = base.join(rel);
        if path.exists() {
            Ok(path)
        } else {
            Err(ConfigError::MissingFile {
                file: self.file.to_path_buf(),
                field: field.to_string(),
                path,
            })
        }
    }
}

impl Config {
    /// Reads and validates a config file.
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
            file: file.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, file)
    }

    /// Parses and validates config text; `file` names it in errors and anchors relative paths.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Self, ConfigError> {
        let raw: RawConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: file.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let c = Checker { file };
        let l = &raw.loop_;
        c.range("loop.rate_hz", l.rate_hz, 50.0, 10_000.0)?;
        c.range(
            "loop.ride_through_ms",
            l.ride_through_ms,
            RIDE_THROUGH_RANGE_MS.0,
            RIDE_THROUGH_RANGE_MS.1,
        )?;
        // The link is reported lost no later than the walk stops riding through it.
        if !(l.link_timeout_ms >= 1.0 && l.link_timeout_ms <= l.ride_through_ms) {
            return Err(ConfigError::OutOfRange {
                file: file.to_path_buf(),
                field: "loop.link_timeout_ms".into(),
                value: l.link_timeout_ms.to_string(),
                allowed: format!("1 to loop.ride_through_ms = {}", l.ride_through_ms),
            });
        }
        c.range("loop.connect_timeout_s", l.connect_timeout_s, 0.1, 3600.0)?;
        ServiceNames::new(&raw.ipc.service_prefix).map_err(|e| ConfigError::OutOfRange {
            file: file.to_path_buf(),
            field: "ipc.service_prefix".into(),
            value: format!("{:?}", raw.ipc.service_prefix),
            allowed: e.to_string(),
        })?;
        let s = &raw.stance;
        // Down to 0.1 m for small imported robots (issue 18: robots/mini stands at 0.25 m); the
        // robot's own reach is what the leg IK enforces.
        c.range(
            "stance.hip_height",
            s.hip_height,
            HIP_HEIGHT_RANGE.0,
            HIP_HEIGHT_RANGE.1,
        )?;
        c.range("stance.step_width", s.step_width, 0.05, 0.4)?;
        c.range("stance.foot_x", s.foot_x, -0.15, 0.15)?;
        c.range("stance.stand_up_time", s.stand_up_time, 0.1, 30.0)?;
        for (i, (&kp, &kd)) in raw.gains.kp.iter().zip(&raw.gains.kd).enumerate() {
            c.range(&format!("gains.kp[{i}]"), kp, 0.0, 100_000.0)?;
            c.range(&format!("gains.kd[{i}]"), kd, 0.0, 10_000.0)?;
        }
        let r = &raw.realtime;
        c.int_range("realtime.fifo_priority", r.fifo_priority.into(), 0, 99)?;
        c.int_range("realtime.cpu", r.cpu.into(), -1, 1023)?;
        c.range(
            "daemon.stop_timeout_s",
            raw.daemon.stop_timeout_s,
            0.2,
            60.0,
        )?;
        let g = &raw.gait;
        c.range("gait.demo_step_length", g.demo_step_length, 0.02, 0.5)?;
        c.range("gait.demo_step_period", g.demo_step_period, 0.2, 3.0)?;
        c.range("gait.demo_clearance", g.demo_clearance, 0.005, 0.15)?;
        c.range("gait.demo_double_support", g.demo_double_support, 0.0, 0.5)?;
        c.range("gait.start_steps", g.start_steps, 0.5, 20.0)?;
        c.range("gait.stop_steps", g.stop_steps, 0.5, 20.0)?;
        c.range(
            "gait.omega_time_constant",
            g.omega_time_constant,
            0.001,
            10.0,
        )?;
        let lim = &g.limits;
        for (name, [lo, hi], min, max) in [
            ("step_length", lim.step_length, 0.0, 0.5),
            ("speed", lim.speed, 0.0, 2.0),
            ("clearance", lim.clearance, 0.0, 0.2),
            (
                "hip_height",
                lim.hip_height,
                HIP_HEIGHT_RANGE.0,
                HIP_HEIGHT_RANGE.1,
            ),
            ("step_period", lim.step_period, 0.1, 5.0),
        ] {
            c.range(&format!("gait.limits.{name}[0]"), lo, min, max)?;
            c.range(&format!("gait.limits.{name}[1]"), hi, lo, max)?;
        }
        let a = &g.adaptation;
        c.range("gait.adaptation.early_after", a.early_after, 0.0, 1.0)?;
        c.range("gait.adaptation.min_height", a.min_height, 0.0, 0.1)?;
        c.range("gait.adaptation.descent_speed", a.descent_speed, 0.001, 1.0)?;
        c.range("gait.adaptation.max_depth", a.max_depth, 0.0, 0.2)?;
        c.range(
            "gait.adaptation.body_time_constant",
            a.body_time_constant,
            0.001,
            10.0,
        )?;
        c.range("gait.adaptation.max_lift", a.max_lift, 0.0, 0.2)?;
        // The start-up targets go through the operator's check: `[gait.target]` and the
        // stance's hip height within `[gait.limits]`, s/v within its step period range.
        let t = &g.target;
        let start = dmpwalk_core::gait::task::TaskRequest {
            step_length: t.step_length,
            speed: t.speed,
            clearance: t.clearance,
            hip_height: s.hip_height,
            step_width: s.step_width,
        };
        let update = TaskUpdate {
            hip_height: Some(s.hip_height),
            ..t.update()
        };
        lim.apply(&start, &update)
            .map_err(|source| ConfigError::Task {
                file: file.to_path_buf(),
                field: source.field_in(if source.variable() == Some(TaskVariable::HipHeight) {
                    "stance"
                } else {
                    "gait.target"
                }),
                source,
            })?;
        let feedback = raw
            .feedback
            .unwrap_or(dmpwalk_core::feedback::FeedbackConfig::OFF);
        feedback.check().map_err(|e| ConfigError::OutOfRange {
            file: file.to_path_buf(),
            field: format!("feedback.{}", e.field),
            value: e.value.to_string(),
            allowed: format!("{} to {} {}", e.lo, e.hi, e.unit),
        })?;
        check_script(&c, &raw.script)?;
        let mut script = raw.script.clone();
        script.sort_by(|a, b| a.at.total_cmp(&b.at));
        let mut gait = raw.gait.clone();
        if let Some(m) = &raw.gait.model {
            gait.model = Some(c.existing("gait.model", m)?);
        }
        let robot = c.existing("robot", &raw.robot)?;
        let sim = SimConfig {
            config: c.existing("sim.config", &raw.sim.config)?,
            python: {
                let base = file.parent().unwrap_or(Path::new("."));
                let p = &raw.sim.python;
                // A bare name ("python3") is looked up on PATH when the sim host starts.
                if p.components().count() == 1 {
                    p.clone()
                } else {
                    base.join(p)
                }
            },
        };
        Ok(Config {
            file: file.to_path_buf(),
            robot,
            loop_: raw.loop_,
            ipc: raw.ipc,
            stance: raw.stance,
            gains: raw.gains,
            sim,
            realtime: raw.realtime,
            daemon: raw.daemon,
            gait,
            feedback,
            script,
        })
    }

    /// The control period (s).
    pub fn period(&self) -> f64 {
        1.0 / self.loop_.rate_hz
    }

    /// What the controller is built from: the sections the control law reads.
    pub fn settings(&self) -> ControllerSettings {
        ControllerSettings {
            origin: self.file.display().to_string(),
            period: self.period(),
            stance: self.stance.clone(),
            gains: self.gains.clone(),
            gait: self.gait.clone(),
            feedback: self.feedback,
            script: self.script.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn committed() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/stand.toml")
    }

    fn with(edit: impl Fn(String) -> String) -> Result<Config, ConfigError> {
        let f = committed();
        let text = std::fs::read_to_string(&f).unwrap();
        Config::from_toml_str(&edit(text), &f)
    }

    #[test]
    fn committed_config_loads() {
        let c = Config::load(&committed()).unwrap();
        assert_eq!(c.loop_.pacing, Pacing::Lockstep);
        assert!((c.period() - 1e-3).abs() < 1e-15);
    }

    #[test]
    fn unknown_field_is_named() {
        let e = with(|t| t.replace("[stance]", "[stance]\nhip_heigth = 0.5")).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("stand.toml") && m.contains("hip_heigth"), "{m}");
    }

    #[test]
    fn wrong_type_is_named() {
        let e = with(|t| t.replace("rate_hz = 1000.0", "rate_hz = \"fast\"")).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("rate_hz") && m.contains("stand.toml"), "{m}");
    }

    #[test]
    fn out_of_range_names_field_and_range() {
        let e = with(|t| t.replace("hip_height = 0.58", "hip_height = 1.58")).unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("stance.hip_height") && m.contains("1.58") && m.contains("0.1 to 0.7"),
            "{m}"
        );
        let e = with(|t| t.replace("fifo_priority = 0", "fifo_priority = 120")).unwrap_err();
        assert!(e.to_string().contains("realtime.fifo_priority"), "{e}");
    }

    #[test]
    fn missing_file_is_named() {
        let e = with(|t| t.replace("robot = \"robot.toml\"", "robot = \"nope.toml\"")).unwrap_err();
        assert!(matches!(e, ConfigError::MissingFile { .. }), "{e}");
        let e = Config::load(Path::new("/nonexistent/x.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/x.toml"), "{e}");
    }

    #[test]
    fn daemon_section_is_optional_and_checked() {
        let c = with(|t| t.replace("stop_timeout_s = 2.0", "stop_timeout_s = 5.0")).unwrap();
        assert_eq!(c.daemon.stop_timeout_s, 5.0);
        let start = |t: &str| t.find("[daemon]").unwrap();
        let c = with(|t| {
            let a = start(&t);
            let b = a + t[a..].find("\n\n").unwrap();
            format!("{}{}", &t[..a], &t[b..])
        })
        .unwrap();
        assert_eq!(c.daemon.stop_timeout_s, 2.0);
        let e = with(|t| t.replace("stop_timeout_s = 2.0", "stop_timeout_s = 0.0")).unwrap_err();
        assert!(e.to_string().contains("daemon.stop_timeout_s"), "{e}");
    }

    #[test]
    fn ride_through_is_optional_checked_and_bounds_the_link_timeout() {
        const COMMITTED: &str = "ride_through_ms = 50.0";
        let set = |v: &str| with(|t| t.replace(COMMITTED, &format!("ride_through_ms = {v}")));
        assert_eq!(set("80.0").unwrap().loop_.ride_through_ms, 80.0);
        // Optional: without it, the default.
        let c = with(|t| t.replace(COMMITTED, "")).unwrap();
        assert_eq!(c.loop_.ride_through_ms, DEFAULT_RIDE_THROUGH_MS);
        for bad in ["0.5", "5000.0", "nan"] {
            let m = set(bad).unwrap_err().to_string();
            assert!(
                m.contains("loop.ride_through_ms") && m.contains("1 to 1000"),
                "{bad}: {m}"
            );
        }
        let m = set("10.0").unwrap_err().to_string();
        assert!(
            m.contains("loop.link_timeout_ms") && m.contains("loop.ride_through_ms = 10"),
            "{m}"
        );
        let e = with(|t| t.replace(COMMITTED, "ride_through = 50.0")).unwrap_err();
        assert!(e.to_string().contains("ride_through"), "{e}");
    }

    #[test]
    fn committed_configs_ride_through_as_long_as_their_sim_host_keeps_the_command() {
        // The sim host (the robot's side) holds the last command for its `command_timeout`
        // before its damping hold: the same bound, or a gap the controller rides through
        // would meet a robot that has already gone limp.
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut checked = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            // Hidden files are the tests' and benchmarks' variants.
            if path
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
            {
                continue;
            }
            let Ok(c) = Config::load(&path) else { continue };
            let sim: toml::Value =
                toml::from_str(&std::fs::read_to_string(&c.sim.config).unwrap()).unwrap();
            let timeout = sim["pacing"]["command_timeout"].as_float().unwrap();
            assert_eq!(
                timeout * 1e3,
                c.loop_.ride_through_ms,
                "{}: ride_through_ms against {}'s command_timeout",
                path.display(),
                c.sim.config.display()
            );
            checked += 1;
        }
        assert!(checked >= 2, "{checked} controller configs found");
    }

    #[test]
    fn bad_prefix_is_refused() {
        let e = with(|t| t.replace("service_prefix = \"dmpwalk\"", "service_prefix = \"a/b\""))
            .unwrap_err();
        assert!(e.to_string().contains("ipc.service_prefix"), "{e}");
    }

    fn feedback_config() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/walk_feedback.toml")
    }

    fn with_feedback(edit: impl Fn(String) -> String) -> Result<Config, ConfigError> {
        let f = feedback_config();
        let text = std::fs::read_to_string(&f).unwrap();
        Config::from_toml_str(&edit(text), &f)
    }

    #[test]
    fn the_feedback_config_is_walk_toml_with_feedback() {
        // One walk, two files: everything but `[feedback]` must stay the same.
        let walk = Config::load(&committed().with_file_name("walk.toml")).unwrap();
        let fb = Config::load(&feedback_config()).unwrap();
        assert!(!walk.feedback.any() && fb.feedback.any());
        assert_eq!(
            walk.settings().stance.hip_height,
            fb.settings().stance.hip_height
        );
        let strip = |c: &Config| {
            let mut s = c.settings();
            s.origin.clear();
            s.feedback = dmpwalk_core::feedback::FeedbackConfig::OFF;
            format!("{s:?}")
        };
        assert_eq!(strip(&walk), strip(&fb));
        assert_eq!(format!("{:?}", walk.gains), format!("{:?}", fb.gains));
        // And as text, comments included, but for the files' opening comment, blank lines and
        // `[feedback]` (from its comment to the next section outside it), so an edit of
        // walk.toml that the feedback file misses fails here.
        let text = |file: &Path| {
            let t = std::fs::read_to_string(file).unwrap();
            let mut out = Vec::new();
            let mut in_feedback = false;
            for line in t.lines().skip_while(|l| l.starts_with('#')) {
                if line.starts_with("# Balance feedback") || line.starts_with("[feedback") {
                    in_feedback = true;
                } else if line.starts_with('[') || line.starts_with("# A scripted") {
                    in_feedback = false;
                }
                if !in_feedback && !line.trim().is_empty() {
                    out.push(line.to_string());
                }
            }
            out
        };
        let w = text(&committed().with_file_name("walk.toml"));
        let f = text(&feedback_config());
        assert!(w.len() > 50, "walk.toml read: {} lines", w.len());
        assert_eq!(
            w, f,
            "walk.toml and walk_feedback.toml differ outside [feedback]"
        );
    }

    #[test]
    fn feedback_fields_are_strict_and_ranged() {
        let e =
            with_feedback(|t| t.replace("sample_share = 0.5", "sample_share = 0.5\nsampel = 1"))
                .unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("walk_feedback.toml") && m.contains("sampel"),
            "{m}"
        );
        let e = with_feedback(|t| t.replace("gain = [0.3, 0.3]", "gain = [0.3, 4.5]")).unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("walk_feedback.toml")
                && m.contains("feedback.placement.gain[1]")
                && m.contains("4.5")
                && m.contains("0 to 3 m/m"),
            "{m}"
        );
        let e = with_feedback(|t| t.replace("still_rate = 0.2", "still_rate = -1.0")).unwrap_err();
        assert!(e.to_string().contains("feedback.ground.still_rate"), "{e}");
        // A sub-section left out is refused: no silent defaults for gains.
        let e = with_feedback(|t| {
            let a = t.find("[feedback.phase]").unwrap();
            let b = a + t[a..].find("[feedback.ground]").unwrap();
            format!("{}{}", &t[..a], &t[b..])
        })
        .unwrap_err();
        assert!(e.to_string().contains("phase"), "{e}");
        // Out of range while switched off is refused too: the file is wrong either way.
        let e = with_feedback(|t| t.replace("window = 0.6", "window = 9.0")).unwrap_err();
        assert!(e.to_string().contains("feedback.phase.window"), "{e}");
        // The join gate's threshold: ranged, and required.
        let e = with_feedback(|t| t.replace("hold_from = 0.006", "hold_from = 0.2")).unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("walk_feedback.toml")
                && m.contains("feedback.ground.hold_from")
                && m.contains("0.2"),
            "{m}"
        );
        let e = with_feedback(|t| {
            let a = t.find("\nhold_from = 0.006").unwrap();
            let b = a + 1 + t[a + 1..].find('\n').unwrap();
            format!("{}{}", &t[..a], &t[b..])
        })
        .unwrap_err();
        assert!(e.to_string().contains("hold_from"), "{e}");
        // The walk's time while a stance sole tips back: a share of real time, never 0.
        let e = with_feedback(|t| t.replace("tip_time_share = 0.3", "tip_time_share = 0.0"))
            .unwrap_err();
        assert!(
            e.to_string().contains("feedback.ground.tip_time_share"),
            "{e}"
        );
        // And while a foot searches for lower ground: at most 3 times real time.
        let e = with_feedback(|t| t.replace("search_time_share = 1.5", "search_time_share = 3.5"))
            .unwrap_err();
        assert!(
            e.to_string().contains("feedback.ground.search_time_share"),
            "{e}"
        );
    }
}

//! `dmpwalk`: the controller daemon and its tools.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use dmpwalk_core::gait::task::TaskUpdate;
use dmpwalk_runtime::config::{Config, Pacing};
use dmpwalk_runtime::control_loop::LockstepWait;
use dmpwalk_runtime::files::{LoadFile, SaveFile};
use dmpwalk_runtime::hil::{format_summary, run_hil, HilOptions};

/// Exit code of a refused configuration or command line (nothing was started).
const EXIT_CONFIG: u8 = 2;

/// How long `start`, `stop`, `set` and `status` wait for a running controller's answer: it
/// serves requests every 10 ticks and publishes its status at 50 Hz.
const OPERATOR_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

#[derive(Parser)]
#[command(
    name = "dmpwalk",
    version,
    about = "Realtime biped walking with rhythmic DMPs learned in task space"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

/// How a sweep's trials run.
#[derive(clap::Args, Clone, Debug)]
struct SweepArgs {
    /// Worker processes running trials at once (default: the number of cores; a lockstep
    /// trial's two processes take turns on one).
    #[arg(long, value_parser = dmpwalk_lab::sweep::parse_jobs, allow_hyphen_values = true)]
    jobs: Option<std::num::NonZeroUsize>,
    /// Run each trial as a Ray task on the cluster whose head is at ADDRESS (HOST:PORT, or
    /// `auto`: RAY_ADDRESS or the cluster started on this machine) instead of the local pool.
    #[arg(long, value_name = "ADDRESS", conflicts_with = "jobs")]
    ray: Option<String>,
    /// Skip the trials already in the output's results file (same spec hash).
    #[arg(long)]
    resume: bool,
}

impl SweepArgs {
    fn options(
        &self,
        results: PathBuf,
        trials_dir: PathBuf,
        prefix: String,
        label: &str,
    ) -> Result<dmpwalk_lab::sweep::SweepOptions, ExitCode> {
        let exe = std::env::current_exe()
            .map_err(|e| fail(&format!("cannot find this program's path: {e}")))?;
        Ok(dmpwalk_lab::sweep::SweepOptions {
            results,
            trials_dir,
            jobs: self.jobs.unwrap_or_else(dmpwalk_lab::sweep::default_jobs),
            resume: self.resume,
            ray: self.ray.clone(),
            prefix,
            exe,
            label: label.to_string(),
        })
    }
}

/// The exit code of an interrupted sweep (as a shell reports SIGINT).
const EXIT_INTERRUPTED: u8 = 130;

fn sweep_failed(e: &dmpwalk_lab::sweep::SweepError) -> ExitCode {
    eprintln!("dmpwalk: {e}");
    match e {
        dmpwalk_lab::sweep::SweepError::Interrupted { .. } => ExitCode::from(EXIT_INTERRUPTED),
        e if e.is_refusal() => ExitCode::from(EXIT_CONFIG),
        _ => ExitCode::FAILURE,
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Start the MuJoCo sim host and the controller as two processes, run, stop both, summarise.
    Hil {
        /// Controller config (TOML).
        #[arg(long)]
        config: PathBuf,
        /// Duration: simulated seconds in lockstep, wall-clock seconds with --realtime.
        #[arg(long)]
        duration: f64,
        /// Pace both processes by the wall clock at the control rate instead of lockstep.
        #[arg(long)]
        realtime: bool,
        /// Service-name prefix (default: the config's).
        #[arg(long)]
        service_prefix: Option<String>,
        /// Directory for summary.json and the telemetry files.
        #[arg(long)]
        out: Option<PathBuf>,
        /// A script of timed operator actions (`[[script]]` entries) replacing the config's.
        #[arg(long)]
        script: Option<PathBuf>,
        /// Telemetry files written into --out.
        #[arg(long, value_enum, default_value_t = TelemetryChoice::All, requires = "out")]
        telemetry: TelemetryChoice,
        /// How the lockstep loop waits for the sim host: `poll` (spin, the fastest with a core
        /// per process) or `block` (sleep on its wake-ups: a trial per core). Same run either way.
        #[arg(long, value_name = "poll|block", default_value_t = LockstepWait::Poll)]
        lockstep_wait: LockstepWait,
    },
    /// Run the controller in the foreground next to a separately started sim host or robot.
    Run {
        /// Controller config (TOML).
        #[arg(long)]
        config: PathBuf,
        /// Service-name prefix (default: the config's).
        #[arg(long)]
        service_prefix: Option<String>,
        /// Tick on the wall clock (default: the config's pacing).
        #[arg(long)]
        realtime: bool,
        /// Give up after this many seconds without a first sensor sample (default: the config's).
        #[arg(long)]
        connect_timeout: Option<f64>,
        /// Stop after this many seconds (default: run until SIGTERM/SIGINT).
        #[arg(long)]
        duration: Option<f64>,
        /// Directory for summary.json and the telemetry files.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Telemetry files written into --out.
        #[arg(long, value_enum, default_value_t = TelemetryChoice::All, requires = "out")]
        telemetry: TelemetryChoice,
    },
    /// Validate a controller config without starting anything.
    CheckConfig {
        /// Controller config (TOML).
        file: PathBuf,
    },
    /// Write a demonstration (both feet in the hip frame) from the reference walking pattern.
    Demo {
        #[command(flatten)]
        task: TaskArgs,
        /// Lateral distance between the feet (m).
        #[arg(long, default_value_t = 0.18)]
        step_width: f64,
        /// Double-support fraction of a step.
        #[arg(long, default_value_t = 0.0)]
        double_support: f64,
        /// Gait cycles to write.
        #[arg(long, default_value_t = 1)]
        periods: u32,
        /// Sample rate (Hz).
        #[arg(long, default_value_t = 1000.0)]
        rate: f64,
        /// Robot model (for the centre-of-mass height of the pendulum).
        #[command(flatten)]
        robot: RobotArgs,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
    },
    /// Learn the six DMPs from one demonstration CSV, or a multi-demonstration model from 2 to
    /// 5 of them (repeat --demo).
    Learn {
        /// Demonstration CSV (t,left_x,left_y,left_z,right_x,right_y,right_z); repeat for a
        /// multi-demonstration model (2 to 5, at different step periods and lengths).
        #[arg(long, required = true)]
        demo: Vec<PathBuf>,
        /// The gait cycle's period (s); default: found from the file. With several --demo, give
        /// it once per demonstration, in the same order, or not at all.
        #[arg(long)]
        period: Vec<f64>,
        /// Bridge runs of up to MAX_ROWS missing or non-finite foot values per column (default
        /// 10) by interpolation, listing each; without it such rows are refused.
        #[arg(long, value_name = "MAX_ROWS", num_args = 0..=1)]
        fill: Option<Option<usize>>,
        /// Number of basis functions N.
        #[arg(long, default_value_t = 50)]
        basis: usize,
        /// The robot model to record in the model (its provenance), so that `rollout` and the
        /// controller find it from any directory.
        #[command(flatten)]
        robot: RobotArgs,
        /// Output model (TOML).
        #[arg(long)]
        out: PathBuf,
    },
    /// Generalise a learned model to other task variables and roll it out.
    Rollout {
        /// Learned model (TOML).
        #[arg(long)]
        model: PathBuf,
        #[command(flatten)]
        task: TaskArgs,
        /// Gait cycles to roll out.
        #[arg(long, default_value_t = 2)]
        periods: u32,
        /// Robot model (for the pendulum's sway); default: the model's provenance.robot.
        #[command(flatten)]
        robot: RobotArgs,
        /// Output CSV.
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw a demonstration against a DMP rollout over one period (the paper's Fig. 1 and 2).
    Plot {
        /// Demonstration CSV.
        #[arg(long)]
        demo: PathBuf,
        /// Rollout CSV.
        #[arg(long)]
        traj: PathBuf,
        /// Controller config whose `[sim] python` (the sim host's environment) draws the figure.
        #[arg(long, default_value = "configs/walk.toml")]
        config: PathBuf,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
    },
    /// Reproduce the paper's Fig. 3: generalisation over step length x speed.
    Generalize {
        /// Experiment config.
        #[arg(long, default_value = "configs/generalize.toml")]
        config: PathBuf,
        /// Output directory (errors.csv, fig3.png, summary.md).
        #[arg(long)]
        out: PathBuf,
        /// Also walk every grid point in lockstep HIL and measure the simulated feet.
        #[arg(long)]
        sim: bool,
        /// A learned model (e.g. of several demonstrations, `learn --demo a.csv --demo b.csv
        /// ...`) whose kinematic grid is written beside the single demonstration's
        /// (errors_model.csv, fig3_model.png, a section of summary.md); with --sim its grid is
        /// walked too, the controller's `[gait] model` set to it (results_model.csv).
        #[arg(long)]
        model: Option<PathBuf>,
        #[command(flatten)]
        sweep: SweepArgs,
    },
    /// Reproduce the paper's Fig. 4: walk over a sweep of step heights, with and without the
    /// ground adaptation, in lockstep HIL.
    Uneven {
        /// Experiment config.
        #[arg(long, default_value = "configs/uneven.toml")]
        config: PathBuf,
        /// Output directory (uneven.csv, summary.md, fig4.png, runs/).
        #[arg(long)]
        out: PathBuf,
        /// Service-name prefix of the runs (each run appends its index).
        #[arg(long)]
        service_prefix: Option<String>,
        #[command(flatten)]
        sweep: SweepArgs,
    },
    /// A seeded Monte Carlo over terrain and disturbances, feedback off and on (issue 15.3).
    Robustness {
        /// The protocol.
        #[arg(long, default_value = "configs/robustness.toml")]
        config: PathBuf,
        /// Output directory (results.csv, trials.csv, summary.md, robustness.png, trials/).
        #[arg(long)]
        out: PathBuf,
        /// Draws per category (default: the config's).
        #[arg(long, allow_hyphen_values = true)]
        trials: Option<i64>,
        /// The draws' seed (default: the config's).
        #[arg(long)]
        seed: Option<u64>,
        /// Service-name prefix of the trials (each appends its index).
        #[arg(long)]
        service_prefix: Option<String>,
        /// Run no trial: compute summary.md, figure.csv and robustness.png into --out from
        /// TRIALS_CSV, a trials.csv this protocol (with these --trials and --seed) wrote, or its
        /// results.csv (then trials.csv too; an interrupted run has only that). `make reports`
        /// reports docs/data/robustness/trials.csv this way.
        #[arg(long, value_name = "TRIALS_CSV",
              conflicts_with_all = ["service_prefix", "jobs", "ray", "resume"])]
        report: Option<PathBuf>,
        #[command(flatten)]
        sweep: SweepArgs,
    },
    /// Run a list of trial specs through the runner into DIR/results.csv (DIR/trials/<name>/).
    Sweep {
        /// The specs: a JSON array or JSON lines, one `dmpwalk_lab::trial::TrialSpec` each.
        #[arg(long)]
        specs: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Service-name prefix of the trials (each appends its index).
        #[arg(long)]
        service_prefix: Option<String>,
        #[command(flatten)]
        sweep: SweepArgs,
    },
    /// Run one trial (a lockstep HIL run) from its JSON spec and write its record.
    Trial {
        /// The trial's spec (JSON, see `dmpwalk_lab::trial::TrialSpec`).
        #[arg(long)]
        spec: PathBuf,
        /// The trial's directory: sim.toml, record.json, summary.json, telemetry kept.
        #[arg(long)]
        out: PathBuf,
        /// Service-name prefix (default: `trial-<key>-<pid>`).
        #[arg(long)]
        service_prefix: Option<String>,
        /// Stop as on SIGTERM (no record) when process PID, the one that started this trial,
        /// ends (Linux's parent-death signal).
        #[arg(long, value_name = "PID")]
        parent_pid: Option<u32>,
        /// How the lockstep loop waits for the sim host: `poll` (spin, the fastest with a core
        /// per process) or `block` (sleep on its wake-ups: a trial per core). Same run either way.
        #[arg(long, value_name = "poll|block", default_value_t = LockstepWait::Poll)]
        lockstep_wait: LockstepWait,
    },
    /// Start walking (a running controller).
    Start {
        #[command(flatten)]
        ipc: IpcArgs,
    },
    /// Stop walking and stand (a running controller).
    Stop {
        #[command(flatten)]
        ipc: IpcArgs,
    },
    /// Change target task variables of a running controller.
    Set {
        #[command(flatten)]
        task: TaskArgs,
        #[command(flatten)]
        ipc: IpcArgs,
    },
    /// Show a running controller's state at a glance.
    Status {
        #[command(flatten)]
        ipc: IpcArgs,
    },
    /// Print the wire schema (the generated Python mirror or a JSON layout summary), or the
    /// robot model's rules for the sim host.
    Schema {
        /// Print the Python ctypes module (sim_host/src/sim_host/wire.py).
        #[arg(long, conflicts_with_all = ["json", "robot_limits"])]
        python: bool,
        /// Print the JSON layout summary.
        #[arg(long, conflicts_with = "robot_limits")]
        json: bool,
        /// Print robot.toml's numeric rules as Python (sim_host/src/sim_host/simulation/robot_limits.py).
        #[arg(long)]
        robot_limits: bool,
    },
    /// Bring your own robot: make a robot file from a model.
    Robot {
        #[command(subcommand)]
        command: RobotCmd,
    },
}

#[derive(Subcommand)]
enum RobotCmd {
    /// A robot file from your MJCF and a map naming the pelvis, each leg's six joints (hip yaw,
    /// hip roll, hip pitch, knee, ankle pitch, ankle roll) and soles: checks the legs' structure
    /// and writes the robot file with the model's path and hash.
    Import {
        /// The MJCF model.
        #[arg(long)]
        mjcf: PathBuf,
        /// The map (MAP.toml).
        #[arg(long)]
        map: PathBuf,
        /// The robot file to write.
        #[arg(long)]
        out: PathBuf,
        /// Compare the controller's FK with MuJoCo's at this many random configurations.
        #[arg(long)]
        fk_samples: Option<usize>,
        /// Seed of the FK samples.
        #[arg(long, default_value_t = 1, requires = "fk_samples")]
        seed: u64,
        /// Controller config whose `[sim] python` (the sim host's environment) runs the importer.
        #[arg(long, default_value = "configs/walk.toml")]
        config: PathBuf,
    },
    /// Print stance, servo and gait defaults scaled to a robot from the built-in walk (TOML to
    /// paste into a controller config).
    Defaults {
        /// The robot file.
        #[arg(long)]
        robot: PathBuf,
    },
}

/// The robot model of an offline tool: `--robot FILE`, or the `robot` of a controller config
/// (`--config FILE`); without either, the model's provenance, then `configs/robot.toml` under
/// the working directory (see `dmpwalk_lab::tools::RobotLookup`).
#[derive(clap::Args, Clone, Debug)]
struct RobotArgs {
    /// Robot model (TOML).
    #[arg(long)]
    robot: Option<PathBuf>,
    /// A controller config whose robot model to use.
    #[arg(long, conflicts_with = "robot")]
    config: Option<PathBuf>,
}

impl RobotArgs {
    fn lookup<'a>(
        &'a self,
        model: Option<(&'a std::path::Path, Option<&'a str>)>,
    ) -> dmpwalk_lab::tools::RobotLookup<'a> {
        dmpwalk_lab::tools::RobotLookup {
            robot: self.robot.as_deref(),
            config: self.config.as_deref(),
            model,
        }
    }
}

/// Which telemetry files `dmpwalk run --out` and `dmpwalk hil --out` write.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum TelemetryChoice {
    /// telemetry.mcap and the CSV files.
    All,
    /// telemetry.mcap only.
    Mcap,
    /// telemetry.csv, feet_target.csv and feet_measured.csv only.
    Csv,
    /// no telemetry (summary.json only).
    None,
}

impl TelemetryChoice {
    fn formats(self) -> dmpwalk_runtime::telemetry::TelemetryFormats {
        dmpwalk_runtime::telemetry::TelemetryFormats {
            csv: matches!(self, Self::All | Self::Csv),
            mcap: matches!(self, Self::All | Self::Mcap),
        }
    }
}

/// Task variables on the command line. Values may start with a hyphen (`-1`, `-inf`): a
/// number out of range is the controller's (or the tool's) to refuse, with the allowed range,
/// not the argument parser's.
#[derive(clap::Args, Clone, Copy)]
struct TaskArgs {
    /// Step length (m).
    #[arg(long, allow_hyphen_values = true)]
    step_length: Option<f64>,
    /// Forward speed (m/s).
    #[arg(long, allow_hyphen_values = true)]
    speed: Option<f64>,
    /// Swing foot clearance (m).
    #[arg(long, allow_hyphen_values = true)]
    clearance: Option<f64>,
    /// Hip height (m).
    #[arg(long, allow_hyphen_values = true)]
    hip_height: Option<f64>,
}

impl TaskArgs {
    /// The values as given, unchecked: `dmpwalk set` sends them to the controller, whose range
    /// check answers NaN, infinities and out-of-range values with the allowed range.
    fn raw(&self) -> TaskUpdate {
        TaskUpdate {
            step_length: self.step_length,
            speed: self.speed,
            clearance: self.clearance,
            hip_height: self.hip_height,
        }
    }

    /// The change for an offline tool (no controller to ask): each given value finite.
    fn update(&self) -> Result<TaskUpdate, String> {
        let update = self.raw();
        for (variable, v) in update.given() {
            if !v.is_finite() {
                let flag = variable.name().replace('_', "-");
                return Err(format!("--{flag} must be a finite number, got {v}"));
            }
        }
        Ok(update)
    }
}

/// Where the running controller is.
#[derive(clap::Args, Clone)]
struct IpcArgs {
    /// Service-name prefix of the controller.
    #[arg(long, default_value = ipc_schema::services::DEFAULT_PREFIX)]
    service_prefix: String,
}

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("DMPWALK_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}

fn load_config(path: &std::path::Path) -> Result<Config, ExitCode> {
    Config::load(path).map_err(|e| {
        eprintln!("dmpwalk: {e}");
        ExitCode::from(EXIT_CONFIG)
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging();
    match cli.command {
        Cmd::Hil {
            config,
            duration,
            realtime,
            service_prefix,
            out,
            script,
            telemetry,
            lockstep_wait,
        } => {
            let mut cfg = match load_config(&config) {
                Ok(c) => c,
                Err(code) => return code,
            };
            if let Some(path) = script {
                match dmpwalk_runtime::config::load_script(&path) {
                    Ok(s) => cfg.script = s,
                    Err(e) => return usage(&e.to_string()),
                }
            }
            if let Err(code) = seconds("--duration", Some(duration))
                .and_then(|()| service_prefix.as_deref().map_or(Ok(()), prefix_ok))
            {
                return code;
            }
            let pacing = if realtime {
                Pacing::Realtime
            } else {
                cfg.loop_.pacing
            };
            let opts = HilOptions {
                duration,
                pacing,
                service_prefix,
                out: out.clone(),
                sim_args: Vec::new(),
                telemetry: telemetry.formats(),
                lockstep_wait,
            };
            match run_hil(&cfg, &opts) {
                Ok(summary) => {
                    println!("{}", format_summary(&summary, cfg.stance.hip_height));
                    if let Some(dir) = out {
                        println!("summary written to {}", dir.join("summary.json").display());
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("dmpwalk hil: {e}");
                    match e {
                        dmpwalk_runtime::hil::HilError::SimHostExited { code: Some(2), .. } => {
                            ExitCode::from(EXIT_CONFIG)
                        }
                        _ => ExitCode::FAILURE,
                    }
                }
            }
        }
        Cmd::Run {
            config,
            service_prefix,
            realtime,
            connect_timeout,
            duration,
            out,
            telemetry,
        } => {
            let cfg = match load_config(&config) {
                Ok(c) => c,
                Err(code) => return code,
            };
            if let Err(code) = seconds("--connect-timeout", connect_timeout)
                .and_then(|()| seconds("--duration", duration))
                .and_then(|()| service_prefix.as_deref().map_or(Ok(()), prefix_ok))
            {
                return code;
            }
            let formats = telemetry.formats();
            let opts = dmpwalk_runtime::daemon::DaemonOptions {
                service_prefix,
                pacing: realtime.then_some(Pacing::Realtime),
                connect_timeout,
                duration,
                out: out.clone().filter(|_| formats.csv || formats.mcap),
                telemetry: formats,
            };
            match dmpwalk_runtime::daemon::run_daemon(&cfg, &opts) {
                Ok(summary) => {
                    println!("{}", format_summary(&summary, cfg.stance.hip_height));
                    if let Some(dir) = out {
                        if let Err(e) = dmpwalk_runtime::hil::write_summary(&dir, &summary) {
                            eprintln!("dmpwalk run: {e}");
                            return ExitCode::FAILURE;
                        }
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("dmpwalk run: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Cmd::CheckConfig { file } => match load_config(&file) {
            Ok(cfg) => match dmpwalk_core::robot::RobotModel::load(&cfg.robot) {
                Ok(robot) => match dmpwalk_runtime::stack::build_controller(&cfg, &robot) {
                    Ok(_) => {
                        println!("{}: ok", file.display());
                        ExitCode::SUCCESS
                    }
                    Err(e) => {
                        eprintln!("dmpwalk: {e}");
                        ExitCode::from(EXIT_CONFIG)
                    }
                },
                Err(e) => {
                    eprintln!("dmpwalk: {e}");
                    ExitCode::from(EXIT_CONFIG)
                }
            },
            Err(code) => code,
        },
        Cmd::Demo {
            task,
            step_width,
            double_support,
            periods,
            rate,
            robot,
            out,
        } => {
            let over = match task.update() {
                Ok(o) => o,
                Err(e) => return usage(&e),
            };
            let robot = match dmpwalk_lab::tools::find_robot(&robot.lookup(None)) {
                Ok(r) => r.model,
                Err(e) => return usage(&e.to_string()),
            };
            let params = match dmpwalk_lab::tools::pattern_parameters(
                &robot,
                &over,
                step_width,
                double_support,
            ) {
                Ok(p) => p,
                Err(e) => return usage(&e.to_string()),
            };
            match dmpwalk_lab::tools::write_demonstration(params, periods, rate, &out) {
                Ok(demo) => {
                    println!(
                        "wrote {} samples ({} cycles of {:.4} s) to {}",
                        demo.len(),
                        periods,
                        params.cycle_period(),
                        out.display()
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => fail(&e.to_string()),
            }
        }
        Cmd::Learn {
            demo,
            period,
            fill,
            basis,
            robot,
            out,
        } => learn(&demo, &period, fill, basis, &robot, &out),
        Cmd::Rollout {
            model,
            task,
            periods,
            robot,
            out,
        } => rollout(&model, &task, periods, &robot, &out),
        Cmd::Robot {
            command:
                RobotCmd::Import {
                    mjcf,
                    map,
                    out,
                    fk_samples,
                    seed,
                    config,
                },
        } => robot_import(&mjcf, &map, &out, fk_samples.map(|n| (n, seed)), &config),
        Cmd::Robot {
            command: RobotCmd::Defaults { robot },
        } => match dmpwalk_core::robot::RobotModel::load(&robot) {
            Ok(model) => {
                print!(
                    "{}",
                    dmpwalk_core::gait::defaults::GaitDefaults::for_robot(&model).to_toml()
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("dmpwalk robot defaults: {e}");
                ExitCode::from(EXIT_CONFIG)
            }
        },
        Cmd::Plot {
            demo,
            traj,
            config,
            out,
        } => plot(&demo, &traj, &config, &out),
        Cmd::Generalize {
            config,
            out,
            sim,
            model,
            sweep,
        } => generalize(&config, &out, sim, model.as_deref(), &sweep),
        Cmd::Uneven {
            config,
            out,
            service_prefix,
            sweep,
        } => uneven(&config, &out, service_prefix, &sweep),
        Cmd::Trial {
            spec,
            out,
            service_prefix,
            parent_pid,
            lockstep_wait,
        } => trial(&spec, &out, service_prefix, parent_pid, lockstep_wait),
        Cmd::Sweep {
            specs,
            out,
            service_prefix,
            sweep,
        } => sweep_specs(&specs, &out, service_prefix, &sweep),
        Cmd::Robustness {
            config,
            out,
            trials,
            seed,
            report: Some(file),
            ..
        } => robustness_report(&config, &out, trials, seed, &file),
        Cmd::Robustness {
            config,
            out,
            trials,
            seed,
            service_prefix,
            report: None,
            sweep,
        } => robustness(&config, &out, trials, seed, service_prefix, &sweep),
        Cmd::Start { ipc } => operator(&ipc, ipc_schema::gait_request_kind::START, None),
        Cmd::Stop { ipc } => operator(&ipc, ipc_schema::gait_request_kind::STOP, None),
        Cmd::Set { task, ipc } => {
            operator(&ipc, ipc_schema::gait_request_kind::SET, Some(task.raw()))
        }
        Cmd::Status { ipc } => status(&ipc),
        Cmd::Schema {
            python,
            json,
            robot_limits,
        } => {
            if python {
                print!("{}", ipc_schema::python_module());
            } else if json {
                print!("{}", ipc_schema::schema_json());
            } else if robot_limits {
                print!("{}", dmpwalk_core::robot::robot_limits_python());
            } else {
                eprintln!("dmpwalk schema: give --python, --json or --robot-limits");
                return ExitCode::from(EXIT_CONFIG);
            }
            ExitCode::SUCCESS
        }
    }
}

/// `dmpwalk learn`.
fn learn(
    demos: &[PathBuf],
    periods: &[f64],
    fill: Option<Option<usize>>,
    basis: usize,
    robot: &RobotArgs,
    out: &std::path::Path,
) -> ExitCode {
    use dmpwalk_core::gait::demo_csv::FillPolicy;
    let params = dmpwalk_core::dmp::DmpParams::with_basis_count(basis);
    if let Err(e) = params.validate() {
        return usage(&format!("--basis {basis}: {e}"));
    }
    if !periods.is_empty() && periods.len() != demos.len() {
        return usage(&format!(
            "{} --period for {} --demo: give one per demonstration, in the same order, or none",
            periods.len(),
            demos.len()
        ));
    }
    let fill = match fill {
        None => None,
        Some(None) => Some(FillPolicy::DEFAULT),
        Some(Some(0)) => {
            return usage(
                "--fill 0 bridges nothing: give the longest gap to bridge, 1 or more rows",
            )
        }
        Some(Some(rows)) => Some(FillPolicy { max_gap_rows: rows }),
    };
    // Only a robot named here is recorded (a model learned without one is today's model).
    let recorded = if robot.robot.is_some() || robot.config.is_some() {
        match dmpwalk_lab::tools::find_robot(&robot.lookup(None)) {
            Ok(found) => dmpwalk_lab::tools::robot_to_record(&found),
            Err(e) => return usage(&e.to_string()),
        }
    } else {
        None
    };
    let inputs: Vec<dmpwalk_lab::tools::LearnInput<'_>> = demos
        .iter()
        .enumerate()
        .map(|(k, file)| dmpwalk_lab::tools::LearnInput {
            file,
            period: periods.get(k).copied(),
        })
        .collect();
    let report = match dmpwalk_lab::tools::learn_files(&inputs, &params, fill, recorded.clone()) {
        Ok(r) => r,
        Err(e) => return usage(&e.to_string()),
    };
    if let Err(e) = report.document.save(out) {
        return fail(&e.to_string());
    }
    let filled = |d: &dmpwalk_lab::tools::LearnedDemonstration| {
        if d.filled.is_empty() {
            String::new()
        } else {
            let gaps: Vec<String> = d.filled.iter().map(ToString::to_string).collect();
            format!("; bridged by --fill: {}", gaps.join(", "))
        }
    };
    match report.demonstrations.as_slice() {
        [one] => println!(
            "learned 6 DMPs (N = {basis}) from {}: period {:.4} s ({}{}); model written to {}",
            one.file.display(),
            one.period,
            one.description,
            filled(one),
            out.display()
        ),
        several => {
            println!(
                "learned 6 DMPs (N = {basis}) from each of {} demonstrations:",
                several.len()
            );
            for d in several {
                println!(
                    "  {}: period {:.4} s ({}{})",
                    d.file.display(),
                    d.period,
                    d.description,
                    filled(d)
                );
            }
            println!(
                "r, g and the weights regressed on: {}\nmodel of {} demonstrations written to {}",
                report.features.as_deref().unwrap_or("?"),
                several.len(),
                out.display()
            );
        }
    }
    if let Some(r) = recorded {
        println!("robot model recorded in the model: {r}");
    }
    ExitCode::SUCCESS
}

/// `dmpwalk rollout`.
fn rollout(
    model: &std::path::Path,
    task: &TaskArgs,
    periods: u32,
    robot: &RobotArgs,
    out: &std::path::Path,
) -> ExitCode {
    let over = match task.update() {
        Ok(o) => o,
        Err(e) => return usage(&e),
    };
    let document = match dmpwalk_core::dmp::ModelDocument::load(model) {
        Ok(m) => m,
        Err(e) => return usage(&e.to_string()),
    };
    let robot = match dmpwalk_lab::tools::find_robot(&robot.lookup(Some((model, document.robot()))))
    {
        Ok(r) => r.model,
        Err(e) => return usage(&e.to_string()),
    };
    let gait = match dmpwalk_lab::tools::gait_of_document(document, &robot) {
        Ok(g) => g,
        Err(e) => return usage(&format!("{}: {e}", model.display())),
    };
    match dmpwalk_lab::tools::rollout_file(&gait, &over, periods, out) {
        Ok((req, traj)) => {
            let b = gait.base();
            println!(
                "demonstration: step {:.4} m, speed {:.4} m/s, clearance {:.4} m, hip {:.4} m\n\
                 rollout:       step {:.4} m, speed {:.4} m/s, clearance {:.4} m, hip {:.4} m\n\
                 wrote {} samples to {}",
                b.step_length,
                b.speed,
                b.clearance,
                b.hip_height,
                req.step_length,
                req.speed,
                req.clearance,
                req.hip_height,
                traj.len(),
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => fail(&e.to_string()),
    }
}

/// A duration option, when given: a positive, finite number of seconds.
fn seconds(name: &str, value: Option<f64>) -> Result<(), ExitCode> {
    match value {
        Some(v) if !(v.is_finite() && v > 0.0) => Err(usage(&format!(
            "{name} must be a positive number of seconds, got {v}"
        ))),
        _ => Ok(()),
    }
}

/// A `--service-prefix` the service names can be built from.
fn prefix_ok(prefix: &str) -> Result<(), ExitCode> {
    ipc_schema::services::ServiceNames::new(prefix)
        .map(|_| ())
        .map_err(|e| usage(&format!("--service-prefix {prefix:?}: {e}")))
}

fn usage(message: &str) -> ExitCode {
    eprintln!("dmpwalk: {message}");
    ExitCode::from(EXIT_CONFIG)
}

fn fail(message: &str) -> ExitCode {
    eprintln!("dmpwalk: {message}");
    ExitCode::FAILURE
}

fn operator(ipc: &IpcArgs, kind: u32, task: Option<TaskUpdate>) -> ExitCode {
    use ipc_schema::GaitRequest;
    let client = match dmpwalk_runtime::ipc::OperatorClient::new(&ipc.service_prefix) {
        Ok(c) => c,
        Err(e) => return usage(&e.to_string()),
    };
    let mut req = GaitRequest::zeroed();
    req.id = std::process::id() as u64;
    req.kind = kind;
    if let Some(t) = task {
        if t.is_empty() {
            return usage(
                "set: give at least one of --step-length, --speed, --clearance, --hip-height",
            );
        }
        (req.fields, req.targets) = t.to_wire();
    }
    match client.request(req, OPERATOR_TIMEOUT) {
        Ok(reply) if reply.accepted == 1 => {
            println!("accepted");
            ExitCode::SUCCESS
        }
        Ok(reply) => {
            eprintln!(
                "dmpwalk: refused: {}; the walk goes on unchanged",
                dmpwalk_runtime::ipc::refusal_text(kind, &reply)
            );
            ExitCode::from(EXIT_CONFIG)
        }
        Err(e) => fail(&e.to_string()),
    }
}

fn status(ipc: &IpcArgs) -> ExitCode {
    let client = match dmpwalk_runtime::ipc::OperatorClient::new(&ipc.service_prefix) {
        Ok(c) => c,
        Err(e) => return usage(&e.to_string()),
    };
    match client.status(OPERATOR_TIMEOUT) {
        Ok(s) => {
            let us = |ns: u64| ns as f64 * 1e-3;
            println!(
                "state {} | sim link {} | t = {:.3} s | phase {:.2} rad, omega {:.3} rad/s\n\
                 task now:    step {:.3} m, speed {:.3} m/s, clearance {:.3} m, hip {:.3} m\n\
                 task target: step {:.3} m, speed {:.3} m/s, clearance {:.3} m, hip {:.3} m\n\
                 loop: {} ticks, {} missed; lateness p50/p99/p99.9/max {:.1}/{:.1}/{:.1}/{:.1} us; \
                 compute p50/max {:.1}/{:.1} us\n\
                 rejected samples {}; telemetry dropped {}; pelvis {:.3} m, tilt {:.1} deg\n\
                 link gaps {} ({} ticks ridden through); safe stops {} (last: {})",
                ipc_schema::controller_state_name(s.state),
                if s.sim_link == 1 { "up" } else { "LOST" },
                s.time,
                s.phase,
                s.omega,
                s.current.step_length,
                s.current.speed,
                s.current.clearance,
                s.current.hip_height,
                s.target.step_length,
                s.target.speed,
                s.target.clearance,
                s.target.hip_height,
                s.ticks,
                s.missed_ticks,
                us(s.lateness_ns[0]),
                us(s.lateness_ns[1]),
                us(s.lateness_ns[2]),
                us(s.lateness_ns[3]),
                us(s.compute_ns[0]),
                us(s.compute_ns[3]),
                s.rejected_samples,
                s.telemetry_dropped,
                s.pelvis_height,
                s.tilt.to_degrees(),
                s.link_gaps,
                s.ridden_through_ticks,
                s.safe_stops,
                ipc_schema::safe_stop_reason_name(s.safe_stop_reason)
            );
            ExitCode::SUCCESS
        }
        Err(e) => fail(&e.to_string()),
    }
}

/// Largest distance between the controller's foot reference point and MuJoCo's that an import
/// accepts (m), and the largest rotation-matrix entry difference.
const FK_TOL: (f64, f64) = (1e-6, 1e-6);

/// `dmpwalk robot import`.
fn robot_import(
    mjcf: &std::path::Path,
    map: &std::path::Path,
    out: &std::path::Path,
    fk_samples: Option<(usize, u64)>,
    config: &std::path::Path,
) -> ExitCode {
    let controller = match load_config(config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    match dmpwalk_lab::import::import(&controller.sim.python, mjcf, map, out, fk_samples) {
        Ok(done) => {
            for o in &done.file.report.offsets {
                println!("{} leg: {} = {:.6} m", o.leg, o.what, o.size);
            }
            for n in &done.file.notes {
                println!("note: {n}");
            }
            let m = &done.model;
            println!(
                "robot \"{}\": {:.3} kg, hip height {:.4} m with straight legs; written to {}",
                m.name,
                m.total_mass(),
                m.straight_leg_hip_height(),
                out.display()
            );
            if let Some((pos, rot)) = done.fk_error {
                let n = done.record.fk_samples.len();
                println!(
                    "FK vs MuJoCo over {n} samples: position {pos:.3e} m, rotation {rot:.3e} (allowed {:.0e}, {:.0e})",
                    FK_TOL.0, FK_TOL.1
                );
                if !(pos <= FK_TOL.0 && rot <= FK_TOL.1) {
                    eprintln!("dmpwalk robot import: the controller's FK disagrees with MuJoCo's");
                    return ExitCode::FAILURE;
                }
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("dmpwalk robot import: {e}");
            ExitCode::from(EXIT_CONFIG)
        }
    }
}

/// `dmpwalk plot`: the figure drawn by the Python environment of the controller config.
fn plot(
    demo: &std::path::Path,
    traj: &std::path::Path,
    config: &std::path::Path,
    out: &std::path::Path,
) -> ExitCode {
    let controller = match load_config(config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    match dmpwalk_lab::tools::plot(&controller.sim.python, demo, traj, out) {
        Ok(()) => {
            println!("figure written to {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e @ dmpwalk_lab::tools::ToolError::DemoFile(_)) => usage(&e.to_string()),
        Err(e) => fail(&e.to_string()),
    }
}

fn generalize(
    config: &std::path::Path,
    out: &std::path::Path,
    sim: bool,
    model: Option<&std::path::Path>,
    sweep: &SweepArgs,
) -> ExitCode {
    use dmpwalk_lab::generalize::RunError;
    let started = std::time::Instant::now();
    // The results files, trial directories and labels are the experiment's to set.
    let prefix = format!("gen-{}", std::process::id());
    let opts = match sweep.options(
        out.join("results.csv"),
        out.join("sim"),
        prefix,
        "generalize",
    ) {
        Ok(o) => o,
        Err(code) => return code,
    };
    match dmpwalk_lab::generalize::run(config, out, sim, model, &opts) {
        Ok(report) => {
            if !report.failed.is_empty() {
                eprintln!(
                    "dmpwalk: {} simulated points failed (their columns are empty):\n  {}",
                    report.failed.len(),
                    report.failed.join("\n  ")
                );
            }
            println!("{}", report.summary);
            println!(
                "wrote {} in {:.1} s",
                report
                    .written
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                started.elapsed().as_secs_f64()
            );
            ExitCode::SUCCESS
        }
        Err(RunError::Sweep(e)) => sweep_failed(&e),
        Err(e) if e.is_refusal() => usage(&e.to_string()),
        Err(e) => fail(&e.to_string()),
    }
}

fn uneven(
    config: &std::path::Path,
    out: &std::path::Path,
    prefix: Option<String>,
    sweep: &SweepArgs,
) -> ExitCode {
    let started = std::time::Instant::now();
    let prefix = prefix.unwrap_or_else(|| format!("uneven-{}", std::process::id()));
    let opts = match sweep.options(out.join("results.csv"), out.join("runs"), prefix, "uneven") {
        Ok(o) => o,
        Err(code) => return code,
    };
    match dmpwalk_lab::uneven::run(config, out, &opts) {
        Ok(report) => {
            println!("{}", report.summary);
            println!(
                "wrote {}, {}{} in {:.1} s",
                out.join("uneven.csv").display(),
                out.join("summary.md").display(),
                report
                    .figure
                    .map(|f| format!(", {}", f.display()))
                    .unwrap_or_default(),
                started.elapsed().as_secs_f64()
            );
            ExitCode::SUCCESS
        }
        Err(dmpwalk_lab::uneven::UnevenError::Sweep(e)) => sweep_failed(&e),
        Err(e) if e.is_config() => usage(&e.to_string()),
        Err(e) => fail(&e.to_string()),
    }
}

fn trial(
    spec: &std::path::Path,
    out: &std::path::Path,
    prefix: Option<String>,
    parent: Option<u32>,
    wait: LockstepWait,
) -> ExitCode {
    let spec = match dmpwalk_lab::trial::TrialSpec::load(spec) {
        Ok(s) => s,
        Err(e) => return usage(&e.to_string()),
    };
    let prefix = prefix.unwrap_or_else(|| format!("trial-{}-{}", spec.key(), std::process::id()));
    if let Err(code) = prefix_ok(&prefix) {
        return code;
    }
    let stop = dmpwalk_runtime::signals::termination_flag();
    if let Some(pid) = parent {
        if let Err(e) = dmpwalk_lab::trial::stop_with_parent(pid) {
            eprintln!("dmpwalk trial: {e}; no record written");
            return ExitCode::from(EXIT_INTERRUPTED);
        }
    }
    match dmpwalk_lab::trial::run_trial(&spec, out, &prefix, wait, &stop) {
        Ok(Some(r)) if r.core.status == dmpwalk_lab::trial::Status::Ok => {
            println!(
                "trial {} ({}): fell {:?}, crossed {:?}, distance {:?} m, digest {}, {:.2} s",
                r.core.name,
                r.core.key,
                r.core.fell,
                r.core.crossed,
                r.core.distance_m,
                r.core.digest,
                r.core.wall_time_s.unwrap_or(f64::NAN)
            );
            ExitCode::SUCCESS
        }
        Ok(Some(r)) => fail(&format!("trial {}: {}", r.core.name, r.core.error)),
        Ok(None) => {
            eprintln!("dmpwalk trial: interrupted; no record written");
            ExitCode::from(EXIT_INTERRUPTED)
        }
        Err(e) => fail(&e.to_string()),
    }
}

fn robustness(
    config: &std::path::Path,
    out: &std::path::Path,
    trials: Option<i64>,
    seed: Option<u64>,
    prefix: Option<String>,
    sweep: &SweepArgs,
) -> ExitCode {
    use dmpwalk_lab::robustness::{RobustnessConfig, RobustnessError};
    let started = std::time::Instant::now();
    let cfg = match RobustnessConfig::load(config, trials, seed) {
        Ok(c) => c,
        Err(e) => return usage(&e.to_string()),
    };
    let python = match dmpwalk_lab::robustness::python(&cfg) {
        Ok(p) => p,
        Err(e) => return usage(&e.to_string()),
    };
    let prefix = prefix.unwrap_or_else(|| format!("robust-{}", std::process::id()));
    let opts = match sweep.options(
        out.join("results.csv"),
        out.join("trials"),
        prefix,
        "robustness",
    ) {
        Ok(o) => o,
        Err(code) => return code,
    };
    match dmpwalk_lab::robustness::run(&cfg, out, &opts, &python) {
        Ok(report) => {
            println!("{}", report.summary);
            println!(
                "{} trials run, {} already recorded, {} errors; wrote {}, {}, {} in {:.1} s",
                report.ran,
                report.skipped,
                report.errors,
                out.join("trials.csv").display(),
                out.join("summary.md").display(),
                out.join("robustness.png").display(),
                started.elapsed().as_secs_f64()
            );
            ExitCode::SUCCESS
        }
        Err(RobustnessError::Sweep(e)) => sweep_failed(&e),
        Err(e @ (RobustnessError::Config { .. } | RobustnessError::Controller(_))) => {
            usage(&e.to_string())
        }
        Err(e) => fail(&e.to_string()),
    }
}

/// `dmpwalk robustness --report`: the protocol's tables and figure from its trials.csv alone.
fn robustness_report(
    config: &std::path::Path,
    out: &std::path::Path,
    trials: Option<i64>,
    seed: Option<u64>,
    file: &std::path::Path,
) -> ExitCode {
    use dmpwalk_lab::robustness::{RobustnessConfig, RobustnessError};
    let cfg = match RobustnessConfig::load(config, trials, seed) {
        Ok(c) => c,
        Err(e) => return usage(&e.to_string()),
    };
    let python = match dmpwalk_lab::robustness::python(&cfg) {
        Ok(p) => p,
        Err(e) => return usage(&e.to_string()),
    };
    match dmpwalk_lab::robustness::report(&cfg, file, out, &python) {
        Ok(r) => {
            println!("{}", r.summary);
            println!(
                "{} of the protocol's {} trials in {}; wrote {}, {}, {}",
                r.found,
                r.protocol,
                file.display(),
                out.join("summary.md").display(),
                out.join("figure.csv").display(),
                out.join("robustness.png").display()
            );
            ExitCode::SUCCESS
        }
        Err(
            e @ (RobustnessError::Config { .. }
            | RobustnessError::Controller(_)
            | RobustnessError::Trials { .. }
            | RobustnessError::Sweep(_)),
        ) => usage(&e.to_string()),
        Err(e) => fail(&e.to_string()),
    }
}

fn sweep_specs(
    specs: &std::path::Path,
    out: &std::path::Path,
    prefix: Option<String>,
    sweep: &SweepArgs,
) -> ExitCode {
    let started = std::time::Instant::now();
    let specs = match dmpwalk_lab::sweep::load_specs(specs) {
        Ok(s) => s,
        Err(e) => return usage(&e.to_string()),
    };
    let prefix = prefix.unwrap_or_else(|| format!("sweep-{}", std::process::id()));
    let results = out.join("results.csv");
    let opts = match sweep.options(results.clone(), out.join("trials"), prefix, "sweep") {
        Ok(o) => o,
        Err(code) => return code,
    };
    match dmpwalk_lab::sweep::run_sweep(&specs, &opts) {
        Ok(report) => {
            let errors = report.error_lines();
            println!(
                "{} trials run, {} already recorded, {} errors; {} in {:.1} s",
                report.ran,
                report.skipped,
                errors.len(),
                results.display(),
                started.elapsed().as_secs_f64()
            );
            if errors.is_empty() {
                ExitCode::SUCCESS
            } else {
                fail(&format!("failed trials:\n  {}", errors.join("\n  ")))
            }
        }
        Err(e) => sweep_failed(&e),
    }
}

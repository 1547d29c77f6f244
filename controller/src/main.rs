//! `dmpwalk`: the controller daemon and its tools.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use dmpwalk::config::{Config, Pacing};
use dmpwalk::hil::{format_summary, run_hil, HilOptions};

/// Exit code of a refused configuration or command line (nothing was started).
const EXIT_CONFIG: u8 = 2;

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
        /// Directory for summary.json.
        #[arg(long)]
        out: Option<PathBuf>,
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
        /// Directory for summary.json.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a controller config without starting anything.
    CheckConfig {
        /// Controller config (TOML).
        file: PathBuf,
    },
    /// Print the wire schema: the generated Python mirror or a JSON layout summary.
    Schema {
        /// Print the Python ctypes module (sim_host/src/sim_host/wire.py).
        #[arg(long, conflicts_with = "json")]
        python: bool,
        /// Print the JSON layout summary.
        #[arg(long)]
        json: bool,
    },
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
        } => {
            let cfg = match load_config(&config) {
                Ok(c) => c,
                Err(code) => return code,
            };
            if !(duration.is_finite() && duration > 0.0) {
                eprintln!(
                    "dmpwalk: --duration must be a positive number of seconds, got {duration}"
                );
                return ExitCode::from(EXIT_CONFIG);
            }
            if let Some(p) = &service_prefix {
                if let Err(e) = ipc_schema::services::ServiceNames::new(p) {
                    eprintln!("dmpwalk: --service-prefix {p:?}: {e}");
                    return ExitCode::from(EXIT_CONFIG);
                }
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
                        dmpwalk::hil::HilError::SimHostExited { code: Some(2), .. } => {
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
        } => {
            let cfg = match load_config(&config) {
                Ok(c) => c,
                Err(code) => return code,
            };
            for (name, v) in [
                ("--connect-timeout", connect_timeout),
                ("--duration", duration),
            ] {
                if let Some(v) = v {
                    if !(v.is_finite() && v > 0.0) {
                        eprintln!("dmpwalk: {name} must be a positive number of seconds, got {v}");
                        return ExitCode::from(EXIT_CONFIG);
                    }
                }
            }
            let opts = dmpwalk::daemon::DaemonOptions {
                service_prefix,
                pacing: realtime.then_some(Pacing::Realtime),
                connect_timeout,
                duration,
            };
            match dmpwalk::daemon::run_daemon(&cfg, &opts) {
                Ok(summary) => {
                    println!("{}", format_summary(&summary, cfg.stance.hip_height));
                    if let Some(dir) = out {
                        if let Err(e) = dmpwalk::hil::write_summary(&dir, &summary) {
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
            Ok(cfg) => match dmpwalk::robot::RobotModel::load(&cfg.robot) {
                Ok(robot) => match dmpwalk::control::Controller::new(&cfg, &robot) {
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
        Cmd::Schema { python, json } => {
            if python {
                print!("{}", ipc_schema::python_module());
            } else if json {
                print!("{}", ipc_schema::schema_json());
            } else {
                eprintln!("dmpwalk schema: give --python or --json");
                return ExitCode::from(EXIT_CONFIG);
            }
            ExitCode::SUCCESS
        }
    }
}

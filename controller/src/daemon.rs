//! `dmpwalk run`: the controller as a long-running process next to a sim host or a robot's
//! hardware interface (started separately), until SIGTERM/SIGINT.

use crate::config::{Config, Pacing};
use crate::control::Controller;
use crate::ipc::ControllerPorts;
use crate::robot::RobotModel;
use crate::run::{run, RunOptions, RunSummary};

/// Why the daemon stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The robot model could not be loaded.
    #[error(transparent)]
    Robot(#[from] crate::robot::RobotModelError),
    /// The controller could not be built.
    #[error(transparent)]
    Controller(#[from] crate::control::ControllerError),
    /// The ports could not be opened.
    #[error(transparent)]
    Ipc(#[from] crate::ipc::IpcError),
    /// The loop ended early.
    #[error(transparent)]
    Run(#[from] crate::run::RunError),
}

/// Overrides of the config from the command line.
#[derive(Debug, Clone, Default)]
pub struct DaemonOptions {
    /// Service-name prefix.
    pub service_prefix: Option<String>,
    /// Pacing.
    pub pacing: Option<Pacing>,
    /// Give up after this long without a first sample (s).
    pub connect_timeout: Option<f64>,
    /// Stop after this long (s), if given.
    pub duration: Option<f64>,
}

/// Runs the controller until a termination signal (or the duration).
pub fn run_daemon(config: &Config, opts: &DaemonOptions) -> Result<RunSummary, DaemonError> {
    let robot = RobotModel::load(&config.robot)?;
    let mut controller = Controller::new(config, &robot)?;
    let prefix = opts
        .service_prefix
        .clone()
        .unwrap_or_else(|| config.ipc.service_prefix.clone());
    let stop = crate::signals::termination_flag();
    let shared = std::sync::Arc::new(crate::run::LoopShared::default());
    let monitor = crate::run::spawn_monitor(std::sync::Arc::clone(&shared));
    let ports = ControllerPorts::open(&prefix)?;
    if ports.cleaned_dead_nodes > 0 {
        tracing::info!(
            "cleaned the resources of {} dead node(s)",
            ports.cleaned_dead_nodes
        );
    }
    tracing::info!("controller up on service prefix {prefix:?}");
    let run_opts = RunOptions {
        pacing: opts.pacing.unwrap_or(config.loop_.pacing),
        period: config.period(),
        duration: opts.duration,
        link_timeout: config.loop_.link_timeout_ms * 1e-3,
        connect_timeout: opts
            .connect_timeout
            .unwrap_or(config.loop_.connect_timeout_s),
    };
    let result = run(
        &ports,
        &mut controller,
        &run_opts,
        crate::run::LoopLinks {
            stop: &stop,
            watched: None,
            telemetry: None,
            shared: &shared,
            local_requests: None,
        },
    );
    shared
        .finished
        .store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = monitor.join();
    Ok(result?)
}

//! The controller stack, assembled once for `dmpwalk hil`, `dmpwalk run` and
//! `dmpwalk check-config`: the robot model, the learned gait and the controller built from a
//! config, and beside the loop its monitor (logs) and telemetry writer.
//!
//! Order matters: [`ControllerStack::new`] starts the side threads, so they keep the default
//! scheduler; the caller then gives its own thread (the loop's) the realtime set-up, opens the
//! ports on it ([`open_ports`]: iceoryx2's ports are single-threaded) and runs the loop
//! ([`ControllerStack::run`]); [`ControllerStack::finish`] stops the side threads and closes the
//! telemetry files.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use dmpwalk_core::control::{learned_gait as core_learned_gait, Controller, ControllerError};
use dmpwalk_core::dmp::ModelDocument;
use dmpwalk_core::gait::learned::LearnedGait;
use dmpwalk_core::ik::LegKinematics;
use dmpwalk_core::robot::{RobotModel, RobotModelError};
use ipc_schema::GaitRequest;

use crate::config::Config;
use crate::control_loop::{
    run_loop, LoopError, LoopLinks, LoopOptions, LoopShared, RunSummary, Watched,
};
use crate::files::LoadFile;
use crate::ipc::{ControllerPorts, IpcError};
use crate::telemetry::{
    TelemetryError, TelemetryFormats, TelemetrySink, TelemetryWriter, WriterReport,
};

/// Telemetry ring capacity: 8 s of records at 1 kHz, so a writer held up by a slow disk for a
/// few seconds drops nothing.
const TELEMETRY_RING: usize = 8192;

/// Why the stack could not be built.
#[derive(Debug, thiserror::Error)]
pub enum StackError {
    /// The robot model could not be loaded.
    #[error(transparent)]
    Robot(#[from] RobotModelError),
    /// The controller could not be built.
    #[error(transparent)]
    Controller(#[from] ControllerError),
    /// Telemetry could not be set up.
    #[error(transparent)]
    Telemetry(#[from] TelemetryError),
}

/// The learned gait `config` asks for: its `gait.model` file (one demonstration's model or a
/// multi-demonstration one), read here, or the DMPs learned from the reference pattern's
/// demonstration.
pub fn learned_gait(config: &Config, robot: &RobotModel) -> Result<LearnedGait, ControllerError> {
    let learned = match &config.gait.model {
        Some(path) => {
            Some(
                ModelDocument::load(path).map_err(|source| ControllerError::ModelFile {
                    file: config.file.display().to_string(),
                    source,
                })?,
            )
        }
        None => None,
    };
    core_learned_gait(&config.settings(), robot, learned)
}

/// The controller `config` describes, for `robot`.
pub fn build_controller(
    config: &Config,
    robot: &RobotModel,
) -> Result<Controller, ControllerError> {
    let model = learned_gait(config, robot)?;
    Controller::new(&config.settings(), robot, &model)
}

/// Opens the controller's ports under `prefix` (on the loop's thread), noting the dead nodes
/// whose resources it cleaned.
pub fn open_ports(prefix: &str) -> Result<ControllerPorts, IpcError> {
    let ports = ControllerPorts::open(prefix)?;
    if ports.cleaned_dead_nodes > 0 {
        tracing::info!(
            "cleaned the resources of {} dead node(s)",
            ports.cleaned_dead_nodes
        );
    }
    Ok(ports)
}

/// What the loop talks to besides its ports, for one run of [`ControllerStack::run`].
pub struct RunLinks<'a> {
    /// Set to stop the loop (a signal handler, the daemon's supervisor).
    pub stop: &'a AtomicBool,
    /// A child process whose exit ends the run (the sim host under `hil`).
    pub watched: Option<&'a mut dyn Watched>,
    /// Gait requests from inside the process (the daemon's STOP on a signal, SET on a reload).
    pub local_requests: Option<&'a mut rtrb::Consumer<GaitRequest>>,
}

/// The controller with its side threads.
pub struct ControllerStack {
    /// The robot.
    pub robot: RobotModel,
    /// The controller.
    pub controller: Controller,
    /// State the loop shares with the side threads.
    pub shared: Arc<LoopShared>,
    monitor: Option<JoinHandle<()>>,
    telemetry: Option<(TelemetrySink, TelemetryWriter)>,
}

impl ControllerStack {
    /// The robot and controller of `config`, the loop monitor, and a telemetry writer into
    /// `telemetry`'s directory if given (with at least one format).
    pub fn new(
        config: &Config,
        telemetry: Option<(&Path, TelemetryFormats)>,
    ) -> Result<Self, StackError> {
        let robot = RobotModel::load(&config.robot)?;
        let controller = build_controller(config, &robot)?;
        let shared = Arc::new(LoopShared::default());
        let telemetry = match telemetry {
            Some((dir, formats)) if formats.csv || formats.mcap => {
                Some(crate::telemetry::start_with(
                    dir,
                    LegKinematics::new(&robot),
                    TELEMETRY_RING,
                    formats,
                )?)
            }
            _ => None,
        };
        let monitor = Some(crate::control_loop::spawn_monitor(Arc::clone(&shared)));
        Ok(Self {
            robot,
            controller,
            shared,
            monitor,
            telemetry,
        })
    }

    /// Runs the loop on `ports` until it is stopped, its duration is reached or the link cannot
    /// be made.
    pub fn run_loop(
        &mut self,
        ports: &ControllerPorts,
        opts: &LoopOptions,
        links: RunLinks<'_>,
    ) -> Result<RunSummary, LoopError> {
        let result = run_loop(
            ports,
            &mut self.controller,
            opts,
            LoopLinks {
                stop: links.stop,
                // The trait object's lifetime shortens to this call's (a coercion Option does
                // not do by itself).
                watched: links.watched.map(|w| -> &mut dyn Watched { w }),
                telemetry: self.telemetry.as_mut().map(|t| &mut t.0),
                shared: &self.shared,
                local_requests: links.local_requests,
            },
        );
        self.stop_monitor();
        result
    }

    fn stop_monitor(&mut self) {
        self.shared.finished.store(true, Ordering::Relaxed);
        if let Some(m) = self.monitor.take() {
            let _ = m.join();
        }
    }

    /// Stops the monitor and waits for the telemetry writer to drain the ring and close its
    /// files; what it wrote, if it ran.
    pub fn finish(mut self) -> Result<Option<WriterReport>, TelemetryError> {
        self.stop_monitor();
        match self.telemetry.take() {
            Some((sink, writer)) => {
                drop(sink);
                writer.finish().map(Some)
            }
            None => Ok(None),
        }
    }
}

impl Drop for ControllerStack {
    fn drop(&mut self) {
        // An early return of the caller still ends the monitor.
        self.stop_monitor();
    }
}

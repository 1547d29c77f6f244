//! `dmpwalk run`: the controller as a long-running service next to a sim host or a robot's
//! hardware interface (started separately), until SIGTERM/SIGINT.
//!
//! Threads: the control loop runs on the calling thread, which alone gets the realtime set-up
//! of `[realtime]` (SCHED_FIFO, CPU pinning; mlockall is process-wide). Beside it, started
//! before the set-up so that they keep the default scheduler: the loop monitor (logs), the
//! telemetry writer, and the supervisor, which owns every signal and systemd notification:
//!
//! - SIGTERM/SIGINT: `STOPPING=1`, a STOP request to the loop (through the in-process request
//!   queue) so the walk ends through its stop ramp, a short hold of the stance, then the loop is
//!   stopped; the process exits within `[daemon] stop_timeout_s`. A second signal stops at once.
//! - SIGHUP: `[gait.target]` is re-read from the config file, parsed and checked here, off the
//!   loop; a bad file is refused with a message and the running values stay; accepted values go
//!   to the loop as a SET request. Nothing else is reloaded.
//! - `READY=1` once the robot stands upright, `WATCHDOG=1` while the loop ticks, `STATUS=`.
//!
//! iceoryx2's own signal handling is disabled on every node (see `ipc::create_node`), so the
//! two never fight over SIGTERM/SIGINT.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use dmpwalk_core::fall::fallen;
use dmpwalk_core::gait::task::{TaskLimits, TaskRequest, TaskUpdate};
use dmpwalk_core::state::ControllerState;
use ipc_schema::{gait_request_kind, ControllerStatus, GaitRequest};

use crate::config::{Config, Pacing};
use crate::control_loop::{LockstepWait, LoopOptions, LoopShared, RunSummary};
use crate::notify::{status_line, Heartbeat, Notifier, StatusView};
use crate::stack::{open_ports, ControllerStack, RunLinks};
use crate::telemetry::TelemetryFormats;

/// Why the daemon stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The controller stack could not be built.
    #[error(transparent)]
    Stack(#[from] crate::stack::StackError),
    /// The ports could not be opened.
    #[error(transparent)]
    Ipc(#[from] crate::ipc::IpcError),
    /// The loop ended early.
    #[error(transparent)]
    Run(#[from] crate::control_loop::LoopError),
    /// Telemetry could not be written.
    #[error(transparent)]
    Telemetry(#[from] crate::telemetry::TelemetryError),
    /// The signal handlers could not be installed.
    #[error("cannot install the SIGTERM/SIGINT/SIGHUP handlers: {0}")]
    Signals(std::io::Error),
    /// A thread could not be started.
    #[error("cannot start the {name} thread: {source}")]
    Thread {
        /// Which thread.
        name: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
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
    /// Write telemetry into this directory, if given.
    pub out: Option<PathBuf>,
    /// Which telemetry files.
    pub telemetry: TelemetryFormats,
}

/// In-process gait requests (STOP on a signal, SET on a reload) waiting for the loop.
const LOCAL_REQUESTS: usize = 16;
/// How often the supervisor looks at signals and the loop.
const SUPERVISOR_PERIOD: Duration = Duration::from_millis(5);
/// What a shutdown keeps for tearing down after the loop stops (join, flush, summary).
const TEARDOWN_MARGIN: Duration = Duration::from_millis(300);
/// How long the stance is held (HOLD commands) before the loop is stopped.
const STANCE_HOLD: Duration = Duration::from_millis(50);
/// How often the supervisor checks that the robot is upright (readiness, a fall).
const UPRIGHT_CHECK_PERIOD: Duration = Duration::from_millis(500);
/// How often the supervisor tries again to open the controller's status service before the
/// loop has created it.
const STATUS_RETRY: Duration = Duration::from_millis(200);
/// How often `STATUS=` is refreshed when nothing changes.
const STATUS_PERIOD: Duration = Duration::from_secs(1);

/// Runs the controller until a termination signal (or the duration).
pub fn run_daemon(config: &Config, opts: &DaemonOptions) -> Result<RunSummary, DaemonError> {
    // First of all, so that a SIGTERM during the start-up is a clean stop too.
    let signals = signal_hook::iterator::Signals::new([
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGHUP,
    ])
    .map_err(DaemonError::Signals)?;
    let prefix = opts
        .service_prefix
        .clone()
        .unwrap_or_else(|| config.ipc.service_prefix.clone());
    let run_opts = LoopOptions {
        pacing: opts.pacing.unwrap_or(config.loop_.pacing),
        period: config.period(),
        duration: opts.duration,
        link_timeout: config.loop_.link_timeout_ms * 1e-3,
        ride_through: config.loop_.ride_through_ms * 1e-3,
        connect_timeout: opts
            .connect_timeout
            .unwrap_or(config.loop_.connect_timeout_s),
        lockstep_wait: LockstepWait::Poll,
    };

    // Side threads first: they inherit the scheduler of the thread that starts them.
    let telemetry = opts.out.as_deref().map(|dir| (dir, opts.telemetry));
    let mut stack = ControllerStack::new(config, telemetry)?;
    let stop = Arc::new(AtomicBool::new(false));
    let (requests, mut local_requests) = rtrb::RingBuffer::<GaitRequest>::new(LOCAL_REQUESTS);
    let supervisor = Supervisor {
        config: config.clone(),
        prefix: prefix.clone(),
        shared: Arc::clone(&stack.shared),
        stop: Arc::clone(&stop),
        requests,
        notifier: Notifier::from_env(),
        targets: config.settings().initial_target(),
    };
    let supervisor = std::thread::Builder::new()
        .name("supervisor".into())
        .spawn(move || supervisor.run(signals))
        .map_err(|source| DaemonError::Thread {
            name: "supervisor",
            source,
        })?;

    // The loop's thread: realtime set-up, then the ports (single-threaded: created here).
    let rt = &config.realtime;
    let setup = crate::rt::apply_realtime_setup(rt.fifo_priority, rt.lock_memory, rt.cpu);
    setup.log();
    let ports = match open_ports(&prefix) {
        Ok(p) => p,
        Err(e) => {
            stack.shared.finished.store(true, Ordering::Relaxed);
            let _ = supervisor.join();
            return Err(e.into());
        }
    };
    tracing::info!(
        "controller up on service prefix {prefix:?} (pid {})",
        std::process::id()
    );
    let result = stack.run_loop(
        &ports,
        &run_opts,
        RunLinks {
            stop: &stop,
            watched: None,
            local_requests: Some(&mut local_requests),
        },
    );
    let _ = supervisor.join();
    drop(ports);
    if let Some(report) = stack.finish()? {
        tracing::info!(
            "telemetry: {} records written to {}",
            report.written,
            report.dir.display()
        );
    }
    Ok(result?)
}

/// A shutdown under way.
#[derive(Debug, Clone, Copy)]
struct Shutdown {
    signal: i32,
    at: Instant,
    deadline: Instant,
    stand_since: Option<Instant>,
}

/// The daemon's non-realtime side: signals, reloads, systemd notifications.
struct Supervisor {
    config: Config,
    prefix: String,
    shared: Arc<LoopShared>,
    stop: Arc<AtomicBool>,
    requests: rtrb::Producer<GaitRequest>,
    notifier: Notifier,
    /// The gait targets last sent to the loop (until its status tells).
    targets: TaskRequest,
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        signal_hook::consts::SIGTERM => "SIGTERM",
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGHUP => "SIGHUP",
        _ => "signal",
    }
}

impl Supervisor {
    fn run(mut self, mut signals: signal_hook::iterator::Signals) {
        let mut status = StatusReader::new(&self.prefix);
        let mut heartbeat = Heartbeat::default();
        let watchdog = self.notifier.watchdog_interval();
        if let Some(d) = self.notifier.watchdog_timeout() {
            tracing::info!(
                "systemd watchdog {} ms: pinging every {} ms while the loop ticks",
                d.as_millis(),
                d.as_millis() / 2
            );
        }
        let mut next_ping = Instant::now();
        let mut stalled_since: Option<Instant> = None;
        let mut shutdown: Option<Shutdown> = None;
        let mut ready = false;
        let mut is_down = false;
        let mut ever_linked = false;
        let mut last_status: Option<(String, Instant)> = None;
        let mut last_key = None;
        let mut next_upright_check = Instant::now();
        let hip_height = self.config.stance.hip_height;
        self.notifier.status(&format!(
            "waiting for the sim host on prefix {}",
            self.prefix
        ));
        loop {
            let finished = self.shared.finished.load(Ordering::Relaxed);
            let now = Instant::now();

            // 1. Signals.
            for sig in signals.pending() {
                if sig == signal_hook::consts::SIGHUP {
                    self.reload(status.latest().map(|s| s.target));
                } else if let Some(sd) = &shutdown {
                    tracing::warn!(
                        "{} during the shutdown (after {} ms): stopping now",
                        signal_name(sig),
                        sd.at.elapsed().as_millis()
                    );
                    self.stop.store(true, Ordering::Relaxed);
                } else {
                    shutdown = Some(self.begin_shutdown(sig, now));
                }
            }

            // 2. The shutdown: wait for the stop ramp to end in the stance, hold it, stop.
            let state = self.shared.state();
            let linked = self.shared.linked.load(Ordering::Relaxed) == 1;
            ever_linked |= linked;
            if let Some(sd) = &mut shutdown {
                if !self.stop.load(Ordering::Relaxed) {
                    self.shutdown_step(sd, state, linked, now);
                }
            }

            // 3. Status of the loop (pelvis, missed ticks) from the controller's status service.
            let latest = status.latest();

            // 4. Readiness: the robot stands, upright.
            if state == ControllerState::Stand && linked && now >= next_upright_check {
                next_upright_check = now + UPRIGHT_CHECK_PERIOD;
                if let Some(s) = latest {
                    let up = !fallen(s.pelvis_height, s.tilt, hip_height);
                    if up && !ready {
                        ready = true;
                        tracing::info!(
                            "ready: the robot stands (pelvis {:.3} m, tilt {:.1} deg)",
                            s.pelvis_height,
                            s.tilt.to_degrees()
                        );
                        self.notifier.ready();
                    }
                    if !up && !is_down {
                        tracing::error!(
                            "cannot stand the robot up from where it is: pelvis at {:.3} m \
                             (stance {hip_height:.3} m), torso tilted {:.0} deg; it has fallen. \
                             Put it back on its feet: the controller holds the stance and \
                             reports ready once it stands",
                            s.pelvis_height,
                            s.tilt.to_degrees()
                        );
                    }
                    if up && is_down {
                        tracing::info!("the robot is upright again");
                    }
                    is_down = !up;
                }
            } else if ready && state.is_walking() && now >= next_upright_check {
                next_upright_check = now + UPRIGHT_CHECK_PERIOD;
                if let Some(s) = latest {
                    let up = !fallen(s.pelvis_height, s.tilt, hip_height);
                    if !up && !is_down {
                        tracing::error!(
                            "the robot has fallen while walking: pelvis at {:.3} m, tilt {:.0} deg",
                            s.pelvis_height,
                            s.tilt.to_degrees()
                        );
                    }
                    is_down = !up;
                }
            }

            // 5. Watchdog: only while the loop's heartbeat advances.
            if let Some(interval) = watchdog {
                if now >= next_ping {
                    next_ping = now + interval;
                    let ticks = self.shared.ticks.load(Ordering::Relaxed);
                    if heartbeat.advanced(ticks) {
                        self.notifier.watchdog();
                        if let Some(since) = stalled_since.take() {
                            tracing::info!(
                                "control loop ticking again after {} ms: watchdog pings resumed",
                                since.elapsed().as_millis()
                            );
                        }
                    } else if stalled_since.is_none() && ticks > 0 && !finished {
                        stalled_since = Some(now);
                        tracing::warn!(
                            "control loop has not ticked for {} ms (tick {ticks}): watchdog pings \
                             withheld, systemd restarts the service if it stays stuck",
                            interval.as_millis()
                        );
                    }
                }
            }

            // 6. STATUS=, on a change of state or link, and every second.
            let key = (state, linked, is_down, shutdown.is_some());
            let stale = last_status
                .as_ref()
                .is_none_or(|(_, at)| at.elapsed() >= STATUS_PERIOD);
            if Some(key) != last_key || stale {
                let view = StatusView {
                    state,
                    linked,
                    ever_linked,
                    ticks: self.shared.ticks.load(Ordering::Relaxed),
                    missed: latest.map(|s| s.missed_ticks),
                    rejected: self.shared.rejected.load(Ordering::Relaxed),
                    link_losses: self.shared.link_losses.load(Ordering::Relaxed),
                    time: self.shared.time(),
                    pelvis: latest.map(|s| (s.pelvis_height, s.tilt)),
                    fallen: is_down,
                    stopping: shutdown.is_some(),
                };
                let line = status_line(&view);
                if last_status.as_ref().is_none_or(|(l, _)| *l != line) {
                    self.notifier.status(&line);
                }
                last_status = Some((line, now));
                last_key = Some(key);
            }

            if finished {
                break;
            }
            std::thread::sleep(SUPERVISOR_PERIOD);
        }
        if shutdown.is_none() {
            self.notifier.stopping();
        }
        self.notifier.status("stopped");
    }

    fn begin_shutdown(&mut self, sig: i32, now: Instant) -> Shutdown {
        self.notifier.stopping();
        let budget = Duration::from_secs_f64(self.config.daemon.stop_timeout_s);
        let deadline = now + budget.saturating_sub(TEARDOWN_MARGIN);
        let state = self.shared.state();
        let linked = self.shared.linked.load(Ordering::Relaxed) == 1;
        if state.is_walking() && linked {
            let mut req = GaitRequest::zeroed();
            req.id = u64::MAX - 1;
            req.kind = gait_request_kind::STOP;
            if self.requests.push(req).is_ok() {
                tracing::info!(
                    "{}: stopping the walk through its stop ramp, then holding the stance \
                     (exit within {:.1} s)",
                    signal_name(sig),
                    budget.as_secs_f64()
                );
            } else {
                tracing::warn!(
                    "{}: the request queue is full; stopping without the ramp",
                    signal_name(sig)
                );
                self.stop.store(true, Ordering::Relaxed);
            }
        } else {
            tracing::info!(
                "{}: shutting down (controller state {})",
                signal_name(sig),
                state.name()
            );
        }
        Shutdown {
            signal: sig,
            at: now,
            deadline,
            stand_since: None,
        }
    }

    fn shutdown_step(
        &mut self,
        sd: &mut Shutdown,
        state: ControllerState,
        linked: bool,
        now: Instant,
    ) {
        let name = signal_name(sd.signal);
        let ms = sd.at.elapsed().as_millis();
        let holds = match state {
            // A safe stop holds its stance as the robot stands (or is about to): a fault ends
            // the service promptly.
            ControllerState::Stand | ControllerState::SafeStop => true,
            ControllerState::StandUp
            | ControllerState::Start
            | ControllerState::Walk
            | ControllerState::Stop => false,
            ControllerState::Waiting | ControllerState::LinkLost => {
                // Nothing to ramp down or hold: stop now.
                self.stop.store(true, Ordering::Relaxed);
                return;
            }
        };
        if !linked {
            self.stop.store(true, Ordering::Relaxed);
            return;
        }
        if holds {
            let since = *sd.stand_since.get_or_insert(now);
            if now.duration_since(since) >= STANCE_HOLD {
                tracing::info!(
                    "{name}: the robot holds its stance ({ms} ms after the signal); exiting"
                );
                self.stop.store(true, Ordering::Relaxed);
                return;
            }
        } else {
            sd.stand_since = None;
        }
        if now >= sd.deadline {
            tracing::warn!(
                "{name}: the stop ramp did not end within {ms} ms (state {}); exiting now, \
                 the robot's own damping hold takes over",
                state.name()
            );
            self.stop.store(true, Ordering::Relaxed);
        }
    }

    /// SIGHUP: re-read `[gait.target]`; refuse a bad file, keep the running values (`current`,
    /// from the loop's status, which an operator's `dmpwalk set` may have changed since).
    fn reload(&mut self, current: Option<ipc_schema::TaskVariables>) {
        let file = self.config.file.clone();
        let old = current.map_or(self.targets, |t| TaskRequest {
            step_length: t.step_length,
            speed: t.speed,
            clearance: t.clearance,
            hip_height: t.hip_height,
            ..self.targets
        });
        match reload_targets(&file, &self.config.gait.limits, &old) {
            Err(why) => tracing::error!(
                "SIGHUP: reload refused, the gait targets stay step_length {} m, speed {} m/s, \
                 clearance {} m: {}",
                old.step_length,
                old.speed,
                old.clearance,
                one_line(&why)
            ),
            Ok(update) => {
                let new = update.applied_to(old);
                let mut req = GaitRequest::zeroed();
                req.id = u64::MAX - 2;
                req.kind = gait_request_kind::SET;
                (req.fields, req.targets) = update.to_wire();
                if self.requests.push(req).is_err() {
                    tracing::error!("SIGHUP: reload refused: the request queue is full");
                    return;
                }
                self.targets = new;
                tracing::info!(
                    "SIGHUP: gait targets reloaded from {}: step_length {} -> {} m, speed {} -> \
                     {} m/s, clearance {} -> {} m (only [gait.target] is reloaded; other changes \
                     need a restart)",
                    file.display(),
                    old.step_length,
                    new.step_length,
                    old.speed,
                    new.speed,
                    old.clearance,
                    new.clearance
                );
            }
        }
    }
}

/// A multi-line error (toml's, with its source excerpt) as one log line: the excerpt's gutter
/// and caret lines dropped, the rest joined.
fn one_line(message: &str) -> String {
    let is_excerpt = |l: &str| {
        let rest = l.trim_start_matches(|c: char| c.is_ascii_digit() || c == ' ');
        rest.starts_with('|')
    };
    let parts: Vec<&str> = message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !is_excerpt(l))
        .collect();
    parts.join(": ")
}

/// Reads `[gait.target]` from the config file, validated as at start-up and, applied to the
/// running targets `running`, against the running operator limits (which a reload does not
/// change). The message names what is wrong.
pub fn reload_targets(
    file: &std::path::Path,
    limits: &TaskLimits,
    running: &TaskRequest,
) -> Result<TaskUpdate, String> {
    let cfg = Config::load(file).map_err(|e| e.to_string())?;
    let update = cfg.gait.target.update();
    limits.apply(running, &update).map_err(|e| {
        format!(
            "{}: `{}`: {e} (the running limits)",
            file.display(),
            e.field_in("gait.target")
        )
    })?;
    Ok(update)
}

/// The controller's own status service, read by the supervisor (pelvis height and tilt for the
/// readiness check, missed ticks for `STATUS=`). One subscriber for the daemon's life, opened
/// once the loop has created the service.
struct StatusReader {
    prefix: String,
    node: Option<iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>>,
    port: Option<crate::ipc::StatusSubscriber>,
    next_try: Instant,
    last: Option<ControllerStatus>,
}

impl StatusReader {
    fn new(prefix: &str) -> Self {
        Self {
            prefix: prefix.to_string(),
            node: None,
            port: None,
            next_try: Instant::now(),
            last: None,
        }
    }

    /// The newest status, if any arrived yet.
    fn latest(&mut self) -> Option<ControllerStatus> {
        if self.port.is_none() && Instant::now() >= self.next_try {
            self.next_try = Instant::now() + STATUS_RETRY;
            if self.node.is_none() {
                match crate::ipc::create_node("dmpwalk-supervisor") {
                    Ok((node, cleaned)) => {
                        if cleaned > 0 {
                            tracing::info!(
                                "cleaned the resources of {cleaned} dead node(s) (processes \
                                 killed before they could clean up)"
                            );
                        }
                        self.node = Some(node);
                    }
                    Err(e) => tracing::warn!("supervisor: {e}"),
                }
            }
            if let (Some(node), Ok(names)) = (
                &self.node,
                ipc_schema::services::ServiceNames::new(&self.prefix),
            ) {
                self.port = crate::ipc::StatusSubscriber::open(node, &names).ok();
            }
        }
        if let Some(s) = self
            .port
            .as_ref()
            .and_then(crate::ipc::StatusSubscriber::newest)
        {
            self.last = Some(s);
        }
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn committed() -> PathBuf {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/walk.toml")
    }

    #[test]
    fn toml_errors_become_one_line() {
        let text = "TOML parse error at line 50, column 1\n   |\n50 | stride = 1.0\n   | ^^^^^^\nunknown field `stride`, expected one of `step_length`\n";
        assert_eq!(
            one_line(text),
            "TOML parse error at line 50, column 1: unknown field `stride`, expected one of `step_length`"
        );
    }

    #[test]
    fn reload_reads_the_targets_and_checks_running_limits() {
        let cfg = Config::load(&committed()).unwrap();
        let running = cfg.settings().initial_target();
        let t = reload_targets(&committed(), &cfg.gait.limits, &running).unwrap();
        assert_eq!(t.step_length, Some(cfg.gait.target.step_length));
        assert_eq!(t.hip_height, None, "the hip height is not reloaded");
        // Running limits narrower than the file's: refused, naming the field.
        let mut narrow = cfg.gait.limits;
        narrow.step_length = [0.05, 0.1];
        let e = reload_targets(&committed(), &narrow, &running).unwrap_err();
        assert!(
            e.contains("gait.target.step_length") && e.contains("0.05 to 0.1"),
            "{e}"
        );
        narrow = cfg.gait.limits;
        narrow.step_period = [0.2, 0.3];
        let e = reload_targets(&committed(), &narrow, &running).unwrap_err();
        assert!(e.contains("step_length / speed"), "{e}");
        let e = reload_targets(std::path::Path::new("/nonexistent.toml"), &narrow, &running)
            .unwrap_err();
        assert!(e.contains("/nonexistent.toml"), "{e}");
    }
}

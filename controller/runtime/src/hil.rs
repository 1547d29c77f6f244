//! `dmpwalk hil`: start the sim host and the controller as two processes, run for a simulated
//! duration (lockstep) or a wall-clock duration (realtime), stop both cleanly, and summarise.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::config::{Config, Pacing};
use crate::control_loop::{LockstepWait, LoopOptions, RunSummary};
use crate::stack::{open_ports, ControllerStack, RunLinks};

/// Why a HIL run failed.
#[derive(Debug, thiserror::Error)]
pub enum HilError {
    /// The sim host could not be started.
    #[error("cannot start the sim host ({python} -m sim_host): {source}")]
    Spawn {
        /// The interpreter.
        python: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The sim host exited before the run ended (exit code 2: it refused its config).
    #[error("the sim host exited before the run ended ({how}); its log above says why")]
    SimHostExited {
        /// The exit status, in words.
        how: String,
        /// The exit code, if it exited rather than being killed.
        code: Option<i32>,
    },
    /// The controller stack could not be built.
    #[error(transparent)]
    Stack(#[from] crate::stack::StackError),
    /// The controller's ports could not be opened.
    #[error(transparent)]
    Ipc(#[from] crate::ipc::IpcError),
    /// The loop ended early.
    #[error(transparent)]
    Run(#[from] crate::control_loop::LoopError),
    /// Telemetry could not be written.
    #[error(transparent)]
    Telemetry(#[from] crate::telemetry::TelemetryError),
    /// Writing the output failed.
    #[error("cannot write {path}: {source}")]
    Output {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// How long the sim host has to exit after SIGTERM before it is killed: its shutdown closes
/// its ports and, with a viewer, a window.
const SIM_HOST_GRACE: Duration = Duration::from_secs(3);
/// How often a stopping sim host is looked at.
const EXIT_POLL: Duration = Duration::from_millis(5);

/// The shortest link timeout of a lockstep HIL run (s).
const LOCKSTEP_LINK_TIMEOUT: f64 = 1.0;

/// A HIL run's parameters beyond the config.
#[derive(Debug, Clone)]
pub struct HilOptions {
    /// Duration (s): simulated in lockstep, wall-clock in realtime.
    pub duration: f64,
    /// Override the config's pacing.
    pub pacing: Pacing,
    /// Override the config's service prefix.
    pub service_prefix: Option<String>,
    /// Write `summary.json` and the telemetry files here.
    pub out: Option<PathBuf>,
    /// Which telemetry files go into `out`.
    pub telemetry: crate::telemetry::TelemetryFormats,
    /// Extra arguments for the sim host.
    pub sim_args: Vec<String>,
    /// How a lockstep run waits for the sim host (and it for the controller).
    pub lockstep_wait: LockstepWait,
}

/// The sim host child; killed on drop if still running, so no run leaves an orphan.
pub struct SimHost {
    child: Child,
}

impl SimHost {
    /// Starts `python -m sim_host` for `config` with the given prefix and pacing.
    pub fn start(
        config: &Config,
        prefix: &str,
        pacing: Pacing,
        extra: &[String],
    ) -> Result<Self, HilError> {
        let mut cmd = Command::new(&config.sim.python);
        cmd.arg("-m")
            .arg("sim_host")
            .arg("--config")
            .arg(&config.sim.config)
            .arg("--robot")
            .arg(&config.robot)
            .arg("--service-prefix")
            .arg(prefix)
            .args(extra)
            .stdin(Stdio::null());
        match pacing {
            Pacing::Realtime => {
                cmd.arg("--realtime");
            }
            // A lockstep run is a test harness: a stalled machine must not turn into a damping
            // hold (and a different trajectory); the fault tests use the sim host's own timeout.
            Pacing::Lockstep => {
                cmd.arg("--command-timeout")
                    .arg(LOCKSTEP_LINK_TIMEOUT.to_string());
            }
        }
        // The sim host belongs to this run: if we die (even by SIGKILL), it gets SIGTERM.
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().map_err(|source| HilError::Spawn {
            python: config.sim.python.clone(),
            source,
        })?;
        Ok(Self { child })
    }

    /// The child's pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The child, for the loop to watch.
    pub fn child_mut(&mut self) -> &mut Child {
        &mut self.child
    }

    /// Asks the sim host to stop (SIGTERM) and waits up to `grace`, then kills it. Returns the
    /// exit description.
    pub fn stop(mut self, grace: Duration) -> String {
        // SAFETY: sending a signal to our own child's pid.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let start = Instant::now();
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.to_string();
            }
            if start.elapsed() > grace {
                let _ = self.child.kill();
                let status = self.child.wait().map(|s| s.to_string()).unwrap_or_default();
                return format!("{status} (killed after {} ms)", grace.as_millis());
            }
            std::thread::sleep(EXIT_POLL);
        }
    }
}

impl Drop for SimHost {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Runs sim host + controller for `opts.duration`.
pub fn run_hil(config: &Config, opts: &HilOptions) -> Result<RunSummary, HilError> {
    let prefix = opts
        .service_prefix
        .clone()
        .unwrap_or_else(|| config.ipc.service_prefix.clone());
    let telemetry = opts.out.as_deref().map(|dir| (dir, opts.telemetry));
    let mut stack = ControllerStack::new(config, telemetry)?;
    // Open our ports first, so the sim host finds the services ready and nothing is lost.
    let ports = open_ports(&prefix)?;
    let mut sim = SimHost::start(config, &prefix, opts.pacing, &opts.sim_args)?;
    tracing::info!(
        "sim host started (pid {}), service prefix {prefix:?}",
        sim.pid()
    );
    let stop = crate::signals::termination_flag();
    // Realtime pacing stands in for a robot: the control thread (this one, after the telemetry
    // writer and the monitor are spawned, so they keep the default scheduler) gets the config's
    // realtime set-up. Lockstep has no deadlines to meet and leaves the scheduler alone.
    if opts.pacing == Pacing::Realtime {
        let rt = &config.realtime;
        crate::rt::apply_realtime_setup(rt.fifo_priority, rt.lock_memory, rt.cpu).log();
    }
    let run_opts = LoopOptions {
        pacing: opts.pacing,
        period: config.period(),
        duration: Some(opts.duration),
        // In lockstep the sim host steps only when answered, so a gap in samples means a
        // stalled (loaded) machine, not a lost robot: allow a second before calling it lost.
        link_timeout: match opts.pacing {
            Pacing::Lockstep => (config.loop_.link_timeout_ms * 1e-3).max(LOCKSTEP_LINK_TIMEOUT),
            Pacing::Realtime => config.loop_.link_timeout_ms * 1e-3,
        },
        // The same for the ride-through bound: the sim host waits as long (`--command-timeout`
        // above), so a stalled machine neither stops nor changes a deterministic run.
        ride_through: match opts.pacing {
            Pacing::Lockstep => (config.loop_.ride_through_ms * 1e-3).max(LOCKSTEP_LINK_TIMEOUT),
            Pacing::Realtime => config.loop_.ride_through_ms * 1e-3,
        },
        connect_timeout: config.loop_.connect_timeout_s,
        lockstep_wait: opts.lockstep_wait,
    };
    let result = stack.run_loop(
        &ports,
        &run_opts,
        RunLinks {
            stop: &stop,
            watched: Some(sim.child_mut()),
            local_requests: None,
        },
    );
    if let Err(crate::control_loop::LoopError::PeerExited(how)) = &result {
        let code = sim
            .child_mut()
            .try_wait()
            .ok()
            .flatten()
            .and_then(|s| s.code());
        return Err(HilError::SimHostExited {
            how: how.clone(),
            code,
        });
    }
    let exit = sim.stop(SIM_HOST_GRACE);
    stack.finish()?;
    let summary = result?;
    tracing::info!("sim host stopped: {exit}");
    if let Some(dir) = &opts.out {
        write_summary(dir, &summary)?;
    }
    Ok(summary)
}

/// Writes `summary.json` into `dir` (created if needed).
pub fn write_summary(dir: &Path, summary: &RunSummary) -> Result<(), HilError> {
    std::fs::create_dir_all(dir).map_err(|source| HilError::Output {
        path: dir.to_path_buf(),
        source,
    })?;
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).expect("summary serialises");
    std::fs::write(&path, text + "\n").map_err(|source| HilError::Output { path, source })
}

/// A human-readable summary.
pub fn format_summary(s: &RunSummary, hip_height: f64) -> String {
    format!(
        "run ({pacing}): {ticks} ticks, {missed} missed, {sim:.3} s simulated in {wall:.3} s wall \
         ({rtf:.1}x real time)\n\
         samples: {fresh} fresh, {dup} resent, {rej} rejected; commands sent: {sent} \
         (non-finite replaced: {nf}); link losses: {ll}\n\
         link gaps: {gaps} ({ridden} ticks ridden through); samples from the sim host's hold: \
         {held}; safe stops: {stops} (last: {why})\n\
         lateness p50/p99/p99.9/max: {lp50:.1}/{lp99:.1}/{lp999:.1}/{lmax:.1} us; \
         compute p50/max: {cp50:.1}/{cmax:.1} us\n\
         pelvis height: final {hf:.4} m (target {hip_height:.3}), min {hmin:.4}, max {hmax:.4}; \
         tilt: final {tf:.2} deg, max {tm:.2} deg\n\
         walk: {wt:.1} s walking, {wd:.2} m forward, mean speed {wv:.3} m/s (commanded {wc:.3}); \
         total distance {td:.2} m; fell: {fell}\n\
         final state: {state}; trajectory digest {digest}",
        wt = s.walk.time,
        wd = s.walk.distance,
        wv = s.walk.mean_speed,
        wc = s.walk.commanded_speed,
        td = s.walk.total_distance,
        fell = if s.fell { "YES" } else { "no" },
        pacing = s.pacing,
        ticks = s.ticks,
        missed = s.missed_ticks,
        sim = s.sim_time,
        wall = s.wall_time,
        rtf = s.real_time_factor,
        fresh = s.samples_fresh,
        dup = s.samples_duplicate,
        rej = s.samples_rejected,
        sent = s.commands_sent,
        nf = s.nonfinite_commands_replaced,
        ll = s.link_losses,
        gaps = s.link_gaps,
        ridden = s.ridden_through_ticks,
        held = s.peer_held_samples,
        stops = s.safe_stops,
        why = s.safe_stop_reason,
        lp50 = s.lateness_ns.p50 as f64 * 1e-3,
        lp99 = s.lateness_ns.p99 as f64 * 1e-3,
        lp999 = s.lateness_ns.p999 as f64 * 1e-3,
        lmax = s.lateness_ns.max as f64 * 1e-3,
        cp50 = s.compute_ns.p50 as f64 * 1e-3,
        cmax = s.compute_ns.max as f64 * 1e-3,
        hf = s.pelvis.height_final,
        hmin = s.pelvis.height_min,
        hmax = s.pelvis.height_max,
        tf = s.pelvis.tilt_final_deg,
        tm = s.pelvis.tilt_max_deg,
        state = s.final_state,
        digest = s.trajectory_digest,
    )
}

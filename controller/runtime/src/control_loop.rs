//! The control loop: receive the newest sensor sample, tick the controller, send the command,
//! keep statistics. Lockstep mode ticks on each sensor sample; realtime mode ticks on absolute
//! 1 kHz deadlines and answers the newest sample it has.
//!
//! Gaps in the sensor samples ([`GapWatch`]): a gap shorter than the ride-through bound does not
//! end the walk. In realtime the loop keeps ticking on its clock with the last good sample, so
//! the phase runs on and the DMP targets go out as before (those ticks count as ridden through);
//! the next fresh sample is taken up where the walk is, without a jump. A gap past the bound is
//! a safe stop ([`Controller::safe_stop`]): stance hold until samples return, then the robot
//! stands up and `start` works again. In lockstep the loop does not tick without a sample (the
//! sim waits too), so a gap there is a stalled machine, measured on the wall clock like the
//! rest; `dmpwalk hil` gives lockstep runs a bound of a second or more, so a loaded machine does
//! not change a deterministic run.
//!
//! The loop is written once over a [`FrameSource`] (one per pacing mode, [`crate::frames`]), a
//! [`LoopPort`] and a [`Clock`]: [`run_loop`] runs it on the iceoryx2 ports and the monotonic
//! clock, [`run_frames`] on anything else (the tests' scripted ports and fake clocks).
//!
//! IPC at the floor: the next command sample is loaned before the wait and the controller fills
//! it in place; the sensor sample is read in place in shared memory (checked, ticked on,
//! recorded) and goes back to the publisher at the end of the tick. Only a realtime loop keeps a
//! copy of the last good sample, after the command is out, to ride a gap through on it.
//!
//! Inside a tick there is no allocation, lock, logging or syscall other than the iceoryx2 calls
//! and the deadline sleep. Waiting for a sample in lockstep is a bounded spin followed by short
//! sleeps, never an unbounded busy loop; with [`LockstepWait::Block`] (the trial runner's pool
//! when it runs more than one trial per two cores) it blocks on the sim host's wake-up instead
//! ([`crate::ipc::LockstepWake`]; the command's wake-up goes back the same way), so the two
//! processes of a lockstep run take turns on one core.

use std::sync::atomic::{AtomicBool, Ordering};

use dmpwalk_core::fall::{fallen, tilt_from_quaternion};
use dmpwalk_core::state::{ControllerState, SafeStopReason};
use ipc_schema::{command_mode, CommandSample, ControllerStatus, SensorSample, JOINT_COUNT};

use crate::config::Pacing;
use crate::frames::{Frame, FrameSource, LockstepFrames, RealtimeFrames};
use crate::ipc::{ControllerPorts, LockstepPorts, LoopPort};
use crate::rt::{Clock, LoopStats, MonotonicClock, Percentiles};
use crate::sample_check::{SampleChecker, SampleVerdict};
use crate::telemetry::{TelemetrySink, TickRecord};
use dmpwalk_core::control::Controller;

/// Status is published every this many ticks (50 Hz at 1 kHz).
const STATUS_EVERY: u64 = 20;
/// How often the monitor looks at the loop's shared state.
const MONITOR_PERIOD: std::time::Duration = std::time::Duration::from_millis(5);
/// Operator requests are polled every this many ticks.
const REQUESTS_EVERY: u64 = 10;
/// In realtime a gap in the samples starts once none has come for this many periods: the
/// sensor side runs on its own clock, so a sample may land just after the tick that expected
/// it; half a period of slack keeps that jitter out of the count.
const GAP_AFTER_PERIODS: f64 = 1.5;

/// What a tick (or a lockstep wait) without a fresh sample means for the walk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GapEvent {
    /// Not (yet) a gap: within the sensor side's jitter.
    None,
    /// Inside a gap shorter than the bound: tick on the last good sample.
    RideThrough,
    /// The gap has just passed the bound: make the safe stop.
    SafeStop,
    /// Past the bound, the safe stop already made.
    Stopped,
}

/// No fresh sample at some instant: what it means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Silence {
    /// For the walk.
    event: GapEvent,
    /// The link has just been declared lost (no fresh sample for the link timeout).
    link_lost: bool,
}

/// The gaps in the sensor stream and the link they make, on the loop's clock (ns): counted,
/// ridden through up to the bound, past it a safe stop; past the link timeout the link is
/// lost. The one place both pacing modes keep this. Plain counters, allocation-free.
#[derive(Debug, Clone)]
struct GapWatch {
    /// A gap starts after this long without a fresh sample.
    gap_ns: u64,
    /// Gaps up to this long are ridden through.
    ride_through_ns: u64,
    /// The link is lost after this long without a fresh sample.
    link_timeout_ns: u64,
    /// When the last fresh sample came (None before the first).
    last_fresh_ns: Option<u64>,
    /// Inside a gap now.
    in_gap: bool,
    /// The current gap went past the bound.
    stopped: bool,
    /// Fresh samples arrive.
    linked: bool,
    /// Gaps so far.
    gaps: u64,
    /// Ticks run on the last good sample inside gaps.
    ridden: u64,
    /// Times the link was lost.
    link_losses: u64,
}

/// What a fresh sample ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct GapEnd {
    /// The gap it ends went past the bound unseen (the loop itself was stalled): make the safe
    /// stop now.
    safe_stop: bool,
    /// Samples are back after a safe stop: stand up from where the robot is.
    returned: bool,
    /// The link is up again (or for the first time).
    link_up: bool,
}

impl GapWatch {
    fn new(gap_ns: u64, ride_through_ns: u64, link_timeout_ns: u64) -> Self {
        Self {
            gap_ns,
            ride_through_ns,
            link_timeout_ns,
            last_fresh_ns: None,
            in_gap: false,
            stopped: false,
            linked: false,
            gaps: 0,
            ridden: 0,
            link_losses: 0,
        }
    }

    /// No fresh sample at `now`; `ticking`: the loop ticks on the last good sample now (a
    /// realtime tick), which counts as ridden through inside a gap within the bound.
    #[inline]
    fn without_sample(&mut self, now: u64, ticking: bool) -> Silence {
        let Some(last) = self.last_fresh_ns else {
            return Silence {
                event: GapEvent::None,
                link_lost: false,
            };
        };
        let since = now.saturating_sub(last);
        let link_lost = self.linked && since > self.link_timeout_ns;
        if link_lost {
            self.linked = false;
            self.link_losses += 1;
        }
        let event = if since <= self.gap_ns {
            GapEvent::None
        } else {
            if !self.in_gap {
                self.in_gap = true;
                self.gaps += 1;
            }
            if self.stopped {
                GapEvent::Stopped
            } else if since > self.ride_through_ns {
                self.stopped = true;
                GapEvent::SafeStop
            } else {
                if ticking {
                    self.ridden += 1;
                }
                GapEvent::RideThrough
            }
        };
        Silence { event, link_lost }
    }

    /// A fresh sample at `now`: the end of any gap.
    #[inline]
    fn fresh(&mut self, now: u64) -> GapEnd {
        let link_up = !self.linked;
        self.linked = true;
        let Some(last) = self.last_fresh_ns.replace(now) else {
            return GapEnd {
                link_up,
                ..GapEnd::default()
            };
        };
        let since = now.saturating_sub(last);
        if !self.in_gap && since > self.gap_ns {
            // Seen only at its end: the loop itself did not run meanwhile.
            self.gaps += 1;
        }
        let safe_stop = !self.stopped && since > self.ride_through_ns;
        let end = GapEnd {
            safe_stop,
            returned: self.stopped || safe_stop,
            link_up,
        };
        self.in_gap = false;
        self.stopped = false;
        end
    }
}

/// State the loop shares with non-realtime threads (a monitor that logs, the daemon's
/// watchdog and readiness notifications): plain atomics, written with relaxed stores in the
/// loop (no syscall, no lock).
#[derive(Debug, Default)]
pub struct LoopShared {
    /// Ticks run: advances only while the loop runs (the watchdog's heartbeat).
    pub ticks: std::sync::atomic::AtomicU64,
    /// The controller's state, as the wire's number (`ipc_schema::controller_state`).
    pub state: std::sync::atomic::AtomicU32,
    /// 1 while fresh sensor samples arrive.
    pub linked: std::sync::atomic::AtomicU32,
    /// Times the link was lost.
    pub link_losses: std::sync::atomic::AtomicU64,
    /// Gaps in the sensor samples.
    pub link_gaps: std::sync::atomic::AtomicU64,
    /// Ticks ridden through on the last good sample.
    pub ridden_through: std::sync::atomic::AtomicU64,
    /// Safe stops made.
    pub safe_stops: std::sync::atomic::AtomicU64,
    /// Why the last one was made (`ipc_schema::safe_stop_reason`).
    pub safe_stop_reason: std::sync::atomic::AtomicU32,
    /// The ride-through bound (µs), for the monitor's messages.
    pub ride_through_us: std::sync::atomic::AtomicU64,
    /// Samples rejected.
    pub rejected: std::sync::atomic::AtomicU64,
    /// Sensor time of the last fresh sample (f64 bits).
    pub time_bits: std::sync::atomic::AtomicU64,
    /// Set when the loop has ended.
    pub finished: AtomicBool,
}

impl LoopShared {
    /// Sensor time of the last fresh sample (s).
    pub fn time(&self) -> f64 {
        f64::from_bits(self.time_bits.load(Ordering::Relaxed))
    }

    /// The controller's state (the loop stores only [`ControllerState::wire`] values; the
    /// initial 0 is waiting).
    pub fn state(&self) -> ControllerState {
        ControllerState::from_wire(self.state.load(Ordering::Relaxed))
            .unwrap_or(ControllerState::Waiting)
    }
}

/// Logs the loop's events (link lost and back, state changes, rejected samples) from a
/// non-realtime thread, so the loop itself never logs. Ends when the loop finishes.
pub fn spawn_monitor(shared: std::sync::Arc<LoopShared>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut linked = 0;
        let mut state = None;
        let mut rejected = 0;
        let mut safe_stops = 0;
        let mut ridden_at_loss = 0;
        loop {
            let done = shared.finished.load(Ordering::Relaxed);
            let l = shared.linked.load(Ordering::Relaxed);
            let st = Some(shared.state());
            let r = shared.rejected.load(Ordering::Relaxed);
            let stops = shared.safe_stops.load(Ordering::Relaxed);
            let ridden = shared.ridden_through.load(Ordering::Relaxed);
            let bound_ms = shared.ride_through_us.load(Ordering::Relaxed) as f64 * 1e-3;
            let t = shared.time();
            if l != linked {
                if l == 1 {
                    if ridden > ridden_at_loss {
                        tracing::info!(
                            "sensor link up at t = {t:.3} s ({} ticks ridden through since it \
                             was lost)",
                            ridden - ridden_at_loss
                        );
                    } else {
                        tracing::info!("sensor link up at t = {t:.3} s");
                    }
                } else if shared.link_losses.load(Ordering::Relaxed) > 0 {
                    tracing::warn!(
                        "sensor link lost at t = {t:.3} s: riding through on the last sample for \
                         up to {bound_ms} ms"
                    );
                    ridden_at_loss = ridden;
                }
                linked = l;
            }
            if stops != safe_stops {
                let reason = shared.safe_stop_reason.load(Ordering::Relaxed);
                let why = match reason {
                    ipc_schema::safe_stop_reason::LINK_GAP => format!(
                        "no sensor sample for more than the ride-through bound of {bound_ms} ms \
                         (last at t = {t:.3} s): stance hold; the robot stands up when samples \
                         return, then `dmpwalk start` walks again"
                    ),
                    ipc_schema::safe_stop_reason::NO_GROUND => {
                        "a swing foot found no ground within the adaptation's search depth: \
                         the walk ramps down to standing"
                            .to_string()
                    }
                    ipc_schema::safe_stop_reason::DMP_FAULT => {
                        "the DMPs refused a step: holding the last pose".to_string()
                    }
                    _ => format!("reason {reason}"),
                };
                tracing::warn!("safe stop ({} so far): {why}", stops);
                safe_stops = stops;
            }
            if let Some(s) = st.filter(|_| st != state) {
                tracing::info!("controller state: {}", s.name());
                state = st;
            }
            if r != rejected {
                tracing::warn!(
                    "{} sensor sample(s) rejected (non-finite, out of range or out of sequence)",
                    r - rejected
                );
                rejected = r;
            }
            if done {
                return;
            }
            std::thread::sleep(MONITOR_PERIOD);
        }
    })
}

/// What the loop is asked to do.
#[derive(Debug, Clone)]
pub struct LoopOptions {
    /// Lockstep or realtime.
    pub pacing: Pacing,
    /// Control period (s).
    pub period: f64,
    /// Stop after this much sensor time (lockstep) or wall time (realtime) since the first
    /// sample, if given (s).
    pub duration: Option<f64>,
    /// A link with no fresh sample for this long is reported lost (s).
    pub link_timeout: f64,
    /// Gaps in the samples up to this long are ridden through; longer ones end in a safe stop
    /// (s).
    pub ride_through: f64,
    /// Give up if no first sample arrives within this (s).
    pub connect_timeout: f64,
    /// How a lockstep loop waits for its peer (realtime pacing ignores it).
    pub lockstep_wait: LockstepWait,
}

/// Why the loop ended early.
#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    /// No sensor sample ever arrived.
    #[error("no sensor sample within {0} s: is the sim host (or robot) running with the same service prefix?")]
    NoPeer(f64),
    /// A watched child process (the sim host) exited.
    #[error("the sim host exited ({0}) before the run ended")]
    PeerExited(String),
    /// The lockstep wake-up ports could not be opened.
    #[error(transparent)]
    Ipc(#[from] crate::ipc::IpcError),
}

/// How a lockstep loop waits for the sim host's next sample (`--lockstep-wait` of `hil` and
/// `trial`; the trial runner chooses it for its pool, [`LockstepWait::Poll`] elsewhere). Either
/// way the run is the same, sample for sample: only the wall time differs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum LockstepWait {
    /// Spin, then yield, then nap (and the sim host spins for the command): fastest when the
    /// run has a core per process (`dmpwalk hil`, one trial on two cores).
    #[default]
    Poll,
    /// Block on the peer's wake-ups ([`crate::ipc::LockstepWake`]; the sim host blocks on the
    /// controller's): the two processes take turns on one core, for trial pools that run a
    /// trial per core. Each wake-up costs a context switch, so a run alone is slower.
    Block,
}

impl LockstepWait {
    /// The word for it on the command line: `poll` or `block`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Poll => "poll",
            Self::Block => "block",
        }
    }
}

impl std::fmt::Display for LockstepWait {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A lockstep wait that is neither `poll` nor `block`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?}: expected \"poll\" (spin for the peer, the default) or \"block\" (sleep on its wake-ups)")]
pub struct LockstepWaitError(String);

impl std::str::FromStr for LockstepWait {
    type Err = LockstepWaitError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "poll" => Ok(Self::Poll),
            "block" => Ok(Self::Block),
            _ => Err(LockstepWaitError(s.to_string())),
        }
    }
}

/// Extremes of the pelvis over a run.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct PelvisSummary {
    /// Lowest pelvis height (m).
    pub height_min: f64,
    /// Highest pelvis height (m).
    pub height_max: f64,
    /// Pelvis height at the end (m).
    pub height_final: f64,
    /// Largest torso tilt from vertical (deg).
    pub tilt_max_deg: f64,
    /// Tilt at the end (deg).
    pub tilt_final_deg: f64,
    /// Pelvis position at the end (m).
    pub position_final: [f64; 3],
}

/// What the robot did while walking (controller state WALK, after the start ramp).
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct WalkSummary {
    /// Sensor time in the WALK state (s).
    pub time: f64,
    /// Forward (x) distance of the pelvis over that time (m).
    pub distance: f64,
    /// Total horizontal distance from the first sample to the last (m).
    pub total_distance: f64,
    /// distance / time (m/s).
    pub mean_speed: f64,
    /// The commanded speed averaged over the same time (m/s).
    pub commanded_speed: f64,
}

/// What a run did, printed by `dmpwalk hil` and written to `summary.json`.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RunSummary {
    /// "lockstep" or "realtime".
    pub pacing: String,
    /// Ticks of the controller. Lockstep: one per fresh sample, within the run's sensor-time
    /// duration (answers resent to a peer's duplicates are counted in `samples_duplicate`, not
    /// here), so two runs of one config count the same.
    pub ticks: u64,
    /// Ticks missed (slots skipped after overruns; realtime only).
    pub missed_ticks: u64,
    /// Realtime: the 1 kHz slots from the first deadline to the last, inclusive; every slot is
    /// either a tick or a missed tick, so `ticks + missed_ticks == slots`.
    pub slots: u64,
    /// Realtime: wall time from the first deadline to the last (s).
    pub slots_span: f64,
    /// Sensor time covered (s).
    pub sim_time: f64,
    /// Wall time of the loop (s).
    pub wall_time: f64,
    /// sim_time / wall_time.
    pub real_time_factor: f64,
    /// Wake-up lateness (ns), realtime only.
    pub lateness_ns: Percentiles,
    /// Compute time per tick (ns).
    pub compute_ns: Percentiles,
    /// Fresh samples accepted.
    pub samples_fresh: u64,
    /// Duplicate samples (resends) answered again.
    pub samples_duplicate: u64,
    /// Samples rejected as corrupt or out of sequence.
    pub samples_rejected: u64,
    /// Ticks without a new sample (realtime).
    pub stale_ticks: u64,
    /// Commands sent.
    pub commands_sent: u64,
    /// Commands with a non-finite value that the final guard replaced by a damping command
    /// (never sent as such).
    pub nonfinite_commands_replaced: u64,
    /// Times the sensor link was lost (no fresh sample for the link timeout).
    pub link_losses: u64,
    /// Gaps in the sensor samples (realtime: none for more than 1.5 periods; lockstep: a wait
    /// longer than the link timeout).
    pub link_gaps: u64,
    /// Ticks run on the last good sample inside gaps, within the ride-through bound.
    pub ridden_through_ticks: u64,
    /// Fresh samples the sim host (or robot) sent from its damping hold: it had no fresh
    /// command for its own timeout.
    pub peer_held_samples: u64,
    /// Safe stops (gaps past the ride-through bound, swing feet without ground, DMP faults).
    pub safe_stops: u64,
    /// Why the last safe stop was made ("none" before the first).
    pub safe_stop_reason: String,
    /// Pelvis extremes.
    pub pelvis: PelvisSummary,
    /// The walk: time spent walking, distance and mean speed against the commanded.
    pub walk: WalkSummary,
    /// Whether the robot fell (`dmpwalk_core::fall`: pelvis below 70% of the hip height or torso
    /// tilt over 30°, at any time of the run).
    pub fell: bool,
    /// Telemetry records handed to the writer.
    pub telemetry_records: u64,
    /// Telemetry records dropped because the writer fell behind.
    pub telemetry_dropped: u64,
    /// The controller's state at the end.
    pub final_state: String,
    /// FNV-1a digest of every accepted sample's joint and pelvis state: equal digests mean
    /// bit-identical trajectories.
    pub trajectory_digest: String,
}

impl RunSummary {
    /// Whether the machine disturbed this run: link gaps or losses, ticks ridden through, or
    /// samples from the peer's damping hold. In lockstep each is a process stalled past the
    /// wall-time bounds, and the run is not the deterministic one (its digest differs).
    pub fn machine_disturbed(&self) -> bool {
        self.link_gaps + self.link_losses + self.ridden_through_ticks + self.peer_held_samples > 0
    }
}

/// FNV-1a over 64-bit words (the bit patterns of the floats).
#[derive(Debug, Clone, Copy)]
struct Digest(u64);

impl Digest {
    fn new() -> Self {
        Digest(0xcbf2_9ce4_8422_2325)
    }
    #[inline]
    fn words(&mut self, values: &[f64]) {
        for v in values {
            self.0 ^= v.to_bits();
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

fn all_finite(c: &CommandSample) -> bool {
    c.q_des
        .iter()
        .chain(&c.qd_des)
        .chain(&c.kp)
        .chain(&c.kd)
        .all(|v| v.is_finite())
}

/// The final guard before the wire: a command with any non-finite value becomes a pure
/// damping command with finite values. Returns whether it had to.
#[inline]
pub fn guard_command(c: &mut CommandSample, damping: f64) -> bool {
    if all_finite(c) {
        return false;
    }
    c.mode = command_mode::DAMP;
    c.q_des = [0.0; JOINT_COUNT];
    c.qd_des = [0.0; JOINT_COUNT];
    c.kp = [0.0; JOINT_COUNT];
    c.kd = [damping; JOINT_COUNT];
    true
}

/// A child process the loop watches (the sim host, under `dmpwalk hil`).
pub trait Watched {
    /// `Some(description)` once the process has exited.
    fn exited(&mut self) -> Option<String>;
}

impl Watched for std::process::Child {
    fn exited(&mut self) -> Option<String> {
        match self.try_wait() {
            Ok(Some(status)) => Some(status.to_string()),
            _ => None,
        }
    }
}

struct Tracker {
    summary: RunSummary,
    digest: Digest,
    first_time: Option<f64>,
    last_time: f64,
    tilt_max: f64,
    /// Torso tilt of the last fresh sample (rad).
    tilt_last: f64,
    hmin: f64,
    hmax: f64,
    first_xy: Option<[f64; 2]>,
    last_x: f64,
    commanded: f64,
}

impl Tracker {
    fn new(pacing: Pacing) -> Self {
        Self {
            summary: RunSummary {
                pacing: match pacing {
                    Pacing::Lockstep => "lockstep".into(),
                    Pacing::Realtime => "realtime".into(),
                },
                ..RunSummary::default()
            },
            digest: Digest::new(),
            first_time: None,
            last_time: 0.0,
            tilt_max: 0.0,
            tilt_last: 0.0,
            hmin: f64::INFINITY,
            hmax: f64::NEG_INFINITY,
            first_xy: None,
            last_x: 0.0,
            commanded: 0.0,
        }
    }

    /// Walking bookkeeping, after `observe` for the same sample.
    #[inline]
    fn observe_walk(&mut self, s: &SensorSample, dt: f64, walking: bool, commanded_speed: f64) {
        let x = s.pelvis_position[0];
        if walking && dt > 0.0 {
            let w = &mut self.summary.walk;
            w.time += dt;
            w.distance += x - self.last_x;
            self.commanded += commanded_speed * dt;
        }
        self.last_x = x;
        let first = *self.first_xy.get_or_insert([x, s.pelvis_position[1]]);
        self.summary.walk.total_distance = (x - first[0]).hypot(s.pelvis_position[1] - first[1]);
    }

    #[inline]
    fn observe(&mut self, s: &SensorSample) {
        self.digest.words(&s.q);
        self.digest.words(&s.qd);
        self.digest.words(&s.pelvis_position);
        self.digest.words(&s.pelvis_orientation);
        if self.first_time.is_none() {
            self.first_time = Some(s.time);
        }
        self.last_time = s.time;
        if s.status & ipc_schema::sensor_status::DAMPING_HOLD != 0 {
            self.summary.peer_held_samples += 1;
        }
        let h = s.pelvis_position[2];
        self.hmin = self.hmin.min(h);
        self.hmax = self.hmax.max(h);
        let tilt = tilt_from_quaternion(&s.pelvis_orientation);
        self.tilt_max = self.tilt_max.max(tilt);
        self.tilt_last = tilt;
        self.summary.pelvis.height_final = h;
        self.summary.pelvis.tilt_final_deg = tilt.to_degrees();
        self.summary.pelvis.position_final = s.pelvis_position;
    }

    fn elapsed_sensor_time(&self) -> f64 {
        self.first_time.map_or(0.0, |t0| self.last_time - t0)
    }
}

/// What the loop talks to besides its ports.
pub struct LoopLinks<'a> {
    /// Set by a signal handler to stop the loop.
    pub stop: &'a AtomicBool,
    /// A child process whose exit ends the run (the sim host under `hil`).
    pub watched: Option<&'a mut dyn Watched>,
    /// Where per-tick telemetry goes.
    pub telemetry: Option<&'a mut TelemetrySink>,
    /// State shared with non-realtime threads.
    pub shared: &'a LoopShared,
    /// Gait requests from inside the process (e.g. a config reload), handled like the
    /// operator's.
    pub local_requests: Option<&'a mut rtrb::Consumer<ipc_schema::GaitRequest>>,
}

/// Fills a tick's telemetry record as the loop hands it out: the sample's and the command's
/// part, then the controller's. Lateness and compute time are the loop's own (the caller's).
#[inline]
pub fn fill_tick_record(
    record: &mut TickRecord,
    controller: &Controller,
    sample: &SensorSample,
    cmd: &CommandSample,
) {
    // The sample's part first: the controller's matches its adjustment to the record's seq.
    record.fill_io(sample, cmd);
    controller.fill_record(record);
}

/// Runs the loop on the controller's iceoryx2 ports and the monotonic clock, with the frame
/// source of `opts.pacing`, until `stop` is set, `duration` is reached, or the link cannot be
/// made.
pub fn run_loop(
    ports: &ControllerPorts,
    controller: &mut Controller,
    opts: &LoopOptions,
    links: LoopLinks<'_>,
) -> Result<RunSummary, LoopError> {
    tracing::info!(
        "waiting for sensor samples ({:?} pacing, connect timeout {} s)",
        opts.pacing,
        opts.connect_timeout
    );
    let mut clock = MonotonicClock;
    match opts.pacing {
        Pacing::Lockstep => {
            let frames = LockstepFrames::new(opts.period);
            match opts.lockstep_wait {
                // Block on the sim host's wake-ups instead of polling (it sends them once it
                // sees this notifier; without one it spins for the command).
                LockstepWait::Block => {
                    let ports = LockstepPorts {
                        ports,
                        wake: ports.lockstep_wake()?,
                    };
                    run_frames(&ports, &mut clock, frames, controller, opts, links)
                }
                LockstepWait::Poll => {
                    run_frames(ports, &mut clock, frames, controller, opts, links)
                }
            }
        }
        Pacing::Realtime => {
            if !crate::rt::tighten_timer_slack() {
                tracing::warn!("cannot set the control thread's timer slack; wake-ups may be late");
            }
            let frames = RealtimeFrames::new(opts.period, clock.now_ns());
            run_frames(ports, &mut clock, frames, controller, opts, links)
        }
    }
}

/// No fresh sample at `now` (a lockstep wait, or a realtime tick when `ticking`): the link and
/// gap handling of both pacing modes. Returns whether the tick rides a gap through.
#[inline]
fn on_silence(
    gaps: &mut GapWatch,
    checker: &mut SampleChecker,
    controller: &mut Controller,
    shared: &LoopShared,
    now: u64,
    ticking: bool,
) -> bool {
    let silence = gaps.without_sample(now, ticking);
    if silence.link_lost {
        // A restarted peer counts from 0 again.
        checker.reset_sequence();
        shared.link_losses.fetch_add(1, Ordering::Relaxed);
        shared.linked.store(0, Ordering::Relaxed);
    }
    if silence.event == GapEvent::SafeStop {
        controller.safe_stop();
        // Seen by the monitor and the watchdog at once, tick or no tick.
        publish_gaps(shared, gaps, controller);
    }
    silence.event == GapEvent::RideThrough && ticking
}

/// The controller's state and the gap counters, into the shared state.
#[inline]
fn publish_gaps(shared: &LoopShared, gaps: &GapWatch, controller: &Controller) {
    shared
        .state
        .store(controller.state().wire(), Ordering::Relaxed);
    shared.link_gaps.store(gaps.gaps, Ordering::Relaxed);
    shared.ridden_through.store(gaps.ridden, Ordering::Relaxed);
    shared.safe_stop_reason.store(
        SafeStopReason::wire_of(controller.safe_stop_reason),
        Ordering::Relaxed,
    );
    shared
        .safe_stops
        .store(controller.safe_stops, Ordering::Relaxed);
}

/// [`run_loop`]'s loop over any frame source, port and clock: what the tests drive with a
/// scripted port on a fake clock.
pub fn run_frames<P: LoopPort, C: Clock, F: FrameSource>(
    port: &P,
    clock: &mut C,
    mut frames: F,
    controller: &mut Controller,
    opts: &LoopOptions,
    links: LoopLinks<'_>,
) -> Result<RunSummary, LoopError> {
    let LoopLinks {
        stop,
        mut watched,
        mut telemetry,
        shared,
        mut local_requests,
    } = links;
    let pacing = if F::CLOCKED {
        Pacing::Realtime
    } else {
        Pacing::Lockstep
    };
    let mut record = TickRecord::zeroed();
    let mut last_compute = 0u64;
    let mut stats = LoopStats::new();
    // In lockstep the sequence advances by exactly one; a realtime tick may skip samples.
    let mut checker = SampleChecker::new(if F::CLOCKED { 0 } else { 1 });
    let mut tracker = Tracker::new(pacing);
    let mut status = ControllerStatus::zeroed();
    // Realtime: the last good sample, to tick on through a gap; copied when the command is out.
    let mut last_good = SensorSample::zeroed();
    // The last command sent: what a lockstep duplicate is answered with, and what is recorded.
    let mut last_cmd = CommandSample::zeroed();
    let mut next_cmd: Option<P::Command> = None;
    let link_timeout_ns = (opts.link_timeout * 1e9) as u64;
    let connect_timeout_ns = (opts.connect_timeout * 1e9) as u64;
    let gap_ns = if F::CLOCKED {
        (GAP_AFTER_PERIODS * opts.period * 1e9) as u64
    } else {
        link_timeout_ns
    };
    let mut gaps = GapWatch::new(gap_ns, (opts.ride_through * 1e9) as u64, link_timeout_ns);
    shared
        .ride_through_us
        .store((opts.ride_through * 1e6) as u64, Ordering::Relaxed);
    let started = clock.now_ns();
    let mut said_waiting = false;
    let mut have_command = false;
    let mut first_wall_ns: Option<u64> = None;

    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        // The next command's sample, loaned before the wait: off the path from sample to
        // command.
        if next_cmd.is_none() {
            next_cmd = port.loan_command();
        }
        // 1. The next frame: lockstep waits for a sample; realtime sleeps to its deadline.
        let (sample, tick_start, lateness, missed) =
            match frames.next_frame(port, clock, gaps.linked) {
                Frame::Tick {
                    sample,
                    start_ns,
                    lateness_ns,
                    missed,
                } => (sample, start_ns, lateness_ns, missed),
                Frame::Waiting { now_ns: now } => {
                    if stop.load(Ordering::Relaxed) {
                        continue;
                    }
                    if let Some(w) = watched.as_deref_mut() {
                        if let Some(how) = w.exited() {
                            return Err(LoopError::PeerExited(how));
                        }
                    }
                    let waited = now.saturating_sub(started);
                    if !gaps.linked && !said_waiting && waited > 1_000_000_000 {
                        // Before the first sample: not yet a realtime tick.
                        tracing::info!("still waiting for the first sensor sample...");
                        said_waiting = true;
                    }
                    if !gaps.linked && tracker.first_time.is_none() && waited > connect_timeout_ns {
                        return Err(LoopError::NoPeer(opts.connect_timeout));
                    }
                    // No tick without a sample in lockstep: nothing is ridden through, but a wait
                    // past the bound is a safe stop all the same.
                    on_silence(&mut gaps, &mut checker, controller, shared, now, false);
                    continue;
                }
            };

        // 2. Validate, in place.
        let fresh_sample = sample
            .as_deref()
            .filter(|s| checker.check(s) == SampleVerdict::Fresh);
        let mut ridden_through = false;
        if let Some(s) = fresh_sample {
            let end = gaps.fresh(tick_start);
            if end.safe_stop {
                controller.safe_stop();
            }
            if end.returned {
                controller.samples_returned(s);
            }
            if end.link_up {
                shared.linked.store(1, Ordering::Relaxed);
            }
            first_wall_ns.get_or_insert(tick_start);
        } else if F::CLOCKED {
            tracker.summary.stale_ticks += 1;
            ridden_through = on_silence(
                &mut gaps,
                &mut checker,
                controller,
                shared,
                tick_start,
                true,
            );
        }

        // 3. Tick into the loaned command and send it. A fresh sample is ticked on; realtime
        // without one keeps integrating on its clock with the last good sample (riding a gap
        // through, or holding the stance of a safe stop); a lockstep duplicate (the peer resends
        // while it waits) is answered again, unchanged.
        let tick_on = match fresh_sample {
            Some(s) => Some((s, frames.fresh_dt(s.time))),
            None if have_command && F::CLOCKED => Some((&last_good, frames.stale_dt())),
            None => None,
        };
        // Realtime: every slot is a tick. Lockstep: a tick per fresh sample, so the count is the
        // run's own and not how often a waiting peer resent (a resent answer is not a tick).
        let counted = F::CLOCKED || tick_on.is_some();
        let resend = tick_on.is_none() && gaps.linked && have_command;
        if tick_on.is_some() || resend {
            let mut loan = next_cmd.take().or_else(|| port.loan_command());
            let replaced = match loan.as_deref_mut() {
                Some(cmd) => {
                    match tick_on {
                        Some((s, dt)) => controller.tick(s, dt, cmd),
                        None => *cmd = last_cmd,
                    }
                    let replaced = guard_command(cmd, controller.damping());
                    last_cmd = *cmd;
                    replaced
                }
                None => {
                    if let Some((s, dt)) = tick_on {
                        controller.tick(s, dt, &mut last_cmd);
                    }
                    guard_command(&mut last_cmd, controller.damping())
                }
            };
            if let Some(cmd) = loan {
                if port.send_command(cmd) {
                    tracker.summary.commands_sent += 1;
                    port.notify_peer();
                }
            }
            if replaced {
                tracker.summary.nonfinite_commands_replaced += 1;
            }
        }

        // 4. Bookkeeping, after the command is out.
        if let Some((s, dt)) = tick_on {
            // One record per tick of the controller: a resent answer is not a new tick.
            if let Some(sink) = telemetry.as_deref_mut() {
                fill_tick_record(&mut record, controller, s, &last_cmd);
                record.lateness_ns = lateness;
                record.compute_ns = last_compute;
                record.ridden_through = ridden_through as u32;
                record.link_gaps = gaps.gaps;
                record.safe_stops = controller.safe_stops;
                sink.push(&record);
            }
            if fresh_sample.is_some() {
                shared.time_bits.store(s.time.to_bits(), Ordering::Relaxed);
                tracker.observe(s);
                tracker.observe_walk(
                    s,
                    dt,
                    controller.state() == ControllerState::Walk,
                    controller.walker().target().speed,
                );
                have_command = true;
            }
        }
        if let Some(s) = fresh_sample.filter(|_| F::CLOCKED) {
            last_good = *s;
        }

        let compute = clock.now_ns().saturating_sub(tick_start);
        last_compute = compute;
        if F::CLOCKED {
            stats.record(lateness, compute, missed);
        } else if counted {
            stats.record_compute(compute);
        }

        // 5. Operator requests and status, at a lower rate (once per counted tick).
        if counted && stats.ticks.is_multiple_of(REQUESTS_EVERY) {
            port.serve_gait_requests(&mut |req| controller.handle_request(req));
            if let Some(q) = local_requests.as_deref_mut() {
                while let Ok(req) = q.pop() {
                    controller.handle_request(&req);
                }
            }
        }
        shared.ticks.store(stats.ticks, Ordering::Relaxed);
        shared.rejected.store(checker.rejected, Ordering::Relaxed);
        publish_gaps(shared, &gaps, controller);
        if counted && stats.ticks.is_multiple_of(STATUS_EVERY) {
            controller.fill_status(&mut status);
            status.ticks = stats.ticks;
            status.missed_ticks = stats.missed;
            status.rejected_samples = checker.rejected;
            status.time = tracker.last_time;
            status.sim_link = gaps.linked as u32;
            status.link_gaps = gaps.gaps;
            status.ridden_through_ticks = gaps.ridden;
            status.lateness_ns = stats.lateness().as_array();
            status.compute_ns = stats.compute().as_array();
            status.pelvis_height = tracker.summary.pelvis.height_final;
            status.tilt = tracker.tilt_last;
            port.publish_status(&status);
        }

        // 6. Duration.
        if let Some(d) = opts.duration {
            let wall = first_wall_ns.map(|t0| tick_start.saturating_sub(t0) as f64 * 1e-9);
            if frames.done(d, tracker.elapsed_sensor_time(), wall) {
                break;
            }
        }
    }

    // Wall time from the first sample on: waiting for the peer to appear is not loop time.
    shared.finished.store(true, Ordering::Relaxed);
    let wall = clock
        .now_ns()
        .saturating_sub(first_wall_ns.unwrap_or(started)) as f64
        * 1e-9;
    let mut s = tracker.summary;
    s.ticks = stats.ticks;
    s.missed_ticks = stats.missed;
    if let Some((slots, span)) = frames.slots() {
        s.slots = slots;
        s.slots_span = span;
    }
    s.link_losses = gaps.link_losses;
    s.sim_time = tracker.first_time.map_or(0.0, |t0| tracker.last_time - t0);
    s.wall_time = wall;
    s.real_time_factor = if wall > 0.0 { s.sim_time / wall } else { 0.0 };
    s.lateness_ns = stats.lateness();
    s.compute_ns = stats.compute();
    s.samples_fresh = checker.fresh;
    s.samples_duplicate = checker.duplicates;
    s.samples_rejected = checker.rejected;
    s.link_gaps = gaps.gaps;
    s.ridden_through_ticks = gaps.ridden;
    s.safe_stops = controller.safe_stops;
    s.safe_stop_reason =
        ipc_schema::safe_stop_reason_name(SafeStopReason::wire_of(controller.safe_stop_reason))
            .into();
    s.pelvis.height_min = if tracker.hmin.is_finite() {
        tracker.hmin
    } else {
        0.0
    };
    s.pelvis.height_max = if tracker.hmax.is_finite() {
        tracker.hmax
    } else {
        0.0
    };
    s.pelvis.tilt_max_deg = tracker.tilt_max.to_degrees();
    if s.walk.time > 0.0 {
        s.walk.mean_speed = s.walk.distance / s.walk.time;
        s.walk.commanded_speed = tracker.commanded / s.walk.time;
    }
    s.fell = fallen(
        s.pelvis.height_min,
        tracker.tilt_max,
        controller.hip_height(),
    );
    s.final_state = controller.state().name().to_string();
    s.trajectory_digest = format!("{:016x}", tracker.digest.0);
    if let Some(sink) = telemetry {
        s.telemetry_records = sink.pushed;
        s.telemetry_dropped = sink.dropped;
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lockstep_wait_reads_its_two_words_and_names_a_wrong_one() {
        for w in [LockstepWait::Poll, LockstepWait::Block] {
            assert_eq!(w.as_str().parse::<LockstepWait>(), Ok(w));
            assert_eq!(w.to_string(), w.as_str());
        }
        assert_eq!(LockstepWait::default(), LockstepWait::Poll);
        let e = "Block".parse::<LockstepWait>().unwrap_err().to_string();
        assert!(
            e.contains("\"Block\"") && e.contains("poll") && e.contains("block"),
            "{e}"
        );
    }

    #[test]
    fn guard_replaces_non_finite_commands() {
        let mut c = CommandSample::zeroed();
        c.mode = command_mode::ACTIVE;
        c.kp = [100.0; 12];
        assert!(!guard_command(&mut c, 5.0));
        assert_eq!(c.mode, command_mode::ACTIVE);
        c.qd_des[4] = f64::NAN;
        assert!(guard_command(&mut c, 5.0));
        assert_eq!(c.mode, command_mode::DAMP);
        assert!(all_finite(&c));
        assert_eq!(c.kd, [5.0; 12]);
    }
}

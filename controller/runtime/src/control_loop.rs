//! The control loop: receive the newest sensor sample, tick the controller, send the command,
//! keep statistics. Lockstep mode ticks on each sensor sample; realtime mode ticks on absolute
//! 1 kHz deadlines and answers the newest sample it has.
//!
//! Inside a tick there is no allocation, lock, logging or syscall other than the iceoryx2 calls
//! and the deadline sleep. Waiting for a sample in lockstep is a bounded spin followed by short
//! sleeps, never an unbounded busy loop (the sim host and the controller share two cores).

use std::ops::{Deref, DerefMut};
use std::sync::atomic::{AtomicBool, Ordering};

use dmpwalk_core::fall::{fallen, tilt_from_quaternion};
use dmpwalk_core::state::ControllerState;
use ipc_schema::{
    command_mode, CommandSample, ControllerStatus, GaitReply, GaitRequest, SensorSample,
};

use crate::config::Pacing;
use crate::rt::{Clock, LoopStats, Pacer, Percentiles};
use crate::sample_check::{SampleChecker, SampleVerdict};
use crate::telemetry::{TelemetrySink, TickRecord};
use dmpwalk_core::control::Controller;

/// How long a lockstep wait busy-polls before it starts yielding the CPU (ns): the sim host
/// usually answers within a physics step (~20 µs).
const SPIN_NS: u64 = 30_000;
/// How long it polls between `sched_yield`s after that, before it starts sleeping (ns): on a
/// loaded machine yielding lets the peer run instead of competing with it.
const YIELD_NS: u64 = 300_000;
/// The first sleep of a lockstep wait after its spin and yields (ns); each next one doubles.
const FIRST_NAP_NS: u64 = 10_000;
/// How long before the first sample the loop says it is still waiting (ns).
const WAITING_NOTE_NS: u64 = 1_000_000_000;
/// The longest single sleep of a lockstep wait (ns).
const MAX_NAP_NS: u64 = 1_000_000;
/// Status is published every this many ticks (50 Hz at 1 kHz).
const STATUS_EVERY: u64 = 20;
/// How often the monitor looks at the loop's shared state.
const MONITOR_PERIOD: std::time::Duration = std::time::Duration::from_millis(5);
/// Operator requests are polled every this many ticks.
const REQUESTS_EVERY: u64 = 10;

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
        loop {
            let done = shared.finished.load(Ordering::Relaxed);
            let l = shared.linked.load(Ordering::Relaxed);
            let st = Some(shared.state());
            let r = shared.rejected.load(Ordering::Relaxed);
            let t = shared.time();
            if l != linked {
                if l == 1 {
                    tracing::info!("sensor link up at t = {t:.3} s");
                } else if shared.link_losses.load(Ordering::Relaxed) > 0 {
                    tracing::warn!(
                        "sensor link lost at t = {t:.3} s: no motion targets until samples return"
                    );
                }
                linked = l;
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
    /// A link with no fresh sample for this long is lost (s).
    pub link_timeout: f64,
    /// Give up if no first sample arrives within this (s).
    pub connect_timeout: f64,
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
    /// Ticks run.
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
    /// Times the sensor link was lost.
    pub link_losses: u64,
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
    c.q_des = [0.0; 12];
    c.qd_des = [0.0; 12];
    c.kp = [0.0; 12];
    c.kd = [damping; 12];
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
        let h = s.pelvis_position[2];
        self.hmin = self.hmin.min(h);
        self.hmax = self.hmax.max(h);
        let tilt = tilt_from_quaternion(&s.pelvis_orientation);
        self.tilt_max = self.tilt_max.max(tilt);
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

/// The loop's view of its ports: the newest sensor sample read in place, a command sample
/// loaned before it is needed and filled in place, the status and the operators' requests.
/// `crate::ipc::ControllerPorts` is the real one (iceoryx2); tests drive the loop with a fake.
pub trait ControllerLink {
    /// A received sensor sample, read where it lies (shared memory for iceoryx2).
    type Received: Deref<Target = SensorSample>;
    /// A loaned command sample, zero-filled, to be filled in place and sent.
    type Loan: DerefMut<Target = CommandSample>;
    /// The next queued sensor sample, if any: one look at the queue.
    fn receive(&self) -> Option<Self::Received>;
    /// The newest queued sensor sample, if any, dropping older ones (the last look finds the
    /// queue empty).
    fn receive_newest(&self) -> Option<Self::Received> {
        let mut newest = None;
        while let Some(s) = self.receive() {
            newest = Some(s);
        }
        newest
    }
    /// A command sample to fill, if one can be loaned.
    fn loan(&self) -> Option<Self::Loan>;
    /// Sends a filled command. False if it could not be sent.
    fn send(&self, command: Self::Loan) -> bool;
    /// Publishes the status.
    fn publish_status(&self, status: &ControllerStatus) -> bool;
    /// Answers every pending gait request with `handle`.
    fn serve_gait_requests(&self, handle: impl FnMut(&GaitRequest) -> GaitReply) -> usize;
}

/// One turn of the loop, as its frame source delivers it.
struct Frame<S> {
    /// A sensor sample that came with this frame, if any.
    sample: Option<S>,
    /// When the frame began (ns, the loop's clock).
    start_ns: u64,
    /// Wake-up lateness (ns; 0 in lockstep).
    lateness_ns: u64,
    /// Slots skipped before this one (realtime overruns).
    missed: u64,
    /// Whether the controller ticks in this frame: every realtime frame does; in lockstep only
    /// a frame with a sample (the others are the wait's pauses, for the loop's housekeeping).
    tick: bool,
}

/// Where the loop's frames come from: one source per pacing mode.
enum FrameSource {
    /// A frame per sensor sample: a bounded spin, then yields, then growing naps, each nap
    /// returned as a frame without a sample so the loop can look at the link and its stop
    /// flag.
    Lockstep {
        /// When the current wait began (ns), if one is under way.
        wait_start: Option<u64>,
        /// The next nap (ns).
        nap: u64,
    },
    /// A frame per deadline of the 1 kHz grid, with the newest sample that arrived by then.
    Realtime {
        pacer: Pacer,
        /// The first and the latest deadline (ns).
        deadlines: Option<(u64, u64)>,
    },
}

impl FrameSource {
    fn new(pacing: Pacing, period_ns: u64, now_ns: u64) -> Self {
        match pacing {
            Pacing::Lockstep => FrameSource::Lockstep {
                wait_start: None,
                nap: FIRST_NAP_NS,
            },
            Pacing::Realtime => FrameSource::Realtime {
                pacer: Pacer::starting_at(period_ns, now_ns),
                deadlines: None,
            },
        }
    }

    fn next<L: ControllerLink>(&mut self, link: &L, clock: &impl Clock) -> Frame<L::Received> {
        match self {
            FrameSource::Lockstep { wait_start, nap } => {
                let start = *wait_start.get_or_insert_with(|| clock.now_ns());
                loop {
                    // One look at the queue: the sim host publishes the next sample only when
                    // it has our answer to this one.
                    if let Some(s) = link.receive() {
                        *wait_start = None;
                        *nap = FIRST_NAP_NS;
                        return Frame {
                            sample: Some(s),
                            start_ns: clock.now_ns(),
                            lateness_ns: 0,
                            missed: 0,
                            tick: true,
                        };
                    }
                    let now = clock.now_ns();
                    let waited = now.saturating_sub(start);
                    if waited > SPIN_NS + YIELD_NS {
                        clock.sleep_until_ns(now + *nap);
                        *nap = (*nap * 2).min(MAX_NAP_NS);
                        return Frame {
                            sample: None,
                            start_ns: clock.now_ns(),
                            lateness_ns: 0,
                            missed: 0,
                            tick: false,
                        };
                    } else if waited > SPIN_NS {
                        clock.pause();
                    } else {
                        core::hint::spin_loop();
                    }
                }
            }
            FrameSource::Realtime { pacer, deadlines } => {
                let wake = pacer.wait_on(clock);
                let first = deadlines.map_or(wake.deadline_ns, |d| d.0);
                *deadlines = Some((first, wake.deadline_ns));
                Frame {
                    sample: link.receive_newest(),
                    start_ns: wake.woke_ns,
                    lateness_ns: wake.lateness_ns(),
                    missed: wake.missed,
                    tick: true,
                }
            }
        }
    }
}

/// The loop's own state between frames.
struct LoopState {
    started_ns: u64,
    last_fresh_ns: u64,
    last_fresh_time: f64,
    last_tick_ns: Option<u64>,
    first_fresh_ns: Option<u64>,
    linked: bool,
    said_waiting: bool,
    have_command: bool,
}

/// Runs the loop on `link` with `clock` until `stop` is set, `duration` is reached, or the
/// link cannot be made.
pub fn run_loop<L: ControllerLink>(
    link: &L,
    clock: &impl Clock,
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
    let mut record = TickRecord::zeroed();
    let mut last_compute = 0u64;
    let mut stats = LoopStats::new();
    let mut checker = SampleChecker::new(match opts.pacing {
        Pacing::Lockstep => 1,
        Pacing::Realtime => 0,
    });
    let mut tracker = Tracker::new(opts.pacing);
    // The newest sample, held where it lies, and the last command sent (for a lockstep resend
    // and the telemetry record).
    let mut latest: Option<L::Received> = None;
    let mut last_cmd = CommandSample::zeroed();
    let mut status = ControllerStatus::zeroed();
    let link_timeout_ns = (opts.link_timeout * 1e9) as u64;
    let connect_timeout_ns = (opts.connect_timeout * 1e9) as u64;
    let period_ns = (opts.period * 1e9) as u64;
    let started = clock.now_ns();
    let mut st = LoopState {
        started_ns: started,
        last_fresh_ns: started,
        last_fresh_time: 0.0,
        last_tick_ns: None,
        first_fresh_ns: None,
        linked: false,
        said_waiting: false,
        have_command: false,
    };

    tracing::info!(
        "waiting for sensor samples ({:?} pacing, connect timeout {} s)",
        opts.pacing,
        opts.connect_timeout
    );
    if opts.pacing == Pacing::Realtime && !crate::rt::tighten_timer_slack() {
        tracing::warn!("cannot set the control thread's timer slack; wake-ups may be late");
    }
    let mut source = FrameSource::new(opts.pacing, period_ns, started);
    // The next command sample, loaned before the wait so that the answer goes out at once.
    let mut next_cmd: Option<L::Loan> = None;

    while !stop.load(Ordering::Relaxed) {
        if next_cmd.is_none() {
            next_cmd = link.loan();
        }
        // 1. The next frame: lockstep waits for a sample; realtime sleeps to its deadline.
        let frame = source.next(link, clock);
        let fresh = match frame.sample {
            Some(s) => {
                let verdict = checker.check(&s);
                latest = Some(s);
                matches!(verdict, SampleVerdict::Fresh)
            }
            None => false,
        };
        if !frame.tick {
            // The lockstep wait's pause: is the peer there, alive, still linked?
            let now = frame.start_ns;
            if let Some(w) = watched.as_deref_mut() {
                if let Some(how) = w.exited() {
                    return Err(LoopError::PeerExited(how));
                }
            }
            if !st.linked && tracker.first_time.is_none() {
                if !st.said_waiting && now - st.started_ns > WAITING_NOTE_NS {
                    // Before the first sample: not yet a realtime tick.
                    tracing::info!("still waiting for the first sensor sample...");
                    st.said_waiting = true;
                }
                if now - st.started_ns > connect_timeout_ns {
                    return Err(LoopError::NoPeer(opts.connect_timeout));
                }
            }
        }

        // 2. The link: up with a fresh sample, lost after `link_timeout` without one.
        if fresh {
            let s = latest.as_deref().expect("a fresh sample is the latest");
            if !st.linked {
                st.linked = true;
                shared.linked.store(1, Ordering::Relaxed);
            }
            shared.time_bits.store(s.time.to_bits(), Ordering::Relaxed);
            st.last_fresh_ns = frame.start_ns;
            st.first_fresh_ns.get_or_insert(frame.start_ns);
            tracker.observe(s);
        } else {
            if frame.tick && opts.pacing == Pacing::Realtime {
                tracker.summary.stale_ticks += 1;
            }
            if st.linked && frame.start_ns - st.last_fresh_ns > link_timeout_ns {
                st.linked = false;
                tracker.summary.link_losses += 1;
                controller.link_lost();
                // A restarted peer counts from 0 again.
                checker.reset_sequence();
                shared.link_losses.fetch_add(1, Ordering::Relaxed);
                shared.linked.store(0, Ordering::Relaxed);
                shared
                    .state
                    .store(controller.state().wire(), Ordering::Relaxed);
            }
        }
        if !frame.tick {
            continue;
        }

        // 3. Tick into the loaned command, in place, and send it; a lockstep resend of the
        // peer gets the last command again.
        let dt = match (opts.pacing, st.last_tick_ns) {
            (Pacing::Lockstep, _) if fresh && st.have_command => {
                latest.as_deref().map_or(opts.period, |s| s.time) - st.last_fresh_time
            }
            (Pacing::Realtime, Some(last)) => (frame.start_ns - last) as f64 * 1e-9,
            _ => opts.period,
        };
        let realtime = opts.pacing == Pacing::Realtime;
        // Whether the controller ticks (a fresh sample, or realtime on its clock), and whether
        // a command goes out at all.
        let ticked = fresh || (realtime && st.linked && st.have_command);
        let answer = ticked || (st.linked && st.have_command);
        if let Some(s) = latest.as_deref().filter(|_| answer) {
            // Without a loan (iceoryx2 refused one) the controller still ticks, into the local
            // copy, and nothing is sent.
            let mut loaned = next_cmd.take();
            if ticked {
                let cmd = match loaned.as_deref_mut() {
                    Some(c) => c,
                    None => &mut last_cmd,
                };
                controller.tick(s, dt, cmd);
                if guard_command(cmd, controller.damping()) {
                    tracker.summary.nonfinite_commands_replaced += 1;
                }
            }
            if let Some(mut cmd) = loaned {
                if ticked {
                    last_cmd = *cmd;
                } else {
                    *cmd = last_cmd;
                }
                if link.send(cmd) {
                    tracker.summary.commands_sent += 1;
                }
            }
            {
                if fresh {
                    tracker.observe_walk(
                        s,
                        dt,
                        controller.state() == ControllerState::Walk,
                        controller.walker().target().speed,
                    );
                    st.last_fresh_time = s.time;
                    st.have_command = true;
                }
                // One record per tick of the controller: a resent answer is not a new tick.
                if let Some(sink) = telemetry.as_deref_mut().filter(|_| ticked) {
                    fill_tick_record(&mut record, controller, s, &last_cmd);
                    record.lateness_ns = frame.lateness_ns;
                    record.compute_ns = last_compute;
                    sink.push(&record);
                }
            }
        }
        st.last_tick_ns = Some(frame.start_ns);

        let compute = clock.now_ns() - frame.start_ns;
        last_compute = compute;
        match opts.pacing {
            Pacing::Lockstep => stats.record_compute(compute),
            Pacing::Realtime => stats.record(frame.lateness_ns, compute, frame.missed),
        }

        // 4. Operator requests and status, at a lower rate.
        if stats.ticks.is_multiple_of(REQUESTS_EVERY) {
            link.serve_gait_requests(|req| controller.handle_request(req));
            if let Some(q) = local_requests.as_deref_mut() {
                while let Ok(req) = q.pop() {
                    controller.handle_request(&req);
                }
            }
        }
        shared.ticks.store(stats.ticks, Ordering::Relaxed);
        shared
            .state
            .store(controller.state().wire(), Ordering::Relaxed);
        shared.rejected.store(checker.rejected, Ordering::Relaxed);
        if stats.ticks.is_multiple_of(STATUS_EVERY) {
            controller.fill_status(&mut status);
            status.ticks = stats.ticks;
            status.missed_ticks = stats.missed;
            status.rejected_samples = checker.rejected;
            status.sim_link = st.linked as u32;
            if !st.linked && tracker.first_time.is_some() {
                status.state = ControllerState::LinkLost.wire();
            }
            status.lateness_ns = stats.lateness().as_array();
            status.compute_ns = stats.compute().as_array();
            if let Some(s) = latest.as_deref() {
                status.time = s.time;
                status.pelvis_height = s.pelvis_position[2];
                status.tilt = tilt_from_quaternion(&s.pelvis_orientation);
            }
            link.publish_status(&status);
        }

        // 5. Duration: sensor time in lockstep, wall time in realtime.
        if let Some(d) = opts.duration {
            let done = match opts.pacing {
                Pacing::Lockstep => tracker.elapsed_sensor_time() >= d - 0.5 * opts.period,
                Pacing::Realtime => st
                    .first_fresh_ns
                    .is_some_and(|t0| (frame.start_ns - t0) as f64 * 1e-9 >= d),
            };
            if done {
                break;
            }
        }
    }

    // Wall time from the first sample on: waiting for the peer to appear is not loop time.
    shared.finished.store(true, Ordering::Relaxed);
    let wall = (clock.now_ns() - st.first_fresh_ns.unwrap_or(st.started_ns)) as f64 * 1e-9;
    let mut s = tracker.summary;
    s.ticks = stats.ticks;
    s.missed_ticks = stats.missed;
    if let FrameSource::Realtime {
        pacer,
        deadlines: Some((first, last)),
    } = &source
    {
        s.slots = (last - first) / pacer.period_ns() + 1;
        s.slots_span = (last - first) as f64 * 1e-9;
    }
    s.sim_time = tracker.first_time.map_or(0.0, |t0| tracker.last_time - t0);
    s.wall_time = wall;
    s.real_time_factor = if wall > 0.0 { s.sim_time / wall } else { 0.0 };
    s.lateness_ns = stats.lateness();
    s.compute_ns = stats.compute();
    s.samples_fresh = checker.fresh;
    s.samples_duplicate = checker.duplicates;
    s.samples_rejected = checker.rejected;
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

    use std::cell::{Cell, RefCell};
    use std::collections::VecDeque;

    use dmpwalk_core::robot::RobotModel;

    use crate::config::Config;
    use crate::files::LoadFile;
    use crate::stack::build_controller;

    /// A clock that only moves when the loop looks at it or sleeps: every look costs `step`,
    /// a pause 2 µs, a sleep jumps to its deadline. It sets `stop` once `stop_at` is passed.
    struct FakeClock {
        now: Cell<u64>,
        step: u64,
        stop_at: u64,
        stop: AtomicBool,
    }

    impl FakeClock {
        fn new(stop_at_s: f64) -> Self {
            Self {
                now: Cell::new(1_000_000_000),
                step: 200,
                stop_at: 1_000_000_000 + (stop_at_s * 1e9) as u64,
                stop: AtomicBool::new(false),
            }
        }

        fn advance(&self, ns: u64) {
            self.now.set(self.now.get() + ns);
            if self.now.get() > self.stop_at {
                self.stop.store(true, Ordering::Relaxed);
            }
        }
    }

    impl Clock for FakeClock {
        fn now_ns(&self) -> u64 {
            self.advance(self.step);
            self.now.get()
        }
        fn sleep_until_ns(&self, deadline_ns: u64) {
            let now = self.now.get();
            self.advance(deadline_ns.saturating_sub(now));
        }
        fn pause(&self) {
            self.advance(2_000);
        }
    }

    /// A robot on the other end of the link: a perfect servo standing upright, which in lockstep
    /// answers each command with the next sample and in realtime publishes a sample every
    /// millisecond of the fake clock; silent after `answers` samples.
    struct FakeRobot<'c> {
        clock: &'c FakeClock,
        realtime: bool,
        inbox: RefCell<VecDeque<SensorSample>>,
        state: RefCell<SensorSample>,
        answers: Cell<u64>,
        published_until: Cell<u64>,
        /// A stall of the machine: the clock jumps this far when this many commands were sent.
        stall: Option<(u64, u64)>,
        sent: Cell<u64>,
    }

    impl<'c> FakeRobot<'c> {
        fn new(clock: &'c FakeClock, realtime: bool, answers: u64) -> Self {
            let mut s = SensorSample::zeroed();
            s.schema_version = ipc_schema::SCHEMA_VERSION;
            s.pelvis_orientation = [1.0, 0.0, 0.0, 0.0];
            s.pelvis_position = [0.0, 0.0, 0.56];
            s.foot_contact = [1, 1];
            s.applied_cmd_seq = u64::MAX;
            s.touchdown_seq = [u64::MAX; 2];
            let robot = Self {
                clock,
                realtime,
                inbox: RefCell::new(VecDeque::new()),
                state: RefCell::new(s),
                answers: Cell::new(answers),
                published_until: Cell::new(clock.now.get()),
                stall: None,
                sent: Cell::new(0),
            };
            if !realtime {
                robot.publish();
            }
            robot
        }

        fn publish(&self) {
            if self.answers.get() == 0 {
                return;
            }
            self.answers.set(self.answers.get() - 1);
            let s = *self.state.borrow();
            self.inbox.borrow_mut().push_back(s);
            let mut st = self.state.borrow_mut();
            st.seq += 1;
            st.time += 1e-3;
        }
    }

    impl ControllerLink for FakeRobot<'_> {
        type Received = Box<SensorSample>;
        type Loan = Box<CommandSample>;

        fn receive(&self) -> Option<Box<SensorSample>> {
            if self.realtime {
                // One sample per elapsed millisecond of the clock.
                while self.published_until.get() + 1_000_000 <= self.clock.now.get() {
                    self.published_until
                        .set(self.published_until.get() + 1_000_000);
                    self.publish();
                }
            }
            self.inbox.borrow_mut().pop_front().map(Box::new)
        }
        fn loan(&self) -> Option<Box<CommandSample>> {
            Some(Box::new(CommandSample::zeroed()))
        }
        fn send(&self, command: Box<CommandSample>) -> bool {
            self.sent.set(self.sent.get() + 1);
            if let Some((at, ns)) = self.stall {
                if self.sent.get() == at {
                    self.clock.advance(ns);
                }
            }
            self.state.borrow_mut().q = command.q_des;
            if !self.realtime {
                self.publish();
            }
            true
        }
        fn publish_status(&self, _: &ControllerStatus) -> bool {
            true
        }
        fn serve_gait_requests(&self, _: impl FnMut(&GaitRequest) -> GaitReply) -> usize {
            0
        }
    }

    fn stand_controller() -> Controller {
        let file =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/stand.toml");
        let config = Config::load(&file).unwrap();
        let robot = RobotModel::load(&config.robot).unwrap();
        build_controller(&config, &robot).unwrap()
    }

    fn run(robot: &FakeRobot<'_>, pacing: Pacing, duration: Option<f64>) -> RunSummary {
        let opts = LoopOptions {
            pacing,
            period: 1e-3,
            duration,
            link_timeout: 0.5,
            connect_timeout: 10.0,
        };
        let shared = LoopShared::default();
        run_loop(
            robot,
            robot.clock,
            &mut stand_controller(),
            &opts,
            LoopLinks {
                stop: &robot.clock.stop,
                watched: None,
                telemetry: None,
                shared: &shared,
                local_requests: None,
            },
        )
        .unwrap()
    }

    #[test]
    fn lockstep_answers_every_sample_once_and_is_deterministic() {
        let digests: Vec<String> = (0..2)
            .map(|_| {
                let clock = FakeClock::new(100.0);
                let robot = FakeRobot::new(&clock, false, u64::MAX);
                let s = run(&robot, Pacing::Lockstep, Some(0.5));
                assert_eq!(s.ticks, 501, "{s:?}");
                assert_eq!((s.samples_fresh, s.commands_sent), (501, 501), "{s:?}");
                assert!((s.sim_time - 0.5).abs() < 1e-9, "{}", s.sim_time);
                assert_eq!((s.link_losses, s.missed_ticks, s.stale_ticks), (0, 0, 0));
                assert!(!s.fell);
                s.trajectory_digest
            })
            .collect();
        assert_eq!(digests[0], digests[1]);
    }

    #[test]
    fn a_silent_link_is_lost_once_after_its_timeout() {
        // 200 samples, then nothing; the loop is stopped 3 s of the fake clock later.
        let clock = FakeClock::new(3.0);
        let robot = FakeRobot::new(&clock, false, 200);
        let s = run(&robot, Pacing::Lockstep, None);
        assert_eq!(s.samples_fresh, 200);
        assert_eq!(s.link_losses, 1, "{s:?}");
        assert_eq!(s.final_state, "link-lost");
    }

    #[test]
    fn realtime_ticks_on_the_clock_and_skips_the_slots_a_stall_took() {
        let clock = FakeClock::new(100.0);
        let mut robot = FakeRobot::new(&clock, true, u64::MAX);
        // A 5.5 ms stall of the machine at the 300th command.
        robot.stall = Some((300, 5_500_000));
        let s = run(&robot, Pacing::Realtime, Some(1.0));
        assert!(s.missed_ticks >= 5, "{s:?}");
        assert_eq!(s.ticks + s.missed_ticks, s.slots, "{s:?}");
        assert!((s.slots as i64 - 1000).abs() <= 2, "{s:?}");
        assert_eq!(s.link_losses, 0);
        // The stall is in the tick's compute time, and the slots it took are missed, not
        // caught up: no tick came late.
        assert!(s.compute_ns.max >= 5_000_000, "{:?}", s.compute_ns);
        assert!(s.lateness_ns.max < 1_000_000, "{:?}", s.lateness_ns);
    }

    #[test]
    fn no_first_sample_within_the_connect_timeout_is_an_error() {
        let clock = FakeClock::new(100.0);
        let robot = FakeRobot::new(&clock, false, 0);
        let opts = LoopOptions {
            pacing: Pacing::Lockstep,
            period: 1e-3,
            duration: None,
            link_timeout: 0.5,
            connect_timeout: 2.0,
        };
        let shared = LoopShared::default();
        let r = run_loop(
            &robot,
            &clock,
            &mut stand_controller(),
            &opts,
            LoopLinks {
                stop: &clock.stop,
                watched: None,
                telemetry: None,
                shared: &shared,
                local_requests: None,
            },
        );
        assert!(matches!(r, Err(LoopError::NoPeer(t)) if t == 2.0), "{r:?}");
    }
}

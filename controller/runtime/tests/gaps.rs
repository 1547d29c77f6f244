//! Gaps in the sensor samples, end to end through the loop (issue 16's ride-through), without
//! wall time or processes: the realtime loop ([`run_frames`] over [`RealtimeFrames`]) runs on a
//! fake clock that jumps to each deadline, against a scripted port whose robot is the kinematic
//! stand-in of the tick benchmark (a perfect servo on level ground, `benches/support/walking.rs`),
//! publishing one sample per millisecond and withholding the samples of a scripted window.
//!
//! The robot side keeps receiving the controller's commands through the gap (a sensor stream
//! that drops frames, as a hardware interface does), so what the loop sends there is what the
//! robot does.

use std::cell::{Cell, RefCell};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use dmpwalk_core::control::Controller;
use dmpwalk_core::state::ControllerState;
use dmpwalk_runtime::config::{Config, Pacing};
use dmpwalk_runtime::control_loop::{
    run_frames, LockstepWait, LoopLinks, LoopOptions, LoopShared, RunSummary,
};
use dmpwalk_runtime::frames::RealtimeFrames;
use dmpwalk_runtime::ipc::LoopPort;
use dmpwalk_runtime::rt::Clock;
use ipc_schema::{
    command_mode, gait_request_kind, CommandSample, ControllerStatus, GaitReply, GaitRequest,
    SensorSample,
};

#[path = "../../../benches/support/walking.rs"]
#[allow(dead_code)] // the feedback variant is the benchmarks'
mod walking;
use walking::{StandIn, Walking};

/// The control period (ns): the stand-in publishes one sample per period.
const PERIOD_NS: u64 = 1_000_000;

fn walk_config() -> Config {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/walk.toml");
    Config::load(&file).expect("configs/walk.toml loads")
}

/// The walk config's loop options for `duration_s` of sensor time.
fn loop_options(config: &Config, pacing: Pacing, duration_s: f64) -> LoopOptions {
    LoopOptions {
        pacing,
        period: config.period(),
        duration: Some(duration_s),
        link_timeout: config.loop_.link_timeout_ms * 1e-3,
        ride_through: config.loop_.ride_through_ms * 1e-3,
        connect_timeout: config.loop_.connect_timeout_s,
        lockstep_wait: LockstepWait::Poll,
    }
}

/// The loop's links for a test: no stop requested, no peer process, no telemetry.
fn links<'a>(stop: &'a AtomicBool, shared: &'a LoopShared) -> LoopLinks<'a> {
    LoopLinks {
        stop,
        watched: None,
        telemetry: None,
        shared,
        local_requests: None,
    }
}

/// A clock that moves only by sleeping: each sleep lands exactly on its deadline.
struct FakeClock<'a>(&'a Cell<u64>);

impl Clock for FakeClock<'_> {
    fn now_ns(&mut self) -> u64 {
        self.0.get()
    }
    fn sleep_until_ns(&mut self, deadline_ns: u64) {
        self.0.set(self.0.get().max(deadline_ns));
    }
}

/// A sample as the scripted port hands it out (owned, standing in for shared memory).
struct Received(SensorSample);

impl std::ops::Deref for Received {
    type Target = SensorSample;
    fn deref(&self) -> &SensorSample {
        &self.0
    }
}

/// A command sample "loaned" from the scripted port.
struct Loaned(CommandSample);

impl std::ops::Deref for Loaned {
    type Target = CommandSample;
    fn deref(&self) -> &CommandSample {
        &self.0
    }
}

impl std::ops::DerefMut for Loaned {
    fn deref_mut(&mut self) -> &mut CommandSample {
        &mut self.0
    }
}

/// One command as the robot got it.
#[derive(Clone, Copy)]
struct Sent {
    /// When (ns on the fake clock).
    at: u64,
    cmd: CommandSample,
    /// The controller's state as the loop last published it: after the tick before, or at a
    /// safe stop made in this tick.
    state: ControllerState,
}

/// The robot side: the stand-in steps once per period on the last command it received and
/// publishes its sample, except inside the withheld window.
struct Robot {
    stand_in: StandIn,
    /// The next period to publish.
    next_slot: u64,
    /// The newest sample published and not yet received.
    pending: Option<SensorSample>,
    last_cmd: CommandSample,
    sent: Vec<Sent>,
    /// Operator requests to make: (at ns, kind); each is made once, at the first chance.
    requests: Vec<(u64, u32)>,
    /// Replies to them: (at ns, accepted).
    replies: Vec<(u64, bool)>,
}

impl Robot {
    fn new(stand_in: StandIn, last_cmd: CommandSample, next_slot: u64) -> Self {
        Self {
            stand_in,
            next_slot,
            pending: None,
            last_cmd,
            sent: Vec::new(),
            requests: Vec::new(),
            replies: Vec::new(),
        }
    }
}

struct ScriptedPort<'a> {
    now: &'a Cell<u64>,
    shared: &'a LoopShared,
    /// Samples of the periods in [from, to) are not published (ns on the fake clock).
    withheld: (u64, u64),
    robot: RefCell<Robot>,
}

impl ScriptedPort<'_> {
    fn controller_state(&self) -> ControllerState {
        self.shared.state()
    }
}

impl LoopPort for ScriptedPort<'_> {
    type Sensor = Received;
    type Command = Loaned;

    fn receive_sensor(&self) -> Option<Received> {
        let now = self.now.get();
        let walking = self.controller_state().is_walking();
        let mut r = self.robot.borrow_mut();
        while r.next_slot * PERIOD_NS <= now {
            let at = r.next_slot * PERIOD_NS;
            let cmd = r.last_cmd;
            r.stand_in.step(&cmd, walking);
            if !(self.withheld.0..self.withheld.1).contains(&at) {
                r.pending = Some(r.stand_in.sample);
            }
            r.next_slot += 1;
        }
        r.pending.take().map(Received)
    }

    fn loan_command(&self) -> Option<Loaned> {
        Some(Loaned(CommandSample::zeroed()))
    }

    fn send_command(&self, cmd: Loaned) -> bool {
        let mut r = self.robot.borrow_mut();
        r.last_cmd = cmd.0;
        let state = self.controller_state();
        r.sent.push(Sent {
            at: self.now.get(),
            cmd: cmd.0,
            state,
        });
        true
    }

    fn serve_gait_requests(&self, handle: &mut dyn FnMut(&GaitRequest) -> GaitReply) -> usize {
        let now = self.now.get();
        let mut r = self.robot.borrow_mut();
        let due: Vec<u32> = r
            .requests
            .iter()
            .filter(|(at, _)| *at <= now)
            .map(|(_, kind)| *kind)
            .collect();
        r.requests.retain(|(at, _)| *at > now);
        for (id, kind) in due.iter().enumerate() {
            let mut req = GaitRequest::zeroed();
            req.id = id as u64 + 1;
            req.kind = *kind;
            let reply = handle(&req);
            r.replies.push((now, reply.accepted == 1));
        }
        due.len()
    }

    fn publish_status(&self, _status: &ControllerStatus) -> bool {
        true
    }
}

/// What one scripted run did.
struct Run {
    summary: RunSummary,
    sent: Vec<Sent>,
    replies: Vec<(u64, bool)>,
    /// The walker's oscillator phase at the end (rad).
    phase: f64,
    final_state: ControllerState,
    shared: LoopShared,
}

/// Runs the realtime loop for `duration_s` of fake time on the walking controller of
/// `configs/walk.toml` (a second into its walk), with the samples of the window
/// `[gap_at_s, gap_at_s + gap_s)` withheld and the operator `requests` made at their times.
fn run(duration_s: f64, gap_at_s: f64, gap_s: f64, requests: Vec<(f64, u32)>) -> Run {
    let config = walk_config();
    let Walking {
        mut controller,
        robot,
        cmd,
        ..
    } = Walking::new();
    assert_eq!(controller.state(), ControllerState::Walk);
    let now = Cell::new(0u64);
    let shared = LoopShared::default();
    shared
        .state
        .store(controller.state().wire(), Ordering::Relaxed);
    let ns = |s: f64| (s * 1e9).round() as u64;
    let port = ScriptedPort {
        now: &now,
        shared: &shared,
        withheld: (ns(gap_at_s), ns(gap_at_s + gap_s)),
        robot: RefCell::new(Robot {
            requests: requests.iter().map(|&(at, k)| (ns(at), k)).collect(),
            ..Robot::new(robot, cmd, 1)
        }),
    };
    let opts = loop_options(&config, Pacing::Realtime, duration_s);
    let stop = AtomicBool::new(false);
    let mut clock = FakeClock(&now);
    let frames = RealtimeFrames::new(opts.period, clock.now_ns());
    let summary = run_frames(
        &port,
        &mut clock,
        frames,
        &mut controller,
        &opts,
        links(&stop, &shared),
    )
    .expect("the scripted loop runs");
    let robot = port.robot.into_inner();
    Run {
        summary,
        sent: robot.sent,
        replies: robot.replies,
        phase: controller.walker().phase_and_omega().0,
        final_state: controller.state(),
        shared,
    }
}

/// The largest change of any joint target from one command to the next, over `sent`.
fn largest_step(sent: &[Sent]) -> f64 {
    sent.windows(2)
        .map(|w| max_abs_diff(&w[0].cmd.q_des, &w[1].cmd.q_des))
        .fold(0.0, f64::max)
}

fn max_abs_diff(a: &[f64; 12], b: &[f64; 12]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Ticks whose sample was withheld and that lie past the sensor side's jitter allowance (1.5
/// periods): each gap tick but the first. `withheld_ms` whole periods are withheld.
fn gap_ticks_after_jitter(withheld_ms: u64) -> u64 {
    withheld_ms - 1
}

#[test]
fn a_gap_within_the_bound_is_ridden_through_on_the_running_phase() {
    let config = walk_config();
    let bound_ms = config.loop_.ride_through_ms;
    let gap_ms = 30u64;
    assert!(
        (gap_ms as f64) < bound_ms,
        "the case needs a gap inside the bound"
    );
    let (duration, gap_at) = (1.5, 0.5);
    let reference = run(duration, gap_at, 0.0, vec![]);
    let gapped = run(duration, gap_at, gap_ms as f64 * 1e-3, vec![]);

    // Nothing of it in the run without the gap.
    let r = &reference.summary;
    assert_eq!(
        (r.link_gaps, r.ridden_through_ticks, r.safe_stops),
        (0, 0, 0)
    );
    assert_eq!(r.stale_ticks, 0);

    let s = &gapped.summary;
    assert_eq!(s.link_gaps, 1, "one gap");
    assert_eq!(s.stale_ticks, gap_ms, "one tick per withheld sample");
    assert_eq!(s.ridden_through_ticks, gap_ticks_after_jitter(gap_ms));
    assert_eq!(s.safe_stops, 0, "no safe stop inside the bound");
    assert_eq!(s.safe_stop_reason, "none");
    assert_eq!(s.link_losses, 1, "30 ms is past the 15 ms link timeout");
    assert_eq!(
        s.ticks, r.ticks,
        "the loop ticked through the gap as without it"
    );
    assert_eq!(gapped.final_state, ControllerState::Walk);
    assert!(
        gapped.sent.iter().all(|c| c.state == ControllerState::Walk),
        "walking throughout"
    );
    assert!(
        gapped
            .sent
            .iter()
            .all(|c| c.cmd.mode == command_mode::ACTIVE),
        "DMP targets throughout, no hold"
    );
    // The shared counters (status, monitor) say the same.
    let sh = &gapped.shared;
    assert_eq!(sh.link_gaps.load(Ordering::Relaxed), 1);
    assert_eq!(
        sh.ridden_through.load(Ordering::Relaxed),
        s.ridden_through_ticks
    );
    assert_eq!(sh.safe_stops.load(Ordering::Relaxed), 0);

    // The phase ran on through the gap on the loop's clock: it ends where the run without the
    // gap ends, to the bit (the same time steps; the walk's phase does not read the samples).
    assert_eq!(gapped.phase.to_bits(), reference.phase.to_bits());
    // The targets went on during the gap (the phase integrating, not a frozen pose) ...
    let at = |t: u64| gapped.sent.iter().position(|c| c.at >= t).expect("sent");
    let (g0, g1) = (
        at((gap_at * 1e9) as u64),
        at((gap_at * 1e9) as u64 + gap_ms * PERIOD_NS),
    );
    let moved = max_abs_diff(&gapped.sent[g0].cmd.q_des, &gapped.sent[g1 - 1].cmd.q_des);
    assert!(moved > 0.0, "the targets moved during the gap");
    // ... and the first fresh sample after it is taken up without a jump: no tick-to-tick change
    // of a target larger than the walk's own largest one without the gap.
    let resume = max_abs_diff(&gapped.sent[g1 - 1].cmd.q_des, &gapped.sent[g1].cmd.q_des);
    let walk_max = largest_step(&reference.sent);
    assert!(
        resume <= walk_max,
        "target step at the resumption {resume:.2e} rad vs the walk's largest {walk_max:.2e} rad"
    );
    assert!(largest_step(&gapped.sent) <= walk_max);
}

#[test]
fn a_gap_past_the_bound_is_a_safe_stop_then_the_robot_stands_and_walks_again() {
    let config = walk_config();
    let bound_ms = config.loop_.ride_through_ms;
    let stand_up = config.stance.stand_up_time;
    let gap_ms = 300u64;
    assert!(
        gap_ms as f64 > bound_ms,
        "the case needs a gap past the bound"
    );
    let gap_at = 0.5;
    let back = gap_at + gap_ms as f64 * 1e-3;
    // `start` once the robot has had its stand-up time and a margin after samples returned.
    let start_at = back + stand_up + 0.2;
    let duration = start_at + 3.0;
    let out = run(
        duration,
        gap_at,
        gap_ms as f64 * 1e-3,
        vec![(start_at, gait_request_kind::START)],
    );
    let s = &out.summary;
    assert_eq!(s.link_gaps, 1);
    assert_eq!(s.stale_ticks, gap_ms);
    // Ridden through up to the bound, then the safe stop.
    assert_eq!(
        s.ridden_through_ticks,
        gap_ticks_after_jitter(bound_ms as u64)
    );
    assert_eq!(s.safe_stops, 1);
    assert_eq!(s.safe_stop_reason, "link-gap");
    assert_eq!(s.link_losses, 1);
    let sh = &out.shared;
    assert_eq!(sh.safe_stops.load(Ordering::Relaxed), 1);
    assert_eq!(
        sh.safe_stop_reason.load(Ordering::Relaxed),
        ipc_schema::safe_stop_reason::LINK_GAP
    );
    assert_eq!(
        sh.ridden_through.load(Ordering::Relaxed),
        s.ridden_through_ticks
    );

    let ns = |t: f64| (t * 1e9).round() as u64;
    // The last fresh sample before the gap came at gap_at - 1 ms; the bound is passed on the
    // first tick more than `bound` after it.
    let stop_at = ns(gap_at) - PERIOD_NS + (bound_ms as u64 + 1) * PERIOD_NS;
    for c in &out.sent {
        if c.at < stop_at {
            assert_eq!(c.state, ControllerState::Walk, "walking until the bound");
        } else if c.at < ns(back) {
            assert_eq!(
                (c.state, c.cmd.mode),
                (ControllerState::SafeStop, command_mode::HOLD),
                "a stance hold from the bound until samples return (at {} ms)",
                c.at / PERIOD_NS
            );
        }
    }
    // Samples back: stand up from where the robot is, then stand; `start` walks again.
    let after: Vec<_> = out.sent.iter().filter(|c| c.at >= ns(back)).collect();
    assert_eq!(
        after[1].state,
        ControllerState::StandUp,
        "stands up on the first sample back"
    );
    let stood = out
        .sent
        .iter()
        .find(|c| c.at >= ns(back) && c.state == ControllerState::Stand)
        .expect("stands after the stand-up");
    assert!(stood.at < ns(start_at));
    assert_eq!(out.replies.len(), 1);
    assert!(out.replies[0].1, "start is accepted after the stand-up");
    assert_eq!(out.final_state, ControllerState::Walk, "and the walk is on");
    assert!(out
        .sent
        .iter()
        .all(|c| c.cmd.q_des.iter().all(|q| q.is_finite())));
}

/// A clock for a lockstep loop, whose waits read the clock as they spin: every reading moves it
/// on by a microsecond, every sleep lands on its deadline.
struct TickingClock<'a>(&'a Cell<u64>);

impl Clock for TickingClock<'_> {
    fn now_ns(&mut self) -> u64 {
        self.0.set(self.0.get() + 1_000);
        self.0.get()
    }
    fn sleep_until_ns(&mut self, deadline_ns: u64) {
        self.0.set(self.0.get().max(deadline_ns));
    }
}

/// A lockstep peer: answers each command with the next sample (the stand-in stepped on it),
/// except that after `stall_after` samples it stops for `stall_for` ns of the clock (a stopped
/// sim host).
struct LockstepPort<'a> {
    now: &'a Cell<u64>,
    shared: &'a LoopShared,
    stall_after: u64,
    stall_for: u64,
    /// When the stall began and ends (ns).
    stall: Cell<Option<(u64, u64)>>,
    published: Cell<u64>,
    robot: RefCell<Robot>,
    /// A command answered the pending sample and the next one is owed.
    owed: Cell<bool>,
    /// The first time a stalled sample was asked for (ns), and the shared safe-stop count then.
    seen_in_stall: RefCell<Vec<(u64, u64)>>,
    /// Every this many samples (0: never) the peer sends the sample again before the command
    /// comes, as a sim host that waited past its resend interval does.
    resend_every: u64,
    /// The sample to send again.
    again: Cell<Option<SensorSample>>,
}

impl LoopPort for LockstepPort<'_> {
    type Sensor = Received;
    type Command = Loaned;

    fn receive_sensor(&self) -> Option<Received> {
        let now = self.now.get();
        if self.owed.get() && self.published.get() == self.stall_after && self.stall.get().is_none()
        {
            self.stall.set(Some((now, now + self.stall_for)));
        }
        if self.stall.get().is_some_and(|(a, b)| (a..b).contains(&now)) {
            let stops = self.shared.safe_stops.load(Ordering::Relaxed);
            self.seen_in_stall.borrow_mut().push((now, stops));
            return None;
        }
        if let Some(again) = self.again.take() {
            return Some(Received(again));
        }
        let mut r = self.robot.borrow_mut();
        if self.owed.replace(false) {
            self.published.set(self.published.get() + 1);
            let walking = self.shared.state().is_walking();
            let cmd = r.last_cmd;
            r.stand_in.step(&cmd, walking);
            r.pending = Some(r.stand_in.sample);
        }
        let sample = r.pending.take()?;
        if self.resend_every > 0 && self.published.get().is_multiple_of(self.resend_every) {
            self.again.set(Some(sample));
        }
        Some(Received(sample))
    }

    fn loan_command(&self) -> Option<Loaned> {
        Some(Loaned(CommandSample::zeroed()))
    }

    fn send_command(&self, cmd: Loaned) -> bool {
        let mut r = self.robot.borrow_mut();
        r.last_cmd = cmd.0;
        let state = self.shared.state();
        r.sent.push(Sent {
            at: self.now.get(),
            cmd: cmd.0,
            state,
        });
        self.owed.set(true);
        true
    }

    fn serve_gait_requests(&self, _handle: &mut dyn FnMut(&GaitRequest) -> GaitReply) -> usize {
        0
    }

    fn publish_status(&self, _status: &ControllerStatus) -> bool {
        true
    }
}

impl<'a> LockstepPort<'a> {
    fn new(now: &'a Cell<u64>, shared: &'a LoopShared, robot: Robot) -> Self {
        Self {
            now,
            shared,
            stall_after: u64::MAX,
            stall_for: 0,
            stall: Cell::new(None),
            published: Cell::new(0),
            robot: RefCell::new(robot),
            owed: Cell::new(true),
            seen_in_stall: RefCell::new(Vec::new()),
            resend_every: 0,
            again: Cell::new(None),
        }
    }
}

/// The lockstep loop for `duration_s` of sensor time against `port`, on the clock in `now`.
fn run_lockstep(
    port: &LockstepPort<'_>,
    now: &Cell<u64>,
    controller: &mut Controller,
    duration_s: f64,
) -> RunSummary {
    use dmpwalk_runtime::frames::LockstepFrames;
    let opts = loop_options(&walk_config(), Pacing::Lockstep, duration_s);
    let stop = AtomicBool::new(false);
    let mut clock = TickingClock(now);
    let frames = LockstepFrames::new(opts.period);
    run_frames(
        port,
        &mut clock,
        frames,
        controller,
        &opts,
        links(&stop, port.shared),
    )
    .expect("the lockstep loop runs")
}

#[test]
fn a_lockstep_wait_past_the_bound_is_a_safe_stop_made_while_waiting() {
    let config = walk_config();
    let Walking {
        mut controller,
        robot,
        cmd,
        ..
    } = Walking::new();
    let now = Cell::new(0u64);
    let shared = LoopShared::default();
    shared
        .state
        .store(controller.state().wire(), Ordering::Relaxed);
    // The peer stops answering after 0.5 s of samples, for 0.3 s of the clock: past the bound.
    let stall_for = 300_000_000u64;
    let port = LockstepPort {
        stall_after: 500,
        stall_for,
        ..LockstepPort::new(&now, &shared, Robot::new(robot, cmd, 0))
    };
    let s = run_lockstep(&port, &now, &mut controller, 3.0);

    // One tick per sample, none while the peer was stopped: 3 s of sensor time.
    assert_eq!(s.ticks, s.samples_fresh);
    assert_eq!(s.stale_ticks, 0);
    assert_eq!(s.ridden_through_ticks, 0, "lockstep rides nothing through");
    assert_eq!((s.link_gaps, s.safe_stops, s.link_losses), (1, 1, 1));
    assert_eq!(s.safe_stop_reason, "link-gap");
    // The safe stop was made during the wait, once the bound had passed, before samples came
    // back: the shared state (status, watchdog) had it then.
    let (stall_from, stall_to) = port.stall.get().expect("the peer stalled");
    let seen = port.seen_in_stall.borrow();
    let bound_ns = (config.loop_.ride_through_ms * 1e6) as u64;
    let last_sent = port
        .robot
        .borrow()
        .sent
        .iter()
        .rfind(|c| c.at <= stall_from)
        .map(|c| c.at)
        .expect("commands before the stall");
    assert!(
        seen.iter()
            .filter(|(t, _)| *t <= last_sent + bound_ns)
            .all(|(_, stops)| *stops == 0),
        "no safe stop within the bound"
    );
    assert!(
        seen.iter().any(|(_, stops)| *stops == 1),
        "made in the wait"
    );
    // Samples back: the first tick stands up from where the robot is.
    let r = port.robot.borrow();
    let back = r
        .sent
        .iter()
        .position(|c| c.at >= stall_to)
        .expect("commands after the stall");
    assert_eq!(r.sent[back].state, ControllerState::SafeStop);
    assert_eq!(r.sent[back + 1].state, ControllerState::StandUp);
    assert_eq!(
        controller.state(),
        ControllerState::Stand,
        "stood up by the end"
    );
}

/// A lockstep run of `seconds` of sensor time on a peer that never stalls and sends every
/// `resend_every`-th sample twice (0: none twice).
fn lockstep_with_resends(seconds: f64, resend_every: u64) -> RunSummary {
    let Walking {
        mut controller,
        robot,
        cmd,
        ..
    } = Walking::new();
    let now = Cell::new(0u64);
    let shared = LoopShared::default();
    shared
        .state
        .store(controller.state().wire(), Ordering::Relaxed);
    let port = LockstepPort {
        resend_every,
        ..LockstepPort::new(&now, &shared, Robot::new(robot, cmd, 0))
    };
    run_lockstep(&port, &now, &mut controller, seconds)
}

#[test]
fn a_lockstep_run_counts_its_ticks_and_not_the_peers_resends() {
    let plain = lockstep_with_resends(1.0, 0);
    let resent = lockstep_with_resends(1.0, 7);
    assert_eq!(plain.samples_duplicate, 0);
    assert!(
        resent.samples_duplicate >= 100,
        "the peer resent {} samples",
        resent.samples_duplicate
    );
    // Each resend is answered (a command goes out) but is not a tick of the controller.
    assert_eq!(
        resent.commands_sent,
        resent.ticks + resent.samples_duplicate
    );
    assert_eq!(resent.ticks, resent.samples_fresh);
    assert_eq!(
        (resent.ticks, &resent.trajectory_digest),
        (plain.ticks, &plain.trajectory_digest),
        "the same run, however often the peer resent"
    );
}

//! Where the loop's ticks come from: one frame source per pacing mode, both on an injected
//! [`Clock`].
//!
//! - [`LockstepFrames`]: a tick for each sensor sample, in order (the sim steps once per
//!   command, so while linked one sample is outstanding and one `receive` takes it, with no
//!   second, empty one to find the queue drained). Before the link is up (and after it was
//!   lost) the peer may have published several (sample 0 republished while it waited for a
//!   controller, or its damping hold's samples): then the newest is the one answered. Waiting is a bounded spin, then `sched_yield`s, then sleeps that double up to a
//!   millisecond; past the spin it hands the loop [`Frame::Waiting`] between naps, so the loop's
//!   stop flag, peer watch, timeouts and gap handling run while nothing comes. A peer that
//!   sends wake-ups ([`crate::ipc::LockstepWake`]) is not polled: each wait blocks on its
//!   wake-up (up to [`WAKE_TIMEOUT`]), with a `Waiting` report between, so the two processes of
//!   a lockstep run take turns on one core.
//! - [`RealtimeFrames`]: a tick on each absolute 1 kHz deadline ([`Pacer`]), answering the
//!   newest sample that came since the last one (older ones are skipped), or none.
//!
//! A source only receives; what a sample means (fresh, duplicate, rejected, a gap) is the
//! loop's, written once for both.

use crate::ipc::LoopPort;
use crate::rt::{Clock, Pacer};

/// How long a lockstep wait busy-polls before it starts yielding the CPU (ns): the sim host
/// usually answers within a physics step (~20 µs).
const SPIN_NS: u64 = 30_000;
/// How long it polls between `sched_yield`s after that, before it starts sleeping (ns): on a
/// loaded machine yielding lets the peer run instead of competing with it.
const YIELD_NS: u64 = 300_000;
/// How long one blocking lockstep wait lasts at most before the loop looks at its stop flag,
/// the sim host's process and the link again (the kernel may round it up to a few ms).
pub const WAKE_TIMEOUT: std::time::Duration = std::time::Duration::from_millis(1);
/// The first sleep of a lockstep wait past its spin (ns); each next one is twice as long ...
const FIRST_NAP_NS: u64 = 10_000;
/// ... up to this (ns).
const MAX_NAP_NS: u64 = 1_000_000;

/// What a frame source hands the loop.
#[derive(Debug)]
pub enum Frame<S> {
    /// A tick.
    Tick {
        /// The sample received for it (`None`: nothing new; realtime only).
        sample: Option<S>,
        /// When the tick started (ns, on the loop's clock).
        start_ns: u64,
        /// How late the wake-up was (ns; 0 in lockstep).
        lateness_ns: u64,
        /// Slots skipped before it after an overrun (realtime).
        missed: u64,
    },
    /// Lockstep: no sample yet, at `now_ns`, past the spin. Ask again for the next frame.
    Waiting {
        /// When (ns, on the loop's clock).
        now_ns: u64,
    },
}

/// One pacing mode's source of ticks.
pub trait FrameSource {
    /// Whether ticks run on the clock, with or without a sample (realtime), rather than on
    /// samples (lockstep).
    const CLOCKED: bool;
    /// The next tick (or, in lockstep, a report that it is still waiting); `linked`: fresh
    /// samples have been coming.
    fn next_frame<P: LoopPort, C: Clock>(
        &mut self,
        port: &P,
        clock: &mut C,
        linked: bool,
    ) -> Frame<P::Sensor>;
    /// The time step of a tick on a fresh sample of sensor time `sample_time` (s), from the
    /// tick just handed out.
    fn fresh_dt(&mut self, sample_time: f64) -> f64;
    /// The time step of a tick without a fresh sample (s).
    fn stale_dt(&self) -> f64;
    /// Whether a run of duration `d` (s) is over, given the sensor time covered and the wall
    /// time since the first fresh sample (s).
    fn done(&self, d: f64, sensor_elapsed: f64, wall_since_first_fresh: Option<f64>) -> bool;
    /// A clocked source's slots from the first deadline to the last, inclusive, and the wall
    /// time between those deadlines (s).
    fn slots(&self) -> Option<(u64, f64)>;
    /// The period (s).
    fn period(&self) -> f64;
}

/// How a lockstep wait pauses between polls once past its spin.
#[derive(Debug, Clone, Copy)]
enum Pause {
    /// Sleep until then (ns): a peer that sends no wake-ups.
    Until(u64),
    /// Block on the peer's wake-up.
    Wake,
}

/// Lockstep: a tick for each sensor sample.
#[derive(Debug, Clone)]
pub struct LockstepFrames {
    period: f64,
    /// When the current wait began.
    wait_start: Option<u64>,
    /// What to do before polling again, after a `Waiting` report.
    pending: Option<Pause>,
    nap_ns: u64,
    /// Sensor time of the last fresh sample.
    last_fresh_time: Option<f64>,
}

impl LockstepFrames {
    /// A source for a loop of `period` (s).
    pub fn new(period: f64) -> Self {
        Self {
            period,
            wait_start: None,
            pending: None,
            nap_ns: FIRST_NAP_NS,
            last_fresh_time: None,
        }
    }
}

impl FrameSource for LockstepFrames {
    const CLOCKED: bool = false;

    #[inline]
    fn next_frame<P: LoopPort, C: Clock>(
        &mut self,
        port: &P,
        clock: &mut C,
        linked: bool,
    ) -> Frame<P::Sensor> {
        match self.pending.take() {
            Some(Pause::Until(t)) => clock.sleep_until_ns(t),
            Some(Pause::Wake) => {
                port.wait_for_peer(WAKE_TIMEOUT);
            }
            None => {}
        }
        let wait_start = *self.wait_start.get_or_insert_with(|| clock.now_ns());
        loop {
            if let Some(mut s) = port.receive_sensor() {
                if !linked {
                    while let Some(newer) = port.receive_sensor() {
                        s = newer;
                    }
                }
                self.wait_start = None;
                self.nap_ns = FIRST_NAP_NS;
                return Frame::Tick {
                    sample: Some(s),
                    start_ns: clock.now_ns(),
                    lateness_ns: 0,
                    missed: 0,
                };
            }
            let now = clock.now_ns();
            let waited = now.saturating_sub(wait_start);
            if port.peer_notifies() {
                self.pending = Some(Pause::Wake);
                return Frame::Waiting { now_ns: now };
            }
            if waited > SPIN_NS + YIELD_NS {
                self.pending = Some(Pause::Until(now + self.nap_ns));
                self.nap_ns = (self.nap_ns * 2).min(MAX_NAP_NS);
                return Frame::Waiting { now_ns: now };
            } else if waited > SPIN_NS {
                std::thread::yield_now();
            } else {
                core::hint::spin_loop();
            }
        }
    }

    #[inline]
    fn fresh_dt(&mut self, sample_time: f64) -> f64 {
        let dt = self
            .last_fresh_time
            .map_or(self.period, |t| sample_time - t);
        self.last_fresh_time = Some(sample_time);
        dt
    }

    fn stale_dt(&self) -> f64 {
        // Lockstep does not tick without a sample.
        0.0
    }

    fn done(&self, d: f64, sensor_elapsed: f64, _wall: Option<f64>) -> bool {
        sensor_elapsed >= d - 0.5 * self.period
    }

    fn slots(&self) -> Option<(u64, f64)> {
        None
    }

    fn period(&self) -> f64 {
        self.period
    }
}

/// Realtime: a tick on each absolute deadline, answering the newest sample.
#[derive(Debug, Clone)]
pub struct RealtimeFrames {
    pacer: Pacer,
    period: f64,
    /// The first and the latest deadline.
    deadlines: Option<(u64, u64)>,
    /// When the previous tick started.
    last_start: Option<u64>,
    /// The current tick's time step (s).
    dt: f64,
}

impl RealtimeFrames {
    /// A source of `period` (s) whose first deadline is one period after `now_ns`.
    pub fn new(period: f64, now_ns: u64) -> Self {
        Self {
            pacer: Pacer::starting_at((period * 1e9) as u64, now_ns),
            period,
            deadlines: None,
            last_start: None,
            dt: period,
        }
    }
}

impl FrameSource for RealtimeFrames {
    const CLOCKED: bool = true;

    #[inline]
    fn next_frame<P: LoopPort, C: Clock>(
        &mut self,
        port: &P,
        clock: &mut C,
        _linked: bool,
    ) -> Frame<P::Sensor> {
        let wake = self.pacer.wait(clock);
        let first = self.deadlines.map_or(wake.deadline_ns, |d| d.0);
        self.deadlines = Some((first, wake.deadline_ns));
        // The true time since the previous tick: a late wake-up integrates what it missed.
        self.dt = self
            .last_start
            .map_or(self.period, |t| (wake.woke_ns - t) as f64 * 1e-9);
        self.last_start = Some(wake.woke_ns);
        // The newest sample: each one received drops the one before back to the publisher,
        // so at most two are borrowed at a time.
        let mut newest = None;
        while let Some(s) = port.receive_sensor() {
            newest = Some(s);
        }
        Frame::Tick {
            sample: newest,
            start_ns: wake.woke_ns,
            lateness_ns: wake.lateness_ns(),
            missed: wake.missed,
        }
    }

    #[inline]
    fn fresh_dt(&mut self, _sample_time: f64) -> f64 {
        self.dt
    }

    #[inline]
    fn stale_dt(&self) -> f64 {
        self.dt
    }

    fn done(&self, d: f64, _sensor: f64, wall_since_first_fresh: Option<f64>) -> bool {
        wall_since_first_fresh.is_some_and(|w| w >= d)
    }

    fn slots(&self) -> Option<(u64, f64)> {
        self.deadlines.map(|(first, last)| {
            (
                (last - first) / self.pacer.period_ns() + 1,
                (last - first) as f64 * 1e-9,
            )
        })
    }

    fn period(&self) -> f64 {
        self.period
    }
}

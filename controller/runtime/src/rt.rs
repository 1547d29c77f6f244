//! The realtime parts of the loop: the monotonic clock behind the injectable [`Clock`],
//! absolute-deadline sleeping, the skip-don't-catch-up overrun policy, loop statistics in preallocated histograms, and the
//! operating-system set-up (SCHED_FIFO, mlockall, CPU affinity).
//!
//! Nothing here allocates after construction: [`LoopStats::record`] and [`Pacer::wait`] are
//! safe to call inside the tick.

use hdrhistogram::Histogram;

/// Nanoseconds on `CLOCK_MONOTONIC`.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute `CLOCK_MONOTONIC` time `deadline_ns` (retrying on EINTR with the
/// same deadline, so a signal never shortens or lengthens the period).
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            break;
        }
    }
}

/// The loop's clock: monotonic nanoseconds and sleeps to an absolute deadline on the same
/// scale. The loop reads time only through it, so a test can drive the loop on a fake clock
/// (one that jumps to each deadline) and script what happens when, without wall time.
pub trait Clock {
    /// Now (ns, monotonic; any fixed origin).
    fn now_ns(&mut self) -> u64;
    /// Returns at (or after) `deadline_ns`, on the scale of [`Clock::now_ns`].
    fn sleep_until_ns(&mut self, deadline_ns: u64);
}

/// The real clock: `CLOCK_MONOTONIC` and `clock_nanosleep(TIMER_ABSTIME)`.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    #[inline]
    fn now_ns(&mut self) -> u64 {
        now_ns()
    }
    #[inline]
    fn sleep_until_ns(&mut self, deadline_ns: u64) {
        sleep_until_ns(deadline_ns)
    }
}

/// One wake-up of the [`Pacer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// The deadline this wake-up was for (ns, monotonic).
    pub deadline_ns: u64,
    /// When the thread actually woke (ns, monotonic).
    pub woke_ns: u64,
    /// Slots skipped since the previous wake-up because the previous tick overran.
    pub missed: u64,
}

impl Wake {
    /// Wake-up lateness (ns).
    pub fn lateness_ns(&self) -> u64 {
        self.woke_ns.saturating_sub(self.deadline_ns)
    }
}

/// A fixed-rate pacer on absolute deadlines. An overrun skips to the next free slot of the grid
/// and counts the slots it skipped: never a burst of catch-up ticks, which would integrate the
/// DMPs with stale time steps.
#[derive(Debug, Clone)]
pub struct Pacer {
    period_ns: u64,
    next_ns: u64,
}

impl Pacer {
    /// A pacer whose first deadline is one period after `now_ns`.
    pub fn starting_at(period_ns: u64, now_ns: u64) -> Self {
        let period_ns = period_ns.max(1);
        Self {
            period_ns,
            next_ns: now_ns + period_ns,
        }
    }

    /// The period (ns).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Sleeps on `clock` until the next deadline and returns the wake-up; call once per tick.
    pub fn wait(&mut self, clock: &mut impl Clock) -> Wake {
        let before = clock.now_ns();
        let mut missed = 0;
        if before > self.next_ns {
            // The previous tick overran this slot (and maybe more): skip to the first slot
            // still ahead of us.
            let behind = before - self.next_ns;
            let skip = behind / self.period_ns + 1;
            missed = skip;
            self.next_ns += skip * self.period_ns;
        }
        let deadline = self.next_ns;
        clock.sleep_until_ns(deadline);
        let woke = clock.now_ns();
        self.next_ns += self.period_ns;
        Wake {
            deadline_ns: deadline,
            woke_ns: woke,
            missed,
        }
    }
}

/// Percentiles of one histogram, in ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Maximum.
    pub max: u64,
}

impl Percentiles {
    /// As the `[p50, p99, p99.9, max]` array of the status sample.
    pub fn as_array(&self) -> [u64; 4] {
        [self.p50, self.p99, self.p999, self.max]
    }
}

/// Loop statistics: wake-up lateness and compute time in preallocated histograms, ticks and
/// missed ticks.
pub struct LoopStats {
    lateness: Histogram<u64>,
    compute: Histogram<u64>,
    /// Ticks run.
    pub ticks: u64,
    /// Slots skipped after overruns.
    pub missed: u64,
}

impl std::fmt::Debug for LoopStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoopStats")
            .field("ticks", &self.ticks)
            .field("missed", &self.missed)
            .finish()
    }
}

/// Histograms cover 1 ns to 10 s at two significant digits (1% resolution): ~3,000 buckets,
/// allocated once here; recording saturates at the top instead of growing.
const HIST_MAX_NS: u64 = 10_000_000_000;

impl Default for LoopStats {
    fn default() -> Self {
        Self::new()
    }
}

impl LoopStats {
    /// Empty statistics (allocates the histograms).
    pub fn new() -> Self {
        let h = || Histogram::new_with_bounds(1, HIST_MAX_NS, 2).expect("static histogram bounds");
        Self {
            lateness: h(),
            compute: h(),
            ticks: 0,
            missed: 0,
        }
    }

    /// Records one tick; allocation-free.
    #[inline]
    pub fn record(&mut self, lateness_ns: u64, compute_ns: u64, missed: u64) {
        self.ticks += 1;
        self.missed += missed;
        self.lateness.saturating_record(lateness_ns.max(1));
        self.compute.saturating_record(compute_ns.max(1));
    }

    /// Records a tick's compute time only (lockstep mode has no deadline to be late for).
    #[inline]
    pub fn record_compute(&mut self, compute_ns: u64) {
        self.ticks += 1;
        self.compute.saturating_record(compute_ns.max(1));
    }

    fn percentiles(h: &Histogram<u64>) -> Percentiles {
        if h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            p50: h.value_at_quantile(0.5),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
        }
    }

    /// Wake-up lateness percentiles (zero in lockstep mode).
    pub fn lateness(&self) -> Percentiles {
        Self::percentiles(&self.lateness)
    }

    /// Compute-time percentiles.
    pub fn compute(&self) -> Percentiles {
        Self::percentiles(&self.compute)
    }
}

/// Sets the calling thread's timer slack to 1 ns, so that its absolute-deadline sleeps wake on
/// time: a SCHED_OTHER thread's default slack of 50 µs lets the kernel defer every wake-up by
/// up to that much (SCHED_FIFO threads get no slack anyway). Returns whether it took.
pub fn tighten_timer_slack() -> bool {
    // SAFETY: PR_SET_TIMERSLACK takes a plain integer and touches no memory of ours.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) == 0 }
}

/// What the realtime set-up achieved; each refused step leaves a warning.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RealtimeSetup {
    /// SCHED_FIFO priority in effect, if any.
    pub fifo_priority: Option<i32>,
    /// Whether memory is locked.
    pub memory_locked: bool,
    /// The CPU the thread is pinned to, if any.
    pub cpu: Option<usize>,
    /// One line per step the system refused.
    pub warnings: Vec<String>,
}

impl RealtimeSetup {
    /// One line: what is in effect.
    pub fn describe(&self) -> String {
        format!(
            "SCHED_FIFO {}, memory {}, CPU {}",
            self.fifo_priority
                .map_or("off".to_string(), |p| format!("priority {p}")),
            if self.memory_locked {
                "locked"
            } else {
                "not locked"
            },
            self.cpu
                .map_or("not pinned".to_string(), |c| format!("pinned to {c}")),
        )
    }

    /// Logs each refusal as a warning, then what is in effect.
    pub fn log(&self) {
        for w in &self.warnings {
            tracing::warn!("realtime set-up: {w}");
        }
        tracing::info!("realtime set-up: {}", self.describe());
    }
}

/// Applies the realtime set-up to the calling thread: SCHED_FIFO at `fifo_priority` (0 = skip),
/// mlockall, pinning to `cpu` (-1 = skip). Each step the system refuses (no privilege, no RT
/// group) adds one warning and the rest goes on.
pub fn apply_realtime_setup(fifo_priority: i32, lock_memory: bool, cpu: i32) -> RealtimeSetup {
    let mut out = RealtimeSetup::default();
    if cpu >= 0 {
        // SAFETY: cpu_set_t is plain data; the calls only read it.
        unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            libc::CPU_SET(cpu as usize, &mut set);
            if libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
                out.cpu = Some(cpu as usize);
            } else {
                out.warnings.push(format!(
                    "cannot pin the control thread to CPU {cpu}: {}; running unpinned",
                    std::io::Error::last_os_error()
                ));
            }
        }
    }
    if lock_memory {
        // SAFETY: mlockall has no memory-safety preconditions.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            out.memory_locked = true;
        } else {
            out.warnings.push(format!(
                "cannot lock memory (mlockall): {}; page faults may add latency (raise LimitMEMLOCK)",
                std::io::Error::last_os_error()
            ));
        }
    }
    if fifo_priority > 0 {
        let param = libc::sched_param {
            sched_priority: fifo_priority,
        };
        // SAFETY: `param` is a valid sched_param; pthread_self is the calling thread.
        let rc =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if rc == 0 {
            out.fifo_priority = Some(fifo_priority);
        } else {
            out.warnings.push(format!(
                "cannot set SCHED_FIFO priority {fifo_priority}: {}; running with the default scheduler \
                 (grant LimitRTPRIO or an rtprio limit)",
                std::io::Error::from_raw_os_error(rc)
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clock that only moves when told: a sleep lands `late` ns after its deadline.
    struct Stepped {
        t: u64,
        late: u64,
    }

    impl Clock for Stepped {
        fn now_ns(&mut self) -> u64 {
            self.t
        }
        fn sleep_until_ns(&mut self, deadline_ns: u64) {
            self.t = self.t.max(deadline_ns + self.late);
        }
    }

    #[test]
    fn pacer_sleeps_to_absolute_deadlines() {
        let mut c = Stepped { t: 0, late: 7 };
        let mut p = Pacer::starting_at(1000, 0);
        // On time: wakes at each grid point, nothing missed.
        for k in 1..=5u64 {
            let w = p.wait(&mut c);
            assert_eq!(w.deadline_ns, k * 1000);
            assert_eq!(w.lateness_ns(), 7);
            assert_eq!(w.missed, 0);
            c.t += 100; // compute
        }
    }

    #[test]
    fn overrun_skips_to_next_slot_without_catch_up() {
        let mut c = Stepped { t: 0, late: 0 };
        let mut p = Pacer::starting_at(1000, 0);
        let w = p.wait(&mut c);
        assert_eq!(w.deadline_ns, 1000);
        // The tick takes 3.5 periods: slots 2000, 3000, 4000 are lost; next is 5000.
        c.t += 3500;
        let w = p.wait(&mut c);
        assert_eq!(w.missed, 3);
        assert_eq!(w.deadline_ns, 5000);
        // And the one after is the regular next slot: no burst.
        let w = p.wait(&mut c);
        assert_eq!((w.deadline_ns, w.missed), (6000, 0));
    }

    #[test]
    fn stats_percentiles() {
        let mut s = LoopStats::new();
        for i in 1..=1000u64 {
            s.record(i * 1000, 500, 0);
        }
        s.record(5, 5, 2);
        let l = s.lateness();
        assert!((l.p50 as f64 - 500_000.0).abs() < 0.01 * 500_000.0, "{l:?}");
        assert!(
            (l.max as f64 - 1_000_000.0).abs() < 0.01 * 1_000_000.0,
            "{l:?}"
        );
        assert_eq!(s.ticks, 1001);
        assert_eq!(s.missed, 2);
    }

    #[test]
    fn sleep_until_past_deadline_returns() {
        let t0 = now_ns();
        sleep_until_ns(t0.saturating_sub(1_000_000));
        sleep_until_ns(now_ns() + 200_000);
        assert!(now_ns() >= t0 + 200_000);
    }
}

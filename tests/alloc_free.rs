//! The walking controller's tick allocates nothing: 10,000 ticks after start-up of what the loop
//! does between receiving a sample and sending the command (`Controller::tick`, the final
//! `run::guard_command`, the telemetry record fill and `TelemetrySink::push`), under a counting
//! global allocator, with zero allocations, reallocations and deallocations allowed.
//!
//! The allocator counts only on the thread that has counting switched on, so the test harness
//! and the telemetry writer thread (which formats CSV lines, off the loop) are not counted. The
//! ring holds more than 10,000 records, so no record is dropped whatever the writer does.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use dmpwalk_core::ik::LegKinematics;
use dmpwalk_core::robot::RobotModel;
use dmpwalk_runtime::files::LoadFile;
use dmpwalk_runtime::run::{fill_tick_record, guard_command};
use dmpwalk_runtime::telemetry::{self, TickRecord};
use dmpwalk_tests::{config, Scratch};
use ipc_schema::controller_state;

// The walking controller and its kinematic stand-in robot, shared with the tick benchmark.
#[path = "../benches/support/walking.rs"]
mod walking;
use walking::Walking;

/// Forwards to the system allocator; counts calls made by a thread while it is counting.
struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
static DEALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Const-initialised and without a destructor: reading it never allocates.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn counting() -> bool {
    COUNTING.try_with(Cell::get).unwrap_or(false)
}

// SAFETY: every call is forwarded unchanged to `System`; the counters are side effects only.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is passed on.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if counting() {
            DEALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is passed on.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations and deallocations made by this thread while running `f`.
fn count<R>(f: impl FnOnce() -> R) -> (R, u64, u64) {
    let (a0, d0) = (
        ALLOCS.load(Ordering::Relaxed),
        DEALLOCS.load(Ordering::Relaxed),
    );
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (
        r,
        ALLOCS.load(Ordering::Relaxed) - a0,
        DEALLOCS.load(Ordering::Relaxed) - d0,
    )
}

const TICKS: usize = 10_000;

#[test]
fn the_counter_sees_an_allocation() {
    // Guards against a test that passes because nothing is counted.
    let (b, allocs, deallocs) = count(|| {
        let b = std::hint::black_box(Box::new([0u8; 64]));
        drop(std::hint::black_box(Box::new(1u64)));
        b
    });
    drop(b);
    assert_eq!((allocs, deallocs), (2, 1));
}

#[test]
fn ten_thousand_walking_ticks_allocate_nothing() {
    // Everything that allocates happens here, outside the counted region: the controller is
    // built, stood up and walking (a second into the walk) when `Walking::new` returns.
    let mut w = Walking::new();
    let robot = RobotModel::load(config("robot.toml")).expect("the robot model loads");
    let scratch = Scratch::new("alloc_free");
    let (mut sink, writer) = telemetry::start(scratch.path(), LegKinematics::new(&robot), 16_384)
        .expect("telemetry starts");
    let mut record = TickRecord::zeroed();

    let (walking, allocs, deallocs) = count(|| {
        let mut walking = 0usize;
        for _ in 0..TICKS {
            w.world();
            w.tick();
            let (c, s, cmd) = (&w.controller, &w.sample, &mut w.cmd);
            guard_command(cmd, c.damping());
            fill_tick_record(&mut record, c, s, cmd);
            sink.push(&record);
            walking += usize::from(c.state() == controller_state::WALK);
        }
        walking
    });

    let (pushed, dropped) = (sink.pushed, sink.dropped);
    drop(sink);
    let report = writer.finish().expect("telemetry written");
    assert_eq!(
        (allocs, deallocs),
        (0, 0),
        "{TICKS} walking ticks made {allocs} allocation(s) and {deallocs} deallocation(s)"
    );
    assert_eq!(
        walking, TICKS,
        "every counted tick is a walking tick (WALK reached after {} ticks)",
        w.ticks_to_walk
    );
    assert!(w.cmd.q_des.iter().all(|q| q.is_finite()));
    assert_eq!((pushed, dropped), (TICKS as u64, 0));
    assert_eq!(report.written, TICKS as u64);
}

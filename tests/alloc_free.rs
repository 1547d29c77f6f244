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

use dmpwalk_core::ik::LegKinematics;
use dmpwalk_core::robot::RobotModel;
use dmpwalk_core::state::ControllerState;
use dmpwalk_runtime::control_loop::{fill_tick_record, guard_command};
use dmpwalk_runtime::files::LoadFile;
use dmpwalk_runtime::telemetry::{self, TickRecord};
use dmpwalk_tests::{config, Scratch};

// The walking controller and its kinematic stand-in robot, shared with the tick benchmark.
#[path = "../benches/support/walking.rs"]
mod walking;
use walking::Walking;

/// Forwards to the system allocator; counts calls made by a thread while it is counting.
struct Counting;

thread_local! {
    // Const-initialised and without a destructor: reading them never allocates. Per thread, so
    // tests counting at the same time on other threads do not see each other's calls.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
    static DEALLOCS: Cell<u64> = const { Cell::new(0) };
}

/// Adds one to `counter` if this thread is counting.
fn tally(counter: &'static std::thread::LocalKey<Cell<u64>>) {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = counter.try_with(|c| c.set(c.get() + 1));
    }
}

// SAFETY: every call is forwarded unchanged to `System`; the counters are side effects only.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        tally(&ALLOCS);
        // SAFETY: the caller's contract is passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        tally(&ALLOCS);
        // SAFETY: the caller's contract is passed on.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        tally(&ALLOCS);
        // SAFETY: the caller's contract is passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        tally(&DEALLOCS);
        // SAFETY: the caller's contract is passed on.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations and deallocations made by this thread while running `f`.
fn count<R>(f: impl FnOnce() -> R) -> (R, u64, u64) {
    let (a0, d0) = (ALLOCS.with(Cell::get), DEALLOCS.with(Cell::get));
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (
        r,
        ALLOCS.with(Cell::get) - a0,
        DEALLOCS.with(Cell::get) - d0,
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
    walking_ticks_allocate_nothing(Walking::new(), "alloc_free");
}

#[test]
fn ten_thousand_walking_ticks_with_every_feedback_term_allocate_nothing() {
    // `configs/walk_feedback.toml` with all four terms switched on.
    let w = Walking::with_all_feedback();
    walking_ticks_allocate_nothing(w, "alloc_free_feedback");
}

fn walking_ticks_allocate_nothing(mut w: Walking, scratch: &str) {
    // Everything that allocates happens here, outside the counted region: the controller is
    // built, stood up and walking (a second into the walk) when `Walking::new` returns.
    let robot = RobotModel::load(config("robot.toml")).expect("the robot model loads");
    let scratch = Scratch::new(scratch);
    let (mut sink, writer) = telemetry::start(scratch.path(), LegKinematics::new(&robot), 16_384)
        .expect("telemetry starts");
    let mut record = TickRecord::zeroed();

    let (walking, allocs, deallocs) = count(|| {
        let mut walking = 0usize;
        for _ in 0..TICKS {
            w.world();
            w.tick();
            let (c, s, cmd) = (&w.controller, &w.robot.sample, &mut w.cmd);
            guard_command(cmd, c.damping());
            fill_tick_record(&mut record, c, s, cmd);
            sink.push(&record);
            walking += usize::from(c.state() == ControllerState::Walk);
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

/// One closed cycle at 1 kHz of the reference walk at step length `s`, step period `t`.
fn walk_record(s: f64, t: f64) -> dmpwalk_core::gait::demo_csv::Demonstration {
    use dmpwalk_core::gait::pattern::{GaitParameters, ReferencePattern};
    let p = GaitParameters::from_speed(s, s / t, 0.18, 0.56, 0.04, 0.0, 0.56).unwrap();
    ReferencePattern::new(p).unwrap().sample(1000.0, 1).unwrap()
}

#[test]
fn a_walker_of_three_demonstrations_ticks_and_retargets_without_allocating() {
    // The multi-demonstration gait (issue 14.3) recomputes its mapping and weights on every
    // new target: that, and ticking, must allocate nothing either.
    use dmpwalk_core::dmp::{DmpParams, PeriodSpec, Provenance};
    use dmpwalk_core::gait::learned::{learn_gait_set, LearnedGait, SetMember};
    use dmpwalk_core::gait::task::TaskRequest;
    use dmpwalk_core::walk::{WalkTiming, Walker};
    let demos: Vec<_> = [(0.2, 0.7), (0.2, 0.45), (0.2, 1.1)]
        .iter()
        .map(|&(s, t)| walk_record(s, t))
        .collect();
    let members: Vec<SetMember<'_>> = demos
        .iter()
        .map(|demo| SetMember {
            demo,
            period: PeriodSpec::Estimate,
            provenance: Provenance::default(),
        })
        .collect();
    let (set, _) =
        learn_gait_set(&members, &DmpParams::default(), Provenance::default(), 0.0).unwrap();
    let model = LearnedGait::from_set(set, 0.0).unwrap();
    assert!(model.shape().is_some());
    let request = |s: f64, v: f64| TaskRequest {
        step_length: s,
        speed: v,
        clearance: 0.04,
        hip_height: 0.56,
        step_width: 0.18,
    };
    let timing = WalkTiming {
        start_steps: 3.0,
        stop_steps: 3.0,
        omega_time_constant: 0.3,
    };
    let mut walker = Walker::new(&model, timing, request(0.2, 0.2857), 0.0).unwrap();
    walker.start().unwrap();
    let dt = 1e-3;
    // Past the start ramp (three 0.7 s steps): the counted ticks walk.
    for _ in 0..3000 {
        walker.tick(dt).unwrap();
    }
    assert!(walker.walking_fully());
    let targets = [request(0.25, 0.3), request(0.15, 0.2), request(0.2, 0.2857)];
    let (finite, allocs, deallocs) = count(|| {
        let mut finite = true;
        for k in 0..TICKS {
            if k % 1000 == 0 {
                walker.set_target(targets[(k / 1000) % targets.len()]);
            }
            let f = walker.tick(dt).unwrap();
            finite &= f
                .position
                .iter()
                .all(|(_, p)| p.iter().all(|x| x.is_finite()))
                && walker.walking_fully();
        }
        finite
    });
    assert_eq!(
        (allocs, deallocs),
        (0, 0),
        "{TICKS} ticks with new targets made {allocs} allocation(s) and {deallocs} \
         deallocation(s)"
    );
    assert!(finite);
}

//! The whole control tick without I/O (target: median ≤ 5 µs, 0.5% of the 1 ms period).
//!
//! The controller of `configs/walk.toml` is built, stood up and started, and ticked into the
//! WALK state, all before measuring (`support/walking.rs`). Each measured iteration is then what
//! the loop does between receiving a sample and sending the command:
//! - `tick/controller`: `Controller::tick` alone (contact observation for the ground adaptation,
//!   six DMPs on their oscillator, both legs' IK and joint velocities, the command fill);
//! - `tick/full`: the same plus the final guard (`run::guard_command`) and the telemetry record
//!   fill (`Controller::fill_record` and the sample's fields), as in `run::run`.
//!
//! Between ticks a kinematic stand-in of the robot on level ground writes the next sample (a
//! perfect servo, contacts from the soles' height); that happens outside the timed region: each
//! iteration is timed on its own with `iter_custom`, so the figures include one clock read pair,
//! which `tick/clock_pair` measures alone.
//!
//! `cargo bench -p dmpwalk-benches --bench tick`

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use dmpwalk_core::state::ControllerState;
use dmpwalk_runtime::control_loop::{fill_tick_record, guard_command};
use dmpwalk_runtime::telemetry::TickRecord;

#[path = "support/walking.rs"]
mod walking;
use walking::Walking;

/// Runs `iters` ticks of `w`, timing only `measured` (the stand-in's update is not timed).
fn timed(w: &mut Walking, iters: u64, mut measured: impl FnMut(&mut Walking)) -> Duration {
    let mut total = Duration::ZERO;
    for _ in 0..iters {
        w.world();
        let t0 = Instant::now();
        measured(w);
        total += t0.elapsed();
    }
    total
}

/// What the loop does between a sample and its command: the tick, the final guard and the
/// telemetry record.
fn full_tick(w: &mut Walking, record: &mut TickRecord) {
    w.tick();
    let damping = w.controller.damping();
    black_box(guard_command(&mut w.cmd, damping));
    fill_tick_record(record, &w.controller, &w.robot.sample, &w.cmd);
    black_box(&*record);
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("tick");

    let mut w = Walking::new();
    g.bench_function("controller", |b| {
        b.iter_custom(|iters| {
            timed(&mut w, iters, |w| {
                w.tick();
                black_box(&w.cmd);
            })
        })
    });
    assert_eq!(w.controller.state(), ControllerState::Walk);

    let mut w = Walking::new();
    let mut record = TickRecord::zeroed();
    g.bench_function("full", |b| {
        b.iter_custom(|iters| timed(&mut w, iters, |w| full_tick(w, &mut record)))
    });
    assert_eq!(
        w.controller.state(),
        ControllerState::Walk,
        "the walk stopped during the benchmark ({} ticks to start walking)",
        w.ticks_to_walk
    );

    // The same tick with balance feedback (`configs/walk_feedback.toml`, every term on).
    let mut w = Walking::with_all_feedback();
    let mut record = TickRecord::zeroed();
    g.bench_function("full_feedback", |b| {
        b.iter_custom(|iters| timed(&mut w, iters, |w| full_tick(w, &mut record)))
    });
    assert_eq!(w.controller.state(), ControllerState::Walk);

    // The timer's own cost in the figures above: an empty timed region.
    let mut w = Walking::new();
    g.bench_function("clock_pair", |b| {
        b.iter_custom(|iters| {
            timed(&mut w, iters, |w| {
                black_box(w.robot.dt);
            })
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

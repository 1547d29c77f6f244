//! Rhythmic DMP core: one DMP step and the six-DMP biped tick (N = 50).
//!
//! `cargo bench -p dmpwalk-benches --bench dmp`. Before the criterion runs,
//! the bench checks with a counting allocator that a tick allocates nothing,
//! and prints its own median per tick (1000 batches of 1000 ticks) next to
//! the target of 1 µs for the six-DMP tick; criterion's medians are in
//! `target/criterion/<name>/new/estimates.json`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::f64::consts::TAU;
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use dmpwalk_core::dmp::{
    learn, BasisActivation, BipedPrimitives, DemoChannel, DmpParams, Formulation, GaitOscillator,
    LearnOptions, LearnedModel, Leg, PeriodSpec,
};
use dmpwalk_core::leg::PerLeg;

/// Counts allocations so the bench can prove the tick does none.
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const PERIOD: f64 = 1.4;
const DT: f64 = 0.001;
const NAMES: PerLeg<[&str; 3]> = dmpwalk_core::gait::learned::DMP_NAMES;

/// A gait-like foot trajectory (hip frame) as in the module's tests.
fn foot(axis: usize, t: f64) -> f64 {
    let s = (t / PERIOD).rem_euclid(1.0);
    let u = 2.0 * s - 1.0;
    let smooth = |u: f64| u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
    match (axis, s < 0.5) {
        (0, true) => 0.1 * (1.0 - 4.0 * s),
        (0, false) => -0.1 + 0.2 * (2.0 * smooth(u) - u),
        (1, _) => 0.09 + 0.03 * (TAU * s).sin(),
        (_, true) => -0.56,
        (_, false) => -0.56 + 0.04 * 64.0 * (u * (1.0 - u)).powi(3),
    }
}

/// Six DMPs learned from one 200 Hz cycle of both feet.
fn model() -> LearnedModel {
    let formulation = Formulation::new(DmpParams::default()).expect("default parameters");
    let times: Vec<f64> = (0..=280).map(|i| f64::from(i) / 200.0).collect();
    let data: Vec<Vec<f64>> = (0..6)
        .map(|c| {
            let shift = if c < 3 { 0.0 } else { 0.5 * PERIOD };
            times.iter().map(|&t| foot(c % 3, t + shift)).collect()
        })
        .collect();
    let channels: Vec<DemoChannel<'_>> = data
        .iter()
        .enumerate()
        .map(|(c, v)| {
            let leg = Leg::BOTH[c / 3];
            DemoChannel::for_leg(NAMES[leg][c % 3], v, leg)
        })
        .collect();
    learn(
        &formulation,
        &times,
        &channels,
        PeriodSpec::SinglePeriod,
        &LearnOptions::default(),
    )
    .expect("the synthetic gait is learnable")
}

fn biped(model: &LearnedModel) -> BipedPrimitives {
    let mut b = BipedPrimitives::from_model(model, NAMES).expect("names are in the model");
    b.settle_on_limit_cycle(DT).expect("dt is valid");
    b
}

/// Median time per call of `f` over 1000 batches of 1000 calls, ns.
fn own_median(mut f: impl FnMut()) -> f64 {
    let mut batches: Vec<f64> = (0..1000)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..1000 {
                f();
            }
            start.elapsed().as_secs_f64() * 1e6 // ns per call
        })
        .collect();
    batches.sort_by(f64::total_cmp);
    batches[batches.len() / 2]
}

fn bench_dmp(c: &mut Criterion) {
    let model = model();
    let formulation = model.formulation().expect("valid model");
    let basis = formulation.basis().clone();

    // No allocation in the tick.
    let mut pattern = biped(&model);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..10_000 {
        black_box(pattern.tick(black_box(DT)).expect("valid tick"));
    }
    let allocations = ALLOCATIONS.load(Ordering::Relaxed) - before;
    println!("allocations in 10000 biped ticks: {allocations}");
    assert_eq!(allocations, 0, "the biped tick allocates");

    let six = own_median(|| {
        black_box(pattern.tick(black_box(DT)).expect("valid tick"));
    });
    println!(
        "six-DMP biped tick, own median: {six:.0} ns (target <= 1000 ns, {:.1}x headroom)",
        1000.0 / six
    );

    // One DMP: the transformation step alone, given the tick's step and
    // the leg's activation.
    let mut oscillator = GaitOscillator::new(&formulation, model.omega(), 0.0).expect("valid ω");
    let mut activation = BasisActivation::new();
    let step = oscillator.advance(DT).expect("valid dt");
    basis
        .evaluate(step.phase(), &mut activation)
        .expect("finite phase");
    let mut dmp = model
        .dmp(&formulation, "left_x")
        .expect("in the model")
        .expect("valid");
    c.bench_function("dmp_step", |b| {
        b.iter(|| black_box(dmp.step(black_box(&step), black_box(&activation))))
    });
    c.bench_function("basis_evaluate", |b| {
        let mut phase = 0.0;
        b.iter(|| {
            phase += 0.0045;
            basis.evaluate(black_box(phase), &mut activation)
        })
    });
    // One DMP on its own oscillator: advance, one basis evaluation, one step.
    c.bench_function("dmp_tick_single", |b| {
        b.iter(|| {
            let step = oscillator.advance(black_box(DT)).expect("valid dt");
            basis
                .evaluate(step.phase(), &mut activation)
                .expect("finite phase");
            black_box(dmp.step(&step, &activation))
        })
    });
    c.bench_function("biped_tick_six_dmps", |b| {
        b.iter(|| black_box(pattern.tick(black_box(DT))))
    });
    // ω changing every tick: the step coefficients are recomputed each time.
    c.bench_function("biped_tick_six_dmps_omega_ramp", |b| {
        let base = model.omega();
        let mut k = 0u32;
        b.iter(|| {
            k = k.wrapping_add(1);
            let omega = base * (1.0 + 1e-6 * f64::from(k % 1000));
            pattern.oscillator_mut().set_omega(omega).expect("valid ω");
            black_box(pattern.tick(black_box(DT)))
        })
    });
}

criterion_group!(benches, bench_dmp);
criterion_main!(benches);

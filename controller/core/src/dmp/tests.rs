//! The properties of issue 3 on a synthetic gait, plus bad demonstrations.
//!
//! Tolerances are justified next to each assertion. "Range" is the
//! demonstrated signal's max − min.

use std::f64::consts::{PI, TAU};

use super::*;
use crate::leg::PerLeg;

/// Gait cycle (two steps of 0.7 s), loop time step.
const PERIOD: f64 = 1.4;
const DT: f64 = 0.001;
/// Steps per period at DT (PERIOD/DT is an integer, so whole periods are
/// whole numbers of ticks).
const TICKS: usize = 1400;

const STEP_LENGTH: f64 = 0.2;
const HIP_HEIGHT: f64 = 0.56;
const CLEARANCE: f64 = 0.04;
const HALF_WIDTH: f64 = 0.09;
const SWAY: f64 = 0.03;

/// Quintic smooth step: 0 → 1 with zero slope and curvature at both ends.
fn smooth_step(u: f64) -> f64 {
    u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
}

/// A gait-like left-foot trajectory in the hip frame, C² and periodic:
/// stance for the first half cycle (x moves back at constant speed, z on
/// the ground), swing for the second (x forward with matching end
/// velocities, z lifted by a bump), y a sway with a harmonic.
fn foot(axis: Axis, t: f64) -> f64 {
    let s = (t / PERIOD).rem_euclid(1.0);
    let swing = 2.0 * s - 1.0;
    match axis {
        Axis::X if s < 0.5 => 0.5 * STEP_LENGTH * (1.0 - 4.0 * s),
        Axis::X => -0.5 * STEP_LENGTH + STEP_LENGTH * (2.0 * smooth_step(swing) - swing),
        Axis::Y => HALF_WIDTH + SWAY * (TAU * s).sin() + 0.2 * SWAY * (2.0 * TAU * s + 0.3).sin(),
        Axis::Z if s < 0.5 => -HIP_HEIGHT,
        Axis::Z => -HIP_HEIGHT + CLEARANCE * 64.0 * (swing * (1.0 - swing)).powi(3),
    }
}

fn range(axis: Axis) -> f64 {
    let (lo, hi) = (0..10_000)
        .map(|i| foot(axis, PERIOD * i as f64 / 10_000.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    hi - lo
}

/// `cycles` periods sampled at `rate` Hz, closed (last sample at the end).
fn demo(axis: Axis, rate: f64, cycles: f64) -> (Vec<f64>, Vec<f64>) {
    let n = (rate * PERIOD * cycles).round() as usize;
    let times: Vec<f64> = (0..=n).map(|i| i as f64 / rate).collect();
    let values = times.iter().map(|&t| foot(axis, t)).collect();
    (times, values)
}

fn learn_axis(axis: Axis, params: DmpParams) -> (Formulation, LearnedModel) {
    let f = Formulation::new(params).unwrap();
    let (times, values) = demo(axis, 200.0, 1.0);
    let model = learn(
        &f,
        &times,
        &[DemoChannel::new("foot", &values)],
        PeriodSpec::SinglePeriod,
        &LearnOptions::default(),
    )
    .unwrap();
    (f, model)
}

/// A DMP on its own oscillator, settled on its limit cycle at phase 0.
struct Single {
    osc: GaitOscillator,
    act: BasisActivation,
    dmp: RhythmicDmp,
    basis: VonMisesBasis,
}

impl Single {
    fn new(f: &Formulation, model: &LearnedModel, omega: f64) -> Self {
        let mut s = Self {
            osc: GaitOscillator::new(f, omega, 0.0).unwrap(),
            act: BasisActivation::new(),
            dmp: model.dmp(f, "foot").unwrap().unwrap(),
            basis: f.basis().clone(),
        };
        s.settle();
        s
    }

    fn settle(&mut self) {
        self.dmp
            .settle_on_limit_cycle(&self.osc, Leg::Left, &self.basis, DT)
            .unwrap();
    }

    /// Ticks, and steps `other` with the same step and activation.
    fn tick_with(&mut self, other: &mut RhythmicDmp) -> (DmpOutput, DmpOutput) {
        let step = self.osc.advance(DT).unwrap();
        self.basis.evaluate(step.phase(), &mut self.act).unwrap();
        (
            self.dmp.step(&step, &self.act).unwrap(),
            other.step(&step, &self.act).unwrap(),
        )
    }

    fn tick(&mut self) -> DmpOutput {
        let step = self.osc.advance(DT).unwrap();
        self.basis.evaluate(step.phase(), &mut self.act).unwrap();
        self.dmp.step(&step, &self.act).unwrap()
    }
}

/// RMSE of a replay over one steady period against the analytic signal.
fn replay_rmse(axis: Axis, params: DmpParams) -> f64 {
    let (f, model) = learn_axis(axis, params);
    let mut run = Single::new(&f, &model, model.omega());
    let sum: f64 = (1..=TICKS)
        .map(|k| {
            let e = run.tick().y - foot(axis, k as f64 * DT);
            e * e
        })
        .sum();
    (sum / TICKS as f64).sqrt()
}

// 1. Reproduction.
#[test]
fn replay_reproduces_the_demonstration_within_one_percent_of_range() {
    for axis in Axis::ALL {
        let rmse = replay_rmse(axis, DmpParams::default());
        let relative = rmse / range(axis);
        // The criterion…
        assert!(
            relative < 0.01,
            "{axis:?}: RMSE {rmse} m = {relative} of range"
        );
        // …and a regression guard: measured ≤ 2.3e-5 (dmp module docs), so
        // 1e-4 fails if learning or replay lose a factor of ~4 in accuracy.
        assert!(relative < 1e-4, "{axis:?}: {relative} of range");
    }
}

// 2. Amplitude linearity.
#[test]
fn limit_cycle_scales_linearly_with_r() {
    let (f, model) = learn_axis(Axis::X, DmpParams::default());
    let r0 = model.primitive("foot").unwrap().amplitude;
    let mut osc = GaitOscillator::new(&f, model.omega(), 0.0).unwrap();
    let mut act = BasisActivation::new();
    let factors = [0.5, 1.0, 2.0];
    let mut dmps: Vec<RhythmicDmp> = factors
        .iter()
        .map(|k| {
            let mut d = model.dmp(&f, "foot").unwrap().unwrap();
            d.set_amplitude_immediately(k * r0).unwrap();
            d
        })
        .collect();
    let mut worst: f64 = 0.0;
    for tick in 0..3 * TICKS {
        let step = osc.advance(DT).unwrap();
        f.basis().evaluate(step.phase(), &mut act).unwrap();
        let shapes: Vec<f64> = dmps
            .iter_mut()
            .zip(factors)
            .map(|(d, k)| (d.step(&step, &act).unwrap().y - d.goal()) / (k * r0))
            .collect();
        if tick >= 2 * TICKS {
            worst = worst
                .max((shapes[0] - shapes[1]).abs())
                .max((shapes[2] - shapes[1]).abs());
        }
    }
    // The recursion is linear in (y − g, ẏ, r), so after the start-up
    // transient (decayed by e^{-25π} after one period) the shapes agree up
    // to rounding: |g|·ε/r ≈ 1e-15. An r² error would differ by O(1).
    assert!(worst < 1e-10, "shape differs by {worst}");
}

// 3. Offset.
#[test]
fn changing_g_shifts_the_limit_cycle_by_exactly_that() {
    let (f, model) = learn_axis(Axis::Z, DmpParams::default());
    let mut osc = GaitOscillator::new(&f, model.omega(), 0.0).unwrap();
    let mut act = BasisActivation::new();
    let mut base = model.dmp(&f, "foot").unwrap().unwrap();
    let mut shifted = base.clone();
    let shift = 0.137;
    shifted.set_goal_immediately(base.goal() + shift).unwrap();
    let mut worst: f64 = 0.0;
    for tick in 0..3 * TICKS {
        let step = osc.advance(DT).unwrap();
        f.basis().evaluate(step.phase(), &mut act).unwrap();
        let a = base.step(&step, &act).unwrap();
        let b = shifted.step(&step, &act).unwrap();
        if tick >= 2 * TICKS {
            worst = worst
                .max((b.y - shift - a.y).abs())
                .max((b.y_dot - a.y_dot).abs());
        }
    }
    // Both start at rest at their own g, so the shifted run is the base run
    // plus a constant, exactly, up to rounding of |y| ≈ 0.7 m (ε·0.7 ≈ 1e-16).
    assert!(worst < 1e-12, "difference {worst}");
}

/// Times of upward crossings of y = level, linearly interpolated.
fn upward_crossings(ys: &[f64], level: f64) -> Vec<f64> {
    ys.windows(2)
        .enumerate()
        .filter(|(_, w)| w[0] < level && w[1] >= level)
        .map(|(k, w)| (k as f64 + (level - w[0]) / (w[1] - w[0])) * DT)
        .collect()
}

// 4. Frequency.
#[test]
fn scaling_omega_by_k_scales_the_period_by_one_over_k() {
    let (f, model) = learn_axis(Axis::X, DmpParams::default());
    let goal = model.primitive("foot").unwrap().goal;
    for k in [0.5, 1.0, 1.7, 2.0] {
        let omega = k * model.omega();
        let mut run = Single::new(&f, &model, omega);
        let expected = TAU / omega;
        let ticks = (21.5 * expected / DT) as usize;
        let ys: Vec<f64> = (0..ticks).map(|_| run.tick().y).collect();
        let crossings = upward_crossings(&ys, goal);
        // x crosses its midline upwards once per cycle (during swing).
        assert!(
            crossings.len() >= 21,
            "k={k}: {} crossings",
            crossings.len()
        );
        let measured = (crossings[20] - crossings[0]) / 20.0;
        // Linear interpolation of a crossing errs by ≤ dt²·|ÿ|/(8|ẏ|) ≈ 1e-7 s;
        // divided over 20 periods that is < 1e-8 s, so 1e-6 relative is loose
        // yet far below the 0.1 % a wrong τ convention (e.g. τ = T) would give.
        let rel = (measured - expected).abs() / expected;
        assert!(rel < 1e-6, "k={k}: period {measured} s vs {expected} s");
        assert!((measured - PERIOD / k).abs() / (PERIOD / k) < 1e-6);
    }
}

// 5. Orbital stability.
#[test]
fn a_perturbed_state_returns_to_the_orbit_while_the_phase_stays_shifted() {
    let (f, model) = learn_axis(Axis::X, DmpParams::default());
    let r = range(Axis::X);
    let omega = model.omega();
    let mut perturbed = Single::new(&f, &model, omega);
    let mut reference = Single::new(&f, &model, omega);
    for _ in 0..TICKS / 3 {
        perturbed.tick();
        reference.tick();
    }
    // Kick the state and the phase.
    let out = perturbed.dmp.output();
    let (dy, dyd) = (0.5 * r, 2.0 * r * omega);
    perturbed
        .dmp
        .reset_state(out.y + dy, out.y_dot + dyd)
        .unwrap();
    let kicked = perturbed.osc.phase() + 0.7;
    perturbed.osc.set_phase(kicked).unwrap();

    // A copy on the orbit at the kicked phase, run in lockstep: the
    // difference obeys the homogeneous, critically damped system.
    let mut on_orbit = perturbed.dmp.clone();
    on_orbit
        .settle_on_limit_cycle(&perturbed.osc, Leg::Left, &perturbed.basis, DT)
        .unwrap();
    // The first step after the kick interpolates the forcing from the old
    // phase's value to the new one (the documented phase-reset behaviour);
    // from the second step on both DMPs see the same forcing.
    let _ = perturbed.tick_with(&mut on_orbit);
    reference.tick();
    let lambda = 0.5 * f.params().alpha_z;
    let (p, o) = (perturbed.dmp.output(), on_orbit.output());
    let (e0, z0) = (p.y - o.y, (p.y_dot - o.y_dot) / omega);
    assert!(e0.abs() > 0.3 * r, "the kick is not a perturbation: {e0}");
    for tick in 1..=2 * TICKS {
        let (a, b) = perturbed.tick_with(&mut on_orbit);
        // Both see the same forcing, so the difference obeys the critically
        // damped homogeneous system, δy(s) = (δy₀ + (δz₀ + λδy₀)s)e^{−λs},
        // s = ωt, which the discretisation integrates exactly; 1e-9·range
        // covers rounding.
        let s = omega * tick as f64 * DT;
        let predicted = (e0 + (z0 + lambda * e0) * s) * (-lambda * s).exp();
        assert!(
            (a.y - b.y - predicted).abs() <= 1e-9 * r,
            "tick {tick}: {} vs {predicted}",
            a.y - b.y
        );
        reference.tick();
    }
    // On the orbit: a fresh DMP settled at the current phase agrees (the
    // transient is e^{-4·25π}·… ≈ 0; 1e-9·range covers rounding).
    let mut fresh = perturbed.dmp.clone();
    fresh
        .settle_on_limit_cycle(&perturbed.osc, Leg::Left, &perturbed.basis, DT)
        .unwrap();
    let (a, b) = (perturbed.dmp.output(), fresh.output());
    assert!((a.y - b.y).abs() < 1e-9 * r, "{} vs {}", a.y, b.y);
    assert!((a.y_dot - b.y_dot).abs() < 1e-9 * r * omega);
    // …but not on the unperturbed time series: the phase kick of 0.7 rad
    // persists (the phase is only neutrally stable).
    let lag = (perturbed.osc.phase() - reference.osc.phase()).rem_euclid(TAU);
    assert!((lag - 0.7).abs() < 1e-9, "phase lag {lag}");
    let gap: f64 = (0..TICKS)
        .map(|_| (perturbed.tick().y - reference.tick().y).abs())
        .fold(0.0, f64::max);
    assert!(gap > 0.1 * r, "time series rejoined: {gap}");
}

// 6. Two legs.
#[test]
fn right_leg_is_the_left_leg_half_a_period_later() {
    let (f, model) = learn_axis(Axis::Z, DmpParams::default());
    let mut osc = GaitOscillator::new(&f, model.omega(), 0.3).unwrap();
    let mut left = model.dmp(&f, "foot").unwrap().unwrap();
    let mut right = left.clone();
    left.settle_on_limit_cycle(&osc, Leg::Left, f.basis(), DT)
        .unwrap();
    right
        .settle_on_limit_cycle(&osc, Leg::Right, f.basis(), DT)
        .unwrap();
    let (mut act_l, mut act_r) = (BasisActivation::new(), BasisActivation::new());
    let mut yl = Vec::new();
    let mut yr = Vec::new();
    for _ in 0..2 * TICKS {
        let step = osc.advance(DT).unwrap();
        f.basis()
            .evaluate(step.phase_of(Leg::Left), &mut act_l)
            .unwrap();
        f.basis()
            .evaluate(step.phase_of(Leg::Right), &mut act_r)
            .unwrap();
        yl.push(left.step(&step, &act_l).unwrap().y);
        yr.push(right.step(&step, &act_r).unwrap().y);
    }
    let r = range(Axis::Z);
    let half = TICKS / 2;
    // 700 ticks are π of phase up to ~1e-13 rad of accumulated rounding;
    // |dy/dφ| < range, so 1e-9·range is generous.
    let worst = (0..TICKS)
        .map(|k| (yr[k] - yl[k + half]).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9 * r, "worst {worst}");
    // And the two feet are really different at equal times.
    let apart = (0..TICKS)
        .map(|k| (yr[k] - yl[k]).abs())
        .fold(0.0, f64::max);
    assert!(apart > 0.5 * r);
}

/// Largest |x[k+1] − x[k]| over a series.
fn max_increment(xs: &[f64]) -> f64 {
    xs.windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max)
}

/// Runs `run` for `before` ticks, applies `change`, runs `after` ticks;
/// returns the outputs.
fn with_change(
    run: &mut Single,
    before: usize,
    after: usize,
    change: impl FnOnce(&mut Single),
) -> Vec<DmpOutput> {
    let mut out: Vec<DmpOutput> = (0..before).map(|_| run.tick()).collect();
    change(run);
    out.extend((0..after).map(|_| run.tick()));
    out
}

fn continuity(out: &[DmpOutput], at: usize) -> (f64, f64, f64) {
    let w = &out[at - 1..at + 1];
    (
        (w[1].y - w[0].y).abs(),
        (w[1].y_dot - w[0].y_dot).abs(),
        (w[1].y_ddot - w[0].y_ddot).abs(),
    )
}

// 7. Online changes.
#[test]
fn step_changes_of_g_and_r_are_smooth_and_converge() {
    let (f, model) = learn_axis(Axis::X, DmpParams::default());
    let omega = model.omega();
    let r = range(Axis::X);
    let before = TICKS / 4;
    for (name, change) in [("goal", 0.05), ("amplitude", 1.5)] {
        let apply = |d: &mut RhythmicDmp, filtered: bool| {
            let (g, a) = (d.goal_target() + change, d.amplitude_target() * change);
            match (name, filtered) {
                ("goal", true) => d.set_goal(g).unwrap(),
                ("goal", false) => d.set_goal_immediately(g).unwrap(),
                (_, true) => d.set_amplitude(a).unwrap(),
                (_, false) => d.set_amplitude_immediately(a).unwrap(),
            }
        };
        let mut filtered = Single::new(&f, &model, omega);
        let out = with_change(&mut filtered, before, 3 * TICKS, |s| {
            apply(&mut s.dmp, true)
        });
        let mut immediate = Single::new(&f, &model, omega);
        let jump = with_change(&mut immediate, before, 10, |s| apply(&mut s.dmp, false));

        let ys: Vec<f64> = out.iter().map(|o| o.y).collect();
        let yds: Vec<f64> = out.iter().map(|o| o.y_dot).collect();
        let (dy, dyd, dydd) = continuity(&out, before);
        // y and ẏ move at the switch by no more than their largest
        // one-tick increment anywhere in the run (10 % margin): no jump.
        assert!(
            dy <= 1.1 * max_increment(&ys[..before]).max(max_increment(&ys[before + 1..])),
            "{name}: y jumps by {dy}"
        );
        assert!(
            dyd <= 1.1 * max_increment(&yds[..before]).max(max_increment(&yds[before + 1..])),
            "{name}: ẏ jumps by {dyd}"
        );
        // Through the filter even ÿ is continuous, whereas the immediate
        // change makes it jump (by ω²α_zβ_zΔg for g). The filter spreads the
        // change over its time constant 1/(ωα_g) ≈ 18 ticks, so one tick
        // carries about dt·ωα_g = 5.6 % of it; allow 10 %.
        let (_, _, jump_ydd) = continuity(&jump, before);
        assert!(
            dydd < 0.1 * jump_ydd,
            "{name}: ÿ {dydd} vs immediate {jump_ydd}"
        );

        // Converges to the orbit of the new target: a run that had it from
        // the start, settled at the same phase (decay ≈ e^{-2·12.5π}; 1e-9·range
        // covers rounding).
        let mut target = filtered.dmp.clone();
        target
            .settle_on_limit_cycle(&filtered.osc, Leg::Left, &filtered.basis, DT)
            .unwrap();
        assert!(
            (filtered.dmp.output().y - target.output().y).abs() < 1e-9 * r,
            "{name} did not converge"
        );
        let reached = if name == "goal" {
            filtered.dmp.goal() - filtered.dmp.goal_target()
        } else {
            filtered.dmp.amplitude() - filtered.dmp.amplitude_target()
        };
        assert!(reached.abs() < 1e-12);
    }
}

#[test]
fn a_step_in_omega_keeps_phase_y_and_y_dot_continuous_and_converges() {
    let (f, model) = learn_axis(Axis::Z, DmpParams::default());
    let r = range(Axis::Z);
    let before = TICKS / 3;
    let new_omega = 1.3 * model.omega();
    let mut run = Single::new(&f, &model, model.omega());
    let mut phases = Vec::new();
    let mut out = Vec::new();
    for k in 0..before + 3 * TICKS {
        if k == before {
            run.osc.set_omega(new_omega).unwrap();
        }
        out.push(run.tick());
        phases.push(run.osc.phase());
    }
    // The phase advances by exactly ω·dt across the switch.
    let advance = (phases[before] - phases[before - 1]).rem_euclid(TAU);
    assert!((advance - new_omega * DT).abs() < 1e-12);
    let ys: Vec<f64> = out.iter().map(|o| o.y).collect();
    let yds: Vec<f64> = out.iter().map(|o| o.y_dot).collect();
    let (dy, dyd, _) = continuity(&out, before);
    // As for g and r: no larger move than the run's own largest one-tick
    // increment (after the switch everything is 1.3× faster).
    assert!(dy <= 1.1 * max_increment(&ys));
    assert!(dyd <= 1.1 * max_increment(&yds), "ẏ jumps by {dyd}");
    // A 1.3× faster orbit: compare with a DMP settled at the current phase
    // and ω (transient decayed over ~3.9 periods; 1e-9·range for rounding).
    let mut target = run.dmp.clone();
    target
        .settle_on_limit_cycle(&run.osc, Leg::Left, &run.basis, DT)
        .unwrap();
    assert!((run.dmp.output().y - target.output().y).abs() < 1e-9 * r);
    assert!((run.dmp.output().y_dot - target.output().y_dot).abs() < 1e-9 * r * new_omega);
}

// 8. No forcing.
#[test]
fn without_forcing_y_converges_to_g() {
    let f = Formulation::new(DmpParams::default()).unwrap();
    let mut d = RhythmicDmp::new(&f, vec![0.0; 50], 0.3, 1.0).unwrap();
    d.reset_state(1.3, -2.0).unwrap();
    let mut osc = GaitOscillator::new(&f, TAU / PERIOD, 0.0).unwrap();
    let mut act = BasisActivation::new();
    let mut last = DmpOutput::default();
    for _ in 0..TICKS {
        let step = osc.advance(DT).unwrap();
        f.basis().evaluate(step.phase(), &mut act).unwrap();
        last = d.step(&step, &act).unwrap();
    }
    // Critically damped: after one period the error is (1 + 25π)e^{-25π}
    // ≈ 1e-32 of the initial one; 1e-12 is rounding.
    assert!((last.y - 0.3).abs() < 1e-12, "y = {}", last.y);
    assert!(last.y_dot.abs() < 1e-10);
}

// Learning several coordinates with one phase origin.
#[test]
fn six_channels_learn_with_a_common_phase_origin() {
    let f = Formulation::new(DmpParams::default()).unwrap();
    let (times, _) = demo(Axis::X, 250.0, 1.0);
    let left: Vec<Vec<f64>> = Axis::ALL
        .iter()
        .map(|&a| times.iter().map(|&t| foot(a, t)).collect())
        .collect();
    // The right foot does the same half a period later.
    let right: Vec<Vec<f64>> = Axis::ALL
        .iter()
        .map(|&a| times.iter().map(|&t| foot(a, t + 0.5 * PERIOD)).collect())
        .collect();
    let names = PerLeg {
        left: ["left_x", "left_y", "left_z"],
        right: ["right_x", "right_y", "right_z"],
    };
    let mut channels = Vec::new();
    for (leg, data) in [(Leg::Left, &left), (Leg::Right, &right)] {
        for (i, values) in data.iter().enumerate() {
            channels.push(DemoChannel::for_leg(names[leg][i], values, leg));
        }
    }
    let model = learn(
        &f,
        &times,
        &channels,
        PeriodSpec::SinglePeriod,
        &LearnOptions::default(),
    )
    .unwrap();
    // Learned at φ + π from data shifted by T/2, the right foot's weights
    // are those of the left foot: same function of phase. T/2 is 175
    // samples, so the sample sets coincide and only rounding differs
    // (measured 3e-13 of max|w|); ignoring the offset would rotate the
    // weights by N/2 and differ by O(max|w|).
    for (left_name, right_name) in names.left.iter().zip(names.right) {
        let l = model.primitive(left_name).unwrap();
        let r = model.primitive(right_name).unwrap();
        let max_w = l.weights.iter().fold(0.0f64, |m, w| m.max(w.abs()));
        let diff = l
            .weights
            .iter()
            .zip(&r.weights)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-9 * max_w, "{left_name}: {diff} of {max_w}");
        assert!((l.goal - r.goal).abs() < 1e-4 && (l.amplitude - r.amplitude).abs() < 1e-4);
        assert_eq!(r.phase_offset, PI);
    }
    // And the biped pattern built from it puts each foot where the data
    // says, within the reproduction accuracy.
    let mut biped = BipedPrimitives::from_model(&model, names).unwrap();
    biped.settle_on_limit_cycle(DT).unwrap();
    let mut worst: f64 = 0.0;
    for k in 1..=TICKS {
        let out = biped.tick(DT).unwrap();
        let t = k as f64 * DT;
        for axis in Axis::ALL {
            worst = worst.max((out.get(Leg::Left, axis).y - foot(axis, t)).abs() / range(axis));
            worst = worst.max(
                (out.get(Leg::Right, axis).y - foot(axis, t + 0.5 * PERIOD)).abs() / range(axis),
            );
        }
    }
    // Max error (not RMSE) over the six coordinates, ≤ 1 % of each range.
    assert!(worst < 0.01, "worst {worst}");
}

#[test]
fn a_mismatched_phase_offset_is_rejected_by_the_biped_pattern() {
    let (_, model) = learn_axis(Axis::X, DmpParams::default());
    let err = BipedPrimitives::from_model(&model, PerLeg::splat(["foot"; 3])).unwrap_err();
    assert!(
        matches!(
            err,
            BipedError::PhaseOffsetMismatch {
                leg: Leg::Right,
                ..
            }
        ),
        "{err}"
    );
    let err = BipedPrimitives::from_model(
        &model,
        PerLeg {
            left: ["foot", "nope", "foot"],
            right: ["foot"; 3],
        },
    )
    .unwrap_err();
    assert!(matches!(err, BipedError::MissingPrimitive { .. }));
}

#[test]
fn learning_works_at_any_rate_and_irregular_sampling() {
    // 1 kHz, 60 Hz and jittered ~150 Hz sampling all reproduce within 1 %.
    for (label, times) in [
        (
            "1 kHz",
            (0..=1400).map(|i| i as f64 * 0.001).collect::<Vec<f64>>(),
        ),
        (
            "60 Hz",
            (0..=84).map(|i| i as f64 * PERIOD / 84.0).collect(),
        ),
        (
            "jittered",
            (0..=210)
                .map(|i| {
                    (i as f64
                        + if i % 210 == 0 {
                            0.0
                        } else {
                            0.3 * ((i * 37 % 11) as f64 / 11.0 - 0.5)
                        })
                        * PERIOD
                        / 210.0
                })
                .collect(),
        ),
    ] {
        let f = Formulation::new(DmpParams::default()).unwrap();
        let values: Vec<f64> = times.iter().map(|&t| foot(Axis::X, t)).collect();
        let model = learn(
            &f,
            &times,
            &[DemoChannel::new("foot", &values)],
            PeriodSpec::SinglePeriod,
            &LearnOptions::default(),
        )
        .unwrap();
        let mut run = Single::new(&f, &model, model.omega());
        let sum: f64 = (1..=TICKS)
            .map(|k| (run.tick().y - foot(Axis::X, k as f64 * DT)).powi(2))
            .sum();
        let rel = (sum / TICKS as f64).sqrt() / range(Axis::X);
        assert!(rel < 0.01, "{label}: {rel}");
    }
}

#[test]
fn period_is_estimated_from_several_cycles() {
    // Five cycles at 200 Hz of all three coordinates.
    let (times, _) = demo(Axis::X, 200.0, 5.0);
    let channels: Vec<Vec<f64>> = Axis::ALL
        .iter()
        .map(|&a| times.iter().map(|&t| foot(a, t)).collect())
        .collect();
    let refs: Vec<&[f64]> = channels.iter().map(|c| c.as_slice()).collect();
    let estimate = estimate_period(&times, &refs, &PeriodSearch::default())
        .unwrap()
        .period;
    // Sampled every 5 ms; the refinement on the samples at the longest multiple brings the
    // error far below a sample.
    assert!((estimate - PERIOD).abs() < 1e-5, "estimated {estimate} s");
    // Learning with the estimate reproduces the gait.
    let f = Formulation::new(DmpParams::default()).unwrap();
    let chans: Vec<DemoChannel<'_>> = refs.iter().map(|v| DemoChannel::new("foot", v)).collect();
    let model = learn(
        &f,
        &times,
        &chans[..1],
        PeriodSpec::Estimate,
        &LearnOptions::default(),
    )
    .unwrap();
    assert_eq!(
        model.period(),
        estimate_period(&times, &refs[..1], &PeriodSearch::default())
            .unwrap()
            .period
    );
    assert!((model.period() - PERIOD).abs() < 1e-5);
    let by_known = learn(
        &f,
        &times,
        &chans[..1],
        PeriodSpec::Known(PERIOD),
        &LearnOptions::default(),
    )
    .unwrap();
    let mut run = Single::new(&f, &by_known, by_known.omega());
    let sum: f64 = (1..=TICKS)
        .map(|k| (run.tick().y - foot(Axis::X, k as f64 * DT)).powi(2))
        .sum();
    assert!((sum / TICKS as f64).sqrt() / range(Axis::X) < 0.01);
}

#[test]
fn a_flat_channel_learns_r_zero_without_nan() {
    let f = Formulation::new(DmpParams::default()).unwrap();
    let (times, _) = demo(Axis::X, 200.0, 1.0);
    let flat = vec![0.25; times.len()];
    let model = learn(
        &f,
        &times,
        &[DemoChannel::new("foot", &flat)],
        PeriodSpec::SinglePeriod,
        &LearnOptions::default(),
    )
    .unwrap();
    let p = model.primitive("foot").unwrap();
    assert_eq!((p.goal, p.amplitude), (0.25, 0.0));
    assert!(p.weights.iter().all(|&w| w == 0.0));
    let mut run = Single::new(&f, &model, model.omega());
    run.dmp.set_amplitude_immediately(3.0).unwrap();
    for _ in 0..TICKS {
        assert_eq!(run.tick().y, 0.25);
    }
    // Estimation on flat data fails cleanly.
    assert!(matches!(
        estimate_period(&times, &[&flat], &PeriodSearch::default()),
        Err(DemoError::PeriodEstimationFailed { .. })
    ));
}

#[test]
fn bad_demonstrations_give_typed_errors_that_say_where() {
    let f = Formulation::new(DmpParams::default()).unwrap();
    let (times, values) = demo(Axis::Z, 200.0, 1.0);
    let opts = LearnOptions::default();
    let run = |t: &[f64], v: &[f64], p: PeriodSpec| {
        learn(&f, t, &[DemoChannel::new("z", v)], p, &opts).unwrap_err()
    };

    let mut v = values.clone();
    v[17] = f64::NAN;
    assert!(
        matches!(run(&times, &v, PeriodSpec::SinglePeriod), DemoError::NonFiniteValue { sample: 17, ref channel, .. } if channel == "z")
    );
    v[17] = f64::INFINITY;
    assert!(matches!(
        run(&times, &v, PeriodSpec::SinglePeriod),
        DemoError::NonFiniteValue { sample: 17, .. }
    ));

    let mut t = times.clone();
    t[40] = t[39];
    assert!(matches!(
        run(&t, &values, PeriodSpec::SinglePeriod),
        DemoError::NonIncreasingTime { sample: 40, .. }
    ));
    t[40] = f64::NAN;
    assert!(matches!(
        run(&t, &values, PeriodSpec::SinglePeriod),
        DemoError::NonFiniteTime { sample: 40, .. }
    ));

    // 40 samples in the period for N = 50.
    let few_t: Vec<f64> = (0..=40).map(|i| i as f64 * PERIOD / 40.0).collect();
    let few_v: Vec<f64> = few_t.iter().map(|&t| foot(Axis::Z, t)).collect();
    assert!(matches!(
        run(&few_t, &few_v, PeriodSpec::SinglePeriod),
        DemoError::TooFewSamples {
            needed: 50,
            found: 40,
            ..
        }
    ));

    assert!(matches!(
        run(&times, &values, PeriodSpec::Known(1.5)),
        DemoError::PeriodLongerThanData {
            last_sample: 280,
            ..
        }
    ));
    assert!(matches!(
        run(&times, &values, PeriodSpec::Known(-1.0)),
        DemoError::InvalidPeriod { .. }
    ));
    assert!(matches!(
        run(&times, &values, PeriodSpec::Known(f64::NAN)),
        DemoError::InvalidPeriod { .. }
    ));

    // Declared single period that does not close: cut off the last 10 %.
    let n = times.len() * 9 / 10;
    let x: Vec<f64> = times[..n].iter().map(|&t| foot(Axis::X, t)).collect();
    assert!(
        matches!(learn(&f, &times[..n], &[DemoChannel::new("x", &x)], PeriodSpec::SinglePeriod, &opts).unwrap_err(),
        DemoError::EndsDoNotMeet { last_sample, ref channel, .. } if last_sample == n - 1 && channel == "x")
    );
    // A gap within the tolerance (1 % of range) is accepted.
    let mut closed = values.clone();
    *closed.last_mut().unwrap() += 0.005 * range(Axis::Z);
    assert!(learn(
        &f,
        &times,
        &[DemoChannel::new("z", &closed)],
        PeriodSpec::SinglePeriod,
        &opts
    )
    .is_ok());

    // One closed period, estimated: the record's duration, the same model as declared.
    let z = [DemoChannel::new("z", &values)];
    assert_eq!(
        learn(&f, &times, &z, PeriodSpec::Estimate, &opts).unwrap(),
        learn(&f, &times, &z, PeriodSpec::SinglePeriod, &opts).unwrap()
    );
    // 90 % of a period: nothing to estimate a period from.
    assert!(matches!(
        learn(
            &f,
            &times[..n],
            &[DemoChannel::new("x", &x)],
            PeriodSpec::Estimate,
            &opts
        )
        .unwrap_err(),
        DemoError::PeriodEstimationFailed { .. }
    ));

    assert!(matches!(
        run(&times, &values[1..], PeriodSpec::SinglePeriod),
        DemoError::LengthMismatch { .. }
    ));
    assert_eq!(
        learn(&f, &times, &[], PeriodSpec::SinglePeriod, &opts).unwrap_err(),
        DemoError::NoChannels
    );
    let twice = [
        DemoChannel::new("z", &values),
        DemoChannel::new("z", &values),
    ];
    assert!(matches!(
        learn(&f, &times, &twice, PeriodSpec::SinglePeriod, &opts),
        Err(DemoError::DuplicateChannel { .. })
    ));
    // Empty and one-sample records are errors, not panics.
    for len in [0, 1] {
        assert!(matches!(
            run(&times[..len], &values[..len], PeriodSpec::SinglePeriod),
            DemoError::TooFewSamples { needed: 50, .. }
        ));
        assert!(matches!(
            estimate_period(&times[..len], &[&values[..len]], &PeriodSearch::default()),
            Err(DemoError::PeriodEstimationFailed { .. })
        ));
    }
    let bad_opts = LearnOptions {
        regularisation: -1.0,
        ..opts
    };
    assert!(matches!(
        learn(
            &f,
            &times,
            &[DemoChannel::new("z", &values)],
            PeriodSpec::SinglePeriod,
            &bad_opts
        ),
        Err(DemoError::InvalidOption {
            name: "regularisation",
            ..
        })
    ));
    let offset = DemoChannel {
        phase_offset: f64::NAN,
        ..DemoChannel::new("z", &values)
    };
    assert!(matches!(
        learn(&f, &times, &[offset], PeriodSpec::SinglePeriod, &opts),
        Err(DemoError::NonFinitePhaseOffset { .. })
    ));
    // Messages name the place.
    let msg = run(&t, &values, PeriodSpec::SinglePeriod).to_string();
    assert!(msg.contains("sample 40"), "{msg}");
}

#[test]
fn the_biped_tick_and_settle_are_consistent_with_single_dmps() {
    // A skipped tick (one 2 ms step) lands where two 1 ms steps land, up to
    // the forcing interpolation error, and stays on the pattern.
    let (f, model) = learn_axis(Axis::X, DmpParams::default());
    let mut a = Single::new(&f, &model, model.omega());
    let mut b = Single::new(&f, &model, model.omega());
    for _ in 0..100 {
        a.tick();
        b.tick();
    }
    a.tick();
    a.tick();
    let step = b.osc.advance(2.0 * DT).unwrap();
    b.basis.evaluate(step.phase(), &mut b.act).unwrap();
    let long = b.dmp.step(&step, &b.act).unwrap();
    let r = range(Axis::X);
    // Linear interpolation of the forcing over 2 ms: the error in y is
    // ~σ³·|f''|/(12·k) ≪ 1e-6·range.
    assert!(
        (a.dmp.output().y - long.y).abs() < 1e-6 * r,
        "{} vs {}",
        a.dmp.output().y,
        long.y
    );
    assert!((a.osc.phase() - b.osc.phase()).abs() < 1e-12);
}

/// Measurements quoted in the module docs; run with
/// `cargo test --release -p dmpwalk-core --lib dmp::tests::measure -- --ignored --nocapture`.
mod measure {
    use super::*;

    /// Replays a learned primitive with another scheme; returns RMSE/range.
    fn replay_with(
        axis: Axis,
        f: &Formulation,
        p: &LearnedPrimitive,
        omega: f64,
        scheme: &str,
        dt: f64,
    ) -> f64 {
        let basis = f.basis();
        let mut act = BasisActivation::new();
        let mut forcing = |phase: f64| {
            basis.evaluate(phase, &mut act).unwrap();
            p.amplitude * act.forcing(&p.weights).unwrap()
        };
        let (a, b) = (f.params().alpha_z, f.params().beta_z);
        let g = p.goal;
        let deriv = |y: f64, z: f64, fv: f64| (omega * z, omega * (a * (b * (g - y) - z) + fv));
        let (mut y, mut z) = (g, 0.0);
        let ticks = (PERIOD / dt).round() as usize;
        let mut sum = 0.0;
        for k in 0..4 * ticks {
            let phase = omega * k as f64 * dt;
            match scheme {
                "euler" => {
                    // Semi-implicit (symplectic) Euler, forcing at the start.
                    z += dt * omega * (a * (b * (g - y) - z) + forcing(phase));
                    y += dt * omega * z;
                }
                _ => {
                    let (f0, fm, f1) = (
                        forcing(phase),
                        forcing(phase + 0.5 * omega * dt),
                        forcing(phase + omega * dt),
                    );
                    let k1 = deriv(y, z, f0);
                    let k2 = deriv(y + 0.5 * dt * k1.0, z + 0.5 * dt * k1.1, fm);
                    let k3 = deriv(y + 0.5 * dt * k2.0, z + 0.5 * dt * k2.1, fm);
                    let k4 = deriv(y + dt * k3.0, z + dt * k3.1, f1);
                    y += dt / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                    z += dt / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
                }
            }
            if k >= 3 * ticks {
                let e = y - foot(axis, (k + 1) as f64 * dt);
                sum += e * e;
            }
        }
        (sum / ticks as f64).sqrt() / range(axis)
    }

    fn replay_exact(axis: Axis, f: &Formulation, model: &LearnedModel, dt: f64) -> f64 {
        let mut osc = GaitOscillator::new(f, model.omega(), 0.0).unwrap();
        let mut dmp = model.dmp(f, "foot").unwrap().unwrap();
        dmp.settle_on_limit_cycle(&osc, Leg::Left, f.basis(), dt)
            .unwrap();
        let mut act = BasisActivation::new();
        let ticks = (PERIOD / dt).round() as usize;
        let sum: f64 = (1..=ticks)
            .map(|k| {
                let step = osc.advance(dt).unwrap();
                f.basis().evaluate(step.phase(), &mut act).unwrap();
                (dmp.step(&step, &act).unwrap().y - foot(axis, k as f64 * dt)).powi(2)
            })
            .sum();
        (sum / ticks as f64).sqrt() / range(axis)
    }

    #[test]
    #[ignore]
    fn integration_schemes() {
        println!("RMSE/range at dt, N = 50, by scheme (x, y, z)");
        for dt in [0.001, 0.002, 0.005] {
            for scheme in ["exact", "rk4", "euler"] {
                let row: Vec<String> = Axis::ALL
                    .iter()
                    .map(|&axis| {
                        let (f, model) = learn_axis(axis, DmpParams::default());
                        let p = model.primitive("foot").unwrap();
                        let e = if scheme == "exact" {
                            replay_exact(axis, &f, &model, dt)
                        } else {
                            replay_with(axis, &f, p, model.omega(), scheme, dt)
                        };
                        format!("{e:.2e}")
                    })
                    .collect();
                println!("dt={dt} {scheme:>6}: {}", row.join("  "));
            }
        }
    }

    /// Locally weighted regression weights, w_i = Σψ_i f̂ / Σψ_i, for comparison.
    fn lwr_model(axis: Axis, params: DmpParams) -> (Formulation, LearnedModel) {
        let (f, model) = learn_axis(axis, params);
        let p = model.primitive("foot").unwrap();
        let m = 4096;
        let omega = model.omega();
        let (a, b) = (params.alpha_z, params.beta_z);
        let h = PERIOD / m as f64;
        let y = |t: f64| foot(axis, t);
        let mut num = vec![0.0; params.basis_count];
        let mut den = vec![0.0; params.basis_count];
        for j in 0..m {
            let t = j as f64 * h;
            let yd = (y(t + h) - y(t - h)) / (2.0 * h);
            let ydd = (y(t + h) - 2.0 * y(t) + y(t - h)) / (h * h);
            let ft = (ydd / (omega * omega) - a * (b * (p.goal - y(t)) - yd / omega)) / p.amplitude;
            for i in 0..params.basis_count {
                let psi =
                    (params.basis_width * ((omega * t - f.basis().centre(i)).cos() - 1.0)).exp();
                num[i] += psi * ft;
                den[i] += psi;
            }
        }
        let w = num.iter().zip(&den).map(|(n, d)| n / d).collect();
        let prim = LearnedPrimitive {
            weights: w,
            ..p.clone()
        };
        let lwr = LearnedModel::new(params, PERIOD, Provenance::default(), vec![prim]).unwrap();
        (f, lwr)
    }

    #[test]
    #[ignore]
    fn rmse_versus_n() {
        println!("N   h      window  LS x      LS y      LS z      LWR x     LWR y     LWR z");
        for n in [10, 15, 20, 30, 50, 80, 120] {
            let params = DmpParams::with_basis_count(n);
            let f = Formulation::new(params).unwrap();
            let ls: Vec<String> = Axis::ALL
                .iter()
                .map(|&a| format!("{:.2e}", replay_rmse(a, params) / range(a)))
                .collect();
            let lwr: Vec<String> = Axis::ALL
                .iter()
                .map(|&a| {
                    let (f, m) = lwr_model(a, params);
                    format!("{:.2e}", replay_exact(a, &f, &m, DT))
                })
                .collect();
            println!(
                "{n:<3} {:<6} {:<7} {}  {}",
                params.basis_width,
                f.basis().window_len(),
                ls.join("  "),
                lwr.join("  ")
            );
        }
        println!("width factor h/N at N = 50 (LS x, y, z):");
        for factor in [1.0, 1.5, 2.5, 4.0] {
            let params = DmpParams {
                basis_width: factor * 50.0,
                ..DmpParams::default()
            };
            let row: Vec<String> = Axis::ALL
                .iter()
                .map(|&a| format!("{:.2e}", replay_rmse(a, params) / range(a)))
                .collect();
            println!("h = {factor}N: {}", row.join("  "));
        }
    }

    #[test]
    #[ignore]
    fn regularisation() {
        for reg in [0.0, 1e-12, 1e-9, 1e-6, 1e-3] {
            let row: Vec<String> = Axis::ALL
                .iter()
                .map(|&axis| {
                    let f = Formulation::new(DmpParams::default()).unwrap();
                    let (times, values) = demo(axis, 200.0, 1.0);
                    let opts = LearnOptions {
                        regularisation: reg,
                        ..LearnOptions::default()
                    };
                    match learn(
                        &f,
                        &times,
                        &[DemoChannel::new("foot", &values)],
                        PeriodSpec::SinglePeriod,
                        &opts,
                    ) {
                        Ok(model) => {
                            let max_w = model.primitives()[0]
                                .weights
                                .iter()
                                .fold(0.0f64, |m, w| m.max(w.abs()));
                            format!(
                                "{:.2e} (max|w| {max_w:.1})",
                                replay_exact(axis, &f, &model, DT)
                            )
                        }
                        Err(e) => format!("{e}"),
                    }
                })
                .collect();
            println!("reg {reg:e}: {}", row.join("  "));
        }
    }
}

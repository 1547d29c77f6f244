//! Learning a gait from recordings as people make them (issue 14): several cycles, partial
//! cycles, low rates, noise and drift; the period is found from the record.

use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use super::demo_csv::Demonstration;
use super::learned::{learn_gait_detailed, learn_gait_set, LearnedGait, SetMember, ROLLOUT_DT};
use super::pattern::{Feet, GaitParameters, ReferencePattern};
use super::task::TaskRequest;
use crate::dmp::period::tests::{random_records, wilson, RecordSpace, Signal};
use crate::dmp::{DmpParams, PeriodSource, PeriodSpec, Provenance, RecordKind};

/// Per foot, the RMS 3-D distance between `roll` over one of its periods (`roll_period`, from
/// t = 0) and the clean `pattern` over one of its own, at the same phase points.
fn rmse_against(pattern: &ReferencePattern, roll: &Demonstration, roll_period: f64) -> [f64; 2] {
    let samples = 1000;
    let mut sum = [0.0; 2];
    let time = roll.time();
    let feet = roll.feet();
    for k in 0..samples {
        let u = k as f64 / samples as f64;
        let want = pattern.feet_at(u * pattern.cycle_period());
        let t = u * roll_period;
        let i = time.partition_point(|&x| x <= t).clamp(1, time.len() - 1) - 1;
        let a = (t - time[i]) / (time[i + 1] - time[i]);
        for (leg, s) in sum.iter_mut().enumerate() {
            let (p, q, w) = if leg == 0 {
                (feet[i].left, feet[i + 1].left, want.left)
            } else {
                (feet[i].right, feet[i + 1].right, want.right)
            };
            *s += (0..3)
                .map(|c| (p[c] + a * (q[c] - p[c]) - w[c]).powi(2))
                .sum::<f64>();
        }
    }
    sum.map(|s| (s / samples as f64).sqrt())
}

/// Learns `demo` with the period found from it and rolls the model out at its own task
/// variables.
fn learn_and_replay(demo: &Demonstration) -> (LearnedGait, f64, Demonstration, PeriodSource) {
    let (learned, span) = learn_gait_detailed(
        demo,
        &DmpParams::default(),
        PeriodSpec::Estimate,
        Provenance::default(),
    )
    .unwrap();
    let period = learned.period();
    let model = LearnedGait::new(learned, 0.0).unwrap();
    let roll = model
        .rollout(&TaskRequest::of(model.base()), 1, ROLLOUT_DT)
        .unwrap();
    (model, period, roll, span.source)
}

#[test]
fn three_closed_cycles_learn_one_cycle_of_the_walk() {
    // `dmpwalk demo --step-length 0.2 --speed 0.3 --periods 3`: 0.667 s steps, 1.333 s cycles.
    let params = GaitParameters::PROTOTYPE.with_forward_speed(0.3).unwrap();
    let pattern = ReferencePattern::new(params).unwrap();
    let demo = pattern.sample(1000.0, 3).unwrap();
    let (model, period, roll, source) = learn_and_replay(&demo);
    match source {
        PeriodSource::Estimated(e) => {
            assert_eq!(e.kind, RecordKind::SeveralCycles);
            assert_eq!(e.whole_cycles, 3);
        }
        other => panic!("{other:?}"),
    }
    assert!((period - 4.0 / 3.0).abs() < 1e-6, "period {period}");
    assert!(
        (model.base().step_length - 0.2).abs() < 1e-4,
        "{:?}",
        model.base()
    );
    assert!((model.base().speed - 0.3).abs() < 1e-4);
    let e = rmse_against(&pattern, &roll, period);
    assert!(e[0] < 1e-4 && e[1] < 1e-4, "{e:?}");
}

#[test]
fn a_noisy_partial_record_at_100_hz_reproduces_the_clean_pattern() {
    // 2.6 cycles at 100 Hz, 1 mm of white noise on every coordinate.
    let pattern = ReferencePattern::new(GaitParameters::PROTOTYPE).unwrap();
    let mut rng = StdRng::seed_from_u64(26);
    let noise = Normal::new(0.0, 1e-3).unwrap();
    let duration = 2.6 * pattern.cycle_period();
    let time: Vec<f64> = (0..)
        .map(|i| i as f64 / 100.0)
        .take_while(|&t| t <= duration)
        .collect();
    let feet: Vec<Feet> = time
        .iter()
        .map(|&t| {
            let f = pattern.feet_at(t);
            let mut jitter = || noise.sample(&mut rng);
            Feet {
                left: f.left.map(|v| v + jitter()),
                right: f.right.map(|v| v + jitter()),
            }
        })
        .collect();
    let demo = Demonstration::new(time, feet).unwrap();
    let (_, period, roll, source) = learn_and_replay(&demo);
    let PeriodSource::Estimated(e) = source else {
        panic!("{source:?}")
    };
    assert_eq!(e.whole_cycles, 2);
    assert!((e.cycles - 2.6).abs() < 0.01, "{e:?}");
    let err = rmse_against(&pattern, &roll, period);
    println!(
        "2.6 cycles at 100 Hz, 1 mm noise: period {period:.5} s (true {:.5} s), RMSE against the \
         clean pattern {:.3} mm (left), {:.3} mm (right)",
        pattern.cycle_period(),
        1e3 * err[0],
        1e3 * err[1]
    );
    // Issue 14: within 1 mm of the clean pattern.
    assert!(err[0] < 1e-3 && err[1] < 1e-3, "{err:?}");
}

#[test]
fn random_recordings_reproduce_their_walk_within_a_millimetre() {
    // Walks at random task variables, 2 to 5 cycles (any fraction), 100 Hz to 1 kHz, half with
    // uneven sample times, white noise up to 1 mm, linear drift up to 5 mm over the record.
    let space = RecordSpace {
        one_cycle: 0.0,
        cycles: [2.0, 5.0],
        noise: 0.001,
        drift: 0.005,
        slow_drift: false,
        walks_only: true,
        ..RecordSpace::DEFAULT
    };
    let records = random_records(1414, 60, &space);
    let mut worst: Vec<f64> = Vec::new();
    let mut failures = Vec::new();
    for (i, r) in records.iter().enumerate() {
        let Signal::Walk(pattern) = &r.signal else {
            unreachable!("walks only")
        };
        // The record starts at a random phase of the walk: the clean pattern from the same
        // instant is what the model must reproduce.
        let start = r.times[0];
        let shifted = |t: f64| pattern.feet_at(t + start);
        let feet: Vec<Feet> = (0..r.times.len())
            .map(|k| Feet {
                left: [r.channels[0][k], r.channels[1][k], r.channels[2][k]],
                right: [r.channels[3][k], r.channels[4][k], r.channels[5][k]],
            })
            .collect();
        let demo = Demonstration::new(r.times.clone(), feet).unwrap();
        let (_, period, roll, _) = learn_and_replay(&demo);
        let mut sum = [0.0; 2];
        let samples = 1000;
        for k in 0..samples {
            let u = k as f64 / samples as f64;
            let want = shifted(u * pattern.cycle_period());
            let j = ((u * period / ROLLOUT_DT).round() as usize).min(roll.len() - 1);
            let got = roll.feet()[j];
            sum[0] += (0..3)
                .map(|c| (got.left[c] - want.left[c]).powi(2))
                .sum::<f64>();
            sum[1] += (0..3)
                .map(|c| (got.right[c] - want.right[c]).powi(2))
                .sum::<f64>();
        }
        let e = sum.map(|s| (s / samples as f64).sqrt());
        let w = e[0].max(e[1]);
        if w > 1e-3 {
            failures.push(format!(
                "#{i}: {w:.2e} m, {:.2} cycles, {:.0} Hz, uneven {}, noise {:.4}",
                r.cycles, r.rate, r.uneven, r.noise
            ));
        }
        worst.push(w);
    }
    worst.sort_by(f64::total_cmp);
    let ok = records.len() - failures.len();
    let (lo, hi) = wilson(ok, records.len());
    println!(
        "reproduction of random recordings: {ok}/{} within 1 mm (95 % Wilson {lo:.3}–{hi:.3}); \
         worse foot's RMSE median {:.2} mm, max {:.2} mm",
        records.len(),
        1e3 * worst[worst.len() / 2],
        1e3 * worst[worst.len() - 1]
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The walk at step length `s` and step period `t` (0.18 m wide, 4 cm clearance, no double
/// support, the pendulum at the hip height).
fn walk(s: f64, t: f64) -> ReferencePattern {
    ReferencePattern::new(
        GaitParameters::from_speed(s, s / t, 0.18, 0.56, 0.04, 0.0, 0.56).unwrap(),
    )
    .unwrap()
}

fn request(s: f64, t: f64) -> TaskRequest {
    TaskRequest {
        step_length: s,
        speed: s / t,
        clearance: 0.04,
        hip_height: 0.56,
        step_width: 0.18,
    }
}

/// One closed cycle of the walk at `(s, t)` at 500 Hz, from `start` (s) into its cycle.
fn record(s: f64, t: f64, start: f64) -> Demonstration {
    let p = walk(s, t);
    let n = (p.cycle_period() * 500.0).round() as usize;
    let time: Vec<f64> = (0..=n)
        .map(|i| start + i as f64 * p.cycle_period() / n as f64)
        .collect();
    let feet = time.iter().map(|&t| p.feet_at(t)).collect();
    Demonstration::new(time, feet).unwrap()
}

/// One demonstration's model of [`record`].
fn single(s: f64, t: f64) -> LearnedGait {
    let (learned, _) = learn_gait_detailed(
        &record(s, t, 0.0),
        &DmpParams::default(),
        PeriodSpec::Estimate,
        Provenance::default(),
    )
    .unwrap();
    LearnedGait::new(learned, 0.0).unwrap()
}

/// A model of the demonstrations at `(s, t)`; each starts at `start` (s) into its cycle.
fn multi(points: &[(f64, f64)], start: f64) -> LearnedGait {
    let demos: Vec<Demonstration> = points.iter().map(|&(s, t)| record(s, t, start)).collect();
    let members: Vec<SetMember<'_>> = demos
        .iter()
        .map(|d| SetMember {
            demo: d,
            period: PeriodSpec::Estimate,
            provenance: Provenance::default(),
        })
        .collect();
    let (set, _) =
        learn_gait_set(&members, &DmpParams::default(), Provenance::default(), 0.0).unwrap();
    LearnedGait::from_set(set, 0.0).unwrap()
}

fn error_at(model: &LearnedGait, s: f64, t: f64) -> f64 {
    let pattern = walk(s, t);
    let req = request(s, t);
    let roll = model.rollout(&req, 1, ROLLOUT_DT).unwrap();
    let e = rmse_against(&pattern, &roll, pattern.cycle_period());
    0.5 * (e[0] + e[1])
}

#[test]
fn several_demonstrations_reproduce_each_and_generalise_better_than_one() {
    // Three step periods at one step length (the Fig. 3 choice: the base gait and Chebyshev
    // nodes of ln T over the experiment's range), and a held-out point at another step length
    // and period.
    let points = [(0.2, 0.7), (0.2, 0.270), (0.2, 1.813)];
    let model = multi(&points, 0.0);
    for &(s, t) in &points {
        let e = error_at(&model, s, t);
        assert!(e < 1e-3, "demonstration ({s}, {t}): {e}");
    }
    let single = single(0.2, 0.7);
    let (s, t) = (0.3, 2.1);
    let (e_multi, e_single) = (error_at(&model, s, t), error_at(&single, s, t));
    println!(
        "held-out (0.3 m, 2.1 s steps): one demonstration {:.2} mm, three {:.2} mm",
        1e3 * e_single,
        1e3 * e_multi
    );
    assert!(e_multi < 0.25 * e_single, "{e_multi} vs {e_single}");
}

#[test]
fn demonstrations_starting_anywhere_in_the_cycle_are_aligned() {
    // The same three walks recorded from 0.3 s into the cycle: the same gait, within the
    // alignment's precision.
    let points = [(0.2, 0.7), (0.2, 0.45), (0.2, 1.1)];
    let a = multi(&points, 0.0);
    let b = multi(&points, 0.3);
    for &(s, t) in &[(0.25, 0.9), (0.15, 0.5)] {
        let (ea, eb) = (error_at(&a, s, t), error_at(&b, s, t));
        assert!(ea < 2e-3, "{ea}");
        // Phase 0 of `b` is the first demonstration's first sample, 0.3 s into its cycle: the
        // error is measured against the pattern from that instant.
        let pattern = walk(s, t);
        let req = request(s, t);
        let roll = b.rollout(&req, 1, ROLLOUT_DT).unwrap();
        let shift = 0.3 / 1.4 * pattern.cycle_period();
        let mut sum = 0.0;
        let samples = 1000;
        for k in 0..samples {
            let u = k as f64 / samples as f64;
            let want = pattern.feet_at(shift + u * pattern.cycle_period());
            let j =
                ((u * pattern.cycle_period() / ROLLOUT_DT).round() as usize).min(roll.len() - 1);
            let got = roll.feet()[j];
            sum += (0..3)
                .map(|c| (got.left[c] - want.left[c]).powi(2))
                .sum::<f64>();
        }
        let eb_shifted = (sum / samples as f64).sqrt();
        assert!(eb_shifted < 2e-3, "{eb_shifted} (unshifted {eb})");
    }
}

#[test]
fn one_demonstration_is_todays_model() {
    // The same record learned alone and as the first of a set: the same model, bit for bit,
    // and at its own task variables the set's gait is that model's.
    let alone = single(0.2, 0.7);
    let model = multi(&[(0.2, 0.7), (0.2, 1.0)], 0.0);
    assert_eq!(
        &model.shape().unwrap().set().demonstrations()[0],
        alone.learned()
    );
    let req = TaskRequest::of(alone.base());
    let (a, b) = (
        alone.rollout(&req, 1, ROLLOUT_DT).unwrap(),
        model.rollout(&req, 1, ROLLOUT_DT).unwrap(),
    );
    let worst = a
        .feet()
        .iter()
        .zip(b.feet())
        .flat_map(|(p, q)| (0..3).map(move |c| (p.left[c] - q.left[c]).abs()))
        .fold(0.0, f64::max);
    // The same up to the rounding of the regression's arithmetic.
    assert!(worst < 1e-9, "{worst}");
}

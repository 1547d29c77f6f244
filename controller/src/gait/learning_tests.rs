//! Learning a gait from recordings as people make them (issue 14): several cycles, partial
//! cycles, low rates, noise and drift; the period is found from the record.

use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use super::demo_csv::Demonstration;
use super::model::{learn_gait_detailed, GaitModel, ROLLOUT_DT};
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
fn learn_and_replay(demo: &Demonstration) -> (GaitModel, f64, Demonstration, PeriodSource) {
    let (learned, span) = learn_gait_detailed(
        demo,
        &DmpParams::default(),
        PeriodSpec::Estimate,
        Provenance::default(),
    )
    .unwrap();
    let period = learned.period();
    let model = GaitModel::new(learned, 0.0).unwrap();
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

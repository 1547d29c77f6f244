//! The period estimator on seeded random records and on the edge cases it must refuse.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use super::*;
use crate::gait::pattern::{GaitParameters, ReferencePattern};

/// A gait-like walk: the project's reference pattern (both feet, hip frame) at random task
/// variables, or, for generality, a random smooth periodic signal (a few harmonics).
#[derive(Debug, Clone)]
pub(crate) enum Signal {
    Walk(Box<ReferencePattern>),
    Harmonics { period: f64, terms: Vec<[f64; 3]> },
}

impl Signal {
    pub(crate) fn period(&self) -> f64 {
        match self {
            Signal::Walk(p) => p.cycle_period(),
            Signal::Harmonics { period, .. } => *period,
        }
    }

    /// The six coordinates at `t`.
    pub(crate) fn at(&self, t: f64) -> [f64; 6] {
        match self {
            Signal::Walk(p) => {
                let f = p.feet_at(t);
                [
                    f.left[0], f.left[1], f.left[2], f.right[0], f.right[1], f.right[2],
                ]
            }
            Signal::Harmonics { period, terms } => {
                let mut out = [0.0; 6];
                for (c, o) in out.iter_mut().enumerate() {
                    for (h, [a, phase, _]) in terms.iter().enumerate() {
                        let shift = c as f64 * 0.7;
                        *o += a
                            * ((h + 1) as f64 * std::f64::consts::TAU * t / period + phase + shift)
                                .sin();
                    }
                }
                out
            }
        }
    }
}

/// A random record: what it was made from and its samples.
#[derive(Debug, Clone)]
pub(crate) struct Record {
    pub(crate) signal: Signal,
    pub(crate) cycles: f64,
    pub(crate) closed_one: bool,
    pub(crate) rate: f64,
    pub(crate) uneven: bool,
    pub(crate) noise: f64,
    pub(crate) times: Vec<f64>,
    pub(crate) channels: Vec<Vec<f64>>,
    /// The same samples without noise or drift.
    pub(crate) clean: Vec<Vec<f64>>,
}

/// The distribution of the random records (see [`random_records`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RecordSpace {
    /// Probability of one closed cycle (else `cycles` drawn uniformly).
    pub(crate) one_cycle: f64,
    pub(crate) cycles: [f64; 2],
    pub(crate) rate_hz: [f64; 2],
    /// Largest noise standard deviation (m).
    pub(crate) noise: f64,
    /// Largest drift over the record (m), per channel: linear, plus a slow sine when
    /// `slow_drift`.
    pub(crate) drift: f64,
    pub(crate) slow_drift: bool,
    /// Only walks (no random harmonics).
    pub(crate) walks_only: bool,
}

impl RecordSpace {
    pub(crate) const DEFAULT: Self = Self {
        one_cycle: 0.2,
        cycles: [1.3, 6.0],
        rate_hz: [100.0, 1000.0],
        noise: 0.002,
        drift: 0.005,
        slow_drift: true,
        walks_only: false,
    };
}

pub(crate) fn random_walk(rng: &mut StdRng) -> ReferencePattern {
    let step_length = rng.random_range(0.08..0.32);
    let step_period = rng.random_range(0.35..1.2);
    let p = GaitParameters {
        step_length,
        step_width: rng.random_range(0.14..0.22),
        hip_height: rng.random_range(0.52..0.60),
        clearance: rng.random_range(0.02..0.07),
        step_period,
        double_support_fraction: if rng.random_bool(0.5) {
            0.0
        } else {
            rng.random_range(0.0..0.3)
        },
        com_height: 0.6,
    };
    ReferencePattern::new(p).expect("parameters inside the allowed ranges")
}

/// One random record of `space`.
pub(crate) fn random_record(rng: &mut StdRng, space: &RecordSpace) -> Record {
    let signal = if space.walks_only || rng.random_bool(0.75) {
        Signal::Walk(Box::new(random_walk(rng)))
    } else {
        let period = rng.random_range(0.5..3.0);
        let count = rng.random_range(1..6);
        let terms = (0..count)
            .map(|h| {
                [
                    rng.random_range(0.01..0.1) / (h + 1) as f64,
                    rng.random_range(0.0..std::f64::consts::TAU),
                    0.0,
                ]
            })
            .collect();
        Signal::Harmonics { period, terms }
    };
    let period = signal.period();
    let closed_one = rng.random_bool(space.one_cycle);
    let cycles = if closed_one {
        1.0
    } else {
        rng.random_range(space.cycles[0]..space.cycles[1])
    };
    let rate = (rng.random_range(space.rate_hz[0].ln()..space.rate_hz[1].ln())).exp();
    let uneven = !closed_one && rng.random_bool(0.5);
    let start = rng.random_range(0.0..period);
    let duration = cycles * period;
    let n = (duration * rate).floor() as usize;
    let dt = duration / n as f64;
    let times: Vec<f64> = (0..=n)
        .map(|i| {
            // Jitter of up to ±30 % of the interval, never at the ends.
            let jitter = if uneven && i > 0 && i < n {
                rng.random_range(-0.3..0.3)
            } else {
                0.0
            };
            start + (i as f64 + jitter) * dt
        })
        .collect();
    let noise = space.noise * rng.random::<f64>();
    let gauss = Normal::new(0.0, noise.max(1e-300)).expect("finite σ");
    // A one-cycle record must still close: its drift is held within the closure tolerance
    // (half of it), which is what makes it recognisable as one cycle.
    let drift_scale = if closed_one { 0.0 } else { space.drift };
    let drifts: Vec<[f64; 3]> = (0..6)
        .map(|_| {
            [
                rng.random_range(-1.0..1.0) * drift_scale / duration,
                rng.random_range(-0.5..0.5) * drift_scale * f64::from(u8::from(space.slow_drift)),
                rng.random_range(5.0..20.0) * period,
            ]
        })
        .collect();
    let mut clean: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(n + 1)).collect();
    let mut channels: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(n + 1)).collect();
    for &t in &times {
        let y = signal.at(t);
        for c in 0..6 {
            let [rate, amp, slow] = drifts[c];
            let s = t - start;
            let d = rate * s + amp * (std::f64::consts::TAU * s / slow).sin();
            clean[c].push(y[c]);
            let e = if noise > 0.0 { gauss.sample(rng) } else { 0.0 };
            channels[c].push(y[c] + d + e);
        }
    }
    Record {
        signal,
        cycles,
        closed_one,
        rate,
        uneven,
        noise,
        times,
        channels,
        clean,
    }
}

/// Seeded random records: `count` of `space`.
pub(crate) fn random_records(seed: u64, count: usize, space: &RecordSpace) -> Vec<Record> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..count).map(|_| random_record(&mut rng, space)).collect()
}

/// The 95 % Wilson score interval of `k` successes in `n`.
pub(crate) fn wilson(k: usize, n: usize) -> (f64, f64) {
    let z: f64 = 1.96;
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z / (1.0 + z * z / n) * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    (centre - half, centre + half)
}

/// Period error allowed without noise: 3e-4 of the period. Learning from a record whose period
/// is off by ε shifts the learned cycle's end by ε·T, about |ẏ|·ε·T ≈ 0.6 m/s · 3e-4 · 1.4 s =
/// 0.25 mm for the fastest foot, a quarter of the 1 mm reproduction target.
const PERIOD_TOLERANCE: f64 = 3e-4;

/// What learning needs: 1e-3 of the period moves the fastest foot (0.6 m/s) by 0.8 mm at the
/// learned cycle's end, within the 1 mm reproduction target.
const LEARNING_TOLERANCE: f64 = 1e-3;

/// With noise, no estimator does better than the noise allows: a shift between two copies of
/// a signal with slope ẏ, each with noise σ, is known to σ√2/(ẏ_rms√m) from m pairs. A record
/// passes within four such standard errors (for one lag, the least precise multiple) or
/// [`LEARNING_TOLERANCE`], whichever is larger.
fn allowed_error(r: &Record) -> f64 {
    let n = r.times.len();
    let mut slope2 = 0.0;
    for c in &r.clean {
        for i in 1..n {
            slope2 += ((c[i] - c[i - 1]) / (r.times[i] - r.times[i - 1])).powi(2);
        }
    }
    let slope = (slope2 / (6 * (n - 1)) as f64).sqrt();
    let cycles = r.cycles.max(1.0);
    let pairs = 6.0 * n as f64 * (cycles - 1.0).max(0.1) / cycles;
    let standard = r.noise * 2f64.sqrt() / (slope * pairs.sqrt());
    (LEARNING_TOLERANCE * r.signal.period()).max(4.0 * standard)
}

#[test]
fn random_records_give_their_period() {
    let space = RecordSpace::DEFAULT;
    let records = random_records(14, 300, &space);
    let search = PeriodSearch::default();
    let mut errors = Vec::new();
    let mut failures = Vec::new();
    for (i, r) in records.iter().enumerate() {
        let refs: Vec<&[f64]> = r.channels.iter().map(|c| c.as_slice()).collect();
        let truth = r.signal.period();
        match estimate_period(&r.times, &refs, &search) {
            Ok(e) => {
                let err = (e.period - truth).abs() / truth;
                let allowed = allowed_error(r) / truth;
                let want_kind = if r.closed_one {
                    RecordKind::OneClosedCycle
                } else {
                    RecordKind::SeveralCycles
                };
                let want_whole = if r.closed_one {
                    1
                } else {
                    r.cycles.floor() as usize
                };
                if err > allowed || e.kind != want_kind || e.whole_cycles != want_whole {
                    failures.push(format!(
                        "#{i}: {e:?} for period {truth}, {} cycles, {:.0} Hz, uneven {}, \
                         noise {:.4}",
                        r.cycles, r.rate, r.uneven, r.noise
                    ));
                }
                errors.push(err);
            }
            Err(e) => failures.push(format!(
                "#{i}: {e} for period {truth}, {} cycles, {:.0} Hz, uneven {}, noise {:.4}",
                r.cycles, r.rate, r.uneven, r.noise
            )),
        }
    }
    errors.sort_by(f64::total_cmp);
    let ok = records.len() - failures.len();
    let (lo, hi) = wilson(ok, records.len());
    let pick = |q: f64| errors[((errors.len() - 1) as f64 * q) as usize];
    let tight = errors.iter().filter(|&&e| e <= PERIOD_TOLERANCE).count();
    println!(
        "period estimation: {ok}/{} records found with the right cycle count and the period \
         within the noise's limit (95 % Wilson {lo:.3}–{hi:.3}); {tight} within \
         {PERIOD_TOLERANCE:e} of the period; relative error median {:.1e}, p95 {:.1e}, \
         max {:.1e}",
        records.len(),
        pick(0.5),
        pick(0.95),
        errors.last().copied().unwrap_or(f64::NAN)
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn one_closed_cycle_is_the_duration_exactly() {
    let pattern = ReferencePattern::new(GaitParameters::PROTOTYPE).unwrap();
    let demo = pattern.sample(1000.0, 1).unwrap();
    let columns: Vec<Vec<f64>> = crate::gait::FootCoordinate::ALL
        .iter()
        .map(|&c| demo.coordinate(c).collect())
        .collect();
    let refs: Vec<&[f64]> = columns.iter().map(|c| c.as_slice()).collect();
    let e = estimate_period(demo.time(), &refs, &PeriodSearch::default()).unwrap();
    assert_eq!(e.kind, RecordKind::OneClosedCycle);
    assert_eq!(e.period, demo.duration());
    assert_eq!((e.whole_cycles, e.span_end), (1, demo.len()));
    // Without its closing sample the cycle is open and the gap is one interval.
    let n = demo.len() - 1;
    let open: Vec<&[f64]> = columns.iter().map(|c| &c[..n]).collect();
    let e = estimate_period(&demo.time()[..n], &open, &PeriodSearch::default()).unwrap();
    assert_eq!(e.kind, RecordKind::OneOpenCycle);
    assert!((e.period - demo.duration()).abs() < 1e-5, "{e:?}");
}

#[test]
fn whole_cycles_of_a_closed_record_are_all_counted() {
    let pattern = ReferencePattern::new(GaitParameters::PROTOTYPE).unwrap();
    for cycles in 2..=4 {
        let demo = pattern.sample(250.0, cycles).unwrap();
        let columns: Vec<Vec<f64>> = crate::gait::FootCoordinate::ALL
            .iter()
            .map(|&c| demo.coordinate(c).collect())
            .collect();
        let refs: Vec<&[f64]> = columns.iter().map(|c| c.as_slice()).collect();
        let e = estimate_period(demo.time(), &refs, &PeriodSearch::default()).unwrap();
        assert_eq!(e.kind, RecordKind::SeveralCycles);
        assert_eq!(e.whole_cycles, cycles as usize, "{e:?}");
        assert_eq!(e.span_end, demo.len());
        assert!((e.period - pattern.cycle_period()).abs() < 1e-6, "{e:?}");
        assert!((e.cycles - cycles as f64).abs() < 1e-5);
        // Missing its last sample, the record still holds that many whole cycles.
        let n = demo.len() - 1;
        let open: Vec<&[f64]> = columns.iter().map(|c| &c[..n]).collect();
        let e = estimate_period(&demo.time()[..n], &open, &PeriodSearch::default()).unwrap();
        assert_eq!(e.whole_cycles, cycles as usize, "{e:?}");
    }
}

#[test]
fn records_without_a_period_are_refused() {
    let search = PeriodSearch::default();
    let times: Vec<f64> = (0..500).map(|i| i as f64 * 0.01).collect();
    // Flat, a ramp, a chirp, and 1.1 cycles (too little overlap, and the ends do not meet). (A
    // record whose ends happen to meet, such as half a sine, is taken for one cycle: only the
    // values at the ends say whether a single cycle closes.)
    let flat = vec![0.3; times.len()];
    let ramp: Vec<f64> = times.iter().map(|t| 0.1 * t).collect();
    let chirp: Vec<f64> = times.iter().map(|t| (t * t * 3.0).sin()).collect();
    let short: Vec<f64> = times
        .iter()
        .map(|t| (t * std::f64::consts::TAU / 4.5).sin())
        .collect();
    for (name, v) in [
        ("flat", &flat),
        ("ramp", &ramp),
        ("chirp", &chirp),
        ("1.1 cycles", &short),
    ] {
        let r = estimate_period(&times, &[v.as_slice()], &search);
        assert!(
            matches!(r, Err(DemoError::PeriodEstimationFailed { .. })),
            "{name}: {r:?}"
        );
    }
    assert!(matches!(
        estimate_period(&times[..10], &[&flat[..10]], &search),
        Err(DemoError::PeriodEstimationFailed { .. })
    ));
    let bad = PeriodSearch {
        max_mismatch: f64::NAN,
        ..search
    };
    assert!(matches!(
        estimate_period(&times, &[&short], &bad),
        Err(DemoError::InvalidOption { .. })
    ));
}

#[test]
fn wilson_interval_brackets_the_rate() {
    let (lo, hi) = wilson(300, 300);
    assert!(
        lo > 0.987 && lo < 0.988 && (hi - 1.0).abs() < 1e-12,
        "{lo} {hi}"
    );
    let (lo, hi) = wilson(50, 100);
    assert!((lo - 0.404).abs() < 1e-3 && (hi - 0.596).abs() < 1e-3);
}

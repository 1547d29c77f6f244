//! The fundamental period of a rhythmic demonstration, found from the signal itself
//! ([`estimate_period`]), whatever the record holds: one closed cycle, several whole cycles
//! (closed at both ends or not), a fraction of a cycle more or less, at any sample rate, with
//! uneven sample times, noise and slow drift.
//!
//! # Procedure
//! 1. **Check** the record (as [`super::learn`] does) and interpolate every channel by a
//!    natural cubic spline through its samples, so uneven sample times need no special case.
//! 2. **Lag search** on a uniform grid of L = min(n, 4096) points (the splines resampled): the
//!    pooled, normalised difference function of lag τ over all non-flat channels c (each
//!    centred on its mean),
//!
//!    D(τ) = Σ_c Σ_i (y_c(t_i + τ) − y_c(t_i))² / Σ_c Σ_i (y_c(t_i)² + y_c(t_i + τ)²),
//!
//!    over the overlap of the record with itself shifted by τ (at least
//!    [`PeriodSearch::min_overlap`] of τ). D is 1 − the correlation of the two windows: 0 for an
//!    exact repetition, about 1 for unrelated windows; noise adds a floor (2σ² over the
//!    energy) and a slow drift a little more, neither of which moves a dip. Pooling the
//!    channels by their energy lets the large coordinates lead and a near-flat noisy one count
//!    for little. The period is the first dip of D below [`PeriodSearch::max_mismatch`] after
//!    D has risen above [`RISEN`] (past the trivial dip at τ = 0): the *first* such dip, so
//!    that two or three periods, which repeat as well, are not taken for one; unless a dip at
//!    a multiple of it is four times deeper ([`OCTAVE_RATIO`]: a weak fundamental).
//! 3. **Sub-sample precision**: a parabola fitted by least squares to D around the dip
//!    (where D is within [`VERTEX_RISE`] of its minimum) gives its vertex to a fraction of a
//!    lag; the same at the dip near every multiple k·T that lies inside the search, and the
//!    longest one divided by k is the period, k times as precise. Working on lags of the
//!    uniform grid (both windows of a lag interpolated alike) keeps the noise from pulling the
//!    estimate towards or away from the sample times.
//! 4. **One cycle.** If no dip is found (a record of about one cycle has no lag with enough
//!    overlap), the record is one cycle when its ends meet: within
//!    [`PeriodSearch::closure_tolerance`] of each channel's range plus four times its noise
//!    (estimated from the samples' deviation from their neighbours' interpolation), the period
//!    is the record's duration ([`RecordKind::OneClosedCycle`]); or when they meet after
//!    continuing the end by its slope for at most [`MAX_OPEN_GAP`] sample intervals (the last
//!    sample just short of closing the cycle: [`RecordKind::OneOpenCycle`]).
//! 5. **Whole cycles**: k = ⌊duration/T⌋, counting a cycle that lacks less than one sample
//!    interval as whole (its missing sample is the first of the next cycle). The estimate says
//!    how many cycles the record holds and which span [t₀, t₀ + kT] they cover.
//!
//! Measured over seeded random records (`dmp::period::tests::random_records`, see its doc for
//! the distribution): every record found, period error at most a few 1e-4 of the period.

use super::learn::{check_demonstration, min_max, DemoChannel, DemoError};
use super::spline::NaturalSpline;

/// Most grid points of the coarse search: the cost is O(L²) per channel (4096: ~50 ms for six
/// channels), and the refinement on the original samples restores any resolution lost.
const MAX_GRID: usize = 4096;

/// D must first rise above this (the windows decorrelated) before a dip counts: the dip at
/// τ = 0 is trivial. Any zero-mean periodic signal's D averages about 1 over a period, so it
/// always rises this high before its period.
pub const RISEN: f64 = 0.5;

/// An end continued by its slope may close a cycle after at most this many sample intervals,
/// and a last cycle lacking at most this much still counts as whole: a record whose last sample
/// is the one just before the cycle's closing sample (1 interval, with room for uneven ones).
pub const MAX_OPEN_GAP: f64 = 1.5;

/// Noise allowance of the one-cycle closure, in standard deviations of each end's noise.
const CLOSURE_NOISE_SIGMAS: f64 = 4.0;

/// Points of each refinement stage's parabola fit ([`parabola_minimum`]).
const FIT_POINTS: usize = 41;

/// The final search for the lowest J spans this fraction of the last parabola's bracket
/// either way.
const POLISH_FRACTION: f64 = 8.0;

/// Golden-section iterations of that search: each shrinks the bracket by 0.618, so 40 reach
/// 4e-9 of it.
const GOLDEN_ITERATIONS: usize = 40;

/// The refinement's grid has this many points per sample interval (see [`refine`]).
const DENSE_PER_INTERVAL: f64 = 4.0;

/// ... but at most this many over the record (a long 1 kHz record: the refinement's cost).
const MAX_DENSE: usize = 16_384;

/// The octave check looks for a deeper dip at up to this many times the first one.
const MAX_MULTIPLE: usize = 3;

/// A dip at a multiple replaces the first one when it is this much deeper: a record that truly
/// repeats at the first lag dips to the same noise floor at every multiple.
const OCTAVE_RATIO: f64 = 0.25;

/// ... and only when the first dip is above this: a repetition correlated better than 0.98 is
/// a period, not a weak fundamental's ghost (whose multiples may dip lower only by rounding).
const OCTAVE_FLOOR: f64 = 0.02;

/// The vertex fit uses the lags where D is within this of its minimum: there D is still
/// quadratic in the lag (a sinusoid's D is 1 − cos(2πδ/T), within 1 % of quadratic up to
/// 0.01, a shift of T/45).
const VERTEX_RISE: f64 = 0.01;

/// At most this many lags on each side of the minimum in the vertex fit.
const MAX_VERTEX_HALF: usize = 64;

/// Tuning of [`estimate_period`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodSearch {
    /// Largest D accepted at the period (0 = exact repetition, 1 = unrelated): 0.15 accepts
    /// cycles whose correlation with the next is at least 0.85. Millimetres of noise on a
    /// walk give D ≈ 0.01; parts of one slow cycle (a foot's long stance against its swing)
    /// were measured to reach 0.25.
    pub max_mismatch: f64,
    /// Shortest overlap of a lag, as a fraction of the lag: 0.2, so a record of 1.2 cycles is
    /// the shortest whose period is found by comparing it with itself.
    pub min_overlap: f64,
    /// One-cycle closure: largest gap between the ends as a fraction of the channel's range
    /// (plus the noise allowance). 0.01, as [`super::LearnOptions::closure_tolerance`].
    pub closure_tolerance: f64,
}

impl Default for PeriodSearch {
    fn default() -> Self {
        Self {
            max_mismatch: 0.15,
            min_overlap: 0.2,
            closure_tolerance: 0.01,
        }
    }
}

/// What the record holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordKind {
    /// One cycle whose last sample repeats the first (the period is the duration).
    OneClosedCycle,
    /// One cycle without its closing sample.
    OneOpenCycle,
    /// Enough of more than one cycle to compare the record with itself.
    SeveralCycles,
}

/// A period found in a record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodEstimate {
    /// T (s).
    pub period: f64,
    /// What the record holds.
    pub kind: RecordKind,
    /// Cycles the record spans: (t_last − t₀)/T (e.g. 2.6).
    pub cycles: f64,
    /// Whole cycles k from t₀ (a last cycle lacking less than a sample interval counts).
    pub whole_cycles: usize,
    /// One past the last sample in [t₀, t₀ + kT].
    pub span_end: usize,
    /// D at the period (0 for one cycle, where the record is not compared with itself).
    pub mismatch: f64,
}

/// Finds the fundamental period shared by `channels`, sampled at `times` (procedure in the
/// module docs). Errors name what was wrong.
pub fn estimate_period(
    times: &[f64],
    channels: &[&[f64]],
    search: &PeriodSearch,
) -> Result<PeriodEstimate, DemoError> {
    let fail = |reason| DemoError::PeriodEstimationFailed { reason };
    let n = times.len();
    if n < 16 {
        return Err(fail("fewer than 16 samples"));
    }
    for (name, value) in [
        ("max_mismatch", search.max_mismatch),
        ("min_overlap", search.min_overlap),
        ("closure_tolerance", search.closure_tolerance),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(DemoError::InvalidOption { name, value });
        }
    }
    let names: Vec<String> = (0..channels.len())
        .map(|i| format!("channel {i}"))
        .collect();
    let named: Vec<DemoChannel<'_>> = channels
        .iter()
        .zip(&names)
        .map(|(v, name)| DemoChannel::new(name, v))
        .collect();
    check_demonstration(times, &named, 0)?;
    let moving: Vec<&[f64]> = channels
        .iter()
        .copied()
        .filter(|v| {
            let (lo, hi) = min_max(v);
            hi - lo > 1e-12 * 1f64.max(lo.abs()).max(hi.abs())
        })
        .collect();
    if moving.is_empty() {
        return Err(fail("every channel is flat"));
    }
    let splines: Vec<NaturalSpline<'_>> = moving
        .iter()
        .map(|v| NaturalSpline::new(times, v))
        .collect();
    let duration = times[n - 1] - times[0];
    let interval = median_interval(times);

    match lag_period(times, &splines, search) {
        Some((rough, grid_step, mismatch)) => {
            let period = refine(times, &splines, rough, grid_step, interval, search);
            if !(period.is_finite() && period > 0.0) {
                return Err(fail("the refined period is not a positive number"));
            }
            Ok(whole(
                times,
                period,
                interval,
                RecordKind::SeveralCycles,
                mismatch,
            ))
        }
        None => {
            let period = one_cycle(times, &moving, interval, search).ok_or_else(|| {
                fail(
                    "no repetition found: the record neither repeats itself (it needs more \
                     than 1.2 cycles that agree) nor is one cycle whose ends meet",
                )
            })?;
            let kind = if period == duration {
                RecordKind::OneClosedCycle
            } else {
                RecordKind::OneOpenCycle
            };
            Ok(PeriodEstimate {
                period,
                kind,
                cycles: 1.0,
                whole_cycles: 1,
                span_end: n,
                mismatch: 0.0,
            })
        }
    }
}

/// The estimate's cycle count and span for a period `period` of the record `times`.
pub(crate) fn whole(
    times: &[f64],
    period: f64,
    interval: f64,
    kind: RecordKind,
    mismatch: f64,
) -> PeriodEstimate {
    let t0 = times[0];
    let duration = times[times.len() - 1] - t0;
    let cycles = duration / period;
    let whole_cycles = (((duration + MAX_OPEN_GAP * interval) / period).floor() as usize).max(1);
    // Half an interval of slack: the closing sample of the last cycle belongs to it.
    let end = t0 + whole_cycles as f64 * period + 0.5 * interval;
    let span_end = times.partition_point(|&t| t <= end);
    PeriodEstimate {
        period,
        kind,
        cycles,
        whole_cycles,
        span_end,
        mismatch,
    }
}

/// The median spacing of the samples (s).
pub(crate) fn median_interval(times: &[f64]) -> f64 {
    let mut d: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    let mid = d.len() / 2;
    *d.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Steps 2 and 3: (period, D at the period), or `None` when there is no dip.
fn lag_period(
    times: &[f64],
    splines: &[NaturalSpline<'_>],
    search: &PeriodSearch,
) -> Option<(f64, f64, f64)> {
    let n = times.len();
    let len = n.min(MAX_GRID);
    let t0 = times[0];
    let dt = (times[n - 1] - t0) / (len - 1) as f64;
    // Overlap m = len − τ ≥ min_overlap·τ and ≥ 8 points.
    let max_lag = (((len - 1) as f64 / (1.0 + search.min_overlap)).floor() as usize).min(len - 8);
    if max_lag < 3 {
        return None;
    }
    // Plain (`num`, `den`) and centred per lag (`num_c`, `den_c`: the windows' means removed,
    // so a linear drift, the same offset in every difference, costs nothing).
    let mut num = vec![0.0; max_lag + 1];
    let mut den = vec![0.0; max_lag + 1];
    let mut num_c = vec![0.0; max_lag + 1];
    let mut den_c = vec![0.0; max_lag + 1];
    for s in splines {
        let mut hint = 0;
        let x: Vec<f64> = (0..len)
            .map(|i| s.eval(t0 + i as f64 * dt, &mut hint))
            .collect();
        let mean = x.iter().sum::<f64>() / len as f64;
        let x: Vec<f64> = x.iter().map(|v| v - mean).collect();
        // p1[i] = Σ_{j<i} x_j, p2[i] = Σ_{j<i} x_j²
        let mut p1 = vec![0.0; len + 1];
        let mut p2 = vec![0.0; len + 1];
        for i in 0..len {
            p1[i + 1] = p1[i] + x[i];
            p2[i + 1] = p2[i] + x[i] * x[i];
        }
        for lag in 1..=max_lag {
            let m = len - lag;
            let mf = m as f64;
            let cross: f64 = x[..m].iter().zip(&x[lag..]).map(|(a, b)| a * b).sum();
            let (sa, sb) = (p1[m], p1[len] - p1[lag]);
            let energy = p2[m] + (p2[len] - p2[lag]);
            num[lag] += (energy - 2.0 * cross).max(0.0);
            den[lag] += energy;
            num_c[lag] += (energy - 2.0 * cross - (sb - sa).powi(2) / mf).max(0.0);
            den_c[lag] += (energy - (sa * sa + sb * sb) / mf).max(0.0);
        }
    }
    let ratio = |num: &[f64], den: &[f64]| -> Vec<f64> {
        (0..=max_lag)
            .map(|l| if den[l] > 0.0 { num[l] / den[l] } else { 1.0 })
            .collect()
    };
    // The plain D finds the dip: centring would also let two stretches of equal slope (a foot's
    // stance, at different times) look alike. The centred one places it, free of drift.
    let d = ratio(&num, &den);
    let dc = ratio(&num_c, &den_c);
    let dip = |from: usize| -> Option<usize> {
        let first = (from..=max_lag).find(|&l| d[l] < search.max_mismatch)?;
        let last = (first..=max_lag)
            .find(|&l| d[l] >= search.max_mismatch)
            .unwrap_or(max_lag + 1);
        let best = (first..last).min_by(|&a, &b| d[a].total_cmp(&d[b]))?;
        // The dip must turn up again inside the search: a minimum at the longest lag may
        // only be the overlap growing too short to show the difference.
        (best < max_lag).then_some(best)
    };
    let risen = (1..=max_lag).find(|&l| d[l] > RISEN)?;
    let mut best = dip(risen)?;
    // An octave check: a signal close to repeating at a fraction of its period (a weak
    // fundamental) dips at that fraction first, but far deeper at the true period.
    while d[best] > OCTAVE_FLOOR {
        let better = (2..=MAX_MULTIPLE).find_map(|k| {
            let centre = k * best;
            let width = best / 4;
            if centre + width > max_lag {
                return None;
            }
            let l = (centre - width..=centre + width).min_by(|&a, &b| d[a].total_cmp(&d[b]))?;
            (d[l] < OCTAVE_RATIO * d[best]).then_some(l)
        });
        match better {
            Some(l) => best = l,
            None => break,
        }
    }
    // Refine at the longest multiple whose dip lies inside the search: its lag is k periods,
    // so its vertex gives the period k times as precisely.
    let lowest = |lo: usize, hi: usize| (lo..=hi).min_by(|&a, &b| dc[a].total_cmp(&dc[b]));
    let first = lowest(best.saturating_sub(2).max(1), (best + 2).min(max_lag))?;
    let rough = vertex(&dc, first);
    let mut period = rough * dt;
    let mut k = 2;
    while let Some((lo, hi)) = multiple_window(rough, k, max_lag) {
        let Some(l) = lowest(lo, hi) else {
            break;
        };
        if l == lo || l == hi || dc[l] >= search.max_mismatch {
            break;
        }
        period = vertex(&dc, l) * dt / k as f64;
        k += 1;
    }
    Some((period, dt, d[best]))
}

/// Step 3's last refinement: the period minimising
/// J(T) = Σ_c Σ_k Σ_j (S_c(u_j + kT) − S_c(u_j) − μ_ck)² on a grid u_j four times denser than
/// the samples (μ_ck the mean difference, for drift): the vertex of a parabola fitted to it,
/// first with k = 1 within a grid step of `rough`, then with every multiple within a fraction
/// of one, and finally its lowest point close to that vertex.
/// Both sides are interpolated and the dense grid meets every position between two samples
/// alike, so however T moves against the sample times the noise adds the same amount to J.
fn refine(
    times: &[f64],
    splines: &[NaturalSpline<'_>],
    rough: f64,
    grid_step: f64,
    interval: f64,
    search: &PeriodSearch,
) -> f64 {
    let t0 = times[0];
    let t_end = times[times.len() - 1];
    let duration = t_end - t0;
    let step = (interval / DENSE_PER_INTERVAL).max(duration / MAX_DENSE as f64);
    let count = (duration / step).floor() as usize + 1;
    let left: Vec<Vec<f64>> = splines
        .iter()
        .map(|s| {
            let mut hint = 0;
            (0..count)
                .map(|j| s.eval(t0 + j as f64 * step, &mut hint))
                .collect()
        })
        .collect();
    let multiples = ((duration / (rough * (1.0 + search.min_overlap))).floor() as usize).max(1);
    let cost = |period: f64, multiples: usize| -> f64 {
        let mut total = 0.0;
        for (s, y) in splines.iter().zip(&left) {
            for k in 1..=multiples {
                let lag = k as f64 * period;
                let pairs = (((duration - lag) / step).floor() as usize + 1).min(count);
                let (mut sum, mut sum2) = (0.0, 0.0);
                let mut hint = 0;
                for (j, &a) in y.iter().enumerate().take(pairs) {
                    let e = s.eval(t0 + j as f64 * step + lag, &mut hint) - a;
                    sum += e;
                    sum2 += e * e;
                }
                if pairs > 0 {
                    total += sum2 - sum * sum / pairs as f64;
                }
            }
        }
        total
    };
    let mut period = parabola_minimum(rough, grid_step, |p| cost(p, 1));
    let mut half = grid_step;
    if multiples > 1 {
        half = grid_step / multiples as f64;
        period = parabola_minimum(period, half, |p| cost(p, multiples));
    }
    // The parabola's own error (a cubic term over its bracket) is a small fraction of the
    // bracket: the lowest point nearby removes it.
    let narrow = half / POLISH_FRACTION;
    golden(period - narrow, period + narrow, |p| cost(p, multiples))
}

/// The minimiser of `f` on [lo, hi] by golden-section search.
fn golden(mut lo: f64, mut hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    let mut a = hi - ratio * (hi - lo);
    let mut b = lo + ratio * (hi - lo);
    let (mut fa, mut fb) = (f(a), f(b));
    for _ in 0..GOLDEN_ITERATIONS {
        if fa < fb {
            hi = b;
            b = a;
            fb = fa;
            a = hi - ratio * (hi - lo);
            fa = f(a);
        } else {
            lo = a;
            a = b;
            fa = fb;
            b = lo + ratio * (hi - lo);
            fb = f(b);
        }
    }
    0.5 * (lo + hi)
}

/// The vertex of the parabola fitted by least squares to `f` at [`FIT_POINTS`] points across
/// [centre − half, centre + half], kept within that bracket. Near the period J is quadratic in
/// T; a fit over many points averages out the small wiggles the noise leaves in it, which a
/// search for the lowest point would chase.
fn parabola_minimum(centre: f64, half: f64, f: impl Fn(f64) -> f64) -> f64 {
    let mut m = [[0.0; 3]; 3];
    let mut r = [0.0; 3];
    for i in 0..FIT_POINTS {
        let u = 2.0 * i as f64 / (FIT_POINTS - 1) as f64 - 1.0;
        let y = f(centre + u * half);
        let p = [1.0, u, u * u];
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += p[a] * p[b];
            }
            r[a] += p[a] * y;
        }
    }
    let a = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    match a.lu().solve(&nalgebra::Vector3::from(r)) {
        Some(c) if c[2] > 0.0 => centre + half * (-0.5 * c[1] / c[2]).clamp(-1.0, 1.0),
        _ => centre,
    }
}

/// The lags within a quarter period of k times `rough`, if they lie inside the search.
fn multiple_window(rough: f64, k: usize, max_lag: usize) -> Option<(usize, usize)> {
    let centre = k as f64 * rough;
    let half = 0.25 * rough;
    let (lo, hi) = ((centre - half).floor(), (centre + half).ceil());
    (hi < max_lag as f64).then_some((lo as usize, hi as usize))
}

/// The vertex of the parabola fitted (least squares) to D around its minimum at `best`: over
/// the lags where D stays within [`VERTEX_RISE`] of the minimum, at least one on each side.
/// Near its minimum D is quadratic in the lag; noise adds a floor that does not move the
/// vertex, which is why this is done on lags of the uniform grid, where both windows of a
/// lag see the same interpolation.
fn vertex(d: &[f64], best: usize) -> f64 {
    let limit = d[best] + VERTEX_RISE;
    let mut lo = best;
    while lo > 1 && best - lo < MAX_VERTEX_HALF && d[lo - 1] <= limit {
        lo -= 1;
    }
    let mut hi = best;
    while hi + 1 < d.len() && hi - best < MAX_VERTEX_HALF && d[hi + 1] <= limit {
        hi += 1;
    }
    let lo = lo.min(best - 1).max(1);
    let hi = hi.max(best + 1).min(d.len() - 1);
    if hi - lo < 2 {
        return best as f64;
    }
    // Least squares of d ≈ a + b·u + c·u², u = lag − best.
    let mut m = [[0.0; 3]; 3];
    let mut r = [0.0; 3];
    for (l, &y) in d.iter().enumerate().take(hi + 1).skip(lo) {
        let u = l as f64 - best as f64;
        let p = [1.0, u, u * u];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += p[i] * p[j];
            }
            r[i] += p[i] * y;
        }
    }
    let a = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    let Some(c) = a.lu().solve(&nalgebra::Vector3::from(r)) else {
        return best as f64;
    };
    if c[2] <= 0.0 {
        return best as f64;
    }
    let shift = (-0.5 * c[1] / c[2]).clamp(-((best - lo) as f64), (hi - best) as f64);
    best as f64 + shift
}

/// Step 4: the period of a one-cycle record, or `None` when its ends do not meet.
fn one_cycle(
    times: &[f64],
    values: &[&[f64]],
    interval: f64,
    search: &PeriodSearch,
) -> Option<f64> {
    let n = times.len();
    let duration = times[n - 1] - times[0];
    let allowed: Vec<f64> = values
        .iter()
        .map(|v| {
            let (lo, hi) = min_max(v);
            search.closure_tolerance * (hi - lo) + CLOSURE_NOISE_SIGMAS * noise(times, v)
        })
        .collect();
    let meets =
        |gap: &dyn Fn(&[f64]) -> f64| values.iter().zip(&allowed).all(|(v, &a)| gap(v).abs() <= a);
    // Continue the end by its slope (the mean of the end's and the start's, which a periodic
    // signal shares) to meet the start: the least-squares gap δ over the channels, each
    // weighted by its tolerance. δ near 0 is a closed cycle, δ near one interval an open one.
    let slope = |v: &[f64]| {
        0.5 * ((v[n - 1] - v[n - 2]) / (times[n - 1] - times[n - 2])
            + (v[1] - v[0]) / (times[1] - times[0]))
    };
    let (mut a, mut b) = (0.0, 0.0);
    for (v, &w) in values.iter().zip(&allowed) {
        let w = 1.0 / (w * w).max(f64::MIN_POSITIVE);
        let s = slope(v);
        a += w * s * (v[0] - v[n - 1]);
        b += w * s * s;
    }
    let gap = a / b;
    let open = gap.is_finite()
        && gap > 0.5 * interval
        && gap <= MAX_OPEN_GAP * interval
        && meets(&|v| v[n - 1] + slope(v) * gap - v[0]);
    if open {
        Some(duration + gap)
    } else {
        meets(&|v| v[n - 1] - v[0]).then_some(duration)
    }
}

/// A channel's noise (standard deviation), from each sample's deviation from the straight line
/// through its neighbours: for white noise σ that deviation has a standard deviation of about
/// 1.2σ (√1.5σ at even spacing), and a smooth signal adds only its curvature over two
/// intervals; the median keeps the sharp parts of a gait from counting as noise.
fn noise(times: &[f64], v: &[f64]) -> f64 {
    let mut dev: Vec<f64> = (1..times.len() - 1)
        .map(|i| {
            let a = (times[i] - times[i - 1]) / (times[i + 1] - times[i - 1]);
            (v[i] - (v[i - 1] + a * (v[i + 1] - v[i - 1]))).abs()
        })
        .collect();
    let mid = dev.len() / 2;
    let median = *dev.select_nth_unstable_by(mid, f64::total_cmp).1;
    // median |N(0, s²)| = 0.6745 s
    median / 0.6745 / 1.5f64.sqrt()
}

#[cfg(test)]
pub(crate) mod tests;

//! Learning rhythmic DMPs from one demonstration ([`learn`], [`learn_detailed`]): one period
//! of it, or the average of its whole cycles.

use std::f64::consts::TAU;

use nalgebra::{DMatrix, DVector};

use super::canonical::Leg;
use super::model_file::{LearnedModel, LearnedPrimitive, ModelError, Provenance};
use super::params::Formulation;
use super::period::{
    estimate_period, median_interval, whole, PeriodEstimate, PeriodSearch, RecordKind, MAX_OPEN_GAP,
};
use super::spline::NaturalSpline;

/// One coordinate of a demonstration, sampled at the shared time stamps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemoChannel<'a> {
    /// Name of the DMP to learn (e.g. `"left_x"`).
    pub name: &'a str,
    /// Samples, one per time stamp.
    pub values: &'a [f64],
    /// Phase (rad) of the first sample on the channel's oscillator.
    pub phase_offset: f64,
}

impl<'a> DemoChannel<'a> {
    /// A channel learned with phase 0 at the first sample.
    pub fn new(name: &'a str, values: &'a [f64]) -> Self {
        Self {
            name,
            values,
            phase_offset: 0.0,
        }
    }

    /// A channel of `leg`'s foot: phase offset 0 (left) or π (right).
    pub fn for_leg(name: &'a str, values: &'a [f64], leg: Leg) -> Self {
        Self {
            name,
            values,
            phase_offset: leg.phase_offset(),
        }
    }
}

/// How the period of the demonstration is known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PeriodSpec {
    /// The record is exactly one period and its last sample is the first
    /// sample of the next period: T = t_last − t_0.
    SinglePeriod,
    /// The period in seconds; the record must span at least T (less at most
    /// [`MAX_OPEN_GAP`] sample intervals: one cycle without its closing sample).
    Known(f64),
    /// Found from the record, one cycle or several ([`estimate_period`]).
    Estimate,
}

/// Tuning of the learning procedure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnOptions {
    /// Ridge factor λ/(tr(ΦᵀΦ)/N), ≥ 0. Default 1e-9.
    pub regularisation: f64,
    /// For [`PeriodSpec::SinglePeriod`]: largest allowed |y_last − y_first| as
    /// a fraction of the channel's range. Default 0.01 (1 %).
    pub closure_tolerance: f64,
    /// For [`PeriodSpec::Estimate`]: how the period is searched.
    pub search: PeriodSearch,
}

impl Default for LearnOptions {
    fn default() -> Self {
        Self {
            regularisation: 1e-9,
            closure_tolerance: 0.01,
            search: PeriodSearch::default(),
        }
    }
}

/// How the period used for learning was known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PeriodSource {
    /// Given by the caller.
    Given,
    /// The record declared to be one closed period.
    WholeRecord,
    /// Found from the record.
    Estimated(PeriodEstimate),
}

/// What learning took from the record, beside the model.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedSpan {
    /// T (s).
    pub period: f64,
    /// How T was known.
    pub source: PeriodSource,
    /// Cycles the record spans, (t_last − t₀)/T.
    pub cycles: f64,
    /// Whole cycles learned from: 1 is the first period [t₀, t₀ + T); more are averaged.
    pub whole_cycles: usize,
    /// Samples `0..span_end` lie in the cycles learned from.
    pub span_end: usize,
    /// Per channel, the linear drift removed before averaging several cycles (units/s; 0 when
    /// learning from one).
    pub drift: Vec<f64>,
    /// Per channel, the RMS deviation of the cycles from their average (0 for one cycle): noise
    /// and cycle-to-cycle variation.
    pub spread: Vec<f64>,
}

/// A demonstration that cannot be learned. Sample indices are 0-based
/// positions in `times` and the channels' values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemoError {
    /// No channel was given.
    #[error("the demonstration has no channels")]
    NoChannels,
    /// A channel has another number of samples than there are time stamps.
    #[error("channel '{channel}' has {found} samples but there are {expected} time stamps")]
    LengthMismatch {
        /// Channel name.
        channel: String,
        /// Number of time stamps.
        expected: usize,
        /// Number of values in the channel.
        found: usize,
    },
    /// A time stamp is NaN or infinite.
    #[error("time stamp of sample {sample} is not finite ({value})")]
    NonFiniteTime {
        /// Sample index.
        sample: usize,
        /// The value.
        value: f64,
    },
    /// A time stamp is not later than the previous one.
    #[error("time stamps must increase: sample {sample} at {value} s follows {previous} s")]
    NonIncreasingTime {
        /// Index of the offending sample.
        sample: usize,
        /// Time of sample − 1.
        previous: f64,
        /// Time of the sample.
        value: f64,
    },
    /// A value is NaN or infinite.
    #[error("channel '{channel}', sample {sample}: value is not finite ({value})")]
    NonFiniteValue {
        /// Channel name.
        channel: String,
        /// Sample index.
        sample: usize,
        /// The value.
        value: f64,
    },
    /// Two channels have the same name.
    #[error("channel name '{channel}' appears more than once")]
    DuplicateChannel {
        /// The name.
        channel: String,
    },
    /// A channel's phase offset is NaN or infinite.
    #[error("channel '{channel}': phase offset is not finite ({value})")]
    NonFinitePhaseOffset {
        /// Channel name.
        channel: String,
        /// The value.
        value: f64,
    },
    /// A learning option is out of range.
    #[error("learning option {name} must be finite and >= 0, got {value}")]
    InvalidOption {
        /// Field of [`LearnOptions`].
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// A given period is NaN, infinite, zero or negative.
    #[error("period must be finite and > 0 s, got {period}")]
    InvalidPeriod {
        /// The value in seconds.
        period: f64,
    },
    /// The given period is longer than the record.
    #[error("period {period} s is longer than the demonstration ({duration} s, samples 0..={last_sample})")]
    PeriodLongerThanData {
        /// Period in seconds.
        period: f64,
        /// t_last − t_0 in seconds.
        duration: f64,
        /// Index of the last sample.
        last_sample: usize,
    },
    /// Too few samples fall in the period used for learning.
    #[error("{found} samples in the period (samples {first_sample}..{end_sample}), need at least {needed} for {basis_count} basis functions")]
    TooFewSamples {
        /// Minimum: max(N, 4).
        needed: usize,
        /// Samples in [t_0, t_0 + T).
        found: usize,
        /// N.
        basis_count: usize,
        /// First sample index of the period.
        first_sample: usize,
        /// One past the last sample index of the period.
        end_sample: usize,
    },
    /// For a declared single period, a channel's last sample does not return
    /// to its first.
    #[error("channel '{channel}': a single period must end where it starts, but sample {last_sample} is {last} and sample 0 is {first} (gap {gap} > tolerance {tolerance})")]
    EndsDoNotMeet {
        /// Channel name.
        channel: String,
        /// Value of sample 0.
        first: f64,
        /// Value of the last sample.
        last: f64,
        /// Index of the last sample.
        last_sample: usize,
        /// |last − first|.
        gap: f64,
        /// closure_tolerance × range.
        tolerance: f64,
    },
    /// No period could be estimated.
    #[error("period estimation failed: {reason}")]
    PeriodEstimationFailed {
        /// Why.
        reason: &'static str,
    },
    /// The learned numbers do not form a valid model: values so large that
    /// g or r overflowed.
    #[error("the learned model is invalid: {0}")]
    InvalidModel(#[source] ModelError),
    /// The least-squares problem could not be solved (only possible with
    /// `regularisation` = 0).
    #[error("least-squares fit of channel '{channel}' is singular; use a regularisation > 0")]
    SingularFit {
        /// Channel name.
        channel: String,
    },
}

/// Learns one DMP per channel from a demonstration sampled at `times`
/// (seconds, any rate, strictly increasing), all sharing one period and
/// the phase origin t_0 = `times[0]`. The model gets an empty provenance;
/// set it with [`LearnedModel::set_provenance`]. [`learn_detailed`] also says which part of
/// the record was used.
///
/// # Procedure
/// 1. **Check** the input: time stamps finite and strictly increasing,
///    values finite, every channel as long as the time stamps, names unique.
/// 2. **Period** T: given ([`PeriodSpec::Known`]), the whole record
///    ([`PeriodSpec::SinglePeriod`]: the last sample closes the period, so
///    T = t_last − t_0 and each channel's last value must meet its first within
///    `closure_tolerance` of its range), or found from the record
///    ([`PeriodSpec::Estimate`], see [`estimate_period`]). ω = 2π/T.
/// 3. **One period on a phase grid** of M points
///    (M = the smallest multiple of N that is ≥ max(1024, 8N)):
///    - a record of **one cycle** (fewer than two whole cycles): its first period
///      [t_0, t_0 + T) (a sample at t_0 + T is averaged into the first) is interpolated by a
///      periodic cubic spline through its samples (C², so ÿ exists; periodic, so the wrap
///      from the last sample back to the first is as smooth as the rest) and resampled;
///    - a record of **k ≥ 2 whole cycles**: every channel is interpolated by a natural cubic
///      spline through all its samples, its linear drift (the mean of y(t + T) − y(t) over
///      the record, divided by T) is removed, and the k cycles are averaged at each grid
///      phase (a last cycle lacking its final sample averages the others there). Averaging k
///      cycles divides white noise by √k before anything is differentiated.
/// 4. **Circular differentiation**: ẏ and ÿ by fourth-order central
///    differences with indices taken modulo M, so there are no edge effects.
/// 5. **g and r**: g = (min + max)/2, r = (max − min)/2 over the period, so g
///    is the middle of the oscillation and r its half range, both in the
///    demonstration's units.
/// 6. **Target**: f_target = ÿ/ω² − α_z(β_z(g − y) − ẏ/ω), divided by r, so the
///    weights describe the shape of amplitude 1: replay with the learned r
///    reproduces the demonstration, and a new r scales it linearly.
/// 7. **Weights** by ridge-regularised least squares on the normalised basis,
///    min_w Σ_j (Σ_i ψ̄_i(φ_j) w_i − f̂_j)² + λ‖w‖², λ = `regularisation`·tr(ΦᵀΦ)/N.
///    Neighbouring kernels overlap strongly (ψ = 0.37 one centre away for
///    h = 2.5N), so the kernel-weighted average of locally weighted
///    regression blurs the target by about one kernel width; the global fit
///    accounts for the overlap and reproduces the target far better (see the
///    RMSE table in the [`crate::dmp`] docs). The small ridge only keeps the normal
///    equations well conditioned; it does not change the fit measurably.
///
/// A **flat** channel (range ≤ 1e-12·max(1, max|y|)) learns r = 0 and w = 0:
/// replay gives y ≡ g, and changing r has no effect since there is no shape.
///
/// # Phase origin
/// Phase 0 is the first sample, t_0 = `times[0]`. A channel's
/// `phase_offset` is added to the phase its samples are learned at: use 0
/// for the left foot and π for the right foot ([`DemoChannel::for_leg`]) of
/// the same time-aligned demonstration, and the right-foot DMPs run at
/// φ + π on the shared oscillator exactly as [`Leg::Right`] does.
pub fn learn(
    formulation: &Formulation,
    times: &[f64],
    channels: &[DemoChannel<'_>],
    period: PeriodSpec,
    options: &LearnOptions,
) -> Result<LearnedModel, DemoError> {
    learn_detailed(formulation, times, channels, period, options).map(|(model, _)| model)
}

/// As [`learn`], also saying which period was used, how it was known, and which cycles of the
/// record were learned from.
pub fn learn_detailed(
    formulation: &Formulation,
    times: &[f64],
    channels: &[DemoChannel<'_>],
    period: PeriodSpec,
    options: &LearnOptions,
) -> Result<(LearnedModel, LearnedSpan), DemoError> {
    check_options(options)?;
    check_demonstration(times, channels, formulation.basis_count())?;
    let last = times.len() - 1;
    let duration = times[last] - times[0];
    let interval = median_interval(times);
    let (period, source) = match period {
        PeriodSpec::SinglePeriod => {
            for c in channels {
                check_closure(c, options.closure_tolerance)?;
            }
            (duration, PeriodSource::WholeRecord)
        }
        PeriodSpec::Known(t) => {
            if !(t.is_finite() && t > 0.0) {
                return Err(DemoError::InvalidPeriod { period: t });
            }
            // One part in 1e9 of slack for a period computed from the stamps, and the gap of
            // an open cycle's missing closing sample.
            if t > duration * (1.0 + 1e-9) + MAX_OPEN_GAP * interval {
                return Err(DemoError::PeriodLongerThanData {
                    period: t,
                    duration,
                    last_sample: last,
                });
            }
            (t, PeriodSource::Given)
        }
        PeriodSpec::Estimate => {
            let values: Vec<&[f64]> = channels.iter().map(|c| c.values).collect();
            let e = estimate_period(times, &values, &options.search)?;
            (e.period, PeriodSource::Estimated(e))
        }
    };
    if period.is_nan() || period <= 0.0 {
        return Err(DemoError::InvalidPeriod { period });
    }
    let span = match source {
        PeriodSource::Estimated(e) => e,
        // A declared single period is one cycle, whatever its length says.
        PeriodSource::WholeRecord => whole(times, period, 0.0, RecordKind::OneClosedCycle, 0.0),
        PeriodSource::Given => whole(times, period, interval, RecordKind::SeveralCycles, 0.0),
    };
    let n = formulation.basis_count();
    let needed = n.max(4);
    let grid = phase_grid_len(n);
    let omega = TAU / period;
    let flat = vec![0.0; channels.len()];
    let (grids, drift, spread) = if span.whole_cycles <= 1 {
        let window = PeriodWindow::new(times, period);
        if window.knots.len() < needed {
            return Err(DemoError::TooFewSamples {
                needed,
                found: window.knots.len(),
                basis_count: n,
                first_sample: 0,
                end_sample: window.knots.len(),
            });
        }
        let grids: Vec<Vec<f64>> = channels
            .iter()
            .map(|c| window.resample(c.values, grid))
            .collect();
        (grids, flat.clone(), flat)
    } else {
        let per_cycle = span.span_end / span.whole_cycles;
        if per_cycle < needed {
            return Err(DemoError::TooFewSamples {
                needed,
                found: per_cycle,
                basis_count: n,
                first_sample: 0,
                end_sample: span.span_end,
            });
        }
        let mut grids = Vec::with_capacity(channels.len());
        let (mut drift, mut spread) = (flat.clone(), flat);
        for (k, c) in channels.iter().enumerate() {
            let folded = fold_cycles(times, c.values, period, span.whole_cycles, grid);
            grids.push(folded.grid);
            drift[k] = folded.drift;
            spread[k] = folded.spread;
        }
        (grids, drift, spread)
    };

    let mut primitives = Vec::with_capacity(channels.len());
    for (c, y) in channels.iter().zip(&grids) {
        primitives.push(fit_channel(
            formulation,
            c,
            y,
            omega,
            options.regularisation,
        )?);
    }
    // Fails only when the numbers overflow (values near f64::MAX).
    let model = LearnedModel::new(
        *formulation.params(),
        period,
        Provenance::default(),
        primitives,
    )
    .map_err(DemoError::InvalidModel)?;
    Ok((
        model,
        LearnedSpan {
            period,
            source,
            cycles: span.cycles,
            whole_cycles: span.whole_cycles,
            span_end: span.span_end,
            drift,
            spread,
        },
    ))
}

/// One channel's whole cycles averaged on the phase grid.
struct Folded {
    grid: Vec<f64>,
    drift: f64,
    spread: f64,
}

/// Step 3 for k ≥ 2 whole cycles of one channel (see [`learn`]).
fn fold_cycles(times: &[f64], values: &[f64], period: f64, cycles: usize, m: usize) -> Folded {
    let spline = NaturalSpline::new(times, values);
    let t0 = times[0];
    let t_end = times[times.len() - 1];
    // Drift: the mean change over one period, per second.
    let (mut change, mut count) = (0.0, 0usize);
    let mut hint = 0;
    for (&t, &y) in times.iter().zip(values) {
        if t + period > t_end {
            break;
        }
        change += spline.eval(t + period, &mut hint) - y;
        count += 1;
    }
    let drift = if count > 0 {
        change / count as f64 / period
    } else {
        0.0
    };
    let step = period / m as f64;
    // A last cycle may lack its closing sample: its grid points past the record (at most
    // MAX_OPEN_GAP intervals) are left to the other cycles.
    let slack = 1e-9 * period;
    let mut sum = vec![0.0; m];
    let mut sum2 = vec![0.0; m];
    let mut n = vec![0usize; m];
    for k in 0..cycles {
        let mut hint = 0;
        for j in 0..m {
            let since = k as f64 * period + j as f64 * step;
            let t = t0 + since;
            if t > t_end + slack {
                break;
            }
            let y = spline.eval(t, &mut hint) - drift * since;
            sum[j] += y;
            sum2[j] += y * y;
            n[j] += 1;
        }
    }
    let grid: Vec<f64> = sum.iter().zip(&n).map(|(s, &c)| s / c as f64).collect();
    let (dev, total) = sum2
        .iter()
        .zip(&grid)
        .zip(&n)
        .fold((0.0, 0usize), |(d, t), ((s2, g), &c)| {
            (d + (s2 - c as f64 * g * g).max(0.0), t + c)
        });
    Folded {
        grid,
        drift,
        spread: (dev / total as f64).sqrt(),
    }
}

fn check_options(options: &LearnOptions) -> Result<(), DemoError> {
    for (name, value) in [
        ("regularisation", options.regularisation),
        ("closure_tolerance", options.closure_tolerance),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(DemoError::InvalidOption { name, value });
        }
    }
    Ok(())
}

/// Checks lengths, names, time stamps and values (step 1 of the procedure);
/// `basis_count` only labels a too-short record.
pub(crate) fn check_demonstration(
    times: &[f64],
    channels: &[DemoChannel<'_>],
    basis_count: usize,
) -> Result<(), DemoError> {
    if channels.is_empty() {
        return Err(DemoError::NoChannels);
    }
    for (k, c) in channels.iter().enumerate() {
        if channels[..k].iter().any(|d| d.name == c.name) {
            return Err(DemoError::DuplicateChannel {
                channel: c.name.to_owned(),
            });
        }
        if c.values.len() != times.len() {
            return Err(DemoError::LengthMismatch {
                channel: c.name.to_owned(),
                expected: times.len(),
                found: c.values.len(),
            });
        }
        if !c.phase_offset.is_finite() {
            return Err(DemoError::NonFinitePhaseOffset {
                channel: c.name.to_owned(),
                value: c.phase_offset,
            });
        }
    }
    for (sample, &value) in times.iter().enumerate() {
        if !value.is_finite() {
            return Err(DemoError::NonFiniteTime { sample, value });
        }
        if sample > 0 && value <= times[sample - 1] {
            return Err(DemoError::NonIncreasingTime {
                sample,
                previous: times[sample - 1],
                value,
            });
        }
    }
    for c in channels {
        if let Some((sample, &value)) = c.values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(DemoError::NonFiniteValue {
                channel: c.name.to_owned(),
                sample,
                value,
            });
        }
    }
    // The count in the period is checked once the period is known; this
    // only rules out records too short to have a duration at all.
    if times.len() < 2 {
        return Err(DemoError::TooFewSamples {
            needed: basis_count.max(4),
            found: times.len(),
            basis_count,
            first_sample: 0,
            end_sample: times.len(),
        });
    }
    Ok(())
}

fn check_closure(c: &DemoChannel<'_>, tolerance: f64) -> Result<(), DemoError> {
    let (min, max) = min_max(c.values);
    let first = c.values[0];
    let last_sample = c.values.len() - 1;
    let last = c.values[last_sample];
    let gap = (last - first).abs();
    let allowed = tolerance * (max - min);
    if gap > allowed {
        return Err(DemoError::EndsDoNotMeet {
            channel: c.name.to_owned(),
            first,
            last,
            last_sample,
            gap,
            tolerance: allowed,
        });
    }
    Ok(())
}

pub(crate) fn min_max(values: &[f64]) -> (f64, f64) {
    values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        })
}

/// M: the smallest multiple of N that is ≥ max(1024, 8N).
fn phase_grid_len(n: usize) -> usize {
    let at_least = 1024usize.max(8 * n);
    at_least.div_ceil(n) * n
}

/// The samples of one period [t_0, t_0 + T) and the spline system on them.
struct PeriodWindow {
    period: f64,
    /// Sample times relative to t_0, the spline's knots.
    knots: Vec<f64>,
    /// Index of a sample that lies at t_0 + T (within 1e-9·T), if any: it
    /// closes the period and is averaged into knot 0.
    closing: Option<usize>,
}

impl PeriodWindow {
    fn new(times: &[f64], period: f64) -> Self {
        let t0 = times[0];
        let slack = 1e-9 * period;
        let knots: Vec<f64> = times
            .iter()
            .map(|t| t - t0)
            .take_while(|&t| t < period - slack)
            .collect();
        let closing = times
            .get(knots.len())
            .filter(|&&t| (t - t0 - period).abs() <= slack)
            .map(|_| knots.len());
        Self {
            period,
            knots,
            closing,
        }
    }

    /// The channel's period on a uniform grid of `m` points t_j = jT/m.
    fn resample(&self, values: &[f64], m: usize) -> Vec<f64> {
        let n = self.knots.len();
        let mut y = values[..n].to_vec();
        if let Some(i) = self.closing {
            y[0] = 0.5 * (y[0] + values[i]);
        }
        let spline = PeriodicSpline::new(&self.knots, y, self.period);
        let step = self.period / m as f64;
        let mut out = Vec::with_capacity(m);
        let mut interval = 0;
        for j in 0..m {
            let t = j as f64 * step;
            while interval + 1 < n && self.knots[interval + 1] <= t {
                interval += 1;
            }
            out.push(spline.eval(interval, t));
        }
        out
    }
}

/// Periodic cubic spline through (t_i, y_i), i < n, with period T.
struct PeriodicSpline<'a> {
    knots: &'a [f64],
    values: Vec<f64>,
    /// Second derivatives at the knots.
    second: Vec<f64>,
    period: f64,
}

impl<'a> PeriodicSpline<'a> {
    fn new(knots: &'a [f64], values: Vec<f64>, period: f64) -> Self {
        let n = knots.len();
        let h = |i: usize| {
            if i + 1 < n {
                knots[i + 1] - knots[i]
            } else {
                period - knots[n - 1] + knots[0]
            }
        };
        let mut sub = vec![0.0; n];
        let mut diag = vec![0.0; n];
        let mut sup = vec![0.0; n];
        let mut rhs = vec![0.0; n];
        for i in 0..n {
            let prev = (i + n - 1) % n;
            let next = (i + 1) % n;
            let (hp, hi) = (h(prev), h(i));
            sub[i] = hp;
            diag[i] = 2.0 * (hp + hi);
            sup[i] = hi;
            rhs[i] = 6.0 * ((values[next] - values[i]) / hi - (values[i] - values[prev]) / hp);
        }
        let corner = h(n - 1);
        let second = solve_cyclic(&sub, &diag, &sup, corner, corner, &rhs);
        Self {
            knots,
            values,
            second,
            period,
        }
    }

    /// Value at `t` in [knots[i], knots[i+1]) (or the wrap interval for the
    /// last knot).
    fn eval(&self, i: usize, t: f64) -> f64 {
        let n = self.knots.len();
        let (t1, j) = if i + 1 < n {
            (self.knots[i + 1], i + 1)
        } else {
            (self.period + self.knots[0], 0)
        };
        let t0 = self.knots[i];
        let h = t1 - t0;
        let (a, b) = ((t1 - t) / h, (t - t0) / h);
        let (m0, m1) = (self.second[i], self.second[j]);
        a * self.values[i]
            + b * self.values[j]
            + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0
    }
}

/// Solves a cyclic tridiagonal system (diagonally dominant) by the Thomas
/// algorithm and a Sherman–Morrison correction. `beta` is the top-right
/// corner (row 0, column n−1), `alpha` the bottom-left one.
fn solve_cyclic(
    sub: &[f64],
    diag: &[f64],
    sup: &[f64],
    alpha: f64,
    beta: f64,
    rhs: &[f64],
) -> Vec<f64> {
    let n = diag.len();
    let gamma = -diag[0];
    let mut d = diag.to_vec();
    d[0] -= gamma;
    d[n - 1] -= alpha * beta / gamma;
    let x = solve_tridiagonal(sub, &d, sup, rhs);
    let mut u = vec![0.0; n];
    u[0] = gamma;
    u[n - 1] = alpha;
    let z = solve_tridiagonal(sub, &d, sup, &u);
    let fact = (x[0] + beta * x[n - 1] / gamma) / (1.0 + z[0] + beta * z[n - 1] / gamma);
    x.iter().zip(&z).map(|(x, z)| x - fact * z).collect()
}

pub(crate) fn solve_tridiagonal(sub: &[f64], diag: &[f64], sup: &[f64], rhs: &[f64]) -> Vec<f64> {
    let n = diag.len();
    let mut c = vec![0.0; n];
    let mut x = vec![0.0; n];
    let mut beta = diag[0];
    x[0] = rhs[0] / beta;
    for i in 1..n {
        c[i] = sup[i - 1] / beta;
        beta = diag[i] - sub[i] * c[i];
        x[i] = (rhs[i] - sub[i] * x[i - 1]) / beta;
    }
    for i in (0..n - 1).rev() {
        x[i] -= c[i + 1] * x[i + 1];
    }
    x
}

/// Steps 4–7 for one channel resampled onto the phase grid `y`.
fn fit_channel(
    formulation: &Formulation,
    channel: &DemoChannel<'_>,
    y: &[f64],
    omega: f64,
    regularisation: f64,
) -> Result<LearnedPrimitive, DemoError> {
    let m = y.len();
    let p = formulation.params();
    let n = p.basis_count;
    let (min, max) = min_max(y);
    let goal = 0.5 * (min + max);
    let half_range = 0.5 * (max - min);
    let scale = 1.0f64.max(min.abs()).max(max.abs());
    let (amplitude, weights) = if half_range <= 0.5e-12 * scale {
        (0.0, vec![0.0; n])
    } else {
        let dt = TAU / (omega * m as f64);
        let target: Vec<f64> = (0..m)
            .map(|j| {
                let at = |o: isize| y[(j as isize + o).rem_euclid(m as isize) as usize];
                let yd = (-at(2) + 8.0 * at(1) - 8.0 * at(-1) + at(-2)) / (12.0 * dt);
                let ydd = (-at(2) + 16.0 * at(1) - 30.0 * y[j] + 16.0 * at(-1) - at(-2))
                    / (12.0 * dt * dt);
                let f = ydd / (omega * omega) - p.alpha_z * (p.beta_z * (goal - y[j]) - yd / omega);
                f / half_range
            })
            .collect();
        let weights = fit_weights(formulation, channel, &target, regularisation)?;
        (half_range, weights)
    };
    Ok(LearnedPrimitive {
        name: channel.name.to_owned(),
        goal,
        amplitude,
        phase_offset: channel.phase_offset,
        weights,
    })
}

/// Ridge least squares of `target` (on the uniform phase grid, shifted by
/// the channel's offset) on the normalised basis.
fn fit_weights(
    formulation: &Formulation,
    channel: &DemoChannel<'_>,
    target: &[f64],
    regularisation: f64,
) -> Result<Vec<f64>, DemoError> {
    let n = formulation.basis_count();
    let m = target.len();
    let basis = formulation.basis();
    let mut design = DMatrix::<f64>::zeros(m, n);
    let mut row = vec![0.0; n];
    for j in 0..m {
        basis.evaluate_all(TAU * j as f64 / m as f64 + channel.phase_offset, &mut row);
        for (i, v) in row.iter().enumerate() {
            design[(j, i)] = *v;
        }
    }
    let mut normal = design.tr_mul(&design);
    let lambda = regularisation * normal.trace() / n as f64;
    for i in 0..n {
        normal[(i, i)] += lambda;
    }
    let rhs = design.tr_mul(&DVector::from_column_slice(target));
    let singular = || DemoError::SingularFit {
        channel: channel.name.to_owned(),
    };
    let w = normal.cholesky().ok_or_else(singular)?.solve(&rhs);
    if w.iter().any(|v| !v.is_finite()) {
        return Err(singular());
    }
    Ok(w.iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_spline_reproduces_a_trigonometric_signal() {
        // Non-uniform knots over one period of sin + cos(2·): a C∞ periodic
        // function, so the spline's error is O(h⁴) ≈ (2π/60)⁴·|y''''| ≈ 2e-3·…;
        // with 60 knots we allow 1e-4.
        let period = 2.0;
        let knots: Vec<f64> = (0..60)
            .map(|i| period * (i as f64 + 0.3 * ((i % 3) as f64 - 1.0) * 0.3) / 60.0)
            .collect();
        let f = |t: f64| (TAU * t / period).sin() + 0.5 * (2.0 * TAU * t / period).cos();
        let values = knots.iter().map(|&t| f(t)).collect();
        let spline = PeriodicSpline::new(&knots, values, period);
        let mut i = 0;
        for j in 0..400 {
            let t = knots[0] + (period - 1e-9) * j as f64 / 400.0;
            while i + 1 < knots.len() && knots[i + 1] <= t {
                i += 1;
            }
            assert!((spline.eval(i, t) - f(t)).abs() < 1e-4, "t={t}");
        }
    }

    #[test]
    fn cyclic_solver_solves() {
        let n = 7;
        let sub: Vec<f64> = (0..n).map(|i| 1.0 + 0.1 * i as f64).collect();
        let sup: Vec<f64> = (0..n).map(|i| 0.5 + 0.05 * i as f64).collect();
        let diag: Vec<f64> = (0..n).map(|i| 4.0 + i as f64).collect();
        let (alpha, beta) = (sup[n - 1], sub[0]);
        let rhs: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let x = solve_cyclic(&sub, &diag, &sup, alpha, beta, &rhs);
        for i in 0..n {
            let prev = x[(i + n - 1) % n];
            let next = x[(i + 1) % n];
            let lhs = sub[i] * prev + diag[i] * x[i] + sup[i] * next;
            assert!((lhs - rhs[i]).abs() < 1e-13);
        }
    }

    #[test]
    fn grid_length_is_a_multiple_of_n() {
        assert_eq!(phase_grid_len(50), 1050);
        assert_eq!(phase_grid_len(200), 1600);
        assert_eq!(phase_grid_len(1), 1024);
    }
}

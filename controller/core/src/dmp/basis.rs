//! Von Mises basis ψ_i(φ) = exp(h·(cos(φ − c_i) − 1)), c_i = 2πi/N, and its
//! windowed, normalised evaluation.

use std::f64::consts::{PI, TAU};
use std::fmt;

use super::error::StepError;
use super::params::MAX_BASIS;

/// Relative cut-off ε below which a kernel is left out (see [`VonMisesBasis`], "Truncation").
pub const KERNEL_CUTOFF: f64 = 1e-16;

/// The N von Mises kernels of a formulation, with precomputed tables.
///
/// # Evaluation
/// Per phase the basis is evaluated once ([`VonMisesBasis::evaluate`]) into a
/// fixed-size [`BasisActivation`] that the three DMPs of a leg then share.
/// Two tricks make this cheap and safe:
///
/// * cos(φ − c_i) = cos φ·cos c_i + sin φ·sin c_i with cos c_i, sin c_i
///   tabulated, so one `sin_cos` per evaluation;
/// * every kernel is scaled by the nearest kernel's value before `exp`
///   (ψ_i/ψ_nearest = exp(h·(cos(φ − c_i) − cos(φ − c_nearest)))). The
///   normalised basis ψ̄_i = ψ_i/Σψ is unchanged, the nearest kernel is
///   exactly 1, so Σψ ≥ 1 and nothing underflows to 0/0 for any h.
///
/// # Truncation
/// Only the kernels with ψ_i/ψ_nearest ≥ ε = 1e-16 are evaluated: those
/// within Δ of φ, where cos Δ = cos(π/N) − ln(1/ε)/h (the nearest centre is at
/// most π/N away). For N = 50, h = 125 that is Δ = 0.789 rad, a window of 13
/// of the 50 kernels. Each dropped kernel carries less than ε of the
/// normalisation, so the normalised forcing f̂ = Σψ_i w_i/Σψ_i changes by at
/// most
///
/// |f̂_window − f̂_all| ≤ 2·(N − window)·ε·max_i |w_i|,
///
/// i.e. ≤ 7.4e-15·max|w| for the defaults ([`VonMisesBasis::truncation_bound`]).
/// When h is small enough (h ≲ 18.4) that the window would cover the circle,
/// all N kernels are evaluated and the result is exact.
#[derive(Debug, Clone, PartialEq)]
pub struct VonMisesBasis {
    width: f64,
    cos_centre: Vec<f64>,
    sin_centre: Vec<f64>,
    /// N/2π, to find the nearest centre.
    per_radian: f64,
    /// Kernels on either side of the nearest one that are evaluated; the
    /// window is `2·half_window + 1` long unless it covers all N.
    half_window: usize,
    window_len: usize,
}

impl VonMisesBasis {
    /// `n` kernels of width `width`; both already validated by
    /// [`DmpParams::validate`](super::DmpParams::validate).
    pub(crate) fn new(n: usize, width: f64) -> Self {
        let (sin_centre, cos_centre) = (0..n).map(|i| centre(i, n).sin_cos()).unzip();
        let cos_delta = (PI / n as f64).cos() - KERNEL_CUTOFF.recip().ln() / width;
        let (half_window, window_len) = if cos_delta <= -1.0 {
            (0, n)
        } else {
            let delta = cos_delta.acos();
            let half = (delta * n as f64 / TAU + 0.5).floor() as usize;
            if 2 * half + 1 >= n {
                (0, n)
            } else {
                (half, 2 * half + 1)
            }
        };
        Self {
            width,
            cos_centre,
            sin_centre,
            per_radian: n as f64 / TAU,
            half_window,
            window_len,
        }
    }

    /// N, the number of kernels.
    pub fn len(&self) -> usize {
        self.cos_centre.len()
    }

    /// Always false: a validated basis has N ≥ 1.
    pub fn is_empty(&self) -> bool {
        self.cos_centre.is_empty()
    }

    /// h, the width shared by all kernels.
    pub fn width(&self) -> f64 {
        self.width
    }

    /// c_i = 2πi/N.
    pub fn centre(&self, i: usize) -> f64 {
        centre(i, self.len())
    }

    /// How many kernels one [`evaluate`](Self::evaluate) computes.
    pub fn window_len(&self) -> usize {
        self.window_len
    }

    /// Upper bound on |f̂_window − f̂_all| for weights bounded by
    /// `max_abs_weight` (type docs, "Truncation").
    pub fn truncation_bound(&self, max_abs_weight: f64) -> f64 {
        2.0 * (self.len() - self.window_len) as f64 * KERNEL_CUTOFF * max_abs_weight
    }

    /// Evaluates the normalised basis ψ̄_i(φ) = ψ_i/Σψ at `phase` (any finite
    /// value, wrapped onto the circle) into `out`. No allocation.
    pub fn evaluate(&self, phase: f64, out: &mut BasisActivation) -> Result<(), StepError> {
        if !phase.is_finite() {
            return Err(StepError::NonFinitePhase { phase });
        }
        let n = self.len();
        let nearest = nearest_centre(phase, self.per_radian, n);
        let first = if self.window_len == n {
            0
        } else {
            (nearest + n - self.half_window) % n
        };
        let (sin_phi, cos_phi) = phase.sin_cos();
        out.basis_count = n;
        out.first = first;
        out.len = self.window_len;
        out.phase = phase;
        self.fill(
            sin_phi,
            cos_phi,
            nearest,
            first,
            &mut out.values[..self.window_len],
        );
        Ok(())
    }

    /// All N normalised kernels at `phase` (finite) into `out[..N]`; used at
    /// learning time, where exactness matters more than speed.
    pub(crate) fn evaluate_all(&self, phase: f64, out: &mut [f64]) {
        let n = self.len();
        let nearest = nearest_centre(phase, self.per_radian, n);
        let (sin_phi, cos_phi) = phase.sin_cos();
        self.fill(sin_phi, cos_phi, nearest, 0, &mut out[..n]);
    }

    /// Writes ψ̄ for kernels `first, first+1, …` (mod N) into `values`.
    fn fill(&self, sin_phi: f64, cos_phi: f64, nearest: usize, first: usize, values: &mut [f64]) {
        let n = self.len();
        let h = self.width;
        let cos_nearest = cos_phi * self.cos_centre[nearest] + sin_phi * self.sin_centre[nearest];
        // The window wraps at most once: [first, n) then [0, rest).
        let head = values.len().min(n - first);
        let (values_head, values_tail) = values.split_at_mut(head);
        let mut sum = 0.0;
        for (range, out) in [
            (first..first + head, values_head),
            (0..values_tail.len(), values_tail),
        ] {
            for ((v, c), s) in out
                .iter_mut()
                .zip(&self.cos_centre[range.clone()])
                .zip(&self.sin_centre[range])
            {
                // min(…, 0): a kernel tied with the nearest one by rounding
                // stays ≤ 1 even for enormous h.
                let exponent = (h * (cos_phi * c + sin_phi * s - cos_nearest)).min(0.0);
                *v = exponent.exp();
                sum += *v;
            }
        }
        // sum ≥ 1: the nearest kernel contributes exp(0).
        let inv_sum = sum.recip();
        for v in values.iter_mut() {
            *v *= inv_sum;
        }
    }
}

fn centre(i: usize, n: usize) -> f64 {
    TAU * i as f64 / n as f64
}

/// Index of the centre nearest to `phase` (any finite value).
fn nearest_centre(phase: f64, per_radian: f64, n: usize) -> usize {
    // `as i64` saturates for huge phases; the result is still a valid index.
    ((phase * per_radian).round() as i64).rem_euclid(n as i64) as usize
}

/// The normalised basis ψ̄_i(φ) at one phase, for the kernels of the window
/// around φ (see [`VonMisesBasis`]). Fixed size, no heap: evaluate once per leg
/// and tick with [`VonMisesBasis::evaluate`], then share it between the
/// leg's DMPs.
#[derive(Clone)]
pub struct BasisActivation {
    basis_count: usize,
    first: usize,
    len: usize,
    phase: f64,
    values: [f64; MAX_BASIS],
}

impl Default for BasisActivation {
    fn default() -> Self {
        Self::new()
    }
}

impl fmt::Debug for BasisActivation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("BasisActivation")
            .field("basis_count", &self.basis_count)
            .field("phase", &self.phase)
            .field("first", &self.first)
            .field("values", &self.window().1)
            .finish()
    }
}

impl BasisActivation {
    /// An activation of no basis (N = 0); any DMP rejects it until it is
    /// filled by [`VonMisesBasis::evaluate`].
    pub const fn new() -> Self {
        Self {
            basis_count: 0,
            first: 0,
            len: 0,
            phase: 0.0,
            values: [0.0; MAX_BASIS],
        }
    }

    /// The phase this activation was evaluated at.
    pub fn phase(&self) -> f64 {
        self.phase
    }

    /// N of the basis it was evaluated for.
    pub fn basis_count(&self) -> usize {
        self.basis_count
    }

    /// Index of the first kernel in the window and the normalised values
    /// ψ̄ of the window's kernels, in order (indices wrap modulo N).
    pub fn window(&self) -> (usize, &[f64]) {
        (self.first, &self.values[..self.len])
    }

    /// f̂(φ) = Σ ψ_i w_i / Σ ψ_i, the forcing term without the amplitude r.
    pub fn forcing(&self, weights: &[f64]) -> Result<f64, StepError> {
        let n = self.basis_count;
        if weights.len() != n || n == 0 {
            return Err(StepError::BasisMismatch {
                activation: n,
                weights: weights.len(),
            });
        }
        // Invariants set by `evaluate`: first < n, len <= n.
        let values = &self.values[..self.len];
        let head = values.len().min(n - self.first);
        let (v_head, v_tail) = values.split_at(head);
        let head_sum: f64 = v_head
            .iter()
            .zip(&weights[self.first..])
            .map(|(v, w)| v * w)
            .sum();
        let tail_sum: f64 = v_tail.iter().zip(weights).map(|(v, w)| v * w).sum();
        Ok(head_sum + tail_sum)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct evaluation of the definition, all kernels, no tricks.
    fn reference(n: usize, h: f64, phase: f64) -> Vec<f64> {
        let psi: Vec<f64> = (0..n)
            .map(|i| (h * ((phase - centre(i, n)).cos() - 1.0)).exp())
            .collect();
        let sum: f64 = psi.iter().sum();
        psi.iter().map(|p| p / sum).collect()
    }

    #[test]
    fn window_size_for_the_defaults() {
        let b = VonMisesBasis::new(50, 125.0);
        assert_eq!(b.window_len(), 13);
        // Wide kernels: the window covers everything.
        assert_eq!(VonMisesBasis::new(50, 10.0).window_len(), 50);
        assert_eq!(VonMisesBasis::new(1, 2.5).window_len(), 1);
    }

    #[test]
    fn windowed_forcing_matches_the_definition_within_the_bound() {
        for &(n, h) in &[
            (50usize, 125.0),
            (10, 25.0),
            (25, 62.5),
            (200, 500.0),
            (7, 3.0),
        ] {
            let basis = VonMisesBasis::new(n, h);
            let weights: Vec<f64> = (0..n).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
            let max_w = weights.iter().fold(0.0f64, |m, w| m.max(w.abs()));
            let mut act = BasisActivation::new();
            for k in 0..2000 {
                // Includes phases outside [0, 2π) and exactly on centres.
                let phase = -7.0 + 0.0071 * k as f64;
                basis.evaluate(phase, &mut act).unwrap();
                let got = act.forcing(&weights).unwrap();
                let want: f64 = reference(n, h, phase)
                    .iter()
                    .zip(&weights)
                    .map(|(p, w)| p * w)
                    .sum();
                // Truncation bound plus summation rounding (a few ulps of max|w|).
                let tol = basis.truncation_bound(max_w) + 1e-13 * max_w;
                assert!(
                    (got - want).abs() <= tol,
                    "n={n} h={h} phase={phase}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn normalised_basis_sums_to_one_and_full_evaluation_is_exact() {
        let basis = VonMisesBasis::new(50, 125.0);
        let mut all = [0.0; 50];
        basis.evaluate_all(1.234, &mut all);
        let r = reference(50, 125.0, 1.234);
        // The exponent h·(cos − 1) carries a rounding error of ~h·ε ≈ 3e-14.
        for (a, b) in all.iter().zip(&r) {
            assert!((a - b).abs() < 1e-13, "{a} vs {b}");
        }
        let mut act = BasisActivation::new();
        basis.evaluate(1.234, &mut act).unwrap();
        let s: f64 = act.window().1.iter().sum();
        assert!((s - 1.0).abs() < 1e-15);
    }

    #[test]
    fn narrow_kernels_do_not_underflow() {
        // exp(h(cos − 1)) underflows to 0 for every kernel between centres
        // when h is huge; the relative scaling keeps ψ̄ finite.
        let basis = VonMisesBasis::new(8, 1e12);
        let mut act = BasisActivation::new();
        basis.evaluate(0.3, &mut act).unwrap();
        let f = act
            .forcing(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
            .unwrap();
        // Nearest centre to 0.3 rad is c_0 = 0 → w_0.
        assert_eq!(f, 1.0);
    }

    #[test]
    fn bad_phase_and_mismatched_weights_are_errors() {
        let basis = VonMisesBasis::new(10, 25.0);
        let mut act = BasisActivation::new();
        assert!(matches!(
            basis.evaluate(f64::NAN, &mut act),
            Err(StepError::NonFinitePhase { .. })
        ));
        assert_eq!(
            act.forcing(&[0.0; 10]),
            Err(StepError::BasisMismatch {
                activation: 0,
                weights: 10
            })
        );
        basis.evaluate(0.0, &mut act).unwrap();
        assert_eq!(
            act.forcing(&[0.0; 9]),
            Err(StepError::BasisMismatch {
                activation: 10,
                weights: 9
            })
        );
    }
}

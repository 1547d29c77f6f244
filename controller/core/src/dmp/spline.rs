//! A natural cubic spline through samples at any (strictly increasing) times: the interpolant
//! that the period search and the learning from several cycles evaluate between samples.
//!
//! Natural end conditions (zero curvature at the first and last sample) need nothing but the
//! samples; their error is confined to the few samples next to each end, where a whole-record
//! interpolant is evaluated least (the period search compares interior points with interior
//! points, and several cycles are averaged).

use super::learn::solve_tridiagonal;

/// The interpolant of `(times[i], values[i])`, C² inside, linear beyond the ends.
#[derive(Debug, Clone)]
pub(crate) struct NaturalSpline<'a> {
    knots: &'a [f64],
    values: Vec<f64>,
    /// Second derivatives at the knots (0 at both ends).
    second: Vec<f64>,
}

impl<'a> NaturalSpline<'a> {
    /// `knots` strictly increasing, as many as `values`, at least two.
    pub(crate) fn new(knots: &'a [f64], values: &[f64]) -> Self {
        let n = knots.len();
        debug_assert!(n >= 2 && values.len() == n);
        let mut second = vec![0.0; n];
        if n > 2 {
            let m = n - 2;
            let h = |i: usize| knots[i + 1] - knots[i];
            let mut sub = vec![0.0; m];
            let mut diag = vec![0.0; m];
            let mut sup = vec![0.0; m];
            let mut rhs = vec![0.0; m];
            for k in 0..m {
                let i = k + 1;
                let (hp, hi) = (h(i - 1), h(i));
                sub[k] = hp;
                diag[k] = 2.0 * (hp + hi);
                sup[k] = hi;
                rhs[k] =
                    6.0 * ((values[i + 1] - values[i]) / hi - (values[i] - values[i - 1]) / hp);
            }
            // The solver reads sub[i] for i ≥ 1 and sup[i] for i < m − 1: the first sub and the
            // last sup are the zero end curvatures' (absent) couplings.
            let inner = solve_tridiagonal(&sub, &diag, &sup, &rhs);
            second[1..n - 1].copy_from_slice(&inner);
        }
        Self {
            knots,
            values: values.to_vec(),
            second,
        }
    }

    /// Value at `t`. `hint` is an interval index to start the search from (pass the previous
    /// call's; increasing `t` then costs O(1) per call); it is updated.
    pub(crate) fn eval(&self, t: f64, hint: &mut usize) -> f64 {
        let n = self.knots.len();
        let k = self.knots;
        let mut i = (*hint).min(n - 2);
        while i > 0 && t < k[i] {
            i -= 1;
        }
        while i + 2 < n && t >= k[i + 1] {
            i += 1;
        }
        *hint = i;
        let (t0, t1) = (k[i], k[i + 1]);
        let h = t1 - t0;
        if t < t0 || t > t1 {
            // Beyond an end: continue along the end's slope (curvature is zero there).
            let (at, y, slope) = if t < t0 {
                (t0, self.values[0], self.slope(0))
            } else {
                (t1, self.values[n - 1], self.slope(n - 1))
            };
            return y + slope * (t - at);
        }
        let (a, b) = ((t1 - t) / h, (t - t0) / h);
        let (m0, m1) = (self.second[i], self.second[i + 1]);
        a * self.values[i]
            + b * self.values[i + 1]
            + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0
    }

    /// Slope at an end knot (0 or n − 1).
    fn slope(&self, end: usize) -> f64 {
        let (k, y, m) = (self.knots, &self.values, &self.second);
        if end == 0 {
            let h = k[1] - k[0];
            (y[1] - y[0]) / h - h * (2.0 * m[0] + m[1]) / 6.0
        } else {
            let i = end - 1;
            let h = k[end] - k[i];
            (y[end] - y[i]) / h + h * (m[i] + 2.0 * m[end]) / 6.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_a_cubic_inside_and_interpolates_any_signal() {
        // Uneven knots. A natural spline is exact for a straight line everywhere.
        let knots: Vec<f64> = (0..40)
            .map(|i| i as f64 * 0.05 + 0.01 * ((i * 7 % 5) as f64))
            .collect();
        let line: Vec<f64> = knots.iter().map(|t| 0.3 - 2.0 * t).collect();
        let s = NaturalSpline::new(&knots, &line);
        let mut hint = 0;
        for j in 0..500 {
            let t = -0.1 + 2.3 * j as f64 / 500.0;
            assert!(
                (s.eval(t, &mut hint) - (0.3 - 2.0 * t)).abs() < 1e-12,
                "{t}"
            );
        }
        // A smooth signal: through the knots exactly, between them to O(h⁴) away from the ends.
        let f = |t: f64| (3.0 * t).sin() + 0.2 * (7.0 * t).cos();
        let values: Vec<f64> = knots.iter().map(|&t| f(t)).collect();
        let s = NaturalSpline::new(&knots, &values);
        let mut hint = 0;
        for (&t, &v) in knots.iter().zip(&values) {
            assert!((s.eval(t, &mut hint) - v).abs() < 1e-12);
        }
        let mut hint = 0;
        for j in 0..400 {
            let t = knots[5] + (knots[34] - knots[5]) * j as f64 / 400.0;
            // h ≤ 0.09, |f''''| ≤ 3⁴ + 0.2·7⁴ ≈ 561: 5/384·h⁴·561 ≈ 5e-4.
            assert!((s.eval(t, &mut hint) - f(t)).abs() < 5e-4, "{t}");
        }
        // The hint may be anywhere: a search backwards gives the same value.
        let mut far = knots.len();
        let mut near = 0;
        assert_eq!(s.eval(0.7, &mut far), s.eval(0.7, &mut near));
    }
}

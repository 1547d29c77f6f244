//! Formulation constants (α_z, β_z, N, h, α_g, α_r), their validation, and
//! the validated [`Formulation`] every other part of the module is built from.

use serde::{Deserialize, Serialize};

use super::basis::VonMisesBasis;

/// Largest number of basis functions N a formulation may have.
///
/// [`BasisActivation`](super::BasisActivation) is a fixed-size array of this
/// length so that evaluating the basis never allocates.
pub const MAX_BASIS: usize = 256;

/// The formulation's constants, as written in a model file or a config.
///
/// Build a [`Formulation`] from it to use it; that is where it is validated.
/// [`Default`] gives the documented defaults ([`crate::dmp`] docs, "Defaults").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DmpParams {
    /// α_z: damping gain of the transformation system (> 0).
    pub alpha_z: f64,
    /// β_z: spring gain relative to α_z (> 0); α_z/4 is critically damped.
    pub beta_z: f64,
    /// N: number of von Mises basis functions, 1..=[`MAX_BASIS`].
    pub basis_count: usize,
    /// h: width of every basis function, h_i = h (> 0).
    pub basis_width: f64,
    /// α_g: gain of the goal filter τ·ġ = α_g·(g_target − g) (> 0).
    pub alpha_g: f64,
    /// α_r: gain of the amplitude filter τ·ṙ = α_r·(r_target − r) (> 0).
    pub alpha_r: f64,
}

impl Default for DmpParams {
    fn default() -> Self {
        Self::with_basis_count(50)
    }
}

impl DmpParams {
    /// The defaults with `n` basis functions of width h = 2.5·n.
    pub fn with_basis_count(n: usize) -> Self {
        let alpha_z = 25.0;
        Self {
            alpha_z,
            beta_z: alpha_z / 4.0,
            basis_count: n,
            basis_width: 2.5 * n as f64,
            alpha_g: alpha_z / 2.0,
            alpha_r: alpha_z / 2.0,
        }
    }

    /// Checks every constant; the same check [`Formulation::new`] runs.
    pub fn validate(&self) -> Result<(), ParamsError> {
        if self.basis_count == 0 {
            return Err(ParamsError::NoBasis);
        }
        if self.basis_count > MAX_BASIS {
            return Err(ParamsError::TooManyBasis {
                found: self.basis_count,
                max: MAX_BASIS,
            });
        }
        for (name, value) in [
            ("alpha_z", self.alpha_z),
            ("beta_z", self.beta_z),
            ("basis_width", self.basis_width),
            ("alpha_g", self.alpha_g),
            ("alpha_r", self.alpha_r),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamsError::NotPositive { name, value });
            }
        }
        Ok(())
    }
}

/// An invalid formulation constant.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// N = 0.
    #[error("basis_count must be at least 1, got 0")]
    NoBasis,
    /// N > [`MAX_BASIS`].
    #[error("basis_count {found} exceeds the maximum of {max}")]
    TooManyBasis {
        /// The N asked for.
        found: usize,
        /// [`MAX_BASIS`].
        max: usize,
    },
    /// A gain or width that is zero, negative, NaN or infinite.
    #[error("{name} must be finite and greater than 0, got {value}")]
    NotPositive {
        /// Field name as in [`DmpParams`].
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
}

/// The gains the integrator needs, copied out of [`DmpParams`] so the
/// oscillator can carry them without the basis tables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Gains {
    /// α_z.
    pub alpha_z: f64,
    /// α_z·β_z, the spring constant in phase units.
    pub stiffness: f64,
    /// α_g.
    pub alpha_g: f64,
    /// α_r.
    pub alpha_r: f64,
}

impl Gains {
    /// Slowest decay rate of the homogeneous transformation system, per
    /// radian of phase: the smaller of the two eigenvalues' |Re λ|.
    pub fn slowest_decay(&self) -> f64 {
        let half = 0.5 * self.alpha_z;
        let disc = half * half - self.stiffness;
        if disc > 0.0 {
            // Overdamped: λ = −a/2 ± √disc; write the slow one without cancellation.
            self.stiffness / (half + disc.sqrt())
        } else {
            half
        }
    }
}

/// A validated formulation: constants plus the precomputed basis tables.
///
/// All DMPs of a model share one formulation (same α_z, β_z, N, h, α_g,
/// α_r); create it once at start-up and borrow it.
#[derive(Debug, Clone, PartialEq)]
pub struct Formulation {
    params: DmpParams,
    basis: VonMisesBasis,
}

impl Formulation {
    /// Validates `params` and precomputes the basis.
    pub fn new(params: DmpParams) -> Result<Self, ParamsError> {
        params.validate()?;
        Ok(Self {
            basis: VonMisesBasis::new(params.basis_count, params.basis_width),
            params,
        })
    }

    /// The constants this formulation was built from.
    pub fn params(&self) -> &DmpParams {
        &self.params
    }

    /// The N von Mises basis functions.
    pub fn basis(&self) -> &VonMisesBasis {
        &self.basis
    }

    /// N.
    pub fn basis_count(&self) -> usize {
        self.params.basis_count
    }

    pub(crate) fn gains(&self) -> Gains {
        Gains {
            alpha_z: self.params.alpha_z,
            stiffness: self.params.alpha_z * self.params.beta_z,
            alpha_g: self.params.alpha_g,
            alpha_r: self.params.alpha_r,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_documented_ones() {
        let p = DmpParams::default();
        assert_eq!(p.alpha_z, 25.0);
        assert_eq!(p.beta_z, 6.25);
        assert_eq!(p.basis_count, 50);
        assert_eq!(p.basis_width, 125.0);
        assert_eq!(p.alpha_g, 12.5);
        assert_eq!(p.alpha_r, 12.5);
        assert!(Formulation::new(p).is_ok());
    }

    #[test]
    fn invalid_constants_are_typed_errors() {
        let ok = DmpParams::default();
        let cases = [
            (
                DmpParams {
                    basis_count: 0,
                    ..ok
                },
                ParamsError::NoBasis,
            ),
            (
                DmpParams {
                    basis_count: MAX_BASIS + 1,
                    ..ok
                },
                ParamsError::TooManyBasis {
                    found: MAX_BASIS + 1,
                    max: MAX_BASIS,
                },
            ),
            (
                DmpParams {
                    alpha_z: -1.0,
                    ..ok
                },
                ParamsError::NotPositive {
                    name: "alpha_z",
                    value: -1.0,
                },
            ),
            (
                DmpParams { beta_z: 0.0, ..ok },
                ParamsError::NotPositive {
                    name: "beta_z",
                    value: 0.0,
                },
            ),
            (
                DmpParams {
                    basis_width: f64::INFINITY,
                    ..ok
                },
                ParamsError::NotPositive {
                    name: "basis_width",
                    value: f64::INFINITY,
                },
            ),
            (
                DmpParams {
                    alpha_r: -0.5,
                    ..ok
                },
                ParamsError::NotPositive {
                    name: "alpha_r",
                    value: -0.5,
                },
            ),
        ];
        for (params, expected) in cases {
            assert_eq!(Formulation::new(params).unwrap_err(), expected);
        }
        // NaN compares unequal to itself, so check the variant by field name.
        let nan = DmpParams {
            alpha_g: f64::NAN,
            ..ok
        };
        assert!(matches!(
            Formulation::new(nan),
            Err(ParamsError::NotPositive {
                name: "alpha_g",
                ..
            })
        ));
    }

    #[test]
    fn slowest_decay_matches_the_eigenvalues() {
        // Critically damped: double eigenvalue −α_z/2.
        let g = Formulation::new(DmpParams::default()).unwrap().gains();
        assert_eq!(g.slowest_decay(), 12.5);
        // Overdamped α=10, k=9: λ = −1, −9.
        let g = Gains {
            alpha_z: 10.0,
            stiffness: 9.0,
            alpha_g: 1.0,
            alpha_r: 1.0,
        };
        assert!((g.slowest_decay() - 1.0).abs() < 1e-15);
    }
}

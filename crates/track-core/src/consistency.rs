//! Filter consistency: NEES and NIS and their chi-square acceptance intervals.

use nalgebra::SVector;
use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::linalg::{Real, SmallCholesky, to_f64};
use crate::{Error, Gaussian, Result};

/// The normalised estimation error squared `(x - m)ᵀ P⁻¹ (x - m)` of a belief against the
/// truth: chi-square with `S` degrees of freedom when the filter is consistent.
///
/// # Errors
///
/// [`Error::NotPositiveDefinite`] when the covariance is singular; [`Error::NonFinite`]
/// for a non-finite truth.
///
/// # References
///
/// Y. Bar-Shalom, X. R. Li, T. Kirubarajan, *Estimation with Applications to Tracking and
/// Navigation*, Wiley 2001, section 5.4.
pub fn nees<T: Real, const S: usize>(
    estimate: &Gaussian<T, S>,
    truth: &SVector<T, S>,
) -> Result<T> {
    if truth.iter().any(|x| !x.is_finite()) {
        return Err(Error::NonFinite {
            what: "true state",
            index: truth.iter().position(|x| !x.is_finite()).unwrap_or(0),
        });
    }
    let chol = SmallCholesky::new(&estimate.cov).ok_or(Error::NotPositiveDefinite {
        matrix: "estimate covariance",
        step: None,
    })?;
    Ok(chol.mahalanobis(&(truth - estimate.mean)))
}

/// The two-sided acceptance interval of the average of `runs` independent chi-square
/// statistics with `dof` degrees of freedom each, at probability `confidence`.
///
/// # Math
///
/// ```text
/// runs · mean ~ χ²(runs · dof)
/// [lo, hi] = [χ²⁻¹((1 - c)/2), χ²⁻¹((1 + c)/2)] / runs
/// ```
///
/// (Bar-Shalom, Li and Kirubarajan 2001, section 5.4.2.)
///
/// # Errors
///
/// [`Error::InvalidParameter`] for `runs = 0`, `dof <= 0` or `confidence` outside (0, 1).
pub fn chi_square_interval(dof: f64, runs: usize, confidence: f64) -> Result<(f64, f64)> {
    if runs == 0 {
        return Err(Error::InvalidParameter {
            name: "runs",
            value: 0.0,
            reason: "must be >= 1",
        });
    }
    if !(dof.is_finite() && dof > 0.0) {
        return Err(Error::InvalidParameter {
            name: "dof",
            value: dof,
            reason: "must be finite and > 0",
        });
    }
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(Error::InvalidParameter {
            name: "confidence",
            value: confidence,
            reason: "must be in (0, 1)",
        });
    }
    let total = dof * runs as f64;
    let chi = ChiSquared::new(total).map_err(|_| Error::InvalidParameter {
        name: "dof",
        value: total,
        reason: "chi-square degrees of freedom must be > 0",
    })?;
    let lo = chi.inverse_cdf((1.0 - confidence) / 2.0) / runs as f64;
    let hi = chi.inverse_cdf((1.0 + confidence) / 2.0) / runs as f64;
    Ok((lo, hi))
}

/// Average NEES of many beliefs against their truths, with the chi-square interval of
/// [`chi_square_interval`] at `confidence`: whether a filter is consistent over a set of
/// Monte Carlo runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsistencyCheck {
    /// The average statistic.
    pub mean: f64,
    /// The number of statistics averaged.
    pub count: usize,
    /// The lower end of the acceptance interval.
    pub lower: f64,
    /// The upper end of the acceptance interval.
    pub upper: f64,
}

impl ConsistencyCheck {
    /// Averages `values`, each chi-square with `dof` degrees of freedom under the model.
    ///
    /// # Errors
    ///
    /// As [`chi_square_interval`]; [`Error::EmptySequence`] for no values.
    pub fn new<T: Real>(values: &[T], dof: f64, confidence: f64) -> Result<Self> {
        if values.is_empty() {
            return Err(Error::EmptySequence {
                what: "consistency statistics",
            });
        }
        let mean = values.iter().map(|&v| to_f64(v)).sum::<f64>() / values.len() as f64;
        let (lower, upper) = chi_square_interval(dof, values.len(), confidence)?;
        Ok(Self {
            mean,
            count: values.len(),
            lower,
            upper,
        })
    }

    /// Averages statistics with their own degrees of freedom (the NIS of fixes with lost
    /// components has fewer): `Σ values ~ χ²(Σ dofs)`, so the interval is that of the sum,
    /// divided by the number of statistics. Statistics with zero degrees of freedom (lost
    /// fixes) are left out.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for slices of different lengths;
    /// [`Error::EmptySequence`] when no statistic has a degree of freedom; as
    /// [`chi_square_interval`] for a bad confidence.
    pub fn with_dofs<T: Real>(values: &[T], dofs: &[usize], confidence: f64) -> Result<Self> {
        if values.len() != dofs.len() {
            return Err(Error::DimensionMismatch {
                what: "degrees of freedom per statistic",
                expected: values.len(),
                found: dofs.len(),
            });
        }
        let (mut sum, mut total_dof, mut count) = (0.0, 0usize, 0usize);
        for (&v, &d) in values.iter().zip(dofs) {
            if d > 0 {
                sum += to_f64(v);
                total_dof += d;
                count += 1;
            }
        }
        if count == 0 {
            return Err(Error::EmptySequence {
                what: "consistency statistics",
            });
        }
        let (lo, hi) = chi_square_interval(total_dof as f64, 1, confidence)?;
        Ok(Self {
            mean: sum / count as f64,
            count,
            lower: lo / count as f64,
            upper: hi / count as f64,
        })
    }

    /// The NIS check of a batch filter run: the innovations of a consistent filter are
    /// white, so the sum of all NIS is `χ²(number of observed components)`.
    ///
    /// # Errors
    ///
    /// As [`ConsistencyCheck::with_dofs`].
    pub fn of_nis<T: Real, const S: usize>(
        output: &crate::FilterOutput<T, S>,
        confidence: f64,
    ) -> Result<Self> {
        Self::with_dofs(&output.nis, &output.observed, confidence)
    }

    /// Whether the average lies inside its interval.
    pub fn is_consistent(&self) -> bool {
        self.mean >= self.lower && self.mean <= self.upper
    }
}

//! The Gaussian state that goes into and comes out of every filter step.

use nalgebra::{SMatrix, SVector};

use crate::Result;
use crate::linalg::{Real, check_covariance, check_finite};

/// A Gaussian belief `N(mean, cov)` over an `S`-dimensional state.
///
/// For the paper's target the state is `(p1, p2, v1, v2)`: positions in metres, then
/// velocities in m/s. The fields are public so that results can be read and moved freely;
/// [`Gaussian::new`] checks a belief built from user data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaussian<T: Real, const S: usize> {
    /// The mean.
    pub mean: SVector<T, S>,
    /// The covariance (symmetric positive semi-definite).
    pub cov: SMatrix<T, S, S>,
}

impl<T: Real, const S: usize> Gaussian<T, S> {
    /// A checked Gaussian.
    ///
    /// # Errors
    ///
    /// [`crate::Error::NonFinite`] for a non-finite entry,
    /// [`crate::Error::NotSymmetric`] or [`crate::Error::NotPositiveSemiDefinite`] for a
    /// covariance that is not one.
    pub fn new(mean: SVector<T, S>, cov: SMatrix<T, S, S>) -> Result<Self> {
        check_finite(&mean, "mean")?;
        check_covariance(&cov, "covariance")?;
        Ok(Self { mean, cov })
    }

    /// The standard deviations `sqrt(diag(cov))`.
    pub fn std_dev(&self) -> SVector<T, S> {
        self.cov.diagonal().map(|v| v.max(T::zero()).sqrt())
    }

    /// Checks this belief as [`Gaussian::new`] does.
    ///
    /// # Errors
    ///
    /// As [`Gaussian::new`].
    pub fn validate(&self) -> Result<()> {
        check_finite(&self.mean, "mean")?;
        check_covariance(&self.cov, "covariance")
    }
}

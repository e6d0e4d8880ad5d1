//! The Rauch-Tung-Striebel smoother.

use nalgebra::SMatrix;

use crate::filter::{BeliefKind, FilterOutput, KalmanFilter, StepModels, check_belief};
use crate::linalg::check_finite_scalar;
use crate::linalg::{Real, SmallCholesky, symmetrise};
use crate::{Error, Gaussian, Result};

/// The smoothed beliefs `x_{k|n}` for `k = 0..n` (index 0 is the prior's state `x_0`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Smoothed<T: Real, const S: usize> {
    /// `states[k] = x_{k|n}`, `k = 0..n`.
    pub states: Vec<Gaussian<T, S>>,
}

impl<T: Real, const S: usize> Smoothed<T, S> {
    /// Room for `n` steps (and `x_0`), to be filled by [`KalmanFilter::smooth_into`]
    /// without allocating.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            states: Vec::with_capacity(n + 1),
        }
    }
}

impl<T: Real, const S: usize, const M: usize> KalmanFilter<'_, T, S, M> {
    /// The RTS smoother over the output of [`KalmanFilter::filter`].
    ///
    /// # Math
    ///
    /// ```text
    /// G_k     = P_{k|k} Tᵀ P_{k+1|k}⁻¹                         (Cholesky solve)
    /// m_{k|n} = m_{k|k} + G_k (m_{k+1|n} - m_{k+1|k})
    /// P_{k|n} = (I - G_k T) P_{k|k} (I - G_k T)ᵀ + G_k (Q + P_{k+1|n}) G_kᵀ
    /// ```
    ///
    /// The covariance is the Joseph-like form, equal in exact arithmetic to the textbook
    /// `P_{k|k} + G_k (P_{k+1|n} - P_{k+1|k}) G_kᵀ` but free of its catastrophic
    /// cancellation when the radar noise is tiny and the prior huge.
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for an empty output; the errors of
    /// [`FilterOutput::validate`] for an output whose fields were edited into an
    /// inconsistent shape; [`Error::NotPositiveDefinite`] when a predicted covariance is
    /// singular (a model with no process noise on some direction and a prior without
    /// uncertainty there); [`Error::NonFinite`] when the smoothed state overflows.
    ///
    /// # References
    ///
    /// H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates of linear
    /// dynamic systems", AIAA Journal 3(8), 1965.
    pub fn smooth(&self, filtered: &FilterOutput<T, S>) -> Result<Smoothed<T, S>> {
        let mut out = Smoothed::with_capacity(filtered.len());
        self.smooth_into(filtered, &mut out)?;
        Ok(out)
    }

    /// [`KalmanFilter::smooth`] into a caller-owned output.
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::smooth`].
    pub fn smooth_into(
        &self,
        filtered: &FilterOutput<T, S>,
        out: &mut Smoothed<T, S>,
    ) -> Result<()> {
        smooth_steps(&self.model(), filtered, out)
    }
}

impl<T: Real, const S: usize, const M: usize> KalmanFilter<'_, T, S, M> {
    /// The smoother gain `G = P_{k|k} Tᵀ P_{k+1|k}⁻¹` (a Cholesky solve), as used by
    /// [`KalmanFilter::smooth`] and by backward samplers.
    ///
    /// # Errors
    ///
    /// [`Error::NotPositiveDefinite`] when the predicted covariance is singular.
    pub fn smoother_gain(
        &self,
        filtered: &Gaussian<T, S>,
        predicted: &Gaussian<T, S>,
    ) -> Result<SMatrix<T, S, S>> {
        smoother_gain(self.model(), filtered, predicted).ok_or(Error::NotPositiveDefinite {
            matrix: "predicted covariance",
            step: None,
        })
    }

    /// One backward step of the RTS smoother: `x_{k|n}` from the filtered `x_{k|k}`, the
    /// predicted `x_{k+1|k}` and the smoothed `x_{k+1|n}` (for fixed-lag smoothing and
    /// custom loops; the formulas are those of [`KalmanFilter::smooth`]).
    ///
    /// # Errors
    ///
    /// [`Error::NotPositiveDefinite`] when the predicted covariance is singular.
    #[inline]
    pub fn smooth_step(
        &self,
        filtered: &Gaussian<T, S>,
        predicted: &Gaussian<T, S>,
        next: &Gaussian<T, S>,
    ) -> Result<Gaussian<T, S>> {
        smooth_step(self.model(), filtered, predicted, next).ok_or(Error::NotPositiveDefinite {
            matrix: "predicted covariance",
            step: None,
        })
    }
}

/// The RTS smoother with one model per step, matching [`crate::filter_steps`]:
/// `models.at(k)` carries `x_{k-1}` to `x_k`. Known inputs need nothing more: they are in
/// the filter's predicted means `m_{k+1|k} = T m_{k|k} + b_{k+1}`, which the backward
/// pass reads (the gains do not depend on them), so an output of the filter with inputs
/// smooths with or without them here.
///
/// # Errors
///
/// As [`KalmanFilter::smooth`], and [`Error::DimensionMismatch`] when the models cover
/// fewer steps than the output has.
pub fn smooth_steps<T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>>(
    models: &Ms,
    filtered: &FilterOutput<T, S>,
    out: &mut Smoothed<T, S>,
) -> Result<()> {
    out.states.clear();
    let n = filtered.len();
    if n == 0 {
        return Err(Error::EmptySequence {
            what: "filter output",
        });
    }
    if let Some(m) = models.steps()
        && m < n
    {
        return Err(Error::DimensionMismatch {
            what: "per-step models",
            expected: n,
            found: m,
        });
    }
    // The fields are public: an edited output must give an error, not a panic on an
    // index or silently wrong numbers. The shape first, the entries of each step as the
    // loop reaches them (checked there, they overlap the latency-bound recursion), the
    // predicted covariances' definiteness decided by the gain's factor.
    filtered.check_shape()?;
    let result = smooth_checked(models, filtered, out);
    if result.is_err() {
        out.states.clear();
    }
    result
}

fn smooth_checked<T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>>(
    models: &Ms,
    filtered: &FilterOutput<T, S>,
    out: &mut Smoothed<T, S>,
) -> Result<()> {
    let n = filtered.len();
    let (Some(prior), Some(last)) = (filtered.prior, filtered.last()) else {
        return Err(Error::EmptySequence {
            what: "filter output",
        });
    };
    check_belief(&prior, BeliefKind::Prior, 0)?;
    check_belief(last, BeliefKind::Filtered, n)?;
    check_finite_scalar(filtered.log_likelihood, "filter output log-likelihood")?;
    // Fill back to front: states[k] for k = n down to 0, then reverse.
    out.states.push(*last);
    let mut next = *last;
    for k in (0..n).rev() {
        let f = if k == 0 {
            &prior
        } else {
            &filtered.filtered[k - 1]
        };
        let p = &filtered.predicted[k];
        // The entries this step reads (the prior and x_{n|n} were checked above), and
        // step k + 1's scalars.
        check_belief(p, BeliefKind::PredictedSymmetric, k + 1)?;
        if k > 0 {
            check_belief(f, BeliefKind::Filtered, k)?;
        }
        filtered.check_scalars(k + 1)?;
        let model = models.at(k + 1);
        let s = smooth_step(model, f, p, &next).ok_or(Error::NotPositiveDefinite {
            matrix: "predicted covariance",
            step: Some(k + 1),
        })?;
        // Valid but huge inputs (entries near 1e300) can overflow: an error, not NaN.
        if !s
            .mean
            .iter()
            .chain(s.cov.iter())
            .fold(true, |ok, x| ok & x.is_finite())
        {
            return Err(Error::NonFinite {
                what: "smoothed state (the inputs overflow)",
                index: k,
            });
        }
        out.states.push(s);
        next = s;
    }
    out.states.reverse();
    Ok(())
}

/// One backward step: `x_{k|n}` from `x_{k|k}`, `x_{k+1|k}` and `x_{k+1|n}`.
#[inline]
pub(crate) fn smooth_step<T: Real, const S: usize, const M: usize>(
    model: &crate::LinearGaussian<T, S, M>,
    filtered: &Gaussian<T, S>,
    predicted: &Gaussian<T, S>,
    next: &Gaussian<T, S>,
) -> Option<Gaussian<T, S>> {
    let gain = smoother_gain(model, filtered, predicted)?;
    let mean = filtered.mean + gain * (next.mean - predicted.mean);
    let a = SMatrix::<T, S, S>::identity() - model.times_transition(&gain);
    let cov = a * filtered.cov * a.transpose()
        + gain * (model.process_cov() + next.cov) * gain.transpose();
    Some(Gaussian {
        mean,
        cov: symmetrise(&cov),
    })
}

/// `G = P_{k|k} Tᵀ P_{k+1|k}⁻¹`, by a Cholesky solve of `P_{k+1|k} Gᵀ = T P_{k|k}`.
#[inline]
pub(crate) fn smoother_gain<T: Real, const S: usize, const M: usize>(
    model: &crate::LinearGaussian<T, S, M>,
    filtered: &Gaussian<T, S>,
    predicted: &Gaussian<T, S>,
) -> Option<SMatrix<T, S, S>> {
    let chol = SmallCholesky::new(&predicted.cov)?;
    let tp = model.transition_times(&filtered.cov);
    Some(chol.solve(&tp).transpose())
}

//! Filters and smoothers for a nonlinear observation `y = h(x) + v` on the linear
//! dynamics of the target: the extended (EKF), iterated extended (IEKF) and unscented
//! (UKF) Kalman filters, the extended and unscented RTS smoothers.

use nalgebra::{SMatrix, SVector};

use crate::filter::{FilterOutput, StepModels, predict};
use crate::forecast::forecast_steps;
use crate::linalg::{Real, SmallCholesky, c, symmetrise, to_f64};
use crate::model::LinearGaussian;
use crate::observation::Observation;
use crate::smoother::{Smoothed, smooth_steps};
use crate::{Error, Fix, Forecast, Gaussian, Result, Update};

/// `ln(2π)`.
pub(crate) const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// The scaled sigma points of Wan and van der Merwe (2000): `alpha` spreads them,
/// `beta` weights the centre in the covariance (2 is optimal for a Gaussian), `kappa` is
/// the secondary scaling.
///
/// # Math
///
/// With `n = S` states, `λ = α² (n + κ) - n` and `L` the lower Cholesky factor of `P`:
///
/// ```text
/// X_0 = m,   X_i = m + √(n+λ) L_i,   X_{n+i} = m - √(n+λ) L_i      (i = 1..n)
/// Wm_0 = λ / (n+λ),   Wc_0 = Wm_0 + 1 - α² + β,   W_i = 1 / (2 (n+λ))
/// ```
///
/// The default `α = 1, β = 2, κ = 0` gives `λ = 0`: the centre has mean weight 0 and
/// every weight is non-negative, so the sigma-point covariances are positive
/// semi-definite. The often-quoted `α = 1e-3` puts a weight of about `-10⁶` on the
/// centre, which cancels catastrophically in floating point; it is accepted.
///
/// # References
///
/// E. A. Wan and R. van der Merwe, "The unscented Kalman filter for nonlinear
/// estimation", IEEE AS-SPCC 2000; S. J. Julier, "The scaled unscented transformation",
/// ACC 2002.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SigmaPoints<T> {
    /// The spread `α` (> 0).
    pub alpha: T,
    /// The prior-knowledge weight `β` (2 for a Gaussian).
    pub beta: T,
    /// The secondary scaling `κ` (`n + κ > 0`).
    pub kappa: T,
}

impl<T: Real> Default for SigmaPoints<T> {
    fn default() -> Self {
        Self {
            alpha: T::one(),
            beta: c(2.0),
            kappa: T::zero(),
        }
    }
}

/// The resolved weights of [`SigmaPoints`] for `n` states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SigmaWeights<T> {
    /// `√(n + λ)`, the factor of the Cholesky columns.
    pub scale: T,
    /// The centre's mean weight `Wm_0`.
    pub mean0: T,
    /// The centre's covariance weight `Wc_0`.
    pub cov0: T,
    /// Every other point's weight `W_i` (mean and covariance).
    pub other: T,
}

impl<T: Real> SigmaPoints<T> {
    /// The weights for `n` states.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a non-finite parameter, `α <= 0` or `n + κ <= 0`.
    pub fn weights(&self, n: usize) -> Result<SigmaWeights<T>> {
        for (name, v) in [
            ("ukf alpha", self.alpha),
            ("ukf beta", self.beta),
            ("ukf kappa", self.kappa),
        ] {
            if !v.is_finite() {
                return Err(Error::InvalidParameter {
                    name,
                    value: to_f64(v),
                    reason: "must be finite",
                });
            }
        }
        if self.alpha <= T::zero() {
            return Err(Error::InvalidParameter {
                name: "ukf alpha",
                value: to_f64(self.alpha),
                reason: "must be > 0",
            });
        }
        let nt: T = c(n as f64);
        if nt + self.kappa <= T::zero() {
            return Err(Error::InvalidParameter {
                name: "ukf kappa",
                value: to_f64(self.kappa),
                reason: "the state size plus kappa must be > 0",
            });
        }
        let a2 = self.alpha * self.alpha;
        let n_lambda = a2 * (nt + self.kappa);
        let lambda = n_lambda - nt;
        let mean0 = lambda / n_lambda;
        Ok(SigmaWeights {
            scale: n_lambda.sqrt(),
            mean0,
            cov0: mean0 + T::one() - a2 + self.beta,
            other: T::one() / (c::<T>(2.0) * n_lambda),
        })
    }
}

/// The iterated EKF's stopping rule: at most `max_iterations` Gauss-Newton steps, fewer
/// when a step moves the state by at most `tolerance · max(1, ‖x‖∞)` (max norm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iterations<T> {
    /// The most relinearisations (>= 1; 1 is the EKF).
    pub max_iterations: usize,
    /// The relative step below which the iteration stops (>= 0).
    pub tolerance: T,
}

impl<T: Real> Default for Iterations<T> {
    fn default() -> Self {
        Self {
            max_iterations: 20,
            tolerance: c(1e-10),
        }
    }
}

/// How a nonlinear observation is linearised in the update.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Linearisation<T> {
    /// The extended Kalman filter: `h` linearised at the predicted mean.
    Extended,
    /// The iterated EKF (Gauss-Newton on the posterior mode, Bell and Cathey 1993).
    Iterated(Iterations<T>),
    /// The unscented Kalman filter with scaled sigma points.
    Unscented(SigmaPoints<T>),
}

impl<T: Real> Default for Linearisation<T> {
    /// The UKF with the default sigma points (`swarm-mission track`'s default).
    fn default() -> Self {
        Self::Unscented(SigmaPoints::default())
    }
}

/// A [`Linearisation`] with its parameters checked and the weights resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Method<T> {
    Extended,
    Iterated(Iterations<T>),
    Unscented(SigmaWeights<T>),
}

impl<T: Real> Linearisation<T> {
    fn resolve(&self, n: usize) -> Result<Method<T>> {
        Ok(match *self {
            Self::Extended => Method::Extended,
            Self::Iterated(it) => {
                if it.max_iterations == 0 {
                    return Err(Error::InvalidParameter {
                        name: "iekf max_iterations",
                        value: 0.0,
                        reason: "must be >= 1",
                    });
                }
                if !it.tolerance.is_finite() || it.tolerance < T::zero() {
                    return Err(Error::InvalidParameter {
                        name: "iekf tolerance",
                        value: to_f64(it.tolerance),
                        reason: "must be finite and >= 0",
                    });
                }
                Method::Iterated(it)
            }
            Self::Unscented(p) => Method::Unscented(p.weights(n)?),
        })
    }
}

/// A filter for a nonlinear observation over the linear dynamics of a borrowed model,
/// in the shape of [`crate::KalmanFilter`]: the state goes in and comes out.
///
/// The dynamics are those of `dynamics` (its `T` and `Q`; its own observation is not
/// used), so predictions and forecasts are exactly the Kalman filter's; the update is
/// the EKF's, the IEKF's or the UKF's ([`Linearisation`]).
///
/// # Math
///
/// ```text
/// predict:  m⁻ = T m,  P⁻ = T P Tᵀ + Q                                (exact)
/// EKF:      H = ∂h(m⁻),  ν = y ⊖ h(m⁻),  S = H P⁻ Hᵀ + R,  K = P⁻ Hᵀ S⁻¹
///           m = m⁻ + K ν,  P = (I - K H) P⁻ (I - K H)ᵀ + K R Kᵀ         (Joseph)
/// IEKF:     x_0 = m⁻;  H_i = ∂h(x_i),  ν_i = (y ⊖ h(x_i)) - H_i (m⁻ - x_i),
///           x_{i+1} = m⁻ + K_i ν_i, until the step is below the tolerance;
///           m, P as the EKF's with the last H_i, K_i
/// UKF:      sigma points X of (m⁻, P⁻) (lower Cholesky factor), Y = h(X),
///           ŷ = Σ Wm Y (circular for angles),  S = Σ Wc (Y ⊖ ŷ)(Y ⊖ ŷ)ᵀ + R,
///           C = Σ Wc (X - m⁻)(Y ⊖ ŷ)ᵀ,  K = C S⁻¹,  ν = y ⊖ ŷ,
///           m = m⁻ + K ν,  P = P⁻ - K S Kᵀ
/// ln p(y) ≈ -½ (m_obs ln 2π + ln det S + νᵀ S⁻¹ ν)      (observed components only)
/// ```
///
/// `⊖` is [`Observation::residual`]: angle components wrapped into `(-π, π]`. Lost
/// components are removed from `ν`, `S` and the gain as in the linear filter. On a
/// linear observation all three updates are the Kalman filter's (to rounding; the IEKF
/// converges in one step).
///
/// # References
///
/// A. H. Jazwinski, *Stochastic processes and filtering theory*, 1970 (EKF);
/// B. M. Bell and F. W. Cathey, "The iterated Kalman filter update as a Gauss-Newton
/// method", IEEE TAC 38(2), 1993; E. A. Wan and R. van der Merwe, "The unscented Kalman
/// filter for nonlinear estimation", IEEE AS-SPCC 2000; S. Särkkä, "Unscented
/// Rauch-Tung-Striebel smoother", IEEE TAC 53(3), 2008.
#[derive(Debug, Clone, Copy)]
pub struct NonlinearFilter<'a, T: Real, const S: usize, const MD: usize, const M: usize, O> {
    dynamics: &'a LinearGaussian<T, S, MD>,
    observation: &'a O,
    linearisation: Linearisation<T>,
    method: Method<T>,
}

impl<'a, T: Real, const S: usize, const MD: usize, const M: usize, O: Observation<T, S, M>>
    NonlinearFilter<'a, T, S, MD, M, O>
{
    /// A filter over the dynamics of `dynamics`, observed through `observation`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for bad sigma-point or iteration parameters.
    pub fn new(
        dynamics: &'a LinearGaussian<T, S, MD>,
        observation: &'a O,
        linearisation: Linearisation<T>,
    ) -> Result<Self> {
        Ok(Self {
            dynamics,
            observation,
            linearisation,
            method: linearisation.resolve(S)?,
        })
    }

    /// The dynamics model.
    pub fn dynamics(&self) -> &'a LinearGaussian<T, S, MD> {
        self.dynamics
    }

    /// The observation model.
    pub fn observation(&self) -> &'a O {
        self.observation
    }

    /// The linearisation in use.
    pub fn linearisation(&self) -> Linearisation<T> {
        self.linearisation
    }

    /// One prediction `x_{k|k-1}` from `x_{k-1|k-1}` (the Kalman filter's).
    #[inline(always)]
    pub fn predict(&self, state: &Gaussian<T, S>) -> Gaussian<T, S> {
        predict(self.dynamics, state)
    }

    /// One measurement update of the predicted belief `prior` with `fix`.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite observed component or an overflowing
    /// result; [`Error::NotPositiveDefinite`] when the innovation covariance (or, for the
    /// UKF, the predicted covariance) cannot be factored; the observation's errors
    /// ([`Error::ObservationUndefined`] at range zero).
    #[inline(always)]
    pub fn update(&self, prior: &Gaussian<T, S>, fix: &Fix<T, M>) -> Result<Update<T, S, M>> {
        update::<T, S, M, O, true>(self.observation, &self.method, prior, fix, None)
    }

    /// [`NonlinearFilter::update`] returning only the posterior: the log-likelihood term
    /// (its logarithm) is not computed, as [`crate::KalmanFilter::update_lean`]. The
    /// posterior is the one [`NonlinearFilter::update`] returns, bit for bit, and so are
    /// the errors (a lost fix returns `prior`).
    ///
    /// # Errors
    ///
    /// As [`NonlinearFilter::update`].
    #[inline(always)]
    pub fn update_lean(&self, prior: &Gaussian<T, S>, fix: &Fix<T, M>) -> Result<Gaussian<T, S>> {
        update::<T, S, M, O, false>(self.observation, &self.method, prior, fix, None)
            .map(|u| u.posterior)
    }

    /// Predict then [`NonlinearFilter::update_lean`]: the step of a tracker's hot loop,
    /// when the log-likelihood is not wanted. Bit for bit the posterior of
    /// [`NonlinearFilter::step`], with its errors (`tests/nonlinear_structured.rs`).
    ///
    /// # Errors
    ///
    /// As [`NonlinearFilter::update`].
    #[inline(always)]
    pub fn step_lean(&self, state: &Gaussian<T, S>, fix: &Fix<T, M>) -> Result<Gaussian<T, S>> {
        self.update_lean(&self.predict(state), fix)
    }

    /// The number of Gauss-Newton steps the IEKF's update of `prior` with `fix` takes:
    /// `Some(i)` with `1 <= i <= max_iterations` (the step whose move was within the
    /// tolerance, or the last allowed), `Some(0)` for a wholly lost fix (no update),
    /// `None` for the EKF and UKF (not iterated). The update itself is
    /// [`NonlinearFilter::update`]'s: with the batch filter's predicted beliefs
    /// (`FilterOutput::predicted`) this gives the count of each step of a run.
    ///
    /// # Errors
    ///
    /// As [`NonlinearFilter::update`].
    pub fn iterations(&self, prior: &Gaussian<T, S>, fix: &Fix<T, M>) -> Result<Option<usize>> {
        let Method::Iterated(it) = &self.method else {
            return Ok(None);
        };
        if let Some(i) = fix.first_non_finite() {
            return Err(Error::NonFinite {
                what: "fix",
                index: i,
            });
        }
        let observed = fix.observed_count();
        if observed == 0 {
            return Ok(Some(0));
        }
        iterated_update::<T, S, M, O, true>(self.observation, it, prior, fix, observed, None)
            .map(|(_, n)| Some(n))
    }

    /// Predict then update.
    ///
    /// # Errors
    ///
    /// As [`NonlinearFilter::update`].
    #[inline(always)]
    pub fn step(&self, state: &Gaussian<T, S>, fix: &Fix<T, M>) -> Result<Update<T, S, M>> {
        self.update(&self.predict(state), fix)
    }

    /// The batch filter over fixes `y_1..y_n` from the prior of `x_0`.
    ///
    /// # Errors
    ///
    /// As [`filter_nonlinear_steps`].
    pub fn filter(
        &self,
        prior: &Gaussian<T, S>,
        fixes: &[Fix<T, M>],
    ) -> Result<FilterOutput<T, S>> {
        let mut out = FilterOutput::with_capacity(fixes.len());
        self.filter_into(prior, fixes, &mut out)?;
        Ok(out)
    }

    /// [`NonlinearFilter::filter`] into a caller-owned output.
    ///
    /// # Errors
    ///
    /// As [`filter_nonlinear_steps`].
    pub fn filter_into(
        &self,
        prior: &Gaussian<T, S>,
        fixes: &[Fix<T, M>],
        out: &mut FilterOutput<T, S>,
    ) -> Result<()> {
        filter_with(
            &self.dynamics,
            self.observation,
            &self.method,
            prior,
            fixes,
            out,
        )
    }

    /// The smoother matching the filter: the extended RTS smoother for the EKF and IEKF,
    /// the unscented RTS smoother for the UKF (see [`smooth_nonlinear_steps`]).
    ///
    /// # Errors
    ///
    /// As [`smooth_nonlinear_steps`].
    pub fn smooth(&self, filtered: &FilterOutput<T, S>) -> Result<Smoothed<T, S>> {
        let mut out = Smoothed::with_capacity(filtered.len());
        smooth_with(&self.dynamics, &self.method, filtered, &mut out)?;
        Ok(out)
    }

    /// The forecast after the last step of a batch run (the Kalman filter's: the
    /// dynamics are linear).
    ///
    /// # Errors
    ///
    /// As [`crate::KalmanFilter::forecast_after`].
    pub fn forecast_after(
        &self,
        output: &FilterOutput<T, S>,
        horizon: usize,
    ) -> Result<Forecast<T, S>> {
        let last = output.last().ok_or(Error::EmptySequence {
            what: "filter output",
        })?;
        forecast_steps(&self.dynamics, output.len(), last, horizon)
    }
}

/// The batch nonlinear filter with one dynamics model per step (irregular intervals):
/// `models.at(k)` carries `x_{k-1}` to `x_k`; every fix is observed through
/// `observation`.
///
/// # Errors
///
/// [`Error::EmptySequence`] for no fixes; [`Error::DimensionMismatch`] when the models
/// cover fewer steps than there are fixes; [`Error::InvalidParameter`] for bad
/// linearisation parameters; the prior's checks as in [`crate::KalmanFilter::filter`];
/// the errors of [`NonlinearFilter::update`] with the step (an observation's own error,
/// such as range zero, inside [`Error::AtStep`]).
pub fn filter_nonlinear_steps<
    T: Real,
    const S: usize,
    const MD: usize,
    const M: usize,
    Ms: StepModels<T, S, MD>,
    O: Observation<T, S, M>,
>(
    models: &Ms,
    observation: &O,
    linearisation: Linearisation<T>,
    prior: &Gaussian<T, S>,
    fixes: &[Fix<T, M>],
    out: &mut FilterOutput<T, S>,
) -> Result<()> {
    let method = linearisation.resolve(S)?;
    filter_with(models, observation, &method, prior, fixes, out)
}

/// The smoother matching a nonlinear filter run, with one dynamics model per step.
///
/// - [`Linearisation::Extended`] and [`Linearisation::Iterated`]: the extended RTS
///   smoother. With linear dynamics its Jacobian is `T` itself, so it is exactly
///   [`crate::smooth_steps`] on the filter's output.
/// - [`Linearisation::Unscented`]: the unscented RTS smoother (Särkkä 2008), which
///   redraws sigma points from each filtered belief and propagates them through the
///   dynamics:
///
/// ```text
/// X = σ(m_k, P_k),  X' = T X,  m⁻ = Σ Wm X',  P⁻ = Σ Wc (X' - m⁻)(X' - m⁻)ᵀ + Q
/// D = Σ Wc (X - m_k)(X' - m⁻)ᵀ,  G = D (P⁻)⁻¹                   (Cholesky solve)
/// m_{k|n} = m_k + G (m_{k+1|n} - m⁻),  P_{k|n} = P_k + G (P_{k+1|n} - P⁻) Gᵀ
/// ```
///
/// With linear dynamics it equals the RTS smoother in exact arithmetic (the unscented
/// transform of a linear map is exact); in floating point the two agree to rounding.
///
/// # Errors
///
/// [`Error::EmptySequence`] for an empty output; [`Error::InvalidParameter`] for bad
/// parameters; the shape and entry checks of [`FilterOutput::validate`]; for the
/// unscented smoother [`Error::NotPositiveDefinite`] (with the step) when a filtered
/// covariance cannot be factored into sigma points or a predicted one is singular;
/// otherwise the errors of [`crate::smooth_steps`].
///
/// # References
///
/// H. E. Rauch, F. Tung, C. T. Striebel, AIAA Journal 3(8), 1965; S. Särkkä,
/// "Unscented Rauch-Tung-Striebel smoother", IEEE TAC 53(3), 2008.
pub fn smooth_nonlinear_steps<
    T: Real,
    const S: usize,
    const MD: usize,
    Ms: StepModels<T, S, MD>,
>(
    models: &Ms,
    linearisation: Linearisation<T>,
    filtered: &FilterOutput<T, S>,
    out: &mut Smoothed<T, S>,
) -> Result<()> {
    let method = linearisation.resolve(S)?;
    smooth_with(models, &method, filtered, out)
}

fn filter_with<
    T: Real,
    const S: usize,
    const MD: usize,
    const M: usize,
    Ms: StepModels<T, S, MD>,
    O: Observation<T, S, M>,
>(
    models: &Ms,
    observation: &O,
    method: &Method<T>,
    prior: &Gaussian<T, S>,
    fixes: &[Fix<T, M>],
    out: &mut FilterOutput<T, S>,
) -> Result<()> {
    out.clear();
    if fixes.is_empty() {
        return Err(Error::EmptySequence { what: "fixes" });
    }
    if let Some(n) = models.steps()
        && n < fixes.len()
    {
        return Err(Error::DimensionMismatch {
            what: "per-step models",
            expected: fixes.len(),
            found: n,
        });
    }
    models.at(1).check_prior(prior)?;
    let result = (|| {
        out.prior = Some(*prior);
        let mut state = *prior;
        let mut total = T::zero();
        for (i, fix) in fixes.iter().enumerate() {
            let k = i + 1;
            let predicted = predict(models.at(k), &state);
            let u = update::<T, S, M, O, true>(observation, method, &predicted, fix, Some(k))?;
            total += u.log_likelihood;
            out.predicted.push(predicted);
            out.filtered.push(u.posterior);
            out.log_likelihood_terms.push(u.log_likelihood);
            out.nis.push(u.nis);
            out.observed.push(u.observed);
            state = u.posterior;
        }
        out.log_likelihood = total;
        Ok(())
    })();
    if result.is_err() {
        out.clear();
    }
    result
}

fn smooth_with<T: Real, const S: usize, const MD: usize, Ms: StepModels<T, S, MD>>(
    models: &Ms,
    method: &Method<T>,
    filtered: &FilterOutput<T, S>,
    out: &mut Smoothed<T, S>,
) -> Result<()> {
    match method {
        Method::Extended | Method::Iterated(_) => smooth_steps(models, filtered, out),
        Method::Unscented(w) => {
            let r = smooth_unscented(models, w, filtered, out);
            if r.is_err() {
                out.states.clear();
            }
            r
        }
    }
}

fn smooth_unscented<T: Real, const S: usize, const MD: usize, Ms: StepModels<T, S, MD>>(
    models: &Ms,
    w: &SigmaWeights<T>,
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
    filtered.validate()?;
    let (Some(prior), Some(last)) = (filtered.prior, filtered.last()) else {
        return Err(Error::EmptySequence {
            what: "filter output",
        });
    };
    out.states.push(*last);
    let mut next = *last;
    for k in (0..n).rev() {
        let f = if k == 0 {
            &prior
        } else {
            &filtered.filtered[k - 1]
        };
        let model = models.at(k + 1);
        let (center, others) =
            sigma_points(f, w).ok_or_else(|| not_pd("filtered covariance", k))?;
        let t = model.transition();
        let center_f = t * center;
        let others_f: [[SVector<T, S>; S]; 2] = [
            std::array::from_fn(|i| t * others[0][i]),
            std::array::from_fn(|i| t * others[1][i]),
        ];
        let flat_f = others_f.as_flattened();
        let flat = others.as_flattened();
        let mut m_pred = center_f * w.mean0;
        for x in flat_f {
            m_pred += x * w.other;
        }
        let d0 = center_f - m_pred;
        let mut p_pred = d0 * d0.transpose() * w.cov0 + model.process_cov();
        let mut cross = (center - f.mean) * d0.transpose() * w.cov0;
        for (x, xf) in flat.iter().zip(flat_f) {
            let dx = x - f.mean;
            let dxf = xf - m_pred;
            p_pred += dxf * dxf.transpose() * w.other;
            cross += dx * dxf.transpose() * w.other;
        }
        let p_pred = symmetrise(&p_pred);
        let chol =
            SmallCholesky::new(&p_pred).ok_or_else(|| not_pd("predicted covariance", k + 1))?;
        // G = D P⁻⁻¹: P⁻ Gᵀ = Dᵀ.
        let gain = chol.solve(&cross.transpose()).transpose();
        let mean = f.mean + gain * (next.mean - m_pred);
        let cov = symmetrise(&(f.cov + gain * (next.cov - p_pred) * gain.transpose()));
        if !mean
            .iter()
            .chain(cov.iter())
            .fold(true, |ok, x| ok & x.is_finite())
        {
            return Err(Error::NonFinite {
                what: "smoothed state (the inputs overflow)",
                index: k,
            });
        }
        let s = Gaussian { mean, cov };
        out.states.push(s);
        next = s;
    }
    out.states.reverse();
    Ok(())
}

fn not_pd(matrix: &'static str, step: usize) -> Error {
    Error::NotPositiveDefinite {
        matrix,
        step: Some(step),
    }
}

/// The `2 S` non-central sigma points: `[plus, minus]`.
type SigmaSpread<T, const S: usize> = [[SVector<T, S>; S]; 2];

/// The sigma points of `g`: the centre, then `[plus, minus]` with
/// `X_{±i} = m ± scale L_i` (`L` the lower Cholesky factor), or `None` when the
/// covariance is not numerically positive definite.
#[inline]
fn sigma_points<T: Real, const S: usize>(
    g: &Gaussian<T, S>,
    w: &SigmaWeights<T>,
) -> Option<(SVector<T, S>, SigmaSpread<T, S>)> {
    let chol = SmallCholesky::new(&g.cov)?;
    let l = chol.l() * w.scale;
    let plus = std::array::from_fn(|i| g.mean + l.column(i));
    let minus = std::array::from_fn(|i| g.mean - l.column(i));
    Some((g.mean, [plus, minus]))
}

/// The sigma points of `(m, P)` with the weights of `points` for `S` states, as the UKF
/// draws them: the centre first, then `m + √(n+λ) L_i` for `i = 1..S`, then
/// `m - √(n+λ) L_i` (`L` the lower Cholesky factor), the order of filterpy's
/// `MerweScaledSigmaPoints`.
///
/// # Errors
///
/// As [`SigmaPoints::weights`]; [`Error::NotPositiveDefinite`] when `P` cannot be
/// factored.
pub fn sigma_points_of<T: Real, const S: usize>(
    belief: &Gaussian<T, S>,
    points: &SigmaPoints<T>,
) -> Result<(Vec<SVector<T, S>>, SigmaWeights<T>)> {
    let w = points.weights(S)?;
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some((center, others)) = sigma_points(belief, &w) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "covariance of the sigma points",
            step: None,
        });
    };
    let mut v = Vec::with_capacity(2 * S + 1);
    v.push(center);
    v.extend_from_slice(others.as_flattened());
    Ok((v, w))
}

pub(crate) fn at_step(step: Option<usize>, e: Error) -> Error {
    match step {
        Some(step) => Error::AtStep {
            step,
            source: Box::new(e),
        },
        None => e,
    }
}

/// The update; with `SCORE = false` the log-likelihood term is left at zero (its
/// logarithm skipped), the posterior and the errors unchanged ([`finish`]). An
/// observation reading only leading state components ([`Observation::leading_states`]
/// `< S`) takes the structured updates of [`crate::hot::nonlinear`]. Inlined into
/// each step (issue 17, task N: out of line, its `Update` went back through memory).
#[inline(always)]
fn update<T: Real, const S: usize, const M: usize, O: Observation<T, S, M>, const SCORE: bool>(
    observation: &O,
    method: &Method<T>,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    if let Some(i) = fix.first_non_finite() {
        return Err(Error::NonFinite {
            what: "fix",
            index: step.unwrap_or(i),
        });
    }
    let observed = fix.observed_count();
    if observed == 0 {
        return Ok(Update {
            posterior: *prior,
            innovation: SVector::zeros(),
            innovation_cov: SMatrix::zeros(),
            nis: T::zero(),
            log_likelihood: T::zero(),
            observed: 0,
        });
    }
    let r = observation.noise_cov();
    let leading = observation.leading_states();
    match method {
        Method::Extended => {
            // A full fix of an observation that recasts it as a fix of the positions
            // (issue 17, task R: the linear structured update with `ν'`, `R'`).
            if leading == M
                && M < S
                && fix.is_full()
                && let Some(pf) = observation
                    .position_fix(&prior.mean, fix.value())
                    .map_err(|e| at_step(step, e))?
            {
                return crate::hot::nonlinear::extended_position_fix::<T, S, M, SCORE>(
                    prior, &pf, r, fix, step,
                );
            }
            // One call for both (issue 17: `RangeBearing` shares the offset and range).
            let (y_hat, h) = observation
                .measure_with_jacobian(&prior.mean)
                .map_err(|e| at_step(step, e))?;
            let innovation = observation.residual(fix.value(), &y_hat);
            if let Some(u) = crate::hot::nonlinear::extended::<T, S, M, SCORE>(
                prior, &h, r, innovation, fix, observed, step, leading,
            ) {
                u
            } else {
                linearised_update::<T, S, M, SCORE>(prior, &h, r, innovation, fix, observed, step)
            }
        }
        Method::Iterated(it) => {
            iterated_update::<T, S, M, O, SCORE>(observation, it, prior, fix, observed, step)
                .map(|(u, _)| u)
        }
        Method::Unscented(w) => {
            if let Some(u) = crate::hot::nonlinear::unscented::<T, S, M, O, SCORE>(
                observation,
                w,
                prior,
                fix,
                observed,
                step,
                leading,
            ) {
                u
            } else {
                unscented_update::<T, S, M, O, SCORE>(observation, w, prior, fix, observed, step)
            }
        }
    }
}

/// The IEKF update (Bell and Cathey 1993) and the number of Gauss-Newton steps it took
/// (the last one the converged or the `max_iterations`-th), for an observed fix.
#[inline]
fn iterated_update<
    T: Real,
    const S: usize,
    const M: usize,
    O: Observation<T, S, M>,
    const SCORE: bool,
>(
    observation: &O,
    it: &Iterations<T>,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Result<(Update<T, S, M>, usize)> {
    let r = observation.noise_cov();
    let leading = observation.leading_states();
    let mut x = prior.mean;
    let mut last = None;
    for i in 0..it.max_iterations {
        let (y_hat, h) = observation
            .measure_with_jacobian(&x)
            .map_err(|e| at_step(step, e))?;
        let innovation = observation.residual(fix.value(), &y_hat) - h * (prior.mean - x);
        let u = if let Some(u) = crate::hot::nonlinear::extended::<T, S, M, SCORE>(
            prior, &h, r, innovation, fix, observed, step, leading,
        ) {
            u?
        } else {
            linearised_update::<T, S, M, SCORE>(prior, &h, r, innovation, fix, observed, step)?
        };
        let next = u.posterior.mean;
        let moved = (next - x).amax();
        let converged = moved <= it.tolerance * T::one().max(x.amax());
        x = next;
        last = Some((u, i + 1));
        if converged {
            break;
        }
    }
    // max_iterations >= 1 was checked when the method was resolved.
    last.ok_or(Error::InvalidParameter {
        name: "iekf max_iterations",
        value: 0.0,
        reason: "must be >= 1",
    })
}

/// The EKF update with Jacobian `h` (at the linearisation point), for the already formed
/// innovation; lost components masked.
#[allow(clippy::too_many_arguments)]
#[inline]
fn linearised_update<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    prior: &Gaussian<T, S>,
    h: &SMatrix<T, M, S>,
    r: &SMatrix<T, M, M>,
    mut innovation: SVector<T, M>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    let p = &prior.cov;
    let mut pht: SMatrix<T, S, M> = p * h.transpose();
    let mut s: SMatrix<T, M, M> = h * pht + r;
    mask(fix, &mut innovation, &mut pht, &mut s);
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some(chol) = SmallCholesky::new(&s) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step,
        });
    };
    let gain: SMatrix<T, S, M> = chol.solve(&pht.transpose()).transpose();
    let mean = prior.mean + gain * innovation;
    // Joseph: (I - K H) P (I - K H)ᵀ + K R Kᵀ, evaluated as the linear filter's dense
    // path does (`joseph_from`: L P - F Kᵀ on the upper triangle, mirrored, with
    // L P = P - K (H P), F = (L P) Hᵀ - K R; issue 17: 208 multiplications to 100);
    // a lost component's gain column is zero, so its row of H and its entries of R drop
    // out.
    let lp = p - gain * pht.transpose();
    let cov = crate::filter::joseph_from(&lp, &(lp * h.transpose() - gain * r), &gain);
    finish::<T, S, M, SCORE>(mean, cov, innovation, s, &chol, fix, observed, step)
}

#[inline]
fn unscented_update<
    T: Real,
    const S: usize,
    const M: usize,
    O: Observation<T, S, M>,
    const SCORE: bool,
>(
    observation: &O,
    w: &SigmaWeights<T>,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some((center, others)) = sigma_points(prior, w) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "predicted covariance",
            step,
        });
    };
    let mut ys = [[SVector::<T, M>::zeros(); S]; 2];
    let y0 = observation
        .measure_around(&center, others.as_flattened(), ys.as_flattened_mut())
        .map_err(|e| at_step(step, e))?;
    let flat_y = ys.as_flattened();
    let y_hat = observation.weighted_mean(&y0, w.mean0, flat_y, w.other);
    let d0 = observation.residual(&y0, &y_hat);
    let mut s = d0 * d0.transpose() * w.cov0 + observation.noise_cov();
    // The centre's state deviation is exactly zero: no term in the cross-covariance.
    let mut cross = SMatrix::<T, S, M>::zeros();
    for (x, y) in others.as_flattened().iter().zip(flat_y) {
        let dy = observation.residual(y, &y_hat);
        s += dy * dy.transpose() * w.other;
        cross += (x - prior.mean) * dy.transpose() * w.other;
    }
    let mut s = symmetrise(&s);
    let mut innovation = observation.residual(fix.value(), &y_hat);
    mask(fix, &mut innovation, &mut cross, &mut s);
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some(chol) = SmallCholesky::new(&s) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step,
        });
    };
    let gain: SMatrix<T, S, M> = chol.solve(&cross.transpose()).transpose();
    let mean = prior.mean + gain * innovation;
    // P - (K S) Kᵀ on the upper triangle, mirrored (exactly symmetric).
    let ks = gain * s;
    let mut cov = prior.cov;
    for j in 0..S {
        for l in 0..M {
            let kjl = gain[(j, l)];
            for i in 0..=j {
                cov[(i, j)] -= ks[(i, l)] * kjl;
            }
        }
    }
    crate::filter::mirror_upper(&mut cov);
    finish::<T, S, M, SCORE>(mean, cov, innovation, s, &chol, fix, observed, step)
}

/// Reduces to the observed rows: a lost component gets a zero innovation, a zero column
/// in the cross-covariance and a unit, uncorrelated row in `S`, so its gain column is
/// zero and it adds nothing to `ln det S` or `νᵀ S⁻¹ ν` (as in the linear filter).
#[inline]
pub(crate) fn mask<T: Real, const S: usize, const M: usize>(
    fix: &Fix<T, M>,
    innovation: &mut SVector<T, M>,
    cross: &mut SMatrix<T, S, M>,
    s: &mut SMatrix<T, M, M>,
) {
    if fix.is_full() {
        return;
    }
    let obs = fix.observed();
    for j in 0..M {
        if !obs[j] {
            innovation[j] = T::zero();
            cross.column_mut(j).fill(T::zero());
            s.row_mut(j).fill(T::zero());
            s.column_mut(j).fill(T::zero());
            s[(j, j)] = T::one();
        }
    }
}

/// The update's scalars and its overflow check: the NIS, the log-likelihood term (zero
/// without `SCORE`), the error for a result that is not finite, and `S` with its lost
/// components' unit rows returned to zeros. The two variants reject the same updates:
/// with the factor's diagonal finite and positive, `ln det S` is finite, so the term is
/// finite exactly when the NIS is (as [`crate::filter`]'s `score_or_overflow`; the sums
/// of the two checks can differ only where they pass 1e307); the posterior's entries are
/// tested for finiteness ([`all_finite`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn finish<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    mean: SVector<T, S>,
    cov: SMatrix<T, S, S>,
    innovation: SVector<T, M>,
    s: SMatrix<T, M, M>,
    chol: &SmallCholesky<T, M>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    let nis = chol.mahalanobis(&innovation);
    let (ln_det, factor_finite) = if SCORE {
        (chol.ln_determinant(), true)
    } else {
        (T::zero(), (nis + chol.diagonal_sum()).is_finite())
    };
    finish_with::<T, S, M, SCORE>(
        mean,
        cov,
        innovation,
        s,
        nis,
        ln_det,
        factor_finite,
        fix,
        observed,
        step,
    )
}

/// [`finish`] from the NIS and `ln det S` however they were formed (the factor's, or
/// the closed-form `2 x 2` inverse's of `crate::fusion::spd_inverse_2x2`): the term
/// `-½ (m ln 2π + ln det S + NIS)` with `SCORE` (`ln_det` is read only then), the
/// overflow check (also `finite`, the caller's own), `S` with its lost components' unit
/// rows returned to zeros. One tail for every update of this module and of
/// [`crate::hot::nonlinear`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn finish_with<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    mean: SVector<T, S>,
    cov: SMatrix<T, S, S>,
    innovation: SVector<T, M>,
    mut s: SMatrix<T, M, M>,
    nis: T,
    ln_det: T,
    finite: bool,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    let state = Gaussian { mean, cov };
    let (log_likelihood, finite) = if SCORE {
        let ll = -(c::<T>(observed as f64 * LN_2PI) + ln_det + nis) * c(0.5);
        (ll, finite & ll.is_finite() & all_finite(&state))
    } else {
        (T::zero(), finite & nis.is_finite() & all_finite(&state))
    };
    if !finite {
        return Err(Error::NonFinite {
            what: "filtered state (a fix too large to condition on)",
            index: step.unwrap_or(0),
        });
    }
    if !fix.is_full() {
        let obs = fix.observed();
        for j in 0..M {
            if !obs[j] {
                s[(j, j)] = T::zero();
            }
        }
    }
    Ok(Update {
        posterior: state,
        innovation,
        innovation_cov: s,
        nis,
        log_likelihood,
        observed,
    })
}

/// Whether the mean and the covariance's upper triangle are finite, for [`finish`]'s
/// overflow check. The updates form the covariance exactly symmetric (upper triangle
/// mirrored), so its lower triangle repeats the upper one: 10 entries of a 4x4
/// covariance, not 16 (issue 17). Each entry tested (`|x| < ∞`, no short circuit), not
/// summed: no chain of additions at the end of the step (task R), and no false alarm
/// from a sum that overflows. (Measured and not kept: `Σ x · 0` over the entries in two
/// interleaved sums, which the compiler left as a loop: 1228 instructions per EKF step
/// against 771; in four partial sums over the same entries, unrolled, 748 / 670 (lean)
/// against 771 / 681, but no faster in wall time, the lean EKF step 1.46-1.59x against
/// 1.40-1.43x in the same A/B rounds.)
#[inline(always)]
pub(crate) fn all_finite<T: Real, const S: usize>(g: &Gaussian<T, S>) -> bool {
    let mut ok = true;
    for i in 0..S {
        ok &= g.mean[i].is_finite();
    }
    for j in 0..S {
        for i in 0..=j {
            ok &= g.cov[(i, j)].is_finite();
        }
    }
    ok
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix4, Vector4};

    use super::all_finite;
    use crate::Gaussian;

    /// `all_finite` is false for an infinite or NaN value in any single entry of the mean
    /// or the covariance's upper triangle (the lower one mirrors it), and true for finite
    /// entries up to `f64::MAX` (where a sum of the entries, the check before, overflows:
    /// the negative control).
    #[test]
    fn all_finite_tests_every_entry() {
        let big = Gaussian {
            mean: Vector4::repeat(f64::MAX),
            cov: Matrix4::repeat(-f64::MAX),
        };
        assert!(all_finite(&big));
        assert!(!(big.mean.sum() + big.cov.sum()).is_finite());
        for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            for k in 0..20 {
                let mut g = Gaussian {
                    mean: Vector4::new(1.0, -2.0, 3.0, 0.0),
                    cov: Matrix4::identity(),
                };
                if k < 4 {
                    g.mean[k] = bad;
                } else {
                    // Column-major: entry (i, j) with i <= j is read, the rest mirrored.
                    let (i, j) = ((k - 4) % 4, (k - 4) / 4);
                    g.cov[(i.min(j), i.max(j))] = bad;
                }
                assert!(!all_finite(&g), "entry {k}: {bad}");
            }
        }
    }
}

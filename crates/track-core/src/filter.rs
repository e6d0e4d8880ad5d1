//! The Kalman filter (paper eq. 7) and the batch filter over a sequence of fixes.

use nalgebra::{SMatrix, SVector};

use crate::linalg::{
    Real, SmallCholesky, c, check_covariance, check_finite, check_finite_scalar, check_symmetric,
    symmetrise,
};
use crate::model::LinearGaussian;
use crate::{Error, Fix, Gaussian, Result};

/// How the filtered covariance is formed after a fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CovarianceUpdate {
    /// Joseph's form `(I - K C) P (I - K C)^T + K R K^T` (the default).
    ///
    /// How it is evaluated: for a `C` that selects components (the paper's radar, full
    /// or partial fixes) as `(L P) Lᵀ + K R Kᵀ`, symmetrised; for a dense `C` as
    /// [`CovarianceUpdate::JosephUpper`] does, and a general `T`'s prediction on the
    /// upper triangle (since issue 14: the same form with a quarter fewer operations;
    /// the selecting path keeps its rounding, on which the default run's published
    /// numbers rest).
    ///
    /// What holds for the computed matrix (tested in `tests/joseph.rs`):
    ///
    /// - it is exactly symmetric: averaged with its transpose, bit for bit;
    /// - in exact arithmetic it is positive semi-definite for *any* gain (two congruences
    ///   of covariances), so an error `δ` in the computed gain only adds the PSD term
    ///   `δ S δ^T`: unlike the short form, it is insensitive to the gain's rounding to
    ///   first order;
    /// - in floating point (unit roundoff `u`, 1.1e-16 for `f64`) it is not positive
    ///   semi-definite by construction: its products (`K (C P)` and the like) round at
    ///   the scale of `P`, and its smallest eigenvalue lies within about
    ///   `u max|P_ij| (1 + max|K_ij|)^2` of the exact posterior's (measured at most 1.11
    ///   times that, tested at 2). So it is positive definite whenever the exact
    ///   posterior's smallest eigenvalue exceeds twice that bound, which for a position
    ///   fix means a radar variance `R` above about `2 u max|P_ij| (1 + max|K_ij|)^2`;
    ///   with `R` below it, a slightly negative eigenvalue can appear (observed in `f32`
    ///   with `R` of `1e-9 max|P_ij|`: up to 0.4 % of random cases), as with any form.
    #[default]
    Joseph,
    /// The short form `P - K S K^T`: cheaper, first-order sensitive to the gain's
    /// rounding, and it loses accuracy and definiteness when `R` is tiny relative to `P`
    /// (in random `f32` cases with `R` down to `1e-9 max|P_ij|`, about 15 % of results
    /// for full fixes and 3 % for partial ones were indefinite, against at most 0.4 % for
    /// Joseph).
    Standard,
    /// The square-root (array) form: the covariance is carried as a factor `L` with
    /// `L Lᵀ = P` and updated by orthogonal transformations, so every covariance it forms
    /// is a Gram matrix, positive semi-definite whatever the rounding (where Joseph's can
    /// lose definiteness: `tests/square_root.rs`). The batch filter carries the factor
    /// from step to step; a single [`KalmanFilter::update`] factors its prior first. For
    /// the factors themselves: [`crate::SquareRootFilter`].
    SquareRoot,
    /// Joseph's form, as [`CovarianceUpdate::Joseph`], evaluated with fewer operations:
    /// `(I - K C) P (I - K C)ᵀ + K R Kᵀ = L P - F Kᵀ` with `L P = P - K C P` and
    /// `F = (L P) Cᵀ - K R` on the upper triangle, mirrored, and a general `T`'s
    /// `T P Tᵀ + Q` on the upper triangle, mirrored (the paper's kinematic `T` keeps
    /// `Joseph`'s prediction, which already is).
    ///
    /// The same guarantees as `Joseph` (an identity in the gain, so insensitive to its
    /// rounding to first order; accurate where the short form cancels; exactly symmetric
    /// outputs, within the same eigenvalue bound; the same checks and errors), tested
    /// beside it in `tests/joseph.rs`, `tests/consistency.rs` and `tests/joseph_upper.rs`;
    /// the same results up to rounding, not bit for bit. For a dense `C` it is what
    /// `Joseph` computes, bit for bit (the prediction is the same for every `T`); it differs from `Joseph` only for
    /// a `C` that selects components, where it is not the default because the default's
    /// numbers (the README's default run) would move. A 4x2 step executes about a
    /// quarter fewer instructions than `Joseph`'s selecting path
    /// (`docs/benchmarks/track-core.md`, "Kalman step against the hand-written
    /// filter").
    JosephUpper,
}

/// The result of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Update<T: Real, const S: usize, const M: usize> {
    /// The filtered belief `x_{k|k}`.
    pub posterior: Gaussian<T, S>,
    /// The innovation `ν = y - C x_{k|k-1}`; zero in lost components.
    pub innovation: SVector<T, M>,
    /// The innovation covariance `S = C P C^T + R` over the observed components; the rows
    /// and columns of lost components are zero.
    pub innovation_cov: SMatrix<T, M, M>,
    /// The normalised innovation squared `ν^T S^{-1} ν`, chi-square with
    /// [`Update::observed`] degrees of freedom under the model.
    pub nis: T,
    /// `ln N(y_obs; C_obs x_{k|k-1}, S_obs)`, counting only the observed components
    /// (zero for a lost fix).
    pub log_likelihood: T,
    /// The number of observed components.
    pub observed: usize,
}

/// The output of the batch filter over `n` fixes: `predicted[k-1] = x_{k|k-1}` and
/// `filtered[k-1] = x_{k|k}` for `k = 1..n`, after the prior `x_0`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FilterOutput<T: Real, const S: usize> {
    /// The prior `x_0 ~ N(m0, P0)`.
    pub prior: Option<Gaussian<T, S>>,
    /// `x_{k|k-1}`, `k = 1..n`.
    pub predicted: Vec<Gaussian<T, S>>,
    /// `x_{k|k}`, `k = 1..n`.
    pub filtered: Vec<Gaussian<T, S>>,
    /// The log-likelihood term of each step (zero where the fix was lost).
    pub log_likelihood_terms: Vec<T>,
    /// The NIS of each step (zero where the fix was lost).
    pub nis: Vec<T>,
    /// The number of observed components of each step.
    pub observed: Vec<usize>,
    /// The total log-likelihood `ln p(y_{1:n})`.
    pub log_likelihood: T,
}

impl<T: Real, const S: usize> FilterOutput<T, S> {
    /// An empty output with room for `n` steps, to be filled by
    /// [`KalmanFilter::filter_into`] without allocating.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            prior: None,
            predicted: Vec::with_capacity(n),
            filtered: Vec::with_capacity(n),
            log_likelihood_terms: Vec::with_capacity(n),
            nis: Vec::with_capacity(n),
            observed: Vec::with_capacity(n),
            log_likelihood: T::zero(),
        }
    }

    /// The number of steps.
    pub fn len(&self) -> usize {
        self.filtered.len()
    }

    /// Whether there are no steps.
    pub fn is_empty(&self) -> bool {
        self.filtered.is_empty()
    }

    /// The last filtered belief `x_{n|n}` (the present, `t_p = n`).
    pub fn last(&self) -> Option<&Gaussian<T, S>> {
        self.filtered.last()
    }

    /// Checks that this output is one the smoother can trust: what the filter writes, or a
    /// hand-edited copy that kept its shape. The smoother makes the same checks, step by
    /// step as it goes.
    ///
    /// - a prior whenever there are steps, and `predicted`, `log_likelihood_terms`, `nis`
    ///   and `observed` as long as `filtered`;
    /// - every mean, log-likelihood term, NIS value and the total finite;
    /// - every covariance finite, symmetric and positive semi-definite, to the rounding
    ///   tolerance of [`crate::check_covariance`].
    ///
    /// It does not check that the entries are the filter's recursion of each other (a
    /// consistent but different output is smoothed as given).
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for steps without a prior; [`Error::DimensionMismatch`]
    /// for a field of the wrong length; [`Error::AtStep`] (step 0 for the prior, `k` for
    /// `predicted[k-1]`, `filtered[k-1]` and the scalars of step `k`) around
    /// [`Error::NonFinite`], [`Error::NotSymmetric`] or [`Error::NotPositiveSemiDefinite`];
    /// [`Error::NonFinite`] for a non-finite total log-likelihood.
    pub fn validate(&self) -> Result<()> {
        self.check_shape()?;
        if let Some(prior) = &self.prior {
            check_belief(prior, BeliefKind::Prior, 0)?;
        }
        for k in 1..=self.len() {
            check_belief(&self.predicted[k - 1], BeliefKind::Predicted, k)?;
            check_belief(&self.filtered[k - 1], BeliefKind::Filtered, k)?;
            self.check_scalars(k)?;
        }
        check_finite_scalar(self.log_likelihood, "filter output log-likelihood")
    }

    /// The lengths and the prior's presence, as [`FilterOutput::validate`] checks them.
    pub(crate) fn check_shape(&self) -> Result<()> {
        let n = self.filtered.len();
        let lengths = [
            ("filter output predicted states", self.predicted.len()),
            (
                "filter output log-likelihood terms",
                self.log_likelihood_terms.len(),
            ),
            ("filter output NIS values", self.nis.len()),
            ("filter output observed counts", self.observed.len()),
        ];
        for (what, found) in lengths {
            if found != n {
                return Err(Error::DimensionMismatch {
                    what,
                    expected: n,
                    found,
                });
            }
        }
        if self.prior.is_none() && n > 0 {
            return Err(Error::EmptySequence {
                what: "filter output prior",
            });
        }
        Ok(())
    }

    /// The log-likelihood term and NIS of step `k` (1-based; the shape already checked).
    #[inline]
    pub(crate) fn check_scalars(&self, k: usize) -> Result<()> {
        let (l, v) = (self.log_likelihood_terms[k - 1], self.nis[k - 1]);
        if (l + v).is_finite() {
            return Ok(());
        }
        // Either is not finite (or both are but their sum overflows: fine).
        check_finite_scalar(l, "log-likelihood term")
            .and_then(|()| check_finite_scalar(v, "NIS"))
            .map_err(|e| at_step(k, e))
    }

    pub(crate) fn clear(&mut self) {
        self.prior = None;
        self.predicted.clear();
        self.filtered.clear();
        self.log_likelihood_terms.clear();
        self.nis.clear();
        self.observed.clear();
        self.log_likelihood = T::zero();
    }
}

/// Which belief of a [`FilterOutput`] is checked, for the names in errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BeliefKind {
    /// The prior of `x_0`.
    Prior,
    /// `x_{k|k-1}`, covariance finite, symmetric and PSD.
    Predicted,
    /// `x_{k|k-1}`, covariance finite and symmetric only.
    PredictedSymmetric,
    /// `x_{k|k}`.
    Filtered,
}

fn at_step(step: usize, e: Error) -> Error {
    Error::AtStep {
        step,
        source: Box::new(e),
    }
}

/// A finite mean and a covariance as [`crate::check_covariance`] wants it (for
/// [`BeliefKind::PredictedSymmetric`]: finite and symmetric only), errors wrapped in
/// [`Error::AtStep`] with `step`.
///
/// The filter's covariances are exactly symmetric and positive definite, which a
/// branch-free scan and a stack Cholesky factor settle; anything else (a singular but
/// PSD matrix, rounding asymmetry, a bad entry) takes the full check, which names the
/// fault.
#[inline(always)]
pub(crate) fn check_belief<T: Real, const S: usize>(
    g: &Gaussian<T, S>,
    kind: BeliefKind,
    step: usize,
) -> Result<()> {
    let p = &g.cov;
    let mut ok = g
        .mean
        .iter()
        .chain(p.iter())
        .fold(true, |ok, x| ok & x.is_finite());
    for j in 0..S {
        for i in (j + 1)..S {
            ok &= p[(i, j)] == p[(j, i)];
        }
    }
    // Exactly symmetric and finite: the factor of the lower triangle decides.
    if ok && (kind == BeliefKind::PredictedSymmetric || SmallCholesky::new(p).is_some()) {
        return Ok(());
    }
    check_belief_slow(g, kind, step)
}

/// The full checks of [`check_belief`], which name the fault.
#[cold]
#[inline(never)]
fn check_belief_slow<T: Real, const S: usize>(
    g: &Gaussian<T, S>,
    kind: BeliefKind,
    step: usize,
) -> Result<()> {
    let p = &g.cov;
    let psd = kind != BeliefKind::PredictedSymmetric;
    let (mean, cov) = match kind {
        BeliefKind::Prior => ("prior mean", "prior covariance"),
        BeliefKind::Predicted | BeliefKind::PredictedSymmetric => {
            ("predicted mean", "predicted covariance")
        }
        BeliefKind::Filtered => ("filtered mean", "filtered covariance"),
    };
    check_finite(&g.mean, mean)
        .and_then(|()| {
            if psd {
                check_covariance(p, cov)
            } else {
                check_symmetric(p, cov)
            }
        })
        .map_err(|e| at_step(step, e))
}

/// A source of the discrete model of each step: one model for all steps, or one per step
/// (irregular intervals). Implemented for `&LinearGaussian` and `&[LinearGaussian]`, and
/// with known control inputs by [`crate::WithInputs`].
pub trait StepModels<T: Real, const S: usize, const M: usize> {
    /// The model of the transition into step `k` (1-based) and of its fix.
    fn at(&self, k: usize) -> &LinearGaussian<T, S, M>;
    /// The number of steps the source covers (`None` for any number).
    fn steps(&self) -> Option<usize>;
    /// The known effect `b_k = B u_k` of a control input on the transition into step `k`
    /// (`x_k = T_k x_{k-1} + b_k + φ_k`), `None` for none: the default, which the batch
    /// functions compile to the code without inputs. See [`crate::ControlInputs`].
    #[inline(always)]
    fn input(&self, _k: usize) -> Option<SVector<T, S>> {
        None
    }
    /// The number of steps the inputs cover (`None`, the default, without inputs); the
    /// batch functions refuse inputs that cover fewer steps than they run.
    #[inline(always)]
    fn input_steps(&self) -> Option<usize> {
        None
    }
}

impl<T: Real, const S: usize, const M: usize> StepModels<T, S, M> for &LinearGaussian<T, S, M> {
    #[inline]
    fn at(&self, _k: usize) -> &LinearGaussian<T, S, M> {
        self
    }
    fn steps(&self) -> Option<usize> {
        None
    }
}

impl<T: Real, const S: usize, const M: usize> StepModels<T, S, M> for &[LinearGaussian<T, S, M>] {
    #[inline]
    fn at(&self, k: usize) -> &LinearGaussian<T, S, M> {
        &self[k - 1]
    }
    fn steps(&self) -> Option<usize> {
        Some(self.len())
    }
}

impl<T: Real, const S: usize, const M: usize> StepModels<T, S, M>
    for &Vec<LinearGaussian<T, S, M>>
{
    #[inline]
    fn at(&self, k: usize) -> &LinearGaussian<T, S, M> {
        &self[k - 1]
    }
    fn steps(&self) -> Option<usize> {
        Some(self.len())
    }
}

/// The Kalman filter over a borrowed model (paper eq. 7).
///
/// The state goes in and comes out; the filter holds only the model and its settings.
///
/// # Math
///
/// ```text
/// predict:  m⁻ = T m + B u,          P⁻ = T P Tᵀ + Q
/// update:   ν = y - C m⁻,            S = C P⁻ Cᵀ + R,        K = P⁻ Cᵀ S⁻¹
///           m = m⁻ + K ν,            P = (I - K C) P⁻ (I - K C)ᵀ + K R Kᵀ   (Joseph)
/// ln p(y) = -½ (m_obs ln 2π + ln det S + νᵀ S⁻¹ ν)
/// ```
///
/// Lost components are removed from `y`, `C` and `R` before the update (the reduced
/// measurement equation); `S` is factorised by Cholesky, never inverted. What the
/// Joseph form guarantees in floating point: [`CovarianceUpdate::Joseph`].
///
/// # References
///
/// R. E. Kalman, "A new approach to linear filtering and prediction problems", 1960;
/// R. S. Bucy and P. D. Joseph, "Filtering for stochastic processes", 1968.
#[derive(Debug, Clone, Copy)]
pub struct KalmanFilter<'a, T: Real, const S: usize, const M: usize> {
    model: &'a LinearGaussian<T, S, M>,
    covariance_update: CovarianceUpdate,
}

impl<'a, T: Real, const S: usize, const M: usize> KalmanFilter<'a, T, S, M> {
    /// A filter over `model` with the Joseph-form update.
    pub fn new(model: &'a LinearGaussian<T, S, M>) -> Self {
        Self {
            model,
            covariance_update: CovarianceUpdate::Joseph,
        }
    }

    /// The same filter with another covariance update.
    #[must_use]
    pub fn with_covariance_update(mut self, update: CovarianceUpdate) -> Self {
        self.covariance_update = update;
        self
    }

    /// The model.
    pub fn model(&self) -> &'a LinearGaussian<T, S, M> {
        self.model
    }

    /// The covariance update in use.
    pub fn covariance_update(&self) -> CovarianceUpdate {
        self.covariance_update
    }

    /// One prediction `x_{k|k-1}` from `x_{k-1|k-1}`.
    #[inline(always)]
    pub fn predict(&self, state: &Gaussian<T, S>) -> Gaussian<T, S> {
        predict_for(self.model, self.covariance_update, state)
    }

    /// One prediction with a known input: `m⁻ = T m + input`, where `input = B u` is the
    /// effect of the command over the interval (for a drone, `F u_{k-1}` of paper eq. 8).
    #[inline]
    pub fn predict_with_input(
        &self,
        state: &Gaussian<T, S>,
        input: &SVector<T, S>,
    ) -> Gaussian<T, S> {
        let mut p = predict_for(self.model, self.covariance_update, state);
        p.mean += input;
        p
    }

    /// One measurement update of the predicted belief `prior` with `fix`.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite observed component, or one so large that
    /// the result overflows; [`Error::NotPositiveDefinite`] when the innovation covariance
    /// is numerically singular.
    #[inline(always)]
    pub fn update(&self, prior: &Gaussian<T, S>, fix: &Fix<T, M>) -> Result<Update<T, S, M>> {
        update(self.model, self.covariance_update, prior, fix, None)
    }

    /// Predict then update: `x_{k|k}` from `x_{k-1|k-1}`.
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::update`].
    #[inline(always)]
    pub fn step(&self, state: &Gaussian<T, S>, fix: &Fix<T, M>) -> Result<Update<T, S, M>> {
        let (predicted, split) = predict_split(self.model, state);
        update_scored::<T, S, M, true>(
            self.model,
            self.covariance_update,
            &predicted,
            fix,
            None,
            split,
        )
    }

    /// [`KalmanFilter::update`] returning only the posterior: the log-likelihood term
    /// (its logarithm) is not computed, nor the innovation and its covariance returned.
    /// The posterior is the one [`KalmanFilter::update`] returns, bit for bit, and so are
    /// the errors (a lost fix returns `prior`).
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::update`].
    #[inline(always)]
    pub fn update_lean(&self, prior: &Gaussian<T, S>, fix: &Fix<T, M>) -> Result<Gaussian<T, S>> {
        update_scored::<T, S, M, false>(self.model, self.covariance_update, prior, fix, None, false)
            .map(|u| u.posterior)
    }

    /// Predict then [`KalmanFilter::update_lean`]: `x_{k|k}` from `x_{k-1|k-1}` when the
    /// log-likelihood and NIS are not wanted (a tracker's hot loop). Bit for bit the
    /// posterior of [`KalmanFilter::step`], with its errors; tested in `tests/lean.rs`.
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::update`].
    #[inline(always)]
    pub fn step_lean(&self, state: &Gaussian<T, S>, fix: &Fix<T, M>) -> Result<Gaussian<T, S>> {
        let (predicted, split) = predict_split(self.model, state);
        update_scored::<T, S, M, false>(
            self.model,
            self.covariance_update,
            &predicted,
            fix,
            None,
            split,
        )
        .map(|u| u.posterior)
    }

    /// The batch filter over fixes `y_1..y_n` from the prior of `x_0`.
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for no fixes; [`Error::NonFinite`],
    /// [`Error::NotSymmetric`] or [`Error::NotPositiveSemiDefinite`] for a bad prior;
    /// the errors of [`KalmanFilter::update`], with the step.
    pub fn filter(
        &self,
        prior: &Gaussian<T, S>,
        fixes: &[Fix<T, M>],
    ) -> Result<FilterOutput<T, S>> {
        let mut out = FilterOutput::with_capacity(fixes.len());
        self.filter_into(prior, fixes, &mut out)?;
        Ok(out)
    }

    /// [`KalmanFilter::filter`] into a caller-owned output, which allocates nothing when
    /// its capacity suffices.
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::filter`].
    pub fn filter_into(
        &self,
        prior: &Gaussian<T, S>,
        fixes: &[Fix<T, M>],
        out: &mut FilterOutput<T, S>,
    ) -> Result<()> {
        filter_steps(&self.model, self.covariance_update, prior, fixes, out)
    }
}

/// The batch filter with one model per step (irregular intervals, time-varying models):
/// `models[k-1]` carries `x_{k-1}` to `x_k` and observes `y_k`; with known inputs
/// ([`crate::WithInputs`]) the prediction is `m⁻_k = T_k m_{k-1} + b_k`.
///
/// # Errors
///
/// As [`KalmanFilter::filter`], and [`Error::DimensionMismatch`] when there are fewer
/// models, or inputs, than fixes.
pub fn filter_steps<T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>>(
    models: &Ms,
    covariance_update: CovarianceUpdate,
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
    crate::inputs::check_input_steps(models, fixes.len(), "control inputs (one per fix)")?;
    if covariance_update == CovarianceUpdate::SquareRoot {
        return crate::square_root::filter_sqrt_core(models, None, prior, fixes, out, |_, _| {})
            .map(|_| ());
    }
    models.at(1).check_prior(prior)?;
    out.prior = Some(*prior);
    let mut state = *prior;
    let mut total = T::zero();
    for (i, fix) in fixes.iter().enumerate() {
        let k = i + 1;
        let model = models.at(k);
        let (mut predicted, split) = predict_split(model, &state);
        if let Some(b) = models.input(k) {
            predicted.mean += b;
        }
        let u = update_scored::<T, S, M, true>(
            model,
            covariance_update,
            &predicted,
            fix,
            Some(k),
            split,
        )?;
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
}

/// The prediction of the filter with covariance update `form`: [`predict`] for every
/// form (since issue 14 the default's general-`T` prediction is `JosephUpper`'s upper
/// triangle, and the paper's kinematic `T` was already computed that way).
#[inline(always)]
pub(crate) fn predict_for<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    _form: CovarianceUpdate,
    state: &Gaussian<T, S>,
) -> Gaussian<T, S> {
    predict_split(model, state).0
}

/// [`predict`], per axis when the model's `Q` and the state have no cross-axis
/// covariance (`crate::hot::predict_axes`, bit for bit the joint kinematic prediction),
/// with whether it was (then the predicted covariance has none either, and the update
/// need not test it again).
#[inline(always)]
pub(crate) fn predict_split<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    state: &Gaussian<T, S>,
) -> (Gaussian<T, S>, bool) {
    if let Some((a, b)) = model.structure.kinematic
        && model.structure.process_split
        && crate::hot::axes_uncoupled(&state.cov)
    {
        let q = model.process_cov();
        let predicted = if b == T::one() {
            crate::hot::predict_axes::<T, S, true>(q, state, a, b)
        } else {
            crate::hot::predict_axes::<T, S, false>(q, state, a, b)
        };
        return (predicted, true);
    }
    (predict(model, state), false)
}

/// `x_{k|k-1}` from `x_{k-1|k-1}` under `model`.
#[inline(always)]
pub(crate) fn predict<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    state: &Gaussian<T, S>,
) -> Gaussian<T, S> {
    match model.structure.kinematic {
        // `b = 1` (uniform motion, `g = 0`): the same arithmetic without the products by
        // `b`, which are exact there (`1 x = x`), so bit for bit the general branch's
        // result (issue 14: like the hand-written `predict_cv`, which assumes it).
        Some((a, b)) if b == T::one() => predict_kinematic::<T, S, M, true>(model, state, a, b),
        Some((a, b)) => predict_kinematic::<T, S, M, false>(model, state, a, b),
        // A general `T`: `T P Tᵀ + Q` on the upper triangle, mirrored (issue 14: the
        // symmetrised full product rounded otherwise, with 24 more multiplications).
        None => {
            let t = model.transition();
            Gaussian {
                mean: t * state.mean,
                cov: congruence_upper(t, &state.cov, model.process_cov()),
            }
        }
    }
}

/// The prediction for `T = [[I, a I], [0, b I]]` by blocks (positions p, velocities v):
///
/// ```text
/// m_p' = m_p + a m_v,  m_v' = b m_v
/// P_pp' = P_pp + a (P_pv + P_vp) + a² P_vv + Q_pp
/// P_pv' = b (P_pv + a P_vv) + Q_pv,        P_vv' = b² P_vv + Q_vv
/// ```
///
/// computed on the upper triangle and mirrored, so the result is exactly symmetric.
/// `UNIT` (only for `b = 1`) skips the products by `b`, which are exact there.
#[inline]
fn predict_kinematic<T: Real, const S: usize, const M: usize, const UNIT: bool>(
    model: &LinearGaussian<T, S, M>,
    state: &Gaussian<T, S>,
    a: T,
    b: T,
) -> Gaussian<T, S> {
    let d = S / 2;
    let p = &state.cov;
    let q = model.process_cov();
    let by = |x: T| if UNIT { x } else { b * x };
    let mut mean = state.mean;
    for i in 0..d {
        mean[i] += a * state.mean[d + i];
        mean[d + i] = by(state.mean[d + i]);
    }
    let mut cov = SMatrix::<T, S, S>::zeros();
    for j in 0..d {
        for i in 0..d {
            let pv_ij = p[(i, d + j)];
            let vp_ij = p[(d + i, j)];
            let vv_ij = p[(d + i, d + j)];
            if i <= j {
                cov[(i, j)] = p[(i, j)] + a * (pv_ij + vp_ij + a * vv_ij) + q[(i, j)];
                // (b b) v, as before: grouped as b (b v) it would round otherwise.
                let bbv = if UNIT { vv_ij } else { b * b * vv_ij };
                cov[(d + i, d + j)] = bbv + q[(d + i, d + j)];
            }
            cov[(i, d + j)] = by(pv_ij + a * vv_ij) + q[(i, d + j)];
        }
    }
    for j in 0..S {
        for i in (j + 1)..S {
            cov[(i, j)] = cov[(j, i)];
        }
    }
    Gaussian { mean, cov }
}

/// `T P Tᵀ + Q` on the upper triangle, column by column, mirrored: exactly symmetric
/// (`Q` is, by construction of the model) with 40 of the second product's 64
/// multiplications for `S = 4`.
#[inline(always)]
fn congruence_upper<T: Real, const S: usize>(
    t: &SMatrix<T, S, S>,
    p: &SMatrix<T, S, S>,
    q: &SMatrix<T, S, S>,
) -> SMatrix<T, S, S> {
    let tp = t * p;
    let mut out = *q;
    for j in 0..S {
        for l in 0..S {
            let tjl = t[(j, l)];
            for i in 0..=j {
                out[(i, j)] += tp[(i, l)] * tjl;
            }
        }
    }
    mirror_upper(&mut out);
    out
}

/// Copies the upper triangle onto the lower one.
#[inline(always)]
pub(crate) fn mirror_upper<T: Real, const S: usize>(m: &mut SMatrix<T, S, S>) {
    for j in 0..S {
        for i in (j + 1)..S {
            m[(i, j)] = m[(j, i)];
        }
    }
}

/// Joseph's form `(I - K C) P (I - K C)ᵀ + K R Kᵀ` for the gain `K`, from `L P` and
/// `F = (L P) Cᵀ - K R` (`L = I - K C`), on the upper triangle, mirrored:
///
/// ```text
/// L P Lᵀ + K R Kᵀ = L P - (L P) Cᵀ Kᵀ + K R Kᵀ = L P - F Kᵀ
/// entry (i, j), i <= j:   (L P)_ij - F_i·K_j        (rows F_i, K_j)
/// ```
///
/// An identity in `K`, so this is Joseph's form (insensitive to the gain's rounding to
/// first order), and it keeps the form's accuracy where the short one cancels
/// (`tests/consistency.rs`): the rounding of `L P` enters both terms alike, and `F`
/// (about `-(K S - P Cᵀ)`, the gain's residual) is small. Exactly symmetric by the
/// mirroring. For `S = 4`, `M = 2` the two terms cost 16 + 20 multiplications, where
/// `(L P) Lᵀ + K R Kᵀ` as products and symmetrised cost 32 + 48.
///
/// A lost component `j` has a zero column `j` of `K`, so column `j` of `F` is not used:
/// the reduced update.
#[inline(always)]
pub(crate) fn joseph_from<T: Real, const S: usize, const M: usize>(
    lp: &SMatrix<T, S, S>,
    f: &SMatrix<T, S, M>,
    k: &SMatrix<T, S, M>,
) -> SMatrix<T, S, S> {
    let mut out = *lp;
    for j in 0..S {
        for l in 0..M {
            let kjl = k[(j, l)];
            for i in 0..=j {
                out[(i, j)] -= f[(i, l)] * kjl;
            }
        }
    }
    mirror_upper(&mut out);
    out
}

/// `ln(2π)`.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

#[inline]
pub(crate) fn update<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    form: CovarianceUpdate,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    update_scored::<T, S, M, true>(model, form, prior, fix, step, false)
}

/// The update; with `SCORE = false` the log-likelihood term is left at zero (its
/// logarithm skipped). `uncoupled`: the caller knows that `prior.cov` has no cross-axis
/// entry (it came from [`predict_split`]'s per-axis prediction), so it is not tested again. The overflow check is the same either way: the term is finite
/// exactly when the NIS and the factor's diagonal are (`ln det S` of a finite positive
/// diagonal is finite), which [`score_or_overflow`] tests without the logarithm.
#[inline(always)]
fn update_scored<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    model: &LinearGaussian<T, S, M>,
    form: CovarianceUpdate,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    step: Option<usize>,
    uncoupled: bool,
) -> Result<Update<T, S, M>> {
    if let Some(i) = fix.first_non_finite() {
        return Err(Error::NonFinite {
            what: "fix",
            index: step.unwrap_or(i),
        });
    }
    let full = fix.is_full();
    let observed = if full { M } else { fix.observed_count() };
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
    if form == CovarianceUpdate::SquareRoot {
        return crate::square_root::update_gaussian(model, prior, fix, step);
    }
    if form == CovarianceUpdate::Joseph
        && model.structure.axes_split
        && (uncoupled || crate::hot::axes_uncoupled(&prior.cov))
    {
        // Issue 14: the paper's radar with a diagonal `R` on a prior without cross-axis
        // covariance is `M` independent two-state problems, computed as such with the
        // arithmetic of the paths below, bit for bit (`crate::hot::update_axes`).
        return crate::hot::update_axes::<T, S, M, SCORE>(model, prior, fix, observed, step);
    }
    if full
        && model.structure.positions
        && matches!(
            form,
            CovarianceUpdate::Joseph | CovarianceUpdate::JosephUpper
        )
    {
        return update_positions::<T, S, M, SCORE>(model, form, prior, fix, step);
    }
    if full && model.structure.positions && form == CovarianceUpdate::Standard {
        // Issue 14: the short form on the paper's radar, like for like with the
        // hand-written structured baseline (`crate::hot::update_positions_short`).
        return crate::hot::update_positions_short::<T, S, M, SCORE>(model, prior, fix, step);
    }
    let p = &prior.cov;
    let r = model.obs_cov();
    let sel = model.structure.selection;
    // P Cᵀ (S x M), S = C P Cᵀ + R and the predicted measurement C m.
    let mut pct: SMatrix<T, S, M>;
    let mut s: SMatrix<T, M, M>;
    let predicted_y: SVector<T, M>;
    match sel {
        Some(sel) => {
            pct = SMatrix::from_fn(|i, j| p[(i, sel[j])]);
            s = SMatrix::from_fn(|i, j| p[(sel[i], sel[j])] + r[(i, j)]);
            predicted_y = SVector::from_fn(|i, _| prior.mean[sel[i]]);
        }
        None => {
            let cm = model.observation();
            pct = p * cm.transpose();
            s = cm * pct + r;
            predicted_y = cm * prior.mean;
        }
    }
    let mut innovation = fix.value() - predicted_y;
    if !full {
        // Reduce to the observed rows: a lost component gets a zero column in P Cᵀ and a
        // unit, uncorrelated row in S, so its gain column is zero and it adds nothing to
        // ln det S or to νᵀ S⁻¹ ν: exactly the reduced measurement equation.
        let obs = fix.observed();
        for j in 0..M {
            if !obs[j] {
                innovation[j] = T::zero();
                pct.column_mut(j).fill(T::zero());
                s.row_mut(j).fill(T::zero());
                s.column_mut(j).fill(T::zero());
                s[(j, j)] = T::one();
            }
        }
    }
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some(chol) = SmallCholesky::new(&s) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step,
        });
    };
    // Kᵀ = S⁻¹ (P Cᵀ)ᵀ.
    let gain: SMatrix<T, S, M> = chol.solve(&pct.transpose()).transpose();
    let mean = prior.mean + gain * innovation;
    let cov = match form {
        CovarianceUpdate::Joseph if sel.is_some() => {
            // Joseph's (I - K C) P (I - K C)ᵀ + K R Kᵀ as the product (L P) Lᵀ with
            // L P = P - K (C P) and (L P) Lᵀ = L P - (L P Cᵀ) Kᵀ; C P = (P Cᵀ)ᵀ as P is
            // symmetric. The same products as the textbook form, without the S x S ones.
            // Kept (not `joseph_from`) for a selecting `C` (the paper's radar, and the
            // general path of its partial fixes): the default run's numbers rest on this
            // rounding.
            let lp = p - gain * pct.transpose();
            let lp_ct: SMatrix<T, S, M> = match sel {
                Some(sel) => SMatrix::from_fn(|i, j| lp[(i, sel[j])]),
                None => lp * model.observation().transpose(),
            };
            symmetrise(&(lp - lp_ct * gain.transpose() + gain * r * gain.transpose()))
        }
        // A dense `C` (issue 14): `Joseph` is evaluated as `JosephUpper`, the same form
        // with fewer operations (`joseph_from`).
        CovarianceUpdate::Joseph | CovarianceUpdate::JosephUpper => {
            // Joseph's form as L P - F Kᵀ (joseph_from), with the same L P and (L P) Cᵀ.
            let lp = p - gain * pct.transpose();
            let lp_ct: SMatrix<T, S, M> = match sel {
                Some(sel) => SMatrix::from_fn(|i, j| lp[(i, sel[j])]),
                None => lp * model.observation().transpose(),
            };
            joseph_from(&lp, &(lp_ct - gain * r), &gain)
        }
        // SquareRoot returned above; the short form's product if ever reached.
        CovarianceUpdate::Standard | CovarianceUpdate::SquareRoot => {
            symmetrise(&(p - gain * pct.transpose()))
        }
    };
    let nis = chol.mahalanobis(&innovation);
    // A fix so far out (|y| ~ 1e300) that the result overflows is an error, not an
    // infinite likelihood or a NaN state.
    let log_likelihood = score_or_overflow::<T, S, M, SCORE>(&chol, nis, observed, &mean, step)?;
    if !full {
        let obs = fix.observed();
        for j in 0..M {
            if !obs[j] {
                s[(j, j)] = T::zero();
            }
        }
    }
    Ok(Update {
        posterior: Gaussian { mean, cov },
        innovation,
        innovation_cov: s,
        nis,
        log_likelihood,
        observed,
    })
}

/// `ln N(y_obs; C_obs m⁻, S_obs) = -½ (m_obs ln 2π + ln det S + NIS)` (zero when not
/// `SCORE`), or the overflow error when it or the updated mean is not finite. The two
/// variants reject the same updates: with the factor's diagonal finite and positive,
/// `ln det S` is finite, so the term is finite exactly when the NIS is (the sums of the
/// two checks can differ only where they themselves pass 1e307, far beyond any
/// covariance the filter can factor).
#[inline(always)]
pub(crate) fn score_or_overflow<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    chol: &SmallCholesky<T, M>,
    nis: T,
    observed: usize,
    mean: &SVector<T, S>,
    step: Option<usize>,
) -> Result<T> {
    score_from_parts::<T, S, SCORE>(
        || chol.ln_determinant(),
        || chol.diagonal_sum(),
        nis,
        observed,
        mean,
        step,
    )
}

/// [`score_or_overflow`] from the factor's `ln det S` and `Σ L_ii` (each computed only
/// when the variant needs it), for a path that factors `S` without a [`SmallCholesky`]
/// (the axis-separable update, `crate::hot::update_axes`): the same arithmetic, so the
/// same term and the same errors when the parts are the same numbers.
#[inline(always)]
pub(crate) fn score_from_parts<T: Real, const S: usize, const SCORE: bool>(
    ln_determinant: impl FnOnce() -> T,
    diagonal_sum: impl FnOnce() -> T,
    nis: T,
    observed: usize,
    mean: &SVector<T, S>,
    step: Option<usize>,
) -> Result<T> {
    if SCORE {
        let log_likelihood = -(c::<T>(observed as f64 * LN_2PI) + ln_determinant() + nis) * c(0.5);
        if !(log_likelihood + mean.sum()).is_finite() {
            return Err(overflow(step));
        }
        Ok(log_likelihood)
    } else {
        if !(nis + mean.sum() + diagonal_sum()).is_finite() {
            return Err(overflow(step));
        }
        Ok(T::zero())
    }
}

pub(crate) fn overflow(step: Option<usize>) -> Error {
    Error::NonFinite {
        what: "filtered state (a fix too large to condition on)",
        index: step.unwrap_or(0),
    }
}

/// The Joseph update for `C = [I 0]` (the fix measures the positions), by `M x M` blocks
/// of the state `(p, v)`: with `A = P_pp`, `B = P_pv`, `D = P_vv`,
///
/// ```text
/// S = A + R,   K_p = A S⁻¹,   K_v = Bᵀ S⁻¹,   L = [[I - K_p, 0], [-K_v, I]]
/// P_pp' = (I - K_p) A (I - K_p)ᵀ + K_p R K_pᵀ
/// P_pv' = (I - K_p) (B - A K_vᵀ) + K_p R K_vᵀ
/// P_vv' = D - K_v B - Bᵀ K_vᵀ + K_v A K_vᵀ + K_v R K_vᵀ
/// ```
///
/// which are the blocks of `L P Lᵀ + K R Kᵀ`: the same Joseph form, without its zeros.
/// For [`CovarianceUpdate::JosephUpper`] (`form`), the covariance is instead
/// `L P - F Kᵀ` of [`joseph_from`], with `K = [K_p; K_v]`, `C P = [A B]` and
/// `(L P) Cᵀ` the first `M` columns of `L P`: [`crate::hot::update_positions_upper`].
#[inline(always)]
fn update_positions<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    model: &LinearGaussian<T, S, M>,
    form: CovarianceUpdate,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    if form == CovarianceUpdate::JosephUpper {
        return crate::hot::update_positions_upper::<T, S, M, SCORE>(model, prior, fix, step);
    }
    let p = &prior.cov;
    let r = model.obs_cov();
    let a: SMatrix<T, M, M> = SMatrix::from_fn(|i, j| p[(i, j)]);
    let b: SMatrix<T, M, M> = SMatrix::from_fn(|i, j| p[(i, M + j)]);
    let d: SMatrix<T, M, M> = SMatrix::from_fn(|i, j| p[(M + i, M + j)]);
    let s = a + r;
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some(chol) = SmallCholesky::new(&s) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step,
        });
    };
    // K_pᵀ = S⁻¹ A, K_vᵀ = S⁻¹ B (A and S symmetric).
    let kp_t = chol.solve(&a);
    let kv_t = chol.solve(&b);
    let kp = kp_t.transpose();
    let kv = kv_t.transpose();
    let innovation = fix.value() - SVector::<T, M>::from_fn(|i, _| prior.mean[i]);
    let dp = kp * innovation;
    let dv = kv * innovation;
    let mut mean = prior.mean;
    for i in 0..M {
        mean[i] += dp[i];
        mean[M + i] += dv[i];
    }
    let i_kp = SMatrix::<T, M, M>::identity() - kp;
    let kp_r = kp * r;
    let pp = i_kp * a * i_kp.transpose() + kp_r * kp_t;
    let pv = i_kp * (b - a * kv_t) + kp_r * kv_t;
    let kv_b = kv * b;
    let vv = d - kv_b - kv_b.transpose() + kv * (a + r) * kv_t;
    let mut cov = SMatrix::<T, S, S>::zeros();
    let half: T = c(0.5);
    for j in 0..M {
        for i in 0..M {
            cov[(i, j)] = (pp[(i, j)] + pp[(j, i)]) * half;
            cov[(M + i, M + j)] = (vv[(i, j)] + vv[(j, i)]) * half;
            cov[(i, M + j)] = pv[(i, j)];
            cov[(M + j, i)] = pv[(i, j)];
        }
    }
    let nis = chol.mahalanobis(&innovation);
    let log_likelihood = score_or_overflow::<T, S, M, SCORE>(&chol, nis, M, &mean, step)?;
    Ok(Update {
        posterior: Gaussian { mean, cov },
        innovation,
        innovation_cov: s,
        nis,
        log_likelihood,
        observed: M,
    })
}

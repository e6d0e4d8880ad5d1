//! The blocked Gibbs sampler: the whole path in one exact draw by forward-filtering
//! backward-sampling.

use nalgebra::{SMatrix, SVector};
use rand::Rng;
use track_core::{
    ControlInputs, CovarianceUpdate, FilterOutput, Gaussian, LinearGaussian, SmallCholesky,
    SqrtBackwardSampler, SquareRootOutput, StepModels, filter_sqrt_steps, psd_sqrt,
};

use crate::problem::{Models, StateSpace};
use crate::sampler::{Propagator, Sampler};
use crate::{Error, Result};

/// Forward-filtering backward-sampling (FFBS): each step is an exact, independent draw
/// of the whole path from `p(x_{0:n} | y_{1:n})`.
///
/// The forward pass is `track-core`'s Kalman filter (so missing fixes, whole or per
/// component, the Joseph update and the fast paths of the paper's model come with it),
/// or its fused filter when the problem has other sensors' fixes
/// ([`StateSpace::with_sensor_fixes`]); the backward pass is the same for both.
/// Everything that depends neither on the draw nor, with the noise fixed, on anything
/// that changes between sweeps (the filter, the backward gains `G_k`, the offsets and the
/// square roots of the backward conditional covariances) is computed once, by
/// [`BlockedGibbs::refresh`]; a sweep is then one multiply-add chain per state. A sampler
/// that changes the noise model between sweeps (learned noise levels, Student-t weights)
/// calls `refresh` after each change.
///
/// # Math
///
/// ```text
/// forward:   x_{k|k} = N(m_k, P_k),  x_{k+1|k} = N(m⁻_{k+1}, P⁻_{k+1})   (Kalman filter)
/// x_n ~ N(m_n, P_n)
/// x_k | x_{k+1}, y_{1:k} ~ N(m_k + G_k (x_{k+1} - m⁻_{k+1}), V_k)        k = n-1 .. 0
/// G_k = P_k T_{k+1}ᵀ (P⁻_{k+1})⁻¹                     (Cholesky solve, no inverse)
/// V_k = P_k - G_k P⁻_{k+1} G_kᵀ
///     = (I - G_k T_{k+1}) P_k (I - G_k T_{k+1})ᵀ + G_k Q_{k+1} G_kᵀ   (PSD in exact arithmetic)
/// draw: x_k = o_k + G_k x_{k+1} + L_k z,   o_k = m_k - G_k m⁻_{k+1},  L_k L_kᵀ = V_k
/// ```
///
/// With known inputs `b_k` ([`StateSpace::with_inputs`]) the filter's predicted means
/// are `m⁻_{k+1} = T_{k+1} m_k + b_{k+1}`, so the backward draw conditions on
/// `x_{k+1} - b_{k+1}` through `o_k` (the gains and `V_k` do not depend on the inputs),
/// and the forecast adds `b_{n+h}`.
///
/// `V_k` is singular when `Q` is (a noise that drives only the velocities makes the
/// positions of `x_k` a deterministic function of `x_{k+1}` and the velocity): `L_k` is
/// then [`track_core::psd_sqrt`]'s eigen square root, so the draw stays exact on the
/// subspace where the posterior lives. Only `P⁻_{k+1}` must be positive definite (true
/// whenever `P0` is and `T` is invertible).
///
/// # The factored backward sampler
///
/// With [`CovarianceUpdate::SquareRoot`] ([`BlockedGibbs::with_covariance_update`]) the
/// forward pass is the square-root filter ([`track_core::filter_sqrt_steps`]) and the
/// backward factors are [`track_core::SqrtBackwardSampler`]'s, written into the same
/// buffers: `V_k^{1/2} = tria([(I - G_k T) L_k, G_k Q^{1/2}])` from the filtered factor
/// `L_k`, every covariance a Gram matrix. The same posterior, and the same draw for a
/// given `z` up to rounding and the choice of square root (the factor of `V_k` is
/// another square root than its Cholesky factor, so the paths of one seed differ);
/// where the covariance form loses definiteness (a tiny radar variance against a huge
/// prior with a singular `Q`) it still samples (`tests/blocked_sqrt.rs`). The buffers
/// (the factored filter output, offsets, gains, square roots) are kept across sweeps.
/// Not with other sensors' fixes ([`Error::Unsupported`]).
///
/// # References
///
/// C. K. Carter and R. Kohn, "On Gibbs sampling for state space models", Biometrika
/// 81(3), 1994; S. Frühwirth-Schnatter, "Data augmentation and dynamic linear models",
/// J. Time Series Analysis 15(2), 1994.
#[derive(Debug, Clone)]
pub struct BlockedGibbs<const S: usize, const M: usize> {
    problem: StateSpace<S, M>,
    covariance_update: CovarianceUpdate,
    filtered: FilterOutput<f64, S>,
    /// The factored forward pass's factors (empty unless the form is `SquareRoot`); its
    /// `output` is swapped with `filtered` around each factored refresh.
    sqrt_out: SquareRootOutput<f64, S>,
    /// `o_k`, `k = 0..n` (`o_n = m_n`).
    offsets: Vec<SVector<f64, S>>,
    /// `G_k`, `k = 0..n-1`.
    gains: Vec<SMatrix<f64, S, S>>,
    /// `L_k`, `k = 0..n` (`L_n L_nᵀ = P_n`).
    sqrts: Vec<SMatrix<f64, S, S>>,
    path: Vec<SVector<f64, S>>,
    propagator: Propagator<S>,
}

impl<const S: usize, const M: usize> BlockedGibbs<S, M> {
    /// A sampler over `problem`, with its forward pass and backward factors computed.
    /// The path starts at the filter means; the first step replaces it by an exact draw.
    ///
    /// # Errors
    ///
    /// The filter's errors ([`Error::Core`]); [`Error::NotPositiveDefinite`] when a
    /// predicted covariance `P⁻_k` is singular (a singular prior and a noise that does
    /// not reach every component).
    pub fn new(problem: StateSpace<S, M>) -> Result<Self> {
        let n = problem.len();
        let propagator =
            Propagator::new(problem.model(n + 1)).with_inputs(problem.forecast_inputs());
        let mut s = Self {
            problem,
            covariance_update: CovarianceUpdate::Joseph,
            filtered: FilterOutput::with_capacity(n),
            sqrt_out: SquareRootOutput::default(),
            offsets: vec![SVector::zeros(); n + 1],
            gains: vec![SMatrix::zeros(); n],
            sqrts: vec![SMatrix::zeros(); n + 1],
            path: vec![SVector::zeros(); n + 1],
            propagator,
        };
        s.refresh()?;
        for k in 0..n {
            s.path[k] = s.filter_state(k).mean;
        }
        s.path[n] = s.offsets[n];
        Ok(s)
    }

    /// The same sampler with another covariance form for its forward filter, its
    /// factors recomputed (the path is kept). `Joseph` (the default), `JosephUpper` and
    /// `Standard` choose the Kalman filter's update, the backward factors staying in
    /// covariance form; [`CovarianceUpdate::SquareRoot`] selects the factored sampler
    /// (square-root filter and [`track_core::SqrtBackwardSampler`]'s factors; see the
    /// type's documentation). The noise-learning internals' refreshes
    /// (`refresh_with`, `backward_with`) keep the form.
    ///
    /// # Errors
    ///
    /// As [`BlockedGibbs::refresh`]; [`Error::Unsupported`] for `SquareRoot` with other
    /// sensors' fixes.
    pub fn with_covariance_update(mut self, form: CovarianceUpdate) -> Result<Self> {
        if form == CovarianceUpdate::SquareRoot && !self.problem.fused.is_empty() {
            return Err(Error::Unsupported {
                what: "the factored backward sampler (CovarianceUpdate::SquareRoot) with other \
                       sensors' fixes: the fused filter has no square-root form",
            });
        }
        self.covariance_update = form;
        if form == CovarianceUpdate::SquareRoot {
            self.sqrt_out = SquareRootOutput::with_capacity(self.problem.len());
        }
        self.refresh()?;
        Ok(self)
    }

    /// The covariance form of the forward filter (and, for `SquareRoot`, of the
    /// backward factors).
    pub fn covariance_update(&self) -> CovarianceUpdate {
        self.covariance_update
    }

    /// The problem being sampled.
    pub fn problem(&self) -> &StateSpace<S, M> {
        &self.problem
    }

    /// The forward filter's output (`x_{k|k-1}`, `x_{k|k}`) of the last refresh.
    pub fn filter_output(&self) -> &FilterOutput<f64, S> {
        &self.filtered
    }

    /// Re-runs the forward filter and recomputes the backward gains, offsets and square
    /// roots, into the preallocated buffers (no allocation, except `psd_sqrt`'s eigen
    /// fallback for a singular `V_k`). Call after changing the noise model; a plain
    /// sampler never needs to.
    ///
    /// # Errors
    ///
    /// As [`BlockedGibbs::new`].
    pub fn refresh(&mut self) -> Result<()> {
        let (mut f, problem) = self.factors();
        match &problem.models {
            Models::Constant(m) => f.compute(&m, problem),
            Models::PerStep { steps, .. } => f.compute(&steps.as_slice(), problem),
        }
    }

    /// [`BlockedGibbs::refresh`] under other step models than the problem's (the same
    /// `T_k` and `C_k`, the current draw of the noise: `q Q1_k`, `R / w_k`), as the
    /// noise-learning samplers do every sweep.
    pub(crate) fn refresh_with<Ms: StepModels<f64, S, M>>(&mut self, models: &Ms) -> Result<()> {
        let (mut f, problem) = self.factors();
        f.compute(models, problem)
    }

    /// The forward filter alone under `models`, into `out` (the marginal likelihood
    /// `ln p(y_{1:n})` of a noise proposal is `out.log_likelihood`).
    pub(crate) fn filter_into<Ms: StepModels<f64, S, M>>(
        &self,
        models: &Ms,
        out: &mut FilterOutput<f64, S>,
    ) -> Result<()> {
        run_filter(
            models,
            self.problem.inputs.as_ref(),
            self.covariance_update,
            &self.problem.prior,
            &self.problem.fixes,
            &self.problem.fused,
            out,
        )
    }

    /// The forward filter alone under `models`, into the sampler's own filter output.
    pub(crate) fn refresh_filter<Ms: StepModels<f64, S, M>>(&mut self, models: &Ms) -> Result<()> {
        run_filter(
            models,
            self.problem.inputs.as_ref(),
            self.covariance_update,
            &self.problem.prior,
            &self.problem.fixes,
            &self.problem.fused,
            &mut self.filtered,
        )
    }

    /// Swaps the sampler's filter output with `other` (a proposal's, computed by
    /// `filter_into`), so that `backward_with` factors it without copying.
    pub(crate) fn swap_filter(&mut self, other: &mut FilterOutput<f64, S>) {
        core::mem::swap(&mut self.filtered, other);
    }

    /// The backward factors from the current filter output under `models` (the models
    /// that filter output was computed with). The factored form needs the filter's
    /// factors, which a plain filter output does not hold: it re-runs the factored
    /// forward pass under `models` (the same filter output, with its factors).
    pub(crate) fn backward_with<Ms: StepModels<f64, S, M>>(&mut self, models: &Ms) -> Result<()> {
        let (mut f, problem) = self.factors();
        if f.covariance_update == CovarianceUpdate::SquareRoot {
            return f.compute(models, problem);
        }
        f.backward(models, &problem.prior, problem.fixes.len())
    }

    /// The backward-sampling step of `x_k`: `x_k = offset + gain x_{k+1} + sqrt z`
    /// (`k < n`), or `x_n = offset + sqrt z` (`k = n`, `gain = 0`); `None` for `k > n`.
    ///
    /// Propagating means and covariances through these steps from `x_n` gives the RTS
    /// smoother's (`m_{k|n} = o_k + G_k m_{k+1|n}`,
    /// `P_{k|n} = L_k L_kᵀ + G_k P_{k+1|n} G_kᵀ`), the identity the tests check.
    pub fn backward_step(&self, k: usize) -> Option<BackwardStep<S>> {
        let n = self.path.len() - 1;
        if k > n {
            return None;
        }
        Some(BackwardStep {
            offset: self.offsets[k],
            gain: if k < n {
                self.gains[k]
            } else {
                SMatrix::zeros()
            },
            sqrt: self.sqrts[k],
        })
    }

    /// The factor buffers, borrowed apart from the problem they are computed for.
    fn factors(&mut self) -> (Factors<'_, S>, &StateSpace<S, M>) {
        let f = Factors {
            covariance_update: self.covariance_update,
            filtered: &mut self.filtered,
            sqrt_out: &mut self.sqrt_out,
            offsets: &mut self.offsets,
            gains: &mut self.gains,
            sqrts: &mut self.sqrts,
        };
        (f, &self.problem)
    }

    fn filter_state(&self, k: usize) -> &Gaussian<f64, S> {
        if k == 0 {
            &self.problem.prior
        } else {
            &self.filtered.filtered[k - 1]
        }
    }
}

/// The forward Kalman filter over per-step models into `out`: `track_core::filter_steps`,
/// which allocates nothing with reserved buffers (a positive definite prior is checked by
/// a stack Cholesky factor). With known inputs the predicted means carry them
/// (`m⁻_k = T_k m_{k-1} + b_k`), and so do the backward offsets computed from them.
/// With other sensors' fixes (`fused` not empty) the fused filter, whose radar update
/// uses the models' `R` (the learned one) and the sensors' updates their own
/// covariances.
fn run_filter<const S: usize, const M: usize, Ms: StepModels<f64, S, M>>(
    models: &Ms,
    inputs: Option<&ControlInputs<f64, S>>,
    covariance_update: CovarianceUpdate,
    prior: &Gaussian<f64, S>,
    fixes: &[track_core::Fix<f64, M>],
    fused: &[track_core::FusedStep<f64, M>],
    out: &mut FilterOutput<f64, S>,
) -> Result<()> {
    match (inputs, fused.is_empty()) {
        (None, true) => track_core::filter_steps(models, covariance_update, prior, fixes, out)?,
        (Some(inputs), true) => track_core::filter_steps(
            &inputs.over(Borrowed(models)),
            covariance_update,
            prior,
            fixes,
            out,
        )?,
        (None, false) => {
            track_core::filter_fused_steps(models, covariance_update, prior, fused, out)?
        }
        (Some(inputs), false) => track_core::filter_fused_steps(
            &inputs.over(Borrowed(models)),
            covariance_update,
            prior,
            fused,
            out,
        )?,
    }
    Ok(())
}

/// Step models by reference, so that a borrowed source can carry inputs.
#[derive(Clone, Copy)]
struct Borrowed<'a, Ms>(&'a Ms);

impl<const S: usize, const M: usize, Ms: StepModels<f64, S, M>> StepModels<f64, S, M>
    for Borrowed<'_, Ms>
{
    #[inline]
    fn at(&self, k: usize) -> &LinearGaussian<f64, S, M> {
        self.0.at(k)
    }
    fn steps(&self) -> Option<usize> {
        self.0.steps()
    }
}

/// The forward filter and backward factors, split from the sampler so they can be
/// computed under any step models.
struct Factors<'a, const S: usize> {
    covariance_update: CovarianceUpdate,
    filtered: &'a mut FilterOutput<f64, S>,
    sqrt_out: &'a mut SquareRootOutput<f64, S>,
    offsets: &'a mut [SVector<f64, S>],
    gains: &'a mut [SMatrix<f64, S, S>],
    sqrts: &'a mut [SMatrix<f64, S, S>],
}

impl<const S: usize> Factors<'_, S> {
    fn compute<const M: usize, Ms: StepModels<f64, S, M>>(
        &mut self,
        models: &Ms,
        problem: &StateSpace<S, M>,
    ) -> Result<()> {
        if self.covariance_update == CovarianceUpdate::SquareRoot {
            return self.compute_factored(models, problem);
        }
        run_filter(
            models,
            problem.inputs.as_ref(),
            self.covariance_update,
            &problem.prior,
            &problem.fixes,
            &problem.fused,
            self.filtered,
        )?;
        self.backward(models, &problem.prior, problem.fixes.len())
    }

    /// The factored forward pass into `sqrt_out` (its `output` the sampler's filter
    /// output, swapped in and back out, so nothing is copied or allocated once the
    /// buffers have their capacity) and [`SqrtBackwardSampler::factors_into`] the
    /// buffers. The backward pass reads the predicted means, which carry the inputs.
    fn compute_factored<const M: usize, Ms: StepModels<f64, S, M>>(
        &mut self,
        models: &Ms,
        problem: &StateSpace<S, M>,
    ) -> Result<()> {
        core::mem::swap(self.filtered, &mut self.sqrt_out.output);
        let forward = match problem.inputs.as_ref() {
            None => filter_sqrt_steps(models, None, &problem.prior, &problem.fixes, self.sqrt_out),
            Some(inputs) => filter_sqrt_steps(
                &inputs.over(Borrowed(models)),
                None,
                &problem.prior,
                &problem.fixes,
                self.sqrt_out,
            ),
        };
        let result = forward.and_then(|()| {
            SqrtBackwardSampler::factors_into(
                models,
                None,
                self.sqrt_out,
                self.offsets,
                self.gains,
                self.sqrts,
            )
        });
        core::mem::swap(self.filtered, &mut self.sqrt_out.output);
        Ok(result?)
    }

    fn backward<const M: usize, Ms: StepModels<f64, S, M>>(
        &mut self,
        models: &Ms,
        prior: &Gaussian<f64, S>,
        n: usize,
    ) -> Result<()> {
        let last = self.filtered.filtered[n - 1];
        self.offsets[n] = last.mean;
        self.sqrts[n] = psd_sqrt(&last.cov);
        for k in (0..n).rev() {
            let f = if k == 0 {
                *prior
            } else {
                self.filtered.filtered[k - 1]
            };
            let p = &self.filtered.predicted[k];
            let model = models.at(k + 1);
            let t = model.transition();
            // P⁻_{k+1} = T P_k Tᵀ + Q is positive definite when P_k is or Q is.
            let chol = SmallCholesky::new(&p.cov).ok_or(Error::NotPositiveDefinite {
                matrix: "predicted covariance",
                step: Some(k + 1),
            })?;
            // G Pp = P_k Tᵀ  <=>  Pp Gᵀ = T P_k (Pp, P_k symmetric).
            let g = chol.solve(&(t * f.cov)).transpose();
            let a = SMatrix::<f64, S, S>::identity() - g * t;
            let v = a * f.cov * a.transpose() + g * model.process_cov() * g.transpose();
            let v = (v + v.transpose()).scale(0.5);
            self.offsets[k] = f.mean - g * p.mean;
            self.gains[k] = g;
            // The eigen square root only where V_k is singular (a singular Q).
            self.sqrts[k] = SmallCholesky::new(&v).map_or_else(|| psd_sqrt(&v), |c| *c.l());
        }
        Ok(())
    }
}

/// One step of the backward sampler, `x_k = offset + gain x_{k+1} + sqrt z`,
/// `z ~ N(0, I)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackwardStep<const S: usize> {
    /// `o_k = m_{k|k} - G_k m_{k+1|k}`.
    pub offset: SVector<f64, S>,
    /// `G_k = P_{k|k} T_{k+1}ᵀ P_{k+1|k}⁻¹` (zero at `k = n`).
    pub gain: SMatrix<f64, S, S>,
    /// `L_k` with `L_k L_kᵀ = V_k`, the backward conditional covariance.
    pub sqrt: SMatrix<f64, S, S>,
}

impl<const S: usize, const M: usize> Sampler<S> for BlockedGibbs<S, M> {
    /// One exact draw of the whole path (`S` standard normals per state).
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        let n = self.path.len() - 1;
        let mut next =
            self.offsets[n] + self.sqrts[n] * track_core::standard_normal::<f64, S, R>(rng);
        self.path[n] = next;
        for ((slot, o), (g, l)) in self.path[..n]
            .iter_mut()
            .zip(&self.offsets[..n])
            .zip(self.gains.iter().zip(&self.sqrts[..n]))
            .rev()
        {
            let z = track_core::standard_normal::<f64, S, R>(rng);
            let mut x = *o;
            crate::mul_add(&mut x, g, &next);
            crate::mul_add(&mut x, l, &z);
            *slot = x;
            next = x;
        }
        Ok(())
    }

    fn path(&self) -> &[SVector<f64, S>] {
        &self.path
    }

    fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]) {
        let last = self.path[self.path.len() - 1];
        self.propagator.propagate_into(&last, rng, out);
    }

    fn forecast_limit(&self) -> Option<usize> {
        self.problem.forecast_limit()
    }
}

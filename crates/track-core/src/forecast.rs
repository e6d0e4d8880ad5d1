//! The forecast of the target's future states, the one type that filters and samplers
//! hand to the planner.

use nalgebra::{SMatrix, SVector};
use rand::Rng;
use rand::distr::Distribution;
use rand_distr::StandardNormal;

use crate::filter::{KalmanFilter, StepModels, predict};
use crate::linalg::{Real, c, check_finite, psd_sqrt, symmetrise};
use crate::{Error, Gaussian, Result};

/// A forecast of the states `x_{n+1}, .., x_{n+H}` after the present `t_p = n`.
///
/// Either Gaussian (from a Kalman filter: exact means and covariances, and whole paths
/// sampled as the Gauss-Markov chain they are) or an ensemble of sampled paths (from a
/// sampler's posterior predictive: means and covariances are the ensemble's). Both are
/// sampled as whole paths through [`Distribution`], so a planner drawing scenarios does
/// not care which it got.
///
/// ```
/// use track_core::{ContinuousModel, Fix, Gaussian, KalmanFilter, LinearGaussian};
/// use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
/// use rand::distr::Distribution;
/// use rand::SeedableRng;
///
/// let target = ContinuousModel::<f64, 4>::uniform_motion(0.5).unwrap();
/// let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
/// let model = LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 25.0).unwrap();
/// let kf = KalmanFilter::new(&model);
/// let now = Gaussian::new(Vector4::new(0.0, 0.0, 2.0, 1.0), Matrix4::identity()).unwrap();
/// let forecast = kf.forecast(&now, 6).unwrap();
/// assert_eq!(forecast.horizon(), 6);
/// assert!((forecast.marginal(6).unwrap().mean[0] - 12.0).abs() < 1e-12);
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let path: Vec<Vector4<f64>> = forecast.sample(&mut rng);
/// assert_eq!(path.len(), 6);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Forecast<T: Real, const S: usize> {
    present: usize,
    marginals: Vec<Gaussian<T, S>>,
    kind: Kind<T, S>,
}

#[derive(Debug, Clone, PartialEq)]
enum Kind<T: Real, const S: usize> {
    Gaussian {
        start_mean: SVector<T, S>,
        start_sqrt: SMatrix<T, S, S>,
        /// `(T, sqrt(Q))` of each step; one entry when all steps share them.
        steps: Vec<(SMatrix<T, S, S>, SMatrix<T, S, S>)>,
        /// The known inputs `b_{n+h}` of each step (empty without inputs).
        inputs: Vec<SVector<T, S>>,
    },
    Ensemble {
        /// Path `i` is `paths[i * H .. (i + 1) * H]`.
        paths: Vec<SVector<T, S>>,
    },
}

impl<T: Real, const S: usize> Forecast<T, S> {
    /// An ensemble forecast from sampled paths (each of the same length `H`, the states
    /// `x_{present+1} .. x_{present+H}`).
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for no paths or empty paths; [`Error::DimensionMismatch`]
    /// for paths of different lengths; [`Error::NonFinite`] for a non-finite state.
    pub fn from_paths(present: usize, paths: &[Vec<SVector<T, S>>]) -> Result<Self> {
        let first = paths.first().ok_or(Error::EmptySequence {
            what: "forecast paths",
        })?;
        let horizon = first.len();
        if horizon == 0 {
            return Err(Error::EmptySequence {
                what: "forecast path",
            });
        }
        let mut flat = Vec::with_capacity(paths.len() * horizon);
        for p in paths {
            if p.len() != horizon {
                return Err(Error::DimensionMismatch {
                    what: "forecast path length",
                    expected: horizon,
                    found: p.len(),
                });
            }
            flat.extend_from_slice(p);
        }
        Self::from_flat_paths(present, horizon, flat)
    }

    /// An ensemble forecast from paths stored one after another: path `i` is
    /// `flat[i * horizon .. (i + 1) * horizon]`.
    ///
    /// # Errors
    ///
    /// As [`Forecast::from_paths`].
    pub fn from_flat_paths(
        present: usize,
        horizon: usize,
        flat: Vec<SVector<T, S>>,
    ) -> Result<Self> {
        if horizon == 0 || flat.is_empty() {
            return Err(Error::EmptySequence {
                what: "forecast paths",
            });
        }
        if !flat.len().is_multiple_of(horizon) {
            return Err(Error::DimensionMismatch {
                what: "flat forecast paths (a multiple of the horizon)",
                expected: (flat.len() / horizon + 1) * horizon,
                found: flat.len(),
            });
        }
        for (i, x) in flat.iter().enumerate() {
            if let Err(Error::NonFinite { .. }) = check_finite(x, "forecast path state") {
                return Err(Error::NonFinite {
                    what: "forecast path state",
                    index: i,
                });
            }
        }
        let count = flat.len() / horizon;
        let nf: T = c(count as f64);
        let mut marginals = Vec::with_capacity(horizon);
        for h in 0..horizon {
            let mut mean = SVector::<T, S>::zeros();
            for i in 0..count {
                mean += flat[i * horizon + h];
            }
            mean /= nf;
            let mut cov = SMatrix::<T, S, S>::zeros();
            for i in 0..count {
                let d = flat[i * horizon + h] - mean;
                cov += d * d.transpose();
            }
            // Unbiased sample covariance; a single path has none.
            if count > 1 {
                cov /= nf - T::one();
            }
            marginals.push(Gaussian { mean, cov });
        }
        Ok(Self {
            present,
            marginals,
            kind: Kind::Ensemble { paths: flat },
        })
    }

    /// The same forecast recorded as starting after step `n`.
    #[must_use]
    pub fn at_step(mut self, n: usize) -> Self {
        self.present = n;
        self
    }

    /// The present step `n` the forecast starts after.
    pub fn present(&self) -> usize {
        self.present
    }

    /// The number of forecast steps `H`.
    pub fn horizon(&self) -> usize {
        self.marginals.len()
    }

    /// The belief about `x_{n+h}`, `h = 1..=H`.
    pub fn marginal(&self, h: usize) -> Option<&Gaussian<T, S>> {
        h.checked_sub(1).and_then(|i| self.marginals.get(i))
    }

    /// The beliefs about `x_{n+1} .. x_{n+H}`.
    pub fn marginals(&self) -> &[Gaussian<T, S>] {
        &self.marginals
    }

    /// The most probable states (for a Gaussian forecast, the means; for an ensemble, the
    /// ensemble means): the paper's `P` of section IV.
    pub fn means(&self) -> impl ExactSizeIterator<Item = SVector<T, S>> + '_ {
        self.marginals.iter().map(|g| g.mean)
    }

    /// Whether this is an ensemble of sampled paths.
    pub fn is_ensemble(&self) -> bool {
        matches!(self.kind, Kind::Ensemble { .. })
    }

    /// The number of stored paths of an ensemble forecast (`None` for a Gaussian one).
    pub fn ensemble_size(&self) -> Option<usize> {
        match &self.kind {
            Kind::Ensemble { paths } => Some(paths.len() / self.horizon()),
            Kind::Gaussian { .. } => None,
        }
    }

    /// Path `i` of an ensemble forecast.
    pub fn ensemble_path(&self, i: usize) -> Option<&[SVector<T, S>]> {
        match &self.kind {
            Kind::Ensemble { paths } => {
                let h = self.horizon();
                paths.get(i * h..(i + 1) * h)
            }
            Kind::Gaussian { .. } => None,
        }
    }

    /// Draws one whole path `x_{n+1} .. x_{n+H}` into `path`, allocating nothing.
    ///
    /// A Gaussian forecast draws `x_n` from its belief and runs the chain
    /// `x_{k+1} = T x_k + sqrt(Q) z` (plus the known input `b_{k+1}`, if any); an ensemble picks one of its paths uniformly.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when `path.len()` is not the horizon.
    pub fn sample_path_into<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
        path: &mut [SVector<T, S>],
    ) -> Result<()>
    where
        StandardNormal: Distribution<T>,
    {
        let h = self.horizon();
        if path.len() != h {
            return Err(Error::DimensionMismatch {
                what: "path buffer",
                expected: h,
                found: path.len(),
            });
        }
        match &self.kind {
            Kind::Gaussian {
                start_mean,
                start_sqrt,
                steps,
                inputs,
            } => {
                let mut x = start_mean + start_sqrt * standard_normal::<T, S, R>(rng);
                for (i, slot) in path.iter_mut().enumerate() {
                    let (t, q) = &steps[i.min(steps.len() - 1)];
                    x = t * x + q * standard_normal::<T, S, R>(rng);
                    if let Some(b) = inputs.get(i) {
                        x += b;
                    }
                    *slot = x;
                }
            }
            Kind::Ensemble { paths } => {
                let count = paths.len() / h;
                let i = uniform_index(rng, count);
                path.copy_from_slice(&paths[i * h..(i + 1) * h]);
            }
        }
        Ok(())
    }

    fn gaussian(
        present: usize,
        start: &Gaussian<T, S>,
        marginals: Vec<Gaussian<T, S>>,
        steps: Vec<(SMatrix<T, S, S>, SMatrix<T, S, S>)>,
        inputs: Vec<SVector<T, S>>,
    ) -> Self {
        Self {
            present,
            marginals,
            kind: Kind::Gaussian {
                start_mean: start.mean,
                start_sqrt: psd_sqrt(&start.cov),
                steps,
                inputs,
            },
        }
    }
}

/// A whole sampled path `x_{n+1} .. x_{n+H}`.
impl<T: Real, const S: usize> Distribution<Vec<SVector<T, S>>> for Forecast<T, S>
where
    StandardNormal: Distribution<T>,
{
    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<SVector<T, S>> {
        let mut path = vec![SVector::zeros(); self.horizon()];
        // The buffer has the horizon's length, the only error of sample_path_into.
        let _ = self.sample_path_into(rng, &mut path);
        path
    }
}

/// A vector of `S` independent standard normal draws, in index order (the draw order every
/// sampler of the workspace documents).
#[inline]
pub fn standard_normal<T: Real, const S: usize, R: Rng + ?Sized>(rng: &mut R) -> SVector<T, S>
where
    StandardNormal: Distribution<T>,
{
    SVector::from_fn(|_, _| StandardNormal.sample(rng))
}

/// A uniform index in `0..n` (`n >= 1`) by Lemire's widening multiply, so that the draw
/// needs only the core generator trait.
fn uniform_index<R: Rng + ?Sized>(rng: &mut R, n: usize) -> usize {
    let n64 = n as u64;
    let zone = u64::MAX - (u64::MAX - n64 + 1) % n64;
    loop {
        let v = rng.next_u64();
        let m = (v as u128) * (n64 as u128);
        if (m as u64) <= zone {
            return (m >> 64) as usize;
        }
    }
}

impl<T: Real, const S: usize, const M: usize> KalmanFilter<'_, T, S, M> {
    /// The forecast of `x_{n+1} .. x_{n+H}` from the present belief `x_{n|n}`, recorded as
    /// starting after step 0 (see [`Forecast::at_step`], or use
    /// [`KalmanFilter::forecast_after`] on a filter run, which records `n`).
    ///
    /// # Math
    ///
    /// ```text
    /// m_{n+h|n} = T m_{n+h-1|n},     P_{n+h|n} = T P_{n+h-1|n} Tᵀ + Q
    /// ```
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `horizon = 0`; the errors of
    /// [`Gaussian::validate`] for a bad present belief.
    pub fn forecast(&self, present: &Gaussian<T, S>, horizon: usize) -> Result<Forecast<T, S>> {
        forecast_steps(&self.model(), 0, present, horizon)
    }

    /// The forecast after the last step of a batch filter run: `x_{n+1} .. x_{n+H}` from
    /// `x_{n|n}`, recorded as starting after `n`.
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::forecast`]; [`Error::EmptySequence`] for an empty output.
    pub fn forecast_after(
        &self,
        output: &crate::FilterOutput<T, S>,
        horizon: usize,
    ) -> Result<Forecast<T, S>> {
        let last = output.last().ok_or(Error::EmptySequence {
            what: "filter output",
        })?;
        forecast_steps(&self.model(), output.len(), last, horizon)
    }
}

/// The forecast with one model per step: `models.at(k)` carries `x_{n+k-1}` to `x_{n+k}`
/// (with known inputs, `models.input(k)` is `b_{n+k}`: [`crate::ControlInputs::after`]).
/// `present_step` is recorded as the forecast's `n`.
///
/// # Errors
///
/// As [`KalmanFilter::forecast`]; [`Error::DimensionMismatch`] when the models, or the
/// inputs, cover fewer than `horizon` steps.
pub fn forecast_steps<T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>>(
    models: &Ms,
    present_step: usize,
    present: &Gaussian<T, S>,
    horizon: usize,
) -> Result<Forecast<T, S>> {
    if horizon == 0 {
        return Err(Error::InvalidParameter {
            name: "horizon",
            value: 0.0,
            reason: "a forecast needs at least one step",
        });
    }
    if let Some(n) = models.steps()
        && n < horizon
    {
        return Err(Error::DimensionMismatch {
            what: "per-step forecast models",
            expected: horizon,
            found: n,
        });
    }
    crate::inputs::check_input_steps(models, horizon, "control inputs (one per forecast step)")?;
    present.validate()?;
    let mut marginals = Vec::with_capacity(horizon);
    let mut steps = Vec::with_capacity(if models.steps().is_some() { horizon } else { 1 });
    let mut state = *present;
    let mut inputs = Vec::new();
    for k in 1..=horizon {
        let model = models.at(k);
        state = predict(model, &state);
        let b = models.input(k);
        if let Some(b) = b {
            state.mean += b;
        }
        if models.input_steps().is_some() {
            inputs.push(b.unwrap_or_else(SVector::zeros));
        }
        marginals.push(Gaussian {
            mean: state.mean,
            cov: symmetrise(&state.cov),
        });
        if models.steps().is_some() || k == 1 {
            steps.push((*model.transition(), psd_sqrt(model.process_cov())));
        }
    }
    Ok(Forecast::gaussian(
        present_step,
        present,
        marginals,
        steps,
        inputs,
    ))
}

//! The noise blocks of [`ParticleGibbs`]: the process intensity `q`, the variances of a
//! diagonal measurement covariance (the range and bearing variances of a range-bearing
//! radar) and the Student-t weights of the fixes, each drawn given the path.

use nalgebra::{SMatrix, SVector};
use rand::Rng;
use rand_distr::{Distribution, Gamma, StandardNormal};
use track_core::{
    Fix, Gaussian, LinearGaussian, Linearisation, NonlinearFilter, Observation, StepModels,
};

use super::{BackwardKernels, ParticleGibbs, SmallCholesky, masked_chol, step_factors};
use crate::noise::{
    DegreesOfFreedom, FixNoise, InverseGamma, MeasurementNoise, NoiseSettings, ProcessNoise,
    Viscosity,
};
use crate::sampler::{Parameter, Propagator};
use crate::{Error, Result};

/// The learned process intensity: its prior, the intensity the problem's `Q` was built
/// with, the problem's dynamics and the factor of its `Q`.
#[derive(Debug, Clone)]
pub(super) struct ProcessLevel<const S: usize, const MD: usize> {
    prior: InverseGamma,
    reference: f64,
    nominal: LinearGaussian<f64, S, MD>,
    nominal_chol: SmallCholesky<f64, S>,
    /// With per-step models: each step's nominal model and the factor of its `Q_k`
    /// (empty otherwise).
    nominal_steps: Vec<(LinearGaussian<f64, S, MD>, SmallCholesky<f64, S>)>,
}

/// The noise state of a [`ParticleGibbs`] that learns noise levels or weighs its fixes.
#[derive(Debug, Clone)]
pub(super) struct PathNoise<const S: usize, const MD: usize, const M: usize> {
    process: Option<ProcessLevel<S, MD>>,
    /// The priors of the learned variances `R_jj` (a diagonal `R`), or `None` (known).
    measurement: Option<[InverseGamma; M]>,
    /// The Student-t degrees of freedom, `None` for Gaussian fixes.
    nu: Option<f64>,
    /// The current `q` (the reference when known).
    q: f64,
    /// The current `R` (before the weights).
    r: SMatrix<f64, M, M>,
    /// The current weights `λ_k` (empty for Gaussian fixes).
    pub(super) weights: Vec<f64>,
    /// `R / λ_k`, per step.
    pub(super) step_cov: Vec<SMatrix<f64, M, M>>,
    pub(super) names: Vec<Parameter>,
    pub(super) values: Vec<f64>,
}

impl<const S: usize, const MD: usize, const M: usize> PathNoise<S, MD, M> {
    fn record(&mut self) {
        for (v, name) in self.values.iter_mut().zip(&self.names) {
            *v = match *name {
                Parameter::ProcessIntensity => self.q,
                Parameter::ObsCov { row, col } => self.r[(row, col)],
                _ => f64::NAN,
            };
        }
    }
}

/// An observation with another noise covariance (a step's `R / λ_k`, the learned `R`):
/// everything else is the wrapped observation's.
pub(super) struct StepNoise<'a, O, const M: usize> {
    pub(super) inner: &'a O,
    pub(super) cov: SMatrix<f64, M, M>,
}

impl<O: Observation<f64, S, M>, const S: usize, const M: usize> Observation<f64, S, M>
    for StepNoise<'_, O, M>
{
    fn measure(&self, x: &SVector<f64, S>) -> track_core::Result<SVector<f64, M>> {
        self.inner.measure(x)
    }

    fn jacobian(&self, x: &SVector<f64, S>) -> track_core::Result<SMatrix<f64, M, S>> {
        self.inner.jacobian(x)
    }

    fn measure_around(
        &self,
        center: &SVector<f64, S>,
        xs: &[SVector<f64, S>],
        ys: &mut [SVector<f64, M>],
    ) -> track_core::Result<SVector<f64, M>> {
        self.inner.measure_around(center, xs, ys)
    }

    fn noise_cov(&self) -> &SMatrix<f64, M, M> {
        &self.cov
    }

    fn angular(&self) -> [bool; M] {
        self.inner.angular()
    }

    fn residual(&self, y: &SVector<f64, M>, y_hat: &SVector<f64, M>) -> SVector<f64, M> {
        self.inner.residual(y, y_hat)
    }

    fn weighted_mean(
        &self,
        center: &SVector<f64, M>,
        w0: f64,
        others: &[SVector<f64, M>],
        wi: f64,
    ) -> SVector<f64, M> {
        self.inner.weighted_mean(center, w0, others, wi)
    }
}

/// A draw of `Gamma(shape, rate)`.
fn gamma<R: Rng + ?Sized>(shape: f64, rate: f64, rng: &mut R) -> Result<f64> {
    let g = Gamma::new(shape, 1.0 / rate).map_err(|_| Error::InvalidParameter {
        name: "gamma conditional of a fix weight",
        value: shape,
        reason: "shape and rate must be finite and > 0",
    })?;
    Ok(g.sample(rng))
}

fn unsupported(name: &'static str, reason: &'static str) -> Error {
    Error::InvalidSetting {
        name,
        value: 0,
        reason,
    }
}

impl<O: Observation<f64, S, M>, const S: usize, const MD: usize, const M: usize>
    ParticleGibbs<O, S, MD, M>
{
    /// The same sampler learning the noise levels and weighing the fixes as `settings`
    /// says; [`NoiseSettings::known`] leaves it unchanged (the same draws, bit for bit).
    ///
    /// What particle Gibbs takes:
    ///
    /// - [`ProcessNoise::Learned`]: `Q = q Q1`, `Q1 = Q / reference` (the problem's `Q`
    ///   built with intensity `reference`), prior `IG(2, reference)` by default, as
    ///   [`crate::NoiseGibbs`];
    /// - [`MeasurementNoise::PerComponent`]: the variances `R_jj` of a diagonal `R` (the
    ///   range and bearing variances of a range-bearing radar), each with its own
    ///   inverse-gamma prior (`IG(2, R_jj)` by default, centred on the observation's);
    /// - [`FixNoise::StudentT`] with [`DegreesOfFreedom::Fixed`] `ν`: fix `k`'s noise is
    ///   `N(0, R / λ_k)`, `λ_k ~ Gamma(ν/2, rate ν/2)`.
    ///
    /// One [`crate::Sampler::step`] is then the conditional SMC sweep and the joint path
    /// move under the current noise (every step's `R / λ_k` in the particles' weights,
    /// the move's target and, rebuilt after every noise draw, the UKF behind the move's
    /// proposal), then `q | x`, each `R_jj | x, λ` and each `λ_k | x, R`:
    ///
    /// ```text
    /// q | x        ~ IG(a_q + n S / 2,  b_q + ½ Σ_k d_kᵀ Q1⁻¹ d_k),   d_k = x_k - T x_{k-1}
    /// R_jj | x, λ  ~ IG(a_j + m_j / 2,  b_j + ½ Σ_{k: j observed} λ_k e_kj²)
    /// λ_k | x, R   ~ Gamma((ν + m_k)/2,  rate (ν + e_k,oᵀ R_oo⁻¹ e_k,o)/2)   (m_k observed)
    /// λ_k          ~ Gamma(ν/2, rate ν/2)                                     (lost fix)
    /// e_k = y_k ⊖ h(x_k)   (the bearing wrapped to (-π, π])
    /// ```
    ///
    /// with `m_j` the fixes observing component `j` (Gelman et al., *Bayesian Data
    /// Analysis*, 3rd ed., 2.6 and 12.1; Geweke 1993 for the weights). Each block leaves
    /// the joint posterior invariant, so the sweep does.
    ///
    /// # Errors
    ///
    /// The errors of [`NoiseSettings::validate`]; [`Error::InvalidSetting`] for what
    /// particle Gibbs does not take: the collapsed move (`marginal` must be `None`: there
    /// is no Kalman likelihood of a nonlinear radar), a learned viscosity, learned
    /// degrees of freedom, an isotropic, scaled or full `R`;
    /// [`Error::InvalidParameter`] for learned variances of an `R` that is not diagonal.
    pub fn with_noise(mut self, settings: &NoiseSettings<M>) -> Result<Self> {
        settings.validate()?;
        if settings.marginal.is_some() {
            return Err(unsupported(
                "marginal",
                "particle Gibbs has no Kalman likelihood for the collapsed move: set \
                 NoiseSettings::marginal to None (the levels are drawn given the path)",
            ));
        }
        if matches!(settings.viscosity, Viscosity::Learned { .. }) {
            return Err(unsupported(
                "viscosity",
                "particle Gibbs does not learn the viscosity (it has no conjugate step)",
            ));
        }
        let process = match settings.process {
            ProcessNoise::Known => None,
            ProcessNoise::Learned { prior, reference } => Some(ProcessLevel {
                prior: match prior {
                    Some(p) => p,
                    None => InverseGamma::centred_on(reference)?,
                },
                reference,
                nominal: self.dynamics.clone(),
                nominal_chol: self.q_chol,
                nominal_steps: match &self.steps {
                    None => Vec::new(),
                    Some(v) => v
                        .iter()
                        .cloned()
                        .zip(self.step_q.iter().map(|(ch, _)| *ch))
                        .collect(),
                },
            }),
        };
        let r = *self.observation.noise_cov();
        let measurement = match settings.measurement {
            MeasurementNoise::Known => None,
            MeasurementNoise::PerComponent { priors } => {
                for i in 0..M {
                    for j in 0..M {
                        if i != j && r[(i, j)] != 0.0 {
                            return Err(Error::InvalidParameter {
                                name: "off-diagonal entry of the measurement covariance R",
                                value: r[(i, j)],
                                reason: "must be 0 to learn its variances one by one",
                            });
                        }
                    }
                }
                let mut out = [InverseGamma {
                    shape: 2.0,
                    scale: 1.0,
                }; M];
                for (j, slot) in out.iter_mut().enumerate() {
                    *slot = match priors[j] {
                        Some(p) => p,
                        None => InverseGamma::centred_on(r[(j, j)])?,
                    };
                }
                Some(out)
            }
            MeasurementNoise::Isotropic { .. }
            | MeasurementNoise::Scaled { .. }
            | MeasurementNoise::Full { .. } => {
                return Err(unsupported(
                    "measurement",
                    "particle Gibbs learns the variances of a diagonal R one by one \
                     (MeasurementNoise::PerComponent) or none (Known)",
                ));
            }
        };
        let nu = match settings.fixes {
            FixNoise::Gaussian => None,
            FixNoise::StudentT(DegreesOfFreedom::Fixed(nu)) => Some(nu),
            FixNoise::StudentT(DegreesOfFreedom::Learned { .. }) => {
                return Err(unsupported(
                    "fixes",
                    "particle Gibbs takes Student-t fixes of known degrees of freedom \
                     (DegreesOfFreedom::Fixed)",
                ));
            }
        };
        if process.is_none() && measurement.is_none() && nu.is_none() {
            return Ok(self);
        }
        let n = self.fixes.len();
        let mut names = Vec::new();
        if process.is_some() {
            names.push(Parameter::ProcessIntensity);
        }
        if measurement.is_some() {
            names.extend((0..M).map(|j| Parameter::ObsCov { row: j, col: j }));
        }
        let q = process.as_ref().map_or(1.0, |p| p.reference);
        let mut noise = PathNoise {
            process,
            measurement,
            nu,
            q,
            r,
            weights: if nu.is_some() {
                vec![1.0; n]
            } else {
                Vec::new()
            },
            step_cov: vec![r; n],
            values: vec![0.0; names.len()],
            names,
        };
        noise.record();
        self.noise = Some(noise);
        self.refresh_noise()?;
        Ok(self)
    }

    /// Whether the sampler learns a noise level or weighs its fixes ([`Self::with_noise`]).
    pub fn learns_noise(&self) -> bool {
        self.noise.is_some()
    }

    /// The current process intensity `q` (`None` when it is not learned).
    pub fn process_intensity(&self) -> Option<f64> {
        self.noise
            .as_ref()
            .and_then(|n| n.process.as_ref().map(|_| n.q))
    }

    /// The current measurement covariance `R` (before the Student-t weights).
    pub fn obs_cov(&self) -> SMatrix<f64, M, M> {
        self.noise
            .as_ref()
            .map_or(*self.observation.noise_cov(), |n| n.r)
    }

    /// Sets the current noise levels: `q` (ignored unless learned) and the variances
    /// `R_jj` (ignored unless learned); the path is kept.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a level that is not finite and positive.
    pub fn set_noise(&mut self, q: f64, variances: &SVector<f64, M>) -> Result<()> {
        let Some(nz) = self.noise.as_mut() else {
            return Ok(());
        };
        let bad = |name, value: f64| Error::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        };
        if nz.process.is_some() {
            if !(q.is_finite() && q > 0.0) {
                return Err(bad("process intensity q", q));
            }
            nz.q = q;
        }
        if nz.measurement.is_some() {
            for j in 0..M {
                let v = variances[j];
                if !(v.is_finite() && v > 0.0) {
                    return Err(bad("measurement variance", v));
                }
                nz.r[(j, j)] = v;
            }
        }
        nz.record();
        self.refresh_noise()
    }

    /// Moves the starting noise levels by independent log-normal factors `exp(z)`,
    /// `z ~ N(0, spread²)` (over-dispersed chains for R-hat, as
    /// [`crate::NoiseGibbs::disperse_start`]); nothing (and no draw) when none is learned.
    ///
    /// # Errors
    ///
    /// As [`Self::set_noise`].
    pub fn disperse_start<R: Rng + ?Sized>(&mut self, spread: f64, rng: &mut R) -> Result<()> {
        let Some(nz) = self.noise.as_ref() else {
            return Ok(());
        };
        let mut factor = || -> f64 {
            let z: f64 = StandardNormal.sample(rng);
            (spread * z).exp()
        };
        let q = if nz.process.is_some() {
            nz.q * factor()
        } else {
            nz.q
        };
        let mut v = SVector::<f64, M>::from_fn(|j, _| nz.r[(j, j)]);
        if nz.measurement.is_some() {
            for j in 0..M {
                v[j] *= factor();
            }
        }
        self.set_noise(q, &v)
    }

    /// The conditional `q | x` of the path `path` (`None` when `q` is not learned).
    pub fn process_conditional(&self, path: &[SVector<f64, S>]) -> Option<InverseGamma> {
        let p = self.noise.as_ref()?.process.as_ref()?;
        let mut sum = 0.0;
        for k in 1..path.len() {
            let d = path[k] - self.transition_at(k) * path[k - 1];
            // Q1⁻¹ = reference Q⁻¹ for the problem's Q = reference Q1 (per step:
            // Q1_k = Q_k / reference).
            let chol = p
                .nominal_steps
                .get(k - 1)
                .map_or(&p.nominal_chol, |(_, ch)| ch);
            sum += p.reference * chol.mahalanobis(&d);
        }
        Some(
            p.prior
                .posterior((S * path.len().saturating_sub(1)) as f64, sum),
        )
    }

    /// The residuals `e_k = y_k ⊖ h(x_k)` of the path (lost components zero).
    ///
    /// # Errors
    ///
    /// [`Error::Core`] where `h` is undefined (range zero).
    fn residuals(&self, path: &[SVector<f64, S>]) -> Result<Vec<SVector<f64, M>>> {
        let mut out = Vec::with_capacity(self.fixes.len());
        for (k, fix) in self.fixes.iter().enumerate() {
            let Some(x) = path.get(k + 1) else {
                return Err(track_core::Error::DimensionMismatch {
                    what: "path",
                    expected: self.fixes.len() + 1,
                    found: path.len(),
                }
                .into());
            };
            let mut e = SVector::<f64, M>::zeros();
            if fix.observed_count() > 0 {
                let y_hat = self.observation.measure(x)?;
                e = self.observation.residual(fix.value(), &y_hat);
                for j in 0..M {
                    if !fix.observed()[j] {
                        e[j] = 0.0;
                    }
                }
            }
            out.push(e);
        }
        Ok(out)
    }

    /// The conditionals `R_jj | x, λ` of the path, `j = 0..M` (`None` when the variances
    /// are not learned).
    ///
    /// # Errors
    ///
    /// [`Error::Core`] for a path of the wrong length or where `h` is undefined on it.
    pub fn measurement_conditionals(
        &self,
        path: &[SVector<f64, S>],
    ) -> Result<Option<Vec<InverseGamma>>> {
        let Some(nz) = self.noise.as_ref() else {
            return Ok(None);
        };
        let Some(priors) = nz.measurement.as_ref() else {
            return Ok(None);
        };
        let resid = self.residuals(path)?;
        Ok(Some(variance_conditionals(
            priors,
            &self.fixes,
            &resid,
            &nz.weights,
        )))
    }

    /// The conditional `λ_k | x, R` of fix `k` (1-based) as `(shape, rate)` of a gamma
    /// distribution (`None` for Gaussian fixes or a `k` outside `1..=n`).
    ///
    /// # Errors
    ///
    /// As [`Self::measurement_conditionals`].
    pub fn weight_conditional(
        &self,
        path: &[SVector<f64, S>],
        k: usize,
    ) -> Result<Option<(f64, f64)>> {
        let Some(nz) = self.noise.as_ref() else {
            return Ok(None);
        };
        let Some(nu) = nz.nu else {
            return Ok(None);
        };
        if k == 0 || k > self.fixes.len() {
            return Ok(None);
        }
        let resid = self.residuals(path)?;
        let fix = &self.fixes[k - 1];
        weight_conditional(nu, &nz.r, fix, &resid[k - 1], k).map(Some)
    }

    /// The noise blocks of one sweep, given the current path, then the caches under the
    /// new draw.
    pub(super) fn noise_step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        if self.noise.is_none() {
            return Ok(());
        }
        let q_cond = self.process_conditional(&self.path);
        let resid = self.residuals(&self.path)?;
        let Some(nz) = self.noise.as_mut() else {
            return Ok(());
        };
        if let Some(c) = q_cond {
            nz.q = c.sample(rng)?;
        }
        if let Some(priors) = nz.measurement.as_ref() {
            let conds = variance_conditionals(priors, &self.fixes, &resid, &nz.weights);
            for (j, c) in conds.iter().enumerate() {
                nz.r[(j, j)] = c.sample(rng)?;
            }
        }
        if let Some(nu) = nz.nu {
            for (i, fix) in self.fixes.iter().enumerate() {
                let (shape, rate) = if fix.observed_count() == 0 {
                    (0.5 * nu, 0.5 * nu)
                } else {
                    weight_conditional(nu, &nz.r, fix, &resid[i], i + 1)?
                };
                nz.weights[i] = gamma(shape, rate, rng)?;
            }
        }
        nz.record();
        self.refresh_noise()
    }

    /// The caches under the current noise draw: `Q` and its factor, the forecast's
    /// dynamics, each step's factor of `R / λ_k`, and the joint path move's proposal
    /// from the UKF under the same noise (`None` where it cannot run).
    fn refresh_noise(&mut self) -> Result<()> {
        let Some(nz) = self.noise.as_mut() else {
            return Ok(());
        };
        if let Some(p) = &nz.process {
            self.dynamics = p.nominal.with_noise_scales(nz.q / p.reference, 1.0)?;
            self.q_chol = SmallCholesky::new(self.dynamics.process_cov()).ok_or(
                Error::NotPositiveDefinite {
                    matrix: "process covariance q Q1",
                    step: None,
                },
            )?;
            self.q_ln_det = self.q_chol.ln_determinant();
            self.propagator = Propagator::new(&self.dynamics);
            if let Some(steps) = self.steps.as_mut() {
                for (slot, (nominal, _)) in steps.iter_mut().zip(&p.nominal_steps) {
                    *slot = nominal.with_noise_scales(nz.q / p.reference, 1.0)?;
                }
                self.step_q = step_factors(steps)?;
            }
        }
        for (k, fix) in self.fixes.iter().enumerate() {
            let w = nz.weights.get(k).copied().unwrap_or(1.0);
            let cov = if nz.weights.is_empty() {
                nz.r
            } else {
                nz.r / w
            };
            nz.step_cov[k] = cov;
            self.r_chol[k] = masked_chol(&cov, fix, k + 1)?;
        }
        if let Some(c) = self.settings.path_move_inflation {
            self.backward = self
                .filtered_under_noise()
                .and_then(|f| BackwardKernels::new(&self.models(), &self.prior, &f, c));
        }
        Ok(())
    }

    /// The UKF's filtered beliefs under the current `Q` and each step's `R / λ_k`
    /// (`None` where it fails, e.g. at range zero).
    fn filtered_under_noise(&self) -> Option<Vec<Gaussian<f64, S>>> {
        let nz = self.noise.as_ref()?;
        let mut state = self.prior;
        let mut out = Vec::with_capacity(self.fixes.len());
        let models = self.models();
        for (i, (fix, cov)) in self.fixes.iter().zip(&nz.step_cov).enumerate() {
            let obs = StepNoise {
                inner: &self.observation,
                cov: *cov,
            };
            let f = NonlinearFilter::new(models.at(i + 1), &obs, Linearisation::default()).ok()?;
            state = f.step(&state, fix).ok()?.posterior;
            out.push(state);
        }
        Some(out)
    }

    /// The EKF update of `predicted` with fix `k` under step `k`'s covariance (the
    /// linearised proposal's), `None` where it cannot be formed.
    pub(super) fn step_update(
        &self,
        k: usize,
        predicted: &Gaussian<f64, S>,
    ) -> Option<Gaussian<f64, S>> {
        let fix = &self.fixes[k - 1];
        match self.noise.as_ref() {
            None => {
                let f = NonlinearFilter::new(
                    &self.dynamics,
                    &self.observation,
                    Linearisation::Extended,
                )
                .ok()?;
                f.update(predicted, fix).ok().map(|u| u.posterior)
            }
            Some(nz) => {
                let obs = StepNoise {
                    inner: &self.observation,
                    cov: nz.step_cov[k - 1],
                };
                let f = NonlinearFilter::new(&self.dynamics, &obs, Linearisation::Extended).ok()?;
                f.update(predicted, fix).ok().map(|u| u.posterior)
            }
        }
    }
}

/// `R_jj | x, λ ~ IG(a_j + m_j / 2, b_j + ½ Σ_{k: j observed} λ_k e_kj²)`.
fn variance_conditionals<const M: usize>(
    priors: &[InverseGamma; M],
    fixes: &[Fix<f64, M>],
    resid: &[SVector<f64, M>],
    weights: &[f64],
) -> Vec<InverseGamma> {
    (0..M)
        .map(|j| {
            let (mut count, mut sum) = (0.0, 0.0);
            for (i, (fix, e)) in fixes.iter().zip(resid).enumerate() {
                if fix.observed()[j] {
                    let w = weights.get(i).copied().unwrap_or(1.0);
                    count += 1.0;
                    sum += w * e[j] * e[j];
                }
            }
            priors[j].posterior(count, sum)
        })
        .collect()
}

/// `λ_k | x, R ~ Gamma((ν + m_k)/2, rate (ν + e_oᵀ R_oo⁻¹ e_o)/2)` as `(shape, rate)`.
fn weight_conditional<const M: usize>(
    nu: f64,
    r: &SMatrix<f64, M, M>,
    fix: &Fix<f64, M>,
    e: &SVector<f64, M>,
    step: usize,
) -> Result<(f64, f64)> {
    let m = fix.observed_count() as f64;
    if m == 0.0 {
        return Ok((0.5 * nu, 0.5 * nu));
    }
    let (ch, _) = masked_chol(r, fix, step)?;
    let d = ch.mahalanobis(e);
    Ok((0.5 * (nu + m), 0.5 * (nu + d)))
}

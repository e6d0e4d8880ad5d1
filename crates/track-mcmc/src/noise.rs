//! Priors and settings of the noise-learning sampler ([`crate::NoiseGibbs`]): the
//! inverse-gamma and inverse-Wishart priors of the noise levels, the gamma prior of the
//! Student-t degrees of freedom, and [`NoiseSettings`], which says what is learned.

use nalgebra::{Cholesky, Const, SMatrix};
use rand::Rng;
use rand_distr::{ChiSquared, Distribution, Gamma, StandardNormal};

use crate::{Error, Result};

fn positive(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// A draw of `Gamma(shape, scale = 1)`, `shape > 0` (checked by the callers; a NaN
/// for an invalid shape, which they never pass).
#[inline]
fn gamma_unit<R: Rng + ?Sized>(shape: f64, rng: &mut R) -> f64 {
    Gamma::new(shape, 1.0).map_or(f64::NAN, |g| g.sample(rng))
}

/// The inverse-gamma distribution `IG(a, b)` of a variance-like parameter.
///
/// # Math
///
/// ```text
/// p(x) = b^a / Γ(a) x^(-a-1) exp(-b / x),   x > 0,   a > 0 (shape), b > 0 (scale)
/// mean b / (a - 1) (a > 1),  mode b / (a + 1),  x ~ IG(a, b) <=> 1/x ~ Gamma(a, rate b)
/// ```
///
/// It is conjugate to the variance of Gaussian residuals: `m` residuals `e_i ~ N(0, x
/// c_i)` with known `c_i` turn `IG(a, b)` into `IG(a + m/2, b + Σ e_i² / (2 c_i))`
/// ([`InverseGamma::posterior`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseGamma {
    /// The shape `a > 0`.
    pub shape: f64,
    /// The scale `b > 0` (same unit as the parameter).
    pub scale: f64,
}

impl InverseGamma {
    /// `IG(shape, scale)`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] unless both are finite and positive.
    pub fn new(shape: f64, scale: f64) -> Result<Self> {
        let s = Self { shape, scale };
        s.validate()?;
        Ok(s)
    }

    /// The weakly informative default centred on a nominal value: `IG(2, nominal)`,
    /// whose mean is `nominal` and whose variance is infinite (a factor of a few either
    /// way costs little prior density).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] unless `nominal` is finite and positive.
    pub fn centred_on(nominal: f64) -> Result<Self> {
        positive("nominal noise level", nominal)?;
        Self::new(2.0, nominal)
    }

    /// Checks the shape and scale.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] unless both are finite and positive.
    pub fn validate(&self) -> Result<()> {
        positive("inverse-gamma shape", self.shape)?;
        positive("inverse-gamma scale", self.scale)
    }

    /// The mean `b / (a - 1)`, if `a > 1`.
    pub fn mean(&self) -> Option<f64> {
        (self.shape > 1.0).then(|| self.scale / (self.shape - 1.0))
    }

    /// The conjugate update with `count` residuals whose weighted sum of squares is
    /// `sum_sq`: `IG(a + count/2, b + sum_sq/2)`.
    #[must_use]
    pub fn posterior(&self, count: f64, sum_sq: f64) -> Self {
        Self {
            shape: self.shape + 0.5 * count,
            scale: self.scale + 0.5 * sum_sq,
        }
    }

    /// One draw, `b / g` with `g ~ Gamma(a, 1)`.
    ///
    /// # Errors
    ///
    /// As [`InverseGamma::validate`] (the fields are public, so a literal may be
    /// invalid).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<f64> {
        self.validate()?;
        Ok(self.scale / gamma_unit(self.shape, rng))
    }
}

/// The inverse-Wishart distribution `IW(ν, Ψ)` of a full `M x M` measurement
/// covariance.
///
/// # Math
///
/// ```text
/// p(R) ∝ |R|^(-(ν + M + 1)/2) exp(-tr(Ψ R⁻¹) / 2),   ν > M - 1,  Ψ positive definite
/// mean Ψ / (ν - M - 1) (ν > M + 1)
/// conjugate update with residuals e_k ~ N(0, R / w_k):  IW(ν + K, Ψ + Σ_k w_k e_k e_kᵀ)
/// draw (Bartlett): Ψ = U Uᵀ, A lower triangular, A_ii² ~ χ²(ν - i) (i = 0..M-1),
///                  A_ij ~ N(0, 1) (i > j);  B = U A⁻ᵀ;  R = B Bᵀ
/// ```
///
/// (`R⁻¹ = U⁻ᵀ A Aᵀ U⁻¹ ~ Wishart(ν, Ψ⁻¹)`, Bartlett's decomposition.)
///
/// # References
///
/// M. S. Bartlett, "On the theory of statistical regression", Proc. R. Soc. Edinburgh 53,
/// 1933; A. Gelman et al., *Bayesian Data Analysis*, 3rd ed., section 3.6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseWishart<const M: usize> {
    /// The degrees of freedom `ν > M - 1`.
    pub dof: f64,
    /// The scale matrix `Ψ` (positive definite, m²).
    pub scale: SMatrix<f64, M, M>,
}

impl<const M: usize> InverseWishart<M> {
    /// `IW(dof, scale)`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `dof <= M - 1` or non-finite;
    /// [`Error::NotPositiveDefinite`] for a scale that is not symmetric positive
    /// definite.
    pub fn new(dof: f64, scale: SMatrix<f64, M, M>) -> Result<Self> {
        let s = Self { dof, scale };
        s.validate()?;
        Ok(s)
    }

    /// The weakly informative default centred on a nominal covariance:
    /// `IW(M + 3, 2 R_nominal)`, whose mean is `R_nominal`.
    ///
    /// # Errors
    ///
    /// As [`InverseWishart::new`].
    pub fn centred_on(nominal: &SMatrix<f64, M, M>) -> Result<Self> {
        Self::new(M as f64 + 3.0, nominal * 2.0)
    }

    /// Checks the degrees of freedom and the scale.
    ///
    /// # Errors
    ///
    /// As [`InverseWishart::new`].
    pub fn validate(&self) -> Result<()> {
        if !(self.dof.is_finite() && self.dof > M as f64 - 1.0) {
            return Err(Error::InvalidParameter {
                name: "inverse-Wishart degrees of freedom",
                value: self.dof,
                reason: "must be finite and > M - 1",
            });
        }
        let asym = (self.scale - self.scale.transpose()).amax();
        if !self.scale.iter().all(|v| v.is_finite())
            || asym > 1e-12 * self.scale.amax().max(1.0)
            || Cholesky::<f64, Const<M>>::new(self.scale).is_none()
        {
            return Err(Error::NotPositiveDefinite {
                matrix: "inverse-Wishart scale",
                step: None,
            });
        }
        Ok(())
    }

    /// The mean `Ψ / (ν - M - 1)`, if `ν > M + 1`.
    pub fn mean(&self) -> Option<SMatrix<f64, M, M>> {
        (self.dof > M as f64 + 1.0).then(|| self.scale / (self.dof - M as f64 - 1.0))
    }

    /// One draw by Bartlett's decomposition (see the type's `# Math`).
    ///
    /// # Errors
    ///
    /// [`Error::NotPositiveDefinite`] when the scale is not positive definite
    /// (numerically, after an update).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<SMatrix<f64, M, M>> {
        let u = Cholesky::<f64, Const<M>>::new(self.scale)
            .ok_or(Error::NotPositiveDefinite {
                matrix: "inverse-Wishart scale",
                step: None,
            })?
            .l();
        let mut a = SMatrix::<f64, M, M>::zeros();
        for i in 0..M {
            let chi =
                ChiSquared::new(self.dof - i as f64).map_err(|_| Error::InvalidParameter {
                    name: "inverse-Wishart degrees of freedom",
                    value: self.dof,
                    reason: "must be finite and > M - 1",
                })?;
            a[(i, i)] = chi.sample(rng).sqrt();
            for j in 0..i {
                a[(i, j)] = StandardNormal.sample(rng);
            }
        }
        // Bᵀ = A⁻¹ Uᵀ (A lower triangular, positive diagonal almost surely).
        let bt = a
            .solve_lower_triangular(&u.transpose())
            .ok_or(Error::NotPositiveDefinite {
                matrix: "Bartlett factor",
                step: None,
            })?;
        let r = bt.transpose() * bt;
        Ok((r + r.transpose()) * 0.5)
    }
}

/// A gamma prior `Gamma(shape a, rate b)` on the Student-t degrees of freedom `ν`.
///
/// # Math
///
/// ```text
/// p(ν) = b^a / Γ(a) ν^(a-1) exp(-b ν),   ν > 0
/// default a = 2, b = 0.1: mean 20, mode 10 (Juárez & Steel 2010)
/// ```
///
/// # References
///
/// M. A. Juárez and M. F. J. Steel, "Model-based clustering of non-Gaussian panel data
/// based on skew-t distributions", J. Business & Economic Statistics 28(1), 2010.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GammaPrior {
    /// The shape `a > 0`.
    pub shape: f64,
    /// The rate `b > 0` (1 / degrees of freedom).
    pub rate: f64,
}

impl Default for GammaPrior {
    /// `Gamma(2, 0.1)` (Juárez & Steel 2010).
    fn default() -> Self {
        Self {
            shape: 2.0,
            rate: 0.1,
        }
    }
}

impl GammaPrior {
    /// Checks the shape and rate.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] unless both are finite and positive.
    pub fn validate(&self) -> Result<()> {
        positive("degrees-of-freedom prior shape", self.shape)?;
        positive("degrees-of-freedom prior rate", self.rate)
    }

    /// `ln p(ν)` up to its constant.
    pub fn ln_density(&self, nu: f64) -> f64 {
        (self.shape - 1.0) * nu.ln() - self.rate * nu
    }
}

/// What the sampler knows about the process noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ProcessNoise {
    /// The problem's `Q_k` are the truth.
    Known,
    /// `Q_k = q Q1_k` with `q` unknown, `Q1_k = Q_k / reference` (the problem's models were
    /// built with intensity `reference`: the `accel_psd` given to
    /// `ContinuousModel::viscous`, so `q` is in m²/s³; or 1, so `q` multiplies the
    /// problem's `Q_k`). Exact discretisation makes `Q_k` linear in the density, so
    /// irregular intervals keep the inverse-gamma step conjugate.
    Learned {
        /// The prior of `q`; `None` for the default `IG(2, reference)`
        /// ([`InverseGamma::centred_on`] the model's intensity).
        prior: Option<InverseGamma>,
        /// The intensity the problem's `Q_k` were built with (> 0).
        reference: f64,
    },
}

/// What the sampler knows about the measurement noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MeasurementNoise<const M: usize> {
    /// The problem's `R_k` are the truth (up to the Student-t weights).
    Known,
    /// `R = s² I` with `s²` unknown (m²).
    Isotropic {
        /// The prior of `s²`; `None` for the default `IG(2, s²_nominal)`, `s²_nominal` the
        /// mean diagonal entry of the problem's `R` (of its first step).
        prior: Option<InverseGamma>,
    },
    /// `R = s² R1` with `s²` unknown and `R1` a known shape: anisotropic (different
    /// variances per axis) or correlated, a user's calibration of the radar up to its
    /// overall level. `Isotropic` is the case `R1 = I`.
    Scaled {
        /// The unit covariance `R1` (symmetric positive definite, any units: `s²` is
        /// dimensionless relative to it).
        unit: SMatrix<f64, M, M>,
        /// The prior of `s²`; `None` for the default `IG(2, s²_nominal)`, `s²_nominal =
        /// tr(R1⁻¹ R) / M` for the problem's `R` of its first step (1 when `R = R1`).
        prior: Option<InverseGamma>,
    },
    /// A full `R` unknown.
    Full {
        /// The prior of `R`; `None` for the default `IW(M + 3, 2 R_nominal)` (mean
        /// `R_nominal`, the problem's `R` of its first step).
        prior: Option<InverseWishart<M>>,
    },
    /// A diagonal `R = diag(s_1², .., s_M²)` with each variance unknown: the range and
    /// bearing variances of a range-bearing radar (m², rad²), learned by
    /// [`crate::ParticleGibbs::with_noise`] (the linear [`crate::NoiseGibbs`] learns
    /// `Isotropic`, `Scaled` or `Full` instead and refuses this one).
    PerComponent {
        /// The prior of each `s_j²`; `None` for the default `IG(2, R_jj)` centred on the
        /// observation's variance.
        priors: [Option<InverseGamma>; M],
    },
}

/// What the sampler knows about the viscosity `g` (1/s) of the target's motion
/// (`dv/dt = -g v + noise`, `ContinuousModel::viscous`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Viscosity {
    /// The problem's transitions are the truth.
    Known,
    /// `g` unknown. The problem's models must be the viscous model discretised at
    /// viscosity `reference` (any intervals: each step's interval is recovered from its
    /// transition, and checked against the closed form); the transition `T_k(g)` and the
    /// unit process covariance `Q1_k(g)` follow `g` through the exact discretisation.
    /// `g` joins the collapsed move ([`MarginalMove`], required), on the log scale.
    Learned {
        /// The prior of `g`; `None` for `Gamma(2, rate 2 / reference)` (mean `reference`).
        prior: Option<GammaPrior>,
        /// The viscosity (1/s, > 0) the problem's models were discretised with; the chain
        /// starts there.
        reference: f64,
    },
}

/// The Student-t degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DegreesOfFreedom {
    /// `ν` known (> 0).
    Fixed(f64),
    /// `ν` unknown: a random-walk Metropolis step on `ln ν` each sweep.
    Learned {
        /// The prior of `ν`.
        prior: GammaPrior,
        /// The starting value (> 0).
        initial: f64,
        /// The standard deviation of the random-walk proposal on `ln ν` (> 0).
        step: f64,
    },
}

impl DegreesOfFreedom {
    /// `ν` learned from the default `Gamma(2, 0.1)` prior, starting at 4, with a
    /// proposal sd of 0.5 on `ln ν`.
    pub fn learned() -> Self {
        Self::Learned {
            prior: GammaPrior::default(),
            initial: 4.0,
            step: 0.5,
        }
    }
}

/// The distribution of a fix's error around `C x_k`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum FixNoise {
    /// Gaussian, `N(0, R)`.
    #[default]
    Gaussian,
    /// Student-t with `ν` degrees of freedom and scale `R`, as a Gaussian scale mixture:
    /// `N(0, R / w_k)`, `w_k ~ Gamma(ν/2, rate ν/2)`.
    StudentT(DegreesOfFreedom),
}

/// The collapsed Metropolis-Hastings move of the learned `(q, s²)`, drawn from their
/// marginal posterior `p(q, s² | y, w)` with the path integrated out by the Kalman filter
/// (its log-likelihood), before the path is drawn given them.
///
/// The inverse-gamma Gibbs steps given the path are exact but mix slowly: the path pins
/// `q` to within a few per cent while `p(q | y)` is tens of per cent wide, so a chain of
/// Gibbs steps alone has an autocorrelation time of tens of sweeps in `q`. This move
/// removes that coupling; it costs no more than the Gibbs steps in carry mode (below),
/// one more forward filter per sweep otherwise.
///
/// # Math
///
/// ```text
/// θ = (ln q, ln s²)   (the learned ones)
/// target  π(θ) = p(y_{1:n} | q, s², w) p(q) p(s²) q s²      (the filter's ln p(y), Jacobian)
/// sweeps 1..adapt:  random walk θ' = θ + 2.38/sqrt(d) L z,  L Lᵀ = Σ̂ (running, from sweep adapt/2)
/// afterwards:       independence proposal θ' ~ t_5(μ̂, Σ̂) frozen at sweep adapt
/// accept with probability min(1, π(θ') g(θ) / (π(θ) g(θ')))
/// ```
///
/// The proposal adapts during the first `adapt` sweeps of each chain only (the running
/// moments from sweep `adapt / 4` on), so the chain is a fixed Markov chain after them:
/// the warm-up must be at least `adapt` sweeps ([`crate::run_noise`] checks it, and
/// lengthens the adaptation to half of a longer warm-up).
///
/// With Gaussian fixes and `R = s² I` or known (nothing but this move changes the step
/// models between sweeps), the frozen move runs in *carry mode*: the forward filter and
/// the backward factors of the current `θ` are kept from the previous sweep, so a sweep
/// costs one forward filter (the proposal's), the backward pass only when the proposal
/// is accepted, and the path draw; the inverse-gamma steps of the moved parameters run
/// during the adaptation only (after it they would invalidate the carried filter, for
/// less mixing than the move's). Otherwise (Student-t weights, a full `R`) the move
/// filters under the current and the proposed `θ` every sweep and the Gibbs steps run
/// every sweep.
///
/// # References
///
/// H. Haario, E. Saksman, J. Tamminen, "An adaptive Metropolis algorithm", Bernoulli 7,
/// 2001; D. A. van Dyk and T. Park, "Partially collapsed Gibbs samplers", JASA 103, 2008.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MarginalMove {
    /// Sweeps of adaptation (0: a random walk of fixed scale 0.3 on `ln q`, `ln s²`).
    pub adapt: usize,
}

impl Default for MarginalMove {
    /// 200 sweeps of adaptation.
    fn default() -> Self {
        Self { adapt: 200 }
    }
}

/// What the noise-learning sampler learns, with which priors.
///
/// The default learns `q` (a multiplier of the problem's `Q_k`, `reference = 1`, prior
/// `IG(2, 1)`) and `s²` of `R = s² I` (prior `IG(2, s²_nominal)`), with Gaussian fixes
/// and the collapsed move ([`MarginalMove`], 200 sweeps of adaptation): the problem's
/// model is the nominal guess, the priors are centred on it and have infinite variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSettings<const M: usize> {
    /// The process noise.
    pub process: ProcessNoise,
    /// The measurement noise.
    pub measurement: MeasurementNoise<M>,
    /// The distribution of the fix errors.
    pub fixes: FixNoise,
    /// The collapsed move of the learned `q`, `s²` (`None`: inverse-gamma Gibbs steps
    /// only).
    pub marginal: Option<MarginalMove>,
    /// The viscosity of the target's motion.
    pub viscosity: Viscosity,
}

impl<const M: usize> Default for NoiseSettings<M> {
    fn default() -> Self {
        Self {
            process: ProcessNoise::Learned {
                prior: None,
                reference: 1.0,
            },
            measurement: MeasurementNoise::Isotropic { prior: None },
            fixes: FixNoise::Gaussian,
            marginal: Some(MarginalMove::default()),
            viscosity: Viscosity::Known,
        }
    }
}

impl<const M: usize> NoiseSettings<M> {
    /// Nothing learned, Gaussian fixes: the sampler is the plain blocked sampler.
    pub fn known() -> Self {
        Self {
            process: ProcessNoise::Known,
            measurement: MeasurementNoise::Known,
            fixes: FixNoise::Gaussian,
            marginal: None,
            viscosity: Viscosity::Known,
        }
    }

    /// The same settings with (`Some`) or without (`None`) the collapsed move of `q`, `s²`.
    #[must_use]
    pub fn with_marginal_move(mut self, marginal: Option<MarginalMove>) -> Self {
        self.marginal = marginal;
        self
    }

    /// The same settings with another process-noise choice.
    #[must_use]
    pub fn with_process(mut self, process: ProcessNoise) -> Self {
        self.process = process;
        self
    }

    /// The same settings learning `q` of `Q_k = q Q1_k`, the problem's `Q_k` having been
    /// built with intensity `reference`, with `prior` (`None`: `IG(2, reference)`).
    #[must_use]
    pub fn with_learned_process(mut self, reference: f64, prior: Option<InverseGamma>) -> Self {
        self.process = ProcessNoise::Learned { prior, reference };
        self
    }

    /// The same settings with another measurement-noise choice.
    #[must_use]
    pub fn with_measurement(mut self, measurement: MeasurementNoise<M>) -> Self {
        self.measurement = measurement;
        self
    }

    /// The same settings learning the viscosity `g` of a problem discretised at viscosity
    /// `reference`, with `prior` (`None`: `Gamma(2, rate 2 / reference)`).
    #[must_use]
    pub fn with_learned_viscosity(mut self, reference: f64, prior: Option<GammaPrior>) -> Self {
        self.viscosity = Viscosity::Learned { prior, reference };
        self
    }

    /// The same settings with Student-t fixes of `nu` known degrees of freedom.
    #[must_use]
    pub fn with_student_t(mut self, nu: f64) -> Self {
        self.fixes = FixNoise::StudentT(DegreesOfFreedom::Fixed(nu));
        self
    }

    /// The same settings with Student-t fixes whose degrees of freedom are learned
    /// ([`DegreesOfFreedom::learned`] defaults).
    #[must_use]
    pub fn with_learned_student_t(mut self) -> Self {
        self.fixes = FixNoise::StudentT(DegreesOfFreedom::learned());
        self
    }

    /// Checks every setting.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a non-positive or non-finite prior parameter,
    /// reference intensity, degrees of freedom (`ν <= 0`), starting value or proposal
    /// step; [`Error::NotPositiveDefinite`] for an inverse-Wishart scale that is not
    /// positive definite.
    pub fn validate(&self) -> Result<()> {
        if let ProcessNoise::Learned { prior, reference } = self.process {
            positive("process-noise reference intensity", reference)?;
            if let Some(p) = prior {
                positive("process-noise prior shape", p.shape)?;
                positive("process-noise prior scale", p.scale)?;
            }
        }
        match self.measurement {
            MeasurementNoise::Known => {}
            MeasurementNoise::Isotropic { prior } => {
                if let Some(p) = prior {
                    positive("measurement-noise prior shape", p.shape)?;
                    positive("measurement-noise prior scale", p.scale)?;
                }
            }
            MeasurementNoise::Scaled { unit, prior } => {
                let asym = (unit - unit.transpose()).amax();
                if !unit.iter().all(|v| v.is_finite())
                    || asym > 1e-12 * unit.amax().max(f64::MIN_POSITIVE)
                    || Cholesky::<f64, Const<M>>::new(unit).is_none()
                {
                    return Err(Error::NotPositiveDefinite {
                        matrix: "unit measurement covariance R1 (of R = s² R1)",
                        step: None,
                    });
                }
                if let Some(p) = prior {
                    positive("measurement-noise prior shape", p.shape)?;
                    positive("measurement-noise prior scale", p.scale)?;
                }
            }
            MeasurementNoise::Full { prior } => {
                if let Some(p) = prior {
                    p.validate()?;
                }
            }
            MeasurementNoise::PerComponent { priors } => {
                for p in priors.iter().flatten() {
                    positive("measurement-noise prior shape", p.shape)?;
                    positive("measurement-noise prior scale", p.scale)?;
                }
            }
        }
        if let Viscosity::Learned { prior, reference } = self.viscosity {
            positive("viscosity reference", reference)?;
            if let Some(p) = prior {
                positive("viscosity prior shape", p.shape)?;
                positive("viscosity prior rate", p.rate)?;
            }
            if self.marginal.is_none() {
                return Err(Error::InvalidSetting {
                    name: "marginal",
                    value: 0,
                    reason: "learning the viscosity needs the collapsed move \
                             (NoiseSettings::marginal = Some(..)): g has no conjugate step",
                });
            }
        }
        match self.fixes {
            FixNoise::Gaussian => {}
            FixNoise::StudentT(DegreesOfFreedom::Fixed(nu)) => positive("degrees of freedom", nu)?,
            FixNoise::StudentT(DegreesOfFreedom::Learned {
                prior,
                initial,
                step,
            }) => {
                prior.validate()?;
                positive("degrees of freedom (initial)", initial)?;
                positive("degrees-of-freedom proposal step", step)?;
            }
        }
        Ok(())
    }
}

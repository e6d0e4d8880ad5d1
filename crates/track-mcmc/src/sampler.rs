//! The sampler trait and the posterior-predictive propagation shared by the samplers.

use nalgebra::{SMatrix, SVector};
use rand::Rng;
use track_core::LinearGaussian;

use crate::Result;

/// A Markov chain over the path `x_0 .. x_n` of one track.
///
/// A sampler owns its state (the current path and its preallocated buffers) and never a
/// generator: the runner owns one stream per chain and passes it to every
/// [`Sampler::step`]. One step is one sweep (every state updated once).
///
/// The trait is the seam for further Gibbs steps: a sampler that also learns noise
/// levels (an inverse-gamma step for the process-noise scale, latent Student-t weights of
/// the fixes) implements `step` as "draw the path given the current noise model, then the
/// noise given the path", reading [`Sampler::path`], and its [`Sampler::predict_into`]
/// propagates with the current noise draw, so the runner, the storage, the diagnostics
/// and the forecast need no change.
pub trait Sampler<const S: usize> {
    /// One sweep of the chain.
    ///
    /// # Errors
    ///
    /// Only numerical failures of the sampler (a covariance that stopped being positive
    /// definite); the settings were checked at construction.
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()>;

    /// The current path `x_0 .. x_n` (`n + 1` states).
    fn path(&self) -> &[SVector<f64, S>];

    /// One posterior-predictive path `x_{n+1} .. x_{n+H}` (`H = out.len()`) from the
    /// current `x_n`, with fresh process noise under the sampler's current model.
    fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]);

    /// The scalar parameters the sampler draws alongside the path (the noise levels of
    /// [`crate::NoiseGibbs`]), in a fixed order; none for a sampler with known noise.
    /// The runner traces every one of them at every kept draw.
    fn parameters(&self) -> &[Parameter] {
        &[]
    }

    /// The current draw of each of [`Sampler::parameters`], in the same order.
    fn parameter_values(&self) -> &[f64] {
        &[]
    }

    /// The current latent weight `w_k` of each fix `k = 1..n` (Student-t fixes as a
    /// scale mixture, [`crate::NoiseGibbs`]); empty when the fixes are not weighted. The
    /// runner keeps their running posterior means ([`crate::Posterior::fix_weights`]).
    fn fix_weights(&self) -> &[f64] {
        &[]
    }

    /// The longest posterior-predictive horizon [`Sampler::predict_into`] can propagate
    /// (`None`, the default: any). A problem with known control inputs covers only the
    /// forecast steps it has inputs for; the runner refuses a longer horizon.
    fn forecast_limit(&self) -> Option<usize> {
        None
    }
}

/// A scalar model parameter a sampler draws alongside the path, traced by the runner
/// like a state component ([`crate::Posterior::parameter`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Parameter {
    /// The process-noise intensity `q` of `Q_k = q Q1_k` (m²/s³ for the paper's white
    /// acceleration).
    ProcessIntensity,
    /// The measurement variance `s²` of `R = s² I` (m²).
    MeasurementVariance,
    /// The entry `(row, col)`, `row <= col`, of a full measurement covariance `R` (m² for
    /// a Cartesian radar), or a learned variance `(j, j)` of a diagonal one (particle Gibbs:
    /// `(0, 0)` the range variance in m², `(1, 1)` the bearing variance in rad²).
    ObsCov {
        /// The row.
        row: usize,
        /// The column (`>= row`).
        col: usize,
    },
    /// The degrees of freedom `ν` of Student-t fixes.
    DegreesOfFreedom,
    /// The viscosity `g` of the target's motion (1/s).
    Viscosity,
    /// A parameter of a user's own [`crate::GibbsBlock`], by its name.
    Custom(&'static str),
}

impl core::fmt::Display for Parameter {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::ProcessIntensity => write!(f, "q"),
            Self::MeasurementVariance => write!(f, "s2"),
            Self::ObsCov { row, col } => write!(f, "R[{row},{col}]"),
            Self::DegreesOfFreedom => write!(f, "nu"),
            Self::Viscosity => write!(f, "g"),
            Self::Custom(name) => write!(f, "{name}"),
        }
    }
}

/// `Sampler` for a pointer to a sampler, every method forwarded (the defaulted ones too,
/// so that a boxed noise sampler still reports its parameters and weights): one body for
/// every pointer type, so that a method added to the trait is forwarded by all of them.
macro_rules! forward_sampler {
    ($($pointer:ty),+) => {$(
        impl<const S: usize, X: Sampler<S> + ?Sized> Sampler<S> for $pointer {
            fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
                (**self).step(rng)
            }
            fn path(&self) -> &[SVector<f64, S>] {
                (**self).path()
            }
            fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]) {
                (**self).predict_into(rng, out)
            }
            fn parameters(&self) -> &[Parameter] {
                (**self).parameters()
            }
            fn parameter_values(&self) -> &[f64] {
                (**self).parameter_values()
            }
            fn fix_weights(&self) -> &[f64] {
                (**self).fix_weights()
            }
            fn forecast_limit(&self) -> Option<usize> {
                (**self).forecast_limit()
            }
        }
    )+};
}

forward_sampler!(Box<X>, &mut X);

/// The object-safe face of [`Sampler`], for a sampler chosen at run time or a
/// collection of different samplers: `Box<dyn DynSampler<S> + Send>` is itself a
/// [`Sampler`] (through the `Box` forwarding), so it goes to [`crate::run_chains`] like
/// any other.
///
/// Every [`Sampler`] is a `DynSampler`; implement [`Sampler`], never this trait. The
/// generator reaches the boxed sampler as `&mut dyn Rng`: the draws are the same as
/// through the generic path (the same generator, the same calls), one virtual call per
/// draw dearer.
///
/// ```
/// use rand::SeedableRng;
/// use rand_chacha::ChaCha8Rng;
/// # use nalgebra::{Matrix2, Matrix4, Vector4};
/// # use track_core::{simulate, position_observation, ContinuousModel, Gaussian, LinearGaussian};
/// use track_mcmc::{BlockedGibbs, DynSampler, RunSettings, SingleSiteGibbs, StateSpace, run_chains};
///
/// # fn main() -> Result<(), track_mcmc::Error> {
/// # let model = LinearGaussian::from_continuous(&ContinuousModel::viscous(0.1, 0.5)?, 1.0, position_observation()?, Matrix2::identity() * 16.0)?;
/// # let prior = Gaussian::new(Vector4::new(0.0, 0.0, 2.0, 1.0), Matrix4::identity() * 10.0)?;
/// # let sim = simulate(&&model, &prior, 10, &mut ChaCha8Rng::seed_from_u64(1))?;
/// let problem = StateSpace::new(model, prior, sim.fixes)?;
/// let use_blocked = true; // a choice made at run time
/// let settings = RunSettings::default().with_iterations(10, 50);
/// let post = run_chains(&settings, |_, _| -> Result<Box<dyn DynSampler<4> + Send>, _> {
///     Ok(if use_blocked {
///         Box::new(BlockedGibbs::new(problem.clone())?)
///     } else {
///         Box::new(SingleSiteGibbs::new(problem.clone())?)
///     })
/// })?;
/// assert_eq!(post.n(), 10);
/// # Ok(())
/// # }
/// ```
pub trait DynSampler<const S: usize> {
    /// [`Sampler::step`] with a type-erased generator.
    ///
    /// # Errors
    ///
    /// As [`Sampler::step`].
    fn step_dyn(&mut self, rng: &mut dyn Rng) -> Result<()>;
    /// [`Sampler::path`].
    fn path_dyn(&self) -> &[SVector<f64, S>];
    /// [`Sampler::predict_into`] with a type-erased generator.
    fn predict_into_dyn(&self, rng: &mut dyn Rng, out: &mut [SVector<f64, S>]);
    /// [`Sampler::parameters`].
    fn parameters_dyn(&self) -> &[Parameter];
    /// [`Sampler::parameter_values`].
    fn parameter_values_dyn(&self) -> &[f64];
    /// [`Sampler::fix_weights`].
    fn fix_weights_dyn(&self) -> &[f64];
    /// [`Sampler::forecast_limit`].
    fn forecast_limit_dyn(&self) -> Option<usize>;
}

impl<const S: usize, X: Sampler<S>> DynSampler<S> for X {
    fn step_dyn(&mut self, rng: &mut dyn Rng) -> Result<()> {
        self.step(rng)
    }
    fn path_dyn(&self) -> &[SVector<f64, S>] {
        self.path()
    }
    fn predict_into_dyn(&self, rng: &mut dyn Rng, out: &mut [SVector<f64, S>]) {
        self.predict_into(rng, out)
    }
    fn parameters_dyn(&self) -> &[Parameter] {
        self.parameters()
    }
    fn parameter_values_dyn(&self) -> &[f64] {
        self.parameter_values()
    }
    fn fix_weights_dyn(&self) -> &[f64] {
        self.fix_weights()
    }
    fn forecast_limit_dyn(&self) -> Option<usize> {
        self.forecast_limit()
    }
}

/// A trait object is a [`Sampler`] (and so is its `Box`, by the forwarding above).
macro_rules! dyn_sampler {
    ($($object:ty),+) => {$(
        impl<const S: usize> Sampler<S> for $object {
            fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
                let mut rng = rng;
                self.step_dyn(&mut rng)
            }
            fn path(&self) -> &[SVector<f64, S>] {
                self.path_dyn()
            }
            fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]) {
                let mut rng = rng;
                self.predict_into_dyn(&mut rng, out)
            }
            fn parameters(&self) -> &[Parameter] {
                self.parameters_dyn()
            }
            fn parameter_values(&self) -> &[f64] {
                self.parameter_values_dyn()
            }
            fn fix_weights(&self) -> &[f64] {
                self.fix_weights_dyn()
            }
            fn forecast_limit(&self) -> Option<usize> {
                self.forecast_limit_dyn()
            }
        }
    )+};
}

dyn_sampler!(dyn DynSampler<S> + '_, dyn DynSampler<S> + Send + '_);

/// The forecast dynamics `x_{k+1} = T x_k + sqrt(Q) z`, with `sqrt(Q)` computed once
/// (exact also for a singular `Q`).
///
/// # Math
///
/// ```text
/// x_{n+h} = T x_{n+h-1} + L_Q z_h (+ b_{n+h}),   L_Q L_Qᵀ = Q,   z_h ~ N(0, I)   h = 1..H
/// ```
///
/// Given a posterior draw of `x_n` this is a draw of `p(x_{n+1:n+H} | y_{1:n})`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Propagator<const S: usize> {
    transition: SMatrix<f64, S, S>,
    noise_sqrt: SMatrix<f64, S, S>,
    /// The known inputs `b_{n+h}` of the forecast steps (empty: none).
    inputs: Vec<SVector<f64, S>>,
}

impl<const S: usize> Propagator<S> {
    pub(crate) fn new<const M: usize>(model: &LinearGaussian<f64, S, M>) -> Self {
        Self {
            transition: *model.transition(),
            noise_sqrt: track_core::psd_sqrt(model.process_cov()),
            inputs: Vec::new(),
        }
    }

    /// The same dynamics with the forecast steps' known inputs `b_{n+1}, ..`.
    pub(crate) fn with_inputs(mut self, inputs: &[SVector<f64, S>]) -> Self {
        self.inputs = inputs.to_vec();
        self
    }

    /// The known inputs of the forecast steps.
    pub(crate) fn inputs(&self) -> &[SVector<f64, S>] {
        &self.inputs
    }

    #[inline]
    pub(crate) fn propagate_into<R: Rng + ?Sized>(
        &self,
        start: &SVector<f64, S>,
        rng: &mut R,
        out: &mut [SVector<f64, S>],
    ) {
        let mut x = *start;
        for (h, slot) in out.iter_mut().enumerate() {
            x = self.transition * x
                + self.noise_sqrt * track_core::standard_normal::<f64, S, R>(rng);
            if let Some(b) = self.inputs.get(h) {
                x += b;
            }
            *slot = x;
        }
    }
}

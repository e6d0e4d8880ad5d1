//! Gibbs samplers over the target's state-space Bayesian network (paper Fig. 1), a
//! multi-chain runner and convergence diagnostics.
//!
//! The paper draws the target's trajectory `x_0 .. x_n` given the radar fixes
//! `y_1 .. y_n` with JAGS (single-site Gibbs) and compares it with the Kalman filter
//! (its Fig. 2). This crate does that job in Rust:
//!
//! - [`SingleSiteGibbs`]: each `x_k` from its Gaussian full conditional, the JAGS way,
//!   with every conditional precision factorised once per model and observation pattern;
//! - [`BlockedGibbs`]: the whole path in one exact draw by forward-filtering
//!   backward-sampling (Carter & Kohn 1994; Frühwirth-Schnatter 1994) over `track-core`'s
//!   filter, exact also with a singular process noise;
//! - [`run_chains`]: several chains, each with its own ChaCha stream from one seed,
//!   warm-up, thinning, rayon-parallel and bit-identical to a sequential run, running
//!   summaries of every state and full draws only of what is asked ([`Store`]), and the
//!   posterior predictive of `x_{n+1} .. x_{n+H}` as `track-core`'s [`Forecast`]
//!   ensemble, which the planner consumes unchanged;
//! - [`diagnostics`]: rank-normalised split R-hat, bulk and tail ESS and the MCSE
//!   (Vehtari et al. 2021);
//! - [`NoiseGibbs`] / [`run_noise`]: what the filter must be told, learned: the
//!   process-noise intensity `q` of `Q_k = q Q1_k` and the radar variance `s²` of
//!   `R = s² I` (inverse-gamma steps, plus a collapsed Metropolis-Hastings move on the
//!   Kalman likelihood) or a full `R` (inverse-Wishart), and Student-t fixes as a
//!   Gaussian scale mixture (a latent weight per fix, optional Metropolis step of `ν`),
//!   whose posterior weights flag the outliers ([`Posterior::fix_weights`],
//!   [`Posterior::outliers`]); the noise levels are traced like states
//!   ([`Posterior::parameter`]) and the forecast carries their uncertainty;
//! - [`ParticleGibbs`] / [`run_particle_gibbs`]: the exact path posterior under a
//!   nonlinear radar (`track_core::Observation`, a range-bearing radar), by particle
//!   Gibbs with ancestor sampling (Lindsten, Jordan and Schön 2014), with no
//!   linearisation in the target; it learns `q` and the variances of a diagonal `R` (the
//!   range and bearing variances) and takes Student-t fixes ([`ParticleGibbs::with_noise`]);
//! - [`ExtendedGibbs`] / [`GibbsBlock`]: a Gibbs block of the user's own (a parameter of
//!   their model, drawn given the path) added to the blocked sweep, rewriting the step
//!   models in place: see the [`extend`] module for the contract and a worked example.
//!
//! Known control inputs `b_k = B u_k` ([`StateSpace::with_inputs`]) reach every sampler
//! above, the noise levels they learn and the posterior predictive.
//!
//! The posterior of this model is Gaussian and known exactly (the RTS smoother's means
//! and covariances, the filter's marginal at `k = n`, the Kalman forecast): the tests use
//! it as the oracle of both samplers.
//!
//! # Testing
//!
//! `cargo test -p track-mcmc` checks both samplers against the RTS smoother, the filter
//! and the Kalman forecast within MCSE-derived bounds, runs a fast simulation-based
//! calibration, the AR(1) check of the ESS estimator and the runner's reproducibility.
//! The thorough calibrations are ignored by default:
//! `cargo test -p track-mcmc --release --test sbc -- --ignored` and
//! `cargo test -p track-mcmc --release --test noise_sbc -- --ignored`.
//!
//! # Example
//!
//! ```
//! use nalgebra::{Matrix2, Matrix4, Vector4};
//! use rand::SeedableRng;
//! use rand_chacha::ChaCha8Rng;
//! use track_core::{simulate, position_observation, ContinuousModel, Gaussian, KalmanFilter, LinearGaussian};
//! use track_mcmc::{run_blocked, RunSettings, StateSpace, Store};
//!
//! # fn main() -> Result<(), track_mcmc::Error> {
//! // The paper's target: viscous motion, radar every second with 4 m noise.
//! let target = ContinuousModel::viscous(0.1, 0.5)?;
//! let model = LinearGaussian::from_continuous(&target, 1.0, position_observation()?, Matrix2::identity() * 16.0)?;
//! let prior = Gaussian::new(Vector4::new(0.0, 0.0, 2.0, 1.0), Matrix4::identity() * 10.0)?;
//! let sim = simulate(&&model, &prior, 30, &mut ChaCha8Rng::seed_from_u64(1))?;
//!
//! let problem = StateSpace::new(model.clone(), prior, sim.fixes.clone())?;
//! let settings = RunSettings::default()
//!     .with_iterations(100, 2000)
//!     .with_seed(7)
//!     .with_store(Store::LastState)
//!     .with_forecast(5);
//! let posterior = run_blocked(&problem, &settings)?;
//!
//! // The posterior mean of x_n is the Kalman filter's estimate, up to Monte Carlo error.
//! let kf = KalmanFilter::new(&model).filter(&prior, &sim.fixes)?;
//! let d = posterior.diagnostics(30, 0).expect("stored")?;
//! assert!((d.mean - kf.filtered[29].mean[0]).abs() < 5.0 * d.mcse_mean);
//! assert!(d.rhat < 1.01);
//! assert_eq!(posterior.forecast().map(|f| f.horizon()), Some(5));
//! # Ok(())
//! # }
//! ```

mod blocked;
pub mod diagnostics;
mod error;
pub mod extend;
mod noise;
mod noise_gibbs;
mod particle;
mod problem;
mod runner;
mod sampler;
mod single_site;

pub use blocked::{BackwardStep, BlockedGibbs};
pub use diagnostics::{Diagnostics, WorstDiagnostics};
pub use error::{Error, Result};
pub use extend::{BlockContext, ExtendedGibbs, GibbsBlock};
pub use noise::{
    DegreesOfFreedom, FixNoise, GammaPrior, InverseGamma, InverseWishart, MarginalMove,
    MeasurementNoise, NoiseSettings, ProcessNoise, Viscosity,
};
pub use noise_gibbs::{NoiseGibbs, RANK_TOL, run_noise};
pub use particle::{
    DEFAULT_PATH_MOVE_INFLATION, ParticleGibbs, ParticleSettings, Proposal, run_particle_gibbs,
};
pub use problem::StateSpace;
pub use runner::{ParameterTrace, Posterior, RunSettings, Store, Trace, run_chains};
pub use sampler::{DynSampler, Parameter, Sampler};
pub use single_site::{SINGULAR_RCOND, SingleSiteGibbs};
pub use track_core::Forecast;

use nalgebra::SVector;

/// `out += m v` for a square `m`, as plain column-major loops (unrolled for the small
/// fixed sizes of the hot sweeps).
#[inline(always)]
pub(crate) fn mul_add<const S: usize>(
    out: &mut SVector<f64, S>,
    m: &nalgebra::SMatrix<f64, S, S>,
    v: &SVector<f64, S>,
) {
    let (o, m, v) = (out.as_mut_slice(), m.as_slice(), v.as_slice());
    for j in 0..S {
        let vj = v[j];
        let col = &m[j * S..(j + 1) * S];
        for i in 0..S {
            o[i] += col[i] * vj;
        }
    }
}

/// Runs the blocked (FFBS) sampler on `problem` with `settings`. The backward factors are
/// computed once and shared by the chains; each chain's first sweep is already an exact
/// draw, so no warm-up is needed (but any is honoured).
///
/// # Errors
///
/// As [`BlockedGibbs::new`] and [`run_chains`].
pub fn run_blocked<const S: usize, const M: usize>(
    problem: &StateSpace<S, M>,
    settings: &RunSettings,
) -> Result<Posterior<S>> {
    settings.validate()?;
    let proto = BlockedGibbs::new(problem.clone())?;
    run_chains(settings, |_, _| Ok(proto.clone()))
}

/// Runs the single-site sampler on `problem` with `settings`; each chain starts from its
/// own draw of the network's prior (as JAGS does without initial values), so give it a
/// warm-up.
///
/// # Errors
///
/// As [`SingleSiteGibbs::new`] (a singular `Q` is refused) and [`run_chains`].
pub fn run_single_site<const S: usize, const M: usize>(
    problem: &StateSpace<S, M>,
    settings: &RunSettings,
) -> Result<Posterior<S>> {
    settings.validate()?;
    let proto = SingleSiteGibbs::new(problem.clone())?;
    run_chains(settings, |_, rng| {
        let mut s = proto.clone();
        s.restart_from_prior(rng);
        Ok(s)
    })
}

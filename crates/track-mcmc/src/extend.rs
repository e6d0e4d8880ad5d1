//! Gibbs blocks of a user's own, added to the blocked (FFBS) sweep.
//!
//! A model of one's own often has a parameter this crate does not know: a per-axis radar
//! variance, a sensor bias folded into `R`, a viscosity, a manoeuvre flag. Given the path
//! `x_{0:n}` such a parameter usually has a simple full conditional (conjugate, or one
//! Metropolis step), and given the parameter the path is the exact FFBS draw. A
//! [`GibbsBlock`] is that conditional: each sweep of [`ExtendedGibbs`] draws the path
//! under the current step models, hands the block the path and the step models, and the
//! block draws its parameter and rewrites the step models **in place** (`T_k`, `Q_k`,
//! `R_k` through [`LinearGaussian::with_dynamics`], [`LinearGaussian::with_obs_cov`],
//! [`LinearGaussian::set_obs_cov_scaled`], ...). Nothing is rebuilt between sweeps: the
//! models, the filter output and the backward factors live in buffers allocated once, and
//! the sweep allocates nothing if the block does not.
//!
//! The block's parameters are traced by [`crate::run_chains`] like the built-in noise
//! levels ([`crate::Posterior::parameter`] with [`Parameter::Custom`]), and the
//! posterior predictive propagates with the block's current forecast model.
//!
//! # Math
//!
//! ```text
//! sweep:  x_{0:n} ~ p(x | θ, y)            FFBS under the step models M_k(θ)
//!         θ       ~ K(θ, · | x, y)          the block: any kernel leaving p(θ | x, y) invariant
//!         M_k ← M_k(θ)                      rewritten in place; backward factors refreshed
//! ```
//!
//! Each half leaves the joint `p(x, θ | y)` invariant, so the sweep does (two-block Gibbs,
//! or Metropolis-within-Gibbs when the block's kernel is a Metropolis step).
//!
//! # Example: per-axis radar variances
//!
//! A radar whose two axes have different, unknown variances, `R = diag(s1², s2²)`, with
//! inverse-gamma priors: given the path, each `s_j² ~ IG(a + n_j / 2, b + ½ Σ_k
//! (y_kj - x_kj)²)` over the fixes whose component `j` was observed.
//!
//! ```
//! use nalgebra::{Matrix2, Matrix4, SVector, Vector4};
//! use rand::{Rng, SeedableRng};
//! use rand_chacha::ChaCha8Rng;
//! use track_core::{position_observation, simulate, ContinuousModel, Gaussian, LinearGaussian};
//! use track_mcmc::{
//!     BlockContext, ExtendedGibbs, GibbsBlock, InverseGamma, Parameter, RunSettings, StateSpace,
//!     Store, run_chains,
//! };
//!
//! /// R = diag(s1², s2²), each with its own inverse-gamma prior.
//! #[derive(Clone)]
//! struct AxisVariances {
//!     prior: InverseGamma,
//!     values: [f64; 2],
//! }
//!
//! impl GibbsBlock<4, 2> for AxisVariances {
//!     fn update<R: Rng + ?Sized>(
//!         &mut self,
//!         ctx: BlockContext<'_, 4, 2>,
//!         rng: &mut R,
//!     ) -> Result<(), track_mcmc::Error> {
//!         for j in 0..2 {
//!             let (mut count, mut ss) = (0.0, 0.0);
//!             for (fix, x) in ctx.problem.fixes().iter().zip(&ctx.path[1..]) {
//!                 if let Some(y) = fix.get(j) {
//!                     count += 1.0;
//!                     ss += (y - x[j]).powi(2);
//!                 }
//!             }
//!             self.values[j] = self.prior.posterior(count, ss).sample(rng)?;
//!         }
//!         self.write(ctx)
//!     }
//!
//!     fn initialise(&mut self, ctx: BlockContext<'_, 4, 2>) -> Result<(), track_mcmc::Error> {
//!         self.write(ctx)
//!     }
//!
//!     fn parameters(&self) -> &[Parameter] {
//!         &[Parameter::Custom("s1^2"), Parameter::Custom("s2^2")]
//!     }
//!
//!     fn parameter_values(&self) -> &[f64] {
//!         &self.values
//!     }
//! }
//!
//! impl AxisVariances {
//!     /// Rewrites every step model's R in place (no allocation).
//!     fn write(&self, ctx: BlockContext<'_, 4, 2>) -> Result<(), track_mcmc::Error> {
//!         let r = Matrix2::new(self.values[0], 0.0, 0.0, self.values[1]);
//!         for m in ctx.models.iter_mut() {
//!             *m = m.with_obs_cov(r)?;
//!         }
//!         Ok(())
//!     }
//! }
//!
//! # fn main() -> Result<(), track_mcmc::Error> {
//! // The truth: 3 m noise on the first axis, 8 m on the second.
//! let target = ContinuousModel::viscous(0.1, 0.5)?;
//! let c = position_observation()?;
//! let truth = LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::new(9.0, 0.0, 0.0, 64.0))?;
//! let prior = Gaussian::new(Vector4::new(0.0, 0.0, 2.0, 1.0), Matrix4::identity() * 10.0)?;
//! let sim = simulate(&&truth, &prior, 100, &mut ChaCha8Rng::seed_from_u64(1))?;
//! // The nominal model's R is a placeholder: the block sets it.
//! let nominal = LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 25.0)?;
//! let problem = StateSpace::new(nominal, prior, sim.fixes)?;
//!
//! let block = AxisVariances { prior: InverseGamma::new(2.0, 25.0)?, values: [25.0, 25.0] };
//! let settings = RunSettings::default()
//!     .with_chains(2)
//!     .with_iterations(50, 300)
//!     .with_seed(3)
//!     .with_store(Store::None);
//! let post = run_chains(&settings, |_, _| ExtendedGibbs::new(problem.clone(), block.clone()))?;
//!
//! let s1 = post.parameter(Parameter::Custom("s1^2")).expect("traced");
//! let s2 = post.parameter(Parameter::Custom("s2^2")).expect("traced");
//! let (lo1, hi1) = s1.interval(0.999)?;
//! let (lo2, hi2) = s2.interval(0.999)?;
//! assert!(lo1 < 9.0 && 9.0 < hi1 && lo2 < 64.0 && 64.0 < hi2);
//! assert!(hi1 < lo2, "the two axes are told apart");
//! # Ok(())
//! # }
//! ```

use nalgebra::SVector;
use rand::Rng;
use track_core::LinearGaussian;

use crate::problem::{Models, StateSpace};
use crate::sampler::{Parameter, Propagator, Sampler};
use crate::{BlockedGibbs, Result};

/// What a [`GibbsBlock`] draws from and writes to.
#[derive(Debug)]
pub struct BlockContext<'a, const S: usize, const M: usize> {
    /// The current path `x_0 .. x_n` (the FFBS draw of this sweep; at
    /// [`GibbsBlock::initialise`], the filter means).
    pub path: &'a [SVector<f64, S>],
    /// The problem: the fixes, the prior, the problem's own (nominal) models and its known
    /// control inputs ([`StateSpace::inputs`]: a block whose draw reads the transition
    /// residuals takes `x_k - T_k x_{k-1} - b_k`; the sampler itself applies the inputs
    /// to the rewritten models).
    pub problem: &'a StateSpace<S, M>,
    /// The step models the next path is drawn under, to rewrite in place: one for a
    /// problem with a constant model, else one per fix (`models[k-1]` carries `x_{k-1}` to
    /// `x_k` and observes `y_k`).
    pub models: &'a mut [LinearGaussian<f64, S, M>],
    /// The model of the forecast steps (the posterior predictive), to rewrite in place
    /// when the block's parameter enters the dynamics.
    pub forecast: &'a mut LinearGaussian<f64, S, M>,
}

/// A Gibbs block of a user's own: draws a parameter of the user's model given the path,
/// and rewrites the step models under the new draw (see the [module docs](self)).
///
/// The models must keep the problem's structure (the same `T_k` sparsity and `C_k` for a
/// block that changes only noise, any valid matrices otherwise): they are validated by
/// the `LinearGaussian` setters the block calls, so a bad draw is a typed error.
pub trait GibbsBlock<const S: usize, const M: usize> {
    /// Draws the block's parameters given `ctx.path` (and the fixes), then rewrites
    /// `ctx.models` and, if the dynamics changed, `ctx.forecast`.
    ///
    /// # Errors
    ///
    /// Whatever the block's draw or the model setters report (typed, never a panic).
    fn update<R: Rng + ?Sized>(&mut self, ctx: BlockContext<'_, S, M>, rng: &mut R) -> Result<()>;

    /// Writes the block's starting values into the models, once, before the first sweep
    /// (default: the problem's models as they are).
    ///
    /// # Errors
    ///
    /// As [`GibbsBlock::update`].
    fn initialise(&mut self, ctx: BlockContext<'_, S, M>) -> Result<()> {
        let _ = ctx;
        Ok(())
    }

    /// The names of the block's traced parameters, in a fixed order (default: none).
    fn parameters(&self) -> &[Parameter] {
        &[]
    }

    /// The current draw of each of [`GibbsBlock::parameters`], in the same order.
    fn parameter_values(&self) -> &[f64] {
        &[]
    }
}

/// The blocked (FFBS) sampler with a user's [`GibbsBlock`] in its sweep.
///
/// With a block that leaves the models unchanged it is [`BlockedGibbs`] itself, draw for
/// draw.
#[derive(Debug, Clone)]
pub struct ExtendedGibbs<const S: usize, const M: usize, B> {
    blocked: BlockedGibbs<S, M>,
    models: Vec<LinearGaussian<f64, S, M>>,
    forecast: LinearGaussian<f64, S, M>,
    propagator: Propagator<S>,
    block: B,
}

impl<const S: usize, const M: usize, B: GibbsBlock<S, M>> ExtendedGibbs<S, M, B> {
    /// A sampler over `problem` with `block` in its sweep; the block's
    /// [`GibbsBlock::initialise`] writes its starting values into the step models before
    /// the backward factors are computed.
    ///
    /// # Errors
    ///
    /// As [`BlockedGibbs::new`], and the block's `initialise`.
    pub fn new(problem: StateSpace<S, M>, mut block: B) -> Result<Self> {
        let (mut models, mut forecast) = match &problem.models {
            Models::Constant(m) => (vec![m.clone()], m.clone()),
            Models::PerStep { steps, forecast } => (steps.clone(), forecast.clone()),
        };
        let inputs = problem.forecast_inputs().to_vec();
        let mut blocked = BlockedGibbs::new(problem)?;
        block.initialise(BlockContext {
            path: blocked.path(),
            problem: blocked.problem(),
            models: &mut models,
            forecast: &mut forecast,
        })?;
        refresh(&mut blocked, &models)?;
        Ok(Self {
            blocked,
            propagator: Propagator::new(&forecast).with_inputs(&inputs),
            models,
            forecast,
            block,
        })
    }

    /// The block.
    pub fn block(&self) -> &B {
        &self.block
    }

    /// The step models of the current draw (one, or one per fix).
    pub fn models(&self) -> &[LinearGaussian<f64, S, M>] {
        &self.models
    }
}

fn refresh<const S: usize, const M: usize>(
    blocked: &mut BlockedGibbs<S, M>,
    models: &[LinearGaussian<f64, S, M>],
) -> Result<()> {
    if models.len() == 1 {
        blocked.refresh_with(&&models[0])
    } else {
        blocked.refresh_with(&models)
    }
}

impl<const S: usize, const M: usize, B: GibbsBlock<S, M>> Sampler<S> for ExtendedGibbs<S, M, B> {
    /// The path under the current models, then the block given the path, then the
    /// backward factors under the block's new models (for the next sweep).
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        self.blocked.step(rng)?;
        let (t0, q0) = (*self.forecast.transition(), *self.forecast.process_cov());
        self.block.update(
            BlockContext {
                path: self.blocked.path(),
                problem: self.blocked.problem(),
                models: &mut self.models,
                forecast: &mut self.forecast,
            },
            rng,
        )?;
        if t0 != *self.forecast.transition() || q0 != *self.forecast.process_cov() {
            let inputs = self.propagator.inputs().to_vec();
            self.propagator = Propagator::new(&self.forecast).with_inputs(&inputs);
        }
        refresh(&mut self.blocked, &self.models)
    }

    fn path(&self) -> &[SVector<f64, S>] {
        self.blocked.path()
    }

    fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]) {
        let path = self.blocked.path();
        self.propagator
            .propagate_into(&path[path.len() - 1], rng, out);
    }

    fn forecast_limit(&self) -> Option<usize> {
        self.blocked.problem().forecast_limit()
    }

    fn parameters(&self) -> &[Parameter] {
        self.block.parameters()
    }

    fn parameter_values(&self) -> &[f64] {
        self.block.parameter_values()
    }
}

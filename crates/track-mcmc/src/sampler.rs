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
pub trait Sampler<const S: usize, const M: usize> {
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
}

impl<const S: usize, const M: usize, X: Sampler<S, M> + ?Sized> Sampler<S, M> for Box<X> {
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        (**self).step(rng)
    }
    fn path(&self) -> &[SVector<f64, S>] {
        (**self).path()
    }
    fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]) {
        (**self).predict_into(rng, out)
    }
}

impl<const S: usize, const M: usize, X: Sampler<S, M> + ?Sized> Sampler<S, M> for &mut X {
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        (**self).step(rng)
    }
    fn path(&self) -> &[SVector<f64, S>] {
        (**self).path()
    }
    fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]) {
        (**self).predict_into(rng, out)
    }
}

/// The forecast dynamics `x_{k+1} = T x_k + sqrt(Q) z`, with `sqrt(Q)` computed once
/// (exact also for a singular `Q`).
///
/// # Math
///
/// ```text
/// x_{n+h} = T x_{n+h-1} + L_Q z_h,   L_Q L_Qᵀ = Q,   z_h ~ N(0, I)     h = 1..H
/// ```
///
/// Given a posterior draw of `x_n` this is a draw of `p(x_{n+1:n+H} | y_{1:n})`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Propagator<const S: usize> {
    transition: SMatrix<f64, S, S>,
    noise_sqrt: SMatrix<f64, S, S>,
}

impl<const S: usize> Propagator<S> {
    pub(crate) fn new<const M: usize>(model: &LinearGaussian<f64, S, M>) -> Self {
        Self {
            transition: *model.transition(),
            noise_sqrt: track_core::psd_sqrt(model.process_cov()),
        }
    }

    #[inline]
    pub(crate) fn propagate_into<R: Rng + ?Sized>(
        &self,
        start: &SVector<f64, S>,
        rng: &mut R,
        out: &mut [SVector<f64, S>],
    ) {
        let mut x = *start;
        for slot in out.iter_mut() {
            x = self.transition * x + self.noise_sqrt * crate::normal_vector::<S, R>(rng);
            *slot = x;
        }
    }
}

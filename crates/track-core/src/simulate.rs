//! Simulation of target tracks and radar fixes from a seeded generator.

use nalgebra::SVector;
use rand::Rng;
use rand::distr::Distribution;
use rand_distr::StandardNormal;

use crate::filter::StepModels;
use crate::forecast::standard_normal;
use crate::linalg::{Real, psd_sqrt};
use crate::{Error, Fix, Gaussian, Result};

/// A simulated track: the true states and the fixes of them.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation<T: Real, const S: usize, const M: usize> {
    /// The initial state `x_0`, drawn from the prior.
    pub initial: SVector<T, S>,
    /// The true states `x_1 .. x_n`.
    pub states: Vec<SVector<T, S>>,
    /// The fixes `y_1 .. y_n`, all components observed.
    pub fixes: Vec<Fix<T, M>>,
}

/// Simulates `x_0 ~ prior`, `x_k = T x_{k-1} + φ_k`, `y_k = C x_k + M_k` for
/// `k = 1..n` (paper eq. 3 and 6); with known inputs ([`crate::WithInputs`]),
/// `x_k = T x_{k-1} + b_k + φ_k` (the same draws, shifted). Singular covariances are sampled exactly (an
/// eigen-decomposition square root).
///
/// Reproducible: the same generator state gives the same track; the draws are, in order,
/// `x_0`, then for each step the process noise and the measurement noise.
///
/// # Errors
///
/// [`Error::EmptySequence`] for `n = 0`; the errors of [`Gaussian::validate`] for a bad
/// prior; [`Error::DimensionMismatch`] when per-step models, or inputs, cover fewer than
/// `n` steps.
pub fn simulate<T, const S: usize, const M: usize, Ms, R>(
    models: &Ms,
    prior: &Gaussian<T, S>,
    n: usize,
    rng: &mut R,
) -> Result<Simulation<T, S, M>>
where
    T: Real,
    Ms: StepModels<T, S, M>,
    R: Rng + ?Sized,
    StandardNormal: Distribution<T>,
{
    if n == 0 {
        return Err(Error::EmptySequence {
            what: "simulated steps",
        });
    }
    if let Some(steps) = models.steps()
        && steps < n
    {
        return Err(Error::DimensionMismatch {
            what: "per-step models",
            expected: n,
            found: steps,
        });
    }
    crate::inputs::check_input_steps(models, n, "control inputs (one per simulated step)")?;
    prior.validate()?;
    let initial = prior.mean + psd_sqrt(&prior.cov) * standard_normal::<T, S, R>(rng);
    let mut states = Vec::with_capacity(n);
    let mut fixes = Vec::with_capacity(n);
    let mut x = initial;
    let constant = models.steps().is_none();
    let first = models.at(1);
    let (mut q_sqrt, mut r_sqrt) = (psd_sqrt(first.process_cov()), psd_sqrt(first.obs_cov()));
    for k in 1..=n {
        let model = models.at(k);
        if !constant && k > 1 {
            q_sqrt = psd_sqrt(model.process_cov());
            r_sqrt = psd_sqrt(model.obs_cov());
        }
        x = model.transition() * x + q_sqrt * standard_normal::<T, S, R>(rng);
        if let Some(b) = models.input(k) {
            x += b;
        }
        let y = model.observation() * x + r_sqrt * standard_normal::<T, M, R>(rng);
        states.push(x);
        fixes.push(Fix::full(y));
    }
    Ok(Simulation {
        initial,
        states,
        fixes,
    })
}

//! Shared test support: tolerances, bounds and the paper-like problems.
#![allow(dead_code)]

pub mod tolerance {
    //! Every tolerance and error rate the tests use, with when it applies.

    /// Family-wise false-alarm rate of each statistical test (all its comparisons
    /// together, by Bonferroni): one spurious failure in a thousand seeds.
    pub const FAMILY_ALPHA: f64 = 1e-3;
    /// Exact identities computed along different roundings (a deterministic constraint
    /// of the singular-noise model, Welford against a two-pass mean): metres of order
    /// 10^2, f64 rounding accumulated over tens of operations.
    pub const EXACT_ABS: f64 = 1e-8;
    /// Diagnostics against the committed ArviZ values (`tests/data/diagnostics/`): the same
    /// definitions evaluated along different roundings (numpy's pairwise sums and pocketfft
    /// against sequential sums and a radix-2 FFT, scipy's `ndtri` and `beta.ppf` against
    /// statrs), which agree to about 1e-12; 1e-6 relative is the bar and still far
    /// below any change of definition (the negative controls miss it by 1e-4 or more).
    pub const REFERENCE_REL: f64 = 1e-6;
    /// Streamed (Welford per chain, Chan et al. across chains) against two-pass means and
    /// sds of the same stored draws, relative to `|mean| + sd`: both are sums of a few
    /// thousand terms, each rounding error about `f64::EPSILON` times the scale, so their
    /// difference is of order `sqrt(N) ε ≈ 1e-14`; 1e-12 leaves a factor 100.
    pub const STREAMING_REL: f64 = 1e-12;
}

use nalgebra::{Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{ContinuousCDF, Normal};
use track_core::{ContinuousModel, Fix, Gaussian, LinearGaussian, PaperModel, simulate};
use track_mcmc::StateSpace;

/// The two-sided z critical value for `k` simultaneous comparisons at family-wise rate
/// `alpha` (Bonferroni): `Φ⁻¹(1 - alpha / (2k))`.
pub fn bonferroni_z(alpha: f64, k: usize) -> f64 {
    Normal::standard().inverse_cdf(1.0 - alpha / (2.0 * k as f64))
}

/// The paper's target: viscous motion g = 0.1 1/s, q = 0.5 m²/s³, radar every second
/// with 4 m noise per axis.
pub fn paper_model() -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, 4.0).unwrap()
}

/// A model whose discrete noise drives only the velocities: Q = diag(0, 0, q, q).
pub fn singular_q_model() -> PaperModel {
    let m = paper_model();
    let q = Matrix4::from_diagonal(&Vector4::new(0.0, 0.0, 0.3, 0.3));
    LinearGaussian::from_matrices(*m.transition(), q, *m.observation(), *m.obs_cov()).unwrap()
}

pub fn paper_prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
    )
    .unwrap()
}

/// Loses fix 3 entirely and component `1` of fix 6 and component `0` of fix 9 (when
/// they exist), so every sampler meets whole and per-component gaps.
pub fn with_gaps(fixes: &mut [Fix<f64, 2>]) {
    if fixes.len() > 3 {
        fixes[2] = Fix::missing();
    }
    if fixes.len() > 6 {
        fixes[5] = Fix::partial([fixes[5].get(0), None]);
    }
    if fixes.len() > 9 {
        fixes[8] = Fix::partial([None, fixes[8].get(1)]);
    }
}

/// A simulated track of `n` fixes with gaps, under `model`.
pub fn problem(model: &PaperModel, n: usize, seed: u64) -> StateSpace<4, 2> {
    let prior = paper_prior();
    let mut sim = simulate(&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
    with_gaps(&mut sim.fixes);
    StateSpace::new(model.clone(), prior, sim.fixes).unwrap()
}

/// Simulation-based calibration: the histogram of each quantity's ranks over `bins`
/// equal bins, from `ranks[replication][quantity]`, each rank in `0..=draws`.
pub fn rank_histograms(
    ranks: &[Vec<usize>],
    quantities: usize,
    bins: usize,
    draws: usize,
) -> Vec<Vec<usize>> {
    (0..quantities)
        .map(|q| {
            let mut counts = vec![0usize; bins];
            for r in ranks {
                counts[r[q] * bins / (draws + 1)] += 1;
            }
            counts
        })
        .collect()
}

/// Pearson's statistic of `counts` against equal expected counts (chi-square with
/// `counts.len() - 1` degrees of freedom under uniformity).
pub fn chi_square(counts: &[usize]) -> f64 {
    let total: usize = counts.iter().sum();
    let e = total as f64 / counts.len() as f64;
    counts.iter().map(|&c| (c as f64 - e).powi(2) / e).sum()
}

pub fn full_fix(x: f64, y: f64) -> Fix<f64, 2> {
    Fix::full(Vector2::new(x, y))
}

pub mod calibration;

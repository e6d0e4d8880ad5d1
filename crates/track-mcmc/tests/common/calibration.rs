//! Simulation-based calibration with stated power.
//!
//! Each replication of an SBC (Talts, Betancourt, Simpson, Vehtari, Gelman 2018) draws a
//! truth from the prior, data from the model, runs the sampler and records the rank of
//! the truth among `L` near-independent kept draws; for a correct sampler the rank is
//! uniform on `0..=L`. Two tests of that uniformity per quantity:
//!
//! - **Pearson's chi-square** over `B` equal bins, `B - 1` degrees of freedom: any
//!   departure (bias, skew, too wide or too narrow);
//! - **the dispersion of normal scores**: `z = Φ⁻¹((r + v) / (L + 1))` with `v ~ U(0, 1)`
//!   (a seeded jitter that makes `z` exactly standard normal under uniform ranks), and
//!   `Σ z² ~ χ²_R` over `R` replications, two-sided. A posterior `c` times too wide puts
//!   the truth near the middle of the draws (`z ≈ Z / c`, `Σ z² ≈ χ²_R / c²`), a too
//!   narrow one in the tails: this is the test with power against a wrong spread.
//!
//! A quantity fails when either test rejects at its share of the family-wise rate
//! (Bonferroni over the quantities and the two tests).
//!
//! **Power** ([`power`]) against a posterior whose sd is `c` times the right one (`c =
//! 1.2` and `0.8`, the 20 %): the truth is `θ ~ N(0, 1)` (the posterior,
//! standardised), the `L` draws are independent `N(0, c²)`, so the rank is
//! `Binomial(L, Φ(θ / c))` given `θ`. The bin probabilities, and the mean and variance of
//! `z²` (closed forms of `∫ z^k φ(z) dz` over each rank's cell), are integrated over `θ`
//! numerically; the chi-square's power is that of the non-central chi-square with the
//! resulting non-centrality (a Poisson mixture of central chi-squares), the dispersion
//! test's that of the normal approximation to the sum of `R` independent `z²`. The power
//! of the pair is at least the larger of the two, which is what is reported (up to that
//! normal approximation, which can put it a little above a simulated value:
//! `tests/calibration_power.rs` checks it against a direct simulation). The
//! computation assumes a Gaussian posterior (exact for the states given the noise;
//! approximately so for the noise levels, which are tested on the log scale, where their
//! posteriors are nearly Gaussian) and independent draws (the chains are thinned).
//!
//! **Negative controls** ([`distort`]): the same ranks computed from the same chains with
//! their draws spread `c` times about their mean (on the quantity's scale) must be
//! rejected: the control needs no extra sampling, so every calibration test carries its
//! own.

use rand::RngExt;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{ChiSquared, Continuous, ContinuousCDF, Discrete, Normal, Poisson};
use statrs::function::factorial::ln_binomial;

/// The scale a quantity is calibrated on: positive parameters on the log scale (their
/// posteriors are closer to Gaussian there, and a spread error is a factor).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// The value itself.
    Linear,
    /// Its logarithm.
    Log,
}

impl Scale {
    fn map(self, x: f64) -> f64 {
        match self {
            Scale::Linear => x,
            Scale::Log => x.ln(),
        }
    }
}

/// The draws spread `c` times about their mean on `scale`: `m + c (d - m)` (a sampler `c`
/// times too wide, for `c > 1`; too narrow for `c < 1`). The result is on `scale`.
pub fn distort(draws: &[f64], c: f64, scale: Scale) -> Vec<f64> {
    let mapped: Vec<f64> = draws.iter().map(|&d| scale.map(d)).collect();
    let m = mapped.iter().sum::<f64>() / mapped.len() as f64;
    mapped.iter().map(|&d| m + c * (d - m)).collect()
}

/// The rank of `truth` among `draws` (all on one scale): the number of draws below it.
pub fn rank(draws: &[f64], truth: f64) -> usize {
    draws.iter().filter(|&&d| d < truth).count()
}

/// The ranks of the truth among the draws as they are (`c = 1`) and spread by each
/// factor of `factors`: `out[0]` the sampler's, `out[1 + i]` the control with
/// `factors[i]`.
pub fn ranks_with_controls(draws: &[f64], truth: f64, scale: Scale, factors: &[f64]) -> Vec<usize> {
    let t = scale.map(truth);
    std::iter::once(1.0)
        .chain(factors.iter().copied())
        .map(|c| rank(&distort(draws, c, scale), t))
        .collect()
}

/// The verdict on one quantity's ranks.
#[derive(Clone, Copy, Debug)]
pub struct Verdict {
    /// Pearson's statistic and its critical value.
    pub chi2: f64,
    /// Critical value of the chi-square test.
    pub chi2_critical: f64,
    /// `Σ z²` and its two-sided acceptance interval.
    pub dispersion: f64,
    /// Lower end of the acceptance interval of `Σ z²`.
    pub dispersion_low: f64,
    /// Upper end.
    pub dispersion_high: f64,
}

impl Verdict {
    /// Whether both tests accept uniformity.
    pub fn accepts(&self) -> bool {
        self.chi2 <= self.chi2_critical
            && self.dispersion >= self.dispersion_low
            && self.dispersion <= self.dispersion_high
    }
}

impl core::fmt::Display for Verdict {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "chi-square {:.1} (critical {:.1}), sum z² {:.1} (accept [{:.1}, {:.1}]): {}",
            self.chi2,
            self.chi2_critical,
            self.dispersion,
            self.dispersion_low,
            self.dispersion_high,
            if self.accepts() { "accepts" } else { "REJECTS" }
        )
    }
}

/// Both tests on `ranks` (each in `0..=draws`), each at rate `alpha` (the caller's share
/// of the family-wise rate); the jitter of the normal scores comes from `seed`.
pub fn test_ranks(ranks: &[usize], draws: usize, bins: usize, alpha: f64, seed: u64) -> Verdict {
    assert_eq!((draws + 1) % bins, 0, "bins must split the ranks evenly");
    let reps = ranks.len();
    let mut counts = vec![0usize; bins];
    for &r in ranks {
        counts[r * bins / (draws + 1)] += 1;
    }
    let e = reps as f64 / bins as f64;
    assert!(
        e >= 30.0,
        "expected bin counts of at least 30 (chi-square approximation)"
    );
    let chi2 = counts.iter().map(|&c| (c as f64 - e).powi(2) / e).sum();
    let chi2_critical = ChiSquared::new((bins - 1) as f64)
        .unwrap()
        .inverse_cdf(1.0 - alpha);
    let normal = Normal::standard();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dispersion = ranks
        .iter()
        .map(|&r| {
            let v: f64 = rng.random();
            let z = normal.inverse_cdf((r as f64 + v) / (draws + 1) as f64);
            z * z
        })
        .sum();
    let chi_r = ChiSquared::new(reps as f64).unwrap();
    Verdict {
        chi2,
        chi2_critical,
        dispersion,
        dispersion_low: chi_r.inverse_cdf(alpha / 2.0),
        dispersion_high: chi_r.inverse_cdf(1.0 - alpha / 2.0),
    }
}

/// The power of [`test_ranks`] against a posterior `c` times too wide (`c > 1`) or too
/// narrow (`c < 1`): at least the larger of the two tests' powers (see the module docs).
pub fn power(c: f64, reps: usize, draws: usize, bins: usize, alpha: f64) -> f64 {
    let (bin_probs, mean_z2, var_z2) = alternative_moments(c, draws, bins);
    let r = reps as f64;
    // Pearson's chi-square: non-central with λ = R Σ (p_b - 1/B)² / (1/B).
    let b = bins as f64;
    let lambda = r * bin_probs
        .iter()
        .map(|p| (p - 1.0 / b).powi(2) * b)
        .sum::<f64>();
    let crit = ChiSquared::new(b - 1.0).unwrap().inverse_cdf(1.0 - alpha);
    let poisson = Poisson::new(lambda / 2.0).unwrap();
    let mut chi_power = 0.0;
    for j in 0..2000u64 {
        let w = poisson.pmf(j);
        chi_power += w * ChiSquared::new(b - 1.0 + 2.0 * j as f64).unwrap().sf(crit);
        if j as f64 > lambda && w < 1e-15 {
            break;
        }
    }
    // The dispersion test: Σ z² ≈ N(R μ, R σ²) under the alternative.
    let chi_r = ChiSquared::new(r).unwrap();
    let (lo, hi) = (
        chi_r.inverse_cdf(alpha / 2.0),
        chi_r.inverse_cdf(1.0 - alpha / 2.0),
    );
    let normal = Normal::new(r * mean_z2, (r * var_z2).sqrt()).unwrap();
    let disp_power = normal.cdf(lo) + normal.sf(hi);
    chi_power.max(disp_power)
}

/// Under the alternative (truth `N(0, 1)`, `draws` independent `N(0, c²)` draws): the
/// probability of each of `bins` rank bins, and the mean and variance of `z²`.
fn alternative_moments(c: f64, draws: usize, bins: usize) -> (Vec<f64>, f64, f64) {
    let normal = Normal::standard();
    let l = draws as u64;
    let cells = (draws + 1) as f64;
    // ∫ z^2 φ and ∫ z^4 φ over each rank's cell [Φ⁻¹(r/(L+1)), Φ⁻¹((r+1)/(L+1))], times
    // (L+1): E[z^k | rank r].
    let edge = |r: usize| -> f64 {
        if r == 0 {
            f64::NEG_INFINITY
        } else if r == draws + 1 {
            f64::INFINITY
        } else {
            normal.inverse_cdf(r as f64 / cells)
        }
    };
    let prim2 = |z: f64| -> f64 {
        if z.is_infinite() {
            normal.cdf(z)
        } else {
            normal.cdf(z) - z * normal.pdf(z)
        }
    };
    let prim4 = |z: f64| -> f64 {
        if z.is_infinite() {
            3.0 * normal.cdf(z)
        } else {
            3.0 * normal.cdf(z) - (z.powi(3) + 3.0 * z) * normal.pdf(z)
        }
    };
    let m2: Vec<f64> = (0..=draws)
        .map(|r| cells * (prim2(edge(r + 1)) - prim2(edge(r))))
        .collect();
    let m4: Vec<f64> = (0..=draws)
        .map(|r| cells * (prim4(edge(r + 1)) - prim4(edge(r))))
        .collect();
    let ln_binom: Vec<f64> = (0..=l).map(|k| ln_binomial(l, k)).collect();
    // Simpson's rule over θ in [-9, 9].
    let steps = 3000usize;
    let h = 18.0 / steps as f64;
    let mut probs = vec![0.0; bins];
    let (mut e2, mut e4) = (0.0, 0.0);
    for i in 0..=steps {
        let theta = -9.0 + h * i as f64;
        let w = h / 3.0
            * if i == 0 || i == steps {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            }
            * normal.pdf(theta);
        let p = normal.cdf(theta / c).clamp(1e-300, 1.0 - 1e-16);
        let (lp, lq) = (p.ln(), (1.0 - p).ln());
        for r in 0..=draws {
            let pmf = (ln_binom[r] + r as f64 * lp + (draws - r) as f64 * lq).exp();
            probs[r * bins / (draws + 1)] += w * pmf;
            e2 += w * pmf * m2[r];
            e4 += w * pmf * m4[r];
        }
    }
    (probs, e2, e4 - e2 * e2)
}

/// The central credible interval at `level` of `draws` (type-7 quantiles).
pub fn central_interval(draws: &[f64], level: f64) -> (f64, f64) {
    let mut d = draws.to_vec();
    d.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let h = (d.len() - 1) as f64 * p;
        let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
        d[lo] + (h - lo as f64) * (d[hi] - d[lo])
    };
    (q(0.5 - level / 2.0), q(0.5 + level / 2.0))
}

/// The acceptance band `[lo, hi]` of the number of `reps` independent intervals at `level`
/// that cover the truth: the central `1 - alpha` range of `Binomial(reps, level)`.
pub fn coverage_band(level: f64, reps: usize, alpha: f64) -> (usize, usize) {
    let ln_pmf = |k: usize, p: f64| {
        ln_binomial(reps as u64, k as u64) + k as f64 * p.ln() + (reps - k) as f64 * (1.0 - p).ln()
    };
    let (mut lo, mut cdf) = (0usize, 0.0);
    while cdf + ln_pmf(lo, level).exp() <= alpha / 2.0 {
        cdf += ln_pmf(lo, level).exp();
        lo += 1;
    }
    let (mut hi, mut sf) = (reps, 0.0);
    while sf + ln_pmf(hi, level).exp() <= alpha / 2.0 {
        sf += ln_pmf(hi, level).exp();
        hi -= 1;
    }
    (lo, hi)
}

/// The power of the coverage test at `level` (count outside [`coverage_band`]) against a
/// posterior `c` times too wide or narrow: the interval covers a Gaussian posterior's
/// truth with probability `2 Φ(c z) - 1`, `z = Φ⁻¹((1 + level) / 2)`; exact binomial.
pub fn coverage_power(c: f64, level: f64, reps: usize, alpha: f64) -> f64 {
    let normal = Normal::standard();
    let z = normal.inverse_cdf(0.5 + level / 2.0);
    let p = 2.0 * normal.cdf(c * z) - 1.0;
    let (lo, hi) = coverage_band(level, reps, alpha);
    (0..=reps)
        .filter(|&k| k < lo || k > hi)
        .map(|k| {
            (ln_binomial(reps as u64, k as u64)
                + k as f64 * p.ln()
                + (reps - k) as f64 * (1.0 - p).ln())
            .exp()
        })
        .sum()
}

//! Convergence diagnostics: rank-normalised split R-hat, bulk and tail effective sample
//! sizes, and the Monte Carlo standard error of the mean.
//!
//! The definitions are those of the R package `posterior` and of ArviZ (Vehtari,
//! Gelman, Simpson, Carpenter, Bürkner, "Rank-normalization, folding, and localization:
//! an improved R-hat for assessing convergence of MCMC", Bayesian Analysis 16(2), 2021),
//! including Geyer's initial monotone sequence and the `1 / log10(N)` floor on the
//! integrated autocorrelation time. Every function takes the chains as slices of equal
//! length (at least 6 draws each, so that split chains have the 3 draws an autocorrelation
//! estimate needs).

use statrs::distribution::{ContinuousCDF, Normal};

use crate::{Error, Result};

/// The fewest draws per chain the diagnostics accept: split chains need 3 draws each for
/// an autocorrelation estimate.
pub const MIN_DRAWS_PER_CHAIN: usize = 6;

/// All diagnostics of one scalar quantity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// The pooled mean.
    pub mean: f64,
    /// The pooled standard deviation (`N - 1` denominator).
    pub sd: f64,
    /// Rank-normalised split R-hat, the maximum of the bulk and folded (tail) values.
    pub rhat: f64,
    /// Bulk effective sample size (rank-normalised split chains).
    pub ess_bulk: f64,
    /// Tail effective sample size (the smaller of the 5 % and 95 % quantile ESS).
    pub ess_tail: f64,
    /// The Monte Carlo standard error of the mean, `sd / sqrt(ess_mean)`.
    pub mcse_mean: f64,
}

impl Diagnostics {
    /// All diagnostics of `chains`.
    ///
    /// # Errors
    ///
    /// As [`split_rhat`].
    pub fn of<C: AsRef<[f64]>>(chains: &[C]) -> Result<Self> {
        let chains = check(chains)?;
        let (mean, sd) = pooled_mean_sd(&chains);
        // Share the pooled sort and the rank-normalised split chains between the
        // bulk R-hat, the bulk ESS and the tail quantities.
        let sorted = sorted_pooled(&chains);
        let z = z_scale(&split(&chains));
        let folded = fold_at(&chains, quantile_sorted(&sorted, 0.5));
        let folded: Vec<&[f64]> = folded.iter().map(Vec::as_slice).collect();
        let rhat_tail = rhat_basic(&z_scale(&split(&folded)));
        let ess_tail = ess_indicator(&chains, quantile_sorted(&sorted, 0.05))
            .min(ess_indicator(&chains, quantile_sorted(&sorted, 0.95)));
        Ok(Self {
            mean,
            sd,
            rhat: rhat_basic(&z).max(rhat_tail),
            ess_bulk: ess_basic(&z),
            ess_tail,
            mcse_mean: sd / ess_basic(&split(&chains)).sqrt(),
        })
    }
}

fn sorted_pooled(chains: &[&[f64]]) -> Vec<f64> {
    let mut all: Vec<f64> = chains.iter().flat_map(|c| c.iter().copied()).collect();
    all.sort_by(f64::total_cmp);
    all
}

fn check<C: AsRef<[f64]>>(chains: &[C]) -> Result<Vec<&[f64]>> {
    let chains: Vec<&[f64]> = chains.iter().map(AsRef::as_ref).collect();
    let Some(first) = chains.first() else {
        return Err(Error::BadChains {
            what: "at least one chain",
        });
    };
    let n = first.len();
    if n < MIN_DRAWS_PER_CHAIN {
        return Err(Error::BadChains {
            what: "at least 6 draws per chain",
        });
    }
    if chains.iter().any(|c| c.len() != n) {
        return Err(Error::BadChains {
            what: "chains of equal length",
        });
    }
    if chains.iter().any(|c| c.iter().any(|v| !v.is_finite())) {
        return Err(Error::BadChains {
            what: "finite draws",
        });
    }
    Ok(chains)
}

/// Rank-normalised split R-hat: `max(R̂(z(split(x))), R̂(z(split(|x - median|))))`.
///
/// # Math
///
/// ```text
/// split each chain in halves (the middle draw of an odd chain is dropped)
/// z = Φ⁻¹((rank - 3/8) / (N + 1/4))        ranks over all draws, ties averaged
/// W = mean of chain variances,  B = n · var(chain means)
/// R̂ = sqrt(((n - 1)/n · W + B/n) / W)
/// ```
///
/// # Errors
///
/// [`Error::BadChains`] for no chains, fewer than 6 draws per chain, chains of unequal
/// length or non-finite draws. Constant draws give NaN (no variance to compare).
///
/// # References
///
/// Vehtari et al. (2021), section 4.
pub fn split_rhat<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    Ok(rhat_of(&check(chains)?))
}

/// Bulk effective sample size: the ESS of the rank-normalised split chains.
///
/// # Errors
///
/// As [`split_rhat`].
pub fn ess_bulk<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    Ok(ess_bulk_of(&check(chains)?))
}

/// Tail effective sample size: `min(ESS(I(x <= q05)), ESS(I(x <= q95)))` over split
/// chains, `q` the pooled quantiles (R's type 7).
///
/// # Errors
///
/// As [`split_rhat`].
pub fn ess_tail<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    Ok(ess_tail_of(&check(chains)?))
}

/// The effective sample size for the mean: the ESS of the split chains, untransformed
/// (`posterior::ess_mean`).
///
/// # Math
///
/// ```text
/// ρ̂_t = 1 - (W - mean_chains(acov_t)) / var⁺,   var⁺ = (n-1)/n W + B/n
/// P_t = ρ̂_{2t} + ρ̂_{2t+1}, summed while positive, made monotone (Geyer 1992)
/// τ̂ = -1 + 2 Σ_{t<T} ρ̂_t + ρ̂_T,   τ̂ >= 1/log10(N),   ESS = N / τ̂
/// ```
///
/// For an AR(1) chain with coefficient `ρ` this estimates `N (1 - ρ) / (1 + ρ)`.
///
/// # Errors
///
/// As [`split_rhat`].
///
/// # References
///
/// C. J. Geyer, "Practical Markov chain Monte Carlo", Statistical Science 7(4), 1992;
/// Vehtari et al. (2021), section 3.
pub fn ess_mean<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    Ok(ess_basic(&split(&check(chains)?)))
}

/// The Monte Carlo standard error of the mean, `sd / sqrt(ess_mean)`.
///
/// # Errors
///
/// As [`split_rhat`].
pub fn mcse_mean<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    let chains = check(chains)?;
    let (_, sd) = pooled_mean_sd(&chains);
    Ok(sd / ess_basic(&split(&chains)).sqrt())
}

fn pooled_mean_sd(chains: &[&[f64]]) -> (f64, f64) {
    let n: usize = chains.iter().map(|c| c.len()).sum();
    let mean = chains.iter().flat_map(|c| c.iter()).sum::<f64>() / n as f64;
    let ss: f64 = chains
        .iter()
        .flat_map(|c| c.iter())
        .map(|v| (v - mean) * (v - mean))
        .sum();
    (mean, (ss / (n as f64 - 1.0)).sqrt())
}

fn rhat_of(chains: &[&[f64]]) -> f64 {
    let bulk = rhat_basic(&z_scale(&split(chains)));
    let folded = fold(chains);
    let folded: Vec<&[f64]> = folded.iter().map(Vec::as_slice).collect();
    let tail = rhat_basic(&z_scale(&split(&folded)));
    bulk.max(tail)
}

fn ess_bulk_of(chains: &[&[f64]]) -> f64 {
    ess_basic(&z_scale(&split(chains)))
}

fn ess_tail_of(chains: &[&[f64]]) -> f64 {
    let lo = ess_quantile(chains, 0.05);
    let hi = ess_quantile(chains, 0.95);
    lo.min(hi)
}

fn ess_quantile(chains: &[&[f64]], prob: f64) -> f64 {
    ess_indicator(chains, quantile_sorted(&sorted_pooled(chains), prob))
}

/// The ESS of the split indicator chains `I(x <= q)`.
fn ess_indicator(chains: &[&[f64]], q: f64) -> f64 {
    let ind: Vec<Vec<f64>> = chains
        .iter()
        .map(|c| c.iter().map(|&v| if v <= q { 1.0 } else { 0.0 }).collect())
        .collect();
    let ind: Vec<&[f64]> = ind.iter().map(Vec::as_slice).collect();
    ess_basic(&split(&ind))
}

/// R's type-7 quantile of sorted data.
fn quantile_sorted(sorted: &[f64], prob: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * prob;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Each chain in two halves; the middle draw of an odd-length chain is dropped.
fn split(chains: &[&[f64]]) -> Vec<Vec<f64>> {
    let mut out = Vec::with_capacity(2 * chains.len());
    for c in chains {
        let n = c.len();
        let half = n / 2;
        out.push(c[..half].to_vec());
        out.push(c[n - half..].to_vec());
    }
    out
}

fn fold(chains: &[&[f64]]) -> Vec<Vec<f64>> {
    fold_at(chains, quantile_sorted(&sorted_pooled(chains), 0.5))
}

/// `|x - median|`.
fn fold_at(chains: &[&[f64]], median: f64) -> Vec<Vec<f64>> {
    chains
        .iter()
        .map(|c| c.iter().map(|v| (v - median).abs()).collect())
        .collect()
}

/// Rank normalisation with average ranks for ties.
fn z_scale(chains: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let total: usize = chains.iter().map(Vec::len).sum();
    let mut idx: Vec<(f64, usize)> = chains
        .iter()
        .flat_map(|c| c.iter().copied())
        .enumerate()
        .map(|(i, v)| (v, i))
        .collect();
    idx.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut ranks = vec![0.0; total];
    let mut i = 0;
    while i < total {
        let mut j = i + 1;
        while j < total && idx[j].0 == idx[i].0 {
            j += 1;
        }
        // Ranks i+1 ..= j share their average.
        let r = (i + 1 + j) as f64 / 2.0;
        for item in &idx[i..j] {
            ranks[item.1] = r;
        }
        i = j;
    }
    let normal = Normal::standard();
    let denom = total as f64 + 0.25;
    let mut out = Vec::with_capacity(chains.len());
    let mut pos = 0;
    for c in chains {
        out.push(
            (0..c.len())
                .map(|j| normal.inverse_cdf((ranks[pos + j] - 0.375) / denom))
                .collect(),
        );
        pos += c.len();
    }
    out
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

fn var(x: &[f64]) -> f64 {
    let m = mean(x);
    x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (x.len() as f64 - 1.0)
}

fn rhat_basic(chains: &[Vec<f64>]) -> f64 {
    let n = chains[0].len() as f64;
    let means: Vec<f64> = chains.iter().map(|c| mean(c)).collect();
    let w = chains.iter().map(|c| var(c)).sum::<f64>() / chains.len() as f64;
    let b = n * var(&means);
    ((b / w + n - 1.0) / n).sqrt()
}

/// The ESS of (already split or transformed) chains, `posterior`'s `.ess`.
fn ess_basic(chains: &[Vec<f64>]) -> f64 {
    let m = chains.len();
    let n = chains[0].len();
    if n < 3 {
        return f64::NAN;
    }
    let acovs: Vec<Vec<f64>> = chains.iter().map(|c| autocovariance(c)).collect();
    let acov = |t: usize| acovs.iter().map(|a| a[t]).sum::<f64>() / m as f64;
    let chain_means: Vec<f64> = chains.iter().map(|c| mean(c)).collect();
    let nf = n as f64;
    let mean_var = acov(0) * nf / (nf - 1.0);
    let mut var_plus = mean_var * (nf - 1.0) / nf;
    if m > 1 {
        var_plus += var(&chain_means);
    }
    if var_plus.is_nan() || var_plus <= 0.0 {
        return f64::NAN;
    }
    let mut rho = vec![0.0; n];
    let mut t = 0;
    let mut even = 1.0;
    rho[0] = even;
    let mut odd = 1.0 - (mean_var - acov(1)) / var_plus;
    rho[1] = odd;
    while t + 5 < n && even + odd > 0.0 {
        t += 2;
        even = 1.0 - (mean_var - acov(t)) / var_plus;
        odd = 1.0 - (mean_var - acov(t + 1)) / var_plus;
        if even + odd >= 0.0 {
            rho[t] = even;
            rho[t + 1] = odd;
        }
    }
    let max_t = t;
    if even > 0.0 {
        rho[max_t] = even;
    }
    // Geyer's initial monotone sequence.
    let mut t = 0;
    while t + 4 <= max_t {
        t += 2;
        if rho[t] + rho[t + 1] > rho[t - 2] + rho[t - 1] {
            rho[t] = (rho[t - 2] + rho[t - 1]) / 2.0;
            rho[t + 1] = rho[t];
        }
    }
    let total = (m * n) as f64;
    let tau = (-1.0 + 2.0 * rho[..max_t].iter().sum::<f64>() + rho[max_t]).max(1.0 / total.log10());
    total / tau
}

/// The biased autocovariance `acov_t = (1/n) Σ_i (x_i - x̄)(x_{i+t} - x̄)`, `t = 0..n-1`,
/// by FFT (zero-padded to a power of two of at least `2n`, so there is no wrap-around).
fn autocovariance(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let m = mean(x);
    let size = (2 * n).next_power_of_two();
    let mut re: Vec<f64> = x
        .iter()
        .map(|v| v - m)
        .chain(std::iter::repeat_n(0.0, size - n))
        .collect();
    let mut im = vec![0.0; size];
    fft(&mut re, &mut im, false);
    for i in 0..size {
        re[i] = re[i] * re[i] + im[i] * im[i];
        im[i] = 0.0;
    }
    fft(&mut re, &mut im, true);
    re.truncate(n);
    for v in &mut re {
        *v /= size as f64 * n as f64;
    }
    re
}

/// In-place iterative radix-2 FFT (unnormalised; `inverse` conjugates the twiddles).
fn fft(re: &mut [f64], im: &mut [f64], inverse: bool) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let sign = if inverse { 1.0 } else { -1.0 };
    let mut len = 2;
    while len <= n {
        let ang = sign * std::f64::consts::TAU / len as f64;
        let (wr, wi) = (ang.cos(), ang.sin());
        for start in (0..n).step_by(len) {
            let (mut cr, mut ci) = (1.0, 0.0);
            for k in 0..len / 2 {
                let (a, b) = (start + k, start + k + len / 2);
                let tr = re[b] * cr - im[b] * ci;
                let ti = re[b] * ci + im[b] * cr;
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
                let ncr = cr * wr - ci * wi;
                ci = cr * wi + ci * wr;
                cr = ncr;
            }
        }
        len <<= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_autocovariance_matches_the_direct_sum() {
        let x: Vec<f64> = (0..37)
            .map(|i| ((i * 7919) % 13) as f64 - 0.3 * i as f64)
            .collect();
        let a = autocovariance(&x);
        let m = mean(&x);
        for t in 0..x.len() {
            let direct: f64 = (0..x.len() - t)
                .map(|i| (x[i] - m) * (x[i + t] - m))
                .sum::<f64>()
                / x.len() as f64;
            assert!(
                (a[t] - direct).abs() < 1e-10 * (1.0 + direct.abs()),
                "lag {t}"
            );
        }
    }

    #[test]
    fn split_drops_the_middle_draw_of_an_odd_chain() {
        let c = [1.0, 2.0, 3.0, 4.0, 5.0];
        let s = split(&[&c[..]]);
        assert_eq!(s, vec![vec![1.0, 2.0], vec![4.0, 5.0]]);
    }

    #[test]
    fn type_7_quantile_interpolates() {
        let s = [1.0, 2.0, 3.0, 4.0];
        assert!((quantile_sorted(&s, 0.5) - 2.5).abs() < 1e-15);
        assert!((quantile_sorted(&s, 0.05) - 1.15).abs() < 1e-12);
    }
}

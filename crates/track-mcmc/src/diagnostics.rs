//! Convergence diagnostics: rank-normalised split R-hat (bulk and folded), bulk, tail,
//! mean, sd and quantile effective sample sizes, and the Monte Carlo standard errors of
//! the mean, the sd and quantiles.
//!
//! The definitions are those of Vehtari, Gelman, Simpson, Carpenter and Bürkner,
//! "Rank-normalization, folding, and localization: an improved R-hat for assessing
//! convergence of MCMC", Bayesian Analysis 16(2), 2021, as implemented by **ArviZ,
//! `arviz-stats` 1.3.3** (`arviz_stats.rhat / ess / mcse`), which this module follows
//! operation for operation: Geyer's initial monotone sequence, the `1 / log10(N)` floor
//! on the integrated autocorrelation time, numpy's linear (type-7) quantiles and median,
//! and ArviZ's conventions where implementations differ (listed below).
//! `tests/diagnostics.rs` checks every quantity against ArviZ's output on committed chains
//! (`tests/data/diagnostics/`, with the script that made them) to 1e-6 relative.
//!
//! Every function takes the chains as slices of equal length, at least
//! [`MIN_DRAWS_PER_CHAIN`] draws each (ArviZ accepts 4; 6 leaves each split half the 3
//! draws an autocorrelation estimate needs).
//!
//! # Where ArviZ and R's `posterior` (1.4) differ, and what this module does
//!
//! - The folded R-hat: ArviZ folds the split chains at the median of the split draws,
//!   `posterior` the whole chains at their median; they differ for odd chain lengths (the
//!   middle draw is dropped by the split). Here: ArviZ.
//! - The ESS of the sd: ArviZ takes the ESS of `(x - mean)²`, the quantity whose mean the
//!   variance is, and uses that same ESS in the MCSE of the sd; `posterior` takes the ESS
//!   of `|x - mean|` for `ess_sd` but `(x - mean)²` inside `mcse_sd`. Here: ArviZ, so that
//!   [`mcse_sd`] and [`ess_sd`] are consistent. The MCSE of the sd itself is the same
//!   delta-method formula in both (ArviZ 0.x and `posterior` before 1.4 used
//!   `sd · sqrt(e (1 - 1/ESS)^(ESS-1) - 1)` instead).
//! - Constant inputs: ArviZ's ESS of a constant array (say, an indicator `I(x <= q95)`
//!   that is always 1 because more than 5 % of the draws share the maximum) is the number
//!   of draws; `posterior` returns NA. Here: ArviZ. R-hat of constant draws is NaN in both
//!   (no variance to compare), and [`WorstDiagnostics`] propagates that NaN.
//! - One chain: ArviZ's R-hat functions ask for two chains and return NaN; `posterior`
//!   splits the one chain in two and computes it (a trend within the chain still shows).
//!   Here: `posterior`'s choice, with ArviZ's formulas (the committed reference is the
//!   body of ArviZ's method without its two-chain guard).
//! - Very short chains: `posterior` stops Geyer's positive sequence one lag pair earlier
//!   (while `t < n - 5` against ArviZ's `t < n - 4`, `t` the last even lag) and, when the
//!   sequence stops at lag 0, sums `ρ̂_0` once more (R's `1:0`, so `τ̂ = 2` where ArviZ has
//!   `0`, floored); here: ArviZ. Both only matter for split halves of a handful of draws.
//!
//! `tests/diagnostics.rs` also checks `posterior` 1.4.0's output on the same chains: it
//! agrees to 1e-6 everywhere except exactly where these differences apply.
//!
//! # References
//!
//! A. Vehtari, A. Gelman, D. Simpson, B. Carpenter, P.-C. Bürkner, Bayesian Analysis
//! 16(2), 667-718, 2021; C. J. Geyer, "Practical Markov chain Monte Carlo", Statistical
//! Science 7(4), 1992; ArviZ, `arviz-stats` 1.3.3, `arviz_stats/base/diagnostics.py`.

use statrs::distribution::{Beta, ContinuousCDF, Normal};

use crate::{Error, Result};

/// The fewest draws per chain the diagnostics accept: split chains need 3 draws each for
/// an autocorrelation estimate.
pub const MIN_DRAWS_PER_CHAIN: usize = 6;

/// The probabilities of the quantiles whose ESS is the tail ESS (Vehtari et al. 2021).
pub const TAIL_PROBS: (f64, f64) = (0.05, 0.95);

/// All per-state diagnostics of one scalar quantity (what `posterior::summarise_draws` and
/// `arviz_stats.summary` report), computed with one sort and shared transforms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// The pooled mean.
    pub mean: f64,
    /// The pooled standard deviation (`N - 1` denominator).
    pub sd: f64,
    /// Rank-normalised split R-hat, the maximum of the bulk and folded values
    /// ([`RhatMethod::Rank`]).
    pub rhat: f64,
    /// Bulk effective sample size (rank-normalised split chains, [`EssMethod::Bulk`]).
    pub ess_bulk: f64,
    /// Tail effective sample size: the smaller of the 5 % and 95 % quantiles' ESS
    /// ([`EssMethod::Tail`]).
    pub ess_tail: f64,
    /// The Monte Carlo standard error of the mean, `sd / sqrt(ess_mean)` ([`mcse_mean`]).
    pub mcse_mean: f64,
    /// The effective sample size of the sd: the ESS of `(x - mean)²` ([`ess_sd`]).
    pub ess_sd: f64,
    /// The Monte Carlo standard error of the sd (delta method, [`mcse_sd`]).
    pub mcse_sd: f64,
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
        // Share the pooled sort and the split chains between the R-hats, the bulk ESS,
        // the tail quantities and the mean's and sd's ESS.
        let sorted = sorted_pooled(&chains);
        let halves = split(&chains);
        let scores = normal_scores(halves.iter().map(Vec::len).sum());
        let z = z_scale_with(&halves, &scores);
        let rhat_bulk = rhat_basic(&z);
        let ess_bulk = ess_basic(&z);
        let rhat_folded = rhat_basic(&z_scale_with(&fold_split(&halves), &scores));
        let ess_tail = ess_indicator(&chains, quantile_sorted(&sorted, TAIL_PROBS.0)).min(
            ess_indicator(&chains, quantile_sorted(&sorted, TAIL_PROBS.1)),
        );
        let ess_mean = ess_basic(&halves);
        let sd_part = SdPart::of(&chains, &halves);
        Ok(Self {
            mean,
            sd,
            rhat: rhat_bulk.max(rhat_folded),
            ess_bulk,
            ess_tail,
            mcse_mean: sd / ess_mean.sqrt(),
            ess_sd: sd_part.ess,
            mcse_sd: sd_part.mcse(),
        })
    }
}

/// The worst diagnostics over several quantities: what [`Posterior::worst`] reports.
///
/// NaN propagates field by field: a constant or degenerate trace has a NaN R-hat, and
/// `f64::max` would drop it and report a healthy run.
///
/// [`Posterior::worst`]: crate::Posterior::worst
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorstDiagnostics {
    /// The largest rank-normalised split R-hat.
    pub max_rhat: f64,
    /// The smallest bulk ESS.
    pub min_ess_bulk: f64,
    /// The smallest tail ESS.
    pub min_ess_tail: f64,
}

impl WorstDiagnostics {
    /// The diagnostics of one quantity.
    pub fn of(d: &Diagnostics) -> Self {
        Self {
            max_rhat: d.rhat,
            min_ess_bulk: d.ess_bulk,
            min_ess_tail: d.ess_tail,
        }
    }

    /// These worst values and those of one more quantity.
    #[must_use]
    pub fn include(self, d: &Diagnostics) -> Self {
        let nan_or = |a: f64, b: f64, f: fn(f64, f64) -> f64| {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                f(a, b)
            }
        };
        Self {
            max_rhat: nan_or(self.max_rhat, d.rhat, f64::max),
            min_ess_bulk: nan_or(self.min_ess_bulk, d.ess_bulk, f64::min),
            min_ess_tail: nan_or(self.min_ess_tail, d.ess_tail, f64::min),
        }
    }
}

/// Which R-hat: ArviZ's `method` argument of `arviz_stats.rhat`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum RhatMethod {
    /// Rank-normalised split R-hat, `max(Bulk, Folded)` (ArviZ `"rank"`, `posterior::rhat`):
    /// the recommended diagnostic.
    #[default]
    Rank,
    /// The bulk R-hat, `R̂(z(split(x)))` (ArviZ `"z_scale"`).
    Bulk,
    /// The folded (tail) R-hat, `R̂(z(|s - median(s)|))`, `s = split(x)` (ArviZ
    /// `"folded"`): sees chains with equal centres and different spreads.
    Folded,
    /// The classic split R-hat of the raw draws, `R̂(split(x))` (ArviZ `"split"`).
    Split,
    /// Gelman and Rubin's R-hat of the whole raw chains, `R̂(x)` (ArviZ `"identity"`;
    /// NaN for one chain). Blind to a trend shared by all chains.
    Identity,
}

/// Which ESS: ArviZ's `method` argument of `arviz_stats.ess`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub enum EssMethod {
    /// Bulk ESS, `ESS(z(split(x)))` (ArviZ `"bulk"`).
    #[default]
    Bulk,
    /// Tail ESS, `min(Quantile(0.05), Quantile(0.95))` (ArviZ `"tail"` with
    /// `prob = (0.05, 0.95)`).
    Tail,
    /// The ESS for the mean, `ESS(split(x))` (ArviZ `"mean"`).
    Mean,
    /// The ESS for the sd, `ESS(split((x - mean)²))` (ArviZ `"sd"`).
    Sd,
    /// The ESS for the quantile of probability `p` in `[0, 1]`,
    /// `ESS(split(I(x <= q_p)))` (ArviZ `"quantile"`).
    Quantile(f64),
    /// The ESS of the whole raw chains, no split, no rank normalisation (ArviZ
    /// `"identity"`).
    Identity,
}

/// Which MCSE: ArviZ's `method` argument of `arviz_stats.mcse`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub enum McseMethod {
    /// Of the mean ([`mcse_mean`]).
    #[default]
    Mean,
    /// Of the sd ([`mcse_sd`]).
    Sd,
    /// Of the quantile of probability `p` in `[0, 1]` ([`mcse_quantile`]).
    Quantile(f64),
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

fn check_prob(p: f64) -> Result<f64> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(Error::InvalidProbability {
            name: "quantile",
            value: p,
        })
    }
}

/// R-hat of `chains` by `method`.
///
/// # Math
///
/// ```text
/// split(x): each chain in halves (the middle draw of an odd chain is dropped)
/// z(x)    = Φ⁻¹((rank - 3/8) / (N + 1/4))        ranks over all N values, ties averaged
/// R̂(x)    = sqrt((B/W + n - 1) / n)               n draws per chain,
///           W = mean of the chain variances (n - 1),  B = n · var(chain means) (m - 1)
/// Rank    = max(Bulk, Folded)
/// Bulk    = R̂(z(split(x)))
/// Folded  = R̂(z(|s - median(s)|)),   s = split(x), median over all of s (numpy's)
/// Split   = R̂(split(x)),   Identity = R̂(x)
/// ```
///
/// # Errors
///
/// As [`split_rhat`].
///
/// # References
///
/// Vehtari et al. (2021), section 4; `arviz_stats.rhat`.
pub fn rhat<C: AsRef<[f64]>>(chains: &[C], method: RhatMethod) -> Result<f64> {
    let chains = check(chains)?;
    Ok(match method {
        RhatMethod::Rank => {
            let halves = split(&chains);
            let scores = normal_scores(halves.iter().map(Vec::len).sum());
            rhat_basic(&z_scale_with(&halves, &scores))
                .max(rhat_basic(&z_scale_with(&fold_split(&halves), &scores)))
        }
        RhatMethod::Bulk => rhat_basic(&z_scale(&split(&chains))),
        RhatMethod::Folded => rhat_basic(&z_scale(&fold_split(&split(&chains)))),
        RhatMethod::Split => rhat_basic(&split(&chains)),
        RhatMethod::Identity => rhat_basic(&chains),
    })
}

/// Rank-normalised split R-hat, `max(R̂(z(split(x))), R̂(z(|s - median(s)|)))`: see
/// [`rhat`] with [`RhatMethod::Rank`].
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
    rhat(chains, RhatMethod::Rank)
}

/// Effective sample size of `chains` by `method`.
///
/// # Math
///
/// `ESS(y)` of already split or transformed chains `y` (`m` chains of `n`, `N = m n`):
///
/// ```text
/// acov_t = (1/n) Σ_i (y_i - ȳ)(y_{i+t} - ȳ) per chain (FFT), averaged over chains
/// W = acov_0 · n/(n-1),   var⁺ = (n-1)/n · W + var(chain means)   (the last for m > 1)
/// ρ̂_t = 1 - (W - acov_t) / var⁺
/// pairs P_k = ρ̂_{2k} + ρ̂_{2k+1}, taken while positive (Geyer's initial positive
/// sequence, lags up to n - 2), then made monotone (Geyer's initial monotone sequence)
/// τ̂ = -1 + 2 Σ_{t<T} ρ̂_t + ρ̂_T   (T the last even lag kept),   τ̂ >= 1/log10(N)
/// ESS = N / τ̂;   N itself when max(y) - min(y) < 1e-15 (constant y)
///
/// Bulk = ESS(z(split(x))),  Mean = ESS(split(x)),  Sd = ESS(split((x - x̄)²))
/// Quantile(p) = ESS(split(I(x <= q_p))),  q_p numpy's linear (type-7) quantile of all x
/// Tail = min(Quantile(0.05), Quantile(0.95)),  Identity = ESS(x)
/// ```
///
/// For an AR(1) chain with coefficient `ρ` the mean ESS estimates `N (1 - ρ) / (1 + ρ)`;
/// the floor caps the ESS of antithetic chains at `N log10 N`.
///
/// # Errors
///
/// As [`split_rhat`]; [`Error::InvalidProbability`] for a quantile's `p` outside `[0, 1]`.
///
/// # References
///
/// Geyer (1992); Vehtari et al. (2021), sections 3 and 4.3; `arviz_stats.ess`.
pub fn ess<C: AsRef<[f64]>>(chains: &[C], method: EssMethod) -> Result<f64> {
    if let EssMethod::Quantile(p) = method {
        check_prob(p)?;
    }
    let chains = check(chains)?;
    Ok(match method {
        EssMethod::Bulk => ess_basic(&z_scale(&split(&chains))),
        EssMethod::Tail => ess_tail_of(&chains),
        EssMethod::Mean => ess_basic(&split(&chains)),
        EssMethod::Sd => SdPart::of(&chains, &split(&chains)).ess,
        EssMethod::Quantile(p) => ess_quantile_of(&chains, &sorted_pooled(&chains), p),
        EssMethod::Identity => ess_basic(&chains),
    })
}

/// Bulk effective sample size: the ESS of the rank-normalised split chains ([`ess`] with
/// [`EssMethod::Bulk`]).
///
/// # Errors
///
/// As [`split_rhat`].
pub fn ess_bulk<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    ess(chains, EssMethod::Bulk)
}

/// Tail effective sample size: `min(ESS(I(x <= q05)), ESS(I(x <= q95)))` over split
/// chains, `q` the pooled type-7 quantiles ([`ess`] with [`EssMethod::Tail`]).
///
/// # Errors
///
/// As [`split_rhat`].
pub fn ess_tail<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    ess(chains, EssMethod::Tail)
}

/// The effective sample size for the mean: the ESS of the split chains, untransformed
/// ([`ess`] with [`EssMethod::Mean`]).
///
/// # Errors
///
/// As [`split_rhat`].
pub fn ess_mean<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    ess(chains, EssMethod::Mean)
}

/// The effective sample size for the sd: the ESS of the split chains of `(x - x̄)²`, `x̄`
/// the pooled mean ([`ess`] with [`EssMethod::Sd`]; ArviZ's definition, see the module
/// documentation for `posterior`'s).
///
/// # Errors
///
/// As [`split_rhat`].
pub fn ess_sd<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    ess(chains, EssMethod::Sd)
}

/// The effective sample size for the pooled quantile of probability `p`: the ESS of the
/// split indicator chains `I(x <= q_p)` ([`ess`] with [`EssMethod::Quantile`]).
///
/// # Errors
///
/// As [`split_rhat`]; [`Error::InvalidProbability`] for `p` outside `[0, 1]`.
pub fn ess_quantile<C: AsRef<[f64]>>(chains: &[C], p: f64) -> Result<f64> {
    ess(chains, EssMethod::Quantile(p))
}

/// The Monte Carlo standard error of `chains` by `method`.
///
/// # Math
///
/// ```text
/// Mean:        sd(x) / sqrt(ESS_mean)                              (sd with N - 1)
/// Sd:          c = x - x̄,  v = mean(c²),  ESS_sd = ESS(split(c²))
///              sqrt((mean(c⁴) - v²) / ESS_sd / v / 4)               (delta method)
/// Quantile(p): a_± = Beta⁻¹(0.1586553 | 0.8413447; ESS_p p + 1, ESS_p (1 - p) + 1)
///              (x_(⌊max(a_- N - 1, 0)⌋) ... x_(⌈min(a_+ N - 1, N - 1)⌉)) / 2 over the
///              sorted draws x_(0..N-1): half a ±1σ interval of the quantile
/// ```
///
/// # Errors
///
/// As [`split_rhat`]; [`Error::InvalidProbability`] for a quantile's `p` outside `[0, 1]`.
///
/// # References
///
/// Vehtari et al. (2021), section 4.3 and appendix; `arviz_stats.mcse`.
pub fn mcse<C: AsRef<[f64]>>(chains: &[C], method: McseMethod) -> Result<f64> {
    if let McseMethod::Quantile(p) = method {
        check_prob(p)?;
    }
    let chains = check(chains)?;
    Ok(match method {
        McseMethod::Mean => {
            let (_, sd) = pooled_mean_sd(&chains);
            sd / ess_basic(&split(&chains)).sqrt()
        }
        McseMethod::Sd => SdPart::of(&chains, &split(&chains)).mcse(),
        McseMethod::Quantile(p) => {
            let sorted = sorted_pooled(&chains);
            mcse_quantile_of(&sorted, ess_quantile_of(&chains, &sorted, p), p)
        }
    })
}

/// The Monte Carlo standard error of the mean, `sd / sqrt(ess_mean)` ([`mcse`] with
/// [`McseMethod::Mean`]).
///
/// # Errors
///
/// As [`split_rhat`].
pub fn mcse_mean<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    mcse(chains, McseMethod::Mean)
}

/// The Monte Carlo standard error of the sd, by the delta method from the ESS of
/// `(x - x̄)²` ([`mcse`] with [`McseMethod::Sd`]).
///
/// # Errors
///
/// As [`split_rhat`].
pub fn mcse_sd<C: AsRef<[f64]>>(chains: &[C]) -> Result<f64> {
    mcse(chains, McseMethod::Sd)
}

/// The Monte Carlo standard error of the pooled quantile of probability `p` ([`mcse`]
/// with [`McseMethod::Quantile`]).
///
/// # Errors
///
/// As [`split_rhat`]; [`Error::InvalidProbability`] for `p` outside `[0, 1]`.
pub fn mcse_quantile<C: AsRef<[f64]>>(chains: &[C], p: f64) -> Result<f64> {
    mcse(chains, McseMethod::Quantile(p))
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

/// The ESS of `(x - x̄)²` and the moments the MCSE of the sd needs.
struct SdPart {
    ess: f64,
    /// `mean(c²)`, `N` denominator.
    var: f64,
    /// `mean(c⁴)`.
    fourth: f64,
}

impl SdPart {
    fn of(chains: &[&[f64]], halves: &[Vec<f64>]) -> Self {
        let n: usize = chains.iter().map(|c| c.len()).sum();
        let mean = chains.iter().flat_map(|c| c.iter()).sum::<f64>() / n as f64;
        let (mut var, mut fourth) = (0.0, 0.0);
        for v in chains.iter().flat_map(|c| c.iter()) {
            let c2 = (v - mean) * (v - mean);
            var += c2;
            fourth += c2 * c2;
        }
        let squares: Vec<Vec<f64>> = halves
            .iter()
            .map(|h| h.iter().map(|v| (v - mean) * (v - mean)).collect())
            .collect();
        Self {
            ess: ess_basic(&squares),
            var: var / n as f64,
            fourth: fourth / n as f64,
        }
    }

    fn mcse(&self) -> f64 {
        let varvar = (self.fourth - self.var * self.var) / self.ess;
        (varvar / self.var / 4.0).sqrt()
    }
}

fn ess_tail_of(chains: &[&[f64]]) -> f64 {
    let sorted = sorted_pooled(chains);
    ess_quantile_of(chains, &sorted, TAIL_PROBS.0).min(ess_quantile_of(
        chains,
        &sorted,
        TAIL_PROBS.1,
    ))
}

fn ess_quantile_of(chains: &[&[f64]], sorted: &[f64], p: f64) -> f64 {
    ess_indicator(chains, quantile_sorted(sorted, p))
}

/// ArviZ's `_mcse_quantile` from the sorted draws and the quantile's ESS.
fn mcse_quantile_of(sorted: &[f64], ess: f64, p: f64) -> f64 {
    let size = sorted.len() as f64;
    let (lo, hi) = match Beta::new(ess * p + 1.0, ess * (1.0 - p) + 1.0) {
        Ok(b) => (b.inverse_cdf(0.1586553), b.inverse_cdf(0.8413447)),
        Err(_) => (f64::NAN, f64::NAN),
    };
    // numpy's nanmax / nanmin: a NaN bound falls back to the first / last draw.
    let lo = lo * size - 1.0;
    let lo = if lo.is_nan() { 0.0 } else { lo.max(0.0) };
    let hi = hi * size - 1.0;
    let hi = if hi.is_nan() {
        size - 1.0
    } else {
        hi.min(size - 1.0)
    };
    (sorted[hi.ceil() as usize] - sorted[lo.floor() as usize]) / 2.0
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

/// numpy's linear (H&F type 7) quantile of sorted, non-empty data, operation for
/// operation: `h = (N - 1) p`, `γ = h - ⌊h⌋`, `a + (b - a) γ` for `γ < 1/2` and
/// `b - (b - a)(1 - γ)` otherwise.
fn quantile_sorted(sorted: &[f64], prob: f64) -> f64 {
    let last = sorted.len() - 1;
    let h = last as f64 * prob;
    if h >= last as f64 {
        return sorted[last];
    }
    let lo = h.floor();
    let gamma = h - lo;
    let lo = lo as usize;
    let (a, b) = (sorted[lo], sorted[lo + 1]);
    let diff = b - a;
    if gamma >= 0.5 {
        b - diff * (1.0 - gamma)
    } else {
        a + diff * gamma
    }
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

/// `|s - median(s)|` with the median over all split draws `s` (ArviZ's folding).
fn fold_split(halves: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut all: Vec<f64> = halves.iter().flatten().copied().collect();
    let median = median_in_place(&mut all);
    halves
        .iter()
        .map(|c| c.iter().map(|v| (v - median).abs()).collect())
        .collect()
}

/// numpy's median: the middle value, or the mean `(a + b) / 2` of the two middle values.
fn median_in_place(values: &mut [f64]) -> f64 {
    let n = values.len();
    let (_, upper, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
    let upper = *upper;
    if n % 2 == 1 {
        return upper;
    }
    let lower = values[..n / 2]
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    (lower + upper) / 2.0
}

/// `Φ⁻¹((r - 3/8) / (N + 1/4))` for the integer ranks `r = 1..=N`: the normal scores
/// shared by every rank normalisation of `N` values (the bulk and the folded R-hat).
fn normal_scores(total: usize) -> Vec<f64> {
    let normal = Normal::standard();
    let denom = total as f64 + 0.25;
    (1..=total)
        .map(|r| normal.inverse_cdf((r as f64 - 0.375) / denom))
        .collect()
}

/// Rank normalisation with average ranks for ties.
fn z_scale(chains: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let total: usize = chains.iter().map(Vec::len).sum();
    z_scale_with(chains, &normal_scores(total))
}

/// [`z_scale`] with the normal scores of `N` values computed once ([`normal_scores`]);
/// a tie's half-integer average rank is transformed on its own, by the same formula.
fn z_scale_with(chains: &[Vec<f64>], scores: &[f64]) -> Vec<Vec<f64>> {
    let total: usize = chains.iter().map(Vec::len).sum();
    let mut idx: Vec<(f64, usize)> = chains
        .iter()
        .flat_map(|c| c.iter().copied())
        .enumerate()
        .map(|(i, v)| (v, i))
        .collect();
    idx.sort_by(|a, b| a.0.total_cmp(&b.0));
    let normal = Normal::standard();
    let denom = total as f64 + 0.25;
    let mut z = vec![0.0; total];
    let mut i = 0;
    while i < total {
        let mut j = i + 1;
        while j < total && idx[j].0 == idx[i].0 {
            j += 1;
        }
        // Ranks i+1 ..= j share their average (i + 1 + j) / 2.
        let score = if (i + 1 + j) % 2 == 0 {
            scores[(i + 1 + j) / 2 - 1]
        } else {
            normal.inverse_cdf(((i + 1 + j) as f64 / 2.0 - 0.375) / denom)
        };
        for item in &idx[i..j] {
            z[item.1] = score;
        }
        i = j;
    }
    let mut out = Vec::with_capacity(chains.len());
    let mut pos = 0;
    for c in chains {
        out.push(z[pos..pos + c.len()].to_vec());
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

/// `R̂ = sqrt((B/W + n - 1) / n)` of the chains as given (ArviZ's `_rhat`).
fn rhat_basic<C: AsRef<[f64]>>(chains: &[C]) -> f64 {
    let n = chains[0].as_ref().len() as f64;
    let means: Vec<f64> = chains.iter().map(|c| mean(c.as_ref())).collect();
    let w = chains.iter().map(|c| var(c.as_ref())).sum::<f64>() / chains.len() as f64;
    let b = n * var(&means);
    ((b / w + n - 1.0) / n).sqrt()
}

/// The ESS of (already split or transformed) chains, ArviZ's `_ess`.
fn ess_basic<C: AsRef<[f64]>>(chains: &[C]) -> f64 {
    let m = chains.len();
    let n = chains[0].as_ref().len();
    let total = (m * n) as f64;
    let (lo, hi) = chains
        .iter()
        .flat_map(|c| c.as_ref().iter())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    // numpy's float resolution, ArviZ's test for a constant array.
    if hi - lo < 1e-15 {
        return total;
    }
    if n < 3 {
        return f64::NAN;
    }
    let mut acovs = MeanAutocovariance::new(chains);
    let mut acov = |t: usize| acovs.at(t);
    let chain_means: Vec<f64> = chains.iter().map(|c| mean(c.as_ref())).collect();
    let nf = n as f64;
    let mean_var = acov(0) * nf / (nf - 1.0);
    let mut var_plus = mean_var * (nf - 1.0) / nf;
    if m > 1 {
        var_plus += var(&chain_means);
    }
    let mut rho = vec![0.0; n];
    let mut t = 0;
    let mut even = 1.0;
    rho[0] = even;
    let mut odd = 1.0 - (mean_var - acov(1)) / var_plus;
    rho[1] = odd;
    // Geyer's initial positive sequence, while t < n - 4 (ArviZ's `t < n_draw - 3` with
    // its t = ours + 1; posterior's bound is t < n - 5).
    while t + 4 < n && even + odd > 0.0 {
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
    if rho.iter().any(|r| r.is_nan()) {
        return f64::NAN;
    }
    let tau = (-1.0 + 2.0 * rho[..max_t].iter().sum::<f64>() + rho[max_t]).max(1.0 / total.log10());
    total / tau
}

/// The chain-averaged biased autocovariance `(1/m) Σ_c acov_c(t)`, lag by lag as Geyer's
/// sequence asks for it: direct sums for the first [`direct_lags`] lags (the sequence of a
/// well-mixed chain stops after a few, and a lag costs `2n` flops per chain against the
/// FFT's `~10 n log2(2n)` for all of them), then the FFT of every lag, once
/// ([`mean_autocovariance_fft`]).
struct MeanAutocovariance {
    centred: Vec<Vec<f64>>,
    all: Option<Vec<f64>>,
}

/// Lags computed by direct sums before [`MeanAutocovariance`] switches to the FFT:
/// `2 log2(n)` (18 for `n` = 500), so a chain that needs the FFT spends at most ~20 % more
/// than the FFT alone.
fn direct_lags(n: usize) -> usize {
    2 * (usize::BITS - n.leading_zeros()) as usize
}

impl MeanAutocovariance {
    fn new<C: AsRef<[f64]>>(chains: &[C]) -> Self {
        let centred = chains
            .iter()
            .map(|c| {
                let c = c.as_ref();
                let m = mean(c);
                c.iter().map(|v| v - m).collect()
            })
            .collect();
        Self { centred, all: None }
    }

    fn at(&mut self, t: usize) -> f64 {
        let m = self.centred.len() as f64;
        let n = self.centred[0].len();
        if self.all.is_none() && t >= direct_lags(n) {
            self.all = Some(mean_autocovariance_fft(&self.centred));
        }
        if let Some(all) = &self.all {
            return all[t];
        }
        self.centred
            .iter()
            .map(|c| {
                c[..n - t]
                    .iter()
                    .zip(&c[t..])
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
                    / n as f64
            })
            .sum::<f64>()
            / m
    }
}

/// The biased autocovariance `acov_t = (1/n) Σ_i (x_i - x̄)(x_{i+t} - x̄)`, `t = 0..n-1`,
/// by FFT (one chain; [`mean_autocovariance_fft`]).
#[cfg(test)]
fn autocovariance(x: &[f64]) -> Vec<f64> {
    let m = mean(x);
    let centred: Vec<f64> = x.iter().map(|v| v - m).collect();
    mean_autocovariance_fft(&[centred])
}

/// The chain-averaged biased autocovariance of centred chains at every lag `0..n-1`, by
/// FFT, zero-padded to a power of two of at least `2n` (so there is no wrap-around).
///
/// # Math
///
/// ```text
/// acov_c = IFFT(|FFT(x_c)|²) / (size n)  ⇒  mean_c acov_c = IFFT(mean_c |X_c|²) / (size n)
/// two real chains a, b in one transform Z = FFT(a + i b):
///   |A_k|² + |B_k|² = (|Z_k|² + |Z_{size-k}|²) / 2
/// ```
///
/// so `m` chains take `ceil(m/2)` forward transforms and one inverse (instead of `2m`).
fn mean_autocovariance_fft(centred: &[Vec<f64>]) -> Vec<f64> {
    let n = centred[0].len();
    let size = (2 * n).next_power_of_two();
    let mut power = vec![0.0; size];
    let (mut re, mut im) = (vec![0.0; size], vec![0.0; size]);
    for pair in centred.chunks(2) {
        re.fill(0.0);
        im.fill(0.0);
        re[..n].copy_from_slice(&pair[0]);
        if let Some(b) = pair.get(1) {
            im[..n].copy_from_slice(b);
        }
        fft(&mut re, &mut im, false);
        for (k, p) in power.iter_mut().enumerate() {
            let r = (size - k) % size;
            *p += 0.5 * (re[k] * re[k] + im[k] * im[k] + re[r] * re[r] + im[r] * im[r]);
        }
    }
    // The summed power spectrum is real and even: its inverse transform is real.
    re.copy_from_slice(&power);
    im.fill(0.0);
    fft(&mut re, &mut im, true);
    re.truncate(n);
    let scale = size as f64 * n as f64 * centred.len() as f64;
    for v in &mut re {
        *v /= scale;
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

    /// `m` chains of `n` draws, deterministic and autocorrelated.
    fn centred_chains(m: usize, n: usize) -> Vec<Vec<f64>> {
        (0..m)
            .map(|c| {
                let x: Vec<f64> = (0..n)
                    .map(|i| (((i + 17 * c) * 7919) % 29) as f64 + 0.1 * i as f64)
                    .collect();
                let mu = mean(&x);
                x.iter().map(|v| v - mu).collect()
            })
            .collect()
    }

    fn direct_mean_acov(chains: &[Vec<f64>], t: usize) -> f64 {
        let n = chains[0].len();
        chains
            .iter()
            .map(|c| (0..n - t).map(|i| c[i] * c[i + t]).sum::<f64>() / n as f64)
            .sum::<f64>()
            / chains.len() as f64
    }

    #[test]
    fn fft_mean_autocovariance_of_paired_chains_matches_the_direct_sum() {
        // 1 and 3 chains leave one chain unpaired; 2 and 4 pair them all.
        for m in 1..=4 {
            let chains = centred_chains(m, 37);
            let a = mean_autocovariance_fft(&chains);
            for (t, &got) in a.iter().enumerate() {
                let exact = direct_mean_acov(&chains, t);
                assert!(
                    (got - exact).abs() < 1e-10 * (1.0 + exact.abs()),
                    "m {m}, lag {t}"
                );
            }
        }
    }

    #[test]
    fn lazy_mean_autocovariance_matches_the_direct_sum_at_every_lag() {
        let chains = centred_chains(3, 101);
        let mut lazy = MeanAutocovariance::new(&chains);
        assert!(direct_lags(101) < 100);
        for t in 0..101 {
            let exact = direct_mean_acov(&chains, t);
            let got = lazy.at(t);
            assert!((got - exact).abs() < 1e-10 * (1.0 + exact.abs()), "lag {t}");
            // The switch to the FFT happens at direct_lags(n) and not before.
            assert_eq!(lazy.all.is_some(), t >= direct_lags(101), "lag {t}");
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

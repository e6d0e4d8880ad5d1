//! The diagnostics against closed forms: the ESS of AR(1) chains, R-hat on chains that
//! do and do not mix, invariances of the rank-normalised quantities.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::bonferroni_z;
use common::tolerance::FAMILY_ALPHA;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use track_mcmc::Error;
use track_mcmc::diagnostics::{ess_bulk, ess_mean, ess_tail, mcse_mean, split_rhat};

/// A stationary AR(1) chain `x_t = ρ x_{t-1} + sqrt(1 - ρ²) e_t`, `x_0 ~ N(0, 1)`.
fn ar1(rho: f64, n: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let s = (1.0 - rho * rho).sqrt();
    let mut x: f64 = StandardNormal.sample(rng);
    (0..n)
        .map(|_| {
            let e: f64 = StandardNormal.sample(rng);
            x = rho * x + s * e;
            x
        })
        .collect()
}

/// The ESS of AR(1) chains is known in closed form: the integrated autocorrelation time
/// is `τ = (1 + ρ) / (1 - ρ)`, so `ESS = N (1 - ρ) / (1 + ρ)`.
///
/// Bound: Sokal's variance of a windowed estimate of τ with window `M` is
/// `var(τ̂) / τ² ≈ 2 (2M + 1) / N`. Geyer's initial sequence stops where the
/// autocorrelation pairs turn negative; we take the generous window `M = 10 τ + 10`.
/// Averaging `R = 10` independent replications divides the standard deviation by
/// `sqrt(R)`. With 4 values of ρ and 2 estimators, the ratio `mean(ESS) / ESS_true`
/// must lie within `z sd` of 1, `z` the Bonferroni critical value for 8 comparisons at
/// family-wise rate 1e-3. (The estimator's bias, `O(M / N)`, is below 1 % here.)
#[test]
fn ess_of_ar1_chains_matches_the_closed_form_within_derived_bounds() {
    let (chains, draws, reps) = (4usize, 10_000usize, 10usize);
    let total = (chains * draws) as f64;
    let rhos = [-0.3, 0.0, 0.5, 0.9];
    let z = bonferroni_z(FAMILY_ALPHA, rhos.len() * 2);
    let mut rng = ChaCha8Rng::seed_from_u64(2021);
    for rho in rhos {
        let tau = (1.0 + rho) / (1.0 - rho);
        let exact = total / tau;
        let window = 10.0 * tau + 10.0;
        let sd = (2.0 * (2.0 * window + 1.0) / total).sqrt() / (reps as f64).sqrt();
        let (mut mean_ratio, mut bulk_ratio) = (0.0, 0.0);
        for _ in 0..reps {
            let c: Vec<Vec<f64>> = (0..chains).map(|_| ar1(rho, draws, &mut rng)).collect();
            mean_ratio += ess_mean(&c).unwrap() / exact / reps as f64;
            bulk_ratio += ess_bulk(&c).unwrap() / exact / reps as f64;
        }
        for (what, r) in [("ess_mean", mean_ratio), ("ess_bulk", bulk_ratio)] {
            assert!(
                (r - 1.0).abs() < z * sd,
                "rho = {rho}: {what} / exact = {r:.4}, allowed 1 +- {:.4}",
                z * sd
            );
        }
    }
}

fn iid(chains: usize, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..chains)
        .map(|_| (0..n).map(|_| StandardNormal.sample(&mut rng)).collect())
        .collect()
}

/// For iid chains, `R̂² ≈ 1 + (B/W - 1) / n` with `B/W ~ χ²_{m-1} / (m - 1)` over the
/// `m = 8` split chains of `n = 500`: `χ²_7 / 7 < 3.5` except with probability below
/// 1e-3, so `R̂ < sqrt(1 + 2.5 / 500) < 1.0025`; we allow 1.005 for the rank transform.
#[test]
fn rhat_of_well_mixed_chains_is_near_one_and_ess_near_the_draw_count() {
    let c = iid(4, 1000, 3);
    let r = split_rhat(&c).unwrap();
    assert!(r < 1.005 && r > 0.99, "R-hat {r}");
    // ESS of iid draws: N with relative sd sqrt(2 (2M+1) / N) ~ 0.05 for M = 10.
    let e = ess_bulk(&c).unwrap();
    assert!((e / 4000.0 - 1.0).abs() < 0.2, "bulk ESS {e}");
    let t = ess_tail(&c).unwrap();
    assert!(t > 2000.0 && t < 6000.0, "tail ESS {t}");
    let m = mcse_mean(&c).unwrap();
    assert!((m * (4000f64).sqrt() - 1.0).abs() < 0.15, "MCSE {m}");
}

/// A chain shifted by 2 sd: the between-chain variance of the 8 split means is about
/// `2 · 1.5² / 7 ≈ 0.64` per draw unit, `B ≈ 500 · 0.64 = 320`, so `R̂ ≈ 1.3`. A chain with
/// 3 times the spread but the same centre is invisible to the bulk R-hat and caught by
/// the folded (tail) one.
#[test]
fn rhat_detects_chains_that_disagree_in_location_or_in_scale() {
    let mut c = iid(4, 1000, 4);
    for v in &mut c[0] {
        *v += 2.0;
    }
    let r = split_rhat(&c).unwrap();
    assert!(r > 1.2, "shifted chain: R-hat {r}");
    let mut c = iid(4, 1000, 5);
    for v in &mut c[0] {
        *v *= 3.0;
    }
    let r = split_rhat(&c).unwrap();
    assert!(r > 1.05, "wide chain: R-hat {r}");
    // A trend inside each chain is caught by the split.
    let c: Vec<Vec<f64>> = iid(4, 1000, 6)
        .into_iter()
        .map(|ch| {
            ch.iter()
                .enumerate()
                .map(|(i, v)| v + i as f64 / 250.0)
                .collect()
        })
        .collect();
    assert!(split_rhat(&c).unwrap() > 1.2);
}

#[test]
fn diagnostics_of_bad_chains_are_typed_errors() {
    let empty: Vec<Vec<f64>> = vec![];
    assert!(matches!(split_rhat(&empty), Err(Error::BadChains { .. })));
    assert!(matches!(
        ess_bulk(&[vec![1.0, 2.0, 3.0, 4.0, 5.0]]),
        Err(Error::BadChains { .. })
    ));
    assert!(matches!(
        ess_mean(&[vec![1.0; 6], vec![2.0; 7]]),
        Err(Error::BadChains { .. })
    ));
    assert!(matches!(
        mcse_mean(&[vec![1.0, f64::NAN, 3.0, 4.0, 5.0, 6.0]]),
        Err(Error::BadChains { .. })
    ));
    // Constant draws have no variance: NaN, not a number that looks fine.
    assert!(ess_mean(&[vec![2.0; 10]]).unwrap().is_nan());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// The bulk and tail ESS depend on the draws only through their ranks: any strictly
    /// increasing transform leaves them unchanged. (R-hat is not invariant: its folded
    /// half uses `|x - median|`, which a nonlinear map distorts.)
    #[test]
    fn rank_normalised_diagnostics_are_invariant_to_increasing_transforms(
        seed in 0u64..1000, rho in -0.5f64..0.9,
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c: Vec<Vec<f64>> = (0..3).map(|_| ar1(rho, 101, &mut rng)).collect();
        let f: Vec<Vec<f64>> = c.iter().map(|ch| ch.iter().map(|x| x.exp() + 3.0 * x).collect()).collect();
        prop_assert_eq!(ess_bulk(&c).unwrap(), ess_bulk(&f).unwrap());
        prop_assert_eq!(ess_tail(&c).unwrap(), ess_tail(&f).unwrap());
    }

    /// The ESS of the mean and R-hat are invariant to increasing affine maps; the MCSE
    /// scales with them.
    #[test]
    fn ess_is_affine_invariant_and_mcse_scales(seed in 0u64..1000, a in 0.1f64..10.0, b in -50f64..50.0) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // An odd total (3 x 65) makes the median a draw, folded to exactly 0, so folding
        // creates no exact tie whose order rounding could break.
        let c: Vec<Vec<f64>> = (0..3).map(|_| ar1(0.3, 65, &mut rng)).collect();
        let f: Vec<Vec<f64>> = c.iter().map(|ch| ch.iter().map(|x| a * x + b).collect()).collect();
        let (e, ef) = (ess_mean(&c).unwrap(), ess_mean(&f).unwrap());
        prop_assert!((e - ef).abs() < 1e-6 * e);
        let (m, mf) = (mcse_mean(&c).unwrap(), mcse_mean(&f).unwrap());
        prop_assert!((mf - a * m).abs() < 1e-6 * mf);
        let (r, rf) = (split_rhat(&c).unwrap(), split_rhat(&f).unwrap());
        prop_assert!((r - rf).abs() < 1e-9, "{} vs {}", r, rf);
    }
}

//! The diagnostics against closed forms: the ESS of AR(1) chains, R-hat on chains that
//! do and do not mix, invariances of the rank-normalised quantities.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::bonferroni_z;
use common::tolerance::{FAMILY_ALPHA, REFERENCE_REL};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use track_mcmc::Error;
use track_mcmc::diagnostics::{
    EssMethod, McseMethod, RhatMethod, ess, ess_bulk, ess_mean, ess_quantile, ess_sd, ess_tail,
    mcse, mcse_mean, mcse_quantile, mcse_sd, rhat, split_rhat,
};
use track_mcmc::{Diagnostics, WorstDiagnostics};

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
    // Constant draws: R-hat has no variance to compare and is NaN, not a number that
    // looks fine; ArviZ gives the ESS of constant draws as their count.
    assert!(split_rhat(&[vec![2.0; 10]]).unwrap().is_nan());
    assert_eq!(ess_mean(&[vec![2.0; 10]]).unwrap(), 10.0);
    let c = iid(2, 20, 1);
    for p in [-0.1, 1.1, f64::NAN] {
        assert!(matches!(
            ess_quantile(&c, p),
            Err(Error::InvalidProbability { .. })
        ));
        assert!(matches!(
            mcse_quantile(&c, p),
            Err(Error::InvalidProbability { .. })
        ));
        assert!(matches!(
            ess(&c, EssMethod::Quantile(p)),
            Err(Error::InvalidProbability { .. })
        ));
    }
}

proptest! {

    #![proptest_config(ProptestConfig {
        cases: 32,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xccf0d981),
        ..ProptestConfig::default()
    })]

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
        let c: Vec<Vec<f64>> = (0..3).map(|_| ar1(0.3, 65, &mut rng)).collect();
        let f: Vec<Vec<f64>> = c.iter().map(|ch| ch.iter().map(|x| a * x + b).collect()).collect();
        let (e, ef) = (ess_mean(&c).unwrap(), ess_mean(&f).unwrap());
        prop_assert!((e - ef).abs() < 1e-6 * e);
        let (m, mf) = (mcse_mean(&c).unwrap(), mcse_mean(&f).unwrap());
        prop_assert!((mf - a * m).abs() < 1e-6 * mf);
        for method in [RhatMethod::Bulk, RhatMethod::Split, RhatMethod::Identity] {
            let (r, rf) = (rhat(&c, method).unwrap(), rhat(&f, method).unwrap());
            prop_assert!((r - rf).abs() < 1e-9, "{:?}: {} vs {}", method, r, rf);
        }
        // Folding at the median of the (always even) split draws leaves the two middle
        // draws tied in exact arithmetic, and rounding after the map may break the tie:
        // two z-values move by at most Φ⁻¹(2/N) - Φ⁻¹(1/N) ≈ 0.3 (N = 192), one split
        // chain's mean by 0.3/32 each, and R̂ by about 2 · 0.3/(sqrt(32) · 5 · 32) ≈ 7e-4.
        let (r, rf) = (rhat(&c, RhatMethod::Folded).unwrap(), rhat(&f, RhatMethod::Folded).unwrap());
        prop_assert!((r - rf).abs() < 5e-3, "folded: {} vs {}", r, rf);
    }
}

// ---------------------------------------------------------------------------------------
// Against an established implementation: ArviZ (arviz-stats 1.3.3) on committed chains.
// `tests/data/diagnostics/generate.py` made `chains.json` and `reference.json`; these tests
// read the two files (embedded at compile time), never the script.
// ---------------------------------------------------------------------------------------

/// One committed case: its chains and ArviZ's values.
struct Case {
    name: String,
    chains: Vec<Vec<f64>>,
    reference: serde_json::Value,
}

impl Case {
    /// ArviZ's value of `key` (JSON null, ArviZ's NaN, as NaN).
    fn value(&self, key: &str) -> f64 {
        let v = &self.reference[key];
        assert!(
            v.is_null() || v.is_f64() || v.is_i64() || v.is_u64(),
            "{}: no {key}",
            self.name
        );
        v.as_f64().unwrap_or(f64::NAN)
    }

    /// ArviZ's value of `key[i]` (one of the quantile probabilities).
    fn indexed(&self, key: &str, i: usize) -> f64 {
        self.reference[key][i].as_f64().unwrap_or(f64::NAN)
    }

    fn total_draws(&self) -> usize {
        self.chains.iter().map(Vec::len).sum()
    }
}

fn committed_cases() -> (Vec<Case>, Vec<f64>) {
    let chains: serde_json::Value =
        serde_json::from_str(include_str!("data/diagnostics/chains.json")).unwrap();
    let reference: serde_json::Value =
        serde_json::from_str(include_str!("data/diagnostics/reference.json")).unwrap();
    let probs: Vec<f64> = reference["quantile_probs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_f64().unwrap())
        .collect();
    let refs = reference["cases"].as_array().unwrap();
    let cases: Vec<Case> = chains["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let name = c["name"].as_str().unwrap().to_string();
            let chains = c["chains"]
                .as_array()
                .unwrap()
                .iter()
                .map(|ch| {
                    ch.as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_f64().unwrap())
                        .collect()
                })
                .collect();
            let reference = refs
                .iter()
                .find(|r| r["name"] == c["name"])
                .unwrap_or_else(|| panic!("{name}: no reference"))
                .clone();
            Case {
                name,
                chains,
                reference,
            }
        })
        .collect();
    assert_eq!(cases.len(), refs.len(), "every reference has its chains");
    assert!(cases.len() >= 10);
    (cases, probs)
}

/// `|ours - arviz| <= REFERENCE_REL |arviz|`, both NaN counting as agreement (ArviZ's NaN
/// is JSON null); a zero reference must be met exactly.
fn agrees(ours: f64, arviz: f64) -> bool {
    if arviz.is_nan() {
        return ours.is_nan();
    }
    (ours - arviz).abs() <= REFERENCE_REL * arviz.abs()
}

/// Asserts agreement of every `(what, ours, arviz)`, listing all disagreements at once.
fn assert_all_agree(rows: &[(String, f64, f64)]) {
    let bad: Vec<String> = rows
        .iter()
        .filter(|(_, ours, arviz)| !agrees(*ours, *arviz))
        .map(|(what, ours, arviz)| {
            format!(
                "{what}: ours {ours:.17e}, arviz {arviz:.17e}, rel {:.1e}",
                ((ours - arviz) / arviz).abs()
            )
        })
        .collect();
    assert!(
        bad.is_empty(),
        "{} disagreements:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

const RHAT_METHODS: [(RhatMethod, &str); 5] = [
    (RhatMethod::Rank, "rhat_rank"),
    (RhatMethod::Bulk, "rhat_z_scale"),
    (RhatMethod::Folded, "rhat_folded"),
    (RhatMethod::Split, "rhat_split"),
    (RhatMethod::Identity, "rhat_identity"),
];

/// Rank-normalised split R-hat (`arviz_stats` method `"rank"`), its bulk (`"z_scale"`)
/// and folded halves, and the classic split and non-split R-hat, on every committed case
/// (iid, AR(1) with ρ = 0.5, 0.9, 0.99 and -0.7, different means, Student-t(2), Cauchy
/// with one wide chain, odd lengths, one chain, ties, 0/1 draws, 7-draw chains): each
/// within `REFERENCE_REL` of ArviZ.
#[test]
fn rhat_matches_arviz_on_the_committed_chains() {
    let (cases, _) = committed_cases();
    let mut rows = Vec::new();
    for case in &cases {
        for (method, key) in RHAT_METHODS {
            rows.push((
                format!("{} {key}", case.name),
                rhat(&case.chains, method).unwrap(),
                case.value(key),
            ));
        }
        rows.push((
            format!("{} split_rhat", case.name),
            split_rhat(&case.chains).unwrap(),
            case.value("rhat_rank"),
        ));
    }
    assert_all_agree(&rows);
}

/// Bulk, tail (5 % and 95 % quantiles), mean, sd and non-split ESS and the ESS of the
/// 5, 25, 50, 75 and 95 % quantiles on every committed case, within `REFERENCE_REL` of
/// ArviZ (which returns the draw count for a constant indicator: the 0/1 case's 95 %).
#[test]
fn ess_matches_arviz_on_the_committed_chains() {
    let (cases, probs) = committed_cases();
    let mut rows = Vec::new();
    for case in &cases {
        let c = &case.chains;
        for (method, key) in [
            (EssMethod::Bulk, "ess_bulk"),
            (EssMethod::Tail, "ess_tail"),
            (EssMethod::Mean, "ess_mean"),
            (EssMethod::Sd, "ess_sd"),
            (EssMethod::Identity, "ess_identity"),
        ] {
            rows.push((
                format!("{} {key}", case.name),
                ess(c, method).unwrap(),
                case.value(key),
            ));
        }
        for (name, ours, key) in [
            ("ess_bulk()", ess_bulk(c).unwrap(), "ess_bulk"),
            ("ess_tail()", ess_tail(c).unwrap(), "ess_tail"),
            ("ess_mean()", ess_mean(c).unwrap(), "ess_mean"),
            ("ess_sd()", ess_sd(c).unwrap(), "ess_sd"),
        ] {
            rows.push((format!("{} {name}", case.name), ours, case.value(key)));
        }
        for (i, &p) in probs.iter().enumerate() {
            rows.push((
                format!("{} ess_quantile({p})", case.name),
                ess_quantile(c, p).unwrap(),
                case.indexed("ess_quantile", i),
            ));
        }
    }
    assert_all_agree(&rows);
}

/// The MCSE of the mean, of the sd (the delta-method formula of arviz-stats 1.x and
/// posterior 1.4) and of the 5 .. 95 % quantiles (the Beta-quantile interval) on every
/// committed case, within `REFERENCE_REL` of ArviZ.
#[test]
fn mcse_matches_arviz_on_the_committed_chains() {
    let (cases, probs) = committed_cases();
    let mut rows = Vec::new();
    for case in &cases {
        let c = &case.chains;
        rows.push((
            format!("{} mcse_mean", case.name),
            mcse_mean(c).unwrap(),
            case.value("mcse_mean"),
        ));
        rows.push((
            format!("{} mcse_sd", case.name),
            mcse_sd(c).unwrap(),
            case.value("mcse_sd"),
        ));
        rows.push((
            format!("{} mcse(Mean)", case.name),
            mcse(c, McseMethod::Mean).unwrap(),
            case.value("mcse_mean"),
        ));
        rows.push((
            format!("{} mcse(Sd)", case.name),
            mcse(c, McseMethod::Sd).unwrap(),
            case.value("mcse_sd"),
        ));
        for (i, &p) in probs.iter().enumerate() {
            rows.push((
                format!("{} mcse_quantile({p})", case.name),
                mcse_quantile(c, p).unwrap(),
                case.indexed("mcse_quantile", i),
            ));
            rows.push((
                format!("{} mcse(Quantile({p}))", case.name),
                mcse(c, McseMethod::Quantile(p)).unwrap(),
                case.indexed("mcse_quantile", i),
            ));
        }
    }
    assert_all_agree(&rows);
}

/// `Diagnostics::of`, which shares the sorts and transforms between its fields, gives the
/// same values as the separate functions and as ArviZ.
#[test]
fn diagnostics_of_matches_arviz_on_the_committed_chains() {
    let (cases, _) = committed_cases();
    let mut rows = Vec::new();
    for case in &cases {
        let d = Diagnostics::of(&case.chains).unwrap();
        for (key, ours) in [
            ("mean", d.mean),
            ("sd", d.sd),
            ("rhat_rank", d.rhat),
            ("ess_bulk", d.ess_bulk),
            ("ess_tail", d.ess_tail),
            ("mcse_mean", d.mcse_mean),
            ("ess_sd", d.ess_sd),
            ("mcse_sd", d.mcse_sd),
        ] {
            rows.push((
                format!("{} Diagnostics::{key}", case.name),
                ours,
                case.value(key),
            ));
        }
    }
    assert_all_agree(&rows);
}

/// The cases whose value of the deliberately wrong `variant` misses ArviZ's `key` by more
/// than `REFERENCE_REL`.
fn caught(cases: &[Case], key: &str, variant: impl Fn(&Case) -> f64) -> Vec<String> {
    cases
        .iter()
        .filter(|c| !agrees(variant(c), c.value(key)))
        .map(|c| c.name.clone())
        .collect()
}

/// Negative control: Gelman-Rubin R-hat without the split (`RhatMethod::Identity`, itself
/// equal to ArviZ's `"identity"` method) in place of the rank-normalised split R-hat
/// misses the reference on every multi-chain case, and the within-chain drift of the
/// ρ = 0.99 chains is one of them.
#[test]
fn rhat_check_rejects_a_non_split_rhat() {
    let (cases, _) = committed_cases();
    let multi: Vec<Case> = cases.into_iter().filter(|c| c.chains.len() > 1).collect();
    let missed = caught(&multi, "rhat_rank", |c| {
        rhat(&c.chains, RhatMethod::Identity).unwrap()
    });
    assert_eq!(missed.len(), multi.len(), "caught only {missed:?}");
    assert!(missed.iter().any(|n| n == "ar1_rho0.99_4x1000"));
    // The wrong variant is a faithful implementation of another quantity.
    for c in &multi {
        assert!(agrees(
            rhat(&c.chains, RhatMethod::Identity).unwrap(),
            c.value("rhat_identity")
        ));
    }
}

/// Negative control: the folded R-hat folded at the median of the whole chains (as R's
/// `posterior` 1.4 does) instead of at the median of the split chains (ArviZ) is the same
/// for even lengths and misses the reference on odd-length cases.
#[test]
fn rhat_check_rejects_folding_at_the_median_of_the_whole_chains() {
    let (cases, _) = committed_cases();
    let whole_median_fold = |c: &Case| {
        let mut all: Vec<f64> = c.chains.iter().flatten().copied().collect();
        all.sort_by(f64::total_cmp);
        let n = all.len();
        let median = if n % 2 == 1 {
            all[n / 2]
        } else {
            (all[n / 2 - 1] + all[n / 2]) / 2.0
        };
        let folded: Vec<Vec<f64>> = c
            .chains
            .iter()
            .map(|ch| ch.iter().map(|v| (v - median).abs()).collect())
            .collect();
        // RhatMethod::Bulk is R̂(z(split(·))): of the folded draws, the folded R-hat with
        // the other median.
        rhat(&folded, RhatMethod::Bulk).unwrap()
    };
    let missed = caught(&cases, "rhat_folded", whole_median_fold);
    let odd: Vec<String> = cases
        .iter()
        .filter(|c| c.chains[0].len() % 2 == 1)
        .map(|c| c.name.clone())
        .collect();
    // Only odd lengths can differ, and do where the dropped middle draws move the median
    // (in the 4 x 201 case two fall on each side of it: the same median, the same value).
    assert!(missed.iter().all(|n| odd.contains(n)), "{missed:?}");
    for name in ["one_chain_trend_odd_1x301", "short_2x7"] {
        assert!(
            missed.iter().any(|n| n == name),
            "{name} not caught: {missed:?}"
        );
    }
}

/// Negative control: the bulk ESS without rank normalisation (the ESS of the raw split
/// draws, `EssMethod::Mean`) misses ArviZ's bulk ESS on every case, the heavy-tailed
/// Student-t(2) and Cauchy cases included.
#[test]
fn ess_check_rejects_a_bulk_ess_without_rank_normalisation() {
    let (cases, _) = committed_cases();
    let missed = caught(&cases, "ess_bulk", |c| {
        ess(&c.chains, EssMethod::Mean).unwrap()
    });
    for name in [
        "student_t2_4x300",
        "cauchy_scale_mismatch_4x300",
        "lognormal_8x100",
    ] {
        assert!(
            missed.iter().any(|n| n == name),
            "{name} not caught: {missed:?}"
        );
    }
    // Not caught, rightly: 0/1 draws (their rank normalisation is an affine map, to which
    // the ESS is invariant) and the antithetic and 7-draw cases (both values at the
    // 1/log10(N) floor).
    assert_eq!(missed.len(), cases.len() - 3, "caught only {missed:?}");
}

/// The ESS floor `τ̂ >= 1/log10(N)` binds on the antithetic AR(1) chains (ρ = -0.7,
/// `τ = 0.3/1.7 ≈ 0.18 < 1/log10(1000) = 1/3`): ArviZ's mean ESS is exactly
/// `N log10(N) = 3000`, and ours matches it; an ESS without the floor would report
/// `N / τ̂ ≈ 5700` and miss it by 90 %.
#[test]
fn ess_of_antithetic_chains_matches_arviz_at_the_n_log10_n_cap() {
    let (cases, _) = committed_cases();
    let case = cases
        .iter()
        .find(|c| c.name == "antithetic_ar1_rho-0.7_4x250")
        .unwrap();
    let n = case.total_draws() as f64;
    let cap = n * n.log10();
    assert!(
        agrees(cap, case.value("ess_mean")),
        "the floor binds in ArviZ"
    );
    assert!(agrees(ess_mean(&case.chains).unwrap(), cap));
    // The raw autocorrelation time: lag-1 autocorrelation of the pooled chains near -0.7.
    let rho1: f64 = {
        let (mut num, mut den) = (0.0, 0.0);
        for ch in &case.chains {
            let m = ch.iter().sum::<f64>() / ch.len() as f64;
            num += ch.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>();
            den += ch.iter().map(|v| (v - m) * (v - m)).sum::<f64>();
        }
        num / den
    };
    let unfloored = n * (1.0 - rho1) / (1.0 + rho1);
    assert!(!agrees(unfloored, case.value("ess_mean")) && unfloored > 1.5 * cap);
}

/// Negative control: the MCSE of the sd of ArviZ 0.x and posterior < 1.4,
/// `sd · sqrt(e (1 - 1/ESS)^(ESS-1) - 1)` with `ESS = min(ess_mean(x), ess_mean(x²))`,
/// misses the delta-method MCSE of arviz-stats 1.x on every case but the 0/1 one.
#[test]
fn mcse_sd_check_rejects_the_arviz_0x_formula() {
    let (cases, _) = committed_cases();
    let old = |c: &Case| {
        let sq: Vec<Vec<f64>> = c
            .chains
            .iter()
            .map(|ch| ch.iter().map(|v| v * v).collect())
            .collect();
        let e = ess_mean(&c.chains).unwrap().min(ess_mean(&sq).unwrap());
        let sd = Diagnostics::of(&c.chains).unwrap().sd;
        sd * (std::f64::consts::E * (1.0 - 1.0 / e).powf(e - 1.0) - 1.0).sqrt()
    };
    let missed = caught(&cases, "mcse_sd", old);
    assert!(missed.len() >= cases.len() - 1, "caught only {missed:?}");
}

/// Negative control: the MCSE of a quantile with the ESS of the mean in place of the
/// quantile's own ESS (the interval `Beta⁻¹(0.16, 0.84; ESS p + 1, ESS (1 - p) + 1)`
/// indexes the sorted draws) misses ArviZ on most cases and quantiles.
#[test]
fn mcse_quantile_check_rejects_the_ess_of_the_mean() {
    let (cases, probs) = committed_cases();
    let mut missed = 0;
    let mut total = 0;
    for c in &cases {
        let e = ess_mean(&c.chains).unwrap();
        let mut all: Vec<f64> = c.chains.iter().flatten().copied().collect();
        all.sort_by(f64::total_cmp);
        let s = all.len() as f64;
        for (i, &p) in probs.iter().enumerate() {
            use statrs::distribution::{Beta, ContinuousCDF};
            let b = Beta::new(e * p + 1.0, e * (1.0 - p) + 1.0).unwrap();
            let lo = (b.inverse_cdf(0.1586553) * s - 1.0).max(0.0).floor() as usize;
            let hi = (b.inverse_cdf(0.8413447) * s - 1.0).min(s - 1.0).ceil() as usize;
            let wrong = (all[hi] - all[lo]) / 2.0;
            total += 1;
            if !agrees(wrong, c.indexed("mcse_quantile", i)) {
                missed += 1;
            }
        }
    }
    assert!(missed * 2 > total, "caught {missed} of {total}");
}

/// `WorstDiagnostics` over all committed cases is the largest R-hat and the smallest bulk
/// and tail ESS of ArviZ's values; a NaN R-hat (constant draws) makes the worst R-hat NaN
/// rather than being skipped by `f64::max`.
#[test]
fn worst_over_the_committed_cases_is_the_largest_rhat_and_the_smallest_bulk_and_tail_ess() {
    let (cases, _) = committed_cases();
    let mut worst: Option<WorstDiagnostics> = None;
    for c in &cases {
        let d = Diagnostics::of(&c.chains).unwrap();
        worst = Some(match worst {
            None => WorstDiagnostics::of(&d),
            Some(w) => w.include(&d),
        });
    }
    let w = worst.unwrap();
    let fold = |key: &str, f: fn(f64, f64) -> f64, start: f64| {
        cases.iter().map(|c| c.value(key)).fold(start, f)
    };
    assert!(agrees(
        w.max_rhat,
        fold("rhat_rank", f64::max, f64::NEG_INFINITY)
    ));
    assert!(agrees(
        w.min_ess_bulk,
        fold("ess_bulk", f64::min, f64::INFINITY)
    ));
    assert!(agrees(
        w.min_ess_tail,
        fold("ess_tail", f64::min, f64::INFINITY)
    ));
    assert!(
        w.min_ess_tail != w.min_ess_bulk,
        "the tail minimum is its own"
    );
    let constant = Diagnostics::of(&[vec![1.0; 8], vec![1.0; 8]]).unwrap();
    assert!(constant.rhat.is_nan());
    let with_constant = w.include(&constant);
    assert!(with_constant.max_rhat.is_nan());
    // ArviZ's ESS of constant draws is their count (16).
    assert_eq!(with_constant.min_ess_bulk, w.min_ess_bulk.min(16.0));
    assert_eq!(with_constant.min_ess_tail, w.min_ess_tail.min(16.0));
}

/// The second implementation, R's `posterior` 1.4.0 (`tests/data/diagnostics/posterior.R`,
/// `reference_posterior.json`), agrees with ours to `REFERENCE_REL` on every quantity of
/// every committed case except exactly the documented differences of definition (module
/// documentation of `track_mcmc::diagnostics`): its ESS of the sd is that of `|x - mean|`
/// (all cases but the 0/1 one, where that is an affine map of `(x - mean)²`), its ESS of a constant indicator is NA where ArviZ's is the draw count (the
/// 0/1 case's 75 % and 95 % quantiles and so its tail ESS), and with split halves of 3
/// draws its Geyer sum counts `ρ̂_0` twice (R's `1:0`), so every ESS and MCSE of the
/// 7-draw case differs.
#[test]
fn diagnostics_match_r_posterior_except_where_its_definitions_differ() {
    let (cases, probs) = committed_cases();
    let posterior: serde_json::Value =
        serde_json::from_str(include_str!("data/diagnostics/reference_posterior.json")).unwrap();
    let refs = posterior["cases"].as_array().unwrap();
    let mut differ = Vec::new();
    let mut expected = Vec::new();
    for case in &cases {
        let r = refs
            .iter()
            .find(|r| r["name"] == case.name.as_str())
            .unwrap();
        let c = &case.chains;
        let d = Diagnostics::of(c).unwrap();
        let mut rows = vec![
            ("mean", d.mean, r["mean"].as_f64()),
            ("sd", d.sd, r["sd"].as_f64()),
            ("rhat", d.rhat, r["rhat"].as_f64()),
            ("ess_bulk", d.ess_bulk, r["ess_bulk"].as_f64()),
            ("ess_tail", d.ess_tail, r["ess_tail"].as_f64()),
            ("ess_mean", ess_mean(c).unwrap(), r["ess_mean"].as_f64()),
            ("ess_sd", d.ess_sd, r["ess_sd"].as_f64()),
            ("mcse_mean", d.mcse_mean, r["mcse_mean"].as_f64()),
            ("mcse_sd", d.mcse_sd, r["mcse_sd"].as_f64()),
        ];
        for (i, &p) in probs.iter().enumerate() {
            let key: &'static str = ["q05", "q25", "q50", "q75", "q95"][i];
            rows.push((
                key,
                ess_quantile(c, p).unwrap(),
                r["ess_quantile"][i].as_f64(),
            ));
            rows.push((
                key,
                mcse_quantile(c, p).unwrap(),
                r["mcse_quantile"][i].as_f64(),
            ));
        }
        for (key, ours, theirs) in rows {
            let theirs = theirs.unwrap_or(f64::NAN);
            let what = format!("{} {key}", case.name);
            if !agrees(ours, theirs) {
                differ.push(what.clone());
            }
            // For 0/1 draws |x - m| and (x - m)² are affine maps of each other: the same ESS.
            let documented = (key == "ess_sd" && case.name != "bernoulli_4x250")
                || (case.name == "short_2x7" && !matches!(key, "mean" | "sd" | "rhat"))
                || (case.name == "bernoulli_4x250" && theirs.is_nan());
            if documented {
                expected.push(what);
            }
        }
    }
    assert_eq!(differ, expected);
    assert!(
        expected.len() > cases.len(),
        "the differences are exercised"
    );
}

//! The planner fed by the exact posterior predictive versus by the UKF forecast on the
//! 60 m close pass (issue 17; `mission::close_pass`, `docs/model/track-mcmc.md`, "The
//! planner on a close pass").
//!
//! Fast: the exact predictive's scenarios have the moments of the sampler's draws
//! propagated by the linear dynamics (the oracle: the closed form `T^h m`,
//! `T^h P T^hᵀ + Σ T^j Q T^jᵀ` of the draws' own mean and covariance), and a predictive
//! that forgets the process noise fails the same check. Heavy (`#[ignore]`): the
//! documented figure, re-run.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use mission::close_pass::{ClosePassStudy, Rival, exact_predictive, run_study};
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{Forecast, LinearGaussian, simulate_observed};

/// Two-sided z for 4 H means + 10 H covariance entries at H = 6 (84 comparisons) at a
/// family-wise level of 1e-3, Bonferroni: `Φ⁻¹(1 - 1e-3 / 168) = 4.38`; rounded up.
const Z: f64 = 4.5;

fn mean_cov(xs: &[Vector4<f64>]) -> (Vector4<f64>, Matrix4<f64>) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<Vector4<f64>>() / n;
    let c = xs
        .iter()
        .map(|x| (x - m) * (x - m).transpose())
        .sum::<Matrix4<f64>>()
        / (n - 1.0);
    (m, c)
}

/// The largest z-score of `forecast`'s marginals against the closed-form propagation of
/// the draws' moments. The ensemble mean at `h` minus `T^h m` is the mean of the
/// propagated noise, exactly `N(0, Q_h / N)` given the draws; the covariance's error
/// (the sample covariance of the noise and its cross terms with the draws) has sd at
/// most `sqrt(2 C_ii C_jj / N)` with `C` the closed-form covariance (Isserlis).
fn worst_z(
    dynamics: &LinearGaussian<f64, 4, 2>,
    draws: &[Vector4<f64>],
    forecast: &Forecast<f64, 4>,
) -> f64 {
    let (m, p) = mean_cov(draws);
    let n = draws.len() as f64;
    let t = dynamics.transition();
    let q = dynamics.process_cov();
    let (mut tm, mut a, mut qh) = (m, p, Matrix4::<f64>::zeros());
    let mut worst: f64 = 0.0;
    for h in 1..=forecast.horizon() {
        tm = t * tm;
        a = t * a * t.transpose();
        qh = t * qh * t.transpose() + q;
        let c = a + qh;
        let g = forecast.marginal(h).unwrap();
        for i in 0..4 {
            worst = worst.max((g.mean[i] - tm[i]).abs() / (qh[(i, i)] / n).sqrt());
            for j in i..4 {
                let sd = (2.0 * c[(i, i)] * c[(j, j)] / n).sqrt();
                worst = worst.max((g.cov[(i, j)] - c[(i, j)]).abs() / sd);
            }
        }
    }
    worst
}

/// The obvious wrong predictive: the draws carried by `T` alone (the process noise
/// forgotten).
fn without_noise(
    dynamics: &LinearGaussian<f64, 4, 2>,
    draws: &[Vector4<f64>],
    horizon: usize,
) -> Forecast<f64, 4> {
    let paths: Vec<Vec<Vector4<f64>>> = draws
        .iter()
        .map(|x0| {
            let mut x = *x0;
            (0..horizon)
                .map(|_| {
                    x = dynamics.transition() * x;
                    x
                })
                .collect()
        })
        .collect();
    Forecast::from_paths(10, &paths).unwrap()
}

/// The exact sampler's draws of `x_10` on the 60 m pass (400 kept sweeps), each used 10
/// times (4000 paths: the propagation noise is independent per path, so the oracle's
/// bounds hold as stated, and tighter). Power of the control: at `h = 1` the velocity's
/// variance misses `Q_vv ≈ 0.95 m²/s²` against a bound of `4.5 sqrt(2/4000) C_vv ≈
/// 0.1 C_vv`, caught for any posterior velocity variance below about 8 m²/s² (measured
/// here well below: the control's z is printed and asserted above 2 Z).
#[test]
fn exact_predictive_moments_match_the_draws_propagated_in_closed_form() {
    let study = ClosePassStudy {
        kept: 400,
        ..ClosePassStudy::default()
    };
    let (dynamics, radar, prior) = study.target().unwrap();
    let sim = simulate_observed(
        &&dynamics,
        &radar,
        &prior,
        study.present,
        &mut ChaCha8Rng::seed_from_u64(7),
    )
    .unwrap();
    let draws = study
        .present_draws(&sim.fixes, &mut ChaCha8Rng::seed_from_u64(8))
        .unwrap();
    assert_eq!(draws.len(), 400);
    let tiled: Vec<Vector4<f64>> = (0..10).flat_map(|_| draws.iter().copied()).collect();
    let f = exact_predictive(
        &dynamics,
        &tiled,
        study.present,
        study.horizon,
        &mut ChaCha8Rng::seed_from_u64(9),
    )
    .unwrap();
    assert_eq!(f.ensemble_size(), Some(4000));
    assert_eq!(f.horizon(), study.horizon);
    let good = worst_z(&dynamics, &tiled, &f);
    let bad = worst_z(
        &dynamics,
        &tiled,
        &without_noise(&dynamics, &tiled, study.horizon),
    );
    eprintln!("worst z: exact predictive {good:.2}, without process noise {bad:.2}");
    assert!(
        good < Z,
        "the exact predictive's moments are off: z = {good}"
    );
    assert!(
        bad > 2.0 * Z,
        "the noise-free predictive was not caught: z = {bad}"
    );
}

/// The truth judge can fail: a deliberately poor rival, the UKF's forecast with its
/// present east position moved back by 3 sds (the plan aims some 30 m behind the target,
/// against a closest-drone kernel of 15 m), loses to the exact-predictive plan under the
/// truth judge by more than 2 paired SEs over 48 passes (the SE from the passes' spread,
/// so it holds for the process, not only for these passes). The fresh judge is off (no
/// second chain) and the chains are short (50 + 300 sweeps) to keep this fast (about 5 s
/// in the test profile). Power, as measured: difference 0.088 ± 0.029 (3.1 SE; 37 of 48
/// passes positive). Not every poor forecast loses here: the same shift *forwards*
/// (leading the target, which the drones reach only late in the 6-step plan) gave
/// +0.007 ± 0.015 and a 3-sd shift north +0.013 ± 0.017, not caught; the per-pass
/// differences are heavy-tailed (many passes near 0, where no drone comes close).
const PASSES_CONTROL: usize = 48;

#[test]
fn the_truth_judge_catches_a_forecast_shifted_by_three_sds() {
    let study = ClosePassStudy {
        warmup: 50,
        kept: 300,
        fresh_scenarios: 0,
        truth_continuations: 1000,
        rival: Rival::UkfShifted { sds: -3.0 },
        ..ClosePassStudy::default()
    };
    let r = run_study(&study, PASSES_CONTROL, 1_700).unwrap();
    assert!(r.fresh().is_none());
    let v = r.truth();
    eprintln!(
        "truth judge, UKF shifted back by 3 sds: exact {:.4}, rival {:.4}, difference {:.4} ± {:.4}, \
         positive {} of {}",
        v.exact, v.rival, v.mean_difference, v.std_error, v.positive, v.passes
    );
    for p in &r.passes {
        eprintln!(
            "  seed {} diff {:.4} ± {:.4}",
            p.seed,
            p.truth.difference(),
            p.truth.paired_std_error
        );
    }
    assert!(
        v.mean_difference > 2.0 * v.std_error && v.mean_difference > 0.0,
        "the shifted forecast was not caught: {} ± {}",
        v.mean_difference,
        v.std_error
    );
}

/// The documented figures (`docs/model/track-mcmc.md`, "The planner on a close pass"):
/// over `PASSES` passes with seeds `SEED..`, the mean of `exact - ukf` of the expected
/// utility and its paired standard error, by the fresh judge (an independent exact
/// predictive) and by the truth judge (continuations of the true `x_n`).
const PASSES: usize = 100;
const SEED: u64 = 17_000;
const DOC_FRESH_DIFFERENCE: f64 = 0.0066;
const DOC_FRESH_STD_ERROR: f64 = 0.0019;
const DOC_TRUTH_DIFFERENCE: f64 = 0.0097;
const DOC_TRUTH_STD_ERROR: f64 = 0.0065;

/// Re-runs the documented study and finds both judges' figures within one standard error
/// (it is deterministic given the seeds, so in practice equal to the printed digits).
/// `cargo test -p mission --test close_pass_planner -- --ignored --nocapture`.
#[test]
#[ignore = "the whole study: about 40 s in the test profile on 2 cores"]
fn the_documented_planner_difference_is_reproduced_within_its_standard_error() {
    let r = run_study(&ClosePassStudy::default(), PASSES, SEED).unwrap();
    let fresh = r.fresh().unwrap();
    let truth = r.truth();
    for (name, v) in [("fresh", fresh), ("truth", truth)] {
        eprintln!(
            "passes {}: {name} judge: E[U] exact-predictive plan {:.4}, UKF plan {:.4}, \
             difference {:.4} ± {:.4} (paired SE); positive passes {} of {}",
            v.passes, v.exact, v.rival, v.mean_difference, v.std_error, v.positive, v.passes
        );
    }
    for p in &r.passes {
        let f = p.fresh.unwrap();
        eprintln!(
            "  seed {} fresh {:.4} ± {:.4}, truth {:.4} ± {:.4}",
            p.seed,
            f.difference(),
            f.paired_std_error,
            p.truth.difference(),
            p.truth.paired_std_error
        );
    }
    assert!(
        (fresh.mean_difference - DOC_FRESH_DIFFERENCE).abs() <= DOC_FRESH_STD_ERROR,
        "fresh {} ± {}",
        fresh.mean_difference,
        fresh.std_error
    );
    assert!(
        (truth.mean_difference - DOC_TRUTH_DIFFERENCE).abs() <= DOC_TRUTH_STD_ERROR,
        "truth {} ± {}",
        truth.mean_difference,
        truth.std_error
    );
}

/// The truth judge alone over more passes (`TRUTH_PASSES`, seeds `SEED..`; no fresh
/// judge, so no second chain): its first `PASSES` passes are those of the documented
/// study (the fresh judge's streams are separate), checked exactly, and the mean paired
/// difference is the documented `DOC_TRUTH_LONG_*` within one SE.
/// `cargo test -p mission --test close_pass_planner -- --ignored --nocapture truth_judge_over`.
const TRUTH_PASSES: usize = 2000;
const DOC_TRUTH_LONG_DIFFERENCE: f64 = 0.0096;
const DOC_TRUTH_LONG_STD_ERROR: f64 = 0.0022;

#[test]
#[ignore = "the truth judge over 2000 passes: about 11 minutes in the test profile on the shared 2 cores"]
fn truth_judge_over_more_passes() {
    let study = ClosePassStudy {
        fresh_scenarios: 0,
        ..ClosePassStudy::default()
    };
    let r = run_study(&study, TRUTH_PASSES, SEED).unwrap();
    let first = mission::close_pass::StudyResult {
        passes: r.passes[..PASSES].to_vec(),
    }
    .truth();
    let v = r.truth();
    eprintln!(
        "passes {}: truth judge: E[U] exact-predictive plan {:.4}, UKF plan {:.4}, \
         difference {:.4} ± {:.4} (paired SE); positive passes {} of {}; first {PASSES}: \
         {:.4} ± {:.4}",
        v.passes,
        v.exact,
        v.rival,
        v.mean_difference,
        v.std_error,
        v.positive,
        v.passes,
        first.mean_difference,
        first.std_error
    );
    assert!(
        (first.mean_difference - DOC_TRUTH_DIFFERENCE).abs() < 5e-5,
        "the first {PASSES} passes differ from the documented study: {}",
        first.mean_difference
    );
    assert!(
        (v.mean_difference - DOC_TRUTH_LONG_DIFFERENCE).abs() <= DOC_TRUTH_LONG_STD_ERROR,
        "{} ± {}",
        v.mean_difference,
        v.std_error
    );
}

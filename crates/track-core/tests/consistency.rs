//! Statistical consistency over seeded Monte Carlo runs, and numerical health over long
//! runs.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use nalgebra::{DMatrix, Matrix2, Matrix4, SymmetricEigen, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ConsistencyCheck, ContinuousModel, CovarianceUpdate, Fix, Gaussian, KalmanFilter,
    LinearGaussian, chi_square_interval, nees, position_observation, simulate,
};

fn paper_model(q: f64) -> LinearGaussian<f64, 4, 2> {
    let target = ContinuousModel::viscous(0.1, q).unwrap();
    LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap()
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(0.0, 0.0, 3.0, -1.0),
        Matrix4::from_diagonal(&Vector4::new(50.0, 50.0, 4.0, 4.0)),
    )
    .unwrap()
}

/// Runs `runs` seeded tracks of `n` steps simulated from `truth` and filtered by `filter`;
/// returns (NEES at the chosen steps, per run) and the NIS of every step of every run.
fn monte_carlo(
    truth: &LinearGaussian<f64, 4, 2>,
    filter: &LinearGaussian<f64, 4, 2>,
    runs: usize,
    n: usize,
    steps: &[usize],
    seed: u64,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let kf = KalmanFilter::new(filter);
    let mut nees_at = vec![Vec::with_capacity(runs); steps.len()];
    let mut nis = Vec::with_capacity(runs * n);
    for _ in 0..runs {
        let sim = simulate(&truth, &prior(), n, &mut rng).unwrap();
        let out = kf.filter(&prior(), &sim.fixes).unwrap();
        for (i, &k) in steps.iter().enumerate() {
            nees_at[i].push(nees(&out.filtered[k - 1], &sim.states[k - 1]).unwrap());
        }
        nis.extend_from_slice(&out.nis);
    }
    (nees_at, nis)
}

// Bounds. Under the model, the NEES of x_{k|k} at a fixed step over independent runs is
// χ²(4) each, so the sum over R runs is χ²(4R); the innovations are white, so the NIS of
// all steps of all runs sum to χ²(2 R n). Four NEES checks and one NIS check are made:
// each at two-sided level 1 - 0.001/5 (Bonferroni), so a correct filter fails this test
// with probability below 0.001 for a fresh seed (and never for the fixed one).
const CONFIDENCE: f64 = 1.0 - 0.001 / 5.0;
const STEPS: [usize; 4] = [1, 10, 50, 100];

/// A matched filter's NEES (4 steps) and NIS lie in their chi-square intervals. Power of
/// each check against a covariance whose sd is 20 % too wide or narrow: above 0.999
/// (computed exactly by `nees_power`; the controls are
/// `nees_and_nis_bounds_reject_a_filter_twenty_percent_too_wide_or_narrow` and
/// `nees_bounds_reject_a_filter_with_wrong_process_noise`).
#[test]
fn nees_and_nis_lie_within_chi_square_bounds_for_a_matched_filter() {
    let model = paper_model(0.5);
    let (nees_at, nis) = monte_carlo(&model, &model, 200, 100, &STEPS, 2024);
    for (k, values) in STEPS.iter().zip(&nees_at) {
        let check = ConsistencyCheck::new(values, 4.0, CONFIDENCE).unwrap();
        assert!(check.is_consistent(), "NEES at step {k}: {check:?}");
    }
    let check = ConsistencyCheck::new(&nis, 2.0, CONFIDENCE).unwrap();
    assert!(check.is_consistent(), "NIS: {check:?}");
}

#[test]
fn nees_bounds_reject_a_filter_with_wrong_process_noise() {
    // The same bounds detect a filter that believes q is 25 times smaller than it is.
    let truth = paper_model(0.5);
    let wrong = paper_model(0.02);
    let (nees_at, nis) = monte_carlo(&truth, &wrong, 200, 100, &STEPS, 2024);
    let late = ConsistencyCheck::new(&nees_at[3], 4.0, CONFIDENCE).unwrap();
    assert!(!late.is_consistent() && late.mean > late.upper, "{late:?}");
    let check = ConsistencyCheck::new(&nis, 2.0, CONFIDENCE).unwrap();
    assert!(!check.is_consistent(), "{check:?}");
}

/// The power of the NEES check at one step (`R` runs, `dof` each) against a filter whose
/// covariance is `c²` times the right one (its sd `c` times): its NEES is the right one
/// over `c²`, so `R · mean ~ χ²(R dof) / c²` and the power is
/// `P(χ²(R dof) < c² R lo) + P(χ²(R dof) > c² R hi)`, exact.
fn nees_power(c: f64, runs: usize, dof: f64, confidence: f64) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    let (lo, hi) = chi_square_interval(dof, runs, confidence).unwrap();
    let chi = ChiSquared::new(dof * runs as f64).unwrap();
    let r = runs as f64;
    chi.cdf(c * c * r * lo) + chi.sf(c * c * r * hi)
}

/// The negative controls of `nees_and_nis_lie_within_chi_square_bounds_for_a_matched_filter`
/// against a covariance error of 20 % in sd: the same runs' NEES and NIS as a filter 1.2x
/// too wide (statistics / 1.44) or 0.8x too narrow (statistics / 0.64) would report them
/// must each fail every check. Power of each check (`nees_power`, 200 runs, `χ²(800)` for a
/// NEES step, `χ²(40000)` for the NIS): above 0.999 against both errors (0.9998 for a NEES
/// step 1.2x too wide), asserted.
#[test]
fn nees_and_nis_bounds_reject_a_filter_twenty_percent_too_wide_or_narrow() {
    let model = paper_model(0.5);
    let (nees_at, nis) = monte_carlo(&model, &model, 200, 100, &STEPS, 2024);
    for c in [1.2, 0.8] {
        let p_nees = nees_power(c, 200, 4.0, CONFIDENCE);
        let p_nis = nees_power(c, nis.len(), 2.0, CONFIDENCE);
        println!("c = {c}: power of a NEES check {p_nees:.6}, of the NIS check {p_nis:.6}");
        assert!(p_nees > 0.999 && p_nis > 0.999);
        let scaled = |v: &[f64]| v.iter().map(|x| x / (c * c)).collect::<Vec<_>>();
        for (k, values) in STEPS.iter().zip(&nees_at) {
            let check = ConsistencyCheck::new(&scaled(values), 4.0, CONFIDENCE).unwrap();
            assert!(
                !check.is_consistent(),
                "c = {c}, NEES at step {k} passed: {check:?}"
            );
        }
        let check = ConsistencyCheck::new(&scaled(&nis), 2.0, CONFIDENCE).unwrap();
        assert!(!check.is_consistent(), "c = {c}, NIS passed: {check:?}");
    }
}

#[test]
fn nis_check_counts_only_observed_components() {
    // Lost fixes (0 dof) are left out and partial fixes count 1 dof: Σ NIS ~ χ²(Σ dof).
    let model = paper_model(0.5);
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let kf = KalmanFilter::new(&model);
    let mut nis = vec![];
    let mut dofs = vec![];
    for _ in 0..100 {
        let mut sim = simulate(&&model, &prior(), 50, &mut rng).unwrap();
        for (k, f) in sim.fixes.iter_mut().enumerate() {
            if k % 3 == 0 {
                *f = Fix::missing();
            } else if k % 3 == 1 {
                *f = Fix::partial([None, f.get(1)]);
            }
        }
        let out = kf.filter(&prior(), &sim.fixes).unwrap();
        assert!(ConsistencyCheck::of_nis(&out, 0.5).is_ok());
        nis.extend_from_slice(&out.nis);
        dofs.extend_from_slice(&out.observed);
    }
    // One check at level 1 - 1e-4.
    let check = ConsistencyCheck::with_dofs(&nis, &dofs, 1.0 - 1e-4).unwrap();
    assert!(check.is_consistent(), "{check:?}");
    assert_eq!(check.count, 100 * (50 - 17));
    // Treating every statistic as 2 dof (the mistake this API prevents) fails.
    let wrong = ConsistencyCheck::new(&nis, 2.0, 1.0 - 1e-4).unwrap();
    assert!(!wrong.is_consistent(), "{wrong:?}");
}

#[test]
fn chi_square_interval_matches_tabulated_quantiles() {
    // χ²(4): 2.5% = 0.484419, 97.5% = 11.143287 (Abramowitz & Stegun table 26.8).
    let (lo, hi) = chi_square_interval(4.0, 1, 0.95).unwrap();
    assert!(
        (lo - 0.484419).abs() < 1e-5 && (hi - 11.143287).abs() < 1e-5,
        "{lo} {hi}"
    );
    // Averages of 50 χ²(2): [χ²(100) 0.5%, 99.5%] / 50 = [67.3276, 140.1695] / 50.
    let (lo, hi) = chi_square_interval(2.0, 50, 0.99).unwrap();
    assert!(
        (lo - 67.3276 / 50.0).abs() < 1e-4 && (hi - 140.1695 / 50.0).abs() < 1e-4,
        "{lo} {hi}"
    );
    assert!(chi_square_interval(0.0, 1, 0.9).is_err());
    assert!(chi_square_interval(2.0, 0, 0.9).is_err());
    assert!(chi_square_interval(2.0, 1, 1.0).is_err());
}

fn min_eigen(m: &Matrix4<f64>) -> f64 {
    SymmetricEigen::new(DMatrix::from_fn(4, 4, |i, j| m[(i, j)]))
        .eigenvalues
        .min()
}

fn assert_healthy(cov: &Matrix4<f64>, what: &str, k: usize) {
    assert!(cov.iter().all(|x| x.is_finite()), "{what} {k} not finite");
    assert_eq!(*cov, cov.transpose(), "{what} {k} not exactly symmetric");
    let scale = cov.amax();
    assert!(
        min_eigen(cov) >= -1e-12 * scale,
        "{what} {k}: min eigenvalue {} (scale {scale})",
        min_eigen(cov)
    );
}

#[test]
fn covariances_stay_symmetric_psd_over_1e5_steps_with_tiny_r_and_huge_prior() {
    // 1 mm radar noise, a prior of 10 km standard deviation, 10^5 steps; also with no
    // process noise at all on the positions' direction (q tiny).
    for q in [0.5, 1e-8] {
        let target = ContinuousModel::viscous(0.05, q).unwrap();
        let model = LinearGaussian::from_continuous(
            &target,
            0.5,
            position_observation().unwrap(),
            Matrix2::identity() * 1e-6,
        )
        .unwrap();
        let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 1e8).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let n = 100_000;
        let mut sim = simulate(&&model, &prior, n, &mut rng).unwrap();
        // Lose every 7th fix and the second component of every 5th.
        for (k, f) in sim.fixes.iter_mut().enumerate() {
            if k % 7 == 3 {
                *f = Fix::missing();
            } else if k % 5 == 1 {
                *f = Fix::partial([f.get(0), None]);
            }
        }
        let kf = KalmanFilter::new(&model);
        let out = kf.filter(&prior, &sim.fixes).unwrap();
        for (k, (p, f)) in out.predicted.iter().zip(&out.filtered).enumerate() {
            assert_healthy(&p.cov, "predicted", k);
            assert_healthy(&f.cov, "filtered", k);
        }
        let smoothed = kf.smooth(&out).unwrap();
        for (k, s) in smoothed.states.iter().enumerate() {
            assert_healthy(&s.cov, "smoothed", k);
        }
        // The estimates still track: the final position error is within a few mm.
        let err = (out.filtered[n - 1].mean - sim.states[n - 1])
            .fixed_rows::<2>(0)
            .norm();
        assert!(err < 0.01, "final position error {err} m (q = {q})");
    }
}

#[test]
fn joseph_update_is_accurate_where_the_short_form_cancels() {
    // One fix of 1 mm noise on a prior of 10 km: the exact posterior position variance is
    // P R / (P + R) ≈ R. The short form P - K S Kᵀ subtracts two numbers of 1e8 to get
    // 1e-6 and keeps only ~2 digits; Joseph's (1 - K)² P + K² R keeps them all.
    let target = ContinuousModel::uniform_motion(0.5).unwrap();
    let r = 1e-6;
    let model = LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * r,
    )
    .unwrap();
    let p = 1e8;
    let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * p).unwrap();
    let fix = Fix::full(nalgebra::Vector2::new(3.0, -4.0));
    let exact = p * r / (p + r);
    let joseph = KalmanFilter::new(&model).update(&prior, &fix).unwrap();
    let short = KalmanFilter::new(&model)
        .with_covariance_update(CovarianceUpdate::Standard)
        .update(&prior, &fix)
        .unwrap();
    let rel = |v: f64| ((v - exact) / exact).abs();
    assert!(
        rel(joseph.posterior.cov[(0, 0)]) < 1e-9,
        "Joseph {}",
        joseph.posterior.cov[(0, 0)]
    );
    assert!(
        rel(short.posterior.cov[(0, 0)]) > 1e-4,
        "short {}",
        short.posterior.cov[(0, 0)]
    );
}

#[test]
fn joseph_upper_update_is_accurate_where_the_short_form_cancels() {
    // As `joseph_update_is_accurate_where_the_short_form_cancels`, for
    // `CovarianceUpdate::JosephUpper` (the short form there is the negative control):
    // `L P - F Kᵀ` subtracts the same rounded `L P` twice, so its rounding cancels.
    let target = ContinuousModel::uniform_motion(0.5).unwrap();
    let r: f64 = 1e-6;
    let p: f64 = 1e8;
    let exact = p * r / (p + r);
    for general in [false, true] {
        let model = LinearGaussian::from_continuous(
            &target,
            1.0,
            position_observation().unwrap(),
            Matrix2::identity() * r,
        )
        .unwrap();
        let model = if general {
            model.without_structure()
        } else {
            model
        };
        let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * p).unwrap();
        let fix = Fix::full(nalgebra::Vector2::new(3.0, -4.0));
        let upper = KalmanFilter::new(&model)
            .with_covariance_update(CovarianceUpdate::JosephUpper)
            .update(&prior, &fix)
            .unwrap();
        let v = upper.posterior.cov[(0, 0)];
        assert!(((v - exact) / exact).abs() < 1e-9, "general {general}: {v}");
    }
}

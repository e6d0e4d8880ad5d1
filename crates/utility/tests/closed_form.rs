//! Closed forms against each other and against Monte Carlo within its sampling error.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::poisson_quantile;
use common::tolerance::{CLOSED_FORMS, INDEPENDENT_QUADRATURE, MC_Z, ONE_D_LIMIT_AT_100, TEXTBOOK};
use libm::erf;
use nalgebra::{
    Cholesky, Matrix2, Matrix2x4, Matrix3, Matrix4, SMatrix, SVector, Vector2, Vector3, Vector4,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use track_core::{ContinuousModel, Gaussian, KalmanFilter, LinearGaussian};
use utility::closed_form::{
    ball_probability_isotropic, disc_probability, expected_count, gaussian_kernel_expectation,
};
use utility::{
    ClosestDrone, Discount, Error, Evaluator, Kernel, RadiusTiers, Scenarios, Strategy,
    TierSettings,
};

fn draws<const D: usize>(
    mean: &SVector<f64, D>,
    cov: &SMatrix<f64, D, D>,
    n: usize,
    seed: u64,
) -> Vec<SVector<f64, D>> {
    let l = Cholesky::new(*cov).unwrap().l();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| mean + l * SVector::<f64, D>::from_fn(|_, _| StandardNormal.sample(&mut rng)))
        .collect()
}

/// A binomial proportion's z-score against `p`.
fn z_binomial(hits: usize, n: usize, p: f64) -> f64 {
    (hits as f64 / n as f64 - p) / (p * (1.0 - p) / n as f64).sqrt()
}

#[test]
fn isotropic_series_has_the_textbook_central_values() {
    // D = 2, centred: Rayleigh, 1 - exp(-r²/2σ²).
    for r in [0.1, 1.0, 2.5, 6.0] {
        let p = ball_probability_isotropic::<2>(0.0, 1.0, r).unwrap();
        assert!((p - (1.0 - (-0.5 * r * r).exp())).abs() < TEXTBOOK);
    }
    // D = 1, centred: erf(r / (σ sqrt 2)).
    let p = ball_probability_isotropic::<1>(0.0, 2.0, 3.0).unwrap();
    assert!((p - erf(1.5 / 2f64.sqrt())).abs() < TEXTBOOK);
    // D = 1, off-centre: Φ((r - δ)/σ) - Φ((-r - δ)/σ).
    let phi = |x: f64| 0.5 * (1.0 + erf(x / 2f64.sqrt()));
    let p = ball_probability_isotropic::<1>(1.3, 0.7, 2.0).unwrap();
    assert!((p - (phi((2.0 - 1.3) / 0.7) - phi((-2.0 - 1.3) / 0.7))).abs() < CLOSED_FORMS);
    // D = 3, centred: Maxwell, erf(x/√2) - sqrt(2/π) x e^{-x²/2}.
    let x: f64 = 1.7;
    let maxwell =
        erf(x / 2f64.sqrt()) - (2.0 / std::f64::consts::PI).sqrt() * x * (-0.5 * x * x).exp();
    assert!((ball_probability_isotropic::<3>(0.0, 1.0, x).unwrap() - maxwell).abs() < TEXTBOOK);
}

/// Reference values of the noncentral chi-square distribution function, computed with
/// mpmath 1.3 at 40 digits by its Poisson-mixture series (`mp.gammainc(D/2 + j, 0, x/2,
/// regularized=True)` summed with `mp.nsum`).
#[allow(clippy::excessive_precision)] // mpmath's digits as printed
const MPMATH: [(f64, f64, f64, usize, f64); 7] = [
    (30.0, 5.0, 25.0, 2, 0.137_485_163_769_967_252_83),
    (3.0, 1.0, 1.0, 2, 0.010_829_449_821_547_850_976),
    (80.0, 10.0, 10.0, 2, 4.271_014_885_289_522_610_5e-13),
    (1.0, 20.0, 100.0, 2, 0.999_996_214_926_587_74),
    (2.0, 1.5, 3.0, 3, 0.508_649_107_225_334_421_53),
    (7.0, 2.0, 4.0, 3, 0.029_802_185_716_926_656_636),
    (0.5, 1.0, 0.2, 1, 0.140_124_925_587_974_355_65),
];

#[test]
fn isotropic_series_and_disc_quadrature_match_mpmath_reference_values() {
    for &(delta, sigma, r, d, want) in &MPMATH {
        let got = match d {
            1 => ball_probability_isotropic::<1>(delta, sigma, r),
            2 => ball_probability_isotropic::<2>(delta, sigma, r),
            _ => ball_probability_isotropic::<3>(delta, sigma, r),
        }
        .unwrap();
        assert!(
            (got - want).abs() < CLOSED_FORMS,
            "series δ={delta}: {got} vs {want}"
        );
        if d == 2 {
            let quad = disc_probability(
                &Vector2::new(0.0, delta),
                &(Matrix2::identity() * sigma * sigma),
                &Vector2::zeros(),
                r,
            )
            .unwrap();
            assert!(
                (quad - want).abs() < CLOSED_FORMS,
                "quadrature δ={delta}: {quad} vs {want}"
            );
        }
    }
}

#[test]
fn disc_quadrature_agrees_with_the_noncentral_chi_square_series() {
    for &(delta, sigma, r) in &[
        (0.0, 1.0, 1.0),
        (3.0, 1.0, 1.0),
        (10.0, 4.0, 5.0),
        (30.0, 5.0, 25.0),
        (1.0, 20.0, 100.0),
        (80.0, 10.0, 10.0),
        (5.0, 0.5, 4.9),
    ] {
        let series = ball_probability_isotropic::<2>(delta, sigma, r).unwrap();
        let quad = disc_probability(
            &Vector2::new(delta * 0.6, delta * 0.8),
            &(Matrix2::identity() * sigma * sigma),
            &Vector2::zeros(),
            r,
        )
        .unwrap();
        assert!(
            (series - quad).abs() < CLOSED_FORMS,
            "δ={delta} σ={sigma} r={r}: {series} vs {quad}"
        );
    }
}

/// A Gaussian target and a disc: `(mean, covariance, centre, radius)`.
type DiscCase = (Vector2<f64>, Matrix2<f64>, Vector2<f64>, f64);

/// Discs and anisotropic Gaussians for the Monte Carlo checks of `disc_probability`,
/// from a disc off the mean to a nearly degenerate covariance and a near-certain hit.
fn disc_cases() -> [DiscCase; 6] {
    [
        (
            Vector2::new(3.0, -2.0),
            Matrix2::new(25.0, 12.0, 12.0, 9.0),
            Vector2::new(0.0, 0.0),
            5.0,
        ),
        (
            Vector2::new(0.0, 0.0),
            Matrix2::new(100.0, -30.0, -30.0, 16.0),
            Vector2::new(10.0, 0.0),
            8.0,
        ),
        (
            Vector2::new(50.0, 20.0),
            Matrix2::new(400.0, 0.0, 0.0, 4.0),
            Vector2::new(40.0, 20.0),
            15.0,
        ),
        (
            Vector2::new(1.0, 1.0),
            Matrix2::new(1.0, 0.99, 0.99, 1.0),
            Vector2::new(0.0, 0.0),
            1.0,
        ),
        (
            Vector2::new(0.0, 0.0),
            Matrix2::new(9.0, 0.0, 0.0, 1.0),
            Vector2::new(0.0, 0.0),
            30.0,
        ),
        (
            Vector2::new(-20.0, 5.0),
            Matrix2::new(36.0, 10.0, 10.0, 49.0),
            Vector2::new(0.0, 0.0),
            12.0,
        ),
    ]
}

/// How many of `n` seeded draws of `N(m, cov)` fall in the disc of radius `r` about `c`.
fn disc_hits(
    m: &Vector2<f64>,
    cov: &Matrix2<f64>,
    c: &Vector2<f64>,
    r: f64,
    n: usize,
    seed: u64,
) -> usize {
    draws(m, cov, n, seed)
        .iter()
        .filter(|x| (*x - c).norm() <= r)
        .count()
}

#[test]
fn anisotropic_disc_probability_agrees_with_monte_carlo() {
    let n = 100_000;
    // 6 cases, MC_Z after Bonferroni.
    let cases = disc_cases();
    for (i, (m, cov, c, r)) in cases.iter().enumerate() {
        let p = disc_probability(m, cov, c, *r).unwrap();
        let hits = disc_hits(m, cov, c, *r, n, 100 + i as u64);
        if p > 1e-9 && p < 1.0 - 1e-9 {
            let z = z_binomial(hits, n, p);
            assert!(
                z.abs() < MC_Z,
                "case {i}: p={p}, mc={}, z={z}",
                hits as f64 / n as f64
            );
        } else {
            // A (near) certain event: the misses are binomial with a rate below 1e-9,
            // bounded by the Poisson quantile at 1e-3 / 6 (Bonferroni over the cases).
            let expected_misses = if p < 0.5 {
                p * n as f64
            } else {
                (1.0 - p) * n as f64
            };
            let misses = if p < 0.5 { hits } else { n - hits };
            let bound = poisson_quantile(expected_misses, 1e-3 / cases.len() as f64);
            assert!(misses <= bound, "case {i}: {misses} misses > {bound}");
        }
    }
}

#[test]
fn gaussian_kernel_expectation_agrees_with_monte_carlo_in_two_and_three_dimensions() {
    let n = 100_000;
    let m2 = Vector2::new(10.0, -4.0);
    let c2 = Matrix2::new(30.0, 8.0, 8.0, 12.0);
    let p2 = Vector2::new(2.0, 3.0);
    let m3 = Vector3::new(1.0, 2.0, 3.0);
    let c3 = Matrix3::new(4.0, 1.0, 0.0, 1.0, 9.0, 2.0, 0.0, 2.0, 16.0);
    let p3 = Vector3::new(-2.0, 0.0, 5.0);
    let l = 7.0;
    let f = |d2: f64| (-d2 / (2.0 * l * l)).exp();
    let exact2 = gaussian_kernel_expectation(&m2, &c2, &p2, l).unwrap();
    let exact3 = gaussian_kernel_expectation(&m3, &c3, &p3, l).unwrap();
    let v2: Vec<f64> = draws(&m2, &c2, n, 1)
        .iter()
        .map(|x| f((x - p2).norm_squared()))
        .collect();
    let v3: Vec<f64> = draws(&m3, &c3, n, 2)
        .iter()
        .map(|x| f((x - p3).norm_squared()))
        .collect();
    for (exact, v) in [(exact2, v2), (exact3, v3)] {
        let e = utility::Estimate::from_values(&v).unwrap();
        assert!(
            (e.mean - exact).abs() < MC_Z * e.std_error,
            "{} vs {exact} (se {})",
            e.mean,
            e.std_error
        );
    }
    // A point-mass target: the kernel itself.
    let at = gaussian_kernel_expectation(&m2, &Matrix2::zeros(), &p2, l).unwrap();
    assert!((at - f((m2 - p2).norm_squared())).abs() < TEXTBOOK);
}

/// The engine's Monte Carlo expectation over scenarios drawn from a Kalman forecast
/// against the closed forms built on the forecast's marginals: the single-drone
/// closest-drone utility (Gaussian kernel), and the unsaturated count terms of eq. 11.
#[test]
fn expected_utility_over_forecast_scenarios_agrees_with_the_closed_forms() {
    let h = 6;
    let target = ContinuousModel::viscous(0.1, 0.5).unwrap();
    let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let model =
        LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 16.0).unwrap();
    let now = Gaussian::new(Vector4::new(0.0, 0.0, 5.0, 2.0), Matrix4::identity() * 25.0).unwrap();
    let forecast = KalmanFilter::new(&model).forecast(&now, h).unwrap();
    let scenarios =
        Scenarios::<2>::from_forecast(&forecast, 20_000, &mut ChaCha8Rng::seed_from_u64(77))
            .unwrap();
    let marginal = |k: usize| {
        let g = forecast.marginal(k + 1).unwrap();
        (
            Vector2::new(g.mean[0], g.mean[1]),
            g.cov.fixed_view::<2, 2>(0, 0).into_owned(),
        )
    };
    let discount = Discount::new(0.9).unwrap();
    let mut eval = Evaluator::new(&scenarios);

    // One drone: E[Σ γ^h F(|X_h - p_h|)] exactly.
    let one: Vec<_> = (0..h)
        .map(|k| Vector2::new(4.0 * k as f64, 3.0 * k as f64 - 5.0))
        .collect();
    let kernel = Kernel::gaussian(10.0).unwrap();
    let mc = eval
        .expected(
            &ClosestDrone::new(kernel),
            &Strategy::new(&one, h).unwrap(),
            discount,
        )
        .unwrap();
    let exact: f64 = (0..h)
        .map(|k| {
            let (m, cov) = marginal(k);
            discount.weight(k) * gaussian_kernel_expectation(&m, &cov, &one[k], 10.0).unwrap()
        })
        .sum();
    assert!(
        (mc.mean - exact).abs() < MC_Z * mc.std_error,
        "{mc:?} vs {exact}"
    );

    // Three drones, caps >= 3: E[w1 n1 + w2 n2] = Σ γ^h (w1 Σ_j P(r1) + w2 Σ_j P(r2)),
    // estimated by the per-scenario difference tiers - closest (same F, same scenarios).
    let three: Vec<_> = (0..h)
        .flat_map(|k| {
            let (m, _) = marginal(k);
            [
                m + Vector2::new(3.0, 0.0),
                m + Vector2::new(-8.0, 6.0),
                m + Vector2::new(0.0, -15.0),
            ]
        })
        .collect();
    let s3 = Strategy::new(&three, h).unwrap();
    let settings = TierSettings {
        inner_radius: 6.0,
        outer_radius: 14.0,
        inner_cap: 3,
        outer_cap: 3,
        ..TierSettings::default()
    };
    let tiers = RadiusTiers::new(kernel, settings).unwrap();
    let mut with_counts = vec![0.0; scenarios.len()];
    let mut proximity = vec![0.0; scenarios.len()];
    eval.values_into(&tiers, &s3, discount, &mut with_counts)
        .unwrap();
    eval.values_into(&ClosestDrone::new(kernel), &s3, discount, &mut proximity)
        .unwrap();
    let counts: Vec<f64> = with_counts
        .iter()
        .zip(&proximity)
        .map(|(a, b)| a - b)
        .collect();
    let mc = utility::Estimate::from_values(&counts).unwrap();
    let exact: f64 = (0..h)
        .map(|k| {
            let (m, cov) = marginal(k);
            let d = &three[3 * k..3 * k + 3];
            discount.weight(k)
                * (settings.inner_weight * expected_count(&m, &cov, d, 6.0).unwrap()
                    + settings.outer_weight * expected_count(&m, &cov, d, 14.0).unwrap())
        })
        .sum();
    assert!(
        (mc.mean - exact).abs() < MC_Z * mc.std_error,
        "{mc:?} vs {exact}"
    );
}

#[test]
fn closed_forms_reject_bad_input() {
    let m = Vector2::zeros();
    let ok = Matrix2::identity();
    assert!(matches!(
        disc_probability(&m, &ok, &m, -1.0),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        disc_probability(&m, &Matrix2::new(1.0, 2.0, 2.0, 1.0), &m, 1.0),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        disc_probability(&m, &Matrix2::new(1.0, 0.5, 0.0, 1.0), &m, 1.0),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        disc_probability(&Vector2::new(f64::NAN, 0.0), &ok, &m, 1.0),
        Err(Error::NonFinite { .. })
    ));
    assert_eq!(disc_probability(&m, &ok, &m, 0.0), Ok(0.0));
    assert!(matches!(
        ball_probability_isotropic::<2>(1.0, 0.0, 1.0),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        gaussian_kernel_expectation(&m, &Matrix2::new(1.0, 0.0, 0.0, -1.0), &m, 1.0),
        Err(Error::Track(_))
    ));
    assert!(matches!(
        gaussian_kernel_expectation(&m, &ok, &m, 0.0),
        Err(Error::InvalidParameter { .. })
    ));
}

/// The thorough version of the Monte Carlo checks: 10^7 draws per case, so the bound is
/// 30 times tighter. Run with
/// `cargo test -p utility --release --test closed_form -- --ignored`.
#[test]
#[ignore]
fn disc_probability_agrees_with_ten_million_draws() {
    let n = 10_000_000;
    let [c0, c1, _, c3, _, _] = disc_cases();
    let cases = [c0, c1, c3];
    // 3 cases, MC_Z after Bonferroni.
    for (i, (m, cov, c, r)) in cases.iter().enumerate() {
        let p = disc_probability(m, cov, c, *r).unwrap();
        let hits = disc_hits(m, cov, c, *r, n, 900 + i as u64);
        let z = z_binomial(hits, n, p);
        assert!(z.abs() < MC_Z, "case {i}: z = {z}");
    }
}

/// `Φ(b) - Φ(a)` for `a <= b`, through `erfc` on a tail so that it keeps its relative
/// accuracy far out.
fn phi_diff(a: f64, b: f64) -> f64 {
    let s = std::f64::consts::SQRT_2;
    if a >= 0.0 {
        0.5 * (libm::erfc(a / s) - libm::erfc(b / s))
    } else if b <= 0.0 {
        0.5 * (libm::erfc(-b / s) - libm::erfc(-a / s))
    } else {
        0.5 * (libm::erf(b / s) - libm::erf(a / s))
    }
}

/// An oracle independent of the angular quadrature: `P(|X - c| <= r)` as a 1-D integral
/// over the first coordinate `x` of the target, of its marginal density times the
/// conditional probability that the second coordinate lies in the disc's chord
/// `c_y ± sqrt(r² - (x - c_x)²)` (a difference of two normal distribution functions).
/// The integrand is a smooth Gaussian-weighted function when the chord's ends
/// `x = c_x ± r` are far from the target's mass (the cases below put the mean near the
/// disc's edge straight above or below `c`), so the trapezoidal rule on
/// `m_x ± 12 s_x` (mass outside below 1e-32) with 4001 nodes is exact to rounding.
fn chord_quadrature(m: &Vector2<f64>, cov: &Matrix2<f64>, c: &Vector2<f64>, r: f64) -> f64 {
    let sx = cov[(0, 0)].sqrt();
    let slope = cov[(0, 1)] / cov[(0, 0)];
    let sy = (cov[(1, 1)] - cov[(0, 1)] * slope).sqrt();
    let n = 4000;
    let (lo, hi) = (m[0] - 12.0 * sx, m[0] + 12.0 * sx);
    assert!(
        lo > c[0] - r && hi < c[0] + r,
        "the chord's ends must be outside the mass"
    );
    let h = (hi - lo) / n as f64;
    let mut sum = 0.0;
    for i in 0..=n {
        let x = lo + h * i as f64;
        let density =
            (-0.5 * ((x - m[0]) / sx).powi(2)).exp() / (sx * std::f64::consts::TAU.sqrt());
        let half = (r * r - (x - c[0]).powi(2)).sqrt();
        let mu = m[1] + slope * (x - m[0]);
        let f = density * phi_diff((c[1] - half - mu) / sy, (c[1] + half - mu) / sy);
        sum += if i == 0 || i == n { 0.5 * f } else { f };
    }
    sum * h
}

#[test]
fn disc_probability_of_a_well_tracked_target_agrees_with_an_independent_quadrature() {
    // (mean, cov, radius) with c = 0; e = δᵀΣ⁻¹δ from 1e4 to 1e8.
    let cases = [
        // σ = 1 m, |δ| = r = 100 m (e = 1e4): was 1.0, truth 0.498.
        (Vector2::new(0.0, 100.0), Matrix2::identity(), 100.0),
        // σ = 1 m at 1 km, r = 1 km (e = 1e6): was NotConverged.
        (Vector2::new(0.0, 1000.0), Matrix2::identity(), 1000.0),
        // σ = 0.1 m at 1 km, r = 1 km (e = 1e8): was 0.0.
        (
            Vector2::new(0.0, 1000.0),
            Matrix2::identity() * 0.01,
            1000.0,
        ),
        // Edge 1.5 σ inside and 2 σ outside the mean, e = 2.5e5.
        (Vector2::new(0.0, -500.0), Matrix2::identity(), 501.5),
        (Vector2::new(0.0, 500.0), Matrix2::identity(), 498.0),
        // Anisotropic and correlated, e ≈ 2.6e5 and 1.2e6.
        (
            Vector2::new(0.0, 500.0),
            Matrix2::new(4.0, 1.2, 1.2, 1.0),
            500.7,
        ),
        (
            Vector2::new(10.0, -300.0),
            Matrix2::new(0.25, -0.1, -0.1, 0.09),
            300.1,
        ),
    ];
    let c = Vector2::zeros();
    for (i, (m, cov, r)) in cases.iter().enumerate() {
        let got = disc_probability(m, cov, &c, *r).unwrap();
        let want = chord_quadrature(m, cov, &c, *r);
        assert!(
            (got - want).abs() < INDEPENDENT_QUADRATURE,
            "case {i}: {got} vs {want}"
        );
        assert!(
            want > 1e-3 && want < 1.0 - 1e-3,
            "case {i} is not at the edge: {want}"
        );
    }
    // The 1-D limit with its curvature correction: Φ(0) - φ(0) / (2 ρ) at ρ = 100.
    let p = disc_probability(&Vector2::new(0.0, 100.0), &Matrix2::identity(), &c, 100.0).unwrap();
    assert!(
        (p - (0.5 - 0.398_942_280_401_432_7 / 200.0)).abs() < ONE_D_LIMIT_AT_100,
        "{p}"
    );
}

#[test]
fn disc_probability_far_from_the_edge_is_exactly_zero_or_one() {
    let c = Vector2::zeros();
    let cov = Matrix2::new(4.0, 1.0, 1.0, 1.0);
    // The disc's edge 40 σ_max (σ_max ≈ 2.1 m) from the mean.
    assert_eq!(
        disc_probability(&Vector2::new(0.0, 1e4), &cov, &c, 1e4 - 90.0),
        Ok(0.0)
    );
    assert_eq!(
        disc_probability(&Vector2::new(0.0, 1e4), &cov, &c, 1e4 + 90.0),
        Ok(1.0)
    );
    assert_eq!(
        disc_probability(&Vector2::new(3.0, 1.0), &cov, &c, 1e300),
        Ok(1.0)
    );
}

/// `P(|X - c| <= r)` for `X ~ N(m, σ²I)` in 2-D by a 1-D oracle independent of the
/// series: with `ν = |m - c|/σ`, `ρ = r/σ`, `z` the component along `m - c` and `w` the
/// other, `P = E_w[Φ(h - ν) - Φ(-h - ν)]`, `h = sqrt(ρ² - w²)`, and `h - ν = g - w² /
/// (ρ + h)` with `g = ρ - ν` given exactly. Trapezoidal rule on `w ∈ [-12, 12]` (mass
/// outside below 1e-32), step 0.01: exact to rounding for a Gaussian-weighted smooth
/// integrand.
fn isotropic_oracle_2d(g: f64, rho: f64) -> f64 {
    let nu = rho - g;
    let n = 2400;
    let step = 24.0 / n as f64;
    (0..=n)
        .map(|i| {
            let w = -12.0 + step * i as f64;
            let h = (rho * rho - w * w).sqrt();
            let weight = (-0.5 * w * w).exp() / std::f64::consts::TAU.sqrt();
            let f = weight * phi_diff(-h - nu, g - w * w / (rho + h));
            if i == 0 || i == n { 0.5 * f } else { f }
        })
        .sum::<f64>()
        * step
}

/// As [`isotropic_oracle_2d`] in 3-D: the two components across `m - c` by a 2-D
/// trapezoidal rule (step 0.1 on [-12, 12]², still exact to rounding).
fn isotropic_oracle_3d(g: f64, rho: f64) -> f64 {
    let nu = rho - g;
    let n = 240;
    let step = 24.0 / n as f64;
    let mut sum = 0.0;
    for i in 0..=n {
        for k in 0..=n {
            let (u, v) = (-12.0 + step * i as f64, -12.0 + step * k as f64);
            let w2 = u * u + v * v;
            let h = (rho * rho - w2).sqrt();
            let weight = (-0.5 * w2).exp() / std::f64::consts::TAU;
            let edge =
                f64::from(u8::from(i == 0 || i == n)) + f64::from(u8::from(k == 0 || k == n));
            sum += weight * phi_diff(-h - nu, g - w2 / (rho + h)) * 0.5f64.powf(edge);
        }
    }
    sum * step * step
}

#[test]
fn isotropic_series_is_accurate_for_a_well_tracked_target() {
    // (distance, radius) with σ = 1: ν = δ/σ from 1e4 to 1e6, the edge within 3 σ.
    // The old direct series took O(λ) terms (and returned 0.5117 for 0.5000 at 1e5).
    let cases = [
        (1e4, 1e4),
        (1e4, 1e4 + 2.5),
        (1e5, 1e5),
        (1e5, 1e5 - 1.25),
        (3e5, 3e5 + 0.5),
        (1e6, 1e6),
        (1e6, 1e6 - 2.0),
    ];
    for &(delta, r) in &cases {
        let (g, rho) = (r - delta, r);
        let got2 = ball_probability_isotropic::<2>(delta, 1.0, r).unwrap();
        let want2 = isotropic_oracle_2d(g, rho);
        assert!(
            (got2 - want2).abs() < INDEPENDENT_QUADRATURE,
            "D = 2, δ = {delta}, r = {r}: {got2} vs {want2}"
        );
        let got3 = ball_probability_isotropic::<3>(delta, 1.0, r).unwrap();
        let want3 = isotropic_oracle_3d(g, rho);
        assert!(
            (got3 - want3).abs() < INDEPENDENT_QUADRATURE,
            "D = 3, δ = {delta}, r = {r}: {got3} vs {want3}"
        );
        // D = 1 has the exact Φ(ρ - ν) - Φ(-ρ - ν).
        let got1 = ball_probability_isotropic::<1>(delta, 1.0, r).unwrap();
        let want1 = phi_diff(-r - delta, g);
        assert!(
            (got1 - want1).abs() < INDEPENDENT_QUADRATURE,
            "D = 1, δ = {delta}"
        );
    }
    // The 2-D series also agrees with the disc quadrature at e = 1e4 and 1e6.
    for delta in [1e2, 1e3] {
        let series = ball_probability_isotropic::<2>(delta, 1.0, delta + 0.5).unwrap();
        let quad = disc_probability(
            &Vector2::new(0.6 * delta, 0.8 * delta),
            &Matrix2::identity(),
            &Vector2::zeros(),
            delta + 0.5,
        )
        .unwrap();
        assert!(
            (series - quad).abs() < INDEPENDENT_QUADRATURE,
            "δ = {delta}"
        );
    }
}

#[test]
fn isotropic_series_handles_radii_whose_square_overflows() {
    // r/σ = 1e160: (r/σ)² overflows; the old series returned 0.6065 instead of 1.
    assert_eq!(ball_probability_isotropic::<2>(1.0, 1.0, 1e160), Ok(1.0));
    assert_eq!(ball_probability_isotropic::<3>(0.0, 1e-10, 1e160), Ok(1.0));
    assert_eq!(ball_probability_isotropic::<2>(1e160, 1.0, 1e159), Ok(0.0));
    // The edge at the mean, ρ = 1e160: the 1-D limit Φ(0) = 1/2.
    let p = ball_probability_isotropic::<2>(1e160, 1.0, 1e160).unwrap();
    assert!((p - 0.5).abs() < CLOSED_FORMS, "{p}");
    // σ so small that r/σ overflows to infinity.
    assert_eq!(ball_probability_isotropic::<2>(0.5, 1e-308, 1.0), Ok(1.0));
    let p = ball_probability_isotropic::<2>(1.0, 1e-308, 1.0).unwrap();
    assert!((p - 0.5).abs() < CLOSED_FORMS, "{p}");
}

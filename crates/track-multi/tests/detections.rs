//! The detection inputs' validation, and the simulator against its distributions.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)] // test helpers outside #[test] fns

mod common;

use common::model;
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Binomial, Distribution};
use statrs::distribution::{ChiSquared, ContinuousCDF};
use track_core::Gaussian;
use track_multi::{
    Area, DetectionSettings, Error, Origin, Scan, Scans, Scene, TargetSpec, simulate_scene,
};

fn area() -> Area<2> {
    Area::new([0.0, 0.0], [1000.0, 1000.0]).unwrap()
}

fn settings(p_detect: f64, clutter_density: f64) -> DetectionSettings {
    DetectionSettings {
        p_detect,
        clutter_density,
        gate_probability: 0.99,
    }
}

fn two_targets() -> Vec<TargetSpec<4>> {
    [
        Vector4::new(300.0, 300.0, 1.0, 0.0),
        Vector4::new(600.0, 700.0, 0.0, -1.0),
    ]
    .into_iter()
    .map(|m| TargetSpec::always(Gaussian::new(m, Matrix4::identity()).unwrap()))
    .collect()
}

fn scene(targets: &[TargetSpec<4>], n: usize, s: &DetectionSettings, seed: u64) -> Scene<4, 2> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    simulate_scene(&model(), targets, n, s, &area(), &mut rng).unwrap()
}

#[test]
fn negative_or_non_finite_clutter_density_is_rejected() {
    for c in [-1e-6, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            settings(0.9, c).validate(),
            Err(Error::InvalidParameter {
                name: "clutter_density",
                ..
            })
        ));
    }
    assert!(settings(0.9, 0.0).validate().is_ok());
}

#[test]
fn p_detect_outside_zero_one_is_rejected() {
    for p in [0.0, -0.5, 1.01, f64::NAN] {
        assert!(matches!(
            settings(p, 1e-5).validate(),
            Err(Error::InvalidParameter {
                name: "p_detect",
                ..
            })
        ));
    }
    assert!(settings(1.0, 1e-5).validate().is_ok());
}

#[test]
fn gate_probability_outside_open_unit_interval_is_rejected_by_settings() {
    for g in [0.0, 1.0, 2.0, f64::NAN] {
        let s = DetectionSettings {
            gate_probability: g,
            ..DetectionSettings::default()
        };
        assert!(matches!(
            s.validate(),
            Err(Error::InvalidParameter {
                name: "gate_probability",
                ..
            })
        ));
    }
}

#[test]
fn area_with_min_not_below_max_is_rejected_naming_the_axis() {
    assert_eq!(
        Area::new([0.0, 5.0], [1.0, 5.0]),
        Err(Error::InvalidArea {
            axis: 1,
            min: 5.0,
            max: 5.0
        })
    );
    assert!(matches!(
        Area::new([2.0, 0.0], [1.0, 1.0]),
        Err(Error::InvalidArea { axis: 0, .. })
    ));
    assert!(matches!(
        Area::new([f64::NAN, 0.0], [1.0, 1.0]),
        Err(Error::InvalidArea { axis: 0, .. })
    ));
    assert!(matches!(
        Area::new([0.0, 0.0], [1.0, f64::INFINITY]),
        Err(Error::InvalidArea { axis: 1, .. })
    ));
}

#[test]
fn rows_out_of_order_are_rejected_naming_the_row() {
    let err = Scans::<2>::from_rows(&[(1, None), (2, Some([0.0, 0.0])), (1, None)]).unwrap_err();
    assert!(
        matches!(
            err,
            Error::ScanOrder {
                row: 2,
                found: 1,
                ..
            }
        ),
        "{err}"
    );
    // A skipped step is out of order too (an empty scan is listed as `k,,`).
    let err = Scans::<2>::from_rows(&[(1, None), (3, None)]).unwrap_err();
    assert!(
        matches!(
            err,
            Error::ScanOrder {
                row: 1,
                found: 3,
                ..
            }
        ),
        "{err}"
    );
    let err = Scans::<2>::from_rows(&[(0, None)]).unwrap_err();
    assert!(
        matches!(
            err,
            Error::ScanOrder {
                row: 0,
                found: 0,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn non_finite_detection_is_rejected_naming_row_and_component() {
    let err =
        Scans::<2>::from_rows(&[(1, Some([0.0, 0.0])), (2, Some([1.0, f64::NAN]))]).unwrap_err();
    assert_eq!(
        err,
        Error::NonFinite {
            row: 1,
            k: 2,
            component: 1
        }
    );
    let err = Scans::new(vec![Scan {
        k: 1,
        detections: vec![nalgebra::Vector2::new(f64::INFINITY, 0.0)],
    }])
    .unwrap_err();
    assert_eq!(
        err,
        Error::NonFinite {
            row: 0,
            k: 1,
            component: 0
        }
    );
}

#[test]
fn rows_group_into_scans_with_empty_scans_kept() {
    let s = Scans::<2>::from_rows(&[
        (1, Some([1.0, 2.0])),
        (1, Some([3.0, 4.0])),
        (2, None),
        (3, None),
        (3, Some([5.0, 6.0])),
    ])
    .unwrap();
    let sizes: Vec<_> = s
        .as_slice()
        .iter()
        .map(|s| (s.k, s.detections.len()))
        .collect();
    assert_eq!(sizes, vec![(1, 2), (2, 0), (3, 1)]);
}

#[test]
fn simulation_is_reproducible_for_a_seed() {
    let s = settings(0.8, 1e-5);
    assert_eq!(
        scene(&two_targets(), 20, &s, 9),
        scene(&two_targets(), 20, &s, 9)
    );
    assert_ne!(
        scene(&two_targets(), 20, &s, 9),
        scene(&two_targets(), 20, &s, 10)
    );
}

#[test]
fn targets_are_present_only_between_first_and_last() {
    let mut t = two_targets();
    t[1].first = 3;
    t[1].last = Some(5);
    let sc = scene(&t, 8, &settings(1.0, 0.0), 1);
    for (k, truth) in sc.truth.iter().enumerate() {
        let k = k + 1;
        assert!(truth[0].is_some());
        assert_eq!(truth[1].is_some(), (3..=5).contains(&k), "k = {k}");
        // p_detect = 1, no clutter: one detection per present target.
        assert_eq!(
            sc.scans.as_slice()[k - 1].detections.len(),
            1 + usize::from((3..=5).contains(&k))
        );
    }
}

/// Four standard deviations: a two-sided normal test of size 6e-5.
const Z: f64 = 4.0;

fn clutter_count_consistent(density_simulated: f64, density_expected: f64) -> bool {
    let n = 400;
    let sc = scene(&[], n, &settings(0.9, density_simulated), 11);
    let total: usize = sc.scans.as_slice().iter().map(|s| s.detections.len()).sum();
    let mean = density_expected * area().volume() * n as f64;
    (total as f64 - mean).abs() <= Z * mean.sqrt()
}

/// Total clutter over 400 scans of mean 10: Poisson(4000), within 4 sd (63).
#[test]
fn clutter_count_matches_poisson_mean() {
    assert!(clutter_count_consistent(1e-5, 1e-5));
}

/// The same test on a simulator with 20% more clutter fails: the total is then 4800 on
/// average, 12.6 sd away; power 1 - Φ(4 - 12.6) ≈ 1.
#[test]
fn clutter_count_test_rejects_density_twenty_percent_high() {
    assert!(!clutter_count_consistent(1.2e-5, 1e-5));
}

/// Index of dispersion `Σ (n_k - n̄)² / n̄` of Poisson counts: about χ²(K - 1); accepted
/// within the central 99.9%.
fn dispersion_consistent(counts: &[usize]) -> bool {
    let k = counts.len() as f64;
    let mean = counts.iter().sum::<usize>() as f64 / k;
    let d: f64 = counts
        .iter()
        .map(|&c| (c as f64 - mean).powi(2))
        .sum::<f64>()
        / mean;
    let chi = ChiSquared::new(k - 1.0).unwrap();
    d >= chi.inverse_cdf(0.0005) && d <= chi.inverse_cdf(0.9995)
}

#[test]
fn clutter_counts_are_poisson_dispersed() {
    let sc = scene(&[], 400, &settings(0.9, 1e-5), 12);
    let counts: Vec<usize> = sc
        .scans
        .as_slice()
        .iter()
        .map(|s| s.detections.len())
        .collect();
    assert!(dispersion_consistent(&counts));
}

/// The same test on Binomial(20, 1/2) counts (mean 10 as the clutter, variance 5) fails:
/// the statistic is then near 200, against a 0.05% quantile of χ²(399) near 320.
#[test]
fn clutter_dispersion_test_rejects_binomial_counts() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let b = Binomial::new(20, 0.5).unwrap();
    let counts: Vec<usize> = (0..400).map(|_| b.sample(&mut rng) as usize).collect();
    assert!(!dispersion_consistent(&counts));
}

/// Pearson's chi-square over a 5 x 5 grid of cells, against χ²(24) at 99.9%.
fn uniform_consistent(points: &[nalgebra::Vector2<f64>]) -> bool {
    let mut cells = [0usize; 25];
    for p in points {
        let (i, j) = (
            ((p[0] / 200.0) as usize).min(4),
            ((p[1] / 200.0) as usize).min(4),
        );
        cells[i * 5 + j] += 1;
    }
    let e = points.len() as f64 / 25.0;
    let x2: f64 = cells.iter().map(|&c| (c as f64 - e).powi(2) / e).sum();
    x2 <= ChiSquared::new(24.0).unwrap().inverse_cdf(0.999)
}

fn clutter_points(seed: u64) -> Vec<nalgebra::Vector2<f64>> {
    let sc = scene(&[], 400, &settings(0.9, 1e-5), seed);
    let pts: Vec<_> = sc
        .scans
        .into_inner()
        .into_iter()
        .flat_map(|s| s.detections)
        .collect();
    assert!(pts.iter().all(|p| area().contains(p)));
    pts
}

#[test]
fn clutter_is_uniform_over_the_area() {
    assert!(uniform_consistent(&clutter_points(13)));
}

/// The same test on the clutter squeezed towards one edge (x → 1000 (x/1000)^1.2) fails:
/// the first column of cells then holds 31% more points than expected (~1046 vs 800 out
/// of 4000), a chi-square contribution far beyond the 99.9% quantile (51.2).
#[test]
fn clutter_uniformity_test_rejects_squeezed_clutter() {
    let squeezed: Vec<_> = clutter_points(13)
        .into_iter()
        .map(|p| nalgebra::Vector2::new(1000.0 * (p[0] / 1000.0).powf(1.2), p[1]))
        .collect();
    assert!(!uniform_consistent(&squeezed));
}

fn detection_rate_consistent(p_simulated: f64, p_expected: f64) -> bool {
    let n = 400;
    let sc = scene(&two_targets(), n, &settings(p_simulated, 0.0), 14);
    let hits = sc
        .origins
        .iter()
        .flatten()
        .filter(|o| matches!(o, Origin::Target(_)))
        .count() as f64;
    let trials = 2.0 * n as f64;
    (hits - trials * p_expected).abs() <= Z * (trials * p_expected * (1.0 - p_expected)).sqrt()
}

/// 800 Bernoulli(0.8) detections: within 4 sd (11.3) of 640.
#[test]
fn detection_rate_matches_p_detect() {
    assert!(detection_rate_consistent(0.8, 0.8));
}

/// The same test on p_detect = 0.9 fails: 80 more detections, 7.1 sd; power
/// Φ(7.1 - 4) = 0.999.
#[test]
fn detection_rate_test_rejects_p_detect_point_one_high() {
    assert!(!detection_rate_consistent(0.9, 0.8));
}

/// Σ (z - C x)ᵀ R⁻¹ (z - C x) over a target's detections is χ²(2 N): the statistic with
/// `R` scaled by `r_scale` accepted within the central 99.9%.
fn measurement_noise_consistent(r_scale: f64) -> bool {
    let m = model();
    let sc = scene(&two_targets(), 400, &settings(0.8, 0.0), 15);
    let r_inv = (m.obs_cov() * r_scale).try_inverse().unwrap();
    let mut stat = 0.0;
    let mut count = 0.0;
    for (k, origins) in sc.origins.iter().enumerate() {
        for (j, o) in origins.iter().enumerate() {
            if let Origin::Target(i) = o {
                let x = sc.truth[k][*i].unwrap();
                let v = sc.scans.as_slice()[k].detections[j] - m.observation() * x;
                stat += (v.transpose() * r_inv * v)[(0, 0)];
                count += 2.0;
            }
        }
    }
    let chi = ChiSquared::new(count).unwrap();
    stat >= chi.inverse_cdf(0.0005) && stat <= chi.inverse_cdf(0.9995)
}

#[test]
fn target_detections_have_the_model_measurement_noise() {
    assert!(measurement_noise_consistent(1.0));
}

/// The same test with the noise sd taken 20% wider fails: the statistic shrinks by 1.44,
/// about 390 below its mean of 1280 against a standard deviation of 51 (power ≈ 1).
#[test]
fn measurement_noise_test_rejects_sd_twenty_percent_wide() {
    assert!(!measurement_noise_consistent(1.44));
}

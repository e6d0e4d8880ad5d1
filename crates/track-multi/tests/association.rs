//! Gating, GNN and JPDA against brute force on small scans.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)] // test helpers outside #[test] fns

mod common;

use common::tolerance::{ORACLE_ABS, QUANTILE_REL, UPDATE_REL};
use common::{
    SmallScan, brute_force_events, brute_force_marginals, chi2_2_quantile, dense_pair, model,
    small_scan,
};
use nalgebra::{Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{Fix, Gaussian, KalmanFilter};
use track_multi::{
    DetectionSettings, Error, Gate, Hypotheses, JpdaSettings, PredictedMeasurement, clusters, gnn,
    jpda, pda_update,
};

const SETTINGS: DetectionSettings = DetectionSettings {
    p_detect: 0.85,
    clutter_density: 2e-4,
    gate_probability: 0.995,
};

fn hypotheses(scan: &SmallScan, settings: &DetectionSettings) -> Hypotheses {
    let m = model();
    let z: Vec<_> = scan
        .predicted
        .iter()
        .map(|p| PredictedMeasurement::new(&m, p).unwrap())
        .collect();
    Hypotheses::new(&z, &scan.detections, settings).unwrap()
}

/// Random scans of 1..=4 tracks and 0..=6 detections, seeded.
fn scans(count: usize, seed: u64) -> Vec<SmallScan> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|c| small_scan(&mut rng, 1 + c % 4, (c / 4) % 7))
        .collect()
}

#[test]
fn gate_threshold_matches_chi_square_two_closed_form() {
    for p in [0.5, 0.9, 0.99, 0.999_9] {
        let g = Gate::new::<2>(p).unwrap();
        let exact = chi2_2_quantile(p);
        assert!((g.threshold() - exact).abs() <= QUANTILE_REL * exact, "{p}");
    }
}

#[test]
fn gate_probability_outside_open_unit_interval_is_rejected() {
    for p in [0.0, 1.0, -0.1, 1.5, f64::NAN] {
        assert!(
            matches!(
                Gate::new::<2>(p),
                Err(Error::InvalidParameter {
                    name: "gate_probability",
                    ..
                })
            ),
            "{p}"
        );
    }
}

#[test]
fn gated_pairs_and_ratios_match_dense_computation() {
    let m = model();
    for scan in scans(120, 1) {
        let hyp = hypotheses(&scan, &SETTINGS);
        let gamma = chi2_2_quantile(SETTINGS.gate_probability);
        for (i, p) in scan.predicted.iter().enumerate() {
            for (j, z) in scan.detections.iter().enumerate() {
                let d = dense_pair(&m, p, z);
                match hyp.ln_ratio(i, j) {
                    Some(l) => {
                        assert!(d.d2 <= gamma);
                        let exact = (SETTINGS.p_detect * d.density / SETTINGS.clutter_density).ln();
                        assert!((l - exact).abs() < ORACLE_ABS, "{l} vs {exact}");
                    }
                    None => assert!(d.d2 > gamma),
                }
            }
        }
        let exact_miss = (1.0 - SETTINGS.p_detect * SETTINGS.gate_probability).ln();
        assert!((hyp.ln_miss - exact_miss).abs() < ORACLE_ABS);
    }
}

/// Whether `method`'s event is a most probable event of every scan (by brute force).
fn optimal_on_all(
    scans: &[SmallScan],
    method: impl Fn(&Hypotheses, &SmallScan) -> Vec<Option<usize>>,
) -> bool {
    let m = model();
    scans.iter().all(|scan| {
        let events = brute_force_events(
            &m,
            scan,
            SETTINGS.p_detect,
            SETTINGS.clutter_density,
            SETTINGS.gate_probability,
        );
        let best = events.iter().map(|e| e.1).fold(0.0, f64::max);
        let chosen = method(&hypotheses(scan, &SETTINGS), scan);
        let p = events.iter().find(|e| e.0 == chosen).map_or(-1.0, |e| e.1);
        (p - best).abs() <= ORACLE_ABS * best.max(1e-300) || p >= best
    })
}

/// Greedy nearest neighbour: pairs taken by increasing Mahalanobis distance while both
/// are free; the rest missed. Locally best, globally not.
fn greedy(hyp: &Hypotheses, scan: &SmallScan) -> Vec<Option<usize>> {
    let m = model();
    let mut pairs = Vec::new();
    for (i, row) in hyp.gated.iter().enumerate() {
        for &(j, _) in row {
            pairs.push((
                dense_pair(&m, &scan.predicted[i], &scan.detections[j]).d2,
                i,
                j,
            ));
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = vec![None; hyp.n_tracks()];
    let mut used = vec![false; hyp.n_detections];
    for (_, i, j) in pairs {
        if out[i].is_none() && !used[j] {
            out[i] = Some(j);
            used[j] = true;
        }
    }
    out
}

/// 400 seeded random scans; the GNN event must be a most probable one on each.
#[test]
fn gnn_matches_brute_force_most_probable_event() {
    let scans = scans(400, 2);
    assert!(optimal_on_all(&scans, |h, _| gnn(h).unwrap().detection));
}

/// The same test on a greedy nearest-neighbour assignment fails: on these 400 scans
/// (overlapping gates, detections shared) greedy picks a suboptimal event at least once.
#[test]
fn gnn_optimality_test_rejects_greedy_nearest_neighbour() {
    let scans = scans(400, 2);
    assert!(!optimal_on_all(&scans, greedy));
}

#[test]
fn gnn_cost_is_minus_log_of_event_weight() {
    for scan in scans(100, 3) {
        let hyp = hypotheses(&scan, &SETTINGS);
        let a = gnn(&hyp).unwrap();
        let w = hyp.ln_event_weight(&a.detection).unwrap();
        assert!((a.cost + w).abs() < ORACLE_ABS * (1.0 + w.abs()));
    }
}

/// The largest difference between the library's JPDA marginals (from hypotheses built
/// with `assumed` settings) and brute force under the true settings.
fn max_marginal_error(scans: &[SmallScan], assumed: &DetectionSettings) -> f64 {
    let m = model();
    let mut worst: f64 = 0.0;
    for scan in scans {
        let n = scan.predicted.len();
        let nd = scan.detections.len();
        let events = brute_force_events(
            &m,
            scan,
            SETTINGS.p_detect,
            SETTINGS.clutter_density,
            SETTINGS.gate_probability,
        );
        let (beta, miss) = brute_force_marginals(&events, n, nd);
        let out = jpda(&hypotheses(scan, assumed), &JpdaSettings::default()).unwrap();
        for i in 0..n {
            worst = worst.max((out.miss[i] - miss[i]).abs());
            let mut dense = vec![0.0; nd];
            for &(j, b) in &out.beta[i] {
                dense[j] = b;
            }
            for j in 0..nd {
                worst = worst.max((dense[j] - beta[i][j]).abs());
            }
        }
    }
    worst
}

/// Exact JPDA (clusters, scaled log-space accumulation) against brute force over all
/// `(m+1)^n` maps on the whole scan (no clusters), 400 seeded scans.
#[test]
fn jpda_marginals_match_brute_force() {
    let err = max_marginal_error(&scans(400, 4), &SETTINGS);
    assert!(err < ORACLE_ABS, "{err}");
}

/// The same comparison for a JPDA that drops the clutter term (`λ^{m - d}`, i.e. λ = 1)
/// fails: the event weights then favour misses by a factor 1/λ = 5000 per pair.
#[test]
fn jpda_marginals_test_rejects_jpda_without_clutter_term() {
    let no_clutter = DetectionSettings {
        clutter_density: 1.0,
        ..SETTINGS
    };
    let err = max_marginal_error(&scans(400, 4), &no_clutter);
    assert!(err > 0.1, "{err}");
}

#[test]
fn jpda_marginals_sum_to_one_per_track() {
    for scan in scans(200, 5) {
        let out = jpda(&hypotheses(&scan, &SETTINGS), &JpdaSettings::default()).unwrap();
        for i in 0..scan.predicted.len() {
            let s: f64 = out.miss[i] + out.beta[i].iter().map(|b| b.1).sum::<f64>();
            assert!((s - 1.0).abs() < ORACLE_ABS);
        }
        for e in out.detection_explained(scan.detections.len()) {
            assert!(e <= 1.0 + ORACLE_ABS);
        }
    }
}

fn far_apart_groups() -> SmallScan {
    // Two groups 10 km apart: tracks 0, 2 near the origin, 1, 3 far away.
    let cov = Matrix4::identity() * 20.0;
    let at = |x: f64, y: f64| Gaussian::new(Vector4::new(x, y, 0.0, 0.0), cov).unwrap();
    SmallScan {
        predicted: vec![at(0.0, 0.0), at(1e4, 0.0), at(5.0, 0.0), at(1e4, 5.0)],
        detections: vec![
            Vector2::new(1e4 + 1.0, 1.0),
            Vector2::new(2.0, 0.0),
            Vector2::new(4.0, 1.0),
            Vector2::new(5e3, 5e3), // in no gate
            Vector2::new(1e4, 4.0),
        ],
    }
}

#[test]
fn clusters_split_far_apart_groups() {
    let scan = far_apart_groups();
    let hyp = hypotheses(&scan, &SETTINGS);
    let c = clusters(&hyp);
    assert_eq!(c.len(), 2);
    assert_eq!(c[0].tracks, vec![0, 2]);
    assert_eq!(c[0].detections, vec![1, 2]);
    assert_eq!(c[1].tracks, vec![1, 3]);
    assert_eq!(c[1].detections, vec![0, 4]);
    // Events: (1 + 2 + 2·1) per group = 7, so 14 enumerated against 49 for the whole scan.
    let out = jpda(&hyp, &JpdaSettings::default()).unwrap();
    assert_eq!(out.events, 14);
    let whole = brute_force_events(
        &model(),
        &scan,
        SETTINGS.p_detect,
        SETTINGS.clutter_density,
        SETTINGS.gate_probability,
    );
    assert_eq!(whole.len(), 49);
}

#[test]
fn cluster_above_event_limit_is_a_typed_error() {
    let scan = far_apart_groups();
    let hyp = hypotheses(&scan, &SETTINGS);
    let err = jpda(&hyp, &JpdaSettings { max_events: 5 }).unwrap_err();
    assert!(
        matches!(
            err,
            Error::ClusterTooLarge {
                tracks: 2,
                detections: 2,
                limit: 5
            }
        ),
        "{err}"
    );
}

#[test]
fn zero_clutter_density_is_rejected_for_association() {
    let scan = far_apart_groups();
    let m = model();
    let z: Vec<_> = scan
        .predicted
        .iter()
        .map(|p| PredictedMeasurement::new(&m, p).unwrap())
        .collect();
    let s = DetectionSettings {
        clutter_density: 0.0,
        ..SETTINGS
    };
    assert!(matches!(
        Hypotheses::new(&z, &scan.detections, &s),
        Err(Error::InvalidParameter {
            name: "clutter_density",
            ..
        })
    ));
}

/// The moment-matched mixture of the Kalman posteriors (missed: the prediction; detection
/// j: the filter's update with z_j), weighted by the marginals: the PDA oracle.
fn mixture_of_kalman_posteriors(
    predicted: &Gaussian<f64, 4>,
    detections: &[nalgebra::Vector2<f64>],
    beta: &[(usize, f64)],
    miss: f64,
    between_term: bool,
) -> Gaussian<f64, 4> {
    let m = model();
    let kf = KalmanFilter::new(&m);
    let mut parts = vec![(miss, *predicted)];
    for &(j, b) in beta {
        parts.push((
            b,
            kf.update(predicted, &Fix::full(detections[j]))
                .unwrap()
                .posterior,
        ));
    }
    let mean: Vector4<f64> = parts.iter().map(|(w, g)| g.mean * *w).sum();
    let mut cov = Matrix4::zeros();
    for (w, g) in &parts {
        cov += g.cov * *w;
        if between_term {
            let d = g.mean - mean;
            cov += d * d.transpose() * *w;
        }
    }
    Gaussian { mean, cov }
}

fn max_update_error(between_term: bool) -> f64 {
    let m = model();
    let mut worst: f64 = 0.0;
    for scan in scans(200, 6) {
        let z: Vec<_> = scan
            .predicted
            .iter()
            .map(|p| PredictedMeasurement::new(&m, p).unwrap())
            .collect();
        let hyp = Hypotheses::new(&z, &scan.detections, &SETTINGS).unwrap();
        let out = jpda(&hyp, &JpdaSettings::default()).unwrap();
        for i in 0..scan.predicted.len() {
            let got = pda_update(
                &m,
                &scan.predicted[i],
                &z[i],
                &scan.detections,
                &out.beta[i],
                out.miss[i],
            )
            .unwrap();
            let want = mixture_of_kalman_posteriors(
                &scan.predicted[i],
                &scan.detections,
                &out.beta[i],
                out.miss[i],
                between_term,
            );
            let scale = want.cov.amax().max(want.mean.amax());
            worst = worst.max((got.mean - want.mean).amax() / scale);
            worst = worst.max((got.cov - want.cov).amax() / scale);
        }
    }
    worst
}

#[test]
fn pda_update_matches_mixture_of_kalman_posteriors() {
    let err = max_update_error(true);
    assert!(err < UPDATE_REL, "{err}");
}

/// The same comparison against a mixture without the spread of the means (Σ β P_j only)
/// fails: the spread-of-innovations term is there and is not small.
#[test]
fn pda_update_test_rejects_mixture_without_spread_of_means() {
    let err = max_update_error(false);
    assert!(err > 1e-3, "{err}");
}

//! Issue 16, the fused step's fast path: on the paper's radar `C = [I 0]` in the Joseph
//! forms with every drone fix full, the radar fix (full, partly or wholly lost) and any
//! number of drone fixes (1 to 10, beyond the sequential path's merge limit of 8) are
//! merged in information form into one update of the position block.
//!
//! Oracles: the dense joint Gaussian of the states and every fix
//! (`common::FusedDenseOracle`: filter, smoother, log-likelihood) and, per step, the
//! sequential updates one fix at a time (`KalmanFilter::update`, `update_sensor`:
//! posterior, log-likelihood, NIS, observed count). Negative controls: the same checks
//! on steps that drop one drone fix, or that give the drone fixes the radar's `R`, fail
//! by orders of magnitude beyond the tolerances.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::{MERGED_FIXES_REL, ORACLE_REL};
use common::{FusedDenseOracle, OracleBlock};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Error, Fix, FusedStep, Gaussian, KalmanFilter,
    LinearGaussian, SensorFix,
};

const FORMS: [CovarianceUpdate; 2] = [CovarianceUpdate::Joseph, CovarianceUpdate::JosephUpper];

struct Case {
    model: LinearGaussian<f64, 4, 2>,
    prior: Gaussian<f64, 4>,
    steps: Vec<FusedStep<f64, 2>>,
}

fn random_cov(rng: &mut ChaCha8Rng, scale: f64) -> Matrix2<f64> {
    let a = Matrix2::from_fn(|_, _| rng.random_range(-1.0..1.0) * scale);
    a * a.transpose() + Matrix2::identity() * (0.05 * scale * scale)
}

/// The paper's viscous target with a poor radar (diagonal `R = 225 I`, the per-axis
/// paths, or a correlated `R` when `coupled`), a prior with cross-axis covariance when
/// `coupled`, and `n` steps: the radar fix full, partly lost or lost (in turn), and
/// `1 + (seed + k) % 10` full drone fixes with covariances from 0.05 to a few hundred m².
fn case(seed: u64, coupled: bool, n: usize) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let r = if coupled {
        Matrix2::new(225.0, 60.0, 60.0, 150.0)
    } else {
        Matrix2::identity() * 225.0
    };
    let target = ContinuousModel::viscous(rng.random_range(0.0..0.3), 0.5).unwrap();
    let model = LinearGaussian::from_continuous(
        &target,
        1.0,
        track_core::position_observation().unwrap(),
        r,
    )
    .unwrap();
    let mut p0 = SMatrix::<f64, 4, 4>::identity() * 20.0;
    if coupled {
        let a = SMatrix::<f64, 4, 4>::from_fn(|_, _| rng.random_range(-1.0..1.0));
        p0 += a * a.transpose();
    }
    let prior = Gaussian::new(SVector::from_fn(|_, _| rng.random_range(-5.0..5.0)), p0).unwrap();
    let steps = (1..=n)
        .map(|k| {
            let truth = Vector2::new(k as f64 * 3.0, -(k as f64));
            let noisy = |rng: &mut ChaCha8Rng| truth.map(|t| t + rng.random_range(-10.0..10.0));
            let y = noisy(&mut rng);
            let radar = match (seed as usize + k) % 3 {
                0 => Fix::full(y),
                1 => Fix::partial([None, Some(y[1])]),
                _ => Fix::partial([None, None]),
            };
            let count = 1 + (seed as usize + k) % 10;
            let sensors = (0..count)
                .map(|_| {
                    let scale = rng.random_range(0.7..15.0);
                    let cov = random_cov(&mut rng, scale);
                    SensorFix::new(Fix::full(noisy(&mut rng)), cov).unwrap()
                })
                .collect();
            FusedStep::new(radar, sensors)
        })
        .collect();
    Case {
        model,
        prior,
        steps,
    }
}

fn blocks(c: &Case) -> Vec<OracleBlock<2>> {
    let mut out = vec![];
    for (i, s) in c.steps.iter().enumerate() {
        out.push(OracleBlock {
            step: i + 1,
            fix: s.radar,
            cov: *c.model.obs_cov(),
        });
        for f in &s.sensors {
            out.push(OracleBlock {
                step: i + 1,
                fix: *f.fix(),
                cov: *f.cov(),
            });
        }
    }
    out
}

/// Relative distance of two beliefs, to the larger of their largest entry and 1.
fn distance(a: &Gaussian<f64, 4>, b: &Gaussian<f64, 4>) -> f64 {
    let scale = a
        .mean
        .iter()
        .chain(a.cov.iter())
        .chain(b.mean.iter())
        .chain(b.cov.iter())
        .fold(1f64, |m, x| m.max(x.abs()));
    (a.mean - b.mean).amax().max((a.cov - b.cov).amax()) / scale
}

/// The fused filter and smoother run on `steps` against the oracle of the case's own
/// (true) steps: the largest relative mismatch.
fn oracle_mismatch(c: &Case, steps: &[FusedStep<f64, 2>], form: CovarianceUpdate) -> f64 {
    let n = c.steps.len();
    let oracle = FusedDenseOracle::new(&c.model, &c.prior, n, &blocks(c));
    let kf = KalmanFilter::new(&c.model).with_covariance_update(form);
    let out = kf.filter_fused(&c.prior, steps).unwrap();
    let smoothed = kf.smooth(&out).unwrap();
    let mut worst = 0f64;
    for k in 0..n {
        worst = worst.max(distance(&out.filtered[k], &oracle.filtered[k]));
    }
    for k in 0..=n {
        worst = worst.max(distance(&smoothed.states[k], &oracle.smoothed[k]));
    }
    let l = oracle.log_likelihood;
    worst.max((out.log_likelihood - l).abs() / l.abs().max(1.0))
}

/// Each step of `steps` fused at once against the sequential updates of the case's own
/// step from the same predicted belief: the largest relative mismatch of the posterior,
/// the log-likelihood term and the NIS (the observed count must agree exactly).
fn sequential_mismatch(c: &Case, steps: &[FusedStep<f64, 2>], form: CovarianceUpdate) -> f64 {
    let kf = KalmanFilter::new(&c.model).with_covariance_update(form);
    let mut state = c.prior;
    let mut worst = 0f64;
    for (truth, tried) in c.steps.iter().zip(steps) {
        let predicted = kf.predict(&state);
        let fused = kf.update_fused(&predicted, tried).unwrap();
        let mut seq = kf.update(&predicted, &truth.radar).unwrap();
        let (mut ll, mut nis, mut observed) = (seq.log_likelihood, seq.nis, seq.observed);
        for s in &truth.sensors {
            seq = kf.update_sensor(&seq.posterior, s).unwrap();
            ll += seq.log_likelihood;
            nis += seq.nis;
            observed += seq.observed;
        }
        if tried.sensors.len() == truth.sensors.len() {
            assert_eq!(fused.observed, observed);
            assert_eq!(fused.observed, truth.observed_count());
        }
        let rel = |a: f64, b: f64| (a - b).abs() / 1f64.max(a.abs()).max(b.abs());
        worst = worst
            .max(distance(&fused.posterior, &seq.posterior))
            .max(rel(fused.log_likelihood, ll))
            .max(rel(fused.nis, nis));
        state = seq.posterior;
    }
    worst
}

const CASES: u64 = 30;

#[test]
fn merged_positions_update_matches_the_dense_oracle() {
    for seed in 0..CASES {
        for coupled in [false, true] {
            let c = case(seed, coupled, 6);
            for form in FORMS {
                let w = oracle_mismatch(&c, &c.steps, form);
                assert!(
                    w <= ORACLE_REL,
                    "seed {seed} coupled {coupled} {form:?}: {w:e}"
                );
            }
        }
    }
}

#[test]
fn merged_positions_update_matches_the_sequential_updates() {
    let mut worst = 0f64;
    for seed in 0..CASES {
        for coupled in [false, true] {
            let c = case(seed, coupled, 6);
            for form in FORMS {
                let w = sequential_mismatch(&c, &c.steps, form);
                worst = worst.max(w);
                assert!(
                    w <= MERGED_FIXES_REL,
                    "seed {seed} coupled {coupled} {form:?}: {w:e}"
                );
            }
        }
    }
    eprintln!("worst relative mismatch against the sequential updates: {worst:e}");
}

/// Negative control: a fused step that drops one drone fix (the last of each step) is
/// caught by both oracles, in every case and form.
#[test]
fn dropping_a_drone_fix_is_caught() {
    for seed in 0..CASES {
        for coupled in [false, true] {
            let c = case(seed, coupled, 6);
            let mut steps = c.steps.clone();
            for s in &mut steps {
                s.sensors.pop();
            }
            for form in FORMS {
                let w = oracle_mismatch(&c, &steps, form);
                assert!(w > 1e3 * ORACLE_REL, "seed {seed} {coupled}: {w:e}");
                let w = sequential_mismatch(&c, &steps, form);
                assert!(w > 1e3 * MERGED_FIXES_REL, "seed {seed} {coupled}: {w:e}");
            }
        }
    }
}

/// Negative control: a fused step that gives the drone fixes the radar's `R` is caught
/// by both oracles.
#[test]
fn the_radars_r_for_drone_fixes_is_caught() {
    for seed in 0..CASES {
        for coupled in [false, true] {
            let c = case(seed, coupled, 6);
            let steps: Vec<_> = c
                .steps
                .iter()
                .map(|s| {
                    let sensors = s
                        .sensors
                        .iter()
                        .map(|f| SensorFix::new(*f.fix(), *c.model.obs_cov()).unwrap())
                        .collect();
                    FusedStep::new(s.radar, sensors)
                })
                .collect();
            for form in FORMS {
                let w = oracle_mismatch(&c, &steps, form);
                assert!(w > 1e3 * ORACLE_REL, "seed {seed} {coupled}: {w:e}");
                let w = sequential_mismatch(&c, &steps, form);
                assert!(w > 1e3 * MERGED_FIXES_REL, "seed {seed} {coupled}: {w:e}");
            }
        }
    }
}

/// The cached information of a sensor fix is the inverse of its covariance, and its
/// `ln det` the covariance's (against the closed forms of a 2 x 2 matrix).
#[test]
fn a_sensor_fixs_information_is_its_inverse_covariance() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..200 {
        let scale = rng.random_range(0.1..30.0);
        let cov = random_cov(&mut rng, scale);
        let f = SensorFix::new(Fix::full(Vector2::zeros()), cov).unwrap();
        let det = cov[(0, 0)] * cov[(1, 1)] - cov[(0, 1)] * cov[(1, 0)];
        let inv = Matrix2::new(cov[(1, 1)], -cov[(0, 1)], -cov[(1, 0)], cov[(0, 0)]) / det;
        assert!((f.information() - inv).amax() <= 1e-10 * inv.amax());
        assert!((f.ln_det_cov() - det.ln()).abs() <= 1e-10 * (1.0 + det.ln().abs()));
    }
}

/// Bad input on the fast path's steps is still a typed error: a non-finite radar
/// component with full drone fixes.
#[test]
fn a_non_finite_radar_fix_with_drone_fixes_is_a_typed_error() {
    let c = case(1, false, 2);
    let kf = KalmanFilter::new(&c.model);
    let mut steps = c.steps.clone();
    steps[1].radar = Fix::full(Vector2::new(f64::NAN, 1.0));
    assert!(matches!(
        kf.filter_fused(&c.prior, &steps),
        Err(Error::NonFinite { index: 2, .. })
    ));
}

//! Multi-sensor fusion (issue 16, point 2): the fused filter, the RTS smoother on its
//! output, the forecast and the log-likelihood against the dense joint Gaussian of the
//! states and every sensor's fix (`common::FusedDenseOracle`), with lost fixes of any
//! sensor and lost radar components; the negative controls drop a drone fix or give it
//! the radar's `R`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::tolerance::ORACLE_REL;
use common::{FusedDenseOracle, OracleBlock};
use nalgebra::{Matrix2, Matrix2x4, SMatrix, SVector, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Error, FilterOutput, Fix, FusedStep, Gaussian, KalmanFilter,
    LinearGaussian, SensorFix, filter_fused_steps,
};

const FORMS: [CovarianceUpdate; 4] = [
    CovarianceUpdate::Joseph,
    CovarianceUpdate::JosephUpper,
    CovarianceUpdate::Standard,
    CovarianceUpdate::SquareRoot,
];

struct Case {
    model: LinearGaussian<f64, 4, 2>,
    prior: Gaussian<f64, 4>,
    steps: Vec<FusedStep<f64, 2>>,
}

fn random_cov(rng: &mut ChaCha8Rng, scale: f64) -> Matrix2<f64> {
    let a = Matrix2::from_fn(|_, _| rng.random_range(-1.0..1.0) * scale);
    a * a.transpose() + Matrix2::identity() * (0.05 * scale * scale)
}

fn random_fix(rng: &mut ChaCha8Rng, truth: &Vector2<f64>, p_lost: f64) -> Fix<f64, 2> {
    let mut v = [None; 2];
    for (i, slot) in v.iter_mut().enumerate() {
        if rng.random::<f64>() >= p_lost {
            *slot = Some(truth[i] + rng.random_range(-10.0..10.0));
        }
    }
    Fix::partial(v)
}

/// A random case: `paper = true` the paper's viscous target (the filter's structured
/// fast paths: kinematic transition, position fix), else a random `T` and `C` (the
/// general paths). `n` steps; each has a radar fix (each component lost with
/// probability 0.25) and 0 to 3 drone fixes (each component lost with probability 0.1),
/// with covariances from 0.5 m² to a few hundred; step 1 always has one full drone fix.
fn case(seed: u64, paper: bool, n: usize) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = if paper {
        let target = ContinuousModel::viscous(rng.random_range(0.0..0.3), 0.5).unwrap();
        LinearGaussian::from_continuous(
            &target,
            1.0,
            track_core::position_observation().unwrap(),
            Matrix2::identity() * 225.0,
        )
        .unwrap()
    } else {
        let t = SMatrix::<f64, 4, 4>::from_fn(|i, j| {
            f64::from(u8::from(i == j)) + rng.random_range(-0.3..0.3)
        });
        let q = {
            let a = SMatrix::<f64, 4, 4>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            a * a.transpose() + SMatrix::identity() * 0.1
        };
        let c = Matrix2x4::from_fn(|_, _| rng.random_range(-1.5..1.5));
        LinearGaussian::from_matrices(t, q, c, random_cov(&mut rng, 6.0)).unwrap()
    };
    let prior = Gaussian::new(
        SVector::from_fn(|_, _| rng.random_range(-5.0..5.0)),
        SMatrix::<f64, 4, 4>::identity() * 20.0,
    )
    .unwrap();
    let steps = (1..=n)
        .map(|k| {
            let truth = Vector2::new(k as f64 * 3.0, -(k as f64));
            let radar = random_fix(&mut rng, &truth, 0.25);
            let count = if k == 1 {
                1
            } else {
                rng.random_range(0..4usize)
            };
            let sensors = (0..count)
                .map(|j| {
                    let scale = rng.random_range(0.7..15.0);
                    let cov = random_cov(&mut rng, scale);
                    let p_lost = if k == 1 && j == 0 { 0.0 } else { 0.1 };
                    SensorFix::new(random_fix(&mut rng, &truth, p_lost), cov).unwrap()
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

/// The largest mismatch, relative to the scale of each compared quantity, of the fused
/// filter, smoother, forecast (horizon 3) and log-likelihood against the oracle.
fn worst_mismatch(c: &Case, steps: &[FusedStep<f64, 2>], form: CovarianceUpdate) -> f64 {
    let n = c.steps.len();
    let h = 3;
    let oracle = FusedDenseOracle::new(&c.model, &c.prior, n + h, &blocks(c));
    let kf = KalmanFilter::new(&c.model).with_covariance_update(form);
    let out = kf.filter_fused(&c.prior, steps).unwrap();
    let smoothed = kf.smooth(&out).unwrap();
    let forecast = kf.forecast_after(&out, h).unwrap();
    let mut worst = 0f64;
    let mut cmp = |a: &Gaussian<f64, 4>, b: &Gaussian<f64, 4>| {
        let scale = a
            .mean
            .iter()
            .chain(a.cov.iter())
            .chain(b.mean.iter())
            .chain(b.cov.iter())
            .fold(1f64, |m, x| m.max(x.abs()));
        let d = (a.mean - b.mean)
            .abs()
            .max()
            .max((a.cov - b.cov).abs().max());
        worst = worst.max(d / scale);
    };
    for k in 1..=n {
        cmp(&out.filtered[k - 1], &oracle.filtered[k - 1]);
    }
    for k in 0..=n {
        cmp(&smoothed.states[k], &oracle.smoothed[k]);
    }
    for j in 1..=h {
        cmp(forecast.marginal(j).unwrap(), &oracle.filtered[n + j - 1]);
    }
    let l = oracle.log_likelihood;
    worst.max((out.log_likelihood - l).abs() / l.abs().max(1.0))
}

const CASES: u64 = 40;

#[test]
fn fused_filter_smoother_forecast_match_dense_oracle_with_lost_fixes() {
    for seed in 0..CASES {
        for paper in [true, false] {
            let c = case(seed, paper, 6);
            for form in FORMS {
                let w = worst_mismatch(&c, &c.steps, form);
                assert!(
                    w <= ORACLE_REL,
                    "seed {seed} paper {paper} {form:?}: worst relative mismatch {w:e}"
                );
            }
        }
    }
}

/// Negative control: a filter that drops one drone fix (the first step's) is off the
/// oracle by far more than the tolerance, in every case and form.
#[test]
fn fused_filter_rejects_dropping_a_drone_fix() {
    for seed in 0..CASES {
        for paper in [true, false] {
            let c = case(seed, paper, 6);
            let mut steps = c.steps.clone();
            steps[0].sensors.pop();
            for form in FORMS {
                let w = worst_mismatch(&c, &steps, form);
                assert!(w > 1e3 * ORACLE_REL, "seed {seed} paper {paper}: {w:e}");
            }
        }
    }
}

/// Negative control: a filter that gives the drone fixes the radar's `R` is off the
/// oracle by far more than the tolerance.
#[test]
fn fused_filter_rejects_radar_r_for_drone_fixes() {
    for seed in 0..CASES {
        for paper in [true, false] {
            let c = case(seed, paper, 6);
            let steps: Vec<_> = c
                .steps
                .iter()
                .map(|s| {
                    FusedStep::new(
                        s.radar,
                        s.sensors
                            .iter()
                            .map(|f| SensorFix::new(*f.fix(), *c.model.obs_cov()).unwrap())
                            .collect(),
                    )
                })
                .collect();
            for form in FORMS {
                let w = worst_mismatch(&c, &steps, form);
                assert!(w > 1e3 * ORACLE_REL, "seed {seed} paper {paper}: {w:e}");
            }
        }
    }
}

#[test]
fn radar_only_fused_steps_equal_the_plain_filter_bit_for_bit() {
    for seed in 0..10 {
        for paper in [true, false] {
            let c = case(seed, paper, 8);
            let fixes: Vec<_> = c.steps.iter().map(|s| s.radar).collect();
            let steps: Vec<_> = fixes.iter().map(|f| FusedStep::radar_only(*f)).collect();
            for form in [CovarianceUpdate::Joseph, CovarianceUpdate::Standard] {
                let kf = KalmanFilter::new(&c.model).with_covariance_update(form);
                assert_eq!(
                    kf.filter_fused(&c.prior, &steps).unwrap(),
                    kf.filter(&c.prior, &fixes).unwrap()
                );
            }
        }
    }
}

#[test]
fn fused_step_scores_add_up_over_sensors() {
    let c = case(3, true, 6);
    let kf = KalmanFilter::new(&c.model);
    let out = kf.filter_fused(&c.prior, &c.steps).unwrap();
    for (k, s) in c.steps.iter().enumerate() {
        assert_eq!(out.observed[k], s.observed_count());
    }
    let sum: f64 = out.log_likelihood_terms.iter().sum();
    assert!((sum - out.log_likelihood).abs() <= 1e-12 * sum.abs());
}

#[test]
fn per_step_models_give_the_constant_model_result() {
    let c = case(5, true, 6);
    let models = vec![c.model.clone(); c.steps.len()];
    let mut out = FilterOutput::default();
    filter_fused_steps(
        &models.as_slice(),
        CovarianceUpdate::Joseph,
        &c.prior,
        &c.steps,
        &mut out,
    )
    .unwrap();
    let kf = KalmanFilter::new(&c.model);
    assert_eq!(out, kf.filter_fused(&c.prior, &c.steps).unwrap());
    // Too few models: a typed error.
    assert!(matches!(
        filter_fused_steps(
            &&models[..3],
            CovarianceUpdate::Joseph,
            &c.prior,
            &c.steps,
            &mut out
        ),
        Err(Error::DimensionMismatch { .. })
    ));
}

#[test]
fn bad_sensor_fixes_are_typed_errors() {
    let ok = Matrix2::new(2.0, 0.5, 0.5, 1.0);
    assert!(matches!(
        SensorFix::new(Fix::full(Vector2::new(f64::NAN, 0.0)), ok),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        SensorFix::new(
            Fix::full(Vector2::zeros()),
            Matrix2::new(2.0, 0.5, 0.4, 1.0)
        ),
        Err(Error::NotSymmetric { .. })
    ));
    assert!(matches!(
        SensorFix::new(
            Fix::full(Vector2::zeros()),
            Matrix2::new(1.0, 2.0, 2.0, 1.0)
        ),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        SensorFix::new(
            Fix::full(Vector2::zeros()),
            Matrix2::new(f64::INFINITY, 0.0, 0.0, 1.0)
        ),
        Err(Error::NonFinite { .. })
    ));
    let c = case(1, true, 2);
    let kf = KalmanFilter::new(&c.model);
    assert!(matches!(
        kf.filter_fused(&c.prior, &[]),
        Err(Error::EmptySequence { .. })
    ));
}

/// Full sensor fixes of a step are merged into one information-weighted fix (one update
/// instead of `J`): the same posterior, log-likelihood and NIS as updating with each in
/// turn, to rounding (`MERGED_FIXES_REL`).
#[test]
fn merged_full_sensor_fixes_equal_sequential_updates() {
    use common::tolerance::MERGED_FIXES_REL;
    for seed in 0..20 {
        for paper in [true, false] {
            let c = case(seed, paper, 1);
            let kf = KalmanFilter::new(&c.model);
            let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
            let sensors: Vec<_> = (0..3)
                .map(|_| {
                    let scale = rng.random_range(0.7..15.0);
                    let cov = random_cov(&mut rng, scale);
                    let v =
                        Vector2::new(rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0));
                    SensorFix::new(Fix::full(v), cov).unwrap()
                })
                .collect();
            let step = FusedStep::new(c.steps[0].radar, sensors.clone());
            let predicted = kf.predict(&c.prior);
            let merged = kf.update_fused(&predicted, &step).unwrap();
            let mut seq = kf.update(&predicted, &step.radar).unwrap();
            let (mut ll, mut nis, mut obs) = (seq.log_likelihood, seq.nis, seq.observed);
            for s in &sensors {
                seq = kf.update_sensor(&seq.posterior, s).unwrap();
                ll += seq.log_likelihood;
                nis += seq.nis;
                obs += seq.observed;
            }
            let scale = |a: f64, b: f64| 1f64.max(a.abs()).max(b.abs());
            assert!(
                (merged.log_likelihood - ll).abs()
                    <= MERGED_FIXES_REL * scale(ll, merged.log_likelihood)
            );
            assert!((merged.nis - nis).abs() <= MERGED_FIXES_REL * scale(nis, merged.nis));
            assert_eq!(merged.observed, obs);
            let d = (merged.posterior.cov - seq.posterior.cov)
                .abs()
                .max()
                .max((merged.posterior.mean - seq.posterior.mean).abs().max());
            let sc = seq
                .posterior
                .cov
                .abs()
                .max()
                .max(seq.posterior.mean.abs().max())
                .max(1.0);
            assert!(d <= MERGED_FIXES_REL * sc, "seed {seed}: {d:e}");
        }
    }
}

/// Shifts every observed component of `fix` by `-shift`.
fn shifted(fix: &Fix<f64, 2>, shift: &Vector2<f64>) -> Fix<f64, 2> {
    Fix::partial([
        fix.get(0).map(|v| v - shift[0]),
        fix.get(1).map(|v| v - shift[1]),
    ])
}

/// Known control inputs through the fused filter (issues 14 and 16 together). Oracle:
/// with the deterministic offset `d_k = T d_{k-1} + b_k`, `d_0 = 0`, the state
/// `z_k = x_k - d_k` follows the model without inputs and every sensor's fix becomes
/// `y - C d_k`; so the fused filter with inputs must equal the fused filter without
/// them on the shifted fixes, its means moved by `d_k` and its covariances and
/// log-likelihood unchanged (the no-input fused filter is checked against the dense
/// joint Gaussian above). Negative control: the same comparison without the inputs in
/// the filter misses by the size of the inputs (about 1, against `ORACLE_REL`).
#[test]
fn fused_filter_with_inputs_matches_the_offset_oracle() {
    for seed in 0..6 {
        for paper in [true, false] {
            let c = case(40 + seed, paper, 10);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let effects: Vec<SVector<f64, 4>> = (0..10)
                .map(|_| SVector::from_fn(|_, _| rng.random_range(-2.0..2.0)))
                .collect();
            let inputs = track_core::ControlInputs::from_effects(effects.clone()).unwrap();
            let t = *c.model.transition();
            let cm = *c.model.observation();
            let mut d = SVector::<f64, 4>::zeros();
            let mut offsets = vec![];
            let shifted_steps: Vec<_> = c
                .steps
                .iter()
                .zip(&effects)
                .map(|(s, b)| {
                    d = t * d + b;
                    offsets.push(d);
                    let y = cm * d;
                    FusedStep::new(
                        shifted(&s.radar, &y),
                        s.sensors
                            .iter()
                            .map(|f| SensorFix::new(shifted(f.fix(), &y), *f.cov()).unwrap())
                            .collect(),
                    )
                })
                .collect();
            for form in FORMS {
                let run = |with_inputs: bool| {
                    let mut out = FilterOutput::default();
                    if with_inputs {
                        filter_fused_steps(
                            &inputs.over(&c.model),
                            form,
                            &c.prior,
                            &c.steps,
                            &mut out,
                        )
                    } else {
                        filter_fused_steps(&&c.model, form, &c.prior, &c.steps, &mut out)
                    }
                    .unwrap();
                    out
                };
                let mut oracle = FilterOutput::default();
                filter_fused_steps(&&c.model, form, &c.prior, &shifted_steps, &mut oracle).unwrap();
                let mismatch = |out: &FilterOutput<f64, 4>| {
                    let mut worst: f64 = 0.0;
                    for k in 0..10 {
                        let scale = 1.0 + offsets[k].amax() + oracle.filtered[k].mean.amax();
                        let dm = (out.filtered[k].mean - oracle.filtered[k].mean - offsets[k])
                            .amax()
                            / scale;
                        let dp = (out.filtered[k].cov - oracle.filtered[k].cov).amax()
                            / oracle.filtered[k].cov.amax();
                        worst = worst.max(dm).max(dp);
                    }
                    let dl = (out.log_likelihood - oracle.log_likelihood).abs()
                        / (1.0 + oracle.log_likelihood.abs());
                    worst.max(dl)
                };
                let good = mismatch(&run(true));
                assert!(
                    good <= ORACLE_REL,
                    "seed {seed} paper {paper} {form:?}: {good:e}"
                );
                let control = mismatch(&run(false));
                assert!(
                    control > 1e3 * ORACLE_REL,
                    "control seed {seed} paper {paper} {form:?}: {control:e}"
                );
            }
        }
    }
}

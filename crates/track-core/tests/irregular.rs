//! Fixes at irregular times, and the control input of the prediction.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, FilterOutput, Fix, Gaussian, IrregularModel, KalmanFilter,
    Smoothed, filter_steps, position_observation, simulate, smooth_steps,
};

#[test]
fn irregular_filter_equals_a_fine_regular_grid_with_lost_fixes_between() {
    // Fixes at t = 0.5, 1.5, 2.0, 3.5, ... (multiples of 0.5 s with gaps). Oracle: the
    // regular 0.5 s filter with the fixes at the other grid times lost; exp(A D) and the
    // Van Loan integral compose (semigroup), so both are the same posterior.
    let target = ContinuousModel::viscous(0.15, 0.7).unwrap();
    let r = Matrix2::identity() * 9.0;
    let irregular =
        IrregularModel::new(target.clone(), 0.5, position_observation().unwrap(), r).unwrap();
    let fine = irregular.nominal().clone();
    let prior =
        Gaussian::new(Vector4::new(0.0, 0.0, 1.0, 2.0), Matrix4::identity() * 20.0).unwrap();
    let grid = 40;
    let sim = simulate(&&fine, &prior, grid, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
    let keep: Vec<usize> = (0..grid).filter(|k| k % 3 != 1 && k % 7 != 5).collect();
    let times: Vec<f64> = keep.iter().map(|&k| 0.5 * (k + 1) as f64).collect();
    let fixes: Vec<Fix<f64, 2>> = keep.iter().map(|&k| sim.fixes[k]).collect();
    let models = irregular.models_for_times(0.0, &times).unwrap();
    let mut out = FilterOutput::default();
    filter_steps(&&models, CovarianceUpdate::Joseph, &prior, &fixes, &mut out).unwrap();

    let dense_fixes: Vec<Fix<f64, 2>> = (0..grid)
        .map(|k| {
            if keep.contains(&k) {
                sim.fixes[k]
            } else {
                Fix::missing()
            }
        })
        .collect();
    let kf = KalmanFilter::new(&fine);
    let regular = kf.filter(&prior, &dense_fixes).unwrap();
    let close = |a: &[f64], b: &[f64]| {
        let scale = a.iter().chain(b).fold(1f64, |m, x| m.max(x.abs()));
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9 * scale)
    };
    for (i, &k) in keep.iter().enumerate() {
        assert!(
            close(
                out.filtered[i].mean.as_slice(),
                regular.filtered[k].mean.as_slice()
            ),
            "mean at fix {i}"
        );
        assert!(
            close(
                out.filtered[i].cov.as_slice(),
                regular.filtered[k].cov.as_slice()
            ),
            "cov at fix {i}"
        );
    }
    assert!(
        (out.log_likelihood - regular.log_likelihood).abs() < 1e-9 * regular.log_likelihood.abs()
    );
    let mut smoothed = Smoothed::default();
    smooth_steps(&&models, &out, &mut smoothed).unwrap();
    let regular_s = kf.smooth(&regular).unwrap();
    for (i, &k) in keep.iter().enumerate() {
        assert!(close(
            smoothed.states[i + 1].mean.as_slice(),
            regular_s.states[k + 1].mean.as_slice()
        ));
        assert!(close(
            smoothed.states[i + 1].cov.as_slice(),
            regular_s.states[k + 1].cov.as_slice()
        ));
    }
    assert!(close(
        smoothed.states[0].cov.as_slice(),
        regular_s.states[0].cov.as_slice()
    ));
}

#[test]
fn prediction_with_input_adds_the_command_effect_to_the_mean_only() {
    let target = ContinuousModel::viscous(0.5, 0.2).unwrap();
    let model = track_core::LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity(),
    )
    .unwrap();
    let kf = KalmanFilter::new(&model);
    let state = Gaussian::new(Vector4::new(1.0, 2.0, 3.0, 4.0), Matrix4::identity()).unwrap();
    let input = nalgebra::Matrix4x2::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0);
    let f = target.discretise_input(&input, 1.0).unwrap();
    let u = Vector2::new(0.5, -0.25);
    let with = kf.predict_with_input(&state, &(f * u));
    let without = kf.predict(&state);
    assert_eq!(with.cov, without.cov);
    assert!((with.mean - (model.transition() * state.mean + f * u)).amax() < 1e-14);
}

//! Known control inputs `x_k = T x_{k-1} + B u_k + φ_k` through the batch filter, the
//! smoother (both covariance forms and the square-root one), forecasts and simulation,
//! against two oracles: the dense joint Gaussian with the input as a known mean shift,
//! and the state augmented with a constant (a closed form: `[x; 1]` with
//! `T' = [[T, b_k], [0, 1]]`). Each claim has its negative control beside it (a smoother
//! that drops the input, a filter without it, an input one step late), and bad inputs
//! are typed errors naming the step.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::DenseOracle;
use common::tolerance::{ORACLE_REL, REFERENCE_REL};
use nalgebra::{Matrix2, Matrix4, Matrix4x2, SMatrix, SVector, Vector2, Vector4};
use rand::distr::Distribution;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, ControlInputs, CovarianceUpdate, Error, FilterOutput, Fix, Gaussian,
    KalmanFilter, LinearGaussian, Smoothed, SquareRootFilter, SquareRootOutput, filter_sqrt_steps,
    filter_steps, forecast_steps, position_observation, simulate, smooth_steps,
};

type Model = LinearGaussian<f64, 4, 2>;

fn model() -> Model {
    let target = ContinuousModel::viscous(0.2, 0.5).unwrap();
    LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap()
}

/// A general model (no fast-path structure): random transition near the identity,
/// random positive definite noises, a random full observation.
fn general_model(rng: &mut ChaCha8Rng) -> Model {
    let t = Matrix4::identity() + Matrix4::from_fn(|_, _| rng.random_range(-0.3..0.3));
    let a = Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let q = a * a.transpose() + Matrix4::identity() * 0.1;
    let c = SMatrix::<f64, 2, 4>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let r0 = Matrix2::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let r = r0 * r0.transpose() + Matrix2::identity() * 0.5;
    LinearGaussian::from_matrices(t, q, c, r).unwrap()
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(1.0, -2.0, 1.0, 2.0),
        Matrix4::identity() * 20.0,
    )
    .unwrap()
}

/// Commands acting on the velocities: `B = [0; I]` (one second of acceleration).
fn b_matrix() -> Matrix4x2<f64> {
    Matrix4x2::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
}

/// `N` commands of a few m/s², seeded.
fn commands(n: usize, seed: u64) -> Vec<Vector2<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| Vector2::from_fn(|_, _| rng.random_range(-3.0..3.0)))
        .collect()
}

/// Fixes simulated with the inputs, some lost (whole and partial).
fn fixes(m: &Model, inputs: &ControlInputs<f64, 4>, n: usize, seed: u64) -> Vec<Fix<f64, 2>> {
    let sim = simulate(
        &inputs.over(m),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(seed),
    )
    .unwrap();
    let mut fixes = sim.fixes;
    for k in (2..n).step_by(5) {
        fixes[k] = Fix::missing();
    }
    for k in (3..n).step_by(7) {
        fixes[k] = Fix::partial([Some(fixes[k].value()[0]), None]);
    }
    fixes
}

/// The largest `|a - b|` relative to the largest entry of either (at least 1).
fn worst(a: &[f64], b: &[f64]) -> f64 {
    let scale = a.iter().chain(b).fold(1f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .fold(0f64, |m, (x, y)| m.max((x - y).abs() / scale))
}

/// The worst relative difference between a filter run and smoother output and the dense
/// oracle, over the filtered and smoothed means and covariances and the log-likelihood.
fn oracle_gap(
    out: &FilterOutput<f64, 4>,
    smoothed: &Smoothed<f64, 4>,
    oracle: &DenseOracle<4>,
) -> f64 {
    let mut w = worst(&[out.log_likelihood], &[oracle.log_likelihood]);
    for (f, o) in out.filtered.iter().zip(&oracle.filtered) {
        w = w.max(worst(f.mean.as_slice(), o.mean.as_slice()));
        w = w.max(worst(f.cov.as_slice(), o.cov.as_slice()));
    }
    assert_eq!(smoothed.states.len(), oracle.smoothed.len());
    for (s, o) in smoothed.states.iter().zip(&oracle.smoothed) {
        w = w.max(worst(s.mean.as_slice(), o.mean.as_slice()));
        w = w.max(worst(s.cov.as_slice(), o.cov.as_slice()));
    }
    w
}

fn cases() -> Vec<(Model, ControlInputs<f64, 4>, Vec<Fix<f64, 2>>)> {
    let mut out = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for seed in 0..6u64 {
        let n = 12 + 3 * seed as usize;
        let m = match seed % 3 {
            0 => model(),
            1 => model().without_structure(),
            _ => general_model(&mut rng),
        };
        let inputs = ControlInputs::new(&b_matrix(), &commands(n, 100 + seed)).unwrap();
        let f = fixes(&m, &inputs, n, 200 + seed);
        out.push((m, inputs, f));
    }
    out
}

const FORMS: [CovarianceUpdate; 4] = [
    CovarianceUpdate::Joseph,
    CovarianceUpdate::JosephUpper,
    CovarianceUpdate::Standard,
    CovarianceUpdate::SquareRoot,
];

#[test]
fn filter_smoother_and_likelihood_with_inputs_match_dense_oracle() {
    for (m, inputs, fixes) in cases() {
        let oracle = DenseOracle::with_inputs(&m, &prior(), &fixes, inputs.effects());
        for form in FORMS {
            let mut out = FilterOutput::default();
            filter_steps(&inputs.over(&m), form, &prior(), &fixes, &mut out).unwrap();
            let mut smoothed = Smoothed::default();
            smooth_steps(&inputs.over(&m), &out, &mut smoothed).unwrap();
            let gap = oracle_gap(&out, &smoothed, &oracle);
            assert!(gap <= ORACLE_REL, "{form:?}: gap {gap:e}");
            // The KalmanFilter method is the same run; the smoother needs no inputs.
            let kf = KalmanFilter::new(&m).with_covariance_update(form);
            let same = kf.filter_with_inputs(&prior(), &fixes, &inputs).unwrap();
            assert_eq!(same, out);
            assert_eq!(kf.smooth(&same).unwrap(), smoothed);
        }
    }
}

/// Negative control of the smoother: the same output with the inputs taken out of its
/// predicted means (`m_{k+1|k} = T m_{k|k}`, a smoother that ignores `b_{k+1}`) must miss
/// the oracle by far more than the tolerance.
#[test]
fn smoother_that_drops_the_input_rejects_dense_oracle() {
    for (m, inputs, fixes) in cases() {
        let oracle = DenseOracle::with_inputs(&m, &prior(), &fixes, inputs.effects());
        let mut out = KalmanFilter::new(&m)
            .filter_with_inputs(&prior(), &fixes, &inputs)
            .unwrap();
        for k in 0..out.len() {
            out.predicted[k].mean -= inputs.effects()[k];
        }
        let smoothed = KalmanFilter::new(&m).smooth(&out).unwrap();
        let gap = oracle_gap(&out, &smoothed, &oracle);
        assert!(gap > 1e3 * ORACLE_REL, "gap {gap:e}");
    }
}

/// Negative control of the filter: without the inputs, the run misses the oracle.
#[test]
fn filter_without_the_input_rejects_dense_oracle() {
    for (m, inputs, fixes) in cases() {
        let oracle = DenseOracle::with_inputs(&m, &prior(), &fixes, inputs.effects());
        let kf = KalmanFilter::new(&m);
        let out = kf.filter(&prior(), &fixes).unwrap();
        let smoothed = kf.smooth(&out).unwrap();
        let gap = oracle_gap(&out, &smoothed, &oracle);
        assert!(gap > 1e3 * ORACLE_REL, "gap {gap:e}");
    }
}

/// The square-root filter's own output and smoother (the factors carried) with inputs.
#[test]
fn square_root_filter_and_smoother_with_inputs_match_dense_oracle() {
    for (m, inputs, fixes) in cases() {
        let oracle = DenseOracle::with_inputs(&m, &prior(), &fixes, inputs.effects());
        let mut out = SquareRootOutput::default();
        filter_sqrt_steps(&inputs.over(&m), None, &prior(), &fixes, &mut out).unwrap();
        let smoothed = SquareRootFilter::new(&m).unwrap().smooth(&out).unwrap();
        let gap = oracle_gap(&out.output, &smoothed.smoothed, &oracle);
        assert!(gap <= ORACLE_REL, "gap {gap:e}");
    }
}

/// The 5-state model `z = [x; 1]` with `T'_k = [[T, b_k], [0, 1]]`, `Q' = diag(Q, 0)`,
/// `C' = [C, 0]`, prior `diag(P0, 0)` around `[m0; 1]`: one model per step.
fn augmented(m: &Model, effects: &[SVector<f64, 4>]) -> Vec<LinearGaussian<f64, 5, 2>> {
    effects
        .iter()
        .map(|b| {
            let mut t = SMatrix::<f64, 5, 5>::zeros();
            t.fixed_view_mut::<4, 4>(0, 0).copy_from(m.transition());
            t.fixed_view_mut::<4, 1>(0, 4).copy_from(b);
            t[(4, 4)] = 1.0;
            let mut q = SMatrix::<f64, 5, 5>::zeros();
            q.fixed_view_mut::<4, 4>(0, 0).copy_from(m.process_cov());
            let mut c = SMatrix::<f64, 2, 5>::zeros();
            c.fixed_view_mut::<2, 4>(0, 0).copy_from(m.observation());
            LinearGaussian::from_matrices(t, q, c, *m.obs_cov()).unwrap()
        })
        .collect()
}

fn augmented_prior() -> Gaussian<f64, 5> {
    let p = prior();
    let mut cov = SMatrix::<f64, 5, 5>::zeros();
    cov.fixed_view_mut::<4, 4>(0, 0).copy_from(&p.cov);
    let mut mean = SVector::<f64, 5>::zeros();
    mean.fixed_rows_mut::<4>(0).copy_from(&p.mean);
    mean[4] = 1.0;
    Gaussian::new(mean, cov).unwrap()
}

/// The worst relative gap between the filter (and a forecast of `h` steps) with inputs
/// and the augmented model run on `effects` (the filter and forecast blocks of `x`).
fn augmented_gap(
    m: &Model,
    inputs: &ControlInputs<f64, 4>,
    fixes: &[Fix<f64, 2>],
    h: usize,
    effects: &[SVector<f64, 4>],
) -> f64 {
    let n = fixes.len();
    let kf = KalmanFilter::new(m);
    let out = kf.filter_with_inputs(&prior(), fixes, inputs).unwrap();
    let forecast = kf.forecast_after_with_inputs(&out, h, inputs).unwrap();
    let models = augmented(m, effects);
    let mut aug = FilterOutput::default();
    filter_steps(
        &models.as_slice(),
        CovarianceUpdate::Joseph,
        &augmented_prior(),
        fixes,
        &mut aug,
    )
    .unwrap();
    let aug_forecast = forecast_steps(&&models[n..], n, aug.last().unwrap(), h).unwrap();
    let mut w = worst(&[out.log_likelihood], &[aug.log_likelihood]);
    let pairs = out
        .filtered
        .iter()
        .zip(&aug.filtered)
        .chain(forecast.marginals().iter().zip(aug_forecast.marginals()));
    for (f, a) in pairs {
        let am: SVector<f64, 4> = a.mean.fixed_rows::<4>(0).into();
        let ac: SMatrix<f64, 4, 4> = a.cov.fixed_view::<4, 4>(0, 0).into();
        w = w.max(worst(f.mean.as_slice(), am.as_slice()));
        w = w.max(worst(f.cov.as_slice(), ac.as_slice()));
    }
    w
}

#[test]
fn inputs_equal_the_state_augmented_with_a_constant() {
    let m = model();
    let (n, h) = (20, 6);
    let inputs = ControlInputs::new(&b_matrix(), &commands(n + h, 9)).unwrap();
    let fixes = fixes(&m, &inputs, n, 10);
    let gap = augmented_gap(&m, &inputs, &fixes, h, inputs.effects());
    assert!(gap <= REFERENCE_REL, "gap {gap:e}");
}

/// Negative control: the augmented model fed the inputs one step late (`b_{k-1}` into
/// step `k`), an off-by-one of the time index, is far from the filter.
#[test]
fn inputs_one_step_late_reject_the_augmented_state() {
    let m = model();
    let (n, h) = (20, 6);
    let inputs = ControlInputs::new(&b_matrix(), &commands(n + h, 9)).unwrap();
    let fixes = fixes(&m, &inputs, n, 10);
    let mut late = vec![SVector::zeros()];
    late.extend_from_slice(&inputs.effects()[..n + h - 1]);
    let gap = augmented_gap(&m, &inputs, &fixes, h, &late);
    assert!(gap > 1e3 * REFERENCE_REL, "gap {gap:e}");
}

/// Sampled forecast paths carry the inputs: the mean of `N = 20000` paths at each step is
/// within 4.5 standard errors `sqrt(P_ii / N)` of the exact forecast mean (5 x 4 = 20
/// statistics, Bonferroni false-alarm rate 20 x 6.8e-6 = 1.4e-4); the same paths are far
/// from the forecast without inputs (the input's propagated shift here is at least
/// 1.8 m/s, 100 standard errors of the velocity mean: power 1).
#[test]
fn sampled_forecast_paths_with_inputs_have_the_forecast_mean() {
    let m = model();
    let kf = KalmanFilter::new(&m);
    let inputs = ControlInputs::new(&b_matrix(), &[Vector2::new(2.0, -2.0); 5]).unwrap();
    let now = prior();
    let forecast = forecast_steps(&inputs.over(&m), 0, &now, 5).unwrap();
    let plain = kf.forecast(&now, 5).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let count = 20_000;
    let mut sums = [SVector::<f64, 4>::zeros(); 5];
    for _ in 0..count {
        let path: Vec<SVector<f64, 4>> = forecast.sample(&mut rng);
        for (s, x) in sums.iter_mut().zip(&path) {
            *s += x;
        }
    }
    let (mut worst_in, mut least_plain) = (0f64, f64::INFINITY);
    for h in 1..=5 {
        let g = forecast.marginal(h).unwrap();
        let p = plain.marginal(h).unwrap();
        let mean = sums[h - 1] / count as f64;
        for i in 0..4 {
            let se = (g.cov[(i, i)] / count as f64).sqrt();
            worst_in = worst_in.max((mean[i] - g.mean[i]).abs() / se);
            if i >= 2 {
                least_plain = least_plain.min((mean[i] - p.mean[i]).abs() / se);
            }
        }
        assert_eq!(g.cov, p.cov, "the input shifts means only");
    }
    assert!(worst_in < 4.5, "z {worst_in}");
    assert!(least_plain > 4.5, "z {least_plain}");
}

#[test]
fn simulation_with_inputs_shifts_each_state_by_the_propagated_input() {
    let m = model();
    let n = 15;
    let inputs = ControlInputs::new(&b_matrix(), &commands(n, 3)).unwrap();
    let with = simulate(
        &inputs.over(&m),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(4),
    )
    .unwrap();
    let without = simulate(&&m, &prior(), n, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
    assert_eq!(with.initial, without.initial);
    let mut shift = SVector::<f64, 4>::zeros();
    for k in 0..n {
        shift = m.transition() * shift + inputs.effects()[k];
        let d = with.states[k] - without.states[k];
        assert!(
            (d - shift).amax() <= 1e-9 * shift.amax().max(1.0),
            "step {}",
            k + 1
        );
        // The same noise: the fixes differ by C times the shift.
        let dy = with.fixes[k].value() - without.fixes[k].value();
        assert!((dy - m.observation() * shift).amax() <= 1e-9 * shift.amax().max(1.0));
    }
    // Negative control: the shift is not zero (the inputs did something).
    assert!(shift.amax() > 1.0);
}

/// Zero inputs add exact zeros: the outputs are the plain filter's bit for bit, so the
/// input path changes no number of the model without inputs.
#[test]
fn zero_inputs_give_the_plain_filter_smoother_and_forecast_bit_for_bit() {
    for (m, _, fixes) in cases() {
        let n = fixes.len();
        let zero = ControlInputs::from_effects(vec![SVector::zeros(); n + 4]).unwrap();
        for form in FORMS {
            let kf = KalmanFilter::new(&m).with_covariance_update(form);
            let plain = kf.filter(&prior(), &fixes).unwrap();
            let with = kf.filter_with_inputs(&prior(), &fixes, &zero).unwrap();
            assert_eq!(plain, with);
            assert_eq!(
                kf.forecast_after(&plain, 4).unwrap().marginals(),
                kf.forecast_after_with_inputs(&with, 4, &zero)
                    .unwrap()
                    .marginals()
            );
        }
    }
}

fn at_step(e: Error) -> (usize, Error) {
    match e {
        Error::AtStep { step, source } => (step, *source),
        other => panic!("expected an error at a step, got {other:?}"),
    }
}

#[test]
fn non_finite_command_is_rejected_naming_its_step_and_component() {
    let mut u = commands(8, 1);
    // Negative control: the clean commands are accepted.
    assert!(ControlInputs::new(&b_matrix(), &u).is_ok());
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        u[4][1] = bad;
        let (step, source) = at_step(ControlInputs::new(&b_matrix(), &u).unwrap_err());
        assert_eq!(step, 5);
        assert_eq!(
            source,
            Error::NonFinite {
                what: "control input command",
                index: 1
            }
        );
    }
}

#[test]
fn non_finite_input_matrix_or_overflowing_effect_is_rejected() {
    let mut b = b_matrix();
    b[(3, 1)] = f64::NAN;
    assert_eq!(
        ControlInputs::new(&b, &commands(3, 1)).unwrap_err(),
        Error::NonFinite {
            what: "control input matrix B",
            index: 7
        }
    );
    // Finite B and u whose product overflows.
    let big = b_matrix() * 1e300;
    let u = vec![Vector2::new(1.0, 0.0), Vector2::new(1e10, 0.0)];
    let (step, source) = at_step(ControlInputs::new(&big, &u).unwrap_err());
    assert_eq!(step, 2);
    assert!(matches!(
        source,
        Error::NonFinite {
            what: "control input effect B u",
            index: 2
        }
    ));
    // Effects given directly.
    let mut e = vec![SVector::<f64, 4>::zeros(); 3];
    e[2][0] = f64::NAN;
    let (step, _) = at_step(ControlInputs::from_effects(e).unwrap_err());
    assert_eq!(step, 3);
    assert!(matches!(
        ControlInputs::<f64, 4>::from_effects(vec![]),
        Err(Error::EmptySequence { .. })
    ));
    assert!(matches!(
        ControlInputs::<f64, 4>::new(&b_matrix(), &[]),
        Err(Error::EmptySequence { .. })
    ));
}

/// Every batch function refuses inputs that cover fewer steps than it runs, naming the
/// inputs; one more input (the right count) runs (the negative control).
#[test]
fn too_few_inputs_are_a_dimension_mismatch_in_every_batch_function() {
    let m = model();
    let n = 10;
    let full = ControlInputs::new(&b_matrix(), &commands(n, 2)).unwrap();
    let fixes = fixes(&m, &full, n, 3);
    let short = ControlInputs::new(&b_matrix(), &commands(n - 1, 2)).unwrap();
    let mismatch = |e: Error| match e {
        Error::DimensionMismatch {
            what,
            expected,
            found,
        } => {
            assert!(what.starts_with("control inputs"), "{what}");
            (expected, found)
        }
        other => panic!("expected a dimension mismatch, got {other:?}"),
    };
    for form in FORMS {
        let mut out = FilterOutput::default();
        let e = filter_steps(&short.over(&m), form, &prior(), &fixes, &mut out).unwrap_err();
        assert_eq!(mismatch(e), (n, n - 1), "{form:?}");
        filter_steps(&full.over(&m), form, &prior(), &fixes, &mut out).unwrap();
    }
    let mut sqrt = SquareRootOutput::default();
    let e = filter_sqrt_steps(&short.over(&m), None, &prior(), &fixes, &mut sqrt).unwrap_err();
    assert_eq!(mismatch(e), (n, n - 1));
    let e = simulate(
        &short.over(&m),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(1),
    )
    .unwrap_err();
    assert_eq!(mismatch(e), (n, n - 1));
    simulate(
        &full.over(&m),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(1),
    )
    .unwrap();
    let e = forecast_steps(&short.over(&m), 0, &prior(), n).unwrap_err();
    assert_eq!(mismatch(e), (n, n - 1));
    forecast_steps(&full.over(&m), 0, &prior(), n).unwrap();
    // The forecast after a run needs the measured and the forecast steps' inputs.
    let kf = KalmanFilter::new(&m);
    let out = kf.filter_with_inputs(&prior(), &fixes, &full).unwrap();
    let e = kf.forecast_after_with_inputs(&out, 1, &full).unwrap_err();
    assert_eq!(mismatch(e), (n + 1, n));
    let e = kf.filter_with_inputs(&prior(), &fixes, &short).unwrap_err();
    assert_eq!(mismatch(e), (n, n - 1));
    assert!(matches!(
        short.after(n, &m),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(full.after(n, &m).is_ok());
}

//! Known acceleration commands in the fit and in the irregular-interval model: the
//! input integral against the augmented exponential, the exact log-likelihood with
//! inputs against a dense joint Gaussian built from Van Loan's discretisation (regular
//! and irregular intervals), the ML fit with inputs against the truth and a local
//! brute-force grid, negative controls that ignore the inputs, and typed errors for bad
//! commands.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use nalgebra::{DMatrix, DVector, Matrix2, Matrix4, Matrix4x2, SMatrix, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, ControlInputs, Error, FitSettings, Fix, FixTimes, Gaussian, IrregularModel,
    MaximumLikelihood, ViscousParameters, position_observation, simulate, van_loan,
};

/// Closed form against the augmented exponential: both near machine precision on
/// entries of order one (as `DISCRETISATION_REL` of tests/common).
const INTEGRAL_REL: f64 = 1e-12;
/// The filter's `ln L` against the dense oracle's (an `(M n)`-dimensional Cholesky of
/// a well-conditioned covariance): rounding, far below 1e-8 relative (`ORACLE_REL`).
const ORACLE_REL: f64 = 1e-8;

const TRUTH: ViscousParameters = ViscousParameters {
    viscosity: 0.5,
    accel_psd: 2.0,
    meas_std: 1.0,
};

const START: ViscousParameters = ViscousParameters {
    viscosity: 0.2,
    accel_psd: 0.7,
    meas_std: 3.0,
};

/// `B_u = [0; I]`.
fn velocity_input() -> Matrix4x2<f64> {
    Matrix4x2::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(5.0, -3.0, 1.0, 0.5),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 10.0, 10.0)),
    )
    .unwrap()
}

/// Strong, varying commands (up to 3 m/s², ten times the noise's `sqrt(q / dt)` scale).
fn commands(n: usize) -> Vec<Vector2<f64>> {
    (0..n)
        .map(|k| {
            let t = k as f64;
            Vector2::new(3.0 * (0.21 * t).sin(), 2.0 * (0.13 * t + 1.0).cos())
        })
        .collect()
}

/// Intervals 0.5 to 2 s.
fn times(n: usize) -> Vec<f64> {
    (1..=n)
        .scan(0.0, |t, k| {
            *t += 0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0);
            Some(*t)
        })
        .collect()
}

fn irregular(p: &ViscousParameters) -> IrregularModel<f64, 4, 2> {
    IrregularModel::new(
        ContinuousModel::viscous(p.viscosity, p.accel_psd).unwrap(),
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * p.meas_std.powi(2),
    )
    .unwrap()
}

/// `n` fixes at `times` (the prior at 0) of the truth driven by `u`, every 7th lost and
/// every 5th missing its `y2`.
fn simulated_log(times: &[f64], u: &[Vector2<f64>], seed: u64) -> Vec<Fix<f64, 2>> {
    let model = irregular(&TRUTH);
    let models = model.models_for_times(0.0, times).unwrap();
    let inputs = model
        .inputs_for_times(0.0, times, &velocity_input(), u)
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut fixes = simulate(
        &inputs.over(models.as_slice()),
        &prior(),
        times.len(),
        &mut rng,
    )
    .unwrap()
    .fixes;
    for (k, f) in fixes.iter_mut().enumerate() {
        if k % 7 == 3 {
            *f = Fix::missing();
        } else if k % 5 == 1 {
            *f = Fix::partial([f.get(0), None]);
        }
    }
    fixes
}

/// The oracle: `ln p(y_{1:n})` of the stacked Gaussian of the observed components,
/// by dense linear algebra. Each interval's `T`, `Q` from Van Loan's block exponential
/// and its input `F u` from the augmented exponential `exp([[A, B_u], [0, 0]] D)` (not
/// the closed forms under test); the marginal moments
/// `μ_k = T_k μ_{k-1} + F_k u_k`, `Σ_k = T_k Σ_{k-1} T_kᵀ + Q_k`, the cross covariances
/// `Cov(x_k, x_j) = T_k .. T_{j+1} Σ_j`; `with_inputs = false` drops the inputs.
fn dense_log_likelihood(
    p: &ViscousParameters,
    times: &[f64],
    u: &[Vector2<f64>],
    fixes: &[Fix<f64, 2>],
    with_inputs: bool,
) -> f64 {
    let n = fixes.len();
    let continuous = ContinuousModel::<f64, 4>::viscous(p.viscosity, p.accel_psd).unwrap();
    let c = position_observation::<f64, 4, 2>().unwrap();
    let mut mean = vec![prior().mean];
    let mut cov = vec![prior().cov];
    let mut trans = vec![Matrix4::identity()];
    let mut prev = 0.0;
    for k in 1..=n {
        let dt = times[k - 1] - prev;
        prev = times[k - 1];
        let d = van_loan(continuous.drift(), continuous.diffusion(), dt).unwrap();
        let f = continuous.discretise_input(&velocity_input(), dt).unwrap();
        let shift = if with_inputs {
            f * u[k - 1]
        } else {
            Vector4::zeros()
        };
        mean.push(d.transition * mean[k - 1] + shift);
        cov.push(d.transition * cov[k - 1] * d.transition.transpose() + d.process_cov);
        trans.push(d.transition);
    }
    // Cov(x_k, x_j), k >= j.
    let cross = |k: usize, j: usize| -> Matrix4<f64> {
        let mut m = cov[j];
        for t in &trans[(j + 1)..=k] {
            m = t * m;
        }
        m
    };
    let rows: Vec<(usize, usize)> = (1..=n)
        .flat_map(|k| (0..2).map(move |a| (k, a)))
        .filter(|&(k, a)| fixes[k - 1].observed()[a])
        .collect();
    let m = rows.len();
    let r = p.meas_std.powi(2);
    let syy = DMatrix::from_fn(m, m, |i, j| {
        let ((k, a), (l, b)) = (rows[i], rows[j]);
        let x = if k >= l {
            c * cross(k, l) * c.transpose()
        } else {
            (c * cross(l, k) * c.transpose()).transpose()
        };
        x[(a, b)] + if i == j { r } else { 0.0 }
    });
    let resid = DVector::from_fn(m, |i, _| {
        let (k, a) = rows[i];
        fixes[k - 1].value()[a] - (c * mean[k])[a]
    });
    let ch = syy.cholesky().expect("oracle covariance positive definite");
    let q = resid.dot(&ch.solve(&resid));
    -0.5 * (m as f64 * (2.0 * std::f64::consts::PI).ln() + ch.ln_determinant() + q)
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn input_integral_matches_augmented_exponential() {
    // Both branches of the closed form (x = g D below and above 0.5) and g = 0.
    for g in [0.0, 1e-6, 0.05, 0.3, 0.7, 2.0, 9.0] {
        let target = ContinuousModel::<f64, 4>::viscous(g, 1.3).unwrap();
        for dt in [0.1, 0.7, 1.0, 2.5] {
            let closed = target.input_integral(dt).unwrap();
            let augmented = target.discretise_input(&Matrix4::identity(), dt).unwrap();
            for (a, b) in closed.iter().zip(augmented.iter()) {
                assert!(close(*a, *b, INTEGRAL_REL), "g {g} dt {dt}: {a} vs {b}");
            }
        }
    }
    // A general model (no closed form) takes the augmented exponential itself.
    let rotation = ContinuousModel::<f64, 2>::new(
        SMatrix::<f64, 2, 2>::new(0.0, 1.0, -1.0, 0.0),
        SMatrix::<f64, 2, 2>::identity(),
    )
    .unwrap();
    let phi = rotation.input_integral(1.0).unwrap();
    // ∫_0^1 [[cos s, sin s], [-sin s, cos s]] ds.
    let (s1, c1) = (1f64.sin(), 1f64.cos());
    let exact = SMatrix::<f64, 2, 2>::new(s1, 1.0 - c1, c1 - 1.0, s1);
    for (a, b) in phi.iter().zip(exact.iter()) {
        assert!(close(*a, *b, INTEGRAL_REL), "{a} vs {b}");
    }
}

#[test]
fn input_integral_check_rejects_the_uniform_motion_integral() {
    // The negative control: the g = 0 integral (D²/2, D) used at g = 0.5 is caught.
    let target = ContinuousModel::<f64, 4>::viscous(0.5, 1.0).unwrap();
    let augmented = target.discretise_input(&Matrix4::identity(), 1.0).unwrap();
    let wrong = ContinuousModel::<f64, 4>::viscous(0.0, 1.0)
        .unwrap()
        .input_integral(1.0)
        .unwrap();
    assert!(
        wrong
            .iter()
            .zip(augmented.iter())
            .any(|(a, b)| !close(*a, *b, INTEGRAL_REL))
    );
}

#[test]
fn irregular_inputs_are_the_exact_discretisation_of_each_interval() {
    let model = irregular(&TRUTH);
    let t = times(12);
    let u = commands(12);
    let inputs = model
        .inputs_for_times(0.0, &t, &velocity_input(), &u)
        .unwrap();
    let target = model.continuous();
    let mut prev = 0.0;
    for (k, (&tk, uk)) in t.iter().zip(&u).enumerate() {
        let f = target
            .discretise_input(&velocity_input(), tk - prev)
            .unwrap();
        prev = tk;
        let want = f * uk;
        let got = inputs.effect(k + 1).unwrap();
        for (a, b) in got.iter().zip(want.iter()) {
            assert!(close(*a, *b, INTEGRAL_REL), "step {}: {a} vs {b}", k + 1);
        }
    }
    // Equal intervals give the regular source of the nominal interval's F.
    let even: Vec<f64> = (1..=12).map(f64::from).collect();
    let timed = model
        .inputs_for_times(0.0, &even, &velocity_input(), &u)
        .unwrap();
    let f = target.discretise_input(&velocity_input(), 1.0).unwrap();
    let regular = ControlInputs::new(&f, &u).unwrap();
    for (a, b) in timed.effects().iter().zip(regular.effects()) {
        assert!((a - b).amax() <= INTEGRAL_REL * b.amax().max(1.0));
    }
}

#[test]
fn regular_log_likelihood_with_accelerations_matches_dense_oracle() {
    let n = 30;
    let even: Vec<f64> = (1..=n).map(|k| k as f64).collect();
    let u = commands(n);
    let fixes = simulated_log(&even, &u, 11);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 })
        .unwrap()
        .with_accelerations(&u)
        .unwrap();
    for p in [TRUTH, START] {
        let oracle = dense_log_likelihood(&p, &even, &u, &fixes, true);
        let ll = ml.log_likelihood(&p).unwrap();
        assert!(close(ll, oracle, ORACLE_REL), "{ll} vs dense {oracle}");
    }
}

#[test]
fn irregular_log_likelihood_with_accelerations_matches_dense_oracle() {
    let n = 30;
    let t = times(n);
    let u = commands(n);
    let fixes = simulated_log(&t, &u, 12);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &prior,
        FixTimes::Timestamped { t0: 0.0, times: &t },
    )
    .unwrap()
    .with_accelerations(&u)
    .unwrap();
    for p in [TRUTH, START] {
        let oracle = dense_log_likelihood(&p, &t, &u, &fixes, true);
        let ll = ml.log_likelihood(&p).unwrap();
        assert!(close(ll, oracle, ORACLE_REL), "{ll} vs dense {oracle}");
    }
}

#[test]
fn log_likelihood_check_rejects_ignored_inputs() {
    // The negative controls: the problem without its commands, and the oracle without
    // them, miss the oracle with them by far more than the tolerance (the commands move
    // the target by tens of metres against a radar of 1 m).
    let n = 30;
    let t = times(n);
    let u = commands(n);
    let fixes = simulated_log(&t, &u, 12);
    let prior = prior();
    let ignoring = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &prior,
        FixTimes::Timestamped { t0: 0.0, times: &t },
    )
    .unwrap();
    let oracle = dense_log_likelihood(&TRUTH, &t, &u, &fixes, true);
    let ll = ignoring.log_likelihood(&TRUTH).unwrap();
    assert!(!close(ll, oracle, ORACLE_REL), "{ll} vs {oracle}");
    let without = dense_log_likelihood(&TRUTH, &t, &u, &fixes, false);
    assert!(close(ll, without, ORACLE_REL), "{ll} vs {without}");
}

/// `|θ̂ - θ| / se(θ̂)` per parameter, on the log scale.
fn z_scores(fit: &track_core::FitReport) -> [f64; 3] {
    let truth = TRUTH.to_log();
    let est = fit.parameters().to_log();
    let se = fit.estimates().map(|e| e.log_std_error);
    [0, 1, 2].map(|i| (est[i] - truth[i]).abs() / se[i])
}

/// The largest `ln L` on a 5 x 5 x 5 grid of step `0.25 se(ln θ)` around the estimate,
/// other than the estimate itself.
fn local_grid_max(ml: &MaximumLikelihood<4, 2>, fit: &track_core::FitReport) -> f64 {
    let u = fit.parameters().to_log();
    let se = fit.estimates().map(|e| e.log_std_error);
    let mut best = f64::NEG_INFINITY;
    for i in -2i32..=2 {
        for j in -2i32..=2 {
            for k in -2i32..=2 {
                if (i, j, k) == (0, 0, 0) {
                    continue;
                }
                let x = [
                    u[0] + 0.25 * se[0] * f64::from(i),
                    u[1] + 0.25 * se[1] * f64::from(j),
                    u[2] + 0.25 * se[2] * f64::from(k),
                ];
                best = best.max(ml.log_likelihood_at_log(&x).unwrap());
            }
        }
    }
    best
}

#[test]
fn fit_with_accelerations_recovers_the_truth_and_beats_its_grid() {
    // 300 irregular fixes of a commanded target. With the commands the estimate is
    // within 3.5 standard errors of the truth in each coordinate (a false alarm has
    // probability about 3 x 4.7e-4 under a correct fit) and no point of a local grid is
    // higher. The negative control fits the same log without the commands: the
    // unmodelled 2-3 m/s² of command inflate q by orders of its standard error, which
    // the same z check catches.
    let n = 300;
    let t = times(n);
    let u = commands(n);
    let fixes = simulated_log(&t, &u, 21);
    let prior = prior();
    let timed = FixTimes::Timestamped { t0: 0.0, times: &t };
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, timed)
        .unwrap()
        .with_accelerations(&u)
        .unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    let z = z_scores(&fit);
    assert!(z.iter().all(|&z| z < 3.5), "z {z:?}, fit {fit:?}");
    assert!(fit.log_likelihood >= local_grid_max(&ml, &fit) - 1e-6);

    let ignoring = MaximumLikelihood::<4, 2>::new(&fixes, &prior, timed).unwrap();
    let wrong = ignoring.fit(&START, &FitSettings::default()).unwrap();
    let z = z_scores(&wrong);
    assert!(
        z.iter().any(|&z| z > 3.5),
        "ignoring the inputs passed: z {z:?}"
    );
}

#[test]
fn fit_with_accelerations_on_regular_intervals_recovers_the_truth() {
    // As above on a regular log (the shared-F path).
    let n = 300;
    let even: Vec<f64> = (1..=n).map(|k| k as f64).collect();
    let u = commands(n);
    let fixes = simulated_log(&even, &u, 22);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 })
        .unwrap()
        .with_accelerations(&u)
        .unwrap();
    let fit = ml.fit(&START, &FitSettings::default()).unwrap();
    let z = z_scores(&fit);
    assert!(z.iter().all(|&z| z < 3.5), "z {z:?}, fit {fit:?}");
    assert!(fit.log_likelihood >= local_grid_max(&ml, &fit) - 1e-6);
}

#[test]
fn bad_commands_are_typed_errors() {
    let n = 20;
    let t = times(n);
    let u = commands(n);
    let fixes = simulated_log(&t, &u, 3);
    let prior = prior();
    let ml =
        || MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 }).unwrap();
    assert_eq!(
        ml().with_accelerations(&u[..19]).unwrap_err(),
        Error::DimensionMismatch {
            what: "acceleration commands (one per fix)",
            expected: 20,
            found: 19
        }
    );
    let mut bad = u.clone();
    bad[6] = Vector2::new(0.0, f64::INFINITY);
    assert_eq!(
        ml().with_accelerations(&bad).unwrap_err(),
        Error::AtStep {
            step: 7,
            source: Box::new(Error::NonFinite {
                what: "acceleration command",
                index: 1
            })
        }
    );
    let model = irregular(&TRUTH);
    assert!(matches!(
        model.inputs_for_times(0.0, &t, &velocity_input(), &u[..5]),
        Err(Error::DimensionMismatch {
            expected: 20,
            found: 5,
            ..
        })
    ));
    assert!(matches!(
        model.inputs_for_times(0.0, &t, &velocity_input(), &bad),
        Err(Error::AtStep { step: 7, .. })
    ));
    let mut late = t.clone();
    late[3] = late[2];
    assert!(matches!(
        model.inputs_for_times(0.0, &late, &velocity_input(), &u),
        Err(Error::InvalidParameter {
            name: "fix time",
            ..
        })
    ));
}

#[test]
fn bad_settings_and_a_stopped_optimiser_are_typed_errors() {
    // Settings are validated before any work; an optimiser given no iterations is
    // NotConverged with its last state (the start) and the log-likelihood there, never a
    // success, also with the commands (the boundary fallback does not hide it).
    let n = 40;
    let t = times(n);
    let u = commands(n);
    let fixes = simulated_log(&t, &u, 4);
    let prior = prior();
    let ml = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &prior,
        FixTimes::Timestamped { t0: 0.0, times: &t },
    )
    .unwrap()
    .with_accelerations(&u)
    .unwrap();
    let nan = FitSettings {
        accept_gradient: f64::NAN,
        ..FitSettings::default()
    };
    assert!(matches!(
        ml.fit(&START, &nan),
        Err(Error::InvalidParameter {
            name: "accept_gradient",
            ..
        })
    ));
    let none = FitSettings {
        max_iterations: 0,
        ..FitSettings::default()
    };
    match ml.fit(&START, &none) {
        Err(Error::NotConverged {
            iterations,
            last,
            log_likelihood,
            ..
        }) => {
            assert_eq!(iterations, 0);
            for (a, b) in last.iter().zip(START.to_array()) {
                assert!((a - b).abs() <= 1e-12 * b, "{last:?}");
            }
            let at_start = ml.log_likelihood(&START).unwrap();
            assert!((log_likelihood - at_start).abs() <= 1e-9 * at_start.abs());
        }
        other => panic!("expected NotConverged, got {other:?}"),
    }
}

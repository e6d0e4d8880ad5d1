//! The validated-by-construction closed form (`LinearGaussian::set_viscous_dynamics`,
//! used by `IrregularModel::model_for` and `IntervalModels::refresh`, whose interval terms
//! are kept across refreshes at the last few viscosities) against the path it replaces,
//! recomputed here from the public API: `ContinuousModel::viscous(g, q)?.discretise(dt)?`
//! handed to `LinearGaussian::with_dynamics` (closed form, full validation, structure
//! detection). Bit for bit: the models (every entry and the detected structure), the
//! errors, the filter's whole output and the fit's log-likelihood on irregular logs whose
//! intervals are all distinct, with lost and partial fixes, at a sequence of parameters
//! that revisits viscosities (as a fit's central differences do). Negative controls: a
//! model left at the previous viscosity (a stale cache) and an interval 1 % off differ.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use nalgebra::{Matrix2, SVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, FilterOutput, Fix, FixTimes, Gaussian, IrregularModel,
    LinearGaussian, MaximumLikelihood, PaperModel, StepModels, ViscousParameters, filter_steps,
    position_observation, simulate,
};

/// The former path: the closed form with every check and the structure detected.
fn reference(
    base: &PaperModel,
    g: f64,
    q: f64,
    dt: f64,
    scale: f64,
) -> track_core::Result<PaperModel> {
    let mut d = ContinuousModel::<f64, 4>::viscous(g, q)?.discretise(dt)?;
    d.process_cov = d.process_cov.map(|v| scale * v);
    base.with_dynamics(&d)
}

fn logspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / (n - 1) as f64).exp())
        .collect()
}

fn radar(sigma: f64) -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, sigma).unwrap()
}

/// Over a grid of `g` (0 and 1e-9 to 50 1/s), `q` (0 and 1e-6 to 1e6), `D` (1e-4 to 1e3
/// s) and noise scales, and for both a structured and an unstructured base model: the
/// same result (model or error) as the validating path. This is also the check that the
/// skipped validation (`check_covariance` of the closed form's `Q`) never rejects one.
#[test]
fn set_viscous_dynamics_is_with_dynamics_of_the_closed_form_bit_for_bit() {
    let mut gs = logspace(1e-9, 50.0, 23);
    gs.push(0.0);
    let mut qs = logspace(1e-6, 1e6, 7);
    qs.push(0.0);
    let bases = [radar(4.0), radar(0.3).without_structure()];
    let mut checked = 0;
    for base in &bases {
        // The target of the in-place writes starts elsewhere (another g, D).
        let mut slot = base.clone();
        slot.set_viscous_dynamics(0.7, 2.0, 0.25, 1.0).unwrap();
        for &g in &gs {
            for &q in &qs {
                for &dt in &logspace(1e-4, 1e3, 15) {
                    for scale in [1.0, 0.37, 5.0] {
                        let want = reference(base, g, q, dt, scale);
                        let got = slot.set_viscous_dynamics(g, q, dt, scale);
                        match want {
                            Ok(m) => {
                                got.unwrap();
                                assert_eq!(slot, m, "g {g} q {q} dt {dt} scale {scale}");
                                for (a, b) in slot.process_cov().iter().zip(m.process_cov().iter())
                                {
                                    assert_eq!(a.to_bits(), b.to_bits());
                                }
                                assert_eq!(
                                    slot.transition_is_kinematic(),
                                    m.transition_is_kinematic()
                                );
                                assert_eq!(slot.process_separable(), m.process_separable());
                                assert_eq!(slot.axes_separable(), m.axes_separable());
                                assert!(slot.transition_is_kinematic() && slot.process_separable());
                            }
                            Err(e) => assert_eq!(got.unwrap_err(), e, "g {g} q {q} dt {dt}"),
                        }
                        checked += 1;
                    }
                }
            }
        }
    }
    assert!(checked > 15_000, "{checked}");
}

/// Overflow is still an error (`Q` beyond `f64::MAX`), the same as the validating path's,
/// and bad scalars are typed errors that leave the model unchanged.
#[test]
fn overflow_and_bad_scalars_are_errors_and_leave_the_model_unchanged() {
    let base = radar(4.0);
    let mut slot = base.clone();
    let want = reference(&base, 1e-12, 1e300, 1e30, 1.0).unwrap_err();
    assert_eq!(
        slot.set_viscous_dynamics(1e-12, 1e300, 1e30, 1.0)
            .unwrap_err(),
        want
    );
    assert!(
        matches!(want, track_core::Error::NonFinite { .. }),
        "{want:?}"
    );
    assert_eq!(slot, base);
    for (g, q, dt, s) in [
        (-0.1, 0.5, 1.0, 1.0),
        (f64::NAN, 0.5, 1.0, 1.0),
        (0.1, -0.5, 1.0, 1.0),
        (0.1, f64::INFINITY, 1.0, 1.0),
        (0.1, 0.5, 0.0, 1.0),
        (0.1, 0.5, -1.0, 1.0),
        (0.1, 0.5, f64::NAN, 1.0),
        (0.1, 0.5, 1.0, -1.0),
        (0.1, 0.5, 1.0, f64::NAN),
    ] {
        let e = slot.set_viscous_dynamics(g, q, dt, s).unwrap_err();
        assert!(
            matches!(e, track_core::Error::InvalidParameter { .. }),
            "{e:?}"
        );
        assert_eq!(slot, base);
    }
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        SVector::from([0.0, 0.0, 1.0, -1.0]),
        nalgebra::Matrix4::from_diagonal(&SVector::from([25.0, 25.0, 4.0, 4.0])),
    )
    .unwrap()
}

fn irregular(g: f64, q: f64, sigma: f64, first: f64) -> IrregularModel<f64, 4, 2> {
    IrregularModel::new(
        ContinuousModel::viscous(g, q).unwrap(),
        first,
        position_observation().unwrap(),
        Matrix2::identity() * (sigma * sigma),
    )
    .unwrap()
}

/// Every interval distinct (clock jitter around a 1 s period, a few long gaps).
fn jittered_times(n: usize) -> Vec<f64> {
    (1..=n)
        .scan(0.0, |t, k| {
            *t += 1.0 + 0.3 * ((k as f64) * 0.7).sin() + if k % 37 == 0 { 4.0 } else { 0.0 };
            Some(*t)
        })
        .collect()
}

/// Fixes simulated at `times`, every 7th lost and every 5th missing its `y2`.
fn log(times: &[f64], seed: u64) -> Vec<Fix<f64, 2>> {
    let models = irregular(0.1, 0.5, 4.0, times[0])
        .models_for_times(0.0, times)
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut fixes = simulate(&models.as_slice(), &prior(), times.len(), &mut rng)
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

/// The per-fix models of the former path: the nominal model (the first interval) with
/// each interval's closed form through `with_dynamics`.
fn reference_models(g: f64, q: f64, sigma: f64, times: &[f64]) -> Vec<PaperModel> {
    let c = ContinuousModel::<f64, 4>::viscous(g, q).unwrap();
    let nominal = LinearGaussian::from_continuous(
        &c,
        times[0],
        position_observation().unwrap(),
        Matrix2::identity() * (sigma * sigma),
    )
    .unwrap();
    let mut prev = 0.0;
    times
        .iter()
        .map(|&t| {
            let dt = t - prev;
            prev = t;
            nominal.with_dynamics(&c.discretise(dt).unwrap()).unwrap()
        })
        .collect()
}

fn run<Ms: StepModels<f64, 4, 2>>(models: &Ms, fixes: &[Fix<f64, 2>]) -> FilterOutput<f64, 4> {
    let mut out = FilterOutput::with_capacity(fixes.len());
    filter_steps(models, CovarianceUpdate::Joseph, &prior(), fixes, &mut out).unwrap();
    out
}

/// A fit's pattern of evaluations: a point, its central differences in `ln g`, `ln q`
/// and `ln σ`, a new point, and back to an old viscosity after three others (evicted
/// from the kept terms).
fn thetas() -> Vec<(f64, f64, f64)> {
    let h = 1e-4f64.exp();
    let mut out = Vec::new();
    for (g, q, s) in [(0.1, 0.5, 4.0), (0.13, 0.8, 3.0), (0.02, 0.3, 5.0)] {
        out.extend([
            (g, q, s),
            (g * h, q, s),
            (g / h, q, s),
            (g, q * h, s),
            (g, q / h, s),
            (g, q, s * h),
            (g, q, s / h),
        ]);
    }
    out.push((0.1, 0.5, 4.0));
    out.push((0.1, 0.2, 7.0));
    out
}

/// `IntervalModels::refresh` through a fit's sequence of parameters on a log whose
/// intervals are all distinct: every step's model, the filter's whole output and the fit's
/// `ln L` equal, bit for bit, the former per-fix path at every evaluation.
#[test]
fn refreshed_models_and_fit_log_likelihood_are_the_former_path_bit_for_bit() {
    let times = jittered_times(400);
    let fixes = log(&times, 11);
    let p = prior();
    let ml = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &p,
        FixTimes::Timestamped {
            t0: 0.0,
            times: &times,
        },
    )
    .unwrap();
    let mut steps = irregular(0.5, 1.0, 2.0, times[0])
        .interval_models(0.0, &times)
        .unwrap();
    assert_eq!(steps.index().distinct().len(), times.len());
    let mut lls = Vec::new();
    for (g, q, s) in thetas() {
        let want = reference_models(g, q, s, &times);
        steps.refresh(&irregular(g, q, s, times[0])).unwrap();
        for k in 1..=times.len() {
            assert_eq!((&steps).at(k), &want[k - 1], "θ ({g}, {q}, {s}), step {k}");
        }
        let a = run(&&steps, &fixes);
        let b = run(&want.as_slice(), &fixes);
        assert_eq!(a, b);
        let theta = ViscousParameters {
            viscosity: g,
            accel_psd: q,
            meas_std: s,
        };
        let ll = ml.log_likelihood(&theta).unwrap();
        assert_eq!(
            ll.to_bits(),
            b.log_likelihood.to_bits(),
            "θ ({g}, {q}, {s})"
        );
        lls.push(ll);
    }
    assert!(run(&&steps, &fixes).observed.contains(&0));
    // Each parameter moves ln L: a source that kept an earlier evaluation's models would
    // fail the equalities above.
    for w in lls.windows(2) {
        assert_ne!(w[0], w[1]);
    }
}

/// The negative controls: the models of the previous viscosity refreshed with the new
/// `q` and `σ` only (what a cache keyed on the wrong parameter would hand out), or one
/// interval 1 % long, change `ln L` far beyond rounding.
#[test]
fn control_stale_viscosity_or_an_interval_off_differs() {
    let times = jittered_times(400);
    let fixes = log(&times, 11);
    let good = run(&reference_models(0.13, 0.8, 3.0, &times).as_slice(), &fixes).log_likelihood;
    let stale = run(&reference_models(0.1, 0.8, 3.0, &times).as_slice(), &fixes).log_likelihood;
    assert!((stale - good).abs() > 1e-3, "{stale} vs {good}");
    let mut off = times.clone();
    for t in &mut off[199..] {
        *t += 0.01 * (times[199] - times[198]);
    }
    let mut models = reference_models(0.13, 0.8, 3.0, &times);
    models[199] = reference_models(0.13, 0.8, 3.0, &off)[199].clone();
    let shifted = run(&models.as_slice(), &fixes).log_likelihood;
    assert!((shifted - good).abs() > 1e-6, "{shifted} vs {good}");
    // And the refreshed source follows g: after g changes it is not the stale one.
    let mut steps = irregular(0.1, 0.8, 3.0, times[0])
        .interval_models(0.0, &times)
        .unwrap();
    steps.refresh(&irregular(0.13, 0.8, 3.0, times[0])).unwrap();
    assert_eq!(
        run(&&steps, &fixes).log_likelihood.to_bits(),
        good.to_bits()
    );
}

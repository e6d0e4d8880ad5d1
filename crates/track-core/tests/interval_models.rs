//! One discretisation per distinct interval (`IntervalModels`) against the per-fix models
//! of `IrregularModel::models_for_times` (the oracle: the path the fit used before):
//! the filter's whole output and the fit's log-likelihood bit for bit, on irregular logs
//! with lost and partial fixes, with and without commands, with repeated intervals and
//! with all intervals distinct; negative controls: a source with one interval off by
//! 1 % (and one with its steps mapped to the wrong interval) differs, so the equality
//! checks can fail; typed errors for bad times as `models_for_times`'.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use nalgebra::{Matrix2, SVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Error, FilterOutput, Fix, FixTimes, Gaussian, IntervalIndex,
    IrregularModel, LinearGaussian, MaximumLikelihood, StepModels, ViscousParameters, filter_steps,
    position_observation, simulate,
};

fn irregular(g: f64, q: f64, sigma: f64, first: f64) -> IrregularModel<f64, 4, 2> {
    IrregularModel::new(
        ContinuousModel::viscous(g, q).unwrap(),
        first,
        position_observation().unwrap(),
        Matrix2::identity() * (sigma * sigma),
    )
    .unwrap()
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        SVector::from([0.0, 0.0, 1.0, -1.0]),
        nalgebra::Matrix4::from_diagonal(&SVector::from([25.0, 25.0, 4.0, 4.0])),
    )
    .unwrap()
}

/// A few repeated intervals (a radar period, its multiples after drop-outs, a late
/// fix), as in `benches::paper::irregular_times`.
fn repeated_times(n: usize) -> Vec<f64> {
    (1..=n)
        .scan(0.0, |t, k| {
            *t += 0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0);
            Some(*t)
        })
        .collect()
}

/// Every interval distinct (clock jitter).
fn jittered_times(n: usize) -> Vec<f64> {
    (1..=n)
        .scan(0.0, |t, k| {
            *t += 1.0 + 0.3 * ((k as f64) * 0.7).sin();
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

fn run<Ms: StepModels<f64, 4, 2>>(models: &Ms, fixes: &[Fix<f64, 2>]) -> FilterOutput<f64, 4> {
    let mut out = FilterOutput::with_capacity(fixes.len());
    filter_steps(models, CovarianceUpdate::Joseph, &prior(), fixes, &mut out).unwrap();
    out
}

#[test]
fn filter_over_interval_models_is_bit_for_bit_the_per_fix_filter() {
    for times in [repeated_times(300), jittered_times(300)] {
        let fixes = log(&times, 3);
        let model = irregular(0.1, 0.5, 4.0, times[0]);
        let per_fix = model.models_for_times(0.0, &times).unwrap();
        let steps = model.interval_models(0.0, &times).unwrap();
        for k in 1..=times.len() {
            assert_eq!((&steps).at(k), &per_fix[k - 1], "step {k}");
        }
        let a = run(&&steps, &fixes);
        let b = run(&per_fix.as_slice(), &fixes);
        assert_eq!(a, b);
        assert_eq!(a.log_likelihood.to_bits(), b.log_likelihood.to_bits());
        assert!(a.observed.contains(&0) && a.observed.contains(&1));
    }
    // The repeated log has 11 nominal intervals, a few more as floating-point
    // differences of accumulated times (each kept apart: equality is exact); the
    // jittered one n.
    let repeated = IntervalIndex::new(0.0, &repeated_times(300)).unwrap();
    assert!(
        (11..=60).contains(&repeated.distinct().len()),
        "{}",
        repeated.distinct().len()
    );
    assert_eq!(
        IntervalIndex::new(0.0, &jittered_times(300))
            .unwrap()
            .distinct()
            .len(),
        300
    );
    for k in 1..=300 {
        let t = repeated_times(300);
        let dt = t[k - 1] - if k == 1 { 0.0 } else { t[k - 2] };
        assert_eq!(repeated.interval(k).to_bits(), dt.to_bits());
    }
}

/// The negative controls: one step's interval 1 % long (what a cache keyed on a rounded
/// interval would do), or two slots swapped (a wrong map), changes the filter's `ln L`
/// far beyond rounding, so the bit-for-bit equality above can fail.
#[test]
fn control_one_interval_off_by_one_percent_differs() {
    let times = repeated_times(300);
    let fixes = log(&times, 3);
    let model = irregular(0.1, 0.5, 4.0, times[0]);
    let steps = model.interval_models(0.0, &times).unwrap();
    let good = run(&&steps, &fixes).log_likelihood;

    let mut wrong = model.models_for_times(0.0, &times).unwrap();
    let k = 100;
    let dt = times[k - 1] - times[k - 2];
    wrong[k - 1] = model.model_for(dt * 1.01).unwrap().into_owned();
    let off = run(&wrong.as_slice(), &fixes).log_likelihood;
    assert!((off - good).abs() > 1e-6, "{off} vs {good}");

    // Steps mapped to the neighbouring interval's model.
    let distinct = steps.distinct_models();
    let index = steps.index();
    let shifted: Vec<LinearGaussian<f64, 4, 2>> = (1..=times.len())
        .map(|k| distinct[(index.slot(k) + 1) % distinct.len()].clone())
        .collect();
    let off = run(&shifted.as_slice(), &fixes).log_likelihood;
    assert!((off - good).abs() > 1.0, "{off} vs {good}");
}

/// The fit's log-likelihood on a timestamped log (which now keeps one `IntervalModels`
/// across evaluations) against the per-fix path it used before, recomputed here: bit for
/// bit at a sequence of parameters (so a stale refresh would show), with and without
/// acceleration commands.
#[test]
fn fit_log_likelihood_is_bit_for_bit_the_per_fix_path() {
    let times = repeated_times(200);
    let fixes = log(&times, 5);
    let p = prior();
    let commands: Vec<SVector<f64, 2>> = (0..times.len())
        .map(|k| SVector::from([(k as f64 * 0.3).sin(), (k as f64 * 0.2).cos()]))
        .collect();
    let plain = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &p,
        FixTimes::Timestamped {
            t0: 0.0,
            times: &times,
        },
    )
    .unwrap();
    let driven = MaximumLikelihood::<4, 2>::new(
        &fixes,
        &p,
        FixTimes::Timestamped {
            t0: 0.0,
            times: &times,
        },
    )
    .unwrap()
    .with_accelerations(&commands)
    .unwrap();
    let b_u = nalgebra::Matrix4x2::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0);
    let thetas = [
        (0.1, 0.5, 4.0),
        (0.3, 2.0, 1.5),
        (0.1, 0.5, 4.0),
        (1e-3, 0.05, 9.0),
        (2.0, 0.5, 4.0),
    ];
    let mut previous = None;
    for (g, q, s) in thetas {
        let theta = ViscousParameters {
            viscosity: g,
            accel_psd: q,
            meas_std: s,
        };
        let model = irregular(g, q, s, times[0]);
        let per_fix = model.models_for_times(0.0, &times).unwrap();
        let expected = run(&per_fix.as_slice(), &fixes).log_likelihood;
        let got = plain.log_likelihood(&theta).unwrap();
        assert_eq!(got.to_bits(), expected.to_bits(), "θ = {theta:?}");
        let inputs = model
            .inputs_for_times(0.0, &times, &b_u, &commands)
            .unwrap();
        let expected = run(&inputs.over(per_fix.as_slice()), &fixes).log_likelihood;
        let got = driven.log_likelihood(&theta).unwrap();
        assert_eq!(
            got.to_bits(),
            expected.to_bits(),
            "θ = {theta:?} with commands"
        );
        // Control: the parameters change ln L, so a source that kept the first
        // evaluation's models would fail the equality.
        if let Some(prev) = previous {
            assert_ne!(prev, got);
        }
        previous = Some(got);
    }
}

#[test]
fn bad_times_are_typed_errors_as_for_models_for_times() {
    let model = irregular(0.1, 0.5, 4.0, 1.0);
    let cases: [&[f64]; 4] = [&[], &[1.0, 1.0], &[1.0, f64::NAN], &[-1.0]];
    for times in cases {
        let a = IntervalIndex::new(0.0, times).unwrap_err();
        let b = model.models_for_times(0.0, times).unwrap_err();
        assert_eq!(a, b, "times {times:?}");
        assert!(matches!(
            a,
            Error::EmptySequence { .. } | Error::InvalidParameter { .. } | Error::NonFinite { .. }
        ));
        assert_eq!(model.interval_models(0.0, times).unwrap_err(), b);
    }
}

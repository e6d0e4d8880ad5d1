//! The fit's results pinned, bit for bit, to those of the code before the
//! validated-by-construction closed form and the kept interval terms (issue 14; the
//! values below were printed by `print_golden` on commit a0f1325, before the change):
//! estimates, standard errors, log-likelihood, the observed information and the number of
//! iterations, on a regular log, a log whose intervals repeat and one whose intervals are
//! all distinct (clock jitter), the last two with lost and partial fixes. A fit is a
//! deterministic function of the log-likelihood values it asks for, so any change in one
//! bit of one evaluation shows here.
//!
//! Negative control: the same fit on the jittered log with one interval 1e-9 s longer
//! (far below any physical meaning) changes the pinned bits, so the comparison can fail.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use nalgebra::{Matrix2, SVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, FitReport, FitSettings, Fix, FixTimes, Gaussian, IrregularModel,
    MaximumLikelihood, PaperModel, ViscousParameters, position_observation, simulate,
};

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        SVector::from([0.0, 0.0, 2.0, 1.0]),
        nalgebra::Matrix4::from_diagonal(&SVector::from([25.0, 25.0, 4.0, 4.0])),
    )
    .unwrap()
}

fn repeated_times(n: usize) -> Vec<f64> {
    (1..=n)
        .scan(0.0, |t, k| {
            *t += 0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0);
            Some(*t)
        })
        .collect()
}

fn jittered_times(n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    (0..n)
        .scan(0.0, |t, _| {
            let u: f64 = rng.random();
            *t += 1.0 + 0.1 * (u - 0.5);
            Some(*t)
        })
        .collect()
}

fn lost_log(times: &[f64], seed: u64) -> Vec<Fix<f64, 2>> {
    let model = IrregularModel::new(
        ContinuousModel::viscous(0.1, 0.5).unwrap(),
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    let models = model.models_for_times(0.0, times).unwrap();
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

const START: ViscousParameters = ViscousParameters {
    viscosity: 0.2,
    accel_psd: 0.25,
    meas_std: 8.0,
};

/// The bits of a report: the three estimates and standard errors, `ln L`, the observed
/// information's six entries, the gradient norm and the iterations.
fn bits(r: &FitReport) -> Vec<u64> {
    let mut out = Vec::new();
    for e in r.estimates() {
        out.push(e.estimate.to_bits());
        out.push(e.std_error.to_bits());
    }
    out.push(r.log_likelihood.to_bits());
    for i in 0..3 {
        for j in i..3 {
            out.push(r.log_information[(i, j)].to_bits());
        }
    }
    out.push(r.gradient_norm.to_bits());
    out.push(r.iterations);
    out
}

fn fit_regular() -> Vec<u64> {
    let model =
        PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, 4.0).unwrap();
    let p = prior();
    let fixes = simulate(&&model, &p, 300, &mut ChaCha8Rng::seed_from_u64(14))
        .unwrap()
        .fixes;
    let ml = MaximumLikelihood::<4, 2>::new(&fixes, &p, FixTimes::Regular { dt: 1.0 }).unwrap();
    bits(&ml.fit(&START, &FitSettings::default()).unwrap())
}

fn fit_timestamped(times: &[f64], fixes: &[Fix<f64, 2>]) -> Vec<u64> {
    let p = prior();
    let ml = MaximumLikelihood::<4, 2>::new(fixes, &p, FixTimes::Timestamped { t0: 0.0, times })
        .unwrap();
    bits(&ml.fit(&START, &FitSettings::default()).unwrap())
}

fn cases() -> [Vec<u64>; 3] {
    let repeated = repeated_times(300);
    let jittered = jittered_times(300);
    [
        fit_regular(),
        fit_timestamped(&repeated, &lost_log(&repeated, 5)),
        fit_timestamped(&jittered, &lost_log(&jittered, 6)),
    ]
}

/// Prints the bits of the three fits (run on the code before the change to pin them).
#[test]
#[ignore = "prints the golden values; run on the reference commit"]
fn print_golden() {
    for c in cases() {
        println!("{c:?}");
    }
}

const GOLDEN: [&[u64]; 3] = [
    &[
        4590521928657556441,
        4582559807252294904,
        4603027892266473999,
        4594001377742496052,
        4615525097803715532,
        4593422541433710053,
        13879019762997523981,
        4627446140384848896,
        13849834709730504704,
        13832623354595102720,
        4630007408043259392,
        4627460386123568896,
        4651659139864801376,
        4492976194247643420,
        18,
    ],
    &[
        4593734731641816003,
        4585248891593734894,
        4603965558424713504,
        4596297213548669441,
        4616105363023967528,
        4594894482169431401,
        13877507042987318300,
        4631360590978619392,
        13853282198875475200,
        13842048314406643712,
        4630389330934459392,
        4628232557005168896,
        4649064788318301376,
        4477063601722969910,
        17,
    ],
    &[
        4588105830228051673,
        4581450296630080419,
        4597951083398745466,
        4589716139284706917,
        4616330354529010866,
        4594660429732977435,
        13877385652759632272,
        4624813278338918400,
        13847373712801054208,
        13831413598941982720,
        4627727721056848896,
        4625426387210608896,
        4649827788617241376,
        4458794636352446354,
        18,
    ],
];

#[test]
fn fits_are_those_of_the_code_before_bit_for_bit() {
    let got = cases();
    for (i, (g, want)) in got.iter().zip(GOLDEN).enumerate() {
        assert_eq!(g.as_slice(), want, "case {i}");
    }
}

/// The control: one interval of the jittered log 1e-9 s longer changes the bits.
#[test]
fn control_an_interval_a_nanosecond_longer_changes_the_bits() {
    let jittered = jittered_times(300);
    let fixes = lost_log(&jittered, 6);
    let mut nudged = jittered.clone();
    for t in &mut nudged[150..] {
        *t += 1e-9;
    }
    assert_ne!(
        fit_timestamped(&nudged, &fixes).as_slice(),
        GOLDEN[2],
        "a 1 ns change left every bit of the fit unchanged"
    );
}

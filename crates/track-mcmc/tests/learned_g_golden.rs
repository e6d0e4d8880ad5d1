//! The learned-g chain pinned, bit for bit, to the chain of the code before the
//! in-place, validated-by-construction proposal models and the deferred whiteners (issue
//! 14; the digests below were printed by `print_golden` on commit a0f1325, before the
//! change). On irregular intervals (a few repeated, most distinct) with lost and partial
//! fixes, for Gaussian fixes, Student-t fixes with a known ν and with ν learned, and a
//! run with the forecast: a digest of the bits of every sweep's path, parameter values,
//! fix weights and a three-step forecast draw, over 300 sweeps from a dispersed start.
//!
//! Negative control: the same chain with one fix time moved by 1e-9 s gives another
//! digest, so the comparison can fail.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use nalgebra::{Matrix2, Matrix4, SVector, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Fix, Gaussian, IrregularModel, position_observation, simulate};
use track_mcmc::{NoiseGibbs, NoiseSettings, Sampler, StateSpace};

fn times(n: usize) -> Vec<f64> {
    // Repeated intervals for the first half, then jitter (every interval distinct).
    (1..=n)
        .scan(0.0, |t, k| {
            *t += if k < n / 2 {
                0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0)
            } else {
                1.0 + 0.2 * ((k as f64) * 0.7).sin()
            };
            Some(*t)
        })
        .collect()
}

fn problem(times: &[f64]) -> StateSpace<4, 2> {
    let irregular = IrregularModel::new(
        ContinuousModel::viscous(0.1, 0.5).unwrap(),
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    let steps = irregular.models_for_times(0.0, times).unwrap();
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
    )
    .unwrap();
    let mut fixes = simulate(
        &steps.as_slice(),
        &prior,
        times.len(),
        &mut ChaCha8Rng::seed_from_u64(3),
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
    StateSpace::with_step_models(steps, irregular.nominal().clone(), prior, fixes).unwrap()
}

fn settings() -> [NoiseSettings<2>; 3] {
    let g = NoiseSettings::<2>::default()
        .with_learned_process(0.5, None)
        .with_learned_viscosity(0.1, None);
    [g, g.with_student_t(4.0), g.with_learned_student_t()]
}

/// FNV-1a over 64-bit words.
fn digest(words: impl IntoIterator<Item = u64>) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for w in words {
        for b in w.to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

fn chain(times: &[f64], settings: &NoiseSettings<2>) -> u64 {
    let mut s = NoiseGibbs::new(problem(times), settings).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    s.disperse_start(0.5, &mut rng);
    let mut words = Vec::new();
    let mut forecast = vec![SVector::<f64, 4>::zeros(); 3];
    for _ in 0..300 {
        s.step(&mut rng).unwrap();
        words.extend(s.path().iter().flat_map(|x| x.iter().map(|v| v.to_bits())));
        words.extend(s.parameter_values().iter().map(|v| v.to_bits()));
        words.extend(s.fix_weights().iter().map(|v| v.to_bits()));
        s.predict_into(&mut rng, &mut forecast);
        words.extend(forecast.iter().flat_map(|x| x.iter().map(|v| v.to_bits())));
    }
    digest(words)
}

fn digests(times: &[f64]) -> Vec<u64> {
    settings().iter().map(|st| chain(times, st)).collect()
}

#[test]
#[ignore = "prints the golden digests; run on the reference commit"]
fn print_golden() {
    println!("{:?}", digests(&times(40)));
}

const GOLDEN: [u64; 3] = [1801042934966337830, 787624485141885013, 6159664375005136948];

#[test]
fn learned_g_chains_are_those_of_the_code_before_bit_for_bit() {
    assert_eq!(digests(&times(40)), GOLDEN);
}

#[test]
fn control_a_fix_time_a_nanosecond_later_changes_the_digest() {
    let mut t = times(40);
    t[30] += 1e-9;
    let d = digests(&t);
    for (a, b) in d.iter().zip(GOLDEN) {
        assert_ne!(*a, b);
    }
}

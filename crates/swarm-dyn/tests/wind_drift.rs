//! `WindDrift` with an uncertain belief (the closed loop's case: the command centre plans
//! in its estimate of the wind): the drift paths it draws against an independent Monte
//! Carlo of the continuous model (the mean wind and the gust's start drawn from the
//! belief, the Ornstein-Uhlenbeck gust stepped exactly on a fine grid, the drift rate
//! `w̄ + γ(t)` integrated by the trapezoid rule), and its mean against the closed form
//! `E[Δ_h] = h D m_w̄ + τ (1 - φ^h) m_γ`. Negative control: the known-wind drift (no
//! uncertainty on the mean wind) fails the same comparison.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a failure is a test failure

mod common;

use common::paper_drone;
use nalgebra::{DMatrix, DVector, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use swarm_dyn::{PlanarWindyDrone, Wind, WindDrift, WindyDrone};

const T: usize = 6;
const RUNS: usize = 20_000;
/// Fine steps per interval of the independent simulation (trapezoid error of the drift
/// rate's integral: O((1/100)^2) of a gust of 10 s, far below the Monte Carlo error).
const FINE: usize = 100;
/// The belief: mean wind (-5.4, 7.2) m/s with 2 m/s std per axis, gust now (0.5, -0.5)
/// with 1 m/s std per axis, independent.
const MEAN: [f64; 4] = [-5.4, 7.2, 0.5, -0.5];
const STD: [f64; 4] = [2.0, 2.0, 1.0, 1.0];
const GUST_STD: f64 = 2.0;
const GUST_TIME: f64 = 10.0;

fn windy() -> PlanarWindyDrone {
    WindyDrone::new(
        paper_drone(),
        Wind {
            mean: Vector2::new(MEAN[0], MEAN[1]),
            gust_std: GUST_STD,
            gust_time: GUST_TIME,
        },
    )
    .unwrap()
}

fn uncertain_drift() -> WindDrift<2> {
    let mean = DVector::from_row_slice(&MEAN);
    let cov = DMatrix::from_diagonal(&DVector::from_iterator(4, STD.iter().map(|s| s * s)));
    WindDrift::new(&windy(), &mean, &cov).unwrap()
}

/// `RUNS` drift paths drawn by `drift`: `paths[r][h - 1]`.
fn drawn(drift: &WindDrift<2>, seed: u64) -> Vec<[Vector2<f64>; T]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..RUNS)
        .map(|_| {
            let mut out = [Vector2::zeros(); T];
            drift.sample_drift_into(&mut rng, &mut out);
            out
        })
        .collect()
}

/// The independent simulation of the continuous model (interval `D = 1` s).
fn simulated(seed: u64) -> Vec<[Vector2<f64>; T]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
    let d = paper_drone().interval();
    let delta = d / FINE as f64;
    let phi = (-delta / GUST_TIME).exp();
    let innovation = GUST_STD * (1.0 - phi * phi).sqrt();
    (0..RUNS)
        .map(|_| {
            let w = Vector2::new(MEAN[0] + STD[0] * n(), MEAN[1] + STD[1] * n());
            let mut g = Vector2::new(MEAN[2] + STD[2] * n(), MEAN[3] + STD[3] * n());
            let mut p = Vector2::zeros();
            let mut out = [Vector2::zeros(); T];
            for slot in &mut out {
                for _ in 0..FINE {
                    let next = g * phi + Vector2::new(n(), n()) * innovation;
                    p += (w + (g + next) * 0.5) * delta;
                    g = next;
                }
                *slot = p;
            }
            out
        })
        .collect()
}

fn moments(paths: &[[Vector2<f64>; T]], h: usize, axis: usize) -> (f64, f64) {
    let n = paths.len() as f64;
    let mean = paths.iter().map(|p| p[h][axis]).sum::<f64>() / n;
    let var = paths
        .iter()
        .map(|p| (p[h][axis] - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0);
    (mean, var)
}

/// The largest standardised gap, over the steps and axes, between two samples' means
/// (two-sample z) and variances (`ln` of the ratio over its normal-theory standard error
/// `sqrt(2 / (n - 1))` per sample).
fn worst_gap(a: &[[Vector2<f64>; T]], b: &[[Vector2<f64>; T]]) -> f64 {
    let se_log_var = (2.0 * 2.0 / (RUNS as f64 - 1.0)).sqrt();
    let mut worst: f64 = 0.0;
    for h in 0..T {
        for axis in 0..2 {
            let (ma, va) = moments(a, h, axis);
            let (mb, vb) = moments(b, h, axis);
            let z_mean = (ma - mb) / ((va + vb) / RUNS as f64).sqrt();
            let z_var = (va / vb).ln() / se_log_var;
            worst = worst.max(z_mean.abs()).max(z_var.abs());
        }
    }
    worst
}

/// 24 comparisons (6 steps x 2 axes x mean and variance), each standard normal under
/// the claim: 4.5 keeps the family's false alarm below 24 x 7e-6 = 2e-4. A variance off by
/// 10 % at one step is caught (z about 0.1 / 0.014 = 7) with near certainty.
const BOUND: f64 = 4.5;

#[test]
fn uncertain_belief_drift_matches_the_continuous_model_monte_carlo() {
    let gap = worst_gap(&drawn(&uncertain_drift(), 1), &simulated(2));
    eprintln!("worst standardised gap {gap:.2} (bound {BOUND})");
    assert!(gap < BOUND, "worst standardised gap {gap}");
}

#[test]
fn uncertain_belief_drift_mean_matches_the_closed_form() {
    let paths = drawn(&uncertain_drift(), 3);
    let d = paper_drone().interval();
    let phi = (-d / GUST_TIME).exp();
    for h in 1..=T {
        let closed = Vector2::new(MEAN[0], MEAN[1]) * (h as f64 * d)
            + Vector2::new(MEAN[2], MEAN[3]) * (GUST_TIME * (1.0 - phi.powi(h as i32)));
        for axis in 0..2 {
            let (m, v) = moments(&paths, h - 1, axis);
            let z = (m - closed[axis]) / (v / RUNS as f64).sqrt();
            assert!(z.abs() < BOUND, "step {h} axis {axis}: z {z}");
        }
    }
}

/// Negative control: the known-wind drift (the belief's mean wind taken as exact, the
/// gust's start as given) draws paths whose spread lacks the mean wind's uncertainty
/// (2 m/s, so `2 h` metres of std at step `h`), and the comparison above rejects it.
#[test]
fn drift_comparison_rejects_the_known_wind_drift() {
    let known = WindDrift::known(&windy(), &Vector2::new(MEAN[2], MEAN[3])).unwrap();
    let gap = worst_gap(&drawn(&known, 1), &simulated(2));
    eprintln!("known-wind drift: worst standardised gap {gap:.2} (bound {BOUND})");
    assert!(gap > BOUND, "worst standardised gap {gap}");
}

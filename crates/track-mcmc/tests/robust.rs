//! On simulated data with known truth: the credible intervals of the learned noise levels
//! cover the truth at their nominal rate, and the Student-t model tracks through gross
//! outliers better than the Kalman filter and the RTS smoother told the true noise, while
//! costing little without outliers.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::calibration::{Scale, central_interval, coverage_band, coverage_power, distort};
use common::tolerance::FAMILY_ALPHA;
use common::{paper_model, paper_prior};
use nalgebra::Matrix2;
use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use track_core::LinearGaussian;
use track_core::{ContinuousModel, Fix, KalmanFilter, PaperModel, simulate};
use track_mcmc::{
    InverseGamma, NoiseSettings, Parameter, RunSettings, StateSpace, Store, run_noise,
};

/// A wrong nominal model (q = 2 m²/s³ instead of 0.5, 5 m radar noise instead of 4): the
/// default priors `IG(2, 2)` and `IG(2, 25)` are centred on it, not on the truth.
fn nominal() -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.1, 2.0).unwrap(), 1.0, 5.0).unwrap()
}

/// The coverage counts of `q` and `s²` (`[parameter][level][variant]`) over `reps`
/// seeded repetitions, each with its truth drawn from the sampler's default priors
/// (`IG(2, 2)` and `IG(2, 25)`, centred on the nominal model q = 2 m²/s³, 5 m; n = 30
/// fixes, 200 kept draws each); variant 0 is the sampler, 1 and 2 the same draws spread
/// 1.2 and 0.8 times on the log scale.
fn coverage(reps: usize, levels: &[f64], seed: u64) -> Vec<Vec<[usize; 3]>> {
    let unit =
        PaperModel::position_radar(&ContinuousModel::viscous(0.1, 1.0).unwrap(), 1.0, 1.0).unwrap();
    let prior = paper_prior();
    let noise = NoiseSettings::default().with_learned_process(2.0, None);
    let (q_prior, s2_prior) = (
        InverseGamma::centred_on(2.0).unwrap(),
        InverseGamma::centred_on(25.0).unwrap(),
    );
    let per_rep: Vec<Vec<Vec<[bool; 3]>>> = (0..reps)
        .into_par_iter()
        .map(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(r as u64);
            let q_true = q_prior.sample(&mut rng).unwrap();
            let s2_true = s2_prior.sample(&mut rng).unwrap();
            let truth = LinearGaussian::from_matrices(
                *unit.transition(),
                unit.process_cov() * q_true,
                *unit.observation(),
                Matrix2::identity() * s2_true,
            )
            .unwrap();
            let sim = simulate(&&truth, &prior, 30, &mut rng).unwrap();
            let problem = StateSpace::new(nominal(), prior, sim.fixes).unwrap();
            let settings = RunSettings::default()
                .with_chains(1)
                .with_iterations(200, 200)
                .with_seed(1000 + r as u64)
                .with_parallel(false)
                .with_store(Store::None);
            let post = run_noise(&problem, &noise, &settings).unwrap();
            [
                (Parameter::ProcessIntensity, q_true),
                (Parameter::MeasurementVariance, s2_true),
            ]
            .iter()
            .map(|&(p, v)| {
                let draws = &post.parameter(p).unwrap().chains[0];
                levels
                    .iter()
                    .map(|&level| {
                        let mut out = [false; 3];
                        for (slot, c) in out.iter_mut().zip([1.0, 1.2, 0.8]) {
                            let (lo, hi) = central_interval(&distort(draws, c, Scale::Log), level);
                            *slot = lo < v.ln() && v.ln() < hi;
                        }
                        out
                    })
                    .collect()
            })
            .collect()
        })
        .collect();
    (0..2)
        .map(|p| {
            (0..levels.len())
                .map(|l| {
                    let mut counts = [0usize; 3];
                    for rep in &per_rep {
                        for (c, &hit) in counts.iter_mut().zip(&rep[p][l]) {
                            *c += usize::from(hit);
                        }
                    }
                    counts
                })
                .collect()
        })
        .collect()
}

/// Runs the coverage test: the sampler's counts lie in their binomial bands at every
/// level; each control leaves some band; the computed power of the most powerful level
/// is at least `min_power` against each error.
fn check_coverage(reps: usize, seed: u64, min_power: f64) {
    let levels = [0.5, 0.9];
    let alpha = FAMILY_ALPHA / (2 * levels.len()) as f64;
    for (c, label) in [(1.2, "1.2x wide"), (0.8, "0.8x narrow")] {
        let best = levels
            .iter()
            .map(|&l| coverage_power(c, l, reps, alpha))
            .fold(0.0, f64::max);
        println!("power against {label}: {best:.3} (best level)");
        assert!(
            best >= min_power,
            "the coverage test lacks power against {label}"
        );
    }
    let counts = coverage(reps, &levels, seed);
    let mut rejected = [false; 3];
    for (p, name) in ["q", "s2"].iter().enumerate() {
        for (l, &level) in levels.iter().enumerate() {
            let (lo, hi) = coverage_band(level, reps, alpha);
            for (v, label) in ["sampler", "1.2x wide", "0.8x narrow"].iter().enumerate() {
                let k = counts[p][l][v];
                let inside = (lo..=hi).contains(&k);
                println!("{name} {level}: {label} {k} of {reps} cover (band [{lo}, {hi}])");
                if v == 0 {
                    assert!(
                        inside,
                        "{name}: {k} of {reps} {level} intervals cover, band [{lo}, {hi}]"
                    );
                }
                rejected[v] |= !inside;
            }
        }
    }
    assert!(rejected[1] && rejected[2], "a control passed: {rejected:?}");
}

/// Coverage of the central 50 % and 90 % credible intervals of `q` and `s²` under the
/// default priors, over `R = 1000` seeded repetitions whose truths are drawn from those
/// priors (see [`coverage`]).
///
/// Bound: a truth drawn from the prior lies in the exact posterior's central interval
/// with probability equal to its level, at any n; the repetitions are independent, so the
/// number of covering intervals is Binomial(R, level) (up to the Monte Carlo error of
/// 200 near-independent draws' quantiles); the test fails when it leaves the central
/// `1 - α/4` range (two parameters, two levels, Bonferroni, α = 1e-3), computed exactly.
/// (A fixed truth, as in an earlier version of this test, has coverage only
/// asymptotically: at n = 30 and priors centred 4x off the truth, `q`'s 50 % intervals
/// cover 39 %, which a test with this power rejects.)
///
/// Power (`common::calibration::coverage_power`: a Gaussian posterior `c` times too wide
/// covers with probability `2Φ(c z) - 1`), at the more powerful level: 0.995 against
/// 20 % too wide and 1.000 against 20 % too narrow (the 90 % level; at R = 600 it was
/// 0.85 and 0.996). The Gaussian model overstates it for `q`, whose 200 autocorrelated
/// draws give noisy interval ends: on this seed `q`'s 1.2x control covers 93.2 % (inside
/// the band), `s²`'s 94.8 % (outside), so the family fails as it must, by `s²`. The negative controls (the same
/// draws spread 1.2x and 0.8x on the log scale) must each leave a band.
#[test]
fn credible_intervals_of_q_and_s2_cover_the_truth_at_their_nominal_rate() {
    check_coverage(1000, 77, 0.9);
}

/// The thorough coverage test, `R = 2000` (power above 0.999 against both errors):
/// `cargo test -p track-mcmc --release --test robust -- --ignored`.
#[test]
#[ignore]
fn credible_intervals_of_q_and_s2_cover_the_truth_at_their_nominal_rate_thoroughly() {
    check_coverage(2000, 1977, 0.99);
}

struct Rmse {
    kf: f64,
    rts: f64,
    robust: f64,
}

/// The position RMSE against the truth (k = 1..n) of the KF, the RTS smoother (both told
/// the true noise) and the Student-t sampler's posterior mean (q, s², ν learned from the
/// wrong nominal model), on one track of n = 50 fixes with `outliers` fixes replaced by
/// 60 m jumps in a random direction.
fn track_errors(seed: u64, outliers: &[usize]) -> Rmse {
    let truth = paper_model();
    let prior = paper_prior();
    let n = 50;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sim = simulate(&&truth, &prior, n, &mut rng).unwrap();
    let mut fixes = sim.fixes.clone();
    for &k in outliers {
        let angle = rng.random::<f64>() * std::f64::consts::TAU;
        fixes[k - 1] =
            Fix::full(fixes[k - 1].value() + Vector2::new(angle.cos(), angle.sin()) * 60.0);
    }
    let kf = KalmanFilter::new(&truth);
    let filtered = kf.filter(&prior, &fixes).unwrap();
    let smoothed = kf.smooth(&filtered).unwrap();
    let problem = StateSpace::new(nominal(), prior, fixes).unwrap();
    let noise = NoiseSettings::default()
        .with_learned_process(2.0, None)
        .with_learned_student_t();
    let settings = RunSettings::default()
        .with_chains(1)
        .with_iterations(200, 800)
        .with_seed(seed + 1)
        .with_parallel(false)
        .with_store(Store::None);
    let post = run_noise(&problem, &noise, &settings).unwrap();
    let rmse = |est: &dyn Fn(usize) -> (f64, f64)| {
        let ss: f64 = (1..=n)
            .map(|k| {
                let (x, y) = est(k);
                (x - sim.states[k - 1][0]).powi(2) + (y - sim.states[k - 1][1]).powi(2)
            })
            .sum();
        (ss / n as f64).sqrt()
    };
    Rmse {
        kf: rmse(&|k| {
            (
                filtered.filtered[k - 1].mean[0],
                filtered.filtered[k - 1].mean[1],
            )
        }),
        rts: rmse(&|k| (smoothed.states[k].mean[0], smoothed.states[k].mean[1])),
        robust: rmse(&|k| (post.means()[k][0], post.means()[k][1])),
    }
}

/// Three 60 m jumps on a 4 m radar (k = 12, 27, 41), 12 seeded tracks. The robust
/// sampler must beat the RTS smoother (and so the filter) on at least 11 of them: if it
/// were no better than RTS (each comparison a coin flip), 11 or more wins of 12 would
/// have probability 13/4096 = 0.003. Its mean RMSE must be lower too.
#[test]
fn the_student_t_track_beats_kf_and_rts_through_three_gross_outliers() {
    let reps = 12u64;
    let errors: Vec<Rmse> = (0..reps)
        .into_par_iter()
        .map(|r| track_errors(500 + r, &[12, 27, 41]))
        .collect();
    let wins = errors
        .iter()
        .filter(|e| e.robust < e.rts && e.robust < e.kf)
        .count();
    let mean = |f: &dyn Fn(&Rmse) -> f64| errors.iter().map(f).sum::<f64>() / reps as f64;
    let (kf, rts, robust) = (mean(&|e| e.kf), mean(&|e| e.rts), mean(&|e| e.robust));
    println!(
        "mean position RMSE: KF {kf:.2} m, RTS {rts:.2} m, Student-t {robust:.2} m; wins {wins}/{reps}"
    );
    assert!(wins >= 11, "the robust track won only {wins} of {reps}");
    assert!(robust < rts && robust < kf);
}

/// Without outliers, "not materially worse" is a mean RMSE at most 10 % above the RTS
/// smoother's told the true noise: the Student-t likelihood of a location under Gaussian
/// data keeps (ν + 1)/(ν + 3) of the Fisher information (ν = 4: 0.71, an RMSE 1.18x in
/// the measurement-dominated limit; ν learned, which drifts to tens without outliers, so
/// 0.93-0.97 and 1.02-1.04x), and learning q and s² from 50 fixes costs a few per cent
/// more; 10 % covers both with the spread of a 12-track mean RMSE (its relative standard
/// error is about 3 %).
#[test]
fn without_outliers_the_student_t_track_is_not_materially_worse_than_rts() {
    let reps = 12u64;
    let errors: Vec<Rmse> = (0..reps)
        .into_par_iter()
        .map(|r| track_errors(900 + r, &[]))
        .collect();
    let mean = |f: &dyn Fn(&Rmse) -> f64| errors.iter().map(f).sum::<f64>() / reps as f64;
    let (rts, robust) = (mean(&|e| e.rts), mean(&|e| e.robust));
    println!("mean position RMSE without outliers: RTS {rts:.2} m, Student-t {robust:.2} m");
    assert!(
        robust < 1.10 * rts,
        "Student-t {robust:.2} m vs RTS {rts:.2} m"
    );
}

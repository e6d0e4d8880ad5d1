//! On simulated data with known truth: the credible intervals of the learned noise levels
//! cover the truth at their nominal rate, and the Student-t model tracks through gross
//! outliers better than the Kalman filter and the RTS smoother told the true noise, while
//! costing little without outliers.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::FAMILY_ALPHA;
use common::{bonferroni_z, paper_model, paper_prior};
use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use track_core::{ContinuousModel, Fix, KalmanFilter, PaperModel, simulate};
use track_mcmc::{NoiseSettings, Parameter, RunSettings, StateSpace, Store, run_noise};

/// A wrong nominal model (q = 2 m²/s³ instead of 0.5, 5 m radar noise instead of 4): the
/// default priors `IG(2, 2)` and `IG(2, 25)` are centred on it, not on the truth.
fn nominal() -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.1, 2.0).unwrap(), 1.0, 5.0).unwrap()
}

/// Coverage of the central 90 % credible intervals of `q` and `s²` over `R = 150` seeded
/// repetitions (truth q = 0.5 m²/s³, s² = 16 m², n = 30 fixes, weak priors centred on a
/// wrong nominal model, 200 kept draws each).
///
/// Bound: with a fixed truth the interval covers with probability p → 0.9 as n grows
/// (Bernstein-von Mises), and the repetitions are independent, so the number of covering
/// intervals is Binomial(R, p). The test fails when it leaves
/// `R p ± z sqrt(R p (1 - p))` with `z = Φ⁻¹(1 - α/(2·2))` (two parameters, Bonferroni,
/// α = 1e-3): 135 ± 12, i.e. a coverage outside [82 %, 98 %].
#[test]
fn credible_intervals_of_q_and_s2_cover_the_truth_at_their_nominal_rate() {
    let reps = 150usize;
    let (q_true, s2_true) = (0.5, 16.0);
    let truth = paper_model();
    let prior = paper_prior();
    let noise = NoiseSettings::default().with_learned_process(2.0, None);
    let covered: Vec<[bool; 2]> = (0..reps)
        .into_par_iter()
        .map(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(77);
            rng.set_stream(r as u64);
            let sim = simulate(&&truth, &prior, 30, &mut rng).unwrap();
            let problem = StateSpace::new(nominal(), prior, sim.fixes).unwrap();
            let settings = RunSettings::default()
                .with_chains(1)
                .with_iterations(200, 200)
                .with_seed(1000 + r as u64)
                .with_parallel(false)
                .with_store(Store::None);
            let post = run_noise(&problem, &noise, &settings).unwrap();
            let cover = |p: Parameter, v: f64| {
                let (lo, hi) = post.parameter(p).unwrap().interval(0.9).unwrap();
                lo < v && v < hi
            };
            [
                cover(Parameter::ProcessIntensity, q_true),
                cover(Parameter::MeasurementVariance, s2_true),
            ]
        })
        .collect();
    let p = 0.9;
    let z = bonferroni_z(FAMILY_ALPHA, 2);
    let half = z * (reps as f64 * p * (1.0 - p)).sqrt();
    for (i, name) in ["q", "s2"].iter().enumerate() {
        let count = covered.iter().filter(|c| c[i]).count() as f64;
        println!("{name}: {count} of {reps} intervals cover the truth");
        assert!(
            (count - reps as f64 * p).abs() < half,
            "{name}: {count} of {reps} 90 % intervals cover the truth (bound {:.0} ± {half:.0})",
            reps as f64 * p
        );
    }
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

//! `sample --sampler pgas` on a Cartesian radar's timestamped `t,y1,y2` log, as
//! docs/cli.md promises ("`pgas` takes a step-indexed log (`k`) or a timestamped one
//! (... `t,y1,y2` on a Cartesian radar; the model in continuous form): each step's `T_k`
//! and `Q_k` are then the exact discretisation over its interval").
//!
//! Oracle: with the linear radar the posterior is Gaussian, exactly the RTS smoother over
//! one exact discretisation per interval (`IrregularModel::models_for_times`), computed
//! here independently of the sampler. Negative control: the smoother over the nominal
//! 1 s model at every step is far outside the bounds.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::Z_BONFERRONI;
use common::{MODEL_TOML, bin, log_args, read_csv, read_json, temp_dir, texts};
use nalgebra::{Matrix2, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, FilterOutput, Fix, Gaussian, IrregularModel, LinearGaussian,
    Smoothed, filter_steps, simulate, smooth_steps,
};

/// `MODEL_TOML`'s values.
const G: f64 = 0.1;
const Q: f64 = 0.5;
const SIGMA: f64 = 4.0;

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 4.0, 4.0)),
    )
    .unwrap()
}

/// The RTS smoother's marginals `x_{0|n} .. x_{n|n}` over `models` (one per step, or one
/// for all).
fn smoother(models: &[LinearGaussian<f64, 4, 2>], fixes: &[Fix<f64, 2>]) -> Vec<Gaussian<f64, 4>> {
    let mut filtered = FilterOutput::default();
    let mut smoothed = Smoothed::default();
    if models.len() == 1 {
        let one = &models[0];
        filter_steps(
            &one,
            CovarianceUpdate::Joseph,
            &prior(),
            fixes,
            &mut filtered,
        )
        .unwrap();
        smooth_steps(&one, &filtered, &mut smoothed).unwrap();
    } else {
        filter_steps(
            &models,
            CovarianceUpdate::Joseph,
            &prior(),
            fixes,
            &mut filtered,
        )
        .unwrap();
        smooth_steps(&models, &filtered, &mut smoothed).unwrap();
    }
    smoothed.states
}

/// 16 fixes at intervals cycling 0.5, 2.5, 1.0, 3.0 s (the prior at t = 0), simulated by
/// the exact per-interval model, fix 6 lost. `sample --sampler pgas` (4 chains x 500
/// draws, 64 particles): every state's mean within `Z sqrt(P_ii / ESS)` and sd within
/// `Z / sqrt(2 ESS)` relative of the per-interval smoother's, ESS the bulk ESS `sample`
/// writes (the sampler's own estimate: particle Gibbs is autocorrelated, so theory gives
/// no fixed number), 17 x 4 x 2 = 136 comparisons at the Bonferroni bound. Control: the
/// same draws against the nominal-model smoother (the intervals ignored) exceed 10 Z.
#[test]
fn pgas_on_a_cartesian_timestamped_log_draws_from_the_per_interval_smoother() {
    let n = 16;
    let times: Vec<f64> = (0..n)
        .scan(0.0, |t, i| {
            *t += [0.5, 2.5, 1.0, 3.0][i % 4];
            Some(*t)
        })
        .collect();
    let irregular = IrregularModel::new(
        ContinuousModel::viscous(G, Q).unwrap(),
        1.0,
        track_core::position_observation().unwrap(),
        Matrix2::identity() * SIGMA * SIGMA,
    )
    .unwrap();
    let models = irregular.models_for_times(0.0, &times).unwrap();
    let mut fixes = simulate(
        &models.as_slice(),
        &prior(),
        n,
        &mut ChaCha8Rng::seed_from_u64(31),
    )
    .unwrap()
    .fixes;
    fixes[5] = Fix::missing();
    let mut csv = "t,y1,y2\n".to_owned();
    for (t, f) in times.iter().zip(&fixes) {
        let c = |j: usize| f.get(j).map(|v| format!("{v:?}")).unwrap_or_default();
        csv.push_str(&format!("{t:?},{},{}\n", c(0), c(1)));
    }
    let dir = temp_dir("pgas-cartesian-timed");
    let toml = MODEL_TOML.replace("dt = 1.0", "dt = 1.0\nprior_time = 0.0");
    std::fs::write(dir.join("m.toml"), toml).unwrap();
    std::fs::write(dir.join("y.csv"), csv).unwrap();
    let out = bin(&dir)
        .args(log_args(
            "sample",
            "m.toml",
            "y.csv",
            &[
                "--sampler",
                "pgas",
                "--chains",
                "4",
                "--warmup",
                "100",
                "--draws",
                "500",
                "--seed",
                "9",
                "--forecast",
                "0",
                "--out",
                "res",
            ],
        ))
        .output()
        .unwrap();
    let (stdout, stderr) = texts(&out);
    assert!(out.status.success(), "{stdout}{stderr}");
    assert!(stdout.starts_with("sample (pgas)"), "{stdout}");
    let summary = read_json(&dir.join("res/summary.json"));
    assert_eq!(summary["sampler"], "pgas");
    assert_eq!(summary["particles"], 64);
    let (_, rows) = read_csv(&dir.join("res/posterior.csv"));
    assert_eq!(rows.len(), n + 1);
    let exact = smoother(&models, &fixes);
    let (zm, zs) = common::posterior_z_scores(&rows, &exact, None);
    assert!(
        zm <= Z_BONFERRONI && zs <= Z_BONFERRONI,
        "mean z {zm}, sd z {zs}"
    );
    // The control: the intervals ignored (the nominal 1 s model at every step).
    let nominal =
        LinearGaussian::position_radar(&ContinuousModel::viscous(G, Q).unwrap(), 1.0, SIGMA)
            .unwrap();
    let (zm0, _) = common::posterior_z_scores(&rows, &smoother(&[nominal], &fixes), None);
    assert!(zm0 > 10.0 * Z_BONFERRONI, "nominal intervals: mean z {zm0}");
    eprintln!("mean z {zm:.2}, sd z {zs:.2}; control {zm0:.0}");
}

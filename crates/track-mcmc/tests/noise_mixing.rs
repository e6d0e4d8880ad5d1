//! Every learned-noise configuration keeps moving: the chains of each learned level mix
//! (rank-normalised R-hat below 1.01, bulk ESS above 400 of 8000 draws) and the posterior
//! mean lies within 4 posterior sd of the truth, on the problem of issue 13: n = 200
//! fixes from `ContinuousModel::viscous(0.1, 0.5)` with 4 m radar noise, 4 chains of
//! 1000 warm-up and 2000 kept sweeps, through the public `run_noise`.
//!
//! A frozen chain (the bug these tests were written for: with one learned level the
//! collapsed move's proposal density could not be evaluated, every proposal was
//! rejected and, in carry mode, the inverse-gamma step was off) keeps one value per
//! chain: its R-hat is huge and its ESS is about the number of chains, so each bound
//! fails by orders of magnitude. A sampler that mixes has R-hat - 1 of order
//! `1 / ESS` (about 1e-3 here) and an ESS in the thousands, so the bounds have a wide
//! margin on both sides. The negative control runs a sampler that really freezes (the
//! collapsed move alone with a zero-width proposal is not constructible through the
//! API, so the control takes the frozen chains' signature directly: one value per
//! chain) and checks that the same assertions reject it.
//!
//! Every configuration runs in the default suite (about 10 s on 2 cores).

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Matrix2, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, LinearGaussian, position_observation, simulate};
use track_mcmc::diagnostics::Diagnostics;
use track_mcmc::{
    MeasurementNoise, NoiseSettings, Parameter, ProcessNoise, RunSettings, StateSpace, Store,
    run_noise,
};

const Q_TRUE: f64 = 0.5;
const STD_TRUE: f64 = 4.0;

/// The problem: n = 200 fixes simulated from the truth; the sampler's nominal
/// model is the truth itself (its `Q` built with `Q_TRUE`, its `R` with `STD_TRUE`).
fn problem() -> StateSpace<4, 2> {
    let c = position_observation().unwrap();
    let model = LinearGaussian::from_continuous(
        &ContinuousModel::viscous(0.1, Q_TRUE).unwrap(),
        1.0,
        c,
        Matrix2::identity() * (STD_TRUE * STD_TRUE),
    )
    .unwrap();
    let prior =
        Gaussian::new(Vector4::new(0.0, 0.0, 2.0, 1.0), Matrix4::identity() * 10.0).unwrap();
    let sim = simulate(&&model, &prior, 200, &mut ChaCha8Rng::seed_from_u64(13)).unwrap();
    StateSpace::new(model, prior, sim.fixes).unwrap()
}

fn settings() -> RunSettings {
    RunSettings::default()
        .with_chains(4)
        .with_iterations(1000, 2000)
        .with_seed(2016)
        .with_store(Store::None)
}

/// The three bounds on one learned level's chains.
fn assert_mixes(name: &str, chains: &[Vec<f64>], truth: f64) {
    let d = Diagnostics::of(chains).unwrap();
    let distinct = {
        let mut all: Vec<f64> = chains.iter().flatten().copied().collect();
        all.sort_by(f64::total_cmp);
        all.dedup();
        all.len()
    };
    println!(
        "{name}: R-hat {:.4}, bulk ESS {:.0}, tail ESS {:.0}, mean {:.4} sd {:.4}, {distinct} distinct values",
        d.rhat, d.ess_bulk, d.ess_tail, d.mean, d.sd
    );
    assert!(d.rhat < 1.01, "{name}: R-hat {} >= 1.01", d.rhat);
    assert!(d.ess_bulk > 400.0, "{name}: bulk ESS {} <= 400", d.ess_bulk);
    assert!(
        (d.mean - truth).abs() < 4.0 * d.sd,
        "{name}: posterior mean {} more than 4 sd ({}) from the truth {truth}",
        d.mean,
        d.sd
    );
}

fn run(noise: &NoiseSettings<2>) -> track_mcmc::Posterior<4> {
    run_noise(&problem(), noise, &settings()).unwrap()
}

#[test]
fn learning_q_alone_mixes() {
    let post = run(&NoiseSettings::default()
        .with_learned_process(Q_TRUE, None)
        .with_measurement(MeasurementNoise::Known));
    let q = post.parameter(Parameter::ProcessIntensity).unwrap();
    assert_mixes("q alone", &q.chains, Q_TRUE);
}

#[test]
fn learning_s2_alone_mixes() {
    let post = run(&NoiseSettings::default().with_process(ProcessNoise::Known));
    let s2 = post.parameter(Parameter::MeasurementVariance).unwrap();
    assert_mixes("s2 alone", &s2.chains, STD_TRUE * STD_TRUE);
}

#[test]
fn learning_q_and_s2_together_mixes() {
    let post = run(&NoiseSettings::default().with_learned_process(Q_TRUE, None));
    let q = post.parameter(Parameter::ProcessIntensity).unwrap();
    let s2 = post.parameter(Parameter::MeasurementVariance).unwrap();
    assert_mixes("q (both)", &q.chains, Q_TRUE);
    assert_mixes("s2 (both)", &s2.chains, STD_TRUE * STD_TRUE);
}

/// The negative control: chains that each keep one value (what the frozen sampler
/// produced: 4 distinct values in 8000 draws) must fail the same assertions.
#[test]
#[should_panic(expected = "R-hat")]
fn the_mixing_bounds_reject_chains_that_each_keep_one_value() {
    let chains: Vec<Vec<f64>> = [0.41, 0.47, 0.52, 0.58]
        .iter()
        .map(|&v| vec![v; 2000])
        .collect();
    assert_mixes("frozen", &chains, Q_TRUE);
}

/// The other learned configurations: a full `R` (inverse-Wishart, Gibbs steps only),
/// `R = s² R1` for a correlated `R1`, the viscosity `g` with `q` and `s²`, Student-t fixes with ν known and learned (the move
/// is not in carry mode there). Every traced level must mix; each is within 4 sd of its
/// truth (ν excepted: the fixes are Gaussian, ν's truth is infinite).
#[test]
fn every_other_learned_configuration_mixes() {
    let r1 = Matrix2::new(1.0, 0.6, 0.6, 2.0);
    for (name, noise) in [
        (
            "full R",
            NoiseSettings::default()
                .with_learned_process(Q_TRUE, None)
                .with_measurement(MeasurementNoise::Full { prior: None }),
        ),
        (
            "s2 of R = s2 R1 alone",
            NoiseSettings::default()
                .with_process(ProcessNoise::Known)
                .with_measurement(MeasurementNoise::Scaled {
                    unit: r1,
                    prior: None,
                }),
        ),
        (
            "g, q and s2",
            NoiseSettings::default()
                .with_learned_process(Q_TRUE, None)
                .with_learned_viscosity(0.1, None),
        ),
        (
            "student-t known nu, q only",
            NoiseSettings::default()
                .with_learned_process(Q_TRUE, None)
                .with_measurement(MeasurementNoise::Known)
                .with_student_t(1e3),
        ),
        (
            "student-t learned nu, s2 only",
            NoiseSettings::default()
                .with_process(ProcessNoise::Known)
                .with_learned_student_t(),
        ),
    ] {
        let post = run(&noise);
        assert!(!post.parameters().is_empty());
        for p in post.parameters() {
            let label = format!("{name}: {:?}", p.parameter);
            match p.parameter {
                Parameter::ProcessIntensity => assert_mixes(&label, &p.chains, Q_TRUE),
                Parameter::Viscosity => assert_mixes(&label, &p.chains, 0.1),
                Parameter::MeasurementVariance if name.contains("R1") => {
                    // R = s² R1 = 16 I: s² = tr(R1⁻¹ 16 I) / 2 is no truth; the level
                    // whose R is the truth has no single s². Check mixing only.
                    assert_mixes_only(&label, &p.chains);
                }
                Parameter::MeasurementVariance => {
                    assert_mixes(&label, &p.chains, STD_TRUE * STD_TRUE);
                }
                Parameter::ObsCov { row, col } => {
                    let truth = if row == col { STD_TRUE * STD_TRUE } else { 0.0 };
                    assert_mixes(&label, &p.chains, truth);
                }
                _ => assert_mixes_only(&label, &p.chains),
            }
        }
    }
}

/// R-hat and ESS alone (no truth to compare with).
fn assert_mixes_only(name: &str, chains: &[Vec<f64>]) {
    let d = Diagnostics::of(chains).unwrap();
    println!("{name}: R-hat {:.4}, bulk ESS {:.0}", d.rhat, d.ess_bulk);
    assert!(d.rhat < 1.01, "{name}: R-hat {} >= 1.01", d.rhat);
    assert!(d.ess_bulk > 400.0, "{name}: bulk ESS {} <= 400", d.ess_bulk);
}

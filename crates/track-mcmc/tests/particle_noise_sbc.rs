//! Simulation-based calibration (Talts et al. 2018) of particle Gibbs learning the
//! process intensity `q` and the range and bearing variances of a range-bearing radar,
//! with Gaussian and with Student-t fixes (`ν = 5` known), on a short series.
//!
//! Each replication draws `q ~ IG(4, 1.5)` (mean 0.5 m²/s³), the range variance
//! `~ IG(4, 75)` (mean 25 m²: 5 m) and the bearing variance `~ IG(4, 0.0027)` (mean
//! 9e-4 rad²: 0.03 rad), a track from the network's prior (`x_0` about 60-160 m from the
//! radar), its fixes (with Student-t fixes: `λ_k ~ Gamma(ν/2, rate ν/2)`, noise
//! `N(0, R / λ_k)`), the common whole and per-component gaps, runs one chain with the
//! same priors and records the rank of the truth among `L` thinned draws of `ln q`, the
//! two log variances and the present position `x_n[0]`, `x_n[1]`. The ranks are tested by
//! `tests/common/calibration.rs`: Pearson's chi-square over `B` bins (`B - 1` degrees
//! of freedom, critical value the `1 - α/(2K)` quantile) and the two-sided dispersion of
//! normal scores, `K = 5` quantities, `α = 1e-3` family-wise (Bonferroni).
//!
//! Negative controls:
//!
//! - the same draws spread 1.2 and 0.8 times about their mean (a posterior 20 % too wide
//!   or too narrow) must each be rejected by at least one quantity (thorough plan);
//! - a sampler whose `q | x` has the shape `a + nS` instead of `a + nS/2` (each sweep's
//!   `q` redrawn from that wrong conditional, `WrongShape`) must be rejected on `ln q`
//!   (fast and thorough plans).
//!
//! Power per quantity (`common::calibration::power`, against a posterior 20 % too wide /
//! too narrow, computed and printed by each test): the fast plan (R = 300, L = 19, B = 5)
//! has only 0.24 / 0.50: it is a check of gross errors, as the wrong shape (which about
//! halves `q`: its `ln q` ranks give a chi-square of 600 against the critical 23.5) or a
//! missing wrap of the bearing; the thorough plan (R = 1000, L = 39, B = 10) has more
//! than 0.95 against both, asserted.
//!
//! The kept draws must be near-independent: the levels are drawn given the path (there
//! is no collapsed move without a Kalman likelihood), which pins `q` to within its
//! conditional's spread, so the chains are thinned 20 (fast) and 30 (thorough).
//!
//! The thorough version runs with
//! `cargo test -p track-mcmc --release --test particle_noise_sbc -- --ignored`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::calibration::{Scale, power, ranks_with_controls, test_ranks};
use common::tolerance::FAMILY_ALPHA;
use common::with_gaps;
use nalgebra::{Matrix4, SVector, Vector2, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Gamma, StandardNormal};
use rayon::prelude::*;
use track_core::{
    ContinuousModel, Fix, Gaussian, Observation, PaperModel, RangeBearing, simulate_observed,
    wrap_angle,
};
use track_mcmc::{
    InverseGamma, MeasurementNoise, NoiseSettings, Parameter, ParticleGibbs, ParticleSettings,
    RunSettings, Sampler, Store, run_chains,
};

type Pg = ParticleGibbs<RangeBearing<f64>, 4, 2, 2>;

const Q_PRIOR: (f64, f64) = (4.0, 1.5);
const RANGE_PRIOR: (f64, f64) = (4.0, 75.0);
const BEARING_PRIOR: (f64, f64) = (4.0, 0.0027);

struct Plan {
    reps: usize,
    n: usize,
    draws: usize,
    thin: usize,
    warmup: usize,
    bins: usize,
    particles: usize,
    nu: Option<f64>,
    wrong_shape: bool,
}

fn unit_model() -> PaperModel {
    PaperModel::position_radar(&ContinuousModel::viscous(0.1, 1.0).unwrap(), 1.0, 1.0).unwrap()
}

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(-100.0, 60.0, 4.0, -1.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 1.0, 1.0)),
    )
    .unwrap()
}

fn ig(p: (f64, f64)) -> InverseGamma {
    InverseGamma::new(p.0, p.1).unwrap()
}

fn settings(nu: Option<f64>) -> NoiseSettings<2> {
    let s = NoiseSettings::<2>::known()
        .with_learned_process(1.0, Some(ig(Q_PRIOR)))
        .with_measurement(MeasurementNoise::PerComponent {
            priors: [Some(ig(RANGE_PRIOR)), Some(ig(BEARING_PRIOR))],
        });
    match nu {
        Some(nu) => s.with_student_t(nu),
        None => s,
    }
}

/// Particle Gibbs whose `q | x` has the wrong shape `a + nS` (the negative control):
/// after each correct sweep, `q` is redrawn from the wrong conditional given the path.
#[derive(Clone)]
struct WrongShape(Pg);

impl Sampler<4> for WrongShape {
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> track_mcmc::Result<()> {
        self.0.step(rng)?;
        let c = self.0.process_conditional(self.0.path()).unwrap();
        let wrong = InverseGamma {
            shape: Q_PRIOR.0 + 2.0 * (c.shape - Q_PRIOR.0),
            scale: c.scale,
        };
        let q = wrong.sample(rng)?;
        let v = self.0.obs_cov().diagonal();
        self.0.set_noise(q, &v)
    }

    fn path(&self) -> &[SVector<f64, 4>] {
        self.0.path()
    }

    fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, 4>]) {
        self.0.predict_into(rng, out);
    }

    fn parameters(&self) -> &[Parameter] {
        self.0.parameters()
    }

    fn parameter_values(&self) -> &[f64] {
        self.0.parameter_values()
    }
}

/// `(names, ranks[quantity][variant][replication])`.
fn sbc(plan: &Plan, seed: u64) -> (Vec<String>, Vec<[Vec<usize>; 3]>) {
    let unit = unit_model();
    let prior = prior();
    let n = plan.n;
    let per_rep: Vec<Vec<[usize; 3]>> = (0..plan.reps)
        .into_par_iter()
        .map(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(r as u64);
            let q = ig(Q_PRIOR).sample(&mut rng).unwrap();
            let vr = ig(RANGE_PRIOR).sample(&mut rng).unwrap();
            let vb = ig(BEARING_PRIOR).sample(&mut rng).unwrap();
            let truth_model = unit.with_noise_scales(q, 1.0).unwrap();
            let radar = RangeBearing::new([0.0, 0.0], vr.sqrt(), vb.sqrt()).unwrap();
            let mut sim = simulate_observed(&&truth_model, &radar, &prior, n, &mut rng).unwrap();
            if let Some(nu) = plan.nu {
                // y_k = h(x_k) + ε / sqrt(λ_k), ε ~ N(0, R), λ_k ~ Gamma(ν/2, rate ν/2).
                let g = Gamma::new(0.5 * nu, 2.0 / nu).unwrap();
                for (f, x) in sim.fixes.iter_mut().zip(&sim.states) {
                    let lambda: f64 = g.sample(&mut rng);
                    let h: Vector2<f64> = radar.measure(x).unwrap();
                    let z0: f64 = StandardNormal.sample(&mut rng);
                    let z1: f64 = StandardNormal.sample(&mut rng);
                    let s = lambda.sqrt();
                    *f = Fix::full(Vector2::new(
                        h[0] + vr.sqrt() * z0 / s,
                        wrap_angle(h[1] + vb.sqrt() * z1 / s),
                    ));
                }
            }
            with_gaps(&mut sim.fixes);
            let x_n = sim.states[n - 1];
            // The sampler starts from a nominal radar (5 m, 0.03 rad), dispersed.
            let nominal = RangeBearing::new([0.0, 0.0], 5.0, 0.03).unwrap();
            let pg = ParticleGibbs::new(
                unit.clone(),
                nominal,
                prior,
                sim.fixes,
                ParticleSettings {
                    particles: plan.particles,
                    ..ParticleSettings::default()
                },
            )
            .unwrap()
            .with_noise(&settings(plan.nu))
            .unwrap();
            let run = RunSettings::default()
                .with_chains(1)
                .with_iterations(plan.warmup, plan.draws * plan.thin)
                .with_thin(plan.thin)
                .with_seed((seed ^ 0x17).wrapping_add(r as u64))
                .with_parallel(false)
                .with_store(Store::Components(vec![(n, 0), (n, 1)]));
            let post = if plan.wrong_shape {
                run_chains(&run, |_, rng| {
                    let mut s = pg.clone();
                    s.disperse_start(0.5, rng)?;
                    Ok(WrongShape(s))
                })
            } else {
                track_mcmc::run_particle_gibbs(&pg, &run)
            }
            .unwrap();
            let mut out = Vec::new();
            for (p, truth) in [
                (Parameter::ProcessIntensity, q),
                (Parameter::ObsCov { row: 0, col: 0 }, vr),
                (Parameter::ObsCov { row: 1, col: 1 }, vb),
            ] {
                let draws = &post.parameter(p).unwrap().chains[0];
                let v = ranks_with_controls(draws, truth, Scale::Log, &[1.2, 0.8]);
                out.push([v[0], v[1], v[2]]);
            }
            for c in 0..2 {
                let draws = &post.trace(n, c).unwrap().chains[0];
                let v = ranks_with_controls(draws, x_n[c], Scale::Linear, &[1.2, 0.8]);
                out.push([v[0], v[1], v[2]]);
            }
            out
        })
        .collect();
    let names = ["ln q", "ln range var", "ln bearing var", "x_n[0]", "x_n[1]"]
        .iter()
        .map(|s| (*s).to_string())
        .collect();
    let ranks = (0..5)
        .map(|q| {
            let col = |v: usize| per_rep.iter().map(|r| r[q][v]).collect::<Vec<_>>();
            [col(0), col(1), col(2)]
        })
        .collect();
    (names, ranks)
}

/// Runs the plan; returns, per quantity, whether the sampler's ranks and each spread
/// control were accepted.
fn verdicts(plan: &Plan, seed: u64) -> Vec<(String, [bool; 3])> {
    let alpha = FAMILY_ALPHA / (2 * 5) as f64;
    let (wide, narrow) = (
        power(1.2, plan.reps, plan.draws, plan.bins, alpha),
        power(0.8, plan.reps, plan.draws, plan.bins, alpha),
    );
    println!(
        "PGAS noise (nu {:?}, wrong shape {}): R {}, L {}, B {}: power 1.2x {wide:.3}, 0.8x {narrow:.3}",
        plan.nu, plan.wrong_shape, plan.reps, plan.draws, plan.bins
    );
    let (names, ranks) = sbc(plan, seed);
    names
        .into_iter()
        .zip(ranks)
        .enumerate()
        .map(|(i, (name, r))| {
            let mut ok = [false; 3];
            for (v, label) in ["sampler", "1.2x wide", "0.8x narrow"].iter().enumerate() {
                let verdict = test_ranks(&r[v], plan.draws, plan.bins, alpha, seed ^ i as u64);
                println!("  {name}, {label}: {verdict}");
                ok[v] = verdict.accepts();
            }
            (name, ok)
        })
        .collect()
}

fn assert_calibrated(v: &[(String, [bool; 3])]) {
    for (name, ok) in v {
        assert!(ok[0], "{name} is miscalibrated");
    }
}

fn fast(nu: Option<f64>, wrong_shape: bool) -> Plan {
    Plan {
        reps: 300,
        n: 8,
        draws: 19,
        thin: 20,
        warmup: 100,
        bins: 5,
        particles: 16,
        nu,
        wrong_shape,
    }
}

#[test]
fn learned_q_range_and_bearing_variances_are_calibrated_with_gaussian_fixes() {
    assert_calibrated(&verdicts(&fast(None, false), 17));
}

#[test]
fn learned_levels_are_calibrated_with_student_t_fixes() {
    assert_calibrated(&verdicts(&fast(Some(5.0), false), 18));
}

/// The negative control: `q | x` with the shape `a + nS` instead of `a + nS/2` is
/// rejected on `ln q`.
#[test]
fn a_process_conditional_with_the_wrong_shape_fails_the_calibration() {
    let v = verdicts(
        &Plan {
            reps: 150,
            ..fast(None, true)
        },
        17,
    );
    assert!(!v[0].1[0], "the wrong shape passed on ln q");
}

/// `cargo test -p track-mcmc --release --test particle_noise_sbc -- --ignored`.
#[test]
#[ignore]
fn the_learned_levels_are_calibrated_thoroughly() {
    for (nu, seed) in [(None, 1017), (Some(5.0), 1018)] {
        let plan = Plan {
            reps: 1000,
            n: 12,
            draws: 39,
            thin: 30,
            warmup: 150,
            bins: 10,
            particles: 32,
            nu,
            wrong_shape: false,
        };
        let alpha = FAMILY_ALPHA / 10.0;
        assert!(power(1.2, plan.reps, plan.draws, plan.bins, alpha) > 0.95);
        assert!(power(0.8, plan.reps, plan.draws, plan.bins, alpha) > 0.95);
        let v = verdicts(&plan, seed);
        assert_calibrated(&v);
        assert!(
            v.iter().any(|(_, ok)| !ok[1]),
            "the 1.2x wide control passed"
        );
        assert!(
            v.iter().any(|(_, ok)| !ok[2]),
            "the 0.8x narrow control passed"
        );
    }
    let v = verdicts(
        &Plan {
            reps: 1000,
            n: 12,
            draws: 39,
            thin: 30,
            warmup: 150,
            bins: 10,
            particles: 32,
            nu: None,
            wrong_shape: true,
        },
        1019,
    );
    assert!(!v[0].1[0], "the wrong shape passed on ln q");
}

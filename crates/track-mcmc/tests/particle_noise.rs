//! Particle Gibbs with learned noise levels and Student-t fixes under a range-bearing
//! radar ([`ParticleGibbs::with_noise`]):
//!
//! - each conditional (`q | x`, the range and bearing variances `| x, λ`, each weight
//!   `λ_k | x, R`) against the closed-form density it must be proportional to, evaluated
//!   independently on a grid (prior times the Gaussian likelihood of the path's
//!   increments or wrapped residuals, with nalgebra's own factorisation); the negative
//!   control, the conditional with the shape `a + n` instead of `a + n/2`, is off by far
//!   more than the tolerance;
//! - with the options off (`NoiseSettings::known()`) the draws are those of the plain
//!   sampler bit for bit (control: another seed differs);
//! - Student-t against Gaussian fixes on a track with an outlier: the Gaussian posterior
//!   of the present position is pulled away from the truth, the t's is not, and the
//!   outlier's weight flags it;
//! - what particle Gibbs does not take is a typed error.
//!
//! The calibration (SBC) is in `tests/particle_noise_sbc.rs`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::with_gaps;
use nalgebra::{Cholesky, Matrix2, Matrix4, SVector, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use statrs::function::gamma::ln_gamma;
use track_core::{
    ContinuousModel, Fix, Gaussian, LinearGaussian, PaperModel, RangeBearing, position_observation,
    simulate_observed, wrap_angle,
};
use track_mcmc::{
    DegreesOfFreedom, Error, FixNoise, InverseGamma, MarginalMove, MeasurementNoise, NoiseSettings,
    Parameter, ParticleGibbs, ParticleSettings, RunSettings, Sampler, Store, run_particle_gibbs,
};

type Pg = ParticleGibbs<RangeBearing<f64>, 4, 2, 2>;

const RADAR: [f64; 2] = [0.0, 0.0];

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

fn learned_settings(nu: Option<f64>) -> NoiseSettings<2> {
    let s = NoiseSettings::<2>::known()
        .with_learned_process(1.0, Some(InverseGamma::new(4.0, 1.5).unwrap()))
        .with_measurement(MeasurementNoise::PerComponent {
            priors: [
                Some(InverseGamma::new(4.0, 75.0).unwrap()),
                Some(InverseGamma::new(4.0, 0.0027).unwrap()),
            ],
        });
    match nu {
        Some(nu) => s.with_student_t(nu),
        None => s,
    }
}

/// A track of 12 fixes with the common gaps, its truth and a sampler learning `q`, both
/// variances and (with `nu`) Student-t weights.
fn case(nu: Option<f64>) -> (Pg, Vec<SVector<f64, 4>>, Vec<Fix<f64, 2>>) {
    let model = unit_model().with_noise_scales(0.5, 1.0).unwrap();
    let radar = RangeBearing::new(RADAR, 5.0, 0.03).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut sim = simulate_observed(&&model, &radar, &prior(), 12, &mut rng).unwrap();
    with_gaps(&mut sim.fixes);
    let truth: Vec<_> = std::iter::once(sim.initial)
        .chain(sim.states.iter().copied())
        .collect();
    let pg = ParticleGibbs::new(
        unit_model(),
        radar,
        prior(),
        sim.fixes.clone(),
        ParticleSettings {
            particles: 16,
            ..ParticleSettings::default()
        },
    )
    .unwrap()
    .with_noise(&learned_settings(nu))
    .unwrap();
    (pg, truth, sim.fixes)
}

fn ln_inverse_gamma(ig: &InverseGamma, x: f64) -> f64 {
    ig.shape * ig.scale.ln() - ln_gamma(ig.shape) - (ig.shape + 1.0) * x.ln() - ig.scale / x
}

fn ln_gamma_density(shape: f64, rate: f64, x: f64) -> f64 {
    shape * rate.ln() - ln_gamma(shape) + (shape - 1.0) * x.ln() - rate * x
}

fn ln_normal(e: f64, var: f64) -> f64 {
    -0.5 * ((2.0 * std::f64::consts::PI * var).ln() + e * e / var)
}

/// The largest minus the smallest of `a_i - b_i`: zero when `a ∝ b` (on the log scale).
fn spread(a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    d.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - d.iter().copied().fold(f64::INFINITY, f64::min)
}

/// The residuals `y_k ⊖ h(x_k)` computed here (range, wrapped bearing).
fn residual(fix: &Fix<f64, 2>, x: &SVector<f64, 4>) -> [Option<f64>; 2] {
    let (dx, dy) = (x[0] - RADAR[0], x[1] - RADAR[1]);
    [
        fix.get(0).map(|r| r - dx.hypot(dy)),
        fix.get(1).map(|b| wrap_angle(b - dy.atan2(dx))),
    ]
}

/// `q | x`: `ln p(q) + Σ_k ln N(x_k - T x_{k-1}; 0, q Q1)` (nalgebra's Cholesky and
/// determinant) on a grid of `q` is the sampler's inverse-gamma conditional plus a
/// constant, to rounding (1e-8 over a spread of log densities of order 10²). The
/// control with the shape `a + nS` instead of `a + nS/2` misses by more than 1.
#[test]
fn the_process_intensitys_conditional_is_the_closed_form_on_a_grid() {
    let (mut pg, _, _) = case(Some(4.0));
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..5 {
        pg.step(&mut rng).unwrap();
    }
    let path = pg.path().to_vec();
    let cond = pg.process_conditional(&path).unwrap();
    let unit = unit_model();
    let prior = InverseGamma::new(4.0, 1.5).unwrap();
    let q1 = *unit.process_cov();
    let t = *unit.transition();
    let grid: Vec<f64> = (1..=40).map(|i| 0.05 * i as f64).collect();
    let independent: Vec<f64> = grid
        .iter()
        .map(|&q| {
            let cov = q1 * q;
            let ch = Cholesky::new(cov).unwrap();
            let ln_det = cov.determinant().ln();
            let mut l = ln_inverse_gamma(&prior, q);
            for k in 1..path.len() {
                let d = path[k] - t * path[k - 1];
                let quad = d.dot(&ch.solve(&d));
                l += -0.5 * (4.0 * (2.0 * std::f64::consts::PI).ln() + ln_det + quad);
            }
            l
        })
        .collect();
    let sampler: Vec<f64> = grid.iter().map(|&q| ln_inverse_gamma(&cond, q)).collect();
    let s = spread(&independent, &sampler);
    assert!(s < 1e-8, "spread {s}");
    let n = (path.len() - 1) as f64;
    assert_eq!(cond.shape, prior.shape + 0.5 * 4.0 * n);
    let wrong = InverseGamma {
        shape: prior.shape + 4.0 * n,
        scale: cond.scale,
    };
    let wrong: Vec<f64> = grid.iter().map(|&q| ln_inverse_gamma(&wrong, q)).collect();
    assert!(spread(&independent, &wrong) > 1.0, "the control passed");
}

/// `R_jj | x, λ`: `ln p(v) + Σ_{k: j observed} ln N(e_kj; 0, v / λ_k)` with the
/// residuals computed here (the bearing wrapped) and the chain's current weights is the
/// sampler's conditional plus a constant, for the range and the bearing variance; the
/// control with the shape `a + m_j` misses by more than 1.
#[test]
fn the_range_and_bearing_variances_conditionals_are_the_closed_form_on_a_grid() {
    let (mut pg, _, fixes) = case(Some(4.0));
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..5 {
        pg.step(&mut rng).unwrap();
    }
    let path = pg.path().to_vec();
    let weights = pg.fix_weights().to_vec();
    assert_eq!(weights.len(), fixes.len());
    assert!(
        weights.iter().any(|&w| (w - 1.0).abs() > 1e-3),
        "weights moved"
    );
    let conds = pg.measurement_conditionals(&path).unwrap().unwrap();
    let priors = [
        InverseGamma::new(4.0, 75.0).unwrap(),
        InverseGamma::new(4.0, 0.0027).unwrap(),
    ];
    for (j, (cond, prior)) in conds.iter().zip(&priors).enumerate() {
        let centre = prior.scale / (prior.shape - 1.0);
        let grid: Vec<f64> = (1..=40).map(|i| centre * 0.08 * i as f64).collect();
        let mut m = 0.0;
        let independent: Vec<f64> = grid
            .iter()
            .map(|&v| {
                let mut l = ln_inverse_gamma(prior, v);
                for (k, fix) in fixes.iter().enumerate() {
                    if let Some(e) = residual(fix, &path[k + 1])[j] {
                        l += ln_normal(e, v / weights[k]);
                    }
                }
                l
            })
            .collect();
        for fix in &fixes {
            m += f64::from(u8::from(fix.observed()[j]));
        }
        let sampler: Vec<f64> = grid.iter().map(|&v| ln_inverse_gamma(cond, v)).collect();
        let s = spread(&independent, &sampler);
        assert!(s < 1e-8, "component {j}: spread {s}");
        let wrong = InverseGamma {
            shape: prior.shape + m,
            scale: cond.scale,
        };
        let wrong: Vec<f64> = grid.iter().map(|&v| ln_inverse_gamma(&wrong, v)).collect();
        assert!(spread(&independent, &wrong) > 1.0, "component {j}: control");
    }
}

/// `λ_k | x, R`: `ln Gamma(λ; ν/2, ν/2) + Σ_{j observed} ln N(e_kj; 0, R_jj / λ)` on a
/// grid is the sampler's gamma conditional plus a constant, for a whole, a partial and
/// a lost fix (whose conditional is the prior); the control with the shape
/// `(ν + 2 m_k)/2` misses by more than 0.1 on an observed fix.
#[test]
fn each_fix_weights_conditional_is_the_closed_form_on_a_grid() {
    let nu = 4.0;
    let (mut pg, _, fixes) = case(Some(nu));
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..5 {
        pg.step(&mut rng).unwrap();
    }
    let path = pg.path().to_vec();
    let r = pg.obs_cov();
    // Fix 1 whole, fix 3 lost, fix 6 partial (with_gaps).
    for k in [1usize, 3, 6] {
        let (shape, rate) = pg.weight_conditional(&path, k).unwrap().unwrap();
        let e = residual(&fixes[k - 1], &path[k]);
        let grid: Vec<f64> = (1..=40).map(|i| 0.06 * i as f64).collect();
        let independent: Vec<f64> = grid
            .iter()
            .map(|&w| {
                let mut l = ln_gamma_density(0.5 * nu, 0.5 * nu, w);
                for (j, e) in e.iter().enumerate() {
                    if let Some(e) = e {
                        l += ln_normal(*e, r[(j, j)] / w);
                    }
                }
                l
            })
            .collect();
        let sampler: Vec<f64> = grid
            .iter()
            .map(|&w| ln_gamma_density(shape, rate, w))
            .collect();
        let s = spread(&independent, &sampler);
        assert!(s < 1e-8, "fix {k}: spread {s}");
        let m = fixes[k - 1].observed_count() as f64;
        if m > 0.0 {
            let wrong: Vec<f64> = grid
                .iter()
                .map(|&w| ln_gamma_density(0.5 * (nu + 2.0 * m), rate, w))
                .collect();
            assert!(spread(&independent, &wrong) > 0.1, "fix {k}: control");
        }
    }
    assert!(pg.weight_conditional(&path, 0).unwrap().is_none());
    assert!(pg.weight_conditional(&path, 13).unwrap().is_none());
}

fn run(pg: &Pg, seed: u64) -> Vec<f64> {
    let settings = RunSettings::default()
        .with_chains(2)
        .with_iterations(10, 40)
        .with_seed(seed)
        .with_store(Store::Components(vec![(0, 0), (6, 1), (12, 2)]))
        .with_forecast(2);
    let post = run_particle_gibbs(pg, &settings).unwrap();
    let mut out = Vec::new();
    for (k, c) in [(0, 0), (6, 1), (12, 2)] {
        for chain in &post.trace(k, c).unwrap().chains {
            out.extend_from_slice(chain);
        }
    }
    for c in 0..4 {
        for chain in post.forecast_trace(2, c).unwrap() {
            out.extend_from_slice(&chain);
        }
    }
    out
}

/// `with_noise(&NoiseSettings::known())` is the plain sampler: the same stored draws and
/// forecasts, bit for bit, for a fixed seed. Control: another seed changes them (the
/// comparison can fail).
#[test]
fn known_noise_gives_the_plain_samplers_draws_bit_for_bit() {
    let (_, _, fixes) = case(None);
    let radar = RangeBearing::new(RADAR, 5.0, 0.03).unwrap();
    let plain = ParticleGibbs::new(
        unit_model(),
        radar,
        prior(),
        fixes,
        ParticleSettings::default(),
    )
    .unwrap();
    let known = plain.clone().with_noise(&NoiseSettings::known()).unwrap();
    assert!(!known.learns_noise());
    let a = run(&plain, 11);
    let b = run(&known, 11);
    assert_eq!(
        a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        b.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    assert_ne!(a, run(&plain, 12), "the control: another seed");
}

/// A track of 20 fixes passing about 100 m from the radar, range sd 5 m, with the last
/// fix's range 60 m long (12 sd): the Gaussian posterior of `x_n`'s position is pulled
/// more than 5 of its sds from the truth (it must explain the outlier), the Student-t's
/// (`ν = 4` known) stays within 4 of its sds (Bonferroni over the 2 components at 1e-4,
/// plus the MCSE of a 2 x 400-draw mean), and the outlier's posterior weight is below
/// 0.2 while the median weight of the others is above 0.7 (the prior mean is 1).
#[test]
fn student_t_fixes_resist_an_outlier_that_pulls_the_gaussian_posterior() {
    let model = unit_model().with_noise_scales(0.5, 1.0).unwrap();
    let radar = RangeBearing::new(RADAR, 5.0, 0.03).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut sim = simulate_observed(&&model, &radar, &prior(), 20, &mut rng).unwrap();
    let n = sim.fixes.len();
    let last = sim.fixes[n - 1];
    sim.fixes[n - 1] = Fix::full(Vector2::new(
        last.get(0).unwrap() + 60.0,
        last.get(1).unwrap(),
    ));
    let truth = sim.states[n - 1];
    let settings = RunSettings::default()
        .with_chains(2)
        .with_iterations(100, 400)
        .with_seed(5)
        .with_store(Store::Components(vec![(n, 0), (n, 1)]));
    let base = ParticleGibbs::new(
        model.clone(),
        radar,
        prior(),
        sim.fixes.clone(),
        ParticleSettings::default(),
    )
    .unwrap();
    let gauss = run_particle_gibbs(&base, &settings).unwrap();
    let student = base
        .clone()
        .with_noise(&NoiseSettings::known().with_student_t(4.0))
        .unwrap();
    let t = run_particle_gibbs(&student, &settings).unwrap();
    let z = |post: &track_mcmc::Posterior<4>, c: usize| -> f64 {
        let d = post.diagnostics(n, c).unwrap().unwrap();
        (d.mean - truth[c]).abs() / d.sd
    };
    let zg = z(&gauss, 0).max(z(&gauss, 1));
    let zt = z(&t, 0).max(z(&t, 1));
    println!("Gaussian: {zg:.1} sd from the truth; Student-t: {zt:.1} sd");
    assert!(zg > 5.0, "the Gaussian posterior was not pulled: {zg}");
    assert!(zt < 4.0, "the Student-t posterior was pulled: {zt}");
    let w = t.fix_weights();
    assert_eq!(w.len(), n);
    let mut others: Vec<f64> = w[..n - 1].to_vec();
    others.sort_by(f64::total_cmp);
    println!(
        "outlier weight {:.3}, median of the others {:.3}",
        w[n - 1],
        others[n / 2]
    );
    assert!(w[n - 1] < 0.2, "outlier weight {}", w[n - 1]);
    assert!(others[n / 2] > 0.7);
    assert!(gauss.fix_weights().is_empty());
}

/// What particle Gibbs does not take is a typed error naming it; a learned `q` and
/// variances are traced under their names.
#[test]
fn unsupported_noise_settings_are_typed_errors() {
    let (pg, _, fixes) = case(None);
    assert_eq!(
        pg.parameters(),
        &[
            Parameter::ProcessIntensity,
            Parameter::ObsCov { row: 0, col: 0 },
            Parameter::ObsCov { row: 1, col: 1 },
        ]
    );
    let radar = RangeBearing::new(RADAR, 5.0, 0.03).unwrap();
    let plain = ParticleGibbs::new(
        unit_model(),
        radar,
        prior(),
        fixes.clone(),
        ParticleSettings::default(),
    )
    .unwrap();
    let setting_name = |s: NoiseSettings<2>| match plain.clone().with_noise(&s) {
        Err(Error::InvalidSetting { name, .. }) => name,
        other => panic!("{other:?}"),
    };
    // The default has the collapsed move, which needs the Kalman likelihood.
    assert_eq!(setting_name(NoiseSettings::default()), "marginal");
    assert_eq!(
        setting_name(
            NoiseSettings::known().with_measurement(MeasurementNoise::Isotropic { prior: None })
        ),
        "measurement"
    );
    assert_eq!(
        setting_name(NoiseSettings::known().with_learned_student_t()),
        "fixes"
    );
    assert_eq!(
        setting_name(
            NoiseSettings::known()
                .with_learned_viscosity(0.1, None)
                .with_marginal_move(Some(MarginalMove::default()))
        ),
        "marginal"
    );
    assert!(matches!(
        plain
            .clone()
            .with_noise(&NoiseSettings::known().with_student_t(-1.0)),
        Err(Error::InvalidParameter { .. })
    ));
    let _ = (FixNoise::Gaussian, DegreesOfFreedom::Fixed(1.0));
    // A correlated R cannot be learned component by component.
    let cart = LinearGaussian::from_matrices(
        *unit_model().transition(),
        *unit_model().process_cov(),
        position_observation().unwrap(),
        Matrix2::new(4.0, 1.0, 1.0, 4.0),
    )
    .unwrap();
    let lin_fixes: Vec<Fix<f64, 2>> = (0..5)
        .map(|k| Fix::full(Vector2::new(k as f64, 0.0)))
        .collect();
    let pg = ParticleGibbs::new(
        cart.clone(),
        cart,
        prior(),
        lin_fixes,
        ParticleSettings::default(),
    )
    .unwrap();
    let per = NoiseSettings::known().with_measurement(MeasurementNoise::PerComponent {
        priors: [None, None],
    });
    assert!(matches!(
        pg.with_noise(&per),
        Err(Error::InvalidParameter { .. })
    ));
    // The linear noise sampler refuses the per-component R by name.
    let problem = track_mcmc::StateSpace::new(unit_model(), prior(), {
        (0..5)
            .map(|k| Fix::full(Vector2::new(k as f64, 0.0)))
            .collect()
    })
    .unwrap();
    assert!(matches!(
        track_mcmc::NoiseGibbs::new(problem, &per),
        Err(Error::InvalidSetting {
            name: "measurement",
            ..
        })
    ));
}

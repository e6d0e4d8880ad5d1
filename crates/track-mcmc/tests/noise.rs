//! The noise-learning sampler: exact reductions to the plain blocked sampler, the
//! conjugate conditionals against their closed forms, the priors' samplers against their
//! distributions, the predictive with the current `q`, diagnostics on the noise levels,
//! reproducibility and typed errors.
//!
//! Statistical bounds as in `tests/oracle.rs`: each compared scalar's z-score against its
//! MCSE (or, for independent draws, its sample standard error) is approximately standard
//! normal; a test of `K` comparisons fails when some `|z|` exceeds
//! `Φ⁻¹(1 - α / (2K))`, `α = FAMILY_ALPHA = 1e-3` (Bonferroni).

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::tolerance::{EXACT_ABS, FAMILY_ALPHA};
use common::{bonferroni_z, paper_model, paper_prior, problem, singular_q_model};
use nalgebra::{Matrix2, Matrix4, SVector, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{ContinuousCDF, InverseGamma as StatrsInverseGamma};
use track_core::{KalmanFilter, LinearGaussian, simulate};
use track_mcmc::diagnostics::mcse_mean;
use track_mcmc::{
    DegreesOfFreedom, Error, FixNoise, GammaPrior, InverseGamma, InverseWishart, MeasurementNoise,
    NoiseGibbs, NoiseSettings, Parameter, ProcessNoise, RunSettings, StateSpace, Store,
    run_blocked, run_noise,
};

/// The paper's model's `Q` is built with `accel_psd = 0.5`: `Q1 = Q / 0.5`.
const Q_REF: f64 = 0.5;

fn learned(q_prior: Option<InverseGamma>, s2_prior: Option<InverseGamma>) -> NoiseSettings<2> {
    NoiseSettings::default()
        .with_learned_process(Q_REF, q_prior)
        .with_measurement(MeasurementNoise::Isotropic { prior: s2_prior })
}

#[test]
fn with_nothing_learned_the_sampler_is_the_plain_blocked_sampler_bit_for_bit() {
    let p = problem(&paper_model(), 15, 3);
    let settings = RunSettings::default()
        .with_iterations(5, 200)
        .with_seed(17)
        .with_forecast(3)
        .with_store(Store::All);
    let plain = run_blocked(&p, &settings).unwrap();
    let noise = run_noise(&p, &NoiseSettings::known(), &settings).unwrap();
    assert_eq!(plain, noise);
    assert!(noise.parameters().is_empty() && noise.fix_weights().is_empty());
}

/// With `q` and `s²` pinned at the truth by priors of shape 10^8 (posterior sd 10^-4
/// relative) the learned-noise sampler is the known-noise posterior: its means and
/// marginal variances match the RTS smoother's within Bonferroni MCSE bounds, and the
/// noise draws stay at the truth.
#[test]
fn with_priors_concentrated_at_the_truth_the_states_match_the_rts_smoother() {
    let model = paper_model();
    let p = problem(&model, 20, 21);
    let kf = KalmanFilter::new(&model);
    let smoothed = kf
        .smooth(&kf.filter(p.prior(), p.fixes()).unwrap())
        .unwrap();
    let a = 1e8;
    let noise = learned(
        Some(InverseGamma::new(a, Q_REF * (a - 1.0)).unwrap()),
        Some(InverseGamma::new(a, 16.0 * (a - 1.0)).unwrap()),
    );
    let settings = RunSettings::default()
        .with_iterations(200, 3000)
        .with_seed(5)
        .with_store(Store::All);
    let post = run_noise(&p, &noise, &settings).unwrap();
    let z_crit = bonferroni_z(FAMILY_ALPHA, smoothed.states.len() * 4 * 2);
    for (k, s) in smoothed.states.iter().enumerate() {
        for c in 0..4 {
            let t = post.trace(k, c).unwrap();
            let n = (t.chains.len() * t.chains[0].len()) as f64;
            let m = t.chains.iter().flatten().sum::<f64>() / n;
            let zm = (m - s.mean[c]) / mcse_mean(&t.chains).unwrap();
            let sq: Vec<Vec<f64>> = t
                .chains
                .iter()
                .map(|ch| ch.iter().map(|x| (x - m) * (x - m)).collect())
                .collect();
            let v = sq.iter().flatten().sum::<f64>() / n;
            let zv = (v - s.cov[(c, c)]) / mcse_mean(&sq).unwrap();
            assert!(
                zm.abs() < z_crit && zv.abs() < z_crit,
                "x_{k}[{c}]: z {zm:.2} {zv:.2} (bound {z_crit:.2})"
            );
        }
    }
    let q = post.parameter(Parameter::ProcessIntensity).unwrap().mean();
    let s2 = post
        .parameter(Parameter::MeasurementVariance)
        .unwrap()
        .mean();
    assert!((q / Q_REF - 1.0).abs() < 1e-3, "q {q}");
    assert!((s2 / 16.0 - 1.0).abs() < 1e-3, "s2 {s2}");
}

/// The oracle: `q | x ~ IG(a + ½ Σ rank Q1_k, b + ½ Σ d_kᵀ Q1_k⁻¹ d_k)` with the dense
/// inverse of `Q1_k`; `s² | x ~ IG(a + ½ m_obs, b + ½ Σ observed squared residuals)`,
/// lost components not counted.
#[test]
fn the_inverse_gamma_conditionals_match_their_closed_forms_for_a_known_path() {
    let model = paper_model();
    let p = problem(&model, 12, 4);
    let path: Vec<SVector<f64, 4>> = (0..=12)
        .map(|k| Vector4::new(k as f64, 2.0 * k as f64 - 3.0, 1.0, 0.5 + 0.1 * k as f64))
        .collect();
    let prior_q = InverseGamma::new(3.0, 1.5).unwrap();
    let prior_s = InverseGamma::new(2.5, 20.0).unwrap();
    let s = NoiseGibbs::new(p.clone(), &learned(Some(prior_q), Some(prior_s))).unwrap();
    let q1_inv = (model.process_cov() / Q_REF).try_inverse().unwrap();
    let t = model.transition();
    let ss: f64 = (1..=12)
        .map(|k| {
            let d = path[k] - t * path[k - 1];
            (d.transpose() * q1_inv * d)[(0, 0)]
        })
        .sum();
    let got = s.process_conditional(&path).unwrap();
    assert!((got.shape - (3.0 + 0.5 * 4.0 * 12.0)).abs() < EXACT_ABS);
    assert!((got.scale - (1.5 + 0.5 * ss)).abs() < 1e-9 * got.scale);
    // Fix 3 lost, fix 6 lost its y, fix 9 its x (common::with_gaps).
    let (mut count, mut sr) = (0.0, 0.0);
    for (i, f) in p.fixes().iter().enumerate() {
        for (j, x) in path[i + 1].iter().take(2).enumerate() {
            if let Some(y) = f.get(j) {
                count += 1.0;
                sr += (y - x).powi(2);
            }
        }
    }
    assert_eq!(count, 2.0 * 12.0 - 4.0);
    let got = s.measurement_conditional(&path).unwrap();
    assert!((got.shape - (2.5 + 0.5 * count)).abs() < EXACT_ABS);
    assert!((got.scale - (20.0 + 0.5 * sr)).abs() < 1e-9 * got.scale);
}

/// `R = s² R1` for a correlated anisotropic `R1`: `s² | x ~ IG(a + ½ m_obs, b + ½ Σ_k
/// e_kᵀ (R1_oo)⁻¹ e_k)`, the quadratic form of each fix's residual over its observed
/// block (for a partial fix the scalar `e_j² / R1_jj`), computed here with the dense
/// 2x2 inverse. The control: the isotropic conditional (`|e|²`) on the same path differs
/// from it by far more than the tolerance.
#[test]
fn the_scaled_measurement_conditional_uses_the_observed_block_of_r1() {
    let model = paper_model();
    let p = problem(&model, 12, 4);
    let path: Vec<SVector<f64, 4>> = (0..=12)
        .map(|k| Vector4::new(k as f64, 2.0 * k as f64 - 3.0, 1.0, 0.5 + 0.1 * k as f64))
        .collect();
    let r1 = Matrix2::new(1.0, 0.75, 0.75, 2.25);
    let prior_s = InverseGamma::new(2.5, 20.0).unwrap();
    let settings = NoiseSettings::default()
        .with_process(ProcessNoise::Known)
        .with_measurement(MeasurementNoise::Scaled {
            unit: r1,
            prior: Some(prior_s),
        });
    let s = NoiseGibbs::new(p.clone(), &settings).unwrap();
    let r1_inv = r1.try_inverse().unwrap();
    let (mut count, mut ss, mut iso) = (0.0, 0.0, 0.0);
    for (i, f) in p.fixes().iter().enumerate() {
        let x = path[i + 1];
        match (f.get(0), f.get(1)) {
            (Some(a), Some(b)) => {
                let e = nalgebra::Vector2::new(a - x[0], b - x[1]);
                count += 2.0;
                ss += (e.transpose() * r1_inv * e)[(0, 0)];
                iso += e.norm_squared();
            }
            (Some(a), None) => {
                count += 1.0;
                ss += (a - x[0]).powi(2) / r1[(0, 0)];
                iso += (a - x[0]).powi(2);
            }
            (None, Some(b)) => {
                count += 1.0;
                ss += (b - x[1]).powi(2) / r1[(1, 1)];
                iso += (b - x[1]).powi(2);
            }
            (None, None) => {}
        }
    }
    let got = s.measurement_conditional(&path).unwrap();
    assert!((got.shape - (2.5 + 0.5 * count)).abs() < EXACT_ABS);
    assert!((got.scale - (20.0 + 0.5 * ss)).abs() < 1e-9 * got.scale);
    assert!((got.scale - (20.0 + 0.5 * iso)).abs() > 1e-3 * got.scale);
    // The chain starts at s² = tr(R1⁻¹ R) / 2 for the problem's R = 16 I.
    assert!((s.measurement_variance() - 16.0 * r1_inv.trace() / 2.0).abs() < 1e-12 * 16.0);
}

/// `R = s² R1` with `R1 = I` is the isotropic sampler, bit for bit.
#[test]
fn a_scaled_measurement_noise_with_unit_shape_is_the_isotropic_sampler_bit_for_bit() {
    let p = problem(&paper_model(), 15, 3);
    let settings = RunSettings::default()
        .with_iterations(250, 100)
        .with_seed(17)
        .with_forecast(2)
        .with_store(Store::All);
    let iso = run_noise(&p, &learned(None, None), &settings).unwrap();
    let scaled = NoiseSettings::default()
        .with_learned_process(Q_REF, None)
        .with_measurement(MeasurementNoise::Scaled {
            unit: Matrix2::identity(),
            prior: None,
        });
    assert_eq!(iso, run_noise(&p, &scaled, &settings).unwrap());
}

/// A unit shape `R1` that is not symmetric positive definite is a typed error.
#[test]
fn a_scaled_measurement_noise_with_a_bad_shape_is_a_typed_error() {
    let p = problem(&paper_model(), 8, 1);
    for unit in [
        Matrix2::new(1.0, 2.0, 2.0, 1.0),
        Matrix2::new(1.0, 0.5, 0.4, 1.0),
        Matrix2::new(1.0, 0.0, 0.0, f64::NAN),
    ] {
        let settings = NoiseSettings::default()
            .with_measurement(MeasurementNoise::Scaled { unit, prior: None });
        let err = NoiseGibbs::new(p.clone(), &settings).unwrap_err();
        assert!(
            matches!(err, Error::NotPositiveDefinite { .. }),
            "{unit}: {err}"
        );
    }
}

/// A singular `Q1` (noise on the velocities only) has rank 2: the conditional counts 2
/// dimensions per step and uses the pseudo-inverse (the velocity block's inverse).
#[test]
fn a_singular_unit_process_noise_counts_its_rank_and_uses_the_pseudo_inverse() {
    let model = singular_q_model();
    let p = problem(&model, 10, 6);
    let s = NoiseGibbs::new(
        p,
        &NoiseSettings::<2>::known()
            .with_learned_process(1.0, Some(InverseGamma::new(2.0, 1.0).unwrap())),
    )
    .unwrap();
    let path: Vec<SVector<f64, 4>> = (0..=10)
        .map(|k| Vector4::new(0.3 * k as f64, -0.2 * k as f64, 0.1 * k as f64, 1.0))
        .collect();
    let t = model.transition();
    let ss: f64 = (1..=10)
        .map(|k| {
            let d = path[k] - t * path[k - 1];
            (d[2] * d[2] + d[3] * d[3]) / 0.3
        })
        .sum();
    let got = s.process_conditional(&path).unwrap();
    assert!((got.shape - (2.0 + 0.5 * 2.0 * 10.0)).abs() < EXACT_ABS);
    assert!((got.scale - (1.0 + 0.5 * ss)).abs() < 1e-9 * got.scale);
}

/// Kolmogorov-Smirnov test of 20 000 inverse-gamma draws against statrs' CDF: the
/// critical value of `sqrt(N) D` at `α = 1e-3` is 1.95 (the Kolmogorov distribution).
#[test]
fn inverse_gamma_draws_follow_the_inverse_gamma_distribution() {
    let ig = InverseGamma::new(3.5, 2.0).unwrap();
    let oracle = StatrsInverseGamma::new(3.5, 2.0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let n = 20_000;
    let mut x: Vec<f64> = (0..n).map(|_| ig.sample(&mut rng).unwrap()).collect();
    x.sort_by(f64::total_cmp);
    let d = x
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let f = oracle.cdf(v);
            (f - i as f64 / n as f64)
                .abs()
                .max(((i + 1) as f64 / n as f64 - f).abs())
        })
        .fold(0.0, f64::max);
    assert!(
        (n as f64).sqrt() * d < 1.95,
        "KS statistic {}",
        (n as f64).sqrt() * d
    );
}

/// Inverse-Wishart draws: the mean of each entry against `Ψ / (ν - p - 1)` and its
/// second moments against their closed forms (Press 1982; `p = 2`, `c = (ν - p)
/// (ν - p - 1)² (ν - p - 3)`):
///
/// ```text
/// Cov(X_ij, X_kl) = [2 ψ_ij ψ_kl + (ν - p - 1)(ψ_ik ψ_jl + ψ_il ψ_kj)] / c
/// ```
///
/// each z-scored by its sample standard error from independent draws (the fourth
/// moments exist for `ν > p + 7`: ν = 14). The negative control: Wishart-free draws with
/// the right mean and the wrong spread (the same mean from ν' = 20, rescaled) pass the
/// mean test but must fail the second-moment test.
#[test]
fn inverse_wishart_draws_have_the_inverse_wishart_mean_and_covariances() {
    let psi = Matrix2::new(30.0, 6.0, 6.0, 20.0);
    let nu = 14.0;
    let iw = InverseWishart::new(nu, psi).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 40_000;
    let draws: Vec<Matrix2<f64>> = (0..n).map(|_| iw.sample(&mut rng).unwrap()).collect();
    // The control: IW(20, Ψ (20 - 3) / (14 - 3)) has the same mean, a smaller spread.
    let other = InverseWishart::new(20.0, psi * (17.0 / 11.0)).unwrap();
    let wrong: Vec<Matrix2<f64>> = (0..n).map(|_| other.sample(&mut rng).unwrap()).collect();
    let p = 2.0;
    let c = (nu - p) * (nu - p - 1.0).powi(2) * (nu - p - 3.0);
    let cov = |i: usize, j: usize, k: usize, l: usize| {
        (2.0 * psi[(i, j)] * psi[(k, l)]
            + (nu - p - 1.0) * (psi[(i, k)] * psi[(j, l)] + psi[(i, l)] * psi[(k, j)]))
            / c
    };
    let mean = iw.mean().unwrap();
    let entries = [(0, 0), (0, 1), (1, 1)];
    let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    let z_crit = bonferroni_z(FAMILY_ALPHA, entries.len() + pairs.len());
    // The z-scores of the means and of the covariances of entry pairs (a, b).
    let scores = |draws: &[Matrix2<f64>]| -> (Vec<f64>, Vec<f64>) {
        let cols: Vec<Vec<f64>> = entries
            .iter()
            .map(|&(i, j)| draws.iter().map(|d| d[(i, j)]).collect())
            .collect();
        let m: Vec<f64> = cols
            .iter()
            .map(|v| v.iter().sum::<f64>() / n as f64)
            .collect();
        let z_mean = entries
            .iter()
            .enumerate()
            .map(|(e, &(i, j))| {
                let sd = (cols[e].iter().map(|x| (x - m[e]).powi(2)).sum::<f64>() / (n - 1) as f64)
                    .sqrt();
                (m[e] - mean[(i, j)]) / (sd / (n as f64).sqrt())
            })
            .collect();
        let z_cov = pairs
            .iter()
            .map(|&(a, b)| {
                let prod: Vec<f64> = (0..n)
                    .map(|t| (cols[a][t] - m[a]) * (cols[b][t] - m[b]))
                    .collect();
                let s = prod.iter().sum::<f64>() / (n - 1) as f64;
                let sd =
                    (prod.iter().map(|x| (x - s).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
                let (i, j) = entries[a];
                let (k, l) = entries[b];
                (s - cov(i, j, k, l)) / (sd / (n as f64).sqrt())
            })
            .collect();
        (z_mean, z_cov)
    };
    let (z_mean, z_cov) = scores(&draws);
    println!("means {z_mean:.2?}, covariances {z_cov:.2?}");
    assert!(z_mean.iter().chain(&z_cov).all(|z| z.abs() < z_crit));
    let (zw_mean, zw_cov) = scores(&wrong);
    println!("control: means {zw_mean:.2?}, covariances {zw_cov:.2?}");
    assert!(
        zw_mean.iter().all(|z| z.abs() < z_crit),
        "the control has the right mean"
    );
    assert!(
        zw_cov.iter().any(|z| z.abs() > z_crit),
        "the control's spread passed"
    );
    assert!(
        draws
            .iter()
            .all(|d| d[(0, 1)] == d[(1, 0)] && d.determinant() > 0.0)
    );
}

/// The predictive propagates each draw of `x_n` with that sweep's `q`: at `h = 1` its
/// mean is `T E[x_n]` and its variance `T Var(x_n) Tᵀ + E[q] Q1` (law of total
/// variance), each within Bonferroni MCSE bounds of the estimates from the traces.
#[test]
fn the_predictive_carries_the_uncertainty_of_the_learned_process_noise() {
    let model = paper_model();
    let p = problem(&model, 25, 31);
    let settings = RunSettings::default()
        .with_iterations(200, 3000)
        .with_seed(12)
        .with_store(Store::LastState)
        .with_forecast(1);
    let post = run_noise(&p, &learned(None, None), &settings).unwrap();
    let f = post.forecast().unwrap();
    assert_eq!(f.ensemble_size(), Some(4 * 3000));
    let t = model.transition();
    let q1 = model.process_cov() / Q_REF;
    let q_mean = post.parameter(Parameter::ProcessIntensity).unwrap().mean();
    let n = 25;
    let z_crit = bonferroni_z(FAMILY_ALPHA, 4 * 2);
    for c in 0..4 {
        let chains = post.forecast_trace(1, c).unwrap();
        let total = (chains.len() * chains[0].len()) as f64;
        let m = chains.iter().flatten().sum::<f64>() / total;
        // T x_n row c, from the stored draws of x_n.
        let tx: Vec<Vec<f64>> = (0..post.chains())
            .map(|ch| {
                (0..post.kept())
                    .map(|i| {
                        (0..4)
                            .map(|j| t[(c, j)] * post.trace(n, j).unwrap().chains[ch][i])
                            .sum()
                    })
                    .collect()
            })
            .collect();
        let tm = tx.iter().flatten().sum::<f64>() / total;
        let tv = tx.iter().flatten().map(|x| (x - tm).powi(2)).sum::<f64>() / total;
        let expected_var = tv + q_mean * q1[(c, c)];
        let zm = (m - tm) / mcse_mean(&chains).unwrap();
        let sq: Vec<Vec<f64>> = chains
            .iter()
            .map(|ch| ch.iter().map(|x| (x - m).powi(2)).collect())
            .collect();
        let v = sq.iter().flatten().sum::<f64>() / total;
        let zv = (v - expected_var) / mcse_mean(&sq).unwrap();
        assert!(
            zm.abs() < z_crit && zv.abs() < z_crit,
            "x_(n+1)[{c}]: z {zm:.2} {zv:.2}"
        );
    }
}

#[test]
fn the_noise_levels_are_traced_with_diagnostics_and_the_runs_are_reproducible() {
    let p = problem(&paper_model(), 30, 41);
    let noise = learned(None, None).with_learned_student_t();
    let settings = RunSettings::default()
        .with_iterations(200, 1000)
        .with_seed(3)
        .with_store(Store::None);
    let a = run_noise(&p, &noise, &settings).unwrap();
    let b = run_noise(&p, &noise, &settings.clone().with_parallel(false)).unwrap();
    assert_eq!(a, b, "parallel and sequential runs must agree bit for bit");
    let names: Vec<Parameter> = a.parameters().iter().map(|t| t.parameter).collect();
    assert_eq!(
        names,
        [
            Parameter::ProcessIntensity,
            Parameter::MeasurementVariance,
            Parameter::DegreesOfFreedom
        ]
    );
    for t in a.parameters() {
        let d = t.diagnostics().unwrap();
        assert!(d.rhat < 1.05, "{}: R-hat {}", t.parameter, d.rhat);
        assert!(d.ess_bulk > 100.0, "{}: ESS {}", t.parameter, d.ess_bulk);
        let (lo, hi) = t.interval(0.9).unwrap();
        assert!(lo < d.mean && d.mean < hi && lo > 0.0);
        assert_eq!(t.chains.len(), 4);
        assert!(t.chains.iter().all(|c| c.len() == 1000));
    }
    // The run's worst R-hat and smallest ESS cover the noise levels (no state stored).
    let worst = a.worst().unwrap().expect("the parameters are traced");
    let worst_param = a
        .parameters()
        .iter()
        .map(|t| t.diagnostics().unwrap())
        .fold((0.0f64, f64::INFINITY, f64::INFINITY), |(r, e, t), d| {
            (r.max(d.rhat), e.min(d.ess_bulk), t.min(d.ess_tail))
        });
    assert_eq!(
        (worst.max_rhat, worst.min_ess_bulk, worst.min_ess_tail),
        worst_param
    );
    assert_eq!(a.fix_weights().len(), 30);
    assert!(a.fix_weights().iter().all(|w| *w > 0.0));
    // Fix 3 is lost: its weight is drawn from its prior, mean 1 (up to MC error).
    assert!(
        (a.fix_weights()[2] - 1.0).abs() < 0.2,
        "{}",
        a.fix_weights()[2]
    );
}

// The learned full `R` with lost fixes is calibrated in `tests/noise_sbc.rs`
// (`a_full_measurement_covariance_is_calibrated`: 2 of every 10 fixes partial, 1 lost).

/// Learning `g` needs the collapsed move and a problem discretised from the viscous model
/// at the stated reference: a uniform-motion model, a model whose `Q` is not the viscous
/// one, a wrong reference and a bad prior are typed errors; the right set-up is accepted,
/// its interval recovered from each step's transition (irregular intervals too).
#[test]
fn a_learned_viscosity_checks_its_model_and_settings() {
    use track_core::{ContinuousModel, IrregularModel, position_observation};
    let viscous = NoiseSettings::default().with_learned_viscosity(0.1, None);
    let p = problem(&paper_model(), 8, 1);
    assert!(NoiseGibbs::new(p.clone(), &viscous).is_ok());
    let irregular = IrregularModel::new(
        ContinuousModel::viscous(0.1, 0.5).unwrap(),
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    let steps = irregular
        .models_for_times(0.0, &[0.7, 1.9, 2.2, 3.5, 4.0])
        .unwrap();
    let fixes = p.fixes()[..5].to_vec();
    let ip = StateSpace::with_step_models(steps.clone(), steps[0].clone(), paper_prior(), fixes)
        .unwrap();
    let s = NoiseGibbs::new(ip, &viscous.with_learned_process(0.5, None)).unwrap();
    assert!(track_mcmc::Sampler::parameters(&s).contains(&Parameter::Viscosity));
    let names = |e: Error| match e {
        Error::InvalidParameter { name, .. } => name,
        Error::InvalidSetting { name, .. } => name,
        other => panic!("{other}"),
    };
    let uniform = LinearGaussian::from_continuous(
        &ContinuousModel::uniform_motion(0.5).unwrap(),
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    let bad = |p: StateSpace<4, 2>, s: NoiseSettings<2>| names(NoiseGibbs::new(p, &s).unwrap_err());
    assert_eq!(bad(problem(&uniform, 8, 1), viscous), "viscosity reference");
    assert_eq!(
        bad(problem(&singular_q_model(), 8, 1), viscous),
        "viscosity reference"
    );
    assert_eq!(
        bad(
            p.clone(),
            NoiseSettings::default().with_learned_viscosity(0.3, None)
        ),
        "viscosity reference"
    );
    assert_eq!(
        bad(
            p.clone(),
            NoiseSettings::default().with_learned_viscosity(-0.1, None)
        ),
        "viscosity reference"
    );
    assert_eq!(
        bad(
            p.clone(),
            NoiseSettings::default().with_learned_viscosity(
                0.1,
                Some(GammaPrior {
                    shape: 0.0,
                    rate: 1.0
                })
            )
        ),
        "viscosity prior shape"
    );
    assert_eq!(bad(p, viscous.with_marginal_move(None)), "marginal");
}

#[test]
fn misspecified_noise_settings_are_typed_errors() {
    let p = problem(&paper_model(), 8, 1);
    let bad = |s: NoiseSettings<2>| NoiseGibbs::new(p.clone(), &s).unwrap_err();
    let ig = |a, b| InverseGamma { shape: a, scale: b };
    for (s, name) in [
        (
            learned(Some(ig(0.0, 1.0)), None),
            "process-noise prior shape",
        ),
        (
            learned(Some(ig(2.0, -1.0)), None),
            "process-noise prior scale",
        ),
        (
            learned(None, Some(ig(-2.0, 1.0))),
            "measurement-noise prior shape",
        ),
        (
            learned(None, Some(ig(2.0, f64::NAN))),
            "measurement-noise prior scale",
        ),
        (
            NoiseSettings::default().with_learned_process(0.0, None),
            "process-noise reference intensity",
        ),
        (
            NoiseSettings::default().with_student_t(0.0),
            "degrees of freedom",
        ),
        (
            NoiseSettings::default().with_student_t(-3.0),
            "degrees of freedom",
        ),
        (
            NoiseSettings::default()
                .with_process(ProcessNoise::Known)
                .with_student_t(f64::INFINITY),
            "degrees of freedom",
        ),
        (
            NoiseSettings {
                fixes: FixNoise::StudentT(DegreesOfFreedom::Learned {
                    prior: GammaPrior {
                        shape: 2.0,
                        rate: 0.0,
                    },
                    initial: 4.0,
                    step: 0.5,
                }),
                ..NoiseSettings::default()
            },
            "degrees-of-freedom prior rate",
        ),
        (
            NoiseSettings {
                fixes: FixNoise::StudentT(DegreesOfFreedom::Learned {
                    prior: GammaPrior::default(),
                    initial: 4.0,
                    step: 0.0,
                }),
                ..NoiseSettings::default()
            },
            "degrees-of-freedom proposal step",
        ),
    ] {
        match bad(s) {
            Error::InvalidParameter { name: got, .. } => assert_eq!(got, name),
            other => panic!("expected InvalidParameter({name}), got {other:?}"),
        }
    }
    let iw_dof = NoiseSettings::<2>::known().with_measurement(MeasurementNoise::Full {
        prior: Some(InverseWishart {
            dof: 1.0,
            scale: Matrix2::identity(),
        }),
    });
    assert!(matches!(
        bad(iw_dof),
        Error::InvalidParameter {
            name: "inverse-Wishart degrees of freedom",
            ..
        }
    ));
    let iw_scale = NoiseSettings::<2>::known().with_measurement(MeasurementNoise::Full {
        prior: Some(InverseWishart {
            dof: 5.0,
            scale: Matrix2::new(1.0, 2.0, 2.0, 1.0),
        }),
    });
    assert!(matches!(bad(iw_scale), Error::NotPositiveDefinite { .. }));
    assert!(
        InverseGamma::new(1.0, 0.0).is_err()
            && InverseWishart::new(3.0, -Matrix2::identity()).is_err()
    );
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert!(ig(-1.0, 1.0).sample(&mut rng).is_err());
    // No process noise at all: q is not identified.
    let m = paper_model();
    let zero_q = LinearGaussian::from_matrices(
        *m.transition(),
        Matrix4::zeros(),
        *m.observation(),
        *m.obs_cov(),
    )
    .unwrap();
    let pz = StateSpace::new(zero_q, paper_prior(), p.fixes().to_vec()).unwrap();
    assert!(matches!(
        NoiseGibbs::new(pz, &NoiseSettings::default()).unwrap_err(),
        Error::ZeroProcessNoise { step: 1 }
    ));
    // Probabilities of the parameter summaries.
    let post = run_noise(
        &p,
        &learned(None, None),
        &RunSettings::default().with_iterations(200, 10),
    )
    .unwrap();
    let t = post.parameter(Parameter::ProcessIntensity).unwrap();
    assert!(matches!(
        t.quantile(1.5),
        Err(Error::InvalidProbability { .. })
    ));
    assert!(matches!(
        t.interval(1.0),
        Err(Error::InvalidProbability { .. })
    ));
    assert!(
        NoiseGibbs::new(p.clone(), &NoiseSettings::default())
            .unwrap()
            .set_noise(-1.0, 1.0)
            .is_err()
    );
}

/// Irregular intervals: `Q_k = q Q1_k` with `Q1_k` the discretisation of each interval at
/// unit density, so the `q` conditional sums each step's own `d_kᵀ Q1_k⁻¹ d_k` (dense
/// inverse as the oracle) and the path draw uses each step's model.
#[test]
fn irregular_intervals_keep_the_process_conditional_conjugate_step_by_step() {
    let unit = track_core::IrregularModel::new(
        track_core::ContinuousModel::viscous(0.1, 1.0).unwrap(),
        1.0,
        track_core::position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    let times: Vec<f64> = (1..=10)
        .map(|i| i as f64 + 0.3 * ((i * 5) % 4) as f64)
        .collect();
    let steps = unit.models_for_times(0.0, &times).unwrap();
    let prior = paper_prior();
    let sim = simulate(
        &steps.as_slice(),
        &prior,
        10,
        &mut ChaCha8Rng::seed_from_u64(3),
    )
    .unwrap();
    let p = StateSpace::with_step_models(steps.clone(), unit.nominal().clone(), prior, sim.fixes)
        .unwrap();
    let ig = InverseGamma::new(2.0, 1.0).unwrap();
    let s = NoiseGibbs::new(
        p.clone(),
        &NoiseSettings::<2>::known().with_learned_process(1.0, Some(ig)),
    )
    .unwrap();
    let path: Vec<SVector<f64, 4>> = std::iter::once(sim.initial).chain(sim.states).collect();
    let ss: f64 = (1..=10)
        .map(|k| {
            let m = &steps[k - 1];
            let d = path[k] - m.transition() * path[k - 1];
            (d.transpose() * m.process_cov().try_inverse().unwrap() * d)[(0, 0)]
        })
        .sum();
    let got = s.process_conditional(&path).unwrap();
    assert!((got.shape - (2.0 + 0.5 * 4.0 * 10.0)).abs() < EXACT_ABS);
    assert!((got.scale - (1.0 + 0.5 * ss)).abs() < 1e-9 * got.scale);
    // And a run over the irregular models learns q without error, near the truth q = 1.
    let settings = RunSettings::default()
        .with_iterations(200, 500)
        .with_seed(4)
        .with_store(Store::None);
    let post = run_noise(
        &p,
        &NoiseSettings::<2>::known().with_learned_process(1.0, None),
        &settings,
    )
    .unwrap();
    let (lo, hi) = post
        .parameter(Parameter::ProcessIntensity)
        .unwrap()
        .interval(0.999)
        .unwrap();
    assert!(lo < 1.0 && 1.0 < hi, "q interval [{lo}, {hi}]");
}

/// Student-t fixes with ν known and the problem's `R`: given the path, each weight's full
/// conditional is `Gamma((ν + m_k)/2, rate (ν + d_k)/2)` (`d_k` the residual's quadratic
/// form in `R` over its `m_k` observed components; the prior for a lost fix). With the
/// path pinned at the truth by a near-singular prior and `Q` (so that `d_k` is known),
/// the mean of each weight's draws must be `(ν + m_k) / (ν + d_k)` within Bonferroni
/// bounds of their sample standard error. ν = 3 and a 40 m outlier make the weights range
/// from about 0.02 to 1.6, so a sampler that ignores the residual (weights from the
/// prior, mean 1) or uses the wrong count (`m_k = 2` for a partial fix) is far outside:
/// the negative control computes the wrong-count mean and asserts the test rejects it.
#[test]
fn student_t_weights_follow_their_conditional_given_the_path() {
    use track_mcmc::Sampler;
    let base = paper_model();
    let tiny = 1e-12;
    let model = LinearGaussian::from_matrices(
        *base.transition(),
        base.process_cov() * tiny,
        *base.observation(),
        *base.obs_cov(),
    )
    .unwrap();
    let prior_tight =
        track_core::Gaussian::new(Vector4::new(0.0, 0.0, 2.0, 1.0), Matrix4::identity() * tiny)
            .unwrap();
    let mut sim = simulate(&&model, &prior_tight, 12, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
    common::with_gaps(&mut sim.fixes);
    sim.fixes[6] = common::full_fix(
        sim.fixes[6].get(0).unwrap() + 40.0,
        sim.fixes[6].get(1).unwrap(),
    );
    let nu = 3.0;
    let r_inv = base.obs_cov().try_inverse().unwrap();
    let expected: Vec<(f64, f64)> = sim
        .fixes
        .iter()
        .zip(&sim.states)
        .map(|(f, x)| {
            let obs = f.observed();
            let m = f.observed_count() as f64;
            let mut d = 0.0;
            for i in 0..2 {
                for j in 0..2 {
                    if obs[i] && obs[j] {
                        // R is diagonal: the observed block's inverse is the block of R⁻¹.
                        d +=
                            (f.get(i).unwrap() - x[i]) * r_inv[(i, j)] * (f.get(j).unwrap() - x[j]);
                    }
                }
            }
            // (right, wrong count m = 2 for every observed fix)
            let wrong_m = if m > 0.0 { 2.0 } else { 0.0 };
            ((nu + m) / (nu + d), (nu + wrong_m) / (nu + d))
        })
        .collect();
    let p = StateSpace::new(model, prior_tight, sim.fixes).unwrap();
    let noise = NoiseSettings::<2>::known().with_student_t(nu);
    let mut s = NoiseGibbs::new(p, &noise).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let sweeps = 4000;
    let mut sums = vec![(0.0, 0.0); expected.len()];
    for _ in 0..sweeps {
        s.step(&mut rng).unwrap();
        for (acc, w) in sums.iter_mut().zip(s.fix_weights()) {
            acc.0 += w;
            acc.1 += w * w;
        }
    }
    let z_crit = bonferroni_z(FAMILY_ALPHA, expected.len());
    let n = sweeps as f64;
    let mut wrong_rejected = false;
    for (k, ((sum, sum2), (right, wrong))) in sums.iter().zip(&expected).enumerate() {
        let mean = sum / n;
        let se = ((sum2 / n - mean * mean) / n).sqrt();
        let z = (mean - right) / se;
        assert!(
            z.abs() < z_crit,
            "weight {k}: mean {mean:.4}, expected {right:.4}, z {z:.1}"
        );
        wrong_rejected |= ((mean - wrong) / se).abs() > z_crit;
    }
    assert!(
        expected[6].0 < 0.1,
        "the outlier's weight is small: {}",
        expected[6].0
    );
    assert!(wrong_rejected, "the wrong-count control was not rejected");
}

/// The sweeps of the noise-learning samplers allocate nothing: the step models, the
/// proposal's filter output and every scratch buffer are allocated at construction (the
/// probe shows the counter works).
#[test]
fn noise_learning_sweeps_allocate_nothing() {
    use track_mcmc::Sampler;
    let probe = allocation_counter::measure(|| {
        std::hint::black_box(vec![0u8; 64]);
    });
    assert!(probe.count_total >= 1);
    let p = problem(&paper_model(), 30, 8);
    for noise in [
        learned(None, None),
        learned(None, None).with_learned_student_t(),
        NoiseSettings::<2>::known()
            .with_learned_process(Q_REF, None)
            .with_measurement(MeasurementNoise::Full { prior: None })
            .with_student_t(5.0),
    ] {
        let mut s = NoiseGibbs::new(p.clone(), &noise).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // Past the collapsed move's adaptation.
        for _ in 0..250 {
            s.step(&mut rng).unwrap();
        }
        let info = allocation_counter::measure(|| {
            for _ in 0..20 {
                s.step(&mut rng).unwrap();
            }
        });
        assert_eq!(
            info.count_total, 0,
            "{noise:?}: {} allocations",
            info.count_total
        );
    }
}

/// Carry mode: with Gaussian fixes and an isotropic `R`, the collapsed move carries the
/// filter and backward factors of the current `(q, s²)` from one sweep to the next
/// instead of recomputing them. The carried state must be exactly what a fresh
/// computation gives: a clone whose cache is dropped (`set_noise` to the same values)
/// steps bit for bit like the original, sweep after sweep, accepted or rejected.
#[test]
fn the_carried_filter_of_the_collapsed_move_equals_a_fresh_one_bit_for_bit() {
    use track_mcmc::Sampler;
    let p = problem(&paper_model(), 25, 61);
    let mut a = NoiseGibbs::new(p, &learned(None, None)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..a.adaptation_sweeps() + 20 {
        a.step(&mut rng).unwrap();
    }
    for _ in 0..40 {
        let mut b = a.clone();
        b.set_noise(a.process_intensity(), a.measurement_variance())
            .unwrap();
        let mut rb = rng.clone();
        a.step(&mut rng).unwrap();
        b.step(&mut rb).unwrap();
        assert_eq!(a.path(), b.path());
        assert_eq!(a.process_intensity(), b.process_intensity());
        assert_eq!(a.measurement_variance(), b.measurement_variance());
    }
    let acc = a.marginal_acceptance().unwrap();
    assert!(acc > 0.05 && acc < 0.95, "both outcomes exercised: {acc}");
}

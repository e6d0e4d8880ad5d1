//! The forecast: exact moments, whole-path sampling as a Gauss-Markov chain, ensembles,
//! and the reproducibility of everything that draws.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use nalgebra::{Matrix2, Matrix4, SMatrix, Vector4};
use rand::SeedableRng;
use rand::distr::Distribution;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Fix, Forecast, Gaussian, KalmanFilter, LinearGaussian, position_observation,
    simulate,
};

fn model() -> LinearGaussian<f64, 4, 2> {
    let target = ContinuousModel::viscous(0.2, 0.8).unwrap();
    LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 9.0,
    )
    .unwrap()
}

fn present() -> Gaussian<f64, 4> {
    let a = Matrix4::new(
        2.0, 0.0, 0.0, 0.0, 0.5, 1.5, 0.0, 0.0, 0.3, 0.1, 0.8, 0.0, -0.2, 0.4, 0.1, 0.6,
    );
    Gaussian::new(Vector4::new(10.0, -5.0, 2.0, 1.0), a * a.transpose()).unwrap()
}

#[test]
fn forecast_moments_are_the_powers_of_the_transition() {
    let m = model();
    let kf = KalmanFilter::new(&m);
    let p = present();
    let f = kf.forecast(&p, 5).unwrap();
    let t = m.transition();
    let q = m.process_cov();
    let mut cov = p.cov;
    let mut tk = Matrix4::identity();
    for h in 1..=5 {
        tk = t * tk;
        cov = t * cov * t.transpose() + q;
        let g = f.marginal(h).unwrap();
        assert!((g.mean - tk * p.mean).amax() < 1e-12);
        assert!((g.cov - cov).amax() < 1e-10 * cov.amax());
    }
    assert!(f.marginal(0).is_none() && f.marginal(6).is_none());
    assert_eq!(f.means().count(), 5);
}

#[test]
fn sampled_paths_have_the_joint_moments_of_the_gauss_markov_chain() {
    // N = 40000 paths. A sample covariance entry has standard error
    // sqrt((σ_ii σ_jj + σ_ij²) / N); a sample mean sqrt(σ_ii / N). We check 5 means × 4
    // components, 5 marginal covariances × 10 entries and 10 lag covariances, 80
    // statistics, each at |z| < 4.5 (two-sided p = 6.8e-6, Bonferroni total 5.4e-4).
    let m = model();
    let kf = KalmanFilter::new(&m);
    let f = kf.forecast(&present(), 5).unwrap();
    let n = 40_000;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut paths = Vec::with_capacity(n);
    let mut buf = vec![Vector4::zeros(); 5];
    for _ in 0..n {
        f.sample_path_into(&mut rng, &mut buf).unwrap();
        paths.push(buf.clone());
    }
    let nf = n as f64;
    let means: Vec<Vector4<f64>> = (0..5)
        .map(|h| paths.iter().map(|p| p[h]).sum::<Vector4<f64>>() / nf)
        .collect();
    let cov = |a: usize, b: usize| -> Matrix4<f64> {
        paths
            .iter()
            .map(|p| (p[a] - means[a]) * (p[b] - means[b]).transpose())
            .sum::<Matrix4<f64>>()
            / (nf - 1.0)
    };
    let z = 4.5;
    for h in 0..5 {
        let g = f.marginal(h + 1).unwrap();
        for i in 0..4 {
            let se = (g.cov[(i, i)] / nf).sqrt();
            assert!(
                (means[h][i] - g.mean[i]).abs() < z * se,
                "mean h={} i={i}",
                h + 1
            );
        }
        let c = cov(h, h);
        for i in 0..4 {
            for j in i..4 {
                let se = ((g.cov[(i, i)] * g.cov[(j, j)] + g.cov[(i, j)].powi(2)) / nf).sqrt();
                assert!(
                    (c[(i, j)] - g.cov[(i, j)]).abs() < z * se,
                    "cov h={} ({i},{j})",
                    h + 1
                );
            }
        }
    }
    // Cov(x_{n+3}, x_{n+1}) = T² P_{n+1|n}: paths are a chain, not independent marginals
    // (for which it would be zero).
    let t = m.transition();
    let p1 = f.marginal(1).unwrap().cov;
    let p3 = f.marginal(3).unwrap().cov;
    let lag = t * t * p1;
    let c31 = cov(2, 0);
    for i in 0..4 {
        for j in i..4 {
            let se = ((p3[(i, i)] * p1[(j, j)] + lag[(i, j)].powi(2)) / nf).sqrt();
            assert!(
                (c31[(i, j)] - lag[(i, j)]).abs() < z * se,
                "lag cov ({i},{j})"
            );
        }
    }
    assert!(lag[(0, 0)].abs() > 20.0 * (p3[(0, 0)] * p1[(0, 0)] / nf).sqrt());
}

#[test]
fn ensemble_forecast_has_the_sample_moments_and_draws_its_paths_uniformly() {
    let paths: Vec<Vec<Vector4<f64>>> = (0..4)
        .map(|i| {
            (0..3)
                .map(|h| Vector4::new(i as f64, h as f64, (i * h) as f64, 1.0))
                .collect()
        })
        .collect();
    let f = Forecast::from_paths(7, &paths).unwrap();
    assert!(f.is_ensemble());
    assert_eq!(
        (f.present(), f.horizon(), f.ensemble_size()),
        (7, 3, Some(4))
    );
    let g = f.marginal(3).unwrap();
    assert_eq!(g.mean, Vector4::new(1.5, 2.0, 3.0, 1.0));
    // Unbiased variance of 0, 1, 2, 3 is 5/3.
    assert!((g.cov[(0, 0)] - 5.0 / 3.0).abs() < 1e-15);
    assert_eq!(g.cov[(3, 3)], 0.0);
    // Uniform choice: counts over 4000 draws against a χ²(3) at the 0.999 quantile 16.27.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut counts = [0usize; 4];
    for _ in 0..4000 {
        let p: Vec<Vector4<f64>> = f.sample(&mut rng);
        counts[p[0][0] as usize] += 1;
        assert!(paths.contains(&p));
    }
    let chi2: f64 = counts
        .iter()
        .map(|&c| (c as f64 - 1000.0).powi(2) / 1000.0)
        .sum();
    assert!(chi2 < 16.27, "{counts:?}");
}

#[test]
fn singular_process_noise_is_sampled_exactly() {
    // A discrete noise that drives only the velocities: sampled positions one step ahead
    // are then exactly T x_n in position for a degenerate x_n.
    let t = *model().transition();
    let mut q = SMatrix::<f64, 4, 4>::zeros();
    q[(2, 2)] = 1.0;
    q[(3, 3)] = 2.0;
    let m =
        LinearGaussian::from_matrices(t, q, position_observation().unwrap(), Matrix2::identity())
            .unwrap();
    let start = Gaussian::new(Vector4::new(1.0, 2.0, 3.0, 4.0), Matrix4::zeros()).unwrap();
    let f = KalmanFilter::new(&m).forecast(&start, 1).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut vs = 0.0;
    for _ in 0..2000 {
        let p: Vec<Vector4<f64>> = f.sample(&mut rng);
        let mean = t * start.mean;
        assert!((p[0][0] - mean[0]).abs() < 1e-12 && (p[0][1] - mean[1]).abs() < 1e-12);
        vs += (p[0][3] - mean[3]).powi(2);
    }
    // Var(v2) = 2; 2000 draws: relative sd sqrt(2/2000) = 3.2%, 5 sd bound.
    assert!((vs / 2000.0 - 2.0).abs() < 5.0 * 2.0 * (2.0f64 / 2000.0).sqrt());
}

#[test]
fn seeded_simulation_and_sampling_are_reproducible() {
    let m = model();
    let prior = present();
    let a = simulate(&&m, &prior, 20, &mut ChaCha8Rng::seed_from_u64(42)).unwrap();
    let b = simulate(&&m, &prior, 20, &mut ChaCha8Rng::seed_from_u64(42)).unwrap();
    assert_eq!(a, b);
    let c = simulate(&&m, &prior, 20, &mut ChaCha8Rng::seed_from_u64(43)).unwrap();
    assert_ne!(a.states, c.states);
    let kf = KalmanFilter::new(&m);
    let out = kf.filter(&prior, &a.fixes).unwrap();
    let f = kf.forecast_after(&out, 4).unwrap();
    let p1: Vec<Vector4<f64>> = f.sample(&mut ChaCha8Rng::seed_from_u64(1));
    let p2: Vec<Vector4<f64>> = f.sample(&mut ChaCha8Rng::seed_from_u64(1));
    assert_eq!(p1, p2);
    assert_eq!(f.present(), 20);
}

#[test]
fn simulated_tracks_have_the_model_statistics() {
    // The residuals y_k - C x_k of a simulated track are N(0, R): over 20000 fixes their
    // variance is within 5 standard errors (sd of a sample variance: σ² sqrt(2/N)).
    let m = model();
    let sim = simulate(&&m, &present(), 20_000, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
    let mut ss = 0.0;
    for (x, y) in sim.states.iter().zip(&sim.fixes) {
        let r = y.value() - m.observation() * x;
        ss += r[0] * r[0];
    }
    let var = ss / 20_000.0;
    assert!(
        (var - 9.0).abs() < 5.0 * 9.0 * (2.0f64 / 20_000.0).sqrt(),
        "{var}"
    );
    assert!(sim.fixes.iter().all(Fix::is_full));
}

#[test]
fn single_precision_filter_agrees_with_double() {
    let target64 = ContinuousModel::<f64, 4>::viscous(0.1, 0.5).unwrap();
    let m64 = LinearGaussian::from_continuous(
        &target64,
        1.0,
        position_observation().unwrap(),
        Matrix2::identity() * 16.0,
    )
    .unwrap();
    let target32 = ContinuousModel::<f32, 4>::viscous(0.1, 0.5).unwrap();
    let m32 = LinearGaussian::<f32, 4, 2>::from_continuous(
        &target32,
        1.0,
        position_observation().unwrap(),
        nalgebra::Matrix2::identity() * 16.0,
    )
    .unwrap();
    let prior64 =
        Gaussian::new(Vector4::new(0.0, 0.0, 1.0, 1.0), Matrix4::identity() * 10.0).unwrap();
    let prior32 = Gaussian::new(prior64.mean.cast::<f32>(), prior64.cov.cast::<f32>()).unwrap();
    let sim = simulate(&&m64, &prior64, 200, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
    let fixes32: Vec<Fix<f32, 2>> = sim
        .fixes
        .iter()
        .map(|f| Fix::full(f.value().cast::<f32>()))
        .collect();
    let a = KalmanFilter::new(&m64)
        .filter(&prior64, &sim.fixes)
        .unwrap();
    let b = KalmanFilter::new(&m32).filter(&prior32, &fixes32).unwrap();
    for (x, y) in a.filtered.iter().zip(&b.filtered) {
        let sd = x.cov[(0, 0)].sqrt();
        // f32 rounding (1e-7 relative on ~1e3 m positions) is far below 1e-2 sd.
        assert!((x.mean[0] - y.mean[0] as f64).abs() < 1e-2 * sd);
    }
    assert!((a.log_likelihood - b.log_likelihood as f64).abs() < 1e-3 * a.log_likelihood.abs());
    let s32 = KalmanFilter::new(&m32).smooth(&b).unwrap();
    assert_eq!(s32.states.len(), 201);
}

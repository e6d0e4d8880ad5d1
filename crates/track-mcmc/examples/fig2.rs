//! The paper's Fig. 2, numerically: one simulated track of the paper's target, its
//! reconstruction until the present `t_p = n` and the forecast of the next five steps,
//! by the Kalman filter / RTS smoother and by each Gibbs sampler, with the samplers'
//! differences from the exact posterior in units of its standard deviation.
//!
//! Run: `cargo run --release -p track-mcmc --example fig2`
//!
//! The exact posterior of the path is the RTS smoother's (mean, sd); the filter's
//! estimate is printed too, since it is what a KF reports on-line. For the forecast
//! the exact predictive is the Kalman forecast from `x_{n|n}`. A correct sampler's
//! differences are of the order of its Monte Carlo error, `1 / sqrt(ESS)` sd.

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Fix, Gaussian, KalmanFilter, PaperModel, simulate};
use track_mcmc::{RunSettings, StateSpace, Store, run_blocked, run_single_site};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Viscous motion (g = 0.1 1/s, q = 0.5 m²/s³), radar every 1 s with 4 m noise.
    let model = PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5)?, 1.0, 4.0)?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
    )?;
    let n = 20;
    let horizon = 5;
    let mut sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(2016))?;
    sim.fixes[7] = Fix::missing(); // one lost fix, as radars do
    let problem = StateSpace::new(model.clone(), prior, sim.fixes.clone())?;

    let kf = KalmanFilter::new(&model);
    let filtered = kf.filter(&prior, &sim.fixes)?;
    let smoothed = kf.smooth(&filtered)?;
    let forecast = kf.forecast_after(&filtered, horizon)?;

    let blocked = run_blocked(
        &problem,
        &RunSettings::default()
            .with_iterations(0, 10_000)
            .with_seed(1)
            .with_store(Store::None)
            .with_forecast(horizon),
    )?;
    let single = run_single_site(
        &problem,
        &RunSettings::default()
            .with_iterations(2000, 100_000)
            .with_thin(10)
            .with_seed(2)
            .with_store(Store::None)
            .with_forecast(horizon),
    )?;

    println!(
        "Reconstruction until t_p = {n} (px, metres); sampler columns: mean, then (mean - RTS) / sd_RTS"
    );
    println!(
        "{:>3} {:>9} {:>9} {:>9} {:>7} | {:>9} {:>7} | {:>9} {:>7}",
        "k", "truth", "KF", "RTS", "sd", "FFBS", "dz", "single", "dz"
    );
    for k in 0..=n {
        let truth = if k == 0 {
            sim.initial[0]
        } else {
            sim.states[k - 1][0]
        };
        let kf_k = if k == 0 {
            prior.mean[0]
        } else {
            filtered.filtered[k - 1].mean[0]
        };
        let s = &smoothed.states[k];
        let sd = s.cov[(0, 0)].sqrt();
        let b = blocked.mean(k).ok_or("state")?[0];
        let g = single.mean(k).ok_or("state")?[0];
        println!(
            "{k:>3} {truth:>9.2} {kf_k:>9.2} {:>9.2} {sd:>7.2} | {b:>9.2} {:>7.3} | {g:>9.2} {:>7.3}",
            s.mean[0],
            (b - s.mean[0]) / sd,
            (g - s.mean[0]) / sd
        );
    }
    println!(
        "\nForecast of the next {horizon} steps (px, metres); sampler columns: ensemble mean, (mean - KF) / sd_KF, sd / sd_KF"
    );
    println!(
        "{:>3} {:>9} {:>7} | {:>9} {:>7} {:>6} | {:>9} {:>7} {:>6}",
        "k", "KF", "sd", "FFBS", "dz", "sd/sd", "single", "dz", "sd/sd"
    );
    let (fb, fs) = (
        blocked.forecast().ok_or("forecast")?,
        single.forecast().ok_or("forecast")?,
    );
    for h in 1..=horizon {
        let g = forecast.marginal(h).ok_or("horizon")?;
        let sd = g.cov[(0, 0)].sqrt();
        let b = fb.marginal(h).ok_or("horizon")?;
        let s = fs.marginal(h).ok_or("horizon")?;
        println!(
            "{:>3} {:>9.2} {sd:>7.2} | {:>9.2} {:>7.3} {:>6.3} | {:>9.2} {:>7.3} {:>6.3}",
            n + h,
            g.mean[0],
            b.mean[0],
            (b.mean[0] - g.mean[0]) / sd,
            b.cov[(0, 0)].sqrt() / sd,
            s.mean[0],
            (s.mean[0] - g.mean[0]) / sd,
            s.cov[(0, 0)].sqrt() / sd
        );
    }
    Ok(())
}

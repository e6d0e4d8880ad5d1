//! Simulates the paper's target, tracks it with the Kalman filter and the RTS smoother,
//! forecasts it, and prints the error table.
//!
//! `cargo run --release -p track-core --example track [-- SEED]`

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ConsistencyCheck, ContinuousModel, Fix, Gaussian, KalmanFilter, LinearGaussian, nees, simulate,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seed: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(2016);
    // The paper's set-up (section V): a target with viscosity 0.1 1/s and white
    // acceleration 0.5 m²/s³, a radar fix every second with 4 m noise per axis.
    let (g, q, dt, sigma) = (0.1, 0.5, 1.0, 4.0);
    let target = ContinuousModel::viscous(g, q)?;
    let model = LinearGaussian::position_radar(&target, dt, sigma)?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 5.0, 2.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
    )?;
    let n = 60;
    let horizon = 6;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let truth = simulate(&&model, &prior, n + horizon, &mut rng)?;
    // The radar loses every 9th fix and the second coordinate of every 13th.
    let fixes: Vec<Fix<f64, 2>> = truth.fixes[..n]
        .iter()
        .enumerate()
        .map(|(k, f)| match k % 13 {
            _ if k % 9 == 4 => Fix::missing(),
            7 => Fix::partial([f.get(0), None]),
            _ => *f,
        })
        .collect();

    let kf = KalmanFilter::new(&model);
    let filtered = kf.filter(&prior, &fixes)?;
    let smoothed = kf.smooth(&filtered)?;
    let forecast = kf.forecast_after(&filtered, horizon)?;

    let pos_err = |m: &Vector4<f64>, x: &Vector4<f64>| (m - x).fixed_rows::<2>(0).norm();
    let rmse = |errs: &[f64]| (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    let raw: Vec<f64> = fixes
        .iter()
        .zip(&truth.states)
        .filter(|(f, _)| f.is_full())
        .map(|(f, x)| (f.value() - x.fixed_rows::<2>(0)).norm())
        .collect();
    let filt: Vec<f64> = filtered
        .filtered
        .iter()
        .zip(&truth.states)
        .map(|(g, x)| pos_err(&g.mean, x))
        .collect();
    let smooth: Vec<f64> = smoothed.states[1..]
        .iter()
        .zip(&truth.states)
        .map(|(g, x)| pos_err(&g.mean, x))
        .collect();
    let nees_f: Vec<f64> = filtered
        .filtered
        .iter()
        .zip(&truth.states)
        .map(|(g, x)| nees(g, x))
        .collect::<Result<_, _>>()?;
    let nees_s: Vec<f64> = smoothed.states[1..]
        .iter()
        .zip(&truth.states)
        .map(|(g, x)| nees(g, x))
        .collect::<Result<_, _>>()?;

    println!(
        "seed {seed}: {n} radar intervals of {dt} s, g = {g} 1/s, q = {q} m²/s³, radar sd {sigma} m"
    );
    println!(
        "fixes: {} full, {} partial, {} lost",
        raw.len(),
        fixes
            .iter()
            .filter(|f| !f.is_full() && !f.is_missing())
            .count(),
        fixes.iter().filter(|f| f.is_missing()).count()
    );
    println!();
    println!(
        "{:<24} {:>12} {:>12} {:>10}",
        "position error (m)", "RMSE", "max", "mean NEES"
    );
    println!(
        "{:<24} {:>12.3} {:>12.3} {:>10}",
        "raw radar fixes",
        rmse(&raw),
        raw.iter().cloned().fold(0.0, f64::max),
        "-"
    );
    println!(
        "{:<24} {:>12.3} {:>12.3} {:>10.2}",
        "Kalman filter x_k|k",
        rmse(&filt),
        filt.iter().cloned().fold(0.0, f64::max),
        nees_f.iter().sum::<f64>() / n as f64
    );
    println!(
        "{:<24} {:>12.3} {:>12.3} {:>10.2}",
        "RTS smoother x_k|n",
        rmse(&smooth),
        smooth.iter().cloned().fold(0.0, f64::max),
        nees_s.iter().sum::<f64>() / n as f64
    );
    println!("(mean NEES of a consistent estimator is 4, the state size)");
    let check = ConsistencyCheck::of_nis(&filtered, 0.95)?;
    println!(
        "mean NIS {:.2} over {} fixes, 95% interval [{:.2}, {:.2}]: {}",
        check.mean,
        check.count,
        check.lower,
        check.upper,
        if check.is_consistent() {
            "consistent"
        } else {
            "NOT consistent"
        }
    );
    println!(
        "log-likelihood ln p(y_1:n) = {:.3}",
        filtered.log_likelihood
    );
    println!();
    println!(
        "{:<8} {:>10} {:>10} {:>12} {:>10}",
        "forecast", "p1 (m)", "p2 (m)", "error (m)", "1-sigma (m)"
    );
    for h in 1..=horizon {
        let g = forecast.marginal(h).ok_or("forecast step")?;
        let x = truth.states[n + h - 1];
        let sigma1 = ((g.cov[(0, 0)] + g.cov[(1, 1)]) / 2.0).sqrt();
        println!(
            "{:<8} {:>10.2} {:>10.2} {:>12.2} {:>10.2}",
            format!("n+{h}"),
            g.mean[0],
            g.mean[1],
            pos_err(&g.mean, &x),
            sigma1
        );
    }
    Ok(())
}

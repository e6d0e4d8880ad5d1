//! Simulates the paper's target, then fits its viscosity, acceleration density and radar
//! noise by maximum likelihood from a start 2x off, and prints the estimates with their
//! 95% intervals.
//!
//! `cargo run --release -p track-core --example fit [-- SEED]`

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, FitSettings, FixTimes, Gaussian, LinearGaussian, MaximumLikelihood,
    ViscousParameters, simulate,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seed: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(2016);
    // The paper's set-up: g = 0.1 1/s, q = 0.5 m²/s³, a fix every second, 4 m noise.
    let truth = ViscousParameters {
        viscosity: 0.1,
        accel_psd: 0.5,
        meas_std: 4.0,
    };
    let model = LinearGaussian::<f64, 4, 2>::position_radar(
        &ContinuousModel::viscous(truth.viscosity, truth.accel_psd)?,
        1.0,
        truth.meas_std,
    )?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 5.0, 2.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
    )?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let fixes = simulate(&&model, &prior, 1000, &mut rng)?.fixes;

    let problem = MaximumLikelihood::<4, 2>::new(&fixes, &prior, FixTimes::Regular { dt: 1.0 })?;
    let start = ViscousParameters {
        viscosity: 0.2,
        accel_psd: 0.25,
        meas_std: 8.0,
    };
    let clock = std::time::Instant::now();
    let fit = problem.fit(&start, &FitSettings::default())?;
    let seconds = clock.elapsed().as_secs_f64();
    println!(
        "{} fixes, {} BFGS iterations, {:.1} ms; log-likelihood {:.3} (truth {:.3})",
        fixes.len(),
        fit.iterations,
        seconds * 1e3,
        fit.log_likelihood,
        problem.log_likelihood(&truth)?
    );
    println!("parameter    truth   estimate  std error  95% Wald interval");
    for (name, t, e) in [
        ("viscosity", truth.viscosity, fit.viscosity),
        ("accel_psd", truth.accel_psd, fit.accel_psd),
        ("meas_std", truth.meas_std, fit.meas_std),
    ] {
        let (lo, hi) = e.wald_interval(1.96);
        println!(
            "{name:<10} {t:>7.3} {:>10.4} {:>10.4}  [{lo:.4}, {hi:.4}]",
            e.estimate, e.std_error
        );
    }
    Ok(())
}

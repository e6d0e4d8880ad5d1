//! Tracking through gross outliers with unknown radar and process noise (issue 4).
//!
//! One simulated track of the paper's target (viscous motion g = 0.1 1/s, true
//! acceleration density q = 0.5 m²/s³, radar every second with a true 4 m noise per axis),
//! 50 fixes, fix 20 lost, and three fixes replaced by 60 m jumps. The Kalman filter and
//! the RTS smoother are told the true noise (their best case); the robust sampler is told
//! neither: it starts from a wrong nominal model (q = 2 m²/s³, 8 m radar noise), learns
//! `q` and `s²` (inverse-gamma steps), weights every fix by a latent Student-t weight and
//! learns the degrees of freedom.
//!
//! Run: `cargo run --release -p track-mcmc --example robust_tracking`

use nalgebra::{Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Fix, Gaussian, KalmanFilter, PaperModel, simulate};
use track_mcmc::{NoiseSettings, Parameter, RunSettings, StateSpace, Store, run_noise};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (g, q_true, sigma) = (0.1, 0.5, 4.0);
    let truth_model =
        PaperModel::position_radar(&ContinuousModel::viscous(g, q_true)?, 1.0, sigma)?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
    )?;
    let n = 50;
    let mut rng = ChaCha8Rng::seed_from_u64(2016);
    let sim = simulate(&&truth_model, &prior, n, &mut rng)?;
    let mut fixes = sim.fixes.clone();
    let outliers = [12usize, 27, 41];
    for (i, &k) in outliers.iter().enumerate() {
        let angle = 1.3 + 2.1 * i as f64;
        let y = fixes[k - 1].value() + Vector2::new(angle.cos(), angle.sin()) * 60.0;
        fixes[k - 1] = Fix::full(y);
    }
    fixes[19] = Fix::missing();

    // The filter and smoother with the true noise.
    let kf = KalmanFilter::new(&truth_model);
    let filtered = kf.filter(&prior, &fixes)?;
    let smoothed = kf.smooth(&filtered)?;

    // The robust sampler from a wrong nominal model.
    let (q_nominal, sigma_nominal) = (2.0, 8.0);
    let nominal =
        PaperModel::position_radar(&ContinuousModel::viscous(g, q_nominal)?, 1.0, sigma_nominal)?;
    let problem = StateSpace::new(nominal, prior, fixes.clone())?;
    let noise = NoiseSettings::default()
        .with_learned_process(q_nominal, None)
        .with_learned_student_t();
    let settings = RunSettings::default()
        .with_iterations(500, 5000)
        .with_seed(4)
        .with_store(Store::LastState)
        .with_forecast(5);
    let start = std::time::Instant::now();
    let post = run_noise(&problem, &noise, &settings)?;
    let seconds = start.elapsed().as_secs_f64();

    println!("robust sampler: 4 chains x (500 warm-up + 5000) sweeps in {seconds:.2} s, n = {n}");
    println!("parameter   truth    mean     90% interval          R-hat   ESS_bulk  ESS_tail");
    for (p, truth) in [
        (Parameter::ProcessIntensity, Some(q_true)),
        (Parameter::MeasurementVariance, Some(sigma * sigma)),
        (Parameter::DegreesOfFreedom, None),
    ] {
        let t = post.parameter(p).ok_or("the parameter was traced")?;
        let d = t.diagnostics()?;
        let (lo, hi) = t.interval(0.9)?;
        let truth = truth.map_or("   -  ".to_string(), |v| format!("{v:6.2}"));
        println!(
            "{:<10} {truth}  {:7.3}   [{lo:7.3}, {hi:7.3}]   {:6.3}  {:8.0}  {:8.0}",
            p.to_string(),
            d.mean,
            d.rhat,
            d.ess_bulk,
            d.ess_tail
        );
    }
    println!(
        "radar noise sd: truth {sigma:.1} m, learned {:.2} m (nominal given {sigma_nominal:.1} m)",
        post.parameter(Parameter::MeasurementVariance)
            .ok_or("s2 traced")?
            .mean()
            .sqrt()
    );
    let flagged = post.outliers(0.25);
    println!("injected outliers at k = {outliers:?}; flagged (mean weight < 0.25): {flagged:?}");
    for &k in &outliers {
        println!(
            "  posterior mean weight of fix {k}: {:.3}",
            post.fix_weights()[k - 1]
        );
    }

    let rmse = |est: &dyn Fn(usize) -> Vector2<f64>| -> f64 {
        let ss: f64 = (1..=n)
            .map(|k| {
                let x = sim.states[k - 1];
                (est(k) - Vector2::new(x[0], x[1])).norm_squared()
            })
            .sum();
        (ss / n as f64).sqrt()
    };
    let means = post.means();
    let kf_rmse = rmse(&|k| filtered.filtered[k - 1].mean.fixed_rows::<2>(0).into());
    let rts_rmse = rmse(&|k| smoothed.states[k].mean.fixed_rows::<2>(0).into());
    let t_rmse = rmse(&|k| means[k].fixed_rows::<2>(0).into());
    println!("position RMSE against the truth, k = 1..{n}:");
    println!("  Kalman filter (true noise)      {kf_rmse:6.2} m");
    println!("  RTS smoother  (true noise)      {rts_rmse:6.2} m");
    println!("  robust sampler (noise learned)  {t_rmse:6.2} m");
    let f = post.forecast().ok_or("forecast requested")?;
    let h5 = f.marginal(5).ok_or("horizon 5")?;
    println!(
        "forecast of x_(n+5): px {:.1} ± {:.1} m, py {:.1} ± {:.1} m (q uncertainty included)",
        h5.mean[0],
        h5.cov[(0, 0)].sqrt(),
        h5.mean[1],
        h5.cov[(1, 1)].sqrt()
    );
    Ok(())
}

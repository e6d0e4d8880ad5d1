//! ESS per second of the learned noise levels `q` and `s²` (issue 4), at n = 50 and
//! n = 1000, 4 chains of 1000 warm-up and 10 000 kept sweeps (the JAGS reference setting),
//! for the default learned-noise sampler (the collapsed move of `(ln q, ln s²)`, which
//! past its adaptation runs in carry mode without the inverse-gamma steps), the
//! inverse-gamma Gibbs steps alone, and the Student-t model with `ν` learned.
//!
//! Run: `cargo run --release -p track-mcmc --example noise_ess_per_second`
//!
//! The time is the wall time of the whole run (warm-up included, chains on rayon's pool).

use std::time::Instant;

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, PaperModel, simulate};
use track_mcmc::{NoiseSettings, Parameter, RunSettings, StateSpace, Store, run_noise};

/// JAGS 4.3.1 on the unknown-noise model at n = 50 (issue 4): ESS/s of s² and of q.
const JAGS_S2: f64 = 36.0;
const JAGS_Q: f64 = 16.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5)?, 1.0, 4.0)?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
    )?;
    let learned = NoiseSettings::default().with_learned_process(0.5, None);
    let samplers = [
        ("learned (default)", learned),
        ("learned, Gibbs only", learned.with_marginal_move(None)),
        ("student-t, nu learned", learned.with_learned_student_t()),
    ];
    println!(
        "sampler                   n   seconds  ESS(q)  R-hat(q)  ESS/s(q)  x JAGS   ESS(s2)  R-hat(s2) ESS/s(s2)  x JAGS"
    );
    for n in [50usize, 1000] {
        let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(2016))?;
        let problem = StateSpace::new(model.clone(), prior, sim.fixes)?;
        let settings = RunSettings::default()
            .with_iterations(1000, 10_000)
            .with_seed(3)
            .with_store(Store::None);
        for (name, noise) in &samplers {
            let start = Instant::now();
            let post = run_noise(&problem, noise, &settings)?;
            let seconds = start.elapsed().as_secs_f64();
            let q = post
                .parameter(Parameter::ProcessIntensity)
                .ok_or("q traced")?
                .diagnostics()?;
            let s2 = post
                .parameter(Parameter::MeasurementVariance)
                .ok_or("s2 traced")?
                .diagnostics()?;
            let (rq, rs) = (q.ess_bulk / seconds, s2.ess_bulk / seconds);
            let jags = |x: f64, j: f64| {
                if n == 50 {
                    format!("{:>7.0}x", x / j)
                } else {
                    "       -".to_string()
                }
            };
            println!(
                "{name:<22} {n:>5} {seconds:>9.3} {:>7.0} {:>9.3} {rq:>9.0} {} {:>9.0} {:>10.3} {rs:>9.0} {}",
                q.ess_bulk,
                q.rhat,
                jags(rq, JAGS_Q),
                s2.ess_bulk,
                s2.rhat,
                jags(rs, JAGS_S2),
            );
        }
    }
    Ok(())
}

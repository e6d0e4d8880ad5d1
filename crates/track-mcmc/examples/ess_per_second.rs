//! ESS per second of the position `px` at the present `t_p = n`, for each sampler, with
//! 4 chains of 1000 warm-up and 10 000 kept sweeps (the JAGS reference setting of
//! issue 3), at n = 50 and n = 1000.
//!
//! Run: `cargo run --release -p track-mcmc --example ess_per_second`
//!
//! The time is the wall time of the whole run (warm-up included, chains on rayon's pool),
//! as in the `swarm-mission sample` summary.

use std::time::Instant;

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, PaperModel, simulate};
use track_mcmc::{RunSettings, StateSpace, Store, run_blocked, run_single_site};

/// JAGS 4.3.1 on this model, measured on this kind of machine (issue 3): ESS/s of px at
/// t_p, 4 chains x 10^4 iterations.
const JAGS_ESS_PER_S: [(usize, f64); 2] = [(50, 65.0), (1000, 3.0)];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5)?, 1.0, 4.0)?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
    )?;
    println!("sampler       n      ESS_bulk   R-hat   seconds    ESS/s       x JAGS");
    for (n, jags) in JAGS_ESS_PER_S {
        let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(2016))?;
        let problem = StateSpace::new(model.clone(), prior, sim.fixes)?;
        let settings = RunSettings::default()
            .with_iterations(1000, 10_000)
            .with_seed(3)
            .with_store(Store::Components(vec![(n, 0)]));
        for name in ["blocked", "single-site"] {
            let start = Instant::now();
            let post = if name == "blocked" {
                run_blocked(&problem, &settings)?
            } else {
                run_single_site(&problem, &settings)?
            };
            let seconds = start.elapsed().as_secs_f64();
            let d = post.diagnostics(n, 0).ok_or("px at t_p was stored")??;
            let rate = d.ess_bulk / seconds;
            println!(
                "{name:<12} {n:>5} {:>11.0} {:>7.3} {seconds:>9.4} {rate:>10.0} {:>10.0}",
                d.ess_bulk,
                d.rhat,
                rate / jags
            );
        }
    }
    Ok(())
}

//! A driver for profiling the learned-g sweep on irregular intervals (issue 14) under
//! callgrind or perf: the set-up of `benches/benches/noise.rs`'s `learned_g_irregular/n`
//! and `blocked_refreshed_irregular/n` (the paper's target at intervals of 0.5 to 2 s, a
//! step model per interval), 300 sweeps past the collapsed move's adaptation, then
//! `SWEEPS` timed sweeps of the chosen sampler.
//!
//! ```text
//! cargo build --profile bench -p track-mcmc --example learned_g_profile
//! valgrind --tool=callgrind target/release/examples/learned_g_profile learned_g 50 2000
//! callgrind_annotate callgrind.out.<pid>
//! ```
//!
//! Arguments: `learned_g` | `refreshed` | `learned` (the sampler), `n` (fixes, default
//! 50), `SWEEPS` (default 2000). Prints the wall time per sweep.

use std::time::Instant;

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, IrregularModel, simulate};
use track_mcmc::{BlockedGibbs, NoiseGibbs, NoiseSettings, Sampler, StateSpace};

fn problem(n: usize) -> Result<StateSpace<4, 2>, Box<dyn std::error::Error>> {
    let times: Vec<f64> = (1..=n)
        .scan(0.0, |t, k| {
            *t += 0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0);
            Some(*t)
        })
        .collect();
    let irregular = IrregularModel::new(
        ContinuousModel::viscous(0.1, 0.5)?,
        1.0,
        track_core::position_observation()?,
        nalgebra::Matrix2::identity() * 16.0,
    )?;
    let steps = irregular.models_for_times(0.0, &times)?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
    )?;
    let sim = simulate(
        &steps.as_slice(),
        &prior,
        n,
        &mut ChaCha8Rng::seed_from_u64(n as u64),
    )?;
    Ok(StateSpace::with_step_models(
        steps,
        irregular.nominal().clone(),
        prior,
        sim.fixes,
    )?)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let which = args.next().unwrap_or_else(|| "learned_g".into());
    let n: usize = args.next().map_or(Ok(50), |a| a.parse())?;
    let sweeps: usize = args.next().map_or(Ok(2000), |a| a.parse())?;
    let p = problem(n)?;
    let learned = NoiseSettings::default().with_learned_process(0.5, None);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let t0;
    match which.as_str() {
        "refreshed" => {
            let mut s = BlockedGibbs::new(p)?;
            for _ in 0..300 {
                s.step(&mut rng)?;
            }
            t0 = Instant::now();
            for _ in 0..sweeps {
                s.refresh()?;
                s.step(&mut rng)?;
                std::hint::black_box(s.path());
            }
        }
        name => {
            let settings = match name {
                "learned" => learned,
                "learned_g" => learned.with_learned_viscosity(0.1, None),
                other => return Err(format!("unknown sampler {other}").into()),
            };
            let mut s = NoiseGibbs::new(p, &settings)?;
            for _ in 0..300 {
                s.step(&mut rng)?;
            }
            t0 = Instant::now();
            for _ in 0..sweeps {
                s.step(&mut rng)?;
                std::hint::black_box(s.path());
            }
        }
    }
    println!(
        "{which} n = {n}: {:.2} µs per sweep",
        t0.elapsed().as_secs_f64() / sweeps as f64 * 1e6
    );
    Ok(())
}

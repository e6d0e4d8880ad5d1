//! The cost of one sweep of each noise-learning sampler relative to the plain blocked
//! sweep (forward filter + backward factors + draw), measured *interleaved*: each round
//! times every sampler for a short burst in turn, and the medians over rounds are
//! compared. On a shared machine whose load changes over a minute this gives stable
//! ratios where criterion's one-group-after-the-other runs (`cargo bench -p benches
//! --bench noise`) do not. Same samplers and set-up as that bench.
//!
//! Run: `cargo run --release -p track-mcmc --example noise_sweep_ratios [ROUNDS]`
//! (default 15 rounds, about 30 s).

use std::time::Instant;

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, PaperModel, simulate};
use track_mcmc::{BlockedGibbs, NoiseGibbs, NoiseSettings, Result, Sampler, StateSpace};

/// A sampler of the comparison.
enum Timed {
    /// The blocked sampler, with (`true`) or without its factors refreshed every sweep.
    Blocked(Box<BlockedGibbs<4, 2>>, bool),
    /// A noise-learning sampler.
    Noise(Box<NoiseGibbs<4, 2>>),
}

impl Timed {
    fn sweep(&mut self, rng: &mut ChaCha8Rng) -> Result<()> {
        match self {
            Self::Blocked(b, refresh) => {
                if *refresh {
                    b.refresh()?;
                }
                b.step(rng)
            }
            Self::Noise(s) => s.step(rng),
        }
    }
}

const NAMES: [&str; 8] = [
    "blocked_cached",
    "blocked_refreshed",
    "learned_gibbs",
    "learned",
    "student_t_fixed_nu_gibbs",
    "student_t_gibbs",
    "student_t",
    "learned_g",
];

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let rounds: usize = match std::env::args().nth(1) {
        Some(r) => r.parse()?,
        None => 15,
    };
    let model = PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5)?, 1.0, 4.0)?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
    )?;
    let learned = NoiseSettings::default().with_learned_process(0.5, None);
    let t = learned.with_learned_student_t();
    let noise = [
        learned.with_marginal_move(None),
        learned,
        learned.with_student_t(4.0).with_marginal_move(None),
        t.with_marginal_move(None),
        t,
        learned.with_learned_viscosity(0.1, None),
    ];
    println!("median µs per sweep over {rounds} interleaved rounds (ratio to blocked_refreshed)");
    for n in [50usize, 200, 1000] {
        let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(n as u64))?;
        let problem = StateSpace::new(model.clone(), prior, sim.fixes)?;
        let mut samplers = vec![
            Timed::Blocked(Box::new(BlockedGibbs::new(problem.clone())?), false),
            Timed::Blocked(Box::new(BlockedGibbs::new(problem.clone())?), true),
        ];
        for s in &noise {
            samplers.push(Timed::Noise(Box::new(NoiseGibbs::new(problem.clone(), s)?)));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // Past the collapsed move's adaptation, as in the bench.
        for s in &mut samplers {
            for _ in 0..300 {
                s.sweep(&mut rng)?;
            }
        }
        let reps = (20_000 / n).max(1);
        let mut times = vec![Vec::with_capacity(rounds); samplers.len()];
        for _ in 0..rounds {
            for (s, t) in samplers.iter_mut().zip(&mut times) {
                let start = Instant::now();
                for _ in 0..reps {
                    s.sweep(&mut rng)?;
                }
                t.push(start.elapsed().as_secs_f64() * 1e6 / reps as f64);
            }
        }
        let medians: Vec<f64> = times
            .iter_mut()
            .map(|t| {
                t.sort_by(f64::total_cmp);
                t[t.len() / 2]
            })
            .collect();
        println!("n = {n}");
        for (name, m) in NAMES.iter().zip(&medians) {
            println!("  {name:<26} {m:>9.1} µs  {:>5.2}x", m / medians[1]);
        }
    }
    Ok(())
}

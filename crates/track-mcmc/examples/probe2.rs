use std::time::Instant;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
fn main() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let chains: Vec<Vec<f64>> = (0..4).map(|_| (0..4000).map(|_| StandardNormal.sample(&mut rng)).collect()).collect();
    let t = Instant::now();
    for _ in 0..10 { track_mcmc::Diagnostics::of(&chains).unwrap(); }
    println!("of: {:?}", t.elapsed() / 10);
    let t = Instant::now();
    for _ in 0..10 { track_mcmc::diagnostics::ess_mean(&chains).unwrap(); }
    println!("ess_mean: {:?}", t.elapsed() / 10);
    let t = Instant::now();
    for _ in 0..10 { track_mcmc::diagnostics::ess_bulk(&chains).unwrap(); }
    println!("ess_bulk: {:?}", t.elapsed() / 10);
}

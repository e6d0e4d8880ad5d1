use nalgebra::{Matrix2, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;
use track_core::*;
use track_mcmc::*;
fn main() {
    let target = ContinuousModel::viscous(0.1, 0.5).unwrap();
    let model = LinearGaussian::from_continuous(&target, 1.0, position_observation().unwrap(), Matrix2::identity() * 16.0).unwrap();
    let prior = Gaussian::new(Vector4::new(0.0, 0.0, 2.0, 1.0), Matrix4::from_diagonal(&Vector4::new(25.0,25.0,4.0,4.0))).unwrap();
    for n in [8usize, 30, 50] {
        let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let p = StateSpace::new(model.clone(), prior, sim.fixes).unwrap();
        let s = RunSettings::default().with_iterations(1000, 10000).with_store(Store::Components(vec![(0,2),(n,0),(n/2,0)]));
        for ss in [false, true] {
            let t = Instant::now();
            let post = if ss { run_single_site(&p, &s).unwrap() } else { run_blocked(&p, &s).unwrap() };
            let el = t.elapsed().as_secs_f64();
            for tr in post.traces() { let d = tr.diagnostics().unwrap(); println!("n={n} ss={ss} k={} c={} ess={:.0} rhat={:.3} t={el:.3}", tr.k, tr.component, d.ess_bulk, d.rhat); }
        }
    }
}

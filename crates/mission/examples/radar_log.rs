//! Writes a seeded simulated radar log and its model file, the inputs of `swarm-mission
//! sample` at any size (the scaling measurements of `docs/benchmarks/mission.md`):
//!
//! `cargo run --release -p mission --example radar_log -- N SEED DIR`
//!
//! writes `DIR/m.toml` (the paper's target: viscosity 0.1 1/s, white acceleration
//! 0.5 m²/s³, a fix every second with 4 m noise per axis) and `DIR/y.csv` (`k,y1,y2`,
//! `k = 1..N`), simulated by `track_core::simulate` from `ChaCha8Rng::seed_from_u64(SEED)`.

use std::fmt::Write as _;
use std::path::PathBuf;

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, LinearGaussian, simulate};

const MODEL: &str = "\
[target]
dt = 1.0
viscosity = 0.1
accel_psd = 0.5
meas_std = 4.0
prior_mean = [0.0, 0.0, 2.0, 1.0]
prior_cov = [
  [10.0, 0.0, 0.0, 0.0],
  [0.0, 10.0, 0.0, 0.0],
  [0.0, 0.0, 1.0, 0.0],
  [0.0, 0.0, 0.0, 1.0],
]
";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args
        .next()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(10_000);
    let seed: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(2016);
    let dir = PathBuf::from(args.next().unwrap_or_else(|| "radar-log".into()));
    let model = LinearGaussian::<f64, 4, 2>::position_radar(
        &ContinuousModel::viscous(0.1, 0.5)?,
        1.0,
        4.0,
    )?;
    let prior = Gaussian::new(
        Vector4::new(0.0, 0.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(10.0, 10.0, 1.0, 1.0)),
    )?;
    let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(seed))?;
    let mut csv = String::with_capacity(48 * n + 16);
    csv.push_str("k,y1,y2\n");
    for (i, f) in sim.fixes.iter().enumerate() {
        let y = f.value();
        writeln!(csv, "{},{},{}", i + 1, y[0], y[1])?;
    }
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join("m.toml"), MODEL)?;
    std::fs::write(dir.join("y.csv"), csv)?;
    println!("wrote {n} fixes (seed {seed}) to {}", dir.display());
    Ok(())
}

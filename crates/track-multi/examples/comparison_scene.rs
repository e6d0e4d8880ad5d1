//! The scene of the Stone Soup comparison (`docs/benchmarks/track-multi.md`): 10 targets
//! over 2 km x 2 km, p_detect 0.9, 20 false alarms per scan on average, 100 scans; writes
//! the detections and the truth, then times this crate's GNN and JPDA trackers on them
//! (median of 5 runs) and scores them by mean GOSPA (c = 30 m, p = 2, alpha = 2).
//!
//! `cargo run --release -p track-multi --example comparison_scene -- DIR [SEED [M N [K]]]`
//! (default DIR: `docs/benchmarks/track-multi`, SEED 19, confirmation `M` hits in the
//! first `N` scans 3 of 4, a tentative track deleted after `K` misses in a row: none); then
//! `python3 docs/benchmarks/track-multi/stonesoup_compare.py DIR`. Both sides also write
//! their per-scan GOSPA with its parts (`DIR/gospa_trackmulti.csv`,
//! `DIR/gospa_stonesoup.csv`: `method,k,distance,localisation,missed,false`, the parts
//! as `Σ d^p` and `c^p / 2` times the counts), for the paired comparison over seeds.

use std::fmt::Write as _;
use std::time::Instant;

use nalgebra::{Matrix4, SVector, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, LinearGaussian};
use track_multi::{
    Area, DetectionSettings, JpdaSettings, Method, MetricSettings, TargetSpec, TrackRules, Tracker,
    gospa, simulate_scene,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "docs/benchmarks/track-multi".to_string());
    let seed: u64 = match std::env::args().nth(2) {
        Some(s) => s.parse()?,
        None => 19,
    };
    let confirm: [usize; 2] = match (std::env::args().nth(3), std::env::args().nth(4)) {
        (Some(m), Some(n)) => [m.parse()?, n.parse()?],
        _ => [3, 4],
    };
    let tentative_delete_after: Option<usize> =
        std::env::args().nth(5).map(|k| k.parse()).transpose()?;
    std::fs::create_dir_all(&dir)?;
    // Viscous motion g = 0.1 1/s, q = 0.5 m²/s³, radar every 1 s with 5 m noise.
    let motion = ContinuousModel::<f64, 4>::viscous(0.1, 0.5)?;
    let model = LinearGaussian::position_radar(&motion, 1.0, 5.0)?;
    let area = Area::new([0.0, 0.0], [2000.0, 2000.0])?;
    let settings = DetectionSettings {
        p_detect: 0.9,
        clutter_density: 5e-6, // 20 false alarms per scan on 4e6 m²
        gate_probability: 0.99,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let targets = (0..10)
        .map(|_| {
            let m = Vector4::new(
                rng.random_range(200.0..1800.0),
                rng.random_range(200.0..1800.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            Gaussian::new(m, Matrix4::identity()).map(TargetSpec::always)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let n = 100;
    let scene = simulate_scene(&model, &targets, n, &settings, &area, &mut rng)?;

    let mut det = String::from("k,y1,y2\n");
    for s in scene.scans.as_slice() {
        if s.detections.is_empty() {
            writeln!(det, "{},,", s.k)?;
        }
        for z in &s.detections {
            writeln!(det, "{},{},{}", s.k, z[0], z[1])?;
        }
    }
    std::fs::write(format!("{dir}/detections.csv"), det)?;
    let mut truth = String::from("k,target,p1,p2\n");
    for (k, t) in scene.truth.iter().enumerate() {
        for (i, x) in t.iter().enumerate() {
            if let Some(x) = x {
                writeln!(truth, "{},{},{},{}", k + 1, i, x[0], x[1])?;
            }
        }
    }
    std::fs::write(format!("{dir}/truth.csv"), truth)?;
    std::fs::write(
        format!("{dir}/M.toml"),
        format!(
            "[target]\ndt = 1.0\nviscosity = 0.1\naccel_psd = 0.5\nmeas_std = 5.0\n\
         prior_mean = [0.0, 0.0, 0.0, 0.0]\n\
         prior_cov = [[1e6, 0, 0, 0], [0, 1e6, 0, 0], [0, 0, 4.0, 0], [0, 0, 0, 4.0]]\n\n\
         [detections]\np_detect = 0.9\nclutter_density = 5e-6\ngate_probability = 0.99\n\n\
         [area]\nmin = [0.0, 0.0]\nmax = [2000.0, 2000.0]\n\n\
         [tracks]\nconfirm = [{}, {}]\ndelete_after = 4\n{}",
            confirm[0],
            confirm[1],
            tentative_delete_after
                .map(|k| format!("tentative_delete_after = {k}\n"))
                .unwrap_or_default()
        ),
    )?;

    let prior = Gaussian::new(
        Vector4::zeros(),
        Matrix4::from_diagonal(&Vector4::new(1e6, 1e6, 4.0, 4.0)),
    )?;
    let rules = TrackRules {
        confirm,
        delete_after: 4,
        tentative_delete_after,
    };
    let metric = MetricSettings {
        cutoff: 30.0,
        order: 2.0,
    };
    let mut per_scan = String::from("method,k,distance,localisation,missed,false\n");
    for (name, method) in [
        ("gnn", Method::Gnn),
        ("jpda", Method::Jpda(JpdaSettings::default())),
    ] {
        let mut times = Vec::new();
        let mut estimates = Vec::new();
        for _ in 0..5 {
            let clock = Instant::now();
            let mut tracker = Tracker::new(&model, &prior, settings, rules, method)?;
            estimates = tracker.run(&scene.scans)?;
            times.push(clock.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let mut mean_gospa = 0.0;
        for (k, t) in scene.truth.iter().enumerate() {
            let xs: Vec<SVector<f64, 2>> = t
                .iter()
                .flatten()
                .map(|x| x.fixed_rows::<2>(0).into_owned())
                .collect();
            let ys: Vec<SVector<f64, 2>> = estimates
                .iter()
                .filter(|e| e.k == k + 1)
                .map(|e| e.state.mean.fixed_rows::<2>(0).into_owned())
                .collect();
            let g = gospa(&xs, &ys, &metric)?;
            mean_gospa += g.distance / n as f64;
            writeln!(
                per_scan,
                "{name},{},{},{},{},{}",
                k + 1,
                g.distance,
                g.localisation,
                g.missed,
                g.false_tracks
            )?;
        }
        println!(
            "track-multi {name}: {n} scans in {:.3} ms (median of 5), {:.2} µs per scan; mean GOSPA {mean_gospa:.3} m",
            times[2] * 1e3,
            times[2] * 1e6 / n as f64
        );
    }
    std::fs::write(format!("{dir}/gospa_trackmulti.csv"), per_scan)?;
    Ok(())
}

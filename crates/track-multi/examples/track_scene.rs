//! Three targets in clutter: simulate a scene, track it with GNN and with JPDA, and score
//! both against the truth (GOSPA with its parts, id switches).
//!
//! `cargo run -p track-multi --example track_scene`

use nalgebra::{Matrix4, SVector, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, LinearGaussian};
use track_multi::{
    Area, DetectionSettings, JpdaSettings, Method, MetricSettings, TargetSpec, TrackRules, Tracker,
    gospa, id_switches, simulate_scene,
};

fn main() -> Result<(), track_multi::Error> {
    // Viscous motion (g = 0.1 1/s, q = 0.5 m²/s³), radar every second with 5 m noise.
    let motion = ContinuousModel::<f64, 4>::viscous(0.1, 0.5)?;
    let model = LinearGaussian::position_radar(&motion, 1.0, 5.0)?;
    let area = Area::new([0.0, 0.0], [2000.0, 2000.0])?;
    // 90% detection, 40 false alarms per scan on average, a 99% gate.
    let settings = DetectionSettings {
        p_detect: 0.9,
        clutter_density: 1e-5,
        gate_probability: 0.99,
    };
    let targets = [
        (200.0, 200.0, 3.0, 1.0),
        (1000.0, 1000.0, -1.0, 2.0),
        (1800.0, 300.0, -2.0, 0.5),
    ]
    .into_iter()
    .map(|(x, y, u, v)| {
        Gaussian::new(Vector4::new(x, y, u, v), Matrix4::identity()).map(TargetSpec::always)
    })
    .collect::<Result<Vec<_>, _>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(2016);
    let n = 100;
    let scene = simulate_scene(&model, &targets, n, &settings, &area, &mut rng)?;
    let clutter: usize = scene
        .scans
        .as_slice()
        .iter()
        .map(|s| s.detections.len())
        .sum();
    println!("{n} scans, {clutter} detections in all (targets and false alarms)");

    // The velocity prior of a new track: 0 ± 2 m/s per axis (the position block is unused).
    let prior = Gaussian::new(
        Vector4::zeros(),
        Matrix4::from_diagonal(&Vector4::new(1e6, 1e6, 4.0, 4.0)),
    )?;
    let rules = TrackRules {
        confirm: [3, 4],
        delete_after: 4,
        tentative_delete_after: None,
    };
    let metric = MetricSettings {
        cutoff: 30.0,
        order: 2.0,
    };
    for (name, method) in [
        ("GNN", Method::Gnn),
        ("JPDA", Method::Jpda(JpdaSettings::default())),
    ] {
        let mut tracker = Tracker::new(&model, &prior, settings, rules, method)?;
        let estimates = tracker.run(&scene.scans)?;
        let mut per_scan: Vec<Vec<(u64, SVector<f64, 2>)>> = vec![Vec::new(); n];
        for e in &estimates {
            per_scan[e.k - 1].push((e.id, e.state.mean.fixed_rows::<2>(0).into_owned()));
        }
        let truth: Vec<Vec<Option<SVector<f64, 2>>>> = scene
            .truth
            .iter()
            .map(|t| {
                t.iter()
                    .map(|x| x.map(|x| x.fixed_rows::<2>(0).into_owned()))
                    .collect()
            })
            .collect();
        let (mut total, mut loc, mut missed, mut false_tracks) = (0.0, 0.0, 0.0, 0.0);
        for (t, e) in truth.iter().zip(&per_scan) {
            let xs: Vec<_> = t.iter().flatten().copied().collect();
            let ys: Vec<_> = e.iter().map(|p| p.1).collect();
            let g = gospa(&xs, &ys, &metric)?;
            total += g.distance / n as f64;
            loc += g.localisation / n as f64;
            missed += g.missed / n as f64;
            false_tracks += g.false_tracks / n as f64;
        }
        let switches = id_switches(&truth, &per_scan, &metric)?;
        println!(
            "{name:>4}: mean GOSPA {total:.4} m (per scan, mean parts in m²: localisation \
             {loc:.1}, missed {missed:.1}, false {false_tracks:.1}), id switches {switches}"
        );
    }
    Ok(())
}

//! The drone-sensor campaign of `docs/drone-sensors.md` (issue 16): with a poor radar
//! (15 m) and three drones with good sensors (`docs/drone-sensors.toml`), the tracking
//! RMSE of the fused track under the information utility, against the closest-drone
//! utility (its fixes fused too) and against radar-only tracking (no drone fixes, the
//! drones flying the closest-drone plans), over the same seeds: mission `i` of each is
//! the mission with seed `seed + i`, the same target track and radar fixes. The
//! differences are paired per seed; their standard errors are `sd / sqrt(runs)` of the
//! per-seed differences.
//!
//! `cargo run --profile test -p mission --example drone_sensors_campaign [RUNS] [SEED]
//! [SCENARIO]` (default 200 runs from the scenario's seed, `docs/drone-sensors.toml`);
//! `SCENARIO` another scenario file (`docs/drone-sensors-spread.toml`, say), `SEED` the
//! first seed (settings are chosen on seeds apart from those reported).

use mission::{MonteCarlo, Scenario, UtilityKind, monte_carlo};

const SCENARIO: &str = include_str!("../../../docs/drone-sensors.toml");

fn paired(a: &MonteCarlo, b: &MonteCarlo) -> (f64, f64) {
    let d: Vec<f64> = a
        .runs
        .iter()
        .zip(&b.runs)
        .map(|(x, y)| x.rmse - y.rmse)
        .collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let runs: usize = std::env::args().nth(1).map_or(Ok(200), |s| s.parse())?;
    let seed: Option<u64> = std::env::args().nth(2).map(|s| s.parse()).transpose()?;
    let mut info = match std::env::args().nth(3) {
        None => Scenario::from_toml("docs/drone-sensors.toml", SCENARIO)?,
        Some(path) => Scenario::from_toml(&path, &std::fs::read_to_string(&path)?)?,
    };
    if let Some(s) = seed {
        info.seed = s;
    }
    println!("{}", info.name);
    let mut closest = info.clone();
    closest.utility.kind = UtilityKind::Closest;
    let mut radar = closest.clone();
    for d in &mut radar.drones {
        d.sensor = None;
    }
    let start = std::time::Instant::now();
    let mc_info = monte_carlo(&info, runs, &|| {})?;
    let mc_closest = monte_carlo(&closest, runs, &|| {})?;
    let mc_radar = monte_carlo(&radar, runs, &|| {})?;
    println!(
        "{runs} missions per variant, seeds {}..{} ({:.0} s)",
        info.seed,
        info.seed + runs as u64 - 1,
        start.elapsed().as_secs_f64()
    );
    println!(
        "variant | tracking RMSE (m), mean ± SE | mean NEES | first rendezvous (s) | rendezvous fraction"
    );
    for (name, mc) in [
        ("information utility, fused", &mc_info),
        ("closest-drone utility, fused", &mc_closest),
        ("radar only (closest-drone paths)", &mc_radar),
    ] {
        let r = mc.spread(|m| Some(m.rmse));
        let e = mc.spread(|m| Some(m.nees));
        let t = mc.spread(|m| m.first_rendezvous);
        println!(
            "{name} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.1} | {:.2}",
            r.mean,
            r.std_error(),
            e.mean,
            e.std_error(),
            t.mean,
            mc.rendezvous_fraction()
        );
    }
    for (name, other) in [
        ("closest-drone utility", &mc_closest),
        ("radar only", &mc_radar),
    ] {
        let (d, se) = paired(&mc_info, other);
        let base = other.spread(|m| Some(m.rmse)).mean;
        println!(
            "information - {name}: {d:+.4} m (paired SE {se:.4}), {:+.2}% of {base:.3} m",
            100.0 * d / base
        );
    }
    Ok(())
}

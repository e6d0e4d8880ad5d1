//! A closed-loop mission of the embedded paper-like scenario with a chosen seed, printed
//! interval by interval: `cargo run --release -p mission --example closed_loop -- 7`.

use mission::{Scenario, run_mission};

fn main() -> Result<(), mission::Error> {
    let seed = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2016);
    let scn = Scenario::paper()?.with_seed(seed);
    let run = run_mission(&scn)?;
    println!("{} (seed {seed})", scn.name);
    println!("  k   utility  expected  closest (m)  target error (m)  fix");
    for s in &run.steps {
        let err = ((s.estimate.mean[0] - s.target[0]).powi(2)
            + (s.estimate.mean[1] - s.target[1]).powi(2))
        .sqrt();
        println!(
            "{:>3} {:>9.3} {:>9.3} {:>12.1} {:>17.2}  {}",
            s.k,
            s.utility,
            s.expected,
            s.min_distance,
            err,
            if s.fix_lost { "lost" } else { "ok" }
        );
    }
    let m = run.metrics;
    println!(
        "RMSE {:.2} m, mean NEES {:.2}, first rendezvous {:?} s, mission utility {:.3}",
        m.rmse, m.nees, m.first_rendezvous, m.utility
    );
    Ok(())
}

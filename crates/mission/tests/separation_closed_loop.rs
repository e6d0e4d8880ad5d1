//! Issue 15, the closed loop with a separation: the drone-sensor scenario of
//! `docs/drone-sensors.toml` (three drones drawn to the target by their sensors, so the
//! separation binds at the rendezvous) with `[airspace] separation` 25 m and 10 m.
//!
//! Before 2026-12-18 these missions stopped with `NoSeparatedPlan` at a re-plan (6 of
//! 100 seeds at 25 m, 26 of 100 at 10 m): execution noise left two drones just outside
//! the separation on a converging course, every pair at least the separation apart was
//! held to it, and the seed's last resorts (pushing apart only the pairs already inside
//! the separation, then coasting) kept the drones' momentum. Now the seed's very last
//! resort also pushes apart every pair that momentum brings too close
//! (`escape_widened` in `planner::separation`), and a re-plan that still finds no plan
//! plans again with the pairs the reference escape cannot keep the separation apart
//! relaxed (`planner::Problem::with_converging_pairs_relaxed`; without it only seed 33 at
//! 10 m still stops; its oracle test is in `crates/planner/tests/separation.rs`). Here:
//! 13 of the seeds that stopped (at intervals 0 to 4, seed 33 among them) complete, and
//! the drones' true positions at the sample instants stay near the separation: no pair
//! closer than `s - 3` m (the execution noise of these drones, `accel_psd` 0.05 and
//! fixes of 1.5 m, moves a drone 1-2 m from its plan over an interval; the least true
//! distance over the seeds below is 23.4 m at 25 m and 8.8 m at 10 m). Negative control:
//! the same missions without a separation bring two drones much closer (0.1-0.8 m; under
//! 3 m asserted on every seed), so the distance check discriminates.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use mission::{Scenario, run_mission};
use nalgebra::Vector4;

const SCENARIO: &str = include_str!("../../../docs/drone-sensors.toml");

fn scenario(separation: Option<f64>, seed: u64) -> Scenario {
    let text = match separation {
        Some(s) => format!("{SCENARIO}\n[airspace]\nseparation = {s:?}\n"),
        None => SCENARIO.to_string(),
    };
    let mut scn = Scenario::from_toml("drone-sensors.toml", &text).unwrap();
    scn.seed = seed;
    scn
}

/// The least distance of any two drones' true positions over the mission's intervals.
fn least_true_distance(scn: &Scenario) -> f64 {
    let run = run_mission(scn).unwrap_or_else(|e| panic!("seed {}: {e}", scn.seed));
    let pos = |x: &Vector4<f64>| nalgebra::Vector2::new(x[0], x[1]);
    let mut least = f64::INFINITY;
    for step in std::iter::once(&run.drone_starts).chain(run.steps.iter().map(|s| &s.drones)) {
        for i in 0..step.len() {
            for j in i + 1..step.len() {
                least = least.min((pos(&step[i]) - pos(&step[j])).norm());
            }
        }
    }
    least
}

#[test]
fn separated_missions_that_stopped_at_a_replan_complete_and_keep_near_the_separation() {
    // (separation, seeds that stopped with NoSeparatedPlan before, at intervals 0-4).
    for (s, seeds) in [
        (25.0, vec![37, 46, 53, 74, 76, 94]),
        (10.0, vec![2, 4, 5, 14, 27, 33, 40]),
    ] {
        for seed in seeds {
            let least = least_true_distance(&scenario(Some(s), seed));
            eprintln!("separation {s} m, seed {seed}: least true distance {least:.2} m");
            assert!(least >= s - 3.0, "separation {s}, seed {seed}: {least} m");
            // Negative control: without the separation the drones close in.
            let free = least_true_distance(&scenario(None, seed));
            assert!(free < 3.0, "seed {seed}: {free} m without a separation");
        }
    }
}

/// All 200 missions of the campaign (seeds 1-100 at 25 m and at 10 m) complete: before
/// 2026-12-18, 6 and 26 of them stopped. About a minute in the test profile:
/// `cargo test -p mission --test separation_closed_loop -- --ignored`.
#[test]
#[ignore = "200 missions, about a minute"]
fn every_seed_of_the_campaign_completes() {
    let mut least = [f64::INFINITY; 2];
    for (n, s) in [25.0, 10.0].into_iter().enumerate() {
        for seed in 1..=100 {
            least[n] = least[n].min(least_true_distance(&scenario(Some(s), seed)));
        }
    }
    eprintln!(
        "least true distance: {:.2} m at 25 m, {:.2} m at 10 m",
        least[0], least[1]
    );
    // The default test's `s - 3` m (measured 22.17 m and 7.99 m).
    assert!(
        least[0] >= 25.0 - 3.0 && least[1] >= 10.0 - 3.0,
        "{least:?}"
    );
}

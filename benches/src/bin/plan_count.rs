//! Issues 15 and 18: a driver for counting the instructions of one whole plan (or its
//! seed) under `valgrind --tool=callgrind`, which a loaded machine does not disturb (the
//! criterion figures of `benches/planner.rs` on this shared machine move by +-30% within
//! a run):
//!
//! ```text
//! cargo build -p benches --bin plan_count --profile bench-lto
//! valgrind --tool=callgrind --callgrind-out-file=/dev/null \
//!     target/bench-lto/plan_count <side> <repetitions>
//! ```
//!
//! Instructions per plan of a side = (count at 3 repetitions - count at 1) / 2, so the
//! set-up cancels. The problems are those of `benches/planner.rs`
//! ([`benches::planner_setup`]): 3 drones x 6 steps, 1000 scenarios, one thread. Sides:
//! `{still,wind}_{plan,seed}` (issue 18: in wind at most 1.2x still air),
//! `{zones,separated,both}_plan` (issue 15: two zones and a 10 m separation together
//! at most 1.5x `still_plan`); `info_plan` and `closest16_plan` (issue 16: the
//! information-utility plan of `benches/sensors.rs`, [`benches::sensors_setup`], 200
//! scenarios, against the closest-drone plan of the same problem).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use benches::planner_setup::{drone, forecast, starts, tiers, two_zones, wind_drift};
use planner::{EvaluationSettings, HeuristicSeed, Planner, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let side = args.get(1).map(String::as_str).unwrap_or("still_plan");
    let repetitions: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    if side == "info_plan" || side == "closest16_plan" {
        sensors_side(side, repetitions, &pool);
        return;
    }
    let (u, models, t) = (tiers(), [drone()], 6);
    let (f, s) = (forecast(t), starts(3));
    let (drift, zones) = (wind_drift(), two_zones());
    let still = Problem::new(&models, &s, &f, t, &u)
        .and_then(|p| {
            p.with_evaluation(EvaluationSettings {
                scenarios: 1000,
                drone_noise: true,
            })
        })
        .expect("the still-air problem");
    let problem = match side.split('_').next().unwrap_or("") {
        "still" => still,
        "wind" => still.with_wind(&drift),
        "zones" => still.with_no_fly(&zones).expect("zones"),
        "separated" => still.with_separation(10.0).expect("separation"),
        "both" => still
            .with_no_fly(&zones)
            .and_then(|p| p.with_separation(10.0))
            .expect("zones and separation"),
        other => panic!("unknown side {other}: still|wind|zones|separated|both _plan|_seed"),
    };
    let planner = SeedAndClimb::default();
    let seed = HeuristicSeed {
        settings: planner.seed,
    };
    let (mut total, mut evaluations) = (0.0, 0);
    for _ in 0..repetitions {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let plan = pool.install(|| {
            if side.ends_with("_seed") {
                seed.plan(&problem, &mut rng)
            } else {
                planner.plan(&problem, &mut rng)
            }
        });
        let plan = black_box(plan.expect("a plan"));
        total += plan.expected().mean;
        evaluations += plan.stats().evaluations;
    }
    // The climb's work differs between problems (it stops on its own criteria), so the
    // evaluations per plan are printed beside the count.
    println!(
        "{side} x {repetitions}: mean expected utility {}, evaluations per plan {}",
        total / repetitions as f64,
        evaluations / repetitions
    );
}

/// The issue-16 sides: the information plan and the closest-drone plan of one problem.
fn sensors_side(side: &str, repetitions: usize, pool: &rayon::ThreadPool) {
    use benches::sensors_setup as ss;
    let (f, starts, models) = (ss::forecast(), ss::starts(), [ss::drone()]);
    let (info, closest) = (ss::information(), ss::closest());
    let problem_info = Problem::new(&models, &starts, &f, ss::HORIZON, &info)
        .and_then(|p| p.with_evaluation(ss::evaluation()))
        .expect("the information problem");
    let problem_closest = Problem::new(&models, &starts, &f, ss::HORIZON, &closest)
        .and_then(|p| p.with_evaluation(ss::evaluation()))
        .expect("the closest-drone problem");
    let (mut total, mut evaluations) = (0.0, 0);
    for _ in 0..repetitions {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let plan = pool.install(|| {
            if side == "info_plan" {
                SeedAndClimb::default().plan(&problem_info, &mut rng)
            } else {
                SeedAndClimb::default().plan(&problem_closest, &mut rng)
            }
        });
        let plan = black_box(plan.expect("a plan"));
        total += plan.expected().mean;
        evaluations += plan.stats().evaluations;
    }
    println!(
        "{side} x {repetitions}: mean expected utility {}, evaluations per plan {}",
        total / repetitions as f64,
        evaluations / repetitions
    );
}

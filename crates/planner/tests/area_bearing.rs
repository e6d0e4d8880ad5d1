//! The planner with the area utility's area-by-bearing option (issue 15): on fresh
//! scenarios its plans spread the drones wider in bearing around the target than the
//! plans for the paper's band count.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::f64::consts::TAU;

use common::{drone, evaluation, forecast};
use nalgebra::{Matrix4, Vector2, Vector4};
use planner::{Plan, Planner, PlanningScenarios, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::Gaussian;
use utility::{AreaSettings, AreaSurveillance, Kernel};

/// The circular difference of two bearings, in `[0, π]`.
fn circular(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

/// The measured spread: the largest bearing difference (radians) between two drones
/// beyond the close disc (`> 25 m`) as seen from the target, averaged over `scenarios`'
/// target positions and the steps `1..T` (0 where fewer than two drones are beyond).
fn spread(plan: &Plan<2>, scenarios: &PlanningScenarios<2>) -> f64 {
    let (t, nd) = (plan.horizon(), plan.drones());
    let mut total = 0.0;
    for s in 0..scenarios.len() {
        for h in 0..t {
            let x = scenarios.target(s, h);
            let bearings: Vec<f64> = (0..nd)
                .map(|i| plan.mean_path(i)[h] - x)
                .filter(|r| r.norm() > 25.0)
                .map(|r| r.y.atan2(r.x))
                .collect();
            let widest = bearings
                .iter()
                .enumerate()
                .flat_map(|(k, &a)| bearings[k + 1..].iter().map(move |&b| circular(a, b)))
                .fold(0.0, f64::max);
            total += widest;
        }
    }
    total / (scenarios.len() * t) as f64
}

/// Three drones at rest 140, 150 and 160 m from the target's start, on one bearing.
fn starts(bearing_degrees: f64) -> Vec<Gaussian<f64, 4>> {
    let b = bearing_degrees.to_radians();
    [140.0, 150.0, 160.0]
        .iter()
        .map(|&d| {
            let p = Vector2::new(d * b.cos(), d * b.sin());
            Gaussian::new(Vector4::new(p.x, p.y, 0.0, 0.0), Matrix4::identity()).unwrap()
        })
        .collect()
}

#[test]
fn with_the_bearing_option_the_plan_spreads_the_drones_in_bearing() {
    // Close disc 25 m, band 100..200 m, cap 2: the paper's count is met by two drones
    // anywhere in the band (the drones start in it, on one bearing); the bearing count
    // (N = 4) rewards spreading them up to 90° apart around the target. Measured on
    // 3 geometries (drones north-east, south, west-north-west of the target's start):
    // 53-59° against 5-7°, and 28.5° against 11.8° ahead of the target. The plan for
    // the paper's band count is the negative control: an option the planner ignored
    // would give that plan and fail the 10° margin.
    let t = 6;
    let f = forecast(t);
    let models = [drone()];
    let settings = AreaSettings::default();
    let plain = AreaSurveillance::new(Kernel::default(), settings).unwrap();
    let by = plain.with_bearing_sectors(4).unwrap();
    let planner = SeedAndClimb::default();
    for (g, bearing) in [-90.0, 30.0, 160.0].into_iter().enumerate() {
        let s = starts(bearing);
        let p_plain = Problem::new(&models, &s, &f, t, &plain)
            .and_then(|p| p.with_evaluation(evaluation(300)))
            .unwrap();
        let p_by = Problem::new(&models, &s, &f, t, &by)
            .and_then(|p| p.with_evaluation(evaluation(300)))
            .unwrap();
        let plan_plain = planner
            .plan(&p_plain, &mut ChaCha8Rng::seed_from_u64(1 + g as u64))
            .unwrap();
        let plan_by = planner
            .plan(&p_by, &mut ChaCha8Rng::seed_from_u64(1 + g as u64))
            .unwrap();
        // Fresh target scenarios, independent of both plans' own.
        let fresh =
            PlanningScenarios::draw(&p_plain, &mut ChaCha8Rng::seed_from_u64(100 + g as u64))
                .unwrap();
        let (wide, narrow) = (spread(&plan_by, &fresh), spread(&plan_plain, &fresh));
        eprintln!(
            "bearing {bearing}: spread {:.1}° with the option, {:.1}° without",
            wide.to_degrees(),
            narrow.to_degrees()
        );
        assert!(
            wide > narrow + 10f64.to_radians(),
            "bearing {bearing}: spread {:.1}° with the option, {:.1}° without",
            wide.to_degrees(),
            narrow.to_degrees()
        );
    }
}

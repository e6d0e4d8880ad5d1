//! Issue 16 in the closed loop: drone-borne sensors simulated from the true target and
//! the drones' true positions, fused each interval into the command centre's track.
//!
//! Oracles: the chi-square distribution of the NEES of a consistent filter (Bar-Shalom,
//! Li and Kirubarajan 2001, section 5.4.2), an independent re-run of the fused filter
//! over the recorded fixes (`track_core::KalmanFilter::filter_fused`), and the radar-only
//! mission, which a sensor that never detects must reproduce bit for bit. Negative
//! controls: the same fixes fused with the drone position uncertainty left out of their
//! covariance, or with a sensor standard deviation 20% too small, fail the chi-square
//! bound.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use nalgebra::Matrix2;
use rayon::prelude::*;
use track_core::{Fix, FusedStep, KalmanFilter, SensorFix, chi_square_interval, nees};

mod common;

use mission::{MissionRun, Scenario, run_mission};

/// A poor radar (15 m), three drones with good sensors 60 to 130 m from the target at
/// the present, a small planner budget (the test is about the tracking, not the plans).
fn scenario(p_detect: f64, utility: &str) -> Scenario {
    let sensor = format!(
        "[drones.sensor]\nrange_std0 = 1.5\nrange_scale = 60.0\np_detect = {p_detect}\n\
         max_range = 400.0\n"
    );
    let drone = |name: &str, x: f64, y: f64| {
        format!(
            "[[drones]]\nname = \"{name}\"\nposition = [{x}, {y}]\nviscosity = 1.0\n\
             vmax = 30.0\naccel_psd = 0.05\nfix_std = 1.5\n{sensor}\n"
        )
    };
    let text = format!(
        r#"
seed = 7
history = 8
mission_steps = 10
horizon = 4
fix_loss = 0.1
rendezvous_radius = 20.0

[target]
dt = 1.0
viscosity = 0.02
accel_psd = 0.5
meas_std = 15.0
prior_mean = [0.0, 0.0, 6.0, 2.0]
prior_cov = [[25.0, 0, 0, 0], [0, 25.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]

{}{}{}
[utility]
kind = "{utility}"
length_scale = 30.0

[planner]
scenarios = 16
max_evaluations = 40
"#,
        drone("a", 90.0, -10.0),
        drone("b", 30.0, 80.0),
        drone("c", 120.0, 80.0)
    );
    Scenario::from_toml("sensors.toml", &text).unwrap()
}

fn runs(scn: &Scenario, seeds: std::ops::Range<u64>) -> Vec<MissionRun> {
    seeds
        .into_par_iter()
        .map(|s| run_mission(&scn.clone().with_seed(s)).unwrap())
        .collect()
}

/// How the fixes of a recorded mission are re-fused: the covariance given each sensor
/// fix from the one the mission used.
type Recov = fn(&Scenario, usize, &Matrix2<f64>) -> Matrix2<f64>;

fn as_recorded(_: &Scenario, _: usize, cov: &Matrix2<f64>) -> Matrix2<f64> {
    *cov
}

/// Wrong: the drone's own position uncertainty `fix_std² I` left out.
fn without_drone_uncertainty(scn: &Scenario, i: usize, cov: &Matrix2<f64>) -> Matrix2<f64> {
    cov - scn.navigation_cov(i)
}

/// Wrong: the sensor's standard deviation 20% too small (`R_rel` times 0.64).
fn sensor_std_too_small(scn: &Scenario, i: usize, cov: &Matrix2<f64>) -> Matrix2<f64> {
    let p = scn.navigation_cov(i);
    (cov - p) * 0.64 + p
}

/// The NEES of the final interval's belief, re-fusing the recorded fixes from the
/// present belief with `recov`'s covariances (the mission's own estimate when `recov`
/// is [`as_recorded`], checked to rounding).
fn final_nees(scn: &Scenario, run: &MissionRun, recov: Recov) -> f64 {
    let present = *run.tracked.present().unwrap();
    let steps: Vec<FusedStep<f64, 2>> = run
        .steps
        .iter()
        .map(|s| {
            let radar = if s.fix_lost {
                Fix::missing()
            } else {
                run.tracked.truth.fixes[scn.history + s.k - 1]
            };
            let sensors = s
                .sensor_fixes
                .iter()
                .map(|(i, f)| SensorFix::new(*f.fix(), recov(scn, *i, f.cov())).unwrap())
                .collect();
            FusedStep::new(radar, sensors)
        })
        .collect();
    let kf = KalmanFilter::new(&scn.target.model);
    let out = kf.filter_fused(&present, &steps).unwrap();
    let last = out.filtered.last().unwrap();
    let mission = &run.steps.last().unwrap().estimate;
    if std::ptr::fn_addr_eq(recov, as_recorded as Recov) {
        let scale = mission.cov.abs().max();
        assert!((last.mean - mission.mean).abs().max() < 1e-9 * (1.0 + mission.mean.abs().max()));
        assert!((last.cov - mission.cov).abs().max() < 1e-9 * scale);
    }
    nees(last, &run.steps.last().unwrap().target).unwrap()
}

/// Whether the mean final NEES over the runs is inside the two-sided 99.9% chi-square
/// interval of a consistent filter (`runs · mean ~ χ²(4 runs)`).
fn consistent(scn: &Scenario, runs: &[MissionRun], recov: Recov) -> (bool, f64, (f64, f64)) {
    let mean = runs.iter().map(|r| final_nees(scn, r, recov)).sum::<f64>() / runs.len() as f64;
    let (lo, hi) = chi_square_interval(4.0, runs.len(), 0.999).unwrap();
    (lo <= mean && mean <= hi, mean, (lo, hi))
}

/// The fused track's final NEES over 600 independent missions is in the 99.9%
/// chi-square interval; the same fixes fused with the drone position uncertainty left
/// out, or with a sensor standard deviation 20% too small, are not. The final interval,
/// not the mean over the intervals: the final NEES of independent missions are
/// independent, so their sum is exactly chi-square with 4 · 600 degrees of freedom under
/// consistency.
///
/// The fused track is only approximately consistent: the sensor's noise depends on the
/// distance to the target (a state-dependent `R`, and the drones fly toward the
/// estimated target, so the distance depends on the estimation error), and the reported
/// covariance is evaluated at the drone's navigation fix and the measured position, not
/// the truth (what the drone can compute). Measured: mean final NEES 4.18 (1.6 standard
/// errors above 4).
///
/// Power: with 600 runs the interval is (3.63, 4.39), the standard error of the mean
/// `sqrt(8 / 600) = 0.115`. Leaving out `P_d = 2.25 m²` (against `R_rel` of 2.25 m² and
/// more) gives 6.49 (20 standard errors above the bound); a 20% smaller std, 4.69 (2.6
/// above the bound, 6 above 4: the velocity half of the NEES is mostly the dynamics',
/// which dilutes it). Both are caught on these seeds; on other seeds the second would be
/// caught with probability about 0.99 (normal approximation).
#[test]
fn the_fused_tracks_nees_is_chi_square_and_the_wrong_fusions_are_caught() {
    let scn = scenario(0.9, "closest");
    let runs = runs(&scn, 0..600);
    // The sensors do see the target: most intervals fuse at least two drone fixes.
    let fused: usize = runs
        .iter()
        .flat_map(|r| r.steps.iter())
        .filter(|s| s.sensor_fixes.len() >= 2)
        .count();
    let steps: usize = runs.iter().map(|r| r.steps.len()).sum();
    assert!(fused * 10 > steps * 8, "{fused} of {steps} intervals");

    let (ok, mean, bounds) = consistent(&scn, &runs, as_recorded);
    assert!(ok, "fused: mean final NEES {mean} outside {bounds:?}");
    let (ok, mean, bounds) = consistent(&scn, &runs, without_drone_uncertainty);
    assert!(
        !ok && mean > bounds.1,
        "no P_d: mean NEES {mean} inside {bounds:?}"
    );
    let (ok, mean, bounds) = consistent(&scn, &runs, sensor_std_too_small);
    assert!(
        !ok && mean > bounds.1,
        "std 20% small: mean NEES {mean} inside {bounds:?}"
    );
}

/// The fused track is better than the radar's alone: the tracking RMSE over the same
/// missions drops several-fold (the radar's 15 m against the drones' 2 to 3 m).
/// Negative control: a sensor that never detects gives the radar-only RMSE.
#[test]
fn fusion_cuts_the_tracking_error() {
    let seeds = 0..24;
    let with = runs(&scenario(0.9, "closest"), seeds.clone());
    let without = runs(&scenario(0.0, "closest"), seeds);
    let rmse = |rs: &[MissionRun]| rs.iter().map(|r| r.metrics.rmse).sum::<f64>() / rs.len() as f64;
    assert!(
        rmse(&with) * 2.0 < rmse(&without),
        "{} vs {}",
        rmse(&with),
        rmse(&without)
    );
}

/// A sensor that never detects (`p_detect = 0`) leaves the mission bit for bit the
/// radar-only mission of the same scenario without `[drones.sensor]`: the sensors draw
/// from their own random stream and the fused update with no sensor fix is the radar's.
/// Negative control: with `p_detect = 0.9` the estimates differ.
#[test]
fn a_blind_sensor_is_the_radar_only_mission_exactly() {
    let blind = scenario(0.0, "closest");
    let mut plain = blind.clone();
    for d in &mut plain.drones {
        d.sensor = None;
    }
    assert!(!plain.has_sensors() && blind.has_sensors());
    let a = run_mission(&blind).unwrap();
    let b = run_mission(&plain).unwrap();
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.metrics, b.metrics);
    let seeing = run_mission(&scenario(0.9, "closest")).unwrap();
    assert_ne!(seeing.steps[0].estimate, b.steps[0].estimate);
    assert_eq!(seeing.steps[0].fix_lost, b.steps[0].fix_lost);
}

/// The information utility plans and runs in the closed loop, alone and plus a weighted
/// paper utility; its values are finite and positive (an expected reduction of `ln det`).
#[test]
fn the_information_utility_runs_in_the_closed_loop() {
    let scn = scenario(0.9, "information");
    let run = run_mission(&scn).unwrap();
    assert_eq!(run.steps.len(), scn.mission_steps);
    assert!(
        run.steps
            .iter()
            .all(|s| s.utility.is_finite() && s.utility > 0.0)
    );
    let mut plus = scn.clone();
    plus.utility.information_plus = Some((mission::UtilityKind::Closest, 2.0));
    let run_plus = run_mission(&plus).unwrap();
    assert!(run_plus.steps.iter().all(|s| s.utility.is_finite()));
    // The weighted sum is `information + 2 · closest`, term by term.
    let present = run.tracked.present().unwrap();
    let info = scn
        .build_utility(mission::UtilityKind::Information, present)
        .unwrap();
    let sum = plus
        .build_utility(mission::UtilityKind::Information, present)
        .unwrap();
    let closest = scn.utility.build(mission::UtilityKind::Closest).unwrap();
    let target = nalgebra::Vector2::new(50.0, 20.0);
    let drones = [
        nalgebra::Vector2::new(70.0, 20.0),
        nalgebra::Vector2::new(50.0, 90.0),
    ];
    let want = info.instantaneous(&target, &drones) + 2.0 * closest.instantaneous(&target, &drones);
    assert!((sum.instantaneous(&target, &drones) - want).abs() < 1e-12 * want.abs());
    assert!(info.instantaneous(&target, &drones) > 0.0);
}

/// `run` writes the sensor figure when a drone carries a sensor, and only then (the
/// paper's runs keep their files): a well-formed SVG with one red one-sigma circle per
/// fused belief (the present and every interval), and the fused one-sigma radius shrinks
/// as the drones approach: the last interval's is below half the present's (radar only,
/// 15 m). Negative control: with blind sensors (`p_detect = 0`) the radius does not
/// shrink so, the same check fails.
#[test]
fn run_draws_the_fused_tracks_shrinking_circles() {
    let radius = |g: &track_core::Gaussian<f64, 4>| {
        swarm_dyn::one_sigma_radius(&g.cov.fixed_view::<2, 2>(0, 0).into_owned()).unwrap()
    };
    let shrinks = |scn: &Scenario| {
        let run = run_mission(scn).unwrap();
        let first = radius(run.tracked.present().unwrap());
        let last = radius(&run.steps.last().unwrap().estimate);
        last < 0.5 * first
    };
    let scn = scenario(0.9, "closest");
    assert!(shrinks(&scn));
    assert!(!shrinks(&scenario(0.0, "closest")));

    let report = mission::run_report(&scn).unwrap();
    let svg =
        String::from_utf8(report.output.get(mission::SENSORS_FIGURE).unwrap().to_vec()).unwrap();
    let texts = common::check_svg(&svg);
    assert!(
        texts.iter().any(|t| t.contains("Drone sensors fused")),
        "{texts:?}"
    );
    let red_circles = svg.matches("stroke=\"#C81E1E\"").count();
    assert!(red_circles > scn.mission_steps, "{red_circles} red strokes");
    let mut plain = scn.clone();
    for d in &mut plain.drones {
        d.sensor = None;
    }
    let report = mission::run_report(&plain).unwrap();
    assert!(report.output.get(mission::SENSORS_FIGURE).is_none());
}

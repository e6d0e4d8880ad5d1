//! The closed loop in the wind (issue 18): the true drones fly in the true wind, the
//! command centre estimates it from the drones' own fixes and plans in it; blind, it
//! plans as if the air were still.
#![allow(clippy::unwrap_used)] // tests

mod common;

use common::check_svg;
use mission::{MissionRun, Scenario, run_mission, wind_figure};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Paper-like drones (Vmax 20 m/s) 80-90 m from a slow target, a 9 m/s cross wind.
const WINDY: &str = "\
name = \"wind loop\"
seed = 1
history = 6
mission_steps = 12
horizon = 6
fix_loss = 0.0
rendezvous_radius = 20.0

[target]
dt = 1.0
viscosity = 0.05
accel_psd = 0.5
meas_std = 5.0
prior_mean = [0.0, 0.0, 3.0, 0.0]
prior_cov = [[25.0, 0.0, 0.0, 0.0], [0.0, 25.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]

[[drones]]
name = \"a\"
position = [90.0, 30.0]
viscosity = 1.0
vmax = 20.0

[[drones]]
name = \"b\"
position = [-20.0, 80.0]
viscosity = 1.0
vmax = 20.0

[utility]
kind = \"closest\"
length_scale = 30.0

[planner]
scenarios = 20
max_evaluations = 60

[wind]
velocity = [0.0, -9.0]
";

fn scenario(extra: &str, aware: bool, forecast_std: Option<f64>, seed: u64) -> Scenario {
    let mut s = Scenario::from_toml("wind.toml", &format!("{WINDY}{extra}\n"))
        .unwrap()
        .with_seed(seed);
    s.wind_aware = aware;
    if let Some(f) = forecast_std {
        s.wind.as_mut().unwrap().forecast_std = f;
    }
    s
}

/// The mean distance of the closest drone to the target over the last half of the
/// mission, metres.
fn late_distance(run: &MissionRun) -> f64 {
    let n = run.steps.len();
    let late = &run.steps[n / 2..];
    late.iter().map(|s| s.min_distance).sum::<f64>() / late.len() as f64
}

/// "The drones reach the target and stay with it": over the last half of the mission the
/// closest drone is on average within the rendezvous radius (20 m).
fn reaches(run: &MissionRun) -> bool {
    run.metrics.first_rendezvous.is_some() && late_distance(run) <= 20.0
}

/// In a known steady 9 m/s wind (no gust, no forecast error), the wind-aware closed loop
/// reaches the target and stays with it in every one of 8 missions; the blind one (the
/// paper's command centre in the same wind, the same truth's noise) does not: its
/// drones drift off (the negative control: the same check on the blind variant fails in
/// most missions, and it is worse in every paired mission).
#[test]
fn wind_aware_closed_loop_reaches_the_target_where_blind_drifts() {
    let (mut aware_hits, mut blind_hits) = (0, 0);
    for seed in 0..8 {
        let a = run_mission(&scenario("", true, Some(0.0), seed)).unwrap();
        let b = run_mission(&scenario("", false, Some(0.0), seed)).unwrap();
        let (da, db) = (late_distance(&a), late_distance(&b));
        eprintln!(
            "seed {seed}: aware {da:.1} m (utility {:.2}), blind {db:.1} m (utility {:.2})",
            a.metrics.utility, b.metrics.utility
        );
        aware_hits += usize::from(reaches(&a));
        blind_hits += usize::from(reaches(&b));
        assert!(da < db, "seed {seed}: aware {da} m, blind {db} m");
        assert!(a.metrics.utility > b.metrics.utility, "seed {seed}");
    }
    assert_eq!(aware_hits, 8, "aware reached in {aware_hits} of 8");
    assert!(blind_hits <= 2, "blind reached in {blind_hits} of 8");
}

/// Without `[wind]` (the paper's case) `wind_aware` changes nothing: the aware and the
/// blind closed loop are the same mission, step for step, and record no wind.
#[test]
fn without_wind_the_aware_flag_changes_nothing() {
    let text = WINDY.replace("[wind]\nvelocity = [0.0, -9.0]\n", "");
    let s = Scenario::from_toml("still.toml", &text).unwrap();
    assert!(s.wind.is_none());
    let mut blind = s.clone();
    blind.wind_aware = false;
    let (a, b) = (run_mission(&s).unwrap(), run_mission(&blind).unwrap());
    assert_eq!(a.steps, b.steps);
    assert!(a.steps.iter().all(|st| st.wind.is_none()));
}

/// The wind NEES of `runs` wind-aware missions at their last interval (4 degrees of
/// freedom each: mean wind and gust), the estimate's covariance scaled by `scale`.
fn wind_nees_sum(runs: u64, scale: f64) -> f64 {
    let mut sum = 0.0;
    for seed in 0..runs {
        let s = scenario("gust_std = 1.5\ngust_time = 10.0", true, None, 1000 + seed);
        let mut run = run_mission(&s).unwrap();
        let last = run.steps.last_mut().unwrap().wind.as_mut().unwrap();
        if let Some((_, p)) = last.estimate.as_mut() {
            *p *= scale;
        }
        sum += last.nees().unwrap();
    }
    sum
}

/// The command centre's wind estimate in the closed loop (true mean wind drawn from its
/// forecast `N(velocity, 2² I)`, a 1.5 m/s gust, the commands chosen from the fixes):
/// over 24 missions the sum of the last interval's NEES (4 dof each, independent across
/// missions) lies in the two-sided 99% interval of chi-square(96), [64.1, 135.4]. The
/// filter is exact for this linear-Gaussian loop (the commands are known functions of
/// past fixes), so the bound holds at level 1%.
///
/// Negative control (power): the same missions with the reported covariance halved (a
/// filter twice overconfident) have expected sum 192, far above the upper bound (its
/// standard deviation is about 2 sqrt(2 * 96) = 28, so the control fails with
/// probability > 0.99).
#[test]
fn closed_loop_wind_nees_within_chi_square_bounds() {
    let runs = 24;
    let chi = ChiSquared::new(4.0 * runs as f64).unwrap();
    let (lo, hi) = (chi.inverse_cdf(0.005), chi.inverse_cdf(0.995));
    let sum = wind_nees_sum(runs, 1.0);
    eprintln!("wind NEES sum {sum:.1} in [{lo:.1}, {hi:.1}]");
    assert!((lo..=hi).contains(&sum), "{sum} not in [{lo}, {hi}]");
    let over = wind_nees_sum(runs, 0.5);
    assert!(
        over > hi,
        "the overconfident control passed: {over} <= {hi}"
    );
}

/// The blind command centre keeps no wind estimate; the truth still records the wind.
#[test]
fn blind_closed_loop_records_the_true_wind_but_no_estimate() {
    let run = run_mission(&scenario("gust_std = 1.0", false, None, 3)).unwrap();
    assert!(run.steps.iter().all(|s| {
        let w = s.wind.as_ref().unwrap();
        w.estimate.is_none() && w.nees().is_none() && w.gust.norm() > 0.0
    }));
}

/// The wind figure: written only with `[wind]`, well-formed, with the arrows' legend
/// and each drone's planned and flown paths; for the blind plan the grey drift segments
/// (planned to flown position per step) are long: the blind first plan's step-6 drift in
/// a known 9 m/s wind (54 m uncorrected; the re-plans correct part of it) is above the
/// 20 m rendezvous radius for both drones, where the aware plan's (the control: only
/// noise and re-plans move it) is below half of the blind one's.
#[test]
fn wind_figure_shows_arrows_and_the_blind_plans_drift() {
    let blind = scenario("", false, Some(0.0), 2);
    let run = run_mission(&blind).unwrap();
    let svg = wind_figure(&blind, &run).unwrap().unwrap();
    let texts = check_svg(&svg);
    let has = |t: &str| texts.iter().any(|x| x.contains(t));
    assert!(
        has("mean wind") && has("a: first plan") && has("b: flown"),
        "{texts:?}"
    );
    assert!(has("wind-blind plan"));
    let drift = |run: &MissionRun, i: usize| {
        let plan = run.first_plan.as_ref().unwrap();
        let p = plan.mean_path(i)[5];
        let f = run.steps[5].drones[i];
        (p - nalgebra::Vector2::new(f[0], f[1])).norm()
    };
    let aware_s = scenario("", true, Some(0.0), 2);
    let aware = run_mission(&aware_s).unwrap();
    for i in 0..2 {
        eprintln!(
            "drone {i}: drift blind {:.1} m, aware {:.1} m",
            drift(&run, i),
            drift(&aware, i)
        );
        assert!(drift(&run, i) > 20.0, "blind drift {}", drift(&run, i));
        assert!(drift(&aware, i) < drift(&run, i) / 2.0);
    }
    let still = Scenario::from_toml(
        "still.toml",
        &WINDY.replace("[wind]\nvelocity = [0.0, -9.0]\n", ""),
    )
    .unwrap();
    let r = run_mission(&still).unwrap();
    assert!(wind_figure(&still, &r).unwrap().is_none());
}

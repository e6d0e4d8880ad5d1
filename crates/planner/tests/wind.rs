//! Planning in the wind: the seed's rendezvous compensates a known mean wind exactly
//! (closed form) while the blind plan misses by the drift; in a gusty 9 m/s wind the
//! wind-aware plan beats the blind one on fresh scenarios of the true wind (and loses in
//! still air, the control); calm air leaves scenarios and plans unchanged.
#![allow(clippy::unwrap_used, clippy::needless_range_loop)] // test helpers; drones indexed alike in several arrays

mod common;

use common::{drone, evaluation, forecast, oracle_value, starts};
use nalgebra::Vector2;
use planner::{HeuristicSeed, Plan, Planner, PlanningScenarios, Problem, SeedAndClimb};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, PlanarWindyDrone, Wind, WindDrift, WindyDrone};
use utility::{ClosestDrone, Evaluator, Kernel, Position, Strategy, Utility};

const T: usize = 6;
const DISTANCES: [f64; 3] = [20.0, 70.0, 130.0];

fn windy(wind: Wind<2>) -> PlanarWindyDrone {
    WindyDrone::new(drone(), wind).unwrap()
}

fn nine_metres_gusty() -> Wind<2> {
    Wind {
        mean: Vector2::new(-5.4, 7.2), // 9 m/s
        gust_std: 2.0,
        gust_time: 10.0,
    }
}

/// The flown mean path of drone `i` in the wind (ground frame).
fn flown(w: &PlanarWindyDrone, plan: &Plan<2>, i: usize) -> Vec<Vector2<f64>> {
    let st = starts(&DISTANCES);
    let mut path = vec![Vector2::zeros(); T];
    w.position_path_into(&st[i].mean, &Vector2::zeros(), plan.commands(i), &mut path)
        .unwrap();
    path
}

/// The wind-aware seed (no climb) in a known steady 9 m/s wind: flown in that wind, every
/// drone whose rendezvous is reachable in the wind is on `P_j` at its step `j` (exact to
/// 1e-6 m), and the plan's reported paths are the flown ground paths.
#[test]
fn wind_aware_seed_meets_the_target_in_known_steady_wind() {
    let w = windy(Wind::steady(Vector2::new(-5.4, 7.2)));
    let drift = WindDrift::known(&w, &Vector2::zeros()).unwrap();
    let f = forecast(T);
    let st = starts(&DISTANCES);
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let models = [drone()];
    let problem = Problem::new(&models, &st, &f, T, &utility)
        .unwrap()
        .with_evaluation(evaluation(64))
        .unwrap()
        .with_wind(&drift);
    let plan = HeuristicSeed::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let means: Vec<Vector2<f64>> = f
        .means()
        .take(T)
        .map(|m| Vector2::new(m[0], m[1]))
        .collect();
    let mut reached = 0;
    for i in 0..3 {
        let path = flown(&w, &plan, i);
        // The plan reports the ground-frame path the drone flies in the wind.
        for (a, b) in path.iter().zip(plan.mean_path(i)) {
            assert!((a - b).norm() < 1e-9 * (1.0 + a.norm()));
        }
        let j = plan.rendezvous_step(i).unwrap();
        assert_eq!(plan.target_means()[j - 1], means[j - 1]);
        let mut buf = vec![Command::zero(); j];
        let report = w
            .rendezvous_into(&st[i].mean, &Vector2::zeros(), &means[j - 1], &mut buf)
            .unwrap();
        if report.reached {
            reached += 1;
            assert!(
                (path[j - 1] - means[j - 1]).norm() < 1e-6,
                "drone {i} misses P_{j}"
            );
        }
    }
    assert!(reached >= 1, "no reachable rendezvous");
}

/// Negative control: the blind plan (no wind given) flown in the same wind misses every
/// (still-air reachable) rendezvous point by exactly the drift `j D |w̄|` (9 m/s times `j` seconds).
#[test]
fn wind_blind_seed_misses_the_target_by_the_drift() {
    let w = windy(Wind::steady(Vector2::new(-5.4, 7.2)));
    let f = forecast(T);
    let st = starts(&DISTANCES);
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let models = [drone()];
    let problem = Problem::new(&models, &st, &f, T, &utility)
        .unwrap()
        .with_evaluation(evaluation(64))
        .unwrap();
    let plan = HeuristicSeed::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(1))
        .unwrap();
    let means: Vec<Vector2<f64>> = f
        .means()
        .take(T)
        .map(|m| Vector2::new(m[0], m[1]))
        .collect();
    let mut reached = 0;
    for i in 0..3 {
        let path = flown(&w, &plan, i);
        let j = plan.rendezvous_step(i).unwrap();
        let (_, report) = drone().rendezvous(&st[i].mean, &means[j - 1], j).unwrap();
        if report.reached {
            reached += 1;
            let miss = (path[j - 1] - means[j - 1]).norm();
            assert!(
                (miss - 9.0 * j as f64).abs() < 1e-6,
                "drone {i}: miss {miss} at j = {j}"
            );
        }
    }
    assert!(reached >= 1, "no reachable rendezvous");
}

/// The per-scenario values of the drone-major commands on `scenarios` (the drones'
/// still-air mean positions against the stored, air-frame targets).
fn values(
    utility: &ClosestDrone<Kernel>,
    scenarios: &PlanningScenarios<2>,
    commands: &[Command<2>],
) -> Vec<f64> {
    let st = starts(&DISTANCES);
    let d = drone();
    let nd = 3;
    let mut positions = vec![Position::<2>::zeros(); T * nd];
    for i in 0..nd {
        let mut path = vec![Vector2::zeros(); T];
        d.position_path_into(&st[i].mean, &commands[i * T..(i + 1) * T], &mut path)
            .unwrap();
        for h in 0..T {
            positions[h * nd + i] = path[h];
        }
    }
    let full = scenarios.full_horizon().unwrap();
    let strategy = Strategy::new(&positions, T).unwrap();
    let mut out = vec![0.0; scenarios.len()];
    Evaluator::new(&full)
        .values_into(utility, &strategy, utility::Discount::NONE, &mut out)
        .unwrap();
    out
}

/// The paired difference (aware - blind) of the two plans' utility, with its standard
/// error, on 2000 fresh scenarios of `truth` (seed 99), the plans chosen on 400.
fn aware_minus_blind(truth: Wind<2>) -> (f64, f64) {
    let w = windy(nine_metres_gusty());
    let drift = WindDrift::known(&w, &Vector2::zeros()).unwrap();
    let f = forecast(T);
    let st = starts(&DISTANCES);
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let models = [drone()];
    let blind = Problem::new(&models, &st, &f, T, &utility)
        .unwrap()
        .with_evaluation(evaluation(400))
        .unwrap();
    let aware = blind.with_wind(&drift);
    let planner = SeedAndClimb::default();
    let p_aware = planner
        .plan(&aware, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    let p_blind = planner
        .plan(&blind, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    let w_truth = windy(truth);
    let truth_drift = WindDrift::known(&w_truth, &Vector2::zeros()).unwrap();
    let judge = blind
        .with_evaluation(evaluation(2000))
        .unwrap()
        .with_wind(&truth_drift);
    let fresh = PlanningScenarios::draw(&judge, &mut ChaCha8Rng::seed_from_u64(99)).unwrap();
    let a = values(&utility, &fresh, p_aware.all_commands());
    let b = values(&utility, &fresh, p_blind.all_commands());
    let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    let n = d.len() as f64;
    let m = d.iter().sum::<f64>() / n;
    let sd = (d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let _ = oracle_value::<ClosestDrone<Kernel>>;
    (m, sd / n.sqrt())
}

/// In a 9 m/s wind with 2 m/s gusts (the drones' airspeed limit 30 m/s), the wind-aware
/// plan's mission utility exceeds the blind plan's on 2000 fresh scenarios of that wind,
/// paired, by more than 4 standard errors (a one-sided false alarm < 3.2e-5 if the plans
/// were equal).
#[test]
fn wind_aware_plan_beats_the_blind_plan_in_gusty_wind() {
    let (m, se) = aware_minus_blind(nine_metres_gusty());
    eprintln!("aware - blind = {m} +- {se}");
    assert!(m > 4.0 * se, "aware - blind = {m} +- {se}");
}

/// Negative control: in still air the same wind-aware plan (planned for a 9 m/s wind
/// that is not there) loses to the blind one: the advantage above is the wind's.
#[test]
fn wind_aware_plan_advantage_rejects_still_air() {
    let (m, se) = aware_minus_blind(Wind::calm());
    eprintln!("aware - blind = {m} +- {se}");
    assert!(m < -4.0 * se, "aware - blind = {m} +- {se}");
}

/// With calm air given as the wind, the scenarios (drawn on the same seed) and the plan
/// on them are the still-air ones, bit for bit.
#[test]
fn calm_wind_leaves_scenarios_and_plan_unchanged_bit_for_bit() {
    let w = windy(Wind::calm());
    let drift = WindDrift::known(&w, &Vector2::zeros()).unwrap();
    let f = forecast(T);
    let st = starts(&DISTANCES);
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let models = [drone()];
    let still = Problem::new(&models, &st, &f, T, &utility)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap();
    let calm = still.with_wind(&drift);
    let a = PlanningScenarios::draw(&still, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    let b = PlanningScenarios::draw(&calm, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    assert_eq!(a, b);
    let planner = SeedAndClimb::default();
    let pa = planner
        .plan_on(
            &still,
            &a,
            &mut ChaCha8Rng::seed_from_u64(4),
            &mut planner::NoObserver,
        )
        .unwrap();
    let pb = planner
        .plan_on(
            &calm,
            &b,
            &mut ChaCha8Rng::seed_from_u64(4),
            &mut planner::NoObserver,
        )
        .unwrap();
    assert_eq!(pa.all_commands(), pb.all_commands());
    assert_eq!(pa.expected(), pb.expected());
    assert_eq!(pa.mean_path(2), pb.mean_path(2));
    let _ = utility.instantaneous(&Position::<2>::zeros(), &[Position::<2>::zeros()]);
}

/// Negative control: a light wind (0.5 m/s) changes the scenarios.
#[test]
fn calm_wind_comparison_rejects_a_light_wind() {
    let w = windy(Wind::steady(Vector2::new(0.5, 0.0)));
    let drift = WindDrift::known(&w, &Vector2::zeros()).unwrap();
    let f = forecast(T);
    let st = starts(&DISTANCES);
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let models = [drone()];
    let still = Problem::new(&models, &st, &f, T, &utility)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap();
    let light = still.with_wind(&drift);
    let a = PlanningScenarios::draw(&still, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    let b = PlanningScenarios::draw(&light, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    assert_ne!(a, b);
}

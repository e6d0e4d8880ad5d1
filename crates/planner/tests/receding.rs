//! The closed loop: filters updated from (lost) fixes, warm-started re-plans, admissible
//! first commands, reproducible, a mission that ends.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::tolerance::SAME_SCENARIOS_REL;
use common::*;
use nalgebra::{Cholesky, Matrix4, Vector2, Vector4};
use planner::{
    Beliefs, Error, HorizonMode, Models, Planner, PlanningScenarios, Problem, RecedingHorizon,
    RecedingSettings, SeedAndClimb, StartPoint, WarmStartPolicy,
};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use swarm_dyn::DroneTracker;
use track_core::Fix;
use track_core::KalmanFilter;
use utility::{ClosestDrone, Kernel};

/// One interval's applied commands and lost flags.
type Interval = (Vec<swarm_dyn::Command<2>>, bool, Vec<bool>);

type Loop = RecedingHorizon<ClosestDrone, SeedAndClimb, 4, 2>;

fn start(settings: RecedingSettings, rng: &mut ChaCha8Rng) -> Loop {
    RecedingHorizon::start(
        SeedAndClimb::default(),
        ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        Models {
            target: target_model(),
            drones: vec![drone()],
        },
        Beliefs {
            target: target_now(),
            drones: starts(&[20.0, 70.0, 130.0]),
        },
        settings,
        rng,
    )
    .unwrap()
}

/// Runs `n` intervals against a simulated truth; returns the final true distances and
/// the trace of (commands, lost flags).
fn run(seed: u64, n: usize, loss: f64) -> (Vec<f64>, Vec<Interval>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let settings = RecedingSettings {
        target_fix_loss: loss,
        drone_fix_loss: loss,
        evaluation: evaluation(200),
        ..RecedingSettings::default()
    };
    let mut lp = start(settings, &mut rng);
    let model = target_model();
    let d = drone();
    let tq = Cholesky::new(*model.process_cov())
        .map(|c| c.l())
        .unwrap_or_else(Matrix4::zeros);
    let mut truth = target_now().mean;
    let mut drones: Vec<Vector4<f64>> = starts(&[20.0, 70.0, 130.0])
        .iter()
        .map(|g| g.mean)
        .collect();
    let mut trace = Vec::new();
    for _ in 0..n {
        let commands = lp.decision().commands.clone();
        for (x, u) in drones.iter_mut().zip(&commands) {
            *x = d.step_mean(x, u).unwrap();
        }
        let z = Vector4::from_fn(|_, _| StandardNormal.sample(&mut rng));
        truth = model.transition() * truth + tq * z;
        let mut noisy = |p: Vector2<f64>, s: f64| {
            let a: f64 = StandardNormal.sample(&mut rng);
            let b: f64 = StandardNormal.sample(&mut rng);
            Fix::full(p + Vector2::new(a, b) * s)
        };
        let tf = noisy(truth.fixed_rows::<2>(0).into_owned(), 5.0);
        let df: Vec<_> = drones
            .iter()
            .map(|x| noisy(x.fixed_rows::<2>(0).into_owned(), 2.0))
            .collect();
        let decision = lp.step(&tf, &df, &mut rng).unwrap();
        let plan = decision.plan.as_ref().unwrap();
        for (i, c) in decision.commands.iter().enumerate() {
            assert!(c.norm() <= d.speed_limit().command_bound());
            assert_eq!(*c, plan.commands(i)[0]);
        }
        trace.push((
            decision.commands.clone(),
            decision.target_fix_lost,
            decision.drone_fixes_lost.clone(),
        ));
    }
    let dist = drones
        .iter()
        .map(|x| (x.fixed_rows::<2>(0) - truth.fixed_rows::<2>(0)).norm())
        .collect();
    (dist, trace)
}

#[test]
fn closed_loop_with_lost_fixes_keeps_going_and_brings_every_drone_to_the_target() {
    let (dist, trace) = run(9, 10, 0.3);
    let lost: usize = trace
        .iter()
        .map(|(_, t, d)| usize::from(*t) + d.iter().filter(|x| **x).count())
        .sum();
    // 40 fixes lost with p = 0.3: Binomial(40, 0.3) has mean 12, sd 2.9; [3, 22] is
    // beyond +-3 sd.
    assert!((3..=22).contains(&lost), "{lost} fixes lost");
    for (i, d) in dist.iter().enumerate() {
        assert!(*d < 30.0, "drone {i} ends {d} m from the target");
    }
}

#[test]
fn closed_loop_is_reproducible_from_a_seed() {
    let a = run(4, 4, 0.2);
    let b = run(4, 4, 0.2);
    assert_eq!(a.1, b.1);
    assert_eq!(a.0, b.0);
}

#[test]
fn lost_fixes_grow_the_uncertainty_and_received_fixes_shrink_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut lp = start(
        RecedingSettings {
            evaluation: evaluation(50),
            ..RecedingSettings::default()
        },
        &mut rng,
    );
    let trace0 = lp.beliefs().target.cov.trace();
    let missing = [Fix::missing(), Fix::missing(), Fix::missing()];
    lp.step(&Fix::missing(), &missing, &mut rng).unwrap();
    let grown = lp.beliefs().target.cov.trace();
    let drone_grown = lp.beliefs().drones[0].cov.trace();
    assert!(grown > trace0);
    assert!(lp.decision().target_fix_lost && lp.decision().drone_fixes_lost.iter().all(|x| *x));
    let before = lp.beliefs().target;
    let p = lp.beliefs().target.mean.fixed_rows::<2>(0).into_owned();
    let fixes: Vec<_> = lp
        .beliefs()
        .drones
        .iter()
        .map(|g| Fix::full(g.mean.fixed_rows::<2>(0).into_owned()))
        .collect();
    lp.step(&Fix::full(p), &fixes, &mut rng).unwrap();
    let predicted = track_core::KalmanFilter::new(&target_model()).predict(&before);
    assert!(lp.beliefs().target.cov.trace() < predicted.cov.trace());
    assert!(lp.beliefs().drones[0].cov.trace() < drone_grown);
    assert!(matches!(
        lp.step(&Fix::missing(), &missing[..2], &mut rng)
            .unwrap_err(),
        Error::DimensionMismatch {
            expected: 3,
            found: 2,
            ..
        }
    ));
}

#[test]
fn a_mission_shrinks_its_horizon_and_ends() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let settings = RecedingSettings {
        horizon: 3,
        mode: HorizonMode::Mission,
        evaluation: evaluation(50),
        ..RecedingSettings::default()
    };
    let mut lp = start(settings, &mut rng);
    let missing = [Fix::missing(), Fix::missing(), Fix::missing()];
    assert_eq!(lp.decision().horizon, 3);
    assert_eq!(
        lp.step(&Fix::missing(), &missing, &mut rng)
            .unwrap()
            .horizon,
        2
    );
    assert_eq!(
        lp.step(&Fix::missing(), &missing, &mut rng)
            .unwrap()
            .horizon,
        1
    );
    let last = lp.step(&Fix::missing(), &missing, &mut rng).unwrap();
    assert!(last.plan.is_none() && last.commands.is_empty());
    assert!(lp.is_finished());
    assert_eq!(
        lp.step(&Fix::missing(), &missing, &mut rng).unwrap_err(),
        Error::MissionComplete { steps: 3 }
    );
}

/// A loop whose planner climbs from the warm start alone (no seed), so that the start
/// value of each re-plan is the value of the shifted previous plan.
fn start_skip_seed(
    settings: RecedingSettings,
    rng: &mut ChaCha8Rng,
) -> RecedingHorizon<ClosestDrone, SeedAndClimb, 4, 2> {
    RecedingHorizon::start(
        SeedAndClimb::default().with_warm_start_policy(WarmStartPolicy::SkipSeed),
        ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        Models {
            target: target_model(),
            drones: vec![drone()],
        },
        Beliefs {
            target: target_now(),
            drones: starts(&[20.0, 70.0, 130.0]),
        },
        settings,
        rng,
    )
    .unwrap()
}

/// Fixes near the current beliefs (the target 3 m east of its mean, each drone 1 m north).
fn fixes(
    lp: &RecedingHorizon<ClosestDrone, SeedAndClimb, 4, 2>,
) -> (Fix<f64, 2>, Vec<Fix<f64, 2>>) {
    let b = lp.beliefs();
    let tf = Fix::full(b.target.mean.fixed_rows::<2>(0) + Vector2::new(3.0, 0.0));
    let df = b
        .drones
        .iter()
        .map(|g| Fix::full(g.mean.fixed_rows::<2>(0) + Vector2::new(0.0, 1.0)))
        .collect();
    (tf, df)
}

/// The warm start of a re-plan is the previous plan shifted by one step: its start value
/// equals the independent oracle's value of `shifted_commands` on the scenarios the loop
/// drew. The loop with no fix loss draws nothing before the planner, so the scenarios
/// are drawn again from a clone of the generator taken before the step.
#[test]
fn a_replan_starts_from_the_oracle_value_of_the_shifted_previous_plan() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let settings = RecedingSettings {
        evaluation: evaluation(100),
        ..RecedingSettings::default()
    };
    let mut lp = start_skip_seed(settings, &mut rng);
    for _ in 0..2 {
        let previous = lp.plan().unwrap().clone();
        let (tf, df) = fixes(&lp);
        let mut replay = rng.clone();
        let plan = lp.step(&tf, &df, &mut rng).unwrap().plan.clone().unwrap();
        assert_eq!(plan.start(), StartPoint::WarmStart);
        let t = settings.horizon;
        let shifted = previous.shifted_commands(t);
        let beliefs = lp.beliefs();
        let f = KalmanFilter::new(&target_model())
            .forecast(&beliefs.target, t)
            .unwrap();
        let models = [drone()];
        let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
        let problem = Problem::new(&models, &beliefs.drones, &f, t, &u)
            .unwrap()
            .with_evaluation(settings.evaluation)
            .unwrap();
        let scenarios = PlanningScenarios::draw(&problem, &mut replay).unwrap();
        let oracle = oracle_value(&problem, &scenarios, &shifted);
        let start = plan.start_value().unwrap().mean;
        assert!(
            (start - oracle).abs() <= SAME_SCENARIOS_REL * oracle.abs(),
            "start {start} vs oracle {oracle} of the shifted plan"
        );
        // The whole re-plan is the planner's on the replayed scenarios: nothing else was
        // drawn (no loss draws at p = 0), and the generators end in the same state.
        let again = SeedAndClimb::default()
            .with_warm_start_policy(WarmStartPolicy::SkipSeed)
            .plan_on(
                &problem.with_warm_start(&shifted).unwrap(),
                &scenarios,
                &mut replay,
                &mut planner::NoObserver,
            )
            .unwrap();
        assert_eq!(again, plan);
        assert_eq!(replay.next_u64(), rng.clone().next_u64());
    }
}

/// With loss probability 1 every fix is dropped although all are supplied: the beliefs
/// are, bit for bit, the Kalman filter's and the trackers' predictions (a missing fix),
/// and one uniform per fix (1 + Nd) is drawn before the planner.
#[test]
fn with_loss_probability_one_the_beliefs_are_the_predictions_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let settings = RecedingSettings {
        target_fix_loss: 1.0,
        drone_fix_loss: 1.0,
        evaluation: evaluation(50),
        ..RecedingSettings::default()
    };
    let mut lp = start_skip_seed(settings, &mut rng);
    for _ in 0..2 {
        let before = lp.beliefs().clone();
        let previous = lp.plan().unwrap().clone();
        let commands = lp.decision().commands.clone();
        let (tf, df) = fixes(&lp);
        let mut replay = rng.clone();
        let decision = lp.step(&tf, &df, &mut rng).unwrap().clone();
        assert!(decision.target_fix_lost);
        assert!(decision.drone_fixes_lost.iter().all(|l| *l));
        let tm = target_model();
        let kf = KalmanFilter::new(&tm);
        let target = kf.step(&before.target, &Fix::missing()).unwrap().posterior;
        assert_eq!(lp.beliefs().target, target);
        assert_eq!(target, kf.predict(&before.target));
        let d = drone();
        let tracker = DroneTracker::new(&d);
        for (i, b) in before.drones.iter().enumerate() {
            let predicted = tracker.predict(b, &commands[i]).unwrap();
            assert_eq!(lp.beliefs().drones[i], predicted, "drone {i}");
        }
        // 1 + Nd uniforms, then the planner's scenarios and its own draws.
        for _ in 0..1 + before.drones.len() {
            let _: f64 = replay.random();
        }
        let t = settings.horizon;
        let f = kf.forecast(&lp.beliefs().target, t).unwrap();
        let models = [drone()];
        let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
        let shifted = previous.shifted_commands(t);
        let problem = Problem::new(&models, &lp.beliefs().drones, &f, t, &u)
            .unwrap()
            .with_evaluation(settings.evaluation)
            .unwrap()
            .with_warm_start(&shifted)
            .unwrap();
        let again = SeedAndClimb::default()
            .with_warm_start_policy(WarmStartPolicy::SkipSeed)
            .plan(&problem, &mut replay)
            .unwrap();
        assert_eq!(Some(again), decision.plan);
        assert_eq!(replay.next_u64(), rng.clone().next_u64());
    }
}

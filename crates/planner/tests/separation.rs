//! Separation between drones at every instant (issue 15): the continuous-time minimum
//! distance against dense brute-force sampling, the planner's plans checked by dense
//! sampling independent of its own check, and bad input.
//!
//! The dense oracle never uses the closed form of `planner::separation`: it steps each
//! drone with a model discretised (Van Loan, in `track-core`) at a sub-interval `D / m`,
//! so the samples `k D / m` come from an independent matrix exponential.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::{drone, evaluation, forecast};
use nalgebra::{Matrix4, Vector2, Vector4};
use planner::separation::{
    ClosestApproach, IntervalMotion, clears, closest_approach, min_distance,
};
use planner::{
    Beliefs, Error, HillClimb, Models, Planner, Problem, RecedingHorizon, RecedingSettings,
    SeedAndClimb, SeedSearch,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, DroneModel, DroneParams, PlanarDrone};
use track_core::{Fix, Gaussian};
use utility::{ClosestDrone, Kernel};

/// Sub-steps per interval of the dense oracle.
const DENSE: usize = 400;

/// The model of `model` discretised at `D / m`.
fn sub_model(model: &PlanarDrone, m: usize) -> PlanarDrone {
    let mut p = *model.params();
    p.interval /= m as f64;
    DroneModel::new(p).unwrap()
}

/// Drone positions at `m` sub-steps of each interval (`T m + 1` of them) by the
/// sub-interval model: the independent oracle of the continuous path.
fn dense_path(
    model: &PlanarDrone,
    start: &Vector4<f64>,
    commands: &[Command<2>],
    m: usize,
) -> Vec<Vector2<f64>> {
    let fine = sub_model(model, m);
    let mut x = *start;
    let mut out = vec![PlanarDrone::position(&x)];
    for c in commands {
        // The command was checked against the same g Vmax: admissible for `fine` too.
        for _ in 0..m {
            x = fine.step_mean(&x, c).unwrap();
            out.push(PlanarDrone::position(&x));
        }
    }
    out
}

/// The smallest distance of any two drones over the dense samples.
fn dense_min_distance(
    model: &PlanarDrone,
    starts: &[Vector4<f64>],
    commands: &[Command<2>],
    t: usize,
    m: usize,
) -> f64 {
    let paths: Vec<_> = starts
        .iter()
        .enumerate()
        .map(|(i, s)| dense_path(model, s, &commands[i * t..(i + 1) * t], m))
        .collect();
    let mut best = f64::INFINITY;
    for i in 0..paths.len() {
        for j in i + 1..paths.len() {
            for (p, q) in paths[i].iter().zip(&paths[j]) {
                best = best.min((p - q).norm());
            }
        }
    }
    best
}

/// The smallest distance of each pair `(i, j)`, `i < j`, over the dense samples.
fn dense_pair_distances(
    model: &PlanarDrone,
    starts: &[Vector4<f64>],
    commands: &[Command<2>],
    t: usize,
    m: usize,
) -> Vec<((usize, usize), f64)> {
    let paths: Vec<_> = starts
        .iter()
        .enumerate()
        .map(|(i, s)| dense_path(model, s, &commands[i * t..(i + 1) * t], m))
        .collect();
    let mut out = Vec::new();
    for i in 0..paths.len() {
        for j in i + 1..paths.len() {
            let d = paths[i]
                .iter()
                .zip(&paths[j])
                .map(|(p, q)| (p - q).norm())
                .fold(f64::INFINITY, f64::min);
            out.push(((i, j), d));
        }
    }
    out
}

/// The negative control's check: the smallest distance at the sample instants only.
fn sampled_min_distance(
    model: &PlanarDrone,
    starts: &[Vector4<f64>],
    commands: &[Command<2>],
    t: usize,
) -> f64 {
    dense_min_distance(model, starts, commands, t, 1)
}

fn mean_states(
    model: &PlanarDrone,
    start: &Vector4<f64>,
    commands: &[Command<2>],
) -> Vec<Vector4<f64>> {
    let mut states = vec![*start; commands.len() + 1];
    model
        .mean_path_into(start, commands, &mut states[1..])
        .unwrap();
    states
}

/// A random drone of viscosity `g` (0, tiny, moderate, fast) with a random start and
/// command within its limit.
fn random_motion(rng: &mut ChaCha8Rng, g: f64) -> (PlanarDrone, Vector4<f64>, Command<2>) {
    let model = PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: g,
        vmax: 30.0,
        ..DroneParams::default()
    })
    .unwrap();
    let speed = 30.0 * rng.random::<f64>();
    let heading = std::f64::consts::TAU * rng.random::<f64>();
    let start = Vector4::new(
        40.0 * (rng.random::<f64>() - 0.5),
        40.0 * (rng.random::<f64>() - 0.5),
        speed * heading.cos(),
        speed * heading.sin(),
    );
    let bound = model.speed_limit().command_bound();
    let a = std::f64::consts::TAU * rng.random::<f64>();
    let r = bound * rng.random::<f64>();
    let command = model
        .command(Vector2::new(r * a.cos(), r * a.sin()))
        .unwrap();
    (model, start, command)
}

/// Whether a claimed minimum `[lower, upper]` is consistent with the dense samples: the
/// true minimum lies below every sample (`lower <= brute`), the attained distance is
/// within the tolerance of the samples' minimum (`upper <= brute + tol`), and the
/// samples can overshoot the true minimum by at most `slack`.
fn consistent(lower: f64, upper: f64, brute: f64, tol: f64, slack: f64) -> bool {
    lower <= brute + 1e-9 && upper <= brute + tol + 1e-9 && brute <= upper + slack
}

#[test]
fn closed_form_position_matches_the_exact_discretisation_inside_the_interval() {
    // Oracle: the Van Loan discretisation at the sub-interval tau (a matrix
    // exponential), one step from the same state and command.
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for &g in &[0.0, 1e-7, 0.5, 1.0, 3.0] {
        for _ in 0..5 {
            let (model, start, command) = random_motion(&mut rng, g);
            let motion = IntervalMotion::new(&model, &start, &command);
            for &tau in &[0.0, 1e-6, 0.13, 0.5, 0.99, 1.0] {
                let p = motion.position_at(tau);
                let want = if tau == 0.0 {
                    PlanarDrone::position(&start)
                } else {
                    let mut params = *model.params();
                    params.interval = tau;
                    let fine = PlanarDrone::new(params).unwrap();
                    PlanarDrone::position(&fine.step_mean(&start, &command).unwrap())
                };
                // Positions of O(100) m from two exact formulas: rounding only.
                assert!((p - want).norm() <= 1e-9, "g {g} tau {tau}: {p} vs {want}");
            }
        }
    }
}

#[test]
fn min_distance_brackets_dense_brute_force_sampling() {
    // 200 random pairs (equal and different viscosities, g = 0 included), each against
    // 20 000 samples of the independent sub-interval model. The samples' minimum exceeds
    // the true one by at most V h / 2 (V <= 2 * 60 m/s relative speed bound, h = 1/20000
    // s): 3 mm, plus the bracket's tolerance.
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let tol = 1e-3;
    let m = 20_000;
    let gs = [0.0, 0.5, 1.0, 2.0];
    for case in 0..200 {
        let ga = gs[case % 4];
        let gb = if case % 3 == 0 {
            gs[(case / 4) % 4]
        } else {
            ga
        };
        let (ma, sa, ua) = random_motion(&mut rng, ga);
        let (mb, sb, ub) = random_motion(&mut rng, gb);
        let pa = dense_path(&ma, &sa, &[ua], m);
        let pb = dense_path(&mb, &sb, &[ub], m);
        let brute = pa
            .iter()
            .zip(&pb)
            .map(|(p, q)| (p - q).norm())
            .fold(f64::INFINITY, f64::min);
        let (a, b) = (
            IntervalMotion::new(&ma, &sa, &ua),
            IntervalMotion::new(&mb, &sb, &ub),
        );
        let (ea, eb) = (mean_states(&ma, &sa, &[ua]), mean_states(&mb, &sb, &[ub]));
        let start = PlanarDrone::position(&ea[0]) - PlanarDrone::position(&eb[0]);
        let end = PlanarDrone::position(&ea[1]) - PlanarDrone::position(&eb[1]);
        let r = min_distance(&a, &b, 1.0, &start, &end, tol);
        assert!(r.upper - r.lower <= tol + 1e-9, "case {case}: {r:?}");
        assert!(
            consistent(r.lower, r.upper, brute, tol, 3.1e-3),
            "case {case}: {r:?} vs brute {brute}"
        );
        // The certified check agrees with the samples away from the boundary, and is
        // never wrong on the unsafe side.
        for margin in [-0.5, -0.01, 0.01, 0.5] {
            let required = brute + margin;
            let ok = clears(&a, &b, 1.0, &start, &end, required);
            if required > brute {
                assert!(
                    !ok,
                    "case {case}: clears {required} above a sampled {brute}"
                );
            } else if required < brute - 3.2e-3 {
                assert!(ok, "case {case}: fails to certify {required} below {brute}");
            }
        }
    }
}

/// Two drones that pass within 0.5 m of each other between two samples, 30 m and 8 m
/// apart at the samples.
fn crossing() -> (PlanarDrone, [Vector4<f64>; 2], Vec<Command<2>>) {
    let model = drone();
    let starts = [
        Vector4::new(-15.0, 0.0, 30.0, 0.0),
        Vector4::new(15.0, 0.5, -30.0, 0.0),
    ];
    (model, starts, vec![Command::zero(); 2])
}

#[test]
fn crossing_between_samples_is_caught_by_the_continuous_check() {
    let (model, starts, commands) = crossing();
    let brute = dense_min_distance(&model, &starts, &commands, 1, 20_000);
    assert!((brute - 0.5).abs() < 1e-3, "{brute}");
    let (ea, eb) = (
        mean_states(&model, &starts[0], &commands[..1]),
        mean_states(&model, &starts[1], &commands[1..]),
    );
    let (r, step) = closest_approach(
        (&model, &ea, &commands[..1]),
        (&model, &eb, &commands[1..]),
        1e-3,
    )
    .unwrap();
    assert_eq!(step, 0);
    assert!(consistent(r.lower, r.upper, brute, 1e-3, 2e-3), "{r:?}");
}

#[test]
fn crossing_between_samples_defeats_a_sample_instant_check() {
    // The negative control: the same claim made by a check that only looks at the
    // sample instants is inconsistent with the dense samples (it reports 8 m where the
    // drones pass at 0.5 m), so the oracle comparison above can fail.
    let (model, starts, commands) = crossing();
    let brute = dense_min_distance(&model, &starts, &commands, 1, 20_000);
    let sampled = sampled_min_distance(&model, &starts, &commands, 1);
    assert!(sampled > 7.0, "{sampled}");
    assert!(!consistent(sampled, sampled, brute, 1e-3, 2e-3));
    // And a separation of 5 m: kept at the samples, broken in between.
    assert!(sampled >= 5.0 && brute < 5.0);
}

/// Drones at rest around the target (at the origin, moving east at 6 m/s): `(distance,
/// bearing in degrees)` each.
fn ring(spec: &[(f64, f64)]) -> Vec<Gaussian<f64, 4>> {
    spec.iter()
        .map(|&(d, deg)| {
            let a = deg.to_radians();
            Gaussian::new(
                Vector4::new(d * a.cos(), d * a.sin(), 0.0, 0.0),
                Matrix4::identity(),
            )
            .unwrap()
        })
        .collect()
}

/// Geometries where the unconstrained plans bring drones together: drones in a line
/// south of the target, two close abreast, four around it, six around it (coordinate
/// ascent: 8^6 assignments).
fn geometries() -> Vec<(Vec<Gaussian<f64, 4>>, usize)> {
    vec![
        (ring(&[(20.0, -90.0), (70.0, -90.0), (130.0, -90.0)]), 6),
        (ring(&[(60.0, -95.0), (60.0, -80.0)]), 6),
        (
            ring(&[(50.0, -90.0), (60.0, 0.0), (80.0, 90.0), (70.0, 180.0)]),
            5,
        ),
        (
            ring(&[
                (40.0, -90.0),
                (60.0, -60.0),
                (80.0, -30.0),
                (55.0, 30.0),
                (90.0, 120.0),
                (45.0, 200.0),
            ]),
            8,
        ),
    ]
}

#[test]
fn planned_paths_keep_the_separation_at_every_instant_by_dense_sampling() {
    // For every geometry and 2 seeds: the plan of the whole planner with a separation of
    // 15 m keeps every pair >= 15 m at every one of DENSE samples per interval (the
    // independent oracle), while the plan without it breaks 15 m somewhere (so the
    // constraint binds and the check has something to catch). The samples' minimum
    // bounds the true one from above, so a plan that dips below 15 m between samples by
    // more than V h / 2 = 0.15 m is caught; the planner's own certificate
    // (`closest_approach().lower >= 15`) is the exact statement.
    let model = drone();
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let sep = 15.0;
    let mut bound = 0;
    for (g, (starts, t)) in geometries().into_iter().enumerate() {
        let fc = forecast(t);
        let means: Vec<_> = starts.iter().map(|s| s.mean).collect();
        for seed in [3u64, 4] {
            let base = Problem::new(std::slice::from_ref(&model), &starts, &fc, t, &utility)
                .unwrap()
                .with_evaluation(evaluation(200))
                .unwrap();
            let free = SeedAndClimb::default()
                .plan(&base, &mut ChaCha8Rng::seed_from_u64(seed))
                .unwrap();
            if dense_min_distance(&model, &means, free.all_commands(), t, DENSE) < sep {
                bound += 1;
            }
            let problem = base.with_separation(sep).unwrap();
            let plan = SeedAndClimb::default()
                .plan(&problem, &mut ChaCha8Rng::seed_from_u64(seed))
                .unwrap();
            let dense = dense_min_distance(&model, &means, plan.all_commands(), t, DENSE);
            assert!(dense >= sep - 1e-9, "geometry {g} seed {seed}: {dense}");
            let closest = plan.closest_approach().unwrap();
            assert!(
                closest.lower >= sep,
                "geometry {g} seed {seed}: {closest:?}"
            );
            // The attained distance is within the bracket's tolerance of the true minimum,
            // which the samples bound from above.
            assert!(
                closest.distance <= dense + ClosestApproach::TOLERANCE + 1e-9,
                "{closest:?} vs {dense}"
            );
            if g == 3 {
                assert!(matches!(
                    plan.seed_search(),
                    Some(SeedSearch::CoordinateAscent { .. })
                ));
            }
        }
    }
    // The unconstrained plans of most cases break the separation (the test has teeth).
    assert!(bound >= 4, "only {bound} unconstrained plans break 15 m");
}

#[test]
fn separated_plans_still_surveil_the_target() {
    // The stations cost little: the drones that meet the target take distinct stations
    // a few metres off it, so the plan keeps most of the unconstrained value.
    let model = drone();
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let (starts, t) = geometries().swap_remove(0);
    let fc = forecast(t);
    let base = Problem::new(std::slice::from_ref(&model), &starts, &fc, t, &utility)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let free = SeedAndClimb::default()
        .plan(&base, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    let problem = base.with_separation(10.0).unwrap();
    let plan = SeedAndClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(5))
        .unwrap();
    assert!(
        plan.expected().mean >= 0.8 * free.expected().mean,
        "{} vs {}",
        plan.expected().mean,
        free.expected().mean
    );
}

#[test]
fn the_hill_climb_alone_keeps_the_separation_of_its_start() {
    let model = drone();
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let (starts, t) = geometries().swap_remove(1);
    let fc = forecast(t);
    let means: Vec<_> = starts.iter().map(|s| s.mean).collect();
    let problem = Problem::new(std::slice::from_ref(&model), &starts, &fc, t, &utility)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap()
        .with_separation(12.0)
        .unwrap();
    let plan = HillClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(6))
        .unwrap();
    assert!(dense_min_distance(&model, &means, plan.all_commands(), t, DENSE) >= 12.0);
    assert!(plan.closest_approach().unwrap().lower >= 12.0);
}

#[test]
fn receding_horizon_plans_keep_the_separation() {
    // Six intervals of the closed loop with the true drones perturbed by execution
    // noise: every plan is separated at every instant (the pairs held to 12 m, or to
    // half their distance if noise brought them closer).
    let model = drone();
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let starts = ring(&[(30.0, -90.0), (45.0, -70.0), (60.0, -110.0)]);
    let settings = RecedingSettings {
        horizon: 5,
        evaluation: evaluation(100),
        separation: Some(12.0),
        ..RecedingSettings::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut truth: Vec<Vector4<f64>> = starts.iter().map(|s| s.mean).collect();
    let mut target = common::target_now().mean;
    let mut control = RecedingHorizon::start(
        SeedAndClimb::default(),
        utility,
        Models {
            target: common::target_model(),
            drones: vec![model.clone()],
        },
        Beliefs {
            target: common::target_now(),
            drones: starts.clone(),
        },
        settings,
        &mut rng,
    )
    .unwrap();
    for _ in 0..6 {
        let plan = control.plan().unwrap();
        let c = plan.closest_approach().unwrap();
        let means: Vec<_> = control.beliefs().drones.iter().map(|b| b.mean).collect();
        for ((i, j), dense) in dense_pair_distances(&model, &means, plan.all_commands(), 5, 100) {
            let required = drive_apart_bound(&means[i], &means[j], 12.0, 5);
            assert!(
                dense >= required - 1e-9,
                "pair {i} {j}: {dense} < {required}"
            );
            assert!(dense >= c.lower - 1e-9, "{dense} vs {c:?}");
        }
        let commands = control.decision().commands.clone();
        for (x, u) in truth.iter_mut().zip(&commands) {
            *x = model.step_mean(x, u).unwrap() + Vector4::new(0.3, -0.2, 0.0, 0.0);
        }
        target = common::target_model().transition() * target;
        let fixes: Vec<Fix<f64, 2>> = truth
            .iter()
            .map(|x| Fix::full(PlanarDrone::position(x)))
            .collect();
        let tfix = Fix::full(Vector2::new(target[0], target[1]));
        control.step(&tfix, &fixes, &mut rng).unwrap();
    }
}

#[test]
fn negative_or_non_finite_separation_is_rejected() {
    let model = drone();
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let starts = ring(&[(20.0, -90.0), (70.0, -90.0)]);
    let fc = forecast(4);
    let problem = Problem::new(std::slice::from_ref(&model), &starts, &fc, 4, &utility).unwrap();
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            problem.with_separation(bad),
            Err(Error::InvalidSetting {
                name: "separation",
                ..
            })
        ));
    }
    let settings = RecedingSettings {
        separation: Some(-3.0),
        ..RecedingSettings::default()
    };
    assert!(matches!(
        settings.validate(),
        Err(Error::InvalidSetting {
            name: "separation",
            ..
        })
    ));
}

#[test]
fn drones_starting_closer_than_the_separation_are_named() {
    let model = drone();
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    // Drones 1 and 2 are 8 m apart; 0 is far from both.
    let starts = ring(&[(100.0, 0.0), (50.0, -90.0), (58.0, -90.0)]);
    let fc = forecast(4);
    let problem = Problem::new(std::slice::from_ref(&model), &starts, &fc, 4, &utility).unwrap();
    match problem.with_separation(10.0) {
        Err(Error::DronesTooClose {
            first: 1,
            second: 2,
            distance,
            separation,
        }) => {
            assert!((distance - 8.0).abs() < 1e-9);
            assert_eq!(separation, 10.0);
        }
        other => panic!("{other:?}"),
    }
    // At 8 m exactly they are far enough.
    assert!(problem.with_separation(8.0).is_ok());
}

/// The closed loop from two drones 14 m apart (separation 12 m; a start closer is bad
/// input), the execution noise pushing them together (drone 0 by +0.6 m east per step,
/// drone 1 by -0.6 m: different offsets, so their distance changes between re-plans and
/// drops below the separation, where the relaxed bound applies): each
/// executed plan keeps, at every instant by the dense oracle (100 sub-steps per
/// interval), the bound it was planned with, `min(s, 0.5 d0)` with `d0` the pair's
/// distance at that re-plan. The pair's distance at each re-plan is printed (the
/// question whether it shrinks re-plan after re-plan; docs/model/planner.md).
#[test]
fn a_too_close_pair_keeps_its_relaxed_bound_in_the_closed_loop() {
    let model = drone();
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let starts = vec![
        Gaussian::new(Vector4::new(0.0, -60.0, 0.0, 0.0), Matrix4::identity()).unwrap(),
        Gaussian::new(Vector4::new(14.0, -60.0, 0.0, 0.0), Matrix4::identity()).unwrap(),
    ];
    let sep = 12.0;
    let settings = RecedingSettings {
        horizon: 5,
        evaluation: evaluation(100),
        separation: Some(sep),
        ..RecedingSettings::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut truth: Vec<Vector4<f64>> = starts.iter().map(|s| s.mean).collect();
    let mut target = common::target_now().mean;
    let mut control = RecedingHorizon::start(
        SeedAndClimb::default(),
        utility,
        Models {
            target: common::target_model(),
            drones: vec![model.clone()],
        },
        Beliefs {
            target: common::target_now(),
            drones: starts.clone(),
        },
        settings,
        &mut rng,
    )
    .unwrap();
    let offsets = [
        Vector4::new(0.6, 0.0, 0.0, 0.0),
        Vector4::new(-0.6, 0.0, 0.0, 0.0),
    ];
    let mut d0s = Vec::new();
    let mut planned = Vec::new();
    for _ in 0..10 {
        let plan = control.plan().unwrap();
        let means: Vec<_> = control.beliefs().drones.iter().map(|b| b.mean).collect();
        let d0 = (PlanarDrone::position(&means[0]) - PlanarDrone::position(&means[1])).norm();
        // The documented rule (`SeparationRecovery::DriveApart`, the default): a pair
        // closer than `s` is held to `min(s, L_k)` over interval `k`, every other pair to
        // `s` (the old code's `min(s, 0.5 d0)` also halved pairs between `s` and `2 s`:
        // at d0 = 13.4 m it planned them 9.9 m apart).
        let required = drive_apart_bound(&means[0], &means[1], sep, 5);
        let dense = dense_pair_distances(&model, &means, plan.all_commands(), 5, 100)[0].1;
        // The sampled minimum of the escape's distance is above the exact one by O(h²).
        assert!(dense >= required - 1e-3, "d0 {d0}: {dense} < {required}");
        d0s.push(d0);
        planned.push(dense);
        let commands = control.decision().commands.clone();
        for ((x, u), o) in truth.iter_mut().zip(&commands).zip(&offsets) {
            *x = model.step_mean(x, u).unwrap() + o;
        }
        target = common::target_model().transition() * target;
        let fixes: Vec<Fix<f64, 2>> = truth
            .iter()
            .map(|x| Fix::full(PlanarDrone::position(x)))
            .collect();
        let tfix = Fix::full(Vector2::new(target[0], target[1]));
        control.step(&tfix, &fixes, &mut rng).unwrap();
    }
    eprintln!("pair distance at each re-plan: {d0s:.2?}");
    eprintln!("planned least distance:        {planned:.2?}");
}

/// The distances of drones 0 and 1 at the `T m + 1` dense samples of a plan (the
/// sub-interval oracle).
fn dense_pair_track(
    model: &PlanarDrone,
    starts: &[Vector4<f64>],
    commands: &[Command<2>],
    t: usize,
    m: usize,
) -> Vec<f64> {
    let a = dense_path(model, &starts[0], &commands[..t], m);
    let b = dense_path(model, &starts[1], &commands[t..2 * t], m);
    a.iter().zip(&b).map(|(p, q)| (p - q).norm()).collect()
}

/// What one closed loop of [`recovery_run`] showed from the first re-plan at which the
/// pair's estimates are closer than the separation.
#[derive(Debug)]
struct Recovery {
    /// The pair's estimated distance at that re-plan, metres.
    d_in: f64,
    /// The margin derived for it, `α(D) (max(0, -x_0) + max(0, x_1))`, metres.
    margin: f64,
    /// The derived number of re-plans `K` after which the pair is `s` apart.
    bound: usize,
    /// The least planned distance of every plan from that re-plan on (dense oracle).
    least: Vec<f64>,
    /// The least planned distance of that re-plan's plan from step `K` on.
    least_after_bound: f64,
    /// The pair's estimated distance at each re-plan from that one on.
    d0s: Vec<f64>,
}

impl Recovery {
    /// The claim: no planned instant below the start value less the margin, the
    /// plan at least `s` apart from step `K` on, and the pair `s` apart at re-plan `K`.
    fn holds(&self, sep: f64) -> bool {
        // The rule's own slack is 1e-6 (1 + d0) m.
        let tol = 1e-4;
        self.least
            .iter()
            .all(|&d| d >= self.d_in - self.margin - tol)
            && self.least_after_bound >= sep - tol
            && self.d0s.get(self.bound).is_some_and(|&d| d >= sep - tol)
    }
}

/// A closed loop of two drones 14 m apart (separation 12 m, `T = 5`) whose fixes push
/// their estimates together (drone 0's fix `push` metres east of where the centre
/// predicts it, drone 1's `push` west) until the estimates are closer than `s - 1.5` m;
/// from then on every fix is exactly the predicted position, so each plan's first
/// command is executed without noise (a Kalman update with zero innovation leaves the
/// mean where it was predicted).
///
/// The derived bound (`SeparationRecovery::DriveApart`): with `x_0`, `x_1` the drones'
/// velocities along `ê` (from drone 1 to drone 0) and `c = max(0, -x_0) + max(0, x_1)`,
/// over interval `k` the plan keeps the pair at least
/// `min(s, d_in - α((k+1) D) c + a β(k D))` apart (`a = g Vmax`, `α(t) = 1 - e^{-t}`,
/// `β(t) = t - α(t)` at `g = 1`), and at least `d_in - α(D) c` over the first one; so
/// from interval `K`, the least `k >= 1` with `d_in - α((k+1) D) c + a β(k D) >= s`, on,
/// at least `s`, and, executed without noise, the pair is `s` apart at the `K`-th re-plan.
fn recovery_run(
    vmax: f64,
    south: f64,
    recovery: planner::SeparationRecovery,
    push: f64,
) -> Recovery {
    let model = PlanarDrone::new(DroneParams {
        vmax,
        ..*drone().params()
    })
    .unwrap();
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let starts = vec![
        Gaussian::new(Vector4::new(0.0, -south, 0.0, 0.0), Matrix4::identity()).unwrap(),
        Gaussian::new(Vector4::new(14.0, -south, 0.0, 0.0), Matrix4::identity()).unwrap(),
    ];
    let (sep, t) = (12.0, 5);
    let settings = RecedingSettings {
        horizon: t,
        evaluation: evaluation(100),
        separation: Some(sep),
        recovery,
        ..RecedingSettings::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut target = common::target_now().mean;
    let mut control = RecedingHorizon::start(
        SeedAndClimb::default(),
        utility,
        Models {
            target: common::target_model(),
            drones: vec![model.clone()],
        },
        Beliefs {
            target: common::target_now(),
            drones: starts,
        },
        settings,
        &mut rng,
    )
    .unwrap();
    let (g, d) = (model.params().viscosity, model.interval());
    assert_eq!((g, d), (1.0, 1.0));
    let alpha = |t: f64| 1.0 - (-t).exp();
    let beta = |t: f64| t - alpha(t);
    let a = g * vmax;
    let mut out: Option<Recovery> = None;
    let mut pushing = true;
    for _ in 0..12 {
        let means: Vec<Vector4<f64>> = control.beliefs().drones.iter().map(|b| b.mean).collect();
        let rel = PlanarDrone::position(&means[0]) - PlanarDrone::position(&means[1]);
        let d0 = rel.norm();
        let plan = control.plan().unwrap();
        let track = dense_pair_track(&model, &means, plan.all_commands(), t, 100);
        let least = track.iter().copied().fold(f64::INFINITY, f64::min);
        if out.is_none() && d0 < sep - 1.5 {
            pushing = false;
            let e = rel / d0;
            let (x0, x1) = (
                PlanarDrone::velocity(&means[0]).dot(&e),
                PlanarDrone::velocity(&means[1]).dot(&e),
            );
            let c = (-x0).max(0.0) + x1.max(0.0);
            let bound = (1..=t)
                .find(|&k| d0 - alpha((k + 1) as f64 * d) * c + a * beta(k as f64 * d) >= sep)
                .expect("s reachable within the horizon");
            out = Some(Recovery {
                d_in: d0,
                margin: alpha(d) * c,
                bound,
                least: Vec::new(),
                least_after_bound: track[bound * 100..]
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min),
                d0s: Vec::new(),
            });
        }
        if let Some(r) = out.as_mut() {
            r.least.push(least);
            r.d0s.push(d0);
        }
        let commands = control.decision().commands.clone();
        let offsets = [Vector2::new(push, 0.0), Vector2::new(-push, 0.0)];
        let fixes: Vec<Fix<f64, 2>> = means
            .iter()
            .zip(&commands)
            .zip(&offsets)
            .map(|((x, u), o)| {
                let p = PlanarDrone::position(&model.step_mean(x, u).unwrap());
                Fix::full(if pushing { p + o } else { p })
            })
            .collect();
        target = common::target_model().transition() * target;
        let tfix = Fix::full(Vector2::new(target[0], target[1]));
        control.step(&tfix, &fixes, &mut rng).unwrap();
    }
    out.expect("the push brought the pair inside the separation")
}

/// Issue 15: a pair that noise brought inside the separation at a re-plan is driven
/// apart. Dense oracle (100 sub-steps per interval, an independent discretisation):
/// from that re-plan on no planned instant is closer than the start value less the
/// momentum margin `α(D) c`, the first such plan is `s` apart from step `K` on, and the
/// pair is `s` apart at the `K`-th re-plan, `K` derived in [`recovery_run`] from the
/// closed form of the reference escape (it is 1 for the fast drone, 2-3 for the slow
/// one). Two drones: fast (`Vmax` 30 m/s) and slow (`Vmax` 5 m/s).
///
/// Negative control: the old rule (half the present distance over the whole plan) on
/// the same loops fails the claim: nothing makes the planner open the pair.
#[test]
fn a_pair_pushed_inside_the_separation_is_driven_apart_within_the_derived_replans() {
    use planner::SeparationRecovery::{DriveApart, HalfDistance};
    let sep = 12.0;
    // (Vmax, metres south of the target, fix push in metres, whether the old rule must
    // fail): near the target the fast pair is separated by the seed's stations within a
    // re-plan under either rule, so only the slow pair discriminates. The fast pair's
    // fixes are pushed 10 m (5 m before 2026-12-18: the exact minimum of the escape's
    // distance holds a pair inside `s` closer to where it is, and 5 m pushes no longer
    // bring it 1.5 m inside).
    for (vmax, south, push, control_fails) in [(30.0, 60.0, 10.0, false), (5.0, 60.0, 5.0, true)] {
        let r = recovery_run(vmax, south, DriveApart, push);
        eprintln!("Vmax {vmax}, drive apart: {r:.3?}");
        assert!(r.holds(sep), "Vmax {vmax}: {r:?}");
        let old = recovery_run(vmax, south, HalfDistance, push);
        eprintln!("Vmax {vmax}, half distance: {old:.3?}");
        if control_fails {
            assert!(!old.holds(sep), "Vmax {vmax}: the old rule passed: {old:?}");
        }
    }
}

/// The least bound over the `t` intervals of a plan that
/// `SeparationRecovery::DriveApart` holds a pair of drones `d0 < s` apart to (the least of
/// [`drive_apart_bounds`]); `s` for a pair at least `s` apart.
fn drive_apart_bound(xi: &Vector4<f64>, xj: &Vector4<f64>, s: f64, t: usize) -> f64 {
    if (PlanarDrone::position(xi) - PlanarDrone::position(xj)).norm() >= s {
        return s;
    }
    drive_apart_bounds(xi, xj, s, t)
        .into_iter()
        .fold(s, f64::min)
}

/// `min(s, min ρ)` over each of the `t` intervals, less the rule's slack: the bound
/// `SeparationRecovery::DriveApart` holds a pair to, with `ρ(t)` its reference escape's
/// distance along the pair's axis (`planner::separation`'s docs: both drones pushed
/// apart at half the command bound `a = g Vmax`) sampled at 2 000 instants per interval
/// for the tests' drone (`g = 1`, `Vmax = 30`, `D = 1`), not minimised in closed form.
fn drive_apart_bounds(xi: &Vector4<f64>, xj: &Vector4<f64>, s: f64, t: usize) -> Vec<f64> {
    let (g, a, dt) = (1.0_f64, 30.0_f64, 1.0_f64);
    let rel = PlanarDrone::position(xi) - PlanarDrone::position(xj);
    let d0 = rel.norm();
    let e = rel / d0;
    let (ui, uj) = (
        PlanarDrone::velocity(xi).dot(&e),
        PlanarDrone::velocity(xj).dot(&e),
    );
    let alpha = |t: f64| (1.0 - (-g * t).exp()) / g;
    let beta = |t: f64| (t - alpha(t)) / g;
    let rho = |t: f64| d0 + alpha(t) * (ui - uj) + beta(t) * a;
    let n = 2000;
    (0..t)
        .map(|k| {
            let least = (0..=n)
                .map(|m| rho((k as f64 + m as f64 / n as f64) * dt))
                .fold(f64::INFINITY, f64::min);
            (least.min(s) - 1e-6 * (1.0 + d0)).max(0.0)
        })
        .collect()
}

/// The least distance of drones `i` and `j` over each interval of a plan by the dense
/// oracle (`m` sub-steps per interval, both ends included).
fn dense_per_interval(
    model: &PlanarDrone,
    starts: &[Vector4<f64>],
    commands: &[Command<2>],
    (i, j): (usize, usize),
    t: usize,
    m: usize,
) -> Vec<f64> {
    let a = dense_path(model, &starts[i], &commands[i * t..(i + 1) * t], m);
    let b = dense_path(model, &starts[j], &commands[j * t..(j + 1) * t], m);
    (0..t)
        .map(|k| {
            (k * m..=(k + 1) * m)
                .map(|n| (a[n] - b[n]).norm())
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

/// Issue 15, the closed loop's `NoSeparatedPlan`: execution noise can leave two drones
/// just outside the separation on a course that no command separates in time (here
/// 13 m apart, `s` = 12 m, closing at 16 m/s: even both pushed apart at the full command
/// bound they pass within 11.2 m). Held to `s`, as every pair at least `s` apart was,
/// no plan exists: the re-plan stopped the mission (the negative control below is that
/// problem, and it still fails). With `Problem::with_converging_pairs_relaxed` (what
/// the receding horizon re-plans with after such a failure) the pair is held to the
/// recovering bound `min(s, L_k)` of `SeparationRecovery::DriveApart`, recomputed here
/// from its derivation per interval, and the dense oracle (400 sub-steps per interval,
/// an independent discretisation) shows every interval of the plan keeps it; a third
/// drone 13 m from the first but at rest, and a pair that is not closing, stay held to
/// `s` (relaxing every pair would pass the first check and fail this one).
#[test]
fn a_pair_closing_just_outside_the_separation_is_relaxed_only_as_far_as_needed() {
    let model = drone();
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let (s, t) = (12.0, 5);
    let starts = vec![
        // Drones 0 and 1 head at each other at 8 m/s each.
        Gaussian::new(Vector4::new(0.0, -60.0, 8.0, 0.0), Matrix4::identity()).unwrap(),
        Gaussian::new(Vector4::new(13.0, -60.0, -8.0, 0.0), Matrix4::identity()).unwrap(),
        // Drone 2, 13 m south of drone 0, at rest.
        Gaussian::new(Vector4::new(0.0, -73.0, 0.0, 0.0), Matrix4::identity()).unwrap(),
    ];
    let means: Vec<_> = starts.iter().map(|g| g.mean).collect();
    let fc = forecast(t);
    let problem = || {
        Problem::new(std::slice::from_ref(&model), &starts, &fc, t, &utility)
            .unwrap()
            .with_evaluation(evaluation(100))
            .unwrap()
            .with_separation_recovering(s)
            .unwrap()
    };
    // The physics: the dense least distance of the pair under the strongest escape
    // (both pushed straight apart at g Vmax over the first interval) is under s.
    let push = |x: f64| model.clamped_command(Vector2::new(x, 0.0)).unwrap();
    let mut escape = vec![Command::zero(); 3 * t];
    escape[..t].fill(push(-30.0));
    escape[t..2 * t].fill(push(30.0));
    let least = dense_per_interval(&model, &means, &escape, (0, 1), t, DENSE)[0];
    assert!(least < s - 0.5, "the full escape keeps {least} m");

    // Negative control: held to s, no plan (the mission stopped here).
    match SeedAndClimb::default().plan(&problem(), &mut ChaCha8Rng::seed_from_u64(4)) {
        Err(Error::NoSeparatedPlan { first, second, .. }) => assert_eq!((first, second), (0, 1)),
        other => panic!("the strict problem planned: {other:?}"),
    }

    let relaxed = problem().with_converging_pairs_relaxed();
    let plan = SeedAndClimb::default()
        .plan(&relaxed, &mut ChaCha8Rng::seed_from_u64(4))
        .unwrap();
    let c = plan.all_commands();
    let bounds = drive_apart_bounds(&means[0], &means[1], s, t);
    let dense = dense_per_interval(&model, &means, c, (0, 1), t, DENSE);
    eprintln!("closing pair: bound {bounds:.2?}, planned {dense:.2?}");
    for k in 0..t {
        // The sampled minimum is above the exact one by O(h²): 1e-3 m.
        assert!(
            dense[k] >= bounds[k] - 1e-3,
            "interval {k}: {dense:?} < {bounds:?}"
        );
    }
    // Relaxed over the first interval only as far as the rule's bound (9.8 m: the
    // escape's least distance, not the 2.9 m of bounding the interval as one piece),
    // and held to s where the escape reaches it.
    assert!(
        bounds[0] > 9.5 && bounds[0] < s && bounds[t - 1] > s - 1e-3,
        "{bounds:?}"
    );
    // The pairs that are not closing are held to s at every instant.
    for pair in [(0, 2), (1, 2)] {
        let d = dense_per_interval(&model, &means, c, pair, t, DENSE);
        let least = d.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(least >= s, "pair {pair:?}: {d:?}");
    }
    // The relaxation leaves a pair that is not closing at s: the same three drones with
    // drones 0 and 1 at rest plan exactly as the strict problem.
    let mut still = starts.clone();
    for g in &mut still {
        g.mean[2] = 0.0;
        g.mean[3] = 0.0;
    }
    let strict = Problem::new(std::slice::from_ref(&model), &still, &fc, t, &utility)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap()
        .with_separation_recovering(s)
        .unwrap();
    let a = SeedAndClimb::default()
        .plan(&strict, &mut ChaCha8Rng::seed_from_u64(4))
        .unwrap();
    let b = SeedAndClimb::default()
        .plan(
            &strict.with_converging_pairs_relaxed(),
            &mut ChaCha8Rng::seed_from_u64(4),
        )
        .unwrap();
    assert_eq!(a.all_commands(), b.all_commands());
}

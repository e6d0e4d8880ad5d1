//! The go-around repair in a maze of zones: the visibility-graph search against a grid
//! shortest-path search (the brute-force oracle of reachability) and a dense-sampling
//! check of every planned path (independent of the planner's exact arc test); the
//! corner-only repair (`SeedSettings::maze_repair = false`, the repair before the maze
//! search) is the negative control, and a truly enclosed target the control that
//! "unreachable" still means unreachable.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::collections::VecDeque;

use common::*;
use nalgebra::{Matrix4, Vector2, Vector4};
use planner::{
    HeuristicSeed, NoFlyZone, NoFlyZones, Plan, Planner, PlanningScenarios, Problem,
    RendezvousStatus, SeedAndClimb, SeedSettings,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, DroneParams, PlanarDrone};
use track_core::Gaussian;
use utility::{ClosestDrone, Kernel};

const T: usize = 12;

/// Closed axis-aligned rectangles `[x0, x1] x [y0, y1]`, each a zone.
type Rect = [f64; 4];

fn zones(rects: &[Rect]) -> NoFlyZones {
    NoFlyZones::from_zones(
        rects
            .iter()
            .enumerate()
            .map(|(k, r)| {
                NoFlyZone::new(
                    format!("wall {k}"),
                    &[[r[0], r[2]], [r[1], r[2]], [r[1], r[3]], [r[0], r[3]]],
                )
                .unwrap()
            })
            .collect(),
    )
    .unwrap()
}

fn rect_distance(rects: &[Rect], p: &Vector2<f64>) -> f64 {
    rects
        .iter()
        .map(|r| {
            let dx = (r[0] - p.x).max(0.0).max(p.x - r[1]);
            let dy = (r[2] - p.y).max(0.0).max(p.y - r[3]);
            (dx * dx + dy * dy).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The zig-zag maze between a drone at `(0, -170)` and the target's path (east from the
/// origin): wall A (y in [-130, -120]) open only at its east end (x > 20), wall B (y in
/// [-70, -60]) only at its west end (x < -20); both 400 m long, so going around their far
/// ends is out of reach within the horizon (Vmax 30 m/s, 12 s).
fn maze() -> Vec<Rect> {
    vec![[-380.0, 20.0, -130.0, -120.0], [-20.0, 380.0, -70.0, -60.0]]
}

/// A closed box of four walls around the target's whole forecast path (the box only: the
/// maze's walls A and B are not in it).
fn enclosed() -> Vec<Rect> {
    vec![
        [-40.0, 140.0, -50.0, -40.0],
        [-40.0, 140.0, 40.0, 50.0],
        [-50.0, -40.0, -50.0, 50.0],
        [140.0, 150.0, -50.0, 50.0],
    ]
}

/// The grid oracle: a shortest-path search (FIFO label correcting, exact on the grid) over
/// the points of a 2 m grid in `[-400, 400]²`
/// farther than `sqrt(2)` m from every rectangle, 8-neighbours (every segment between two
/// such neighbours, at most `2 sqrt(2)` m long, keeps out: its points are within
/// `sqrt(2)` m of an end). Returns the length of the shortest grid path from `from` to
/// the grid point nearest `to`, `None` when there is none (a free path of the grid is a
/// free path of the plane; the converse holds for passages wider than the grid's
/// clearance, as here).
fn grid_path_length(rects: &[Rect], from: Vector2<f64>, to: Vector2<f64>) -> Option<f64> {
    let (h, lo, n) = (2.0, -400.0, 401usize);
    let at = |i: usize, j: usize| Vector2::new(lo + h * i as f64, lo + h * j as f64);
    let index = |p: Vector2<f64>| {
        (
            ((p.x - lo) / h).round() as usize,
            ((p.y - lo) / h).round() as usize,
        )
    };
    let free = |i: usize, j: usize| rect_distance(rects, &at(i, j)) > h / 2f64.sqrt() * 1.01;
    let (s, g) = (index(from), index(to));
    if !free(s.0, s.1) || !free(g.0, g.1) {
        return None;
    }
    // Label correcting: a point is re-queued whenever its length improves, so the
    // lengths are the grid's shortest when the queue empties.
    let mut dist = vec![f64::INFINITY; n * n];
    dist[s.0 * n + s.1] = 0.0;
    let mut queue = VecDeque::from([s]);
    while let Some((i, j)) = queue.pop_front() {
        let d = dist[i * n + j];
        for (di, dj) in [
            (-1i64, 0i64),
            (1, 0),
            (0, -1),
            (0, 1),
            (-1, -1),
            (-1, 1),
            (1, -1),
            (1, 1),
        ] {
            let (a, b) = (i as i64 + di, j as i64 + dj);
            if a < 0 || b < 0 || a >= n as i64 || b >= n as i64 {
                continue;
            }
            let (a, b) = (a as usize, b as usize);
            let step = if di != 0 && dj != 0 {
                h * 2f64.sqrt()
            } else {
                h
            };
            if d + step < dist[a * n + b] && free(a, b) {
                dist[a * n + b] = d + step;
                queue.push_back((a, b));
            }
        }
    }
    let d = dist[g.0 * n + g.1];
    d.is_finite().then_some(d)
}

/// Dense positions of the noise-free path: the same dynamics discretised at 1/200 of the
/// interval (swarm-dyn's Van Loan discretisation, not the closed form under test).
fn dense_path(p: DroneParams, start: &Vector4<f64>, commands: &[Command<2>]) -> Vec<Vector2<f64>> {
    let n = 200;
    let fine = PlanarDrone::new(DroneParams {
        interval: p.interval / n as f64,
        ..p
    })
    .unwrap();
    let mut x = *start;
    let mut out = vec![Vector2::new(x[0], x[1])];
    for c in commands {
        for _ in 0..n {
            x = fine.step_mean(&x, c).unwrap();
            out.push(Vector2::new(x[0], x[1]));
        }
    }
    out
}

struct Case {
    models: [PlanarDrone; 1],
    starts: Vec<Gaussian<f64, 4>>,
    forecast: track_core::Forecast<f64, 4>,
    utility: ClosestDrone,
}

fn case() -> Case {
    Case {
        models: [drone()],
        starts: vec![
            Gaussian::new(Vector4::new(0.0, -170.0, 0.0, 0.0), Matrix4::identity()).unwrap(),
        ],
        forecast: forecast(T),
        utility: ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
    }
}

fn plan_with<Pl: Planner<4, 2>>(c: &Case, z: &NoFlyZones, planner: &Pl) -> Plan<2> {
    let problem = Problem::new(&c.models, &c.starts, &c.forecast, T, &c.utility)
        .unwrap()
        .with_evaluation(evaluation(100))
        .unwrap()
        .with_no_fly(z)
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    planner
        .plan_on(&problem, &scenarios, &mut rng, &mut planner::NoObserver)
        .unwrap()
}

fn seed(maze_repair: bool) -> HeuristicSeed {
    HeuristicSeed::new(SeedSettings {
        maze_repair,
        ..SeedSettings::default()
    })
    .unwrap()
}

/// The least distance of the plan's mean path to the target's forecast mean.
fn closest(plan: &Plan<2>) -> f64 {
    plan.mean_path(0)
        .iter()
        .zip(plan.target_means())
        .map(|(a, b)| (a - b).norm())
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_maze_rendezvous_is_found_where_the_corner_repair_says_unreachable() {
    let c = case();
    let rects = maze();
    let z = zones(&rects);
    let start = Vector2::new(0.0, -170.0);
    let target_end = c.forecast.means().nth(T - 1).unwrap();
    // The oracle: the grid finds a path to the last rendezvous point, short enough to fly.
    let len = grid_path_length(&rects, start, Vector2::new(target_end[0], target_end[1]))
        .expect("the grid oracle finds a path through the maze");
    eprintln!("grid path length {len:.1} m");
    assert!(len < 30.0 * T as f64, "{len}");
    // The negative control: the corner-only repair finds no path that meets the target:
    // its plan never comes within 50 m of it. (Its one-corner candidates are kept
    // whatever their miss; one that stops short is labelled `NearestApproach`, checked
    // against a dense rollout in the label test below.)
    let old = plan_with(&c, &z, &seed(false));
    let old_status = old.rendezvous_status().unwrap();
    eprintln!(
        "corner repair: {old_status:?}, closest {:.1} m",
        closest(&old)
    );
    assert!(closest(&old) > 50.0, "{}", closest(&old));
    // The maze repair: the target met, no zone entered at any instant (the planner's
    // exact check and the dense oracle). (The seed's status is that of the assigned
    // step; an unreachable step flies the nearest reachable step's set, so the assigned
    // step may be labelled unreachable while the drone flies the maze path.)
    for plan in [
        plan_with(&c, &z, &seed(true)),
        plan_with(&c, &z, &SeedAndClimb::default()),
    ] {
        let status = plan.rendezvous_status().unwrap();
        eprintln!("maze repair: {status:?}, closest {:.1} m", closest(&plan));
        assert!(
            plan.zone_violations().is_empty(),
            "{:?}",
            plan.zone_violations()
        );
        let path = dense_path(*c.models[0].params(), &c.starts[0].mean, plan.commands(0));
        let least = path
            .iter()
            .map(|q| rect_distance(&rects, q))
            .fold(f64::INFINITY, f64::min);
        assert!(least > 0.0, "the dense path touches a wall ({least} m)");
        assert!(closest(&plan) < 15.0, "closest {}", closest(&plan));
    }
}

#[test]
fn a_truly_enclosed_target_is_still_unreachable() {
    let c = case();
    let rects = enclosed();
    let z = zones(&rects);
    let start = Vector2::new(0.0, -170.0);
    // The oracle: no grid path to any of the target's forecast points (all inside the box).
    for p in c.forecast.means().take(T) {
        assert_eq!(
            grid_path_length(&rects, start, Vector2::new(p[0], p[1])),
            None,
            "{p:?}"
        );
    }
    // The maze search claims no path and the label says so, the plan keeps out of the
    // walls and never reaches the target (the box keeps every admissible path at least
    // 40 m from the target's forecast path).
    for plan in [
        plan_with(&c, &z, &seed(true)),
        plan_with(&c, &z, &SeedAndClimb::default()),
    ] {
        let status = plan.rendezvous_status().unwrap();
        eprintln!("enclosed: {status:?}, closest {:.1} m", closest(&plan));
        // The label: not reachable (a one-corner set that stops short reads
        // `NearestApproach`; before, it read `Repaired { waypoints: 1 }`).
        assert!(!status[0].is_reachable(), "{status:?}");
        assert!(plan.zone_violations().is_empty());
        assert!(closest(&plan) > 35.0, "{}", closest(&plan));
    }
    // Control of the oracle: with the box's north wall removed the grid finds a path.
    let open: Vec<Rect> = rects.iter().copied().filter(|r| r[2] != 40.0).collect();
    let p = c.forecast.means().nth(T - 1).unwrap();
    assert!(grid_path_length(&open, start, Vector2::new(p[0], p[1])).is_some());
}

/// The independent verdict on drone `i`'s seed set: whether its dense path (1/200 of the
/// interval, not the planner's closed-form rollout) at its assigned rendezvous step `j`
/// lies within the seed's tolerance for "meets" `P_j` (the direct rendezvous set's miss,
/// from swarm-dyn's rendezvous, plus 1 mm), with that distance.
fn meets_assigned(c: &Case, plan: &Plan<2>, i: usize) -> (bool, f64) {
    let j = plan.rendezvous_step(i).unwrap();
    let p = c.forecast.means().nth(j - 1).unwrap();
    let point = Vector2::new(p[0], p[1]);
    let (_, direct) = c.models[0]
        .rendezvous(&c.starts[i].mean, &point, j)
        .unwrap();
    let path = dense_path(*c.models[0].params(), &c.starts[i].mean, plan.commands(i));
    let d = (path[200 * j] - point).norm();
    (d <= direct.miss + 1e-3, d)
}

/// The labelling before `NearestApproach` was told apart: a one-corner go-around kept
/// whatever its miss read `Repaired`, i.e. reachable.
fn old_reachable(s: &RendezvousStatus) -> bool {
    matches!(s, RendezvousStatus::NearestApproach { .. }) || s.is_reachable()
}

#[test]
fn a_rendezvous_label_says_reachable_exactly_when_the_set_meets_it() {
    // The label against the dense check, on the maze (corner repair only: the set flown
    // stops short; with the maze search: met) and the enclosed box (never met). The old
    // labelling (a short one-corner set reads `Repaired`) is the negative control: it
    // disagrees with the dense check on at least one of these.
    let c = case();
    let mut old_wrong = 0;
    for (name, rects, maze_repair, expect) in [
        ("maze, corners only", maze(), false, false),
        ("maze", maze(), true, true),
        ("enclosed", enclosed(), true, false),
        ("enclosed, corners only", enclosed(), false, false),
    ] {
        let plan = plan_with(&c, &zones(&rects), &seed(maze_repair));
        let st = plan.rendezvous_status().unwrap()[0];
        let (meets, d) = meets_assigned(&c, &plan, 0);
        eprintln!("{name}: {st:?}, at the rendezvous {d:.3} m from P_j");
        assert_eq!(meets, expect, "{name}: {d} m");
        assert_eq!(st.is_reachable(), meets, "{name}: {st:?}, {d} m");
        if let RendezvousStatus::NearestApproach { miss, .. } = st {
            assert!((miss - d).abs() < 1e-3, "{name}: miss {miss} vs dense {d}");
        }
        if old_reachable(&st) != meets {
            old_wrong += 1;
        }
    }
    assert!(old_wrong >= 1, "the old labelling must be caught");
}

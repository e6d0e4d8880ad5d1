//! No-fly zones: the geometry against exact and brute-force oracles, the continuous-time
//! path check against dense sampling (with the sample-instant check as the negative
//! control), and the planner over convex and non-convex zones checked independently.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use nalgebra::{Matrix4, Vector2, Vector4};
use planner::{
    Error, HeuristicSeed, NoFlyZone, NoFlyZones, Plan, Planner, PlanningScenarios, Polygon,
    PolygonDefect, Problem, RendezvousStatus, SeedAndClimb, segments_intersect,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, DroneParams, PlanarDrone};
use track_core::Gaussian;
use utility::{ClosestDrone, Kernel};

// ---------------------------------------------------------------------------------------
// Oracles

type P = (i64, i64);

fn cross(a: P, b: P) -> i64 {
    a.0 * b.1 - a.1 * b.0
}

fn sub(a: P, b: P) -> P {
    (a.0 - b.0, a.1 - b.1)
}

/// `p` on the closed segment `[a, b]` in exact integers (a point segment included).
fn on_segment(p: P, a: P, b: P) -> bool {
    cross(sub(b, a), sub(p, a)) == 0
        && p.0 >= a.0.min(b.0)
        && p.0 <= a.0.max(b.0)
        && p.1 >= a.1.min(b.1)
        && p.1 <= a.1.max(b.1)
}

/// Segment intersection by the parametric solution (Cramer's rule) in exact integers,
/// with the collinear case by projection: an implementation independent of the
/// orientation-sign test under test.
fn oracle_intersect(a: P, b: P, c: P, d: P) -> bool {
    let (r, s) = (sub(b, a), sub(d, c));
    if r == (0, 0) {
        return on_segment(a, c, d);
    }
    if s == (0, 0) {
        return on_segment(c, a, b);
    }
    let denom = cross(r, s);
    let qp = sub(c, a);
    if denom != 0 {
        let (tn, un) = (cross(qp, s), cross(qp, r));
        let within = |n: i64| {
            if denom > 0 {
                (0..=denom).contains(&n)
            } else {
                (denom..=0).contains(&n)
            }
        };
        return within(tn) && within(un);
    }
    if cross(qp, r) != 0 {
        return false; // parallel, apart
    }
    let t = |p: P| sub(p, a).0 * r.0 + sub(p, a).1 * r.1;
    let (t0, t1) = (0, t(b));
    let (tc, td) = (t(c), t(d));
    tc.max(td) >= t0.min(t1) && tc.min(td) <= t0.max(t1)
}

fn v(p: P) -> Vector2<f64> {
    Vector2::new(p.0 as f64, p.1 as f64)
}

/// Closed axis-aligned rectangles `[x0, x1] x [y0, y1]`.
type Rect = [f64; 4];

/// A named zone: its polygon and the same region as a union of rectangles.
type Shape = (&'static str, Vec<[f64; 2]>, Vec<Rect>);

fn in_rects(rects: &[Rect], p: &Vector2<f64>) -> bool {
    rects
        .iter()
        .any(|r| p.x >= r[0] && p.x <= r[1] && p.y >= r[2] && p.y <= r[3])
}

/// The distance from `p` to the union of closed rectangles (0 inside).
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

/// The test zones as unions of rectangles (the oracle's view) and as polygons (the
/// view under test): a square, an L and a U (non-convex), in both orientations.
fn shapes() -> Vec<Shape> {
    vec![
        (
            "square",
            vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]],
            vec![[0.0, 10.0, 0.0, 10.0]],
        ),
        (
            // clockwise
            "L",
            vec![
                [0.0, 0.0],
                [0.0, 20.0],
                [6.0, 20.0],
                [6.0, 6.0],
                [20.0, 6.0],
                [20.0, 0.0],
            ],
            vec![[0.0, 6.0, 0.0, 20.0], [0.0, 20.0, 0.0, 6.0]],
        ),
        (
            "U",
            vec![
                [0.0, 0.0],
                [24.0, 0.0],
                [24.0, 20.0],
                [18.0, 20.0],
                [18.0, 6.0],
                [6.0, 6.0],
                [6.0, 20.0],
                [0.0, 20.0],
            ],
            vec![
                [0.0, 24.0, 0.0, 6.0],
                [0.0, 6.0, 0.0, 20.0],
                [18.0, 24.0, 0.0, 20.0],
            ],
        ),
    ]
}

/// A drone with drag: `g = 0.5 1/s`, `Vmax = 20 m/s`, 1 s intervals.
fn params() -> DroneParams {
    DroneParams {
        interval: 1.0,
        viscosity: 0.5,
        vmax: 20.0,
        accel_psd: 0.05,
        fix_std: 2.0,
    }
}

/// Dense positions of the noise-free path: the same dynamics discretised at `dt / n`
/// (swarm-dyn's Van Loan discretisation, not the closed form under test), stepped `n`
/// times per interval with the interval's command.
fn dense_path(
    p: DroneParams,
    start: &Vector4<f64>,
    commands: &[Command<2>],
    n: usize,
) -> Vec<Vector2<f64>> {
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

// ---------------------------------------------------------------------------------------
// Geometry

#[test]
fn segment_intersection_agrees_with_the_exact_parametric_oracle() {
    // Integer end points on a 9 x 9 grid: many touching, collinear and point segments.
    // 200 000 pairs; f64 orientation is exact on these integers, so every case must agree.
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let mut pt = || (rng.random_range(-4..=4i64), rng.random_range(-4..=4i64));
    let (mut hits, mut touching, mut proper_only_wrong) = (0, 0, 0);
    for _ in 0..200_000 {
        let (a, b, c, d) = (pt(), pt(), pt(), pt());
        let want = oracle_intersect(a, b, c, d);
        assert_eq!(
            segments_intersect(&v(a), &v(b), &v(c), &v(d)),
            want,
            "{a:?}-{b:?} vs {c:?}-{d:?}"
        );
        hits += usize::from(want);
        // Negative control: the proper-crossing test alone (strict signs) misses touching.
        let o = |p: P, q: P, r: P| cross(sub(q, p), sub(r, p)).signum();
        let proper = o(a, b, c) * o(a, b, d) < 0 && o(c, d, a) * o(c, d, b) < 0;
        if proper != want {
            proper_only_wrong += 1;
        }
        if want && !proper {
            touching += 1;
        }
    }
    assert!(hits > 20_000 && touching > 5_000, "{hits} {touching}");
    assert!(proper_only_wrong > 5_000);
}

#[test]
fn polygon_validation_names_each_defect() {
    let ok = |v: &[[f64; 2]]| Polygon::new(v).unwrap();
    let defect = |v: &[[f64; 2]]| match Polygon::new(v) {
        Err(Error::InvalidZone { defect, .. }) => defect,
        other => panic!("{other:?}"),
    };
    for (name, verts, rects) in shapes() {
        let p = ok(&verts);
        let area: f64 = match name {
            "square" => 100.0,
            "L" => 6.0 * 20.0 + 14.0 * 6.0,
            _ => 24.0 * 6.0 + 2.0 * 6.0 * 14.0,
        };
        assert!((p.area() - area).abs() < 1e-9, "{name}");
        // Reversed orientation: the same region.
        let mut rev = verts.clone();
        rev.reverse();
        let q = ok(&rev);
        assert_ne!(p.is_counter_clockwise(), q.is_counter_clockwise());
        assert!((q.area() - area).abs() < 1e-9);
        let _ = rects;
    }
    // A closing vertex equal to the first is accepted (GeoJSON style).
    ok(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]);
    assert_eq!(
        defect(&[[0.0, 0.0], [1.0, 0.0]]),
        PolygonDefect::TooFewVertices { found: 2 }
    );
    assert_eq!(
        defect(&[[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
        PolygonDefect::RepeatedVertex {
            first: 1,
            second: 2
        }
    );
    assert_eq!(
        defect(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]),
        PolygonDefect::ZeroArea
    );
    assert_eq!(
        defect(&[[0.0, 0.0], [f64::NAN, 1.0], [2.0, 0.0]]),
        PolygonDefect::NonFinite { vertex: 1 }
    );
    // A bow tie (lobes of unequal area): edges 0 and 2 cross.
    assert_eq!(
        defect(&[[0.0, 0.0], [4.0, 4.0], [4.0, 0.0], [0.0, 2.0]]),
        PolygonDefect::SelfIntersecting {
            first: 0,
            second: 2
        }
    );
    // A spike folding back along its own edge (consecutive edges overlap).
    assert!(matches!(
        defect(&[[0.0, 0.0], [4.0, 0.0], [2.0, 0.0], [2.0, 3.0]]),
        PolygonDefect::SelfIntersecting { .. }
    ));
    // A vertex touching a non-adjacent edge.
    assert!(matches!(
        defect(&[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [2.0, 0.0], [0.0, 4.0]]),
        PolygonDefect::SelfIntersecting { .. }
    ));
    // A zone carries its name into the error.
    match NoFlyZone::new("tower", &[[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]]) {
        Err(e @ Error::InvalidZone { .. }) => {
            assert!(e.to_string().contains("'tower'"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    let z = NoFlyZone::new("a", &shapes()[0].1).unwrap();
    assert!(matches!(
        NoFlyZones::from_zones(vec![z.clone(), z]),
        Err(Error::DuplicateZone { .. })
    ));
}

#[test]
fn simplicity_agrees_with_brute_force_on_random_grid_polygons() {
    // Random 4..6-gons on a 5 x 5 grid; the oracle: no repeated vertex, non-zero area
    // (exact integer shoelace), non-adjacent edges disjoint and adjacent edges meeting in
    // their shared vertex only (exact integer tests). Power: about a tenth of the draws
    // are simple, so both answers are exercised thousands of times.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut simple, mut not) = (0, 0);
    for _ in 0..30_000 {
        let n = rng.random_range(4..=6usize);
        let mut pts: Vec<P> = (0..n)
            .map(|_| (rng.random_range(0..5i64), rng.random_range(0..5i64)))
            .collect();
        let verts: Vec<[f64; 2]> = pts.iter().map(|p| [p.0 as f64, p.1 as f64]).collect();
        // A closing vertex equal to the first is dropped (as the constructor documents).
        if pts.first() == pts.last() {
            pts.pop();
        }
        let n = pts.len();
        let distinct = (0..n).all(|i| (i + 1..n).all(|j| pts[i] != pts[j]));
        let area2: i64 = (0..n).map(|k| cross(pts[k], pts[(k + 1) % n])).sum();
        let mut edges_ok = true;
        for i in 0..n {
            for j in i + 1..n {
                let (a, b, c, d) = (pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]);
                let adjacent = j == i + 1 || (i == 0 && j == n - 1);
                if !adjacent {
                    edges_ok &= !oracle_intersect(a, b, c, d);
                } else {
                    // Shared vertex s; the other ends must not lie on the other edge.
                    let (s, p, q) = if j == i + 1 { (b, a, d) } else { (a, b, c) };
                    edges_ok &= !on_segment(q, s, p) && !on_segment(p, s, q);
                }
            }
        }
        let want = n >= 3 && distinct && area2 != 0 && edges_ok;
        assert_eq!(Polygon::new(&verts).is_ok(), want, "{pts:?}");
        if want {
            simple += 1;
        } else {
            not += 1;
        }
    }
    assert!(simple > 1000 && not > 1000, "{simple} {not}");
}

#[test]
fn point_in_polygon_agrees_with_the_rectangle_union() {
    // Random points and every half-metre grid point (on edges and vertices too).
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for (name, verts, rects) in shapes() {
        let p = Polygon::new(&verts).unwrap();
        for k in 0..20_000 {
            let q = if k % 2 == 0 {
                Vector2::new(rng.random_range(-2.0..26.0), rng.random_range(-2.0..22.0))
            } else {
                Vector2::new(
                    f64::from(rng.random_range(-4..52)) * 0.5,
                    f64::from(rng.random_range(-4..44)) * 0.5,
                )
            };
            assert_eq!(p.contains(&q), in_rects(&rects, &q), "{name} {q:?}");
        }
    }
}

// ---------------------------------------------------------------------------------------
// The continuous-time path check

#[test]
fn path_check_agrees_with_dense_sampling() {
    // Random two-interval paths around each zone: starts within 30 m, random velocities
    // and admissible commands. The dense oracle samples 2000 points per interval (at most
    // 20 m/s * 0.5 ms = 1 cm apart). Every path the oracle finds inside must be flagged
    // (a sample inside is a point of the path inside); a flagged path the oracle misses
    // must come within 1 cm of the zone (a graze between two samples). Power: thousands
    // of paths, hundreds of which cross between their sample instants only.
    let p = params();
    let model = PlanarDrone::new(p).unwrap();
    let u_max = p.viscosity * p.vmax;
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (mut agree_in, mut agree_out, mut between, mut grazes) = (0, 0, 0, 0);
    for (name, verts, rects) in shapes() {
        let zones = NoFlyZones::from_zones(vec![NoFlyZone::new(name, &verts).unwrap()]).unwrap();
        let mut tried = 0;
        while tried < 1500 {
            let start = Vector4::new(
                rng.random_range(-30.0..50.0),
                rng.random_range(-30.0..50.0),
                rng.random_range(-20.0..20.0),
                rng.random_range(-20.0..20.0),
            );
            if in_rects(&rects, &Vector2::new(start[0], start[1]))
                || Vector2::new(start[2], start[3]).norm() > p.vmax
            {
                continue;
            }
            tried += 1;
            let commands: Vec<Command<2>> = (0..2)
                .map(|_| {
                    let a = rng.random_range(0.0..std::f64::consts::TAU);
                    let r = u_max * rng.random_range(0.0f64..1.0).sqrt();
                    model
                        .command(Vector2::new(r * a.cos(), r * a.sin()))
                        .unwrap()
                })
                .collect();
            let exact = zones
                .path_violation(&model, &start, &commands)
                .unwrap()
                .is_some();
            let dense = dense_path(p, &start, &commands, 2000);
            let dense_in = dense.iter().any(|q| in_rects(&rects, q));
            let near = dense
                .iter()
                .map(|q| rect_distance(&rects, q))
                .fold(f64::INFINITY, f64::min);
            if dense_in {
                assert!(
                    exact,
                    "{name}: a dense sample is inside, {start:?} {commands:?}"
                );
                agree_in += 1;
                let samples = zones.sample_violation(&model, &start, &commands).unwrap();
                if samples.is_none() {
                    between += 1;
                }
            } else if exact {
                assert!(near <= 0.01, "{name}: flagged {near} m away, {start:?}");
                grazes += 1;
            } else {
                agree_out += 1;
            }
        }
    }
    eprintln!("inside {agree_in}, outside {agree_out}, between samples {between}, grazes {grazes}");
    assert!(agree_in > 200 && agree_out > 1000, "{agree_in} {agree_out}");
    assert!(between > 50, "between-sample crossings: {between}");
    assert!(grazes <= 10, "{grazes}");
}

#[test]
fn a_corner_cut_between_samples_is_caught_and_the_sample_check_misses_it() {
    // Coasting from (-5, 3) at (10, -5) m/s: the straight path clips the square's corner
    // at the origin (enters through x = 0 at y = 0.5, leaves through y = 0 at x = 1) and
    // both samples, at t = 0 and t = 1 s, lie outside.
    let p = params();
    let model = PlanarDrone::new(p).unwrap();
    let zones =
        NoFlyZones::from_zones(vec![NoFlyZone::new("square", &shapes()[0].1).unwrap()]).unwrap();
    let start = Vector4::new(-5.0, 3.0, 10.0, -5.0);
    let commands = [Command::zero()];
    let dense = dense_path(p, &start, &commands, 2000);
    let rects = &shapes()[0].2;
    assert!(!in_rects(rects, &dense[0]) && !in_rects(rects, dense.last().unwrap()));
    assert!(
        dense.iter().any(|q| in_rects(rects, q)),
        "the path does enter"
    );
    // The negative control: the check at the sample instants passes it.
    assert_eq!(
        zones.sample_violation(&model, &start, &commands).unwrap(),
        None
    );
    // The exact check flags interval 0.
    let v = zones
        .path_violation(&model, &start, &commands)
        .unwrap()
        .unwrap();
    assert_eq!((v.zone, v.interval), (0, 0));
    // Shifted 1 m west the line passes exactly through the corner (touching the closed
    // zone counts); 2 m west it passes 0.45 m outside it.
    let touch = Vector4::new(-6.0, 3.0, 10.0, -5.0);
    assert!(
        zones
            .path_violation(&model, &touch, &commands)
            .unwrap()
            .is_some()
    );
    let clear = Vector4::new(-7.0, 3.0, 10.0, -5.0);
    assert!(
        dense_path(p, &clear, &commands, 2000)
            .iter()
            .all(|q| !in_rects(rects, q))
    );
    assert_eq!(
        zones.path_violation(&model, &clear, &commands).unwrap(),
        None
    );
}

// ---------------------------------------------------------------------------------------
// The planner

/// The 3-drone problem of the paper-like scenario with the drones `y` metres south of the
/// target (at rest), horizon `t`.
struct Setup {
    models: [PlanarDrone; 1],
    starts: Vec<Gaussian<f64, 4>>,
    forecast: track_core::Forecast<f64, 4>,
    utility: ClosestDrone,
    t: usize,
}

fn setup(xs: &[(f64, f64)], t: usize) -> Setup {
    Setup {
        models: [drone()],
        starts: xs
            .iter()
            .map(|&(x, y)| {
                Gaussian::new(Vector4::new(x, y, 0.0, 0.0), Matrix4::identity()).unwrap()
            })
            .collect(),
        forecast: forecast(t),
        utility: ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        t,
    }
}

fn plan<Pl: Planner<4, 2>>(
    s: &Setup,
    zones: Option<&NoFlyZones>,
    planner: &Pl,
    seed: u64,
) -> Plan<2> {
    let mut problem = Problem::new(&s.models, &s.starts, &s.forecast, s.t, &s.utility)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    if let Some(z) = zones {
        problem = problem.with_no_fly(z).unwrap();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scenarios = PlanningScenarios::draw(&problem, &mut rng).unwrap();
    planner
        .plan_on(&problem, &scenarios, &mut rng, &mut planner::NoObserver)
        .unwrap()
}

/// Whether any drone's dense path (200 points per interval) enters the rectangles.
fn dense_enters(s: &Setup, plan: &Plan<2>, rects: &[Rect]) -> bool {
    let p = *s.models[0].params();
    (0..plan.drones()).any(|i| {
        dense_path(p, &s.starts[i].mean, plan.commands(i), 200)
            .iter()
            .any(|q| in_rects(rects, q))
    })
}

/// The zones between the drones (south) and the target's path (east from the origin):
/// a wall, an L and a U opening towards the drones, as (polygon, rectangles).
fn barriers() -> Vec<Shape> {
    vec![
        (
            "wall",
            vec![[-40.0, -50.0], [40.0, -50.0], [40.0, -40.0], [-40.0, -40.0]],
            vec![[-40.0, 40.0, -50.0, -40.0]],
        ),
        (
            "L",
            vec![
                [-40.0, -50.0],
                [-40.0, -30.0],
                [30.0, -30.0],
                [30.0, -40.0],
                [-30.0, -40.0],
                [-30.0, -50.0],
            ],
            vec![[-40.0, 30.0, -40.0, -30.0], [-40.0, -30.0, -50.0, -30.0]],
        ),
        (
            "U",
            vec![
                [-35.0, -30.0],
                [35.0, -30.0],
                [35.0, -60.0],
                [25.0, -60.0],
                [25.0, -40.0],
                [-25.0, -40.0],
                [-25.0, -60.0],
                [-35.0, -60.0],
            ],
            vec![
                [-35.0, 35.0, -40.0, -30.0],
                [-35.0, -25.0, -60.0, -30.0],
                [25.0, 35.0, -60.0, -30.0],
            ],
        ),
    ]
}

#[test]
fn plans_keep_out_of_convex_and_non_convex_zones_and_still_meet_the_target() {
    // One drone 80 m south (inside the U's mouth for the U), two more further out; the
    // unconstrained plan flies straight through each barrier (checked, so the zone
    // binds), the constrained plan never enters it (dense check, independent of the
    // planner's exact test) and a drone still comes within 15 m of the target's mean.
    for (name, verts, rects) in barriers() {
        let zones = NoFlyZones::from_zones(vec![NoFlyZone::new(name, &verts).unwrap()]).unwrap();
        for seed in [1, 2] {
            let s = setup(&[(0.0, -55.0), (10.0, -90.0), (-10.0, -130.0)], 6);
            let free = plan(&s, None, &SeedAndClimb::default(), seed);
            assert!(
                dense_enters(&s, &free, &rects),
                "{name}: the zone must bind"
            );
            for planner in [0, 1] {
                let p = if planner == 0 {
                    plan(&s, Some(&zones), &SeedAndClimb::default(), seed)
                } else {
                    plan(&s, Some(&zones), &HeuristicSeed::default(), seed)
                };
                assert!(
                    p.zone_violations().is_empty(),
                    "{name} {seed}: {:?}",
                    p.zone_violations()
                );
                assert!(
                    !dense_enters(&s, &p, &rects),
                    "{name} {seed} {planner}: enters"
                );
                let status = p.rendezvous_status().unwrap();
                assert!(
                    status
                        .iter()
                        .any(|s| matches!(s, RendezvousStatus::Repaired { .. })),
                    "{name}: {status:?}"
                );
                let closest = (0..3)
                    .flat_map(|i| {
                        p.mean_path(i)
                            .iter()
                            .zip(p.target_means())
                            .map(|(a, b)| (a - b).norm())
                            .collect::<Vec<_>>()
                    })
                    .fold(f64::INFINITY, f64::min);
                assert!(closest < 15.0, "{name} {seed}: closest {closest}");
            }
        }
    }
}

#[test]
fn without_zones_or_with_a_far_zone_the_plan_is_exactly_todays() {
    let s = setup(&[(0.0, -20.0), (0.0, -70.0), (0.0, -130.0)], 6);
    let base = plan(&s, None, &SeedAndClimb::default(), 3);
    let empty = NoFlyZones::new();
    let same = plan(&s, Some(&empty), &SeedAndClimb::default(), 3);
    assert_eq!(base.all_commands(), same.all_commands());
    assert_eq!(base.expected(), same.expected());
    let far = NoFlyZones::from_zones(vec![
        NoFlyZone::new(
            "far",
            &[[1000.0, 1000.0], [1010.0, 1000.0], [1000.0, 1010.0]],
        )
        .unwrap(),
    ])
    .unwrap();
    let also = plan(&s, Some(&far), &SeedAndClimb::default(), 3);
    assert_eq!(base.all_commands(), also.all_commands());
    assert_eq!(base.expected(), also.expected());
    assert!(
        also.rendezvous_status()
            .unwrap()
            .iter()
            .all(|s| *s == RendezvousStatus::Direct)
    );
}

#[test]
fn a_rendezvous_inside_a_zone_is_reported_unreachable() {
    // The target's whole forecast path lies in the zone: no admissible path meets it.
    let zones = NoFlyZones::from_zones(vec![
        NoFlyZone::new(
            "range",
            &[[-20.0, -15.0], [80.0, -15.0], [80.0, 15.0], [-20.0, 15.0]],
        )
        .unwrap(),
    ])
    .unwrap();
    let rects = [[-20.0, 80.0, -15.0, 15.0]];
    let s = setup(&[(0.0, -60.0), (0.0, -100.0)], 5);
    let p = plan(&s, Some(&zones), &SeedAndClimb::default(), 4);
    assert_eq!(
        p.rendezvous_status().unwrap(),
        &[RendezvousStatus::Unreachable, RendezvousStatus::Unreachable]
    );
    assert!(p.zone_violations().is_empty());
    assert!(!dense_enters(&s, &p, &rects));
}

#[test]
fn bad_inputs_are_typed_errors_naming_the_drone_and_the_zone() {
    let s = setup(&[(0.0, -20.0), (5.0, 5.0)], 4);
    let zones = NoFlyZones::from_zones(vec![
        NoFlyZone::new("pad", &[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]).unwrap(),
    ])
    .unwrap();
    let err = Problem::new(&s.models, &s.starts, &s.forecast, s.t, &s.utility)
        .unwrap()
        .with_no_fly(&zones)
        .unwrap_err();
    assert_eq!(
        err,
        Error::StartsInZone {
            drone: 1,
            zone: "pad".into()
        }
    );
    assert!(err.to_string().contains("drone 1") && err.to_string().contains("'pad'"));
    // On the boundary counts as inside (the zone is closed).
    let s = setup(&[(10.0, 5.0)], 4);
    assert!(matches!(
        Problem::new(&s.models, &s.starts, &s.forecast, s.t, &s.utility)
            .unwrap()
            .with_no_fly(&zones),
        Err(Error::StartsInZone { drone: 0, .. })
    ));
}

#[test]
fn the_receding_horizon_keeps_every_flown_interval_out_of_the_zone() {
    // Closed loop behind the wall, exact fixes of noise-free drones (so that the flown
    // path is the planned one): every flown interval is checked densely, and every plan
    // reports no violation.
    use planner::{Beliefs, Models, RecedingHorizon, RecedingSettings};
    use track_core::Fix;
    let (name, verts, rects) = barriers().remove(0);
    let zones = NoFlyZones::from_zones(vec![NoFlyZone::new(name, &verts).unwrap()]).unwrap();
    let s = setup(&[(0.0, -55.0), (10.0, -90.0)], 5);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut lp = RecedingHorizon::start_with_no_fly(
        SeedAndClimb::default(),
        ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        Models {
            target: target_model(),
            drones: vec![drone()],
        },
        Beliefs {
            target: target_now(),
            drones: s.starts.clone(),
        },
        RecedingSettings {
            evaluation: evaluation(100),
            ..RecedingSettings::default()
        },
        zones,
        &mut rng,
    )
    .unwrap();
    let p = *s.models[0].params();
    let mut x: Vec<Vector4<f64>> = s.starts.iter().map(|g| g.mean).collect();
    let mut target = target_now().mean;
    for _ in 0..5 {
        let d = lp.decision();
        assert!(d.plan.as_ref().unwrap().zone_violations().is_empty());
        let commands = d.commands.clone();
        for (xi, u) in x.iter_mut().zip(&commands) {
            let dense = dense_path(p, xi, std::slice::from_ref(u), 200);
            assert!(
                dense.iter().all(|q| !in_rects(&rects, q)),
                "flew into the wall"
            );
            *xi = s.models[0].step_mean(xi, u).unwrap();
        }
        target = target_model().transition() * target;
        let fixes: Vec<_> = x
            .iter()
            .map(|xi| Fix::full(Vector2::new(xi[0], xi[1])))
            .collect();
        lp.step(
            &Fix::full(Vector2::new(target[0], target[1])),
            &fixes,
            &mut rng,
        )
        .unwrap();
    }
}

#[test]
fn each_barrier_rendezvous_label_matches_a_dense_check_of_its_meeting() {
    // For the seed's plan (its commands are the seed's sets) on the wall, the L and the U:
    // each drone's label says reachable exactly when its dense path (200 points per
    // interval, not the planner's rollout) is at its assigned `P_j` at step `j` within
    // the seed's tolerance (the direct set's miss, from swarm-dyn, plus 1 mm). The
    // negative control: the old labelling (a one-corner go-around `Repaired` whatever its
    // miss) disagrees with the dense check on some drone here.
    let mut old_wrong = 0;
    for (name, verts, _) in barriers() {
        let zones = NoFlyZones::from_zones(vec![NoFlyZone::new(name, &verts).unwrap()]).unwrap();
        for seed in [1, 2] {
            let s = setup(&[(0.0, -55.0), (10.0, -90.0), (-10.0, -130.0)], 6);
            let p = plan(&s, Some(&zones), &HeuristicSeed::default(), seed);
            let status = p.rendezvous_status().unwrap();
            for (i, st) in status.iter().enumerate() {
                let j = p.rendezvous_step(i).unwrap();
                let target = s.forecast.means().nth(j - 1).unwrap();
                let point = Vector2::new(target[0], target[1]);
                let (_, direct) = s.models[0]
                    .rendezvous(&s.starts[i].mean, &point, j)
                    .unwrap();
                let path = dense_path(*s.models[0].params(), &s.starts[i].mean, p.commands(i), 200);
                let d = (path[200 * j] - point).norm();
                let meets = d <= direct.miss + 1e-3;
                eprintln!(
                    "{name} {seed} drone {i}: {st:?}, step {j}, {d:.4} m (direct {:.4})",
                    direct.miss
                );
                assert_eq!(
                    st.is_reachable(),
                    meets,
                    "{name} {seed} drone {i}: {st:?}, {d} m"
                );
                let old =
                    matches!(st, RendezvousStatus::NearestApproach { .. }) || st.is_reachable();
                if old != meets {
                    old_wrong += 1;
                }
            }
        }
    }
    assert!(old_wrong >= 1, "the old labelling must be caught");
}

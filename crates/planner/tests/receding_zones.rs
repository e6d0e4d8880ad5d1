//! The closed loop with no-fly zones (issue 15): a drone whose estimate noise puts inside
//! a zone at a re-plan is planned from the nearest state outside the zones instead of
//! aborting the mission.
//!
//! Oracles: the distance to a zone's boundary by dense sampling of its edges (brute
//! force, not the projection under test); the recovered plan's path by dense sampling of
//! the dynamics discretised at `dt / 200`. Negative control: planning from the raw
//! estimate, as the loop did before, is the `StartsInZone` abort.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use nalgebra::{Vector2, Vector4};
use planner::{
    Beliefs, Error, Models, NoFlyZone, NoFlyZones, Problem, RECOVERY_MARGIN, RecedingHorizon,
    RecedingSettings, SeedAndClimb,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, PlanarDrone};
use track_core::{Fix, Gaussian};
use utility::{ClosestDrone, Kernel};

/// The wall between the drones (south) and the target (east from the origin).
const WALL: [[f64; 2]; 4] = [[-40.0, -50.0], [40.0, -50.0], [40.0, -40.0], [-40.0, -40.0]];

/// A U, clockwise (non-convex, the other orientation).
const U: [[f64; 2]; 8] = [
    [0.0, 0.0],
    [0.0, 20.0],
    [6.0, 20.0],
    [6.0, 6.0],
    [18.0, 6.0],
    [18.0, 20.0],
    [24.0, 20.0],
    [24.0, 0.0],
];

fn zones(v: &[[f64; 2]]) -> NoFlyZones {
    NoFlyZones::from_zones(vec![NoFlyZone::new("z", v).unwrap()]).unwrap()
}

/// The distance from `q` to the polygon's boundary by 20 000 samples per edge.
fn brute_boundary_distance(v: &[[f64; 2]], q: &Vector2<f64>) -> f64 {
    let n = 20_000;
    let mut best = f64::INFINITY;
    for k in 0..v.len() {
        let a = Vector2::new(v[k][0], v[k][1]);
        let b = Vector2::new(v[(k + 1) % v.len()][0], v[(k + 1) % v.len()][1]);
        for s in 0..=n {
            let p = a + (b - a) * (s as f64 / n as f64);
            best = best.min((p - q).norm());
        }
    }
    best
}

#[test]
fn the_recovered_state_is_the_nearest_point_outside_plus_the_margin() {
    // Random points inside a convex and a non-convex zone: the recovered position lies
    // outside, at the brute-force boundary distance plus the margin from the estimate;
    // the velocity keeps its tangential part and loses only an inward normal part.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for v in [&WALL[..], &U[..]] {
        let z = zones(v);
        let (lo, hi) = z.zones()[0].polygon().bounding_box();
        let mut tried = 0;
        while tried < 200 {
            let q = Vector2::new(
                lo.x + (hi.x - lo.x) * rng.random::<f64>(),
                lo.y + (hi.y - lo.y) * rng.random::<f64>(),
            );
            if z.zone_containing(&q).is_none() {
                // Outside: nothing to recover.
                let x = Vector4::new(q.x, q.y, 1.0, 2.0);
                assert_eq!(z.recovered_state::<4, 2>(&x), None);
                continue;
            }
            tried += 1;
            let vel = Vector2::new(
                20.0 * rng.random::<f64>() - 10.0,
                20.0 * rng.random::<f64>() - 10.0,
            );
            let x = Vector4::new(q.x, q.y, vel.x, vel.y);
            let r = z.recovered_state::<4, 2>(&x).unwrap();
            let p = Vector2::new(r[0], r[1]);
            assert!(
                z.zone_containing(&p).is_none(),
                "{q:?} -> {p:?} still inside"
            );
            let moved = (p - q).norm();
            let want = brute_boundary_distance(v, &q) + RECOVERY_MARGIN;
            // The dense boundary samples are 80 m / 20 000 = 4 mm apart at most: the
            // brute distance over-estimates the true one by at most 2 mm.
            assert!(
                (moved - want).abs() <= 3e-3,
                "{q:?}: moved {moved}, nearest boundary + margin {want}"
            );
            // The velocity change is along the way out and only removes inward speed.
            let n = (p - q) / moved;
            let dv = Vector2::new(r[2], r[3]) - vel;
            assert!((dv - n * dv.dot(&n)).norm() <= 1e-9 * (1.0 + vel.norm()));
            assert!(dv.dot(&n) >= -1e-12);
            assert!(Vector2::new(r[2], r[3]).dot(&n) >= -1e-9);
        }
    }
}

fn dense_path(start: &Vector4<f64>, commands: &[Command<2>], n: usize) -> Vec<Vector2<f64>> {
    let mut p = *drone().params();
    p.interval /= n as f64;
    let fine = PlanarDrone::new(p).unwrap();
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

#[test]
fn a_drone_estimated_inside_a_zone_is_replanned_from_outside_not_aborted() {
    let z = zones(&WALL);
    let inside = |p: &Vector2<f64>| z.zone_containing(p).is_some();
    let starts: Vec<Gaussian<f64, 4>> = [(0.0, -56.0), (15.0, -90.0)]
        .iter()
        .map(|&(x, y)| {
            Gaussian::new(
                Vector4::new(x, y, 0.0, 0.0),
                nalgebra::Matrix4::identity() * 4.0,
            )
            .unwrap()
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut lp = RecedingHorizon::start_with_no_fly(
        SeedAndClimb::default(),
        ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        Models {
            target: target_model(),
            drones: vec![drone()],
        },
        Beliefs {
            target: target_now(),
            drones: starts,
        },
        RecedingSettings {
            evaluation: evaluation(100),
            ..RecedingSettings::default()
        },
        z.clone(),
        &mut rng,
    )
    .unwrap();
    assert!(lp.decision().recovered.is_empty());
    // A navigation fix of drone 0 deep inside the wall (a fix error of the command
    // centre's estimate, not a flight into it): the posterior mean lands inside.
    let target = target_model().transition() * target_now().mean;
    let fixes = [
        Fix::full(Vector2::new(0.0, -45.0)),
        Fix::full(Vector2::new(15.0, -88.0)),
    ];
    let r = lp
        .step(
            &Fix::full(Vector2::new(target[0], target[1])),
            &fixes,
            &mut rng,
        )
        .cloned();
    let estimate = lp.beliefs().drones[0].mean;
    assert!(
        inside(&Vector2::new(estimate[0], estimate[1])),
        "the set-up must put the estimate inside: {estimate:?}"
    );
    // The negative control: planning from the raw estimate is the abort of before.
    let f = forecast(3);
    let u = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let models = [drone()];
    let raw = Problem::new(&models, &lp.beliefs().drones, &f, 3, &u)
        .unwrap()
        .with_no_fly(&z);
    assert!(
        matches!(raw, Err(Error::StartsInZone { drone: 0, .. })),
        "{raw:?}"
    );
    // The loop did not abort: drone 0 was re-planned from the nearest state outside.
    let d = r.unwrap();
    assert_eq!(d.recovered, vec![0]);
    let plan = d.plan.as_ref().unwrap();
    assert!(
        plan.zone_violations().is_empty(),
        "{:?}",
        plan.zone_violations()
    );
    let from = z.recovered_state::<4, 2>(&estimate).unwrap();
    assert!(
        dense_path(&from, plan.commands(0), 200)
            .iter()
            .all(|q| !inside(q)),
        "the recovered plan enters the wall"
    );
    assert!(
        dense_path(&estimate, plan.commands(0), 200)
            .iter()
            .any(inside),
        "from the raw estimate the same commands start inside (the recovery mattered)"
    );
    // The mission goes on: good fixes again, the estimate leaves the wall, no recovery.
    let mut target = target;
    for _ in 0..3 {
        target = target_model().transition() * target;
        let x: Vec<_> = (0..2)
            .map(|i| {
                let m = lp.beliefs().drones[i].mean;
                let c = lp.decision().commands[i];
                drone().step_mean(&m, &c).unwrap()
            })
            .collect();
        let fixes: Vec<_> = x
            .iter()
            .map(|x| Fix::full(Vector2::new(x[0], x[1])))
            .collect();
        let d = lp
            .step(
                &Fix::full(Vector2::new(target[0], target[1])),
                &fixes,
                &mut rng,
            )
            .unwrap();
        assert!(d.plan.as_ref().unwrap().zone_violations().is_empty());
    }
}

//! The planner under the exact speed limit (issue 15, point 1): seed, climb and receding
//! horizon keep `|v(t)| <= Vmax` at every instant of every planned noise-free path, with
//! commands the fixed disc would refuse; the exact set reaches no later than the disc. In
//! the wind (issue 18) the moving disc bounds the airspeed, not the ground speed.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use common::*;
use nalgebra::{Vector2, Vector4};
use planner::{
    Beliefs, Models, Plan, Planner, Problem, RecedingHorizon, RecedingSettings, SeedAndClimb,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{
    Command, FollowSettings, PlanarDrone, SpeedLimitKind, Wind, WindDrift, WindyDrone,
};
use track_core::Fix;
use utility::{ClosestDrone, Kernel};

/// The exact velocity inside an interval (oracle, independent of the crate's `E`, `F`).
fn exact_velocity(g: f64, v0: Vector2<f64>, u: Vector2<f64>, t: f64) -> Vector2<f64> {
    let w = (-g * t).exp();
    v0 * w + u * ((1.0 - w) / g)
}

/// The largest speed over the commands from `v0`, 64 instants per interval (dense time).
fn dense_max_speed(drone: &PlanarDrone, v0: Vector2<f64>, commands: &[Command<2>]) -> f64 {
    let (g, dt) = (drone.params().viscosity, drone.interval());
    let mut v = v0;
    let mut max = v0.norm();
    for c in commands {
        for s in 1..=64 {
            let t = dt * f64::from(s) / 64.0;
            max = max.max(exact_velocity(g, v, *c.value(), t).norm());
        }
        v = exact_velocity(g, v, *c.value(), dt);
    }
    max
}

fn exact_drone() -> PlanarDrone {
    drone().with_speed_limit_kind(SpeedLimitKind::Exact)
}

/// The speed ceiling: `Vmax` and the slack of swarm-dyn's exact projection (rounding).
fn ceiling(drone: &PlanarDrone) -> f64 {
    drone.params().vmax * (1.0 + swarm_dyn::SPEED_SLACK)
}

fn plan_with(model: &PlanarDrone, seed: u64) -> Plan<2> {
    let f = forecast(6);
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let starts = starts(&[20.0, 70.0, 130.0]);
    let problem = Problem::new(std::slice::from_ref(model), &starts, &f, 6, &utility)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    SeedAndClimb::default().plan(&problem, &mut rng).unwrap()
}

#[test]
fn exact_plan_keeps_speed_within_vmax_at_every_instant_with_commands_beyond_the_disc() {
    let model = exact_drone();
    let plan = plan_with(&model, 3);
    let bound = model.speed_limit().command_bound();
    let mut beyond = 0;
    for i in 0..plan.drones() {
        let v0 = Vector2::zeros();
        let max = dense_max_speed(&model, v0, plan.commands(i));
        assert!(max <= ceiling(&model), "drone {i}: {max}");
        beyond += plan
            .commands(i)
            .iter()
            .filter(|u| u.norm() > bound * (1.0 + 1e-9))
            .count();
    }
    assert!(
        beyond > 0,
        "the exact plan uses commands the fixed disc refuses"
    );
}

/// Negative control of the dense-time check: the exact plan's commands replayed from a
/// start at `Vmax` along the first command (not the state they were planned from, so the
/// exact discs do not hold) must break `Vmax` in the same check.
#[test]
fn dense_speed_check_rejects_exact_commands_replayed_from_another_velocity() {
    let model = exact_drone();
    let plan = plan_with(&model, 3);
    let first = *plan.commands(2)[0].value();
    let v0 = first.normalize() * model.params().vmax;
    assert!(dense_max_speed(&model, v0, plan.commands(2)) > ceiling(&model));
}

/// The exact admissible set contains the disc's, so the earliest step at which each drone
/// can meet its forecast point is no later; on this geometry (drones 20, 70, 130 m away
/// from a target moving 6 m/s) the far drones meet strictly earlier.
#[test]
fn exact_limit_reaches_no_later_than_the_disc() {
    let points: Vec<Vector2<f64>> = forecast(6)
        .means()
        .map(|m| Vector2::new(m[0], m[1]))
        .collect();
    let means: Vec<Vector4<f64>> = starts(&[20.0, 70.0, 130.0, 170.0])
        .iter()
        .map(|g| g.mean)
        .collect();
    let earliest = |model: &PlanarDrone| -> Vec<Option<usize>> {
        let table = model
            .rendezvous_table(&means, &points, &FollowSettings::default())
            .unwrap();
        (0..means.len())
            .map(|i| (1..=6).find(|&j| table.report(i, j).unwrap().reached))
            .collect()
    };
    let disc = earliest(&drone());
    let exact = earliest(&exact_drone());
    let mut strictly = 0;
    for (i, (d, e)) in disc.iter().zip(&exact).enumerate() {
        let (d, e) = (d.unwrap_or(7), e.unwrap_or(7));
        assert!(e <= d, "drone {i}: exact {e} later than disc {d}");
        strictly += usize::from(e < d);
    }
    assert!(strictly > 0, "disc {disc:?} exact {exact:?}");
}

/// The closed loop under the exact limit: every re-plan (warm-started from the previous
/// plan shifted, repaired from the new estimates) keeps the planned noise-free speed of
/// every drone within `Vmax` at every instant from its estimate.
#[test]
fn exact_receding_horizon_plans_stay_within_vmax_from_each_estimate() {
    let model = exact_drone();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut lp: RecedingHorizon<ClosestDrone, SeedAndClimb, 4, 2> = RecedingHorizon::start(
        SeedAndClimb::default(),
        ClosestDrone::new(Kernel::gaussian(20.0).unwrap()),
        Models {
            target: target_model(),
            drones: vec![model.clone()],
        },
        Beliefs {
            target: target_now(),
            drones: starts(&[20.0, 70.0, 130.0]),
        },
        RecedingSettings {
            evaluation: evaluation(100),
            ..RecedingSettings::default()
        },
        &mut rng,
    )
    .unwrap();
    for _ in 0..4 {
        let df = vec![Fix::missing(); 3];
        lp.step(&Fix::missing(), &df, &mut rng).unwrap();
        let plan = lp.plan().unwrap().clone();
        for (i, belief) in lp.beliefs().drones.iter().enumerate() {
            let v0 = PlanarDrone::velocity(&belief.mean);
            let start_speed = v0.norm();
            let max = dense_max_speed(&model, v0, plan.commands(i));
            assert!(
                max <= ceiling(&model).max(start_speed),
                "drone {i}: {max} (start {start_speed})"
            );
            let (_, first) = model
                .path_max_speed(&belief.mean, plan.commands(i))
                .unwrap();
            assert!(first.is_none());
        }
    }
}

/// Drones 20, 70, 130 m south of the target, flying north at 20 m/s of airspeed.
fn moving_starts(velocity: Vector2<f64>) -> Vec<track_core::Gaussian<f64, 4>> {
    starts(&[20.0, 70.0, 130.0])
        .into_iter()
        .map(|mut g| {
            g.mean[2] = velocity.x;
            g.mean[3] = velocity.y;
            g
        })
        .collect()
}

/// The wind-aware whole plan of exact-limit drones in the known steady `wind`, from
/// `start_velocity` (the planner's belief of each drone's airspeed vector).
fn plan_in_wind(start_velocity: Vector2<f64>, wind: Vector2<f64>) -> Plan<2> {
    let model = exact_drone();
    let windy = WindyDrone::new(model.clone(), Wind::steady(wind)).unwrap();
    let drift = WindDrift::known(&windy, &Vector2::zeros()).unwrap();
    let f = forecast(6);
    let utility = ClosestDrone::new(Kernel::gaussian(20.0).unwrap());
    let st = moving_starts(start_velocity);
    let problem = Problem::new(std::slice::from_ref(&model), &st, &f, 6, &utility)
        .unwrap()
        .with_evaluation(evaluation(200))
        .unwrap()
        .with_wind(&drift);
    SeedAndClimb::default()
        .plan(&problem, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap()
}

/// Issue 18 with issue 15's exact limit: in the wind `Vmax` limits the airspeed. The
/// wind-aware plan of exact-limit drones flying north at 20 m/s of airspeed in a 9 m/s
/// wind (7.2 m/s of it from behind) keeps the air velocity within `Vmax` at every instant
/// (dense oracle from the true air velocity), while the ground speed `|v_air + w|` goes
/// beyond `Vmax`: the moving disc is the airspeed's, not the ground speed's.
#[test]
fn exact_limit_in_wind_bounds_the_airspeed_at_every_instant() {
    let model = exact_drone();
    let air = Vector2::new(0.0, 20.0);
    let wind = Vector2::new(-5.4, 7.2);
    let plan = plan_in_wind(air, wind);
    let (g, dt) = (model.params().viscosity, model.interval());
    let mut ground_max: f64 = 0.0;
    for i in 0..plan.drones() {
        let max = dense_max_speed(&model, air, plan.commands(i));
        assert!(max <= ceiling(&model), "drone {i}: airspeed {max}");
        let mut v = air;
        for c in plan.commands(i) {
            for s in 1..=64 {
                let t = dt * f64::from(s) / 64.0;
                ground_max = ground_max.max((exact_velocity(g, v, *c.value(), t) + wind).norm());
            }
            v = exact_velocity(g, v, *c.value(), dt);
        }
    }
    assert!(
        ground_max > model.params().vmax,
        "the ground speed never exceeds Vmax ({ground_max}): the check cannot tell airspeed from ground speed"
    );
}

/// Negative control of the airspeed check: the obvious wrong implementation, the moving
/// disc started from the ground velocity `v_air + w` (the fixes' velocity) instead of the
/// airspeed, plans commands that take the true air velocity beyond `Vmax` when the drones
/// accelerate into the wind (here a 9 m/s headwind), and the dense check above catches
/// it. (With the tailwind of the test above the wrong start is faster than the true one
/// along the path and its commands happen to stay admissible: 29.6 m/s at most.)
#[test]
fn airspeed_check_rejects_a_disc_started_from_the_ground_velocity() {
    let model = exact_drone();
    let air = Vector2::new(0.0, 20.0);
    let wind = Vector2::new(5.4, -7.2);
    let wrong = plan_in_wind(air + wind, wind);
    let worst = |plan: &Plan<2>| {
        (0..plan.drones())
            .map(|i| dense_max_speed(&model, air, plan.commands(i)))
            .fold(0.0, f64::max)
    };
    let right = plan_in_wind(air, wind);
    assert!(worst(&right) <= ceiling(&model), "{}", worst(&right));
    assert!(worst(&wrong) > ceiling(&model), "{}", worst(&wrong));
}

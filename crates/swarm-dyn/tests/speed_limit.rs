//! No admissible command sequence from an admissible start ever exceeds `Vmax`: at the
//! samples and inside the intervals, from the exact continuous solution.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a failure is a test failure

mod common;

use common::tolerance::{CLOSED_FORM_REL, SPEED_REL};
use nalgebra::{Vector2, Vector4};
use proptest::prelude::*;
use swarm_dyn::{Command, DroneParams, FollowSettings, PlanarDrone};

/// The exact velocity inside an interval (oracle, independent of the crate's `E`, `F`):
/// `v(t) = e^{-g t} v0 + (1 - e^{-g t}) u / g`.
fn exact_velocity(g: f64, v0: Vector2<f64>, u: Vector2<f64>, t: f64) -> Vector2<f64> {
    let w = (-g * t).exp();
    v0 * w + u * ((1.0 - w) / g)
}

/// Dense sub-sampling of every interval: 64 instants per interval (the maximum over a
/// segment is at its ends, so any interior sample is a check of that argument too).
const SUBSAMPLES: usize = 64;

fn polar(r: f64, theta: f64) -> Vector2<f64> {
    Vector2::new(theta.cos(), theta.sin()) * r
}

prop_compose! {
    fn drone_params()(g in 0.02f64..3.0, dt in 0.05f64..4.0, vmax in 0.5f64..60.0) -> DroneParams {
        DroneParams { interval: dt, viscosity: g, vmax, accel_psd: 0.1, fix_std: 1.0 }
    }
}

/// A radius fraction in [0, 1] that hits the boundary 1 often (the hard case).
fn fraction() -> impl Strategy<Value = f64> {
    prop_oneof![Just(1.0), Just(0.0), 0.0f64..=1.0]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(0x92cf1bd5),
        ..ProptestConfig::default() })]

    #[test]
    fn admissible_commands_never_exceed_vmax_at_any_instant(
        params in drone_params(),
        v0_frac in fraction(),
        v0_angle in 0.0f64..std::f64::consts::TAU,
        cmds in prop::collection::vec((fraction(), 0.0f64..std::f64::consts::TAU), 1..25),
    ) {
        let drone = PlanarDrone::new(params).unwrap();
        let limit = *drone.speed_limit();
        let g = params.viscosity;
        let vmax = params.vmax;
        let v0 = polar(v0_frac * vmax, v0_angle);
        let start = Vector4::new(0.0, 0.0, v0[0], v0[1]);
        let commands: Vec<Command<2>> = cmds
            .iter()
            .map(|&(f, th)| Command::clamped(&limit, polar(f * limit.command_bound(), th)).unwrap())
            .collect();
        let mut path = vec![Vector4::zeros(); commands.len()];
        drone.mean_path_into(&start, &commands, &mut path).unwrap();
        let ceiling = vmax * (1.0 + SPEED_REL);
        let mut v = v0;
        for (k, c) in commands.iter().enumerate() {
            for s in 1..=SUBSAMPLES {
                let t = params.interval * s as f64 / SUBSAMPLES as f64;
                let vt = exact_velocity(g, v, *c.value(), t);
                prop_assert!(vt.norm() <= ceiling, "interval {k}, t = {t}: |v| = {}", vt.norm());
            }
            // The sample of the discrete model agrees with the exact solution at t = D.
            let exact_end = exact_velocity(g, v, *c.value(), params.interval);
            let sample = PlanarDrone::velocity(&path[k]);
            prop_assert!((sample - exact_end).norm() <= CLOSED_FORM_REL * (1.0 + vmax));
            prop_assert!(sample.norm() <= ceiling);
            prop_assert!(drone.max_speed_over_interval(&v, c.value()) <= ceiling);
            v = sample;
        }
    }

    #[test]
    fn rendezvous_and_follow_plans_never_exceed_vmax(
        params in drone_params(),
        v0_frac in fraction(),
        v0_angle in 0.0f64..std::f64::consts::TAU,
        target in (-500.0f64..500.0, -500.0f64..500.0),
        j in 1usize..12,
        extra in 0usize..8,
    ) {
        let drone = PlanarDrone::new(params).unwrap();
        let v0 = polar(v0_frac * params.vmax, v0_angle);
        let start = Vector4::new(0.0, 0.0, v0[0], v0[1]);
        let p = Vector2::new(target.0, target.1);
        let (mut commands, _) = drone.rendezvous(&start, &p, j).unwrap();
        let path: Vec<Vector2<f64>> = (1..=extra).map(|m| p + Vector2::new(3.0, -1.0) * m as f64).collect();
        let mut mid = vec![Vector4::zeros(); j];
        drone.mean_path_into(&start, &commands, &mut mid).unwrap();
        let mut tail = vec![Command::zero(); extra];
        drone.follow_into(&mid[j - 1], &p, &path, &FollowSettings::default(), &mut tail).unwrap();
        commands.extend(tail);
        let ceiling = params.vmax * (1.0 + SPEED_REL);
        let mut v = v0;
        for c in &commands {
            prop_assert!(c.norm() <= drone.speed_limit().command_bound());
            for s in 1..=SUBSAMPLES {
                let t = params.interval * s as f64 / SUBSAMPLES as f64;
                prop_assert!(exact_velocity(params.viscosity, v, *c.value(), t).norm() <= ceiling);
            }
            v = exact_velocity(params.viscosity, v, *c.value(), params.interval);
        }
    }
}

#[test]
fn a_start_above_vmax_is_never_accelerated_and_decays_towards_vmax() {
    let params = DroneParams {
        viscosity: 0.5,
        vmax: 10.0,
        ..DroneParams::default()
    };
    let drone = PlanarDrone::new(params).unwrap();
    let limit = *drone.speed_limit();
    let v0 = Vector2::new(25.0, 0.0);
    // The worst command pushes along the velocity.
    let u = Command::new(&limit, Vector2::new(limit.command_bound(), 0.0)).unwrap();
    let mut v = v0;
    for k in 1..=20 {
        for s in 1..=SUBSAMPLES {
            let t = s as f64 / SUBSAMPLES as f64;
            let total = (k - 1) as f64 + t;
            let bound = (-0.5 * total).exp() * 25.0 + (1.0 - (-0.5 * total).exp()) * 10.0;
            let vt = exact_velocity(0.5, v, *u.value(), t);
            assert!(vt.norm() <= bound * (1.0 + SPEED_REL));
        }
        v = exact_velocity(0.5, v, *u.value(), 1.0);
    }
}

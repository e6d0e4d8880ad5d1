//! The drone model against its closed forms, parameter validation and admissible commands.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a failure is a test failure

mod common;

use common::tolerance::{
    CLOSED_FORM_REL, FEW_FLOPS_ABS, FEW_FLOPS_REL, FEW_ULPS, ONE_ULP, ROLLOUT_REL,
};
use common::{dense_rollout, paper_drone};
use nalgebra::{Vector2, Vector3, Vector4};
use swarm_dyn::{Command, DroneModel, DroneParams, Error, PlanarDrone, SpatialDrone, SpeedLimit};

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * (1.0 + a.abs().max(b.abs()))
}

/// The per-axis closed form of `E`, `F` and `Q_vv` (independent of the crate's code path).
fn closed_form(g: f64, dt: f64, q: f64) -> (f64, f64, f64, f64, f64) {
    if g == 0.0 {
        (dt, 1.0, dt * dt / 2.0, dt, q * dt)
    } else {
        let x = g * dt;
        let a = -(-x).exp_m1() / g;
        let b = (-x).exp();
        // f_p = (D - a) / g = D² Σ_{n>=0} (-x)^n / (n + 2)!, summed directly for small x
        // where the difference cancels.
        let fp = if x < 0.5 {
            let (mut term, mut sum) = (0.5, 0.0);
            for n in 0..30 {
                sum += term;
                term *= -x / (n as f64 + 3.0);
            }
            dt * dt * sum
        } else {
            (dt - a) / g
        };
        let fv = a;
        let qvv = -q * (-2.0 * x).exp_m1() / (2.0 * g);
        (a, b, fp, fv, qvv)
    }
}

fn check_against_closed_form<const S: usize, const D: usize>(g: f64, dt: f64) {
    let q = 0.3;
    let model = DroneModel::<S, D>::new(DroneParams {
        interval: dt,
        viscosity: g,
        vmax: 10.0,
        accel_psd: q,
        fix_std: 1.0,
    })
    .unwrap();
    let (a, b, fp, fv, qvv) = closed_form(g, dt, q);
    let e = model.transition();
    let f = model.input_matrix();
    for i in 0..S {
        for j in 0..S {
            let expected = if i == j && i < D {
                1.0
            } else if i < D && j == i + D {
                a
            } else if i >= D && i == j {
                b
            } else {
                0.0
            };
            assert!(
                close(e[(i, j)], expected, CLOSED_FORM_REL),
                "E[{i},{j}] g={g}"
            );
        }
        for j in 0..D {
            let expected = if i == j {
                fp
            } else if i == j + D {
                fv
            } else {
                0.0
            };
            assert!(
                close(f[(i, j)], expected, CLOSED_FORM_REL),
                "F[{i},{j}] g={g}: {} vs {expected}",
                f[(i, j)]
            );
        }
    }
    for i in D..S {
        assert!(close(model.process_cov()[(i, i)], qvv, CLOSED_FORM_REL));
    }
}

#[test]
fn transition_and_input_equal_their_closed_forms_with_viscosity() {
    for &(g, dt) in &[(0.05, 1.0), (0.4, 1.0), (2.0, 0.5), (0.7, 3.0), (1e-4, 2.0)] {
        check_against_closed_form::<4, 2>(g, dt);
        check_against_closed_form::<6, 3>(g, dt);
    }
}

#[test]
fn transition_and_input_equal_their_closed_forms_without_viscosity() {
    for &dt in &[0.1, 1.0, 2.5] {
        check_against_closed_form::<4, 2>(0.0, dt);
        check_against_closed_form::<6, 3>(0.0, dt);
    }
}

#[test]
fn structured_step_equals_dense_transition_and_input() {
    let drone = paper_drone();
    let limit = *drone.speed_limit();
    let start = Vector4::new(3.0, -7.0, 4.0, -2.5);
    let raw: Vec<Vector2<f64>> = (0..60)
        .map(|k| {
            let t = k as f64 * 0.37;
            Vector2::new(t.cos(), t.sin())
                * (limit.command_bound() * (0.3 + 0.7 * (t * 0.5).sin().abs()))
        })
        .collect();
    let commands: Vec<Command<2>> = raw.iter().map(|u| drone.command(*u).unwrap()).collect();
    let mut path = vec![Vector4::zeros(); commands.len()];
    drone.mean_path_into(&start, &commands, &mut path).unwrap();
    for k in 1..=commands.len() {
        let dense = dense_rollout(&drone, &start, &raw[..k]);
        let scale = 1.0 + dense.amax();
        assert!(
            (path[k - 1] - dense).amax() <= ROLLOUT_REL * scale,
            "step {k}"
        );
    }
}

#[test]
fn bad_parameters_are_typed_errors() {
    let good = DroneParams::default();
    let cases = [
        DroneParams {
            interval: 0.0,
            ..good
        },
        DroneParams {
            interval: -1.0,
            ..good
        },
        DroneParams {
            interval: f64::NAN,
            ..good
        },
        DroneParams {
            viscosity: -0.1,
            ..good
        },
        DroneParams {
            viscosity: f64::INFINITY,
            ..good
        },
        DroneParams { vmax: 0.0, ..good },
        DroneParams { vmax: -3.0, ..good },
        DroneParams {
            vmax: f64::NAN,
            ..good
        },
        DroneParams {
            accel_psd: -1.0,
            ..good
        },
        DroneParams {
            fix_std: 0.0,
            ..good
        },
        DroneParams {
            fix_std: f64::NAN,
            ..good
        },
    ];
    for p in cases {
        assert!(
            matches!(PlanarDrone::new(p), Err(Error::InvalidParameter { .. })),
            "{p:?}"
        );
    }
    assert!(PlanarDrone::new(good).is_ok());
    assert!(SpatialDrone::new(good).is_ok());
}

#[test]
fn state_size_other_than_twice_the_dimension_is_rejected() {
    assert!(matches!(
        DroneModel::<4, 3>::new(DroneParams::default()),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        DroneModel::<0, 0>::new(DroneParams::default()),
        Err(Error::DimensionMismatch { .. })
    ));
}

#[test]
fn command_above_speed_limit_is_rejected() {
    let drone = paper_drone(); // g Vmax = 0.4 * 15 = 6 m/s²
    let bound = drone.speed_limit().command_bound();
    assert!((bound - 6.0).abs() < ONE_ULP);
    assert!(drone.command(Vector2::new(6.0, 0.0)).is_ok());
    assert!(drone.command(Vector2::new(3.6, 4.8)).is_ok()); // norm exactly 6
    match drone.command(Vector2::new(4.3, 4.3)) {
        Err(Error::InadmissibleCommand { norm, bound, .. }) => {
            assert!(norm > bound && (bound - 6.0).abs() < ONE_ULP);
        }
        other => panic!("expected InadmissibleCommand, got {other:?}"),
    }
}

#[test]
fn non_finite_command_is_rejected() {
    let drone = paper_drone();
    assert!(matches!(
        drone.command(Vector2::new(f64::NAN, 0.0)),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        drone.clamped_command(Vector2::new(0.0, f64::INFINITY)),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn command_checked_against_a_looser_limit_is_refused_by_the_model() {
    // Outside the model's disc (|u| = 10 > g Vmax = 6) though inside the loose one.
    let drone = paper_drone();
    let loose = SpeedLimit::new(1.0, 100.0).unwrap();
    let u = Command::new(&loose, Vector2::new(6.0, 8.0)).unwrap();
    let start = Vector4::zeros();
    assert!(matches!(
        drone.step_mean(&start, &u),
        Err(Error::InadmissibleCommand { .. })
    ));
    let mut out = [Vector2::zeros(); 2];
    let seq = [Command::zero(), u];
    match drone.position_path_into(&start, &seq, &mut out) {
        Err(Error::InadmissibleCommand { index, .. }) => assert_eq!(index, Some(1)),
        other => panic!("expected InadmissibleCommand, got {other:?}"),
    }
    // The zero command and commands of a tighter limit are accepted.
    let tight = SpeedLimit::new(0.1, 15.0).unwrap();
    let v = Command::new(&tight, Vector2::new(1.0, 0.5)).unwrap();
    assert!(drone.step_mean(&start, &v).is_ok());
    assert!(drone.step_mean(&start, &Command::zero()).is_ok());
}

#[test]
fn command_of_a_looser_limit_within_the_model_bound_is_accepted() {
    // |u| = 5 <= g Vmax = 6: admissible for this drone whatever limit built it.
    let drone = paper_drone();
    let loose = SpeedLimit::new(1.0, 100.0).unwrap();
    let start = Vector4::new(1.0, 2.0, 3.0, -1.0);
    let u = Command::new(&loose, Vector2::new(3.0, 4.0)).unwrap();
    let same = drone.command(Vector2::new(3.0, 4.0)).unwrap();
    assert_eq!(
        drone.step_mean(&start, &u).unwrap(),
        drone.step_mean(&start, &same).unwrap()
    );
    // On the model's boundary: |(3.6, 4.8)| rounds to at most 6, as
    // command_above_speed_limit_is_rejected checks with the model's own limit.
    let edge = Command::new(&loose, Vector2::new(3.6, 4.8)).unwrap();
    assert!(drone.step_mean(&start, &edge).is_ok());
    let mut out = [Vector2::zeros(); 2];
    assert!(
        drone
            .position_path_into(&start, &[u, edge], &mut out)
            .is_ok()
    );
}

#[test]
fn inadmissible_command_error_reports_the_true_norm() {
    // The command of norm 10 was checked against the bound 100: the message must say
    // |u| = 10 (its norm), not 100 (the bound it was built under).
    let drone = paper_drone();
    let loose = SpeedLimit::new(1.0, 100.0).unwrap();
    let u = Command::new(&loose, Vector2::new(6.0, 8.0)).unwrap();
    match drone.step_mean(&Vector4::zeros(), &u) {
        Err(e @ Error::InadmissibleCommand { norm, bound, .. }) => {
            assert_eq!(norm, 10.0);
            assert_eq!(bound, drone.speed_limit().command_bound());
            let msg = e.to_string();
            assert!(msg.contains("|u| = 10 m/s^2"), "{msg}");
        }
        other => panic!("expected InadmissibleCommand, got {other:?}"),
    }
}

#[test]
fn clamped_command_is_the_radial_projection_onto_the_disc() {
    let drone = paper_drone();
    let inside = Vector2::new(1.0, -2.0);
    assert_eq!(*drone.clamped_command(inside).unwrap().value(), inside);
    for k in 0..100 {
        let t = k as f64 * 0.71;
        let far = Vector2::new(t.cos(), t.sin()) * (6.0 + 1e3 * (k as f64 + 1.0) / 100.0);
        let c = drone.clamped_command(far).unwrap();
        assert!(c.norm() <= 6.0);
        assert!((c.norm() - 6.0).abs() < FEW_ULPS);
        assert!((c.value().normalize() - far.normalize()).norm() < FEW_ULPS);
    }
}

#[test]
fn clamping_a_huge_finite_command_keeps_its_direction() {
    // |u|² overflows for these components: the projection must still point along u.
    let drone = paper_drone();
    let far = Vector2::new(1e300, -2e300);
    let c = drone.clamped_command(far).unwrap();
    assert!(c.norm() <= 6.0 && (c.norm() - 6.0).abs() < FEW_FLOPS_REL * 6.0);
    assert!((c.value().normalize() - Vector2::new(1.0, -2.0).normalize()).norm() < FEW_FLOPS_REL);
}

#[test]
fn zero_viscosity_admits_only_coasting() {
    let drone = PlanarDrone::new(DroneParams {
        viscosity: 0.0,
        ..DroneParams::default()
    })
    .unwrap();
    assert_eq!(drone.speed_limit().command_bound(), 0.0);
    assert!(drone.command(Vector2::zeros()).is_ok());
    assert!(matches!(
        drone.command(Vector2::new(1e-9, 0.0)),
        Err(Error::InadmissibleCommand { .. })
    ));
    // A rendezvous then coasts and reports the coasting miss.
    let start = Vector4::new(0.0, 0.0, 2.0, 0.0);
    let (cmds, report) = drone
        .rendezvous(&start, &Vector2::new(10.0, 0.0), 3)
        .unwrap();
    assert!(cmds.iter().all(|c| c.norm() == 0.0));
    assert!(!report.reached);
    assert!((report.miss - 4.0).abs() < FEW_FLOPS_ABS);
    // Exactly on the coasting path counts as reached.
    let (_, on) = drone
        .rendezvous(&start, &Vector2::new(6.0, 0.0), 3)
        .unwrap();
    assert!(on.reached && on.miss < FEW_FLOPS_ABS);
}

#[test]
fn spatial_drone_steps_per_axis() {
    let drone = SpatialDrone::new(DroneParams::default()).unwrap();
    let start = nalgebra::Vector6::new(1.0, 2.0, 3.0, 0.5, -0.5, 1.0);
    let u = drone.command(Vector3::new(1.0, -2.0, 0.5)).unwrap();
    let x = drone.step_mean(&start, &u).unwrap();
    let dense = dense_rollout(&drone, &start, &[*u.value()]);
    assert!((x - dense).amax() < FEW_FLOPS_ABS);
}

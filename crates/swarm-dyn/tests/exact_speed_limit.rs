//! The exact speed limit (issue 15, point 1): the admissible commands are the disc
//! `|b v_0 + f_v u| <= Vmax` that moves with the velocity. Oracles: the exact continuous
//! velocity sampled densely inside every interval, closed forms, dense `E x + F u`
//! rollouts, a brute-force grid over the rendezvous velocities, and random feasible
//! perturbations of the solver's optimum.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a failure is a test failure

mod common;

use common::tolerance::{
    CLOSED_FORM_REL, EXACT_EFFORT_REL, EXACT_HIT, FEW_FLOPS_REL, GRID_EFFORT_REL, SPEED_REL,
};
use common::{dense_position, paper_drone, values};
use nalgebra::{Vector2, Vector4};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, DroneParams, FollowSettings, PlanarDrone, SpeedLimit, SpeedLimitKind};

type V2 = Vector2<f64>;

/// The exact velocity inside an interval (oracle, independent of the crate's `E`, `F`):
/// `v(t) = e^{-g t} v0 + (1 - e^{-g t}) u / g` (`v0 + u t` at `g = 0`).
fn exact_velocity(g: f64, v0: V2, u: V2, t: f64) -> V2 {
    if g == 0.0 {
        return v0 + u * t;
    }
    let w = (-g * t).exp();
    v0 * w + u * ((1.0 - w) / g)
}

/// 64 instants per interval.
const SUBSAMPLES: usize = 64;

/// The largest speed over a command sequence from `v0`, sampled at 64 instants per
/// interval from the exact continuous solution (the dense-time oracle).
fn dense_max_speed(g: f64, dt: f64, v0: V2, commands: &[Command<2>]) -> f64 {
    let mut v = v0;
    let mut max = v0.norm();
    for c in commands {
        for s in 1..=SUBSAMPLES {
            let t = dt * s as f64 / SUBSAMPLES as f64;
            max = max.max(exact_velocity(g, v, *c.value(), t).norm());
        }
        v = exact_velocity(g, v, *c.value(), dt);
    }
    max
}

fn exact(params: DroneParams) -> PlanarDrone {
    PlanarDrone::new(params)
        .unwrap()
        .with_speed_limit_kind(SpeedLimitKind::Exact)
}

fn polar(r: f64, theta: f64) -> V2 {
    V2::new(theta.cos(), theta.sin()) * r
}

fn state(p: V2, v: V2) -> Vector4<f64> {
    Vector4::new(p[0], p[1], v[0], v[1])
}

#[test]
fn exact_disc_from_rest_is_1_58_times_the_fixed_disc_at_g_d_equal_1() {
    let params = DroneParams {
        interval: 1.0,
        viscosity: 1.0,
        vmax: 20.0,
        ..DroneParams::default()
    };
    let drone = exact(params);
    let disc = drone.admissible_disc(&V2::zeros());
    // Closed form: radius Vmax / f_v = g Vmax / (1 - e^{-gD}); ratio 1 / (1 - e^{-1}).
    let ratio = disc.radius / (params.viscosity * params.vmax);
    let closed = 1.0 / (1.0 - (-1.0f64).exp());
    assert!((ratio - closed).abs() <= CLOSED_FORM_REL * closed);
    assert!((ratio - 1.581_976_7).abs() < 1e-7, "ratio {ratio}");
    assert!(disc.center.norm() == 0.0);
    // The first command on its boundary reaches Vmax exactly at t = D, and not before.
    let u = drone
        .project_command(&V2::zeros(), &V2::new(1e6, 0.0))
        .unwrap();
    assert!((u.norm() - closed * 20.0).abs() <= CLOSED_FORM_REL * 40.0);
    let end = exact_velocity(1.0, V2::zeros(), *u.value(), 1.0);
    assert!((end.norm() - 20.0).abs() <= CLOSED_FORM_REL * 20.0);
    assert!(dense_max_speed(1.0, 1.0, V2::zeros(), &[u]) <= 20.0 * (1.0 + SPEED_REL));
    // The disc kind keeps the paper's disc.
    let disc_model = PlanarDrone::new(params).unwrap();
    assert_eq!(disc_model.speed_limit_kind(), SpeedLimitKind::Disc);
    assert!((disc_model.admissible_disc(&V2::zeros()).radius - 20.0).abs() <= 1e-15);
}

/// Necessity of the exact disc: a command just outside it (radius + 1e-6 relative) breaks
/// `Vmax` at the end of the interval in the dense-time oracle, from any velocity; the
/// fixed disc is not necessary (a command 1.5x outside it stays within `Vmax` from rest).
#[test]
fn exact_disc_rejects_any_command_just_outside_it() {
    let drone = paper_drone().with_speed_limit_kind(SpeedLimitKind::Exact);
    let (g, vmax) = (0.4, 15.0);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..200 {
        let v0 = polar(rng.random::<f64>() * vmax, rng.random::<f64>() * 6.3);
        let disc = drone.admissible_disc(&v0);
        let u = disc.center + polar(disc.radius * (1.0 + 1e-6), rng.random::<f64>() * 6.3);
        assert!(dense_max_speed(g, 1.0, v0, &[Command::zero()]) <= vmax * (1.0 + SPEED_REL));
        let end = exact_velocity(g, v0, u, 1.0);
        assert!(
            end.norm() > vmax,
            "outside the disc but |v(D)| = {}",
            end.norm()
        );
        assert!(drone.admissible_command(&v0, &u).is_err());
    }
    let fixed = 0.4 * 15.0;
    let beyond = V2::new(1.5 * fixed, 0.0);
    assert!(exact_velocity(g, V2::zeros(), beyond, 1.0).norm() < vmax);
    assert!(paper_drone().command(beyond).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, rng_seed: proptest::test_runner::RngSeed::Fixed(0x54cf759a),
        ..ProptestConfig::default() })]

    /// Sufficiency: projected commands (random, many on the boundary) keep the dense-time
    /// speed within `Vmax` over whole sequences, for any `g >= 0` (drag-free included).
    #[test]
    fn exact_disc_commands_never_exceed_vmax_at_any_instant(
        g in prop_oneof![Just(0.0), 0.02f64..3.0],
        dt in 0.05f64..4.0,
        vmax in 0.5f64..60.0,
        v0_frac in prop_oneof![Just(1.0), 0.0f64..=1.0],
        v0_angle in 0.0f64..std::f64::consts::TAU,
        cmds in prop::collection::vec((0.0f64..3.0, 0.0f64..std::f64::consts::TAU), 1..20),
    ) {
        let drone = exact(DroneParams { interval: dt, viscosity: g, vmax, accel_psd: 0.1, fix_std: 1.0 });
        let v0 = polar(v0_frac * vmax, v0_angle);
        let mut x = state(V2::zeros(), v0);
        let mut commands = Vec::new();
        for &(f, th) in &cmds {
            let v = PlanarDrone::velocity(&x);
            let disc = drone.admissible_disc(&v);
            let c = drone.project_command(&v, &(disc.center + polar(f * disc.radius, th))).unwrap();
            x = drone.step_mean(&x, &c).unwrap();
            commands.push(c);
        }
        let max = dense_max_speed(g, dt, v0, &commands);
        prop_assert!(max <= vmax * (1.0 + SPEED_REL), "max {max} vmax {vmax}");
        let (sampled, first) = drone.path_max_speed(&state(V2::zeros(), v0), &commands).unwrap();
        prop_assert!(first.is_none());
        // Sampled maximum = dense maximum (the maximum over an interval is at its ends).
        prop_assert!((sampled - max).abs() <= CLOSED_FORM_REL * (1.0 + vmax));
    }

    /// Exact rendezvous: reachable points are met (miss < 1e-9 m), unreachable ones missed
    /// by exactly `|d| - R`, and every plan (rendezvous then follow) keeps the dense-time
    /// speed within `Vmax`.
    #[test]
    fn exact_rendezvous_and_follow_never_exceed_vmax(
        g in 0.05f64..2.0,
        v0_frac in 0.0f64..=1.0,
        v0_angle in 0.0f64..std::f64::consts::TAU,
        target in (-300.0f64..300.0, -300.0f64..300.0),
        j in 1usize..10,
        extra in 0usize..6,
    ) {
        let params = DroneParams { interval: 1.0, viscosity: g, vmax: 15.0, accel_psd: 0.1, fix_std: 1.0 };
        let drone = exact(params);
        let v0 = polar(v0_frac * 15.0, v0_angle);
        let start = state(V2::new(3.0, -2.0), v0);
        let p = V2::new(target.0, target.1);
        let (mut commands, report) = drone.rendezvous(&start, &p, j).unwrap();
        let (c1, _) = drone.velocity_position_coefficients();
        let dist = (p - (V2::new(3.0, -2.0) + v0 * c1)).norm();
        let miss = (dense_position(&drone, &start, &values(&commands)) - p).norm();
        if report.reached {
            prop_assert!(miss <= EXACT_HIT * (1.0 + p.norm()), "miss {miss}");
        } else {
            let expected = dist - report.reach_radius;
            prop_assert!((miss - expected).abs() <= FEW_FLOPS_REL * 1e3 * (1.0 + dist), "{miss} vs {expected}");
        }
        let path: Vec<V2> = (1..=extra).map(|m| p + V2::new(4.0, -2.0) * m as f64).collect();
        let mut mid = vec![Vector4::zeros(); j];
        drone.mean_path_into(&start, &commands, &mut mid).unwrap();
        let mut tail = vec![Command::zero(); extra];
        drone.follow_into(&mid[j - 1], &p, &path, &FollowSettings::default(), &mut tail).unwrap();
        commands.extend(tail);
        prop_assert!(dense_max_speed(g, 1.0, v0, &commands) <= 15.0 * (1.0 + SPEED_REL));
    }
}

/// The exact reach radius `Vmax ((j - 1) D + c_2)` against the dense rollout of the
/// constant full-speed velocity sequence (which attains it), and the gain over the disc.
#[test]
fn exact_reach_radius_matches_the_full_speed_rollout() {
    for g in [0.1, 0.4, 1.0, 2.5] {
        let params = DroneParams {
            interval: 1.0,
            viscosity: g,
            vmax: 15.0,
            ..DroneParams::default()
        };
        let drone = exact(params);
        let disc = PlanarDrone::new(params).unwrap();
        for j in 1..=8 {
            // Commands that hold v_m = Vmax e_1 from rest, rolled out densely.
            let mut x = Vector4::zeros();
            let mut cmds = Vec::new();
            for _ in 0..j {
                let v = PlanarDrone::velocity(&x);
                let (b, fv) = drone.velocity_coefficients();
                let u = (V2::new(15.0, 0.0) - v * b) / fv;
                let c = drone.admissible_command(&v, &u).unwrap();
                x = drone.step_mean(&x, &c).unwrap();
                cmds.push(*c.value());
            }
            let reach = dense_position(&drone, &Vector4::zeros(), &cmds)[0];
            let r = drone.exact_reach_radius(j);
            assert!(
                (reach - r).abs() <= CLOSED_FORM_REL * (1.0 + r),
                "g {g} j {j}"
            );
            assert!(
                r >= disc.reach_radius(j),
                "the exact set reaches at least as far"
            );
        }
    }
}

/// A point between the disc's reach and the exact reach at step 1 (from rest, `g D = 1`):
/// the disc limit misses it, the exact one meets it (checked by the dense rollout); the
/// reach ratio at `j = 1` from rest is the command ratio `1 / (1 - e^{-1}) = 1.58`.
#[test]
fn exact_rendezvous_meets_points_beyond_the_disc_reach() {
    let params = DroneParams {
        interval: 1.0,
        viscosity: 1.0,
        vmax: 20.0,
        ..DroneParams::default()
    };
    let disc = PlanarDrone::new(params).unwrap();
    let drone = exact(params);
    let start = Vector4::zeros();
    let r_disc = disc.reach_radius(1);
    let r_exact = drone.exact_reach_radius(1);
    // From rest the first step's reach ratio equals the command ratio 1 / (1 - e^{-1}).
    let closed = 1.0 / (1.0 - (-1.0f64).exp());
    assert!((r_exact / r_disc - closed).abs() <= CLOSED_FORM_REL * closed);
    let p = V2::new(0.5 * (r_disc + r_exact), 0.0);
    let (_, rd) = disc.rendezvous(&start, &p, 1).unwrap();
    let (c, re) = drone.rendezvous(&start, &p, 1).unwrap();
    assert!(!rd.reached && rd.miss > 1.0);
    assert!(re.reached && re.miss <= EXACT_HIT * (1.0 + p.norm()));
    assert!((dense_position(&drone, &start, &values(&c)) - p).norm() <= EXACT_HIT * 10.0);
}

/// The least-effort commands, brute force: for `j = 2` the velocities are `v_1` (free in
/// its disc) and `v_2 = (d - γ_1 v_1) / γ_2`; a 401 x 401 grid over `v_1`, with the effort
/// of each feasible pair from commands recomputed by dense algebra, never beats the
/// solver by more than `EXACT_EFFORT_REL`, and comes within the grid's resolution of it.
#[test]
fn exact_rendezvous_effort_matches_a_brute_force_grid() {
    let drone = paper_drone().with_speed_limit_kind(SpeedLimitKind::Exact);
    let vmax = 15.0;
    let (b, fv) = drone.velocity_coefficients();
    let (c1, c2) = drone.velocity_position_coefficients();
    let (g1, g2) = (c1 + c2, c2);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for case in 0..6 {
        let v0 = polar(rng.random::<f64>() * vmax, rng.random::<f64>() * 6.3);
        let frac = [0.2, 0.5, 0.8, 0.95, 0.99, 0.6][case];
        let p = polar(
            frac * drone.exact_reach_radius(2),
            rng.random::<f64>() * 6.3,
        ) + v0 * c1;
        let start = state(V2::zeros(), v0);
        let (cmds, report) = drone.rendezvous(&start, &p, 2).unwrap();
        assert!(report.reached && report.least_effort);
        let ours: f64 = cmds.iter().map(|c| c.value().norm_squared()).sum();
        let d = p - v0 * c1;
        let mut best = f64::INFINITY;
        let n = 400;
        for ix in 0..=n {
            for iy in 0..=n {
                let v1 = V2::new(
                    -vmax + 2.0 * vmax * ix as f64 / n as f64,
                    -vmax + 2.0 * vmax * iy as f64 / n as f64,
                );
                let v2 = (d - v1 * g1) / g2;
                if v1.norm() > vmax || v2.norm() > vmax {
                    continue;
                }
                let u0 = (v1 - v0 * b) / fv;
                let u1 = (v2 - v1 * b) / fv;
                // The pair meets p (dense algebra).
                let hit = dense_position(&drone, &start, &[u0, u1]);
                assert!((hit - p).norm() < 1e-9 * (1.0 + p.norm()));
                best = best.min(u0.norm_squared() + u1.norm_squared());
            }
        }
        assert!(best.is_finite());
        assert!(
            ours <= best * (1.0 + EXACT_EFFORT_REL),
            "case {case}: ours {ours} grid {best}"
        );
        assert!(
            best <= ours * (1.0 + GRID_EFFORT_REL),
            "case {case}: grid {best} far above ours {ours}"
        );
    }
}

/// Random feasible perturbations of the optimum's velocities (keeping `Σ γ v = d` and
/// every `|v_m| <= Vmax`) never lower the effort beyond `EXACT_EFFORT_REL` (convexity:
/// no feasible descent direction means a global optimum).
fn perturbation_improvement(
    drone: &PlanarDrone,
    start: &Vector4<f64>,
    velocities: &[V2],
    seed: u64,
) -> f64 {
    let (b, fv) = drone.velocity_coefficients();
    let (c1, c2) = drone.velocity_position_coefficients();
    let j = velocities.len();
    let gamma = |m: usize| if m + 1 < j { c1 + c2 } else { c2 };
    let sum_g: f64 = (0..j).map(gamma).sum();
    let v0 = PlanarDrone::velocity(start);
    let effort = |vs: &[V2]| {
        let mut prev = v0;
        let mut e = 0.0;
        for v in vs {
            e += ((v - prev * b) / fv).norm_squared();
            prev = *v;
        }
        e
    };
    let base = effort(velocities);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best_gain: f64 = 0.0;
    for _ in 0..4000 {
        let scale = 10f64.powf(-4.0 * rng.random::<f64>());
        let mut delta: Vec<V2> = (0..j)
            .map(|_| V2::new(rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5) * scale)
            .collect();
        // Project out the equality: Σ γ δ = 0.
        let mut s = V2::zeros();
        for (m, dl) in delta.iter().enumerate() {
            s += dl * gamma(m);
        }
        let corr = s / sum_g;
        for dl in delta.iter_mut() {
            *dl -= corr;
        }
        let cand: Vec<V2> = velocities
            .iter()
            .zip(&delta)
            .map(|(v, dl)| v + dl)
            .collect();
        if cand.iter().any(|v| v.norm() > 15.0) {
            continue;
        }
        best_gain = best_gain.max(base - effort(&cand));
    }
    best_gain / base
}

fn rolled_velocities(drone: &PlanarDrone, start: &Vector4<f64>, cmds: &[Command<2>]) -> Vec<V2> {
    let mut path = vec![Vector4::zeros(); cmds.len()];
    drone.mean_path_into(start, cmds, &mut path).unwrap();
    path.iter().map(PlanarDrone::velocity).collect()
}

#[test]
fn exact_rendezvous_effort_survives_feasible_perturbations() {
    let drone = paper_drone().with_speed_limit_kind(SpeedLimitKind::Exact);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for case in 0..8 {
        let j = 2 + case % 5;
        let v0 = polar(rng.random::<f64>() * 15.0, rng.random::<f64>() * 6.3);
        let start = state(V2::zeros(), v0);
        let (c1, _) = drone.velocity_position_coefficients();
        let p = polar(
            (0.3 + 0.65 * rng.random::<f64>()) * drone.exact_reach_radius(j),
            rng.random::<f64>() * 6.3,
        ) + v0 * c1;
        let (cmds, report) = drone.rendezvous(&start, &p, j).unwrap();
        assert!(report.reached && report.least_effort);
        let vs = rolled_velocities(&drone, &start, &cmds);
        let gain = perturbation_improvement(&drone, &start, &vs, case as u64);
        assert!(
            gain <= EXACT_EFFORT_REL,
            "case {case} j {j}: perturbation gains {gain}"
        );
    }
}

/// Negative control of the perturbation check: the constant-velocity sequence
/// `v_m = d / Σ γ` (an exact hit, not least effort) is improved by the same check.
#[test]
fn exact_rendezvous_effort_check_rejects_the_constant_velocity_sequence() {
    let drone = paper_drone().with_speed_limit_kind(SpeedLimitKind::Exact);
    let (c1, c2) = drone.velocity_position_coefficients();
    let j = 4;
    let v0 = V2::new(10.0, 5.0);
    let start = state(V2::zeros(), v0);
    let p = V2::new(-20.0, 30.0) + v0 * c1;
    let sum_g = 3.0 * (c1 + c2) + c2;
    let vs = vec![(p - v0 * c1) / sum_g; j];
    let gain = perturbation_improvement(&drone, &start, &vs, 1);
    assert!(gain > 100.0 * EXACT_EFFORT_REL, "gain {gain}");
}

/// The climb's retraction: a single-command change that would push a later velocity
/// above `Vmax` (later commands unchanged) is pulled back so that the whole path stays
/// admissible, and the pulled-back command is as far along the move as allowed (a 1e-6
/// further step breaks the limit).
#[test]
fn retracted_command_keeps_later_velocities_within_vmax() {
    let drone = paper_drone().with_speed_limit_kind(SpeedLimitKind::Exact);
    let start = Vector4::zeros();
    // From rest: hold v_1 = 0, then jump to v_2 = 15 e_1 (on the limit) and hold it.
    let (b, fv) = drone.velocity_coefficients();
    let mut x = start;
    let mut cmds = Vec::new();
    let mut states = vec![x];
    for k in 0..5 {
        let v = PlanarDrone::velocity(&x);
        let want = if k == 0 {
            V2::zeros()
        } else {
            V2::new(15.0, 0.0)
        };
        let c = drone.project_command(&v, &((want - v * b) / fv)).unwrap();
        x = drone.step_mean(&x, &c).unwrap();
        cmds.push(c);
        states.push(x);
    }
    // Move command 0: its own disc allows it, the later (fixed) commands do not.
    let k = 0;
    let wish = cmds[k].value() + V2::new(-0.2, 5.0);
    let v_k = PlanarDrone::velocity(&states[k]);
    let own = drone.project_command(&v_k, &wish).unwrap();
    assert_eq!(own.value(), &wish, "inside its own disc");
    let mut naive = cmds.clone();
    naive[k] = own;
    let (_, first) = drone.path_max_speed(&start, &naive).unwrap();
    assert!(
        first.is_some(),
        "the own-disc projection alone breaks a later step"
    );
    assert!(dense_max_speed(0.4, 1.0, V2::zeros(), &naive) > 15.0 * (1.0 + SPEED_REL));
    let r = drone.retract_command(&states, k, &cmds[k], &wish).unwrap();
    let mut moved = cmds.clone();
    moved[k] = r;
    let (max, first) = drone.path_max_speed(&start, &moved).unwrap();
    assert!(first.is_none(), "max {max}");
    assert!(dense_max_speed(0.4, 1.0, V2::zeros(), &moved) <= 15.0 * (1.0 + SPEED_REL));
    assert!(r.value() != cmds[k].value(), "the retraction still moves");
    // Maximal: a little further along the move breaks the limit.
    let further = cmds[k].value() + (r.value() - cmds[k].value()) * (1.0 + 1e-6);
    let loose = SpeedLimit::new(1.0, 1e6).unwrap();
    let mut beyond = cmds.clone();
    beyond[k] = Command::new(&loose, further).unwrap();
    let (_, first) = drone.path_max_speed(&start, &beyond).unwrap();
    assert!(first.is_some());
}

/// A sequence planned from another start (a receding-horizon warm start) is made
/// admissible from the new start; an admissible one is left unchanged.
#[test]
fn make_admissible_repairs_a_shifted_sequence_and_keeps_an_admissible_one() {
    let drone = paper_drone().with_speed_limit_kind(SpeedLimitKind::Exact);
    let start = state(V2::zeros(), V2::new(5.0, 0.0));
    let (mut cmds, _) = drone.rendezvous(&start, &V2::new(60.0, 10.0), 5).unwrap();
    let before = cmds.clone();
    assert_eq!(drone.make_admissible(&start, &mut cmds).unwrap(), 0);
    assert_eq!(before, cmds);
    let moved = state(V2::zeros(), V2::new(14.5, 3.0));
    let (_, first) = drone.path_max_speed(&moved, &cmds).unwrap();
    assert!(
        first.is_some(),
        "the sequence breaks the limit from the moved start"
    );
    assert!(drone.make_admissible(&moved, &mut cmds).unwrap() > 0);
    let (_, first) = drone.path_max_speed(&moved, &cmds).unwrap();
    assert!(first.is_none());
}

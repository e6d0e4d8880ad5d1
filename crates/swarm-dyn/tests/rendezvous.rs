//! Rendezvous `S_ij`: reached points are hit to 1e-6 m; unreachable ones are optimal by
//! random admissible perturbations, the KKT conditions, brute force and an independent
//! projected-gradient solver; the follow controller and the whole matrix.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a failure is a test failure

mod common;

use common::tolerance::{
    BRUTE_FORCE_SLACK, FEW_FLOPS_ABS, FEW_FLOPS_REL, FEW_ULPS, FOLLOW_CONVERGED, FOLLOW_SETTLED,
    INSIDE_MARGIN, KKT_REL, OPTIMALITY_REL, PARTIAL_COMMAND_REL, REACHED_MISS, ROLLOUT_REL,
    UNREACHABLE_MARGIN,
};
use common::{dense_gains, dense_position, paper_drone, values};
use nalgebra::{Vector2, Vector4};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{Command, DroneParams, Error, FollowSettings, PlanarDrone, RendezvousTable};

type V2 = Vector2<f64>;

fn polar(r: f64, theta: f64) -> V2 {
    V2::new(theta.cos(), theta.sin()) * r
}

fn random_in_disc(rng: &mut ChaCha8Rng, radius: f64) -> V2 {
    let r = radius * rng.random::<f64>().sqrt();
    polar(r, rng.random::<f64>() * std::f64::consts::TAU)
}

fn miss(drone: &PlanarDrone, start: &Vector4<f64>, u: &[V2], p: &V2) -> f64 {
    (dense_position(drone, start, u) - p).norm()
}

fn effort(u: &[V2]) -> f64 {
    u.iter().map(|x| x.norm_squared()).sum()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, rng_seed: proptest::test_runner::RngSeed::Fixed(0x4b3d2b76),
        ..ProptestConfig::default() })]

    #[test]
    fn reachable_point_is_hit_within_a_micrometre(
        g in 0.05f64..2.0,
        dt in 0.2f64..3.0,
        vmax in 1.0f64..40.0,
        v0 in (0.0f64..=1.0, 0.0f64..std::f64::consts::TAU),
        j in 1usize..=50,
        frac in prop_oneof![Just(1.0), 0.0f64..=1.0],
        angle in 0.0f64..std::f64::consts::TAU,
    ) {
        let drone = PlanarDrone::new(DroneParams { interval: dt, viscosity: g, vmax, ..DroneParams::default() }).unwrap();
        let v = polar(v0.0 * vmax, v0.1);
        let start = Vector4::new(100.0, -40.0, v[0], v[1]);
        // A point inside the reachable disc (the margin keeps it strictly inside at frac = 1).
        let free = drone.coasting_position(&start, j);
        let p = free + polar(frac * (1.0 - INSIDE_MARGIN) * drone.reach_radius(j), angle);
        let (cmds, report) = drone.rendezvous(&start, &p, j).unwrap();
        prop_assert!(report.reached);
        prop_assert!(report.miss < REACHED_MISS, "miss {}", report.miss);
        prop_assert!(miss(&drone, &start, &values(&cmds), &p) < REACHED_MISS);
        prop_assert!(cmds.iter().all(|c| c.norm() <= drone.speed_limit().command_bound()));
    }
}

/// The gains `α_{j-1-k}` of the commands, from dense powers.
fn gains_of_commands(drone: &PlanarDrone, j: usize) -> Vec<f64> {
    let mut g = dense_gains(drone, j);
    g.reverse();
    g
}

#[test]
fn coasting_position_and_reach_radius_match_dense_algebra() {
    let drone = paper_drone();
    let start = Vector4::new(1.0, 2.0, -3.0, 4.0);
    for j in [1, 2, 6, 20, 50] {
        let coast = dense_position(&drone, &start, &vec![V2::zeros(); j]);
        assert!(
            (drone.coasting_position(&start, j) - coast).norm()
                < FEW_FLOPS_REL * (1.0 + coast.norm())
        );
        let sum: f64 = dense_gains(&drone, j).iter().sum();
        let r = drone.speed_limit().command_bound() * sum;
        assert!((drone.reach_radius(j) - r).abs() < FEW_FLOPS_REL * r);
        let mut gains = vec![0.0; j];
        drone.position_gains_into(&mut gains);
        for (a, b) in gains.iter().zip(dense_gains(&drone, j)) {
            assert!((a - b).abs() < FEW_FLOPS_REL * (1.0 + b));
        }
    }
}

#[test]
fn unreachable_point_is_not_improved_by_any_random_admissible_sequence() {
    let drone = paper_drone();
    let u_max = drone.speed_limit().command_bound();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for case in 0..40 {
        let j = 1 + case % 12;
        let start = Vector4::new(
            0.0,
            0.0,
            5.0 * (case as f64).cos(),
            5.0 * (case as f64).sin(),
        );
        let free = drone.coasting_position(&start, j);
        let p = free
            + polar(
                drone.reach_radius(j) * (1.05 + case as f64),
                case as f64 * 0.9,
            );
        let (cmds, report) = drone.rendezvous(&start, &p, j).unwrap();
        assert!(!report.reached);
        assert_eq!(report.saturated, j);
        let ours = values(&cmds);
        let best = miss(&drone, &start, &ours, &p);
        assert!((best - report.miss).abs() < ROLLOUT_REL * (1.0 + best));
        assert!(
            (report.miss - (report.free_miss - report.reach_radius)).abs()
                < ROLLOUT_REL * (1.0 + best)
        );
        let slack = OPTIMALITY_REL * (1.0 + p.norm() + best);
        for trial in 0..400 {
            // Small admissible perturbations of ours, and uniformly random sequences.
            let other: Vec<V2> = if trial % 2 == 0 {
                let eps = 10f64.powi(-(trial % 7));
                ours.iter()
                    .map(|u| {
                        let w = u + random_in_disc(&mut rng, eps * u_max);
                        *Command::clamped(drone.speed_limit(), w).unwrap().value()
                    })
                    .collect()
            } else {
                (0..j).map(|_| random_in_disc(&mut rng, u_max)).collect()
            };
            assert!(other.iter().all(|u| u.norm() <= u_max));
            assert!(
                miss(&drone, &start, &other, &p) >= best - slack,
                "case {case} trial {trial}"
            );
        }
    }
}

#[test]
fn unreachable_solution_satisfies_the_kkt_conditions() {
    // minimise f(u) = ½ |Σ α_k u_k - d|² s.t. ½ (|u_k|² - U²) <= 0:
    // stationarity α_k r + λ_k u_k = 0 with r = Σ α u - d, λ_k >= 0, λ_k (|u_k| - U) = 0.
    let drone = paper_drone();
    let u_max = drone.speed_limit().command_bound();
    for j in [1, 2, 3, 6, 20, 50] {
        let start = Vector4::new(10.0, -5.0, 3.0, 1.0);
        let p = drone.coasting_position(&start, j) + polar(2.0 * drone.reach_radius(j) + 7.0, 1.1);
        let (cmds, _) = drone.rendezvous(&start, &p, j).unwrap();
        let u = values(&cmds);
        let r = dense_position(&drone, &start, &u) - p;
        for (k, (uk, ak)) in u.iter().zip(gains_of_commands(&drone, j)).enumerate() {
            let grad = r * ak;
            let lambda = -grad.dot(uk) / uk.norm_squared();
            assert!(lambda >= 0.0, "j {j} k {k}");
            let residual = (grad + uk * lambda).norm();
            assert!(residual <= KKT_REL * grad.norm(), "j {j} k {k}: {residual}");
            assert!((uk.norm() - u_max).abs() <= FEW_FLOPS_REL * u_max); // active: slackness holds
        }
    }
}

#[test]
fn reachable_solution_satisfies_the_least_effort_kkt_conditions() {
    // minimise ½ Σ |u_k|² s.t. Σ α_k u_k = d, |u_k| <= U:
    // u_k (1 + λ_k) = μ α_k d̂ with λ_k >= 0 and λ_k = 0 unless |u_k| = U; so an unsaturated
    // command is μ α_k d̂ for one common μ, a saturated one has μ α_k >= U.
    let drone = paper_drone();
    let u_max = drone.speed_limit().command_bound();
    let start = Vector4::new(0.0, 0.0, -4.0, 2.0);
    for j in [2, 3, 6, 20, 50] {
        for frac in [0.1, 0.5, 0.9, 0.99] {
            let free = drone.coasting_position(&start, j);
            let d = polar(frac * drone.reach_radius(j), 0.3);
            let (cmds, report) = drone.rendezvous(&start, &(free + d), j).unwrap();
            assert!(report.reached);
            let u = values(&cmds);
            let alpha = gains_of_commands(&drone, j);
            let dhat = d.normalize();
            let unsat: Vec<usize> = (0..j)
                .filter(|&k| u[k].norm() < u_max * (1.0 - FEW_FLOPS_REL))
                .collect();
            assert!(!unsat.is_empty());
            let mu = u[unsat[0]].dot(&dhat) / alpha[unsat[0]];
            assert!(mu > 0.0);
            for k in 0..j {
                if unsat.contains(&k) {
                    assert!(
                        (u[k] - dhat * (mu * alpha[k])).norm() <= KKT_REL * u_max,
                        "j {j} k {k}"
                    );
                } else {
                    assert!((u[k] - dhat * u_max).norm() <= KKT_REL * u_max);
                    assert!(mu * alpha[k] >= u_max * (1.0 - KKT_REL));
                }
            }
            assert_eq!(report.saturated, j - unsat.len());
        }
    }
}

#[test]
fn reachable_solution_has_least_effort_among_random_exact_hits() {
    // Perturb within the null space of u -> Σ α_k u_k (so the hit stays exact): no
    // admissible perturbation lowers the effort.
    let drone = paper_drone();
    let u_max = drone.speed_limit().command_bound();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let start = Vector4::new(0.0, 0.0, 1.0, 1.0);
    for j in [2, 4, 6, 12] {
        for frac in [0.2, 0.7, 0.95] {
            let p = drone.coasting_position(&start, j) + polar(frac * drone.reach_radius(j), 2.0);
            let (cmds, report) = drone.rendezvous(&start, &p, j).unwrap();
            let ours = values(&cmds);
            let alpha = gains_of_commands(&drone, j);
            let s2: f64 = alpha.iter().map(|a| a * a).sum();
            for _ in 0..500 {
                let eps = 10f64.powi(-(rng.random_range(0..5)));
                let mut z: Vec<V2> = (0..j)
                    .map(|_| random_in_disc(&mut rng, eps * u_max))
                    .collect();
                let sum: V2 = z.iter().zip(&alpha).map(|(zk, a)| zk * *a).sum();
                for (zk, a) in z.iter_mut().zip(&alpha) {
                    *zk -= sum * (*a / s2);
                }
                let other: Vec<V2> = ours.iter().zip(&z).map(|(u, zk)| u + zk).collect();
                if other.iter().any(|u| u.norm() > u_max) {
                    continue;
                }
                assert!(miss(&drone, &start, &other, &p) < REACHED_MISS);
                assert!(effort(&other) >= report.effort * (1.0 - OPTIMALITY_REL));
            }
        }
    }
}

/// All command sequences of a polar grid over each disc: `nr` radii, `nt` angles.
fn disc_grid(u_max: f64, nr: usize, nt: usize) -> Vec<V2> {
    let mut out = vec![V2::zeros()];
    for ir in 1..=nr {
        for it in 0..nt {
            out.push(polar(
                u_max * ir as f64 / nr as f64,
                std::f64::consts::TAU * it as f64 / nt as f64,
            ));
        }
    }
    out
}

#[test]
fn rendezvous_agrees_with_brute_force_over_the_command_discs_for_one_and_two_steps() {
    // Every admissible u is within h = U (1/nr + π/nt) of a grid point, so the grid's best
    // miss exceeds the optimum by at most h Σ α; and it can never beat the optimum.
    let drone = paper_drone();
    let u_max = drone.speed_limit().command_bound();
    let (nr, nt) = (24, 96);
    let grid = disc_grid(u_max, nr, nt);
    let h = u_max * (1.0 / nr as f64 + std::f64::consts::PI / nt as f64);
    let start = Vector4::new(0.0, 0.0, 6.0, -2.0);
    for j in [1usize, 2] {
        let alpha = gains_of_commands(&drone, j);
        let grid_error = h * alpha.iter().sum::<f64>();
        for (case, scale) in [0.3, 0.8, 0.999, 1.001, 1.3, 3.0].iter().enumerate() {
            let p = drone.coasting_position(&start, j)
                + polar(scale * drone.reach_radius(j), 0.7 + case as f64);
            let (cmds, report) = drone.rendezvous(&start, &p, j).unwrap();
            let mut brute = f64::INFINITY;
            if j == 1 {
                for u in &grid {
                    brute = brute.min(miss(&drone, &start, &[*u], &p));
                }
            } else {
                // Positions are affine: precompute each disc's contribution.
                let free = drone.coasting_position(&start, 2);
                for u0 in &grid {
                    let base = free + u0 * alpha[0] - p;
                    for u1 in &grid {
                        brute = brute.min((base + u1 * alpha[1]).norm());
                    }
                }
            }
            let ours = miss(&drone, &start, &values(&cmds), &p);
            assert!(
                ours <= brute + BRUTE_FORCE_SLACK,
                "j {j} scale {scale}: ours {ours} brute {brute}"
            );
            assert!(
                brute <= ours + grid_error,
                "j {j} scale {scale}: ours {ours} brute {brute}"
            );
            assert_eq!(report.reached, *scale <= 1.0);
        }
    }
}

#[test]
fn least_effort_agrees_with_brute_force_for_two_steps() {
    // j = 2, reachable: min t0² + t1² s.t. α0 t0 + α1 t1 = |d|, |t_k| <= U (the commands
    // are parallel to d): a fine grid over t0 with t1 solved from the constraint.
    let drone = paper_drone();
    let u_max = drone.speed_limit().command_bound();
    let alpha = gains_of_commands(&drone, 2);
    let start = Vector4::zeros();
    for frac in [0.1, 0.6, 0.9, 0.999] {
        let dist = frac * drone.reach_radius(2);
        let p = drone.coasting_position(&start, 2) + V2::new(dist, 0.0);
        let (_, report) = drone.rendezvous(&start, &p, 2).unwrap();
        let n = 200_000;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let t0 = -u_max + 2.0 * u_max * i as f64 / n as f64;
            let t1 = (dist - alpha[0] * t0) / alpha[1];
            if t1.abs() <= u_max {
                best = best.min(t0 * t0 + t1 * t1);
            }
        }
        // Grid step δ = 2U/n moves the effort by at most ~2 U δ (1 + α0/α1)².
        let grid_error =
            2.0 * u_max * (2.0 * u_max / n as f64) * (1.0 + alpha[0] / alpha[1]).powi(2);
        assert!(report.effort <= best + BRUTE_FORCE_SLACK, "frac {frac}");
        assert!(best <= report.effort + grid_error, "frac {frac}");
    }
}

/// An independent solver: FISTA (Beck & Teboulle 2009) on ½ |G u - d|² with the
/// projection onto the discs, step 1/L with L = λ_max(GᵀG) = Σ α² (G is a row of α's).
fn fista_miss(drone: &PlanarDrone, start: &Vector4<f64>, p: &V2, j: usize, iters: usize) -> f64 {
    let u_max = drone.speed_limit().command_bound();
    let alpha = gains_of_commands(drone, j);
    let d = p - drone.coasting_position(start, j);
    let l: f64 = alpha.iter().map(|a| a * a).sum();
    let mut u = vec![V2::zeros(); j];
    let mut y = u.clone();
    let mut t = 1.0f64;
    for _ in 0..iters {
        let r: V2 = y.iter().zip(&alpha).map(|(yk, a)| yk * *a).sum::<V2>() - d;
        let next: Vec<V2> = y
            .iter()
            .zip(&alpha)
            .map(|(yk, a)| {
                let w = yk - r * (*a / l);
                if w.norm() > u_max {
                    w * (u_max / w.norm())
                } else {
                    w
                }
            })
            .collect();
        let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
        y = next
            .iter()
            .zip(&u)
            .map(|(n, o)| n + (n - o) * ((t - 1.0) / t_next))
            .collect();
        u = next;
        t = t_next;
    }
    miss(drone, start, &u, p)
}

#[test]
fn rendezvous_miss_is_never_worse_than_an_independent_projected_gradient_solver() {
    let drone = paper_drone();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for j in [3usize, 6, 20, 50] {
        for _ in 0..10 {
            let start = Vector4::new(
                0.0,
                0.0,
                rng.random_range(-10.0..10.0),
                rng.random_range(-10.0..10.0),
            );
            let scale = rng.random_range(0.2..3.0);
            let p = drone.coasting_position(&start, j)
                + random_in_disc(&mut rng, scale * drone.reach_radius(j));
            let (cmds, _) = drone.rendezvous(&start, &p, j).unwrap();
            let ours = miss(&drone, &start, &values(&cmds), &p);
            let theirs = fista_miss(&drone, &start, &p, j, 3000);
            assert!(
                ours <= theirs + OPTIMALITY_REL * (1.0 + p.norm()),
                "j {j}: ours {ours} fista {theirs}"
            );
        }
    }
}

#[test]
fn point_on_the_coasting_path_needs_no_command() {
    let drone = paper_drone();
    let start = Vector4::new(5.0, 5.0, 2.0, -1.0);
    let p = drone.coasting_position(&start, 4);
    let (cmds, report) = drone.rendezvous(&start, &p, 4).unwrap();
    assert!(report.reached && report.effort == 0.0 && report.miss < FEW_FLOPS_ABS);
    assert!(cmds.iter().all(|c| c.norm() == 0.0));
}

#[test]
fn far_inside_the_reach_the_solution_is_the_minimum_norm_one() {
    // No command saturates: u_k = α_k d / Σ α² (the pseudo-inverse).
    let drone = paper_drone();
    let start = Vector4::zeros();
    let j = 6;
    let d = V2::new(3.0, -2.0);
    let p = drone.coasting_position(&start, j) + d;
    let (cmds, report) = drone.rendezvous(&start, &p, j).unwrap();
    assert_eq!(report.saturated, 0);
    let alpha = gains_of_commands(&drone, j);
    let s2: f64 = alpha.iter().map(|a| a * a).sum();
    for (c, a) in cmds.iter().zip(&alpha) {
        assert!((c.value() - d * (a / s2)).norm() < FEW_ULPS);
    }
}

#[test]
fn bad_rendezvous_inputs_are_typed_errors() {
    let drone = paper_drone();
    let start = Vector4::zeros();
    assert!(matches!(
        drone.rendezvous(&start, &V2::new(1.0, 1.0), 0),
        Err(Error::EmptySequence { .. })
    ));
    assert!(matches!(
        drone.rendezvous(&start, &V2::new(f64::NAN, 1.0), 3),
        Err(Error::NonFinite { .. })
    ));
    let bad = Vector4::new(0.0, f64::INFINITY, 0.0, 0.0);
    assert!(matches!(
        drone.rendezvous(&bad, &V2::new(1.0, 1.0), 3),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn follow_command_is_the_exact_constrained_minimiser() {
    // Brute force over a fine disc grid of J(u) = |p1 - P|² + ρ |v1 - V|² by dense E, F.
    let drone = paper_drone();
    let u_max = drone.speed_limit().command_bound();
    let grid = disc_grid(u_max, 120, 360);
    let settings = FollowSettings::default();
    let rho = settings.velocity_weight * drone.interval().powi(2);
    let cost = |x: &Vector4<f64>, u: &V2, p: &V2, v: &V2| {
        let y = drone.transition() * x + drone.input_matrix() * u;
        (V2::new(y[0], y[1]) - p).norm_squared() + rho * (V2::new(y[2], y[3]) - v).norm_squared()
    };
    for (x, p, v) in [
        (
            Vector4::new(0.0, 0.0, 1.0, 0.0),
            V2::new(2.0, 0.5),
            V2::new(2.0, 0.0),
        ),
        (
            Vector4::new(0.0, 0.0, 1.0, 0.0),
            V2::new(40.0, -30.0),
            V2::new(10.0, 0.0),
        ),
        (
            Vector4::new(3.0, 1.0, -5.0, 4.0),
            V2::new(3.0, 1.0),
            V2::zeros(),
        ),
    ] {
        let c = drone.follow_command(&x, &p, Some(&v), &settings).unwrap();
        let ours = cost(&x, c.value(), &p, &v);
        let brute = grid
            .iter()
            .map(|u| cost(&x, u, &p, &v))
            .fold(f64::INFINITY, f64::min);
        assert!(
            ours <= brute + BRUTE_FORCE_SLACK,
            "ours {ours} brute {brute}"
        );
        assert!(c.norm() <= u_max);
    }
}

#[test]
fn follow_controller_converges_onto_a_straight_path_at_constant_speed() {
    // A path at 8 m/s (< Vmax = 15): from an offset start the tracking error decays to
    // zero (the steady command g V zeroes both residuals).
    let drone = paper_drone();
    let w = V2::new(6.0, -5.3);
    let path: Vec<V2> = (1..=60).map(|k| w * k as f64).collect();
    let start = Vector4::new(-20.0, 15.0, 0.0, 0.0);
    let mut cmds = vec![Command::zero(); path.len()];
    drone
        .follow_into(
            &start,
            &V2::zeros(),
            &path,
            &FollowSettings::default(),
            &mut cmds,
        )
        .unwrap();
    let mut pos = vec![V2::zeros(); path.len()];
    drone.position_path_into(&start, &cmds, &mut pos).unwrap();
    let errors: Vec<f64> = pos.iter().zip(&path).map(|(a, b)| (a - b).norm()).collect();
    assert!(errors[0] > 1.0);
    assert!(errors[59] < FOLLOW_CONVERGED, "final error {}", errors[59]);
    assert!(errors[30..].iter().all(|e| *e < FOLLOW_SETTLED));
}

#[test]
fn rendezvous_table_entries_are_rendezvous_then_follow() {
    let drone = paper_drone();
    let points: Vec<V2> = (1..=6)
        .map(|k| V2::new(100.0 + 5.0 * k as f64, 40.0 - 2.0 * k as f64))
        .collect();
    let starts = [
        Vector4::zeros(),
        Vector4::new(100.0, 40.0, 5.0, -2.0),
        Vector4::new(-100.0, 0.0, 0.0, 5.0),
    ];
    let follow = FollowSettings::default();
    let table = drone.rendezvous_table(&starts, &points, &follow).unwrap();
    assert_eq!((table.drones(), table.horizon()), (3, 6));
    for (i, start) in starts.iter().enumerate() {
        for j in 1..=6 {
            let plan = table.plan(i, j).unwrap();
            let (head, report) = drone.rendezvous(start, &points[j - 1], j).unwrap();
            assert_eq!(&plan[..j], &head[..]);
            assert_eq!(table.report(i, j), Some(&report));
            let mut states = vec![Vector4::zeros(); j];
            drone.mean_path_into(start, &head, &mut states).unwrap();
            let mut tail = vec![Command::zero(); 6 - j];
            drone
                .follow_into(
                    &states[j - 1],
                    &points[j - 1],
                    &points[j..],
                    &follow,
                    &mut tail,
                )
                .unwrap();
            assert_eq!(&plan[j..], &tail[..]);
        }
    }
    assert!(table.plan(3, 1).is_none() && table.plan(0, 0).is_none() && table.plan(0, 7).is_none());
    // The close drone reaches every point; the far one only late.
    assert!((1..=6).all(|j| table.report(1, j).is_some_and(|r| r.reached)));
    assert!(!table.report(2, 1).is_some_and(|r| r.reached));
}

#[test]
fn rendezvous_table_refill_reuses_its_buffers_and_checks_inputs() {
    let drone = paper_drone();
    let models = [drone.clone()];
    let points = vec![V2::new(10.0, 0.0); 4];
    let starts = vec![Vector4::zeros(); 2];
    let mut table = RendezvousTable::new();
    table
        .compute_into(&models, &starts, &points, &FollowSettings::default())
        .unwrap();
    let first = table.clone();
    table
        .compute_into(&models, &starts, &points, &FollowSettings::default())
        .unwrap();
    assert_eq!(first, table);
    let f = FollowSettings::default();
    assert!(matches!(
        table.compute_into(&models, &[], &points, &f),
        Err(Error::EmptySequence { .. })
    ));
    assert!(matches!(
        table.compute_into(&models, &starts, &[], &f),
        Err(Error::EmptySequence { .. })
    ));
    let three = [drone.clone(), drone.clone(), drone];
    assert!(matches!(
        table.compute_into(&three, &starts, &points, &f),
        Err(Error::DimensionMismatch { .. })
    ));
    let bad = FollowSettings {
        velocity_weight: -1.0,
    };
    assert!(matches!(
        table.compute_into(&models, &starts, &points, &bad),
        Err(Error::InvalidParameter { .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, rng_seed: proptest::test_runner::RngSeed::Fixed(0x4b3d2b76),
        ..ProptestConfig::default() })]

    /// The unreachable optimum over random drones, starts and horizons, including points
    /// just outside the reachable disc (scale in (1, 1.01], where the residual is small
    /// and rounding matters most): no admissible sequence, random or a small perturbation
    /// of ours, misses by less, and the KKT conditions hold.
    #[test]
    fn unreachable_optimum_survives_perturbations_and_kkt_over_random_drones(
        g in 0.05f64..2.0,
        dt in 0.2f64..3.0,
        vmax in 1.0f64..40.0,
        v0 in (0.0f64..=1.0, 0.0f64..std::f64::consts::TAU),
        j in 1usize..=50,
        scale in prop_oneof![
            (0.0f64..=1.0).prop_map(|x| 1.0 + UNREACHABLE_MARGIN + (0.01 - UNREACHABLE_MARGIN) * x),
            1.01f64..5.0,
        ],
        angle in 0.0f64..std::f64::consts::TAU,
        seed in any::<u64>(),
    ) {
        let drone = PlanarDrone::new(DroneParams { interval: dt, viscosity: g, vmax, ..DroneParams::default() }).unwrap();
        let u_max = drone.speed_limit().command_bound();
        let v = polar(v0.0 * vmax, v0.1);
        let start = Vector4::new(0.0, 0.0, v[0], v[1]);
        let p = drone.coasting_position(&start, j) + polar(scale * drone.reach_radius(j), angle);
        let (cmds, report) = drone.rendezvous(&start, &p, j).unwrap();
        prop_assert!(!report.reached);
        prop_assert_eq!(report.saturated, j);
        let ours = values(&cmds);
        let best = miss(&drone, &start, &ours, &p);
        // Random and perturbed admissible sequences.
        let slack = OPTIMALITY_REL * (1.0 + p.norm() + best);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for trial in 0..100 {
            let other: Vec<V2> = if trial % 2 == 0 {
                let eps = 10f64.powi(-(trial % 7));
                ours.iter()
                    .map(|u| *Command::clamped(drone.speed_limit(), u + random_in_disc(&mut rng, eps * u_max)).unwrap().value())
                    .collect()
            } else {
                (0..j).map(|_| random_in_disc(&mut rng, u_max)).collect()
            };
            prop_assert!(miss(&drone, &start, &other, &p) >= best - slack, "trial {}", trial);
        }
        // KKT of min ½|Σ α_k u_k - d|² s.t. |u_k| <= U: α_k r + λ_k u_k = 0, λ_k >= 0,
        // every constraint active. The residual r is computed from positions of size
        // |p|, so it carries an absolute rounding error δ; the stationarity residual may
        // be off by α_k δ on top of the relative rounding.
        let r = dense_position(&drone, &start, &ours) - p;
        let delta = ROLLOUT_REL * (1.0 + p.norm());
        for (k, (uk, ak)) in ours.iter().zip(gains_of_commands(&drone, j)).enumerate() {
            let grad = r * ak;
            let lambda = -grad.dot(uk) / uk.norm_squared();
            prop_assert!(lambda >= -ak * delta / u_max, "k {}: λ {}", k, lambda);
            let residual = (grad + uk * lambda).norm();
            prop_assert!(residual <= KKT_REL * grad.norm() + ak * delta, "k {}: {}", k, residual);
            prop_assert!((uk.norm() - u_max).abs() <= FEW_FLOPS_REL * u_max);
        }
    }
}

#[test]
fn long_horizon_water_filling_hits_the_point_with_only_the_last_command_partial() {
    // D = 0.01 s over 3·10^4 steps (a 300 s horizon at a fine control rate): the gains run
    // from α_0 ≈ D²/2 to α_{j-1} ≈ j D², so Σ α² is ~10^14 times α_0². The point is
    // placed so that all commands but the last saturate and the last one is half the
    // bound: d = reach - U α_0 / 2. Subtracting the saturated squares from Σ α² loses
    // most digits of the small remainder (0.5% error in the last command here); the
    // suffix sum does not.
    let drone = PlanarDrone::new(DroneParams {
        interval: 0.01,
        viscosity: 1e-3,
        vmax: 20.0,
        ..DroneParams::default()
    })
    .unwrap();
    let u_max = drone.speed_limit().command_bound();
    let j = 30_000;
    let start = Vector4::new(5.0, -3.0, 1.0, 0.5);
    let alpha = gains_of_commands(&drone, j);
    assert!(alpha[j - 2] > 2.0 * alpha[j - 1]); // so only the last command is partial
    let dhat = V2::new(0.6, 0.8);
    let dist = drone.reach_radius(j) - 0.5 * u_max * alpha[j - 1];
    let p = drone.coasting_position(&start, j) + dhat * dist;
    let (cmds, report) = drone.rendezvous(&start, &p, j).unwrap();
    assert!(report.reached);
    assert_eq!(report.saturated, j - 1);
    let u = values(&cmds);
    let hit = miss(&drone, &start, &u, &p);
    assert!(hit < REACHED_MISS, "miss {hit}");
    let last = (u[j - 1] - dhat * (0.5 * u_max)).norm();
    assert!(last <= PARTIAL_COMMAND_REL * 0.5 * u_max, "last {last}");
    assert!(
        u[..j - 1]
            .iter()
            .all(|uk| (uk - dhat * u_max).norm() <= FEW_FLOPS_REL * u_max)
    );
}

#[test]
fn follow_command_rejects_bad_weights_and_non_finite_inputs() {
    let drone = paper_drone();
    let x = Vector4::new(0.0, 0.0, 1.0, 0.0);
    let (p, v) = (V2::new(2.0, 0.5), V2::new(2.0, 0.0));
    for w in [f64::NAN, f64::INFINITY, -1.0] {
        let bad = FollowSettings { velocity_weight: w };
        assert!(
            matches!(
                drone.follow_command(&x, &p, Some(&v), &bad),
                Err(Error::InvalidParameter {
                    name: "velocity_weight",
                    ..
                })
            ),
            "weight {w}"
        );
        // Without a path velocity the weight is unused, but still a bad setting.
        assert!(matches!(
            drone.follow_command(&x, &p, None, &bad),
            Err(Error::InvalidParameter { .. })
        ));
    }
    let ok = FollowSettings::default();
    let nan_state = Vector4::new(0.0, f64::NAN, 1.0, 0.0);
    assert!(matches!(
        drone.follow_command(&nan_state, &p, Some(&v), &ok),
        Err(Error::NonFinite { index: 1, .. })
    ));
    assert!(matches!(
        drone.follow_command(&x, &V2::new(f64::INFINITY, 0.0), Some(&v), &ok),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        drone.follow_command(&x, &p, Some(&V2::new(0.0, f64::NAN)), &ok),
        Err(Error::NonFinite { index: 1, .. })
    ));
    // Finite inputs so huge that u* overflows are an error, not a silent zero command.
    let huge = V2::new(f64::MAX, f64::MAX);
    assert!(matches!(
        drone.follow_command(&x, &huge, Some(&huge), &ok),
        Err(Error::NonFinite { .. })
    ));
    // Zero weight is valid: the pure position deadbeat.
    let deadbeat = FollowSettings {
        velocity_weight: 0.0,
    };
    assert!(drone.follow_command(&x, &p, Some(&v), &deadbeat).is_ok());
}

#[test]
fn follow_into_validates_its_settings() {
    let drone = paper_drone();
    let path = [V2::new(1.0, 0.0), V2::new(2.0, 0.0)];
    let mut out = [Command::zero(); 2];
    for w in [f64::NAN, f64::INFINITY, -1.0] {
        let bad = FollowSettings { velocity_weight: w };
        assert!(
            matches!(
                drone.follow_into(&Vector4::zeros(), &V2::zeros(), &path, &bad, &mut out),
                Err(Error::InvalidParameter { .. })
            ),
            "weight {w}"
        );
    }
}

#[test]
fn rendezvous_table_is_unchanged_by_an_input_error() {
    let drone = paper_drone();
    let models = [drone];
    let f = FollowSettings::default();
    let mut table = RendezvousTable::new();
    let points: Vec<V2> = (1..=5).map(|k| V2::new(10.0 * k as f64, 3.0)).collect();
    let starts = vec![Vector4::zeros(), Vector4::new(-20.0, 5.0, 1.0, 1.0)];
    table.compute_into(&models, &starts, &points, &f).unwrap();
    let before = table.clone();
    // A bad start after a good one (other points and sizes than before).
    let other_points: Vec<V2> = (1..=3).map(|k| V2::new(-7.0 * k as f64, 1.0)).collect();
    let bad_starts = [
        Vector4::new(1.0, 1.0, 0.0, 0.0),
        Vector4::new(0.0, 0.0, f64::NAN, 0.0),
    ];
    assert!(matches!(
        table.compute_into(&models, &bad_starts, &other_points, &f),
        Err(Error::NonFinite { .. })
    ));
    assert_eq!(table, before);
    // A bad last point.
    let mut bad_points = other_points.clone();
    bad_points[2][1] = f64::INFINITY;
    assert!(matches!(
        table.compute_into(&models, &bad_starts[..1], &bad_points, &f),
        Err(Error::NonFinite { .. })
    ));
    assert_eq!(table, before);
}

#[test]
fn rendezvous_table_too_large_to_allocate_is_a_typed_error() {
    // One-dimensional drones keep the inputs small. 2^16 drones x 2^16 points need 2^48
    // commands (4 PiB): more than any allocation can give; 2^21 x 2^22 overflow usize.
    let drone = swarm_dyn::DroneModel::<2, 1>::new(DroneParams::default()).unwrap();
    let models = [drone];
    let f = FollowSettings::default();
    let mut table = RendezvousTable::new();
    for (nd, t) in [(1usize << 16, 1usize << 16), (1 << 21, 1 << 22)] {
        let starts = vec![nalgebra::Vector2::zeros(); nd];
        let points = vec![nalgebra::Vector1::new(1.0); t];
        match table.compute_into(&models, &starts, &points, &f) {
            Err(Error::TableTooLarge { drones, horizon }) => {
                assert_eq!((drones, horizon), (nd, t));
            }
            other => panic!("expected TableTooLarge, got {other:?}"),
        }
        assert_eq!((table.drones(), table.horizon()), (0, 0));
    }
}

//! Wind acting on the drones: the exact discretisation against closed forms (steady
//! drift, the Ornstein-Uhlenbeck gust's moments), against a Monte Carlo of the fine-step
//! SDE, calm air bit for bit the still-air drone, the drift-compensating rendezvous, the
//! wind grid and bad input. Each claim has its negative control beside it.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a failure is a test failure

mod common;

use common::paper_drone;
use common::tolerance::{CLOSED_FORM_REL, FEW_FLOPS_ABS, REACHED_MISS, ROLLOUT_REL};
use nalgebra::{Matrix3, Vector2, Vector3, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use swarm_dyn::{
    Command, DroneParams, Error, PlanarDrone, PlanarWindyDrone, Wind, WindGrid, WindyDrone,
};
use track_core::Gaussian;

/// The paper-like drone in a 6 m/s wind from the west-south-west with a 2 m/s gust of
/// 5 s correlation time.
fn gusty() -> PlanarWindyDrone {
    WindyDrone::new(
        paper_drone(),
        Wind {
            mean: Vector2::new(6.0, 2.0),
            gust_std: 2.0,
            gust_time: 5.0,
        },
    )
    .unwrap()
}

fn commands(drone: &PlanarDrone, n: usize) -> Vec<Command<2>> {
    (0..n)
        .map(|k| {
            drone
                .clamped_command(Vector2::new((k as f64 * 0.7).cos(), (k as f64 * 0.5).sin()) * 4.0)
                .unwrap()
        })
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / (1.0 + a.abs().max(b.abs()))
}

// --- Steady wind: the drift over D ---------------------------------------------------

/// The largest deviation of a windy mean path from the closed form "still-air path plus
/// `k D w̄`".
fn steady_drift_error(path: &[Vector2<f64>], still: &[Vector2<f64>], w: &Vector2<f64>) -> f64 {
    path.iter()
        .zip(still)
        .enumerate()
        .map(|(k, (p, s))| (p - (s + w * ((k + 1) as f64 * 1.0))).norm())
        .fold(0.0, f64::max)
}

#[test]
fn steady_wind_drift_matches_closed_form_k_d_w() {
    let drone = paper_drone();
    let w = Vector2::new(7.0, -3.0);
    let windy = WindyDrone::new(drone.clone(), Wind::steady(w)).unwrap();
    // The Van Loan input column of the mean wind is [D, 0, 0] (D = 1 s).
    let fw = windy.axis().input.column(0).into_owned();
    assert!((fw - Vector3::new(1.0, 0.0, 0.0)).amax() < CLOSED_FORM_REL);
    let start = Vector4::new(10.0, -5.0, 3.0, 1.0);
    let cmds = commands(&drone, 25);
    let mut path = vec![Vector2::zeros(); cmds.len()];
    let mut still = path.clone();
    windy
        .position_path_into(&start, &Vector2::zeros(), &cmds, &mut path)
        .unwrap();
    drone.position_path_into(&start, &cmds, &mut still).unwrap();
    assert!(steady_drift_error(&path, &still, &w) < ROLLOUT_REL * 400.0);
}

/// Negative control: a model that lets the wind act on the airspeed state (`v += w̄ D`,
/// the drag then eats it) is not "still-air path plus `k D w̄`".
#[test]
fn steady_wind_drift_rejects_wind_on_the_airspeed_variant() {
    let drone = paper_drone();
    let w = Vector2::new(7.0, -3.0);
    let start = Vector4::new(10.0, -5.0, 3.0, 1.0);
    let cmds = commands(&drone, 25);
    let mut still = vec![Vector2::zeros(); cmds.len()];
    drone.position_path_into(&start, &cmds, &mut still).unwrap();
    let mut x = start;
    let wrong: Vec<Vector2<f64>> = cmds
        .iter()
        .map(|c| {
            x = drone.step_mean(&x, c).unwrap();
            x[2] += w[0];
            x[3] += w[1];
            Vector2::new(x[0], x[1])
        })
        .collect();
    assert!(steady_drift_error(&wrong, &still, &w) > 1.0);
}

// --- The gust: the exact discretisation's closed forms ----------------------------------

/// The closed forms of [`swarm_dyn::WindAxis`] for `σ`, `τ`, `D`.
fn ou_closed_form(sigma: f64, tau: f64, d: f64) -> (f64, f64, f64, f64, f64) {
    let phi = (-d / tau).exp();
    let gain = tau * (1.0 - phi);
    let qpp =
        2.0 * sigma * sigma * tau * (d - 2.0 * tau * (1.0 - phi) + tau * (1.0 - phi * phi) / 2.0);
    let qpg = sigma * sigma * tau * (1.0 - phi).powi(2);
    let qgg = sigma * sigma * (1.0 - phi * phi);
    (phi, gain, qpp, qpg, qgg)
}

fn gust_block_error(windy: &PlanarWindyDrone, closed: (f64, f64, f64, f64, f64)) -> f64 {
    let (phi, gain, qpp, qpg, qgg) = closed;
    let a = windy.axis();
    [
        rel(a.transition[(2, 2)], phi),
        rel(a.transition[(0, 2)], gain),
        rel(a.gust_cov[(0, 0)], qpp),
        rel(a.gust_cov[(0, 2)], qpg),
        rel(a.gust_cov[(2, 2)], qgg),
    ]
    .into_iter()
    .fold(0.0, f64::max)
}

#[test]
fn gust_discretisation_matches_ou_closed_form() {
    for (sigma, tau) in [(2.0, 5.0), (0.5, 0.3), (3.0, 40.0)] {
        let windy = WindyDrone::new(
            paper_drone(),
            Wind {
                mean: Vector2::new(1.0, 0.0),
                gust_std: sigma,
                gust_time: tau,
            },
        )
        .unwrap();
        assert!(gust_block_error(&windy, ou_closed_form(sigma, tau, 1.0)) < CLOSED_FORM_REL);
        let a = windy.axis();
        // The gust does not act on the airspeed; the (p, v) block is the still-air drone's.
        assert_eq!(a.transition[(1, 2)], 0.0);
        assert!(
            a.gust_cov[(1, 1)].abs() < FEW_FLOPS_ABS && a.gust_cov[(0, 1)].abs() < FEW_FLOPS_ABS
        );
        let drone = paper_drone();
        let (e, f, q) = (
            drone.transition(),
            drone.input_matrix(),
            drone.process_cov(),
        );
        for (i, j, k) in [(0, 0, 0), (0, 1, 2), (1, 1, 2)] {
            assert!(
                rel(a.transition[(i, j)], e[(if i == 0 { 0 } else { 2 }, k)]) < CLOSED_FORM_REL
            );
        }
        assert!(rel(a.input[(0, 1)], f[(0, 0)]) < CLOSED_FORM_REL);
        assert!(rel(a.input[(1, 1)], f[(2, 0)]) < CLOSED_FORM_REL);
        // Q = Q_accel + Q_gust; the acceleration part is the drone's Q.
        let accel = a.process_cov - a.gust_cov;
        assert!(rel(accel[(0, 0)], q[(0, 0)]) < CLOSED_FORM_REL);
        assert!(rel(accel[(0, 1)], q[(0, 2)]) < CLOSED_FORM_REL);
        assert!(rel(accel[(1, 1)], q[(2, 2)]) < CLOSED_FORM_REL);
        assert!(accel[(2, 2)].abs() < FEW_FLOPS_ABS);
    }
}

/// Negative control: the common slip `Var η = σ² (1 - φ)` (instead of `1 - φ²`), or the
/// gust's noise left out of the position, is far from the Van Loan result.
#[test]
fn gust_discretisation_rejects_wrong_closed_forms() {
    let windy = gusty();
    let (phi, gain, qpp, qpg, _) = ou_closed_form(2.0, 5.0, 1.0);
    let slip = (phi, gain, qpp, qpg, 4.0 * (1.0 - phi));
    assert!(gust_block_error(&windy, slip) > 0.01);
    let no_position_noise = (phi, gain, 0.0, 0.0, 4.0 * (1.0 - phi * phi));
    assert!(gust_block_error(&windy, no_position_noise) > 0.01);
}

// --- The gust's stationary variance and autocorrelation, by simulation ------------------

/// The sample variance of the gust at step `k` and its correlation with the gust at step
/// 0, over `runs` independent flights from the stationary gust.
fn gust_moments(windy: &PlanarWindyDrone, runs: usize, k: usize, seed: u64) -> (f64, f64) {
    let drone = windy.drone();
    let start = Gaussian::new(Vector4::zeros(), nalgebra::Matrix4::zeros()).unwrap();
    let cmds = vec![Command::zero(); k];
    let _ = drone;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut s00, mut skk, mut s0k) = (0.0, 0.0, 0.0);
    for _ in 0..runs {
        let f = windy.simulate(&start, &cmds, &mut rng).unwrap();
        let (g0, gk) = (f.initial_gust[0], f.gusts[k - 1][0]);
        s00 += g0 * g0;
        skk += gk * gk;
        s0k += g0 * gk;
    }
    let n = runs as f64;
    (skk / n, s0k / (s00 * skk).sqrt())
}

/// The gust in a simulated flight keeps its stationary variance `σ²` and has the
/// autocorrelation `exp(-k D / τ)` at lag `k`.
///
/// 4000 independent flights (mean known to be zero): the sample variance has standard
/// error `σ² sqrt(2 / n)` = 2.2%, the correlation `(1 - ρ²) / sqrt(n)` = 0.011; two
/// comparisons at |z| < 4 (false alarm < 1.3e-4). Power: the negative control's wrong
/// `τ` (doubled) moves ρ by 0.19 = 17 standard errors, rejected with certainty.
#[test]
fn gust_variance_and_autocorrelation_match_ou() {
    let windy = gusty();
    let (runs, k) = (4000, 3);
    let (var, rho) = gust_moments(&windy, runs, k, 11);
    let sigma2 = 4.0;
    let z_var = (var - sigma2) / (sigma2 * (2.0 / runs as f64).sqrt());
    let rho0 = (-(k as f64) / 5.0).exp();
    let z_rho = (rho - rho0) / ((1.0 - rho0 * rho0) / (runs as f64).sqrt());
    assert!(z_var.abs() < 4.0, "z_var = {z_var}");
    assert!(z_rho.abs() < 4.0, "z_rho = {z_rho}");
}

/// Negative control: the same flights against the autocorrelation of a gust with twice
/// the correlation time fail (see the power above).
#[test]
fn gust_autocorrelation_rejects_doubled_gust_time() {
    let windy = gusty();
    let (runs, k) = (4000, 3);
    let (_, rho) = gust_moments(&windy, runs, k, 11);
    let wrong = (-(k as f64) / 10.0).exp();
    let z = (rho - wrong) / ((1.0 - wrong * wrong) / (runs as f64).sqrt());
    assert!(z.abs() > 4.0, "z = {z}");
}

// --- Monte Carlo of the fine-step SDE ------------------------------------------------------

/// Euler-Maruyama paths of `(p, v, γ)` per axis with `m` substeps per interval, from a
/// known start (gust 0), under the commands: the final states `(p, v, γ)` of axis 0.
fn fine_step_paths(
    windy: &PlanarWindyDrone,
    start: &Vector4<f64>,
    cmds: &[Command<2>],
    m: usize,
    runs: usize,
    seed: u64,
) -> Vec<Vector3<f64>> {
    let p = windy.drone().params();
    let w = windy.wind();
    let h = p.interval / m as f64;
    let (qa, qg) = (
        (p.accel_psd * h).sqrt(),
        (2.0 * w.gust_std * w.gust_std / w.gust_time * h).sqrt(),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..runs)
        .map(|_| {
            let (mut x, mut v, mut g) = (start[0], start[2], 0.0);
            for c in cmds {
                let u = c.value()[0];
                for _ in 0..m {
                    let (za, zg): (f64, f64) = (
                        StandardNormal.sample(&mut rng),
                        StandardNormal.sample(&mut rng),
                    );
                    let (x1, v1, g1) = (
                        x + (v + w.mean[0] + g) * h,
                        v + (-p.viscosity * v + u) * h + qa * za,
                        g - g / w.gust_time * h + qg * zg,
                    );
                    (x, v, g) = (x1, v1, g1);
                }
            }
            Vector3::new(x, v, g)
        })
        .collect()
}

/// The largest |z| of the sample means and variances of `(p, v, γ)` against a predicted
/// mean and covariance (the variance's standard error `P_ii sqrt(2 / n)`, Gaussian).
fn max_z(samples: &[Vector3<f64>], mean: &Vector3<f64>, cov: &Matrix3<f64>) -> f64 {
    let n = samples.len() as f64;
    let avg = samples.iter().sum::<Vector3<f64>>() / n;
    let mut z: f64 = 0.0;
    for i in 0..3 {
        let var = samples.iter().map(|s| (s[i] - avg[i]).powi(2)).sum::<f64>() / (n - 1.0);
        z = z.max(((avg[i] - mean[i]) / (cov[(i, i)] / n).sqrt()).abs());
        z = z.max(((var - cov[(i, i)]) / (cov[(i, i)] * (2.0 / n).sqrt())).abs());
    }
    z
}

/// The exact mean and covariance of axis 0 after the commands, from the model.
fn exact_axis0(
    windy: &PlanarWindyDrone,
    start: &Vector4<f64>,
    cmds: &[Command<2>],
    process_cov: &Matrix3<f64>,
) -> (Vector3<f64>, Matrix3<f64>) {
    let (mut x, mut g) = (*start, Vector2::zeros());
    let phi = windy.axis().transition;
    let mut p = Matrix3::zeros();
    for c in cmds {
        (x, g) = windy.step_mean(&x, &g, c).unwrap();
        p = phi * p * phi.transpose() + process_cov;
    }
    (Vector3::new(x[0], x[2], g[0]), p)
}

/// The exact discretisation's mean and variances of position, airspeed and gust after
/// four intervals agree with 4000 Euler-Maruyama paths of the SDE at 100 substeps.
///
/// Bounds: 6 z-statistics (3 means, 3 variances) at |z| < 4.5 (false alarm < 4e-5);
/// the Euler bias is `O(h)` = 1% of the gust's decay per substep, ~0.3% of the
/// variances, against a standard error of `sqrt(2/4000)` = 2.2%. Power: the negative
/// control (the gust's noise left out of the position: 2.9 m² of the 5.1 m² position
/// variance missing) is 40 standard errors off.
#[test]
fn exact_discretisation_matches_fine_step_sde_monte_carlo() {
    let windy = gusty();
    let start = Vector4::new(0.0, 0.0, 2.0, -1.0);
    let cmds = commands(windy.drone(), 4);
    let paths = fine_step_paths(&windy, &start, &cmds, 100, 4000, 5);
    let (mean, cov) = exact_axis0(&windy, &start, &cmds, &windy.axis().process_cov);
    let z = max_z(&paths, &mean, &cov);
    assert!(z < 4.5, "max |z| = {z}");
}

/// Negative control: the same paths against the discretisation without the gust's
/// position noise (the gust as noise on its own state only) are rejected.
#[test]
fn exact_discretisation_rejects_gust_noise_left_out_of_position() {
    let windy = gusty();
    let start = Vector4::new(0.0, 0.0, 2.0, -1.0);
    let cmds = commands(windy.drone(), 4);
    let paths = fine_step_paths(&windy, &start, &cmds, 100, 4000, 5);
    let mut wrong = windy.axis().process_cov;
    wrong[(0, 0)] -= windy.axis().gust_cov[(0, 0)];
    wrong[(0, 2)] = 0.0;
    wrong[(2, 0)] = 0.0;
    let (mean, cov) = exact_axis0(&windy, &start, &cmds, &wrong);
    assert!(max_z(&paths, &mean, &cov) > 4.5);
}

// --- Calm air is the still-air drone, bit for bit ---------------------------------------

#[test]
fn calm_wind_gives_still_air_numbers_bit_for_bit() {
    let drone = paper_drone();
    let calm = WindyDrone::new(drone.clone(), Wind::calm()).unwrap();
    let start = Gaussian::new(
        Vector4::new(1.0, 2.0, 3.0, -1.0),
        nalgebra::Matrix4::identity(),
    )
    .unwrap();
    let cmds = commands(&drone, 20);
    let a = drone
        .simulate(&start, &cmds, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    let b = calm
        .simulate(&start, &cmds, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    assert_eq!(a.initial, b.initial);
    assert_eq!(a.states, b.states);
    assert_eq!(a.fixes, b.fixes);
    let mut pa = vec![Vector2::zeros(); cmds.len()];
    let mut pb = pa.clone();
    drone
        .position_path_into(&start.mean, &cmds, &mut pa)
        .unwrap();
    calm.position_path_into(&start.mean, &Vector2::zeros(), &cmds, &mut pb)
        .unwrap();
    assert_eq!(pa, pb);
    let point = Vector2::new(40.0, 30.0);
    let mut ca = vec![Command::zero(); 5];
    let mut cb = ca.clone();
    let ra = drone.rendezvous_into(&start.mean, &point, &mut ca).unwrap();
    let rb = calm
        .rendezvous_into(&start.mean, &Vector2::zeros(), &point, &mut cb)
        .unwrap();
    assert_eq!((ca, ra), (cb, rb));
}

/// Negative control: a light steady wind (0.1 m/s) changes the simulated states.
#[test]
fn calm_wind_comparison_rejects_a_light_wind() {
    let drone = paper_drone();
    let light = WindyDrone::new(drone.clone(), Wind::steady(Vector2::new(0.1, 0.0))).unwrap();
    let start = Gaussian::new(
        Vector4::new(1.0, 2.0, 3.0, -1.0),
        nalgebra::Matrix4::identity(),
    )
    .unwrap();
    let cmds = commands(&drone, 20);
    let a = drone
        .simulate(&start, &cmds, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    let b = light
        .simulate(&start, &cmds, &mut ChaCha8Rng::seed_from_u64(3))
        .unwrap();
    assert_ne!(a.states, b.states);
}

// --- The rendezvous in a known wind -----------------------------------------------------------

/// The wind-aware rendezvous lands on the point in the wind (exact); the still-air
/// commands flown in the same wind miss by exactly the drift `j D |w̄| + τ (1 - φ^j) |γ_0|`
/// (closed form): the negative control of the compensation.
#[test]
fn rendezvous_in_known_wind_is_exact_and_blind_misses_by_the_drift() {
    let windy = gusty();
    let drone = windy.drone();
    let start = Vector4::new(0.0, 0.0, 1.0, 0.0);
    let gust = Vector2::new(1.5, -0.5);
    let point = Vector2::new(30.0, -10.0);
    let j = 6;
    let mut aware = vec![Command::zero(); j];
    let report = windy
        .rendezvous_into(&start, &gust, &point, &mut aware)
        .unwrap();
    assert!(report.reached);
    let mut path = vec![Vector2::zeros(); j];
    windy
        .position_path_into(&start, &gust, &aware, &mut path)
        .unwrap();
    assert!((path[j - 1] - point).norm() < REACHED_MISS);
    assert!(
        aware
            .iter()
            .all(|c| c.norm() <= drone.speed_limit().command_bound())
    );

    let (blind, blind_report) = drone.rendezvous(&start, &point, j).unwrap();
    assert!(blind_report.reached);
    windy
        .position_path_into(&start, &gust, &blind, &mut path)
        .unwrap();
    let phi = (-1.0f64 / 5.0).exp();
    let drift = Vector2::new(6.0, 2.0) * (j as f64) + gust * (5.0 * (1.0 - phi.powi(j as i32)));
    assert!(((path[j - 1] - point) - drift).norm() < ROLLOUT_REL * 100.0);
    assert!((path[j - 1] - point).norm() > 30.0);
}

// --- The wind grid -----------------------------------------------------------------------------

fn affine(p: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(
        3.0 + 0.01 * p[0] - 0.02 * p[1],
        -1.0 + 0.005 * p[0] + 0.03 * p[1],
    )
}

fn affine_grid() -> WindGrid {
    let (nx, ny) = (4, 3);
    let values = (0..ny)
        .flat_map(|j| {
            (0..nx).map(move |i| affine(&Vector2::new(-100.0 + 50.0 * i as f64, 20.0 * j as f64)))
        })
        .collect();
    WindGrid::new(
        Vector2::new(-100.0, 0.0),
        Vector2::new(50.0, 20.0),
        nx,
        ny,
        values,
    )
    .unwrap()
}

/// Bilinear interpolation reproduces a field affine in each coordinate exactly; outside
/// the grid it holds the edge value.
#[test]
fn wind_grid_interpolation_is_exact_for_an_affine_field() {
    let grid = affine_grid();
    for p in [
        Vector2::new(-73.0, 13.0),
        Vector2::new(10.0, 39.9),
        Vector2::new(49.0, 0.5),
    ] {
        assert!((grid.mean_at(&p) - affine(&p)).norm() < FEW_FLOPS_ABS);
    }
    let outside = grid.mean_at(&Vector2::new(500.0, -50.0));
    assert!((outside - affine(&Vector2::new(50.0, 0.0))).norm() < FEW_FLOPS_ABS);
    assert_eq!(
        grid.mean_at(&Vector2::new(f64::NAN, 0.0)),
        affine(&Vector2::new(-100.0, 0.0))
    );
}

/// Negative control: nearest-node lookup (the value at the cell's corner) is not exact.
#[test]
fn wind_grid_interpolation_rejects_nearest_node_lookup() {
    let p = Vector2::new(-73.0, 13.0);
    let nearest = affine(&Vector2::new(-100.0 + 50.0 * 1.0, 20.0));
    assert!((nearest - affine(&p)).norm() > 0.1);
    assert!((affine_grid().mean_at(&p) - nearest).norm() > 0.1);
}

// --- Bad input ------------------------------------------------------------------------------------

#[test]
fn non_finite_wind_is_rejected_with_its_component() {
    let w = Wind::steady(Vector2::new(1.0, f64::NAN));
    assert_eq!(
        WindyDrone::new(paper_drone(), w).unwrap_err(),
        Error::NonFinite {
            what: "wind velocity",
            index: 1
        }
    );
}

#[test]
fn negative_gust_std_or_time_is_rejected() {
    for (std, time, name) in [
        (-1.0, 5.0, "gust_std"),
        (1.0, -5.0, "gust_time"),
        (1.0, 0.0, "gust_time"),
        (f64::INFINITY, 5.0, "gust_std"),
    ] {
        let w = Wind {
            mean: Vector2::zeros(),
            gust_std: std,
            gust_time: time,
        };
        match WindyDrone::new(paper_drone(), w).unwrap_err() {
            Error::InvalidParameter { name: n, .. } => assert_eq!(n, name),
            e => panic!("unexpected {e}"),
        }
    }
}

/// A wind at least a drone's airspeed limit is rejected naming the drone; a wind just
/// below it is accepted (the negative control of the check).
#[test]
fn wind_faster_than_airspeed_names_the_drone_that_cannot_hold() {
    let slow = DroneParams {
        vmax: 9.0,
        ..DroneParams::default()
    };
    let fast = DroneParams::default();
    let wind = Wind::steady(Vector2::new(9.0, 0.0));
    assert_eq!(
        wind.check_holdable(&[fast, slow, slow]).unwrap_err(),
        Error::WindExceedsAirspeed {
            drone: Some(1),
            wind_speed: 9.0,
            vmax: 9.0
        }
    );
    assert!(
        Wind::steady(Vector2::new(8.99, 0.0))
            .check_holdable(&[fast, slow])
            .is_ok()
    );
    let msg = wind.check_holdable(&[slow]).unwrap_err().to_string();
    assert!(msg.contains("drone 0"), "{msg}");
    let model = PlanarDrone::new(slow).unwrap();
    assert!(matches!(
        WindyDrone::new(model, wind),
        Err(Error::WindExceedsAirspeed { drone: None, .. })
    ));
}

#[test]
fn malformed_wind_grid_is_rejected() {
    let ok = || vec![Vector2::zeros(); 6];
    let o = Vector2::zeros();
    let h = Vector2::new(10.0, 10.0);
    assert!(matches!(
        WindGrid::new(o, h, 1, 6, ok()),
        Err(Error::InvalidWindGrid { .. })
    ));
    assert!(matches!(
        WindGrid::new(o, h, 2, 2, ok()),
        Err(Error::InvalidWindGrid { .. })
    ));
    assert!(matches!(
        WindGrid::new(o, Vector2::new(10.0, -1.0), 3, 2, ok()),
        Err(Error::InvalidWindGrid { .. })
    ));
    assert!(matches!(
        WindGrid::new(Vector2::new(f64::NAN, 0.0), h, 3, 2, ok()),
        Err(Error::InvalidWindGrid { .. })
    ));
    let mut bad = ok();
    bad[4] = Vector2::new(f64::INFINITY, 0.0);
    assert_eq!(
        WindGrid::new(o, h, 3, 2, bad).unwrap_err(),
        Error::NonFinite {
            what: "wind grid node",
            index: 4
        }
    );
    assert!(WindGrid::new(o, h, 3, 2, ok()).is_ok());
}

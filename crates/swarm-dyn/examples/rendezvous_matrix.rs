//! The paper's heuristic seed (section V.B) end to end: a simulated target is tracked by
//! `track-core`'s Kalman filter, its forecast means are the points `P_1 .. P_6`, and the
//! matrix `S_ij` is computed for three drones; one plan is rolled out with its one-sigma
//! circles and flown with noise, the drone tracked from its own (sometimes lost) fixes.
//!
//! Run: `cargo run -p swarm-dyn --example rendezvous_matrix`.

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{DroneParams, DroneTracker, FollowSettings, PlanarDrone};
use track_core::{ContinuousModel, Fix, Gaussian, KalmanFilter, LinearGaussian, simulate};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(2016);

    // The target: viscous motion, radar every second with 5 m noise; 20 fixes, 6-step forecast.
    let target = ContinuousModel::viscous(0.05, 0.5)?;
    let c = track_core::position_observation::<f64, 4, 2>()?;
    let radar = LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 25.0)?;
    let prior = Gaussian::new(Vector4::new(0.0, 0.0, 6.0, 3.0), Matrix4::identity() * 25.0)?;
    let sim = simulate(&&radar, &prior, 20, &mut rng)?;
    let kf = KalmanFilter::new(&radar);
    let filtered = kf.filter(&prior, &sim.fixes)?;
    let forecast = kf.forecast_after(&filtered, 6)?;
    let points: Vec<Vector2<f64>> = forecast.means().map(|m| Vector2::new(m[0], m[1])).collect();

    // Three drones scattered around, at rest or moving slowly.
    let drone = PlanarDrone::new(DroneParams {
        viscosity: 0.3,
        vmax: 25.0,
        ..DroneParams::default()
    })?;
    let starts: Vec<Vector4<f64>> = (0..3)
        .map(|_| {
            Vector4::new(
                rng.random_range(-120.0..150.0),
                rng.random_range(-120.0..150.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            )
        })
        .collect();
    let table = drone.rendezvous_table(&starts, &points, &FollowSettings::default())?;
    println!("S_ij: miss at the rendezvous step (m), * = reached");
    for i in 0..table.drones() {
        let row: Vec<String> = (1..=table.horizon())
            .filter_map(|j| table.report(i, j))
            .map(|r| format!("{:8.2}{}", r.miss, if r.reached { "*" } else { " " }))
            .collect();
        println!("drone {i}: {}", row.join(" "));
    }

    // Roll out drone 0's plan for its earliest reachable rendezvous.
    let j = (1..=table.horizon())
        .find(|&j| table.report(0, j).is_some_and(|r| r.reached))
        .unwrap_or(table.horizon());
    let plan = table.plan(0, j).ok_or("no plan")?;
    let start = Gaussian {
        mean: starts[0],
        cov: Matrix4::identity(),
    };
    let rollout = drone.rollout(&start, plan)?;
    println!("\ndrone 0, rendezvous at step {j}: mean position and one-sigma radius");
    for k in 1..=rollout.len() {
        let p = rollout.position_mean(k).ok_or("step")?;
        let r = rollout.one_sigma_radius(k)?.ok_or("step")?;
        println!(
            "  k = {k}: ({:8.2}, {:8.2})  sigma {r:5.2} m  target ({:8.2}, {:8.2})",
            p[0],
            p[1],
            points[k - 1][0],
            points[k - 1][1]
        );
    }

    // Fly it with execution noise and track the drone from its own fixes (every third lost).
    let flight = drone.simulate(&start, plan, &mut rng)?;
    let fixes: Vec<Fix<f64, 2>> = flight
        .fixes
        .iter()
        .enumerate()
        .map(|(k, y)| if k % 3 == 2 { Fix::missing() } else { *y })
        .collect();
    let tracked = DroneTracker::new(&drone).filter(&start, plan, &fixes)?;
    let last = tracked.last().ok_or("empty flight")?;
    let truth = flight.states.last().ok_or("empty flight")?;
    println!(
        "\ntracked final position error {:.2} m (one-sigma {:.2} m)",
        (PlanarDrone::position(&last.mean) - PlanarDrone::position(truth)).norm(),
        last.cov[(0, 0)].sqrt()
    );
    Ok(())
}

//! Compare drone strategies under the paper's three utilities on one set of common
//! random scenarios drawn from a Kalman forecast, and check a count term against its
//! closed form.
//!
//! Run: `cargo run -p utility --example compare_strategies`.

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, Gaussian, KalmanFilter, LinearGaussian, position_observation};
use utility::closed_form::expected_count;
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Discount, Edge, Evaluator, Kernel, RadiusTiers,
    Scenarios, Strategy, TierSettings, Utility,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The target: viscous motion (g = 0.1 1/s, q = 0.5 m²/s³), radar every 1 s with 4 m
    // noise; now at the origin moving at (5, 2) m/s, forecast H = 6 steps.
    let horizon = 6;
    let target = ContinuousModel::viscous(0.1, 0.5)?;
    let model = LinearGaussian::from_continuous(
        &target,
        1.0,
        position_observation()?,
        Matrix2::identity() * 16.0,
    )?;
    let now = Gaussian::new(Vector4::new(0.0, 0.0, 5.0, 2.0), Matrix4::identity() * 25.0)?;
    let forecast = KalmanFilter::new(&model).forecast(&now, horizon)?;
    let means: Vec<Vector2<f64>> = forecast.means().map(|m| Vector2::new(m[0], m[1])).collect();

    // 2000 scenarios of the target's path and of 3 drones' execution noise (a random
    // walk of 1 m per step), drawn once from one seeded stream.
    let mut rng = ChaCha8Rng::seed_from_u64(2016);
    let scenarios = Scenarios::<2>::from_forecast(&forecast, 2000, &mut rng)?
        .with_random_walk_drone_noise(3, 1.0, &mut rng)?;

    // Three strategies (positions per step per drone, as a planner would roll them out).
    let chase: Vec<Vector2<f64>> = means
        .iter()
        .flat_map(|m| {
            [
                m + Vector2::new(2.0, 0.0),
                m + Vector2::new(0.0, 20.0),
                m + Vector2::new(-20.0, 0.0),
            ]
        })
        .collect();
    let ring: Vec<Vector2<f64>> = means
        .iter()
        .flat_map(|m| {
            (0..3).map(move |j| {
                let a = std::f64::consts::TAU * j as f64 / 3.0;
                m + Vector2::new(a.cos(), a.sin()) * if j == 0 { 5.0 } else { 150.0 }
            })
        })
        .collect();
    let parked = vec![Vector2::new(60.0, -40.0); 3 * horizon];
    let strategies = [
        ("chase", &chase),
        ("close + stand-off", &ring),
        ("parked", &parked),
    ];

    let kernel = Kernel::gaussian(25.0)?;
    let tiers = TierSettings {
        inner_radius: 15.0,
        outer_radius: 40.0,
        ..TierSettings::default()
    };
    let utilities: [(&str, Box<dyn Utility<2>>); 4] = [
        (
            "closest drone (eq. 10)",
            Box::new(ClosestDrone::new(kernel)),
        ),
        (
            "radius tiers (eq. 11)",
            Box::new(RadiusTiers::new(kernel, tiers)?),
        ),
        (
            "radius tiers, logistic 3 m",
            Box::new(RadiusTiers::new(
                kernel,
                TierSettings {
                    edge: Edge::logistic(3.0)?,
                    ..tiers
                },
            )?),
        ),
        (
            "area surveillance",
            Box::new(AreaSurveillance::new(kernel, AreaSettings::default())?),
        ),
    ];

    let discount = Discount::new(0.95)?;
    let mut eval = Evaluator::new(&scenarios);
    println!(
        "expected mission utility over {} scenarios (mean ± standard error)",
        scenarios.len()
    );
    for (uname, u) in &utilities {
        println!("\n{uname}");
        for (sname, positions) in &strategies {
            let s = Strategy::new(positions, horizon)?;
            let e = eval.expected(u.as_ref(), &s, discount)?;
            println!("  {sname:<20} {:8.4} ± {:.4}", e.mean, e.std_error);
        }
        let (a, b) = (
            Strategy::new(&chase, horizon)?,
            Strategy::new(&ring, horizon)?,
        );
        let p = eval.paired_difference(u.as_ref(), &a, &b, discount)?;
        println!(
            "  chase - ring: {:+.4} ± {:.4} paired (± {:.4} unpaired, correlation {:.2})",
            p.difference.mean, p.difference.std_error, p.unpaired_std_error, p.correlation
        );
    }

    // The expected number of drones within 15 m at the last step, closed form vs Monte
    // Carlo (without drone noise, the closed form's setting).
    let bare = Scenarios::<2>::from_forecast(&forecast, 20_000, &mut rng)?;
    let g = forecast.marginal(horizon).ok_or("no marginal")?;
    let cov = g.cov.fixed_view::<2, 2>(0, 0).into_owned();
    let last = &chase[3 * (horizon - 1)..];
    let exact = expected_count(&means[horizon - 1], &cov, last, 15.0)?;
    let mc = (0..bare.len())
        .map(|s| {
            last.iter()
                .filter(|p| (bare.target(s, horizon - 1) - *p).norm() <= 15.0)
                .count() as f64
        })
        .sum::<f64>()
        / bare.len() as f64;
    println!(
        "\nE[drones within 15 m at step {horizon}]: closed form {exact:.4}, Monte Carlo {mc:.4}"
    );
    Ok(())
}

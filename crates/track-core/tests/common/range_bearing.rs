//! Random range-bearing EKF cases shared by the pseudo-fix tests.

use std::f64::consts::PI;

use nalgebra::{Matrix4, SMatrix, SVector, Vector2, Vector4};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Gaussian, LinearGaussian, Observation, RangeBearing, Result, wrap_angle,
};

/// A random range-bearing EKF case (`tests/range_bearing_pseudo.rs`,
/// `tests/range_bearing_pseudo_precision.rs`).
pub struct Case {
    pub model: LinearGaussian<f64, 4, 2>,
    pub radar: RangeBearing<f64>,
    /// The predicted belief the update conditions.
    pub prior: Gaussian<f64, 4>,
    pub y: Vector2<f64>,
    pub range: f64,
}

/// One random case; `near` puts the predicted mean 1 m from the radar: ranges 1 m to
/// 5 km, bearings near the ±π cut a third of the time, priors from 1e-3 to twice the
/// range in position spread, noise from 0.1 m and 1e-4 rad.
pub fn case(rng: &mut ChaCha8Rng, near: bool) -> Case {
    let model: LinearGaussian<f64, 4, 2> = LinearGaussian::position_radar(
        &ContinuousModel::uniform_motion(rng.random_range(0.01..2.0)).unwrap(),
        rng.random_range(0.2..2.0),
        5.0,
    )
    .unwrap();
    let radar_at = [
        rng.random_range(-1000.0..1000.0),
        rng.random_range(-1000.0..1000.0),
    ];
    let range: f64 = if near {
        1.0
    } else {
        10f64.powf(rng.random_range(0.0..3.7))
    };
    let bearing = match rng.random_range(0..6) {
        0 => PI - rng.random_range(0.0..0.05),
        1 => -PI + rng.random_range(0.0..0.05),
        _ => rng.random_range(-PI..PI),
    };
    let radar = RangeBearing::new(
        radar_at,
        10f64.powf(rng.random_range(-1.0..1.7)),
        10f64.powf(rng.random_range(-4.0..-1.0)),
    )
    .unwrap();
    let mean = Vector4::new(
        radar_at[0] + range * bearing.cos(),
        radar_at[1] + range * bearing.sin(),
        rng.random_range(-20.0..20.0),
        rng.random_range(-20.0..20.0),
    );
    let sd = range * 10f64.powf(rng.random_range(-3.0..0.3));
    let a = Matrix4::from_fn(|i, _| {
        rng.random_range(-1.0..1.0)
            * if i < 2 {
                sd
            } else {
                rng.random_range(0.1..3.0)
            }
    });
    let cov = a * a.transpose() + Matrix4::from_diagonal(&Vector4::repeat(1e-4));
    let prior = Gaussian::new(mean, (cov + cov.transpose()) * 0.5).unwrap();
    let y = Vector2::new(
        range * rng.random_range(0.5..1.5),
        wrap_angle(bearing + rng.random_range(-0.3..0.3)),
    );
    Case {
        model,
        radar,
        prior,
        y,
        range,
    }
}

/// The radar with its structure (`leading_states`) but without `position_fix`: the
/// structured EKF update of session F.
pub struct Leading(pub RangeBearing<f64>);

impl Observation<f64, 4, 2> for Leading {
    fn measure(&self, x: &SVector<f64, 4>) -> Result<SVector<f64, 2>> {
        self.0.measure(x)
    }
    fn jacobian(&self, x: &SVector<f64, 4>) -> Result<SMatrix<f64, 2, 4>> {
        self.0.jacobian(x)
    }
    fn measure_with_jacobian(
        &self,
        x: &SVector<f64, 4>,
    ) -> Result<(SVector<f64, 2>, SMatrix<f64, 2, 4>)> {
        self.0.measure_with_jacobian(x)
    }
    fn leading_states(&self) -> usize {
        2
    }
    fn noise_cov(&self) -> &SMatrix<f64, 2, 2> {
        Observation::<f64, 4, 2>::noise_cov(&self.0)
    }
    fn angular(&self) -> [bool; 2] {
        [false, true]
    }
}

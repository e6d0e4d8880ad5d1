//! The issue-16 plan's set-up (drones that see), shared by `benches/sensors.rs`
//! (criterion) and the instruction-count driver `src/bin/plan_count.rs` (callgrind), so
//! that both time the same problem: a viscous target (`g = 0.05` 1/s, `q = 0.5` m²/s³)
//! under a poor 15 m radar, three drones with the range-scaled sensor (σ0 = 1 m, scale
//! 100 m, p = 0.9 inside 200 m), horizon 6, 200 scenarios with drone noise.
//! Constructors panic on a broken set-up: a bench must not run on one.

#![allow(clippy::missing_panics_doc)]

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use planner::EvaluationSettings;
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{ContinuousModel, Forecast, Gaussian, KalmanFilter, PaperModel};
use utility::{ClosestDrone, FixModel, InformationUtility, Kernel, radar_only_position_covs};

/// The horizon of the plan.
pub const HORIZON: usize = 6;

/// The target's model: viscous motion, a 15 m position radar every second.
pub fn target() -> PaperModel {
    PaperModel::position_radar(
        &ContinuousModel::viscous(0.05, 0.5).unwrap_or_else(|e| panic!("{e}")),
        1.0,
        15.0,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// The target's belief now: at the origin moving at 4 m/s along p1.
pub fn now() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(0.0, 0.0, 4.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 4.0, 4.0)),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// The range-scaled sensor (σ0 = 1 m, scale 100 m, p = 0.9 inside 200 m) plus the
/// drone's own 1 m² position variance (inlined into the utility, as it was when the
/// bench defined it).
#[inline]
pub fn sensor(drone: &Vector2<f64>, target: &Vector2<f64>) -> (f64, Matrix2<f64>) {
    let d = (target - drone).norm();
    let s = 1.0 + (d / 100.0) * (d / 100.0);
    (
        if d <= 200.0 { 0.9 } else { 0.0 },
        Matrix2::identity() * (s * s + 1.0),
    )
}

/// The target's forecast over [`HORIZON`] steps.
pub fn forecast() -> Forecast<f64, 4> {
    let model = target();
    KalmanFilter::new(&model)
        .forecast(&now(), HORIZON)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// The information utility of three drones with [`sensor`], against the radar-only
/// covariances (the sensor a function item, which inlines: not a function pointer).
pub fn information() -> InformationUtility<impl FixModel<2> + Copy + Sync, 2> {
    let model = target();
    let covs = radar_only_position_covs(&KalmanFilter::new(&model), &now(), HORIZON, true)
        .unwrap_or_else(|e| panic!("{e}"));
    InformationUtility::new(&covs, vec![sensor; 3]).unwrap_or_else(|e| panic!("{e}"))
}

/// The closest-drone utility the plan is compared with (20 m Gaussian kernel).
pub fn closest() -> ClosestDrone {
    ClosestDrone::new(Kernel::gaussian(20.0).unwrap_or_else(|e| panic!("{e}")))
}

/// The drones' model: viscosity 0.5 1/s, `Vmax = 25` m/s.
pub fn drone() -> PlanarDrone {
    PlanarDrone::new(DroneParams {
        viscosity: 0.5,
        vmax: 25.0,
        ..DroneParams::default()
    })
    .unwrap_or_else(|e| panic!("{e}"))
}

/// The three drones' starts.
pub fn starts() -> [Gaussian<f64, 4>; 3] {
    [(0.0, -180.0), (40.0, 230.0), (-150.0, 0.0)].map(|(x, y)| {
        Gaussian::new(Vector4::new(x, y, 0.0, 0.0), Matrix4::identity())
            .unwrap_or_else(|e| panic!("{e}"))
    })
}

/// 200 scenarios with drone noise.
pub fn evaluation() -> EvaluationSettings {
    EvaluationSettings {
        scenarios: 200,
        drone_noise: true,
    }
}

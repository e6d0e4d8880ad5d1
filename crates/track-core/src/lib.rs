//! Linear-Gaussian target models, their exact discretisation, the Kalman filter, the
//! Rauch-Tung-Striebel smoother and forecasts.
//!
//! This crate implements section II of the paper (RTSI 2016, "path planning for
//! surveillance missions with multiple unmanned aircraft by means of a Kalman filter"):
//! the continuous target motion (eq. 1-2), its discretisation at the radar interval
//! (eq. 3-5) by Van Loan's method, the position-only radar fix (eq. 6) and the Kalman
//! filter (eq. 7), with the smoother and the forecast the planner needs.
//!
//! Known control inputs `x_k = T x_{k-1} + B u_k + φ_k` (a drone tracked with its
//! commands) go through the batch filter, the square-root filter, the smoother, forecasts
//! and simulation: wrap the step models with [`ControlInputs::over`] (or call
//! [`KalmanFilter::filter_with_inputs`]); without them every number is the same as before.
//!
//! Sizes are const generics: the paper's target has `S = 4` states (two positions in
//! metres, two velocities in m/s) and `M = 2` measured components; a 3-D user has 6 and
//! 3. Everything is generic over `f32` and `f64`.
//!
//! # Time index
//!
//! `x_0 ~ N(m0, P0)` is the prior; states `k = 1..n` have fixes `y_k` (any may be lost,
//! whole or per component); the present is `t_p = n`; the forecast covers
//! `k = n+1 .. n+H`.
//!
//! # Example
//!
//! Simulate a target, filter, smooth and forecast:
//!
//! ```
//! use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector4};
//! use rand::SeedableRng;
//! use rand_chacha::ChaCha8Rng;
//! use track_core::{simulate, ContinuousModel, Gaussian, KalmanFilter, LinearGaussian};
//!
//! # fn main() -> Result<(), track_core::Error> {
//! // Viscous motion, g = 0.1 1/s, q = 0.5 m²/s³, radar every 1 s with 4 m noise.
//! let target = ContinuousModel::<f64, 4>::viscous(0.1, 0.5)?;
//! let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
//! let model = LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 16.0)?;
//! let prior = Gaussian::new(Vector4::new(0.0, 0.0, 2.0, 1.0), Matrix4::identity() * 10.0)?;
//!
//! let mut rng = ChaCha8Rng::seed_from_u64(7);
//! let sim = simulate(&&model, &prior, 50, &mut rng)?;
//!
//! let kf = KalmanFilter::new(&model);
//! let filtered = kf.filter(&prior, &sim.fixes)?;
//! let smoothed = kf.smooth(&filtered)?;
//! let forecast = kf.forecast_after(&filtered, 6)?;
//!
//! assert_eq!(smoothed.states.len(), 51); // x_0 .. x_50
//! assert_eq!(forecast.horizon(), 6);
//! assert!(filtered.log_likelihood.is_finite());
//! // The smoother is never less certain than the filter.
//! assert!(smoothed.states[25].cov[(0, 0)] <= filtered.filtered[24].cov[(0, 0)]);
//! # Ok(())
//! # }
//! ```

mod consistency;
mod continuous;
mod error;
mod filter;
mod fit;
mod fix;
mod forecast;
mod fusion;
mod gaussian;
mod hot;
mod inputs;
mod intervals;
mod linalg;
mod model;
mod nonlinear;
mod observation;
mod simulate;
mod smoother;
mod square_root;

pub use consistency::{ConsistencyCheck, chi_square_interval, nees};
pub use continuous::{ContinuousModel, Discretisation, van_loan};
pub use error::{Error, Result};
pub use filter::{CovarianceUpdate, FilterOutput, KalmanFilter, StepModels, Update, filter_steps};
pub use fit::{
    BOUNDARY_SCORE, Estimate, FitReport, FitSettings, FixTimes, MAX_LOG_STD_ERROR,
    MIN_OBSERVED_PER_PARAMETER, MaximumLikelihood, ViscousParameters,
};
pub use fix::Fix;
pub use forecast::{Forecast, forecast_steps, standard_normal};
pub use fusion::{FusedStep, FusedUpdate, SensorFix, filter_fused_steps};
pub use gaussian::Gaussian;
pub use inputs::{ControlInputs, WithInputs};
pub use intervals::{IntervalIndex, IntervalModels};
pub use linalg::{
    Real, SmallCholesky, check_covariance, matrix_from_rows, psd_sqrt, to_f64, vector_from_slice,
};
pub use model::{IrregularModel, LinearGaussian};
pub use nonlinear::{
    Iterations, Linearisation, NonlinearFilter, SigmaPoints, SigmaWeights, filter_nonlinear_steps,
    sigma_points_of, smooth_nonlinear_steps,
};
pub use observation::{
    Observation, PSEUDO_FIX_CONDITION, PositionFix, RangeBearing, simulate_observed, wrap_angle,
};
pub use simulate::{Simulation, simulate};
pub use smoother::{Smoothed, smooth_steps};
pub use square_root::{
    NoiseFactors, SqrtBackwardSampler, SqrtGaussian, SquareRootFilter, SquareRootOutput,
    SquareRootSmoothed, filter_sqrt_steps, smooth_sqrt_steps,
};

/// The paper's target: 4 states (positions then velocities), 2 measured positions.
pub type PaperModel = LinearGaussian<f64, 4, 2>;

/// The position selection `C = [I 0]` of a position-velocity state (`S = 2 M`).
///
/// # Errors
///
/// [`Error::DimensionMismatch`] unless `S = 2 M`.
pub fn position_observation<T: Real, const S: usize, const M: usize>()
-> Result<nalgebra::SMatrix<T, M, S>> {
    if S != 2 * M {
        return Err(Error::DimensionMismatch {
            what: "position observation (state size must be twice the measurement size)",
            expected: 2 * M,
            found: S,
        });
    }
    let mut c = nalgebra::SMatrix::<T, M, S>::zeros();
    for i in 0..M {
        c[(i, i)] = T::one();
    }
    Ok(c)
}

//! Mission utilities for cooperative drone surveillance, and their expected value over a
//! fixed set of random scenarios (common random numbers).
//!
//! This crate implements section III of the paper (RTSI 2016, "path planning for
//! surveillance missions with multiple unmanned aircraft by means of a Kalman filter"):
//! a [`Utility`] scores the drones' positions against the target's; the mission utility
//! sums it over the remaining steps (with an optional [`Discount`]). Three utilities:
//!
//! - [`ClosestDrone`] (eq. 10): `F(min_j d_j)` with a pluggable strictly decreasing
//!   [`DistanceMap`] `F` (Gaussian, Cauchy or exponential [`Kernel`], or a closure);
//! - [`RadiusTiers`] (eq. 11): `F(min_j d_j)` plus saturating rewards for the drones
//!   within `r1` and within `r2`;
//! - [`AreaSurveillance`]: one drone very close plus one or more in a band around a
//!   stand-off radius.
//!
//! A fourth, beyond the paper: [`InformationUtility`], the expected reduction of the
//! target's position uncertainty (`ln det`, nats) that the drones' own sensors bring,
//! combinable with the others by [`WeightedSum`].
//!
//! Several targets (beyond the paper): [`MultiTarget`] scores each target with one of
//! the above and combines them ([`Combine::Sum`] or the worst target,
//! [`Combine::Worst`]), on scenarios that carry every target
//! ([`Scenarios::with_targets`]).
//!
//! Counts have a hard edge or a logistic one ([`Edge`]) so that a local search sees a
//! slope. The expected utility of a strategy is the mean over a [`Scenarios`] set (target
//! paths from any sampler or a `track_core::Forecast`, and drone execution noise), with
//! its Monte Carlo standard error ([`Estimate`]); the paired difference of two strategies
//! on the same scenarios has its own ([`PairedEstimate`]). [`closed_form`] has the exact
//! expectations for a Gaussian target (the disc probability, the Gaussian kernel).
//!
//! Positions are `nalgebra::SVector<f64, D>` in metres, `D` a const generic (the paper's
//! plane is `D = 2`; a 3-D user takes `D = 3`). An empty drone set has the utility
//! `F(+inf)`, which is 0 for every built-in kernel.
//!
//! Evaluation is single-threaded, deterministic and allocates nothing once an
//! [`Evaluator`]'s buffers exist; the loops over scenarios are laid out to vectorise, and
//! run with AVX2 where the CPU has it, to the same bits as without ([`simd`]).
//!
//! # Example
//!
//! Score two strategies of two drones against a Gaussian forecast:
//!
//! ```
//! use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
//! use rand::SeedableRng;
//! use rand_chacha::ChaCha8Rng;
//! use track_core::{ContinuousModel, Gaussian, KalmanFilter, LinearGaussian};
//! use utility::{Discount, Evaluator, Kernel, RadiusTiers, Scenarios, Strategy, TierSettings};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // The target now at the origin moving at 5 m/s east, forecast 6 s ahead.
//! let target = ContinuousModel::viscous(0.1, 0.5)?;
//! let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
//! let model = LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 16.0)?;
//! let now = Gaussian::new(Vector4::new(0.0, 0.0, 5.0, 0.0), Matrix4::identity() * 4.0)?;
//! let forecast = KalmanFilter::new(&model).forecast(&now, 6)?;
//!
//! let mut rng = ChaCha8Rng::seed_from_u64(42);
//! let scenarios = Scenarios::<2>::from_forecast(&forecast, 1000, &mut rng)?
//!     .with_gaussian_drone_noise(2, 1.0, &mut rng)?;
//!
//! // Strategy a: both drones fly along with the target; b: they wait at (100, 50).
//! let a: Vec<Vector2<f64>> = (1..=6)
//!     .flat_map(|k| [Vector2::new(5.0 * k as f64, 0.0), Vector2::new(5.0 * k as f64, 60.0)])
//!     .collect();
//! let b = vec![Vector2::new(100.0, 50.0); 12];
//! let (a, b) = (Strategy::new(&a, 6)?, Strategy::new(&b, 6)?);
//!
//! let u = RadiusTiers::new(Kernel::gaussian(30.0)?, TierSettings::default())?;
//! let mut eval = Evaluator::new(&scenarios);
//! let ea = eval.expected(&u, &a, Discount::NONE)?;
//! let diff = eval.paired_difference(&u, &a, &b, Discount::new(0.9)?)?;
//! assert!(ea.mean > 0.0 && ea.std_error > 0.0);
//! assert!(diff.difference.mean > 4.0 * diff.difference.std_error); // a is better
//! # Ok(())
//! # }
//! ```

mod area;
pub mod closed_form;
mod closest;
mod edge;
mod error;
mod evaluate;
mod info_block;
mod information;
mod kernel;
mod looks;
mod math;
mod multi;
mod scenarios;
mod separable;
pub mod simd;
mod tiers;
mod traits;

pub use area::{AreaSettings, AreaSurveillance, bearing_coverage};
pub use closest::ClosestDrone;
pub use edge::Edge;
pub use error::{Error, Result};
pub use evaluate::{Estimate, Evaluator, PairedEstimate};
pub use information::{
    FixModel, InformationUtility, MAX_REST_DRONES, MAX_SENSING_DRONES, WeightedSum,
    radar_only_position_covs,
};
pub use kernel::{DistanceMap, FnMap, Kernel, KernelShape};
pub use looks::DroneLooks;
pub use multi::{Combine, MultiTarget};
pub use scenarios::Scenarios;
pub use separable::{MAX_SUM_LANES, Separable};
pub use tiers::{RadiusTiers, TierSettings};
pub use traits::{Discount, Position, Scratch, StepBatch, Strategy, Utility};

//! The controlled drone model of the paper (eq. 8-9, section II.B), its speed limit,
//! rollouts, drone tracking and the rendezvous command sets `S_ij` of the planner's
//! heuristic (section V.B).
//!
//! * [`DroneModel`]: `x_k = E x_{k-1} + F u_{k-1} + w_{k-1}`, `y_k = G x_k + v_k`, built
//!   from physical parameters ([`DroneParams`]) with `track-core`'s exact discretisation
//!   (zero-order hold for the command).
//! * [`Command`]: an acceleration that can only be built inside the disc
//!   `|u| <= g Vmax`, which keeps the speed below `Vmax` at every instant
//!   ([`SpeedLimit`] has the proof).
//! * The exact speed limit ([`SpeedLimitKind::Exact`]): the admissible commands given the
//!   current velocity, a disc that moves with it ([`DroneModel::admissible_disc`]), used
//!   by the rendezvous (a small second-order-cone problem), the follow controller and the
//!   projections ([`DroneModel::project_command`], [`DroneModel::retract_command`],
//!   [`DroneModel::make_admissible`]).
//! * Rollouts: the mean path and the covariance at every step
//!   ([`DroneModel::rollout`], [`one_sigma_radius`]), allocation-free mean paths for hot
//!   loops ([`DroneModel::position_path_into`]) and seeded stochastic paths
//!   ([`RolloutSampler`]).
//! * [`DroneTracker`]: the drone's own (possibly lost) fixes through `track-core`'s
//!   Kalman filter with the command as input.
//! * Sensors: [`DroneSensor`] (what a drone sees of the target and the fix it reports,
//!   its own position uncertainty included) and the range-scaled [`RangeSensor`].
//! * Rendezvous: the exact solution of the convex problem "as close as possible to `P_j`
//!   at step `j`, then least effort" ([`DroneModel::rendezvous_into`]), the follow
//!   controller ([`DroneModel::follow_into`]) and the whole matrix
//!   ([`RendezvousTable`]).
//! * Wind ([`Wind`], [`WindyDrone`]): a mean wind plus an Ornstein-Uhlenbeck gust acting on
//!   the drones (ground velocity = air velocity + wind, `Vmax` limits the airspeed), the
//!   exact discretisation of the joint (position, airspeed, gust) system ([`WindAxis`]),
//!   a mean wind field on a grid ([`WindGrid`]), the drift-compensating rendezvous, and
//!   the planner's view of the wind ([`WindDrift`]).
//! * [`SharedWindTracker`]: one exact Kalman filter over all drones' states and the wind
//!   they share, from their own position fixes (the command centre's wind estimate).
//!
//! Sizes are const generics, `S = 2 D` checked at construction: [`PlanarDrone`] is the
//! paper's (`S = 4`, `D = 2`), [`SpatialDrone`] the 3-D one. Units are SI: metres,
//! seconds, m/s, m/s².
//!
//! # Example
//!
//! A drone at rest at the origin meets a point 40 m away at step 4, then follows a path:
//!
//! ```
//! use nalgebra::{Vector2, Vector4};
//! use swarm_dyn::{DroneParams, FollowSettings, PlanarDrone};
//!
//! # fn main() -> Result<(), swarm_dyn::Error> {
//! let drone = PlanarDrone::new(DroneParams { viscosity: 0.5, vmax: 20.0, ..Default::default() })?;
//! let start = Vector4::new(0.0, 0.0, 0.0, 0.0);
//! let (commands, report) = drone.rendezvous(&start, &Vector2::new(30.0, 26.0), 4)?;
//! assert!(report.reached && report.miss < 1e-6);
//! assert!(commands.iter().all(|u| u.norm() <= 0.5 * 20.0));
//!
//! // Too far for two steps: as close as the limit allows.
//! let (_, far) = drone.rendezvous(&start, &Vector2::new(500.0, 0.0), 2)?;
//! assert!(!far.reached && (far.miss - (500.0 - far.reach_radius)).abs() < 1e-9);
//!
//! // The whole S_ij matrix for two drones and three points.
//! let points = [Vector2::new(10.0, 0.0), Vector2::new(20.0, 0.0), Vector2::new(30.0, 0.0)];
//! let starts = [start, Vector4::new(-50.0, 10.0, 5.0, 0.0)];
//! let table = drone.rendezvous_table(&starts, &points, &FollowSettings::default())?;
//! assert_eq!(table.plan(1, 2).map(|p| p.len()), Some(3));
//! # Ok(())
//! # }
//! ```

mod error;
mod exact_rendezvous;
mod model;
mod rendezvous;
mod rollout;
mod sensor;
mod speed_limit;
mod tracking;
mod wind;
mod wind_tracking;

pub use error::{Error, Result};
pub use model::{Command, DroneModel, DroneParams, PlanarDrone, SpatialDrone, SpeedLimit};
pub use rendezvous::{FollowSettings, RendezvousReport, RendezvousTable};
pub use rollout::{Rollout, RolloutSampler, one_sigma_radius};
pub use sensor::{DroneSensor, RangeSensor, SensorResponse};
pub use speed_limit::{AdmissibleDisc, SPEED_SLACK, SpeedLimitKind};
pub use tracking::{DroneFlight, DroneTracker};
pub use wind::{
    PlanarWindyDrone, Wind, WindAxis, WindDrift, WindFlight, WindGrid, WindyDrone, wind_axis,
};
pub use wind_tracking::{SharedWindTracker, SwarmFlight, WindBelief};

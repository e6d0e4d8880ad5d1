//! Command planning for a swarm of surveillance drones: the paper's heuristic seed over
//! rendezvous assignments, a local hill-climb on common random numbers, and
//! receding-horizon (closed-loop) control (paper sections IV and V.B).
//!
//! * [`Problem`]: the drones' models and state estimates, the target forecast (from the
//!   Kalman filter or a sampler's posterior predictive, the same `track_core::Forecast`),
//!   the horizon `T`, the utility, the discount, how the expectation is estimated
//!   ([`EvaluationSettings`]) and an optional warm start. Bad problems are typed errors.
//! * [`Planner`]: one required method, `plan_on(problem, scenarios, rng, observer)`;
//!   `plan(problem, rng)` draws the common scenarios ([`PlanningScenarios`]) first.
//!   [`Observer`] hooks have no-op defaults ([`NoObserver`], [`Trace`]).
//! * [`HeuristicSeed`]: `P` = the forecast means, `S_ij` from `swarm_dyn`, every one of
//!   the `T^Nd` assignments evaluated on the same scenarios, or coordinate ascent over
//!   them beyond [`SeedSettings::enumeration_limit`] ([`SeedSearch`] says which ran).
//! * [`HillClimb`]: a compass search over single commands, admissible by projection,
//!   accepting only positive paired gains; the step shrinks on failure.
//! * [`SeedAndClimb`]: the whole planner (seed, or warm start when better, then climb).
//! * Baselines behind the same trait, at a given evaluation budget: [`Greedy`] (one
//!   drone at a time), [`RandomShooting`], [`CrossEntropy`] (the cross-entropy method),
//!   and [`AllRush`] (every drone to the earliest common rendezvous step; a control).
//! * Honest values: [`fresh_estimate`] (and [`Plan::with_fresh_estimate`]) re-estimate
//!   a plan on scenarios independent of the ones it was chosen on; [`evaluate_commands`]
//!   and [`scenario_values`] evaluate given commands on given scenarios.
//! * [`RecedingHorizon`] (alias [`ClosedLoop`]): per interval, fixes (each possibly lost)
//!   update the target KF and the drone trackers, the plan is re-optimised warm-started
//!   from the previous one shifted by a step, and the first commands are applied.
//!
//! A [`Plan`] holds the commands per drone and step, the predicted mean paths and
//! one-sigma radii, the rendezvous step per drone, the expected utility in all and per
//! step with its Monte Carlo standard error, the iterations and the [`Termination`].
//!
//! Candidates are evaluated in parallel on the ambient rayon pool with per-thread
//! buffers (no allocation per candidate); results are bit-identical at any thread
//! count. Every draw comes from the generator passed in (`rng: &mut R`).
//!
//! # Example
//!
//! Three drones at different distances, a target moving east, horizon 6:
//!
//! ```
//! use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector4};
//! use planner::{Planner, Problem, EvaluationSettings, SeedAndClimb, SeedSearch};
//! use rand::SeedableRng;
//! use rand_chacha::ChaCha8Rng;
//! use swarm_dyn::{DroneParams, PlanarDrone};
//! use track_core::{ContinuousModel, Gaussian, KalmanFilter, LinearGaussian};
//! use utility::{ClosestDrone, Kernel};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let target = ContinuousModel::viscous(0.05, 0.5)?;
//! let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
//! let model = LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 25.0)?;
//! let now = Gaussian::new(Vector4::new(0.0, 0.0, 6.0, 0.0), Matrix4::identity() * 4.0)?;
//! let forecast = KalmanFilter::new(&model).forecast(&now, 6)?;
//!
//! let params = DroneParams { viscosity: 1.0, vmax: 30.0, ..DroneParams::default() };
//! let drone = PlanarDrone::new(params)?;
//! let starts = [20.0, 70.0, 130.0]
//!     .map(|y| Gaussian::new(Vector4::new(0.0, -y, 0.0, 0.0), Matrix4::identity()).unwrap());
//! let utility = ClosestDrone::new(Kernel::gaussian(20.0)?);
//! let problem = Problem::new(std::slice::from_ref(&drone), &starts, &forecast, 6, &utility)?
//!     .with_evaluation(EvaluationSettings { scenarios: 200, drone_noise: true })?;
//!
//! let mut rng = ChaCha8Rng::seed_from_u64(7);
//! let plan = SeedAndClimb::default().plan(&problem, &mut rng)?;
//! assert_eq!(plan.seed_search(), Some(SeedSearch::Enumeration { assignments: 216 }));
//! // The hill-climb never lowers the seed's value on the same scenarios.
//! assert!(plan.expected().mean >= plan.start_value().unwrap().mean);
//! // Every command is admissible: |u| <= g Vmax.
//! assert!(plan.all_commands().iter().all(|u| u.norm() <= 1.0 * 30.0));
//! // The nearer a drone, the earlier its seed rendezvous (paper Fig. 3-4).
//! assert!(plan.rendezvous_step(0) <= plan.rendezvous_step(1));
//! assert!(plan.rendezvous_step(1) <= plan.rendezvous_step(2));
//! # Ok(())
//! # }
//! ```

mod assess;
mod baselines;
mod climb;
mod engine;
mod error;
mod multi;
mod no_fly;
mod plan;
mod planner;
mod problem;
mod receding;
mod scenarios;
mod seed;
pub mod separation;

pub use assess::{evaluate_commands, fresh_estimate, scenario_values};
pub use baselines::{AllRush, CrossEntropy, Greedy, RandomShooting};
pub use climb::{HillClimb, HillClimbSettings};
pub use error::{Error, Result};
pub use no_fly::{
    NoFlyZone, NoFlyZones, Polygon, PolygonDefect, RECOVERY_MARGIN, RendezvousStatus, Violation,
    segments_intersect,
};
pub use plan::{Plan, SeedSearch, StartPoint, Stats, Termination};
pub use planner::{
    IterationState, NoObserver, Observer, Planner, SeedAndClimb, Trace, WarmStartPolicy,
};
pub use problem::{EvaluationSettings, Problem};
pub use receding::{
    Beliefs, ClosedLoop, Decision, HorizonMode, Models, RecedingHorizon, RecedingSettings,
    WindCentre,
};
pub use scenarios::PlanningScenarios;
pub use seed::{HeuristicSeed, SeedSettings};
pub use separation::SeparationRecovery;

//! Receding-horizon (closed-loop) control: each interval the new fixes update the target
//! filter and the drone trackers, the plan is re-optimised warm-started from the previous
//! one shifted by one step, and the first command is applied.

use rand::{Rng, RngExt};
use swarm_dyn::{
    Command, DroneModel, DroneTracker, SharedWindTracker, SpeedLimitKind, Wind, WindBelief,
    WindDrift, WindyDrone,
};
use track_core::{
    Fix, FusedStep, Gaussian, KalmanFilter, LinearGaussian, Linearisation, NonlinearFilter,
    Observation, SensorFix,
};
use utility::{Discount, Utility};

use crate::error::{Error, Result, setting};
use crate::no_fly::NoFlyZones;
use crate::plan::Plan;
use crate::planner::Planner;
use crate::problem::{EvaluationSettings, Problem};
use crate::separation::SeparationRecovery;

/// How the horizon evolves from one interval to the next.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum HorizonMode {
    /// The same horizon `T` at every interval (a sliding window; the mission never ends).
    #[default]
    Sliding,
    /// A mission of `T` intervals: after interval `k` the horizon is `T - k`, and the
    /// loop ends after `T` intervals (the paper's "time left in the surveillance").
    Mission,
}

/// The settings of the closed loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecedingSettings {
    /// The planning horizon `T` (at least 1).
    pub horizon: usize,
    /// Sliding window or shrinking mission horizon.
    pub mode: HorizonMode,
    /// The probability that a target fix is lost, in `[0, 1]`.
    pub target_fix_loss: f64,
    /// The probability that a drone's own fix is lost, in `[0, 1]` (per drone, per
    /// interval, independently).
    pub drone_fix_loss: f64,
    /// The discount of the mission utility.
    pub discount: Discount,
    /// How each plan's expected utility is estimated.
    pub evaluation: EvaluationSettings,
    /// The separation between drones, metres ([`Problem::with_separation`]), if any:
    /// every plan keeps it at every instant of its mean paths. At the start two drones
    /// closer than it are an error; later, a pair that execution noise has brought
    /// closer is held by `recovery` ([`Problem::with_separation_recovery`]).
    pub separation: Option<f64>,
    /// The rule for a pair closer than the separation at a re-plan: by default it is
    /// driven apart ([`SeparationRecovery::DriveApart`]); no effect without a
    /// separation.
    pub recovery: SeparationRecovery,
}

impl Default for RecedingSettings {
    /// `T = 6`, sliding, no fix lost, no discount, the default evaluation, no
    /// separation (and pairs inside one driven apart).
    fn default() -> Self {
        Self {
            horizon: 6,
            mode: HorizonMode::Sliding,
            target_fix_loss: 0.0,
            drone_fix_loss: 0.0,
            discount: Discount::NONE,
            evaluation: EvaluationSettings::default(),
            separation: None,
            recovery: SeparationRecovery::DriveApart,
        }
    }
}

impl RecedingSettings {
    /// Checks the settings.
    ///
    /// # Errors
    ///
    /// [`Error::ZeroHorizon`]; [`Error::InvalidSetting`] for a probability outside
    /// `[0, 1]` or bad evaluation settings.
    pub fn validate(&self) -> Result<()> {
        if self.horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        for (name, p) in [
            ("target_fix_loss", self.target_fix_loss),
            ("drone_fix_loss", self.drone_fix_loss),
        ] {
            setting(
                name,
                p,
                (0.0..=1.0).contains(&p),
                "must be a probability in [0, 1]",
            )?;
        }
        if let Some(s) = self.separation {
            setting("separation", s, s >= 0.0, "must be finite and >= 0 metres")?;
        }
        self.evaluation.validate()
    }
}

/// The models of the closed loop: the target's (position fixes) and the drones' (one
/// shared, or one per drone).
#[derive(Debug, Clone, PartialEq)]
pub struct Models<const S: usize, const D: usize> {
    /// The target's linear-Gaussian model with position fixes (paper eq. 3-6).
    pub target: LinearGaussian<f64, S, D>,
    /// The drones' models (paper eq. 8-9).
    pub drones: Vec<DroneModel<S, D>>,
}

/// The beliefs the loop starts from: the target's filtered state and each drone's.
#[derive(Debug, Clone, PartialEq)]
pub struct Beliefs<const S: usize> {
    /// The target's belief `x_{n|n}`.
    pub target: Gaussian<f64, S>,
    /// Each drone's belief.
    pub drones: Vec<Gaussian<f64, S>>,
}

/// The command centre's wind in the closed loop ([`RecedingHorizon::start_in_wind`]):
/// the drones in the wind (one per drone) and the joint belief of their states and the
/// shared wind, kept by a [`SharedWindTracker`].
#[derive(Debug, Clone, PartialEq)]
pub struct WindCentre<const S: usize, const D: usize> {
    drones: Vec<WindyDrone<S, D>>,
    belief: WindBelief,
}

impl<const S: usize, const D: usize> WindCentre<S, D> {
    /// The joint belief of the drones' states and the wind (layout of [`WindBelief`]).
    pub fn belief(&self) -> &WindBelief {
        &self.belief
    }

    /// The belief of the mean wind and (with a gust) the gust now, as one Gaussian of
    /// `2 D` (without a gust) or `D` components: `(w̄, γ)` as laid out in the joint
    /// belief.
    pub fn wind_block(&self) -> (nalgebra::DVector<f64>, nalgebra::DMatrix<f64>) {
        let w0 = self.drones.len() * S;
        let k = self.belief.mean.len() - w0;
        (
            self.belief.mean.rows(w0, k).into_owned(),
            self.belief.cov.view((w0, w0), (k, k)).into_owned(),
        )
    }

    /// The drones in the wind.
    pub fn drones(&self) -> &[WindyDrone<S, D>] {
        &self.drones
    }

    fn tracker(&self) -> Result<SharedWindTracker<'_, S, D>> {
        Ok(SharedWindTracker::new(&self.drones)?)
    }
}

/// The decision of one interval: the commands to apply now, the plan they come from, and
/// which fixes of the interval were lost.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision<const D: usize> {
    /// The interval `k` (0 for the decision at the start).
    pub interval: usize,
    /// The horizon the plan covers (0 once a mission is over).
    pub horizon: usize,
    /// The plan (`None` once a mission is over).
    pub plan: Option<Plan<D>>,
    /// The commands to apply over the next interval, one per drone (empty once a mission
    /// is over).
    pub commands: Vec<Command<D>>,
    /// Whether the target fix of this interval was lost (given as missing, or dropped).
    pub target_fix_lost: bool,
    /// Whether each drone's fix of this interval was lost.
    pub drone_fixes_lost: Vec<bool>,
    /// The drones whose estimate lay inside a no-fly zone at this re-plan: the plan
    /// starts them from the nearest state outside the zones
    /// ([`crate::NoFlyZones::recovered_state`]) instead of aborting the mission (empty
    /// without zones, and at the start, where a drone inside a zone is an error).
    pub recovered: Vec<usize>,
    /// Whether this re-plan relaxed pairs of drones at least the separation apart that
    /// were closing too fast to be held to it ([`Problem::with_converging_pairs_relaxed`]):
    /// with a separation, a re-plan that finds no plan holding every such pair to the
    /// separation (`Error::NoSeparatedPlan`) plans again with them driven apart, and says
    /// so here (`false` at the start, without a separation, and when the first attempt
    /// succeeded).
    pub converging_relaxed: bool,
}

impl<const D: usize> Decision<D> {
    /// The decision at interval 0 before the first plan: no plan, no command, nothing lost.
    fn before_the_first_plan(horizon: usize, drones: usize) -> Self {
        Self {
            interval: 0,
            horizon,
            plan: None,
            commands: Vec::new(),
            target_fix_lost: false,
            drone_fixes_lost: vec![false; drones],
            recovered: Vec::new(),
            converging_relaxed: false,
        }
    }
}

/// Receding-horizon control of the swarm (paper sections IV-V.B, closed loop).
///
/// [`RecedingHorizon::start`] plans from the initial beliefs; each
/// [`RecedingHorizon::step`] is one interval: the commands of the last decision were
/// applied, the new fixes arrive (each may be lost with its probability), the target
/// Kalman filter and each drone's tracker are updated, the plan is re-optimised
/// warm-started from the previous one shifted by one step, and the first commands of
/// the new plan are the next decision.
///
/// # Math
///
/// ```text
/// target:  x_{k|k} = KF update( T x_{k-1|k-1}, y_k )              (paper eq. 7)
/// drone i: x^i_{k|k} = KF update( E x^i_{k-1|k-1} + F u^i_{k-1}, y^i_k )  (eq. 8-9)
/// plan_k = planner( forecast of x_{k+1..k+T} | x_{k|k},  warm = shift(plan_{k-1}) )
/// u^i_k  = first command of plan_k for drone i
/// ```
///
/// Reproducible: per interval the generator draws, in order, one uniform for the target
/// fix's loss and one per drone fix (only for a probability `> 0`), then the planner's
/// scenarios and its own draws.
#[derive(Debug, Clone)]
pub struct RecedingHorizon<U, P, const S: usize, const D: usize> {
    planner: P,
    utility: U,
    models: Models<S, D>,
    beliefs: Beliefs<S>,
    settings: RecedingSettings,
    decision: Decision<D>,
    finished: bool,
    wind: Option<WindCentre<S, D>>,
    no_fly: NoFlyZones,
    refresh: Option<UtilityRefresh<U, S>>,
    observation: Option<TargetObservation<S, D>>,
}

/// A nonlinear observation of the target (a range-bearing radar) and the filter's
/// linearisation ([`RecedingHorizon::with_target_observation`]).
struct TargetObservation<const S: usize, const D: usize> {
    observation: std::sync::Arc<dyn Observation<f64, S, D> + Send + Sync>,
    linearisation: Linearisation<f64>,
}

impl<const S: usize, const D: usize> Clone for TargetObservation<S, D> {
    fn clone(&self) -> Self {
        Self {
            observation: std::sync::Arc::clone(&self.observation),
            linearisation: self.linearisation,
        }
    }
}

impl<const S: usize, const D: usize> std::fmt::Debug for TargetObservation<S, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TargetObservation")
            .field("linearisation", &self.linearisation)
            .finish_non_exhaustive()
    }
}

/// The function that rebuilds a closed loop's utility from the target's current belief
/// at every re-plan ([`RecedingHorizon::with_utility_refresh`]): given the filtered
/// belief `x_{k|k}` and the re-plan's horizon, the utility to plan with.
type RefreshFn<U, const S: usize> = dyn Fn(&Gaussian<f64, S>, usize) -> Result<U> + Send + Sync;

/// A shared [`RefreshFn`] (cloned with the loop).
struct UtilityRefresh<U, const S: usize>(std::sync::Arc<RefreshFn<U, S>>);

impl<U, const S: usize> Clone for UtilityRefresh<U, S> {
    fn clone(&self) -> Self {
        Self(std::sync::Arc::clone(&self.0))
    }
}

impl<U, const S: usize> std::fmt::Debug for UtilityRefresh<U, S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("UtilityRefresh(..)")
    }
}

/// The closed loop under its other name.
pub type ClosedLoop<U, P, const S: usize, const D: usize> = RecedingHorizon<U, P, S, D>;

impl<U, P, const S: usize, const D: usize> RecedingHorizon<U, P, S, D>
where
    U: Utility<D> + Sync,
    P: Planner<S, D>,
{
    /// The loop at interval 0: checks everything and makes the first plan.
    ///
    /// # Errors
    ///
    /// As [`RecedingSettings::validate`]; [`Error::NoDrones`];
    /// [`Error::DimensionMismatch`] when there are neither 1 nor `Nd` drone models; the
    /// errors of [`Problem::new`] and the planner.
    pub fn start<R: Rng + ?Sized>(
        planner: P,
        utility: U,
        models: Models<S, D>,
        beliefs: Beliefs<S>,
        settings: RecedingSettings,
        rng: &mut R,
    ) -> Result<Self> {
        Self::start_with_no_fly(
            planner,
            utility,
            models,
            beliefs,
            settings,
            NoFlyZones::new(),
            rng,
        )
    }

    /// [`RecedingHorizon::start`] in an airspace with no-fly zones: every re-plan is
    /// made with [`Problem::with_no_fly`] from the current estimates (an empty set is
    /// [`RecedingHorizon::start`] exactly).
    ///
    /// # Errors
    ///
    /// As [`RecedingHorizon::start`]; [`Error::StartsInZone`] when a drone's estimate
    /// lies in a zone at a re-plan.
    pub fn start_with_no_fly<R: Rng + ?Sized>(
        planner: P,
        utility: U,
        models: Models<S, D>,
        beliefs: Beliefs<S>,
        settings: RecedingSettings,
        no_fly: NoFlyZones,
        rng: &mut R,
    ) -> Result<Self> {
        settings.validate()?;
        if beliefs.drones.is_empty() {
            return Err(Error::NoDrones);
        }
        if models.drones.len() != 1 && models.drones.len() != beliefs.drones.len() {
            return Err(Error::DimensionMismatch {
                what: "drone models (one shared, or one per drone)",
                expected: beliefs.drones.len(),
                found: models.drones.len(),
            });
        }
        beliefs.target.validate()?;
        let nd = beliefs.drones.len();
        let mut this = Self {
            planner,
            utility,
            models,
            beliefs,
            settings,
            decision: Decision::before_the_first_plan(settings.horizon, nd),
            finished: false,
            wind: None,
            no_fly,
            refresh: None,
            observation: None,
        };
        let (plan, _, _) = this.replan(settings.horizon, None, true, rng)?;
        this.decision.commands = plan.first_commands().collect();
        this.decision.plan = Some(plan);
        Ok(this)
    }

    /// The loop at interval 0 in the wind, planned wind-aware: the command centre keeps
    /// one [`SharedWindTracker`] over all drones' states and the shared wind (mean and
    /// gust), updated by every drone's own fixes, and plans each interval in the wind it
    /// estimates ([`Problem::with_wind`] with [`SharedWindTracker::drift`]).
    ///
    /// `wind` gives the gust's law (`gust_std`, `gust_time`) and the forecast of the mean
    /// wind (`wind.mean`); `mean_wind_cov` is the forecast's covariance (m²/s², the prior
    /// of `w̄`; zero for a known mean wind). The drones' beliefs and the gust start
    /// independent, the gust at its stationary law. The wind-blind baseline is
    /// [`RecedingHorizon::start`] (the paper's command centre: still-air trackers and
    /// plans).
    ///
    /// # Math
    ///
    /// ```text
    /// z_k = (x^1_k, .., x^N_k, w̄, γ_k),   z_{k|k} = KF update(T z_{k-1|k-1} + F u_{k-1}, y^{1..N}_k)
    /// plan_k = planner( forecast | x^i_{k|k},  drift Δ_h ~ (w̄, γ_k)_{k|k} )
    /// ```
    ///
    /// Reproducible as [`RecedingHorizon::start`] (the same draws in the same order).
    ///
    /// # Errors
    ///
    /// As [`RecedingHorizon::start`]; [`Error::Dynamics`] for a wind a drone cannot hold
    /// its position in (`|w̄| >= Vmax`), a bad gust or a `mean_wind_cov` that is not a
    /// covariance.
    #[allow(clippy::too_many_arguments)] // `start`'s six plus the wind and its prior
    pub fn start_in_wind<R: Rng + ?Sized>(
        planner: P,
        utility: U,
        models: Models<S, D>,
        beliefs: Beliefs<S>,
        settings: RecedingSettings,
        wind: Wind<D>,
        mean_wind_cov: nalgebra::SMatrix<f64, D, D>,
        rng: &mut R,
    ) -> Result<Self> {
        settings.validate()?;
        if beliefs.drones.is_empty() {
            return Err(Error::NoDrones);
        }
        if models.drones.len() != 1 && models.drones.len() != beliefs.drones.len() {
            return Err(Error::DimensionMismatch {
                what: "drone models (one shared, or one per drone)",
                expected: beliefs.drones.len(),
                found: models.drones.len(),
            });
        }
        beliefs.target.validate()?;
        let nd = beliefs.drones.len();
        let shared = models.drones.len() == 1;
        let drones = (0..nd)
            .map(|i| WindyDrone::new(models.drones[if shared { 0 } else { i }].clone(), wind))
            .collect::<swarm_dyn::Result<Vec<_>>>()?;
        let tracker = SharedWindTracker::new(&drones)?;
        let belief = tracker.prior(
            &beliefs.drones,
            &Gaussian {
                mean: wind.mean,
                cov: mean_wind_cov,
            },
        )?;
        let mut this = Self {
            planner,
            utility,
            models,
            beliefs,
            settings,
            decision: Decision::before_the_first_plan(settings.horizon, nd),
            finished: false,
            wind: Some(WindCentre { drones, belief }),
            // Zones are on the ground and this plan is in the air frame: none in wind
            // (`Problem::with_no_fly` refuses the pair).
            no_fly: NoFlyZones::default(),
            refresh: None,
            observation: None,
        };
        let (plan, _, _) = this.replan(settings.horizon, None, true, rng)?;
        this.decision.commands = plan.first_commands().collect();
        this.decision.plan = Some(plan);
        Ok(this)
    }

    /// One interval: the last decision's commands were applied; `target_fix` and
    /// `drone_fixes` (one per drone; any may be missing, whole or per component) are the
    /// fixes at its end. Returns the new decision.
    ///
    /// # Errors
    ///
    /// [`Error::MissionComplete`] after the last interval of a mission;
    /// [`Error::DimensionMismatch`] for another number of drone fixes; [`Error::Track`]
    /// for a non-finite observed component; the planner's errors.
    pub fn step<R: Rng + ?Sized>(
        &mut self,
        target_fix: &Fix<f64, D>,
        drone_fixes: &[Fix<f64, D>],
        rng: &mut R,
    ) -> Result<&Decision<D>> {
        self.step_fused(target_fix, &[], drone_fixes, rng)
    }

    /// [`RecedingHorizon::step`] with the fixes of other sensors (drone-borne ones) fused
    /// into the target's belief with the radar fix: the target update is
    /// [`KalmanFilter::update_fused`] of the radar fix (lost with its probability, as in
    /// `step`) and `sensor_fixes` (each with its own covariance; a sensor that saw
    /// nothing is simply not in the slice). With `sensor_fixes` empty this is `step`
    /// exactly (the same code path, bit for bit). The random draws are `step`'s: the
    /// sensor fixes are never lost here (their detection is the caller's).
    ///
    /// # Math
    ///
    /// ```text
    /// x_{k|k} = KF update( T x_{k-1|k-1}, [y_k; z_1; ..; z_J] ),  cov blockdiag(R, R_1, .., R_J)
    /// ```
    ///
    /// # Errors
    ///
    /// As [`RecedingHorizon::step`].
    pub fn step_fused<R: Rng + ?Sized>(
        &mut self,
        target_fix: &Fix<f64, D>,
        sensor_fixes: &[SensorFix<f64, D>],
        drone_fixes: &[Fix<f64, D>],
        rng: &mut R,
    ) -> Result<&Decision<D>> {
        if self.finished {
            return Err(Error::MissionComplete {
                steps: self.decision.interval,
            });
        }
        let nd = self.beliefs.drones.len();
        if drone_fixes.len() != nd {
            return Err(Error::DimensionMismatch {
                what: "drone fixes (one per drone)",
                expected: nd,
                found: drone_fixes.len(),
            });
        }
        // Losses first, in a fixed order, so that the draws do not depend on the data.
        let lose_target = lost(self.settings.target_fix_loss, rng);
        let lose_drone: Vec<bool> = (0..nd)
            .map(|_| lost(self.settings.drone_fix_loss, rng))
            .collect();

        let missing = Fix::missing();
        let kf = KalmanFilter::new(&self.models.target);
        let fix = if lose_target { &missing } else { target_fix };
        let target = if let Some(o) = self.observation.as_ref() {
            if !sensor_fixes.is_empty() {
                return Err(Error::Unsupported(
                    "drone sensor fixes fused with a nonlinear target observation",
                ));
            }
            // A borrow of the trait object is itself an `Observation` (the blanket impl).
            let observation: &(dyn Observation<f64, S, D> + Send + Sync) = &*o.observation;
            NonlinearFilter::new(&self.models.target, &observation, o.linearisation)?
                .step(&self.beliefs.target, fix)?
                .posterior
        } else if sensor_fixes.is_empty() {
            kf.step(&self.beliefs.target, fix)?.posterior
        } else {
            let predicted = kf.predict(&self.beliefs.target);
            let step = FusedStep::new(*fix, sensor_fixes.to_vec());
            kf.update_fused(&predicted, &step)?.posterior
        };
        let mut drones = Vec::with_capacity(nd);
        if let Some(centre) = self.wind.as_ref() {
            let fixes: Vec<Fix<f64, D>> = (0..nd)
                .map(|i| {
                    if lose_drone[i] {
                        missing
                    } else {
                        drone_fixes[i]
                    }
                })
                .collect();
            if self.decision.commands.len() != nd {
                return Err(Error::Internal(
                    "the last decision has no command for every drone",
                ));
            }
            let tracker = centre.tracker()?;
            let belief = tracker.step(&centre.belief, &self.decision.commands, &fixes)?;
            for i in 0..nd {
                drones.push(tracker.drone_state(&belief, i)?);
            }
            if let Some(c) = self.wind.as_mut() {
                c.belief = belief;
            }
        } else {
            for (i, belief) in self.beliefs.drones.iter().enumerate() {
                let model = &self.models.drones[if self.models.drones.len() == 1 { 0 } else { i }];
                let tracker = DroneTracker::new(model);
                let fix = if lose_drone[i] {
                    &missing
                } else {
                    &drone_fixes[i]
                };
                let command = *self.decision.commands.get(i).ok_or(Error::Internal(
                    "the last decision has no command for every drone",
                ))?;
                drones.push(tracker.step(belief, &command, fix)?.posterior);
            }
        }
        self.beliefs.target = target;
        self.beliefs.drones = drones;

        let interval = self.decision.interval + 1;
        let horizon = match self.settings.mode {
            HorizonMode::Sliding => self.settings.horizon,
            HorizonMode::Mission => self.settings.horizon.saturating_sub(interval),
        };
        let target_fix_lost = lose_target || target_fix.is_missing();
        let drone_fixes_lost = lose_drone
            .iter()
            .zip(drone_fixes)
            .map(|(&l, f)| l || f.is_missing())
            .collect();
        if horizon == 0 {
            self.finished = true;
            self.decision = Decision {
                interval,
                horizon: 0,
                plan: None,
                commands: Vec::new(),
                target_fix_lost,
                drone_fixes_lost,
                recovered: Vec::new(),
                converging_relaxed: false,
            };
            return Ok(&self.decision);
        }
        if let Some(refresh) = self.refresh.as_ref() {
            self.utility = (refresh.0)(&self.beliefs.target, horizon)?;
        }
        let warm = self
            .decision
            .plan
            .as_ref()
            .map(|p| p.shifted_commands(horizon));
        let (plan, recovered, converging_relaxed) =
            self.replan(horizon, warm.as_deref(), false, rng)?;
        self.decision = Decision {
            interval,
            horizon,
            commands: plan.first_commands().collect(),
            plan: Some(plan),
            target_fix_lost,
            drone_fixes_lost,
            recovered,
            converging_relaxed,
        };
        Ok(&self.decision)
    }

    /// The inputs of a (re-)plan from the current beliefs: the forecast over `horizon`,
    /// the drones' starts (a re-plan's estimate that noise put inside a zone moved to the
    /// nearest state outside; the first plan's starts are the user's: a drone inside a
    /// zone there is an error), the drones so moved, and the wind drift.
    #[allow(clippy::type_complexity)]
    fn plan_inputs(
        &self,
        horizon: usize,
        first: bool,
    ) -> Result<(
        track_core::Forecast<f64, S>,
        Vec<Gaussian<f64, S>>,
        Vec<usize>,
        Option<WindDrift<D>>,
    )> {
        let kf = KalmanFilter::new(&self.models.target);
        let forecast = kf.forecast(&self.beliefs.target, horizon)?;
        let mut recovered = Vec::new();
        let mut starts = self.beliefs.drones.clone();
        if !first && !self.no_fly.is_empty() {
            for (i, b) in self.beliefs.drones.iter().enumerate() {
                if let Some(x) = self.no_fly.recovered_state::<S, D>(&b.mean) {
                    starts[i].mean = x;
                    recovered.push(i);
                }
            }
        }
        let drift = match self.wind.as_ref() {
            Some(c) => Some(c.tracker()?.drift(&c.belief)?),
            None => None,
        };
        Ok((forecast, starts, recovered, drift))
    }

    /// The problem of a (re-)plan from [`Self::plan_inputs`].
    fn plan_problem<'p>(
        &'p self,
        forecast: &'p track_core::Forecast<f64, S>,
        starts: &'p [Gaussian<f64, S>],
        horizon: usize,
        first: bool,
        drift: Option<&'p WindDrift<D>>,
    ) -> Result<Problem<'p, U, S, D>> {
        let mut problem = Problem::new(
            &self.models.drones,
            starts,
            forecast,
            horizon,
            &self.utility,
        )?
        .with_discount(self.settings.discount)
        .with_evaluation(self.settings.evaluation)?
        .with_no_fly(&self.no_fly)?;
        problem = match (self.settings.separation, first) {
            (Some(s), true) => problem.with_separation(s)?,
            (Some(s), false) => problem.with_separation_recovery(s, self.settings.recovery)?,
            (None, _) => problem,
        };
        if let Some(d) = drift {
            problem = problem.with_wind(d);
        }
        Ok(problem)
    }

    /// The expected utility of the current decision's plan re-estimated on `scenarios`
    /// scenarios drawn with `rng` ([`crate::fresh_estimate`] on the problem the plan was
    /// made for: the same beliefs, horizon, utility, zones, separation and wind), with
    /// its standard error; `None` when there is no plan (a finished mission). With `rng`
    /// independent of the planner's generator it is an unbiased value of the plan, unlike
    /// its in-sample [`Plan::expected`].
    ///
    /// # Errors
    ///
    /// As [`crate::fresh_estimate`].
    pub fn fresh_estimate<R: Rng + ?Sized>(
        &self,
        scenarios: usize,
        rng: &mut R,
    ) -> Result<Option<utility::Estimate>> {
        let Some(plan) = self.decision.plan.as_ref() else {
            return Ok(None);
        };
        let (horizon, first) = (self.decision.horizon, self.decision.interval == 0);
        let (forecast, starts, _, drift) = self.plan_inputs(horizon, first)?;
        let mut problem = self.plan_problem(&forecast, &starts, horizon, first, drift.as_ref())?;
        if self.decision.converging_relaxed {
            problem = problem.with_converging_pairs_relaxed();
        }
        crate::fresh_estimate(&problem, plan.all_commands(), scenarios, rng).map(Some)
    }

    fn replan<R: Rng + ?Sized>(
        &self,
        horizon: usize,
        warm: Option<&[Command<D>]>,
        first: bool,
        rng: &mut R,
    ) -> Result<(Plan<D>, Vec<usize>, bool)> {
        let (forecast, starts, recovered, drift) = self.plan_inputs(horizon, first)?;
        let mut problem = self.plan_problem(&forecast, &starts, horizon, first, drift.as_ref())?;
        // Under the exact speed limit the admissible commands depend on the velocity, and
        // the drones' estimates moved since the plan was made: repair the shifted plan
        // from the new estimates (the disc limit needs no repair).
        let repaired;
        let warm = match warm {
            Some(w)
                if self
                    .models
                    .drones
                    .iter()
                    .any(|m| m.speed_limit_kind() != SpeedLimitKind::Disc) =>
            {
                let mut v = w.to_vec();
                for (i, belief) in starts.iter().enumerate() {
                    let model =
                        &self.models.drones[if self.models.drones.len() == 1 { 0 } else { i }];
                    model.make_admissible(&belief.mean, &mut v[i * horizon..(i + 1) * horizon])?;
                }
                repaired = v;
                Some(repaired.as_slice())
            }
            other => other,
        };
        if let Some(w) = warm {
            problem = problem.with_warm_start(w)?;
        }
        match self.planner.plan(&problem, rng) {
            // Execution noise can leave a pair just outside the separation on a course no
            // command separates in time: plan again with such pairs driven apart (the
            // same rule as for a pair inside it), and say so in the decision.
            Err(e @ Error::NoSeparatedPlan { .. })
                if !first && self.settings.recovery == SeparationRecovery::DriveApart =>
            {
                let problem = problem.with_converging_pairs_relaxed();
                // Only when some pair's bound changes: otherwise the same problem again
                // (on new scenarios) could hide the failure and report a relaxation.
                if !crate::separation::relaxes_any(&problem) {
                    return Err(e);
                }
                Ok((self.planner.plan(&problem, rng)?, recovered, true))
            }
            other => Ok((other?, recovered, false)),
        }
    }

    /// Rebuilds the utility from the target's current belief before every re-plan:
    /// after each interval's update, `refresh(x_{k|k}, horizon)` is the utility the
    /// re-plan optimises (the plan made at the start keeps the utility given to it).
    ///
    /// For a utility that depends on the target's belief, as the information utility's
    /// radar-only position covariances `P_1..P_T` do (`utility::radar_only_position_covs`
    /// from `x_{k|k}`): without the refresh every re-plan would measure the drones' gain
    /// against the covariances of the start, too large once the drones' fixes have been
    /// fused. A utility that does not depend on the belief needs none (and without one the
    /// loop is exactly as before).
    ///
    /// # Errors
    ///
    /// [`RecedingHorizon::step_fused`] returns the refresh's error.
    #[must_use]
    pub fn with_utility_refresh<F>(mut self, refresh: F) -> Self
    where
        F: Fn(&Gaussian<f64, S>, usize) -> Result<U> + Send + Sync + 'static,
    {
        self.refresh = Some(UtilityRefresh(std::sync::Arc::new(refresh)));
        self
    }

    /// The target observed through a nonlinear `observation` (a range-bearing radar,
    /// `track_core::RangeBearing`) instead of the linear radar of
    /// [`Models::target`]: each interval's target update is then the nonlinear filter's
    /// ([`NonlinearFilter::step`] with `linearisation`: EKF, IEKF or UKF) over the same
    /// linear dynamics, so the forecasts the re-plans use are unchanged in form (the
    /// Kalman forecast from the filtered belief). `target_fix` of
    /// [`RecedingHorizon::step`] is then the observation's measurement (range and bearing).
    /// The random draws are the same as without it. Without this call the loop is the
    /// linear one exactly.
    ///
    /// # Math
    ///
    /// ```text
    /// x_{k|k} = UKF (or EKF, IEKF) update( T x_{k-1|k-1}, y_k ),  y_k = h(x_k) + v_k
    /// plan_k  = planner( Kalman forecast of x_{k+1..k+T} | x_{k|k} )
    /// ```
    ///
    /// # Errors
    ///
    /// [`Error::Track`] for bad sigma-point or iteration parameters. Later,
    /// [`RecedingHorizon::step_fused`] returns [`Error::Unsupported`] for drone sensor
    /// fixes (a fused nonlinear update is not implemented) and the filter's errors (range
    /// zero: the target on the radar).
    pub fn with_target_observation<O>(
        mut self,
        observation: O,
        linearisation: Linearisation<f64>,
    ) -> Result<Self>
    where
        O: Observation<f64, S, D> + Send + Sync + 'static,
    {
        NonlinearFilter::new(&self.models.target, &observation, linearisation)?;
        self.observation = Some(TargetObservation {
            observation: std::sync::Arc::new(observation),
            linearisation,
        });
        Ok(self)
    }

    /// The utility the last plan was made with.
    pub fn utility(&self) -> &U {
        &self.utility
    }

    /// The current decision.
    pub fn decision(&self) -> &Decision<D> {
        &self.decision
    }

    /// The current plan (`None` once a mission is over).
    pub fn plan(&self) -> Option<&Plan<D>> {
        self.decision.plan.as_ref()
    }

    /// The current beliefs (target and drones).
    pub fn beliefs(&self) -> &Beliefs<S> {
        &self.beliefs
    }

    /// The command centre's wind (`None` unless started by
    /// [`RecedingHorizon::start_in_wind`]).
    pub fn wind(&self) -> Option<&WindCentre<S, D>> {
        self.wind.as_ref()
    }

    /// The models.
    pub fn models(&self) -> &Models<S, D> {
        &self.models
    }

    /// The settings.
    pub fn settings(&self) -> &RecedingSettings {
        &self.settings
    }

    /// Whether a mission has ended.
    pub fn is_finished(&self) -> bool {
        self.finished
    }
}

/// `true` with probability `p` (one uniform draw when `p > 0`).
fn lost<R: Rng + ?Sized>(p: f64, rng: &mut R) -> bool {
    p > 0.0 && rng.random::<f64>() < p
}

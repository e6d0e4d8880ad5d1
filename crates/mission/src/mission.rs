//! The mission: the simulated truth, the tracking up to the present, the plans at the
//! present, the receding-horizon closed loop and its Monte Carlo repetition.

use nalgebra::{DMatrix, DVector, Matrix2, Vector2, Vector4};
use planner::{Beliefs, Models, Plan, Planner, Problem, RecedingHorizon, RecedingSettings};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use swarm_dyn::{
    DroneSensor, PlanarDrone, PlanarWindyDrone, RangeSensor, SharedWindTracker, WindyDrone,
};
use track_core::{
    Fix, Forecast, Gaussian, KalmanFilter, Linearisation, NonlinearFilter, SensorFix, Simulation,
    Smoothed, nees, simulate, simulate_observed, standard_normal,
};
use utility::Utility;

use crate::error::Result;
use crate::scenario::{BoxedUtility, Scenario, UtilityKind};

/// The random streams of a mission: all from `ChaCha8Rng::seed_from_u64(seed)`, one
/// stream per purpose, so that changing one part (say the planner's budget) leaves the
/// simulated truth unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Stream {
    /// The target's true track and its radar fixes.
    Target = 0,
    /// Which fixes of the history are lost.
    HistoryLoss = 1,
    /// The drones' true start states, execution noise and own fixes; with `[wind]` also
    /// the mission's forecast error of the mean wind, the gust and its noise
    /// ([`run_mission`]).
    Drones = 2,
    /// The closed loop (losses, planner scenarios).
    ClosedLoop = 3,
    /// The plans at the present (one sub-stream per utility: 4, 5, 6).
    Plans = 4,
    /// The fresh scenarios that re-estimate each plan at the present (one sub-stream per
    /// utility: 40, 41, 42), independent of the scenarios the plan was chosen on.
    /// (The information utility's plan and fresh value use 7 and 43.)
    FreshValues = 40,
    /// The drones' sensor looks in the closed loop (detections and measurement noise),
    /// apart from every other stream so that sensors leave the rest of the mission
    /// unchanged.
    Sensors = 50,
}

/// The generator of `stream` for `seed`.
pub fn stream(seed: u64, stream: Stream) -> ChaCha8Rng {
    stream_at(seed, stream as u64)
}

pub(crate) fn stream_at(seed: u64, s: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(s);
    rng
}

/// The simulated truth and the tracking up to the present `t_p = n = history`.
#[derive(Debug, Clone)]
pub struct Tracked {
    /// The true target states `x_0 .. x_N` (`N = history + mission_steps + horizon`)
    /// and their fixes (all components; the history's losses are applied in
    /// [`Tracked::fixes`]).
    pub truth: Simulation<f64, 4, 2>,
    /// The fixes `y_1 .. y_n` of the history, lost ones missing (`(range, bearing)` with
    /// a range-bearing radar).
    pub fixes: Vec<Fix<f64, 2>>,
    /// The filter's `x_{k|k}`, `k = 1..n` (the Kalman filter's, or the UKF's).
    pub filtered: Vec<Gaussian<f64, 4>>,
    /// The RTS smoother's `x_{k|n}`, `k = 0..n`.
    pub smoothed: Smoothed<f64, 4>,
    /// The Kalman forecast `x_{n+1..n+T}`.
    pub forecast: Forecast<f64, 4>,
}

/// The default filter of a scenario with a range-bearing radar (`[target.radar]`): the
/// UKF with the default scaled sigma points (`α = 1, β = 2, κ = 0`, DESIGN.md), over the
/// history and in the closed loop. A scenario chooses another with the radar's `filter`,
/// `ukf_alpha`, `ukf_beta`, `ukf_kappa` keys ([`crate::TargetSpec::radar_filter`]).
pub const SCENARIO_LINEARISATION: Linearisation<f64> =
    Linearisation::Unscented(track_core::SigmaPoints {
        alpha: 1.0,
        beta: 2.0,
        kappa: 0.0,
    });

/// Simulates the target and tracks it over the history: with the Kalman filter and the
/// RTS smoother for the Cartesian radar, with the scenario's nonlinear filter (the UKF,
/// [`SCENARIO_LINEARISATION`], by default) and its RTS smoother for a range-bearing radar (`[target.radar]`, whose fixes
/// [`Tracked::fixes`] then holds as `(range, bearing)`).
///
/// # Errors
///
/// The filter's errors ([`crate::Error::Track`]); never for a parsed scenario in
/// practice.
pub fn track_history(scn: &Scenario) -> Result<Tracked> {
    let model = &scn.target.model;
    let total = scn.history + scn.mission_steps + scn.horizon;
    // With a range-bearing radar the fixes are `(range, bearing)` of the same true states:
    // `simulate_observed` draws in `simulate`'s order (x_0, then per step the process
    // noise and the two measurement normals), so the truth is the Cartesian radar's.
    let truth = match scn.target.radar.as_ref() {
        None => simulate(
            &model,
            &scn.target.prior,
            total,
            &mut stream(scn.seed, Stream::Target),
        )?,
        Some(radar) => simulate_observed(
            &model,
            radar,
            &scn.target.prior,
            total,
            &mut stream(scn.seed, Stream::Target),
        )?,
    };
    let mut loss = stream(scn.seed, Stream::HistoryLoss);
    let fixes: Vec<Fix<f64, 2>> = truth.fixes[..scn.history]
        .iter()
        .map(|f| {
            if scn.fix_loss > 0.0 && loss.random::<f64>() < scn.fix_loss {
                Fix::missing()
            } else {
                *f
            }
        })
        .collect();
    let (out, smoothed, forecast) = match scn.target.radar.as_ref() {
        None => {
            let kf = KalmanFilter::new(model);
            let out = kf.filter(&scn.target.prior, &fixes)?;
            let smoothed = kf.smooth(&out)?;
            let forecast = kf.forecast_after(&out, scn.horizon)?;
            (out, smoothed, forecast)
        }
        // The scenario's tracker (`[target.radar] filter`, by default the UKF with
        // DESIGN's default sigma points, `swarm-mission track`'s default), its smoother
        // (extended or unscented RTS) and the Kalman forecast (the dynamics are linear).
        Some(radar) => {
            let f = NonlinearFilter::new(model, radar, scn.target.radar_filter)?;
            let out = f.filter(&scn.target.prior, &fixes)?;
            let smoothed = f.smooth(&out)?;
            let forecast = f.forecast_after(&out, scn.horizon)?;
            (out, smoothed, forecast)
        }
    };
    Ok(Tracked {
        truth,
        fixes,
        filtered: out.filtered,
        smoothed,
        forecast,
    })
}

impl Tracked {
    /// The true state `x_k`.
    pub fn true_state(&self, k: usize) -> Vector4<f64> {
        if k == 0 {
            self.truth.initial
        } else {
            self.truth.states[k - 1]
        }
    }

    /// The filtered belief at the present.
    pub fn present(&self) -> Option<&Gaussian<f64, 4>> {
        self.filtered.last()
    }
}

/// A plan made at the present for one utility.
#[derive(Debug, Clone)]
pub struct PresentPlan {
    /// The utility it maximises.
    pub kind: UtilityKind,
    /// The plan.
    pub plan: Plan<2>,
}

/// Plans at the present for the utility `kind`, from the drones' start beliefs and the
/// Kalman forecast, with the plan's fresh value ([`planner::Plan::fresh`]) on as many
/// independent scenarios as it was planned on ([`Stream::FreshValues`]).
///
/// # Errors
///
/// The planner's errors ([`crate::Error::Planner`]).
pub fn plan_at_present(
    scn: &Scenario,
    tracked: &Tracked,
    kind: UtilityKind,
) -> Result<PresentPlan> {
    let models = scn.drone_models()?;
    let starts: Vec<Gaussian<f64, 4>> = scn.drones.iter().map(|d| d.start).collect();
    let present = tracked
        .present()
        .ok_or(track_core::Error::EmptySequence { what: "history" })?;
    let utility = scn.build_utility(kind, present)?;
    let problem = Problem::new(&models, &starts, &tracked.forecast, scn.horizon, &*utility)?
        .with_discount(scn.utility.discount)
        .with_evaluation(scn.planner.evaluation)?
        .with_no_fly(&scn.no_fly)?;
    let drift = crate::wind_input::present_drift(scn, &models)?;
    let problem = match (&drift, scn.wind_aware) {
        (Some(d), true) => problem.with_wind(d),
        _ => problem,
    };
    // `[airspace] separation` (its start distances were checked with the scenario).
    let problem = match scn.airspace.separation {
        Some(s) => problem.with_separation(s)?,
        None => problem,
    };
    let index = kind.stream_index();
    let mut rng = stream_at(scn.seed, Stream::Plans as u64 + index);
    let plan = scn.planner.planner.plan(&problem, &mut rng)?;
    // The honest value: the same count of scenarios on an independent stream.
    let mut fresh = stream_at(scn.seed, Stream::FreshValues as u64 + index);
    let plan = plan.with_fresh_estimate(&problem, scn.planner.evaluation.scenarios, &mut fresh)?;
    Ok(PresentPlan { kind, plan })
}

/// How a planned drone meets the forecast target: the first step its mean path is within
/// the rendezvous radius of the forecast mean `P_h` (or never), next to its closest
/// approach.
///
/// # Math
///
/// ```text
/// d_h = |p^i_h - P_h|,  h = 1..T   (p^i_h: the drone's planned mean position at step h)
/// meets   = min { h : d_h <= rendezvous_radius }   (None when the set is empty)
/// closest = argmin_h d_h (the first on ties),  closest_distance = d_closest
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Meeting {
    /// The first step `h` (`1..=T`) with `d_h <= rendezvous_radius`; `None` if none.
    pub meets: Option<usize>,
    /// The distance at [`Meeting::meets`], metres.
    pub meets_distance: Option<f64>,
    /// The step of the closest approach (`Plan::closest_approach_step`).
    pub closest_step: usize,
    /// The distance at the closest approach, metres.
    pub closest_distance: f64,
}

impl Meeting {
    /// The meeting of drone `i` of `plan` with its forecast target, for `radius` metres.
    ///
    /// # Panics
    ///
    /// If `i >= plan.drones()`.
    pub fn of(plan: &Plan<2>, i: usize, radius: f64) -> Self {
        let d: Vec<f64> = plan
            .mean_path(i)
            .iter()
            .zip(plan.target_means())
            .map(|(p, q)| (p - q).norm())
            .collect();
        let meets = d.iter().position(|&x| x <= radius);
        let closest_step = plan.closest_approach_step(i);
        Self {
            meets: meets.map(|h| h + 1),
            meets_distance: meets.map(|h| d[h]),
            closest_step,
            closest_distance: d.get(closest_step - 1).copied().unwrap_or(f64::NAN),
        }
    }
}

/// One interval of the closed loop, recorded at its end (time `t_p + k dt`).
#[derive(Debug, Clone, PartialEq)]
pub struct MissionStep {
    /// The interval `k = 1..`.
    pub k: usize,
    /// The true target state.
    pub target: Vector4<f64>,
    /// The target's filtered belief after the interval's fix.
    pub estimate: Gaussian<f64, 4>,
    /// Whether the interval's target fix was lost.
    pub fix_lost: bool,
    /// The drones' true states.
    pub drones: Vec<Vector4<f64>>,
    /// The commands applied over the interval.
    pub commands: Vec<Vector2<f64>>,
    /// The realised utility `U(true target, true drones)` at the end of the interval.
    pub utility: f64,
    /// The utility the plan in force expected for this step.
    pub expected: f64,
    /// The distance of the closest drone to the target, metres.
    pub min_distance: f64,
    /// The NEES of the target belief against the truth (4 degrees of freedom).
    pub nees: f64,
    /// The drones' sensor fixes of the interval fused into the target's belief, each
    /// with the index of its drone (empty without `[drones.sensor]`, or when no sensor
    /// saw the target).
    pub sensor_fixes: Vec<(usize, SensorFix<f64, 2>)>,
    /// The wind at the end of the interval (`None` in still air).
    pub wind: Option<WindStep>,
}

/// The wind of one interval of the closed loop, at its end.
#[derive(Debug, Clone, PartialEq)]
pub struct WindStep {
    /// The true mean wind `w̄ = velocity + δ` of the mission, m/s (with a grid, the wind
    /// at each drone is the grid's value there plus `δ`).
    pub mean: Vector2<f64>,
    /// The true gust `γ_k`, m/s (zero without a gust).
    pub gust: Vector2<f64>,
    /// The command centre's belief of `(w̄, γ_k)` (`(w̄)` alone without a gust) when it
    /// plans wind-aware; `None` when blind.
    pub estimate: Option<(DVector<f64>, DMatrix<f64>)>,
}

impl WindStep {
    /// The NEES of the wind estimate against the truth: `e^T P^-1 e` with
    /// `e = (w̄, γ) - m` (4 degrees of freedom with a gust, 2 without); `None` when blind
    /// or for a singular covariance.
    pub fn nees(&self) -> Option<f64> {
        let (m, p) = self.estimate.as_ref()?;
        let truth: Vec<f64> = self.mean.iter().chain(self.gust.iter()).copied().collect();
        let e = DVector::from_iterator(m.len(), (0..m.len()).map(|i| truth[i] - m[i]));
        let chol = p.clone().cholesky()?;
        Some(e.dot(&chol.solve(&e)))
    }
}

/// The metrics of one closed-loop mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metrics {
    /// Root-mean-square position error of the target's filtered estimate over the
    /// mission, metres.
    pub rmse: f64,
    /// Mean NEES of the target belief (4 degrees of freedom; 4 when consistent).
    pub nees: f64,
    /// Seconds after `t_p` until a drone is first within the rendezvous radius (`None`
    /// if never).
    pub first_rendezvous: Option<f64>,
    /// The mission utility: the sum of the realised utility over the intervals.
    pub utility: f64,
    /// The mission utility the first plan expected over its horizon, on the scenarios it
    /// was chosen on (in-sample: biased upward).
    pub expected_first_plan: f64,
    /// The first plan's expected utility re-estimated on as many independent scenarios
    /// (`planner.scenarios`, from [`Stream::FreshValues`] + the utility's index, as
    /// `plan.json`'s fresh value), with its standard error; `None` without a first plan
    /// or with `[[targets]]` (not computed there yet).
    pub fresh_first_plan: Option<utility::Estimate>,
    /// The plans of the loop (the first one and every re-plan) and how many of them
    /// stopped on their budget or iteration limit rather than at a local maximum.
    pub plans_on_budget: (usize, usize),
}

/// A whole closed-loop mission.
#[derive(Debug, Clone)]
pub struct MissionRun {
    /// The truth and the tracking up to the present.
    pub tracked: Tracked,
    /// The first plan (at the present).
    pub first_plan: Option<Plan<2>>,
    /// The intervals.
    pub steps: Vec<MissionStep>,
    /// The drones' true states at the present.
    pub drone_starts: Vec<Vector4<f64>>,
    /// The metrics.
    pub metrics: Metrics,
}

/// The distance between the positions `(p1, p2)` of two states `(p1, p2, v1, v2)`,
/// metres.
pub(crate) fn position_distance(a: &Vector4<f64>, b: &Vector4<f64>) -> f64 {
    (PlanarDrone::position(a) - PlanarDrone::position(b)).norm()
}

/// Runs the closed loop of `scn` with its utility: track the history, then for each
/// interval apply the commands to the true drones, take the new fixes, update the
/// filters, re-plan warm-started and record the step.
///
/// With `[wind]` the true drones fly in the true wind: the scenario's mean wind (or its
/// grid's value at each drone) plus the forecast error `δ ~ N(0, forecast_std² I)`, plus
/// one Ornstein-Uhlenbeck gust for all, `δ` and the gust's start drawn in this order on
/// [`Stream::Drones`] after the drones' start states;
/// [`SharedWindTracker::fly`]). Wind-aware (`[planner] wind_aware`, the default) the
/// command centre estimates the wind from the drones' own fixes and plans in it
/// ([`RecedingHorizon::start_in_wind`], the mean wind's prior `N(velocity,
/// forecast_std² I)`, [`crate::WindSpec::forecast_std`]); wind-blind it is the paper's command centre (still-air
/// trackers and plans). The truth's draws do not depend on the commands, so the aware and
/// the blind mission of one seed fly through the same noise (paired). Without `[wind]`
/// nothing changes (the same draws and numbers as before wind existed).
///
/// # Errors
///
/// The errors of the filter, the drone model and the planner.
pub fn run_mission(scn: &Scenario) -> Result<MissionRun> {
    let tracked = track_history(scn)?;
    run_mission_after(scn, tracked)
}

/// [`run_mission`] from an already tracked history.
///
/// # Errors
///
/// As [`run_mission`].
pub fn run_mission_after(scn: &Scenario, tracked: Tracked) -> Result<MissionRun> {
    let models = scn.drone_models()?;
    let starts: Vec<Gaussian<f64, 4>> = scn.drones.iter().map(|d| d.start).collect();
    let mut drng = stream(scn.seed, Stream::Drones);
    let mut truth: Vec<Vector4<f64>> = starts
        .iter()
        .map(|g| g.mean + track_core::psd_sqrt(&g.cov) * standard_normal::<f64, 4, _>(&mut drng))
        .collect();
    let drone_starts = truth.clone();
    let present = *tracked
        .present()
        .ok_or(track_core::Error::EmptySequence { what: "history" })?;
    let utility: BoxedUtility = scn.build_utility(scn.utility.kind, &present)?;
    let scoring: BoxedUtility = scn.build_utility(scn.utility.kind, &present)?;
    let sensors: Vec<(usize, RangeSensor)> = scn
        .drones
        .iter()
        .enumerate()
        .filter_map(|(i, d)| d.sensor.map(|s| (i, s)))
        .collect();
    let mut srng = stream(scn.seed, Stream::Sensors);
    let settings = RecedingSettings {
        horizon: scn.horizon,
        mode: scn.horizon_mode,
        target_fix_loss: scn.fix_loss,
        drone_fix_loss: scn.drone_fix_loss,
        discount: scn.utility.discount,
        evaluation: scn.planner.evaluation,
        separation: scn.airspace.separation,
        ..RecedingSettings::default()
    };
    let mut lrng = stream(scn.seed, Stream::ClosedLoop);
    let loop_models = Models {
        target: scn.target.model.clone(),
        drones: models.clone(),
    };
    let beliefs = Beliefs {
        target: present,
        drones: starts,
    };
    // The true wind: the drones in it (for the truth's flight) and the gust now, drawn
    // after the drones' start states on their stream (nothing drawn in still air).
    let windy: Option<Vec<PlanarWindyDrone>> = match &scn.wind {
        None => None,
        Some(w) => Some(
            models
                .iter()
                .map(|m| WindyDrone::new(m.clone(), w.wind))
                .collect::<swarm_dyn::Result<Vec<_>>>()?,
        ),
    };
    let truth_wind = windy.as_deref().map(SharedWindTracker::new).transpose()?;
    let mut forecast_error = Vector2::zeros();
    let mut gust = Vector2::zeros();
    if let Some(w) = scn.wind.as_ref() {
        if !(w.forecast_std.is_finite() && w.forecast_std >= 0.0) {
            return Err(crate::Error::input(
                scn.field_location("wind"),
                format!(
                    "the mean wind's forecast_std {} must be finite and >= 0 m/s",
                    w.forecast_std
                ),
            ));
        }
        if w.forecast_std > 0.0 {
            forecast_error = standard_normal::<f64, 2, _>(&mut drng) * w.forecast_std;
        }
        if w.wind.has_gust() {
            gust = standard_normal::<f64, 2, _>(&mut drng) * w.wind.gust_std;
        }
    }
    let mut control = match scn.wind.as_ref() {
        Some(w) if scn.wind_aware => RecedingHorizon::start_in_wind(
            scn.planner.planner,
            utility,
            loop_models,
            beliefs,
            settings,
            w.wind,
            Matrix2::identity() * w.forecast_std.powi(2),
            &mut lrng,
        )?,
        // The scenario refuses no-fly zones together with [wind]; in still air (or
        // planned blind) the zones hold.
        _ => RecedingHorizon::start_with_no_fly(
            scn.planner.planner,
            utility,
            loop_models,
            beliefs,
            settings,
            scn.no_fly.clone(),
            &mut lrng,
        )?,
    };
    // A range-bearing radar: the command centre tracks the target with the UKF (the
    // planner gets its Kalman forecast as it gets the Kalman filter's).
    if let Some(radar) = scn.target.radar {
        control = control.with_target_observation(radar, scn.target.radar_filter)?;
    }
    // The information utility's radar-only covariances follow the fused belief: each
    // re-plan measures the drones' gain from the current `x_{k|k}` (the paper's
    // utilities do not depend on the belief and keep the loop as it was).
    if scn.utility.kind == UtilityKind::Information {
        let rebuild = scn.clone();
        control = control.with_utility_refresh(move |belief, _horizon| {
            rebuild
                .build_utility(UtilityKind::Information, belief)
                .map_err(|e| match e {
                    crate::Error::Utility(u) => planner::Error::Utility(u),
                    crate::Error::Track(t) => planner::Error::Track(t),
                    crate::Error::Planner(p) => p,
                    _ => planner::Error::Internal("the information utility could not be rebuilt"),
                })
        });
    }
    let first_plan = control.plan().cloned();
    // The first plan's honest value: the problem it was made for, on scenarios drawn from
    // a stream independent of the closed loop's (which the planner drew from).
    let mut fresh_rng = stream_at(
        scn.seed,
        Stream::FreshValues as u64 + scn.utility.kind.stream_index(),
    );
    let fresh_first_plan =
        control.fresh_estimate(scn.planner.evaluation.scenarios, &mut fresh_rng)?;
    let on_budget =
        |p: Option<&Plan<2>>| usize::from(p.is_some_and(|p| !p.termination().converged()));
    let mut plans = usize::from(first_plan.is_some());
    let mut budget_stops = on_budget(first_plan.as_ref());
    let mut steps = Vec::with_capacity(scn.mission_steps);
    for k in 1..=scn.mission_steps {
        let decision = control.decision();
        if decision.commands.is_empty() {
            break;
        }
        let expected = decision
            .plan
            .as_ref()
            .and_then(|p| p.step_utilities().first().copied())
            .unwrap_or(f64::NAN);
        let commands = decision.commands.clone();
        let mut drone_fixes = Vec::with_capacity(truth.len());
        if let (Some(flight), Some(w)) = (truth_wind.as_ref(), scn.wind.as_ref()) {
            let means: Vec<Vector2<f64>> = truth
                .iter()
                .map(|x| {
                    w.grid
                        .as_ref()
                        .map_or(w.wind.mean, |g| g.mean_at(&PlanarDrone::position(x)))
                        + forecast_error
                })
                .collect();
            drone_fixes = flight.fly(&mut truth, &mut gust, &means, &commands, &mut drng)?;
        } else {
            for (i, x) in truth.iter_mut().enumerate() {
                let model: &PlanarDrone = &models[i];
                *x = model.step_mean(x, &commands[i])?
                    + model.process_cov_sqrt() * standard_normal::<f64, 4, _>(&mut drng);
                let y = PlanarDrone::position(x)
                    + standard_normal::<f64, 2, _>(&mut drng) * model.params().fix_std;
                drone_fixes.push(Fix::full(y));
            }
        }
        let n = scn.history + k;
        let target = tracked.true_state(n);
        let target_fix = tracked.truth.fixes[n - 1];
        let tpos = Vector2::new(target[0], target[1]);
        let dpos: Vec<Vector2<f64>> = truth.iter().map(PlanarDrone::position).collect();
        let realised = scoring.instantaneous(&tpos, &dpos);
        let min_distance = dpos
            .iter()
            .map(|p| (p - tpos).norm())
            .fold(f64::INFINITY, f64::min);
        // Each sensor looks at the true target from the drone's true position and
        // reports the absolute fix `navigation fix + relative measurement`, its
        // covariance `R_rel + fix_std² I` (`DroneSensor::simulate`).
        let mut sensor_fixes = Vec::with_capacity(sensors.len());
        for (i, sensor) in &sensors {
            let nav = drone_fixes[*i].value();
            if let Some(f) = DroneSensor::<2>::simulate(
                sensor,
                &dpos[*i],
                nav,
                &scn.navigation_cov(*i),
                &tpos,
                &mut srng,
            )? {
                sensor_fixes.push((*i, f));
            }
        }
        let fused: Vec<SensorFix<f64, 2>> = sensor_fixes.iter().map(|(_, f)| *f).collect();
        let decision = control.step_fused(&target_fix, &fused, &drone_fixes, &mut lrng)?;
        let fix_lost = decision.target_fix_lost;
        if let Some(p) = decision.plan.as_ref() {
            plans += 1;
            budget_stops += on_budget(Some(p));
        }
        let estimate = control.beliefs().target;
        let wind = scn.wind.as_ref().map(|w| WindStep {
            mean: w.wind.mean + forecast_error,
            gust,
            estimate: control.wind().map(|c| c.wind_block()),
        });
        steps.push(MissionStep {
            k,
            target,
            estimate,
            fix_lost,
            drones: truth.clone(),
            commands: commands.iter().map(|c| *c.value()).collect(),
            utility: realised,
            expected,
            min_distance,
            nees: nees(&estimate, &target)?,
            sensor_fixes,
            wind,
        });
    }
    let mut metrics = metrics(scn, &steps, first_plan.as_ref());
    metrics.plans_on_budget = (plans, budget_stops);
    metrics.fresh_first_plan = fresh_first_plan;
    Ok(MissionRun {
        tracked,
        first_plan,
        steps,
        drone_starts,
        metrics,
    })
}

fn metrics(scn: &Scenario, steps: &[MissionStep], first: Option<&Plan<2>>) -> Metrics {
    let n = steps.len().max(1) as f64;
    let sq: f64 = steps
        .iter()
        .map(|s| {
            (PlanarDrone::position(&s.estimate.mean) - PlanarDrone::position(&s.target))
                .norm_squared()
        })
        .sum();
    let dt = scn.target.dt.unwrap_or(1.0);
    Metrics {
        rmse: (sq / n).sqrt(),
        nees: steps.iter().map(|s| s.nees).sum::<f64>() / n,
        first_rendezvous: steps
            .iter()
            .find(|s| s.min_distance <= scn.rendezvous_radius)
            .map(|s| s.k as f64 * dt),
        utility: steps.iter().map(|s| s.utility).sum(),
        expected_first_plan: first.map_or(f64::NAN, |p| p.expected().mean),
        fresh_first_plan: None,
        plans_on_budget: (0, 0),
    }
}

/// Mean, standard deviation and range of one metric over Monte Carlo runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// The number of values.
    pub count: usize,
    /// The mean.
    pub mean: f64,
    /// The sample standard deviation (`n - 1`; 0 for one value).
    pub sd: f64,
    /// The smallest value.
    pub min: f64,
    /// The largest value.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (NaN fields for none).
    pub fn of(values: &[f64]) -> Self {
        let count = values.len();
        if count == 0 {
            return Self {
                count,
                mean: f64::NAN,
                sd: f64::NAN,
                min: f64::NAN,
                max: f64::NAN,
            };
        }
        let mean = values.iter().sum::<f64>() / count as f64;
        let var = if count > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (count - 1) as f64
        } else {
            0.0
        };
        Self {
            count,
            mean,
            sd: var.sqrt(),
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// The standard error of the mean, `sd / sqrt(count)`.
    pub fn std_error(&self) -> f64 {
        self.sd / (self.count as f64).sqrt()
    }
}

/// The result of `run --monte-carlo N`: the metrics of each run (run `i` is the mission
/// with seed `seed + i`) and their spreads.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarlo {
    /// The base seed.
    pub seed: u64,
    /// The metrics of each run, in run order.
    pub runs: Vec<Metrics>,
    /// With `[[targets]]`: how the drones split among the targets in each run, in run
    /// order (empty for one target).
    pub splits: Vec<crate::multi_mission::TargetSplit>,
}

impl MonteCarlo {
    /// The spread of a metric over the runs.
    pub fn spread(&self, f: impl Fn(&Metrics) -> Option<f64>) -> Spread {
        let v: Vec<f64> = self.runs.iter().filter_map(f).collect();
        Spread::of(&v)
    }

    /// The fraction of runs with a rendezvous.
    pub fn rendezvous_fraction(&self) -> f64 {
        let hit = self
            .runs
            .iter()
            .filter(|m| m.first_rendezvous.is_some())
            .count();
        hit as f64 / self.runs.len().max(1) as f64
    }
}

/// Runs `runs` missions of `scn` with the seeds `seed + i`, in parallel on the ambient
/// rayon pool; `tick` is called after each run (for a progress bar). The result does not
/// depend on the number of threads: each run draws only from its own seed's streams.
///
/// # Errors
///
/// The first failing run's error, in run order.
pub fn monte_carlo(scn: &Scenario, runs: usize, tick: &(dyn Fn() + Sync)) -> Result<MonteCarlo> {
    type One = (Metrics, Option<crate::multi_mission::TargetSplit>);
    let results: Vec<Result<One>> = (0..runs)
        .into_par_iter()
        .map(|i| {
            let s = scn.clone().with_seed(scn.seed.wrapping_add(i as u64));
            let r = if s.multi.is_some() {
                crate::multi_mission::run_multi_mission(&s).map(|m| (m.metrics, Some(m.split)))
            } else {
                run_mission(&s).map(|m| (m.metrics, None))
            };
            tick();
            r
        })
        .collect();
    let all = results.into_iter().collect::<Result<Vec<_>>>()?;
    let splits = all.iter().filter_map(|(_, s)| s.clone()).collect();
    Ok(MonteCarlo {
        seed: scn.seed,
        runs: all.into_iter().map(|(m, _)| m).collect(),
        splits,
    })
}

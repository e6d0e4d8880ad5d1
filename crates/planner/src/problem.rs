//! The planning problem: drones, their state estimates, the target forecast, the horizon,
//! the utility and how its expectation is estimated.

use swarm_dyn::{Command, DroneModel, WindDrift};
use track_core::{Forecast, Gaussian};
use utility::{Discount, Utility};

use crate::error::{Error, Result, setting};
use crate::no_fly::NoFlyZones;

/// How the expected utility is estimated: a sample average over a fixed set of scenarios
/// drawn once per plan (common random numbers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvaluationSettings {
    /// The number of scenarios `N` (target paths and drone deviations); at least 2, so
    /// that every estimate has a standard error.
    pub scenarios: usize,
    /// Whether the scenarios carry the drones' execution noise (their position deviations
    /// from the mean rollout, drawn through the drones' dynamics from their start
    /// covariances); without it the drones are at their mean positions.
    pub drone_noise: bool,
}

impl Default for EvaluationSettings {
    /// 1000 scenarios with drone execution noise.
    fn default() -> Self {
        Self {
            scenarios: 1000,
            drone_noise: true,
        }
    }
}

impl EvaluationSettings {
    /// The most scenarios a plan may draw (`2^24`, about 16.8 million): beyond it the
    /// per-step scenario storage (`N T` targets, `N T Nd` offsets) is out of any
    /// reasonable memory, and the request is a typo rather than a plan.
    pub const MAX_SCENARIOS: usize = 1 << 24;

    /// Checks the settings.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidSetting`] for fewer than 2 or more than
    /// [`EvaluationSettings::MAX_SCENARIOS`] scenarios.
    pub fn validate(&self) -> Result<()> {
        setting(
            "scenarios",
            self.scenarios as f64,
            self.scenarios >= 2,
            "at least 2 scenarios are needed for a standard error",
        )?;
        setting(
            "scenarios",
            self.scenarios as f64,
            self.scenarios <= Self::MAX_SCENARIOS,
            "at most EvaluationSettings::MAX_SCENARIOS = 2^24 scenarios",
        )
    }
}

/// A planning problem: `Nd` drones with their state estimates, the target forecast, the
/// remaining horizon `T`, the utility, the discount and the evaluation settings, with an
/// optional warm start.
///
/// The target state and the drone state share the layout `(p, v)` of `S = 2 D`
/// components (positions then velocities, metres and m/s); the first `D` components of
/// the forecast are the target's position. Step `h = 1..T` of a plan is the forecast
/// time `n + h` after the present `n`.
///
/// Built only through [`Problem::new`], which checks everything (so a planner can only
/// fail numerically on a built problem).
///
/// # Math
///
/// The planner maximises the sample average of the mission utility over the scenarios
/// `s = 1..N` (common random numbers):
///
/// ```text
/// J(u) = (1/N) Σ_s Σ_{h=1}^{T} γ^{h-1} U(x_{s,h}, {p^i_h(u) + ε^i_{s,h}})
/// p^i_h(u) = position of m^i_h,  m^i_h = E m^i_{h-1} + F u^i_{h-1},  m^i_0 = start mean
/// ```
///
/// over admissible commands `|u^i_k| <= g Vmax` (paper section IV).
#[derive(Debug, Clone, Copy)]
pub struct Problem<'a, U: ?Sized, const S: usize, const D: usize> {
    pub(crate) models: &'a [DroneModel<S, D>],
    pub(crate) starts: &'a [Gaussian<f64, S>],
    pub(crate) forecast: &'a Forecast<f64, S>,
    /// Every target's forecast (`forecast` is the first); one for [`Problem::new`].
    pub(crate) targets: &'a [Forecast<f64, S>],
    pub(crate) horizon: usize,
    pub(crate) utility: &'a U,
    pub(crate) discount: Discount,
    pub(crate) evaluation: EvaluationSettings,
    pub(crate) warm_start: Option<&'a [Command<D>]>,
    pub(crate) wind: Option<&'a WindDrift<D>>,
    pub(crate) no_fly: Option<&'a NoFlyZones>,
    pub(crate) separation: Option<f64>,
    /// The receding horizon's rule for pairs closer than the separation, if any.
    pub(crate) relaxed_separation: Option<crate::separation::SeparationRecovery>,
    /// Whether pairs at least the separation apart that the reference escape cannot keep
    /// that far apart are relaxed too ([`Problem::with_converging_pairs_relaxed`]).
    pub(crate) relax_converging: bool,
}

impl<'a, U: Utility<D> + ?Sized, const S: usize, const D: usize> Problem<'a, U, S, D> {
    /// The problem of steering the drones with state estimates `starts` (one per drone)
    /// for `horizon` steps against the target `forecast`, scored by `utility`. `models`
    /// holds one drone model shared by all drones, or one per drone. No discount, the
    /// default [`EvaluationSettings`], no warm start.
    ///
    /// # Errors
    ///
    /// [`Error::NoDrones`] for no starts; [`Error::ZeroHorizon`];
    /// [`Error::ForecastTooShort`] when the forecast covers fewer than `horizon` steps;
    /// [`Error::DimensionMismatch`] when `models` has neither 1 nor `starts.len()`
    /// entries or `S != 2 D`; [`Error::NonFinite`] for a non-finite start mean or forecast
    /// mean (index: the drone, the step); [`Error::Track`] for a start covariance that is
    /// not one.
    pub fn new(
        models: &'a [DroneModel<S, D>],
        starts: &'a [Gaussian<f64, S>],
        forecast: &'a Forecast<f64, S>,
        horizon: usize,
        utility: &'a U,
    ) -> Result<Self> {
        if S != 2 * D {
            return Err(Error::DimensionMismatch {
                what: "state size (twice the spatial dimension)",
                expected: 2 * D,
                found: S,
            });
        }
        if starts.is_empty() {
            return Err(Error::NoDrones);
        }
        if horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        if forecast.horizon() < horizon {
            return Err(Error::ForecastTooShort {
                forecast: forecast.horizon(),
                horizon,
            });
        }
        if models.len() != 1 && models.len() != starts.len() {
            return Err(Error::DimensionMismatch {
                what: "drone models (one shared, or one per drone)",
                expected: starts.len(),
                found: models.len(),
            });
        }
        for (i, g) in starts.iter().enumerate() {
            if !g.mean.iter().all(|x| x.is_finite()) || !g.cov.iter().all(|x| x.is_finite()) {
                return Err(Error::NonFinite {
                    what: "drone start state",
                    index: i,
                });
            }
            g.validate()?;
        }
        for (h, m) in forecast.means().take(horizon).enumerate() {
            if !m.iter().all(|x| x.is_finite()) {
                return Err(Error::NonFinite {
                    what: "target forecast mean",
                    index: h,
                });
            }
        }
        Ok(Self {
            models,
            starts,
            forecast,
            targets: std::slice::from_ref(forecast),
            horizon,
            utility,
            discount: Discount::NONE,
            evaluation: EvaluationSettings::default(),
            warm_start: None,
            wind: None,
            no_fly: None,
            separation: None,
            relaxed_separation: None,
            relax_converging: false,
        })
    }

    /// The problem of steering the drones against several targets (beyond the paper,
    /// issue 19): `forecasts[k]` is target `k`'s, the utility scores them all (a
    /// `utility::MultiTarget`; a single-target utility would see target 0 only). The
    /// planner's scenarios then carry every target ([`crate::PlanningScenarios::draw`])
    /// and the seed chooses a (target, step) rendezvous per drone
    /// ([`crate::HeuristicSeed`]). With one forecast this is [`Problem::new`].
    ///
    /// Several targets are planned in open, still air: [`Problem::with_wind`],
    /// [`Problem::with_no_fly`] and [`Problem::with_separation`] are refused by the
    /// planner for them ([`Error::Unsupported`]).
    ///
    /// # Errors
    ///
    /// [`Error::NoTargets`] for no forecast; as [`Problem::new`] for each forecast (a
    /// non-finite mean: index `k T + h`).
    pub fn new_multi(
        models: &'a [DroneModel<S, D>],
        starts: &'a [Gaussian<f64, S>],
        forecasts: &'a [Forecast<f64, S>],
        horizon: usize,
        utility: &'a U,
    ) -> Result<Self> {
        let first = forecasts.first().ok_or(Error::NoTargets)?;
        let mut problem = Self::new(models, starts, first, horizon, utility)?;
        for (k, f) in forecasts.iter().enumerate().skip(1) {
            if f.horizon() < horizon {
                return Err(Error::ForecastTooShort {
                    forecast: f.horizon(),
                    horizon,
                });
            }
            for (h, m) in f.means().take(horizon).enumerate() {
                if !m.iter().all(|x| x.is_finite()) {
                    return Err(Error::NonFinite {
                        what: "target forecast mean",
                        index: k * horizon + h,
                    });
                }
            }
        }
        problem.targets = forecasts;
        Ok(problem)
    }

    /// Every target's forecast: one for [`Problem::new`], `K` for
    /// [`Problem::new_multi`] (the first is [`Problem::forecast`]).
    pub fn targets(&self) -> &'a [Forecast<f64, S>] {
        self.targets
    }

    /// The paper's `P` of target `k`: its forecast's mean positions `P_1 .. P_T`
    /// (metres; still air). `None` for `k >= K`.
    pub fn target_means_of(&self, k: usize) -> Option<Vec<nalgebra::SVector<f64, D>>> {
        if k == 0 {
            return Some(self.target_means());
        }
        let f = self.targets.get(k)?;
        Some(
            f.means()
                .take(self.horizon)
                .map(|m| nalgebra::SVector::<f64, D>::from_fn(|c, _| m[c]))
                .collect(),
        )
    }

    /// The same problem with the discount `γ` (step `h = 1..T` weighted `γ^{h-1}`).
    #[must_use]
    pub fn with_discount(mut self, discount: Discount) -> Self {
        self.discount = discount;
        self
    }

    /// The same problem with other evaluation settings.
    ///
    /// # Errors
    ///
    /// As [`EvaluationSettings::validate`].
    pub fn with_evaluation(mut self, evaluation: EvaluationSettings) -> Result<Self> {
        evaluation.validate()?;
        self.evaluation = evaluation;
        Ok(self)
    }

    /// The same problem with a warm start: `Nd T` commands, drone-major (`commands[i T +
    /// k]` is drone `i`'s command over step `k`), e.g. the previous plan shifted by one
    /// step ([`crate::Plan::shifted_commands`]).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for another length; [`Error::Dynamics`] for a command
    /// checked against a looser speed limit than its drone's.
    pub fn with_warm_start(mut self, commands: &'a [Command<D>]) -> Result<Self> {
        let (nd, t) = (self.drones(), self.horizon);
        if commands.len() != nd * t {
            return Err(Error::DimensionMismatch {
                what: "warm-start commands (drones x horizon)",
                expected: nd * t,
                found: commands.len(),
            });
        }
        for i in 0..nd {
            self.model(i)
                .check_commands(&commands[i * t..(i + 1) * t])?;
        }
        self.warm_start = Some(commands);
        Ok(self)
    }

    /// The number of drones `Nd`.
    pub fn drones(&self) -> usize {
        self.starts.len()
    }

    /// The horizon `T`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The model of drone `i`.
    ///
    /// # Panics
    ///
    /// If `i >= Nd`.
    pub fn model(&self, i: usize) -> &'a DroneModel<S, D> {
        &self.models[if self.models.len() == 1 { 0 } else { i }]
    }

    /// The models as given (one shared, or one per drone).
    pub fn models(&self) -> &'a [DroneModel<S, D>] {
        self.models
    }

    /// The drones' state estimates.
    pub fn starts(&self) -> &'a [Gaussian<f64, S>] {
        self.starts
    }

    /// The target forecast.
    pub fn forecast(&self) -> &'a Forecast<f64, S> {
        self.forecast
    }

    /// The utility.
    pub fn utility(&self) -> &'a U {
        self.utility
    }

    /// The discount.
    pub fn discount(&self) -> Discount {
        self.discount
    }

    /// The evaluation settings.
    pub fn evaluation(&self) -> &EvaluationSettings {
        &self.evaluation
    }

    /// The warm start, if any.
    pub fn warm_start(&self) -> Option<&'a [Command<D>]> {
        self.warm_start
    }

    /// The paper's `P`: the forecast's most probable target positions `P_1 .. P_T`
    /// (metres), in the frame the drones are planned in: with a wind
    /// ([`Problem::with_wind`]) the air frame, `P_h - E[Δ_h]`.
    pub fn target_means(&self) -> Vec<nalgebra::SVector<f64, D>> {
        let mut out: Vec<_> = self
            .forecast
            .means()
            .take(self.horizon)
            .map(|m| nalgebra::SVector::<f64, D>::from_fn(|c, _| m[c]))
            .collect();
        for (p, d) in out.iter_mut().zip(self.mean_drift()) {
            *p -= d;
        }
        out
    }

    /// The same problem planned in the wind `wind` (the baseline, `[planner] wind_aware =
    /// false`, is the problem without it: still air).
    ///
    /// # Math
    ///
    /// A drone's position in wind is its still-air position plus the drift `Δ_h`, the
    /// same for every drone and independent of the commands ([`WindDrift`]). For a
    /// utility of the drones' positions relative to the target (all of this workspace's:
    /// they depend on distances to the target only), scoring drones at `p_h + Δ_h`
    /// against the target at `P_h` is scoring `p_h` against `P_h - Δ_h`: the planner
    /// works in the air frame, with the rendezvous points `P_h - E[Δ_h]` (exact drift
    /// compensation for a known mean wind) and per scenario the target path minus a
    /// drawn drift path (the wind's uncertainty on common random numbers). The plan's
    /// reported paths are shifted back to the ground by `E[Δ_h]`.
    #[must_use]
    pub fn with_wind(mut self, wind: &'a WindDrift<D>) -> Self {
        self.wind = Some(wind);
        self
    }

    /// The same problem with a separation of `metres` between every two drones at every
    /// instant of their planned noise-free paths (`[airspace] separation`): the seed,
    /// the hill-climb and the receding horizon only return plans that keep it
    /// ([`crate::separation`]). `0` keeps the drones from colliding only. Without it
    /// (the default) the plans are exactly those of the paper's planner.
    ///
    /// # Math
    ///
    /// ```text
    /// |p^i(t) - p^j(t)| >= s   for all t in [0, T D], all i != j
    /// ```
    ///
    /// with `p^i(t)` the mean path of drone `i` between the samples (the zero-order hold
    /// of the exact discretisation, [`crate::separation::IntervalMotion`]).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidSetting`] for a negative or non-finite separation;
    /// [`Error::DronesTooClose`] for two drones whose start means are closer than
    /// `metres` (the lowest pair).
    pub fn with_separation(mut self, metres: f64) -> Result<Self> {
        setting(
            "separation",
            metres,
            metres >= 0.0,
            "must be finite and >= 0 metres",
        )?;
        let nd = self.drones();
        for i in 0..nd {
            for j in i + 1..nd {
                let d = (DroneModel::<S, D>::position(&self.starts[i].mean)
                    - DroneModel::<S, D>::position(&self.starts[j].mean))
                .norm();
                if d < metres {
                    return Err(Error::DronesTooClose {
                        first: i,
                        second: j,
                        distance: d,
                        separation: metres,
                    });
                }
            }
        }
        self.separation = Some(metres);
        self.relaxed_separation = None;
        Ok(self)
    }

    /// [`Problem::with_separation`] for a problem of the receding horizon: a pair of
    /// drones whose estimates execution noise has brought closer than `metres` is driven
    /// apart ([`crate::separation::SeparationRecovery::DriveApart`]: over the first
    /// interval it is held to `min(s, d0 - m)`, `m` the closing its present velocities can
    /// force, then to a bound that rises to `s` as fast as the drones can open the pair),
    /// every other pair (at least `metres` apart) to `metres`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidSetting`] for a negative or non-finite separation.
    pub fn with_separation_recovering(self, metres: f64) -> Result<Self> {
        self.with_separation_recovery(metres, crate::separation::SeparationRecovery::DriveApart)
    }

    /// [`Problem::with_separation_recovering`] with the rule `recovery` for the pairs
    /// closer than `metres`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidSetting`] for a negative or non-finite separation.
    pub fn with_separation_recovery(
        mut self,
        metres: f64,
        recovery: crate::separation::SeparationRecovery,
    ) -> Result<Self> {
        setting(
            "separation",
            metres,
            metres >= 0.0,
            "must be finite and >= 0 metres",
        )?;
        self.separation = Some(metres);
        self.relaxed_separation = Some(recovery);
        Ok(self)
    }

    /// With [`crate::separation::SeparationRecovery::DriveApart`]
    /// ([`Problem::with_separation_recovering`]), also relaxes the pairs at least the
    /// separation `s` apart that are closing too fast to be held to it: a pair whose
    /// reference escape (the rule's) keeps it `s` apart over every interval of the
    /// horizon is held to `s` as before; any other is held to the rule's bound
    /// `min(s, L_k)` over interval `k` (over the first, `min(s, d0 - m)`, `m` the closing
    /// its present velocities can force) and driven apart by the seed's last resort.
    ///
    /// The receding horizon re-plans with this only when no plan holds those pairs to
    /// `s` (`crate::Error::NoSeparatedPlan`) and this changes some pair's bound:
    /// execution noise can leave two drones just outside the separation on a converging
    /// course ([`crate::Decision::converging_relaxed`]). The reference escape pushes at
    /// half the command bound, so a pair it cannot keep `s` apart may still be kept so
    /// by stronger commands; the bound only allows less. No effect without a separation
    /// or with another rule.
    #[must_use]
    pub fn with_converging_pairs_relaxed(mut self) -> Self {
        self.relax_converging = true;
        self
    }

    /// The separation between drones, metres, if any.
    pub fn separation(&self) -> Option<f64> {
        self.separation
    }

    /// The wind the problem is planned in, if any.
    pub fn wind(&self) -> Option<&'a WindDrift<D>> {
        self.wind
    }

    /// The expected drift `E[Δ_h]`, `h = 1..T` (zero without a wind), metres.
    pub fn mean_drift(&self) -> Vec<nalgebra::SVector<f64, D>> {
        let mut out = vec![nalgebra::SVector::<f64, D>::zeros(); self.horizon];
        if let Some(w) = self.wind {
            w.mean_drift_into(&mut out);
        }
        out
    }

    /// The same problem with no-fly zones: no planned path may touch one at any instant
    /// (checked exactly between the samples, [`NoFlyZones::path_violation`]). The seed
    /// repairs a rendezvous command set that would cross a zone (a go-around through
    /// outward-offset zone corners) or reports it unreachable
    /// ([`crate::RendezvousStatus`]); the hill-climb only accepts moves that keep a
    /// drone's path out of every zone. An empty set is open airspace: the plan is the
    /// one without zones, exactly.
    ///
    /// # Errors
    ///
    /// [`Error::StartsInZone`] for a drone whose start mean lies in a zone (closed
    /// region); [`Error::DimensionMismatch`] for a spatial dimension below 2;
    /// [`Error::Unsupported`] for a problem planned in a wind (the zones are on the
    /// ground, the plan in the air frame: not combined yet).
    pub fn with_no_fly(mut self, zones: &'a NoFlyZones) -> Result<Self> {
        if zones.is_empty() {
            self.no_fly = None;
            return Ok(self);
        }
        if D < 2 {
            return Err(Error::DimensionMismatch {
                what: "spatial dimension of a drone in no-fly zones (at least 2)",
                expected: 2,
                found: D,
            });
        }
        if self.wind.is_some() {
            return Err(Error::Unsupported(
                "no-fly zones together with a wind (planned in the air frame)",
            ));
        }
        for (i, g) in self.starts.iter().enumerate() {
            let p = nalgebra::SVector::<f64, D>::from_fn(|c, _| g.mean[c]);
            if let Some(z) = zones.zone_containing(&p) {
                return Err(Error::StartsInZone {
                    drone: i,
                    zone: zones.zones()[z].name().to_owned(),
                });
            }
        }
        self.no_fly = Some(zones);
        Ok(self)
    }

    /// The no-fly zones, if any.
    pub fn no_fly(&self) -> Option<&'a NoFlyZones> {
        self.no_fly
    }

    /// The one feasibility check of the planners (seed, climb, receding horizon, the
    /// plan's report): the first interval of drone `i`'s noise-free path from `start`
    /// under `commands` that touches a no-fly zone (`None` without zones).
    ///
    /// # Errors
    ///
    /// As [`NoFlyZones::path_violation`].
    pub fn zone_violation(
        &self,
        i: usize,
        start: &nalgebra::SVector<f64, S>,
        commands: &[Command<D>],
    ) -> Result<Option<crate::no_fly::Violation>> {
        match self.no_fly {
            None => Ok(None),
            Some(z) => z.path_violation(self.model(i), start, commands),
        }
    }
}

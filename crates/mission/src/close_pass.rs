//! The planner fed by the exact posterior predictive versus by the UKF forecast, on a
//! target passing close to a range-bearing radar (issue 17, "show the paper's point").
//!
//! Near the radar the posterior of the target's position is bent around it (a banana)
//! and the UKF's Gaussian is overconfident (`docs/model/track-mcmc.md`, the 60 m pass).
//! The planner draws its scenarios from a forecast; here it gets either the UKF's
//! Gaussian forecast or the exact posterior predictive: draws of the present state from
//! the exact sampler (particle Gibbs with ancestor sampling and the joint path move)
//! carried forward by the linear dynamics ([`exact_predictive`]). Both plans (the
//! default planner, the same budget, the same planner stream) are then valued by two
//! judges, each on common scenarios for both plans (common random numbers, so the paired
//! difference has a small standard error; [`compare_pass`], [`run_study`]):
//!
//! - the *fresh* judge: scenarios from an independent exact predictive (another chain,
//!   other propagation noise). It is the exact contestant's own model: it would rank
//!   the exact plan first even if the sampler were wrong, so it cannot settle the claim;
//! - the *truth* judge: continuations of the simulated pass's true state `x_n` by the
//!   model's dynamics on an independent stream. Each scenario's value is a realised
//!   utility under the true process, so the mean over passes of the paired difference is
//!   an unbiased estimate of the difference of the plans' expected utilities under the
//!   true process, whatever either forecast assumed.

use nalgebra::{SVector, Vector4};
use planner::{EvaluationSettings, Planner, PlanningScenarios, Problem, SeedAndClimb};
use rand::Rng;
use rayon::prelude::*;
use swarm_dyn::{DroneParams, PlanarDrone};
use track_core::{
    ContinuousModel, Fix, Forecast, Gaussian, KalmanFilter, LinearGaussian, Linearisation,
    NonlinearFilter, RangeBearing, psd_sqrt, simulate_observed, standard_normal,
};
use track_mcmc::{ParticleGibbs, ParticleSettings, Sampler};
use utility::{ClosestDrone, Kernel};

use crate::error::Result;
use crate::mission::stream_at;

/// The exact posterior predictive of `x_{n+1} .. x_{n+H}` from draws of the present state
/// `x_n` (the exact sampler's): each draw carried forward by the linear dynamics of
/// `dynamics` with fresh process noise, one path per draw, as an ensemble [`Forecast`]
/// (the planner samples its scenarios from its paths uniformly).
///
/// # Math
///
/// ```text
/// x^{(i)}_n ~ p(x_n | y_{1:n})                       (the sampler's draws)
/// x^{(i)}_{n+h} = T x^{(i)}_{n+h-1} + sqrt(Q) z,  z ~ N(0, I)     (paper eq. 3)
/// E[x_{n+h}] = T^h m,  Cov[x_{n+h}] = T^h P T^hᵀ + Σ_{j<h} T^j Q T^jᵀ
/// ```
///
/// with `m`, `P` the draws' mean and covariance: the ensemble's moments converge to
/// these (`tests/close_pass_planner.rs`).
///
/// Reproducible: for each draw in order, `H` standard normal vectors from `rng`.
///
/// # Errors
///
/// As [`Forecast::from_paths`] (no draws, a zero horizon, a non-finite state).
pub fn exact_predictive<R: Rng + ?Sized, const S: usize, const M: usize>(
    dynamics: &LinearGaussian<f64, S, M>,
    draws: &[SVector<f64, S>],
    present: usize,
    horizon: usize,
    rng: &mut R,
) -> Result<Forecast<f64, S>> {
    let t = dynamics.transition();
    let q = psd_sqrt(dynamics.process_cov());
    let paths: Vec<Vec<SVector<f64, S>>> = draws
        .iter()
        .map(|x0| {
            let mut x = *x0;
            (0..horizon)
                .map(|_| {
                    x = t * x + q * standard_normal::<f64, S, R>(rng);
                    x
                })
                .collect()
        })
        .collect();
    Ok(Forecast::from_paths(present, &paths)?)
}

/// A close pass and the mission planned at its present: the radar at the origin, the
/// target from `start` at `velocity` (the prior's mean), `present` fixes, then a plan
/// over `horizon` steps for drones at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosePassStudy {
    /// The radar's range noise, metres.
    pub range_std: f64,
    /// The radar's bearing noise, radians.
    pub bearing_std: f64,
    /// The prior mean of the target's position, metres.
    pub start: [f64; 2],
    /// The prior mean of the target's velocity, m/s.
    pub velocity: [f64; 2],
    /// The prior sds of each position and each velocity component.
    pub prior_sd: [f64; 2],
    /// The fixes before the present (`n`).
    pub present: usize,
    /// The planning horizon `T`.
    pub horizon: usize,
    /// The drones' start positions (at rest, 1 m sd), metres.
    pub drones: Vec<[f64; 2]>,
    /// The drones' dynamics.
    pub drone: DroneParams,
    /// The closest-drone utility's Gaussian length scale, metres.
    pub length_scale: f64,
    /// The planner's scenarios (both plans, the default planner otherwise).
    pub planning_scenarios: usize,
    /// The fresh scenarios both plans are valued on (0: no fresh judge, no second chain).
    pub fresh_scenarios: usize,
    /// The truth judge's scenarios: each a fresh continuation of the true `x_n` by the
    /// model's dynamics with independent drone noise.
    pub truth_continuations: usize,
    /// The forecast the exact-predictive plan is compared with.
    pub rival: Rival,
    /// The sampler's warm-up sweeps per chain.
    pub warmup: usize,
    /// The sampler's kept sweeps per chain (draws of `x_n`).
    pub kept: usize,
}

impl Default for ClosePassStudy {
    /// The 60 m pass of the NEES study (`docs/model/track-mcmc.md`: range sd 2 m, bearing
    /// sd 0.3 rad, from `(-100, 60)` m at 10 m/s eastwards, prior sds 20 m and 2 m/s),
    /// the present at `n = 10` (the closest approach, the target about 60 m north of the
    /// radar), three drones 110-180 m away, a 6-step plan with the closest-drone utility
    /// of length 15 m, the planner's default 1000 scenarios, 2000 fresh ones, 2000 true
    /// continuations, one chain of 100 + 1000 sweeps for each predictive, the UKF as the
    /// rival.
    fn default() -> Self {
        Self {
            range_std: 2.0,
            bearing_std: 0.3,
            start: [-100.0, 60.0],
            velocity: [10.0, 0.0],
            prior_sd: [20.0, 2.0],
            present: 10,
            horizon: 6,
            drones: vec![[0.0, -100.0], [150.0, -50.0], [-100.0, 150.0]],
            drone: DroneParams {
                interval: 1.0,
                viscosity: 1.0,
                vmax: 20.0,
                accel_psd: 0.2,
                fix_std: 2.0,
            },
            length_scale: 15.0,
            planning_scenarios: EvaluationSettings::default().scenarios,
            fresh_scenarios: 2000,
            truth_continuations: 2000,
            rival: Rival::Ukf,
            warmup: 100,
            kept: 1000,
        }
    }
}

/// The forecast the exact-predictive plan is compared with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rival {
    /// The UKF's Gaussian forecast (the study).
    Ukf,
    /// A deliberately poor forecast (a control): the UKF's, from its present belief
    /// with the east position's mean moved by `sds` of its standard deviation, then
    /// carried forward by the linear dynamics ([`KalmanFilter::forecast`]).
    UkfShifted {
        /// The shift, in sds of the UKF's east position (`x_n`'s first component);
        /// negative is westwards, behind the pass's eastward target.
        sds: f64,
    },
}

/// One judge's expected utilities of the two plans of one pass, on common scenarios.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Judged {
    /// The plan made on the exact posterior predictive: its mean utility.
    pub exact: f64,
    /// The plan made on the rival's forecast (the UKF's): its mean utility.
    pub rival: f64,
    /// The standard error of `exact - rival` over the judge's scenarios (paired).
    pub paired_std_error: f64,
}

impl Judged {
    /// `exact - rival`.
    pub fn difference(&self) -> f64 {
        self.exact - self.rival
    }

    fn of(a: &[f64], b: &[f64]) -> Self {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        Self {
            exact: crate::Spread::of(a).mean,
            rival: crate::Spread::of(b).mean,
            paired_std_error: crate::Spread::of(&d).std_error(),
        }
    }
}

/// The two plans of one pass, as the fresh and the truth judges value them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassComparison {
    /// The pass's seed.
    pub seed: u64,
    /// The fresh judge (an independent exact predictive); `None` when
    /// [`ClosePassStudy::fresh_scenarios`] is 0.
    pub fresh: Option<Judged>,
    /// The truth judge (continuations of the true `x_n`).
    pub truth: Judged,
}

/// A judge's paired summary over the passes of a study.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// The passes judged.
    pub passes: usize,
    /// The mean over passes of each plan's utility, exact-predictive plan.
    pub exact: f64,
    /// The same, the rival's plan.
    pub rival: f64,
    /// The mean over passes of `exact - rival`.
    pub mean_difference: f64,
    /// The paired standard error of `mean_difference`: the sd of the per-pass differences
    /// over `sqrt(passes)` (it contains the judge's and the samplers' Monte Carlo error
    /// as well as the passes' spread).
    pub std_error: f64,
    /// The passes with `exact > rival`.
    pub positive: usize,
}

impl Verdict {
    fn of(judged: &[Judged]) -> Self {
        let d: Vec<f64> = judged.iter().map(Judged::difference).collect();
        let spread = crate::Spread::of(&d);
        let a: Vec<f64> = judged.iter().map(|j| j.exact).collect();
        let b: Vec<f64> = judged.iter().map(|j| j.rival).collect();
        Self {
            passes: judged.len(),
            exact: crate::Spread::of(&a).mean,
            rival: crate::Spread::of(&b).mean,
            mean_difference: spread.mean,
            std_error: spread.std_error(),
            positive: d.iter().filter(|x| **x > 0.0).count(),
        }
    }
}

/// The passes of a study and their paired summaries.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyResult {
    /// One comparison per pass, in seed order.
    pub passes: Vec<PassComparison>,
}

impl StudyResult {
    /// The fresh judge's verdict (`None` without a fresh judge).
    pub fn fresh(&self) -> Option<Verdict> {
        let judged: Option<Vec<Judged>> = self.passes.iter().map(|p| p.fresh).collect();
        judged.map(|j| Verdict::of(&j))
    }

    /// The truth judge's verdict.
    pub fn truth(&self) -> Verdict {
        let judged: Vec<Judged> = self.passes.iter().map(|p| p.truth).collect();
        Verdict::of(&judged)
    }
}

/// The streams of one pass (all from its seed).
#[derive(Clone, Copy)]
enum PassStream {
    Truth = 0,
    PlanningChain = 1,
    PlanningPropagation = 2,
    FreshChain = 3,
    FreshPropagation = 4,
    Planner = 5,
    FreshScenarios = 6,
    TruthScenarios = 7,
}

fn rng(seed: u64, s: PassStream) -> rand_chacha::ChaCha8Rng {
    stream_at(seed, s as u64)
}

impl ClosePassStudy {
    /// The target's dynamics (viscous, `g = 0.05 1/s`, `q = 1 m²/s³`, `dt = 1 s`, as in
    /// the NEES study), the radar and the prior.
    ///
    /// # Errors
    ///
    /// [`crate::Error::Track`] for a bad radar or prior.
    pub fn target(
        &self,
    ) -> Result<(
        LinearGaussian<f64, 4, 2>,
        RangeBearing<f64>,
        Gaussian<f64, 4>,
    )> {
        let c = ContinuousModel::<f64, 4>::viscous(0.05, 1.0)?;
        let dynamics = LinearGaussian::position_radar(&c, 1.0, 1.0)?;
        let radar = RangeBearing::new([0.0, 0.0], self.range_std, self.bearing_std)?;
        let (sp, sv) = (self.prior_sd[0].powi(2), self.prior_sd[1].powi(2));
        let prior = Gaussian::new(
            Vector4::new(
                self.start[0],
                self.start[1],
                self.velocity[0],
                self.velocity[1],
            ),
            nalgebra::Matrix4::from_diagonal(&Vector4::new(sp, sp, sv, sv)),
        )?;
        Ok((dynamics, radar, prior))
    }

    /// `kept` draws of the present state `x_n` from one chain of the exact sampler (the
    /// default [`ParticleSettings`]) after `warmup` sweeps.
    ///
    /// # Errors
    ///
    /// The sampler's errors.
    pub fn present_draws<R: Rng + ?Sized>(
        &self,
        fixes: &[Fix<f64, 2>],
        rng: &mut R,
    ) -> Result<Vec<Vector4<f64>>> {
        let (dynamics, radar, prior) = self.target()?;
        let mut pg = ParticleGibbs::new(
            dynamics,
            radar,
            prior,
            fixes.to_vec(),
            ParticleSettings::default(),
        )?;
        for _ in 0..self.warmup {
            pg.step(rng)?;
        }
        let mut draws = Vec::with_capacity(self.kept);
        for _ in 0..self.kept {
            pg.step(rng)?;
            if let Some(x) = pg.path().last() {
                draws.push(*x);
            }
        }
        Ok(draws)
    }
}

/// One pass of `study` with `seed`: simulate the truth and the fixes `y_1..y_n`; plan
/// with the rival's forecast (the UKF's) and with the exact posterior predictive (the
/// default planner, the same planner stream); value both plans on the same fresh
/// scenarios from an independent exact predictive (the fresh judge), and on the same
/// continuations of the true `x_n` (the truth judge).
///
/// # Math
///
/// The truth judge's scenario `s` is a path `x^{(s)}_{n+1..n+H}` from
/// `x_{n+h} = T x_{n+h-1} + sqrt(Q) z` started at the simulated true `x_n` (the model's
/// dynamics, paper eq. 3, are the simulation's, so these are draws of the true
/// process's future given its present) with independent drone noise; its utility for a
/// plan `u` is a realised utility `J_s(u)`, and `E[J_s(u) | x_n] = E[J(u) | x_n]`, the
/// plan's expected utility under the truth. Both plans are fixed given the fixes, which
/// the continuation's stream does not see, so each pass's mean paired difference is
/// unbiased for the pass's difference of true expected utilities, and its mean over
/// passes for the study's.
///
/// Streams: the existing streams are those of the study before the truth judge (the
/// fresh judge's figures are unchanged); the continuations and the drone noise of the
/// truth's scenarios draw from one more.
///
/// # Errors
///
/// The errors of the simulation, the filter, the sampler and the planner.
pub fn compare_pass(study: &ClosePassStudy, seed: u64) -> Result<PassComparison> {
    let (dynamics, radar, prior) = study.target()?;
    let (n, h) = (study.present, study.horizon);
    let sim = simulate_observed(
        &&dynamics,
        &radar,
        &prior,
        n,
        &mut rng(seed, PassStream::Truth),
    )?;
    let ukf = NonlinearFilter::new(&dynamics, &radar, Linearisation::default())?;
    let out = ukf.filter(&prior, &sim.fixes)?;
    let gaussian = match study.rival {
        Rival::Ukf => ukf.forecast_after(&out, h)?,
        Rival::UkfShifted { sds } => {
            let mut present = *out.last().ok_or(track_core::Error::EmptySequence {
                what: "filter output",
            })?;
            present.mean[0] += sds * present.cov[(0, 0)].sqrt();
            KalmanFilter::new(&dynamics)
                .forecast(&present, h)?
                .at_step(out.len())
        }
    };
    let planning = exact_predictive(
        &dynamics,
        &study.present_draws(&sim.fixes, &mut rng(seed, PassStream::PlanningChain))?,
        n,
        h,
        &mut rng(seed, PassStream::PlanningPropagation),
    )?;
    let fresh = if study.fresh_scenarios > 0 {
        Some(exact_predictive(
            &dynamics,
            &study.present_draws(&sim.fixes, &mut rng(seed, PassStream::FreshChain))?,
            n,
            h,
            &mut rng(seed, PassStream::FreshPropagation),
        )?)
    } else {
        None
    };
    let true_present = sim.states.last().copied().unwrap_or(sim.initial);
    // The truth's future given its present: the model's chain from the point mass at the
    // true `x_n`, one fresh continuation per scenario.
    let truth = KalmanFilter::new(&dynamics)
        .forecast(
            &Gaussian {
                mean: true_present,
                cov: nalgebra::Matrix4::zeros(),
            },
            h,
        )?
        .at_step(n);

    let model = PlanarDrone::new(study.drone)?;
    let models = vec![model];
    let starts: Vec<Gaussian<f64, 4>> = study
        .drones
        .iter()
        .map(|p| {
            Gaussian::new(
                Vector4::new(p[0], p[1], 0.0, 0.0),
                nalgebra::Matrix4::identity(),
            )
        })
        .collect::<track_core::Result<_>>()?;
    let utility = ClosestDrone::new(Kernel::gaussian(study.length_scale)?);
    let evaluation = EvaluationSettings {
        scenarios: study.planning_scenarios,
        ..EvaluationSettings::default()
    };
    let planner = SeedAndClimb::default();
    let plan_with = |forecast: &Forecast<f64, 4>| -> Result<planner::Plan<2>> {
        let problem =
            Problem::new(&models, &starts, forecast, h, &utility)?.with_evaluation(evaluation)?;
        Ok(planner.plan(&problem, &mut rng(seed, PassStream::Planner))?)
    };
    let exact_plan = plan_with(&planning)?;
    let ukf_plan = plan_with(&gaussian)?;

    // Both plans on common scenarios of `judge`'s forecast.
    let judge = |forecast: &Forecast<f64, 4>, scenarios: usize, stream| -> Result<Judged> {
        let valuation = Problem::new(&models, &starts, forecast, h, &utility)?.with_evaluation(
            EvaluationSettings {
                scenarios,
                ..evaluation
            },
        )?;
        let drawn = PlanningScenarios::draw(&valuation, &mut rng(seed, stream))?;
        let a = planner::scenario_values(&valuation, &drawn, exact_plan.all_commands())?;
        let b = planner::scenario_values(&valuation, &drawn, ukf_plan.all_commands())?;
        Ok(Judged::of(&a, &b))
    };
    let fresh = fresh
        .map(|f| judge(&f, study.fresh_scenarios, PassStream::FreshScenarios))
        .transpose()?;
    let truth = judge(
        &truth,
        study.truth_continuations,
        PassStream::TruthScenarios,
    )?;
    Ok(PassComparison { seed, fresh, truth })
}

/// [`compare_pass`] for the seeds `seed .. seed + passes`, in parallel on the ambient rayon
/// pool (each pass draws only from its own seed's streams, so the result does not depend
/// on the number of threads).
///
/// # Errors
///
/// The first failing pass's error, in seed order.
pub fn run_study(study: &ClosePassStudy, passes: usize, seed: u64) -> Result<StudyResult> {
    let passes = (0..passes as u64)
        .into_par_iter()
        .map(|i| compare_pass(study, seed + i))
        .collect::<Result<Vec<_>>>()?;
    Ok(StudyResult { passes })
}

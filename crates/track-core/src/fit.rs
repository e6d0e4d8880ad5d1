//! Maximum-likelihood fit of the viscous target model's `g`, `q` and radar `σ` from fixes.

use std::cell::RefCell;

use argmin::core::{CostFunction, Executor, Gradient, State, TerminationReason};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::BFGS;
use nalgebra::{Matrix3, SMatrix, SVector};

use crate::filter::{CovarianceUpdate, FilterOutput, filter_steps};
use crate::{
    ContinuousModel, ControlInputs, Error, Fix, Gaussian, IntervalModels, IrregularModel,
    LinearGaussian, Result,
};

/// The three parameters of the viscous position radar model: `dx/dt = A x + B(t)` with
/// `A = [[0, I], [0, -g I]]`, `Σ_B = diag(0, q I)`, and `y_k = [I 0] x_k + M_k`,
/// `M_k ~ N(0, σ² I)` (paper eq. 1-6, section II.B).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViscousParameters {
    /// The viscosity `g`, 1/s (> 0).
    pub viscosity: f64,
    /// The white-acceleration density `q`, m²/s³ (> 0).
    pub accel_psd: f64,
    /// The radar's standard deviation per position component `σ`, metres (> 0).
    pub meas_std: f64,
}

impl ViscousParameters {
    /// The parameters in the order `[g, q, σ]`.
    pub fn to_array(&self) -> [f64; 3] {
        [self.viscosity, self.accel_psd, self.meas_std]
    }

    /// The parameters from `[g, q, σ]`.
    pub fn from_array(a: [f64; 3]) -> Self {
        Self {
            viscosity: a[0],
            accel_psd: a[1],
            meas_std: a[2],
        }
    }

    /// The unconstrained coordinates `[ln g, ln q, ln σ]` the optimiser works on.
    pub fn to_log(&self) -> [f64; 3] {
        self.to_array().map(f64::ln)
    }

    /// The parameters from `[ln g, ln q, ln σ]`.
    pub fn from_log(u: [f64; 3]) -> Self {
        Self::from_array(u.map(f64::exp))
    }

    fn validate(&self, what: &'static str) -> Result<()> {
        for (name, v) in [
            ("viscosity", self.viscosity),
            ("accel_psd", self.accel_psd),
            ("meas_std", self.meas_std),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: if what == "start" {
                        "the fit's starting value must be finite and > 0"
                    } else {
                        "must be finite and > 0"
                    },
                });
            }
        }
        Ok(())
    }
}

/// When the fixes were taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FixTimes<'a> {
    /// Every `dt` seconds, the prior one interval before the first fix (a `k,y1,y2` log).
    Regular {
        /// The radar interval, seconds.
        dt: f64,
    },
    /// At the given times (seconds, strictly increasing, irregular allowed), the prior at
    /// `t0` (a `t,y1,y2` log): each interval is discretised exactly.
    Timestamped {
        /// The time of the prior `x_0`, seconds.
        t0: f64,
        /// The time of each fix, seconds.
        times: &'a [f64],
    },
}

/// The settings of [`MaximumLikelihood::fit`].
///
/// The objective the optimiser minimises is `-ln L / m`, with `m` the number of observed
/// components, so that its gradient is O(1) whatever the length of the log and the
/// tolerances below mean the same for 50 fixes as for 5000.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitSettings {
    /// The most BFGS iterations.
    pub max_iterations: u64,
    /// BFGS stops when the norm of the gradient of `-ln L / m` (log coordinates) is below
    /// this.
    pub gradient_tolerance: f64,
    /// The fit counts as converged only if, at the end, the norm of that gradient
    /// (recomputed) is at most this: a stop on a stalled cost is not convergence.
    pub accept_gradient: f64,
    /// The step of the central differences of the gradient, in log coordinates.
    ///
    /// Central differences err by `h² |f'''| / 6` (truncation) plus `ε_f / h`
    /// (rounding of the filter's log-likelihood, `ε_f` about `1e-13 |ln L|`); in log
    /// coordinates `f'''` is of the order of `m`, so with `|ln L| ~ 5 m` the total error
    /// of the scaled gradient is below `1e-8` for `h = 1e-4`, far below the tolerances.
    pub gradient_step: f64,
    /// The step of the central second differences of the observed information, in log
    /// coordinates.
    ///
    /// Second differences err by `h² |f''''| / 12` relative to `f'' ~ m` (about `1e-5`
    /// relative for `h = 1e-2`) plus `4 ε_f / h²` (about `2e-7 m` absolute): both far
    /// below the Monte Carlo error of any interval check. `eps^(1/3)`, the usual step of
    /// a nested gradient, would make the rounding term `1e5` times larger.
    pub hessian_step: f64,
}

impl Default for FitSettings {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            gradient_tolerance: 1e-7,
            accept_gradient: 1e-4,
            gradient_step: 1e-4,
            hessian_step: 1e-2,
        }
    }
}

/// A parameter's estimate and its standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The maximum-likelihood estimate.
    pub estimate: f64,
    /// Its standard error, `sqrt` of the diagonal of the inverse observed information
    /// (delta method from the log coordinates: `se(θ) = θ se(ln θ)`).
    pub std_error: f64,
    /// The standard error of `ln θ` (the inverse observed information in log coordinates).
    pub log_std_error: f64,
}

impl Estimate {
    /// The Wald interval `θ ± z se(θ)` (for `z = 1.96`, 95%).
    pub fn wald_interval(&self, z: f64) -> (f64, f64) {
        (
            self.estimate - z * self.std_error,
            self.estimate + z * self.std_error,
        )
    }

    /// The one-sided upper confidence bound `θ + z se(θ)` (for `z = 1.645`, 95%): the
    /// interval for a parameter at its boundary ([`FitReport::viscosity_at_boundary`]).
    pub fn upper_bound(&self, z: f64) -> f64 {
        self.estimate + z * self.std_error
    }

    /// The Wald interval on the log scale, mapped back: `θ exp(± z se(ln θ))` (always
    /// positive).
    pub fn log_wald_interval(&self, z: f64) -> (f64, f64) {
        (
            self.estimate * (-z * self.log_std_error).exp(),
            self.estimate * (z * self.log_std_error).exp(),
        )
    }
}

/// The result of [`MaximumLikelihood::fit`]: a converged fit with its observed information.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// The viscosity `g`, 1/s.
    pub viscosity: Estimate,
    /// The acceleration density `q`, m²/s³.
    pub accel_psd: Estimate,
    /// The radar's standard deviation `σ`, metres.
    pub meas_std: Estimate,
    /// The exact log-likelihood `ln p(y_{1:n})` at the estimate.
    pub log_likelihood: f64,
    /// The BFGS iterations done.
    pub iterations: u64,
    /// The norm of the gradient of `-ln L / m` (log coordinates) at the estimate.
    pub gradient_norm: f64,
    /// The observed information `-∇² ln L` in log coordinates `[ln g, ln q, ln σ]`.
    pub log_information: Matrix3<f64>,
    /// Its inverse, the asymptotic covariance of `[ln ĝ, ln q̂, ln σ̂]`.
    ///
    /// With [`FitReport::viscosity_natural_scale`] (at the boundary, where `ln g` is not
    /// defined, and next to it) both are in the coordinates `[g, ln q, ln σ]`.
    pub log_covariance: Matrix3<f64>,
    /// Whether the estimate is at the boundary `g = 0` (uniform motion, paper eq. 2):
    /// the log-likelihood has no interior maximum and decreases into `g > 0`.
    ///
    /// Then `viscosity.estimate = 0`, `viscosity.log_std_error = inf`, and
    /// `viscosity.std_error` is `sqrt((I⁻¹)_gg)` of the observed information in
    /// `[g, ln q, ln σ]` at `(0, q̂, σ̂)` (one-sided differences in `g`): the scale of the
    /// boundary distribution of `ĝ`, which for a true `g = 0` is 0 with probability
    /// one half and `|N(0, se²)|` otherwise (Self and Liang 1987), so that a one-sided
    /// upper bound `z_{1-α} se` ([`Estimate::upper_bound`]) covers `g` with probability
    /// `1 - α` asymptotically; the symmetric Wald interval does not apply. The standard
    /// errors of `q` and `σ` are from the same `3 x 3` inverse (the uncertainty about
    /// `g` included). `gradient_norm` is that of the boundary fit in `[ln q, ln σ]`, or
    /// the one-sided score in `g` if larger.
    ///
    /// S. G. Self and K.-Y. Liang, "Asymptotic properties of maximum likelihood
    /// estimators and likelihood ratio tests under nonstandard conditions", JASA 82(398),
    /// 1987.
    pub viscosity_at_boundary: bool,
    /// Whether [`FitReport::log_information`] and [`FitReport::log_covariance`] are in
    /// `[g, ln q, ln σ]` and `viscosity.std_error` is from them directly: at the
    /// boundary, and for an interior `ĝ` so close to it that `ln g` is not identified
    /// (`se(ln g) >` [`MAX_LOG_STD_ERROR`]) while `g` is (then
    /// `viscosity.log_std_error = se(g) / ĝ`, and the Wald interval, cut at 0, is the
    /// interval to use: the log-scale one is not).
    pub viscosity_natural_scale: bool,
    /// At the boundary, the standardised one-sided score
    /// `z = ∂ ln L/∂g |_{g=0} / sqrt(I_gg)`, at most [`BOUNDARY_SCORE`] (a negative `z`:
    /// `ln L` decreases into `g > 0`; a positive one: an interior maximum about
    /// `z se(g)` from 0, higher by about `z² / 2`); 0 for an interior fit.
    pub boundary_score: f64,
    /// Whether the intensity is at its boundary `q = 0` (no acceleration noise: the
    /// log-likelihood has no interior maximum in `q` and decreases into `q > 0`), found
    /// when neither the interior fit nor the boundary `g = 0` with `q > 0` is one.
    ///
    /// Reported as the boundary `g = 0` is: `accel_psd.estimate = 0`,
    /// `accel_psd.log_std_error = inf`, and `accel_psd.std_error` is `sqrt((I⁻¹)_qq)` of
    /// the observed information with `q` itself as the coordinate (one-sided differences
    /// in `q` at 0), the scale of the boundary distribution of `q̂` (0 with probability
    /// one half for a true `q = 0`, Self and Liang 1987): use the one-sided upper bound
    /// ([`Estimate::upper_bound`]). [`FitReport::log_information`] and
    /// [`FitReport::log_covariance`] then have `q` (not `ln q`) as their second
    /// coordinate. `g` is fitted with it: interior (`ln g`), or at its own boundary
    /// `g = 0` too ([`FitReport::viscosity_at_boundary`], coordinate `g`).
    pub accel_psd_at_boundary: bool,
    /// At the boundary `q = 0`, the standardised one-sided score
    /// `∂ ln L/∂q |_{q=0} / sqrt(I_qq)`, at most [`BOUNDARY_SCORE`]; 0 otherwise.
    pub accel_psd_boundary_score: f64,
}

impl FitReport {
    /// The estimates as parameters.
    pub fn parameters(&self) -> ViscousParameters {
        ViscousParameters {
            viscosity: self.viscosity.estimate,
            accel_psd: self.accel_psd.estimate,
            meas_std: self.meas_std.estimate,
        }
    }

    /// The estimates in the order `[g, q, σ]`.
    pub fn estimates(&self) -> [Estimate; 3] {
        [self.viscosity, self.accel_psd, self.meas_std]
    }
}

/// The exact log-likelihood of the viscous position-radar model over a log of fixes, and
/// its maximisation.
///
/// # Math
///
/// ```text
/// θ = (g, q, σ),  u = (ln g, ln q, ln σ)
/// ln L(θ) = Σ_k ln N(y_k; C m_{k|k-1}, C P_{k|k-1} Cᵀ + σ² I)   (the Kalman filter's, eq. 7,
///           over the observed components only; T and Q exact per interval, eq. 3-5)
/// û = argmax ln L      (BFGS, More-Thuente line search, central-difference gradient)
/// I_u = -∇²_u ln L(û)  (central second differences)
/// se(ln θ_i) = sqrt((I_u⁻¹)_ii),   se(θ_i) = θ̂_i se(ln θ_i)   (delta method)
/// ```
///
/// The prior of `x_0` is fixed (not fitted).
///
/// # References
///
/// Harvey, A. C. (1989), *Forecasting, Structural Time Series Models and the Kalman
/// Filter*, ch. 3.4 (prediction-error decomposition, ML and the information matrix);
/// Nocedal, J. and Wright, S. J. (2006), *Numerical Optimization*, ch. 6 (BFGS) and
/// ch. 8 (finite differences); Moré, J. J. and Thuente, D. J. (1994), ACM TOMS 20(3).
///
/// # Example
///
/// ```
/// use rand::SeedableRng;
/// use rand_chacha::ChaCha8Rng;
/// use nalgebra::{Matrix4, Vector4};
/// use track_core::{ContinuousModel, FitSettings, FixTimes, Gaussian, LinearGaussian,
///                  MaximumLikelihood, ViscousParameters, simulate};
///
/// # fn main() -> Result<(), track_core::Error> {
/// let truth = ViscousParameters { viscosity: 0.5, accel_psd: 2.0, meas_std: 3.0 };
/// let model = LinearGaussian::<f64, 4, 2>::position_radar(
///     &ContinuousModel::viscous(truth.viscosity, truth.accel_psd)?, 1.0, truth.meas_std)?;
/// let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 10.0)?;
/// let sim = simulate(&&model, &prior, 400, &mut ChaCha8Rng::seed_from_u64(3))?;
///
/// let problem = MaximumLikelihood::<4, 2>::new(&sim.fixes, &prior, FixTimes::Regular { dt: 1.0 })?;
/// let start = ViscousParameters { viscosity: 0.2, accel_psd: 1.0, meas_std: 1.0 };
/// let fit = problem.fit(&start, &FitSettings::default())?;
/// let (lo, hi) = fit.meas_std.wald_interval(1.96);
/// assert!(lo < 3.0 && 3.0 < hi);
/// # Ok(())
/// # }
/// ```
#[derive(Debug)]
pub struct MaximumLikelihood<'a, const S: usize, const M: usize> {
    fixes: &'a [Fix<f64, M>],
    prior: &'a Gaussian<f64, S>,
    times: FixTimes<'a>,
    observed: usize,
    accelerations: Option<&'a [SVector<f64, M>]>,
    buffer: RefCell<FilterOutput<f64, S>>,
    /// The per-interval models of a timestamped log, kept across evaluations (its index
    /// is built at the first, its models refreshed at each).
    steps: RefCell<Option<IntervalModels<f64, S, M>>>,
}

/// The fewest observed components per fitted parameter: with fewer the curvature of the
/// log-likelihood is too poorly determined for the standard errors to mean anything.
pub const MIN_OBSERVED_PER_PARAMETER: usize = 3;

/// How far the optimiser may go in log coordinates (`e^40` is 2e17): a log-likelihood that
/// still grows there has no interior maximum (a parameter drifts to 0 or infinity).
const MAX_LOG_PARAMETER: f64 = 40.0;

/// The largest standardised one-sided score `z` at `g = 0` for which the fit reports the
/// boundary ([`FitReport::viscosity_at_boundary`]): an interior maximum, if any, is then
/// within `0.05` standard errors of `g = 0` and higher by at most `z² / 2 ≈ 1.3e-3` in
/// `ln L`, far below any difference the data can tell (a likelihood-ratio test rejects
/// at `ΔlnL ≈ 1.35`).
pub const BOUNDARY_SCORE: f64 = 0.05;

/// The largest standard error of `ln θ` the fit reports: beyond it the 95% interval spans
/// more than a factor `e^(2 x 1.96 x 2.5) ≈ 2e4` and the parameter is not identified by
/// the log (a flat ridge towards 0 or infinity).
pub const MAX_LOG_STD_ERROR: f64 = 2.5;

impl<'a, const S: usize, const M: usize> MaximumLikelihood<'a, S, M> {
    /// The problem for `fixes` from the prior of `x_0`, taken at `times`.
    ///
    /// # Errors
    ///
    /// [`Error::TooFewFixes`] when fewer than `3 x 3 = 9` components are observed
    /// ([`MIN_OBSERVED_PER_PARAMETER`] per parameter); [`Error::NonFinite`] for a
    /// non-finite observed component (`index` the 0-based fix), a non-finite time or
    /// interval; [`Error::DimensionMismatch`] for a number of times that is not the
    /// number of fixes or `S != 2 M`; [`Error::InvalidParameter`] for `dt <= 0` or times
    /// that do not increase strictly after `t0`; the errors of [`Gaussian::validate`] for
    /// the prior.
    pub fn new(
        fixes: &'a [Fix<f64, M>],
        prior: &'a Gaussian<f64, S>,
        times: FixTimes<'a>,
    ) -> Result<Self> {
        crate::position_observation::<f64, S, M>()?;
        prior.validate()?;
        for (k, fix) in fixes.iter().enumerate() {
            if (0..M).any(|i| fix.get(i).is_some_and(|v| !v.is_finite())) {
                return Err(Error::NonFinite {
                    what: "fix",
                    index: k,
                });
            }
        }
        match times {
            FixTimes::Regular { dt } => {
                if !dt.is_finite() || dt <= 0.0 {
                    return Err(Error::InvalidParameter {
                        name: "interval dt",
                        value: dt,
                        reason: "must be finite and > 0 seconds",
                    });
                }
            }
            FixTimes::Timestamped { t0, times } => {
                if times.len() != fixes.len() {
                    return Err(Error::DimensionMismatch {
                        what: "fix times",
                        expected: fixes.len(),
                        found: times.len(),
                    });
                }
                if !t0.is_finite() {
                    return Err(Error::NonFinite {
                        what: "prior time t0",
                        index: 0,
                    });
                }
                let mut prev = t0;
                for (k, &t) in times.iter().enumerate() {
                    if !t.is_finite() {
                        return Err(Error::NonFinite {
                            what: "fix time",
                            index: k,
                        });
                    }
                    if t - prev <= 0.0 {
                        return Err(Error::InvalidParameter {
                            name: "fix time",
                            value: t,
                            reason: "times must increase strictly (and follow the prior's time)",
                        });
                    }
                    prev = t;
                }
            }
        }
        let observed: usize = fixes.iter().map(Fix::observed_count).sum();
        let needed = 3 * MIN_OBSERVED_PER_PARAMETER;
        if observed < needed {
            return Err(Error::TooFewFixes { observed, needed });
        }
        Ok(Self {
            fixes,
            prior,
            times,
            observed,
            accelerations: None,
            buffer: RefCell::new(FilterOutput::with_capacity(fixes.len())),
            steps: RefCell::new(None),
        })
    }

    /// The problem with known acceleration commands: `commands[k-1] = u_k` (m/s², one
    /// component per position axis) is held over the interval into fix `k` and drives
    /// the velocities, `dx/dt = A x + [0; I] u(t) + B(t)`.
    ///
    /// # Math
    ///
    /// The exact discretisation over each interval `D_k` (paper eq. 8, zero-order hold):
    ///
    /// ```text
    /// x_k = T(D_k) x_{k-1} + b_k + φ_k,   b_k = Φ(D_k) [0; I] u_k,   Φ(D) = ∫_0^D exp(A s) ds
    /// ```
    ///
    /// ([`ContinuousModel::input_integral`]); `b_k` depends on `g`, so it is recomputed
    /// with every evaluation of the log-likelihood. The inputs shift the predicted means
    /// (`m⁻_k = T m_{k-1} + b_k`), the covariances are those without them.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for a number of commands that is not the number of
    /// fixes; [`Error::AtStep`] with the step `k` around [`Error::NonFinite`] (the
    /// component) for a non-finite command.
    pub fn with_accelerations(mut self, commands: &'a [SVector<f64, M>]) -> Result<Self> {
        if commands.len() != self.fixes.len() {
            return Err(Error::DimensionMismatch {
                what: "acceleration commands (one per fix)",
                expected: self.fixes.len(),
                found: commands.len(),
            });
        }
        for (i, u) in commands.iter().enumerate() {
            if let Some(index) = u.iter().position(|v| !v.is_finite()) {
                return Err(Error::AtStep {
                    step: i + 1,
                    source: Box::new(Error::NonFinite {
                        what: "acceleration command",
                        index,
                    }),
                });
            }
        }
        self.accelerations = Some(commands);
        Ok(self)
    }

    /// The acceleration commands given to [`MaximumLikelihood::with_accelerations`].
    pub fn accelerations(&self) -> Option<&'a [SVector<f64, M>]> {
        self.accelerations
    }

    /// The number of observed components `m` (each fix counts its observed coordinates).
    pub fn observed_components(&self) -> usize {
        self.observed
    }

    /// The exact log-likelihood `ln p(y_{1:n} | θ)`: the Kalman filter's (eq. 7), with the
    /// model discretised exactly over each interval (eq. 3-5).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a parameter that is not finite and > 0; the
    /// filter's errors (a numerical failure at extreme parameters).
    pub fn log_likelihood(&self, theta: &ViscousParameters) -> Result<f64> {
        theta.validate("parameter")?;
        self.evaluate(theta)
    }

    /// The log-likelihood for `g >= 0` (the boundary `g = 0` included).
    fn evaluate(&self, theta: &ViscousParameters) -> Result<f64> {
        let continuous = ContinuousModel::<f64, S>::viscous(theta.viscosity, theta.accel_psd)?;
        let mut out = self.buffer.borrow_mut();
        match self.times {
            FixTimes::Regular { dt } => {
                let model =
                    LinearGaussian::<f64, S, M>::position_radar(&continuous, dt, theta.meas_std)?;
                match self.accelerations {
                    None => filter_steps(
                        &&model,
                        CovarianceUpdate::Joseph,
                        self.prior,
                        self.fixes,
                        &mut out,
                    )?,
                    Some(commands) => {
                        let f = continuous.input_integral(dt)? * velocity_input::<S, M>();
                        let inputs =
                            ControlInputs::from_effects(commands.iter().map(|u| f * u).collect())?;
                        filter_steps(
                            &inputs.over(&model),
                            CovarianceUpdate::Joseph,
                            self.prior,
                            self.fixes,
                            &mut out,
                        )?;
                    }
                }
            }
            FixTimes::Timestamped { t0, times } => {
                let first = times.first().map_or(1.0, |t| t - t0);
                let c = crate::position_observation::<f64, S, M>()?;
                let r = SMatrix::<f64, M, M>::identity() * (theta.meas_std * theta.meas_std);
                let irregular = IrregularModel::new(continuous, first, c, r)?;
                // One discretisation per distinct interval, the same models as
                // `models_for_times` (bit for bit: see `IntervalModels`).
                let mut steps = self.steps.borrow_mut();
                let models = match steps.as_mut() {
                    Some(m) => {
                        m.refresh(&irregular)?;
                        m
                    }
                    None => steps.insert(irregular.interval_models(t0, times)?),
                };
                let models = &*models;
                match self.accelerations {
                    None => filter_steps(
                        &models,
                        CovarianceUpdate::Joseph,
                        self.prior,
                        self.fixes,
                        &mut out,
                    )?,
                    Some(commands) => {
                        let inputs = irregular.inputs_for_times(
                            t0,
                            times,
                            &velocity_input::<S, M>(),
                            commands,
                        )?;
                        filter_steps(
                            &inputs.over(models),
                            CovarianceUpdate::Joseph,
                            self.prior,
                            self.fixes,
                            &mut out,
                        )?;
                    }
                }
            }
        }
        Ok(out.log_likelihood)
    }

    /// [`MaximumLikelihood::log_likelihood`] at log coordinates `u = [ln g, ln q, ln σ]`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `|u_i| > 40` (beyond any physical scale); as
    /// [`MaximumLikelihood::log_likelihood`].
    pub fn log_likelihood_at_log(&self, u: &[f64; 3]) -> Result<f64> {
        for (name, &v) in ["ln viscosity", "ln accel_psd", "ln meas_std"]
            .iter()
            .zip(u)
        {
            if !v.is_finite() || v.abs() > MAX_LOG_PARAMETER {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: "the log-likelihood has no maximum at a finite, positive value \
                             (the parameter drifts to 0 or infinity)",
                });
            }
        }
        self.log_likelihood(&ViscousParameters::from_log(*u))
    }

    /// The observed information `-∇² ln L` in log coordinates at `u`, by central second
    /// differences with step `h` (19 evaluations of the log-likelihood).
    ///
    /// # Math
    ///
    /// ```text
    /// H_ii = (f(u + h e_i) - 2 f(u) + f(u - h e_i)) / h²
    /// H_ij = (f(u + h e_i + h e_j) - f(u + h e_i - h e_j)
    ///         - f(u - h e_i + h e_j) + f(u - h e_i - h e_j)) / (4 h²)
    /// ```
    ///
    /// # Errors
    ///
    /// As [`MaximumLikelihood::log_likelihood_at_log`].
    pub fn log_information(&self, u: &[f64; 3], h: f64) -> Result<Matrix3<f64>> {
        let f = |d: [f64; 3]| {
            let x = [u[0] + d[0], u[1] + d[1], u[2] + d[2]];
            self.log_likelihood_at_log(&x)
        };
        let unit = |i: usize, s: f64| {
            let mut d = [0.0; 3];
            d[i] = s;
            d
        };
        let f0 = f([0.0; 3])?;
        let mut info = Matrix3::zeros();
        for i in 0..3 {
            let fp = f(unit(i, h))?;
            let fm = f(unit(i, -h))?;
            info[(i, i)] = -(fp - 2.0 * f0 + fm) / (h * h);
            for j in 0..i {
                let mut pp = unit(i, h);
                pp[j] = h;
                let mut pm = unit(i, h);
                pm[j] = -h;
                let mut mp = unit(i, -h);
                mp[j] = h;
                let mut mm = unit(i, -h);
                mm[j] = -h;
                let hij = (f(pp)? - f(pm)? - f(mp)? + f(mm)?) / (4.0 * h * h);
                info[(i, j)] = -hij;
                info[(j, i)] = -hij;
            }
        }
        Ok(info)
    }

    /// The maximum-likelihood estimate from `start`, with standard errors from the
    /// observed information.
    ///
    /// BFGS (argmin) on `-ln L / m` in log coordinates, the gradient by central
    /// differences ([`FitSettings::gradient_step`]); the first inverse-Hessian guess is
    /// `I / max(1, |∇|)`, so that the first trial step moves each parameter by at most a
    /// factor `e`. Then the observed information by central second differences
    /// ([`FitSettings::hessian_step`]) and its Cholesky factor.
    ///
    /// When that interior fit fails (it does not converge, or its information is flat
    /// in `ln g`), the fit at the boundary `g = 0` is tried: BFGS over `[ln q, ln σ]`
    /// of uniform motion, the one-sided score and information in `g`. It is reported
    /// ([`FitReport::viscosity_at_boundary`]) when the standardised score is at most
    /// [`BOUNDARY_SCORE`] and its log-likelihood is not below the failed fit's; an
    /// interior `ĝ` next to the boundary whose `g` (not `ln g`) is identified is
    /// reported with the standard error of `g` ([`FitReport::viscosity_natural_scale`]);
    /// otherwise the interior failure stands. A fit that succeeds in the interior is
    /// never changed by this.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a starting value that is not finite and > 0 or bad
    /// settings; [`Error::NotConverged`] with the last state when the optimiser stops on
    /// its iteration budget, its line search fails, a parameter drifts to 0 or infinity,
    /// or the final gradient exceeds [`FitSettings::accept_gradient`];
    /// [`Error::InformationNotPositiveDefinite`] when the observed information at the end
    /// is not positive definite, or so flat that some `se(ln θ)` exceeds
    /// [`MAX_LOG_STD_ERROR`] (a saddle or a ridge: no standard errors), and neither the
    /// boundary nor the natural scale of `g` rescues it.
    pub fn fit(&self, start: &ViscousParameters, settings: &FitSettings) -> Result<FitReport> {
        start.validate("start")?;
        for (name, v) in [
            ("gradient_tolerance", settings.gradient_tolerance),
            ("accept_gradient", settings.accept_gradient),
            ("gradient_step", settings.gradient_step),
            ("hessian_step", settings.hessian_step),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: "fit settings must be finite and > 0",
                });
            }
        }
        match self.fit_interior(start, settings) {
            Ok(report) => Ok(report),
            Err(
                e @ (Error::NotConverged { .. } | Error::InformationNotPositiveDefinite { .. }),
            ) => match self.fit_at_boundary(start, &e, settings) {
                Some(Ok(report)) => Ok(report),
                // Not at g = 0 with q > 0 either: the boundary q = 0 (issue 14), which
                // only turns a failure into a fit; otherwise today's error stands.
                other => match self.fit_at_intensity_boundary(start, &e, settings) {
                    Some(report) => Ok(report),
                    None => other.unwrap_or(Err(e)),
                },
            },
            Err(e) => Err(e),
        }
    }

    /// The interior fit in log coordinates (the paper's case, `g > 0`).
    fn fit_interior(&self, start: &ViscousParameters, settings: &FitSettings) -> Result<FitReport> {
        let (u, iterations, gradient_norm) =
            self.minimise(start.to_log().to_vec(), INTERIOR, settings)?;
        let u = [u[0], u[1], u[2]];
        let log_likelihood = self.log_likelihood_at_log(&u)?;
        let log_information = self.log_information(&u, settings.hessian_step)?;
        let theta = ViscousParameters::from_log(u).to_array();
        let singular = || Error::InformationNotPositiveDefinite {
            estimate: theta,
            min_eigenvalue: log_information.symmetric_eigenvalues().min(),
        };
        // The information is symmetric by construction; at a strict maximum it is
        // positive definite, and Cholesky fails exactly when it is not.
        let cholesky = log_information.cholesky().ok_or_else(singular)?;
        let log_covariance = cholesky.inverse();
        // A direction so flat that the 95% interval of a parameter spans a factor of more
        // than 2e4 is a ridge towards 0 or infinity (uniform motion fitted with g -> 0):
        // no meaningful standard error.
        // (A NaN standard error counts as flat too.)
        let identified = |i: usize| log_covariance[(i, i)].sqrt() <= MAX_LOG_STD_ERROR;
        if !(0..3).all(identified) {
            return Err(singular());
        }
        let estimate = |i: usize| {
            let log_se = log_covariance[(i, i)].sqrt();
            Estimate {
                estimate: theta[i],
                std_error: theta[i] * log_se,
                log_std_error: log_se,
            }
        };
        Ok(FitReport {
            viscosity: estimate(0),
            accel_psd: estimate(1),
            meas_std: estimate(2),
            log_likelihood,
            iterations,
            gradient_norm,
            log_information,
            log_covariance,
            viscosity_at_boundary: false,
            viscosity_natural_scale: false,
            boundary_score: 0.0,
            accel_psd_at_boundary: false,
            accel_psd_boundary_score: 0.0,
        })
    }

    /// BFGS on `-ln L / m` from `u0`: in `[ln g, ln q, ln σ]`, or at the boundary `g = 0`
    /// in `[ln q, ln σ]`. Returns the point, the iterations and the final gradient norm.
    fn minimise(
        &self,
        u0: Vec<f64>,
        zero: [bool; 3],
        settings: &FitSettings,
    ) -> Result<(Vec<f64>, u64, f64)> {
        let dim = u0.len();
        let full = |u: &[f64]| full_coordinates(u, zero);
        // The best point evaluated so far, for the last state of a run that errs.
        let best = std::cell::Cell::new((full(&u0), f64::INFINITY, 0u64));
        let objective = Objective {
            problem: self,
            scale: 1.0 / self.observed as f64,
            step: settings.gradient_step,
            best: &best,
            zero,
        };
        let g0 = objective.gradient_at(&u0)?;
        let g0_norm = norm(&g0);
        let h0 = 1.0 / g0_norm.max(1.0);
        let inv_hessian: Vec<Vec<f64>> = (0..dim)
            .map(|i| (0..dim).map(|j| if i == j { h0 } else { 0.0 }).collect())
            .collect();
        let not_converged = |reason: String, iterations: u64, last: [f64; 3]| {
            let theta = ViscousParameters::from_log(last);
            Error::NotConverged {
                reason,
                iterations,
                last: theta.to_array(),
                log_likelihood: self.evaluate(&theta).unwrap_or(f64::NAN),
            }
        };
        let solver = BFGS::new(MoreThuenteLineSearch::new())
            .with_tolerance_grad(settings.gradient_tolerance)
            .and_then(|s| s.with_tolerance_cost(0.0))
            .map_err(|_| Error::InvalidParameter {
                name: "gradient_tolerance",
                value: settings.gradient_tolerance,
                reason: "rejected by the optimiser",
            })?;
        let run = Executor::new(objective.clone(), solver)
            .configure(|state| {
                state
                    .param(u0.clone())
                    .gradient(g0)
                    .inv_hessian(inv_hessian)
                    .max_iters(settings.max_iterations)
            })
            .run();
        let result = match run {
            Ok(r) => r,
            Err(e) => {
                let (u_best, _, evaluations) = best.get();
                return Err(not_converged(
                    format!(
                        "the optimiser stopped with an error after {evaluations} \
                         log-likelihood evaluations: {e}; last state: the best point evaluated"
                    ),
                    0,
                    u_best,
                ));
            }
        };
        let state = result.state();
        let iterations = state.get_iter();
        let u: Vec<f64> = state
            .get_best_param()
            .or(state.get_param())
            .cloned()
            .unwrap_or(u0);
        if let Some(reason) = state.get_termination_reason()
            && *reason != TerminationReason::SolverConverged
        {
            return Err(not_converged(
                reason.text().to_owned(),
                iterations,
                full(&u),
            ));
        }
        let gradient = objective.gradient_at(&u)?;
        let gradient_norm = norm(&gradient);
        if gradient_norm > settings.accept_gradient {
            return Err(not_converged(
                format!(
                    "the optimiser stopped with a gradient norm {gradient_norm:e} above {:e}",
                    settings.accept_gradient
                ),
                iterations,
                full(&u),
            ));
        }
        Ok((u, iterations, gradient_norm))
    }

    /// [`MaximumLikelihood::log_likelihood`] at the boundary `g = 0` (uniform motion,
    /// paper eq. 2) at `v = [ln q, ln σ]`.
    ///
    /// # Errors
    ///
    /// As [`MaximumLikelihood::log_likelihood_at_log`].
    pub fn log_likelihood_at_boundary(&self, v: &[f64; 2]) -> Result<f64> {
        for (name, &x) in ["ln accel_psd", "ln meas_std"].iter().zip(v) {
            if !x.is_finite() || x.abs() > MAX_LOG_PARAMETER {
                return Err(Error::InvalidParameter {
                    name,
                    value: x,
                    reason: "the log-likelihood has no maximum at a finite, positive value \
                             (the parameter drifts to 0 or infinity)",
                });
            }
        }
        self.evaluate(&ViscousParameters {
            viscosity: 0.0,
            accel_psd: v[0].exp(),
            meas_std: v[1].exp(),
        })
    }

    /// `ln L` at `(g, ln q, ln σ)` with `g >= 0` (the boundary's coordinates).
    fn log_likelihood_boundary_coords(&self, w: &[f64; 3]) -> Result<f64> {
        if !w[0].is_finite() || w[0] < 0.0 {
            return Err(Error::InvalidParameter {
                name: "viscosity",
                value: w[0],
                reason: "must be finite and >= 0",
            });
        }
        let v = [w[1], w[2]];
        if w[0] == 0.0 {
            return self.log_likelihood_at_boundary(&v);
        }
        self.log_likelihood_at_boundary(&v)?;
        self.evaluate(&ViscousParameters {
            viscosity: w[0],
            accel_psd: w[1].exp(),
            meas_std: w[2].exp(),
        })
    }

    /// The observed information `-∇² ln L` in `(g, ln q, ln σ)` at `(g0, v)`, `g0 >= 0`
    /// (the boundary at `g0 = 0`): one-sided (forward) second-order differences in `g`
    /// (step `hg`, so that no point has `g < g0`), central ones (step `h`) in the others.
    ///
    /// ```text
    /// ∂²f/∂g²   ≈ (2 f_0 - 5 f_1 + 4 f_2 - f_3) / hg²           (f_i = f(i hg, v))
    /// ∂²f/∂g∂v_j ≈ (-3 D_j(0) + 4 D_j(hg) - D_j(2 hg)) / (2 hg),  D_j(g) = ∂f/∂v_j (central)
    /// ```
    fn boundary_information(&self, g0: f64, v: &[f64; 2], hg: f64, h: f64) -> Result<Matrix3<f64>> {
        let f = |g: f64, dq: f64, ds: f64| {
            self.log_likelihood_boundary_coords(&[g0 + g, v[0] + dq, v[1] + ds])
        };
        let mut info = Matrix3::zeros();
        let fg: Vec<f64> = (0..4)
            .map(|i| f(hg * i as f64, 0.0, 0.0))
            .collect::<Result<_>>()?;
        info[(0, 0)] = -(2.0 * fg[0] - 5.0 * fg[1] + 4.0 * fg[2] - fg[3]) / (hg * hg);
        let d = |g: f64, j: usize| -> Result<f64> {
            let (a, b) = if j == 1 { (h, 0.0) } else { (0.0, h) };
            Ok((f(g, a, b)? - f(g, -a, -b)?) / (2.0 * h))
        };
        for j in 1..3 {
            let mixed = (-3.0 * d(0.0, j)? + 4.0 * d(hg, j)? - d(2.0 * hg, j)?) / (2.0 * hg);
            info[(0, j)] = -mixed;
            info[(j, 0)] = -mixed;
        }
        let f0 = fg[0];
        info[(1, 1)] = -(f(0.0, h, 0.0)? - 2.0 * f0 + f(0.0, -h, 0.0)?) / (h * h);
        info[(2, 2)] = -(f(0.0, 0.0, h)? - 2.0 * f0 + f(0.0, 0.0, -h)?) / (h * h);
        let m = (f(0.0, h, h)? - f(0.0, h, -h)? - f(0.0, -h, h)? + f(0.0, -h, -h)?) / (4.0 * h * h);
        info[(1, 2)] = -m;
        info[(2, 1)] = -m;
        Ok(info)
    }

    /// An interior estimate `ĝ > 0` so close to the boundary that `ln g` is not
    /// identified (`se(ln g) > MAX_LOG_STD_ERROR`) while `g` is: its standard errors
    /// from the information in `(g, ln q, ln σ)` (forward differences in `g` of step
    /// `hg`, the boundary's). `None` when that information is not positive definite or
    /// `q` or `σ` is not identified either.
    fn near_boundary(
        &self,
        estimate: &[f64; 3],
        hg: f64,
        settings: &FitSettings,
    ) -> Option<Result<FitReport>> {
        let theta = ViscousParameters::from_array(*estimate);
        let u = theta.to_log();
        let v = [u[1], u[2]];
        let information = self
            .boundary_information(estimate[0], &v, hg, settings.hessian_step)
            .ok()?;
        let covariance = information.cholesky()?.inverse();
        if !(1..3).all(|i| covariance[(i, i)].sqrt() <= MAX_LOG_STD_ERROR)
            || !covariance[(0, 0)].is_finite()
        {
            return None;
        }
        let log_likelihood = self.log_likelihood_at_log(&u).ok()?;
        // The gradient of -ln L / m in log coordinates, as the interior fit accepted it.
        let h = settings.gradient_step;
        let mut gradient = [0.0; 3];
        for (i, g) in gradient.iter_mut().enumerate() {
            let (mut up, mut down) = (u, u);
            up[i] += h;
            down[i] -= h;
            let (fp, fm) = (
                self.log_likelihood_at_log(&up).ok()?,
                self.log_likelihood_at_log(&down).ok()?,
            );
            *g = -(fp - fm) / (2.0 * h) / self.observed as f64;
        }
        let se_g = covariance[(0, 0)].sqrt();
        let log_estimate = |i: usize| {
            let log_se = covariance[(i, i)].sqrt();
            Estimate {
                estimate: estimate[i],
                std_error: estimate[i] * log_se,
                log_std_error: log_se,
            }
        };
        Some(Ok(FitReport {
            viscosity: Estimate {
                estimate: estimate[0],
                std_error: se_g,
                log_std_error: se_g / estimate[0],
            },
            accel_psd: log_estimate(1),
            meas_std: log_estimate(2),
            log_likelihood,
            iterations: 0,
            gradient_norm: norm(&gradient),
            boundary_score: 0.0,
            log_information: information,
            log_covariance: covariance,
            viscosity_at_boundary: false,
            viscosity_natural_scale: true,
            accel_psd_at_boundary: false,
            accel_psd_boundary_score: 0.0,
        }))
    }

    /// The failed interior fit's last state `[g, q, σ]` and its `ln L`, where the failure
    /// carries one (not converged, or an observed information that is not positive
    /// definite); `None` for any other failure. Both boundary fits start from it.
    fn failed_state(&self, failure: &Error) -> Option<([f64; 3], f64)> {
        match failure {
            Error::NotConverged {
                last,
                log_likelihood,
                ..
            } => Some((*last, *log_likelihood)),
            Error::InformationNotPositiveDefinite { estimate, .. } => Some((
                *estimate,
                self.evaluate(&ViscousParameters::from_array(*estimate))
                    .unwrap_or(f64::NAN),
            )),
            _ => None,
        }
    }

    /// The fit at the boundary `g = 0` after the interior fit failed (`failure`): the
    /// maximum over `(q, σ)` of uniform motion, reported when it is the maximum over
    /// `g >= 0` as well (the one-sided score `∂(ln L / m)/∂g` at `g = 0` is at most
    /// [`FitSettings::accept_gradient`] and `ln L` there is not below the failed fit's
    /// last state). `None` when it is not (the failure stands).
    fn fit_at_boundary(
        &self,
        start: &ViscousParameters,
        failure: &Error,
        settings: &FitSettings,
    ) -> Option<Result<FitReport>> {
        let (last, last_ll) = self.failed_state(failure)?;
        // Start from the failed fit's q and σ when they are usable, else from `start`.
        let v0 = if last[1..].iter().all(|x| x.is_finite() && *x > 0.0) {
            vec![last[1].ln(), last[2].ln()]
        } else {
            vec![start.accel_psd.ln(), start.meas_std.ln()]
        };
        let (v, iterations, gradient_norm) = self.minimise(v0, VISCOSITY_ZERO, settings).ok()?;
        let v = [v[0], v[1]];
        let log_likelihood = self.log_likelihood_at_boundary(&v).ok()?;
        let m = self.observed as f64;
        // A pilot step for g: 1e-4 of the inverse time span (where the likelihood varies
        // on the scale of 1/span), then hessian_step standard errors of g.
        let span = match self.times {
            FixTimes::Regular { dt } => dt * self.fixes.len() as f64,
            FixTimes::Timestamped { t0, times } => times.last().map_or(1.0, |t| t - t0),
        };
        let pilot = 1e-4 / span;
        let score = |hg: f64| -> Result<f64> {
            let f = |g: f64| self.log_likelihood_boundary_coords(&[g, v[0], v[1]]);
            Ok((-3.0 * f(0.0)? + 4.0 * f(hg)? - f(2.0 * hg)?) / (2.0 * hg) / m)
        };
        let pilot_info = self
            .boundary_information(0.0, &v, pilot, settings.hessian_step)
            .ok()?;
        let pilot_se = 1.0 / pilot_info[(0, 0)].max(f64::MIN_POSITIVE).sqrt();
        let hg = (settings.hessian_step * pilot_se).max(pilot);
        let fallback = || match failure {
            Error::InformationNotPositiveDefinite { estimate, .. } if estimate[0] > 0.0 => {
                self.near_boundary(estimate, hg, settings)
            }
            _ => None,
        };
        let max_gain = 0.5 * BOUNDARY_SCORE * BOUNDARY_SCORE;
        if last_ll.is_finite() && log_likelihood < last_ll - max_gain - 1e-12 * last_ll.abs() {
            return fallback();
        }
        let s = score(hg).ok()?;
        let theta = [0.0, v[0].exp(), v[1].exp()];
        let information = match self.boundary_information(0.0, &v, hg, settings.hessian_step) {
            Ok(i) => i,
            Err(e) => return Some(Err(e)),
        };
        // The standardised one-sided score: an interior maximum, if any, lies about
        // z se(g) from 0 and gains about z² / 2 in ln L.
        let z = s * m / information[(0, 0)].max(f64::MIN_POSITIVE).sqrt();
        // (A NaN score is not a boundary either.)
        if z.is_nan() || z > BOUNDARY_SCORE {
            return fallback();
        }
        let singular = || Error::InformationNotPositiveDefinite {
            estimate: theta,
            min_eigenvalue: information.symmetric_eigenvalues().min(),
        };
        let Some(cholesky) = information.cholesky() else {
            return Some(Err(singular()));
        };
        let covariance = cholesky.inverse();
        if !(1..3).all(|i| covariance[(i, i)].sqrt() <= MAX_LOG_STD_ERROR)
            || !covariance[(0, 0)].is_finite()
        {
            return Some(Err(singular()));
        }
        let log_estimate = |i: usize| {
            let log_se = covariance[(i, i)].sqrt();
            Estimate {
                estimate: theta[i],
                std_error: theta[i] * log_se,
                log_std_error: log_se,
            }
        };
        Some(Ok(FitReport {
            viscosity: Estimate {
                estimate: 0.0,
                std_error: covariance[(0, 0)].sqrt(),
                log_std_error: f64::INFINITY,
            },
            accel_psd: log_estimate(1),
            meas_std: log_estimate(2),
            log_likelihood,
            iterations,
            gradient_norm: gradient_norm.max(s.max(0.0)),
            boundary_score: z,
            log_information: information,
            log_covariance: covariance,
            viscosity_at_boundary: true,
            viscosity_natural_scale: true,
            accel_psd_at_boundary: false,
            accel_psd_boundary_score: 0.0,
        }))
    }

    /// [`MaximumLikelihood::log_likelihood`] with both boundaries included: `g >= 0` and
    /// `q >= 0` (uniform motion, no acceleration noise), `σ > 0`. At `q = 0` the model is
    /// deterministic between fixes (`Q = 0`) and the filter's covariances are the prior's
    /// propagated and conditioned.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a `g` or `q` that is not finite and >= 0 or a `σ`
    /// that is not finite and > 0; the filter's errors.
    pub fn log_likelihood_with_boundary(&self, theta: &ViscousParameters) -> Result<f64> {
        for (name, v, zero_ok) in [
            ("viscosity", theta.viscosity, true),
            ("accel_psd", theta.accel_psd, true),
            ("meas_std", theta.meas_std, false),
        ] {
            let ok = v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0));
            if !ok {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: if zero_ok {
                        "must be finite and >= 0"
                    } else {
                        "must be finite and > 0"
                    },
                });
            }
        }
        self.evaluate(theta)
    }

    /// `ln L` at mixed coordinates `w`: `θ_i = w_i` (`>= 0`) where `natural[i]`, else
    /// `θ_i = exp(w_i)` (`|w_i| <= 40`).
    fn log_likelihood_mixed(&self, w: &[f64; 3], natural: [bool; 3]) -> Result<f64> {
        let names = ["viscosity", "accel_psd", "meas_std"];
        let mut theta = [0.0; 3];
        for i in 0..3 {
            if natural[i] {
                if !w[i].is_finite() || w[i] < 0.0 {
                    return Err(Error::InvalidParameter {
                        name: names[i],
                        value: w[i],
                        reason: "must be finite and >= 0",
                    });
                }
                theta[i] = w[i];
            } else {
                if !w[i].is_finite() || w[i].abs() > MAX_LOG_PARAMETER {
                    return Err(Error::InvalidParameter {
                        name: names[i],
                        value: w[i],
                        reason: "the log-likelihood has no maximum at a finite, positive \
                                 value (the parameter drifts to 0 or infinity)",
                    });
                }
                theta[i] = w[i].exp();
            }
        }
        self.evaluate(&ViscousParameters::from_array(theta))
    }

    /// The observed information `-∇² ln L` at mixed coordinates `w0` (as
    /// `log_likelihood_mixed`): in a natural coordinate `i` (at or near its boundary 0)
    /// one-sided (forward) differences of step `hn[i]`, so that no point leaves
    /// `θ_i >= w0_i`; in a log coordinate central ones of step `h`. The first derivative
    /// along `j` at a point `x` is
    ///
    /// ```text
    /// D_j(x) = (-3 f(x) + 4 f(x + hn_j e_j) - f(x + 2 hn_j e_j)) / (2 hn_j)   (natural j)
    ///        = (f(x + h e_j) - f(x - h e_j)) / (2 h)                           (log j)
    /// ```
    ///
    /// the diagonal `(2 f_0 - 5 f_1 + 4 f_2 - f_3) / hn_i²` (natural) or the central second
    /// difference (log), and the mixed terms the same one-sided or central difference of
    /// `D_j` along `i`: for `natural = [true, false, false]` the formulas of the boundary
    /// `g = 0`'s information (all second order in the steps).
    fn mixed_information(
        &self,
        w0: &[f64; 3],
        natural: [bool; 3],
        hn: [f64; 3],
        h: f64,
    ) -> Result<Matrix3<f64>> {
        let f = |d: [f64; 3]| {
            let w = [w0[0] + d[0], w0[1] + d[1], w0[2] + d[2]];
            self.log_likelihood_mixed(&w, natural)
        };
        let shift = |x: [f64; 3], i: usize, by: f64| {
            let mut y = x;
            y[i] += by;
            y
        };
        let derivative = |x: [f64; 3], j: usize| -> Result<f64> {
            if natural[j] {
                let hj = hn[j];
                Ok(
                    (-3.0 * f(x)? + 4.0 * f(shift(x, j, hj))? - f(shift(x, j, 2.0 * hj))?)
                        / (2.0 * hj),
                )
            } else {
                Ok((f(shift(x, j, h))? - f(shift(x, j, -h))?) / (2.0 * h))
            }
        };
        let zero = [0.0; 3];
        let f0 = f(zero)?;
        let mut info = Matrix3::zeros();
        for i in 0..3 {
            info[(i, i)] = if natural[i] {
                let hi = hn[i];
                let fi: Vec<f64> = (1..4)
                    .map(|k| f(shift(zero, i, hi * f64::from(k))))
                    .collect::<Result<_>>()?;
                -(2.0 * f0 - 5.0 * fi[0] + 4.0 * fi[1] - fi[2]) / (hi * hi)
            } else {
                -(f(shift(zero, i, h))? - 2.0 * f0 + f(shift(zero, i, -h))?) / (h * h)
            };
            for j in 0..i {
                // Differentiate D along the natural coordinate one-sidedly when there is
                // one, so that every point stays in the domain.
                let (a, b) = if natural[j] { (j, i) } else { (i, j) };
                let mixed = if natural[a] {
                    let ha = hn[a];
                    (-3.0 * derivative(zero, b)? + 4.0 * derivative(shift(zero, a, ha), b)?
                        - derivative(shift(zero, a, 2.0 * ha), b)?)
                        / (2.0 * ha)
                } else {
                    (derivative(shift(zero, a, h), b)? - derivative(shift(zero, a, -h), b)?)
                        / (2.0 * h)
                };
                info[(i, j)] = -mixed;
                info[(j, i)] = -mixed;
            }
        }
        Ok(info)
    }

    /// The fit at the boundary `q = 0` after the interior fit failed (`failure`) and the
    /// boundary `g = 0` with `q > 0` did not rescue it: the maximum over `(g, σ)` with
    /// `Q = 0`, first with `g` free (`[ln g, ln σ]`), then, when `ln g` drifts to 0 or is
    /// not identified, at `g = 0` too (`[ln σ]`). Reported (see
    /// [`FitReport::accel_psd_at_boundary`]) when it is the maximum over `q >= 0` as well:
    /// the standardised one-sided score in `q` (and in `g` at `g = 0`) is at most
    /// [`BOUNDARY_SCORE`], the observed information (with `q`, and `g` at 0, as natural
    /// coordinates) is positive definite with every standard error finite, and `ln L`
    /// there is not below the failed fit's last state by more than the boundary rule
    /// allows. `None` otherwise (the failure stands).
    fn fit_at_intensity_boundary(
        &self,
        start: &ViscousParameters,
        failure: &Error,
        settings: &FitSettings,
    ) -> Option<FitReport> {
        let (last, last_ll) = self.failed_state(failure)?;
        let usable = |x: f64| x.is_finite() && x > 0.0;
        let ln_g0 = if usable(last[0]) {
            last[0].ln().max(-MAX_LOG_PARAMETER / 2.0)
        } else {
            start.viscosity.ln()
        };
        let ln_s0 = if usable(last[2]) {
            last[2].ln()
        } else {
            start.meas_std.ln()
        };
        let interior_g = self
            .minimise(vec![ln_g0, ln_s0], INTENSITY_ZERO, settings)
            .ok()
            .and_then(|(u, it, gn)| {
                self.intensity_boundary_report(&[u[0], 0.0, u[1]], false, it, gn, settings)
            });
        let report = match interior_g {
            Some(r) => r,
            None => {
                let (u, it, gn) = self.minimise(vec![ln_s0], BOTH_ZERO, settings).ok()?;
                self.intensity_boundary_report(&[0.0, 0.0, u[0]], true, it, gn, settings)?
            }
        };
        let max_gain = 0.5 * BOUNDARY_SCORE * BOUNDARY_SCORE;
        if last_ll.is_finite() && report.log_likelihood < last_ll - max_gain - 1e-12 * last_ll.abs()
        {
            return None;
        }
        Some(report)
    }

    /// The report of a fit at `q = 0` at mixed coordinates `w = [ln g or 0, 0, ln σ]`
    /// (`g_zero`: `g = 0` too), or `None` when it is not a boundary maximum.
    ///
    /// The log-likelihood of a track without acceleration noise is not quadratic in `q`
    /// at 0: with `Q = 0` the filter's covariance collapses along the track, and `ln L`
    /// falls on the scale `q₀ ~ σ² / span³` like `-c ln(1 + q / q₀)` (convex: the
    /// observed information in `q` is negative there, so the curvature gives no standard
    /// error). The standard error of `q` is therefore the likelihood-ratio one: with
    /// `q_u > 0` where `ln L(0) - ln L(q_u) = z²/2`, `z = 1.645` (the one-sided 95%
    /// bound of a parameter at its boundary: the ratio statistic is `½ χ²₀ + ½ χ²₁`,
    /// Self and Liang 1987), `se(q) = q_u / z`, so that [`Estimate::upper_bound`] at
    /// 1.645 is `q_u`; for a quadratic log-likelihood this is `sqrt((I⁻¹)_qq)` with the
    /// other parameters held, as at the boundary `g = 0`. `ln L` is conditional on the
    /// fitted `g` and `σ` (not profiled), which makes `q_u` no larger than the profile
    /// bound. The standard errors of `g` and `σ` are from the observed information of
    /// those coordinates at `q = 0` (`g` itself at `g = 0`, one-sided as there).
    ///
    /// Reported when `ln L` decreases into `q > 0` (the one-sided score in `q`, and in
    /// `g` at `g = 0`, standardised by the scale, at most [`BOUNDARY_SCORE`]), the
    /// information of `g` and `σ` is positive definite with finite standard errors (of
    /// `ln g` at most [`MAX_LOG_STD_ERROR`]) and `q_u` is found.
    fn intensity_boundary_report(
        &self,
        w: &[f64; 3],
        g_zero: bool,
        iterations: u64,
        gradient_norm: f64,
        settings: &FitSettings,
    ) -> Option<FitReport> {
        let natural = [g_zero, true, false];
        let log_likelihood = self.log_likelihood_mixed(w, natural).ok()?;
        let m = self.observed as f64;
        let sigma = w[2].exp();
        let at_q = |q: f64| {
            let mut y = *w;
            y[1] = q;
            self.log_likelihood_mixed(&y, natural)
        };
        // q_u by bracketing (decades up from 1e-12 σ² / τ³) and bisection on ln q.
        let (span, tau) = match self.times {
            FixTimes::Regular { dt } => (dt * self.fixes.len() as f64, dt),
            FixTimes::Timestamped { t0, times } => {
                let span = times.last().map_or(1.0, |t| t - t0);
                (span, span / times.len().max(1) as f64)
            }
        };
        let target = 0.5 * INTENSITY_UPPER_Z * INTENSITY_UPPER_Z;
        let drop = |q: f64| at_q(q).map(|l| log_likelihood - l);
        let mut lo = 0.0;
        let mut hi = 1e-12 * sigma * sigma / (tau * tau * tau);
        let mut found = false;
        for _ in 0..30 {
            if drop(hi).ok()? >= target {
                found = true;
                break;
            }
            lo = hi;
            hi *= 10.0;
        }
        if !found {
            return None;
        }
        for _ in 0..60 {
            let mid = if lo > 0.0 { (lo * hi).sqrt() } else { 0.5 * hi };
            if drop(mid).ok()? >= target {
                hi = mid;
            } else {
                lo = mid;
            }
            if hi - lo <= 1e-9 * hi {
                break;
            }
        }
        let q_upper = hi;
        let se_q = q_upper / INTENSITY_UPPER_Z;
        // The one-sided score in q at a step of 1e-3 q_u, standardised by the scale.
        let hq = 1e-3 * q_upper;
        let score_q =
            (-3.0 * log_likelihood + 4.0 * at_q(hq).ok()? - at_q(2.0 * hq).ok()?) / (2.0 * hq);
        let z_q = score_q * se_q;
        if z_q.is_nan() || z_q > BOUNDARY_SCORE {
            return None;
        }
        // The information of g and σ at q = 0 (the q row of the 3 x 3 is not used).
        let (span_g, h) = (1e-4 / span, settings.hessian_step);
        let mut hn = [span_g, hq, 0.0];
        if g_zero {
            let pilot = self.mixed_information(w, natural, hn, h).ok()?;
            let se = 1.0 / pilot[(0, 0)].max(f64::MIN_POSITIVE).sqrt();
            hn[0] = (h * se).max(span_g);
        }
        let full = self.mixed_information(w, natural, hn, h).ok()?;
        let block = nalgebra::Matrix2::new(full[(0, 0)], full[(0, 2)], full[(2, 0)], full[(2, 2)]);
        let block_cov = block.cholesky()?.inverse();
        let (se_g, se_s) = (block_cov[(0, 0)].sqrt(), block_cov[(1, 1)].sqrt());
        let finite = se_g.is_finite() && se_s.is_finite();
        if !finite || se_s > MAX_LOG_STD_ERROR || (!g_zero && se_g > MAX_LOG_STD_ERROR) {
            return None;
        }
        let mut z_g = 0.0;
        if g_zero {
            let f = |g: f64| {
                let mut y = *w;
                y[0] = g;
                self.log_likelihood_mixed(&y, natural)
            };
            let hg = hn[0];
            let score = (-3.0 * f(0.0).ok()? + 4.0 * f(hg).ok()? - f(2.0 * hg).ok()?) / (2.0 * hg);
            z_g = score / full[(0, 0)].max(f64::MIN_POSITIVE).sqrt();
            if z_g.is_nan() || z_g > BOUNDARY_SCORE {
                return None;
            }
        }
        // The reported information and covariance: the g-σ block, and q's scale
        // (uncorrelated: it is not from the curvature).
        let mut information = Matrix3::zeros();
        let mut covariance = Matrix3::zeros();
        for (a, i) in [(0, 0), (1, 2)] {
            for (b, j) in [(0, 0), (1, 2)] {
                information[(i, j)] = block[(a, b)];
                covariance[(i, j)] = block_cov[(a, b)];
            }
        }
        information[(1, 1)] = 1.0 / (se_q * se_q);
        covariance[(1, 1)] = se_q * se_q;
        let g_hat = if g_zero { 0.0 } else { w[0].exp() };
        let score_norm = (score_q.max(0.0)).max(if g_zero { z_g.max(0.0) } else { 0.0 }) / m;
        Some(FitReport {
            viscosity: if g_zero {
                Estimate {
                    estimate: 0.0,
                    std_error: se_g,
                    log_std_error: f64::INFINITY,
                }
            } else {
                Estimate {
                    estimate: g_hat,
                    std_error: g_hat * se_g,
                    log_std_error: se_g,
                }
            },
            accel_psd: Estimate {
                estimate: 0.0,
                std_error: se_q,
                log_std_error: f64::INFINITY,
            },
            meas_std: Estimate {
                estimate: sigma,
                std_error: sigma * se_s,
                log_std_error: se_s,
            },
            log_likelihood,
            iterations,
            gradient_norm: gradient_norm.max(score_norm),
            log_information: information,
            log_covariance: covariance,
            viscosity_at_boundary: g_zero,
            viscosity_natural_scale: g_zero,
            boundary_score: z_g,
            accel_psd_at_boundary: true,
            accel_psd_boundary_score: z_q,
        })
    }
}

/// `B_u = [0; I]`: an acceleration command drives the velocities (`S = 2 M`, checked by
/// [`MaximumLikelihood::new`]).
fn velocity_input<const S: usize, const M: usize>() -> SMatrix<f64, S, M> {
    SMatrix::from_fn(|i, j| if i == M + j { 1.0 } else { 0.0 })
}

/// The one-sided normal quantile of the likelihood-ratio upper bound of `q` at the
/// boundary `q = 0` (95%): `FitReport::accel_psd.std_error` is that bound over it.
const INTENSITY_UPPER_Z: f64 = 1.645;

/// No parameter held at 0: the interior fit in `[ln g, ln q, ln σ]`.
const INTERIOR: [bool; 3] = [false, false, false];
/// `g = 0`: the boundary fit in `[ln q, ln σ]`.
const VISCOSITY_ZERO: [bool; 3] = [true, false, false];
/// `q = 0`: the boundary fit in `[ln g, ln σ]`.
const INTENSITY_ZERO: [bool; 3] = [false, true, false];
/// `g = q = 0`: the fit in `[ln σ]`.
const BOTH_ZERO: [bool; 3] = [true, true, false];

/// `[ln g, ln q, ln σ]` from the free log coordinates `u` (in order), `-inf` (the log of
/// 0) for the parameters held at 0.
fn full_coordinates(u: &[f64], zero: [bool; 3]) -> [f64; 3] {
    let mut free = u.iter();
    zero.map(|z| {
        if z {
            f64::NEG_INFINITY
        } else {
            free.next().copied().unwrap_or(f64::NAN)
        }
    })
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// `-ln L / m` in log coordinates, for argmin.
#[derive(Debug, Clone)]
struct Objective<'p, 'a, const S: usize, const M: usize> {
    problem: &'p MaximumLikelihood<'a, S, M>,
    scale: f64,
    step: f64,
    /// The best point evaluated (as `[ln g, ln q, ln σ]`, `ln g = -inf` at the
    /// boundary), its objective and the number of evaluations.
    best: &'p std::cell::Cell<([f64; 3], f64, u64)>,
    /// The parameters held at 0 (the others are the point's log coordinates, in order):
    /// none inside, `g` at the boundary `g = 0` (`[ln q, ln σ]`), `q` or both at `q = 0`.
    zero: [bool; 3],
}

impl<const S: usize, const M: usize> Objective<'_, '_, S, M> {
    fn value(&self, u: &[f64]) -> Result<f64> {
        let (b, fb, count) = self.best.get();
        self.best.set((b, fb, count + 1));
        let (u, ll) = match self.zero {
            INTERIOR => {
                let u = [u[0], u[1], u[2]];
                (u, self.problem.log_likelihood_at_log(&u)?)
            }
            VISCOSITY_ZERO => {
                let v = [u[0], u[1]];
                (
                    [f64::NEG_INFINITY, u[0], u[1]],
                    self.problem.log_likelihood_at_boundary(&v)?,
                )
            }
            zero => {
                let full = full_coordinates(u, zero);
                let natural = zero;
                let w = full.map(|x| if x == f64::NEG_INFINITY { 0.0 } else { x });
                (full, self.problem.log_likelihood_mixed(&w, natural)?)
            }
        };
        let f = -ll * self.scale;
        if f < fb {
            self.best.set((u, f, count + 1));
        }
        Ok(f)
    }

    /// Central differences, step [`FitSettings::gradient_step`] (6 evaluations).
    fn gradient_at(&self, u: &[f64]) -> Result<Vec<f64>> {
        let h = self.step;
        let mut g = vec![0.0; u.len()];
        let mut x = u.to_vec();
        for i in 0..u.len() {
            x[i] = u[i] + h;
            let fp = self.value(&x)?;
            x[i] = u[i] - h;
            let fm = self.value(&x)?;
            x[i] = u[i];
            g[i] = (fp - fm) / (2.0 * h);
        }
        Ok(g)
    }
}

impl<const S: usize, const M: usize> CostFunction for Objective<'_, '_, S, M> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Self::Param) -> core::result::Result<f64, argmin::core::Error> {
        Ok(self.value(u)?)
    }
}

impl<const S: usize, const M: usize> Gradient for Objective<'_, '_, S, M> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, u: &Self::Param) -> core::result::Result<Vec<f64>, argmin::core::Error> {
        Ok(self.gradient_at(u)?)
    }
}

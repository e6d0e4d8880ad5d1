//! Maximum-likelihood fit of the viscous target model's `g`, `q` and radar `σ` from fixes.

use std::cell::RefCell;

use argmin::core::{CostFunction, Executor, Gradient, State, TerminationReason};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::BFGS;
use nalgebra::{Matrix3, SMatrix, SVector};

use crate::filter::{CovarianceUpdate, FilterOutput, filter_steps};
use crate::{
    ContinuousModel, ControlInputs, Error, Fix, Gaussian, IrregularModel, LinearGaussian, Result,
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
    pub log_covariance: Matrix3<f64>,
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
}

/// The fewest observed components per fitted parameter: with fewer the curvature of the
/// log-likelihood is too poorly determined for the standard errors to mean anything.
pub const MIN_OBSERVED_PER_PARAMETER: usize = 3;

/// How far the optimiser may go in log coordinates (`e^40` is 2e17): a log-likelihood that
/// still grows there has no interior maximum (a parameter drifts to 0 or infinity).
const MAX_LOG_PARAMETER: f64 = 40.0;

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
                let models = irregular.models_for_times(t0, times)?;
                match self.accelerations {
                    None => filter_steps(
                        &models.as_slice(),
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
                            &inputs.over(models.as_slice()),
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
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a starting value that is not finite and > 0 or bad
    /// settings; [`Error::NotConverged`] with the last state when the optimiser stops on
    /// its iteration budget, its line search fails, a parameter drifts to 0 or infinity,
    /// or the final gradient exceeds [`FitSettings::accept_gradient`];
    /// [`Error::InformationNotPositiveDefinite`] when the observed information at the end
    /// is not positive definite, or so flat that some `se(ln θ)` exceeds
    /// [`MAX_LOG_STD_ERROR`] (a saddle or a ridge: no standard errors).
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
        // The best point evaluated so far, for the last state of a run that errs.
        let best = std::cell::Cell::new((start.to_log(), f64::INFINITY, 0u64));
        let objective = Objective {
            problem: self,
            scale: 1.0 / self.observed as f64,
            step: settings.gradient_step,
            best: &best,
        };
        let u0 = start.to_log().to_vec();
        let g0 = objective.gradient_at(&u0)?;
        let g0_norm = norm(&g0);
        let h0 = 1.0 / g0_norm.max(1.0);
        let inv_hessian: Vec<Vec<f64>> = (0..3)
            .map(|i| (0..3).map(|j| if i == j { h0 } else { 0.0 }).collect())
            .collect();
        let not_converged = |reason: String, iterations: u64, last: &[f64]| {
            let u = [last[0], last[1], last[2]];
            Error::NotConverged {
                reason,
                iterations,
                last: ViscousParameters::from_log(u).to_array(),
                log_likelihood: self.log_likelihood_at_log(&u).unwrap_or(f64::NAN),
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
                    &u_best,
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
            return Err(not_converged(reason.text().to_owned(), iterations, &u));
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
                &u,
            ));
        }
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
        })
    }
}

/// `B_u = [0; I]`: an acceleration command drives the velocities (`S = 2 M`, checked by
/// [`MaximumLikelihood::new`]).
fn velocity_input<const S: usize, const M: usize>() -> SMatrix<f64, S, M> {
    SMatrix::from_fn(|i, j| if i == M + j { 1.0 } else { 0.0 })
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
    /// The best point evaluated, its objective and the number of evaluations.
    best: &'p std::cell::Cell<([f64; 3], f64, u64)>,
}

impl<const S: usize, const M: usize> Objective<'_, '_, S, M> {
    fn value(&self, u: &[f64]) -> Result<f64> {
        let u = [u[0], u[1], u[2]];
        let (b, fb, count) = self.best.get();
        self.best.set((b, fb, count + 1));
        let f = -self.problem.log_likelihood_at_log(&u)? * self.scale;
        if f < fb {
            self.best.set((u, f, count + 1));
        }
        Ok(f)
    }

    /// Central differences, step [`FitSettings::gradient_step`] (6 evaluations).
    fn gradient_at(&self, u: &[f64]) -> Result<Vec<f64>> {
        let h = self.step;
        let mut g = vec![0.0; 3];
        let mut x = u.to_vec();
        for i in 0..3 {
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

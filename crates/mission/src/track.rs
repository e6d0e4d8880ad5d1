//! `track`: the Kalman filter, the RTS smoother and the forecast of a radar log; for a
//! range-bearing radar the EKF, IEKF or UKF with the matching smoother.

use track_core::{
    CovarianceUpdate, FilterOutput, Forecast, KalmanFilter, LinearGaussian, Linearisation,
    Observation, RangeBearing, Smoothed, filter_nonlinear_steps, filter_steps, forecast_steps,
    smooth_nonlinear_steps, smooth_steps,
};

use track_core::{FusedStep, filter_fused_steps};

use std::path::Path;

use crate::commands::Commands;
use crate::drone_fixes::DroneFixes;
use crate::error::{Error, Location, Result};
use crate::measurements::{Measurements, Quantity, TimeAxis};
use crate::model_file::TargetSpec;
use crate::output::{Output, json_text, matrix_json, states_csv};

/// The Kalman filter, RTS smoother and forecast of one radar log (paper eq. 7).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackResult {
    /// `x_{k|k-1}` and `x_{k|k}`, `k = 1..n`, and the log-likelihood.
    pub filtered: FilterOutput<f64, 4>,
    /// `x_{k|n}`, `k = 0..n`.
    pub smoothed: Smoothed<f64, 4>,
    /// `x_{n+h|n}`, `h = 1..H` (`None` for `H = 0`).
    pub forecast: Option<Forecast<f64, 4>>,
    /// The time of each fix, seconds, for a timestamped log.
    pub times: Option<Vec<f64>>,
    /// The time of the prior `x_0`, seconds, for a timestamped log.
    pub prior_time: Option<f64>,
    /// The model of every step (`k = 1..n`): one for a regular log.
    pub models: Vec<LinearGaussian<f64, 4, 2>>,
    /// The nominal model (regular steps and the forecast).
    pub nominal: LinearGaussian<f64, 4, 2>,
    /// The nominal interval, seconds, when known.
    pub dt: Option<f64>,
    /// The range-bearing radar the fixes came from, when the model has one.
    pub radar: Option<RangeBearing<f64>>,
    /// The nonlinear filter that ran (`None`: the Kalman filter of a linear radar).
    pub filter: Option<Linearisation<f64>>,
    /// The drone fixes fused with the radar's (`track --drone-fixes`; 0 without).
    pub drone_fixes: usize,
}

/// The name of a nonlinear filter on the command line and in `summary.json`: `ekf`,
/// `iekf` or `ukf`.
pub fn filter_name(l: &Linearisation<f64>) -> &'static str {
    match l {
        Linearisation::Extended => "ekf",
        Linearisation::Iterated(_) => "iekf",
        Linearisation::Unscented(_) => "ukf",
        _ => "nonlinear",
    }
}

/// Checks that the log measures what the model's radar measures: `y1,y2` for the
/// Cartesian radar, `range,bearing` for `[target.radar]`.
///
/// # Errors
///
/// [`Error::Input`] naming the log's header line and first measured column.
pub(crate) fn check_quantity(spec: &TargetSpec, meas: &Measurements) -> Result<()> {
    let wanted = if spec.radar.is_some() {
        Quantity::RangeBearing
    } else {
        Quantity::Position
    };
    if meas.quantity == wanted {
        return Ok(());
    }
    let [found, _] = meas.quantity.columns();
    let [a, b] = wanted.columns();
    let why = match wanted {
        Quantity::RangeBearing => "the model has a range-bearing [target.radar]",
        Quantity::Position => {
            "the model's radar measures positions (meas_std; give [target.radar] with \
             kind = \"range-bearing\" for range and bearing)"
        }
    };
    Err(Error::input(
        Location::file(&meas.source)
            .at_line(meas.header_line)
            .with_field(found),
        format!("the log has the columns of {found}, but {why}: expected the columns `{a},{b}`"),
    ))
}

/// A linearisation's parameters as the command-line options that set them.
///
/// # Errors
///
/// [`Error::InvalidOption`] (`--ukf-alpha`, `--ukf-beta`, `--ukf-kappa`) for sigma-point
/// parameters the UKF refuses.
pub fn check_filter(filter: &Linearisation<f64>) -> Result<()> {
    if let Linearisation::Unscented(p) = filter
        && let Err(e) = p.weights(4)
    {
        let option = match &e {
            track_core::Error::InvalidParameter {
                name: "ukf alpha", ..
            } => "--ukf-alpha",
            track_core::Error::InvalidParameter {
                name: "ukf beta", ..
            } => "--ukf-beta",
            _ => "--ukf-kappa",
        };
        return Err(Error::InvalidOption {
            option,
            message: e.to_string(),
        });
    }
    Ok(())
}

/// The per-step models of a log: the nominal model for a `k` log, one discretisation
/// per interval for a `t` log. Returns the models and the prior's time.
///
/// # Errors
///
/// [`Error::Input`] for a `t` log with a discrete-only model, or a prior time not before
/// the first fix.
pub(crate) fn step_models(
    spec: &TargetSpec,
    meas: &Measurements,
) -> Result<(Vec<LinearGaussian<f64, 4, 2>>, Option<f64>)> {
    match &meas.axis {
        TimeAxis::Steps => Ok((vec![spec.model.clone()], None)),
        TimeAxis::Times(times) => {
            let irregular = spec.irregular(&meas.source)?;
            let first = times[0];
            let t0 = spec.prior_time.unwrap_or(first - irregular.nominal_dt());
            if t0 >= first {
                return Err(Error::input(
                    Location::file(&meas.source)
                        .at_line(meas.lines.first().copied().unwrap_or(1))
                        .with_field("t"),
                    format!(
                        "the first fix (t = {first}) must come after the prior's time \
                         (target.prior_time = {t0})"
                    ),
                ));
            }
            Ok((irregular.models_for_times(t0, times)?, Some(t0)))
        }
    }
}

/// A numerical failure of the filter on a log as an input error naming the log: every
/// value was in range when read, so it is their combination (a model and fixes whose
/// scales are many orders of magnitude apart) that the filter cannot represent.
fn numerical_input_error(meas: &Measurements, e: track_core::Error) -> Error {
    // The step the filter names, if any, is the fix's line of the log.
    let step = match &e {
        track_core::Error::NotPositiveDefinite { step: Some(k), .. } => Some(*k),
        track_core::Error::AtStep { step, .. } => Some(*step),
        _ => None,
    };
    let location = match step.and_then(|k| meas.lines.get(k.checked_sub(1)?)) {
        Some(&line) if line > 0 => Location::file(&meas.source).at_line(line).with_field("fix"),
        _ => Location::file(&meas.source),
    };
    Error::input(
        location,
        format!(
            "the Kalman filter cannot track this log with this model ({e}): the fixes and \
             the model's noise levels and prior are too many orders of magnitude apart \
             (check their units)"
        ),
    )
}

/// The range-bearing radar's undefined observation (the filter's predicted target
/// position on the radar) as an input error at the fix's line, or `None` for another
/// error.
fn range_zero_error(meas: &Measurements, e: &track_core::Error) -> Option<Error> {
    let track_core::Error::AtStep { step, source } = e else {
        return None;
    };
    if !matches!(**source, track_core::Error::ObservationUndefined { .. }) {
        return None;
    }
    let location = match meas.lines.get(step.checked_sub(1)?) {
        Some(&line) if line > 0 => Location::file(&meas.source)
            .at_line(line)
            .with_field("range"),
        _ => Location::file(&meas.source).with_field("range"),
    };
    Some(Error::input(
        location,
        format!(
            "at step {step} the filter's predicted target position is at the radar (range \
             zero), where the bearing and the Jacobian are undefined: check \
             target.radar.position and the prior"
        ),
    ))
}

/// The nonlinear filter and its smoother over the per-step dynamics of `models`.
fn nonlinear_into<O: Observation<f64, 4, 2>>(
    models: &[LinearGaussian<f64, 4, 2>],
    observation: &O,
    filter: Linearisation<f64>,
    spec: &TargetSpec,
    meas: &Measurements,
    filtered: &mut FilterOutput<f64, 4>,
    smoothed: &mut Smoothed<f64, 4>,
) -> Result<()> {
    let attribute = |e: track_core::Error| {
        range_zero_error(meas, &e).unwrap_or_else(|| numerical_input_error(meas, e))
    };
    if models.len() == 1 {
        let one = &models[0];
        filter_nonlinear_steps(
            &one,
            observation,
            filter,
            &spec.prior,
            &meas.fixes,
            filtered,
        )
        .map_err(attribute)?;
        smooth_nonlinear_steps(&one, filter, filtered, smoothed).map_err(attribute)?;
    } else {
        let steps = models;
        filter_nonlinear_steps(
            &steps,
            observation,
            filter,
            &spec.prior,
            &meas.fixes,
            filtered,
        )
        .map_err(attribute)?;
        smooth_nonlinear_steps(&steps, filter, filtered, smoothed).map_err(attribute)?;
    }
    Ok(())
}

/// The forecast `horizon` steps past the last filtered belief (none for `horizon = 0`),
/// shared by [`track_with`] and [`track_fused`].
fn forecast_after(
    spec: &TargetSpec,
    meas: &Measurements,
    filtered: &FilterOutput<f64, 4>,
    horizon: usize,
) -> Result<Option<Forecast<f64, 4>>> {
    if horizon == 0 {
        return Ok(None);
    }
    let last = filtered.last().ok_or(track_core::Error::EmptySequence {
        what: "filter output",
    })?;
    Ok(Some(forecast_steps(
        &&spec.model,
        meas.len(),
        last,
        horizon,
    )?))
}

/// Filters, smooths and forecasts `H = horizon` steps: the Kalman filter and RTS
/// smoother for the Cartesian radar, the default UKF ([`Linearisation::default`]) and the
/// unscented RTS smoother for a range-bearing radar (as [`track_with`] with `None`).
///
/// # Errors
///
/// As [`track_with`].
pub fn track(spec: &TargetSpec, meas: &Measurements, horizon: usize) -> Result<TrackResult> {
    track_with(spec, meas, horizon, None)
}

/// Filters, smooths and forecasts `H = horizon` steps with `filter`: `None` runs the
/// Kalman filter and the RTS smoother for the Cartesian radar (paper eq. 7) and the UKF
/// with the default sigma points for a range-bearing radar; `Some` runs that nonlinear
/// filter and its smoother ([`track_core::NonlinearFilter`]; on the Cartesian radar they
/// reduce to the Kalman filter to rounding). The forecast is the Kalman filter's from the
/// last filtered state (the dynamics are linear).
///
/// # Errors
///
/// [`Error::Input`] for a log whose columns do not match the model's radar (`y1,y2`
/// against `range,bearing`), a `t` log with a discrete-only model or a prior time not
/// before the first fix, a filter whose predicted target position is at the radar
/// (range zero: naming the fix's line), and for a numerical failure of the filter or
/// the smoother on the log (the inputs are range-checked when read, so such a failure
/// comes from their combination: the error names the log); [`Error::InvalidOption`] for
/// bad sigma-point parameters ([`check_filter`]); the forecast's errors
/// ([`Error::Track`]).
pub fn track_with(
    spec: &TargetSpec,
    meas: &Measurements,
    horizon: usize,
    filter: Option<Linearisation<f64>>,
) -> Result<TrackResult> {
    check_quantity(spec, meas)?;
    let filter = match (filter, &spec.radar) {
        (None, Some(_)) => Some(Linearisation::default()),
        (f, _) => f,
    };
    if let Some(f) = &filter {
        check_filter(f)?;
    }
    let (models, prior_time) = step_models(spec, meas)?;
    let n = meas.len();
    let mut filtered = FilterOutput::with_capacity(n);
    let mut smoothed = Smoothed::with_capacity(n);
    // The inputs are range-checked when read, so a numerical failure here comes from
    // their combination (scales many orders of magnitude apart): name the log.
    let attribute = |e: track_core::Error| numerical_input_error(meas, e);
    if let Some(f) = filter {
        match &spec.radar {
            Some(radar) => {
                nonlinear_into(&models, radar, f, spec, meas, &mut filtered, &mut smoothed)?
            }
            None => nonlinear_into(
                &models,
                &spec.model,
                f,
                spec,
                meas,
                &mut filtered,
                &mut smoothed,
            )?,
        }
    } else if models.len() == 1 {
        let kf = KalmanFilter::new(&models[0]);
        kf.filter_into(&spec.prior, &meas.fixes, &mut filtered)
            .map_err(attribute)?;
        kf.smooth_into(&filtered, &mut smoothed)
            .map_err(attribute)?;
    } else {
        let steps = models.as_slice();
        filter_steps(
            &steps,
            CovarianceUpdate::Joseph,
            &spec.prior,
            &meas.fixes,
            &mut filtered,
        )
        .map_err(attribute)?;
        smooth_steps(&steps, &filtered, &mut smoothed).map_err(attribute)?;
    }
    let forecast = forecast_after(spec, meas, &filtered, horizon)?;
    let times = match &meas.axis {
        TimeAxis::Times(t) => Some(t.clone()),
        TimeAxis::Steps => None,
    };
    Ok(TrackResult {
        filtered,
        smoothed,
        forecast,
        times,
        prior_time,
        models,
        nominal: spec.model.clone(),
        dt: spec.dt,
        radar: spec.radar,
        filter,
        drone_fixes: 0,
    })
}

/// [`track`] with the target's known commands (`track --commands U.csv`, issue 14): the
/// Kalman filter and the RTS smoother with the inputs `b_k = F_k u_k` of
/// [`Commands::inputs`] (`m⁻_k = T_k m_{k-1} + b_k`), and the forecast with the
/// forecast's commands when the file gives them (`N = n + H` rows), without any when it
/// does not (`N = n`).
///
/// # Errors
///
/// As [`track`]; [`Error::InvalidOption`] naming `--commands` for a range-bearing radar
/// (the nonlinear filters take no inputs from the command line yet); as
/// [`Commands::inputs`].
pub fn track_commanded(
    spec: &TargetSpec,
    meas: &Measurements,
    horizon: usize,
    commands: &Commands,
    model_file: &Path,
) -> Result<TrackResult> {
    check_quantity(spec, meas)?;
    if spec.radar.is_some() {
        return Err(Error::InvalidOption {
            option: "--commands",
            message: "commands are taken by the Kalman filter of the Cartesian radar only \
                      (not a range-bearing [target.radar] yet)"
                .into(),
        });
    }
    let (models, prior_time) = step_models(spec, meas)?;
    let inputs = commands.inputs(spec, meas, prior_time, model_file)?;
    let n = meas.len();
    let mut filtered = FilterOutput::with_capacity(n);
    let mut smoothed = Smoothed::with_capacity(n);
    let attribute = |e: track_core::Error| numerical_input_error(meas, e);
    if models.len() == 1 {
        let one = inputs.over(&models[0]);
        filter_steps(
            &one,
            CovarianceUpdate::Joseph,
            &spec.prior,
            &meas.fixes,
            &mut filtered,
        )
        .map_err(attribute)?;
        smooth_steps(&one, &filtered, &mut smoothed).map_err(attribute)?;
    } else {
        let steps = inputs.over(models.as_slice());
        filter_steps(
            &steps,
            CovarianceUpdate::Joseph,
            &spec.prior,
            &meas.fixes,
            &mut filtered,
        )
        .map_err(attribute)?;
        smooth_steps(&steps, &filtered, &mut smoothed).map_err(attribute)?;
    }
    let forecast = if horizon > 0 && commands.covers_forecast(n) {
        let last = filtered.last().ok_or(track_core::Error::EmptySequence {
            what: "filter output",
        })?;
        Some(forecast_steps(
            &inputs.after(n, &spec.model)?,
            n,
            last,
            horizon,
        )?)
    } else {
        forecast_after(spec, meas, &filtered, horizon)?
    };
    let times = match &meas.axis {
        TimeAxis::Times(t) => Some(t.clone()),
        TimeAxis::Steps => None,
    };
    Ok(TrackResult {
        filtered,
        smoothed,
        forecast,
        times,
        prior_time,
        models,
        nominal: spec.model.clone(),
        dt: spec.dt,
        radar: spec.radar,
        filter: None,
        drone_fixes: 0,
    })
}

/// [`track`] with the drones' sensor fixes fused into the radar's (`track
/// --drone-fixes`): the Kalman filter over fused steps ([`KalmanFilter::filter_fused`],
/// one model; `filter_fused_steps` with per-interval models for a `t` log), the RTS
/// smoother on its output and the forecast from its last state.
///
/// # Errors
///
/// As [`track`]; [`Error::Input`] naming the drone fix file for a range-bearing radar
/// (drone fixes are positions, fused with the Cartesian radar only) or a fix file made
/// for a log of another length.
pub fn track_fused(
    spec: &TargetSpec,
    meas: &Measurements,
    fixes: &DroneFixes,
    horizon: usize,
) -> Result<TrackResult> {
    check_quantity(spec, meas)?;
    if spec.radar.is_some() {
        return Err(Error::input(
            Location::file(&fixes.source).with_field("drone"),
            "drone fixes are positions and are fused with the Cartesian radar only (the \
             model has a range-bearing [target.radar])",
        ));
    }
    if fixes.steps.len() != meas.len() {
        return Err(Error::input(
            Location::file(&fixes.source).with_field("k"),
            format!(
                "the drone fixes cover {} steps, the radar log {}",
                fixes.steps.len(),
                meas.len()
            ),
        ));
    }
    let (models, prior_time) = step_models(spec, meas)?;
    let n = meas.len();
    let steps: Vec<FusedStep<f64, 2>> = meas
        .fixes
        .iter()
        .zip(&fixes.steps)
        .map(|(radar, sensors)| FusedStep::new(*radar, sensors.clone()))
        .collect();
    let mut filtered = FilterOutput::with_capacity(n);
    let mut smoothed = Smoothed::with_capacity(n);
    let attribute = |e: track_core::Error| numerical_input_error(meas, e);
    if models.len() == 1 {
        let kf = KalmanFilter::new(&models[0]);
        filtered = kf.filter_fused(&spec.prior, &steps).map_err(attribute)?;
        kf.smooth_into(&filtered, &mut smoothed)
            .map_err(attribute)?;
    } else {
        let per_step = models.as_slice();
        filter_fused_steps(
            &per_step,
            CovarianceUpdate::Joseph,
            &spec.prior,
            &steps,
            &mut filtered,
        )
        .map_err(attribute)?;
        smooth_steps(&per_step, &filtered, &mut smoothed).map_err(attribute)?;
    }
    let forecast = forecast_after(spec, meas, &filtered, horizon)?;
    let times = match &meas.axis {
        TimeAxis::Times(t) => Some(t.clone()),
        TimeAxis::Steps => None,
    };
    Ok(TrackResult {
        filtered,
        smoothed,
        forecast,
        times,
        prior_time,
        models,
        nominal: spec.model.clone(),
        dt: spec.dt,
        radar: None,
        filter: None,
        drone_fixes: fixes.len(),
    })
}

impl TrackResult {
    /// The number of fixes `n`.
    pub fn n(&self) -> usize {
        self.filtered.len()
    }

    /// The time of step `k` (`0..=n+H`), seconds, for a timestamped log: the fix times,
    /// then nominal intervals after the last fix.
    pub fn time_of(&self, k: usize) -> Option<f64> {
        let times = self.times.as_ref()?;
        let n = times.len();
        match k {
            0 => self.prior_time,
            k if k <= n => Some(times[k - 1]),
            k => Some(times[n - 1] + (k - n) as f64 * self.dt?),
        }
    }

    /// The files of `track`: `filtered.csv`, `smoothed.csv`, `forecast.csv` (when
    /// `H > 0`) and `summary.json`. A timestamped log adds a last column `t`.
    pub fn output(&self) -> Output {
        let mut out = Output::new();
        let timed = self.times.is_some();
        let extra: &[&str] = if timed { &["t"] } else { &[] };
        let t = |k: usize| -> Vec<f64> { self.time_of(k).into_iter().collect() };
        out.add(
            "filtered.csv",
            states_csv(
                self.filtered
                    .filtered
                    .iter()
                    .enumerate()
                    .map(|(i, g)| (i + 1, g, t(i + 1))),
                extra,
            ),
        );
        out.add(
            "smoothed.csv",
            states_csv(
                self.smoothed
                    .states
                    .iter()
                    .enumerate()
                    .map(|(k, g)| (k, g, t(k))),
                extra,
            ),
        );
        if let Some(f) = &self.forecast {
            let n = self.n();
            out.add(
                "forecast.csv",
                states_csv(
                    f.marginals()
                        .iter()
                        .enumerate()
                        .map(|(h, g)| (n + h + 1, g, t(n + h + 1))),
                    extra,
                ),
            );
        }
        out.add("summary.json", json_text(&self.summary_json()));
        out
    }

    /// The `summary.json` of `track`.
    pub fn summary_json(&self) -> serde_json::Value {
        let observed: usize = self.filtered.observed.iter().sum();
        let nis_mean = {
            let (s, c) = self
                .filtered
                .nis
                .iter()
                .zip(&self.filtered.observed)
                .filter(|(_, o)| **o > 0)
                .fold((0.0, 0usize), |(s, c), (v, o)| (s + v, c + o));
            if c > 0 { s / c as f64 } else { f64::NAN }
        };
        let mut v = serde_json::json!({
            "loglik": self.filtered.log_likelihood,
            "transition": matrix_json(self.nominal.transition()),
            "process_cov": matrix_json(self.nominal.process_cov()),
            "observation": matrix_json(self.nominal.observation()),
            "obs_cov": matrix_json(self.nominal.obs_cov()),
            "n": self.n(),
            "observed_components": observed,
            "nis_per_component": nis_mean,
            "forecast_horizon": self.forecast.as_ref().map_or(0, Forecast::horizon),
            "timestamped": self.times.is_some(),
        });
        if self.drone_fixes > 0
            && let Some(obj) = v.as_object_mut()
        {
            obj.insert("drone_fixes".into(), self.drone_fixes.into());
        }
        // A range-bearing radar: no observation matrix (h is nonlinear), its noise
        // covariance diag(range_std², bearing_std²), the radar and the filter that ran.
        if let Some(obj) = v.as_object_mut() {
            if let Some(r) = &self.radar {
                obj.insert("observation".into(), serde_json::Value::Null);
                obj.insert(
                    "obs_cov".into(),
                    matrix_json(Observation::<f64, 4, 2>::noise_cov(r)),
                );
                obj.insert(
                    "radar".into(),
                    serde_json::json!({
                        "kind": "range-bearing",
                        "position": r.position(),
                        "range_std": r.range_std(),
                        "bearing_std": r.bearing_std(),
                    }),
                );
            }
            if let Some(f) = &self.filter {
                obj.insert("filter".into(), filter_name(f).into());
                if let Linearisation::Unscented(p) = f {
                    obj.insert(
                        "ukf".into(),
                        serde_json::json!({"alpha": p.alpha, "beta": p.beta, "kappa": p.kappa}),
                    );
                }
            }
        }
        v
    }
}

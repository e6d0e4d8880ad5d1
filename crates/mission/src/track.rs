//! `track`: the Kalman filter, the RTS smoother and the forecast of a radar log.

use track_core::{
    CovarianceUpdate, FilterOutput, Forecast, KalmanFilter, LinearGaussian, Smoothed, filter_steps,
    forecast_steps, smooth_steps,
};

use crate::error::{Error, Location, Result};
use crate::measurements::{Measurements, TimeAxis};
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

/// Filters, smooths and forecasts `H = horizon` steps.
///
/// # Errors
///
/// [`Error::Input`] for a `t` log with a discrete-only model or a prior time not before
/// the first fix, and for a numerical failure of the filter or the smoother on the log
/// (the inputs are range-checked when read, so such a failure comes from their
/// combination: the error names the log); the forecast's errors ([`Error::Track`]).
pub fn track(spec: &TargetSpec, meas: &Measurements, horizon: usize) -> Result<TrackResult> {
    let (models, prior_time) = step_models(spec, meas)?;
    let n = meas.len();
    let mut filtered = FilterOutput::with_capacity(n);
    let mut smoothed = Smoothed::with_capacity(n);
    // The inputs are range-checked when read, so a numerical failure here comes from
    // their combination (scales many orders of magnitude apart): name the log.
    let attribute = |e: track_core::Error| numerical_input_error(meas, e);
    if models.len() == 1 {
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
    let forecast = if horizon == 0 {
        None
    } else {
        let last = filtered.last().ok_or(track_core::Error::EmptySequence {
            what: "filter output",
        })?;
        Some(forecast_steps(&&spec.model, n, last, horizon)?)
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
        serde_json::json!({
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
        })
    }
}

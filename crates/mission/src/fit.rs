//! `fit`: maximum-likelihood estimates of the target model's `g`, `q` and radar `σ`.

use std::path::Path;

use track_core::{FitReport, FitSettings, FixTimes, MaximumLikelihood, ViscousParameters};

use crate::commands::Commands;
use crate::error::{Error, Location, Result, num};
use crate::measurements::{Measurements, TimeAxis};
use crate::model_file::TargetSpec;
use crate::output::{Output, json_text};

/// The filter passes a fit is budgeted for in the `--max-work` check: a typical fit does
/// about 250 (16 BFGS iterations with their line searches and central-difference
/// gradients, the final check and the 19-pass observed information).
pub const FIT_FILTER_PASSES: usize = 300;

/// The fit of one radar log: the estimates and the model file with them.
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult {
    /// The estimates, standard errors, log-likelihood and iterations.
    pub report: FitReport,
    /// The log-likelihood at the model file's values (the starting point).
    pub start_log_likelihood: f64,
    /// The number of fixes and of observed components.
    pub n: usize,
    /// The observed components.
    pub observed: usize,
    /// The fitted model: a `[target]` table with the three estimates and the input's
    /// `dt`, prior (and `prior_time`).
    pub model_toml: String,
    /// The file name of the fitted model (the input model's name).
    pub model_name: String,
    /// Whether the log was timestamped (`t,y1,y2`).
    pub timestamped: bool,
}

/// Fits `viscosity`, `accel_psd` and `meas_std` of a continuous `[target]` to a radar log
/// by maximum likelihood, starting from the model file's values
/// ([`track_core::MaximumLikelihood::fit`]). The prior and `dt` are kept.
///
/// # Errors
///
/// [`Error::Input`] naming `model_file` for a `[target.discrete]` model, a range-bearing
/// `[target.radar]` (not fitted yet) or a starting viscosity of 0 (the fit starts in log
/// coordinates; it reaches g = 0 at the boundary); naming the log for too few observed
/// components, a prior time not before the first fix, an optimiser that does not
/// converge (the message gives its last state) or a log that does not identify a
/// parameter (a flat or indefinite observed information).
pub fn fit(spec: &TargetSpec, meas: &Measurements, model_file: &Path) -> Result<FitResult> {
    fit_with(spec, meas, model_file, &FitSettings::default(), None)
}

/// [`fit`] with the optimiser's settings given (`swarm-mission fit --max-iterations N`
/// sets [`FitSettings::max_iterations`]) and the target's known commands, if any (`fit
/// --commands U.csv`: one per fix, held over the interval into it,
/// [`MaximumLikelihood::with_accelerations`]; their input `F` depends on `g` and is
/// recomputed at every evaluation); [`fit`] is this with [`FitSettings::default`] and no
/// commands.
///
/// # Errors
///
/// As [`fit`]; an optimiser stopped by `settings.max_iterations` before it converged is
/// [`Error::Input`] naming the log, with the optimiser's last state (its parameters and
/// log-likelihood) in the message, not a fit.
pub fn fit_with(
    spec: &TargetSpec,
    meas: &Measurements,
    model_file: &Path,
    settings: &FitSettings,
    commands: Option<&Commands>,
) -> Result<FitResult> {
    if spec.radar.is_some() {
        return Err(Error::input(
            Location::file(model_file).with_field("target.radar"),
            "fit supports only the Cartesian radar (meas_std) so far, not a range-bearing \
             [target.radar]",
        ));
    }
    let Some(c) = &spec.continuous else {
        return Err(Error::input(
            Location::file(model_file).with_field("target.discrete"),
            "fit needs the model in continuous form (dt, viscosity, accel_psd, meas_std), \
             not [target.discrete]",
        ));
    };
    if c.viscosity <= 0.0 || c.accel_psd <= 0.0 {
        let (field, value) = if c.viscosity <= 0.0 {
            ("target.viscosity", c.viscosity)
        } else {
            ("target.accel_psd", c.accel_psd)
        };
        return Err(Error::input(
            Location::file(model_file).with_field(field),
            format!(
                "{}: fit starts from the model's values and needs them > 0 (start from a \
                 small positive viscosity: a log of uniform motion is then fitted at the \
                 boundary viscosity = 0)",
                num(value)
            ),
        ));
    }
    // The prior's time and its check come with the per-interval models of `track`.
    let (_, prior_time) = crate::track::step_models(spec, meas)?;
    let times = match (&meas.axis, prior_time) {
        (TimeAxis::Times(t), Some(t0)) => FixTimes::Timestamped { t0, times: t },
        _ => FixTimes::Regular { dt: c.dt },
    };
    let log = || Location::file(&meas.source);
    let attribute = |e: track_core::Error| match e {
        track_core::Error::TooFewFixes { .. }
        | track_core::Error::NotConverged { .. }
        | track_core::Error::InformationNotPositiveDefinite { .. } => {
            Error::input(log(), format!("cannot fit the model to this log: {e}"))
        }
        // A parameter leaving the fit's domain comes from the starting values the model
        // file gave (e.g. a viscosity of 1e-300) or from a log that drives it there.
        track_core::Error::InvalidParameter { .. } => Error::input(
            Location::file(model_file),
            format!("cannot fit from the model's starting values and this log: {e}"),
        ),
        other => Error::Track(other),
    };
    let mut problem =
        MaximumLikelihood::<4, 2>::new(&meas.fixes, &spec.prior, times).map_err(attribute)?;
    if let Some(u) = commands {
        problem = problem
            .with_accelerations(&u.commands)
            .map_err(Error::Track)?;
    }
    let start = ViscousParameters {
        viscosity: c.viscosity,
        accel_psd: c.accel_psd,
        meas_std: c.meas_std,
    };
    let start_log_likelihood = problem.log_likelihood(&start).map_err(attribute)?;
    let report = problem.fit(&start, settings).map_err(attribute)?;
    let model_name = model_file
        .file_name()
        .map_or_else(|| "M.toml".to_owned(), |n| n.to_string_lossy().into_owned());
    let model_toml = fitted_toml(spec, c.dt, &report, &meas.source);
    Ok(FitResult {
        start_log_likelihood,
        n: meas.len(),
        observed: problem.observed_components(),
        report,
        model_toml,
        model_name,
        timestamped: matches!(meas.axis, TimeAxis::Times(_)),
    })
}

/// A float as TOML: Rust's shortest round-trip form, always with a fraction or exponent.
fn toml_float(v: f64) -> String {
    format!("{v:?}")
}

/// The fitted `M.toml`: the `[target]` table with the estimates and the input's prior.
fn fitted_toml(spec: &TargetSpec, dt: f64, r: &FitReport, log: &Path) -> String {
    let mean: Vec<String> = spec.prior.mean.iter().map(|v| toml_float(*v)).collect();
    let rows: Vec<String> = (0..4)
        .map(|i| {
            let row: Vec<String> = (0..4).map(|j| toml_float(spec.prior.cov[(i, j)])).collect();
            format!("    [{}],", row.join(", "))
        })
        .collect();
    let mut s = format!(
        "# Fitted by `swarm-mission fit` to {} (maximum likelihood, log-likelihood {}).\n\
         [target]\n\
         dt = {}\n\
         viscosity = {}  # std error {}\n\
         accel_psd = {}  # std error {}\n\
         meas_std = {}  # std error {}\n\
         prior_mean = [{}]\n\
         prior_cov = [\n{}\n]\n",
        log.display(),
        r.log_likelihood,
        toml_float(dt),
        toml_float(r.viscosity.estimate),
        if r.viscosity_at_boundary {
            format!(
                "{} (at the boundary g = 0: one-sided 95% upper bound {})",
                r.viscosity.std_error,
                r.viscosity.upper_bound(1.645)
            )
        } else {
            r.viscosity.std_error.to_string()
        },
        toml_float(r.accel_psd.estimate),
        if r.accel_psd_at_boundary {
            format!(
                "{} (at the boundary q = 0: one-sided 95% upper bound {})",
                r.accel_psd.std_error,
                r.accel_psd.upper_bound(1.645)
            )
        } else {
            r.accel_psd.std_error.to_string()
        },
        toml_float(r.meas_std.estimate),
        r.meas_std.std_error,
        mean.join(", "),
        rows.join("\n"),
    );
    if let Some(t0) = spec.prior_time {
        s.push_str(&format!("prior_time = {}\n", toml_float(t0)));
    }
    s
}

impl FitResult {
    /// The files of `fit`: `fit.json` and the fitted model under the input model's name.
    pub fn output(&self) -> Output {
        let mut out = Output::new();
        out.add("fit.json", json_text(&self.fit_json()));
        out.add(&self.model_name, self.model_toml.clone());
        out
    }

    /// The `fit.json` of `fit`: each parameter's `{estimate, std_error}` (and the standard
    /// error of its log), `loglik` at the estimate, `converged`, `iterations`, and
    /// `viscosity_at_boundary` (the estimate is `g = 0`, its `std_error` the one-sided
    /// scale of [`track_core::FitReport::viscosity_at_boundary`], its `log_std_error`
    /// null), `viscosity_natural_scale` (the viscosity's standard error is from the
    /// information in `g`, not `ln g`) and `accel_psd_at_boundary` (the estimate is
    /// `q = 0`, a log without acceleration noise; its `std_error` the one-sided scale of
    /// [`track_core::FitReport::accel_psd_at_boundary`], its `log_std_error` null).
    pub fn fit_json(&self) -> serde_json::Value {
        let e = |x: &track_core::Estimate| {
            serde_json::json!({
                "estimate": x.estimate,
                "std_error": x.std_error,
                "log_std_error": x.log_std_error,
            })
        };
        let r = &self.report;
        serde_json::json!({
            "viscosity": e(&r.viscosity),
            "accel_psd": e(&r.accel_psd),
            "meas_std": e(&r.meas_std),
            "loglik": r.log_likelihood,
            "start_loglik": self.start_log_likelihood,
            "converged": true,
            "viscosity_at_boundary": r.viscosity_at_boundary,
            "viscosity_natural_scale": r.viscosity_natural_scale,
            "accel_psd_at_boundary": r.accel_psd_at_boundary,
            "iterations": r.iterations,
            "gradient_norm": r.gradient_norm,
            "n": self.n,
            "observed_components": self.observed,
            "timestamped": self.timestamped,
        })
    }
}

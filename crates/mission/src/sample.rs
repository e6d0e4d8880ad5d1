//! `sample`: the Gibbs samplers over the target's Bayesian network (paper Fig. 1) on a
//! radar log, with convergence diagnostics and the posterior predictive.

use std::fmt::Write as _;
use std::time::Instant;

use nalgebra::SVector;
use track_mcmc::{
    Diagnostics, NoiseSettings, Parameter, ParameterTrace, Posterior, RunSettings, StateSpace,
    Store,
};

use crate::error::{Error, Result};
use crate::measurements::Measurements;
use crate::model_file::TargetSpec;
use crate::output::{Output, json_text, matrix_json};
use crate::track::{TrackResult, step_models, track};

/// Which Gibbs sampler draws the path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SamplerKind {
    /// Blocked Gibbs by forward-filtering backward-sampling (Carter & Kohn 1994): every
    /// sweep is an exact joint draw of `x_0 .. x_n`.
    #[default]
    Ffbs,
    /// Single-site Gibbs, one `x_k` at a time from its full conditional (JAGS's way).
    SingleSite,
}

impl SamplerKind {
    /// The name used on the command line and in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Ffbs => "ffbs",
            SamplerKind::SingleSite => "single-site",
        }
    }
}

/// The settings of `sample`, validated by [`SampleSettings::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct SampleSettings {
    /// The sampler.
    pub sampler: SamplerKind,
    /// Number of chains (>= 1; >= 2 for a meaningful R-hat).
    pub chains: usize,
    /// Warm-up sweeps per chain.
    pub warmup: usize,
    /// Kept draws per chain (at least [`track_mcmc::diagnostics::MIN_DRAWS_PER_CHAIN`], for
    /// the diagnostics).
    pub draws: usize,
    /// The seed of all chain streams.
    pub seed: u64,
    /// Posterior-predictive horizon `H`.
    pub forecast: usize,
    /// Learn the process-noise intensity `q` and the radar variance `s²` of `R = s² I`
    /// (track-mcmc's [`track_mcmc::run_noise`]); the model's values are the starting
    /// point and the centre of the priors. Needs the FFBS sampler and a warm-up of at
    /// least [`SampleSettings::NOISE_WARMUP`] sweeps.
    pub learn_noise: bool,
    /// Student-t radar noise with `ν` known degrees of freedom (a Gaussian scale mixture
    /// with one latent weight per fix); `None` for Gaussian fixes. Needs the FFBS sampler.
    pub student_t: Option<f64>,
}

impl Default for SampleSettings {
    /// FFBS, 4 chains, 500 warm-up sweeps, 1000 draws, seed 0, a 6-step forecast.
    fn default() -> Self {
        Self {
            sampler: SamplerKind::Ffbs,
            chains: 4,
            warmup: 500,
            draws: 1000,
            seed: 0,
            forecast: 6,
            learn_noise: false,
            student_t: None,
        }
    }
}

impl SampleSettings {
    /// The smallest warm-up with `learn_noise`: the sweeps of adaptation of the collapsed
    /// move of `(q, s²)` (`MarginalMove::default().adapt`, which a unit test checks),
    /// which must end before draws are kept.
    pub const NOISE_WARMUP: usize = 200;

    /// Whether the noise-learning sampler runs (`learn_noise` or Student-t fixes).
    pub fn uses_noise_sampler(&self) -> bool {
        self.learn_noise || self.student_t.is_some()
    }

    /// Checks the settings.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidOption`] for no chains, fewer draws than the diagnostics need,
    /// degrees of freedom that are not finite and positive (`--student-t`), the
    /// single-site sampler with `--learn-noise` or `--student-t` (`--sampler`), or a
    /// warm-up shorter than [`SampleSettings::NOISE_WARMUP`] with `--learn-noise` (`--warmup`).
    pub fn validate(&self) -> Result<()> {
        if let Some(nu) = self.student_t
            && !(nu.is_finite() && nu > 0.0)
        {
            return Err(Error::InvalidOption {
                option: "--student-t",
                message: format!("{nu} degrees of freedom: NU must be finite and > 0"),
            });
        }
        if self.uses_noise_sampler() && self.sampler == SamplerKind::SingleSite {
            return Err(Error::InvalidOption {
                option: "--sampler",
                message: "single-site cannot be combined with --learn-noise or --student-t: \
                          the noise sampler draws the path by FFBS; use --sampler ffbs"
                    .into(),
            });
        }
        if self.learn_noise && self.warmup < Self::NOISE_WARMUP {
            return Err(noise_warmup_error(self.warmup));
        }
        if self.chains == 0 {
            return Err(Error::InvalidOption {
                option: "--chains",
                message: "at least 1 chain is needed".into(),
            });
        }
        if self.draws < track_mcmc::diagnostics::MIN_DRAWS_PER_CHAIN {
            return Err(Error::InvalidOption {
                option: "--draws",
                message: format!(
                    "{} draws per chain: at least {} are needed for R-hat and ESS",
                    self.draws,
                    track_mcmc::diagnostics::MIN_DRAWS_PER_CHAIN
                ),
            });
        }
        Ok(())
    }
}

/// The posterior summary of one state `x_k`: mean, sd, split R-hat and bulk ESS of each
/// component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosteriorRow {
    /// The time index (`0..=n+H`).
    pub k: usize,
    /// Posterior means.
    pub mean: SVector<f64, 4>,
    /// Posterior standard deviations.
    pub sd: SVector<f64, 4>,
    /// Rank-normalised split R-hat (Vehtari et al. 2021).
    pub rhat: SVector<f64, 4>,
    /// Bulk effective sample size.
    pub ess: SVector<f64, 4>,
}

/// The result of `sample`.
#[derive(Debug, Clone)]
pub struct SampleResult {
    /// The multi-chain posterior (every state stored, and the predictive ensemble).
    pub posterior: Posterior<4>,
    /// One row per `k = 0..n+H`.
    pub rows: Vec<PosteriorRow>,
    /// Sampling wall time, seconds, warm-up included.
    pub seconds: f64,
    /// The settings used.
    pub settings: SampleSettings,
    /// The Kalman filter's results on the same log (log-likelihood, the matrices).
    pub kalman: TrackResult,
    /// The learned noise levels (with `learn_noise`).
    pub noise: Option<NoiseSummary>,
}

/// Runs the sampler on a log.
///
/// # Errors
///
/// [`Error::InvalidOption`] for bad settings; as [`track`]; the samplers' errors
/// ([`Error::Mcmc`], e.g. a singular `Q` for the single-site sampler).
pub fn sample(
    spec: &TargetSpec,
    meas: &Measurements,
    settings: &SampleSettings,
) -> Result<SampleResult> {
    settings.validate()?;
    let kalman = track(spec, meas, settings.forecast)?;
    let (models, _) = step_models(spec, meas)?;
    let problem = if models.len() == 1 {
        StateSpace::new(spec.model.clone(), spec.prior, meas.fixes.clone())?
    } else {
        StateSpace::with_step_models(models, spec.model.clone(), spec.prior, meas.fixes.clone())?
    };
    let run = RunSettings::default()
        .with_chains(settings.chains)
        .with_iterations(settings.warmup, settings.draws)
        .with_seed(settings.seed)
        .with_store(Store::All)
        .with_forecast(settings.forecast);
    let start = Instant::now();
    let posterior = if settings.uses_noise_sampler() {
        let noise = noise_settings(spec, settings);
        track_mcmc::run_noise(&problem, &noise, &run).map_err(noise_error)?
    } else {
        match settings.sampler {
            SamplerKind::Ffbs => track_mcmc::run_blocked(&problem, &run)?,
            SamplerKind::SingleSite => track_mcmc::run_single_site(&problem, &run)?,
        }
    };
    let seconds = start.elapsed().as_secs_f64();
    let rows = posterior_rows(&posterior)?;
    let noise = if settings.learn_noise {
        let summary = |p: Parameter| -> Result<ParameterSummary> {
            let trace =
                posterior
                    .parameter(p)
                    .ok_or(Error::Mcmc(track_mcmc::Error::BadChains {
                        what: "a trace of every learned noise level",
                    }))?;
            ParameterSummary::of(trace)
        };
        Some(NoiseSummary {
            q: summary(Parameter::ProcessIntensity)?,
            meas_var: summary(Parameter::MeasurementVariance)?,
        })
    } else {
        None
    };
    Ok(SampleResult {
        posterior,
        rows,
        seconds,
        settings: settings.clone(),
        kalman,
        noise,
    })
}

/// The noise sampler's settings: `q` relative to the model's `accel_psd` (so in m²/s³)
/// when the model was given in continuous form, else a multiplier of its `Q`; `s²` of
/// `R = s² I`; Student-t fixes of `ν` degrees of freedom.
fn noise_settings(spec: &TargetSpec, settings: &SampleSettings) -> NoiseSettings<2> {
    let mut noise = if settings.learn_noise {
        let reference = spec.continuous.as_ref().map_or(1.0, |c| c.accel_psd);
        NoiseSettings::<2>::default().with_learned_process(reference, None)
    } else {
        NoiseSettings::<2>::known()
    };
    if let Some(nu) = settings.student_t {
        noise = noise.with_student_t(nu);
    }
    noise
}

fn noise_warmup_error(warmup: usize) -> Error {
    Error::InvalidOption {
        option: "--warmup",
        message: format!(
            "{warmup} warm-up sweeps: --learn-noise needs at least {} (the adaptation of its \
             collapsed noise move)",
            SampleSettings::NOISE_WARMUP
        ),
    }
}

/// The noise sampler's errors on user-chosen settings, as the options that set them.
fn noise_error(e: track_mcmc::Error) -> Error {
    match e {
        track_mcmc::Error::InvalidSetting {
            name: "warmup",
            value,
            ..
        } => noise_warmup_error(value),
        track_mcmc::Error::InvalidParameter {
            name: "degrees of freedom",
            value,
            reason,
        } => Error::InvalidOption {
            option: "--student-t",
            message: format!("{value} degrees of freedom: {reason}"),
        },
        track_mcmc::Error::InvalidParameter {
            name: "process-noise reference intensity",
            value,
            ..
        } => Error::InvalidOption {
            option: "--learn-noise",
            message: format!(
                "the model's accel_psd is {value}: q can be learned only from a model with \
                 process noise (accel_psd > 0) as its starting value"
            ),
        },
        track_mcmc::Error::ZeroProcessNoise { step } => Error::InvalidOption {
            option: "--learn-noise",
            message: format!(
                "the model's process_cov is zero (step {step}): q can be learned only from a \
                 model with process noise as its starting value"
            ),
        },
        other => Error::Mcmc(other),
    }
}

/// The posterior summary of one learned noise level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParameterSummary {
    /// Posterior mean.
    pub mean: f64,
    /// Posterior standard deviation (pooled over chains).
    pub sd: f64,
    /// The 2.5 % quantile.
    pub q025: f64,
    /// The 97.5 % quantile.
    pub q975: f64,
    /// Bulk effective sample size.
    pub ess: f64,
    /// Rank-normalised split R-hat.
    pub rhat: f64,
}

impl ParameterSummary {
    fn of(trace: &ParameterTrace) -> Result<Self> {
        let d = trace.diagnostics()?;
        let (q025, q975) = trace.interval(0.95)?;
        Ok(Self {
            mean: trace.mean(),
            sd: d.sd,
            q025,
            q975,
            ess: d.ess_bulk,
            rhat: d.rhat,
        })
    }

    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "mean": self.mean,
            "sd": self.sd,
            "q025": self.q025,
            "q975": self.q975,
            "ess": self.ess,
            "rhat": self.rhat,
        })
    }
}

/// The learned noise levels of `sample --learn-noise`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSummary {
    /// The process-noise intensity `q` (m²/s³ for a continuous model; a multiplier of
    /// the discrete `Q` otherwise).
    pub q: ParameterSummary,
    /// The radar variance `s²` of `R = s² I`, m².
    pub meas_var: ParameterSummary,
}

fn posterior_rows(p: &Posterior<4>) -> Result<Vec<PosteriorRow>> {
    let n = p.n();
    let mut rows = Vec::new();
    for k in 0..=n {
        let mut rhat = SVector::<f64, 4>::zeros();
        let mut ess = SVector::<f64, 4>::zeros();
        for c in 0..4 {
            let d = p
                .diagnostics(k, c)
                .ok_or(track_mcmc::Error::TraceOutOfRange {
                    k,
                    component: c,
                    n,
                    states: 4,
                })??;
            rhat[c] = d.rhat;
            ess[c] = d.ess_bulk;
        }
        rows.push(PosteriorRow {
            k,
            mean: p.mean(k).unwrap_or_default(),
            sd: p.sd(k).unwrap_or_default(),
            rhat,
            ess,
        });
    }
    if let Some(f) = p.forecast() {
        for h in 1..=f.horizon() {
            let mut row = PosteriorRow {
                k: n + h,
                mean: SVector::zeros(),
                sd: SVector::zeros(),
                rhat: SVector::zeros(),
                ess: SVector::zeros(),
            };
            for c in 0..4 {
                let chains = p.forecast_trace(h, c).unwrap_or_default();
                let d = Diagnostics::of(&chains)?;
                row.mean[c] = d.mean;
                row.sd[c] = d.sd;
                row.rhat[c] = d.rhat;
                row.ess[c] = d.ess_bulk;
            }
            rows.push(row);
        }
    }
    Ok(rows)
}

impl SampleResult {
    /// The smallest bulk ESS over every row and component (NaN-free values only).
    pub fn min_ess(&self) -> f64 {
        self.fold_finite(|r| &r.ess, f64::INFINITY, f64::min)
    }

    /// The largest R-hat over every row and component (NaN-free values only).
    pub fn max_rhat(&self) -> f64 {
        self.fold_finite(|r| &r.rhat, f64::NEG_INFINITY, f64::max)
    }

    /// `fold` of the finite components of one diagnostic over every row.
    fn fold_finite(
        &self,
        column: impl Fn(&PosteriorRow) -> &SVector<f64, 4>,
        init: f64,
        fold: fn(f64, f64) -> f64,
    ) -> f64 {
        self.rows
            .iter()
            .flat_map(|r| column(r).iter().copied())
            .filter(|v| v.is_finite())
            .fold(init, fold)
    }

    /// `posterior.csv`: `k,mean1..mean4,sd1..sd4,rhat1..rhat4,ess1..ess4`.
    pub fn posterior_csv(&self) -> String {
        let mut s = String::from("k");
        for name in ["mean", "sd", "rhat", "ess"] {
            for i in 1..=4 {
                let _ = write!(s, ",{name}{i}");
            }
        }
        s.push('\n');
        for r in &self.rows {
            let _ = write!(s, "{}", r.k);
            for v in [&r.mean, &r.sd, &r.rhat, &r.ess] {
                for x in v.iter() {
                    let _ = write!(s, ",{x}");
                }
            }
            s.push('\n');
        }
        s
    }

    /// The `summary.json` of `sample`.
    pub fn summary_json(&self) -> serde_json::Value {
        let min_ess = self.min_ess();
        let mut summary = serde_json::json!({
            "loglik": self.kalman.filtered.log_likelihood,
            "transition": matrix_json(self.kalman.nominal.transition()),
            "process_cov": matrix_json(self.kalman.nominal.process_cov()),
            "sampler": self.settings.sampler.name(),
            "seconds": self.seconds,
            "draws": self.settings.draws,
            "warmup": self.settings.warmup,
            "chains": self.settings.chains,
            "seed": self.settings.seed,
            "forecast_horizon": self.settings.forecast,
            "n": self.posterior.n(),
            "min_ess": min_ess,
            "max_rhat": self.max_rhat(),
            "ess_per_second": min_ess / self.seconds.max(f64::MIN_POSITIVE),
            "learn_noise": self.settings.learn_noise,
            "student_t": self.settings.student_t,
        });
        if let (Some(n), Some(obj)) = (&self.noise, summary.as_object_mut()) {
            obj.insert(
                "noise".into(),
                serde_json::json!({ "q": n.q.json(), "meas_var": n.meas_var.json() }),
            );
        }
        summary
    }

    /// `fix_weights.csv` (with Student-t fixes): `k,weight`, the posterior mean of the
    /// latent weight `w_k` of each fix `k = 1..n` (prior mean 1; far below 1 flags an
    /// outlier).
    pub fn fix_weights_csv(&self) -> Option<String> {
        let w = self.posterior.fix_weights();
        if w.is_empty() {
            return None;
        }
        let mut s = String::from("k,weight\n");
        for (i, x) in w.iter().enumerate() {
            let _ = writeln!(s, "{},{x}", i + 1);
        }
        Some(s)
    }

    /// The files of `sample`: `posterior.csv`, `summary.json` and, with Student-t fixes,
    /// `fix_weights.csv`.
    pub fn output(&self) -> Output {
        let mut out = Output::new();
        out.add("posterior.csv", self.posterior_csv());
        out.add("summary.json", json_text(&self.summary_json()));
        if let Some(w) = self.fix_weights_csv() {
            out.add("fix_weights.csv", w);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_noise_warmup_is_the_collapsed_moves_adaptation() {
        assert_eq!(
            SampleSettings::NOISE_WARMUP,
            track_mcmc::MarginalMove::default().adapt
        );
    }

    #[test]
    fn the_noise_samplers_warmup_error_is_reported_as_the_warmup_option() {
        let e = noise_error(track_mcmc::Error::InvalidSetting {
            name: "warmup",
            value: 10,
            reason: "",
        });
        assert!(
            e.is_input_error() && e.to_string().contains("--warmup"),
            "{e}"
        );
        let e = noise_error(track_mcmc::Error::InvalidParameter {
            name: "degrees of freedom",
            value: 0.0,
            reason: "must be finite and > 0",
        });
        assert!(
            e.is_input_error() && e.to_string().contains("--student-t"),
            "{e}"
        );
    }
}

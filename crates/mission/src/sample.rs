//! `sample`: the Gibbs samplers over the target's Bayesian network (paper Fig. 1) on a
//! radar log, with convergence diagnostics and the posterior predictive.

use std::fmt::Write as _;
use std::time::Instant;

use nalgebra::SVector;
use track_mcmc::{Diagnostics, Posterior, RunSettings, StateSpace, Store};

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
        }
    }
}

impl SampleSettings {
    /// Checks the settings.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidOption`] for no chains or fewer draws than the diagnostics need.
    pub fn validate(&self) -> Result<()> {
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
    let posterior = match settings.sampler {
        SamplerKind::Ffbs => track_mcmc::run_blocked(&problem, &run)?,
        SamplerKind::SingleSite => track_mcmc::run_single_site(&problem, &run)?,
    };
    let seconds = start.elapsed().as_secs_f64();
    let rows = posterior_rows(&posterior)?;
    Ok(SampleResult {
        posterior,
        rows,
        seconds,
        settings: settings.clone(),
        kalman,
    })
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
        self.rows
            .iter()
            .flat_map(|r| r.ess.iter().copied())
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min)
    }

    /// The largest R-hat over every row and component (NaN-free values only).
    pub fn max_rhat(&self) -> f64 {
        self.rows
            .iter()
            .flat_map(|r| r.rhat.iter().copied())
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max)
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
        serde_json::json!({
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
        })
    }

    /// The files of `sample`: `posterior.csv` and `summary.json`.
    pub fn output(&self) -> Output {
        let mut out = Output::new();
        out.add("posterior.csv", self.posterior_csv());
        out.add("summary.json", json_text(&self.summary_json()));
        out
    }
}

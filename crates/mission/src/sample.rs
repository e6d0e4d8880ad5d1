//! `sample`: the Gibbs samplers over the target's Bayesian network (paper Fig. 1) on a
//! radar log, with convergence diagnostics and the posterior predictive.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use nalgebra::SVector;
use rayon::prelude::*;
use track_core::ControlInputs;
use track_mcmc::{
    Diagnostics, MeasurementNoise, NoiseSettings, Parameter, ParameterTrace, ParticleGibbs,
    ParticleSettings, Posterior, RunSettings, StateSpace, Store,
};

use crate::commands::Commands;
use crate::drone_fixes::DroneFixes;
use crate::error::{Error, Location, Result};
use crate::limits::{Culprit, Limits, Resource};
use crate::measurements::{Measurements, TimeAxis};
use crate::model_file::TargetSpec;
use crate::output::{Output, json_text, matrix_json};
use crate::track::{TrackResult, step_models, track, track_commanded};

/// Which Gibbs sampler draws the path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SamplerKind {
    /// Blocked Gibbs by forward-filtering backward-sampling (Carter & Kohn 1994): every
    /// sweep is an exact joint draw of `x_0 .. x_n`.
    #[default]
    Ffbs,
    /// Single-site Gibbs, one `x_k` at a time from its full conditional (JAGS's way).
    SingleSite,
    /// Particle Gibbs with ancestor sampling (Lindsten, Jordan and Schön 2014,
    /// [`track_mcmc::ParticleGibbs`]): exact under any observation, the sampler of a
    /// range-bearing radar (no linearisation in the target distribution). Each sweep is
    /// one conditional SMC pass with [`SampleSettings::particles`] particles.
    ParticleGibbs,
}

impl SamplerKind {
    /// The name used on the command line and in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Ffbs => "ffbs",
            SamplerKind::SingleSite => "single-site",
            SamplerKind::ParticleGibbs => "pgas",
        }
    }

    /// The default sampler for a model: [`SamplerKind::ParticleGibbs`] for a
    /// range-bearing radar (the others assume the linear radar), else
    /// [`SamplerKind::Ffbs`].
    pub fn default_for(spec: &TargetSpec) -> Self {
        if spec.radar.is_some() {
            SamplerKind::ParticleGibbs
        } else {
            SamplerKind::Ffbs
        }
    }

    /// Whether the sampler assumes the linear (Cartesian) radar.
    pub fn is_linear_only(self) -> bool {
        !matches!(self, SamplerKind::ParticleGibbs)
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
    /// the diagnostics): the chain runs `draws · thin` sweeps after the warm-up.
    pub draws: usize,
    /// Thinning interval (>= 1): every `thin`-th post-warm-up sweep is kept (summaries,
    /// diagnostics and the predictive all use the kept draws only).
    pub thin: usize,
    /// The seed of all chain streams.
    pub seed: u64,
    /// Particles per conditional SMC sweep of [`SamplerKind::ParticleGibbs`] (>= 2; the
    /// reference path included); unused by the other samplers.
    pub particles: usize,
    /// Posterior-predictive horizon `H`.
    pub forecast: usize,
    /// Learn the process-noise intensity `q` and the radar variance `s²` of `R = s² I`
    /// (track-mcmc's [`track_mcmc::run_noise`]); the model's values are the starting
    /// point and the centre of the priors. Needs the FFBS sampler and a warm-up of at
    /// least [`SampleSettings::NOISE_WARMUP`] sweeps with the Cartesian radar; with a
    /// range-bearing one, particle Gibbs learns `q` and the range and bearing variances.
    pub learn_noise: bool,
    /// Student-t radar noise with `ν` known degrees of freedom (a Gaussian scale mixture
    /// with one latent weight per fix); `None` for Gaussian fixes. Needs the FFBS sampler
    /// (Cartesian radar) or particle Gibbs (range-bearing radar).
    pub student_t: Option<f64>,
    /// The most draw values (`f64`) kept for the diagnostics of the states `x_0 .. x_n`
    /// (see [`diagnosed_states`]); the means and sds of every state are streamed and
    /// need none.
    pub diagnostic_budget: usize,
    /// The limits checked before any computation ([`SampleSettings::check_limits`]):
    /// the estimated peak memory against `max_memory` and the state updates
    /// `chains · (warmup + draws · thin) · (n + 1)`, at
    /// [`Limits::WORK_PER_SAMPLE_STEP`] operations each, against `max_work`.
    pub limits: Limits,
}

/// The default [`SampleSettings::diagnostic_budget`]: `2^22` values (32 MiB of draws).
/// With the defaults (4 chains x 1000 draws, 16 000 values per state) that is every
/// state of a log of up to 261 fixes and 262 states of a longer one; their diagnostics
/// take about 2 s of CPU (`docs/benchmarks/mission.md`).
pub const DIAGNOSTIC_BUDGET: usize = 1 << 22;

/// R-hat above this gets a warning (Vehtari et al. 2021, section 4: "R-hat < 1.01").
pub const RHAT_WARNING: f64 = 1.01;

/// A bulk or tail ESS below this gets a warning (Vehtari et al. 2021, section 4: an ESS
/// of at least 400, 100 per chain with 4 chains, for reliable R-hat and MCSE).
pub const ESS_WARNING: f64 = 400.0;

/// The cost of a `sample` run estimated from its settings and the log's length
/// ([`SampleSettings::estimate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleEstimate {
    /// Estimated peak memory, bytes.
    pub bytes: f64,
    /// The part of `bytes` that grows with the draws and not with `n` (the predictive
    /// ensemble, the diagnosed draws and their work space).
    pub draw_bytes: f64,
    /// State updates, `chains · (warmup + draws · thin) · (n + 1)`.
    pub state_updates: f64,
}

impl Default for SampleSettings {
    /// FFBS, 4 chains, 500 warm-up sweeps, 1000 draws, no thinning, seed 0, 64 particles
    /// (for particle Gibbs), a 6-step forecast, the [`DIAGNOSTIC_BUDGET`] and the default [`Limits`] (the command line's
    /// `--max-memory`, `--max-work`).
    fn default() -> Self {
        Self {
            sampler: SamplerKind::Ffbs,
            chains: 4,
            warmup: 500,
            draws: 1000,
            thin: 1,
            seed: 0,
            particles: track_mcmc::ParticleSettings::default().particles,
            forecast: 6,
            learn_noise: false,
            student_t: None,
            diagnostic_budget: DIAGNOSTIC_BUDGET,
            limits: Limits::default(),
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
    /// single-site sampler with `--learn-noise` or `--student-t` (`--sampler`), a
    /// warm-up shorter than [`SampleSettings::NOISE_WARMUP`] with `--learn-noise`
    /// (`--warmup`), a zero or overflowing thinning (`--thin`), or options whose cost
    /// exceeds [`SampleSettings::limits`] even on a log of no fixes (as
    /// [`SampleSettings::check_limits`]).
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
                message: format!(
                    "{} cannot be combined with --learn-noise or --student-t: the noise \
                     sampler draws the path by FFBS (under the linear radar) or by particle \
                     Gibbs (a range-bearing radar); use --sampler ffbs or pgas",
                    self.sampler.name()
                ),
            });
        }
        if self.sampler == SamplerKind::ParticleGibbs && self.particles < 2 {
            return Err(Error::InvalidOption {
                option: "--particles",
                message: format!(
                    "{} particles: particle Gibbs needs at least 2 (one is the reference path)",
                    self.particles
                ),
            });
        }
        if self.learn_noise && self.sampler == SamplerKind::Ffbs && self.warmup < Self::NOISE_WARMUP
        {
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
        if self.thin == 0 {
            return Err(Error::InvalidOption {
                option: "--thin",
                message: "the thinning interval is at least 1 (keep every sweep)".into(),
            });
        }
        if self.draws.checked_mul(self.thin).is_none() {
            return Err(Error::InvalidOption {
                option: "--thin",
                message: format!(
                    "{} draws x thinning {} sweeps overflow",
                    self.draws, self.thin
                ),
            });
        }
        // The options alone (a log of no fixes: one state) must fit the limits.
        self.check_limits(0, None)
    }

    /// The cost of a run on a log of `n` fixes: peak memory and state updates.
    ///
    /// # Math
    ///
    /// ```text
    /// states  = n + 1,   kept = draws,   sweeps = warmup + draws · thin
    /// work    = chains · sweeps · states                           (state updates)
    /// memory  = states · (b_shared + b_chain · chains + b_sampler · (min(chains, threads) + 1))
    ///         + 8 · chains · kept · (4 · diagnosed + p)             (kept draws)
    ///         + 32 · chains · kept · H                              (predictive paths)
    ///         + 8 · 12 · chains · kept · threads                    (diagnostics' work space)
    /// ```
    ///
    /// with `b_shared` the per-state bytes of the Kalman filter and smoother, the log,
    /// the rows and the text of `posterior.csv`; `b_chain` a chain's running means and
    /// variances; `b_sampler` a sampler's per-state factors (the running ones and the
    /// prototype they are cloned from); `p` the number of
    /// learned noise levels. The constants are set from the types' sizes and checked
    /// against measured peaks in `docs/benchmarks/mission.md`.
    pub fn estimate(&self, n: usize) -> SampleEstimate {
        let f = |x: usize| x as f64;
        let states = f(n) + 1.0;
        let chains = f(self.chains);
        let kept = f(self.draws);
        let threads = f(rayon::current_num_threads().max(1));
        // Each chain's sampler is cloned from a prototype that lives through the run.
        let live = chains.min(threads) + 1.0;
        let sweeps = f(self.warmup) + kept * f(self.thin);
        let sampler = if self.uses_noise_sampler() {
            SAMPLER_BYTES_NOISE
        } else {
            match self.sampler {
                SamplerKind::Ffbs => SAMPLER_BYTES_FFBS,
                SamplerKind::SingleSite => SAMPLER_BYTES_SINGLE_SITE,
                SamplerKind::ParticleGibbs => {
                    SAMPLER_BYTES_PARTICLE_BASE + SAMPLER_BYTES_PER_PARTICLE * f(self.particles)
                }
            }
        };
        // A particle Gibbs sweep updates every particle of every state.
        let per_state_updates = if self.sampler == SamplerKind::ParticleGibbs {
            f(self.particles)
        } else {
            1.0
        };
        let diagnosed = f(
            diagnosed_states(n, self.chains, self.draws, self.diagnostic_budget)
                .0
                .len(),
        );
        // q and s² (FFBS), or q and the range and bearing variances (pgas).
        let parameters = match (self.learn_noise, self.sampler) {
            (false, _) => 0.0,
            (true, SamplerKind::ParticleGibbs) => 3.0,
            (true, _) => 2.0,
        };
        let draw_bytes = 8.0 * chains * kept * (4.0 * diagnosed + parameters)
            + 32.0 * chains * kept * f(self.forecast)
            + 96.0 * chains * kept * threads;
        SampleEstimate {
            bytes: states * (SHARED_BYTES + CHAIN_BYTES * chains + sampler * live)
                + draw_bytes
                + BASE_BYTES,
            draw_bytes,
            state_updates: chains * sweeps * states * per_state_updates,
        }
    }

    /// Refuses a run whose [`SampleSettings::estimate`] on `n` fixes exceeds
    /// [`SampleSettings::limits`], before any computation. `measurements` is the log's
    /// file, `None` for the options alone (`n = 0`).
    ///
    /// This is the one place `sample` checks its cost; a crate-wide limits module can
    /// take its place without changing the callers.
    ///
    /// # Errors
    ///
    /// [`Error::TooLarge`] naming the option whose reset to its default lowers the
    /// estimate most when the options alone exceed a limit, or the log's field `k` when
    /// its length does; the message names the override (`--max-memory`, `--max-work`).
    pub fn check_limits(&self, n: usize, measurements: Option<&Path>) -> Result<()> {
        let Some((resource, estimate, limit)) = self.exceeded(n) else {
            return Ok(());
        };
        // The log is to blame when the options alone fit; else the option whose reset to
        // its default lowers the exceeded estimate most.
        let culprit = match measurements {
            Some(path) if self.exceeded(0).is_none() => {
                Culprit::Field(Location::file(path).with_field("k"))
            }
            _ => Culprit::flag(self.costliest_option(n, resource)),
        };
        Err(Error::TooLarge {
            culprit,
            what: format!(
                "sampling {n} fixes with {} chains x ({} warm-up + {} draws x thin {}) and a \
                 {}-step forecast",
                self.chains, self.warmup, self.draws, self.thin, self.forecast
            ),
            resource,
            estimate,
            limit,
        })
    }

    /// The first limit the run on `n` fixes exceeds: (resource, estimate, limit), memory
    /// in bytes, work in operations (state updates at [`Limits::WORK_PER_SAMPLE_STEP`]).
    fn exceeded(&self, n: usize) -> Option<(Resource, f64, f64)> {
        let e = self.estimate(n);
        let work = e.state_updates * Limits::WORK_PER_SAMPLE_STEP;
        if e.bytes > self.limits.max_memory {
            Some((Resource::Memory, e.bytes, self.limits.max_memory))
        } else if work > self.limits.max_work {
            Some((Resource::Work, work, self.limits.max_work))
        } else {
            None
        }
    }

    /// The option whose reset to [`SampleSettings::default`] lowers the estimate of
    /// `resource` most (the first of them on a tie).
    fn costliest_option(&self, n: usize, resource: Resource) -> &'static str {
        let d = SampleSettings::default();
        let candidates = [
            (
                "--chains",
                Self {
                    chains: d.chains,
                    ..self.clone()
                },
            ),
            (
                "--draws",
                Self {
                    draws: d.draws,
                    ..self.clone()
                },
            ),
            (
                "--warmup",
                Self {
                    warmup: d.warmup,
                    ..self.clone()
                },
            ),
            (
                "--thin",
                Self {
                    thin: d.thin,
                    ..self.clone()
                },
            ),
            (
                "--forecast",
                Self {
                    forecast: d.forecast,
                    ..self.clone()
                },
            ),
            (
                "--diagnostic-budget",
                Self {
                    diagnostic_budget: d.diagnostic_budget,
                    ..self.clone()
                },
            ),
        ];
        let cost = |s: &Self| {
            let e = s.estimate(n);
            match resource {
                Resource::Memory => e.bytes,
                Resource::Work => e.state_updates,
            }
        };
        let mut best = ("--draws", cost(self));
        for (name, s) in &candidates {
            let c = cost(s);
            if c < best.1 {
                best = (name, c);
            }
        }
        best.0
    }
}

/// Per-state bytes independent of the chains: the Kalman filter's predicted and filtered
/// and the smoother's Gaussians (3 x 160), the log and its line numbers (40), the
/// sampler's problem and its copies (~100), one [`PosteriorRow`] (~208) and its line of
/// `posterior.csv` (17 numbers, ~170 to ~400 characters), allocator slack; set so that
/// the estimate is at or above the peak measured at `n = 10^6` (2954 bytes per state in
/// all with FFBS, `docs/benchmarks/mission.md`).
const SHARED_BYTES: f64 = 1600.0;
/// Per-state bytes of each chain's running means and variances, kept until merged.
const CHAIN_BYTES: f64 = 64.0;
/// Per-state bytes of a live FFBS sampler (offset, gain, square root, path, fixes).
const SAMPLER_BYTES_FFBS: f64 = 360.0;
/// Per-state bytes of a live single-site sampler (data term, factor index, path, fixes).
const SAMPLER_BYTES_SINGLE_SITE: f64 = 120.0;
/// Per-state bytes of a live noise sampler (the FFBS factors, the per-step models and
/// weights).
const SAMPLER_BYTES_NOISE: f64 = 1400.0;
/// Per-state bytes of a live particle Gibbs sampler besides its particles (path, fixes,
/// the factors of `R`).
const SAMPLER_BYTES_PARTICLE_BASE: f64 = 200.0;
/// Per-state bytes of each particle (its state and ancestor index).
const SAMPLER_BYTES_PER_PARTICLE: f64 = 48.0;
/// The program itself (code, thread stacks, allocator slack).
const BASE_BYTES: f64 = 16.0 * 1024.0 * 1024.0;

/// The states `x_k` whose draws are kept for R-hat and ESS, and the stride between them.
///
/// Each diagnosed state keeps `4 · chains · draws` values. When all `n + 1` states fit
/// in `budget` values they are all diagnosed (stride 1). Otherwise at most
/// `cap = max(1, budget / (4 · chains · draws))` are: `k = 0, m, 2m, ... < n` and the
/// present `k = n`, with `m = ceil(n / (cap - 1))` (only `x_n` when `cap = 1`, stride
/// `n`). The predictive states `k > n` are always diagnosed (their draws are kept for the
/// forecast anyway).
pub fn diagnosed_states(
    n: usize,
    chains: usize,
    draws: usize,
    budget: usize,
) -> (Vec<usize>, usize) {
    let per_state = chains.saturating_mul(draws).saturating_mul(4).max(1);
    let cap = (budget / per_state).max(1);
    if cap > n {
        return ((0..=n).collect(), 1);
    }
    if cap == 1 {
        return (vec![n], n.max(1));
    }
    let stride = n.div_ceil(cap - 1);
    let mut ks: Vec<usize> = (0..n).step_by(stride).collect();
    ks.push(n);
    (ks, stride)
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
    /// Rank-normalised split R-hat (Vehtari et al. 2021); NaN when not `diagnosed`.
    pub rhat: SVector<f64, 4>,
    /// Bulk effective sample size; NaN when not `diagnosed`.
    pub ess: SVector<f64, 4>,
    /// Tail effective sample size; NaN when not `diagnosed`.
    pub ess_tail: SVector<f64, 4>,
    /// Whether the state's draws were kept for diagnostics ([`diagnosed_states`]).
    pub diagnosed: bool,
}

/// Which diagnostic crossed its threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WarningKind {
    /// The largest R-hat is above [`RHAT_WARNING`].
    Rhat,
    /// The smallest bulk ESS is below [`ESS_WARNING`].
    EssBulk,
    /// The smallest tail ESS is below [`ESS_WARNING`].
    EssTail,
}

impl WarningKind {
    /// The name in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            WarningKind::Rhat => "max_rhat",
            WarningKind::EssBulk => "min_ess",
            WarningKind::EssTail => "min_ess_tail",
        }
    }
}

/// A convergence warning of `sample`: the worst value of one diagnostic and where it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Warning {
    /// The diagnostic.
    pub kind: WarningKind,
    /// Its worst value.
    pub value: f64,
    /// The threshold it crossed.
    pub threshold: f64,
    /// The state `k` and component (1-based, as the columns of `posterior.csv`), or
    /// `None` for a learned noise level.
    pub at: Option<(usize, usize)>,
    /// The learned noise level (`"q"`, `"meas_var"`, `"range_var"`, `"bearing_var"`), when
    /// it is the worst.
    pub parameter: Option<&'static str>,
}

impl Warning {
    /// The line printed on stderr.
    pub fn message(&self) -> String {
        let place = match (self.at, self.parameter) {
            (Some((k, c)), _) => format!("x_{k} component {c}"),
            (None, Some(p)) => p.to_owned(),
            (None, None) => "?".to_owned(),
        };
        match self.kind {
            WarningKind::Rhat => format!(
                "warning: max R-hat {:.3} > {} (at {place}): the chains have not mixed; the \
                 posterior summaries are unreliable (run longer: --warmup, --draws; or use \
                 --sampler ffbs)",
                self.value, self.threshold
            ),
            WarningKind::EssBulk | WarningKind::EssTail => format!(
                "warning: {} ESS {:.0} < {} (at {place}): too few effective draws for reliable \
                 R-hat and Monte Carlo errors (run longer: --draws)",
                if self.kind == WarningKind::EssBulk {
                    "min bulk"
                } else {
                    "min tail"
                },
                self.value,
                self.threshold
            ),
        }
    }

    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "kind": self.kind.name(),
            "value": self.value,
            "threshold": self.threshold,
            "k": self.at.map(|a| a.0),
            "component": self.at.map(|a| a.1),
            "parameter": self.parameter,
        })
    }
}

/// The result of `sample`.
#[derive(Debug, Clone)]
pub struct SampleResult {
    /// The multi-chain posterior: the streamed means and sds of every state, the draws of
    /// the diagnosed states ([`diagnosed_states`]), the noise levels' draws and the
    /// predictive ensemble.
    pub posterior: Posterior<4>,
    /// One row per `k = 0..n+H`.
    pub rows: Vec<PosteriorRow>,
    /// Sampling wall time, seconds, warm-up included.
    pub seconds: f64,
    /// Diagnostics wall time (R-hat, ESS of the diagnosed states and the predictive).
    pub diagnostics_seconds: f64,
    /// The start of the whole command: [`sample`] sets its own start; the command line
    /// sets it to before the inputs are read. `total_seconds` in `summary.json` is the
    /// time from it to the rendering of `summary.json`.
    pub started: Instant,
    /// The diagnosed states `k <= n` and their stride ([`diagnosed_states`]).
    pub diagnosed: (Vec<usize>, usize),
    /// The cost estimated before the run ([`SampleSettings::estimate`]).
    pub estimate: SampleEstimate,
    /// The settings used.
    pub settings: SampleSettings,
    /// The Kalman filter's results on the same log (log-likelihood, the matrices).
    pub kalman: TrackResult,
    /// The learned noise levels (with `learn_noise`).
    pub noise: Option<NoiseSummary>,
}

/// Runs the sampler on a log: the streamed means and sds of every state, R-hat and ESS
/// of the [`diagnosed_states`] and of the predictive (computed in parallel), after the
/// cost check of [`SampleSettings::check_limits`].
///
/// # Errors
///
/// [`Error::InvalidOption`] for bad settings; [`Error::Input`] (the log's field `k`) for
/// a log too long for the limits; as [`track`]; the samplers' errors ([`Error::Mcmc`],
/// e.g. a singular `Q` for the single-site sampler).
pub fn sample(
    spec: &TargetSpec,
    meas: &Measurements,
    settings: &SampleSettings,
) -> Result<SampleResult> {
    sample_with(spec, meas, Extra::None, settings)
}

/// [`sample`] with the drones' sensor fixes (`sample --drone-fixes`) in the Bayesian
/// network: each step's drone fixes are children of `x_k` like the radar's
/// (`track_mcmc::StateSpace::with_sensor_fixes`), so the blocked (FFBS) sampler draws
/// from the fused filter's backward pass and the single-site one adds their factors;
/// the Kalman baseline is [`crate::track_fused`].
///
/// # Errors
///
/// As [`sample`]; [`Error::InvalidOption`] (`--drone-fixes`) for the particle-Gibbs
/// sampler, a range-bearing radar, `--learn-noise` or `--student-t` (which do not take
/// other sensors' fixes).
pub fn sample_fused(
    spec: &TargetSpec,
    meas: &Measurements,
    fixes: &DroneFixes,
    settings: &SampleSettings,
) -> Result<SampleResult> {
    if settings.sampler == SamplerKind::ParticleGibbs
        || settings.uses_noise_sampler()
        || spec.radar.is_some()
    {
        return Err(Error::InvalidOption {
            option: "--drone-fixes",
            message: "drone fixes are sampled by --sampler ffbs or single-site with the \
                      Cartesian radar, without --learn-noise and --student-t"
                .into(),
        });
    }
    sample_with(spec, meas, Extra::Fixes(fixes), settings)
}

/// [`sample`] with the target's known commands (`sample --commands U.csv`, issue 14):
/// the transition into step `k` carries the known input `b_k = F_k u_k` of
/// [`Commands::inputs`] (the acceleration held over the interval into the step, its
/// own interval for a timestamped log), `x_k = T_k x_{k-1} + b_k + φ_k`, in the
/// sampler's Bayesian network (`track_mcmc::StateSpace::with_inputs`), so FFBS draws
/// from the commanded filter's backward pass, the single-site sampler's full
/// conditionals and the noise sampler's levels see the inputs, and the posterior
/// predictive carries the forecast's commands (`k = n+1..n+H`) when the file has them,
/// none otherwise (as `track --commands`). The Kalman baseline is
/// [`crate::track_commanded`].
///
/// # Errors
///
/// As [`sample`]; [`Error::InvalidOption`] (`--commands`) as
/// [`check_commands_sampler`]; [`Error::Input`] naming the command file's `k` for
/// commands that cover neither the `n` fixes nor the fixes and the forecast
/// (`n + settings.forecast`, as [`Commands::read`] checks), and naming the model file's
/// `target.discrete` for a model without a continuous form (as [`Commands::inputs`]).
pub fn sample_commanded(
    spec: &TargetSpec,
    meas: &Measurements,
    commands: &Commands,
    model_file: &Path,
    settings: &SampleSettings,
) -> Result<SampleResult> {
    check_commands_sampler(spec, settings)?;
    // `Commands::read(path, n, settings.forecast)` gives one of these two lengths.
    let (n, most) = (meas.len(), meas.len() + settings.forecast);
    let found = commands.commands.len();
    if found != n && found != most {
        return Err(Error::input(
            Location::file(&commands.source).with_field("k"),
            format!(
                "commands for steps 1..{found}: expected one per fix (1..{n}), or for the \
                 fixes and the forecast (1..{most})"
            ),
        ));
    }
    sample_with(spec, meas, Extra::Commands(commands, model_file), settings)
}

/// Refuses known commands for a sampler that does not take them: particle Gibbs
/// (`--sampler pgas`; its particles carry no input yet) and so a range-bearing radar,
/// whose only sampler it is. FFBS, the single-site sampler and the noise sampler
/// (`--learn-noise`, `--student-t`) take them.
///
/// # Errors
///
/// [`Error::InvalidOption`] naming `--commands`.
pub fn check_commands_sampler(spec: &TargetSpec, settings: &SampleSettings) -> Result<()> {
    if spec.radar.is_some() {
        return Err(Error::InvalidOption {
            option: "--commands",
            message: "commands are sampled with the Cartesian radar only (not a \
                      range-bearing [target.radar] yet: its sampler, pgas, takes no inputs)"
                .into(),
        });
    }
    if settings.sampler == SamplerKind::ParticleGibbs {
        return Err(Error::InvalidOption {
            option: "--commands",
            message: "commands are sampled by --sampler ffbs or single-site (pgas takes no \
                      inputs yet)"
                .into(),
        });
    }
    Ok(())
}

/// What the network has besides the radar's fixes.
#[derive(Clone, Copy)]
enum Extra<'a> {
    None,
    /// The drones' sensor fixes.
    Fixes(&'a DroneFixes),
    /// The target's known commands and the model file they are read against.
    Commands(&'a Commands, &'a Path),
}

/// The sampler's inputs of `commands`: `b_1 .. b_n` and, for a forecast of `horizon`
/// steps, `b_{n+1} .. b_{n+H}`: the file's when it covers them, else zero (the
/// predictive then carries no command, as `track --commands`'s forecast).
fn sample_inputs(
    commands: &Commands,
    spec: &TargetSpec,
    meas: &Measurements,
    prior_time: Option<f64>,
    model_file: &Path,
    horizon: usize,
) -> Result<ControlInputs<f64, 4>> {
    let inputs = commands.inputs(spec, meas, prior_time, model_file)?;
    let want = meas.len() + horizon;
    if inputs.len() >= want {
        return Ok(inputs);
    }
    let mut effects = inputs.effects().to_vec();
    effects.resize(want, SVector::zeros());
    Ok(ControlInputs::from_effects(effects)?)
}

fn sample_with(
    spec: &TargetSpec,
    meas: &Measurements,
    extra: Extra<'_>,
    settings: &SampleSettings,
) -> Result<SampleResult> {
    let started = Instant::now();
    check_sampler(spec, settings)?;
    settings.validate()?;
    let n = meas.fixes.len();
    settings.check_limits(n, Some(&meas.source))?;
    let estimate = settings.estimate(n);
    let diagnosed = diagnosed_states(
        n,
        settings.chains,
        settings.draws,
        settings.diagnostic_budget,
    );
    let store = if diagnosed.0.len() == n + 1 {
        Store::All
    } else {
        Store::states::<4>(diagnosed.0.iter().copied())
    };
    let kalman = match extra {
        Extra::None => track(spec, meas, settings.forecast)?,
        Extra::Fixes(f) => crate::track::track_fused(spec, meas, f, settings.forecast)?,
        Extra::Commands(c, model_file) => {
            track_commanded(spec, meas, settings.forecast, c, model_file)?
        }
    };
    let run = RunSettings::default()
        .with_chains(settings.chains)
        .with_iterations(settings.warmup, settings.draws * settings.thin)
        .with_thin(settings.thin)
        .with_seed(settings.seed)
        .with_store(store.clone())
        .with_forecast(settings.forecast);
    if settings.sampler == SamplerKind::ParticleGibbs {
        let particle = ParticleSettings {
            particles: settings.particles,
            ..ParticleSettings::default()
        };
        // A timestamped log: one exact discretisation per interval, the model's own
        // (nominal) interval for the forecast.
        let (models, _) = step_models(spec, meas)?;
        let per_step = matches!(meas.axis, TimeAxis::Times(_));
        let start = Instant::now();
        let posterior = match &spec.radar {
            Some(radar) => {
                let proto = if per_step {
                    ParticleGibbs::with_step_models(
                        models,
                        spec.model.clone(),
                        *radar,
                        spec.prior,
                        meas.fixes.clone(),
                        particle,
                    )?
                } else {
                    ParticleGibbs::new(
                        spec.model.clone(),
                        *radar,
                        spec.prior,
                        meas.fixes.clone(),
                        particle,
                    )?
                }
                .with_noise(&particle_noise_settings(spec, settings))
                .map_err(noise_error)?;
                track_mcmc::run_particle_gibbs(&proto, &run)?
            }
            None => {
                let proto = if per_step {
                    ParticleGibbs::with_step_models(
                        models,
                        spec.model.clone(),
                        spec.model.clone(),
                        spec.prior,
                        meas.fixes.clone(),
                        particle,
                    )?
                } else {
                    ParticleGibbs::new(
                        spec.model.clone(),
                        spec.model.clone(),
                        spec.prior,
                        meas.fixes.clone(),
                        particle,
                    )?
                };
                track_mcmc::run_particle_gibbs(&proto, &run)?
            }
        };
        let seconds = start.elapsed().as_secs_f64();
        let clock = Instant::now();
        let rows = posterior_rows(&posterior)?;
        let diagnostics_seconds = clock.elapsed().as_secs_f64();
        let noise = if settings.learn_noise {
            Some(NoiseSummary {
                q: parameter_summary(&posterior, Parameter::ProcessIntensity)?,
                meas_var: None,
                range_var: Some(parameter_summary(
                    &posterior,
                    Parameter::ObsCov { row: 0, col: 0 },
                )?),
                bearing_var: Some(parameter_summary(
                    &posterior,
                    Parameter::ObsCov { row: 1, col: 1 },
                )?),
            })
        } else {
            None
        };
        return Ok(SampleResult {
            posterior,
            rows,
            seconds,
            diagnostics_seconds,
            started,
            diagnosed,
            estimate,
            settings: settings.clone(),
            kalman,
            noise,
        });
    }
    let (models, prior_time) = step_models(spec, meas)?;
    let problem = if models.len() == 1 {
        StateSpace::new(spec.model.clone(), spec.prior, meas.fixes.clone())?
    } else {
        StateSpace::with_step_models(models, spec.model.clone(), spec.prior, meas.fixes.clone())?
    };
    let problem = match extra {
        Extra::None => problem,
        Extra::Fixes(f) => problem.with_sensor_fixes(f.steps.clone())?,
        Extra::Commands(c, model_file) => problem.with_inputs(sample_inputs(
            c,
            spec,
            meas,
            prior_time,
            model_file,
            settings.forecast,
        )?)?,
    };
    let start = Instant::now();
    let posterior = if settings.uses_noise_sampler() {
        let noise = noise_settings(spec, settings);
        track_mcmc::run_noise(&problem, &noise, &run).map_err(noise_error)?
    } else {
        match settings.sampler {
            SamplerKind::Ffbs => track_mcmc::run_blocked(&problem, &run)?,
            SamplerKind::SingleSite => track_mcmc::run_single_site(&problem, &run)?,
            // Returned above.
            SamplerKind::ParticleGibbs => unreachable_particle()?,
        }
    };
    let seconds = start.elapsed().as_secs_f64();
    let clock = Instant::now();
    let rows = posterior_rows(&posterior)?;
    let diagnostics_seconds = clock.elapsed().as_secs_f64();
    let noise = if settings.learn_noise {
        Some(NoiseSummary {
            q: parameter_summary(&posterior, Parameter::ProcessIntensity)?,
            meas_var: Some(parameter_summary(
                &posterior,
                Parameter::MeasurementVariance,
            )?),
            range_var: None,
            bearing_var: None,
        })
    } else {
        None
    };
    Ok(SampleResult {
        posterior,
        rows,
        seconds,
        diagnostics_seconds,
        started,
        diagnosed,
        estimate,
        settings: settings.clone(),
        kalman,
        noise,
    })
}

/// The posterior summary of the learned level `p`.
fn parameter_summary(posterior: &Posterior<4>, p: Parameter) -> Result<ParameterSummary> {
    let trace = posterior
        .parameter(p)
        .ok_or(Error::Mcmc(track_mcmc::Error::BadChains {
            what: "a trace of every learned noise level",
        }))?;
    ParameterSummary::of(trace)
}

/// The particle Gibbs branch returns before the linear samplers' match: an internal
/// error rather than a panic should that ever change.
fn unreachable_particle() -> Result<Posterior<4>> {
    Err(Error::Mcmc(track_mcmc::Error::BadChains {
        what: "particle Gibbs dispatched to the linear samplers",
    }))
}

/// Refuses a sampler that cannot draw from this model's posterior: a linear-only sampler
/// (FFBS, single-site, the noise sampler) for a range-bearing radar, and particle Gibbs
/// with `--learn-noise` or `--student-t` on a Cartesian radar (the noise sampler is exact
/// there). A timestamped log is taken by every sampler (one model per interval; a model
/// not in continuous form is refused by [`step_models`]).
///
/// # Errors
///
/// [`Error::InvalidOption`] naming `--sampler`, `--learn-noise` or `--student-t`.
fn check_sampler(spec: &TargetSpec, settings: &SampleSettings) -> Result<()> {
    if spec.radar.is_none()
        && settings.sampler == SamplerKind::ParticleGibbs
        && settings.uses_noise_sampler()
    {
        return Err(Error::InvalidOption {
            option: "--sampler",
            message: "pgas learns the noise levels and takes Student-t fixes for a \
                      range-bearing [target.radar] only; with the Cartesian radar use \
                      --sampler ffbs (exact there)"
                .into(),
        });
    }
    if spec.radar.is_some() && settings.sampler.is_linear_only() {
        return Err(Error::InvalidOption {
            option: "--sampler",
            message: format!(
                "{} draws the path under the linear (Cartesian) radar only; the model has a \
                 range-bearing [target.radar]: use --sampler pgas (its default), the exact \
                 particle Gibbs sampler",
                settings.sampler.name()
            ),
        });
    }
    Ok(())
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

/// Particle Gibbs's noise settings for a range-bearing radar: `q` as for the noise
/// sampler ([`noise_settings`], prior `IG(2, accel_psd)`), the range and bearing
/// variances of `R = diag(range_std², bearing_std²)` each with the prior
/// `IG(2, std²)` centred on the model's, Student-t fixes of `ν` degrees of freedom; the
/// levels are drawn given the path (no collapsed move).
fn particle_noise_settings(spec: &TargetSpec, settings: &SampleSettings) -> NoiseSettings<2> {
    let mut noise = NoiseSettings::<2>::known();
    if settings.learn_noise {
        let reference = spec.continuous.as_ref().map_or(1.0, |c| c.accel_psd);
        noise = noise
            .with_learned_process(reference, None)
            .with_measurement(MeasurementNoise::PerComponent {
                priors: [None, None],
            });
    }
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
    /// Tail effective sample size.
    pub ess_tail: f64,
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
            ess_tail: d.ess_tail,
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
    /// The radar variance `s²` of `R = s² I`, m² (the Cartesian radar).
    pub meas_var: Option<ParameterSummary>,
    /// The range variance `range_std²`, m² (a range-bearing radar).
    pub range_var: Option<ParameterSummary>,
    /// The bearing variance `bearing_std²`, rad² (a range-bearing radar).
    pub bearing_var: Option<ParameterSummary>,
}

impl NoiseSummary {
    /// The learned levels by their `summary.json` names, `q` first.
    pub fn levels(&self) -> Vec<(&'static str, &ParameterSummary)> {
        let mut out = vec![("q", &self.q)];
        for (name, p) in [
            ("meas_var", &self.meas_var),
            ("range_var", &self.range_var),
            ("bearing_var", &self.bearing_var),
        ] {
            if let Some(p) = p {
                out.push((name, p));
            }
        }
        out
    }
}

/// The rows of `posterior.csv`: the streamed mean and sd of every state, the
/// diagnostics of the stored ones and of the predictive, computed in parallel (one rayon
/// task per trace, results collected in trace order, so any number of threads gives the
/// same bits).
fn posterior_rows(p: &Posterior<4>) -> Result<Vec<PosteriorRow>> {
    let n = p.n();
    let nan = SVector::<f64, 4>::repeat(f64::NAN);
    let mut rows: Vec<PosteriorRow> = (0..=n)
        .map(|k| PosteriorRow {
            k,
            mean: p.mean(k).unwrap_or_default(),
            sd: p.sd(k).unwrap_or_default(),
            rhat: nan,
            ess: nan,
            ess_tail: nan,
            diagnosed: false,
        })
        .collect();
    for (t, d) in p.traces().iter().zip(p.trace_diagnostics()) {
        let d = d?;
        let row = &mut rows[t.k];
        row.rhat[t.component] = d.rhat;
        row.ess[t.component] = d.ess_bulk;
        row.ess_tail[t.component] = d.ess_tail;
        row.diagnosed = true;
    }
    if let Some(f) = p.forecast() {
        let pairs: Vec<(usize, usize)> = (1..=f.horizon())
            .flat_map(|h| (0..4).map(move |c| (h, c)))
            .collect();
        let diags: Vec<Result<Diagnostics>> = pairs
            .par_iter()
            .map(|&(h, c)| {
                let chains = p.forecast_trace(h, c).unwrap_or_default();
                Ok(Diagnostics::of(&chains)?)
            })
            .collect();
        for h in 1..=f.horizon() {
            rows.push(PosteriorRow {
                k: n + h,
                mean: nan,
                sd: nan,
                rhat: nan,
                ess: nan,
                ess_tail: nan,
                diagnosed: true,
            });
        }
        for (&(h, c), d) in pairs.iter().zip(diags) {
            let d = d?;
            let row = &mut rows[n + h];
            row.mean[c] = d.mean;
            row.sd[c] = d.sd;
            row.rhat[c] = d.rhat;
            row.ess[c] = d.ess_bulk;
            row.ess_tail[c] = d.ess_tail;
        }
    }
    Ok(rows)
}

impl SampleResult {
    /// The smallest bulk ESS over every diagnosed row and component (NaN-free values
    /// only).
    pub fn min_ess(&self) -> f64 {
        self.fold_finite(|r| &r.ess, f64::INFINITY, f64::min)
    }

    /// The smallest tail ESS over every diagnosed row and component (NaN-free values
    /// only).
    pub fn min_ess_tail(&self) -> f64 {
        self.fold_finite(|r| &r.ess_tail, f64::INFINITY, f64::min)
    }

    /// The convergence warnings: the largest R-hat above [`RHAT_WARNING`], the smallest
    /// bulk and tail ESS below [`ESS_WARNING`], over the diagnosed states, the
    /// predictive and the learned noise levels; at most one of each kind, at its worst
    /// place.
    pub fn warnings(&self) -> Vec<Warning> {
        let mut out = Vec::new();
        let kinds = [
            (WarningKind::Rhat, RHAT_WARNING),
            (WarningKind::EssBulk, ESS_WARNING),
            (WarningKind::EssTail, ESS_WARNING),
        ];
        for (kind, threshold) in kinds {
            let worse = |a: f64, b: f64| match kind {
                WarningKind::Rhat => a > b,
                _ => a < b,
            };
            let mut worst: Option<Warning> = None;
            let mut consider = |value: f64, at: Option<(usize, usize)>, parameter| {
                if value.is_finite() && worst.is_none_or(|w| worse(value, w.value)) {
                    worst = Some(Warning {
                        kind,
                        value,
                        threshold,
                        at,
                        parameter,
                    });
                }
            };
            for r in &self.rows {
                let column = match kind {
                    WarningKind::Rhat => &r.rhat,
                    WarningKind::EssBulk => &r.ess,
                    WarningKind::EssTail => &r.ess_tail,
                };
                for (c, &v) in column.iter().enumerate() {
                    consider(v, Some((r.k, c + 1)), None);
                }
            }
            if let Some(n) = &self.noise {
                for (name, p) in n.levels() {
                    let v = match kind {
                        WarningKind::Rhat => p.rhat,
                        WarningKind::EssBulk => p.ess,
                        WarningKind::EssTail => p.ess_tail,
                    };
                    consider(v, None, Some(name));
                }
            }
            if let Some(w) = worst
                && worse(w.value, threshold)
            {
                out.push(w);
            }
        }
        out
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
        s.reserve(self.rows.len() * 400);
        for r in &self.rows {
            let _ = write!(s, "{}", r.k);
            for v in [&r.mean, &r.sd] {
                for x in v.iter() {
                    let _ = write!(s, ",{x}");
                }
            }
            for v in [&r.rhat, &r.ess] {
                for x in v.iter() {
                    if r.diagnosed {
                        let _ = write!(s, ",{x}");
                    } else {
                        s.push(',');
                    }
                }
            }
            s.push('\n');
        }
        s
    }

    /// The `summary.json` of `sample`; `total_seconds` is the time from
    /// [`SampleResult::started`] to this call.
    pub fn summary_json(&self) -> serde_json::Value {
        let total_seconds = self.started.elapsed().as_secs_f64();
        let min_ess = self.min_ess();
        let mut summary = serde_json::json!({
            "loglik": self.kalman.filtered.log_likelihood,
            "transition": matrix_json(self.kalman.nominal.transition()),
            "process_cov": matrix_json(self.kalman.nominal.process_cov()),
            "sampler": self.settings.sampler.name(),
            "seconds": self.seconds,
            "diagnostics_seconds": self.diagnostics_seconds,
            "total_seconds": total_seconds,
            "draws": self.settings.draws,
            "thin": self.settings.thin,
            "warmup": self.settings.warmup,
            "chains": self.settings.chains,
            "seed": self.settings.seed,
            "forecast_horizon": self.settings.forecast,
            "n": self.posterior.n(),
            "min_ess": min_ess,
            "max_rhat": self.max_rhat(),
            "min_ess_tail": self.min_ess_tail(),
            "ess_per_second": min_ess / self.seconds.max(f64::MIN_POSITIVE),
            "ess_per_second_total": min_ess / total_seconds.max(f64::MIN_POSITIVE),
            "diagnostics": {
                "states": self.diagnosed.0.len(),
                "all_states": self.diagnosed.0.len() == self.posterior.n() + 1,
                "stride": self.diagnosed.1,
                "budget": self.settings.diagnostic_budget,
            },
            "estimate": {
                "memory_mib": self.estimate.bytes / (1024.0 * 1024.0),
                "state_updates": self.estimate.state_updates,
            },
            "warnings": self.warnings().iter().map(Warning::json).collect::<Vec<_>>(),
            "learn_noise": self.settings.learn_noise,
            "student_t": self.settings.student_t,
        });
        if let Some(obj) = summary.as_object_mut() {
            if self.settings.sampler == SamplerKind::ParticleGibbs {
                obj.insert("particles".into(), self.settings.particles.into());
            }
            if let Some(r) = &self.kalman.radar {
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
        }
        if let (Some(n), Some(obj)) = (&self.noise, summary.as_object_mut()) {
            let levels: serde_json::Map<String, serde_json::Value> = n
                .levels()
                .into_iter()
                .map(|(name, p)| (name.to_owned(), p.json()))
                .collect();
            obj.insert("noise".into(), levels.into());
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
    /// `fix_weights.csv`. `summary.json` is rendered last, so its `total_seconds`
    /// includes the formatting of the other files (only their writing to disk is not).
    pub fn output(&self) -> Output {
        let mut out = Output::new();
        out.add("posterior.csv", self.posterior_csv());
        if let Some(w) = self.fix_weights_csv() {
            out.add("fix_weights.csv", w);
        }
        out.add("summary.json", json_text(&self.summary_json()));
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

//! The multi-chain runner: seeded streams, warm-up, thinning, parallel chains, running
//! summaries, the draws the caller asked for and the posterior-predictive forecast.

use nalgebra::SVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use track_core::Forecast;

use crate::diagnostics::{Diagnostics, WorstDiagnostics};
use crate::problem::check_trace;
use crate::sampler::{Parameter, Sampler};
use crate::{Error, Result};

/// Which full draws the runner keeps (running means and variances of every state
/// component are always kept).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Store {
    /// No draws: summaries only.
    None,
    /// Every component of the last state `x_n` (the present, `t_p = n`).
    #[default]
    LastState,
    /// Chosen `(k, component)` pairs, `k = 0..=n`.
    Components(Vec<(usize, usize)>),
    /// Every component of every state (`(n + 1) S` traces per chain).
    All,
}

impl Store {
    /// Every component `0..S` of each state `k` in `states`, in that order (a
    /// [`Store::Components`]): the bounded choice for long paths, whose `Store::All`
    /// would hold `chains · kept · (n + 1) · S` numbers.
    pub fn states<const S: usize>(states: impl IntoIterator<Item = usize>) -> Self {
        Store::Components(
            states
                .into_iter()
                .flat_map(|k| (0..S).map(move |c| (k, c)))
                .collect(),
        )
    }
}

/// The settings of a run, validated before any work starts.
///
/// Each chain `c` draws from its own stream: `ChaCha8Rng::seed_from_u64(seed)` then
/// `set_stream(c)`, used for the chain's initial values and every sweep, in that order.
/// Its posterior-predictive paths come from a second stream of the same seed,
/// `set_stream(2^63 + c)` ([`RunSettings::forecast_rng`]), so the chains' draws are the
/// same with or without a forecast, for any horizon. The streams do not depend on the
/// thread that runs the chain, so a parallel run is bit-identical to a sequential one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunSettings {
    /// Number of chains (>= 1).
    pub chains: usize,
    /// Sweeps discarded at the start of each chain.
    pub warmup: usize,
    /// Sweeps after the warm-up (>= 1); every `thin`-th is kept.
    pub draws: usize,
    /// Thinning interval (1 ..= `draws`); `draws / thin` draws are kept per chain.
    pub thin: usize,
    /// The one seed all chain streams derive from.
    pub seed: u64,
    /// Run the chains on rayon's thread pool (results do not depend on it).
    pub parallel: bool,
    /// Which full draws to keep.
    pub store: Store,
    /// Posterior-predictive horizon `H` (0 for no forecast): one path
    /// `x_{n+1} .. x_{n+H}` per kept draw.
    pub forecast_horizon: usize,
}

impl Default for RunSettings {
    /// 4 chains, 1000 warm-up sweeps, 1000 draws, no thinning, seed 0, parallel, the
    /// last state stored, no forecast.
    fn default() -> Self {
        Self {
            chains: 4,
            warmup: 1000,
            draws: 1000,
            thin: 1,
            seed: 0,
            parallel: true,
            store: Store::LastState,
            forecast_horizon: 0,
        }
    }
}

impl RunSettings {
    /// The same settings with `chains` chains.
    #[must_use]
    pub fn with_chains(mut self, chains: usize) -> Self {
        self.chains = chains;
        self
    }

    /// The same settings with `warmup` warm-up and `draws` post-warm-up sweeps.
    #[must_use]
    pub fn with_iterations(mut self, warmup: usize, draws: usize) -> Self {
        self.warmup = warmup;
        self.draws = draws;
        self
    }

    /// The same settings with thinning interval `thin`.
    #[must_use]
    pub fn with_thin(mut self, thin: usize) -> Self {
        self.thin = thin;
        self
    }

    /// The same settings with seed `seed`.
    #[must_use]
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// The same settings run sequentially (`false`) or in parallel (`true`).
    #[must_use]
    pub fn with_parallel(mut self, parallel: bool) -> Self {
        self.parallel = parallel;
        self
    }

    /// The same settings with another storage choice.
    #[must_use]
    pub fn with_store(mut self, store: Store) -> Self {
        self.store = store;
        self
    }

    /// The same settings with a posterior-predictive horizon.
    #[must_use]
    pub fn with_forecast(mut self, horizon: usize) -> Self {
        self.forecast_horizon = horizon;
        self
    }

    /// The number of draws kept per chain, `draws / thin`.
    pub fn kept(&self) -> usize {
        self.draws / self.thin.max(1)
    }

    /// Checks the settings.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidSetting`] for zero chains, zero draws or zero thinning;
    /// [`Error::ThinningLargerThanDraws`] when no draw would be kept.
    pub fn validate(&self) -> Result<()> {
        if self.chains == 0 {
            return Err(Error::InvalidSetting {
                name: "chains",
                value: 0,
                reason: "at least one chain is needed",
            });
        }
        if self.draws == 0 {
            return Err(Error::InvalidSetting {
                name: "draws",
                value: 0,
                reason: "at least one post-warm-up sweep is needed",
            });
        }
        if self.thin == 0 {
            return Err(Error::InvalidSetting {
                name: "thin",
                value: 0,
                reason: "the thinning interval is at least 1 (keep every draw)",
            });
        }
        if self.thin > self.draws {
            return Err(Error::ThinningLargerThanDraws {
                thin: self.thin,
                draws: self.draws,
            });
        }
        Ok(())
    }

    /// The stream of chain `chain`: `ChaCha8Rng::seed_from_u64(seed)` on stream `chain`.
    pub fn chain_rng(&self, chain: usize) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(chain as u64);
        rng
    }

    /// The stream of chain `chain`'s posterior-predictive paths:
    /// `ChaCha8Rng::seed_from_u64(seed)` on stream `2^63 + chain` (disjoint from every
    /// chain stream).
    pub fn forecast_rng(&self, chain: usize) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(FORECAST_STREAM | chain as u64);
        rng
    }
}

/// The high bit that separates the forecast streams from the chain streams.
const FORECAST_STREAM: u64 = 1 << 63;

/// Running mean and sum of squared deviations (Welford) of every component of every
/// state of one chain.
#[derive(Debug, Clone, PartialEq)]
struct Running<const S: usize> {
    count: usize,
    mean: Vec<SVector<f64, S>>,
    m2: Vec<SVector<f64, S>>,
}

impl<const S: usize> Running<S> {
    fn new(states: usize) -> Self {
        Self {
            count: 0,
            mean: vec![SVector::zeros(); states],
            m2: vec![SVector::zeros(); states],
        }
    }

    /// Welford's update with one path.
    #[inline]
    fn push(&mut self, path: &[SVector<f64, S>]) {
        self.count += 1;
        let inv = 1.0 / self.count as f64;
        for ((m, m2), x) in self.mean.iter_mut().zip(self.m2.iter_mut()).zip(path) {
            let d = x - *m;
            *m += d * inv;
            *m2 += d.component_mul(&(x - *m));
        }
    }

    /// Chan, Golub and LeVeque's pairwise combination.
    fn merge(&mut self, other: &Self) {
        let (na, nb) = (self.count as f64, other.count as f64);
        let n = na + nb;
        if other.count == 0 {
            return;
        }
        for i in 0..self.mean.len() {
            let d = other.mean[i] - self.mean[i];
            self.mean[i] += d * (nb / n);
            self.m2[i] += other.m2[i] + d.component_mul(&d) * (na * nb / n);
        }
        self.count += other.count;
    }
}

/// The kept draws of one scalar `x_k[component]`, one vector per chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// The time index `k` (`0..=n`).
    pub k: usize,
    /// The state component.
    pub component: usize,
    /// `chains[c][i]` is the `i`-th kept draw of chain `c`.
    pub chains: Vec<Vec<f64>>,
}

impl Trace {
    /// The diagnostics of this trace.
    ///
    /// # Errors
    ///
    /// As [`Diagnostics::of`] (fewer than 6 kept draws per chain).
    pub fn diagnostics(&self) -> Result<Diagnostics> {
        Diagnostics::of(&self.chains)
    }
}

/// The kept draws of one sampled parameter (a noise level), one vector per chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterTrace {
    /// The parameter.
    pub parameter: Parameter,
    /// `chains[c][i]` is the `i`-th kept draw of chain `c`.
    pub chains: Vec<Vec<f64>>,
}

impl ParameterTrace {
    /// The diagnostics of this trace (R-hat, bulk and tail ESS, MCSE).
    ///
    /// # Errors
    ///
    /// As [`Diagnostics::of`] (fewer than 6 kept draws per chain).
    pub fn diagnostics(&self) -> Result<Diagnostics> {
        Diagnostics::of(&self.chains)
    }

    /// The pooled posterior mean.
    pub fn mean(&self) -> f64 {
        let n: usize = self.chains.iter().map(Vec::len).sum();
        self.chains.iter().flatten().sum::<f64>() / n.max(1) as f64
    }

    /// The pooled posterior quantile of probability `p` (type-7, linear interpolation
    /// between order statistics, as R's default and `posterior`'s quantiles).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidProbability`] for `p` outside `[0, 1]`.
    pub fn quantile(&self, p: f64) -> Result<f64> {
        if !(0.0..=1.0).contains(&p) {
            return Err(Error::InvalidProbability {
                name: "quantile",
                value: p,
            });
        }
        let mut all: Vec<f64> = self.chains.iter().flatten().copied().collect();
        all.sort_by(f64::total_cmp);
        Ok(quantile_sorted(&all, p))
    }

    /// The central credible interval of probability `level` (the `(1 - level) / 2` and
    /// `(1 + level) / 2` quantiles).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidProbability`] for `level` outside `(0, 1)`.
    pub fn interval(&self, level: f64) -> Result<(f64, f64)> {
        if !(level > 0.0 && level < 1.0) {
            return Err(Error::InvalidProbability {
                name: "credible level",
                value: level,
            });
        }
        let mut all: Vec<f64> = self.chains.iter().flatten().copied().collect();
        all.sort_by(f64::total_cmp);
        Ok((
            quantile_sorted(&all, 0.5 * (1.0 - level)),
            quantile_sorted(&all, 0.5 * (1.0 + level)),
        ))
    }
}

/// Type-7 quantile of sorted, non-empty data.
fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Running means of the fix weights of one chain (Welford).
#[derive(Debug, Clone, PartialEq, Default)]
struct RunningWeights {
    count: usize,
    mean: Vec<f64>,
}

impl RunningWeights {
    fn push(&mut self, w: &[f64]) {
        if w.is_empty() {
            return;
        }
        if self.mean.is_empty() {
            self.mean = vec![0.0; w.len()];
        }
        self.count += 1;
        let inv = 1.0 / self.count as f64;
        for (m, x) in self.mean.iter_mut().zip(w) {
            *m += (x - *m) * inv;
        }
    }

    fn merge(&mut self, other: &Self) {
        if other.count == 0 {
            return;
        }
        if self.count == 0 {
            *self = other.clone();
            return;
        }
        let n = (self.count + other.count) as f64;
        let wb = other.count as f64 / n;
        for (m, o) in self.mean.iter_mut().zip(&other.mean) {
            *m += (o - *m) * wb;
        }
        self.count += other.count;
    }
}

/// What one chain produced.
struct ChainOutput<const S: usize> {
    running: Running<S>,
    traces: Vec<Vec<f64>>,
    forecast: Vec<SVector<f64, S>>,
    parameters: Vec<Parameter>,
    parameter_traces: Vec<Vec<f64>>,
    weights: RunningWeights,
}

/// The result of a multi-chain run.
///
/// # Math
///
/// ```text
/// mean_k  = (1/N) Σ_draws x_k,      var_k = (1/(N-1)) Σ_draws (x_k - mean_k)²
/// ```
///
/// accumulated by Welford's update in each chain and combined over chains in chain
/// order (so parallel and sequential runs agree bit for bit).
#[derive(Debug, Clone, PartialEq)]
pub struct Posterior<const S: usize> {
    chains: usize,
    kept: usize,
    running: Running<S>,
    traces: Vec<Trace>,
    forecast: Option<Forecast<f64, S>>,
    parameters: Vec<ParameterTrace>,
    fix_weights: Vec<f64>,
}

impl<const S: usize> Posterior<S> {
    /// The traces of the sampled parameters (noise levels), in the sampler's order;
    /// empty for a sampler with known noise.
    pub fn parameters(&self) -> &[ParameterTrace] {
        &self.parameters
    }

    /// The trace of `parameter`, if the sampler drew it.
    pub fn parameter(&self, parameter: Parameter) -> Option<&ParameterTrace> {
        self.parameters.iter().find(|t| t.parameter == parameter)
    }

    /// The posterior mean of the latent weight `w_k` of each fix, `k = 1..n` (index
    /// `k - 1`); empty when the sampler does not weight its fixes. A Student-t fix has
    /// prior mean weight 1: a posterior mean far below 1 flags an outlier.
    pub fn fix_weights(&self) -> &[f64] {
        &self.fix_weights
    }

    /// The fixes `k` (1-based) whose posterior mean weight is below `threshold` (e.g.
    /// 0.25: the fix is believed to be four times noisier than the radar's nominal
    /// noise), in increasing order.
    pub fn outliers(&self, threshold: f64) -> Vec<usize> {
        self.fix_weights
            .iter()
            .enumerate()
            .filter(|&(_, &w)| w < threshold)
            .map(|(i, _)| i + 1)
            .collect()
    }

    /// The number of chains.
    pub fn chains(&self) -> usize {
        self.chains
    }

    /// The number of kept draws per chain.
    pub fn kept(&self) -> usize {
        self.kept
    }

    /// The number of fixes `n` (the path is `x_0 .. x_n`).
    pub fn n(&self) -> usize {
        self.running.mean.len() - 1
    }

    /// The posterior mean of every state, `k = 0..=n`.
    pub fn means(&self) -> &[SVector<f64, S>] {
        &self.running.mean
    }

    /// The posterior mean of `x_k`.
    pub fn mean(&self, k: usize) -> Option<SVector<f64, S>> {
        self.running.mean.get(k).copied()
    }

    /// The posterior marginal variances of `x_k` (sample variances, `N - 1`).
    pub fn variance(&self, k: usize) -> Option<SVector<f64, S>> {
        let n = self.running.count as f64;
        self.running.m2.get(k).map(|m2| m2 / (n - 1.0).max(1.0))
    }

    /// The posterior marginal standard deviations of `x_k`.
    pub fn sd(&self, k: usize) -> Option<SVector<f64, S>> {
        self.variance(k).map(|v| v.map(f64::sqrt))
    }

    /// The stored traces.
    pub fn traces(&self) -> &[Trace] {
        &self.traces
    }

    /// The trace of `x_k[component]`, if it was stored.
    pub fn trace(&self, k: usize, component: usize) -> Option<&Trace> {
        self.traces
            .iter()
            .find(|t| t.k == k && t.component == component)
    }

    /// The diagnostics of `x_k[component]`, if it was stored.
    ///
    /// # Errors
    ///
    /// As [`Diagnostics::of`].
    pub fn diagnostics(&self, k: usize, component: usize) -> Option<Result<Diagnostics>> {
        self.trace(k, component).map(Trace::diagnostics)
    }

    /// The diagnostics of every stored trace, in the order of [`Posterior::traces`],
    /// computed in parallel on rayon's thread pool (one task per trace; each result
    /// depends only on its trace, so the output is bit-identical for any number of
    /// threads). Memory beyond the traces: a few copies of one trace per thread.
    pub fn trace_diagnostics(&self) -> Vec<Result<Diagnostics>> {
        self.traces.par_iter().map(Trace::diagnostics).collect()
    }

    /// The largest R-hat and the smallest bulk and tail ESS over the stored state traces
    /// and the traced parameters (the noise levels `q`, `s²`, `R`, `ν`; `None` when there
    /// is neither). A NaN R-hat or ESS (a constant trace) propagates.
    ///
    /// # Errors
    ///
    /// As [`Diagnostics::of`].
    pub fn worst(&self) -> Result<Option<WorstDiagnostics>> {
        let mut out: Option<WorstDiagnostics> = None;
        let all = self
            .traces
            .iter()
            .map(|t| &t.chains)
            .chain(self.parameters.iter().map(|t| &t.chains));
        for chains in all {
            let d = Diagnostics::of(chains)?;
            out = Some(match out {
                None => WorstDiagnostics::of(&d),
                Some(w) => w.include(&d),
            });
        }
        Ok(out)
    }

    /// The posterior-predictive forecast of `x_{n+1} .. x_{n+H}`, an ensemble of
    /// `chains · kept` paths (path `c · kept + i` comes from draw `i` of chain `c`).
    pub fn forecast(&self) -> Option<&Forecast<f64, S>> {
        self.forecast.as_ref()
    }

    /// The forecast draws of `x_{n+h}[component]` arranged per chain (for diagnostics).
    pub fn forecast_trace(&self, h: usize, component: usize) -> Option<Vec<Vec<f64>>> {
        let f = self.forecast.as_ref()?;
        if h == 0 || h > f.horizon() || component >= S {
            return None;
        }
        let mut out = Vec::with_capacity(self.chains);
        for c in 0..self.chains {
            let mut v = Vec::with_capacity(self.kept);
            for i in 0..self.kept {
                v.push(f.ensemble_path(c * self.kept + i)?[h - 1][component]);
            }
            out.push(v);
        }
        Some(out)
    }
}

/// Runs `settings.chains` chains of the samplers built by `init` and collects their
/// summaries, the requested draws and the posterior-predictive forecast.
///
/// `init(chain, rng)` builds the sampler of chain `chain`, drawing its initial values (if
/// any) from the chain's stream `rng`.
///
/// # Errors
///
/// The errors of [`RunSettings::validate`]; [`Error::TraceOutOfRange`] for a requested
/// trace outside the path; [`track_core::Error::DimensionMismatch`] (wrapped) for a
/// forecast horizon beyond [`Sampler::forecast_limit`] (the known inputs of the forecast
/// steps); the errors of `init` and of the sampler's steps (the first in chain order).
pub fn run_chains<const S: usize, X, F>(settings: &RunSettings, init: F) -> Result<Posterior<S>>
where
    X: Sampler<S> + Send,
    F: Fn(usize, &mut ChaCha8Rng) -> Result<X> + Sync,
{
    settings.validate()?;
    let run = |c: usize| run_chain::<S, X, F>(settings, c, &init);
    let outputs: Vec<Result<ChainOutput<S>>> = if settings.parallel && settings.chains > 1 {
        (0..settings.chains).into_par_iter().map(run).collect()
    } else {
        (0..settings.chains).map(run).collect()
    };
    let mut outputs = outputs.into_iter().collect::<Result<Vec<_>>>()?.into_iter();
    let Some(first) = outputs.next() else {
        return Err(Error::InvalidSetting {
            name: "chains",
            value: 0,
            reason: "at least one chain is needed",
        });
    };
    let states = first.running.mean.len();
    let pairs = trace_pairs(&settings.store, states - 1, S)?;
    let kept = settings.kept();
    let mut running = first.running;
    let mut traces: Vec<Trace> = pairs
        .iter()
        .zip(first.traces)
        .map(|(&(k, component), t)| Trace {
            k,
            component,
            chains: vec![t],
        })
        .collect();
    let mut forecast = first.forecast;
    let mut parameters: Vec<ParameterTrace> = first
        .parameters
        .iter()
        .zip(first.parameter_traces)
        .map(|(&parameter, t)| ParameterTrace {
            parameter,
            chains: vec![t],
        })
        .collect();
    let mut weights = first.weights;
    for out in outputs {
        running.merge(&out.running);
        for (trace, t) in traces.iter_mut().zip(out.traces) {
            trace.chains.push(t);
        }
        forecast.extend_from_slice(&out.forecast);
        for (trace, t) in parameters.iter_mut().zip(out.parameter_traces) {
            trace.chains.push(t);
        }
        weights.merge(&out.weights);
    }
    let forecast = if settings.forecast_horizon > 0 {
        Some(Forecast::from_flat_paths(
            states - 1,
            settings.forecast_horizon,
            forecast,
        )?)
    } else {
        None
    };
    Ok(Posterior {
        chains: settings.chains,
        kept,
        running,
        traces,
        forecast,
        parameters,
        fix_weights: weights.mean,
    })
}

fn trace_pairs(store: &Store, n: usize, states: usize) -> Result<Vec<(usize, usize)>> {
    Ok(match store {
        Store::None => Vec::new(),
        Store::LastState => (0..states).map(|c| (n, c)).collect(),
        Store::Components(pairs) => {
            for &(k, c) in pairs {
                check_trace(k, c, n, states)?;
            }
            pairs.clone()
        }
        Store::All => (0..=n)
            .flat_map(|k| (0..states).map(move |c| (k, c)))
            .collect(),
    })
}

fn run_chain<const S: usize, X, F>(
    settings: &RunSettings,
    chain: usize,
    init: &F,
) -> Result<ChainOutput<S>>
where
    X: Sampler<S>,
    F: Fn(usize, &mut ChaCha8Rng) -> Result<X>,
{
    let mut rng = settings.chain_rng(chain);
    let mut forecast_rng = settings.forecast_rng(chain);
    let mut sampler = init(chain, &mut rng)?;
    if let Some(limit) = sampler.forecast_limit()
        && settings.forecast_horizon > limit
    {
        return Err(track_core::Error::DimensionMismatch {
            what: "control inputs of the forecast steps (one per step of the horizon)",
            expected: settings.forecast_horizon,
            found: limit,
        }
        .into());
    }
    let states = sampler.path().len();
    let pairs = trace_pairs(&settings.store, states - 1, S)?;
    let kept = settings.kept();
    let horizon = settings.forecast_horizon;
    let mut running = Running::new(states);
    let mut traces: Vec<Vec<f64>> = pairs.iter().map(|_| Vec::with_capacity(kept)).collect();
    let mut forecast = vec![SVector::<f64, S>::zeros(); kept * horizon];
    let parameters = sampler.parameters().to_vec();
    let mut parameter_traces: Vec<Vec<f64>> = parameters
        .iter()
        .map(|_| Vec::with_capacity(kept))
        .collect();
    let mut weights = RunningWeights::default();
    for _ in 0..settings.warmup {
        sampler.step(&mut rng)?;
    }
    let mut slot = 0;
    for it in 1..=settings.draws {
        sampler.step(&mut rng)?;
        if it % settings.thin != 0 || slot >= kept {
            continue;
        }
        let path = sampler.path();
        running.push(path);
        for (t, &(k, c)) in traces.iter_mut().zip(&pairs) {
            t.push(path[k][c]);
        }
        for (t, &v) in parameter_traces.iter_mut().zip(sampler.parameter_values()) {
            t.push(v);
        }
        weights.push(sampler.fix_weights());
        if horizon > 0 {
            sampler.predict_into(
                &mut forecast_rng,
                &mut forecast[slot * horizon..(slot + 1) * horizon],
            );
        }
        slot += 1;
    }
    Ok(ChainOutput {
        running,
        traces,
        forecast,
        parameters,
        parameter_traces,
        weights,
    })
}

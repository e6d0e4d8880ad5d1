//! The multi-chain runner: seeded streams, warm-up, thinning, parallel chains, running
//! summaries, the draws the caller asked for and the posterior-predictive forecast.

use nalgebra::SVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use track_core::Forecast;

use crate::diagnostics::Diagnostics;
use crate::problem::check_trace;
use crate::sampler::Sampler;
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

/// The settings of a run, validated before any work starts.
///
/// Each chain `c` draws from its own stream: `ChaCha8Rng::seed_from_u64(seed)` then
/// `set_stream(c)`, used for the chain's initial values, every sweep and every
/// predictive path, in that order. The streams do not depend on the thread that runs
/// the chain, so a parallel run is bit-identical to a sequential one.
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
}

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

/// What one chain produced.
struct ChainOutput<const S: usize> {
    running: Running<S>,
    traces: Vec<Vec<f64>>,
    forecast: Vec<SVector<f64, S>>,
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
}

impl<const S: usize> Posterior<S> {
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

    /// The largest R-hat and the smallest bulk ESS over the stored traces (`None` when
    /// none was stored).
    ///
    /// # Errors
    ///
    /// As [`Diagnostics::of`].
    pub fn worst(&self) -> Result<Option<(f64, f64)>> {
        let mut out: Option<(f64, f64)> = None;
        for t in &self.traces {
            let d = t.diagnostics()?;
            out = Some(match out {
                None => (d.rhat, d.ess_bulk),
                Some((r, e)) => (r.max(d.rhat), e.min(d.ess_bulk)),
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
/// trace outside the path; the errors of `init` and of the sampler's steps (the first in
/// chain order).
pub fn run_chains<const S: usize, const M: usize, X, F>(
    settings: &RunSettings,
    init: F,
) -> Result<Posterior<S>>
where
    X: Sampler<S, M> + Send,
    F: Fn(usize, &mut ChaCha8Rng) -> Result<X> + Sync,
{
    settings.validate()?;
    let run = |c: usize| run_chain::<S, M, X, F>(settings, c, &init);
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
    for out in outputs {
        running.merge(&out.running);
        for (trace, t) in traces.iter_mut().zip(out.traces) {
            trace.chains.push(t);
        }
        forecast.extend_from_slice(&out.forecast);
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

fn run_chain<const S: usize, const M: usize, X, F>(
    settings: &RunSettings,
    chain: usize,
    init: &F,
) -> Result<ChainOutput<S>>
where
    X: Sampler<S, M>,
    F: Fn(usize, &mut ChaCha8Rng) -> Result<X>,
{
    let mut rng = settings.chain_rng(chain);
    let mut sampler = init(chain, &mut rng)?;
    let states = sampler.path().len();
    let pairs = trace_pairs(&settings.store, states - 1, S)?;
    let kept = settings.kept();
    let horizon = settings.forecast_horizon;
    let mut running = Running::new(states);
    let mut traces: Vec<Vec<f64>> = pairs.iter().map(|_| Vec::with_capacity(kept)).collect();
    let mut forecast = vec![SVector::<f64, S>::zeros(); kept * horizon];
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
        if horizon > 0 {
            sampler.predict_into(
                &mut rng,
                &mut forecast[slot * horizon..(slot + 1) * horizon],
            );
        }
        slot += 1;
    }
    Ok(ChainOutput {
        running,
        traces,
        forecast,
    })
}

//! Particle Gibbs with ancestor sampling (Lindsten, Jordan and Schön 2014): an exact
//! sampler of the path `x_0 .. x_n` under a nonlinear observation (a range-bearing
//! radar), with no linearisation in the target distribution.

use nalgebra::{SMatrix, SVector};
use rand::{Rng, RngExt};
use track_core::{
    FilterOutput, Fix, Gaussian, LinearGaussian, Linearisation, Observation, SmallCholesky,
    Smoothed, StepModels, filter_nonlinear_steps, smooth_nonlinear_steps, standard_normal,
};

use crate::sampler::{Parameter, Propagator, Sampler};
use crate::{Error, Result};

mod noise;

/// `ln(2π)`.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// The default [`ParticleSettings::path_move_inflation`].
pub const DEFAULT_PATH_MOVE_INFLATION: f64 = 1.0;

/// How the particles of step `k` are proposed from their ancestors at `k - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Proposal {
    /// From the dynamics, `x_k ~ N(T x_{k-1}, Q)` (the bootstrap filter): weights are the
    /// likelihood of the fix (the default: where the process noise over one interval is
    /// small against the radar's, as for the paper's target, it mixes as well as the
    /// linearised proposal at a quarter of its cost, `tests/particle_mixing.rs`).
    #[default]
    Bootstrap,
    /// From the EKF update of `N(T x_{k-1}, Q)` with the fix `y_k` (linearised at
    /// `T x_{k-1}`), weighted by the exact `p(y_k | x_k) p(x_k | x_{k-1}) / q(x_k)`: the
    /// linearisation only shapes the proposal, never the target. Worth its cost when the
    /// process noise over one interval is large against the radar's.
    Linearised,
}

/// The settings of [`ParticleGibbs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleSettings {
    /// The number of particles `N` (>= 2), the reference path included.
    pub particles: usize,
    /// Ancestor sampling (the default): the reference path's ancestor at each step is
    /// redrawn, which breaks the path degeneracy of plain particle Gibbs near `x_0`.
    pub ancestor_sampling: bool,
    /// The proposal.
    pub proposal: Proposal,
    /// The spread of the proposal of `x_0`: the UKF smoother's `x_0 | y_{1:n}` with its
    /// covariance times this factor (>= 1; weighted by `N(x_0; m0, P0) / q(x_0)`). `None`
    /// proposes `x_0` from its prior `N(m0, P0)`, which leaves few particles where the
    /// posterior is when the fixes are much more precise than the prior.
    pub initial_inflation: Option<f64>,
    /// An independence Metropolis-Hastings move of the whole path after every sweep,
    /// proposed from the UKF filter's backward (RTS) kernels with their covariances times
    /// this factor (>= 1) and accepted with the exact nonlinear posterior's ratio (see
    /// [`ParticleGibbs`], "The joint path move"). `None` is PGAS alone. Where the process
    /// noise over one interval is small against the posterior's spread, PGAS alone
    /// barely moves `x_0` (its ancestor-sampling weights `N(x'_k; T x_{k-1}^j, Q)` pick
    /// the reference's own lineage); this move shifts the whole path at once.
    pub path_move_inflation: Option<f64>,
}

impl Default for ParticleSettings {
    /// 64 particles, ancestor sampling, the bootstrap proposal, `x_0` proposed from the
    /// UKF smoother with twice its covariance, the joint path move with the UKF backward
    /// kernels unwidened (factor 1, the best measured mixing, `tests/close_pass_calibration.rs`).
    fn default() -> Self {
        Self {
            particles: 64,
            ancestor_sampling: true,
            proposal: Proposal::Bootstrap,
            initial_inflation: Some(2.0),
            path_move_inflation: Some(DEFAULT_PATH_MOVE_INFLATION),
        }
    }
}

/// Particle Gibbs with ancestor sampling (PGAS) for the path of the target's network
/// with linear-Gaussian dynamics and a nonlinear observation `y_k = h(x_k) + v_k`: each
/// [`Sampler::step`] is one conditional SMC sweep, a Markov kernel that leaves the exact
/// posterior `p(x_{0:n} | y_{1:n})` invariant for any number of particles `N >= 2`.
///
/// # Math
///
/// With the reference path `x'_{0:n}` kept as particle `N`:
///
/// ```text
/// k = 0:  x_0^i ~ q_0 (i < N),  x_0^N = x'_0,  w_0^i ∝ N(x_0^i; m0, P0) / q_0(x_0^i)
/// k >= 1: a_k^i ~ Cat(w_{k-1})                                  (i < N)
///         a_k^N ~ Cat(w_{k-1}^j N(x'_k; T x_{k-1}^j, Q))        (ancestor sampling)
///         x_k^i ~ q(· | x_{k-1}^{a_k^i}, y_k) (i < N),  x_k^N = x'_k
///         w_k^i ∝ p(y_k | x_k^i) N(x_k^i; T x_{k-1}^{a_k^i}, Q) / q(x_k^i | ...)
/// new reference: b ~ Cat(w_n), traced back through the ancestors
/// p(y_k | x) = N(y_k ⊖ h(x); 0, R)    (observed components only; bearing wrapped)
/// ```
///
/// `q_0` is the UKF smoother's `x_0 | y_{1:n}` with an inflated covariance
/// ([`ParticleSettings::initial_inflation`]) or the prior; either way the weights make the
/// kernel exact, the choice only decides how many particles start where the posterior is.
///
/// The likelihood of a bearing takes the wrapped residual in `(-π, π]`, i.e. the nearest
/// branch of the wrapped normal density: exact up to a relative `exp(-π² / (2 σ_θ²))`
/// (below 1e-300 for the 0.02 rad of a radar, 3e-9 at σ_θ = 0.5 rad).
///
/// ## The joint path move
///
/// With [`ParticleSettings::path_move_inflation`] set, every sweep is followed by an
/// independence Metropolis-Hastings move of the whole path (Tierney 1994): `x* ~ q`, the
/// UKF's backward kernels (the joint Gaussian whose marginals are the unscented RTS
/// smoother's, covariances times the factor), accepted with probability
///
/// ```text
/// min(1, π(x*) q(x) / (π(x) q(x*))),  π(x) = N(x_0; m0, P0) Π_k N(x_k; T x_{k-1}, Q) p(y_k | x_k)
/// ```
///
/// the exact nonlinear posterior (unnormalised): the linearisation only shapes the
/// proposal. Each of the two kernels leaves the posterior invariant, so their composition
/// does. The move is what shifts the track as a whole: where `Q` over one interval is small
/// against the posterior's spread, PGAS alone moves `x_0` at about 0.01 ESS per sweep on a
/// 30-step pass, with the move at 0.7 (`tests/close_pass_calibration.rs`).
///
/// The first sweep has no reference: it is a plain particle filter whose drawn path
/// starts the chain. Without ancestor sampling the kernel is plain particle Gibbs
/// (Andrieu, Doucet and Holenstein 2010), valid but slow to move `x_0`
/// (`tests/particle_mixing.rs` measures both).
///
/// # References
///
/// F. Lindsten, M. I. Jordan and T. B. Schön, "Particle Gibbs with ancestor sampling",
/// JMLR 15, 2014; C. Andrieu, A. Doucet and R. Holenstein, "Particle Markov chain Monte
/// Carlo methods", JRSS B 72(3), 2010.
#[derive(Debug, Clone)]
pub struct ParticleGibbs<O, const S: usize, const MD: usize, const M: usize> {
    /// The dynamics of every step (one interval), or with per-step models
    /// ([`ParticleGibbs::with_step_models`]) those of the forecast.
    dynamics: LinearGaussian<f64, S, MD>,
    /// Per-step dynamics (irregular intervals): `steps[k-1]` carries `x_{k-1}` to `x_k`;
    /// `None` when every step is `dynamics`.
    steps: Option<Vec<LinearGaussian<f64, S, MD>>>,
    /// Per step with `steps`: the factor of `Q_k` and `ln det Q_k` (empty otherwise).
    step_q: Vec<(SmallCholesky<f64, S>, f64)>,
    observation: O,
    prior: Gaussian<f64, S>,
    fixes: Vec<Fix<f64, M>>,
    settings: ParticleSettings,
    q_chol: SmallCholesky<f64, S>,
    q_ln_det: f64,
    p0_chol: SmallCholesky<f64, S>,
    p0_ln_det: f64,
    /// The proposal of `x_0`: its mean, the factor of its covariance and `ln det`, or
    /// `None` for the prior.
    initial: Option<(SVector<f64, S>, SmallCholesky<f64, S>, f64)>,
    /// Per step: the factor of `R` over the observed components (lost ones masked to a
    /// unit, uncorrelated row) and `ln det` of the observed block.
    r_chol: Vec<(SmallCholesky<f64, M>, f64)>,
    /// The joint path move's proposal, `None` when it is off or the UKF could not run.
    backward: Option<BackwardKernels<S>>,
    /// Joint path moves proposed and accepted so far.
    moves: (u64, u64),
    propagator: Propagator<S>,
    path: Vec<SVector<f64, S>>,
    has_reference: bool,
    /// `particles[k * N + i]`.
    particles: Vec<SVector<f64, S>>,
    /// `ancestors[k * N + i]` (k >= 1).
    ancestors: Vec<usize>,
    log_w: Vec<f64>,
    w: Vec<f64>,
    scratch: Vec<f64>,
    /// The learned noise levels and the fixes' weights ([`ParticleGibbs::with_noise`]),
    /// `None` when the noise is known and the fixes Gaussian.
    noise: Option<noise::PathNoise<S, MD, M>>,
}

/// The factor of `r` over the observed components of `fix` (lost ones masked to a unit,
/// uncorrelated row) and `ln det` of the observed block.
fn masked_chol<const M: usize>(
    r: &SMatrix<f64, M, M>,
    fix: &Fix<f64, M>,
    step: usize,
) -> Result<(SmallCholesky<f64, M>, f64)> {
    let mut rm = *r;
    let obs = fix.observed();
    for j in 0..M {
        if !obs[j] {
            rm.row_mut(j).fill(0.0);
            rm.column_mut(j).fill(0.0);
            rm[(j, j)] = 1.0;
        }
    }
    let ch = SmallCholesky::new(&rm).ok_or(Error::NotPositiveDefinite {
        matrix: "measurement covariance R",
        step: Some(step),
    })?;
    let ld = ch.ln_determinant();
    Ok((ch, ld))
}

/// The dynamics of each step of a path: `steps[k-1]` when given, else `forecast` for
/// every step (as [`StepModels`] for `&LinearGaussian`, so the regular case runs the
/// same arithmetic).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PathModels<'a, const S: usize, const MD: usize> {
    forecast: &'a LinearGaussian<f64, S, MD>,
    steps: Option<&'a [LinearGaussian<f64, S, MD>]>,
}

impl<const S: usize, const MD: usize> StepModels<f64, S, MD> for PathModels<'_, S, MD> {
    #[inline]
    fn at(&self, k: usize) -> &LinearGaussian<f64, S, MD> {
        match self.steps {
            None => self.forecast,
            Some(v) => &v[k - 1],
        }
    }

    fn steps(&self) -> Option<usize> {
        self.steps.map(<[_]>::len)
    }
}

/// The factors of every step's `Q_k` and their `ln det`.
fn step_factors<const S: usize, const MD: usize>(
    steps: &[LinearGaussian<f64, S, MD>],
) -> Result<Vec<(SmallCholesky<f64, S>, f64)>> {
    steps
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let ch = SmallCholesky::new(m.process_cov()).ok_or(Error::NotPositiveDefinite {
                matrix: "process covariance Q_k (particle Gibbs weighs by its density)",
                step: Some(i + 1),
            })?;
            let ld = ch.ln_determinant();
            Ok((ch, ld))
        })
        .collect()
}

/// The UKF's batch run over the step models (`None` where it fails, e.g. at range zero).
fn ukf_filter<O: Observation<f64, S, M>, const S: usize, const MD: usize, const M: usize>(
    models: &PathModels<'_, S, MD>,
    observation: &O,
    prior: &Gaussian<f64, S>,
    fixes: &[Fix<f64, M>],
) -> Option<FilterOutput<f64, S>> {
    let mut out = FilterOutput::with_capacity(fixes.len());
    filter_nonlinear_steps(
        models,
        observation,
        Linearisation::default(),
        prior,
        fixes,
        &mut out,
    )
    .ok()?;
    Some(out)
}

impl<O: Observation<f64, S, M>, const S: usize, const MD: usize, const M: usize>
    ParticleGibbs<O, S, MD, M>
{
    /// A sampler of `x_{0:n} | y_{1:n}` for the dynamics of `dynamics` (its `T` and `Q`;
    /// its own observation is not used), observed through `observation`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidSetting`] for fewer than 2 particles; [`Error::NotPositiveDefinite`]
    /// for a singular process noise `Q` (its density weighs the particles) or a
    /// measurement noise `R` that is not positive definite; the prior's checks
    /// ([`Error::Core`]); [`Error::Core`] with [`track_core::Error::EmptySequence`] for no
    /// fixes.
    pub fn new(
        dynamics: LinearGaussian<f64, S, MD>,
        observation: O,
        prior: Gaussian<f64, S>,
        fixes: Vec<Fix<f64, M>>,
        settings: ParticleSettings,
    ) -> Result<Self> {
        Self::build(dynamics, None, observation, prior, fixes, settings)
    }

    /// A sampler with one dynamics model per step (irregular intervals, a timestamped
    /// log): `steps[k-1]` carries `x_{k-1}` to `x_k` (its `T_k` and `Q_k`, e.g. the exact
    /// discretisation over the interval `t_k - t_{k-1}` by
    /// [`track_core::IrregularModel::models_for_times`]); `forecast` is the model of the
    /// forecast steps after `x_n`. Everything [`ParticleGibbs::new`] does holds with `T`
    /// and `Q` read per step: the particles' transitions, the ancestor-sampling weights
    /// `w_{k-1}^j N(x'_k; T_k x_{k-1}^j, Q_k)`, the UKF behind the proposals of `x_0`
    /// and of the joint path move (run over the same per-step models), and with
    /// [`ParticleGibbs::with_noise`] the learned `q` of `Q_k = q Q1_k` (the white-noise
    /// `Q_k` of every interval is linear in the intensity, so one `q` scales them all).
    ///
    /// # Errors
    ///
    /// As [`ParticleGibbs::new`] ([`Error::NotPositiveDefinite`] with the step for a
    /// singular `Q_k`), and [`Error::Core`] with [`track_core::Error::DimensionMismatch`]
    /// when the number of step models is not the number of fixes.
    pub fn with_step_models(
        steps: Vec<LinearGaussian<f64, S, MD>>,
        forecast: LinearGaussian<f64, S, MD>,
        observation: O,
        prior: Gaussian<f64, S>,
        fixes: Vec<Fix<f64, M>>,
        settings: ParticleSettings,
    ) -> Result<Self> {
        if steps.len() != fixes.len() {
            return Err(track_core::Error::DimensionMismatch {
                what: "per-step models (one per fix)",
                expected: fixes.len(),
                found: steps.len(),
            }
            .into());
        }
        Self::build(forecast, Some(steps), observation, prior, fixes, settings)
    }

    fn build(
        dynamics: LinearGaussian<f64, S, MD>,
        steps: Option<Vec<LinearGaussian<f64, S, MD>>>,
        observation: O,
        prior: Gaussian<f64, S>,
        fixes: Vec<Fix<f64, M>>,
        settings: ParticleSettings,
    ) -> Result<Self> {
        if settings.particles < 2 {
            return Err(Error::InvalidSetting {
                name: "particles",
                value: settings.particles,
                reason: "particle Gibbs needs at least 2 particles (one is the reference)",
            });
        }
        if fixes.is_empty() {
            return Err(track_core::Error::EmptySequence { what: "fixes" }.into());
        }
        prior.validate()?;
        if let Some(i) = fixes
            .iter()
            .position(|f| (0..M).any(|j| f.get(j).is_some_and(|v| !v.is_finite())))
        {
            return Err(track_core::Error::NonFinite {
                what: "fix",
                index: i + 1,
            }
            .into());
        }
        let q_chol =
            SmallCholesky::new(dynamics.process_cov()).ok_or(Error::NotPositiveDefinite {
                matrix: "process covariance Q (particle Gibbs weighs by its density)",
                step: None,
            })?;
        let q_ln_det = q_chol.ln_determinant();
        let step_q = match &steps {
            None => Vec::new(),
            Some(v) => step_factors(v)?,
        };
        let r = *observation.noise_cov();
        let mut r_chol = Vec::with_capacity(fixes.len());
        for (i, fix) in fixes.iter().enumerate() {
            r_chol.push(masked_chol(&r, fix, i + 1)?);
        }
        let n = fixes.len();
        let np = settings.particles;
        let p0_chol = SmallCholesky::new(&prior.cov).ok_or(Error::NotPositiveDefinite {
            matrix: "prior covariance P0 (particle Gibbs weighs by its density)",
            step: None,
        })?;
        let models = PathModels {
            forecast: &dynamics,
            steps: steps.as_deref(),
        };
        let initial = match settings.initial_inflation {
            None => None,
            Some(c) => {
                if !(c.is_finite() && c >= 1.0) {
                    return Err(track_core::Error::InvalidParameter {
                        name: "initial_inflation",
                        value: c,
                        reason: "must be finite and >= 1",
                    }
                    .into());
                }
                // Where the UKF cannot run (range zero on the way), the prior is used.
                ukf_filter(&models, &observation, &prior, &fixes)
                    .and_then(|out| {
                        let mut s = Smoothed::with_capacity(n);
                        smooth_nonlinear_steps(&models, Linearisation::default(), &out, &mut s)
                            .ok()?;
                        Some(s)
                    })
                    .and_then(|s| {
                        let g = s.states[0];
                        SmallCholesky::new(&(g.cov * c)).map(|ch| {
                            let ld = ch.ln_determinant();
                            (g.mean, ch, ld)
                        })
                    })
            }
        };
        let backward = match settings.path_move_inflation {
            None => None,
            Some(c) => {
                if !(c.is_finite() && c >= 1.0) {
                    return Err(track_core::Error::InvalidParameter {
                        name: "path_move_inflation",
                        value: c,
                        reason: "must be finite and >= 1",
                    }
                    .into());
                }
                // Where the UKF cannot run (range zero on the way), PGAS runs alone.
                ukf_filter(&models, &observation, &prior, &fixes)
                    .and_then(|out| BackwardKernels::new(&models, &prior, &out.filtered, c))
            }
        };
        Ok(Self {
            backward,
            moves: (0, 0),
            propagator: Propagator::new(&dynamics),
            p0_ln_det: p0_chol.ln_determinant(),
            p0_chol,
            initial,
            dynamics,
            steps,
            step_q,
            observation,
            prior,
            fixes,
            settings,
            q_chol,
            q_ln_det,
            r_chol,
            path: vec![prior.mean; n + 1],
            has_reference: false,
            particles: vec![SVector::zeros(); (n + 1) * np],
            ancestors: vec![0; (n + 1) * np],
            log_w: vec![0.0; np],
            w: vec![0.0; np],
            scratch: vec![0.0; np],
            noise: None,
        })
    }

    /// The step models of the path: the per-step ones, or `dynamics` for every step.
    fn models(&self) -> PathModels<'_, S, MD> {
        PathModels {
            forecast: &self.dynamics,
            steps: self.steps.as_deref(),
        }
    }

    /// `T_k`, the transition into step `k` (1-based).
    #[inline]
    fn transition_at(&self, k: usize) -> &SMatrix<f64, S, S> {
        match &self.steps {
            None => self.dynamics.transition(),
            Some(v) => v[k - 1].transition(),
        }
    }

    /// The factor of `Q_k` and `ln det Q_k` of the transition into step `k` (1-based).
    #[inline]
    fn q_at(&self, k: usize) -> (&SmallCholesky<f64, S>, f64) {
        // `step_q` is empty without per-step models.
        match self.step_q.get(k.wrapping_sub(1)) {
            Some((ch, ld)) => (ch, *ld),
            None => (&self.q_chol, self.q_ln_det),
        }
    }

    /// Whether the sampler runs over per-step models ([`Self::with_step_models`]).
    pub fn has_step_models(&self) -> bool {
        self.steps.is_some()
    }

    /// The settings.
    pub fn settings(&self) -> &ParticleSettings {
        &self.settings
    }

    /// Whether the joint path move runs: asked for, and its UKF proposal could be formed
    /// (it cannot where the UKF meets range zero; PGAS then runs alone, still exact).
    pub fn path_move_active(&self) -> bool {
        self.backward.is_some()
    }

    /// The joint path moves `(proposed, accepted)` so far (both zero when it is off).
    pub fn path_moves(&self) -> (u64, u64) {
        self.moves
    }

    /// `ln p(x_{0:n}, y_{1:n})` up to a constant: the exact unnormalised posterior of a
    /// path of `n + 1` states (prior, transitions and the nonlinear likelihood; `-∞`
    /// where `h` is undefined).
    fn log_target(&self, path: &[SVector<f64, S>]) -> f64 {
        let mut l = -0.5 * self.p0_chol.mahalanobis(&(path[0] - self.prior.mean));
        for k in 1..path.len() {
            l += self.log_transition(k, &path[k], &path[k - 1])
                + self.fix_log_likelihood(k, &path[k]);
        }
        l
    }

    /// The independence Metropolis-Hastings move of the whole path from the backward
    /// kernels (a no-op when they are off).
    fn path_move<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        let Some(bk) = &self.backward else {
            return;
        };
        let n = self.fixes.len();
        let mut proposal = vec![SVector::<f64, S>::zeros(); n + 1];
        let log_q_new = bk.draw(&mut proposal, rng);
        let log_q_old = bk.log_density(&self.path);
        let log_ratio =
            self.log_target(&proposal) - log_q_new - (self.log_target(&self.path) - log_q_old);
        self.moves.0 += 1;
        // u in (0, 1]: ln u <= log_ratio accepts; NaN or -∞ (range zero) rejects.
        let u = 1.0 - rng.random::<f64>();
        if u.ln() <= log_ratio {
            self.path = proposal;
            self.moves.1 += 1;
        }
    }

    /// Starts the chain from `path` (`x_0 .. x_n`) as the reference instead of a first
    /// unconditional sweep.
    ///
    /// # Errors
    ///
    /// [`Error::Core`] with [`track_core::Error::DimensionMismatch`] for a path of the
    /// wrong length.
    pub fn set_reference(&mut self, path: &[SVector<f64, S>]) -> Result<()> {
        if path.len() != self.path.len() {
            return Err(track_core::Error::DimensionMismatch {
                what: "reference path",
                expected: self.path.len(),
                found: path.len(),
            }
            .into());
        }
        self.path.copy_from_slice(path);
        self.has_reference = true;
        Ok(())
    }

    /// The exact log-likelihood `ln p(y_k | x)` of fix `k` (1-based), `-∞` where `h` is
    /// undefined (range zero); `None` for a `k` outside `1..=n`.
    pub fn log_likelihood(&self, k: usize, x: &SVector<f64, S>) -> Option<f64> {
        if k == 0 || k > self.fixes.len() {
            return None;
        }
        Some(self.fix_log_likelihood(k, x))
    }

    /// [`ParticleGibbs::log_likelihood`] for a `k` in `1..=n`.
    fn fix_log_likelihood(&self, k: usize, x: &SVector<f64, S>) -> f64 {
        let fix = &self.fixes[k - 1];
        let observed = fix.observed_count();
        if observed == 0 {
            return 0.0;
        }
        let Ok(y_hat) = self.observation.measure(x) else {
            return f64::NEG_INFINITY;
        };
        let mut nu = self.observation.residual(fix.value(), &y_hat);
        let obs = fix.observed();
        for j in 0..M {
            if !obs[j] {
                nu[j] = 0.0;
            }
        }
        let (ch, ld) = &self.r_chol[k - 1];
        -0.5 * (observed as f64 * LN_2PI + ld + ch.mahalanobis(&nu))
    }

    /// `ln N(x_0; m0, P0) - ln q(x_0)` (zero for the prior proposal).
    fn log_initial_weight(&self, x: &SVector<f64, S>) -> f64 {
        match &self.initial {
            None => 0.0,
            Some((m, ch, ld)) => {
                let lp = -0.5 * (self.p0_ln_det + self.p0_chol.mahalanobis(&(x - self.prior.mean)));
                let lq = -0.5 * (ld + ch.mahalanobis(&(x - m)));
                lp - lq
            }
        }
    }

    /// `ln N(x; T_k prev, Q_k)` of the transition into step `k`.
    #[inline]
    fn log_transition(&self, k: usize, x: &SVector<f64, S>, prev: &SVector<f64, S>) -> f64 {
        let d = x - self.transition_at(k) * prev;
        let (ch, ld) = self.q_at(k);
        -0.5 * (S as f64 * LN_2PI + ld + ch.mahalanobis(&d))
    }

    /// Draws `x_k` from the proposal given the ancestor, with `ln q(x_k)` (or `None` for
    /// the bootstrap, whose ratio to the transition is 1).
    fn propose<R: Rng + ?Sized>(
        &self,
        k: usize,
        prev: &SVector<f64, S>,
        rng: &mut R,
    ) -> (SVector<f64, S>, Option<f64>) {
        let z = standard_normal::<f64, S, R>(rng);
        let mean = self.transition_at(k) * prev;
        if self.settings.proposal == Proposal::Linearised {
            let predicted = Gaussian {
                mean,
                cov: *self.models().at(k).process_cov(),
            };
            // The EKF posterior of this one step; where it cannot be formed (range zero at
            // the predicted mean, a singular result) the bootstrap proposal is used for
            // this particle, which is equally valid.
            if let Some(u) = self.step_update(k, &predicted)
                && let Some(ch) = SmallCholesky::new(&u.cov)
            {
                let x = u.mean + ch.l() * z;
                let log_q = -0.5 * (S as f64 * LN_2PI + ch.ln_determinant() + z.norm_squared());
                return (x, Some(log_q));
            }
        }
        (mean + self.q_at(k).0.l() * z, None)
    }

    /// One conditional SMC sweep (an unconditional one when there is no reference yet)
    /// and the draw of the new reference.
    fn sweep<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        let np = self.settings.particles;
        let n = self.fixes.len();
        let conditional = self.has_reference;
        let free = if conditional { np - 1 } else { np };
        // k = 0.
        for i in 0..free {
            let z = standard_normal::<f64, S, R>(rng);
            self.particles[i] = match &self.initial {
                Some((m, ch, _)) => m + ch.l() * z,
                None => self.prior.mean + self.p0_chol.l() * z,
            };
        }
        if conditional {
            self.particles[np - 1] = self.path[0];
        }
        for i in 0..np {
            self.log_w[i] = self.log_initial_weight(&self.particles[i]);
        }
        if !normalise(&self.log_w, &mut self.w) {
            return Err(Error::ParticlesDegenerate { step: 0 });
        }
        for k in 1..=n {
            let (p0, c0) = ((k - 1) * np, k * np);
            // Ancestors of the free particles: multinomial from w_{k-1}.
            cumulative(&self.w, &mut self.scratch);
            for i in 0..free {
                self.ancestors[k * np + i] = pick(&self.scratch, rng.random::<f64>());
            }
            if conditional {
                let x_ref = self.path[k];
                let a = if self.settings.ancestor_sampling {
                    // w_{k-1}^j N(x'_k; T x_{k-1}^j, Q): the log weights plus the
                    // transition's quadratic part (its constant cancels).
                    let (t, q_chol) = (*self.transition_at(k), *self.q_at(k).0);
                    for j in 0..np {
                        let d = x_ref - t * self.particles[p0 + j];
                        self.scratch[j] = self.log_w[j] - 0.5 * q_chol.mahalanobis(&d);
                    }
                    // w_{k-1} has served the free particles' ancestors: its buffer
                    // takes the ancestor-sampling probabilities.
                    if normalise(&self.scratch, &mut self.w) {
                        cumulative(&self.w, &mut self.scratch);
                        pick(&self.scratch, rng.random::<f64>())
                    } else {
                        np - 1
                    }
                } else {
                    np - 1
                };
                self.ancestors[k * np + np - 1] = a;
                self.particles[c0 + np - 1] = x_ref;
            }
            // Propagate and weigh.
            for i in 0..np {
                let a = self.ancestors[k * np + i];
                let anc = self.particles[p0 + a];
                let (x, log_q) = if i < free {
                    self.propose(k, &anc, rng)
                } else {
                    (self.particles[c0 + i], None)
                };
                self.particles[c0 + i] = x;
                let ll = self.fix_log_likelihood(k, &x);
                self.log_w[i] = match (self.settings.proposal, log_q, i < free) {
                    // Proposed from the dynamics: the ratio is 1.
                    (_, None, true) => ll,
                    (_, Some(lq), _) => ll + self.log_transition(k, &x, &anc) - lq,
                    // The reference particle: its weight under the proposal it would have
                    // had from its ancestor.
                    (Proposal::Bootstrap, None, false) => ll,
                    (_, None, false) => {
                        ll + self.log_transition(k, &x, &anc)
                            - self.log_proposal_density(k, &anc, &x)
                    }
                };
            }
            if !normalise(&self.log_w, &mut self.w) {
                return Err(Error::ParticlesDegenerate { step: k });
            }
        }
        // The new reference: b ~ Cat(w_n), traced back.
        cumulative(&self.w, &mut self.scratch);
        let mut b = pick(&self.scratch, rng.random::<f64>());
        for k in (0..=n).rev() {
            self.path[k] = self.particles[k * np + b];
            if k > 0 {
                b = self.ancestors[k * np + b];
            }
        }
        self.has_reference = true;
        Ok(())
    }

    /// `ln q(x | prev, y_k)` of the linearised proposal (the reference particle's), or the
    /// transition's when the proposal falls back to the bootstrap at `prev`.
    fn log_proposal_density(&self, k: usize, prev: &SVector<f64, S>, x: &SVector<f64, S>) -> f64 {
        let mean = self.transition_at(k) * prev;
        let predicted = Gaussian {
            mean,
            cov: *self.models().at(k).process_cov(),
        };
        if let Some(u) = self.step_update(k, &predicted)
            && let Some(ch) = SmallCholesky::new(&u.cov)
        {
            let d = x - u.mean;
            return -0.5 * (S as f64 * LN_2PI + ch.ln_determinant() + ch.mahalanobis(&d));
        }
        self.log_transition(k, x, prev)
    }
}

/// The linearised joint posterior of the path as a product of backward kernels, the
/// proposal of the joint path move:
///
/// ```text
/// q(x_{0:n}) = N(x_n; m_n, c P_n) · Π_{k<n} N(x_k; m_k + G_k (x_{k+1} - T m_k), c B_k)
/// G_k = P_k Tᵀ (T P_k Tᵀ + Q)⁻¹,   B_k = P_k - G_k (T P_k Tᵀ + Q) G_kᵀ
/// ```
///
/// (`T` and `Q` those of the transition out of `x_k`, `T_{k+1}` and `Q_{k+1}` with
/// per-step models)
///
/// with `(m_k, P_k)` the UKF's filtered beliefs (`k = 0`: the prior) and `c` the
/// inflation: for `c = 1` the joint Gaussian whose marginals are the unscented RTS
/// smoother's (Rauch, Tung and Striebel 1965; backward simulation as in Frühwirth-Schnatter
/// 1994, Carter and Kohn 1994, with the linearisation only in `m_k, P_k`).
#[derive(Debug, Clone)]
struct BackwardKernels<const S: usize> {
    /// `(m_n, factor of c P_n, ln det)`.
    last: (SVector<f64, S>, SmallCholesky<f64, S>, f64),
    /// Per `k < n`.
    kernels: Vec<Kernel<S>>,
}

/// One backward kernel `N(x_k; o_k + G_k x_{k+1}, c B_k)`.
#[derive(Debug, Clone)]
struct Kernel<const S: usize> {
    /// `G_k`.
    gain: SMatrix<f64, S, S>,
    /// `o_k = m_k - G_k T m_k`.
    offset: SVector<f64, S>,
    /// The factor of `c B_k`.
    chol: SmallCholesky<f64, S>,
    /// `ln det(c B_k)`.
    ln_det: f64,
}

impl<const S: usize> BackwardKernels<S> {
    /// `None` where a covariance is not positive definite.
    fn new<const MD: usize, Ms: StepModels<f64, S, MD>>(
        models: &Ms,
        prior: &Gaussian<f64, S>,
        filtered: &[Gaussian<f64, S>],
        c: f64,
    ) -> Option<Self> {
        let belief = |k: usize| if k == 0 { prior } else { &filtered[k - 1] };
        let n = filtered.len();
        let mut kernels = Vec::with_capacity(n);
        for k in 0..n {
            // The transition out of x_k, into step k + 1.
            let (t, q) = (
                models.at(k + 1).transition(),
                models.at(k + 1).process_cov(),
            );
            let f = belief(k);
            let pred = t * f.cov * t.transpose() + q;
            let pred_chol = SmallCholesky::new(&pred)?;
            // G = P Tᵀ pred⁻¹ = (pred⁻¹ T P)ᵀ.
            let g = pred_chol.solve(&(t * f.cov)).transpose();
            let b = f.cov - g * pred * g.transpose();
            let b = (b + b.transpose()) * (0.5 * c);
            let ch = SmallCholesky::new(&b)?;
            let ld = ch.ln_determinant();
            kernels.push(Kernel {
                gain: g,
                offset: f.mean - g * t * f.mean,
                chol: ch,
                ln_det: ld,
            });
        }
        let f = belief(n);
        let ch = SmallCholesky::new(&(f.cov * c))?;
        let ld = ch.ln_determinant();
        Some(Self {
            last: (f.mean, ch, ld),
            kernels,
        })
    }

    /// Draws a path into `out` (`n + 1` states); returns `ln q` up to the constant
    /// [`BackwardKernels::log_density`] drops too.
    fn draw<R: Rng + ?Sized>(&self, out: &mut [SVector<f64, S>], rng: &mut R) -> f64 {
        let n = self.kernels.len();
        let (m, ch, ld) = &self.last;
        let z = standard_normal::<f64, S, R>(rng);
        out[n] = m + ch.l() * z;
        let mut lq = -0.5 * (ld + z.norm_squared());
        for k in (0..n).rev() {
            let kn = &self.kernels[k];
            let z = standard_normal::<f64, S, R>(rng);
            out[k] = kn.offset + kn.gain * out[k + 1] + kn.chol.l() * z;
            lq -= 0.5 * (kn.ln_det + z.norm_squared());
        }
        lq
    }

    /// `ln q(path)` up to a constant.
    fn log_density(&self, path: &[SVector<f64, S>]) -> f64 {
        let n = self.kernels.len();
        let (m, ch, ld) = &self.last;
        let mut lq = -0.5 * (ld + ch.mahalanobis(&(path[n] - m)));
        for (k, kn) in self.kernels.iter().enumerate() {
            let d = path[k] - kn.offset - kn.gain * path[k + 1];
            lq -= 0.5 * (kn.ln_det + kn.chol.mahalanobis(&d));
        }
        lq
    }
}

/// `w = exp(log_w - max) / Σ`; false when every weight is zero (or NaN).
fn normalise(log_w: &[f64], w: &mut [f64]) -> bool {
    let max = log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return false;
    }
    let mut sum = 0.0;
    for (o, l) in w.iter_mut().zip(log_w) {
        *o = (l - max).exp();
        sum += *o;
    }
    if !(sum.is_finite() && sum > 0.0) {
        return false;
    }
    for o in w.iter_mut() {
        *o /= sum;
    }
    true
}

/// Running sums of `w` into `c` (the last forced to 1).
fn cumulative(w: &[f64], c: &mut [f64]) {
    let mut s = 0.0;
    for (o, x) in c.iter_mut().zip(w) {
        s += x;
        *o = s;
    }
    if let Some(last) = c.last_mut() {
        *last = f64::INFINITY;
    }
}

/// The first index whose cumulative weight exceeds `u` in `[0, 1)`.
fn pick(c: &[f64], u: f64) -> usize {
    c.partition_point(|&x| x <= u).min(c.len() - 1)
}

impl<O: Observation<f64, S, M>, const S: usize, const MD: usize, const M: usize> Sampler<S>
    for ParticleGibbs<O, S, MD, M>
{
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        self.sweep(rng)?;
        self.path_move(rng);
        self.noise_step(rng)
    }

    fn path(&self) -> &[SVector<f64, S>] {
        &self.path
    }

    fn parameters(&self) -> &[Parameter] {
        self.noise.as_ref().map_or(&[], |n| &n.names)
    }

    fn parameter_values(&self) -> &[f64] {
        self.noise.as_ref().map_or(&[], |n| &n.values)
    }

    fn fix_weights(&self) -> &[f64] {
        self.noise.as_ref().map_or(&[], |n| &n.weights)
    }

    fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]) {
        if let Some(last) = self.path.last() {
            self.propagator.propagate_into(last, rng, out);
        }
    }
}

/// Runs [`ParticleGibbs`] chains from `proto` with `settings` (each chain a clone of
/// `proto`, with its own ChaCha stream; learned noise levels start dispersed by
/// [`ParticleGibbs::disperse_start`] with spread 0.5, drawn from that stream). The first sweep of a chain without a reference
/// is a plain particle filter's draw, not yet exact: give the chains a warm-up (a few
/// tens of sweeps suffice on the tested cases, `tests/particle_mixing.rs`).
///
/// # Errors
///
/// As [`crate::run_chains`] and [`Sampler::step`] ([`Error::ParticlesDegenerate`]).
pub fn run_particle_gibbs<O, const S: usize, const MD: usize, const M: usize>(
    proto: &ParticleGibbs<O, S, MD, M>,
    settings: &crate::RunSettings,
) -> Result<crate::Posterior<S>>
where
    O: Observation<f64, S, M> + Clone + Send + Sync,
{
    settings.validate()?;
    crate::run_chains(settings, |_, rng| {
        let mut s = proto.clone();
        // Learned noise levels start dispersed about the nominal ones (no draw otherwise).
        s.disperse_start(0.5, rng)?;
        Ok(s)
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use nalgebra::{Matrix4, Vector4};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use track_core::{ContinuousModel, NonlinearFilter, RangeBearing, simulate_observed};

    fn case() -> (
        LinearGaussian<f64, 4, 2>,
        RangeBearing<f64>,
        Gaussian<f64, 4>,
        Vec<Fix<f64, 2>>,
    ) {
        let c = ContinuousModel::<f64, 4>::viscous(0.05, 1.0).unwrap();
        let dynamics = LinearGaussian::position_radar(&c, 1.0, 1.0).unwrap();
        let radar = RangeBearing::new([0.0, 0.0], 5.0, 0.2).unwrap();
        let prior = Gaussian::new(
            Vector4::new(-60.0, 40.0, 10.0, 0.0),
            Matrix4::from_diagonal(&Vector4::new(400.0, 400.0, 4.0, 4.0)),
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let sim = simulate_observed(&&dynamics, &radar, &prior, 8, &mut rng).unwrap();
        (dynamics, radar, prior, sim.fixes)
    }

    /// The backward kernels' joint has the unscented RTS smoother's marginals times the
    /// inflation (the oracle: the library's URTS smoother, a different recursion), by the
    /// closed-form moments of the kernels' chain `mean_k = o_k + G_k mean_{k+1}`,
    /// `cov_k = c B_k + G_k cov_{k+1} G_kᵀ`. A wrong gain or a missing inflation of one
    /// term moves them by far more than the 1e-8 tolerance.
    #[test]
    fn backward_kernels_have_the_unscented_smoothers_marginals() {
        let (dynamics, radar, prior, fixes) = case();
        let f = NonlinearFilter::new(&dynamics, &radar, Linearisation::default()).unwrap();
        let out = f.filter(&prior, &fixes).unwrap();
        let smoothed = f.smooth(&out).unwrap();
        for c in [1.0, 1.7] {
            let bk = BackwardKernels::new(&&dynamics, &prior, &out.filtered, c).unwrap();
            let n = fixes.len();
            let mut mean = bk.last.0;
            let l = bk.last.1.l();
            let mut cov = l * l.transpose();
            for k in (0..=n).rev() {
                if k < n {
                    let kn = &bk.kernels[k];
                    let lb = kn.chol.l();
                    mean = kn.offset + kn.gain * mean;
                    cov = lb * lb.transpose() + kn.gain * cov * kn.gain.transpose();
                }
                let s = &smoothed.states[k];
                let scale = s.cov.abs().max();
                assert!((mean - s.mean).abs().max() < 1e-8 * s.mean.abs().max().max(1.0));
                assert!(
                    (cov - s.cov * c).abs().max() < 1e-8 * scale,
                    "k {k}, c {c}: {cov} vs {}",
                    s.cov * c
                );
                // Negative control: the uninflated smoother is caught at c = 1.7.
                if c > 1.0 {
                    assert!((cov - s.cov).abs().max() > 0.1 * scale);
                }
            }
        }
    }

    /// The density of a drawn path equals the log-density returned with the draw (the MH
    /// ratio uses both): a sign or factor slip in either breaks the equality.
    #[test]
    fn a_drawn_paths_density_is_the_one_returned_with_it() {
        let (dynamics, radar, prior, fixes) = case();
        let f = NonlinearFilter::new(&dynamics, &radar, Linearisation::default()).unwrap();
        let out = f.filter(&prior, &fixes).unwrap();
        let bk = BackwardKernels::new(&&dynamics, &prior, &out.filtered, 1.3).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut path = vec![SVector::<f64, 4>::zeros(); fixes.len() + 1];
        for _ in 0..20 {
            let lq = bk.draw(&mut path, &mut rng);
            let again = bk.log_density(&path);
            assert!(
                (lq - again).abs() < 1e-9 * lq.abs().max(1.0),
                "{lq} vs {again}"
            );
        }
    }
}

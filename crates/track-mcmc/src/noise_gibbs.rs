//! The noise-learning blocked Gibbs sampler: the path by FFBS given the current noise
//! model, then the noise levels (and the Student-t weights of the fixes) given the path.

use nalgebra::{Cholesky, Const, Matrix3, SMatrix, SVector, SymmetricEigen, Vector3};
use rand::{Rng, RngExt};
use rand_distr::{ChiSquared, Distribution, Gamma, StandardNormal};
use statrs::function::gamma::ln_gamma;
use track_core::{ContinuousModel, Discretisation, FilterOutput, Fix, LinearGaussian, psd_sqrt};

use crate::noise::{
    DegreesOfFreedom, FixNoise, GammaPrior, InverseGamma, InverseWishart, MeasurementNoise,
    NoiseSettings, ProcessNoise, Viscosity,
};
use crate::problem::{Models, StateSpace};
use crate::sampler::{Parameter, Sampler};
use crate::{BlockedGibbs, Error, Result};

/// Relative eigenvalue threshold below which a direction of a singular `Q1_k` is taken
/// as carrying no noise (its rank is the number of eigenvalues above it).
pub const RANK_TOL: f64 = 1e-12;

/// `W` with `Wᵀ W = Q1⁺` (the pseudo-inverse), and the rank of `Q1`: `|W w|²` is the
/// Mahalanobis quadratic form of a process-noise increment `w`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Whitener<const S: usize> {
    w: SMatrix<f64, S, S>,
    rank: usize,
}

impl<const S: usize> Whitener<S> {
    /// `W = L⁻¹` (`Q1 = L Lᵀ`, rank `S`) when `Q1` is positive definite, else
    /// `W = Λ_r^(-1/2) V_rᵀ` from the eigen-decomposition (computed once per model, never
    /// per sweep).
    fn new(q1: &SMatrix<f64, S, S>, step: usize) -> Result<Self> {
        let scale = q1.amax();
        if scale <= 0.0 || !scale.is_finite() {
            return Err(Error::ZeroProcessNoise { step });
        }
        if let Some(ch) = Cholesky::<f64, Const<S>>::new(*q1) {
            let l = ch.l();
            let min_diag = (0..S).map(|i| l[(i, i)]).fold(f64::INFINITY, f64::min);
            if min_diag * min_diag > RANK_TOL * scale
                && let Some(w) = l.solve_lower_triangular(&SMatrix::identity())
            {
                return Ok(Self { w, rank: S });
            }
        }
        let eig = SymmetricEigen::new(nalgebra::DMatrix::from_fn(S, S, |i, j| q1[(i, j)]));
        let max = eig.eigenvalues.amax();
        let mut w = SMatrix::<f64, S, S>::zeros();
        let mut rank = 0;
        for (j, &lambda) in eig.eigenvalues.iter().enumerate() {
            if lambda > RANK_TOL * max {
                rank += 1;
                let s = 1.0 / lambda.sqrt();
                for i in 0..S {
                    w[(j, i)] = eig.eigenvectors[(i, j)] * s;
                }
            }
        }
        Ok(Self { w, rank })
    }

    #[inline]
    fn quad(&self, v: &SVector<f64, S>) -> f64 {
        (self.w * v).norm_squared()
    }
}

/// The process-noise step: prior, whiteners (one, or one per step).
#[derive(Debug, Clone)]
struct ProcessStep<const S: usize> {
    prior: InverseGamma,
    whiteners: Vec<Whitener<S>>,
    /// `Σ_k rank(Q1_k)`.
    dims: f64,
    /// The whiteners are those of a viscosity before the current one: an accepted `g`
    /// changes every `Q1_k`, and the whiteners are recomputed only when `q`'s
    /// conditional is next needed (in carry mode the collapsed move draws `q`, and the
    /// inverse-gamma step, the only user, runs on fallback sweeps alone).
    stale: bool,
}

#[derive(Debug, Clone)]
enum MeasurementStep<const M: usize> {
    Known,
    /// `R = s² R1`; `unit` is `None` for `R1 = I` (the isotropic case: residuals'
    /// plain squared norms), else `R1` and its Cholesky factor.
    Isotropic {
        prior: InverseGamma,
        unit: Option<(SMatrix<f64, M, M>, Cholesky<f64, Const<M>>)>,
    },
    Full {
        prior: InverseWishart<M>,
    },
}

/// The state of the collapsed move: adaptation statistics, the frozen proposal, and
/// the proposal's model and filter buffers (allocated once).
#[derive(Debug, Clone)]
struct MarginalState<const S: usize, const M: usize> {
    /// Which of `(ln q, ln s², ln g)` the move draws.
    active: [bool; 3],
    dims: usize,
    adapt: usize,
    sweeps: usize,
    count: usize,
    mean: Vector3<f64>,
    m2: Matrix3<f64>,
    /// `(μ, L)` of the frozen independence proposal.
    frozen: Option<(Vector3<f64>, Matrix3<f64>)>,
    /// The random walk's square root.
    walk: Matrix3<f64>,
    models: Vec<LinearGaussian<f64, S, M>>,
    filtered: FilterOutput<f64, S>,
    accepted: usize,
    proposed: usize,
    /// Whether the move alone changes the step models between sweeps (no Student-t
    /// weights, no inverse-Wishart `R`): then the filter and the backward factors of
    /// the current `θ` are carried from one sweep to the next, and the inverse-gamma
    /// steps of the moved parameters are left out (they would invalidate them).
    carry: bool,
    /// `ln π(θ)` of the current `θ` when the sampler's filter output and backward
    /// factors are those of the current step models (carry mode only).
    cached: Option<f64>,
    /// Set for one sweep when the proposal's filter failed numerically: that sweep runs
    /// the inverse-gamma steps of the moved parameters (the fallback), in carry mode too.
    fallback: bool,
}

/// Every `RANDOM_WALK_EVERY`-th proposal of the frozen move is the adapted random walk
/// instead of the independence proposal (a fixed systematic cycle of two kernels, each
/// leaving the target invariant).
///
/// In carry mode the collapsed move is the only move of the parameters it draws (and of
/// `g` always), and an independence proposal can reject for long stretches from a state
/// in the tail of its proposal: the random-walk sweeps always accept small enough steps,
/// so the chain cannot stop moving. The cycle depends on the sweep count only, never on
/// the chain's history, so the kernel after the adaptation is fixed.
const RANDOM_WALK_EVERY: usize = 5;

/// Degrees of freedom of the independence proposal.
const PROPOSAL_DOF: f64 = 5.0;

impl<const S: usize, const M: usize> MarginalState<S, M> {
    fn mask(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(
            f64::from(u8::from(self.active[0])),
            f64::from(u8::from(self.active[1])),
            f64::from(u8::from(self.active[2])),
        ))
    }

    fn theta(&self, v: [f64; 3]) -> Vector3<f64> {
        Vector3::from_fn(|i, _| if self.active[i] { v[i].ln() } else { 0.0 })
    }

    fn untheta(&self, t: &Vector3<f64>, v: [f64; 3]) -> [f64; 3] {
        core::array::from_fn(|i| if self.active[i] { t[i].exp() } else { v[i] })
    }

    /// A proposal and `ln g(θ) - ln g(θ')` (0 for the random walk).
    ///
    /// The factors `L` (the walk's and the frozen proposal's) are the lower Cholesky
    /// factors of the regularised covariance `M Σ M + (I - M)` (`M` the mask of the learned
    /// coordinates): block diagonal with a unit block on an unlearned coordinate, so `L` is
    /// invertible whether one or both coordinates are learned, and `L z` with a masked `z`
    /// leaves an unlearned coordinate at 0.
    ///
    /// # Errors
    ///
    /// [`Error::MoveNotEvaluable`] when the proposal density cannot be evaluated (a
    /// singular factor): the move must not reject silently.
    fn propose<R: Rng + ?Sized>(
        &self,
        theta: &Vector3<f64>,
        rng: &mut R,
    ) -> Result<(Vector3<f64>, f64)> {
        // The third normal only when g is learned: the draws of (q, s²) alone are those
        // of the two-coordinate move.
        let z0: f64 = StandardNormal.sample(rng);
        let z1: f64 = StandardNormal.sample(rng);
        let z2: f64 = if self.active[2] {
            StandardNormal.sample(rng)
        } else {
            0.0
        };
        let z = self.mask() * Vector3::new(z0, z1, z2);
        match &self.frozen {
            None => Ok((theta + self.walk * z, 0.0)),
            Some(_) if (self.sweeps + 1).is_multiple_of(RANDOM_WALK_EVERY) => {
                Ok((theta + self.walk * z, 0.0))
            }
            Some((mu, l)) => {
                let g = ChiSquared::new(PROPOSAL_DOF).map_or(PROPOSAL_DOF, |c| c.sample(rng));
                let prop = mu + l * z * (PROPOSAL_DOF / g).sqrt();
                let ln_g = |x: &Vector3<f64>| -> f64 {
                    let d = l
                        .solve_lower_triangular(&(self.mask() * (x - mu)))
                        .map_or(f64::NAN, |v| v.norm_squared());
                    -0.5 * (PROPOSAL_DOF + self.dims as f64) * (1.0 + d / PROPOSAL_DOF).ln()
                };
                let ratio = ln_g(theta) - ln_g(&prop);
                if !ratio.is_finite() {
                    return Err(Error::MoveNotEvaluable {
                        mv: "collapsed (q, s², g)",
                        what: "proposal density ratio",
                        value: ratio,
                        proposal: self.sweeps + 1,
                    });
                }
                Ok((prop, ratio))
            }
        }
    }

    fn record(&mut self, accepted: bool, theta: &Vector3<f64>) {
        self.sweeps += 1;
        if self.frozen.is_some() || self.sweeps > self.adapt {
            self.proposed += 1;
            self.accepted += usize::from(accepted);
            return;
        }
        if self.sweeps == self.adapt / 4 {
            self.count = 0;
            self.mean = Vector3::zeros();
            self.m2 = Matrix3::zeros();
        }
        self.count += 1;
        let d = theta - self.mean;
        self.mean += d / self.count as f64;
        self.m2 += d * (theta - self.mean).transpose();
        if self.count >= 20 {
            let cov = self.m2 / (self.count - 1) as f64;
            let m = self.mask();
            let reg = m * cov * m + Matrix3::identity() * 1e-8 + (Matrix3::identity() - m);
            if let Some(ch) = Cholesky::new(reg) {
                // Not masked: an unlearned coordinate keeps its unit diagonal, so the
                // frozen proposal's density can be evaluated (`propose`).
                let l = ch.l();
                if self.sweeps == self.adapt {
                    self.frozen = Some((self.mean, l));
                } else {
                    self.walk = l * (2.38 / (self.dims as f64).sqrt());
                }
            }
        }
    }
}

/// The learned viscosity: its prior, each base model's interval and noise scale, and the
/// base models at a proposed `g` (filled per proposal, swapped in on acceptance).
#[derive(Debug, Clone)]
struct ViscosityStep<const S: usize, const M: usize> {
    prior: GammaPrior,
    /// `(D_k, c_k)` of each base model: `T_k = T(g, D_k)`, `Q_k = c_k Q1(g, D_k)` with
    /// `Q1` the unit-intensity viscous covariance.
    intervals: Vec<(f64, f64)>,
    /// `(D, c)` of the forecast model.
    forecast: (f64, f64),
    proposal_base: Vec<LinearGaussian<f64, S, M>>,
    /// For each base model, the first base model equal to it with the same `(D, c)`
    /// (bit for bit): its proposal is a copy of that one's, so a proposal of `g`
    /// discretises and validates each distinct model once, not once per step (a log
    /// repeats a few intervals). Base models equal at construction stay equal: they only
    /// change by a swap with the proposal models, filled this way.
    first_equal: Vec<usize>,
}

/// [`ViscosityStep::first_equal`] of `base` with `intervals`.
fn first_equal_models<const S: usize, const M: usize>(
    base: &[LinearGaussian<f64, S, M>],
    intervals: &[(f64, f64)],
) -> Vec<usize> {
    let mut seen: std::collections::HashMap<(u64, u64), Vec<usize>> =
        std::collections::HashMap::new();
    let mut out = Vec::with_capacity(base.len());
    for (i, (m, &(dt, c))) in base.iter().zip(intervals).enumerate() {
        let candidates = seen.entry((dt.to_bits(), c.to_bits())).or_default();
        match candidates.iter().find(|&&j| base[j] == *m) {
            Some(&j) => out.push(j),
            None => {
                candidates.push(i);
                out.push(i);
            }
        }
    }
    out
}

/// `(D, c)` such that `model`'s transition and process covariance are those of the
/// viscous model at viscosity `g0` over the interval `D`, its `Q` scaled by `c`:
/// `T_22 = e^{-g0 D}` gives `D`, the closed form at `(g0, D)` is then checked entry by
/// entry (relative 1e-9).
fn viscous_interval<const S: usize, const M: usize>(
    model: &LinearGaussian<f64, S, M>,
    g0: f64,
) -> Result<(f64, f64)> {
    let not_viscous = |value: f64| Error::InvalidParameter {
        name: "viscosity reference",
        value,
        reason: "learning g needs the problem's models to be the 4-state viscous model \
                 (ContinuousModel::viscous) discretised at this viscosity",
    };
    if S != 4 {
        return Err(not_viscous(g0));
    }
    let t = model.transition();
    let b = t[(2, 2)];
    if !(b > 0.0 && b < 1.0) {
        return Err(not_viscous(g0));
    }
    let dt = -b.ln() / g0;
    let d = viscous_dynamics::<S>(g0, dt, 1.0).map_err(|_| not_viscous(g0))?;
    let q = model.process_cov();
    let c = q[(2, 2)] / d.process_cov[(2, 2)];
    let close = |a: f64, e: f64, scale: f64| (a - e).abs() <= 1e-9 * scale.max(f64::MIN_POSITIVE);
    let t_scale = t.amax().max(1.0);
    let q_scale = q.amax();
    for i in 0..S {
        for j in 0..S {
            if !close(t[(i, j)], d.transition[(i, j)], t_scale)
                || !close(q[(i, j)], c * d.process_cov[(i, j)], q_scale)
            {
                return Err(not_viscous(g0));
            }
        }
    }
    Ok((dt, c))
}

/// `T(g, D)` and `c Q1(g, D)` of the viscous model (closed form), as `S x S` matrices
/// (`S = 4`, checked by [`viscous_interval`]).
fn viscous_dynamics<const S: usize>(g: f64, dt: f64, c: f64) -> Result<Discretisation<f64, S>> {
    let d = ContinuousModel::<f64, 4>::viscous(g, 1.0)?.discretise(dt)?;
    Ok(Discretisation {
        transition: SMatrix::from_fn(|i, j| d.transition[(i, j)]),
        process_cov: SMatrix::from_fn(|i, j| c * d.process_cov[(i, j)]),
    })
}

#[derive(Debug, Clone)]
struct StudentStep {
    dof: DegreesOfFreedom,
    accepted: usize,
    proposed: usize,
}

/// Blocked Gibbs with learned noise levels and Student-t fixes, over a [`StateSpace`].
///
/// One [`Sampler::step`] is, in order:
///
/// 1. the step models under the current noise draw, overwritten in place in a buffer
///    allocated once (`Q_k = q Q1_k`, `R_k = s² I / w_k`, or `R / w_k`, or the
///    problem's `R_k / w_k`), and [`BlockedGibbs::refresh`]'s forward filter and backward
///    factors under them; with the collapsed move ([`crate::MarginalMove`]), first the
///    move of `(ln q, ln s²)` on the Kalman likelihood, and the factors of the value it
///    keeps (in its carry mode the current value's filter and factors are those of the
///    previous sweep, and a rejection leaves the factors as they are);
/// 2. the path `x_{0:n}` by FFBS, an exact draw given the noise;
/// 3. `q | x` (inverse gamma), if learned (in carry mode only during the adaptation);
/// 4. `s² | x, w` (inverse gamma) or `R | x, w` (inverse Wishart, the lost components of
///    partial fixes imputed first), if learned (`s²` as `q` in carry mode);
/// 5. the weights `w_k | x, R, ν` of the observed fixes (gamma), with Student-t fixes;
/// 6. (before 5) `ν | x, R` by random-walk Metropolis on `ln ν` with the weights
///    integrated out (the Student-t likelihood of the residuals), if learned, so that
///    `(ν, w)` is one block (one pass over the fixes computes their quadratic forms
///    and the likelihood terms of both the current and the proposed `ν`);
/// 7. the weights of the wholly lost fixes from their prior `Gamma(ν/2, ν/2)`.
///
/// With nothing learned and Gaussian fixes ([`NoiseSettings::known`]) a step is exactly
/// [`BlockedGibbs`]'s (same draws, bit for bit). The posterior predictive propagates the
/// current `x_n` with the current `q`: the planner's scenarios carry the uncertainty of
/// the process noise.
///
/// Known control inputs ([`StateSpace::with_inputs`]) enter every step: the forward
/// filter of the FFBS draw and of the collapsed moves (of `(q, s²)` and of `g`)
/// predicts `T_k m + b_k`, the residuals of the `q` step are `x_k - T_k x_{k-1} - b_k`,
/// and the forecast adds `b_{n+h}`. With the viscosity learned the effects `b_k` are
/// held as given (a command's effect `B u_k` computed at the reference `g`).
///
/// # Math
///
/// ```text
/// x_0 ~ N(m0, P0),  x_k = T_k x_{k-1} + b_k + φ_k,  φ_k ~ N(0, q Q1_k)   (b_k = 0 without inputs)
/// y_k = C x_k + ε_k,  ε_k ~ N(0, R / w_k),  R = s² I (or full),  w_k ~ Gamma(ν/2, rate ν/2)
/// q ~ IG(a_q, b_q),  s² ~ IG(a_s, b_s)  (or R ~ IW(ν_R, Ψ)),  ν ~ Gamma(a_ν, b_ν)
///
/// q | x      ~ IG(a_q + ½ Σ_k rank(Q1_k),  b_q + ½ Σ_k d_kᵀ Q1_k⁺ d_k),  d_k = x_k - T_k x_{k-1} - b_k
/// s² | x, w  ~ IG(a_s + ½ Σ_k m_k,  b_s + ½ Σ_k w_k Σ_{j observed} (y_kj - (C x_k)_j)²)
/// R | x, w   ~ IW(ν_R + K,  Ψ + Σ_k w_k e_k e_kᵀ)     (K fixes with an observed component;
///              e_k = y_k - C x_k, its lost components drawn from N(μ_{mis|obs}, Σ_{mis|obs} / w_k))
/// w_k | x, R ~ Gamma((ν + m_k)/2,  rate (ν + e_k,oᵀ R_oo⁻¹ e_k,o)/2)   (m_k observed components)
/// ln ν:  propose ln ν' = ln ν + σ z, accept with probability min(1, π(ν') ν' / (π(ν) ν)),
///        π(ν) = p(ν) Π_{k observed} t_ν(e_k,o; 0, R_oo)
///        ln t_ν = ln Γ((ν+m_k)/2) - ln Γ(ν/2) - (m_k/2) ln(νπ) - ½ ln|R_oo| - ((ν+m_k)/2) ln(1 + d_k/ν)
///        d_k = e_k,oᵀ R_oo⁻¹ e_k,o
/// ```
///
/// # References
///
/// C. K. Carter and R. Kohn, "On Gibbs sampling for state space models", Biometrika
/// 81(3), 1994 (FFBS with conditionally Gaussian noise); K. L. Lange, R. J. A. Little,
/// J. M. G. Taylor, "Robust statistical modeling using the t distribution", JASA 84,
/// 1989 (the scale mixture); J. Geweke, "Bayesian treatment of the independent Student-t
/// linear model", J. Applied Econometrics 8, 1993 (the Gibbs steps of the weights and of
/// `ν`); D. A. van Dyk and T. Park, "Partially collapsed Gibbs samplers", JASA 103, 2008
/// (integrating the lost fixes' weights and components out of the steps that do not need
/// them).
#[derive(Debug, Clone)]
pub struct NoiseGibbs<const S: usize, const M: usize> {
    blocked: BlockedGibbs<S, M>,
    /// Whether anything changes between sweeps (else the cached FFBS factors are used).
    dynamic: bool,
    process: Option<ProcessStep<S>>,
    measurement: MeasurementStep<M>,
    student: Option<StudentStep>,
    viscosity: Option<ViscosityStep<S, M>>,
    /// The current viscosity (1/s; 0 when it is not learned).
    g: f64,
    marginal: Option<MarginalState<S, M>>,
    /// The base models: `Q = Q1_k` (or the problem's `Q_k` when known), `R = I`
    /// (isotropic) or the problem's `R_k`; one, or one per step.
    base: Vec<LinearGaussian<f64, S, M>>,
    /// The current step models (`1` or `n`), overwritten every sweep.
    current: Vec<LinearGaussian<f64, S, M>>,
    /// The forecast dynamics: `T` and `sqrt(Q1)` of the forecast model.
    forecast_transition: SMatrix<f64, S, S>,
    forecast_sqrt: SMatrix<f64, S, S>,
    /// Observed components per fix.
    observed: Vec<usize>,
    /// `pattern_counts[m]`: the number of fixes with `m` observed components, `m = 0..=M`.
    pattern_counts: Vec<usize>,
    q: f64,
    s2: f64,
    r: SMatrix<f64, M, M>,
    nu: f64,
    weights: Vec<f64>,
    /// `e_k,oᵀ R_oo⁻¹ e_k,o` of each fix (scratch of the weight step).
    quad: Vec<f64>,
    /// `|y_k - C x_k|²` over the observed components of each fix under the current path
    /// (isotropic `R`: computed once per sweep, shared by the `s²` step and the weights).
    resid_sq: Vec<f64>,
    names: Vec<Parameter>,
    values: Vec<f64>,
    /// Test oracle: fill the step models by the former clone-based construction.
    #[cfg(test)]
    fill_by_cloning: bool,
    /// Test oracle: each proposal of `g` rebuilds every step's model (the code before
    /// [`ViscosityStep::first_equal`]).
    #[cfg(test)]
    rebuild_every_step: bool,
}

impl<const S: usize, const M: usize> NoiseGibbs<S, M> {
    /// A sampler over `problem` learning what `settings` says. The chain starts at the
    /// problem's nominal noise (`q = reference`, `s²` the mean diagonal of its `R`, the
    /// given `R`, `ν` its initial value, all weights 1).
    ///
    /// # Errors
    ///
    /// The errors of [`NoiseSettings::validate`]; [`Error::ZeroProcessNoise`] when `q` is
    /// learned and some `Q_k` is zero; the errors of [`BlockedGibbs::new`].
    pub fn new(problem: StateSpace<S, M>, settings: &NoiseSettings<M>) -> Result<Self> {
        settings.validate()?;
        let n = problem.len();
        let (models, forecast): (Vec<LinearGaussian<f64, S, M>>, LinearGaussian<f64, S, M>) =
            match &problem.models {
                Models::Constant(m) => (vec![m.clone()], m.clone()),
                Models::PerStep { steps, forecast } => (steps.clone(), forecast.clone()),
            };
        let nominal_r = *models[0].obs_cov();
        let nominal_s2 = nominal_r.trace() / M.max(1) as f64;
        // tr(R1⁻¹ R) / M: the level of the problem's R relative to a user's shape R1.
        let nominal_scaled = match &settings.measurement {
            MeasurementNoise::Scaled { unit, .. } => {
                spd_cholesky(unit, "unit measurement covariance R1")?
                    .solve(&nominal_r)
                    .trace()
                    / M.max(1) as f64
            }
            _ => nominal_s2,
        };

        let (process, q, q_unit) = match settings.process {
            ProcessNoise::Known => (None, 1.0, 1.0),
            ProcessNoise::Learned { prior, reference } => {
                let prior = match prior {
                    Some(p) => p,
                    None => InverseGamma::centred_on(reference)?,
                };
                let unit = 1.0 / reference;
                let mut whiteners = Vec::with_capacity(models.len());
                for (i, m) in models.iter().enumerate() {
                    whiteners.push(Whitener::new(&(m.process_cov() * unit), i + 1)?);
                }
                let dims = if whiteners.len() == 1 {
                    (whiteners[0].rank * n) as f64
                } else {
                    whiteners.iter().map(|w| w.rank as f64).sum()
                };
                (
                    Some(ProcessStep {
                        prior,
                        whiteners,
                        dims,
                        stale: false,
                    }),
                    reference,
                    unit,
                )
            }
        };
        let (measurement, r_base): (MeasurementStep<M>, Option<SMatrix<f64, M, M>>) =
            match settings.measurement {
                MeasurementNoise::Known => (MeasurementStep::Known, None),
                MeasurementNoise::Isotropic { prior } => (
                    MeasurementStep::Isotropic {
                        prior: match prior {
                            Some(p) => p,
                            None => InverseGamma::centred_on(nominal_s2)?,
                        },
                        unit: None,
                    },
                    Some(SMatrix::identity()),
                ),
                MeasurementNoise::Scaled { unit, prior } => {
                    let chol = spd_cholesky(&unit, "unit measurement covariance R1")?;
                    (
                        MeasurementStep::Isotropic {
                            prior: match prior {
                                Some(p) => p,
                                None => InverseGamma::centred_on(nominal_scaled)?,
                            },
                            unit: Some((unit, chol)),
                        },
                        Some(unit),
                    )
                }
                MeasurementNoise::PerComponent { .. } => {
                    return Err(Error::InvalidSetting {
                        name: "measurement",
                        value: 0,
                        reason: "the blocked noise sampler learns an isotropic, scaled or full \
                                 R; a diagonal R learned component by component \
                                 (PerComponent) is particle Gibbs's",
                    });
                }
                MeasurementNoise::Full { prior } => (
                    MeasurementStep::Full {
                        prior: match prior {
                            Some(p) => p,
                            None => InverseWishart::centred_on(&nominal_r)?,
                        },
                    },
                    None,
                ),
            };
        let (student, nu) = match settings.fixes {
            FixNoise::Gaussian => (None, f64::INFINITY),
            FixNoise::StudentT(dof) => {
                let nu = match dof {
                    DegreesOfFreedom::Fixed(nu) => nu,
                    DegreesOfFreedom::Learned { initial, .. } => initial,
                };
                (
                    Some(StudentStep {
                        dof,
                        accepted: 0,
                        proposed: 0,
                    }),
                    nu,
                )
            }
        };
        let rebase = |m: &LinearGaussian<f64, S, M>| -> Result<LinearGaussian<f64, S, M>> {
            let m = match r_base {
                Some(r) => m.with_obs_cov(r)?,
                None => m.clone(),
            };
            Ok(m.with_noise_scales(q_unit, 1.0)?)
        };
        let base = models.iter().map(rebase).collect::<Result<Vec<_>>>()?;
        let forecast_base = rebase(&forecast)?;
        let viscosity = match settings.viscosity {
            Viscosity::Known => None,
            Viscosity::Learned { prior, reference } => {
                let intervals = base
                    .iter()
                    .map(|m| viscous_interval(m, reference))
                    .collect::<Result<Vec<_>>>()?;
                Some(ViscosityStep {
                    prior: prior.unwrap_or(GammaPrior {
                        shape: 2.0,
                        rate: 2.0 / reference,
                    }),
                    first_equal: first_equal_models(&base, &intervals),
                    intervals,
                    forecast: viscous_interval(&forecast_base, reference)?,
                    proposal_base: base.clone(),
                })
            }
        };
        let g = match settings.viscosity {
            Viscosity::Learned { reference, .. } => reference,
            Viscosity::Known => 0.0,
        };
        let dynamic = viscosity.is_some()
            || process.is_some()
            || !matches!(measurement, MeasurementStep::Known)
            || student.is_some();
        let per_step = base.len() > 1 || student.is_some();
        let current = if per_step {
            (0..n)
                .map(|k| base[k.min(base.len() - 1)].clone())
                .collect()
        } else {
            base.clone()
        };
        let observed: Vec<usize> = problem.fixes.iter().map(Fix::observed_count).collect();
        let mut pattern_counts = vec![0usize; M + 1];
        for &m in &observed {
            pattern_counts[m] += 1;
        }
        let mut names = Vec::new();
        if process.is_some() {
            names.push(Parameter::ProcessIntensity);
        }
        match measurement {
            MeasurementStep::Known => {}
            MeasurementStep::Isotropic { .. } => names.push(Parameter::MeasurementVariance),
            MeasurementStep::Full { .. } => {
                for row in 0..M {
                    for col in row..M {
                        names.push(Parameter::ObsCov { row, col });
                    }
                }
            }
        }
        if viscosity.is_some() {
            names.push(Parameter::Viscosity);
        }
        if matches!(
            student,
            Some(StudentStep {
                dof: DegreesOfFreedom::Learned { .. },
                ..
            })
        ) {
            names.push(Parameter::DegreesOfFreedom);
        }
        let forecast_transition = *forecast_base.transition();
        let forecast_sqrt = psd_sqrt(forecast_base.process_cov());
        let active = [
            process.is_some(),
            matches!(measurement, MeasurementStep::Isotropic { .. }),
            viscosity.is_some(),
        ];
        let dims = active.iter().map(|&a| usize::from(a)).sum();
        let marginal = match settings.marginal {
            Some(mm) if dims > 0 => {
                let walk = Matrix3::from_diagonal(&Vector3::new(
                    if active[0] { 0.3 } else { 0.0 },
                    if active[1] { 0.3 } else { 0.0 },
                    if active[2] { 0.1 } else { 0.0 },
                ));
                Some(MarginalState {
                    active,
                    dims,
                    adapt: mm.adapt,
                    sweeps: 0,
                    count: 0,
                    mean: Vector3::zeros(),
                    m2: Matrix3::zeros(),
                    frozen: None,
                    walk,
                    models: current.clone(),
                    filtered: FilterOutput::with_capacity(n),
                    accepted: 0,
                    proposed: 0,
                    carry: student.is_none()
                        && !matches!(measurement, MeasurementStep::Full { .. }),
                    cached: None,
                    fallback: false,
                })
            }
            _ => None,
        };
        let mut s = Self {
            blocked: BlockedGibbs::new(problem)?,
            marginal,
            dynamic,
            process,
            measurement,
            student,
            viscosity,
            g,
            base,
            current,
            forecast_transition,
            forecast_sqrt,
            observed,
            pattern_counts,
            q,
            s2: nominal_scaled,
            r: nominal_r,
            nu,
            weights: if settings.fixes == FixNoise::Gaussian {
                Vec::new()
            } else {
                vec![1.0; n]
            },
            quad: vec![0.0; n],
            resid_sq: vec![0.0; n],
            values: vec![0.0; names.len()],
            names,
            #[cfg(test)]
            fill_by_cloning: false,
            #[cfg(test)]
            rebuild_every_step: false,
        };
        s.record_values();
        Ok(s)
    }

    /// Moves the starting noise levels by independent log-normal factors `exp(z)`,
    /// `z ~ N(0, spread²)` (over-dispersed starts for R-hat); the path is drawn by the
    /// first step.
    pub fn disperse_start<R: Rng + ?Sized>(&mut self, spread: f64, rng: &mut R) {
        let mut factor = || -> f64 {
            let z: f64 = StandardNormal.sample(rng);
            (spread * z).exp()
        };
        if self.process.is_some() {
            self.q *= factor();
        }
        match self.measurement {
            MeasurementStep::Known => {}
            MeasurementStep::Isotropic { .. } => self.s2 *= factor(),
            MeasurementStep::Full { .. } => self.r *= factor(),
        }
        if let Some(StudentStep {
            dof: DegreesOfFreedom::Learned { .. },
            ..
        }) = self.student
        {
            self.nu *= factor();
        }
        if self.viscosity.is_some() {
            // g stays finite and positive, where the closed form and the whiteners cannot
            // fail (the forecast's discretisation, the only other failure, comes first in
            // `accept_viscosity`); should they, the chain keeps its reference start.
            let g = self.g * factor();
            self.viscous_proposal_base(g, true)
                .and_then(|()| self.accept_viscosity(g))
                .ok();
        }
        self.invalidate();
        self.record_values();
    }

    /// Sets the current noise levels (the next step draws the path under them).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a non-positive or non-finite value.
    pub fn set_noise(&mut self, q: f64, s2: f64) -> Result<()> {
        for (name, v) in [("process intensity q", q), ("measurement variance s2", s2)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite and > 0",
                });
            }
        }
        self.q = q;
        self.s2 = s2;
        self.invalidate();
        self.record_values();
        Ok(())
    }

    /// Forgets the carried filter and factors (the noise levels were set from outside).
    fn invalidate(&mut self) {
        if let Some(mm) = self.marginal.as_mut() {
            mm.cached = None;
        }
    }

    /// The problem being sampled.
    pub fn problem(&self) -> &StateSpace<S, M> {
        self.blocked.problem()
    }

    /// The current process-noise intensity `q` (`Q_k = q Q1_k`).
    pub fn process_intensity(&self) -> f64 {
        self.q
    }

    /// The current measurement variance `s²` (isotropic `R`).
    pub fn measurement_variance(&self) -> f64 {
        self.s2
    }

    /// The current full measurement covariance (`R` learned in full; the problem's `R`
    /// otherwise).
    pub fn obs_cov(&self) -> &SMatrix<f64, M, M> {
        &self.r
    }

    /// The current degrees of freedom (infinite for Gaussian fixes).
    pub fn degrees_of_freedom(&self) -> f64 {
        self.nu
    }

    /// The acceptance rate of the Metropolis step of `ν` so far (`None` when `ν` is not
    /// learned or no step ran).
    pub fn dof_acceptance(&self) -> Option<f64> {
        match &self.student {
            Some(st) if st.proposed > 0 => Some(st.accepted as f64 / st.proposed as f64),
            _ => None,
        }
    }

    /// The acceptance rate of the collapsed move of `(q, s²)` after its adaptation
    /// (`None` without the move or before any post-adaptation sweep).
    pub fn marginal_acceptance(&self) -> Option<f64> {
        match &self.marginal {
            Some(m) if m.proposed > 0 => Some(m.accepted as f64 / m.proposed as f64),
            _ => None,
        }
    }

    /// The number of adaptation sweeps of the collapsed move (0 without it).
    pub fn adaptation_sweeps(&self) -> usize {
        self.marginal.as_ref().map_or(0, |m| m.adapt)
    }

    /// Lengthens the collapsed move's adaptation to at least `sweeps` (a move with
    /// `adapt = 0`, the fixed random walk, stays as it is), before the first step.
    /// [`run_noise`] adapts over half of the warm-up: the frozen proposal is fitted to more
    /// draws and accepts more often.
    pub fn extend_adaptation(&mut self, sweeps: usize) {
        if let Some(mm) = self.marginal.as_mut()
            && mm.adapt > 0
            && mm.sweeps == 0
        {
            mm.adapt = mm.adapt.max(sweeps);
        }
    }

    /// The full conditional of `q` given a path `x_0 .. x_n` (`None` when `q` is not
    /// learned or the path has the wrong length): see the type's `# Math`.
    pub fn process_conditional(&self, path: &[SVector<f64, S>]) -> Option<InverseGamma> {
        let p = self.process.as_ref()?;
        if path.len() != self.observed.len() + 1 {
            return None;
        }
        let mut ss = 0.0;
        for k in 1..path.len() {
            let t = self.base[(k - 1).min(self.base.len() - 1)].transition();
            let mut d = path[k];
            d -= t * path[k - 1];
            if let Some(b) = self.blocked.problem().input(k) {
                d -= b;
            }
            let i = (k - 1).min(p.whiteners.len() - 1);
            ss += if p.stale {
                // Not refreshed since g changed (a `&self` caller): this step's whitener
                // from its current base model, as `refresh_whiteners` would compute it.
                Whitener::new(self.base[i].process_cov(), i + 1)
                    .ok()?
                    .quad(&d)
            } else {
                p.whiteners[i].quad(&d)
            };
        }
        Some(p.prior.posterior(p.dims, ss))
    }

    /// The full conditional of `s²` given a path and the current weights (`None` unless
    /// `R = s² I` is learned and the path has the right length).
    pub fn measurement_conditional(&self, path: &[SVector<f64, S>]) -> Option<InverseGamma> {
        let MeasurementStep::Isotropic { prior, .. } = &self.measurement else {
            return None;
        };
        if path.len() != self.observed.len() + 1 {
            return None;
        }
        let fixes = &self.blocked.problem().fixes;
        let (mut count, mut ss) = (0.0, 0.0);
        for (i, fix) in fixes.iter().enumerate() {
            let m = self.observed[i];
            if m == 0 {
                continue;
            }
            let e = residual(&self.base[i.min(self.base.len() - 1)], fix, &path[i + 1]);
            count += m as f64;
            ss += self.weight(i) * self.unit_quad(&e, fix).ok()?;
        }
        Some(prior.posterior(count, ss))
    }

    /// `e_oᵀ (R1_oo)⁻¹ e_o` over the observed components of `fix` (`|e|²` for `R1 = I`:
    /// `e` is 0 on the lost components).
    #[inline]
    fn unit_quad(&self, e: &SVector<f64, M>, fix: &Fix<f64, M>) -> Result<f64> {
        match &self.measurement {
            MeasurementStep::Isotropic {
                unit: Some((r1, chol)),
                ..
            } => {
                if fix.observed_count() == M {
                    Ok(chol.solve(e).dot(e))
                } else {
                    masked_quad(r1, e, fix.observed())
                }
            }
            _ => Ok(e.norm_squared()),
        }
    }

    #[inline]
    fn weight(&self, i: usize) -> f64 {
        self.weights.get(i).copied().unwrap_or(1.0)
    }

    fn record_values(&mut self) {
        for (slot, p) in self.values.iter_mut().zip(&self.names) {
            *slot = match *p {
                Parameter::ProcessIntensity => self.q,
                Parameter::MeasurementVariance => self.s2,
                Parameter::ObsCov { row, col } => self.r[(row, col)],
                Parameter::DegreesOfFreedom => self.nu,
                Parameter::Viscosity => self.g,
                // NoiseGibbs names no parameter of a user's block.
                Parameter::Custom(_) => f64::NAN,
            };
        }
    }

    /// Overwrites `buf` with the step models under intensity `q` and variance `s2` (and
    /// the current `R`, weights).
    fn fill_models(&self, q: f64, s2: f64, buf: &mut [LinearGaussian<f64, S, M>]) -> Result<()> {
        self.fill_models_from(&self.base, q, s2, buf)
    }

    /// [`NoiseGibbs::fill_models`] from other base models (those at a proposed `g`).
    fn fill_models_from(
        &self,
        bases: &[LinearGaussian<f64, S, M>],
        q: f64,
        s2: f64,
        buf: &mut [LinearGaussian<f64, S, M>],
    ) -> Result<()> {
        #[cfg(test)]
        if self.fill_by_cloning {
            return tests::fill_models_by_cloning(self, q, s2, buf);
        }
        let q_scale = if self.process.is_some() { q } else { 1.0 };
        let r_full = match self.measurement {
            MeasurementStep::Full { .. } => Some(self.r),
            _ => None,
        };
        let r_unit = match self.measurement {
            MeasurementStep::Isotropic { .. } => s2,
            _ => 1.0,
        };
        if buf.len() == 1 {
            let m = match r_full {
                Some(r) => bases[0].with_obs_cov(r)?,
                None => bases[0].clone(),
            };
            buf[0] = m.with_noise_scales(q_scale, r_unit)?;
            return Ok(());
        }
        // Per-step buffers: every slot is a copy of its base model (allocated once, at
        // construction) whose T and C never change, so only Q and R are overwritten in
        // place, and Q only when q is learned (else it stays the base's, as copied). A
        // learned full R is validated once per sweep, in `r_source`.
        let r_source = match r_full {
            Some(r) => Some(bases[0].with_obs_cov(r)?),
            None => None,
        };
        let last = bases.len() - 1;
        for (i, slot) in buf.iter_mut().enumerate() {
            // A wholly lost fix's R is never used: keep its scale finite.
            let w = if self.observed[i] == 0 {
                1.0
            } else {
                self.weight(i).max(f64::MIN_POSITIVE)
            };
            let r_scale = (r_unit / w).min(f64::MAX);
            let base = &bases[i.min(last)];
            if self.viscosity.is_some() {
                // T_k follows g: copy the base's dynamics (and structure) first.
                slot.clone_from(base);
            }
            if self.process.is_some() {
                slot.set_process_cov_scaled(base, q_scale)?;
            }
            slot.set_obs_cov_scaled(r_source.as_ref().unwrap_or(base), r_scale)?;
        }
        Ok(())
    }

    /// Overwrites the current step models with the current noise draw and refreshes the
    /// FFBS factors under them; with the marginal move, first filters under the current
    /// and a proposed `(q, s²)` and keeps one by Metropolis-Hastings. In carry mode the
    /// current `θ`'s filter and factors come from the previous sweep, so the sweep runs
    /// one forward filter (the proposal's) and the backward pass only on acceptance.
    fn rebuild<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        let cached = self.marginal.as_ref().and_then(|m| m.cached);
        if cached.is_none() {
            let mut current = core::mem::take(&mut self.current);
            let filled = self.fill_models(self.q, self.s2, &mut current);
            self.current = current;
            filled?;
        }
        if self.marginal.is_none() {
            return if self.current.len() == 1 {
                self.blocked.refresh_with(&&self.current[0])
            } else {
                self.blocked.refresh_with(&self.current.as_slice())
            };
        }
        let changed = self.marginal_move(rng)?;
        if !changed {
            return Ok(());
        }
        let backward = if self.current.len() == 1 {
            self.blocked.backward_with(&&self.current[0])
        } else {
            self.blocked.backward_with(&self.current.as_slice())
        };
        if let Some(mm) = self.marginal.as_mut() {
            // A failed backward pass leaves no valid factors to carry.
            if backward.is_err() {
                mm.cached = None;
            }
        }
        backward
    }

    /// `ln p(y | θ, w) + ln p(θ)` with the Jacobian of `θ = (ln q, ln s²)`.
    fn ln_marginal_target(&self, q: f64, s2: f64, g: f64, log_likelihood: f64) -> f64 {
        let mut lp = log_likelihood;
        if let Some(v) = &self.viscosity {
            // ln p(g) + ln g: the prior and the Jacobian of θ = ln g.
            lp += v.prior.ln_density(g) + g.ln();
        }
        if let Some(p) = &self.process {
            lp += -p.prior.shape * q.ln() - p.prior.scale / q;
        }
        if let MeasurementStep::Isotropic { prior, .. } = &self.measurement {
            lp += -prior.shape * s2.ln() - prior.scale / s2;
        }
        lp
    }

    /// The collapsed move; `Ok(true)` when the backward factors must be recomputed
    /// (always, except in carry mode after a rejection).
    fn marginal_move<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<bool> {
        let Some(mut mm) = self.marginal.take() else {
            return Ok(true);
        };
        let result = self.marginal_move_with(&mut mm, rng);
        if result.is_err() {
            mm.cached = None;
        }
        self.marginal = Some(mm);
        result
    }

    fn marginal_move_with<R: Rng + ?Sized>(
        &mut self,
        mm: &mut MarginalState<S, M>,
        rng: &mut R,
    ) -> Result<bool> {
        // The filter under the current θ (its output serves the backward pass if the
        // proposal is rejected), or, in carry mode, the previous sweep's.
        let (lp, fresh) = match mm.cached {
            Some(lp) => (lp, false),
            None => {
                if self.current.len() == 1 {
                    self.blocked.refresh_filter(&&self.current[0])?;
                } else {
                    self.blocked.refresh_filter(&self.current.as_slice())?;
                }
                let ll = self.blocked.filter_output().log_likelihood;
                (self.ln_marginal_target(self.q, self.s2, self.g, ll), true)
            }
        };
        mm.fallback = false;
        let theta = mm.theta([self.q, self.s2, self.g]);
        let (proposal, log_q_ratio) = mm.propose(&theta, rng)?;
        let [q2, s22, g2] = mm.untheta(&proposal, [self.q, self.s2, self.g]);
        let mut buf = core::mem::take(&mut mm.models);
        let mut out = core::mem::take(&mut mm.filtered);
        let new_g = self.viscosity.is_some() && g2 != self.g;
        let filled = self
            .viscous_proposal_base(g2, new_g)
            .and_then(|()| match (&self.viscosity, new_g) {
                (Some(v), true) => self.fill_models_from(&v.proposal_base, q2, s22, &mut buf),
                _ => self.fill_models(q2, s22, &mut buf),
            })
            .and_then(|()| {
                if buf.len() == 1 {
                    self.blocked.filter_into(&&buf[0], &mut out)
                } else {
                    self.blocked.filter_into(&buf.as_slice(), &mut out)
                }
            });
        let (accepted, lp_new) = match filled {
            Ok(()) => {
                let lp2 = self.ln_marginal_target(q2, s22, g2, out.log_likelihood);
                let u: f64 = rng.random();
                let accepted = metropolis(
                    "collapsed (q, s², g)",
                    mm.sweeps + 1,
                    lp,
                    lp2,
                    log_q_ratio,
                    u,
                );
                (accepted, lp2)
            }
            // A proposal whose filter fails numerically (an extreme q or s²) has no
            // density to compare: the move is rejected and this sweep falls back to the
            // inverse-gamma steps, so the parameters still move.
            Err(_) => {
                mm.fallback = true;
                (Ok(false), lp)
            }
        };
        let accepted = match accepted {
            Ok(a) => a,
            Err(e) => {
                mm.models = buf;
                mm.filtered = out;
                return Err(e);
            }
        };
        if accepted {
            if new_g && let Err(e) = self.accept_viscosity(g2) {
                mm.models = buf;
                mm.filtered = out;
                return Err(e);
            }
            self.blocked.swap_filter(&mut out);
            core::mem::swap(&mut self.current, &mut buf);
            self.q = q2;
            self.s2 = s22;
        }
        mm.models = buf;
        mm.filtered = out;
        mm.record(accepted, &mm.theta([self.q, self.s2, self.g]));
        // Carry only once the proposal is frozen: during the adaptation the inverse-gamma
        // steps run too (they bring a dispersed start to the posterior fast, so the
        // frozen proposal is fitted to it). A fallback sweep's inverse-gamma steps change
        // the step models, so nothing is carried from it.
        let carry = mm.carry && mm.frozen.is_some() && !mm.fallback;
        mm.cached = carry.then_some(if accepted { lp_new } else { lp });
        Ok(accepted || fresh || !mm.carry)
    }

    /// Fills the viscosity's proposal base models at `g` (when `new_g`).
    fn viscous_proposal_base(&mut self, g: f64, new_g: bool) -> Result<()> {
        let Some(v) = self.viscosity.as_mut() else {
            return Ok(());
        };
        if !new_g {
            return Ok(());
        }
        #[cfg(test)]
        if self.rebuild_every_step {
            for ((slot, base), &(dt, c)) in
                v.proposal_base.iter_mut().zip(&self.base).zip(&v.intervals)
            {
                *slot = base.with_dynamics(&viscous_dynamics(g, dt, c)?)?;
            }
            return Ok(());
        }
        for i in 0..v.proposal_base.len() {
            let j = v.first_equal[i];
            if j == i {
                // In place: a base model's C and R never change (only T and Q follow g),
                // so the proposal model's are its base's, and the closed form written
                // over T and Q (validated by construction: `set_viscous_dynamics`) is,
                // bit for bit, `self.base[i].with_dynamics(&viscous_dynamics(g, dt, c)?)`
                // (the `rebuild_every_step` oracle).
                let (dt, c) = v.intervals[i];
                v.proposal_base[i].set_viscous_dynamics(g, 1.0, dt, c)?;
            } else {
                // j < i: filled above from a base model equal to this one, same (D, c).
                let (done, rest) = v.proposal_base.split_at_mut(i);
                rest[0].clone_from(&done[j]);
            }
        }
        Ok(())
    }

    /// Makes `g` (whose base models are in the proposal buffer) the current viscosity:
    /// the base models, the whiteners of `q`'s conditional and the forecast dynamics.
    fn accept_viscosity(&mut self, g: f64) -> Result<()> {
        let Some(v) = self.viscosity.as_mut() else {
            return Ok(());
        };
        let (dt, c) = v.forecast;
        let forecast = viscous_dynamics::<S>(g, dt, c)?;
        if let Some(p) = self.process.as_mut() {
            // Recomputed from the new base models when next needed
            // (`refresh_whiteners`): `Whitener::new` cannot fail on them (their `Q1_k` are
            // finite, and nonzero as the problem's were, checked at construction), so
            // deferring it changes no result and no error.
            p.stale = true;
        }
        core::mem::swap(&mut self.base, &mut v.proposal_base);
        self.forecast_transition = forecast.transition;
        self.forecast_sqrt = psd_sqrt(&forecast.process_cov);
        self.g = g;
        Ok(())
    }

    /// Recomputes the whiteners of `q`'s conditional from the current base models when an
    /// accepted `g` left them stale; the same numbers as computing them on acceptance.
    fn refresh_whiteners(&mut self) -> Result<()> {
        let Some(p) = self.process.as_mut() else {
            return Ok(());
        };
        if !p.stale {
            return Ok(());
        }
        #[cfg(test)]
        let rebuild = self.rebuild_every_step;
        #[cfg(not(test))]
        let rebuild = false;
        let n = p.whiteners.len().min(self.base.len());
        for i in 0..n {
            let j = self.viscosity.as_ref().map_or(i, |v| v.first_equal[i]);
            // An equal model (j < i, same Q_k) has the same whitener, computed above.
            p.whiteners[i] = if j == i || rebuild {
                Whitener::new(self.base[i].process_cov(), i + 1)?
            } else {
                p.whiteners[j]
            };
        }
        p.stale = false;
        Ok(())
    }

    /// Whether the inverse-gamma steps of `q` and `s²` run this sweep: always, except for
    /// the parameters the collapsed move draws in carry mode.
    fn gibbs_steps(&self) -> [bool; 2] {
        match &self.marginal {
            Some(mm) if mm.carry && mm.frozen.is_some() && !mm.fallback => {
                [!mm.active[0], !mm.active[1]]
            }
            _ => [true, true],
        }
    }

    /// The squared residuals of the observed components under the new path, when an
    /// isotropic `R` is learned (`s²` step) and read by the weights' step.
    fn fill_residuals(&mut self) -> Result<()> {
        if !matches!(self.measurement, MeasurementStep::Isotropic { .. })
            || (!self.gibbs_steps()[1] && self.student.is_none())
        {
            return Ok(());
        }
        let mut resid_sq = core::mem::take(&mut self.resid_sq);
        let path = self.blocked.path();
        let fixes = &self.blocked.problem().fixes;
        let last = self.base.len() - 1;
        let mut filled = Ok(());
        for (i, (fix, slot)) in fixes.iter().zip(resid_sq.iter_mut()).enumerate() {
            *slot = if self.observed[i] == 0 {
                0.0
            } else {
                let e = residual(&self.base[i.min(last)], fix, &path[i + 1]);
                match self.unit_quad(&e, fix) {
                    Ok(d) => d,
                    Err(err) => {
                        filled = Err(err);
                        break;
                    }
                }
            };
        }
        self.resid_sq = resid_sq;
        filled
    }

    fn step_process<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        if !self.gibbs_steps()[0] {
            return Ok(());
        }
        self.refresh_whiteners()?;
        if let Some(post) = self.process_conditional(self.blocked.path()) {
            self.q = post.sample(rng)?;
        }
        Ok(())
    }

    fn step_measurement<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        match &self.measurement {
            MeasurementStep::Known => {}
            MeasurementStep::Isotropic { .. } => {
                if !self.gibbs_steps()[1] {
                    return Ok(());
                }
                if let MeasurementStep::Isotropic { prior, .. } = &self.measurement {
                    let (mut count, mut ss) = (0.0, 0.0);
                    for (i, &e2) in self.resid_sq.iter().enumerate() {
                        let m = self.observed[i];
                        if m > 0 {
                            count += m as f64;
                            ss += self.weight(i) * e2;
                        }
                    }
                    self.s2 = prior.posterior(count, ss).sample(rng)?;
                }
            }
            MeasurementStep::Full { prior } => {
                let prior = *prior;
                let path = self.blocked.path();
                let fixes = &self.blocked.problem().fixes;
                let precision = spd_inverse(&self.r, "measurement covariance R")?;
                let mut psi = prior.scale;
                let mut count = 0.0;
                for (i, fix) in fixes.iter().enumerate() {
                    if self.observed[i] == 0 {
                        continue;
                    }
                    let w = self.weight(i);
                    let mut e = residual(&self.base[i.min(self.base.len() - 1)], fix, &path[i + 1]);
                    if self.observed[i] < M {
                        impute_lost(&mut e, fix.observed(), &precision, w, rng)?;
                    }
                    psi += e * e.transpose() * w;
                    count += 1.0;
                }
                let post = InverseWishart {
                    dof: prior.dof + count,
                    scale: (psi + psi.transpose()) * 0.5,
                };
                self.r = post.sample(rng)?;
            }
        }
        Ok(())
    }

    fn step_weights<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        let Some(student) = &self.student else {
            return Ok(());
        };
        let dof = student.dof;
        let path = self.blocked.path();
        let fixes = &self.blocked.problem().fixes;
        // The quadratic form e_oᵀ R_oo⁻¹ e_o of each observed fix under the current R.
        let full_chol = match self.measurement {
            MeasurementStep::Full { .. } => {
                Some(spd_cholesky(&self.r, "measurement covariance R")?)
            }
            _ => None,
        };
        // ν | x, R with the weights integrated out (the Student-t likelihood of the
        // residuals): the proposal first, so that the one pass over the fixes below
        // computes each quadratic form and both ν's data terms.
        let nu_move = match dof {
            DegreesOfFreedom::Learned { prior, step, .. } => {
                let z: f64 = StandardNormal.sample(rng);
                Some((prior, self.nu * (step * z).exp()))
            }
            DegreesOfFreedom::Fixed(_) => None,
        };
        let (nu, nu2) = (self.nu, nu_move.map_or(self.nu, |(_, p)| p));
        let (mut data, mut data2) = (0.0, 0.0);
        let mut quad = core::mem::take(&mut self.quad);
        for (i, fix) in fixes.iter().enumerate() {
            let m = self.observed[i];
            if m == 0 {
                continue;
            }
            let d = if let MeasurementStep::Isotropic { .. } = self.measurement {
                self.resid_sq[i] / self.s2
            } else {
                let base = &self.base[i.min(self.base.len() - 1)];
                let e = residual(base, fix, &path[i + 1]);
                match (&self.measurement, &full_chol) {
                    (_, Some(ch)) if m == M => ch.solve(&e).dot(&e),
                    (MeasurementStep::Full { .. }, _) => masked_quad(&self.r, &e, fix.observed())?,
                    _ => masked_quad(base.obs_cov(), &e, fix.observed())?,
                }
            };
            quad[i] = d;
            if nu_move.is_some() {
                let m = m as f64;
                data -= 0.5 * (nu + m) * (d / nu).ln_1p();
                data2 -= 0.5 * (nu2 + m) * (d / nu2).ln_1p();
            }
        }
        if let Some((prior, proposal)) = nu_move {
            let current = ln_dof_target(&prior, nu, &self.pattern_counts, data);
            let proposed = ln_dof_target(&prior, proposal, &self.pattern_counts, data2);
            let u: f64 = rng.random();
            let count = student.proposed + 1;
            let accepted = metropolis("degrees of freedom", count, current, proposed, 0.0, u);
            let accepted = match accepted {
                Ok(a) => a,
                Err(e) => {
                    self.quad = quad;
                    return Err(e);
                }
            };
            if accepted {
                self.nu = proposal;
            }
            if let Some(st) = self.student.as_mut() {
                st.proposed += 1;
                st.accepted += usize::from(accepted);
            }
        }
        // One gamma distribution per observation count m (the shape (ν + m)/2 is shared);
        // m = 0, the wholly lost fixes, from the prior Gamma(ν/2, rate ν/2) given the new ν.
        for m in 0..=M {
            if self.pattern_counts[m] == 0 {
                continue;
            }
            let Ok(gamma) = Gamma::new(0.5 * (self.nu + m as f64), 1.0) else {
                return Err(Error::InvalidParameter {
                    name: "degrees of freedom",
                    value: self.nu,
                    reason: "must be finite and > 0",
                });
            };
            for ((w, &obs), &d) in self.weights.iter_mut().zip(&self.observed).zip(&quad) {
                if obs == m {
                    let d = if m == 0 { 0.0 } else { d };
                    *w = gamma.sample(rng) / (0.5 * (self.nu + d));
                }
            }
        }
        self.quad = quad;
        Ok(())
    }
}

/// The Metropolis-Hastings decision `ln u < ln π(θ') - ln π(θ) + ln g(θ) - ln g(θ')`
/// (`log_q_ratio` the last two terms), refusing to decide on values that are not numbers.
///
/// A proposal of zero density (`ln π(θ') = -∞`) is rejected; a current state of zero or
/// undefined density, a proposal density that is NaN or `+∞`, or a non-finite proposal
/// ratio is [`Error::MoveNotEvaluable`]: comparing with NaN would reject every proposal
/// without a word and freeze the chain.
fn metropolis(
    mv: &'static str,
    proposal: usize,
    current: f64,
    proposed: f64,
    log_q_ratio: f64,
    u: f64,
) -> Result<bool> {
    let fail = |what: &'static str, value: f64| {
        Err(Error::MoveNotEvaluable {
            mv,
            what,
            value,
            proposal,
        })
    };
    if !current.is_finite() {
        return fail("current log-density", current);
    }
    if !log_q_ratio.is_finite() {
        return fail("proposal density ratio", log_q_ratio);
    }
    if proposed.is_nan() || proposed == f64::INFINITY {
        return fail("proposal log-density", proposed);
    }
    Ok(u.ln() < proposed - current + log_q_ratio)
}

/// `ln p(ν) + ln ν + Σ_k ln t_ν(e_k)` (the target of the random walk on `ln ν`, with its
/// Jacobian), the Student-t log-density of each observed fix's residual up to the terms
/// free of `ν`: `ln Γ((ν + m_k)/2) - ln Γ(ν/2) - (m_k/2) ln ν - ((ν + m_k)/2) ln(1 + d_k/ν)`.
/// `data` is the sum of the last terms, `-Σ_k ((ν + m_k)/2) ln(1 + d_k/ν)`, accumulated by
/// the weights' pass over the fixes.
fn ln_dof_target(prior: &GammaPrior, nu: f64, pattern_counts: &[usize], data: f64) -> f64 {
    if !(nu.is_finite() && nu > 0.0) {
        return f64::NEG_INFINITY;
    }
    let (lg, ln_nu) = (ln_gamma(0.5 * nu), nu.ln());
    let mut lp = prior.ln_density(nu) + ln_nu + data;
    // The terms that depend on a fix only through its observation count m.
    for (m, &count) in pattern_counts.iter().enumerate().skip(1) {
        if count > 0 {
            let m = m as f64;
            lp += count as f64 * (ln_gamma(0.5 * (nu + m)) - lg - 0.5 * m * ln_nu);
        }
    }
    lp
}

/// `e = y - C x` on the observed components, 0 on the lost ones.
#[inline]
fn residual<const S: usize, const M: usize>(
    model: &LinearGaussian<f64, S, M>,
    fix: &Fix<f64, M>,
    x: &SVector<f64, S>,
) -> SVector<f64, M> {
    let pred = model.observation() * x;
    let obs = fix.observed();
    SVector::from_fn(|j, _| {
        if obs[j] {
            fix.value()[j] - pred[j]
        } else {
            0.0
        }
    })
}

fn spd_cholesky<const M: usize>(
    m: &SMatrix<f64, M, M>,
    what: &'static str,
) -> Result<Cholesky<f64, Const<M>>> {
    Cholesky::new(*m).ok_or(Error::NotPositiveDefinite {
        matrix: what,
        step: None,
    })
}

fn spd_inverse<const M: usize>(
    m: &SMatrix<f64, M, M>,
    what: &'static str,
) -> Result<SMatrix<f64, M, M>> {
    Ok(spd_cholesky(m, what)?.inverse())
}

/// `e_oᵀ R_oo⁻¹ e_o` for the observed block: `R` with the lost rows and columns replaced
/// by those of the identity is block diagonal (up to a permutation) with blocks `R_oo`
/// and `I`, and `e` is zero on the lost components.
fn masked_quad<const M: usize>(
    r: &SMatrix<f64, M, M>,
    e: &SVector<f64, M>,
    observed: &[bool; M],
) -> Result<f64> {
    let masked = SMatrix::<f64, M, M>::from_fn(|i, j| {
        if observed[i] && observed[j] {
            r[(i, j)]
        } else if i == j {
            1.0
        } else {
            0.0
        }
    });
    Ok(spd_cholesky(&masked, "observed block of R")?
        .solve(e)
        .dot(e))
}

/// Draws the lost components of a residual `e ~ N(0, R / w)` given its observed ones:
/// with `Λ = R⁻¹`, `e_mis | e_obs ~ N(-Λ_mm⁻¹ Λ_mo e_o, (w Λ_mm)⁻¹)`. `Λ` with the
/// observed rows and columns replaced by the identity's is block diagonal (up to a
/// permutation), so one `M x M` Cholesky serves for the mean and the draw.
fn impute_lost<const M: usize, R: Rng + ?Sized>(
    e: &mut SVector<f64, M>,
    observed: &[bool; M],
    precision: &SMatrix<f64, M, M>,
    w: f64,
    rng: &mut R,
) -> Result<()> {
    let a = SMatrix::<f64, M, M>::from_fn(|i, j| {
        if !observed[i] && !observed[j] {
            precision[(i, j)]
        } else if i == j {
            1.0
        } else {
            0.0
        }
    });
    let lm = precision * *e; // e is zero on the lost components: Λ_{·o} e_o.
    let b = SVector::<f64, M>::from_fn(|i, _| if observed[i] { 0.0 } else { -lm[i] });
    let ch = spd_cholesky(&a, "lost block of the measurement precision")?;
    let mean = ch.solve(&b);
    let z = SVector::<f64, M>::from_fn(|i, _| {
        if observed[i] {
            0.0
        } else {
            StandardNormal.sample(rng)
        }
    });
    // u = L⁻ᵀ z has covariance A⁻¹.
    let u = ch
        .l()
        .transpose()
        .solve_upper_triangular(&z)
        .ok_or(Error::NotPositiveDefinite {
            matrix: "lost block of the measurement precision",
            step: None,
        })?;
    let s = 1.0 / w.sqrt();
    for i in 0..M {
        if !observed[i] {
            e[i] = mean[i] + s * u[i];
        }
    }
    Ok(())
}

impl<const S: usize, const M: usize> Sampler<S> for NoiseGibbs<S, M> {
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        if !self.dynamic {
            return self.blocked.step(rng);
        }
        self.rebuild(rng)?;
        self.blocked.step(rng)?;
        self.fill_residuals()?;
        self.step_process(rng)?;
        self.step_measurement(rng)?;
        self.step_weights(rng)?;
        self.record_values();
        Ok(())
    }

    fn path(&self) -> &[SVector<f64, S>] {
        self.blocked.path()
    }

    fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]) {
        if !self.dynamic {
            return self.blocked.predict_into(rng, out);
        }
        let path = self.blocked.path();
        let mut x = path[path.len() - 1];
        let t = self.forecast_transition;
        // sqrt(q Q1) = sqrt(q) sqrt(Q1); with q known the base Q is the problem's own.
        let l = if self.process.is_some() {
            self.forecast_sqrt * self.q.sqrt()
        } else {
            self.forecast_sqrt
        };
        let inputs = self.blocked.problem().forecast_inputs();
        for (h, slot) in out.iter_mut().enumerate() {
            let mut next = SVector::<f64, S>::zeros();
            crate::mul_add(&mut next, &t, &x);
            crate::mul_add(
                &mut next,
                &l,
                &track_core::standard_normal::<f64, S, R>(rng),
            );
            if let Some(b) = inputs.get(h) {
                next += b;
            }
            x = next;
            *slot = x;
        }
    }

    fn parameters(&self) -> &[Parameter] {
        &self.names
    }

    fn parameter_values(&self) -> &[f64] {
        &self.values
    }

    fn fix_weights(&self) -> &[f64] {
        &self.weights
    }

    fn forecast_limit(&self) -> Option<usize> {
        self.blocked.problem().forecast_limit()
    }
}

/// Runs [`NoiseGibbs`] on `problem`: each chain starts from the nominal noise moved by
/// log-normal factors of spread 0.5 ([`NoiseGibbs::disperse_start`], drawn from the
/// chain's stream), so R-hat sees over-dispersed starts; give it a short warm-up (a few
/// tens of sweeps suffice on the paper's model). The collapsed move adapts over
/// `max(adapt, warmup / 2)` sweeps ([`NoiseGibbs::extend_adaptation`]): a longer warm-up
/// buys a better fitted proposal.
///
/// # Example
///
/// ```
/// use nalgebra::{Matrix2, Matrix4, Vector4};
/// use rand::SeedableRng;
/// use rand_chacha::ChaCha8Rng;
/// use track_core::{simulate, position_observation, ContinuousModel, Gaussian, LinearGaussian};
/// use track_mcmc::{run_noise, NoiseSettings, Parameter, RunSettings, StateSpace, Store};
///
/// # fn main() -> Result<(), track_mcmc::Error> {
/// // The truth: q = 0.5 m²/s³, 4 m radar noise. The nominal model we give: q = 2, 6 m.
/// let c = position_observation()?;
/// let truth = LinearGaussian::from_continuous(&ContinuousModel::viscous(0.1, 0.5)?, 1.0, c, Matrix2::identity() * 16.0)?;
/// let nominal = LinearGaussian::from_continuous(&ContinuousModel::viscous(0.1, 2.0)?, 1.0, c, Matrix2::identity() * 36.0)?;
/// let prior = Gaussian::new(Vector4::new(0.0, 0.0, 2.0, 1.0), Matrix4::identity() * 10.0)?;
/// let sim = simulate(&&truth, &prior, 40, &mut ChaCha8Rng::seed_from_u64(1))?;
///
/// let problem = StateSpace::new(nominal, prior, sim.fixes)?;
/// // Learn q (in m²/s³: the nominal Q was built with 2.0) and s², Student-t fixes, ν = 4.
/// let noise = NoiseSettings::default().with_learned_process(2.0, None).with_student_t(4.0);
/// let settings = RunSettings::default().with_chains(2).with_iterations(200, 100).with_seed(3).with_store(Store::None);
/// let post = run_noise(&problem, &noise, &settings)?;
///
/// let s2 = post.parameter(Parameter::MeasurementVariance).expect("traced");
/// let (lo, hi) = s2.interval(0.999)?;
/// assert!(lo < 16.0 && 16.0 < hi);
/// assert!(s2.diagnostics()?.rhat < 1.05);
/// assert_eq!(post.fix_weights().len(), 40);
/// # Ok(())
/// # }
/// ```
///
/// # Errors
///
/// As [`NoiseGibbs::new`] and [`crate::run_chains`]; [`Error::InvalidSetting`] for a
/// warm-up shorter than the collapsed move's adaptation.
pub fn run_noise<const S: usize, const M: usize>(
    problem: &StateSpace<S, M>,
    noise: &NoiseSettings<M>,
    settings: &crate::RunSettings,
) -> Result<crate::Posterior<S>> {
    settings.validate()?;
    let mut proto = NoiseGibbs::new(problem.clone(), noise)?;
    let adapt = proto.adaptation_sweeps();
    if settings.warmup < adapt {
        return Err(Error::InvalidSetting {
            name: "warmup",
            value: settings.warmup,
            reason: "the collapsed noise move adapts during its first sweeps: the warm-up \
                     must cover them (NoiseSettings::marginal.adapt)",
        });
    }
    proto.extend_adaptation(settings.warmup / 2);
    crate::run_chains(settings, |_, rng| {
        let mut s = proto.clone();
        s.disperse_start(0.5, rng);
        Ok(s)
    })
}

#[cfg(test)]
mod tests {
    //! The in-place refill of the step models against the construction it replaced.

    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use nalgebra::{Matrix2, Matrix4, Vector4};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use track_core::{ContinuousModel, Fix, Gaussian, IrregularModel, PaperModel, simulate};

    use super::*;
    use crate::noise::{MeasurementNoise, NoiseSettings};

    /// The former `fill_models` of the per-step case, verbatim: each step model cloned
    /// from its base by `with_obs_cov` / `with_noise_scales`, every sweep (the oracle for
    /// "the sampler's output does not change").
    pub(super) fn fill_models_by_cloning<const S: usize, const M: usize>(
        s: &NoiseGibbs<S, M>,
        q: f64,
        s2: f64,
        buf: &mut [LinearGaussian<f64, S, M>],
    ) -> Result<()> {
        let q_scale = if s.process.is_some() { q } else { 1.0 };
        let r_full = match s.measurement {
            MeasurementStep::Full { .. } => Some(s.r),
            _ => None,
        };
        let r_unit = match s.measurement {
            MeasurementStep::Isotropic { .. } => s2,
            _ => 1.0,
        };
        if buf.len() == 1 {
            let m = match r_full {
                Some(r) => s.base[0].with_obs_cov(r)?,
                None => s.base[0].clone(),
            };
            buf[0] = m.with_noise_scales(q_scale, r_unit)?;
            return Ok(());
        }
        let shared = match r_full {
            Some(r) if s.base.len() == 1 => Some(s.base[0].with_obs_cov(r)?),
            _ => None,
        };
        for (i, slot) in buf.iter_mut().enumerate() {
            let w = if s.observed[i] == 0 {
                1.0
            } else {
                s.weight(i).max(f64::MIN_POSITIVE)
            };
            let r_scale = (r_unit / w).min(f64::MAX);
            *slot = match (&shared, r_full) {
                (Some(m), _) => m.with_noise_scales(q_scale, r_scale)?,
                (None, Some(r)) => s.base[i.min(s.base.len() - 1)]
                    .with_obs_cov(r)?
                    .with_noise_scales(q_scale, r_scale)?,
                (None, None) => {
                    s.base[i.min(s.base.len() - 1)].with_noise_scales(q_scale, r_scale)?
                }
            };
        }
        Ok(())
    }

    fn prior() -> Gaussian<f64, 4> {
        Gaussian::new(
            Vector4::new(0.0, 0.0, 2.0, 1.0),
            Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
        )
        .unwrap()
    }

    /// Whole and per-component gaps, and two 60 m outliers (weights far from 1).
    fn spoil(fixes: &mut [Fix<f64, 2>]) {
        fixes[2] = Fix::missing();
        fixes[5] = Fix::partial([fixes[5].get(0), None]);
        fixes[8] = Fix::partial([None, fixes[8].get(1)]);
        for k in [4, 11] {
            fixes[k] = Fix::full(nalgebra::Vector2::new(
                fixes[k].get(0).unwrap() + 60.0,
                fixes[k].get(1).unwrap() - 60.0,
            ));
        }
    }

    /// A constant model and an irregular one (a model per step), both with the spoilt
    /// fixes.
    fn problems() -> Vec<StateSpace<4, 2>> {
        let model =
            PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, 4.0)
                .unwrap();
        let mut sim = simulate(&&model, &prior(), 24, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
        spoil(&mut sim.fixes);
        let constant = StateSpace::new(model, prior(), sim.fixes).unwrap();
        let irregular = IrregularModel::new(
            ContinuousModel::viscous(0.1, 0.5).unwrap(),
            1.0,
            track_core::position_observation().unwrap(),
            Matrix2::identity() * 16.0,
        )
        .unwrap();
        let times: Vec<f64> = (1..=24)
            .map(|k| f64::from(k) + 0.3 * f64::from(k % 3))
            .collect();
        let steps = irregular.models_for_times(0.0, &times).unwrap();
        let mut sim = simulate(
            &steps.as_slice(),
            &prior(),
            24,
            &mut ChaCha8Rng::seed_from_u64(4),
        )
        .unwrap();
        spoil(&mut sim.fixes);
        let per_step =
            StateSpace::with_step_models(steps, irregular.nominal().clone(), prior(), sim.fixes)
                .unwrap();
        vec![constant, per_step]
    }

    /// Every Student-t configuration whose step models the weights rescale: learned or
    /// known `q`; isotropic, full or known `R`; fixed or learned `ν`; with and without the
    /// collapsed move (which fills a second set of models, the proposal's).
    fn student_settings() -> Vec<NoiseSettings<2>> {
        let learned = NoiseSettings::<2>::default().with_learned_process(0.5, None);
        let full = MeasurementNoise::Full { prior: None };
        vec![
            learned.with_learned_student_t(),
            learned.with_learned_student_t().with_marginal_move(None),
            learned.with_student_t(4.0),
            learned.with_measurement(full).with_student_t(5.0),
            learned.with_measurement(full).with_learned_student_t(),
            NoiseSettings::<2>::known().with_student_t(3.0),
            NoiseSettings::<2>::known()
                .with_measurement(full)
                .with_learned_student_t(),
        ]
    }

    /// The learned-g proposal built once per distinct step model (`first_equal`) gives
    /// the chain that rebuilding every step's model gave (the code before), bit for bit:
    /// every sweep's path, parameters (g among them), step models and `q`'s whiteners
    /// (shared the same way on acceptance), with Gaussian fixes
    /// and with Student-t weights (fixed and learned ν), on the irregular problem (24 steps,
    /// 3 nominal intervals, a few more as rounding of the accumulated times). Negative
    /// control: the oracle with one step's interval 1 % long diverges (so the equality
    /// can fail), and the map does share models (fewer distinct than steps).
    #[test]
    fn learned_viscosity_proposal_per_distinct_model_is_the_per_step_chain_bit_for_bit() {
        let p = problems().pop().unwrap();
        let learned = NoiseSettings::<2>::default()
            .with_learned_process(0.5, None)
            .with_learned_viscosity(0.1, None);
        let all = [
            learned,
            learned.with_student_t(4.0),
            learned.with_learned_student_t(),
        ];
        for settings in all {
            let mut fast = NoiseGibbs::new(p.clone(), &settings).unwrap();
            let v = fast.viscosity.as_ref().unwrap();
            let distinct = v
                .first_equal
                .iter()
                .enumerate()
                .filter(|(i, j)| i == *j)
                .count();
            assert!(
                distinct < p.len() && distinct >= 3,
                "{distinct} distinct models"
            );
            let mut oracle = fast.clone();
            oracle.rebuild_every_step = true;
            let mut control = oracle.clone();
            if let Some(v) = control.viscosity.as_mut() {
                v.intervals[10].0 *= 1.01;
            }
            let seeds = |s: &mut NoiseGibbs<4, 2>| {
                let mut rng = ChaCha8Rng::seed_from_u64(17);
                s.disperse_start(0.5, &mut rng);
                rng
            };
            let (mut r_fast, mut r_oracle, mut r_control) =
                (seeds(&mut fast), seeds(&mut oracle), seeds(&mut control));
            let mut diverged = false;
            for sweep in 0..260 {
                fast.step(&mut r_fast).unwrap();
                oracle.step(&mut r_oracle).unwrap();
                control.step(&mut r_control).unwrap();
                let what = format!("{settings:?}, sweep {sweep}");
                assert_eq!(fast.path(), oracle.path(), "path: {what}");
                assert_eq!(fast.parameter_values(), oracle.parameter_values(), "{what}");
                assert_eq!(fast.current, oracle.current, "step models: {what}");
                // The whiteners as the next step of q would use them (recomputed from
                // the base models if an accepted g left them stale).
                let whiteners = |s: &NoiseGibbs<4, 2>| {
                    let mut s = s.clone();
                    s.refresh_whiteners().unwrap();
                    s.process.map(|p| p.whiteners)
                };
                assert_eq!(whiteners(&fast), whiteners(&oracle), "whiteners: {what}");
                diverged |= control.path() != fast.path();
            }
            assert!(diverged, "the 1 % control never differed: {settings:?}");
            // g moved: the proposals of g were exercised.
            assert_ne!(fast.g, 0.1, "{settings:?}");
        }
    }

    /// The deferred whiteners (issue 14): in carry mode an accepted `g` leaves them stale
    /// (the inverse-gamma step of `q`, their only user, does not run); `q`'s conditional
    /// asked for then (a `&self` caller) is the one after refreshing them, and the
    /// refreshed whiteners are those built afresh from the current base models. Negative
    /// control: the stale whiteners used as if they were current give another
    /// conditional, so the equality can fail.
    #[test]
    fn stale_whiteners_after_an_accepted_g_give_the_refreshed_conditional() {
        let p = problems().pop().unwrap();
        let settings = NoiseSettings::<2>::default()
            .with_learned_process(0.5, None)
            .with_learned_viscosity(0.1, None);
        let mut s = NoiseGibbs::new(p, &settings).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut seen = 0;
        for _ in 0..500 {
            s.step(&mut rng).unwrap();
            if !s.process.as_ref().unwrap().stale {
                continue;
            }
            seen += 1;
            let path = s.path().to_vec();
            let lazy = s.process_conditional(&path).unwrap();
            let mut refreshed = s.clone();
            refreshed.refresh_whiteners().unwrap();
            assert!(!refreshed.process.as_ref().unwrap().stale);
            assert_eq!(refreshed.process_conditional(&path).unwrap(), lazy);
            for (i, w) in refreshed
                .process
                .as_ref()
                .unwrap()
                .whiteners
                .iter()
                .enumerate()
            {
                let fresh = Whitener::new(refreshed.base[i].process_cov(), i + 1).unwrap();
                assert_eq!(*w, fresh, "step {}", i + 1);
            }
            let mut stale_as_current = s.clone();
            stale_as_current.process.as_mut().unwrap().stale = false;
            assert_ne!(stale_as_current.process_conditional(&path).unwrap(), lazy);
        }
        assert!(seen > 20, "stale after only {seen} sweeps");
    }

    /// The in-place refill (`set_process_cov_scaled` / `set_obs_cov_scaled` on step
    /// models allocated once) gives the sampler that the clone-based construction gave,
    /// bit for bit: from the same seed, every sweep's path, noise draws and weights are
    /// equal, and so are the step models themselves.
    #[test]
    fn in_place_step_models_give_the_clone_based_chain_bit_for_bit() {
        for p in problems() {
            for settings in student_settings() {
                let mut fast = NoiseGibbs::new(p.clone(), &settings).unwrap();
                let mut oracle = fast.clone();
                oracle.fill_by_cloning = true;
                let mut rng_fast = ChaCha8Rng::seed_from_u64(11);
                fast.disperse_start(0.5, &mut rng_fast);
                let mut rng_oracle = ChaCha8Rng::seed_from_u64(11);
                oracle.disperse_start(0.5, &mut rng_oracle);
                // Through the collapsed move's adaptation (200 sweeps) and past it.
                for sweep in 0..260 {
                    fast.step(&mut rng_fast).unwrap();
                    oracle.step(&mut rng_oracle).unwrap();
                    let what = format!("{settings:?}, {} step models, sweep {sweep}", p.len());
                    assert_eq!(fast.path(), oracle.path(), "path: {what}");
                    assert_eq!(fast.parameter_values(), oracle.parameter_values(), "{what}");
                    assert_eq!(fast.fix_weights(), oracle.fix_weights(), "weights: {what}");
                    assert_eq!(fast.current, oracle.current, "step models: {what}");
                }
                // The weights moved away from 1 (the outliers' far below), so the test
                // exercised distinct per-fix scales.
                let w = fast.fix_weights();
                assert!(w[4] < 0.2 && w[11] < 0.2, "{settings:?}: {w:?}");
                assert_eq!(fast.current.len(), p.len());
            }
        }
    }

    /// A learned `q` alone (`s²` known): the problem of issue 13, shortened.
    fn q_only() -> NoiseGibbs<4, 2> {
        let model =
            PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, 4.0)
                .unwrap();
        let sim = simulate(&&model, &prior(), 60, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
        let settings = NoiseSettings::default()
            .with_learned_process(0.5, None)
            .with_measurement(MeasurementNoise::Known);
        NoiseGibbs::new(
            StateSpace::new(model, prior(), sim.fixes).unwrap(),
            &settings,
        )
        .unwrap()
    }

    /// With `q` learned alone, the frozen proposal's factor keeps a unit diagonal on the
    /// unlearned coordinate, so its density is finite and the move accepts (the bug of
    /// issue 13: a zero there made every proposal a silent rejection).
    #[test]
    fn the_frozen_proposal_of_one_learned_level_has_a_finite_density_and_accepts() {
        let mut s = q_only();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..400 {
            s.step(&mut rng).unwrap();
        }
        let mm = s.marginal.as_ref().unwrap();
        let (_, l) = mm.frozen.unwrap();
        assert!(
            l[(1, 1)] > 0.5,
            "unit block on the unlearned coordinate: {l}"
        );
        let rate = s.marginal_acceptance().unwrap();
        assert!(rate > 0.3, "acceptance {rate}");
    }

    /// The negative control of the test above: the factor the bug produced (its unlearned
    /// diagonal zeroed) makes the proposal density non-finite, which is now a typed error
    /// instead of a rejection.
    #[test]
    fn a_proposal_whose_density_cannot_be_evaluated_is_an_error_not_a_rejection() {
        let mut s = q_only();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..400 {
            s.step(&mut rng).unwrap();
        }
        let mm = s.marginal.as_mut().unwrap();
        let (mu, l) = mm.frozen.unwrap();
        mm.frozen = Some((mu, mm.mask() * l));
        let err = s.step(&mut rng).unwrap_err();
        assert!(
            matches!(
                err,
                Error::MoveNotEvaluable {
                    what: "proposal density ratio",
                    ..
                }
            ),
            "{err}"
        );
    }

    /// A frozen move that no longer accepts (its proposal moved far into the tail, `q`
    /// about e^8 times the posterior's): its independence sweeps all reject, and the
    /// random-walk sweeps of the cycle ([`RANDOM_WALK_EVERY`]) keep `q` moving. The
    /// control: `q` changes only on those sweeps, so they are what moves it.
    #[test]
    fn a_frozen_move_far_in_the_tail_still_moves_by_its_random_walk_sweeps() {
        let mut s = q_only();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..400 {
            s.step(&mut rng).unwrap();
        }
        let mm = s.marginal.as_mut().unwrap();
        let (mu, _) = mm.frozen.unwrap();
        mm.frozen = Some((mu + Vector3::new(8.0, 0.0, 0.0), Matrix3::identity() * 1e-3));
        let (mut moved_rw, mut moved_other) = (0, 0);
        for _ in 0..200 {
            let before = s.process_intensity();
            let sweep = s.marginal.as_ref().unwrap().sweeps;
            s.step(&mut rng).unwrap();
            if s.process_intensity() != before {
                if (sweep + 1).is_multiple_of(RANDOM_WALK_EVERY) {
                    moved_rw += 1;
                } else {
                    moved_other += 1;
                }
            }
        }
        assert_eq!(moved_other, 0, "the independence sweeps all reject");
        assert!(
            moved_rw > 10,
            "the random-walk sweeps move q: {moved_rw} of 40"
        );
    }

    /// A proposal whose filter fails (here `q = e^800`, an infinite `Q`) is rejected and
    /// that sweep falls back to the inverse-gamma step, in carry mode too: `q` moves on
    /// every such sweep. The control: a sweep whose proposal is merely rejected (the
    /// random-walk sweeps, whose small steps are sometimes accepted) does not always move.
    #[test]
    fn a_proposal_whose_filter_fails_falls_back_to_the_gibbs_step() {
        let mut s = q_only();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for _ in 0..400 {
            s.step(&mut rng).unwrap();
        }
        let mm = s.marginal.as_mut().unwrap();
        assert!(mm.carry);
        let (mu, _) = mm.frozen.unwrap();
        mm.frozen = Some((
            mu + Vector3::new(800.0, 0.0, 0.0),
            Matrix3::identity() * 1e-3,
        ));
        let mut rw_moves = 0;
        for _ in 0..100 {
            let before = s.process_intensity();
            let sweep = s.marginal.as_ref().unwrap().sweeps;
            s.step(&mut rng).unwrap();
            let moved = s.process_intensity() != before;
            if (sweep + 1).is_multiple_of(RANDOM_WALK_EVERY) {
                rw_moves += usize::from(moved);
            } else {
                assert!(
                    moved,
                    "sweep {sweep}: the failed proposal's fallback moves q"
                );
                assert!(s.process_intensity().is_finite());
            }
        }
        assert!(rw_moves < 20, "{rw_moves}");
    }
}

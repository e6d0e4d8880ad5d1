//! The single-site Gibbs sampler, the JAGS way: each state from its full conditional.

use nalgebra::{Cholesky, Const, DMatrix, SMatrix, SVector, SymmetricEigen};
use rand::Rng;
use track_core::{Fix, LinearGaussian, SensorFix};

use crate::problem::StateSpace;
use crate::sampler::{Propagator, Sampler};
use crate::{Error, Result};

/// Below this reciprocal condition number (smallest over largest eigenvalue) a process
/// or prior covariance is treated as singular by the single-site sampler: its inverse
/// would carry fewer than about 4 correct digits in `f64` (`1e-12 · 1e16 = 1e4`
/// amplification of the rounding), and an exactly singular `Q` has no inverse at all.
pub const SINGULAR_RCOND: f64 = 1e-12;

/// The precomputed full conditional of one site.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SiteFactor<const S: usize, const M: usize> {
    /// `Σ Q_k⁻¹ T_k`, multiplies `x_{k-1}` (zero for the prior site).
    prev: SMatrix<f64, S, S>,
    /// `Σ T_{k+1}ᵀ Q_{k+1}⁻¹`, multiplies `x_{k+1}` (zero for the last site).
    next: SMatrix<f64, S, S>,
    /// `Σ C_kᵀ R_obs⁻¹` with zero columns for lost components, multiplies `y_k`.
    data: SMatrix<f64, S, M>,
    /// Lower Cholesky factor of `Σ` (the conditional covariance).
    sqrt: SMatrix<f64, S, S>,
}

/// Single-site Gibbs: a sweep draws `x_0, x_1, .., x_n` in turn, each from its Gaussian
/// full conditional given its neighbours and its fix, as JAGS does on this network.
///
/// The full conditionals' precisions depend only on the model and on which components of
/// `y_k` were observed, so they are factorised once at construction: for a constant
/// model one factor per site kind (prior, interior, last) and observation pattern (at
/// most `1 + 2^(M+1)` factors whatever `n`), for per-step models one per site. The data
/// term `Σ_k C_kᵀ R⁻¹ y_k` is fixed too and stored per site. A sweep is then, per site,
/// two `S x S` multiply-adds, a triangular multiply and `S` standard normals; no
/// factorisation and no allocation.
///
/// # Math
///
/// ```text
/// Λ_0 = P0⁻¹ + T_1ᵀ Q_1⁻¹ T_1                              h_0 = P0⁻¹ m0 + T_1ᵀ Q_1⁻¹ x_1
/// Λ_k = Q_k⁻¹ + T_{k+1}ᵀ Q_{k+1}⁻¹ T_{k+1} + C_kᵀ R_obs⁻¹ C_k
///                      h_k = Q_k⁻¹ T_k x_{k-1} + T_{k+1}ᵀ Q_{k+1}⁻¹ x_{k+1} + C_kᵀ R_obs⁻¹ y_k
/// Λ_n = Q_n⁻¹ + C_nᵀ R_obs⁻¹ C_n                          h_n = Q_n⁻¹ T_n x_{n-1} + C_nᵀ R_obs⁻¹ y_n
/// x_k | x_{-k}, y ~ N(Σ_k h_k, Σ_k),   Σ_k = Λ_k⁻¹,   x_k = Σ_k h_k + chol(Σ_k) z
/// ```
///
/// With known inputs `b_k` ([`StateSpace::with_inputs`]) `T_k x_{k-1}` becomes
/// `T_k x_{k-1} + b_k` and `x_{k+1}` becomes `x_{k+1} - b_{k+1}` in `h_k`: the fixed part
/// `Σ_k (Q_k⁻¹ b_k - T_{k+1}ᵀ Q_{k+1}⁻¹ b_{k+1})` joins the stored data term, so a sweep
/// costs the same.
///
/// `R_obs` keeps the observed rows and columns of `R` (a lost component contributes
/// nothing). Other sensors' fixes `z_k,j` (covariance `R_k,j`, see
/// [`StateSpace::with_sensor_fixes`]) add `Σ_j C_kᵀ R_k,j,obs⁻¹ C_k` to `Λ_k` and
/// `Σ_j C_kᵀ R_k,j,obs⁻¹ z_k,j` to `h_k`; their sites get factors of their own. The sampler needs `Q_k⁻¹` and `P0⁻¹`: a singular `Q` (or prior) is refused
/// with [`Error::SingularCovariance`], never sampled wrongly. Consecutive states are
/// strongly correlated on this model, so its draws are autocorrelated: compare samplers
/// by ESS per second, not per sweep.
///
/// # References
///
/// S. Geman and D. Geman, "Stochastic relaxation, Gibbs distributions, and the Bayesian
/// restoration of images", IEEE PAMI 6, 1984; M. Plummer, "JAGS: a program for analysis
/// of Bayesian graphical models using Gibbs sampling", DSC 2003.
#[derive(Debug, Clone)]
pub struct SingleSiteGibbs<const S: usize, const M: usize> {
    problem: StateSpace<S, M>,
    factors: Vec<SiteFactor<S, M>>,
    /// Index into `factors` of each site `k = 0..n`.
    site_factor: Vec<u32>,
    /// `Σ_k C_kᵀ R_obs⁻¹ y_k` (plus `Σ_0 P0⁻¹ m0` at the prior site), `k = 0..n`.
    data_term: Vec<SVector<f64, S>>,
    path: Vec<SVector<f64, S>>,
    propagator: Propagator<S>,
}

/// The inverse of a covariance that was checked to be well conditioned; the precision is
/// the parameter of the full conditional, so it is formed once, by Cholesky.
fn precision<const S: usize>(
    m: &SMatrix<f64, S, S>,
    matrix: &'static str,
    step: Option<usize>,
) -> Result<SMatrix<f64, S, S>> {
    let dynamic = DMatrix::from_fn(S, S, |i, j| 0.5 * (m[(i, j)] + m[(j, i)]));
    let eig = SymmetricEigen::new(dynamic);
    let max = eig.eigenvalues.amax();
    let min = eig.eigenvalues.min();
    let rcond = if max > 0.0 { min / max } else { 0.0 };
    if rcond.is_nan() || rcond < SINGULAR_RCOND {
        return Err(Error::SingularCovariance {
            matrix,
            step,
            rcond,
        });
    }
    let chol =
        Cholesky::<f64, Const<S>>::new(*m).ok_or(Error::NotPositiveDefinite { matrix, step })?;
    Ok(chol.inverse())
}

/// `R_obs⁻¹` embedded in `M x M`: zero rows and columns for lost components.
fn obs_precision<const M: usize>(
    r: &SMatrix<f64, M, M>,
    observed: &[bool; M],
    step: Option<usize>,
) -> Result<SMatrix<f64, M, M>> {
    if !observed.iter().any(|&o| o) {
        return Ok(SMatrix::zeros());
    }
    let mut reduced = *r;
    for (j, &seen) in observed.iter().enumerate() {
        if !seen {
            reduced.row_mut(j).fill(0.0);
            reduced.column_mut(j).fill(0.0);
            reduced[(j, j)] = 1.0;
        }
    }
    // R is positive definite (checked by LinearGaussian), so is any principal submatrix;
    // a failure here is numerical and must not silently drop the fix's information.
    let mut inv = Cholesky::<f64, Const<M>>::new(reduced)
        .map(|c| c.inverse())
        .ok_or(Error::NotPositiveDefinite {
            matrix: "observed block of R",
            step,
        })?;
    for (j, &seen) in observed.iter().enumerate() {
        if !seen {
            inv.row_mut(j).fill(0.0);
            inv.column_mut(j).fill(0.0);
        }
    }
    Ok(inv)
}

fn mask_bits<const M: usize>(fix: &Fix<f64, M>) -> u64 {
    fix.observed().iter().enumerate().fold(
        0u64,
        |acc, (i, &o)| if o { acc | (1 << (i % 64)) } else { acc },
    )
}

impl<const S: usize, const M: usize> SingleSiteGibbs<S, M> {
    /// A sampler over `problem`, with every full conditional factorised.
    ///
    /// # Errors
    ///
    /// [`Error::SingularCovariance`] for a singular (or nearly singular, see
    /// [`SINGULAR_RCOND`]) process noise `Q_k` or prior covariance `P0`;
    /// [`Error::NotPositiveDefinite`] if a conditional precision cannot be factorised.
    pub fn new(problem: StateSpace<S, M>) -> Result<Self> {
        let n = problem.len();
        let constant = problem.is_constant();
        let p0_inv = precision(&problem.prior.cov, "prior covariance P0", None)?;
        // Q_k⁻¹ per step (one for a constant model).
        let mut q_inv = Vec::with_capacity(if constant { 1 } else { n });
        for k in 1..=(if constant { 1 } else { n }) {
            q_inv.push(precision(
                problem.model(k).process_cov(),
                "process covariance Q",
                Some(k),
            )?);
        }

        let mut factors: Vec<SiteFactor<S, M>> = Vec::new();
        let mut keys: Vec<(u8, u64)> = Vec::new();
        let mut site_factor = Vec::with_capacity(n + 1);
        let mut data_term = Vec::with_capacity(n + 1);
        for k in 0..=n {
            let kind: u8 = if k == 0 {
                0
            } else if k < n {
                1
            } else {
                2
            };
            let fix = (k > 0).then(|| problem.fixes[k - 1]);
            let mask = fix.as_ref().map_or(0, mask_bits);
            // A site with other sensors' fixes has a precision of its own (their
            // covariances differ from step to step): never shared.
            let sensors = problem.sensor_fixes(k);
            let cached = if constant && sensors.is_empty() {
                keys.iter().position(|&key| key == (kind, mask))
            } else {
                None
            };
            let index = match cached {
                Some(i) => i,
                None => {
                    let factor =
                        site_factor_of(&problem, k, &p0_inv, &q_inv, fix.as_ref(), sensors)?;
                    factors.push(factor);
                    // Kind 3 is never looked up: a sensor site's factor is its own.
                    keys.push((if sensors.is_empty() { kind } else { 3 }, mask));
                    factors.len() - 1
                }
            };
            let f = &factors[index];
            let mut d = match &fix {
                Some(fix) => f.data * fix.value(),
                None => SVector::zeros(),
            };
            if !sensors.is_empty() {
                // Σ_k Σ_j C_kᵀ R_k,j,obs⁻¹ z_k,j, with Σ = L Lᵀ.
                let model = problem.model(k);
                let mut h = SVector::<f64, S>::zeros();
                for sf in sensors {
                    let ri = obs_precision(sf.cov(), sf.fix().observed(), Some(k))?;
                    h += model.observation().transpose() * (ri * sf.fix().value());
                }
                d += f.sqrt * (f.sqrt.transpose() * h);
            }
            if k == 0 {
                // Σ_0 P0⁻¹ m0 = (Σ_0 P0⁻¹) m0, from the lower factor: Σ = L Lᵀ.
                d += f.sqrt * (f.sqrt.transpose() * (p0_inv * problem.prior.mean));
            }
            // Known inputs: Σ_k (Q_k⁻¹ b_k - T_{k+1}ᵀ Q_{k+1}⁻¹ b_{k+1}), fixed per site.
            if let Some(b) = problem.input(k).filter(|_| k > 0) {
                let qi = &q_inv[if constant { 0 } else { k - 1 }];
                d += f.sqrt * (f.sqrt.transpose() * (qi * b));
            }
            if let Some(b) = problem.input(k + 1).filter(|_| k < n) {
                d -= f.next * b;
            }
            site_factor.push(index as u32);
            data_term.push(d);
        }
        let propagator =
            Propagator::new(problem.model(n + 1)).with_inputs(problem.forecast_inputs());
        Ok(Self {
            problem,
            factors,
            site_factor,
            data_term,
            path: vec![SVector::zeros(); n + 1],
            propagator,
        })
    }

    /// A sampler whose path starts at a draw from the network's prior (ignoring the
    /// fixes), as JAGS initialises; warm up before keeping draws.
    ///
    /// # Errors
    ///
    /// As [`SingleSiteGibbs::new`].
    pub fn with_prior_start<R: Rng + ?Sized>(
        problem: StateSpace<S, M>,
        rng: &mut R,
    ) -> Result<Self> {
        let mut s = Self::new(problem)?;
        s.restart_from_prior(rng);
        Ok(s)
    }

    /// Replaces the current path by a draw from the network's prior (ignoring the
    /// fixes): `x_0 ~ N(m0, P0)`, `x_k = T_k x_{k-1} + φ_k`.
    pub fn restart_from_prior<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        self.problem.prior_path_into(rng, &mut self.path);
    }

    /// Replaces the current path (a user's initial values).
    ///
    /// # Errors
    ///
    /// [`track_core::Error::DimensionMismatch`] (wrapped) unless `path` has `n + 1`
    /// states; [`track_core::Error::NonFinite`] for a non-finite value.
    pub fn set_path(&mut self, path: &[SVector<f64, S>]) -> Result<()> {
        if path.len() != self.path.len() {
            return Err(track_core::Error::DimensionMismatch {
                what: "initial path (n + 1 states)",
                expected: self.path.len(),
                found: path.len(),
            }
            .into());
        }
        if let Some(i) = path.iter().position(|x| x.iter().any(|v| !v.is_finite())) {
            return Err(track_core::Error::NonFinite {
                what: "initial path",
                index: i,
            }
            .into());
        }
        self.path.copy_from_slice(path);
        Ok(())
    }

    /// The problem being sampled.
    pub fn problem(&self) -> &StateSpace<S, M> {
        &self.problem
    }

    /// The full conditional `p(x_k | x_{k-1}, x_{k+1}, y_k)` given the current path, from
    /// the precomputed factors (`None` for `k > n`).
    pub fn full_conditional(&self, k: usize) -> Option<track_core::Gaussian<f64, S>> {
        let n = self.path.len() - 1;
        if k > n {
            return None;
        }
        let f = &self.factors[self.site_factor[k] as usize];
        let mut mean = self.data_term[k];
        if k > 0 {
            mean += f.prev * self.path[k - 1];
        }
        if k < n {
            mean += f.next * self.path[k + 1];
        }
        Some(track_core::Gaussian {
            mean,
            cov: f.sqrt * f.sqrt.transpose(),
        })
    }

    /// The number of distinct factorised full conditionals (for a constant model without
    /// other sensors' fixes at most `1 + 2^(M+1)`, independent of `n`; each site with
    /// sensor fixes adds its own).
    pub fn distinct_factors(&self) -> usize {
        self.factors.len()
    }
}

fn site_factor_of<const S: usize, const M: usize>(
    problem: &StateSpace<S, M>,
    k: usize,
    p0_inv: &SMatrix<f64, S, S>,
    q_inv: &[SMatrix<f64, S, S>],
    fix: Option<&Fix<f64, M>>,
    sensors: &[SensorFix<f64, M>],
) -> Result<SiteFactor<S, M>> {
    // One precision for a constant model, one per step otherwise.
    let qi = |k: usize| &q_inv[if q_inv.len() == 1 { 0 } else { k - 1 }];
    let n = problem.len();
    let mut lambda = if k == 0 { *p0_inv } else { *qi(k) };
    let mut next_term = SMatrix::<f64, S, S>::zeros();
    if k < n {
        let t1 = problem.model(k + 1).transition();
        let tq = t1.transpose() * qi(k + 1);
        lambda += tq * t1;
        next_term = tq;
    }
    let mut data = SMatrix::<f64, S, M>::zeros();
    if let Some(fix) = fix {
        let model: &LinearGaussian<f64, S, M> = problem.model(k);
        let ri = obs_precision(model.obs_cov(), fix.observed(), Some(k))?;
        let ct_ri = model.observation().transpose() * ri;
        lambda += ct_ri * model.observation();
        data = ct_ri;
    }
    for sf in sensors {
        let model: &LinearGaussian<f64, S, M> = problem.model(k);
        let ri = obs_precision(sf.cov(), sf.fix().observed(), Some(k))?;
        lambda += model.observation().transpose() * ri * model.observation();
    }
    let lambda = (lambda + lambda.transpose()).scale(0.5);
    // Λ is Q⁻¹ (or P0⁻¹, positive definite) plus positive semi-definite terms.
    let step = (k > 0).then_some(k);
    let chol = Cholesky::<f64, Const<S>>::new(lambda).ok_or(Error::NotPositiveDefinite {
        matrix: "full-conditional precision",
        step,
    })?;
    let sigma = chol.inverse();
    let sigma = (sigma + sigma.transpose()).scale(0.5);
    let sqrt = Cholesky::<f64, Const<S>>::new(sigma)
        .ok_or(Error::NotPositiveDefinite {
            matrix: "full-conditional covariance",
            step,
        })?
        .l();
    let prev = if k == 0 {
        SMatrix::zeros()
    } else {
        sigma * qi(k) * problem.model(k).transition()
    };
    Ok(SiteFactor {
        prev,
        next: sigma * next_term,
        data: sigma * data,
        sqrt,
    })
}

impl<const S: usize, const M: usize> Sampler<S> for SingleSiteGibbs<S, M> {
    /// One systematic scan `x_0, .., x_n`.
    fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<()> {
        let n = self.path.len() - 1;
        for k in 0..=n {
            let f = &self.factors[self.site_factor[k] as usize];
            let mut x = self.data_term[k];
            if k > 0 {
                crate::mul_add(&mut x, &f.prev, &self.path[k - 1]);
            }
            if k < n {
                crate::mul_add(&mut x, &f.next, &self.path[k + 1]);
            }
            let z = track_core::standard_normal::<f64, S, R>(rng);
            // chol(Σ) is lower triangular: skip its upper zeros.
            let (xs, l) = (x.as_mut_slice(), f.sqrt.as_slice());
            for j in 0..S {
                let zj = z[j];
                for i in j..S {
                    xs[i] += l[j * S + i] * zj;
                }
            }
            self.path[k] = x;
        }
        Ok(())
    }

    fn path(&self) -> &[SVector<f64, S>] {
        &self.path
    }

    fn predict_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, S>]) {
        let last = self.path[self.path.len() - 1];
        self.propagator.propagate_into(&last, rng, out);
    }

    fn forecast_limit(&self) -> Option<usize> {
        self.problem.forecast_limit()
    }
}

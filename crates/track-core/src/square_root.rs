//! The square-root (array) Kalman filter and RTS smoother: a factor `L` with
//! `L Lᵀ = P` is carried through predict, update and the backward pass, so every
//! covariance the filter forms is a product `L Lᵀ`, positive semi-definite whatever the
//! rounding.

// Index loops over fixed-size blocks read as the algebra they implement.
#![allow(clippy::needless_range_loop)]

use nalgebra::{SMatrix, SVector};
use rand::Rng;
use rand::distr::Distribution;
use rand_distr::StandardNormal;

use crate::filter::{FilterOutput, StepModels, Update};
use crate::linalg::{Real, c, check_finite, psd_sqrt, symmetrise};
use crate::model::LinearGaussian;
use crate::smoother::Smoothed;
use crate::{Error, Fix, Gaussian, Result};

/// `ln(2π)`.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// A Gaussian belief held by a square root of its covariance: `x ~ N(mean, L Lᵀ)`.
///
/// `sqrt_cov` is any square root (`S x S`); after a prediction it is lower triangular
/// with a non-negative diagonal (the Cholesky factor when `P` is positive definite),
/// after an update it need not be triangular (it is when the radar measures the
/// positions, `C = [I 0]`: the paper's structure).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqrtGaussian<T: Real, const S: usize> {
    /// The mean.
    pub mean: SVector<T, S>,
    /// A square root `L` of the covariance, `L Lᵀ = P`.
    pub sqrt_cov: SMatrix<T, S, S>,
}

impl<T: Real, const S: usize> SqrtGaussian<T, S> {
    /// The factored form of a validated Gaussian: its Cholesky factor, or an eigen square
    /// root when the covariance is only semi-definite ([`crate::psd_sqrt`]).
    ///
    /// # Errors
    ///
    /// The errors of [`Gaussian::validate`] (a non-finite mean, a covariance that is not
    /// symmetric or not positive semi-definite).
    pub fn from_gaussian(g: &Gaussian<T, S>) -> Result<Self> {
        g.validate()?;
        Ok(Self {
            mean: g.mean,
            sqrt_cov: psd_sqrt(&g.cov),
        })
    }

    /// `N(mean, L Lᵀ)`; the product is symmetrised (it is symmetric up to the order of
    /// the sums) and positive semi-definite as a Gram matrix.
    pub fn to_gaussian(&self) -> Gaussian<T, S> {
        Gaussian {
            mean: self.mean,
            cov: gram(&self.sqrt_cov),
        }
    }

    /// Checks that the mean and the factor are finite.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] naming the mean or the factor.
    pub fn validate(&self) -> Result<()> {
        check_finite(&self.mean, "square-root belief mean")?;
        check_finite(&self.sqrt_cov, "square-root belief covariance factor")
    }
}

/// `L Lᵀ`, symmetrised.
#[inline]
fn gram<T: Real, const R: usize, const C: usize>(l: &SMatrix<T, R, C>) -> SMatrix<T, R, R> {
    symmetrise(&(l * l.transpose()))
}

/// `L Lᵀ` of a lower-triangular `L`: the lower triangle over the non-zero products,
/// mirrored (exactly symmetric).
#[inline]
fn gram_lower<T: Real, const S: usize>(l: &SMatrix<T, S, S>) -> SMatrix<T, S, S> {
    let mut g = SMatrix::<T, S, S>::zeros();
    for i in 0..S {
        for j in 0..=i {
            let mut s = T::zero();
            for k in 0..=j {
                s += l[(i, k)] * l[(j, k)];
            }
            g[(i, j)] = s;
            g[(j, i)] = s;
        }
    }
    g
}

/// The square roots of a model's noise covariances, computed once per model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseFactors<T: Real, const S: usize, const M: usize> {
    /// A square root of `Q` ([`crate::psd_sqrt`]: exact for a singular `Q`).
    pub process: SMatrix<T, S, S>,
    /// A lower-triangular square root of `R` (its Cholesky factor; when `R` is so
    /// ill-conditioned that rounding makes it semi-definite, a triangularised eigen
    /// square root).
    pub obs: SMatrix<T, M, M>,
}

impl<T: Real, const S: usize, const M: usize> NoiseFactors<T, S, M> {
    /// The factors of `model`'s `Q` and `R`.
    ///
    /// # Errors
    ///
    /// [`Error::NotPositiveDefinite`] if `R` has a non-finite entry (a built model's
    /// never has).
    pub fn of(model: &LinearGaussian<T, S, M>) -> Result<Self> {
        let obs = lower_cholesky(model.obs_cov()).ok_or(Error::NotPositiveDefinite {
            matrix: "radar covariance",
            step: None,
        })?;
        Ok(Self {
            process: psd_sqrt(model.process_cov()),
            obs,
        })
    }
}

/// A lower-triangular square root of a symmetric PSD matrix: its Cholesky factor, or,
/// when rounding leaves it (numerically) semi-definite, the triangularised eigen square
/// root ([`crate::psd_sqrt`]); `None` only for a non-finite matrix.
fn lower_cholesky<T: Real, const M: usize>(s: &SMatrix<T, M, M>) -> Option<SMatrix<T, M, M>> {
    if let Some(ch) = crate::SmallCholesky::new(s) {
        return Some(*ch.l());
    }
    if !s.iter().all(|x| x.is_finite()) {
        return None;
    }
    Some(compress([psd_sqrt(s)]))
}
/// The scalars of the Householder reflection that maps a row with squared norm `sigma`
/// and leading entry `x0` onto `alpha e_1`: `(norm, alpha, denom)` with `norm = √sigma`,
/// `alpha = -sign(x0) norm` (no cancellation in `x0 - alpha`) and `denom = vᵀv / 2 =
/// sigma + |x0| norm` (Golub and Van Loan, *Matrix Computations*, 4th ed., §5.1.2).
/// Shared by every triangularisation in this module.
#[inline(always)]
fn reflector<T: Real>(sigma: T, x0: T) -> (T, T, T) {
    let norm = sigma.sqrt();
    let alpha = if x0 > T::zero() { -norm } else { norm };
    (norm, alpha, sigma + x0.abs() * norm)
}

/// Lower-triangularises the `S x (N S)` array `[A_1, ..., A_N]` by Householder
/// reflections from the right and returns its first block, `L` with
/// `L Lᵀ = Σ A_i A_iᵀ`, its diagonal made non-negative.
///
/// Row `i`'s reflection maps the row's entries in columns `i..N S` onto column `i`; it
/// is orthogonal, so `A Aᵀ` is kept exactly in exact arithmetic and to the backward
/// rounding of an orthogonal transformation (`O(u) ‖A‖²`) in floating point.
#[inline]
fn compress<T: Real, const S: usize, const N: usize>(a: [SMatrix<T, S, S>; N]) -> SMatrix<T, S, S> {
    // Row-major copy: rows[r][b] is row r of block b, so each reflection streams rows.
    let mut rows = [[[T::zero(); S]; N]; S];
    for (b, blk) in a.iter().enumerate() {
        for j in 0..S {
            for r in 0..S {
                rows[r][b][j] = blk[(r, j)];
            }
        }
    }
    let mut l = SMatrix::<T, S, S>::zeros();
    for i in 0..S {
        let (head, tail) = rows.split_at_mut(i + 1);
        // x = row i, columns i.. of the whole array. The reflection is I - v vᵀ / d with
        // v = x - α e_i, α = -sign(x0) ‖x‖ (no cancellation in x0 - α) and
        // d = vᵀv / 2 = σ + |x0| ‖x‖. A row r maps to r - (r·v / d) v with
        // r·v = r·x - α r_i: its dot with x does not wait for the square root.
        let x = &head[i];
        let sigma = dot_from(x, x, i);
        let mut dots = [T::zero(); S];
        for (r, row) in tail.iter().enumerate() {
            dots[r] = dot_from(row, x, i);
        }
        let x0 = x[0][i];
        let (_, alpha, denom) = reflector(sigma, x0);
        l[(i, i)] = alpha.abs();
        // Sign flip of column i (orthogonal) for a non-negative diagonal.
        let sign = if alpha < T::zero() {
            -T::one()
        } else {
            T::one()
        };
        if denom > T::zero() {
            let mut v = *x;
            v[0][i] = x0 - alpha;
            let inv = T::one() / denom;
            for (r, row) in tail.iter_mut().enumerate() {
                let w = (dots[r] - alpha * row[0][i]) * inv;
                for j in i..S {
                    row[0][j] -= w * v[0][j];
                }
                for b in 1..N {
                    for j in 0..S {
                        row[b][j] -= w * v[b][j];
                    }
                }
            }
        }
        for (r, row) in tail.iter().enumerate() {
            l[(i + 1 + r, i)] = row[0][i] * sign;
        }
    }
    l
}

/// `Σ_b Σ_j a[b][j] c[b][j]` over the columns `from..` of block 0 and all of the others,
/// with two accumulators per block (a shorter dependency chain than one running sum).
#[inline(always)]
fn dot_from<T: Real, const S: usize, const N: usize>(
    a: &[[T; S]; N],
    c: &[[T; S]; N],
    from: usize,
) -> T {
    let mut total = T::zero();
    for b in 0..N {
        let start = if b == 0 { from } else { 0 };
        let (mut even, mut odd) = (T::zero(), T::zero());
        let mut j = start;
        while j + 1 < S {
            even += a[b][j] * c[b][j];
            odd += a[b][j + 1] * c[b][j + 1];
            j += 2;
        }
        if j < S {
            even += a[b][j] * c[b][j];
        }
        total += even + odd;
    }
    total
}

/// What the caller knows of a prior factor's shape (checked otherwise).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PriorShape {
    /// Nothing: the update tests it.
    Unknown,
    /// Lower triangular (a prediction's factor).
    Lower,
    /// The per-axis pattern of [`factor_axes_uncoupled`] (a per-axis prediction's
    /// factor): the update need not test it again (issue 14, as the Joseph step's
    /// `predict_split`).
    Axes,
}

/// `x_{k|k-1}` in factored form: `m⁻ = T m`, `L⁻ = tria([T L, Q^{1/2}])`; `q_axes` the
/// model's per-axis `Q` factor ([`process_axes_factor`]) when it has one.
#[cfg(test)]
#[inline(always)]
pub(crate) fn predict_sqrt<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    q_sqrt: &SMatrix<T, S, S>,
    q_lower: bool,
    q_axes: Option<&SMatrix<T, S, S>>,
    state: &SqrtGaussian<T, S>,
) -> SqrtGaussian<T, S> {
    // A separable model (`q_axes`: [`process_axes_factor`]) from a factor without
    // cross-axis entries: one 2x4 array per axis (issue 14, [`predict_axes_sqrt`]).
    predict_sqrt_split(model, q_sqrt, q_lower, q_axes, state).0
}

/// [`predict_sqrt`] with the shape of the predicted factor: [`PriorShape::Axes`] when it
/// ran per axis, else [`PriorShape::Lower`].
#[inline(always)]
pub(crate) fn predict_sqrt_split<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    q_sqrt: &SMatrix<T, S, S>,
    q_lower: bool,
    q_axes: Option<&SMatrix<T, S, S>>,
    state: &SqrtGaussian<T, S>,
) -> (SqrtGaussian<T, S>, PriorShape) {
    if let (Some(q_axes), Some((a, b))) = (q_axes, model.structure.kinematic)
        && model.structure.process_split
        && factor_axes_uncoupled(&state.sqrt_cov)
    {
        return (predict_axes_sqrt(q_axes, state, a, b), PriorShape::Axes);
    }
    (
        predict_sqrt_joint(model, q_sqrt, q_lower, state),
        PriorShape::Lower,
    )
}

/// [`predict_sqrt`] by the joint arrays.
#[inline(always)]
fn predict_sqrt_joint<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    q_sqrt: &SMatrix<T, S, S>,
    q_lower: bool,
    state: &SqrtGaussian<T, S>,
) -> SqrtGaussian<T, S> {
    let tl = model.transition_times(&state.sqrt_cov);
    // The paper's transition with triangular factors (every factor the paper-structure
    // update returns, a Cholesky `Q^{1/2}`): the reflections over the array's non-zero
    // columns only; anything else the dense array.
    // (`q_lower`: whether `q_sqrt` is lower triangular, checked once by the caller.)
    let (mean, sqrt_cov) = match model.structure.kinematic {
        Some((a, b)) if S <= 12 && q_lower && is_lower_triangular(&state.sqrt_cov) => {
            // T m = (p + a v, b v), as `transition_times`.
            let d = S / 2;
            let m = &state.mean;
            let mean =
                SVector::<T, S>::from_fn(|i, _| if i < d { m[i] + a * m[d + i] } else { b * m[i] });
            (mean, compress_kinematic(&tl, q_sqrt))
        }
        _ => (model.transition() * state.mean, compress([tl, *q_sqrt])),
    };
    SqrtGaussian { mean, sqrt_cov }
}

/// [`compress`]`([T L, Q^{1/2}])` when `T = [[I, a I], [0, b I]]` (blocks of `d = S / 2`)
/// and both `L` and `Q^{1/2}` are lower triangular: the same reflections, over the
/// columns that can be non-zero only.
///
/// Row `i` of `T L` is zero right of column `d + i` (`L[i, j] + a L[d + i, j]` for a
/// position row, `b L[i, j]` for a velocity row) and row `i` of `Q^{1/2}` right of
/// column `i`. Reflection `k` mixes columns `k..=d + k` of the first block and `0..=k`
/// of the second, inside row `i`'s pattern for every `k < i`, so row `i` meets
/// reflection `i` with that pattern still: `min(d + 1, S - i) + i + 1` columns instead
/// of `2 S - i` (for the 4x2 model 4, 5, 5, 5 instead of 8, 7, 6, 5).
#[inline(always)]
fn compress_kinematic<T: Real, const S: usize>(
    tl: &SMatrix<T, S, S>,
    q_sqrt: &SMatrix<T, S, S>,
) -> SMatrix<T, S, S> {
    compress_kinematic_by(tl, q_sqrt, |i| (S / 2 + i + 1).min(S))
}

/// [`compress_kinematic`] with the end `hi(i)` of row `i`'s columns in `T L` given (a
/// constant function of the row, folded at compile time).
#[inline(always)]
fn compress_kinematic_by<T: Real, const S: usize>(
    tl: &SMatrix<T, S, S>,
    q_sqrt: &SMatrix<T, S, S>,
    hi: impl Fn(usize) -> usize + Copy,
) -> SMatrix<T, S, S> {
    // Row-major copies: a[r] is row r of T L, b[r] of Q^{1/2}.
    let mut a = [[T::zero(); S]; S];
    let mut b = [[T::zero(); S]; S];
    for r in 0..S {
        for j in 0..S {
            a[r][j] = tl[(r, j)];
            b[r][j] = q_sqrt[(r, j)];
        }
    }
    let mut l = SMatrix::<T, S, S>::zeros();
    // One call per row with the row as a constant, so that every column range is known
    // at compile time and the loops unroll (with a runtime row index they did not, and
    // the skipped columns cost more than they saved).
    macro_rules! rows {
        ($($i:literal)*) => {
            $(
                if $i < S {
                    reflect_kinematic_row::<T, S, $i>(&mut a, &mut b, &mut l, hi($i));
                }
            )*
        };
    }
    rows!(0 1 2 3 4 5 6 7 8 9 10 11);
    l
}

/// Reflection `I` of [`compress_kinematic`]: row `I`'s columns `a[I][I..hi]` and
/// `b[I][..=I]` (`hi = min(d + I + 1, S)` there) mapped onto column `I`, as in [`compress`]
/// (`I - v vᵀ / d` with `v = x - α e_I`, `α = -sign(x0) ‖x‖`, `d = σ + |x0| ‖x‖`, each
/// row's dot with `x` taken before the square root); column `I` of `l` written.
#[inline(always)]
fn reflect_kinematic_row<T: Real, const S: usize, const I: usize>(
    a: &mut [[T; S]; S],
    b: &mut [[T; S]; S],
    l: &mut SMatrix<T, S, S>,
    hi: usize,
) {
    let xa = a[I];
    let xb = b[I];
    let dot = |ra: &[T; S], rb: &[T; S]| {
        let (mut sa, mut sb) = (T::zero(), T::zero());
        for j in I..hi {
            sa += ra[j] * xa[j];
        }
        for j in 0..=I {
            sb += rb[j] * xb[j];
        }
        sa + sb
    };
    let sigma = dot(&xa, &xb);
    let mut dots = [T::zero(); S];
    for r in (I + 1)..S {
        dots[r] = dot(&a[r], &b[r]);
    }
    let x0 = xa[I];
    let (_, alpha, denom) = reflector(sigma, x0);
    l[(I, I)] = alpha.abs();
    let sign = if alpha < T::zero() {
        -T::one()
    } else {
        T::one()
    };
    if denom > T::zero() {
        let mut va = xa;
        va[I] = x0 - alpha;
        let inv = T::one() / denom;
        for r in (I + 1)..S {
            let w = (dots[r] - alpha * a[r][I]) * inv;
            for j in I..hi {
                a[r][j] -= w * va[j];
            }
            for j in 0..=I {
                b[r][j] -= w * xb[j];
            }
        }
    }
    for r in (I + 1)..S {
        l[(r, I)] = a[r][I] * sign;
    }
}

/// The array update of a factored prior with `fix`; `r_sqrt` is the Cholesky factor of
/// the full `R` (used for full fixes; a partial fix refactors the observed block).
pub(crate) fn update_sqrt<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    r_sqrt: &SMatrix<T, M, M>,
    prior: &SqrtGaussian<T, S>,
    shape: PriorShape,
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Result<(SqrtGaussian<T, S>, Update<T, S, M>)> {
    let (posterior, u) =
        update_sqrt_scored::<T, S, M, true>(model, r_sqrt, prior, shape, fix, step)?;
    match u {
        Some(u) => Ok((posterior, u)),
        // SCORE = true always returns the update.
        None => Err(Error::NonFinite {
            what: "filtered state (a fix too large to condition on)",
            index: step.unwrap_or(0),
        }),
    }
}

/// The array update; with `SCORE` also the [`Update`] (the posterior's `L Lᵀ`, the
/// innovation covariance and the log-likelihood term), without it only the factored
/// posterior (the same, bit for bit) and the same errors. `shape`: what the caller
/// knows of the prior factor (a prediction's: lower triangular, or per axis); else it
/// is checked.
#[inline(always)]
fn update_sqrt_scored<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    model: &LinearGaussian<T, S, M>,
    r_sqrt: &SMatrix<T, M, M>,
    prior: &SqrtGaussian<T, S>,
    shape: PriorShape,
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Result<(SqrtGaussian<T, S>, Option<Update<T, S, M>>)> {
    if let Some(i) = fix.first_non_finite() {
        return Err(Error::NonFinite {
            what: "fix",
            index: step.unwrap_or(i),
        });
    }
    let full = fix.is_full();
    let observed = if full { M } else { fix.observed_count() };
    if observed == 0 {
        let u = SCORE.then(|| Update {
            posterior: prior.to_gaussian(),
            innovation: SVector::zeros(),
            innovation_cov: SMatrix::zeros(),
            nis: T::zero(),
            log_likelihood: T::zero(),
            observed: 0,
        });
        return Ok((*prior, u));
    }
    // The paper's radar with a diagonal `R` on a factor without cross-axis entries:
    // one scalar update per axis (issue 14, [`update_axes_sqrt`]).
    if model.structure.axes_split
        && (shape == PriorShape::Axes || factor_axes_uncoupled(&prior.sqrt_cov))
    {
        return update_axes_sqrt::<T, S, M, SCORE>(r_sqrt, prior, fix, observed, step);
    }
    let (a11, cl, innovation) = pre_array_top(model, r_sqrt, prior, fix, full, step)?;
    // The paper's structure (`C = [I 0]`) with a lower-triangular prior factor (every
    // predicted one is) takes the reduced array; anything else the full one. Both give
    // the same post-array blocks up to rounding (`tests/square_root_paper.rs`).
    let lower = model.structure.positions
        && (shape != PriorShape::Unknown || is_lower_triangular(&prior.sqrt_cov));
    let (a11, mut a21, a22) = if lower {
        reflect_positions(a11, &cl, &prior.sqrt_cov)
    } else {
        reflect_array(a11, &cl, &prior.sqrt_cov)
    };
    // Post-array [[S^{1/2}, 0], [K̄, L⁺]]: S^{1/2} S^{T/2} = C P⁻ Cᵀ + R,
    // K̄ = P⁻ Cᵀ S^{-T/2} (so K = K̄ S^{-1/2}), L⁺ L⁺ᵀ = P⁺. Positive diagonal by a
    // sign flip of columns (orthogonal).
    let mut s_sqrt = SMatrix::<T, M, M>::zeros();
    for j in 0..M {
        let flip = a11[(j, j)] < T::zero();
        for i in j..M {
            s_sqrt[(i, j)] = if flip { -a11[(i, j)] } else { a11[(i, j)] };
        }
        if flip {
            for i in 0..S {
                a21[(i, j)] = -a21[(i, j)];
            }
        }
    }
    // w = S^{-1/2} ν by forward substitution; NIS = |w|²; ln det S = 2 Σ ln S^{1/2}_ii.
    let mut w = innovation;
    for i in 0..M {
        let d = s_sqrt[(i, i)];
        if d.partial_cmp(&T::zero()) != Some(std::cmp::Ordering::Greater) {
            return Err(Error::NotPositiveDefinite {
                matrix: "innovation covariance",
                step,
            });
        }
        let mut v = w[i];
        for k in 0..i {
            v -= s_sqrt[(i, k)] * w[k];
        }
        w[i] = v / d;
    }
    let nis = w.norm_squared();
    let mean = prior.mean + a21 * w;
    let posterior = SqrtGaussian {
        mean,
        sqrt_cov: a22,
    };
    if !SCORE {
        // The same rejections as below: with every S^{1/2}_ii finite and positive (checked
        // above), ln det S is finite, so the term is finite exactly when the NIS is (the
        // sums differ only beyond 1e307, far past any factor the reflections produce).
        let diag: T = (0..M).map(|i| s_sqrt[(i, i)]).fold(T::zero(), |a, b| a + b);
        if !(nis + mean.sum() + diag).is_finite() || !a22.iter().all(|x| x.is_finite()) {
            return Err(overflow(step));
        }
        return Ok((posterior, None));
    }
    // ½ ln det S: one logarithm of the diagonal's product unless the product leaves the
    // floating-point range (as `SmallCholesky::ln_determinant`).
    let mut prod = T::one();
    for i in 0..M {
        prod *= s_sqrt[(i, i)];
    }
    let ln_det = if prod > c(1e-280) && prod < c(1e280) {
        prod.ln()
    } else {
        (0..M).fold(T::zero(), |s, i| s + s_sqrt[(i, i)].ln())
    };
    let log_likelihood =
        -(c::<T>(observed as f64 * LN_2PI) + ln_det * c::<T>(2.0) + nis) * c::<T>(0.5);
    if !(log_likelihood + mean.sum()).is_finite() || !a22.iter().all(|x| x.is_finite()) {
        return Err(overflow(step));
    }
    let mut innovation_cov = gram_lower(&s_sqrt);
    if !full {
        let obs = fix.observed();
        for j in 0..M {
            if !obs[j] {
                innovation_cov.row_mut(j).fill(T::zero());
                innovation_cov.column_mut(j).fill(T::zero());
            }
        }
    }
    let u = Update {
        posterior: Gaussian {
            mean,
            cov: if lower { gram_lower(&a22) } else { gram(&a22) },
        },
        innovation,
        innovation_cov,
        nis,
        log_likelihood,
        observed,
    };
    Ok((posterior, Some(u)))
}

/// The per-axis lower factor of `Q` when the model's prediction splits by axis
/// (`LinearGaussian::process_separable`: `T` kinematic, `Q` without cross-axis entries):
/// the `S x S` matrix whose only entries are, per axis `x` (position `x`, velocity
/// `v = S / 2 + x`), the 2x2 Cholesky factor `[[q_p, 0], [q_b, q_v]]` of
/// `[[Q_xx, Q_xv], [Q_vx, Q_vv]]` (`q_p = √Q_xx`, `q_b = Q_xv / q_p`,
/// `q_v = √(Q_vv - q_b²)`, a semi-definite block's factor with `q_p = 0` or `q_v = 0`).
/// Lower triangular with a non-negative diagonal and `F Fᵀ = Q`, so it is `Q`'s
/// Cholesky factor up to rounding; computed once per model. `None` when the model is
/// not separable or a block is not a finite positive semi-definite 2x2 matrix.
pub(crate) fn process_axes_factor<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
) -> Option<SMatrix<T, S, S>> {
    if !model.structure.process_split {
        return None;
    }
    axes_lower_factor(model.process_cov())
}

/// The per-axis lower factor of a covariance `q` without cross-axis entries (checked by
/// the caller, `crate::hot::axes_uncoupled`): per axis the 2x2 Cholesky factor of its
/// block, as [`process_axes_factor`] describes; `None` for an odd `S` or a block that is
/// not a finite positive semi-definite 2x2 matrix.
pub(crate) fn axes_lower_factor<T: Real, const S: usize>(
    q: &SMatrix<T, S, S>,
) -> Option<SMatrix<T, S, S>> {
    if !S.is_multiple_of(2) {
        return None;
    }
    let d = S / 2;
    let mut f = SMatrix::<T, S, S>::zeros();
    for x in 0..d {
        let v = d + x;
        let (pp, pv, vv) = (q[(x, x)], q[(v, x)], q[(v, v)]);
        if !(pp.is_finite() && pv.is_finite() && vv.is_finite()) || pp < T::zero() {
            return None;
        }
        let qp = pp.sqrt();
        let qb = if qp > T::zero() {
            pv / qp
        } else if pv == T::zero() {
            T::zero()
        } else {
            return None;
        };
        let rest = vv - qb * qb;
        if rest < -(vv.abs() * c::<T>(1e-12)) {
            // Not semi-definite beyond rounding.
            return None;
        }
        // A semi-definite block leaves a rounding-sized negative remainder.
        let qv = if rest > T::zero() {
            rest.sqrt()
        } else {
            T::zero()
        };
        f[(x, x)] = qp;
        f[(v, x)] = qb;
        f[(v, v)] = qv;
    }
    Some(f)
}

/// Whether a factor has the per-axis pattern: for an even `S`, every entry exactly
/// zero except, per axis `x` (velocity `v = S / 2 + x`), `(x, x)`, `(v, x)` and
/// `(v, v)` (lower triangular, without cross-axis entries). The per-step test of
/// [`predict_axes_sqrt`] and [`update_axes_sqrt`], the factor's counterpart of
/// `crate::hot::axes_uncoupled` (non-short-circuiting, so LLVM compares all entries at
/// once).
#[inline(always)]
pub(crate) fn factor_axes_uncoupled<T: Real, const S: usize>(l: &SMatrix<T, S, S>) -> bool {
    let d = S / 2;
    let mut ok = S.is_multiple_of(2);
    for j in 0..S {
        for i in 0..S {
            let kept = i == j || (j < d && i == j + d);
            if !kept {
                ok &= l[(i, j)] == T::zero();
            }
        }
    }
    ok
}

/// The square-root prediction `L⁻ = tria([T L, Q^{1/2}])` of a factor with the per-axis
/// pattern ([`factor_axes_uncoupled`]) under `T = [[I, a I], [0, b I]]` and the per-axis
/// `Q^{1/2}` of [`process_axes_factor`]: per axis, with `L_x = [[l_p, 0], [l_b, l_v]]`
/// and `Q_x^{1/2} = [[q_p, 0], [q_b, q_v]]`, the 2x4 pre-array
///
/// ```text
/// [F L_x, Q_x^{1/2}] = [[l_p + a l_b, a l_v, q_p, 0], [b l_b, b l_v, q_b, q_v]]
/// ```
///
/// lower-triangularised by one Householder reflection of its first row (as
/// [`compress`]: `v = x - α e_0`, `α = -sign(x_0) ‖x‖`, the second row's dot with `x`
/// taken before the square root) and the norm of the second row's remainder: two square
/// roots per axis, the axes' chains independent. The diagonal comes out non-negative
/// (the sign flip of [`compress`]), the cross-axis entries exactly zero; `L⁻ L⁻ᵀ` is the
/// joint prediction's to rounding (`tests/square_root_axes.rs`). The mean is
/// [`predict_sqrt`]'s kinematic mean.
#[inline(always)]
pub(crate) fn predict_axes_sqrt<T: Real, const S: usize>(
    q_axes: &SMatrix<T, S, S>,
    state: &SqrtGaussian<T, S>,
    a: T,
    b: T,
) -> SqrtGaussian<T, S> {
    let d = S / 2;
    let l = &state.sqrt_cov;
    let m = &state.mean;
    let mut mean = *m;
    let mut out = SMatrix::<T, S, S>::zeros();
    for x in 0..d {
        let v = d + x;
        mean[x] = m[x] + a * m[v];
        mean[v] = b * m[v];
        let (lp, lb, lv) = (l[(x, x)], l[(v, x)], l[(v, v)]);
        let (qp, qb, qv) = (q_axes[(x, x)], q_axes[(v, x)], q_axes[(v, v)]);
        // Row 0 = (x0, x1, qp, 0), row 1 = (y0, y1, qb, qv).
        let x0 = lp + a * lb;
        let x1 = a * lv;
        let y0 = b * lb;
        let y1 = b * lv;
        let sigma = x0 * x0 + x1 * x1 + qp * qp;
        let dot = y0 * x0 + y1 * x1 + qb * qp;
        let (norm, alpha, denom) = reflector(sigma, x0);
        let (mut z0, mut z1, mut z2) = (y0, y1, qb);
        if denom > T::zero() {
            let w = (dot - alpha * y0) / denom;
            z0 -= w * (x0 - alpha);
            z1 -= w * x1;
            z2 -= w * qp;
        }
        out[(x, x)] = norm;
        out[(v, x)] = if alpha < T::zero() { -z0 } else { z0 };
        out[(v, v)] = (z1 * z1 + z2 * z2 + qv * qv).sqrt();
    }
    SqrtGaussian {
        mean,
        sqrt_cov: out,
    }
}

/// The square-root update for the paper's radar `C = [I 0]` with a diagonal `R`
/// (`LinearGaussian::axes_separable`) of a prior factor with the per-axis pattern
/// ([`factor_axes_uncoupled`]); the fix finite with `observed > 0` components (checked
/// by the caller). Per observed axis `x`, with `L_x = [[a, 0], [b, c]]` and
/// `σ = R_xx^{1/2}` (`r_sqrt`'s diagonal), the array `[[σ, a, 0], [0, a, 0], [0, b, c]]`
/// lower-triangularised by one reflection of its first row:
///
/// ```text
/// s = √(σ² + a²)                 (S_x^{1/2}: S_x = a² + R_xx)
/// K̄ = (a², a b) / s,             w = ν_x / s,   m' = m + K̄ w
/// L⁺_x = [[a σ / s, 0], [b σ / s, c]]
/// ```
///
/// (`P⁺ = P - K̄ K̄ᵀ`: `a² σ² / s²`, `a b σ² / s²`, `c² + b² σ² / s²`); NIS `Σ w²`,
/// `ln det S = 2 ln Π s`. A lost axis is not updated (its row `[e_x, 0]` of the joint
/// array, which the reflections leave as it is: `s = 1`, `w = 0`). The results are the
/// joint array's ([`update_sqrt_scored`]'s other paths) to rounding
/// (`tests/square_root_axes.rs`); the factor stays in the per-axis pattern, with the
/// prior's diagonal signs (non-negative after a prediction).
#[inline(always)]
#[allow(clippy::type_complexity)]
fn update_axes_sqrt<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    r_sqrt: &SMatrix<T, M, M>,
    prior: &SqrtGaussian<T, S>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Result<(SqrtGaussian<T, S>, Option<Update<T, S, M>>)> {
    let obs = fix.observed();
    let mut mean = prior.mean;
    let mut l = prior.sqrt_cov;
    let mut innovation = SVector::<T, M>::zeros();
    let mut s_diag = SVector::<T, M>::repeat(T::one());
    let mut nis = T::zero();
    for x in 0..M {
        if !obs[x] {
            continue;
        }
        let v = M + x;
        let (a, b) = (l[(x, x)], l[(v, x)]);
        let sigma = r_sqrt[(x, x)];
        let s = (sigma * sigma + a * a).sqrt();
        // Also rejects NaN.
        if s.partial_cmp(&T::zero()) != Some(std::cmp::Ordering::Greater) {
            return Err(Error::NotPositiveDefinite {
                matrix: "innovation covariance",
                step,
            });
        }
        let inv = T::one() / s;
        let nu = fix.value()[x] - prior.mean[x];
        innovation[x] = nu;
        let w = nu * inv;
        nis += w * w;
        s_diag[x] = s;
        let aw = a * w * inv;
        mean[x] += a * aw;
        mean[v] += b * aw;
        let t = sigma * inv;
        l[(x, x)] = a * t;
        l[(v, x)] = b * t;
    }
    let posterior = SqrtGaussian { mean, sqrt_cov: l };
    if !SCORE {
        let diag: T = (0..M).map(|i| s_diag[i]).fold(T::zero(), |a, b| a + b);
        if !(nis + mean.sum() + diag).is_finite() || !l.iter().all(|x| x.is_finite()) {
            return Err(overflow(step));
        }
        return Ok((posterior, None));
    }
    let mut prod = T::one();
    for i in 0..M {
        prod *= s_diag[i];
    }
    let ln_det = if prod > c(1e-280) && prod < c(1e280) {
        prod.ln()
    } else {
        (0..M).fold(T::zero(), |s, i| s + s_diag[i].ln())
    };
    let log_likelihood =
        -(c::<T>(observed as f64 * LN_2PI) + ln_det * c::<T>(2.0) + nis) * c::<T>(0.5);
    if !(log_likelihood + mean.sum()).is_finite() || !l.iter().all(|x| x.is_finite()) {
        return Err(overflow(step));
    }
    let mut innovation_cov = SMatrix::<T, M, M>::zeros();
    for x in 0..M {
        if obs[x] {
            innovation_cov[(x, x)] = s_diag[x] * s_diag[x];
        }
    }
    let cov = axes_gram::<T, S, M>(&l);
    let u = Update {
        posterior: Gaussian { mean, cov },
        innovation,
        innovation_cov,
        nis,
        log_likelihood,
        observed,
    };
    Ok((posterior, Some(u)))
}

/// The per-axis predict-then-update of [`SquareRootFilter::step`] and
/// [`SquareRootFilter::step_lean`] in one pass (issue 14): per axis, the factor of the
/// posterior from the 2x4 prediction array's Gram entries, with two square roots and
/// one division instead of the three square roots and two divisions of
/// [`predict_axes_sqrt`] followed by [`update_axes_sqrt`] (on the project's AMD EPYC
/// machine a square root or a division costs several times an addition, and they made
/// the factored step 2x the Joseph step; measured in `docs/benchmarks.md`, "The fused
/// per-axis square-root step").
///
/// With the prediction array's rows `r₀ = (x₀, x₁, q_p, 0)`, `r₁ = (y₀, y₁, q_b, q_v)`
/// of [`predict_axes_sqrt`], `σ_p = |r₀|²`, `δ = r₀ · r₁` and the Gram determinant
/// `Δ = |r₀|² |r₁|² - δ²` taken as the sum of the squares of the array's six 2x2 minors
/// (Lagrange's identity: no difference of squares, so the determinant is non-negative
/// exactly; each minor is a difference of products, with an error of the order of a
/// reflection's, `ε |r₀| |r₁|`, not the `√ε` relative loss of `σ_p |r₁|² - δ²` when the
/// rows are nearly parallel), the prediction is `P⁻ = [[σ_p, δ], [δ, |r₁|²]]` with Cholesky factor
/// `[[√σ_p, 0], [δ / √σ_p, √(Δ / σ_p)]]`, and the scalar update by `σ = R_xx^{1/2}`
/// (`s² = σ_p + σ²`) gives
///
/// ```text
/// g = √(σ_p s²),   L⁺_xx = σ σ_p / g,   L⁺_vx = σ δ / g,   L⁺_vv = √(Δ / σ_p)
/// m⁺ = m⁻ + (σ_p, δ) ν / s²,   NIS term ν² / s²,   ln det S term ln s²
/// ```
///
/// (`P⁺ = P⁻ - K S Kᵀ`: `σ_p σ² / s²`, `δ σ² / s²`, `|r₁|² - δ² / s²`, whose factor's
/// last entry is `√(|r₁|² - δ² / σ_p)`, the root above; `1 / s²` and `1 / σ_p` from
/// `1 / g`). Every entry of the factor is a ratio of sums of squares and
/// products of the array's entries, so the factor is a valid one (non-negative
/// diagonal) by construction, as the reflections' is; the results are those of the
/// two-function path to rounding (`tests/square_root_axes.rs`). A lost axis is only
/// predicted. `None` (nothing computed) when the fix has a non-finite component or no
/// observed one, or an axis has `σ_p s²` zero or beyond the floating-point range or
/// its Gram determinant beyond it: the caller takes the two-function path, which
/// reports or handles those. (A determinant below the range, entries of the factor
/// under about `1e-77` in f64 or `1e-10` in f32, would round the last entry to zero.)
#[inline(always)]
#[allow(clippy::type_complexity)]
fn step_axes_sqrt<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    q_axes: &SMatrix<T, S, S>,
    r_sqrt: &SMatrix<T, M, M>,
    state: &SqrtGaussian<T, S>,
    (a, b): (T, T),
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Option<Result<(SqrtGaussian<T, S>, Option<Update<T, S, M>>)>> {
    if 2 * M != S || fix.first_non_finite().is_some() {
        return None;
    }
    let observed = if fix.is_full() {
        M
    } else {
        fix.observed_count()
    };
    if observed == 0 {
        return None;
    }
    let obs = fix.observed();
    let l0 = &state.sqrt_cov;
    let m0 = &state.mean;
    let mut mean = *m0;
    let mut l = SMatrix::<T, S, S>::zeros();
    let mut innovation = SVector::<T, M>::zeros();
    let mut s2_diag = SVector::<T, M>::repeat(T::one());
    let mut nis = T::zero();
    for x in 0..M {
        let v = M + x;
        let pm_x = m0[x] + a * m0[v];
        let pm_v = b * m0[v];
        let (lp, lb, lv) = (l0[(x, x)], l0[(v, x)], l0[(v, v)]);
        let (qp, qb, qv) = (q_axes[(x, x)], q_axes[(v, x)], q_axes[(v, v)]);
        let x0 = lp + a * lb;
        let x1 = a * lv;
        let y0 = b * lb;
        let y1 = b * lv;
        let sigma_p = x0 * x0 + x1 * x1 + qp * qp;
        let delta = y0 * x0 + y1 * x1 + qb * qp;
        // Lagrange's identity over the column pairs (0,1), (0,2), (0,3), (1,2), (1,3),
        // (2,3) of [r₀; r₁].
        let m01 = x0 * y1 - x1 * y0;
        let m02 = x0 * qb - qp * y0;
        let m12 = x1 * qb - qp * y1;
        // (Column 3 of r₀ is zero: its three minors' squares sum to σ_p q_v².)
        let gram = m01 * m01 + m02 * m02 + m12 * m12 + sigma_p * (qv * qv);
        // A fourth power of the factor's entries: beyond the range (where the
        // reflections' squares are not) the two-function path takes the step.
        if !gram.is_finite() {
            return None;
        }
        // σ for an observed axis; a lost axis's factor is the prediction's, the same
        // formulas with σ = 1 and no update of the mean (see below).
        let sigma = if obs[x] { r_sqrt[(x, x)] } else { T::one() };
        let s2 = sigma_p + sigma * sigma;
        let g = (sigma_p * s2).sqrt();
        if !(g > T::zero() && g.is_finite()) {
            return None;
        }
        let ig = T::one() / g;
        let inv_sigma_p = s2 * ig * ig;
        let pc = (gram * inv_sigma_p).sqrt();
        l[(v, v)] = pc;
        if !obs[x] {
            // The prediction's factor [[√σ_p, 0], [δ / √σ_p, pc]] (one more square root:
            // a lost axis is rare).
            let root = sigma_p.sqrt();
            l[(x, x)] = root;
            l[(v, x)] = delta / root;
            mean[x] = pm_x;
            mean[v] = pm_v;
            continue;
        }
        let inv_s2 = sigma_p * ig * ig;
        let nu = fix.value()[x] - pm_x;
        innovation[x] = nu;
        let w = nu * inv_s2;
        nis += nu * w;
        s2_diag[x] = s2;
        mean[x] = pm_x + sigma_p * w;
        mean[v] = pm_v + delta * w;
        let t = sigma * ig;
        l[(x, x)] = sigma_p * t;
        l[(v, x)] = delta * t;
    }
    let finite_factor = (0..M).all(|x| {
        let v = M + x;
        l[(x, x)].is_finite() && l[(v, x)].is_finite() && l[(v, v)].is_finite()
    });
    let posterior = SqrtGaussian { mean, sqrt_cov: l };
    if !SCORE {
        if !(nis + mean.sum()).is_finite() || !finite_factor {
            return Some(Err(overflow(step)));
        }
        return Some(Ok((posterior, None)));
    }
    // ln det S = Σ ln s² over the observed axes (1 for a lost one): one logarithm of
    // the product unless it leaves the floating-point range.
    let mut prod = T::one();
    for i in 0..M {
        prod *= s2_diag[i];
    }
    let ln_det = if prod > c(1e-280) && prod < c(1e280) {
        prod.ln()
    } else {
        (0..M).fold(T::zero(), |s, i| s + s2_diag[i].ln())
    };
    let log_likelihood = -(c::<T>(observed as f64 * LN_2PI) + ln_det + nis) * c::<T>(0.5);
    if !(log_likelihood + mean.sum()).is_finite() || !finite_factor {
        return Some(Err(overflow(step)));
    }
    let mut innovation_cov = SMatrix::<T, M, M>::zeros();
    for x in 0..M {
        if obs[x] {
            innovation_cov[(x, x)] = s2_diag[x];
        }
    }
    let cov = axes_gram::<T, S, M>(&l);
    let u = Update {
        posterior: Gaussian { mean, cov },
        innovation,
        innovation_cov,
        nis,
        log_likelihood,
        observed,
    };
    Some(Ok((posterior, Some(u))))
}

/// `L Lᵀ` of a factor with the per-axis pattern ([`factor_axes_uncoupled`]): per axis
/// `x` (velocity `v = M + x`) with `L_x = [[a, 0], [b, c]]`, the block `[[a², a b], [a b,
/// b² + c²]]`, zeros elsewhere (the updates' posterior covariance).
#[inline(always)]
fn axes_gram<T: Real, const S: usize, const M: usize>(l: &SMatrix<T, S, S>) -> SMatrix<T, S, S> {
    let mut cov = SMatrix::<T, S, S>::zeros();
    for x in 0..M {
        let v = M + x;
        let (a, b, cc) = (l[(x, x)], l[(v, x)], l[(v, v)]);
        cov[(x, x)] = a * a;
        let xv = b * a;
        cov[(x, v)] = xv;
        cov[(v, x)] = xv;
        cov[(v, v)] = b * b + cc * cc;
    }
    cov
}

fn overflow(step: Option<usize>) -> Error {
    Error::NonFinite {
        what: "filtered state (a fix too large to condition on)",
        index: step.unwrap_or(0),
    }
}

/// The top block row of the update's pre-array `[[R^{1/2}, C L⁻], [0, L⁻]]`: `R^{1/2}`
/// (of the observed block), `C L⁻`, and the innovation, for any `C`. A lost component
/// `j` gets the row `[e_j, 0]` (a unit, uncorrelated measurement of nothing), which the
/// reflections leave as it is: exactly the reduced measurement equation.
#[inline(always)]
#[allow(clippy::type_complexity)]
fn pre_array_top<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    r_sqrt: &SMatrix<T, M, M>,
    prior: &SqrtGaussian<T, S>,
    fix: &Fix<T, M>,
    full: bool,
    step: Option<usize>,
) -> Result<(SMatrix<T, M, M>, SMatrix<T, M, S>, SVector<T, M>)> {
    let l = &prior.sqrt_cov;
    // C L⁻ (M x S) and the predicted measurement C m⁻.
    let (mut cl, predicted_y): (SMatrix<T, M, S>, SVector<T, M>) = match model.structure.selection {
        // `C = [I 0]`: the selection's indices known at compile time.
        _ if model.structure.positions => (
            SMatrix::from_fn(|i, j| l[(i, j)]),
            SVector::from_fn(|i, _| prior.mean[i]),
        ),
        Some(sel) => (
            SMatrix::from_fn(|i, j| l[(sel[i], j)]),
            SVector::from_fn(|i, _| prior.mean[sel[i]]),
        ),
        None => (model.observation() * l, model.observation() * prior.mean),
    };
    let mut innovation = fix.value() - predicted_y;
    // The pre-array [[R^{1/2}, C L⁻], [0, L⁻]]; a lost component j gets the row
    // [e_j, 0] (a unit, uncorrelated measurement of nothing), which the reflections
    // leave as it is: exactly the reduced measurement equation.
    let a11 = if full {
        *r_sqrt
    } else {
        let obs = fix.observed();
        let r = model.obs_cov();
        let r_obs = SMatrix::<T, M, M>::from_fn(|i, j| {
            if obs[i] && obs[j] {
                r[(i, j)]
            } else if i == j {
                T::one()
            } else {
                T::zero()
            }
        });
        for j in 0..M {
            if !obs[j] {
                innovation[j] = T::zero();
                cl.row_mut(j).fill(T::zero());
            }
        }
        lower_cholesky(&r_obs).ok_or(Error::NotPositiveDefinite {
            matrix: "radar covariance of the observed components",
            step,
        })?
    };
    Ok((a11, cl, innovation))
}

/// Lower-triangularises the pre-array's rows `0..M` (`[top_l | top_r]` over
/// `[bot_l | bot_r]`) by `M` Householder reflections from the right: row `i`'s acts on
/// column `i` of the left block column (the entries right of the diagonal there are
/// zero, `R^{1/2}` being lower triangular) and on the whole right block column:
/// `v = (x0 - α, top_r[i])`, `vᵀv = 2 (σ + |x0| ‖x‖)`. The right block column of the
/// top rows comes out zero.
#[inline(always)]
fn reflect_top_rows<T: Real, const M: usize, const W: usize, const B: usize>(
    top_l: &mut [[T; M]; M],
    top_r: &mut [[T; W]; M],
    bot_l: &mut [[T; M]; B],
    bot_r: &mut [[T; W]; B],
) {
    // One call per row with the row as a constant (see `compress_kinematic`); beyond 12
    // measured components, a loop.
    if M > 12 {
        for i in 0..M {
            reflect_top_row(i, top_l, top_r, bot_l, bot_r);
        }
        return;
    }
    macro_rules! rows {
        ($($i:literal)*) => {
            $(
                if $i < M {
                    reflect_top_row($i, top_l, top_r, bot_l, bot_r);
                }
            )*
        };
    }
    rows!(0 1 2 3 4 5 6 7 8 9 10 11);
}

/// Reflection `i` of [`reflect_top_rows`].
#[inline(always)]
fn reflect_top_row<T: Real, const M: usize, const W: usize, const B: usize>(
    i: usize,
    top_l: &mut [[T; M]; M],
    top_r: &mut [[T; W]; M],
    bot_l: &mut [[T; M]; B],
    bot_r: &mut [[T; W]; B],
) {
    let x0 = top_l[i][i];
    let vr = [top_r[i]];
    let sigma = x0 * x0 + dot_from(&vr, &vr, 0);
    // r·v = r·x - α r_i, the dot with x before the square root (as in `compress`).
    let mut dots_top = [T::zero(); M];
    for r in (i + 1)..M {
        dots_top[r] = top_l[r][i] * x0 + dot_from(&[top_r[r]], &vr, 0);
    }
    let mut dots_bot = [T::zero(); B];
    for r in 0..B {
        dots_bot[r] = bot_l[r][i] * x0 + dot_from(&[bot_r[r]], &vr, 0);
    }
    let (_, alpha, denom) = reflector(sigma, x0);
    top_l[i][i] = alpha;
    top_r[i] = [T::zero(); W];
    if denom == T::zero() {
        return;
    }
    let v0 = x0 - alpha;
    let inv = T::one() / denom;
    let vr = vr[0];
    let reflect = |left: &mut T, right: &mut [T; W], dot: T| {
        let w = (dot - alpha * *left) * inv;
        *left -= w * v0;
        for j in 0..W {
            right[j] -= w * vr[j];
        }
    };
    for r in (i + 1)..M {
        let (left, right) = (&mut top_l[r][i], &mut top_r[r]);
        reflect(left, right, dots_top[r]);
    }
    for r in 0..B {
        let (left, right) = (&mut bot_l[r][i], &mut bot_r[r]);
        reflect(left, right, dots_bot[r]);
    }
}

/// The post-array blocks `(A11, A21, A22)` of the update for any `C` and prior factor
/// `l`: the pre-array `[[R^{1/2}, C L⁻], [0, L⁻]]` (`a11 = R^{1/2}`, `cl = C L⁻` from
/// [`pre_array_top`]) lower-triangularised by `M` Householder reflections. `A22` need
/// not be triangular.
#[inline(always)]
#[allow(clippy::type_complexity)]
fn reflect_array<T: Real, const S: usize, const M: usize>(
    a11: SMatrix<T, M, M>,
    cl: &SMatrix<T, M, S>,
    l: &SMatrix<T, S, S>,
) -> (SMatrix<T, M, M>, SMatrix<T, S, M>, SMatrix<T, S, S>) {
    // Row-major copies of the blocks: top rows [a11 | cl], bottom rows [a21 | a22].
    let mut top_l = [[T::zero(); M]; M];
    let mut top_r = [[T::zero(); S]; M];
    for r in 0..M {
        for j in 0..M {
            top_l[r][j] = a11[(r, j)];
        }
        for j in 0..S {
            top_r[r][j] = cl[(r, j)];
        }
    }
    let mut bot_l = [[T::zero(); M]; S];
    let mut bot_r = [[T::zero(); S]; S];
    for r in 0..S {
        for j in 0..S {
            bot_r[r][j] = l[(r, j)];
        }
    }
    reflect_top_rows(&mut top_l, &mut top_r, &mut bot_l, &mut bot_r);
    let mut a11 = SMatrix::<T, M, M>::zeros();
    for r in 0..M {
        for j in 0..M {
            a11[(r, j)] = top_l[r][j];
        }
    }
    let mut a21 = SMatrix::<T, S, M>::zeros();
    let mut a22 = SMatrix::<T, S, S>::zeros();
    for r in 0..S {
        for j in 0..M {
            a21[(r, j)] = bot_l[r][j];
        }
        for j in 0..S {
            a22[(r, j)] = bot_r[r][j];
        }
    }
    (a11, a21, a22)
}

/// Whether a square matrix is lower triangular (every entry right of the diagonal
/// exactly zero).
#[inline(always)]
fn is_lower_triangular<T: Real, const S: usize>(l: &SMatrix<T, S, S>) -> bool {
    let mut zero = true;
    for j in 1..S {
        for i in 0..j {
            zero &= l[(i, j)] == T::zero();
        }
    }
    zero
}

/// The post-array blocks `(A11, A21, A22)` of the update when `C = [I 0]` (`S = 2 M`,
/// the paper's position radar) and the prior factor `l` is lower triangular; `A22` comes
/// out lower triangular.
///
/// # Math
///
/// `C L⁻ = [F, 0]` with `F` the leading `M x M` block of `L⁻` (lower triangular), so the
/// full pre-array's reflections mix only its first `2 M` columns and act on the bottom
/// rows `[0, X, Y]` (`X = L⁻[:, ..M]`, `Y = L⁻[:, M..]`) through the reduced array
///
/// ```text
/// [[R^{1/2}, F], [0, I_M]] Θ = [[S^{1/2}, 0], [K̄₂, N]]     (Θ orthogonal, 2M x 2M)
/// ```
///
/// as `[0, X] Θ = [X K̄₂, X N]`: `K̄ = X K̄₂`, `L⁺ = [X N, Y]`. Reflecting the reduced
/// array's bottom rows too (its `N` block, columns the top rows no longer touch) makes
/// `N` lower triangular, hence `L⁺`: the next prediction starts from a triangular
/// factor and the next update comes back here. `2 M` reflections of `2 M` columns
/// instead of `M` of `M + S` over `M + S` rows.
///
/// # References
///
/// M. Morf, T. Kailath, IEEE TAC 20(4), 1975 (the array form); the reduction is the
/// block structure of the pre-array (Kailath, Sayed, Hassibi, *Linear Estimation*,
/// 2000, sec. 12.3, on exploiting zero patterns of array algorithms).
#[inline(always)]
#[allow(clippy::type_complexity)]
fn reflect_positions<T: Real, const S: usize, const M: usize>(
    a11: SMatrix<T, M, M>,
    cl: &SMatrix<T, M, S>,
    l: &SMatrix<T, S, S>,
) -> (SMatrix<T, M, M>, SMatrix<T, S, M>, SMatrix<T, S, S>) {
    let (a11, k2, n) = reduced_array(a11, cl);
    let (a21, a22) = positions_post(l, &k2, &n);
    (a11, a21, a22)
}

/// The reduced array `[[R^{1/2}, F], [0, I_M]]` of [`reflect_positions`] lower
/// triangularised: `(S^{1/2}` up to column signs`, K̄₂, N)`, `N` lower triangular with a
/// non-negative diagonal.
#[inline(always)]
#[allow(clippy::type_complexity)]
fn reduced_array<T: Real, const S: usize, const M: usize>(
    a11: SMatrix<T, M, M>,
    cl: &SMatrix<T, M, S>,
) -> (SMatrix<T, M, M>, SMatrix<T, M, M>, SMatrix<T, M, M>) {
    let mut top_l = [[T::zero(); M]; M];
    let mut top_r = [[T::zero(); M]; M];
    let mut bot_l = [[T::zero(); M]; M];
    let mut bot_r = [[T::zero(); M]; M];
    for r in 0..M {
        for j in 0..M {
            top_l[r][j] = a11[(r, j)];
            // F (a lost component's row zeroed by `pre_array_top`); right of column M,
            // C L⁻ is zero.
            top_r[r][j] = cl[(r, j)];
        }
        bot_r[r][r] = T::one();
    }
    reflect_top_rows(&mut top_l, &mut top_r, &mut bot_l, &mut bot_r);
    // N: the bottom rows' right block, reflected on its own (the top rows are zero
    // there now).
    let n = tria_square(bot_r);
    (
        SMatrix::from_fn(|i, j| top_l[i][j]),
        SMatrix::from_fn(|i, j| bot_l[i][j]),
        n,
    )
}

/// [`compress`]`([A])` of one square block held by rows, one reflection per row as a
/// constant (see [`compress_kinematic`]); the last row's is its entry's absolute value.
#[inline(always)]
fn tria_square<T: Real, const M: usize>(mut rows: [[T; M]; M]) -> SMatrix<T, M, M> {
    let mut l = SMatrix::<T, M, M>::zeros();
    if M > 12 {
        return compress([SMatrix::<T, M, M>::from_fn(|i, j| rows[i][j])]);
    }
    macro_rules! rows {
        ($($i:literal)*) => {
            $(
                if $i < M {
                    tria_square_row::<T, M, $i>(&mut rows, &mut l);
                }
            )*
        };
    }
    rows!(0 1 2 3 4 5 6 7 8 9 10 11);
    l
}

/// Reflection `I` of [`tria_square`]: row `I`'s columns `I..M` onto column `I`, as in
/// [`compress`].
#[inline(always)]
fn tria_square_row<T: Real, const M: usize, const I: usize>(
    rows: &mut [[T; M]; M],
    l: &mut SMatrix<T, M, M>,
) {
    let x = rows[I];
    let x0 = x[I];
    if I + 1 == M {
        // One column: the reflection is a sign.
        l[(I, I)] = x0.abs();
        return;
    }
    let dot = |r: &[T; M]| {
        let mut s = T::zero();
        for j in I..M {
            s += r[j] * x[j];
        }
        s
    };
    let sigma = dot(&x);
    let mut dots = [T::zero(); M];
    for r in (I + 1)..M {
        dots[r] = dot(&rows[r]);
    }
    let (_, alpha, denom) = reflector(sigma, x0);
    l[(I, I)] = alpha.abs();
    let sign = if alpha < T::zero() {
        -T::one()
    } else {
        T::one()
    };
    if denom > T::zero() {
        let mut v = x;
        v[I] = x0 - alpha;
        let inv = T::one() / denom;
        for r in (I + 1)..M {
            let w = (dots[r] - alpha * rows[r][I]) * inv;
            for j in I..M {
                rows[r][j] -= w * v[j];
            }
        }
    }
    for r in (I + 1)..M {
        l[(r, I)] = rows[r][I] * sign;
    }
}

/// `(X K̄₂, [X N, Y])` for the lower-triangular `l = [X, Y]` and the lower-triangular
/// `N`. The products run over whole (fixed) ranges: the terms with `X[i, k]`, `k > i`,
/// or `N[k, j]`, `k < j`, are exact zeros, so `X N` comes out exactly lower triangular.
#[inline(always)]
fn positions_post<T: Real, const S: usize, const M: usize>(
    l: &SMatrix<T, S, S>,
    k2: &SMatrix<T, M, M>,
    n: &SMatrix<T, M, M>,
) -> (SMatrix<T, S, M>, SMatrix<T, S, S>) {
    let x = l.fixed_columns::<M>(0);
    let a21 = x * k2;
    let xn = x * n;
    let mut a22 = *l;
    a22.fixed_columns_mut::<M>(0).copy_from(&xn);
    (a21, a22)
}

/// The [`crate::CovarianceUpdate::SquareRoot`] update of an unfactored prior, as
/// [`crate::KalmanFilter::update`] calls it: the prior is factored
/// ([`crate::psd_sqrt`]), updated by the array form, and multiplied back.
pub(crate) fn update_gaussian<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    let r_sqrt = lower_cholesky(model.obs_cov()).ok_or(Error::NotPositiveDefinite {
        matrix: "radar covariance",
        step,
    })?;
    let factored = SqrtGaussian {
        mean: prior.mean,
        sqrt_cov: psd_sqrt(&prior.cov),
    };
    update_sqrt(model, &r_sqrt, &factored, PriorShape::Unknown, fix, step).map(|(_, u)| u)
}

/// The output of the square-root batch filter: the same [`FilterOutput`] as the other
/// forms (covariances `L Lᵀ`), and the factors themselves.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SquareRootOutput<T: Real, const S: usize> {
    /// Beliefs, log-likelihood terms, NIS and observed counts, as every form gives them.
    pub output: FilterOutput<T, S>,
    /// The prior's factor.
    pub prior_sqrt: Option<SMatrix<T, S, S>>,
    /// The factors of `x_{k|k-1}`, `k = 1..n` (lower triangular).
    pub predicted_sqrt: Vec<SMatrix<T, S, S>>,
    /// The factors of `x_{k|k}`, `k = 1..n`.
    pub filtered_sqrt: Vec<SMatrix<T, S, S>>,
}

impl<T: Real, const S: usize> SquareRootOutput<T, S> {
    /// An empty output with room for `n` steps.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            output: FilterOutput::with_capacity(n),
            prior_sqrt: None,
            predicted_sqrt: Vec::with_capacity(n),
            filtered_sqrt: Vec::with_capacity(n),
        }
    }

    /// The number of steps.
    pub fn len(&self) -> usize {
        self.output.len()
    }

    /// Whether there are no steps.
    pub fn is_empty(&self) -> bool {
        self.output.is_empty()
    }
}

/// The square-root Kalman filter over a borrowed model: the same recursion as
/// [`crate::KalmanFilter`], carried by covariance factors.
///
/// # Math
///
/// With `L` a square root of `P` (`L Lᵀ = P`) and `tria(A)` the lower-triangular `L'`
/// with `L' L'ᵀ = A Aᵀ` (Householder reflections from the right, i.e. a QR of `Aᵀ`):
///
/// ```text
/// predict:  m⁻ = T m,        L⁻ = tria([T L, Q^{1/2}])
/// update:   [[R^{1/2}, C L⁻], [0, L⁻]] Θ = [[S^{1/2}, 0], [K̄, L⁺]]   (Θ orthogonal)
///           so S^{1/2} S^{T/2} = C P⁻ Cᵀ + R,  K̄ = P⁻ Cᵀ S^{-T/2},  L⁺ L⁺ᵀ = P⁺
///           w = S^{-1/2} ν,  m = m⁻ + K̄ w,  NIS = |w|²
/// ln p(y) = -½ (m_obs ln 2π + 2 Σ ln S^{1/2}_ii + |w|²)
/// ```
///
/// Every covariance is a product `L Lᵀ`: positive semi-definite whatever the rounding,
/// where Joseph's form can lose definiteness ([`crate::CovarianceUpdate::Joseph`]) with
/// a radar variance far below the prior's (`tests/square_root.rs`). A lost component
/// gets the pre-array row `[e_j, 0]`, which the reflections leave unchanged: the reduced
/// measurement equation, as in the other forms. A singular `Q` is factored exactly by
/// [`crate::psd_sqrt`].
///
/// With the paper's structure (`C = [I 0]`, `T = [[I, a I], [0, b I]]`, a Cholesky
/// `Q^{1/2}`) the same arrays are reduced to their non-zero blocks: the update reflects
/// the `2M x 2M` array `[[R^{1/2}, F], [0, I]]` (`F` the leading block of `L⁻`) and keeps
/// the posterior factor lower triangular, and the prediction reflects only the columns
/// of `[T L, Q^{1/2}]` that a triangular `L` can fill. The results are those of the full
/// arrays to rounding (`tests/square_root_paper.rs`); any other model, or a factor that
/// is not triangular, takes the full arrays. With a diagonal `R` and a `Q` without
/// cross-axis entries too ([`LinearGaussian::axes_separable`],
/// [`LinearGaussian::process_separable`]), a factor without cross-axis entries is
/// predicted and updated per axis (one 2x4 array and one scalar update per axis; issue
/// 14, `tests/square_root_axes.rs`), to rounding the joint arrays' results.
///
/// # References
///
/// P. G. Kaminski, A. E. Bryson, S. F. Schmidt, "Discrete square root filtering: a survey
/// of current techniques", IEEE Trans. Automatic Control 16(6), 1971; M. Morf,
/// T. Kailath, "Square-root algorithms for least-squares estimation", IEEE TAC 20(4),
/// 1975; M. S. Grewal, A. P. Andrews, *Kalman Filtering: Theory and Practice*, ch. 6.
#[derive(Debug, Clone, Copy)]
pub struct SquareRootFilter<'a, T: Real, const S: usize, const M: usize> {
    model: &'a LinearGaussian<T, S, M>,
    noise: NoiseFactors<T, S, M>,
    /// Whether `noise.process` is lower triangular (a Cholesky factor of `Q`).
    process_lower: bool,
    /// The per-axis factor of `Q` of a separable model ([`process_axes_factor`]).
    process_axes: Option<SMatrix<T, S, S>>,
}

impl<'a, T: Real, const S: usize, const M: usize> SquareRootFilter<'a, T, S, M> {
    /// A square-root filter over `model` (its noise factors computed once).
    ///
    /// # Errors
    ///
    /// As [`NoiseFactors::of`].
    pub fn new(model: &'a LinearGaussian<T, S, M>) -> Result<Self> {
        let noise = NoiseFactors::of(model)?;
        Ok(Self {
            model,
            noise,
            process_lower: is_lower_triangular(&noise.process),
            process_axes: process_axes_factor(model),
        })
    }

    /// The model.
    pub fn model(&self) -> &'a LinearGaussian<T, S, M> {
        self.model
    }

    /// The noise factors in use.
    pub fn noise_factors(&self) -> &NoiseFactors<T, S, M> {
        &self.noise
    }

    /// One prediction `x_{k|k-1}` from `x_{k-1|k-1}`; the factor comes out lower
    /// triangular.
    #[inline(always)]
    pub fn predict(&self, state: &SqrtGaussian<T, S>) -> SqrtGaussian<T, S> {
        self.predict_split(state).0
    }

    /// The fused per-axis step ([`step_axes_sqrt`]) when both the prediction and the
    /// update would run per axis (the conditions of [`predict_sqrt_split`] and of
    /// [`update_sqrt_scored`]'s per-axis branch); `None` otherwise.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn step_axes<const SCORE: bool>(
        &self,
        state: &SqrtGaussian<T, S>,
        fix: &Fix<T, M>,
    ) -> Option<Result<(SqrtGaussian<T, S>, Option<Update<T, S, M>>)>> {
        let model = self.model;
        match (self.process_axes.as_ref(), model.structure.kinematic) {
            (Some(q_axes), Some(ab))
                if model.structure.process_split
                    && model.structure.axes_split
                    && factor_axes_uncoupled(&state.sqrt_cov) =>
            {
                step_axes_sqrt::<T, S, M, SCORE>(q_axes, &self.noise.obs, state, ab, fix, None)
            }
            _ => None,
        }
    }

    #[inline(always)]
    fn predict_split(&self, state: &SqrtGaussian<T, S>) -> (SqrtGaussian<T, S>, PriorShape) {
        predict_sqrt_split(
            self.model,
            &self.noise.process,
            self.process_lower,
            self.process_axes.as_ref(),
            state,
        )
    }

    /// One measurement update of the factored prior with `fix`: the factored posterior,
    /// and the same [`Update`] as [`crate::KalmanFilter::update`] gives (its posterior
    /// covariance `L⁺ L⁺ᵀ`).
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite observed component or an overflowing result;
    /// [`Error::NotPositiveDefinite`] when the innovation covariance is numerically
    /// singular.
    #[inline(always)]
    pub fn update(
        &self,
        prior: &SqrtGaussian<T, S>,
        fix: &Fix<T, M>,
    ) -> Result<(SqrtGaussian<T, S>, Update<T, S, M>)> {
        update_sqrt(
            self.model,
            &self.noise.obs,
            prior,
            PriorShape::Unknown,
            fix,
            None,
        )
    }

    /// Predict then update.
    ///
    /// # Errors
    ///
    /// As [`SquareRootFilter::update`].
    #[inline(always)]
    pub fn step(
        &self,
        state: &SqrtGaussian<T, S>,
        fix: &Fix<T, M>,
    ) -> Result<(SqrtGaussian<T, S>, Update<T, S, M>)> {
        // A prediction's factor is lower triangular (in the per-axis pattern when it ran
        // per axis).
        if let Some(done) = self.step_axes::<true>(state, fix) {
            return done.and_then(|(posterior, u)| match u {
                Some(u) => Ok((posterior, u)),
                // SCORE = true always returns the update.
                None => Err(overflow(None)),
            });
        }
        let (predicted, shape) = self.predict_split(state);
        update_sqrt(self.model, &self.noise.obs, &predicted, shape, fix, None)
    }

    /// [`SquareRootFilter::update`] returning only the factored posterior: neither
    /// `L Lᵀ`, nor the innovation covariance, nor the log-likelihood term (its
    /// logarithms) is formed. The posterior is the one [`SquareRootFilter::update`]
    /// returns, bit for bit, and so are the errors (a lost fix returns `prior`); tested
    /// in `tests/square_root_lean.rs`.
    ///
    /// # Errors
    ///
    /// As [`SquareRootFilter::update`].
    #[inline(always)]
    pub fn update_lean(
        &self,
        prior: &SqrtGaussian<T, S>,
        fix: &Fix<T, M>,
    ) -> Result<SqrtGaussian<T, S>> {
        update_sqrt_scored::<T, S, M, false>(
            self.model,
            &self.noise.obs,
            prior,
            PriorShape::Unknown,
            fix,
            None,
        )
        .map(|(posterior, _)| posterior)
    }

    /// Predict then [`SquareRootFilter::update_lean`]: the factored `x_{k|k}` from
    /// `x_{k-1|k-1}` when the log-likelihood, the NIS and the covariance itself are not
    /// wanted (a tracker's hot loop), as [`crate::KalmanFilter::step_lean`].
    ///
    /// # Errors
    ///
    /// As [`SquareRootFilter::update`].
    #[inline(always)]
    pub fn step_lean(
        &self,
        state: &SqrtGaussian<T, S>,
        fix: &Fix<T, M>,
    ) -> Result<SqrtGaussian<T, S>> {
        // A prediction's factor is lower triangular (in the per-axis pattern when it ran
        // per axis).
        if let Some(done) = self.step_axes::<false>(state, fix) {
            return done.map(|(posterior, _)| posterior);
        }
        let (predicted, shape) = self.predict_split(state);
        update_sqrt_scored::<T, S, M, false>(
            self.model,
            &self.noise.obs,
            &predicted,
            shape,
            fix,
            None,
        )
        .map(|(posterior, _)| posterior)
    }

    /// The batch filter over fixes `y_1..y_n` from the prior of `x_0`.
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for no fixes; [`Error::NonFinite`],
    /// [`Error::NotSymmetric`] or [`Error::NotPositiveSemiDefinite`] for a bad prior;
    /// the errors of [`SquareRootFilter::update`], with the step.
    pub fn filter(
        &self,
        prior: &Gaussian<T, S>,
        fixes: &[Fix<T, M>],
    ) -> Result<SquareRootOutput<T, S>> {
        let mut out = SquareRootOutput::with_capacity(fixes.len());
        self.filter_into(prior, fixes, &mut out)?;
        Ok(out)
    }

    /// [`SquareRootFilter::filter`] into a caller-owned output.
    ///
    /// # Errors
    ///
    /// As [`SquareRootFilter::filter`].
    pub fn filter_into(
        &self,
        prior: &Gaussian<T, S>,
        fixes: &[Fix<T, M>],
        out: &mut SquareRootOutput<T, S>,
    ) -> Result<()> {
        filter_sqrt_steps(&self.model, Some(&self.noise), prior, fixes, out)
    }

    /// The square-root RTS smoother over this filter's output: [`smooth_sqrt_steps`].
    ///
    /// # Errors
    ///
    /// As [`smooth_sqrt_steps`].
    pub fn smooth(&self, filtered: &SquareRootOutput<T, S>) -> Result<SquareRootSmoothed<T, S>> {
        let mut out = SquareRootSmoothed {
            smoothed: Smoothed::with_capacity(filtered.len()),
            sqrt_covs: Vec::with_capacity(filtered.len() + 1),
        };
        smooth_sqrt_steps(&self.model, Some(&self.noise), filtered, &mut out)?;
        Ok(out)
    }
}

/// The square-root batch filter with one model per step (as [`crate::filter_steps`]);
/// `noise` are the factors of every step's model when they share `Q` and `R` (else
/// `None`: each step's are computed).
///
/// # Errors
///
/// As [`SquareRootFilter::filter`], and [`Error::DimensionMismatch`] when there are
/// fewer models than fixes.
pub fn filter_sqrt_steps<T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>>(
    models: &Ms,
    noise: Option<&NoiseFactors<T, S, M>>,
    prior: &Gaussian<T, S>,
    fixes: &[Fix<T, M>],
    out: &mut SquareRootOutput<T, S>,
) -> Result<()> {
    out.prior_sqrt = None;
    out.predicted_sqrt.clear();
    out.filtered_sqrt.clear();
    let (pred, filt) = (&mut out.predicted_sqrt, &mut out.filtered_sqrt);
    let prior_sqrt = filter_sqrt_core(models, noise, prior, fixes, &mut out.output, |p, f| {
        pred.push(p);
        filt.push(f);
    })?;
    out.prior_sqrt = Some(prior_sqrt);
    Ok(())
}

/// The square-root recursion into a [`FilterOutput`], each step's predicted and
/// filtered factors handed to `sink`; returns the prior's factor. `noise`: as
/// [`filter_sqrt_steps`]; without it, the factors are computed whenever the step's model
/// differs from the previous step's (by address).
pub(crate) fn filter_sqrt_core<T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>>(
    models: &Ms,
    noise: Option<&NoiseFactors<T, S, M>>,
    prior: &Gaussian<T, S>,
    fixes: &[Fix<T, M>],
    out: &mut FilterOutput<T, S>,
    mut sink: impl FnMut(SMatrix<T, S, S>, SMatrix<T, S, S>),
) -> Result<SMatrix<T, S, S>> {
    out.clear();
    if fixes.is_empty() {
        return Err(Error::EmptySequence { what: "fixes" });
    }
    if let Some(n) = models.steps()
        && n < fixes.len()
    {
        return Err(Error::DimensionMismatch {
            what: "per-step models",
            expected: fixes.len(),
            found: n,
        });
    }
    crate::inputs::check_input_steps(models, fixes.len(), "control inputs (one per fix)")?;
    models.at(1).check_prior(prior)?;
    // A prior without cross-axis covariance under a separable model: its per-axis
    // Cholesky factor, so that the per-axis steps (issue 14) apply from the first step
    // (an eigen square root mixes the axes at rounding); anything else `psd_sqrt`.
    let first = models.at(1);
    let per_axis = (first.structure.axes_split || first.structure.process_split)
        && crate::hot::axes_uncoupled(&prior.cov);
    let sqrt_cov = per_axis
        .then(|| axes_lower_factor(&prior.cov))
        .flatten()
        .unwrap_or_else(|| psd_sqrt(&prior.cov));
    let mut state = SqrtGaussian {
        mean: prior.mean,
        sqrt_cov,
    };
    let prior_sqrt = state.sqrt_cov;
    out.prior = Some(*prior);
    let mut total = T::zero();
    let mut cached: Option<(&LinearGaussian<T, S, M>, NoiseFactors<T, S, M>)> = None;
    // The per-axis factor of `Q` (issue 14), by model address like `cached`: with shared
    // `noise` every step's `Q` is the same, so the first model's serves.
    let mut axes_cached: Option<(&LinearGaussian<T, S, M>, Option<SMatrix<T, S, S>>)> = None;
    for (i, fix) in fixes.iter().enumerate() {
        let k = i + 1;
        let model = models.at(k);
        let factors = match noise {
            Some(f) => *f,
            None => match cached {
                Some((m, f)) if std::ptr::eq(m, model) => f,
                _ => {
                    let f = NoiseFactors::of(model).map_err(|e| at_step(k, e))?;
                    cached = Some((model, f));
                    f
                }
            },
        };
        let q_axes = match axes_cached {
            Some((m, f)) if noise.is_some() || std::ptr::eq(m, model) => f,
            _ => {
                let f = process_axes_factor(model);
                axes_cached = Some((model, f));
                f
            }
        };
        let q_lower = is_lower_triangular(&factors.process);
        let (mut predicted, shape) =
            predict_sqrt_split(model, &factors.process, q_lower, q_axes.as_ref(), &state);
        if let Some(b) = models.input(k) {
            predicted.mean += b;
        }
        let (posterior, u) = update_sqrt(model, &factors.obs, &predicted, shape, fix, Some(k))?;
        total += u.log_likelihood;
        out.predicted.push(predicted.to_gaussian());
        out.filtered.push(u.posterior);
        out.log_likelihood_terms.push(u.log_likelihood);
        out.nis.push(u.nis);
        out.observed.push(u.observed);
        sink(predicted.sqrt_cov, posterior.sqrt_cov);
        state = posterior;
    }
    out.log_likelihood = total;
    Ok(prior_sqrt)
}

fn at_step(step: usize, e: Error) -> Error {
    Error::AtStep {
        step,
        source: Box::new(e),
    }
}

/// The output of the square-root smoother: the smoothed beliefs (covariances `L Lᵀ`)
/// and their factors.
#[derive(Debug, Clone, PartialEq)]
pub struct SquareRootSmoothed<T: Real, const S: usize> {
    /// `x_{k|n}`, `k = 0..n`, as [`crate::KalmanFilter::smooth`] gives them.
    pub smoothed: Smoothed<T, S>,
    /// The factors of `x_{k|n}`, `k = 0..n` (lower triangular).
    pub sqrt_covs: Vec<SMatrix<T, S, S>>,
}

/// Solves `L X = B` for a lower-triangular `L`, or `None` if a diagonal entry is not
/// positive.
fn solve_lower<T: Real, const S: usize>(
    l: &SMatrix<T, S, S>,
    b: &SMatrix<T, S, S>,
) -> Option<SMatrix<T, S, S>> {
    let mut x = *b;
    for col in 0..S {
        for i in 0..S {
            let d = l[(i, i)];
            if d.partial_cmp(&T::zero()) != Some(std::cmp::Ordering::Greater) {
                return None;
            }
            let mut v = x[(i, col)];
            for k in 0..i {
                v -= l[(i, k)] * x[(k, col)];
            }
            x[(i, col)] = v / d;
        }
    }
    Some(x)
}

/// Solves `Lᵀ X = B` for a lower-triangular `L` with a positive diagonal.
fn solve_upper_t<T: Real, const S: usize>(
    l: &SMatrix<T, S, S>,
    b: &SMatrix<T, S, S>,
) -> SMatrix<T, S, S> {
    let mut x = *b;
    for col in 0..S {
        for i in (0..S).rev() {
            let mut v = x[(i, col)];
            for k in (i + 1)..S {
                v -= l[(k, i)] * x[(k, col)];
            }
            x[(i, col)] = v / l[(i, i)];
        }
    }
    x
}

/// The checks the backward passes over a square-root filter's output share (a non-empty
/// output of consistent shape, its factors, enough per-step models, a prior), with the
/// number of steps `n` and the filtered beliefs `x_{k|k}` (`k = 0` the prior) they run
/// over, each validated when asked for.
fn backward_beliefs<'f, T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>>(
    models: &Ms,
    filtered: &'f SquareRootOutput<T, S>,
) -> Result<(
    usize,
    impl Fn(usize) -> Result<SqrtGaussian<T, S>> + use<'f, T, S, M, Ms>,
)> {
    let n = filtered.len();
    if n == 0 {
        return Err(Error::EmptySequence {
            what: "filter output",
        });
    }
    filtered.output.check_shape()?;
    for (what, found) in [
        (
            "square-root output predicted factors",
            filtered.predicted_sqrt.len(),
        ),
        (
            "square-root output filtered factors",
            filtered.filtered_sqrt.len(),
        ),
    ] {
        if found != n {
            return Err(Error::DimensionMismatch {
                what,
                expected: n,
                found,
            });
        }
    }
    if let Some(m) = models.steps()
        && m < n
    {
        return Err(Error::DimensionMismatch {
            what: "per-step models",
            expected: n,
            found: m,
        });
    }
    let (Some(prior), Some(prior_sqrt)) = (filtered.output.prior, filtered.prior_sqrt) else {
        return Err(Error::EmptySequence {
            what: "filter output prior",
        });
    };
    let belief = move |k: usize| -> Result<SqrtGaussian<T, S>> {
        let g = if k == 0 {
            SqrtGaussian {
                mean: prior.mean,
                sqrt_cov: prior_sqrt,
            }
        } else {
            SqrtGaussian {
                mean: filtered.output.filtered[k - 1].mean,
                sqrt_cov: filtered.filtered_sqrt[k - 1],
            }
        };
        g.validate().map_err(|e| at_step(k, e))?;
        Ok(g)
    };
    Ok((n, belief))
}

/// The square-root RTS smoother with one model per step, over the output of
/// [`filter_sqrt_steps`] (or [`SquareRootFilter::filter`]).
///
/// # Math
///
/// ```text
/// G_k     = P_{k|k} Tᵀ P_{k+1|k}⁻¹        (two triangular solves with L⁻_{k+1})
/// m_{k|n} = m_{k|k} + G_k (m_{k+1|n} - m_{k+1|k})
/// L_{k|n} = tria([(I - G_k T) L_{k|k}, G_k Q^{1/2}, G_k L_{k+1|n}])
/// ```
///
/// the factored form of the Joseph-like covariance of [`crate::KalmanFilter::smooth`]
/// (`L_{k|n} L_{k|n}ᵀ` is that sum of three Gram matrices), positive semi-definite by
/// construction.
///
/// # Errors
///
/// [`Error::EmptySequence`] for an empty output; [`Error::DimensionMismatch`] when the
/// factors' or the models' count does not match the steps; [`Error::NonFinite`] for a
/// non-finite mean or factor (with [`Error::AtStep`]); [`Error::NotPositiveDefinite`]
/// when a predicted factor is singular.
///
/// # References
///
/// H. E. Rauch, F. Tung, C. T. Striebel, AIAA Journal 3(8), 1965; P. Park, T. Kailath,
/// "New square-root smoothing algorithms", IEEE TAC 41(5), 1996.
pub fn smooth_sqrt_steps<T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>>(
    models: &Ms,
    noise: Option<&NoiseFactors<T, S, M>>,
    filtered: &SquareRootOutput<T, S>,
    out: &mut SquareRootSmoothed<T, S>,
) -> Result<()> {
    out.smoothed.states.clear();
    out.sqrt_covs.clear();
    let (n, belief) = backward_beliefs(models, filtered)?;
    let last = belief(n)?;
    out.smoothed.states.push(last.to_gaussian());
    out.sqrt_covs.push(last.sqrt_cov);
    let mut next = last;
    let result = (|| {
        for k in (0..n).rev() {
            let f = belief(k)?;
            let pred = SqrtGaussian {
                mean: filtered.output.predicted[k].mean,
                sqrt_cov: filtered.predicted_sqrt[k],
            };
            pred.validate().map_err(|e| at_step(k + 1, e))?;
            let model = models.at(k + 1);
            let own;
            let factors = match noise {
                Some(f) => f,
                None => {
                    own = NoiseFactors::of(model).map_err(|e| at_step(k + 1, e))?;
                    &own
                }
            };
            // Gᵀ = P⁻⁻¹ T P = L⁻^{-T} L⁻^{-1} (T L) Lᵀ.
            let tl = model.transition_times(&f.sqrt_cov);
            let tp = tl * f.sqrt_cov.transpose();
            let z = solve_lower(&pred.sqrt_cov, &tp).ok_or(Error::NotPositiveDefinite {
                matrix: "predicted covariance",
                step: Some(k + 1),
            })?;
            let gain = solve_upper_t(&pred.sqrt_cov, &z).transpose();
            let mean = f.mean + gain * (next.mean - pred.mean);
            let a = SMatrix::<T, S, S>::identity() - model.times_transition(&gain);
            let sqrt_cov = compress([a * f.sqrt_cov, gain * factors.process, gain * next.sqrt_cov]);
            if !mean.iter().chain(sqrt_cov.iter()).all(|x| x.is_finite()) {
                return Err(Error::NonFinite {
                    what: "smoothed state (the inputs overflow)",
                    index: k,
                });
            }
            let s = SqrtGaussian { mean, sqrt_cov };
            out.smoothed.states.push(s.to_gaussian());
            out.sqrt_covs.push(sqrt_cov);
            next = s;
        }
        Ok(())
    })();
    if result.is_err() {
        out.smoothed.states.clear();
        out.sqrt_covs.clear();
        return result;
    }
    out.smoothed.states.reverse();
    out.sqrt_covs.reverse();
    Ok(())
}

/// Forward-filtering backward-sampling in factored form: exact draws of the whole path
/// `x_{0:n}` from `p(x_{0:n} | y_{1:n})` whose every covariance is a product `L Lᵀ`.
///
/// Built from a square-root filter's output ([`filter_sqrt_steps`] or
/// [`SquareRootFilter::filter`]); each draw is then one multiply-add chain per state.
///
/// # Math
///
/// With `L_k` the filtered factor (`L_k L_kᵀ = P_{k|k}`), `L⁻_{k+1}` the predicted one
/// and `tria` as in [`SquareRootFilter`]:
///
/// ```text
/// x_n ~ N(m_n, L_n L_nᵀ)
/// x_k | x_{k+1}, y_{1:k} ~ N(o_k + G_k x_{k+1}, V_k)                 k = n-1 .. 0
/// G_k = P_{k|k} T_{k+1}ᵀ P⁻_{k+1}⁻¹       (two triangular solves with L⁻_{k+1})
/// o_k = m_k - G_k m⁻_{k+1}                (m⁻ carries the known inputs b_{k+1})
/// V_k^{1/2} = tria([(I - G_k T_{k+1}) L_k, G_k Q_{k+1}^{1/2}])
/// ```
///
/// `V_k = (I - G T) P (I - G T)ᵀ + G Q Gᵀ` is the Joseph-like form of `P - G P⁻ Gᵀ`
/// (Carter and Kohn 1994), held as its factor: positive semi-definite whatever the
/// rounding, where the covariance-form sampler (`track-mcmc`'s `BlockedGibbs`) forms
/// `V_k` from covariances that rounding can leave indefinite (tiny radar noise against a
/// huge prior, a singular `Q`; `tests/square_root_ffbs.rs`). A singular `V_k` (a `Q`
/// that does not reach every component) needs no eigen fallback: its factor has zero
/// columns. Only `L⁻_{k+1}` must have a positive diagonal.
///
/// # References
///
/// C. K. Carter and R. Kohn, "On Gibbs sampling for state space models", Biometrika
/// 81(3), 1994; S. Frühwirth-Schnatter, J. Time Series Analysis 15(2), 1994; P. Park,
/// T. Kailath, IEEE TAC 41(5), 1996 (the factored backward recursion).
///
/// # Example
///
/// ```
/// use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
/// use rand::SeedableRng;
/// use rand_chacha::ChaCha8Rng;
/// use track_core::{ContinuousModel, Fix, Gaussian, LinearGaussian, SqrtBackwardSampler,
///                  SquareRootFilter};
///
/// # fn main() -> Result<(), track_core::Error> {
/// let model = LinearGaussian::position_radar(&ContinuousModel::viscous(0.2, 0.5)?, 1.0, 4.0)?;
/// let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 10.0)?;
/// let fixes = vec![Fix::full(Vector2::new(1.0, 2.0)), Fix::missing(), Fix::full(Vector2::new(2.0, 3.0))];
/// let filter = SquareRootFilter::new(&model)?;
/// let out = filter.filter(&prior, &fixes)?;
/// let sampler = SqrtBackwardSampler::new(&&model, Some(filter.noise_factors()), &out)?;
/// let path = sampler.draw(&mut ChaCha8Rng::seed_from_u64(1));
/// assert_eq!(path.len(), 4); // x_0 .. x_3
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SqrtBackwardSampler<T: Real, const S: usize> {
    /// `o_k`, `k = 0..n` (`o_n = m_n`).
    offsets: Vec<SVector<T, S>>,
    /// `G_k`, `k = 0..n-1`.
    gains: Vec<SMatrix<T, S, S>>,
    /// `V_k^{1/2}`, `k = 0..n` (`L_n` at `n`).
    sqrts: Vec<SMatrix<T, S, S>>,
}

impl<T: Real, const S: usize> SqrtBackwardSampler<T, S> {
    /// The backward factors from a square-root filter's output under the models it was
    /// computed with (`noise` as in [`filter_sqrt_steps`]).
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for an empty output; [`Error::DimensionMismatch`] when
    /// the factors' or the models' count does not match the steps; [`Error::NonFinite`]
    /// (with [`Error::AtStep`]) for a non-finite mean, factor or result;
    /// [`Error::NotPositiveDefinite`] when a predicted factor is singular.
    pub fn new<const M: usize, Ms: StepModels<T, S, M>>(
        models: &Ms,
        noise: Option<&NoiseFactors<T, S, M>>,
        filtered: &SquareRootOutput<T, S>,
    ) -> Result<Self> {
        let mut s = Self {
            offsets: Vec::new(),
            gains: Vec::new(),
            sqrts: Vec::new(),
        };
        s.refresh(models, noise, filtered)?;
        Ok(s)
    }

    /// Recomputes the factors into the existing buffers (after a new filter run, for a
    /// sampler whose noise changes between sweeps).
    ///
    /// # Errors
    ///
    /// As [`SqrtBackwardSampler::new`]; on error the sampler is left empty.
    pub fn refresh<const M: usize, Ms: StepModels<T, S, M>>(
        &mut self,
        models: &Ms,
        noise: Option<&NoiseFactors<T, S, M>>,
        filtered: &SquareRootOutput<T, S>,
    ) -> Result<()> {
        self.offsets.clear();
        self.gains.clear();
        self.sqrts.clear();
        let result = self.compute(models, noise, filtered);
        if result.is_err() {
            self.offsets.clear();
            self.gains.clear();
            self.sqrts.clear();
        }
        result
    }

    fn compute<const M: usize, Ms: StepModels<T, S, M>>(
        &mut self,
        models: &Ms,
        noise: Option<&NoiseFactors<T, S, M>>,
        filtered: &SquareRootOutput<T, S>,
    ) -> Result<()> {
        let n = filtered.len();
        self.offsets.resize(n + 1, SVector::zeros());
        self.gains.resize(n, SMatrix::zeros());
        self.sqrts.resize(n + 1, SMatrix::zeros());
        Self::factors_into(
            models,
            noise,
            filtered,
            &mut self.offsets,
            &mut self.gains,
            &mut self.sqrts,
        )
    }

    /// The backward factors of [`SqrtBackwardSampler::new`] into caller-owned buffers:
    /// `offsets[k] = o_k` and `sqrts[k] = V_k^{1/2}` for `k = 0..n` (`m_n` and `L_n` at
    /// `n`), `gains[k] = G_k` for `k = 0..n-1`, so that a sampler that keeps its own
    /// buffers (`track-mcmc`'s blocked Gibbs sampler) refreshes them without allocating.
    /// The draw is then `x_k = o_k + G_k x_{k+1} + V_k^{1/2} z`, as
    /// [`SqrtBackwardSampler::draw_into`] makes it.
    ///
    /// # Errors
    ///
    /// As [`SqrtBackwardSampler::new`], and [`Error::DimensionMismatch`] when a buffer's
    /// length is not `n + 1` (offsets, square roots) or `n` (gains). On error the buffers
    /// hold a partial result.
    pub fn factors_into<const M: usize, Ms: StepModels<T, S, M>>(
        models: &Ms,
        noise: Option<&NoiseFactors<T, S, M>>,
        filtered: &SquareRootOutput<T, S>,
        offsets: &mut [SVector<T, S>],
        gains: &mut [SMatrix<T, S, S>],
        sqrts: &mut [SMatrix<T, S, S>],
    ) -> Result<()> {
        let (n, belief) = backward_beliefs(models, filtered)?;
        for (what, expected, found) in [
            ("backward offsets", n + 1, offsets.len()),
            ("backward gains", n, gains.len()),
            ("backward square roots", n + 1, sqrts.len()),
        ] {
            if found != expected {
                return Err(Error::DimensionMismatch {
                    what,
                    expected,
                    found,
                });
            }
        }
        let last = belief(n)?;
        offsets[n] = last.mean;
        sqrts[n] = last.sqrt_cov;
        let mut cached: Option<(&LinearGaussian<T, S, M>, NoiseFactors<T, S, M>)> = None;
        for k in (0..n).rev() {
            let f = belief(k)?;
            let pred = SqrtGaussian {
                mean: filtered.output.predicted[k].mean,
                sqrt_cov: filtered.predicted_sqrt[k],
            };
            pred.validate().map_err(|e| at_step(k + 1, e))?;
            let model = models.at(k + 1);
            let factors = match noise {
                Some(f) => *f,
                None => match cached {
                    Some((m, f)) if std::ptr::eq(m, model) => f,
                    _ => {
                        let f = NoiseFactors::of(model).map_err(|e| at_step(k + 1, e))?;
                        cached = Some((model, f));
                        f
                    }
                },
            };
            // Gᵀ = P⁻⁻¹ T P = L⁻^{-T} L⁻^{-1} (T L) Lᵀ.
            let tl = model.transition_times(&f.sqrt_cov);
            let tp = tl * f.sqrt_cov.transpose();
            let z = solve_lower(&pred.sqrt_cov, &tp).ok_or(Error::NotPositiveDefinite {
                matrix: "predicted covariance",
                step: Some(k + 1),
            })?;
            let gain = solve_upper_t(&pred.sqrt_cov, &z).transpose();
            let a = SMatrix::<T, S, S>::identity() - model.times_transition(&gain);
            let sqrt = compress([a * f.sqrt_cov, gain * factors.process]);
            let offset = f.mean - gain * pred.mean;
            if !offset
                .iter()
                .chain(gain.iter())
                .chain(sqrt.iter())
                .all(|x| x.is_finite())
            {
                return Err(at_step(
                    k,
                    Error::NonFinite {
                        what: "backward sampling factor",
                        index: k,
                    },
                ));
            }
            offsets[k] = offset;
            gains[k] = gain;
            sqrts[k] = sqrt;
        }
        Ok(())
    }

    /// The number of steps `n` (a path has `n + 1` states).
    pub fn len(&self) -> usize {
        self.gains.len()
    }

    /// Whether there are no steps (only after a failed [`SqrtBackwardSampler::refresh`]).
    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    /// The backward step of `x_k`: `(o_k, G_k, V_k^{1/2})`, with `G_n = 0`; `None` for
    /// `k > n`. Propagating means and covariances through them from `x_n` gives the
    /// RTS smoother's (`m_{k|n} = o_k + G_k m_{k+1|n}`,
    /// `P_{k|n} = V_k + G_k P_{k+1|n} G_kᵀ`).
    pub fn backward_step(
        &self,
        k: usize,
    ) -> Option<(SVector<T, S>, SMatrix<T, S, S>, SMatrix<T, S, S>)> {
        let offset = *self.offsets.get(k)?;
        let gain = self.gains.get(k).copied().unwrap_or_else(SMatrix::zeros);
        Some((offset, gain, self.sqrts[k]))
    }

    /// One exact draw of `x_0 .. x_n` into `out` (resized to `n + 1`; `S` standard
    /// normals per state, `x_n` first, in index order).
    pub fn draw_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut Vec<SVector<T, S>>)
    where
        StandardNormal: Distribution<T>,
    {
        let n = self.len();
        out.resize(self.offsets.len(), SVector::zeros());
        if self.offsets.is_empty() {
            return;
        }
        let mut next = self.offsets[n] + self.sqrts[n] * crate::standard_normal::<T, S, R>(rng);
        out[n] = next;
        for k in (0..n).rev() {
            let z = crate::standard_normal::<T, S, R>(rng);
            let x = self.offsets[k] + self.gains[k] * next + self.sqrts[k] * z;
            out[k] = x;
            next = x;
        }
    }

    /// One exact draw of `x_0 .. x_n`.
    pub fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<SVector<T, S>>
    where
        StandardNormal: Distribution<T>,
    {
        let mut out = Vec::with_capacity(self.offsets.len());
        self.draw_into(rng, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    //! The reduced (paper-structure) update's post-array blocks against a dense
    //! covariance-form oracle (`P⁺ = P - P Cᵀ S⁻¹ C P` with an explicit inverse, over
    //! the observed rows only) and against the full array's; every check is invariant
    //! under the column signs a factor may carry. Negative control: the same check on a
    //! reduced update that drops the cross terms of `X N` fails.

    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use crate::{ContinuousModel, position_observation};
    use nalgebra::{DMatrix, Matrix2, Matrix4, Vector2, Vector4};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    type Blocks = (Matrix2<f64>, SMatrix<f64, 4, 2>, Matrix4<f64>);
    type Variant = fn(Matrix2<f64>, &SMatrix<f64, 2, 4>, &Matrix4<f64>) -> Blocks;

    /// Agreement bound, relative to the largest entry: rounding of a 4x4 problem with
    /// conditioning up to about 1e4 (`R` down to 1e-2 against priors up to 1e2); the
    /// worst seen is about 4e-15 (seeds 14 and 15), the wrong variants about 1.
    const REL: f64 = 1e-12;

    /// The reduced update with the cross terms `X[i, k] N[k, j]` (`k > j`) dropped from
    /// `L⁺ = [X N, Y]`: the obvious slip in assembling it.
    fn dropped_cross_term(a11: Matrix2<f64>, cl: &SMatrix<f64, 2, 4>, l: &Matrix4<f64>) -> Blocks {
        let (a11, k2, n) = reduced_array(a11, cl);
        let (a21, mut a22) = positions_post(l, &k2, &n);
        for i in 0..4 {
            for j in 0..2 {
                a22[(i, j)] = if i >= j { l[(i, j)] * n[(j, j)] } else { 0.0 };
            }
        }
        (a11, a21, a22)
    }

    fn rel_err<const R: usize, const C: usize>(
        a: &SMatrix<f64, R, C>,
        b: &SMatrix<f64, R, C>,
    ) -> f64 {
        (a - b).amax() / b.amax().max(1e-300)
    }

    /// The worst relative error of `variant`'s innovation covariance, mean and posterior
    /// covariance against the dense oracle over `cases` random paper-structure updates
    /// (a random lower-triangular prior factor; full fixes, one or the other component
    /// lost), and whether every `A22` was lower triangular.
    fn worst(variant: Variant, cases: usize, seed: u64) -> (f64, bool) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut err = 0f64;
        let mut lower = true;
        for case in 0..cases {
            let b = Matrix2::from_fn(|_, _| rng.random_range(-2.0..2.0));
            let r = b * b.transpose() + Matrix2::identity() * rng.random_range(0.01..10.0);
            let model = LinearGaussian::from_continuous(
                &ContinuousModel::viscous(rng.random_range(0.0..1.0), 0.5).unwrap(),
                1.0,
                position_observation().unwrap(),
                r,
            )
            .unwrap();
            let a = Matrix4::from_fn(|_, _| rng.random_range(-3.0..3.0));
            let p = a * a.transpose() + Matrix4::identity() * 0.1;
            let prior = SqrtGaussian {
                mean: Vector4::from_fn(|_, _| rng.random_range(-50.0..50.0)),
                sqrt_cov: lower_cholesky(&p).unwrap(),
            };
            let y = Vector2::from_fn(|_, _| rng.random_range(-60.0..60.0));
            let fix = match case % 3 {
                0 => Fix::full(y),
                1 => Fix::partial([Some(y[0]), None]),
                _ => Fix::partial([None, Some(y[1])]),
            };
            let noise = NoiseFactors::of(&model).unwrap();
            let (a11, cl, nu) =
                pre_array_top(&model, &noise.obs, &prior, &fix, fix.is_full(), None).unwrap();
            let (a11, a21, a22) = variant(a11, &cl, &prior.sqrt_cov);
            lower &= is_lower_triangular(&a22);
            // Dense oracle over the observed rows.
            let obs: Vec<usize> = (0..2).filter(|&j| fix.observed()[j]).collect();
            let c = DMatrix::from_fn(obs.len(), 4, |i, j| if j == obs[i] { 1.0 } else { 0.0 });
            let rr = DMatrix::from_fn(obs.len(), obs.len(), |i, j| r[(obs[i], obs[j])]);
            let pd = DMatrix::from_fn(4, 4, |i, j| p[(i, j)]);
            let s = &c * &pd * c.transpose() + rr;
            let k = &pd * c.transpose() * s.clone().try_inverse().unwrap();
            let nu_obs = DMatrix::from_fn(obs.len(), 1, |i, _| y[obs[i]] - prior.mean[obs[i]]);
            let mean = prior.mean + Vector4::from_fn(|i, _| (&k * &nu_obs)[(i, 0)]);
            let post = &pd - &k * &s * k.transpose();
            let post = Matrix4::from_fn(|i, j| post[(i, j)]);
            // The array's: S = A11 A11ᵀ on the observed block (the lost rows are units),
            // m = m⁻ + A21 A11⁻¹ ν (invariant under column signs), P⁺ = A22 A22ᵀ.
            let s_arr = a11 * a11.transpose();
            for (i, &oi) in obs.iter().enumerate() {
                for (j, &oj) in obs.iter().enumerate() {
                    err = err.max((s_arr[(oi, oj)] - s[(i, j)]).abs() / s.amax());
                }
            }
            let mean_arr = prior.mean + a21 * a11.try_inverse().unwrap() * nu;
            err = err.max(rel_err(&mean_arr, &mean));
            err = err.max(rel_err(&(a22 * a22.transpose()), &post));
        }
        (err, lower)
    }

    #[test]
    fn reduced_update_matches_the_dense_oracle_and_keeps_the_factor_triangular() {
        let (err, lower) = worst(reflect_positions::<f64, 4, 2>, 3000, 14);
        assert!(err <= REL, "reduced array: {err}");
        assert!(
            lower,
            "a posterior factor of the reduced array is not triangular"
        );
        // The full array on the same cases (its A22 is not triangular).
        let (err, lower) = worst(reflect_array::<f64, 4, 2>, 3000, 14);
        assert!(err <= REL, "full array: {err}");
        assert!(!lower);
    }

    /// The worst relative difference between `predict`'s factor and the Cholesky factor
    /// of the formed `P⁻ = (T L)(T L)ᵀ + Q` (unique with a positive diagonal; nalgebra's
    /// decomposition, an independent implementation), over random paper-structure
    /// models and lower-triangular factors; and whether every factor was triangular.
    fn worst_predict(predict: fn(&Matrix4<f64>, &Matrix4<f64>) -> Matrix4<f64>) -> (f64, bool) {
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        let mut err = 0f64;
        let mut lower = true;
        for _ in 0..3000 {
            let model = LinearGaussian::<f64, 4, 2>::from_continuous(
                &ContinuousModel::viscous(rng.random_range(0.0..1.0), rng.random_range(0.01..5.0))
                    .unwrap(),
                rng.random_range(0.1..3.0),
                position_observation().unwrap(),
                Matrix2::identity(),
            )
            .unwrap();
            assert!(model.transition_is_kinematic());
            let q_sqrt = NoiseFactors::of(&model).unwrap().process;
            assert!(is_lower_triangular(&q_sqrt));
            let a = Matrix4::from_fn(|_, _| rng.random_range(-3.0..3.0));
            let l = lower_cholesky(&(a * a.transpose() + Matrix4::identity() * 0.1)).unwrap();
            let tl = model.transition_times(&l);
            let p = tl * tl.transpose() + model.process_cov();
            let exact = nalgebra::Cholesky::new(p).unwrap().l();
            let got = predict(&tl, &q_sqrt);
            lower &= is_lower_triangular(&got);
            err = err.max(rel_err(&got, &exact));
        }
        (err, lower)
    }

    #[test]
    fn kinematic_prediction_is_the_cholesky_factor_of_the_predicted_covariance() {
        let (err, lower) = worst_predict(compress_kinematic);
        assert!(err <= REL, "kinematic array: {err}");
        assert!(lower);
        let (err, _) = worst_predict(|tl, q| compress([*tl, *q]));
        assert!(err <= REL, "dense array: {err}");
        // The path `predict_sqrt` takes for these models.
        let model = LinearGaussian::<f64, 4, 2>::position_radar(
            &ContinuousModel::viscous(0.1, 0.5).unwrap(),
            1.0,
            4.0,
        )
        .unwrap();
        let q_sqrt = NoiseFactors::of(&model).unwrap().process;
        let state = SqrtGaussian {
            mean: Vector4::new(1.0, 2.0, 3.0, 4.0),
            sqrt_cov: lower_cholesky(&Matrix4::from_diagonal(&Vector4::new(9.0, 4.0, 1.0, 2.0)))
                .unwrap(),
        };
        let tl = model.transition_times(&state.sqrt_cov);
        assert_eq!(
            predict_sqrt(&model, &q_sqrt, true, None, &state).sqrt_cov,
            compress_kinematic(&tl, &q_sqrt)
        );
    }

    #[test]
    fn prediction_check_rejects_a_kinematic_array_one_column_short() {
        // Negative control: the position rows' last column of `T L` (the `a L22` term)
        // left out of the reflections.
        let (err, _) =
            worst_predict(|tl, q| compress_kinematic_by(tl, q, |i| (2 + i).min(4).max(i + 1)));
        assert!(err > 1e3 * REL, "the short array passed: {err}");
    }

    #[test]
    fn dense_oracle_check_rejects_a_reduced_update_without_its_cross_terms() {
        let (err, _) = worst(dropped_cross_term, 3000, 14);
        assert!(err > 1e3 * REL, "the dropped cross term passed: {err}");
    }
}

#[cfg(test)]
mod axes_tests {
    //! The per-axis square-root step called directly (issue 14): the detection on every
    //! single entry outside the pattern, the dispatch (the public step is the per-axis
    //! function's result bit for bit on a separable factor), and the negative control of
    //! `tests/square_root_axes.rs`: forced onto a factor with a cross-axis entry, the
    //! per-axis arithmetic is told apart from the joint array's by more than 1e-3
    //! relative (the least, entry `(1, 0)`'s update, 3.6e-3), 1e10 times that file's
    //! tolerance.

    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use crate::{ContinuousModel, SquareRootFilter};
    use nalgebra::{Matrix4, Vector2, Vector4};

    fn model() -> LinearGaussian<f64, 4, 2> {
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(0.5).unwrap(), 1.0, 5.0)
            .unwrap()
    }

    fn separable() -> SqrtGaussian<f64, 4> {
        let mut l = Matrix4::zeros();
        for (x, (a, b, c)) in [(30.0, 4.0, 8.0), (25.0, -3.0, 6.0)]
            .into_iter()
            .enumerate()
        {
            l[(x, x)] = a;
            l[(2 + x, x)] = b;
            l[(2 + x, 2 + x)] = c;
        }
        SqrtGaussian {
            mean: Vector4::new(1.0, -2.0, 0.5, 0.3),
            sqrt_cov: l,
        }
    }

    fn rel(a: &Matrix4<f64>, b: &Matrix4<f64>) -> f64 {
        (a - b).amax() / b.amax()
    }

    #[test]
    fn every_entry_outside_the_pattern_is_tested() {
        let l = separable().sqrt_cov;
        assert!(factor_axes_uncoupled(&l));
        let mut outside = 0;
        for j in 0..4 {
            for i in 0..4 {
                if l[(i, j)] == 0.0 {
                    let mut m = l;
                    m[(i, j)] = 1e-300;
                    assert!(!factor_axes_uncoupled(&m), "entry ({i}, {j})");
                    outside += 1;
                }
            }
        }
        assert_eq!(outside, 10);
        assert!(!factor_axes_uncoupled(&SMatrix::<f64, 3, 3>::identity()));
    }

    #[test]
    fn the_public_step_takes_the_per_axis_path() {
        let m = model();
        let f = SquareRootFilter::new(&m).unwrap();
        let x = separable();
        let q_axes = process_axes_factor(&m).unwrap();
        let (a, b) = m.structure.kinematic.unwrap();
        let predicted = predict_axes_sqrt(&q_axes, &x, a, b);
        assert_eq!(f.predict(&x), predicted);
        let n = f.noise_factors().obs;
        for fix in [
            Fix::full(Vector2::new(3.0, -1.0)),
            Fix::partial([None, Some(-1.0)]),
        ] {
            let k = fix.observed_count();
            // The public step is the fused per-axis step, bit for bit ...
            let fused = step_axes_sqrt::<f64, 4, 2, true>(&q_axes, &n, &x, (a, b), &fix, None)
                .expect("the fused step applies")
                .unwrap();
            let (post, u) = f.step(&x, &fix).unwrap();
            assert_eq!((post, Some(u)), fused);
            assert_eq!(
                f.step_lean(&x, &fix).unwrap(),
                post,
                "lean step bit for bit"
            );
            // ... and the per-axis prediction then update to rounding (the fused step
            // forms the posterior factor from the prediction array's Gram entries).
            let (two, two_u) =
                update_axes_sqrt::<f64, 4, 2, true>(&n, &predicted, &fix, k, None).unwrap();
            let two_u = two_u.unwrap();
            assert!(rel(&post.to_gaussian().cov, &two.to_gaussian().cov) < 1e-14);
            assert!(rel(&u.posterior.cov, &two_u.posterior.cov) < 1e-14);
            let dm = (post.mean - two.mean).amax() / two.mean.amax();
            assert!(dm < 1e-14, "mean {dm}");
            assert!((u.log_likelihood - two_u.log_likelihood).abs() < 1e-13);
            assert!((u.nis - two_u.nis).abs() < 1e-13 * two_u.nis.max(1.0));
        }
        // The per-axis Q factor is Q's factor, and Q's Cholesky factor to rounding.
        let q = m.process_cov();
        assert!(rel(&(q_axes * q_axes.transpose()), q) < 1e-15);
        assert!(rel(&q_axes, &q.cholesky().unwrap().l()) < 1e-15);
    }

    #[test]
    fn per_axis_sqrt_forced_on_a_coupled_factor_is_caught() {
        let m = model();
        let n = NoiseFactors::of(&m).unwrap();
        let q_axes = process_axes_factor(&m).unwrap();
        let (a, b) = m.structure.kinematic.unwrap();
        let fix = Fix::full(Vector2::new(3.0, -1.0));
        for (i, j) in [(1, 0), (3, 0), (2, 1)] {
            let mut x = separable();
            x.sqrt_cov[(i, j)] = 0.1 * x.sqrt_cov[(i, i)];
            assert!(!factor_axes_uncoupled(&x.sqrt_cov));
            // Update: forced per axis against the joint array.
            let forced = update_axes_sqrt::<f64, 4, 2, true>(&n.obs, &x, &fix, 2, None)
                .unwrap()
                .1
                .unwrap();
            let joint = update_sqrt(&m, &n.obs, &x, PriorShape::Lower, &fix, None)
                .unwrap()
                .1;
            let d = rel(&forced.posterior.cov, &joint.posterior.cov);
            assert!(d > 1e-3, "update, entry ({i}, {j}): {d:e}");
            // Prediction: forced per axis against the joint array.
            let fp = predict_axes_sqrt(&q_axes, &x, a, b).to_gaussian().cov;
            let jp = predict_sqrt(&m, &n.process, false, None, &x)
                .to_gaussian()
                .cov;
            let d = rel(&fp, &jp);
            assert!(d > 1e-3, "prediction, entry ({i}, {j}): {d:e}");
        }
    }
}

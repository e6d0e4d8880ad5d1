//! Hot paths: fixed-size evaluations of the filter step that exist only for speed.
//!
//! Everything here computes a quantity that a plainer function elsewhere in the crate
//! also computes (named in each item, and the oracle of its tests); the code is written
//! so that LLVM keeps the small matrices in registers and does no work on entries that
//! are known zeros or mirror images. Why each exists, with the instruction counts that
//! justified it (callgrind, `benches/src/bin/kf_count.rs`, profile `bench-lto`; see
//! `docs/benchmarks/track-core.md`, "Issues 14 and 17, session K"):
//!
//! - [`update_positions_upper`]: the update of [`crate::CovarianceUpdate::JosephUpper`]
//!   for the paper's radar `C = [I 0]` (a full fix of the positions). Joseph's form as
//!   `L P - F Kᵀ` ([`crate::filter`]'s `joseph_from`), with `L P` formed only on the
//!   entries the form reads (the upper triangle and the first `M` columns) and `Kᵀ` kept
//!   transposed (rows of `C P` solved in place), so no `S x S` product is formed: a lean
//!   paper step of 499-560 instructions against 533 before (the range is codegen of
//!   binaries that differ elsewhere). Issue 14's target (the paper-structure step at
//!   most 1.0x the hand-written `step_struct_cv`, 374, which uses the short form
//!   `P - K C P`) is not met by it: Joseph's form needs about twice the short form's
//!   multiplications.
//! - [`update_positions_short`]: the update of [`crate::CovarianceUpdate::Standard`] for
//!   the same radar, `P - K C P` on the upper triangle (issue 14, session B): the
//!   baseline's own form, so the like-for-like step; with the kinematic prediction's
//!   `b = 1` branch, 372 instructions per lean step against `step_struct_cv`'s 375 in the
//!   same binary (`docs/benchmarks.md`, "The structured short-form step").
//! - [`predict_axes`] and [`update_axes`] (issue 14, the axis-separable step): the
//!   default (`Joseph`) step for `C = [I 0]`, a diagonal `R`, a kinematic `T` with a `Q`
//!   without cross-axis entries, from a state without cross-axis covariance, as `S / 2`
//!   two-state steps with the joint path's arithmetic on each axis (so its numbers, bit
//!   for bit): a lean paper step of 381.5 instructions against the joint path's 666.5 in
//!   the same binary (0.57x; 375.5 against 676.5 in another), `step_struct_cv` 329.5
//!   there (1.16x; 1.003x against 374.5 in the other): `docs/benchmarks.md`, "The
//!   axis-separable step".
//! - [`trig`]: the trigonometry of the range-bearing radar's EKF and UKF (issue 17).

use nalgebra::{SMatrix, SVector};

// Issue 17, session F: the EKF's and UKF's updates for an observation that reads only the
// leading state components (the range-bearing radar's positions); its own module.
pub(crate) mod nonlinear;
// Issue 17, session 12: the radar's fast trigonometry in one module, each with its reason.
pub(crate) mod trig;

use crate::filter::{Update, score_or_overflow};
use crate::linalg::{Real, SmallCholesky, c};
use crate::model::LinearGaussian;
use crate::{Error, Fix, Gaussian, Result};

/// The update of [`crate::CovarianceUpdate::JosephUpper`] for `C = [I 0]` (`S = 2 M`,
/// the fix full and finite, checked by the caller). With `A = P_pp` (`M x M`),
/// `C P = [A  B]` (the first `M` rows of `P`) and `S = A + R`:
///
/// ```text
/// Kᵀ = S⁻¹ C P                          (M x S, by the Cholesky factor of S)
/// m' = m + K ν,                         ν = y - m_p
/// (L P)_ij = P_ij - Σ_l Kᵀ_li (C P)_lj  for i <= j, and for j < M
/// F = (L P) Cᵀ - K R                    (S x M: the first M columns of L P)
/// P'_ij = (L P)_ij - Σ_l F_il Kᵀ_lj     for i <= j, mirrored
/// ```
///
/// which is `joseph_from` of [`crate::filter`] on the same `L P`, `F` and `K` (the
/// general path's evaluation of `JosephUpper`, its oracle in `tests/hot_positions.rs`),
/// without forming the lower entries of `L P` that the form never reads: the same
/// algebra, equal to rounding. `Joseph`'s guarantees hold (see
/// [`crate::CovarianceUpdate`]): an identity in `K`, exactly symmetric.
#[inline(always)]
pub(crate) fn update_positions_upper<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    model: &LinearGaussian<T, S, M>,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some((posterior, innovation, s, chol)) =
        positions_upper_core(prior, fix.value(), model.obs_cov())
    else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step,
        });
    };
    let nis = chol.mahalanobis(&innovation);
    let log_likelihood = score_or_overflow::<T, S, M, SCORE>(&chol, nis, M, &posterior.mean, step)?;
    Ok(Update {
        posterior,
        innovation,
        innovation_cov: s,
        nis,
        log_likelihood,
        observed: M,
    })
}

/// The arithmetic of [`update_positions_upper`] for a full fix `y` of covariance `r`
/// (shared with the fused multi-sensor update, `crate::fusion`, which passes the merged
/// fix and its covariance): the posterior, the innovation, `S = P_pp + r` and its
/// factor, or `None` when `S` cannot be factorised.
#[inline(always)]
#[allow(clippy::type_complexity)]
pub(crate) fn positions_upper_core<T: Real, const S: usize, const M: usize>(
    prior: &Gaussian<T, S>,
    y: &SVector<T, M>,
    r: &SMatrix<T, M, M>,
) -> Option<(
    Gaussian<T, S>,
    SVector<T, M>,
    SMatrix<T, M, M>,
    SmallCholesky<T, M>,
)> {
    let innovation: SVector<T, M> = SVector::from_fn(|i, _| y[i] - prior.mean[i]);
    positions_upper_from_innovation(prior, innovation, r)
}

/// [`positions_upper_core`] for the innovation `ν = y - m_p` already formed (the same
/// arithmetic after it): the EKF's pseudo-fix of the positions passes `J⁻¹ ν`
/// (`crate::hot::nonlinear::extended_position_fix`, issue 17, task R).
#[inline(always)]
#[allow(clippy::type_complexity)]
pub(crate) fn positions_upper_from_innovation<T: Real, const S: usize, const M: usize>(
    prior: &Gaussian<T, S>,
    innovation: SVector<T, M>,
    r: &SMatrix<T, M, M>,
) -> Option<(
    Gaussian<T, S>,
    SVector<T, M>,
    SMatrix<T, M, M>,
    SmallCholesky<T, M>,
)> {
    let p = &prior.cov;
    let s: SMatrix<T, M, M> = SMatrix::from_fn(|i, j| p[(i, j)] + r[(i, j)]);
    let chol = SmallCholesky::new(&s)?;
    // C P (M x S) and Kᵀ = S⁻¹ C P.
    let cp: SMatrix<T, M, S> = SMatrix::from_fn(|i, j| p[(i, j)]);
    let kt = chol.solve(&cp);
    let posterior = positions_upper_with_gain(prior, &innovation, r, &kt);
    Some((posterior, innovation, s, chol))
}

/// The rest of [`positions_upper_from_innovation`] given the gain `Kᵀ = S⁻¹ C P`
/// (however `S⁻¹` was applied: the fused step's `2 x 2` closed form in `crate::fusion`):
/// the posterior for the innovation `ν`.
#[inline(always)]
pub(crate) fn positions_upper_with_gain<T: Real, const S: usize, const M: usize>(
    prior: &Gaussian<T, S>,
    innovation: &SVector<T, M>,
    r: &SMatrix<T, M, M>,
    kt: &SMatrix<T, M, S>,
) -> Gaussian<T, S> {
    let p = &prior.cov;
    let mut mean = prior.mean;
    for i in 0..S {
        let mut d = T::zero();
        for l in 0..M {
            d += kt[(l, i)] * innovation[l];
        }
        mean[i] += d;
    }
    // L P on the upper triangle and the first M columns.
    let mut lp = *p;
    for j in 0..S {
        let rows = if j < M { S } else { j + 1 };
        for i in 0..rows {
            let mut d = T::zero();
            for l in 0..M {
                d += kt[(l, i)] * p[(l, j)];
            }
            lp[(i, j)] -= d;
        }
    }
    // F = (L P) Cᵀ - K R. A loop into a zeroed matrix, not `SMatrix::from_fn`: its
    // closure was left out of line in the EKF's step (issue 17, session 12); the same
    // sums in the same order.
    let mut f = SMatrix::<T, S, M>::zeros();
    for j in 0..M {
        for i in 0..S {
            let mut d = T::zero();
            for l in 0..M {
                d += kt[(l, i)] * r[(l, j)];
            }
            f[(i, j)] = lp[(i, j)] - d;
        }
    }
    let mut cov = lp;
    for j in 0..S {
        for l in 0..M {
            let kjl = kt[(l, j)];
            for i in 0..=j {
                cov[(i, j)] -= f[(i, l)] * kjl;
            }
        }
    }
    for j in 0..S {
        for i in (j + 1)..S {
            cov[(i, j)] = cov[(j, i)];
        }
    }
    Gaussian { mean, cov }
}

/// The update of [`crate::CovarianceUpdate::Standard`] (the short form `P - K C P`) for
/// `C = [I 0]` (`S = 2 M`, the fix full and finite, checked by the caller): the
/// like-for-like step of the hand-written baseline `hand_kf::step_struct_cv`, which uses
/// the same form. With `C P = [A  B]` (the first `M` rows of `P`) and `S = A + R`:
///
/// ```text
/// Kᵀ = S⁻¹ C P                          (M x S, by the Cholesky factor of S)
/// m' = m + K ν,                         ν = y - m_p
/// P'_ij = P_ij - Σ_l Kᵀ_li (C P)_lj     for i <= j, mirrored
/// ```
///
/// which is the general path's `symmetrise(P - K (P Cᵀ)ᵀ)` of [`crate::filter`] with the
/// product formed only on the upper triangle (`K C P = P Cᵀ S⁻¹ C P` is symmetric in exact
/// arithmetic, so the mirrored upper triangle is the same matrix up to rounding; its
/// oracle in `tests/hot_short.rs`). The short form's caveats hold (see
/// [`crate::CovarianceUpdate::Standard`]): first-order sensitive to the gain's rounding,
/// it cancels when `R` is tiny against `P`. The output is exactly symmetric.
#[inline(always)]
pub(crate) fn update_positions_short<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    model: &LinearGaussian<T, S, M>,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    let p = &prior.cov;
    let r = model.obs_cov();
    let s: SMatrix<T, M, M> = SMatrix::from_fn(|i, j| p[(i, j)] + r[(i, j)]);
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some(chol) = SmallCholesky::new(&s) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step,
        });
    };
    // C P (M x S) and Kᵀ = S⁻¹ C P.
    let cp: SMatrix<T, M, S> = SMatrix::from_fn(|i, j| p[(i, j)]);
    let kt = chol.solve(&cp);
    let innovation: SVector<T, M> = SVector::from_fn(|i, _| fix.value()[i] - prior.mean[i]);
    let mut mean = prior.mean;
    for i in 0..S {
        let mut d = T::zero();
        for l in 0..M {
            d += kt[(l, i)] * innovation[l];
        }
        mean[i] += d;
    }
    // P - K C P on the upper triangle, mirrored.
    let mut cov = *p;
    for j in 0..S {
        for i in 0..=j {
            let mut d = T::zero();
            for l in 0..M {
                d += kt[(l, i)] * cp[(l, j)];
            }
            cov[(i, j)] -= d;
        }
    }
    for j in 0..S {
        for i in (j + 1)..S {
            cov[(i, j)] = cov[(j, i)];
        }
    }
    let nis = chol.mahalanobis(&innovation);
    let log_likelihood = score_or_overflow::<T, S, M, SCORE>(&chol, nis, M, &mean, step)?;
    Ok(Update {
        posterior: Gaussian { mean, cov },
        innovation,
        innovation_cov: s,
        nis,
        log_likelihood,
        observed: M,
    })
}

/// Whether every cross-axis entry of `p` is exactly zero (both triangles): for an even
/// `S` with axis `x` the components `x` (position) and `S / 2 + x` (velocity), the
/// entries `(i, j)` with `i mod (S / 2) != j mod (S / 2)`. The per-step test of
/// [`update_axes`] and [`predict_axes`]; the non-short-circuiting `&` lets LLVM compare
/// all entries at once.
#[inline(always)]
pub(crate) fn axes_uncoupled<T: Real, const S: usize>(p: &SMatrix<T, S, S>) -> bool {
    let d = S / 2;
    let mut ok = S.is_multiple_of(2);
    for j in 0..S {
        for i in 0..S {
            if d > 0 && i % d != j % d {
                ok &= p[(i, j)] == T::zero();
            }
        }
    }
    ok
}

/// The kinematic prediction (`crate::filter`'s `predict_kinematic`) of a state without
/// cross-axis covariance under a `Q` without cross-axis entries (both tested by the
/// caller: [`axes_uncoupled`], `Structure::process_split`): per axis `x` (position `x`,
/// velocity `v = S / 2 + x`)
///
/// ```text
/// m_x' = m_x + a m_v,   m_v' = b m_v
/// P'_xx = P_xx + a (P_xv + P_vx + a P_vv) + Q_xx
/// P'_xv = b (P_xv + a P_vv) + Q_xv,   P'_vv = (b b) P_vv + Q_vv
/// ```
///
/// the joint prediction's arithmetic on the axis, so its result bit for bit: its
/// cross-axis entries are `0 + a (0 + 0 + a 0) + 0 = 0` there (tested in
/// `tests/hot_axes.rs`). `UNIT` (only for `b = 1`) skips the products by `b`, as there.
/// Why it exists: the joint prediction forms the cross-axis zeros of the upper triangle
/// too (4 of its 10 entries for the 4x2 model); measured with [`update_axes`] in
/// `docs/benchmarks.md`, "The axis-separable step".
#[inline(always)]
pub(crate) fn predict_axes<T: Real, const S: usize, const UNIT: bool>(
    q: &SMatrix<T, S, S>,
    state: &Gaussian<T, S>,
    a: T,
    b: T,
) -> Gaussian<T, S> {
    let d = S / 2;
    let p = &state.cov;
    let by = |x: T| if UNIT { x } else { b * x };
    let mut mean = state.mean;
    let mut cov = SMatrix::<T, S, S>::zeros();
    for x in 0..d {
        let v = d + x;
        mean[x] += a * state.mean[v];
        mean[v] = by(state.mean[v]);
        let (pv, vp, vv) = (p[(x, v)], p[(v, x)], p[(v, v)]);
        cov[(x, x)] = p[(x, x)] + a * (pv + vp + a * vv) + q[(x, x)];
        let bbv = if UNIT { vv } else { b * b * vv };
        cov[(v, v)] = bbv + q[(v, v)];
        let xv = by(pv + a * vv) + q[(x, v)];
        cov[(x, v)] = xv;
        cov[(v, x)] = xv;
    }
    Gaussian { mean, cov }
}

/// The default (`Joseph`) update for the paper's radar `C = [I 0]` with a diagonal `R`
/// on a prior whose cross-axis entries are exactly zero ([`axes_uncoupled`]; `S = 2 M`,
/// the fix finite with `observed > 0` components, checked by the caller): `M`
/// independent two-state problems (position `x`, velocity `v = M + x` of one axis), each
/// with a scalar fix, instead of the joint `S x S` update (issue 14).
///
/// Each axis runs the arithmetic the joint path runs on it, with the products by the
/// known zeros (which are exact: `z - 0 y = z`, `z + 0 = z`) left out, so the result is
/// the joint path's **bit for bit** (up to the sign of a zero): for a full fix the
/// block Joseph form of `crate::filter`'s `update_positions` (`S_x = a + r`, the factor
/// `l = √S_x` and `1 / l` as [`SmallCholesky`] forms them, `k_p = (a / l) / l` as its
/// solve does),
///
/// ```text
/// a = P_xx, b = P_xv, d = P_vv,   k_p = a / S_x,   k_v = b / S_x
/// P'_xx = ((1 - k_p) a) (1 - k_p) + (k_p r) k_p
/// P'_xv = (1 - k_p) (b - a k_v) + (k_p r) k_v
/// P'_vv = (d - k_v b) - k_v b + (k_v S_x) k_v
/// ```
///
/// (the blocks of `L P Lᵀ + K R Kᵀ`, Joseph's form: an identity in the gain, exactly
/// symmetric); for a partial fix, the selecting path's `(L P - (L P) Cᵀ Kᵀ) + K R Kᵀ`
/// averaged with its transpose on each observed axis, and a lost axis's prior kept (its
/// gain is zero: the reduced measurement equation, as there). The NIS `Σ (ν_x / l_x)²`,
/// `ln det S = 2 ln Π l_x` and the overflow checks are [`SmallCholesky`]'s and
/// `score_or_overflow`'s on the same numbers. Oracles in `tests/hot_axes.rs`: the joint
/// path (bit for bit) and the general dense path (to rounding).
///
/// Why it exists: the joint update forms `M x M` blocks whose off-diagonal entries are
/// zeros here; per axis (with [`predict_axes`]), a lean paper step (4x2) is 381.5
/// instructions against the joint path's 666.5 in the same binary
/// (`docs/benchmarks.md`, "The axis-separable step").
#[inline(always)]
pub(crate) fn update_axes<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    model: &LinearGaussian<T, S, M>,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    let p = &prior.cov;
    let r = model.obs_cov();
    let obs = fix.observed();
    let full = observed == M;
    let half: T = c(0.5);
    let mut mean = prior.mean;
    // The cross-axis entries of the joint path's output are exact zeros too.
    let mut cov = SMatrix::<T, S, S>::zeros();
    let mut innovation = SVector::<T, M>::zeros();
    let mut innovation_cov = SMatrix::<T, M, M>::zeros();
    // L_xx of the joint factor (1 for a lost axis: its unit row) and L⁻¹ ν.
    let mut l_diag = SVector::<T, M>::repeat(T::one());
    let mut z = SVector::<T, M>::zeros();
    for x in 0..M {
        let v = M + x;
        if !obs[x] {
            // The prior, as the selecting path leaves it: (P + Pᵀ) / 2 on the axis.
            cov[(x, x)] = (p[(x, x)] + p[(x, x)]) * half;
            cov[(v, v)] = (p[(v, v)] + p[(v, v)]) * half;
            let pxv = (p[(x, v)] + p[(v, x)]) * half;
            cov[(x, v)] = pxv;
            cov[(v, x)] = pxv;
            continue;
        }
        let rx = r[(x, x)];
        let s = p[(x, x)] + rx;
        // Also rejects NaN (as `SmallCholesky::new`).
        if s.partial_cmp(&T::zero()) != Some(std::cmp::Ordering::Greater) {
            return Err(Error::NotPositiveDefinite {
                matrix: "innovation covariance",
                step,
            });
        }
        let l = s.sqrt();
        let inv = T::one() / l;
        l_diag[x] = l;
        innovation_cov[(x, x)] = s;
        let nu = fix.value()[x] - prior.mean[x];
        innovation[x] = nu;
        z[x] = nu * inv;
        if full {
            // `update_positions`: the block Joseph form.
            let a = p[(x, x)];
            let b = p[(x, v)];
            let d = p[(v, v)];
            let kp = a * inv * inv;
            let kv = b * inv * inv;
            mean[x] += kp * nu;
            mean[v] += kv * nu;
            let i_kp = T::one() - kp;
            let kp_r = kp * rx;
            let pp = i_kp * a * i_kp + kp_r * kp;
            let pv = i_kp * (b - a * kv) + kp_r * kv;
            let kv_b = kv * b;
            let vv = d - kv_b - kv_b + kv * s * kv;
            cov[(x, x)] = (pp + pp) * half;
            cov[(v, v)] = (vv + vv) * half;
            cov[(x, v)] = pv;
            cov[(v, x)] = pv;
        } else {
            // The selecting path: gain column x = P[:, x] / S_x (rows x and v), then
            // (L P - (L P)[:, x] gᵀ) + (g r) gᵀ, averaged with its transpose.
            let gx = p[(x, x)] * inv * inv;
            let gv = p[(v, x)] * inv * inv;
            mean[x] += gx * nu;
            mean[v] += gv * nu;
            let lp_xx = p[(x, x)] - gx * p[(x, x)];
            let lp_xv = p[(x, v)] - gx * p[(v, x)];
            let lp_vx = p[(v, x)] - gv * p[(x, x)];
            let lp_vv = p[(v, v)] - gv * p[(v, x)];
            let gx_r = gx * rx;
            let gv_r = gv * rx;
            let a_xx = lp_xx - lp_xx * gx + gx_r * gx;
            let a_xv = lp_xv - lp_xx * gv + gx_r * gv;
            let a_vx = lp_vx - lp_vx * gx + gv_r * gx;
            let a_vv = lp_vv - lp_vx * gv + gv_r * gv;
            cov[(x, x)] = (a_xx + a_xx) * half;
            cov[(v, v)] = (a_vv + a_vv) * half;
            let xv = (a_xv + a_vx) * half;
            cov[(x, v)] = xv;
            cov[(v, x)] = xv;
        }
    }
    let nis = z.norm_squared();
    // `SmallCholesky::ln_determinant` and `diagonal_sum` on the joint factor's diagonal.
    let ln_determinant = || {
        let mut prod = T::one();
        for i in 0..M {
            prod *= l_diag[i];
        }
        let two: T = c(2.0);
        if prod > c(1e-280) && prod < c(1e280) {
            prod.ln() * two
        } else {
            (0..M).fold(T::zero(), |s, i| s + l_diag[i].ln()) * two
        }
    };
    let diagonal_sum = || (0..M).fold(T::zero(), |s, i| s + l_diag[i]);
    let log_likelihood = crate::filter::score_from_parts::<T, S, SCORE>(
        ln_determinant,
        diagonal_sum,
        nis,
        observed,
        &mean,
        step,
    )?;
    Ok(Update {
        posterior: Gaussian { mean, cov },
        innovation,
        innovation_cov,
        nis,
        log_likelihood,
        observed,
    })
}

#[cfg(test)]
mod axes_tests {
    //! The per-axis update called directly: the dispatch test of [`axes_uncoupled`] on
    //! every single cross-axis entry, and the equality the integration test's negative
    //! control rests on (forced onto a coupled prior, the per-axis path computes what it
    //! computes on that prior with its cross-axis terms dropped: it reads nothing else).

    #![allow(clippy::unwrap_used)]

    use nalgebra::{Matrix4, Vector2, Vector4};

    use super::{axes_uncoupled, update_axes};
    use crate::{ContinuousModel, Fix, Gaussian, LinearGaussian};

    fn coupled_prior() -> Gaussian<f64, 4> {
        let a = Matrix4::new(
            30.0, 0.0, 0.0, 0.0, 4.0, 25.0, 0.0, 0.0, 3.0, 1.0, 8.0, 0.0, -2.0, 4.0, 1.0, 6.0,
        );
        Gaussian::new(Vector4::new(1.0, -2.0, 0.5, 0.3), a * a.transpose()).unwrap()
    }

    #[test]
    fn every_cross_axis_entry_is_tested() {
        let mut p = Matrix4::from_diagonal(&Vector4::new(4.0, 5.0, 6.0, 7.0));
        p[(0, 2)] = 1.0;
        p[(2, 0)] = 1.0;
        p[(1, 3)] = -1.0;
        p[(3, 1)] = -1.0;
        assert!(axes_uncoupled::<f64, 4>(&p));
        for j in 0..4 {
            for i in 0..4 {
                if i % 2 != j % 2 {
                    let mut q = p;
                    q[(i, j)] = 1e-300;
                    assert!(!axes_uncoupled::<f64, 4>(&q), "entry ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn per_axis_path_ignores_the_cross_terms() {
        let model = LinearGaussian::<f64, 4, 2>::position_radar(
            &ContinuousModel::uniform_motion(0.5).unwrap(),
            1.0,
            5.0,
        )
        .unwrap();
        let prior = coupled_prior();
        assert!(!axes_uncoupled::<f64, 4>(&prior.cov));
        let mut dropped = prior;
        for j in 0..4 {
            for i in 0..4 {
                if i % 2 != j % 2 {
                    dropped.cov[(i, j)] = 0.0;
                }
            }
        }
        for fix in [
            Fix::full(Vector2::new(3.0, -1.0)),
            Fix::partial([None, Some(-1.0)]),
        ] {
            let n = fix.observed_count();
            let forced = update_axes::<f64, 4, 2, true>(&model, &prior, &fix, n, None).unwrap();
            let on_dropped =
                update_axes::<f64, 4, 2, true>(&model, &dropped, &fix, n, None).unwrap();
            assert_eq!(forced, on_dropped);
            // ... which is what the default filter computes on the dropped prior.
            let default = crate::KalmanFilter::new(&model)
                .update(&dropped, &fix)
                .unwrap();
            assert_eq!(forced, default);
            // and not what it computes on the coupled prior.
            let coupled = crate::KalmanFilter::new(&model)
                .update(&prior, &fix)
                .unwrap();
            assert!((forced.posterior.cov - coupled.posterior.cov).amax() > 1.0);
        }
    }
}

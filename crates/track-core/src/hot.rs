//! Hot paths: fixed-size evaluations of the filter step that exist only for speed.
//!
//! Everything here computes a quantity that a plainer function elsewhere in the crate
//! also computes (named in each item, and the oracle of its tests); the code is written
//! so that LLVM keeps the small matrices in registers and does no work on entries that
//! are known zeros or mirror images. Why each exists, with the instruction counts that
//! justified it (callgrind, `benches/src/bin/kf_count.rs`, profile `bench-lto`; see
//! `docs/benchmarks/track-core.md`, "issue 14 and 17, session K"):
//!
//! - [`update_positions_upper`]: the update of [`crate::CovarianceUpdate::JosephUpper`]
//!   for the paper's radar `C = [I 0]` (a full fix of the positions). Joseph's form as
//!   `L P - F Kᵀ` ([`crate::filter`]'s `joseph_from`), with `L P` formed only on the
//!   entries the form reads (the upper triangle and the first `M` columns) and `Kᵀ` kept
//!   transposed (rows of `C P` solved in place), so no `S x S` product is formed.
//!   Issue 14's target (the paper-structure step at most 1.0x the hand-written
//!   `step_struct_cv`, which uses the short form `P - K C P`) is measured on it.

use nalgebra::{SMatrix, SVector};

use crate::filter::{Update, score_or_overflow};
use crate::linalg::{Real, SmallCholesky};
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
    let p = &prior.cov;
    let r = model.obs_cov();
    let s: SMatrix<T, M, M> = SMatrix::from_fn(|i, j| p[(i, j)] + r[(i, j)]);
    let chol = SmallCholesky::new(&s).ok_or_else(|| Error::NotPositiveDefinite {
        matrix: "innovation covariance",
        step,
    })?;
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
    // L P on the upper triangle and the first M columns.
    let mut lp = *p;
    for j in 0..S {
        let rows = if j < M { S } else { j + 1 };
        for i in 0..rows {
            let mut d = T::zero();
            for l in 0..M {
                d += kt[(l, i)] * cp[(l, j)];
            }
            lp[(i, j)] -= d;
        }
    }
    // F = (L P) Cᵀ - K R.
    let f: SMatrix<T, S, M> = SMatrix::from_fn(|i, j| {
        let mut d = T::zero();
        for l in 0..M {
            d += kt[(l, i)] * r[(l, j)];
        }
        lp[(i, j)] - d
    });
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

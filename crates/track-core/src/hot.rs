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
//! - [`sin_cos_small`] and [`atan2_small`]: the trigonometry of the UKF's sigma points on
//!   a range-bearing radar (issue 17), where libm's calls were 60 % of the step: the UKF
//!   step 4097 -> 2333 instructions, 2.72x the general linear step (target 3x).

use nalgebra::{SMatrix, SVector};

// Issue 17, session F: the EKF's and UKF's updates for an observation that reads only the
// leading state components (the range-bearing radar's positions); its own module.
pub(crate) mod nonlinear;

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

/// `(sin d, cos d)` of a small angle by its Taylor polynomials, libm beyond `|d| <= 0.1`.
///
/// The UKF's circular mean of the bearings ([`crate::Observation::weighted_mean`]) takes
/// the sine and cosine of each sigma point's bearing relative to the centre's, a few
/// hundredths of a radian: libm's `sincos` was 1305 of the range-bearing UKF step's 4097
/// instructions (callgrind, `kf_count one_ukf`). For `|d| <= 0.1` the first omitted terms
/// (`d¹¹/11!` of the sine, `d¹²/12!` of the cosine) are below `3e-18` relative, under a
/// fortieth of the unit roundoff; the Horner evaluation's own rounding is a few units in
/// the last place (tested against libm over dense samples in `tests/hot_trig.rs`).
#[inline]
pub(crate) fn sin_cos_small<T: Real>(d: T) -> (T, T) {
    if d.abs() > c::<T>(0.1) {
        return (d.sin(), d.cos());
    }
    let one = T::one();
    let x = d * d;
    let sin =
        d * (one - x / c(6.0) * (one - x / c(20.0) * (one - x / c(42.0) * (one - x / c(72.0)))));
    let cos = one
        - x / c(2.0)
            * (one - x / c(12.0) * (one - x / c(30.0) * (one - x / c(56.0) * (one - x / c(90.0)))));
    (sin, cos)
}

/// `atan2(y, x)` for a small angle (`x > 0`, `|y| <= 0.1 x`) by the Taylor polynomial of
/// `atan(y / x)`, libm's `atan2` otherwise.
///
/// The range-bearing radar measures the UKF's sigma points' bearings relative to the
/// centre's ([`crate::RangeBearing`]'s `measure_around`), and the circular mean's
/// resultant is a small rotation of the centre's bearing: angles of a few hundredths of
/// a radian, where libm's `atan2` was 1128 of the UKF step's 4097 instructions (ten
/// calls; one is left). For `|t| <= 0.1` the first omitted term `t¹⁷/17` is below
/// `6e-18` relative.
#[inline]
pub(crate) fn atan2_small<T: Real>(y: T, x: T) -> T {
    if !(x > T::zero() && y.abs() <= x * c::<T>(0.1)) {
        return y.atan2(x);
    }
    let t = y / x;
    let s = t * t;
    // t (1 - s/3 + s²/5 - s³/7 + s⁴/9 - s⁵/11 + s⁶/13 - s⁷/15), s = t², by Horner.
    let mut p = -T::one() / c(15.0);
    for (num, den) in [
        (1.0, 13.0),
        (-1.0, 11.0),
        (1.0, 9.0),
        (-1.0, 7.0),
        (1.0, 5.0),
        (-1.0, 3.0),
    ] {
        p = c::<T>(num) / c(den) + s * p;
    }
    t * (T::one() + s * p)
}

#[cfg(test)]
mod tests {
    //! The small-angle polynomials against libm over dense samples of their range.
    //! Negative control: the same polynomials one term shorter miss the bound.

    use super::{atan2_small, sin_cos_small};

    /// Units in the last place of `|reference|` (at least of 1e-300).
    fn ulps(x: f64, reference: f64) -> f64 {
        (x - reference).abs() / (f64::EPSILON * reference.abs().max(1e-300))
    }

    /// The sine one term shorter (without `d⁹/9!`): about `2.8e-10` relative at 0.1.
    fn short_sin(d: f64) -> f64 {
        let x = d * d;
        d * (1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0)))
    }

    const BOUND_ULPS: f64 = 4.0;

    #[test]
    fn small_sin_cos_are_within_four_ulps_of_libm() {
        let mut worst: f64 = 0.0;
        let mut short_worst: f64 = 0.0;
        for i in -20_000..=20_000 {
            let d = f64::from(i) * 0.1 / 20_000.0;
            let (s, c) = sin_cos_small(d);
            if d != 0.0 {
                worst = worst.max(ulps(s, d.sin()));
                short_worst = short_worst.max(ulps(short_sin(d), d.sin()));
            }
            worst = worst.max(ulps(c, d.cos()));
        }
        assert!(worst <= BOUND_ULPS, "worst {worst} ulps");
        assert!(
            short_worst > 10.0 * BOUND_ULPS,
            "negative control: {short_worst}"
        );
        // Beyond the polynomial's range, libm itself.
        assert_eq!(sin_cos_small(0.3), (0.3f64.sin(), 0.3f64.cos()));
    }

    #[test]
    fn small_atan2_is_within_four_ulps_of_libm() {
        let mut worst: f64 = 0.0;
        for x in [1e-3, 0.7, 1.0, 330.0, 1e6] {
            for i in -10_000..=10_000 {
                let y = f64::from(i) * 0.1 * x / 10_000.0;
                if y != 0.0 {
                    worst = worst.max(ulps(atan2_small(y, x), y.atan2(x)));
                }
            }
        }
        assert!(worst <= BOUND_ULPS, "worst {worst} ulps");
        // Outside: libm (behind the radar, wide angles, zero).
        for (y, x) in [(0.2, 1.0), (1.0, -3.0), (-0.01, -1.0), (0.0, 0.0)] {
            assert_eq!(atan2_small(y, x), f64::atan2(y, x));
        }
        // Negative control: atan two terms shorter (without t¹³/13 and t¹⁵/15) at
        // t = 0.1: about 350 ulps.
        let t: f64 = 0.1;
        let s = t * t;
        let short = t
            * (1.0 + s * (-1.0 / 3.0 + s * (0.2 + s * (-1.0 / 7.0 + s * (1.0 / 9.0 - s / 11.0)))));
        assert!(ulps(short, t.atan()) > 10.0 * BOUND_ULPS);
    }
}

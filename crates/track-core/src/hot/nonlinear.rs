//! The EKF's and UKF's updates for an observation `h` that reads only the leading `k`
//! state components ([`crate::Observation::leading_states`] `< S`): the range-bearing
//! radar, whose `h` depends on the two positions of a state ordered positions first
//! (issue 17, session F).
//!
//! Each computes what the general update of [`crate::nonlinear`] computes (its oracle in
//! `tests/nonlinear_structured.rs`: the same filter on an observation that does not
//! declare its structure), without the work on the entries the structure makes zero:
//!
//! - [`extended_leading`]: with `H = [J 0]` (`J` the first `k` columns), `P Hᵀ` and
//!   `H P Hᵀ` read only the first `k` columns of `P` (the linear `C = [I 0]` path's
//!   blocks with a dense `J`), and Joseph's form `L P - F Kᵀ` forms `L P` only on the
//!   entries it reads (the upper triangle and the first `k` columns, as
//!   [`super::update_positions_upper`]); the same products in the same order as the
//!   general update, with the zero terms left out.
//! - [`unscented_leading`]: the lower Cholesky factor `L` of `P` has `L_ij = 0` for
//!   `i < j`, so its columns `j >= k` have zero leading rows; the sigma points along them
//!   share the centre's leading components, so `h` of each is `h` of the centre, exactly.
//!   `h` is evaluated at `1 + 2k` points instead of `1 + 2S` (5 instead of 9 for the
//!   radar), and the sums fold those points' terms in closed form (below).

use nalgebra::{SMatrix, SVector};

use crate::filter::Update;
use crate::linalg::{Real, SmallCholesky, c, symmetrise};
use crate::nonlinear::{LN_2PI, SigmaWeights, at_step, finish, finite_sum, mask};
use crate::observation::{Observation, PositionFix};
use crate::{Error, Fix, Gaussian, Result};

/// The EKF update (Joseph's form) for a Jacobian `h = [J 0]` whose columns `k..S` are
/// zero, with the innovation already formed; lost components masked.
///
/// # Math
///
/// With `P₁ = P[:, ..k]` (the first `k` columns) and `J = h[:, ..k]`:
///
/// ```text
/// P Hᵀ = P₁ Jᵀ                    (S x M: S k M multiplications, not S² M)
/// S    = J (P Hᵀ)[..k, :] + R       (M x M: M k M, not M S M)
/// K    = P Hᵀ S⁻¹,   m' = m + K ν
/// L P  = P - K (P Hᵀ)ᵀ              on the upper triangle and the first k columns
/// F    = (L P)[:, ..k] Jᵀ - K R
/// P'   = L P - F Kᵀ                 on the upper triangle, mirrored (`joseph_from`)
/// ```
///
/// the general update's products with their zero terms dropped, each remaining sum in
/// the same order.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn extended_leading<T: Real, const S: usize, const M: usize, const K: usize, const SCORE: bool>(
    prior: &Gaussian<T, S>,
    h: &SMatrix<T, M, S>,
    r: &SMatrix<T, M, M>,
    mut innovation: SVector<T, M>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    let p = &prior.cov;
    // Loops into zeroed matrices, not `SMatrix::from_fn`: its closures were left out of
    // line (74 instructions of calls per step, issue 17, task N); the same sums in the
    // same order.
    let mut pht = SMatrix::<T, S, M>::zeros();
    for j in 0..M {
        for i in 0..S {
            let mut d = T::zero();
            for l in 0..K {
                d += p[(i, l)] * h[(j, l)];
            }
            pht[(i, j)] = d;
        }
    }
    let mut s = SMatrix::<T, M, M>::zeros();
    for j in 0..M {
        for i in 0..M {
            let mut d = T::zero();
            for l in 0..K {
                d += h[(i, l)] * pht[(l, j)];
            }
            s[(i, j)] = d + r[(i, j)];
        }
    }
    mask(fix, &mut innovation, &mut pht, &mut s);
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some(chol) = SmallCholesky::new(&s) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step,
        });
    };
    let gain: SMatrix<T, S, M> = chol.solve(&pht.transpose()).transpose();
    let mean = prior.mean + gain * innovation;
    // L P = P - K (P Hᵀ)ᵀ where Joseph's form reads it: the upper triangle (the form
    // itself) and the first k columns (for F).
    let mut lp = *p;
    for j in 0..S {
        let rows = if j < K { S } else { j + 1 };
        for i in 0..rows {
            let mut d = T::zero();
            for l in 0..M {
                d += gain[(i, l)] * pht[(j, l)];
            }
            lp[(i, j)] -= d;
        }
    }
    // F = (L P) Hᵀ - K R = (L P)[:, ..k] Jᵀ - K R.
    let mut f = SMatrix::<T, S, M>::zeros();
    for j in 0..M {
        for i in 0..S {
            let mut d = T::zero();
            for l in 0..K {
                d += lp[(i, l)] * h[(j, l)];
            }
            let mut e = T::zero();
            for l in 0..M {
                e += gain[(i, l)] * r[(l, j)];
            }
            f[(i, j)] = d - e;
        }
    }
    let cov = crate::filter::joseph_from(&lp, &f, &gain);
    finish::<T, S, M, SCORE>(mean, cov, innovation, s, &chol, fix, observed, step)
}

/// The EKF update for a full fix recast as a fix of the positions
/// ([`crate::Observation::position_fix`]): the linear filter's structured update for
/// `C = [I 0]` (`crate::hot::positions_upper_core`, Joseph's form on the upper triangle)
/// with the innovation `ν' = J⁻¹ ν` and the noise `R' = J⁻¹ R J⁻ᵀ`, then the scalars of
/// the measurement space.
///
/// # Math
///
/// With `H = [J 0]`, `S = J S' Jᵀ`, `S' = P_pp + R'` and `K = K' J⁻¹` (`K'` the gain of
/// the pseudo-fix), the EKF's posterior is the pseudo-fix's exactly:
///
/// ```text
/// m + K ν = m + K' ν',   K H = K' [I 0],   K R Kᵀ = K' R' K'ᵀ
/// νᵀ S⁻¹ ν = ν'ᵀ S'⁻¹ ν',   ln det S = ln det S' + 2 ln |det J|
/// ln p(y) ≈ -½ (M ln 2π + ln det S' + 2 ln |det J| + ν'ᵀ S'⁻¹ ν')
/// ```
///
/// so the range-bearing radar (`|det J| = 1/r`) gains `ln r` over the pseudo-fix's term.
/// The returned `ν` and `S = J (P_pp Jᵀ) + R` are [`extended_leading`]'s bit for bit;
/// the posterior, NIS and term equal its to rounding (`tests/range_bearing_pseudo.rs`).
/// `ln det S` takes one logarithm, of `Π L'_ii · |det J|`, unless that product leaves
/// the floating-point range (as `SmallCholesky::ln_determinant`).
///
/// Why it exists: the pseudo-fix needs none of the dense-`J` products of
/// [`extended_leading`] (`P Hᵀ`, `J (P Hᵀ)`, `(L P) Hᵀ`); measured in
/// `docs/benchmarks.md`, "Issue 17: the EKF as a pseudo-fix of the positions".
#[inline(always)]
pub(crate) fn extended_position_fix<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    prior: &Gaussian<T, S>,
    pf: &PositionFix<T, M>,
    r: &SMatrix<T, M, M>,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    // The positions' mean zeroed, so that the core's innovation `ν' - 0` is `ν'` exactly
    // and its mean `0 + K' ν'` is the increment; `m_p + K' ν'` is then the same single
    // addition as the core forms.
    let mut centred = *prior;
    for i in 0..M {
        centred.mean[i] = T::zero();
    }
    let Some((mut posterior, _, _, chol)) =
        crate::hot::positions_upper_core(&centred, &pf.position_innovation, &pf.position_noise_cov)
    else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step,
        });
    };
    for i in 0..M {
        posterior.mean[i] = prior.mean[i] + posterior.mean[i];
    }
    let nis = chol.mahalanobis(&pf.position_innovation);
    let (log_likelihood, finite) = if SCORE {
        let l = chol.l();
        let mut prod = pf.abs_det_jacobian;
        for i in 0..M {
            prod *= l[(i, i)];
        }
        let two: T = c(2.0);
        let ln_det = if prod > c(1e-280) && prod < c(1e280) {
            prod.ln() * two
        } else {
            (0..M).fold(pf.abs_det_jacobian.ln(), |s, i| s + l[(i, i)].ln()) * two
        };
        let ll = -(c::<T>(M as f64 * LN_2PI) + ln_det + nis) * c(0.5);
        (ll, (ll + finite_sum(&posterior)).is_finite())
    } else {
        (
            T::zero(),
            (nis + chol.diagonal_sum() + finite_sum(&posterior)).is_finite(),
        )
    };
    if !finite {
        return Err(Error::NonFinite {
            what: "filtered state (a fix too large to condition on)",
            index: step.unwrap_or(0),
        });
    }
    // S = J (P_pp Jᵀ) + R in the measurement space, as `extended_leading` forms it.
    let p = &prior.cov;
    let j = &pf.jacobian;
    let mut pht = SMatrix::<T, M, M>::zeros();
    for b in 0..M {
        for a in 0..M {
            let mut d = T::zero();
            for l in 0..M {
                d += p[(a, l)] * j[(b, l)];
            }
            pht[(a, b)] = d;
        }
    }
    let mut s = SMatrix::<T, M, M>::zeros();
    for b in 0..M {
        for a in 0..M {
            let mut d = T::zero();
            for l in 0..M {
                d += j[(a, l)] * pht[(l, b)];
            }
            s[(a, b)] = d + r[(a, b)];
        }
    }
    Ok(Update {
        posterior,
        innovation: pf.innovation,
        innovation_cov: s,
        nis,
        log_likelihood,
        observed: M,
    })
}

/// The lower Cholesky factor of `p` as [`SmallCholesky::new`] forms it, the same
/// operations in the same order (so its entries bit for bit, and `None` exactly when it
/// fails), without the last column's square root and reciprocal: the last pivot is only
/// tested (its entry is left zero). The UKF's structured update reads only the first
/// `k < S` columns (issue 17, task N: one square root and one division fewer per step;
/// tested against `SmallCholesky` in this module).
#[inline(always)]
pub(crate) fn leading_factor<T: Real, const S: usize>(
    p: &SMatrix<T, S, S>,
) -> Option<SMatrix<T, S, S>> {
    let mut l = SMatrix::<T, S, S>::zeros();
    for j in 0..S {
        let mut d = p[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        // Also rejects NaN.
        if d.partial_cmp(&T::zero()) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        if j + 1 == S {
            break;
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        let inv = T::one() / ljj;
        for i in (j + 1)..S {
            let mut v = p[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v * inv;
        }
    }
    Some(l)
}

/// The UKF update for an observation reading the first `k` state components, from the
/// centre and the `2 k` sigma points along the first `k` columns of the lower Cholesky
/// factor (the weights `w` of [`crate::SigmaPoints`] for `S` states, unchanged).
///
/// # Math
///
/// With `σ = √(n+λ)`, `L_j` the `j`-th column of the lower Cholesky factor of `P`,
/// `X_{±j} = m ± σ L_j`, `Y_{±j} = h(X_{±j})`, `Y_0 = h(m)`, `W` the weight of every
/// non-central point and `e = 2 (S - k) W` the weight of the points along the columns
/// `j >= k`, which measure `Y_0` exactly (`L_ij = 0` for `i < k <= j`):
///
/// ```text
/// ŷ = mean of (Y_0 with weight Wm_0 + e, Y_{±j} with W, j < k)  (circular for angles)
/// D_0 = Y_0 ⊖ ŷ,  D_{±j} = Y_{±j} ⊖ ŷ
/// S = (Wc_0 + e) D_0 D_0ᵀ + W Σ_{j<k} (D_{+j} D_{+j}ᵀ + D_{-j} D_{-j}ᵀ) + R
/// C = W Σ_{j<k} σ L_j (D_{+j} - D_{-j})ᵀ
/// ```
///
/// the general sums of [`crate::NonlinearFilter`]'s UKF with the `2 (S - k)` equal
/// terms grouped: in `C` the pair `±σ L_j` (`j >= k`) carries the same `D_0` and
/// cancels exactly, so the columns `j >= k` add nothing to the cross-covariance (their
/// weight is in `ŷ` and `S`); the columns `j < k` reach every row of `C`, velocities
/// included. The gain and mean are the general update's, the covariance its
/// `P - (K S) Kᵀ` as `P - C Kᵀ` (`K S = C`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn unscented_leading<
    T: Real,
    const S: usize,
    const M: usize,
    const K: usize,
    O: Observation<T, S, M>,
    const SCORE: bool,
>(
    observation: &O,
    w: &SigmaWeights<T>,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    // Every pivot of the factor, so that a predicted covariance that is not positive
    // definite is the same error as in the general update; only its first k columns are
    // used.
    let Some(l) = leading_factor(&prior.cov) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "predicted covariance",
            step,
        });
    };
    // σ L_j for j < k, and the points [m + σ L_0 .. m + σ L_{k-1}, m - σ L_0 ..].
    let l = &l;
    let mut cols = [SVector::<T, S>::zeros(); K];
    let mut xs = [[SVector::<T, S>::zeros(); K]; 2];
    {
        let flat = xs.as_flattened_mut();
        for j in 0..K {
            cols[j] = l.column(j) * w.scale;
            flat[j] = prior.mean + cols[j];
            flat[K + j] = prior.mean - cols[j];
        }
    }
    let mut ys = [[SVector::<T, M>::zeros(); K]; 2];
    // The 2 (S - k) points along the columns k.. measure y0: their weight joins the
    // centre's.
    let extra = c::<T>((2 * (S - K)) as f64) * w.other;
    let (y0, y_hat) = observation
        .measure_and_mean_around(
            &prior.mean,
            xs.as_flattened(),
            ys.as_flattened_mut(),
            w.mean0 + extra,
            w.other,
        )
        .map_err(|e| at_step(step, e))?;
    let flat_y = ys.as_flattened();
    let d0 = observation.residual(&y0, &y_hat);
    let mut s = d0 * d0.transpose() * (w.cov0 + extra) + observation.noise_cov();
    let mut cross = SMatrix::<T, S, M>::zeros();
    for j in 0..K {
        let dp = observation.residual(&flat_y[j], &y_hat);
        let dm = observation.residual(&flat_y[K + j], &y_hat);
        s += (dp * dp.transpose() + dm * dm.transpose()) * w.other;
        cross += cols[j] * ((dp - dm) * w.other).transpose();
    }
    // Exactly symmetric already unless `R` is not; as the general update.
    let mut s = symmetrise(&s);
    let mut innovation = observation.residual(fix.value(), &y_hat);
    mask(fix, &mut innovation, &mut cross, &mut s);
    // `let`-`else`, not `ok_or`: the eager error was built and dropped every step.
    let Some(chol) = SmallCholesky::new(&s) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step,
        });
    };
    let gain: SMatrix<T, S, M> = chol.solve(&cross.transpose()).transpose();
    let mean = prior.mean + gain * innovation;
    // P - C Kᵀ on the upper triangle, mirrored (exactly symmetric): `K S = C` (the gain
    // solves `K S = C`, with the masked `C` and `S`), so this is the general update's
    // `P - (K S) Kᵀ` without forming `K S` (issue 17, task N: 16 multiplications and a
    // product's latency fewer; equal to rounding, `tests/nonlinear_structured.rs`).
    let mut cov = prior.cov;
    for j in 0..S {
        for l in 0..M {
            let kjl = gain[(j, l)];
            for i in 0..=j {
                cov[(i, j)] -= cross[(i, l)] * kjl;
            }
        }
    }
    crate::filter::mirror_upper(&mut cov);
    finish::<T, S, M, SCORE>(mean, cov, innovation, s, &chol, fix, observed, step)
}

/// [`extended_leading`] for an observation reading the first `k` of `S` states, `k` one
/// to three (positions in one to three dimensions): the size a constant, so the loops
/// unroll. `None` for any other `k` (the general update then).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn extended<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    prior: &Gaussian<T, S>,
    h: &SMatrix<T, M, S>,
    r: &SMatrix<T, M, M>,
    innovation: SVector<T, M>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
    k: usize,
) -> Option<Result<Update<T, S, M>>> {
    Some(match k {
        1 if S > 1 => {
            extended_leading::<T, S, M, 1, SCORE>(prior, h, r, innovation, fix, observed, step)
        }
        2 if S > 2 => {
            extended_leading::<T, S, M, 2, SCORE>(prior, h, r, innovation, fix, observed, step)
        }
        3 if S > 3 => {
            extended_leading::<T, S, M, 3, SCORE>(prior, h, r, innovation, fix, observed, step)
        }
        _ => return None,
    })
}

/// [`unscented_leading`] for `k` one to three, as [`extended`]; `None` otherwise.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn unscented<
    T: Real,
    const S: usize,
    const M: usize,
    O: Observation<T, S, M>,
    const SCORE: bool,
>(
    observation: &O,
    w: &SigmaWeights<T>,
    prior: &Gaussian<T, S>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
    k: usize,
) -> Option<Result<Update<T, S, M>>> {
    Some(match k {
        1 if S > 1 => {
            unscented_leading::<T, S, M, 1, O, SCORE>(observation, w, prior, fix, observed, step)
        }
        2 if S > 2 => {
            unscented_leading::<T, S, M, 2, O, SCORE>(observation, w, prior, fix, observed, step)
        }
        3 if S > 3 => {
            unscented_leading::<T, S, M, 3, O, SCORE>(observation, w, prior, fix, observed, step)
        }
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use nalgebra::SMatrix;

    use super::leading_factor;
    use crate::linalg::SmallCholesky;

    /// A random symmetric 4x4 matrix from a xorshift stream: `A Aᵀ + shift I` with
    /// entries of `A` in (-1, 1) (positive definite for `shift > 0`, often not for
    /// `shift < 0`), scaled by `scale`.
    fn matrix(s: &mut u64, shift: f64, scale: f64) -> SMatrix<f64, 4, 4> {
        let mut u = || {
            *s ^= *s << 13;
            *s ^= *s >> 7;
            *s ^= *s << 17;
            (*s >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        let a = SMatrix::<f64, 4, 4>::from_fn(|_, _| u());
        (a * a.transpose() + SMatrix::identity() * shift) * scale
    }

    /// The factor's entries, all but the last diagonal one, are `SmallCholesky`'s bit
    /// for bit, and it fails exactly where `SmallCholesky` does: over 20 000 matrices,
    /// positive definite, indefinite (a negative shift) and with a NaN. Negative
    /// control: a variant that stops testing after the columns the UKF reads (the
    /// first two) accepts matrices that `SmallCholesky` rejects, and the same
    /// comparison catches it.
    #[test]
    fn leading_factor_is_small_cholesky_bit_for_bit() {
        let mut s = 17u64;
        let (mut failed, mut passed, mut short_accepts) = (0, 0, 0);
        for case in 0..20_000 {
            let shift = [1e-3, 0.5, -0.3, -1.0][case % 4];
            let scale = [1e-6, 1.0, 1e4, 1e9][(case / 4) % 4];
            let mut p = matrix(&mut s, shift, scale);
            if case % 997 == 0 {
                p[(2, 2)] = f64::NAN;
            }
            let full = SmallCholesky::new(&p);
            let lead = leading_factor(&p);
            assert_eq!(full.is_some(), lead.is_some(), "case {case}");
            if let (Some(f), Some(l)) = (&full, &lead) {
                let mut expected = *f.l();
                expected[(3, 3)] = 0.0;
                assert_eq!(expected, *l, "case {case}");
                passed += 1;
            } else {
                failed += 1;
            }
            // The negative control: the first two pivots only.
            let short = p[(0, 0)] > 0.0 && {
                let l10 = p[(1, 0)] / p[(0, 0)].sqrt();
                p[(1, 1)] - l10 * l10 > 0.0
            };
            if short && full.is_none() {
                short_accepts += 1;
            }
        }
        assert!(
            passed > 5000 && failed > 5000,
            "{passed} passed, {failed} failed"
        );
        assert!(short_accepts > 500, "negative control: {short_accepts}");
    }
}

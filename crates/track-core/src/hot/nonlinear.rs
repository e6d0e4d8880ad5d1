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
//! - [`extended_position_fix`]: the EKF on a full fix recast as a fix of the positions
//!   ([`crate::Observation::position_fix`]), the linear structured update (task R).
//! - The bearing of the EKF's predicted position and of the UKF's centre by
//!   [`super::trig::atan2_fast`] (task R).

use nalgebra::{SMatrix, SVector};

use crate::filter::Update;
use crate::fusion::Closed;
use crate::linalg::{Real, SmallCholesky, c, symmetrise};
use crate::nonlinear::{SigmaWeights, at_step, finish, finish_with, mask};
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
/// the same order. (Measured and not kept, session 12: `S⁻¹` by the 2 x 2 closed form
/// here, as in the pseudo-fix: the far radar's EKF step 1.458x the linear step against
/// 1.447-1.489x with the factor, and no longer the general update bit for bit.)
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
/// `C = [I 0]` (`crate::hot::positions_upper_from_innovation`, the arithmetic of
/// `positions_upper_core` after the innovation, Joseph's form on the upper triangle)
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
/// The returned `S = J (P_pp Jᵀ) + R` is [`extended_leading`]'s bit for bit, `ν` to an
/// ulp of the bearing (its `atan2` is [`super::trig::atan2_fast`]);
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
    fix: &Fix<T, M>,
    step: Option<usize>,
) -> Result<Update<T, S, M>> {
    let (posterior, nis, finite, ln_det) = match pseudo_fix_update::<T, S, M, SCORE>(prior, pf) {
        Ok(u) => u,
        Err(()) => {
            return Err(Error::NotPositiveDefinite {
                matrix: "innovation covariance",
                step,
            });
        }
    };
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
    finish_with::<T, S, M, SCORE>(
        posterior.mean,
        posterior.cov,
        pf.innovation,
        s,
        nis,
        ln_det,
        finite,
        fix,
        M,
        step,
    )
}

/// The linear update of [`extended_position_fix`]'s pseudo-fix: the posterior, the NIS
/// `ν'ᵀ S'⁻¹ ν'`, whether the factor's terms are finite (always `true` on the closed
/// form's path) and, when `SCORE`, `ln det S = ln det S' + 2 ln |det J|`; `Err` when
/// `S' = P_pp + R'` is not positive definite.
///
/// The update is the fused step's (`crate::fusion::positions_update_innovation`): for
/// two positions `S'⁻¹` by the closed form of `crate::fusion::spd_inverse_2x2` (one
/// division), `Kᵀ = S'⁻¹ C P`, then `crate::hot::positions_upper_with_gain` (Joseph's
/// form on the upper triangle, the structured linear update's arithmetic after its
/// gain); where the closed form does not decide (a determinant within `16 eps` of
/// cancelling, entries beyond `1e±70`), and for other `M`, the Cholesky factor's path
/// (two square roots and two divisions). `ln det S` with one logarithm of
/// `det S' · |det J|²`. Why the closed form: the factor's chain of square roots and
/// divisions was the EKF step's critical path after `R'` (the pseudo-fix adds `1/r²`
/// before it); measured in `docs/benchmarks.md`, "Issue 17, session 12".
#[allow(clippy::type_complexity)]
#[inline(always)]
fn pseudo_fix_update<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    prior: &Gaussian<T, S>,
    pf: &PositionFix<T, M>,
) -> core::result::Result<(Gaussian<T, S>, T, bool, T), ()> {
    let Some((posterior, nis, det, finite)) = crate::fusion::positions_update_innovation(
        prior,
        &pf.position_innovation,
        &pf.position_noise_cov,
    ) else {
        return Err(());
    };
    let ln_det = if SCORE {
        let j = pf.abs_det_jacobian;
        det.ln_times(j * j)
    } else {
        T::zero()
    };
    Ok((posterior, nis, finite, ln_det))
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
    if M == 2
        && let Some(u) =
            unscented_tail_2x2::<T, S, M, SCORE>(prior, &cross, s, innovation, fix, observed, step)
    {
        return u;
    }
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

/// The end of [`unscented_leading`] for two measured components (`M = 2`), from the
/// explicit inverse of the 2x2 innovation covariance instead of its Cholesky factor
/// (`crate::fusion::spd_inverse_2x2`, the closed form the fused step and the EKF's
/// pseudo-fix use):
///
/// ```text
/// δ = s₀₀ s₁₁ - s₀₁²,   S⁻¹ = [[s₁₁, -s₀₁], [-s₀₁, s₀₀]] / δ,   K = C S⁻¹
/// νᵀ S⁻¹ ν,   ln det S = ln δ
/// ```
///
/// the same gain, NIS and term to rounding (`tests/nonlinear_structured.rs`, against the
/// general UKF). `None` (the factor's path, with its errors) where the closed form is
/// not positive definite or does not decide (`δ` within `16 eps` of cancelling, entries
/// beyond `1e±70`): [`SmallCholesky`] then. Why it exists: the factor's two square
/// roots and two divisions are one chain at the end of the step, the inverse's one
/// division (task R: measured in `docs/benchmarks.md`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn unscented_tail_2x2<T: Real, const S: usize, const M: usize, const SCORE: bool>(
    prior: &Gaussian<T, S>,
    cross: &SMatrix<T, S, M>,
    s: SMatrix<T, M, M>,
    innovation: SVector<T, M>,
    fix: &Fix<T, M>,
    observed: usize,
    step: Option<usize>,
) -> Option<Result<Update<T, S, M>>> {
    let Closed::Inverse(s_inv, det) = crate::fusion::spd_inverse_2x2(&s) else {
        return None;
    };
    let (ia, ib, id) = (s_inv[(0, 0)], s_inv[(0, 1)], s_inv[(1, 1)]);
    let mut gain = SMatrix::<T, S, M>::zeros();
    for i in 0..S {
        let (c0, c1) = (cross[(i, 0)], cross[(i, 1)]);
        gain[(i, 0)] = c0 * ia + c1 * ib;
        gain[(i, 1)] = c0 * ib + c1 * id;
    }
    let mean = prior.mean + gain * innovation;
    // P - C Kᵀ on the upper triangle, mirrored, as the factor's path.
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
    let (n0, n1) = (innovation[0], innovation[1]);
    let nis = n0 * (ia * n0 + ib * n1) + n1 * (ib * n0 + id * n1);
    let ln_det = if SCORE { det.ln() } else { T::zero() };
    Some(finish_with::<T, S, M, SCORE>(
        mean, cov, innovation, s, nis, ln_det, true, fix, observed, step,
    ))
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

    use super::{leading_factor, pseudo_fix_update, unscented_tail_2x2};
    use crate::linalg::SmallCholesky;
    use crate::observation::PositionFix;
    use crate::{Fix, Gaussian};

    /// A draw in `[0, 1)` (xorshift).
    fn unit(s: &mut u64) -> f64 {
        *s ^= *s << 13;
        *s ^= *s >> 7;
        *s ^= *s << 17;
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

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

    /// The 2x2 tail of the UKF against the factor's arithmetic (`SmallCholesky`: the gain
    /// `C S⁻¹` by its solve, the NIS by `mahalanobis`, `ln det S` by `ln_determinant`) on
    /// 20 000 random positive definite `S` (condition numbers up to about 1e6) and
    /// cross-covariances: within 1e-12 relative per quantity. `None` for `S` not positive
    /// definite or a determinant beyond 1e280 (the factor's path then). Negative control:
    /// the inverse with the off-diagonal sign flipped is caught.
    #[test]
    fn unscented_tail_2x2_is_the_factors_arithmetic() {
        let mut s = 0x2b2_u64;
        let mut u = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut worst: f64 = 0.0;
        let mut control: f64 = f64::INFINITY;
        for _ in 0..20_000 {
            let (sa, sd) = (10f64.powf(6.0 * u() - 3.0), 10f64.powf(6.0 * u() - 3.0));
            let rho = 1.8 * u() - 0.9;
            let b = rho * (sa * sd).sqrt();
            let sm = SMatrix::<f64, 2, 2>::new(sa, b, b, sd);
            let cross = SMatrix::<f64, 4, 2>::from_fn(|_, _| 2.0 * u() - 1.0);
            let nu = nalgebra::Vector2::new(2.0 * u() - 1.0, 2.0 * u() - 1.0);
            let prior = Gaussian {
                mean: nalgebra::Vector4::zeros(),
                cov: SMatrix::<f64, 4, 4>::identity() * 1e3,
            };
            let fix = Fix::full(nu);
            let t = unscented_tail_2x2::<f64, 4, 2, true>(&prior, &cross, sm, nu, &fix, 2, None)
                .unwrap()
                .unwrap();
            let chol = SmallCholesky::new(&sm).unwrap();
            let gain = chol.solve(&cross.transpose()).transpose();
            let nis = chol.mahalanobis(&nu);
            let ll = -(2.0 * (2.0 * std::f64::consts::PI).ln() + chol.ln_determinant() + nis) / 2.0;
            let mean = prior.mean + gain * nu;
            let r = |a: f64, b: f64| (a - b).abs() / b.abs().max(1.0);
            worst = worst
                .max((t.posterior.mean - mean).amax() / mean.amax().max(1.0))
                .max(r(t.nis, nis))
                .max(r(t.log_likelihood, ll));
            // The control: the inverse with the off-diagonal's sign flipped.
            let flipped = SMatrix::<f64, 2, 2>::new(sm[(1, 1)], b, b, sm[(0, 0)])
                / (sm[(0, 0)] * sm[(1, 1)] - b * b);
            let wrong = prior.mean + cross * flipped * nu;
            if rho.abs() > 0.1 {
                control = control.min((wrong - mean).amax() / mean.amax().max(1.0));
            }
        }
        assert!(worst <= 1e-12, "worst {worst:e}");
        assert!(control > 1e-6, "negative control: {control:e}");
        let prior = Gaussian {
            mean: nalgebra::Vector4::zeros(),
            cov: SMatrix::<f64, 4, 4>::identity(),
        };
        let cross = SMatrix::<f64, 4, 2>::zeros();
        let nu = nalgebra::Vector2::new(0.1, 0.2);
        for sm in [
            SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0),
            SMatrix::<f64, 2, 2>::new(-1.0, 0.0, 0.0, -1.0),
            SMatrix::<f64, 2, 2>::new(1e150, 0.0, 0.0, 1e150),
            SMatrix::<f64, 2, 2>::new(1e-150, 0.0, 0.0, 1e-150),
            SMatrix::<f64, 2, 2>::new(f64::NAN, 0.0, 0.0, 1.0),
        ] {
            assert!(
                unscented_tail_2x2::<f64, 4, 2, true>(
                    &prior,
                    &cross,
                    sm,
                    nu,
                    &Fix::full(nu),
                    2,
                    None
                )
                .is_none(),
                "{sm:?}"
            );
        }
    }

    /// The NIS of the closed form (`ν'ᵀ S'⁻¹ ν'`, a quadratic form, not a sum of
    /// squares) is never negative, also next to `spd_inverse_2x2`'s guard (a determinant
    /// just above `16 eps a d`, where the rounding of the form is largest relative to it):
    /// 200 000 random `S'` with `det / (a d)` from `16 eps` to `1e-10`, innovations along
    /// random directions and along the large eigenvector (where the form is smallest). The bound from rounding
    /// analysis (`|error| <= 4 eps λmax(S'⁻¹) |ν'|²` against `q >= λmin(S'⁻¹) |ν'|²`) is
    /// touched only at `cond S' = 1 / (4 eps)`, the guard's edge; this measures it there.
    #[test]
    fn pseudo_fix_nis_is_never_negative_at_the_guard() {
        let mut state = 0x51f_u64;
        let mut least = f64::INFINITY;
        let mut taken = 0;
        for _ in 0..200_000 {
            let a = 10f64.powf(6.0 * unit(&mut state) - 3.0);
            let d = a * 10f64.powf(4.0 * unit(&mut state) - 2.0);
            // det / (a d) = 1 - ρ² from 16 eps to 1e-10.
            let gap = 16.0
                * f64::EPSILON
                * 10f64
                    .powf(5.0 * unit(&mut state))
                    .min(1e-10 / (16.0 * f64::EPSILON));
            let rho = (1.0 - gap).sqrt() * if unit(&mut state) < 0.5 { -1.0 } else { 1.0 };
            let b = rho * (a * d).sqrt();
            let prior = Gaussian {
                mean: SMatrix::<f64, 4, 1>::zeros(),
                cov: SMatrix::<f64, 4, 4>::from_fn(|i, j| match (i, j) {
                    (0, 0) => a,
                    (1, 1) => d,
                    (0, 1) | (1, 0) => b,
                    _ if i == j => 1.0,
                    _ => 0.0,
                }),
            };
            // Along the large eigenvector of S' (about (sqrt a, ±sqrt d)), where the form
            // is smallest against its rounding, or random.
            let nu = if unit(&mut state) < 0.5 {
                nalgebra::Vector2::new(a.sqrt(), rho.signum() * d.sqrt())
                    * (2.0 * unit(&mut state) - 1.0)
            } else {
                nalgebra::Vector2::new(
                    a.sqrt() * (2.0 * unit(&mut state) - 1.0),
                    d.sqrt() * (2.0 * unit(&mut state) - 1.0),
                )
            };
            let pf = PositionFix {
                innovation: nalgebra::Vector2::zeros(),
                jacobian: SMatrix::<f64, 2, 2>::identity(),
                position_innovation: nu,
                position_noise_cov: SMatrix::<f64, 2, 2>::zeros(),
                abs_det_jacobian: 1.0,
            };
            let s = prior.cov.fixed_view::<2, 2>(0, 0).into_owned();
            if matches!(
                crate::fusion::spd_inverse_2x2(&s),
                crate::fusion::Closed::Inverse(..)
            ) {
                taken += 1;
                let (_, nis, _, _) = pseudo_fix_update::<f64, 4, 2, true>(&prior, &pf).unwrap();
                least = least.min(nis);
            }
        }
        assert!(taken > 100_000, "the closed form took {taken}");
        assert!(least >= 0.0, "a negative NIS: {least:e}");
        // Negative control: the same form without the guard, at `det / (a d)` of 1 to 4
        // eps (the guard refuses those), goes negative: the probe finds what it looks for.
        let mut negative = 0;
        for _ in 0..20_000 {
            let a = 10f64.powf(6.0 * unit(&mut state) - 3.0);
            let d = a * 10f64.powf(4.0 * unit(&mut state) - 2.0);
            let gap = f64::EPSILON * (1.0 + 3.0 * unit(&mut state));
            let b = (1.0 - gap).sqrt() * (a * d).sqrt();
            let det = a * d - b * b;
            if det <= 0.0 {
                continue;
            }
            let (ia, ib, id) = (d / det, -b / det, a / det);
            let (n0, n1) = (a.sqrt(), d.sqrt());
            let n = n0 * (ia * n0 + ib * n1) + n1 * (ib * n0 + id * n1);
            negative += usize::from(n < 0.0);
        }
        assert!(
            negative > 0,
            "negative control: no negative form without the guard"
        );
    }

    /// The pseudo-fix's update by the closed-form `S'⁻¹` against the Cholesky factor's
    /// path (`positions_upper_from_innovation`, the arithmetic before session 12) on
    /// 20 000 random priors and pseudo-fixes, scales 1e-3..1e3 and correlations up to
    /// 0.999: the posterior, NIS and `ln det S` within 1e-12 relative (worst 2.4e-15);
    /// the control (the gain from the inverse with its off-diagonal's sign flipped)
    /// misses by at least 1e-9 (least 2e-6) where `S'` is correlated. A nearly
    /// singular `S'` (the closed form undecided) takes the factor's path bit for bit; an
    /// indefinite one is an error on both paths.
    #[test]
    fn pseudo_fix_closed_form_is_the_factors_update() {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let (mut worst, mut control) = (0.0_f64, f64::INFINITY);
        let factor_path = |prior: &Gaussian<f64, 4>, pf: &PositionFix<f64, 2>| {
            let (post, _, _, chol) = crate::hot::positions_upper_from_innovation(
                prior,
                pf.position_innovation,
                &pf.position_noise_cov,
            )
            .unwrap();
            let nis = chol.mahalanobis(&pf.position_innovation);
            let ln_det = chol.ln_determinant() + 2.0 * pf.abs_det_jacobian.ln();
            (post, nis, ln_det)
        };
        for _ in 0..20_000 {
            let scale = 10f64.powf(6.0 * unit(&mut state) - 3.0);
            let cov = matrix(&mut state, 0.1, scale);
            let prior = Gaussian {
                mean: SMatrix::<f64, 4, 1>::from_fn(|_, _| 100.0 * unit(&mut state)),
                cov,
            };
            let (sa, sd) = (
                scale * (0.1 + unit(&mut state)),
                scale * (0.1 + unit(&mut state)),
            );
            let rho = 0.999 * (2.0 * unit(&mut state) - 1.0);
            let b = rho * (sa * sd).sqrt();
            let pf = PositionFix {
                innovation: nalgebra::Vector2::zeros(),
                jacobian: SMatrix::<f64, 2, 2>::identity(),
                position_innovation: nalgebra::Vector2::new(
                    scale.sqrt() * (2.0 * unit(&mut state) - 1.0),
                    scale.sqrt() * (2.0 * unit(&mut state) - 1.0),
                ),
                position_noise_cov: SMatrix::<f64, 2, 2>::new(sa, b, b, sd),
                abs_det_jacobian: 10f64.powf(4.0 * unit(&mut state) - 2.0),
            };
            let (post, nis, fin, ln_det) =
                pseudo_fix_update::<f64, 4, 2, true>(&prior, &pf).unwrap();
            assert!(fin);
            let (want, want_nis, want_ln_det) = factor_path(&prior, &pf);
            let r = |a: f64, b: f64| (a - b).abs() / b.abs().max(1.0);
            let m = (post.mean - want.mean).amax() / want.mean.amax().max(1.0);
            let c = (post.cov - want.cov).amax() / want.cov.amax();
            worst = worst
                .max(m)
                .max(c)
                .max(r(nis, want_nis))
                .max(r(ln_det, want_ln_det));
            // The control: the gain with the inverse's off-diagonal sign flipped.
            let p = &prior.cov;
            let s = SMatrix::<f64, 2, 2>::from_fn(|i, j| p[(i, j)] + pf.position_noise_cov[(i, j)]);
            let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
            let flipped =
                SMatrix::<f64, 2, 2>::new(s[(1, 1)], s[(0, 1)], s[(1, 0)], s[(0, 0)]) / det;
            let cp = SMatrix::<f64, 2, 4>::from_fn(|i, j| p[(i, j)]);
            let wrong = prior.mean + (flipped * cp).transpose() * pf.position_innovation;
            if (s[(0, 1)] / (s[(0, 0)] * s[(1, 1)]).sqrt()).abs() > 0.1 {
                control = control.min((wrong - want.mean).amax() / want.mean.amax().max(1.0));
            }
        }
        println!("closed form against the factor: worst {worst:e}, control {control:e}");
        assert!(worst <= 1e-12, "worst {worst:e}");
        assert!(control > 1e-9, "negative control: {control:e}");
        // Nearly singular S' (determinant within 16 eps of cancelling, positive): the
        // closed form does not decide, the factor's path runs, bit for bit.
        let b = 1.0 - 1e-15;
        let prior = Gaussian {
            mean: SMatrix::<f64, 4, 1>::zeros(),
            cov: SMatrix::<f64, 4, 4>::from_fn(|i, j| match (i, j) {
                (0, 1) | (1, 0) => b,
                _ if i == j => 1.0,
                _ => 0.0,
            }),
        };
        let pf = PositionFix {
            innovation: nalgebra::Vector2::zeros(),
            jacobian: SMatrix::<f64, 2, 2>::identity(),
            position_innovation: nalgebra::Vector2::new(1e-8, -1e-8),
            position_noise_cov: SMatrix::<f64, 2, 2>::identity() * 1e-17,
            abs_det_jacobian: 1.0,
        };
        let s =
            SMatrix::<f64, 2, 2>::from_fn(|i, j| prior.cov[(i, j)] + pf.position_noise_cov[(i, j)]);
        assert!(matches!(
            crate::fusion::spd_inverse_2x2(&s),
            crate::fusion::Closed::Undecided
        ));
        let (want, _, _, chol) = crate::hot::positions_upper_from_innovation(
            &prior,
            pf.position_innovation,
            &pf.position_noise_cov,
        )
        .expect("the factor decides");
        let (post, nis, _, _) = pseudo_fix_update::<f64, 4, 2, true>(&prior, &pf).unwrap();
        assert_eq!(post, want);
        assert_eq!(nis, chol.mahalanobis(&pf.position_innovation));
        // Indefinite S': an error (the factor fails too).
        let mut bad = prior;
        bad.cov = SMatrix::<f64, 4, 4>::identity();
        bad.cov[(0, 1)] = 5.0;
        bad.cov[(1, 0)] = 5.0;
        assert!(pseudo_fix_update::<f64, 4, 2, true>(&bad, &pf).is_err());
        assert!(
            crate::hot::positions_upper_from_innovation(
                &bad,
                pf.position_innovation,
                &pf.position_noise_cov
            )
            .is_none()
        );
    }
}

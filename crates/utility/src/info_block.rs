//! The information utility's hot loop over blocks of scenarios (issue 16: the plan under
//! 50 ms), every trick of it in one place.
//!
//! The planner scores a candidate that moves one drone by
//! [`crate::DroneLooks::value_with`] of the other drones' summary and the moved drone's
//! look, once per step and scenario. One call per scenario through the trait object
//! spent a third of the plan in `ln` (glibc's, one call at a time) and most of the rest
//! in the call's overhead. Here the scenarios of one step go through in one call, in
//! three passes:
//!
//! 1. *groups*: per scenario, the subsets of equal probability whose determinants share
//!    one logarithm ([`crate::InformationUtility`]'s grouping, unchanged), written to a
//!    flat list instead of taking each logarithm at once;
//! 2. *logarithms*: [`Log::ln_in_place`] over the whole list, branch-free so that the loop
//!    vectorises (four lanes with the AVX2 dispatch of [`crate::simd`]);
//! 3. *sums*: per scenario, `Σ_g p_g (ln Π_g + |g| ln det P)` in the order the scalar
//!    form sums.
//!
//! With the same logarithm the block values are bit for bit those of the scalar
//! [`crate::DroneLooks::value_with`] (`tests/info_block.rs`), so the plan does not depend
//! on the block size or the instruction set. The logarithm is [`ln`] (musl's algorithm,
//! within one ulp of glibc's `log`, `ln_is_within_one_ulp_of_libm_over_the_range`) unless
//! the utility was built with [`crate::InformationUtility::with_libm_ln`], which keeps
//! `f64::ln`'s numbers exactly.
//!
//! Measured gains: `docs/benchmarks.md`, "Issue 16: the block information kernel".

/// fdlibm's split of ln 2: the high part has 32 trailing zero bits, so `k ln2_hi` is
/// exact for `|k| < 2^11`.
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// fdlibm's `e_log.c` polynomial of `R(z) = (ln((1+s)/(1-s)) - 2s)/s`, `z = s²`
/// (Remez, error below `2^-58.45` on `|s| <= 0.1716`).
const LG1: f64 = f64::from_bits(0x3fe5_5555_5555_5593);
const LG2: f64 = f64::from_bits(0x3fd9_9999_9997_fa04);
const LG3: f64 = f64::from_bits(0x3fd2_4924_9422_9359);
const LG4: f64 = f64::from_bits(0x3fcc_71c5_1d8e_78af);
const LG5: f64 = f64::from_bits(0x3fc7_4664_96cb_03de);
const LG6: f64 = f64::from_bits(0x3fc3_9a09_d078_c69f);
const LG7: f64 = f64::from_bits(0x3fc2_f112_df3e_5244);

/// `ln x` for a *normal* positive finite `x` (`f64::MIN_POSITIVE <= x <= f64::MAX`),
/// without branches or calls, so that a loop over it vectorises; outside that range
/// the result is wrong (use [`ln`]).
///
/// # Math
///
/// ```text
/// x = 2^k m,  m ∈ [√2/2, √2)     (bit operations on the exponent field)
/// f = m - 1,  s = f / (2 + f),   ln m = 2 atanh s = f - f²/2 + s (f²/2 + R(s²))
/// ln x = k ln2_hi + (f - (f²/2 - (s (f²/2 + R) + k ln2_lo)))
/// ```
///
/// with fdlibm's degree-7 polynomial `R` (evaluated in two halves, even and odd powers
/// of `w = s⁴`, as fdlibm does) and `k` converted to `f64` by the `2^52` trick (AVX2 has
/// no 64-bit integer conversion). This is musl's and fdlibm's `log` without its special
/// cases: error below one ulp.
///
/// # References
///
/// fdlibm `e_log.c` (Sun Microsystems, 1993); musl `src/math/log.c`.
#[inline(always)]
pub(crate) fn ln_normal(x: f64) -> f64 {
    ln_normal_with(x, LG6, LG7)
}

/// [`ln_normal`] with the polynomial's two highest coefficients given (the accuracy
/// test's control truncates them).
#[inline(always)]
fn ln_normal_with(x: f64, lg6: f64, lg7: f64) -> f64 {
    const TWO52: f64 = 4_503_599_627_370_496.0;
    let bits = x.to_bits();
    // The high word moved so that m >= √2/2 (0x3fe6a09e) lands at exponent 0.
    let hx = (bits >> 32) + (0x3ff0_0000 - 0x3fe6_a09e);
    let e = hx >> 20;
    let m = f64::from_bits((((hx & 0x000f_ffff) + 0x3fe6_a09e) << 32) | (bits & 0xffff_ffff));
    // k = e - 1023, exactly, through the mantissa of 2^52 (e < 2^11).
    let dk = (f64::from_bits(TWO52.to_bits() | e) - TWO52) - 1023.0;
    let f = m - 1.0;
    let hfsq = 0.5 * f * f;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * lg6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * lg7)));
    let r = t2 + t1;
    s * (hfsq + r) + dk * LN2_LO - hfsq + f + dk * LN2_HI
}

/// `ln x` for every `x`: [`ln_normal`] for the normal positive numbers, `f64::ln`
/// (subnormals, zero, negatives, infinities, NaN) otherwise.
#[inline(always)]
pub(crate) fn ln(x: f64) -> f64 {
    if (f64::MIN_POSITIVE..=f64::MAX).contains(&x) {
        ln_normal(x)
    } else {
        x.ln()
    }
}

/// The logarithm a utility takes: [`ln`] (fast, the default) or `f64::ln`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) enum Log {
    /// [`ln`]: musl's algorithm, branch-free, within one ulp of `f64::ln`.
    #[default]
    Fast,
    /// `f64::ln` (glibc's `log` on Linux): the numbers of the scalar form before the
    /// block kernel.
    Libm,
}

impl Log {
    /// `ln x`.
    #[inline(always)]
    pub(crate) fn ln(self, x: f64) -> f64 {
        match self {
            Self::Fast => ln(x),
            Self::Libm => x.ln(),
        }
    }

    /// `x ← ln x` for every element: the branch-free [`ln_normal`] over the slice
    /// (it vectorises), then `f64::ln` again from the arguments for the elements
    /// outside the normal range (none in the information utility's use: its products
    /// are kept inside `[1e-280, 1e280]`, its determinants are those of `P⁻¹` plus
    /// information).
    #[inline(always)]
    pub(crate) fn ln_in_place(self, xs: &mut [f64]) {
        match self {
            Self::Fast => {
                let mut abnormal = false;
                for x in xs.iter() {
                    abnormal |= !(f64::MIN_POSITIVE..=f64::MAX).contains(x);
                }
                if abnormal {
                    for x in xs.iter_mut() {
                        *x = ln(*x);
                    }
                    return;
                }
                for x in xs.iter_mut() {
                    *x = ln_normal(*x);
                }
            }
            Self::Libm => {
                for x in xs.iter_mut() {
                    *x = x.ln();
                }
            }
        }
    }
}

/// The running grouping of [`crate::InformationUtility`]'s planar form: consecutive
/// subsets of bitwise equal probability multiply their determinants into one product,
/// kept inside `[1e-280, 1e280]` (a new group starts before it would leave it), whose
/// logarithm they then share:
/// `Σ_A p (ln det Λ_A + ln det P) = p (ln Π_A det Λ_A + |group| ln det P)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Grouping {
    p: f64,
    product: f64,
    len: f64,
}

/// A closed group: `(p, Π det, |group|)`.
pub(crate) type Group = (f64, f64, f64);

impl Grouping {
    #[inline(always)]
    pub(crate) fn new() -> Self {
        Self {
            p: 0.0,
            product: 1.0,
            len: 0.0,
        }
    }

    /// Adds the subset of probability `prob` and information `[a, b, c]`: `Err` when
    /// the information is not positive definite, `Ok(Some(group))` when it closes the
    /// group before it.
    #[inline(always)]
    #[allow(clippy::result_unit_err)]
    pub(crate) fn add(&mut self, prob: f64, l: &[f64; 3]) -> Result<Option<Group>, ()> {
        if prob == 0.0 {
            return Ok(None);
        }
        let det = l[0] * l[2] - l[1] * l[1];
        // Λ is P⁻¹ (positive definite) plus positive semi-definite information.
        if !(l[0] > 0.0 && det > 0.0 && det.is_finite()) {
            return Err(());
        }
        let product = self.product * det;
        if self.len > 0.0 && prob == self.p && product > 1e-280 && product < 1e280 {
            self.product = product;
            self.len += 1.0;
            Ok(None)
        } else {
            let closed = self.finish();
            (self.p, self.product, self.len) = (prob, det, 1.0);
            Ok(closed)
        }
    }

    /// The open group, if any.
    #[inline(always)]
    pub(crate) fn finish(&self) -> Option<Group> {
        (self.len > 0.0).then_some((self.p, self.product, self.len))
    }
}

/// At most this many scenarios per pass of [`values_with_planar`] ...
const BLOCK: usize = 64;

/// ... and at most this many groups (its lists live on the stack: 6 KB).
const CAP: usize = 256;

/// The most groups of one scenario: one per subset of the rest's drones.
pub(crate) const MAX_GROUPS: usize = 1 << crate::information::MAX_REST_DRONES;

/// What one scenario's value is made of.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// `(1 - p) R_0 + p Σ_g ...` over its groups.
    Groups,
    /// `R_0`: the moved drone cannot see (`p = 0`).
    Rest,
    /// NaN: a bad look or an information that is not positive definite.
    Bad,
}

/// `out[s] = value_with(rest_s, look_s)` of the planar information utility (`D = 2`)
/// for every scenario `s < out.len()`: the rest summaries at `rest[s r ..][..r]`, the
/// looks at `looks[s w ..][..w]` (`w = 5`), in the three passes of the module's
/// documentation; bit for bit the scalar form's arithmetic with the same [`Log`].
/// Returns `false` (and writes nothing) when a summary has more than [`MAX_GROUPS`]
/// subsets or more than fit in `r`: the caller then takes the scalar form.
#[inline(always)]
pub(crate) fn values_with_planar(
    log: Log,
    ln_det_p: f64,
    (rest, r): (&[f64], usize),
    (looks, w): (&[f64], usize),
    out: &mut [f64],
) -> bool {
    let n = out.len();
    if r < 2 || w != 5 || rest.len() < n * r || looks.len() < n * w {
        return false;
    }
    let (rest, looks) = (&rest[..n * r], &looks[..n * w]);
    if rest
        .chunks_exact(r)
        .any(|rs| rs[1] as usize > MAX_GROUPS || 2 + (rs[1] as usize) * w > r)
    {
        return false;
    }
    // Group k: probability, |group| ln det P, and the product (then its logarithm).
    let mut gp = [0.0; CAP];
    let mut gc = [0.0; CAP];
    let mut gx = [0.0; CAP];
    let mut count = [0usize; BLOCK];
    let mut kind = [Kind::Bad; BLOCK];
    let mut start = 0;
    while start < n {
        let mut total = 0;
        let mut end = start;
        // 1. The groups of every scenario of the block, in the scalar form's order.
        while end < n && end - start < BLOCK && total + MAX_GROUPS <= CAP {
            let s = end;
            let (rs, look) = (&rest[s * r..(s + 1) * r], &looks[s * w..(s + 1) * w]);
            let p = look[0];
            let at = total;
            let k = if !(0.0..=1.0).contains(&p) {
                Kind::Bad
            } else if p == 0.0 {
                Kind::Rest
            } else {
                // Grouping::add written out (no early exit: a scenario with a bad
                // subset is dropped whole, so what follows it does not matter).
                let (ia, ib, ic) = (look[1], look[2], look[4]);
                let (mut gq, mut product, mut len) = (0.0, 1.0, 0.0);
                let mut ok = true;
                for b in rs[2..].chunks_exact(5).take(rs[1] as usize) {
                    let q = b[0];
                    if q == 0.0 {
                        continue;
                    }
                    let (la, lc, lb) = (b[1] + ia, b[4] + ic, b[2] + ib);
                    let det = la * lc - lb * lb;
                    ok &= la > 0.0 && det > 0.0 && det.is_finite();
                    let merged = product * det;
                    if len > 0.0 && q == gq && merged > 1e-280 && merged < 1e280 {
                        product = merged;
                        len += 1.0;
                    } else {
                        if len > 0.0 && total < CAP {
                            (gp[total], gc[total], gx[total]) = (gq, len * ln_det_p, product);
                            total += 1;
                        }
                        (gq, product, len) = (q, det, 1.0);
                    }
                }
                if len > 0.0 && total < CAP {
                    (gp[total], gc[total], gx[total]) = (gq, len * ln_det_p, product);
                    total += 1;
                }
                if ok { Kind::Groups } else { Kind::Bad }
            };
            if k == Kind::Bad {
                total = at;
            }
            kind[s - start] = k;
            count[s - start] = total - at;
            end += 1;
        }
        // 2. One logarithm per group, over the block's list.
        log.ln_in_place(&mut gx[..total]);
        // 3. The sums, in the scalar form's order.
        let mut g = 0;
        for s in start..end {
            let (r0, p) = (rest[s * r], looks[s * w]);
            let c = count[s - start];
            out[s] = match kind[s - start] {
                Kind::Bad => f64::NAN,
                Kind::Rest => r0,
                Kind::Groups => {
                    let mut expected = 0.0;
                    for k in g..g + c {
                        expected += gp[k] * (gx[k] + gc[k]);
                    }
                    (1.0 - p) * r0 + p * expected
                }
            };
            g += c;
        }
        start = end;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    /// The worst error in ulps of `f` against glibc's `log` (`f64::ln`, an independent
    /// implementation) over: a dense grid of the reduced range's both sides
    /// (`[0.5, 2]`, where the cancellation near 1 is), 10^5 log-uniform draws over the
    /// whole normal range, and every power of two with its neighbours.
    fn worst(f: impl Fn(f64) -> f64) -> u64 {
        let mut worst = 0;
        let n = 200_000;
        for i in 0..=n {
            let x = 0.5 + 1.5 * i as f64 / n as f64;
            worst = worst.max(ulps(f(x), x.ln()));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(16);
        for _ in 0..100_000 {
            let x = (rng.random_range(-708.0..709.7f64)).exp();
            worst = worst.max(ulps(f(x), x.ln()));
        }
        for e in -1022..1024 {
            let x = 2f64.powi(e);
            for y in [
                x,
                f64::from_bits(x.to_bits() + 1),
                f64::from_bits(x.to_bits() - 1),
            ] {
                if (f64::MIN_POSITIVE..=f64::MAX).contains(&y) {
                    worst = worst.max(ulps(f(y), y.ln()));
                }
            }
        }
        worst
    }

    #[test]
    fn ln_is_within_one_ulp_of_libm_over_the_range() {
        // fdlibm's bound is < 1 ulp against the true value; glibc's log is correctly
        // rounded in practice, so the two differ by at most one ulp.
        let w = worst(ln_normal);
        assert!(w <= 1, "worst {w} ulps");
        // Exact where it must be.
        assert_eq!(ln(1.0), 0.0);
        assert_eq!(ln(f64::MAX), f64::MAX.ln());
    }

    #[test]
    fn a_truncated_polynomial_fails_the_accuracy_test() {
        // The obvious wrong implementation: fdlibm's polynomial cut at degree 5 (Lg6 =
        // Lg7 = 0). Its error near m = √2 is about 2^-40 relative, thousands of ulps.
        let w = worst(|x| ln_normal_with(x, 0.0, 0.0));
        assert!(w > 100, "the truncated polynomial passed: worst {w} ulps");
    }

    #[test]
    fn ln_falls_back_to_libm_outside_the_normal_range() {
        for x in [
            0.0,
            -0.0,
            -1.0,
            5e-324,
            1e-310,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            assert_eq!(ln(x).to_bits(), x.ln().to_bits(), "x = {x}");
        }
        assert!(ln(f64::NAN).is_nan());
        let args = [2.0, 1e-310, 0.0, 3.5, f64::INFINITY];
        let mut out = args;
        Log::Fast.ln_in_place(&mut out);
        for (o, x) in out.iter().zip(args) {
            assert_eq!(o.to_bits(), ln(x).to_bits(), "x = {x}");
        }
        let mut normal = [2.0, 0.3, 1e200];
        Log::Fast.ln_in_place(&mut normal);
        for (o, x) in normal.iter().zip([2.0f64, 0.3, 1e200]) {
            assert_eq!(o.to_bits(), ln(x).to_bits(), "x = {x}");
        }
        let mut out = args;
        Log::Libm.ln_in_place(&mut out);
        for (o, x) in out.iter().zip(args) {
            assert_eq!(o.to_bits(), x.ln().to_bits(), "x = {x}");
        }
    }
}

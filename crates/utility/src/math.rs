//! Branch-free elementary functions that the compiler can vectorise in the hot loops.

/// `e^x` to within a few units in the last place, written without branches or calls so
/// that a loop over scenarios vectorises.
///
/// # Math
///
/// ```text
/// k = round(x / ln 2),   r = x - k ln 2   (ln 2 split in two parts, Cody-Waite)
/// e^x = 2^k e^r,         e^r by a degree-11 near-minimax polynomial on |r| <= ln(2)/2
///                        (see exp_in_range)
/// ```
///
/// Results below `e^-708` (about `3.3e-308`, the edge of the normal range) are flushed to
/// `0`; arguments above `709` give `+inf` (the true overflow is at `709.78`); NaN gives
/// NaN.
///
/// # References
///
/// W. J. Cody and W. Waite, *Software Manual for the Elementary Functions*, 1980.
#[inline(always)]
pub(crate) fn exp(x: f64) -> f64 {
    let xc = if x > 709.0 { 709.0 } else { x };
    let y = exp_non_positive(xc);
    let y = if x > 709.0 { f64::INFINITY } else { y };
    if x.is_nan() { x } else { y }
}

/// `e^x` for `x <= 709` (the kernels' arguments `-q / (2ℓ²) <= 0`), as [`exp`] without
/// its overflow and NaN selects: fewer instructions in the hottest loop. Flushes results
/// below `e^-708` to 0 (so `e^-inf = 0`); arguments above 709 are clamped to 709 (so
/// the exponent cannot wrap into the sign bit), giving `e^709 ≈ 8.2e307`.
#[inline(always)]
pub(crate) fn exp_non_positive(x: f64) -> f64 {
    let xc = if x < -708.0 { -708.0 } else { x };
    let xc = if xc > 709.0 { 709.0 } else { xc };
    let y = exp_in_range(xc);
    if x < -708.0 { 0.0 } else { y }
}

/// `e^x` for `-708 <= x <= 709` only (no clamp, no select: the caller keeps its argument
/// in range; outside it the exponent field wraps and the result is wrong).
///
/// # Math
///
/// ```text
/// k = round(x / ln 2),   r = x - k ln 2   (ln 2 split in two parts, Cody-Waite)
/// e^x = 2^k p(r),        p the degree-11 near-minimax polynomial of e^r on
///                        |r| <= ln(2)/2 (Chebyshev fit; evaluated by Estrin's scheme)
/// ```
///
/// The fit's error is below `3.2e-18` absolute (`4.5e-18` relative, as `e^r >= 0.7`),
/// `1.7e-17` relative with its coefficients rounded to `f64` (0.15 ulp): the result's
/// error is the rounding of the evaluation, checked against `f64::exp` on a dense grid
/// (`exp_is_within_four_ulps_of_std_on_a_dense_grid`).
#[inline(always)]
pub(crate) fn exp_in_range(x: f64) -> f64 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    // fdlibm's split of ln 2: the high part has 32 trailing zero bits, so k ln2_hi is
    // exact for |k| < 2^11.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    // 1.5 * 2^52: adding it rounds to an integer held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    // Chebyshev fit of e^r on [-ln(2)/2, ln(2)/2] (mpmath.chebyfit, 12 terms); c0 = c1
    // = 1 to double precision.
    const C2: f64 = 0.500_000_000_000_001_9;
    const C3: f64 = 0.166_666_666_666_666_8;
    const C4: f64 = 0.041_666_666_666_488_1;
    const C5: f64 = 0.008_333_333_333_319_601;
    const C6: f64 = 0.001_388_888_895_231_477_5;
    const C7: f64 = 0.000_198_412_698_900_471_13;
    const C8: f64 = 2.480_148_548_232_849_4e-5;
    const C9: f64 = 2.755_724_091_857_897e-6;
    const C10: f64 = 2.763_263_963_904_103e-7;
    const C11: f64 = 2.511_003_760_596_377_7e-8;
    let t = x * LOG2E + SHIFT;
    let kf = t - SHIFT;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    // Estrin's scheme: pairs, then powers r², r⁴, r⁸, so that the dependency chain is
    // 4 levels deep instead of Horner's 11.
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let a0 = 1.0 + r;
    let a1 = C2 + r * C3;
    let a2 = C4 + r * C5;
    let a3 = C6 + r * C7;
    let a4 = C8 + r * C9;
    let a5 = C10 + r * C11;
    let b0 = a0 + r2 * a1;
    let b1 = a2 + r2 * a3;
    let b2 = a4 + r2 * a5;
    let d0 = b0 + r4 * b1;
    let p = d0 + r8 * b2;
    let k = (t.to_bits() as i64).wrapping_sub(SHIFT.to_bits() as i64);
    let scale = f64::from_bits(((k + 1023) << 52) as u64);
    p * scale
}

/// The logistic function `1 / (1 + e^-z)`, in `[0, 1]` for every `z` (NaN for NaN).
#[inline(always)]
pub(crate) fn logistic(z: f64) -> f64 {
    1.0 / (1.0 + exp(-z))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn exp_is_within_four_ulps_of_std_on_a_dense_grid() {
        let mut worst = 0;
        let n = 200_000;
        for i in 0..=n {
            let x = -708.0 + 1417.0 * i as f64 / n as f64;
            worst = worst.max(ulps(exp(x), x.exp()));
        }
        assert!(worst <= 4, "worst error {worst} ulps");
    }

    #[test]
    fn exp_is_exact_at_zero_and_handles_the_edges() {
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert_eq!(exp(-1000.0), 0.0);
        assert_eq!(exp(f64::INFINITY), f64::INFINITY);
        assert!(exp(f64::NAN).is_nan());
        assert!(exp(-707.9) > 0.0);
        assert_eq!(exp_non_positive(f64::NEG_INFINITY), 0.0);
        assert_eq!(exp_non_positive(-0.5), exp(-0.5));
    }

    #[test]
    fn exp_non_positive_clamps_large_arguments_instead_of_wrapping_the_exponent() {
        // Without the clamp, x = 800 sets the exponent field past 2047 and into the sign
        // bit: a negative or wrong result.
        for x in [709.5, 800.0, 1e4, f64::INFINITY] {
            assert_eq!(exp_non_positive(x), exp(709.0), "x = {x}");
        }
        assert_eq!(exp_non_positive(709.0), exp(709.0));
    }

    #[test]
    fn logistic_is_a_probability_with_centre_one_half() {
        assert_eq!(logistic(0.0), 0.5);
        assert_eq!(logistic(f64::INFINITY), 1.0);
        assert_eq!(logistic(f64::NEG_INFINITY), 0.0);
        assert!((logistic(2.0) + logistic(-2.0) - 1.0).abs() < 1e-15);
    }
}

//! The range-bearing radar's trigonometry on the filters' hot paths (issue 17), each
//! function with its reason and its test against libm in this module:
//!
//! - [`sin_cos_small`] and [`atan2_small`]: the UKF's sigma points' bearings relative to
//!   the centre's, angles of a few hundredths of a radian, where libm's calls were 60 % of
//!   the step (the UKF step 4097 -> 2333 instructions; session K);
//! - [`asin_small`]: the same rotations from their sines, one division per point
//!   (task N);
//! - [`atan2_fast`]: `atan2` from one division (fdlibm's polynomial), the bearing of the
//!   EKF's predicted position and of the UKF's centre (task R).
//!
//! Measured in `docs/benchmarks.md` (issue 17's sections).

use crate::linalg::{Real, c};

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

/// `asin(x)` for `|x| <= 0.1` by its Maclaurin series through `x¹⁵`,
/// `x + Σ_{k=1}^{7} c_k x^{2k+1}` with `c_k = (2k)! / (4ᵏ (k!)² (2k+1))` (Abramowitz and
/// Stegun 4.4.40), by Horner in `x²`; libm's `asin` beyond. The first omitted term,
/// `c₈ x¹⁷` (`c₈ = 6435/557056`), is below `1.2e-18 |x|` there, a hundredth of a unit of
/// the last place; the sum's rounding is a few units (bounded in
/// this module's tests against libm over the whole interval). The range-bearing
/// radar's sigma points are rotated from the centre's direction by such small angles
/// ([`RangeBearing`]'s `measure_and_mean_around`).
#[inline(always)]
pub(crate) fn asin_small<T: Real>(x: T) -> T {
    // Beyond 0.1, or NaN.
    if !matches!(
        x.abs().partial_cmp(&c::<T>(0.1)),
        Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
    ) {
        return x.asin();
    }
    let s = x * x;
    let mut p: T = c(143.0 / 10240.0);
    for k in [
        231.0 / 13312.0,
        63.0 / 2816.0,
        35.0 / 1152.0,
        5.0 / 112.0,
        3.0 / 40.0,
        1.0 / 6.0,
    ] {
        p = c::<T>(k) + s * p;
    }
    x + x * (s * p)
}

/// `atan(2^-1)`, `atan(1)` as high and low parts (fdlibm's `atanhi`, `atanlo`).
const ATAN_HALF: (f64, f64) = (4.636_476_090_008_061e-1, 2.269_877_745_296_168_7e-17);
const ATAN_ONE: (f64, f64) = (std::f64::consts::FRAC_PI_4, 3.061_616_997_868_383e-17);
/// `π/2` and `π` as high and low parts (fdlibm's `pi_o_2`, `pi`, `pi_lo`; the high
/// parts are the `std` constants bit for bit).
const HALF_PI: (f64, f64) = (std::f64::consts::FRAC_PI_2, 6.123_233_995_736_766e-17);
const PI: (f64, f64) = (std::f64::consts::PI, 1.224_646_799_147_353_2e-16);
/// fdlibm's polynomial for `atan` on `|z| <= 7/16`: `atan z = z - z (s1 + s2)` with
/// `s1 = z² (a0 + w (a2 + ...))`, `s2 = w (a1 + w (a3 + ...))`, `w = z⁴` (`s_atan.c`).
const ATAN_COEFFS: [f64; 11] = [
    3.333_333_333_333_293e-1,
    -1.999_999_999_987_648_3e-1,
    1.428_571_427_250_346_6e-1,
    -1.111_111_040_546_235_6e-1,
    9.090_887_133_436_507e-2,
    -7.691_876_205_044_83e-2,
    6.661_073_137_387_531e-2,
    -5.833_570_133_790_573_5e-2,
    4.976_877_994_615_932_4e-2,
    -3.653_157_274_421_691_6e-2,
    1.628_582_011_536_578_2e-2,
];

/// `atan2(y, x)` from one division, with fdlibm's reduction and polynomial (Sun
/// Microsystems 1993, `e_atan2.c` / `s_atan.c`, as musl and the `libm` crate carry them)
/// written without its bit tests: the octant folded by `|y| <= |x|` (`α = atan(n / d)`,
/// `n = min(|x|, |y|)`, `d = max`), then
///
/// ```text
/// n < 7/16 d:    α = atan(n / d)                         (the polynomial)
/// n < 11/16 d:   α = atan(1/2) + atan((2n - d) / (2d + n))
/// otherwise:     α = atan(1)   + atan((n - d) / (n + d))
/// θ = α, π/2 - α (|y| > |x|), π - θ (x < 0), -θ (y < 0)
/// ```
///
/// each sub-interval's quotient formed as one division of the rotated vector (fdlibm
/// divides `y / x` first, then again in the reduction), the constants as high and low
/// parts. libm's `atan2` where `n` is zero or `d` is not finite or beyond a quarter of
/// the largest number (zeros, axes, infinities, NaN). Within 2 units in the last place
/// of libm's result (`atan2_fast_is_libm_within_two_ulps` below: millions of points in
/// every octant, at the sub-interval boundaries, from 1e-300 to 1e300).
///
/// Why it exists: glibc's `atan2` was 141 of the range-bearing EKF step's 875
/// instructions (the bearing of the predicted position) and as many of the UKF's (the
/// centre's bearing); this one is about 50, inlined (issue 17, task R; measured in
/// `docs/benchmarks.md`).
#[inline(always)]
pub(crate) fn atan2_fast<T: Real>(y: T, x: T) -> T {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (n, d) = if swap { (ax, ay) } else { (ay, ax) };
    let big = T::max_value().map_or(T::zero(), |m| m * c(0.25));
    // Also NaN.
    if !(n > T::zero() && d < big) {
        return y.atan2(x);
    }
    let (num, den, (hi, lo)) = if n < d * c(0.4375) {
        (n, d, (0.0, 0.0))
    } else if n < d * c(0.6875) {
        (n + n - d, d + d + n, ATAN_HALF)
    } else {
        (n - d, n + d, ATAN_ONE)
    };
    let z = num / den;
    let a = |i: usize| c::<T>(ATAN_COEFFS[i]);
    let z2 = z * z;
    let w = z2 * z2;
    let s1 = z2 * (a(0) + w * (a(2) + w * (a(4) + w * (a(6) + w * (a(8) + w * a(10))))));
    let s2 = w * (a(1) + w * (a(3) + w * (a(5) + w * (a(7) + w * a(9)))));
    // fdlibm's `atanhi - ((z (s1 + s2) - atanlo) - z)`; `z - z (s1 + s2)` for `hi = 0`.
    let alpha = c::<T>(hi) - ((z * (s1 + s2) - c(lo)) - z);
    let theta = if swap {
        c::<T>(HALF_PI.0) - (alpha - c(HALF_PI.1))
    } else {
        alpha
    };
    let theta = if x < T::zero() {
        c::<T>(PI.0) - (theta - c(PI.1))
    } else {
        theta
    };
    if y < T::zero() { -theta } else { theta }
}

#[cfg(test)]
mod small_tests {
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

#[cfg(test)]
mod asin_tests {
    use super::asin_small;

    /// `|x - reference|` in units of `eps · |reference|`.
    fn eps_of(x: f64, reference: f64) -> f64 {
        (x - reference).abs() / (f64::EPSILON * reference.abs().max(f64::MIN_POSITIVE))
    }

    /// The series two terms shorter (through `x¹¹`): about `1.7e-14` relative at 0.1.
    fn short_asin(x: f64) -> f64 {
        let s = x * x;
        let mut p = 63.0 / 2816.0;
        for k in [35.0 / 1152.0, 5.0 / 112.0, 3.0 / 40.0, 1.0 / 6.0] {
            p = k + s * p;
        }
        x + x * (s * p)
    }

    /// `asin_small` against libm's `asin` over its whole interval `[-0.1, 0.1]`: a
    /// million uniform points, a million with `|x|` log-uniform from 1e-300, and the ends;
    /// within one unit of `eps · |asin x|`. Beyond the interval it is libm's bit for bit.
    /// Negative control: the series two terms shorter is caught (78 `eps` at 0.1).
    #[test]
    fn asin_small_is_libm_asin_within_an_ulp() {
        let mut s = 0x5eed_u64;
        let mut u = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut worst, mut control): (f64, f64) = (0.0, 0.0);
        let mut xs: Vec<f64> = vec![0.1, -0.1, 0.1f64.next_down(), 0.0, -0.0, f64::MIN_POSITIVE];
        for _ in 0..1_000_000 {
            xs.push(0.2 * u() - 0.1);
            let sign = if u() < 0.5 { -1.0 } else { 1.0 };
            xs.push(sign * 0.1 * 10f64.powf(-299.0 * u()));
        }
        for &x in &xs {
            let a = asin_small(x);
            worst = worst.max(eps_of(a, x.asin()));
            control = control.max(eps_of(short_asin(x), x.asin()));
        }
        assert!(worst <= 1.0, "worst {worst} eps");
        assert!(control > 10.0, "negative control: {control} eps");
        for x in [0.1f64.next_up(), -0.2, 0.5, 1.0, -1.0] {
            assert_eq!(asin_small(x).to_bits(), x.asin().to_bits(), "{x}");
        }
        assert!(asin_small(f64::NAN).is_nan());
    }
}

#[cfg(test)]
mod atan2_fast_tests {
    use super::{ATAN_COEFFS, atan2_fast};

    /// `|a - b|` in units of the last place of `|b|`.
    fn ulps(a: f64, b: f64) -> f64 {
        let ulp = (b.abs().max(f64::MIN_POSITIVE)).next_up() - b.abs().max(f64::MIN_POSITIVE);
        (a - b).abs() / ulp
    }

    /// `atan2_fast` with the polynomial one coefficient short (the negative control).
    fn atan2_short(y: f64, x: f64) -> f64 {
        let (ax, ay) = (x.abs(), y.abs());
        let (n, d) = if ay > ax { (ax, ay) } else { (ay, ax) };
        assert!(n < 0.4375 * d && x > 0.0 && y > 0.0 && ay <= ax);
        let z = n / d;
        let a = ATAN_COEFFS;
        let z2 = z * z;
        let w = z2 * z2;
        let s1 = z2 * (a[0] + w * (a[2] + w * (a[4] + w * (a[6] + w * a[8]))));
        let s2 = w * (a[1] + w * (a[3] + w * (a[5] + w * (a[7] + w * a[9]))));
        z - z * (s1 + s2)
    }

    /// `atan2_fast` against libm's `atan2`: 2 million directions uniform on the circle at
    /// radii from 1e-300 to 1e300, 200 000 each side of every sub-interval boundary
    /// (`n/d` at 7/16, 11/16 and 1, the octant's edge) in every octant, and points near
    /// the axes; within 2 units in the last place. The special inputs (zeros, signed
    /// zeros, infinities, NaN, beyond a quarter of `f64::MAX`) are libm's bit for bit.
    /// Negative control: the polynomial without its last coefficient misses the bound
    /// near `n/d = 7/16` by orders of magnitude.
    #[test]
    fn atan2_fast_is_libm_within_two_ulps() {
        let mut s = 0x0a7a_2f57_u64;
        let mut u = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut worst: f64 = 0.0;
        let mut check = |y: f64, x: f64| {
            let e = ulps(atan2_fast(y, x), y.atan2(x));
            assert!(e <= 2.0, "atan2_fast({y:e}, {x:e}): {e} ulps");
            worst = worst.max(e);
        };
        for _ in 0..2_000_000 {
            let t = (2.0 * u() - 1.0) * std::f64::consts::PI;
            let r = 10f64.powf(600.0 * u() - 300.0);
            check(r * t.sin(), r * t.cos());
        }
        for b in [0.4375, 0.6875, 1.0] {
            for _ in 0..200_000 {
                let t = b * (1.0 + (2.0 * u() - 1.0) * 1e-6);
                let d = 10f64.powf(20.0 * u() - 10.0);
                for (sy, sx) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    check(sy * t * d, sx * d);
                    check(sy * d, sx * t * d);
                }
            }
        }
        for _ in 0..200_000 {
            let t = 10f64.powf(-300.0 * u());
            check(t, 1.0);
            check(-1.0, -t);
        }
        println!("atan2_fast: worst {worst} ulps");
        for (y, x) in [
            (0.0, 1.0),
            (-0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, -0.0),
            (0.0, 0.0),
            (f64::INFINITY, 1.0),
            (1.0, f64::NEG_INFINITY),
            (f64::NAN, 1.0),
            (1.0, f64::NAN),
            (f64::MAX, 1.0),
            (1.0, -f64::MAX / 3.0),
        ] {
            let (a, b) = (atan2_fast(y, x), y.atan2(x));
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "({y}, {x})"
            );
        }
        let mut control: f64 = 0.0;
        for i in 1..=1000 {
            let t = 0.4375 * (1.0 - f64::from(i) * 1e-5);
            control = control.max(ulps(atan2_short(t, 1.0), t.atan2(1.0)));
        }
        assert!(control > 100.0, "negative control: {control} ulps");
    }
}

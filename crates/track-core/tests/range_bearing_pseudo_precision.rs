//! Issue 17, task S: the EKF's f64 paths on a full range-bearing fix, each against a
//! double-double (about 106-bit) oracle of the same EKF update, per decade of the
//! conditioning `κ` of the pseudo-fix's noise `R' = J⁻¹ R J⁻ᵀ` (eigenvalues `σ_r²` and
//! `r² σ_θ²`, `κ >= 1` their ratio either way up). The paths, through
//! `NonlinearFilter::update` with `Linearisation::Extended`:
//!
//! - *structured*: the radar behind a wrapper without `position_fix` (session F's
//!   `extended_leading`, in measurement space);
//! - *uncut*: a wrapper whose `position_fix` is `RangeBearing::position_fix`'s formulas
//!   without the `PSEUDO_FIX_CONDITION` limit (the bearing by libm's `atan2`; the radar's
//!   `atan2_fast` is within 2 ulps of it), so the pseudo-fix is measured beyond `κ = 100`;
//! - *radar*: `RangeBearing` itself (the pseudo-fix where `κ <= 100`, beyond it the
//!   structured update bit for bit).
//!
//! Errors relative as `tests/range_bearing_pseudo.rs`'s `diff` (the posterior mean's and
//! covariance's largest entry error over the prior's largest entry or 1, NIS and term
//! over their own size or 1). Measured (`each_path_against_the_double_double_oracle`,
//! `--nocapture`; 20 000 random cases, seed `0x17_5e`; "all" the worst of the four,
//! "cov" the covariance alone; "diff" the uncut minus the structured update, the
//! measure the doc's figures were taken with):
//!
//! ```text
//! kappa     n | structured all       | uncut all            | cov worst          | diff
//!             | worst     median     | worst     median     | struct.   uncut    | worst
//! <=1e1  3070 | 5.4e-14   3.4e-16    | 3.5e-14   3.3e-16    | 3.1e-16   3.2e-16  | 6.7e-14
//! <=1e2  3040 | 1.3e-13   3.6e-16    | 2.8e-14   3.8e-16    | 1.9e-15   1.2e-15  | 1.3e-13
//! <=1e3  2861 | 3.1e-13   3.8e-16    | 1.1e-13   4.3e-16    | 6.1e-16   6.2e-15  | 2.0e-13
//! <=1e4  2691 | 6.2e-14   4.3e-16    | 7.7e-13   6.3e-16    | 2.0e-15   7.3e-14  | 7.7e-13
//! <=1e6  4407 | 2.1e-13   4.6e-16    | 5.1e-11   1.3e-15    | 3.7e-16   5.1e-12  | 5.1e-11
//! >1e6   3931 | 2.3e-13   4.8e-16    | 1.4e-9    8.1e-15    | 1.2e-15   3.1e-10  | 1.4e-9
//! ```
//!
//! (the radar's worst errors are the uncut ones inside the cut-off, its medians 3.4e-16
//! and 4.1e-16; beyond it its errors are the structured update's.) What it says:
//!
//! - the structured update's error does not grow with `κ` (worst 5e-14 to 3e-13, the
//!   covariance's at most 2e-15, medians 3e-16 to 5e-16);
//! - inside the cut-off the pseudo-fix is as accurate as the structured update or more
//!   (worst 3.5e-14 / 2.8e-14 against 5.4e-14 / 1.3e-13): the doc's differences there
//!   are the structured update's rounding as much as the pseudo-fix's;
//! - beyond it the pseudo-fix's covariance error grows about as `κ` from the first
//!   decade on (6e-15 against 6e-16 for `κ <= 1e3`, 3e-10 beyond 1e6), its worst error
//!   from `κ ~ 1e3` (the denser `#[ignore]` study, 200 000 cases in half decades: equal
//!   to the structured update's worst up to `κ = 1e3`, 3.9x at `10^3.5`, 10x at `1e4`,
//!   80x, 720x and 1.5e4x in the decades beyond; the covariance's 4x already in
//!   `(1e2, 10^2.5]`). So the cut-off's reason holds: at `κ = 100` it is where the
//!   covariance starts to lose digits, conservative by about a decade for the rest.
//!
//! On the posterior's own scale (printed too: the mean's error in posterior standard
//! deviations, the covariance's relative to `√(P_ii P_jj)`) both paths reach 1e-11 to
//! 4e-10 sd on the mean at every `κ` (the cases' innovations are up to thousands of
//! standard deviations: the problem's conditioning, the same for both), the uncut
//! pseudo-fix 1e-7 beyond `κ = 1e6`.
//!
//! The doc's figures (`RangeBearing::position_fix`, `docs/benchmarks.md`) were taken as
//! the uncut pseudo-fix's difference from the structured update on
//! `tests/range_bearing_pseudo.rs`'s cases, the decade `(10^k, 10^(k+1)]` labelled "up
//! to `10^k`"; `the_doc_s_figures_on_the_cases_of_range_bearing_pseudo` reproduces them
//! on those cases (1.1e-14, 2.8e-14, 9.2e-14, 8.3e-13 up to 10, 1e2, 1e3, 1e4; the doc's
//! 2e-14, 8e-14, 1e-12, 1e-11 are the next decades' 2.8e-14, 9.2e-14, 8.3e-13, 7.9e-12).
//!
//! The oracle: `h(m)`, `J`, `S = J P_pp Jᵀ + R`, `K = P Hᵀ S⁻¹`, the short-form
//! posterior `P - K Gᵀ` with `G = P Hᵀ` (checked against Joseph's form in double-double:
//! within 5e-29 of `P`), the NIS and `ln N(ν; 0, S)`, all in double-double from the f64
//! inputs (exact in it): the offset by an exact two-sum, `r` by a Newton step on the
//! square root, the bearing by libm's `atan2` corrected by one step `δ = u / v` (`(v,
//! u)` the offset rotated by the f64 angle through a double-double `sin` / `cos`, Taylor
//! series after reduction by `π/2`; `atan(u/v) - u/v` is below `1e-45`), the wrap at `±π`
//! with a double-double `π`, `ln` by a Newton step on libm's with a double-double `exp`.
//! Each is checked against identities to `1e-29` or better
//! (`the_oracle_s_arithmetic_is_double_double`, with libm's f64 values as the control
//! that misses them), so the oracle's error is the problem's conditioning times `2⁻¹⁰⁶`
//! where the f64 paths' is the same conditioning times `2⁻⁵³`: some `10¹⁶` below theirs.
//!
//! Negative controls (`wrong_pseudo_fixes_miss_the_oracle`): the uncut pseudo-fix with
//! `R' = R` and with `|det J| = 1` (the term without `ln r`) miss the same oracle by
//! 2e-9 and 4e-5 at least, the right one by 1.4e-14 at most on the same cases; the
//! growth test (`Study::cov_grows`) fails on the structured update's errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::cmp::Ordering;
use std::f64::consts::PI;
use std::ops::{Add, Div, Mul, Neg, Sub};

use common::range_bearing::{Case, case};
use nalgebra::{Matrix4, SMatrix, SVector, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    Fix, Gaussian, Linearisation, NonlinearFilter, Observation, PSEUDO_FIX_CONDITION, PositionFix,
    RangeBearing, Result, Update, wrap_angle,
};

// ---------------------------------------------------------------------------------------
// Double-double arithmetic (Dekker 1971; Hida, Li and Bailey's QD library's algorithms).
// ---------------------------------------------------------------------------------------

/// `(p, e)` with `p + e = a b` exactly (Dekker's product by a fused multiply-add).
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

/// `(s, t)` with `s + t = a + b` exactly (Knuth's two-sum).
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// `(s, t)` with `s + t = a + b` exactly, for `|a| >= |b|` (Dekker's fast two-sum).
fn quick_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

/// An unevaluated sum `hi + lo` with `|lo| <= ulp(hi) / 2`: about 106 bits.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Dd {
    hi: f64,
    lo: f64,
}

impl Dd {
    const ZERO: Dd = Dd { hi: 0.0, lo: 0.0 };
    const ONE: Dd = Dd { hi: 1.0, lo: 0.0 };
    /// π to 107 bits.
    const PI: Dd = Dd {
        hi: PI,
        lo: 1.2246467991473532e-16,
    };
    /// ln 2 to 107 bits.
    const LN_2: Dd = Dd {
        hi: std::f64::consts::LN_2,
        lo: 2.3190468138462996e-17,
    };

    fn from_pair((hi, lo): (f64, f64)) -> Dd {
        let (hi, lo) = quick_two_sum(hi, lo);
        Dd { hi, lo }
    }

    fn f64(self) -> f64 {
        self.hi + self.lo
    }

    fn scale(self, f: f64) -> Dd {
        let (p, e) = two_prod(self.hi, f);
        Dd::from_pair((p, e + self.lo * f))
    }

    fn abs(self) -> Dd {
        if self.hi < 0.0 { -self } else { self }
    }

    fn cmp(self, other: Dd) -> Ordering {
        let d = self - other;
        d.hi.partial_cmp(&0.0).unwrap()
    }

    fn sqr(self) -> Dd {
        self * self
    }

    /// `√x` by one Newton step from libm's (QD's `sqrt`).
    fn sqrt(self) -> Dd {
        let q = self.hi.sqrt();
        let qq = Dd::from(q);
        qq + Dd::from((self - qq.sqr()).hi * (0.5 / q))
    }

    /// `exp(x)`: `x = k ln 2 + t`, `|t| <= ln 2 / 2`, Taylor through `t²⁸` (the first
    /// omitted term below `1e-40`), times `2^k`.
    fn exp(self) -> Dd {
        let k = (self.hi / Dd::LN_2.hi).round();
        let t = self - Dd::LN_2.scale(k);
        let (mut sum, mut term) = (Dd::ONE, Dd::ONE);
        for n in 1..=28 {
            term = term * t / Dd::from(n as f64);
            sum = sum + term;
        }
        sum.scale(2f64.powi(k as i32))
    }

    /// `ln x` by one Newton step `y + x e^{-y} - 1` from libm's (quadratic: `1e-32`).
    fn ln(self) -> Dd {
        let y = Dd::from(self.hi.ln());
        y + self * (-y).exp() - Dd::ONE
    }

    /// `(sin x, cos x)` for `|x| <= 4`: `x = k π/2 + t`, `|t| <= π/4`, Taylor through
    /// `t³³` (the first omitted term below `1e-38`), rotated by `k` quadrants.
    fn sin_cos(self) -> (Dd, Dd) {
        let half_pi = Dd::PI.scale(0.5);
        let k = (self.hi / half_pi.hi).round();
        let t = self - half_pi.scale(k);
        let t2 = t.sqr();
        let (mut s, mut term) = (t, t);
        for n in 1..=16 {
            term = -(term * t2) / Dd::from((2 * n * (2 * n + 1)) as f64);
            s = s + term;
        }
        let (mut c, mut term) = (Dd::ONE, Dd::ONE);
        for n in 1..=16 {
            term = -(term * t2) / Dd::from(((2 * n - 1) * (2 * n)) as f64);
            c = c + term;
        }
        match (k as i64).rem_euclid(4) {
            0 => (s, c),
            1 => (c, -s),
            2 => (-s, -c),
            _ => (-c, s),
        }
    }

    /// `atan2(y, x)` in `(-π, π]`: libm's angle `θ₀` of the leading parts, then
    /// `θ₀ + u / v` with `(v, u)` the vector rotated by `-θ₀` (`atan(u/v) = u/v` to
    /// `(u/v)³ / 3`, below `1e-45` for `|u/v| ~ 1e-16`).
    fn atan2(y: Dd, x: Dd) -> Dd {
        let t0 = y.hi.atan2(x.hi);
        let (s, c) = Dd::from(t0).sin_cos();
        let u = y * c - x * s;
        let v = x * c + y * s;
        Dd::from(t0) + u / v
    }

    /// `x` wrapped into `(-π, π]` (one turn at most).
    fn wrap(self) -> Dd {
        let two_pi = Dd::PI.scale(2.0);
        if self.cmp(Dd::PI) == Ordering::Greater {
            self - two_pi
        } else if self.cmp(-Dd::PI) != Ordering::Greater {
            self + two_pi
        } else {
            self
        }
    }
}

impl From<f64> for Dd {
    fn from(x: f64) -> Dd {
        Dd { hi: x, lo: 0.0 }
    }
}

impl Neg for Dd {
    type Output = Dd;
    fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
}

impl Add for Dd {
    type Output = Dd;
    /// QD's IEEE-style sum (accurate relative to the result, whatever the cancellation).
    fn add(self, b: Dd) -> Dd {
        let (s1, s2) = two_sum(self.hi, b.hi);
        let (t1, t2) = two_sum(self.lo, b.lo);
        let (s1, s2) = quick_two_sum(s1, s2 + t1);
        Dd::from_pair((s1, s2 + t2))
    }
}

impl Sub for Dd {
    type Output = Dd;
    fn sub(self, b: Dd) -> Dd {
        self + (-b)
    }
}

impl Mul for Dd {
    type Output = Dd;
    fn mul(self, b: Dd) -> Dd {
        let (p, e) = two_prod(self.hi, b.hi);
        Dd::from_pair((p, e + (self.hi * b.lo + self.lo * b.hi)))
    }
}

impl Div for Dd {
    type Output = Dd;
    /// Three quotient digits (QD's accurate division).
    fn div(self, b: Dd) -> Dd {
        let q1 = self.hi / b.hi;
        let r = self - b.scale(q1);
        let q2 = r.hi / b.hi;
        let r = r - b.scale(q2);
        let q3 = r.hi / b.hi;
        Dd::from_pair(quick_two_sum(q1, q2)) + Dd::from(q3)
    }
}

// ---------------------------------------------------------------------------------------
// The oracle EKF update.
// ---------------------------------------------------------------------------------------

/// The EKF update in double-double.
struct Oracle {
    mean: [Dd; 4],
    cov: [[Dd; 4]; 4],
    nis: Dd,
    log_likelihood: Dd,
    /// The largest entry of `|P_short - P_joseph|` over `P`'s largest (both forms in
    /// double-double: a check of the oracle's own rounding).
    joseph_gap: f64,
}

/// The EKF update of `N(m, P)` by the full fix `y` of the radar at `at` with noise
/// `diag(vr, vt)`, in double-double from the f64 inputs.
fn oracle(
    m: &Vector4<f64>,
    p: &Matrix4<f64>,
    at: [f64; 2],
    vr: f64,
    vt: f64,
    y: &Vector2<f64>,
) -> Oracle {
    let dx = Dd::from_pair(two_sum(m[0], -at[0]));
    let dy = Dd::from_pair(two_sum(m[1], -at[1]));
    let r2 = dx.sqr() + dy.sqr();
    let r = r2.sqrt();
    let theta = Dd::atan2(dy, dx);
    let nu = [Dd::from(y[0]) - r, (Dd::from(y[1]) - theta).wrap()];
    let j = [[dx / r, dy / r], [-dy / r2, dx / r2]];
    let pd: [[Dd; 4]; 4] = std::array::from_fn(|a| std::array::from_fn(|b| Dd::from(p[(a, b)])));
    // G = P Hᵀ = P[:, ..2] Jᵀ.
    let g: [[Dd; 2]; 4] =
        std::array::from_fn(|a| std::array::from_fn(|b| pd[a][0] * j[b][0] + pd[a][1] * j[b][1]));
    let rm = [[Dd::from(vr), Dd::ZERO], [Dd::ZERO, Dd::from(vt)]];
    let mut s: [[Dd; 2]; 2] = std::array::from_fn(|a| {
        std::array::from_fn(|b| j[a][0] * g[0][b] + j[a][1] * g[1][b] + rm[a][b])
    });
    let off = (s[0][1] + s[1][0]).scale(0.5);
    s[0][1] = off;
    s[1][0] = off;
    let det = s[0][0] * s[1][1] - off.sqr();
    let inv = [[s[1][1] / det, -off / det], [-off / det, s[0][0] / det]];
    let k: [[Dd; 2]; 4] =
        std::array::from_fn(|a| std::array::from_fn(|b| g[a][0] * inv[0][b] + g[a][1] * inv[1][b]));
    let mean = std::array::from_fn(|a| Dd::from(m[a]) + k[a][0] * nu[0] + k[a][1] * nu[1]);
    // Short form P - K Gᵀ (= P - K S Kᵀ).
    let cov: [[Dd; 4]; 4] = std::array::from_fn(|a| {
        std::array::from_fn(|b| pd[a][b] - (k[a][0] * g[b][0] + k[a][1] * g[b][1]))
    });
    // Joseph's form (I - K H) P (I - K H)ᵀ + K R Kᵀ, H = [J 0].
    let l: [[Dd; 4]; 4] = std::array::from_fn(|a| {
        std::array::from_fn(|b| {
            let kh = if b < 2 {
                k[a][0] * j[0][b] + k[a][1] * j[1][b]
            } else {
                Dd::ZERO
            };
            Dd::from(if a == b { 1.0 } else { 0.0 }) - kh
        })
    });
    let lp: [[Dd; 4]; 4] = std::array::from_fn(|a| {
        std::array::from_fn(|b| (0..4).fold(Dd::ZERO, |acc, i| acc + l[a][i] * pd[i][b]))
    });
    let mut joseph_gap: f64 = 0.0;
    for a in 0..4 {
        for b in 0..4 {
            let lpl = (0..4).fold(Dd::ZERO, |acc, i| acc + lp[a][i] * l[b][i]);
            let krk = k[a][0] * Dd::from(vr) * k[b][0] + k[a][1] * Dd::from(vt) * k[b][1];
            joseph_gap = joseph_gap.max((lpl + krk - cov[a][b]).abs().hi);
        }
    }
    let nis = nu[0] * (inv[0][0] * nu[0] + inv[0][1] * nu[1])
        + nu[1] * (inv[1][0] * nu[0] + inv[1][1] * nu[1]);
    let ln_2pi = Dd::PI.scale(2.0).ln();
    let log_likelihood = -(ln_2pi.scale(2.0) + det.ln() + nis).scale(0.5);
    Oracle {
        mean,
        cov,
        nis,
        log_likelihood,
        joseph_gap: joseph_gap / p.amax(),
    }
}

// ---------------------------------------------------------------------------------------
// The f64 paths.
// ---------------------------------------------------------------------------------------

// The radar with its structure but without `position_fix`: the structured EKF update
// (`tests/common/range_bearing.rs`).
use common::range_bearing::Leading as Structured;

/// What the uncut pseudo-fix gets wrong on purpose (the negative controls).
#[derive(Clone, Copy, PartialEq)]
enum Flaw {
    None,
    /// `R' = R` (neither rotated nor scaled).
    Unrotated,
    /// `|det J| = 1` (the term without `ln r`).
    NoLnR,
}

/// The radar with `RangeBearing::position_fix`'s formulas but no `PSEUDO_FIX_CONDITION`
/// limit (the bearing by libm's `atan2` through `measure_with_jacobian`).
struct Uncut {
    radar: RangeBearing<f64>,
    flaw: Flaw,
}

impl Observation<f64, 4, 2> for Uncut {
    fn measure(&self, x: &SVector<f64, 4>) -> Result<SVector<f64, 2>> {
        self.radar.measure(x)
    }
    fn jacobian(&self, x: &SVector<f64, 4>) -> Result<SMatrix<f64, 2, 4>> {
        self.radar.jacobian(x)
    }
    fn measure_with_jacobian(
        &self,
        x: &SVector<f64, 4>,
    ) -> Result<(SVector<f64, 2>, SMatrix<f64, 2, 4>)> {
        self.radar.measure_with_jacobian(x)
    }
    fn leading_states(&self) -> usize {
        2
    }
    fn position_fix(
        &self,
        x: &SVector<f64, 4>,
        y: &SVector<f64, 2>,
    ) -> Result<Option<PositionFix<f64, 2>>> {
        let (y_hat, h) = Observation::<f64, 4, 2>::measure_with_jacobian(&self.radar, x)?;
        let at = self.radar.position();
        let (dx, dy) = (x[0] - at[0], x[1] - at[1]);
        let r2 = dx * dx + dy * dy;
        let r = y_hat[0];
        let (inv_r2, inv_r) = {
            let i2 = 1.0 / r2;
            (i2, r * i2)
        };
        let nc = Observation::<f64, 4, 2>::noise_cov(&self.radar);
        let (vr, vt) = (nc[(0, 0)], nc[(1, 1)]);
        let innovation = Vector2::new(y[0] - r, wrap_angle(y[1] - y_hat[1]));
        let (u1, u2) = (h[(0, 0)], h[(0, 1)]);
        let position_innovation = Vector2::new(
            u1 * innovation[0] - dy * innovation[1],
            u2 * innovation[0] + dx * innovation[1],
        );
        let a = vr * inv_r2;
        let (xx, yy, xy) = (dx * dx, dy * dy, dx * dy);
        let off = (a - vt) * xy;
        let mut position_noise_cov =
            SMatrix::<f64, 2, 2>::new(a * xx + vt * yy, off, off, a * yy + vt * xx);
        let mut abs_det_jacobian = inv_r;
        match self.flaw {
            Flaw::None => {}
            Flaw::Unrotated => position_noise_cov = *nc,
            Flaw::NoLnR => abs_det_jacobian = 1.0,
        }
        Ok(Some(PositionFix {
            innovation,
            jacobian: h.fixed_columns::<2>(0).into_owned(),
            position_innovation,
            position_noise_cov,
            abs_det_jacobian,
        }))
    }
    fn noise_cov(&self) -> &SMatrix<f64, 2, 2> {
        Observation::<f64, 4, 2>::noise_cov(&self.radar)
    }
    fn angular(&self) -> [bool; 2] {
        [false, true]
    }
}

// ---------------------------------------------------------------------------------------
// Cases (as `tests/range_bearing_pseudo.rs`).
// ---------------------------------------------------------------------------------------

impl Case {
    fn noise(&self) -> (f64, f64) {
        let nc = Observation::<f64, 4, 2>::noise_cov(&self.radar);
        (nc[(0, 0)], nc[(1, 1)])
    }

    /// `log10 κ`, `κ >= 1` the ratio of `σ_r²` and `r² σ_θ²` at the prior mean (as the
    /// radar's cut-off forms it).
    fn log_kappa(&self) -> f64 {
        let at = self.radar.position();
        let (dx, dy) = (self.prior.mean[0] - at[0], self.prior.mean[1] - at[1]);
        let (vr, vt) = self.noise();
        (vr / (vt * (dx * dx + dy * dy))).log10().abs()
    }

    fn oracle(&self) -> Oracle {
        let (vr, vt) = self.noise();
        oracle(
            &self.prior.mean,
            &self.prior.cov,
            self.radar.position(),
            vr,
            vt,
            &self.y,
        )
    }

    fn update<O: Observation<f64, 4, 2>>(&self, obs: &O) -> Update<f64, 4, 2> {
        NonlinearFilter::new(&self.model, obs, Linearisation::Extended)
            .unwrap()
            .update(&self.prior, &Fix::full(self.y))
            .unwrap()
    }
}

/// The quantities measured per case: the four of `tests/range_bearing_pseudo.rs`'s
/// `diff` (mean, covariance, NIS, term), their worst, and two on the posterior's own
/// scale (the mean's error in posterior standard deviations, the covariance's relative
/// to `√(P_ii P_jj)` of the oracle's posterior).
const Q: usize = 7;
const WORST: usize = 4;
const MEAN_SD: usize = 5;
const COV_CORR: usize = 6;

/// The errors of an f64 update against the oracle (the differences formed in
/// double-double, so the oracle is not rounded first): `[mean, cov, nis, term, worst of
/// the four, mean in sd, cov relative]`, the first four relative as
/// `tests/range_bearing_pseudo.rs`'s `diff` (the mean's and covariance's largest error
/// over the prior's largest entry or 1, NIS and term over their own size or 1).
fn errors(u: &Update<f64, 4, 2>, o: &Oracle, prior: &Gaussian<f64, 4>) -> [f64; Q] {
    let d = |a: f64, b: Dd| (Dd::from(a) - b).abs().hi;
    let (mut mean, mut cov, mut mean_sd, mut cov_corr): (f64, f64, f64, f64) = (0.0, 0.0, 0.0, 0.0);
    for a in 0..4 {
        let e = d(u.posterior.mean[a], o.mean[a]);
        mean = mean.max(e);
        mean_sd = mean_sd.max(e / o.cov[a][a].hi.sqrt());
        for b in 0..4 {
            let e = d(u.posterior.cov[(a, b)], o.cov[a][b]);
            cov = cov.max(e);
            cov_corr = cov_corr.max(e / (o.cov[a][a].hi * o.cov[b][b].hi).sqrt());
        }
    }
    let nan_inf = |x: f64| if x.is_nan() { f64::INFINITY } else { x };
    let four = [
        nan_inf(mean / prior.mean.amax().max(1.0)),
        nan_inf(cov / prior.cov.amax().max(1.0)),
        nan_inf(d(u.nis, o.nis) / o.nis.hi.abs().max(1.0)),
        nan_inf(d(u.log_likelihood, o.log_likelihood) / o.log_likelihood.hi.abs().max(1.0)),
    ];
    [
        four[0],
        four[1],
        four[2],
        four[3],
        four.into_iter().fold(0.0, f64::max),
        nan_inf(mean_sd),
        nan_inf(cov_corr),
    ]
}

/// `tests/range_bearing_pseudo.rs`'s `diff` between two f64 updates (the measure behind
/// the doc's figures: the difference of two f64 paths, the error of neither).
fn difference(a: &Update<f64, 4, 2>, b: &Update<f64, 4, 2>, prior: &Gaussian<f64, 4>) -> f64 {
    let rel = |x: f64, y: f64, scale: f64| {
        let d = (x - y).abs() / scale.max(1.0);
        if d.is_nan() { f64::INFINITY } else { d }
    };
    [
        rel(
            (a.posterior.mean - b.posterior.mean).amax(),
            0.0,
            prior.mean.amax(),
        ),
        rel(
            (a.posterior.cov - b.posterior.cov).amax(),
            0.0,
            prior.cov.amax(),
        ),
        rel(a.nis, b.nis, b.nis.abs()),
        rel(a.log_likelihood, b.log_likelihood, b.log_likelihood.abs()),
    ]
    .into_iter()
    .fold(0.0, f64::max)
}

/// The upper bounds of the bins of `log10 κ` (the last open): `κ <= 10, 1e2, 1e3, 1e4,
/// 1e6` and beyond.
const BINS: [f64; 6] = [1.0, 2.0, 3.0, 4.0, 6.0, f64::INFINITY];
const PATHS: [&str; 3] = ["structured", "uncut", "radar"];
const STRUCTURED: usize = 0;
const UNCUT: usize = 1;
const RADAR: usize = 2;

fn bin_name(bins: &[f64], b: usize) -> String {
    if bins[b].is_finite() {
        format!("<=1e{}", bins[b])
    } else {
        format!(">1e{}", bins[b - 1])
    }
}

/// Every case's errors per bin: `errors[bin][path][quantity]`, and the uncut pseudo-fix's
/// and the radar's `difference` from the structured update per bin.
struct Study {
    errors: Vec<[[Vec<f64>; Q]; 3]>,
    differences: Vec<[Vec<f64>; 2]>,
    /// The oracle's short against its Joseph form (worst, relative to `P`).
    joseph_gap: f64,
    bins: Vec<f64>,
}

impl Study {
    /// `n` cases from `seed`, binned by `log10 κ <= bins[b]`.
    fn run(n: usize, seed: u64, bins: &[f64]) -> Study {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut study = Study {
            errors: (0..bins.len())
                .map(|_| std::array::from_fn(|_| std::array::from_fn(|_| Vec::new())))
                .collect(),
            differences: vec![[Vec::new(), Vec::new()]; bins.len()],
            joseph_gap: 0.0,
            bins: bins.to_vec(),
        };
        for i in 0..n {
            let c = case(&mut rng, i % 4 == 0);
            let o = c.oracle();
            study.joseph_gap = study.joseph_gap.max(o.joseph_gap);
            let lk = c.log_kappa();
            let b = bins.iter().position(|&b| lk <= b).unwrap();
            let paths = [
                c.update(&Structured(c.radar)),
                c.update(&Uncut {
                    radar: c.radar,
                    flaw: Flaw::None,
                }),
                c.update(&c.radar),
            ];
            for (p, u) in paths.iter().enumerate() {
                for (q, e) in errors(u, &o, &c.prior).into_iter().enumerate() {
                    study.errors[b][p][q].push(e);
                }
            }
            study.differences[b][0].push(difference(&paths[UNCUT], &paths[STRUCTURED], &c.prior));
            study.differences[b][1].push(difference(&paths[RADAR], &paths[STRUCTURED], &c.prior));
        }
        for paths in &mut study.errors {
            for quantities in paths.iter_mut() {
                for v in quantities.iter_mut() {
                    v.sort_by(f64::total_cmp);
                }
            }
        }
        for v in study.differences.iter_mut().flatten() {
            v.sort_by(f64::total_cmp);
        }
        study
    }

    fn worst(&self, b: usize, p: usize, q: usize) -> f64 {
        self.errors[b][p][q].last().copied().unwrap_or(f64::NAN)
    }

    fn median(&self, b: usize, p: usize, q: usize) -> f64 {
        let v = &self.errors[b][p][q];
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    }

    fn print(&self) {
        println!(
            "kappa      n path       | worst  median | worst mean / cov / nis / term \
             | median mean / cov / nis / term | posterior scale: mean in sd, cov \
             (worst / median)"
        );
        for b in 0..self.bins.len() {
            for (p, name) in PATHS.iter().enumerate() {
                println!(
                    "{:<5} {:>6} {:<10} | {:.1e} {:.1e} | {:.1e} / {:.1e} / {:.1e} / {:.1e} \
                     | {:.1e} / {:.1e} / {:.1e} / {:.1e} | {:.1e} / {:.1e}, {:.1e} / {:.1e}",
                    bin_name(&self.bins, b),
                    self.errors[b][p][WORST].len(),
                    name,
                    self.worst(b, p, WORST),
                    self.median(b, p, WORST),
                    self.worst(b, p, 0),
                    self.worst(b, p, 1),
                    self.worst(b, p, 2),
                    self.worst(b, p, 3),
                    self.median(b, p, 0),
                    self.median(b, p, 1),
                    self.median(b, p, 2),
                    self.median(b, p, 3),
                    self.worst(b, p, MEAN_SD),
                    self.median(b, p, MEAN_SD),
                    self.worst(b, p, COV_CORR),
                    self.median(b, p, COV_CORR),
                );
            }
            for (k, name) in ["uncut", "radar"].iter().enumerate() {
                let d = &self.differences[b][k];
                println!(
                    "{:<5} {:>6} {name} - structured (the doc's measure): worst {:.1e}, median {:.1e}",
                    bin_name(&self.bins, b),
                    d.len(),
                    d.last().copied().unwrap_or(f64::NAN),
                    d.get(d.len() / 2).copied().unwrap_or(f64::NAN)
                );
            }
        }
        println!(
            "oracle: short against Joseph's form {:.1e} of P",
            self.joseph_gap
        );
    }
}

// ---------------------------------------------------------------------------------------
// Tests.
// ---------------------------------------------------------------------------------------

/// The oracle's arithmetic: the elementary functions against identities in double-double
/// (`sin² + cos² = 1`, `r sin θ = dy` and `r cos θ = dx` from `atan2`, `exp(ln x) = x`,
/// `(√x)² = x`) to about `1e-30`, and against libm to an ulp. Negative control: the
/// f64 values (libm's) miss the same identities by `1e-17` and more, so the checks can
/// tell 53 bits from 106.
#[test]
fn the_oracle_s_arithmetic_is_double_double() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x17_5d);
    let (mut worst_trig, mut worst_f64_trig): (f64, f64) = (0.0, 0.0);
    for _ in 0..2000 {
        let dx = Dd::from_pair(two_sum(
            rng.random_range(-5000.0..5000.0),
            rng.random_range(-1e3..1e3),
        ));
        let dy = Dd::from_pair(two_sum(
            rng.random_range(-5000.0..5000.0),
            rng.random_range(-1e3..1e3),
        ));
        let r = (dx.sqr() + dy.sqr()).sqrt();
        assert!(((r.sqr() - dx.sqr() - dy.sqr()).abs() / r.sqr()).hi <= 1e-30);
        let t = Dd::atan2(dy, dx);
        assert!(t.cmp(Dd::PI) != Ordering::Greater && t.cmp(-Dd::PI) == Ordering::Greater);
        assert!((t.hi - dy.f64().atan2(dx.f64())).abs() <= 2.0 * f64::EPSILON * PI);
        let (s, c) = t.sin_cos();
        assert!((s.sqr() + c.sqr() - Dd::ONE).abs().hi <= 1e-30);
        // atan2's angle reproduces the vector: the error of θ times r.
        let e = ((r * s - dy).abs().hi).max((r * c - dx).abs().hi) / r.hi;
        worst_trig = worst_trig.max(e);
        // The same with libm's angle (53 bits): orders of magnitude worse.
        let t64 = Dd::from(dy.f64().atan2(dx.f64()));
        let (s64, c64) = t64.sin_cos();
        let e64 = ((r * s64 - dy).abs().hi).max((r * c64 - dx).abs().hi) / r.hi;
        worst_f64_trig = worst_f64_trig.max(e64);
        let x = Dd::from_pair(two_sum(10f64.powf(rng.random_range(-12.0..12.0)), 0.0))
            .scale(1.0 + rng.random_range(0.0..1e-15));
        let l = x.ln();
        assert!(((l.exp() - x) / x).abs().hi <= 1e-29, "{x:?}");
        assert!((l.hi - x.hi.ln()).abs() <= f64::EPSILON * x.hi.ln().abs().max(1.0));
        let l64 = Dd::from(x.hi.ln());
        let miss = ((l64.exp() - x) / x).abs().hi;
        assert!(miss > 1e-29 || l64 == l, "{miss:e}");
    }
    println!("atan2's angle: worst {worst_trig:e}; libm's in its place {worst_f64_trig:e}");
    assert!(worst_trig <= 1e-30, "{worst_trig:e}");
    assert!(worst_f64_trig > 1e-18, "{worst_f64_trig:e}");
    // Constants: ln(2π), exp(1), the wrap at ±π.
    let ln_2pi = Dd::PI.scale(2.0).ln();
    assert!((ln_2pi.exp() - Dd::PI.scale(2.0)).abs().hi <= 1e-30);
    // ln(2π) and e to 107 bits (mpmath at 200 bits).
    let ln_2pi_ref = Dd::from_pair((1.8378770664093456, -7.756588316134483e-17));
    assert!((ln_2pi - ln_2pi_ref).abs().hi <= 1e-31, "{ln_2pi:?}");
    let e = Dd::ONE.exp();
    let e_ref = Dd::from_pair((std::f64::consts::E, 1.4456468917292502e-16));
    assert!((e - e_ref).abs().hi <= 1e-31, "{e:?}");
    assert!((e.ln() - Dd::ONE).abs().hi <= 1e-31);
    assert_eq!(Dd::PI.wrap(), Dd::PI);
    assert_eq!((-Dd::PI).wrap(), Dd::PI);
}

/// The structured update's worst error (the four quantities) in any bin: it does not
/// grow with `κ` (measured 5e-14 to 3e-13 in every bin, 20 000 cases; 2.6e-13 over
/// 200 000).
const STRUCTURED_BOUND: f64 = 1e-12;
/// The structured update's worst covariance error in any bin (measured at most 2.0e-15
/// over 20 000 cases, 4.0e-15 over 200 000).
const STRUCTURED_COV_BOUND: f64 = 1e-14;
/// The pseudo-fix's worst error inside the cut-off relative to the structured update's
/// worst in the same bin, for the four quantities together and the covariance alone
/// (measured 0.65 and 0.22 together, 1.0 and 0.63 the covariance, 20 000 cases; 1.0,
/// 0.69 and 1.06, 0.75 over 200 000): the pseudo-fix is as accurate as the structured
/// update there.
const INSIDE_RATIO: f64 = 2.0;
/// The least ratio of the uncut pseudo-fix's worst covariance error to the structured
/// update's in the bins beyond the cut-off (measured 10, 36, 1.4e4, 2.6e5 for `κ` up to
/// 1e3, 1e4, 1e6 and beyond; 4.0 for `κ` in `(1e2, 10^2.5]` over 200 000 cases).
const BEYOND_COV_RATIO: f64 = 3.0;
/// The least ratio of the uncut pseudo-fix's worst error (the four together) to the
/// structured update's beyond `κ = 1e4` (measured 243 and 6000 for `κ` up to 1e6 and
/// beyond; 82, 720 and 1.5e4 over 200 000 in decades from 1e4).
const BEYOND_RATIO: f64 = 10.0;

/// `PSEUDO_FIX_CONDITION`'s doc: the radar's update within this of the structured one
/// (relative, `tests/range_bearing_pseudo.rs`'s `diff`) where it takes the pseudo-fix
/// (measured 1.3e-13 over this file's 20 000 cases, 1.2e-13 over 200 000, 3.2e-14 over
/// `tests/range_bearing_pseudo.rs`'s 20 000).
const RADAR_DIFFERENCE: f64 = 2e-13;

impl Study {
    /// The lower bound of bin `b`'s `log10 κ`.
    fn lower(&self, b: usize) -> f64 {
        if b == 0 { 0.0 } else { self.bins[b - 1] }
    }

    /// Whether `path`'s worst covariance error increases from bin to bin beyond the
    /// cut-off (from the last bin inside it on).
    fn cov_grows(&self, path: usize) -> bool {
        let first = self
            .bins
            .iter()
            .position(|&b| b >= PSEUDO_FIX_CONDITION.log10())
            .unwrap();
        (first + 1..self.bins.len()).all(|b| self.worst(b, path, 1) > self.worst(b - 1, path, 1))
    }

    /// The claims (see `each_path_against_the_double_double_oracle`).
    fn check(&self) {
        assert!(self.joseph_gap <= 1e-24, "{:e}", self.joseph_gap);
        let cut = PSEUDO_FIX_CONDITION.log10();
        for b in 0..self.bins.len() {
            let name = bin_name(&self.bins, b);
            assert!(self.errors[b][0][0].len() > 1000, "{name}: too few cases");
            let (s_all, s_cov) = (
                self.worst(b, STRUCTURED, WORST),
                self.worst(b, STRUCTURED, 1),
            );
            assert!(s_all <= STRUCTURED_BOUND, "{name}: structured {s_all:e}");
            assert!(
                s_cov <= STRUCTURED_COV_BOUND,
                "{name}: structured cov {s_cov:e}"
            );
            if self.bins[b] <= cut {
                let (r_all, r_cov) = (self.worst(b, RADAR, WORST), self.worst(b, RADAR, 1));
                assert!(
                    r_all <= INSIDE_RATIO * s_all,
                    "{name}: {r_all:e} / {s_all:e}"
                );
                assert!(
                    r_cov <= INSIDE_RATIO * s_cov,
                    "{name}: cov {r_cov:e} / {s_cov:e}"
                );
                let d = self.differences[b][1].last().copied().unwrap_or(0.0);
                assert!(d <= RADAR_DIFFERENCE, "{name}: radar - structured {d:e}");
            } else {
                // Beyond the cut-off the radar takes the structured update bit for bit.
                assert_eq!(self.errors[b][RADAR], self.errors[b][STRUCTURED], "{name}");
                let u_cov = self.worst(b, UNCUT, 1);
                assert!(
                    u_cov >= BEYOND_COV_RATIO * s_cov,
                    "{name}: cov {u_cov:e} / {s_cov:e}"
                );
                if self.lower(b) >= 4.0 {
                    let u_all = self.worst(b, UNCUT, WORST);
                    assert!(
                        u_all >= BEYOND_RATIO * s_all,
                        "{name}: {u_all:e} / {s_all:e}"
                    );
                }
            }
        }
        assert!(self.cov_grows(UNCUT));
    }
}

/// The study: every path's error against the oracle per decade of `κ`, printed with
/// `--nocapture` (the table at the top of this file). Asserted, on 20 000 cases:
///
/// - the oracle's short and Joseph forms agree to `1e-24` of `P` (its own rounding is
///   far below every error measured);
/// - the structured update's worst error is below [`STRUCTURED_BOUND`] and its
///   covariance's below [`STRUCTURED_COV_BOUND`] in every bin: it does not grow with `κ`;
/// - inside the cut-off the radar's pseudo-fix is within [`INSIDE_RATIO`] of the
///   structured update's worst error, together and on the covariance (it is as accurate);
/// - beyond it the uncut pseudo-fix's covariance error grows from bin to bin and exceeds
///   the structured update's by [`BEYOND_COV_RATIO`] in every bin, its worst error by
///   [`BEYOND_RATIO`] from `κ = 1e4` on (the reason for the cut-off). The radar's errors
///   there are the structured update's.
///
/// Negative control of the growth: the same `cov_grows` test on the structured update's
/// errors fails (they do not grow).
#[test]
fn each_path_against_the_double_double_oracle() {
    let study = Study::run(20_000, 0x17_5e, &BINS);
    study.print();
    study.check();
    assert!(!study.cov_grows(STRUCTURED));
}

/// The same study, denser (200 000 cases, another seed) and in half decades of `κ`
/// around the cut-off: where the uncut pseudo-fix's error crosses the structured
/// update's.
#[test]
#[ignore = "dense study, a few seconds optimised"]
fn each_path_against_the_double_double_oracle_dense() {
    let study = Study::run(
        200_000,
        0x17_5f,
        &[1.0, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, f64::INFINITY],
    );
    study.print();
    study.check();
    assert!(!study.cov_grows(STRUCTURED));
}

/// Negative controls: the uncut pseudo-fix with `R' = R` and with `|det J| = 1` (no
/// `ln r` in the term), on the cases inside the cut-off, miss the oracle on every case
/// by far more than the structured update's worst error ([`STRUCTURED_BOUND`]); without
/// `ln r` on every case whose `|ln r|` exceeds 0.1 (the near cases sit at `r = 1`, where
/// the term cannot tell). The right pseudo-fix on the same cases stays within it.
#[test]
fn wrong_pseudo_fixes_miss_the_oracle() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x17_60);
    let (mut right, mut unrotated, mut no_ln_r): (f64, f64, f64) =
        (0.0, f64::INFINITY, f64::INFINITY);
    let (mut inside, mut far) = (0, 0);
    for i in 0..4000 {
        let c = case(&mut rng, i % 4 == 0);
        if c.log_kappa() > PSEUDO_FIX_CONDITION.log10() {
            continue;
        }
        inside += 1;
        let o = c.oracle();
        let err = |flaw| {
            errors(
                &c.update(&Uncut {
                    radar: c.radar,
                    flaw,
                }),
                &o,
                &c.prior,
            )[WORST]
        };
        right = right.max(err(Flaw::None));
        unrotated = unrotated.min(err(Flaw::Unrotated));
        let at = c.radar.position();
        let r = (c.prior.mean[0] - at[0]).hypot(c.prior.mean[1] - at[1]);
        if r.ln().abs() > 0.1 {
            no_ln_r = no_ln_r.min(err(Flaw::NoLnR));
            far += 1;
        }
    }
    println!(
        "against the oracle ({inside} cases inside, {far} away from r = 1): the uncut \
         pseudo-fix worst {right:e}; R' = R least {unrotated:e}; without ln r least {no_ln_r:e}"
    );
    assert!(inside > 1000 && far > 500, "{inside} / {far}");
    assert!(right <= STRUCTURED_BOUND, "{right:e}");
    assert!(unrotated > 1e3 * STRUCTURED_BOUND, "{unrotated:e}");
    assert!(no_ln_r > 1e3 * STRUCTURED_BOUND, "{no_ln_r:e}");
}

/// The figures of `RangeBearing::position_fix`'s doc and of `docs/benchmarks.md` ("Issue
/// 17, task R"), on `tests/range_bearing_pseudo.rs`'s 20 000 cases (its seed and
/// generator): the worst difference of the uncut pseudo-fix from the structured update
/// per decade of `κ` (1.1e-14, 2.8e-14, 9.2e-14, 8.3e-13 for `κ` up to 10, 1e2, 1e3,
/// 1e4; 7.9e-12 and 5.7e-11 in the next two decades), each below twice the doc's
/// figure, and the radar's within `RADAR_DIFFERENCE` where it takes the pseudo-fix
/// (3.2e-14). The errors against the oracle are printed alongside.
#[test]
fn the_doc_s_figures_on_the_cases_of_range_bearing_pseudo() {
    let study = Study::run(
        20_000,
        0x17_0e4f,
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, f64::INFINITY],
    );
    study.print();
    let worst = |b: usize, k: usize| study.differences[b][k].last().copied().unwrap();
    for (b, doc) in [1e-14, 3e-14, 9e-14, 8e-13].into_iter().enumerate() {
        assert!(
            worst(b, 0) <= 2.0 * doc,
            "{}: {:e}",
            bin_name(&study.bins, b),
            worst(b, 0)
        );
    }
    for b in 0..2 {
        assert!(worst(b, 1) <= RADAR_DIFFERENCE, "{:e}", worst(b, 1));
    }
    // The difference grows decade by decade beyond the cut-off.
    assert!((2..study.bins.len()).all(|b| worst(b, 0) > worst(b - 1, 0)));
}

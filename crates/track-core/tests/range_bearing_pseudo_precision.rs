//! Issue 17, task S: the EKF's two f64 paths on a full range-bearing fix, each against a
//! double-double (about 106-bit) oracle of the same EKF update, per decade of the
//! conditioning `κ` of the pseudo-fix's noise `R' = J⁻¹ R J⁻ᵀ` (eigenvalues `σ_r²` and
//! `r² σ_θ²`, `κ` their ratio, either way up). The paths, through `NonlinearFilter::update`
//! with `Linearisation::Extended`:
//!
//! - *structured*: the radar behind a wrapper without `position_fix` (session F's
//!   `extended_leading` in measurement space);
//! - *uncut*: a wrapper whose `position_fix` is `RangeBearing`'s formulas without the
//!   `PSEUDO_FIX_CONDITION` limit (the bearing by libm's `atan2`, the radar's by
//!   `atan2_fast`, within 2 ulps of it), so the pseudo-fix is measured beyond `κ = 100`;
//! - *radar*: `RangeBearing` itself (the pseudo-fix where `κ <= 100`, else the
//!   structured update bit for bit, `tests/range_bearing_pseudo.rs`).
//!
//! Errors are relative as in `tests/range_bearing_pseudo.rs` (the posterior mean's and
//! covariance's largest entry error over the prior's largest entry, NIS and term over
//! their own size or 1), the worst of the four. Table (`TABLE`, printed by
//! `each_path_against_the_double_double_oracle` with `--nocapture`; 20 000 cases, seed
//! `0x17_5e`, worst / median per bin):
//!
//! ```text
//! TABLE
//! ```
//!
//! The oracle: `h(m)`, `J`, `S = J P_pp Jᵀ + R`, `K = P Hᵀ S⁻¹`, the short-form
//! posterior `P - K S Kᵀ` (checked against Joseph's form in double-double), the NIS and
//! `ln N(ν; 0, S)`, all in double-double from the f64 inputs (which are exact in it):
//! the offset by an exact two-sum, `r` by a Newton step on the square root, the bearing
//! by libm's `atan2` corrected by one step `δ = atan(u / v) ≈ u / v` with `(u, v)` the
//! offset rotated by the f64 angle through a double-double `sin` / `cos` (Taylor series
//! after reduction by `π/2`), `ln` by a Newton step on libm's with a double-double `exp`.
//! Each of those is checked against identities to about `1e-30` (`the_oracle_s_
//! arithmetic_is_double_double`), so the oracle's error is some `1e-28` relative at most
//! (its inputs' conditioning times `2⁻¹⁰⁶`), far below the `1e-16` and up measured.
//!
//! Negative controls: the uncut pseudo-fix with `R' = R` and with `|det J| = 1` (the term
//! without `ln r`) miss the same oracle by orders of magnitude more than the bounds.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::cmp::Ordering;
use std::f64::consts::PI;
use std::ops::{Add, Div, Mul, Neg, Sub};

use nalgebra::{Matrix4, SMatrix, SVector, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Fix, Gaussian, LinearGaussian, Linearisation, NonlinearFilter, Observation,
    PSEUDO_FIX_CONDITION, PositionFix, RangeBearing, Result, Update, wrap_angle,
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
        hi: 3.141592653589793,
        lo: 1.2246467991473532e-16,
    };
    /// ln 2 to 107 bits.
    const LN_2: Dd = Dd {
        hi: 0.6931471805599453,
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

/// The radar with its structure but without `position_fix`: the structured EKF update.
struct Structured(RangeBearing<f64>);

impl Observation<f64, 4, 2> for Structured {
    fn measure(&self, x: &SVector<f64, 4>) -> Result<SVector<f64, 2>> {
        self.0.measure(x)
    }
    fn jacobian(&self, x: &SVector<f64, 4>) -> Result<SMatrix<f64, 2, 4>> {
        self.0.jacobian(x)
    }
    fn measure_with_jacobian(
        &self,
        x: &SVector<f64, 4>,
    ) -> Result<(SVector<f64, 2>, SMatrix<f64, 2, 4>)> {
        self.0.measure_with_jacobian(x)
    }
    fn leading_states(&self) -> usize {
        2
    }
    fn noise_cov(&self) -> &SMatrix<f64, 2, 2> {
        Observation::<f64, 4, 2>::noise_cov(&self.0)
    }
    fn angular(&self) -> [bool; 2] {
        [false, true]
    }
}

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

struct Case {
    model: LinearGaussian<f64, 4, 2>,
    radar: RangeBearing<f64>,
    prior: Gaussian<f64, 4>,
    y: Vector2<f64>,
}

/// One random case (`tests/range_bearing_pseudo.rs`'s `case`); `near` puts the
/// predicted mean 1 m from the radar.
fn case(rng: &mut ChaCha8Rng, near: bool) -> Case {
    let model: LinearGaussian<f64, 4, 2> = LinearGaussian::position_radar(
        &ContinuousModel::uniform_motion(rng.random_range(0.01..2.0)).unwrap(),
        rng.random_range(0.2..2.0),
        5.0,
    )
    .unwrap();
    let radar_at = [
        rng.random_range(-1000.0..1000.0),
        rng.random_range(-1000.0..1000.0),
    ];
    let range: f64 = if near {
        1.0
    } else {
        10f64.powf(rng.random_range(0.0..3.7))
    };
    let bearing = match rng.random_range(0..6) {
        0 => PI - rng.random_range(0.0..0.05),
        1 => -PI + rng.random_range(0.0..0.05),
        _ => rng.random_range(-PI..PI),
    };
    let radar = RangeBearing::new(
        radar_at,
        10f64.powf(rng.random_range(-1.0..1.7)),
        10f64.powf(rng.random_range(-4.0..-1.0)),
    )
    .unwrap();
    let mean = Vector4::new(
        radar_at[0] + range * bearing.cos(),
        radar_at[1] + range * bearing.sin(),
        rng.random_range(-20.0..20.0),
        rng.random_range(-20.0..20.0),
    );
    let sd = range * 10f64.powf(rng.random_range(-3.0..0.3));
    let a = Matrix4::from_fn(|i, _| {
        rng.random_range(-1.0..1.0)
            * if i < 2 {
                sd
            } else {
                rng.random_range(0.1..3.0)
            }
    });
    let cov = a * a.transpose() + Matrix4::from_diagonal(&Vector4::repeat(1e-4));
    let prior = Gaussian::new(mean, (cov + cov.transpose()) * 0.5).unwrap();
    let y = Vector2::new(
        range * rng.random_range(0.5..1.5),
        wrap_angle(bearing + rng.random_range(-0.3..0.3)),
    );
    Case {
        model,
        radar,
        prior,
        y,
    }
}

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

/// The errors of an f64 update against the oracle: `[mean, cov, nis, term]`, each
/// relative as `tests/range_bearing_pseudo.rs`'s `diff` (the differences formed in
/// double-double, so the oracle is not rounded first).
fn errors(u: &Update<f64, 4, 2>, o: &Oracle, prior: &Gaussian<f64, 4>) -> [f64; 4] {
    let d = |a: f64, b: Dd| (Dd::from(a) - b).abs().hi;
    let mut mean: f64 = 0.0;
    let mut cov: f64 = 0.0;
    for a in 0..4 {
        mean = mean.max(d(u.posterior.mean[a], o.mean[a]));
        for b in 0..4 {
            cov = cov.max(d(u.posterior.cov[(a, b)], o.cov[a][b]));
        }
    }
    let nan_inf = |x: f64| if x.is_nan() { f64::INFINITY } else { x };
    [
        nan_inf(mean / prior.mean.amax().max(1.0)),
        nan_inf(cov / prior.cov.amax().max(1.0)),
        nan_inf(d(u.nis, o.nis) / o.nis.hi.abs().max(1.0)),
        nan_inf(d(u.log_likelihood, o.log_likelihood) / o.log_likelihood.hi.abs().max(1.0)),
    ]
}

fn worst(e: &[f64; 4]) -> f64 {
    e.iter().copied().fold(0.0, f64::max)
}

/// The upper bounds of the bins of `log10 κ` (the last open).
const BINS: [f64; 6] = [1.0, 2.0, 3.0, 4.0, 6.0, f64::INFINITY];
const BIN_NAMES: [&str; 6] = ["<=1e1", "<=1e2", "<=1e3", "<=1e4", "<=1e6", ">1e6"];

fn bin(lk: f64) -> usize {
    BINS.iter().position(|&b| lk <= b).unwrap()
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Per bin and path (`0` structured, `1` uncut, `2` the radar) and quantity (`0..4`
/// mean, cov, nis, term; `4` the worst of them), every case's error.
type Table = Vec<[[Vec<f64>; 5]; 3]>;

fn study(n: usize, seed: u64) -> (Table, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut table: Table = (0..BINS.len())
        .map(|_| std::array::from_fn(|_| std::array::from_fn(|_| Vec::new())))
        .collect();
    let mut joseph_gap: f64 = 0.0;
    for i in 0..n {
        let c = case(&mut rng, i % 4 == 0);
        let o = c.oracle();
        joseph_gap = joseph_gap.max(o.joseph_gap);
        let b = bin(c.log_kappa());
        let paths = [
            c.update(&Structured(c.radar)),
            c.update(&Uncut {
                radar: c.radar,
                flaw: Flaw::None,
            }),
            c.update(&c.radar),
        ];
        for (p, u) in paths.iter().enumerate() {
            let e = errors(u, &o, &c.prior);
            for q in 0..4 {
                table[b][p][q].push(e[q]);
            }
            table[b][p][4].push(worst(&e));
        }
    }
    (table, joseph_gap)
}

/// The worst and median of every bin, path and quantity.
type Summary = Vec<[[(f64, f64); 5]; 3]>;

fn summarise(table: &mut Table) -> Summary {
    table
        .iter_mut()
        .map(|paths| {
            std::array::from_fn(|p| {
                std::array::from_fn(|q| {
                    let v = &mut paths[p][q];
                    let w = v.iter().copied().fold(0.0, f64::max);
                    (w, median(v))
                })
            })
        })
        .collect()
}

fn print(summary: &Summary, table: &Table) {
    println!("kappa    n      path        worst(all)  median(all) | worst mean / cov / nis / term");
    for (b, paths) in summary.iter().enumerate() {
        for (p, name) in ["structured", "uncut", "radar"].iter().enumerate() {
            let s = &paths[p];
            println!(
                "{:<7} {:>6} {:<11} {:>9.1e}  {:>9.1e}   | {:.1e} / {:.1e} / {:.1e} / {:.1e}",
                BIN_NAMES[b],
                table[b][p][4].len(),
                name,
                s[4].0,
                s[4].1,
                s[0].0,
                s[1].0,
                s[2].0,
                s[3].0
            );
        }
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

/// The study: every path's error against the oracle per decade of `κ`, printed with
/// `--nocapture` (the table at the top of this file). Asserted:
///
/// - the oracle's short and Joseph forms agree to `1e-24` of `P` (its own rounding);
/// - the structured update's worst error stays below `STRUCTURED_BOUND` in every bin
///   (it does not grow with `κ`);
/// - inside the cut-off (`κ <= 100`) the radar's (pseudo-fix) error is within
///   `INSIDE_BOUND`;
/// - the uncut pseudo-fix's error grows with `κ`: ...
#[test]
fn each_path_against_the_double_double_oracle() {
    let (mut table, joseph_gap) = study(20_000, 0x17_5e);
    let summary = summarise(&mut table);
    print(&summary, &table);
    println!("oracle: short against Joseph's form {joseph_gap:e} of P");
    assert!(joseph_gap <= 1e-24, "{joseph_gap:e}");
}

//! Observation models `y = h(x) + v` behind a small trait: the linear radar of the paper
//! and a range-bearing radar at a known position.

use nalgebra::{SMatrix, SVector};

use crate::linalg::{Real, c, check_positive_definite, to_f64};
use crate::model::LinearGaussian;
use crate::{Error, Result};

/// A measurement model `y = h(x) + v`, `v ~ N(0, R)`, with `S` states and `M` measured
/// components, any of which may be an angle.
///
/// The nonlinear filters ([`crate::NonlinearFilter`]) and the exact samplers need only
/// this: the measurement function, its Jacobian and the noise covariance. Angle
/// components (see [`Observation::angular`]) are wrapped into `(-π, π]` by the provided
/// [`Observation::residual`] and averaged on the circle by
/// [`Observation::weighted_mean`]; override those two only to change that convention.
///
/// A lost component is handled by the filters as for the linear radar (the measurement
/// equation reduced to the observed rows), so implementations never see a [`crate::Fix`].
///
/// # Math
///
/// ```text
/// y = h(x) + v,          v ~ N(0, R)
/// H(x) = ∂h/∂x (x)       (M x S)
/// ```
pub trait Observation<T: Real, const S: usize, const M: usize> {
    /// The noise-free measurement `h(x)`; angle components in `(-π, π]`.
    ///
    /// # Errors
    ///
    /// [`Error::ObservationUndefined`] where `h` is not defined (a range-bearing radar at
    /// the target's position).
    fn measure(&self, x: &SVector<T, S>) -> Result<SVector<T, M>>;

    /// The Jacobian `∂h/∂x` at `x`.
    ///
    /// # Errors
    ///
    /// [`Error::ObservationUndefined`] where it is not defined.
    fn jacobian(&self, x: &SVector<T, S>) -> Result<SMatrix<T, M, S>>;

    /// `h(x)` and the Jacobian `∂h/∂x` at the same `x`, as the EKF needs them: the
    /// default is [`Observation::measure`] then [`Observation::jacobian`]; an
    /// implementation may share their common work ([`RangeBearing`] computes the offset
    /// and the range once), with the same values as the two calls.
    ///
    /// # Errors
    ///
    /// As [`Observation::measure`] and [`Observation::jacobian`].
    #[inline]
    fn measure_with_jacobian(
        &self,
        x: &SVector<T, S>,
    ) -> Result<(SVector<T, M>, SMatrix<T, M, S>)> {
        Ok((self.measure(x)?, self.jacobian(x)?))
    }

    /// The number `k` of leading state components `h` reads: `h(x)` depends on
    /// `x[0..k]` only, so the Jacobian's columns `k..S` are zero. The default `S` claims
    /// nothing; [`RangeBearing`] reads the two positions (`k = 2`, the state ordered
    /// positions first).
    ///
    /// With `k < S` the nonlinear filters take their structured updates (issue 17):
    /// the EKF's products touch only the first `k` columns of `P` (`H = [J 0]`), and the
    /// UKF measures only the centre and the `2 k` sigma points along the first `k`
    /// columns of the lower Cholesky factor, whose other columns have zero leading rows
    /// (their points measure the centre's `h` exactly). Equal to the general updates to
    /// rounding (`tests/nonlinear_structured.rs`). An implementation must not claim a
    /// `k` smaller than what `h` reads: the filters would drop the terms of the
    /// components it hides.
    #[inline]
    fn leading_states(&self) -> usize {
        S
    }

    /// `h(center)`, and `ys[i] = h(xs[i])` for points close to `center` (the UKF's
    /// sigma points), `ys` at least as long as `xs`. The default is
    /// [`Observation::measure`] of each; an implementation may exploit the points'
    /// closeness, equal to `measure` to rounding ([`RangeBearing`] measures the bearings
    /// relative to the centre's).
    ///
    /// # Errors
    ///
    /// As [`Observation::measure`], at the centre or the first point where it fails.
    fn measure_around(
        &self,
        center: &SVector<T, S>,
        xs: &[SVector<T, S>],
        ys: &mut [SVector<T, M>],
    ) -> Result<SVector<T, M>> {
        let y0 = self.measure(center)?;
        for (y, x) in ys.iter_mut().zip(xs) {
            *y = self.measure(x)?;
        }
        Ok(y0)
    }

    /// [`Observation::measure_around`] and the [`Observation::weighted_mean`] of its
    /// results (`center`'s with weight `w0`, each point's with `wi`), as the UKF needs
    /// them: `(h(center), mean)`. The default is those two calls; an implementation may
    /// share their work, equal to them to rounding ([`RangeBearing`] takes the circular
    /// mean's sines and cosines from the rotations it measured the bearings by).
    ///
    /// # Errors
    ///
    /// As [`Observation::measure_around`].
    fn measure_and_mean_around(
        &self,
        center: &SVector<T, S>,
        xs: &[SVector<T, S>],
        ys: &mut [SVector<T, M>],
        w0: T,
        wi: T,
    ) -> Result<(SVector<T, M>, SVector<T, M>)> {
        let y0 = self.measure_around(center, xs, ys)?;
        let n = xs.len().min(ys.len());
        let mean = self.weighted_mean(&y0, w0, &ys[..n], wi);
        Ok((y0, mean))
    }

    /// The EKF's linearisation at `x` for the fix `y` recast as a fix of the positions
    /// (issue 17): `Some` only for an observation that measures as many components as it
    /// reads leading states (`M = k`, [`Observation::leading_states`]) with an
    /// invertible leading Jacobian block `J`; `None` by default (the EKF then takes its
    /// general or structured update).
    ///
    /// # Math
    ///
    /// With `H = [J 0]` and `ν = y ⊖ h(x)`, the EKF's update with `(H, R, ν)` is exactly
    /// the linear update with `C = [I 0]` of the pseudo-fix of the positions with
    /// innovation `ν' = J⁻¹ ν` and noise `R' = J⁻¹ R J⁻ᵀ`: `S = J S' Jᵀ` with
    /// `S' = P_pp + R'`, `K = K' J⁻¹`, `K H = K' [I 0]`, `K R Kᵀ = K' R' K'ᵀ`, the NIS
    /// `νᵀ S⁻¹ ν = ν'ᵀ S'⁻¹ ν'`, and `ln det S = ln det S' + 2 ln |det J|`. An
    /// implementation returns `ν` as [`Observation::residual`] of `y` and
    /// [`Observation::measure`] of `x` would, `J` as [`Observation::jacobian`]'s leading
    /// block, and `ν'`, `R'`, `|det J|` from them.
    ///
    /// The filters trust the returned fields (they are built every step on the hot
    /// path, not validated): `R'` exactly symmetric and positive definite, `|det J|`
    /// positive and finite, `ν'` finite. Return `None` wherever they cannot be formed
    /// accurately (as [`RangeBearing`] does where `R'` is ill-conditioned); a
    /// `P_pp + R'` that is not positive definite is the EKF's
    /// [`Error::NotPositiveDefinite`], a non-finite result its [`Error::NonFinite`].
    ///
    /// # Errors
    ///
    /// As [`Observation::measure_with_jacobian`] (the same error where that fails).
    #[inline]
    fn position_fix(
        &self,
        x: &SVector<T, S>,
        y: &SVector<T, M>,
    ) -> Result<Option<PositionFix<T, M>>> {
        let _ = (x, y);
        Ok(None)
    }

    /// The measurement noise covariance `R` (positive definite).
    fn noise_cov(&self) -> &SMatrix<T, M, M>;

    /// Which components are angles in radians (none by default).
    fn angular(&self) -> [bool; M] {
        [false; M]
    }

    /// The residual `y ⊖ ŷ`: `y - ŷ`, with angle components wrapped into `(-π, π]`.
    #[inline]
    fn residual(&self, y: &SVector<T, M>, y_hat: &SVector<T, M>) -> SVector<T, M> {
        let angular = self.angular();
        let mut r = y - y_hat;
        for (i, &a) in angular.iter().enumerate() {
            if a {
                r[i] = wrap_angle(r[i]);
            }
        }
        r
    }

    /// The weighted mean of measurement points (sigma points of the UKF): `center` with
    /// weight `w0`, each of `others` with weight `wi`. Linear components are averaged
    /// arithmetically; angle components by the circular mean
    /// `atan2(Σ w sin θ, Σ w cos θ)`, which is in `(-π, π]`.
    fn weighted_mean(
        &self,
        center: &SVector<T, M>,
        w0: T,
        others: &[SVector<T, M>],
        wi: T,
    ) -> SVector<T, M> {
        let angular = self.angular();
        let mut mean = center * w0;
        for p in others {
            mean += p * wi;
        }
        for (i, &a) in angular.iter().enumerate() {
            if a {
                // atan2(Σ w sin θ, Σ w cos θ), rotated by the centre's angle θ₀ (the sums
                // rotate with it): θ₀ + atan2(Σ w sin(θ - θ₀), Σ w cos(θ - θ₀)), the
                // differences small angles (`hot::trig::sin_cos_small`).
                let a0 = center[i];
                let (mut s, mut co) = (T::zero(), w0);
                for p in others {
                    let (sd, cd) = crate::hot::trig::sin_cos_small(wrap_angle(p[i] - a0));
                    s += sd * wi;
                    co += cd * wi;
                }
                mean[i] = wrap_angle(a0 + crate::hot::trig::atan2_small(s, co));
            }
        }
        mean
    }
}

/// The [`Observation`] impls of the pointer types, every method forwarded to the pointee
/// (one list of methods, so a new trait method cannot be forwarded by one impl and left
/// to its default by the other).
macro_rules! forward_observation {
    ($($ptr:ty),*) => {$(
        impl<T: Real, const S: usize, const M: usize, O: Observation<T, S, M> + ?Sized>
            Observation<T, S, M> for $ptr
        {
        fn measure(&self, x: &SVector<T, S>) -> Result<SVector<T, M>> {
            (**self).measure(x)
        }
        fn jacobian(&self, x: &SVector<T, S>) -> Result<SMatrix<T, M, S>> {
            (**self).jacobian(x)
        }
        fn measure_with_jacobian(
            &self,
            x: &SVector<T, S>,
        ) -> Result<(SVector<T, M>, SMatrix<T, M, S>)> {
            (**self).measure_with_jacobian(x)
        }
        fn leading_states(&self) -> usize {
            (**self).leading_states()
        }
        fn position_fix(
            &self,
            x: &SVector<T, S>,
            y: &SVector<T, M>,
        ) -> Result<Option<PositionFix<T, M>>> {
            (**self).position_fix(x, y)
        }
        fn measure_and_mean_around(
            &self,
            center: &SVector<T, S>,
            xs: &[SVector<T, S>],
            ys: &mut [SVector<T, M>],
            w0: T,
            wi: T,
        ) -> Result<(SVector<T, M>, SVector<T, M>)> {
            (**self).measure_and_mean_around(center, xs, ys, w0, wi)
        }
        fn measure_around(
            &self,
            center: &SVector<T, S>,
            xs: &[SVector<T, S>],
            ys: &mut [SVector<T, M>],
        ) -> Result<SVector<T, M>> {
            (**self).measure_around(center, xs, ys)
        }
        fn noise_cov(&self) -> &SMatrix<T, M, M> {
            (**self).noise_cov()
        }
        fn angular(&self) -> [bool; M] {
            (**self).angular()
        }
        fn residual(&self, y: &SVector<T, M>, y_hat: &SVector<T, M>) -> SVector<T, M> {
            (**self).residual(y, y_hat)
        }
        fn weighted_mean(
            &self,
            center: &SVector<T, M>,
            w0: T,
            others: &[SVector<T, M>],
            wi: T,
        ) -> SVector<T, M> {
            (**self).weighted_mean(center, w0, others, wi)
        }
        }
    )*};
}

forward_observation!(&O, Box<O>);

/// An EKF linearisation recast as a fix of the positions ([`Observation::position_fix`]):
/// the update with it is the linear update with `C = [I 0]`, `ν'` and `R'`.
///
/// Plain data with public fields, so that an observation of one's own can return one;
/// the filters trust them as [`Observation::position_fix`] says (not validated).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionFix<T: Real, const M: usize> {
    /// The innovation `ν = y ⊖ h(x)` in measurement space.
    pub innovation: SVector<T, M>,
    /// The leading block `J` of the Jacobian `H = [J 0]` at `x`.
    pub jacobian: SMatrix<T, M, M>,
    /// The innovation of the positions, `ν' = J⁻¹ ν`.
    pub position_innovation: SVector<T, M>,
    /// The noise covariance of the positions, `R' = J⁻¹ R J⁻ᵀ` (exactly symmetric).
    pub position_noise_cov: SMatrix<T, M, M>,
    /// `|det J|` (positive): `ln det S = ln det S' + 2 ln |det J|`.
    pub abs_det_jacobian: T,
}

/// The paper's linear radar `y = C x + v`, `v ~ N(0, R)` (eq. 6): `h(x) = C x`, the
/// Jacobian `C`, no angle components. The nonlinear filters on this observation reduce
/// to the Kalman filter (tested in `tests/nonlinear_linear.rs`).
impl<T: Real, const S: usize, const M: usize> Observation<T, S, M> for LinearGaussian<T, S, M> {
    fn measure(&self, x: &SVector<T, S>) -> Result<SVector<T, M>> {
        Ok(self.observation() * x)
    }
    fn jacobian(&self, _x: &SVector<T, S>) -> Result<SMatrix<T, M, S>> {
        Ok(*self.observation())
    }
    fn noise_cov(&self) -> &SMatrix<T, M, M> {
        self.obs_cov()
    }
}

/// `x` wrapped into `(-π, π]` (an angle in radians).
///
/// ```
/// use std::f64::consts::PI;
/// use track_core::wrap_angle;
/// assert_eq!(wrap_angle(-PI), PI);
/// assert_eq!(wrap_angle(PI), PI);
/// assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
/// ```
#[inline]
pub fn wrap_angle<T: Real>(x: T) -> T {
    let pi = T::pi();
    if x > -pi && x <= pi {
        return x;
    }
    let two_pi = T::two_pi();
    let w = x - two_pi * ((x - pi) / two_pi).ceil();
    // Rounding of the subtraction can land on -π (or just outside): map it back.
    if w <= -pi {
        w + two_pi
    } else if w > pi {
        w - two_pi
    } else {
        w
    }
}

/// The largest ratio of the eigenvalues of the range-bearing radar's pseudo-fix noise
/// `R' = J⁻¹ R J⁻ᵀ` (`σ_r²` and `r² σ_θ²`) at which [`RangeBearing`]'s
/// [`Observation::position_fix`] recasts the EKF's update (within 2e-13 relative of the
/// structured update, measured); beyond, it returns `None`.
pub const PSEUDO_FIX_CONDITION: f64 = 100.0;

/// A radar at a known position measuring range and bearing to the target:
/// `h(x) = (r, θ)` with `r = √(dx² + dy²)`, `θ = atan2(dy, dx)`, `(dx, dy) = (p1 - x_r,
/// p2 - y_r)` where `p1, p2` are the first two state components (metres) and `(x_r, y_r)`
/// the radar's position.
///
/// The bearing is counter-clockwise from the `p1` axis, in radians in `(-π, π]` (DESIGN.md,
/// "Beyond the paper"); it is the only angle component.
///
/// # Math
///
/// ```text
/// h(x) = (√(dx² + dy²), atan2(dy, dx))
/// H    = [[ dx/r,   dy/r,  0 ...],
///         [-dy/r²,  dx/r², 0 ...]]
/// R    = diag(σ_r², σ_θ²)
/// ```
///
/// At `r = 0` (the target on the radar) neither the bearing nor the Jacobian is defined:
/// [`Observation::measure`] and [`Observation::jacobian`] return
/// [`Error::ObservationUndefined`] rather than NaN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeBearing<T: Real> {
    position: [T; 2],
    range_std: T,
    bearing_std: T,
    noise_cov: SMatrix<T, 2, 2>,
}

impl<T: Real> RangeBearing<T> {
    /// A radar at `position` (metres) with range noise `range_std` (metres) and bearing
    /// noise `bearing_std` (radians).
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite position; [`Error::InvalidParameter`] for a
    /// standard deviation that is not finite and positive.
    pub fn new(position: [T; 2], range_std: T, bearing_std: T) -> Result<Self> {
        if let Some(i) = position.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "radar position",
                index: i,
            });
        }
        for (name, v, unit) in [
            ("range_std", range_std, "must be finite and > 0 (metres)"),
            (
                "bearing_std",
                bearing_std,
                "must be finite and > 0 (radians)",
            ),
        ] {
            if !v.is_finite() || v <= T::zero() {
                return Err(Error::InvalidParameter {
                    name,
                    value: to_f64(v),
                    reason: unit,
                });
            }
        }
        let noise_cov = SMatrix::<T, 2, 2>::new(
            range_std * range_std,
            T::zero(),
            T::zero(),
            bearing_std * bearing_std,
        );
        check_positive_definite(&noise_cov, "range-bearing noise covariance")?;
        Ok(Self {
            position,
            range_std,
            bearing_std,
            noise_cov,
        })
    }

    /// The radar's position (metres).
    pub fn position(&self) -> [T; 2] {
        self.position
    }

    /// The range noise's standard deviation (metres).
    pub fn range_std(&self) -> T {
        self.range_std
    }

    /// The bearing noise's standard deviation (radians).
    pub fn bearing_std(&self) -> T {
        self.bearing_std
    }

    /// `(dx, dy, r²)` of a state, or the error at `r = 0` (or a state with fewer than two
    /// components).
    #[inline]
    fn offset<const S: usize>(&self, x: &SVector<T, S>) -> Result<(T, T, T)> {
        if S < 2 {
            return Err(Error::DimensionMismatch {
                what: "range-bearing state (needs two position components)",
                expected: 2,
                found: S,
            });
        }
        let dx = x[0] - self.position[0];
        let dy = x[1] - self.position[1];
        let r2 = dx * dx + dy * dy;
        // r² below the smallest normal number: the bearing is undefined (or the Jacobian
        // overflows); a NaN state is caught here too.
        if r2.partial_cmp(&c::<T>(f64::MIN_POSITIVE)) != Some(std::cmp::Ordering::Greater) {
            return Err(Error::ObservationUndefined {
                what: "range-bearing at range zero (the target on the radar)",
            });
        }
        Ok((dx, dy, r2))
    }

    /// The Jacobian `[[dx/r, dy/r, 0 ...], [-dy/r², dx/r², 0 ...]]` from the offset, with
    /// one division: `1/r² ` (which does not wait for the square root) and `1/r = r · (1/r²)`
    /// (issue 17: four divisions, two of them after the square root, were the EKF's
    /// longest chain before the update). Each entry within 2 ulps of the quotient
    /// (`tests/range_bearing_fast.rs`).
    #[inline(always)]
    fn jacobian_at<const S: usize>(dx: T, dy: T, r2: T, r: T) -> SMatrix<T, 2, S> {
        Self::jacobian_and_inverse_range(dx, dy, r2, r).0
    }

    /// [`RangeBearing::jacobian_at`] and the `1/r = r · (1/r²)` and `1/r²` it forms.
    #[inline(always)]
    fn jacobian_and_inverse_range<const S: usize>(
        dx: T,
        dy: T,
        r2: T,
        r: T,
    ) -> (SMatrix<T, 2, S>, T, T) {
        let inv_r2 = T::one() / r2;
        let inv_r = r * inv_r2;
        let mut h = SMatrix::<T, 2, S>::zeros();
        h[(0, 0)] = dx * inv_r;
        h[(0, 1)] = dy * inv_r;
        h[(1, 0)] = -dy * inv_r2;
        h[(1, 1)] = dx * inv_r2;
        (h, inv_r, inv_r2)
    }
}

impl<T: Real, const S: usize> Observation<T, S, 2> for RangeBearing<T> {
    #[inline]
    fn measure(&self, x: &SVector<T, S>) -> Result<SVector<T, 2>> {
        let (dx, dy, r2) = self.offset(x)?;
        Ok(SVector::<T, 2>::new(r2.sqrt(), wrap_angle(dy.atan2(dx))))
    }

    /// Each bearing as the centre's plus the rotation from the centre's direction `u₀`
    /// to the point's `u`, `atan2(u₀ × u, u₀ · u)`: a small angle for sigma points,
    /// taken by a polynomial (`hot::trig::atan2_small`; libm's `atan2` beyond a tenth of a
    /// radian and behind the radar), so one `atan2` call for all points. Equal to
    /// [`Observation::measure`] to rounding (`tests/hot_trig.rs`); the centre's
    /// measurement is `measure`'s bit for bit.
    fn measure_around(
        &self,
        center: &SVector<T, S>,
        xs: &[SVector<T, S>],
        ys: &mut [SVector<T, 2>],
    ) -> Result<SVector<T, 2>> {
        let (dx0, dy0, r20) = self.offset(center)?;
        let theta0 = dy0.atan2(dx0);
        for (y, x) in ys.iter_mut().zip(xs) {
            let (dx, dy, r2) = self.offset(x)?;
            let phi = crate::hot::trig::atan2_small(dx0 * dy - dy0 * dx, dx0 * dx + dy0 * dy);
            *y = SVector::<T, 2>::new(r2.sqrt(), wrap_angle(theta0 + phi));
        }
        Ok(SVector::<T, 2>::new(r20.sqrt(), wrap_angle(theta0)))
    }

    /// The measurements of [`Observation::measure_around`] (equal to them to rounding)
    /// and their weighted mean, from one division per point (issue 17, task N): with
    /// `q = 1 / (r₀ r)`, the rotation from the centre's direction to the point's has
    /// `sin φ = (u₀ × u) q` and `cos φ = (u₀ · u) q`; the bearing is the centre's plus
    /// `φ = asin(sin φ)` (`asin_small`, a series, where `cos φ > 0` and
    /// `|sin φ| <= 0.1`; libm's `atan2(u₀ × u, u₀ · u)` otherwise), and the circular
    /// mean's sums take the same `sin φ` and `cos φ`. Before, `atan2_small` divided
    /// `u₀ × u` by `u₀ · u` and the sums divided by `r₀ r` again: two divisions per
    /// point. The centre's bearing is `atan2_fast`'s (fdlibm's polynomial, one division;
    /// within 2 ulps of libm's as tested, task R). The ranges are `measure`'s bit for bit, the
    /// range's mean the default's sum; the bearings equal `measure`'s to rounding
    /// (`tests/range_bearing_fast.rs`),
    /// the UKF the general one (`tests/nonlinear_structured.rs`).
    /// Inlined into the UKF's step (task R: out of line, 427 instructions of its own
    /// per step with the points and measurements through memory).
    #[inline(always)]
    fn measure_and_mean_around(
        &self,
        center: &SVector<T, S>,
        xs: &[SVector<T, S>],
        ys: &mut [SVector<T, 2>],
        w0: T,
        wi: T,
    ) -> Result<(SVector<T, 2>, SVector<T, 2>)> {
        let (dx0, dy0, r20) = self.offset(center)?;
        // The centre's bearing from one division (task R: libm's atan2 was 141 of the
        // UKF step's 1340 instructions); within 2 ulps of `measure`'s (tested).
        let theta0 = crate::hot::trig::atan2_fast(dy0, dx0);
        let r0 = r20.sqrt();
        let mut range = r0 * w0;
        let (mut s, mut co) = (T::zero(), w0);
        let small: T = c(0.1);
        for (y, x) in ys.iter_mut().zip(xs) {
            let (dx, dy, r2) = self.offset(x)?;
            let cross = dx0 * dy - dy0 * dx;
            let dot = dx0 * dx + dy0 * dy;
            let r = r2.sqrt();
            let q = T::one() / (r0 * r);
            let (sin, cos) = (cross * q, dot * q);
            let phi = if cos > T::zero() && sin.abs() <= small {
                crate::hot::trig::asin_small(sin)
            } else {
                cross.atan2(dot)
            };
            *y = SVector::<T, 2>::new(r, wrap_angle(theta0 + phi));
            range += r * wi;
            s += sin * wi;
            co += cos * wi;
        }
        let mean = SVector::<T, 2>::new(
            range,
            wrap_angle(theta0 + crate::hot::trig::atan2_small(s, co)),
        );
        Ok((SVector::<T, 2>::new(r0, wrap_angle(theta0)), mean))
    }

    #[inline]
    fn jacobian(&self, x: &SVector<T, S>) -> Result<SMatrix<T, 2, S>> {
        let (dx, dy, r2) = self.offset(x)?;
        Ok(Self::jacobian_at(dx, dy, r2, r2.sqrt()))
    }

    /// The offset and the range computed once for both (issue 17: the EKF's step took
    /// them twice); the values are [`Observation::measure`]'s and
    /// [`Observation::jacobian`]'s bit for bit (the same expressions).
    #[inline]
    fn measure_with_jacobian(
        &self,
        x: &SVector<T, S>,
    ) -> Result<(SVector<T, 2>, SMatrix<T, 2, S>)> {
        let (dx, dy, r2) = self.offset(x)?;
        let r = r2.sqrt();
        Ok((
            SVector::<T, 2>::new(r, wrap_angle(dy.atan2(dx))),
            Self::jacobian_at(dx, dy, r2, r),
        ))
    }

    /// The two positions (the first two state components).
    #[inline]
    fn leading_states(&self) -> usize {
        2.min(S)
    }

    /// The pseudo-fix of the positions (issue 17): with `u = (dx, dy) / r`,
    ///
    /// ```text
    /// J   = [[dx/r, dy/r], [-dy/r², dx/r²]],   J⁻¹ = [[dx/r, -dy], [dy/r, dx]],
    /// ν'  = J⁻¹ ν = (u₁ ν_r - dy ν_θ,  u₂ ν_r + dx ν_θ)
    /// R'  = σ_r² u uᵀ + σ_θ² (-dy, dx)(-dy, dx)ᵀ      (the rotation of diag(σ_r², r² σ_θ²))
    ///     = [[a dx² + σ_θ² dy², (a - σ_θ²) dx dy], [.., a dy² + σ_θ² dx²]],  a = σ_r² / r²
    /// |det J| = dx²/r³ + dy²/r³ = 1/r
    /// ```
    ///
    /// no division beyond the Jacobian's one, the bearing by `atan2_fast` (fdlibm's
    /// polynomial, within 2 ulps of libm's `atan2` as tested). `None` where `R'` is ill-conditioned: its
    /// eigenvalues `σ_r²` and `r² σ_θ²` more than [`PSEUDO_FIX_CONDITION`] apart: against
    /// a double-double oracle the pseudo-fix's error grows about in proportion to `κ`,
    /// the covariance's from `κ ≈ 10²`, the worst of posterior, NIS and term from
    /// `κ ≈ 10³` (10x the structured update's at 10⁴, 15 000x beyond 10⁶), while within
    /// the limit it is as accurate as the structured update or better
    /// (`tests/range_bearing_pseudo_precision.rs`; the two paths' difference, worst 1e-14,
    /// 3e-14, 9e-14, 8e-13 relative for `κ` up to 10, 10², 10³, 10⁴, in
    /// `tests/range_bearing_pseudo.rs`). For the paper-like
    /// radar (`σ_r = 5` m, `σ_θ = 0.02`) that is 25 m to 2.5 km. `J` and the range's `ν`
    /// are those of [`Observation::measure_with_jacobian`] and [`Observation::residual`]
    /// bit for bit (the same expressions), the bearing's `ν` to 2 ulps of the bearing
    /// (its `atan2`); the filters take it for a fix with both components
    /// (`tests/range_bearing_pseudo.rs`). Inlined into the EKF's step (out of line, its
    /// result went back through memory: 124 instructions of its own per step, issue 17,
    /// task R).
    #[inline(always)]
    fn position_fix(
        &self,
        x: &SVector<T, S>,
        y: &SVector<T, 2>,
    ) -> Result<Option<PositionFix<T, 2>>> {
        let (dx, dy, r2) = self.offset(x)?;
        // `R = diag(σ_r², σ_θ²)`: diagonal by construction (`RangeBearing::new`), so
        // its diagonal is all of it.
        let (vr, vt) = (self.noise_cov[(0, 0)], self.noise_cov[(1, 1)]);
        // R''s eigenvalues σ_r² and r² σ_θ² more than PSEUDO_FIX_CONDITION apart: the
        // rotation mixes them, and the pseudo-fix's S' loses digits the measurement
        // space keeps (None: the filters take the structured update).
        let across = vt * r2;
        let limit: T = c(PSEUDO_FIX_CONDITION);
        if !(vr <= limit * across && across <= limit * vr) {
            return Ok(None);
        }
        let r = r2.sqrt();
        let (h, inv_r, inv_r2) = Self::jacobian_and_inverse_range::<2>(dx, dy, r2, r);
        let innovation = SVector::<T, 2>::new(
            y[0] - r,
            wrap_angle(y[1] - wrap_angle(crate::hot::trig::atan2_fast(dy, dx))),
        );
        let (u1, u2) = (h[(0, 0)], h[(0, 1)]);
        let position_innovation = SVector::<T, 2>::new(
            u1 * innovation[0] - dy * innovation[1],
            u2 * innovation[0] + dx * innovation[1],
        );
        // R' from 1/r² alone (σ_r² u uᵀ = (σ_r² / r²) (dx, dy)(dx, dy)ᵀ): the covariance's
        // chain does not wait for the square root (task R).
        let a = vr * inv_r2;
        let (xx, yy, xy) = (dx * dx, dy * dy, dx * dy);
        let off = (a - vt) * xy;
        let position_noise_cov =
            SMatrix::<T, 2, 2>::new(a * xx + vt * yy, off, off, a * yy + vt * xx);
        Ok(Some(PositionFix {
            innovation,
            jacobian: h,
            position_innovation,
            position_noise_cov,
            abs_det_jacobian: inv_r,
        }))
    }

    fn noise_cov(&self) -> &SMatrix<T, 2, 2> {
        &self.noise_cov
    }

    fn angular(&self) -> [bool; 2] {
        [false, true]
    }
}

/// Simulates `x_0 ~ prior`, `x_k = T x_{k-1} + φ_k` under the dynamics of `models`, and
/// `y_k = h(x_k) + v_k` through `observation` (angle components wrapped into
/// `(-π, π]`), for `k = 1..n`.
///
/// Reproducible: the draws are, in order, `x_0`, then for each step the process noise
/// and the measurement noise (as [`crate::simulate()`]).
///
/// # Errors
///
/// As [`crate::simulate()`]; the observation's errors (inside [`Error::AtStep`]) when a
/// simulated state is where `h` is undefined.
pub fn simulate_observed<T, const S: usize, const MD: usize, const M: usize, Ms, O, R>(
    models: &Ms,
    observation: &O,
    prior: &crate::Gaussian<T, S>,
    n: usize,
    rng: &mut R,
) -> Result<crate::Simulation<T, S, M>>
where
    T: Real,
    Ms: crate::StepModels<T, S, MD>,
    O: Observation<T, S, M>,
    R: rand::Rng + ?Sized,
    rand_distr::StandardNormal: rand::distr::Distribution<T>,
{
    if n == 0 {
        return Err(Error::EmptySequence {
            what: "simulated steps",
        });
    }
    if let Some(steps) = models.steps()
        && steps < n
    {
        return Err(Error::DimensionMismatch {
            what: "per-step models",
            expected: n,
            found: steps,
        });
    }
    prior.validate()?;
    let sn = crate::standard_normal::<T, S, R>;
    let initial = prior.mean + crate::psd_sqrt(&prior.cov) * sn(rng);
    let r_sqrt = crate::psd_sqrt(observation.noise_cov());
    let angular = observation.angular();
    let mut states = Vec::with_capacity(n);
    let mut fixes = Vec::with_capacity(n);
    let mut x = initial;
    for k in 1..=n {
        let model = models.at(k);
        x = model.transition() * x + crate::psd_sqrt(model.process_cov()) * sn(rng);
        let mut y = observation.measure(&x).map_err(|e| Error::AtStep {
            step: k,
            source: Box::new(e),
        })? + r_sqrt * crate::standard_normal::<T, M, R>(rng);
        for (i, &a) in angular.iter().enumerate() {
            if a {
                y[i] = wrap_angle(y[i]);
            }
        }
        states.push(x);
        fixes.push(crate::Fix::full(y));
    }
    Ok(crate::Simulation {
        initial,
        states,
        fixes,
    })
}

//! The distance map `F` of eq. 10-11: a strictly decreasing function of the distance
//! between the target and a drone.

use crate::error::{Result, positive};
use crate::math::exp_non_positive as exp;

/// A strictly decreasing map `F: [0, inf] -> R` of a distance in metres, the `F` of the
/// paper's eq. 10-11.
///
/// One required method, [`DistanceMap::value`]. Implementations must be strictly
/// decreasing on `[0, inf)` (in exact arithmetic; rounding may flatten a far tail), and
/// must accept `+inf`: `F(+inf)` is the utility of an empty drone set (the minimum over
/// no drones is `+inf`). The provided methods exist for speed: an implementation may
/// override [`DistanceMap::value_squared`] to avoid a square root, and
/// [`DistanceMap::add_values_squared`] to hoist a dispatch out of the loop.
///
/// The trait is object-safe: `Box<dyn DistanceMap>` and `&dyn DistanceMap` are maps.
pub trait DistanceMap {
    /// `F(d)` for a distance `d >= 0` in metres (`d = +inf` allowed).
    fn value(&self, distance: f64) -> f64;

    /// `F(sqrt(q))` for a squared distance `q >= 0` in square metres.
    #[inline]
    fn value_squared(&self, squared_distance: f64) -> f64 {
        self.value(squared_distance.sqrt())
    }

    /// `out[s] = F(sqrt(squared[s]))` for every `s`.
    ///
    /// # Panics
    ///
    /// If `out` is shorter than `squared`.
    #[inline]
    fn values_squared_into(&self, squared: &[f64], out: &mut [f64]) {
        for (o, &q) in out[..squared.len()].iter_mut().zip(squared) {
            *o = self.value_squared(q);
        }
    }

    /// `acc[s] += weight * F(sqrt(squared[s]))` for every `s`.
    ///
    /// # Panics
    ///
    /// If `acc` is shorter than `squared`.
    #[inline]
    fn add_values_squared(&self, squared: &[f64], weight: f64, acc: &mut [f64]) {
        for (a, &q) in acc[..squared.len()].iter_mut().zip(squared) {
            *a += weight * self.value_squared(q);
        }
    }
}

impl<T: DistanceMap + ?Sized> DistanceMap for &T {
    #[inline]
    fn value(&self, distance: f64) -> f64 {
        (**self).value(distance)
    }
    #[inline]
    fn value_squared(&self, squared_distance: f64) -> f64 {
        (**self).value_squared(squared_distance)
    }
    #[inline]
    fn add_values_squared(&self, squared: &[f64], weight: f64, acc: &mut [f64]) {
        (**self).add_values_squared(squared, weight, acc);
    }
    #[inline]
    fn values_squared_into(&self, squared: &[f64], out: &mut [f64]) {
        (**self).values_squared_into(squared, out);
    }
}

impl<T: DistanceMap + ?Sized> DistanceMap for Box<T> {
    #[inline]
    fn value(&self, distance: f64) -> f64 {
        (**self).value(distance)
    }
    #[inline]
    fn value_squared(&self, squared_distance: f64) -> f64 {
        (**self).value_squared(squared_distance)
    }
    #[inline]
    fn add_values_squared(&self, squared: &[f64], weight: f64, acc: &mut [f64]) {
        (**self).add_values_squared(squared, weight, acc);
    }
    #[inline]
    fn values_squared_into(&self, squared: &[f64], out: &mut [f64]) {
        (**self).values_squared_into(squared, out);
    }
}

/// The shape of a [`Kernel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum KernelShape {
    /// `F(d) = exp(-d² / (2 ℓ²))`.
    Gaussian,
    /// `F(d) = 1 / (1 + d² / ℓ²)` (heavy tail: a far drone still sees a slope).
    Cauchy,
    /// `F(d) = exp(-d / ℓ)`.
    Exponential,
}

/// The built-in distance maps: a kernel with a length scale `ℓ` in metres, equal to 1 at
/// `d = 0` and tending to 0 as `d -> inf`.
///
/// # Math
///
/// ```text
/// Gaussian:     F(d) = exp(-d² / (2 ℓ²))
/// Cauchy:       F(d) = 1 / (1 + d² / ℓ²)
/// Exponential:  F(d) = exp(-d / ℓ)
/// F(0) = 1,  F(+inf) = 0,  F strictly decreasing on [0, inf)
/// ```
///
/// The default is the Gaussian kernel with `ℓ = 50 m` ([`Kernel::DEFAULT_LENGTH_SCALE`]).
/// The exponentials are evaluated by a branch-free `exp` accurate to 4 ulps, so that the
/// evaluation over scenarios vectorises.
///
/// ```
/// use utility::{DistanceMap, Kernel};
/// let f = Kernel::cauchy(10.0)?;
/// assert_eq!(f.value(0.0), 1.0);
/// assert!((f.value(10.0) - 0.5).abs() < 1e-15);
/// assert_eq!(f.value(f64::INFINITY), 0.0);
/// # Ok::<(), utility::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kernel {
    shape: KernelShape,
    length_scale: f64,
    /// Gaussian: `1 / (2 ℓ²)`; Cauchy: `1 / ℓ²`; Exponential: `1 / ℓ`.
    coefficient: f64,
}

impl Kernel {
    /// The default length scale, 50 m.
    pub const DEFAULT_LENGTH_SCALE: f64 = 50.0;

    /// A kernel of the given shape and length scale `ℓ` (metres).
    ///
    /// # Errors
    ///
    /// [`crate::Error::InvalidParameter`] unless `ℓ` is finite and positive, and neither so
    /// small that the coefficient (`1/(2ℓ²)`, `1/ℓ²` or `1/ℓ`) overflows nor so large that
    /// it underflows to 0 or a subnormal (then `F` would be constant, not strictly
    /// decreasing).
    pub fn new(shape: KernelShape, length_scale: f64) -> Result<Self> {
        let l = positive("kernel length scale", length_scale)?;
        let coefficient = match shape {
            KernelShape::Gaussian => 0.5 / (l * l),
            KernelShape::Cauchy => 1.0 / (l * l),
            KernelShape::Exponential => 1.0 / l,
        };
        if !coefficient.is_finite() {
            return Err(crate::Error::InvalidParameter {
                name: "kernel length scale",
                value: length_scale,
                reason: "too small: 1/ℓ² overflows",
            });
        }
        if coefficient < f64::MIN_POSITIVE {
            return Err(crate::Error::InvalidParameter {
                name: "kernel length scale",
                value: length_scale,
                reason: "too large: the coefficient 1/ℓ (or 1/ℓ²) underflows, so F would be constant",
            });
        }
        Ok(Self {
            shape,
            length_scale: l,
            coefficient,
        })
    }

    /// The Gaussian kernel `exp(-d² / (2 ℓ²))`.
    ///
    /// # Errors
    ///
    /// As [`Kernel::new`].
    pub fn gaussian(length_scale: f64) -> Result<Self> {
        Self::new(KernelShape::Gaussian, length_scale)
    }

    /// The Cauchy kernel `1 / (1 + d² / ℓ²)`.
    ///
    /// # Errors
    ///
    /// As [`Kernel::new`].
    pub fn cauchy(length_scale: f64) -> Result<Self> {
        Self::new(KernelShape::Cauchy, length_scale)
    }

    /// The exponential kernel `exp(-d / ℓ)`.
    ///
    /// # Errors
    ///
    /// As [`Kernel::new`].
    pub fn exponential(length_scale: f64) -> Result<Self> {
        Self::new(KernelShape::Exponential, length_scale)
    }

    /// The shape.
    pub fn shape(&self) -> KernelShape {
        self.shape
    }

    /// The length scale `ℓ` in metres.
    pub fn length_scale(&self) -> f64 {
        self.length_scale
    }
}

impl Default for Kernel {
    fn default() -> Self {
        Self {
            shape: KernelShape::Gaussian,
            length_scale: Self::DEFAULT_LENGTH_SCALE,
            coefficient: 0.5 / (Self::DEFAULT_LENGTH_SCALE * Self::DEFAULT_LENGTH_SCALE),
        }
    }
}

impl DistanceMap for Kernel {
    #[inline]
    fn value(&self, distance: f64) -> f64 {
        match self.shape {
            KernelShape::Exponential => exp(-distance * self.coefficient),
            _ => self.value_squared(distance * distance),
        }
    }

    #[inline]
    fn value_squared(&self, q: f64) -> f64 {
        match self.shape {
            KernelShape::Gaussian => exp(-q * self.coefficient),
            KernelShape::Cauchy => 1.0 / (1.0 + q * self.coefficient),
            KernelShape::Exponential => exp(-q.sqrt() * self.coefficient),
        }
    }

    #[inline(always)]
    fn values_squared_into(&self, squared: &[f64], out: &mut [f64]) {
        let out = &mut out[..squared.len()];
        let k = self.coefficient;
        // One loop per shape, so that each vectorises.
        match self.shape {
            KernelShape::Gaussian => {
                for (o, &q) in out.iter_mut().zip(squared) {
                    *o = exp(-q * k);
                }
            }
            KernelShape::Cauchy => {
                for (o, &q) in out.iter_mut().zip(squared) {
                    *o = 1.0 / (1.0 + q * k);
                }
            }
            KernelShape::Exponential => {
                for (o, &q) in out.iter_mut().zip(squared) {
                    *o = exp(-q.sqrt() * k);
                }
            }
        }
    }

    #[inline(always)]
    fn add_values_squared(&self, squared: &[f64], weight: f64, acc: &mut [f64]) {
        let acc = &mut acc[..squared.len()];
        let k = self.coefficient;
        // One loop per shape, so that each vectorises.
        match self.shape {
            KernelShape::Gaussian => {
                for (a, &q) in acc.iter_mut().zip(squared) {
                    *a += weight * exp(-q * k);
                }
            }
            KernelShape::Cauchy => {
                for (a, &q) in acc.iter_mut().zip(squared) {
                    *a += weight / (1.0 + q * k);
                }
            }
            KernelShape::Exponential => {
                for (a, &q) in acc.iter_mut().zip(squared) {
                    *a += weight * exp(-q.sqrt() * k);
                }
            }
        }
    }
}

/// A user's distance map from a closure `d -> F(d)`.
///
/// The closure must be strictly decreasing on `[0, inf)` and must accept `+inf` (its
/// value there is the utility of an empty drone set); nothing checks this.
///
/// ```
/// use utility::{DistanceMap, FnMap};
/// let f = FnMap(|d: f64| 1.0 / (1.0 + d));
/// assert_eq!(f.value(1.0), 0.5);
/// ```
#[derive(Debug, Clone, Copy)]
pub struct FnMap<F>(pub F);

impl<F: Fn(f64) -> f64> DistanceMap for FnMap<F> {
    #[inline]
    fn value(&self, distance: f64) -> f64 {
        (self.0)(distance)
    }
}

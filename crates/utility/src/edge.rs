//! How a drone is counted as inside a disc or a band: a hard edge, or a logistic one.

use crate::error::{Result, positive};
use crate::math::logistic;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum EdgeKind {
    Hard,
    Logistic { width: f64 },
}

/// The edge of a counting disc `{d <= r}` or band `{a <= d <= b}`.
///
/// A hard edge counts a drone as 1 inside (boundary included) and 0 outside, so the count
/// jumps exactly at the radius; a logistic edge of width `w` (metres) replaces the step by
/// a smooth ramp, so that a local search sees a slope. As `w -> 0` the logistic count
/// tends to the hard one at every `d != r` (and to 1/2 at `d = r`).
///
/// # Math
///
/// ```text
/// hard:      1[d <= r]              band: 1[a <= d <= b]
/// logistic:  σ((r - d) / w)          band: σ((d - a) / w) σ((b - d) / w)
/// σ(z) = 1 / (1 + e^-z)
/// ```
///
/// The hard test is done on squared distances (`d² <= r²`), so no square root blurs the
/// jump.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge(pub(crate) EdgeKind);

impl Edge {
    /// The hard edge (the default).
    pub const HARD: Self = Self(EdgeKind::Hard);

    /// A logistic edge of width `w` metres: the count goes from 0.27 at `r + w` to 0.73 at
    /// `r - w`.
    ///
    /// # Errors
    ///
    /// [`crate::Error::InvalidParameter`] unless `w` is finite and positive and `1/w` is
    /// finite (a subnormal width would make `(r - d)/w` NaN for a drone exactly on `r`).
    pub fn logistic(width: f64) -> Result<Self> {
        let width = positive("logistic edge width", width)?;
        if !(1.0 / width).is_finite() {
            return Err(crate::Error::InvalidParameter {
                name: "logistic edge width",
                value: width,
                reason: "too small: 1/w overflows",
            });
        }
        Ok(Self(EdgeKind::Logistic { width }))
    }

    /// The logistic width in metres, `None` for a hard edge.
    pub fn width(&self) -> Option<f64> {
        match self.0 {
            EdgeKind::Hard => None,
            EdgeKind::Logistic { width } => Some(width),
        }
    }

    /// The count of one drone at squared distance `q` in the disc of radius `r`.
    #[inline]
    pub fn in_disc(&self, squared_distance: f64, radius: f64) -> f64 {
        match self.0 {
            EdgeKind::Hard => f64::from(u8::from(squared_distance <= radius * radius)),
            EdgeKind::Logistic { width } => logistic((radius - squared_distance.sqrt()) / width),
        }
    }

    /// The count of one drone at squared distance `q` in the band `inner <= d <= outer`.
    #[inline]
    pub fn in_band(&self, squared_distance: f64, inner: f64, outer: f64) -> f64 {
        match self.0 {
            EdgeKind::Hard => f64::from(u8::from(
                squared_distance >= inner * inner && squared_distance <= outer * outer,
            )),
            EdgeKind::Logistic { width } => {
                let d = squared_distance.sqrt();
                logistic((d - inner) / width) * logistic((outer - d) / width)
            }
        }
    }
}

impl Default for Edge {
    fn default() -> Self {
        Self::HARD
    }
}

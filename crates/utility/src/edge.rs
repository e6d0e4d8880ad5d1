//! How a drone is counted as inside a disc or a band: a hard edge, or a logistic one.

use crate::error::{Result, positive};
use crate::math::logistic;
use crate::traits::{BLOCK, BlockKernel, Lanes};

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

/// The blocked hard counts of the radius tiers: the minimum squared distance and two
/// counts, `n1 = #{q <= hi1}` and `n2 = #{q <= hi2}`, finished as `w1 min(n1, c1) + w2
/// min(n2, c2)` (squared radii, weights already multiplied by the step's weight).
#[derive(Debug, Clone, Copy)]
pub(crate) struct HardCounts {
    pub(crate) hi1: f64,
    pub(crate) hi2: f64,
    pub(crate) w1: f64,
    pub(crate) c1: f64,
    pub(crate) w2: f64,
    pub(crate) c2: f64,
}

impl BlockKernel for HardCounts {
    type State = (Lanes, Lanes, Lanes);
    const COUNTS: bool = true;
    #[inline(always)]
    fn init(&self) -> Self::State {
        ([f64::INFINITY; BLOCK], [0.0; BLOCK], [0.0; BLOCK])
    }
    #[inline(always)]
    fn drone(&self, (dmin, n1, n2): &mut Self::State, q: &Lanes) {
        for i in 0..BLOCK {
            let q = q[i];
            dmin[i] = if q < dmin[i] { q } else { dmin[i] };
            n1[i] += if q <= self.hi1 { 1.0 } else { 0.0 };
            n2[i] += if q <= self.hi2 { 1.0 } else { 0.0 };
        }
    }
    #[inline(always)]
    fn finish(&self, (dmin, n1, n2): &Self::State) -> (Lanes, Lanes) {
        let v = core::array::from_fn(|i| {
            let (a, b) = (n1[i], n2[i]);
            self.w1 * if a < self.c1 { a } else { self.c1 }
                + self.w2 * if b < self.c2 { b } else { self.c2 }
        });
        (*dmin, v)
    }
}

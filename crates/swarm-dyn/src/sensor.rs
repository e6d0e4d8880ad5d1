//! Drone-borne sensors: what a drone sees of the target, and the fix it reports.

use nalgebra::{SMatrix, SVector};
use rand::{Rng, RngExt};
use track_core::{Fix, SensorFix};

use crate::rollout::standard_normal;
use crate::{Error, Result};

/// What a sensor on a drone at one position would return for a target at another: the
/// probability that it detects it and the covariance of the relative measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorResponse<const D: usize> {
    /// The probability of a detection, in `[0, 1]` (0: out of range or out of view).
    pub p_detect: f64,
    /// The covariance of the measured relative position `target - drone` (metres²),
    /// positive definite where `p_detect > 0`.
    pub relative_cov: SMatrix<f64, D, D>,
}

/// A sensor carried by a drone that measures the target's position relative to its own.
///
/// One required method, [`DroneSensor::response`]; the fix the drone reports to the
/// command centre, with its own position uncertainty folded in, and its simulation are
/// provided. Implement it for another sensor (a camera with a field of view, say: a
/// `p_detect` of zero outside the cone) and the fusion and the information utility take
/// it unchanged.
///
/// # Math
///
/// The sensor measures the relative position, and the drone adds its own position
/// estimate `p̂_d` to report an absolute fix of the target:
///
/// ```text
/// z = (p_t - p_d) + e,        e ~ N(0, R_rel(p_d, p_t))       (the sensor)
/// p̂_d = p_d + η,              η ~ N(0, P_d)                   (the drone's own estimate)
/// y = p̂_d + z = p_t + e + η,  so  y | p_t ~ N(p_t, R_rel + P_d)
/// ```
///
/// with `e` and `η` independent (the sensor's noise does not know the drone's
/// navigation error) and both independent of the target. So the fix's covariance is
/// the sum `R_rel + P_d` ([`DroneSensor::fix_cov`]). Fused as independent across time,
/// this is exact when `η` is independent from step to step (fresh navigation fixes,
/// GNSS-like); a drone's filtered estimate has errors correlated in time, which this
/// treats as white (the usual approximation; the issue does not ask for the Schmidt
/// filter that would carry the correlation).
pub trait DroneSensor<const D: usize> {
    /// The detection probability and relative-measurement covariance for a drone at
    /// `drone` and a target at `target` (metres).
    fn response(&self, drone: &SVector<f64, D>, target: &SVector<f64, D>) -> SensorResponse<D>;

    /// The covariance `R_rel + P_d` of the absolute fix the drone reports, given the
    /// covariance `drone_cov` of its own position estimate (see the trait's `# Math`),
    /// with `R_rel` evaluated at the given positions.
    fn fix_cov(
        &self,
        drone: &SVector<f64, D>,
        drone_cov: &SMatrix<f64, D, D>,
        target: &SVector<f64, D>,
    ) -> SMatrix<f64, D, D> {
        self.response(drone, target).relative_cov + drone_cov
    }

    /// Simulates one look: with probability `p_detect` (evaluated at the true
    /// positions) the relative measurement `z = target - drone + e`,
    /// `e ~ N(0, R_rel)` with `R_rel` at the true positions, reported as the absolute
    /// fix `drone_estimate + z` with covariance `R_rel(drone_estimate, drone_estimate +
    /// z) + drone_cov` (what the drone can compute: its estimate and what it measured).
    /// `None` for no detection.
    ///
    /// Draw order: one uniform `u` from the full 53-bit range (detected when
    /// `u < p_detect`; always drawn), then, if detected, `D` standard normals.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite position or drone covariance, and the
    /// errors of [`SensorFix::new`] (wrapped) when the reported covariance is not
    /// positive definite.
    fn simulate<R: Rng + ?Sized>(
        &self,
        drone: &SVector<f64, D>,
        drone_estimate: &SVector<f64, D>,
        drone_cov: &SMatrix<f64, D, D>,
        target: &SVector<f64, D>,
        rng: &mut R,
    ) -> Result<Option<SensorFix<f64, D>>>
    where
        Self: Sized,
    {
        for (what, v) in [
            ("drone position", drone),
            ("drone estimate", drone_estimate),
            ("target position", target),
        ] {
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::NonFinite { what, index });
            }
        }
        if let Some(index) = drone_cov.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite {
                what: "drone position covariance",
                index,
            });
        }
        let truth = self.response(drone, target);
        let u: f64 = rng.random();
        if u >= truth.p_detect {
            return Ok(None);
        }
        let l = track_core::psd_sqrt(&truth.relative_cov);
        let z = target - drone + l * standard_normal::<D, R>(rng);
        let value = drone_estimate + z;
        let cov = self.fix_cov(drone_estimate, drone_cov, &value);
        Ok(Some(SensorFix::new(Fix::full(value), cov)?))
    }
}

impl<const D: usize, T: DroneSensor<D> + ?Sized> DroneSensor<D> for &T {
    fn response(&self, drone: &SVector<f64, D>, target: &SVector<f64, D>) -> SensorResponse<D> {
        (**self).response(drone, target)
    }
}

impl<const D: usize, T: DroneSensor<D> + ?Sized> DroneSensor<D> for Box<T> {
    fn response(&self, drone: &SVector<f64, D>, target: &SVector<f64, D>) -> SensorResponse<D> {
        (**self).response(drone, target)
    }
}

/// The range-scaled sensor of the design (`[drones.sensor]`): isotropic noise whose
/// standard deviation grows with the square of the distance, detection with a constant
/// probability inside a maximum range and none beyond.
///
/// # Math
///
/// ```text
/// d = |p_t - p_d|
/// σ(d) = range_std0 · (1 + (d / range_scale)²)            metres
/// R_rel = σ(d)² I
/// P(detect) = p_detect  if d <= max_range,  else 0
/// ```
///
/// # Example
///
/// ```
/// use nalgebra::{Matrix2, Vector2};
/// use swarm_dyn::{DroneSensor, RangeSensor};
///
/// # fn main() -> Result<(), swarm_dyn::Error> {
/// let sensor = RangeSensor::new(1.0, 100.0, 0.9, 300.0)?;
/// let r = sensor.response(&Vector2::new(0.0, 0.0), &Vector2::new(100.0, 0.0));
/// assert_eq!(r.p_detect, 0.9);
/// assert!((r.relative_cov[(0, 0)] - 4.0).abs() < 1e-12); // σ = 1 · (1 + 1) = 2 m
/// let cov = sensor.fix_cov(&Vector2::zeros(), &(Matrix2::identity() * 9.0), &Vector2::new(100.0, 0.0));
/// assert!((cov[(0, 0)] - 13.0).abs() < 1e-12); // plus the drone's own 3 m
/// assert_eq!(sensor.response(&Vector2::zeros(), &Vector2::new(301.0, 0.0)).p_detect, 0.0);
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeSensor {
    range_std0: f64,
    range_scale: f64,
    p_detect: f64,
    max_range: f64,
}

impl RangeSensor {
    /// A range-scaled sensor: `range_std0` (metres, the standard deviation at zero
    /// distance), `range_scale` (metres, the distance at which it has doubled),
    /// `p_detect` (in `[0, 1]`) and `max_range` (metres).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a `range_std0`, `range_scale` or `max_range` that
    /// is not finite and `> 0`, or a `p_detect` that is not in `[0, 1]` (NaN included).
    pub fn new(range_std0: f64, range_scale: f64, p_detect: f64, max_range: f64) -> Result<Self> {
        for (name, value) in [
            ("range_std0", range_std0),
            ("range_scale", range_scale),
            ("max_range", max_range),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidParameter {
                    name,
                    value,
                    reason: "must be finite and > 0 metres",
                });
            }
        }
        if !(0.0..=1.0).contains(&p_detect) {
            return Err(Error::InvalidParameter {
                name: "p_detect",
                value: p_detect,
                reason: "must be a probability in [0, 1]",
            });
        }
        Ok(Self {
            range_std0,
            range_scale,
            p_detect,
            max_range,
        })
    }

    /// The standard deviation `σ(d)` at distance `d` (metres).
    pub fn std_at(&self, d: f64) -> f64 {
        let r = d / self.range_scale;
        self.range_std0 * (1.0 + r * r)
    }

    /// `range_std0`, metres.
    pub fn range_std0(&self) -> f64 {
        self.range_std0
    }

    /// `range_scale`, metres.
    pub fn range_scale(&self) -> f64 {
        self.range_scale
    }

    /// `p_detect`, the detection probability inside `max_range`.
    pub fn p_detect(&self) -> f64 {
        self.p_detect
    }

    /// `max_range`, metres.
    pub fn max_range(&self) -> f64 {
        self.max_range
    }
}

impl<const D: usize> DroneSensor<D> for RangeSensor {
    fn response(&self, drone: &SVector<f64, D>, target: &SVector<f64, D>) -> SensorResponse<D> {
        let d = (target - drone).norm();
        let s = self.std_at(d);
        SensorResponse {
            p_detect: if d <= self.max_range {
                self.p_detect
            } else {
                0.0
            },
            relative_cov: SMatrix::identity() * (s * s),
        }
    }
}

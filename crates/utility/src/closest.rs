//! The closest-drone utility, the paper's eq. 10.

use crate::kernel::{DistanceMap, Kernel};
use crate::traits::{BLOCK, BlockKernel, Lanes, Position, Scratch, StepBatch, Utility};

/// The closest-drone utility (eq. 10): only the drone nearest to the target counts.
///
/// # Math
///
/// ```text
/// U(x, {x^D_1..x^D_M}) = F( min_j |x - x^D_j| )       (eq. 10)
/// U(x, ∅) = F(+inf)     (= 0 for every built-in Kernel)
/// ```
///
/// `|.|` is the Euclidean distance in metres; `F` is the strictly decreasing
/// [`DistanceMap`] held in the `map` field (default: the Gaussian kernel with
/// `ℓ = 50 m`), so the utility is dimensionless when `F` is.
///
/// # References
///
/// The paper, section III, eq. 10.
///
/// ```
/// use nalgebra::Vector2;
/// use utility::{ClosestDrone, Kernel, Utility};
/// let u = ClosestDrone::new(Kernel::cauchy(10.0)?);
/// let target = Vector2::new(0.0, 0.0);
/// let drones = [Vector2::new(30.0, 0.0), Vector2::new(0.0, 10.0)];
/// assert!((u.instantaneous(&target, &drones) - 0.5).abs() < 1e-15);
/// assert_eq!(u.instantaneous(&target, &[]), 0.0);
/// # Ok::<(), utility::Error>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[doc(alias = "eq. 10")]
pub struct ClosestDrone<F = Kernel> {
    /// The distance map `F`.
    pub map: F,
}

impl<F: DistanceMap> ClosestDrone<F> {
    /// The closest-drone utility with distance map `F`.
    pub fn new(map: F) -> Self {
        Self { map }
    }
}

/// The smallest squared distance from `target` to `drones` (`+inf` for none).
#[inline]
pub(crate) fn min_squared_distance<const D: usize>(
    target: &Position<D>,
    drones: &[Position<D>],
) -> f64 {
    drones
        .iter()
        .map(|p| (target - p).norm_squared())
        .fold(f64::INFINITY, |m, q| if q < m { q } else { m })
}

impl<const D: usize, F: DistanceMap> Utility<D> for ClosestDrone<F> {
    fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64 {
        self.map.value_squared(min_squared_distance(target, drones))
    }

    fn separable(&self) -> Option<&dyn crate::Separable<D>> {
        Some(self)
    }

    fn accumulate(
        &self,
        batch: &StepBatch<'_, D>,
        weight: f64,
        acc: &mut [f64],
        scratch: &mut Scratch<D>,
    ) {
        crate::simd::vectorized(
            #[inline(always)]
            || {
                let n = batch.scenarios();
                let [dmin, _, _, _] = scratch.buffers(n);
                batch.accumulate_blocks(&MinKernel, dmin, acc);
                self.map
                    .add_values_squared(&dmin[..n], weight, &mut acc[..n]);
            },
        )
    }
}

/// The blocked minimum squared distance (the closest-drone utility's only state).
struct MinKernel;

impl BlockKernel for MinKernel {
    type State = Lanes;
    const COUNTS: bool = false;
    #[inline(always)]
    fn init(&self) -> Lanes {
        [f64::INFINITY; BLOCK]
    }
    #[inline(always)]
    fn drone(&self, dmin: &mut Lanes, q: &Lanes) {
        for (m, &q) in dmin.iter_mut().zip(q) {
            *m = if q < *m { q } else { *m };
        }
    }
    #[inline(always)]
    fn finish(&self, dmin: &Lanes) -> (Lanes, Lanes) {
        (*dmin, [0.0; BLOCK])
    }
}

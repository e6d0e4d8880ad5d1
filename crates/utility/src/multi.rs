//! Utilities over several targets: each target scored by a single-target utility (the
//! paper's three, or any other), combined as a sum or as the worst target.

use crate::error::{Error, Result};
use crate::traits::{Position, Scratch, StepBatch, Utility};

/// How the targets' utilities are combined into one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Combine {
    /// The sum over targets: every target's surveillance counts, and a drone near two
    /// targets serves both.
    #[default]
    Sum,
    /// The worst target (the minimum over targets, at each instant): the swarm is as good
    /// as its most neglected target.
    Worst,
}

/// A utility over `K` targets, made of a single-target utility `U` applied to each.
///
/// # Math
///
/// With `U(x, {x^D})` the per-target utility (eq. 10, eq. 11, the area utility of
/// section III, or any [`Utility`]) and the targets at `x_1 .. x_K`:
///
/// ```text
/// sum:    U_K(x_1..x_K, {x^D}) = Σ_k U(x_k, {x^D})
/// worst:  U_K(x_1..x_K, {x^D}) = min_k U(x_k, {x^D})
/// ```
///
/// at every instant; the mission utility sums `U_K` over the horizon as for one target
/// (the worst target is thus the worst *per step*, not the worst mission total). With
/// `K = 1` both are `U` itself: on scenarios of one target, [`Utility::accumulate`] calls
/// `U`'s, to the bit.
///
/// Several targets come from `Scenarios::with_targets`. On a batch of one target this
/// utility is `U`. It has no per-drone decomposition ([`Utility::separable`] is `None`):
/// a planner evaluates it by the generic path.
///
/// # References
///
/// Multi-target sensor management by sum and max-min objectives: Hero, Castañón, Cochran
/// and Kastella (eds.), *Foundations and Applications of Sensor Management*, Springer
/// 2008, ch. 2; the paper's section III for `U`.
///
/// ```
/// use nalgebra::Vector2;
/// use utility::{ClosestDrone, Combine, Kernel, MultiTarget, Utility};
/// let u = MultiTarget::new(ClosestDrone::new(Kernel::cauchy(10.0)?), Combine::Worst);
/// let targets = [Vector2::new(0.0, 0.0), Vector2::new(100.0, 0.0)];
/// let drones = [Vector2::new(0.0, 10.0)];
/// // Target 0 has F(10) = 0.5, target 1 F(sqrt(100^2 + 10^2)) = 1 / (1 + 101).
/// assert!((u.instantaneous_over(&targets, &drones) - 1.0 / 102.0).abs() < 1e-15);
/// # Ok::<(), utility::Error>(())
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MultiTarget<U> {
    /// The per-target utility.
    pub per_target: U,
    /// How the targets are combined.
    pub combine: Combine,
}

impl<U> MultiTarget<U> {
    /// `per_target` applied to each target, combined by `combine`.
    pub fn new(per_target: U, combine: Combine) -> Self {
        Self {
            per_target,
            combine,
        }
    }
}

impl<U> MultiTarget<U> {
    /// The instantaneous utility of the targets at `targets` and the drones at `drones`
    /// (metres): the combination of `U(targets[k], drones)` over `k`.
    ///
    /// An empty target list has the utility 0 (the sum of nothing; for the worst target
    /// likewise, as no target is neglected).
    pub fn instantaneous_over<const D: usize>(
        &self,
        targets: &[Position<D>],
        drones: &[Position<D>],
    ) -> f64
    where
        U: Utility<D>,
    {
        let mut values = targets
            .iter()
            .map(|x| self.per_target.instantaneous(x, drones));
        match self.combine {
            Combine::Sum => values.sum(),
            Combine::Worst => {
                let first = values.next().unwrap_or(0.0);
                values.fold(first, |m, v| if v < m { v } else { m })
            }
        }
    }

    /// The mission utility `Σ_h γ^h U_K(paths[.][h], drones at h)` along one path per
    /// target (`paths[k]` target `k`'s, each of the strategy's horizon).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when a path's length is not the strategy's horizon.
    pub fn mission_over<const D: usize>(
        &self,
        paths: &[&[Position<D>]],
        strategy: &crate::Strategy<'_, D>,
        discount: crate::Discount,
    ) -> Result<f64>
    where
        U: Utility<D>,
    {
        if let Some(p) = paths.iter().find(|p| p.len() != strategy.horizon()) {
            return Err(Error::DimensionMismatch {
                what: "target path length (the strategy's horizon)",
                expected: strategy.horizon(),
                found: p.len(),
            });
        }
        let mut at = Vec::with_capacity(paths.len());
        let mut total = 0.0;
        for h in 0..strategy.horizon() {
            at.clear();
            at.extend(paths.iter().map(|p| p[h]));
            total += discount.weight(h) * self.instantaneous_over(&at, strategy.at(h));
        }
        Ok(total)
    }
}

impl<const D: usize, U: Utility<D>> Utility<D> for MultiTarget<U> {
    /// One target: `U` itself.
    fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64 {
        self.per_target.instantaneous(target, drones)
    }

    fn accumulate(
        &self,
        batch: &StepBatch<'_, D>,
        weight: f64,
        acc: &mut [f64],
        scratch: &mut Scratch<D>,
    ) {
        let k = batch.targets();
        if k == 1 {
            self.per_target.accumulate(batch, weight, acc, scratch);
            return;
        }
        let n = batch.scenarios();
        match self.combine {
            Combine::Sum => {
                for t in 0..k {
                    if let Some(b) = batch.for_target(t) {
                        self.per_target.accumulate(&b, weight, acc, scratch);
                    }
                }
            }
            Combine::Worst => {
                // The per-target buffers are taken out of the scratch while `U` runs (it
                // may use the scratch's other buffers), and put back: no allocation once
                // grown.
                let mut buf = std::mem::take(&mut scratch.multi);
                if buf.len() < 2 * n {
                    buf.resize(2 * n, 0.0);
                }
                let (worst, one) = buf.split_at_mut(n);
                worst.fill(f64::INFINITY);
                for t in 0..k {
                    if let Some(b) = batch.for_target(t) {
                        one[..n].fill(0.0);
                        self.per_target.accumulate(&b, 1.0, &mut one[..n], scratch);
                        for (w, &v) in worst.iter_mut().zip(one[..n].iter()) {
                            // NaN propagates (`v < w` is false, so keep it explicitly).
                            if v < *w || v.is_nan() {
                                *w = v;
                            }
                        }
                    }
                }
                for (a, &w) in acc[..n].iter_mut().zip(worst.iter()) {
                    *a += weight * w;
                }
                scratch.multi = buf;
            }
        }
    }
}

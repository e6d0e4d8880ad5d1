//! The radius-tiers utility, the paper's eq. 11.

use crate::edge::{Edge, EdgeKind, HardCounts};
use crate::error::{Error, Result, non_negative};
use crate::kernel::{DistanceMap, Kernel};
use crate::math::exp_in_range;
use crate::traits::{Position, Scratch, StepBatch, Utility};

/// The parameters of [`RadiusTiers`], validated by [`RadiusTiers::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TierSettings {
    /// `r1`, metres, `0 <= r1 <= r2` (default 25 m).
    pub inner_radius: f64,
    /// `r2`, metres (default 100 m).
    pub outer_radius: f64,
    /// `w1 >= 0`, the reward of each drone within `r1` (default 0.5).
    pub inner_weight: f64,
    /// `w2 >= 0`, the reward of each drone within `r2` (default 0.25).
    pub outer_weight: f64,
    /// `c1`, the count within `r1` beyond which no more is rewarded (default 1).
    pub inner_cap: usize,
    /// `c2`, the count within `r2` beyond which no more is rewarded (default 3).
    pub outer_cap: usize,
    /// Hard counts (default) or logistic ones.
    pub edge: Edge,
}

impl Default for TierSettings {
    fn default() -> Self {
        Self {
            inner_radius: 25.0,
            outer_radius: 100.0,
            inner_weight: 0.5,
            outer_weight: 0.25,
            inner_cap: 1,
            outer_cap: 3,
            edge: Edge::HARD,
        }
    }
}

/// The radius-tiers utility (eq. 11): the closest drone's proximity plus saturating
/// rewards for the number of drones within two radii.
///
/// # Math
///
/// ```text
/// d_j = |x - x^D_j|                               metres
/// n1  = Σ_j e(d_j; r1),   n2 = Σ_j e(d_j; r2)     e = 1[d <= r] or σ((r - d) / w)
/// U   = F(min_j d_j) + w1 min(n1, c1) + w2 min(n2, c2)        (eq. 11)
/// U(x, ∅) = F(+inf)   (= 0 for every built-in Kernel)
/// ```
///
/// A drone within `r1` is also within `r2` and counts in both tiers (the paper's "n2
/// drones within r2"). With hard edges the utility jumps by `w1` (`w2`) exactly when a
/// drone crosses `r1` (`r2`) while the tier is below its cap. See [`Edge`] for the
/// logistic counts.
///
/// # References
///
/// The paper, section III, eq. 11.
#[derive(Debug, Clone, Copy, PartialEq)]
#[doc(alias = "eq. 11")]
pub struct RadiusTiers<F = Kernel> {
    map: F,
    settings: TierSettings,
}

impl<F: DistanceMap> RadiusTiers<F> {
    /// The radius-tiers utility with distance map `F`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a negative or non-finite radius or weight;
    /// [`Error::InconsistentParameters`] for `r2 < r1`.
    pub fn new(map: F, settings: TierSettings) -> Result<Self> {
        let r1 = non_negative("inner radius r1", settings.inner_radius)?;
        let r2 = non_negative("outer radius r2", settings.outer_radius)?;
        non_negative("inner weight w1", settings.inner_weight)?;
        non_negative("outer weight w2", settings.outer_weight)?;
        if r2 < r1 {
            return Err(Error::InconsistentParameters {
                what: "radius tiers",
                first: "inner radius r1",
                first_value: r1,
                second: "outer radius r2",
                second_value: r2,
                reason: "r2 must not be smaller than r1",
            });
        }
        Ok(Self { map, settings })
    }

    /// The distance map `F`.
    pub fn map(&self) -> &F {
        &self.map
    }

    /// The parameters.
    pub fn settings(&self) -> &TierSettings {
        &self.settings
    }

    #[inline(always)]
    fn counts_term(&self, n1: f64, n2: f64) -> f64 {
        let s = &self.settings;
        s.inner_weight * n1.min(s.inner_cap as f64) + s.outer_weight * n2.min(s.outer_cap as f64)
    }
}

/// The logistic counts `σ((r1 - d)/w)` and `σ((r2 - d)/w)` of one drone at distance `d`,
/// with one `exp` and one division for both (`r1 <= r2`):
///
/// ```text
/// z_i = (d - r_i)/w,  Δ = (r2 - r1)/w >= 0,  e_i = e^{z_i},  e_2 = e_1 e^{-Δ}
/// P = (1 + e_1)(1 + e_2),  σ1 = (1 + e_2)/P,  σ2 = (1 + e_1)/P
/// ```
///
/// The one `exp` is taken at the argument nearer to 0 (`z_1` for `d <= (r1 + r2)/2`,
/// else `z_2`, each formed directly from `d`, clamped to `[-L, L]`, `L = 40`), so that
/// the count in its transition is as accurate as with its own `exp`; the other `e` is
/// derived by the factor `e^{-Δ}` (or `e^{Δ}`, capped at `1e200`; `e^{-Δ}` is flushed to
/// 0 below `1e-280`), where it is at most `e^{-Δ/2}` (or at least `e^{Δ/2}`) and its
/// rounding does not matter. The clamp keeps `e` in `[e^-40, e^40]`, so `P <= 1e235`
/// never overflows and no intermediate is subnormal (subnormal arithmetic is ~100 times
/// slower), and the `exp` needs no range checks.
///
/// Accuracy: a count is within a few ulps (relative) of its logistic where the nearer
/// argument is within `[-40, 40]`, and within `e^-40 ≈ 4.3e-18` (absolute) of it
/// everywhere: a count the clamp or the cap touches is below `4.3e-18` or within
/// `4.3e-18` of 1 (a count of order 1 enters the utility, whose own rounding is larger).
#[derive(Debug, Clone, Copy)]
pub(crate) struct LogisticPair {
    r1: f64,
    r2: f64,
    inv_width: f64,
    /// `(r1 + r2)/2`: where the `exp` switches from `z_1` to `z_2`.
    mid: f64,
    /// `e^{-Δ}` (0 below `1e-280`) and `e^{Δ}` (capped at `1e200`).
    factor: f64,
    inv_factor: f64,
}

/// The clamp `L` of [`LogisticPair`]'s `exp` argument: `e^-40 ≈ 4.3e-18` is below half
/// an ulp of 1, so a count the clamp touches is 0 or 1 to within `4.3e-18`.
pub(crate) const CLAMP: f64 = 40.0;

impl LogisticPair {
    pub(crate) fn new(r1: f64, r2: f64, width: f64) -> Self {
        let inv_width = 1.0 / width;
        let gap = (r2 - r1) * inv_width;
        let factor = (-gap).exp();
        Self {
            r1,
            r2,
            inv_width,
            mid: 0.5 * (r1 + r2),
            factor: if factor < 1e-280 { 0.0 } else { factor },
            inv_factor: gap.exp().min(1e200),
        }
    }

    /// `(1 + e_1, 1 + e_2)` at distance `d`.
    #[inline(always)]
    fn terms(&self, d: f64) -> (f64, f64) {
        let second = d > self.mid;
        let z = (d - if second { self.r2 } else { self.r1 }) * self.inv_width;
        let z = if z < -CLAMP { -CLAMP } else { z };
        let z = if z > CLAMP { CLAMP } else { z };
        let e = exp_in_range(z);
        // The multipliers `(m1, m2) = (e^Δ, 1)` (from `z_2`) or `(1, e^-Δ)` (from `z_1`),
        // as "base + (mask & step)" (two instructions each instead of a three-instruction
        // select): exact where it is 1 from `z_1` (`1 + 0`), and within an ulp of 1
        // otherwise (`e^-Δ + (1 - e^-Δ)`), which changes the count by at most an ulp.
        let m1 = 1.0 + if second { self.inv_factor - 1.0 } else { 0.0 };
        let m2 = self.factor + if second { 1.0 - self.factor } else { 0.0 };
        let (e1, e2) = (e * m1, e * m2);
        (1.0 + e1, 1.0 + e2)
    }

    /// `(σ((r1 - d)/w), σ((r2 - d)/w))`.
    #[inline(always)]
    pub(crate) fn counts(&self, d: f64) -> (f64, f64) {
        let (a, b) = self.terms(d);
        let z = 1.0 / (a * b);
        (b * z, a * z)
    }
}

/// Two logistic counts of one drone at distance `d` ([`LogisticPair`],
/// [`crate::area::AreaLogistic`]), with the squared distance beyond which both are
/// constant: where the nearest argument is clamped to `+40` the counts no longer depend
/// on `d` (the far-drone shortcut of [`add_logistic_counts`]).
pub(crate) trait TwoCounts {
    /// The two counts at distance `d`.
    fn counts(&self, d: f64) -> (f64, f64);
    /// A squared distance `q_far` such that every `q >= q_far` has the outermost
    /// argument `(sqrt(q) - r_outer)/w >= 40` (with a relative margin of `1e-9` over
    /// the rounding of `sqrt` and of the argument), so that its counts are exactly
    /// `counts(sqrt(q_far))`.
    fn far_squared(&self) -> f64;
}

impl TwoCounts for LogisticPair {
    #[inline(always)]
    fn counts(&self, d: f64) -> (f64, f64) {
        LogisticPair::counts(self, d)
    }
    fn far_squared(&self) -> f64 {
        far_squared(self.r2, 1.0 / self.inv_width)
    }
}

/// `((r + 40 w)(1 + 1e-9))²`: beyond it `(d - r)/w >= 40` whatever the rounding.
pub(crate) fn far_squared(r: f64, width: f64) -> f64 {
    let d = (r + CLAMP * width) * (1.0 + 1e-9);
    d * d
}

/// The smallest value, by eight running minima (a single chain of compares would wait on
/// its own latency at every element).
#[inline(always)]
fn min_of(values: &[f64]) -> f64 {
    let mut m = [f64::INFINITY; 8];
    let chunks = values.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (m, &v) in m.iter_mut().zip(c) {
            *m = if v < *m { v } else { *m };
        }
    }
    for (m, &v) in m.iter_mut().zip(rest) {
        *m = if v < *m { v } else { *m };
    }
    m.iter()
        .fold(f64::INFINITY, |a, &v| if v < a { v } else { a })
}

/// One drone's pass of the logistic utilities: `dmin[s] = min(dmin[s], qs[s])` and
/// `(n1[s], n2[s]) += counts(sqrt(qs[s]))`. When the drone is beyond `far_squared` in
/// every scenario (a drone far from the whole forecast), the pass adds the constant far
/// counts instead: the same numbers bit for bit (the argument is clamped there), without
/// a square root, an `exp` or a division per scenario. The test is one vectorised
/// minimum over `qs`; a finer (per-chunk) test cost 5-10% in the bench, where no drone
/// is far.
#[inline(always)]
pub(crate) fn add_logistic_counts<K: TwoCounts>(
    counts: &K,
    qs: &[f64],
    dmin: &mut [f64],
    n1: &mut [f64],
    n2: &mut [f64],
) {
    let n = qs.len();
    let (dmin, n1, n2) = (&mut dmin[..n], &mut n1[..n], &mut n2[..n]);
    let far = counts.far_squared();
    if min_of(qs) >= far {
        let (f1, f2) = counts.counts(far.sqrt());
        for (((&q, m), c1), c2) in qs.iter().zip(dmin).zip(n1).zip(n2) {
            *m = if q < *m { q } else { *m };
            *c1 += f1;
            *c2 += f2;
        }
    } else {
        for (((&q, m), c1), c2) in qs.iter().zip(dmin).zip(n1).zip(n2) {
            *m = if q < *m { q } else { *m };
            let (a, b) = counts.counts(q.sqrt());
            *c1 += a;
            *c2 += b;
        }
    }
}

impl<const D: usize, F: DistanceMap> Utility<D> for RadiusTiers<F> {
    fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64 {
        let s = &self.settings;
        let (mut dmin, mut n1, mut n2) = (f64::INFINITY, 0.0, 0.0);
        for p in drones {
            let q = (target - p).norm_squared();
            dmin = if q < dmin { q } else { dmin };
            match s.edge.0 {
                EdgeKind::Hard => {
                    n1 += s.edge.in_disc(q, s.inner_radius);
                    n2 += s.edge.in_disc(q, s.outer_radius);
                }
                EdgeKind::Logistic { width } => {
                    let (a, b) =
                        LogisticPair::new(s.inner_radius, s.outer_radius, width).counts(q.sqrt());
                    n1 += a;
                    n2 += b;
                }
            }
        }
        self.map.value_squared(dmin) + self.counts_term(n1, n2)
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
                let s = &self.settings;
                let n = batch.scenarios();
                let (r1, r2) = (s.inner_radius, s.outer_radius);
                let (w1, w2) = (weight * s.inner_weight, weight * s.outer_weight);
                let (c1, c2) = (s.inner_cap as f64, s.outer_cap as f64);
                let [dmin, n1, n2, qs] = scratch.buffers(n);
                let acc = &mut acc[..n];
                match s.edge.0 {
                    EdgeKind::Hard => {
                        // The minimum and both counts of a block stay in registers across the
                        // drones; the count term goes into `acc`, the minimum into `dmin`.
                        let kernel = HardCounts {
                            hi1: r1 * r1,
                            hi2: r2 * r2,
                            w1,
                            c1,
                            w2,
                            c2,
                        };
                        batch.accumulate_blocks(&kernel, dmin, acc);
                    }
                    EdgeKind::Logistic { width } => {
                        let (dmin, n1, n2, qs) =
                            (&mut dmin[..n], &mut n1[..n], &mut n2[..n], &mut qs[..n]);
                        dmin.fill(f64::INFINITY);
                        n1.fill(0.0);
                        n2.fill(0.0);
                        let pair = LogisticPair::new(r1, r2, width);
                        for j in 0..batch.drones().len() {
                            // The squared distances in a pass of their own, then the minimum and
                            // both counts in one loop over slices, which vectorises.
                            batch.squared_distances_into(j, qs);
                            add_logistic_counts(&pair, qs, dmin, n1, n2);
                        }
                        for ((a, &n1), &n2) in acc.iter_mut().zip(n1.iter()).zip(n2.iter()) {
                            *a += w1 * n1.min(c1) + w2 * n2.min(c2);
                        }
                    }
                }
                self.map.add_values_squared(&dmin[..n], weight, acc);
            },
        )
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::LogisticPair;

    /// `σ(z)` in plain `f64`, the oracle (of the area's one-exp counts too).
    pub(crate) fn sigma(z: f64) -> f64 {
        if z >= 0.0 {
            1.0 / (1.0 + (-z).exp())
        } else {
            let e = z.exp();
            e / (1.0 + e)
        }
    }

    #[test]
    fn one_exp_logistic_counts_match_two_logistics_everywhere() {
        // Radii far apart in widths (so e_1 is far beyond its cap where σ2 is still
        // 1/2), close together, equal; distances on, between and far beyond the radii.
        for &(r1, r2, w) in &[
            (0.0, 1000.0, 1.0),
            (25.0, 100.0, 2.0),
            (25.0, 100.0, 0.05),
            (50.0, 50.0, 3.0),
            (10.0, 10.5, 1e-3),
            (0.0, 1e6, 1e-2),
        ] {
            let pair = LogisticPair::new(r1, r2, w);
            let mut ds = vec![
                0.0,
                r1,
                r2,
                0.5 * (r1 + r2),
                r1 + w,
                r2 - w,
                r2 + 40.0 * w,
                1e9,
            ];
            ds.extend((0..200).map(|i| (r2 + 10.0 * w) * i as f64 / 200.0));
            for d in ds {
                let (a, b) = pair.counts(d);
                let (ea, eb) = (sigma((r1 - d) / w), sigma((r2 - d) / w));
                // A few ulps relative in the transition; 1e-15 absolute in the tails (a
                // count enters an O(1) utility, whose rounding is larger), where the
                // derived e carries the rounding of an argument of up to 345.
                for (got, want) in [(a, ea), (b, eb)] {
                    assert!(
                        (got - want).abs() <= 1e-14 * want + 1e-15,
                        "r1 = {r1}, r2 = {r2}, w = {w}, d = {d}: {got} vs {want}"
                    );
                }
            }
        }
    }
}

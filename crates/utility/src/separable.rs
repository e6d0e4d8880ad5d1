//! The per-drone decomposition of a utility, for searches that change one drone at a time.

use crate::area::AreaLogistic;
use crate::edge::{Edge, EdgeKind};
use crate::kernel::DistanceMap;
use crate::tiers::{LogisticPair, TwoCounts};
use crate::{AreaSettings, AreaSurveillance, ClosestDrone, RadiusTiers, TierSettings};

/// The most sum lanes a [`Separable`] utility may have.
pub const MAX_SUM_LANES: usize = 2;

/// A utility that decomposes over drones: each drone contributes, through its own squared
/// distance to the target only, one value to a *best* lane combined by maximum and up to
/// [`MAX_SUM_LANES`] values to *sum* lanes combined by addition; the utility is a
/// function of the combined lanes.
///
/// A search that changes one drone (a planner's best response, a hill-climb move) keeps
/// the other drones' combined lanes and adds the changed drone's: `O(1)` work per
/// scenario instead of `O(M)`, and no kernel evaluation for the drones that did not move.
/// [`crate::Utility::separable`] returns this view; all three built-in utilities have
/// one, a user's utility need not.
///
/// # Math
///
/// ```text
/// q_j = |x - x^D_j|²                                       square metres
/// b   = max_j f(q_j)        (b = f(+inf) for no drones)    the best lane
/// n_k = Σ_j c_k(q_j),  k = 1..K <= MAX_SUM_LANES           the sum lanes
/// U(x, {x^D_j}) = G(b, n_1, .., n_K)
/// ```
///
/// For the built-in utilities `f = F`, the distance map: `F` is strictly decreasing, so
/// `F(min_j d_j) = max_j F(d_j)`, and `G` adds the weighted, capped counts of eq. 11 (or
/// of the area utility) to `b`. Agrees with [`crate::Utility::instantaneous`] to rounding
/// (the counts are summed in drone order, and `F` is evaluated per drone instead of at
/// the minimum distance).
///
/// Every slice argument has `N` values per lane, `N` the length of `squared` or `best`;
/// `sums` holds lane `k` at `sums[k N .. (k + 1) N]`.
///
/// ```
/// use nalgebra::Vector2;
/// use utility::{Kernel, RadiusTiers, TierSettings, Utility};
/// let u = RadiusTiers::new(Kernel::gaussian(30.0)?, TierSettings::default())?;
/// let lanes = Utility::<2>::separable(&u).expect("the built-in utilities decompose");
/// let k = lanes.sum_lanes();
/// // Two drones at 10 m and 60 m from the target, one scenario.
/// let (mut b, mut n) = ([lanes.empty_best()], vec![0.0; k]);
/// for q in [100.0, 3600.0] {
///     let (mut bj, mut nj) = ([0.0], vec![0.0; k]);
///     lanes.lanes_into(&[q], &mut bj, &mut nj);
///     b[0] = b[0].max(bj[0]);
///     n.iter_mut().zip(&nj).for_each(|(a, x)| *a += x);
/// }
/// let mut value = [0.0];
/// lanes.finish_into(&b, &n, 1.0, &mut value);
/// let target = Vector2::zeros();
/// let drones = [Vector2::new(10.0, 0.0), Vector2::new(0.0, 60.0)];
/// assert!((value[0] - u.instantaneous(&target, &drones)).abs() < 1e-15);
/// # Ok::<(), utility::Error>(())
/// ```
pub trait Separable<const D: usize> {
    /// The number `K` of sum lanes, at most [`MAX_SUM_LANES`].
    fn sum_lanes(&self) -> usize;

    /// `f(+inf)`: the best lane of an empty drone set (the identity of the maximum, as
    /// `f` is decreasing).
    fn empty_best(&self) -> f64;

    /// One drone's lanes at the squared distances `squared[s]`: `best[s] = f(q_s)` and
    /// `sums[k N + s] = c_k(q_s)`.
    ///
    /// # Panics
    ///
    /// If `best` is shorter than `N = squared.len()` or `sums` shorter than `K N`.
    fn lanes_into(&self, squared: &[f64], best: &mut [f64], sums: &mut [f64]);

    /// `acc[s] += weight * G(best[s], sums[s], sums[N + s], ..)` for `s = 0..N`, `N =
    /// best.len()`.
    ///
    /// # Panics
    ///
    /// If `acc` is shorter than `N` or `sums` shorter than `K N`.
    fn finish_into(&self, best: &[f64], sums: &[f64], weight: f64, acc: &mut [f64]);

    /// `acc[s] += weight * G` of the combination of two lane blocks `a` and `b` (each the
    /// best lane then the `K` sum lanes, `N = acc.len()` values per lane): the best lanes
    /// combined by maximum, the sum lanes by addition, then finished as by
    /// [`Separable::finish_into`]. The planner's step "one moved drone plus the rest".
    ///
    /// The provided version combines blocks of 64 scenarios on the stack and calls
    /// `finish_into` on them (no allocation); the built-in utilities fuse the two.
    ///
    /// # Panics
    ///
    /// If `a` or `b` is shorter than `(1 + K) N`.
    // The scenario index addresses two blocks at an offset.
    #[allow(clippy::needless_range_loop)]
    fn finish_combined_into(&self, a: &[f64], b: &[f64], weight: f64, acc: &mut [f64]) {
        crate::simd::vectorized(
            #[inline(always)]
            || {
                const CHUNK: usize = 64;
                let (n, k) = (acc.len(), self.sum_lanes());
                let mut best = [0.0; CHUNK];
                let mut sums = [0.0; CHUNK * MAX_SUM_LANES];
                let mut start = 0;
                while start < n {
                    let len = CHUNK.min(n - start);
                    for s in 0..len {
                        let (x, y) = (a[start + s], b[start + s]);
                        best[s] = if y > x { y } else { x };
                    }
                    for lane in 0..k.min(MAX_SUM_LANES) {
                        let off = (1 + lane) * n + start;
                        for s in 0..len {
                            sums[lane * len + s] = a[off + s] + b[off + s];
                        }
                    }
                    self.finish_into(
                        &best[..len],
                        &sums[..k.min(MAX_SUM_LANES) * len],
                        weight,
                        &mut acc[start..start + len],
                    );
                    start += len;
                }
            },
        )
    }
}

impl<const D: usize, F: DistanceMap> Separable<D> for ClosestDrone<F> {
    fn sum_lanes(&self) -> usize {
        0
    }

    fn empty_best(&self) -> f64 {
        self.map.value_squared(f64::INFINITY)
    }

    fn lanes_into(&self, squared: &[f64], best: &mut [f64], _sums: &mut [f64]) {
        crate::simd::vectorized(
            #[inline(always)]
            || {
                self.map.values_squared_into(squared, best);
            },
        )
    }

    fn finish_into(&self, best: &[f64], _sums: &[f64], weight: f64, acc: &mut [f64]) {
        crate::simd::vectorized(
            #[inline(always)]
            || {
                for (a, &b) in acc[..best.len()].iter_mut().zip(best) {
                    *a += weight * b;
                }
            },
        )
    }

    fn finish_combined_into(&self, a: &[f64], b: &[f64], weight: f64, acc: &mut [f64]) {
        crate::simd::vectorized(
            #[inline(always)]
            || {
                let n = acc.len();
                for ((o, &x), &y) in acc.iter_mut().zip(&a[..n]).zip(&b[..n]) {
                    *o += weight * if y > x { y } else { x };
                }
            },
        )
    }
}

/// `min(x, c)` for the finite counts and caps here (one `minpd`, without `f64::min`'s
/// NaN handling).
#[inline(always)]
fn cap(x: f64, c: f64) -> f64 {
    if x < c { x } else { c }
}

/// [`finish_two_counts`] of the combination of the blocks `a` and `b`, in one pass.
#[inline(always)]
// One index addresses six lanes and the output.
#[allow(clippy::needless_range_loop)]
fn finish_two_counts_combined(
    a: &[f64],
    b: &[f64],
    weight: f64,
    (w1, c1, w2, c2): (f64, f64, f64, f64),
    acc: &mut [f64],
) {
    crate::simd::vectorized(
        #[inline(always)]
        || {
            let n = acc.len();
            let (ab, a1, a2) = (&a[..n], &a[n..2 * n], &a[2 * n..3 * n]);
            let (bb, b1, b2) = (&b[..n], &b[n..2 * n], &b[2 * n..3 * n]);
            let (w1, w2) = (weight * w1, weight * w2);
            for s in 0..n {
                let (x, y) = (ab[s], bb[s]);
                let best = if y > x { y } else { x };
                let (n1, n2) = (a1[s] + b1[s], a2[s] + b2[s]);
                acc[s] = (acc[s] + weight * best) + (w1 * cap(n1, c1) + w2 * cap(n2, c2));
            }
        },
    )
}

/// `acc[s] += weight (b_s + w1 min(n1_s, c1) + w2 min(n2_s, c2))`, the `G` of both
/// count utilities.
#[inline(always)]
fn finish_two_counts(
    best: &[f64],
    sums: &[f64],
    weight: f64,
    (w1, c1, w2, c2): (f64, f64, f64, f64),
    acc: &mut [f64],
) {
    crate::simd::vectorized(
        #[inline(always)]
        || {
            let n = best.len();
            let (n1, n2) = (&sums[..n], &sums[n..2 * n]);
            let (w1, w2) = (weight * w1, weight * w2);
            for (((a, &b), &x), &y) in acc[..n].iter_mut().zip(best).zip(n1).zip(n2) {
                // The order of the additions of the utilities' `accumulate`.
                *a = (*a + weight * b) + (w1 * cap(x, c1) + w2 * cap(y, c2));
            }
        },
    )
}

/// The logistic sum lanes of one drone: `(a[s], b[s]) = counts(sqrt(squared[s]))`.
#[inline(always)]
fn logistic_lanes<K: TwoCounts>(counts: &K, squared: &[f64], a: &mut [f64], b: &mut [f64]) {
    for ((&q, a), b) in squared.iter().zip(a.iter_mut()).zip(b.iter_mut()) {
        (*a, *b) = counts.counts(q.sqrt());
    }
}

/// The weights and caps `(w1, c1, w2, c2)` of the tier counts.
fn tier_params(s: &TierSettings) -> (f64, f64, f64, f64) {
    (
        s.inner_weight,
        s.inner_cap as f64,
        s.outer_weight,
        s.outer_cap as f64,
    )
}

/// The weights and caps `(w_c, 1, w_b, c_b)` of the area counts.
fn area_params(s: &AreaSettings) -> (f64, f64, f64, f64) {
    (s.close_weight, 1.0, s.band_weight, s.band_cap as f64)
}

impl<const D: usize, F: DistanceMap> Separable<D> for RadiusTiers<F> {
    fn sum_lanes(&self) -> usize {
        2
    }

    fn empty_best(&self) -> f64 {
        self.map().value_squared(f64::INFINITY)
    }

    fn lanes_into(&self, squared: &[f64], best: &mut [f64], sums: &mut [f64]) {
        crate::simd::vectorized(
            #[inline(always)]
            || {
                let n = squared.len();
                let s = self.settings();
                self.map().values_squared_into(squared, best);
                let (n1, rest) = sums.split_at_mut(n);
                let n2 = &mut rest[..n];
                let (r1, r2) = (s.inner_radius, s.outer_radius);
                match s.edge.0 {
                    EdgeKind::Hard => {
                        let (r1sq, r2sq) = (r1 * r1, r2 * r2);
                        for ((&q, a), b) in squared.iter().zip(n1.iter_mut()).zip(n2.iter_mut()) {
                            *a = if q <= r1sq { 1.0 } else { 0.0 };
                            *b = if q <= r2sq { 1.0 } else { 0.0 };
                        }
                    }
                    EdgeKind::Logistic { width } => {
                        logistic_lanes(&LogisticPair::new(r1, r2, width), squared, n1, n2);
                    }
                }
            },
        )
    }

    fn finish_into(&self, best: &[f64], sums: &[f64], weight: f64, acc: &mut [f64]) {
        let params = tier_params(self.settings());
        finish_two_counts(best, sums, weight, params, acc);
    }

    fn finish_combined_into(&self, a: &[f64], b: &[f64], weight: f64, acc: &mut [f64]) {
        let params = tier_params(self.settings());
        finish_two_counts_combined(a, b, weight, params, acc);
    }
}

impl<const D: usize, F: DistanceMap> Separable<D> for AreaSurveillance<F> {
    fn sum_lanes(&self) -> usize {
        2
    }

    fn empty_best(&self) -> f64 {
        self.map().value_squared(f64::INFINITY)
    }

    fn lanes_into(&self, squared: &[f64], best: &mut [f64], sums: &mut [f64]) {
        crate::simd::vectorized(
            #[inline(always)]
            || {
                let n = squared.len();
                let s = self.settings();
                let (inner, outer) = self.band();
                self.map().values_squared_into(squared, best);
                let (nc, rest) = sums.split_at_mut(n);
                let nb = &mut rest[..n];
                let rc = s.close_radius;
                match s.edge {
                    Edge(EdgeKind::Hard) => {
                        let (rc2, a2, b2) = (rc * rc, inner * inner, outer * outer);
                        for ((&q, c), b) in squared.iter().zip(nc.iter_mut()).zip(nb.iter_mut()) {
                            *c = if q <= rc2 { 1.0 } else { 0.0 };
                            *b = if q >= a2 && q <= b2 { 1.0 } else { 0.0 };
                        }
                    }
                    Edge(EdgeKind::Logistic { width }) => {
                        // The counts of `instantaneous`: one exp and one division for both.
                        let counts = AreaLogistic::new(rc, inner, outer, width);
                        logistic_lanes(&counts, squared, nc, nb);
                    }
                }
            },
        )
    }

    fn finish_into(&self, best: &[f64], sums: &[f64], weight: f64, acc: &mut [f64]) {
        let params = area_params(self.settings());
        finish_two_counts(best, sums, weight, params, acc);
    }

    fn finish_combined_into(&self, a: &[f64], b: &[f64], weight: f64, acc: &mut [f64]) {
        let params = area_params(self.settings());
        finish_two_counts_combined(a, b, weight, params, acc);
    }
}

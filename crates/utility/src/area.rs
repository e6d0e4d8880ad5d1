//! The area-surveillance utility: one drone very close to the target, others in a band
//! around a stand-off radius.

use crate::edge::{Edge, EdgeKind};
use crate::error::{Error, Result, non_negative, positive};
use crate::kernel::{DistanceMap, Kernel};
use crate::math::exp_in_range;
use crate::tiers::{CLAMP, TwoCounts, add_logistic_counts, far_squared};
use crate::traits::{Position, Scratch, StepBatch, Utility};

/// The parameters of [`AreaSurveillance`], validated by [`AreaSurveillance::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaSettings {
    /// `r_c`, metres: a drone within it is "very close" (default 25 m).
    pub close_radius: f64,
    /// `w_c >= 0`, the reward for having at least one drone within `r_c` (default 1).
    pub close_weight: f64,
    /// `r_s`, metres: the stand-off radius the band is centred on (default 150 m).
    pub standoff_radius: f64,
    /// `δ > 0`, metres: the band is `r_s - δ <= d <= r_s + δ` (default 50 m); it must lie
    /// strictly outside the close disc, `r_s - δ > r_c`.
    pub band_half_width: f64,
    /// `w_b >= 0`, the reward of each drone in the band (default 0.5).
    pub band_weight: f64,
    /// `c_b`, the band count beyond which no more is rewarded (default 2).
    pub band_cap: usize,
    /// Hard counts (default) or logistic ones.
    pub edge: Edge,
}

impl Default for AreaSettings {
    fn default() -> Self {
        Self {
            close_radius: 25.0,
            close_weight: 1.0,
            standoff_radius: 150.0,
            band_half_width: 50.0,
            band_weight: 0.5,
            band_cap: 2,
            edge: Edge::HARD,
        }
    }
}

/// The area-surveillance utility (the paper's third utility, same form as eq. 11 with a
/// different reward): one drone very close to the target and one or more in a band at a
/// stand-off distance are both rewarded, so the swarm watches the target and its
/// surroundings.
///
/// # Math
///
/// ```text
/// d_j = |x - x^D_j|                                           metres
/// n_c = Σ_j e(d_j; r_c)                  e = 1[d <= r]  or  σ((r - d) / w)
/// n_b = Σ_j b(d_j; r_s - δ, r_s + δ)     b = 1[a <= d <= b]  or  σ((d - a)/w) σ((b - d)/w)
/// U   = F(min_j d_j) + w_c min(n_c, 1) + w_b min(n_b, c_b)
/// U(x, ∅) = F(+inf)   (= 0 for every built-in Kernel)
/// ```
///
/// Because the band lies strictly outside the close disc (`r_s - δ > r_c`, checked), with hard
/// edges no drone is rewarded twice: the best value `F(0) + w_c + w_b c_b` needs
/// `1 + c_b` drones.
///
/// # References
///
/// The paper, section III (the third utility).
///
/// # Area by bearing (optional)
///
/// With [`AreaSurveillance::with_bearing_sectors`]`(N)` the band term rewards drones
/// spread in bearing around the target, not only at the right distance: each band drone
/// covers the arc of bearings of width `w = 2π/N` centred on its own bearing from the
/// target, and the band count `n_b` becomes the covered angle in units of `w`:
///
/// ```text
/// β_j = atan2(y_j - y, x_j - x)               (the plane of the first two axes)
/// m_b = |∪_{j in band} [β_j - w/2, β_j + w/2]| / w  =  Σ_k min(g_k, w) / w
/// U   = F(min_j d_j) + w_c min(n_c, 1) + w_b min(m_b, c_b)
/// ```
///
/// with `g_k` the circular gaps between consecutive sorted bearings of the band drones
/// (one drone: `g = 2π`). Two drones on one spot count once, `m_b <= N`, and `m_b = n_b`
/// when the band drones are at least `w` apart; in between `m_b` grows linearly with
/// their spread, so a local search is led towards spreading them. No fixed sectors: it
/// is invariant to rotations about the target. Hard edges only (band membership by
/// distance). Without the option the utility is the paper's, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaSurveillance<F = Kernel> {
    map: F,
    settings: AreaSettings,
    /// `N` of the area-by-bearing option; `None`: the paper's band count.
    bearing_sectors: Option<usize>,
}

impl<F: DistanceMap> AreaSurveillance<F> {
    /// The area-surveillance utility with distance map `F`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a negative or non-finite radius or weight, or a
    /// band half-width that is not positive; [`Error::InconsistentParameters`] when the
    /// band reaches into or touches the close disc (`r_s - δ <= r_c`: a drone at exactly
    /// `r_c` would be rewarded twice).
    pub fn new(map: F, settings: AreaSettings) -> Result<Self> {
        let rc = non_negative("close radius", settings.close_radius)?;
        non_negative("close weight", settings.close_weight)?;
        let rs = non_negative("stand-off radius", settings.standoff_radius)?;
        let delta = positive("band half-width", settings.band_half_width)?;
        non_negative("band weight", settings.band_weight)?;
        if rs - delta <= rc {
            return Err(Error::InconsistentParameters {
                what: "area surveillance",
                first: "close radius",
                first_value: rc,
                second: "inner band edge (stand-off radius - half-width)",
                second_value: rs - delta,
                reason: "the band must lie strictly outside the close disc",
            });
        }
        Ok(Self {
            map,
            settings,
            bearing_sectors: None,
        })
    }

    /// The area-by-bearing option: the band drones count by the angle their bearings
    /// from the target cover, arcs of `2π / sectors` each (see the type's documentation).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `sectors = 0`; [`Error::InconsistentParameters`]
    /// with logistic edges (the bearing count is defined for hard band membership).
    pub fn with_bearing_sectors(mut self, sectors: usize) -> Result<Self> {
        if sectors == 0 {
            return Err(Error::InvalidParameter {
                name: "bearing sectors",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if let EdgeKind::Logistic { width } = self.settings.edge.0 {
            return Err(Error::InconsistentParameters {
                what: "area surveillance by bearing",
                first: "bearing sectors",
                first_value: sectors as f64,
                second: "logistic edge width",
                second_value: width,
                reason: "the bearing count needs hard edges",
            });
        }
        self.bearing_sectors = Some(sectors);
        Ok(self)
    }

    /// `N` of the area-by-bearing option, `None` without it.
    pub fn bearing_sectors(&self) -> Option<usize> {
        self.bearing_sectors
    }

    /// The distance map `F`.
    pub fn map(&self) -> &F {
        &self.map
    }

    /// The parameters.
    pub fn settings(&self) -> &AreaSettings {
        &self.settings
    }

    /// The band `(inner, outer) = (standoff - half width, standoff + half width)`.
    pub(crate) fn band(&self) -> (f64, f64) {
        let s = &self.settings;
        (
            s.standoff_radius - s.band_half_width,
            s.standoff_radius + s.band_half_width,
        )
    }
}

impl<const D: usize, F: DistanceMap> Utility<D> for AreaSurveillance<F> {
    fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64 {
        let s = &self.settings;
        let (inner, outer) = self.band();
        if let Some(sectors) = self.bearing_sectors {
            return by_bearing(self, sectors, target, drones);
        }
        let (mut dmin, mut nc, mut nb) = (f64::INFINITY, 0.0, 0.0);
        match s.edge.0 {
            EdgeKind::Hard => {
                for p in drones {
                    let q = (target - p).norm_squared();
                    dmin = if q < dmin { q } else { dmin };
                    nc += s.edge.in_disc(q, s.close_radius);
                    nb += s.edge.in_band(q, inner, outer);
                }
            }
            EdgeKind::Logistic { width } => {
                // The vectorised kernel's formulas (one exp for the band's two edges).
                let counts = AreaLogistic::new(s.close_radius, inner, outer, width);
                for p in drones {
                    let q = (target - p).norm_squared();
                    dmin = if q < dmin { q } else { dmin };
                    let (c, b) = counts.counts(q.sqrt());
                    nc += c;
                    nb += b;
                }
            }
        }
        self.map.value_squared(dmin)
            + s.close_weight * nc.min(1.0)
            + s.band_weight * nb.min(s.band_cap as f64)
    }

    fn separable(&self) -> Option<&dyn crate::Separable<D>> {
        // The bearing count couples the drones: no per-drone decomposition.
        match self.bearing_sectors {
            None => Some(self),
            Some(_) => None,
        }
    }

    fn accumulate(
        &self,
        batch: &StepBatch<'_, D>,
        weight: f64,
        acc: &mut [f64],
        scratch: &mut Scratch<D>,
    ) {
        if self.bearing_sectors.is_some() {
            // Per scenario, as the trait's provided version.
            let m = batch.drones().len();
            let drones = scratch.drones(m);
            for (s, a) in acc[..batch.scenarios()].iter_mut().enumerate() {
                for (j, d) in drones.iter_mut().enumerate() {
                    *d = batch.drone(j, s);
                }
                *a += weight * self.instantaneous(&batch.target(s), drones);
            }
            return;
        }
        crate::simd::vectorized(
            #[inline(always)]
            || {
                let s = &self.settings;
                let n = batch.scenarios();
                let (inner, outer) = self.band();
                let rc = s.close_radius;
                let (wc, wb) = (weight * s.close_weight, weight * s.band_weight);
                let cb = s.band_cap as f64;
                let [dmin, nc, nb, qs] = scratch.buffers(n);
                let acc = &mut acc[..n];
                match s.edge.0 {
                    EdgeKind::Hard => {
                        // One fused pass per drone over the scenarios (the register-blocked
                        // kernel of the tiers does not vectorise with the band's third compare);
                        // the first drone overwrites the buffers (no fill pass).
                        let (dmin, nc, nb) = (&mut dmin[..n], &mut nc[..n], &mut nb[..n]);
                        let (rc2, a2, b2) = (rc * rc, inner * inner, outer * outer);
                        if batch.drones().is_empty() {
                            dmin.fill(f64::INFINITY);
                            nc.fill(0.0);
                            nb.fill(0.0);
                        }
                        for j in 0..batch.drones().len() {
                            if j == 0 {
                                batch.for_each_squared_distance(j, |i, q| {
                                    dmin[i] = q;
                                    nc[i] = if q <= rc2 { 1.0 } else { 0.0 };
                                    nb[i] = if q >= a2 && q <= b2 { 1.0 } else { 0.0 };
                                });
                            } else {
                                batch.for_each_squared_distance(j, |i, q| {
                                    let d = dmin[i];
                                    dmin[i] = if q < d { q } else { d };
                                    nc[i] += if q <= rc2 { 1.0 } else { 0.0 };
                                    nb[i] += if q >= a2 && q <= b2 { 1.0 } else { 0.0 };
                                });
                            }
                        }
                        for ((a, &nc), &nb) in acc.iter_mut().zip(nc.iter()).zip(nb.iter()) {
                            *a += wc * nc.min(1.0) + wb * nb.min(cb);
                        }
                    }
                    EdgeKind::Logistic { width } => {
                        let (dmin, nc, nb, qs) =
                            (&mut dmin[..n], &mut nc[..n], &mut nb[..n], &mut qs[..n]);
                        dmin.fill(f64::INFINITY);
                        nc.fill(0.0);
                        nb.fill(0.0);
                        let counts = AreaLogistic::new(rc, inner, outer, width);
                        for j in 0..batch.drones().len() {
                            // The squared distances in a pass of their own, then the minimum and
                            // both counts in one loop over slices, which vectorises.
                            batch.squared_distances_into(j, qs);
                            add_logistic_counts(&counts, qs, dmin, nc, nb);
                        }
                        for ((a, &nc), &nb) in acc.iter_mut().zip(nc.iter()).zip(nb.iter()) {
                            *a += wc * nc.min(1.0) + wb * nb.min(cb);
                        }
                    }
                }
                self.map.add_values_squared(&dmin[..n], weight, acc);
            },
        )
    }
}

/// The area utility with the bearing coverage `m_b` (hard edges).
fn by_bearing<F: DistanceMap, const D: usize>(
    u: &AreaSurveillance<F>,
    sectors: usize,
    target: &Position<D>,
    drones: &[Position<D>],
) -> f64 {
    let s = &u.settings;
    let (inner, outer) = u.band();
    let (mut dmin, mut nc) = (f64::INFINITY, 0.0);
    // Small swarms on the stack; the bearings of the band drones only.
    let mut small = [0.0f64; 32];
    let mut large = Vec::new();
    let mut nb = 0usize;
    for p in drones {
        let r = p - target;
        let q = r.norm_squared();
        dmin = if q < dmin { q } else { dmin };
        nc += s.edge.in_disc(q, s.close_radius);
        if s.edge.in_band(q, inner, outer) > 0.0 {
            let y = if D >= 2 { r[1] } else { 0.0 };
            let x = if D >= 1 { r[0] } else { 0.0 };
            let b = y.atan2(x);
            if nb < small.len() {
                small[nb] = b;
            } else {
                if large.is_empty() {
                    large.extend_from_slice(&small);
                }
                large.push(b);
            }
            nb += 1;
        }
    }
    let bearings = if nb <= small.len() {
        &mut small[..nb]
    } else {
        &mut large[..]
    };
    let mb = bearing_coverage(bearings, std::f64::consts::TAU / sectors as f64);
    u.map.value_squared(dmin)
        + s.close_weight * nc.min(1.0)
        + s.band_weight * mb.min(s.band_cap as f64)
}

/// The angle covered by arcs of width `width` (radians, `0 < width <= 2π`) centred on
/// `bearings` (radians, any range), in units of `width`: `Σ_k min(g_k, width) / width`
/// over the circular gaps `g_k` between consecutive sorted bearings (one bearing: 1;
/// none: 0). Sorts `bearings` in place.
///
/// # Math
///
/// On the circle, the union of the arcs is the disjoint union over `k` of the part of
/// arc `k` before the next arc starts: `min(g_k, width)` each.
pub fn bearing_coverage(bearings: &mut [f64], width: f64) -> f64 {
    let n = bearings.len();
    if n == 0 {
        return 0.0;
    }
    let tau = std::f64::consts::TAU;
    let width = width.min(tau);
    for b in bearings.iter_mut() {
        *b = b.rem_euclid(tau);
    }
    bearings.sort_by(f64::total_cmp);
    let mut covered = 0.0;
    for k in 0..n {
        let gap = if k + 1 < n {
            bearings[k + 1] - bearings[k]
        } else {
            bearings[0] + tau - bearings[k]
        };
        covered += gap.min(width);
    }
    covered / width
}

/// The logistic counts of the area utility for one drone at distance `d`: the close disc
/// `σ((r_c - d)/w)` and the band `σ((d - a)/w) σ((b - d)/w)` (`r_c < a < b`), with one
/// `exp` and one division for both.
///
/// # Math
///
/// ```text
/// e_x = e^{(d - x)/w}  for x = r_c, a, b
/// P = (1 + e_c)(1 + e_a)(1 + e_b),  disc = (1 + e_a)(1 + e_b)/P,  band = e_a (1 + e_c)/P
/// ```
///
/// As in [`LogisticPair`]: the `exp` is taken at the radius nearest to `d` (regions
/// split at the midpoints `(r_c + a)/2`, `(a + b)/2`), its argument clamped to `[-40,
/// 40]`; the other two `e` are derived by the factors `e^{±(x - y)/w}` (those above 1
/// capped at `1e100`, those below flushed to 0 under `1e-280`), where they are at most
/// `e^{-gap/2}` or at least `e^{gap/2}` and their rounding does not matter. Then `P <=
/// 1e253` cannot overflow and nothing is subnormal. Each count is within a few ulps
/// (relative) of its logistic form where the nearest argument is within `[-40, 40]`,
/// and within `4.3e-18` (absolute) of it everywhere.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AreaLogistic {
    radii: [f64; 3],
    inv_width: f64,
    /// `(r_c + a)/2` and `(a + b)/2`.
    mids: [f64; 2],
    /// The multipliers of `(e_c, e_a, e_b)` from the `exp` at `r_c`, at `a`, at `b`.
    from: [[f64; 3]; 3],
}

impl TwoCounts for AreaLogistic {
    #[inline(always)]
    fn counts(&self, d: f64) -> (f64, f64) {
        AreaLogistic::counts(self, d)
    }
    fn far_squared(&self) -> f64 {
        far_squared(self.radii[2], 1.0 / self.inv_width)
    }
}

impl AreaLogistic {
    pub(crate) fn new(close: f64, inner: f64, outer: f64, width: f64) -> Self {
        let inv_width = 1.0 / width;
        let radii = [close, inner, outer];
        // e_x = e_y e^{(y - x)/w}: from the exp at y, the factor of e_x.
        let factor = |y: f64, x: f64| {
            let f = ((y - x) * inv_width).exp();
            if f < 1e-280 { 0.0 } else { f.min(1e100) }
        };
        let from = radii.map(|y| radii.map(|x| if x == y { 1.0 } else { factor(y, x) }));
        Self {
            radii,
            inv_width,
            mids: [0.5 * (close + inner), 0.5 * (inner + outer)],
            from,
        }
    }

    /// `(disc, band)` at distance `d`.
    #[inline(always)]
    pub(crate) fn counts(&self, d: f64) -> (f64, f64) {
        let (s1, s2) = (d > self.mids[0], d > self.mids[1]);
        let [rc, ra, rb] = self.radii;
        let r = if s2 {
            rb
        } else if s1 {
            ra
        } else {
            rc
        };
        let z = (d - r) * self.inv_width;
        let z = if z < -CLAMP { -CLAMP } else { z };
        let z = if z > CLAMP { CLAMP } else { z };
        let e = exp_in_range(z);
        // The multipliers as "base + (mask & step)" (two instructions each instead of a
        // select): within an ulp of the table's entry, exact where it is the 1 of the
        // exp at r_c.
        let [fc, fa, fb] = self.from;
        let m = |k: usize| {
            fc[k] + if s1 { fa[k] - fc[k] } else { 0.0 } + if s2 { fb[k] - fa[k] } else { 0.0 }
        };
        let (ec, ea, eb) = (e * m(0), e * m(1), e * m(2));
        let (ac, ab) = (1.0 + ec, (1.0 + ea) * (1.0 + eb));
        let inv = 1.0 / (ac * ab);
        (ab * inv, ea * ac * inv)
    }
}

#[cfg(test)]
mod tests {
    use super::AreaLogistic;
    use crate::tiers::tests::sigma;

    #[test]
    fn one_exp_area_counts_match_three_logistics_everywhere() {
        // Gaps far apart in widths (factors capped or flushed), close together, and the
        // default settings; distances on, between and far beyond the radii.
        for &(rc, a, b, w) in &[
            (25.0, 100.0, 200.0, 2.0),
            (25.0, 100.0, 200.0, 50.0),
            (0.0, 1000.0, 3000.0, 1.0),
            (0.0, 1e-3, 2e-3, 1e-3),
            (10.0, 10.5, 11.0, 0.1),
            (0.0, 1e5, 1e6, 1e-2),
            (1.0, 500.0, 501.0, 0.5),
        ] {
            let u = AreaLogistic::new(rc, a, b, w);
            let mut ds = vec![0.0, rc, a, b, 0.5 * (rc + a), 0.5 * (a + b), rc + w, b - w];
            ds.extend([b + 40.0 * w, b + 100.0 * w, 1e9, a - 40.0 * w, a + 40.0 * w]);
            ds.extend((0..400).map(|i| (b + 50.0 * w) * i as f64 / 400.0));
            ds.extend((0..200).map(|i| rc + (i as f64 - 100.0) * w / 7.0));
            for d in ds.into_iter().filter(|d| *d >= 0.0) {
                let (disc, band) = u.counts(d);
                let want_disc = sigma((rc - d) / w);
                let want_band = sigma((d - a) / w) * sigma((b - d) / w);
                // As for the tiers' pair: a few ulps relative in the transitions, 1e-15
                // absolute in the tails (where the clamp leaves at most 4.3e-18).
                for (got, want) in [(disc, want_disc), (band, want_band)] {
                    assert!(
                        (got - want).abs() <= 1e-14 * want + 1e-15,
                        "rc = {rc}, a = {a}, b = {b}, w = {w}, d = {d}: {got} vs {want}"
                    );
                }
            }
        }
    }
}

//! The area-surveillance utility: one drone very close to the target, others in a band
//! around a stand-off radius.

use crate::edge::{Edge, EdgeKind};
use crate::error::{Error, Result, non_negative, positive};
use crate::kernel::{DistanceMap, Kernel};
use crate::math::logistic;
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
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaSurveillance<F = Kernel> {
    map: F,
    settings: AreaSettings,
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
        Ok(Self { map, settings })
    }

    /// The distance map `F`.
    pub fn map(&self) -> &F {
        &self.map
    }

    /// The parameters.
    pub fn settings(&self) -> &AreaSettings {
        &self.settings
    }

    fn band(&self) -> (f64, f64) {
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
        let (mut dmin, mut nc, mut nb) = (f64::INFINITY, 0.0, 0.0);
        for p in drones {
            let q = (target - p).norm_squared();
            dmin = if q < dmin { q } else { dmin };
            nc += s.edge.in_disc(q, s.close_radius);
            nb += s.edge.in_band(q, inner, outer);
        }
        self.map.value_squared(dmin)
            + s.close_weight * nc.min(1.0)
            + s.band_weight * nb.min(s.band_cap as f64)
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
        let s = &self.settings;
        let (inner, outer) = self.band();
        let n = batch.scenarios();
        let [dmin, nc, nb, qs] = scratch.buffers(n);
        let (dmin, nc, nb, qs) = (&mut dmin[..n], &mut nc[..n], &mut nb[..n], &mut qs[..n]);
        if batch.drones().is_empty() || s.edge != Edge::HARD {
            dmin.fill(f64::INFINITY);
            nc.fill(0.0);
            nb.fill(0.0);
        }
        let rc = s.close_radius;
        for j in 0..batch.drones().len() {
            // One fused pass per drone; the edge is matched outside the loop.
            match s.edge.0 {
                EdgeKind::Hard => {
                    let (rc2, a2, b2) = (rc * rc, inner * inner, outer * outer);
                    if j == 0 {
                        // The first drone overwrites the fills (fewer memory passes).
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
                EdgeKind::Logistic { width } => {
                    // The fused pass keeps the minimum and the squared distances; the
                    // logistic counts then run in a loop of their own, which vectorises.
                    batch.for_each_squared_distance(j, |i, q| {
                        let d = dmin[i];
                        dmin[i] = if q < d { q } else { d };
                        qs[i] = q;
                    });
                    for ((&q, c), b) in qs.iter().zip(nc.iter_mut()).zip(nb.iter_mut()) {
                        let dist = q.sqrt();
                        *c += logistic((rc - dist) / width);
                        *b += logistic((dist - inner) / width) * logistic((outer - dist) / width);
                    }
                }
            }
        }
        let acc = &mut acc[..n];
        self.map.add_values_squared(dmin, weight, acc);
        let (wc, wb) = (weight * s.close_weight, weight * s.band_weight);
        let cb = s.band_cap as f64;
        for ((a, &nc), &nb) in acc.iter_mut().zip(nc.iter()).zip(nb.iter()) {
            *a += wc * nc.min(1.0) + wb * nb.min(cb);
        }
    }
}

//! The information utility: the expected reduction of the target's position
//! uncertainty that the drones' own sensors bring, and the weighted sum that combines
//! it with the paper's utilities.

use nalgebra::SMatrix;
use track_core::{Fix, Gaussian, KalmanFilter, SmallCholesky};

use crate::error::{Error, Result};
use crate::info_block::{self, Group, Grouping, Log};
use crate::looks::DroneLooks;
use crate::traits::{Discount, Position, Scratch, StepBatch, Strategy, Utility};

/// The most drones with a sensor an [`InformationUtility`] takes: its expectation over
/// detections enumerates the `2^J` subsets of the drones that can see the target.
pub const MAX_SENSING_DRONES: usize = 10;

/// What a drone's sensor would report about a target: the probability of a detection and
/// the covariance (metres²) of the absolute position fix it would give, the drone's own
/// position uncertainty included (`swarm_dyn::DroneSensor::fix_cov` computes it for the
/// range-scaled sensor). Closures `Fn(&drone, &target) -> (p, cov)` are fix models.
pub trait FixModel<const D: usize> {
    /// `(p_detect, fix covariance)` for a drone at `drone` and a target at `target`.
    fn look(&self, drone: &Position<D>, target: &Position<D>) -> (f64, SMatrix<f64, D, D>);
}

impl<const D: usize, F> FixModel<D> for F
where
    F: Fn(&Position<D>, &Position<D>) -> (f64, SMatrix<f64, D, D>),
{
    fn look(&self, drone: &Position<D>, target: &Position<D>) -> (f64, SMatrix<f64, D, D>) {
        self(drone, target)
    }
}

/// The expected information gain of the drones' fixes about the target's position.
///
/// # Math
///
/// At step `h` of the horizon the command centre's position covariance without the
/// drones is `P_h`, the `D x D` position block of the radar-only filter's covariance
/// (known in advance: for a linear-Gaussian model the covariance does not depend on the
/// measured values, so [`radar_only_position_covs`] computes it exactly). Drone `j`
/// at `x^D_j` sees the target at `x` with probability `p_j` and then gives a fix of
/// covariance `R_j` (both from its [`FixModel`]); the fixes are independent. A position
/// fix updates only the position marginal, so with the detected set `A`
///
/// ```text
/// P_h⁺(A)⁻¹ = P_h⁻¹ + Σ_{j ∈ A} R_j⁻¹
/// gain_h(A) = ln det P_h - ln det P_h⁺(A) = ln det(P_h⁻¹ + Σ_{j∈A} R_j⁻¹) + ln det P_h
/// U_h(x, x^D) = E_A[gain_h(A)] = Σ_A Π_{j∈A} p_j Π_{j∉A} (1 - p_j) gain_h(A)   (nats)
/// J = Σ_h γ^h U_h                                                     (mission utility)
/// ```
///
/// The expectation over detections is exact (the `2^J` subsets of the drones with
/// `p_j > 0` are enumerated, [`MAX_SENSING_DRONES`] at most), so it has no Monte Carlo
/// error at all; the target's position and the drones' execution noise are the
/// scenarios' (common random numbers), and `R_j` depends on them through the distance.
///
/// Each step's gain is measured against the radar-only `P_h`, not against a covariance
/// already reduced by the drones' earlier fixes: the utility is a sum of per-step
/// terms, as the planner's incremental evaluation needs (a change of the commands at
/// step `k` re-evaluates steps `k..H` from the drones' positions there only). It
/// rewards seeing the target well at every step; the compounding gain (where a fix at
/// step `h` also lowers `P_{h+1}`, with diminishing returns) is not what it computes.
///
/// [`Utility::instantaneous`] has no step, so it uses `P_0`; [`Utility::mission`] and
/// the evaluation over scenarios use `P_h` at step `h`. Drone `j` of a strategy carries
/// `sensors[j]`; drones beyond the list carry none (so the utility is invariant to the
/// order of drones with the same sensor). A step beyond the covariances given, or a fix
/// model returning a probability outside `[0, 1]` or a covariance that is not positive
/// definite, makes the value NaN, which the evaluator reports as
/// [`Error::NonFinite`]: never a silently wrong number.
///
/// # References
///
/// The expected entropy reduction of sensor management: F. Zhao, J. Shin, J. Reich,
/// "Information-driven dynamic sensor collaboration", IEEE Signal Processing Magazine
/// 19(2), 2002; Stone Soup's `ExpectedKLDivergence` reward.
#[derive(Debug, Clone)]
pub struct InformationUtility<F, const D: usize> {
    sensors: Vec<F>,
    /// `P_h⁻¹` and `ln det P_h`, `h = 0..H`.
    priors: Vec<(SMatrix<f64, D, D>, f64)>,
    /// The planar form's logarithm.
    log: Log,
}

impl<F: FixModel<D>, const D: usize> InformationUtility<F, D> {
    /// The utility with the radar-only position covariances `position_covs[h]` of the
    /// horizon's steps and one fix model per drone (drone `j` has `sensors[j]`).
    ///
    /// # Errors
    ///
    /// [`Error::Empty`] for no covariances; [`Error::InvalidParameter`] (`name =
    /// "sensing drones"`) for more than [`MAX_SENSING_DRONES`] sensors;
    /// [`Error::NonFinite`] or [`Error::InvalidParameter`] (`name = "position
    /// covariance"`, the value its step) for a covariance that is not finite, symmetric
    /// and positive definite.
    pub fn new(position_covs: &[SMatrix<f64, D, D>], sensors: Vec<F>) -> Result<Self> {
        if position_covs.is_empty() {
            return Err(Error::Empty {
                what: "radar-only position covariances (one per step)",
            });
        }
        if sensors.len() > MAX_SENSING_DRONES {
            return Err(Error::InvalidParameter {
                name: "sensing drones",
                value: sensors.len() as f64,
                reason: "at most MAX_SENSING_DRONES = 10 drones with sensors",
            });
        }
        let mut priors = Vec::with_capacity(position_covs.len());
        for (h, p) in position_covs.iter().enumerate() {
            if let Some(i) = p.iter().position(|x| !x.is_finite()) {
                return Err(Error::NonFinite {
                    what: "radar-only position covariance",
                    index: h * D * D + i,
                });
            }
            let symmetric = (p - p.transpose()).abs().max() <= 1e-9 * p.abs().max();
            let chol =
                SmallCholesky::new(p)
                    .filter(|_| symmetric)
                    .ok_or(Error::InvalidParameter {
                        name: "position covariance",
                        value: h as f64,
                        reason: "must be symmetric positive definite (the value is its step)",
                    })?;
            let inv = chol.solve(&SMatrix::<f64, D, D>::identity());
            priors.push(((inv + inv.transpose()) * 0.5, chol.ln_determinant()));
        }
        Ok(Self {
            sensors,
            priors,
            log: Log::default(),
        })
    }

    /// The same utility with the planar form's logarithms (`D = 2`) taken by `f64::ln`
    /// (glibc's `log` on Linux) instead of the branch-free one of the block kernel
    /// (musl's algorithm, within one ulp of it; `utility::info_block`). The values
    /// differ in the last bits only; this gives those the utility had before the block
    /// kernel exactly, and is what the tests compare whole plans with.
    #[must_use]
    pub fn with_libm_ln(mut self) -> Self {
        self.log = Log::Libm;
        self
    }

    /// The number of steps whose covariances were given.
    pub fn horizon(&self) -> usize {
        self.priors.len()
    }

    /// The expected gain `U_h` (nats) of drones at `drones` for a target at `target` at
    /// step `h` (NaN for a step beyond the horizon or a bad fix model output).
    pub fn gain_at(&self, h: usize, target: &Position<D>, drones: &[Position<D>]) -> f64 {
        let Some(prior) = self.priors.get(h) else {
            return f64::NAN;
        };
        let mut infos = [SMatrix::<f64, D, D>::zeros(); MAX_SENSING_DRONES];
        let mut probs = [0.0; MAX_SENSING_DRONES];
        let mut active = 0;
        for (sensor, drone) in self.sensors.iter().zip(drones) {
            let Some((p, info)) = look_of(sensor, drone, target) else {
                return f64::NAN;
            };
            if p == 0.0 {
                continue;
            }
            infos[active] = info;
            probs[active] = p;
            active += 1;
        }
        combine(self.log, prior, &probs[..active], &infos[..active])
    }
}

/// Drone's look through `sensor`: `(p, R⁻¹)`, `(0, 0)` when it cannot see, `None` for a
/// probability outside `[0, 1]` or a covariance that is not positive definite.
///
/// In the plane the inverse is the closed form `[c -b; -b a] / (ac - b²)` of `R = [a b;
/// b c]` (read from its lower triangle, as the Cholesky form reads it), else the
/// symmetrised Cholesky inverse.
#[inline(always)]
fn look_of<F: FixModel<D>, const D: usize>(
    sensor: &F,
    drone: &Position<D>,
    target: &Position<D>,
) -> Option<(f64, SMatrix<f64, D, D>)> {
    let (p, r) = sensor.look(drone, target);
    if !(0.0..=1.0).contains(&p) {
        return None;
    }
    if p == 0.0 {
        return Some((0.0, SMatrix::zeros()));
    }
    if D == 2 {
        let (a, b, c) = (r[(0, 0)], r[(1, 0)], r[(1, 1)]);
        let det = a * c - b * b;
        if !(a > 0.0 && det > 0.0 && det.is_finite() && c.is_finite()) {
            return None;
        }
        let mut info = SMatrix::<f64, D, D>::zeros();
        info[(0, 0)] = c / det;
        info[(1, 0)] = -b / det;
        info[(0, 1)] = -b / det;
        info[(1, 1)] = a / det;
        return Some((p, info));
    }
    let chol = SmallCholesky::new(&r)?;
    let inv = chol.solve(&SMatrix::<f64, D, D>::identity());
    Some((p, (inv + inv.transpose()) * 0.5))
}

/// `U_h = E_A[ln det(P⁻¹ + Σ_{j∈A} R_j⁻¹) + ln det P]` over the detected subsets `A` of
/// the drones that can see (`probs[j] > 0`, information `infos[j]`), with the prior
/// `(P⁻¹, ln det P)`: the planar closed form for `D = 2`, else Cholesky.
#[inline(always)]
fn combine<const D: usize>(
    log: Log,
    (lambda0, ln_det_p): &(SMatrix<f64, D, D>, f64),
    probs: &[f64],
    infos: &[SMatrix<f64, D, D>],
) -> f64 {
    if D == 2 {
        return gain_planar(log, lambda0, *ln_det_p, probs, infos);
    }
    let active = probs.len();
    let mut expected = 0.0;
    // Subset `mask` of the active drones: probability and gain.
    for mask in 1usize..(1 << active) {
        let mut prob = 1.0;
        let mut lambda = *lambda0;
        for j in 0..active {
            if mask & (1 << j) != 0 {
                prob *= probs[j];
                lambda += infos[j];
            } else {
                prob *= 1.0 - probs[j];
            }
        }
        if prob == 0.0 {
            continue;
        }
        // Λ is P⁻¹ (positive definite) plus positive semi-definite information.
        let Some(chol) = SmallCholesky::new(&lambda) else {
            return f64::NAN;
        };
        expected += prob * (chol.ln_determinant() + ln_det_p);
    }
    expected
}

/// [`InformationUtility::gain_at`] in the plane (`D = 2`), in closed form: the
/// planner's hot loop.
///
/// # Math
///
/// A symmetric `2 x 2` matrix `[a b; b c]` is positive definite iff `a > 0` and
/// `det = ac - b² > 0`; its inverse is `[c -b; -b a] / det` and `ln det` one
/// logarithm. The subsets `A` of the `J` drones that can see are enumerated by size
/// (Gosper's order), and consecutive subsets of bitwise equal probability `p_A`
/// (all subsets of one size when the drones share a `p_detect`) share one
/// logarithm: `Σ_A p (ln det Λ_A + ln det P) = p (ln Π_A det Λ_A + |group| ln det P)`,
/// the product kept inside `[1e-280, 1e280]` (a new group starts before it would
/// leave it). Agrees with the Cholesky form of the general `D` to rounding
/// (`tests/information.rs` keeps that form as the oracle). Nothing is allocated.
#[inline(always)]
fn gain_planar<const D: usize>(
    log: Log,
    lambda0: &SMatrix<f64, D, D>,
    ln_det_p: f64,
    probs: &[f64],
    infos_full: &[SMatrix<f64, D, D>],
) -> f64 {
    let active = probs.len();
    if active == 0 {
        return 0.0;
    }
    // [a, b, c] of [a b; b c], from the lower triangle.
    let mut infos = [[0.0; 3]; MAX_SENSING_DRONES];
    for (o, i) in infos.iter_mut().zip(infos_full) {
        *o = [i[(0, 0)], i[(1, 0)], i[(1, 1)]];
    }
    let l0 = [lambda0[(0, 0)], lambda0[(1, 0)], lambda0[(1, 1)]];
    let mut groups = Groups::new(ln_det_p, log);
    if active <= SMALL_SET {
        // Every subset's probability and information by doubling the table once per
        // drone: the factors and terms are taken in drone order, as the general form
        // below (and the Cholesky form) take them, so the numbers are the same.
        let (q, lam) = subset_table(l0, probs, &infos[..active]);
        for &mask in BY_SIZE[active] {
            let m = usize::from(mask);
            if !groups.add(q[m], &lam[m]) {
                return f64::NAN;
            }
        }
        return groups.finish();
    }
    let full = (1usize << active) - 1;
    for size in 1..=active {
        // The smallest mask with `size` bits, then Gosper's next permutation.
        let mut mask = (1usize << size) - 1;
        while mask <= full {
            let mut prob = 1.0;
            let mut l = l0;
            for j in 0..active {
                if mask & (1 << j) != 0 {
                    prob *= probs[j];
                    let i = &infos[j];
                    l[0] += i[0];
                    l[1] += i[1];
                    l[2] += i[2];
                } else {
                    prob *= 1.0 - probs[j];
                }
            }
            if !groups.add(prob, &l) {
                return f64::NAN;
            }
            if size == active {
                break;
            }
            let low = mask & mask.wrapping_neg();
            let ripple = mask + low;
            mask = (((ripple ^ mask) >> 2) / low) | ripple;
        }
    }
    groups.finish()
}

/// Every subset's probability `q[mask]` and information `lam[mask]` (`[a, b, c]`) of
/// `J = probs.len() <= SMALL_SET` drones, by doubling the table once per drone (the
/// factors and terms in drone order).
#[inline(always)]
#[allow(clippy::type_complexity)]
fn subset_table(
    l0: [f64; 3],
    probs: &[f64],
    infos: &[[f64; 3]],
) -> ([f64; 1 << SMALL_SET], [[f64; 3]; 1 << SMALL_SET]) {
    let mut q = [0.0; 1 << SMALL_SET];
    let mut lam = [[0.0; 3]; 1 << SMALL_SET];
    q[0] = 1.0;
    lam[0] = l0;
    for (j, (&p, i)) in probs.iter().zip(infos).enumerate() {
        let bit = 1 << j;
        for m in 0..bit {
            q[m | bit] = q[m] * p;
            q[m] *= 1.0 - p;
            let l = lam[m];
            lam[m | bit] = [l[0] + i[0], l[1] + i[1], l[2] + i[2]];
        }
    }
    (q, lam)
}

/// The most drones that see whose subsets [`InformationUtility`]'s planar form tabulates
/// (beyond, it enumerates them one by one).
const SMALL_SET: usize = 4;

/// The non-empty subsets of `J <= SMALL_SET` drones by size, then in Gosper's order.
const BY_SIZE: [&[u8]; SMALL_SET + 1] = [
    &[],
    &[1],
    &[1, 2, 3],
    &[1, 2, 4, 3, 5, 6, 7],
    &[1, 2, 4, 8, 3, 5, 6, 9, 10, 12, 7, 11, 13, 14, 15],
];

/// The running sum `Σ_A p_A (ln det Λ_A + ln det P)` over subsets of equal probability
/// sharing one logarithm (see [`InformationUtility::gain_planar`]; the grouping is
/// `info_block::Grouping`, which the block kernel shares).
struct Groups {
    ln_det_p: f64,
    expected: f64,
    grouping: Grouping,
    log: Log,
}

impl Groups {
    #[inline(always)]
    fn new(ln_det_p: f64, log: Log) -> Self {
        Self {
            ln_det_p,
            expected: 0.0,
            grouping: Grouping::new(),
            log,
        }
    }

    /// Adds the subset of probability `prob` and information `[a, b, c]`; `false` when
    /// the information is not positive definite.
    #[inline(always)]
    fn add(&mut self, prob: f64, l: &[f64; 3]) -> bool {
        match self.grouping.add(prob, l) {
            Ok(closed) => {
                if let Some(g) = closed {
                    self.take(g);
                }
                true
            }
            Err(()) => false,
        }
    }

    /// `expected += p (ln Π + |group| ln det P)`.
    #[inline(always)]
    fn take(&mut self, (p, product, len): Group) {
        self.expected += p * (self.log.ln(product) + len * self.ln_det_p);
    }

    #[inline(always)]
    fn finish(mut self) -> f64 {
        if let Some(g) = self.grouping.finish() {
            self.take(g);
        }
        self.expected
    }
}

/// The most other drones whose detection subsets [`InformationUtility`]'s rest summary
/// ([`DroneLooks::rest`]) tabulates: `2^4` subsets.
pub const MAX_REST_DRONES: usize = SMALL_SET;

/// Drone `j`'s look is `[p_j, R_j⁻¹]` (`1 + D²` values, the matrix column-major; `[0,
/// 0..]` when it cannot see, NaN for a bad fix model output), and the rest summary of
/// the other drones' looks is their detection subsets `B` (by size, in Gosper's order)
/// with probability and information, plus their own gain:
///
/// ```text
/// rest = [R_0, |subsets|, (q_B, Λ_B = P⁻¹ + Σ_{j∈B} R_j⁻¹) for every subset B]
/// R_0  = Σ_{B ≠ ∅} q_B (ln det Λ_B + ln det P)            (the others' gain alone)
/// U_h  = (1 - p_i) R_0 + p_i Σ_B q_B (ln det(Λ_B + R_i⁻¹) + ln det P)
/// ```
///
/// (split the subsets `A` of all drones by whether drone `i` is in them). Equal to
/// [`InformationUtility::gain_at`] to rounding; [`DroneLooks::value`] is `gain_at`'s
/// arithmetic exactly.
impl<F: FixModel<D>, const D: usize> DroneLooks<D> for InformationUtility<F, D> {
    fn look_len(&self) -> usize {
        1 + D * D
    }

    #[inline]
    fn look(&self, drone: usize, position: &Position<D>, target: &Position<D>, out: &mut [f64]) {
        let out = &mut out[..1 + D * D];
        let parts = match self.sensors.get(drone) {
            None => Some((0.0, SMatrix::<f64, D, D>::zeros())),
            Some(sensor) => look_of(sensor, position, target),
        };
        match parts {
            Some((p, info)) => {
                out[0] = p;
                out[1..].copy_from_slice(info.as_slice());
            }
            None => out.fill(f64::NAN),
        }
    }

    #[inline]
    fn value(&self, step: usize, looks: &[f64]) -> f64 {
        let Some(prior) = self.priors.get(step) else {
            return f64::NAN;
        };
        let mut infos = [SMatrix::<f64, D, D>::zeros(); MAX_SENSING_DRONES];
        let mut probs = [0.0; MAX_SENSING_DRONES];
        let mut active = 0;
        for look in looks.chunks_exact(1 + D * D).take(self.sensors.len()) {
            let p = look[0];
            if !(0.0..=1.0).contains(&p) {
                return f64::NAN;
            }
            if p == 0.0 {
                continue;
            }
            probs[active] = p;
            infos[active] = SMatrix::from_column_slice(&look[1..]);
            active += 1;
        }
        combine(self.log, prior, &probs[..active], &infos[..active])
    }

    fn rest_len(&self, others: usize) -> Option<usize> {
        (others <= MAX_REST_DRONES).then(|| 2 + (1 << others) * (1 + D * D))
    }

    #[inline]
    fn rest(&self, step: usize, others: &[f64], out: &mut [f64]) {
        let w = 1 + D * D;
        let Some((lambda0, ln_det_p)) = self.priors.get(step) else {
            out[..2].fill(f64::NAN);
            return;
        };
        let mut infos = [[0.0; 3]; SMALL_SET];
        let mut full = [SMatrix::<f64, D, D>::zeros(); SMALL_SET];
        let mut probs = [0.0; SMALL_SET];
        let mut active = 0;
        for look in others.chunks_exact(w) {
            let p = look[0];
            if !(0.0..=1.0).contains(&p) || active == SMALL_SET {
                out[..2].fill(f64::NAN);
                return;
            }
            if p == 0.0 {
                continue;
            }
            probs[active] = p;
            full[active] = SMatrix::from_column_slice(&look[1..]);
            infos[active] = [look[1], look[2], look[w - 1]];
            active += 1;
        }
        let subsets = 1usize << active;
        out[1] = subsets as f64;
        // Subset `∅` first, then by size (Gosper's order), as the planar form sums.
        let order = std::iter::once(&0u8).chain(BY_SIZE[active]);
        if D == 2 {
            let l0 = [lambda0[(0, 0)], lambda0[(1, 0)], lambda0[(1, 1)]];
            let (q, lam) = subset_table(l0, &probs[..active], &infos[..active]);
            let mut groups = Groups::new(*ln_det_p, self.log);
            let mut ok = true;
            for (k, &mask) in order.enumerate() {
                let m = usize::from(mask);
                let [a, b, c] = lam[m];
                out[2 + k * w..2 + (k + 1) * w].copy_from_slice(&[q[m], a, b, b, c][..w]);
                if m != 0 {
                    ok &= groups.add(q[m], &lam[m]);
                }
            }
            out[0] = if ok { groups.finish() } else { f64::NAN };
            return;
        }
        let mut r0 = 0.0;
        for (k, &mask) in order.enumerate() {
            let mut prob = 1.0;
            let mut lambda = *lambda0;
            for j in 0..active {
                if usize::from(mask) & (1 << j) != 0 {
                    prob *= probs[j];
                    lambda += full[j];
                } else {
                    prob *= 1.0 - probs[j];
                }
            }
            let o = &mut out[2 + k * w..2 + (k + 1) * w];
            o[0] = prob;
            o[1..].copy_from_slice(lambda.as_slice());
            if mask != 0 && prob != 0.0 {
                r0 += match SmallCholesky::new(&lambda) {
                    Some(chol) => prob * (chol.ln_determinant() + ln_det_p),
                    None => f64::NAN,
                };
            }
        }
        out[0] = r0;
    }

    #[inline]
    fn value_with(&self, step: usize, rest: &[f64], look: &[f64]) -> f64 {
        let w = 1 + D * D;
        let Some((_, ln_det_p)) = self.priors.get(step) else {
            return f64::NAN;
        };
        let (r0, p) = (rest[0], look[0]);
        if !(0.0..=1.0).contains(&p) {
            return f64::NAN;
        }
        if p == 0.0 {
            return r0;
        }
        let subsets = rest[1] as usize;
        let table = &rest[2..2 + subsets * w];
        if D == 2 {
            let (ia, ib, ic) = (look[1], look[2], look[4]);
            let mut groups = Groups::new(*ln_det_p, self.log);
            for b in table.chunks_exact(w) {
                if !groups.add(b[0], &[b[1] + ia, b[2] + ib, b[4] + ic]) {
                    return f64::NAN;
                }
            }
            return (1.0 - p) * r0 + p * groups.finish();
        }
        let info = SMatrix::<f64, D, D>::from_column_slice(&look[1..]);
        let mut r1 = 0.0;
        for b in table.chunks_exact(w) {
            if b[0] == 0.0 {
                continue;
            }
            let lambda = SMatrix::<f64, D, D>::from_column_slice(&b[1..]) + info;
            let Some(chol) = SmallCholesky::new(&lambda) else {
                return f64::NAN;
            };
            r1 += b[0] * (chol.ln_determinant() + ln_det_p);
        }
        (1.0 - p) * r0 + p * r1
    }

    /// The block kernel (`info_block`, planar form): bit for bit `value_with` per
    /// scenario.
    fn values_with(&self, step: usize, rests: &[f64], r: usize, looks: &[f64], out: &mut [f64]) {
        let w = 1 + D * D;
        let Some((_, ln_det_p)) = self.priors.get(step) else {
            out.fill(f64::NAN);
            return;
        };
        let done = D == 2
            && crate::simd::vectorized(
                #[inline(always)]
                || info_block::values_with_planar(self.log, *ln_det_p, (rests, r), (looks, w), out),
            );
        if !done {
            for (s, o) in out.iter_mut().enumerate() {
                *o = self.value_with(step, &rests[s * r..(s + 1) * r], &looks[s * w..(s + 1) * w]);
            }
        }
    }

    /// `look` per scenario with the fix model inlined (no call through the trait object
    /// per scenario).
    fn looks_into(
        &self,
        drone: usize,
        position: &Position<D>,
        targets: &[&[f64]; D],
        noise: Option<&[&[f64]; D]>,
        out: &mut [f64],
    ) {
        let w = 1 + D * D;
        crate::simd::vectorized(
            #[inline(always)]
            || {
                for (s, o) in out.chunks_exact_mut(w).enumerate() {
                    let target = Position::<D>::from_fn(|c, _| targets[c][s]);
                    let at = match noise {
                        Some(e) => Position::<D>::from_fn(|c, _| position[c] + e[c][s]),
                        None => *position,
                    };
                    self.look(drone, &at, &target, o);
                }
            },
        );
    }
}

impl<F: FixModel<D>, const D: usize> Utility<D> for InformationUtility<F, D> {
    /// The gain at the first step's covariance `P_0` (see the type's docs).
    fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64 {
        self.gain_at(0, target, drones)
    }

    fn mission(
        &self,
        target_path: &[Position<D>],
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<f64> {
        if target_path.len() != strategy.horizon() {
            return Err(Error::DimensionMismatch {
                what: "target path length (the strategy's horizon)",
                expected: strategy.horizon(),
                found: target_path.len(),
            });
        }
        Ok(target_path
            .iter()
            .enumerate()
            .map(|(h, x)| discount.weight(h) * self.gain_at(h, x, strategy.at(h)))
            .sum())
    }

    fn accumulate(
        &self,
        batch: &StepBatch<'_, D>,
        weight: f64,
        acc: &mut [f64],
        scratch: &mut Scratch<D>,
    ) {
        let h = batch.step();
        let m = batch.drones().len();
        let drones = scratch.drones(m);
        for (s, a) in acc[..batch.scenarios()].iter_mut().enumerate() {
            for (j, d) in drones.iter_mut().enumerate() {
                *d = batch.drone(j, s);
            }
            *a += weight * self.gain_at(h, &batch.target(s), drones);
        }
    }
    fn looks(&self) -> Option<&dyn DroneLooks<D>> {
        Some(self)
    }
}

/// The radar-only position covariances `P_h` (the `D x D` position block, the target
/// state being positions then velocities) of the steps `n+1 .. n+H` after the present
/// belief `present`, when the radar's fixes arrive whole at every step (`radar = true`)
/// or not at all (`false`: the forecast's covariances).
///
/// # Math
///
/// ```text
/// P⁻_{h} = T P_{h-1} Tᵀ + Q,   P_h = P⁻_h - P⁻_h Cᵀ (C P⁻_h Cᵀ + R)⁻¹ C P⁻_h   (radar)
/// ```
///
/// by `track-core`'s filter on a placeholder fix (the covariance does not depend on the
/// value).
///
/// # Errors
///
/// [`Error::StateTooSmall`] when `S < D`; a [`track_core::Error`] of the filter.
pub fn radar_only_position_covs<const S: usize, const M: usize, const D: usize>(
    filter: &KalmanFilter<'_, f64, S, M>,
    present: &Gaussian<f64, S>,
    horizon: usize,
    radar: bool,
) -> Result<Vec<SMatrix<f64, D, D>>> {
    if S < D {
        return Err(Error::StateTooSmall {
            state: S,
            dimension: D,
        });
    }
    let mut state = *present;
    let mut out = Vec::with_capacity(horizon);
    for _ in 0..horizon {
        let predicted = filter.predict(&state);
        state = if radar {
            let y = filter.model().observation() * predicted.mean;
            filter.update(&predicted, &Fix::full(y))?.posterior
        } else {
            predicted
        };
        out.push(SMatrix::from_fn(|i, j| state.cov[(i, j)]));
    }
    Ok(out)
}

/// A weighted sum of two utilities, `w_a U_a + w_b U_b` (an information utility plus
/// the paper's closest-drone utility, say): the mission utility and the evaluation over
/// scenarios are the weighted sums of the two's.
#[derive(Debug, Clone)]
pub struct WeightedSum<A, B> {
    a: A,
    weight_a: f64,
    b: B,
    weight_b: f64,
}

impl<A, B> WeightedSum<A, B> {
    /// `weight_a · a + weight_b · b`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a non-finite weight.
    pub fn new(a: A, weight_a: f64, b: B, weight_b: f64) -> Result<Self> {
        for (name, w) in [("weight_a", weight_a), ("weight_b", weight_b)] {
            if !w.is_finite() {
                return Err(Error::InvalidParameter {
                    name,
                    value: w,
                    reason: "must be finite",
                });
            }
        }
        Ok(Self {
            a,
            weight_a,
            b,
            weight_b,
        })
    }
}

impl<const D: usize, A: Utility<D>, B: Utility<D>> Utility<D> for WeightedSum<A, B> {
    fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64 {
        self.weight_a * self.a.instantaneous(target, drones)
            + self.weight_b * self.b.instantaneous(target, drones)
    }

    fn mission(
        &self,
        target_path: &[Position<D>],
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<f64> {
        Ok(
            self.weight_a * self.a.mission(target_path, strategy, discount)?
                + self.weight_b * self.b.mission(target_path, strategy, discount)?,
        )
    }

    fn accumulate(
        &self,
        batch: &StepBatch<'_, D>,
        weight: f64,
        acc: &mut [f64],
        scratch: &mut Scratch<D>,
    ) {
        self.a
            .accumulate(batch, weight * self.weight_a, acc, scratch);
        self.b
            .accumulate(batch, weight * self.weight_b, acc, scratch);
    }
}

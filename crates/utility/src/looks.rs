//! The per-drone *looks* of a utility, for searches that change one drone at a time when
//! the utility does not decompose into lanes ([`crate::Separable`]): the information
//! utility.

use crate::traits::Position;

/// A utility whose value at a step is a function of each drone's *look* at the target:
/// a short vector of numbers that depends on that drone's position and the target's only
/// (for [`crate::InformationUtility`]: the detection probability and the information
/// matrix `R⁻¹` of its fix).
///
/// A search that changes drone `i` keeps every drone's looks per scenario and step and
/// recomputes drone `i`'s only; with a *rest* summary of the other drones' looks
/// ([`DroneLooks::rest`]) the step's value is [`DroneLooks::value_with`] of the rest and
/// drone `i`'s new look, which for the information utility costs one subset enumeration
/// over the other drones instead of one over all of them plus every drone's fix model.
/// [`crate::Utility::looks`] returns this view.
///
/// # Math
///
/// ```text
/// ℓ_j = look_j(x^D_j, x)                          (look_len() values)
/// U_h(x, {x^D_j}) = value_h(ℓ_0, .., ℓ_{M-1})
///                 = value_with_h(rest_h(ℓ_j, j ≠ i), ℓ_i)   for every i (to rounding)
/// ```
///
/// `value` must equal [`crate::Utility::accumulate`]'s value for the same positions (the
/// planner checks neither, so an implementation must: see the information utility's
/// tests), and `value_with(rest(others), look_i)` must equal `value` of all the looks to
/// rounding, whatever the order of the others.
pub trait DroneLooks<const D: usize> {
    /// The number `W` of values in one look.
    fn look_len(&self) -> usize;

    /// Drone `drone` (its index: each drone may carry its own sensor) at `position`
    /// looking at the target at `target`: writes `W` values into `out[..W]`. A look
    /// that cannot be formed (a bad sensor output) is written so that every value
    /// built from it is NaN.
    ///
    /// # Panics
    ///
    /// If `out.len() < W`.
    fn look(&self, drone: usize, position: &Position<D>, target: &Position<D>, out: &mut [f64]);

    /// The value `U_h` at step `step` of the drones whose looks are `looks` (drone `j`
    /// at `looks[j W .. (j + 1) W]`, in drone order); NaN for a step beyond the horizon.
    fn value(&self, step: usize, looks: &[f64]) -> f64;

    /// The length of the rest summary of `others` drones' looks; `None` when it would be
    /// too large to keep (the caller then uses [`DroneLooks::value`]).
    fn rest_len(&self, others: usize) -> Option<usize>;

    /// The summary of the looks `others` (`W` values per drone, drone order) at step
    /// `step` into `out[..rest_len(others)]`.
    ///
    /// # Panics
    ///
    /// If `rest_len(others)` is `None` or `out` is shorter.
    fn rest(&self, step: usize, others: &[f64], out: &mut [f64]);

    /// The value at step `step` of the drones summarised by `rest` plus one drone whose
    /// look is `look`.
    fn value_with(&self, step: usize, rest: &[f64], look: &[f64]) -> f64;

    /// [`DroneLooks::value_with`] of a block of scenarios: `out[s] = value_with(step,
    /// &rests[s r..(s + 1) r], &looks[s W..(s + 1) W])` for every `s < out.len()`, `r`
    /// the length of one summary (`rest_len`), bit for bit. The default calls
    /// `value_with` once per scenario; the information utility overrides it with its
    /// block kernel (one logarithm pass over the block, vectorised).
    ///
    /// # Panics
    ///
    /// If `rests` is shorter than `out.len() r` or `looks` than `out.len() W`.
    fn values_with(&self, step: usize, rests: &[f64], r: usize, looks: &[f64], out: &mut [f64]) {
        let w = self.look_len();
        for (s, o) in out.iter_mut().enumerate() {
            *o = self.value_with(step, &rests[s * r..(s + 1) * r], &looks[s * w..(s + 1) * w]);
        }
    }

    /// [`DroneLooks::look`] of a block of scenarios: drone `drone` at `position +
    /// noise[c][s]` (per component `c`; at `position` for `noise = None`) looking at the
    /// target at `targets[c][s]`, into `out[s W..(s + 1) W]` for every `s < out.len() /
    /// W`, bit for bit as `look` places and computes them. The default calls `look` once
    /// per scenario; an implementation overrides it to inline its fix model.
    ///
    /// # Panics
    ///
    /// If a component of `targets` or `noise` is shorter than `out.len() / W`.
    fn looks_into(
        &self,
        drone: usize,
        position: &Position<D>,
        targets: &[&[f64]; D],
        noise: Option<&[&[f64]; D]>,
        out: &mut [f64],
    ) {
        let w = self.look_len();
        for (s, o) in out.chunks_exact_mut(w).enumerate() {
            let target = Position::<D>::from_fn(|c, _| targets[c][s]);
            let at = match noise {
                Some(e) => Position::<D>::from_fn(|c, _| position[c] + e[c][s]),
                None => *position,
            };
            self.look(drone, &at, &target, o);
        }
    }
}

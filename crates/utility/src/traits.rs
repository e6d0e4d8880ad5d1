//! The utility trait, the discount, a strategy's drone positions, and the per-step batch
//! the expected-utility engine hands to a utility.

use nalgebra::SVector;

use crate::error::{Error, Result};
use crate::looks::DroneLooks;
use crate::separable::Separable;

/// A position in `D` dimensions, metres (the paper's plane is `D = 2`).
pub type Position<const D: usize> = SVector<f64, D>;

/// The discount `γ` of the mission utility: step `h = 0, 1, ..` of the horizon is
/// weighted `γ^h`.
///
/// Without one (`γ = 1`, [`Discount::NONE`]) the mission utility is the plain sum of the
/// paper; a discount `γ < 1` keeps long horizons from being dominated by their uncertain
/// far end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discount(f64);

impl Discount {
    /// No discount, `γ = 1`.
    pub const NONE: Self = Self(1.0);

    /// The discount `γ`, `0 < γ <= 1`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] unless `0 < γ <= 1`.
    pub fn new(factor: f64) -> Result<Self> {
        if factor.is_finite() && factor > 0.0 && factor <= 1.0 {
            Ok(Self(factor))
        } else {
            Err(Error::InvalidParameter {
                name: "discount factor",
                value: factor,
                reason: "must be in (0, 1]",
            })
        }
    }

    /// `γ`.
    pub fn factor(self) -> f64 {
        self.0
    }

    /// The weight `γ^h` of step `h` (0-based).
    #[inline]
    pub fn weight(self, step: usize) -> f64 {
        let h = i32::try_from(step).unwrap_or(i32::MAX);
        self.0.powi(h)
    }
}

impl Default for Discount {
    fn default() -> Self {
        Self::NONE
    }
}

/// The drones' positions of one strategy over a horizon, borrowed: `positions[h * M + j]`
/// is drone `j` at step `h` (`h = 0..H`, step `h` is the forecast time `n + 1 + h`).
///
/// The planner rolls its commands out into such a buffer; the utility never sees
/// commands. An empty drone set (`M = 0`) is allowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Strategy<'a, const D: usize> {
    positions: &'a [Position<D>],
    horizon: usize,
    drones: usize,
}

impl<'a, const D: usize> Strategy<'a, D> {
    /// Views `positions` as `horizon` steps of `positions.len() / horizon` drones.
    ///
    /// # Errors
    ///
    /// [`Error::Empty`] for `horizon = 0`; [`Error::DimensionMismatch`] when the length is
    /// not a multiple of the horizon; [`Error::NonFinite`] for a non-finite position.
    pub fn new(positions: &'a [Position<D>], horizon: usize) -> Result<Self> {
        if horizon == 0 {
            return Err(Error::Empty {
                what: "strategy horizon",
            });
        }
        if !positions.len().is_multiple_of(horizon) {
            return Err(Error::DimensionMismatch {
                what: "strategy positions (a multiple of the horizon)",
                expected: (positions.len() / horizon + 1) * horizon,
                found: positions.len(),
            });
        }
        if let Some(i) = positions
            .iter()
            .position(|p| !p.iter().all(|x| x.is_finite()))
        {
            return Err(Error::NonFinite {
                what: "strategy drone position",
                index: i,
            });
        }
        Ok(Self {
            positions,
            horizon,
            drones: positions.len() / horizon,
        })
    }

    /// The number of steps `H`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The number of drones `M`.
    pub fn drones(&self) -> usize {
        self.drones
    }

    /// The drones' positions at step `h`.
    ///
    /// # Panics
    ///
    /// If `h >= H`.
    #[inline]
    pub fn at(&self, step: usize) -> &'a [Position<D>] {
        &self.positions[step * self.drones..(step + 1) * self.drones]
    }

    /// All positions, step-major.
    pub fn positions(&self) -> &'a [Position<D>] {
        self.positions
    }
}

/// One step of a scenario set, as the expected-utility engine hands it to
/// [`Utility::accumulate`]: the targets of all `N` scenarios at this step, stored one
/// component after another, and the drones' nominal positions, with per-scenario
/// execution-noise offsets when the scenario set has them.
///
/// Drone `j` in scenario `s` is at `drones()[j] + offset(j, s)`.
#[derive(Debug, Clone, Copy)]
pub struct StepBatch<'a, const D: usize> {
    pub(crate) step: usize,
    pub(crate) scenarios: usize,
    /// Component `c` of scenario `s`: `targets[c * N + s]`.
    pub(crate) targets: &'a [f64],
    /// The targets after the first: target `k = 1..K`, component `c`, scenario `s`:
    /// `extra[((k - 1) D + c) N + s]` (empty for one target).
    pub(crate) extra: &'a [f64],
    pub(crate) drones: &'a [Position<D>],
    /// Drone `j`, component `c`, scenario `s`: `noise[(j * D + c) * N + s]`.
    pub(crate) noise: Option<&'a [f64]>,
}

impl<const D: usize> StepBatch<'_, D> {
    /// The step `h` (0-based) of the horizon.
    pub fn step(&self) -> usize {
        self.step
    }

    /// The number of scenarios `N`.
    pub fn scenarios(&self) -> usize {
        self.scenarios
    }

    /// The drones' nominal positions (the strategy's, before execution noise).
    pub fn drones(&self) -> &[Position<D>] {
        self.drones
    }

    /// The number of targets `K` in each scenario (1 unless the scenarios were built
    /// with `Scenarios::with_targets`). The batch's own target accessors
    /// ([`StepBatch::target`], [`StepBatch::target_component`]) are target 0's.
    pub fn targets(&self) -> usize {
        1 + self.extra.len() / (D * self.scenarios).max(1)
    }

    /// The batch of target `k` alone (`k = 0..K`; target 0 is this batch's own), with
    /// the same drones and execution noise: what a single-target utility scores for
    /// that target. `None` for `k >= K`.
    pub fn for_target(&self, k: usize) -> Option<StepBatch<'_, D>> {
        let dn = D * self.scenarios;
        let targets = if k == 0 {
            self.targets
        } else {
            self.extra.get((k - 1) * dn..k * dn)?
        };
        Some(StepBatch {
            step: self.step,
            scenarios: self.scenarios,
            targets,
            extra: &[],
            drones: self.drones,
            noise: self.noise,
        })
    }

    /// Whether the drones carry per-scenario execution-noise offsets.
    pub fn has_noise(&self) -> bool {
        self.noise.is_some()
    }

    /// Component `c` of every scenario's target, `None` for `c >= D`.
    pub fn target_component(&self, c: usize) -> Option<&[f64]> {
        (c < D).then(|| &self.targets[c * self.scenarios..(c + 1) * self.scenarios])
    }

    /// The target of scenario `s`.
    ///
    /// # Panics
    ///
    /// If `s >= N`.
    #[inline]
    pub fn target(&self, s: usize) -> Position<D> {
        assert!(s < self.scenarios, "scenario index out of range");
        Position::<D>::from_fn(|c, _| self.targets[c * self.scenarios + s])
    }

    /// Drone `j` in scenario `s` (nominal position plus its execution noise).
    ///
    /// # Panics
    ///
    /// If `j >= M` or `s >= N`.
    #[inline]
    pub fn drone(&self, j: usize, s: usize) -> Position<D> {
        assert!(s < self.scenarios, "scenario index out of range");
        let p = self.drones[j];
        match self.noise {
            None => p,
            Some(noise) => {
                let n = self.scenarios;
                Position::<D>::from_fn(|c, _| p[c] + noise[(j * D + c) * n + s])
            }
        }
    }

    /// `out[s] = |target_s - drone_{j,s}|²` for every scenario `s`, in square metres: the
    /// vectorised kernel every built-in utility is made of.
    ///
    /// # Panics
    ///
    /// If `j >= M` or `out.len() < N`.
    #[inline(always)]
    pub fn squared_distances_into(&self, j: usize, out: &mut [f64]) {
        let n = self.scenarios;
        let out = &mut out[..n];
        let p = self.drones[j];
        match self.noise {
            None => {
                for c in 0..D {
                    let t = &self.targets[c * n..(c + 1) * n];
                    let pc = p[c];
                    if c == 0 {
                        for (q, &t) in out.iter_mut().zip(t) {
                            let e = t - pc;
                            *q = e * e;
                        }
                    } else {
                        for (q, &t) in out.iter_mut().zip(t) {
                            let e = t - pc;
                            *q += e * e;
                        }
                    }
                }
            }
            Some(noise) => {
                for c in 0..D {
                    let t = &self.targets[c * n..(c + 1) * n];
                    let o = &noise[(j * D + c) * n..(j * D + c + 1) * n];
                    let pc = p[c];
                    if c == 0 {
                        for ((q, &t), &o) in out.iter_mut().zip(t).zip(o) {
                            let e = t - (pc + o);
                            *q = e * e;
                        }
                    } else {
                        for ((q, &t), &o) in out.iter_mut().zip(t).zip(o) {
                            let e = t - (pc + o);
                            *q += e * e;
                        }
                    }
                }
            }
        }
    }
}

impl<const D: usize> StepBatch<'_, D> {
    /// Calls `f(s, q)` with `q = |target_s - drone_{j,s}|²` for `s = 0..N` in order, in
    /// one pass over the scenarios (the fused form of
    /// [`StepBatch::squared_distances_into`], for kernels that update several
    /// per-scenario accumulators at once; `f` should index slices of length `N` so that
    /// the loop vectorises).
    ///
    /// # Panics
    ///
    /// If `j >= M`.
    #[inline(always)]
    // The scenario index addresses D component slices at once.
    #[allow(clippy::needless_range_loop)]
    pub fn for_each_squared_distance<F: FnMut(usize, f64)>(&self, j: usize, mut f: F) {
        let n = self.scenarios;
        let p = self.drones[j];
        let ts: [&[f64]; D] = core::array::from_fn(|c| &self.targets[c * n..(c + 1) * n]);
        match self.noise {
            None => {
                for s in 0..n {
                    let mut q = 0.0;
                    for c in 0..D {
                        let e = ts[c][s] - p[c];
                        q += e * e;
                    }
                    f(s, q);
                }
            }
            Some(noise) => {
                let os: [&[f64]; D] =
                    core::array::from_fn(|c| &noise[(j * D + c) * n..(j * D + c + 1) * n]);
                for s in 0..n {
                    let mut q = 0.0;
                    for c in 0..D {
                        let e = ts[c][s] - (p[c] + os[c][s]);
                        q += e * e;
                    }
                    f(s, q);
                }
            }
        }
    }
}

/// The number of scenarios the blocked kernels hold in registers at a time.
pub(crate) const BLOCK: usize = 8;

/// One value per scenario of a block.
pub(crate) type Lanes = [f64; BLOCK];

/// The per-drone part of a built-in utility on a block of [`BLOCK`] scenarios, for
/// [`StepBatch::accumulate_blocks`]: a state (the minimum squared distance and the
/// counts) updated drone by drone, then the minimum and the weighted count term.
pub(crate) trait BlockKernel {
    /// The per-block state, held in registers across the drones.
    type State: Copy;
    /// Whether [`BlockKernel::finish`] returns a count term to add (false: zeros).
    const COUNTS: bool;
    /// The state of a block before any drone.
    fn init(&self) -> Self::State;
    /// Adds one drone at the squared distances `q` (one per scenario of the block).
    fn drone(&self, state: &mut Self::State, q: &Lanes);
    /// The block's minimum squared distances and its weighted count terms.
    fn finish(&self, state: &Self::State) -> (Lanes, Lanes);
}

impl<const D: usize> StepBatch<'_, D> {
    /// The blocked kernel of the built-in utilities: for each block of [`BLOCK`]
    /// scenarios, runs `kernel` over the drones with its state in registers (so a
    /// scenario's minimum and counts never go through memory per drone), then writes the
    /// block's minimum squared distances into `dmin` and adds its count terms into
    /// `acc`. The last, partial block is padded (its extra lanes are computed and
    /// dropped). The caller then applies `F` to `dmin` in one long loop.
    ///
    /// # Panics
    ///
    /// If `dmin.len() < N` or `acc.len() < N`.
    #[inline(always)]
    pub(crate) fn accumulate_blocks<K: BlockKernel>(
        &self,
        kernel: &K,
        dmin: &mut [f64],
        acc: &mut [f64],
    ) {
        let n = self.scenarios;
        let (dmin, acc) = (&mut dmin[..n], &mut acc[..n]);
        let full = n - n % BLOCK;
        let mut s0 = 0;
        while s0 < full {
            self.block::<true, K>(kernel, s0, dmin, acc);
            s0 += BLOCK;
        }
        if s0 < n {
            self.block::<false, K>(kernel, s0, dmin, acc);
        }
    }

    /// One block of [`StepBatch::accumulate_blocks`] from scenario `s0`: a full one
    /// (`FULL`, loads of constant length) or the padded last one.
    #[inline(always)]
    fn block<const FULL: bool, K: BlockKernel>(
        &self,
        kernel: &K,
        s0: usize,
        dmin: &mut [f64],
        acc: &mut [f64],
    ) {
        let n = self.scenarios;
        let len = if FULL { BLOCK } else { n - s0 };
        let load = |src: &[f64], start: usize| -> Lanes {
            let mut a = [0.0; BLOCK];
            if FULL {
                a.copy_from_slice(&src[start..start + BLOCK]);
            } else {
                a[..len].copy_from_slice(&src[start..start + len]);
            }
            a
        };
        let t: [Lanes; D] = core::array::from_fn(|c| load(self.targets, c * n + s0));
        let mut st = kernel.init();
        for (j, p) in self.drones.iter().enumerate() {
            let mut q = [0.0; BLOCK];
            for c in 0..D {
                // The drone's position in each scenario of the block (the nominal one
                // plus the noise offset, as `drone` and the scalar path add it).
                let x: Lanes = match self.noise {
                    None => [p[c]; BLOCK],
                    Some(z) => load(z, (j * D + c) * n + s0).map(|o| p[c] + o),
                };
                for i in 0..BLOCK {
                    let e = t[c][i] - x[i];
                    q[i] += e * e;
                }
            }
            kernel.drone(&mut st, &q);
        }
        let (m, v) = kernel.finish(&st);
        if FULL {
            dmin[s0..s0 + BLOCK].copy_from_slice(&m);
            if K::COUNTS {
                for (a, v) in acc[s0..s0 + BLOCK].iter_mut().zip(v) {
                    *a += v;
                }
            }
        } else {
            dmin[s0..s0 + len].copy_from_slice(&m[..len]);
            if K::COUNTS {
                for (a, v) in acc[s0..s0 + len].iter_mut().zip(v) {
                    *a += v;
                }
            }
        }
    }
}

/// Reusable buffers for [`Utility::accumulate`], owned by the caller (an
/// [`crate::Evaluator`] keeps one), so that evaluating a strategy allocates nothing once
/// the buffers have grown to the scenario count.
#[derive(Debug, Clone, Default)]
pub struct Scratch<const D: usize> {
    values: Vec<f64>,
    drones: Vec<Position<D>>,
    /// [`crate::MultiTarget`]'s per-target values (taken out while it calls the
    /// per-target utility, which may use the other buffers).
    pub(crate) multi: Vec<f64>,
}

impl<const D: usize> Scratch<D> {
    /// Empty buffers (they grow on first use).
    pub fn new() -> Self {
        Self::default()
    }

    /// Buffers sized for `scenarios` scenarios and `drones` drones.
    pub fn with_capacity(scenarios: usize, drones: usize) -> Self {
        Self {
            values: vec![0.0; 4 * scenarios],
            drones: vec![Position::<D>::zeros(); drones],
            multi: Vec::new(),
        }
    }

    /// Four buffers of `n` values each; their contents are unspecified.
    pub fn buffers(&mut self, n: usize) -> [&mut [f64]; 4] {
        if self.values.len() < 4 * n {
            self.values.resize(4 * n, 0.0);
        }
        let (a, rest) = self.values[..4 * n].split_at_mut(n);
        let (b, rest) = rest.split_at_mut(n);
        let (c, d) = rest.split_at_mut(n);
        [a, b, c, d]
    }

    /// A buffer of `m` positions; its contents are unspecified.
    pub fn drones(&mut self, m: usize) -> &mut [Position<D>] {
        if self.drones.len() < m {
            self.drones.resize(m, Position::<D>::zeros());
        }
        &mut self.drones[..m]
    }
}

/// A utility: how good the drones' positions are against the target's, the paper's
/// `U(x(t), x^D(t))` of section III.
///
/// One required method, the instantaneous utility; the mission utility (the discounted
/// sum over a horizon) and the batched evaluation over scenarios are provided. A utility
/// draws nothing and needs only positions. The trait is object-safe (`&dyn Utility<2>`,
/// `Box<dyn Utility<2>>`), and `&T` and `Box<T>` are utilities when `T` is.
///
/// # Math
///
/// ```text
/// mission utility   J = Σ_{h=0}^{H-1} γ^h U(x_h, x^D_h)
/// ```
///
/// # References
///
/// The paper, section III (eq. 10-11). Discounting long horizons: the non-myopic sensor
/// managers of Stone Soup.
pub trait Utility<const D: usize> {
    /// The instantaneous utility of the target at `target` and the drones at `drones`
    /// (metres). Must be invariant to the order of `drones`, and defined (finite) for an
    /// empty drone set.
    fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64;

    /// The mission utility `Σ_h γ^h U(target_path[h], strategy.at(h))` along one target
    /// path.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when the path's length is not the strategy's horizon.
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
            .map(|(h, x)| discount.weight(h) * self.instantaneous(x, strategy.at(h)))
            .sum())
    }

    /// `acc[s] += weight * U(target_s, drones_s)` for every scenario `s` of one step.
    ///
    /// The provided version calls [`Utility::instantaneous`] once per scenario; the
    /// built-in utilities override it with loops over scenarios that vectorise. An
    /// override must agree with the provided version (to rounding).
    ///
    /// # Panics
    ///
    /// If `acc.len() < batch.scenarios()`.
    fn accumulate(
        &self,
        batch: &StepBatch<'_, D>,
        weight: f64,
        acc: &mut [f64],
        scratch: &mut Scratch<D>,
    ) {
        let m = batch.drones().len();
        let drones = scratch.drones(m);
        for (s, a) in acc[..batch.scenarios()].iter_mut().enumerate() {
            for (j, d) in drones.iter_mut().enumerate() {
                *d = batch.drone(j, s);
            }
            *a += weight * self.instantaneous(&batch.target(s), drones);
        }
    }

    /// The per-drone decomposition of this utility, when it has one (all built-in
    /// utilities do; the default is `None`): a search that changes one drone at a time
    /// uses it to keep the other drones' contributions.
    fn separable(&self) -> Option<&dyn Separable<D>> {
        None
    }

    /// The per-drone looks of this utility, when it has them (the information utility
    /// does; the default is `None`): a search that changes one drone at a time keeps the
    /// other drones' looks ([`DroneLooks`]). A utility with a [`Utility::separable`]
    /// decomposition is evaluated through that one instead.
    fn looks(&self) -> Option<&dyn DroneLooks<D>> {
        None
    }
}

impl<const D: usize, T: Utility<D> + ?Sized> Utility<D> for &T {
    fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64 {
        (**self).instantaneous(target, drones)
    }
    fn mission(
        &self,
        target_path: &[Position<D>],
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<f64> {
        (**self).mission(target_path, strategy, discount)
    }
    fn accumulate(
        &self,
        batch: &StepBatch<'_, D>,
        weight: f64,
        acc: &mut [f64],
        scratch: &mut Scratch<D>,
    ) {
        (**self).accumulate(batch, weight, acc, scratch);
    }
    fn separable(&self) -> Option<&dyn Separable<D>> {
        (**self).separable()
    }
    fn looks(&self) -> Option<&dyn DroneLooks<D>> {
        (**self).looks()
    }
}

impl<const D: usize, T: Utility<D> + ?Sized> Utility<D> for Box<T> {
    fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64 {
        (**self).instantaneous(target, drones)
    }
    fn mission(
        &self,
        target_path: &[Position<D>],
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<f64> {
        (**self).mission(target_path, strategy, discount)
    }
    fn accumulate(
        &self,
        batch: &StepBatch<'_, D>,
        weight: f64,
        acc: &mut [f64],
        scratch: &mut Scratch<D>,
    ) {
        (**self).accumulate(batch, weight, acc, scratch);
    }
    fn separable(&self) -> Option<&dyn Separable<D>> {
        (**self).separable()
    }
    fn looks(&self) -> Option<&dyn DroneLooks<D>> {
        (**self).looks()
    }
}

//! The fixed scenario set of common random numbers: target paths and drone execution
//! noise, stored flat for evaluation.

use nalgebra::SVector;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use track_core::Forecast;

use crate::error::{Error, Result, non_negative};
use crate::traits::{Position, StepBatch};

/// A fixed set of `N` scenarios over a horizon of `H` steps: in each, a path of the
/// target `x_0 .. x_{H-1}` and, optionally, execution-noise offsets of `M` drones at
/// every step. Draw it once, then evaluate every candidate strategy on it (common random
/// numbers): differences between strategies are then not differences between noises.
///
/// Step `h = 0..H` is the forecast time `n + 1 + h`, as in [`crate::Strategy`].
///
/// Storage is component-major per step (`targets[(h D + c) N + s]`,
/// `noise[((h M + j) D + c) N + s]`), so that the loop over scenarios is contiguous and
/// vectorises.
///
/// ```
/// use nalgebra::Vector2;
/// use utility::Scenarios;
/// // Two scenarios, horizon 3: the target moving right at 1 or 2 m per step.
/// let paths = [1.0, 2.0].map(|v| (1..=3).map(|k| Vector2::new(v * k as f64, 0.0)).collect::<Vec<_>>());
/// let s = Scenarios::from_paths(3, &paths)?;
/// assert_eq!((s.len(), s.horizon()), (2, 3));
/// assert_eq!(s.target(1, 2), Vector2::new(6.0, 0.0));
/// # Ok::<(), utility::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Scenarios<const D: usize> {
    count: usize,
    horizon: usize,
    targets: Vec<f64>,
    drones: usize,
    noise: Option<Vec<f64>>,
    /// The targets after the first (several targets, [`Scenarios::with_targets`]):
    /// `extra[((h (K - 1) + k - 1) D + c) N + s]` for target `k = 1..K`; empty for one.
    extra: Vec<f64>,
    /// The number of targets `K` (1 unless [`Scenarios::with_targets`]).
    targets_count: usize,
}

impl<const D: usize> Scenarios<D> {
    /// Scenarios from target paths, each of `horizon` positions (metres).
    ///
    /// # Errors
    ///
    /// [`Error::Empty`] for `horizon = 0` or fewer than 2 paths (a standard error needs
    /// two); [`Error::DimensionMismatch`] for a path of another length;
    /// [`Error::NonFinite`] for a non-finite position (index `s * H + h`).
    pub fn from_paths<I, P>(horizon: usize, paths: I) -> Result<Self>
    where
        I: IntoIterator<Item = P>,
        P: AsRef<[Position<D>]>,
    {
        let paths: Vec<P> = paths.into_iter().collect();
        let count = paths.len();
        Self::from_sampler(count, horizon, |s, out| {
            let p = paths[s].as_ref();
            if p.len() != horizon {
                return Err(Error::DimensionMismatch {
                    what: "target path length (the horizon)",
                    expected: horizon,
                    found: p.len(),
                });
            }
            out.copy_from_slice(p);
            Ok(())
        })
    }

    /// `count` scenarios whose target paths a sampler writes: `fill(s, path)` fills the
    /// `horizon` positions of scenario `s` (a closure over a forecast and a generator, an
    /// ensemble, a simulator). The path buffer is reused, so the sampler allocates
    /// nothing.
    ///
    /// # Errors
    ///
    /// As [`Scenarios::from_paths`]; the sampler's own error is passed on.
    pub fn from_sampler<Fill>(count: usize, horizon: usize, mut fill: Fill) -> Result<Self>
    where
        Fill: FnMut(usize, &mut [Position<D>]) -> Result<()>,
    {
        if horizon == 0 {
            return Err(Error::Empty {
                what: "scenario horizon",
            });
        }
        if count < 2 {
            return Err(Error::Empty {
                what: "scenario set (at least 2 scenarios are needed for a standard error)",
            });
        }
        let mut targets = vec![0.0; count * horizon * D];
        let mut path = vec![Position::<D>::zeros(); horizon];
        for s in 0..count {
            fill(s, &mut path)?;
            for (h, x) in path.iter().enumerate() {
                for c in 0..D {
                    if !x[c].is_finite() {
                        return Err(Error::NonFinite {
                            what: "scenario target position",
                            index: s * horizon + h,
                        });
                    }
                    targets[(h * D + c) * count + s] = x[c];
                }
            }
        }
        Ok(Self {
            count,
            horizon,
            targets,
            drones: 0,
            noise: None,
            extra: Vec::new(),
            targets_count: 1,
        })
    }

    /// `count` scenarios drawn from a forecast of the target's state: whole paths are
    /// sampled (so the steps are correlated as the forecast says), and the first `D`
    /// components of each state are the position (the target state is positions then
    /// velocities). The horizon is the forecast's.
    ///
    /// # Errors
    ///
    /// [`Error::StateTooSmall`] when `S < D`; as [`Scenarios::from_sampler`]; a
    /// [`track_core::Error`] of the forecast.
    pub fn from_forecast<const S: usize, R: Rng + ?Sized>(
        forecast: &Forecast<f64, S>,
        count: usize,
        rng: &mut R,
    ) -> Result<Self> {
        Self::from_forecast_horizon(forecast, forecast.horizon(), count, rng)
    }

    /// As [`Scenarios::from_forecast`] with the first `horizon` steps of the forecast only
    /// (a planner whose horizon is shorter than the forecast's). Whole forecast paths are
    /// still drawn, so with the same generator state the scenarios are the first
    /// `horizon` steps of those of [`Scenarios::from_forecast`].
    ///
    /// # Errors
    ///
    /// [`Error::Empty`] for `horizon = 0`; [`Error::DimensionMismatch`] for a `horizon`
    /// beyond the forecast's; as [`Scenarios::from_forecast`].
    pub fn from_forecast_horizon<const S: usize, R: Rng + ?Sized>(
        forecast: &Forecast<f64, S>,
        horizon: usize,
        count: usize,
        rng: &mut R,
    ) -> Result<Self> {
        if S < D {
            return Err(Error::StateTooSmall {
                state: S,
                dimension: D,
            });
        }
        if horizon > forecast.horizon() {
            return Err(Error::DimensionMismatch {
                what: "scenario horizon (at most the forecast's)",
                expected: forecast.horizon(),
                found: horizon,
            });
        }
        let mut state_path = vec![SVector::<f64, S>::zeros(); forecast.horizon()];
        Self::from_sampler(count, horizon, |_, out| {
            forecast.sample_path_into(rng, &mut state_path)?;
            for (o, x) in out.iter_mut().zip(&state_path) {
                *o = Position::<D>::from_fn(|c, _| x[c]);
            }
            Ok(())
        })
    }

    /// Adds execution noise for `drones` drones: `fill(s, offsets)` writes the offsets of
    /// scenario `s`, `offsets[h * M + j]` for drone `j` at step `h` (metres). In scenario
    /// `s` drone `j` is then at `strategy.at(h)[j] + offset`. Use it to feed offsets
    /// rolled out through the drones' dynamics.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite offset (index `(s H + h) M + j`); the
    /// sampler's own error.
    pub fn with_drone_noise<Fill>(mut self, drones: usize, mut fill: Fill) -> Result<Self>
    where
        Fill: FnMut(usize, &mut [Position<D>]) -> Result<()>,
    {
        let (n, hz, m) = (self.count, self.horizon, drones);
        let mut noise = vec![0.0; n * hz * m * D];
        let mut buf = vec![Position::<D>::zeros(); hz * m];
        for s in 0..n {
            fill(s, &mut buf)?;
            for h in 0..hz {
                for j in 0..m {
                    let o = &buf[h * m + j];
                    for c in 0..D {
                        if !o[c].is_finite() {
                            return Err(Error::NonFinite {
                                what: "drone execution noise offset",
                                index: (s * hz + h) * m + j,
                            });
                        }
                        noise[(((h * m + j) * D) + c) * n + s] = o[c];
                    }
                }
            }
        }
        self.drones = m;
        self.noise = Some(noise);
        Ok(self)
    }

    /// Adds independent isotropic Gaussian execution noise, `N(0, σ² I)` per drone per
    /// step, `σ` in metres.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a negative or non-finite `σ`.
    pub fn with_gaussian_drone_noise<R: Rng + ?Sized>(
        self,
        drones: usize,
        std_dev: f64,
        rng: &mut R,
    ) -> Result<Self> {
        let sd = non_negative("drone noise standard deviation", std_dev)?;
        self.with_drone_noise(drones, |_, out| {
            for o in out.iter_mut() {
                *o = Position::<D>::from_fn(|_, _| {
                    let z: f64 = StandardNormal.sample(rng);
                    sd * z
                });
            }
            Ok(())
        })
    }

    /// Adds random-walk execution noise: each drone's offset starts at 0 before step 0
    /// and gains an independent `N(0, σ² I)` increment at every step, so the position
    /// error grows like `σ sqrt(h + 1)` as an uncorrected drift does.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a negative or non-finite `σ`.
    pub fn with_random_walk_drone_noise<R: Rng + ?Sized>(
        self,
        drones: usize,
        std_dev_per_step: f64,
        rng: &mut R,
    ) -> Result<Self> {
        let sd = non_negative("drone noise standard deviation", std_dev_per_step)?;
        self.with_drone_noise(drones, |_, out| {
            for h in 0..out.len() / drones.max(1) {
                for j in 0..drones {
                    let step = Position::<D>::from_fn(|_, _| {
                        let z: f64 = StandardNormal.sample(rng);
                        sd * z
                    });
                    out[h * drones + j] = if h == 0 {
                        step
                    } else {
                        out[(h - 1) * drones + j] + step
                    };
                }
            }
            Ok(())
        })
    }

    /// The same scenarios with further targets: scenario `s` of `others[k - 1]` is the
    /// path of target `k` in scenario `s` (`k = 1..K`, `K = 1 + others.len()`); this
    /// set's own paths are target 0, and its execution noise (if any) is kept. A
    /// utility over several targets ([`crate::MultiTarget`]) scores them all; a
    /// single-target utility scores target 0 only, as before.
    ///
    /// The scenarios of the targets are joint: draw them so that scenario `s` of every
    /// set belongs to the same world (independent targets: independent draws).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when a set has another scenario count or horizon;
    /// [`Error::InvalidParameter`] when this set already has several targets or a set
    /// in `others` has.
    pub fn with_targets(mut self, others: &[Scenarios<D>]) -> Result<Self> {
        if self.targets_count != 1 || others.iter().any(|o| o.targets_count != 1) {
            return Err(Error::InvalidParameter {
                name: "target count of a scenario set given to with_targets",
                value: self.targets_count.max(2) as f64,
                reason: "each set must hold exactly one target",
            });
        }
        for o in others {
            if o.count != self.count {
                return Err(Error::DimensionMismatch {
                    what: "scenario count of a further target (the first target's)",
                    expected: self.count,
                    found: o.count,
                });
            }
            if o.horizon != self.horizon {
                return Err(Error::DimensionMismatch {
                    what: "horizon of a further target (the first target's)",
                    expected: self.horizon,
                    found: o.horizon,
                });
            }
        }
        let (n, k1) = (self.count, others.len());
        let step = D * n;
        let mut extra = Vec::with_capacity(self.horizon * k1 * step);
        for h in 0..self.horizon {
            for o in others {
                extra.extend_from_slice(&o.targets[h * step..(h + 1) * step]);
            }
        }
        self.extra = extra;
        self.targets_count = 1 + k1;
        Ok(self)
    }

    /// The number of targets `K` in every scenario (1 unless [`Scenarios::with_targets`]).
    pub fn targets(&self) -> usize {
        self.targets_count
    }

    /// Target `k` of scenario `s` at step `h` (`k = 0` is [`Scenarios::target`]).
    ///
    /// # Panics
    ///
    /// If `k >= K`, `s >= N` or `h >= H`.
    pub fn target_of(&self, k: usize, s: usize, h: usize) -> Position<D> {
        assert!(k < self.targets_count, "target index out of range");
        if k == 0 {
            return self.target(s, h);
        }
        assert!(
            s < self.count && h < self.horizon,
            "scenario index out of range"
        );
        let (n, k1) = (self.count, self.targets_count - 1);
        Position::<D>::from_fn(|c, _| self.extra[((h * k1 + k - 1) * D + c) * n + s])
    }

    /// The number of scenarios `N`.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Always false: a scenario set holds at least two scenarios.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The horizon `H`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The number of drones with execution noise (`None` without noise).
    pub fn noisy_drones(&self) -> Option<usize> {
        self.noise.as_ref().map(|_| self.drones)
    }

    /// The target of scenario `s` at step `h`.
    ///
    /// # Panics
    ///
    /// If `s >= N` or `h >= H`.
    pub fn target(&self, s: usize, h: usize) -> Position<D> {
        assert!(
            s < self.count && h < self.horizon,
            "scenario index out of range"
        );
        Position::<D>::from_fn(|c, _| self.targets[(h * D + c) * self.count + s])
    }

    /// The execution-noise offset of drone `j` in scenario `s` at step `h` (zero without
    /// noise).
    ///
    /// # Panics
    ///
    /// If `s >= N`, `h >= H`, or noise is present and `j >= M`.
    pub fn drone_offset(&self, s: usize, h: usize, j: usize) -> Position<D> {
        assert!(
            s < self.count && h < self.horizon,
            "scenario index out of range"
        );
        match &self.noise {
            None => Position::<D>::zeros(),
            Some(noise) => {
                assert!(j < self.drones, "drone index out of range");
                let n = self.count;
                Position::<D>::from_fn(|c, _| noise[((h * self.drones + j) * D + c) * n + s])
            }
        }
    }

    /// Component `c` of the target at step `h` in every scenario (`N` values, metres);
    /// `None` when `h >= H` or `c >= D`.
    pub fn target_component(&self, h: usize, c: usize) -> Option<&[f64]> {
        let n = self.count;
        (h < self.horizon && c < D).then(|| &self.targets[(h * D + c) * n..(h * D + c + 1) * n])
    }

    /// Component `c` of drone `j`'s execution-noise offset at step `h` in every scenario
    /// (`N` values, metres); `None` without noise or when an index is out of range.
    pub fn noise_component(&self, h: usize, j: usize, c: usize) -> Option<&[f64]> {
        let n = self.count;
        let noise = self.noise.as_deref()?;
        (h < self.horizon && j < self.drones && c < D).then(|| {
            let base = ((h * self.drones + j) * D + c) * n;
            &noise[base..base + n]
        })
    }

    /// `out[s] = |x_{s,h} - (position + ε^j_{s,h})|²`, square metres: the squared
    /// distance from the target of every scenario at step `h` to drone `j` at the nominal
    /// `position` plus its execution noise in that scenario (none without noise). With
    /// [`crate::Separable::lanes_into`], one drone's contribution to a utility.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when `h >= H`, when the scenarios carry noise and `j >=
    /// M`, or when `out.len()` is not `N`; [`Error::NonFinite`] for a non-finite position.
    pub fn squared_distances_into(
        &self,
        h: usize,
        j: usize,
        position: &Position<D>,
        out: &mut [f64],
    ) -> Result<()> {
        if h >= self.horizon {
            return Err(Error::DimensionMismatch {
                what: "step (below the scenarios' horizon)",
                expected: self.horizon,
                found: h,
            });
        }
        if self.noise.is_some() && j >= self.drones {
            return Err(Error::DimensionMismatch {
                what: "drone index (below the scenarios' noisy drones)",
                expected: self.drones,
                found: j,
            });
        }
        if out.len() != self.count {
            return Err(Error::DimensionMismatch {
                what: "output buffer (one value per scenario)",
                expected: self.count,
                found: out.len(),
            });
        }
        if !position.iter().all(|x| x.is_finite()) {
            return Err(Error::NonFinite {
                what: "drone position",
                index: j,
            });
        }
        let n = self.count;
        let targets = &self.targets[h * D * n..(h + 1) * D * n];
        for c in 0..D {
            let t = &targets[c * n..(c + 1) * n];
            let pc = position[c];
            match &self.noise {
                None => {
                    for (q, &t) in out.iter_mut().zip(t) {
                        let e = t - pc;
                        *q = if c == 0 { e * e } else { *q + e * e };
                    }
                }
                Some(z) => {
                    let base = ((h * self.drones + j) * D + c) * n;
                    let o = &z[base..base + n];
                    for ((q, &t), &o) in out.iter_mut().zip(t).zip(o) {
                        let e = t - (pc + o);
                        *q = if c == 0 { e * e } else { *q + e * e };
                    }
                }
            }
        }
        Ok(())
    }

    /// The batch of step `h` for the drones at `drones` (a strategy's step).
    pub(crate) fn batch<'a>(&'a self, h: usize, drones: &'a [Position<D>]) -> StepBatch<'a, D> {
        let n = self.count;
        let m = drones.len();
        let k1 = self.targets_count - 1;
        StepBatch {
            step: h,
            scenarios: n,
            targets: &self.targets[h * D * n..(h + 1) * D * n],
            extra: &self.extra[h * k1 * D * n..(h + 1) * k1 * D * n],
            drones,
            noise: self
                .noise
                .as_deref()
                .map(|z| &z[h * m * D * n..(h + 1) * m * D * n]),
        }
    }
}

//! The common random numbers of one plan: target paths and drone deviations, stored per
//! step so that a change late in the horizon is re-evaluated only where it matters.

use nalgebra::SVector;
use rand::Rng;
use swarm_dyn::{Command, RolloutSampler};
use track_core::Gaussian;
use utility::{Position, Scenarios, Utility};

use crate::error::{Error, Result, check_finite_slice, checked_size, try_vec};
use crate::problem::Problem;

/// The fixed scenario set every candidate of one plan is evaluated on (common random
/// numbers): `N` target paths over the horizon `T` and, optionally, the `Nd` drones'
/// execution deviations.
///
/// # Math
///
/// Target paths are whole paths of the forecast (`Forecast::sample_path_into`, the first
/// `D` components, truncated to `T` steps). A drone's deviation from its mean rollout
/// does not depend on its commands (the model is linear and the command known):
///
/// ```text
/// x_k - m_k = e_k = E e_{k-1} + w_{k-1},   e_0 ~ N(0, P_0),  w ~ N(0, Q)   (paper eq. 8)
/// ```
///
/// so it is drawn once per scenario (`RolloutSampler` from `N(0, P_0)` under zero
/// commands) and added to every candidate's mean positions: in scenario `s` drone `i`
/// is at `p^i_h(u) + ε^i_{s,h}` with `ε` the position part of `e`.
///
/// Reproducible: [`PlanningScenarios::draw`] draws, in order, the `N` target paths, then
/// for each scenario the deviations of drones `0 .. Nd` (`S` normals for `e_0`, then `S`
/// per step), then, with a wind ([`Problem::with_wind`]), one drift path per scenario
/// (`swarm_dyn::WindDrift::sample_drift_into`), subtracted from the target path (the air
/// frame).
///
/// Storage: one `utility::Scenarios` over the whole horizon (component-major per step),
/// from which a planner evaluates only the steps a change affects.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanningScenarios<const D: usize> {
    drones: usize,
    inner: Scenarios<D>,
}

impl<const D: usize> PlanningScenarios<D> {
    /// Draws the scenarios of `problem` (its [`crate::EvaluationSettings`]).
    ///
    /// # Errors
    ///
    /// [`Error::Track`] if the forecast cannot be sampled; [`Error::Dynamics`] for a
    /// start covariance that is not one; [`Error::TooLarge`] when `N T` or `N T Nd`
    /// overflows or cannot be allocated; as [`PlanningScenarios::from_parts`].
    pub fn draw<U, R, const S: usize>(problem: &Problem<'_, U, S, D>, rng: &mut R) -> Result<Self>
    where
        U: Utility<D> + ?Sized,
        R: Rng + ?Sized,
    {
        let (n, t, nd) = (
            problem.evaluation.scenarios,
            problem.horizon,
            problem.drones(),
        );
        let forecast = problem.forecast;
        let mut path = vec![SVector::<f64, S>::zeros(); forecast.horizon()];
        let nt = checked_size("scenario targets (scenarios x horizon)", &[n, t])?;
        let ntd = checked_size(
            "scenario drone offsets (scenarios x horizon x drones)",
            &[n, t, nd],
        )?;
        let mut targets = try_vec("scenario targets (scenarios x horizon)", nt)?;
        for _ in 0..n {
            forecast.sample_path_into(rng, &mut path)?;
            targets.extend(
                path[..t]
                    .iter()
                    .map(|x| Position::<D>::from_fn(|c, _| x[c])),
            );
        }
        let offsets = if problem.evaluation.drone_noise {
            let samplers = (0..nd)
                .map(|i| {
                    let start = Gaussian {
                        mean: SVector::<f64, S>::zeros(),
                        cov: problem.starts[i].cov,
                    };
                    RolloutSampler::new(problem.model(i), &start)
                })
                .collect::<core::result::Result<Vec<_>, _>>()?;
            let zero = vec![Command::<D>::zero(); t];
            let mut states = vec![SVector::<f64, S>::zeros(); t];
            let mut offsets =
                try_vec("scenario drone offsets (scenarios x horizon x drones)", ntd)?;
            offsets.resize(ntd, Position::<D>::zeros());
            for s in 0..n {
                for (i, sampler) in samplers.iter().enumerate() {
                    sampler.sample_into(&zero, rng, &mut states)?;
                    for (h, e) in states.iter().enumerate() {
                        offsets[(s * t + h) * nd + i] = Position::<D>::from_fn(|c, _| e[c]);
                    }
                }
            }
            Some(offsets)
        } else {
            None
        };
        if let Some(wind) = problem.wind {
            // The wind's uncertainty, drawn last (the still-air draws are unchanged): in
            // the air frame the target of scenario s is its path minus a drift path.
            let mut drift = vec![SVector::<f64, D>::zeros(); t];
            for s in 0..n {
                wind.sample_drift_into(rng, &mut drift);
                for (h, d) in drift.iter().enumerate() {
                    targets[s * t + h] -= d;
                }
            }
        }
        let mut planning = Self::from_parts(t, nd, targets, offsets)?;
        if problem.targets.len() > 1 {
            if problem.wind.is_some() {
                return Err(Error::Unsupported("several targets together with a wind"));
            }
            // Several targets, drawn after everything else (so that the first target's
            // scenarios are those of the same problem with one target): N paths of
            // target 1, then of target 2, ..., independently (the targets' forecasts are
            // independent).
            let mut others = Vec::with_capacity(problem.targets.len() - 1);
            for f in &problem.targets[1..] {
                let mut path = vec![SVector::<f64, S>::zeros(); f.horizon()];
                let mut paths = try_vec("scenario targets (scenarios x horizon)", nt)?;
                for _ in 0..n {
                    f.sample_path_into(rng, &mut path)?;
                    paths.extend(
                        path[..t]
                            .iter()
                            .map(|x| Position::<D>::from_fn(|c, _| x[c])),
                    );
                }
                check_finite_slice(&paths, "scenario target")?;
                others.push(Scenarios::from_paths(
                    t,
                    (0..n).map(|s| &paths[s * t..(s + 1) * t]),
                )?);
            }
            planning.inner = planning.inner.with_targets(&others)?;
        }
        Ok(planning)
    }

    /// The number of targets `K` in every scenario (1 but for
    /// [`crate::Problem::new_multi`]).
    pub fn targets(&self) -> usize {
        self.inner.targets()
    }

    /// Scenarios from given data (a replay, another sampler): `targets[s T + h]` the
    /// target of scenario `s` at step `h = 0..T` (forecast time `n + 1 + h`), and
    /// optionally `offsets[(s T + h) Nd + i]` the deviation of drone `i`.
    ///
    /// # Errors
    ///
    /// [`Error::ZeroHorizon`]; [`Error::NoDrones`]; [`Error::DimensionMismatch`] when the
    /// lengths are not `N T` and `N T Nd`; [`Error::InvalidSetting`] for fewer than 2
    /// scenarios; [`Error::NonFinite`]; [`Error::TooLarge`] when `N T Nd` overflows.
    pub fn from_parts(
        horizon: usize,
        drones: usize,
        targets: Vec<Position<D>>,
        offsets: Option<Vec<Position<D>>>,
    ) -> Result<Self> {
        if horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        if drones == 0 {
            return Err(Error::NoDrones);
        }
        if !targets.len().is_multiple_of(horizon) {
            return Err(Error::DimensionMismatch {
                what: "scenario targets (scenarios x horizon)",
                expected: (targets.len() / horizon)
                    .saturating_add(1)
                    .saturating_mul(horizon),
                found: targets.len(),
            });
        }
        let count = targets.len() / horizon;
        crate::error::setting(
            "scenarios",
            count as f64,
            count >= 2,
            "at least 2 scenarios are needed for a standard error",
        )?;
        check_finite_slice(&targets, "scenario target")?;
        if let Some(o) = &offsets {
            let expected = checked_size(
                "scenario drone offsets (scenarios x horizon x drones)",
                &[count, horizon, drones],
            )?;
            if o.len() != expected {
                return Err(Error::DimensionMismatch {
                    what: "scenario drone offsets (scenarios x horizon x drones)",
                    expected,
                    found: o.len(),
                });
            }
            check_finite_slice(o, "scenario drone offset")?;
        }
        let mut inner = Scenarios::from_paths(
            horizon,
            (0..count).map(|s| &targets[s * horizon..(s + 1) * horizon]),
        )?;
        if let Some(o) = &offsets {
            inner = inner.with_drone_noise(drones, |s, out| {
                out.copy_from_slice(&o[s * horizon * drones..(s + 1) * horizon * drones]);
                Ok(())
            })?;
        }
        Ok(Self { drones, inner })
    }

    /// The number of scenarios `N`.
    pub fn len(&self) -> usize {
        self.inner.len()
    }

    /// Always false (at least two scenarios).
    pub fn is_empty(&self) -> bool {
        self.inner.is_empty()
    }

    /// The horizon `T`.
    pub fn horizon(&self) -> usize {
        self.inner.horizon()
    }

    /// The number of drones `Nd` the deviations are for.
    pub fn drones(&self) -> usize {
        self.drones
    }

    /// Whether the scenarios carry drone deviations.
    pub fn has_drone_noise(&self) -> bool {
        self.inner.noisy_drones().is_some()
    }

    /// The scenarios as one `utility::Scenarios` over the whole horizon (with the drone
    /// deviations as its execution noise): for an independent evaluation with
    /// `utility::Evaluator`, or for figures.
    pub fn scenarios(&self) -> &Scenarios<D> {
        &self.inner
    }

    /// The target of scenario `s` at step `h` (0-based).
    ///
    /// # Panics
    ///
    /// If `s >= N` or `h >= T`.
    pub fn target(&self, s: usize, h: usize) -> Position<D> {
        self.inner.target(s, h)
    }

    /// The deviation of drone `i` in scenario `s` at step `h` (zero without noise).
    ///
    /// # Panics
    ///
    /// If an index is out of range.
    pub fn offset(&self, s: usize, h: usize, i: usize) -> Position<D> {
        assert!(i < self.drones, "drone index out of range");
        self.inner.drone_offset(s, h, i)
    }

    /// A copy of [`PlanningScenarios::scenarios`]. Allocates.
    ///
    /// # Errors
    ///
    /// Never (kept for compatibility; prefer [`PlanningScenarios::scenarios`]).
    pub fn full_horizon(&self) -> Result<Scenarios<D>> {
        Ok(self.inner.clone())
    }
}

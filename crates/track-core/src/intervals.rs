//! Per-step models of a timestamped log with one discretisation per *distinct* interval.
//!
//! [`crate::IrregularModel::models_for_times`] builds one [`LinearGaussian`] per fix: a
//! closed-form discretisation (paper eq. 3-5), a validation of `T` and `Q` and a
//! structure detection each. Radar logs repeat a few intervals (a nominal period, its
//! multiples after lost fixes, a little jitter quantised by the clock), so a source that
//! discretises each distinct interval once and maps every step to its interval does the
//! same work `d` times instead of `n` times. An evaluator that changes the model's
//! parameters (a maximum-likelihood fit, a sampler's proposal) keeps the map and the
//! buffer of models across evaluations with [`IntervalModels::refresh`].
//!
//! The models are those of [`crate::IrregularModel::model_for`] at the same interval
//! `t_k - t_{k-1}` (the same floating-point value), so every filter over this source gives
//! bit for bit the output of the filter over `models_for_times`.

use crate::continuous::KinematicTerms;
use crate::filter::StepModels;
use crate::linalg::{Real, to_f64};
use crate::{Error, IrregularModel, LinearGaussian, Result};

/// The distinct intervals of a timestamped log and the interval of each step.
///
/// Built once per log ([`IntervalIndex::new`]); the intervals are the exact differences
/// `t_k - t_{k-1}` (`t_0` the prior's time), compared for equality as numbers, so two
/// steps share a slot only when their intervals are the same floating-point value.
#[derive(Debug, Clone, PartialEq)]
pub struct IntervalIndex<T: Real> {
    distinct: Vec<T>,
    slot: Vec<usize>,
}

impl<T: Real> IntervalIndex<T> {
    /// The index of fixes at `times` (seconds, strictly increasing) after a prior at `t0`.
    ///
    /// # Errors
    ///
    /// As [`crate::IrregularModel::models_for_times`]: [`Error::EmptySequence`] for no
    /// times; [`Error::NonFinite`] for a non-finite time; [`Error::InvalidParameter`] when
    /// the times do not increase strictly.
    pub fn new(t0: T, times: &[T]) -> Result<Self> {
        if times.is_empty() {
            return Err(Error::EmptySequence { what: "fix times" });
        }
        let mut steps = Vec::with_capacity(times.len());
        let mut prev = t0;
        for (k, &t) in times.iter().enumerate() {
            if !t.is_finite() {
                return Err(Error::NonFinite {
                    what: "fix time",
                    index: k,
                });
            }
            let dt = t - prev;
            if dt <= T::zero() {
                return Err(Error::InvalidParameter {
                    name: "fix time",
                    value: to_f64(t),
                    reason: "times must increase strictly (and follow the prior's time)",
                });
            }
            steps.push((dt, k));
            prev = t;
        }
        // Every dt is finite and > 0, so the order is total.
        steps.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(core::cmp::Ordering::Equal));
        let mut distinct: Vec<T> = Vec::new();
        let mut slot = vec![0; times.len()];
        for &(dt, k) in &steps {
            if distinct.last() != Some(&dt) {
                distinct.push(dt);
            }
            slot[k] = distinct.len() - 1;
        }
        Ok(Self { distinct, slot })
    }

    /// The distinct intervals, increasing.
    pub fn distinct(&self) -> &[T] {
        &self.distinct
    }

    /// The number of steps (fixes).
    pub fn steps(&self) -> usize {
        self.slot.len()
    }

    /// The slot in [`IntervalIndex::distinct`] of step `k` (1-based).
    ///
    /// # Panics
    ///
    /// For `k = 0` or `k` beyond [`IntervalIndex::steps`] (an internal index, never user
    /// data: the batch functions check the number of steps first).
    #[inline]
    pub fn slot(&self, k: usize) -> usize {
        self.slot[k - 1]
    }

    /// The interval of step `k` (1-based), seconds.
    ///
    /// # Panics
    ///
    /// As [`IntervalIndex::slot`].
    #[inline]
    pub fn interval(&self, k: usize) -> T {
        self.distinct[self.slot(k)]
    }
}

/// Step models over a timestamped log, one [`LinearGaussian`] per distinct interval: a
/// [`StepModels`] source (as `&IntervalModels`) equal, step for step, to
/// [`crate::IrregularModel::models_for_times`]'s models.
///
/// ```
/// use track_core::{ContinuousModel, IrregularModel, StepModels};
/// use nalgebra::{Matrix2, Matrix2x4};
/// let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
/// let r = Matrix2::identity() * 16.0;
/// let model = IrregularModel::new(ContinuousModel::viscous(0.1, 0.5).unwrap(), 1.0, c, r).unwrap();
/// let times = [1.0, 2.0, 3.5, 4.5, 6.0];
/// let mut steps = model.interval_models(0.0, &times).unwrap();
/// assert_eq!(steps.index().distinct(), &[1.0, 1.5]); // two discretisations, not five
/// let per_fix = model.models_for_times(0.0, &times).unwrap();
/// for k in 1..=5 {
///     assert_eq!((&steps).at(k), &per_fix[k - 1]);
/// }
/// // A new viscosity: the same map, the models recomputed in place.
/// let other = IrregularModel::new(ContinuousModel::viscous(0.3, 0.5).unwrap(), 1.0, c, r).unwrap();
/// steps.refresh(&other).unwrap();
/// assert_eq!((&steps).at(3), &other.models_for_times(0.0, &times).unwrap()[2]);
/// ```
#[derive(Debug, Clone)]
pub struct IntervalModels<T: Real, const S: usize, const M: usize> {
    index: IntervalIndex<T>,
    models: Vec<LinearGaussian<T, S, M>>,
    /// For a position-velocity model, the closed form's `q`-free terms of every distinct
    /// interval at the last [`TERMS_KEPT`] viscosities, the most recent first: a
    /// refresh at a viscosity seen lately (a fit's central differences in `q` and `σ`, its
    /// observed information) only multiplies them by the new intensity.
    terms: Vec<(T, Vec<KinematicTerms<T>>)>,
}

/// The viscosities whose interval terms [`IntervalModels`] keeps: three, the `g` of a
/// point and of its two central differences in `ln g` (a gradient's or an observed
/// information's evaluations use no others).
const TERMS_KEPT: usize = 3;

impl<T: Real, const S: usize, const M: usize> PartialEq for IntervalModels<T, S, M> {
    /// The index and the models (the kept terms are a cache).
    fn eq(&self, other: &Self) -> bool {
        self.index == other.index && self.models == other.models
    }
}

impl<T: Real, const S: usize, const M: usize> IntervalModels<T, S, M> {
    /// The models of `model` over each distinct interval of `index`.
    ///
    /// # Errors
    ///
    /// As [`crate::IrregularModel::model_for`] (a discretisation that fails numerically).
    pub fn new(index: IntervalIndex<T>, model: &IrregularModel<T, S, M>) -> Result<Self> {
        let mut out = Self {
            models: Vec::with_capacity(index.distinct.len()),
            index,
            terms: Vec::new(),
        };
        out.refresh(model)?;
        Ok(out)
    }

    /// Recomputes the models from `model` (new parameters), keeping the index and the
    /// buffer. On an error the source is left with fewer models than intervals and must
    /// be refreshed again before use (the batch functions are never handed it then: the
    /// error is returned first).
    ///
    /// # Errors
    ///
    /// As [`crate::IrregularModel::model_for`].
    pub fn refresh(&mut self, model: &IrregularModel<T, S, M>) -> Result<()> {
        let Some((g, q)) = model.continuous().kinematic_parameters() else {
            self.models.clear();
            for &dt in &self.index.distinct {
                self.models.push(model.model_for(dt)?.into_owned());
            }
            return Ok(());
        };
        // The position-velocity family: `model_for`'s closed form from kept terms (the
        // same numbers: `KinematicTerms` is the closed form's first half), the models
        // overwritten in place.
        let hit = self.terms.iter().position(|(kept, _)| *kept == g);
        match hit {
            Some(i) => self.terms[..=i].rotate_right(1),
            None => {
                let mut fresh = if self.terms.len() == TERMS_KEPT {
                    self.terms.pop().map(|(_, v)| v).unwrap_or_default()
                } else {
                    Vec::with_capacity(self.index.distinct.len())
                };
                KinematicTerms::fill(g, &self.index.distinct, &mut fresh);
                self.terms.insert(0, (g, fresh));
            }
        }
        let nominal = model.nominal();
        self.models
            .resize(self.index.distinct.len(), nominal.clone());
        let terms = &self.terms[0].1;
        for ((slot, &dt), t) in self.models.iter_mut().zip(&self.index.distinct).zip(terms) {
            // The nominal model is a closed form itself (`IrregularModel::new`), so its
            // copy has the closed form's pattern for `overwrite_kinematic`.
            slot.clone_from(nominal);
            if !slot.overwrite_kinematic(t.assemble(q, dt))
                && let Err(e) = slot.set_kinematic_terms(t, q, dt, T::one())
            {
                self.models.clear();
                return Err(e);
            }
        }
        Ok(())
    }

    /// The map from steps to intervals.
    pub fn index(&self) -> &IntervalIndex<T> {
        &self.index
    }

    /// The model of each distinct interval, in the order of
    /// [`IntervalIndex::distinct`].
    pub fn distinct_models(&self) -> &[LinearGaussian<T, S, M>] {
        &self.models
    }
}

impl<T: Real, const S: usize, const M: usize> StepModels<T, S, M> for &IntervalModels<T, S, M> {
    #[inline]
    fn at(&self, k: usize) -> &LinearGaussian<T, S, M> {
        &self.models[self.index.slot(k)]
    }
    fn steps(&self) -> Option<usize> {
        Some(self.index.steps())
    }
}

//! The sampling problem: models, prior and fixes of one track.

use nalgebra::{SMatrix, SVector};
use track_core::{ControlInputs, Fix, FusedStep, Gaussian, LinearGaussian, SensorFix};

use crate::{Error, Result};

/// The model of the transition into each step and of its fix: one for all steps, or one
/// per step (irregular radar intervals).
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Models<const S: usize, const M: usize> {
    Constant(LinearGaussian<f64, S, M>),
    PerStep {
        steps: Vec<LinearGaussian<f64, S, M>>,
        forecast: LinearGaussian<f64, S, M>,
    },
}

/// One track to be sampled: the Bayesian network of paper Fig. 1.
///
/// # Math
///
/// ```text
/// x_0 ~ N(m0, P0)
/// x_k = T_k x_{k-1} + φ_k,   φ_k ~ N(0, Q_k)        k = 1..n   (paper eq. 3)
/// y_k = C_k x_k + M_k,       M_k ~ N(0, R_k)        observed components only (eq. 6)
/// ```
///
/// The posterior `p(x_{0:n} | y_{1:n})` is what the samplers draw from; the model of
/// step `n + h` (the posterior predictive) is the constant model, or the `forecast` model
/// given with per-step models.
///
/// With known control inputs ([`StateSpace::with_inputs`]) the transition is
/// `x_k = T_k x_{k-1} + b_k + φ_k`, `b_k = B u_k` (the forecast steps' `b_{n+h}` from the
/// same source): every sampler, and every noise level they learn, uses it.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace<const S: usize, const M: usize> {
    pub(crate) models: Models<S, M>,
    pub(crate) prior: Gaussian<f64, S>,
    pub(crate) fixes: Vec<Fix<f64, M>>,
    /// The known inputs `b_1 .. b_N`, `N >= n` (`None`: none).
    pub(crate) inputs: Option<ControlInputs<f64, S>>,
    /// With other sensors' fixes ([`StateSpace::with_sensor_fixes`]): one fused step per
    /// fix, its radar part equal to `fixes[k-1]`; empty for the radar-only network.
    pub(crate) fused: Vec<FusedStep<f64, M>>,
}

impl<const S: usize, const M: usize> StateSpace<S, M> {
    /// A track with one model for every step.
    ///
    /// # Errors
    ///
    /// [`track_core::Error::EmptySequence`] (wrapped) for no fixes; the errors of
    /// [`Gaussian::validate`] for a bad prior; [`track_core::Error::NonFinite`] for a
    /// non-finite observed component.
    pub fn new(
        model: LinearGaussian<f64, S, M>,
        prior: Gaussian<f64, S>,
        fixes: Vec<Fix<f64, M>>,
    ) -> Result<Self> {
        Self::checked(Models::Constant(model), prior, fixes)
    }

    /// A track with one model per step (`steps[k-1]` carries `x_{k-1}` to `x_k` and
    /// observes `y_k`) and the model of the forecast steps.
    ///
    /// # Errors
    ///
    /// As [`StateSpace::new`], and [`track_core::Error::DimensionMismatch`] when the
    /// number of step models is not the number of fixes.
    pub fn with_step_models(
        steps: Vec<LinearGaussian<f64, S, M>>,
        forecast: LinearGaussian<f64, S, M>,
        prior: Gaussian<f64, S>,
        fixes: Vec<Fix<f64, M>>,
    ) -> Result<Self> {
        if steps.len() != fixes.len() {
            return Err(track_core::Error::DimensionMismatch {
                what: "per-step models (one per fix)",
                expected: fixes.len(),
                found: steps.len(),
            }
            .into());
        }
        Self::checked(Models::PerStep { steps, forecast }, prior, fixes)
    }

    fn checked(
        models: Models<S, M>,
        prior: Gaussian<f64, S>,
        fixes: Vec<Fix<f64, M>>,
    ) -> Result<Self> {
        if fixes.is_empty() {
            return Err(track_core::Error::EmptySequence { what: "fixes" }.into());
        }
        prior.validate()?;
        for (i, f) in fixes.iter().enumerate() {
            for j in 0..M {
                if let Some(v) = f.get(j)
                    && !v.is_finite()
                {
                    return Err(track_core::Error::NonFinite {
                        what: "fix",
                        index: i + 1,
                    }
                    .into());
                }
            }
        }
        Ok(Self {
            models,
            prior,
            fixes,
            inputs: None,
            fused: Vec::new(),
        })
    }

    /// The same track with known control inputs: `inputs` gives `b_k = B u_k` for the
    /// measured steps `k = 1..n` and, if it covers more, for the forecast steps
    /// `k = n+1 .. N` (a posterior-predictive forecast of `H` steps needs `N >= n + H`:
    /// the runner refuses a longer horizon, [`crate::Sampler::forecast_limit`]).
    ///
    /// # Math
    ///
    /// ```text
    /// x_k = T_k x_{k-1} + b_k + φ_k,   φ_k ~ N(0, Q_k)
    /// ```
    ///
    /// # Errors
    ///
    /// [`track_core::Error::DimensionMismatch`] (wrapped) when `inputs` covers fewer
    /// than `n` steps. The inputs themselves were validated by [`ControlInputs::new`].
    pub fn with_inputs(mut self, inputs: ControlInputs<f64, S>) -> Result<Self> {
        if inputs.len() < self.fixes.len() {
            return Err(track_core::Error::DimensionMismatch {
                what: "control inputs (at least one per fix)",
                expected: self.fixes.len(),
                found: inputs.len(),
            }
            .into());
        }
        self.inputs = Some(inputs);
        Ok(self)
    }

    /// The known control inputs, if any.
    pub fn inputs(&self) -> Option<&ControlInputs<f64, S>> {
        self.inputs.as_ref()
    }

    /// The input `b_k` of step `k` (`None` without inputs or beyond them).
    #[inline]
    pub(crate) fn input(&self, k: usize) -> Option<&SVector<f64, S>> {
        self.inputs.as_ref().and_then(|i| i.effect(k))
    }

    /// The inputs of the forecast steps `b_{n+1} .. b_N` (empty without inputs).
    pub(crate) fn forecast_inputs(&self) -> &[SVector<f64, S>] {
        self.inputs
            .as_ref()
            .map_or(&[], |i| &i.effects()[self.fixes.len()..])
    }

    /// The longest forecast the inputs cover (`None` without inputs: any).
    pub(crate) fn forecast_limit(&self) -> Option<usize> {
        self.inputs.as_ref().map(|i| i.len() - self.fixes.len())
    }

    /// The number of fixes `n` (the path is `x_0 .. x_n`, `n + 1` states).
    pub fn len(&self) -> usize {
        self.fixes.len()
    }

    /// Always `false`: a problem has at least one fix.
    pub fn is_empty(&self) -> bool {
        self.fixes.is_empty()
    }

    /// The prior of `x_0`.
    pub fn prior(&self) -> &Gaussian<f64, S> {
        &self.prior
    }

    /// The fixes `y_1 .. y_n`.
    pub fn fixes(&self) -> &[Fix<f64, M>] {
        &self.fixes
    }

    /// The model of step `k` (`1..=n`), or of the forecast steps for `k > n`.
    pub fn model(&self, k: usize) -> &LinearGaussian<f64, S, M> {
        match &self.models {
            Models::Constant(m) => m,
            Models::PerStep { steps, forecast } => {
                if k >= 1 && k <= steps.len() {
                    &steps[k - 1]
                } else {
                    forecast
                }
            }
        }
    }

    /// The same track with the fixes of other sensors (drone-borne ones) at each step:
    /// `sensors[k-1]` holds the fixes of step `k` that arrived (any number, each with
    /// its own covariance; a missing one is absent), measuring the same `C_k x_k` as the
    /// radar. Both samplers then draw from `p(x_{0:n} | radar and sensor fixes)`; a
    /// learned radar noise ([`crate::NoiseGibbs`]: `q`, `R`, Student-t weights) applies
    /// to the radar's fixes only, the sensors' covariances are known.
    ///
    /// # Math
    ///
    /// ```text
    /// y_k   = C_k x_k + M_k,     M_k ~ N(0, R_k)          (the radar, eq. 6)
    /// z_k,j = C_k x_k + e_k,j,   e_k,j ~ N(0, R_k,j)      (sensor j at step k)
    /// ```
    ///
    /// all noises independent: each adds `C_kᵀ R_k,j⁻¹ C_k` to the precision of `x_k`'s
    /// full conditional (single-site) and one sequential update to the forward filter
    /// (blocked, [`track_core::KalmanFilter::update_fused`]).
    ///
    /// # Errors
    ///
    /// [`track_core::Error::DimensionMismatch`] (wrapped) unless there is one list per
    /// fix.
    pub fn with_sensor_fixes(mut self, sensors: Vec<Vec<SensorFix<f64, M>>>) -> Result<Self> {
        if sensors.len() != self.fixes.len() {
            return Err(track_core::Error::DimensionMismatch {
                what: "sensor fixes (one list per step)",
                expected: self.fixes.len(),
                found: sensors.len(),
            }
            .into());
        }
        self.fused = self
            .fixes
            .iter()
            .zip(sensors)
            .map(|(radar, sensors)| FusedStep::new(*radar, sensors))
            .collect();
        Ok(self)
    }

    /// The other sensors' fixes of step `k` (`1..=n`; empty without them).
    pub fn sensor_fixes(&self, k: usize) -> &[SensorFix<f64, M>] {
        match k.checked_sub(1).and_then(|i| self.fused.get(i)) {
            Some(step) => &step.sensors,
            None => &[],
        }
    }

    /// Whether all steps share one model.
    pub fn is_constant(&self) -> bool {
        matches!(self.models, Models::Constant(_))
    }

    /// A path `x_0 .. x_n` drawn from the prior of the network (inputs included),
    /// ignoring the fixes (the JAGS default initialisation), into `path`.
    pub(crate) fn prior_path_into<R: rand::Rng + ?Sized>(
        &self,
        rng: &mut R,
        path: &mut [SVector<f64, S>],
    ) {
        let l0 = track_core::psd_sqrt(&self.prior.cov);
        let mut x = self.prior.mean + l0 * track_core::standard_normal::<f64, S, R>(rng);
        path[0] = x;
        let mut q_sqrt: Option<SMatrix<f64, S, S>> = None;
        for (k, slot) in path.iter_mut().enumerate().skip(1) {
            let model = self.model(k);
            let l = match (&q_sqrt, self.is_constant()) {
                (Some(l), true) => *l,
                _ => track_core::psd_sqrt(model.process_cov()),
            };
            q_sqrt = Some(l);
            x = model.transition() * x + l * track_core::standard_normal::<f64, S, R>(rng);
            if let Some(b) = self.input(k) {
                x += b;
            }
            *slot = x;
        }
    }
}

/// Checks that `(k, component)` addresses a state of a path `x_0 .. x_n`.
pub(crate) fn check_trace(k: usize, component: usize, n: usize, states: usize) -> Result<()> {
    if k > n || component >= states {
        return Err(Error::TraceOutOfRange {
            k,
            component,
            n,
            states,
        });
    }
    Ok(())
}

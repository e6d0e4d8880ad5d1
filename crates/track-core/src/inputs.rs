//! Known control inputs: `x_k = T x_{k-1} + B u_k + φ_k` through the batch filter, the
//! smoother, forecasts and simulation.
//!
//! An input is carried by the step models: [`StepModels::input`] gives the effect
//! `B u_k` of the command on the transition into step `k`, `None` by default, so every
//! batch function (`filter_steps`, `smooth_steps`, `forecast_steps`, `simulate`, the
//! square-root filter) takes inputs by being handed a [`WithInputs`] around its models,
//! and the models without inputs monomorphise to the code without them (bit for bit the
//! same numbers). [`ControlInputs`] is the ready source from a matrix `B` and the
//! commands `u_k`, validated once.

use nalgebra::{SMatrix, SVector};

use crate::filter::{FilterOutput, KalmanFilter, StepModels, filter_steps};
use crate::forecast::{Forecast, forecast_steps};
use crate::linalg::Real;
use crate::model::LinearGaussian;
use crate::{Error, Fix, Gaussian, Result};

/// The effects `b_k = B u_k` of known commands on the transitions into steps
/// `k = 1..N` (for a drone, `F u_{k-1}` of paper eq. 8, the command held over the
/// interval), validated: finite, at least one.
///
/// # Math
///
/// ```text
/// x_k = T_k x_{k-1} + b_k + φ_k,   b_k = B u_k,   φ_k ~ N(0, Q_k)
/// ```
///
/// The input is a known shift of the mean: the filter's prediction becomes
/// `m⁻_k = T_k m_{k-1} + b_k` (covariances and gains unchanged), the smoother and the
/// backward samplers read it through the predicted means, a forecast adds `b_{n+h}` at
/// each step, a simulation adds `b_k` to each transition.
///
/// One source may hold the commands of the measured steps and of the forecast steps
/// (`N = n + H`): the filter uses `b_1 .. b_n` ([`ControlInputs::over`]), the forecast
/// after step `n` uses `b_{n+1} .. b_{n+H}` ([`ControlInputs::after`]).
///
/// # Example
///
/// ```
/// use nalgebra::{Matrix2, Matrix4, Matrix4x2, Vector2, Vector4};
/// use track_core::{
///     filter_steps, position_observation, ContinuousModel, ControlInputs, CovarianceUpdate,
///     FilterOutput, Fix, Gaussian, KalmanFilter, LinearGaussian,
/// };
///
/// # fn main() -> Result<(), track_core::Error> {
/// let target = ContinuousModel::<f64, 4>::viscous(0.2, 0.5)?;
/// let model = LinearGaussian::from_continuous(&target, 1.0, position_observation()?, Matrix2::identity() * 16.0)?;
/// let prior = Gaussian::new(Vector4::zeros(), Matrix4::identity() * 10.0)?;
/// // Commands act on the velocities (1 s of acceleration, m/s²).
/// let b = Matrix4x2::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0);
/// let commands = vec![Vector2::new(1.0, 0.0); 5]; // k = 1..3 measured, 4..5 forecast
/// let inputs = ControlInputs::new(&b, &commands)?;
/// let fixes = vec![Fix::full(Vector2::new(0.5, 0.0)); 3];
///
/// let kf = KalmanFilter::new(&model);
/// let out = kf.filter_with_inputs(&prior, &fixes, &inputs)?;
/// let forecast = kf.forecast_after_with_inputs(&out, 2, &inputs)?;
/// // The same as the batch function handed the models with their inputs.
/// let mut same = FilterOutput::default();
/// filter_steps(&inputs.over(&model), CovarianceUpdate::Joseph, &prior, &fixes, &mut same)?;
/// assert_eq!(out, same);
/// assert_eq!(forecast.horizon(), 2);
/// // Too few commands for the forecast are an error, not a forecast without them.
/// assert!(kf.forecast_after_with_inputs(&out, 3, &inputs).is_err());
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ControlInputs<T: Real, const S: usize> {
    effects: Vec<SVector<T, S>>,
}

impl<T: Real, const S: usize> ControlInputs<T, S> {
    /// The effects `B u_k` of the commands `commands[k-1] = u_k`, `k = 1..N` (`U`
    /// command components, in the units the columns of `B` turn into the state's: for an
    /// acceleration held over `D` seconds, `B = ∫_0^D exp(A s) ds [0; I]`).
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for no commands; [`Error::NonFinite`] for a non-finite
    /// entry of `B` (its column-major index); [`Error::AtStep`] with the step `k` around
    /// [`Error::NonFinite`] for a non-finite command (the component's index) or an effect
    /// that overflows (`what` says which).
    pub fn new<const U: usize>(
        matrix: &SMatrix<T, S, U>,
        commands: &[SVector<T, U>],
    ) -> Result<Self> {
        if let Some(index) = matrix.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "control input matrix B",
                index,
            });
        }
        if commands.is_empty() {
            return Err(Error::EmptySequence {
                what: "control inputs",
            });
        }
        let mut effects = Vec::with_capacity(commands.len());
        for (i, u) in commands.iter().enumerate() {
            if let Some(index) = u.iter().position(|v| !v.is_finite()) {
                return Err(at_step(
                    i + 1,
                    Error::NonFinite {
                        what: "control input command",
                        index,
                    },
                ));
            }
            let b = matrix * u;
            check_effect(&b, i + 1)?;
            effects.push(b);
        }
        Ok(Self { effects })
    }

    /// The effects `b_k` given directly (`effects[k-1] = b_k`).
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for none; [`Error::AtStep`] with the step `k` around
    /// [`Error::NonFinite`] for a non-finite effect.
    pub fn from_effects(effects: Vec<SVector<T, S>>) -> Result<Self> {
        if effects.is_empty() {
            return Err(Error::EmptySequence {
                what: "control inputs",
            });
        }
        for (i, b) in effects.iter().enumerate() {
            check_effect(b, i + 1)?;
        }
        Ok(Self { effects })
    }

    /// The number of steps `N` covered.
    pub fn len(&self) -> usize {
        self.effects.len()
    }

    /// Always `false`: a source has at least one step.
    pub fn is_empty(&self) -> bool {
        self.effects.is_empty()
    }

    /// The effects `b_1 .. b_N`.
    pub fn effects(&self) -> &[SVector<T, S>] {
        &self.effects
    }

    /// The effect `b_k` on the transition into step `k` (1-based), `None` outside `1..=N`.
    pub fn effect(&self, k: usize) -> Option<&SVector<T, S>> {
        k.checked_sub(1).and_then(|i| self.effects.get(i))
    }

    /// `models` with the inputs `b_1 .. b_N` on steps `1..N`.
    pub fn over<Ms>(&self, models: Ms) -> WithInputs<'_, T, S, Ms> {
        WithInputs {
            models,
            effects: &self.effects,
        }
    }

    /// `models` with the inputs after step `n`: step `h` of the result carries `b_{n+h}`
    /// (for a forecast after `x_n`, whose steps count from 1).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when `n` exceeds `N` (an input source that does not
    /// reach the present).
    pub fn after<Ms>(&self, n: usize, models: Ms) -> Result<WithInputs<'_, T, S, Ms>> {
        let effects = self.effects.get(n..).ok_or(Error::DimensionMismatch {
            what: "control inputs (the steps up to the present)",
            expected: n,
            found: self.effects.len(),
        })?;
        Ok(WithInputs { models, effects })
    }
}

fn at_step(step: usize, e: Error) -> Error {
    Error::AtStep {
        step,
        source: Box::new(e),
    }
}

fn check_effect<T: Real, const S: usize>(b: &SVector<T, S>, step: usize) -> Result<()> {
    match b.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(at_step(
            step,
            Error::NonFinite {
                what: "control input effect B u",
                index,
            },
        )),
        None => Ok(()),
    }
}

/// Step models with known inputs: [`StepModels::at`] and [`StepModels::steps`] are those
/// of `models`, [`StepModels::input`] gives `b_k`. Built by [`ControlInputs::over`] and
/// [`ControlInputs::after`] (whose effects are validated), for any step models: one model
/// (`&LinearGaussian`), one per step (`&[LinearGaussian]`), or another source.
///
/// The batch functions check that the inputs cover every step they run
/// ([`Error::DimensionMismatch`] naming the control inputs otherwise); effects beyond
/// their steps are not read.
#[derive(Debug, Clone, Copy)]
pub struct WithInputs<'a, T: Real, const S: usize, Ms> {
    models: Ms,
    effects: &'a [SVector<T, S>],
}

impl<T: Real, const S: usize, Ms> WithInputs<'_, T, S, Ms> {
    /// The models without their inputs.
    pub fn models(&self) -> &Ms {
        &self.models
    }
}

impl<T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>> StepModels<T, S, M>
    for WithInputs<'_, T, S, Ms>
{
    #[inline]
    fn at(&self, k: usize) -> &LinearGaussian<T, S, M> {
        self.models.at(k)
    }

    fn steps(&self) -> Option<usize> {
        self.models.steps()
    }

    #[inline]
    fn input(&self, k: usize) -> Option<SVector<T, S>> {
        k.checked_sub(1).and_then(|i| self.effects.get(i)).copied()
    }

    fn input_steps(&self) -> Option<usize> {
        Some(self.effects.len())
    }
}

/// [`Error::DimensionMismatch`] when `models` carries inputs covering fewer than `n`
/// steps.
#[inline]
pub(crate) fn check_input_steps<T: Real, const S: usize, const M: usize, Ms>(
    models: &Ms,
    n: usize,
    what: &'static str,
) -> Result<()>
where
    Ms: StepModels<T, S, M> + ?Sized,
{
    match models.input_steps() {
        Some(found) if found < n => Err(Error::DimensionMismatch {
            what,
            expected: n,
            found,
        }),
        _ => Ok(()),
    }
}

impl<T: Real, const S: usize, const M: usize> KalmanFilter<'_, T, S, M> {
    /// The batch filter with known inputs: `m⁻_k = T m_{k-1} + b_k` with `b_k` from
    /// `inputs` (`k = 1..n`); the rest as [`KalmanFilter::filter`]. The output smooths
    /// with [`KalmanFilter::smooth`] as it is: the predicted means carry the inputs.
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::filter`]; [`Error::DimensionMismatch`] when `inputs` covers
    /// fewer steps than there are fixes.
    pub fn filter_with_inputs(
        &self,
        prior: &Gaussian<T, S>,
        fixes: &[Fix<T, M>],
        inputs: &ControlInputs<T, S>,
    ) -> Result<FilterOutput<T, S>> {
        let mut out = FilterOutput::with_capacity(fixes.len());
        filter_steps(
            &inputs.over(self.model()),
            self.covariance_update(),
            prior,
            fixes,
            &mut out,
        )?;
        Ok(out)
    }

    /// The forecast of `x_{n+1} .. x_{n+H}` after a filter run over `n` fixes, with the
    /// inputs `b_{n+1} .. b_{n+H}` of the same source (which then covers `n + H` steps).
    ///
    /// # Math
    ///
    /// ```text
    /// m_{n+h|n} = T m_{n+h-1|n} + b_{n+h},     P_{n+h|n} = T P_{n+h-1|n} Tᵀ + Q
    /// ```
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::forecast_after`]; [`Error::DimensionMismatch`] when `inputs`
    /// covers fewer than `n + H` steps.
    pub fn forecast_after_with_inputs(
        &self,
        output: &FilterOutput<T, S>,
        horizon: usize,
        inputs: &ControlInputs<T, S>,
    ) -> Result<Forecast<T, S>> {
        let last = output.last().ok_or(Error::EmptySequence {
            what: "filter output",
        })?;
        let n = output.len();
        if inputs.len() < n + horizon {
            return Err(Error::DimensionMismatch {
                what: "control inputs (the measured and the forecast steps)",
                expected: n + horizon,
                found: inputs.len(),
            });
        }
        forecast_steps(&inputs.after(n, self.model())?, n, last, horizon)
    }
}

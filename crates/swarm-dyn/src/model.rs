//! The controlled drone model (paper eq. 8-9), its speed limit and admissible commands.

use nalgebra::{SMatrix, SVector};
use track_core::{ContinuousModel, LinearGaussian, position_observation, psd_sqrt};

use crate::speed_limit::SpeedLimitKind;
use crate::{Error, Result};

/// The physical parameters of a drone, in SI units.
///
/// Validated once by [`DroneModel::new`]; the fields are public so that a scenario file
/// can fill them in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroneParams {
    /// The control (and fix) interval `D`, seconds: a command is held constant over it
    /// (zero-order hold). Must be `> 0`.
    #[doc(alias = "D")]
    pub interval: f64,
    /// The viscosity `g`, 1/s: the velocity relaxes towards `u / g` at this rate. Must be
    /// `>= 0`; with `g = 0` the only admissible command is zero (see [`SpeedLimit`]).
    #[doc(alias = "g")]
    pub viscosity: f64,
    /// The speed limit `Vmax`, m/s. Must be `> 0`.
    #[doc(alias = "Vmax")]
    pub vmax: f64,
    /// The execution-noise density `q`, m²/s³: white acceleration disturbing the commanded
    /// motion (wind, actuator error). Must be `>= 0`.
    pub accel_psd: f64,
    /// The standard deviation of each component of the drone's own position fix, metres.
    /// Must be `> 0`.
    pub fix_std: f64,
}

impl Default for DroneParams {
    /// A small surveillance drone: `D = 1 s`, `g = 0.5 1/s`, `Vmax = 20 m/s`,
    /// `q = 0.05 m²/s³`, fixes with 2 m noise.
    fn default() -> Self {
        Self {
            interval: 1.0,
            viscosity: 0.5,
            vmax: 20.0,
            accel_psd: 0.05,
            fix_std: 2.0,
        }
    }
}

impl DroneParams {
    /// Checks every parameter's domain.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `D <= 0`, `g < 0`, `Vmax <= 0`, `q < 0`,
    /// `fix_std <= 0` or any non-finite value.
    pub fn validate(&self) -> Result<()> {
        positive(
            "interval D",
            self.interval,
            "must be finite and > 0 seconds",
        )?;
        non_negative(
            "viscosity g",
            self.viscosity,
            "must be finite and >= 0 (1/s)",
        )?;
        positive("vmax", self.vmax, "must be finite and > 0 m/s")?;
        non_negative(
            "accel_psd q",
            self.accel_psd,
            "must be finite and >= 0 (m^2/s^3)",
        )?;
        positive("fix_std", self.fix_std, "must be finite and > 0 metres")?;
        Ok(())
    }
}

fn positive(name: &'static str, value: f64, reason: &'static str) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value,
            reason,
        })
    }
}

fn non_negative(name: &'static str, value: f64, reason: &'static str) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name,
            value,
            reason,
        })
    }
}

/// The speed limit of a drone as a bound on its commands.
///
/// # Math
///
/// Over one interval the command `u` is constant, so per axis
///
/// ```text
/// dv/dt = -g v + u    =>    v(t) = e^{-g t} v_0 + (1 - e^{-g t}) u / g     (g > 0)
/// ```
///
/// `v(t)` is a convex combination of `v_0` and `u / g` for every `t >= 0`, so
/// `|v_0| <= Vmax` and `|u| <= g Vmax` give `|v(t)| <= Vmax` at every instant, not only at
/// the samples, and by induction over all intervals. This state-independent disc
/// `|u| <= g Vmax` is the admissible set of a model by default
/// ([`crate::SpeedLimitKind::Disc`], the paper's case); a model built
/// `with_speed_limit_kind(SpeedLimitKind::Exact)` uses the exact disc instead
/// ([`DroneModel::admissible_disc`]).
///
/// It is sufficient, not necessary: the exact condition for one interval is
/// `max(|v_0|, |v(D)|) <= Vmax` (the velocity moves on a straight segment and the norm is
/// convex), which [`DroneModel::max_speed_over_interval`] evaluates. With `g = 0` the disc
/// is `{0}`: a drag-free drone can only coast under the state-independent guarantee
/// (document your own exact check if you need more). A drone that starts above `Vmax` is
/// never accelerated: its speed is bounded by `e^{-g t} |v_0| + (1 - e^{-g t}) Vmax`,
/// which decays towards `Vmax`.
///
/// # References
///
/// Paper section II.B (the viscosity in `E` and the threshold `Vmax`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLimit {
    vmax: f64,
    viscosity: f64,
    bound: f64,
}

impl SpeedLimit {
    /// The limit of a drone with viscosity `g` (1/s) and top speed `Vmax` (m/s).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `g < 0`, `Vmax <= 0` or non-finite values.
    pub fn new(viscosity: f64, vmax: f64) -> Result<Self> {
        non_negative("viscosity g", viscosity, "must be finite and >= 0 (1/s)")?;
        positive("vmax", vmax, "must be finite and > 0 m/s")?;
        Ok(Self {
            vmax,
            viscosity,
            bound: viscosity * vmax,
        })
    }

    /// The top speed `Vmax`, m/s.
    pub fn vmax(&self) -> f64 {
        self.vmax
    }

    /// The viscosity `g`, 1/s.
    pub fn viscosity(&self) -> f64 {
        self.viscosity
    }

    /// The command bound `g Vmax`, m/s²: the radius of the admissible disc.
    pub fn command_bound(&self) -> f64 {
        self.bound
    }
}

/// An admissible acceleration command `u` (m/s²), held constant over one interval.
///
/// It can only be built through constructors that check `|u| <= g Vmax` against a
/// [`SpeedLimit`] (and finiteness); it remembers the bound it was checked against, and a
/// model accepts it at once when that bound is at most its own, otherwise only when
/// `|u|` is within its own bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command<const D: usize> {
    value: SVector<f64, D>,
    bound: f64,
}

impl<const D: usize> Default for Command<D> {
    fn default() -> Self {
        Self::zero()
    }
}

impl<const D: usize> Command<D> {
    /// The zero command (coasting): admissible under every limit.
    pub fn zero() -> Self {
        Self {
            value: SVector::zeros(),
            bound: 0.0,
        }
    }

    /// A command checked against `limit`.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite component, [`Error::InadmissibleCommand`] for
    /// `|u| > g Vmax`.
    pub fn new(limit: &SpeedLimit, value: SVector<f64, D>) -> Result<Self> {
        check_finite_vector(&value, "command")?;
        let norm = value.norm();
        if norm > limit.bound {
            return Err(Error::InadmissibleCommand {
                norm,
                bound: limit.bound,
                index: None,
            });
        }
        Ok(Self {
            value,
            bound: limit.bound,
        })
    }

    /// The admissible command closest to `value`: `value` itself inside the disc, its
    /// radial projection `value * (g Vmax / |value|)` outside (for hill-climbing
    /// perturbations that must stay admissible).
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite component.
    pub fn clamped(limit: &SpeedLimit, value: SVector<f64, D>) -> Result<Self> {
        check_finite_vector(&value, "command")?;
        Ok(Self::project(value, limit.bound))
    }

    /// Radial projection onto the disc of radius `bound` for a finite `value`, exact to
    /// rounding and never outside the disc.
    pub(crate) fn project(mut value: SVector<f64, D>, bound: f64) -> Self {
        let mut norm = value.norm();
        let outside = norm > bound;
        if norm.is_infinite() {
            // Finite components whose squares overflow (the true norm is far above any
            // bound): rescale first, so the direction survives instead of collapsing to
            // a zero command.
            value /= value.amax();
            norm = value.norm();
        }
        if outside {
            if bound > 0.0 {
                value *= bound / norm;
                // Rounding may leave the norm one ulp above the bound: pull it inside.
                while value.norm() > bound {
                    value *= 1.0 - 2.0 * f64::EPSILON;
                }
            } else {
                value = SVector::zeros();
            }
        }
        Self { value, bound }
    }

    /// A command of the exact limit (see [`crate::SpeedLimitKind::Exact`]), projected
    /// onto its disc by the caller; `bound` is the largest norm over that disc.
    pub(crate) fn exact(value: SVector<f64, D>, bound: f64) -> Self {
        Self { value, bound }
    }

    /// Solver scratch: a value that is not checked, with bound 0 (never returned).
    pub(crate) fn unchecked_scratch(value: SVector<f64, D>) -> Self {
        Self { value, bound: 0.0 }
    }

    /// The acceleration vector, m/s².
    pub fn value(&self) -> &SVector<f64, D> {
        &self.value
    }

    /// The bound `g Vmax` this command was checked against, m/s².
    pub fn checked_bound(&self) -> f64 {
        self.bound
    }

    /// `|u|`, m/s².
    pub fn norm(&self) -> f64 {
        self.value.norm()
    }
}

pub(crate) fn check_finite_vector<const N: usize>(
    v: &SVector<f64, N>,
    what: &'static str,
) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// The per-axis scalars of `E` and `F`: the model is isotropic, so
/// `E = [[I, a I], [0, b I]]` and `F = [[f_p I], [f_v I]]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AxisCoefficients {
    pub(crate) a: f64,
    pub(crate) b: f64,
    pub(crate) fp: f64,
    pub(crate) fv: f64,
}

/// A validated drone model with `S = 2 D` states (positions then velocities) and `D`
/// spatial dimensions.
///
/// # Math
///
/// ```text
/// dx/dt = A x + B_u u + B(t),  A = [[0, I], [0, -g I]],  B_u = [0; I],  Σ_B = diag(0, q I)
/// x_k = E x_{k-1} + F u_{k-1} + w_{k-1},   w ~ N(0, Q)                    (paper eq. 8)
/// y_k = G x_k + v_k,                        v ~ N(0, σ² I),  G = [I 0]     (paper eq. 9)
/// E = exp(A D),  F = ∫_0^D exp(A s) ds B_u,  Q = ∫_0^D exp(A s) Σ_B exp(A s)^T ds
/// ```
///
/// Per axis, with `β = 1 - e^{-g D}`:
///
/// ```text
/// E = [[1, β/g], [0, e^{-gD}]],   F = [(D - β/g)/g ; β/g]      (g > 0)
/// E = [[1, D],   [0, 1]],          F = [D²/2 ; D]               (g = 0)
/// ```
///
/// `E` and `Q` come from [`ContinuousModel::viscous`] and its `discretise`, `F` from
/// `discretise_input` (the augmented block exponential); this crate writes no second
/// discretisation.
///
/// The paper's case is [`PlanarDrone`] (`S = 4`, `D = 2`); [`SpatialDrone`] is the 3-D
/// one (`S = 6`, `D = 3`).
///
/// # References
///
/// Paper eq. 8-9 and section II.B; C. F. Van Loan, "Computing integrals involving the
/// matrix exponential", IEEE TAC 23(3), 1978.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneModel<const S: usize, const D: usize> {
    params: DroneParams,
    continuous: ContinuousModel<f64, S>,
    transition: SMatrix<f64, S, S>,
    input: SMatrix<f64, S, D>,
    process_cov: SMatrix<f64, S, S>,
    noise_sqrt: SMatrix<f64, S, S>,
    filter_model: LinearGaussian<f64, S, D>,
    limit: SpeedLimit,
    pub(crate) axis: AxisCoefficients,
    pub(crate) kind: SpeedLimitKind,
}

/// The paper's drone: planar, state `(p1, p2, v1, v2)`, command `(u1, u2)`.
pub type PlanarDrone = DroneModel<4, 2>;

/// A drone in three dimensions: state `(p1, p2, p3, v1, v2, v3)`.
pub type SpatialDrone = DroneModel<6, 3>;

impl<const S: usize, const D: usize> DroneModel<S, D> {
    /// The drone model from its physical parameters.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a parameter outside its domain (see
    /// [`DroneParams::validate`]); [`Error::DimensionMismatch`] unless `S = 2 D` and
    /// `D >= 1`; [`Error::Track`] if the discretisation fails numerically.
    pub fn new(params: DroneParams) -> Result<Self> {
        if D == 0 || S != 2 * D {
            return Err(Error::DimensionMismatch {
                what: "drone state size (must be twice the spatial dimension, which must be >= 1)",
                expected: 2 * D.max(1),
                found: S,
            });
        }
        params.validate()?;
        let dt = params.interval;
        let continuous = ContinuousModel::<f64, S>::viscous(params.viscosity, params.accel_psd)?;
        let disc = continuous.discretise(dt)?;
        let mut b_u = SMatrix::<f64, S, D>::zeros();
        for i in 0..D {
            b_u[(D + i, i)] = 1.0;
        }
        let input = continuous.discretise_input(&b_u, dt)?;
        let observation = position_observation::<f64, S, D>()?;
        let obs_cov = SMatrix::<f64, D, D>::identity() * (params.fix_std * params.fix_std);
        let filter_model =
            LinearGaussian::from_matrices(disc.transition, disc.process_cov, observation, obs_cov)?;
        let axis = AxisCoefficients {
            a: disc.transition[(0, D)],
            b: disc.transition[(D, D)],
            fp: input[(0, 0)],
            fv: input[(D, 0)],
        };
        let limit = SpeedLimit::new(params.viscosity, params.vmax)?;
        Ok(Self {
            params,
            continuous,
            transition: disc.transition,
            input,
            process_cov: *filter_model.process_cov(),
            noise_sqrt: psd_sqrt(filter_model.process_cov()),
            filter_model,
            limit,
            axis,
            kind: SpeedLimitKind::Disc,
        })
    }

    /// The parameters the model was built from.
    pub fn params(&self) -> &DroneParams {
        &self.params
    }

    /// The interval `D`, seconds.
    pub fn interval(&self) -> f64 {
        self.params.interval
    }

    /// The speed limit and its command bound.
    pub fn speed_limit(&self) -> &SpeedLimit {
        &self.limit
    }

    /// The continuous model `(A, Σ_B)` the discretisation came from.
    pub fn continuous(&self) -> &ContinuousModel<f64, S> {
        &self.continuous
    }

    /// The transition `E = exp(A D)`.
    #[doc(alias = "E")]
    pub fn transition(&self) -> &SMatrix<f64, S, S> {
        &self.transition
    }

    /// The input matrix `F = ∫_0^D exp(A s) ds [0; I]` of a command held over the
    /// interval.
    #[doc(alias = "F")]
    pub fn input_matrix(&self) -> &SMatrix<f64, S, D> {
        &self.input
    }

    /// The execution-noise covariance `Q` of `w_k`.
    #[doc(alias = "Q")]
    pub fn process_cov(&self) -> &SMatrix<f64, S, S> {
        &self.process_cov
    }

    /// A square root `L L^T = Q` (Cholesky, or eigen for `q = 0`).
    pub fn process_cov_sqrt(&self) -> &SMatrix<f64, S, S> {
        &self.noise_sqrt
    }

    /// The linear-Gaussian model `(E, Q, G = [I 0], σ² I)` of the drone's own position
    /// fixes, for `track-core`'s Kalman filter (see [`crate::DroneTracker`]).
    #[doc(alias = "G")]
    pub fn fix_model(&self) -> &LinearGaussian<f64, S, D> {
        &self.filter_model
    }

    /// A command checked against this drone's limit (see [`Command::new`]).
    ///
    /// # Errors
    ///
    /// As [`Command::new`].
    pub fn command(&self, value: SVector<f64, D>) -> Result<Command<D>> {
        Command::new(&self.limit, value)
    }

    /// The admissible command closest to `value` (see [`Command::clamped`]).
    ///
    /// # Errors
    ///
    /// As [`Command::clamped`].
    pub fn clamped_command(&self, value: SVector<f64, D>) -> Result<Command<D>> {
        Command::clamped(&self.limit, value)
    }

    /// Fails unless `command` is admissible for this model: checked against a limit at
    /// least as tight as this model's (one comparison: cheap enough for hot loops), or,
    /// on the slow path for a command of a looser limit, with `|u| <= g Vmax` of this
    /// model (the norm is computed only then).
    ///
    /// Under [`SpeedLimitKind::Exact`] admissibility depends on the velocity, so a finite
    /// command passes here and the path is checked where the state is known
    /// ([`DroneModel::path_max_speed`], [`DroneModel::make_admissible`]).
    #[inline]
    pub(crate) fn check_command(&self, command: &Command<D>, index: usize) -> Result<()> {
        if command.bound <= self.limit.bound || self.kind == SpeedLimitKind::Exact {
            return Ok(());
        }
        let norm = command.norm();
        if norm <= self.limit.bound {
            Ok(())
        } else {
            Err(Error::InadmissibleCommand {
                norm,
                bound: self.limit.bound,
                index: Some(index),
            })
        }
    }

    /// The exact largest speed over one interval from velocity `v0` under the constant
    /// command `u` (any `g >= 0`), m/s.
    ///
    /// # Math
    ///
    /// ```text
    /// v(t) = e^{-g t} v_0 + (1 - e^{-g t}) u / g      (v_0 + u t at g = 0)
    /// ```
    ///
    /// moves on the straight segment from `v_0` to `v(D)`; the norm is convex, so its
    /// maximum over the interval is `max(|v_0|, |v(D)|)`.
    pub fn max_speed_over_interval(&self, v0: &SVector<f64, D>, u: &SVector<f64, D>) -> f64 {
        let v1 = v0 * self.axis.b + u * self.axis.fv;
        v0.norm().max(v1.norm())
    }

    /// The position part of a state.
    pub fn position(state: &SVector<f64, S>) -> SVector<f64, D> {
        SVector::<f64, D>::from_fn(|i, _| state[i])
    }

    /// The velocity part of a state.
    pub fn velocity(state: &SVector<f64, S>) -> SVector<f64, D> {
        SVector::<f64, D>::from_fn(|i, _| state[D + i])
    }

    /// The state `(position, velocity)`.
    pub fn state(position: &SVector<f64, D>, velocity: &SVector<f64, D>) -> SVector<f64, S> {
        SVector::<f64, S>::from_fn(|i, _| if i < D { position[i] } else { velocity[i - D] })
    }

    /// One noise-free step `E x + F u` (paper eq. 8 without `w`), using the per-axis
    /// structure (`4 D` flops).
    ///
    /// # Errors
    ///
    /// [`Error::InadmissibleCommand`] for a command (of a looser limit) with `|u|` above
    /// this model's bound `g Vmax`.
    #[inline]
    pub fn step_mean(
        &self,
        state: &SVector<f64, S>,
        command: &Command<D>,
    ) -> Result<SVector<f64, S>> {
        self.check_command(command, 0)?;
        Ok(self.step_unchecked(state, command))
    }

    /// [`DroneModel::step_mean`] for a command already checked.
    #[inline]
    pub(crate) fn step_unchecked(
        &self,
        state: &SVector<f64, S>,
        command: &Command<D>,
    ) -> SVector<f64, S> {
        let AxisCoefficients { a, b, fp, fv } = self.axis;
        let mut out = *state;
        for i in 0..D {
            let u = command.value[i];
            let v = state[D + i];
            out[i] = state[i] + a * v + fp * u;
            out[D + i] = b * v + fv * u;
        }
        out
    }
}

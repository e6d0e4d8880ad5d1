//! Wind acting on the drones: a mean wind plus an Ornstein-Uhlenbeck gust on each axis,
//! with the exact discretisation of the joint (drone, gust) system, and an optional mean
//! wind field given on a grid.

use nalgebra::{SMatrix, SVector, Vector2};
use rand::Rng;
use track_core::{ContinuousModel, Fix, Gaussian, psd_sqrt};

use crate::model::{Command, DroneModel, DroneParams, check_finite_vector};
use crate::rendezvous::RendezvousReport;
use crate::rollout::standard_normal;
use crate::{Error, Result};

/// The wind: a mean velocity and an Ornstein-Uhlenbeck gust on each axis (m/s).
///
/// Validated by [`Wind::validate`] (every constructor of a model in wind calls it). The
/// calm air of the paper is [`Wind::calm`] (the [`Default`]).
///
/// # Math
///
/// ```text
/// w(t) = w̄ + γ(t),   dγ = -γ / τ dt + sqrt(2 σ² / τ) dW     (per axis, independent)
/// stationary: γ ~ N(0, σ² I),   corr(γ(t), γ(t + s)) = exp(-|s| / τ)
/// ```
///
/// `w̄` is `mean`, `σ` is `gust_std`, `τ` is `gust_time`. The gust is uniform over the
/// area (one realisation for all drones); a mean that varies over the area is a
/// [`WindGrid`].
///
/// # References
///
/// G. E. Uhlenbeck and L. S. Ornstein, "On the theory of the Brownian motion", Phys. Rev.
/// 36, 1930; R. W. Beard and T. W. McLain, *Small Unmanned Aircraft*, Princeton 2012,
/// ch. 4.4 (wind as a mean plus a stochastic gust).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wind<const D: usize> {
    /// The mean wind `w̄`, m/s (the velocity of the air over the ground).
    pub mean: SVector<f64, D>,
    /// The gust's stationary standard deviation `σ` on each axis, m/s; `0` for no gust.
    /// Must be finite and `>= 0`.
    pub gust_std: f64,
    /// The gust's correlation time `τ`, seconds. Must be finite and `> 0` (also when
    /// `gust_std = 0`, where it is unused).
    pub gust_time: f64,
}

impl<const D: usize> Default for Wind<D> {
    fn default() -> Self {
        Self::calm()
    }
}

impl<const D: usize> Wind<D> {
    /// Still air: no mean wind, no gust (`τ = 1 s`, unused).
    pub fn calm() -> Self {
        Self {
            mean: SVector::zeros(),
            gust_std: 0.0,
            gust_time: 1.0,
        }
    }

    /// A steady wind without gust.
    pub fn steady(mean: SVector<f64, D>) -> Self {
        Self {
            mean,
            ..Self::calm()
        }
    }

    /// Whether the gust is on (`σ > 0`).
    pub fn has_gust(&self) -> bool {
        self.gust_std > 0.0
    }

    /// Whether the air is still: zero mean and no gust.
    pub fn is_calm(&self) -> bool {
        !self.has_gust() && self.mean.iter().all(|x| *x == 0.0)
    }

    /// Checks the wind's domain.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite mean component (with its index);
    /// [`Error::InvalidParameter`] for a negative or non-finite `gust_std`, or a
    /// `gust_time` that is not finite and `> 0`.
    pub fn validate(&self) -> Result<()> {
        check_finite_vector(&self.mean, "wind velocity")?;
        if !(self.gust_std.is_finite() && self.gust_std >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "gust_std",
                value: self.gust_std,
                reason: "must be finite and >= 0 m/s",
            });
        }
        if !(self.gust_time.is_finite() && self.gust_time > 0.0) {
            return Err(Error::InvalidParameter {
                name: "gust_time",
                value: self.gust_time,
                reason: "must be finite and > 0 seconds",
            });
        }
        Ok(())
    }

    /// Fails unless every drone can hold its position against the mean wind: the
    /// steady airspeed that cancels `w̄` is `|w̄|`, admissible only when `|w̄| < Vmax`
    /// (the commands keep the airspeed within `Vmax`, see [`crate::SpeedLimit`]).
    ///
    /// # Errors
    ///
    /// As [`Wind::validate`]; [`Error::WindExceedsAirspeed`] naming the first drone (its
    /// index in `drones`) with `Vmax <= |w̄|`.
    pub fn check_holdable(&self, drones: &[DroneParams]) -> Result<()> {
        self.validate()?;
        let speed = self.mean.norm();
        match drones.iter().position(|p| p.vmax <= speed) {
            Some(i) => Err(Error::WindExceedsAirspeed {
                drone: Some(i),
                wind_speed: speed,
                vmax: drones[i].vmax,
            }),
            None => Ok(()),
        }
    }

    /// The stationary gust belief `N(0, σ² I)`.
    pub fn stationary_gust(&self) -> Gaussian<f64, D> {
        Gaussian {
            mean: SVector::zeros(),
            cov: SMatrix::<f64, D, D>::identity() * (self.gust_std * self.gust_std),
        }
    }
}

/// The per-axis coefficients of the exact discretisation of a drone in wind.
///
/// # Math
///
/// Per axis, state `(p, v, γ)` (position, airspeed, gust), command `u`, mean wind `w̄`:
///
/// ```text
/// dp/dt = v + w̄ + γ,   dv/dt = -g v + u + a(t),   dγ/dt = -γ / τ + b(t)
/// A = [[0, 1, 1], [0, -g, 0], [0, 0, -1/τ]],   Σ = diag(0, q, 2 σ² / τ)
/// inputs [w̄, u]:  B = [[1, 0], [0, 1], [0, 0]]
/// Φ = exp(A D),   [F_w F_u] = ∫_0^D exp(A s) ds B,   Q = ∫_0^D exp(A s) Σ exp(A s)^T ds
/// ```
///
/// all by Van Loan's block exponential (`track-core`). In closed form, with
/// `φ = e^{-D/τ}`:
///
/// ```text
/// F_w = [D, 0, 0],   Φ[p, γ] = τ (1 - φ),   Φ[γ, γ] = φ
/// gust part of Q:  Q_pp = 2 σ² τ (D - 2 τ (1 - φ) + τ (1 - φ²) / 2)
///                  Q_pγ = σ² τ (1 - φ)²,    Q_γγ = σ² (1 - φ²)
/// ```
///
/// The gust does not act on the airspeed (`Φ[v, γ] = 0`), so the `(p, v)` block is the
/// still-air drone's `E`, `F`, `Q` and the gust's noise adds to it (Van Loan is linear in
/// `Σ`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindAxis {
    /// `Φ = exp(A D)` of `(p, v, γ)`.
    pub transition: SMatrix<f64, 3, 3>,
    /// `[F_w F_u]`: the mean wind's and the command's zero-order-hold inputs.
    pub input: SMatrix<f64, 3, 2>,
    /// `Q` of `(p, v, γ)` with both noises (acceleration and gust).
    pub process_cov: SMatrix<f64, 3, 3>,
    /// `Q` of the gust's noise alone (`Σ = diag(0, 0, 2σ²/τ)`).
    pub gust_cov: SMatrix<f64, 3, 3>,
}

/// A drone in wind: the still-air [`DroneModel`] (state: position and *air* velocity),
/// the wind, and the exact discretisation of the joint system ([`WindAxis`]).
///
/// # Math
///
/// The ground velocity is the air velocity plus the wind; `Vmax` limits the airspeed,
/// so the admissible commands are the still-air drone's (`|u| <= g Vmax`, applied in one
/// place: the inner drone's command check, which every step here goes through):
///
/// ```text
/// x_k = E x_{k-1} + F u_{k-1} + [D w̄ + τ (1 - φ) γ_{k-1}; 0] + w_k
/// γ_k = φ γ_{k-1} + η_k,       (w_k, η_k) jointly Gaussian (Q of WindAxis)
/// ```
///
/// With calm air every method is the still-air drone's, bit for bit (no term is added and
/// no extra normal is drawn).
///
/// # References
///
/// C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE TAC
/// 23(3), 1978; Beard and McLain 2012, ch. 4.4 and 9.
#[derive(Debug, Clone, PartialEq)]
pub struct WindyDrone<const S: usize, const D: usize> {
    drone: DroneModel<S, D>,
    wind: Wind<D>,
    axis: WindAxis,
    /// Position gain of the gust `τ (1 - φ)`, gust decay `φ`, mean-wind gain `D`.
    gust_gain: f64,
    gust_decay: f64,
    wind_gain: f64,
    /// Square root (lower, 2x2 per axis) of the gust noise over `(p, γ)`.
    gust_sqrt: SMatrix<f64, 2, 2>,
}

/// The paper's planar drone in wind.
pub type PlanarWindyDrone = WindyDrone<4, 2>;

/// A simulated flight in wind: true states, true gusts and the drone's own fixes.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct WindFlight<const S: usize, const D: usize> {
    /// The initial state `x_0` (position, airspeed).
    pub initial: SVector<f64, S>,
    /// The initial gust `γ_0` (zero without gust).
    pub initial_gust: SVector<f64, D>,
    /// The true states `x_1 .. x_n`.
    pub states: Vec<SVector<f64, S>>,
    /// The true gusts `γ_1 .. γ_n`.
    pub gusts: Vec<SVector<f64, D>>,
    /// The fixes `y_1 .. y_n` of the positions, all components observed.
    pub fixes: Vec<Fix<f64, D>>,
}

impl<const S: usize, const D: usize> WindyDrone<S, D> {
    /// The drone `drone` in the wind `wind`.
    ///
    /// # Errors
    ///
    /// As [`Wind::validate`]; [`Error::WindExceedsAirspeed`] (drone `None`) when
    /// `|w̄| >= Vmax`: the drone could not hold its position; [`Error::Track`] if the
    /// discretisation fails numerically.
    pub fn new(drone: DroneModel<S, D>, wind: Wind<D>) -> Result<Self> {
        wind.validate()?;
        let speed = wind.mean.norm();
        if speed >= drone.params().vmax {
            return Err(Error::WindExceedsAirspeed {
                drone: None,
                wind_speed: speed,
                vmax: drone.params().vmax,
            });
        }
        let axis = wind_axis(drone.params(), &wind)?;
        let gust_cov = &axis.gust_cov;
        let g2 = SMatrix::<f64, 2, 2>::new(
            gust_cov[(0, 0)],
            gust_cov[(0, 2)],
            gust_cov[(2, 0)],
            gust_cov[(2, 2)],
        );
        Ok(Self {
            gust_gain: axis.transition[(0, 2)],
            gust_decay: axis.transition[(2, 2)],
            wind_gain: axis.input[(0, 0)],
            gust_sqrt: psd_sqrt(&g2),
            drone,
            wind,
            axis,
        })
    }

    /// The still-air drone (its limit is the airspeed limit).
    pub fn drone(&self) -> &DroneModel<S, D> {
        &self.drone
    }

    /// The wind.
    pub fn wind(&self) -> &Wind<D> {
        &self.wind
    }

    /// The per-axis exact discretisation of `(p, v, γ)`.
    pub fn axis(&self) -> &WindAxis {
        &self.axis
    }

    /// The gust's decay over one interval, `φ = exp(-D / τ)` (`Φ[γ, γ]`).
    pub fn gust_decay(&self) -> f64 {
        self.gust_decay
    }

    /// The position gain of the gust at the start of an interval, `τ (1 - φ)` metres per
    /// m/s (`Φ[p, γ]`).
    pub fn gust_gain(&self) -> f64 {
        self.gust_gain
    }

    /// The position gain of the mean wind over one interval, `D` seconds (`F_w[p]`).
    pub fn wind_gain(&self) -> f64 {
        self.wind_gain
    }

    /// The expected position offset the wind adds after `steps` intervals from the gust
    /// `gust` at step 0, under the mean wind `mean`: zero when calm.
    ///
    /// # Math
    ///
    /// ```text
    /// Δ_j = j D w̄ + τ (1 - φ) (1 + φ + .. + φ^{j-1}) γ_0 = j D w̄ + τ (1 - φ^j) γ_0
    /// ```
    pub fn drift_with(
        &self,
        mean: &SVector<f64, D>,
        gust: &SVector<f64, D>,
        steps: usize,
    ) -> SVector<f64, D> {
        let mut out = SVector::<f64, D>::zeros();
        let mut g = *gust;
        for _ in 0..steps {
            out += mean * self.wind_gain + g * self.gust_gain;
            g *= self.gust_decay;
        }
        out
    }

    /// [`WindyDrone::drift_with`] under this model's mean wind.
    pub fn drift(&self, gust: &SVector<f64, D>, steps: usize) -> SVector<f64, D> {
        self.drift_with(&self.wind.mean, gust, steps)
    }

    /// One noise-free step in wind under the mean wind `mean` (the model's, or a
    /// [`WindGrid`]'s value at the drone's position held over the interval): the next
    /// state and gust.
    ///
    /// # Errors
    ///
    /// As [`DroneModel::step_mean`].
    pub fn step_mean_with(
        &self,
        state: &SVector<f64, S>,
        gust: &SVector<f64, D>,
        command: &Command<D>,
        mean: &SVector<f64, D>,
    ) -> Result<(SVector<f64, S>, SVector<f64, D>)> {
        let mut x = self.drone.step_mean(state, command)?;
        if self.wind.is_calm() && mean.iter().all(|w| *w == 0.0) {
            return Ok((x, *gust));
        }
        for i in 0..D {
            x[i] += self.wind_gain * mean[i] + self.gust_gain * gust[i];
        }
        Ok((x, gust * self.gust_decay))
    }

    /// One noise-free step under this model's mean wind.
    ///
    /// # Errors
    ///
    /// As [`DroneModel::step_mean`].
    pub fn step_mean(
        &self,
        state: &SVector<f64, S>,
        gust: &SVector<f64, D>,
        command: &Command<D>,
    ) -> Result<(SVector<f64, S>, SVector<f64, D>)> {
        self.step_mean_with(state, gust, command, &self.wind.mean)
    }

    /// The noise-free positions `p_1 .. p_n` in wind, into `out`, allocating nothing:
    /// the still-air path plus the drift `Δ_k` of [`WindyDrone::drift`].
    ///
    /// # Errors
    ///
    /// As [`DroneModel::position_path_into`]; [`Error::NonFinite`] for a non-finite
    /// gust.
    pub fn position_path_into(
        &self,
        start: &SVector<f64, S>,
        gust: &SVector<f64, D>,
        commands: &[Command<D>],
        out: &mut [SVector<f64, D>],
    ) -> Result<()> {
        check_finite_vector(gust, "gust")?;
        self.drone.position_path_into(start, commands, out)?;
        if self.wind.is_calm() {
            return Ok(());
        }
        let mut offset = SVector::<f64, D>::zeros();
        let mut g = *gust;
        for slot in out.iter_mut() {
            offset += self.wind.mean * self.wind_gain + g * self.gust_gain;
            g *= self.gust_decay;
            *slot += offset;
        }
        Ok(())
    }

    /// The rendezvous commands in a known wind: the still-air solve of
    /// [`DroneModel::rendezvous_into`] towards the point shifted against the expected
    /// drift, which is exact because the position is affine in the commands and the wind
    /// adds a command-independent offset.
    ///
    /// # Math
    ///
    /// ```text
    /// p_j(u) = p_j^still(u) + Δ_j    =>    argmin |p_j(u) - P| = argmin |p_j^still(u) - (P - Δ_j)|
    /// ```
    ///
    /// The report's `miss` and `free_miss` are those in wind (equal to the shifted
    /// still-air ones).
    ///
    /// # Errors
    ///
    /// As [`DroneModel::rendezvous_into`]; [`Error::NonFinite`] for a non-finite gust.
    pub fn rendezvous_into(
        &self,
        start: &SVector<f64, S>,
        gust: &SVector<f64, D>,
        point: &SVector<f64, D>,
        out: &mut [Command<D>],
    ) -> Result<RendezvousReport> {
        check_finite_vector(gust, "gust")?;
        let shifted = point - self.drift(gust, out.len());
        self.drone.rendezvous_into(start, &shifted, out)
    }

    /// Simulates a flight in wind from `x_0 ~ start` and `γ_0` from the stationary gust:
    /// the exact discretisation with the joint noise.
    ///
    /// Reproducible, and with calm air the draws and states of
    /// [`DroneModel::simulate`]: in order `x_0` (`S` normals), `γ_0` (`D`, only with a
    /// gust), then per step the acceleration noise (`S`), the gust noise over `(p, γ)`
    /// (`2 D`, axis by axis, only with a gust) and the fix noise (`D`).
    ///
    /// # Errors
    ///
    /// As [`DroneModel::simulate`].
    pub fn simulate<R: Rng + ?Sized>(
        &self,
        start: &Gaussian<f64, S>,
        commands: &[Command<D>],
        rng: &mut R,
    ) -> Result<WindFlight<S, D>> {
        start.validate()?;
        self.drone.check_commands(commands)?;
        let start_sqrt = psd_sqrt(&start.cov);
        let initial = start.mean + start_sqrt * standard_normal::<S, R>(rng);
        let gusty = self.wind.has_gust();
        let initial_gust = if gusty {
            standard_normal::<D, R>(rng) * self.wind.gust_std
        } else {
            SVector::zeros()
        };
        let l = self.drone.process_cov_sqrt();
        let sigma = self.drone.params().fix_std;
        let calm = self.wind.is_calm();
        let (mut x, mut g) = (initial, initial_gust);
        let mut states = Vec::with_capacity(commands.len());
        let mut gusts = Vec::with_capacity(commands.len());
        let mut fixes = Vec::with_capacity(commands.len());
        for c in commands {
            let mut next = self.drone.step_mean(&x, c)? + l * standard_normal::<S, R>(rng);
            if !calm {
                for i in 0..D {
                    next[i] += self.wind_gain * self.wind.mean[i] + self.gust_gain * g[i];
                }
                g *= self.gust_decay;
            }
            if gusty {
                for i in 0..D {
                    let z = standard_normal::<2, R>(rng);
                    let e = self.gust_sqrt * z;
                    next[i] += e[0];
                    g[i] += e[1];
                }
            }
            x = next;
            let y = DroneModel::<S, D>::position(&x) + standard_normal::<D, R>(rng) * sigma;
            states.push(x);
            gusts.push(g);
            fixes.push(Fix::full(y));
        }
        Ok(WindFlight {
            initial,
            initial_gust,
            states,
            gusts,
            fixes,
        })
    }
}

/// The per-axis exact discretisation of `(p, v, γ)` (see [`WindAxis`]), by Van Loan.
///
/// # Errors
///
/// [`Error::InvalidParameter`] for bad drone parameters ([`DroneParams::validate`]); as
/// [`Wind::validate`]; [`Error::Track`] for a failed discretisation.
pub fn wind_axis<const D: usize>(params: &DroneParams, wind: &Wind<D>) -> Result<WindAxis> {
    params.validate()?;
    wind.validate()?;
    wind_axis_impl(
        params.viscosity,
        params.accel_psd,
        wind.gust_std,
        wind.gust_time,
        params.interval,
    )
}

fn wind_axis_impl(
    viscosity: f64,
    accel_psd: f64,
    gust_std: f64,
    gust_time: f64,
    interval: f64,
) -> Result<WindAxis> {
    let drift = SMatrix::<f64, 3, 3>::new(
        0.0,
        1.0,
        1.0,
        0.0,
        -viscosity,
        0.0,
        0.0,
        0.0,
        -1.0 / gust_time,
    );
    let gust_density = 2.0 * gust_std * gust_std / gust_time;
    let both = ContinuousModel::new(
        drift,
        SMatrix::<f64, 3, 3>::from_diagonal(&nalgebra::Vector3::new(0.0, accel_psd, gust_density)),
    )?;
    let gust_only = ContinuousModel::new(
        drift,
        SMatrix::<f64, 3, 3>::from_diagonal(&nalgebra::Vector3::new(0.0, 0.0, gust_density)),
    )?;
    let disc = both.discretise(interval)?;
    let gust_disc = gust_only.discretise(interval)?;
    let b = SMatrix::<f64, 3, 2>::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let input = both.discretise_input(&b, interval)?;
    Ok(WindAxis {
        transition: disc.transition,
        input,
        process_cov: disc.process_cov,
        gust_cov: gust_disc.process_cov,
    })
}

/// A mean wind that varies over the area, given on a regular grid and interpolated
/// bilinearly (clamped to the grid's edge outside it), m/s.
///
/// # Math
///
/// With the cell `(i, j)` holding `p` and the fractions `s, t ∈ [0, 1]` in it:
///
/// ```text
/// w̄(p) = (1-s)(1-t) w_{i,j} + s (1-t) w_{i+1,j} + (1-s) t w_{i,j+1} + s t w_{i+1,j+1}
/// ```
///
/// exact for a wind affine in each coordinate. In a step the drone uses the value at
/// its position at the start of the interval, held over it ([`WindyDrone::step_mean_with`]):
/// exact for a uniform field, first order in `D |∇w̄| |v|` otherwise.
#[derive(Debug, Clone, PartialEq)]
pub struct WindGrid {
    origin: Vector2<f64>,
    spacing: Vector2<f64>,
    nx: usize,
    ny: usize,
    values: Vec<Vector2<f64>>,
}

impl WindGrid {
    /// A grid with `nx x ny` nodes from `origin` (metres) with `spacing` (metres), and the
    /// node winds `values` in row-major order (`values[j * nx + i]` at
    /// `origin + (i dx, j dy)`).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidWindGrid`] for fewer than 2 nodes on an axis, a non-finite origin, a
    /// spacing that is not finite and `> 0`, or `values.len() != nx ny`;
    /// [`Error::NonFinite`] for a non-finite node wind (index = node).
    pub fn new(
        origin: Vector2<f64>,
        spacing: Vector2<f64>,
        nx: usize,
        ny: usize,
        values: Vec<Vector2<f64>>,
    ) -> Result<Self> {
        if nx < 2 || ny < 2 {
            return Err(Error::InvalidWindGrid {
                reason: "needs at least 2 nodes on each axis",
            });
        }
        if origin.iter().any(|x| !x.is_finite()) {
            return Err(Error::InvalidWindGrid {
                reason: "origin must be finite",
            });
        }
        if spacing.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(Error::InvalidWindGrid {
                reason: "spacing must be finite and > 0 metres",
            });
        }
        if nx.checked_mul(ny) != Some(values.len()) {
            return Err(Error::InvalidWindGrid {
                reason: "the number of node winds must be nx * ny",
            });
        }
        if let Some(index) = values.iter().position(|v| v.iter().any(|x| !x.is_finite())) {
            return Err(Error::NonFinite {
                what: "wind grid node",
                index,
            });
        }
        Ok(Self {
            origin,
            spacing,
            nx,
            ny,
            values,
        })
    }

    /// The fastest node wind, m/s (for the holding check).
    pub fn max_speed(&self) -> f64 {
        self.values.iter().map(|v| v.norm()).fold(0.0, f64::max)
    }

    /// The interpolated mean wind at `position` (metres); a non-finite position gives the
    /// grid's first node (never NaN).
    pub fn mean_at(&self, position: &Vector2<f64>) -> Vector2<f64> {
        let locate = |x: f64, o: f64, h: f64, n: usize| -> (usize, f64) {
            let r = (x - o) / h;
            if !r.is_finite() || r <= 0.0 {
                return (0, 0.0);
            }
            let max = (n - 1) as f64;
            if r >= max {
                return (n - 2, 1.0);
            }
            let i = (r.floor() as usize).min(n - 2);
            (i, r - i as f64)
        };
        let (i, s) = locate(position[0], self.origin[0], self.spacing[0], self.nx);
        let (j, t) = locate(position[1], self.origin[1], self.spacing[1], self.ny);
        let at = |a: usize, b: usize| self.values[b * self.nx + a];
        at(i, j) * ((1.0 - s) * (1.0 - t))
            + at(i + 1, j) * (s * (1.0 - t))
            + at(i, j + 1) * ((1.0 - s) * t)
            + at(i + 1, j + 1) * (s * t)
    }
}

/// The wind as a planner sees it: the belief of the mean wind and the gust now, and the
/// gust's dynamics; gives the expected drift path and draws drift paths (for scenarios on
/// common random numbers).
///
/// # Math
///
/// With `(w̄, γ_0) ~ N(m, P)` (`2 D` components: the mean wind, then the gust) and the
/// exact discretisation of [`WindAxis`]:
///
/// ```text
/// Δ_h = Σ_{k<h} (D w̄ + τ (1 - φ) γ_k + e_k),   γ_{k+1} = φ γ_k + η_k
/// E[Δ_h] = h D m_w̄ + τ (1 - φ^h) m_γ
/// ```
///
/// `(e_k, η_k)` is the gust's noise over `(p, γ)` (one draw for all drones: the gust is
/// uniform). The drift does not depend on the commands, so a drone's position in wind is
/// its still-air position plus `Δ_h`.
#[derive(Debug, Clone, PartialEq)]
pub struct WindDrift<const D: usize> {
    mean_wind: SVector<f64, D>,
    gust: SVector<f64, D>,
    sqrt: nalgebra::DMatrix<f64>,
    wind_gain: f64,
    gust_gain: f64,
    gust_decay: f64,
    gust_sqrt: SMatrix<f64, 2, 2>,
    gusty: bool,
}

impl<const D: usize> WindDrift<D> {
    /// The drift of `model`'s wind, with the belief `mean` (length `2 D`: mean wind then
    /// gust, m/s) and covariance `cov` (`2 D x 2 D`) of `(w̄, γ_0)`; without a gust the
    /// gust entries must be zero. A zero covariance is a known wind.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for sizes other than `2 D`; [`Error::NonFinite`] for a
    /// non-finite entry; [`Error::Track`] for a covariance that is not one.
    pub fn new<const S: usize>(
        model: &WindyDrone<S, D>,
        mean: &nalgebra::DVector<f64>,
        cov: &nalgebra::DMatrix<f64>,
    ) -> Result<Self> {
        let n = 2 * D;
        for found in [mean.len(), cov.nrows(), cov.ncols()] {
            if found != n {
                return Err(Error::DimensionMismatch {
                    what: "wind belief (mean wind, gust)",
                    expected: n,
                    found,
                });
            }
        }
        if let Some(index) = mean.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite {
                what: "wind belief mean",
                index,
            });
        }
        if let Some(index) = cov.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite {
                what: "wind belief covariance",
                index,
            });
        }
        let sym = (cov + cov.transpose()) * 0.5;
        let eig = sym.clone().symmetric_eigen();
        let scale = eig.eigenvalues.amax();
        if eig.eigenvalues.min() < -1e-9 * scale.max(1e-300) {
            return Err(Error::Track(track_core::Error::NotPositiveSemiDefinite {
                matrix: "wind belief covariance",
                min_eigenvalue: eig.eigenvalues.min(),
            }));
        }
        // Symmetric square root V diag(sqrt λ) (PSD: λ clipped at 0 from rounding).
        let root =
            nalgebra::DVector::from_iterator(n, eig.eigenvalues.iter().map(|l| l.max(0.0).sqrt()));
        let sqrt = &eig.eigenvectors * nalgebra::DMatrix::from_diagonal(&root);
        let gc = model.axis().gust_cov;
        Ok(Self {
            mean_wind: SVector::<f64, D>::from_fn(|i, _| mean[i]),
            gust: SVector::<f64, D>::from_fn(|i, _| mean[D + i]),
            sqrt,
            wind_gain: model.wind_gain(),
            gust_gain: model.gust_gain(),
            gust_decay: model.gust_decay(),
            gust_sqrt: psd_sqrt(&SMatrix::<f64, 2, 2>::new(
                gc[(0, 0)],
                gc[(0, 2)],
                gc[(2, 0)],
                gc[(2, 2)],
            )),
            gusty: model.wind().has_gust(),
        })
    }

    /// The model's own wind, known exactly (its mean, the gust `gust` now).
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite gust.
    pub fn known<const S: usize>(model: &WindyDrone<S, D>, gust: &SVector<f64, D>) -> Result<Self> {
        let mean = nalgebra::DVector::from_iterator(
            2 * D,
            model.wind().mean.iter().chain(gust.iter()).copied(),
        );
        Self::new(model, &mean, &nalgebra::DMatrix::zeros(2 * D, 2 * D))
    }

    /// The expected mean wind, m/s.
    pub fn mean_wind(&self) -> &SVector<f64, D> {
        &self.mean_wind
    }

    /// The expected drift `E[Δ_h]`, `h = 1 ..= out.len()`, metres, into `out`.
    pub fn mean_drift_into(&self, out: &mut [SVector<f64, D>]) {
        let mut acc = SVector::<f64, D>::zeros();
        let mut g = self.gust;
        for slot in out.iter_mut() {
            acc += self.mean_wind * self.wind_gain + g * self.gust_gain;
            g *= self.gust_decay;
            *slot = acc;
        }
    }

    /// Draws one drift path `Δ_1 .. Δ_T` (`T = out.len()`) into `out`, allocating
    /// nothing. Draws, in order: `2 D` normals for `(w̄, γ_0)`, then per step and axis 2
    /// for the gust's noise (only with a gust).
    pub fn sample_drift_into<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [SVector<f64, D>]) {
        let mut w = self.mean_wind;
        let mut g = self.gust;
        for c in 0..2 * D {
            let z = standard_normal::<1, R>(rng)[0];
            for r in 0..D {
                w[r] += self.sqrt[(r, c)] * z;
                g[r] += self.sqrt[(D + r, c)] * z;
            }
        }
        let mut acc = SVector::<f64, D>::zeros();
        for slot in out.iter_mut() {
            acc += w * self.wind_gain + g * self.gust_gain;
            g *= self.gust_decay;
            if self.gusty {
                for a in 0..D {
                    let e = self.gust_sqrt * standard_normal::<2, R>(rng);
                    acc[a] += e[0];
                    g[a] += e[1];
                }
            }
            *slot = acc;
        }
    }
}

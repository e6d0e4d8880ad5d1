//! The exact speed limit: the admissible commands given the current velocity.
//!
//! The paper's bound on the commands, the fixed disc `|u| <= g Vmax`, is sufficient for
//! `|v(t)| <= Vmax` at every instant but not necessary. The exact admissible set over one
//! interval is a disc too, but one that moves with the current velocity
//! ([`DroneModel::admissible_disc`]); [`SpeedLimitKind`] chooses which of the two a model
//! uses, and the rest of the crate (rendezvous, follow controller, projections) asks the
//! model for its disc, so a later drift term (wind) only changes where the disc is.

use nalgebra::SVector;

use crate::model::{Command, DroneModel, check_finite_vector};
use crate::{Error, Result};

/// The relative slack of a speed check on a noise-free path: `|v_k| <= Vmax (1 + 1e-12)`.
///
/// A command projected onto the exact disc puts the next velocity on the circle
/// `|v| = Vmax` up to the rounding of a handful of operations per step (a few ulps,
/// `~1e-15` relative); rolled out over a horizon the rounding stays far below `1e-12`.
pub const SPEED_SLACK: f64 = 1e-12;

/// Which set of commands a drone model admits.
///
/// # Math
///
/// Over one interval of length `D` under the constant command `u` (per axis, `g > 0`)
///
/// ```text
/// v(t) = e^{-g t} v_0 + (1 - e^{-g t}) u / g,          t in [0, D]
///      = v_0 + s(t) (v_D - v_0),   s(t) = (1 - e^{-g t}) / (1 - e^{-g D}) in [0, 1]
/// ```
///
/// (`s(t) = t / D` at `g = 0`): the velocity moves monotonically along the straight
/// segment from `v_0` to `v_D = b v_0 + f_v u` (`b = e^{-gD}`, `f_v = (1 - e^{-gD}) / g`,
/// or `f_v = D` at `g = 0`). The norm is convex, so the largest speed over the interval is
/// `max(|v_0|, |v_D|)`, and for a drone with `|v_0| <= Vmax`
///
/// ```text
/// |v(t)| <= Vmax for all t in [0, D]   <=>   |b v_0 + f_v u| <= Vmax
///                                      <=>   |u - c(v_0)| <= r,
///     c(v_0) = -(b / f_v) v_0,   r = Vmax / f_v.
/// ```
///
/// * [`SpeedLimitKind::Disc`] (the paper's, the default): `|u| <= g Vmax`, a subset of
///   every exact disc with `|v_0| <= Vmax` (`v_D` is then a convex combination of `v_0`
///   and `u / g`).
/// * [`SpeedLimitKind::Exact`]: the disc `|u - c(v_0)| <= r`. From rest it is centred at
///   0 with radius `Vmax / f_v = g Vmax / (1 - e^{-gD})`: `1 / (1 - e^{-1}) = 1.582` times
///   the fixed disc at `g D = 1`. It also admits commands to a drag-free drone (`g = 0`,
///   `r = Vmax / D`), whose fixed disc is `{0}`.
///
/// A drone that starts above `Vmax` (an estimate, or noise) has its largest speed over the
/// first interval at its start whatever the command; the exact disc still brings it to
/// `|v_D| <= Vmax` at the next sample (the disc is never empty: `u = c(v_0)` stops it).
///
/// # References
///
/// Paper section II.B (the viscosity and the threshold `Vmax`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SpeedLimitKind {
    /// The fixed disc `|u| <= g Vmax` (sufficient, state-independent; the paper's case).
    #[default]
    Disc,
    /// The exact disc `|b v_0 + f_v u| <= Vmax`, moving with the current velocity.
    Exact,
}

/// A disc of admissible commands `{u : |u - center| <= radius}`, m/s².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmissibleDisc<const D: usize> {
    /// The centre, m/s².
    pub center: SVector<f64, D>,
    /// The radius, m/s² (`>= 0`).
    pub radius: f64,
}

impl<const D: usize> AdmissibleDisc<D> {
    /// Whether `u` is in the disc, allowing the relative slack [`SPEED_SLACK`] of the
    /// radius.
    pub fn contains(&self, u: &SVector<f64, D>) -> bool {
        (u - self.center).norm() <= self.radius * (1.0 + SPEED_SLACK)
    }

    /// The largest `|u|` over the disc, m/s².
    pub fn max_norm(&self) -> f64 {
        self.center.norm() + self.radius
    }

    /// The point of the disc nearest to a finite `u` (the radial projection towards the
    /// centre), never outside the disc by more than rounding of the centre.
    pub fn project(&self, u: &SVector<f64, D>) -> SVector<f64, D> {
        let mut offset = u - self.center;
        let mut norm = offset.norm();
        if norm <= self.radius {
            return *u;
        }
        if norm.is_infinite() {
            offset /= offset.amax();
            norm = offset.norm();
        }
        if self.radius <= 0.0 || norm == 0.0 {
            return self.center;
        }
        offset *= self.radius / norm;
        while offset.norm() > self.radius {
            offset *= 1.0 - 2.0 * f64::EPSILON;
        }
        self.center + offset
    }
}

impl<const S: usize, const D: usize> DroneModel<S, D> {
    /// Which admissible set this model uses (see [`SpeedLimitKind`]).
    pub fn speed_limit_kind(&self) -> SpeedLimitKind {
        self.kind
    }

    /// The same model with the admissible set `kind`.
    #[must_use]
    pub fn with_speed_limit_kind(mut self, kind: SpeedLimitKind) -> Self {
        self.kind = kind;
        self
    }

    /// The velocity coefficients of one step: `v_D = b v_0 + f_v u` (`b`, `f_v`).
    pub fn velocity_coefficients(&self) -> (f64, f64) {
        (self.axis.b, self.axis.fv)
    }

    /// The admissible commands of one interval from the velocity `velocity` (m/s).
    ///
    /// # Math
    ///
    /// ```text
    /// Disc:   center 0,                radius g Vmax
    /// Exact:  center -(b / f_v) v_0,   radius Vmax / f_v
    /// ```
    ///
    /// (see [`SpeedLimitKind`] for the proof that the exact disc is exactly the set of
    /// commands with `|v(t)| <= Vmax` over the whole interval when `|v_0| <= Vmax`).
    pub fn admissible_disc(&self, velocity: &SVector<f64, D>) -> AdmissibleDisc<D> {
        match self.kind {
            SpeedLimitKind::Disc => AdmissibleDisc {
                center: SVector::zeros(),
                radius: self.speed_limit().command_bound(),
            },
            SpeedLimitKind::Exact => {
                let (b, fv) = self.velocity_coefficients();
                AdmissibleDisc {
                    center: velocity * (-b / fv),
                    radius: self.params().vmax / fv,
                }
            }
        }
    }

    /// The admissible command nearest to `value` from the velocity `velocity`: the radial
    /// projection onto [`DroneModel::admissible_disc`] (for the disc kind the same command
    /// as [`DroneModel::clamped_command`]).
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite velocity or value.
    pub fn project_command(
        &self,
        velocity: &SVector<f64, D>,
        value: &SVector<f64, D>,
    ) -> Result<Command<D>> {
        check_finite_vector(velocity, "velocity")?;
        check_finite_vector(value, "command")?;
        Ok(self.project_unchecked(velocity, value))
    }

    /// [`DroneModel::project_command`] for finite inputs.
    pub(crate) fn project_unchecked(
        &self,
        velocity: &SVector<f64, D>,
        value: &SVector<f64, D>,
    ) -> Command<D> {
        match self.kind {
            SpeedLimitKind::Disc => Command::project(*value, self.speed_limit().command_bound()),
            SpeedLimitKind::Exact => {
                let disc = self.admissible_disc(velocity);
                Command::exact(disc.project(value), disc.max_norm())
            }
        }
    }

    /// A command checked against the admissible disc at `velocity`.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite input; [`Error::InadmissibleCommand`] (with
    /// `bound` the disc's radius and `norm` the distance from its centre) for a command
    /// outside the disc (beyond the slack [`SPEED_SLACK`]).
    pub fn admissible_command(
        &self,
        velocity: &SVector<f64, D>,
        value: &SVector<f64, D>,
    ) -> Result<Command<D>> {
        check_finite_vector(velocity, "velocity")?;
        check_finite_vector(value, "command")?;
        let disc = self.admissible_disc(velocity);
        if !disc.contains(value) {
            return Err(Error::InadmissibleCommand {
                norm: (value - disc.center).norm(),
                bound: disc.radius,
                index: None,
            });
        }
        Ok(self.project_unchecked(velocity, value))
    }

    /// Makes a command sequence admissible along its own noise-free path from `start`:
    /// each command in turn is projected onto the disc of the velocity the earlier
    /// (already admissible) commands lead to. Returns how many commands changed; an
    /// admissible sequence is left as it is (with the disc kind: every command with
    /// `|u| <= g Vmax`).
    ///
    /// Used for a warm start whose start state moved (a receding-horizon plan shifted by
    /// one step meets a drone whose estimated velocity is not the planned one).
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite start.
    pub fn make_admissible(
        &self,
        start: &SVector<f64, S>,
        commands: &mut [Command<D>],
    ) -> Result<usize> {
        check_finite_vector(start, "start state")?;
        let mut x = *start;
        let mut changed = 0;
        for c in commands.iter_mut() {
            let v = Self::velocity(&x);
            let disc = self.admissible_disc(&v);
            if !disc.contains(c.value()) || self.check_command(c, 0).is_err() {
                *c = self.project_unchecked(&v, c.value());
                changed += 1;
            }
            x = self.step_unchecked(&x, c);
        }
        Ok(changed)
    }

    /// The largest speed (m/s) at every instant of the noise-free path from `start` under
    /// `commands`, and the first step `k` (0-based interval) where it exceeds
    /// `Vmax (1 + SPEED_SLACK)` if any.
    ///
    /// # Math
    ///
    /// The maximum over interval `k` is `max(|v_k|, |v_{k+1}|)` (see [`SpeedLimitKind`]),
    /// so the maximum over the path is the largest sampled speed.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite start.
    pub fn path_max_speed(
        &self,
        start: &SVector<f64, S>,
        commands: &[Command<D>],
    ) -> Result<(f64, Option<usize>)> {
        check_finite_vector(start, "start state")?;
        let vmax = self.params().vmax * (1.0 + SPEED_SLACK);
        let mut x = *start;
        let mut max = Self::velocity(&x).norm();
        let mut first = None;
        for (k, c) in commands.iter().enumerate() {
            x = self.step_unchecked(&x, c);
            let speed = Self::velocity(&x).norm();
            if speed > vmax && first.is_none() {
                first = Some(k);
            }
            max = max.max(speed);
        }
        Ok((max, first))
    }

    /// The admissible replacement of command `k` of an admissible sequence by `value`:
    /// `value` is projected onto its own disc (at the velocity `v_k`, which command `k`
    /// does not change), then pulled back along the segment towards the current command
    /// as far as needed for every later velocity `v_{k+2} .. v_n` to stay within `Vmax`
    /// with the later commands unchanged. `states` holds the sequence's noise-free states
    /// `x_0 .. x_n` (`n = states.len() - 1`), `current` the command now at `k`.
    ///
    /// # Math
    ///
    /// With the later commands fixed, a change `Δ` of `u_k` moves the later velocities by
    /// `v_m(θ) = v_m + θ b^{m-k-1} f_v Δ` along the segment `u_k + θ Δ`, `θ in [0, 1]`.
    /// Each `|v_m(θ)|² <= Vmax²` is a quadratic inequality in `θ` whose feasible set is an
    /// interval containing 0 (the current sequence is admissible); the largest admissible
    /// `θ` is the smallest of their upper roots (closed form, no iteration). For the disc
    /// kind the projection alone is exact (every later command keeps `|u| <= g Vmax`), so
    /// this is [`DroneModel::clamped_command`].
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite value or state; [`Error::DimensionMismatch`]
    /// when `k + 1 >= states.len()`.
    pub fn retract_command(
        &self,
        states: &[SVector<f64, S>],
        k: usize,
        current: &Command<D>,
        value: &SVector<f64, D>,
    ) -> Result<Command<D>> {
        check_finite_vector(value, "command")?;
        if self.kind == SpeedLimitKind::Disc {
            return Ok(Command::project(*value, self.speed_limit().command_bound()));
        }
        if k + 1 >= states.len() {
            return Err(Error::DimensionMismatch {
                what: "retraction states (x_0 .. x_n with n > k)",
                expected: k + 2,
                found: states.len(),
            });
        }
        for (m, s) in states.iter().enumerate() {
            if s.iter().any(|x| !x.is_finite()) {
                return Err(Error::NonFinite {
                    what: "retraction states",
                    index: m,
                });
            }
        }
        let v_k = Self::velocity(&states[k]);
        let projected = self.project_unchecked(&v_k, value);
        let delta = projected.value() - current.value();
        let (b, fv) = self.velocity_coefficients();
        let vmax = self.params().vmax;
        let mut theta: f64 = 1.0;
        let mut shift = delta * fv;
        // Velocity v_{k+1} is inside its disc by the projection; check v_{k+2} .. v_n.
        for state in states.iter().skip(k + 2) {
            shift *= b;
            let v = Self::velocity(state);
            let w2 = shift.norm_squared();
            if w2 == 0.0 {
                break;
            }
            let vw = v.dot(&shift);
            // |v + θ w|² <= Vmax²: θ <= (-v·w + sqrt((v·w)² - |w|² (|v|² - Vmax²))) / |w|².
            let c = (v.norm_squared() - vmax * vmax).max(0.0);
            let disc = vw * vw - w2 * c;
            let upper = if disc <= 0.0 {
                0.0
            } else {
                (-vw + disc.sqrt()) / w2
            };
            theta = theta.min(upper.max(0.0));
        }
        if theta >= 1.0 {
            return Ok(projected);
        }
        let u = current.value() + delta * theta;
        Ok(self.project_unchecked(&v_k, &u))
    }
}

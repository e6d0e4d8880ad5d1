//! The discrete linear-Gaussian state-space model (paper eq. 3-6).

use std::borrow::Cow;

use nalgebra::{SMatrix, SVector};

use crate::continuous::{ContinuousModel, Discretisation, KinematicTerms};
use crate::linalg::{
    Real, c, check_covariance, check_finite, check_positive_definite, symmetrise, to_f64,
};
use crate::{ControlInputs, Error, Gaussian, Result};

/// A validated discrete linear-Gaussian model with `S` states and `M` measured components.
///
/// # Math
///
/// ```text
/// x_k = T x_{k-1} + φ_k,     φ_k ~ N(0, Q)       (paper eq. 3)
/// y_k = C x_k + M_k,         M_k ~ N(0, R)       (paper eq. 6; the paper calls R "H")
/// ```
///
/// It can only be built by constructors that check it ([`LinearGaussian::from_matrices`],
/// [`LinearGaussian::from_continuous`]), so a filter step on a built model can fail only
/// numerically. At construction the model detects the structure of the paper's target
/// (`C` selects components, `T = [[I, a I], [0, b I]]`), which the filter exploits for
/// speed with identical results.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearGaussian<T: Real, const S: usize, const M: usize> {
    transition: SMatrix<T, S, S>,
    process_cov: SMatrix<T, S, S>,
    observation: SMatrix<T, M, S>,
    obs_cov: SMatrix<T, M, M>,
    pub(crate) structure: Structure<T, M>,
}

/// What the filter may exploit about a model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Structure<T, const M: usize> {
    /// `C` is a selection: row `i` is the unit vector of state component `selection[i]`.
    pub(crate) selection: Option<[usize; M]>,
    /// `T = [[I, a I], [0, b I]]` with blocks of size `S / 2`.
    pub(crate) kinematic: Option<(T, T)>,
    /// `C = [I 0]` with `S = 2 M`: the fix measures the positions.
    pub(crate) positions: bool,
    /// `positions`, and `R` diagonal (its off-diagonal entries exactly zero): on a prior
    /// without cross-axis covariance the update is `M` independent two-state updates
    /// (issue 14, `crate::hot::update_axes`). Follows every change of `R`.
    pub(crate) axes_split: bool,
    /// `T` kinematic and `Q` without cross-axis entries (axis `x` the components `x`
    /// and `S / 2 + x`; all others exactly zero): on a state without cross-axis
    /// covariance the prediction is `S / 2` independent two-state predictions (issue 14,
    /// `crate::hot::predict_axes`). Follows every change of `T` and `Q`.
    pub(crate) process_split: bool,
}

impl<T: Real, const M: usize> Structure<T, M> {
    fn new<const S: usize>(
        selection: Option<[usize; M]>,
        kinematic: Option<(T, T)>,
        obs_cov: &SMatrix<T, M, M>,
        process_cov: &SMatrix<T, S, S>,
    ) -> Self {
        let positions =
            S == 2 * M && selection.is_some_and(|sel| sel.iter().enumerate().all(|(i, &j)| i == j));
        Self {
            selection,
            kinematic,
            positions,
            axes_split: positions && is_diagonal(obs_cov),
            process_split: kinematic.is_some() && crate::hot::axes_uncoupled(process_cov),
        }
    }

    /// The structure after `Q` changed to `process_cov`.
    fn with_process_cov<const S: usize>(mut self, process_cov: &SMatrix<T, S, S>) -> Self {
        self.process_split = self.kinematic.is_some() && crate::hot::axes_uncoupled(process_cov);
        self
    }

    /// The structure after `R` changed to `obs_cov`.
    fn with_obs_cov(mut self, obs_cov: &SMatrix<T, M, M>) -> Self {
        self.axes_split = self.positions && is_diagonal(obs_cov);
        self
    }
}

/// Whether every off-diagonal entry of `m` is exactly zero.
fn is_diagonal<T: Real, const M: usize>(m: &SMatrix<T, M, M>) -> bool {
    (0..M).all(|j| (0..M).all(|i| i == j || m[(i, j)] == T::zero()))
}

impl<T: Real, const S: usize, const M: usize> LinearGaussian<T, S, M> {
    /// A model from its four matrices.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for any non-finite entry; [`Error::NotSymmetric`] or
    /// [`Error::NotPositiveSemiDefinite`] when `Q` is not a covariance;
    /// [`Error::NotPositiveDefinite`] when `R` is not positive definite (a fix with an
    /// exactly known component cannot be conditioned on by a filter).
    pub fn from_matrices(
        transition: SMatrix<T, S, S>,
        process_cov: SMatrix<T, S, S>,
        observation: SMatrix<T, M, S>,
        obs_cov: SMatrix<T, M, M>,
    ) -> Result<Self> {
        check_finite(&transition, "transition T")?;
        check_covariance(&process_cov, "process covariance Q")?;
        check_finite(&observation, "observation C")?;
        check_positive_definite(&obs_cov, "measurement covariance R")?;
        let obs_cov = symmetrise(&obs_cov);
        let process_cov = symmetrise(&process_cov);
        let structure = Structure::new(
            detect_selection(&observation),
            detect_kinematic(&transition),
            &obs_cov,
            &process_cov,
        );
        Ok(Self {
            transition,
            process_cov,
            observation,
            obs_cov,
            structure,
        })
    }

    /// The exact discretisation of a continuous model over `dt` seconds, observed through
    /// `C` with noise `R`.
    ///
    /// # Errors
    ///
    /// As [`ContinuousModel::discretise`] and [`LinearGaussian::from_matrices`].
    pub fn from_continuous(
        continuous: &ContinuousModel<T, S>,
        dt: T,
        observation: SMatrix<T, M, S>,
        obs_cov: SMatrix<T, M, M>,
    ) -> Result<Self> {
        let d = continuous.discretise(dt)?;
        Self::from_matrices(d.transition, d.process_cov, observation, obs_cov)
    }

    /// The paper's radar on a position-velocity target: `C = [I 0]` (the fix measures the
    /// `M = S / 2` positions) and `R = σ² I`, with `σ = meas_std` metres per axis, the
    /// target discretised over `dt` seconds.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a `meas_std` that is not finite and positive;
    /// [`Error::DimensionMismatch`] unless `S = 2 M`; as
    /// [`LinearGaussian::from_continuous`].
    pub fn position_radar(continuous: &ContinuousModel<T, S>, dt: T, meas_std: T) -> Result<Self> {
        if !meas_std.is_finite() || meas_std <= T::zero() {
            return Err(Error::InvalidParameter {
                name: "meas_std",
                value: to_f64(meas_std),
                reason: "must be finite and > 0 (metres)",
            });
        }
        let c = crate::position_observation::<T, S, M>()?;
        Self::from_continuous(
            continuous,
            dt,
            c,
            SMatrix::<T, M, M>::identity() * (meas_std * meas_std),
        )
    }

    /// The same model with another discretisation (`T`, `Q`); `C` and `R` are kept.
    ///
    /// # Errors
    ///
    /// As [`LinearGaussian::from_matrices`] for `T` and `Q`.
    pub fn with_dynamics(&self, d: &Discretisation<T, S>) -> Result<Self> {
        check_finite(&d.transition, "transition T")?;
        check_covariance(&d.process_cov, "process covariance Q")?;
        let process_cov = symmetrise(&d.process_cov);
        Ok(Self {
            transition: d.transition,
            process_cov,
            observation: self.observation,
            obs_cov: self.obs_cov,
            structure: Structure::new(
                self.structure.selection,
                detect_kinematic(&d.transition),
                &self.obs_cov,
                &process_cov,
            ),
        })
    }

    /// Overwrites `T` and `Q` in place with the exact discretisation over `dt` seconds of
    /// the viscous model of viscosity `g` and intensity `q`
    /// ([`ContinuousModel::viscous`], closed form, paper eq. 3-5), `Q` times `noise_scale`
    /// entrywise; `C` and `R` are kept. The result equals, bit for bit,
    /// `self.with_dynamics(&d)` with `d` the discretisation
    /// `ContinuousModel::viscous(g, q)?.discretise(dt)?` whose `Q` entries are multiplied
    /// by `noise_scale` (`tests/viscous_dynamics.rs`), at a fraction of its cost: for a
    /// sampler's or an optimiser's trial viscosity, one call per interval and trial.
    ///
    /// Nothing is validated but the four scalars and the finiteness of `T` and `Q`,
    /// because the closed form is a covariance by construction: per axis `Q` is
    /// `q [[Q_pp, Q_pv], [Q_pv, Q_vv]]` with `Q_vv = (1 - e^{-2x}) / (2g)`,
    /// `Q_pv = (1 - e^{-x})² / (2g²)` and `Q_pp = (x - 2 (1 - e^{-x}) + (1 - e^{-2x}) / 2)
    /// / g³` (`x = g D`), the integral of `q v(s) v(s)ᵀ` with `v(s) = ((1 - e^{-gs}) / g,
    /// e^{-gs})`, so its determinant is at least a quarter of `Q_pp Q_vv` for every
    /// `x > 0` (the limit `1 / 4` as `x -> 0`, 1 as `x -> ∞`): rounding (relative
    /// `1e-16`) cannot make it indefinite, and [`LinearGaussian::with_dynamics`]'s
    /// `check_covariance` never rejects it (checked over a grid of `g`, `q`, `D` in the
    /// test); `T = [[I, a I], [0, b I]]` and `Q`'s blocks of multiples of `I` are the
    /// structure the filter exploits by construction, so nothing is re-detected either.
    /// A covariance that overflows is still reported ([`Error::NonFinite`]), as by
    /// `with_dynamics`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for an odd `S`, `g` or `q` not finite and `>= 0`, `dt`
    /// not finite and `> 0`, or `noise_scale` not finite and `>= 0`; [`Error::NonFinite`]
    /// when `T` or `Q` overflows. On error `self` is left unchanged.
    ///
    /// ```
    /// use track_core::{ContinuousModel, PaperModel};
    /// # fn main() -> Result<(), track_core::Error> {
    /// let target = ContinuousModel::viscous(0.1, 0.5)?;
    /// let mut model = PaperModel::position_radar(&target, 1.0, 4.0)?;
    /// // A trial viscosity g = 0.2 over an interval of 1.3 s.
    /// model.set_viscous_dynamics(0.2, 0.5, 1.3, 1.0)?;
    /// let slow = ContinuousModel::viscous(0.2, 0.5)?.discretise(1.3)?;
    /// assert_eq!(model, PaperModel::position_radar(&target, 1.0, 4.0)?.with_dynamics(&slow)?);
    /// # Ok(())
    /// # }
    /// ```
    pub fn set_viscous_dynamics(
        &mut self,
        viscosity: T,
        accel_psd: T,
        dt: T,
        noise_scale: T,
    ) -> Result<()> {
        // The checks of `ContinuousModel::viscous` and of the interval.
        ContinuousModel::<T, S>::check_viscous(viscosity, accel_psd)?;
        if !dt.is_finite() || dt <= T::zero() {
            return Err(Error::InvalidParameter {
                name: "interval dt",
                value: to_f64(dt),
                reason: "must be finite and > 0 seconds",
            });
        }
        if !noise_scale.is_finite() || noise_scale < T::zero() {
            return Err(Error::InvalidParameter {
                name: "process noise scale",
                value: to_f64(noise_scale),
                reason: "must be finite and >= 0",
            });
        }
        let terms = KinematicTerms::new(viscosity, dt);
        self.set_kinematic_terms(&terms, accel_psd, dt, noise_scale)
    }

    /// [`LinearGaussian::set_viscous_dynamics`] from the terms of the interval at the
    /// viscosity (`KinematicTerms::new(g, dt)`), the scalars already checked.
    #[inline]
    pub(crate) fn set_kinematic_terms(
        &mut self,
        terms: &KinematicTerms<T>,
        accel_psd: T,
        dt: T,
        noise_scale: T,
    ) -> Result<()> {
        let d = terms.discretisation::<S>(accel_psd, dt, noise_scale);
        // The first checks of `with_dynamics` (`check_covariance` starts with the
        // finiteness of Q); the rest holds by construction (see above).
        check_finite(&d.transition, "transition T")?;
        check_finite(&d.process_cov, "process covariance Q")?;
        // Symmetric already; symmetrised as `with_dynamics` does, for the same bits at the
        // edge of overflow.
        let process_cov = symmetrise(&d.process_cov);
        let d2 = S / 2;
        let kinematic = Some((d.transition[(0, d2)], d.transition[(d2, d2)]));
        self.structure = Structure::new(
            self.structure.selection,
            kinematic,
            &self.obs_cov,
            &process_cov,
        );
        self.transition = d.transition;
        self.process_cov = process_cov;
        Ok(())
    }

    /// Overwrites the entries of `T` and `Q` that the closed form sets, `(a, b, Q_pp, Q_pv,
    /// Q_vv)` per axis, and the structure's `(a, b)`, on a model whose `T` and `Q` already
    /// have the closed form's pattern (every other entry exactly zero, ones on `T`'s
    /// position diagonal) and whose structure was detected on them: a model built from a
    /// kinematic closed form (`IrregularModel`'s nominal model). The result is then
    /// [`LinearGaussian::set_kinematic_terms`]'s, bit for bit: its checks pass and its
    /// symmetrisation changes nothing when every value is finite and at most `MAX / 2`
    /// (`(v + v) / 2 = v` exactly), and the structure is the one detected on the same
    /// pattern. Returns `false` and changes nothing otherwise, for the caller to take that
    /// path (which reports the error, if any).
    #[inline]
    pub(crate) fn overwrite_kinematic(&mut self, values: [T; 5]) -> bool {
        debug_assert!(self.structure.kinematic.is_some() && self.structure.process_split);
        let half_max = T::max_value().map_or(T::zero(), |m| m * c(0.5));
        if !values.iter().all(|v| v.abs() <= half_max) {
            return false;
        }
        let [a, b, qpp, qpv, qvv] = values;
        let d = S / 2;
        for i in 0..d {
            self.transition[(i, d + i)] = a;
            self.transition[(d + i, d + i)] = b;
            self.process_cov[(i, i)] = qpp;
            self.process_cov[(i, d + i)] = qpv;
            self.process_cov[(d + i, i)] = qpv;
            self.process_cov[(d + i, d + i)] = qvv;
        }
        self.structure.kinematic = Some((a, b));
        true
    }

    /// The same model with its noise covariances scaled: `Q -> q_scale Q`,
    /// `R -> r_scale R`. A positive scale keeps a covariance a covariance, so nothing is
    /// re-validated but the scales: cheap enough for every sweep of a sampler that learns
    /// noise levels or weights fixes (a Student-t fix is `R / w_k`).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a scale that is not finite and positive
    /// (`q_scale` may be zero: no process noise).
    pub fn with_noise_scales(&self, q_scale: T, r_scale: T) -> Result<Self> {
        if !q_scale.is_finite() || q_scale < T::zero() {
            return Err(Error::InvalidParameter {
                name: "process noise scale",
                value: to_f64(q_scale),
                reason: "must be finite and >= 0",
            });
        }
        if !r_scale.is_finite() || r_scale <= T::zero() {
            return Err(Error::InvalidParameter {
                name: "measurement noise scale",
                value: to_f64(r_scale),
                reason: "must be finite and > 0",
            });
        }
        let mut out = self.clone();
        out.process_cov *= q_scale;
        out.obs_cov *= r_scale;
        out.structure = out
            .structure
            .with_obs_cov(&out.obs_cov)
            .with_process_cov(&out.process_cov);
        Ok(out)
    }

    /// Overwrites this model's process covariance in place with another model's, scaled:
    /// `Q <- scale Q_source`. `T`, `C` and `R` (and the structure the filter exploits) are
    /// kept. `self` stays valid without re-validating anything but the scale and the
    /// product, because `source`'s `Q` was validated when `source` was built and a
    /// non-negative scale keeps a covariance a covariance.
    ///
    /// This is the in-place form of [`LinearGaussian::with_noise_scales`] for a sampler
    /// that keeps per-step working copies of unit-noise reference models, allocated once,
    /// and rescales them every sweep (`Q_k = q Q1_k` for a learned intensity `q`): it
    /// writes the `S x S` entries of `Q` and nothing else. When `self` is a copy of
    /// `source` up to its noise, the result equals, bit for bit,
    /// `source.with_noise_scales(scale, 1)` with `self`'s `R`.
    ///
    /// # Math
    ///
    /// ```text
    /// Q_ij <- scale · (Q_source)_ij        (entrywise; PSD for scale >= 0)
    /// ```
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a scale that is not finite and `>= 0` (zero: no
    /// process noise); [`Error::NonFinite`] when the product overflows. On error `self`
    /// is left unchanged.
    #[doc(alias = "Q")]
    #[inline]
    pub fn set_process_cov_scaled(&mut self, source: &Self, scale: T) -> Result<()> {
        if !scale.is_finite() || scale < T::zero() {
            return Err(Error::InvalidParameter {
                name: "process noise scale",
                value: to_f64(scale),
                reason: "must be finite and >= 0",
            });
        }
        let scaled = source.process_cov * scale;
        check_finite(&scaled, "scaled process covariance Q")?;
        self.process_cov = scaled;
        self.structure = self.structure.with_process_cov(&self.process_cov);
        Ok(())
    }

    /// Overwrites this model's measurement covariance in place with another model's,
    /// scaled: `R <- scale R_source`. `T`, `C` and `Q` (and the structure the filter
    /// exploits) are kept. `self` stays valid without re-validating anything but the
    /// scale and the product, because `source`'s `R` was validated positive definite when
    /// `source` was built and a positive scale keeps it so.
    ///
    /// This is the in-place form of [`LinearGaussian::with_noise_scales`] for per-step
    /// working models allocated once and rescaled every sweep, such as a Student-t fix
    /// as a scale mixture, `R_k = R / w_k` with a fresh weight `w_k` per sweep: it writes
    /// the `M x M` entries of `R` and nothing else. When `self` is a copy of `source` up
    /// to its noise, the result equals, bit for bit, `source.with_noise_scales(1, scale)`
    /// with `self`'s `Q`. (The model caches no factor of `R`: the filter factorises the
    /// innovation covariance `C P Cᵀ + R` at each update.)
    ///
    /// # Math
    ///
    /// ```text
    /// R_ij <- scale · (R_source)_ij        (entrywise; positive definite for scale > 0)
    /// ```
    ///
    /// A scale small enough that `R`'s entries underflow leaves a model on which the
    /// filter can fail numerically ([`Error::NotPositiveDefinite`] of the innovation
    /// covariance), as for any model.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a scale that is not finite and `> 0`;
    /// [`Error::NonFinite`] when the product overflows. On error `self` is left
    /// unchanged.
    ///
    /// # Example
    ///
    /// ```
    /// use track_core::{ContinuousModel, PaperModel};
    /// # fn main() -> Result<(), track_core::Error> {
    /// let unit = PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5)?, 1.0, 1.0)?;
    /// // Per-step working copies, made once.
    /// let mut steps = vec![unit.clone(); 3];
    /// // Every sweep: R_k = s² I / w_k in place.
    /// let (s2, weights) = (16.0, [1.0, 0.25, 2.0]);
    /// for (m, w) in steps.iter_mut().zip(weights) {
    ///     m.set_obs_cov_scaled(&unit, s2 / w)?;
    /// }
    /// assert_eq!(steps[1].obs_cov()[(0, 0)], 64.0);
    /// assert_eq!(steps[1], unit.with_noise_scales(1.0, 64.0)?);
    /// assert!(steps[0].set_obs_cov_scaled(&unit, f64::NAN).is_err());
    /// assert_eq!(steps[0].obs_cov()[(0, 0)], 16.0); // unchanged on error
    /// # Ok(())
    /// # }
    /// ```
    #[doc(alias = "R")]
    #[inline]
    pub fn set_obs_cov_scaled(&mut self, source: &Self, scale: T) -> Result<()> {
        if !scale.is_finite() || scale <= T::zero() {
            return Err(Error::InvalidParameter {
                name: "measurement noise scale",
                value: to_f64(scale),
                reason: "must be finite and > 0",
            });
        }
        let scaled = source.obs_cov * scale;
        check_finite(&scaled, "scaled measurement covariance R")?;
        self.obs_cov = scaled;
        self.structure = self.structure.with_obs_cov(&self.obs_cov);
        Ok(())
    }

    /// The same model with another measurement covariance `R` (for a sampler that learns a
    /// full `R`, e.g. by an inverse-Wishart step).
    ///
    /// # Errors
    ///
    /// As [`LinearGaussian::from_matrices`] for `R`.
    pub fn with_obs_cov(&self, obs_cov: SMatrix<T, M, M>) -> Result<Self> {
        check_positive_definite(&obs_cov, "measurement covariance R")?;
        let mut out = self.clone();
        out.obs_cov = symmetrise(&obs_cov);
        out.structure = out.structure.with_obs_cov(&out.obs_cov);
        Ok(out)
    }

    /// The transition matrix `T`.
    #[doc(alias = "T")]
    pub fn transition(&self) -> &SMatrix<T, S, S> {
        &self.transition
    }

    /// The process noise covariance `Q`.
    #[doc(alias = "Q")]
    pub fn process_cov(&self) -> &SMatrix<T, S, S> {
        &self.process_cov
    }

    /// The observation matrix `C`.
    #[doc(alias = "C")]
    pub fn observation(&self) -> &SMatrix<T, M, S> {
        &self.observation
    }

    /// The measurement noise covariance `R` (the paper's `H`).
    #[doc(alias = "R")]
    #[doc(alias = "H")]
    pub fn obs_cov(&self) -> &SMatrix<T, M, M> {
        &self.obs_cov
    }

    /// Whether `C` was detected to select state components (the paper's `C = [I 0]`),
    /// which the filter's update exploits.
    pub fn observation_is_selection(&self) -> bool {
        self.structure.selection.is_some()
    }

    /// Whether `T` was detected to be `[[I, a I], [0, b I]]` (the paper's uniform and
    /// viscous motion), which the filter's predict exploits.
    pub fn transition_is_kinematic(&self) -> bool {
        self.structure.kinematic.is_some()
    }

    /// The same model without its detected structure, so that the filter takes the general
    /// dense path (for benchmarks and tests of the fast paths).
    #[must_use]
    pub fn without_structure(mut self) -> Self {
        self.structure = Structure::new(None, None, &self.obs_cov, &self.process_cov);
        self
    }

    /// Whether the filter's default (Joseph) update may split into `M` independent
    /// two-state updates, one per axis: `C = [I 0]` (`S = 2 M`) and `R` diagonal (its
    /// off-diagonal entries exactly zero). It does so at a step whose prior covariance has
    /// no cross-axis entry (all exactly zero: the paper's model from a diagonal-block
    /// prior keeps them so), with the same numbers bit for bit (issue 14;
    /// `tests/hot_axes.rs`). The prediction splits likewise (every covariance form) when
    /// `T` is kinematic and `Q` has no cross-axis entry: [`Self::process_separable`].
    pub fn axes_separable(&self) -> bool {
        self.structure.axes_split
    }

    /// Whether the prediction may split into `S / 2` independent two-state predictions
    /// (position `x` and velocity `S / 2 + x` of each axis): `T = [[I, a I], [0, b I]]`
    /// and `Q`'s cross-axis entries exactly zero (the paper's `Q`, each block a multiple
    /// of `I`). It does so from a state without cross-axis covariance, bit for bit the
    /// joint kinematic prediction (issue 14; `tests/hot_axes.rs`).
    pub fn process_separable(&self) -> bool {
        self.structure.process_split
    }

    /// The same model with the per-axis update and prediction switched off, so that the filter takes the
    /// joint structured path it takes for a coupled prior (for benchmarks and tests of
    /// the per-axis path; the results are the same bit for bit).
    #[must_use]
    pub fn without_axis_split(mut self) -> Self {
        self.structure.axes_split = false;
        self.structure.process_split = false;
        self
    }

    /// `T X` for a square `X`, using the kinematic structure when present.
    #[inline]
    pub(crate) fn transition_times(&self, x: &SMatrix<T, S, S>) -> SMatrix<T, S, S> {
        match self.structure.kinematic {
            Some((a, b)) => {
                let d = S / 2;
                let mut out = *x;
                for j in 0..S {
                    for i in 0..d {
                        out[(i, j)] = x[(i, j)] + a * x[(d + i, j)];
                        out[(d + i, j)] = b * x[(d + i, j)];
                    }
                }
                out
            }
            None => self.transition * x,
        }
    }

    /// `X T` for a square `X`, using the kinematic structure when present: columns of
    /// positions are kept, a velocity column `j` becomes `a X[:, j - d] + b X[:, j]`.
    #[inline]
    pub(crate) fn times_transition(&self, x: &SMatrix<T, S, S>) -> SMatrix<T, S, S> {
        match self.structure.kinematic {
            Some((a, b)) => {
                let d = S / 2;
                let mut out = *x;
                for j in 0..d {
                    for i in 0..S {
                        out[(i, d + j)] = a * x[(i, j)] + b * x[(i, d + j)];
                    }
                }
                out
            }
            None => x * self.transition,
        }
    }

    /// Checks that a prior belief has no non-finite value and a covariance.
    pub(crate) fn check_prior(&self, prior: &Gaussian<T, S>) -> Result<()> {
        check_finite(&prior.mean, "prior mean")?;
        check_covariance(&prior.cov, "prior covariance")
    }

    /// Overwrites `R` with an already validated, symmetric covariance (the fused filter's
    /// scratch model for another sensor's fix: `crate::SensorFix` checked it when built).
    #[inline]
    pub(crate) fn set_obs_cov_unchecked(&mut self, obs_cov: &SMatrix<T, M, M>) {
        self.obs_cov = *obs_cov;
        self.structure = self.structure.with_obs_cov(obs_cov);
    }
}

fn detect_selection<T: Real, const S: usize, const M: usize>(
    c: &SMatrix<T, M, S>,
) -> Option<[usize; M]> {
    let mut sel = [0usize; M];
    for i in 0..M {
        let mut found = None;
        for j in 0..S {
            let v = c[(i, j)];
            if v == T::one() && found.is_none() {
                found = Some(j);
            } else if v != T::zero() {
                return None;
            }
        }
        sel[i] = found?;
        if sel[..i].contains(&sel[i]) {
            return None;
        }
    }
    Some(sel)
}

fn detect_kinematic<T: Real, const S: usize>(t: &SMatrix<T, S, S>) -> Option<(T, T)> {
    if S == 0 || !S.is_multiple_of(2) {
        return None;
    }
    let d = S / 2;
    let a = t[(0, d)];
    let b = t[(d, d)];
    for i in 0..S {
        for j in 0..S {
            let expected = if i == j && i < d {
                T::one()
            } else if i < d && j == i + d {
                a
            } else if i >= d && j == i {
                b
            } else {
                T::zero()
            };
            if t[(i, j)] != expected {
                return None;
            }
        }
    }
    Some((a, b))
}

/// A model whose fixes arrive at irregular intervals (radar jitter, dropped packets).
///
/// It keeps the continuous model and the discretisation over the nominal interval; any
/// other interval is discretised on demand (closed form for the position-velocity family,
/// Van Loan otherwise).
///
/// ```
/// use track_core::{ContinuousModel, IrregularModel};
/// use nalgebra::{Matrix2, Matrix2x4};
/// let target = ContinuousModel::<f64, 4>::viscous(0.1, 0.5).unwrap();
/// let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
/// let model = IrregularModel::new(target, 1.0, c, Matrix2::identity() * 16.0).unwrap();
/// let nominal = model.model_for(1.0).unwrap(); // borrowed from the cache
/// let late = model.model_for(1.3).unwrap();    // computed for this interval
/// assert!(late.transition()[(0, 2)] > nominal.transition()[(0, 2)]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct IrregularModel<T: Real, const S: usize, const M: usize> {
    continuous: ContinuousModel<T, S>,
    nominal_dt: T,
    nominal: LinearGaussian<T, S, M>,
}

impl<T: Real, const S: usize, const M: usize> IrregularModel<T, S, M> {
    /// A continuous model observed through `C` with noise `R`, with its discretisation
    /// over the nominal interval `nominal_dt` cached.
    ///
    /// # Errors
    ///
    /// As [`LinearGaussian::from_continuous`].
    pub fn new(
        continuous: ContinuousModel<T, S>,
        nominal_dt: T,
        observation: SMatrix<T, M, S>,
        obs_cov: SMatrix<T, M, M>,
    ) -> Result<Self> {
        let nominal =
            LinearGaussian::from_continuous(&continuous, nominal_dt, observation, obs_cov)?;
        Ok(Self {
            continuous,
            nominal_dt,
            nominal,
        })
    }

    /// The continuous model.
    pub fn continuous(&self) -> &ContinuousModel<T, S> {
        &self.continuous
    }

    /// The nominal interval (seconds).
    pub fn nominal_dt(&self) -> T {
        self.nominal_dt
    }

    /// The discrete model over the nominal interval.
    pub fn nominal(&self) -> &LinearGaussian<T, S, M> {
        &self.nominal
    }

    /// The discrete model over `dt` seconds: borrowed when `dt` is the nominal interval,
    /// computed otherwise.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `dt <= 0` or non-finite.
    pub fn model_for(&self, dt: T) -> Result<Cow<'_, LinearGaussian<T, S, M>>> {
        if dt == self.nominal_dt {
            return Ok(Cow::Borrowed(&self.nominal));
        }
        if !dt.is_finite() || dt <= T::zero() {
            return Err(Error::InvalidParameter {
                name: "interval dt",
                value: to_f64(dt),
                reason: "must be finite and > 0 seconds",
            });
        }
        if let Some((g, q)) = self.continuous.kinematic_parameters() {
            // The closed form, bit for bit `with_dynamics(discretise(dt))` without its
            // re-validation (`LinearGaussian::set_viscous_dynamics`).
            let mut m = self.nominal.clone();
            m.set_kinematic_terms(&KinematicTerms::new(g, dt), q, dt, T::one())?;
            return Ok(Cow::Owned(m));
        }
        let d = self.continuous.discretise(dt)?;
        Ok(Cow::Owned(self.nominal.with_dynamics(&d)?))
    }

    /// The per-step discrete models for fixes at times `times` (seconds, increasing), the
    /// prior being at time `t0`: step `k` spans `times[k-1] - times[k-2]` (`t0` before the
    /// first).
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for no times; [`Error::InvalidParameter`] when the times do
    /// not increase strictly; [`Error::NonFinite`] for a non-finite time.
    pub fn models_for_times(&self, t0: T, times: &[T]) -> Result<Vec<LinearGaussian<T, S, M>>> {
        if times.is_empty() {
            return Err(Error::EmptySequence { what: "fix times" });
        }
        let mut out = Vec::with_capacity(times.len());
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
            out.push(self.model_for(dt)?.into_owned());
            prev = t;
        }
        Ok(out)
    }

    /// The per-step models for fixes at `times` (the prior at `t0`) with one
    /// discretisation per distinct interval: a [`StepModels`](crate::StepModels) source
    /// equal step for step to [`IrregularModel::models_for_times`]'s, at `d` model
    /// constructions for `d` distinct intervals instead of one per fix. See
    /// [`crate::IntervalModels`] (and [`crate::IntervalModels::refresh`] to reuse it for new
    /// parameters).
    ///
    /// # Errors
    ///
    /// As [`IrregularModel::models_for_times`].
    pub fn interval_models(&self, t0: T, times: &[T]) -> Result<crate::IntervalModels<T, S, M>> {
        crate::IntervalModels::new(crate::IntervalIndex::new(t0, times)?, self)
    }

    /// The effects of commands held over each interval for fixes at `times` (the prior at
    /// `t0`): `commands[k-1] = u_k` is held from the fix before (or `t0`) to fix `k`, and
    /// moves the state by `b_k = Φ(D_k) B_u u_k`, `Φ(D) = ∫_0^D exp(A s) ds`
    /// ([`ContinuousModel::input_integral`]): the exact discretisation of
    /// `dx/dt = A x + B_u u(t) + B(t)` over each interval `D_k` (paper eq. 8). Hand the
    /// result with [`ControlInputs::over`] to the batch functions together with
    /// [`IrregularModel::models_for_times`]'s models.
    ///
    /// # Errors
    ///
    /// As [`IrregularModel::models_for_times`]; [`Error::DimensionMismatch`] for a number
    /// of commands that is not the number of times; as [`ControlInputs::new`] for a
    /// non-finite `B_u` or command (with the step).
    pub fn inputs_for_times<const U: usize>(
        &self,
        t0: T,
        times: &[T],
        input: &SMatrix<T, S, U>,
        commands: &[SVector<T, U>],
    ) -> Result<ControlInputs<T, S>> {
        if times.is_empty() {
            return Err(Error::EmptySequence { what: "fix times" });
        }
        if commands.len() != times.len() {
            return Err(Error::DimensionMismatch {
                what: "control input commands (one per fix time)",
                expected: times.len(),
                found: commands.len(),
            });
        }
        // Validates B_u and the commands (typed errors with the step) before any work.
        ControlInputs::new(input, commands)?;
        let mut effects = Vec::with_capacity(times.len());
        let mut prev = t0;
        for (k, (&t, u)) in times.iter().zip(commands).enumerate() {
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
            effects.push(self.continuous.input_integral(dt)? * (input * u));
            prev = t;
        }
        ControlInputs::from_effects(effects)
    }
}

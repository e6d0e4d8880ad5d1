//! Continuous-time target motion (paper eq. 1-2) and its exact discretisation (eq. 3-5).

use nalgebra::{DMatrix, SMatrix};

use crate::linalg::{
    Real, c, check_covariance, check_finite, check_finite_scalar, symmetrise, to_f64,
};
use crate::{Error, Result};

/// The continuous-time linear model `dx/dt = A x + B(t)` of paper eq. 1-2, with `B` white
/// Gaussian noise of spectral density `Σ_B`.
///
/// # Math
///
/// ```text
/// dx/dt = A x + B(t),   E[B(t) B(s)^T] = Σ_B δ(t - s)
/// uniform motion:  A = [[0, I], [0, 0]]          (paper eq. 2)
/// viscous motion:  A = [[0, I], [0, -g I]]       (paper section II.B)
/// white acceleration: Σ_B = diag(0, .., 0, q, .., q)
/// ```
///
/// The state is positions then velocities, `S / 2` of each (metres, m/s); `g` is in 1/s
/// and `q` in m²/s³.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousModel<T: Real, const S: usize> {
    drift: SMatrix<T, S, S>,
    diffusion: SMatrix<T, S, S>,
    kinematic: Option<Kinematic<T>>,
}

/// The parameters of the position-velocity family, kept for the closed form.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Kinematic<T> {
    viscosity: T,
    accel_psd: T,
}

/// The exact discretisation of a continuous model over one interval `D` (paper eq. 3-5).
///
/// ```text
/// x_k = T x_{k-1} + φ_k,   φ_k ~ N(0, Q)
/// T = exp(A D),   Q = ∫_0^D exp(A s) Σ_B exp(A s)^T ds
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discretisation<T: Real, const S: usize> {
    /// `T = exp(A D)`.
    #[doc(alias = "T")]
    pub transition: SMatrix<T, S, S>,
    /// `Q`, the covariance of the noise accumulated over the interval.
    #[doc(alias = "Q")]
    pub process_cov: SMatrix<T, S, S>,
}

impl<T: Real, const S: usize> ContinuousModel<T, S> {
    /// Any continuous model: a drift matrix `A` and a noise spectral density `Σ_B`.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite entry; [`Error::NotSymmetric`] or
    /// [`Error::NotPositiveSemiDefinite`] for a `Σ_B` that is not a covariance.
    #[doc(alias = "A")]
    pub fn new(drift: SMatrix<T, S, S>, diffusion: SMatrix<T, S, S>) -> Result<Self> {
        check_finite(&drift, "drift A")?;
        check_covariance(&diffusion, "diffusion Sigma_B")?;
        Ok(Self {
            drift,
            diffusion: symmetrise(&diffusion),
            kinematic: None,
        })
    }

    /// Uniform motion with white acceleration noise: `A = [[0, I], [0, 0]]`,
    /// `Σ_B = diag(0, q I)` (paper eq. 2). `q` is the acceleration spectral density
    /// (m²/s³).
    ///
    /// # Errors
    ///
    /// As [`ContinuousModel::viscous`].
    pub fn uniform_motion(accel_psd: T) -> Result<Self> {
        Self::viscous(T::zero(), accel_psd)
    }

    /// Viscous motion: `A = [[0, I], [0, -g I]]`, `Σ_B = diag(0, q I)` (paper section
    /// II.B): the velocity relaxes to zero at rate `g` (1/s) and is driven by white
    /// acceleration of density `q` (m²/s³). `S` must be even: `S / 2` positions and as
    /// many velocities.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `g < 0`, `q < 0`, a non-finite value, or an odd `S`.
    pub fn viscous(viscosity: T, accel_psd: T) -> Result<Self> {
        if S == 0 || !S.is_multiple_of(2) {
            return Err(Error::InvalidParameter {
                name: "state size",
                value: S as f64,
                reason: "a position-velocity model needs an even, positive state size",
            });
        }
        if !viscosity.is_finite() || viscosity < T::zero() {
            return Err(Error::InvalidParameter {
                name: "viscosity",
                value: to_f64(viscosity),
                reason: "must be finite and >= 0 (1/s)",
            });
        }
        if !accel_psd.is_finite() || accel_psd < T::zero() {
            return Err(Error::InvalidParameter {
                name: "accel_psd",
                value: to_f64(accel_psd),
                reason: "must be finite and >= 0 (m^2/s^3)",
            });
        }
        let d = S / 2;
        let mut drift = SMatrix::zeros();
        let mut diffusion = SMatrix::zeros();
        for i in 0..d {
            drift[(i, d + i)] = T::one();
            drift[(d + i, d + i)] = -viscosity;
            diffusion[(d + i, d + i)] = accel_psd;
        }
        Ok(Self {
            drift,
            diffusion,
            kinematic: Some(Kinematic {
                viscosity,
                accel_psd,
            }),
        })
    }

    /// The drift matrix `A`.
    #[doc(alias = "A")]
    pub fn drift(&self) -> &SMatrix<T, S, S> {
        &self.drift
    }

    /// The noise spectral density `Σ_B`.
    #[doc(alias = "Sigma_B")]
    pub fn diffusion(&self) -> &SMatrix<T, S, S> {
        &self.diffusion
    }

    /// The same model with its noise density scaled by `factor` (`Σ_B -> factor Σ_B`).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a negative or non-finite factor.
    pub fn scaled_noise(&self, factor: T) -> Result<Self> {
        if !factor.is_finite() || factor < T::zero() {
            return Err(Error::InvalidParameter {
                name: "noise factor",
                value: to_f64(factor),
                reason: "must be finite and >= 0",
            });
        }
        Ok(Self {
            drift: self.drift,
            diffusion: self.diffusion * factor,
            kinematic: self.kinematic.map(|k| Kinematic {
                viscosity: k.viscosity,
                accel_psd: k.accel_psd * factor,
            }),
        })
    }

    /// The viscosity `g` and acceleration density `q`, when the model is of the
    /// position-velocity family built by [`ContinuousModel::viscous`].
    pub fn kinematic_parameters(&self) -> Option<(T, T)> {
        self.kinematic.map(|k| (k.viscosity, k.accel_psd))
    }

    /// The exact discretisation over an interval `dt` seconds (paper eq. 3-5).
    ///
    /// The position-velocity family uses its closed form (a few nanoseconds, so any
    /// irregular interval is cheap); any other model uses Van Loan's block exponential
    /// ([`van_loan`]).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `dt <= 0` or non-finite.
    pub fn discretise(&self, dt: T) -> Result<Discretisation<T, S>> {
        check_interval(dt)?;
        match self.kinematic {
            Some(k) => Ok(kinematic_closed_form(k.viscosity, k.accel_psd, dt)),
            None => van_loan(&self.drift, &self.diffusion, dt),
        }
    }

    /// The discretisation by Van Loan's block exponential even where a closed form exists
    /// (for tests and for users who want one code path).
    ///
    /// # Errors
    ///
    /// As [`ContinuousModel::discretise`].
    pub fn discretise_van_loan(&self, dt: T) -> Result<Discretisation<T, S>> {
        van_loan(&self.drift, &self.diffusion, dt)
    }

    /// The input matrix of a command held constant over the interval (zero-order hold):
    /// `F = ∫_0^D exp(A s) ds B_u`, so that `x_k = T x_{k-1} + F u_{k-1} + φ_k` (paper
    /// eq. 8). Computed with the augmented exponential
    /// `exp([[A, B_u], [0, 0]] D) = [[T, F], [0, I]]` (Van Loan 1978, Theorem 1).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for a bad `dt`; [`Error::NonFinite`] for a bad `B_u`.
    pub fn discretise_input<const U: usize>(
        &self,
        input: &SMatrix<T, S, U>,
        dt: T,
    ) -> Result<SMatrix<T, S, U>> {
        check_interval(dt)?;
        check_finite(input, "input matrix")?;
        let n = S + U;
        let mut m = DMatrix::<T>::zeros(n, n);
        for i in 0..S {
            for j in 0..S {
                m[(i, j)] = self.drift[(i, j)] * dt;
            }
            for j in 0..U {
                m[(i, S + j)] = input[(i, j)] * dt;
            }
        }
        let e = m.exp();
        let mut f = SMatrix::<T, S, U>::zeros();
        for i in 0..S {
            for j in 0..U {
                f[(i, j)] = e[(i, S + j)];
            }
        }
        check_finite(&f, "discretised input matrix")?;
        Ok(f)
    }
}

impl<T: Real, const S: usize> ContinuousModel<T, S> {
    /// The integral `Φ = ∫_0^D exp(A s) ds` of the transition over an interval `dt`: a
    /// command `u` held constant over the interval through the input matrix `B_u` moves
    /// the state by `Φ B_u u` (zero-order hold, paper eq. 8; `Φ B_u` is
    /// [`ContinuousModel::discretise_input`]'s `F`).
    ///
    /// # Math
    ///
    /// The position-velocity family in closed form, per axis, with `x = g D` and
    /// `a = (1 - e^{-x}) / g` (`a = D` at `g = 0`):
    ///
    /// ```text
    /// Φ = [[D, (D - a) / g], [0, a]],     (D - a) / g = D² (x - 1 + e^{-x}) / x²   (D² / 2 at g = 0)
    /// ```
    ///
    /// the bracket by its power series `Σ_{n≥2} (-1)^n x^{n-2} / n!` below `x = 0.5`
    /// (where the difference cancels); any other model by the augmented exponential
    /// `exp([[A, I], [0, 0]] D) = [[T, Φ], [0, I]]` (Van Loan 1978, Theorem 1).
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for `dt <= 0` or non-finite.
    pub fn input_integral(&self, dt: T) -> Result<SMatrix<T, S, S>> {
        check_interval(dt)?;
        let Some(k) = self.kinematic else {
            return self.discretise_input(&SMatrix::<T, S, S>::identity(), dt);
        };
        let (g, x) = (k.viscosity, k.viscosity * dt);
        let (a, pv) = if x < c(0.5) {
            (
                dt * series(x, 1, sign),
                dt * dt * series(x, 2, |n| -sign(n)),
            )
        } else {
            let a = (T::one() - (-x).exp()) / g;
            (a, (dt - a) / g)
        };
        let d = S / 2;
        let mut phi = SMatrix::<T, S, S>::zeros();
        for i in 0..d {
            phi[(i, i)] = dt;
            phi[(i, d + i)] = pv;
            phi[(d + i, d + i)] = a;
        }
        Ok(phi)
    }
}

fn check_interval<T: Real>(dt: T) -> Result<()> {
    check_finite_scalar(dt, "interval dt")?;
    if dt <= T::zero() {
        return Err(Error::InvalidParameter {
            name: "interval dt",
            value: to_f64(dt),
            reason: "must be > 0 seconds",
        });
    }
    Ok(())
}

/// Van Loan's (1978) block-exponential discretisation of `dx/dt = A x + B(t)` over `dt`.
///
/// # Math
///
/// ```text
/// M = [[-A, Σ_B], [0, A^T]] dt,      exp(M) = [[F11, F12], [0, F22]]
/// T = F22^T,                         Q = F22^T F12
/// ```
///
/// (`Q = T F12`; the product `F12 F22^T`, which some published code uses, is wrong for a
/// non-normal `A`: the tests check a rotation example that catches it.) `Q` is
/// symmetrised, which the algebra promises.
///
/// # Errors
///
/// [`Error::InvalidParameter`] for a bad `dt`, [`Error::NonFinite`] if the exponential
/// overflows.
///
/// # References
///
/// C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE Trans.
/// Automatic Control 23(3), 1978.
pub fn van_loan<T: Real, const S: usize>(
    drift: &SMatrix<T, S, S>,
    diffusion: &SMatrix<T, S, S>,
    dt: T,
) -> Result<Discretisation<T, S>> {
    check_interval(dt)?;
    let n = 2 * S;
    let mut m = DMatrix::<T>::zeros(n, n);
    for i in 0..S {
        for j in 0..S {
            m[(i, j)] = -drift[(i, j)] * dt;
            m[(i, S + j)] = diffusion[(i, j)] * dt;
            m[(S + i, S + j)] = drift[(j, i)] * dt;
        }
    }
    let e = m.exp();
    let mut f12 = SMatrix::<T, S, S>::zeros();
    let mut f22 = SMatrix::<T, S, S>::zeros();
    for i in 0..S {
        for j in 0..S {
            f12[(i, j)] = e[(i, S + j)];
            f22[(i, j)] = e[(S + i, S + j)];
        }
    }
    let transition = f22.transpose();
    let process_cov = symmetrise(&(transition * f12));
    check_finite(&transition, "transition exp(A dt)")?;
    check_finite(&process_cov, "process covariance Q")?;
    Ok(Discretisation {
        transition,
        process_cov,
    })
}

/// Closed-form discretisation of the viscous position-velocity model, per axis.
///
/// # Math
///
/// With `x = g D`, per axis (position p, velocity v):
///
/// ```text
/// T = [[1, a], [0, b]],   b = e^{-x},   a = (1 - e^{-x}) / g            (a = D at g = 0)
/// Q_vv = q (1 - e^{-2x}) / (2 g)                                           (q D)
/// Q_pv = q / g² [(1 - e^{-x}) - (1 - e^{-2x}) / 2]                         (q D² / 2)
/// Q_pp = q / g³ [x - 2 (1 - e^{-x}) + (1 - e^{-2x}) / 2]                   (q D³ / 3)
/// ```
///
/// The brackets cancel for small `x`; their power series
/// `Σ_{n≥2} (-1)^n (2^{n-1} - 1) x^n / n!` and `Σ_{n≥3} (-1)^{n+1} (2^{n-1} - 2) x^n / n!`
/// are used below `x = 0.5`.
fn kinematic_closed_form<T: Real, const S: usize>(g: T, q: T, dt: T) -> Discretisation<T, S> {
    let x = g * dt;
    let (a, b, qpp, qpv, qvv);
    if x < c(0.5) {
        // (1 - e^{-x}) / x, (1 - e^{-2x}) / (2x) and the two brackets over x² and x³.
        let e1 = series(x, 1, sign);
        let e2 = series(x, 1, |n| sign(n) * pow2(n - 1));
        let bpv = series(x, 2, |n| sign(n) * (1.0 - pow2(n - 1)));
        let bpp = series(x, 3, |n| sign(n) * (pow2(n - 1) - 2.0));
        b = (-x).exp();
        a = dt * e1;
        qvv = q * dt * e2;
        qpv = q * dt * dt * bpv;
        qpp = q * dt * dt * dt * bpp;
    } else {
        let e1m = T::one() - (-x).exp();
        let e2m = T::one() - (-x - x).exp();
        b = (-x).exp();
        a = e1m / g;
        qvv = q * e2m / (g + g);
        qpv = q / (g * g) * (e1m - e2m * c(0.5));
        qpp = q / (g * g * g) * (x - e1m * c(2.0) + e2m * c(0.5));
    }
    let d = S / 2;
    let mut transition = SMatrix::<T, S, S>::zeros();
    let mut process_cov = SMatrix::<T, S, S>::zeros();
    for i in 0..d {
        transition[(i, i)] = T::one();
        transition[(i, d + i)] = a;
        transition[(d + i, d + i)] = b;
        process_cov[(i, i)] = qpp;
        process_cov[(i, d + i)] = qpv;
        process_cov[(d + i, i)] = qpv;
        process_cov[(d + i, d + i)] = qvv;
    }
    Discretisation {
        transition,
        process_cov,
    }
}

/// `Σ_{n ≥ n0} coef(n) x^(n - n0) / n!`, summed until the terms fall below rounding
/// (for `0 <= x < 0.5` that is at most about 20 terms).
fn series<T: Real>(x: T, n0: usize, coef: impl Fn(usize) -> f64) -> T {
    let mut factorial = 1.0f64;
    for k in 2..=n0 {
        factorial *= k as f64;
    }
    let mut term: T = c(1.0 / factorial); // x^(n - n0) / n!
    let mut sum = T::zero();
    for n in n0..n0 + 40 {
        let t = term * c(coef(n));
        sum += t;
        if term < T::default_epsilon() * c(1e-3) {
            break;
        }
        term = term * x / c::<T>((n + 1) as f64);
    }
    sum
}

fn sign(n: usize) -> f64 {
    if n % 2 == 1 { 1.0 } else { -1.0 }
}

fn pow2(k: usize) -> f64 {
    (0..k).fold(1.0, |p, _| p * 2.0)
}

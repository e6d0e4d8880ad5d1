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
        Self::check_viscous(viscosity, accel_psd)?;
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

    /// The checks of [`ContinuousModel::viscous`].
    pub(crate) fn check_viscous(viscosity: T, accel_psd: T) -> Result<()> {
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
        Ok(())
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
    let [a, b, qpp, qpv, qvv] = KinematicTerms::new(g, dt).assemble(q, dt);
    kinematic_matrices(a, b, qpp, qpv, qvv)
}

/// The `q`-free part of the closed form over one interval `D` at viscosity `g`: every
/// exponential and power series of `x = g D` (all the transcendental work of
/// [`kinematic_closed_form`]), from which the discretisation at any intensity `q` follows
/// in a few products ([`KinematicTerms::assemble`]), bit for bit the closed form's.
///
/// A maximum-likelihood fit evaluates the log-likelihood at many `(g, q, σ)` that share
/// `g` (the central differences in `q` and `σ`, the observed information), so
/// [`crate::IntervalModels`] keeps the terms of its intervals at the last few `g`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum KinematicTerms<T> {
    /// `x < 0.5`: `a = D e1`, `b = e^{-x}`, and the series `e2`, `bpv`, `bpp` of
    /// [`kinematic_closed_form`].
    Series { a: T, b: T, e2: T, bpv: T, bpp: T },
    /// `x >= 0.5`: `a = (1 - e^{-x}) / g`, `b = e^{-x}`, `e2m = 1 - e^{-2x}`, the two
    /// brackets of `Q_pv` and `Q_pp`, and `2g`, `g²`, `g³`.
    Direct {
        a: T,
        b: T,
        e2m: T,
        bpv: T,
        bpp: T,
        two_g: T,
        g2: T,
        g3: T,
    },
}

impl<T: Real> KinematicTerms<T> {
    /// The terms at viscosity `g >= 0` over `dt > 0` (both finite; not checked here).
    pub(crate) fn new(g: T, dt: T) -> Self {
        let x = g * dt;
        if x < c(0.5) {
            // (1 - e^{-x}) / x, (1 - e^{-2x}) / (2x) and the two brackets over x² and x³.
            let [e1, e2, bpv, bpp] = small_x_series(x);
            Self::Series {
                a: dt * e1,
                b: (-x).exp(),
                e2,
                bpv,
                bpp,
            }
        } else {
            let e1m = T::one() - (-x).exp();
            let e2m = T::one() - (-x - x).exp();
            Self::Direct {
                a: e1m / g,
                b: (-x).exp(),
                e2m,
                bpv: e1m - e2m * c(0.5),
                bpp: x - e1m * c(2.0) + e2m * c(0.5),
                two_g: g + g,
                g2: g * g,
                g3: g * g * g,
            }
        }
    }

    /// The terms at viscosity `g` of every interval of `dts` into `out` (cleared first):
    /// [`KinematicTerms::new`] of each, bit for bit, four intervals at a time where their
    /// `x = g D` are all below `0.5` (their series then run side by side).
    pub(crate) fn fill(g: T, dts: &[T], out: &mut Vec<Self>) {
        out.clear();
        out.reserve(dts.len());
        let mut chunks = dts.chunks_exact(4);
        for chunk in &mut chunks {
            let x = [g * chunk[0], g * chunk[1], g * chunk[2], g * chunk[3]];
            if x.iter().all(|&x| x < c(0.5)) {
                let series = small_x_series_lanes(x);
                for ((&dt, &x), [e1, e2, bpv, bpp]) in chunk.iter().zip(&x).zip(series) {
                    out.push(Self::Series {
                        a: dt * e1,
                        b: (-x).exp(),
                        e2,
                        bpv,
                        bpp,
                    });
                }
            } else {
                out.extend(chunk.iter().map(|&dt| Self::new(g, dt)));
            }
        }
        out.extend(chunks.remainder().iter().map(|&dt| Self::new(g, dt)));
    }

    /// `(a, b, Q_pp, Q_pv, Q_vv)` at intensity `q` over the interval `dt` the terms were
    /// made for: the same operations, in the same order, as [`kinematic_closed_form`].
    #[inline]
    pub(crate) fn assemble(&self, q: T, dt: T) -> [T; 5] {
        match *self {
            Self::Series { a, b, e2, bpv, bpp } => {
                // q * dt * e2, q * dt * dt * bpv, q * dt * dt * dt * bpp (left to right).
                let qd = q * dt;
                let qd2 = qd * dt;
                [a, b, qd2 * dt * bpp, qd2 * bpv, qd * e2]
            }
            Self::Direct {
                a,
                b,
                e2m,
                bpv,
                bpp,
                two_g,
                g2,
                g3,
            } => [a, b, q / g3 * bpp, q / g2 * bpv, q * e2m / two_g],
        }
    }

    /// The `S x S` discretisation at intensity `q` over `dt`, its `Q` times `scale`
    /// entrywise (`scale = 1` leaves it exact).
    #[inline]
    pub(crate) fn discretisation<const S: usize>(
        &self,
        q: T,
        dt: T,
        scale: T,
    ) -> Discretisation<T, S> {
        let [a, b, qpp, qpv, qvv] = self.assemble(q, dt);
        kinematic_matrices(a, b, scale * qpp, scale * qpv, scale * qvv)
    }
}

/// The closed form's matrices, per axis `[[1, a], [0, b]]` and `[[Q_pp, Q_pv], [Q_pv, Q_vv]]`.
#[inline]
fn kinematic_matrices<T: Real, const S: usize>(
    a: T,
    b: T,
    qpp: T,
    qpv: T,
    qvv: T,
) -> Discretisation<T, S> {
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

/// `[e1, e2, bpv, bpp]` of [`kinematic_closed_form`] at `0 <= x < 0.5`: the power series
///
/// ```text
/// e1  = Σ_{n≥1} (-1)^{n+1} x^{n-1} / n!                    = (1 - e^{-x}) / x
/// e2  = Σ_{n≥1} (-1)^{n+1} 2^{n-1} x^{n-1} / n!            = (1 - e^{-2x}) / (2x)
/// bpv = Σ_{n≥2} (-1)^{n+1} (1 - 2^{n-1}) x^{n-2} / n!
/// bpp = Σ_{n≥3} (-1)^{n+1} (2^{n-1} - 2) x^{n-3} / n!
/// ```
///
/// each summed term by term from the term `x^(n - n0) / n!` (`term <- term x / (n + 1)`)
/// until that term falls below `10^-3 ε`, at most 40 terms. The three recursions of the
/// terms (`n0 = 1` serves `e1` and `e2`, which share their terms and their stop) are
/// independent chains of a product and a division each: run side by side, one
/// division's latency overlaps the others'. Every sum sees
/// the same operations in the same order as a series summed alone, so the results are
/// those of summing each series by itself, bit for bit (`tests` in this module keep that
/// code as the oracle).
fn small_x_series<T: Real>(x: T) -> [T; 4] {
    let [out] = small_x_series_lanes([x]);
    out
}

/// [`small_x_series`] of `L` values side by side (each lane's chains see exactly the
/// operations of that value's alone, so each lane's results are its own bit for bit):
/// `3 L` independent chains keep the divider busy where one value's three cannot.
///
/// Branch-free within an iteration: every chain's term is advanced each time (a finished
/// chain's further terms are never added), and a finished series adds `+0`, which leaves
/// its sum's bits unchanged (the sums are positive: their first terms are 1, 1, 1/2 and
/// 1/3, and they converge to positive limits); only the loop's exit, once every chain is
/// done, is a branch.
#[inline(always)]
fn small_x_series_lanes<T: Real, const L: usize>(x: [T; L]) -> [[T; 4]; L] {
    let tiny = T::default_epsilon() * c(1e-3);
    // The terms x^k / (n0 + k)! of the three chains (n0 = 1, 2, 3; 1 / n0! = 1, 1/2, 1/6).
    let mut term: [[T; 3]; L] = [[c(1.0), c(1.0 / 2.0), c(1.0 / 6.0)]; L];
    let mut live = [[true; 3]; L];
    let mut out = [[T::zero(); 4]; L];
    for k in 0..40usize {
        // Chain j is at n = j + 1 + k; its coefficients are exact in f64 (at most 2^42).
        let (na, nb, nc) = (1 + k, 2 + k, 3 + k);
        let ca = sign(na);
        let ca2 = sign(na) * pow2_exact(na - 1);
        let cb = sign(nb) * (1.0 - pow2_exact(nb - 1));
        let cc = sign(nc) * (pow2_exact(nc - 1) - 2.0);
        let (da, db, dc): (T, T, T) = (c((na + 1) as f64), c((nb + 1) as f64), c((nc + 1) as f64));
        let mut any = false;
        for l in 0..L {
            let (t, on, o) = (&mut term[l], &mut live[l], &mut out[l]);
            let pick = |on: bool, v: T| if on { v } else { T::zero() };
            o[0] += pick(on[0], t[0] * c(ca));
            o[1] += pick(on[0], t[0] * c(ca2));
            o[2] += pick(on[1], t[1] * c(cb));
            o[3] += pick(on[2], t[2] * c(cc));
            // A series ends after its first term below `tiny` (the terms are finite:
            // `0 <= x < 0.5`, so `>=` is the negation of `<`).
            on[0] &= t[0] >= tiny;
            on[1] &= t[1] >= tiny;
            on[2] &= t[2] >= tiny;
            t[0] = t[0] * x[l] / da;
            t[1] = t[1] * x[l] / db;
            t[2] = t[2] * x[l] / dc;
            any |= on[0] | on[1] | on[2];
        }
        if !any {
            break;
        }
    }
    out
}

/// `2^k` for `k < 64`, exactly.
#[inline(always)]
fn pow2_exact(k: usize) -> f64 {
    (1u64 << k) as f64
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed form as it was before [`KinematicTerms`] (each series summed alone by
    /// [`series`], coefficients by a product of twos): the oracle of the bit-for-bit
    /// tests. `reassociate` is the negative control: `Q_vv = q (D e2)` and
    /// `Q_pv = q (D² bpv)` instead of `(q D) e2` and `(q D D) bpv`, equal in exact
    /// arithmetic.
    fn reference<T: Real>(g: T, q: T, dt: T, reassociate: bool) -> [T; 5] {
        fn pow2(k: usize) -> f64 {
            (0..k).fold(1.0, |p, _| p * 2.0)
        }
        let x = g * dt;
        let (a, b, qpp, qpv, qvv);
        if x < c(0.5) {
            let e1 = series(x, 1, sign);
            let e2 = series(x, 1, |n| sign(n) * pow2(n - 1));
            let bpv = series(x, 2, |n| sign(n) * (1.0 - pow2(n - 1)));
            let bpp = series(x, 3, |n| sign(n) * (pow2(n - 1) - 2.0));
            b = (-x).exp();
            a = dt * e1;
            if reassociate {
                qvv = q * (dt * e2);
                qpv = q * (dt * dt * bpv);
            } else {
                qvv = q * dt * e2;
                qpv = q * dt * dt * bpv;
            }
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
        [a, b, qpp, qpv, qvv]
    }

    /// Log-spaced values from `lo` to `hi`, `n` of them, and the values next to `x = 0.5`
    /// for the given `dt` (the switch between the series and the exponentials).
    fn grid() -> Vec<(f64, f64, f64)> {
        let logspace = |lo: f64, hi: f64, n: usize| -> Vec<f64> {
            (0..n)
                .map(|i| (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / (n - 1) as f64).exp())
                .collect()
        };
        let mut out = Vec::new();
        let mut gs = logspace(1e-9, 50.0, 97);
        gs.push(0.0);
        for &g in &gs {
            for &dt in &logspace(1e-4, 1e3, 41) {
                for &q in &[1.0, 0.5, 3.7e-3, 1e4] {
                    out.push((g, q, dt));
                }
            }
        }
        // Both sides of x = g D = 0.5 (a few ulps around the switch).
        for &dt in &[0.3, 1.0, 1.7, 4.0] {
            let mut g: f64 = 0.5 / dt;
            for _ in 0..4 {
                g = f64::from_bits(g.to_bits() - 1);
            }
            for _ in 0..8 {
                out.push((g, 0.5, dt));
                g = f64::from_bits(g.to_bits() + 1);
            }
        }
        out
    }

    #[test]
    fn terms_and_assembly_are_the_former_closed_form_bit_for_bit() {
        let grid = grid();
        assert!(grid.len() > 16_000);
        for &(g, q, dt) in &grid {
            let want = reference(g, q, dt, false);
            let got = KinematicTerms::new(g, dt).assemble(q, dt);
            for i in 0..5 {
                assert_eq!(
                    got[i].to_bits(),
                    want[i].to_bits(),
                    "g {g} q {q} dt {dt}: {i}"
                );
            }
            // The matrices of the S = 4 and S = 6 layouts.
            let [a, b, qpp, qpv, qvv] = want;
            let d4: Discretisation<f64, 4> = kinematic_closed_form(g, q, dt);
            let d6: Discretisation<f64, 6> = kinematic_closed_form(g, q, dt);
            for (t, p) in [
                (d4.transition.as_slice(), d4.process_cov.as_slice()),
                (d6.transition.as_slice(), d6.process_cov.as_slice()),
            ] {
                let s = if t.len() == 16 { 4 } else { 6 };
                let d = s / 2;
                for j in 0..s {
                    for i in 0..s {
                        let (te, pe) = match (i, j) {
                            (i, j) if i == j && i < d => (1.0, qpp),
                            (i, j) if i < d && j == i + d => (a, qpv),
                            (i, j) if i >= d && j == i - d => (0.0, qpv),
                            (i, j) if i >= d && i == j => (b, qvv),
                            _ => (0.0, 0.0),
                        };
                        assert_eq!(t[i + s * j].to_bits(), f64::to_bits(te), "T {i} {j}");
                        assert_eq!(p[i + s * j].to_bits(), f64::to_bits(pe), "Q {i} {j}");
                    }
                }
            }
            // The same in single precision (the series stop at f32's epsilon).
            let (g32, q32, dt32) = (g as f32, q as f32, dt as f32);
            let want = reference(g32, q32, dt32, false);
            let got = KinematicTerms::new(g32, dt32).assemble(q32, dt32);
            for i in 0..5 {
                assert_eq!(
                    got[i].to_bits(),
                    want[i].to_bits(),
                    "f32 g {g} dt {dt}: {i}"
                );
            }
        }
    }

    /// The negative controls of the test above: two rewrites equal in exact arithmetic
    /// (the brackets' products reassociated; `b = e^{-x}` as `1 - x e1`) differ from the
    /// oracle in the last bits on part of the same grid, so the bit-for-bit comparison
    /// can fail. (Products with `1 / (n + 1)` in place of the series' divisions, the
    /// obvious "faster" series, change no bit on this grid: a term's rounding sits far
    /// below the sum's last bit. The divisions are kept all the same, since that is not
    /// guaranteed.)
    #[test]
    fn control_rewrites_equal_in_exact_arithmetic_differ_in_the_bits() {
        let grid = grid();
        let differs = |f: &dyn Fn(f64, f64, f64) -> [f64; 5]| {
            grid.iter()
                .filter(|&&(g, q, dt)| {
                    let want = reference(g, q, dt, false);
                    let got = f(g, q, dt);
                    (0..5).any(|i| got[i].to_bits() != want[i].to_bits())
                })
                .count()
        };
        let reassociated = differs(&|g, q, dt| reference(g, q, dt, true));
        assert!(reassociated > grid.len() / 10, "{reassociated}");
        // `b = e^{-x}` as `1 - x e1` (the same number in exact arithmetic).
        let from_e1 = differs(&|g, q, dt| {
            let mut out = reference(g, q, dt, false);
            let x = g * dt;
            if x < 0.5 && g > 0.0 {
                out[1] = 1.0 - x * (out[0] / dt);
            }
            out
        });
        assert!(from_e1 > grid.len() / 100, "{from_e1}");
    }

    /// The four-lane fill is each interval's terms alone, bit for bit, whether a chunk's
    /// `x` are all below 0.5 (lanes) or not (one by one), with a remainder.
    #[test]
    fn fill_is_new_of_each_interval_bit_for_bit() {
        let dts: Vec<f64> = (0..203)
            .map(|k| 1.0 + 0.3 * ((k as f64) * 0.7).sin() + if k % 29 == 0 { 9.0 } else { 0.0 })
            .collect();
        let mut out = Vec::new();
        for g in [0.0, 1e-7, 0.02, 0.1, 0.2, 0.4, 3.0] {
            KinematicTerms::fill(g, &dts, &mut out);
            assert_eq!(out.len(), dts.len());
            let mut lanes = 0;
            for (k, (t, &dt)) in out.iter().zip(&dts).enumerate() {
                let want = KinematicTerms::new(g, dt);
                assert_eq!(*t, want, "g {g}, interval {k}");
                let (a, b) = (t.assemble(0.7, dt), want.assemble(0.7, dt));
                assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
                lanes += usize::from(matches!(t, KinematicTerms::Series { .. }));
            }
            if g == 0.1 {
                assert!(lanes > 150, "{lanes}");
            }
        }
    }
}

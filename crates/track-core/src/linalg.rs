//! Validation and factorisation helpers shared by the whole crate.
//!
//! Tolerances: symmetry and positive semi-definiteness are judged relative to the size of
//! the matrix's entries, at `sqrt(epsilon)` of the scalar type (about 1.5e-8 for `f64`,
//! 3.5e-4 for `f32`), which accepts rounding from any reasonable computation and rejects
//! real modelling errors.

use nalgebra::{Cholesky, DMatrix, RealField, SMatrix, SVector, SymmetricEigen};

use crate::{Error, Result};

/// The scalar types of this crate: `f32` and `f64` (any `nalgebra::RealField + Copy`).
pub trait Real: RealField + Copy {}
impl<T: RealField + Copy> Real for T {}

/// Converts an `f64` constant into the scalar type.
#[inline]
pub(crate) fn c<T: Real>(x: f64) -> T {
    nalgebra::convert(x)
}

/// Converts a scalar into `f64` for error messages and reports.
#[inline]
pub fn to_f64<T: Real>(x: T) -> f64 {
    nalgebra::try_convert::<T, f64>(x).unwrap_or(f64::NAN)
}

pub(crate) fn sqrt_eps<T: Real>() -> T {
    T::default_epsilon().sqrt()
}

/// Fails with [`Error::NonFinite`] at the first non-finite entry (column-major index).
#[inline]
pub(crate) fn check_finite<T: Real, const R: usize, const C: usize>(
    m: &SMatrix<T, R, C>,
    what: &'static str,
) -> Result<()> {
    // A scan without early exit first (so that the compiler may vectorise it; these are
    // hot per-step checks of small matrices, not measured on their own), the position
    // only on failure.
    if m.iter().fold(true, |ok, x| ok & x.is_finite()) {
        return Ok(());
    }
    match m.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index }),
        None => Ok(()),
    }
}

pub(crate) fn check_finite_scalar<T: Real>(x: T, what: &'static str) -> Result<()> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(Error::NonFinite { what, index: 0 })
    }
}

/// Checks finiteness and symmetry of a square matrix.
pub(crate) fn check_symmetric<T: Real, const S: usize>(
    m: &SMatrix<T, S, S>,
    what: &'static str,
) -> Result<()> {
    check_finite(m, what)?;
    let scale = m.amax().max(T::one());
    let tol = sqrt_eps::<T>() * scale;
    let mut worst = (T::zero(), 0, 0);
    for i in 0..S {
        for j in (i + 1)..S {
            let d = (m[(i, j)] - m[(j, i)]).abs();
            if d > worst.0 {
                worst = (d, i, j);
            }
        }
    }
    if worst.0 > tol {
        return Err(Error::NotSymmetric {
            matrix: what,
            row: worst.1,
            col: worst.2,
            asymmetry: to_f64(worst.0),
        });
    }
    Ok(())
}

/// Checks that `m` is a finite, symmetric, positive semi-definite matrix.
///
/// The smallest eigenvalue may be negative by at most `S sqrt(eps)` times the largest
/// absolute eigenvalue (rounding), never more.
pub fn check_covariance<T: Real, const S: usize>(
    m: &SMatrix<T, S, S>,
    what: &'static str,
) -> Result<()> {
    check_symmetric(m, what)?;
    // A positive definite matrix (the common case: a prior, a noise covariance) is settled
    // by a stack Cholesky factor, without allocating; only a singular or indefinite one
    // needs the eigen-decomposition.
    if SmallCholesky::new(&symmetrise(m)).is_some() {
        return Ok(());
    }
    let eig = SymmetricEigen::new(to_dynamic(&symmetrise(m)));
    let min = eig.eigenvalues.min();
    let max = eig.eigenvalues.amax();
    let tol = sqrt_eps::<T>() * c::<T>(S as f64) * max;
    if min < -tol {
        return Err(Error::NotPositiveSemiDefinite {
            matrix: what,
            min_eigenvalue: to_f64(min),
        });
    }
    Ok(())
}

/// Checks that `m` is a finite, symmetric, positive definite matrix and returns its
/// Cholesky factor.
pub(crate) fn check_positive_definite<T: Real, const S: usize>(
    m: &SMatrix<T, S, S>,
    what: &'static str,
) -> Result<Cholesky<T, nalgebra::Const<S>>> {
    check_symmetric(m, what)?;
    Cholesky::new(symmetrise(m)).ok_or(Error::NotPositiveDefinite {
        matrix: what,
        step: None,
    })
}

/// `(m + m^T) / 2`.
#[inline]
pub(crate) fn symmetrise<T: Real, const S: usize>(m: &SMatrix<T, S, S>) -> SMatrix<T, S, S> {
    let half: T = c(0.5);
    (m + m.transpose()) * half
}

/// A square root `L` with `L L^T = m` of a positive semi-definite matrix: the Cholesky
/// factor when `m` is positive definite, else `V sqrt(max(Λ, 0))` from its eigen
/// decomposition (so singular covariances, such as a noise that drives only the
/// velocities, are sampled exactly).
pub fn psd_sqrt<T: Real, const S: usize>(m: &SMatrix<T, S, S>) -> SMatrix<T, S, S> {
    let m = symmetrise(m);
    if let Some(ch) = Cholesky::new(m) {
        return ch.l();
    }
    let eig = SymmetricEigen::new(to_dynamic(&m));
    let mut l = SMatrix::<T, S, S>::zeros();
    for (j, lambda) in eig.eigenvalues.iter().enumerate() {
        let s = lambda.max(T::zero()).sqrt();
        for i in 0..S {
            l[(i, j)] = eig.eigenvectors[(i, j)] * s;
        }
    }
    l
}

/// A dynamically sized copy, for the decompositions nalgebra offers only on those.
fn to_dynamic<T: Real, const S: usize>(m: &SMatrix<T, S, S>) -> DMatrix<T> {
    DMatrix::from_fn(S, S, |i, j| m[(i, j)])
}

/// A Cholesky factor `S = L Lᵀ` of a small fixed-size matrix, written out so that hot
/// loops (the filter's update, the smoother's gain, a backward sampler's factors) inline
/// it.
///
/// nalgebra's `Cholesky` is the right tool everywhere else; in a 4x2 filter step its
/// generic, out-of-line triangular solves were a third of the time (perf), so the step
/// uses these few loops instead. Same algorithm (Cholesky-Banachiewicz), same results up
/// to rounding; nothing is allocated.
///
/// ```
/// use nalgebra::{Matrix2, Vector2};
/// use track_core::SmallCholesky;
/// let s = Matrix2::new(4.0, 2.0, 2.0, 3.0);
/// let ch = SmallCholesky::new(&s).unwrap();
/// let x = ch.solve(&Vector2::new(2.0, 1.0));
/// assert!((s * x - Vector2::new(2.0, 1.0)).amax() < 1e-15);
/// assert!((ch.l() * ch.l().transpose() - s).amax() < 1e-15);
/// assert!(SmallCholesky::new(&Matrix2::new(1.0, 2.0, 2.0, 1.0)).is_none());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct SmallCholesky<T: Real, const M: usize> {
    l: SMatrix<T, M, M>,
    /// `1 / L_ii`: the solves multiply instead of dividing.
    inv_diag: SVector<T, M>,
}

impl<T: Real, const M: usize> SmallCholesky<T, M> {
    /// The factor of a symmetric matrix (its lower triangle is read), or `None` when it
    /// is not numerically positive definite.
    #[inline(always)]
    pub fn new(s: &SMatrix<T, M, M>) -> Option<Self> {
        let mut l = SMatrix::<T, M, M>::zeros();
        let mut inv_diag = SVector::<T, M>::zeros();
        for j in 0..M {
            let mut d = s[(j, j)];
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            // Also rejects NaN.
            if d.partial_cmp(&T::zero()) != Some(std::cmp::Ordering::Greater) {
                return None;
            }
            let ljj = d.sqrt();
            l[(j, j)] = ljj;
            let inv = T::one() / ljj;
            inv_diag[j] = inv;
            for i in (j + 1)..M {
                let mut v = s[(i, j)];
                for k in 0..j {
                    v -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = v * inv;
            }
        }
        Some(Self { l, inv_diag })
    }

    /// Solves `L z = b` in place, column by column.
    #[inline(always)]
    pub fn solve_lower_in_place<const K: usize>(&self, b: &mut SMatrix<T, M, K>) {
        for c in 0..K {
            for i in 0..M {
                let mut v = b[(i, c)];
                for k in 0..i {
                    v -= self.l[(i, k)] * b[(k, c)];
                }
                b[(i, c)] = v * self.inv_diag[i];
            }
        }
    }

    /// Solves `Lᵀ z = b` in place, column by column.
    #[inline(always)]
    fn solve_upper_in_place<const K: usize>(&self, b: &mut SMatrix<T, M, K>) {
        for c in 0..K {
            for i in (0..M).rev() {
                let mut v = b[(i, c)];
                for k in (i + 1)..M {
                    v -= self.l[(k, i)] * b[(k, c)];
                }
                b[(i, c)] = v * self.inv_diag[i];
            }
        }
    }

    /// The lower-triangular factor `L` (its upper triangle is zero).
    #[inline(always)]
    pub fn l(&self) -> &SMatrix<T, M, M> {
        &self.l
    }

    /// `S⁻¹ B`.
    #[inline(always)]
    pub fn solve<const K: usize>(&self, b: &SMatrix<T, M, K>) -> SMatrix<T, M, K> {
        let mut x = *b;
        self.solve_lower_in_place(&mut x);
        self.solve_upper_in_place(&mut x);
        x
    }

    /// `vᵀ S⁻¹ v`.
    #[inline(always)]
    pub fn mahalanobis(&self, v: &SVector<T, M>) -> T {
        let mut z = *v;
        self.solve_lower_in_place(&mut z);
        z.norm_squared()
    }

    /// `Σ L_ii`: finite exactly when every `L_ii` is (they are positive), and then so is
    /// [`SmallCholesky::ln_determinant`] (unless the sum itself overflows, beyond 1e308).
    #[inline(always)]
    pub(crate) fn diagonal_sum(&self) -> T {
        (0..M).fold(T::zero(), |s, i| s + self.l[(i, i)])
    }

    /// `ln det S`, with one logarithm (of the product of the diagonal) unless that product
    /// leaves the floating-point range.
    #[inline(always)]
    pub fn ln_determinant(&self) -> T {
        let mut prod = T::one();
        for i in 0..M {
            prod *= self.l[(i, i)];
        }
        let two: T = c(2.0);
        if prod > c(1e-280) && prod < c(1e280) {
            prod.ln() * two
        } else {
            (0..M).fold(T::zero(), |s, i| s + self.l[(i, i)].ln()) * two
        }
    }
}

/// A fixed-size matrix from runtime rows (a parsed configuration file), checked for shape
/// and finiteness.
///
/// # Errors
///
/// [`Error::DimensionMismatch`] for a wrong number of rows or of entries in a row (`what`
/// names the matrix); [`Error::NonFinite`] for a non-finite entry (row-major index).
pub fn matrix_from_rows<T: Real, const R: usize, const C: usize>(
    rows: &[Vec<T>],
    what: &'static str,
) -> Result<SMatrix<T, R, C>> {
    if rows.len() != R {
        return Err(Error::DimensionMismatch {
            what,
            expected: R,
            found: rows.len(),
        });
    }
    let mut m = SMatrix::<T, R, C>::zeros();
    for (i, row) in rows.iter().enumerate() {
        if row.len() != C {
            return Err(Error::DimensionMismatch {
                what,
                expected: C,
                found: row.len(),
            });
        }
        for (j, &v) in row.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::NonFinite {
                    what,
                    index: i * C + j,
                });
            }
            m[(i, j)] = v;
        }
    }
    Ok(m)
}

/// A fixed-size vector from a runtime slice, checked for length and finiteness.
///
/// # Errors
///
/// As [`matrix_from_rows`].
pub fn vector_from_slice<T: Real, const R: usize>(
    values: &[T],
    what: &'static str,
) -> Result<SVector<T, R>> {
    if values.len() != R {
        return Err(Error::DimensionMismatch {
            what,
            expected: R,
            found: values.len(),
        });
    }
    let v = SVector::<T, R>::from_column_slice(values);
    check_finite(&v, what)?;
    Ok(v)
}

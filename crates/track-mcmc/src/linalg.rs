//! Inline small dense kernels for the backward factorisation of the blocked sampler
//! (nalgebra's out-of-line Cholesky and solves dominated it for the 4 x 4 matrices of the
//! paper's model).

use nalgebra::SMatrix;

/// The lower Cholesky factor `L` (`L Lᵀ = a`) of a symmetric matrix, reading its lower
/// triangle; `None` unless every pivot is positive and finite (the matrix is positive
/// definite, numerically).
#[inline(always)]
pub(crate) fn cholesky<const S: usize>(a: &SMatrix<f64, S, S>) -> Option<SMatrix<f64, S, S>> {
    let mut l = SMatrix::<f64, S, S>::zeros();
    for j in 0..S {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        let inv = 1.0 / d;
        for i in j + 1..S {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s * inv;
        }
    }
    Some(l)
}

/// Solves `L Lᵀ X = B` in place (`B` becomes `X`), `L` from [`cholesky`].
#[inline(always)]
pub(crate) fn cholesky_solve_in_place<const S: usize>(
    l: &SMatrix<f64, S, S>,
    b: &mut SMatrix<f64, S, S>,
) {
    for c in 0..S {
        // L y = b
        for i in 0..S {
            let mut s = b[(i, c)];
            for k in 0..i {
                s -= l[(i, k)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
        // Lᵀ x = y
        for i in (0..S).rev() {
            let mut s = b[(i, c)];
            for k in i + 1..S {
                s -= l[(k, i)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
    }
}

//! What the Joseph covariance update guarantees, in floating point: an exactly symmetric
//! result, and a smallest eigenvalue within the rounding bound of the exact posterior's,
//! hence positive definite when the exact posterior is so by more than that bound. Not
//! positive semi-definite "by construction": below the bound it can lose definiteness,
//! which a test here exhibits.
//!
//! The exact posterior is the same update in f64 on the f32 inputs (its own rounding,
//! ~1e-16, is 1e-9 of the f32 bound). Cases: random priors `P⁻ = V diag(λ) Vᵀ` with
//! `λ = 10^U(-4, 4)` (condition numbers up to 1e8), radar covariances with eigenvalues
//! `10^U(-9, 0) ‖P⁻‖_max`, full and partial fixes, structured and general paths.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use common::tolerance::JOSEPH_EIGEN_ROUNDING;
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Matrix4x2, SymmetricEigen, Vector2, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    CovarianceUpdate, Fix, Gaussian, KalmanFilter, LinearGaussian, SmallCholesky,
    position_observation,
};

/// f32's unit roundoff.
const U32: f64 = f32::EPSILON as f64 / 2.0;

struct UpdateCase {
    prior: Matrix4<f64>,
    r: Matrix2<f64>,
    y: Vector2<f64>,
}

fn orthogonal4(rng: &mut ChaCha8Rng) -> Matrix4<f64> {
    Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0))
        .qr()
        .q()
}

fn orthogonal2(rng: &mut ChaCha8Rng) -> Matrix2<f64> {
    Matrix2::from_fn(|_, _| rng.random_range(-1.0..1.0))
        .qr()
        .q()
}

/// A random case, its matrices rounded to f32 (so both precisions see the same inputs).
fn random_case(rng: &mut ChaCha8Rng) -> UpdateCase {
    let v = orthogonal4(rng);
    let lam = Vector4::from_fn(|_, _| 10f64.powf(rng.random_range(-4.0..4.0)));
    let p = v * Matrix4::from_diagonal(&lam) * v.transpose();
    let p = ((p + p.transpose()) * 0.5).cast::<f32>().cast::<f64>();
    let w = orthogonal2(rng);
    let scale = p.amax();
    let rho = Vector2::from_fn(|_, _| scale * 10f64.powf(rng.random_range(-9.0..0.0)));
    let r = w * Matrix2::from_diagonal(&rho) * w.transpose();
    let r = ((r + r.transpose()) * 0.5).cast::<f32>().cast::<f64>();
    let y = Vector2::from_fn(|_, _| rng.random_range(-1.0..1.0) * scale.sqrt());
    let y = y.cast::<f32>().cast::<f64>();
    UpdateCase { prior: p, r, y }
}

fn model<T: track_core::Real>(r: Matrix2<T>, general: bool) -> Option<LinearGaussian<T, 4, 2>> {
    let m = LinearGaussian::from_matrices(
        Matrix4::identity(),
        Matrix4::zeros(),
        position_observation().unwrap(),
        r,
    )
    .ok()?;
    Some(if general { m.without_structure() } else { m })
}

fn fix<T: track_core::Real>(y: Vector2<T>, partial: bool) -> Fix<T, 2> {
    if partial {
        Fix::partial([Some(y[0]), None])
    } else {
        Fix::full(y)
    }
}

/// The posterior covariance in f32 (as f64) and in f64, and the bound's scale
/// `u ‖P⁻‖_max (1 + ‖K‖_max)²` (K of the observed components, from f64).
fn both(
    c: &UpdateCase,
    form: CovarianceUpdate,
    partial: bool,
    general: bool,
) -> Option<(Matrix4<f64>, Matrix4<f64>, f64)> {
    let m64 = model(c.r, general)?;
    let m32 = model(c.r.cast::<f32>(), general)?;
    let g64 = Gaussian {
        mean: Vector4::zeros(),
        cov: c.prior,
    };
    let g32 = Gaussian {
        mean: Vector4::<f32>::zeros(),
        cov: c.prior.cast::<f32>(),
    };
    let p64 = KalmanFilter::new(&m64)
        .with_covariance_update(form)
        .update(&g64, &fix(c.y, partial))
        .ok()?
        .posterior
        .cov;
    let p32 = KalmanFilter::new(&m32)
        .with_covariance_update(form)
        .update(&g32, &fix(c.y.cast::<f32>(), partial))
        .ok()?
        .posterior
        .cov
        .cast::<f64>();
    let k = gain(c, partial);
    Some((p32, p64, U32 * c.prior.amax() * (1.0 + k.amax()).powi(2)))
}

/// `K = P Cᵀ S⁻¹` over the observed components (a zero column for a lost one).
fn gain(c: &UpdateCase, partial: bool) -> Matrix4x2<f64> {
    let pct: Matrix4x2<f64> = c.prior.fixed_view::<4, 2>(0, 0).into();
    let s = c.prior.fixed_view::<2, 2>(0, 0) + c.r;
    if partial {
        let mut k = Matrix4x2::zeros();
        k.set_column(0, &(pct.column(0) / s[(0, 0)]));
        k
    } else {
        pct * s.try_inverse().unwrap()
    }
}

fn min_eigenvalue(p: &Matrix4<f64>) -> f64 {
    SymmetricEigen::new(*p).eigenvalues.min()
}

const PATHS: [(bool, bool); 4] = [(false, false), (false, true), (true, false), (true, true)];

#[test]
fn joseph_update_is_bitwise_symmetric() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut checked = 0;
    for _ in 0..500 {
        let c = random_case(&mut rng);
        for (partial, general) in PATHS {
            let Some((p32, p64, _)) = both(&c, CovarianceUpdate::Joseph, partial, general) else {
                continue;
            };
            assert_eq!(
                p32,
                p32.transpose(),
                "f32, partial {partial}, general {general}"
            );
            assert_eq!(
                p64,
                p64.transpose(),
                "f64, partial {partial}, general {general}"
            );
            checked += 1;
        }
    }
    assert!(checked > 1900, "{checked}");
}

#[test]
fn unsymmetrised_joseph_products_are_not_bitwise_symmetric() {
    // Negative control of the symmetry test: the same algebra without the final
    // averaging, `(I - K C) P (I - K C)ᵀ + K R Kᵀ` as written, is symmetric only to
    // rounding, so bitwise symmetry is a property of the code, not of the formula.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let c_obs: Matrix2x4<f64> = position_observation().unwrap();
    let asymmetric = (0..500)
        .filter(|_| {
            let c = random_case(&mut rng);
            let k = gain(&c, false);
            let l = Matrix4::identity() - k * c_obs;
            let p = l * c.prior * l.transpose() + k * c.r * k.transpose();
            p != p.transpose()
        })
        .count();
    assert!(asymmetric > 100, "{asymmetric} of 500");
}

/// The worst `(λ_min(exact) - λ_min(computed)) / scale` over `cases` random updates.
fn worst_eigen_drop(form: CovarianceUpdate, seed: u64, cases: usize) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut worst = 0f64;
    for _ in 0..cases {
        let c = random_case(&mut rng);
        for (partial, general) in PATHS {
            if let Some((p32, p64, scale)) = both(&c, form, partial, general) {
                worst = worst.max((min_eigenvalue(&p64) - min_eigenvalue(&p32)) / scale);
            }
        }
    }
    worst
}

#[test]
fn joseph_smallest_eigenvalue_is_within_the_rounding_bound_of_the_exact() {
    let worst = worst_eigen_drop(CovarianceUpdate::Joseph, 22, 2000);
    assert!(
        worst <= JOSEPH_EIGEN_ROUNDING,
        "λ_min fell {worst} x u ‖P‖ (1 + ‖K‖)² below the exact one"
    );
}

#[test]
fn joseph_is_positive_definite_when_the_exact_posterior_clears_the_bound() {
    // Weyl: λ_min(computed) >= λ_min(exact) - drop, so an exact posterior whose smallest
    // eigenvalue exceeds the bound gives a computed one that factorises.
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut cleared = 0;
    for _ in 0..2000 {
        let c = random_case(&mut rng);
        for (partial, general) in PATHS {
            let Some((p32, p64, scale)) = both(&c, CovarianceUpdate::Joseph, partial, general)
            else {
                continue;
            };
            if min_eigenvalue(&p64) > JOSEPH_EIGEN_ROUNDING * scale {
                cleared += 1;
                assert!(
                    SmallCholesky::new(&p32).is_some(),
                    "not positive definite: partial {partial}, general {general}"
                );
            }
        }
    }
    assert!(cleared > 1000, "{cleared}");
}

#[test]
fn eigenvalue_bound_rejects_a_gain_sensitive_update() {
    // Negative control of the bound: the short form P - K S Kᵀ with a gain 1e-3 off
    // (first-order sensitive to the gain, unlike Joseph), evaluated in f64 against the
    // exact posterior, falls far below it on the same kind of cases.
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let mut worst = 0f64;
    for _ in 0..200 {
        let c = random_case(&mut rng);
        let Some((_, p64, scale)) = both(&c, CovarianceUpdate::Joseph, false, false) else {
            continue;
        };
        let k = gain(&c, false) * (1.0 + 1e-3);
        let s = c.prior.fixed_view::<2, 2>(0, 0) + c.r;
        let wrong = c.prior - k * s * k.transpose();
        worst = worst.max((min_eigenvalue(&p64) - min_eigenvalue(&wrong)) / scale);
    }
    assert!(worst > 1e3 * JOSEPH_EIGEN_ROUNDING, "{worst}");
}

#[test]
fn joseph_update_can_lose_definiteness_below_the_rounding_bound() {
    // Not PSD by construction: with R below u ‖P⁻‖ the exact posterior's smallest
    // eigenvalue is under the rounding level, and the computed f32 Joseph result can be
    // indefinite (up to 0.4 % of such random cases; the short form: about 15 %).
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let found = (0..20_000).find_map(|i| {
        let c = random_case(&mut rng);
        let (p32, _, _) = both(&c, CovarianceUpdate::Joseph, false, false)?;
        (min_eigenvalue(&p32) < 0.0).then_some(i)
    });
    assert!(
        found.is_some(),
        "no indefinite Joseph result in 20000 cases"
    );
}

// `CovarianceUpdate::JosephUpper` (Joseph's form evaluated as `L P - F Kᵀ` on the upper
// triangle) has the same guarantees: the same tests, the same bound, the same negative
// controls (`unsymmetrised_joseph_products_are_not_bitwise_symmetric`,
// `eigenvalue_bound_rejects_a_gain_sensitive_update`).

#[test]
fn joseph_upper_update_is_bitwise_symmetric() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut checked = 0;
    for _ in 0..500 {
        let c = random_case(&mut rng);
        for (partial, general) in PATHS {
            let Some((p32, p64, _)) = both(&c, CovarianceUpdate::JosephUpper, partial, general)
            else {
                continue;
            };
            assert_eq!(
                p32,
                p32.transpose(),
                "f32, partial {partial}, general {general}"
            );
            assert_eq!(
                p64,
                p64.transpose(),
                "f64, partial {partial}, general {general}"
            );
            checked += 1;
        }
    }
    assert!(checked > 1900, "{checked}");
}

#[test]
fn joseph_upper_smallest_eigenvalue_is_within_the_rounding_bound_of_the_exact() {
    let worst = worst_eigen_drop(CovarianceUpdate::JosephUpper, 22, 2000);
    assert!(
        worst <= JOSEPH_EIGEN_ROUNDING,
        "λ_min fell {worst} x u ‖P‖ (1 + ‖K‖)² below the exact one"
    );
}

#[test]
fn joseph_upper_is_positive_definite_when_the_exact_posterior_clears_the_bound() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut cleared = 0;
    for _ in 0..2000 {
        let c = random_case(&mut rng);
        for (partial, general) in PATHS {
            let Some((p32, p64, scale)) = both(&c, CovarianceUpdate::JosephUpper, partial, general)
            else {
                continue;
            };
            if min_eigenvalue(&p64) > JOSEPH_EIGEN_ROUNDING * scale {
                cleared += 1;
                assert!(
                    SmallCholesky::new(&p32).is_some(),
                    "not positive definite: partial {partial}, general {general}"
                );
            }
        }
    }
    assert!(cleared > 1000, "{cleared}");
}

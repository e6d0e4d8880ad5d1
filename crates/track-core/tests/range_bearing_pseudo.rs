//! Issue 17, task R: the EKF on a full range-bearing fix as the linear update of a
//! pseudo-fix of the positions (`Observation::position_fix`,
//! `hot::nonlinear::extended_position_fix`): `ν' = J⁻¹ ν`, `R' = J⁻¹ R J⁻ᵀ`, the
//! log-likelihood term plus `ln r` (`|det J| = 1/r`).
//!
//! Oracles, over random radars, noise levels, states from 1 m to 5 km from the radar,
//! covariances with spreads from a thousandth to twice the range and bearings across the
//! ±π cut:
//!
//! - the structured EKF update of session F (`extended_leading`: the radar behind a
//!   wrapper that forwards everything but `position_fix`) and the general dense one
//!   (`linearised_update`: a wrapper declaring no structure), within [`PSEUDO_REL`] on
//!   the mean, covariance, NIS and log-likelihood term, each relative to the scale of its
//!   rounding (as `tests/nonlinear_structured.rs`); `S` and the range's innovation bit
//!   for bit, the bearing's within 4 eps π (about 6 ulps) of π (its `atan2` is `atan2_fast`);
//! - an EKF written here from the equations with explicit inverses and the 2x2
//!   determinant (`dense_ekf`), within `REFERENCE_REL`.
//!
//! Partial fixes keep the structured path bit for bit; range zero is the same typed
//! error. Negative controls: the pseudo-fix with `R' = R` (not rotated and scaled), and
//! with `|det J| = 1` (the log-likelihood without `ln r`), are caught by the same
//! comparisons by orders of magnitude.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::f64::consts::PI;

use common::range_bearing::{Case, Leading, case};
use common::tolerance::REFERENCE_REL;
use nalgebra::{Matrix4, SMatrix, SVector, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Error, Fix, Gaussian, LinearGaussian, Linearisation, NonlinearFilter,
    Observation, PSEUDO_FIX_CONDITION, PositionFix, RangeBearing, Result, Update, wrap_angle,
};

/// The pseudo-fix EKF against the structured and general EKF updates: the same algebra
/// by another route (the linear `C = [I 0]` update of `ν'`, `R'`), so rounding only,
/// amplified by the conditioning of `R'` and `S`; the measured worst over 20 000 cases is
/// printed by `pseudo_fix_is_the_ekf_to_rounding`.
const PSEUDO_REL: f64 = 1e-12;

/// The radar declaring no structure: the general dense EKF update.
struct Plain(RangeBearing<f64>);

impl Observation<f64, 4, 2> for Plain {
    fn measure(&self, x: &SVector<f64, 4>) -> Result<SVector<f64, 2>> {
        self.0.measure(x)
    }
    fn jacobian(&self, x: &SVector<f64, 4>) -> Result<SMatrix<f64, 2, 4>> {
        self.0.jacobian(x)
    }
    fn noise_cov(&self) -> &SMatrix<f64, 2, 2> {
        Observation::<f64, 4, 2>::noise_cov(&self.0)
    }
    fn angular(&self) -> [bool; 2] {
        [false, true]
    }
}

/// A deliberately wrong pseudo-fix (the negative controls): the radar's, with `R' = R`
/// (`unrotated`) or with `|det J| = 1` (no `ln r` in the term).
struct Wrong {
    radar: RangeBearing<f64>,
    unrotated: bool,
}

impl Observation<f64, 4, 2> for Wrong {
    fn measure(&self, x: &SVector<f64, 4>) -> Result<SVector<f64, 2>> {
        self.radar.measure(x)
    }
    fn jacobian(&self, x: &SVector<f64, 4>) -> Result<SMatrix<f64, 2, 4>> {
        self.radar.jacobian(x)
    }
    fn leading_states(&self) -> usize {
        2
    }
    fn position_fix(
        &self,
        x: &SVector<f64, 4>,
        y: &SVector<f64, 2>,
    ) -> Result<Option<PositionFix<f64, 2>>> {
        let mut pf = Observation::<f64, 4, 2>::position_fix(&self.radar, x, y)?.unwrap();
        if self.unrotated {
            pf.position_noise_cov = *Observation::<f64, 4, 2>::noise_cov(&self.radar);
        } else {
            pf.abs_det_jacobian = 1.0;
        }
        Ok(Some(pf))
    }
    fn noise_cov(&self) -> &SMatrix<f64, 2, 2> {
        Observation::<f64, 4, 2>::noise_cov(&self.radar)
    }
    fn angular(&self) -> [bool; 2] {
        [false, true]
    }
}

/// Two bearing innovations within 4 eps π (about 6 ulps) of π (the pseudo-fix's bearing is
/// `atan2_fast`'s, within 2 ulps of libm's `atan2`; wrapped, so compared on the circle).
fn bearing_close(a: f64, b: f64) -> bool {
    wrap_angle(a - b).abs() <= 4.0 * f64::EPSILON * PI
}

fn rel(a: f64, b: f64, scale: f64) -> f64 {
    let d = (a - b).abs() / scale.max(1.0);
    if d.is_nan() { f64::INFINITY } else { d }
}

/// The worst relative difference of the posteriors, NIS and log-likelihood terms (as
/// `tests/nonlinear_structured.rs`: means and covariances relative to the prior's
/// largest entries, the scalars to their own size or 1).
fn diff(a: &Update<f64, 4, 2>, b: &Update<f64, 4, 2>, prior: &Gaussian<f64, 4>) -> f64 {
    assert_eq!(a.observed, b.observed);
    [
        rel(
            (a.posterior.mean - b.posterior.mean).amax(),
            0.0,
            prior.mean.amax(),
        ),
        rel(
            (a.posterior.cov - b.posterior.cov).amax(),
            0.0,
            prior.cov.amax(),
        ),
        rel(a.nis, b.nis, b.nis.abs()),
        rel(a.log_likelihood, b.log_likelihood, b.log_likelihood.abs()),
    ]
    .into_iter()
    .fold(0.0, f64::max)
}

fn update<O: Observation<f64, 4, 2>>(c: &Case, obs: &O, fix: &Fix<f64, 2>) -> Update<f64, 4, 2> {
    NonlinearFilter::new(&c.model, obs, Linearisation::Extended)
        .unwrap()
        .update(&c.prior, fix)
        .unwrap()
}

/// The EKF from its equations: `S = H P Hᵀ + R`, `K = P Hᵀ S⁻¹` (explicit inverse),
/// Joseph's form as products, `ln det S` from the 2x2 determinant.
fn dense_ekf(c: &Case) -> (Gaussian<f64, 4>, f64, f64) {
    let r = *Observation::<f64, 4, 2>::noise_cov(&c.radar);
    let h: SMatrix<f64, 2, 4> = c.radar.jacobian(&c.prior.mean).unwrap();
    let y_hat: Vector2<f64> = c.radar.measure(&c.prior.mean).unwrap();
    let nu = Vector2::new(c.y[0] - y_hat[0], wrap_angle(c.y[1] - y_hat[1]));
    let p = c.prior.cov;
    let s = h * p * h.transpose() + r;
    let s_inv = s.try_inverse().unwrap();
    let k = p * h.transpose() * s_inv;
    let l = Matrix4::identity() - k * h;
    let cov = l * p * l.transpose() + k * r * k.transpose();
    let nis = (nu.transpose() * s_inv * nu)[0];
    let ll = -0.5 * (2.0 * (2.0 * PI).ln() + s.determinant().ln() + nis);
    (
        Gaussian {
            mean: c.prior.mean + k * nu,
            cov,
        },
        nis,
        ll,
    )
}

/// `log10` of the ratio of `R'`'s eigenvalues `σ_r²` and `r² σ_θ²` at the case's mean.
fn log_kappa(c: &Case) -> f64 {
    let nc = Observation::<f64, 4, 2>::noise_cov(&c.radar);
    (nc[(0, 0)] / (nc[(1, 1)] * c.range * c.range))
        .log10()
        .abs()
}

/// Whether the radar recasts the case's update (`PSEUDO_FIX_CONDITION`).
fn recast(c: &Case) -> bool {
    Observation::<f64, 4, 2>::position_fix(&c.radar, &c.prior.mean, &c.y)
        .unwrap()
        .is_some()
}

/// The pseudo-fix path against the structured and general updates (to rounding, `S`
/// and the range's innovation bit for bit) and the dense EKF of this file, over 20 000 cases,
/// a quarter 1 m from the radar. Where `R'` is ill-conditioned (`κ` beyond
/// `PSEUDO_FIX_CONDITION`) the update is the structured one bit for bit. The returned
/// posterior is exactly symmetric and the lean update's is the full one's bit for bit.
/// The worst difference per decade of `κ` is printed (with the threshold lifted, about
/// 1e-14, 3e-14, 9e-14, 8e-13 for `κ` up to 10, 10², 10³, 10⁴; which path errs is
/// measured against a double-double oracle in `tests/range_bearing_pseudo_precision.rs`:
/// the pseudo-fix beyond the threshold).
#[test]
fn pseudo_fix_is_the_ekf_to_rounding() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x17_0e4f);
    let (mut worst_leading, mut worst_plain, mut worst_dense): (f64, f64, f64) = (0.0, 0.0, 0.0);
    let mut worst_by = [0.0f64; 3];
    let (mut recast_n, mut kept_n) = (0, 0);
    for i in 0..20_000 {
        let c = case(&mut rng, i % 4 == 0);
        let fix = Fix::full(c.y);
        let ours = update(&c, &c.radar, &fix);
        let leading = update(&c, &Leading(c.radar), &fix);
        let lk = log_kappa(&c);
        assert_eq!(recast(&c), lk <= PSEUDO_FIX_CONDITION.log10(), "case {i}");
        if !recast(&c) {
            assert_eq!(ours, leading, "case {i}");
            kept_n += 1;
            continue;
        }
        recast_n += 1;
        let plain = update(&c, &Plain(c.radar), &fix);
        assert_eq!(ours.innovation[0], leading.innovation[0], "case {i}");
        assert!(
            bearing_close(ours.innovation[1], leading.innovation[1]),
            "case {i}"
        );
        assert_eq!(ours.innovation_cov, leading.innovation_cov, "case {i}");
        assert_eq!(ours.posterior.cov, ours.posterior.cov.transpose());
        let lean = NonlinearFilter::new(&c.model, &c.radar, Linearisation::Extended)
            .unwrap()
            .update_lean(&c.prior, &fix)
            .unwrap();
        assert_eq!(lean, ours.posterior, "case {i}");
        let dl = diff(&ours, &leading, &c.prior);
        let bucket = (lk.floor() as usize).min(2);
        worst_by[bucket] = worst_by[bucket].max(dl);
        worst_leading = worst_leading.max(dl);
        worst_plain = worst_plain.max(diff(&ours, &plain, &c.prior));
        let (g, nis, ll) = dense_ekf(&c);
        let d = [
            rel(
                (ours.posterior.mean - g.mean).amax(),
                0.0,
                c.prior.mean.amax(),
            ),
            rel((ours.posterior.cov - g.cov).amax(), 0.0, c.prior.cov.amax()),
            rel(ours.nis, nis, nis.abs()),
            rel(ours.log_likelihood, ll, ll.abs()),
        ]
        .into_iter()
        .fold(0.0, f64::max);
        worst_dense = worst_dense.max(d);
    }
    println!(
        "pseudo-fix EKF ({recast_n} recast, {kept_n} kept): worst against the structured \
         update {worst_leading:e} (by decade of kappa {worst_by:?}), the general \
         {worst_plain:e}, the dense EKF {worst_dense:e}"
    );
    assert!(recast_n > 5000 && kept_n > 5000, "{recast_n} / {kept_n}");
    assert!(worst_leading <= PSEUDO_REL, "{worst_leading:e}");
    assert!(worst_plain <= PSEUDO_REL, "{worst_plain:e}");
    assert!(worst_dense <= REFERENCE_REL, "{worst_dense:e}");
}

/// `position_fix`'s `J` and range innovation are `measure_with_jacobian`'s and
/// `residual`'s bit for bit, its bearing innovation within 4 eps π (about 6 ulps) of π; `J⁻¹` (from the returned `ν'`) inverts `J`, `R'` is `J⁻¹ R J⁻ᵀ` and `|det J|`
/// is `1 / r`, each against the dense products with nalgebra's inverse.
#[test]
fn position_fix_is_its_definition() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x17_0e50);
    for i in 0..5000 {
        let c = case(&mut rng, i % 4 == 0);
        let x = c.prior.mean;
        let Some(pf) = Observation::<f64, 4, 2>::position_fix(&c.radar, &x, &c.y).unwrap() else {
            continue;
        };
        let (y_hat, h) = Observation::<f64, 4, 2>::measure_with_jacobian(&c.radar, &x).unwrap();
        let nu = Observation::<f64, 4, 2>::residual(&c.radar, &c.y, &y_hat);
        assert_eq!(pf.innovation[0], nu[0]);
        assert!(bearing_close(pf.innovation[1], nu[1]), "case {i}");
        assert_eq!(pf.jacobian, h.fixed_columns::<2>(0).into_owned());
        let j_inv = pf.jacobian.try_inverse().unwrap();
        let r = *Observation::<f64, 4, 2>::noise_cov(&c.radar);
        let r_prime = j_inv * r * j_inv.transpose();
        let scale = r_prime.amax();
        assert!(
            (pf.position_noise_cov - r_prime).amax() <= 1e-12 * scale,
            "case {i}"
        );
        assert_eq!(pf.position_noise_cov, pf.position_noise_cov.transpose());
        let nu_p = j_inv * nu;
        assert!((pf.position_innovation - nu_p).amax() <= 1e-12 * nu_p.amax().max(1e-300));
        let det = pf.jacobian.determinant().abs();
        assert!((pf.abs_det_jacobian - det).abs() <= 1e-12 * det);
        assert!((pf.abs_det_jacobian * c.range - 1.0).abs() <= 1e-12);
    }
}

/// A fix with a lost component keeps the structured update bit for bit (the pseudo-fix
/// needs both components); a wholly lost one returns the prior.
#[test]
fn partial_fixes_keep_the_structured_update_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x17_0e51);
    for i in 0..2000 {
        let c = case(&mut rng, i % 4 == 0);
        for fix in [
            Fix::partial([Some(c.y[0]), None]),
            Fix::partial([None, Some(c.y[1])]),
            Fix::missing(),
        ] {
            assert_eq!(
                update(&c, &c.radar, &fix),
                update(&c, &Leading(c.radar), &fix)
            );
        }
    }
}

/// Range zero: `position_fix` is the typed error of `measure_with_jacobian`, and the
/// EKF's step the same error at its step as the structured update's, not NaN.
#[test]
fn range_zero_is_the_same_typed_error() {
    let radar = RangeBearing::new([10.0, -5.0], 5.0, 0.02).unwrap();
    let x = Vector4::new(10.0, -5.0, 1.0, 1.0);
    let y = Vector2::new(3.0, 0.1);
    assert!(matches!(
        Observation::<f64, 4, 2>::position_fix(&radar, &x, &y),
        Err(Error::ObservationUndefined { .. })
    ));
    let model: LinearGaussian<f64, 4, 2> =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(0.5).unwrap(), 1.0, 5.0)
            .unwrap();
    let prior = Gaussian::new(x, Matrix4::identity()).unwrap();
    let ours = NonlinearFilter::new(&model, &radar, Linearisation::Extended)
        .unwrap()
        .filter(&prior, &[Fix::full(y)]);
    // The prediction moves the mean by the velocity: start one step behind.
    let behind = Gaussian::new(Vector4::new(9.0, -6.0, 1.0, 1.0), Matrix4::identity()).unwrap();
    let ours_at = NonlinearFilter::new(&model, &radar, Linearisation::Extended)
        .unwrap()
        .filter(&behind, &[Fix::full(y)])
        .unwrap_err();
    let theirs_at = NonlinearFilter::new(&model, &Leading(radar), Linearisation::Extended)
        .unwrap()
        .filter(&behind, &[Fix::full(y)])
        .unwrap_err();
    assert_eq!(format!("{ours_at:?}"), format!("{theirs_at:?}"));
    match ours_at {
        Error::AtStep { step, source } => {
            assert_eq!(step, 1);
            assert!(matches!(*source, Error::ObservationUndefined { .. }));
        }
        e => panic!("{e:?}"),
    }
    // From the mean on the radar the prediction moves it off: a finite update.
    assert!(ours.unwrap().log_likelihood.is_finite());
}

/// Negative controls: the pseudo-fix with `R' = R` is caught on every case by orders of
/// magnitude; without `ln r` in the term, on every case whose `|ln r|` exceeds 0.1 (the
/// near cases sit at `r = 1`, where `ln r = 0`: the term cannot tell there).
#[test]
fn wrong_pseudo_fixes_are_caught() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x17_0e52);
    let (mut least_unrotated, mut least_no_ln_r) = (f64::INFINITY, f64::INFINITY);
    let mut checked = 0;
    for i in 0..2000 {
        let c = case(&mut rng, i % 4 == 0);
        if !recast(&c) {
            continue;
        }
        let fix = Fix::full(c.y);
        let leading = update(&c, &Leading(c.radar), &fix);
        let unrotated = update(
            &c,
            &Wrong {
                radar: c.radar,
                unrotated: true,
            },
            &fix,
        );
        least_unrotated = least_unrotated.min(diff(&unrotated, &leading, &c.prior));
        if c.range.ln().abs() > 0.1 {
            let no_ln_r = update(
                &c,
                &Wrong {
                    radar: c.radar,
                    unrotated: false,
                },
                &fix,
            );
            least_no_ln_r = least_no_ln_r.min(diff(&no_ln_r, &leading, &c.prior));
            checked += 1;
        }
    }
    println!(
        "negative controls: R' = R least {least_unrotated:e}; without ln r least {least_no_ln_r:e}"
    );
    assert!(checked > 300, "{checked}");
    assert!(least_unrotated > 1e3 * PSEUDO_REL, "{least_unrotated:e}");
    assert!(least_no_ln_r > 1e3 * PSEUDO_REL, "{least_no_ln_r:e}");
}

/// A fix too far out to condition on (range 1e300) is the structured update's
/// `NonFinite` error on the pseudo-fix path too, lean and full alike, not an infinite
/// posterior.
#[test]
fn overflow_is_the_same_typed_error() {
    let model: LinearGaussian<f64, 4, 2> =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(0.5).unwrap(), 1.0, 5.0)
            .unwrap();
    let radar = RangeBearing::new([10.0, -5.0], 5.0, 0.02).unwrap();
    let prior = Gaussian::new(
        Vector4::new(300.0, 40.0, 2.0, -1.0),
        Matrix4::from_diagonal(&Vector4::new(4.0, 4.0, 1.0, 1.0)),
    )
    .unwrap();
    let huge = Fix::full(Vector2::new(1e300, 0.1));
    assert!(
        Observation::<f64, 4, 2>::position_fix(&radar, &prior.mean, huge.value())
            .unwrap()
            .is_some()
    );
    let ours = NonlinearFilter::new(&model, &radar, Linearisation::Extended).unwrap();
    let leading = Leading(radar);
    let theirs = NonlinearFilter::new(&model, &leading, Linearisation::Extended).unwrap();
    let e = ours.update(&prior, &huge).unwrap_err();
    assert!(matches!(e, Error::NonFinite { .. }), "{e:?}");
    assert_eq!(
        format!("{e:?}"),
        format!("{:?}", theirs.update(&prior, &huge).unwrap_err())
    );
    assert_eq!(
        format!("{:?}", ours.update_lean(&prior, &huge).unwrap_err()),
        format!("{e:?}")
    );
}

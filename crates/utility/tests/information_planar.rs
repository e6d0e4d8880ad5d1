//! The planar closed form of the information utility (issue 16, speed) against the
//! Cholesky form it replaced, kept here verbatim as the oracle: every subset of the
//! detections, one Cholesky factorisation and one logarithm each. Random fix models
//! (correlated covariances, probabilities shared, distinct, zero and one, up to
//! `MAX_SENSING_DRONES` drones) at random positions; the fast form must agree to
//! rounding. The negative control is the obvious wrong shortcut of the grouping (one
//! logarithm per subset size, whatever the probabilities): the same check must reject it.
//! Also: the three-dimensional form (still the Cholesky one) is unchanged, and bad fix
//! models give NaN on both paths.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::needless_range_loop,
    clippy::type_complexity
)]

use nalgebra::{Matrix2, SMatrix, Vector2, Vector3};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::SmallCholesky;
use utility::{InformationUtility, MAX_SENSING_DRONES};

/// Gains of a few nats from covariances of condition number below 1e4, ln of products of
/// at most `C(10, 5) = 252` determinants: rounding of ~1e-13; 1e-10 (relative to
/// `1 + |gain|`) leaves a margin of 1000.
const TOLERANCE: f64 = 1e-10;

/// The Cholesky form of `InformationUtility::gain_at` before the closed form (commit
/// 0d0d331), for one prior `P⁻¹` and its `ln det P` and the fix models' outputs.
fn oracle<const D: usize>(
    lambda0: &SMatrix<f64, D, D>,
    ln_det_p: f64,
    looks: &[(f64, SMatrix<f64, D, D>)],
) -> f64 {
    let mut infos = vec![];
    let mut probs = vec![];
    for (p, r) in looks {
        if !(0.0..=1.0).contains(p) {
            return f64::NAN;
        }
        if *p == 0.0 {
            continue;
        }
        let Some(chol) = SmallCholesky::new(r) else {
            return f64::NAN;
        };
        let inv = chol.solve(&SMatrix::<f64, D, D>::identity());
        infos.push((inv + inv.transpose()) * 0.5);
        probs.push(*p);
    }
    let active = infos.len();
    let mut expected = 0.0;
    for mask in 1usize..(1 << active) {
        let mut prob = 1.0;
        let mut lambda = *lambda0;
        for j in 0..active {
            if mask & (1 << j) != 0 {
                prob *= probs[j];
                lambda += infos[j];
            } else {
                prob *= 1.0 - probs[j];
            }
        }
        if prob == 0.0 {
            continue;
        }
        let Some(chol) = SmallCholesky::new(&lambda) else {
            return f64::NAN;
        };
        expected += prob * (chol.ln_determinant() + ln_det_p);
    }
    expected
}

/// The wrong shortcut: one logarithm per subset size with the probability of the
/// size's first subset (right only when the drones share a probability).
fn wrong_grouping(lambda0: &Matrix2<f64>, ln_det_p: f64, looks: &[(f64, Matrix2<f64>)]) -> f64 {
    let seen: Vec<_> = looks.iter().filter(|(p, _)| *p > 0.0).collect();
    let infos: Vec<Matrix2<f64>> = seen.iter().map(|(_, r)| r.try_inverse().unwrap()).collect();
    let probs: Vec<f64> = seen.iter().map(|(p, _)| *p).collect();
    let j = seen.len();
    let mut expected = 0.0;
    for size in 1..=j {
        let mut first_p = None;
        let (mut ln_sum, mut count) = (0.0, 0.0);
        for mask in 1usize..(1 << j) {
            if mask.count_ones() as usize != size {
                continue;
            }
            let mut prob = 1.0;
            let mut lambda = *lambda0;
            for i in 0..j {
                if mask & (1 << i) != 0 {
                    prob *= probs[i];
                    lambda += infos[i];
                } else {
                    prob *= 1.0 - probs[i];
                }
            }
            first_p.get_or_insert(prob);
            ln_sum += lambda.determinant().ln();
            count += 1.0;
        }
        if let Some(p) = first_p {
            expected += p * (ln_sum + count * ln_det_p);
        }
    }
    expected
}

/// A random symmetric positive definite `2 x 2` matrix: variances in `[lo, hi]` and a
/// correlation in `(-0.9, 0.9)`.
fn spd<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> Matrix2<f64> {
    let (a, c) = (rng.random_range(lo..hi), rng.random_range(lo..hi));
    let rho: f64 = rng.random_range(-0.9..0.9);
    let b = rho * (a * c).sqrt();
    Matrix2::new(a, b, b, c)
}

/// One random case: the radar-only covariances of 3 steps, and per drone a fixed
/// probability kind (shared, own, zero, one) and a covariance that depends on the
/// distance, so the looks change with the positions.
struct Case {
    covs: Vec<Matrix2<f64>>,
    probs: Vec<f64>,
    bases: Vec<Matrix2<f64>>,
}

impl Case {
    fn random<R: Rng + ?Sized>(rng: &mut R, drones: usize, shared: bool) -> Self {
        let covs = (0..3).map(|_| spd(rng, 5.0, 400.0)).collect();
        let common = rng.random_range(0.05..0.99);
        let probs = (0..drones)
            .map(|_| match rng.random_range(0..10) {
                0 => 0.0,
                1 => 1.0,
                _ if shared => common,
                _ => rng.random_range(0.05..0.99),
            })
            .collect();
        let bases = (0..drones).map(|_| spd(rng, 0.5, 60.0)).collect();
        Self { covs, probs, bases }
    }

    /// Drone `j`'s look: its covariance scaled by `1 + (d / 100)²`, out of range beyond
    /// 250 m.
    fn look(&self, j: usize, drone: &Vector2<f64>, target: &Vector2<f64>) -> (f64, Matrix2<f64>) {
        let d = (target - drone).norm();
        let p = if d <= 250.0 { self.probs[j] } else { 0.0 };
        (p, self.bases[j] * (1.0 + (d / 100.0) * (d / 100.0)))
    }

    fn fix_models(&self) -> Vec<impl Fn(&Vector2<f64>, &Vector2<f64>) -> (f64, Matrix2<f64>)> {
        (0..self.probs.len())
            .map(|j| move |d: &Vector2<f64>, t: &Vector2<f64>| self.look(j, d, t))
            .collect()
    }

    fn prior(&self, h: usize) -> (Matrix2<f64>, f64) {
        let chol = SmallCholesky::new(&self.covs[h]).unwrap();
        let inv = chol.solve(&Matrix2::identity());
        ((inv + inv.transpose()) * 0.5, chol.ln_determinant())
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TOLERANCE * (1.0 + b.abs())
}

fn random_point<R: Rng + ?Sized>(rng: &mut R) -> Vector2<f64> {
    Vector2::new(
        rng.random_range(-200.0..200.0),
        rng.random_range(-200.0..200.0),
    )
}

#[test]
fn planar_closed_form_equals_the_cholesky_form() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut compared = 0;
    let mut positive = 0;
    for case_index in 0..120 {
        let drones = case_index % (MAX_SENSING_DRONES + 1);
        let case = Case::random(&mut rng, drones, case_index % 2 == 0);
        let models = case.fix_models();
        let u = InformationUtility::new(&case.covs, models).unwrap();
        for _ in 0..10 {
            let h = rng.random_range(0..3);
            let target = random_point(&mut rng);
            let positions: Vec<Vector2<f64>> =
                (0..drones).map(|_| random_point(&mut rng)).collect();
            let looks: Vec<_> = (0..drones)
                .map(|j| case.look(j, &positions[j], &target))
                .collect();
            let (lambda0, ln_det_p) = case.prior(h);
            let want = oracle(&lambda0, ln_det_p, &looks);
            let got = u.gain_at(h, &target, &positions);
            assert!(
                close(got, want),
                "case {case_index}, {drones} drones: closed form {got}, Cholesky form {want}"
            );
            compared += 1;
            positive += usize::from(want > 1e-6);
        }
    }
    // The comparison is not vacuous: most cases see something.
    assert_eq!(compared, 1200);
    assert!(positive > 600, "only {positive} cases with a gain");
}

#[test]
fn the_check_rejects_grouping_by_size_alone() {
    // Negative control: drones with their own probabilities, where the shortcut that
    // takes one probability per subset size is wrong; the same `close` check must see it.
    let mut rng = ChaCha8Rng::seed_from_u64(61);
    let mut rejected = 0;
    for _ in 0..50 {
        let case = Case::random(&mut rng, 3, false);
        let target = Vector2::new(0.0, 0.0);
        let positions: Vec<Vector2<f64>> = (0..3)
            .map(|_| Vector2::new(rng.random_range(-80.0..80.0), rng.random_range(-80.0..80.0)))
            .collect();
        let looks: Vec<_> = (0..3)
            .map(|j| case.look(j, &positions[j], &target))
            .collect();
        let (lambda0, ln_det_p) = case.prior(0);
        let want = oracle(&lambda0, ln_det_p, &looks);
        rejected += usize::from(!close(wrong_grouping(&lambda0, ln_det_p, &looks), want));
    }
    assert!(
        rejected >= 40,
        "the wrong grouping passed {} of 50",
        50 - rejected
    );
    // And with a shared probability the shortcut is right (so the control tests the
    // grouping, not something else).
    let case = Case {
        covs: vec![Matrix2::new(100.0, 20.0, 20.0, 50.0); 3],
        probs: vec![0.6; 3],
        bases: vec![Matrix2::new(4.0, 1.0, 1.0, 3.0); 3],
    };
    let positions = [
        Vector2::new(10.0, 0.0),
        Vector2::new(0.0, 30.0),
        Vector2::new(-50.0, 5.0),
    ];
    let target = Vector2::zeros();
    let looks: Vec<_> = (0..3)
        .map(|j| case.look(j, &positions[j], &target))
        .collect();
    let (lambda0, ln_det_p) = case.prior(0);
    assert!(close(
        wrong_grouping(&lambda0, ln_det_p, &looks),
        oracle(&lambda0, ln_det_p, &looks)
    ));
}

#[test]
fn three_dimensional_form_is_the_cholesky_form() {
    let p = SMatrix::<f64, 3, 3>::new(90.0, 10.0, 0.0, 10.0, 80.0, 5.0, 0.0, 5.0, 40.0);
    let r = SMatrix::<f64, 3, 3>::new(4.0, 0.5, 0.2, 0.5, 3.0, 0.1, 0.2, 0.1, 2.0);
    let model = move |_: &Vector3<f64>, _: &Vector3<f64>| (0.7, r);
    let u = InformationUtility::new(&[p], vec![model; 3]).unwrap();
    let chol = SmallCholesky::new(&p).unwrap();
    let inv = chol.solve(&SMatrix::<f64, 3, 3>::identity());
    let want = oracle(
        &((inv + inv.transpose()) * 0.5),
        chol.ln_determinant(),
        &[(0.7, r); 3],
    );
    let got = u.gain_at(0, &Vector3::zeros(), &[Vector3::zeros(); 3]);
    assert_eq!(got, want);
}

#[test]
fn bad_fix_models_give_nan_on_the_planar_path() {
    let p = [Matrix2::identity() * 50.0];
    let drone = [Vector2::new(1.0, 0.0)];
    let t = Vector2::zeros();
    let cases: [(f64, Matrix2<f64>); 5] = [
        (1.2, Matrix2::identity()),
        (f64::NAN, Matrix2::identity()),
        (0.5, Matrix2::new(1.0, 2.0, 2.0, 1.0)),
        (0.5, Matrix2::new(-1.0, 0.0, 0.0, 1.0)),
        (0.5, Matrix2::new(1.0, 0.0, 0.0, f64::NAN)),
    ];
    for (prob, r) in cases {
        let u = InformationUtility::new(
            &p,
            vec![move |_: &Vector2<f64>, _: &Vector2<f64>| (prob, r)],
        )
        .unwrap();
        assert!(u.gain_at(0, &t, &drone).is_nan(), "p = {prob}, R = {r}");
        assert!(
            oracle(
                &(Matrix2::identity() / 50.0),
                50f64.ln() * 2.0,
                &[(prob, r)]
            )
            .is_nan()
        );
    }
    // A drone that cannot see and no drones at all: exactly zero.
    let blind = InformationUtility::new(
        &p,
        vec![|_: &Vector2<f64>, _: &Vector2<f64>| (0.0, Matrix2::identity())],
    )
    .unwrap();
    assert_eq!(blind.gain_at(0, &t, &drone), 0.0);
    assert_eq!(blind.gain_at(0, &t, &[]), 0.0);
}

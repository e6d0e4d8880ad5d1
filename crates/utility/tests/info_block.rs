//! The information utility's block kernel (`DroneLooks::values_with`,
//! `DroneLooks::looks_into`, issue 16's speed) against the scalar forms it replaces in
//! the planner's hot loop, one scenario at a time (`value_with`, `look`): equal **bit for
//! bit**, with the fast logarithm and with `with_libm_ln`, on blocks of 1 to 300
//! scenarios (across the kernel's 64-scenario and 256-group passes), rests of 1 to
//! `MAX_REST_DRONES` drones, equal and unequal detection probabilities, drones out of
//! range, bad looks (NaN) and a step beyond the horizon. Negative control: the same
//! comparison against the scalar values of the looks shifted by one scenario (the
//! obvious bookkeeping error of a block kernel: a group's logarithm paired with the
//! next scenario) fails. The fast and the libm logarithm give values within 1e-14
//! relative of each other, and not all equal (the switch does something).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{SMatrix, SVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use utility::{DroneLooks, InformationUtility, MAX_REST_DRONES};

/// The range-scaled sensor with an anisotropic fix, `p_detect` per drone inside 120 m.
#[derive(Debug, Clone, Copy)]
struct Sensor {
    p: f64,
}

impl<const D: usize> utility::FixModel<D> for Sensor {
    fn look(&self, drone: &SVector<f64, D>, target: &SVector<f64, D>) -> (f64, SMatrix<f64, D, D>) {
        let d = (target - drone).norm();
        let s = 1.5 * (1.0 + (d / 60.0) * (d / 60.0));
        let mut r = SMatrix::<f64, D, D>::identity() * (s * s + 1.0);
        r[(0, 0)] *= 1.7;
        r[(1, 0)] = 0.4 * s;
        r[(0, 1)] = 0.4 * s;
        (if d <= 120.0 { self.p } else { 0.0 }, r)
    }
}

fn covs<const D: usize>() -> Vec<SMatrix<f64, D, D>> {
    (0..3)
        .map(|h| {
            let mut p = SMatrix::<f64, D, D>::identity() * (90.0 + 20.0 * h as f64);
            p[(1, 0)] = 15.0;
            p[(0, 1)] = 15.0;
            p
        })
        .collect()
}

/// One block: `n` scenarios of `others` other drones' rests and one moved drone's
/// looks, drawn around the target (some out of range); a few looks made bad (`p` out
/// of `[0, 1]`) when `bad`.
struct Block {
    rests: Vec<f64>,
    r: usize,
    looks: Vec<f64>,
}

fn block<const D: usize>(
    u: &InformationUtility<Sensor, D>,
    h: usize,
    n: usize,
    others: usize,
    bad: bool,
    rng: &mut ChaCha8Rng,
) -> Block {
    let w = u.look_len();
    let r = u.rest_len(others).unwrap();
    let (mut rests, mut looks) = (vec![0.0; n * r], vec![0.0; n * w]);
    let mut other = vec![0.0; others * w];
    for s in 0..n {
        let target = SVector::<f64, D>::from_fn(|_, _| rng.random_range(-20.0..20.0));
        for j in 0..others {
            let d = SVector::<f64, D>::from_fn(|_, _| rng.random_range(-140.0..140.0));
            u.look(1 + j, &d, &target, &mut other[j * w..(j + 1) * w]);
        }
        u.rest(h, &other, &mut rests[s * r..(s + 1) * r]);
        let d = SVector::<f64, D>::from_fn(|_, _| rng.random_range(-140.0..140.0));
        u.look(0, &d, &target, &mut looks[s * w..(s + 1) * w]);
        if bad && s % 37 == 5 {
            looks[s * w] = 1.5;
        }
    }
    Block { rests, r, looks }
}

/// The scalar `value_with` per scenario, the looks taken `shift` scenarios on.
fn scalar<const D: usize>(
    u: &InformationUtility<Sensor, D>,
    h: usize,
    b: &Block,
    shift: usize,
) -> Vec<f64> {
    let (w, r) = (u.look_len(), b.r);
    let n = b.looks.len() / w;
    (0..n)
        .map(|s| {
            let l = (s + shift) % n;
            u.value_with(
                h,
                &b.rests[s * r..(s + 1) * r],
                &b.looks[l * w..(l + 1) * w],
            )
        })
        .collect()
}

fn blocked<const D: usize>(u: &InformationUtility<Sensor, D>, h: usize, b: &Block) -> Vec<f64> {
    let mut out = vec![0.0; b.looks.len() / u.look_len()];
    u.values_with(h, &b.rests, b.r, &b.looks, &mut out);
    out
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// The utilities of the comparison: a shared `p`, unequal ones, and each with the libm
/// logarithm.
fn utilities() -> Vec<InformationUtility<Sensor, 2>> {
    let shared = vec![Sensor { p: 0.9 }; MAX_REST_DRONES + 1];
    let unequal: Vec<Sensor> = [0.9, 0.6, 1.0, 0.75, 0.3]
        .iter()
        .map(|&p| Sensor { p })
        .collect();
    [shared, unequal]
        .into_iter()
        .flat_map(|s| {
            let u = InformationUtility::new(&covs::<2>(), s).unwrap();
            [u.clone(), u.with_libm_ln()]
        })
        .collect()
}

#[test]
fn planar_block_values_equal_the_scalar_form_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(161);
    let mut nan = 0;
    for u in utilities() {
        for others in 1..=MAX_REST_DRONES {
            for n in [1, 2, 63, 64, 65, 200, 300] {
                for h in 0..3 {
                    let b = block(&u, h, n, others, n > 60, &mut rng);
                    let (want, got) = (scalar(&u, h, &b, 0), blocked(&u, h, &b));
                    assert_eq!(bits(&got), bits(&want), "others {others} n {n} h {h}");
                    nan += got.iter().filter(|v| v.is_nan()).count();
                }
            }
        }
    }
    // The bad looks were there, and gave NaN in both forms.
    assert!(nan > 0);
    // A step beyond the horizon: NaN everywhere, as value_with gives.
    let u = &utilities()[0];
    let b = block(u, 0, 10, 2, false, &mut rng);
    assert!(blocked(u, 3, &b).iter().all(|v| v.is_nan()));
    assert!(scalar(u, 3, &b, 0).iter().all(|v| v.is_nan()));
}

#[test]
fn a_block_kernel_that_pairs_the_wrong_scenarios_fails_the_comparison() {
    // Control: the block is compared with the scalar values of the looks one scenario
    // on. If the comparison could not tell scenarios apart it would pass.
    let mut rng = ChaCha8Rng::seed_from_u64(162);
    let u = &utilities()[0];
    let b = block(u, 1, 200, 2, false, &mut rng);
    let (shifted, got) = (scalar(u, 1, &b, 1), blocked(u, 1, &b));
    let differ = got
        .iter()
        .zip(&shifted)
        .filter(|(a, b)| a.to_bits() != b.to_bits())
        .count();
    assert!(differ > 100, "only {differ} of 200 differ");
}

#[test]
fn three_d_block_values_take_the_scalar_form() {
    let mut rng = ChaCha8Rng::seed_from_u64(163);
    let u = InformationUtility::new(&covs::<3>(), vec![Sensor { p: 0.8 }; 4]).unwrap();
    for others in 1..=3 {
        let b = block(&u, 2, 70, others, true, &mut rng);
        assert_eq!(bits(&blocked(&u, 2, &b)), bits(&scalar(&u, 2, &b, 0)));
    }
}

#[test]
fn the_fast_logarithm_moves_the_values_by_rounding_only() {
    let mut rng = ChaCha8Rng::seed_from_u64(164);
    let us = utilities();
    let (fast, libm) = (&us[0], &us[1]);
    let b = block(fast, 1, 300, 3, false, &mut rng);
    let (a, c) = (blocked(fast, 1, &b), blocked(libm, 1, &b));
    let mut differ = 0;
    for (x, y) in a.iter().zip(&c) {
        // One ulp per logarithm of O(10) nats, summed over at most 8 groups.
        assert!((x - y).abs() <= 1e-14 * (1.0 + y.abs()), "{x} vs {y}");
        differ += usize::from(x.to_bits() != y.to_bits());
    }
    assert!(
        differ > 0,
        "the two logarithms gave the same bits everywhere"
    );
}

#[test]
fn block_looks_equal_the_scalar_looks_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(165);
    let u = &utilities()[1];
    let n = 150;
    let w = u.look_len();
    let col = |rng: &mut ChaCha8Rng, a: f64| -> Vec<f64> {
        (0..n).map(|_| rng.random_range(-a..a)).collect()
    };
    let (tx, ty, ex, ey) = (
        col(&mut rng, 50.0),
        col(&mut rng, 50.0),
        col(&mut rng, 3.0),
        col(&mut rng, 3.0),
    );
    let p = SVector::<f64, 2>::new(30.0, -70.0);
    for (drone, noisy) in [(0, true), (2, false), (7, true)] {
        let mut got = vec![0.0; n * w];
        let noise: [&[f64]; 2] = [&ex, &ey];
        u.looks_into(drone, &p, &[&tx, &ty], noisy.then_some(&noise), &mut got);
        let mut want = vec![0.0; n * w];
        for s in 0..n {
            let at = if noisy {
                SVector::<f64, 2>::new(p[0] + ex[s], p[1] + ey[s])
            } else {
                p
            };
            let target = SVector::<f64, 2>::new(tx[s], ty[s]);
            u.look(drone, &at, &target, &mut want[s * w..(s + 1) * w]);
        }
        assert_eq!(bits(&got), bits(&want), "drone {drone}");
    }
}

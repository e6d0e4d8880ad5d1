//! Evaluating a strategy allocates nothing once the evaluator exists.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use nalgebra::{Matrix2, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Discount, Edge, Evaluator, InformationUtility,
    Kernel, RadiusTiers, Scenarios, Strategy, TierSettings, Utility,
};

#[test]
fn expected_utility_and_paired_difference_allocate_nothing_per_evaluation() {
    // The counter sees allocations (so the assertions below can fail).
    let probe = allocation_counter::measure(|| {
        std::hint::black_box(vec![0u8; 64]);
    });
    assert!(probe.count_total >= 1);

    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (m, h, n) = (5, 8, 500);
    let paths: Vec<Vec<Vector2<f64>>> = (0..n)
        .map(|s| {
            (0..h)
                .map(|k| Vector2::new(k as f64 * 3.0, s as f64 * 0.1))
                .collect()
        })
        .collect();
    let scenarios = Scenarios::from_paths(h, &paths)
        .unwrap()
        .with_random_walk_drone_noise(m, 1.0, &mut rng)
        .unwrap();
    let a: Vec<_> = (0..m * h).map(|i| Vector2::new(i as f64, 2.0)).collect();
    let b: Vec<_> = (0..m * h).map(|i| Vector2::new(i as f64, -2.0)).collect();
    let (a, b) = (Strategy::new(&a, h).unwrap(), Strategy::new(&b, h).unwrap());
    let soft = Edge::logistic(2.0).unwrap();
    let utilities: Vec<Box<dyn Utility<2>>> = vec![
        Box::new(ClosestDrone::new(Kernel::default())),
        Box::new(RadiusTiers::new(Kernel::cauchy(20.0).unwrap(), TierSettings::default()).unwrap()),
        Box::new(
            RadiusTiers::new(
                Kernel::default(),
                TierSettings {
                    edge: soft,
                    ..TierSettings::default()
                },
            )
            .unwrap(),
        ),
        Box::new(AreaSurveillance::new(Kernel::default(), AreaSettings::default()).unwrap()),
        // The information utility's planar closed form (5 drones that always see: the
        // enumeration beyond the subset table of up to 4; the table is on the stack).
        Box::new(
            InformationUtility::new(
                &vec![Matrix2::new(90.0, 5.0, 5.0, 70.0); h],
                vec![
                    |d: &Vector2<f64>, t: &Vector2<f64>| {
                        let s = 1.0 + (t - d).norm_squared() / 1e4;
                        (0.7, Matrix2::identity() * (s * s + 1.0))
                    };
                    m
                ],
            )
            .unwrap(),
        ),
    ];
    let mut eval = Evaluator::new(&scenarios);
    let mut out = vec![0.0; n];
    for u in &utilities {
        let info = allocation_counter::measure(|| {
            for _ in 0..10 {
                std::hint::black_box(eval.expected(u.as_ref(), &a, Discount::NONE).unwrap());
                std::hint::black_box(eval.mean(u.as_ref(), &a, Discount::NONE).unwrap());
                std::hint::black_box(
                    eval.paired_difference(u.as_ref(), &a, &b, Discount::new(0.9).unwrap())
                        .unwrap(),
                );
                eval.values_into(u.as_ref(), &b, Discount::NONE, &mut out)
                    .unwrap();
            }
        });
        assert_eq!(info.count_total, 0);
    }
}

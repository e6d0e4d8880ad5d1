//! The library's filter paths give the hand-written baseline's results to 1e-12
//! relative, so the benches compare equal work.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

use benches::baseline::{self, Model};
use nalgebra::{Matrix2, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Gaussian, KalmanFilter, LinearGaussian, position_observation, simulate,
};

/// Same algorithm, operations in another order: rounding only, relative to the largest
/// entry of the quantity.
const FAST_PATH_REL: f64 = 1e-12;

fn rel_close(a: &[f64], b: &[f64]) -> bool {
    let scale = a.iter().chain(b).fold(1e-300f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= FAST_PATH_REL * scale)
}

#[test]
fn general_and_structured_paths_equal_the_hand_written_baseline() {
    for (g, q, r, dt) in [
        (0.1, 0.5, 16.0, 1.0),
        (0.0, 2.0, 1.0, 0.5),
        (0.3, 0.01, 100.0, 2.0),
    ] {
        let target = ContinuousModel::viscous(g, q).unwrap();
        let structured = LinearGaussian::from_continuous(
            &target,
            dt,
            position_observation().unwrap(),
            Matrix2::identity() * r,
        )
        .unwrap();
        assert!(structured.observation_is_selection() && structured.transition_is_kinematic());
        let general = structured.clone().without_structure();
        let base = Model {
            t: *structured.transition(),
            q: *structured.process_cov(),
            c: *structured.observation(),
            r: *structured.obs_cov(),
        };
        let prior = Gaussian::new(
            Vector4::new(1.0, 2.0, 0.5, -0.5),
            Matrix4::identity() * 50.0,
        )
        .unwrap();
        let sim = simulate(
            &&structured,
            &prior,
            300,
            &mut ChaCha8Rng::seed_from_u64(17),
        )
        .unwrap();
        let (mut m, mut p) = (prior.mean, prior.cov);
        let a = KalmanFilter::new(&structured)
            .filter(&prior, &sim.fixes)
            .unwrap();
        let b = KalmanFilter::new(&general)
            .filter(&prior, &sim.fixes)
            .unwrap();
        for (k, fix) in sim.fixes.iter().enumerate() {
            (m, p) = baseline::joseph_step(&base, &m, &p, fix.value()).unwrap();
            for out in [&a, &b] {
                assert!(
                    rel_close(out.filtered[k].mean.as_slice(), m.as_slice()),
                    "mean at {k}"
                );
                assert!(
                    rel_close(out.filtered[k].cov.as_slice(), p.as_slice()),
                    "cov at {k}"
                );
            }
        }
        // The smoother's backward step equals the baseline's stable form.
        let kf = KalmanFilter::new(&structured);
        let s = kf.smooth(&a).unwrap();
        for k in (1..300).rev() {
            let (ms, ps) = baseline::rts_step(
                &base,
                &a.filtered[k - 1].mean,
                &a.filtered[k - 1].cov,
                &a.predicted[k].mean,
                &a.predicted[k].cov,
                &s.states[k + 1].mean,
                &s.states[k + 1].cov,
            )
            .unwrap();
            assert!(
                rel_close(s.states[k].mean.as_slice(), ms.as_slice()),
                "smoothed mean at {k}"
            );
            assert!(
                rel_close(s.states[k].cov.as_slice(), ps.as_slice()),
                "smoothed cov at {k}"
            );
        }
    }
}

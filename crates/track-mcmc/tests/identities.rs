//! Deterministic identities of the samplers' precomputed factors, as properties over
//! random models: the FFBS backward steps reproduce the RTS smoother, and the
//! single-site full conditionals equal the dense joint Gaussian's conditionals.

// Test helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use nalgebra::{DMatrix, DVector, Matrix2, Matrix4, SMatrix, Vector4};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Fix, Gaussian, KalmanFilter, LinearGaussian, PaperModel, position_observation,
    simulate,
};
use track_mcmc::{BlockedGibbs, Sampler, SingleSiteGibbs, StateSpace};

mod tolerance {
    /// The backward recursion and the RTS smoother (Joseph-like form) compute the same
    /// smoothed moments by different orders of 4x4 operations on well-conditioned
    /// matrices: rounding stays far below 1e-8 relative to the largest entry.
    pub const RECURSION_REL: f64 = 1e-8;
    /// The dense oracle inverts a `4 x 4` block of a joint precision whose entries span
    /// the ratio of prior, process and radar variances (up to about 1e4): 1e-7 relative.
    pub const DENSE_REL: f64 = 1e-7;
}

fn model(g: f64, q: f64, dt: f64, r: f64) -> PaperModel {
    let target = ContinuousModel::viscous(g, q).unwrap();
    LinearGaussian::from_continuous(
        &target,
        dt,
        position_observation().unwrap(),
        Matrix2::identity() * r,
    )
    .unwrap()
}

fn gap(fixes: &mut [Fix<f64, 2>], pattern: u32) {
    for (i, f) in fixes.iter_mut().enumerate() {
        match (pattern >> (2 * (i % 16))) & 3 {
            0 => *f = Fix::missing(),
            1 => *f = Fix::partial([f.get(0), None]),
            2 => *f = Fix::partial([None, f.get(1)]),
            _ => {}
        }
    }
}

fn rel_close<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
) -> bool {
    let scale = a.amax().max(b.amax()).max(1.0);
    (a - b).amax() <= tol * scale
}

fn prior(p: f64, v: f64) -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(1.0, -2.0, 2.0, 1.0),
        Matrix4::from_diagonal(&Vector4::new(p, p, v, v)),
    )
    .unwrap()
}

proptest! {

    #![proptest_config(ProptestConfig {
        cases: 48,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x73619629),
        ..ProptestConfig::default()
    })]

    #[test]
    fn backward_steps_reproduce_the_rts_smoother(
        g in 0.0f64..0.5, q in 0.01f64..5.0, dt in 0.2f64..3.0, r in 0.5f64..100.0,
        p0 in 0.5f64..100.0, n in 1usize..15, pattern in any::<u32>(), seed in 0u64..100,
        singular in any::<bool>(),
    ) {
        let mut m = model(g, q, dt, r);
        if singular {
            // Noise on the velocities only.
            let mut qd = *m.process_cov();
            for i in 0..4 { for j in 0..4 { if i < 2 || j < 2 { qd[(i, j)] = 0.0; } } }
            m = LinearGaussian::from_matrices(*m.transition(), qd, *m.observation(), *m.obs_cov()).unwrap();
        }
        let pr = prior(p0, 4.0);
        let mut sim = simulate(&&m, &pr, n, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        gap(&mut sim.fixes, pattern);
        let kf = KalmanFilter::new(&m);
        let smoothed = kf.smooth(&kf.filter(&pr, &sim.fixes).unwrap()).unwrap();
        let s = BlockedGibbs::new(StateSpace::new(m.clone(), pr, sim.fixes).unwrap()).unwrap();
        let last = s.backward_step(n).unwrap();
        let mut mean = last.offset;
        let mut cov = last.sqrt * last.sqrt.transpose();
        prop_assert!(s.backward_step(n + 1).is_none());
        for k in (0..=n).rev() {
            if k < n {
                let b = s.backward_step(k).unwrap();
                mean = b.offset + b.gain * mean;
                cov = b.sqrt * b.sqrt.transpose() + b.gain * cov * b.gain.transpose();
            }
            let exact = &smoothed.states[k];
            prop_assert!(rel_close(&mean, &exact.mean, tolerance::RECURSION_REL), "mean at {}", k);
            prop_assert!(rel_close(&cov, &exact.cov, tolerance::RECURSION_REL), "cov at {}", k);
        }
    }

    #[test]
    fn single_site_full_conditionals_equal_the_dense_joint_conditionals(
        g in 0.0f64..0.5, q in 0.05f64..5.0, dt in 0.3f64..2.0, r in 1.0f64..50.0,
        p0 in 1.0f64..50.0, n in 1usize..8, pattern in any::<u32>(), seed in 0u64..100,
    ) {
        let m = model(g, q, dt, r);
        let pr = prior(p0, 4.0);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut sim = simulate(&&m, &pr, n, &mut rng).unwrap();
        gap(&mut sim.fixes, pattern);
        let mut s = SingleSiteGibbs::with_prior_start(StateSpace::new(m.clone(), pr, sim.fixes.clone()).unwrap(), &mut rng).unwrap();
        s.step(&mut rng).unwrap();
        let path = s.path().to_vec();

        // The dense joint precision J and linear term h of x_{0:n} given y_{1:n}.
        let d = 4 * (n + 1);
        let mut j = DMatrix::<f64>::zeros(d, d);
        let mut h = DVector::<f64>::zeros(d);
        let add = |j: &mut DMatrix<f64>, a: usize, b: usize, blk: &Matrix4<f64>| {
            for r in 0..4 { for c in 0..4 { j[(4 * a + r, 4 * b + c)] += blk[(r, c)]; } }
        };
        let p0i = pr.cov.try_inverse().unwrap();
        add(&mut j, 0, 0, &p0i);
        let h0 = p0i * pr.mean;
        for r in 0..4 { h[r] += h0[r]; }
        let qi = m.process_cov().try_inverse().unwrap();
        let t = *m.transition();
        for k in 1..=n {
            add(&mut j, k, k, &qi);
            add(&mut j, k - 1, k - 1, &(t.transpose() * qi * t));
            add(&mut j, k, k - 1, &(-qi * t));
            add(&mut j, k - 1, k, &(-(t.transpose() * qi)));
            let fix = &sim.fixes[k - 1];
            for a in 0..2 {
                if let Some(y) = fix.get(a) {
                    // R is diagonal here: each observed component adds 1/r at its position.
                    j[(4 * k + a, 4 * k + a)] += 1.0 / r;
                    h[4 * k + a] += y / r;
                }
            }
        }
        for k in 0..=n {
            let jkk = j.view((4 * k, 4 * k), (4, 4)).into_owned();
            let mut rhs = DVector::from_fn(4, |r, _| h[4 * k + r]);
            for (other, xo) in path.iter().enumerate() {
                if other != k {
                    let blk = j.view((4 * k, 4 * other), (4, 4));
                    let x = DVector::from_fn(4, |r, _| xo[r]);
                    rhs -= blk * x;
                }
            }
            let cov = jkk.clone().try_inverse().unwrap();
            let mean = &cov * rhs;
            let fc = s.full_conditional(k).unwrap();
            let dense_cov = Matrix4::from_fn(|r, c| cov[(r, c)]);
            let dense_mean = Vector4::from_fn(|r, _| mean[r]);
            prop_assert!(rel_close(&fc.cov, &dense_cov, tolerance::DENSE_REL), "cov at {}", k);
            prop_assert!(rel_close(&fc.mean, &dense_mean, tolerance::DENSE_REL), "mean at {}: {} vs {}", k, fc.mean, dense_mean);
        }
        prop_assert!(s.full_conditional(n + 1).is_none());
    }
}

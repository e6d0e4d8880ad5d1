//! Shared test helpers: tolerances and brute-force oracles.
#![allow(dead_code)]

pub mod tolerance {
    //! Every tolerance of the crate's tests, each with when it applies.

    /// The vectorised engine against the per-scenario `mission` loop: the same formula
    /// summed in another order (weights applied per term or per step), a few ulps per
    /// step on values of order 1 over at most 30 steps.
    pub const ENGINE_VS_LOOP: f64 = 1e-12;

    /// A utility against its formula written out by hand in the test (a few rounding
    /// steps on values of order 1, the kernel's exp within 4 ulps).
    pub const FORMULA: f64 = 1e-13;

    /// The same utility with its drones in another order: sums of at most 8 terms of order
    /// 1 (and a minimum, which is exact) rounded in another order.
    pub const REORDER: f64 = 1e-13;

    /// A hard count's jump measured across `r (1 ± 1e-9)` (relative steps on radii up to
    /// 1e3 m): the kernel moves by less than 1e-8 over the step and a count by exactly 0
    /// or 1, so the measured jump is the tier weight to within this.
    pub const JUMP: f64 = 1e-7;

    /// The rounding slack added to an analytic error bound (the logistic-to-hard bound
    /// `Σ w m e^{-margin/w}`): the utilities are sums of a few terms of order 1, rounded
    /// to ~1e-15 each.
    pub const BOUND_SLACK: f64 = 1e-12;

    /// A standard error or a variance identity recomputed by another formula (the
    /// engine's two-pass estimate against the oracle's, `Var(a - b)` against `Var a +
    /// Var b - 2 ρ sd_a sd_b`): square roots and differences of sums of 1e3 squares of
    /// values of order 1, whose cancellation costs up to ~1e-12 relative; 1e-9 is safe.
    pub const SECOND_MOMENTS: f64 = 1e-9;

    /// A textbook closed form (Rayleigh, Maxwell, erf, the Gaussian kernel at a point
    /// mass) against the library's value for arguments of order 1: a handful of
    /// operations, each within an ulp, on values of order 1.
    pub const TEXTBOOK: f64 = 1e-14;

    /// The information utility (2 x 2 information form, Cholesky log-determinants)
    /// against the brute-force full-state recursion (4 x 4 textbook Kalman updates with
    /// explicit inverses, one per detected drone): gains of order 1 nat computed from
    /// covariances of condition number below 1e3, so rounding of ~1e-13 relative;
    /// 1e-10 absolute leaves a margin of 1000.
    pub const INFORMATION_ORACLE: f64 = 1e-10;

    /// A hand-computed mean, standard deviation or standard error of four small
    /// integers: exact up to the final square root and division.
    pub const EXACT_STATISTICS: f64 = 1e-15;

    /// The identity `mean(a - b) = mean(a) - mean(b)` on 1e3 values of order 1: two
    /// different summation orders, ~1e-13 relative.
    pub const MEAN_IDENTITY: f64 = 1e-12;

    /// A logistic count far outside its radius: `σ((r - d)/w) <= e^{-(d - r)/w}`; the
    /// test's case (`d - r = 178 m`, `w <= 10 m`) bounds it by `e^{-17.8} < 2e-8`.
    pub const LOGISTIC_FAR_TAIL: f64 = 2e-8;

    /// The 1-D limit `Φ(g) - φ(g)/(2ρ)` of the disc probability at `ρ = r/σ = 100`,
    /// `g = 0`: the next term of the curvature expansion vanishes at `g = 0`, the one after
    /// is `O(ρ^-3) = 1e-6`.
    pub const ONE_D_LIMIT_AT_100: f64 = 1e-5;

    /// Rotation and translation invariance: rotating positions of size up to 1e3 m
    /// perturbs squared distances by ~1e-10 m² relative to 1e6 m², so a smooth utility
    /// moves by less than this (kernels with ℓ >= 1 m).
    pub const INVARIANCE: f64 = 1e-8;

    /// A closed-form probability against another closed form or a reference value
    /// (trapezoidal quadrature, the noncentral chi-square series, mpmath): each accurate
    /// to a few 1e-15 absolute, with erf and erfc good to an ulp.
    pub const CLOSED_FORMS: f64 = 1e-13;

    /// A closed-form probability against an independent high-resolution quadrature in the
    /// test (a chord integral, a Gaussian-weighted trapezoidal rule): the closed form
    /// stops at a change of `1e-14 + 1e-12 P` and the oracle sums a few thousand terms
    /// of order 1e-3, so both are good to ~1e-13; `1e-11` leaves room for erfc's ulps at
    /// arguments of several units and for the curvature expansion's `O(ρ^-3)` remainder.
    pub const INDEPENDENT_QUADRATURE: f64 = 1e-11;

    /// Monte Carlo against a closed form: the two-sided z-bound with a Bonferroni
    /// correction for k comparisons at a family-wise 1e-3 is Φ⁻¹(1 - 5e-4 / k), 3.29 for
    /// k = 1 and 3.89 for k = 10; 4.5 (two-sided p = 6.8e-6 per comparison, a family-wise
    /// 6.8e-5 for k = 10) covers every test with up to 10 comparisons.
    pub const MC_Z: f64 = 4.5;
}

/// The upper quantile of a Poisson count: the smallest `k` with `P(X > k) <= alpha` for
/// `X ~ Poisson(mean)`. The number of misses of a near-certain event in `n` draws is
/// binomial with a tiny rate, which this Poisson law bounds from above.
pub fn poisson_quantile(mean: f64, alpha: f64) -> usize {
    let mut pmf = (-mean).exp();
    let mut cdf = pmf;
    let mut k = 0;
    while 1.0 - cdf > alpha {
        k += 1;
        pmf *= mean / k as f64;
        cdf += pmf;
    }
    k
}

pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

pub mod fixtures {
    //! The scenario, strategy and utility set shared by the engine tests.

    use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
    use track_core::{ContinuousModel, Forecast, Gaussian, KalmanFilter, LinearGaussian};
    use utility::{
        AreaSettings, AreaSurveillance, ClosestDrone, Edge, Kernel, Position, RadiusTiers,
        TierSettings, Utility,
    };

    /// The forecast of a viscous target now at the origin moving at (5, 2) m/s, `horizon`
    /// one-second steps ahead.
    pub fn forecast(horizon: usize) -> Forecast<f64, 4> {
        let target = ContinuousModel::viscous(0.1, 0.5).unwrap();
        let c = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let model =
            LinearGaussian::from_continuous(&target, 1.0, c, Matrix2::identity() * 16.0).unwrap();
        let now =
            Gaussian::new(Vector4::new(0.0, 0.0, 5.0, 2.0), Matrix4::identity() * 25.0).unwrap();
        KalmanFilter::new(&model).forecast(&now, horizon).unwrap()
    }

    /// Drones on a circle of radius 40 m around the forecast mean, then closing in.
    pub fn strategy_positions(
        drones: usize,
        horizon: usize,
        radius: f64,
        phase: f64,
    ) -> Vec<Vector2<f64>> {
        let mut p = vec![];
        for h in 0..horizon {
            for j in 0..drones {
                let a = phase + std::f64::consts::TAU * j as f64 / drones as f64;
                let r = radius * (1.0 - 0.1 * h as f64);
                p.push(
                    Vector2::new(5.0 * (h + 1) as f64, 2.0 * (h + 1) as f64)
                        + Vector2::new(a.cos(), a.sin()) * r,
                );
            }
        }
        p
    }

    /// A utility that keeps the provided per-scenario `accumulate`.
    pub struct Scalar<U>(pub U);
    impl<const D: usize, U: Utility<D>> Utility<D> for Scalar<U> {
        fn instantaneous(&self, target: &Position<D>, drones: &[Position<D>]) -> f64 {
            self.0.instantaneous(target, drones)
        }
    }

    pub fn utilities<const D: usize>() -> Vec<Box<dyn Utility<D>>> {
        let soft = Edge::logistic(3.0).unwrap();
        let tiers = TierSettings {
            inner_radius: 15.0,
            outer_radius: 45.0,
            outer_cap: 2,
            ..TierSettings::default()
        };
        let area = AreaSettings {
            close_radius: 10.0,
            standoff_radius: 40.0,
            band_half_width: 15.0,
            ..AreaSettings::default()
        };
        vec![
            Box::new(ClosestDrone::new(Kernel::gaussian(20.0).unwrap())),
            Box::new(ClosestDrone::new(Kernel::cauchy(20.0).unwrap())),
            Box::new(ClosestDrone::new(Kernel::exponential(20.0).unwrap())),
            Box::new(RadiusTiers::new(Kernel::default(), tiers).unwrap()),
            Box::new(
                RadiusTiers::new(
                    Kernel::default(),
                    TierSettings {
                        edge: soft,
                        ..tiers
                    },
                )
                .unwrap(),
            ),
            Box::new(AreaSurveillance::new(Kernel::cauchy(20.0).unwrap(), area).unwrap()),
            Box::new(
                AreaSurveillance::new(Kernel::default(), AreaSettings { edge: soft, ..area })
                    .unwrap(),
            ),
            Box::new(Scalar(RadiusTiers::new(Kernel::default(), tiers).unwrap())),
        ]
    }
}

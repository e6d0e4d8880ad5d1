//! Issue 17, session F: the structured EKF and UKF updates (`src/hot/nonlinear.rs`, taken
//! when the observation declares `Observation::leading_states() < S`, as `RangeBearing`
//! does) against the oracle: the general updates of the same filters on the same radar
//! behind a wrapper that declares nothing (`Plain`, which forwards `measure`, `jacobian`,
//! `measure_around`, `noise_cov` and `angular`: the code path of every nonlinear step
//! before this session; not `measure_and_mean_around`, so the oracle's circular mean is
//! the polynomial `weighted_mean`, the structured one `RangeBearing`'s rotations). Random radar positions, states at 5 m to 5 km, covariances,
//! sigma-point settings (one with a negative centre weight), fixes with lost components
//! and bearings across the ±π cut; predicted beliefs from the kinematic dynamics. The
//! independent reference (filterpy, `tests/nonlinear_reference.rs`) runs on the
//! structured paths since this session and still passes at its tolerance.
//!
//! Also: the lean steps are the full steps' posteriors bit for bit with the same errors;
//! the UKF's prediction is the Kalman filter's bit for bit (the dynamics are linear).
//!
//! Negative controls: an observation that reads the velocities too but claims to read
//! only the positions makes the structured paths drop the velocity columns' terms (the
//! sigma points along the Cholesky factor's velocity columns, their cross-covariance and
//! their share of `S`; the Jacobian's velocity columns); the comparison catches it by
//! orders of magnitude. An independent 5-point UKF written here from the equations
//! matches the general one, and the same with the cross-covariance's velocity rows
//! dropped is caught.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod common;

use std::f64::consts::PI;

use common::tolerance::STRUCTURED_NONLINEAR_REL;
use nalgebra::{Matrix2, Matrix4, SMatrix, SVector, Vector2, Vector4};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Fix, Gaussian, Iterations, KalmanFilter, LinearGaussian, Linearisation,
    NonlinearFilter, Observation, RangeBearing, Result, SigmaPoints, Update, sigma_points_of,
    wrap_angle,
};

/// The radar behind a wrapper that declares no structure: the general updates.
struct Plain(RangeBearing<f64>);

impl Observation<f64, 4, 2> for Plain {
    fn measure(&self, x: &SVector<f64, 4>) -> Result<SVector<f64, 2>> {
        self.0.measure(x)
    }
    fn jacobian(&self, x: &SVector<f64, 4>) -> Result<SMatrix<f64, 2, 4>> {
        self.0.jacobian(x)
    }
    fn measure_around(
        &self,
        center: &SVector<f64, 4>,
        xs: &[SVector<f64, 4>],
        ys: &mut [SVector<f64, 2>],
    ) -> Result<SVector<f64, 2>> {
        self.0.measure_around(center, xs, ys)
    }
    fn noise_cov(&self) -> &SMatrix<f64, 2, 2> {
        Observation::<f64, 4, 2>::noise_cov(&self.0)
    }
    fn angular(&self) -> [bool; 2] {
        [false, true]
    }
}

/// Range and bearing of `p + 0.5 v` (the velocities are read): with `claim` it declares
/// `leading_states() = 2`, wrongly, so the structured paths drop the velocity columns'
/// terms (the negative control); without it, the general updates.
struct Mixed {
    radar: RangeBearing<f64>,
    claim: bool,
}

impl Mixed {
    fn shifted(x: &SVector<f64, 4>) -> SVector<f64, 4> {
        Vector4::new(x[0] + 0.5 * x[2], x[1] + 0.5 * x[3], x[2], x[3])
    }
}

impl Observation<f64, 4, 2> for Mixed {
    fn measure(&self, x: &SVector<f64, 4>) -> Result<SVector<f64, 2>> {
        self.radar.measure(&Self::shifted(x))
    }
    fn jacobian(&self, x: &SVector<f64, 4>) -> Result<SMatrix<f64, 2, 4>> {
        let j: SMatrix<f64, 2, 4> = self.radar.jacobian(&Self::shifted(x))?;
        Ok(SMatrix::<f64, 2, 4>::from_fn(|i, l| {
            if l < 2 {
                j[(i, l)]
            } else {
                0.5 * j[(i, l - 2)]
            }
        }))
    }
    fn noise_cov(&self) -> &SMatrix<f64, 2, 2> {
        Observation::<f64, 4, 2>::noise_cov(&self.radar)
    }
    fn angular(&self) -> [bool; 2] {
        [false, true]
    }
    fn leading_states(&self) -> usize {
        if self.claim { 2 } else { 4 }
    }
}

/// One random case: the dynamics (uniform motion, random `q` and `dt`), a radar, the
/// belief before the step, the fix and the sigma points.
struct Case {
    model: LinearGaussian<f64, 4, 2>,
    radar: RangeBearing<f64>,
    state: Gaussian<f64, 4>,
    fix: Fix<f64, 2>,
    points: SigmaPoints<f64>,
}

fn case(rng: &mut ChaCha8Rng) -> Case {
    let q = rng.random_range(0.01..2.0);
    let dt = rng.random_range(0.2..2.0);
    let model: LinearGaussian<f64, 4, 2> =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(q).unwrap(), dt, 5.0)
            .unwrap();
    let radar_at = [
        rng.random_range(-1000.0..1000.0),
        rng.random_range(-1000.0..1000.0),
    ];
    let range: f64 = 10f64.powf(rng.random_range(1.0..3.7));
    // A third of the cases just either side of the bearing cut (behind the radar).
    let bearing = match rng.random_range(0..6) {
        0 => PI - rng.random_range(0.0..0.05),
        1 => -PI + rng.random_range(0.0..0.05),
        _ => rng.random_range(-PI..PI),
    };
    let radar = RangeBearing::new(
        radar_at,
        rng.random_range(0.5..20.0),
        rng.random_range(1e-3..0.05),
    )
    .unwrap();
    let mean = Vector4::new(
        radar_at[0] + range * bearing.cos(),
        radar_at[1] + range * bearing.sin(),
        rng.random_range(-20.0..20.0),
        rng.random_range(-20.0..20.0),
    );
    // Position spread up to a twentieth of the range (the sigma points stay off the
    // radar), velocities up to a few m/s, random correlations.
    let sd = range * rng.random_range(0.002..0.05);
    let a = Matrix4::from_fn(|i, _| {
        rng.random_range(-1.0..1.0)
            * if i < 2 {
                sd
            } else {
                rng.random_range(0.1..3.0)
            }
    });
    let cov = a * a.transpose() + Matrix4::from_diagonal(&Vector4::new(0.01, 0.01, 0.01, 0.01));
    let state = Gaussian::new(mean, (cov + cov.transpose()) * 0.5).unwrap();
    let y = Vector2::new(
        range + rng.random_range(-10.0..10.0),
        wrap_angle(bearing + rng.random_range(-0.05..0.05)),
    );
    let fix = match rng.random_range(0..8) {
        0 => Fix::partial([None, Some(y[1])]),
        1 => Fix::partial([Some(y[0]), None]),
        2 => Fix::missing(),
        _ => Fix::full(y),
    };
    let points = match rng.random_range(0..4) {
        0 => SigmaPoints {
            alpha: 0.3,
            beta: 2.0,
            kappa: 0.0,
        },
        1 => SigmaPoints {
            alpha: 0.5,
            beta: 2.0,
            kappa: 1.0,
        },
        _ => SigmaPoints::default(),
    };
    Case {
        model,
        radar,
        state,
        fix,
        points,
    }
}

fn rel(a: f64, b: f64, scale: f64) -> f64 {
    let d = (a - b).abs() / scale.max(1.0);
    if d.is_nan() { f64::INFINITY } else { d }
}

/// The worst relative difference of two updates from the predicted belief `pred`, each
/// quantity relative to the scale its rounding has: the means and covariances to the
/// predicted belief's largest entries (the posterior covariance is far smaller where the
/// fix is accurate, and cancels from `P⁻`), the innovation to the measurement's (`ŷ`, a
/// weighted sum of measurements, rounds by ulps of `|y|`; `y ⊖ ŷ` is much smaller), `S`,
/// the NIS and the log-likelihood term to their own (or 1).
fn update_diff(
    a: &Update<f64, 4, 2>,
    b: &Update<f64, 4, 2>,
    pred: &Gaussian<f64, 4>,
    y_scale: f64,
) -> f64 {
    assert_eq!(a.observed, b.observed);
    [
        rel(
            (a.posterior.mean - b.posterior.mean).amax(),
            0.0,
            pred.mean.amax(),
        ),
        rel(
            (a.posterior.cov - b.posterior.cov).amax(),
            0.0,
            pred.cov.amax(),
        ),
        rel((a.innovation - b.innovation).amax(), 0.0, y_scale),
        rel(
            (a.innovation_cov - b.innovation_cov).amax(),
            0.0,
            b.innovation_cov.amax(),
        ),
        rel(a.nis, b.nis, b.nis.abs()),
        rel(a.log_likelihood, b.log_likelihood, b.log_likelihood.abs()),
    ]
    .into_iter()
    .fold(0.0, f64::max)
}

fn methods(points: SigmaPoints<f64>) -> [(&'static str, Linearisation<f64>); 3] {
    [
        ("ekf", Linearisation::Extended),
        ("iekf", Linearisation::Iterated(Iterations::default())),
        ("ukf", Linearisation::Unscented(points)),
    ]
}

/// The worst difference of `step` between observations `a` and `b` (same model, state and
/// fix) per method, and checks of the lean step against the full one for `a`.
fn step_diffs<A: Observation<f64, 4, 2>, B: Observation<f64, 4, 2>>(
    c: &Case,
    a: &A,
    b: &B,
) -> [(&'static str, f64); 3] {
    methods(c.points).map(|(name, lin)| {
        let fa = NonlinearFilter::new(&c.model, a, lin).unwrap();
        let fb = NonlinearFilter::new(&c.model, b, lin).unwrap();
        let ua = fa.step(&c.state, &c.fix).unwrap();
        let ub = fb.step(&c.state, &c.fix).unwrap();
        let pred = fb.predict(&c.state);
        let y_scale = b.measure(&pred.mean).unwrap().amax();
        // The lean step: the same posterior, bit for bit.
        assert_eq!(
            fa.step_lean(&c.state, &c.fix).unwrap(),
            ua.posterior,
            "{name}"
        );
        assert_eq!(ua.posterior.cov, ua.posterior.cov.transpose(), "{name}");
        (name, update_diff(&ua, &ub, &pred, y_scale))
    })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 512,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x61cfa16d),
        ..ProptestConfig::default()
    })]

    /// The structured EKF, IEKF and UKF steps equal the general ones to rounding.
    #[test]
    fn structured_nonlinear_steps_match_the_general_ones(seed in any::<u64>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = case(&mut rng);
        for (name, d) in step_diffs(&c, &c.radar, &Plain(c.radar)) {
            prop_assert!(d <= STRUCTURED_NONLINEAR_REL, "{}: {:e}", name, d);
        }
    }
}

/// The measured worst difference over many fixed seeds, printed (`--nocapture`), and
/// bounded as in the proptest; the EKF's structured products are the general ones with
/// the zero terms left out, in the same order: bit for bit (where the radar does not
/// recast the fix as a position fix, task R).
#[test]
fn structured_nonlinear_worst_difference_is_a_few_ulps() {
    let mut worst = [0.0f64; 3];
    let mut ekf_bitwise = 0;
    let mut recast = 0;
    let n = 2000;
    for seed in 0..n {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = case(&mut rng);
        for (i, (_, d)) in step_diffs(&c, &c.radar, &Plain(c.radar))
            .into_iter()
            .enumerate()
        {
            worst[i] = worst[i].max(d);
        }
        let fa = NonlinearFilter::new(&c.model, &c.radar, Linearisation::Extended).unwrap();
        let plain = Plain(c.radar);
        let fb = NonlinearFilter::new(&c.model, &plain, Linearisation::Extended).unwrap();
        // Task R: a full fix the radar recasts as a fix of the positions
        // (`Observation::position_fix`) takes the linear update instead, equal to the
        // general one to rounding (the proptest's bound; `tests/range_bearing_pseudo.rs`),
        // not bit for bit: those are counted apart.
        let pred = fb.predict(&c.state);
        if c.fix.is_full()
            && Observation::<f64, 4, 2>::position_fix(&c.radar, &pred.mean, c.fix.value())
                .unwrap()
                .is_some()
        {
            recast += 1;
        } else if fa.step(&c.state, &c.fix).unwrap().posterior
            == fb.step(&c.state, &c.fix).unwrap().posterior
        {
            ekf_bitwise += 1;
        }
    }
    println!(
        "worst relative differences: ekf {:e}, iekf {:e}, ukf {:e} ({} units of 2^-53); \
         ekf posteriors bit for bit in {ekf_bitwise} of {} ({recast} recast as position fixes)",
        worst[0],
        worst[1],
        worst[2],
        worst[2] / (f64::EPSILON / 2.0),
        n - recast
    );
    assert!(worst.iter().all(|&w| w <= STRUCTURED_NONLINEAR_REL));
    assert!(recast > 100 && n - recast > 100, "{recast} recast");
    assert_eq!(
        ekf_bitwise,
        n - recast,
        "the structured EKF is not the general one bit for bit"
    );
}

/// Negative control: an observation reading the velocities that claims to read only the
/// positions (`Mixed { claim: true }`) makes the structured updates drop the velocity
/// columns' terms; against the general updates of the same `h` the comparison fails by
/// orders of magnitude for every seed, every method.
#[test]
fn structured_comparison_rejects_dropped_velocity_columns() {
    let mut least = f64::INFINITY;
    for seed in 0..64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut c = case(&mut rng);
        // Every fix full: a wholly lost one has nothing to drop.
        if !c.fix.is_full() {
            c.fix = Fix::full(Observation::<f64, 4, 2>::measure(&c.radar, &c.state.mean).unwrap());
        }
        let claimed = Mixed {
            radar: c.radar,
            claim: true,
        };
        let honest = Mixed {
            radar: c.radar,
            claim: false,
        };
        for (name, d) in step_diffs(&c, &claimed, &honest) {
            assert!(
                d > 1e3 * STRUCTURED_NONLINEAR_REL,
                "seed {seed}, {name}: {d:e} not told apart"
            );
            least = least.min(d);
        }
    }
    println!("least difference of the wrong claim: {least:e}");
}

/// An independent 5-point UKF update written from the equations (no library sums): `h`
/// at the centre and along the first two Cholesky columns, the other two columns'
/// points folded into the centre's weight, the cross-covariance from the first two
/// columns (`drop_velocity_rows`: its velocity rows zeroed, the deliberately wrong
/// variant). Returns the posterior.
fn five_point_ukf(
    radar: &RangeBearing<f64>,
    points: &SigmaPoints<f64>,
    prior: &Gaussian<f64, 4>,
    y: &Vector2<f64>,
    drop_velocity_rows: bool,
) -> Gaussian<f64, 4> {
    let (all, w) = sigma_points_of(prior, points).unwrap();
    // all = [centre, m + σL_0..3, m - σL_0..3]: the velocity columns' points measure the
    // centre's h exactly (their positions are the mean's).
    for j in [2, 3] {
        assert_eq!(all[1 + j][0], prior.mean[0]);
        assert_eq!(all[1 + j][1], prior.mean[1]);
        assert_eq!(all[5 + j][0], prior.mean[0]);
    }
    let h = |x: &Vector4<f64>| Observation::<f64, 4, 2>::measure(radar, x).unwrap();
    let used = [all[1], all[2], all[5], all[6]];
    let y0 = h(&all[0]);
    let ys: Vec<Vector2<f64>> = used.iter().map(h).collect();
    let w0 = w.mean0 + 4.0 * w.other;
    let c0 = w.cov0 + 4.0 * w.other;
    // Mean: range arithmetic, bearing circular (atan2 of the weighted sines and cosines).
    let mut r_hat = w0 * y0[0];
    let (mut sn, mut cs) = (w0 * y0[1].sin(), w0 * y0[1].cos());
    for p in &ys {
        r_hat += w.other * p[0];
        sn += w.other * p[1].sin();
        cs += w.other * p[1].cos();
    }
    let y_hat = Vector2::new(r_hat, sn.atan2(cs));
    let res = |a: &Vector2<f64>| Vector2::new(a[0] - y_hat[0], wrap_angle(a[1] - y_hat[1]));
    let d0 = res(&y0);
    let mut s = c0 * d0 * d0.transpose() + Observation::<f64, 4, 2>::noise_cov(radar);
    let mut cross = SMatrix::<f64, 4, 2>::zeros();
    for (x, p) in used.iter().zip(&ys) {
        let d = res(p);
        s += w.other * d * d.transpose();
        cross += w.other * (x - prior.mean) * d.transpose();
    }
    if drop_velocity_rows {
        cross.row_mut(2).fill(0.0);
        cross.row_mut(3).fill(0.0);
    }
    let s_inv = s.try_inverse().unwrap();
    let k = cross * s_inv;
    let nu = res(y);
    Gaussian {
        mean: prior.mean + k * nu,
        cov: prior.cov - k * s * k.transpose(),
    }
}

fn belief_diff(a: &Gaussian<f64, 4>, b: &Gaussian<f64, 4>) -> f64 {
    rel((a.mean - b.mean).amax(), 0.0, b.mean.amax()).max(rel(
        (a.cov - b.cov).amax(),
        0.0,
        b.cov.amax(),
    ))
}

/// The library's general UKF (all nine points) against the 5-point update written
/// above, on full fixes: they agree to rounding (here with an explicit inverse and
/// libm's trigonometry, so a looser 1e-9); with the cross-covariance's velocity rows
/// dropped the same comparison fails for every seed.
#[test]
fn five_point_ukf_matches_the_nine_point_one_and_rejects_dropped_velocity_rows() {
    let mut worst: f64 = 0.0;
    let mut least = f64::INFINITY;
    for seed in 0..200 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = case(&mut rng);
        let y = Observation::<f64, 4, 2>::measure(&c.radar, &c.state.mean).unwrap()
            + Vector2::new(3.0, 0.01);
        let y = Vector2::new(y[0], wrap_angle(y[1]));
        let plain = Plain(c.radar);
        let f = NonlinearFilter::new(&c.model, &plain, Linearisation::Unscented(c.points)).unwrap();
        let general = f.update(&c.state, &Fix::full(y)).unwrap().posterior;
        let five = five_point_ukf(&c.radar, &c.points, &c.state, &y, false);
        let wrong = five_point_ukf(&c.radar, &c.points, &c.state, &y, true);
        worst = worst.max(belief_diff(&five, &general));
        least = least.min(belief_diff(&wrong, &general));
    }
    println!("five-point worst {worst:e}; velocity rows dropped, least {least:e}");
    assert!(worst <= 1e-9, "worst {worst:e}");
    assert!(least > 1e-6, "negative control: {least:e}");
}

/// The UKF's (and EKF's) prediction is the Kalman filter's, bit for bit: the dynamics are
/// linear and the filters call the same kinematic prediction. The unscented transform of
/// the same linear map (what filterpy's UKF does, `tests/nonlinear_reference.rs`) agrees
/// to rounding but not bit for bit: the equality would catch a sigma-point prediction.
#[test]
fn ukf_prediction_is_the_kalman_prediction_bit_for_bit() {
    let mut not_bitwise = 0;
    for seed in 0..100 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = case(&mut rng);
        let kf = KalmanFilter::new(&c.model).predict(&c.state);
        let ukf = NonlinearFilter::new(&c.model, &c.radar, Linearisation::Unscented(c.points))
            .unwrap()
            .predict(&c.state);
        assert_eq!(ukf, kf);
        let (pts, w) = sigma_points_of(&c.state, &c.points).unwrap();
        let t = c.model.transition();
        let moved: Vec<Vector4<f64>> = pts.iter().map(|x| t * x).collect();
        let mut m = moved[0] * w.mean0;
        for x in &moved[1..] {
            m += x * w.other;
        }
        let d0 = moved[0] - m;
        let mut p = d0 * d0.transpose() * w.cov0 + c.model.process_cov();
        for x in &moved[1..] {
            p += (x - m) * (x - m).transpose() * w.other;
        }
        let sigma = Gaussian { mean: m, cov: p };
        assert!(belief_diff(&sigma, &kf) < 1e-9);
        if sigma != kf {
            not_bitwise += 1;
        }
    }
    assert!(not_bitwise > 50, "only {not_bitwise} of 100 differ");
}

/// The lean steps report the full steps' errors: range zero at the centre (a typed
/// error, not NaN), and a fix too far out to condition on.
#[test]
fn lean_steps_report_the_full_steps_errors() {
    let model: LinearGaussian<f64, 4, 2> =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(0.5).unwrap(), 1.0, 5.0)
            .unwrap();
    let radar = RangeBearing::new([10.0, -5.0], 5.0, 0.02).unwrap();
    // Predicted mean exactly on the radar: (10 - 2, -5 + 1) + (2, -1).
    let on_radar = Gaussian::new(
        Vector4::new(8.0, -4.0, 2.0, -1.0),
        Matrix4::from_diagonal(&Vector4::new(4.0, 4.0, 1.0, 1.0)),
    )
    .unwrap();
    let far = Gaussian::new(
        Vector4::new(300.0, 40.0, 2.0, -1.0),
        Matrix4::from_diagonal(&Vector4::new(4.0, 4.0, 1.0, 1.0)),
    )
    .unwrap();
    let fix = Fix::full(Vector2::new(300.0, 0.1));
    let huge = Fix::full(Vector2::new(1e300, 0.1));
    for (_, lin) in methods(SigmaPoints::default()) {
        let f = NonlinearFilter::new(&model, &radar, lin).unwrap();
        for (x, y) in [(&on_radar, &fix), (&far, &huge)] {
            let full = f.step(x, y).unwrap_err();
            let lean = f.step_lean(x, y).unwrap_err();
            assert_eq!(format!("{lean:?}"), format!("{full:?}"));
        }
        let plain = Plain(radar);
        let g = NonlinearFilter::new(&model, &plain, lin).unwrap();
        assert_eq!(
            format!("{:?}", g.step(&on_radar, &fix).unwrap_err()),
            format!("{:?}", f.step(&on_radar, &fix).unwrap_err())
        );
    }
    // A sanity check of the structure the radar declares.
    assert_eq!(Observation::<f64, 4, 2>::leading_states(&radar), 2);
    assert_eq!(Observation::<f64, 4, 2>::leading_states(&&radar), 2);
    let j: SMatrix<f64, 2, 4> = radar.jacobian(&far.mean).unwrap();
    assert_eq!(j.fixed_columns::<2>(2), Matrix2::zeros());
}

//! Issue 14: a small driver for counting the instructions of one filter step under
//! `valgrind --tool=callgrind` (which a loaded machine does not disturb):
//!
//! ```text
//! cargo build -p benches --bin kf_count --profile bench-lto
//! valgrind --tool=callgrind --callgrind-out-file=/dev/null \
//!     target/bench-lto/kf_count <side> <steps>
//! ```
//!
//! Instructions per step of a side = (count at 200 000 steps - count at 100 000) /
//! 100 000, so the setup cancels. The fixes are the 2-D constant-velocity model of
//! `benches/benches/kf_hand.rs` (`q = 0.5`, `R = 25 I`, `dt = 1`, broad prior), its noise
//! from a fixed xorshift stream (this binary has no `rand`). Sides: `hand_joseph`,
//! `hand_struct_cv`, `{lib,sqrt}_{general,paper}_{step,lean}`, and
//! `lib_{general,paper}_{step,lean}_upper` (`CovarianceUpdate::JosephUpper`),
//! `lib_{general,paper}_{step,lean}_short` (`CovarianceUpdate::Standard`, the baseline's
//! short form); `{lib,sqrt}_paper_{step,lean}_joint` (the paper's model with the
//! axis-separable path off, `LinearGaussian::without_axis_split`: the joint structured
//! path) and `{lib,sqrt}_paper_{step,lean}_coupled` (`R` with a correlation of 1e-3
//! between the axes: not separable); the `sqrt_` sides run per axis on the paper's
//! model since task I (`sqrt_paper_*_joint`: the joint square-root path); `setup` only generates the fixes (which also grows with the steps,
//! about 60 instructions per step: subtract it for a side's net count).
//!
//! Issue 17's sides repeat one step from the fixed state of `benches/benches/nonlinear.rs`
//! (the paper's model, a range-bearing radar about 330 m away; the same state every
//! step, so each step costs the same): `one_{paper,general}` (`KalmanFilter::step` with
//! the position fix), `one_{ekf,ukf}` (`NonlinearFilter::step` with the range-bearing
//! fix).
//!
//! Issue 17, session F (`nonlinear_structured` below, same fixed state): `nl_{ekf,ukf}`
//! and `nl_{ekf,ukf}_lean` (`NonlinearFilter::step` / `step_lean` on `RangeBearing`,
//! the structured updates), `nl_{ekf,ukf}_undeclared` (the same radar behind a wrapper
//! that does not declare `leading_states`: the general updates, today's before this
//! session but for the shared range of `measure_with_jacobian`), `nl_{paper,general}`
//! and `nl_{paper,general}_lean` (`KalmanFilter::step` / `step_lean`, the baselines).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use benches::hand_kf::{self, Model, V2};
use nalgebra::{Matrix4, Vector2, Vector4};
use track_core::{
    ContinuousModel, CovarianceUpdate, Fix, Gaussian, KalmanFilter, LinearGaussian, Linearisation,
    NonlinearFilter, RangeBearing, SigmaPoints, SqrtGaussian, SquareRootFilter,
};

/// A uniform draw in (-1, 1) from a xorshift64 state.
fn uniform(s: &mut u64) -> f64 {
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    (*s >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let side = args.get(1).map(String::as_str).unwrap_or("lib_paper_lean");
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let structured =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(0.5).unwrap(), 1.0, 5.0)
            .unwrap();
    let general = structured.clone().without_structure();
    // Issue 14, the axis-separable step: the joint structured path on the same model
    // (`_joint`), and a coupled `R` (correlation 1e-3 between the axes: not separable,
    // `_coupled`).
    let joint = structured.clone().without_axis_split();
    let mut r_coupled = *structured.obs_cov();
    r_coupled[(0, 1)] = 1e-3 * r_coupled[(0, 0)];
    r_coupled[(1, 0)] = r_coupled[(0, 1)];
    let coupled = structured.with_obs_cov(r_coupled).unwrap();
    assert!(structured.axes_separable() && !joint.axes_separable() && !coupled.axes_separable());
    let t = *structured.transition();
    let c = *structured.observation();
    let hand_model = Model {
        T: t,
        Tt: t.transpose(),
        Q: *structured.process_cov(),
        C: c,
        Ct: c.transpose(),
        R: *structured.obs_cov(),
    };
    let prior = Gaussian::new(
        Vector4::zeros(),
        Matrix4::from_diagonal(&Vector4::new(1e4, 1e4, 1e2, 1e2)),
    )
    .unwrap();
    // A target moving at about (3, -2) m/s, fixes with about 5 m of noise per axis
    // (uniform of that variance).
    let mut s = 14u64;
    let zs: Vec<V2> = (0..steps)
        .map(|k| {
            let k = k as f64;
            Vector2::new(
                3.0 * k + 8.66 * uniform(&mut s),
                -2.0 * k + 8.66 * uniform(&mut s),
            )
        })
        .collect();
    let fixes: Vec<Fix<f64, 2>> = zs.iter().map(|z| Fix::full(*z)).collect();
    let model = |name: &str| {
        if name.contains("general") {
            &general
        } else if name.ends_with("_joint") {
            &joint
        } else if name.ends_with("_coupled") {
            &coupled
        } else {
            &structured
        }
    };
    let form = if side.ends_with("_upper") {
        CovarianceUpdate::JosephUpper
    } else if side.ends_with("_short") {
        CovarianceUpdate::Standard
    } else {
        CovarianceUpdate::Joseph
    };
    if side.starts_with("nl_") {
        let out = nonlinear_structured::one_step(side, steps);
        println!("{side} {steps} {out:.6e}");
        return;
    }
    if side.starts_with("one_") {
        let out = one_step(side, steps);
        println!("{side} {steps} {out:.6e}");
        return;
    }
    let out: f64 = match side
        .trim_end_matches("_upper")
        .trim_end_matches("_short")
        .trim_end_matches("_joint")
        .trim_end_matches("_coupled")
    {
        // The fixes alone (their generation grows with `steps` too): subtracted from a
        // side's count, the net instructions of its steps.
        "setup" => black_box(&zs).iter().map(|z| z.sum()).sum::<f64>() + fixes.len() as f64,
        "hand_joseph" | "hand_struct_cv" => hand(side == "hand_joseph", &hand_model, &prior, &zs),
        "lib_general_step" | "lib_paper_step" => lib_step(model(side), form, &prior, &fixes),
        "lib_general_lean" | "lib_paper_lean" => lib_lean(model(side), form, &prior, &fixes),
        "sqrt_general_step" | "sqrt_paper_step" => sqrt_step(model(side), &prior, &fixes),
        "sqrt_general_lean" | "sqrt_paper_lean" => sqrt_lean(model(side), &prior, &fixes),
        other => {
            eprintln!("kf_count: unknown side {other}");
            std::process::exit(2);
        }
    };
    println!("{side} {steps} {out:.6e}");
}

// Each side's loop in a function of its own, out of line (issue 14, session of the
// axis-separable step): inlined into `main` together, every side's code depended on what
// the others inlined (the joint paper step counted 536 to 694 instructions in binaries
// that differed only in other sides and paths).

#[inline(never)]
fn hand(joseph: bool, m: &Model, prior: &Gaussian<f64, 4>, zs: &[V2]) -> f64 {
    let m = black_box(m);
    let (mut x, mut p) = (prior.mean, prior.cov);
    for z in black_box(zs) {
        let ok = if joseph {
            hand_kf::step_joseph(m, &mut x, &mut p, z)
        } else {
            hand_kf::step_struct_cv(m, 1.0, &mut x, &mut p, z)
        };
        assert!(ok);
    }
    x.sum() + p.sum()
}

#[inline(never)]
fn lib_step(
    model: &LinearGaussian<f64, 4, 2>,
    form: CovarianceUpdate,
    prior: &Gaussian<f64, 4>,
    fixes: &[Fix<f64, 2>],
) -> f64 {
    let kf = KalmanFilter::new(black_box(model)).with_covariance_update(form);
    let mut state = *prior;
    let mut ll = 0.0;
    for fix in black_box(fixes) {
        let u = kf.step(&state, fix).unwrap();
        ll += u.log_likelihood;
        state = u.posterior;
    }
    state.mean.sum() + state.cov.sum() + ll
}

#[inline(never)]
fn lib_lean(
    model: &LinearGaussian<f64, 4, 2>,
    form: CovarianceUpdate,
    prior: &Gaussian<f64, 4>,
    fixes: &[Fix<f64, 2>],
) -> f64 {
    let kf = KalmanFilter::new(black_box(model)).with_covariance_update(form);
    let mut state = *prior;
    for fix in black_box(fixes) {
        state = kf.step_lean(&state, fix).unwrap();
    }
    state.mean.sum() + state.cov.sum()
}

/// The square-root `step` (issue 14, task I: out of line like the others, so its count
/// does not move with the other sides).
#[inline(never)]
fn sqrt_step(
    model: &LinearGaussian<f64, 4, 2>,
    prior: &Gaussian<f64, 4>,
    fixes: &[Fix<f64, 2>],
) -> f64 {
    let f = SquareRootFilter::new(black_box(model)).unwrap();
    let mut state = SqrtGaussian::from_gaussian(prior).unwrap();
    let mut ll = 0.0;
    for fix in black_box(fixes) {
        let (st, u) = f.step(&state, fix).unwrap();
        ll += u.log_likelihood;
        state = st;
    }
    let g = state.to_gaussian();
    g.mean.sum() + g.cov.sum() + ll
}

/// The square-root `step_lean`.
#[inline(never)]
fn sqrt_lean(
    model: &LinearGaussian<f64, 4, 2>,
    prior: &Gaussian<f64, 4>,
    fixes: &[Fix<f64, 2>],
) -> f64 {
    let f = SquareRootFilter::new(black_box(model)).unwrap();
    let mut state = SqrtGaussian::from_gaussian(prior).unwrap();
    for fix in black_box(fixes) {
        state = f.step_lean(&state, fix).unwrap();
    }
    let g = state.to_gaussian();
    g.mean.sum() + g.cov.sum()
}

/// Issue 17's sides: `steps` times one step from the same state (as the criterion bench).
fn one_step(side: &str, steps: usize) -> f64 {
    let model = benches::paper::model().unwrap();
    let general = model.clone().without_structure();
    let radar = RangeBearing::new([50.0, -20.0], 5.0, 0.02).unwrap();
    let a = Matrix4::new(
        3.0, 0.0, 0.0, 0.0, 0.4, 2.5, 0.0, 0.0, 0.3, 0.1, 0.8, 0.0, -0.2, 0.4, 0.1, 0.6,
    );
    let x = Gaussian::new(Vector4::new(-250.0, 120.0, 2.0, -8.0), a * a.transpose()).unwrap();
    let linear_fix = Fix::full(Vector2::new(-246.0, 112.0));
    let rb_fix = Fix::full(Vector2::new(330.0, 2.70));
    let mut out = 0.0;
    match side {
        "one_paper" | "one_general" => {
            let kf = KalmanFilter::new(if side == "one_paper" {
                &model
            } else {
                &general
            });
            for _ in 0..steps {
                out += kf
                    .step(black_box(&x), black_box(&linear_fix))
                    .unwrap()
                    .posterior
                    .cov[(0, 0)];
            }
        }
        "one_ekf" | "one_ukf" => {
            let lin = if side == "one_ekf" {
                Linearisation::Extended
            } else {
                Linearisation::Unscented(SigmaPoints::default())
            };
            let f = NonlinearFilter::new(&model, &radar, lin).unwrap();
            for _ in 0..steps {
                out += f
                    .step(black_box(&x), black_box(&rb_fix))
                    .unwrap()
                    .posterior
                    .cov[(0, 0)];
            }
        }
        other => {
            eprintln!("kf_count: unknown side {other}");
            std::process::exit(2);
        }
    }
    out
}

/// Issue 17, session F: the structured EKF/UKF sides (kept apart from the sides above).
mod nonlinear_structured {
    use std::hint::black_box;

    use nalgebra::{Matrix4, SMatrix, SVector, Vector2, Vector4};
    use track_core::{
        Fix, Gaussian, KalmanFilter, Linearisation, NonlinearFilter, Observation, RangeBearing,
        Result, SigmaPoints,
    };

    /// The radar behind a wrapper that does not declare `leading_states` (nor
    /// `measure_with_jacobian`): the nonlinear filters' general updates.
    struct Undeclared(RangeBearing<f64>);

    impl Observation<f64, 4, 2> for Undeclared {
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
            Observation::<f64, 4, 2>::angular(&self.0)
        }
    }

    fn run<O: Observation<f64, 4, 2>>(
        obs: &O,
        lin: Linearisation<f64>,
        lean: bool,
        x: &Gaussian<f64, 4>,
        fix: &Fix<f64, 2>,
        steps: usize,
    ) -> f64 {
        let model = benches::paper::model().unwrap();
        let f = NonlinearFilter::new(&model, obs, lin).unwrap();
        let mut out = 0.0;
        for _ in 0..steps {
            out += if lean {
                f.step_lean(black_box(x), black_box(fix)).unwrap().cov[(0, 0)]
            } else {
                f.step(black_box(x), black_box(fix)).unwrap().posterior.cov[(0, 0)]
            };
        }
        out
    }

    pub(super) fn one_step(side: &str, steps: usize) -> f64 {
        let model = benches::paper::model().unwrap();
        let general = model.clone().without_structure();
        let radar = RangeBearing::new([50.0, -20.0], 5.0, 0.02).unwrap();
        let a = Matrix4::new(
            3.0, 0.0, 0.0, 0.0, 0.4, 2.5, 0.0, 0.0, 0.3, 0.1, 0.8, 0.0, -0.2, 0.4, 0.1, 0.6,
        );
        let x = Gaussian::new(Vector4::new(-250.0, 120.0, 2.0, -8.0), a * a.transpose()).unwrap();
        let linear_fix = Fix::full(Vector2::new(-246.0, 112.0));
        let rb_fix = Fix::full(Vector2::new(330.0, 2.70));
        let ukf = Linearisation::Unscented(SigmaPoints::default());
        let ekf = Linearisation::Extended;
        let lean = side.ends_with("_lean");
        match side.trim_end_matches("_lean") {
            "nl_paper" | "nl_general" => {
                let kf = KalmanFilter::new(if side.starts_with("nl_paper") {
                    &model
                } else {
                    &general
                });
                let mut out = 0.0;
                for _ in 0..steps {
                    out += if lean {
                        kf.step_lean(black_box(&x), black_box(&linear_fix))
                            .unwrap()
                            .cov[(0, 0)]
                    } else {
                        kf.step(black_box(&x), black_box(&linear_fix))
                            .unwrap()
                            .posterior
                            .cov[(0, 0)]
                    };
                }
                out
            }
            "nl_ekf" => run(&radar, ekf, lean, &x, &rb_fix, steps),
            "nl_ukf" => run(&radar, ukf, lean, &x, &rb_fix, steps),
            "nl_ekf_undeclared" => run(&Undeclared(radar), ekf, lean, &x, &rb_fix, steps),
            "nl_ukf_undeclared" => run(&Undeclared(radar), ukf, lean, &x, &rb_fix, steps),
            other => {
                eprintln!("kf_count: unknown side {other}");
                std::process::exit(2);
            }
        }
    }
}

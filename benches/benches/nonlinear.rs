//! The nonlinear filters' step (predict + update) on the paper's 4-state model with a
//! range-bearing radar, against the linear Kalman step on the same 4-state model
//! (issue 17: EKF <= 1.5x, UKF <= 3x the linear step).
//!
//! `cargo bench -p benches --bench nonlinear` (add `--profile bench-lto` for fat LTO)
//!
//! First an interleaved A/B run, as `kf_hand.rs`'s: every round times one pass of each
//! side in a rotated order (so a change of load hits all sides alike), `NL_AB_ROUNDS`
//! rounds (31 by default); it prints the median ns per step of each side and the median
//! of the per-round ratios. Two kinds of pass:
//!
//! - `*_one`: one step from a fixed state, repeated (`ONE_STEPS` times), each step's
//!   whole result through `black_box` (as criterion's `iter`) and the nonlinear method
//!   through `black_box` (chosen at run time): the state of the criterion group below, a
//!   radar about 330 m away, a covariance coupled across the axes (so the linear step
//!   takes its joint structured path); `*_one_far` the same with the radar 5 km away
//!   (beyond the EKF's pseudo-fix, `PSEUDO_FIX_CONDITION`: its structured update);
//! - `*_chain`: the filter run over a precomputed log of `LOG_LEN` fixes (the state
//!   from the previous step, as a tracker runs), `LOG_REPS` times: the paper's target
//!   wandering 150-500 m from the radar, simulated once (seed 17), its positions with
//!   the paper's radar noise for the linear filter and its range and bearing for the
//!   nonlinear ones. From the paper's diagonal prior the linear filter takes its
//!   per-axis path at every step (the default); `kf_chain_joint` is the same filter
//!   with that path off (`LinearGaussian::without_axis_split`, the joint path the
//!   coupled states of the nonlinear filters would need).
//!
//! Then the criterion groups `nonlinear_step_4x2` (the single steps, the bench's names
//! since session F) and `nonlinear_chain_4x2` (one pass over the log per iteration).
//! `NL_AB_ONLY=1` skips criterion; `NL_AB_SIDES=a,b` runs only the named sides (e.g. to
//! count one side's instructions under callgrind: instructions per step = the count's
//! difference between `NL_AB_ROUNDS=3` and `1`, over 2 passes' steps).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use nalgebra::{Matrix4, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    Fix, Gaussian, Iterations, KalmanFilter, Linearisation, NonlinearFilter, Observation,
    PaperModel, RangeBearing, SigmaPoints, simulate_observed,
};

/// Steps of a `*_one` pass.
const ONE_STEPS: usize = 20_000;
/// Fixes in the log of the `*_chain` passes.
const LOG_LEN: usize = 500;
/// Runs over the log in a `*_chain` pass.
const LOG_REPS: usize = 40;

struct Inputs {
    model: PaperModel,
    general: PaperModel,
    joint: PaperModel,
    radar: RangeBearing<f64>,
    /// The same radar 5 km from the fixed state: `R'`'s eigenvalues (25 m² and
    /// (5 km · 0.02)²) 400 apart, beyond `PSEUDO_FIX_CONDITION`, so the EKF takes its
    /// structured update in measurement space (`*_far` sides).
    far_radar: RangeBearing<f64>,
    far_fix: Fix<f64, 2>,
    /// The fixed state of the single steps, and its fixes.
    x: Gaussian<f64, 4>,
    linear_fix: Fix<f64, 2>,
    rb_fix: Fix<f64, 2>,
    /// The log: the prior of its first state, the position fixes, the range-bearing fixes.
    prior: Gaussian<f64, 4>,
    linear_log: Vec<Fix<f64, 2>>,
    rb_log: Vec<Fix<f64, 2>>,
}

fn state() -> Gaussian<f64, 4> {
    let a = Matrix4::new(
        3.0, 0.0, 0.0, 0.0, 0.4, 2.5, 0.0, 0.0, 0.3, 0.1, 0.8, 0.0, -0.2, 0.4, 0.1, 0.6,
    );
    Gaussian::new(Vector4::new(-250.0, 120.0, 2.0, -8.0), a * a.transpose()).unwrap()
}

fn inputs() -> Inputs {
    let model = benches::paper::model().unwrap();
    let general = model.clone().without_structure();
    let joint = model.clone().without_axis_split();
    let radar = RangeBearing::new([50.0, -20.0], 5.0, 0.02).unwrap();
    let far_radar = RangeBearing::new([4750.0, 200.0], 5.0, 0.02).unwrap();
    // The far fix: the far radar's measurement of the predicted mean, moved by about
    // one standard deviation of each component.
    let predicted = NonlinearFilter::new(&model, &far_radar, ekf())
        .unwrap()
        .predict(&state());
    let far_y = far_radar.measure(&predicted.mean).unwrap();
    assert!(
        (4900.0..5100.0).contains(&far_y[0]),
        "far range {}",
        far_y[0]
    );
    // The paper's prior moved to about 300 m from the radar.
    let p0 = benches::paper::prior().unwrap();
    let prior = Gaussian::new(p0.mean + Vector4::new(300.0, 150.0, 0.0, 0.0), p0.cov).unwrap();
    // The same seed for both: the draws are x_0, then per step the process noise and a
    // 2-vector of measurement noise, so both logs observe the same states.
    let lin = simulate_observed(
        &&model,
        &model,
        &prior,
        LOG_LEN,
        &mut ChaCha8Rng::seed_from_u64(17),
    )
    .unwrap();
    let rb = simulate_observed(
        &&model,
        &radar,
        &prior,
        LOG_LEN,
        &mut ChaCha8Rng::seed_from_u64(17),
    )
    .unwrap();
    assert_eq!(lin.states, rb.states);
    for s in &rb.states {
        let r = (s[0] - 50.0).hypot(s[1] + 20.0);
        assert!((100.0..1000.0).contains(&r), "range {r}");
    }
    Inputs {
        model,
        general,
        joint,
        radar,
        far_radar,
        far_fix: Fix::full(Vector2::new(far_y[0] + 4.0, far_y[1] - 0.015)),
        x: state(),
        // A fix near the predicted position (range ~ 330 m, bearing ~ 2.7 rad).
        linear_fix: Fix::full(Vector2::new(-246.0, 112.0)),
        rb_fix: Fix::full(Vector2::new(330.0, 2.70)),
        prior,
        linear_log: lin.fixes,
        rb_log: rb.fixes,
    }
}

fn ekf() -> Linearisation<f64> {
    Linearisation::Extended
}

fn ukf() -> Linearisation<f64> {
    Linearisation::Unscented(SigmaPoints::default())
}

/// `ONE_STEPS` linear steps from the fixed state; the sum of a posterior entry.
#[inline(always)]
fn kf_one_with(model: &PaperModel, inp: &Inputs, lean: bool) -> f64 {
    let kf = KalmanFilter::new(black_box(model));
    let mut out = 0.0;
    for _ in 0..ONE_STEPS {
        // The whole result through `black_box`, as criterion's `iter` returns it (no
        // field left for the compiler to drop).
        out += if lean {
            black_box(kf.step_lean(black_box(&inp.x), black_box(&inp.linear_fix)))
                .unwrap()
                .cov[(0, 0)]
        } else {
            black_box(kf.step(black_box(&inp.x), black_box(&inp.linear_fix)))
                .unwrap()
                .posterior
                .cov[(0, 0)]
        };
    }
    out
}

/// `ONE_STEPS` nonlinear steps from the fixed state.
#[inline(always)]
fn nl_one_with(inp: &Inputs, lin: Linearisation<f64>, lean: bool) -> f64 {
    // The method through `black_box`: chosen at run time, as an embedder's filter
    // (or the CLI's `--filter`) has it, so the step dispatches on it.
    let f =
        NonlinearFilter::new(black_box(&inp.model), black_box(&inp.radar), black_box(lin)).unwrap();
    let mut out = 0.0;
    for _ in 0..ONE_STEPS {
        out += if lean {
            black_box(f.step_lean(black_box(&inp.x), black_box(&inp.rb_fix)))
                .unwrap()
                .cov[(0, 0)]
        } else {
            black_box(f.step(black_box(&inp.x), black_box(&inp.rb_fix)))
                .unwrap()
                .posterior
                .cov[(0, 0)]
        };
    }
    out
}

/// `ONE_STEPS` nonlinear steps from the fixed state with the far radar.
#[inline(always)]
fn nl_one_far_with(inp: &Inputs, lin: Linearisation<f64>) -> f64 {
    let f = NonlinearFilter::new(
        black_box(&inp.model),
        black_box(&inp.far_radar),
        black_box(lin),
    )
    .unwrap();
    let mut out = 0.0;
    for _ in 0..ONE_STEPS {
        out += black_box(f.step(black_box(&inp.x), black_box(&inp.far_fix)))
            .unwrap()
            .posterior
            .cov[(0, 0)];
    }
    out
}

/// The linear filter over the log, `LOG_REPS` times; the summed log-likelihood (or the
/// last posterior's entry, lean).
#[inline(always)]
fn kf_chain_with(model: &PaperModel, inp: &Inputs, lean: bool) -> f64 {
    let kf = KalmanFilter::new(black_box(model));
    let mut out = 0.0;
    for _ in 0..LOG_REPS {
        let mut s = inp.prior;
        for fix in black_box(&inp.linear_log) {
            if lean {
                s = kf.step_lean(&s, fix).unwrap();
            } else {
                let u = kf.step(&s, fix).unwrap();
                out += u.log_likelihood;
                s = u.posterior;
            }
        }
        out += s.cov[(0, 0)];
    }
    out
}

/// A nonlinear filter over the log, `LOG_REPS` times.
#[inline(always)]
fn nl_chain_with(inp: &Inputs, lin: Linearisation<f64>, lean: bool) -> f64 {
    let f = NonlinearFilter::new(black_box(&inp.model), black_box(&inp.radar), lin).unwrap();
    let mut out = 0.0;
    for _ in 0..LOG_REPS {
        let mut s = inp.prior;
        for fix in black_box(&inp.rb_log) {
            if lean {
                s = f.step_lean(&s, fix).unwrap();
            } else {
                let u = f.step(&s, fix).unwrap();
                out += u.log_likelihood;
                s = u.posterior;
            }
        }
        out += s.cov[(0, 0)];
    }
    out
}

macro_rules! side {
    ($name:ident, $body:expr) => {
        #[inline(never)]
        fn $name(inp: &Inputs) -> f64 {
            let f: fn(&Inputs) -> f64 = $body;
            f(inp)
        }
    };
}

side!(kf_one, |i| kf_one_with(&i.model, i, false));
side!(kf_one_lean, |i| kf_one_with(&i.model, i, true));
side!(kf_general_one, |i| kf_one_with(&i.general, i, false));
side!(ekf_one, |i| nl_one_with(i, ekf(), false));
side!(ekf_one_lean, |i| nl_one_with(i, ekf(), true));
side!(ukf_one, |i| nl_one_with(i, ukf(), false));
side!(ukf_one_lean, |i| nl_one_with(i, ukf(), true));
side!(ekf_one_far, |i| nl_one_far_with(i, ekf()));
side!(ukf_one_far, |i| nl_one_far_with(i, ukf()));
side!(kf_chain, |i| kf_chain_with(&i.model, i, false));
side!(kf_chain_lean, |i| kf_chain_with(&i.model, i, true));
side!(kf_chain_joint, |i| kf_chain_with(&i.joint, i, false));
side!(kf_chain_joint_lean, |i| kf_chain_with(&i.joint, i, true));
side!(ekf_chain, |i| nl_chain_with(i, ekf(), false));
side!(ekf_chain_lean, |i| nl_chain_with(i, ekf(), true));
side!(ukf_chain, |i| nl_chain_with(i, ukf(), false));
side!(ukf_chain_lean, |i| nl_chain_with(i, ukf(), true));

type Side = (&'static str, fn(&Inputs) -> f64, usize);

/// The sides: name, pass, steps per pass.
fn sides() -> Vec<Side> {
    let chain = LOG_LEN * LOG_REPS;
    vec![
        ("kf_one", kf_one, ONE_STEPS),
        ("kf_one_lean", kf_one_lean, ONE_STEPS),
        ("kf_general_one", kf_general_one, ONE_STEPS),
        ("ekf_one", ekf_one, ONE_STEPS),
        ("ekf_one_lean", ekf_one_lean, ONE_STEPS),
        ("ukf_one", ukf_one, ONE_STEPS),
        ("ukf_one_lean", ukf_one_lean, ONE_STEPS),
        ("ekf_one_far", ekf_one_far, ONE_STEPS),
        ("ukf_one_far", ukf_one_far, ONE_STEPS),
        ("kf_chain", kf_chain, chain),
        ("kf_chain_lean", kf_chain_lean, chain),
        ("kf_chain_joint", kf_chain_joint, chain),
        ("kf_chain_joint_lean", kf_chain_joint_lean, chain),
        ("ekf_chain", ekf_chain, chain),
        ("ekf_chain_lean", ekf_chain_lean, chain),
        ("ukf_chain", ukf_chain, chain),
        ("ukf_chain_lean", ukf_chain_lean, chain),
    ]
}

fn ab(inp: &Inputs) {
    let rounds: usize = std::env::var("NL_AB_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(31);
    let only = std::env::var("NL_AB_SIDES").ok();
    let sides: Vec<Side> = sides()
        .into_iter()
        .filter(|s| {
            only.as_deref()
                .is_none_or(|o| o.split(',').any(|n| n == s.0))
        })
        .collect();
    let mut sink = 0.0;
    // Warm-up.
    for (_, f, _) in &sides {
        sink += f(inp);
    }
    let ns = benches::ab::rounds(sides.len(), rounds, |i| {
        let t0 = Instant::now();
        sink += (sides[i].1)(inp);
        t0.elapsed().as_secs_f64() * 1e9 / sides[i].2 as f64
    });
    println!("nonlinear A/B: {rounds} rounds, ns per step (checksum {sink:.6e})");
    for (i, (name, _, steps)) in sides.iter().enumerate() {
        let mut v = ns[i].clone();
        let med = benches::ab::median(&mut v);
        println!(
            "  {name:20} median {med:7.1}  range {:7.1} - {:7.1}  ({steps} steps a pass)",
            v[0],
            v[v.len() - 1]
        );
    }
    let names: Vec<&str> = sides.iter().map(|s| s.0).collect();
    benches::ab::print_ratios(
        &names,
        &ns,
        &[
            ("ekf_one", "kf_one"),
            ("ukf_one", "kf_one"),
            ("ekf_one_lean", "kf_one_lean"),
            ("ukf_one_lean", "kf_one_lean"),
            ("ekf_one_far", "kf_one"),
            ("ukf_one_far", "kf_one"),
            ("ekf_one", "kf_general_one"),
            ("ukf_one", "kf_general_one"),
            ("ekf_chain", "kf_chain"),
            ("ukf_chain", "kf_chain"),
            ("ekf_chain_lean", "kf_chain_lean"),
            ("ukf_chain_lean", "kf_chain_lean"),
            ("ekf_chain", "kf_chain_joint"),
            ("ukf_chain", "kf_chain_joint"),
            ("ekf_chain_lean", "kf_chain_joint_lean"),
            ("ukf_chain_lean", "kf_chain_joint_lean"),
        ],
    );
}

fn criterion_groups(c: &mut Criterion, inp: &Inputs) {
    let x = inp.x;
    let mut g = c.benchmark_group("nonlinear_step_4x2");
    let kf = KalmanFilter::new(&inp.model);
    g.bench_function("kalman_paper_structure", |b| {
        b.iter(|| kf.step(black_box(&x), black_box(&inp.linear_fix)))
    });
    let kf_general = KalmanFilter::new(&inp.general);
    g.bench_function("kalman_general", |b| {
        b.iter(|| kf_general.step(black_box(&x), black_box(&inp.linear_fix)))
    });
    for (name, lin) in [
        ("ekf_range_bearing", ekf()),
        (
            "iekf_range_bearing",
            Linearisation::Iterated(Iterations::default()),
        ),
        ("ukf_range_bearing", ukf()),
    ] {
        // The method chosen at run time (one closure for the three), as the A/B's.
        let f = NonlinearFilter::new(&inp.model, &inp.radar, black_box(lin)).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| f.step(black_box(&x), black_box(&inp.rb_fix)))
        });
    }
    // Issue 17, session 12: the radar 5 km away (beyond the EKF's pseudo-fix: its
    // structured update in measurement space).
    for (name, lin) in [
        ("ekf_range_bearing_far", ekf()),
        ("ukf_range_bearing_far", ukf()),
    ] {
        let f = NonlinearFilter::new(&inp.model, &inp.far_radar, black_box(lin)).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| f.step(black_box(&x), black_box(&inp.far_fix)))
        });
    }
    // Issue 17, session F: the lean steps (no log-likelihood), against the linear lean
    // step on the paper's structure.
    g.bench_function("kalman_paper_structure_lean", |b| {
        b.iter(|| kf.step_lean(black_box(&x), black_box(&inp.linear_fix)))
    });
    for (name, lin) in [
        ("ekf_range_bearing_lean", ekf()),
        ("ukf_range_bearing_lean", ukf()),
    ] {
        let f = NonlinearFilter::new(&inp.model, &inp.radar, black_box(lin)).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| f.step_lean(black_box(&x), black_box(&inp.rb_fix)))
        });
    }
    g.finish();
    // One pass over the log (LOG_LEN steps) per iteration.
    let mut g = c.benchmark_group("nonlinear_chain_4x2");
    g.sample_size(20);
    let one_pass = |inp: &Inputs, lin: Option<(Linearisation<f64>, bool)>| -> f64 {
        match lin {
            None => {
                let kf = KalmanFilter::new(black_box(&inp.model));
                let mut s = inp.prior;
                let mut ll = 0.0;
                for fix in black_box(&inp.linear_log) {
                    let u = kf.step(&s, fix).unwrap();
                    ll += u.log_likelihood;
                    s = u.posterior;
                }
                ll
            }
            Some((lin, _)) => {
                let f = NonlinearFilter::new(black_box(&inp.model), black_box(&inp.radar), lin)
                    .unwrap();
                let mut s = inp.prior;
                let mut ll = 0.0;
                for fix in black_box(&inp.rb_log) {
                    let u = f.step(&s, fix).unwrap();
                    ll += u.log_likelihood;
                    s = u.posterior;
                }
                ll
            }
        }
    };
    g.bench_function("kalman_chain", |b| b.iter(|| one_pass(inp, None)));
    g.bench_function("ekf_chain", |b| {
        b.iter(|| one_pass(inp, Some((ekf(), false))))
    });
    g.bench_function("ukf_chain", |b| {
        b.iter(|| one_pass(inp, Some((ukf(), false))))
    });
    g.finish();
}

fn main() {
    let inp = inputs();
    if std::env::args().any(|a| a == "--test") {
        // `cargo test --benches` runs this binary with `--test`: one pass of each side.
        for (_, f, _) in sides() {
            assert!(f(&inp).is_finite());
        }
        return;
    }
    ab(&inp);
    if std::env::var_os("NL_AB_ONLY").is_none() {
        let mut c = Criterion::default().configure_from_args();
        criterion_groups(&mut c, &inp);
        c.final_summary();
    }
}

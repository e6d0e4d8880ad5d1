//! Issue 14: `KalmanFilter::step` and `step_lean` against the hand-written static filter
//! of `benches/src/hand_kf.rs` (the baseline issue 2's targets quoted), on the same
//! 100 000 precomputed fixes of the 2-D constant-velocity model (`q = 0.5`, `R = 25 I`,
//! `dt = 1`) from a broad prior, in one run and one build profile:
//!
//! `nice cargo bench -p benches --bench kf_hand --profile bench-lto`
//!
//! First an interleaved A/B run (every round times one 100 000-step pass of each side,
//! in a rotated order, so a load change hits all sides alike; `KF_AB_ROUNDS` rounds,
//! 21 by default), printing the median ns per step of each side and the median of the
//! per-round ratios; then the same passes as one criterion group (`kf_hand_100k`).
//! Targets: the general step at most 1.0x `step_joseph`, the paper-structure step at most
//! 1.0x `step_struct_cv`. The `lib_*_upper_*` sides use `CovarianceUpdate::JosephUpper`
//! (Joseph's form evaluated on the upper triangle; since issue 14 also the default's
//! evaluation for a dense `C`). The `lib_paper_short_*` sides use `CovarianceUpdate::Standard`,
//! the short form `P - K C P` of `step_struct_cv` (like for like). The `sqrt_*` sides are `SquareRootFilter::step` and
//! `step_lean` (issue 14's target: at most 1.5x the Joseph step). `KF_AB_ONLY=1` skips the criterion group; `KF_AB_SIDES=a,b` runs
//! only the named sides (and skips the agreement check).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Instant;

use benches::ab;
use benches::hand_kf::{self, M4, Model, V2, V4};
use criterion::Criterion;
use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, CovarianceUpdate, Fix, Gaussian, KalmanFilter, LinearGaussian, SqrtGaussian,
    SquareRootFilter, simulate,
};

const STEPS: usize = 100_000;

struct Inputs {
    structured: LinearGaussian<f64, 4, 2>,
    general: LinearGaussian<f64, 4, 2>,
    hand: Model,
    prior: Gaussian<f64, 4>,
    fixes: Vec<Fix<f64, 2>>,
    zs: Vec<V2>,
}

fn inputs() -> Inputs {
    let structured =
        LinearGaussian::position_radar(&ContinuousModel::uniform_motion(0.5).unwrap(), 1.0, 5.0)
            .unwrap();
    assert!(structured.observation_is_selection() && structured.transition_is_kinematic());
    let general = structured.clone().without_structure();
    let t = *structured.transition();
    let c = *structured.observation();
    let hand = Model {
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
    let sim = simulate(
        &&structured,
        &prior,
        STEPS,
        &mut ChaCha8Rng::seed_from_u64(14),
    )
    .unwrap();
    let zs = sim.fixes.iter().map(|f| *f.value()).collect();
    Inputs {
        structured,
        general,
        hand,
        prior,
        fixes: sim.fixes,
        zs,
    }
}

/// One pass of a hand-written step over all fixes; the final state.
#[inline(never)]
fn hand_pass(inp: &Inputs, step: impl Fn(&Model, &mut V4, &mut M4, &V2) -> bool) -> (V4, M4) {
    let m = black_box(&inp.hand);
    let mut x = inp.prior.mean;
    let mut p = inp.prior.cov;
    for z in black_box(&inp.zs) {
        assert!(step(m, &mut x, &mut p, z));
    }
    (x, p)
}

#[inline(never)]
fn hand_joseph(inp: &Inputs) -> (V4, M4) {
    hand_pass(inp, hand_kf::step_joseph)
}

#[inline(never)]
fn hand_struct(inp: &Inputs) -> (V4, M4) {
    hand_pass(inp, hand_kf::step_struct)
}

#[inline(never)]
fn hand_struct_cv(inp: &Inputs) -> (V4, M4) {
    hand_pass(inp, |m, x, p, z| hand_kf::step_struct_cv(m, 1.0, x, p, z))
}

/// `KalmanFilter::step` over all fixes; the final state and the summed log-likelihood.
#[inline(never)]
fn lib_step(model: &LinearGaussian<f64, 4, 2>, inp: &Inputs) -> (Gaussian<f64, 4>, f64) {
    lib_step_with(model, CovarianceUpdate::Joseph, inp)
}

/// `KalmanFilter::step` with [`UPPER`].
#[inline(never)]
fn lib_step_upper(model: &LinearGaussian<f64, 4, 2>, inp: &Inputs) -> (Gaussian<f64, 4>, f64) {
    lib_step_with(model, UPPER, inp)
}

/// `KalmanFilter::step` with the covariance update `form`, inlined into each caller so
/// that the form is a constant there (as in an embedder's filter).
#[inline(always)]
fn lib_step_with(
    model: &LinearGaussian<f64, 4, 2>,
    form: CovarianceUpdate,
    inp: &Inputs,
) -> (Gaussian<f64, 4>, f64) {
    let kf = KalmanFilter::new(black_box(model)).with_covariance_update(form);
    let mut state = inp.prior;
    let mut ll = 0.0;
    for fix in black_box(&inp.fixes) {
        let u = kf.step(&state, fix).unwrap();
        ll += u.log_likelihood;
        state = u.posterior;
    }
    (state, ll)
}

/// `KalmanFilter::step_lean` over all fixes; the final state.
#[inline(never)]
fn lib_lean(model: &LinearGaussian<f64, 4, 2>, inp: &Inputs) -> Gaussian<f64, 4> {
    lib_lean_with(model, CovarianceUpdate::Joseph, inp)
}

/// `KalmanFilter::step_lean` with [`UPPER`].
#[inline(never)]
fn lib_lean_upper(model: &LinearGaussian<f64, 4, 2>, inp: &Inputs) -> Gaussian<f64, 4> {
    lib_lean_with(model, UPPER, inp)
}

/// `KalmanFilter::step_lean` with the covariance update `form` (inlined, as above).
#[inline(always)]
fn lib_lean_with(
    model: &LinearGaussian<f64, 4, 2>,
    form: CovarianceUpdate,
    inp: &Inputs,
) -> Gaussian<f64, 4> {
    let kf = KalmanFilter::new(black_box(model)).with_covariance_update(form);
    let mut state = inp.prior;
    for fix in black_box(&inp.fixes) {
        state = kf.step_lean(&state, fix).unwrap();
    }
    state
}

/// `KalmanFilter::step` with [`SHORT`] (the baseline's form, like for like).
#[inline(never)]
fn lib_step_short(model: &LinearGaussian<f64, 4, 2>, inp: &Inputs) -> (Gaussian<f64, 4>, f64) {
    lib_step_with(model, SHORT, inp)
}

/// `KalmanFilter::step_lean` with [`SHORT`].
#[inline(never)]
fn lib_lean_short(model: &LinearGaussian<f64, 4, 2>, inp: &Inputs) -> Gaussian<f64, 4> {
    lib_lean_with(model, SHORT, inp)
}

/// `SquareRootFilter::step` over all fixes (the factored state carried; the `Update`
/// with `L Lᵀ` and the log-likelihood formed each step); the final belief and the
/// summed log-likelihood.
#[inline(never)]
fn sqrt_step(model: &LinearGaussian<f64, 4, 2>, inp: &Inputs) -> (Gaussian<f64, 4>, f64) {
    let f = SquareRootFilter::new(black_box(model)).unwrap();
    let mut state = SqrtGaussian::from_gaussian(&inp.prior).unwrap();
    let mut ll = 0.0;
    for fix in black_box(&inp.fixes) {
        let (s, u) = f.step(&state, fix).unwrap();
        ll += u.log_likelihood;
        state = s;
    }
    (state.to_gaussian(), ll)
}

/// `SquareRootFilter::step_lean` over all fixes; the final belief.
#[inline(never)]
fn sqrt_lean(model: &LinearGaussian<f64, 4, 2>, inp: &Inputs) -> Gaussian<f64, 4> {
    let f = SquareRootFilter::new(black_box(model)).unwrap();
    let mut state = SqrtGaussian::from_gaussian(&inp.prior).unwrap();
    for fix in black_box(&inp.fixes) {
        state = f.step_lean(&state, fix).unwrap();
    }
    state.to_gaussian()
}

type Side = (&'static str, Box<dyn Fn(&Inputs)>);

/// The faster evaluation of Joseph's form (not the default: other rounding).
const UPPER: CovarianceUpdate = CovarianceUpdate::JosephUpper;

/// The short form `P - K C P` of the hand-written `step_struct_cv` (issue 14, session B:
/// the structured fast path of `CovarianceUpdate::Standard`).
const SHORT: CovarianceUpdate = CovarianceUpdate::Standard;

fn sides() -> Vec<Side> {
    vec![
        (
            "hand_step_joseph",
            Box::new(|i| {
                black_box(hand_joseph(i));
            }),
        ),
        (
            "hand_step_struct",
            Box::new(|i| {
                black_box(hand_struct(i));
            }),
        ),
        (
            "hand_step_struct_cv",
            Box::new(|i| {
                black_box(hand_struct_cv(i));
            }),
        ),
        (
            "lib_general_step",
            Box::new(|i| {
                black_box(lib_step(&i.general, i));
            }),
        ),
        (
            "lib_general_lean",
            Box::new(|i| {
                black_box(lib_lean(&i.general, i));
            }),
        ),
        (
            "lib_paper_step",
            Box::new(|i| {
                black_box(lib_step(&i.structured, i));
            }),
        ),
        (
            "lib_paper_lean",
            Box::new(|i| {
                black_box(lib_lean(&i.structured, i));
            }),
        ),
        (
            "lib_general_upper_step",
            Box::new(|i| {
                black_box(lib_step_upper(&i.general, i));
            }),
        ),
        (
            "lib_general_upper_lean",
            Box::new(|i| {
                black_box(lib_lean_upper(&i.general, i));
            }),
        ),
        (
            "lib_paper_upper_step",
            Box::new(|i| {
                black_box(lib_step_upper(&i.structured, i));
            }),
        ),
        (
            "lib_paper_upper_lean",
            Box::new(|i| {
                black_box(lib_lean_upper(&i.structured, i));
            }),
        ),
        (
            "lib_paper_short_step",
            Box::new(|i| {
                black_box(lib_step_short(&i.structured, i));
            }),
        ),
        (
            "lib_paper_short_lean",
            Box::new(|i| {
                black_box(lib_lean_short(&i.structured, i));
            }),
        ),
        (
            "sqrt_paper_step",
            Box::new(|i| {
                black_box(sqrt_step(&i.structured, i));
            }),
        ),
        (
            "sqrt_paper_lean",
            Box::new(|i| {
                black_box(sqrt_lean(&i.structured, i));
            }),
        ),
        (
            "sqrt_general_step",
            Box::new(|i| {
                black_box(sqrt_step(&i.general, i));
            }),
        ),
        (
            "sqrt_general_lean",
            Box::new(|i| {
                black_box(sqrt_lean(&i.general, i));
            }),
        ),
    ]
}

/// The same final state from every side (the passes compute the same filter).
fn check_agreement(inp: &Inputs) {
    let (xj, pj) = hand_joseph(inp);
    let (xs, ps) = hand_struct_cv(inp);
    let (g, _) = lib_step(&inp.general, inp);
    let (s, _) = lib_step(&inp.structured, inp);
    let gl = lib_lean(&inp.general, inp);
    let sl = lib_lean(&inp.structured, inp);
    let (gu, _) = lib_step_upper(&inp.general, inp);
    let (su, _) = lib_step_upper(&inp.structured, inp);
    let gul = lib_lean_upper(&inp.general, inp);
    let sul = lib_lean_upper(&inp.structured, inp);
    let (ss, _) = lib_step_short(&inp.structured, inp);
    let ssl = lib_lean_short(&inp.structured, inp);
    assert_eq!(ss, ssl);
    let (qs, _) = sqrt_step(&inp.structured, inp);
    let ql = sqrt_lean(&inp.structured, inp);
    let (qg, _) = sqrt_step(&inp.general, inp);
    let qgl = sqrt_lean(&inp.general, inp);
    assert_eq!(qs, ql);
    assert_eq!(qg, qgl);
    for (m, p) in [
        (qs.mean, qs.cov),
        (qg.mean, qg.cov),
        (xs, ps),
        (g.mean, g.cov),
        (s.mean, s.cov),
        (gl.mean, gl.cov),
        (sl.mean, sl.cov),
        (gu.mean, gu.cov),
        (su.mean, su.cov),
        (ss.mean, ss.cov),
    ] {
        let dm = (m - xj).amax() / xj.amax();
        let dp = (p - pj).amax() / pj.amax();
        assert!(dm < 1e-9 && dp < 1e-9, "sides disagree: {dm:e} {dp:e}");
    }
    assert_eq!(g, gl);
    assert_eq!(s, sl);
    assert_eq!(gu, gul);
    assert_eq!(su, sul);
}

fn ab(inp: &Inputs) {
    let rounds: usize = std::env::var("KF_AB_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(21);
    // `KF_AB_SIDES=a,b`: only those sides (e.g. to count instructions per side under
    // callgrind).
    let only = std::env::var("KF_AB_SIDES").ok();
    let sides: Vec<Side> = sides()
        .into_iter()
        .filter(|s| {
            only.as_deref()
                .is_none_or(|o| o.split(',').any(|n| n == s.0))
        })
        .collect();
    // Warm-up.
    for (_, f) in &sides {
        f(inp);
    }
    let ns = ab::rounds(sides.len(), rounds, |i| {
        let t0 = Instant::now();
        (sides[i].1)(inp);
        t0.elapsed().as_secs_f64() * 1e9 / STEPS as f64
    });
    println!("kf_hand A/B: {rounds} rounds of {STEPS} steps per side, ns per step");
    for (i, (name, _)) in sides.iter().enumerate() {
        let mut v = ns[i].clone();
        let med = ab::median(&mut v);
        println!(
            "  {name:22} median {med:7.1}  range {:7.1} - {:7.1}",
            v[0],
            v[v.len() - 1]
        );
    }
    let names: Vec<&str> = sides.iter().map(|s| s.0).collect();
    ab::print_ratios(
        &names,
        &ns,
        &[
            ("lib_general_step", "hand_step_joseph"),
            ("lib_general_lean", "hand_step_joseph"),
            ("lib_paper_step", "hand_step_joseph"),
            ("lib_paper_step", "hand_step_struct_cv"),
            ("lib_paper_lean", "hand_step_struct_cv"),
            ("lib_paper_lean", "hand_step_struct"),
            ("lib_general_upper_step", "hand_step_joseph"),
            ("lib_general_upper_lean", "hand_step_joseph"),
            ("lib_paper_upper_step", "hand_step_struct_cv"),
            ("lib_paper_upper_lean", "hand_step_struct_cv"),
            ("lib_paper_short_step", "hand_step_struct_cv"),
            ("lib_paper_short_lean", "hand_step_struct_cv"),
            ("sqrt_paper_step", "lib_paper_step"),
            ("sqrt_paper_lean", "lib_paper_lean"),
            ("sqrt_general_step", "lib_general_step"),
            ("sqrt_general_lean", "lib_general_lean"),
        ],
    );
}

fn criterion_group(c: &mut Criterion, inp: &Inputs) {
    let mut g = c.benchmark_group("kf_hand_100k");
    g.sample_size(10);
    for (name, f) in sides() {
        g.bench_function(name, |b| b.iter(|| f(inp)));
    }
    g.finish();
}

fn main() {
    let inp = inputs();
    if std::env::var_os("KF_AB_SIDES").is_none() {
        check_agreement(&inp);
    }
    if std::env::args().any(|a| a == "--test") {
        // `cargo test --benches` runs this binary with `--test`: one pass of each side.
        for (_, f) in sides() {
            f(&inp);
        }
        return;
    }
    ab(&inp);
    if std::env::var_os("KF_AB_ONLY").is_none() {
        let mut c = Criterion::default().configure_from_args();
        criterion_group(&mut c, &inp);
        c.final_summary();
    }
}

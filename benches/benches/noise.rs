//! Learned noise and Student-t fixes (issue 4): one sweep of the noise-learning samplers
//! next to the plain blocked sweep, for n = 50, 200 and 1000 fixes of the paper's target.
//!
//! Run: `cargo bench -p benches --bench noise -- --warm-up-time 1 --measurement-time 3`
//!
//! - `blocked_cached/n`: one FFBS draw with the backward factors cached (known noise);
//! - `blocked_refreshed/n`: forward filter + backward factors + draw, the baseline of
//!   every sampler whose noise model changes between sweeps;
//! - `learned_gibbs/n`: + inverse-gamma steps of q and s² (no collapsed move): the cost
//!   of the conjugate Gibbs steps alone;
//! - `learned/n`: the default learned-noise sweep: the collapsed Metropolis-Hastings
//!   move of (ln q, ln s²) in carry mode (past its adaptation it replaces the
//!   inverse-gamma steps and carries the current value's filter and backward factors: one
//!   forward filter per sweep, the backward pass only on acceptance);
//! - `student_t/n`: + per-fix Student-t weights (per-step models) with ν learned (its
//!   Metropolis step), collapsed move included (the weights change the step models every
//!   sweep, so the move filters under the current and the proposed value);
//! - `student_t_gibbs/n`: the same without the collapsed move;
//! - `student_t_fixed_nu_gibbs/n`: Student-t weights with ν = 4 known, no collapsed
//!   move (the weight step alone on top of `learned_gibbs`);
//! - `learned_g/n`: `learned` with the viscosity `g` in the collapsed move too (the
//!   proposal's dynamics rebuilt from the closed form, the base models swapped on
//!   acceptance);
//! - `blocked_refreshed_irregular/n`, `learned_irregular/n`, `learned_g_irregular/n`: the
//!   refreshed blocked sweep, `learned` and `learned_g` on fixes at irregular times
//!   (intervals 0.5 to 2 s, a step model per interval): there a proposal of `g` rebuilds
//!   one closed-form discretisation per distinct step model (46 at n = 1000: 11 nominal
//!   intervals, the rest rounding of the accumulated times), not one per step.

// A bench panics on a broken set-up, which is what it should do.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use benches::paper;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{ContinuousModel, IrregularModel, simulate};
use track_mcmc::{BlockedGibbs, NoiseGibbs, NoiseSettings, Sampler, StateSpace};

const SIZES: [usize; 3] = [50, 200, 1000];

fn setup(n: usize) -> StateSpace<4, 2> {
    let (model, prior) = (paper::model().unwrap(), paper::prior().unwrap());
    let sim = simulate(&&model, &prior, n, &mut ChaCha8Rng::seed_from_u64(n as u64)).unwrap();
    StateSpace::new(model, prior, sim.fixes).unwrap()
}

/// `n` fixes of the paper's target at irregular times (intervals 0.5 to 2 s, the prior at
/// `t = 0`), a step model per interval.
fn setup_irregular(n: usize) -> StateSpace<4, 2> {
    let times = paper::irregular_times(n);
    let irregular = IrregularModel::new(
        ContinuousModel::viscous(0.1, 0.5).unwrap(),
        1.0,
        track_core::position_observation().unwrap(),
        nalgebra::Matrix2::identity() * 16.0,
    )
    .unwrap();
    let steps = irregular.models_for_times(0.0, &times).unwrap();
    let prior = paper::prior().unwrap();
    let sim = simulate(
        &steps.as_slice(),
        &prior,
        n,
        &mut ChaCha8Rng::seed_from_u64(n as u64),
    )
    .unwrap();
    StateSpace::with_step_models(steps, irregular.nominal().clone(), prior, sim.fixes).unwrap()
}

fn bench_sampler<X: Sampler<4> + Refreshable>(
    c: &mut Criterion,
    group: &str,
    make: impl Fn(StateSpace<4, 2>) -> X,
    refresh: bool,
) {
    bench_sampler_on(c, group, setup, make, refresh);
}

fn bench_sampler_on<X: Sampler<4> + Refreshable>(
    c: &mut Criterion,
    group: &str,
    problem: fn(usize) -> StateSpace<4, 2>,
    make: impl Fn(StateSpace<4, 2>) -> X,
    refresh: bool,
) {
    let mut g = c.benchmark_group(group);
    for n in SIZES {
        let mut s = make(problem(n));
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // Past the collapsed move's adaptation, as in a run's draws.
        for _ in 0..300 {
            s.step(&mut rng).unwrap();
        }
        g.throughput(Throughput::Elements(n as u64 + 1));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                if refresh {
                    s.refresh_now();
                }
                s.step(&mut rng).unwrap();
                black_box(s.path());
            })
        });
    }
    g.finish();
}

trait Refreshable {
    fn refresh_now(&mut self) {}
}
impl Refreshable for BlockedGibbs<4, 2> {
    fn refresh_now(&mut self) {
        self.refresh().unwrap();
    }
}
impl Refreshable for NoiseGibbs<4, 2> {}

fn noise(c: &mut Criterion) {
    bench_sampler(
        c,
        "blocked_cached",
        |p| BlockedGibbs::new(p).unwrap(),
        false,
    );
    bench_sampler(
        c,
        "blocked_refreshed",
        |p| BlockedGibbs::new(p).unwrap(),
        true,
    );
    let learned = NoiseSettings::default().with_learned_process(0.5, None);
    bench_sampler(
        c,
        "learned_gibbs",
        |p| NoiseGibbs::new(p, &learned.with_marginal_move(None)).unwrap(),
        false,
    );
    bench_sampler(
        c,
        "learned",
        |p| NoiseGibbs::new(p, &learned).unwrap(),
        false,
    );
    let t_fixed = learned.with_student_t(4.0).with_marginal_move(None);
    bench_sampler(
        c,
        "student_t_fixed_nu_gibbs",
        |p| NoiseGibbs::new(p, &t_fixed).unwrap(),
        false,
    );
    let t = learned.with_learned_student_t();
    bench_sampler(
        c,
        "student_t_gibbs",
        |p| NoiseGibbs::new(p, &t.with_marginal_move(None)).unwrap(),
        false,
    );
    bench_sampler(c, "student_t", |p| NoiseGibbs::new(p, &t).unwrap(), false);
    let g = learned.with_learned_viscosity(0.1, None);
    bench_sampler(c, "learned_g", |p| NoiseGibbs::new(p, &g).unwrap(), false);
    bench_sampler_on(
        c,
        "blocked_refreshed_irregular",
        setup_irregular,
        |p| BlockedGibbs::new(p).unwrap(),
        true,
    );
    bench_sampler_on(
        c,
        "learned_irregular",
        setup_irregular,
        |p| NoiseGibbs::new(p, &learned).unwrap(),
        false,
    );
    bench_sampler_on(
        c,
        "learned_g_irregular",
        setup_irregular,
        |p| NoiseGibbs::new(p, &g).unwrap(),
        false,
    );
}

criterion_group!(benches, noise);
criterion_main!(benches);

//! A user's own Gibbs block in the blocked sweep ([`track_mcmc::ExtendedGibbs`]): with a
//! block that changes nothing it is the blocked sampler draw for draw; with the
//! documented per-axis radar variances block it is calibrated (SBC with stated power and
//! controls); its sweeps allocate nothing; a block's error is the sampler's error.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::calibration::{Scale, power, ranks_with_controls, test_ranks};
use common::tolerance::FAMILY_ALPHA;
use common::{paper_model, paper_prior, problem, with_gaps};
use nalgebra::Matrix2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use track_core::{LinearGaussian, simulate};
use track_mcmc::{
    BlockContext, Error, ExtendedGibbs, GibbsBlock, InverseGamma, Parameter, RunSettings, Sampler,
    StateSpace, Store, run_blocked, run_chains,
};

/// Changes nothing.
#[derive(Clone)]
struct Nothing;

impl GibbsBlock<4, 2> for Nothing {
    fn update<R: Rng + ?Sized>(
        &mut self,
        _: BlockContext<'_, 4, 2>,
        _: &mut R,
    ) -> Result<(), Error> {
        Ok(())
    }
}

/// `R = diag(s1², s2²)`, inverse-gamma priors, conjugate given the path (the example of
/// the `extend` module's docs).
#[derive(Clone)]
struct AxisVariances {
    prior: InverseGamma,
    values: [f64; 2],
}

const NAMES: [Parameter; 2] = [Parameter::Custom("s1^2"), Parameter::Custom("s2^2")];

impl GibbsBlock<4, 2> for AxisVariances {
    fn update<R: Rng + ?Sized>(
        &mut self,
        ctx: BlockContext<'_, 4, 2>,
        rng: &mut R,
    ) -> Result<(), Error> {
        for j in 0..2 {
            let (mut count, mut ss) = (0.0, 0.0);
            for (fix, x) in ctx.problem.fixes().iter().zip(&ctx.path[1..]) {
                if let Some(y) = fix.get(j) {
                    count += 1.0;
                    ss += (y - x[j]).powi(2);
                }
            }
            self.values[j] = self.prior.posterior(count, ss).sample(rng)?;
        }
        self.write(ctx)
    }

    fn initialise(&mut self, ctx: BlockContext<'_, 4, 2>) -> Result<(), Error> {
        self.write(ctx)
    }

    fn parameters(&self) -> &[Parameter] {
        &NAMES
    }

    fn parameter_values(&self) -> &[f64] {
        &self.values
    }
}

impl AxisVariances {
    fn write(&self, ctx: BlockContext<'_, 4, 2>) -> Result<(), Error> {
        let r = Matrix2::new(self.values[0], 0.0, 0.0, self.values[1]);
        for m in ctx.models.iter_mut() {
            *m = m.with_obs_cov(r)?;
        }
        Ok(())
    }
}

/// A block that fails on its third sweep.
struct FailsLater(usize);

impl GibbsBlock<4, 2> for FailsLater {
    fn update<R: Rng + ?Sized>(
        &mut self,
        ctx: BlockContext<'_, 4, 2>,
        _: &mut R,
    ) -> Result<(), Error> {
        self.0 += 1;
        if self.0 == 3 {
            // An indefinite R: the setter's typed error.
            ctx.models[0] = ctx.models[0].with_obs_cov(Matrix2::new(1.0, 2.0, 2.0, 1.0))?;
        }
        Ok(())
    }
}

#[test]
fn with_a_block_that_changes_nothing_the_sampler_is_the_blocked_sampler_bit_for_bit() {
    let p = problem(&paper_model(), 15, 3);
    let settings = RunSettings::default()
        .with_iterations(5, 200)
        .with_seed(17)
        .with_forecast(3)
        .with_store(Store::All);
    let plain = run_blocked(&p, &settings).unwrap();
    let extended = run_chains(&settings, |_, _| ExtendedGibbs::new(p.clone(), Nothing)).unwrap();
    assert_eq!(plain, extended);
}

/// A sampler behind `Box<dyn DynSampler>` (chosen at run time) draws what the concrete
/// sampler draws, bit for bit, for the three samplers of the crate.
#[test]
fn boxed_trait_object_samplers_draw_what_the_concrete_samplers_draw() {
    use track_mcmc::{BlockedGibbs, DynSampler, NoiseGibbs, NoiseSettings, SingleSiteGibbs};
    type Boxed = Box<dyn DynSampler<4> + Send>;
    let p = problem(&paper_model(), 12, 5);
    let settings = RunSettings::default()
        .with_iterations(250, 100)
        .with_seed(4)
        .with_forecast(2)
        .with_store(Store::All);
    let noise = NoiseSettings::default().with_learned_process(0.5, None);
    for which in 0..3 {
        let concrete = match which {
            0 => run_chains(&settings, |_, _| BlockedGibbs::new(p.clone())),
            1 => run_chains(&settings, |_, _| SingleSiteGibbs::new(p.clone())),
            _ => run_chains(&settings, |_, _| NoiseGibbs::new(p.clone(), &noise)),
        }
        .unwrap();
        let boxed = run_chains(&settings, |_, _| -> Result<Boxed, Error> {
            Ok(match which {
                0 => Box::new(BlockedGibbs::new(p.clone())?),
                1 => Box::new(SingleSiteGibbs::new(p.clone())?),
                _ => Box::new(NoiseGibbs::new(p.clone(), &noise)?),
            })
        })
        .unwrap();
        assert_eq!(concrete, boxed, "sampler {which}");
        if which == 2 {
            assert!(
                !boxed.parameters().is_empty(),
                "the noise levels are traced through the box"
            );
        }
    }
}

#[test]
fn a_blocks_error_is_the_samplers_typed_error() {
    let mut s = ExtendedGibbs::new(problem(&paper_model(), 10, 1), FailsLater(0)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    s.step(&mut rng).unwrap();
    s.step(&mut rng).unwrap();
    let err = s.step(&mut rng).unwrap_err();
    assert!(matches!(err, Error::Core(_)), "{err}");
}

#[test]
fn sweeps_with_the_axis_variances_block_allocate_nothing() {
    let block = AxisVariances {
        prior: InverseGamma::new(2.0, 16.0).unwrap(),
        values: [16.0, 16.0],
    };
    let mut s = ExtendedGibbs::new(problem(&paper_model(), 30, 8), block).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    s.step(&mut rng).unwrap();
    let info = allocation_counter::measure(|| {
        for _ in 0..20 {
            s.step(&mut rng).unwrap();
        }
    });
    assert_eq!(info.count_total, 0);
}

/// SBC of the per-axis variances block (`tests/common/calibration.rs`): each replication
/// draws `s1², s2² ~ IG(4, 48)`, a track with `R = diag(s1², s2²)` and whole and partial
/// gaps, and ranks both variances (log scale) and three states among 49 kept draws
/// (thinned by 2). R = 600, L = 49, B = 10, K = 5: power 0.94 against a posterior 20 %
/// too wide and 0.995 against 20 % too narrow, per quantity (computed, asserted); the
/// controls (the same draws spread 1.2x and 0.8x) must be rejected by a variance and by
/// a state.
#[test]
fn the_axis_variances_block_is_calibrated() {
    let (reps, draws, thin, bins, n) = (600usize, 49usize, 2usize, 10usize, 10usize);
    let prior_iv = InverseGamma::new(4.0, 48.0).unwrap();
    let base = paper_model();
    let prior = paper_prior();
    let states = [(0usize, 2usize), (n / 2, 1), (n, 0)];
    let per_rep: Vec<Vec<Vec<usize>>> = (0..reps)
        .into_par_iter()
        .map(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(31);
            rng.set_stream(r as u64);
            let v = [
                prior_iv.sample(&mut rng).unwrap(),
                prior_iv.sample(&mut rng).unwrap(),
            ];
            let truth = LinearGaussian::from_matrices(
                *base.transition(),
                *base.process_cov(),
                *base.observation(),
                Matrix2::new(v[0], 0.0, 0.0, v[1]),
            )
            .unwrap();
            let mut sim = simulate(&&truth, &prior, n, &mut rng).unwrap();
            with_gaps(&mut sim.fixes);
            let path: Vec<_> = std::iter::once(sim.initial)
                .chain(sim.states.iter().copied())
                .collect();
            let problem = StateSpace::new(base.clone(), prior, sim.fixes).unwrap();
            let block = AxisVariances {
                prior: prior_iv,
                values: [16.0, 16.0],
            };
            let settings = RunSettings::default()
                .with_chains(1)
                .with_iterations(100, draws * thin)
                .with_thin(thin)
                .with_seed(7 ^ r as u64)
                .with_parallel(false)
                .with_store(Store::Components(states.to_vec()));
            let post = run_chains(&settings, |_, _| {
                ExtendedGibbs::new(problem.clone(), block.clone())
            })
            .unwrap();
            let mut out = Vec::new();
            for (j, name) in NAMES.iter().enumerate() {
                let d = &post.parameter(*name).unwrap().chains[0];
                out.push(ranks_with_controls(d, v[j], Scale::Log, &[1.2, 0.8]));
            }
            for &(k, c) in &states {
                let d = &post.trace(k, c).unwrap().chains[0];
                out.push(ranks_with_controls(
                    d,
                    path[k][c],
                    Scale::Linear,
                    &[1.2, 0.8],
                ));
            }
            out
        })
        .collect();
    let k = 2 + states.len();
    let alpha = FAMILY_ALPHA / (2 * k) as f64;
    let (wide, narrow) = (
        power(1.2, reps, draws, bins, alpha),
        power(0.8, reps, draws, bins, alpha),
    );
    println!("power 1.2x {wide:.3}, 0.8x {narrow:.3}");
    assert!(wide > 0.9 && narrow > 0.9);
    let mut rejected = [[false; 2]; 3];
    for q in 0..k {
        for v in 0..3 {
            let ranks: Vec<usize> = per_rep.iter().map(|r| r[q][v]).collect();
            let verdict = test_ranks(&ranks, draws, bins, alpha, 99 ^ q as u64);
            println!("quantity {q}, variant {v}: {verdict}");
            if v == 0 {
                assert!(verdict.accepts(), "quantity {q} is miscalibrated");
            }
            rejected[v][usize::from(q >= 2)] |= !verdict.accepts();
        }
    }
    assert!(
        rejected[1] == [true, true] && rejected[2] == [true, true],
        "{rejected:?}"
    );
}

//! ESS per second of the present position under the range-bearing radar: the exact
//! particle-Gibbs sampler (PGAS) against JAGS on the same model and data (issue 17).
//!
//! The track is the one of `tests/particle_mixing.rs`: n = 50 fixes of a target passing
//! 60-200 m from a radar at the origin (range std 5 m, bearing std 0.02 rad), the fix at
//! k = 3 lost, the bearing at k = 6 and the range at k = 9 lost.
//!
//! ```sh
//! # 1. the data for JAGS, and PGAS's figure (one core, chains one after the other):
//! cargo run --release -p track-mcmc --example particle_vs_jags -- write /tmp/pg_jags
//! # 2. JAGS (Debian's jags and r-cran-rjags), same model, writes draws.csv and time.txt:
//! Rscript docs/jags/range_bearing.R /tmp/pg_jags
//! # 3. JAGS's draws through the same ESS estimator (rank-normalised bulk ESS):
//! cargo run --release -p track-mcmc --example particle_vs_jags -- compare /tmp/pg_jags
//! ```
//!
//! Both ESS figures come from `track_mcmc::diagnostics::ess_bulk` over the chains, and
//! both times are the CPU time (user + system) of the whole run, warm-up, JAGS's
//! compilation and adaptation included, each on one core: on a shared machine the wall
//! time measures the other processes. Linux only (the CPU time is read from
//! `/proc/self/stat`). Recorded in `docs/benchmarks/track-mcmc.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{
    ContinuousModel, Fix, Gaussian, Linearisation, NonlinearFilter, PaperModel, RangeBearing,
    simulate_observed,
};
use track_mcmc::diagnostics::{ess_bulk, split_rhat};
use track_mcmc::{ParticleGibbs, ParticleSettings, RunSettings, Store, run_particle_gibbs};

const N: usize = 50;
const CHAINS: usize = 4;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match (args.first().map(String::as_str), args.get(1)) {
        (Some("write"), Some(dir)) => write(Path::new(dir)),
        (Some("compare"), Some(dir)) => compare(Path::new(dir)),
        _ => Err("usage: particle_vs_jags write DIR | compare DIR".into()),
    }
}

struct Case {
    model: PaperModel,
    prior: Gaussian<f64, 4>,
    radar: RangeBearing<f64>,
    fixes: Vec<Fix<f64, 2>>,
}

fn case() -> Result<Case> {
    let model = PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5)?, 1.0, 4.0)?;
    let prior = Gaussian::new(
        Vector4::new(-150.0, 80.0, 5.0, -2.0),
        Matrix4::from_diagonal(&Vector4::new(100.0, 100.0, 1.0, 1.0)),
    )?;
    let radar = RangeBearing::new([0.0, 0.0], 5.0, 0.02)?;
    let sim = simulate_observed(
        &&model,
        &radar,
        &prior,
        N,
        &mut ChaCha8Rng::seed_from_u64(5),
    )?;
    let mut fixes = sim.fixes;
    // The gaps of `tests/common::with_gaps`.
    fixes[2] = Fix::missing();
    fixes[5] = Fix::partial([fixes[5].get(0), None]);
    fixes[8] = Fix::partial([None, fixes[8].get(1)]);
    Ok(Case {
        model,
        prior,
        radar,
        fixes,
    })
}

fn r_matrix(m: &Matrix4<f64>) -> String {
    // R fills column-major, as nalgebra stores.
    let v: Vec<String> = m.iter().map(|x| format!("{x:.17e}")).collect();
    format!("structure(c({}), .Dim = c(4L, 4L))", v.join(", "))
}

fn r_vector(v: impl IntoIterator<Item = Option<f64>>) -> String {
    let v: Vec<String> = v
        .into_iter()
        .map(|x| x.map_or_else(|| "NA".to_owned(), |x| format!("{x:.17e}")))
        .collect();
    format!("c({})", v.join(", "))
}

fn write(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let c = case()?;
    let mut data = String::new();
    writeln!(data, "n <- {N}")?;
    writeln!(data, "Tm <- {}", r_matrix(c.model.transition()))?;
    writeln!(data, "Q <- {}", r_matrix(c.model.process_cov()))?;
    writeln!(
        data,
        "m0 <- {}",
        r_vector(c.prior.mean.iter().map(|&x| Some(x)))
    )?;
    writeln!(data, "P0 <- {}", r_matrix(&c.prior.cov))?;
    writeln!(data, "range_sd <- 5")?;
    writeln!(data, "bearing_sd <- 0.02")?;
    writeln!(
        data,
        "range <- {}",
        r_vector(c.fixes.iter().map(|f| f.get(0)))
    )?;
    writeln!(
        data,
        "bearing <- {}",
        r_vector(c.fixes.iter().map(|f| f.get(1)))
    )?;
    // JAGS's initial paths: the UKF-RTS smoother's means and standard deviations (the
    // R script draws each chain's start from them), the start PGAS's `x_0` proposal
    // uses too.
    let ukf = NonlinearFilter::new(&c.model, &c.radar, Linearisation::default())?;
    let smoothed = ukf.smooth(&ukf.filter(&c.prior, &c.fixes)?)?;
    let (mut mean, mut sd) = (Vec::new(), Vec::new());
    for g in &smoothed.states {
        for i in 0..4 {
            mean.push(Some(g.mean[i]));
            sd.push(Some(g.cov[(i, i)].sqrt()));
        }
    }
    writeln!(data, "x_init <- matrix({}, 4)", r_vector(mean))?;
    writeln!(data, "x_init_sd <- matrix({}, 4)", r_vector(sd))?;
    std::fs::write(dir.join("data.R"), data)?;

    // PGAS alone (the default before the joint path move), for the before/after figure.
    let alone = ParticleSettings {
        path_move_inflation: None,
        ..ParticleSettings::default()
    };
    let (ess, rhat, seconds) = pgas(&c, alone)?;
    println!(
        "PGAS alone (no path move): bulk ESS of px at t_p {ess:.0} (split R-hat {rhat:.3}) \
         in {seconds:.2} CPU s = {:.0} ESS/s",
        ess / seconds
    );
    let (ess, rhat, seconds) = pgas(&c, ParticleSettings::default())?;
    let rate = ess / seconds;
    let line = format!("{ess} {seconds}\n");
    std::fs::write(dir.join("pgas.txt"), line)?;
    println!(
        "PGAS + path move (default; 64 particles, {CHAINS} chains x (100 + 2000) sweeps, one core): \
         bulk ESS of px at t_p {ess:.0} (split R-hat {rhat:.3}) in {seconds:.2} CPU s = \
         {rate:.0} ESS/s"
    );
    println!("wrote {}", dir.join("data.R").display());
    Ok(())
}

fn pgas(c: &Case, settings: ParticleSettings) -> Result<(f64, f64, f64)> {
    let pg = ParticleGibbs::new(c.model.clone(), c.radar, c.prior, c.fixes.clone(), settings)?;
    let run = RunSettings::default()
        .with_chains(CHAINS)
        .with_iterations(100, 2000)
        .with_seed(11)
        .with_parallel(false)
        .with_store(Store::Components(vec![(N, 0)]));
    let (start, cpu0) = (Instant::now(), cpu_seconds()?);
    let post = run_particle_gibbs(&pg, &run)?;
    let seconds = cpu_seconds()? - cpu0;
    println!("(wall {:.2} s)", start.elapsed().as_secs_f64());
    let d = post.diagnostics(N, 0).ok_or("px at t_p was stored")??;
    Ok((d.ess_bulk, d.rhat, seconds))
}

/// The process's CPU time (user + system, seconds) from `/proc/self/stat` (fields 14
/// and 15, in clock ticks of 1/100 s, Linux's `USER_HZ`).
fn cpu_seconds() -> Result<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat")?;
    // The command name (field 2) is in parentheses and may hold spaces: skip past it.
    let rest = stat.rsplit_once(')').ok_or("/proc/self/stat: no ')'")?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // `rest` starts at field 3, so fields 14 and 15 are at indices 11 and 12.
    let ticks = |i: usize| -> Result<f64> {
        Ok(fields
            .get(i)
            .ok_or("/proc/self/stat: too few fields")?
            .parse::<f64>()?)
    };
    Ok((ticks(11)? + ticks(12)?) / 100.0)
}

fn compare(dir: &Path) -> Result<()> {
    let read = |name: &str| -> Result<String> {
        let p: PathBuf = dir.join(name);
        std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()).into())
    };
    let pg = read("pgas.txt")?;
    let mut pg = pg.split_whitespace().map(str::parse::<f64>);
    let (pg_ess, pg_s) = match (pg.next(), pg.next()) {
        (Some(Ok(e)), Some(Ok(s))) => (e, s),
        _ => return Err("pgas.txt: expected 'ess seconds'".into()),
    };
    let jags_s: f64 = read("time.txt")?.trim().parse()?;
    // draws.csv: header `chain,px`, one row per kept iteration.
    let mut chains: Vec<Vec<f64>> = Vec::new();
    for (i, line) in read("draws.csv")?.lines().enumerate().skip(1) {
        let mut f = line.split(',');
        let (Some(chain), Some(px)) = (f.next(), f.next()) else {
            return Err(format!("draws.csv line {}: expected 'chain,px'", i + 1).into());
        };
        let chain: usize = chain.trim().parse()?;
        if chain == 0 {
            return Err(format!("draws.csv line {}: chains are numbered from 1", i + 1).into());
        }
        if chains.len() < chain {
            chains.resize(chain, Vec::new());
        }
        chains[chain - 1].push(px.trim().parse()?);
    }
    let jags_ess = ess_bulk(&chains)?;
    let jags_rhat = split_rhat(&chains)?;
    let (pg_rate, jags_rate) = (pg_ess / pg_s, jags_ess / jags_s);
    println!("sampler   bulk ESS   CPU s       ESS/s");
    println!("PGAS      {pg_ess:>8.0}  {pg_s:>8.2}  {pg_rate:>8.0}");
    println!(
        "JAGS      {jags_ess:>8.0}  {jags_s:>8.2}  {jags_rate:>8.1}   (split R-hat {jags_rhat:.3})"
    );
    println!("PGAS / JAGS ESS per second: {:.0}x", pg_rate / jags_rate);
    Ok(())
}

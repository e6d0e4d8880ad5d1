//! The maximum-likelihood fit of `benches/benches/fit.rs` timed by the thread's CPU time
//! as well as by wall time: on the shared machine, other processes stretch the wall time
//! of a single-threaded fit by the load, not its CPU time. Rounds of `BATCH` fits each
//! (the CPU clock ticks every 10 ms, so a batch spans about 100 ticks), medians over
//! rounds. Linux only (reads `/proc/thread-self/stat`). Three logs of 1000 fixes: regular,
//! irregular intervals that repeat (`benches::paper::irregular_lost_log`) and clock jitter
//! with every interval distinct (`benches::paper::jittered_lost_log`), the last two with
//! lost and partial fixes.
//!
//! `cargo run --release -p benches --bin fit_cpu [ROUNDS [CASE]]` (default 7 rounds, every
//! case; `CASE` keeps the cases whose name contains it, e.g. `jittered`).

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{FitSettings, FixTimes, MaximumLikelihood, ViscousParameters, simulate};

/// Fits per round.
const BATCH: usize = 25;

/// The calling thread's CPU time (user + system), seconds, from `/proc/thread-self/stat`
/// (fields 14 and 15, in clock ticks of 1/100 s: `_SC_CLK_TCK` is 100 on Linux).
fn thread_cpu_seconds() -> Result<f64, Box<dyn std::error::Error>> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat")?;
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    let rest = stat.rsplit_once(')').ok_or("no ')' in stat")?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // `rest` starts at field 3.
    let utime: f64 = fields.get(11).ok_or("no utime")?.parse()?;
    let stime: f64 = fields.get(12).ok_or("no stime")?.parse()?;
    Ok((utime + stime) / 100.0)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rounds: usize = match std::env::args().nth(1) {
        Some(r) => r.parse()?,
        None => 7,
    };
    let model = benches::paper::model()?;
    let prior = benches::paper::prior()?;
    let start = ViscousParameters {
        viscosity: 0.2,
        accel_psd: 0.25,
        meas_std: 8.0,
    };
    let regular = simulate(&&model, &prior, 1000, &mut ChaCha8Rng::seed_from_u64(14))?.fixes;
    let (times, irregular) = benches::paper::irregular_lost_log(1000, 14)?;
    let (jittered_times, jittered) = benches::paper::jittered_lost_log(1000, 14)?;
    let cases = [
        (
            "fit/1000 (regular)",
            MaximumLikelihood::<4, 2>::new(&regular, &prior, FixTimes::Regular { dt: 1.0 })?,
        ),
        (
            "fit_irregular_lost/1000",
            MaximumLikelihood::<4, 2>::new(
                &irregular,
                &prior,
                FixTimes::Timestamped {
                    t0: 0.0,
                    times: &times,
                },
            )?,
        ),
        (
            "fit_jittered_lost/1000",
            MaximumLikelihood::<4, 2>::new(
                &jittered,
                &prior,
                FixTimes::Timestamped {
                    t0: 0.0,
                    times: &jittered_times,
                },
            )?,
        ),
    ];
    println!("median over {rounds} rounds of {BATCH} fits: per fit, CPU and wall");
    // An optional second argument keeps only the cases whose name contains it.
    let only = std::env::args().nth(2).unwrap_or_default();
    for (name, ml) in cases
        .iter()
        .filter(|(name, _)| name.contains(only.as_str()))
    {
        let report = ml.fit(&start, &FitSettings::default())?;
        let (mut cpu, mut wall) = (Vec::new(), Vec::new());
        for _ in 0..rounds {
            let (c0, w0) = (thread_cpu_seconds()?, Instant::now());
            for _ in 0..BATCH {
                std::hint::black_box(
                    ml.fit(std::hint::black_box(&start), &FitSettings::default())?,
                );
            }
            wall.push(w0.elapsed().as_secs_f64() / BATCH as f64);
            cpu.push((thread_cpu_seconds()? - c0) / BATCH as f64);
        }
        let (c0, w0) = (thread_cpu_seconds()?, Instant::now());
        for _ in 0..BATCH * 20 {
            std::hint::black_box(ml.log_likelihood(std::hint::black_box(&start))?);
        }
        let pass_wall = w0.elapsed().as_secs_f64() / (BATCH * 20) as f64;
        let pass_cpu = (thread_cpu_seconds()? - c0) / (BATCH * 20) as f64;
        println!(
            "{name:<26} {} iterations: CPU {:.1} ms, wall {:.1} ms; one log-likelihood pass CPU \
             {:.0} µs, wall {:.0} µs",
            report.iterations,
            median(&mut cpu) * 1e3,
            median(&mut wall) * 1e3,
            pass_cpu * 1e6,
            pass_wall * 1e6
        );
    }
    Ok(())
}

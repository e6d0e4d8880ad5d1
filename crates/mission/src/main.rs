//! `swarm-mission`: track a target from radar fixes, sample its path, plan drone commands
//! and run closed-loop surveillance missions. Without arguments it runs the embedded
//! paper-like scenario and writes a report and figures to `out/`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mission::{
    Culprit, Error, Limits, Measurements, Need, Output, Report, SampleSettings, SamplerKind,
    Scenario, ScenarioCommand, TargetSpec, full_report, monte_carlo, monte_carlo_report,
    plan_report, run_report,
};

#[derive(Debug, Parser)]
#[command(
    name = "swarm-mission",
    version,
    about = "Cooperative drone surveillance: Kalman and Gibbs target tracking, swarm planning, closed-loop missions",
    long_about = "Without a subcommand, runs a scenario end to end (the embedded paper-like \
                  one unless --scenario is given): tracking with the Kalman filter and a Gibbs \
                  sampler, plans for the three utilities, a closed-loop mission; prints a \
                  summary table and writes CSVs, summary.json, report.md and SVG figures.\n\n\
                  Exit codes: 0 success, 1 numerical failure, 2 bad input (the message names \
                  the file, the line and the field), including an input that would need more \
                  than --max-memory or --max-work (estimated before anything is computed). \
                  Warnings (a plan stopped on its budget, a Gibbs sampler that has not \
                  mixed) go to stderr."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Output folder of the default run.
    #[arg(long, default_value = "out", global = false)]
    out: PathBuf,
    /// A scenario file for the default run (default: the embedded paper-like scenario).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Print the embedded scenario (a template for your own) and exit.
    #[arg(long)]
    print_scenario: bool,
    /// The most memory a command may need (estimated from its inputs before anything is
    /// computed): bytes, or with a unit K, M, G, T (powers of 1024).
    #[arg(long, global = true, value_name = "SIZE", default_value = "4G", value_parser = parse_size, allow_negative_numbers = true)]
    max_memory: f64,
    /// The most work a command may need, in elementary operations (estimated from its
    /// inputs before anything is computed; 1e12 is 250 default runs, or 10^10 state updates
    /// of `sample`).
    #[arg(long, global = true, value_name = "N", default_value = "1e12", value_parser = parse_work, allow_negative_numbers = true)]
    max_work: f64,
}

/// The most worker threads `--threads` accepts (each reserves a stack).
const MAX_THREADS: usize = 4096;

fn parse_size(s: &str) -> Result<f64, String> {
    Limits::parse_size(s)
}

fn parse_work(s: &str) -> Result<f64, String> {
    Limits::parse_work(s)
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum MethodArg {
    /// Global nearest neighbour (an optimal assignment per scan).
    Gnn,
    /// Joint probabilistic data association (exact per cluster of gated tracks).
    Jpda,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SamplerArg {
    /// Forward-filtering backward-sampling (blocked Gibbs, exact joint draws).
    Ffbs,
    /// Single-site Gibbs (JAGS's way).
    SingleSite,
    /// Particle Gibbs with ancestor sampling: exact under a range-bearing radar.
    Pgas,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum FilterArg {
    /// Extended Kalman filter, extended RTS smoother.
    Ekf,
    /// Iterated EKF (Gauss-Newton update), extended RTS smoother.
    Iekf,
    /// Unscented Kalman filter (scaled sigma points), unscented RTS smoother.
    Ukf,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Kalman filter, RTS smoother and forecast of a radar log.
    Track {
        /// The target model (M.toml).
        #[arg(long)]
        model: PathBuf,
        /// The radar log (k,y1,y2 or t,y1,y2; k,range,bearing or t,range,bearing for a
        /// range-bearing radar, the bearing in radians).
        #[arg(long)]
        measurements: PathBuf,
        /// Forecast horizon H (steps); 0 for none.
        #[arg(long, default_value_t = 6)]
        forecast: usize,
        /// The drones' sensor fixes to fuse with the radar's (header
        /// k,drone,z1,z2,drone_x,drone_y,drone_std: the target relative to the drone, the
        /// drone's own position estimate and its std, metres; `drone` a `[[drones]]` name of
        /// the model file, whose `[drones.sensor]` gives the fix's covariance; see
        /// docs/drone-fixes.md). Cartesian radar and Kalman filter only.
        #[arg(long, value_name = "F.csv")]
        drone_fixes: Option<PathBuf>,
        /// The target's known commands (header k,u1,u2: the acceleration on each position
        /// axis, m/s², held from the fix before step k to fix k; rows k = 1..n, or
        /// 1..n+H to drive the forecast too; docs/cli.md). Cartesian radar and Kalman
        /// filter only.
        #[arg(long, value_name = "U.csv")]
        commands: Option<PathBuf>,
        /// The nonlinear filter (and its smoother) for a range-bearing radar [default: ukf];
        /// with the Cartesian radar the Kalman filter runs unless this is given.
        #[arg(long, value_enum)]
        filter: Option<FilterArg>,
        /// The UKF's sigma-point spread alpha (> 0) [default: 1].
        #[arg(long, value_name = "A", allow_negative_numbers = true)]
        ukf_alpha: Option<f64>,
        /// The UKF's prior-knowledge weight beta [default: 2].
        #[arg(long, value_name = "B", allow_negative_numbers = true)]
        ukf_beta: Option<f64>,
        /// The UKF's secondary scaling kappa (4 + kappa > 0) [default: 0].
        #[arg(long, value_name = "K", allow_negative_numbers = true)]
        ukf_kappa: Option<f64>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Gibbs sampling of the target's path (the Bayesian network of the paper's Fig. 1).
    Sample {
        /// The target model (M.toml).
        #[arg(long)]
        model: PathBuf,
        /// The radar log (k,y1,y2 or t,y1,y2).
        #[arg(long)]
        measurements: PathBuf,
        /// The sampler [default: ffbs; pgas for a range-bearing radar].
        #[arg(long, value_enum)]
        sampler: Option<SamplerArg>,
        /// The drones' sensor fixes, children of the target's state like the radar's (as
        /// track --drone-fixes; docs/drone-fixes.md). --sampler ffbs or single-site only.
        #[arg(long, value_name = "F.csv")]
        drone_fixes: Option<PathBuf>,
        /// The target's known commands (as track --commands: header k,u1,u2, the
        /// acceleration on each position axis, m/s², held from the fix before step k to
        /// fix k; rows k = 1..n, or 1..n+H to drive the posterior predictive too;
        /// docs/cli.md). --sampler ffbs or single-site with the Cartesian radar, not with
        /// --drone-fixes.
        #[arg(long, value_name = "U.csv")]
        commands: Option<PathBuf>,
        /// Particles per sweep of --sampler pgas (>= 2).
        #[arg(long, default_value_t = 64)]
        particles: usize,
        /// Number of chains.
        #[arg(long, default_value_t = 4)]
        chains: usize,
        /// Warm-up sweeps per chain.
        #[arg(long, default_value_t = 500)]
        warmup: usize,
        /// Kept draws per chain (the chain runs draws x thin sweeps after the warm-up).
        #[arg(long, default_value_t = 1000)]
        draws: usize,
        /// Keep every THIN-th sweep after the warm-up.
        #[arg(long, default_value_t = 1, value_name = "THIN")]
        thin: usize,
        /// Seed of the chains' streams.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Learn the noise levels q and meas_std^2 (the model's values are the starting
        /// values); needs --sampler ffbs and --warmup >= 200.
        #[arg(long)]
        learn_noise: bool,
        /// Student-t radar noise with NU > 0 degrees of freedom (a latent weight per fix,
        /// written to fix_weights.csv); needs --sampler ffbs.
        #[arg(long, value_name = "NU", allow_negative_numbers = true)]
        student_t: Option<f64>,
        /// Posterior-predictive horizon H (steps); 0 for none.
        #[arg(long, default_value_t = 6)]
        forecast: usize,
        /// The most draw values kept for R-hat and ESS of the states x_0..x_n: all states
        /// when they fit, else evenly spaced ones and x_n (means and sds of every state
        /// are always computed).
        #[arg(long, default_value_t = mission::DIAGNOSTIC_BUDGET, value_name = "VALUES")]
        diagnostic_budget: usize,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Maximum-likelihood estimates of the model's viscosity, accel_psd and meas_std (a
    /// continuous target table; its values are the starting point), with standard errors.
    Fit {
        /// The target model (M.toml, continuous form).
        #[arg(long)]
        model: PathBuf,
        /// The radar log (k,y1,y2 or t,y1,y2).
        #[arg(long)]
        measurements: PathBuf,
        /// The target's known commands (header k,u1,u2, rows k = 1..n: the acceleration
        /// on each position axis, m/s², held from the fix before step k to fix k; as
        /// track --commands, docs/cli.md).
        #[arg(long, value_name = "U.csv")]
        commands: Option<PathBuf>,
        /// The most iterations of the optimiser (BFGS, >= 1); a fit that has not
        /// converged by then exits 2 with its last state and writes nothing.
        #[arg(long, value_name = "N", default_value_t = track_core::FitSettings::default().max_iterations)]
        max_iterations: u64,
        /// Output folder: fit.json and the fitted model (under the model file's name).
        #[arg(long)]
        out: PathBuf,
    },
    /// Plan the drones' commands at the present of a scenario.
    Plan {
        /// The scenario (S.toml); default: the embedded paper-like scenario.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Plan for all three utilities (and draw them side by side).
        #[arg(long)]
        all_utilities: bool,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run a closed-loop mission of a scenario (or N of them).
    Run {
        /// The scenario (S.toml); default: the embedded paper-like scenario.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Repeat the mission N times with the seeds seed, seed + 1, ... and report the
        /// mean and spread of the metrics.
        #[arg(long, value_name = "N")]
        monte_carlo: Option<usize>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Several targets from unlabelled detections with clutter: association, M-of-N
    /// track management; writes tracks.csv, summary.json and tracks.svg.
    Associate {
        /// The model (M.toml, with optional detections, area and tracks sections).
        #[arg(long)]
        model: PathBuf,
        /// The detections (k,y1,y2, several rows per k; `k,,` for a scan with none).
        #[arg(long)]
        measurements: PathBuf,
        /// The association method.
        #[arg(long, value_enum, default_value = "gnn")]
        method: MethodArg,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
}

/// The nonlinear filter chosen on the command line: `--filter`, with the UKF's
/// `--ukf-*` parameters (which imply `--filter ukf` when it is not given).
fn filter_choice(
    filter: Option<FilterArg>,
    alpha: Option<f64>,
    beta: Option<f64>,
    kappa: Option<f64>,
) -> Result<Option<track_core::Linearisation<f64>>, Error> {
    use track_core::{Iterations, Linearisation, SigmaPoints};
    let ukf_given = [
        ("--ukf-alpha", alpha),
        ("--ukf-beta", beta),
        ("--ukf-kappa", kappa),
    ]
    .into_iter()
    .find(|(_, v)| v.is_some());
    let chosen = match (filter, ukf_given) {
        (Some(FilterArg::Ekf | FilterArg::Iekf), Some((option, _))) => {
            return Err(Error::InvalidOption {
                option,
                message: "the sigma-point parameters apply to --filter ukf only".into(),
            });
        }
        (Some(FilterArg::Ekf), None) => Some(Linearisation::Extended),
        (Some(FilterArg::Iekf), None) => Some(Linearisation::Iterated(Iterations::default())),
        (Some(FilterArg::Ukf), _) | (None, Some(_)) => {
            let d = SigmaPoints::default();
            Some(Linearisation::Unscented(SigmaPoints {
                alpha: alpha.unwrap_or(d.alpha),
                beta: beta.unwrap_or(d.beta),
                kappa: kappa.unwrap_or(d.kappa),
            }))
        }
        (None, None) => None,
    };
    if let Some(f) = &chosen {
        mission::check_filter(f)?;
    }
    Ok(chosen)
}

fn load_scenario(path: Option<&Path>, seed: Option<u64>) -> Result<Scenario, Error> {
    let scn = match path {
        Some(p) => Scenario::from_file(p)?,
        None => Scenario::paper()?,
    };
    Ok(match seed {
        Some(s) => scn.with_seed(s),
        None => scn,
    })
}

fn finish(mut report: Report, scenario: Option<&Path>, out: &Path) -> Result<(), Error> {
    if let Some(s) = scenario {
        report.output.add_input(s);
    }
    report.output.commit(out)?;
    print!("{}", report.table);
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    let names: Vec<&str> = report.output.names().collect();
    println!(
        "wrote {} files to {}: {}",
        names.len(),
        out.display(),
        names.join(", ")
    );
    Ok(())
}

fn execute(cli: Cli) -> Result<(), Error> {
    let limits = Limits {
        max_memory: cli.max_memory,
        max_work: cli.max_work,
    };
    if cli.print_scenario {
        print!("{}", mission::DEFAULT_SCENARIO);
        return Ok(());
    }
    match cli.command {
        None => {
            Output::check_destination(&cli.out)?;
            let mut scn = load_scenario(cli.scenario.as_deref(), None)?;
            // The default run's Gibbs step is checked against the same limits.
            scn.sampler.limits = limits;
            scn.check_limits(&limits, ScenarioCommand::Report)?;
            finish(full_report(&scn)?, cli.scenario.as_deref(), &cli.out)
        }
        Some(Command::Track {
            model,
            measurements,
            forecast,
            drone_fixes,
            commands,
            filter,
            ukf_alpha,
            ukf_beta,
            ukf_kappa,
            out,
        }) => {
            let filter = filter_choice(filter, ukf_alpha, ukf_beta, ukf_kappa)?;
            if commands.is_some() && (filter.is_some() || drone_fixes.is_some()) {
                return Err(Error::InvalidOption {
                    option: "--commands",
                    message: "commands are taken by the Kalman filter of the radar alone: \
                              leave out --filter, --ukf-* and --drone-fixes"
                        .into(),
                });
            }
            Output::check_destination(&out)?;
            let spec = TargetSpec::from_file(&model)?;
            let meas = Measurements::read(&measurements, &limits)?;
            // The log itself passed the reader's check: what is left is the forecast.
            limits.check(&Need::track(
                meas.len(),
                forecast,
                Culprit::flag("--forecast"),
            ))?;
            let result = match (&drone_fixes, &commands) {
                (None, Some(path)) => {
                    let commands = mission::Commands::read(path, meas.len(), forecast)?;
                    mission::track_commanded(&spec, &meas, forecast, &commands, &model)?
                }
                (None, None) => mission::track_with(&spec, &meas, forecast, filter)?,
                (Some(path), _) => {
                    if filter.is_some() {
                        return Err(Error::InvalidOption {
                            option: "--drone-fixes",
                            message: "drone fixes are fused by the Kalman filter of the \
                                      Cartesian radar: leave out --filter and --ukf-*"
                                .into(),
                        });
                    }
                    let drones = mission::ModelDrone::from_model_file(&model)?;
                    let fixes = mission::DroneFixes::read(path, &drones, &meas)?;
                    mission::track_fused(&spec, &meas, &fixes, forecast)?
                }
            };
            let mut output = result.output();
            output.add_input(&model);
            output.add_input(&measurements);
            if let Some(path) = &drone_fixes {
                output.add_input(path);
            }
            if let Some(path) = &commands {
                output.add_input(path);
            }
            output.commit(&out)?;
            println!(
                "track: {} fixes{}, log-likelihood {:.4}; wrote {} to {}",
                result.n(),
                if result.drone_fixes > 0 {
                    format!(" and {} drone fixes", result.drone_fixes)
                } else {
                    String::new()
                },
                result.filtered.log_likelihood,
                output.names().collect::<Vec<_>>().join(", "),
                out.display()
            );
            Ok(())
        }
        Some(Command::Sample {
            model,
            measurements,
            sampler,
            drone_fixes,
            commands,
            particles,
            chains,
            warmup,
            draws,
            thin,
            seed,
            learn_noise,
            student_t,
            forecast,
            diagnostic_budget,
            out,
        }) => {
            let clock = Instant::now();
            let mut settings = SampleSettings {
                sampler: match sampler {
                    Some(SamplerArg::Ffbs) | None => SamplerKind::Ffbs,
                    Some(SamplerArg::SingleSite) => SamplerKind::SingleSite,
                    Some(SamplerArg::Pgas) => SamplerKind::ParticleGibbs,
                },
                particles,
                chains,
                warmup,
                draws,
                seed,
                thin,
                forecast,
                learn_noise,
                student_t,
                diagnostic_budget,
                limits,
            };
            // The options are checked before the files are read: a bad option (or one
            // whose cost exceeds a limit whatever the log) fails fast. Without --sampler
            // the sampler follows the model's radar, so the warm-up that only FFBS's
            // collapsed move needs is checked by `sample` once it is known.
            if sampler.is_none() {
                let mut early = settings.clone();
                early.warmup = early.warmup.max(SampleSettings::NOISE_WARMUP);
                early.validate()?;
            } else {
                settings.validate()?;
            }
            if commands.is_some() && drone_fixes.is_some() {
                return Err(Error::InvalidOption {
                    option: "--commands",
                    message: "commands are sampled with the radar's fixes alone: leave out \
                              --drone-fixes"
                        .into(),
                });
            }
            Output::check_destination(&out)?;
            let spec = TargetSpec::from_file(&model)?;
            if sampler.is_none() {
                // The default follows the model's radar (`sample` checks it again).
                settings.sampler = SamplerKind::default_for(&spec);
            }
            if commands.is_some() {
                // Before the files are read (`sample_commanded` checks it again).
                mission::check_commands_sampler(&spec, &settings)?;
            }
            let meas = Measurements::read(&measurements, &limits)?;
            let mut result = match (&drone_fixes, &commands) {
                (None, None) => mission::sample(&spec, &meas, &settings)?,
                (None, Some(path)) => {
                    let commands = mission::Commands::read(path, meas.len(), forecast)?;
                    mission::sample_commanded(&spec, &meas, &commands, &model, &settings)?
                }
                (Some(path), _) => {
                    let drones = mission::ModelDrone::from_model_file(&model)?;
                    let fixes = mission::DroneFixes::read(path, &drones, &meas)?;
                    mission::sample_fused(&spec, &meas, &fixes, &settings)?
                }
            };
            result.started = clock;
            let mut output = result.output();
            output.add_input(&model);
            output.add_input(&measurements);
            for path in drone_fixes.iter().chain(&commands) {
                output.add_input(path);
            }
            output.commit(&out)?;
            let noise = result.noise.map_or(String::new(), |n| {
                n.levels()
                    .iter()
                    .map(|(name, p)| {
                        format!("; {name} {:.4} [{:.4}, {:.4}]", p.mean, p.q025, p.q975)
                    })
                    .collect::<Vec<_>>()
                    .join("")
            });
            for w in result.warnings() {
                eprintln!("{}", w.message());
            }
            println!(
                "sample ({}): {} chains x {} draws, sampled in {:.3} s, {:.3} s in all; min ESS \
                 {:.0}, max R-hat {:.4}{}; wrote {} to {}",
                settings.sampler.name(),
                chains,
                draws,
                result.seconds,
                clock.elapsed().as_secs_f64(),
                result.min_ess(),
                result.max_rhat(),
                noise,
                output.names().collect::<Vec<_>>().join(", "),
                out.display()
            );
            Ok(())
        }
        Some(Command::Fit {
            model,
            measurements,
            commands,
            max_iterations,
            out,
        }) => {
            if max_iterations == 0 {
                return Err(Error::InvalidOption {
                    option: "--max-iterations",
                    message: "0: the optimiser needs at least 1 iteration".into(),
                });
            }
            let settings = track_core::FitSettings {
                max_iterations,
                ..track_core::FitSettings::default()
            };
            Output::check_destination(&out)?;
            let spec = TargetSpec::from_file(&model)?;
            let meas = Measurements::read(&measurements, &limits)?;
            // About 250 filter passes for a fit (16 BFGS iterations, measured at
            // n = 1000): the log's length is what scales it.
            let mut need = Need::track(
                meas.len(),
                0,
                Culprit::Field(mission::Location::file(&measurements).with_field("k")),
            )
            .repeated(mission::FIT_FILTER_PASSES);
            need.what = format!("fitting the model to {} fixes", meas.len());
            limits.check(&need)?;
            let commands = match &commands {
                Some(path) => Some(mission::Commands::read(path, meas.len(), 0)?),
                None => None,
            };
            let result = mission::fit_with(&spec, &meas, &model, &settings, commands.as_ref())?;
            let mut output = result.output();
            output.add_input(&model);
            output.add_input(&measurements);
            if let Some(c) = &commands {
                output.add_input(&c.source);
            }
            output.commit(&out)?;
            let r = &result.report;
            println!(
                "fit: {} fixes, {} iterations; viscosity {:.6} ± {:.6}, accel_psd {:.6} ± {:.6}, \
                 meas_std {:.6} ± {:.6}; log-likelihood {:.4} (start {:.4}); wrote {} to {}",
                result.n,
                r.iterations,
                r.viscosity.estimate,
                r.viscosity.std_error,
                r.accel_psd.estimate,
                r.accel_psd.std_error,
                r.meas_std.estimate,
                r.meas_std.std_error,
                r.log_likelihood,
                result.start_log_likelihood,
                output.names().collect::<Vec<_>>().join(", "),
                out.display()
            );
            Ok(())
        }
        Some(Command::Plan {
            scenario,
            all_utilities,
            seed,
            out,
        }) => {
            Output::check_destination(&out)?;
            let scn = load_scenario(scenario.as_deref(), seed)?;
            scn.check_limits(&limits, ScenarioCommand::Plan { all_utilities })?;
            finish(plan_report(&scn, all_utilities)?, scenario.as_deref(), &out)
        }
        Some(Command::Associate {
            model,
            measurements,
            method,
            out,
        }) => associate_command(&model, &measurements, method, &out),
        Some(Command::Run {
            scenario,
            monte_carlo: runs,
            seed,
            threads,
            out,
        }) => {
            Output::check_destination(&out)?;
            let scn = load_scenario(scenario.as_deref(), seed)?;
            if let Some(t) = threads {
                if t == 0 || t > MAX_THREADS {
                    return Err(Error::InvalidOption {
                        option: "--threads",
                        message: format!("{t}: expected 1 to {MAX_THREADS} threads"),
                    });
                }
                // Only fails if a global pool already exists, which it does not here.
                let _ = rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build_global();
            }
            let command = match runs {
                None | Some(0) => ScenarioCommand::Run,
                Some(n) => ScenarioCommand::MonteCarlo {
                    runs: n,
                    threads: rayon::current_num_threads(),
                },
            };
            if let Err(Error::TooLarge {
                culprit,
                what,
                resource,
                estimate,
                limit,
            }) = scn.check_limits(&limits, command)
            {
                // Blame the repetition when one mission alone fits.
                let one = scn.check_limits(&limits, ScenarioCommand::Run).is_ok();
                return Err(Error::TooLarge {
                    culprit: if one {
                        Culprit::flag("--monte-carlo")
                    } else {
                        culprit
                    },
                    what,
                    resource,
                    estimate,
                    limit,
                });
            }
            match runs {
                None => finish(run_report(&scn)?, scenario.as_deref(), &out),
                Some(0) => Err(Error::InvalidOption {
                    option: "--monte-carlo",
                    message: "at least 1 run is needed".into(),
                }),
                Some(n) => {
                    let bar = if std::io::stderr().is_terminal() && n > 1 {
                        ProgressBar::with_draw_target(Some(n as u64), ProgressDrawTarget::stderr())
                    } else {
                        ProgressBar::hidden()
                    };
                    if let Ok(style) = ProgressStyle::with_template(
                        "{prefix} [{bar:40}] {pos}/{len} missions, {elapsed} (eta {eta})",
                    ) {
                        bar.set_style(style.progress_chars("=> "));
                    }
                    bar.set_prefix("run");
                    let clock = Instant::now();
                    let mc = monte_carlo(&scn, n, &|| bar.inc(1))?;
                    bar.finish_and_clear();
                    finish(
                        monte_carlo_report(&scn, &mc, clock.elapsed().as_secs_f64()),
                        scenario.as_deref(),
                        &out,
                    )
                }
            }
        }
    }
}

fn associate_command(
    model: &Path,
    measurements: &Path,
    method: MethodArg,
    out: &Path,
) -> Result<(), Error> {
    Output::check_destination(out)?;
    let spec = mission::MultiTargetSpec::from_file(model)?;
    let log = mission::DetectionLog::read(measurements)?;
    let method = match method {
        MethodArg::Gnn => mission::AssociationMethod::Gnn,
        MethodArg::Jpda => mission::AssociationMethod::Jpda,
    };
    let result = mission::associate(&spec, &log, method)?;
    let mut output = result.output()?;
    output.add_input(model);
    output.add_input(measurements);
    output.commit(out)?;
    println!(
        "associate ({}): {} scans, {} confirmed tracks; wrote {} to {}",
        method.name(),
        result.scans.len(),
        result.track_ids().len(),
        output.names().collect::<Vec<_>>().join(", "),
        out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match execute(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

//! Honest plan values: a plan's expected utility re-estimated on scenarios independent
//! of the ones it was chosen on.
//!
//! A planner picks the candidate of largest sample average `J` on its scenarios, so the
//! reported `J(u*)` is biased upward (the winner's curse, or optimiser's curse: the
//! maximum of noisy estimates overestimates the estimate of the maximiser). On a fresh
//! scenario set drawn independently of the plan, the sample average is an unbiased
//! estimate of the plan's expected utility, with the usual standard error.

use rand::Rng;
use swarm_dyn::Command;
use utility::{Estimate, Utility};

use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::problem::Problem;
use crate::scenarios::PlanningScenarios;

/// The expected mission utility of drone-major `commands` (`commands[i T + k]`) on the
/// given scenarios, with its Monte Carlo standard error: the planner's own objective
/// `J(u)` (see [`Problem`]) for one candidate.
///
/// # Errors
///
/// [`Error::DimensionMismatch`] when `commands` is not `Nd T` long or the scenarios are
/// not for this problem; [`Error::Dynamics`] for a command checked against a looser
/// speed limit than its drone's; numerical errors of the lower crates.
pub fn evaluate_commands<U, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    scenarios: &PlanningScenarios<D>,
    commands: &[Command<D>],
) -> Result<Estimate>
where
    U: Utility<D> + Sync + ?Sized,
{
    check_commands(problem, commands)?;
    let mut engine = Engine::new(problem, scenarios)?;
    engine.incumbent(commands.to_vec())?.estimate()
}

/// The mission utility of drone-major `commands` in each of the given scenarios, `J_s(u)`,
/// `s = 1..N` (discounted sum over the horizon): for paired comparisons of plans on
/// common scenarios (the paired standard error of `J(a) - J(b)` is the standard error of
/// the per-scenario differences).
///
/// # Errors
///
/// As [`evaluate_commands`].
pub fn scenario_values<U, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    scenarios: &PlanningScenarios<D>,
    commands: &[Command<D>],
) -> Result<Vec<f64>>
where
    U: Utility<D> + Sync + ?Sized,
{
    check_commands(problem, commands)?;
    let mut engine = Engine::new(problem, scenarios)?;
    Ok(engine.incumbent(commands.to_vec())?.total().to_vec())
}

fn check_commands<U, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    commands: &[Command<D>],
) -> Result<()>
where
    U: Utility<D> + Sync + ?Sized,
{
    let (nd, t) = (problem.drones(), problem.horizon());
    if commands.len() != nd * t {
        return Err(Error::DimensionMismatch {
            what: "commands (drones x horizon)",
            expected: nd * t,
            found: commands.len(),
        });
    }
    for i in 0..nd {
        problem
            .model(i)
            .check_commands(&commands[i * t..(i + 1) * t])?;
    }
    Ok(())
}

/// The expected mission utility of drone-major `commands` re-estimated on `scenarios`
/// fresh scenarios drawn with `rng` (the problem's drone-noise setting, any count), with
/// its standard error.
///
/// # Math
///
/// ```text
/// Ĵ_fresh(u) = (1/M) Σ_{s=1}^{M} J_s(u),   SE = sd_s(J_s(u)) / sqrt(M)
/// ```
///
/// with `J_s` the discounted mission utility in fresh scenario `s`. When `rng` is a
/// stream independent of the one the plan's scenarios came from, `E[Ĵ_fresh(u) | u] =
/// E[J(u)]`: an unbiased value of the chosen plan, unlike its in-sample value.
///
/// # Errors
///
/// [`Error::InvalidSetting`] for fewer than 2 or more than
/// [`crate::EvaluationSettings::MAX_SCENARIOS`] scenarios; as
/// [`PlanningScenarios::draw`] and [`evaluate_commands`].
///
/// # References
///
/// J. E. Smith, R. L. Winkler, "The optimizer's curse: skepticism and postdecision
/// surprise in decision analysis", Management Science 52(3), 2006.
pub fn fresh_estimate<U, R, const S: usize, const D: usize>(
    problem: &Problem<'_, U, S, D>,
    commands: &[Command<D>],
    scenarios: usize,
    rng: &mut R,
) -> Result<Estimate>
where
    U: Utility<D> + Sync + ?Sized,
    R: Rng + ?Sized,
{
    let evaluation = crate::EvaluationSettings {
        scenarios,
        ..problem.evaluation
    };
    evaluation.validate()?;
    let fresh = Problem {
        evaluation,
        ..*problem
    };
    let drawn = PlanningScenarios::draw(&fresh, rng)?;
    evaluate_commands(&fresh, &drawn, commands)
}

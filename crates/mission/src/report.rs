//! What the commands write and print: the default report, `plan`, `run` and
//! `run --monte-carlo`.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use planner::{Plan, Termination};

use crate::error::Result;
use crate::figures::{
    GibbsTrack, SENSORS_FIGURE, mission_figure, sensors_figure, strategies_figure, tracking_figure,
    wind_figure,
};
use crate::measurements::{Measurements, TimeAxis, fixes_to_csv};
use crate::mission::{
    Meeting, MissionRun, MonteCarlo, PresentPlan, Spread, Tracked, plan_at_present,
    position_distance, run_mission_after, track_history,
};
use crate::output::{Output, json_text, states_csv};
use crate::sample::{SampleResult, SampleSettings, sample};
use crate::scenario::{Scenario, UtilityKind};

/// A finished command: its files, the table printed on the terminal and the warnings
/// printed on stderr.
#[derive(Debug, Clone)]
pub struct Report {
    /// The files to write.
    pub output: Output,
    /// The summary table.
    pub table: String,
    /// Things the user should know that do not stop the command (a plan that stopped on
    /// its budget), one line each, without the `warning: ` prefix.
    pub warnings: Vec<String>,
}

/// `plan.json`'s `termination`: why the planner stopped, as a structured value:
/// `{"reason": "...", "converged": bool}` plus the reason's numbers (`evaluations` of
/// `budget_exhausted`, `step` of `step_below_tolerance`).
pub fn termination_json(t: Termination) -> serde_json::Value {
    let converged = t.converged();
    match t {
        Termination::SeedOnly => {
            serde_json::json!({"reason": "seed_only", "converged": converged})
        }
        Termination::StepBelowTolerance { step } => serde_json::json!({
            "reason": "step_below_tolerance", "converged": converged, "step": step,
        }),
        Termination::NoImprovement => {
            serde_json::json!({"reason": "no_improvement", "converged": converged})
        }
        Termination::MaxIterations => {
            serde_json::json!({"reason": "max_iterations", "converged": converged})
        }
        Termination::BudgetExhausted { evaluations } => serde_json::json!({
            "reason": "budget_exhausted", "converged": converged, "evaluations": evaluations,
        }),
        _ => serde_json::json!({"reason": "other", "converged": converged}),
    }
}

/// The warning for a plan that stopped on a limit rather than at a local maximum, or
/// `None` for a converged plan.
fn budget_warning(scn: &Scenario, kind: UtilityKind, plan: &Plan<2>) -> Option<String> {
    if plan.termination().converged() {
        return None;
    }
    Some(format!(
        "the {} plan stopped on its budget ({} evaluations, planner.max_evaluations = {}) \
         before a local maximum: its expected utility may still improve; raise \
         planner.max_evaluations",
        kind.name(),
        plan.stats().evaluations,
        scn.planner.planner.climb.max_evaluations
    ))
}

/// The warning for a closed loop some of whose plans stopped on their budget.
fn loop_budget_warning(scn: &Scenario, run: &MissionRun) -> Option<String> {
    let (plans, stops) = run.metrics.plans_on_budget;
    (stops > 0).then(|| {
        format!(
            "{stops} of the closed loop's {plans} plans stopped on their budget \
             (planner.max_evaluations = {}) before a local maximum; raise \
             planner.max_evaluations",
            scn.planner.planner.climb.max_evaluations
        )
    })
}

/// The lines of a plan's drones in the tables: where each meets the target (the first
/// step within the rendezvous radius of the forecast mean, or never) and its closest
/// approach.
fn meeting_lines(scn: &Scenario, plan: &Plan<2>, indent: &str) -> String {
    let width = scn.drones.iter().map(|d| d.name.len()).max().unwrap_or(5);
    let mut s = String::new();
    for i in 0..plan.drones() {
        let m = Meeting::of(plan, i, scn.rendezvous_radius);
        let name = scn.drones.get(i).map_or("", |d| d.name.as_str());
        let meets = match (m.meets, m.meets_distance) {
            (Some(h), Some(d)) => format!("meets at step {h} ({d:.1} m)"),
            _ => format!("never within {} m", scn.rendezvous_radius),
        };
        let _ = writeln!(
            s,
            "{indent}{name:<width$}  {meets}; closest {:.1} m at step {}",
            m.closest_distance, m.closest_step
        );
    }
    s
}

/// `plan.csv` of a plan: one row per drone and step, `drone,name,step,u1,u2,p1,p2,sigma,
/// target1,target2` (the command held over the interval into the step, the drone's mean
/// position at the step, its one-sigma radius, the forecast target mean).
pub fn plan_csv(scn: &Scenario, plan: &Plan<2>) -> String {
    let mut s = String::from("drone,name,step,u1,u2,p1,p2,sigma,target1,target2\n");
    for i in 0..plan.drones() {
        let name = scn.drones.get(i).map_or("", |d| d.name.as_str());
        for (h, ((u, p), (r, t))) in plan
            .commands(i)
            .iter()
            .zip(plan.mean_path(i))
            .zip(plan.sigma_radii(i).iter().zip(plan.target_means()))
            .enumerate()
        {
            let v = u.value();
            let _ = writeln!(
                s,
                "{},{name},{},{},{},{},{},{r},{},{}",
                i + 1,
                h + 1,
                v[0],
                v[1],
                p[0],
                p[1],
                t[0],
                t[1]
            );
        }
    }
    s
}

/// The fresh value of a plan and its standard error (`NaN` when not computed; the
/// mission's plans always have it).
pub(crate) fn fresh_pair(plan: &Plan<2>) -> (f64, f64) {
    plan.fresh()
        .map_or((f64::NAN, f64::NAN), |e| (e.mean, e.std_error))
}

/// The JSON summary of a plan: `expected_utility` and `std_error` on the scenarios it
/// was chosen on, `fresh_expected_utility` and `fresh_std_error` re-estimated on
/// independent ones.
pub fn plan_json(scn: &Scenario, kind: UtilityKind, plan: &Plan<2>) -> serde_json::Value {
    let drones: Vec<serde_json::Value> = (0..plan.drones())
        .map(|i| {
            let d = &scn.drones[i];
            // g Vmax under the disc; under the exact limit the largest admissible first
            // command (`null` only if the drone model fails, never for a parsed scenario).
            let bound = scn.first_command_bound(d).ok();
            let max_u = plan
                .commands(i)
                .iter()
                .map(|u| u.norm())
                .fold(0.0, f64::max);
            let m = Meeting::of(plan, i, scn.rendezvous_radius);
            serde_json::json!({
                "name": d.name,
                "meets_step": m.meets,
                "meets_distance": m.meets_distance,
                "closest_approach_step": m.closest_step,
                "closest_approach_distance": m.closest_distance,
                "seed_rendezvous_step": plan.rendezvous_step(i),
                "max_command": max_u,
                "command_bound": bound,
                "rendezvous_status": plan
                    .rendezvous_status()
                    .and_then(|s| s.get(i))
                    .map(rendezvous_status_name),
                "enters_no_fly_zone": plan
                    .zone_violations()
                    .iter()
                    .find(|(d, _)| *d == i)
                    .map(|(_, v)| scn.no_fly.zones()[v.zone].name().to_owned()),
            })
        })
        .collect();
    serde_json::json!({
        "utility": kind.name(),
        "expected_utility": plan.expected().mean,
        "std_error": plan.expected().std_error,
        "fresh_expected_utility": plan.fresh().map(|e| e.mean),
        "fresh_std_error": plan.fresh().map(|e| e.std_error),
        "seed_value": plan.start_value().map(|e| e.mean),
        "step_utilities": plan.step_utilities(),
        "termination": termination_json(plan.termination()),
        "rendezvous_radius": scn.rendezvous_radius,
        "evaluations": plan.stats().evaluations,
        "iterations": plan.iterations(),
        "horizon": plan.horizon(),
        "no_fly_zones": scn.no_fly.zones().iter().map(|z| z.name()).collect::<Vec<_>>(),
        "drones": drones,
    })
}

/// The name of a rendezvous status in `plan.json` and the CLI's table.
pub(crate) fn rendezvous_status_name(s: &planner::RendezvousStatus) -> &'static str {
    match s {
        planner::RendezvousStatus::Direct => "direct",
        planner::RendezvousStatus::Repaired { .. } => "go-around",
        planner::RendezvousStatus::Unreachable
        | planner::RendezvousStatus::NearestApproach { .. } => "unreachable",
        _ => "unknown",
    }
}

/// The CLI's lines on the no-fly zones for one plan (empty without zones): which seed
/// rendezvous go around a zone or are unreachable, and any drone whose path enters one.
pub(crate) fn no_fly_lines(scn: &Scenario, plan: &Plan<2>, indent: &str) -> String {
    let mut s = String::new();
    if scn.no_fly.is_empty() {
        return s;
    }
    if let Some(status) = plan.rendezvous_status() {
        for (i, st) in status.iter().enumerate() {
            if *st != planner::RendezvousStatus::Direct {
                let _ = writeln!(
                    s,
                    "{indent}{}: seed rendezvous {} ({})",
                    scn.drones[i].name,
                    rendezvous_status_name(st),
                    match st {
                        planner::RendezvousStatus::NearestApproach { miss, .. } => format!(
                            "no admissible path reaches it; flies a go-around \
                             that stops {miss:.1} m short"
                        ),
                        _ if st.is_reachable() => "around a no-fly zone".to_owned(),
                        _ => "no admissible path reaches it".to_owned(),
                    }
                );
            }
        }
    }
    for (i, v) in plan.zone_violations() {
        let _ = writeln!(
            s,
            "{indent}{}: planned path enters no-fly zone '{}' (interval {})",
            scn.drones[*i].name,
            scn.no_fly.zones()[v.zone].name(),
            v.interval
        );
    }
    s
}

fn truth_csv(tracked: &Tracked, last: usize) -> String {
    let mut s = String::from("k,x1,x2,x3,x4\n");
    for k in 0..=last {
        let x = tracked.true_state(k);
        let _ = writeln!(s, "{k},{},{},{},{}", x[0], x[1], x[2], x[3]);
    }
    s
}

/// `mission.csv`: one row per closed-loop interval.
pub fn mission_csv(scn: &Scenario, run: &MissionRun) -> String {
    let dt = scn.target.dt.unwrap_or(1.0);
    let mut s =
        String::from("k,t,x1,x2,x3,x4,m1,m2,m3,m4,fix_lost,utility,expected,min_distance,nees");
    for i in 1..=scn.drones.len() {
        let _ = write!(s, ",d{i}_p1,d{i}_p2,d{i}_u1,d{i}_u2");
    }
    s.push('\n');
    for st in &run.steps {
        let _ = write!(s, "{},{}", st.k, st.k as f64 * dt);
        for v in st.target.iter().chain(st.estimate.mean.iter()) {
            let _ = write!(s, ",{v}");
        }
        let _ = write!(
            s,
            ",{},{},{},{},{}",
            u8::from(st.fix_lost),
            st.utility,
            st.expected,
            st.min_distance,
            st.nees
        );
        for (d, u) in st.drones.iter().zip(&st.commands) {
            let _ = write!(s, ",{},{},{},{}", d[0], d[1], u[0], u[1]);
        }
        s.push('\n');
    }
    s
}

/// The plans at the present for each of `kinds`, in that order.
fn plans_at_present(
    scn: &Scenario,
    tracked: &Tracked,
    kinds: &[UtilityKind],
) -> Result<Vec<PresentPlan>> {
    kinds
        .iter()
        .map(|&kind| plan_at_present(scn, tracked, kind))
        .collect()
}

/// Figure (b) of `plans`.
fn plans_figure(scn: &Scenario, plans: &[PresentPlan]) -> Result<String> {
    let refs: Vec<(UtilityKind, &Plan<2>)> = plans.iter().map(|p| (p.kind, &p.plan)).collect();
    strategies_figure(scn, &refs)
}

/// The JSON summaries of `plans`, in order.
fn plans_json(scn: &Scenario, plans: &[PresentPlan]) -> Vec<serde_json::Value> {
    plans
        .iter()
        .map(|p| plan_json(scn, p.kind, &p.plan))
        .collect()
}

/// `forecast.csv` of the Kalman forecast after the history's `n` fixes: rows
/// `k = n + 1 ..= n + H`.
fn forecast_csv(tracked: &Tracked, n: usize) -> String {
    states_csv(
        tracked
            .forecast
            .marginals()
            .iter()
            .enumerate()
            .map(|(i, g)| (n + i + 1, g, vec![])),
        &[],
    )
}

fn metrics_json(run: &MissionRun) -> serde_json::Value {
    let m = &run.metrics;
    serde_json::json!({
        "tracking_rmse": m.rmse,
        "mean_nees": m.nees,
        "first_rendezvous": m.first_rendezvous,
        "mission_utility": m.utility,
        "expected_utility_first_plan": m.expected_first_plan,
        "fresh_expected_utility_first_plan": m.fresh_first_plan.map(|e| e.mean),
        "fresh_std_error_first_plan": m.fresh_first_plan.map(|e| e.std_error),
        "intervals": run.steps.len(),
    })
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "never".to_owned(), |x| format!("{x:.0} s"))
}

/// A short description of why a planner stopped, for the tables.
fn stop_label(t: Termination) -> &'static str {
    match t {
        Termination::BudgetExhausted { .. } => "on its budget",
        Termination::MaxIterations => "on its iteration limit",
        _ if t.converged() => "at a local maximum",
        _ => "on a limit",
    }
}

/// The Gibbs sampler run on the history's fixes, for figure (a).
///
/// # Errors
///
/// The sampler's errors.
pub fn gibbs_on_history(scn: &Scenario, tracked: &Tracked) -> Result<SampleResult> {
    let meas = Measurements {
        source: PathBuf::from("<simulated history>"),
        axis: TimeAxis::Steps,
        fixes: tracked.fixes.clone(),
        lines: vec![0; tracked.fixes.len()],
        quantity: crate::measurements::Quantity::Position,
        header_line: 0,
    };
    let settings = SampleSettings {
        seed: scn.seed,
        forecast: scn.horizon,
        ..scn.sampler.clone()
    };
    sample(&scn.target, &meas, &settings)
}

fn gibbs_track(s: &SampleResult, n: usize) -> GibbsTrack {
    GibbsTrack {
        label: format!("Gibbs ({})", s.settings.sampler.name()),
        means: s
            .rows
            .iter()
            .filter(|r| r.k <= n)
            .map(|r| (r.mean[0], r.mean[1]))
            .collect(),
        forecast: s
            .rows
            .iter()
            .filter(|r| r.k > n)
            .map(|r| (r.mean[0], r.mean[1]))
            .collect(),
    }
}

/// The default run (no arguments, or `swarm-mission --scenario S.toml`): tracking with
/// the Kalman filter and a Gibbs sampler until `t_p` (figure a), the plans for the three
/// utilities at `t_p` (figure b), a closed-loop mission (figure c), the CSVs behind them,
/// `summary.json` and `report.md`.
///
/// # Errors
///
/// The errors of the filter, the sampler, the planner and the figures.
pub fn full_report(scn: &Scenario) -> Result<Report> {
    refuse_several_targets(scn, "the full report")?;
    if scn.target.radar.is_some() {
        return Err(crate::Error::input(
            scn.field_location("target.radar"),
            "the full report (figure 2's Cartesian fixes and a linear Gibbs sampler) does \
             not take a range-bearing [target.radar] yet: use `plan` or `run` (or \
             `track` / `sample` on a radar log)",
        ));
    }
    let clock = Instant::now();
    let tracked = track_history(scn)?;
    let n = scn.history;
    let h = scn.horizon;
    let gibbs = gibbs_on_history(scn, &tracked)?;
    let plans = plans_at_present(scn, &tracked, &UtilityKind::ALL)?;
    let run = run_mission_after(scn, tracked.clone())?;
    let seconds = clock.elapsed().as_secs_f64();

    let mut out = Output::new();
    out.add(
        "fig2_tracking.svg",
        tracking_figure(scn, &tracked, Some(&gibbs_track(&gibbs, n)))?,
    );
    out.add("fig4_strategies.svg", plans_figure(scn, &plans)?);
    out.add("fig_mission_utility.svg", mission_figure(scn, &run)?);
    if let Some(svg) = wind_figure(scn, &run)? {
        out.add("fig_wind.svg", svg);
    }
    out.add("measurements.csv", fixes_to_csv(&tracked.fixes));
    out.add(
        "truth.csv",
        truth_csv(&tracked, n + scn.mission_steps.max(h)),
    );
    out.add(
        "filtered.csv",
        states_csv(
            tracked
                .filtered
                .iter()
                .enumerate()
                .map(|(i, g)| (i + 1, g, vec![])),
            &[],
        ),
    );
    out.add(
        "smoothed.csv",
        states_csv(
            tracked
                .smoothed
                .states
                .iter()
                .enumerate()
                .map(|(k, g)| (k, g, vec![])),
            &[],
        ),
    );
    out.add("forecast.csv", forecast_csv(&tracked, n));
    out.add("posterior.csv", gibbs.posterior_csv());
    for p in &plans {
        out.add(
            &format!("plan_{}.csv", p.kind.name()),
            plan_csv(scn, &p.plan),
        );
    }
    out.add("mission.csv", mission_csv(scn, &run));

    // Tracking errors at the present.
    let x_true = tracked.true_state(n);
    let kf_now = tracked.present().map(|g| g.mean).unwrap_or_default();
    let gibbs_now = gibbs.rows.get(n).map(|r| r.mean).unwrap_or_default();
    let err = |m: &nalgebra::Vector4<f64>| position_distance(m, &x_true);
    let x_h = tracked.true_state(n + h);
    let kf_h = tracked
        .forecast
        .marginals()
        .last()
        .map(|g| g.mean)
        .unwrap_or_default();
    let gibbs_h = gibbs.rows.last().map(|r| r.mean).unwrap_or_default();
    let err_h = |m: &nalgebra::Vector4<f64>| position_distance(m, &x_h);
    let lost = tracked.fixes.iter().filter(|f| f.is_missing()).count();
    // Each drone's distance at t_p to the true target (start belief means).
    let drone_distances: Vec<f64> = scn
        .drones
        .iter()
        .map(|d| position_distance(&d.start.mean, &x_true))
        .collect();

    let mut table = String::new();
    let _ = writeln!(table, "scenario: {} (seed {})", scn.name, scn.seed);
    let dt = scn.target.dt.unwrap_or(1.0);
    let _ = writeln!(
        table,
        "tracking: {n} radar intervals until t_p = {} s ({lost} of {n} fixes lost, each with \
         probability {}), forecast {h} steps; log-likelihood {:.2}",
        n as f64 * dt,
        scn.fix_loss,
        gibbs.kalman.filtered.log_likelihood
    );
    let at_present: Vec<String> = scn
        .drones
        .iter()
        .zip(&drone_distances)
        .map(|(d, r)| format!("{} {r:.0} m", d.name))
        .collect();
    let _ = writeln!(
        table,
        "drones at t_p, distance to the true target: {}",
        at_present.join(", ")
    );
    let _ = writeln!(
        table,
        "  {:<28} {:>14} {:>16}",
        "estimator",
        "error at t_p",
        format!("error at t_p+{h}")
    );
    let _ = writeln!(
        table,
        "  {:<28} {:>12.2} m {:>14.2} m",
        "Kalman filter / forecast",
        err(&kf_now),
        err_h(&kf_h)
    );
    let _ = writeln!(
        table,
        "  {:<28} {:>12.2} m {:>14.2} m",
        format!("Gibbs ({})", gibbs.settings.sampler.name()),
        err(&gibbs_now),
        err_h(&gibbs_h)
    );
    let _ = writeln!(
        table,
        "  Gibbs: {} chains x {} draws in {:.3} s, min ESS {:.0}, max R-hat {:.3}",
        gibbs.settings.chains,
        gibbs.settings.draws,
        gibbs.seconds,
        gibbs.min_ess(),
        gibbs.max_rhat()
    );
    let _ = writeln!(
        table,
        "plans at t_p (horizon {h}): a drone meets the target at the first step its planned \
         mean is within rendezvous_radius = {} m of the forecast mean",
        scn.rendezvous_radius
    );
    let _ = writeln!(
        table,
        "  {:<24} {:>16} {:>16} {:>7}  stopped",
        "utility", "E[U] ± se", "fresh E[U] ± se", "evals"
    );
    for p in &plans {
        let (fm, fs) = fresh_pair(&p.plan);
        let _ = writeln!(
            table,
            "  {:<24} {:>9.3} ± {:<5.3} {:>9.3} ± {:<5.3} {:>6}  {}",
            p.kind.label(),
            p.plan.expected().mean,
            p.plan.expected().std_error,
            fm,
            fs,
            p.plan.stats().evaluations,
            stop_label(p.plan.termination())
        );
        table.push_str(&meeting_lines(scn, &p.plan, "    "));
        table.push_str(&no_fly_lines(scn, &p.plan, "    "));
    }
    let m = &run.metrics;
    let _ = writeln!(
        table,
        "closed loop ({} utility, {} intervals): tracking RMSE {:.2} m, mean NEES {:.2}, first rendezvous {}, mission utility {:.3}",
        scn.utility.kind.name(),
        run.steps.len(),
        m.rmse,
        m.nees,
        opt(m.first_rendezvous),
        m.utility
    );
    let _ = writeln!(table, "computed in {seconds:.2} s");

    let summary = serde_json::json!({
        "scenario": scn.name,
        "seed": scn.seed,
        "seconds": seconds,
        "tracking": {
            "loglik": gibbs.kalman.filtered.log_likelihood,
            "lost_fixes": lost,
            "kf_error_at_present": err(&kf_now),
            "gibbs_error_at_present": err(&gibbs_now),
            "kf_forecast_error": err_h(&kf_h),
            "gibbs_forecast_error": err_h(&gibbs_h),
        },
        "gibbs": gibbs.summary_json(),
        "plans": plans_json(scn, &plans),
        "mission": metrics_json(&run),
        "drones_at_present": scn.drones.iter().zip(&drone_distances).map(|(d, r)| {
            serde_json::json!({"name": d.name, "distance_to_target": r})
        }).collect::<Vec<_>>(),
        "history": n,
        "horizon": h,
        "dt": dt,
        "fix_loss": scn.fix_loss,
    });
    out.add("summary.json", json_text(&summary));
    out.add("report.md", report_md(scn, &table));
    let mut warnings: Vec<String> = plans
        .iter()
        .filter_map(|p| budget_warning(scn, p.kind, &p.plan))
        .collect();
    warnings.extend(loop_budget_warning(scn, &run));
    // The Gibbs sampler's convergence warnings, as `sample` prints them.
    warnings.extend(gibbs.warnings().iter().map(|w| {
        let m = w.message();
        m.strip_prefix("warning: ").map_or(m.clone(), str::to_owned)
    }));
    Ok(Report {
        output: out,
        table,
        warnings,
    })
}

fn report_md(scn: &Scenario, table: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# swarm-mission report: {}\n", scn.name);
    let _ = writeln!(s, "```text\n{}```\n", table);
    let _ = writeln!(
        s,
        "## Figures\n\n\
         - `fig2_tracking.svg` (cf. paper Fig. 2): left, the true track and the radar fixes \
         with their one-sigma circles, lost fixes crossed; right, the Kalman RTS smoother until \
         t_p with its one-sigma circles and its forecast with one-sigma circles (red) and the Gibbs posterior and predictive means \
         (blue) against the truth (black).\n\
         - `fig4_strategies.svg` (cf. paper Fig. 4): for each utility, the target forecast, \
         each drone's planned path (steps numbered) and the one-sigma circle of its position \
         where it meets the target, the first step within the rendezvous radius (green; grey \
         at the closest approach of a drone that never meets it).\n\
         - `fig_mission_utility.svg`: the closed loop: realised and expected utility per \
         interval, and each drone's distance to the target.\n\n\
         ## Files\n\n\
         `measurements.csv` (the radar log, `k,y1,y2`; rerun `swarm-mission track` on it), \
         `truth.csv`, `filtered.csv`, `smoothed.csv`, `forecast.csv` \
         (`k,m1..m4,P11..P44`), `posterior.csv` (`k,mean1..4,sd1..4,rhat1..4,ess1..4`), \
         `plan_<utility>.csv`, `mission.csv`, `summary.json`.\n"
    );
    s
}

/// `plan`: the plan at `t_p` for the scenario's utility (or all three), its CSV, JSON
/// and figure.
///
/// # Errors
///
/// The errors of the filter, the planner and the figure.
pub fn plan_report(scn: &Scenario, all: bool) -> Result<Report> {
    refuse_several_targets(scn, "`plan`")?;
    let tracked = track_history(scn)?;
    let kinds: Vec<UtilityKind> = if all {
        UtilityKind::ALL.to_vec()
    } else {
        vec![scn.utility.kind]
    };
    let plans = plans_at_present(scn, &tracked, &kinds)?;
    let mut out = Output::new();
    let mut table = String::new();
    let dt = scn.target.dt.unwrap_or(1.0);
    let _ = writeln!(
        table,
        "plans at t_p = {} s, horizon {} (a drone meets the target at the first step its \
         planned mean is within rendezvous_radius = {} m of the forecast mean):",
        scn.history as f64 * dt,
        scn.horizon,
        scn.rendezvous_radius
    );
    let mut warnings = Vec::new();
    for p in &plans {
        let name = if all {
            format!("plan_{}.csv", p.kind.name())
        } else {
            "plan.csv".to_owned()
        };
        out.add(&name, plan_csv(scn, &p.plan));
        let _ = writeln!(
            table,
            "  {:<24} E[U] = {:.3} ± {:.3} (fresh {:.3} ± {:.3}), {} evaluations, stopped {}",
            p.kind.label(),
            p.plan.expected().mean,
            p.plan.expected().std_error,
            fresh_pair(&p.plan).0,
            fresh_pair(&p.plan).1,
            p.plan.stats().evaluations,
            stop_label(p.plan.termination())
        );
        table.push_str(&meeting_lines(scn, &p.plan, "    "));
        table.push_str(&no_fly_lines(scn, &p.plan, "    "));
        warnings.extend(budget_warning(scn, p.kind, &p.plan));
    }
    out.add("fig4_strategies.svg", plans_figure(scn, &plans)?);
    out.add("forecast.csv", forecast_csv(&tracked, scn.history));
    let json = serde_json::json!({
        "scenario": scn.name,
        "seed": scn.seed,
        "plans": plans_json(scn, &plans),
    });
    out.add("plan.json", json_text(&json));
    Ok(Report {
        output: out,
        table,
        warnings,
    })
}

/// `run`: one closed-loop mission.
///
/// # Errors
///
/// The errors of the mission and the figure.
pub fn run_report(scn: &Scenario) -> Result<Report> {
    if scn.multi.is_some() {
        return multi_run_report(scn);
    }
    let tracked = track_history(scn)?;
    let run = run_mission_after(scn, tracked)?;
    let mut out = Output::new();
    out.add("mission.csv", mission_csv(scn, &run));
    out.add("fig_mission_utility.svg", mission_figure(scn, &run)?);
    if scn.has_sensors() {
        out.add(SENSORS_FIGURE, sensors_figure(scn, &run)?);
    }
    if let Some(svg) = wind_figure(scn, &run)? {
        out.add("fig_wind.svg", svg);
    }
    let mut summary = metrics_json(&run);
    summary["scenario"] = serde_json::json!(scn.name);
    summary["seed"] = serde_json::json!(scn.seed);
    out.add("summary.json", json_text(&summary));
    let m = &run.metrics;
    let mut table = String::new();
    let _ = writeln!(
        table,
        "mission: {} (seed {}), {} intervals",
        scn.name,
        scn.seed,
        run.steps.len()
    );
    let _ = writeln!(table, "  tracking RMSE      {:>10.3} m", m.rmse);
    let _ = writeln!(table, "  mean NEES (4 dof)  {:>10.3}", m.nees);
    let _ = writeln!(
        table,
        "  first rendezvous   {:>10}",
        opt(m.first_rendezvous)
    );
    let _ = writeln!(table, "  mission utility    {:>10.3}", m.utility);
    let _ = writeln!(
        table,
        "  first plan's value {:>10.3} in-sample (optimistic)",
        m.expected_first_plan
    );
    if let Some(e) = m.fresh_first_plan {
        let _ = writeln!(
            table,
            "  first plan's value {:>10.3} ± {:.3} fresh (independent scenarios)",
            e.mean, e.std_error
        );
    }
    Ok(Report {
        output: out,
        table,
        warnings: loop_budget_warning(scn, &run).into_iter().collect(),
    })
}

/// A typed error for a command that does not take `[[targets]]` yet.
fn refuse_several_targets(scn: &Scenario, what: &str) -> Result<()> {
    if scn.multi.is_some() {
        return Err(crate::Error::input(
            scn.field_location("targets"),
            format!(
                "{what} with [[targets]] is not supported yet: use `run` (or `run --monte-carlo N`)"
            ),
        ));
    }
    Ok(())
}

/// `run` of a scenario with `[[targets]]`: `mission.csv` (per-target and per-drone
/// columns, [`crate::multi_mission::multi_mission_csv`]), `tracks.csv`, `summary.json`
/// and `fig_targets.svg`.
fn multi_run_report(scn: &Scenario) -> Result<Report> {
    use crate::multi_mission as mm;
    let run = mm::run_multi_mission(scn)?;
    let mut out = Output::new();
    out.add("mission.csv", mm::multi_mission_csv(scn, &run));
    out.add("tracks.csv", mm::multi_tracks_csv(&run));
    out.add("fig_targets.svg", mm::multi_figure(scn, &run)?);
    out.add("summary.json", json_text(&mm::multi_summary(scn, &run)));
    let m = &run.metrics;
    let mut table = String::new();
    let _ = writeln!(
        table,
        "mission: {} (seed {}), {} targets, {} intervals",
        scn.name,
        scn.seed,
        run.truth.len(),
        run.steps.len()
    );
    let _ = writeln!(table, "  tracking RMSE      {:>10.3} m", m.rmse);
    let _ = writeln!(table, "  mean NEES (4 dof)  {:>10.3}", m.nees);
    let _ = writeln!(table, "  mean GOSPA         {:>10.3} m", run.split.gospa);
    let _ = writeln!(
        table,
        "  first rendezvous   {:>10}",
        opt(m.first_rendezvous)
    );
    let _ = writeln!(table, "  mission utility    {:>10.3}", m.utility);
    for (j, (c, d)) in run.split.coverage.iter().zip(&run.split.drones).enumerate() {
        let _ = writeln!(
            table,
            "  target {:<3} covered {:>5.1}% of the intervals, {:.2} drones nearest",
            j + 1,
            100.0 * c,
            d
        );
    }
    let (plans, stops) = m.plans_on_budget;
    let warnings = if stops > 0 {
        vec![format!(
            "{stops} of the {plans} plans of the mission stopped on their budget \
             (planner.max_evaluations = {}) before a local maximum; raise \
             planner.max_evaluations",
            scn.planner.planner.climb.max_evaluations
        )]
    } else {
        Vec::new()
    };
    Ok(Report {
        output: out,
        table,
        warnings,
    })
}

/// `run --monte-carlo N`: the metrics of every run and their spreads. With
/// `[[targets]]`, `montecarlo.csv` gets the columns `gospa`, `target{j}_coverage` and
/// `target{j}_drones` (`j = 1..K`) after the single-target ones.
pub fn monte_carlo_report(scn: &Scenario, mc: &MonteCarlo, seconds: f64) -> Report {
    let nk = mc.splits.first().map_or(0, |s| s.coverage.len());
    let mut csv = String::from(
        "run,seed,tracking_rmse,mean_nees,first_rendezvous,mission_utility,expected_utility_first_plan",
    );
    if nk > 0 {
        csv.push_str(",gospa");
        for j in 1..=nk {
            let _ = write!(csv, ",target{j}_coverage");
        }
        for j in 1..=nk {
            let _ = write!(csv, ",target{j}_drones");
        }
    }
    csv.push('\n');
    for (i, m) in mc.runs.iter().enumerate() {
        let _ = write!(
            csv,
            "{i},{},{},{},{},{},{}",
            mc.seed.wrapping_add(i as u64),
            m.rmse,
            m.nees,
            m.first_rendezvous.map_or(String::new(), |v| v.to_string()),
            m.utility,
            m.expected_first_plan
        );
        if let Some(s) = mc.splits.get(i) {
            let _ = write!(csv, ",{}", s.gospa);
            for v in s.coverage.iter().chain(&s.drones) {
                let _ = write!(csv, ",{v}");
            }
        }
        csv.push('\n');
    }
    let metrics: [(&str, Spread); 5] = [
        ("tracking_rmse", mc.spread(|m| Some(m.rmse))),
        ("mean_nees", mc.spread(|m| Some(m.nees))),
        ("first_rendezvous", mc.spread(|m| m.first_rendezvous)),
        ("mission_utility", mc.spread(|m| Some(m.utility))),
        (
            "expected_utility_first_plan",
            mc.spread(|m| Some(m.expected_first_plan)),
        ),
    ];
    let mut table = String::new();
    let _ = writeln!(
        table,
        "Monte Carlo: {} missions of {} (seeds {}..{}), {:.2} s",
        mc.runs.len(),
        scn.name,
        mc.seed,
        mc.seed.wrapping_add(mc.runs.len() as u64).wrapping_sub(1),
        seconds
    );
    let _ = writeln!(
        table,
        "  {:<28} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "metric", "mean", "sd", "se", "min", "max"
    );
    let mut json = serde_json::Map::new();
    for (name, s) in &metrics {
        let _ = writeln!(
            table,
            "  {:<28} {:>10.3} {:>10.3} {:>10.3} {:>10.3} {:>10.3}",
            name,
            s.mean,
            s.sd,
            s.std_error(),
            s.min,
            s.max
        );
        json.insert(
            (*name).to_owned(),
            serde_json::json!({"mean": s.mean, "sd": s.sd, "se": s.std_error(), "min": s.min, "max": s.max, "count": s.count}),
        );
    }
    let _ = writeln!(
        table,
        "  rendezvous reached in {:.1}% of the runs",
        100.0 * mc.rendezvous_fraction()
    );
    json.insert(
        "rendezvous_fraction".into(),
        serde_json::json!(mc.rendezvous_fraction()),
    );
    if nk > 0 {
        let spread = |f: &dyn Fn(&crate::multi_mission::TargetSplit) -> f64| {
            let s = Spread::of(&mc.splits.iter().map(f).collect::<Vec<_>>());
            serde_json::json!({"mean": s.mean, "sd": s.sd, "se": s.std_error(), "min": s.min, "max": s.max, "count": s.count})
        };
        json.insert("gospa".into(), spread(&|s| s.gospa));
        let mut per = Vec::new();
        for j in 0..nk {
            let c = Spread::of(&mc.splits.iter().map(|s| s.coverage[j]).collect::<Vec<_>>());
            let d = Spread::of(&mc.splits.iter().map(|s| s.drones[j]).collect::<Vec<_>>());
            let _ = writeln!(
                table,
                "  target {:<3} covered {:>5.1}% ± {:.1}% of the intervals, {:.2} ± {:.2} drones nearest",
                j + 1,
                100.0 * c.mean,
                100.0 * c.std_error(),
                d.mean,
                d.std_error()
            );
            per.push(serde_json::json!({
                "target": j + 1,
                "coverage": spread(&|s| s.coverage[j]),
                "drones": spread(&|s| s.drones[j]),
            }));
        }
        json.insert("targets".into(), serde_json::json!(per));
    }
    json.insert("runs".into(), serde_json::json!(mc.runs.len()));
    json.insert("seed".into(), serde_json::json!(mc.seed));
    json.insert("seconds".into(), serde_json::json!(seconds));
    json.insert("scenario".into(), serde_json::json!(scn.name));
    let mut out = Output::new();
    out.add("montecarlo.csv", csv);
    out.add("summary.json", json_text(&serde_json::Value::Object(json)));
    let (plans, stops) = mc.runs.iter().fold((0, 0), |(p, s), m| {
        (p + m.plans_on_budget.0, s + m.plans_on_budget.1)
    });
    let warnings = if stops > 0 {
        vec![format!(
            "{stops} of the {plans} plans of the {} missions stopped on their budget \
             (planner.max_evaluations = {}) before a local maximum; raise \
             planner.max_evaluations",
            mc.runs.len(),
            scn.planner.planner.climb.max_evaluations
        )]
    } else {
        Vec::new()
    };
    Report {
        output: out,
        table,
        warnings,
    }
}

//! The closed-loop mission with several targets (issue 19): `[[targets]]` in a scenario,
//! the targets tracked from unlabelled detections with clutter (track-multi's GNN
//! tracker), the swarm re-planned at every interval on the confirmed tracks with a
//! utility over several targets.

use nalgebra::{Vector2, Vector4};
use planner::{Plan, Planner, Problem};
use rand::RngExt;
use rand::seq::SliceRandom;
use swarm_dyn::{Command, DroneTracker, PlanarDrone};
use toml::Spanned;
use track_core::{Fix, Gaussian, KalmanFilter, simulate, standard_normal};
use track_multi::{
    Area, DetectionSettings, Method, MetricSettings, TrackRules, Tracker, gospa, simulate_scene,
};
use utility::{Combine, MultiTarget};

use crate::associate::{AreaSection, DetectionsSection, TracksSection};
use crate::error::{Error, Result};
use crate::mission::{Metrics, Stream, stream, stream_at};
use crate::model_file::{TargetSection, TargetSpec};
use crate::scenario::{DroneSpec, Scenario, UtilityKind, UtilitySpec};
use crate::toml_input::{self, Doc};

/// The margin (metres) of the default surveillance area around the targets' prior
/// means and the drones' starts, when `[area]` is not given.
pub const DEFAULT_AREA_MARGIN: f64 = 500.0;

/// The first random stream of the targets' truths: target `k` draws from stream
/// `TARGET_STREAMS + k` (the single-target mission's streams are untouched).
const TARGET_STREAMS: u64 = 60;
/// The stream of the detections (which targets are detected) and of the clutter.
const DETECTION_STREAM: u64 = 59;

/// Several targets of a scenario (`[[targets]]`), validated.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetsSpec {
    /// The targets, each with its own motion model and prior (`[[targets]]` tables,
    /// each like `[target]`). The tracker runs the first one's model for every track; a
    /// new track's velocity prior is the moment-matched mixture of the targets' prior
    /// velocities.
    pub targets: Vec<TargetSpec>,
    /// The detection settings of the tracker and of the simulation: `[detections]`,
    /// or without it `p_detect = 1 - fix_loss` and the default clutter density (used by
    /// the tracker only: no clutter is simulated).
    pub detections: DetectionSettings,
    /// Whether clutter is simulated (`[detections]` given).
    pub clutter: bool,
    /// The surveillance area (`[area]`, or a box around the targets' prior means and the
    /// drones' starts with a margin of [`DEFAULT_AREA_MARGIN`]).
    pub area: Area<2>,
    /// `[tracks]`: M-of-N confirmation and deletion.
    pub tracks: TrackRules,
    /// `[utility] over_targets`: `"sum"` (default) or `"worst"`.
    pub combine: Combine,
}

/// What [`targets_spec`] reads.
pub(crate) struct TargetsInput<'a> {
    pub(crate) targets: &'a Spanned<Vec<TargetSection>>,
    pub(crate) first: &'a TargetSpec,
    pub(crate) detections: Option<&'a DetectionsSection>,
    pub(crate) area: Option<&'a AreaSection>,
    pub(crate) tracks: Option<&'a TracksSection>,
    pub(crate) over_targets: Option<&'a Spanned<String>>,
    pub(crate) fix_loss: f64,
}

/// Validates `[[targets]]` and the sections that go with it.
pub(crate) fn targets_spec(
    doc: &Doc,
    input: TargetsInput<'_>,
    drones: &[DroneSpec],
    utility: &UtilitySpec,
    (wind, airspace): (bool, bool),
) -> Result<TargetsSpec> {
    let sections = input.targets.get_ref();
    let dt = input.first.dt;
    let mut targets = vec![input.first.clone()];
    for (i, s) in sections.iter().enumerate().skip(1) {
        let table = format!("targets[{i}]");
        let t = TargetSpec::from_section(doc, s, &table)?;
        t.require_linear_radar(doc, &table, "a scenario (the closed-loop mission)")?;
        if t.continuous.is_none() || t.dt != dt {
            return Err(Error::input(
                doc.loc(input.targets.span(), &format!("{table}.dt")),
                format!(
                    "every [[targets]] table needs the continuous form with the first's dt \
                     ({} s): the radar scans them all at once",
                    dt.unwrap_or(f64::NAN)
                ),
            ));
        }
        targets.push(t);
    }
    for (i, t) in targets.iter().enumerate() {
        if !t.observes_position() {
            return Err(Error::input(
                doc.field(&format!("targets[{i}]")),
                "several targets need the position radar C = [I 0] (new tracks start at a \
                 detection)",
            ));
        }
    }
    let refuse = |what: &str, at: crate::Location| -> Result<()> {
        Err(Error::input(
            at,
            format!("{what} together with [[targets]] is not supported yet: remove one of them"),
        ))
    };
    if wind {
        refuse("[wind]", doc.table("wind"))?;
    }
    if airspace {
        refuse("[airspace]", doc.table("airspace"))?;
    }
    if let Some(i) = drones.iter().position(|d| d.sensor.is_some()) {
        refuse(
            "a drone sensor",
            doc.field(&toml_input::indexed("drones", i, "sensor")),
        )?;
    }
    if utility.kind == UtilityKind::Information {
        refuse("utility.kind = \"information\"", doc.field("utility.kind"))?;
    }
    let (mut detections, area, tracks) =
        crate::associate::multi_sections(doc, input.detections, input.area, input.tracks)?;
    let clutter = input.detections.is_some();
    if !clutter {
        detections.p_detect = 1.0 - input.fix_loss;
        if detections.p_detect <= 0.0 {
            return Err(Error::input(
                doc.field("fix_loss"),
                "fix_loss = 1 leaves no detection of several targets (p_detect = 1 - fix_loss \
                 without [detections])",
            ));
        }
    }
    let area = match area {
        Some(a) => a,
        None => {
            let points = targets
                .iter()
                .map(|t| Vector2::new(t.prior.mean[0], t.prior.mean[1]))
                .chain(
                    drones
                        .iter()
                        .map(|d| Vector2::new(d.start.mean[0], d.start.mean[1])),
                );
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for p in points {
                for c in 0..2 {
                    lo[c] = lo[c].min(p[c] - DEFAULT_AREA_MARGIN);
                    hi[c] = hi[c].max(p[c] + DEFAULT_AREA_MARGIN);
                }
            }
            Area::new(lo, hi)?
        }
    };
    let combine = match input.over_targets {
        None => Combine::Sum,
        Some(s) => crate::scenario::choice(
            doc,
            s,
            "utility.over_targets",
            &[("sum", Combine::Sum), ("worst", Combine::Worst)],
        )?,
    };
    Ok(TargetsSpec {
        targets,
        detections,
        clutter,
        area,
        tracks,
        combine,
    })
}

/// One scan of the radar over several targets: the detections, and for each whether it
/// is clutter (kept for figures and metrics; the tracker never sees it).
#[derive(Debug, Clone, PartialEq)]
pub struct MultiScan {
    /// The scan `k` (from the start of the history).
    pub k: usize,
    /// The detections, shuffled.
    pub detections: Vec<Vector2<f64>>,
    /// `clutter[j]`: detection `j` is a false alarm.
    pub clutter: Vec<bool>,
}

/// One interval of the multi-target closed loop, recorded at its end.
#[derive(Debug, Clone, PartialEq)]
pub struct MultiStep {
    /// The interval `k = 1..`.
    pub k: usize,
    /// The true target states.
    pub targets: Vec<Vector4<f64>>,
    /// The scan of the interval.
    pub scan: MultiScan,
    /// The confirmed tracks after the scan: id and belief.
    pub tracks: Vec<(u64, Gaussian<f64, 4>)>,
    /// The drones' true states.
    pub drones: Vec<Vector4<f64>>,
    /// The commands applied over the interval.
    pub commands: Vec<Vector2<f64>>,
    /// The realised utility over the true targets and drones.
    pub utility: f64,
    /// The utility the plan in force expected for this step (NaN when coasting).
    pub expected: f64,
    /// Per target, the distance of its closest drone (metres).
    pub min_distance: Vec<f64>,
    /// Per drone, the index of its nearest true target.
    pub nearest_target: Vec<usize>,
    /// GOSPA (c = 50 m, p = 2) between the true target positions and the confirmed
    /// tracks' positions, metres.
    pub gospa: f64,
    /// Per target, the squared position error (m²) and the NEES (4 dof) of its nearest
    /// confirmed track when one is within the GOSPA cut-off; `None` otherwise.
    pub errors: Vec<Option<(f64, f64)>>,
}

/// How the drones split among the targets over one mission.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetSplit {
    /// Per target, the fraction of intervals with a drone within the rendezvous radius.
    pub coverage: Vec<f64>,
    /// Per target, the mean number of drones whose nearest target it is.
    pub drones: Vec<f64>,
    /// The mean GOSPA over the intervals, metres.
    pub gospa: f64,
}

/// A multi-target closed-loop mission.
#[derive(Debug, Clone)]
pub struct MultiRun {
    /// The true target states `x^k_1 .. x^k_N` per target.
    pub truth: Vec<Vec<Vector4<f64>>>,
    /// The scans of the history (`k = 1..n`).
    pub history: Vec<MultiScan>,
    /// The first plan (at the present), `None` when no track was confirmed.
    pub first_plan: Option<Plan<2>>,
    /// The intervals.
    pub steps: Vec<MultiStep>,
    /// The drones' true states at the present.
    pub drone_starts: Vec<Vector4<f64>>,
    /// The metrics (as for one target: `rmse` and `nees` over the targets with a track
    /// within the cut-off, `first_rendezvous` with any target).
    pub metrics: Metrics,
    /// How the drones split among the targets.
    pub split: TargetSplit,
}

/// Runs the closed loop of a scenario with `[[targets]]`.
///
/// # Math
///
/// Truth: target `k` moves by its own model from its prior (stream
/// `60 + k`); at each scan it is detected with probability `p_detect` (its radar fix,
/// paper eq. 6), plus with `[detections]` a `Poisson(λ V)` number of false alarms
/// uniform over the area (stream 59, `track_multi::simulate_scene`). The GNN tracker
/// (M-of-N confirmation, deletion after misses) runs over the history and then every
/// scan; at every interval the planner (seed over (target, step) assignments, then the
/// climb) plans on the Kalman forecasts of the confirmed tracks with
/// `MultiTarget(U, combine)`, warm-started from the previous plan shifted by a step; the
/// first commands are applied (zero commands while no track is confirmed). The drones'
/// truth and beliefs are as in the single-target mission without wind.
///
/// # Errors
///
/// [`Error::Input`] when the scenario has no `[[targets]]`; the errors of the filter,
/// the tracker, the drone model and the planner.
pub fn run_multi_mission(scn: &Scenario) -> Result<MultiRun> {
    let Some(spec) = scn.multi.as_ref() else {
        return Err(Error::input(
            scn.field_location("targets"),
            "the multi-target mission needs [[targets]]",
        ));
    };
    let total = scn.history + scn.mission_steps;
    let nk = spec.targets.len();
    // The truth of every target.
    let mut truth = Vec::with_capacity(nk);
    let mut fixes = Vec::with_capacity(nk);
    for (k, t) in spec.targets.iter().enumerate() {
        let sim = simulate(
            &&t.model,
            &t.prior,
            total,
            &mut stream_at(scn.seed, TARGET_STREAMS + k as u64),
        )?;
        truth.push(sim.states);
        fixes.push(sim.fixes);
    }
    let mut det_rng = stream_at(scn.seed, DETECTION_STREAM);
    let first_model = &spec.targets[0].model;
    let mut scan_at = |k: usize| -> Result<MultiScan> {
        let mut dets: Vec<(Vector2<f64>, bool)> = Vec::new();
        for f in &fixes {
            let u: f64 = det_rng.random();
            if u < spec.detections.p_detect {
                dets.push((*f[k - 1].value(), false));
            }
        }
        if spec.clutter {
            let scene = simulate_scene(
                first_model,
                &[],
                1,
                &spec.detections,
                &spec.area,
                &mut det_rng,
            )?;
            for z in scene.scans.as_slice().iter().flat_map(|s| &s.detections) {
                dets.push((*z, true));
            }
        }
        dets.shuffle(&mut det_rng);
        Ok(MultiScan {
            k,
            detections: dets.iter().map(|d| d.0).collect(),
            clutter: dets.iter().map(|d| d.1).collect(),
        })
    };
    let birth = birth_prior(&spec.targets)?;
    let mut tracker = Tracker::new(
        first_model,
        &birth,
        spec.detections,
        spec.tracks,
        Method::Gnn,
    )?;
    let mut history = Vec::with_capacity(scn.history);
    for k in 1..=scn.history {
        let scan = scan_at(k)?;
        tracker.step(&scan.detections)?;
        history.push(scan);
    }

    let models = scn.drone_models()?;
    let mut beliefs: Vec<Gaussian<f64, 4>> = scn.drones.iter().map(|d| d.start).collect();
    let mut drng = stream(scn.seed, Stream::Drones);
    let mut drones: Vec<Vector4<f64>> = beliefs
        .iter()
        .map(|g| g.mean + track_core::psd_sqrt(&g.cov) * standard_normal::<f64, 4, _>(&mut drng))
        .collect();
    let drone_starts = drones.clone();
    let mut lrng = stream(scn.seed, Stream::ClosedLoop);
    let per_target = scn.utility.build(scn.utility.kind)?;
    let utility = MultiTarget::new(per_target, spec.combine);
    let kf = KalmanFilter::new(first_model);
    let nd = scn.drones.len();
    let t = scn.horizon;

    let plan_now = |beliefs: &[Gaussian<f64, 4>],
                    tracker: &Tracker<'_, 4, 2>,
                    warm: Option<&[Command<2>]>,
                    rng: &mut rand_chacha::ChaCha8Rng|
     -> Result<Option<Plan<2>>> {
        let forecasts = tracker
            .confirmed()
            .map(|tr| kf.forecast(&tr.state, t))
            .collect::<track_core::Result<Vec<_>>>()?;
        if forecasts.is_empty() {
            return Ok(None);
        }
        let problem = Problem::new_multi(&models, beliefs, &forecasts, t, &utility)?
            .with_discount(scn.utility.discount)
            .with_evaluation(scn.planner.evaluation)?;
        let problem = match warm {
            Some(w) => problem.with_warm_start(w)?,
            None => problem,
        };
        Ok(Some(scn.planner.planner.plan(&problem, rng)?))
    };
    let mut plan = plan_now(&beliefs, &tracker, None, &mut lrng)?;
    let first_plan = plan.clone();
    let on_budget = |p: &Plan<2>| usize::from(!p.termination().converged());
    let mut plans = usize::from(plan.is_some());
    let mut budget_stops = plan.as_ref().map_or(0, on_budget);
    let metric = MetricSettings::default();
    let mut steps = Vec::with_capacity(scn.mission_steps);
    for k in 1..=scn.mission_steps {
        let commands: Vec<Command<2>> = match &plan {
            Some(p) => (0..nd).map(|i| p.commands(i)[0]).collect(),
            None => vec![Command::zero(); nd],
        };
        let expected = plan
            .as_ref()
            .and_then(|p| p.step_utilities().first().copied())
            .unwrap_or(f64::NAN);
        // The drones fly (truth), then fix themselves.
        let mut drone_fixes = Vec::with_capacity(nd);
        for (i, x) in drones.iter_mut().enumerate() {
            let model: &PlanarDrone = &models[i];
            *x = model.step_mean(x, &commands[i])?
                + model.process_cov_sqrt() * standard_normal::<f64, 4, _>(&mut drng);
            let y = PlanarDrone::position(x)
                + standard_normal::<f64, 2, _>(&mut drng) * model.params().fix_std;
            drone_fixes.push(Fix::full(y));
        }
        for (i, belief) in beliefs.iter_mut().enumerate() {
            let lost = scn.drone_fix_loss > 0.0 && lrng.random::<f64>() < scn.drone_fix_loss;
            let fix = if lost { Fix::missing() } else { drone_fixes[i] };
            *belief = DroneTracker::new(&models[i])
                .step(belief, &commands[i], &fix)?
                .posterior;
        }
        let n = scn.history + k;
        let scan = scan_at(n)?;
        tracker.step(&scan.detections)?;
        let targets: Vec<Vector4<f64>> = truth.iter().map(|s| s[n - 1]).collect();
        let tpos: Vec<Vector2<f64>> = targets.iter().map(PlanarDrone::position).collect();
        let dpos: Vec<Vector2<f64>> = drones.iter().map(PlanarDrone::position).collect();
        let realised = utility.instantaneous_over(&tpos, &dpos);
        let min_distance: Vec<f64> = tpos
            .iter()
            .map(|x| {
                dpos.iter()
                    .map(|p| (p - x).norm())
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let nearest_target: Vec<usize> = dpos
            .iter()
            .map(|p| {
                let mut best = 0;
                for (j, x) in tpos.iter().enumerate() {
                    if (p - x).norm() < (p - tpos[best]).norm() {
                        best = j;
                    }
                }
                best
            })
            .collect();
        let tracks: Vec<(u64, Gaussian<f64, 4>)> =
            tracker.confirmed().map(|tr| (tr.id, tr.state)).collect();
        let est: Vec<Vector2<f64>> = tracks
            .iter()
            .map(|(_, g)| PlanarDrone::position(&g.mean))
            .collect();
        let g = gospa(&tpos, &est, &metric)?.distance;
        let errors = targets
            .iter()
            .map(|x| nearest_error(x, &tracks, metric.cutoff))
            .collect::<Result<Vec<_>>>()?;
        steps.push(MultiStep {
            k,
            targets,
            scan,
            tracks,
            drones: drones.clone(),
            commands: commands.iter().map(|c| *c.value()).collect(),
            utility: realised,
            expected,
            min_distance,
            nearest_target,
            gospa: g,
            errors,
        });
        // Re-plan, warm-started from the previous plan shifted by one step.
        let warm: Option<Vec<Command<2>>> = plan.as_ref().map(|p| {
            (0..nd)
                .flat_map(|i| {
                    let c = p.commands(i);
                    (0..t).map(move |h| c[(h + 1).min(t - 1)])
                })
                .collect()
        });
        plan = plan_now(&beliefs, &tracker, warm.as_deref(), &mut lrng)?;
        if let Some(p) = &plan {
            plans += 1;
            budget_stops += on_budget(p);
        }
    }
    let metrics = multi_metrics(scn, &steps, first_plan.as_ref(), (plans, budget_stops));
    let split = split(scn, nk, &steps);
    Ok(MultiRun {
        truth,
        history,
        first_plan,
        steps,
        drone_starts,
        metrics,
        split,
    })
}

/// The prior of a new track's velocity: the moment-matched Gaussian of the targets'
/// prior velocities (an equal-weight mixture), so that a track born on any target starts
/// with a velocity belief that covers it (the first target's prior alone would start
/// every track at its velocity). The position block is unused (a track is born at its
/// detection, with the radar covariance).
///
/// ```text
/// v̄ = (1/K) Σ_k m^k_v,   P_v = (1/K) Σ_k (P^k_vv + (m^k_v - v̄)(m^k_v - v̄)^T)
/// ```
fn birth_prior(targets: &[TargetSpec]) -> Result<Gaussian<f64, 4>> {
    let k = targets.len().max(1) as f64;
    let vel = |t: &TargetSpec| Vector2::new(t.prior.mean[2], t.prior.mean[3]);
    let mean_v = targets.iter().map(vel).sum::<Vector2<f64>>() / k;
    let mut cov = nalgebra::Matrix4::<f64>::identity();
    let mut pv = nalgebra::Matrix2::<f64>::zeros();
    for t in targets {
        let d = vel(t) - mean_v;
        pv += t.prior.cov.fixed_view::<2, 2>(2, 2) + d * d.transpose();
    }
    pv /= k;
    // Symmetrise: a sum of symmetric matrices, up to rounding.
    pv = (pv + pv.transpose()) * 0.5;
    cov.fixed_view_mut::<2, 2>(2, 2).copy_from(&pv);
    Ok(Gaussian::new(
        Vector4::new(0.0, 0.0, mean_v[0], mean_v[1]),
        cov,
    )?)
}

/// The squared position error and NEES of the confirmed track nearest to `x` when it is
/// within `cutoff` metres.
fn nearest_error(
    x: &Vector4<f64>,
    tracks: &[(u64, Gaussian<f64, 4>)],
    cutoff: f64,
) -> Result<Option<(f64, f64)>> {
    let p = PlanarDrone::position(x);
    let best = tracks.iter().min_by(|a, b| {
        let da = (PlanarDrone::position(&a.1.mean) - p).norm();
        let db = (PlanarDrone::position(&b.1.mean) - p).norm();
        da.total_cmp(&db)
    });
    let Some((_, g)) = best else {
        return Ok(None);
    };
    let e2 = (PlanarDrone::position(&g.mean) - p).norm_squared();
    if e2.sqrt() > cutoff {
        return Ok(None);
    }
    Ok(Some((e2, track_core::nees(g, x)?)))
}

fn multi_metrics(
    scn: &Scenario,
    steps: &[MultiStep],
    first: Option<&Plan<2>>,
    plans_on_budget: (usize, usize),
) -> Metrics {
    let pairs: Vec<(f64, f64)> = steps
        .iter()
        .flat_map(|s| s.errors.iter().flatten().copied())
        .collect();
    let n = pairs.len().max(1) as f64;
    let dt = scn.target.dt.unwrap_or(1.0);
    Metrics {
        rmse: if pairs.is_empty() {
            f64::NAN
        } else {
            (pairs.iter().map(|p| p.0).sum::<f64>() / n).sqrt()
        },
        nees: if pairs.is_empty() {
            f64::NAN
        } else {
            pairs.iter().map(|p| p.1).sum::<f64>() / n
        },
        first_rendezvous: steps
            .iter()
            .find(|s| s.min_distance.iter().any(|&d| d <= scn.rendezvous_radius))
            .map(|s| s.k as f64 * dt),
        utility: steps.iter().map(|s| s.utility).sum(),
        expected_first_plan: first.map_or(f64::NAN, |p| p.expected().mean),
        fresh_first_plan: None,
        plans_on_budget,
    }
}

fn split(scn: &Scenario, nk: usize, steps: &[MultiStep]) -> TargetSplit {
    let n = steps.len().max(1) as f64;
    let coverage = (0..nk)
        .map(|k| {
            steps
                .iter()
                .filter(|s| s.min_distance[k] <= scn.rendezvous_radius)
                .count() as f64
                / n
        })
        .collect();
    let drones = (0..nk)
        .map(|k| {
            steps
                .iter()
                .map(|s| s.nearest_target.iter().filter(|&&j| j == k).count() as f64)
                .sum::<f64>()
                / n
        })
        .collect();
    TargetSplit {
        coverage,
        drones,
        gospa: steps.iter().map(|s| s.gospa).sum::<f64>() / n,
    }
}

/// `mission.csv` of a multi-target run: one row per interval, with header
/// `k,t,utility,expected,gospa,tracks`, then per target `j = 1..K`
/// `T{j}_x1,T{j}_x2,T{j}_min_distance`, then per drone `d{i}_p1,d{i}_p2,d{i}_u1,d{i}_u2,
/// d{i}_target` (the drone's nearest true target, 1-based).
pub fn multi_mission_csv(scn: &Scenario, run: &MultiRun) -> String {
    use std::fmt::Write as _;
    let dt = scn.target.dt.unwrap_or(1.0);
    let nk = run.truth.len();
    let mut s = String::from("k,t,utility,expected,gospa,tracks");
    for j in 1..=nk {
        let _ = write!(s, ",T{j}_x1,T{j}_x2,T{j}_min_distance");
    }
    for i in 1..=scn.drones.len() {
        let _ = write!(s, ",d{i}_p1,d{i}_p2,d{i}_u1,d{i}_u2,d{i}_target");
    }
    s.push('\n');
    for st in &run.steps {
        let _ = write!(
            s,
            "{},{},{},{},{},{}",
            st.k,
            st.k as f64 * dt,
            st.utility,
            st.expected,
            st.gospa,
            st.tracks.len()
        );
        for (x, d) in st.targets.iter().zip(&st.min_distance) {
            let _ = write!(s, ",{},{},{d}", x[0], x[1]);
        }
        for ((d, u), j) in st.drones.iter().zip(&st.commands).zip(&st.nearest_target) {
            let _ = write!(s, ",{},{},{},{},{}", d[0], d[1], u[0], u[1], j + 1);
        }
        s.push('\n');
    }
    s
}

/// `tracks.csv` of a multi-target run: the confirmed tracks after each interval's scan,
/// `k,track,m1..m4,P11..P44` as `swarm-mission associate` writes them (`k` the interval).
pub fn multi_tracks_csv(run: &MultiRun) -> String {
    let rows = run.steps.iter().flat_map(|st| {
        st.tracks
            .iter()
            .map(move |(id, g)| (st.k, g, vec![*id as f64]))
    });
    // The track id goes first, after k, as in associate's tracks.csv.
    let mut s = String::from("k,track");
    for name in ["m1", "m2", "m3", "m4"] {
        s.push(',');
        s.push_str(name);
    }
    for r in 1..=4 {
        for c in 1..=4 {
            s.push_str(&format!(",P{r}{c}"));
        }
    }
    s.push('\n');
    for (k, g, id) in rows {
        s.push_str(&format!("{k},{}", id[0] as u64));
        for v in g.mean.iter() {
            s.push_str(&format!(",{v}"));
        }
        for r in 0..4 {
            for c in 0..4 {
                s.push_str(&format!(",{}", g.cov[(r, c)]));
            }
        }
        s.push('\n');
    }
    s
}

/// The figure of a multi-target run (`fig_targets.svg`): the true target paths, the
/// confirmed tracks, the detections of the targets and the clutter, and the drones'
/// paths, over the mission's intervals.
///
/// # Errors
///
/// [`Error::Plot`] if the backend fails.
pub fn multi_figure(scn: &Scenario, run: &MultiRun) -> Result<String> {
    use plotters::prelude::*;
    const NAME: &str = "fig_targets.svg";
    let err = |e: DrawingAreaErrorKind<std::io::Error>| Error::Plot {
        figure: NAME,
        message: format!("{e:?}"),
    };
    let mut hits = Vec::new();
    let mut clutter = Vec::new();
    for st in &run.steps {
        for (z, c) in st.scan.detections.iter().zip(&st.scan.clutter) {
            if *c {
                clutter.push((z[0], z[1]));
            } else {
                hits.push((z[0], z[1]));
            }
        }
    }
    let truth: Vec<Vec<(f64, f64)>> = (0..run.truth.len())
        .map(|j| {
            run.steps
                .iter()
                .map(|s| (s.targets[j][0], s.targets[j][1]))
                .collect()
        })
        .collect();
    let drones: Vec<Vec<(f64, f64)>> = (0..scn.drones.len())
        .map(|i| {
            std::iter::once((run.drone_starts[i][0], run.drone_starts[i][1]))
                .chain(run.steps.iter().map(|s| (s.drones[i][0], s.drones[i][1])))
                .collect()
        })
        .collect();
    let mut ids: Vec<u64> = run
        .steps
        .iter()
        .flat_map(|s| s.tracks.iter().map(|t| t.0))
        .collect();
    ids.sort_unstable();
    ids.dedup();
    let pts: Vec<(f64, f64)> = hits
        .iter()
        .copied()
        .chain(truth.iter().flatten().copied())
        .chain(drones.iter().flatten().copied())
        .collect();
    // The frame: the targets, the drones and their detections with a margin; clutter
    // outside it is not drawn (it spans the whole area).
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in &pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if pts.is_empty() {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let pad = ((x1 - x0).max(y1 - y0) * 0.08).max(10.0);
    let (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    let inside = |&(x, y): &(f64, f64)| x >= x0 && x <= x1 && y >= y0 && y <= y1;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{}: {} targets, {} drones, {} intervals",
                    scn.name,
                    run.truth.len(),
                    scn.drones.len(),
                    run.steps.len()
                ),
                ("sans-serif", 20),
            )
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("p1 (m)")
            .y_desc("p2 (m)")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(err)?;
        let grey = RGBColor(170, 170, 170);
        chart
            .draw_series(
                clutter
                    .iter()
                    .filter(|p| inside(p))
                    .map(|&p| Cross::new(p, 3, grey.stroke_width(1))),
            )
            .map_err(err)?
            .label("clutter (false alarm)")
            .legend(move |(a, b)| Cross::new((a + 10, b), 3, grey.stroke_width(1)));
        let dark = RGBColor(40, 40, 40);
        chart
            .draw_series(hits.iter().map(|&p| Circle::new(p, 2, dark.filled())))
            .map_err(err)?
            .label("detection of a target")
            .legend(move |(a, b)| Circle::new((a + 10, b), 2, dark.filled()));
        let black = RGBColor(0, 0, 0);
        for (j, path) in truth.iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(path.clone(), black.stroke_width(1)))
                .map_err(err)?;
            if j == 0 {
                s.label("true target path")
                    .legend(move |(a, b)| PathElement::new(vec![(a, b), (a + 20, b)], black));
            }
        }
        for (n, id) in ids.iter().enumerate() {
            let colour = Palette99::pick(n).to_rgba();
            let path: Vec<(f64, f64)> = run
                .steps
                .iter()
                .filter_map(|s| s.tracks.iter().find(|t| t.0 == *id))
                .map(|t| (t.1.mean[0], t.1.mean[1]))
                .collect();
            let s = chart
                .draw_series(LineSeries::new(path, colour.stroke_width(3)))
                .map_err(err)?;
            if n == 0 {
                s.label("confirmed track (one colour per id)")
                    .legend(move |(a, b)| {
                        PathElement::new(vec![(a, b), (a + 20, b)], colour.stroke_width(3))
                    });
            }
        }
        let blue = RGBColor(30, 90, 200);
        chart
            .draw_series(
                drones
                    .iter()
                    .filter_map(|p| p.first())
                    .map(|&start| TriangleMarker::new(start, 6, blue.filled())),
            )
            .map_err(err)?;
        for (i, path) in drones.iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(path.clone(), blue.stroke_width(2)))
                .map_err(err)?;
            if i == 0 {
                s.label("drone path (triangle: start)")
                    .legend(move |(a, b)| {
                        PathElement::new(vec![(a, b), (a + 20, b)], blue.stroke_width(2))
                    });
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// `summary.json` of a multi-target run: the single-target metrics' names, `gospa`,
/// and per target its `coverage` and `drones` ([`TargetSplit`]).
pub fn multi_summary(scn: &Scenario, run: &MultiRun) -> serde_json::Value {
    let m = &run.metrics;
    serde_json::json!({
        "scenario": scn.name,
        "seed": scn.seed,
        "tracking_rmse": m.rmse,
        "mean_nees": m.nees,
        "first_rendezvous": m.first_rendezvous,
        "mission_utility": m.utility,
        "expected_utility_first_plan": m.expected_first_plan,
        "intervals": run.steps.len(),
        "gospa": run.split.gospa,
        "targets": (0..run.truth.len()).map(|j| serde_json::json!({
            "target": j + 1,
            "coverage": run.split.coverage[j],
            "drones": run.split.drones[j],
        })).collect::<Vec<_>>(),
    })
}

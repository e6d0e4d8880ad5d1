//! The paper's heuristic seed: rendezvous command sets `S_ij` and the search over
//! assignments of one rendezvous step to each drone.

use nalgebra::SVector;
use rand::{Rng, RngExt};
use swarm_dyn::{Command, FollowSettings, RendezvousTable};
use utility::{Position, Utility};

use crate::engine::{Engine, Incumbent};
use crate::error::{Error, Result, setting, try_vec};
use crate::plan::{Outcome, Plan, SeedSearch, StartPoint, Stats, Termination};
use crate::planner::{Observer, Planner};
use crate::problem::Problem;
use crate::scenarios::PlanningScenarios;

/// The settings of the heuristic seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedSettings {
    /// The follow controller a drone uses after its rendezvous (swarm-dyn's).
    pub follow: FollowSettings,
    /// Enumerate all `T^Nd` assignments when there are at most this many; otherwise
    /// coordinate ascent. At least 1.
    pub enumeration_limit: usize,
    /// The starts of the coordinate ascent (at least 1): the earliest reachable
    /// rendezvous of each drone, all at `T`, all at 1, then uniform random assignments.
    pub starts: usize,
    /// The most sweeps over all drones per start (at least 1).
    pub max_sweeps: usize,
}

impl Default for SeedSettings {
    /// The default follow controller, enumeration up to 10 000 assignments, 4 starts of
    /// at most 20 sweeps.
    fn default() -> Self {
        Self {
            follow: FollowSettings::default(),
            enumeration_limit: 10_000,
            starts: 4,
            max_sweeps: 20,
        }
    }
}

impl SeedSettings {
    /// Checks the settings.
    ///
    /// # Errors
    ///
    /// [`crate::Error::InvalidSetting`] for a zero limit, start or sweep count, or a bad
    /// follow weight.
    pub fn validate(&self) -> Result<()> {
        setting(
            "enumeration_limit",
            self.enumeration_limit as f64,
            self.enumeration_limit >= 1,
            "must be >= 1",
        )?;
        setting(
            "starts",
            self.starts as f64,
            self.starts >= 1,
            "must be >= 1",
        )?;
        setting(
            "max_sweeps",
            self.max_sweeps as f64,
            self.max_sweeps >= 1,
            "must be >= 1",
        )?;
        setting(
            "follow.velocity_weight",
            self.follow.velocity_weight,
            self.follow.velocity_weight >= 0.0,
            "must be finite and >= 0",
        )
    }
}

/// The heuristic seed alone, as a planner (paper section V.B).
///
/// 1. `P_j` = the forecast's mean target positions, `j = 1..T`;
/// 2. `S_ij` = drone `i`'s rendezvous with `P_j` at step `j`, then the follow controller
///    on `P_{j+1} .. P_T` (`swarm_dyn::RendezvousTable`);
/// 3. the assignment `a ∈ {1..T}^Nd` (drone `i` flies `S_{i a_i}`) of highest expected
///    utility on the common scenarios: all `T^Nd` when at most
///    [`SeedSettings::enumeration_limit`], else coordinate ascent.
///
/// A problem's warm start is ignored. The plan's termination is
/// [`Termination::SeedOnly`].
///
/// # Math
///
/// ```text
/// a* = argmax_{a ∈ {1..T}^Nd} (1/N) Σ_s Σ_h γ^{h-1} U(x_{s,h}, {p_h(S_{i a_i}) + ε^i_{s,h}})
/// coordinate ascent:  a_i ← argmax_j J(a_1 .. a_{i-1}, j, a_{i+1} .. a_Nd),  i = 1..Nd, repeat
/// ```
///
/// Ties go to the lowest assignment in lexicographic order (enumeration) or to the
/// current choice (coordinate ascent), so the result is deterministic.
///
/// # References
///
/// Paper section V.B (`S_ij`, the `T^Nd` strategies); coordinate ascent over discrete
/// choices is the best-response dynamics of a potential game (Monderer & Shapley 1996):
/// each sweep never lowers `J`, so it ends at an assignment no single drone can improve.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HeuristicSeed {
    /// The settings.
    pub settings: SeedSettings,
}

impl HeuristicSeed {
    /// The seed with the given settings.
    ///
    /// # Errors
    ///
    /// As [`SeedSettings::validate`].
    pub fn new(settings: SeedSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Self { settings })
    }
}

impl<const S: usize, const D: usize> Planner<S, D> for HeuristicSeed {
    fn plan_on<U, R>(
        &self,
        problem: &Problem<'_, U, S, D>,
        scenarios: &PlanningScenarios<D>,
        rng: &mut R,
        observer: &mut dyn Observer<D>,
    ) -> Result<Plan<D>>
    where
        U: Utility<D> + Sync + ?Sized,
        R: Rng + ?Sized,
    {
        self.settings.validate()?;
        let mut engine = Engine::new(problem, scenarios)?;
        let s = seed(&mut engine, &self.settings, rng)?;
        let value = s.incumbent.estimate()?;
        observer.seed(s.search, &value);
        let stats = Stats {
            seed_evaluations: engine.evaluations,
            ..Stats::default()
        };
        let plan = crate::plan::assemble(
            &engine,
            s.incumbent,
            Outcome {
                rendezvous: Some(s.assignment),
                seed_value: Some(value),
                seed_search: Some(s.search),
                start: StartPoint::Seed,
                termination: Termination::SeedOnly,
                stats,
            },
        )?;
        observer.finished(&plan);
        Ok(plan)
    }
}

/// The seed's result: the incumbent, the assignment (1-based steps) and how it was found.
pub(crate) struct SeedResult<const S: usize, const D: usize> {
    pub(crate) incumbent: Incumbent<S, D>,
    pub(crate) assignment: Vec<usize>,
    pub(crate) search: SeedSearch,
}

pub(crate) fn seed<U, R, const S: usize, const D: usize>(
    engine: &mut Engine<'_, '_, U, S, D>,
    settings: &SeedSettings,
    rng: &mut R,
) -> Result<SeedResult<S, D>>
where
    U: Utility<D> + Sync + ?Sized,
    R: Rng + ?Sized,
{
    let problem = engine.problem;
    let (t, nd) = (problem.horizon(), problem.drones());
    let means: Vec<SVector<f64, S>> = problem.starts().iter().map(|g| g.mean).collect();
    let points = problem.target_means();
    let mut table = RendezvousTable::new();
    table.compute_into(problem.models(), &means, &points, &settings.follow)?;
    let mut paths = vec![Position::<D>::zeros(); nd * t * t];
    for i in 0..nd {
        for j in 0..t {
            let plan = table.plan(i, j + 1).ok_or(Error::Internal(
                "the rendezvous table has no command set S_ij for a step 1..=T",
            ))?;
            problem.model(i).position_path_into(
                &means[i],
                plan,
                &mut paths[(i * t + j) * t..(i * t + j + 1) * t],
            )?;
        }
    }

    let count = t.checked_pow(u32::try_from(nd).unwrap_or(u32::MAX));
    let (assignment, search) = match count {
        Some(count) if count <= settings.enumeration_limit => {
            let mut candidates = try_vec("seed assignments (T^Nd)", count)?;
            candidates.extend(0..count);
            let mut values = try_vec("seed assignment values (T^Nd)", count)?;
            values.resize(count, 0.0);
            engine.assignment_values(
                &paths,
                &candidates,
                |&c, a| {
                    let mut c = c;
                    for slot in a.iter_mut().rev() {
                        *slot = c % t;
                        c /= t;
                    }
                },
                &mut values,
            )?;
            let best = argmax(&values);
            let mut a = vec![0; nd];
            let mut c = best;
            for slot in a.iter_mut().rev() {
                *slot = c % t;
                c /= t;
            }
            (a, SeedSearch::Enumeration { assignments: count })
        }
        _ => coordinate_ascent(engine, &paths, &table, settings, rng)?,
    };

    let mut commands = vec![Command::<D>::zero(); nd * t];
    for (i, &j) in assignment.iter().enumerate() {
        let plan = table.plan(i, j + 1).ok_or(Error::Internal(
            "the rendezvous table has no command set for the chosen assignment",
        ))?;
        commands[i * t..(i + 1) * t].copy_from_slice(plan);
    }
    let incumbent = engine.incumbent(commands)?;
    Ok(SeedResult {
        incumbent,
        assignment: assignment.iter().map(|j| j + 1).collect(),
        search,
    })
}

/// The first index of the largest value.
fn argmax(values: &[f64]) -> usize {
    let mut best = 0;
    for (k, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = k;
        }
    }
    best
}

fn coordinate_ascent<U, R, const S: usize, const D: usize>(
    engine: &mut Engine<'_, '_, U, S, D>,
    paths: &[Position<D>],
    table: &RendezvousTable<D>,
    settings: &SeedSettings,
    rng: &mut R,
) -> Result<(Vec<usize>, SeedSearch)>
where
    U: Utility<D> + Sync + ?Sized,
    R: Rng + ?Sized,
{
    let (t, nd) = (engine.horizon(), engine.drones());
    // The starts, in order: earliest reachable rendezvous, all at T, all at 1, random.
    let mut starts: Vec<Vec<usize>> = Vec::with_capacity(settings.starts);
    let earliest: Vec<usize> = (0..nd)
        .map(|i| {
            (1..=t)
                .find(|&j| table.report(i, j).is_some_and(|r| r.reached))
                .unwrap_or(t)
                - 1
        })
        .collect();
    for candidate in [earliest, vec![t - 1; nd], vec![0; nd]] {
        if starts.len() < settings.starts && !starts.contains(&candidate) {
            starts.push(candidate);
        }
    }
    while starts.len() < settings.starts {
        starts.push((0..nd).map(|_| rng.random_range(0..t)).collect());
    }

    let steps: Vec<usize> = (0..t).collect();
    let mut values = vec![0.0; t];
    let mut best: Option<(f64, Vec<usize>)> = None;
    let mut sweeps = 0;
    for start in &starts {
        let mut current = start.clone();
        let mut value = f64::NEG_INFINITY;
        for _ in 0..settings.max_sweeps {
            sweeps += 1;
            let mut changed = false;
            for i in 0..nd {
                let frozen = &current;
                engine.assignment_values(
                    paths,
                    &steps,
                    |&j, a| {
                        a.copy_from_slice(frozen);
                        a[i] = j;
                    },
                    &mut values,
                )?;
                let mut choice = current[i];
                for (j, &v) in values.iter().enumerate() {
                    if v > values[choice] {
                        choice = j;
                    }
                }
                value = values[choice];
                if choice != current[i] {
                    current[i] = choice;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        if best.as_ref().is_none_or(|(v, _)| value > *v) {
            best = Some((value, current));
        }
    }
    let assignment = best
        .map(|(_, a)| a)
        .ok_or(Error::Internal("coordinate ascent ran from no start"))?;
    Ok((
        assignment,
        SeedSearch::CoordinateAscent {
            starts: starts.len(),
            sweeps,
        },
    ))
}

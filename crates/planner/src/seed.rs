//! The paper's heuristic seed: rendezvous command sets `S_ij` and the search over
//! assignments of one rendezvous step to each drone.

use nalgebra::SVector;
use rand::{Rng, RngExt};
use swarm_dyn::{Command, FollowSettings, RendezvousTable};
use utility::{Position, Utility};

use rayon::prelude::*;

use crate::engine::{Engine, Incumbent, Layout, Relative, separable};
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
    /// The most values (`f64`) of the precomputed table of every drone's lanes on every
    /// rendezvous command set (`Nd T² (1 + K) N` values, `K` the utility's count lanes;
    /// default `2^22`, 32 MiB). Beyond it the coordinate ascent computes a candidate's
    /// lanes when it needs them (less memory, more time; the same values), and the
    /// enumeration uses the generic evaluation.
    pub lane_table_limit: usize,
    /// Whether a rendezvous that the one- and two-corner go-arounds cannot repair is
    /// searched through the visibility graph of the zones' offset corners (a maze;
    /// default `true`). `false` keeps only the corner go-arounds, the repair before the
    /// maze search (a rendezvous behind several zones is then reported unreachable:
    /// [`crate::RendezvousStatus::NearestApproach`] when a one-corner go-around that
    /// misses it is flown, else [`crate::RendezvousStatus::Unreachable`]).
    pub maze_repair: bool,
}

impl Default for SeedSettings {
    /// The default follow controller, enumeration up to 10 000 assignments, 4 starts of
    /// at most 20 sweeps, a lane table of at most `2^22` values, the maze repair on.
    fn default() -> Self {
        Self {
            follow: FollowSettings::default(),
            enumeration_limit: 10_000,
            starts: 4,
            max_sweeps: 20,
            lane_table_limit: 1 << 22,
            maze_repair: true,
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
        let status = s.status;
        let mut plan = crate::plan::assemble(
            &engine,
            s.incumbent,
            Outcome {
                rendezvous: s.assignment,
                seed_value: Some(value),
                seed_search: Some(s.search),
                start: StartPoint::Seed,
                termination: Termination::SeedOnly,
                stats,
            },
        )?;
        plan.rendezvous_status = Some(status);
        plan.rendezvous_targets = s.targets;
        observer.finished(&plan);
        Ok(plan)
    }
}

/// The seed's result: the incumbent, the assignment (1-based steps) and how it was found.
pub(crate) struct SeedResult<const S: usize, const D: usize> {
    pub(crate) incumbent: Incumbent<S, D>,
    /// `None` when no assignment is separated and the seed coasts instead.
    pub(crate) assignment: Option<Vec<usize>>,
    /// How each drone's chosen rendezvous keeps out of the no-fly zones.
    pub(crate) status: Vec<crate::no_fly::RendezvousStatus>,
    pub(crate) search: SeedSearch,
    /// Several targets: the chosen target (0-based) per drone.
    pub(crate) targets: Option<Vec<usize>>,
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
    if problem.targets().len() > 1 {
        return crate::multi::seed(engine, settings, rng);
    }
    let (t, nd) = (problem.horizon(), problem.drones());
    let means: Vec<SVector<f64, S>> = problem.starts().iter().map(|g| g.mean).collect();
    let points = problem.target_means();
    let table = Rendezvous::compute(problem, &means, &points, &settings.follow)?;
    // The no-fly zones' feasibility check and go-around repair (the table's own sets
    // without zones): `options.commands[(i T + j) T ..]` is drone `i`'s set for step
    // `j + 1`, what the seed and the separation's pair table use.
    let options = crate::no_fly::seed_options(
        problem,
        &table,
        &points,
        &settings.follow,
        settings.maze_repair,
    )?;
    let option = |i: usize, j: usize| &options.commands[(i * t + j) * t..(i * t + j + 1) * t];
    let mut paths = vec![Position::<D>::zeros(); nd * t * t];
    for i in 0..nd {
        for j in 0..t {
            problem.model(i).position_path_into(
                &means[i],
                option(i, j),
                &mut paths[(i * t + j) * t..(i * t + j + 1) * t],
            )?;
        }
    }
    let mut pairs = match problem.separation() {
        Some(_) => Some(PairTable::new(problem, &options.commands)?),
        None => None,
    };

    let count = t.checked_pow(u32::try_from(nd).unwrap_or(u32::MAX));
    let (assignment, search) = match count {
        Some(count) if count <= settings.enumeration_limit => {
            let mut values = try_vec("seed assignment values (T^Nd)", count)?;
            values.resize(count, 0.0);
            match engine.layout {
                Some(l) if lane_table_fits(l, nd, t, settings.lane_table_limit) => {
                    let lanes = lane_table(engine, l, &paths)?;
                    enumerate_lanes(engine, l, &lanes, &mut values)?;
                }
                _ => {
                    let mut candidates = try_vec("seed assignments (T^Nd)", count)?;
                    candidates.extend(0..count);
                    engine.assignment_values(
                        &paths,
                        t,
                        &candidates,
                        |&c, a| decode(c, t, a),
                        &mut values,
                    )?;
                }
            }
            let mut a = vec![0; nd];
            match &mut pairs {
                None => decode(argmax(&values), t, &mut a),
                Some(pairs) => {
                    // The best separated assignment: in decreasing value (ties in
                    // lexicographic order, as argmax), the first without a conflict.
                    let mut order: Vec<usize> = (0..count).collect();
                    order.sort_by(|&x, &y| values[y].total_cmp(&values[x]));
                    decode(order[0], t, &mut a);
                    for c in order {
                        decode(c, t, &mut a);
                        if pairs.assignment_clear(&a) {
                            break;
                        }
                    }
                }
            }
            (a, SeedSearch::Enumeration { assignments: count })
        }
        _ => coordinate_ascent(
            engine,
            &paths,
            &table,
            &options.status,
            pairs.as_mut(),
            settings,
            rng,
        )?,
    };

    let mut commands = vec![Command::<D>::zero(); nd * t];
    for (i, &j) in assignment.iter().enumerate() {
        commands[i * t..(i + 1) * t].copy_from_slice(option(i, j));
    }
    let status = |a: &[usize]| -> Vec<crate::no_fly::RendezvousStatus> {
        a.iter()
            .enumerate()
            .map(|(i, &j)| options.status[i * t + j])
            .collect()
    };
    let separated = pairs
        .as_mut()
        .is_none_or(|p| p.assignment_clear(&assignment));
    if separated {
        let incumbent = engine.incumbent(commands)?;
        return Ok(SeedResult {
            incumbent,
            status: status(&assignment),
            assignment: Some(assignment.iter().map(|j| j + 1).collect()),
            search,
            targets: None,
        });
    }
    // No assignment keeps the drones apart. A re-plan with a pair closer than the
    // separation: the escape that drives such pairs apart, if it keeps every bound.
    let mut escaping = |escape: Option<Vec<Command<D>>>| -> Result<Option<SeedResult<S, D>>> {
        let Some(escape) = escape else {
            return Ok(None);
        };
        let states = crate::separation::mean_states(problem, &escape)?;
        let keeps_out = crate::no_fly::violations(problem, &escape)? == 0;
        if !keeps_out || crate::separation::plan_conflict(problem, &states, &escape).is_some() {
            return Ok(None);
        }
        Ok(Some(SeedResult {
            incumbent: engine.incumbent(escape)?,
            status: vec![crate::no_fly::RendezvousStatus::Direct; nd],
            assignment: None,
            search,
            targets: None,
        }))
    };
    if let Some(r) = escaping(crate::separation::escape_commands(problem)?)? {
        return Ok(r);
    }
    // Otherwise coast (every command zero), if that keeps the drones apart.
    let coast = vec![Command::<D>::zero(); nd * t];
    let states = crate::separation::mean_states(problem, &coast)?;
    if let Some(c) = crate::separation::plan_conflict(problem, &states, &coast) {
        // Last, the escape widened to every pair the drones' momentum brings too close.
        if let Some(r) = escaping(crate::separation::escape_widened(problem)?)? {
            return Ok(r);
        }
        return Err(crate::separation::conflict_error(c));
    }
    Ok(SeedResult {
        incumbent: engine.incumbent(coast)?,
        // Coasting: the zones' status of the direct sets does not describe it.
        status: vec![crate::no_fly::RendezvousStatus::Direct; nd],
        assignment: None,
        search,
        targets: None,
    })
}

/// The rendezvous command sets `S_ij`: one table for all drones (towards the forecast
/// means), or with a separation one per drone, towards its station around them
/// ([`crate::separation::stations`]).
pub(crate) struct Rendezvous<const D: usize> {
    tables: Vec<RendezvousTable<D>>,
}

impl<const D: usize> Rendezvous<D> {
    pub(crate) fn compute<U: Utility<D> + ?Sized, const S: usize>(
        problem: &Problem<'_, U, S, D>,
        means: &[SVector<f64, S>],
        points: &[SVector<f64, D>],
        follow: &FollowSettings,
    ) -> Result<Self> {
        let offsets = match points.first() {
            Some(first) => crate::separation::stations(problem, first),
            None => Vec::new(),
        };
        if offsets.iter().all(|o| *o == SVector::<f64, D>::zeros()) {
            let mut table = RendezvousTable::new();
            table.compute_into(problem.models(), means, points, follow)?;
            return Ok(Self {
                tables: vec![table],
            });
        }
        let mut tables = Vec::with_capacity(means.len());
        for (i, o) in offsets.iter().enumerate() {
            let station: Vec<SVector<f64, D>> = points.iter().map(|p| p + o).collect();
            let mut table = RendezvousTable::new();
            table.compute_into(
                std::slice::from_ref(problem.model(i)),
                &means[i..i + 1],
                &station,
                follow,
            )?;
            tables.push(table);
        }
        Ok(Self { tables })
    }

    /// `S_ij`, `j = 1..=T`.
    pub(crate) fn plan(&self, i: usize, j: usize) -> Result<&[Command<D>]> {
        let found = match self.tables.as_slice() {
            [one] => one.plan(i, j),
            many => many.get(i).and_then(|t| t.plan(0, j)),
        };
        found.ok_or(Error::Internal(
            "the rendezvous table has no command set S_ij for a step 1..=T",
        ))
    }

    /// The report of `S_ij`.
    pub(crate) fn report(&self, i: usize, j: usize) -> Option<&swarm_dyn::RendezvousReport> {
        match self.tables.as_slice() {
            [one] => one.report(i, j),
            many => many.get(i).and_then(|t| t.report(0, j)),
        }
    }
}

/// Whether two drones' rendezvous command sets keep them separated, per pair of choices,
/// computed when first asked (`Nd² T²` entries: 0 unknown, 1 clear, 2 conflict).
struct PairTable<'p, U: ?Sized, const S: usize, const D: usize> {
    problem: &'p Problem<'p, U, S, D>,
    /// `states[(i T + j) (T + 1) + k]`: drone `i` on `S_i,j+1` at step `k`.
    states: Vec<SVector<f64, S>>,
    commands: Vec<Command<D>>,
    known: Vec<u8>,
}

impl<'p, U: Utility<D> + ?Sized, const S: usize, const D: usize> PairTable<'p, U, S, D> {
    /// Over the seed's command sets, `commands[(i T + j) T ..]` drone `i`'s for step `j + 1`.
    fn new(problem: &'p Problem<'p, U, S, D>, options: &[Command<D>]) -> Result<Self> {
        let (t, nd) = (problem.horizon(), problem.drones());
        let size = crate::error::checked_size("seed pair table (Nd^2 T^2)", &[nd, nd, t, t])?;
        let mut states = vec![SVector::<f64, S>::zeros(); nd * t * (t + 1)];
        let mut commands = vec![Command::<D>::zero(); nd * t * t];
        for i in 0..nd {
            for j in 0..t {
                let plan = options
                    .get((i * t + j) * t..(i * t + j + 1) * t)
                    .ok_or(Error::Internal("the seed has no command set S_ij"))?;
                commands[(i * t + j) * t..(i * t + j + 1) * t].copy_from_slice(plan);
                let row = &mut states[(i * t + j) * (t + 1)..(i * t + j + 1) * (t + 1)];
                row[0] = problem.starts()[i].mean;
                let (head, tail) = row.split_at_mut(1);
                problem.model(i).mean_path_into(&head[0], plan, tail)?;
            }
        }
        let mut known = try_vec("seed pair table (Nd^2 T^2)", size)?;
        known.resize(size, 0);
        Ok(Self {
            problem,
            states,
            commands,
            known,
        })
    }

    /// Whether drone `i` on `S_i,a+1` and drone `j` on `S_j,b+1` stay separated.
    fn clear(&mut self, (i, a): (usize, usize), (j, b): (usize, usize)) -> bool {
        let (t, nd) = (self.problem.horizon(), self.problem.drones());
        let ((i, a), (j, b)) = if i < j {
            ((i, a), (j, b))
        } else {
            ((j, b), (i, a))
        };
        let slot = ((i * nd + j) * t + a) * t + b;
        match self.known[slot] {
            1 => return true,
            2 => return false,
            _ => {}
        }
        let path = |d: usize, c: usize| {
            (
                self.problem.model(d),
                &self.states[(d * t + c) * (t + 1)..(d * t + c + 1) * (t + 1)],
                &self.commands[(d * t + c) * t..(d * t + c + 1) * t],
            )
        };
        let required = crate::separation::required(self.problem, i, j);
        let ok = crate::separation::pair_clear(path(i, a), path(j, b), 0, required).is_none();
        self.known[slot] = if ok { 1 } else { 2 };
        ok
    }

    /// Whether the assignment `a` (0-based steps) keeps every pair separated.
    fn assignment_clear(&mut self, a: &[usize]) -> bool {
        (0..a.len()).all(|i| (i + 1..a.len()).all(|j| self.clear((i, a[i]), (j, a[j]))))
    }

    /// Whether drone `i` on `S_i,c+1` clears every other drone at its choice in `a`.
    fn choice_clear(&mut self, a: &[usize], i: usize, c: usize) -> bool {
        (0..a.len())
            .filter(|&j| j != i)
            .all(|j| self.clear((i, c), (j, a[j])))
    }
}

/// Assignment number `c` (lexicographic, drone 0 the most significant digit) into `a`.
pub(crate) fn decode(mut c: usize, t: usize, a: &mut [usize]) {
    for slot in a.iter_mut().rev() {
        *slot = c % t;
        c /= t;
    }
}

/// Whether the lane table (`Nd T² L N` values) is within `limit`.
fn lane_table_fits(l: Layout, nd: usize, t: usize, limit: usize) -> bool {
    [nd, t, t, l.block()]
        .iter()
        .try_fold(1usize, |a, &b| a.checked_mul(b))
        .is_some_and(|size| size <= limit)
}

/// The lanes of every drone on every rendezvous command set: block `(i T + j) T + h` is
/// drone `i` on `S_i,j+1` at step `h`, computed in parallel (the values do not depend on
/// the split).
fn lane_table<U, const S: usize, const D: usize>(
    engine: &mut Engine<'_, '_, U, S, D>,
    l: Layout,
    paths: &[Position<D>],
) -> Result<Vec<f64>>
where
    U: Utility<D> + Sync + ?Sized,
{
    let (t, nd, m) = (engine.horizon(), engine.drones(), l.block());
    let mut table = try_vec("seed lane table (Nd T^2 L N)", nd * t * t * m)?;
    table.resize(nd * t * t * m, 0.0);
    let problem = engine.problem;
    let sc = &engine.relative;
    let rows = nd * t;
    let per = rows.div_ceil(engine.workers.len());
    engine
        .workers
        .par_iter_mut()
        .zip(table.par_chunks_mut(per * t * m))
        .enumerate()
        .try_for_each(|(c, (w, chunk))| -> Result<()> {
            let sep = separable(problem.utility())?;
            for (r, row) in chunk.chunks_mut(t * m).enumerate() {
                let ij = c * per + r;
                let i = ij / t;
                for (h, block) in row.chunks_mut(m).enumerate() {
                    l.drone(sep, sc, (h, i), &paths[ij * t + h], &mut w.q, block)?;
                }
            }
            Ok(())
        })?;
    Ok(table)
}

/// The mean expected utility of every assignment (numbered as in [`decode`]) from the
/// lane table, in parallel over contiguous ranges of assignments. Each worker keeps the
/// combined lanes of drones `0..=l` for the current digits (`prefix`), so that moving
/// to the next assignment recombines only the levels whose digit changed: about `T N L`
/// work per assignment, whatever `Nd`.
fn enumerate_lanes<U, const S: usize, const D: usize>(
    engine: &mut Engine<'_, '_, U, S, D>,
    l: Layout,
    table: &[f64],
    values: &mut [f64],
) -> Result<()>
where
    U: Utility<D> + Sync + ?Sized,
{
    let (t, nd, m) = (engine.horizon(), engine.drones(), l.block());
    let count = values.len();
    engine.evaluations += count;
    let problem = engine.problem;
    let weights = &engine.weights;
    let per = count.div_ceil(engine.workers.len());
    let lanes = |i: usize, j: usize, h: usize| &table[((i * t + j) * t + h) * m..][..m];
    engine
        .workers
        .par_iter_mut()
        .zip(values.par_chunks_mut(per))
        .enumerate()
        .try_for_each(|(c, (w, out))| -> Result<()> {
            let sep = separable(problem.utility())?;
            let levels = nd.saturating_sub(1) * t * m;
            if w.prefix.len() < levels {
                w.prefix.resize(levels, 0.0);
            }
            let mut a = vec![0; nd];
            let start = c * per;
            decode(start, t, &mut a);
            for (k, v) in out.iter_mut().enumerate() {
                // The first level whose digit changed since the previous assignment.
                let mut from = 0;
                if k > 0 {
                    let mut d = nd - 1;
                    loop {
                        a[d] += 1;
                        if a[d] < t || d == 0 {
                            break;
                        }
                        a[d] = 0;
                        d -= 1;
                    }
                    from = d;
                }
                for level in from..nd - 1 {
                    for h in 0..t {
                        let (before, here) = w.prefix.split_at_mut(level * t * m);
                        let dst = &mut here[h * m..(h + 1) * m];
                        if level == 0 {
                            dst.copy_from_slice(lanes(0, a[0], h));
                        } else {
                            let prev = &before[((level - 1) * t + h) * m..][..m];
                            l.combined(dst, prev, lanes(level, a[level], h));
                        }
                    }
                }
                w.acc.fill(0.0);
                for (h, &g) in weights.iter().enumerate() {
                    let last = lanes(nd - 1, a[nd - 1], h);
                    if nd == 1 {
                        l.finish(sep, last, g, &mut w.acc);
                    } else {
                        let prev = &w.prefix[((nd - 2) * t + h) * m..][..m];
                        l.finish_combined(sep, prev, last, g, &mut w.acc);
                    }
                }
                *v = w.acc.iter().sum::<f64>() / w.acc.len() as f64;
            }
            Ok(())
        })
}

/// The first index of the largest value.
pub(crate) fn argmax(values: &[f64]) -> usize {
    let mut best = 0;
    for (k, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = k;
        }
    }
    best
}

/// The lanes path of the coordinate ascent: the lanes of each drone at its current
/// rendezvous, and either the whole lane table or the lanes of one rendezvous computed
/// when needed.
struct LaneAscent {
    l: Layout,
    table: Option<Vec<f64>>,
    /// `cur[(i T + h) L N ..]`: drone `i` at its current choice.
    cur: Vec<f64>,
    /// The other drones' combined lanes per step.
    rest: Vec<f64>,
}

impl LaneAscent {
    fn new<U, const S: usize, const D: usize>(
        engine: &mut Engine<'_, '_, U, S, D>,
        l: Layout,
        paths: &[Position<D>],
        limit: usize,
    ) -> Result<Self>
    where
        U: Utility<D> + Sync + ?Sized,
    {
        let (t, nd, m) = (engine.horizon(), engine.drones(), l.block());
        let table = if lane_table_fits(l, nd, t, limit) {
            Some(lane_table(engine, l, paths)?)
        } else {
            None
        };
        Ok(Self {
            l,
            table,
            cur: vec![0.0; nd * t * m],
            rest: vec![0.0; t * m],
        })
    }

    /// Drone `i`'s lanes on `S_i,j+1` over the horizon (`T L N`): the table's row, or
    /// computed into `scratch`.
    fn row<'a, U, const S: usize, const D: usize>(
        &'a self,
        problem: &Problem<'_, U, S, D>,
        sc: &Relative,
        paths: &[Position<D>],
        (i, j): (usize, usize),
        q: &mut [f64],
        scratch: &'a mut [f64],
    ) -> Result<&'a [f64]>
    where
        U: Utility<D> + Sync + ?Sized,
    {
        let (t, m) = (problem.horizon(), self.l.block());
        if let Some(table) = &self.table {
            return Ok(&table[(i * t + j) * t * m..][..t * m]);
        }
        let sep = separable(problem.utility())?;
        let row = &mut scratch[..t * m];
        for (h, block) in row.chunks_mut(m).enumerate() {
            self.l
                .drone(sep, sc, (h, i), &paths[(i * t + j) * t + h], q, block)?;
        }
        Ok(row)
    }

    /// [`LaneAscent::row`] copied into `out` (a drone's current lanes).
    fn row_into<U, const S: usize, const D: usize>(
        &self,
        problem: &Problem<'_, U, S, D>,
        sc: &Relative,
        paths: &[Position<D>],
        (i, j): (usize, usize),
        q: &mut [f64],
        out: &mut [f64],
    ) -> Result<()>
    where
        U: Utility<D> + Sync + ?Sized,
    {
        let tm = problem.horizon() * self.l.block();
        match &self.table {
            Some(table) => {
                out[..tm].copy_from_slice(&table[(i * problem.horizon() + j) * tm..][..tm])
            }
            None => {
                // Computed in place: no copy.
                self.row(problem, sc, paths, (i, j), q, out)?;
            }
        }
        Ok(())
    }

    /// Sets every drone's current lanes for the assignment `a`.
    fn set<U, const S: usize, const D: usize>(
        &mut self,
        engine: &mut Engine<'_, '_, U, S, D>,
        paths: &[Position<D>],
        a: &[usize],
    ) -> Result<()>
    where
        U: Utility<D> + Sync + ?Sized,
    {
        let tm = engine.horizon() * self.l.block();
        let (problem, sc) = (engine.problem, &engine.relative);
        let mut cur = std::mem::take(&mut self.cur);
        let q = &mut engine.workers[0].q;
        let mut result = Ok(());
        for (i, &j) in a.iter().enumerate() {
            result = self.row_into(problem, sc, paths, (i, j), q, &mut cur[i * tm..][..tm]);
            if result.is_err() {
                break;
            }
        }
        self.cur = cur;
        result
    }

    /// `values[j]`: the mean expected utility with drone `i` on `S_i,j+1` and the others
    /// at their current choices, `j` in parallel.
    fn responses<U, const S: usize, const D: usize>(
        &mut self,
        engine: &mut Engine<'_, '_, U, S, D>,
        paths: &[Position<D>],
        i: usize,
        steps: &[usize],
        values: &mut [f64],
    ) -> Result<()>
    where
        U: Utility<D> + Sync + ?Sized,
    {
        let (t, m) = (engine.horizon(), self.l.block());
        let l = self.l;
        let sep = separable(engine.problem.utility())?;
        for (h, rest) in self.rest.chunks_exact_mut(m).enumerate() {
            l.combine_drones(sep, &self.cur, (t, h), Some(i), rest);
        }
        let this = &*self;
        let (problem, sc) = (engine.problem, &engine.relative);
        let weights = &engine.weights;
        crate::engine::evaluate_batch(
            &mut engine.workers,
            &mut engine.evaluations,
            steps,
            values,
            #[inline(always)]
            |w, &j| {
                let sep = separable(problem.utility())?;
                let (scratch, q, acc) = (&mut w.row, &mut w.q, &mut w.acc);
                let row = this.row(problem, sc, paths, (i, j), q, scratch)?;
                acc.fill(0.0);
                for (h, &g) in weights.iter().enumerate() {
                    let (rest, lanes) = (&this.rest[h * m..][..m], &row[h * m..][..m]);
                    l.finish_combined(sep, rest, lanes, g, acc);
                }
                Ok(acc.iter().sum::<f64>() / acc.len() as f64)
            },
        )
    }
}

fn coordinate_ascent<U, R, const S: usize, const D: usize>(
    engine: &mut Engine<'_, '_, U, S, D>,
    paths: &[Position<D>],
    table: &Rendezvous<D>,
    status: &[crate::no_fly::RendezvousStatus],
    mut pairs: Option<&mut PairTable<'_, U, S, D>>,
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
                .find(|&j| {
                    table.report(i, j).is_some_and(|r| r.reached)
                        && status[i * t + j - 1].flies_own_set()
                })
                .unwrap_or(t)
                - 1
        })
        .collect();
    for candidate in [earliest, vec![t - 1; nd], vec![0; nd]] {
        if starts.len() < settings.starts && !starts.contains(&candidate) {
            starts.push(candidate);
        }
    }
    // Random starts, without repeats (a few tries each: there may be fewer distinct
    // assignments than starts asked for).
    let mut tries = 0;
    while starts.len() < settings.starts && tries < 16 * settings.starts {
        tries += 1;
        let candidate: Vec<usize> = (0..nd).map(|_| rng.random_range(0..t)).collect();
        if !starts.contains(&candidate) {
            starts.push(candidate);
        }
    }
    let mut lanes = match engine.layout {
        Some(l) => Some(LaneAscent::new(
            engine,
            l,
            paths,
            settings.lane_table_limit,
        )?),
        None => None,
    };

    let steps: Vec<usize> = (0..t).collect();
    let mut values = vec![0.0; t];
    let mut best: Option<(f64, Vec<usize>)> = None;
    let mut sweeps = 0;
    for start in &starts {
        let mut current = start.clone();
        let mut value = f64::NEG_INFINITY;
        if let Some(lanes) = &mut lanes {
            lanes.set(engine, paths, &current)?;
        }
        for _ in 0..settings.max_sweeps {
            sweeps += 1;
            let mut changed = false;
            for i in 0..nd {
                match &mut lanes {
                    Some(lanes) => lanes.responses(engine, paths, i, &steps, &mut values)?,
                    None => {
                        let frozen = &current;
                        engine.assignment_values(
                            paths,
                            t,
                            &steps,
                            |&j, a| {
                                a.copy_from_slice(frozen);
                                a[i] = j;
                            },
                            &mut values,
                        )?;
                    }
                }
                if let Some(pairs) = pairs.as_deref_mut() {
                    // The airspace: a choice that conflicts with another drone's current
                    // one is no response.
                    for (j, v) in values.iter_mut().enumerate() {
                        if !pairs.choice_clear(&current, i, j) {
                            *v = f64::NEG_INFINITY;
                        }
                    }
                }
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
                    if let Some(lanes) = &mut lanes {
                        let tm = t * lanes.l.block();
                        let mut cur = std::mem::take(&mut lanes.cur);
                        let (problem, sc) = (engine.problem, &engine.relative);
                        let q = &mut engine.workers[0].q;
                        let row = &mut cur[i * tm..(i + 1) * tm];
                        let result = lanes.row_into(problem, sc, paths, (i, choice), q, row);
                        lanes.cur = cur;
                        result?;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        if best.as_ref().is_none_or(|(v, _)| value > *v) {
            let separated = pairs
                .as_deref_mut()
                .is_none_or(|p| p.assignment_clear(&current));
            if separated || best.is_none() {
                best = Some((if separated { value } else { f64::NEG_INFINITY }, current));
            }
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

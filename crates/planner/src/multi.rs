//! The heuristic seed over several targets (issue 19): each drone chooses a target and a
//! rendezvous step.
//!
//! # Math
//!
//! With `K` targets of forecast means `P^k_1 .. P^k_T`, `S^k_ij` is drone `i`'s
//! rendezvous with `P^k_j` at step `j`, then the follow controller on `P^k_{j+1} ..
//! P^k_T` (the paper's `S_ij` per target). A choice of drone `i` is `c_i = (k_i, j_i)`,
//! numbered `k T + (j - 1)`; the seed is
//!
//! ```text
//! c* = argmax_{c ∈ ({1..K} x {1..T})^Nd} (1/N) Σ_s Σ_h γ^{h-1} U_K(x^1_{s,h} .. x^K_{s,h},
//!                                                         {p_h(S^{k_i}_{i j_i}) + ε^i_{s,h}})
//! ```
//!
//! over all `(K T)^Nd` choices when at most the enumeration limit, else by coordinate
//! ascent (best responses, one drone at a time) as for one target. Ties go to the lowest
//! number (enumeration) or the current choice (ascent).

use nalgebra::SVector;
use rand::{Rng, RngExt};
use swarm_dyn::{Command, RendezvousTable};
use utility::{Position, Utility};

use crate::engine::Engine;
use crate::error::{Error, Result, try_vec};
use crate::no_fly::RendezvousStatus;
use crate::plan::SeedSearch;
use crate::seed::{SeedResult, SeedSettings, argmax, decode};

/// The seed of a problem with several targets (`problem.targets().len() > 1`).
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
    let (t, nd, k) = (problem.horizon(), problem.drones(), problem.targets().len());
    let choices = k * t;
    let means: Vec<SVector<f64, S>> = problem.starts().iter().map(|g| g.mean).collect();
    // commands[(i C + c) T ..]: drone i's command set for choice c = k T + j (0-based j).
    let mut commands = vec![Command::<D>::zero(); nd * choices * t];
    let mut reached = vec![false; nd * choices];
    for target in 0..k {
        let points = problem
            .target_means_of(target)
            .ok_or(Error::Internal("a target index out of range"))?;
        let mut table = RendezvousTable::new();
        table.compute_into(problem.models(), &means, &points, &settings.follow)?;
        for i in 0..nd {
            for j in 0..t {
                let c = target * t + j;
                let plan = table.plan(i, j + 1).ok_or(Error::Internal(
                    "the rendezvous table has no command set S_ij for a step 1..=T",
                ))?;
                commands[(i * choices + c) * t..(i * choices + c + 1) * t].copy_from_slice(plan);
                reached[i * choices + c] = table.report(i, j + 1).is_some_and(|r| r.reached);
            }
        }
    }
    let option = |i: usize, c: usize| &commands[(i * choices + c) * t..(i * choices + c + 1) * t];
    let mut paths = vec![Position::<D>::zeros(); nd * choices * t];
    for i in 0..nd {
        for c in 0..choices {
            problem.model(i).position_path_into(
                &means[i],
                option(i, c),
                &mut paths[(i * choices + c) * t..(i * choices + c + 1) * t],
            )?;
        }
    }

    let count = choices.checked_pow(u32::try_from(nd).unwrap_or(u32::MAX));
    let (assignment, search) = match count {
        Some(count) if count <= settings.enumeration_limit => {
            let mut values = try_vec("seed assignment values ((K T)^Nd)", count)?;
            values.resize(count, 0.0);
            let mut candidates = try_vec("seed assignments ((K T)^Nd)", count)?;
            candidates.extend(0..count);
            engine.assignment_values(
                &paths,
                choices,
                &candidates,
                |&c, a| decode(c, choices, a),
                &mut values,
            )?;
            let mut a = vec![0; nd];
            decode(argmax(&values), choices, &mut a);
            (a, SeedSearch::Enumeration { assignments: count })
        }
        _ => ascent(engine, &paths, choices, &reached, settings, rng)?,
    };

    let mut chosen = vec![Command::<D>::zero(); nd * t];
    for (i, &c) in assignment.iter().enumerate() {
        chosen[i * t..(i + 1) * t].copy_from_slice(option(i, c));
    }
    let incumbent = engine.incumbent(chosen)?;
    Ok(SeedResult {
        incumbent,
        assignment: Some(assignment.iter().map(|c| c % t + 1).collect()),
        status: vec![RendezvousStatus::Direct; nd],
        search,
        targets: Some(assignment.iter().map(|c| c / t).collect()),
    })
}

/// Coordinate ascent over (target, step) choices. Starts, in order: drone `i` to target
/// `i mod K` at its earliest reached step, the same at step `T`, then uniform random
/// choices.
fn ascent<U, R, const S: usize, const D: usize>(
    engine: &mut Engine<'_, '_, U, S, D>,
    paths: &[Position<D>],
    choices: usize,
    reached: &[bool],
    settings: &SeedSettings,
    rng: &mut R,
) -> Result<(Vec<usize>, SeedSearch)>
where
    U: Utility<D> + Sync + ?Sized,
    R: Rng + ?Sized,
{
    let (t, nd) = (engine.horizon(), engine.drones());
    let k = choices / t;
    let spread = |i: usize| (i % k) * t;
    let earliest: Vec<usize> = (0..nd)
        .map(|i| {
            let base = spread(i);
            base + (0..t)
                .find(|&j| reached[i * choices + base + j])
                .unwrap_or(t - 1)
        })
        .collect();
    let last: Vec<usize> = (0..nd).map(|i| spread(i) + t - 1).collect();
    let mut starts: Vec<Vec<usize>> = Vec::with_capacity(settings.starts);
    for candidate in [earliest, last] {
        if starts.len() < settings.starts && !starts.contains(&candidate) {
            starts.push(candidate);
        }
    }
    let mut tries = 0;
    while starts.len() < settings.starts && tries < 16 * settings.starts {
        tries += 1;
        let candidate: Vec<usize> = (0..nd).map(|_| rng.random_range(0..choices)).collect();
        if !starts.contains(&candidate) {
            starts.push(candidate);
        }
    }
    let all: Vec<usize> = (0..choices).collect();
    let mut values = vec![0.0; choices];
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
                    choices,
                    &all,
                    |&c, a| {
                        a.copy_from_slice(frozen);
                        a[i] = c;
                    },
                    &mut values,
                )?;
                let mut choice = current[i];
                for (c, &v) in values.iter().enumerate() {
                    if v > values[choice] {
                        choice = c;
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

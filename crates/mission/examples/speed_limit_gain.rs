//! What the exact speed limit gains over the paper's fixed disc of commands (issue 15):
//! on the embedded paper-like scenario (`g D = 1`) for several seeds and every utility,
//! the earliest step at which each drone can meet the forecast, the planned meeting
//! steps, the plans' expected utility re-estimated on 20 000 fresh scenarios (paired,
//! the same scenarios for both plans), and the closed-loop mission utility.
//!
//! `cargo run --profile test -p mission --example speed_limit_gain` (the numbers of
//! `docs/speed_limit.md`).

use mission::{Meeting, Scenario, UtilityKind, plan_at_present, run_mission, track_history};
use nalgebra::Vector2;
use planner::{EvaluationSettings, PlanningScenarios, Problem};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_dyn::{FollowSettings, PlanarDrone, SpeedLimitKind};
use utility::{Evaluator, Position, Strategy};

fn positions(
    models: &[PlanarDrone],
    starts: &[nalgebra::Vector4<f64>],
    plan: &planner::Plan<2>,
    t: usize,
) -> Vec<Position<2>> {
    let nd = starts.len();
    let mut out = vec![Position::<2>::zeros(); t * nd];
    for i in 0..nd {
        let mut path = vec![Vector2::zeros(); t];
        models[i]
            .position_path_into(&starts[i], plan.commands(i), &mut path)
            .unwrap_or_default();
        for h in 0..t {
            out[h * nd + i] = path[h];
        }
    }
    out
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seeds = [2016u64, 1, 2, 3, 4];
    println!(
        "seed | utility | earliest reach disc / exact | planned meets disc / exact | fresh E[J] disc | fresh E[J] exact | exact - disc (paired SE)"
    );
    let mut loop_rows = Vec::new();
    for &seed in &seeds {
        let disc = Scenario::paper()?.with_seed(seed);
        let mut exact = disc.clone();
        exact.planner.speed_limit = SpeedLimitKind::Exact;
        let tracked = track_history(&disc)?;
        let t = disc.horizon;
        let points: Vec<Vector2<f64>> = tracked
            .forecast
            .means()
            .map(|m| Vector2::new(m[0], m[1]))
            .collect();
        let starts: Vec<_> = disc.drones.iter().map(|d| d.start.mean).collect();
        let earliest = |scn: &Scenario| -> Result<Vec<String>, Box<dyn std::error::Error>> {
            let models = scn.drone_models()?;
            let table = models[0].rendezvous_table(&starts, &points, &FollowSettings::default())?;
            Ok((0..starts.len())
                .map(|i| {
                    (1..=t)
                        .find(|&j| table.report(i, j).is_some_and(|r| r.reached))
                        .map_or("-".to_string(), |j| j.to_string())
                })
                .collect())
        };
        let (ed, ee) = (earliest(&disc)?, earliest(&exact)?);
        let models = exact.drone_models()?;
        let gaussians: Vec<_> = exact.drones.iter().map(|d| d.start).collect();
        for kind in UtilityKind::ALL {
            let pd = plan_at_present(&disc, &tracked, kind)?.plan;
            let pe = plan_at_present(&exact, &tracked, kind)?.plan;
            let meets = |p: &planner::Plan<2>| -> String {
                (0..p.drones())
                    .map(|i| {
                        Meeting::of(p, i, disc.rendezvous_radius)
                            .meets
                            .map_or("-".into(), |s| s.to_string())
                    })
                    .collect::<Vec<_>>()
                    .join(",")
            };
            let utility = exact.utility.build(kind)?;
            let problem = Problem::new(&models, &gaussians, &tracked.forecast, t, &*utility)?
                .with_discount(exact.utility.discount)
                .with_evaluation(EvaluationSettings {
                    scenarios: 20_000,
                    drone_noise: true,
                })?;
            let mut rng = ChaCha8Rng::seed_from_u64(0xF00D ^ seed);
            let fresh = PlanningScenarios::draw(&problem, &mut rng)?;
            let full = fresh.full_horizon()?;
            let (a, b) = (
                positions(&models, &starts, &pe, t),
                positions(&models, &starts, &pd, t),
            );
            let sa = Strategy::new(&a, t)?;
            let sb = Strategy::new(&b, t)?;
            let paired = Evaluator::new(&full).paired_difference(
                &*utility,
                &sa,
                &sb,
                exact.utility.discount,
            )?;
            println!(
                "{seed} | {} | {} / {} | {} / {} | {:.3} | {:.3} | {:+.3} ({:.3})",
                kind.name(),
                ed.join(","),
                ee.join(","),
                meets(&pd),
                meets(&pe),
                paired.b.mean,
                paired.a.mean,
                paired.difference.mean,
                paired.difference.std_error,
            );
        }
        let rd = run_mission(&disc)?;
        let re = run_mission(&exact)?;
        loop_rows.push((seed, rd.metrics, re.metrics));
    }
    println!();
    println!("seed | mission utility disc | exact | first rendezvous (s) disc | exact");
    for (seed, d, e) in loop_rows {
        println!(
            "{seed} | {:.3} | {:.3} | {:?} | {:?}",
            d.utility, e.utility, d.first_rendezvous, e.first_rendezvous
        );
    }
    Ok(())
}

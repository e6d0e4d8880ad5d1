//! Library-level properties: the embedded scenario, the Monte Carlo's independence of the
//! thread count, the all-or-nothing output folder.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use mission::{Output, Scenario, monte_carlo};

#[test]
fn the_embedded_scenario_parses_with_three_drones_and_horizon_6() {
    let s = Scenario::paper().unwrap();
    assert_eq!(s.drones.len(), 3);
    assert_eq!(s.horizon, 6);
    // Drones at different distances from the target's expected position at t_p.
    let d: Vec<f64> = s
        .drones
        .iter()
        .map(|d| (d.start.mean[0] - 64.0).hypot(d.start.mean[1] - 21.0))
        .collect();
    assert!(d[0] < d[1] && d[1] < d[2], "{d:?}");
}

fn small() -> Scenario {
    let mut s = Scenario::paper().unwrap();
    s.mission_steps = 3;
    s.planner.evaluation.scenarios = 30;
    s.planner.planner.climb.max_evaluations = 30;
    s
}

#[test]
fn monte_carlo_on_one_thread_and_on_two_threads_is_bit_identical() {
    let s = small();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let a = one.install(|| monte_carlo(&s, 3, &|| {})).unwrap();
    let b = two.install(|| monte_carlo(&s, 3, &|| {})).unwrap();
    assert_eq!(a, b);
    // And run i is the mission with seed + i.
    let r = mission::run_mission(&s.clone().with_seed(s.seed + 2)).unwrap();
    assert_eq!(r.metrics, a.runs[2]);
}

#[test]
fn commit_into_an_existing_folder_replaces_its_files_and_leaves_no_temporary_folder() {
    let root = std::env::temp_dir().join(format!("mission-commit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let dir = root.join("out");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("keep.txt"), "mine").unwrap();
    std::fs::write(dir.join("a.csv"), "old").unwrap();
    let mut out = Output::new();
    out.add("a.csv", "new");
    out.add("b.csv", "b");
    out.commit(&dir).unwrap();
    assert_eq!(std::fs::read_to_string(dir.join("a.csv")).unwrap(), "new");
    assert_eq!(std::fs::read_to_string(dir.join("b.csv")).unwrap(), "b");
    assert_eq!(
        std::fs::read_to_string(dir.join("keep.txt")).unwrap(),
        "mine"
    );
    let entries: Vec<_> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(entries.len(), 1, "{entries:?}");
    // A fresh folder is created whole.
    out.commit(&root.join("fresh")).unwrap();
    assert!(root.join("fresh/b.csv").exists());
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn in_the_paper_scenario_far_drones_meet_the_target_later_than_near_ones() {
    // The paper's qualitative result (Fig. 3-4): with the closest-drone and tiers
    // utilities the drones meet the target in the order of their distance.
    let s = Scenario::paper().unwrap();
    let tracked = mission::track_history(&s).unwrap();
    for kind in [mission::UtilityKind::Closest, mission::UtilityKind::Tiers] {
        let p = mission::plan_at_present(&s, &tracked, kind).unwrap().plan;
        // "Meets" is the first step within the rendezvous radius; every drone does.
        let steps: Vec<usize> = (0..3)
            .map(|i| {
                mission::Meeting::of(&p, i, s.rendezvous_radius)
                    .meets
                    .unwrap()
            })
            .collect();
        assert!(
            steps[0] <= steps[1] && steps[1] <= steps[2],
            "{kind:?}: {steps:?}"
        );
        assert!(steps[0] < steps[2], "{kind:?}: {steps:?}");
    }
}

//! Track management: M-of-N confirmation and deletion against their definition, the
//! velocity prior of new tracks, stable ids on a simulated scene.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)] // test helpers outside #[test] fns

mod common;

use common::model;
use nalgebra::{Matrix2, Matrix4, SVector, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use track_core::{Gaussian, LinearGaussian};
use track_multi::{
    Area, DetectionSettings, Error, JpdaSettings, Method, TargetSpec, TrackEstimate, TrackRules,
    Tracker, simulate_scene,
};

const SETTINGS: DetectionSettings = DetectionSettings {
    p_detect: 0.9,
    clutter_density: 1e-6,
    gate_probability: 0.99,
};

fn prior() -> Gaussian<f64, 4> {
    Gaussian::new(
        Vector4::new(0.0, 0.0, 0.0, 0.0),
        Matrix4::from_diagonal(&Vector4::new(1e6, 1e6, 4.0, 4.0)),
    )
    .unwrap()
}

const METHODS: [Method; 2] = [
    Method::Gnn,
    Method::Jpda(JpdaSettings {
        max_events: 1_000_000,
    }),
];

/// Track 1's life under a hit pattern (scan 1, the birth, is a hit): a stationary
/// target's detection exactly where it is on a hit, nothing on a miss. Returns the scans
/// of its confirmation and of its deletion.
fn life(pattern: &[bool], rules: TrackRules, method: Method) -> (Option<usize>, Option<usize>) {
    let m = model();
    let mut tracker = Tracker::new(&m, &prior(), SETTINGS, rules, method).unwrap();
    let (mut confirmed, mut deleted) = (None, None);
    for (s, &h) in pattern.iter().enumerate() {
        let dets = if h {
            vec![Vector2::new(500.0, 500.0)]
        } else {
            vec![]
        };
        let r = tracker.step(&dets).unwrap();
        if r.confirmed.contains(&1) {
            confirmed = Some(s + 1);
        }
        if r.deleted.contains(&1) {
            deleted = Some(s + 1);
        }
    }
    (confirmed, deleted)
}

/// The definition (Blackman and Popoli 3.2, as `TrackRules` states it), with `extra`
/// hits more required than `M` (0: the rule; 1: the off-by-one variant).
fn definition(pattern: &[bool], rules: TrackRules, extra: usize) -> (Option<usize>, Option<usize>) {
    let [m, n] = rules.confirm;
    let (mut hits, mut tentative_misses) = (0, 0);
    for t in 1..=n.min(pattern.len()) {
        hits += usize::from(pattern[t - 1]);
        tentative_misses = if pattern[t - 1] {
            0
        } else {
            tentative_misses + 1
        };
        if rules
            .tentative_delete_after
            .is_some_and(|k| tentative_misses >= k)
        {
            // A tentative track closing `k` misses in a row (no confirmation on a miss).
            return (None, Some(t));
        }
        if hits >= m + extra {
            // Confirmed at t; deleted at the first scan closing `delete_after` misses.
            let mut misses = 0;
            for u in t + 1..=pattern.len() {
                misses = if pattern[u - 1] { 0 } else { misses + 1 };
                if misses >= rules.delete_after {
                    return (Some(t), Some(u));
                }
            }
            return (Some(t), None);
        }
    }
    (None, (n <= pattern.len()).then_some(n))
}

fn rules_agree_on_all_patterns(extra: usize) -> bool {
    let length = 8;
    let mut all = true;
    for confirm in [[1, 1], [2, 3], [3, 3], [2, 4], [3, 5], [3, 8]] {
        for (delete_after, tentative_delete_after) in [1, 2, 3]
            .into_iter()
            .flat_map(|d| [(d, None), (d, Some(1)), (d, Some(2))])
        {
            let rules = TrackRules {
                confirm,
                delete_after,
                tentative_delete_after,
            };
            for code in 0..(1u32 << (length - 1)) {
                let mut pattern = vec![true];
                pattern.extend((0..length - 1).map(|b| code >> b & 1 == 1));
                for method in METHODS {
                    all &= life(&pattern, rules, method) == definition(&pattern, rules, extra);
                }
            }
        }
    }
    all
}

/// Every hit pattern of 8 scans, 6 confirmation rules, 3 deletion rules, without and with
/// a tentative deletion after 1 or 2 misses in a row, GNN and JPDA.
#[test]
fn m_of_n_confirmation_and_deletion_match_definition() {
    assert!(rules_agree_on_all_patterns(0));
}

/// The same comparison against a rule asking for one hit more fails.
#[test]
fn m_of_n_test_rejects_rule_off_by_one() {
    assert!(!rules_agree_on_all_patterns(1));
}

#[test]
fn new_track_starts_at_detection_with_model_velocity_prior() {
    let m = model();
    let p = Gaussian::new(
        Vector4::new(9.0, 9.0, 3.0, -2.0),
        Matrix4::new(
            50.0, 0.0, 0.0, 0.0, 0.0, 50.0, 0.0, 0.0, 0.0, 0.0, 4.0, 1.0, 0.0, 0.0, 1.0, 5.0,
        ),
    )
    .unwrap();
    let mut tracker = Tracker::new(&m, &p, SETTINGS, TrackRules::default(), Method::Gnn).unwrap();
    let r = tracker.step(&[Vector2::new(100.0, 200.0)]).unwrap();
    assert_eq!(r.born, vec![1]);
    let t = &tracker.tracks()[0];
    assert_eq!(t.state.mean, Vector4::new(100.0, 200.0, 3.0, -2.0));
    let mut want = Matrix4::zeros();
    want.fixed_view_mut::<2, 2>(0, 0).copy_from(m.obs_cov());
    want.fixed_view_mut::<2, 2>(2, 2)
        .copy_from(&Matrix2::new(4.0, 1.0, 1.0, 5.0));
    assert_eq!(t.state.cov, want);
}

#[test]
fn bad_track_rules_are_typed_errors() {
    let m = model();
    for (confirm, delete_after, name) in [
        ([3, 2], 3, "confirm"),
        ([0, 2], 3, "confirm"),
        ([2, 3], 0, "delete_after"),
    ] {
        let err = Tracker::new(
            &m,
            &prior(),
            SETTINGS,
            TrackRules {
                confirm,
                delete_after,
                tentative_delete_after: None,
            },
            Method::Gnn,
        )
        .unwrap_err();
        assert!(
            matches!(err, Error::InvalidTrackRule { name: n, .. } if n == name),
            "{err}"
        );
    }
}

#[test]
fn zero_tentative_deletion_is_a_typed_error() {
    let rules = TrackRules {
        tentative_delete_after: Some(0),
        ..TrackRules::default()
    };
    let err = Tracker::new(&model(), &prior(), SETTINGS, rules, Method::Gnn).unwrap_err();
    assert!(
        matches!(
            err,
            Error::InvalidTrackRule {
                name: "tentative_delete_after",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn radar_other_than_position_selection_is_unsupported() {
    let base = model();
    let scaled = LinearGaussian::from_matrices(
        *base.transition(),
        *base.process_cov(),
        base.observation() * 2.0,
        *base.obs_cov(),
    )
    .unwrap();
    assert!(matches!(
        Tracker::new(
            &scaled,
            &prior(),
            SETTINGS,
            TrackRules::default(),
            Method::Gnn
        ),
        Err(Error::UnsupportedModel { .. })
    ));
}

#[test]
fn non_finite_detection_is_a_typed_error_in_step() {
    let m = model();
    let mut tracker =
        Tracker::new(&m, &prior(), SETTINGS, TrackRules::default(), Method::Gnn).unwrap();
    assert_eq!(
        tracker.step(&[Vector2::new(0.0, 0.0), Vector2::new(f64::NAN, 1.0)]),
        Err(Error::NonFinite {
            row: 1,
            k: 0,
            component: 0
        })
    );
}

/// `truth[k][i]`: target i's state at scan k + 1.
type Truth = Vec<Vec<Option<SVector<f64, 4>>>>;

/// Three targets 800 m apart, 60 scans, p_detect 0.9, 4 false alarms per scan. With
/// `confirm = [3, 4]` a false alarm's tentative track (gate about 1600 m², so 1.6e-3
/// false alarms in it per scan) is confirmed with probability about 3 (1.6e-3)² ≈ 8e-6,
/// 2e-3 over the 240 born in the run.
fn three_target_run(rules: TrackRules, method: Method) -> (Truth, Vec<TrackEstimate<4>>) {
    let m = model();
    let area = Area::new([0.0, 0.0], [2000.0, 2000.0]).unwrap();
    let targets: Vec<_> = [
        (200.0, 200.0, 2.0, 1.0),
        (1000.0, 1000.0, -1.0, 2.0),
        (1800.0, 300.0, -2.0, 0.0),
    ]
    .into_iter()
    .map(|(x, y, u, v)| {
        TargetSpec::always(Gaussian::new(Vector4::new(x, y, u, v), Matrix4::identity()).unwrap())
    })
    .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let scene = simulate_scene(&m, &targets, 60, &SETTINGS, &area, &mut rng).unwrap();
    let mut tracker = Tracker::new(&m, &prior(), SETTINGS, rules, method).unwrap();
    let est = tracker.run(&scene.scans).unwrap();
    (scene.truth, est)
}

/// From scan 20 on (confirmation takes 3 hits in 4 scans, retried after a failure), each target is followed by exactly one confirmed track within 30 m,
/// always the same id, and no other confirmed track exists.
fn ids_stable(truth: &Truth, est: &[TrackEstimate<4>]) -> bool {
    let mut owner: Vec<Option<u64>> = vec![None; 3];
    for (k, states) in truth.iter().enumerate().skip(19) {
        let here: Vec<_> = est.iter().filter(|e| e.k == k + 1).collect();
        if here.len() != 3 {
            return false;
        }
        for (i, x) in states.iter().enumerate() {
            let x = x.unwrap();
            let near: Vec<_> = here
                .iter()
                .filter(|e| (e.state.mean.fixed_rows::<2>(0) - x.fixed_rows::<2>(0)).norm() < 30.0)
                .collect();
            if near.len() != 1 || owner[i].is_some_and(|o| o != near[0].id) {
                return false;
            }
            owner[i] = Some(near[0].id);
        }
    }
    true
}

#[test]
fn ids_stay_stable_on_three_separated_targets() {
    for method in METHODS {
        let (truth, est) = three_target_run(
            TrackRules {
                confirm: [3, 4],
                delete_after: 4,
                tentative_delete_after: None,
            },
            method,
        );
        assert!(ids_stable(&truth, &est), "{method:?}");
    }
}

/// The same check on a tracker that deletes a track at its first miss fails: with
/// p_detect = 0.9 over 3 x 56 scans a miss is all but certain (1 - 0.9^168 ≈ 1), and the
/// target is then picked up by a new track with a new id.
#[test]
fn id_stability_test_rejects_deletion_at_first_miss() {
    for method in METHODS {
        let (truth, est) = three_target_run(
            TrackRules {
                confirm: [3, 4],
                delete_after: 1,
                tentative_delete_after: None,
            },
            method,
        );
        assert!(!ids_stable(&truth, &est), "{method:?}");
    }
}

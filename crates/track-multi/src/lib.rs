//! Several targets from unlabelled detections with clutter.
//!
//! The paper tracks one target from labelled radar fixes. A surveillance radar returns, per
//! scan, a set of unlabelled position detections: some targets missed (probability
//! `1 - p_detect`), some returns false (a Poisson number of false alarms uniform over the
//! area). This crate, on `track-core`'s linear-Gaussian model and Kalman filter, provides:
//!
//! - [`Area`], [`DetectionSettings`], [`Scans`]: the validated inputs (`[area]`,
//!   `[detections]` and a `Y.csv` with several rows per `k`), and [`simulate_scene`];
//! - [`Gate`] and [`Hypotheses`]: chi-square gating and Bar-Shalom's parametric event
//!   likelihoods (detection probability, gate probability, clutter density);
//! - [`gnn`]: the global nearest neighbour, an optimal assignment (the `lsap` crate);
//! - [`jpda`]: exact JPDA marginals by enumerating the joint events of each cluster
//!   ([`clusters`]), and [`pda_update`];
//! - [`Tracker`]: M-of-N initiation with the model's velocity prior, confirmation,
//!   deletion after misses ([`TrackRules`]), stable integer ids;
//! - [`gospa`] (with its localisation, missed and false parts), [`ospa`] and
//!   [`id_switches`] against a simulated truth.
//!
//! # Example
//!
//! Simulate two targets in clutter and associate one scan:
//!
//! ```
//! use nalgebra::{Matrix4, Vector4};
//! use rand::SeedableRng;
//! use rand_chacha::ChaCha8Rng;
//! use track_core::{ContinuousModel, Gaussian, KalmanFilter, LinearGaussian};
//! use track_multi::{
//!     Area, DetectionSettings, Hypotheses, JpdaSettings, PredictedMeasurement, TargetSpec,
//!     gnn, jpda, simulate_scene,
//! };
//!
//! # fn main() -> Result<(), track_multi::Error> {
//! let motion = ContinuousModel::<f64, 4>::viscous(0.1, 0.5)?;
//! let model = LinearGaussian::position_radar(&motion, 1.0, 5.0)?;
//! let area = Area::new([0.0, 0.0], [1000.0, 1000.0])?;
//! let settings = DetectionSettings { p_detect: 0.9, clutter_density: 1e-5, gate_probability: 0.99 };
//! let targets: Vec<_> = [Vector4::new(300.0, 300.0, 5.0, 0.0), Vector4::new(700.0, 600.0, 0.0, -5.0)]
//!     .into_iter()
//!     .map(|m| Gaussian::new(m, Matrix4::identity()).map(TargetSpec::always))
//!     .collect::<Result<_, _>>()?;
//! let mut rng = ChaCha8Rng::seed_from_u64(1);
//! let scene = simulate_scene(&model, &targets, 5, &settings, &area, &mut rng)?;
//!
//! // Predict both targets from their priors and associate the first scan.
//! let kf = KalmanFilter::new(&model);
//! let predicted: Vec<_> = targets.iter().map(|t| kf.predict(&t.prior)).collect();
//! let z: Vec<_> = predicted.iter().map(|p| PredictedMeasurement::new(&model, p)).collect::<Result<_, _>>()?;
//! let scan = &scene.scans.as_slice()[0];
//! let hyp = Hypotheses::new(&z, &scan.detections, &settings)?;
//! let best = gnn(&hyp)?;
//! let marginals = jpda(&hyp, &JpdaSettings::default())?;
//! for i in 0..2 {
//!     let total: f64 = marginals.miss[i] + marginals.beta[i].iter().map(|b| b.1).sum::<f64>();
//!     assert!((total - 1.0).abs() < 1e-12);
//! }
//! assert_eq!(best.detection.len(), 2);
//! # Ok(())
//! # }
//! ```

mod detection;
mod error;
mod gnn;
mod hypotheses;
mod jpda;
mod metrics;
mod simulate;
mod tracker;

pub use detection::{Area, DetectionSettings, Scan, Scans};
pub use error::{Error, Result};
pub use gnn::{Assignment, gnn};
pub use hypotheses::{Gate, Hypotheses, PredictedMeasurement};
pub use jpda::{Cluster, JpdaSettings, Marginals, clusters, jpda, pda_update};
pub use metrics::{Gospa, MetricSettings, gospa, id_switches, ospa};
pub use simulate::{Origin, Scene, TargetSpec, simulate_scene};
pub use tracker::{Method, ScanReport, Track, TrackEstimate, TrackRules, TrackStatus, Tracker};

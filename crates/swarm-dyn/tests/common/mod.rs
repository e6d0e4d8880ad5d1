//! Shared test helpers: tolerances and independent oracles.
#![allow(dead_code, clippy::unwrap_used)] // test helpers: a failure is a test failure

pub mod tolerance;

use nalgebra::{SMatrix, SVector};
use swarm_dyn::{Command, DroneModel, DroneParams, PlanarDrone};

/// The paper-like planar drone used by most tests.
pub fn paper_drone() -> PlanarDrone {
    PlanarDrone::new(DroneParams {
        interval: 1.0,
        viscosity: 0.4,
        vmax: 15.0,
        accel_psd: 0.2,
        fix_std: 2.0,
    })
    .unwrap()
}

/// The gains α_m = position block of E^m F, from dense matrix powers (the oracle of the
/// crate's recurrence).
pub fn dense_gains<const S: usize, const D: usize>(model: &DroneModel<S, D>, j: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(j);
    let mut m: SMatrix<f64, S, D> = *model.input_matrix();
    for _ in 0..j {
        out.push(m[(0, 0)]);
        m = model.transition() * m;
    }
    out
}

/// The noise-free state after the commands by dense `E x + F u` (oracle of the
/// crate's structured step).
pub fn dense_rollout<const S: usize, const D: usize>(
    model: &DroneModel<S, D>,
    start: &SVector<f64, S>,
    commands: &[SVector<f64, D>],
) -> SVector<f64, S> {
    let mut x = *start;
    for u in commands {
        x = model.transition() * x + model.input_matrix() * u;
    }
    x
}

/// The position at step `j = commands.len()` by dense algebra.
pub fn dense_position<const S: usize, const D: usize>(
    model: &DroneModel<S, D>,
    start: &SVector<f64, S>,
    commands: &[SVector<f64, D>],
) -> SVector<f64, D> {
    let x = dense_rollout(model, start, commands);
    SVector::<f64, D>::from_fn(|i, _| x[i])
}

/// The raw vectors of a command sequence.
pub fn values<const D: usize>(commands: &[Command<D>]) -> Vec<SVector<f64, D>> {
    commands.iter().map(|c| *c.value()).collect()
}

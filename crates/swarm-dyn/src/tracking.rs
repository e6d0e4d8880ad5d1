//! Drone tracking: each drone's own noisy (possibly lost) position fixes filtered with
//! `track-core`'s Kalman filter and the known command as input.

use nalgebra::SVector;
use rand::Rng;
use track_core::{Fix, Gaussian, KalmanFilter, Update};

use crate::Result;
use crate::model::{Command, DroneModel};
use crate::rollout::{check_len, standard_normal};

/// The Kalman filter of one drone's state from its own position fixes (paper eq. 8-9).
///
/// A thin layer over [`track_core::KalmanFilter`] on [`DroneModel::fix_model`]: the
/// prediction adds the known effect `F u` of the command, the update is `track-core`'s
/// (Joseph form, lost components skipped).
///
/// # Math
///
/// ```text
/// x_{k|k-1} = E x_{k-1|k-1} + F u_{k-1},   P_{k|k-1} = E P E^T + Q
/// K = P_{k|k-1} G^T (G P_{k|k-1} G^T + σ² I)^{-1}  over the observed components
/// ```
///
/// # References
///
/// Paper eq. 7-9; R. E. Kalman, 1960.
#[derive(Debug, Clone, Copy)]
pub struct DroneTracker<'a, const S: usize, const D: usize> {
    model: &'a DroneModel<S, D>,
    filter: KalmanFilter<'a, f64, S, D>,
}

impl<'a, const S: usize, const D: usize> DroneTracker<'a, S, D> {
    /// A tracker over `model`.
    pub fn new(model: &'a DroneModel<S, D>) -> Self {
        Self {
            model,
            filter: KalmanFilter::new(model.fix_model()),
        }
    }

    /// The prediction `x_{k|k-1}` from `x_{k-1|k-1}` under the command `u_{k-1}`.
    ///
    /// # Errors
    ///
    /// [`crate::Error::InadmissibleCommand`] for a command checked against a looser limit.
    pub fn predict(
        &self,
        state: &Gaussian<f64, S>,
        command: &Command<D>,
    ) -> Result<Gaussian<f64, S>> {
        self.model.check_command(command, 0)?;
        let input = self.model.input_matrix() * command.value();
        Ok(self.filter.predict_with_input(state, &input))
    }

    /// The update of a predicted belief with the drone's own fix (any component may be
    /// lost: a lost fix returns the prior).
    ///
    /// # Errors
    ///
    /// [`crate::Error::Track`] for a non-finite observed component or a singular innovation
    /// covariance.
    pub fn update(&self, prior: &Gaussian<f64, S>, fix: &Fix<f64, D>) -> Result<Update<f64, S, D>> {
        Ok(self.filter.update(prior, fix)?)
    }

    /// Predict under `command`, then update with `fix`.
    ///
    /// # Errors
    ///
    /// As [`DroneTracker::predict`] and [`DroneTracker::update`].
    pub fn step(
        &self,
        state: &Gaussian<f64, S>,
        command: &Command<D>,
        fix: &Fix<f64, D>,
    ) -> Result<Update<f64, S, D>> {
        let prior = self.predict(state, command)?;
        self.update(&prior, fix)
    }

    /// The filtered beliefs `x_{1|1} .. x_{n|n}` from the prior of `x_0`, the commands
    /// `u_0 .. u_{n-1}` and the fixes `y_1 .. y_n`.
    ///
    /// # Errors
    ///
    /// [`crate::Error::DimensionMismatch`] when the lengths differ; [`crate::Error::Track`] for a bad
    /// prior; the errors of [`DroneTracker::step`].
    pub fn filter(
        &self,
        prior: &Gaussian<f64, S>,
        commands: &[Command<D>],
        fixes: &[Fix<f64, D>],
    ) -> Result<Vec<Gaussian<f64, S>>> {
        check_len("fixes (one per command)", commands.len(), fixes.len())?;
        prior.validate()?;
        let mut state = *prior;
        let mut out = Vec::with_capacity(fixes.len());
        for (c, y) in commands.iter().zip(fixes) {
            state = self.step(&state, c, y)?.posterior;
            out.push(state);
        }
        Ok(out)
    }
}

/// A simulated drone flight: the true states and the drone's own fixes of them.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct DroneFlight<const S: usize, const D: usize> {
    /// The initial state `x_0`, drawn from the start belief.
    pub initial: SVector<f64, S>,
    /// The true states `x_1 .. x_n`.
    pub states: Vec<SVector<f64, S>>,
    /// The fixes `y_1 .. y_n`, all components observed.
    pub fixes: Vec<Fix<f64, D>>,
}

impl<const S: usize, const D: usize> DroneModel<S, D> {
    /// Simulates a flight under the commands: `x_0 ~ start`,
    /// `x_k = E x_{k-1} + F u_{k-1} + w_{k-1}`, `y_k = G x_k + v_k` (paper eq. 8-9).
    ///
    /// Reproducible: the draws are, in order, `x_0` (`S` normals), then per step `w`
    /// (`S`) and `v` (`D`).
    ///
    /// # Errors
    ///
    /// [`crate::Error::Track`] for a bad start belief; [`crate::Error::InadmissibleCommand`].
    pub fn simulate<R: Rng + ?Sized>(
        &self,
        start: &Gaussian<f64, S>,
        commands: &[Command<D>],
        rng: &mut R,
    ) -> Result<DroneFlight<S, D>> {
        start.validate()?;
        self.check_commands(commands)?;
        let start_sqrt = track_core::psd_sqrt(&start.cov);
        let initial = start.mean + start_sqrt * standard_normal::<S, R>(rng);
        let l = self.process_cov_sqrt();
        let sigma = self.params().fix_std;
        let mut x = initial;
        let mut states = Vec::with_capacity(commands.len());
        let mut fixes = Vec::with_capacity(commands.len());
        for c in commands {
            x = self.step_unchecked(&x, c) + l * standard_normal::<S, R>(rng);
            let y = Self::position(&x) + standard_normal::<D, R>(rng) * sigma;
            states.push(x);
            fixes.push(Fix::full(y));
        }
        Ok(DroneFlight {
            initial,
            states,
            fixes,
        })
    }
}

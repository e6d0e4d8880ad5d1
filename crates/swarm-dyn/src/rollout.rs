//! Rollouts of a command sequence: the mean path, the covariance at every step, and
//! seeded stochastic paths.

use nalgebra::{Matrix3, SMatrix, SVector};
use rand::Rng;
use track_core::{Gaussian, check_covariance, psd_sqrt};

use crate::model::{Command, DroneModel, check_finite_vector};
use crate::{Error, Result};

/// The Gaussian belief of a drone's state at every step of a command sequence.
///
/// `states[k - 1]` is the belief of `x_k`, `k = 1..n`, after the commands
/// `u_0 .. u_{k-1}` from the start belief of `x_0`.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Rollout<const S: usize, const D: usize> {
    /// The belief of `x_0`.
    pub start: Gaussian<f64, S>,
    /// The beliefs of `x_1 .. x_n`.
    pub states: Vec<Gaussian<f64, S>>,
}

impl<const S: usize, const D: usize> Rollout<S, D> {
    /// The number of steps `n`.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether the rollout has no step.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The belief of `x_k`, `k = 0..=n` (`k = 0` is the start).
    pub fn at(&self, k: usize) -> Option<&Gaussian<f64, S>> {
        if k == 0 {
            Some(&self.start)
        } else {
            self.states.get(k - 1)
        }
    }

    /// The mean position at step `k`, metres.
    pub fn position_mean(&self, k: usize) -> Option<SVector<f64, D>> {
        self.at(k)
            .map(|g| SVector::<f64, D>::from_fn(|i, _| g.mean[i]))
    }

    /// The covariance of the position at step `k`, m².
    pub fn position_cov(&self, k: usize) -> Option<SMatrix<f64, D, D>> {
        self.at(k)
            .map(|g| SMatrix::<f64, D, D>::from_fn(|i, j| g.cov[(i, j)]))
    }

    /// The radius of the one-sigma circle of the position at step `k` (the paper's green
    /// circle), metres: see [`one_sigma_radius`]; `None` for `k > n`.
    ///
    /// # Errors
    ///
    /// As [`one_sigma_radius`] (the rollout's covariances are positive semi-definite by
    /// construction, so only a hand-edited rollout can fail).
    pub fn one_sigma_radius(&self, k: usize) -> Result<Option<f64>> {
        self.position_cov(k)
            .map(|c| one_sigma_radius(&c))
            .transpose()
    }
}

/// The radius of the smallest circle (sphere) around the mean that contains the
/// one-sigma ellipse of a position covariance: `sqrt(λ_max(P))`, metres.
///
/// # Math
///
/// ```text
/// one-sigma ellipse  {p : (p - m)^T P^{-1} (p - m) <= 1},   radius = sqrt(λ_max(P))
/// P is symmetrised first: P <- (P + P^T) / 2
/// D = 1:  λ = P11
/// D = 2:  λ_max,min = (P11 + P22) / 2 ± sqrt(((P11 - P22) / 2)² + P12²)
/// D = 3:  nalgebra's stack symmetric eigenvalues of the 3x3 matrix
/// D >= 4: cyclic Jacobi rotations on a stack copy (Golub & Van Loan, §8.5)
/// accepted when λ_min >= -sqrt(ε) D max|λ|   (track-core's PSD tolerance);
/// a λ_max in [-tol, 0) (rounding of a zero covariance) gives radius 0
/// ```
///
/// For the isotropic covariances of this crate's rollouts (`P = σ² I`) it is `σ`. Nothing
/// is allocated: the planner calls it for every drone and step.
///
/// # Errors
///
/// [`Error::NonFinite`] (index in column-major order) for a NaN or infinite entry;
/// [`Error::Track`] wrapping `track_core::Error::NotPositiveSemiDefinite` for a matrix
/// with an eigenvalue below `-sqrt(ε) D max|λ|` (indefinite beyond rounding).
///
/// # References
///
/// G. H. Golub and C. F. Van Loan, *Matrix Computations*, 4th ed., 2013, §8.5 (Jacobi).
pub fn one_sigma_radius<const D: usize>(cov: &SMatrix<f64, D, D>) -> Result<f64> {
    if let Some(index) = cov.iter().position(|x| !x.is_finite()) {
        return Err(Error::NonFinite {
            what: "position covariance",
            index,
        });
    }
    let (min, max) = match D {
        0 => (0.0, 0.0),
        1 => (cov[(0, 0)], cov[(0, 0)]),
        2 => {
            let h = 0.5 * (cov[(0, 0)] + cov[(1, 1)]);
            let d = 0.5 * (cov[(0, 0)] - cov[(1, 1)]);
            let o = 0.5 * (cov[(0, 1)] + cov[(1, 0)]);
            let r = d.hypot(o);
            (h - r, h + r)
        }
        3 => {
            let m = Matrix3::from_fn(|i, j| 0.5 * (cov[(i, j)] + cov[(j, i)]));
            let eig = m.symmetric_eigenvalues();
            (eig.min(), eig.max())
        }
        _ => jacobi_extreme_eigenvalues(&((cov + cov.transpose()) * 0.5)),
    };
    let tol = f64::EPSILON.sqrt() * D as f64 * min.abs().max(max.abs());
    if min < -tol {
        return Err(Error::Track(track_core::Error::NotPositiveSemiDefinite {
            matrix: "position covariance",
            min_eigenvalue: min,
        }));
    }
    Ok(max.max(0.0).sqrt())
}

/// The smallest and largest eigenvalues of a symmetric matrix by cyclic Jacobi rotations
/// on a stack copy (quadratically convergent; at most 64 sweeps).
fn jacobi_extreme_eigenvalues<const D: usize>(sym: &SMatrix<f64, D, D>) -> (f64, f64) {
    let mut a = *sym;
    for _ in 0..64 {
        let off: f64 = (0..D)
            .flat_map(|p| (p + 1..D).map(move |q| (p, q)))
            .map(|(p, q)| a[(p, q)] * a[(p, q)])
            .sum();
        let diag: f64 = (0..D).map(|i| a[(i, i)] * a[(i, i)]).sum();
        if off <= f64::EPSILON * f64::EPSILON * diag || off == 0.0 {
            break;
        }
        for p in 0..D {
            for q in p + 1..D {
                let apq = a[(p, q)];
                if apq == 0.0 {
                    continue;
                }
                // The rotation that zeroes a_pq (Golub & Van Loan, Algorithm 8.5.1).
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + theta.hypot(1.0));
                let c = 1.0 / t.hypot(1.0);
                let s = t * c;
                for k in 0..D {
                    let (akp, akq) = (a[(k, p)], a[(k, q)]);
                    a[(k, p)] = c * akp - s * akq;
                    a[(k, q)] = s * akp + c * akq;
                }
                for k in 0..D {
                    let (apk, aqk) = (a[(p, k)], a[(q, k)]);
                    a[(p, k)] = c * apk - s * aqk;
                    a[(q, k)] = s * apk + c * aqk;
                }
            }
        }
    }
    let diag = a.diagonal();
    (diag.min(), diag.max())
}

impl<const S: usize, const D: usize> DroneModel<S, D> {
    /// Checks that every command of a sequence is admissible for this drone.
    ///
    /// # Errors
    ///
    /// [`Error::InadmissibleCommand`] (with the index) for a command of a looser limit
    /// whose norm exceeds this drone's bound.
    pub fn check_commands(&self, commands: &[Command<D>]) -> Result<()> {
        for (k, c) in commands.iter().enumerate() {
            self.check_command(c, k)?;
        }
        Ok(())
    }

    /// The noise-free states `x_1 .. x_n` from `x_0 = start` under `u_0 .. u_{n-1}`, into
    /// `out` (length `n`), allocating nothing: `4 D n` flops.
    ///
    /// # Math
    ///
    /// ```text
    /// m_k = E m_{k-1} + F u_{k-1}          (paper eq. 8, mean)
    /// ```
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when `out.len() != commands.len()`;
    /// [`Error::NonFinite`] for a non-finite start; [`Error::InadmissibleCommand`].
    pub fn mean_path_into(
        &self,
        start: &SVector<f64, S>,
        commands: &[Command<D>],
        out: &mut [SVector<f64, S>],
    ) -> Result<()> {
        check_len("state path buffer", commands.len(), out.len())?;
        check_finite_vector(start, "start state")?;
        let mut x = *start;
        for (k, (c, slot)) in commands.iter().zip(out.iter_mut()).enumerate() {
            self.check_command(c, k)?;
            x = self.step_unchecked(&x, c);
            *slot = x;
        }
        Ok(())
    }

    /// The noise-free positions `p_1 .. p_n` (metres) from `start` under the commands, into
    /// `out`, allocating nothing (the planner's hot loop).
    ///
    /// # Errors
    ///
    /// As [`DroneModel::mean_path_into`].
    pub fn position_path_into(
        &self,
        start: &SVector<f64, S>,
        commands: &[Command<D>],
        out: &mut [SVector<f64, D>],
    ) -> Result<()> {
        check_len("position path buffer", commands.len(), out.len())?;
        check_finite_vector(start, "start state")?;
        let mut x = *start;
        for (k, (c, slot)) in commands.iter().zip(out.iter_mut()).enumerate() {
            self.check_command(c, k)?;
            x = self.step_unchecked(&x, c);
            *slot = Self::position(&x);
        }
        Ok(())
    }

    /// The state covariances `P_1 .. P_n` from `P_0 = start_cov`, into `out`. They do not
    /// depend on the commands (the input is known), so the planner computes them once per
    /// drone and horizon.
    ///
    /// # Math
    ///
    /// ```text
    /// P_k = E P_{k-1} E^T + Q
    /// ```
    ///
    /// # Errors
    ///
    /// [`Error::Track`] for a `start_cov` that is not a covariance.
    pub fn state_covariances_into(
        &self,
        start_cov: &SMatrix<f64, S, S>,
        out: &mut [SMatrix<f64, S, S>],
    ) -> Result<()> {
        check_start_cov(start_cov)?;
        let e = &self.transition();
        let mut p = *start_cov;
        for slot in out.iter_mut() {
            p = *e * p * e.transpose() + self.process_cov();
            p = (p + p.transpose()) * 0.5; // symmetric by the algebra
            *slot = p;
        }
        Ok(())
    }

    /// The position covariances (m²) at steps `1 ..= out.len()` from `P_0 = start_cov`:
    /// the position block of [`DroneModel::state_covariances_into`].
    ///
    /// # Errors
    ///
    /// As [`DroneModel::state_covariances_into`].
    pub fn position_covariances_into(
        &self,
        start_cov: &SMatrix<f64, S, S>,
        out: &mut [SMatrix<f64, D, D>],
    ) -> Result<()> {
        check_start_cov(start_cov)?;
        let e = &self.transition();
        let mut p = *start_cov;
        for slot in out.iter_mut() {
            p = *e * p * e.transpose() + self.process_cov();
            p = (p + p.transpose()) * 0.5;
            *slot = SMatrix::<f64, D, D>::from_fn(|i, j| p[(i, j)]);
        }
        Ok(())
    }

    /// The belief of the state at every step of a command sequence from the belief
    /// `start` of `x_0`: mean path and covariances (the one-sigma circles).
    ///
    /// # Math
    ///
    /// ```text
    /// m_k = E m_{k-1} + F u_{k-1},    P_k = E P_{k-1} E^T + Q       (paper eq. 8)
    /// ```
    ///
    /// # Errors
    ///
    /// As [`DroneModel::mean_path_into`] and [`Gaussian::validate`].
    pub fn rollout(
        &self,
        start: &Gaussian<f64, S>,
        commands: &[Command<D>],
    ) -> Result<Rollout<S, D>> {
        start.validate()?;
        let mut means = vec![SVector::<f64, S>::zeros(); commands.len()];
        self.mean_path_into(&start.mean, commands, &mut means)?;
        let mut covs = vec![SMatrix::<f64, S, S>::zeros(); commands.len()];
        self.state_covariances_into(&start.cov, &mut covs)?;
        Ok(Rollout {
            start: *start,
            states: means
                .into_iter()
                .zip(covs)
                .map(|(mean, cov)| Gaussian { mean, cov })
                .collect(),
        })
    }
}

/// Draws stochastic rollouts `x_k = E x_{k-1} + F u_{k-1} + w_{k-1}` from a start belief,
/// allocating nothing per path.
///
/// The square roots of the start covariance and of `Q` are computed once at construction.
/// Reproducible: the draws are, in order, the `S` standard normals of `x_0`, then `S` per
/// step for `w`; the same generator state gives the same path.
#[derive(Debug, Clone)]
pub struct RolloutSampler<'a, const S: usize, const D: usize> {
    model: &'a DroneModel<S, D>,
    start_mean: SVector<f64, S>,
    start_sqrt: SMatrix<f64, S, S>,
}

impl<'a, const S: usize, const D: usize> RolloutSampler<'a, S, D> {
    /// A sampler from the belief `start` of `x_0` (a zero covariance for a known start).
    ///
    /// # Errors
    ///
    /// As [`Gaussian::validate`].
    pub fn new(model: &'a DroneModel<S, D>, start: &Gaussian<f64, S>) -> Result<Self> {
        start.validate()?;
        Ok(Self {
            model,
            start_mean: start.mean,
            start_sqrt: psd_sqrt(&start.cov),
        })
    }

    /// Draws one path `x_1 .. x_n` under the commands into `out` (length `n`).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when `out.len() != commands.len()`;
    /// [`Error::InadmissibleCommand`].
    pub fn sample_into<R: Rng + ?Sized>(
        &self,
        commands: &[Command<D>],
        rng: &mut R,
        out: &mut [SVector<f64, S>],
    ) -> Result<()> {
        check_len("state path buffer", commands.len(), out.len())?;
        self.model.check_commands(commands)?;
        let mut x = self.start_mean + self.start_sqrt * standard_normal::<S, R>(rng);
        let l = self.model.process_cov_sqrt();
        for (c, slot) in commands.iter().zip(out.iter_mut()) {
            x = self.model.step_unchecked(&x, c) + l * standard_normal::<S, R>(rng);
            *slot = x;
        }
        Ok(())
    }

    /// Draws `count` paths (for figures and tests; the planner uses
    /// [`RolloutSampler::sample_into`] with its own buffers).
    ///
    /// # Errors
    ///
    /// As [`RolloutSampler::sample_into`].
    pub fn sample_paths<R: Rng + ?Sized>(
        &self,
        commands: &[Command<D>],
        count: usize,
        rng: &mut R,
    ) -> Result<Vec<Vec<SVector<f64, S>>>> {
        let mut paths = Vec::with_capacity(count);
        for _ in 0..count {
            let mut path = vec![SVector::<f64, S>::zeros(); commands.len()];
            self.sample_into(commands, rng, &mut path)?;
            paths.push(path);
        }
        Ok(paths)
    }
}

/// Checks a start covariance without allocating in the common cases: a zero matrix (a
/// known start) passes at once, a positive definite one is settled by `track-core`'s
/// stack Cholesky factor; only a singular positive semi-definite one needs its
/// eigenvalues.
fn check_start_cov<const S: usize>(m: &SMatrix<f64, S, S>) -> Result<()> {
    if m.iter().all(|x| *x == 0.0) {
        return Ok(());
    }
    Ok(check_covariance(m, "start covariance")?)
}

/// `N` standard normal draws in index order (`track-core`'s, so every crate draws alike).
#[inline]
pub(crate) fn standard_normal<const N: usize, R: Rng + ?Sized>(rng: &mut R) -> SVector<f64, N> {
    track_core::standard_normal::<f64, N, R>(rng)
}

pub(crate) fn check_len(what: &'static str, expected: usize, found: usize) -> Result<()> {
    if expected == found {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what,
            expected,
            found,
        })
    }
}

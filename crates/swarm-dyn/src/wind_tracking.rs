//! Estimating the wind from the drones' own position fixes: one exact Kalman filter over
//! the states of all drones and the shared wind (mean and gust), at the command centre.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use rand::Rng;
use track_core::{Fix, Gaussian, psd_sqrt};

use crate::model::{Command, DroneModel, check_finite_vector};
use crate::rollout::standard_normal;
use crate::wind::{WindDrift, WindyDrone};
use crate::{Error, Result};

/// The joint Gaussian belief of the drones' states and the shared wind.
///
/// Layout of `mean` and `cov`: the states `x_1 .. x_N` (`S` each: position, airspeed),
/// then the mean wind `w̄` (`D`), then the gust `γ` (`D`, only with a gust).
#[derive(Debug, Clone, PartialEq)]
pub struct WindBelief {
    /// The mean.
    pub mean: DVector<f64>,
    /// The covariance.
    pub cov: DMatrix<f64>,
}

/// The exact Kalman filter of `N` drones' states and the wind they share, from their own
/// (possibly lost) position fixes and their known commands.
///
/// With one drone it is that drone's own tracker carrying the wind in its state; with all
/// drones it is the command centre's, where every drone's fixes inform the one wind
/// estimate.
///
/// # Math
///
/// The state `z = (x_1, .., x_N, w̄, γ)`; `w̄` is constant and unknown (its prior is the
/// forecast of the mean wind), `γ` the shared Ornstein-Uhlenbeck gust (see
/// [`crate::WindAxis`]), per axis:
///
/// ```text
/// x_i,k = E_i x_i,k-1 + F_i u_i,k-1 + [D w̄ + τ (1 - φ) γ_{k-1}; 0] + a_i,k + [e_k; 0]
/// w̄_k = w̄_{k-1},    γ_k = φ γ_{k-1} + η_k
/// y_i,k = p_i,k + v_i,k,   v_i,k ~ N(0, σ_i² I)
/// ```
///
/// `a_i` (acceleration noise, covariance `Q_i`) is independent across drones; the gust's
/// noise `(e_k, η_k)` is one draw for all drones (`Q_pp`, `Q_pγ`, `Q_γγ` of the gust), so
/// the joint `Q` couples every pair of drones' positions. The filter is the textbook
/// Kalman filter on this linear-Gaussian model (exact), the update processing the
/// observed scalar components one by one (exact for the diagonal fix covariance), each in
/// Joseph form:
///
/// ```text
/// s = P_jj + σ²,   K = P e_j / s,   P ← (I - K e_j^T) P (I - K e_j^T)^T + σ² K K^T
/// ```
///
/// # References
///
/// R. E. Kalman, 1960; Y. Bar-Shalom, X. R. Li, T. Kirubarajan, *Estimation with
/// Applications to Tracking and Navigation*, 2001, §5.2 and §7.2 (sequential
/// processing of independent measurements).
#[derive(Debug, Clone, PartialEq)]
pub struct SharedWindTracker<'a, const S: usize, const D: usize> {
    drones: &'a [WindyDrone<S, D>],
    transition: DMatrix<f64>,
    process_cov: DMatrix<f64>,
    gusty: bool,
}

/// A simulated flight of several drones in one wind (uniform over the area).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct SwarmFlight<const S: usize, const D: usize> {
    /// The initial states `x_i,0`.
    pub initial: Vec<SVector<f64, S>>,
    /// The initial gust `γ_0`.
    pub initial_gust: SVector<f64, D>,
    /// `states[k - 1][i]`: drone `i`'s state `x_i,k`, `k = 1..n`.
    pub states: Vec<Vec<SVector<f64, S>>>,
    /// The gusts `γ_1 .. γ_n`.
    pub gusts: Vec<SVector<f64, D>>,
    /// `fixes[k - 1][i]`: drone `i`'s fix at step `k`, all components observed.
    pub fixes: Vec<Vec<Fix<f64, D>>>,
}

impl<'a, const S: usize, const D: usize> SharedWindTracker<'a, S, D> {
    /// The filter over the drones `drones` (each with its own parameters, all in one
    /// wind: the same interval, gust std and gust time; the mean wind of the models is
    /// not used, it is estimated).
    ///
    /// # Errors
    ///
    /// [`Error::EmptySequence`] for no drones; [`Error::InvalidParameter`] when the drones'
    /// intervals or gust parameters differ (named `interval D`, `gust_std`, `gust_time`).
    pub fn new(drones: &'a [WindyDrone<S, D>]) -> Result<Self> {
        let first = drones.first().ok_or(Error::EmptySequence {
            what: "drones of the wind tracker",
        })?;
        for d in drones {
            for (name, a, b) in [
                ("interval D", d.drone().interval(), first.drone().interval()),
                ("gust_std", d.wind().gust_std, first.wind().gust_std),
                ("gust_time", d.wind().gust_time, first.wind().gust_time),
            ] {
                if a != b {
                    return Err(Error::InvalidParameter {
                        name,
                        value: a,
                        reason: "must be the same for all drones sharing one wind",
                    });
                }
            }
        }
        let gusty = first.wind().has_gust();
        let n_d = drones.len();
        let w0 = n_d * S;
        let g0 = w0 + D;
        let n = g0 + if gusty { D } else { 0 };
        let mut t = DMatrix::<f64>::zeros(n, n);
        let mut q = DMatrix::<f64>::zeros(n, n);
        let gc = first.axis().gust_cov;
        for (i, d) in drones.iter().enumerate() {
            let o = i * S;
            let (e, qi) = (d.drone().transition(), d.drone().process_cov());
            for r in 0..S {
                for c in 0..S {
                    t[(o + r, o + c)] = e[(r, c)];
                    q[(o + r, o + c)] = qi[(r, c)];
                }
            }
            for a in 0..D {
                t[(o + a, w0 + a)] = d.wind_gain();
                if gusty {
                    t[(o + a, g0 + a)] = d.gust_gain();
                    q[(o + a, g0 + a)] = gc[(0, 2)];
                    q[(g0 + a, o + a)] = gc[(0, 2)];
                    for j in 0..n_d {
                        q[(o + a, j * S + a)] += gc[(0, 0)];
                    }
                }
            }
        }
        for a in 0..D {
            t[(w0 + a, w0 + a)] = 1.0;
            if gusty {
                t[(g0 + a, g0 + a)] = first.gust_decay();
                q[(g0 + a, g0 + a)] = gc[(2, 2)];
            }
        }
        Ok(Self {
            drones,
            transition: t,
            process_cov: q,
            gusty,
        })
    }

    /// The number of drones `N`.
    pub fn drones(&self) -> usize {
        self.drones.len()
    }

    /// The size of the joint state, `N S + D` (`+ D` with a gust).
    pub fn state_len(&self) -> usize {
        self.transition.nrows()
    }

    /// The joint transition.
    pub fn transition(&self) -> &DMatrix<f64> {
        &self.transition
    }

    /// The joint process covariance.
    pub fn process_cov(&self) -> &DMatrix<f64> {
        &self.process_cov
    }

    /// The joint prior: the drones' beliefs, the mean wind's prior, and the stationary
    /// gust `N(0, σ² I)`, all independent.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] unless there is one drone belief per drone;
    /// [`Error::Track`] for a belief that is not a Gaussian.
    pub fn prior(
        &self,
        drones: &[Gaussian<f64, S>],
        mean_wind: &Gaussian<f64, D>,
    ) -> Result<WindBelief> {
        if drones.len() != self.drones() {
            return Err(Error::DimensionMismatch {
                what: "drone beliefs of the wind prior",
                expected: self.drones(),
                found: drones.len(),
            });
        }
        mean_wind.validate()?;
        let n = self.state_len();
        let mut mean = DVector::<f64>::zeros(n);
        let mut cov = DMatrix::<f64>::zeros(n, n);
        for (i, b) in drones.iter().enumerate() {
            b.validate()?;
            let o = i * S;
            mean.rows_mut(o, S).copy_from(&b.mean);
            cov.view_mut((o, o), (S, S)).copy_from(&b.cov);
        }
        let w0 = self.drones() * S;
        mean.rows_mut(w0, D).copy_from(&mean_wind.mean);
        cov.view_mut((w0, w0), (D, D)).copy_from(&mean_wind.cov);
        if self.gusty {
            let s2 = self.drones[0].wind().gust_std.powi(2);
            for a in 0..D {
                cov[(w0 + D + a, w0 + D + a)] = s2;
            }
        }
        Ok(WindBelief { mean, cov })
    }

    /// The prediction under the drones' commands (one per drone).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for a wrong number of commands or a belief of the
    /// wrong size; [`Error::InadmissibleCommand`] (index = drone) for a command above a
    /// drone's airspeed limit.
    pub fn predict(&self, belief: &WindBelief, commands: &[Command<D>]) -> Result<WindBelief> {
        self.check_belief(belief)?;
        if commands.len() != self.drones() {
            return Err(Error::DimensionMismatch {
                what: "commands (one per drone)",
                expected: self.drones(),
                found: commands.len(),
            });
        }
        let mut mean = &self.transition * &belief.mean;
        for (i, (d, c)) in self.drones.iter().zip(commands).enumerate() {
            d.drone()
                .check_commands(std::slice::from_ref(c))
                .map_err(|e| reindex(e, i))?;
            let fu = d.drone().input_matrix() * c.value();
            for r in 0..S {
                mean[i * S + r] += fu[r];
            }
        }
        let mut cov =
            &self.transition * &belief.cov * self.transition.transpose() + &self.process_cov;
        symmetrise(&mut cov); // T P T^T + Q is symmetric by the algebra
        Ok(WindBelief { mean, cov })
    }

    /// The update with the drones' fixes (one per drone, any component may be lost).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for a wrong number of fixes or a belief of the wrong
    /// size; [`Error::NonFinite`] (index = drone) for a non-finite observed component;
    /// [`Error::Track`] (`NotPositiveDefinite`) for a non-positive innovation variance.
    pub fn update(&self, prior: &WindBelief, fixes: &[Fix<f64, D>]) -> Result<WindBelief> {
        self.check_belief(prior)?;
        if fixes.len() != self.drones() {
            return Err(Error::DimensionMismatch {
                what: "fixes (one per drone)",
                expected: self.drones(),
                found: fixes.len(),
            });
        }
        let mut mean = prior.mean.clone();
        let mut cov = prior.cov.clone();
        let n = self.state_len();
        for (i, (d, fix)) in self.drones.iter().zip(fixes).enumerate() {
            let r = d.drone().params().fix_std.powi(2);
            for a in 0..D {
                let Some(y) = fix.get(a) else { continue };
                if !y.is_finite() {
                    return Err(Error::NonFinite {
                        what: "drone fix",
                        index: i,
                    });
                }
                let j = i * S + a;
                let s = cov[(j, j)] + r;
                if !(s.is_finite() && s > 0.0) {
                    return Err(Error::Track(track_core::Error::NotPositiveDefinite {
                        matrix: "wind tracker innovation variance",
                        step: None,
                    }));
                }
                let pj = cov.column(j).into_owned();
                let k = &pj / s;
                mean += &k * (y - mean[j]);
                // Joseph form: (I - K e_j^T) P (I - K e_j^T)^T + r K K^T
                //            = P - K P_j^T - P_j K^T + (P_jj + r) K K^T.
                for c in 0..n {
                    for rr in 0..n {
                        cov[(rr, c)] += -k[rr] * pj[c] - pj[rr] * k[c] + s * k[rr] * k[c];
                    }
                }
                symmetrise(&mut cov);
            }
        }
        Ok(WindBelief { mean, cov })
    }

    /// Predict under the commands, then update with the fixes.
    ///
    /// # Errors
    ///
    /// As [`SharedWindTracker::predict`] and [`SharedWindTracker::update`].
    pub fn step(
        &self,
        belief: &WindBelief,
        commands: &[Command<D>],
        fixes: &[Fix<f64, D>],
    ) -> Result<WindBelief> {
        let prior = self.predict(belief, commands)?;
        self.update(&prior, fixes)
    }

    /// The belief of the mean wind `w̄` (m/s).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for a belief of the wrong size.
    pub fn mean_wind(&self, belief: &WindBelief) -> Result<Gaussian<f64, D>> {
        self.check_belief(belief)?;
        Ok(block(belief, self.drones() * S))
    }

    /// The belief of the gust `γ` (m/s), `None` without a gust.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for a belief of the wrong size.
    pub fn gust(&self, belief: &WindBelief) -> Result<Option<Gaussian<f64, D>>> {
        self.check_belief(belief)?;
        Ok(self.gusty.then(|| block(belief, self.drones() * S + D)))
    }

    /// The wind as the planner sees it ([`WindDrift`]): the joint belief of the mean wind
    /// and the gust now, with the gust dynamics of drone 0's model.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for a belief of the wrong size; as [`WindDrift::new`].
    pub fn drift(&self, belief: &WindBelief) -> Result<WindDrift<D>> {
        self.check_belief(belief)?;
        let w0 = self.drones() * S;
        let k = self.state_len() - w0;
        let mut mean = DVector::<f64>::zeros(2 * D);
        let mut cov = DMatrix::<f64>::zeros(2 * D, 2 * D);
        mean.rows_mut(0, k).copy_from(&belief.mean.rows(w0, k));
        cov.view_mut((0, 0), (k, k))
            .copy_from(&belief.cov.view((w0, w0), (k, k)));
        WindDrift::new(&self.drones[0], &mean, &cov)
    }

    /// The belief of drone `i`'s state (position, airspeed).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for a belief of the wrong size or `i >= N`.
    pub fn drone_state(&self, belief: &WindBelief, i: usize) -> Result<Gaussian<f64, S>> {
        self.check_belief(belief)?;
        if i >= self.drones() {
            return Err(Error::DimensionMismatch {
                what: "drone index (must be below the number of drones)",
                expected: self.drones(),
                found: i,
            });
        }
        Ok(block(belief, i * S))
    }

    /// Simulates the drones in one wind: `x_i,0 ~ starts[i]`, `γ_0` stationary, the mean
    /// wind `mean` (m/s, the truth), the commands `commands[i]` of drone `i` (all of one
    /// length `n`), the joint noise of the model above.
    ///
    /// Reproducible: the draws are, in order, `x_i,0` (`S` each), `γ_0` (`D`, with a
    /// gust), then per step the acceleration noise of each drone (`S` each), the shared
    /// gust noise over `(p, γ)` (`2` per axis, with a gust) and the fixes (`D` each).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for a wrong number of starts or command sequences, or
    /// sequences of unequal length; [`Error::NonFinite`] for a non-finite mean wind;
    /// [`Error::Track`] for a bad start belief; [`Error::InadmissibleCommand`].
    pub fn simulate<R: Rng + ?Sized>(
        &self,
        starts: &[Gaussian<f64, S>],
        mean: &SVector<f64, D>,
        commands: &[Vec<Command<D>>],
        rng: &mut R,
    ) -> Result<SwarmFlight<S, D>> {
        let n_d = self.drones();
        for (what, found) in [
            ("drone starts", starts.len()),
            ("command sequences (one per drone)", commands.len()),
        ] {
            if found != n_d {
                return Err(Error::DimensionMismatch {
                    what,
                    expected: n_d,
                    found,
                });
            }
        }
        check_finite_vector(mean, "wind velocity")?;
        let steps = commands[0].len();
        for (i, c) in commands.iter().enumerate() {
            if c.len() != steps {
                return Err(Error::DimensionMismatch {
                    what: "command sequence length (all drones alike)",
                    expected: steps,
                    found: c.len(),
                });
            }
            self.drones[i].drone().check_commands(c)?;
        }
        let mut x = Vec::with_capacity(n_d);
        for s in starts {
            s.validate()?;
            x.push(s.mean + psd_sqrt(&s.cov) * standard_normal::<S, R>(rng));
        }
        let first = &self.drones[0];
        let sigma = first.wind().gust_std;
        let mut g = if self.gusty {
            standard_normal::<D, R>(rng) * sigma
        } else {
            SVector::zeros()
        };
        let initial = x.clone();
        let initial_gust = g;
        let means = vec![*mean; n_d];
        let mut states = Vec::with_capacity(steps);
        let mut gusts = Vec::with_capacity(steps);
        let mut fixes = Vec::with_capacity(steps);
        let mut step_commands = Vec::with_capacity(n_d);
        for k in 0..steps {
            step_commands.clear();
            step_commands.extend(commands.iter().map(|c| c[k]));
            let row = self.fly(&mut x, &mut g, &means, &step_commands, rng)?;
            states.push(x.clone());
            gusts.push(g);
            fixes.push(row);
        }
        Ok(SwarmFlight {
            initial,
            initial_gust,
            states,
            gusts,
            fixes,
        })
    }

    /// One interval of the true flight in wind, in place: the drones' states `states`
    /// (one per drone) and the shared gust `gust` move on under the commands `commands`
    /// (one per drone) and the mean wind `means[i]` at drone `i` (uniform: all equal; a
    /// [`crate::WindGrid`]'s value at the drone's position at the start of the interval),
    /// with the joint noise of the model above; returns the drones' fixes at the end.
    ///
    /// The closed loop's truth: one call per interval, the commands chosen from the fixes
    /// so far. Draws, in order: the acceleration noise of each drone (`S` each), the
    /// shared gust noise over `(p, γ)` (`2` per axis, with a gust) and the fixes (`D`
    /// each): a fixed count per interval, independent of the commands.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] for another number of states, means or commands than
    /// drones; [`Error::NonFinite`] for a non-finite mean wind or gust;
    /// [`Error::InadmissibleCommand`] (index = drone).
    pub fn fly<R: Rng + ?Sized>(
        &self,
        states: &mut [SVector<f64, S>],
        gust: &mut SVector<f64, D>,
        means: &[SVector<f64, D>],
        commands: &[Command<D>],
        rng: &mut R,
    ) -> Result<Vec<Fix<f64, D>>> {
        let n_d = self.drones();
        for (what, found) in [
            ("drone states (one per drone)", states.len()),
            ("mean winds (one per drone)", means.len()),
            ("commands (one per drone)", commands.len()),
        ] {
            if found != n_d {
                return Err(Error::DimensionMismatch {
                    what,
                    expected: n_d,
                    found,
                });
            }
        }
        check_finite_vector(gust, "gust")?;
        for m in means {
            check_finite_vector(m, "wind velocity")?;
        }
        let first = &self.drones[0];
        let g = *gust;
        for (i, d) in self.drones.iter().enumerate() {
            let mut next = d
                .drone()
                .step_mean(&states[i], &commands[i])
                .map_err(|e| reindex(e, i))?
                + d.drone().process_cov_sqrt() * standard_normal::<S, R>(rng);
            for a in 0..D {
                next[a] += d.wind_gain() * means[i][a] + d.gust_gain() * g[a];
            }
            states[i] = next;
        }
        *gust *= first.gust_decay();
        if self.gusty {
            let gc = first.axis().gust_cov;
            let gust_sqrt = psd_sqrt(&SMatrix::<f64, 2, 2>::new(
                gc[(0, 0)],
                gc[(0, 2)],
                gc[(2, 0)],
                gc[(2, 2)],
            ));
            for a in 0..D {
                let e = gust_sqrt * standard_normal::<2, R>(rng);
                for xi in states.iter_mut() {
                    xi[a] += e[0];
                }
                gust[a] += e[1];
            }
        }
        let mut row = Vec::with_capacity(n_d);
        for (i, d) in self.drones.iter().enumerate() {
            let y = DroneModel::<S, D>::position(&states[i])
                + standard_normal::<D, R>(rng) * d.drone().params().fix_std;
            row.push(Fix::full(y));
        }
        Ok(row)
    }

    fn check_belief(&self, belief: &WindBelief) -> Result<()> {
        let n = self.state_len();
        for found in [belief.mean.len(), belief.cov.nrows(), belief.cov.ncols()] {
            if found != n {
                return Err(Error::DimensionMismatch {
                    what: "wind belief (drones' states, mean wind, gust)",
                    expected: n,
                    found,
                });
            }
        }
        Ok(())
    }
}

fn block<const K: usize>(belief: &WindBelief, o: usize) -> Gaussian<f64, K> {
    Gaussian {
        mean: SVector::<f64, K>::from_fn(|r, _| belief.mean[o + r]),
        cov: SMatrix::<f64, K, K>::from_fn(|r, c| belief.cov[(o + r, o + c)]),
    }
}

fn symmetrise(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    for r in 0..n {
        for c in r + 1..n {
            let v = 0.5 * (m[(r, c)] + m[(c, r)]);
            m[(r, c)] = v;
            m[(c, r)] = v;
        }
    }
}

fn reindex(e: Error, drone: usize) -> Error {
    match e {
        Error::InadmissibleCommand { norm, bound, .. } => Error::InadmissibleCommand {
            norm,
            bound,
            index: Some(drone),
        },
        other => other,
    }
}

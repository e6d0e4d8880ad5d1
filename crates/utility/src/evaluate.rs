//! The expected utility of a strategy over a scenario set, with its Monte Carlo standard
//! error, and the paired difference of two strategies.

use crate::error::{Error, Result};
use crate::scenarios::Scenarios;
use crate::traits::{Discount, Scratch, Strategy, Utility};

/// A Monte Carlo estimate: the mean of `N` per-scenario values and its standard error.
///
/// # Math
///
/// ```text
/// mean      = (1/N) Σ_s J_s
/// std_dev   = sqrt( Σ_s (J_s - mean)² / (N - 1) )
/// std_error = std_dev / sqrt(N)
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The sample mean.
    pub mean: f64,
    /// The Monte Carlo standard error of the mean.
    pub std_error: f64,
    /// The sample standard deviation of the per-scenario values.
    pub std_dev: f64,
    /// The number of scenarios `N`.
    pub count: usize,
}

impl Estimate {
    /// The estimate from per-scenario values (two passes, so the variance does not
    /// suffer from cancellation).
    ///
    /// # Errors
    ///
    /// [`Error::Empty`] for fewer than two values.
    pub fn from_values(values: &[f64]) -> Result<Self> {
        let n = values.len();
        if n < 2 {
            return Err(Error::Empty {
                what: "values (at least 2 are needed for a standard error)",
            });
        }
        let nf = n as f64;
        let mean = values.iter().sum::<f64>() / nf;
        let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
        let std_dev = (ss / (nf - 1.0)).sqrt();
        Ok(Self {
            mean,
            std_error: std_dev / nf.sqrt(),
            std_dev,
            count: n,
        })
    }
}

/// The paired comparison of strategies `a` and `b` on the same scenarios.
///
/// # Math
///
/// ```text
/// Δ_s = J_s(a) - J_s(b)
/// difference        = Estimate of Δ_s            (paired, common random numbers)
/// unpaired_std_error = sqrt(sd_a² / N + sd_b² / N)   (what independent draws would give)
/// Var(Δ) = Var(a) + Var(b) - 2 Cov(a, b): positive correlation shrinks the paired error.
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedEstimate {
    /// The estimate of `E[J(a)] - E[J(b)]` from the per-scenario differences.
    pub difference: Estimate,
    /// The estimate of `E[J(a)]`.
    pub a: Estimate,
    /// The estimate of `E[J(b)]`.
    pub b: Estimate,
    /// The standard error the difference would have with independent scenario sets.
    pub unpaired_std_error: f64,
    /// The sample correlation of `J(a)` and `J(b)` across scenarios (NaN when either is
    /// constant).
    pub correlation: f64,
}

/// Evaluates strategies on a borrowed scenario set, reusing its buffers: after the first
/// call (or from the start, as they are sized in [`Evaluator::new`]) an evaluation
/// allocates nothing. Single-threaded and deterministic; a parallel planner gives each
/// thread its own evaluator over the same scenarios.
///
/// ```
/// use nalgebra::Vector2;
/// use utility::{ClosestDrone, Discount, Evaluator, Kernel, Scenarios, Strategy};
///
/// // Target at (0, 0) or (10, 0) for two steps; one drone at (5, 0) then (0, 0).
/// let paths = [0.0, 10.0].map(|x| vec![Vector2::new(x, 0.0); 2]);
/// let scenarios = Scenarios::from_paths(2, &paths)?;
/// let drones = [Vector2::new(5.0, 0.0), Vector2::new(0.0, 0.0)];
/// let strategy = Strategy::new(&drones, 2)?;
/// let u = ClosestDrone::new(Kernel::cauchy(5.0)?);
/// let mut eval = Evaluator::new(&scenarios);
/// let e = eval.expected(&u, &strategy, Discount::NONE)?;
/// // Scenario 0: 0.5 + 1; scenario 1: 0.5 + 0.2.
/// assert!((e.mean - 1.1).abs() < 1e-12);
/// # Ok::<(), utility::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Evaluator<'s, const D: usize> {
    scenarios: &'s Scenarios<D>,
    scratch: Scratch<D>,
    first: Vec<f64>,
    second: Vec<f64>,
}

impl<'s, const D: usize> Evaluator<'s, D> {
    /// An evaluator over `scenarios`, its buffers sized for them.
    pub fn new(scenarios: &'s Scenarios<D>) -> Self {
        let n = scenarios.len();
        Self {
            scenarios,
            scratch: Scratch::with_capacity(n, scenarios.noisy_drones().unwrap_or(0)),
            first: vec![0.0; n],
            second: vec![0.0; n],
        }
    }

    /// The scenario set.
    pub fn scenarios(&self) -> &'s Scenarios<D> {
        self.scenarios
    }

    /// The mission utility of `strategy` in every scenario: `out[s] = Σ_h γ^h U(x_{s,h},
    /// drones_{s,h})`.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when the strategy's horizon is not the scenarios', when
    /// the scenarios carry execution noise for another number of drones, or when
    /// `out.len()` is not the number of scenarios.
    pub fn values_into<U: Utility<D> + ?Sized>(
        &mut self,
        utility: &U,
        strategy: &Strategy<'_, D>,
        discount: Discount,
        out: &mut [f64],
    ) -> Result<()> {
        evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            strategy,
            discount,
            out,
        )
    }

    /// The expected mission utility of `strategy` over the scenarios, with its Monte
    /// Carlo standard error.
    ///
    /// # Math
    ///
    /// ```text
    /// E[J] ≈ (1/N) Σ_s Σ_{h=0}^{H-1} γ^h U(x_{s,h}, x^D_h + ε_{s,h})
    /// ```
    ///
    /// # Errors
    ///
    /// As [`Evaluator::values_into`].
    pub fn expected<U: Utility<D> + ?Sized>(
        &mut self,
        utility: &U,
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<Estimate> {
        evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            strategy,
            discount,
            &mut self.first,
        )?;
        Estimate::from_values(&self.first)
    }

    /// The expected mission utility only (no standard error), for a search that compares
    /// many candidates.
    ///
    /// # Errors
    ///
    /// As [`Evaluator::values_into`].
    pub fn mean<U: Utility<D> + ?Sized>(
        &mut self,
        utility: &U,
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<f64> {
        evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            strategy,
            discount,
            &mut self.first,
        )?;
        Ok(self.first.iter().sum::<f64>() / self.first.len() as f64)
    }

    /// The per-scenario values of the last [`Evaluator::expected`], [`Evaluator::mean`]
    /// or (strategy `a` of) [`Evaluator::paired_difference`].
    pub fn last_values(&self) -> &[f64] {
        &self.first
    }

    /// The paired difference `E[J(a)] - E[J(b)]` on the same scenarios, with its own
    /// standard error (and the unpaired one for comparison).
    ///
    /// # Errors
    ///
    /// As [`Evaluator::values_into`], for either strategy.
    pub fn paired_difference<U: Utility<D> + ?Sized>(
        &mut self,
        utility: &U,
        a: &Strategy<'_, D>,
        b: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<PairedEstimate> {
        evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            a,
            discount,
            &mut self.first,
        )?;
        evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            b,
            discount,
            &mut self.second,
        )?;
        let ea = Estimate::from_values(&self.first)?;
        let eb = Estimate::from_values(&self.second)?;
        let n = self.first.len() as f64;
        let (mut sd, mut sdd, mut cov) = (0.0, 0.0, 0.0);
        for (&x, &y) in self.first.iter().zip(&self.second) {
            sd += x - y;
            cov += (x - ea.mean) * (y - eb.mean);
        }
        let dmean = sd / n;
        for (&x, &y) in self.first.iter().zip(&self.second) {
            let e = x - y - dmean;
            sdd += e * e;
        }
        let dsd = (sdd / (n - 1.0)).sqrt();
        let correlation = cov / (n - 1.0) / (ea.std_dev * eb.std_dev);
        Ok(PairedEstimate {
            difference: Estimate {
                mean: dmean,
                std_error: dsd / n.sqrt(),
                std_dev: dsd,
                count: self.first.len(),
            },
            a: ea,
            b: eb,
            unpaired_std_error: (ea.std_error * ea.std_error + eb.std_error * eb.std_error).sqrt(),
            correlation,
        })
    }
}

fn evaluate<const D: usize, U: Utility<D> + ?Sized>(
    scenarios: &Scenarios<D>,
    scratch: &mut Scratch<D>,
    utility: &U,
    strategy: &Strategy<'_, D>,
    discount: Discount,
    out: &mut [f64],
) -> Result<()> {
    if strategy.horizon() != scenarios.horizon() {
        return Err(Error::DimensionMismatch {
            what: "strategy horizon (the scenarios')",
            expected: scenarios.horizon(),
            found: strategy.horizon(),
        });
    }
    if let Some(m) = scenarios.noisy_drones()
        && m != strategy.drones()
    {
        return Err(Error::DimensionMismatch {
            what: "strategy drones (the scenarios' noisy drones)",
            expected: m,
            found: strategy.drones(),
        });
    }
    if out.len() != scenarios.len() {
        return Err(Error::DimensionMismatch {
            what: "output buffer (one value per scenario)",
            expected: scenarios.len(),
            found: out.len(),
        });
    }
    out.fill(0.0);
    for h in 0..strategy.horizon() {
        let batch = scenarios.batch(h, strategy.at(h));
        utility.accumulate(&batch, discount.weight(h), out, scratch);
    }
    Ok(())
}

impl<const D: usize> Scenarios<D> {
    /// The expected mission utility of one strategy (a one-off: it builds an
    /// [`Evaluator`], which allocates; reuse one for many strategies).
    ///
    /// # Errors
    ///
    /// As [`Evaluator::values_into`].
    pub fn expected<U: Utility<D> + ?Sized>(
        &self,
        utility: &U,
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<Estimate> {
        Evaluator::new(self).expected(utility, strategy, discount)
    }
}

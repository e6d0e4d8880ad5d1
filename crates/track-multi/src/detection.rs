//! Detections: the surveillance area, the sensor's detection settings and the scans of
//! unlabelled position detections.

use nalgebra::SVector;
use rand::{Rng, RngExt};

use crate::{Error, Result};

/// An axis-aligned surveillance area `[min, max]` (metres), over which clutter is uniform.
///
/// `M = 2` is the paper's plane; the area's "volume" is then its surface in m².
///
/// ```
/// use track_multi::Area;
/// let area = Area::new([0.0, 0.0], [1000.0, 500.0])?;
/// assert_eq!(area.volume(), 5.0e5);
/// assert!(Area::new([0.0, 10.0], [1.0, 10.0]).is_err()); // min >= max on axis 1
/// # Ok::<(), track_multi::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Area<const M: usize> {
    min: SVector<f64, M>,
    max: SVector<f64, M>,
}

impl<const M: usize> Area<M> {
    /// A checked area.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidArea`] when a corner is not finite or `min >= max` on an axis.
    pub fn new(min: [f64; M], max: [f64; M]) -> Result<Self> {
        for axis in 0..M {
            let (lo, hi) = (min[axis], max[axis]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::InvalidArea {
                    axis,
                    min: lo,
                    max: hi,
                });
            }
        }
        Ok(Self {
            min: SVector::from(min),
            max: SVector::from(max),
        })
    }

    /// The lower corner.
    pub fn min(&self) -> &SVector<f64, M> {
        &self.min
    }

    /// The upper corner.
    pub fn max(&self) -> &SVector<f64, M> {
        &self.max
    }

    /// The volume `Π (max_i - min_i)` (m² in the plane).
    pub fn volume(&self) -> f64 {
        (self.max - self.min).product()
    }

    /// Whether `p` lies in the closed area.
    pub fn contains(&self, p: &SVector<f64, M>) -> bool {
        (0..M).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }

    /// One point uniform over the area: `M` uniform draws on `[0, 1)`, in axis order.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> SVector<f64, M> {
        SVector::from_fn(|i, _| {
            let u: f64 = rng.random();
            self.min[i] + u * (self.max[i] - self.min[i])
        })
    }
}

/// How the sensor detects: the detection probability of a target, the clutter density and
/// the gate (`[detections]` in `M.toml`).
///
/// # Math
///
/// ```text
/// each target present at scan k is detected with probability p_detect (independently)
/// false alarms: N_k ~ Poisson(clutter_density · V), positions uniform over the area
/// gate: a detection z is in a track's gate when (z - ẑ)ᵀ S⁻¹ (z - ẑ) ≤ γ,
///       γ = F⁻¹_{χ²(M)}(gate_probability)
/// ```
///
/// # References
///
/// Bar-Shalom, Daum and Huang (2009), "The probabilistic data association filter", IEEE
/// Control Systems Magazine 29(6): the parametric clutter model and the gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectionSettings {
    /// Probability that a present target is detected in a scan, in (0, 1].
    pub p_detect: f64,
    /// False alarms per unit volume (per m² in the plane) per scan, finite and `>= 0`.
    pub clutter_density: f64,
    /// Probability that a target's own detection falls in its gate, in (0, 1).
    pub gate_probability: f64,
}

impl Default for DetectionSettings {
    /// `p_detect = 0.9`, `clutter_density = 1e-5` per m², `gate_probability = 0.99`.
    fn default() -> Self {
        Self {
            p_detect: 0.9,
            clutter_density: 1e-5,
            gate_probability: 0.99,
        }
    }
}

impl DetectionSettings {
    /// Checks every field's domain.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] naming the first field outside its domain (non-finite
    /// values included).
    pub fn validate(&self) -> Result<()> {
        if !(self.p_detect > 0.0 && self.p_detect <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "p_detect",
                value: self.p_detect,
                reason: "must be in (0, 1]",
            });
        }
        if !(self.clutter_density.is_finite() && self.clutter_density >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "clutter_density",
                value: self.clutter_density,
                reason: "must be finite and >= 0 (false alarms per unit area per scan)",
            });
        }
        if !(self.gate_probability > 0.0 && self.gate_probability < 1.0) {
            return Err(Error::InvalidParameter {
                name: "gate_probability",
                value: self.gate_probability,
                reason: "must be in (0, 1) (the chi-square gate of probability 1 is unbounded)",
            });
        }
        Ok(())
    }
}

/// One scan: the unlabelled detections at time step `k` (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct Scan<const M: usize> {
    /// The time step (1-based, as the single-target fixes).
    pub k: usize,
    /// The detections, in the sensor's order (no labels: targets' and false alarms mixed).
    pub detections: Vec<SVector<f64, M>>,
}

/// A checked sequence of scans `k = 1..n`, every step present (possibly empty).
#[derive(Debug, Clone, PartialEq)]
pub struct Scans<const M: usize> {
    scans: Vec<Scan<M>>,
}

impl<const M: usize> Scans<M> {
    /// Scans from rows `(k, detection)` as a `Y.csv` holds them: several rows per `k`, in
    /// order, `None` for a scan with no detection (the row `k,,`).
    ///
    /// Rows must start at `k = 1`, and each row's `k` must equal the previous row's or
    /// follow it by one (a step without detections is listed as an empty row, so that a
    /// dropped line is an error, not a silent empty scan). An empty row in a scan that also
    /// has detections is allowed and adds nothing.
    ///
    /// # Errors
    ///
    /// [`Error::ScanOrder`] at the first row out of order; [`Error::NonFinite`] at the
    /// first non-finite component; both name the row (0-based).
    ///
    /// ```
    /// use track_multi::Scans;
    /// let scans = Scans::<2>::from_rows(&[
    ///     (1, Some([1.0, 2.0])), (1, Some([5.0, 5.0])), (2, None), (3, Some([0.0, 1.0])),
    /// ])?;
    /// assert_eq!(scans.len(), 3);
    /// assert_eq!(scans.as_slice()[0].detections.len(), 2);
    /// assert!(scans.as_slice()[1].detections.is_empty());
    /// assert!(Scans::<2>::from_rows(&[(2, None), (1, None)]).is_err());
    /// # Ok::<(), track_multi::Error>(())
    /// ```
    pub fn from_rows(rows: &[(usize, Option<[f64; M]>)]) -> Result<Self> {
        let mut scans: Vec<Scan<M>> = Vec::new();
        for (row, &(k, det)) in rows.iter().enumerate() {
            let previous = scans.last().map_or(0, |s| s.k);
            if k != previous + 1 && !(k == previous && previous > 0) {
                let expected = if previous == 0 {
                    "k = 1 on the first row".to_string()
                } else {
                    format!("k = {previous} or {}", previous + 1)
                };
                return Err(Error::ScanOrder {
                    row,
                    found: k,
                    expected,
                });
            }
            if k == previous + 1 {
                scans.push(Scan {
                    k,
                    detections: Vec::new(),
                });
            }
            if let Some(z) = det {
                if let Some(component) = z.iter().position(|v| !v.is_finite()) {
                    return Err(Error::NonFinite { row, k, component });
                }
                if let Some(scan) = scans.last_mut() {
                    scan.detections.push(SVector::from(z));
                }
            }
        }
        Ok(Self { scans })
    }

    /// Checked scans: `scans[i].k == i + 1` and every component finite.
    ///
    /// # Errors
    ///
    /// [`Error::ScanOrder`] (row = the scan's position) or [`Error::NonFinite`] (row = the
    /// position of the detection counted over all scans).
    pub fn new(scans: Vec<Scan<M>>) -> Result<Self> {
        let mut row = 0;
        for (i, scan) in scans.iter().enumerate() {
            if scan.k != i + 1 {
                return Err(Error::ScanOrder {
                    row: i,
                    found: scan.k,
                    expected: format!("k = {}", i + 1),
                });
            }
            for z in &scan.detections {
                if let Some(component) = z.iter().position(|v| !v.is_finite()) {
                    return Err(Error::NonFinite {
                        row,
                        k: scan.k,
                        component,
                    });
                }
                row += 1;
            }
        }
        Ok(Self { scans })
    }

    /// The scans, `k = 1..n` in order.
    pub fn as_slice(&self) -> &[Scan<M>] {
        &self.scans
    }

    /// The number of scans `n`.
    pub fn len(&self) -> usize {
        self.scans.len()
    }

    /// Whether there is no scan.
    pub fn is_empty(&self) -> bool {
        self.scans.is_empty()
    }

    /// The scans, by value.
    pub fn into_inner(self) -> Vec<Scan<M>> {
        self.scans
    }
}

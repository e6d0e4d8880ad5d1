//! A radar fix: a measurement vector whose components may each be missing.

use nalgebra::SVector;

use crate::linalg::Real;

/// One measurement `y_k` (paper eq. 6) in which any component may be lost.
///
/// A lost component is marked in `observed`, never encoded as NaN; its slot in `value` is
/// zero and is ignored. A radar that loses one coordinate, or a whole fix, is handled by
/// reducing the measurement equation to the observed rows (as FKF does).
///
/// ```
/// use track_core::Fix;
/// use nalgebra::Vector2;
/// let full = Fix::full(Vector2::new(1.0, 2.0));
/// let lost = Fix::<f64, 2>::missing();
/// let half = Fix::partial([Some(1.0), None]);
/// assert_eq!(full.observed_count(), 2);
/// assert!(lost.is_missing());
/// assert_eq!(half.observed_count(), 1);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fix<T: Real, const M: usize> {
    value: SVector<T, M>,
    observed: [bool; M],
}

impl<T: Real, const M: usize> Fix<T, M> {
    /// A fix with every component observed.
    pub fn full(value: SVector<T, M>) -> Self {
        Self {
            value,
            observed: [true; M],
        }
    }

    /// A fix that was lost entirely.
    pub fn missing() -> Self {
        Self {
            value: SVector::zeros(),
            observed: [false; M],
        }
    }

    /// A fix with some components lost (`None`).
    pub fn partial(values: [Option<T>; M]) -> Self {
        let mut value = SVector::zeros();
        let mut observed = [false; M];
        for (i, v) in values.iter().enumerate() {
            if let Some(v) = v {
                value[i] = *v;
                observed[i] = true;
            }
        }
        Self { value, observed }
    }

    /// A fix from a runtime-sized slice (a parsed CSV line, a message): `None` marks a lost
    /// component.
    ///
    /// # Errors
    ///
    /// [`crate::Error::DimensionMismatch`] when the slice does not have `M` entries;
    /// [`crate::Error::NonFinite`] for a non-finite observed value.
    pub fn from_slice(values: &[Option<T>]) -> crate::Result<Self> {
        if values.len() != M {
            return Err(crate::Error::DimensionMismatch {
                what: "fix",
                expected: M,
                found: values.len(),
            });
        }
        let fix = Self::partial(std::array::from_fn(|i| values[i]));
        match fix.first_non_finite() {
            Some(index) => Err(crate::Error::NonFinite { what: "fix", index }),
            None => Ok(fix),
        }
    }

    /// The measured values; lost components read as zero.
    pub fn value(&self) -> &SVector<T, M> {
        &self.value
    }

    /// Which components were observed.
    pub fn observed(&self) -> &[bool; M] {
        &self.observed
    }

    /// The observed value of component `i`, if any.
    pub fn get(&self, i: usize) -> Option<T> {
        (i < M && self.observed[i]).then(|| self.value[i])
    }

    /// The number of observed components.
    pub fn observed_count(&self) -> usize {
        self.observed.iter().filter(|&&o| o).count()
    }

    /// Whether every component was lost.
    pub fn is_missing(&self) -> bool {
        !self.observed.iter().any(|&o| o)
    }

    /// Whether every component was observed.
    pub fn is_full(&self) -> bool {
        self.observed.iter().all(|&o| o)
    }

    /// The index of the first observed component that is not finite, if any.
    pub(crate) fn first_non_finite(&self) -> Option<usize> {
        (0..M).find(|&i| self.observed[i] && !self.value[i].is_finite())
    }
}

impl<T: Real, const M: usize> From<SVector<T, M>> for Fix<T, M> {
    fn from(value: SVector<T, M>) -> Self {
        Self::full(value)
    }
}

impl<T: Real, const M: usize> From<Option<SVector<T, M>>> for Fix<T, M> {
    fn from(value: Option<SVector<T, M>>) -> Self {
        value.map_or_else(Self::missing, Self::full)
    }
}

impl<T: Real, const M: usize> From<[Option<T>; M]> for Fix<T, M> {
    fn from(values: [Option<T>; M]) -> Self {
        Self::partial(values)
    }
}

//! How a message's validation failure is told: the field's path and what is wrong with it,
//! and the checks every message's `validate()` is made of.

use std::fmt;

use crate::keys::{KeyError, validate_id};

use super::COVARIANCE_TOLERANCE;

/// What is wrong with one field of a message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidReason {
    /// NaN or ±infinity.
    #[error("is {0}, not a finite number")]
    NotFinite(f64),
    /// Below the smallest allowed value.
    #[error("is {value}, below the minimum {min}")]
    BelowMin {
        /// The value found.
        value: f64,
        /// The smallest value allowed.
        min: f64,
    },
    /// Above the largest allowed value.
    #[error("is {value}, above the maximum {max}")]
    AboveMax {
        /// The value found.
        value: f64,
        /// The largest value allowed.
        max: f64,
    },
    /// An id that is not a valid key chunk.
    #[error("is not a valid id: {0}")]
    BadId(#[from] KeyError),
    /// Too many elements in a list.
    #[error("has {len} entries, the limit is {max}")]
    TooMany {
        /// Entries found.
        len: usize,
        /// Entries allowed.
        max: usize,
    },
    /// Fields that disagree with each other.
    #[error("{0}")]
    Inconsistent(&'static str),
}

/// A field of a message that fails validation: `field` is its path, such as
/// `beacons[1].elements[2].cov.uu`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} {reason}")]
pub struct Invalid {
    /// Path of the field inside the message.
    pub field: String,
    /// What is wrong with it.
    pub reason: InvalidReason,
}

impl Invalid {
    /// An error on `field`.
    pub fn new(field: impl Into<String>, reason: InvalidReason) -> Self {
        Self {
            field: field.into(),
            reason,
        }
    }

    /// The same error seen from the enclosing value: the path gains `parent.` in front.
    pub fn within(mut self, parent: impl fmt::Display) -> Self {
        self.field = format!("{parent}.{}", self.field);
        self
    }
}

pub(super) type Check = Result<(), Invalid>;

pub(super) fn finite(field: &str, value: f64) -> Check {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Invalid::new(field, InvalidReason::NotFinite(value)))
    }
}

pub(super) fn at_least(field: &str, value: f64, min: f64) -> Check {
    finite(field, value)?;
    if value < min {
        return Err(Invalid::new(field, InvalidReason::BelowMin { value, min }));
    }
    Ok(())
}

pub(super) fn at_most(field: &str, value: f64, max: f64) -> Check {
    finite(field, value)?;
    if value > max {
        return Err(Invalid::new(field, InvalidReason::AboveMax { value, max }));
    }
    Ok(())
}

pub(super) fn positive(field: &str, value: f64) -> Check {
    at_least(field, value, 0.0)?;
    if value == 0.0 {
        return Err(Invalid::new(
            field,
            InvalidReason::Inconsistent("must be positive"),
        ));
    }
    Ok(())
}

pub(super) fn id(field: &str, value: &str) -> Check {
    validate_id(value).map_err(|e| Invalid::new(field, InvalidReason::BadId(e)))
}

pub(super) fn ids(field: &str, values: &[String]) -> Check {
    for (i, v) in values.iter().enumerate() {
        validate_id(v)
            .map_err(|e| Invalid::new(format!("{field}[{i}]"), InvalidReason::BadId(e)))?;
    }
    Ok(())
}

pub(super) fn point2(field: &str, p: &[f64; 2]) -> Check {
    finite(field, p[0]).and(finite(field, p[1]))
}

/// Variances `diag` non-negative and every covariance within Cauchy–Schwarz.
pub(super) fn covariance<const N: usize>(
    diag: [(&str, f64); N],
    off: &[(&str, f64, usize, usize)],
) -> Check {
    for (name, v) in diag {
        at_least(name, v, 0.0)?;
    }
    for &(name, c, i, j) in off {
        finite(name, c)?;
        let bound = diag[i].1 * diag[j].1 * (1.0 + COVARIANCE_TOLERANCE);
        if c * c > bound {
            return Err(Invalid::new(
                name,
                InvalidReason::Inconsistent(
                    "exceeds the product of its variances: not a covariance",
                ),
            ));
        }
    }
    Ok(())
}

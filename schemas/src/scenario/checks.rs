//! The number checks every validation step of a scenario uses, each naming its field.

use super::ScenarioError;
use super::source::ScenarioText;

/// `v`, if it is a finite number > 0.
pub(super) fn finite_pos(src: &ScenarioText, field: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(src.invalid(field, format!("must be a finite number > 0, not {v}")))
    }
}

/// `v`, if it is a finite number ≥ 0.
pub(super) fn finite_nonneg(src: &ScenarioText, field: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(src.invalid(field, format!("must be a finite number ≥ 0, not {v}")))
    }
}

/// `Ok` when every number of `v` is finite.
pub(super) fn finite(src: &ScenarioText, field: &str, v: &[f64]) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(src.invalid(field, "must hold finite numbers"))
    }
}

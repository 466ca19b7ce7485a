//! The scenario's text, so that every error names the file, the line and the field.
//!
//! Syntax and type errors come from `toml` with their byte span and from
//! `serde_path_to_error` with the field's path. A check made after parsing (a negative wheel
//! base) knows its field's path, and [`span_of`] finds where that field is written, walking
//! toml's span-preserving [`DeTable`]: toml keeps spans only for values read as
//! `toml::Spanned`, and wrapping every raw field in it would put span plumbing in every check.

use std::ops::Range;
use std::path::Path;

use serde::de::DeserializeOwned;
use toml::de::{DeTable, DeValue};

use super::ScenarioError;

/// A scenario file's path and text.
pub(super) struct ScenarioText<'a> {
    pub(super) path: &'a Path,
    pub(super) text: &'a str,
}

impl ScenarioText<'_> {
    /// The 1-based line of a byte offset.
    fn line_of(&self, offset: usize) -> usize {
        let end = offset.min(self.text.len());
        self.text.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }

    /// The text read into `T`; an error names the field and line `toml` stopped at.
    pub(super) fn parse<T: DeserializeOwned>(&self) -> Result<T, ScenarioError> {
        let deserializer =
            toml::Deserializer::parse(self.text).map_err(|e| self.toml_error("", &e))?;
        serde_path_to_error::deserialize(deserializer).map_err(|e| {
            let field = e.path().to_string();
            self.toml_error(&field, e.inner())
        })
    }

    /// A `toml` error at `field` (empty: the whole document).
    fn toml_error(&self, field: &str, e: &toml::de::Error) -> ScenarioError {
        // An empty path prints as ".".
        let field = match field {
            "" | "." => "(document)",
            f => f,
        };
        ScenarioError::Field {
            path: self.path.to_path_buf(),
            line: e.span().map(|s| self.line_of(s.start)),
            field: field.to_string(),
            reason: e.message().trim().to_string(),
        }
    }

    /// An error about a field given by its dotted path (`robots[1].wheel_base_m`).
    pub(super) fn invalid(&self, field: &str, reason: impl Into<String>) -> ScenarioError {
        let line = span_of(self.text, field).map(|s| self.line_of(s.start));
        ScenarioError::Field {
            path: self.path.to_path_buf(),
            line,
            field: field.to_string(),
            reason: reason.into(),
        }
    }
}

/// One step of a field path: a key or an array index.
#[derive(Debug, PartialEq)]
enum Step<'a> {
    Key(&'a str),
    Index(usize),
}

/// Split `a.b[2].c` into keys and indices.
fn parse_path(field: &str) -> Vec<Step<'_>> {
    let mut out = Vec::new();
    for part in field.split('.') {
        let (key, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        out.push(Step::Key(key));
        while let Some(close) = rest.find(']') {
            if let Ok(n) = rest[1..close].parse::<usize>() {
                out.push(Step::Index(n));
            }
            rest = &rest[close + 1..];
            if !rest.starts_with('[') {
                break;
            }
        }
    }
    out
}

/// The byte span of a field (its key when it has one) in a TOML document.
fn span_of(text: &str, field: &str) -> Option<Range<usize>> {
    let root = DeTable::parse(text).ok()?;
    let mut table: Option<&DeTable> = Some(root.get_ref());
    let mut value: Option<&toml::Spanned<DeValue>> = None;
    let mut span: Option<Range<usize>> = None;
    for step in parse_path(field) {
        match step {
            Step::Key(key) => {
                let (k, v) = table?.iter().find(|(k, _)| k.get_ref().as_ref() == key)?;
                span = Some(k.span());
                value = Some(v);
            }
            Step::Index(index) => {
                let DeValue::Array(items) = value?.get_ref() else {
                    return span;
                };
                let v = items.get(index)?;
                span = Some(v.span());
                value = Some(v);
            }
        }
        table = match value.map(|v| v.get_ref()) {
            Some(DeValue::Table(t)) => Some(t),
            _ => None,
        };
    }
    span
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_dotted_paths_with_indices() {
        assert_eq!(
            parse_path("robots[1].odometry.slip_sigma"),
            vec![
                Step::Key("robots"),
                Step::Index(1),
                Step::Key("odometry"),
                Step::Key("slip_sigma")
            ]
        );
        assert_eq!(
            parse_path("missions[0].waypoints[1]"),
            vec![
                Step::Key("missions"),
                Step::Index(0),
                Step::Key("waypoints"),
                Step::Index(1)
            ]
        );
    }

    #[test]
    fn finds_the_line_of_a_nested_field() {
        let text = "name = \"x\"\n\n[[robots]]\nid = \"r1\"\n\n[[robots]]\nid = \"r2\"\nwheel_base_m = -1\n";
        let span = span_of(text, "robots[1].wheel_base_m");
        let line = span.map(|s| text[..s.start].matches('\n').count() + 1);
        assert_eq!(line, Some(8));
    }
}

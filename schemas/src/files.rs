//! Reading the JSON (and YAML) files of docs/DESIGN.md field by field, so that every error names the
//! file and the field that was wrong.
//!
//! Files are first parsed into a `serde_json::Value` (YAML is converted to the same tree), then
//! each field is taken with the helpers below. Unknown keys are left alone (docs/DESIGN.md: "unknown
//! keys are ignored").

use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

/// An error in one of the project's files: which file, which field, what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{path}: cannot read the file: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: cannot write the file: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not valid {format}: {message}")]
    Syntax {
        path: PathBuf,
        format: &'static str,
        message: String,
    },
    #[error("{path}: field `{field}` is missing")]
    Missing { path: PathBuf, field: String },
    #[error("{path}: field `{field}` {reason}")]
    Invalid {
        path: PathBuf,
        field: String,
        reason: String,
    },
}

impl FileError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            FileError::Read { path, .. }
            | FileError::Write { path, .. }
            | FileError::Syntax { path, .. }
            | FileError::Missing { path, .. }
            | FileError::Invalid { path, .. } => path,
        }
    }

    /// The field the error is about, if it is about one.
    pub fn field(&self) -> Option<&str> {
        match self {
            FileError::Missing { field, .. } | FileError::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }
}

/// Read a file to a string, naming the file on failure.
pub fn read_text(path: &Path) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|source| FileError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// Write a string to a file, naming the file on failure. Writes to a temporary file beside it and
/// renames, so that a failed write never leaves a half-written file in place.
pub fn write_text(path: &Path, text: &str) -> Result<(), FileError> {
    let err = |source| FileError::Write {
        path: path.to_path_buf(),
        source,
    };
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_string());
    let tmp = path.with_file_name(format!(".{file_name}.tmp"));
    std::fs::write(&tmp, text).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

/// Parse JSON text into a tree.
pub fn parse_json(path: &Path, text: &str) -> Result<Value, FileError> {
    serde_json::from_str(text).map_err(|e| FileError::Syntax {
        path: path.to_path_buf(),
        format: "JSON",
        message: e.to_string(),
    })
}

/// Parse YAML text into the same tree as JSON.
pub fn parse_yaml(path: &Path, text: &str) -> Result<Value, FileError> {
    let yaml: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(text).map_err(|e| FileError::Syntax {
            path: path.to_path_buf(),
            format: "YAML",
            message: e.to_string(),
        })?;
    Ok(yaml_to_json(yaml))
}

/// YAML to the JSON tree. YAML has `.nan` and `.inf`, JSON has neither: they become strings, so
/// that the field's error says "must be a finite number, not \"NaN\"".
fn yaml_to_json(yaml: serde_yaml_ng::Value) -> Value {
    use serde_yaml_ng::Value as Y;
    match yaml {
        Y::Null => Value::Null,
        Y::Bool(b) => Value::Bool(b),
        Y::Number(n) => {
            if let Some(i) = n.as_i64() {
                Value::from(i)
            } else if let Some(u) = n.as_u64() {
                Value::from(u)
            } else {
                let x = n.as_f64().unwrap_or(f64::NAN);
                serde_json::Number::from_f64(x)
                    .map(Value::Number)
                    .unwrap_or_else(|| Value::String(format!("{x}")))
            }
        }
        Y::String(s) => Value::String(s),
        Y::Sequence(items) => Value::Array(items.into_iter().map(yaml_to_json).collect()),
        Y::Mapping(m) => Value::Object(
            m.into_iter()
                .map(|(k, v)| {
                    let key = match k {
                        Y::String(s) => s,
                        other => serde_yaml_ng::to_string(&other)
                            .unwrap_or_default()
                            .trim()
                            .to_string(),
                    };
                    (key, yaml_to_json(v))
                })
                .collect(),
        ),
        Y::Tagged(t) => yaml_to_json(t.value),
    }
}

/// A cursor over one JSON object of a file, which knows the file and the path of the object
/// within it, so that errors name `extrinsics.rotation` rather than `rotation`.
#[derive(Debug, Clone, Copy)]
pub struct Fields<'a> {
    pub path: &'a Path,
    pub prefix: &'a str,
    pub object: &'a Map<String, Value>,
}

impl<'a> Fields<'a> {
    /// The top-level object of a file.
    pub fn root(path: &'a Path, value: &'a Value) -> Result<Self, FileError> {
        match value {
            Value::Object(object) => Ok(Fields {
                path,
                prefix: "",
                object,
            }),
            _ => Err(FileError::Invalid {
                path: path.to_path_buf(),
                field: "(top level)".into(),
                reason: "must be an object".into(),
            }),
        }
    }

    /// The full dotted name of a field of this object.
    pub fn name(&self, field: &str) -> String {
        if self.prefix.is_empty() {
            field.to_string()
        } else {
            format!("{}.{field}", self.prefix)
        }
    }

    pub fn missing(&self, field: &str) -> FileError {
        FileError::Missing {
            path: self.path.to_path_buf(),
            field: self.name(field),
        }
    }

    pub fn invalid(&self, field: &str, reason: impl Into<String>) -> FileError {
        FileError::Invalid {
            path: self.path.to_path_buf(),
            field: self.name(field),
            reason: reason.into(),
        }
    }

    pub fn get(&self, field: &str) -> Option<&'a Value> {
        self.object.get(field).filter(|v| !v.is_null())
    }

    pub fn require(&self, field: &str) -> Result<&'a Value, FileError> {
        self.get(field).ok_or_else(|| self.missing(field))
    }

    /// A finite number.
    pub fn f64(&self, field: &str) -> Result<f64, FileError> {
        let v = self.require(field)?;
        as_finite(v).ok_or_else(|| self.invalid(field, format!("must be a finite number, not {v}")))
    }

    pub fn opt_f64(&self, field: &str) -> Result<Option<f64>, FileError> {
        match self.get(field) {
            None => Ok(None),
            Some(_) => self.f64(field).map(Some),
        }
    }

    /// A whole number ≥ 0.
    pub fn u64(&self, field: &str) -> Result<u64, FileError> {
        let v = self.require(field)?;
        v.as_u64()
            .ok_or_else(|| self.invalid(field, format!("must be a whole number ≥ 0, not {v}")))
    }

    pub fn str(&self, field: &str) -> Result<&'a str, FileError> {
        let v = self.require(field)?;
        v.as_str()
            .ok_or_else(|| self.invalid(field, format!("must be a string, not {v}")))
    }

    pub fn opt_str(&self, field: &str) -> Result<Option<&'a str>, FileError> {
        match self.get(field) {
            None => Ok(None),
            Some(_) => self.str(field).map(Some),
        }
    }

    /// An array of finite numbers, of exactly `len` entries when `len` is given.
    pub fn numbers(&self, field: &str, len: Option<usize>) -> Result<Vec<f64>, FileError> {
        let v = self.require(field)?;
        let items = v
            .as_array()
            .ok_or_else(|| self.invalid(field, "must be an array of numbers"))?;
        if let Some(n) = len
            && items.len() != n
        {
            return Err(self.invalid(field, format!("must have {n} numbers, not {}", items.len())));
        }
        items
            .iter()
            .enumerate()
            .map(|(i, x)| {
                as_finite(x).ok_or_else(|| {
                    self.invalid(field, format!("entry {i} must be a finite number, not {x}"))
                })
            })
            .collect()
    }

    /// A nested object.
    pub fn object(&self, field: &'a str, prefix: &'a mut String) -> Result<Fields<'a>, FileError> {
        let v = self.require(field)?;
        let object = v
            .as_object()
            .ok_or_else(|| self.invalid(field, "must be an object"))?;
        *prefix = self.name(field);
        Ok(Fields {
            path: self.path,
            prefix: prefix.as_str(),
            object,
        })
    }
}

/// A JSON number as a finite f64. JSON has no NaN, but a string "NaN" or a huge exponent may
/// sneak in; both are refused here.
fn as_finite(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite())
}

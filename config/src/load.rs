//! Layering: the defaults, then a file, then command-line overrides, then validation.

use std::path::Path;

use toml::de::{DeTable, DeValue};

use crate::Config;
use crate::error::{ConfigError, Location};
use crate::validate::Invalid;

/// One command-line override of a single key, applied over the file.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted key path, such as `timing.rate_hz`.
    pub key: String,
    /// The new value.
    pub value: toml::Value,
    /// The flag it came from, for error messages, such as `--mode`.
    pub origin: String,
}

impl Override {
    /// An override from a named flag, such as `--episodes 5`.
    pub fn new(key: &str, value: impl Into<toml::Value>, flag: &str) -> Self {
        Self {
            key: key.to_owned(),
            value: value.into(),
            origin: flag.to_owned(),
        }
    }

    /// Parses `KEY=VALUE` as given to `--set`. The value is read as a TOML value (`60`, `true`,
    /// `[0, 1]`, `"text"`); anything that is not one is taken as a bare string, so
    /// `ipc.domain=lab` needs no quotes.
    pub fn parse_assignment(assignment: &str) -> Result<Self, ConfigError> {
        let origin = format!("--set {assignment}");
        let Some((key, raw)) = assignment.split_once('=') else {
            return Err(ConfigError::Override {
                origin,
                message: "expected KEY=VALUE, such as timing.rate_hz=60".into(),
            });
        };
        let key = key.trim();
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(ConfigError::Override {
                origin,
                message: format!("{key:?} is not a dotted key path such as timing.rate_hz"),
            });
        }
        let raw = raw.trim();
        let value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(raw.to_owned()));
        Ok(Self {
            key: key.to_owned(),
            value,
            origin,
        })
    }
}

impl Config {
    /// Loads the effective config: the defaults, then `file` over them, then each override in
    /// order, then validation.
    pub fn load(file: Option<&Path>, overrides: &[Override]) -> Result<Self, ConfigError> {
        let text = file.map(read_text).transpose()?;
        let origin = file.map(|p| p.display().to_string());
        let mut config = match (&text, &origin) {
            (Some(text), Some(origin)) => parse(text, origin)?,
            _ => Config::default(),
        };
        for o in overrides {
            config = apply(&config, o)?;
        }
        config.validate().map_err(|invalid| {
            let at = locate(&invalid, text.as_deref(), origin.as_deref(), overrides);
            ConfigError::Invalid { at, invalid }
        })?;
        Ok(config)
    }

    /// Parses and validates TOML text over the defaults. `origin` names the text in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config = parse(text, origin)?;
        config.validate().map_err(|invalid| ConfigError::Invalid {
            at: locate(&invalid, Some(text), Some(origin), &[]),
            invalid,
        })?;
        Ok(config)
    }
}

fn read_text(path: &Path) -> Result<String, ConfigError> {
    let bytes = std::fs::read(path).map_err(|source| ConfigError::Read {
        path: path.to_owned(),
        source,
    })?;
    String::from_utf8(bytes).map_err(|_| ConfigError::NotText {
        path: path.to_owned(),
    })
}

/// Deserialises over the defaults, keeping the key path and source line of the first error.
fn parse(text: &str, origin: &str) -> Result<Config, ConfigError> {
    let at = |span: Option<std::ops::Range<usize>>| Location {
        origin: origin.to_owned(),
        line: span.map(|s| line_of(text, s.start)),
    };
    let deserializer = toml::de::Deserializer::parse(text).map_err(|e| ConfigError::Syntax {
        at: at(e.span()),
        message: one_line(e.message()),
    })?;
    serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        key_error(at(inner.span()), key, inner.message())
    })
}

/// Sets one key on the effective config and deserialises it again, so an override meets the
/// same unknown-key and type checks as a file.
fn apply(config: &Config, o: &Override) -> Result<Config, ConfigError> {
    let at = Location {
        origin: o.origin.clone(),
        line: None,
    };
    let mut root = toml::Table::try_from(config).map_err(|e| ConfigError::Override {
        origin: o.origin.clone(),
        message: one_line(&e.to_string()),
    })?;
    let mut segments = o.key.split('.').peekable();
    let mut table = &mut root;
    let mut walked = String::new();
    while let Some(segment) = segments.next() {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(segment);
        if segments.peek().is_none() {
            table.insert(segment.to_owned(), o.value.clone());
            break;
        }
        table = match table.get_mut(segment) {
            Some(toml::Value::Table(t)) => t,
            Some(_) => {
                return Err(key_error(at, walked, "is a value, not a table of keys"));
            }
            None => return Err(key_error(at, walked, "unknown key")),
        };
    }
    serde_path_to_error::deserialize(toml::Value::Table(root)).map_err(|e| {
        let key = e.path().to_string();
        key_error(at, key, e.into_inner().message())
    })
}

fn key_error(at: Location, key: String, message: &str) -> ConfigError {
    // serde says "unknown field `x`, expected one of ..."; in a config file it is a key.
    let message = one_line(message).replacen("unknown field", "unknown key", 1);
    ConfigError::Key { at, key, message }
}

/// Names where an invalid value was set: the override that set it, else the file's line holding
/// the key, else the file (a cross-field rule broken by a default).
fn locate(
    invalid: &Invalid,
    text: Option<&str>,
    origin: Option<&str>,
    overrides: &[Override],
) -> Location {
    if let Some(o) = overrides.iter().rev().find(|o| o.key == invalid.key) {
        return Location {
            origin: o.origin.clone(),
            line: None,
        };
    }
    match (text, origin) {
        (Some(text), Some(origin)) => Location {
            origin: origin.to_owned(),
            line: span_of_key(text, &invalid.key).map(|start| line_of(text, start)),
        },
        _ if !overrides.is_empty() => Location {
            origin: "command line".into(),
            line: None,
        },
        _ => Location {
            origin: "built-in defaults".into(),
            line: None,
        },
    }
}

/// Byte offset of the value at a dotted key path in TOML text, if the text sets it.
fn span_of_key(text: &str, key: &str) -> Option<usize> {
    let root = DeTable::parse(text).ok()?;
    let mut table = root.get_ref();
    let mut segments = key.split('.').peekable();
    while let Some(segment) = segments.next() {
        let value = table.get(segment)?;
        if segments.peek().is_none() {
            return Some(value.span().start);
        }
        match value.get_ref() {
            DeValue::Table(t) => table = t,
            _ => return None,
        }
    }
    None
}

fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

fn one_line(message: &str) -> String {
    message.split_whitespace().collect::<Vec<_>>().join(" ")
}

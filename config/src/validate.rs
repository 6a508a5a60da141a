//! The rule helpers every section's `validate` uses. A rule names the key path it guards, so the
//! loader can point at the file and line the value came from.

use std::fmt::Display;

/// A value that breaks a rule: the key path, the value as written and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Invalid {
    /// Dotted key path, such as `timing.rate_hz`.
    pub key: String,
    /// The offending value, rendered as TOML would write it.
    pub value: String,
    /// What the value must be.
    pub reason: String,
}

/// Result of checking one rule.
pub type Rule = Result<(), Invalid>;

/// Fails with `reason` unless `ok`.
pub fn ensure(ok: bool, key: &str, value: impl Display, reason: impl Display) -> Rule {
    if ok {
        Ok(())
    } else {
        Err(Invalid {
            key: key.to_owned(),
            value: value.to_string(),
            reason: reason.to_string(),
        })
    }
}

/// A finite number strictly greater than zero.
pub fn positive(key: &str, value: f64) -> Rule {
    ensure(
        value.is_finite() && value > 0.0,
        key,
        value,
        "must be a finite number greater than 0",
    )
}

/// A finite number within `[lo, hi]`.
pub fn within(key: &str, value: f64, lo: f64, hi: f64) -> Rule {
    ensure(
        value.is_finite() && (lo..=hi).contains(&value),
        key,
        value,
        format_args!("must be within [{lo}, {hi}]"),
    )
}

/// An integer within `[lo, hi]`.
pub fn within_int<T>(key: &str, value: T, lo: T, hi: T) -> Rule
where
    T: PartialOrd + Display + Copy,
{
    ensure(
        lo <= value && value <= hi,
        key,
        value,
        format_args!("must be within [{lo}, {hi}]"),
    )
}

/// A finite number at or above zero.
pub fn non_negative(key: &str, value: f64) -> Rule {
    ensure(
        value.is_finite() && value >= 0.0,
        key,
        value,
        "must be a finite number of at least 0",
    )
}

//! Range checks for the option structs, at the bottom of the crate (it names
//! nothing of it): each section's `validate()` (`decode::options`,
//! `estimator::options`, `output::options`) checks its own fields with a
//! [`Validator`] and returns the first [`RangeError`]; `config` adds the file
//! it came from.

use std::fmt;

/// A value outside what its key allows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RangeError {
    /// The full key, `section.field`.
    pub key: String,
    /// The value as written (strings in quotes).
    pub value: String,
    /// What is allowed (`lo ..= hi`, or a sentence).
    pub allowed: String,
}

impl fmt::Display for RangeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "`{}` = {} is out of range; allowed: {}",
            self.key, self.value, self.allowed
        )
    }
}

impl std::error::Error for RangeError {}

/// Checks of one config section's keys, named `section.key` in the errors.
pub struct Validator {
    section: &'static str,
}

impl Validator {
    pub fn new(section: &'static str) -> Validator {
        Validator { section }
    }

    /// `lo <= value <= hi`.
    pub fn int(&self, key: &str, value: i64, lo: i64, hi: i64) -> Result<(), RangeError> {
        if value < lo || value > hi {
            return Err(self.error(key, value.to_string(), format!("{lo} ..= {hi}")));
        }
        Ok(())
    }

    /// A finite `lo <= value <= hi`, for physical quantities.
    pub fn float(&self, key: &str, value: f64, lo: f64, hi: f64) -> Result<(), RangeError> {
        if !value.is_finite() || value < lo || value > hi {
            return Err(self.error(key, value.to_string(), format!("{lo} ..= {hi}")));
        }
        Ok(())
    }

    /// An error for a rule of its own (`value` as it should be shown).
    pub fn error(&self, key: &str, value: String, allowed: String) -> RangeError {
        RangeError {
            key: format!("{}.{key}", self.section),
            value,
            allowed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_section_key_and_the_range() {
        let v = Validator::new("gps");
        assert!(v.float("delay_ms", 10.0, 0.0, 1000.0).is_ok());
        let e = v.float("delay_ms", f64::NAN, 0.0, 1000.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "`gps.delay_ms` = NaN is out of range; allowed: 0 ..= 1000"
        );
        let e = v.int("min_fix_type", 7, 2, 6).unwrap_err();
        assert_eq!(e.key, "gps.min_fix_type");
        assert_eq!(e.allowed, "2 ..= 6");
    }
}

//! Field checks of the decoders: why a field made a sample invalid, and
//! the finite-and-in-range tests that say so.

use std::fmt;

use nalgebra::Vector3;

/// Why a field made a sample invalid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Rejected {
    pub field: &'static str,
    pub why: &'static str,
}

impl fmt::Display for Rejected {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.field, self.why)
    }
}

/// Every component finite and within ±`limit`.
pub(crate) fn check_vec(field: &'static str, v: &Vector3<f64>, limit: f64) -> Result<(), Rejected> {
    if !v.iter().all(|x| x.is_finite()) {
        return Err(Rejected {
            field,
            why: "not finite",
        });
    }
    if v.iter().any(|x| x.abs() > limit) {
        return Err(Rejected {
            field,
            why: "out of range",
        });
    }
    Ok(())
}

/// Finite and within `lo..=hi`.
pub(crate) fn check_range(field: &'static str, x: f64, lo: f64, hi: f64) -> Result<(), Rejected> {
    if !x.is_finite() {
        Err(Rejected {
            field,
            why: "not finite",
        })
    } else if x < lo || x > hi {
        Err(Rejected {
            field,
            why: "out of range",
        })
    } else {
        Ok(())
    }
}

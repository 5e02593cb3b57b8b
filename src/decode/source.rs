//! Source selection: one message family per sensor, never mixed. Fixed by
//! config, or `auto`: the preferred family locks on its first message, a
//! lesser one only after [`AUTO_LOCK_AFTER`] of its messages with no better
//! one seen, and a lock only ever moves up in preference (logged).

use std::fmt;

/// Source preference: a higher variant wins over a lower one in `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum ImuFamily {
    Raw,
    Scaled,
    Highres,
}

impl ImuFamily {
    pub(super) fn name(self) -> &'static str {
        match self {
            ImuFamily::Raw => "RAW_IMU",
            ImuFamily::Scaled => "SCALED_IMU*",
            ImuFamily::Highres => "HIGHRES_IMU",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum BaroFamily {
    Highres,
    Scaled,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum AttFamily {
    Euler,
    Quaternion,
}

/// A lower-preference source is used in `auto` only after this many of its
/// messages came with no preferred one in between (so the first seconds of a
/// PX4 stream, where a SCALED_IMU can precede the first HIGHRES_IMU, never
/// mix the two).
const AUTO_LOCK_AFTER: u32 = 5;

/// "Use one source, never mix": fixed by config, or auto (see module docs).
#[derive(Debug, Clone)]
pub(super) struct SourceLock<T> {
    what: &'static str,
    fixed: Option<T>,
    pub(super) current: Option<T>,
    /// The preferred source: locked as soon as it is seen.
    top: T,
    candidate: Option<(T, u32)>,
}

impl<T: Ord + Copy + fmt::Debug> SourceLock<T> {
    pub(super) fn new(what: &'static str, fixed: Option<T>, top: T) -> Self {
        SourceLock {
            what,
            fixed,
            current: fixed,
            top,
            candidate: None,
        }
    }

    pub(super) fn admit(&mut self, f: T) -> bool {
        if let Some(x) = self.fixed {
            return x == f;
        }
        match self.current {
            Some(c) if c == f => true,
            Some(c) if f < c => false,
            Some(c) => {
                tracing::warn!("{}: switching from {c:?} to the preferred {f:?}", self.what);
                self.current = Some(f);
                true
            }
            None => {
                let n = match self.candidate {
                    Some((c, n)) if c == f => n + 1,
                    Some((c, _)) if f < c => return false,
                    _ => 1,
                };
                self.candidate = Some((f, n));
                if f == self.top || n >= AUTO_LOCK_AFTER {
                    tracing::info!("{}: using {f:?}", self.what);
                    self.current = Some(f);
                    true
                } else {
                    false
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preferred_locks_at_once_lesser_after_a_few_and_never_down() {
        let mut l = SourceLock::new("imu", None, ImuFamily::Highres);
        let admitted: Vec<bool> = (0..AUTO_LOCK_AFTER)
            .map(|_| l.admit(ImuFamily::Scaled))
            .collect();
        assert_eq!(
            admitted.iter().filter(|a| **a).count(),
            1,
            "only the last of the first {AUTO_LOCK_AFTER}"
        );
        assert!(*admitted.last().unwrap());
        assert!(l.admit(ImuFamily::Highres), "moves up");
        assert!(!l.admit(ImuFamily::Scaled), "never down");
        assert!(!l.admit(ImuFamily::Raw));
        let mut l = SourceLock::new("imu", None, ImuFamily::Highres);
        assert!(l.admit(ImuFamily::Highres));
        let mut fixed = SourceLock::new("imu", Some(ImuFamily::Raw), ImuFamily::Highres);
        assert!(!fixed.admit(ImuFamily::Highres));
        assert!(fixed.admit(ImuFamily::Raw));
    }
}

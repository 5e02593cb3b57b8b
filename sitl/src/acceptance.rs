//! Would PX4 or ArduPilot fuse this estimate? The checks each autopilot makes
//! on an incoming external-navigation message before handing it to its EKF,
//! so that silent rejections show up as counted reasons.
//!
//! - PX4 (mavlink receiver → EKF2 external vision): ODOMETRY pose frame
//!   `MAV_FRAME_LOCAL_NED` or `MAV_FRAME_LOCAL_FRD`, child `MAV_FRAME_BODY_FRD`;
//!   `estimator_type` GPS / GPS_INS refused; NAIVE accepted but its covariance
//!   ignored; `quality` below `EKF2_EV_QMIN` (default 0, so −1 is refused);
//!   non-finite fields refused; samples older than the previous one dropped;
//!   fusion stops when samples are more than 200 ms apart; an unknown pose
//!   covariance (NaN first element) makes it use EKF2_EVP_NOISE (a warning).
//!   VISION_POSITION_ESTIMATE accepted; VISION_SPEED_ESTIMATE has no handler.
//! - ArduPilot (AP_VisualOdom): ODOMETRY only with frame `LOCAL_FRD` and
//!   child `BODY_FRD`; `quality` below `VISO_QUAL_MIN` (default 0) refused;
//!   non-finite refused; the source is unhealthy after 300 ms without data;
//!   an unknown covariance makes it use VISO_POS_M_NSE (a warning).
//!   VISION_POSITION_ESTIMATE and VISION_SPEED_ESTIMATE accepted.

use std::collections::BTreeMap;

use mavlink::dialects::common::{MavEstimatorType, MavFrame};

/// The fields of an incoming estimate the checks look at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateView {
    /// Which message carried it.
    pub kind: EstimateKind,
    /// `time_usec` / `usec` of the message.
    pub time_usec: u64,
    /// Pose frame (ODOMETRY only).
    pub frame_id: Option<MavFrame>,
    /// Velocity/child frame (ODOMETRY only).
    pub child_frame_id: Option<MavFrame>,
    /// Estimator type (ODOMETRY only).
    pub estimator_type: Option<MavEstimatorType>,
    /// Quality 0–100, −1 invalid (ODOMETRY only).
    pub quality: Option<i8>,
    /// Every pose/velocity field finite.
    pub finite: bool,
    /// Quaternion norm (ODOMETRY only), 1 when absent.
    pub q_norm: f64,
    /// Whether the pose covariance is given (first element not NaN).
    pub pose_covariance_known: bool,
}

/// Incoming estimate message types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimateKind {
    /// ODOMETRY (#331).
    Odometry,
    /// VISION_POSITION_ESTIMATE (#102).
    VisionPosition,
    /// VISION_SPEED_ESTIMATE (#103).
    VisionSpeed,
}

/// Which autopilot's rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rules {
    /// PX4 EKF2 external vision.
    Px4,
    /// ArduPilot AP_VisualOdom.
    ArduPilot,
}

impl Rules {
    /// Largest gap between samples before fusion stops, µs.
    pub fn max_gap_us(self) -> u64 {
        match self {
            Rules::Px4 => 200_000,
            Rules::ArduPilot => 300_000,
        }
    }
}

/// Reasons and counts for one rule set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AcceptanceStats {
    /// Messages that would be fused.
    pub accepted: u64,
    /// Rejections by reason (stable order).
    pub rejected: BTreeMap<&'static str, u64>,
    /// Warnings by reason (accepted, but something is ignored).
    pub warnings: BTreeMap<&'static str, u64>,
    /// Times the gap between accepted samples exceeded the autopilot's limit
    /// (fusion stops and restarts).
    pub gaps_over_limit: u64,
    /// Largest gap between accepted samples (arrival time), µs.
    pub max_gap_us: u64,
    last_accepted_arrival_us: Option<u64>,
    last_time_usec: Option<u64>,
}

impl AcceptanceStats {
    /// Total rejections.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }

    /// Forget timing state (an autopilot reboot).
    pub fn reset_timing(&mut self) {
        self.last_accepted_arrival_us = None;
        self.last_time_usec = None;
    }
}

/// The static checks of one rule set: `Err(reason)` when refused, `Ok(warning)` otherwise.
pub fn check(rules: Rules, e: &EstimateView) -> Result<Option<&'static str>, &'static str> {
    if !e.finite {
        return Err("not_finite");
    }
    match (rules, e.kind) {
        (Rules::Px4, EstimateKind::VisionSpeed) => Err("no_handler_for_vision_speed_estimate"),
        (_, EstimateKind::VisionPosition) | (Rules::ArduPilot, EstimateKind::VisionSpeed) => {
            Ok(None)
        }
        (Rules::Px4, EstimateKind::Odometry) => {
            if !matches!(
                e.frame_id,
                Some(MavFrame::MAV_FRAME_LOCAL_NED) | Some(MavFrame::MAV_FRAME_LOCAL_FRD)
            ) {
                return Err("frame_id_not_local_ned_or_local_frd");
            }
            if e.child_frame_id != Some(MavFrame::MAV_FRAME_BODY_FRD) {
                return Err("child_frame_id_not_body_frd");
            }
            if matches!(
                e.estimator_type,
                Some(MavEstimatorType::MAV_ESTIMATOR_TYPE_GPS)
                    | Some(MavEstimatorType::MAV_ESTIMATOR_TYPE_GPS_INS)
            ) {
                return Err("estimator_type_gps");
            }
            if e.quality.unwrap_or(0) < 0 {
                return Err("quality_below_ekf2_ev_qmin");
            }
            if (e.q_norm - 1.0).abs() > 0.01 {
                return Err("quaternion_not_unit");
            }
            if e.estimator_type == Some(MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE) {
                return Ok(Some("naive_estimator_covariance_ignored"));
            }
            if !e.pose_covariance_known {
                return Ok(Some("pose_covariance_unknown_ekf2_evp_noise_used"));
            }
            Ok(None)
        }
        (Rules::ArduPilot, EstimateKind::Odometry) => {
            if e.frame_id != Some(MavFrame::MAV_FRAME_LOCAL_FRD)
                || e.child_frame_id != Some(MavFrame::MAV_FRAME_BODY_FRD)
            {
                return Err("odometry_not_local_frd_body_frd");
            }
            if e.quality.unwrap_or(0) < 0 {
                return Err("quality_below_viso_qual_min");
            }
            if (e.q_norm - 1.0).abs() > 0.01 {
                return Err("quaternion_not_unit");
            }
            if !e.pose_covariance_known {
                return Ok(Some("pose_covariance_unknown_viso_noise_used"));
            }
            Ok(None)
        }
    }
}

/// Run the checks of `rules` on one estimate arriving at `arrival_us` (autopilot boot
/// clock) and update the counts. Returns whether it would be fused.
pub fn observe(
    stats: &mut AcceptanceStats,
    rules: Rules,
    e: &EstimateView,
    arrival_us: u64,
) -> bool {
    let verdict = check(rules, e).and_then(|w| {
        // EKF2's buffer drops samples that are not newer than the last one.
        if rules == Rules::Px4
            && e.kind != EstimateKind::VisionSpeed
            && stats.last_time_usec.is_some_and(|t| e.time_usec <= t)
        {
            Err("time_usec_not_increasing")
        } else {
            Ok(w)
        }
    });
    match verdict {
        Ok(w) => {
            if let Some(w) = w {
                *stats.warnings.entry(w).or_default() += 1;
            }
            if e.kind != EstimateKind::VisionSpeed {
                stats.last_time_usec = Some(e.time_usec);
            }
            if let Some(prev) = stats.last_accepted_arrival_us {
                let gap = arrival_us.saturating_sub(prev);
                stats.max_gap_us = stats.max_gap_us.max(gap);
                if gap > rules.max_gap_us() {
                    stats.gaps_over_limit += 1;
                }
            }
            stats.last_accepted_arrival_us = Some(arrival_us);
            stats.accepted += 1;
            true
        }
        Err(reason) => {
            *stats.rejected.entry(reason).or_default() += 1;
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odom(frame: MavFrame, child: MavFrame) -> EstimateView {
        EstimateView {
            kind: EstimateKind::Odometry,
            time_usec: 1_000_000,
            frame_id: Some(frame),
            child_frame_id: Some(child),
            estimator_type: Some(MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO),
            quality: Some(80),
            finite: true,
            q_norm: 1.0,
            pose_covariance_known: true,
        }
    }

    #[test]
    fn px4_takes_local_ned_ardupilot_only_local_frd() {
        let ned = odom(MavFrame::MAV_FRAME_LOCAL_NED, MavFrame::MAV_FRAME_BODY_FRD);
        let frd = odom(MavFrame::MAV_FRAME_LOCAL_FRD, MavFrame::MAV_FRAME_BODY_FRD);
        assert_eq!(check(Rules::Px4, &ned), Ok(None));
        assert_eq!(check(Rules::Px4, &frd), Ok(None));
        assert_eq!(
            check(Rules::ArduPilot, &ned),
            Err("odometry_not_local_frd_body_frd")
        );
        assert_eq!(check(Rules::ArduPilot, &frd), Ok(None));
        // The `ODOMETRY_DATA::default()` trap: MAV_FRAME_GLOBAL.
        let global = odom(MavFrame::MAV_FRAME_GLOBAL, MavFrame::MAV_FRAME_GLOBAL);
        assert!(check(Rules::Px4, &global).is_err());
        assert!(check(Rules::ArduPilot, &global).is_err());
    }

    #[test]
    fn px4_refuses_gps_estimators_invalid_quality_and_nan() {
        let mut e = odom(MavFrame::MAV_FRAME_LOCAL_NED, MavFrame::MAV_FRAME_BODY_FRD);
        e.estimator_type = Some(MavEstimatorType::MAV_ESTIMATOR_TYPE_GPS_INS);
        assert_eq!(check(Rules::Px4, &e), Err("estimator_type_gps"));
        e.estimator_type = Some(MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE);
        assert_eq!(
            check(Rules::Px4, &e),
            Ok(Some("naive_estimator_covariance_ignored"))
        );
        e.quality = Some(-1);
        assert_eq!(check(Rules::Px4, &e), Err("quality_below_ekf2_ev_qmin"));
        e.quality = Some(50);
        e.finite = false;
        assert_eq!(check(Rules::Px4, &e), Err("not_finite"));
        let speed = EstimateView {
            kind: EstimateKind::VisionSpeed,
            ..odom(MavFrame::MAV_FRAME_LOCAL_NED, MavFrame::MAV_FRAME_BODY_FRD)
        };
        assert!(check(Rules::Px4, &speed).is_err());
        assert_eq!(check(Rules::ArduPilot, &speed), Ok(None));
    }

    #[test]
    fn gaps_and_stale_samples_are_counted() {
        let mut s = AcceptanceStats::default();
        let mut e = odom(MavFrame::MAV_FRAME_LOCAL_FRD, MavFrame::MAV_FRAME_BODY_FRD);
        for (i, arrival) in [0u64, 33_000, 66_000, 400_000].iter().enumerate() {
            e.time_usec = 1_000_000 + i as u64 * 33_000;
            assert!(observe(&mut s, Rules::Px4, &e, *arrival));
        }
        assert_eq!(s.gaps_over_limit, 1);
        assert_eq!(s.max_gap_us, 334_000);
        // Same time again: dropped by PX4.
        assert!(!observe(&mut s, Rules::Px4, &e, 410_000));
        assert_eq!(s.rejected.get("time_usec_not_increasing"), Some(&1));
        let mut a = AcceptanceStats::default();
        assert!(observe(&mut a, Rules::ArduPilot, &e, 0));
        assert!(observe(&mut a, Rules::ArduPilot, &e, 250_000));
        assert_eq!(a.gaps_over_limit, 0);
    }
}

//! The messages the decoder reads (everything else is only counted).

use mavlink::MessageData;
use mavlink::dialects::common::*;

/// Messages this decoder reads (everything else is only counted).
pub(crate) fn is_decoded(id: u32) -> bool {
    matches!(
        id,
        HEARTBEAT_DATA::ID
            | SYSTEM_TIME_DATA::ID
            | HIGHRES_IMU_DATA::ID
            | SCALED_IMU_DATA::ID
            | SCALED_IMU2_DATA::ID
            | SCALED_IMU3_DATA::ID
            | RAW_IMU_DATA::ID
            | SCALED_PRESSURE_DATA::ID
            | SCALED_PRESSURE2_DATA::ID
            | SCALED_PRESSURE3_DATA::ID
            | GPS_RAW_INT_DATA::ID
            | GPS2_RAW_DATA::ID
            | ATTITUDE_DATA::ID
            | ATTITUDE_QUATERNION_DATA::ID
            | LOCAL_POSITION_NED_DATA::ID
            | GPS_GLOBAL_ORIGIN_DATA::ID
            | EXTENDED_SYS_STATE_DATA::ID
    )
}

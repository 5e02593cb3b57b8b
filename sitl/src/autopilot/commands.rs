//! COMMAND_LONG, answered alike by both flavours: SET_MESSAGE_INTERVAL
//! (applied to the stream schedule), the interval queries
//! REQUEST_MESSAGE(MESSAGE_INTERVAL) and GET_MESSAGE_INTERVAL, and
//! UNSUPPORTED for anything else.

use mavlink::dialects::common::{COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult};

use super::stats::AutopilotStats;
use crate::streams::StreamTable;
use crate::wire::common;

/// The answer to `c` from `(system, component)` at boot time `boot_us`: its
/// COMMAND_ACK and, for an interval query, the MESSAGE_INTERVAL sent after it.
pub fn answer(
    c: &COMMAND_LONG_DATA,
    from: (u8, u8),
    boot_us: u64,
    streams: &mut StreamTable,
    stats: &mut AutopilotStats,
) -> (MavMessage, Option<MavMessage>) {
    // The message whose interval is asked for, if this is such a query:
    // REQUEST_MESSAGE(MESSAGE_INTERVAL = 244, id) or the older GET_MESSAGE_INTERVAL(id).
    #[allow(deprecated)]
    let interval_query = match c.command {
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => Some(c.param1),
        MavCmd::MAV_CMD_REQUEST_MESSAGE if c.param1 == 244.0 => Some(c.param2),
        _ => None,
    };
    let result = match (c.command, interval_query) {
        (MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, _) => {
            let res = streams.set_interval(c.param1, c.param2, boot_us);
            if res == MavResult::MAV_RESULT_ACCEPTED {
                stats.intervals_accepted += 1;
            } else {
                stats.intervals_denied += 1;
            }
            res
        }
        (_, Some(_)) => MavResult::MAV_RESULT_ACCEPTED,
        _ => {
            stats.commands_unsupported += 1;
            MavResult::MAV_RESULT_UNSUPPORTED
        }
    };
    let ack = common::command_ack(c.command, result, from.0, from.1);
    let interval = interval_query.map(|q| {
        let iv = match streams.interval_us(q as u32) {
            None => 0,
            Some(None) => -1,
            Some(Some(us)) => us.min(i32::MAX as u64) as i32,
        };
        common::message_interval(q as u32, iv)
    });
    (ack, interval)
}

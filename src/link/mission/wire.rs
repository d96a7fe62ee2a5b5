//! Wire encoding and decoding for the mission protocol: stored [`MissionItem`]s to and from
//! `MISSION_ITEM_INT` (and the legacy float `MISSION_ITEM`), the dialect's enums for a numeric
//! command and frame, and the protocol's reply messages (ACK, REQUEST_INT, STATUSTEXT,
//! MISSION_CURRENT's state).

#![allow(deprecated)]

use mavlink::MavlinkVersion;
use mavlink::MessageData;
use mavlink::dialects::common::{
    MISSION_ACK_DATA, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MavCmd,
    MavFrame, MavMessage, MavMissionResult, MavMissionType, MavSeverity, MissionState,
    STATUSTEXT_DATA,
};

use super::{MissionItem, Peer};
use crate::autopilot::mission_exec::MissionRunState;
use crate::plan::frame;

#[cfg(test)]
mod tests;

/// `MISSION_CURRENT.mission_state` for the executor's state.
pub fn mission_state_to_wire(state: MissionRunState) -> MissionState {
    match state {
        MissionRunState::NoMission => MissionState::MISSION_STATE_NO_MISSION,
        MissionRunState::NotStarted => MissionState::MISSION_STATE_NOT_STARTED,
        MissionRunState::Active => MissionState::MISSION_STATE_ACTIVE,
        MissionRunState::Paused => MissionState::MISSION_STATE_PAUSED,
        MissionRunState::Complete => MissionState::MISSION_STATE_COMPLETE,
    }
}

/// STATUSTEXT (warning) for an item the executor skipped ([`ExecEvent::Skipped`]).
///
/// [`ExecEvent::Skipped`]: crate::autopilot::mission_exec::ExecEvent::Skipped
pub fn skipped_statustext(seq: u16, command: u16) -> MavMessage {
    statustext(
        MavSeverity::MAV_SEVERITY_WARNING,
        &format!("Mission item {seq}: cmd {command} unsupported, skipped"),
    )
}

/// `MISSION_ACK` to `to` echoing `mission_type`.
pub(super) fn ack(to: Peer, mission_type: MavMissionType, result: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: to.system_id,
        target_component: to.component_id,
        mavtype: result,
        mission_type,
        opaque_id: 0,
    })
}

/// `MISSION_REQUEST_INT(seq)` to `to`.
pub(super) fn request_int(to: Peer, seq: u16, mission_type: MavMissionType) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: to.system_id,
        target_component: to.component_id,
        mission_type,
    })
}

/// One STATUSTEXT frame: the mission's texts are written to fit its 50 bytes, even for the
/// largest numbers (tested), so none needs the link's chunking.
pub(super) fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    debug_assert!(text.len() <= crate::link::STATUSTEXT_LEN, "{text}");
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: text.into(),
        id: 0,
        chunk_seq: 0,
    })
}

/// `MISSION_ITEM_INT` carrying `item` verbatim; `None` if its command or frame is not in the
/// dialect.
pub(super) fn item_int_msg(
    to: Peer,
    seq: u16,
    mission_type: MavMissionType,
    item: &MissionItem,
) -> Option<MavMessage> {
    let (command, frame) = wire_enums(item.command, item.frame)?;
    Some(MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: item.params[0],
        param2: item.params[1],
        param3: item.params[2],
        param4: item.params[3],
        x: item.x,
        y: item.y,
        z: item.z,
        seq,
        command,
        target_system: to.system_id,
        target_component: to.component_id,
        frame,
        current: item.current,
        autocontinue: item.autocontinue,
        mission_type,
    }))
}

/// The numbers of a received `MISSION_ITEM_INT`.
pub(super) fn item_from_int(d: &MISSION_ITEM_INT_DATA) -> MissionItem {
    MissionItem {
        command: d.command as u16,
        frame: d.frame as u8,
        params: [d.param1, d.param2, d.param3, d.param4],
        x: d.x,
        y: d.y,
        z: d.z,
        autocontinue: d.autocontinue,
        current: d.current,
    }
}

/// A legacy float `MISSION_ITEM`: global-frame x/y are degrees and become deg * 1e7 (a value
/// that is not a valid coordinate becomes `i32::MAX`, which the checks reject).
pub(super) fn item_from_float(d: &MISSION_ITEM_DATA) -> MissionItem {
    let frame_id = d.frame as u8;
    let to_int = |v: f32, scale: f64, limit: f64| -> i32 {
        let v = f64::from(v);
        if v.is_finite() && v.abs() <= limit {
            (v * scale).round() as i32
        } else {
            i32::MAX
        }
    };
    let (x, y) = if frame::is_global(frame_id) {
        (to_int(d.x, 1e7, 90.0), to_int(d.y, 1e7, 180.0))
    } else {
        (
            to_int(d.x, 1.0, f64::from(i32::MAX)),
            to_int(d.y, 1.0, f64::from(i32::MAX)),
        )
    };
    MissionItem {
        command: d.command as u16,
        frame: frame_id,
        params: [d.param1, d.param2, d.param3, d.param4],
        x,
        y,
        z: d.z,
        autocontinue: d.autocontinue,
        current: d.current,
    }
}

/// Byte offsets of `command` (u16 LE) and `frame` (u8) in a MISSION_ITEM_INT payload (fields
/// ordered by size: 4 f32 params, x, y, z, seq, command, targets, frame ...).
const PAYLOAD_COMMAND_OFFSET: usize = 30;
const PAYLOAD_FRAME_OFFSET: usize = 34;

/// The dialect enums for a numeric command and frame, or `None` if either has no value in the
/// common dialect. (The generated enums only offer `FromPrimitive`, whose trait crate this
/// crate does not depend on, so the numbers go through the generated payload parser.)
pub fn wire_enums(command: u16, frame_id: u8) -> Option<(MavCmd, MavFrame)> {
    let mut payload = [0u8; 64];
    MISSION_ITEM_INT_DATA::DEFAULT.ser(MavlinkVersion::V2, &mut payload);
    payload[PAYLOAD_COMMAND_OFFSET..PAYLOAD_COMMAND_OFFSET + 2]
        .copy_from_slice(&command.to_le_bytes());
    payload[PAYLOAD_FRAME_OFFSET] = frame_id;
    let parsed = MISSION_ITEM_INT_DATA::deser(
        MavlinkVersion::V2,
        &payload[..MISSION_ITEM_INT_DATA::ENCODED_LEN],
    )
    .ok()?;
    (parsed.command as u16 == command && parsed.frame as u8 == frame_id)
        .then_some((parsed.command, parsed.frame))
}

//! The mission protocol's test scripts, shared by its test modules and the link's: the
//! peers, message builders, and an upload and a download run the way a ground station runs them.

#![allow(deprecated)]

use mavlink::dialects::common::{
    MISSION_ACK_DATA, MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA, MISSION_REQUEST_DATA,
    MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA, MISSION_SET_CURRENT_DATA, MavMessage,
    MavMissionResult, MavMissionType,
};

use super::wire::{item_from_int, item_int_msg};
use super::{MissionItem, MissionProtocol, Peer};

/// The vehicle under test.
pub(crate) const VEHICLE: Peer = Peer {
    system_id: 1,
    component_id: 1,
};
/// A ground station (MAVSDK's default ids).
pub(crate) const GCS: Peer = Peer {
    system_id: 245,
    component_id: 190,
};
/// Another ground station (QGC's ids).
pub(crate) const QGC: Peer = Peer {
    system_id: 255,
    component_id: 190,
};
pub(crate) const T_MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

pub(crate) fn item_msg(seq: u16, item: &MissionItem, ty: MavMissionType) -> MavMessage {
    item_int_msg(VEHICLE, seq, ty, item).expect("test items are in the dialect")
}

pub(crate) fn count_msg(n: u16, ty: MavMissionType) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        mission_type: ty,
        opaque_id: 0,
    })
}

pub(crate) fn requested(out: &[MavMessage]) -> Vec<u16> {
    out.iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
            _ => None,
        })
        .collect()
}

pub(crate) fn acks(out: &[MavMessage]) -> Vec<(MavMissionResult, MavMissionType, u8)> {
    out.iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_ACK(a) => Some((a.mavtype, a.mission_type, a.target_system)),
            _ => None,
        })
        .collect()
}

/// Upload `items` with no losses, returning everything the vehicle sent.
pub(crate) fn upload(
    p: &mut MissionProtocol,
    t0: u64,
    from: Peer,
    items: &[MissionItem],
    ty: MavMissionType,
) -> Vec<MavMessage> {
    let mut out = Vec::new();
    p.handle(t0, from, &count_msg(items.len() as u16, ty), &mut out);
    for (i, it) in items.iter().enumerate() {
        p.handle(
            t0 + 1_000 * (i as u64 + 1),
            from,
            &item_msg(i as u16, it, ty),
            &mut out,
        );
    }
    out
}

/// Download everything the way MAVSDK does; requests by INT or legacy REQUEST.
pub(crate) fn download(
    p: &mut MissionProtocol,
    from: Peer,
    ty: MavMissionType,
    legacy: bool,
) -> Vec<MissionItem> {
    let mut out = Vec::new();
    p.handle(0, from, &request_list_msg(ty), &mut out);
    let MavMessage::MISSION_COUNT(c) = &out[0] else {
        panic!("expected MISSION_COUNT, got {out:?}")
    };
    assert_eq!(
        (c.mission_type, c.target_system, c.target_component),
        (ty, from.system_id, from.component_id)
    );
    let n = c.count;
    let mut items = Vec::new();
    for seq in 0..n {
        out.clear();
        let req = if legacy {
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: 1,
                target_component: 1,
                mission_type: ty,
            })
        } else {
            request_int_msg(seq, ty)
        };
        p.handle(0, from, &req, &mut out);
        assert_eq!(out.len(), 1);
        let MavMessage::MISSION_ITEM_INT(d) = &out[0] else {
            panic!("expected MISSION_ITEM_INT, got {out:?}")
        };
        assert_eq!(
            (d.seq, d.mission_type, d.target_system),
            (seq, ty, from.system_id)
        );
        items.push(item_from_int(d));
    }
    p.handle(
        0,
        from,
        &ack_msg(MavMissionResult::MAV_MISSION_ACCEPTED, ty),
        &mut out,
    );
    items
}

/// `MISSION_ACK(result)` for list `ty`, to the vehicle.
pub(crate) fn ack_msg(result: MavMissionResult, ty: MavMissionType) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        mavtype: result,
        mission_type: ty,
        opaque_id: 0,
    })
}

/// `MISSION_REQUEST_INT(seq)` for list `ty`, to the vehicle.
pub(crate) fn request_int_msg(seq: u16, ty: MavMissionType) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: 1,
        target_component: 1,
        mission_type: ty,
    })
}

/// `MISSION_REQUEST_LIST` for list `ty`, to the vehicle.
pub(crate) fn request_list_msg(ty: MavMissionType) -> MavMessage {
    MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: ty,
    })
}

/// `MISSION_CLEAR_ALL` for list `ty`, to the vehicle.
pub(crate) fn clear_msg(ty: MavMissionType) -> MavMessage {
    MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: ty,
    })
}

/// `MISSION_SET_CURRENT(seq)`, to the vehicle.
pub(crate) fn set_current_msg(seq: u16) -> MavMessage {
    MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
        seq,
        target_system: 1,
        target_component: 1,
    })
}

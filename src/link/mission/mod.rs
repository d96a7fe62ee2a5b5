//! The MAVLink mission protocol, vehicle side, as a sans-IO state machine (`docs/mavlink.md`
//! section 5; mavlink.io "Mission Protocol").
//!
//! It owns the stored plans (mission, fence and rally: mission types 0, 1, 2, each up to
//! [`MAX_ITEMS`] items), the upload transfer state, and the mirror of the executor's current seq
//! and mission state that `MISSION_CURRENT` reports. It takes decoded messages plus the sender
//! and pushes the replies onto an output `Vec<MavMessage>`; [`MissionProtocol::poll`] resends
//! upload requests and abandons stalled uploads. Time is passed in as **simulation time in
//! microseconds** (`now_us`, the `SimTime` count), never read from a clock. It never touches
//! sockets, tokio, the vehicle or the executor: the autopilot reads [`MissionProtocol::mission`],
//! [`MissionProtocol::take_events`] and reports progress back with
//! [`MissionProtocol::set_execution`].
//!
//! Behaviour (PX4 conventions):
//! - Upload: `MISSION_COUNT` -> `MISSION_REQUEST_INT(0..n-1)` -> `MISSION_ACK`. Items are staged
//!   and replace the stored list only after the last one arrives (an aborted upload leaves the
//!   old plan). A missing item is re-requested every [`ITEM_TIMEOUT_US`]; after [`MAX_RETRIES`]
//!   resends the upload is abandoned with `MAV_MISSION_OPERATION_CANCELLED`. Out-of-sequence
//!   and duplicated items are dropped and the expected one re-requested; an item with
//!   `seq >= count` ends the upload with `MAV_MISSION_INVALID_SEQUENCE`. Count 0 clears.
//! - Download: `MISSION_REQUEST_LIST` -> `MISSION_COUNT`; every `MISSION_REQUEST_INT` and legacy
//!   `MISSION_REQUEST` is answered with `MISSION_ITEM_INT` from the stored list (stateless, so
//!   several ground stations may download at once); a seq past the end gets
//!   `MAV_MISSION_INVALID_SEQUENCE`.
//! - `MISSION_WRITE_PARTIAL_LIST` / `MISSION_REQUEST_PARTIAL_LIST` get `MAV_MISSION_UNSUPPORTED`.
//! - `mission_type` is echoed in every reply. Type 255 (ALL) is only valid in
//!   `MISSION_CLEAR_ALL`; elsewhere it is answered with `MAV_MISSION_ERROR`.
//! - While one peer uploads, a transfer-starting message from another peer is answered with
//!   `MAV_MISSION_DENIED`; the same peer starting over restarts.
//! - Opaque ids are not supported (always 0), so ground stations never skip a download because
//!   of an id cached from an earlier run.

// The legacy MISSION_ITEM / MISSION_REQUEST / MISSION_SET_CURRENT messages are deprecated in the
// dialect but the spec still requires a vehicle to answer them (MAVSDK and QGC use
// MISSION_SET_CURRENT).
#![allow(deprecated)]

mod validate;
mod wire;

#[cfg(test)]
mod tests;
#[cfg(test)]
pub(crate) mod testutil;

use mavlink::dialects::common::{
    MISSION_COUNT_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_REACHED_DATA, MavMessage,
    MavMissionResult, MavMissionType, MavResult, MavSeverity, MissionState,
};

pub use crate::plan::MissionItem;
pub use validate::validate_item;
use wire::{ack, item_from_float, item_from_int, item_int_msg, request_int, statustext};
pub use wire::{mission_state_to_wire, skipped_statustext, wire_enums};

/// Largest plan accepted per mission type; a bigger `MISSION_COUNT` gets `MAV_MISSION_NO_SPACE`.
pub const MAX_ITEMS: usize = 1000;
/// Resend interval for `MISSION_REQUEST_INT` while waiting for an item (spec: 250 ms).
pub const ITEM_TIMEOUT_US: u64 = 250_000;
/// Resends of one request before the upload is abandoned (spec: 5).
pub const MAX_RETRIES: u8 = 5;
/// How long after a completed upload a repeated last item is answered with the ACK again
/// (the ground station's resend when our ACK was lost); the spec's default timeout.
pub const REACK_WINDOW_US: u64 = 1_500_000;

/// Who sent a message (MAVLink header sysid/compid).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Peer {
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
}

/// The three stored plan types (MAV_MISSION_TYPE 0, 1, 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MissionType {
    /// Flight plan (0).
    Mission,
    /// Geofence (1).
    Fence,
    /// Rally points (2).
    Rally,
}

impl MissionType {
    /// From the wire; `None` for ALL (255).
    pub fn from_wire(t: MavMissionType) -> Option<MissionType> {
        match t {
            MavMissionType::MAV_MISSION_TYPE_MISSION => Some(MissionType::Mission),
            MavMissionType::MAV_MISSION_TYPE_FENCE => Some(MissionType::Fence),
            MavMissionType::MAV_MISSION_TYPE_RALLY => Some(MissionType::Rally),
            MavMissionType::MAV_MISSION_TYPE_ALL => None,
        }
    }

    /// To the wire.
    pub fn to_wire(self) -> MavMissionType {
        match self {
            MissionType::Mission => MavMissionType::MAV_MISSION_TYPE_MISSION,
            MissionType::Fence => MavMissionType::MAV_MISSION_TYPE_FENCE,
            MissionType::Rally => MavMissionType::MAV_MISSION_TYPE_RALLY,
        }
    }

    fn index(self) -> usize {
        match self {
            MissionType::Mission => 0,
            MissionType::Fence => 1,
            MissionType::Rally => 2,
        }
    }

    const ALL: [MissionType; 3] = [MissionType::Mission, MissionType::Fence, MissionType::Rally];
}

/// What changed, for the autopilot (drained with [`MissionProtocol::take_events`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MissionEvent {
    /// An upload completed and replaced the stored list (count >= 1).
    Replaced {
        /// Which list.
        mission_type: MissionType,
        /// New item count.
        count: u16,
    },
    /// A list was cleared (MISSION_CLEAR_ALL, or an upload of count 0).
    Cleared {
        /// Which list.
        mission_type: MissionType,
    },
    /// The ground station set the current item (MISSION_SET_CURRENT or DO_SET_MISSION_CURRENT).
    SetCurrent {
        /// New current seq (already validated `< count`).
        seq: u16,
        /// DO_SET_MISSION_CURRENT param2 = 1: reset DO_JUMP counters (and COMPLETE -> resumable).
        reset_jumps: bool,
    },
    /// An upload ended without replacing anything (error, cancel or timeout).
    UploadFailed {
        /// Which list.
        mission_type: MissionType,
        /// Result sent (or received, for a cancel by the ground station).
        result: MavMissionResult,
    },
}

/// Why a preloaded plan was refused (items checked exactly like an upload).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PreloadError {
    /// More than [`MAX_ITEMS`].
    #[error("{count} items, at most {max} are stored per mission type")]
    TooManyItems {
        /// Items given.
        count: usize,
        /// [`MAX_ITEMS`].
        max: usize,
    },
    /// An item fails the upload checks.
    #[error("item {index} (command {command}, frame {frame}): {result:?}")]
    Invalid {
        /// Seq.
        index: usize,
        /// Its command.
        command: u16,
        /// Its frame.
        frame: u8,
        /// What an upload would have answered.
        result: MavMissionResult,
    },
    /// The item's command or frame has no value in the MAVLink common dialect, so it could
    /// not be downloaded.
    #[error("item {index}: command {command} / frame {frame} is not in the MAVLink common dialect")]
    NotInDialect {
        /// Seq.
        index: usize,
        /// Its command.
        command: u16,
        /// Its frame.
        frame: u8,
    },
}

/// An upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    peer: Peer,
    mission_type: MissionType,
    count: u16,
    items: Vec<MissionItem>,
    /// When the outstanding request is resent.
    deadline_us: u64,
    retries: u8,
}

impl Upload {
    fn next_seq(&self) -> u16 {
        // items.len() < count <= MAX_ITEMS < u16::MAX.
        self.items.len() as u16
    }
}

/// The last completed upload, to re-ACK a repeated last item.
#[derive(Debug, Clone, Copy)]
struct Completed {
    peer: Peer,
    mission_type: MissionType,
    last_seq: u16,
    at_us: u64,
}

/// Upload state, for diagnostics and tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransferState {
    /// No upload in progress.
    Idle,
    /// Receiving a plan.
    Uploading {
        /// From whom.
        peer: Peer,
        /// Which list.
        mission_type: MissionType,
        /// Items announced.
        count: u16,
        /// Next seq requested.
        next_seq: u16,
    },
}

/// The vehicle side of the mission protocol. See the module docs.
#[derive(Debug, Clone)]
pub struct MissionProtocol {
    own: Peer,
    lists: [Vec<MissionItem>; 3],
    upload: Option<Upload>,
    completed: Option<Completed>,
    generation: u32,
    current_seq: u16,
    state: MissionState,
    mission_mode: u8,
    events: Vec<MissionEvent>,
}

impl MissionProtocol {
    /// A protocol handler for the vehicle `own` (messages targeted at another system or
    /// component are ignored; target 0 means broadcast).
    pub fn new(own: Peer) -> MissionProtocol {
        MissionProtocol {
            own,
            lists: [Vec::new(), Vec::new(), Vec::new()],
            upload: None,
            completed: None,
            generation: 0,
            current_seq: 0,
            state: MissionState::MISSION_STATE_NO_MISSION,
            mission_mode: 0,
            events: Vec::new(),
        }
    }

    /// The stored flight plan (mission type 0).
    pub fn mission(&self) -> &[MissionItem] {
        &self.lists[0]
    }

    /// A stored list.
    pub fn items(&self, mission_type: MissionType) -> &[MissionItem] {
        &self.lists[mission_type.index()]
    }

    /// Incremented whenever any stored list is replaced or cleared.
    pub fn generation(&self) -> u32 {
        self.generation
    }

    /// The current seq as last set by a ground station or reported by [`Self::set_execution`].
    pub fn current_seq(&self) -> u16 {
        self.current_seq
    }

    /// Upload state.
    pub fn transfer_state(&self) -> TransferState {
        match &self.upload {
            None => TransferState::Idle,
            Some(u) => TransferState::Uploading {
                peer: u.peer,
                mission_type: u.mission_type,
                count: u.count,
                next_seq: u.next_seq(),
            },
        }
    }

    /// Events since the last call (upload completed, cleared, set current, upload failed).
    pub fn take_events(&mut self) -> Vec<MissionEvent> {
        std::mem::take(&mut self.events)
    }

    /// Replace a stored list without a transfer (`--mission FILE`, a scenario's plan). Items are
    /// checked as an upload would check them. Emits [`MissionEvent::Replaced`]/`Cleared`.
    pub fn preload(
        &mut self,
        mission_type: MissionType,
        items: Vec<MissionItem>,
    ) -> Result<(), PreloadError> {
        if items.len() > MAX_ITEMS {
            return Err(PreloadError::TooManyItems {
                count: items.len(),
                max: MAX_ITEMS,
            });
        }
        let count = items.len() as u16;
        for (index, item) in items.iter().enumerate() {
            validate_item(item, index as u16, count, mission_type).map_err(|result| {
                PreloadError::Invalid {
                    index,
                    command: item.command,
                    frame: item.frame,
                    result,
                }
            })?;
            if wire_enums(item.command, item.frame).is_none() {
                return Err(PreloadError::NotInDialect {
                    index,
                    command: item.command,
                    frame: item.frame,
                });
            }
        }
        self.commit(mission_type, items);
        Ok(())
    }

    /// Report the executor's progress. Returns true when seq or state changed, in which case a
    /// `MISSION_CURRENT` was pushed onto `out` (the spec wants one on every change; the 1 Hz
    /// stream uses [`Self::mission_current`]). `mission_mode`: 0 unknown, 1 in mission mode,
    /// 2 suspended (not in mission mode).
    ///
    /// A report made while a new plan or a set-current is still waiting in
    /// [`Self::take_events`] is ignored: the executor has not heard of it yet, so its progress
    /// is the old plan's, and taking it would announce the old seq (or state) between the new
    /// one and the executor's confirmation (MISSION_CURRENT 0, 6, 0, 6 after a set-current).
    pub fn set_execution(
        &mut self,
        current_seq: u16,
        state: MissionState,
        mission_mode: u8,
        out: &mut Vec<MavMessage>,
    ) -> bool {
        if self.executor_behind() {
            return false;
        }
        let state = if self.lists[0].is_empty() {
            MissionState::MISSION_STATE_NO_MISSION
        } else {
            state
        };
        let changed = current_seq != self.current_seq
            || state != self.state
            || mission_mode != self.mission_mode;
        self.current_seq = current_seq;
        self.state = state;
        self.mission_mode = mission_mode;
        if changed {
            out.push(self.mission_current());
        }
        changed
    }

    /// `MISSION_CURRENT` for the 1 Hz stream: seq, total (`u16::MAX` when there is no mission),
    /// mission_state, mission_mode; opaque ids 0 (unsupported).
    pub fn mission_current(&self) -> MavMessage {
        let total = self.lists[0].len();
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.current_seq,
            total: if total == 0 { u16::MAX } else { total as u16 },
            mission_state: self.state,
            mission_mode: self.mission_mode,
            mission_id: 0,
            fence_id: 0,
            rally_points_id: 0,
        })
    }

    /// `MISSION_ITEM_REACHED(seq)`, for the link to broadcast on each arrival.
    pub fn item_reached(seq: u16) -> MavMessage {
        MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq })
    }

    /// `MAV_CMD_DO_SET_MISSION_CURRENT` (224), called by the command handler with the command's
    /// param1 (seq; -1 or NaN = keep) and param2 (reset: 0/1, NaN = 0). Returns the COMMAND_ACK
    /// result: ACCEPTED (and a `MISSION_CURRENT` pushed onto `out`), FAILED for a seq out of
    /// range or no mission (as the spec says), DENIED for malformed params.
    pub fn command_set_current(
        &mut self,
        param1: f32,
        param2: f32,
        out: &mut Vec<MavMessage>,
    ) -> MavResult {
        let reset_jumps = if param2.is_nan() || param2 == 0.0 {
            false
        } else if param2 == 1.0 {
            true
        } else {
            return MavResult::MAV_RESULT_DENIED;
        };
        let count = self.lists[0].len();
        if count == 0 {
            return MavResult::MAV_RESULT_FAILED;
        }
        let seq = if param1.is_nan() || param1 == -1.0 {
            self.current_seq
        } else if param1.fract() != 0.0 || param1 < 0.0 || !param1.is_finite() {
            return MavResult::MAV_RESULT_DENIED;
        } else if f64::from(param1) >= count as f64 {
            return MavResult::MAV_RESULT_FAILED;
        } else {
            param1 as u16
        };
        self.current_seq = seq;
        self.events
            .push(MissionEvent::SetCurrent { seq, reset_jumps });
        out.push(self.mission_current());
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// Handle one decoded message from `from`. Replies are pushed onto `out`. Returns whether it
    /// was a mission-protocol message (consumed here, even if ignored as not addressed to us).
    pub fn handle(
        &mut self,
        now_us: u64,
        from: Peer,
        msg: &MavMessage,
        out: &mut Vec<MavMessage>,
    ) -> bool {
        self.expire_completed(now_us);
        match msg {
            MavMessage::MISSION_COUNT(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    self.on_count(now_us, from, d.count, d.mission_type, out);
                }
            }
            MavMessage::MISSION_ITEM_INT(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    self.on_item(now_us, from, d.seq, d.mission_type, item_from_int(d), out);
                }
            }
            MavMessage::MISSION_ITEM(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    self.on_item(now_us, from, d.seq, d.mission_type, item_from_float(d), out);
                }
            }
            MavMessage::MISSION_REQUEST_LIST(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    self.on_request_list(from, d.mission_type, out);
                }
            }
            MavMessage::MISSION_REQUEST_INT(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    self.on_request(from, d.seq, d.mission_type, out);
                }
            }
            MavMessage::MISSION_REQUEST(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    self.on_request(from, d.seq, d.mission_type, out);
                }
            }
            MavMessage::MISSION_ACK(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    self.on_ack(from, d.mission_type, d.mavtype);
                }
            }
            MavMessage::MISSION_CLEAR_ALL(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    self.on_clear(from, d.mission_type, out);
                }
            }
            MavMessage::MISSION_SET_CURRENT(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    self.on_set_current(d.seq, out);
                }
            }
            // Partial transfers are not part of the standard service (PX4 does not offer them):
            // answer rather than leave the sender retrying.
            MavMessage::MISSION_WRITE_PARTIAL_LIST(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    out.push(ack(
                        from,
                        d.mission_type,
                        MavMissionResult::MAV_MISSION_UNSUPPORTED,
                    ));
                }
            }
            MavMessage::MISSION_REQUEST_PARTIAL_LIST(d) => {
                if self.for_us(d.target_system, d.target_component) {
                    out.push(ack(
                        from,
                        d.mission_type,
                        MavMissionResult::MAV_MISSION_UNSUPPORTED,
                    ));
                }
            }
            _ => return false,
        }
        true
    }

    /// Resend the outstanding upload request when due, or abandon the upload after
    /// [`MAX_RETRIES`] resends (`MAV_MISSION_OPERATION_CANCELLED` to the uploader, state idle,
    /// stored plan unchanged).
    pub fn poll(&mut self, now_us: u64, out: &mut Vec<MavMessage>) {
        self.expire_completed(now_us);
        let Some(up) = self.upload.as_mut() else {
            return;
        };
        if now_us < up.deadline_us {
            return;
        }
        if up.retries < MAX_RETRIES {
            up.retries += 1;
            up.deadline_us = now_us.saturating_add(ITEM_TIMEOUT_US);
            out.push(request_int(
                up.peer,
                up.next_seq(),
                up.mission_type.to_wire(),
            ));
        } else {
            let (peer, ty) = (up.peer, up.mission_type);
            self.fail_upload(
                peer,
                ty,
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                out,
            );
        }
    }

    /// A change the executor must apply first (a new flight plan, a set-current) is waiting in
    /// the events.
    fn executor_behind(&self) -> bool {
        self.events.iter().any(|e| match e {
            MissionEvent::Replaced { mission_type, .. }
            | MissionEvent::Cleared { mission_type } => *mission_type == MissionType::Mission,
            MissionEvent::SetCurrent { .. } => true,
            MissionEvent::UploadFailed { .. } => false,
        })
    }

    fn for_us(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.own.system_id)
            && (target_component == 0 || target_component == self.own.component_id)
    }

    fn expire_completed(&mut self, now_us: u64) {
        if let Some(c) = self.completed
            && now_us.saturating_sub(c.at_us) > REACK_WINDOW_US
        {
            self.completed = None;
        }
    }

    /// Another peer's upload is in progress.
    fn busy_for(&self, from: Peer) -> bool {
        self.upload.as_ref().is_some_and(|u| u.peer != from)
    }

    /// The list a transfer from `from` may start on: none (answered ERROR) for an unknown
    /// mission type, none (answered DENIED) while another peer is uploading.
    fn admit(
        &self,
        from: Peer,
        wire_type: MavMissionType,
        out: &mut Vec<MavMessage>,
    ) -> Option<MissionType> {
        let Some(mission_type) = MissionType::from_wire(wire_type) else {
            out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_ERROR));
            return None;
        };
        if self.busy_for(from) {
            out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_DENIED));
            return None;
        }
        Some(mission_type)
    }

    fn commit(&mut self, mission_type: MissionType, items: Vec<MissionItem>) {
        let count = items.len() as u16;
        if mission_type == MissionType::Mission {
            self.current_seq = items.iter().position(|i| i.current != 0).unwrap_or(0) as u16;
            self.state = if count == 0 {
                MissionState::MISSION_STATE_NO_MISSION
            } else {
                MissionState::MISSION_STATE_NOT_STARTED
            };
        }
        self.lists[mission_type.index()] = items;
        self.generation = self.generation.wrapping_add(1);
        self.events.push(if count == 0 {
            MissionEvent::Cleared { mission_type }
        } else {
            MissionEvent::Replaced {
                mission_type,
                count,
            }
        });
    }

    fn fail_upload(
        &mut self,
        peer: Peer,
        mission_type: MissionType,
        result: MavMissionResult,
        out: &mut Vec<MavMessage>,
    ) {
        self.upload = None;
        out.push(ack(peer, mission_type.to_wire(), result));
        self.events.push(MissionEvent::UploadFailed {
            mission_type,
            result,
        });
    }

    fn on_count(
        &mut self,
        now_us: u64,
        from: Peer,
        count: u16,
        wire_type: MavMissionType,
        out: &mut Vec<MavMessage>,
    ) {
        let Some(mission_type) = self.admit(from, wire_type, out) else {
            return;
        };
        self.completed = None;
        // A repeated COUNT before any item arrived (our first request was lost): just re-request.
        if let Some(up) = self.upload.as_mut()
            && up.mission_type == mission_type
            && up.count == count
            && up.items.is_empty()
        {
            up.deadline_us = now_us.saturating_add(ITEM_TIMEOUT_US);
            up.retries = 0;
            out.push(request_int(from, 0, wire_type));
            return;
        }
        // The same peer starting over replaces its own unfinished upload.
        self.upload = None;
        if count == 0 {
            self.commit(mission_type, Vec::new());
            out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_ACCEPTED));
            return;
        }
        if usize::from(count) > MAX_ITEMS {
            out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_NO_SPACE));
            self.events.push(MissionEvent::UploadFailed {
                mission_type,
                result: MavMissionResult::MAV_MISSION_NO_SPACE,
            });
            return;
        }
        self.upload = Some(Upload {
            peer: from,
            mission_type,
            count,
            items: Vec::with_capacity(usize::from(count)),
            deadline_us: now_us.saturating_add(ITEM_TIMEOUT_US),
            retries: 0,
        });
        out.push(request_int(from, 0, wire_type));
    }

    fn on_item(
        &mut self,
        now_us: u64,
        from: Peer,
        seq: u16,
        wire_type: MavMissionType,
        item: MissionItem,
        out: &mut Vec<MavMessage>,
    ) {
        let Some(up) = self.upload.as_mut() else {
            // Our final ACK was lost and the ground station resent its last item: ACK again.
            let reack = self.completed.is_some_and(|c| {
                c.peer == from && c.mission_type.to_wire() == wire_type && c.last_seq == seq
            });
            let result = if reack {
                MavMissionResult::MAV_MISSION_ACCEPTED
            } else {
                MavMissionResult::MAV_MISSION_ERROR
            };
            out.push(ack(from, wire_type, result));
            return;
        };
        if up.peer != from {
            out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_DENIED));
            return;
        }
        if up.mission_type.to_wire() != wire_type {
            // An item of another list: not part of this transfer, drop it.
            return;
        }
        let next = up.next_seq();
        if seq >= up.count {
            let ty = up.mission_type;
            self.fail_upload(
                from,
                ty,
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                out,
            );
            return;
        }
        if seq != next {
            // Duplicate or ahead of sequence: drop it and re-request the one we need (spec).
            up.deadline_us = now_us.saturating_add(ITEM_TIMEOUT_US);
            out.push(request_int(from, next, wire_type));
            return;
        }
        if let Err(result) = validate_item(&item, seq, up.count, up.mission_type) {
            let ty = up.mission_type;
            self.fail_upload(from, ty, result, out);
            return;
        }
        up.items.push(item);
        up.retries = 0;
        up.deadline_us = now_us.saturating_add(ITEM_TIMEOUT_US);
        if up.items.len() == usize::from(up.count) {
            let Some(done) = self.upload.take() else {
                return;
            };
            self.completed = Some(Completed {
                peer: from,
                mission_type: done.mission_type,
                last_seq: seq,
                at_us: now_us,
            });
            self.commit(done.mission_type, done.items);
            out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_ACCEPTED));
        } else {
            out.push(request_int(from, next + 1, wire_type));
        }
    }

    fn on_request_list(
        &mut self,
        from: Peer,
        wire_type: MavMissionType,
        out: &mut Vec<MavMessage>,
    ) {
        let Some(mission_type) = self.admit(from, wire_type, out) else {
            return;
        };
        if let Some(up) = self.upload.take() {
            // The uploader gave up and now reads back: its upload is over.
            self.events.push(MissionEvent::UploadFailed {
                mission_type: up.mission_type,
                result: MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
            });
        }
        out.push(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: self.lists[mission_type.index()].len() as u16,
            target_system: from.system_id,
            target_component: from.component_id,
            mission_type: wire_type,
            opaque_id: 0,
        }));
    }

    fn on_request(
        &mut self,
        from: Peer,
        seq: u16,
        wire_type: MavMissionType,
        out: &mut Vec<MavMessage>,
    ) {
        let Some(mission_type) = MissionType::from_wire(wire_type) else {
            out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_ERROR));
            return;
        };
        let msg = self.lists[mission_type.index()]
            .get(usize::from(seq))
            .and_then(|item| item_int_msg(from, seq, wire_type, item));
        match msg {
            Some(m) => out.push(m),
            None if usize::from(seq) < self.lists[mission_type.index()].len() => {
                // Unreachable for checked items (preload and upload check the dialect).
                out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_ERROR));
            }
            None => out.push(ack(
                from,
                wire_type,
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
            )),
        }
    }

    fn on_ack(&mut self, from: Peer, wire_type: MavMissionType, result: MavMissionResult) {
        // A download's final ACK needs nothing (downloads are stateless). An ACK from the
        // uploader (usually OPERATION_CANCELLED) ends its upload.
        if let Some(up) = &self.upload
            && up.peer == from
            && up.mission_type.to_wire() == wire_type
        {
            let ty = up.mission_type;
            self.upload = None;
            self.events.push(MissionEvent::UploadFailed {
                mission_type: ty,
                result,
            });
        }
    }

    fn on_clear(&mut self, from: Peer, wire_type: MavMissionType, out: &mut Vec<MavMessage>) {
        if self.busy_for(from) {
            out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_DENIED));
            return;
        }
        self.upload = None;
        self.completed = None;
        match MissionType::from_wire(wire_type) {
            Some(t) => self.commit(t, Vec::new()),
            None => {
                for t in MissionType::ALL {
                    self.commit(t, Vec::new());
                }
            }
        }
        out.push(ack(from, wire_type, MavMissionResult::MAV_MISSION_ACCEPTED));
    }

    fn on_set_current(&mut self, seq: u16, out: &mut Vec<MavMessage>) {
        let count = self.lists[0].len();
        if usize::from(seq) < count {
            self.current_seq = seq;
            self.events.push(MissionEvent::SetCurrent {
                seq,
                reset_jumps: false,
            });
            out.push(self.mission_current());
        } else {
            out.push(statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("Set current: no item {seq}, mission has {count}"),
            ));
        }
    }
}

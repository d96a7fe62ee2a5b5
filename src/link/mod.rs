//! MAVLink, sans-IO: one [`Link`] per UDP peer turns datagrams into vehicle commands, parameter
//! and protocol replies, and turns the vehicle's status into telemetry streams at PX4 SITL rates.
//!
//! Owns the protocol state of one link (stream intervals, parameter list progress, the last
//! command for duplicate detection, the outgoing sequence). Never touches sockets, tokio or the
//! clock: time is passed in and frames to send are appended to an [`Outbox`]. It reaches the
//! vehicle only through [`VehicleApi`]. This folder is the only place that imports `mavlink`.

pub mod codec;
pub mod ftp;
pub mod guard;
pub mod logs;
pub mod mission;
pub mod peers;
pub mod signing;
pub mod telemetry;
pub mod tlog;

use mavlink::Message as _;
use mavlink::dialects::common::*;
use mavlink::types::CharArray;
use nalgebra::Vector3;

use crate::autopilot::command::{
    AltitudeRef, AttitudeSetpoint, FollowTargetReport, GlobalTarget, OffboardFrame,
    OffboardSetpoint, SpeedKind,
};
use crate::autopilot::manual::Sticks;
use crate::autopilot::mission_exec::{ExecEvent, MissionRunState};
use crate::autopilot::params::ParamError;
use crate::autopilot::{
    CommandOutcome, CommandResult, Param, ParamKind, ParamTable, ParamValue, Severity,
    VehicleCommand,
};
use codec::{Body, Encoder, Frame, RawCommand};
use logs::LogSource;
use mission::{MissionProtocol, Peer, TransferState};
pub use telemetry::{LinkKind, VehicleStatus};

/// Our component id (MAV_COMP_ID_AUTOPILOT1).
pub const COMPONENT_ID: u8 = 1;
/// Parameters sent per [`Link::poll`] while answering PARAM_REQUEST_LIST (one poll per tick).
const PARAMS_PER_POLL: usize = 2;
/// A command identical to the sender's previous one within this time is a resend (µs).
const DUPLICATE_WINDOW_US: u64 = 3_000_000;
/// Changed parameters are sent on every link this long (vehicle time) after the change, as PX4
/// does (5 ms after its parameter-update notification). MAVSDK's parameter subscriptions (the
/// Failure plugin's SYS_FAILURE_EN) fire on this PARAM_VALUE: the immediate echo of a PARAM_SET is
/// taken as the reply to the set and does not reach them.
const PARAM_BROADCAST_DELAY_US: u64 = 5_000;

/// MAV_CMD ids handled here.
mod cmd {
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    pub const NAV_LAND: u16 = 21;
    pub const NAV_TAKEOFF: u16 = 22;
    pub const DO_SET_MODE: u16 = 176;
    pub const DO_CHANGE_SPEED: u16 = 178;
    pub const DO_REPOSITION: u16 = 192;
    pub const MISSION_START: u16 = 300;
    pub const DO_SET_MISSION_CURRENT: u16 = 224;
    pub const COMPONENT_ARM_DISARM: u16 = 400;
    pub const GET_HOME_POSITION: u16 = 410;
    pub const REQUEST_PROTOCOL_VERSION: u16 = 519;
    pub const INJECT_FAILURE: u16 = 420;
    pub const SET_MESSAGE_INTERVAL: u16 = 511;
    pub const REQUEST_MESSAGE: u16 = 512;
    pub const REQUEST_AUTOPILOT_CAPABILITIES: u16 = 520;
    pub const DO_SET_ACTUATOR: u16 = 187;
    pub const DO_ORBIT: u16 = 34;
}

/// What the link needs from the vehicle.
pub trait VehicleApi {
    /// Apply a command now.
    fn command(&mut self, cmd: VehicleCommand) -> CommandOutcome;
    /// The parameter table.
    fn params(&self) -> &ParamTable;
    /// Write a parameter (and apply it).
    fn set_param(&mut self, p: Param, value: f64) -> Result<ParamValue, ParamError>;
    /// The current status, for telemetry.
    fn status(&self) -> &VehicleStatus;
    /// The mission protocol (stored plans and transfers; one per vehicle).
    fn mission(&self) -> &MissionProtocol;
    /// The mission protocol, to hand it messages.
    fn mission_mut(&mut self) -> &mut MissionProtocol;
    /// Mission execution: current seq, run state, Mission mode active.
    fn mission_progress(&self) -> (u16, MissionRunState, bool);
    /// The logs the log protocol serves (none by default).
    fn logs(&mut self) -> Option<&mut dyn LogSource> {
        None
    }
}

/// The FTP server's view of the vehicle.
struct FtpApi<'a>(&'a mut dyn VehicleApi);

impl ftp::FtpVehicle for FtpApi<'_> {
    fn params(&self) -> &ParamTable {
        self.0.params()
    }
    fn set_param(&mut self, p: Param, value: f64) -> bool {
        self.0.set_param(p, value).is_ok()
    }
}

/// Mission messages every link sends: MISSION_CURRENT on a change, MISSION_ITEM_REACHED,
/// STATUSTEXT for skipped items. Reused tick after tick.
#[derive(Debug, Default)]
pub struct MissionBroadcast {
    msgs: Vec<MavMessage>,
}

impl MissionBroadcast {
    /// Collect what is new: the mission execution `events` taken from the vehicle since the
    /// last call (its event outbox), then the execution state; true when there is something to
    /// send.
    pub fn collect(
        &mut self,
        api: &mut dyn VehicleApi,
        events: impl IntoIterator<Item = ExecEvent>,
    ) -> bool {
        self.msgs.clear();
        mission_updates(api, events, &mut self.msgs);
        !self.msgs.is_empty()
    }

    /// Send the collected messages on `link`.
    pub fn send(&self, link: &mut Link, out: &mut Outbox) {
        for m in &self.msgs {
            link.send(m, out);
        }
    }
}

/// Bring the mission protocol's mirror of the execution up to date and collect what every link
/// should send.
///
/// MISSION_ITEM_REACHED goes before the MISSION_CURRENT that moves past the item, as PX4 sends
/// them: MAVSDK sets its progress to `reached + 1` on a REACHED, so the other order makes its
/// progress step back when a tick passes more than one item (a skipped DO_* item).
fn mission_updates(
    api: &mut dyn VehicleApi,
    events: impl IntoIterator<Item = ExecEvent>,
    out: &mut Vec<MavMessage>,
) {
    for e in events {
        match e {
            ExecEvent::Reached(seq) => out.push(MissionProtocol::item_reached(seq)),
            ExecEvent::Skipped { seq, command } => {
                out.push(mission::skipped_statustext(seq, command))
            }
            ExecEvent::CurrentChanged(_) | ExecEvent::Completed(_) | ExecEvent::SetActuator(_) => {}
        }
    }
    let (seq, state, in_mission) = api.mission_progress();
    let mode = if in_mission { 1 } else { 2 };
    api.mission_mut()
        .set_execution(seq, mission::mission_state_to_wire(state), mode, out);
}

/// Frames to send (each its own datagram), inbound frames to log, and what other links should
/// repeat (parameter changes, STATUSTEXTs). Allocated once and reused.
#[derive(Debug, Default)]
pub struct Outbox {
    tx: Vec<u8>,
    tx_frames: Vec<(usize, usize)>,
    rx: Vec<u8>,
    rx_frames: Vec<(usize, usize)>,
    /// Parameters changed by a PARAM_SET on this link.
    pub params_changed: Vec<Param>,
    /// Texts of the STATUSTEXTs this link sent that every other link should send too.
    shared_text: Vec<u8>,
    shared_texts: Vec<(Severity, usize, usize)>,
}

impl Outbox {
    /// Empty, with room for a busy tick.
    pub fn new() -> Self {
        Outbox {
            tx: Vec::with_capacity(16 * 1024),
            tx_frames: Vec::with_capacity(128),
            rx: Vec::with_capacity(4 * 1024),
            rx_frames: Vec::with_capacity(32),
            params_changed: Vec::with_capacity(8),
            shared_text: Vec::with_capacity(1024),
            shared_texts: Vec::with_capacity(8),
        }
    }

    /// Forget everything (keeps the capacity).
    pub fn clear(&mut self) {
        self.tx.clear();
        self.tx_frames.clear();
        self.rx.clear();
        self.rx_frames.clear();
        self.params_changed.clear();
        self.shared_text.clear();
        self.shared_texts.clear();
    }

    /// The frames to send, in order.
    pub fn tx_frames(&self) -> impl Iterator<Item = &[u8]> {
        self.tx_frames.iter().map(|&(s, l)| &self.tx[s..s + l])
    }

    /// The CRC-valid frames received, in order (for the tlog).
    pub fn rx_frames(&self) -> impl Iterator<Item = &[u8]> {
        self.rx_frames.iter().map(|&(s, l)| &self.rx[s..s + l])
    }

    /// The STATUSTEXTs (severity, text) this link sent that every other link should send too:
    /// PX4 sends its texts on every link, so a GCS watching learns why another client's command
    /// was refused.
    pub fn shared_texts(&self) -> impl Iterator<Item = (Severity, &str)> {
        self.shared_texts.iter().map(|&(severity, s, l)| {
            // Pushed whole from a &str, so always valid UTF-8.
            let text = std::str::from_utf8(&self.shared_text[s..s + l]).unwrap_or("");
            (severity, text)
        })
    }

    fn push_shared_text(&mut self, severity: Severity, text: &str) {
        let s = self.shared_text.len();
        self.shared_text.extend_from_slice(text.as_bytes());
        self.shared_texts.push((severity, s, text.len()));
    }

    fn push_rx(&mut self, frame: &[u8]) {
        let s = self.rx.len();
        self.rx.extend_from_slice(frame);
        self.rx_frames.push((s, frame.len()));
    }
}

/// Counters of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Datagrams received.
    pub rx_datagrams: u64,
    /// CRC-valid frames received.
    pub rx_frames: u64,
    /// Frames sent.
    pub tx_frames: u64,
    /// Commands answered.
    pub commands: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct LastCommand {
    sender: (u8, u8),
    key: (u16, [u32; 7], i32, i32, u8),
    outcome: CommandOutcome,
    at_us: u64,
}

/// What a COMMAND_LONG / COMMAND_INT asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum CommandKind {
    Vehicle(VehicleCommand),
    RequestMessage(u32),
    SetInterval(u32, f64),
    SetMissionCurrent(f32, f32),
    Denied(&'static str),
    Unsupported,
}

/// One MAVLink link. See the module docs.
#[derive(Debug)]
pub struct Link {
    kind: LinkKind,
    system_id: u8,
    encoder: Encoder,
    scheduler: telemetry::Scheduler,
    param_next: Option<usize>,
    last_command: Option<LastCommand>,
    stats: LinkStats,
    /// Replies of the mission protocol (reused).
    mission_scratch: Vec<MavMessage>,
    /// The peer uploading a plan through this link (its request resends go out here).
    upload_peer: Option<Peer>,
    /// `id` of the last chunked STATUSTEXT (0 = never; ids are nonzero).
    statustext_id: u16,
    /// MAVLink FTP.
    ftp: ftp::FtpServer,
    ftp_replies: Vec<ftp::Reply>,
    /// The log protocol.
    logs: logs::LogServer,
    log_scratch: Vec<MavMessage>,
    /// The parameter generation this link has broadcast up to (`None` until the first poll).
    params_seen: Option<u64>,
    /// When the changes after `params_seen` go out.
    params_broadcast_at: Option<u64>,
    /// The clock of the transfer protocols' retries and give-ups (mission upload, FTP), when
    /// the runner sets one (the wall clock at `--speed` above 1: those timers cover a client's
    /// round trip, which runs on the wall clock); else vehicle time.
    transfer_clock_us: Option<u64>,
    /// Budgets, signing, refusal counters (see `guard`).
    guard: guard::Guard,
    /// The streams' wall-clock budget, while a transfer clock (the wall clock) is set.
    wall_budget: WallBudget,
}

/// Bytes per second of wall time a link's streams may send faster than real time. The stream
/// rates run on vehicle time, so at `--speed 200` the default streams alone would be about
/// 100 000 frames per wall second on each link: more than a MAVLink client on a busy machine
/// parses (mavsdk_server dropped acks and mission requests in its full socket buffer, and
/// commands and uploads timed out). Within this budget (about 18 times the default streams of
/// one link at speed 1, so below about `--speed 18` nothing changes) every stream keeps its
/// vehicle-time rate; above it, stream messages are skipped (thinned) until the budget refills,
/// as PX4 slows its streams to a link's data rate. Replies and event messages (acks,
/// parameters, mission, FTP, MISSION_CURRENT on change, the heartbeat) are never skipped, nor
/// streams at [`WALL_BUDGET_EXEMPT_INTERVAL_US`] or slower: they are the state a client waits for
/// (home, health, battery), each a few kB per wall second even at 200x, and the fast streams
/// drain the bucket so steadily that a slow one, due on one tick in hundreds, was skipped
/// nearly every time (MAVSDK then waited forever for its home position).
pub const WALL_STREAM_BYTES_PER_S: u64 = 500_000;
/// Streams this slow (vehicle time, µs) or slower are outside the wall-clock stream budget.
pub const WALL_BUDGET_EXEMPT_INTERVAL_US: u64 = 1_000_000;

/// A token bucket on the transfer clock (see [`WALL_STREAM_BYTES_PER_S`]).
#[derive(Debug, Default)]
struct WallBudget {
    /// May go below zero: the message that overdraws it is the last until the refill.
    tokens: i64,
    last_us: Option<u64>,
    /// Stream messages skipped for it.
    skipped: u64,
}

impl WallBudget {
    /// Refill up to `now_us` (wall clock; burst: one wall millisecond's worth, at least 2 kB).
    fn refill(&mut self, now_us: u64) {
        let cap = (WALL_STREAM_BYTES_PER_S / 1_000).max(2_048) as i64;
        let Some(last) = self.last_us.replace(now_us) else {
            // The first tick on this clock starts with a full bucket.
            self.tokens = cap;
            return;
        };
        let dt = now_us.saturating_sub(last);
        let add = (dt.min(1_000_000) * WALL_STREAM_BYTES_PER_S / 1_000_000) as i64;
        self.tokens = (self.tokens + add).min(cap);
    }
}

fn finite(v: f32) -> Option<f64> {
    v.is_finite().then_some(f64::from(v))
}

/// The autopilot's [`Severity`] on the wire (the same syslog numbering).
pub fn mav_severity(severity: Severity) -> MavSeverity {
    match severity {
        Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
        Severity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
        Severity::Debug => MavSeverity::MAV_SEVERITY_DEBUG,
    }
}

/// Bytes of text in one STATUSTEXT frame.
pub const STATUSTEXT_LEN: usize = 50;

/// The STATUSTEXT frames carrying `text`: one frame with `id` 0 if it fits, else chunks with
/// `chunk_seq` 0, 1, ... under `id` (nonzero); the last chunk is shorter than 50 bytes, so it
/// ends in a NUL, which is how a receiver knows it is the last (an empty one follows a text of
/// an exact multiple of 50). Cut on bytes: the receiver joins the bytes before decoding.
/// At most 255 chunks (`chunk_seq` is a u8); a longer text is cut to fit them.
pub fn statustext_chunks(
    severity: MavSeverity,
    text: &str,
    id: u16,
) -> impl Iterator<Item = MavMessage> + '_ {
    let bytes = &text.as_bytes()[..text.len().min(255 * STATUSTEXT_LEN - 1)];
    let single = bytes.len() <= STATUSTEXT_LEN;
    let n_chunks = if single {
        1
    } else {
        bytes.len() / STATUSTEXT_LEN + 1
    };
    (0..n_chunks).map(move |k| {
        let start = (k * STATUSTEXT_LEN).min(bytes.len());
        let end = (start + STATUSTEXT_LEN).min(bytes.len());
        let mut chunk = [0u8; STATUSTEXT_LEN];
        chunk[..end - start].copy_from_slice(&bytes[start..end]);
        MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: CharArray::new(chunk),
            id: if single { 0 } else { id },
            chunk_seq: k as u8,
        })
    })
}

impl Link {
    /// A link of `kind` speaking as `system_id` / compid 1.
    pub fn new(kind: LinkKind, system_id: u8) -> Self {
        Link {
            kind,
            system_id,
            encoder: Encoder::new(system_id, COMPONENT_ID),
            scheduler: telemetry::Scheduler::new(kind),
            param_next: None,
            last_command: None,
            stats: LinkStats::default(),
            mission_scratch: Vec::with_capacity(8),
            upload_peer: None,
            statustext_id: 0,
            ftp: ftp::FtpServer::new(),
            ftp_replies: Vec::with_capacity(8),
            logs: logs::LogServer::new(),
            log_scratch: Vec::with_capacity(16),
            params_seen: None,
            params_broadcast_at: None,
            transfer_clock_us: None,
            guard: guard::Guard::new(),
            wall_budget: WallBudget::default(),
        }
    }

    /// Stream messages skipped for the wall-clock stream budget ([`WALL_STREAM_BYTES_PER_S`]).
    pub fn wall_throttled(&self) -> u64 {
        self.wall_budget.skipped
    }

    /// Run the transfer protocols' retry and give-up timers (mission upload, FTP) on this clock
    /// (us, monotonic) from now on instead of vehicle time; set before each call.
    pub fn set_transfer_clock(&mut self, us: u64) {
        self.transfer_clock_us = Some(us);
    }

    fn transfer_now(&self, now_us: u64) -> u64 {
        self.transfer_clock_us.unwrap_or(now_us)
    }

    /// The link's defences: budgets, signing and refusal counters.
    pub fn guard(&self) -> &guard::Guard {
        &self.guard
    }

    /// Sign what this link sends and verify what it receives with `key` (None: neither), as
    /// signing link id `link_id`; `clock_base` is the signing timestamp at vehicle time 0.
    pub fn set_signing(&mut self, key: Option<&signing::SigningKey>, link_id: u8, clock_base: u64) {
        self.guard.set_key(key, clock_base);
        self.encoder
            .set_signer(key.map(|k| signing::Signer::new(k, link_id)));
    }

    /// The signing state to persist: the key and the last timestamp used or accepted.
    pub fn signing_key(&self) -> Option<signing::SigningKey> {
        self.guard.current_key().map(|k| signing::SigningKey {
            timestamp: k
                .timestamp
                .max(self.encoder.signer().map_or(0, |s| s.last_timestamp())),
            ..k
        })
    }

    /// A SETUP_SIGNING on this link changed the key since the last call.
    pub fn take_key_change(&mut self) -> Option<Option<signing::SigningKey>> {
        self.guard.take_key_change()
    }

    /// Which link this is.
    pub fn kind(&self) -> LinkKind {
        self.kind
    }

    /// Counters.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// The stream scheduler (interval queries).
    pub fn scheduler(&self) -> &telemetry::Scheduler {
        &self.scheduler
    }

    fn send(&mut self, msg: &MavMessage, out: &mut Outbox) {
        let s = out.tx.len();
        let n = self.encoder.encode(msg, &mut out.tx);
        out.tx_frames.push((s, n));
        self.stats.tx_frames += 1;
        self.guard.spend(n);
    }

    fn send_ack(&mut self, command: u16, result: CommandResult, to: (u8, u8), out: &mut Outbox) {
        let s = out.tx.len();
        let n = self
            .encoder
            .encode_raw_ack(command, result.mav_result(), to.0, to.1, &mut out.tx);
        out.tx_frames.push((s, n));
        self.stats.tx_frames += 1;
        self.guard.spend(n);
        self.stats.commands += 1;
    }

    /// Send a STATUSTEXT. A text longer than one frame's 50 bytes goes as MAVLink 2 chunks
    /// sharing a nonzero `id` (QGroundControl and MAVSDK join them), so no reason is cut short.
    pub fn send_statustext(&mut self, severity: Severity, text: &str, out: &mut Outbox) {
        let sev = mav_severity(severity);
        let id = if text.len() > STATUSTEXT_LEN {
            self.statustext_id = self.statustext_id.wrapping_add(1).max(1);
            self.statustext_id
        } else {
            0
        };
        for msg in statustext_chunks(sev, text, id) {
            self.send(&msg, out);
        }
    }

    /// Send a STATUSTEXT here and ask every other link to send it too ([`Outbox::shared_texts`]):
    /// the texts a link sends in answer to a client (why a command or parameter write was refused)
    /// go to every link, as PX4's do.
    fn send_statustext_everywhere(&mut self, severity: Severity, text: &str, out: &mut Outbox) {
        self.send_statustext(severity, text, out);
        out.push_shared_text(severity, text);
    }

    /// Send a HEARTBEAT now (mode or arm state changed).
    pub fn send_heartbeat(&mut self, st: &VehicleStatus, out: &mut Outbox) {
        self.send(&telemetry::heartbeat(st), out);
    }

    /// Send PARAM_VALUE for `p` (bytewise encoding: an INT32's bits travel in the float).
    pub fn send_param(&mut self, p: Param, table: &ParamTable, out: &mut Outbox) {
        let (value, ty) = match table.get(p) {
            ParamValue::Int(i) => (f32::from_bits(i as u32), MavParamType::MAV_PARAM_TYPE_INT32),
            ParamValue::Real(f) => (f, MavParamType::MAV_PARAM_TYPE_REAL32),
        };
        let msg = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: table.len() as u16,
            param_index: p.index() as u16,
            param_id: CharArray::from(p.def().name),
            param_type: ty,
        });
        self.send(&msg, out);
    }

    /// Streams due at `now_us`, and the next parameters of a list request.
    pub fn poll(&mut self, now_us: u64, api: &mut dyn VehicleApi, out: &mut Outbox) {
        self.guard.new_tick(now_us);
        self.encoder.set_timestamp(self.guard.timestamp(now_us));
        let wall = self.transfer_clock_us;
        if let Some(w) = wall {
            self.wall_budget.refill(w);
        }
        {
            let api: &dyn VehicleApi = api;
            let st = api.status();
            let Link {
                scheduler,
                encoder,
                stats,
                guard,
                wall_budget,
                ..
            } = self;
            let mut emit = |m: &MavMessage, interval_us: u64| {
                // The heartbeat always goes out; other streams only within the budgets.
                if m.message_id() != telemetry::id::HEARTBEAT {
                    if !guard.stream_allowed() {
                        return;
                    }
                    if wall.is_some()
                        && interval_us < WALL_BUDGET_EXEMPT_INTERVAL_US
                        && wall_budget.tokens <= 0
                    {
                        wall_budget.skipped += 1;
                        return;
                    }
                }
                let s = out.tx.len();
                let n = encoder.encode(m, &mut out.tx);
                out.tx_frames.push((s, n));
                stats.tx_frames += 1;
                guard.spend(n);
                if wall.is_some() {
                    wall_budget.tokens -= n as i64;
                }
            };
            scheduler.due(now_us, |id, interval_us| {
                if id == telemetry::id::MISSION_CURRENT {
                    emit(&api.mission().mission_current(), interval_us);
                } else {
                    telemetry::build(id, st, &mut |m| emit(m, interval_us));
                }
            });
        }
        if let Some(peer) = self.upload_peer {
            match api.mission().transfer_state() {
                TransferState::Uploading { peer: p, .. } if p == peer => {
                    let mut replies = std::mem::take(&mut self.mission_scratch);
                    replies.clear();
                    api.mission_mut()
                        .poll(self.transfer_now(now_us), &mut replies);
                    for r in &replies {
                        self.send(r, out);
                    }
                    self.mission_scratch = replies;
                }
                _ => self.upload_peer = None,
            }
        }
        if let Some(next) = self.param_next {
            let table = api.params();
            let end = (next + PARAMS_PER_POLL).min(table.len());
            for i in next..end {
                if let Some(p) = Param::from_index(i) {
                    self.send_param(p, table, out);
                }
            }
            self.param_next = (end < table.len()).then_some(end);
        }
        self.broadcast_changed_params(now_us, &*api, out);
        self.ftp
            .poll(self.transfer_now(now_us), &mut self.ftp_replies);
        self.send_ftp_replies(out);
        if self.logs.busy() {
            let mut msgs = std::mem::take(&mut self.log_scratch);
            self.logs.poll(api.logs(), &mut msgs);
            for m in msgs.drain(..) {
                self.send(&m, out);
            }
            self.log_scratch = msgs;
        }
    }

    /// PARAM_VALUE for every parameter changed since this link last looked, sent
    /// [`PARAM_BROADCAST_DELAY_US`] after it noticed the change (whoever made it: a PARAM_SET on
    /// any link, an FTP upload).
    fn broadcast_changed_params(&mut self, now_us: u64, api: &dyn VehicleApi, out: &mut Outbox) {
        let generation = api.params().generation();
        let seen = *self.params_seen.get_or_insert(generation);
        if generation == seen {
            return;
        }
        let at = *self
            .params_broadcast_at
            .get_or_insert(now_us + PARAM_BROADCAST_DELAY_US);
        if now_us < at {
            return;
        }
        let table = api.params();
        for p in table.changed_since(seen) {
            self.send_param(p, table, out);
        }
        self.params_seen = Some(generation);
        self.params_broadcast_at = None;
    }

    fn send_ftp_replies(&mut self, out: &mut Outbox) {
        let mut replies = std::mem::take(&mut self.ftp_replies);
        for r in replies.drain(..) {
            let msg = MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: r.to.0,
                target_component: r.to.1,
                payload: r.payload,
            });
            self.send(&msg, out);
        }
        self.ftp_replies = replies;
        let reports: Vec<ftp::UploadReport> = self.ftp.take_reports().collect();
        for r in reports {
            let text = if r.ok {
                format!(
                    "param.pck upload: {} parameters set, {} skipped (unknown, read-only or out of range)",
                    r.applied, r.skipped
                )
            } else {
                format!(
                    "param.pck upload incomplete or malformed: {} parameters set before it stopped",
                    r.applied
                )
            };
            self.send_statustext(
                if r.ok {
                    Severity::Info
                } else {
                    Severity::Warning
                },
                &text,
                out,
            );
        }
    }

    /// PARAM_ERROR to `to` (PX4 answers an unknown name this way; MAVSDK then fails at once
    /// instead of retrying until its timeout).
    fn send_param_error(
        &mut self,
        name: &str,
        index: i16,
        error: MavParamError,
        to: (u8, u8),
        out: &mut Outbox,
    ) {
        let mut id = [0u8; 16];
        let n = name.len().min(16);
        id[..n].copy_from_slice(&name.as_bytes()[..n]);
        let msg = MavMessage::PARAM_ERROR(PARAM_ERROR_DATA {
            param_index: index,
            target_system: to.0,
            target_component: to.1,
            param_id: CharArray::new(id),
            error,
        });
        self.send(&msg, out);
    }

    /// Handle one datagram received at `now_us` (vehicle time).
    pub fn handle_datagram(
        &mut self,
        datagram: &[u8],
        now_us: u64,
        api: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) {
        self.stats.rx_datagrams += 1;
        if !self.guard.admit_datagram(datagram.len()) {
            return;
        }
        self.encoder.set_timestamp(self.guard.timestamp(now_us));
        let mut counts = *self.guard.framing_mut();
        codec::decode_datagram_counted(datagram, &mut counts, |f| {
            if !self.guard.admit_frame(&f, self.system_id) {
                return;
            }
            // The key exchange is never logged.
            if f.msg_id != signing::MSG_SETUP_SIGNING {
                out.push_rx(&f.raw);
            }
            self.stats.rx_frames += 1;
            self.handle_frame(f, now_us, api, out);
        });
        *self.guard.framing_mut() = counts;
    }

    fn for_us(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.system_id)
            && (target_component == 0 || target_component == COMPONENT_ID)
    }

    fn handle_frame(&mut self, f: Frame, now_us: u64, api: &mut dyn VehicleApi, out: &mut Outbox) {
        if f.system_id == self.system_id && f.component_id == COMPONENT_ID {
            return; // our own frames reflected back
        }
        let sender = (f.system_id, f.component_id);
        match f.body {
            Body::Command(c) => {
                if self.for_us(c.target_system, c.target_component) {
                    self.handle_command(c, sender, now_us, api, out);
                }
            }
            Body::Message(m) => self.handle_message(*m, sender, now_us, api, out),
            Body::Undecodable { .. } => {}
        }
    }

    // SET_MODE (QGC's way to change PX4 modes) and PING (MAVSDK) are deprecated in common.xml
    // but still what the clients send.
    #[allow(deprecated)]
    fn handle_message(
        &mut self,
        m: MavMessage,
        sender: (u8, u8),
        now_us: u64,
        api: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) {
        let peer = Peer {
            system_id: sender.0,
            component_id: sender.1,
        };
        let mut replies = std::mem::take(&mut self.mission_scratch);
        replies.clear();
        let t = self.transfer_now(now_us);
        let consumed = api.mission_mut().handle(t, peer, &m, &mut replies);
        for r in &replies {
            self.send(r, out);
        }
        self.mission_scratch = replies;
        if consumed {
            // Poll the upload (its re-requests and timeout) from this link only if this COUNT
            // started one: a refused COUNT, or one for another vehicle, must not take the
            // upload in progress away from its uploader.
            if matches!(m, MavMessage::MISSION_COUNT(_))
                && matches!(api.mission().transfer_state(),
                    TransferState::Uploading { peer: p, .. } if p == peer)
            {
                self.upload_peer = Some(peer);
            }
            return;
        }
        match m {
            // A ground station's heartbeat keeps the data link alive (COM_DL_LOSS_T, NAV_DLL_ACT).
            MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS => {
                api.command(VehicleCommand::GcsHeartbeat);
            }
            MavMessage::SET_MODE(d) if d.target_system == self.system_id => {
                if d.base_mode.bits() & 1 == 0 {
                    self.send_statustext_everywhere(
                        Severity::Warning,
                        "SET_MODE without custom mode ignored",
                        out,
                    );
                    return;
                }
                let main = ((d.custom_mode >> 16) & 0xff) as u8;
                let sub = ((d.custom_mode >> 24) & 0xff) as u8;
                let o = api.command(VehicleCommand::SetMode { main, sub });
                if o.result != CommandResult::Accepted {
                    let why = o.reason.unwrap_or("Mode change refused");
                    self.send_statustext_everywhere(Severity::Warning, why, out);
                }
            }
            MavMessage::PARAM_REQUEST_LIST(d)
                if self.for_us(d.target_system, d.target_component) =>
            {
                self.param_next = Some(0);
            }
            MavMessage::PARAM_REQUEST_READ(d)
                if self.for_us(d.target_system, d.target_component) =>
            {
                let name = d.param_id.to_str().unwrap_or("");
                let p = if d.param_index >= 0 {
                    Param::from_index(d.param_index as usize)
                } else {
                    Param::from_name(name)
                };
                match p {
                    Some(p) => self.send_param(p, api.params(), out),
                    None => {
                        let (name, index) = if d.param_index >= 0 {
                            ("", d.param_index)
                        } else {
                            (name, -1)
                        };
                        self.send_param_error(
                            name,
                            index,
                            MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
                            sender,
                            out,
                        );
                    }
                }
            }
            MavMessage::PARAM_SET(d) if self.for_us(d.target_system, d.target_component) => {
                let name = d.param_id.to_str().unwrap_or("");
                let Some(p) = Param::from_name(name) else {
                    self.send_param_error(
                        name,
                        -1,
                        MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
                        sender,
                        out,
                    );
                    let text = format!("PARAM_SET: unknown parameter {name}");
                    self.send_statustext_everywhere(Severity::Warning, &text, out);
                    return;
                };
                // The declared type says how to read the float (PX4 bytewise); the value is
                // then taken by the parameter if it fits its kind and range.
                let value = decode_param_value(d.param_value, d.param_type);
                match api.set_param(p, value) {
                    Ok(_) => out.params_changed.push(p),
                    Err(e) => {
                        let error = match e {
                            ParamError::ReadOnly(_) => MavParamError::MAV_PARAM_ERROR_READ_ONLY,
                            ParamError::Unknown => MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
                            ParamError::OutOfRange { .. } | ParamError::Rejected { .. } => {
                                MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
                            }
                        };
                        self.send_param_error(name, p.index() as i16, error, sender, out);
                        let declared = match d.param_type {
                            MavParamType::MAV_PARAM_TYPE_REAL32 => ParamKind::Real,
                            _ => ParamKind::Int,
                        };
                        let def = p.def();
                        let text = match (declared == def.kind, declared) {
                            (true, _) => format!("PARAM_SET refused: {e}"),
                            (false, ParamKind::Int) => format!(
                                "PARAM_SET refused: {e} ({} is REAL32; it was sent as an integer type, so the float's bits were read as an integer)",
                                def.name
                            ),
                            (false, ParamKind::Real) => format!(
                                "PARAM_SET refused: {e} ({} is INT32; it was sent as REAL32 and read as a float)",
                                def.name
                            ),
                        };
                        self.send_statustext_everywhere(Severity::Warning, &text, out);
                    }
                }
                self.send_param(p, api.params(), out);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(d)
                if self.for_us(d.target_system, d.target_component) =>
            {
                let frame = match d.coordinate_frame as u32 {
                    1 => OffboardFrame::LocalNed,
                    7 => OffboardFrame::LocalOffsetNed,
                    8 | 9 => OffboardFrame::BodyNed,
                    _ => return,
                };
                let sp = offboard_setpoint(
                    frame,
                    d.type_mask.bits(),
                    [d.x, d.y, d.z],
                    [d.vx, d.vy, d.vz],
                    d.yaw,
                    d.yaw_rate,
                );
                api.command(VehicleCommand::Offboard(sp));
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(d)
                if self.for_us(d.target_system, d.target_component) =>
            {
                let alt_ref = match d.coordinate_frame as u32 {
                    0 | 5 => AltitudeRef::Amsl,
                    3 | 6 | 10 | 11 => AltitudeRef::Home,
                    _ => return,
                };
                let mut sp = offboard_setpoint(
                    OffboardFrame::Global(alt_ref),
                    d.type_mask.bits(),
                    [0.0, 0.0, d.alt],
                    [d.vx, d.vy, d.vz],
                    d.yaw,
                    d.yaw_rate,
                );
                // Degrees in f64 (an f32 would lose decimetres).
                if let Some(p) = sp.position.as_mut() {
                    let mask = d.type_mask.bits();
                    p.x = if mask & 1 == 0 {
                        f64::from(d.lat_int) * 1e-7
                    } else {
                        f64::NAN
                    };
                    p.y = if mask & 2 == 0 {
                        f64::from(d.lon_int) * 1e-7
                    } else {
                        f64::NAN
                    };
                }
                api.command(VehicleCommand::Offboard(sp));
            }
            // RC over MAVLink (QGC's virtual joystick, gamepads, MAVSDK ManualControl): no ACK.
            MavMessage::MANUAL_CONTROL(d) if d.target == 0 || d.target == self.system_id => {
                api.command(VehicleCommand::ManualControl(Sticks::from_raw(
                    d.x, d.y, d.z, d.r, d.buttons,
                )));
            }
            MavMessage::SET_ATTITUDE_TARGET(d)
                if self.for_us(d.target_system, d.target_component) =>
            {
                api.command(VehicleCommand::OffboardAttitude(attitude_setpoint(&d)));
            }
            // Follow-me's target (MAVSDK FollowMe, QGC's follow-me): no target ids, no ACK.
            MavMessage::FOLLOW_TARGET(d) => {
                api.command(VehicleCommand::FollowTarget(FollowTargetReport {
                    lat_deg: f64::from(d.lat) * 1e-7,
                    lon_deg: f64::from(d.lon) * 1e-7,
                    alt_amsl_m: f64::from(d.alt),
                    vel_ned_mps: d.vel.map(f64::from),
                }));
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(d)
                if self.for_us(d.target_system, d.target_component) =>
            {
                let t = self.transfer_now(now_us);
                self.ftp.handle(
                    &d.payload,
                    sender,
                    t,
                    &mut FtpApi(api),
                    &mut self.ftp_replies,
                );
                self.send_ftp_replies(out);
            }
            MavMessage::LOG_REQUEST_LIST(_)
            | MavMessage::LOG_REQUEST_DATA(_)
            | MavMessage::LOG_REQUEST_END(_)
            | MavMessage::LOG_ERASE(_)
                if self.for_us(
                    m.target_system_id().unwrap_or(0),
                    m.target_component_id().unwrap_or(0),
                ) =>
            {
                self.logs.handle(&m, api.logs());
            }
            MavMessage::PING(d) if d.target_system == 0 && d.target_component == 0 => {
                let reply = PING_DATA {
                    time_usec: d.time_usec,
                    seq: d.seq,
                    target_system: sender.0,
                    target_component: sender.1,
                };
                self.send(&MavMessage::PING(reply), out);
            }
            MavMessage::SETUP_SIGNING(d) if self.for_us(d.target_system, d.target_component) => {
                // All zeros turn signing off (the MAVLink signing guide's rule).
                let key = (d.secret_key != [0u8; 32] || d.initial_timestamp != 0).then_some(
                    signing::SigningKey {
                        secret: d.secret_key,
                        timestamp: d.initial_timestamp,
                    },
                );
                let link_id = self
                    .encoder
                    .signer()
                    .map_or(self.kind as u8, |s| s.link_id());
                let base = self.guard.clock_base();
                self.set_signing(key.as_ref(), link_id, base);
                self.guard.note_key_change(key);
            }
            MavMessage::TIMESYNC(d) if d.tc1 == 0 => {
                let reply = TIMESYNC_DATA {
                    tc1: (now_us as i64).saturating_mul(1000),
                    ts1: d.ts1,
                    target_system: sender.0,
                    target_component: sender.1,
                };
                self.send(&MavMessage::TIMESYNC(reply), out);
            }
            _ => {}
        }
    }

    fn handle_command(
        &mut self,
        c: RawCommand,
        sender: (u8, u8),
        now_us: u64,
        api: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) {
        match decode_command(&c) {
            CommandKind::Vehicle(vc) => {
                let key = (c.command, c.params.map(f32::to_bits), c.x, c.y, c.frame);
                let outcome = match self.last_command {
                    Some(l)
                        if l.sender == sender
                            && l.key == key
                            && now_us.saturating_sub(l.at_us) < DUPLICATE_WINDOW_US =>
                    {
                        l.outcome // a resend: answer the same, apply nothing twice
                    }
                    _ => api.command(vc),
                };
                self.last_command = Some(LastCommand {
                    sender,
                    key,
                    outcome,
                    at_us: now_us,
                });
                self.send_ack(c.command, outcome.result, sender, out);
                if let Some(why) = outcome.reason {
                    self.send_statustext_everywhere(
                        if outcome.result == CommandResult::Accepted {
                            Severity::Info
                        } else {
                            Severity::Warning
                        },
                        why,
                        out,
                    );
                }
            }
            CommandKind::RequestMessage(id) => {
                if telemetry::on_request_only(id) || self.scheduler.knows(id) {
                    self.send_ack(c.command, CommandResult::Accepted, sender, out);
                    let st = *api.status();
                    if id == telemetry::id::MISSION_CURRENT {
                        let m = api.mission().mission_current();
                        self.send(&m, out);
                        return;
                    }
                    let Link {
                        encoder,
                        stats,
                        guard,
                        ..
                    } = self;
                    telemetry::build(id, &st, &mut |m| {
                        let s = out.tx.len();
                        let n = encoder.encode(m, &mut out.tx);
                        out.tx_frames.push((s, n));
                        stats.tx_frames += 1;
                        guard.spend(n);
                    });
                } else {
                    self.send_ack(c.command, CommandResult::Unsupported, sender, out);
                }
            }
            CommandKind::SetInterval(id, us) => {
                let r = self.scheduler.set_interval(id, us, now_us);
                let result = match r {
                    Ok(()) => CommandResult::Accepted,
                    Err(telemetry::IntervalRefused::NotStreamed) => CommandResult::Unsupported,
                    Err(_) => CommandResult::Denied,
                };
                self.send_ack(c.command, result, sender, out);
                if let Some(why) = r.err().and_then(|e| e.reason()) {
                    self.send_statustext_everywhere(Severity::Warning, why, out);
                }
            }
            CommandKind::SetMissionCurrent(p1, p2) => {
                let mut replies = std::mem::take(&mut self.mission_scratch);
                replies.clear();
                let r = api.mission_mut().command_set_current(p1, p2, &mut replies);
                let result = match r {
                    MavResult::MAV_RESULT_ACCEPTED => CommandResult::Accepted,
                    MavResult::MAV_RESULT_DENIED => CommandResult::Denied,
                    _ => CommandResult::Failed,
                };
                self.send_ack(c.command, result, sender, out);
                for m in &replies {
                    self.send(m, out);
                }
                self.mission_scratch = replies;
            }
            CommandKind::Denied(why) => {
                self.send_ack(c.command, CommandResult::Denied, sender, out);
                self.send_statustext_everywhere(Severity::Warning, why, out);
            }
            CommandKind::Unsupported => {
                self.send_ack(c.command, CommandResult::Unsupported, sender, out)
            }
        }
    }
}

/// PX4 bytewise decoding of a PARAM_SET value by its declared type.
fn decode_param_value(value: f32, ty: MavParamType) -> f64 {
    let bits = value.to_bits();
    match ty {
        MavParamType::MAV_PARAM_TYPE_UINT8 => f64::from(bits as u8),
        MavParamType::MAV_PARAM_TYPE_INT8 => f64::from(bits as u8 as i8),
        MavParamType::MAV_PARAM_TYPE_UINT16 => f64::from(bits as u16),
        MavParamType::MAV_PARAM_TYPE_INT16 => f64::from(bits as u16 as i16),
        MavParamType::MAV_PARAM_TYPE_UINT32 => f64::from(bits),
        MavParamType::MAV_PARAM_TYPE_INT32 => f64::from(bits as i32),
        MavParamType::MAV_PARAM_TYPE_REAL32 => f64::from(value),
        // 64-bit types cannot travel in PARAM_SET's float: refused by the range check.
        _ => f64::NAN,
    }
}

/// Decode the type mask of SET_POSITION_TARGET_*: bits 0-2 ignore x/y/z, 3-5 vx/vy/vz, 6-8
/// acceleration (not supported: ignored), 10 yaw, 11 yaw rate.
fn offboard_setpoint(
    frame: OffboardFrame,
    mask: u16,
    pos: [f32; 3],
    vel: [f32; 3],
    yaw: f32,
    yaw_rate: f32,
) -> OffboardSetpoint {
    let take = |bit: u16, v: f32| {
        if mask & bit == 0 && v.is_finite() {
            f64::from(v)
        } else {
            f64::NAN
        }
    };
    let pos_used = mask & 0b111 != 0b111;
    let vel_used = mask & 0b111_000 != 0b111_000;
    let position =
        pos_used.then(|| Vector3::new(take(1, pos[0]), take(2, pos[1]), take(4, pos[2])));
    let velocity = vel_used.then(|| {
        let v = Vector3::new(take(8, vel[0]), take(16, vel[1]), take(32, vel[2]));
        v.map(|c| if c.is_finite() { c } else { 0.0 })
    });
    OffboardSetpoint {
        frame,
        // Neither position nor velocity (e.g. acceleration only): hold the current position.
        position: if position.is_none() && velocity.is_none() {
            Some(Vector3::repeat(f64::NAN))
        } else {
            position
        },
        velocity_ned_mps: velocity,
        yaw_ned_rad: if mask & 1024 == 0 { finite(yaw) } else { None },
        yaw_rate_ned_radps: if mask & 2048 == 0 {
            finite(yaw_rate)
        } else {
            None
        },
    }
}

/// Decode SET_ATTITUDE_TARGET's `type_mask` as PX4 does: bits 0-2 ignore the body roll, pitch,
/// yaw rates, 5 THRUST_BODY_SET (the thrust is `-thrust_body[2]`), 6 THROTTLE_IGNORE, 7
/// ATTITUDE_IGNORE. Non-finite values count as ignored.
fn attitude_setpoint(d: &SET_ATTITUDE_TARGET_DATA) -> AttitudeSetpoint {
    let mask = d.type_mask.bits();
    let rate = |bit: u8, v: f32| if mask & bit == 0 { finite(v) } else { None };
    let q = d.q.map(f64::from);
    AttitudeSetpoint {
        q_ned: (mask & 128 == 0 && q.iter().all(|c| c.is_finite())).then_some(q),
        body_rates_frd_radps: [
            rate(1, d.body_roll_rate),
            rate(2, d.body_pitch_rate),
            rate(4, d.body_yaw_rate),
        ],
        thrust: if mask & 64 != 0 {
            None
        } else if mask & 32 != 0 {
            Some(-f64::from(d.thrust_body[2]))
        } else {
            Some(f64::from(d.thrust))
        },
    }
}

/// Latitude / longitude of a COMMAND_INT (1e7 integers; 0 or INT32_MAX means "not given").
fn int_deg(v: i32) -> Option<f64> {
    (v != 0 && v != i32::MAX).then_some(f64::from(v) * 1e-7)
}

fn decode_command(c: &RawCommand) -> CommandKind {
    let p = c.params;
    match c.command {
        cmd::COMPONENT_ARM_DISARM => {
            let force = p[1] == 21196.0 || p[1] == 2989.0;
            CommandKind::Vehicle(VehicleCommand::ArmDisarm {
                arm: p[0] > 0.5,
                force,
            })
        }
        cmd::NAV_TAKEOFF => CommandKind::Vehicle(VehicleCommand::Takeoff {
            alt_m: finite(p[6]),
            yaw_ned_rad: finite(p[3]).map(f64::to_radians),
        }),
        cmd::NAV_LAND => CommandKind::Vehicle(VehicleCommand::Land {
            yaw_ned_rad: finite(p[3]).map(f64::to_radians),
        }),
        cmd::NAV_RETURN_TO_LAUNCH => CommandKind::Vehicle(VehicleCommand::ReturnToLaunch),
        cmd::MISSION_START => CommandKind::Vehicle(VehicleCommand::MissionStart {
            first_item: finite(p[0])
                .filter(|v| *v >= 0.0 && *v < 65536.0)
                .map(|v| v as u16),
        }),
        cmd::DO_SET_MISSION_CURRENT => CommandKind::SetMissionCurrent(p[0], p[1]),
        cmd::DO_SET_MODE => {
            let base = finite(p[0]).unwrap_or(0.0) as u32;
            if base & 1 == 0 {
                return CommandKind::Denied("DO_SET_MODE needs the custom mode flag");
            }
            let main = finite(p[1]).unwrap_or(0.0).clamp(0.0, 255.0) as u8;
            let sub = finite(p[2]).unwrap_or(0.0).clamp(0.0, 255.0) as u8;
            CommandKind::Vehicle(VehicleCommand::SetMode { main, sub })
        }
        cmd::DO_REPOSITION => {
            let (lat, lon, alt_ref) = if c.is_int {
                let alt_ref = match c.frame {
                    0 | 5 => AltitudeRef::Amsl,
                    3 | 6 => AltitudeRef::Home,
                    _ => return CommandKind::Denied("DO_REPOSITION: frame must be 0, 3, 5 or 6"),
                };
                (int_deg(c.x), int_deg(c.y), alt_ref)
            } else {
                (finite(p[4]), finite(p[5]), AltitudeRef::Amsl)
            };
            let target = GlobalTarget {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: finite(p[6]),
                alt_ref,
            };
            CommandKind::Vehicle(VehicleCommand::Reposition {
                speed_mps: finite(p[0]).filter(|s| *s > 0.0),
                yaw_ned_rad: finite(p[3]),
                target,
            })
        }
        cmd::DO_CHANGE_SPEED => {
            let kind = match finite(p[0]).unwrap_or(1.0) as i32 {
                0 => SpeedKind::Air,
                2 => SpeedKind::Climb,
                3 => SpeedKind::Descent,
                _ => SpeedKind::Ground,
            };
            CommandKind::Vehicle(VehicleCommand::ChangeSpeed {
                kind,
                speed_mps: finite(p[1]),
            })
        }
        cmd::DO_ORBIT => {
            // x / y: PX4 reads a COMMAND_INT's as 1e7 degrees; INT32_MAX, 0 and anything out of
            // range (MAVSDK sends NaN * 1e7 cast to int32) are "not given". z is AMSL in either
            // message, whatever the COMMAND_INT frame (as PX4).
            let (lat, lon) = if c.is_int {
                (
                    int_deg(c.x).filter(|v| v.abs() <= 90.0),
                    int_deg(c.y).filter(|v| v.abs() <= 180.0),
                )
            } else {
                (finite(p[4]), finite(p[5]))
            };
            CommandKind::Vehicle(VehicleCommand::Orbit(
                crate::autopilot::orbit::OrbitRequest {
                    radius_m: finite(p[0]),
                    speed_mps: finite(p[1]),
                    yaw_behaviour: finite(p[2]),
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_amsl_m: finite(p[6]),
                },
            ))
        }
        cmd::DO_SET_ACTUATOR => {
            use crate::autopilot::actuators::SetActuator;
            CommandKind::Vehicle(VehicleCommand::SetActuator(if c.is_int {
                SetActuator::from_int([p[0], p[1], p[2], p[3]], c.x, c.y, p[6])
            } else {
                SetActuator::from_long(p)
            }))
        }
        cmd::INJECT_FAILURE => {
            let u = |v: f32| finite(v).unwrap_or(0.0).clamp(0.0, 65535.0) as u16;
            CommandKind::Vehicle(VehicleCommand::InjectFailure {
                unit: u(p[0]),
                failure_type: u(p[1]),
                instance: finite(p[2]).unwrap_or(0.0).clamp(-1e6, 1e6) as i32,
            })
        }
        cmd::REQUEST_MESSAGE => match finite(p[0]) {
            Some(id) if (0.0..16_777_216.0).contains(&id) => CommandKind::RequestMessage(id as u32),
            _ => CommandKind::Unsupported,
        },
        // The legacy request commands PX4 maps onto REQUEST_MESSAGE.
        cmd::REQUEST_PROTOCOL_VERSION => {
            if finite(p[0]).unwrap_or(0.0) >= 0.5 {
                CommandKind::RequestMessage(telemetry::id::PROTOCOL_VERSION)
            } else {
                CommandKind::Unsupported
            }
        }
        cmd::GET_HOME_POSITION => CommandKind::RequestMessage(telemetry::id::HOME_POSITION),
        cmd::REQUEST_AUTOPILOT_CAPABILITIES => {
            if finite(p[0]).unwrap_or(0.0) >= 0.5 {
                CommandKind::RequestMessage(telemetry::id::AUTOPILOT_VERSION)
            } else {
                CommandKind::Unsupported
            }
        }
        cmd::SET_MESSAGE_INTERVAL => match (finite(p[0]), finite(p[1])) {
            (Some(id), Some(us)) if (0.0..16_777_216.0).contains(&id) => {
                CommandKind::SetInterval(id as u32, us)
            }
            _ => CommandKind::Unsupported,
        },
        _ => CommandKind::Unsupported,
    }
}

#[cfg(test)]
mod tests;

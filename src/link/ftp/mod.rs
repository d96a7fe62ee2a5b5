//! MAVLink FTP (FILE_TRANSFER_PROTOCOL, #110), sans-IO, with PX4's opcode set, NAK codes and
//! sequence rules, serving the in-memory tree of [`files`].
//!
//! A request's 251-byte payload comes in with its sender and the vehicle time; replies go out as
//! payloads addressed to that sender. Owns the sessions (at most [`MAX_SESSIONS`], each closed
//! after [`SESSION_IDLE_US`] of vehicle time without a request), the cached last reply (a
//! request repeated with the same sequence number gets it again without being executed twice,
//! as PX4 does), and the burst reads in progress, which [`FtpServer::poll`] paces at
//! [`BURST_PACKETS_PER_POLL`] packets per tick so a burst never floods the link.
//!
//! Session ids are the client's: a reply carries the session id of its request, and a session is
//! known by its owner (system, component) and that id. PX4 SITL's clients disagree on ids:
//! MAVSDK always sends 0 and ignores the id in replies, MAVProxy picks its own and routes replies
//! by it, QGroundControl adopts the id of the open's reply; echoing the request's id serves all
//! three. Leniency: a request naming an id its sender does not hold is served from the sender's
//! session if it holds exactly one.

pub mod files;
pub mod pck;

use crate::autopilot::{Param, ParamTable};
use files::{DirEntry, Node, PathError};

/// Payload bytes of FILE_TRANSFER_PROTOCOL.
pub const PAYLOAD_LEN: usize = 251;
/// Header bytes before `data`.
const HEADER_LEN: usize = 12;
/// Largest `data` of one packet (PX4 `kMaxDataLength`).
pub const MAX_DATA: usize = PAYLOAD_LEN - HEADER_LEN;
/// Sessions open at once (PX4 main's `kMaxSessions`).
pub const MAX_SESSIONS: usize = 3;
/// A session without a request for this long (vehicle time) is closed (PX4 main: 30 s).
pub const SESSION_IDLE_US: u64 = 30_000_000;
/// Burst packets sent per poll (one poll per 1 kHz tick): about 1 MB/s, well within a UDP
/// socket's buffer, on every link.
pub const BURST_PACKETS_PER_POLL: usize = 4;
/// A burst stops after this many bytes with `burst_complete` set; the client asks for the next
/// one from where it got to (PX4's 35 000-byte chunks).
pub const BURST_CHUNK_BYTES: usize = 35_000;

/// Opcodes.
pub mod op {
    pub const NONE: u8 = 0;
    pub const TERMINATE_SESSION: u8 = 1;
    pub const RESET_SESSIONS: u8 = 2;
    pub const LIST_DIRECTORY: u8 = 3;
    pub const OPEN_FILE_RO: u8 = 4;
    pub const READ_FILE: u8 = 5;
    pub const CREATE_FILE: u8 = 6;
    pub const WRITE_FILE: u8 = 7;
    pub const REMOVE_FILE: u8 = 8;
    pub const CREATE_DIRECTORY: u8 = 9;
    pub const REMOVE_DIRECTORY: u8 = 10;
    pub const OPEN_FILE_WO: u8 = 11;
    pub const TRUNCATE_FILE: u8 = 12;
    pub const RENAME: u8 = 13;
    pub const CALC_FILE_CRC32: u8 = 14;
    pub const BURST_READ_FILE: u8 = 15;
    pub const ACK: u8 = 128;
    pub const NAK: u8 = 129;
}

/// NAK error codes (`data[0]` of a NAK).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Nak {
    /// Generic failure (a refused query, a malformed upload).
    Fail = 1,
    /// `size` above 239.
    InvalidDataSize = 3,
    /// No such session (or not the sender's).
    InvalidSession = 4,
    /// Every session slot is busy.
    NoSessionsAvailable = 5,
    /// Read or list past the end.
    Eof = 6,
    /// An opcode this server does not implement.
    UnknownCommand = 7,
    /// Outside the served tree (`..`), or a write to a read-only file.
    FailFileProtected = 9,
    /// Not in the tree.
    FileNotFound = 10,
}

/// The fixed header of a payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Sequence number.
    pub seq: u16,
    /// Session id.
    pub session: u8,
    /// Opcode (or ACK / NAK).
    pub opcode: u8,
    /// Valid bytes in `data`.
    pub size: u8,
    /// The request's opcode (replies).
    pub req_opcode: u8,
    /// Last packet of a burst.
    pub burst_complete: u8,
    /// File offset, directory entry index.
    pub offset: u32,
}

impl Header {
    /// Read the header of `p`.
    pub fn read(p: &[u8; PAYLOAD_LEN]) -> Header {
        Header {
            seq: u16::from_le_bytes([p[0], p[1]]),
            session: p[2],
            opcode: p[3],
            size: p[4],
            req_opcode: p[5],
            burst_complete: p[6],
            offset: u32::from_le_bytes([p[8], p[9], p[10], p[11]]),
        }
    }

    /// Write into `p` (data untouched).
    pub fn write(&self, p: &mut [u8; PAYLOAD_LEN]) {
        p[0..2].copy_from_slice(&self.seq.to_le_bytes());
        p[2] = self.session;
        p[3] = self.opcode;
        p[4] = self.size;
        p[5] = self.req_opcode;
        p[6] = self.burst_complete;
        p[7] = 0;
        p[8..12].copy_from_slice(&self.offset.to_le_bytes());
    }
}

/// A reply: a payload for `to` (system, component).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reply {
    /// The payload.
    pub payload: [u8; PAYLOAD_LEN],
    /// Addressee.
    pub to: (u8, u8),
}

/// What the server needs from the vehicle: its parameters, and a way to set one (uploads).
pub trait FtpVehicle {
    /// The table, for `param.pck`.
    fn params(&self) -> &ParamTable;
    /// Write a parameter; false when refused (read-only, out of range).
    fn set_param(&mut self, p: Param, value: f64) -> bool;
}

/// How an upload ended, for the link to report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UploadReport {
    /// Entries applied.
    pub applied: usize,
    /// Entries skipped: unknown name, read-only, or a value the parameter refuses.
    pub skipped: usize,
    /// The file was complete and well formed.
    pub ok: bool,
}

#[derive(Debug, Clone)]
enum Content {
    /// A file snapshot taken at open.
    Read(Vec<u8>),
    /// A `param.pck` upload.
    Upload {
        upload: Box<pck::Upload>,
        applied: usize,
        skipped: usize,
    },
}

#[derive(Debug, Clone)]
struct Burst {
    /// The session id of the burst request (its packets carry it).
    client_id: u8,
    offset: usize,
    seq: u16,
    chunk: usize,
}

#[derive(Debug, Clone)]
struct Session {
    owner: (u8, u8),
    /// The id the client gave it.
    client_id: u8,
    path: String,
    content: Content,
    last_us: u64,
    burst: Option<Burst>,
}

/// A reply and what identifies a resend of its request: sequence number, opcode, offset and
/// sender.
type Answered = (u16, u8, u32, (u8, u8), Reply);

/// The FTP server of one link. See the module docs.
#[derive(Debug, Default)]
pub struct FtpServer {
    sessions: [Option<Session>; MAX_SESSIONS],
    /// The last reply with the request it answered.
    last: Option<Answered>,
    /// Session served next by the burst round-robin.
    next_burst: usize,
    /// Upload results not yet reported.
    reports: Vec<UploadReport>,
}

fn nak(mut h: Header, code: Nak, p: &mut [u8; PAYLOAD_LEN]) {
    h.req_opcode = h.opcode;
    h.opcode = op::NAK;
    h.size = 1;
    p[HEADER_LEN] = code as u8;
    h.write(p);
}

fn data_str(p: &[u8; PAYLOAD_LEN], size: u8) -> String {
    let d = &p[HEADER_LEN..HEADER_LEN + usize::from(size)];
    let end = d.iter().position(|b| *b == 0).unwrap_or(d.len());
    String::from_utf8_lossy(&d[..end]).into_owned()
}

impl FtpServer {
    /// No sessions.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sessions open now.
    pub fn open_sessions(&self) -> usize {
        self.sessions.iter().flatten().count()
    }

    /// Upload results since the last call (the link says them in a STATUSTEXT).
    pub fn take_reports(&mut self) -> impl Iterator<Item = UploadReport> + '_ {
        self.reports.drain(..)
    }

    /// The slot of the session `id` names for `sender`: the sender's session of that id, else
    /// the sender's only session.
    fn session_of(&self, sender: (u8, u8), id: u8) -> Option<usize> {
        if let Some(i) = self.sessions.iter().position(|s| {
            s.as_ref()
                .is_some_and(|s| s.owner == sender && s.client_id == id)
        }) {
            return Some(i);
        }
        let mut owned = self
            .sessions
            .iter()
            .enumerate()
            .filter(|(_, s)| s.as_ref().is_some_and(|s| s.owner == sender));
        match (owned.next(), owned.next()) {
            (Some((i, _)), None) => Some(i),
            _ => None,
        }
    }

    fn expire(&mut self, now_us: u64) {
        for s in self.sessions.iter_mut() {
            if s.as_ref()
                .is_some_and(|x| now_us.saturating_sub(x.last_us) > SESSION_IDLE_US)
            {
                *s = None;
            }
        }
    }

    /// Handle one request payload from `sender` at `now_us`; the reply (if any: a burst request
    /// is answered by the stream [`FtpServer::poll`] sends) goes to `out`.
    pub fn handle(
        &mut self,
        request: &[u8; PAYLOAD_LEN],
        sender: (u8, u8),
        now_us: u64,
        vehicle: &mut dyn FtpVehicle,
        out: &mut Vec<Reply>,
    ) {
        let h = Header::read(request);
        if h.opcode >= op::ACK {
            return; // a reply, not a request
        }
        // A resend of the request just answered: the same answer, nothing done twice.
        if let Some((seq, opcode, offset, from, reply)) = &self.last
            && *seq == h.seq
            && *opcode == h.opcode
            && *offset == h.offset
            && *from == sender
        {
            out.push(*reply);
            return;
        }
        self.expire(now_us);
        let mut p = *request;
        let reply = self.execute(h, &mut p, sender, now_us, vehicle);
        if let Some(mut reply_header) = reply {
            reply_header.seq = h.seq.wrapping_add(1);
            reply_header.write(&mut p);
            let r = Reply {
                payload: p,
                to: sender,
            };
            self.last = Some((h.seq, h.opcode, h.offset, sender, r));
            out.push(r);
        }
    }

    /// Execute `h`; `p` holds the request and becomes the reply. Returns the reply header
    /// (without its sequence number), or `None` when the reply is a burst stream.
    fn execute(
        &mut self,
        h: Header,
        p: &mut [u8; PAYLOAD_LEN],
        sender: (u8, u8),
        now_us: u64,
        vehicle: &mut dyn FtpVehicle,
    ) -> Option<Header> {
        let ack = |size: u8| Header {
            opcode: op::ACK,
            req_opcode: h.opcode,
            size,
            burst_complete: 0,
            ..h
        };
        let fail = |code: Nak, p: &mut [u8; PAYLOAD_LEN]| {
            nak(h, code, p);
            Some(Header::read(p))
        };
        if usize::from(h.size) > MAX_DATA {
            return fail(Nak::InvalidDataSize, p);
        }
        match h.opcode {
            op::NONE => Some(ack(h.size)),
            op::TERMINATE_SESSION => match self.session_of(sender, h.session) {
                Some(i) => {
                    let s = self.sessions[i].take();
                    if let Some(Session {
                        content:
                            Content::Upload {
                                upload,
                                applied,
                                skipped,
                            },
                        ..
                    }) = s
                    {
                        let ok = upload.complete();
                        self.reports.push(UploadReport {
                            applied,
                            skipped,
                            ok,
                        });
                        if !ok {
                            return fail(Nak::Fail, p);
                        }
                    }
                    Some(ack(0))
                }
                None => fail(Nak::InvalidSession, p),
            },
            op::RESET_SESSIONS => {
                self.sessions = Default::default();
                Some(ack(0))
            }
            op::LIST_DIRECTORY => {
                let path = data_str(p, h.size);
                match files::resolve(&path) {
                    Ok(Node::Dir(dir)) => {
                        let entries = files::list(dir, vehicle.params(), MAX_DATA);
                        let mut n = 0usize;
                        for e in entries.iter().skip(h.offset as usize) {
                            let text = match e {
                                DirEntry::Dir(name) => format!("D{name}"),
                                DirEntry::File(name, size) => format!("F{name}\t{size}"),
                            };
                            if n + text.len() + 1 > MAX_DATA {
                                break;
                            }
                            p[HEADER_LEN + n..HEADER_LEN + n + text.len()]
                                .copy_from_slice(text.as_bytes());
                            p[HEADER_LEN + n + text.len()] = 0;
                            n += text.len() + 1;
                        }
                        if n == 0 {
                            return fail(Nak::Eof, p);
                        }
                        Some(ack(n as u8))
                    }
                    Ok(_) | Err(PathError::NotFound) => fail(Nak::FileNotFound, p),
                    Err(PathError::Protected) => fail(Nak::FailFileProtected, p),
                }
            }
            op::OPEN_FILE_RO => {
                let path = data_str(p, h.size);
                let content = match files::resolve(&path) {
                    Ok(Node::ParamFile(query)) => {
                        let table = vehicle.params();
                        match pck::Query::parse(&query, table.len()) {
                            Ok(q) => pck::encode(table, q, MAX_DATA),
                            Err(_) => return fail(Nak::Fail, p),
                        }
                    }
                    Ok(Node::General) => files::metadata().general.clone(),
                    Ok(Node::Parameters) => files::metadata().parameters.clone(),
                    Ok(Node::Dir(_)) | Err(PathError::NotFound) => {
                        return fail(Nak::FileNotFound, p);
                    }
                    Err(PathError::Protected) => return fail(Nak::FailFileProtected, p),
                };
                let size = content.len() as u32;
                if self.open(sender, h.session, path, Content::Read(content), now_us) {
                    p[HEADER_LEN..HEADER_LEN + 4].copy_from_slice(&size.to_le_bytes());
                    Some(ack(4))
                } else {
                    fail(Nak::NoSessionsAvailable, p)
                }
            }
            op::CREATE_FILE | op::OPEN_FILE_WO => {
                let path = data_str(p, h.size);
                match files::resolve(&path) {
                    Ok(Node::ParamFile(q)) if q.is_empty() => {
                        let content = Content::Upload {
                            upload: Box::default(),
                            applied: 0,
                            skipped: 0,
                        };
                        if self.open(sender, h.session, path, content, now_us) {
                            p[HEADER_LEN..HEADER_LEN + 4].fill(0);
                            Some(ack(4))
                        } else {
                            fail(Nak::NoSessionsAvailable, p)
                        }
                    }
                    // Everything else in the tree is read-only.
                    Ok(_) | Err(PathError::Protected) => fail(Nak::FailFileProtected, p),
                    Err(PathError::NotFound) => fail(Nak::FailFileProtected, p),
                }
            }
            op::READ_FILE => {
                let Some(i) = self.session_of(sender, h.session) else {
                    return fail(Nak::InvalidSession, p);
                };
                let s = self.sessions[i].as_mut()?;
                s.last_us = now_us;
                let Content::Read(data) = &s.content else {
                    return fail(Nak::InvalidSession, p);
                };
                let ofs = h.offset as usize;
                if ofs >= data.len() {
                    return fail(Nak::Eof, p);
                }
                let n = (data.len() - ofs).min(MAX_DATA);
                p[HEADER_LEN..HEADER_LEN + n].copy_from_slice(&data[ofs..ofs + n]);
                Some(ack(n as u8))
            }
            op::BURST_READ_FILE => {
                let Some(i) = self.session_of(sender, h.session) else {
                    return fail(Nak::InvalidSession, p);
                };
                let s = self.sessions[i].as_mut()?;
                if !matches!(s.content, Content::Read(_)) {
                    return fail(Nak::InvalidSession, p);
                }
                s.last_us = now_us;
                s.burst = Some(Burst {
                    client_id: h.session,
                    offset: h.offset as usize,
                    seq: h.seq.wrapping_add(1),
                    chunk: 0,
                });
                None
            }
            op::WRITE_FILE => {
                let Some(i) = self.session_of(sender, h.session) else {
                    return fail(Nak::InvalidSession, p);
                };
                let data = p[HEADER_LEN..HEADER_LEN + usize::from(h.size)].to_vec();
                let s = self.sessions[i].as_mut()?;
                s.last_us = now_us;
                let Content::Upload {
                    upload,
                    applied,
                    skipped,
                } = &mut s.content
                else {
                    return fail(Nak::FailFileProtected, p);
                };
                let r = upload.write(h.offset as usize, &data, |e| {
                    let ok = Param::from_name(&e.name).is_some_and(|prm| {
                        vehicle.set_param(prm, e.value.for_kind(prm.def().kind))
                    });
                    if ok {
                        *applied += 1;
                    } else {
                        *skipped += 1;
                    }
                });
                if r.is_err() {
                    return fail(Nak::Fail, p);
                }
                p[HEADER_LEN..HEADER_LEN + 4].copy_from_slice(&u32::from(h.size).to_le_bytes());
                Some(ack(4))
            }
            op::CALC_FILE_CRC32 => {
                let path = data_str(p, h.size);
                let crc = match files::resolve(&path) {
                    Ok(Node::ParamFile(query)) => {
                        let table = vehicle.params();
                        match pck::Query::parse(&query, table.len()) {
                            Ok(q) => files::crc32(&pck::encode(table, q, MAX_DATA)),
                            Err(_) => return fail(Nak::Fail, p),
                        }
                    }
                    Ok(Node::General) => files::crc32(&files::metadata().general),
                    Ok(Node::Parameters) => files::crc32(&files::metadata().parameters),
                    Ok(Node::Dir(_)) | Err(PathError::NotFound) => {
                        return fail(Nak::FileNotFound, p);
                    }
                    Err(PathError::Protected) => return fail(Nak::FailFileProtected, p),
                };
                p[HEADER_LEN..HEADER_LEN + 4].copy_from_slice(&crc.to_le_bytes());
                Some(ack(4))
            }
            op::REMOVE_FILE
            | op::CREATE_DIRECTORY
            | op::REMOVE_DIRECTORY
            | op::TRUNCATE_FILE
            | op::RENAME => fail(Nak::FailFileProtected, p),
            // ListDirectoryWithTime (16) and anything newer: MAVSDK falls back on this NAK.
            _ => fail(Nak::UnknownCommand, p),
        }
    }

    /// Open session `client_id` for `owner`: it replaces the owner's session of that id, or of
    /// the same path (a retried open whose reply was lost); otherwise it takes the first free
    /// slot. False when every slot is busy.
    fn open(
        &mut self,
        owner: (u8, u8),
        client_id: u8,
        path: String,
        content: Content,
        now_us: u64,
    ) -> bool {
        let Some(slot) = self
            .sessions
            .iter()
            .position(|s| {
                s.as_ref().is_some_and(|s| {
                    s.owner == owner && (s.client_id == client_id || s.path == path)
                })
            })
            .or_else(|| self.sessions.iter().position(Option::is_none))
        else {
            return false;
        };
        self.sessions[slot] = Some(Session {
            owner,
            client_id,
            path,
            content,
            last_us: now_us,
            burst: None,
        });
        true
    }

    /// Send the next packets of the bursts in progress (round-robin, at most
    /// [`BURST_PACKETS_PER_POLL`]); close idle sessions.
    pub fn poll(&mut self, now_us: u64, out: &mut Vec<Reply>) {
        if self.sessions.iter().all(Option::is_none) {
            return;
        }
        self.expire(now_us);
        let mut budget = BURST_PACKETS_PER_POLL;
        let mut idle_rounds = 0;
        while budget > 0 && idle_rounds < MAX_SESSIONS {
            let i = self.next_burst;
            self.next_burst = (self.next_burst + 1) % MAX_SESSIONS;
            let Some(s) = self.sessions[i].as_mut() else {
                idle_rounds += 1;
                continue;
            };
            let (Some(b), Content::Read(data)) = (s.burst.as_mut(), &s.content) else {
                idle_rounds += 1;
                continue;
            };
            idle_rounds = 0;
            budget -= 1;
            s.last_us = now_us;
            let mut p = [0u8; PAYLOAD_LEN];
            let mut h = Header {
                seq: b.seq,
                session: b.client_id,
                opcode: op::ACK,
                size: 0,
                req_opcode: op::BURST_READ_FILE,
                burst_complete: 0,
                offset: b.offset as u32,
            };
            b.seq = b.seq.wrapping_add(1);
            if b.offset >= data.len() {
                // After the last data packet: EOF, and the burst is over.
                h.opcode = op::NAK;
                h.size = 1;
                h.burst_complete = 1;
                p[HEADER_LEN] = Nak::Eof as u8;
                s.burst = None;
            } else {
                let n = (data.len() - b.offset).min(MAX_DATA);
                p[HEADER_LEN..HEADER_LEN + n].copy_from_slice(&data[b.offset..b.offset + n]);
                h.size = n as u8;
                b.offset += n;
                b.chunk += n;
                if b.chunk >= BURST_CHUNK_BYTES && b.offset < data.len() {
                    h.burst_complete = 1;
                    s.burst = None;
                }
            }
            h.write(&mut p);
            out.push(Reply {
                payload: p,
                to: s.owner,
            });
        }
    }
}

#[cfg(test)]
mod tests;

//! The log protocol (LOG_REQUEST_LIST / LOG_ENTRY / LOG_REQUEST_DATA / LOG_DATA /
//! LOG_REQUEST_END / LOG_ERASE), sans-IO, as PX4 answers MAVSDK's LogFiles and QGroundControl's
//! log download: ids 0-based, one LOG_ENTRY with `num_logs = 0` when there is nothing, LOG_DATA
//! of 90 bytes at offsets that are multiples of 90 from the requested one, a short (or empty)
//! packet at the end.
//!
//! The logs themselves are behind [`LogSource`] (the runner's tlog directory). A list is a
//! snapshot: an entry's `size` is what the file held when the list was answered, and a download
//! serves exactly those bytes, so the download of the tlog being written is a byte-identical
//! prefix of the file. Before answering a list the server asks the source to flush, and answers
//! on the next poll, so that prefix includes everything logged up to the request.
//! Replies are paced: [`ENTRIES_PER_POLL`] LOG_ENTRY and [`DATA_PER_POLL`] LOG_DATA per tick.

use mavlink::dialects::common::{LOG_DATA_DATA, LOG_ENTRY_DATA, MavMessage};

/// One log as a list shows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogInfo {
    /// Bytes.
    pub size: u64,
    /// Last modification, Unix seconds (0 unknown).
    pub time_utc: u32,
}

/// Where the logs come from. The source keeps the list it last gave: ids index it.
pub trait LogSource {
    /// Make everything logged so far readable (flush the log being written) before the next
    /// [`LogSource::list`].
    fn request_flush(&mut self);
    /// Take a new list (oldest first), replacing the previous one.
    fn list(&mut self, out: &mut Vec<LogInfo>);
    /// Read log `id` of the last list from `ofs` into `buf`; bytes read (0 at its end or on error).
    fn read(&mut self, id: u16, ofs: u64, buf: &mut [u8]) -> usize;
    /// Delete the logs that can be deleted (not the one being written).
    fn erase_all(&mut self);
}

/// LOG_ENTRY sent per poll.
pub const ENTRIES_PER_POLL: usize = 4;
/// LOG_DATA sent per poll (about 0.7 MB/s at 1 kHz).
pub const DATA_PER_POLL: usize = 8;
/// Bytes in one LOG_DATA.
pub const DATA_LEN: usize = 90;

#[derive(Debug, Clone, Copy)]
struct Transfer {
    id: u16,
    ofs: u64,
    end: u64,
    /// Nothing sent yet (an empty range still gets its one empty packet).
    started: bool,
}

/// The log server of one link. See the module docs.
#[derive(Debug, Default)]
pub struct LogServer {
    entries: Vec<LogInfo>,
    listed: bool,
    /// A list to answer on the next poll: (first id, last id).
    list_pending: Option<(u16, u16)>,
    /// The next entry of the list being sent, and the last one.
    sending: Option<(u16, u16)>,
    /// A data request waiting for the list it needs.
    data_pending: Option<(u16, u32, u32)>,
    transfer: Option<Transfer>,
}

impl LogServer {
    /// Nothing requested.
    pub fn new() -> Self {
        LogServer {
            entries: Vec::with_capacity(16),
            ..Default::default()
        }
    }

    /// True while something is queued or streaming.
    pub fn busy(&self) -> bool {
        self.list_pending.is_some()
            || self.sending.is_some()
            || self.data_pending.is_some()
            || self.transfer.is_some()
    }

    /// Handle a log message addressed to this vehicle (others are ignored); true if it was one.
    pub fn handle(&mut self, m: &MavMessage, source: Option<&mut dyn LogSource>) -> bool {
        match m {
            MavMessage::LOG_REQUEST_LIST(d) => {
                if let Some(s) = source {
                    s.request_flush();
                }
                self.list_pending = Some((d.start, d.end));
                self.sending = None;
            }
            MavMessage::LOG_REQUEST_DATA(d) => {
                if !self.listed {
                    // PX4 lists first when asked for data before any list.
                    if let Some(s) = source {
                        s.request_flush();
                    }
                }
                self.data_pending = Some((d.id, d.ofs, d.count));
                self.transfer = None;
            }
            MavMessage::LOG_REQUEST_END(_) => {
                self.transfer = None;
                self.data_pending = None;
            }
            MavMessage::LOG_ERASE(_) => {
                if let Some(s) = source {
                    s.erase_all();
                }
                self.entries.clear();
                self.listed = false;
                self.transfer = None;
                self.sending = None;
            }
            _ => return false,
        }
        true
    }

    fn take_list(&mut self, source: &mut Option<&mut dyn LogSource>) {
        self.entries.clear();
        if let Some(s) = source.as_mut() {
            s.list(&mut self.entries);
        }
        self.entries.truncate(usize::from(u16::MAX));
        self.listed = true;
    }

    fn entry(&self, id: u16) -> LOG_ENTRY_DATA {
        let n = self.entries.len() as u16;
        let e = self
            .entries
            .get(usize::from(id))
            .copied()
            .unwrap_or(LogInfo {
                size: 0,
                time_utc: 0,
            });
        LOG_ENTRY_DATA {
            time_utc: e.time_utc,
            size: e.size.min(u64::from(u32::MAX)) as u32,
            id,
            num_logs: n,
            last_log_num: n.saturating_sub(1),
        }
    }

    /// Send what is due: the list entries, then the data of the transfer in progress.
    pub fn poll(&mut self, mut source: Option<&mut dyn LogSource>, out: &mut Vec<MavMessage>) {
        if !self.busy() {
            return;
        }
        if let Some((start, end)) = self.list_pending.take() {
            self.take_list(&mut source);
            if self.entries.is_empty() {
                // Nothing to list: one entry saying so, or the client waits for ever.
                out.push(MavMessage::LOG_ENTRY(self.entry(0)));
            } else {
                let last = (self.entries.len() - 1) as u16;
                if start <= last {
                    self.sending = Some((start, end.min(last)));
                }
            }
        }
        if let Some((next, last)) = self.sending {
            let stop = last.min(next.saturating_add(ENTRIES_PER_POLL as u16 - 1));
            for id in next..=stop {
                out.push(MavMessage::LOG_ENTRY(self.entry(id)));
            }
            self.sending = (stop < last).then(|| (stop + 1, last));
        }
        if let Some((id, ofs, count)) = self.data_pending.take() {
            if !self.listed {
                self.take_list(&mut source);
            }
            let size = self.entries.get(usize::from(id)).map_or(0, |e| e.size);
            let ofs = u64::from(ofs);
            let end = size.min(ofs.saturating_add(u64::from(count)));
            self.transfer = Some(Transfer {
                id,
                ofs,
                end,
                started: false,
            });
        }
        let Some(t) = self.transfer.as_mut() else {
            return;
        };
        for _ in 0..DATA_PER_POLL {
            let mut data = [0u8; DATA_LEN];
            let want = (t.end.saturating_sub(t.ofs)).min(DATA_LEN as u64) as usize;
            let n = match source.as_mut() {
                Some(s) if want > 0 => s.read(t.id, t.ofs, &mut data[..want]),
                _ => 0,
            };
            if n == 0 && t.started {
                // The end (or the file went away): the short packet was the last.
                self.transfer = None;
                return;
            }
            out.push(MavMessage::LOG_DATA(LOG_DATA_DATA {
                ofs: t.ofs.min(u64::from(u32::MAX)) as u32,
                id: t.id,
                count: n as u8,
                data,
            }));
            t.started = true;
            t.ofs += n as u64;
            if n < DATA_LEN {
                self.transfer = None;
                return;
            }
            if t.ofs >= t.end {
                // A full last packet: the range is done (the client asked for it exactly).
                self.transfer = None;
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{LOG_REQUEST_DATA_DATA, LOG_REQUEST_LIST_DATA};

    struct Files {
        logs: Vec<Vec<u8>>,
        flushed: usize,
    }

    impl LogSource for Files {
        fn request_flush(&mut self) {
            self.flushed += 1;
        }
        fn list(&mut self, out: &mut Vec<LogInfo>) {
            out.extend(self.logs.iter().map(|l| LogInfo {
                size: l.len() as u64,
                time_utc: 1_700_000_000,
            }));
        }
        fn read(&mut self, id: u16, ofs: u64, buf: &mut [u8]) -> usize {
            let Some(l) = self.logs.get(usize::from(id)) else {
                return 0;
            };
            let ofs = (ofs as usize).min(l.len());
            let n = buf.len().min(l.len() - ofs);
            buf[..n].copy_from_slice(&l[ofs..ofs + n]);
            n
        }
        fn erase_all(&mut self) {
            self.logs.clear();
        }
    }

    fn list_req() -> MavMessage {
        MavMessage::LOG_REQUEST_LIST(LOG_REQUEST_LIST_DATA {
            start: 0,
            end: 0xFFFF,
            target_system: 1,
            target_component: 1,
        })
    }

    fn data_req(id: u16, ofs: u32, count: u32) -> MavMessage {
        MavMessage::LOG_REQUEST_DATA(LOG_REQUEST_DATA_DATA {
            ofs,
            count,
            id,
            target_system: 1,
            target_component: 1,
        })
    }

    #[test]
    fn no_logs_is_one_entry_saying_so() {
        let mut s = LogServer::new();
        let mut out = Vec::new();
        assert!(s.handle(&list_req(), None));
        s.poll(None, &mut out);
        assert_eq!(out.len(), 1);
        let MavMessage::LOG_ENTRY(e) = &out[0] else {
            panic!()
        };
        assert_eq!((e.num_logs, e.id, e.size), (0, 0, 0));
    }

    #[test]
    fn a_list_is_flushed_first_paced_and_zero_based() {
        let mut f = Files {
            logs: (0..6).map(|i| vec![i as u8; 100 * i + 1]).collect(),
            flushed: 0,
        };
        let mut s = LogServer::new();
        s.handle(&list_req(), Some(&mut f));
        assert_eq!(f.flushed, 1, "flush asked before the list is taken");
        let mut ids = Vec::new();
        for _ in 0..4 {
            let mut out = Vec::new();
            s.poll(Some(&mut f), &mut out);
            assert!(out.len() <= ENTRIES_PER_POLL);
            for m in out {
                let MavMessage::LOG_ENTRY(e) = m else {
                    panic!()
                };
                assert_eq!((e.num_logs, e.last_log_num), (6, 5));
                assert_eq!(u64::from(e.size), 100 * u64::from(e.id) + 1);
                ids.push(e.id);
            }
        }
        assert_eq!(ids, vec![0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn data_comes_in_90_byte_packets_and_is_byte_identical() {
        let log: Vec<u8> = (0..1000u32).map(|i| (i * 7 % 251) as u8).collect();
        let mut f = Files {
            logs: vec![log.clone()],
            flushed: 0,
        };
        let mut s = LogServer::new();
        s.handle(&list_req(), Some(&mut f));
        s.poll(Some(&mut f), &mut Vec::new());
        // MAVSDK asks in chunks; ask for the whole rest from 180.
        s.handle(&data_req(0, 180, 0xFFFF_FFFF), Some(&mut f));
        let mut got = Vec::new();
        for _ in 0..50 {
            let mut out = Vec::new();
            s.poll(Some(&mut f), &mut out);
            assert!(out.len() <= DATA_PER_POLL);
            for m in out {
                let MavMessage::LOG_DATA(d) = m else { panic!() };
                assert_eq!(d.ofs as usize, 180 + got.len());
                assert_eq!(d.ofs % 90, 0);
                got.extend_from_slice(&d.data[..usize::from(d.count)]);
            }
        }
        assert_eq!(got, log[180..]);
        assert!(!s.busy());
        // Past the end: one empty packet.
        s.handle(&data_req(0, 2000, 90), Some(&mut f));
        let mut out = Vec::new();
        s.poll(Some(&mut f), &mut out);
        assert_eq!(out.len(), 1);
        let MavMessage::LOG_DATA(d) = &out[0] else {
            panic!()
        };
        assert_eq!(d.count, 0);
    }

    #[test]
    fn a_download_stops_at_the_listed_size_though_the_log_grows() {
        let mut f = Files {
            logs: vec![vec![1u8; 200]],
            flushed: 0,
        };
        let mut s = LogServer::new();
        s.handle(&list_req(), Some(&mut f));
        s.poll(Some(&mut f), &mut Vec::new());
        f.logs[0].extend_from_slice(&[2u8; 300]); // written after the list
        s.handle(&data_req(0, 0, 0xFFFF_FFFF), Some(&mut f));
        let mut got = Vec::new();
        for _ in 0..10 {
            let mut out = Vec::new();
            s.poll(Some(&mut f), &mut out);
            for m in out {
                let MavMessage::LOG_DATA(d) = m else { panic!() };
                got.extend_from_slice(&d.data[..usize::from(d.count)]);
            }
        }
        assert_eq!(got, vec![1u8; 200]);
    }
}

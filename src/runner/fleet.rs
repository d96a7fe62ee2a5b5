//! The live fleet: N stations (one per vehicle) in one process, on a fixed set of tick threads.
//!
//! Each tick thread owns a group of stations, their sockets and their tlogs, and one timer
//! ([`Waiter`]): no lock and no allocation on the tick path, no message between threads (except
//! with `--gcs-local-shared`, where the thread owning the shared GCS socket hands frames for
//! another thread's vehicles to it through a bounded queue). One vehicle is a fleet of one.
//!
//! Pacing: the thread's k-th tick is due at `epoch + k * dt / speed` (a fixed start: the rate never
//! drifts). When a tick is due every station of the group ticks once, in order; each station's
//! lateness is the time its tick starts after the deadline. Between ticks the thread waits for
//! the deadline or a datagram; a thread behind schedule still reads its sockets between two ticks,
//! so a datagram is answered within one tick at any speed (`--speed max` ticks back to back).
//!
//! Receive budget: a link reads at most [`RX_BUDGET`] datagrams per tick; the rest wait in the
//! kernel's buffer until the next tick (counted as budget stops). A flood on one vehicle's port
//! thus costs the other vehicles of its thread at most that many datagrams' work per tick.

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use super::config::VehicleConfig;
use super::live::Tlog;
use super::station::{LinkOutput, Output, Station, link_name};
use super::wait::Waiter;
use crate::link::LinkKind;

/// Datagrams one link reads per tick at most; the rest wait for the next tick.
pub const RX_BUDGET: u32 = 16;
/// Ticks later than this behind schedule are dropped (the vehicles slow instead of racing).
const MAX_CATCH_UP: Duration = Duration::from_millis(500);
/// Frames for another thread's vehicle waiting in its queue (`--gcs-local-shared`).
const INBOX: usize = 4096;
/// The largest datagram sent: frames are packed up to this (below a 1500-byte Ethernet MTU
/// with IP and UDP headers).
pub const MAX_DATAGRAM: usize = 1400;
/// At most this many frames per datagram (the shortest frame is 12 bytes).
const MAX_PACKED: usize = 128;
/// The longest MAVLink frame (v2, 255-byte payload, signed).
const MAX_FRAME: usize = 280;

/// One vehicle of the fleet, ready to run.
pub struct Member {
    /// Its identity and addresses.
    pub config: VehicleConfig,
    /// Its station (vehicle and links).
    pub station: Station,
    /// Its tlogs: GCS link, API link.
    pub tlogs: [Tlog; 2],
}

/// How the fleet runs.
#[derive(Debug, Clone)]
pub struct FleetOptions {
    /// Times real time; infinite: as fast as the CPU allows.
    pub speed: f64,
    /// Stop after this much vehicle time (us).
    pub end_us: Option<u64>,
    /// Print every vehicle's statistics every 10 s and at exit.
    pub stats: bool,
    /// Tick threads (at least 1, at most one per vehicle).
    pub threads: usize,
    /// One GCS socket for every vehicle, routing by target system.
    pub gcs_shared: Option<SocketAddr>,
    /// Wall clock (Unix us) at vehicle time 0: tlog stamps are this plus vehicle time.
    pub unix_start_us: u64,
    /// Run the tick threads under SCHED_FIFO at this priority (only at `--speed` 1 or below: a
    /// faster run may keep its thread busy, which must not starve its own clients).
    pub realtime_priority: Option<i32>,
    /// When the process started (the first heartbeats' delay is logged from it).
    pub started: Instant,
}

/// Tick lateness histogram: 10 us buckets up to 100 ms (fixed size: no allocation per tick).
pub struct Lateness {
    buckets: Box<[u32]>,
    count: u64,
    max_us: u64,
}

impl Default for Lateness {
    fn default() -> Self {
        Lateness {
            buckets: vec![0; 10_001].into_boxed_slice(),
            count: 0,
            max_us: 0,
        }
    }
}

impl Lateness {
    const BUCKET_US: u64 = 10;

    /// Count one tick `late` after its deadline.
    pub fn record(&mut self, late: Duration) {
        let us = late.as_micros() as u64;
        let i = ((us / Self::BUCKET_US) as usize).min(self.buckets.len() - 1);
        self.buckets[i] += 1;
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// The `q` quantile (us, rounded up to the bucket).
    pub fn quantile_us(&self, q: f64) -> u64 {
        let want = ((self.count as f64 * q).ceil() as u64).max(1);
        let mut acc = 0u64;
        for (i, n) in self.buckets.iter().enumerate() {
            acc += u64::from(*n);
            if acc >= want {
                return ((i as u64 + 1) * Self::BUCKET_US).min(self.max_us.max(Self::BUCKET_US));
            }
        }
        self.max_us
    }

    /// The largest lateness (us).
    pub fn max_us(&self) -> u64 {
        self.max_us
    }

    /// Ticks counted.
    pub fn count(&self) -> u64 {
        self.count
    }
}

/// One link's socket, tlog and counters.
struct Wire {
    kind: LinkKind,
    /// Sends (and receives, unless `shared`): non-blocking.
    socket: UdpSocket,
    /// The shared GCS socket: another part of the thread (or another thread) reads it.
    shared: bool,
    tlog: Tlog,
    sent: u64,
    dropped: u64,
    /// Readiness reported and not yet read to `WouldBlock`.
    pending: bool,
    /// Datagrams this link may still read before the next tick.
    budget: u32,
    /// Ticks on which the budget ran out with datagrams waiting.
    budget_stops: u64,
    /// The datagram being packed (capacity [`MAX_DATAGRAM`], kept: no allocation per tick).
    pack: Vec<u8>,
    /// Where each packed frame starts, and its tlog stamp.
    offsets: [u16; MAX_PACKED],
    stamps: [u64; MAX_PACKED],
    /// Frames packed.
    packed: usize,
    /// Where the packed frames go (the link's peers when the first was packed).
    pack_dests: [Option<SocketAddr>; MAX_DESTS],
    /// When the first packed frame was packed (faster than real time a datagram collects the
    /// frames of several ticks, up to [`HOLD_WALL`]).
    pack_since: Option<Instant>,
}

/// The most destinations a link sends to (its peers; `link::peers` keeps at most 4).
const MAX_DESTS: usize = 8;
/// Faster than real time, frames wait at most this long (wall clock) to fill a datagram: at
/// `--speed 200` a tick is 5 us of wall time and most ticks send one frame or none, so sending
/// each tick's frames at once cost a system call per frame (a third of the tick thread's time)
/// and flooded the client with tiny datagrams. One wall millisecond is one tick at speed 1.
const HOLD_WALL: Duration = Duration::from_millis(1);

impl Wire {
    /// Log the frames that came in, send the frames to send; a frame is logged only once it went
    /// out (one that could not be sent is counted as dropped, not logged). Frames to the same
    /// peers are packed into datagrams of at most [`MAX_DATAGRAM`] bytes (MAVLink over UDP allows
    /// several frames per datagram; every client here reads them all): a 100-vehicle fleet makes
    /// a fraction of the system calls. With `hold`, the last datagram is kept to be filled by
    /// later ticks ([`Wire::flush_if_old`] sends it).
    fn transmit(&mut self, out: &LinkOutput, stamp_us: u64, hold: bool) {
        let mut rx = out.rx_frames().peekable();
        if rx.peek().is_some() {
            // The tlog keeps its order: what waits to be sent is sent (and logged) first.
            self.flush_pack();
        }
        for f in rx {
            self.tlog.write(stamp_us, f);
        }
        // Every peer of the link gets every datagram (link::peers).
        let dests = out.dests();
        let same = dests.len() <= MAX_DESTS
            && self.pack_dests.iter().flatten().count() == dests.len()
            && dests
                .iter()
                .zip(self.pack_dests.iter())
                .all(|(d, p)| Some(*d) == *p);
        if !same {
            self.flush_pack();
            self.pack_dests = [None; MAX_DESTS];
            for (p, d) in self.pack_dests.iter_mut().zip(dests) {
                *p = Some(*d);
            }
        }
        for f in out.tx_frames() {
            if self.pack.len() + f.len() > MAX_DATAGRAM || self.packed == MAX_PACKED {
                self.flush_pack();
            }
            if self.packed == 0 {
                self.pack_since = hold.then(Instant::now);
            }
            self.offsets[self.packed] = self.pack.len() as u16;
            self.stamps[self.packed] = stamp_us;
            self.pack.extend_from_slice(f);
            self.packed += 1;
        }
        if !hold {
            self.flush_pack();
        }
    }

    /// Send the held datagram if it waited [`HOLD_WALL`].
    fn flush_if_old(&mut self, now: Instant) {
        if self
            .pack_since
            .is_some_and(|t| now.saturating_duration_since(t) >= HOLD_WALL)
        {
            self.flush_pack();
        }
    }

    fn flush_pack(&mut self) {
        self.pack_since = None;
        if self.packed == 0 {
            return;
        }
        let n = self.packed as u64;
        let mut reached = false;
        for dest in self.pack_dests.iter().flatten() {
            reached |= self.socket.send_to(&self.pack, dest).is_ok();
        }
        if reached {
            self.sent += n;
            for i in 0..self.packed {
                let start = usize::from(self.offsets[i]);
                let end = if i + 1 < self.packed {
                    usize::from(self.offsets[i + 1])
                } else {
                    self.pack.len()
                };
                self.tlog.write(self.stamps[i], &self.pack[start..end]);
            }
        } else {
            self.dropped += n;
        }
        self.pack.clear();
        self.packed = 0;
    }
}

/// One vehicle on its thread.
struct Slot {
    /// Position in the fleet (vehicle i: instance base + i).
    index: usize,
    config: VehicleConfig,
    station: Station,
    wires: [Wire; 2],
    lateness: Lateness,
    unix_start_us: u64,
    /// Faster than real time: datagrams collect several ticks' frames (see [`HOLD_WALL`]).
    hold: bool,
}

impl Slot {
    fn stamp_us(&self) -> u64 {
        self.unix_start_us + self.station.vehicle().time_us()
    }

    fn transmit(wires: &mut [Wire; 2], output: &Output, stamp_us: u64, hold: bool) {
        for w in wires.iter_mut() {
            w.transmit(output.link(w.kind), stamp_us, hold);
        }
    }

    /// One tick at wall time `now`.
    fn tick(&mut self, now: Instant) {
        if self.station.take_log_flush_request() {
            // The log protocol lists the tlogs on this tick: all they hold so far.
            for w in self.wires.iter_mut() {
                w.flush_pack();
                w.tlog.flush();
            }
        }
        // Stamped at the tick's start (the step is 1 ms: the tlog's order is unchanged).
        let stamp = self.stamp_us();
        let out = self.station.tick();
        Self::transmit(&mut self.wires, out, stamp, self.hold);
        self.harden_checks(stamp);
        for w in self.wires.iter_mut() {
            if w.pending && w.budget == 0 {
                w.budget_stops += 1;
            }
            w.budget = RX_BUDGET;
            if self.hold {
                w.flush_if_old(now);
            }
            w.tlog.pump(now);
        }
    }

    fn on_datagram(&mut self, link: usize, datagram: &[u8], from: SocketAddr) {
        let stamp = self.stamp_us();
        let kind = self.wires[link].kind;
        let out = self.station.on_datagram(kind, datagram, from);
        Self::transmit(&mut self.wires, out, stamp, self.hold);
    }

    /// A tlog that stopped is told to every peer (STATUSTEXT CRITICAL); a key set by
    /// SETUP_SIGNING is written to the key file.
    fn harden_checks(&mut self, stamp: u64) {
        for k in 0..self.wires.len() {
            if let Some(e) = self.wires[k].tlog.take_failure() {
                let text = format!(
                    "{} tlog write failed, logging stopped: {e}",
                    link_name(self.wires[k].kind)
                );
                tracing::error!("vehicle {}: {text}", self.index);
                let out = self
                    .station
                    .announce(crate::autopilot::Severity::Critical, &text);
                Self::transmit(&mut self.wires, out, stamp, false);
            }
        }
        if self.station.take_key_change() {
            super::live::save_signing_key(self.config.signing_key.as_deref(), &self.station);
        }
    }

    /// Read `link` until `WouldBlock` or its budget runs out.
    fn drain(&mut self, link: usize, buf: &mut [u8]) {
        while self.wires[link].pending && self.wires[link].budget > 0 {
            match self.wires[link].socket.recv_from(buf) {
                Ok((n, from)) => {
                    self.wires[link].budget -= 1;
                    self.on_datagram(link, &buf[..n], from);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    self.wires[link].pending = false;
                }
                // ICMP port unreachable from an earlier send and the like: read on.
                Err(_) => {}
            }
        }
    }
}

/// A frame for a vehicle on another thread (`--gcs-local-shared`).
struct Routed {
    slot: u16,
    from: SocketAddr,
    len: u16,
    bytes: [u8; MAX_FRAME],
}

/// Where each system id's vehicle runs: (thread, slot).
type Routes = [Option<(u16, u16)>; 256];

/// The shared GCS socket, read by thread 0.
struct SharedGcs {
    socket: UdpSocket,
    routes: Box<Routes>,
    /// Queues to the other threads (index = thread; thread 0's is unused).
    outboxes: Vec<Option<SyncSender<Routed>>>,
    pending: bool,
    budget: u32,
    full_budget: u32,
    budget_stops: u64,
    /// Frames dropped because another thread's queue was full.
    queue_full: u64,
    /// Frames for a system id no vehicle has.
    unrouted: u64,
}

/// One thread's state and loop.
struct Group {
    thread: usize,
    slots: Vec<Slot>,
    waiter: Waiter,
    shared: Option<SharedGcs>,
    inbox: Option<Receiver<Routed>>,
    dropped_ticks: u64,
    ticks: u64,
}

/// Statistics of one vehicle, for the report at exit.
#[derive(Debug, Clone)]
pub struct VehicleReport {
    /// Position in the fleet.
    pub index: usize,
    /// System id.
    pub system_id: u8,
    /// Tick lateness p50 / p99 / max (us).
    pub p50_us: u64,
    /// p99 (us).
    pub p99_us: u64,
    /// max (us).
    pub max_us: u64,
    /// Ticks run.
    pub ticks: u64,
    /// Vehicle time over wall time.
    pub rtf: f64,
    /// Ticks dropped (its thread fell behind by more than the catch-up limit).
    pub dropped_ticks: u64,
    /// Ticks on which a link's receive budget ran out (GCS, API).
    pub budget_stops: [u64; 2],
}

fn stats_line(r: &VehicleReport, speed: f64, fleet: bool) -> String {
    let who = if fleet {
        format!("vehicle {} (sysid {}): ", r.index, r.system_id)
    } else {
        String::new()
    };
    let requested = if speed.is_finite() {
        format!("{speed}")
    } else {
        "max".to_owned()
    };
    format!(
        "stats: {who}tick lateness p50 {} us, p99 {} us, max {} us over {} ticks; real-time factor {:.4} (requested {}), {} ticks dropped; receive budget ran out on {} GCS / {} API ticks",
        r.p50_us,
        r.p99_us,
        r.max_us,
        r.ticks,
        r.rtf,
        requested,
        r.dropped_ticks,
        r.budget_stops[0],
        r.budget_stops[1]
    )
}

impl Group {
    fn report(&self, slot: &Slot, wall0: Instant, vt0: u64) -> VehicleReport {
        let wall_s = wall0.elapsed().as_secs_f64();
        let vt_s = (slot.station.vehicle().time_us().saturating_sub(vt0)) as f64 * 1e-6;
        VehicleReport {
            index: slot.index,
            system_id: slot.config.system_id,
            p50_us: slot.lateness.quantile_us(0.5),
            p99_us: slot.lateness.quantile_us(0.99),
            max_us: slot.lateness.max_us(),
            ticks: slot.lateness.count(),
            rtf: if wall_s > 0.0 { vt_s / wall_s } else { 0.0 },
            dropped_ticks: self.dropped_ticks,
            budget_stops: [slot.wires[0].budget_stops, slot.wires[1].budget_stops],
        }
    }

    /// Read what the shared GCS socket holds (thread 0 only), routing each frame by its target.
    fn drain_shared(&mut self, buf: &mut [u8]) {
        let Some(sh) = self.shared.as_mut() else {
            return;
        };
        while sh.pending && sh.budget > 0 {
            let (n, from) = match sh.socket.recv_from(buf) {
                Ok(r) => r,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    sh.pending = false;
                    break;
                }
                Err(_) => continue,
            };
            sh.budget -= 1;
            let slots = &mut self.slots;
            crate::link::codec::decode_datagram(&buf[..n], |fr| {
                let target = match &fr.body {
                    crate::link::codec::Body::Command(c) => c.target_system,
                    crate::link::codec::Body::Message(m) => {
                        mavlink::Message::target_system_id(m.as_ref()).unwrap_or(0)
                    }
                    crate::link::codec::Body::Undecodable { .. } => 0,
                };
                let mut deliver = |thread: u16, slot: u16| {
                    if thread == 0 {
                        if let Some(s) = slots.get_mut(usize::from(slot)) {
                            s.on_datagram(0, &fr.raw, from);
                        }
                    } else if let Some(Some(tx)) = sh.outboxes.get(usize::from(thread))
                        && fr.raw.len() <= MAX_FRAME
                    {
                        let mut r = Routed {
                            slot,
                            from,
                            len: fr.raw.len() as u16,
                            bytes: [0; MAX_FRAME],
                        };
                        r.bytes[..fr.raw.len()].copy_from_slice(&fr.raw);
                        if let Err(TrySendError::Full(_)) = tx.try_send(r) {
                            sh.queue_full += 1;
                        }
                    }
                };
                if target == 0 {
                    for &(t, s) in sh.routes.iter().flatten() {
                        deliver(t, s);
                    }
                } else if let Some((t, s)) = sh.routes[usize::from(target)] {
                    deliver(t, s);
                } else {
                    sh.unrouted += 1;
                }
            });
        }
    }

    fn drain_inbox(&mut self) {
        let Some(rx) = self.inbox.as_ref() else {
            return;
        };
        for _ in 0..INBOX {
            let Ok(r) = rx.try_recv() else {
                break;
            };
            if let Some(s) = self.slots.get_mut(usize::from(r.slot)) {
                s.on_datagram(0, &r.bytes[..usize::from(r.len)], r.from);
            }
        }
    }

    fn run(mut self, opts: &FleetOptions, stop: &AtomicBool) -> Vec<VehicleReport> {
        let tick_wall = if opts.speed.is_finite() {
            Duration::from_secs_f64(
                self.slots
                    .first()
                    .map(|s| s.station.vehicle().dt_s())
                    .unwrap_or(1e-3)
                    / opts.speed,
            )
        } else {
            Duration::ZERO
        };
        let fleet = opts.threads > 1
            || self.slots.len() > 1
            || self.slots.first().is_some_and(|s| s.index > 0);
        let wall0 = Instant::now();
        let vt0 = self
            .slots
            .first()
            .map(|s| s.station.vehicle().time_us())
            .unwrap_or(0);
        let mut epoch = Instant::now();
        let mut since_epoch: u64 = 0;
        let mut next_deadline = epoch + tick_wall;
        let mut last_stats = Instant::now();
        let mut buf = vec![0u8; 65_536];
        loop {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            // Faster than real time, the transfer protocols' retries run on the wall clock (they
            // wait for a client's round trip).
            if opts.speed > 1.0 {
                let wall_us = wall0.elapsed().as_micros() as u64;
                for slot in self.slots.iter_mut() {
                    slot.station.set_transfer_clock(wall_us);
                }
            }
            // Datagrams first: each link up to its budget.
            for slot in self.slots.iter_mut() {
                for link in 0..2 {
                    if !slot.wires[link].shared {
                        slot.drain(link, &mut buf);
                    }
                }
            }
            self.drain_shared(&mut buf);
            self.drain_inbox();

            let now = Instant::now();
            if now >= next_deadline {
                for slot in self.slots.iter_mut() {
                    // At `--speed max` there is no deadline: every tick counts as on time.
                    let (t, late) = if tick_wall > Duration::ZERO {
                        let t = Instant::now();
                        (t, t.saturating_duration_since(next_deadline))
                    } else {
                        (now, Duration::ZERO)
                    };
                    slot.lateness.record(late);
                    slot.tick(t);
                }
                if let Some(sh) = self.shared.as_mut() {
                    if sh.pending && sh.budget == 0 {
                        sh.budget_stops += 1;
                    }
                    sh.budget = sh.full_budget;
                }
                self.ticks += 1;
                since_epoch += 1;
                next_deadline = epoch + tick_wall.mul_f64(since_epoch as f64 + 1.0);
                let now = Instant::now();
                if tick_wall > Duration::ZERO && now > next_deadline + MAX_CATCH_UP {
                    // Far behind (suspended, overloaded): restart the schedule from now.
                    let behind = now.duration_since(next_deadline);
                    self.dropped_ticks += (behind.as_secs_f64() / tick_wall.as_secs_f64()) as u64;
                    epoch = now;
                    since_epoch = 0;
                    next_deadline = epoch + tick_wall;
                    tracing::warn!(
                        "tick thread {}: fell {:.0} ms behind real time; schedule restarted",
                        self.thread,
                        behind.as_secs_f64() * 1e3
                    );
                }
                let done = opts.end_us.is_some_and(|e| {
                    self.slots
                        .iter()
                        .all(|s| s.station.vehicle().time_us() >= e)
                });
                if done {
                    break;
                }
                if opts.stats && last_stats.elapsed() >= Duration::from_secs(10) {
                    last_stats = Instant::now();
                    for s in &self.slots {
                        tracing::info!(
                            "{}",
                            stats_line(&self.report(s, wall0, vt0), opts.speed, fleet)
                        );
                        for kind in [LinkKind::Gcs, LinkKind::Api] {
                            tracing::info!(
                                "stats: {} link: {}",
                                link_name(kind),
                                s.station.link(kind).guard().stats().summary()
                            );
                        }
                    }
                }
            }
            // Anything left to read within its budget: read it before waiting.
            let readable = self.slots.iter().any(|s| {
                s.wires
                    .iter()
                    .any(|w| w.pending && w.budget > 0 && !w.shared)
            }) || self
                .shared
                .as_ref()
                .is_some_and(|s| s.pending && s.budget > 0);
            let behind = Instant::now() >= next_deadline;
            let deadline = (!readable && !behind).then_some(next_deadline);
            let Group {
                slots,
                shared,
                waiter,
                ..
            } = &mut self;
            let r = waiter.wait_until(deadline, |token| {
                if token == SHARED_TOKEN {
                    if let Some(s) = shared.as_mut() {
                        s.pending = true;
                    }
                } else if let Some(s) = slots.get_mut(token / 2) {
                    s.wires[token % 2].pending = true;
                }
            });
            if let Err(e) = r {
                tracing::error!("tick thread {}: waiting failed: {e}", self.thread);
                break;
            }
        }
        let reports: Vec<VehicleReport> = self
            .slots
            .iter()
            .map(|s| self.report(s, wall0, vt0))
            .collect();
        for s in self.slots.iter_mut() {
            super::live::save_signing_key(s.config.signing_key.as_deref(), &s.station);
            for w in s.wires.iter_mut() {
                let name = link_name(w.kind);
                w.flush_pack();
                if let Err(e) = w.tlog.finish(name) {
                    tracing::warn!("vehicle {}: {name} tlog: {e:#}", s.index);
                }
                let st = s.station.link(w.kind).stats();
                let who = if fleet {
                    format!("vehicle {}: ", s.index)
                } else {
                    String::new()
                };
                tracing::info!(
                    "{who}{name} link: {} datagrams / {} frames in, {} frames out, {} dropped (socket full or unreachable)",
                    st.rx_datagrams,
                    st.rx_frames,
                    w.sent,
                    w.dropped
                );
                tracing::info!(
                    "{who}{name} link: {}",
                    s.station.link(w.kind).guard().stats().summary()
                );
            }
        }
        if let Some(sh) = &self.shared {
            tracing::info!(
                "shared GCS socket: {} frames for unknown systems, {} dropped on full queues, receive budget ran out on {} ticks",
                sh.unrouted,
                sh.queue_full,
                sh.budget_stops
            );
        }
        if !fleet && let Some(s) = self.slots.first() {
            tracing::info!(
                "stopped at vehicle time {:.1} s",
                s.station.vehicle().time_us() as f64 * 1e-6
            );
        }
        reports
    }
}

/// Token of the shared GCS socket in thread 0's waiter.
const SHARED_TOKEN: usize = usize::MAX >> 1;

fn bind(what: &str, addr: SocketAddr) -> Result<UdpSocket> {
    let s = UdpSocket::bind(addr).with_context(|| format!("binding the {what} link to {addr}"))?;
    s.set_nonblocking(true)?;
    widen_receive_buffer(&s);
    Ok(s)
}

/// The receive buffer asked for each link's socket (the kernel doubles it, up to
/// `net.core.rmem_max`). Its default (about 208 kB) holds three 65 kB datagrams: under a flood
/// of them a client's frames were dropped by the kernel (14 on one link in a 67 s hostile run)
/// while the receive budget left the rest for the next tick. Kernel memory, not the process's.
const RECEIVE_BUFFER_BYTES: libc::c_int = 2 << 20;

/// Best effort: a kernel that refuses keeps its default.
fn widen_receive_buffer(s: &UdpSocket) {
    use std::os::fd::AsRawFd;
    let v = RECEIVE_BUFFER_BYTES;
    // SAFETY: a valid socket descriptor and a c_int option value of the size given.
    let _ = unsafe {
        libc::setsockopt(
            s.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&v as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
}

/// Bind every member's sockets, announce each vehicle (first tick: every stream once), then
/// run the tick threads until `stop` is set or every vehicle reached the end. Returns every
/// vehicle's statistics, in fleet order.
pub fn run(
    members: Vec<Member>,
    opts: &FleetOptions,
    stop: Arc<AtomicBool>,
) -> Result<Vec<VehicleReport>> {
    let n = members.len();
    anyhow::ensure!(n > 0, "no vehicle to run");
    let threads = opts.threads.clamp(1, n);
    let shared_socket = match opts.gcs_shared {
        Some(addr) => Some(bind("shared GCS", addr)?),
        None => None,
    };
    let mut groups: Vec<Vec<Slot>> = (0..threads).map(|_| Vec::new()).collect();
    let mut routes: Box<Routes> = Box::new([None; 256]);
    for (index, m) in members.into_iter().enumerate() {
        let Member {
            config,
            mut station,
            tlogs,
        } = m;
        let [tlog_gcs, tlog_api] = tlogs;
        let gcs = match &shared_socket {
            Some(s) => s.try_clone().context("cloning the shared GCS socket")?,
            None => bind(&format!("vehicle {index} GCS"), config.gcs_local)?,
        };
        let api = bind(&format!("vehicle {index} API"), config.api_local)?;
        let wire = |kind, socket, shared, tlog| Wire {
            kind,
            socket,
            shared,
            tlog,
            sent: 0,
            dropped: 0,
            pending: true,
            budget: RX_BUDGET,
            budget_stops: 0,
            pack: Vec::with_capacity(MAX_DATAGRAM),
            offsets: [0; MAX_PACKED],
            stamps: [0; MAX_PACKED],
            packed: 0,
            pack_dests: [None; MAX_DESTS],
            pack_since: None,
        };
        let mut wires = [
            wire(LinkKind::Gcs, gcs, shared_socket.is_some(), tlog_gcs),
            wire(LinkKind::Api, api, false, tlog_api),
        ];
        // First heartbeat (and every stream) at once.
        let out = station.tick();
        Slot::transmit(&mut wires, out, opts.unix_start_us, false);
        let t = index % threads;
        let slot = groups[t].len();
        if routes[usize::from(config.system_id)].is_some() {
            anyhow::bail!("two vehicles with system id {}", config.system_id);
        }
        routes[usize::from(config.system_id)] = Some((t as u16, slot as u16));
        groups[t].push(Slot {
            index,
            config,
            station,
            wires,
            lateness: Lateness::default(),
            unix_start_us: opts.unix_start_us,
            hold: opts.speed > 1.0,
        });
    }
    tracing::info!(
        "first heartbeat of {} sent {:.1} ms after start; {} on {threads} tick thread{}",
        if n == 1 {
            "the vehicle".to_owned()
        } else {
            format!("all {n} vehicles")
        },
        opts.started.elapsed().as_secs_f64() * 1e3,
        if n == 1 {
            "1 vehicle".to_owned()
        } else {
            format!("{n} vehicles")
        },
        if threads == 1 { "" } else { "s" }
    );
    let mut inboxes: Vec<Option<Receiver<Routed>>> = (0..threads).map(|_| None).collect();
    let mut outboxes: Vec<Option<SyncSender<Routed>>> = (0..threads).map(|_| None).collect();
    if shared_socket.is_some() {
        for t in 1..threads {
            let (tx, rx) = sync_channel(INBOX);
            outboxes[t] = Some(tx);
            inboxes[t] = Some(rx);
        }
    }
    let mut shared = shared_socket.map(|socket| SharedGcs {
        socket,
        routes,
        outboxes,
        pending: true,
        budget: RX_BUDGET * n as u32,
        full_budget: RX_BUDGET * n as u32,
        budget_stops: 0,
        queue_full: 0,
        unrouted: 0,
    });
    let mut handles = Vec::with_capacity(threads);
    let running = Arc::new(AtomicUsize::new(threads));
    for (t, (slots, inbox)) in groups.into_iter().zip(inboxes).enumerate() {
        let mut waiter = Waiter::new().context("creating a tick thread's waiter")?;
        for (i, s) in slots.iter().enumerate() {
            for (l, w) in s.wires.iter().enumerate() {
                if !w.shared {
                    waiter.register(&w.socket, i * 2 + l)?;
                }
            }
        }
        let shared = if t == 0 { shared.take() } else { None };
        if let Some(sh) = &shared {
            waiter.register(&sh.socket, SHARED_TOKEN)?;
        }
        let group = Group {
            thread: t,
            slots,
            waiter,
            shared,
            inbox,
            dropped_ticks: 0,
            ticks: 0,
        };
        let opts = opts.clone();
        let stop = Arc::clone(&stop);
        let running = Arc::clone(&running);
        let h = std::thread::Builder::new()
            .name(format!("tick-{t}"))
            .spawn(move || {
                if let Some(p) = opts.realtime_priority.filter(|_| opts.speed <= 1.0) {
                    match super::wait::set_realtime(p) {
                        Ok(()) if t == 0 => {
                            tracing::info!("tick threads: SCHED_FIFO priority {p}")
                        }
                        Ok(()) => {}
                        Err(e) if t == 0 => tracing::info!(
                            "tick threads: normal scheduling (SCHED_FIFO refused: {e})"
                        ),
                        Err(_) => {}
                    }
                }
                let r = group.run(&opts, &stop);
                running.fetch_sub(1, Ordering::SeqCst);
                r
            })
            .context("starting a tick thread")?;
        handles.push(h);
    }
    wait_for(&stop, &running);
    let mut reports = Vec::with_capacity(n);
    for h in handles {
        match h.join() {
            Ok(r) => reports.extend(r),
            Err(_) => anyhow::bail!("a tick thread panicked"),
        }
    }
    reports.sort_by_key(|r| r.index);
    if opts.stats {
        let fleet = n > 1;
        for r in &reports {
            tracing::info!("{}", stats_line(r, opts.speed, fleet));
        }
    }
    Ok(reports)
}

/// Until every thread ended or Ctrl-C / SIGTERM (which sets `stop`).
fn wait_for(stop: &Arc<AtomicBool>, running: &Arc<AtomicUsize>) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build();
    let Ok(rt) = rt else {
        while running.load(Ordering::SeqCst) > 0 {
            std::thread::sleep(Duration::from_millis(50));
        }
        return;
    };
    rt.block_on(async {
        let shutdown = super::live::shutdown_signal();
        tokio::pin!(shutdown);
        loop {
            tokio::select! {
                _ = &mut shutdown => {
                    stop.store(true, Ordering::SeqCst);
                    break;
                }
                _ = tokio::time::sleep(Duration::from_millis(20)) => {
                    if running.load(Ordering::SeqCst) == 0 {
                        break;
                    }
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lateness_quantiles_come_from_the_histogram() {
        let mut l = Lateness::default();
        for us in 0..100 {
            l.record(Duration::from_micros(us * 10));
        }
        assert_eq!(l.count(), 100);
        assert_eq!(l.max_us(), 990);
        assert_eq!(l.quantile_us(0.5), 500);
        assert_eq!(l.quantile_us(0.99), 990);
    }

    #[test]
    fn the_stats_line_keeps_the_single_vehicle_shape_and_names_fleet_vehicles() {
        let r = VehicleReport {
            index: 3,
            system_id: 4,
            p50_us: 20,
            p99_us: 300,
            max_us: 900,
            ticks: 1000,
            rtf: 1.0,
            dropped_ticks: 0,
            budget_stops: [0, 2],
        };
        let one = stats_line(&r, 1.0, false);
        assert!(
            one.starts_with("stats: tick lateness p50 20 us, p99 300 us, max 900 us over 1000 ticks; real-time factor 1.0000 (requested 1), 0 ticks dropped"),
            "{one}"
        );
        let many = stats_line(&r, f64::INFINITY, true);
        assert!(
            many.starts_with("stats: vehicle 3 (sysid 4): tick lateness p50 20 us"),
            "{many}"
        );
        assert!(many.contains("(requested max)"), "{many}");
    }
}

//! A link's defences, in one place: the receive budget per tick, the transmit budget, signing
//! (verify in, the clock for signing out), the framing refusal counters, and whether the last
//! datagram may make its sender a peer.
//!
//! Sans-IO and allocation-free after construction; the link calls it at each tick and for each
//! datagram and frame.

use super::codec::{Frame, RxCounts};
use super::peers;
use super::signing::{SigReject, SigningCounts, SigningKey, Verifier};

/// Datagram bytes a link handles per tick; datagrams beyond it wait for... nothing: UDP has no
/// backpressure, so they are dropped and counted. 128 KiB per 1 ms tick is two maximal
/// datagrams, far above any client (a full parameter upload is ~20 kB/s).
pub const RX_BYTES_PER_TICK: usize = 128 * 1024;
/// Frames a link handles per tick (the same reasoning: a busy client sends a few per tick).
pub const RX_FRAMES_PER_TICK: u32 = 256;
/// Bytes per second of telemetry streams a link may send (vehicle time). PX4 budgets each
/// mavlink instance's data rate (`mavlink start -r`) and slows its streams to fit; here the
/// streams are skipped when the budget is spent, so SET_MESSAGE_INTERVAL at 1 kHz for every
/// stream cannot flood a link. Replies (acks, parameters, FTP, mission) are never skipped but
/// draw on the same budget. The default streams use ~12 kB/s.
pub const TX_BYTES_PER_S: u64 = 250_000;
/// Bytes the transmit budget may save up (a burst: the first tick announces every stream).
pub const TX_BURST_BYTES: u64 = 16 * 1024;

/// Counters of a link's defences.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GuardStats {
    /// Datagram bytes received.
    pub rx_bytes: u64,
    /// Datagrams dropped whole: the tick's receive budget was spent.
    pub rx_over_budget_datagrams: u64,
    /// Frames dropped: the tick's frame budget was spent.
    pub rx_over_budget_frames: u64,
    /// Framing refusals by reason.
    pub framing: RxCounts,
    /// Signing verdicts.
    pub signing: SigningCounts,
    /// Stream messages skipped for the transmit budget.
    pub tx_throttled: u64,
    /// Bytes sent.
    pub tx_bytes: u64,
}

impl GuardStats {
    /// One line for `--stats` and the exit report.
    pub fn summary(&self) -> String {
        format!(
            "rx {} B, over budget {} datagrams / {} frames; framing rejects: {} ({} garbage bytes); signing: {} accepted, {} unsigned, {} bad signature, {} replay; tx {} B, {} stream messages throttled",
            self.rx_bytes,
            self.rx_over_budget_datagrams,
            self.rx_over_budget_frames,
            self.framing.summary(),
            self.framing.garbage_bytes,
            self.signing.accepted,
            self.signing.unsigned,
            self.signing.bad_signature,
            self.signing.replay,
            self.tx_bytes,
            self.tx_throttled
        )
    }
}

/// See the module docs.
#[derive(Debug)]
pub struct Guard {
    rx_bytes_left: usize,
    rx_frames_left: u32,
    /// May go below zero: the message that overdraws it is the last until the refill.
    tx_tokens: i64,
    tx_last_us: Option<u64>,
    verifier: Verifier,
    /// Signing timestamp (10 µs since 2015) at vehicle time 0.
    clock_base: u64,
    stats: GuardStats,
    qualified: bool,
    key_change: Option<Option<SigningKey>>,
    key: Option<SigningKey>,
}

impl Default for Guard {
    fn default() -> Self {
        Guard::new()
    }
}

impl Guard {
    /// No key, full budgets.
    pub fn new() -> Self {
        Guard {
            rx_bytes_left: RX_BYTES_PER_TICK,
            rx_frames_left: RX_FRAMES_PER_TICK,
            tx_tokens: TX_BURST_BYTES as i64,
            tx_last_us: None,
            verifier: Verifier::new(None),
            clock_base: 0,
            stats: GuardStats::default(),
            qualified: false,
            key_change: None,
            key: None,
        }
    }

    /// Counters.
    pub fn stats(&self) -> GuardStats {
        GuardStats {
            framing: self.stats.framing,
            signing: self.verifier.counts(),
            ..self.stats
        }
    }

    /// A new tick at `now_us`: fresh receive budgets, the transmit budget refilled.
    pub fn new_tick(&mut self, now_us: u64) {
        self.rx_bytes_left = RX_BYTES_PER_TICK;
        self.rx_frames_left = RX_FRAMES_PER_TICK;
        let dt = self.tx_last_us.map_or(0, |t| now_us.saturating_sub(t));
        self.tx_last_us = Some(now_us);
        let refill = (dt.min(1_000_000) * TX_BYTES_PER_S / 1_000_000) as i64;
        self.tx_tokens = (self.tx_tokens + refill).min(TX_BURST_BYTES as i64);
    }

    /// A datagram of `len` bytes arrived: false if it is to be dropped (budget spent).
    pub fn admit_datagram(&mut self, len: usize) -> bool {
        self.qualified = false;
        self.stats.rx_bytes += len as u64;
        if len > self.rx_bytes_left || self.rx_frames_left == 0 {
            self.stats.rx_over_budget_datagrams += 1;
            return false;
        }
        self.rx_bytes_left -= len;
        true
    }

    /// The framing counters, to count a datagram's refusals into.
    pub fn framing_mut(&mut self) -> &mut RxCounts {
        &mut self.stats.framing
    }

    /// A frame came out of the framer: true if it is to be handled (frame budget, signing);
    /// notes whether it may make its sender a peer.
    pub fn admit_frame(&mut self, f: &Frame, our_sysid: u8) -> bool {
        if self.rx_frames_left == 0 {
            self.stats.rx_over_budget_frames += 1;
            return false;
        }
        self.rx_frames_left -= 1;
        if let Err(SigReject::Unsigned | SigReject::BadSignature | SigReject::Replay) =
            self.verifier.check(f)
        {
            return false;
        }
        // Without a key a signature cannot be checked: a signed frame is handled but makes no
        // peer (a ground station signs only for a vehicle that has its key).
        if peers::qualifies(f, our_sysid) && (f.signature.is_none() || self.verifier.enabled()) {
            self.qualified = true;
        }
        true
    }

    /// The last datagram held a frame that may make its sender a peer.
    pub fn qualified(&self) -> bool {
        self.qualified
    }

    /// A stream message of about `len` bytes is due: false to skip it (budget spent).
    pub fn stream_allowed(&mut self) -> bool {
        if self.tx_tokens <= 0 {
            self.stats.tx_throttled += 1;
            return false;
        }
        true
    }

    /// `len` bytes went out.
    pub fn spend(&mut self, len: usize) {
        self.stats.tx_bytes += len as u64;
        self.tx_tokens -= len as i64;
    }

    /// Signing: verify with `key` from now on (None: accept everything). `clock_base` is the
    /// signing timestamp at vehicle time 0.
    pub fn set_key(&mut self, key: Option<&SigningKey>, clock_base: u64) {
        let counts = self.verifier.counts();
        self.verifier = Verifier::new(key);
        self.verifier.restore_counts(counts);
        self.clock_base = clock_base;
        self.key = key.copied();
    }

    /// The key in use, with the latest timestamp accepted (or set).
    pub fn current_key(&self) -> Option<SigningKey> {
        self.key.map(|k| SigningKey {
            timestamp: k.timestamp.max(self.verifier.timestamp()),
            ..k
        })
    }

    /// A key is set.
    pub fn signing(&self) -> bool {
        self.verifier.enabled()
    }

    /// The signing timestamp at `now_us` (vehicle time): the clock, or later if a frame was
    /// accepted with a later one.
    pub fn timestamp(&mut self, now_us: u64) -> u64 {
        self.verifier.advance(self.clock_base + now_us / 10);
        self.verifier.timestamp()
    }

    /// The signing clock's timestamp at vehicle time 0.
    pub fn clock_base(&self) -> u64 {
        self.clock_base
    }

    /// A SETUP_SIGNING changed the key (None: signing off): the station hands it on.
    pub fn note_key_change(&mut self, key: Option<SigningKey>) {
        self.key_change = Some(key);
    }

    /// The key change noted since the last call.
    pub fn take_key_change(&mut self) -> Option<Option<SigningKey>> {
        self.key_change.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_receive_budget_resets_every_tick() {
        let mut g = Guard::new();
        g.new_tick(0);
        assert!(g.admit_datagram(65_000));
        assert!(g.admit_datagram(65_000));
        assert!(!g.admit_datagram(65_000), "past 128 KiB in one tick");
        assert_eq!(g.stats().rx_over_budget_datagrams, 1);
        g.new_tick(1_000);
        assert!(g.admit_datagram(65_000));
        assert_eq!(g.stats().rx_bytes, 4 * 65_000);
    }

    #[test]
    fn the_transmit_budget_refills_at_its_rate_and_caps_at_the_burst() {
        let mut g = Guard::new();
        g.new_tick(0);
        let mut sent = 0u64;
        // 10 s of ticks, each trying to send 10 kB of streams.
        for k in 0..10_000u64 {
            g.new_tick(k * 1_000);
            for _ in 0..100 {
                if g.stream_allowed() {
                    g.spend(100);
                    sent += 100;
                }
            }
        }
        let cap = TX_BYTES_PER_S * 10 + TX_BURST_BYTES + 100 * 100;
        assert!(sent <= cap, "{sent} > {cap}");
        assert!(sent >= TX_BYTES_PER_S * 9, "{sent}: the budget is usable");
        assert!(g.stats().tx_throttled > 0);
    }
}

//! The tlogs on one writer thread: every tlog of the process (two per vehicle, so 200 for a
//! 100-vehicle fleet) is written by a single writer thread, so the tick threads never wait on the
//! disk and a fleet does not cost a thread per file.
//!
//! Handoff, batch per tick: a tick thread appends whole records (8-byte big-endian Unix time in
//! µs, then the frame: the format `mavlogdump.py` reads) to its tlog's own batch buffer, which
//! only that thread touches (no lock, no atomic per record). Once per tick
//! ([`TlogThread::pump`]) a batch that is [`HANDOFF_INTERVAL`] old or [`HANDOFF_BYTES`] long is
//! handed to the writer through one bounded channel, and the tick thread continues in a spare
//! buffer the writer gave back (each tlog owns [`BUFFERS`] buffers of [`BUFFER_BYTES`], allocated
//! at creation and recycled: no allocation on the tick path). The writer writes each batch as it
//! arrives, so a running tlog is at most about [`HANDOFF_INTERVAL`] plus one write behind (well
//! under 100 ms), and wakes at least every [`FLUSH_INTERVAL`] regardless.
//!
//! Bounded: when every buffer of a tlog is in flight (the disk is slower than the links) or the
//! channel is full, the tick thread keeps appending to its batch while it has room; beyond that
//! new records are dropped and counted. Records are written whole or not at all: the writer
//! remembers each file's length after its last complete write, and when a write fails (a full
//! disk, an I/O error) it cuts the file back to it, so the file stays readable to its last whole
//! frame. That tlog then stops; the failure is reported once to the loop
//! ([`TlogThread::take_failure`], which the loop turns into a STATUSTEXT CRITICAL on every link)
//! and, with the number of frames lost, at exit.
//!
//! [`TlogThread::finish`] (shutdown, including on SIGINT/SIGTERM) hands over what is buffered,
//! waits until the writer wrote and synced it, and reports.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// The writer wakes at least this often.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(50);
/// A batch is handed to the writer once it is this old (checked once per tick)...
pub const HANDOFF_INTERVAL: Duration = Duration::from_millis(20);
/// ... or this long.
pub const HANDOFF_BYTES: usize = 32 * 1024;
/// Bytes one batch buffer holds before records are dropped (about 1 s of both links' default
/// telemetry at speed 1; a batch is handed over long before, every [`HANDOFF_INTERVAL`]).
pub const BUFFER_BYTES: usize = 64 * 1024;
/// Buffers per tlog (the one being filled plus those in flight to the writer).
pub const BUFFERS: usize = 4;
/// Bytes a tlog may hold in memory before records are dropped.
pub const BUFFER_CAP: usize = BUFFERS * BUFFER_BYTES;
/// Messages waiting for the writer (batches of every tlog of the process).
const CHANNEL: usize = 2048;
/// How long a flush or a finish waits for the writer.
const FLUSH_WAIT: Duration = Duration::from_secs(1);
const FINISH_WAIT: Duration = Duration::from_secs(10);

/// Where the writer's bytes go: a file, or a test's failing sink.
pub trait TlogSink: Write + Send + 'static {
    /// Cut the sink back to `len` bytes (after a failed write) and continue writing there.
    fn truncate_to(&mut self, len: u64) -> io::Result<()>;
    /// Make what was written durable (at exit).
    fn sync(&mut self) -> io::Result<()> {
        self.flush()
    }
}

impl TlogSink for File {
    fn truncate_to(&mut self, len: u64) -> io::Result<()> {
        self.set_len(len)?;
        self.seek(SeekFrom::Start(len)).map(|_| ())
    }
    fn sync(&mut self) -> io::Result<()> {
        self.sync_data()
    }
}

/// What a finished tlog reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogReport {
    /// Records written to the file.
    pub written: u64,
    /// Records lost (buffers full, or after a write failure).
    pub lost: u64,
    /// Why logging stopped, if it did.
    pub failure: Option<String>,
}

/// What the writer tells one tlog's owner (written by the writer, read by the tick thread).
#[derive(Default)]
struct Status {
    /// A write failed: logging stopped (checked on the tick path without a lock).
    failed: AtomicBool,
    failure: Mutex<Option<String>>,
    /// Records the writer wrote / dropped (after a failure).
    written: AtomicU64,
    dropped: AtomicU64,
    /// The flush generation written, and the tlog finished (synced, removed).
    flushed: Mutex<(u64, bool)>,
    done: Condvar,
}

impl Status {
    fn fail(&self, why: String) {
        let mut f = self.failure.lock().unwrap_or_else(|p| p.into_inner());
        f.get_or_insert(why);
        self.failed.store(true, Ordering::Release);
    }

    fn failure(&self) -> Option<String> {
        if !self.failed.load(Ordering::Acquire) {
            return None;
        }
        self.failure
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    fn set_flushed(&self, generation: Option<u64>, finished: bool) {
        let mut g = self.flushed.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(n) = generation {
            g.0 = g.0.max(n);
        }
        g.1 |= finished;
        self.done.notify_all();
    }

    /// Wait (up to `within`) until `cond` holds of (flushed generation, finished).
    fn wait(&self, within: Duration, cond: impl Fn(u64, bool) -> bool) {
        let deadline = Instant::now() + within;
        let mut g = self.flushed.lock().unwrap_or_else(|p| p.into_inner());
        while !cond(g.0, g.1) {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return;
            }
            g = match self.done.wait_timeout(g, left) {
                Ok((g, _)) => g,
                Err(p) => p.into_inner().0,
            };
        }
    }
}

/// A message to the writer.
enum ToWriter {
    /// A new tlog: its sink, where its buffers go back, its status.
    Open {
        id: u64,
        sink: Box<dyn TlogSink>,
        spare: SyncSender<Vec<u8>>,
        status: Arc<Status>,
    },
    /// Whole records of tlog `id` (`frames` of them), in order.
    Batch {
        id: u64,
        bytes: Vec<u8>,
        frames: u64,
    },
    /// Everything of `id` sent before this is written: say so with `generation`.
    Flush { id: u64, generation: u64 },
    /// Sync `id`, forget it, say so.
    Finish { id: u64 },
}

/// The process's writer: its channel (started on first use).
struct Writer {
    tx: SyncSender<ToWriter>,
    next_id: AtomicU64,
}

fn writer() -> Option<&'static Writer> {
    static WRITER: OnceLock<Option<Writer>> = OnceLock::new();
    WRITER
        .get_or_init(|| {
            let (tx, rx) = sync_channel(CHANNEL);
            std::thread::Builder::new()
                .name("tlog writer".into())
                .spawn(move || write_loop(&rx))
                .ok()
                .map(|_| Writer {
                    tx,
                    next_id: AtomicU64::new(1),
                })
        })
        .as_ref()
}

/// One tlog, written by the process's tlog writer thread. See the module docs.
pub struct TlogThread {
    id: u64,
    /// None: the writer could not be started (every record is counted as lost).
    tx: Option<SyncSender<ToWriter>>,
    status: Arc<Status>,
    /// The batch being filled (only this tlog's owner touches it).
    batch: Vec<u8>,
    batch_frames: u64,
    batch_since: Option<Instant>,
    /// Buffers the writer gave back.
    spare: Receiver<Vec<u8>>,
    /// A spare buffer taken when the channel was full.
    reserve: Option<Vec<u8>>,
    /// Records dropped here (no room, or logging had stopped).
    dropped: u64,
    flush_generation: u64,
    failure_taken: bool,
    finished: bool,
}

impl TlogThread {
    /// Create (truncate) `path`, creating its directory, and register it with the writer.
    pub fn create(path: &Path) -> io::Result<Self> {
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir)?;
        }
        Ok(Self::start(File::create(path)?))
    }

    /// Register `sink` with the writer.
    pub fn start(sink: impl TlogSink) -> Self {
        let status = Arc::new(Status::default());
        let (spare_tx, spare) = sync_channel(BUFFERS);
        for _ in 1..BUFFERS {
            let _ = spare_tx.try_send(Vec::with_capacity(BUFFER_BYTES));
        }
        let mut t = TlogThread {
            id: 0,
            tx: None,
            status: Arc::clone(&status),
            batch: Vec::with_capacity(BUFFER_BYTES),
            batch_frames: 0,
            batch_since: None,
            spare,
            reserve: None,
            dropped: 0,
            flush_generation: 0,
            failure_taken: false,
            finished: false,
        };
        let opened = writer().and_then(|w| {
            let id = w.next_id.fetch_add(1, Ordering::Relaxed);
            let open = ToWriter::Open {
                id,
                sink: Box::new(sink),
                spare: spare_tx,
                status,
            };
            // At creation, not on the tick path: wait for room.
            w.tx.send(open).ok().map(|()| (id, w.tx.clone()))
        });
        match opened {
            Some((id, tx)) => {
                t.id = id;
                t.tx = Some(tx);
            }
            None => t
                .status
                .fail("could not start the tlog writer thread".into()),
        }
        t
    }

    /// Append one record: `frame` stamped `unix_us`. Never blocks; no lock.
    pub fn write(&mut self, unix_us: u64, frame: &[u8]) {
        if self.tx.is_none() || self.status.failed.load(Ordering::Relaxed) {
            self.dropped += 1;
            return;
        }
        if self.batch.len() + 8 + frame.len() > self.batch.capacity() {
            self.hand_off();
            if self.batch.len() + 8 + frame.len() > self.batch.capacity() {
                self.dropped += 1;
                return;
            }
        }
        self.batch.extend_from_slice(&unix_us.to_be_bytes());
        self.batch.extend_from_slice(frame);
        self.batch_frames += 1;
        if self.batch_since.is_none() {
            self.batch_since = Some(Instant::now());
        }
    }

    /// Once per tick: hand the batch to the writer if it is [`HANDOFF_INTERVAL`] old or
    /// [`HANDOFF_BYTES`] long (`now`: the tick's wall clock).
    pub fn pump(&mut self, now: Instant) {
        if let Some(since) = self.batch_since
            && (self.batch.len() >= HANDOFF_BYTES
                || now.saturating_duration_since(since) >= HANDOFF_INTERVAL)
        {
            self.hand_off();
        }
    }

    /// Send the batch if a spare buffer and room in the channel are there; else keep filling it.
    fn hand_off(&mut self) -> bool {
        if self.batch.is_empty() {
            return true;
        }
        let Some(tx) = self.tx.as_ref() else {
            return false;
        };
        let next = match self.reserve.take() {
            Some(b) => b,
            None => match self.spare.try_recv() {
                Ok(b) => b,
                Err(_) => return false,
            },
        };
        let bytes = std::mem::replace(&mut self.batch, next);
        let msg = ToWriter::Batch {
            id: self.id,
            bytes,
            frames: self.batch_frames,
        };
        match tx.try_send(msg) {
            Ok(()) => {
                self.batch_frames = 0;
                self.batch_since = None;
                true
            }
            Err(TrySendError::Full(m) | TrySendError::Disconnected(m)) => {
                // Keep the records (the batch goes back) and the spare buffer for next time.
                if let ToWriter::Batch { bytes, .. } = m {
                    self.reserve = Some(std::mem::replace(&mut self.batch, bytes));
                }
                false
            }
        }
    }

    /// Send `msg` (not a batch), waiting up to `within` for room (rare: flush and finish).
    fn send_control(&self, msg: ToWriter, within: Duration) -> bool {
        let Some(tx) = self.tx.as_ref() else {
            return false;
        };
        let deadline = Instant::now() + within;
        let mut msg = msg;
        loop {
            match tx.try_send(msg) {
                Ok(()) => return true,
                Err(TrySendError::Disconnected(_)) => return false,
                Err(TrySendError::Full(m)) => {
                    if Instant::now() >= deadline {
                        return false;
                    }
                    msg = m;
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        }
    }

    /// Hand over the batch, waiting up to `within` for a buffer and room (flush and finish).
    fn hand_off_waiting(&mut self, within: Duration) {
        let deadline = Instant::now() + within;
        while !self.hand_off() && Instant::now() < deadline && self.tx.is_some() {
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Have the writer write everything buffered now, and wait (up to 1 s) until it has (the
    /// log protocol is about to read the file).
    pub fn flush(&mut self) {
        self.hand_off_waiting(FLUSH_WAIT);
        self.flush_generation += 1;
        let generation = self.flush_generation;
        if self.send_control(
            ToWriter::Flush {
                id: self.id,
                generation,
            },
            FLUSH_WAIT,
        ) {
            let status = Arc::clone(&self.status);
            status.wait(FLUSH_WAIT, |g, finished| {
                g >= generation || finished || status.failed.load(Ordering::Acquire)
            });
        }
    }

    /// The failure that stopped logging, once (the first call after it happened). One atomic
    /// load while there is none.
    pub fn take_failure(&mut self) -> Option<String> {
        if self.failure_taken {
            return None;
        }
        let f = self.status.failure()?;
        self.failure_taken = true;
        Some(f)
    }

    /// Hand over what is buffered, have it written and synced, report.
    pub fn finish(mut self) -> TlogReport {
        self.close();
        let mut lost = self.dropped + self.status.dropped.load(Ordering::Acquire);
        // Records that never reached the writer (it was stuck or gone).
        lost += self.batch_frames;
        TlogReport {
            written: self.status.written.load(Ordering::Acquire),
            lost,
            failure: self.status.failure(),
        }
    }

    fn close(&mut self) {
        if self.finished {
            return;
        }
        self.finished = true;
        self.hand_off_waiting(FINISH_WAIT);
        if self.send_control(ToWriter::Finish { id: self.id }, FINISH_WAIT) {
            self.status.wait(FINISH_WAIT, |_, finished| finished);
        }
    }
}

impl Drop for TlogThread {
    fn drop(&mut self) {
        self.close();
    }
}

/// One open tlog on the writer's side.
struct Open {
    id: u64,
    sink: Box<dyn TlogSink>,
    spare: SyncSender<Vec<u8>>,
    status: Arc<Status>,
    /// The file's length after its last whole write.
    good_len: u64,
    /// A write failed: later batches are dropped.
    failed: bool,
}

impl Open {
    fn write(&mut self, mut bytes: Vec<u8>, frames: u64) {
        if self.failed {
            self.status.dropped.fetch_add(frames, Ordering::Release);
        } else {
            match self.sink.write_all(&bytes).and_then(|()| self.sink.flush()) {
                Ok(()) => {
                    self.good_len += bytes.len() as u64;
                    self.status.written.fetch_add(frames, Ordering::Release);
                }
                Err(e) => {
                    // Cut back to the last whole record; the file stays readable to its end.
                    let why = match self.sink.truncate_to(self.good_len) {
                        Ok(()) => format!("{e}"),
                        Err(c) => format!("{e} (and cutting the file back failed: {c})"),
                    };
                    self.failed = true;
                    self.status.dropped.fetch_add(frames, Ordering::Release);
                    self.status.fail(why);
                }
            }
        }
        bytes.clear();
        // The owner's pool has room for every buffer it handed over.
        let _ = self.spare.try_send(bytes);
    }
}

fn write_loop(rx: &Receiver<ToWriter>) {
    let mut open: Vec<Open> = Vec::new();
    loop {
        let msg = match rx.recv_timeout(FLUSH_INTERVAL) {
            Ok(m) => m,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => return,
        };
        match msg {
            ToWriter::Open {
                id,
                sink,
                spare,
                status,
            } => open.push(Open {
                id,
                sink,
                spare,
                status,
                good_len: 0,
                failed: false,
            }),
            ToWriter::Batch { id, bytes, frames } => {
                if let Some(o) = open.iter_mut().find(|o| o.id == id) {
                    o.write(bytes, frames);
                }
            }
            ToWriter::Flush { id, generation } => {
                if let Some(o) = open.iter().find(|o| o.id == id) {
                    o.status.set_flushed(Some(generation), false);
                }
            }
            ToWriter::Finish { id } => {
                if let Some(k) = open.iter().position(|o| o.id == id) {
                    let mut o = open.swap_remove(k);
                    if !o.failed {
                        let _ = o.sink.sync();
                    }
                    o.status.set_flushed(None, true);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sink that accepts `room` bytes, then fails like a full disk (a short write, then
    /// ENOSPC), and records truncations.
    struct FullDisk {
        data: Arc<Mutex<Vec<u8>>>,
        room: usize,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            let mut d = self.data.lock().unwrap_or_else(|p| p.into_inner());
            let n = buf.len().min(self.room.saturating_sub(d.len()));
            if n == 0 {
                return Err(io::Error::new(
                    io::ErrorKind::StorageFull,
                    "No space left on device",
                ));
            }
            d.extend_from_slice(&buf[..n]);
            Ok(n)
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    impl TlogSink for FullDisk {
        fn truncate_to(&mut self, len: u64) -> io::Result<()> {
            self.data
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .truncate(len as usize);
            Ok(())
        }
    }

    /// Records in `bytes`: each 8-byte stamp then a MAVLink 2 frame of our test shape
    /// (0xFD, len, 8 more header bytes, payload, 2 CRC bytes). Panics on a torn record.
    fn whole_records(bytes: &[u8]) -> usize {
        let mut i = 0;
        let mut n = 0;
        while i < bytes.len() {
            assert!(i + 8 + 12 <= bytes.len(), "torn record at {i}");
            assert_eq!(bytes[i + 8], 0xFD, "record {n} at {i}");
            let len = 8 + 12 + usize::from(bytes[i + 9]);
            assert!(i + len <= bytes.len(), "torn record at {i}");
            i += len;
            n += 1;
        }
        n
    }

    fn frame(k: u8) -> Vec<u8> {
        let mut f = vec![0xFD, 20, 0, 0, k, 1, 1, 0, 0, 0];
        f.extend_from_slice(&[k; 20]);
        f.extend_from_slice(&[0, 0]);
        f
    }

    #[test]
    fn a_full_disk_leaves_whole_records_reports_once_and_counts_the_loss() {
        let data = Arc::new(Mutex::new(Vec::new()));
        let mut t = TlogThread::start(FullDisk {
            data: Arc::clone(&data),
            room: 10_013,
        });
        let mut sent = 0u64;
        for k in 0..2_000u32 {
            t.write(u64::from(k), &frame(k as u8));
            sent += 1;
            if k % 100 == 0 {
                t.flush();
            }
        }
        t.flush();
        let failure = t.take_failure();
        assert!(
            failure.as_deref().is_some_and(|f| f.contains("No space")),
            "{failure:?}"
        );
        assert_eq!(t.take_failure(), None, "reported once");
        let report = t.finish();
        let bytes = data.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let on_disk = whole_records(&bytes) as u64;
        assert!(bytes.len() <= 10_013 && on_disk > 0);
        assert_eq!(report.written, on_disk);
        assert_eq!(report.written + report.lost, sent, "{report:?}");
        assert!(report.failure.is_some());
    }

    #[test]
    fn records_reach_the_file_within_the_flush_interval_without_a_flush() {
        let dir = std::env::temp_dir().join(format!("chadc-tlogw-{}", std::process::id()));
        let path = dir.join("t.tlog");
        let mut t = TlogThread::create(&path).unwrap_or_else(|e| panic!("{e}"));
        t.write(0x0102_0304_0506_0708, &frame(3));
        // The tick loop pumps once per tick; here: a few times over 100 ms.
        for _ in 0..10 {
            std::thread::sleep(Duration::from_millis(10));
            t.pump(Instant::now());
        }
        std::thread::sleep(FLUSH_INTERVAL);
        let bytes = std::fs::read(&path).unwrap_or_default();
        assert_eq!(whole_records(&bytes), 1);
        assert_eq!(&bytes[..8], &[1, 2, 3, 4, 5, 6, 7, 8]);
        t.write(9, &frame(4));
        let report = t.finish();
        assert_eq!((report.written, report.lost, report.failure), (2, 0, None));
        assert_eq!(whole_records(&std::fs::read(&path).unwrap_or_default()), 2);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_full_buffer_drops_new_records_and_counts_them() {
        // Records larger than a batch buffer can never be taken: each is dropped and counted.
        let data = Arc::new(Mutex::new(Vec::new()));
        let mut t = TlogThread::start(FullDisk {
            data: Arc::clone(&data),
            room: usize::MAX,
        });
        let big = vec![0xFD; BUFFER_BYTES];
        let mut n = 0u64;
        for _ in 0..40 {
            t.write(0, &big);
            n += 1;
        }
        t.write(1, &frame(1));
        n += 1;
        let report = t.finish();
        assert_eq!(report.written + report.lost, n);
        assert_eq!((report.written, report.lost), (1, 40));
        assert_eq!(report.failure, None);
    }

    #[test]
    fn many_tlogs_share_one_writer_and_keep_every_record_in_order() {
        // 50 tlogs filled from 5 threads (a fleet's tick threads): each file holds its own
        // records, whole and in order; nothing lost.
        let sinks: Vec<Arc<Mutex<Vec<u8>>>> = (0..50).map(|_| Arc::default()).collect();
        let handles: Vec<_> = (0..5)
            .map(|th| {
                let mine: Vec<_> = sinks.iter().skip(th).step_by(5).cloned().collect();
                std::thread::spawn(move || {
                    let mut tlogs: Vec<TlogThread> = mine
                        .iter()
                        .map(|d| {
                            TlogThread::start(FullDisk {
                                data: Arc::clone(d),
                                room: usize::MAX,
                            })
                        })
                        .collect();
                    for k in 0..3_000u64 {
                        for t in tlogs.iter_mut() {
                            t.write(k, &frame(k as u8));
                            t.pump(Instant::now());
                        }
                    }
                    tlogs
                        .into_iter()
                        .map(TlogThread::finish)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            for r in h.join().unwrap_or_else(|_| panic!("tick thread")) {
                assert_eq!((r.written, r.lost, r.failure), (3_000, 0, None));
            }
        }
        for d in &sinks {
            let bytes = d.lock().unwrap_or_else(|p| p.into_inner()).clone();
            assert_eq!(whole_records(&bytes), 3_000);
            let stamps: Vec<u64> = (0..3_000)
                .map(|k| {
                    let at = k * (8 + 32);
                    u64::from_be_bytes(bytes[at..at + 8].try_into().unwrap_or([0; 8]))
                })
                .collect();
            assert!(stamps.windows(2).all(|w| w[1] == w[0] + 1), "in order");
        }
    }
}

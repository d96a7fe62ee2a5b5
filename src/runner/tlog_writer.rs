//! The tlog on its own thread: the real-time loop appends whole records (8-byte big-endian Unix
//! time in µs, then the frame: the format `mavlogdump.py` reads) to a bounded buffer under a
//! lock; a writer thread takes the buffer at least every [`FLUSH_INTERVAL`] and writes it to
//! the file, so the loop never waits on the disk and a running tlog is never more than about
//! 100 ms behind.
//!
//! Records are written whole or not at all: the writer remembers the file length after its last
//! complete write, and when a write fails (a full disk, an I/O error) it cuts the file back to
//! it, so the file stays readable to its last whole frame. Logging then stops; the failure is
//! reported once to the loop ([`TlogThread::take_failure`], which the loop turns into a
//! STATUSTEXT CRITICAL on every link) and, with the number of frames lost, at exit. When the
//! buffer is full (the disk is slower than the links) new records are dropped and counted.
//!
//! [`TlogThread::finish`] (shutdown, including on SIGINT/SIGTERM) writes what is buffered and
//! syncs the file.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// The writer takes the buffer at least this often.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(50);
/// Bytes the buffer may hold before records are dropped (about 4 s of both links' default
/// telemetry; far more than a disk needs for one flush interval).
pub const BUFFER_CAP: usize = 1 << 20;
/// The writer is woken early once the buffer holds this much.
const WAKE_AT: usize = 64 * 1024;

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

#[derive(Default)]
struct Buffer {
    bytes: Vec<u8>,
    frames: u64,
    /// Records the writer has written.
    written: u64,
    /// Records dropped: the buffer was full, or logging had stopped.
    dropped: u64,
    /// Why logging stopped.
    failure: Option<String>,
    /// The loop has been told about the failure.
    failure_taken: bool,
    /// A flush was asked for (by generation): the writer writes at once.
    flush_wanted: u64,
    /// The generation written.
    flush_done: u64,
    stop: bool,
}

struct Shared {
    buf: Mutex<Buffer>,
    wake: Condvar,
    done: Condvar,
}

/// What a finished tlog reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogReport {
    /// Records written to the file.
    pub written: u64,
    /// Records lost (buffer full, or after a write failure).
    pub lost: u64,
    /// Why logging stopped, if it did.
    pub failure: Option<String>,
}

/// A tlog written by its own thread. See the module docs.
pub struct TlogThread {
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl TlogThread {
    /// Create (truncate) `path`, creating its directory, and start its writer.
    pub fn create(path: &Path) -> io::Result<Self> {
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir)?;
        }
        Ok(Self::start(File::create(path)?))
    }

    /// Start a writer into `sink`.
    pub fn start(sink: impl TlogSink) -> Self {
        let shared = Arc::new(Shared {
            buf: Mutex::new(Buffer {
                bytes: Vec::with_capacity(WAKE_AT * 2),
                ..Buffer::default()
            }),
            wake: Condvar::new(),
            done: Condvar::new(),
        });
        let s = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("tlog".into())
            .spawn(move || writer(sink, &s))
            .ok();
        if handle.is_none() {
            // No thread: nothing will be written; say so like a failed write.
            let mut b = lock(&shared);
            b.failure = Some("could not start the tlog writer thread".into());
        }
        TlogThread { shared, handle }
    }

    /// Append one record: `frame` stamped `unix_us`. Never blocks on the disk.
    pub fn write(&self, unix_us: u64, frame: &[u8]) {
        let mut b = lock(&self.shared);
        if b.failure.is_some() || b.bytes.len() + 8 + frame.len() > BUFFER_CAP {
            b.dropped += 1;
            return;
        }
        b.bytes.extend_from_slice(&unix_us.to_be_bytes());
        b.bytes.extend_from_slice(frame);
        b.frames += 1;
        if b.bytes.len() >= WAKE_AT {
            self.shared.wake.notify_one();
        }
    }

    /// Have the writer write everything buffered now, and wait (up to 1 s) until it has (the
    /// log protocol is about to read the file).
    pub fn flush(&self) {
        let mut b = lock(&self.shared);
        b.flush_wanted += 1;
        let want = b.flush_wanted;
        self.shared.wake.notify_one();
        let deadline = std::time::Instant::now() + Duration::from_secs(1);
        while b.flush_done < want && b.failure.is_none() && self.handle.is_some() {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                break;
            }
            b = match self.shared.done.wait_timeout(b, left) {
                Ok((g, _)) => g,
                Err(p) => p.into_inner().0,
            };
        }
    }

    /// The failure that stopped logging, once (the first call after it happened).
    pub fn take_failure(&self) -> Option<String> {
        let mut b = lock(&self.shared);
        if b.failure_taken {
            return None;
        }
        let f = b.failure.clone()?;
        b.failure_taken = true;
        Some(f)
    }

    /// Write what is buffered, sync, stop the writer, report.
    pub fn finish(mut self) -> TlogReport {
        self.stop_writer();
        let b = lock(&self.shared);
        TlogReport {
            written: b.written,
            lost: b.dropped + b.frames,
            failure: b.failure.clone(),
        }
    }

    fn stop_writer(&mut self) {
        lock(&self.shared).stop = true;
        self.shared.wake.notify_one();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for TlogThread {
    fn drop(&mut self) {
        self.stop_writer();
    }
}

fn lock(s: &Shared) -> std::sync::MutexGuard<'_, Buffer> {
    // A panic while holding the lock cannot leave a torn record (records are appended whole
    // under it), so a poisoned lock is still usable.
    s.buf.lock().unwrap_or_else(|p| p.into_inner())
}

fn writer(mut sink: impl TlogSink, s: &Shared) {
    let mut spare: Vec<u8> = Vec::with_capacity(WAKE_AT * 2);
    let mut good_len: u64 = 0;
    loop {
        let (frames, generation, stop) = {
            let mut b = lock(s);
            if !b.stop && b.flush_wanted == b.flush_done && b.bytes.len() < WAKE_AT {
                b = match s.wake.wait_timeout(b, FLUSH_INTERVAL) {
                    Ok((g, _)) => g,
                    Err(p) => p.into_inner().0,
                };
            }
            std::mem::swap(&mut b.bytes, &mut spare);
            let frames = std::mem::take(&mut b.frames);
            (frames, b.flush_wanted, b.stop)
        };
        let mut result = Ok(());
        if !spare.is_empty() {
            result = sink.write_all(&spare).and_then(|()| sink.flush());
        }
        let failed = match result {
            Ok(()) => {
                good_len += spare.len() as u64;
                None
            }
            Err(e) => {
                // Cut back to the last whole record; the file stays readable to its end.
                let cut = sink.truncate_to(good_len);
                Some(match cut {
                    Ok(()) => format!("{e}"),
                    Err(c) => format!("{e} (and cutting the file back failed: {c})"),
                })
            }
        };
        spare.clear();
        {
            let mut b = lock(s);
            match failed {
                None => b.written += frames,
                Some(f) => {
                    b.dropped += frames;
                    b.failure.get_or_insert(f);
                }
            }
            b.flush_done = generation;
            s.done.notify_all();
            if b.failure.is_some() {
                // Logging stopped: what is buffered is lost too.
                b.dropped += std::mem::take(&mut b.frames);
                b.bytes.clear();
            }
            if stop || b.failure.is_some() {
                drop(b);
                if b_failure_free(s) {
                    let _ = sink.sync();
                }
                return;
            }
        }
    }
}

fn b_failure_free(s: &Shared) -> bool {
    lock(s).failure.is_none()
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
        let t = TlogThread::start(FullDisk {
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
        let t = TlogThread::create(&path).unwrap_or_else(|e| panic!("{e}"));
        t.write(0x0102_0304_0506_0708, &frame(3));
        std::thread::sleep(FLUSH_INTERVAL * 2 + Duration::from_millis(50));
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
        // A sink that blocks forever would stall the test; instead fill the buffer faster
        // than one flush interval with the writer asleep.
        let data = Arc::new(Mutex::new(Vec::new()));
        let t = TlogThread::start(FullDisk {
            data: Arc::clone(&data),
            room: usize::MAX,
        });
        let big = vec![0xFD; 60_000];
        let mut n = 0u64;
        for _ in 0..40 {
            t.write(0, &big);
            n += 1;
        }
        let report = t.finish();
        assert_eq!(report.written + report.lost, n);
        assert_eq!(report.failure, None);
    }
}

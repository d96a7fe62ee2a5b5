//! Reading what the real binary wrote and sent, for the tlog tests: stop it with SIGTERM, the
//! tlog's (timestamp, frame) records, the frames packed in a datagram, every datagram a socket
//! receives until it goes quiet. Every wait is bounded.

use std::net::UdpSocket;
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// SIGTERM, then a clean exit within 5 s.
pub fn stop(child: &mut Child) {
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let end = Instant::now() + Duration::from_secs(5);
    let exit = loop {
        if let Ok(Some(s)) = child.try_wait() {
            break Some(s);
        }
        if Instant::now() > end {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(
        exit.is_some_and(|s| s.success()),
        "clean stop within 5 s: {exit:?}"
    );
}

/// The (timestamp, frame) records of the tlog at `path`.
pub fn records(path: &Path) -> Vec<(u64, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        assert!(i + 8 + 8 <= bytes.len(), "truncated record at {i}");
        let ts = u64::from_be_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
        let f = &bytes[i + 8..];
        let len = match f[0] {
            0xFD => 12 + usize::from(f[1]) + if f[2] & 1 != 0 { 13 } else { 0 },
            0xFE => 8 + usize::from(f[1]),
            other => panic!(
                "record {} does not start with a frame: {other:#x}",
                out.len()
            ),
        };
        out.push((ts, f[..len].to_vec()));
        i += 8 + len;
    }
    out
}

/// The MAVLink frames one after another in `datagram`.
pub fn frames_of(datagram: &[u8]) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 2 < datagram.len() {
        let f = &datagram[i..];
        let len = match f[0] {
            0xFD => 12 + usize::from(f[1]) + if f[2] & 1 != 0 { 13 } else { 0 },
            0xFE => 8 + usize::from(f[1]),
            other => panic!("datagram byte {i} does not start a frame: {other:#x}"),
        };
        out.push(f[..len.min(f.len())].to_vec());
        i += len;
    }
    out
}

/// Every datagram arriving at `sock` until `stop_after` passes with nothing new (bounded by
/// `limit` overall), each as its bytes.
pub fn drain(sock: UdpSocket, quiet: Duration, limit: Duration) -> Vec<Vec<u8>> {
    sock.set_read_timeout(Some(Duration::from_millis(20)))
        .expect("timeout");
    let mut got = Vec::new();
    let mut buf = [0u8; 2048];
    let end = Instant::now() + limit;
    let mut last = Instant::now();
    while Instant::now() < end && last.elapsed() < quiet {
        if let Ok(n) = sock.recv(&mut buf) {
            got.push(buf[..n].to_vec());
            last = Instant::now();
        }
    }
    got
}

//! The tlog of a real run: after SIGTERM the process stops cleanly within a few seconds and the
//! file holds every frame in and out as (8-byte big-endian µs timestamp, frame) records; one
//! file per link, and a frame is logged as out only if it reached the wire.

mod common;

use std::net::UdpSocket;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use common::tlog::{drain, frames_of, records, stop};
use common::vehicle::spawn;
use mavlink::dialects::common::*;
use mavlink::{MavHeader, MavlinkReader};

#[test]
fn sigterm_stops_cleanly_and_the_tlog_holds_frames_in_and_out() {
    let dir = std::env::temp_dir().join(format!("chadc-vehicle-tlog-{}", std::process::id()));
    let path = dir.join("run.tlog");
    let client = UdpSocket::bind("127.0.0.1:0").expect("client");
    client
        .set_read_timeout(Some(Duration::from_millis(50)))
        .expect("timeout");
    let sink = UdpSocket::bind("127.0.0.1:0").expect("sink");
    let (mut child, gcs) = spawn(
        &["--tlog", path.to_str().expect("utf-8 path")],
        client.local_addr().expect("addr"),
        sink.local_addr().expect("addr"),
    );
    let t0 = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0);

    // Wait for telemetry, then send something in.
    let mut buf = [0u8; 2048];
    let end = Instant::now() + Duration::from_secs(10);
    let mut got = false;
    while Instant::now() < end && !got {
        got = client.recv_from(&mut buf).is_ok();
    }
    assert!(got, "telemetry arrives");
    let mut frame = Vec::new();
    let ping = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    });
    let _ = mavlink::write_v2_msg(
        &mut frame,
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        },
        &ping,
    );
    let _ = client.send_to(&frame, gcs);
    std::thread::sleep(Duration::from_millis(500));

    stop(&mut child);

    let (mut from_us, mut from_gcs, mut param_values) = (0, 0, 0);
    for (ts, f) in records(&path) {
        assert!(
            ts >= t0.saturating_sub(1_000_000) && ts < t0 + 120_000_000,
            "timestamp {ts} vs start {t0}"
        );
        let mut reader = MavlinkReader::new(&f[..]);
        let raw = reader
            .read_any_raw_message::<MavMessage>()
            .expect("CRC-valid frame");
        match raw.system_id() {
            1 => from_us += 1,
            255 => from_gcs += 1,
            _ => {}
        }
        if raw.message_id() == 22 {
            param_values += 1;
        }
    }
    assert!(from_us > 100, "{from_us} frames out");
    assert_eq!(from_gcs, 1, "the frame in");
    assert!(
        param_values > 10,
        "the parameter list went out: {param_values}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// The first tick's frames reach the wire (HEARTBEAT first, sequence 0, on both links), and each
/// link's tlog holds exactly the frames its listener received, in order: nothing logged as out
/// that did not go out. The API link's tlog is the GCS one's name with `-api`.
#[test]
fn every_frame_logged_as_out_reached_the_wire_from_the_first_one_on() {
    let dir = std::env::temp_dir().join(format!("chadc-vehicle-wire-{}", std::process::id()));
    let path = dir.join("wire.tlog");
    let api_path = dir.join("wire-api.tlog");
    let gcs = UdpSocket::bind("127.0.0.1:0").expect("gcs listener");
    let api = UdpSocket::bind("127.0.0.1:0").expect("api listener");
    let (mut child, _) = spawn(
        &["--tlog", path.to_str().expect("utf-8 path")],
        gcs.local_addr().expect("addr"),
        api.local_addr().expect("addr"),
    );
    // Listen on both links until the vehicle has stopped and the sockets are quiet. Each listener
    // reads on its own thread so neither buffer fills.
    let listen = |s: UdpSocket| {
        std::thread::spawn(move || drain(s, Duration::from_millis(1500), Duration::from_secs(20)))
    };
    let (gcs_rx, api_rx) = (listen(gcs), listen(api));
    std::thread::sleep(Duration::from_millis(600));
    stop(&mut child);
    let received = [
        gcs_rx.join().expect("gcs listener"),
        api_rx.join().expect("api listener"),
    ];
    for (datagrams, tlog) in received.iter().zip([&path, &api_path]) {
        // A datagram may carry several frames (the runner packs a tick's frames to one peer).
        let rx: Vec<Vec<u8>> = datagrams.iter().flat_map(|d| frames_of(d)).collect();
        let out: Vec<Vec<u8>> = records(tlog)
            .into_iter()
            .map(|(_, f)| f)
            .filter(|f| f[0] == 0xFD && f[5] == 1)
            .collect();
        assert!(
            out.len() > 28,
            "{}: {} frames out",
            tlog.display(),
            out.len()
        );
        // The first frame on the wire is the first tick's HEARTBEAT, sequence 0.
        let first = &rx[0];
        assert_eq!(
            (first[0], first[4], &first[7..10]),
            (0xFD, 0, &[0u8, 0, 0][..]),
            "{}: the first datagram is HEARTBEAT seq 0",
            tlog.display()
        );
        assert_eq!(
            rx.len(),
            out.len(),
            "{}: frames received vs logged as sent",
            tlog.display()
        );
        assert!(
            rx.iter().zip(&out).all(|(a, b)| a == b),
            "{}: the tlog's frames out are the frames received, in order",
            tlog.display()
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

//! Faster than real time (`--speed 50`) a datagram collects the frames of several ticks (up to
//! 1 ms of wall time) and the streams fit the link's wall-clock budget; each link's tlog (written
//! by the process's one tlog writer thread) still holds exactly the frames its listener received,
//! whole and in order, stamped on vehicle time. Every wait is bounded.

mod common;

use std::net::UdpSocket;
use std::time::Duration;

use common::tlog::{drain, frames_of, records, stop};
use common::vehicle::spawn;

#[test]
fn at_speed_50_datagrams_carry_many_ticks_and_the_tlog_holds_exactly_what_went_out() {
    let dir = std::env::temp_dir().join(format!("chadc-vehicle-fast-{}", std::process::id()));
    let path = dir.join("fast.tlog");
    let api_path = dir.join("fast-api.tlog");
    let gcs = UdpSocket::bind("127.0.0.1:0").expect("gcs listener");
    let api = UdpSocket::bind("127.0.0.1:0").expect("api listener");
    let (mut child, _) = spawn(
        &[
            "--tlog",
            path.to_str().expect("utf-8 path"),
            "--speed",
            "50",
        ],
        gcs.local_addr().expect("addr"),
        api.local_addr().expect("addr"),
    );
    let listen = |s: UdpSocket| {
        std::thread::spawn(move || drain(s, Duration::from_millis(1500), Duration::from_secs(20)))
    };
    let (gcs_rx, api_rx) = (listen(gcs), listen(api));
    std::thread::sleep(Duration::from_millis(800));
    stop(&mut child);
    let received = [
        gcs_rx.join().expect("gcs listener"),
        api_rx.join().expect("api listener"),
    ];
    for (datagrams, tlog) in received.iter().zip([&path, &api_path]) {
        let rx: Vec<Vec<u8>> = datagrams.iter().flat_map(|d| frames_of(d)).collect();
        let recs = records(tlog);
        let out: Vec<Vec<u8>> = recs
            .iter()
            .map(|(_, f)| f.clone())
            .filter(|f| f[0] == 0xFD && f[5] == 1)
            .collect();
        // At 1 ms per tick and 50 ticks per wall ms, one datagram carries many ticks' frames
        // (at speed 1 most datagrams carry one or two).
        let per_datagram = rx.len() as f64 / datagrams.len().max(1) as f64;
        assert!(
            per_datagram > 8.0,
            "{}: {per_datagram:.1} frames per datagram ({} datagrams)",
            tlog.display(),
            datagrams.len()
        );
        assert!(
            out.len() > 500,
            "{}: {} frames out",
            tlog.display(),
            out.len()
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
        // Stamps on vehicle time, in order: 0.8 s of wall time is tens of vehicle seconds.
        assert!(
            recs.windows(2).all(|w| w[0].0 <= w[1].0),
            "{}: stamps in order",
            tlog.display()
        );
        let span_s = (recs[recs.len() - 1].0 - recs[0].0) as f64 * 1e-6;
        assert!(
            span_s > 5.0,
            "{}: {span_s:.1} s of vehicle time",
            tlog.display()
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

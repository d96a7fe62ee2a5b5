//! `run --vehicles N` against the real binary on loopback ports chosen at run time: every
//! vehicle speaks as its own system id from its own ports, keeps its own parameters, and a
//! command to one leaves the others alone; with `--gcs-local-shared` one GCS port serves them
//! all, routing by target system. A flood on one vehicle's port leaves the others' ticks on
//! time. Every wait is bounded.

use std::collections::{BTreeMap, BTreeSet};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mavlink::dialects::common::*;
use mavlink::types::CharArray;
use mavlink::{MavHeader, MavlinkReader};

const GCS_ID: (u8, u8) = (255, 190);

struct Kill(Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A port P with P..P+n all free right now (the vehicle binds them a moment later).
fn free_run(n: u16) -> u16 {
    for _ in 0..200 {
        let Ok(first) = UdpSocket::bind("127.0.0.1:0") else {
            continue;
        };
        let Ok(base) = first.local_addr().map(|a| a.port()) else {
            continue;
        };
        if base > 65_000 - n {
            continue;
        }
        let rest: Vec<_> = (1..n)
            .map(|i| UdpSocket::bind(("127.0.0.1", base + i)))
            .collect();
        if rest.iter().all(Result::is_ok) {
            return base;
        }
    }
    panic!("no run of {n} free ports");
}

fn lo(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

/// The client: one socket, the GCS remote of every vehicle.
struct Client {
    sock: UdpSocket,
    seq: u8,
}

impl Client {
    fn new() -> Client {
        let sock = UdpSocket::bind("127.0.0.1:0").expect("client socket");
        sock.set_read_timeout(Some(Duration::from_millis(50)))
            .expect("timeout");
        Client { sock, seq: 0 }
    }

    fn addr(&self) -> SocketAddr {
        self.sock.local_addr().expect("addr")
    }

    fn send(&mut self, to: SocketAddr, msg: &MavMessage) {
        let mut buf = Vec::new();
        let h = MavHeader {
            system_id: u32::from(GCS_ID.0),
            component_id: GCS_ID.1,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let _ = mavlink::write_v2_msg(&mut buf, h, msg);
        let _ = self.sock.send_to(&buf, to);
    }

    /// Every (sender system id, message) until `f` says stop or `timeout` passes.
    fn until(&self, timeout: Duration, mut f: impl FnMut(u8, &MavMessage) -> bool) -> bool {
        let end = Instant::now() + timeout;
        let mut buf = vec![0u8; 65_536];
        while Instant::now() < end {
            let Ok(n) = self.sock.recv(&mut buf) else {
                continue;
            };
            let mut r = MavlinkReader::new(&buf[..n]);
            while let Ok((h, m)) = r.read_any_message::<MavMessage>() {
                if h.component_id == 1 && f(h.system_id as u8, &m) {
                    return true;
                }
            }
        }
        false
    }

    fn param_set(&mut self, to: SocketAddr, sysid: u8, name: &str, value: f32) {
        self.send(
            to,
            &MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: value,
                target_system: sysid,
                target_component: 1,
                param_id: CharArray::from(name),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            }),
        );
    }

    /// PARAM_REQUEST_READ of `name` from `sysid` at `to`; its value (asked again every 500 ms).
    fn param_get(&mut self, to: SocketAddr, sysid: u8, name: &str) -> Option<f32> {
        let mut got = None;
        for _ in 0..10 {
            self.send(
                to,
                &MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                    param_index: -1,
                    target_system: sysid,
                    target_component: 1,
                    param_id: CharArray::from(name),
                }),
            );
            let found = self.until(Duration::from_millis(500), |s, m| match m {
                MavMessage::PARAM_VALUE(p)
                    if s == sysid && p.param_id.to_str().unwrap_or("") == name =>
                {
                    got = Some(p.param_value);
                    true
                }
                _ => false,
            });
            if found {
                break;
            }
        }
        got
    }

    fn arm(&mut self, to: SocketAddr, sysid: u8) -> Option<MavResult> {
        let mut result = None;
        for _ in 0..10 {
            self.send(
                to,
                &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                    param1: 1.0,
                    command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    target_system: sysid,
                    target_component: 1,
                    ..COMMAND_LONG_DATA::DEFAULT
                }),
            );
            let found = self.until(Duration::from_millis(500), |s, m| match m {
                MavMessage::COMMAND_ACK(a)
                    if s == sysid && a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM =>
                {
                    result = Some(a.result);
                    true
                }
                _ => false,
            });
            if found {
                break;
            }
        }
        result
    }

    /// Each system id's armed flag from its latest heartbeat, over `window`.
    fn armed(&self, window: Duration) -> BTreeMap<u8, bool> {
        let mut armed = BTreeMap::new();
        self.until(window, |s, m| {
            if let MavMessage::HEARTBEAT(h) = m {
                armed.insert(
                    s,
                    h.base_mode
                        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                );
            }
            false
        });
        armed
    }
}

fn spawn(args: &[String]) -> Kill {
    Kill(
        Command::new(env!("CARGO_BIN_EXE_chadc-sitl"))
            .arg("run")
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn chadc-sitl"),
    )
}

const N: u16 = 4;

#[test]
fn each_vehicle_has_its_own_sysid_ports_parameters_and_arm_state() {
    let client = Client::new();
    let (gcs, api, api_remote) = (free_run(N), free_run(N), free_run(N));
    let _vehicles = spawn(&[
        "--vehicles".into(),
        N.to_string(),
        "--no-tlog".into(),
        "--gcs-local".into(),
        lo(gcs).to_string(),
        "--api-local".into(),
        lo(api).to_string(),
        "--gcs-remote".into(),
        client.addr().to_string(),
        "--api-remote".into(),
        lo(api_remote).to_string(),
    ]);
    let mut client = client;
    // Every vehicle's heartbeat reaches the one GCS remote, each with its own system id.
    let mut seen = BTreeSet::new();
    client.until(Duration::from_secs(10), |s, m| {
        if matches!(m, MavMessage::HEARTBEAT(_)) {
            seen.insert(s);
        }
        seen.len() == usize::from(N)
    });
    assert_eq!(seen, (1..=N as u8).collect::<BTreeSet<_>>());

    // A vehicle answers on its own GCS port as its own system id.
    for i in 0..N {
        let v = client.param_get(lo(gcs + i), 1 + i as u8, "MIS_TAKEOFF_ALT");
        assert_eq!(v, Some(2.5), "vehicle {i}");
    }
    // A parameter set on vehicle 2 is vehicle 2's alone.
    client.param_set(lo(gcs + 2), 3, "MIS_TAKEOFF_ALT", 7.5);
    let v2 = client.param_get(lo(gcs + 2), 3, "MIS_TAKEOFF_ALT");
    assert_eq!(v2, Some(7.5));
    for i in [0u16, 1, 3] {
        let v = client.param_get(lo(gcs + i), 1 + i as u8, "MIS_TAKEOFF_ALT");
        assert_eq!(v, Some(2.5), "vehicle {i} kept its own value");
    }
    // Arming vehicle 1 over its API port arms it and no other.
    let mut api_client = Client::new();
    let r = api_client.arm(lo(api + 1), 2);
    assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
    let armed = client.armed(Duration::from_millis(2500));
    assert_eq!(armed.get(&2), Some(&true), "{armed:?}");
    for s in [1u8, 3, 4] {
        assert_eq!(armed.get(&s), Some(&false), "sysid {s}: {armed:?}");
    }
    // A frame addressed to another system on vehicle 0's port changes nothing there.
    client.param_set(lo(gcs), 4, "MIS_TAKEOFF_ALT", 9.0);
    assert_eq!(client.param_get(lo(gcs), 1, "MIS_TAKEOFF_ALT"), Some(2.5));
    assert_eq!(
        client.param_get(lo(gcs + 3), 4, "MIS_TAKEOFF_ALT"),
        Some(2.5)
    );
}

#[test]
fn one_shared_gcs_port_routes_by_target_system() {
    let client = Client::new();
    let (gcs, api, api_remote) = (free_run(1), free_run(N), free_run(N));
    let _vehicles = spawn(&[
        "--vehicles".into(),
        N.to_string(),
        "--no-tlog".into(),
        "--gcs-local-shared".into(),
        "--threads".into(),
        "2".into(),
        "--gcs-local".into(),
        lo(gcs).to_string(),
        "--api-local".into(),
        lo(api).to_string(),
        "--gcs-remote".into(),
        client.addr().to_string(),
        "--api-remote".into(),
        lo(api_remote).to_string(),
    ]);
    let mut client = client;
    let shared = lo(gcs);
    // A broadcast (target 0) reaches every vehicle; each answers from the one port.
    let mut seen = BTreeSet::new();
    for _ in 0..10 {
        client.send(
            shared,
            &MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: 0,
                target_component: 0,
                param_id: CharArray::from("MIS_TAKEOFF_ALT"),
            }),
        );
        client.until(Duration::from_millis(500), |s, m| {
            if matches!(m, MavMessage::PARAM_VALUE(_)) {
                seen.insert(s);
            }
            seen.len() == usize::from(N)
        });
        if seen.len() == usize::from(N) {
            break;
        }
    }
    assert_eq!(seen, (1..=N as u8).collect::<BTreeSet<_>>());
    // Vehicles on both tick threads (0 and 2 on one, 1 and 3 on the other) get their own frames.
    for sysid in [2u8, 3] {
        client.param_set(shared, sysid, "MIS_TAKEOFF_ALT", 4.0 + f32::from(sysid));
    }
    for sysid in 1..=N as u8 {
        let want = if sysid == 2 || sysid == 3 {
            4.0 + f32::from(sysid)
        } else {
            2.5
        };
        assert_eq!(
            client.param_get(shared, sysid, "MIS_TAKEOFF_ALT"),
            Some(want),
            "sysid {sysid}"
        );
    }
    let r = client.arm(shared, 4);
    assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
    let armed = client.armed(Duration::from_millis(2500));
    assert_eq!(armed.get(&4), Some(&true), "{armed:?}");
    for s in 1..=3u8 {
        assert_eq!(armed.get(&s), Some(&false), "sysid {s}: {armed:?}");
    }
}

/// `run --vehicles 10 --stats` with vehicle 0's GCS port flooded (10 000 datagrams/s of valid
/// frames): every vehicle runs every tick and drops none, vehicle 0's receive budget is seen to
/// run out (a burst of 300 datagrams is read at most RX_BUDGET per tick) and no other vehicle's
/// does: the flood stays on its own link. How late the others' ticks are under the flood is a
/// speed figure, measured by `tools/bench_fleet.py` and not asserted here: on a shared 2-core
/// machine another process can make any vehicle late (p99 12 ms once, with a build running).
#[test]
fn a_flood_on_one_vehicle_does_not_delay_the_others() {
    const V: u16 = 10;
    let (gcs, api, api_remote) = (free_run(V), free_run(V), free_run(V));
    let sink = UdpSocket::bind("127.0.0.1:0").expect("sink");
    let child = Command::new(env!("CARGO_BIN_EXE_chadc-sitl"))
        .arg("run")
        .args([
            "--vehicles",
            &V.to_string(),
            "--no-tlog",
            "--stats",
            "--duration",
            "6",
        ])
        .args(["--gcs-local", &lo(gcs).to_string()])
        .args(["--api-local", &lo(api).to_string()])
        .args([
            "--gcs-remote",
            &sink.local_addr().expect("addr").to_string(),
        ])
        .args(["--api-remote", &lo(api_remote).to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut child = Kill(child);
    // The flood: TIMESYNC requests (each answered), 10 per millisecond for 5 s.
    let flood = UdpSocket::bind("127.0.0.1:0").expect("flood socket");
    let mut frame = Vec::new();
    let _ = mavlink::write_v2_msg(
        &mut frame,
        MavHeader {
            system_id: u32::from(GCS_ID.0),
            component_id: GCS_ID.1,
            sequence: 0,
        },
        &MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 1,
            ..TIMESYNC_DATA::DEFAULT
        }),
    );
    std::thread::sleep(Duration::from_millis(500));
    let start = Instant::now();
    let mut sent = 0u64;
    while start.elapsed() < Duration::from_secs(5) {
        let due = (start.elapsed().as_secs_f64() * 10_000.0) as u64;
        while sent < due {
            let _ = flood.send_to(&frame, lo(gcs));
            sent += 1;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    // Then a burst far beyond one tick's budget: the rest waits for the next ticks.
    for _ in 0..300 {
        let _ = flood.send_to(&frame, lo(gcs));
    }
    let end = Instant::now() + Duration::from_secs(20);
    while Instant::now() < end {
        if let Ok(Some(_)) = child.0.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut err = String::new();
    if let Some(mut e) = child.0.stderr.take() {
        use std::io::Read as _;
        let _ = e.read_to_string(&mut err);
    }
    assert!(sent >= 45_000, "flood of {sent} datagrams");
    let stats: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("stats: vehicle"))
        .collect();
    let last: Vec<&str> = stats
        .iter()
        .rev()
        .take(usize::from(V))
        .rev()
        .copied()
        .collect();
    assert_eq!(last.len(), usize::from(V), "{err}");
    let num_after = |line: &str, key: &str| -> u64 {
        let i = line.find(key).unwrap_or_else(|| panic!("{key} in {line}")) + key.len();
        line[i..]
            .trim_start()
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{key} in {line}"))
    };
    for (i, line) in last.iter().enumerate() {
        assert!(line.contains(&format!("vehicle {i} ")), "{line}");
        assert_eq!(num_after(line, "us over"), 6000, "every tick ran: {line}");
        assert!(line.contains(", 0 ticks dropped"), "{line}");
        if i > 0 {
            assert_eq!(num_after(line, "ran out on"), 0, "no flood here: {line}");
            assert!(line.contains("/ 0 API ticks"), "no flood here: {line}");
        }
    }
    assert!(
        num_after(last[0], "ran out on") > 0,
        "vehicle 0's budget ran out under the flood: {}",
        last[0]
    );
}

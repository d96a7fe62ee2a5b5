//! A MAVLink client for the integration tests, built on the `mavlink` crate: it starts the real
//! binary on loopback ports chosen at run time (its GCS link pointed at this client) and talks
//! to it. Every wait is bounded.

use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mavlink::dialects::common::*;
use mavlink::types::CharArray;
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, MavlinkVersion, Message};

/// The client's MAVLink identity (QGC's).
pub const GCS_ID: (u8, u8) = (255, 190);

/// Start `chadc-sitl run EXTRA...` on run-time local ports, its GCS link sending to
/// `gcs_remote` and its API link to `api_remote`; returns the process and its GCS address.
pub fn spawn(
    extra: &[&str],
    gcs_remote: SocketAddr,
    api_remote: SocketAddr,
) -> (Child, SocketAddr) {
    let gcs_local = SocketAddr::from(([127, 0, 0, 1], free_port()));
    let api_local = SocketAddr::from(([127, 0, 0, 1], free_port()));
    let child = Command::new(env!("CARGO_BIN_EXE_chadc-sitl"))
        .arg("run")
        .args(extra)
        .args(["--gcs-local", &gcs_local.to_string()])
        .args(["--gcs-remote", &gcs_remote.to_string()])
        .args(["--api-local", &api_local.to_string()])
        .args(["--api-remote", &api_remote.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn chadc-sitl");
    (child, gcs_local)
}

pub fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .unwrap_or(0)
}

/// A received frame: raw id/payload (for ids the dialect cannot decode) and the message.
pub struct Rx {
    pub version: MavlinkVersion,
    pub system_id: u32,
    pub component_id: u8,
    pub msg_id: u32,
    pub payload: Vec<u8>,
    pub msg: Option<MavMessage>,
}

pub struct Vehicle {
    pub child: Child,
    pub sock: UdpSocket,
    pub _api_sink: UdpSocket,
    pub vehicle_gcs: SocketAddr,
    pub seq: u8,
}

impl Drop for Vehicle {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Vehicle {
    pub fn start(speed: f64) -> Vehicle {
        let sock = UdpSocket::bind("127.0.0.1:0").expect("client socket");
        sock.set_read_timeout(Some(Duration::from_millis(50)))
            .expect("timeout");
        let api_sink = UdpSocket::bind("127.0.0.1:0").expect("api sink");
        let (child, vehicle_gcs) = spawn(
            &["--no-tlog", "--speed", &speed.to_string()],
            sock.local_addr().expect("addr"),
            api_sink.local_addr().expect("addr"),
        );
        Vehicle {
            child,
            sock,
            _api_sink: api_sink,
            vehicle_gcs,
            seq: 0,
        }
    }

    pub fn send(&mut self, msg: &MavMessage) {
        let mut buf = Vec::new();
        let h = MavHeader {
            system_id: u32::from(GCS_ID.0),
            component_id: GCS_ID.1,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let _ = mavlink::write_v2_msg(&mut buf, h, msg);
        let _ = self.sock.send_to(&buf, self.vehicle_gcs);
    }

    pub fn send_raw_command_long(&mut self, command: u16, params: [f32; 7]) {
        let mut payload = Vec::new();
        for p in params {
            payload.extend_from_slice(&p.to_le_bytes());
        }
        payload.extend_from_slice(&command.to_le_bytes());
        payload.extend_from_slice(&[1, 1, 0]);
        let mut frame = vec![
            0xFD,
            payload.len() as u8,
            0,
            0,
            self.seq,
            GCS_ID.0,
            GCS_ID.1,
            76,
            0,
            0,
        ];
        self.seq = self.seq.wrapping_add(1);
        frame.extend_from_slice(&payload);
        let crc = mavlink::calculate_crc(&frame[1..], 152);
        frame.extend_from_slice(&crc.to_le_bytes());
        let _ = self.sock.send_to(&frame, self.vehicle_gcs);
    }

    /// Receive until `f` returns Some or `timeout` passes.
    pub fn until<T>(
        &mut self,
        timeout: Duration,
        mut f: impl FnMut(&Rx) -> Option<T>,
    ) -> Option<T> {
        let end = Instant::now() + timeout;
        let mut buf = vec![0u8; 65_536];
        while Instant::now() < end {
            let Ok((n, _)) = self.sock.recv_from(&mut buf) else {
                continue;
            };
            let mut reader = MavlinkReader::new(&buf[..n]);
            while let Ok(raw) = reader.read_any_raw_message::<MavMessage>() {
                let msg = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()).ok();
                let rx = Rx {
                    version: raw.version(),
                    system_id: raw.system_id(),
                    component_id: raw.component_id(),
                    msg_id: raw.message_id(),
                    payload: match &raw {
                        MAVLinkMessageRaw::V1(r) => r.payload().to_vec(),
                        MAVLinkMessageRaw::V2(r) => r.payload().to_vec(),
                    },
                    msg,
                };
                if let Some(t) = f(&rx) {
                    return Some(t);
                }
            }
        }
        None
    }

    /// Send a COMMAND_LONG (resent every second, as clients do) and return the ACK's result.
    pub fn command(
        &mut self,
        command: MavCmd,
        params: [f32; 7],
        timeout: Duration,
    ) -> Option<MavResult> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: params[0],
                param2: params[1],
                param3: params[2],
                param4: params[3],
                param5: params[4],
                param6: params[5],
                param7: params[6],
                command,
                target_system: 1,
                target_component: 1,
                confirmation: 0,
            }));
            let r = self.until(Duration::from_secs(1), |rx| match &rx.msg {
                Some(MavMessage::COMMAND_ACK(a)) if a.command == command => {
                    assert_eq!(
                        (a.target_system, a.target_component),
                        GCS_ID,
                        "ACK addressed to the sender"
                    );
                    Some(a.result)
                }
                _ => None,
            });
            if r.is_some() {
                return r;
            }
        }
        None
    }

    pub fn set_param(
        &mut self,
        name: &str,
        value: f32,
        ty: MavParamType,
    ) -> Option<(f32, MavParamType)> {
        let end = Instant::now() + Duration::from_secs(10);
        while Instant::now() < end {
            self.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: value,
                target_system: 1,
                target_component: 1,
                param_id: CharArray::from(name),
                param_type: ty,
            }));
            let r = self.until(Duration::from_secs(1), |rx| match &rx.msg {
                Some(MavMessage::PARAM_VALUE(p)) if p.param_id.to_str().unwrap_or("") == name => {
                    Some((p.param_value, p.param_type))
                }
                _ => None,
            });
            if r.is_some() {
                return r;
            }
        }
        None
    }

    pub fn heartbeat(&mut self, timeout: Duration) -> Option<HEARTBEAT_DATA> {
        self.until(timeout, |rx| match &rx.msg {
            Some(MavMessage::HEARTBEAT(h)) if rx.component_id == 1 => Some(h.clone()),
            _ => None,
        })
    }
}

impl Vehicle {
    /// Receive decoded messages from the autopilot (compid 1) until `f` returns Some or
    /// `timeout` passes.
    pub fn until_msg<T>(
        &mut self,
        timeout: Duration,
        mut f: impl FnMut(&MavMessage) -> Option<T>,
    ) -> Option<T> {
        self.until(timeout, |rx| match &rx.msg {
            Some(m) if rx.component_id == 1 => f(m),
            _ => None,
        })
    }
}

/// The mission transfers a ground station runs (MISSION_REQUEST and MISSION_ITEM are deprecated
/// in the dialect; refusing and sending them is the point).
#[allow(deprecated)]
impl Vehicle {
    /// Upload `items` by hand: COUNT, then each requested item, until the vehicle's MISSION_ACK.
    /// Returns the ACK result and the sequence numbers the vehicle asked for (all by
    /// MISSION_REQUEST_INT; a legacy MISSION_REQUEST fails the test).
    pub fn upload(
        &mut self,
        items: &[MISSION_ITEM_INT_DATA],
    ) -> (Option<MavMissionResult>, Vec<u16>) {
        self.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }));
        let mut asked = Vec::new();
        let end = Instant::now() + Duration::from_secs(15);
        while Instant::now() < end {
            let got = self.until_msg(Duration::from_millis(300), |m| match m {
                MavMessage::MISSION_REQUEST_INT(r) => {
                    assert_eq!(
                        r.mission_type,
                        MavMissionType::MAV_MISSION_TYPE_MISSION,
                        "mission_type echoed"
                    );
                    assert_eq!((r.target_system, r.target_component), GCS_ID);
                    Some(Err(r.seq))
                }
                MavMessage::MISSION_REQUEST(r) => {
                    panic!(
                        "the vehicle asked with a legacy MISSION_REQUEST (seq {})",
                        r.seq
                    )
                }
                MavMessage::MISSION_ACK(a) => Some(Ok(a.mavtype)),
                _ => None,
            });
            match got {
                Some(Ok(result)) => return (Some(result), asked),
                Some(Err(seq)) => {
                    asked.push(seq);
                    if let Some(item) = items.get(usize::from(seq)) {
                        self.send(&MavMessage::MISSION_ITEM_INT(item.clone()));
                    }
                }
                None => {}
            }
        }
        (None, asked)
    }

    /// Download the mission: REQUEST_LIST, then each item (by MISSION_REQUEST_INT, or by the
    /// legacy MISSION_REQUEST for the seqs in `legacy`), then ACK.
    pub fn download(&mut self, legacy: &[u16]) -> Option<Vec<MISSION_ITEM_INT_DATA>> {
        self.send(&MavMessage::MISSION_REQUEST_LIST(
            MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            },
        ));
        let count = self.until_msg(Duration::from_secs(5), |m| match m {
            MavMessage::MISSION_COUNT(c) => Some(c.count),
            _ => None,
        })?;
        let mut items = Vec::new();
        for seq in 0..count {
            let mut got = None;
            for _attempt in 0..5 {
                if legacy.contains(&seq) {
                    self.send(&MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                        seq,
                        target_system: 1,
                        target_component: 1,
                        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                    }));
                } else {
                    self.send(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                        seq,
                        target_system: 1,
                        target_component: 1,
                        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                    }));
                }
                got = self.until_msg(Duration::from_millis(500), |m| match m {
                    MavMessage::MISSION_ITEM_INT(i) if i.seq == seq => Some(i.clone()),
                    MavMessage::MISSION_ITEM(i) => {
                        panic!("answered with a float MISSION_ITEM (seq {})", i.seq)
                    }
                    _ => None,
                });
                if got.is_some() {
                    break;
                }
            }
            items.push(got?);
        }
        self.send(&MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: 1,
            target_component: 1,
            mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }));
        Some(items)
    }
}
